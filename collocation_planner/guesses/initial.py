"""Initial guesses for the collocation NLP.

Ipopt only finds a local optimum, and from a straight line through the obstacles it often
finds a poor one or none. :func:`route_guess` therefore starts every vehicle on the shortest
collision-free route to the goal, found on a visibility graph around the (inflated) obstacles
(on an occupancy grid when there are many);
:func:`straight_guess` is the textbook straight line, kept as a baseline and second candidate.

A guess only has to be close to a good solution, not consistent with the kinematics
(``xdot = V cos(steering) cos(yaw)``, ``ydot = V cos(steering) sin(yaw)``,
``yawdot = (V / L) sin(steering)``, ROS convention): the positions follow the route at a
constant pace while yaw and steering are smoothed versions of its heading. Everything here is
deterministic, so the same scenario always gives the same guess.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from collocation_planner.problem.scenario import Circle, Pose, Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning

__all__ = [
    "InitialGuess",
    "NoRouteError",
    "route_guess",
    "shortest_route",
    "straight_guess",
]

#: Sides of the regular polygon circumscribed around each inflated obstacle. 16 keeps a detour
#: within ~2 % of the true tangent-arc-tangent length at a modest graph size.
_POLYGON_SIDES = 16

#: The route is cut where it enters this fraction of the goal radius: inside the goal with some
#: room to spare, and without spending time on the last, useless part of the goal circle.
_GOAL_CUT = 0.8

#: Tolerance [m] for "touching" an inflated circle: polygon edges are tangent to their circle.
_EPS = 1e-7

#: Above this many obstacles the route is found on an occupancy grid, not the visibility graph:
#: the graph is exact but its time and memory grow with the cube of the obstacle count.
_GRID_ABOVE = 24

#: Most cells of the occupancy grid, and its finest cell size [m].
_GRID_CELLS = 250_000
_GRID_MIN_STEP = 0.1

# The route's clearance and the guess's final-time margins are :class:`.tuning.Tuning`'s
# ``route_clearance``, ``guess_time_factor`` and ``graded_guess_time_factor``.

#: Share of the route over which the turn from the start yaw to the route heading is spread.
_RAMP_SHARE = 0.25


@dataclass(frozen=True)
class InitialGuess:
    """A (not necessarily dynamically consistent) guess for every vehicle at the N nodes.

    Attributes:
        final_time: shared final time tf [s]; node k is at time k * tf / (N - 1).
        x: x position [m], shape (vehicles, nodes).
        y: y position [m], shape (vehicles, nodes).
        yaw: heading [rad], CCW from +x, unwrapped along each row; ``yaw[:, 0]`` is the start
            yaw exactly.
        steering: steering angle [rad], + = left, within +-max_steering.
        label: ``"route"`` or ``"straight"``, the guess that produced it.
        fractions: node times as fractions of tf, or () for evenly spaced nodes.
    """

    final_time: float
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    steering: np.ndarray
    label: str
    fractions: tuple[float, ...] = ()

    @property
    def times(self) -> np.ndarray:
        """Node times as fractions of tf."""
        if self.fractions:
            return np.array(self.fractions, dtype=float)
        return np.linspace(0.0, 1.0, self.x.shape[1])

    def on(self, fractions: np.ndarray) -> InitialGuess:
        """This guess at other node times (fractions of tf), linearly interpolated."""
        fractions = np.asarray(fractions, dtype=float)

        def along(values: np.ndarray) -> np.ndarray:
            return np.array([np.interp(fractions, self.times, row) for row in values])

        return InitialGuess(
            self.final_time, along(self.x), along(self.y), along(self.yaw),
            along(self.steering), self.label, tuple(fractions.tolist()),
        )


class NoRouteError(ValueError):
    """No collision-free route from a vehicle's start to the goal circle.

    Attributes:
        vehicle: the vehicle's name, or None when the caller did not name one.
    """

    def __init__(self, vehicle: str | None, message: str) -> None:
        self.vehicle = vehicle
        super().__init__(message)


# ---------------------------------------------------------------------------------------------
# Shortest route
# ---------------------------------------------------------------------------------------------


def _segment_distances(
    sources: np.ndarray, targets: np.ndarray, centres: np.ndarray
) -> np.ndarray:
    """Distance [m] from every centre to every segment source -> target, shape (S, T, M)."""
    d = targets[None, :, :] - sources[:, None, :]  # (S, T, 2)
    f = centres[None, :, :] - sources[:, None, :]  # (S, M, 2)
    dd = d[..., 0] ** 2 + d[..., 1] ** 2
    ff = f[..., 0] ** 2 + f[..., 1] ** 2
    df = (
        d[..., 0][:, :, None] * f[..., 0][:, None, :]
        + d[..., 1][:, :, None] * f[..., 1][:, None, :]
    )
    # A zero-length segment is a point; its parameter is irrelevant, so avoid 0 / 0.
    t = np.clip(df / np.where(dd > 0.0, dd, 1.0)[:, :, None], 0.0, 1.0)
    # |f - t d|^2 expanded, so no (S, T, M, 2) array is ever built.
    squared = ff[:, None, :] - t * (2.0 * df - t * dd[:, :, None])
    return np.sqrt(np.maximum(squared, 0.0))


def _polygon_vertices(centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Vertices of the polygons circumscribed around the circles that lie in free space."""
    if len(radii) == 0:
        return np.zeros((0, 2))
    angles = 2.0 * np.pi * np.arange(_POLYGON_SIDES) / _POLYGON_SIDES
    unit = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (P, 2)
    # Circumscribed, so every edge (tangent at its midpoint) stays outside its circle.
    outer = radii / math.cos(math.pi / _POLYGON_SIDES)
    vertices = (centres[:, None, :] + outer[:, None, None] * unit[None, :, :]).reshape(-1, 2)
    gap = vertices[:, None, :] - centres[None, :, :]
    inside = np.sqrt(np.einsum("vmk,vmk->vm", gap, gap)) < radii[None, :] - _EPS
    return vertices[~inside.any(axis=1)]


