"""The validated, frozen description of one planning problem.

A scenario is read from a ROS 2 parameters file (the ``/**:`` -> ``ros__parameters`` section),
so the CLI, the planner node, the simulator node and the tests all see the same values. Every
length is in metres, every angle in radians, yaw per REP-103 (counter-clockwise from +x) and
steering positive to the left.

Validation happens once, here: anything that is not a finite, in-range value raises
:class:`ScenarioError`, which names the parameter and the offending value.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from collocation_planner.problem.packing import goal_packing_error
from collocation_planner.problem.parameters import (
    MAX_NODES,
    MAX_OBSTACLE_SPEED,
    MAX_OBSTACLES,
    MAX_PLAN_DURATION,
    PARAMETERS,
    ParameterError,
    check_number,
    defaults,
    quoted,
    scenario_parameters,
    shortened,
    unknown_keys,
)

__all__ = [
    "MAX_NODES",
    "MAX_OBSTACLES",
    "MAX_SCENARIO_BYTES",
    "MAX_YAML_ALIASES",
    "Circle",
    "Pose",
    "OBSTACLE_AXES",
    "VEHICLE_LIMITS",
    "Scenario",
    "ScenarioError",
    "SolverSettings",
    "VehicleParams",
    "Weights",
    "load_scenario",
    "scenario_from_parameters",
    "scenario_to_parameters",
]


#: The error every invalid scenario value raises (one class with the node parameters').
ScenarioError = ParameterError


@dataclass(frozen=True)
class Pose:
    """A planar pose: position ``x``, ``y`` [m] and ``yaw`` [rad], CCW from +x."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Circle:
    """A disc with centre ``x``, ``y`` [m] and ``radius`` [m].

    ``label`` names where an obstacle came from (e.g. ``"marker test/7"``) in error messages;
    it takes no part in comparisons. An obstacle may move at constant velocity ``vx``, ``vy``
    [m/s]: ``x``, ``y`` is then its centre at time 0 (of the scenario, of a plan: the start
    poses' time). The goal circle stands still.
    """

    x: float
    y: float
    radius: float
    label: str = field(default="", compare=False, repr=False)
    vx: float = 0.0
    vy: float = 0.0

    @property
    def name(self) -> str:
        return f" ({self.label})" if self.label else ""

    @property
    def moving(self) -> bool:
        return self.vx != 0.0 or self.vy != 0.0

    def at(self, time: float) -> Circle:
        """The same disc ``time`` [s] later (moved by its velocity), velocity kept."""
        if not self.moving:
            return self
        return dataclasses.replace(self, x=self.x + self.vx * time, y=self.y + self.vy * time)


#: An obstacle's parameters, as the table names them ``obstacles.<axis>``.
OBSTACLE_AXES = ("x", "y", "radius", "vx", "vy")

#: The per-vehicle kinematic limits, in the order of the parameter table.
VEHICLE_LIMITS = ("speed", "wheelbase", "max_steering")


@dataclass(frozen=True)
class VehicleParams:
    """Kinematic limits: one value for every vehicle, or a tuple with one per vehicle (a mixed
    fleet; the scenario checks the length).

    Attributes:
        speed: commanded speed V [m/s]; the ground speed is V cos(steering).
        wheelbase: distance L between the axles [m].
        max_steering: largest steering magnitude [rad], at most pi/2.
    """

    speed: float | tuple[float, ...] = 0.2
    wheelbase: float | tuple[float, ...] = 2.0
    max_steering: float | tuple[float, ...] = math.pi / 2

    @property
    def mixed(self) -> bool:
        """Some limit is given per vehicle."""
        return any(isinstance(getattr(self, n), tuple) for n in VEHICLE_LIMITS)

    def of(self, index: int) -> VehicleParams:
        """The limits of vehicle ``index`` alone, every field one number."""
        return VehicleParams(*(_element(getattr(self, n), index) for n in VEHICLE_LIMITS))

    def column(self, name: str, count: int) -> np.ndarray:
        """Limit ``name`` of each of ``count`` vehicles, shape (count,)."""
        return np.array([_element(getattr(self, name), i) for i in range(count)], dtype=float)

    @property
    def slowest(self) -> float:
        """The smallest speed in the fleet [m/s]."""
        return min(self.speed) if isinstance(self.speed, tuple) else self.speed


