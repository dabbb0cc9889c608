"""Message conversions and the plan answers, with no node running."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped, Quaternion
from hypothesis import given
from hypothesis import strategies as st
from small_plans import START, VEHICLE, small_plan
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from collocation_planner.problem.scenario import Circle, Pose, Scenario
from collocation_planner.ros.conversions import (
    ConversionError,
    add_seconds,
    apply_markers,
    apply_obstacle_array,
    duration_to_seconds,
    goal_from_msg,
    obstacle_array,
    obstacle_markers,
    path_to_arrays,
    plan_markers,
    plan_to_path,
    plan_to_steering,
    pose_from_msg,
    pose_to_msg,
    quaternion_from_yaw,
    samples_to_path,
    seconds_to_duration,
    stamp_from_nanoseconds,
    stamp_to_seconds,
    steering_from_msg,
    yaw_from_quaternion,
)
from collocation_planner.ros.planner.answers import PlanOutcome, to_json
from collocation_planner.runtime.inputs import obstacle_store, obstacles_from_store
from collocation_planner.simulation.replay import PlanChecks
from collocation_planner.simulation.result import PlanResult

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

STAMP = Time(sec=1000, nanosec=900_000_000)


def _cylinder(ns: str, marker_id: int, x: float, y: float, diameter: float) -> Marker:
    marker = Marker(ns=ns, id=marker_id, type=Marker.CYLINDER, action=Marker.ADD)
    marker.pose.position.x = x
    marker.pose.position.y = y
    marker.scale.x = diameter
    marker.scale.y = diameter
    return marker


def _stream(times: list[float], angles: list[float], joint: str = "steering") -> JointTrajectory:
    msg = JointTrajectory(joint_names=[joint])
    for t, a in zip(times, angles):
        msg.points.append(
            JointTrajectoryPoint(positions=[a], time_from_start=seconds_to_duration(t))
        )
    return msg


# -- quaternion <-> yaw ---------------------------------------------------------------------


@given(st.floats(min_value=-math.pi, max_value=math.pi))
def test_yaw_survives_the_quaternion_round_trip(yaw: float) -> None:
    back = yaw_from_quaternion(quaternion_from_yaw(yaw))
    assert math.isclose(math.remainder(back - yaw, math.tau), 0.0, abs_tol=1e-12)


def test_yaw_is_rep103_counter_clockwise_from_x() -> None:
    left = Quaternion(x=0.0, y=0.0, z=math.sin(math.pi / 4), w=math.cos(math.pi / 4))
    assert yaw_from_quaternion(left) == pytest.approx(math.pi / 2)
    assert yaw_from_quaternion(Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)) == 0.0


def test_unnormalised_quaternion_gives_the_same_yaw() -> None:
    q = quaternion_from_yaw(1.1)
    scaled = Quaternion(x=3 * q.x, y=3 * q.y, z=3 * q.z, w=3 * q.w)
    assert yaw_from_quaternion(scaled) == pytest.approx(1.1)


def test_roll_does_not_change_the_heading() -> None:
    # yaw 0.7, then a roll of 0.2 about the body x axis: q = q_yaw * q_roll.
    cy, sy = math.cos(0.35), math.sin(0.35)
    cr, sr = math.cos(0.1), math.sin(0.1)
    q = Quaternion(x=cy * sr, y=sy * sr, z=sy * cr, w=cy * cr)
    assert yaw_from_quaternion(q) == pytest.approx(0.7)


@pytest.mark.parametrize(
    "q", [Quaternion(x=0.0, y=0.0, z=0.0, w=0.0), Quaternion(x=math.nan, w=1.0),
          Quaternion(z=math.inf, w=1.0)],
)
def test_zero_or_non_finite_quaternion_is_rejected_naming_the_field(q: Quaternion) -> None:
    msg = PoseStamped()
    msg.pose.orientation = q
    with pytest.raises(ConversionError, match=r"/rover1/pose pose\.orientation"):
        pose_from_msg(msg, "/rover1/pose")


def test_pose_round_trip_and_non_finite_position() -> None:
    msg = pose_to_msg(Pose(3.0, -4.0, 2.5), "map", STAMP)
    assert msg.header.frame_id == "map"
    pose = pose_from_msg(msg)
    assert (pose.x, pose.y) == (3.0, -4.0) and pose.yaw == pytest.approx(2.5)
    msg.pose.position.x = math.nan
    with pytest.raises(ConversionError, match="rover2.*position"):
        pose_from_msg(msg, "/rover2/pose")


def test_goal_pose_moves_the_centre_and_keeps_the_radius() -> None:
    msg = pose_to_msg(Pose(20.0, 10.0, 1.0), "map", STAMP)
    assert goal_from_msg(msg, 2.5) == Circle(20.0, 10.0, 2.5)
    msg.pose.position.y = math.inf
    with pytest.raises(ConversionError, match="goal_pose"):
        goal_from_msg(msg, 2.5)


# -- time -----------------------------------------------------------------------------------


def test_times_carry_nanoseconds() -> None:
    assert add_seconds(STAMP, 0.25) == Time(sec=1001, nanosec=150_000_000)
    assert stamp_to_seconds(add_seconds(STAMP, 149.6316353)) == pytest.approx(1150.5316353)
    assert seconds_to_duration(2.9999999999) == Duration(sec=3, nanosec=0)
    assert duration_to_seconds(seconds_to_duration(12.345678901)) == pytest.approx(12.345678901)


def test_a_stamp_past_2038_is_refused_not_wrapped() -> None:
    """builtin_interfaces/Time holds int32 seconds: a pose stamped now + 5e8 s (a 1e6 m
    drive at 0.002 m/s) would go out as 1901. The last representable second still works."""
    now = Time(sec=1_798_000_000, nanosec=0)  # December 2026
    with pytest.raises(ConversionError, match="2038") as raised:
        samples_to_path([0.0, 5.0e8], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0], "map", now)
    assert raised.value.field == "header.stamp"
    with pytest.raises(ConversionError, match="2038"):
        stamp_from_nanoseconds(2**31 * 1_000_000_000)
    last = samples_to_path([0.0, 2**31 - 1 - now.sec], [0.0, 1.0], [0.0, 0.0], [0.0, 0.0],
                           "map", now)
    assert last.poses[-1].header.stamp == Time(sec=2**31 - 1, nanosec=0)


# -- MarkerArray -> obstacles ---------------------------------------------------------------


def test_scenario_obstacles_are_keyed_like_markers_and_round_trip() -> None:
    circles = (Circle(12.5, 6.5, 3.5), Circle(5.0, 4.0, 2.0))
    store = obstacle_store(circles)
    assert store == {("obstacles", 0): circles[0], ("obstacles", 1): circles[1]}
    update = apply_markers({}, obstacle_markers(store, "map", STAMP))
    assert update.obstacles == store and not update.rejected and not update.ignored
    assert obstacles_from_store(update.obstacles) == circles


def test_cylinder_centre_and_radius_from_pose_and_half_scale_x() -> None:
    update = apply_markers({}, MarkerArray(markers=[_cylinder("world", 4, 7.0, -3.0, 3.6)]))
    assert update.obstacles == {("world", 4): Circle(7.0, -3.0, 1.8)}


def test_markers_keyed_by_ns_and_id_modify_in_place() -> None:
    store = obstacle_store([Circle(0.0, 0.0, 1.0), Circle(5.0, 5.0, 1.0)])
    moved = apply_markers(store, MarkerArray(markers=[_cylinder("obstacles", 1, 9.0, 9.0, 4.0)]))
    assert moved.obstacles[("obstacles", 1)] == Circle(9.0, 9.0, 2.0)
    assert moved.obstacles[("obstacles", 0)] == Circle(0.0, 0.0, 1.0)
    assert store[("obstacles", 1)] == Circle(5.0, 5.0, 1.0), "the input store is not modified"


def test_delete_and_deleteall_are_honoured() -> None:
    store = {("a", 0): Circle(0, 0, 1), ("a", 1): Circle(1, 1, 1), ("b", 0): Circle(2, 2, 1)}
    delete = Marker(ns="a", id=1, action=Marker.DELETE)
    assert set(apply_markers(store, MarkerArray(markers=[delete])).obstacles) == {
        ("a", 0), ("b", 0)}
    in_ns = Marker(ns="a", action=Marker.DELETEALL)
    assert set(apply_markers(store, MarkerArray(markers=[in_ns])).obstacles) == {("b", 0)}
    everything = Marker(action=Marker.DELETEALL)
    readd = _cylinder("c", 0, 3.0, 3.0, 2.0)
    result = apply_markers(store, MarkerArray(markers=[everything, readd]))
    assert result.obstacles == {("c", 0): Circle(3.0, 3.0, 1.0)}, "applied in message order"


def test_non_cylinders_are_ignored_with_a_reason() -> None:
    cube = _cylinder("x", 2, 1.0, 1.0, 2.0)
    cube.type = Marker.CUBE
    update = apply_markers({}, MarkerArray(markers=[cube]))
    assert update.obstacles == {}
    assert "x/2" in update.ignored[0] and "CYLINDER" in update.ignored[0]


@pytest.mark.parametrize("diameter", [0.0, -1.0, math.nan, math.inf])
def test_bad_scale_is_rejected_naming_ns_id_and_value(diameter: float) -> None:
    store = {("obstacles", 3): Circle(1.0, 1.0, 1.0)}
    update = apply_markers(store, MarkerArray(markers=[_cylinder("obstacles", 3, 2, 2, diameter)]))
    assert update.obstacles == store, "a refused marker leaves the old obstacle"
    assert "marker obstacles/3 scale.x" in update.rejected[0]
    assert repr(diameter) in update.rejected[0]


def test_non_finite_marker_position_is_rejected() -> None:
    update = apply_markers({}, MarkerArray(markers=[_cylinder("n", 1, math.nan, 0.0, 1.0)]))
    assert update.obstacles == {} and "marker n/1 pose.position" in update.rejected[0]


def test_typed_obstacles_carry_velocity_and_round_trip() -> None:
    store = obstacle_store([Circle(12.0, 22.0, 1.0, vx=0.0, vy=-0.1), Circle(5.0, 4.0, 2.0)])
    msg = obstacle_array(store, "map", STAMP)
    assert [o.id for o in msg.obstacles] == ["obstacles/0", "obstacles/1"]
    assert msg.obstacles[0].vy == -0.1 and msg.header.frame_id == "map"
    update = apply_obstacle_array({}, msg)
    assert update.obstacles == store and not update.rejected
    assert update.obstacles[("obstacles", 0)].moving
    # An empty id is the scenario's obstacle at that index; a marker moved to 0 velocity
    # by a typed update keeps its other entries.
    msg.obstacles[1].id = ""
    msg.obstacles[1].vx = 0.5
    moved = apply_obstacle_array(store, msg)
    assert moved.obstacles[("obstacles", 1)].vx == 0.5
    # A MarkerArray knows no velocity: a marker for the same key makes it stand still.
    still = apply_markers(moved.obstacles, MarkerArray(markers=[_cylinder("obstacles", 0,
                                                                           12.0, 22.0, 2.0)]))
    assert not still.obstacles[("obstacles", 0)].moving


@pytest.mark.parametrize(("field", "value", "named"), [
    ("vx", math.nan, "obstacles[0] (w/3).vx"),
    ("radius", 0.0, "obstacles[0] (w/3).radius"),
    ("vy", 150.0, "obstacles[0] (w/3).vy"),
    ("id", "no-number", "obstacles[0].id"),
])
def test_bad_typed_obstacles_are_refused_naming_field_and_value(
    field: str, value: object, named: str
) -> None:
    from collocation_planner_msgs.msg import Obstacle, ObstacleArray

    store = {("w", 3): Circle(1.0, 1.0, 1.0)}
    good = {"id": "w/3", "x": 2.0, "y": 2.0, "radius": 1.0, "vx": 0.0, "vy": 0.0}
    msg = ObstacleArray(obstacles=[Obstacle(**{**good, field: value})])
    update = apply_obstacle_array(store, msg)
    assert update.obstacles == store, "a refused obstacle leaves the old one"
    assert named in update.rejected[0] and repr(value) in update.rejected[0]


# -- plan -> Path, JointTrajectory ----------------------------------------------------------


def test_path_is_the_collocation_cubic_stamped_from_the_plan_start() -> None:
    plan = small_plan()
    path = plan_to_path(plan, VEHICLE, "odom", STAMP, samples_per_interval=10)
    assert path.header.frame_id == "odom" and path.header.stamp == STAMP
    assert len(path.poses) == 10 * (len(plan.t) - 1) + 1
    t, x, y, yaw = path_to_arrays(path)
    assert t[0] == 0.0 and t[-1] == pytest.approx(plan.final_time, abs=1e-9)
    cx, cy, cyaw = plan.states_at(t, VEHICLE)
    np.testing.assert_allclose(x, cx, atol=1e-12)
    np.testing.assert_allclose(y, cy, atol=1e-12)
    np.testing.assert_allclose(yaw, cyaw, atol=1e-9)
    assert (x[0], y[0]) == (plan.x[0], plan.y[0])
    first = path.poses[1].header.stamp
    assert stamp_to_seconds(first) == pytest.approx(stamp_to_seconds(STAMP) + t[1])


def test_steering_stream_has_one_point_per_node_with_rates() -> None:
    plan = small_plan()
    msg = plan_to_steering(plan, "map", STAMP)
    assert msg.joint_names == ["steering"] and msg.header.stamp == STAMP
    assert len(msg.points) == len(plan.t)
    np.testing.assert_allclose([p.positions[0] for p in msg.points], plan.steering)
    np.testing.assert_allclose([p.velocities[0] for p in msg.points], plan.steering_rate())
    np.testing.assert_allclose(
        [duration_to_seconds(p.time_from_start) for p in msg.points], plan.t, atol=1e-9
    )
    command = steering_from_msg(msg, max_steering=math.pi / 2)
    np.testing.assert_allclose(command.times, plan.t, atol=1e-9)
    np.testing.assert_allclose(command.steering, plan.steering)
    assert command.stamp_ns == 1000_900_000_000
    assert command.duration == pytest.approx(plan.final_time)


@pytest.mark.parametrize(
    ("msg", "match"),
    [
        (_stream([0.0, 1.0], [0.0, 0.1], joint="wheel"), r"joint_names .*\['steering'\]"),
        (_stream([], []), "points .*needs points"),
        (_stream([0.0, 1.0, 1.0], [0.0, 0.1, 0.2]), r"points\[2\]\.time_from_start.*increase"),
        (_stream([0.0, 2.0, 1.0], [0.0, 0.1, 0.2]), r"points\[2\]\.time_from_start"),
        (_stream([0.0, 1.0], [0.0, math.nan]), r"points\[1\]\.positions\[0\] = nan"),
        (_stream([0.0, 1.0], [0.0, 2.0]), "exceeds the steering limit"),
        (_stream([0.0], [0.1]), "needs a point after time 0"),
        # Issue #8: 10 000 points 10 us apart stalled the simulator for 11 s.
        (_stream([k * 1e-5 for k in range(10_000)], [0.0] * 10_000),
         "points = 10000: more than the 4100 points"),
        (_stream([0.0, 1e-5, 1.0], [0.0, 0.0, 0.0]), r"points\[1\]\.time_from_start = 1e-05"),
    ],
)
def test_bad_steering_streams_are_rejected_naming_the_field(
    msg: JointTrajectory, match: str
) -> None:
    with pytest.raises(ConversionError, match=match):
        steering_from_msg(msg, max_steering=math.pi / 2)


def test_a_stream_exactly_1_ms_apart_is_accepted_and_a_closer_one_named() -> None:
    # The spacing rule holds in integer nanoseconds, as the times travel: in float seconds
    # 0.011 - 0.010 is 0.000999..., and a stream 1 ms apart was refused at points[10].
    times = [k * 1e-3 for k in range(4100)]
    command = steering_from_msg(_stream(times, [0.0] * 4100), max_steering=math.pi / 2)
    assert command.times.size == 4100
    assert np.diff(command.times).min() == pytest.approx(1e-3, abs=1e-12)
    closer = _stream([*times[:7], times[6] + 0.999e-3], [0.0] * 8)
    with pytest.raises(ConversionError, match=r"points\[7\]\.time_from_start = 0\.006999"):
        steering_from_msg(closer, max_steering=math.pi / 2)


def test_negative_time_and_missing_position_are_rejected() -> None:
    negative = _stream([0.0, 1.0], [0.0, 0.1])
    negative.points[0].time_from_start = Duration(sec=-1, nanosec=0)
    with pytest.raises(ConversionError, match=r"points\[0\]\.time_from_start.*>= 0"):
        steering_from_msg(negative)
    empty = _stream([0.0, 1.0], [0.0, 0.1])
    empty.points[1].positions = []
    with pytest.raises(ConversionError, match=r"points\[1\]\.positions"):
        steering_from_msg(empty)


def test_stream_starting_late_holds_its_first_angle_from_zero() -> None:
    command = steering_from_msg(_stream([0.5, 1.5], [0.2, 0.4]))
    np.testing.assert_allclose(command.times, [0.0, 0.5, 1.5])
    np.testing.assert_allclose(command.steering, [0.2, 0.2, 0.4])


def test_rviz_markers_show_obstacles_goal_and_paths() -> None:
    plans = (small_plan("rover1"), small_plan("rover2", Pose(1.0, -2.0, 0.0)))
    scenario = Scenario(
        vehicle_names=("rover1", "rover2"), starts=(Pose(1.0, 2.0, 0.3), Pose(1.0, -2.0, 0.0)),
        goal=Circle(25.0, 15.0, 2.5), obstacles=(Circle(12.0, 6.0, 3.0),), vehicle=VEHICLE,
    )
    markers = plan_markers(scenario, plans, "map", STAMP).markers
    assert markers[0].action == Marker.DELETEALL
    by_ns = {}
    for m in markers[1:]:
        by_ns.setdefault(m.ns, []).append(m)
    assert by_ns["obstacles"][0].scale.x == 6.0
    assert by_ns["goal"][0].scale.x == 5.0
    assert [m.type for m in by_ns["paths"]] == [Marker.LINE_STRIP] * 2


# -- service answers ------------------------------------------------------------------------


def _outcome(result: PlanResult) -> PlanOutcome:
    scenario = Scenario(vehicle_names=("rover1",), starts=(START,), goal=Circle(3.0, 4.0, 1.0),
                        vehicle=VEHICLE, obstacles=(Circle(9.0, 9.0, 1.0),))
    return PlanOutcome(status=result.status, error="" if result.success else result.message,
                       result=result, scenario=scenario, sources={"rover1": "pose"},
                       inputs={"poses_received": {"rover1": 3}}, wall_time_s=1.5,
                       plan_stamp=12.5 if result.success else None)


def test_the_plan_answer_is_the_cli_result_plus_what_the_node_heard() -> None:
    checks = PlanChecks(True, 0.002, 2.3, 7e-5)
    result = PlanResult(
        success=True, status="Solve_Succeeded", message="planned", final_time=149.6, nodes=7,
        iterations=80, build_time_s=0.5, solve_time_s=1.2, vehicles=(small_plan(),), checks=checks,
        objective=149.6,
    )
    answer = json.loads(json.dumps(to_json(_outcome(result))))
    # Every RESULT.json field, with the CLI's values (vehicles with their node arrays).
    assert {k: answer[k] for k in result.to_dict()} == json.loads(json.dumps(result.to_dict()))
    assert answer["vehicles"][0]["name"] == "rover1" and len(answer["vehicles"][0]["x"]) == 7
    assert answer["goal"] == [3.0, 4.0, 1.0] and answer["obstacles"] == [[9.0, 9.0, 1.0]]
    assert answer["start_sources"] == {"rover1": "pose"} and answer["plan_stamp"] == 12.5
    assert answer["poses_received"] == {"rover1": 3} and "error" not in answer


def test_a_failed_plan_answers_its_reason_and_no_numbers_that_are_not_numbers() -> None:
    failed = PlanResult(False, "timeout", "timeout: no plan", math.nan, 7, 3, 0, 1)
    answer = json.loads(json.dumps(to_json(_outcome(failed))))
    assert answer["success"] is False and answer["status"] == "timeout"
    assert answer["final_time"] is None and answer["error"] == "timeout: no plan"
    refused = to_json(PlanOutcome.refused("busy", "busy: solving"))
    assert refused == {"success": False, "status": "busy", "error": "busy: solving"}


def test_vehicles_inside_the_goal_are_answered_as_a_success_without_a_solve() -> None:
    from collocation_planner.ros.planner.answers import error_code, to_result
    from collocation_planner.runtime.inputs import vehicles_in_goal
    from collocation_planner_msgs.action import PlanPaths

    inside = Scenario(vehicle_names=("rover1",), starts=(Pose(3.5, 4.0, 0.2),),
                      goal=Circle(3.0, 4.0, 1.0), vehicle=VEHICLE)
    assert vehicles_in_goal(inside)
    assert not vehicles_in_goal(inside.with_starts([Pose(4.0 + 1e-3, 4.0, 0.2)]))
    from collocation_planner.ros.conversions import samples_to_path

    path = samples_to_path([0.0], [3.5], [4.0], [0.2], "map", STAMP)
    outcome = PlanOutcome.at_goal(inside, {"rover1": "request"}, {}, (path,), 0.01)
    answer = json.loads(json.dumps(to_json(outcome)))
    assert answer["success"] is True and answer["status"] == "at_goal"
    assert answer["final_time"] == 0.0 and answer["vehicles"][0]["x"] == 3.5
    result = to_result(outcome)
    assert error_code(outcome) == PlanPaths.Result.NONE == result.error_code
    assert list(result.vehicle_names) == ["rover1"] and len(result.paths) == 1
    assert list(result.steering) == [] and duration_to_seconds(result.final_time) == 0.0


# -- the PlanPaths action ---------------------------------------------------------------------


def test_a_plan_paths_goal_becomes_a_validated_request() -> None:
    from collocation_planner.ros.conversions import plan_request_from_goal
    from collocation_planner_msgs.action import PlanPaths

    goal = PlanPaths.Goal(start_vehicles=["b"], start_poses=[pose_to_msg(START, "map", STAMP)],
                          use_goal=True, goal_x=3.0, goal_y=4.0, goal_radius=1.5,
                          max_solve_time=7.0)
    request = plan_request_from_goal(goal, ("a", "b"))
    assert request.starts["b"].x == START.x and request.starts["b"].yaw == pytest.approx(START.yaw)
    assert request.goal == Circle(3.0, 4.0, 1.5) and request.max_solve_time == 7.0
    empty = plan_request_from_goal(PlanPaths.Goal(), ("a", "b"))
    assert empty.starts == {} and empty.goal is None and empty.max_solve_time == 0.0
    caught_radius = PlanPaths.Goal(use_goal=True, goal_x=1.0, goal_y=1.0, goal_radius=math.inf)
    with pytest.raises(ConversionError, match="goal_radius = inf: must be finite"):
        plan_request_from_goal(caught_radius, ("a",))


@pytest.mark.parametrize(
    ("fields", "named"),
    [
        ({"max_solve_time": 1e300}, "max_solve_time = 1e+300: must be > 0 and <= 86400 [s]"),
        ({"use_goal": True, "goal_x": 1e300, "goal_y": 0.0, "goal_radius": 1.0},
         "goal_x = 1e+300: must be >= -1e+06 and <= 1e+06 [m]"),
        ({"use_goal": True, "goal_x": 0.0, "goal_y": 0.0, "goal_radius": 2e6},
         "goal_radius = 2000000.0: must be > 0 and <= 1e+06 [m]"),
        ({"start_vehicles": ["a"], "start_poses": [pose_to_msg(Pose(5e6, 0.0, 0.0), "map",
                                                               STAMP)]},
         "start_poses[0].pose.position.x = 5000000.0: must be >= -1e+06 and <= 1e+06 [m]"),
        ({"start_vehicles": ["b"], "start_poses": [pose_to_msg(START, "odom", STAMP)]},
         "start_poses[0].header.frame_id = 'odom': the planner works in 'map'"),
    ],
)
def test_an_out_of_range_goal_field_is_named_as_the_goals(fields: dict, named: str) -> None:
    from collocation_planner.ros.conversions import plan_request_from_goal
    from collocation_planner_msgs.action import PlanPaths

    with pytest.raises(ConversionError) as raised:
        plan_request_from_goal(PlanPaths.Goal(**fields), ("a", "b"), "map")
    assert named in str(raised.value)


def test_a_start_pose_without_a_frame_is_taken_in_the_planners() -> None:
    from collocation_planner.ros.conversions import plan_request_from_goal
    from collocation_planner_msgs.action import PlanPaths

    goal = PlanPaths.Goal(start_vehicles=["a"], start_poses=[pose_to_msg(START, "", STAMP)])
    assert plan_request_from_goal(goal, ("a",), "map").starts["a"].x == START.x


def test_the_action_result_carries_the_outcome_and_its_code() -> None:
    from collocation_planner.ros.planner.answers import to_result
    from collocation_planner_msgs.action import PlanPaths

    plan = small_plan()
    checks = PlanChecks(True, math.inf, math.inf, 7e-5)
    result = PlanResult(success=True, status="Solve_Succeeded", message="planned",
                        final_time=12.0, nodes=7, iterations=80, build_time_s=0.5,
                        solve_time_s=1.2, vehicles=(plan,), checks=checks)
    path = plan_to_path(plan, VEHICLE, "map", STAMP)
    outcome = dataclasses.replace(_outcome(result), paths=(path,),
                                  steering=(plan_to_steering(plan, "map", STAMP),))
    message = to_result(outcome)
    assert message.error_code == PlanPaths.Result.NONE and list(message.vehicle_names) == [
        "rover1"]
    assert message.paths[0] == path and duration_to_seconds(message.final_time) == 12.0
    assert duration_to_seconds(message.planning_time) == 1.5
    assert message.iterations == result.iterations
    assert math.isnan(message.checks.min_obstacle_clearance)  # nothing to measure: NaN
    assert (message.method, message.nodes, message.segments, message.degree) == (
        "hermite_simpson", 7, 6, 3)
    radau = to_result(dataclasses.replace(outcome, result=dataclasses.replace(
        result, method="radau", segments=2, degree=3)))
    assert (radau.method, radau.nodes, radau.segments, radau.degree) == ("radau", 7, 2, 3)
    failed = to_result(PlanOutcome.refused("stale_pose", "no fresh pose"))
    assert failed.error_code == PlanPaths.Result.STALE_POSE and failed.paths == []
    infeasible = PlanResult(False, "Infeasible_Problem_Detected", "infeasible", math.nan,
                            7, 3, 0, 1)
    assert to_result(_outcome(infeasible)).error_code == PlanPaths.Result.SOLVER_FAILED


def test_the_method_docs_list_exactly_the_fields_of_the_plan_answer() -> None:
    """docs/method.md's "The plan answer" is the schema (the README links to it): every field
    it names is in the answer and every field of the answer is named there."""
    import re
    from pathlib import Path

    from collocation_planner.runtime.inputs import PlannerInputs

    text = (Path(__file__).resolve().parent.parent / "docs" / "method.md").read_text()
    paragraph = text[text.index("**The plan answer**"):]
    paragraph = paragraph[:paragraph.index("Without a solve")]
    named = set(re.findall(r"`([a-z_]+)`", paragraph))
    result = PlanResult(success=False, status="timeout", message="timeout: no plan",
                        final_time=math.nan, nodes=7, iterations=3, build_time_s=0.0,
                        solve_time_s=1.0, vehicles=(small_plan(),), checks=None)
    inputs = PlannerInputs(("rover1",), ()).report(now=0.0)
    outcome = dataclasses.replace(_outcome(result), inputs=inputs)
    assert named == set(to_json(outcome))
