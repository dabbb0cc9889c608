"""Seeded families of generated worlds: ``python -m collocation_planner worlds FAMILY``.

Every world is valid by construction: the starts keep clear of the obstacles and of each
other, the goal circle is clear of every obstacle and big enough for the fleet
(:mod:`collocation_planner.problem.packing`), the scenario's own validation accepts it, and
the route search of the guesses (:func:`collocation_planner.guesses.initial.shortest_route`)
finds a way from every start to the goal around the standing obstacles. A draw that fails
any of these is thrown away and the next one taken from the same random stream, so a world
is still a function of its family and seed alone.

World ``seed`` of a family is drawn from ``numpy.random.default_rng([family code, seed])``
(PCG64, the same stream on every machine) and every generated number is rounded (positions
and radii to 1 mm, angles to 0.1 mrad, speeds to 1 mm/s), so the files are byte-identical
everywhere. ``--seed S --count K`` makes the worlds of seeds S, S+1, ..., S+K-1.

Families (lengths in metres):

* ``cluttered``: 2-4 vehicles, 3-12 standing obstacles between them and a goal 20-100 m away.
* ``fleet``: 5-16 vehicles started in columns, in a block or scattered (in turn by seed),
  3-8 obstacles, goal 25-60 m away.
* ``far``: 1-3 vehicles, goal 100-1000 m away, 0-6 obstacles near the starts and the goal.
* ``moving``: a ``cluttered`` world of 2-3 vehicles with 1-3 obstacles moving at
  0.05-0.15 m/s across the straight line to the goal, timed to be there when the vehicles are
  (and at most 6 obstacles in all).
* ``mixed``: a ``cluttered`` world whose vehicles each have their own speed (0.15-0.3 m/s),
  wheelbase (1.5-2.5 m) and steering limit (1.1 rad to pi/2).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from collocation_planner.guesses.initial import NoRouteError, shortest_route
from collocation_planner.problem.packing import required_goal_radius
from collocation_planner.problem.scenario import (
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    VehicleParams,
    scenario_to_parameters,
)

__all__ = ["FAMILIES", "FLEET_LAYOUTS", "WorldError", "generate", "layout_of", "world",
           "write_world", "write_worlds"]

#: Family name -> the first number of its random stream (fixed: part of every world's name).
FAMILY_CODES = {"cluttered": 1, "fleet": 2, "far": 3, "moving": 4, "mixed": 5}
FAMILIES = tuple(FAMILY_CODES)

#: Start layouts of the ``fleet`` family, taken in turn by seed.
FLEET_LAYOUTS = ("columns", "block", "scattered")

#: Gap between two starts [m]: min_separation (2.25) plus room to turn away from each other.
START_SPACING = 3.0
#: Least gap between two obstacles [m], so that every channel between them is passable.
OBSTACLE_GAP = 3.0
#: Least gap between a start and an obstacle edge [m] (plus twice the turning radius).
START_CLEARANCE = 3.0
#: Least gap between the goal circle and an obstacle edge [m].
GOAL_CLEARANCE = 2.0
#: Clearance the reachability proof keeps from every obstacle edge [m].
ROUTE_CLEARANCE = 1.0
#: Draws of one world before giving up (none has been needed beyond a few).
MAX_DRAWS = 500

_MIN_SEPARATION = 2.25
_SPEED = 0.2
_WHEELBASE = 2.0


class WorldError(RuntimeError):
    """No valid world was drawn in :data:`MAX_DRAWS` tries (a generator bug, not bad luck)."""


class _Redraw(Exception):
    """This draw cannot be completed: take the next one."""


def _mm(value: float) -> float:
    """``value`` [m] rounded to 1 mm (and never -0.0), so that files are stable."""
    return round(float(value), 3) + 0.0


def _angle(value: float) -> float:
    """An angle [rad] wrapped to (-pi, pi] and rounded to 0.1 mrad."""
    wrapped = math.atan2(math.sin(value), math.cos(value))
    return round(wrapped, 4) + 0.0


@dataclass(frozen=True)
class _Frame:
    """Where a world lies: the fleet's centre at the origin, the goal ``distance`` [m] away
    in direction ``heading`` [rad]."""

    distance: float
    heading: float

    @property
    def goal_xy(self) -> np.ndarray:
        return self.distance * np.array([math.cos(self.heading), math.sin(self.heading)])

    def point(self, along: float, across: float) -> np.ndarray:
        """The point ``along`` [m] towards the goal and ``across`` [m] to its left."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        return np.array([along * c - across * s, along * s + across * c])