def _element(value: float | tuple[float, ...], index: int) -> float:
    return value[index] if isinstance(value, tuple) else value


@dataclass(frozen=True)
class Weights:
    """Cost weights, the paper's alpha1, alpha2, alpha3 and beta (all >= 0).

    Attributes:
        time: weight on the shared final time [1/s].
        goal: weight on the squared final distance to the goal centre [1/m^2].
        control: weight on the squared steering change between nodes [1/rad^2].
        penalty: inverse-square penalty weight on clearances below their limit [m^2].
    """

    time: float = 1.0
    goal: float = 0.0
    control: float = 0.0
    penalty: float = 0.0


@dataclass(frozen=True)
class SolverSettings:
    """How the NLP is solved.

    Attributes:
        max_iterations: Ipopt iteration limit.
        max_solve_time: wall-clock limit for one plan [s].
        tolerance: Ipopt convergence tolerance.
        initial_guess: ``"best"`` (solve from the route and straight-line guesses, keep the
            better), ``"route"`` (shortest route around the obstacles) or ``"straight"``.
        verify: re-simulate every plan and tighten the internal clearance margin until the
            simulated paths respect the obstacles and the separation.
    """

    max_iterations: int = 3000
    max_solve_time: float = 120.0
    tolerance: float = 1e-8
    initial_guess: str = "best"
    verify: bool = True


INITIAL_GUESSES = PARAMETERS["solver.initial_guess"].choices


@dataclass(frozen=True)
class Scenario:
    """Everything the planner needs to know about one problem.

    Attributes:
        vehicle_names: vehicle names, in order; ROS topics are ``/<name>/...``.
        starts: start pose of each vehicle, in the same order.
        vehicle: kinematic limits, shared or one per vehicle.
        goal: the shared goal circle; every vehicle must end inside it.
        obstacles: circular obstacles (at most :data:`MAX_OBSTACLES`).
        min_separation: smallest allowed centre distance between two vehicles [m].
        separation_release_radius: no separation constraint while a vehicle is this close to
            the goal centre [m] (the paper uses 5.0; 0.0 keeps it everywhere).
        obstacle_margin: extra clearance added to every obstacle radius [m].
        nodes: number of collocation nodes N (3 to :data:`MAX_NODES`) of Hermite-Simpson.
        method: the transcription, ``"hermite_simpson"`` (on ``nodes`` nodes) or ``"radau"``
            (``segments`` segments of degree ``degree``; see :attr:`collocation`).
        segments: Radau segments K (1 to 128; unused by Hermite-Simpson).
        degree: Radau state polynomial degree d (1 to 9; unused by Hermite-Simpson).
        weights: cost weights.
        solver: solver settings.
        frame_id: frame of every published pose.
    """

    vehicle_names: tuple[str, ...]
    starts: tuple[Pose, ...]
    goal: Circle
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    obstacles: tuple[Circle, ...] = ()
    min_separation: float = 2.25
    separation_release_radius: float = 0.0
    obstacle_margin: float = 0.0
    nodes: int = 65
    weights: Weights = field(default_factory=Weights)
    solver: SolverSettings = field(default_factory=SolverSettings)
    frame_id: str = "map"
    method: str = "hermite_simpson"
    segments: int = 16
    degree: int = 3

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def vehicle_count(self) -> int:
        return len(self.vehicle_names)

    def limits(self, vehicle: int | str) -> VehicleParams:
        """The kinematic limits of one vehicle, by index or name (an unknown name: the first
        vehicle's, so that a plan of a renamed vehicle can still be drawn)."""
        if isinstance(vehicle, str):
            names = self.vehicle_names
            vehicle = names.index(vehicle) if vehicle in names else 0
        return self.vehicle.of(vehicle)

    def per_vehicle(self, limit: str) -> np.ndarray:
        """Kinematic limit ``limit`` (``"speed"``, ``"wheelbase"``, ``"max_steering"``) of
        every vehicle, shape (vehicles,)."""
        return self.vehicle.column(limit, self.vehicle_count)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def with_starts(self, starts: Sequence[Pose]) -> Scenario:
        return self.replace(starts=tuple(starts))

    @property
    def collocation(self) -> Any:
        """The :class:`~.collocation_method.CollocationMethod` of ``method``, ``segments``
        and ``degree`` (the one place that validates them)."""
        # Imported here: collocation_method builds on this module.
        from collocation_planner.problem.collocation_method import CollocationMethod

        return CollocationMethod(self.method, self.segments, self.degree)


