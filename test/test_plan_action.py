"""The ``PlanPaths`` action end to end: planner and simulator as real processes, this test as
an action client in its own process, all over DDS (issue #9)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import ros_harness as harness
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from trajectory_msgs.msg import JointTrajectory

from collocation_planner.problem.scenario import Pose
from collocation_planner.ros.conversions import (
    duration_to_seconds,
    path_to_arrays,
    pose_to_msg,
    stamp_to_seconds,
    steering_from_msg,
)
from collocation_planner.solve.session import CONVERGED
from collocation_planner_msgs.action import PlanPaths

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

ACTION = "/collocation_planner/plan_paths"
PLAN = "/collocation_planner/plan"
TIMEOUT = 90.0
Result = PlanPaths.Result


class Action(harness.NodeGroup):
    """Planner and simulator processes and the test's action client."""

    def __init__(self, tmp: Path) -> None:
        # Real time: the vehicles barely move while the tests plan from their poses.
        super().__init__(tmp, 71, "action_test", simulator={"time_scale": 1.0})

    def connect(self) -> None:
        for name in self.names:
            self.test.collect(PathMsg, f"/{name}/plan", latched=True)
            self.test.collect(JointTrajectory, f"/{name}/steering", latched=True)
        super().connect()

    def send(self, **fields: Any) -> harness.GoalCall:
        return self.test.send_goal(PlanPaths, ACTION, PlanPaths.Goal(**fields), 30.0)

    def run(self, **fields: Any) -> tuple[int, Any]:
        return self.send(**fields).result(TIMEOUT)

    def impossible(self) -> dict[str, Any]:
        """Goal fields of a world with no plan that no up-front check refuses: the circle
        (18.5, 15.5), radius 1.15 m, passes the packing bound (1.125 m for two vehicles 2.25 m
        apart), but the seed's obstacle 4 at (17.5, 15.5), radius 1.8 m, leaves free only a
        cap 2.11 m across, too small for two vehicles 2.25 m apart. Ipopt takes about 990
        iterations (7 s at N = 65 here) to say so."""
        return {"use_goal": True, "goal_x": 18.5, "goal_y": 15.5, "goal_radius": 1.15}

    def latest_plan_stamp(self) -> float | None:
        paths = self.test.received(f"/{self.names[0]}/plan")
        return stamp_to_seconds(paths[-1].header.stamp) if paths else None


@pytest.fixture(scope="module")
def action(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Action]:
    yield from harness.module_group(Action(tmp_path_factory.mktemp("plan_action")))


def test_a_goal_gets_feedback_then_the_published_paths_and_passing_checks(
    action: Action,
) -> None:
    call = action.send()
    status, result = call.result(TIMEOUT)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    assert result.error_code == Result.NONE and result.error_msg == ""
    assert list(result.vehicle_names) == action.names
    assert result.checks.goal_reached and result.checks.min_obstacle_clearance >= -1e-3
    assert result.checks.min_separation >= action.scenario.min_separation - 1e-3
    assert result.checks.max_plan_deviation < 1e-2
    tf = duration_to_seconds(result.final_time)
    assert 100.0 < tf < 200.0 and duration_to_seconds(result.planning_time) > 0.0
    assert result.iterations > 0

    # The result's paths and steering are the messages on /<vehicle>/plan and /steering.
    for name, path, steering in zip(action.names, result.paths, result.steering):
        stamp = stamp_to_seconds(path.header.stamp)
        published = harness.wait_until(
            lambda name=name, stamp=stamp: next(
                (m for m in action.test.received(f"/{name}/plan")
                 if stamp_to_seconds(m.header.stamp) == stamp), None),
            10.0, what=f"/{name}/plan stamped {stamp}")
        assert path_to_arrays(published)[1].tolist() == path_to_arrays(path)[1].tolist()
        assert path_to_arrays(path)[0][-1] == pytest.approx(tf, abs=1e-6)
        assert len(steering.points) == action.scenario.nodes

    # Feedback: every stage in order, iterations with numbers, at most ~20 Hz.
    stages = [f.stage for _, f in call.feedback]
    assert stages, "no feedback"
    order = [PlanPaths.Feedback.STAGE_ROUTE_SEARCH, PlanPaths.Feedback.STAGE_COARSE_SCREENING,
             PlanPaths.Feedback.STAGE_FINE_SOLVE, PlanPaths.Feedback.STAGE_VERIFICATION]
    firsts = [stages.index(stage) for stage in order]
    assert firsts == sorted(firsts), stages
    times = [t for t, f in call.feedback if f.iteration > 0]
    if len(times) > 2:
        assert len(times) / max(times[-1] - times[0], 1e-3) < 40.0


