"""The one parameter table: every scenario and node parameter, its type, default, range, unit
and description.

Everything that lists parameters comes from :data:`PARAMETERS`: the scenario's defaults and
range checks (:mod:`.scenario`), the scenario file's key check (a misspelt key is refused
naming the closest known one), and the ROS descriptors the nodes declare
(:mod:`.ros.params`), so ``ros2 param describe`` prints the same unit and range the CLI
enforces. The names are a contract: add, never rename.
"""

from __future__ import annotations

import difflib
import math
import reprlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

__all__ = [
    "COORDINATE_LIMIT",
    "MAX_NODES",
    "MAX_OBSTACLE_SPEED",
    "MAX_OBSTACLES",
    "MAX_PLAN_DURATION",
    "NODE_PARAMETERS",
    "PARAMETERS",
    "Parameter",
    "ParameterError",
    "check_number",
    "defaults",
    "markdown_table",
    "quoted",
    "shortened",
    "unknown_keys",
]

#: Largest coordinate magnitude accepted anywhere [m]: far beyond any ground vehicle's
#: mission, and small enough that squared distances stay exact in double precision.
COORDINATE_LIMIT = 1.0e6

#: Most collocation nodes a scenario may ask for: building the NLP grows with N (about 4 s
#: for two vehicles at 1025) and cannot be interrupted, so a mistyped N must not hang a node.
MAX_NODES = 1025

#: Fastest an obstacle may move [m/s]: faster than any ground vehicle the planner steers
#: (vehicle.speed <= 100 m/s), and a typo of 1e3 is refused rather than planned around.
MAX_OBSTACLE_SPEED = 100.0

#: Most obstacles a scenario may hold; the route guess cannot be interrupted, so a world of
#: thousands of markers is refused with a clear error rather than planned.
MAX_OBSTACLES = 500

#: Longest plan a scenario may need [s] (about 116 days). A published pose is stamped with
#: the plan's start plus its time, and ``builtin_interfaces/Time`` holds seconds in an int32,
#: which ends on 2038-01-19: beyond, a stamp wraps to 1901 without a word. 1e7 s keeps every
#: stamp valid until late 2037 and is far beyond any mission (1e6 m at 0.1 m/s).
MAX_PLAN_DURATION = 1.0e7

_INT_MAX = 2**31 - 1

#: Longest quotation of a value in an error message [characters]: a rejected value may be a
#: list of thousands of numbers, or a tree a few YAML aliases expand to gigabytes, whose whole
#: repr would be the message.
QUOTE_LIMIT = 240

_QUOTER = reprlib.Repr()
_QUOTER.maxlevel = 4
_QUOTER.maxlist = _QUOTER.maxtuple = _QUOTER.maxset = _QUOTER.maxdict = 16  # a 16-fleet
_QUOTER.maxstring = _QUOTER.maxother = QUOTE_LIMIT
_QUOTER.maxlong = 40


def quoted(value: Any) -> str:
    """``repr(value)`` for an error message, at most :data:`QUOTE_LIMIT` characters, made
    without building the whole repr (long lists, deep nesting and long strings elided with
    ``...``). Every message that quotes a value goes through this."""
    return shortened(_QUOTER.repr(value))


def shortened(text: str) -> str:
    """``text`` cut to :data:`QUOTE_LIMIT` characters (ending ``...`` when cut): for quoted
    text that is not a value of ours, such as a YAML parser's message."""
    return text if len(text) <= QUOTE_LIMIT else text[: QUOTE_LIMIT - 3] + "..."


class ParameterError(ValueError):
    """A parameter is missing, malformed or out of range.

    Attributes:
        field: the dotted parameter name, e.g. ``"goal.radius"`` (with an index or vehicle
            where it is one element, e.g. ``"obstacles.x[2]"``).
        value: the rejected value, as given.
        reason: why, e.g. ``"must be > 0"``.
        obstacle: the index of the obstacle the value collides with, when that is the reason
            (a start or the goal inside an obstacle), else None.
    """

    def __init__(self, field: str, value: Any, reason: str, obstacle: int | None = None) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        self.obstacle = obstacle
        super().__init__(f"invalid parameter '{field}' = {quoted(value)}: {reason}")