# ---------------------------------------------------------------------------------------------
# Validation
# ---------------------------------------------------------------------------------------------


def _validate(s: Scenario) -> None:
    if not s.vehicle_names:
        raise ScenarioError("vehicles", list(s.vehicle_names), "needs at least one vehicle")
    for name in s.vehicle_names:
        if not isinstance(name, str) or not name.isidentifier():
            raise ScenarioError(
                "vehicles", name, "each name must be a ROS name token (letters, digits, '_')"
            )
    if len(set(s.vehicle_names)) != len(s.vehicle_names):
        raise ScenarioError("vehicles", list(s.vehicle_names), "names must be unique")
    if len(s.starts) != len(s.vehicle_names):
        raise ScenarioError(
            "start",
            len(s.starts),
            f"needs one start pose per vehicle ({len(s.vehicle_names)})",
        )
    for name, pose in zip(s.vehicle_names, s.starts):
        for axis in ("x", "y", "yaw"):
            check_number(f"start.{axis}", getattr(pose, axis), f"start.{axis} ({name})")
    for axis in VEHICLE_LIMITS:
        value = getattr(s.vehicle, axis)
        if not isinstance(value, tuple):
            check_number(f"vehicle.{axis}", value)
            continue
        if len(value) != len(s.vehicle_names):
            raise ScenarioError(
                f"vehicle.{axis}", list(value),
                f"has {len(value)} entries for {len(s.vehicle_names)} vehicles "
                f"{list(s.vehicle_names)}: give one value, or one per vehicle",
            )
        for i, (name, v) in enumerate(zip(s.vehicle_names, value)):
            check_number(f"vehicle.{axis}", v, f"vehicle.{axis}[{i}] ({name})")
    for axis in ("x", "y", "radius"):
        check_number(f"goal.{axis}", getattr(s.goal, axis))
    if len(s.obstacles) > MAX_OBSTACLES:
        raise ScenarioError(
            "obstacles", len(s.obstacles),
            f"at most {MAX_OBSTACLES} obstacles can be planned around",
        )
    for i, obstacle in enumerate(s.obstacles):
        for axis in OBSTACLE_AXES:
            check_number(f"obstacles.{axis}", getattr(obstacle, axis), f"obstacles.{axis}[{i}]")
        speed = math.hypot(obstacle.vx, obstacle.vy)
        if speed > MAX_OBSTACLE_SPEED:
            raise ScenarioError(
                f"obstacles.vx[{i}], obstacles.vy[{i}]", (obstacle.vx, obstacle.vy),
                f"obstacle {i}{obstacle.name} moves at {speed:g} m/s, more than "
                f"{MAX_OBSTACLE_SPEED:g} m/s",
            )
    for name in ("min_separation", "separation_release_radius", "obstacle_margin"):
        check_number(name, getattr(s, name))
    _check_integer("collocation.nodes", s.nodes)
    for name in ("time", "goal", "control", "penalty"):
        check_number(f"weights.{name}", getattr(s.weights, name))
    if s.weights.time <= 0.0 and s.weights.goal <= 0.0:
        raise ScenarioError(
            "weights.time", s.weights.time, "weights.time or weights.goal must be > 0"
        )
    _check_integer("solver.max_iterations", s.solver.max_iterations)
    check_number("max_solve_time", s.solver.max_solve_time)
    check_number("solver.tolerance", s.solver.tolerance)
    if s.solver.initial_guess not in INITIAL_GUESSES:
        raise ScenarioError(
            "solver.initial_guess", s.solver.initial_guess, f"must be one of {INITIAL_GUESSES}"
        )
    if not isinstance(s.frame_id, str) or not s.frame_id:
        raise ScenarioError("frame_id", s.frame_id, "must be a non-empty string")
    _validate_method(s)
    _validate_world(s)