def test_the_trigger_service_still_answers_its_json(action: Action) -> None:
    ok, answer = action.test.call_trigger(PLAN, TIMEOUT)
    assert ok and answer["success"] and answer["status"] in CONVERGED, answer
    assert [v["name"] for v in answer["vehicles"]] == action.names
    assert answer["checks"]["goal_reached"] and answer["plan_stamp"] is not None


def test_cancel_ends_a_slow_solve_within_a_second(action: Action) -> None:
    kept = action.latest_plan_stamp()
    call = action.send(**action.impossible())
    harness.wait_until(lambda: any(f.iteration > 5 for _, f in call.feedback), 60.0,
                       what="the slow solve iterating")
    iterating = [f for _, f in call.feedback if f.iteration > 0]
    assert all(math.isfinite(f.objective) and f.constraint_violation > 0 for f in iterating)
    assert {f.stage for f in iterating} <= {PlanPaths.Feedback.STAGE_COARSE_SCREENING,
                                            PlanPaths.Feedback.STAGE_FINE_SOLVE}
    asked = time.monotonic()
    call.cancel()
    status, result = call.result(30.0)
    latency = time.monotonic() - asked
    print(f"cancel latency {latency:.3f} s")
    assert status == GoalStatus.STATUS_CANCELED, result.error_msg
    assert result.error_code == Result.CANCELED and result.status == "cancelled"
    assert latency < 2.0  # the 1 s, with room for a loaded CI machine
    assert action.latest_plan_stamp() == kept, "the last good plan stays latched"


def test_a_new_goal_preempts_the_running_one(action: Action) -> None:
    slow = action.send(**action.impossible())
    harness.wait_until(lambda: any(f.iteration > 5 for _, f in slow.feedback), 60.0,
                       what="the slow solve iterating")
    fresh = action.send()
    status, result = slow.result(30.0)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.PREEMPTED and result.status == "preempted"
    status, result = fresh.result(TIMEOUT)
    assert status == GoalStatus.STATUS_SUCCEEDED and result.error_code == Result.NONE


def _start(pose: Pose, frame_id: str = "map") -> PoseStamped:
    return pose_to_msg(pose, frame_id, PoseStamped().header.stamp)


@pytest.mark.parametrize(
    ("fields", "code", "named"),
    [
        ({"start_vehicles": ["rover1"], "start_poses": [_start(Pose(math.nan, 0.0, 0.0))]},
         Result.INVALID_REQUEST, "start_poses[0] pose.position = (nan, 0.0)"),
        ({"start_vehicles": ["rover9"], "start_poses": [_start(Pose(0.0, 0.0, 0.0))]},
         Result.INVALID_REQUEST, "start_vehicles[0] = 'rover9'"),
        ({"start_vehicles": ["rover1", "rover2"], "start_poses": [_start(Pose(0.0, 0.0, 0.0))]},
         Result.INVALID_REQUEST, "start_poses = 1"),
        ({"use_goal": True, "goal_x": 25.0, "goal_y": 15.0, "goal_radius": 0.0},
         Result.INVALID_REQUEST, "goal_radius = 0.0: must be > 0"),
        ({"max_solve_time": -1.0}, Result.INVALID_REQUEST, "max_solve_time = -1.0"),
        # Out of the parameter table's ranges: the goal's fields, not the node's parameters.
        ({"max_solve_time": 1e300}, Result.INVALID_REQUEST, "max_solve_time = 1e+300: must be"),
        ({"use_goal": True, "goal_x": 1e300, "goal_y": 15.0, "goal_radius": 7.0},
         Result.INVALID_REQUEST, "goal_x = 1e+300: must be >= -1e+06 and <= 1e+06 [m]"),
        ({"start_vehicles": ["rover2"], "start_poses": [_start(Pose(5e6, 0.0, 0.0))]},
         Result.INVALID_REQUEST, "start_poses[0].pose.position.x = 5000000.0: must be"),
        ({"start_vehicles": ["rover1"], "start_poses": [_start(Pose(0.0, 0.0, 0.0), "odom")]},
         Result.INVALID_REQUEST, "start_poses[0].header.frame_id = 'odom'"),
        # Inside the seed's obstacle 0 at (12.5, 6.5), radius 3.5.
        ({"start_vehicles": ["rover2"], "start_poses": [_start(Pose(12.0, 6.0, 0.0))]},
         Result.START_OCCUPIED, "start (rover2) = (12.0, 6.0)"),
        ({"use_goal": True, "goal_x": 12.5, "goal_y": 6.5, "goal_radius": 1.0},
         Result.GOAL_OCCUPIED, "goal = (12.5, 6.5, 1.0)"),
        # Two vehicles kept 2.25 m apart need a goal radius of 1.125 m (packing bound).
        ({"use_goal": True, "goal_x": 25.0, "goal_y": 15.0, "goal_radius": 1.0},
         Result.INVALID_WORLD, "goal.radius = 1.0: 2 vehicles kept 2.25 m apart cannot all end "
         "inside a goal circle of radius 1.0 m: it needs a radius of at least 1.125 m"),
    ],
)
def test_a_bad_goal_is_aborted_with_its_code_naming_field_and_value(
    action: Action, fields: dict[str, Any], code: int, named: str,
) -> None:
    kept = action.latest_plan_stamp()
    status, result = action.run(**fields)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == code and named in result.error_msg, result.error_msg
    assert list(result.paths) == [] and action.latest_plan_stamp() == kept