# ---------------------------------------------------------------------------------------------
# Starts
# ---------------------------------------------------------------------------------------------


def _grid(rows: int, columns: int, count: int, spacing_across: float,
          spacing_along: float) -> list[tuple[float, float]]:
    """(along, across) offsets of ``count`` slots of a rows x columns grid, centred."""
    slots = [(-r * spacing_along, (c - (columns - 1) / 2.0) * spacing_across)
             for r in range(rows) for c in range(columns)][:count]
    mean_along = sum(a for a, _ in slots) / len(slots)
    return [(a - mean_along, b) for a, b in slots]


def _scattered(rng: np.random.Generator, count: int) -> list[tuple[float, float]]:
    """``count`` offsets in a disc, every two at least :data:`START_SPACING` apart."""
    radius = START_SPACING * (0.9 * math.sqrt(count) + 0.5)
    points: list[tuple[float, float]] = []
    for _ in range(1000 * count):
        if len(points) == count:
            return points
        r, phi = radius * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        p = (r * math.cos(phi), r * math.sin(phi))
        if all(math.hypot(p[0] - q[0], p[1] - q[1]) >= START_SPACING for q in points):
            points.append(p)
    if len(points) < count:
        raise _Redraw
    return points


def _layout_offsets(rng: np.random.Generator, layout: str, count: int
                    ) -> list[tuple[float, float]]:
    """(along, across) start offsets [m] of a fleet in ``layout``."""
    if layout == "columns":
        # Side by side across the way to the goal, in one to three ranks.
        ranks = int(rng.integers(1, 4)) if count >= 6 else 1
        per_rank = math.ceil(count / ranks)
        return _grid(ranks, per_rank, count, START_SPACING, 4.0)
    if layout == "block":
        side = math.ceil(math.sqrt(count))
        return _grid(math.ceil(count / side), side, count, START_SPACING, START_SPACING)
    return _scattered(rng, count)


def _starts(rng: np.random.Generator, frame: _Frame, offsets: Sequence[tuple[float, float]],
            shared_heading: bool) -> tuple[Pose, ...]:
    """Start poses at ``offsets`` of ``frame``, headed towards the goal within 0.6 rad (one
    heading for the fleet if ``shared_heading``)."""
    common = frame.heading + rng.uniform(-0.6, 0.6)
    poses = []
    for along, across in offsets:
        x, y = frame.point(along, across)
        yaw = common if shared_heading else frame.heading + rng.uniform(-0.6, 0.6)
        poses.append(Pose(_mm(x), _mm(y), _angle(yaw)))
    return tuple(poses)


# ---------------------------------------------------------------------------------------------
# Obstacles
# ---------------------------------------------------------------------------------------------


def _clear_of(centre: np.ndarray, radius: float, starts: Sequence[Pose], goal: Circle,
              obstacles: Sequence[Circle], start_clearance: float) -> bool:
    """Whether a standing disc keeps its gaps to the starts, the goal and the obstacles."""
    if any(math.hypot(centre[0] - p.x, centre[1] - p.y) < radius + start_clearance
           for p in starts):
        return False
    if math.hypot(centre[0] - goal.x, centre[1] - goal.y) < radius + goal.radius + GOAL_CLEARANCE:
        return False
    return all(math.hypot(centre[0] - o.x, centre[1] - o.y) >= radius + o.radius + OBSTACLE_GAP
               for o in obstacles)