def _validate_method(s: Scenario) -> None:
    """Method name and sizes, checked by the method itself (names collocation.method,
    .segments or .degree); the sizes must be integers as given, not 3.0."""
    for name, value in (("collocation.segments", s.segments), ("collocation.degree", s.degree)):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(name, value, "must be an integer")
    s.collocation  # noqa: B018 - validates


def _check_integer(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(name, value, "must be an integer")
    check_number(name, value)


def _validate_world(s: Scenario) -> None:
    """Reject worlds that no plan can satisfy, naming the vehicle or obstacle at fault, or
    the goal radius a fleet provably cannot fit in (:mod:`.packing`)."""
    for name, pose in zip(s.vehicle_names, s.starts):
        for i, obstacle in enumerate(s.obstacles):
            limit = obstacle.radius + s.obstacle_margin
            if math.hypot(pose.x - obstacle.x, pose.y - obstacle.y) < limit:
                raise ScenarioError(
                    f"start ({name})",
                    (pose.x, pose.y),
                    f"starts inside obstacle {i}{obstacle.name} at ({obstacle.x}, {obstacle.y}) "
                    f"with radius {obstacle.radius} + margin {s.obstacle_margin}",
                    obstacle=i,
                )
    _validate_start_separation(s)
    _validate_duration(s)
    for i, obstacle in enumerate(s.obstacles):
        limit = obstacle.radius + s.obstacle_margin
        if math.hypot(s.goal.x - obstacle.x, s.goal.y - obstacle.y) + s.goal.radius <= limit:
            raise ScenarioError(
                "goal",
                (s.goal.x, s.goal.y, s.goal.radius),
                f"the whole goal circle lies inside obstacle {i}{obstacle.name} at "
                f"({obstacle.x}, {obstacle.y})",
                obstacle=i,
            )
    # After the obstacle checks: a goal inside an obstacle is named as such (GOAL_OCCUPIED).
    packing = goal_packing_error(s.vehicle_count, s.min_separation, s.goal.radius,
                                 s.separation_release_radius)
    if packing is not None:
        raise ScenarioError("goal.radius", s.goal.radius, packing)


def _validate_duration(s: Scenario) -> None:
    """Refuse a goal so far for a vehicle's speed that even the straight drive would outlast
    :data:`MAX_PLAN_DURATION` (its pose stamps would pass 2038, where ROS time ends)."""
    for index, (name, pose) in enumerate(zip(s.vehicle_names, s.starts)):
        distance = max(0.0, math.hypot(pose.x - s.goal.x, pose.y - s.goal.y) - s.goal.radius)
        speed = _element(s.vehicle.speed, index)
        if distance / speed > MAX_PLAN_DURATION:
            raise ScenarioError(
                f"goal, vehicle.speed ({name})", (s.goal.x, s.goal.y, speed),
                f"{name} is {distance:.6g} m from the goal circle: at {speed:g} m/s the plan "
                f"would last at least {distance / speed:.3g} s, more than the longest plan, "
                f"{MAX_PLAN_DURATION:g} s (its pose stamps must stay within ROS time, which "
                "ends in 2038); move goal.x, goal.y closer or raise vehicle.speed",
            )


def _validate_start_separation(s: Scenario) -> None:
    """Two starts closer than ``min_separation`` violate it at t = 0, whatever the solver does
    (unless one of them is within ``separation_release_radius`` of the goal, where the
    separation is not enforced)."""
    def released(pose: Pose) -> bool:
        return math.hypot(pose.x - s.goal.x, pose.y - s.goal.y) < s.separation_release_radius

    for i, (name_a, a) in enumerate(zip(s.vehicle_names, s.starts)):
        for name_b, b in zip(s.vehicle_names[i + 1:], s.starts[i + 1:]):
            distance = math.hypot(a.x - b.x, a.y - b.y)
            if distance < s.min_separation and not (released(a) or released(b)):
                raise ScenarioError(
                    f"start ({name_a}, {name_b})",
                    ((a.x, a.y), (b.x, b.y)),
                    f"the starts are {distance:.3f} m apart, closer than min_separation = "
                    f"{s.min_separation} m: no plan can keep the separation at t = 0",
                )


# ---------------------------------------------------------------------------------------------
# Parameters <-> Scenario
# ---------------------------------------------------------------------------------------------

#: Dotted ROS parameter name -> default value, from the parameter table
#: (:mod:`.parameters`). Obstacle arrays default to empty, meaning "no obstacles".
PARAMETER_DEFAULTS: dict[str, Any] = defaults()

REQUIRED_PARAMETERS = tuple(name for name, p in scenario_parameters().items() if p.required)


def flatten_parameters(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested ``{"goal": {"x": 1}}`` -> dotted ``{"goal.x": 1}``, as ROS names parameters."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            flat.update(flatten_parameters(value, prefix=f"{name}."))
        else:
            flat[name] = value
    return flat


def _number_list(params: Mapping[str, Any], name: str) -> list[float]:
    value = params.get(name, PARAMETER_DEFAULTS[name])
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ScenarioError(name, value, "must be a list of numbers")
    return [check_number(name, v, f"{name}[{i}]") for i, v in enumerate(value)]


def _per_vehicle(params: Mapping[str, Any], name: str) -> Any:
    """One value, or a tuple of one per vehicle (a list in the file)."""
    value = _get(params, name)
    if isinstance(value, Sequence) and not isinstance(value, str):
        return tuple(value)
    return value


def _get(params: Mapping[str, Any], name: str) -> Any:
    return params.get(name, PARAMETER_DEFAULTS[name])


def scenario_from_parameters(parameters: Mapping[str, Any]) -> Scenario:
    """Build a validated scenario from ROS parameters, nested or dotted.

    Raises:
        ScenarioError: naming the first parameter that is missing or invalid.
    """
    params = flatten_parameters(parameters)
    # Names this module does not know (the simulator's rate, time_scale) share the file.
    for name in REQUIRED_PARAMETERS:
        if name not in params:
            raise ScenarioError(name, None, "is required")
    names = params["vehicles"]
    if isinstance(names, str):
        names = [names]
    if not isinstance(names, Sequence):
        raise ScenarioError("vehicles", names, "must be a list of names")
    names = list(names)
    columns = {axis: _number_list(params, f"start.{axis}") for axis in ("x", "y", "yaw")}
    for axis, values in columns.items():
        if len(values) != len(names):
            raise ScenarioError(
                f"start.{axis}",
                values,
                f"has {len(values)} entries for {len(names)} vehicles {names}",
            )
    obstacle_columns = {
        axis: _number_list(params, f"obstacles.{axis}") for axis in OBSTACLE_AXES
    }
    lengths = {axis: len(v) for axis, v in obstacle_columns.items()}
    count = lengths["x"]
    for axis in ("vx", "vy"):  # optional: [] means every obstacle stands still
        if not obstacle_columns[axis]:
            obstacle_columns[axis] = [0.0] * count
            lengths[axis] = count
    if len(set(lengths.values())) != 1:
        raise ScenarioError(
            "obstacles", lengths,
            "obstacles.x, obstacles.y, obstacles.radius (and obstacles.vx, obstacles.vy when "
            "given) differ in length (a running node takes a new obstacle count only when all "
            "are set in one SetParametersAtomically call; plain SetParameters sets them one "
            "at a time)",
        )
    nodes = _get(params, "collocation.nodes")
    if isinstance(nodes, float) and nodes.is_integer():
        nodes = int(nodes)
    iterations = _get(params, "solver.max_iterations")
    if isinstance(iterations, float) and iterations.is_integer():
        iterations = int(iterations)
    sizes = {name: _get(params, f"collocation.{name}") for name in ("segments", "degree")}
    sizes = {name: int(v) if isinstance(v, float) and v.is_integer() else v
             for name, v in sizes.items()}
    verify = _get(params, "solver.verify")
    if not isinstance(verify, bool):
        raise ScenarioError("solver.verify", verify, "must be true or false")
    return Scenario(
        vehicle_names=tuple(names),
        starts=tuple(
            Pose(x, y, yaw) for x, y, yaw in zip(columns["x"], columns["y"], columns["yaw"])
        ),
        vehicle=VehicleParams(*(_per_vehicle(params, f"vehicle.{n}") for n in VEHICLE_LIMITS)),
        goal=Circle(_get(params, "goal.x"), _get(params, "goal.y"), _get(params, "goal.radius")),
        obstacles=tuple(
            Circle(x, y, r, vx=vx, vy=vy)
            for x, y, r, vx, vy in zip(*(obstacle_columns[axis] for axis in OBSTACLE_AXES))
        ),
        min_separation=_get(params, "min_separation"),
        separation_release_radius=_get(params, "separation_release_radius"),
        obstacle_margin=_get(params, "obstacle_margin"),
        nodes=nodes,
        weights=Weights(
            time=_get(params, "weights.time"),
            goal=_get(params, "weights.goal"),
            control=_get(params, "weights.control"),
            penalty=_get(params, "weights.penalty"),
        ),
        solver=SolverSettings(
            max_iterations=iterations,
            max_solve_time=_get(params, "max_solve_time"),
            tolerance=_get(params, "solver.tolerance"),
            initial_guess=_get(params, "solver.initial_guess"),
            verify=verify,
        ),
        frame_id=_get(params, "frame_id"),
        method=_get(params, "collocation.method"),
        **sizes,
    )


def scenario_to_parameters(s: Scenario) -> dict[str, Any]:
    """The scenario as dotted ROS parameters (the inverse of :func:`scenario_from_parameters`)."""
    return {
        "vehicles": list(s.vehicle_names),
        "start.x": [p.x for p in s.starts],
        "start.y": [p.y for p in s.starts],
        "start.yaw": [p.yaw for p in s.starts],
        **{f"vehicle.{n}": _listed(getattr(s.vehicle, n)) for n in VEHICLE_LIMITS},
        "goal.x": s.goal.x,
        "goal.y": s.goal.y,
        "goal.radius": s.goal.radius,
        "obstacles.x": [o.x for o in s.obstacles],
        "obstacles.y": [o.y for o in s.obstacles],
        "obstacles.radius": [o.radius for o in s.obstacles],
        "obstacles.vx": [o.vx for o in s.obstacles],
        "obstacles.vy": [o.vy for o in s.obstacles],
        "min_separation": s.min_separation,
        "separation_release_radius": s.separation_release_radius,
        "obstacle_margin": s.obstacle_margin,
        "collocation.nodes": s.nodes,
        "collocation.method": s.method,
        "collocation.segments": s.segments,
        "collocation.degree": s.degree,
        "weights.time": s.weights.time,
        "weights.goal": s.weights.goal,
        "weights.control": s.weights.control,
        "weights.penalty": s.weights.penalty,
        "max_solve_time": s.solver.max_solve_time,
        "solver.max_iterations": s.solver.max_iterations,
        "solver.tolerance": s.solver.tolerance,
        "solver.initial_guess": s.solver.initial_guess,
        "solver.verify": s.solver.verify,
        "frame_id": s.frame_id,
    }


def _listed(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


#: Largest scenario file read [bytes]. The largest valid scenario is far below: 500 obstacles
#: (:data:`MAX_OBSTACLES`) and 64 vehicles, every number written with 17 digits, is about
#: 60 kB (the shipped ones are 0.9-2.1 kB); above this, a YAML parse takes seconds and memory
#: (a 100 MB file parsed for minutes).
MAX_SCENARIO_BYTES = 1 << 20
#: Most YAML aliases (``*name``) a scenario file may use. rcl refuses every alias in a node's
#: parameters file ("Will not support aliasing"), so a file that uses them serves the CLI
#: only; a few are allowed for hand-written files, while k aliases can expand a 1.5 kB file
#: to about 1.4**k values (a 1.4-1.8 kB file exhausted the memory).
MAX_YAML_ALIASES = 8


class _ScenarioLoader(yaml.SafeLoader):
    """PyYAML's safe loader that also refuses more than :data:`MAX_YAML_ALIASES` aliases and
    a key given twice in one mapping (PyYAML keeps the last silently)."""

    def __init__(self, text: str, path: str) -> None:
        super().__init__(text)
        self.path = path
        self.aliases = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_YAML_ALIASES:
                line = self.peek_event().start_mark.line + 1
                raise ScenarioError(
                    "file", self.path,
                    f"uses more than {MAX_YAML_ALIASES} YAML aliases (line {line}): a ROS 2 "
                    "parameters file may not use aliases at all (rcl refuses them)")
        return super().compose_node(parent, index)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        first_lines: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # "<<: *base" keys may be overridden, by YAML's merge rule
            key = self.construct_object(key_node, deep=deep)
            line = key_node.start_mark.line + 1
            try:
                first = first_lines.setdefault(key, line)
            except TypeError:
                continue  # an unhashable key: PyYAML's own error names it
            if first != line:
                raise ScenarioError(
                    "file", self.path,
                    f"gives the key {quoted(key)} twice in one mapping (lines {first} and "
                    f"{line}); give each key once")
        return super().construct_mapping(node, deep=deep)


def _read_text(path: str | Path) -> str:
    """The file's text, at most :data:`MAX_SCENARIO_BYTES` bytes of UTF-8."""
    try:
        with open(path, "rb") as file:
            data = file.read(MAX_SCENARIO_BYTES + 1)
    except OSError as error:
        raise ScenarioError("file", str(path), f"cannot be read ({error.strerror})") from None
    if len(data) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            "file", str(path),
            f"is larger than {MAX_SCENARIO_BYTES} bytes, far beyond any valid scenario")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(
            "file", str(path),
            f"is not UTF-8 text (byte 0x{data[error.start]:02x} at offset {error.start})"
        ) from None


def read_parameters_file(path: str | Path) -> dict[str, Any]:
    """The dotted parameters of a ROS 2 parameters file's ``/**`` section.

    Raises:
        ScenarioError: the file cannot be read, is above :data:`MAX_SCENARIO_BYTES`, is not
            UTF-8, uses more than :data:`MAX_YAML_ALIASES` aliases, gives a key twice or is
            not a ROS 2 parameters file.
    """
    loader = _ScenarioLoader(_read_text(path), str(path))
    try:
        document = loader.get_single_data()
    except yaml.YAMLError as error:
        raise ScenarioError(
            "file", str(path), f"is not valid YAML ({shortened(str(error))})") from None
    finally:
        loader.dispose()
    if not isinstance(document, Mapping):
        raise ScenarioError("file", str(path), "is not a ROS 2 parameters file")
    section = None
    for key in ("/**", "**"):
        if isinstance(document.get(key), Mapping):
            section = document[key]
            break
    if section is None and len(document) == 1:
        section = next(iter(document.values()))
    if not isinstance(section, Mapping) or not isinstance(section.get("ros__parameters"), Mapping):
        raise ScenarioError(
            "file", str(path), "needs a '/**:' section with 'ros__parameters' inside"
        )
    return flatten_parameters(section["ros__parameters"])


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario from a ROS 2 parameters file.

    Raises:
        ScenarioError: naming the parameter and value at fault, or a key the parameter table
            does not know (a misspelt key would otherwise be ignored silently), with the
            closest known name.
    """
    parameters = read_parameters_file(path)
    for name, closest in unknown_keys(parameters):
        hint = f"; did you mean '{closest}'?" if closest else ""
        raise ScenarioError(name, parameters[name], f"is not a known parameter{hint}")
    return scenario_from_parameters(parameters)