def test_explicit_starts_and_goal_are_planned_from(action: Action) -> None:
    starts = {"rover1": Pose(1.0, 1.0, 0.2), "rover2": Pose(0.5, -3.5, 0.0)}
    status, result = action.run(
        start_vehicles=list(starts), start_poses=[_start(p) for p in starts.values()],
        use_goal=True, goal_x=24.0, goal_y=16.0, goal_radius=3.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    for path, pose in zip(result.paths, starts.values()):
        _, x, y, _ = path_to_arrays(path)
        assert (x[0], y[0]) == pytest.approx((pose.x, pose.y), abs=1e-9)
        assert math.hypot(x[-1] - 24.0, y[-1] - 16.0) <= 3.0 + 1e-6


def test_a_goal_just_big_enough_for_the_fleet_is_planned(action: Action) -> None:
    status, result = action.run(use_goal=True, goal_x=25.0, goal_y=15.0, goal_radius=1.2)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    ends = [path_to_arrays(path)[1:3] for path in result.paths]
    for x, y in ends:
        assert math.hypot(x[-1] - 25.0, y[-1] - 15.0) <= 1.2 + 1e-6
    assert math.dist((ends[0][0][-1], ends[0][1][-1]),
                     (ends[1][0][-1], ends[1][1][-1])) >= 2.25 - 1e-3


def test_vehicles_inside_the_goal_get_at_once_a_plan_that_holds_them(action: Action) -> None:
    # As after a replay ended: every vehicle is inside the goal circle already.
    kept = action.latest_plan_stamp()
    starts = {"rover1": Pose(24.0, 15.0, 0.3), "rover2": Pose(26.5, 15.2, -1.0)}
    status, result = action.run(
        start_vehicles=list(starts), start_poses=[_start(p) for p in starts.values()],
        use_goal=True, goal_x=25.0, goal_y=15.0, goal_radius=3.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.error_msg
    assert result.error_code == Result.NONE and result.status == "at_goal"
    assert duration_to_seconds(result.final_time) == 0.0 and list(result.steering) == []
    assert list(result.vehicle_names) == action.names
    for path, pose in zip(result.paths, starts.values()):
        t, x, y, yaw = path_to_arrays(path)
        assert t.tolist() == [0.0] and path.header.frame_id == "map"
        assert (x[0], y[0], yaw[0]) == pytest.approx((pose.x, pose.y, pose.yaw), abs=1e-9)
    assert action.latest_plan_stamp() == kept, "nothing to publish: the last plan stays"


def test_every_stream_the_planner_answers_passes_the_simulators_check(action: Action) -> None:
    # rover1 a millimetre outside the goal: the fastest plan lasts hundredths of a second,
    # too short for a stream whose points must be 1 ms apart.
    kept = action.latest_plan_stamp()
    starts = {"rover1": Pose(25.0 - 3.001, 15.0, 0.0), "rover2": Pose(26.5, 15.2, -1.0)}
    status, result = action.run(
        start_vehicles=list(starts), start_poses=[_start(p) for p in starts.values()],
        use_goal=True, goal_x=25.0, goal_y=15.0, goal_radius=3.0)
    if result.error_code == Result.NONE:
        for name, stream in zip(result.vehicle_names, result.steering):
            steering_from_msg(stream, f"/{name}/steering")  # what the simulator applies
        return
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.SOLVER_FAILED and result.status == "stream_refused"
    assert "/rover" in result.error_msg and "after the previous point" in result.error_msg
    assert list(result.steering) == [] and action.latest_plan_stamp() == kept