def _place_obstacles(rng: np.random.Generator, count: int, draw_centre: Callable[[], np.ndarray],
                     radii: tuple[float, float], starts: Sequence[Pose], goal: Circle,
                     start_clearance: float) -> tuple[Circle, ...]:
    """Up to ``count`` standing obstacles at centres ``draw_centre`` gives, radius uniform in
    ``radii`` [m]; one that finds no clear place in 50 draws is left out."""
    placed: list[Circle] = []
    for _ in range(count):
        for _ in range(50):
            centre, radius = draw_centre(), rng.uniform(*radii)
            if _clear_of(centre, radius, starts, goal, placed, start_clearance):
                placed.append(Circle(_mm(centre[0]), _mm(centre[1]), _mm(radius)))
                break
    return tuple(placed)


def _corridor(rng: np.random.Generator, frame: _Frame, width: float) -> Callable[[], np.ndarray]:
    """Centres between the starts and the goal, up to ``width`` [m] to either side."""
    def draw() -> np.ndarray:
        return frame.point(rng.uniform(0.12, 0.88) * frame.distance, rng.uniform(-width, width))
    return draw


def _ends(rng: np.random.Generator, frame: _Frame) -> Callable[[], np.ndarray]:
    """Centres within 10-45 m of the starts or of the goal (a far goal's obstacles)."""
    def draw() -> np.ndarray:
        along = rng.uniform(10.0, 45.0)
        if rng.uniform() < 0.5:
            along = frame.distance - along
        return frame.point(along, rng.uniform(-20.0, 20.0))
    return draw


def _moving_obstacles(rng: np.random.Generator, count: int, frame: _Frame, speed: float,
                      starts: Sequence[Pose], goal: Circle) -> tuple[Circle, ...]:
    """``count`` discs that cross the straight line to the goal where the fleet is when it
    gets there (at its speed ``speed`` [m/s]), never passing over a start in the fleet's
    first 30 s nor over the goal circle while the fleet could still be on its way."""
    moving: list[Circle] = []
    horizon = 3.0 * frame.distance / speed
    for _ in range(50 * count):
        if len(moving) == count:
            break
        fraction = rng.uniform(0.3, 0.7)
        crossing = frame.point(fraction * frame.distance, rng.uniform(-3.0, 3.0))
        at_time = fraction * frame.distance / speed
        direction = (frame.heading + math.pi / 2 + rng.uniform(-0.5, 0.5)
                     + math.pi * rng.integers(2))
        obstacle_speed, radius = rng.uniform(0.05, 0.15), rng.uniform(1.0, 2.0)
        velocity = obstacle_speed * np.array([math.cos(direction), math.sin(direction)])
        origin = crossing - velocity * at_time
        candidate = Circle(_mm(origin[0]), _mm(origin[1]), _mm(radius),
                           vx=_mm(velocity[0]), vy=_mm(velocity[1]))
        near_start = min(_closest_approach(candidate, (p.x, p.y), 30.0) for p in starts)
        near_goal = _closest_approach(candidate, (goal.x, goal.y), horizon)
        if (near_start >= radius + START_CLEARANCE
                and near_goal >= radius + goal.radius + GOAL_CLEARANCE):
            moving.append(candidate)
    if len(moving) < count:
        raise _Redraw
    return tuple(moving)


def _closest_approach(obstacle: Circle, point: tuple[float, float], until: float) -> float:
    """Least distance [m] between a moving obstacle's centre and ``point`` over [0, until] s."""
    dx, dy = obstacle.x - point[0], obstacle.y - point[1]
    speed2 = obstacle.vx ** 2 + obstacle.vy ** 2
    t = 0.0 if speed2 == 0.0 else min(max(-(dx * obstacle.vx + dy * obstacle.vy) / speed2, 0.0),
                                      until)
    return math.hypot(dx + obstacle.vx * t, dy + obstacle.vy * t)


# ---------------------------------------------------------------------------------------------
# Worlds
# ---------------------------------------------------------------------------------------------


