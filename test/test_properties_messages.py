"""Property-based (issue #5): random messages, scenario files, worlds and parameter changes
fed to the conversion and validation code give a valid result or the documented error
(ConversionError / ScenarioError naming a field, a refused SetParametersResult with a reason),
never another exception."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import pytest
import yaml
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped, Quaternion
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from rclpy.parameter import Parameter
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from collocation_planner.problem.parameters import NODE_PARAMETERS
from collocation_planner.problem.scenario import (
    MAX_OBSTACLES,
    PARAMETER_DEFAULTS,
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_parameters,
    scenario_to_parameters,
)
from collocation_planner.ros.conversions import (
    ConversionError,
    apply_markers,
    goal_from_msg,
    pose_from_msg,
    steering_from_msg,
    yaw_from_quaternion,
)
from collocation_planner.ros.params import validate_change
from collocation_planner.runtime.inputs import world_scenario

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

PLANNER_DEFAULTS = {p.name: p.default for p in NODE_PARAMETERS if p.node == "planner"}
CONFIG = Path(__file__).resolve().parent.parent / "config"
SEED = load_scenario(CONFIG / "seed_scenario.yaml").replace(nodes=21)
SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, 5e-324]),
)
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
small_int = st.integers(min_value=-3, max_value=3)


# -- poses and goals --------------------------------------------------------------------------


@st.composite
def pose_messages(draw: Any) -> PoseStamped:
    msg = PoseStamped()
    msg.pose.position.x = draw(any_float)
    msg.pose.position.y = draw(any_float)
    msg.pose.position.z = draw(any_float)
    msg.pose.orientation = Quaternion(x=draw(any_float), y=draw(any_float),
                                      z=draw(any_float), w=draw(any_float))
    return msg


@SETTINGS
@given(pose_messages())
def test_a_random_pose_is_a_planar_pose_or_a_conversion_error(msg: PoseStamped) -> None:
    try:
        pose = pose_from_msg(msg, "/rover1/pose")
    except ConversionError as error:
        event("refused")
        assert error.field in ("/rover1/pose pose.position", "/rover1/pose pose.orientation")
        assert repr(error.value) in str(error)
        return
    assert math.isfinite(pose.x) and math.isfinite(pose.y)
    assert -math.pi <= pose.yaw <= math.pi
    # Any positive scale of the quaternion is the same orientation (no overflow, no underflow
    # to a "zero" quaternion for representable ones).
    q = msg.pose.orientation
    for scale in (2.0**-500, 2.0**500):
        scaled = Quaternion(x=q.x * scale, y=q.y * scale, z=q.z * scale, w=q.w * scale)
        try:
            yaw = yaw_from_quaternion(scaled)
        except ConversionError:
            continue  # scaled out of range (to zero or to infinity)
        assert abs(math.remainder(yaw - pose.yaw, math.tau)) < 1e-6, (q, scale)


@SETTINGS
@given(pose_messages(), st.floats(min_value=1e-3, max_value=1e3))
def test_a_random_goal_pose_is_a_goal_circle_or_a_conversion_error(
    msg: PoseStamped, radius: float
) -> None:
    try:
        goal = goal_from_msg(msg, radius)
    except ConversionError as error:
        assert error.field == "/goal_pose pose.position"
        return
    assert math.isfinite(goal.x) and math.isfinite(goal.y) and goal.radius == radius


# -- markers ----------------------------------------------------------------------------------


@st.composite
def markers(draw: Any) -> Marker:
    marker = Marker(
        ns=draw(st.sampled_from(["", "obstacles", "user", "ünï"])),
        id=draw(small_int),
        type=draw(st.one_of(st.just(Marker.CYLINDER), st.integers(-1, 12))),
        action=draw(st.one_of(st.sampled_from([Marker.ADD, Marker.DELETE, Marker.DELETEALL]),
                              st.integers(-2, 6))),
    )
    marker.pose.position.x = draw(st.one_of(finite, any_float))
    marker.pose.position.y = draw(st.one_of(finite, any_float))
    marker.scale.x = draw(st.one_of(st.floats(0.0, 10.0), any_float))
    return marker


stores = st.dictionaries(
    st.tuples(st.sampled_from(["obstacles", "user"]), small_int),
    st.builds(Circle, finite, finite, st.floats(min_value=1e-3, max_value=50.0)),
    max_size=6,
)


def _valid_cylinder(marker: Marker) -> bool:
    p, d = marker.pose.position, marker.scale.x
    return math.isfinite(p.x) and math.isfinite(p.y) and math.isfinite(d) and d / 2.0 > 0.0


@SETTINGS
@given(stores, st.lists(markers(), max_size=12))
def test_random_markers_edit_the_obstacles_as_rviz_would_and_never_raise(
    store: dict[Any, Circle], batch: list[Marker]
) -> None:
    original = dict(store)
    update = apply_markers(store, MarkerArray(markers=batch))
    event("some refused" if update.rejected else "none refused")
    assert store == original, "the input store is not modified"
    # The same edits, as Marker.msg defines them.
    expected = dict(store)
    rejected = ignored = 0
    for marker in batch:
        key = (marker.ns, marker.id)
        if marker.action == Marker.DELETEALL:
            expected = {k: v for k, v in expected.items() if marker.ns and k[0] != marker.ns}
        elif marker.action == Marker.DELETE:
            expected.pop(key, None)
        elif marker.action == Marker.ADD and marker.type == Marker.CYLINDER:
            if _valid_cylinder(marker):
                p = marker.pose.position
                expected[key] = Circle(p.x, p.y, marker.scale.x / 2.0)
            else:
                rejected += 1
        else:
            ignored += 1
    assert update.obstacles == expected
    assert len(update.rejected) == rejected and len(update.ignored) == ignored
    for circle in update.obstacles.values():
        assert math.isfinite(circle.x) and math.isfinite(circle.y)
        assert math.isfinite(circle.radius) and circle.radius > 0.0
    for text in update.rejected:
        assert text.startswith("marker ") and (" pose.position = " in text
                                               or " scale.x = " in text)


# -- steering streams -------------------------------------------------------------------------


@st.composite
def steering_streams(draw: Any) -> JointTrajectory:
    """Half of them well formed (so both answers are exercised), the others anything."""
    tidy = draw(st.booleans())
    msg = JointTrajectory(joint_names=["steering"] if tidy else draw(
        st.lists(st.sampled_from(["steering", "wheel", ""]), max_size=2)))
    count = draw(st.integers(1 if tidy else 0, 6))
    t = draw(st.floats(0.0, 2.0) if tidy else st.floats(-1.0, 2.0))
    for _ in range(count):
        t += draw(st.floats(0.01, 5.0) if tidy else st.one_of(st.floats(-0.5, 5.0),
                                                               st.just(0.0)))
        whole = math.floor(t)
        nanosec = round((t - whole) * 1e9) if tidy else draw(st.integers(0, 1_999_999_999))
        point = JointTrajectoryPoint(
            positions=draw(st.lists(st.floats(-1.5, 1.5), min_size=1, max_size=1) if tidy
                           else st.lists(any_float, max_size=2)),
            velocities=draw(st.lists(st.floats(-1.0, 1.0) if tidy else any_float,
                                     max_size=1)),
            time_from_start=Duration(sec=max(min(whole, 2**31 - 1), -(2**31)),
                                     nanosec=min(nanosec, 999_999_999) if tidy else nanosec),
        )
        msg.points.append(point)
    return msg


@SETTINGS
@given(steering_streams(), st.one_of(st.none(), st.floats(0.1, math.pi / 2)))
def test_a_random_steering_stream_is_a_command_or_a_conversion_error(
    msg: JointTrajectory, limit: float | None
) -> None:
    try:
        command = steering_from_msg(msg, "/rover1/steering", limit)
    except ConversionError as error:
        event("refused")
        assert error.field.startswith("/rover1/steering ")
        assert error.field.split(" ", 1)[1].split("[")[0].split(".")[0] in (
            "joint_names", "points")
        return
    assert list(msg.joint_names) == ["steering"] and msg.points
    times, steering = command.times, command.steering
    assert times[0] == 0.0 and len(times) >= 2 and command.duration > 0.0
    assert all(b > a for a, b in zip(times, times[1:]))
    assert all(math.isfinite(v) for v in [*times, *steering])
    if limit is not None:
        assert max(abs(steering)) <= limit + 1e-6
    event("accepted")


# -- the node's world -------------------------------------------------------------------------


@SETTINGS
@given(
    st.dictionaries(st.sampled_from(SEED.vehicle_names),
                    st.builds(Pose, st.floats(-60, 60), st.floats(-60, 60),
                              st.floats(-math.pi, math.pi))),
    st.dictionaries(st.tuples(st.sampled_from(["obstacles", "user", "crowd"]),
                              st.integers(0, 40)),
                    st.builds(Circle, st.floats(-60, 60), st.floats(-60, 60),
                              st.floats(min_value=0.01, max_value=30.0)),
                    max_size=40),
    st.one_of(st.none(), st.builds(Circle, st.floats(-60, 60), st.floats(-60, 60),
                                   st.just(SEED.goal.radius))),
)
def test_a_random_world_is_a_scenario_or_an_error_naming_the_vehicle_or_obstacle(
    poses: dict[str, Pose], store: dict[Any, Circle], goal: Circle | None
) -> None:
    try:
        world = world_scenario(SEED, poses, store, goal)
    except ScenarioError as error:
        event(f"refused: {error.field}")
        assert error.field in ("start (rover1)", "start (rover2)", "start (rover1, rover2)",
                               "goal", "obstacles"), error
        if error.field == "start (rover1, rover2)":
            (ax, ay), (bx, by) = error.value
            assert math.hypot(ax - bx, ay - by) < SEED.min_separation
        elif error.field == "obstacles":
            assert len(store) > MAX_OBSTACLES and error.value == len(store)
        else:
            assert "(marker " in error.reason, "the obstacle is named by its marker"
        return
    assert isinstance(world, Scenario)
    assert world.starts == tuple(poses.get(n, s) for n, s in zip(SEED.vehicle_names,
                                                                  SEED.starts))
    assert world.obstacles == tuple(store[k] for k in sorted(store))
    assert world.goal.radius == SEED.goal.radius
    for pose in world.starts:
        for obstacle in world.obstacles:
            assert math.hypot(pose.x - obstacle.x, pose.y - obstacle.y) >= obstacle.radius
    a, b = world.starts
    assert math.hypot(a.x - b.x, a.y - b.y) >= SEED.min_separation


# -- parameter changes ------------------------------------------------------------------------

NAMES = sorted(PARAMETER_DEFAULTS) + sorted(PLANNER_DEFAULTS)
scalar_values = st.one_of(
    any_float, st.integers(-10**6, 10**6), st.booleans(), st.text(max_size=6),
)
parameter_values = st.one_of(
    scalar_values,
    st.lists(any_float, max_size=4),
    st.lists(st.integers(-10, 10), max_size=4),
    st.lists(st.text(max_size=4), max_size=4),
    st.lists(st.booleans(), max_size=3),
)


CURRENT = {**PARAMETER_DEFAULTS, **scenario_to_parameters(SEED), **PLANNER_DEFAULTS}


@st.composite
def parameter_changes(draw: Any) -> tuple[str, Any]:
    """A parameter and a value: anything, or (so that changes get accepted too) its current
    value scaled by a positive factor."""
    name = draw(st.sampled_from(NAMES))
    current = CURRENT[name]
    if isinstance(current, float) and draw(st.booleans()):
        return name, current * draw(st.floats(0.5, 2.0))
    return name, draw(parameter_values)


@SETTINGS
@given(st.lists(parameter_changes(), min_size=1, max_size=3))
def test_random_parameter_changes_are_accepted_valid_or_refused_with_a_reason(
    changes: list[tuple[str, Any]]
) -> None:
    current = dict(CURRENT)
    parameters = [Parameter(name, value=value) for name, value in changes]
    result, scenario = validate_change(current, parameters)
    event("accepted" if result.successful else "refused")
    if result.successful:
        assert isinstance(scenario, Scenario)
        merged = dict(current)
        for name, value in changes:
            merged[name] = value
        assert scenario == scenario_from_parameters(
            {k: v for k, v in merged.items() if k in PARAMETER_DEFAULTS})
    else:
        assert scenario is None
        assert result.reason.startswith("invalid parameter '"), result.reason


# -- scenario files ---------------------------------------------------------------------------

leaf_values = st.one_of(scalar_values, st.none(), st.lists(st.one_of(finite, any_float),
                                                            max_size=4))


@st.composite
def scenario_documents(draw: Any) -> Any:
    parameters = {}
    seed = scenario_to_parameters(SEED)
    # Start from the seed's values most of the time, then spoil some.
    if draw(st.booleans()):
        parameters.update(seed)
    for name in draw(st.lists(st.sampled_from(sorted(PARAMETER_DEFAULTS)), max_size=5)):
        parameters[name] = draw(leaf_values)
    for name in draw(st.lists(st.sampled_from(sorted(parameters) or ["x"]), max_size=2)):
        parameters.pop(name, None)
    nested: dict[str, Any] = {}
    for name, value in parameters.items():
        target = nested
        *parents, leaf = name.split(".")
        for parent in parents:
            target = target.setdefault(parent, {})
            if not isinstance(target, dict):
                break
        else:
            target[leaf] = value
    shape = draw(st.sampled_from(["ok", "no section", "not a mapping", "list"]))
    if shape == "ok":
        return {"/**": {"ros__parameters": nested}}
    if shape == "no section":
        return {"/**": nested}
    if shape == "list":
        return [nested]
    return draw(st.one_of(st.text(max_size=10), st.integers()))


@SETTINGS
@given(scenario_documents())
def test_a_random_scenario_file_loads_or_names_the_parameter_at_fault(document: Any) -> None:
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / "scenario.yaml"
        path.write_text(yaml.safe_dump(document), encoding="utf-8")
        try:
            scenario = load_scenario(path)
        except ScenarioError as error:
            event("refused")
            assert error.field
            root = error.field.split(" ")[0].split("[")[0]
            assert root in PARAMETER_DEFAULTS or root in ("file", "obstacles", "start", "goal")
            return
    assert isinstance(scenario, Scenario)
    assert len(scenario.starts) == scenario.vehicle_count >= 1
    assert 3 <= scenario.nodes and len(scenario.obstacles) <= MAX_OBSTACLES
    assert all(o.radius > 0 and math.isfinite(o.x) for o in scenario.obstacles)
