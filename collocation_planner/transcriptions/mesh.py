"""Graded collocation meshes for far goals.

On evenly spaced nodes the interval grows with the distance to the goal: a goal 300 m away
at N = 65 gives ~4.7 m intervals, 1 km ~16 m. A car-like vehicle turns on a circle of
radius L / sin(max_steering) (2 m in the seed), so one interval then holds a whole turn: the
cubic cannot follow it, the dense re-simulation of the steering (verification) drifts off by
metres over the long straight that follows, and the chord margin c = V h / 4 inflates the
obstacles until gaps close. The NLP then converges to a plan that fails verification, or to
none ("infeasible"), however well it is scaled.

A ground vehicle's path to a far goal is mostly straight, and a straight line is exact on any
mesh. So the nodes are spread by need: :func:`mesh_fractions` puts them densely where the
route guess turns (at the start, at its corners) or passes obstacles, and lets the intervals
grow geometrically away from there. Node times are fractions of tf on the shared time grid;
each vehicle follows its route at a constant pace, so a fraction of tf is the same fraction
of its route. Near scenarios (evenly spaced intervals of at most the tuning's ``grade_above``)
keep the even mesh, and with it exactly the results they had.

A long interval still leaves the vehicle free to turn a lot inside it, and the coarse
screening optimum used that freedom to weave; :func:`turn_bounds` caps the heading change
over the intervals longer than ``long_interval`` turning radii.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from collocation_planner.guesses.initial import NoRouteError, _resample, _route_for, route_length
from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning

__all__ = ["interval_lengths", "mesh_fractions", "route_time", "turn_bounds",
           "turning_radius"]

# The mesh's thresholds are :class:`.tuning.Tuning`'s: ``grade_above`` (when a mesh is
# graded), ``mesh_fine`` / ``mesh_growth`` (its density), ``max_stretch`` and
# ``rescreen_stretch`` (the longest interval, in even ones), ``screen_chord_reach`` (intervals
# near obstacles), ``long_interval`` and ``max_long_interval_turn`` (the turn bound).
#
# Why the bounds: a long interval is exact on a straight line, but a small steering held
# over it turns the vehicle a lot, which the cubic cannot follow; on the coarse screen one
# interval held 32-57 % of tf before the stretch bound, and across 150 m intervals the coarse
# optimum weaved (its yaw swinging 50-100 degrees between nodes while the positions ran
# straight) until the long intervals' turns were bounded. An interval's obstacle rows keep
# its chord margin (a quarter of its travel) off every obstacle, so a long interval just
# past an obstacle field inflated it by metres: hence the chord floor (docs/performance.md,
# "Far goals").

#: Fixed-point steps of :func:`_floored` (each shrinks the error by 1 / stretch at
#: least, 1 / 1.5 at the tightest bound used).
_FLOOR_STEPS = 60

#: Samples of the normalised time on which the node density is integrated.
_SAMPLES = 4001

#: Node fractions are rounded to this, so that the same scenario gives the same shape (the
#: built NLP is cached by shape).
_DIGITS = 9


def turning_radius(scenario: Scenario) -> float:
    """The tightest turn the least agile vehicle can make, max of L / sin(max_steering) [m]."""
    return max(
        limits.wheelbase / max(math.sin(min(limits.max_steering, math.pi / 2)), 1e-6)
        for limits in (scenario.limits(v) for v in range(scenario.vehicle_count))
    )


def mesh_fractions(
    scenario: Scenario, nodes: int, stretch: float | None = None,
    chord_reach: float | None = None, tuning: Tuning = DEFAULT_TUNING,
) -> tuple[float, ...]:
    """Node times as fractions of tf for ``scenario`` at ``nodes`` nodes: () (evenly spaced)
    unless even intervals would be longer than ``tuning.grade_above`` turning radii, else a
    graded mesh (see the module docstring) with no interval longer than ``stretch`` even
    ones (default ``tuning.max_stretch``) and, with ``chord_reach`` (the first coarse
    screen's ``tuning.screen_chord_reach``), none near an obstacle longer than
    ``chord_reach`` times its distance to the obstacle's edge plus a turning radius.
    Deterministic; cached per arguments."""
    return _mesh_fractions(scenario, nodes,
                           tuning.max_stretch if stretch is None else stretch, chord_reach,
                           (tuning.grade_above, tuning.mesh_fine, tuning.mesh_growth),
                           tuning.route_clearance)


@functools.lru_cache(maxsize=64)
def _routes(
    scenario: Scenario, clearance: float
) -> tuple[tuple[np.ndarray, float], ...] | None:
    """Every vehicle's shortest route and start yaw [rad]; None if one has no route (the
    planner reports it, with the vehicle's name)."""
    try:
        return tuple((_route_for(scenario, name, pose, clearance), pose.yaw)
                     for name, pose in zip(scenario.vehicle_names, scenario.starts, strict=True))
    except NoRouteError:
        return None


def route_time(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> float | None:
    """The longest time [s] a vehicle takes along its shortest route at its speed (None: a
    vehicle has no route); a minimum-time plan takes about this long (the start turn and
    the goal's radius aside; the routes keep ``tuning.route_clearance``)."""
    routes = _routes(scenario, tuning.route_clearance)
    if routes is None:
        return None
    return max(route_length(route) / scenario.limits(v).speed
               for v, (route, _) in enumerate(routes))


def _longest_route(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> float | None:
    """Length [m] of the longest vehicle's route (None: a vehicle has none)."""
    routes = _routes(scenario, tuning.route_clearance)
    return None if routes is None else max(route_length(route) for route, _ in routes)


@functools.lru_cache(maxsize=64)
def _mesh_fractions(
    scenario: Scenario, nodes: int, stretch: float, chord_reach: float | None,
    grading: tuple[float, float, float], clearance: float,
) -> tuple[float, ...]:
    grade_above, fine, growth = grading
    radius = turning_radius(scenario)
    routes = _routes(scenario, clearance)
    if routes is None:
        return ()
    longest = max(route_length(route) for route, _ in routes)
    if longest / (nodes - 1) <= grade_above * radius:
        return ()
    sigma = np.linspace(0.0, 1.0, _SAMPLES)
    density = np.zeros(_SAMPLES)
    for route, yaw in routes:
        length = route_length(route)
        if length <= 0.0:
            continue
        distance = _feature_distance(scenario, route, yaw, radius)
        # Nodes per unit of normalised time: the route's length over the desired spacing.
        density = np.maximum(density, length / (fine * radius + growth * distance))
    if not density.max() > 0.0:
        return ()
    chord_density = (None if chord_reach is None
                     else _chord_density(scenario, routes, radius, nodes, chord_reach))
    density = _floored(density, sigma, stretch, chord_density)
    cumulative = np.concatenate(
        [[0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(sigma))]
    )
    fractions = np.interp(np.linspace(0.0, cumulative[-1], nodes), cumulative, sigma)
    fractions = np.round(fractions, _DIGITS)
    fractions[0], fractions[-1] = 0.0, 1.0
    if np.any(np.diff(fractions) <= 0.0):
        return ()
    return tuple(float(f) for f in fractions)


def _chord_density(
    scenario: Scenario, routes: tuple[tuple[np.ndarray, float], ...], radius: float,
    nodes: int, chord_reach: float,
) -> np.ndarray | None:
    """Per unit of the integrated density C: the least node density at each sample that
    keeps every vehicle's interval (its route's share, at its constant pace) within
    ``chord_reach`` times its distance [m] to the nearest obstacle edge plus a turning
    radius; None without obstacles."""
    if not scenario.obstacles:
        return None
    need = np.zeros(_SAMPLES)
    for route, _ in routes:
        length = route_length(route)
        if length <= 0.0:
            continue
        x, y, _ = _resample(route, _SAMPLES)
        distance = _obstacle_distance(scenario, x, y)
        # A density of a / (d + r) nodes per metre spaces the nodes geometrically, each
        # interval exp(1 / a) - 1 times the distance at its start (plus r) long.
        per_metre = math.log1p(chord_reach) / (distance + radius)
        need = np.maximum(need, length * per_metre / (nodes - 1))
    return need


def _floored(
    density: np.ndarray, sigma: np.ndarray, stretch: float, chord_density: np.ndarray | None
) -> np.ndarray:
    """``density`` raised to the least floor whose intervals are at most ``stretch`` times
    the evenly spaced one and, near obstacles, to ``chord_density`` times the integrated
    density C.

    Nodes are placed at equal steps of C, so an interval where the floor holds is
    C / ((N - 1) floor) long in normalised time: the floor must be at least C / stretch, and
    C grows with the floor (the chord floor likewise). The fixed point is a contraction
    (factor at most 1 / stretch at the chord floor's scale), so a few dozen steps settle it.
    """
    relative = np.zeros_like(density) if chord_density is None else chord_density

    def raised(total: float) -> np.ndarray:
        return np.maximum(np.maximum(density, total / stretch), total * relative)

    total = float(np.trapezoid(density, sigma))
    for _ in range(_FLOOR_STEPS):
        total = float(np.trapezoid(raised(total), sigma))
    return raised(total)


def _obstacle_distance(scenario: Scenario, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Distance [m] from each point ``x``, ``y`` to the nearest obstacle's edge (its radius
    plus the scenario's margin), 0 inside; inf without obstacles."""
    distance = np.full(np.shape(x), np.inf)
    for o in scenario.obstacles:
        edge = np.hypot(x - o.x, y - o.y) - (o.radius + scenario.obstacle_margin)
        distance = np.minimum(distance, np.maximum(edge, 0.0))
    return distance


def _feature_distance(
    scenario: Scenario, route: np.ndarray, yaw: float, radius: float
) -> np.ndarray:
    """Distance [m] from each sample along ``route`` (evenly spaced in arc length, as
    :data:`_SAMPLES`) to the nearest feature: the turn from the start yaw onto the route, a
    corner of the route (each as the arc a tightest turn through it takes), the goal or an
    obstacle."""
    x, y, s = _resample(route, _SAMPLES)
    legs = np.diff(route, axis=0)
    lengths = np.hypot(*legs.T)
    legs = legs[lengths > 0.0]
    arc = np.cumsum(lengths[lengths > 0.0])
    heading = np.arctan2(legs[:, 1], legs[:, 0])
    # The turns: from the start yaw onto the first leg, then at every corner.
    turns = np.abs(np.angle(np.exp(1j * np.diff(np.concatenate([[yaw], heading])))))
    at = np.concatenate([[0.0], arc[:-1]])
    # A corner's turn takes its arc half before, half after it; the start's all after.
    half = 0.5 * radius * turns + radius  # plus a radius to settle
    half[0] = radius * turns[0] + radius
    distance = np.full(_SAMPLES, np.inf)
    for where, reach in zip(at, half):
        distance = np.minimum(distance, np.maximum(np.abs(s - where) - reach, 0.0))
    # The goal: where the vehicles close in on each other (the separation binds).
    goal = scenario.goal
    edge = np.hypot(x - goal.x, y - goal.y) - goal.radius - scenario.min_separation
    distance = np.minimum(distance, np.maximum(edge - radius, 0.0))
    return np.minimum(distance, np.maximum(_obstacle_distance(scenario, x, y) - radius, 0.0))


def turn_bounds(
    scenario: Scenario, fractions: tuple[float, ...], tuning: Tuning = DEFAULT_TUNING
) -> tuple[float, ...]:
    """The largest heading change [rad] every vehicle may make over each interval of the
    graded mesh ``fractions`` (inf where unbounded): ``tuning.max_long_interval_turn`` over
    an interval longer than ``tuning.long_interval`` turning radii of travel along the longest
    route (the guess's pace), except the first, which holds the start turn. () for an even
    mesh, or when no interval is that long."""
    lengths = interval_lengths(scenario, fractions, tuning)
    reach = tuning.long_interval * turning_radius(scenario)
    bounds = [tuning.max_long_interval_turn if k > 0 and length > reach else math.inf
              for k, length in enumerate(lengths)]
    return tuple(bounds) if any(math.isfinite(b) for b in bounds) else ()


def interval_lengths(
    scenario: Scenario, fractions: tuple[float, ...], tuning: Tuning = DEFAULT_TUNING
) -> np.ndarray:
    """Travel [m] along the longest vehicle's route in each interval of the graded mesh
    ``fractions`` (the guess's constant pace); empty for an even mesh or without a route."""
    longest = _longest_route(scenario, tuning) if fractions else None
    return np.zeros(0) if longest is None else np.diff(fractions) * longest