def _goal_radius(rng: np.random.Generator, vehicles: int, turning: float = 0.0) -> float:
    """A goal radius [m] comfortably above the packing bound (and twice the largest turning
    radius ``turning`` [m], so that a vehicle that cannot stop can circle inside)."""
    needed = max(2.5, 1.4 * required_goal_radius(vehicles, _MIN_SEPARATION) + 1.0,
                 2.0 * turning + 0.5)
    return _mm(needed * rng.uniform(1.0, 1.2))


def _names(count: int) -> tuple[str, ...]:
    return tuple(f"rover{i + 1}" for i in range(count))


def _cluttered(rng: np.random.Generator, vehicles: tuple[int, int] = (2, 4),
               vehicle: VehicleParams | None = None) -> Scenario:
    count = int(rng.integers(vehicles[0], vehicles[1] + 1))
    frame = _Frame(rng.uniform(20.0, 100.0), rng.uniform(-math.pi, math.pi))
    vehicle = vehicle or VehicleParams(_SPEED, _WHEELBASE, math.pi / 2)
    turning = _largest_turning_radius(vehicle, count)
    starts = _starts(rng, frame, _scattered(rng, count), shared_heading=False)
    goal_xy = frame.goal_xy
    goal = Circle(_mm(goal_xy[0]), _mm(goal_xy[1]), _goal_radius(rng, count, turning))
    obstacles = _place_obstacles(
        rng, int(rng.integers(3, 13)), _corridor(rng, frame, max(6.0, 0.3 * frame.distance)),
        (1.0, 4.0), starts, goal, START_CLEARANCE + 2.0 * turning)
    return Scenario(_names(count), starts, goal, vehicle, obstacles)


def _largest_turning_radius(vehicle: VehicleParams, count: int) -> float:
    """The largest turning radius L / tan(steering) [m] in a fleet of ``count``."""
    radii = [vehicle.of(i).wheelbase / math.tan(vehicle.of(i).max_steering)
             for i in range(count)]
    return max(radii)


def _mixed_vehicles(rng: np.random.Generator, count: int) -> VehicleParams:
    return VehicleParams(
        tuple(_mm(rng.uniform(0.15, 0.3)) for _ in range(count)),
        tuple(_mm(rng.uniform(1.5, 2.5)) for _ in range(count)),
        tuple(round(float(rng.uniform(1.1, math.pi / 2)), 4) for _ in range(count)),
    )


def _mixed(rng: np.random.Generator) -> Scenario:
    count = int(rng.integers(2, 5))
    return _cluttered(rng, (count, count), _mixed_vehicles(rng, count))


def _moving(rng: np.random.Generator) -> Scenario:
    base = _cluttered(rng, (2, 3))
    frame = _Frame(math.hypot(base.goal.x, base.goal.y), math.atan2(base.goal.y, base.goal.x))
    moving = _moving_obstacles(rng, int(rng.integers(1, 4)), frame, _SPEED, base.starts,
                               base.goal)
    return base.replace(obstacles=base.obstacles[: max(0, 6 - len(moving))] + moving)


def _fleet(rng: np.random.Generator, layout: str) -> Scenario:
    count = int(rng.integers(5, 17))
    frame = _Frame(rng.uniform(25.0, 60.0), rng.uniform(-math.pi, math.pi))
    starts = _starts(rng, frame, _layout_offsets(rng, layout, count),
                     shared_heading=layout != "scattered")
    goal_xy = frame.goal_xy
    goal = Circle(_mm(goal_xy[0]), _mm(goal_xy[1]), _goal_radius(rng, count))
    obstacles = _place_obstacles(rng, int(rng.integers(3, 9)), _corridor(rng, frame, 12.0),
                                 (1.0, 3.5), starts, goal, START_CLEARANCE)
    return Scenario(_names(count), starts, goal, obstacles=obstacles)