@dataclass(frozen=True)
class Parameter:
    """One row of the table.

    Attributes:
        name: dotted ROS parameter name.
        kind: ``double``, ``integer``, ``bool``, ``string``, ``double_array`` or
            ``string_array`` (an array's range applies to each element).
        default: value when not given; None for a required parameter.
        unit: SI unit, ``""`` for a pure number or a name.
        description: one sentence for ``ros2 param describe``.
        low, high: inclusive range, or None for no bound (numbers are always finite).
        low_open: the low bound itself is refused (``> low``).
        zero_off: 0 is accepted too, below ``low`` (it means "off").
        choices: the allowed strings, for a string parameter with a closed vocabulary.
        node: None for a scenario parameter, else the node that alone declares it
            (``"planner"`` or ``"simulator"``).
        read_only: fixed at start-up (topics are made from it).
        per_vehicle: a ``double`` that may also be a list with one value per vehicle.
    """

    name: str
    kind: str
    default: Any
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    zero_off: bool = False
    choices: tuple[str, ...] = ()
    node: str | None = None
    read_only: bool = False
    per_vehicle: bool = False

    @property
    def required(self) -> bool:
        return self.default is None

    @property
    def constraint(self) -> str:
        """The range as a sentence, e.g. ``"> 0 and <= 1e+06 [m]"`` ('' when unbounded)."""
        parts = []
        if self.choices:
            parts.append("one of " + ", ".join(self.choices))
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"<= {self.high:g}")
        text = ("0 or " if self.zero_off else "") + " and ".join(parts)
        return f"{text} [{self.unit}]" if text and self.unit else text


def _coordinate(name: str, description: str, array: bool = True,
                required: bool = False) -> Parameter:
    default = None if required else []
    return Parameter(name, "double_array" if array else "double", default if array else None,
                     "m", description, low=-COORDINATE_LIMIT, high=COORDINATE_LIMIT)


_PER_VEHICLE = "; one value for every vehicle or a list with one per vehicle"

