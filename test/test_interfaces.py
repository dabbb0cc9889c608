"""The interfaces of collocation_planner_msgs as users rely on them.

They import the generated Python package and load its type support, so they need the build
and its environment (``make test`` gives both: see ROS_ENV in the Makefile).
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any

import pytest

pytestmark = pytest.mark.ros

ERROR_CODES = {
    "NONE": 0, "UNKNOWN": 900, "INVALID_WORLD": 901, "START_OCCUPIED": 902,
    "GOAL_OCCUPIED": 903, "STALE_POSE": 904, "TIMEOUT": 905, "CANCELED": 906,
    "PREEMPTED": 907, "NO_ROUTE": 908, "SOLVER_FAILED": 909, "BUSY": 910,
    "INVALID_REQUEST": 911, "INACTIVE": 920,
}
STAGES = {
    "STAGE_ROUTE_SEARCH": 0, "STAGE_COARSE_SCREENING": 1, "STAGE_FINE_SOLVE": 2,
    "STAGE_VERIFICATION": 3,
}


@pytest.fixture(scope="module")
def msgs() -> ModuleType:
    """``collocation_planner_msgs`` with its type support loaded (imported here, not at module
    level, so that ``-m "not ros"`` collects this file without the build)."""
    try:
        from rclpy.type_support import check_for_type_support

        # From-imports: without PYTHONPATH the source folder is a namespace package.
        import collocation_planner_msgs
        from collocation_planner_msgs.action import PlanPaths
        from collocation_planner_msgs.msg import ObstacleArray
    except ImportError as error:
        pytest.fail(f"collocation_planner_msgs not importable ({error}); run `make test`")
    for interface in (PlanPaths, ObstacleArray):
        check_for_type_support(interface)  # raises without LD_LIBRARY_PATH to its lib/
    return collocation_planner_msgs


def fields(msg_type: Any) -> dict[str, str]:
    return dict(msg_type.get_fields_and_field_types())


def test_error_codes(msgs: ModuleType) -> None:
    result = msgs.action.PlanPaths.Result
    values = {name: getattr(result, name) for name in ERROR_CODES}
    assert values == ERROR_CODES
    assert result.NONE == 0
    assert len(set(values.values())) == len(values)
    assert result().error_code == result.NONE


def test_result_fields(msgs: ModuleType) -> None:
    from builtin_interfaces.msg import Duration
    from nav_msgs.msg import Path
    from trajectory_msgs.msg import JointTrajectory

    result_type = msgs.action.PlanPaths.Result
    assert fields(result_type) == {
        "error_code": "uint16",
        "error_msg": "string",
        "status": "string",
        "vehicle_names": "sequence<string>",
        "paths": "sequence<nav_msgs/Path>",
        "steering": "sequence<trajectory_msgs/JointTrajectory>",
        "final_time": "builtin_interfaces/Duration",
        "planning_time": "builtin_interfaces/Duration",
        "iterations": "uint32",
        "warm_start": "boolean",
        "checks": "collocation_planner_msgs/PlanChecks",
        "method": "string",
        "nodes": "uint32",
        "segments": "uint32",
        "degree": "uint32",
    }
    result = result_type(
        vehicle_names=["rover1"], paths=[Path()], steering=[JointTrajectory()],
        final_time=Duration(sec=149, nanosec=631_600_000),
        checks=msgs.msg.PlanChecks(goal_reached=True, min_obstacle_clearance=math.nan),
    )
    assert isinstance(result.paths[0], Path)
    assert isinstance(result.steering[0], JointTrajectory)
    assert isinstance(result.checks, msgs.msg.PlanChecks)
    assert math.isnan(result.checks.min_obstacle_clearance)


def test_goal_fields(msgs: ModuleType) -> None:
    assert fields(msgs.action.PlanPaths.Goal) == {
        "start_vehicles": "sequence<string>",
        "start_poses": "sequence<geometry_msgs/PoseStamped>",
        "use_goal": "boolean",
        "goal_x": "double",
        "goal_y": "double",
        "goal_radius": "double",
        "max_solve_time": "double",
    }
    goal = msgs.action.PlanPaths.Goal()
    assert not goal.use_goal and goal.max_solve_time == 0.0


def test_feedback(msgs: ModuleType) -> None:
    feedback = msgs.action.PlanPaths.Feedback
    assert {name: getattr(feedback, name) for name in STAGES} == STAGES
    assert fields(feedback) == {
        "stage": "uint8",
        "candidate": "string",
        "iteration": "uint32",
        "objective": "double",
        "constraint_violation": "double",
        "elapsed_time": "builtin_interfaces/Duration",
    }


def test_messages(msgs: ModuleType) -> None:
    assert fields(msgs.msg.PlanChecks) == {
        "goal_reached": "boolean",
        "min_obstacle_clearance": "double",
        "min_separation": "double",
        "max_plan_deviation": "double",
    }
    assert fields(msgs.msg.Obstacle) == {
        "id": "string", "x": "double", "y": "double", "radius": "double",
        "vx": "double", "vy": "double",
    }
    assert fields(msgs.msg.ObstacleArray) == {
        "header": "std_msgs/Header",
        "obstacles": "sequence<collocation_planner_msgs/Obstacle>",
    }
    array = msgs.msg.ObstacleArray(obstacles=[msgs.msg.Obstacle(id="obstacles/3", radius=1.5)])
    assert array.obstacles[0].vx == 0.0


def test_the_typed_twins_carry_every_field_of_their_json_topics(msgs: ModuleType) -> None:
    """PlanProgress, ReplanEvent and SimulatorReport/VehicleReport name each JSON key of
    ~/progress, ~/replan and ~/report (the report's goal as goal_x, goal_y, goal_radius)."""
    from collocation_planner.ros.simulator.report_messages import report_message

    progress = {"stage", "candidate", "iteration", "objective", "infeasibility", "elapsed_s",
                "poses_received"}
    assert progress <= set(fields(msgs.msg.PlanProgress))
    replan = {"success", "status", "latency_s", "call_s", "plan_time_s", "ahead_s",
              "warm_start", "final_time", "iterations"}
    assert replan <= set(fields(msgs.msg.ReplanEvent))
    pose = {"x": 1.0, "y": 2.0, "yaw": 0.5}
    entry = {"command_stamp": 12.5, "start_pose": pose, "final_pose": pose,
             "inside_goal": True, "goal_distance": 0.4, "min_obstacle_clearance": None,
             "min_separation": 3.0, "max_plan_deviation": 0.01, "plan_matched": True,
             "duration": 9.0, "samples": 91, "arrival_time": None, "replans": 1}
    report = {"time": 9.0, "replaying": [], "arrival_spread": None,
              "goal": {"x": 1.0, "y": 2.0, "radius": 1.5}, "all_inside_goal": True,
              "min_obstacle_clearance": None, "min_separation": 3.0,
              "max_plan_deviation": 0.01, "vehicles": {"rover1": entry}}
    message = report_message(report, msgs.msg.SimulatorReport().header.stamp)
    assert set(report) - {"goal"} <= set(fields(msgs.msg.SimulatorReport))
    assert set(entry) <= set(fields(msgs.msg.VehicleReport))
    assert (message.goal_x, message.goal_radius) == (1.0, 1.5)
    assert math.isnan(message.min_obstacle_clearance) and math.isnan(message.arrival_spread)
    vehicle = message.vehicles[0]
    assert vehicle.name == "rover1" and vehicle.final_pose.theta == 0.5
    assert math.isnan(vehicle.arrival_time) and vehicle.replans == 1