def _far(rng: np.random.Generator) -> Scenario:
    count = int(rng.integers(1, 4))
    # Log-uniform: as many worlds at 100-300 m as at 300-1000 m.
    frame = _Frame(math.exp(rng.uniform(math.log(100.0), math.log(1000.0))),
                   rng.uniform(-math.pi, math.pi))
    starts = _starts(rng, frame, _scattered(rng, count), shared_heading=False)
    goal_xy = frame.goal_xy
    goal = Circle(_mm(goal_xy[0]), _mm(goal_xy[1]), _goal_radius(rng, count))
    obstacles = _place_obstacles(rng, int(rng.integers(0, 7)), _ends(rng, frame), (1.0, 4.0),
                                 starts, goal, START_CLEARANCE)
    return Scenario(_names(count), starts, goal, obstacles=obstacles)


def _reachable(scenario: Scenario) -> bool:
    """Whether the route search finds a way from every start into the goal around the
    standing obstacles (a moving one may be waited for: steering at pi/2 stands still)."""
    standing = [o for o in scenario.obstacles if not o.moving]
    try:
        for pose in scenario.starts:
            shortest_route((pose.x, pose.y), scenario.goal, standing,
                           scenario.obstacle_margin + ROUTE_CLEARANCE)
    except NoRouteError:
        return False
    return True


def _draw(family: str, rng: np.random.Generator, seed: int) -> Scenario:
    if family == "cluttered":
        return _cluttered(rng)
    if family == "fleet":
        return _fleet(rng, FLEET_LAYOUTS[seed % len(FLEET_LAYOUTS)])
    if family == "far":
        return _far(rng)
    if family == "moving":
        return _moving(rng)
    return _mixed(rng)


def world(family: str, seed: int) -> Scenario:
    """World ``seed`` of ``family`` (one of :data:`FAMILIES`): the same on every machine.

    Raises:
        ValueError: an unknown family.
        WorldError: no valid world in :data:`MAX_DRAWS` draws.
    """
    if family not in FAMILY_CODES:
        raise ValueError(f"unknown world family {family!r}: one of {', '.join(FAMILIES)}")
    rng = np.random.default_rng([FAMILY_CODES[family], int(seed)])
    for _ in range(MAX_DRAWS):
        try:
            scenario = _draw(family, rng, int(seed))
        except (ScenarioError, _Redraw):  # e.g. the scenario's own validation refused it
            continue
        if _reachable(scenario):
            return scenario
    raise WorldError(f"no valid {family} world for seed {seed} in {MAX_DRAWS} draws")


def generate(family: str, seed: int, count: int) -> list[Scenario]:
    """Worlds ``seed`` .. ``seed + count - 1`` of ``family``."""
    return [world(family, seed + k) for k in range(count)]


def layout_of(family: str, seed: int) -> str:
    """How the starts of world ``seed`` are laid out: a fleet layout, else ``"scattered"``."""
    return FLEET_LAYOUTS[seed % len(FLEET_LAYOUTS)] if family == "fleet" else "scattered"


def _nested(parameters: dict) -> dict:
    """Dotted parameter names -> the nested mapping a ROS 2 parameters file has."""
    tree: dict = {}
    for name, value in parameters.items():
        node = tree
        *parents, leaf = name.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def write_world(scenario: Scenario, path: Path, title: str) -> Path:
    """Write ``scenario`` as a ROS 2 parameters file (``/**:`` -> ``ros__parameters``) that
    :func:`collocation_planner.problem.scenario.load_scenario` reads back equal; ``title`` becomes
    its first comment line."""
    document = {"/**": {"ros__parameters": _nested(scenario_to_parameters(scenario))}}
    text = yaml.safe_dump(document, sort_keys=False, default_flow_style=None, width=100)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# {title}\n{text}", encoding="utf-8")
    return path


def write_worlds(family: str, seed: int, count: int, folder: Path) -> list[Path]:
    """Write worlds ``seed`` .. ``seed + count - 1`` of ``family`` to
    ``folder/<family>_<seed>.yaml``; the paths written."""
    paths = []
    for k in range(count):
        s = seed + k
        title = (f"Generated world: family {family}, seed {s} ({layout_of(family, s)} starts); "
                 f"python -m collocation_planner worlds {family} --seed {s} --count 1")
        paths.append(write_world(world(family, s), folder / f"{family}_{s}.yaml", title))
    return paths