_SCENARIO = (
    Parameter("vehicles", "string_array", None, "",
              "vehicle names, in order; ROS topics are /<name>/...", read_only=True),
    _coordinate("start.x", "start x of each vehicle", required=True),
    _coordinate("start.y", "start y of each vehicle", required=True),
    Parameter("start.yaw", "double_array", None, "rad",
              "start yaw of each vehicle, counter-clockwise from +x (REP-103)",
              low=-1.0e3, high=1.0e3),
    Parameter("vehicle.speed", "double", 0.2, "m/s",
              "commanded speed V; the ground speed is V cos(steering)" + _PER_VEHICLE,
              low=1.0e-3, high=100.0, per_vehicle=True),
    Parameter("vehicle.wheelbase", "double", 2.0, "m",
              "distance L between the axles" + _PER_VEHICLE, low=1.0e-2, high=100.0,
              per_vehicle=True),
    Parameter("vehicle.max_steering", "double", math.pi / 2, "rad",
              "largest steering magnitude" + _PER_VEHICLE, low=0.0, high=math.pi / 2,
              low_open=True, per_vehicle=True),
    _coordinate("goal.x", "goal circle centre x", array=False),
    _coordinate("goal.y", "goal circle centre y", array=False),
    Parameter("goal.radius", "double", 1.0, "m", "goal circle radius: every vehicle ends in it",
              low=0.0, high=COORDINATE_LIMIT, low_open=True),
    _coordinate("obstacles.x", "obstacle centres x; [] or omitted means none"),
    _coordinate("obstacles.y", "obstacle centres y; [] or omitted means none"),
    Parameter("obstacles.radius", "double_array", [], "m",
              "obstacle radii; [] or omitted means none", low=0.0, high=COORDINATE_LIMIT,
              low_open=True),
    Parameter("obstacles.vx", "double_array", [], "m/s",
              "obstacle velocities x (the centres are where they are at time 0); [] or "
              "omitted means all stand still", low=-MAX_OBSTACLE_SPEED, high=MAX_OBSTACLE_SPEED),
    Parameter("obstacles.vy", "double_array", [], "m/s",
              "obstacle velocities y; [] or omitted means all stand still",
              low=-MAX_OBSTACLE_SPEED, high=MAX_OBSTACLE_SPEED),
    Parameter("min_separation", "double", 2.25, "m",
              "smallest allowed centre distance between two vehicles", low=0.0, high=1.0e3),
    Parameter("separation_release_radius", "double", 0.0, "m",
              "no separation constraint while a vehicle is this close to the goal centre "
              "(the paper: 5; 0 keeps it everywhere)", low=0.0, high=COORDINATE_LIMIT),
    Parameter("obstacle_margin", "double", 0.0, "m", "extra clearance added to every obstacle "
              "radius", low=0.0, high=1.0e3),
    Parameter("collocation.nodes", "integer", 65, "",
              "collocation nodes N per vehicle", low=3, high=MAX_NODES),
    Parameter("collocation.method", "string", "hermite_simpson", "",
              "transcription: hermite_simpson (on collocation.nodes nodes) or radau (on "
              "collocation.segments segments of collocation.degree)",
              choices=("hermite_simpson", "radau")),
    Parameter("collocation.segments", "integer", 16, "",
              "Radau segments K (unused by hermite_simpson)", low=1, high=128),
    Parameter("collocation.degree", "integer", 3, "",
              "Radau state polynomial degree d per segment; K d + 1 state points at most "
              "MAX_NODES", low=1, high=9),
    Parameter("weights.time", "double", 1.0, "1/s", "alpha1: weight on the final time",
              low=0.0, high=1.0e9),
    Parameter("weights.goal", "double", 0.0, "1/m^2",
              "alpha2: weight on the squared final distance to the goal centre",
              low=0.0, high=1.0e9),
    Parameter("weights.control", "double", 0.0, "1/rad^2",
              "alpha3: weight on the squared steering change between nodes",
              low=0.0, high=1.0e9),
    Parameter("weights.penalty", "double", 0.0, "m^2",
              "beta: inverse-square penalty on clearances below their limit",
              low=0.0, high=1.0e9),
    Parameter("max_solve_time", "double", 120.0, "s", "wall-clock limit of one plan",
              low=0.0, high=86400.0, low_open=True),
    Parameter("solver.max_iterations", "integer", 3000, "",
              "Ipopt iterations per plan, all solves together", low=1, high=_INT_MAX),
    Parameter("solver.tolerance", "double", 1.0e-8, "", "Ipopt convergence tolerance",
              low=0.0, high=1.0, low_open=True),
    Parameter("solver.initial_guess", "string", "best", "",
              "best: screen the route and the straight line and keep the better; route; "
              "straight", choices=("best", "route", "straight")),
    Parameter("solver.verify", "bool", True, "",
              "replay every plan and tighten margins until the simulation passes"),
    Parameter("frame_id", "string", "map", "", "frame of every pose, path and marker"),
)

#: Node-only parameters (the scenario file may carry them; the core ignores them).
NODE_PARAMETERS = (
    Parameter("pose_timeout", "double", 2.0, "s",
              "a vehicle's pose older than this is stale: plan calls are refused naming it; "
              "0 = poses never go stale", low=0.0, high=3600.0, node="planner"),
    Parameter("rate", "double", 10.0, "Hz", "pose publication rate", low=0.01, high=1000.0,
              node="simulator"),
    Parameter("time_scale", "double", 1.0, "", "simulated seconds per wall-clock second",
              low=0.0, high=1000.0, low_open=True, node="simulator"),
    Parameter("autostart", "bool", True, "",
              "configure and activate the managed (lifecycle) node at start-up; false: it "
              "waits unconfigured for change_state", node="planner", read_only=True),
    Parameter("replan_period", "double", 0.0, "s",
              "receding horizon: replan from the live poses this often (wall clock), warm, "
              "while a plan is being followed; 0 = off. At least 0.05 s: a replan takes "
              "about 0.1 s, and faster ticks would only be skipped while loading the "
              "executor that serves cancels and poses", low=0.05, high=3600.0, zero_off=True,
              node="planner"),
    Parameter("result_timeout", "double", 60.0, "s",
              "how long the answer of a PlanPaths goal stays available to get_result after "
              "the goal ended (rclpy's default, 900 s, keeps about 0.85 MB per goal)",
              low=1.0, high=86400.0, node="planner", read_only=True),
    Parameter("disturbance.seed", "integer", 0, "",
              "seed of the simulator's one random generator (a run is reproducible)",
              low=0, high=_INT_MAX, node="simulator"),
    Parameter("disturbance.steering_bias", "double", 0.0, "rad",
              "added to every commanded steering angle", low=-0.5, high=0.5, node="simulator"),
    Parameter("disturbance.steering_noise", "double", 0.0, "rad",
              "standard deviation of a steering error drawn at every stream point, "
              "interpolated as the stream is (linear; a Radau stream: quintic)", low=0.0,
              high=0.5, node="simulator"),
    Parameter("disturbance.speed_scale_error", "double", 0.0, "",
              "the vehicles drive at speed * (1 + this)", low=-0.5, high=0.5,
              node="simulator"),
    Parameter("disturbance.position_noise", "double", 0.0, "m",
              "standard deviation of the noise on published pose positions", low=0.0,
              high=10.0, node="simulator"),
    Parameter("disturbance.yaw_noise", "double", 0.0, "rad",
              "standard deviation of the noise on published pose yaws", low=0.0, high=1.0,
              node="simulator"),
)