def _rings(centre: np.ndarray, rings: Sequence[tuple[float, int]]) -> np.ndarray:
    """Points on circles around ``centre``: (radius [m], point count) per circle."""
    points = []
    for radius, count in rings:
        angles = 2.0 * np.pi * np.arange(count) / count
        points.append(centre + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1))
    return np.concatenate(points)


def _goal_targets(
    goal: Circle, cut_radius: float, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Points inside the goal circle outside every inflated obstacle, centre first."""
    centre = np.array([goal.x, goal.y])
    overlapping = np.hypot(*(centres - centre).T) < radii + goal.radius
    if not overlapping.any():
        # The goal disc is convex and free: reaching its centre is reaching it at all.
        return centre[None, :]
    # Rings of samples find the free part of a goal that obstacles partly cover; inside the
    # shrunk circle first, and only if that is all covered, out towards the goal's edge.
    inner = [(share * cut_radius, count) for share, count in ((0.25, 8), (0.5, 12), (0.75, 16))]
    outer = [(share * goal.radius, 48) for share in (0.85, 0.9, 0.95, 0.98)]
    for candidates in (
        np.concatenate([centre[None, :], _rings(centre, [*inner, (cut_radius, 24)])]),
        _rings(centre, outer),
    ):
        gap = candidates[:, None, :] - centres[overlapping][None, :, :]
        free = np.sqrt(np.einsum("cmk,cmk->cm", gap, gap)) >= radii[overlapping] + _EPS
        if free.all(axis=1).any():
            return candidates[free.all(axis=1)]
    return np.zeros((0, 2))


def _path_to_best_target(
    distance: np.ndarray, previous: np.ndarray, targets: np.ndarray, rest: np.ndarray,
    origin: np.ndarray, centre: np.ndarray,
) -> list[int]:
    """Graph nodes from the source (excluded) to the target with the least path length plus
    ``rest`` [m], the straight rest to the goal centre: the target that gets furthest in.

    ``distance`` and ``previous`` come from scipy's dijkstra (predecessor < 0 at the source).
    """
    score = distance[targets] + rest
    if not np.isfinite(score).any():
        raise NoRouteError(
            None,
            f"no collision-free route from {tuple(origin)} to the goal at {tuple(centre)} "
            "(enclosed by obstacles?)",
        )
    node = int(targets[np.argmin(score)])
    path = []
    while previous[node] >= 0:
        path.append(node)
        node = int(previous[node])
    return path[::-1]


def _cut_at_circle(route: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """The route up to where it first enters the circle (the whole route if it never does)."""
    start = route[:-1]
    d = route[1:] - start
    f = start - centre
    a = np.einsum("sk,sk->s", d, d)
    b = 2.0 * np.einsum("sk,sk->s", f, d)
    c = np.einsum("sk,sk->s", f, f) - radius**2
    discriminant = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        entry = (-b - np.sqrt(np.maximum(discriminant, 0.0))) / (2.0 * a)
    hits = np.flatnonzero((a > 0.0) & (discriminant >= 0.0) & (entry >= 0.0) & (entry <= 1.0))
    if len(hits) == 0:
        return route
    i = int(hits[0])
    return np.concatenate([route[: i + 1], (start[i] + entry[i] * d[i])[None, :]])


def _string_pull(
    path: np.ndarray, centres: np.ndarray, radii: np.ndarray, start_limits: np.ndarray
) -> np.ndarray:
    """Greedy shortcut of a polyline: from each point, jump to the farthest later point whose
    straight segment keeps ``radii`` (``start_limits`` from the first point) from every centre.

    Every segment of ``path`` itself must already keep that clearance, so each jump makes progress.
    """
    kept = [0]
    i = 0
    while i < len(path) - 1:
        limits = start_limits if i == 0 else radii
        ahead = path[i + 1 :]
        distances = _segment_distances(path[i : i + 1], ahead, centres)[0]  # (T, M)
        clear = np.flatnonzero((distances >= limits[None, :] - _EPS).all(axis=1))
        i = i + 1 + int(clear[-1]) if len(clear) else i + 1
        kept.append(i)
    return path[kept]


def _grid_route(
    origin: np.ndarray,
    goal: Circle,
    cut_radius: float,
    centres: np.ndarray,
    radii: np.ndarray,
    start_limits: np.ndarray,
) -> np.ndarray:
    """Shortest route on an 8-connected occupancy grid, shortened by string pulling, uncut."""
    centre = np.array([goal.x, goal.y], dtype=float)
    low = np.minimum(origin, centre - goal.radius)
    high = np.maximum(origin, centre + goal.radius)
    if len(radii):
        low = np.minimum(low, (centres - radii[:, None]).min(axis=0))
        high = np.maximum(high, (centres + radii[:, None]).max(axis=0))
    span = high - low
    pad = max(1.0, 0.02 * float(span.max()))
    low, high = low - pad, high + pad
    span = high - low
    step = max(_GRID_MIN_STEP, math.sqrt(float(span[0] * span[1]) / _GRID_CELLS))
    nx, ny = (np.ceil(span / step).astype(int) + 1).tolist()
    xs = low[0] + step * np.arange(nx)
    ys = low[1] + step * np.arange(ny)

    # A cell is blocked if its centre is within half a diagonal of an inflated circle, so the
    # straight edge between two free neighbours clears every inflated circle too.
    grow = step * math.sqrt(0.5)
    blocked = np.zeros((nx, ny), dtype=bool)
    for (cx, cy), radius in zip(centres, radii, strict=True):
        reach = radius + grow
        i0, i1 = np.searchsorted(xs, [cx - reach, cx + reach])
        j0, j1 = np.searchsorted(ys, [cy - reach, cy + reach])
        if i0 >= i1 or j0 >= j1:
            continue
        gap2 = (xs[i0:i1, None] - cx) ** 2 + (ys[None, j0:j1] - cy) ** 2
        blocked[i0:i1, j0:j1] |= gap2 < reach**2
    free = ~blocked
    index = np.arange(nx * ny).reshape(nx, ny)

    rows, cols, weights = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = (slice(0, nx - di), slice(max(0, -dj), ny - max(0, dj)))
        b = (slice(di, nx), slice(max(0, dj), ny - max(0, -dj)))
        both = free[a] & free[b]
        rows.append(index[a][both])
        cols.append(index[b][both])
        weights.append(np.full(int(both.sum()), step * math.hypot(di, dj)))

    # The start joins the grid by straight segments to the free cells near it that it sees;
    # from inside a clearance zone those segments only must not go deeper than the start is.
    source = nx * ny
    depth = float(np.max(radii - start_limits, initial=0.0))
    near = depth + grow + 2.0 * step
    i0, i1 = np.searchsorted(xs, [origin[0] - near, origin[0] + near])
    j0, j1 = np.searchsorted(ys, [origin[1] - near, origin[1] + near])
    window = index[i0:i1, j0:j1][free[i0:i1, j0:j1]]
    cells = np.stack([xs[window // ny], ys[window % ny]], axis=1)
    if len(radii) and len(cells):
        seen = (
            _segment_distances(origin[None, :], cells, centres)[0]
            >= start_limits[None, :] - _EPS
        ).all(axis=1)
        window, cells = window[seen], cells[seen]
    rows.append(np.full(len(window), source))
    cols.append(window)
    weights.append(np.hypot(*(cells - origin).T))

    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(source + 1, source + 1),
    ).tocsr()
    distance, previous = dijkstra(graph, directed=False, indices=source, return_predecessors=True)

    gap = np.hypot(xs[:, None] - centre[0], ys[None, :] - centre[1])
    for reach in (cut_radius, goal.radius):
        targets = index[free & (gap < reach)]
        if len(targets):
            break
    else:
        raise NoRouteError(None, f"no free point inside the goal circle at {tuple(centre)}")
    path = np.array(
        _path_to_best_target(distance, previous, targets, gap.ravel()[targets], origin, centre)
    )
    points = np.concatenate([origin[None, :], np.stack([xs[path // ny], ys[path % ny]], axis=1)])
    if not len(radii):
        return np.stack([origin, centre])
    # Aim at the goal centre itself where it is free and in sight, as the visibility graph does.
    if (_segment_distances(points[-1:], centre[None, :], centres) >= radii - _EPS).all():
        points = np.concatenate([points, centre[None, :]])
    return _string_pull(points, centres, radii, start_limits)


@functools.lru_cache(maxsize=64)
def _obstacle_graph(
    goal: tuple[float, float, float], discs: tuple[tuple[float, float, float], ...],
    clearance: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The part of :func:`shortest_route`'s visibility graph that no start changes, kept
    for the next start in the same world (every vehicle of a fleet, every replan): (polygon
    vertices, goal targets, the vertices' rows of edge lengths [m] to every graph node, inf
    where there is no edge; column 0, the start, has none). ``goal`` and ``discs`` are
    (x, y, radius) [m]; the radii are inflated by ``clearance`` [m]. Nearly all of a route's
    time went into these rows (8 vehicles: 12 of 20 ms, computed once per vehicle)."""
    centres = np.array([[x, y] for x, y, _ in discs], dtype=float).reshape(-1, 2)
    radii = np.array([radius + clearance for _, _, radius in discs], dtype=float)
    circle = Circle(*goal)
    vertices = _polygon_vertices(centres, radii)
    targets = _goal_targets(circle, _GOAL_CUT * circle.radius, centres, radii)
    others = np.concatenate([vertices, targets])
    weights = np.full((len(vertices), 1 + len(others)), np.inf)
    if len(vertices):
        lengths = np.hypot(*(others[None, :, :] - vertices[:, None, :]).transpose(2, 0, 1))
        distances = _segment_distances(vertices, others, centres)
        visible = (distances >= radii[None, None, :] - _EPS).all(axis=2)
        weights[:, 1:] = np.where(visible, lengths, np.inf)
    for array in (vertices, targets, weights):
        array.setflags(write=False)  # shared by every later call
    return vertices, targets, weights


def shortest_route(
    start: tuple[float, float],
    goal: Circle,
    obstacles: Sequence[Circle],
    clearance: float,
    *,
    _grid_above: int = _GRID_ABOVE,
) -> np.ndarray:
    """Shortest polyline from ``start`` into the goal circle that keeps clear of the obstacles.

    Each obstacle is inflated by ``clearance`` and approximated by a circumscribed regular
    polygon; the route is the shortest path on the visibility graph of the start, the polygon
    vertices in free space and target points in the goal. It aims at the goal centre (or, if an
    obstacle covers the centre, at the free point of the goal nearest to it along the way) and is
    cut where it first enters a circle of 0.8 x the goal radius.

    With more than 24 obstacles the graph would be too big (it grows with the cube of their
    count): the route is then the shortest path on an 8-connected occupancy grid of at most
    ~250k cells (no finer than 0.1 m), shortened by string pulling into a polyline with the same
    guarantees, up to about one grid cell of extra length per corner.

    If the start lies within ``clearance`` of an obstacle (but outside it), the route may leave
    that zone but never go deeper into it.

    Args:
        start: start position (x, y) [m].
        goal: the goal circle [m].
        obstacles: obstacle discs [m]; add any safety margin to ``clearance``.
        clearance: distance [m] every segment keeps beyond each obstacle radius (>= 0).

    Returns:
        Array (K, 2) [m]: ``route[0]`` is the start, ``route[-1]`` is inside the goal circle.
        Just ``[start]`` if the start is already inside the goal circle.

    Raises:
        NoRouteError: (with ``vehicle`` None) the goal cannot be reached, e.g. it is enclosed.
    """
    origin = np.array(start, dtype=float)
    centre = np.array([goal.x, goal.y], dtype=float)
    if np.hypot(*(origin - centre)) < goal.radius:
        return origin[None, :]
    cut_radius = _GOAL_CUT * goal.radius
    centres = np.array([[o.x, o.y] for o in obstacles], dtype=float).reshape(-1, 2)
    radii = np.array([o.radius + clearance for o in obstacles], dtype=float)
    # From a start inside an inflated circle, forbid only going deeper than the start already is.
    start_limits = np.minimum(radii, np.hypot(*(centres - origin).T))
    if len(obstacles) > _grid_above:
        route = _grid_route(origin, goal, cut_radius, centres, radii, start_limits)
        return _cut_at_circle(route, centre, cut_radius)

    vertices, targets, vertex_weights = _obstacle_graph(
        (goal.x, goal.y, goal.radius), tuple((o.x, o.y, o.radius) for o in obstacles), clearance
    )
    if len(targets) == 0:
        raise NoRouteError(None, f"no free point inside the goal circle at {tuple(centre)}")
    sources = np.concatenate([origin[None, :], vertices])
    nodes = np.concatenate([sources, targets])

    # The start's own row of the graph: the nodes it sees, within its start limits.
    lengths = np.hypot(*(nodes - origin).T)
    if len(radii):
        distances = _segment_distances(origin[None, :], nodes, centres)[0]
        visible = (distances >= start_limits[None, :] - _EPS).all(axis=1)
    else:
        visible = np.ones(len(nodes), dtype=bool)
    weights = np.full((len(nodes), len(nodes)), np.inf)
    weights[0] = np.where(visible, lengths, np.inf)
    weights[1 : len(sources)] = vertex_weights
    np.fill_diagonal(weights, np.inf)

    # Dense input: inf marks "no edge". Only the source rows have edges (targets are ends).
    distance, previous = dijkstra(weights, directed=True, indices=0, return_predecessors=True)
    target_index = np.arange(len(sources), len(nodes))
    rest = np.hypot(*(targets - centre).T)
    path = _path_to_best_target(distance, previous, target_index, rest, origin, centre)
    route = nodes[[0, *path]]
    return _cut_at_circle(route, centre, cut_radius)


# ---------------------------------------------------------------------------------------------
# Guesses
# ---------------------------------------------------------------------------------------------


def _resample(
    route: np.ndarray, nodes: int, fractions: Sequence[float] = ()
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N points along the route, equally spaced in arc length (at ``fractions`` of it if
    given); their arc lengths [m] too."""
    steps = np.hypot(*np.diff(route, axis=0).T)
    keep = np.concatenate([[True], steps > 0.0])
    route = route[keep]
    arc = np.concatenate([[0.0], np.cumsum(steps[steps > 0.0])])
    s = arc[-1] * np.asarray(fractions) if len(fractions) else np.linspace(0.0, arc[-1], nodes)
    if len(route) == 1:
        return np.full(nodes, route[0, 0]), np.full(nodes, route[0, 1]), s
    return np.interp(s, arc, route[:, 0]), np.interp(s, arc, route[:, 1]), s


def _route_yaw(
    route: np.ndarray, s: np.ndarray, yaw0: float, wheelbase: float, ramp: bool = True
) -> np.ndarray:
    """Heading [rad] at arc lengths ``s`` along the route: corners smoothed, from ``yaw0``;
    blended in from ``yaw0`` over :data:`_RAMP_SHARE` of the route if ``ramp`` (a route
    that already turns from ``yaw0``, :func:`_turning_route`, needs none)."""
    delta = np.diff(route, axis=0)
    steps = np.hypot(*delta.T)
    delta, steps = delta[steps > 0.0], steps[steps > 0.0]
    if len(steps) == 0:
        return np.full(len(s), yaw0)
    heading = np.unwrap(np.arctan2(delta[:, 1], delta[:, 0]))
    # Take the turn from the start yaw to the first leg the short way round.
    heading += 2.0 * np.pi * np.round((yaw0 - heading[0]) / (2.0 * np.pi))
    length = float(steps.sum())
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    integral = np.concatenate([[0.0], np.cumsum(heading * steps)])
    # A moving average over a window of about two wheelbases turns each corner into an arc.
    half = 0.5 * min(2.0 * wheelbase, 0.2 * length)
    low = np.clip(s - half, 0.0, length)
    high = np.clip(s + half, 0.0, length)
    smooth = (np.interp(high, arc, integral) - np.interp(low, arc, integral)) / (high - low)
    # Blend the start yaw in with a cosine ramp, so the first turn is spread, not a step.
    yaw = smooth.copy()
    if ramp:
        share = np.clip(s / (_RAMP_SHARE * length), 0.0, 1.0)
        yaw += (yaw0 - smooth[0]) * 0.5 * (1.0 + np.cos(np.pi * share))
    yaw[0] = yaw0
    return yaw


def _steering(yaw: np.ndarray, dt: float | np.ndarray, scenario: Scenario) -> np.ndarray:
    """Steering [rad] that gives the yaw rate of ``yaw`` (per vehicle row), clipped to limits."""
    rows = yaw.shape[0]
    speed, wheelbase, limit = (scenario.vehicle.column(name, rows)[:, None]
                               for name in ("speed", "wheelbase", "max_steering"))
    rate = np.gradient(yaw, dt, axis=1) if yaw.shape[1] > 1 else np.zeros_like(yaw)
    bound = np.sin(limit)
    steering = np.arcsin(np.clip(wheelbase * rate / speed, -bound, bound))
    return np.clip(steering, -limit, limit)


def _minimum_final_time(scenario: Scenario) -> float:
    """Final time [s] when every vehicle is already in the goal: half a wheelbase of travel."""
    return float(np.max(0.5 * scenario.per_vehicle("wheelbase") / scenario.per_vehicle("speed")))


def _route_for(
    scenario: Scenario, name: str, pose: Pose, clearance: float, goal: Circle | None = None
) -> np.ndarray:
    """Shortest route for one vehicle into ``goal`` (default the scenario's), easing the
    clearance where it closes a gap or the goal."""
    margin = scenario.obstacle_margin
    # Retry with less clearance: the extra clearance is a nicety, the margin is a constraint.
    attempts = [clearance * share for share in (1.0, 0.5, 0.25, 0.1)] + [min(clearance, 0.01)]
    for attempt in attempts:
        try:
            return shortest_route(
                (pose.x, pose.y), goal or scenario.goal, scenario.obstacles, margin + attempt
            )
        except NoRouteError:
            continue
    raise NoRouteError(
        name, f"{name}: no collision-free route to the goal (enclosed by obstacles?)"
    )


#: Angle step [rad] of the start turn of :func:`_turning_route`.
_TURN_STEP = math.radians(2.0)

#: The start turn's radius, in tightest-turn radii: some room for the optimiser.
_TURN_SLACK = 1.25


def _turning_route(
    scenario: Scenario, name: str, pose: Pose, clearance: float, goal: Circle | None = None
) -> np.ndarray:
    """The route from ``pose`` that first turns on a circle (:data:`_TURN_SLACK` x the
    tightest radius) until it heads for the next point of the shortest route, then follows
    the shortest route from there. Falls back to the plain route where the arc would come
    within ``obstacle_margin + clearance`` of an obstacle. ``goal``: where the route ends
    (default the scenario's goal)."""
    route = _route_for(scenario, name, pose, clearance, goal)
    if len(route) < 2:
        return route
    vehicle = scenario.limits(name)
    radius = _TURN_SLACK * vehicle.wheelbase / max(math.sin(vehicle.max_steering), 1e-6)
    target = route[1]
    bearing = math.atan2(target[1] - pose.y, target[0] - pose.x)
    side = 1.0 if math.remainder(bearing - pose.yaw, 2.0 * math.pi) >= 0.0 else -1.0
    centre = np.array([pose.x - side * radius * math.sin(pose.yaw),
                       pose.y + side * radius * math.cos(pose.yaw)])
    points, heading = [np.array([pose.x, pose.y])], pose.yaw
    for _ in range(int(2.0 * math.pi / _TURN_STEP)):
        here = points[-1]
        to_target = math.atan2(target[1] - here[1], target[0] - here[0])
        if abs(math.remainder(to_target - heading, 2.0 * math.pi)) <= _TURN_STEP:
            break
        heading += side * _TURN_STEP
        points.append(centre + radius * np.array([side * math.sin(heading),
                                                  -side * math.cos(heading)]))
    else:
        return route  # the target is inside the turning circle
    if len(points) == 1:
        return route
    arc = np.array(points)
    limits = np.array([o.radius + scenario.obstacle_margin + clearance
                       for o in scenario.obstacles])
    if len(limits):
        centres = np.array([[o.x, o.y] for o in scenario.obstacles])
        gaps = np.hypot(arc[:, None, 0] - centres[None, :, 0],
                        arc[:, None, 1] - centres[None, :, 1])
        if (gaps < limits[None, :]).any():
            return route
    end = Pose(float(arc[-1, 0]), float(arc[-1, 1]), heading)
    try:
        rest = _route_for(scenario, name, end, clearance, goal)
    except NoRouteError:
        return route
    return np.concatenate([arc, rest[1:]])


def _guess_ends(scenario: Scenario, targets: Sequence[Circle] | None) -> list[Circle]:
    """Per vehicle, the circle its guess ends in: its ``targets`` entry, else the goal."""
    return list(targets) if targets is not None else [scenario.goal] * scenario.vehicle_count


def route_guess(
    scenario: Scenario, nodes: int | None = None, *, clearance: float | None = None,
    fractions: Sequence[float] = (), tuning: Tuning = DEFAULT_TUNING,
    targets: Sequence[Circle] | None = None,
) -> InitialGuess:
    """Every vehicle on its shortest collision-free route to the goal, at a constant pace.

    The route keeps ``obstacle_margin + clearance`` from every obstacle (less if that closes
    the only way through). Nodes are equally spaced in arc length and share the time grid
    [0, tf], with tf = ``tuning.guess_time_factor`` (1.05) x the longest route / V; a vehicle
    with a shorter route simply moves slower. A vehicle that starts in the goal stays at its
    start. On a graded mesh (``fractions``, a far goal) the route first turns from the start
    yaw on a circle, the yaw is the route's heading and tf ``graded_guess_time_factor`` (1)
    x the longest route / V.

    Args:
        scenario: the problem.
        nodes: number of nodes N (>= 2); default ``scenario.nodes``.
        clearance: preferred extra distance [m] beyond each obstacle radius + margin
            (default ``tuning.route_clearance``).
        fractions: node times as fractions of tf (a graded mesh); default evenly spaced.
        tuning: the planner's :class:`~.tuning.Tuning`.
        targets: per vehicle, the circle its route ends in instead of the goal (its goal
            slot, :func:`~.fleet.slot_targets`); default the goal for all.

    Raises:
        NoRouteError: a vehicle cannot reach the goal; the message and ``vehicle`` name it.
    """
    count = scenario.nodes if nodes is None else nodes
    # On a graded mesh (a far goal) the first nodes are dense enough to resolve the turn
    # from the start yaw onto the route, so the guess makes that turn instead of sliding
    # along the route while its yaw catches up. Its yaw is then the route's own heading (a
    # ramp from the start yaw over a quarter of the route pointed the guess up to 21 degrees
    # off its straight over the first 75 m of a 300 m route) and its pace the full speed.
    graded = len(fractions) > 0
    plan_route = _turning_route if graded else _route_for
    if clearance is None:
        clearance = tuning.route_clearance
    ends = _guess_ends(scenario, targets)
    routes = [
        plan_route(scenario, name, pose, clearance, end)
        for name, pose, end in zip(scenario.vehicle_names, scenario.starts, ends, strict=True)
    ]
    final_time = _route_final_time(scenario, [route_length(r) for r in routes],
                                   tuning.graded_guess_time_factor if graded
                                   else tuning.guess_time_factor)
    xs, ys, yaws = [], [], []
    for v, (route, pose) in enumerate(zip(routes, scenario.starts, strict=True)):
        x, y, s = _resample(route, count, fractions)
        xs.append(x)
        ys.append(y)
        yaws.append(_route_yaw(route, s, pose.yaw, scenario.vehicle.of(v).wheelbase,
                               ramp=not graded))
    return node_guess(scenario, final_time, xs, ys, yaws, "route", fractions)


def route_length(route: np.ndarray) -> float:
    """Length [m] of a polyline (K, 2)."""
    return float(np.hypot(*np.diff(route, axis=0).T).sum())


def _route_final_time(scenario: Scenario, lengths: Sequence[float], factor: float) -> float:
    """The guess's shared final time [s]: the slowest arrival (each vehicle's route, one
    per vehicle, at its full speed), times ``factor`` for the margin turning costs."""
    return max(factor * _longest_drive(scenario, lengths), _minimum_final_time(scenario))


def _longest_drive(scenario: Scenario, lengths: Sequence[float]) -> float:
    """The longest time [s] a vehicle needs for its distance ``lengths[v]`` [m] at full speed."""
    speeds = scenario.vehicle.column("speed", len(lengths))
    return float(np.max(np.asarray(lengths, dtype=float) / speeds)) if len(lengths) else 0.0


def node_guess(
    scenario: Scenario, final_time: float, x: Sequence[np.ndarray], y: Sequence[np.ndarray],
    yaw: Sequence[np.ndarray], label: str, fractions: Sequence[float] = (),
) -> InitialGuess:
    """An :class:`InitialGuess` from node positions and headings (one row per vehicle), with
    the steering that gives the headings' rates; nodes at ``fractions`` of tf if given."""
    yaws = np.array(yaw)
    # np.gradient takes a scalar spacing or the node times themselves.
    dt = final_time * np.asarray(fractions) if len(fractions) else (
        final_time / (yaws.shape[1] - 1))
    return InitialGuess(
        final_time=final_time,
        x=np.array(x),
        y=np.array(y),
        yaw=yaws,
        steering=_steering(yaws, dt, scenario),
        label=label,
        fractions=tuple(fractions),
    )


def straight_guess(
    scenario: Scenario, nodes: int | None = None, fractions: Sequence[float] = (),
    targets: Sequence[Circle] | None = None,
) -> InitialGuess:
    """Every vehicle on the straight line from its start to the goal centre (to its
    ``targets`` circle's centre if given), steering 0.

    tf is the longest distance / V. Yaw is the bearing to the goal (taken within pi of the start
    yaw), except at node 0, which keeps the start yaw to match the start constraint.

    Args:
        scenario: the problem.
        nodes: number of nodes N (>= 2); default ``scenario.nodes``.
        fractions: node times as fractions of tf (a graded mesh); default evenly spaced.
        targets: per vehicle, the circle whose centre it drives to (its goal slot,
            :func:`~.fleet.slot_targets`); default the goal for all.
    """
    count = scenario.nodes if nodes is None else nodes
    ends = _guess_ends(scenario, targets)
    share = np.asarray(fractions, dtype=float) if len(fractions) else np.linspace(0.0, 1.0, count)
    xs, ys, yaws, distances = [], [], [], []
    for pose, end in zip(scenario.starts, ends, strict=True):
        goal = np.array([end.x, end.y])
        start = np.array([pose.x, pose.y])
        delta = goal - start
        distances.append(float(np.hypot(*delta)))
        xs.append(start[0] + share * delta[0])
        ys.append(start[1] + share * delta[1])
        if distances[-1] > 0.0:
            bearing = math.atan2(delta[1], delta[0])
            bearing += 2.0 * math.pi * round((pose.yaw - bearing) / (2.0 * math.pi))
        else:
            bearing = pose.yaw
        yaw = np.full(count, bearing)
        yaw[0] = pose.yaw
        yaws.append(yaw)
    final_time = _longest_drive(scenario, distances)
    if final_time <= 0.0:
        final_time = _minimum_final_time(scenario)
    return InitialGuess(
        final_time=final_time,
        x=np.array(xs),
        y=np.array(ys),
        yaw=np.array(yaws),
        steering=np.zeros((scenario.vehicle_count, count)),
        label="straight",
        fractions=tuple(fractions),
    )