#: Every parameter by name: the scenario's first, then the nodes'.
PARAMETERS: dict[str, Parameter] = {p.name: p for p in (*_SCENARIO, *NODE_PARAMETERS)}


def scenario_parameters() -> dict[str, Parameter]:
    """The rows of the scenario (not node-only parameters)."""
    return {name: p for name, p in PARAMETERS.items() if p.node is None}


def node_parameters(node: str) -> dict[str, Parameter]:
    """The rows a node declares: the scenario's and its own."""
    return {name: p for name, p in PARAMETERS.items() if p.node in (None, node)}


def defaults(rows: Mapping[str, Parameter] | None = None) -> dict[str, Any]:
    """Name -> default (``[]`` for a required array, as ROS declares it unset)."""
    rows = scenario_parameters() if rows is None else rows
    return {name: ([] if p.default is None and p.kind.endswith("array") else p.default)
            for name, p in rows.items()}


def check_number(name: str, value: Any, label: str | None = None) -> float:
    """``value`` as a float if it is a finite number inside ``name``'s range.

    Args:
        name: the table row.
        value: the value (one element, for an array row).
        label: how to name it in the error (e.g. ``"obstacles.x[2]"``); default ``name``.

    Raises:
        ParameterError: not a number, not finite, or out of range (the reason says which).
    """
    row = PARAMETERS[name]
    label = label or name
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(label, value, "must be a number")
    if not math.isfinite(value):
        raise ParameterError(label, value, "must be finite")
    number = float(value)
    if row.zero_off and number == 0.0:
        return number
    low, high = row.low, row.high
    below = low is not None and (number < low or (row.low_open and number <= low))
    if below or (high is not None and number > high):
        raise ParameterError(label, value, f"must be {row.constraint}")
    return number


def unknown_keys(names: Iterable[str]) -> list[tuple[str, str | None]]:
    """The names the table does not know, each with the closest known name (or None)."""
    known = list(PARAMETERS)
    return [(name, next(iter(difflib.get_close_matches(name, known, n=1, cutoff=0.6)), None))
            for name in names if name not in PARAMETERS]


def markdown_table() -> str:
    """The table as Markdown (``docs/parameters.md`` is made from it by ``make docs``)."""
    lines = [
        "# Parameters",
        "",
        "Made by `python -m collocation_planner parameters` from",
        "`collocation_planner/parameters.py` (`make docs`); do not edit by hand.",
        "",
        "| name | node | type | default | range | unit | description |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in PARAMETERS.values():
        default = "required" if p.required else f"`{p.default!r}`"
        kind = f"{p.kind} or double_array" if p.per_vehicle else p.kind
        lines.append(f"| `{p.name}` | {p.node or 'both'} | {kind} | {default} | "
                     f"{p.constraint.replace(f' [{p.unit}]', '') if p.unit else p.constraint} "
                     f"| {p.unit} | {p.description} |")
    return "\n".join(lines) + "\n"
