"""The simulator's JSON report (:meth:`World.report
<collocation_planner.runtime.world.World.report>`) as the typed
``collocation_planner_msgs/SimulatorReport`` it also publishes (``~/replay_report``): the
same fields, NaN where the JSON has null."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from geometry_msgs.msg import Pose2D

from collocation_planner_msgs.msg import SimulatorReport, VehicleReport

__all__ = ["report_message"]


def _number(value: Any) -> float:
    return math.nan if value is None else float(value)


def _pose(pose: Mapping[str, float]) -> Pose2D:
    return Pose2D(x=float(pose["x"]), y=float(pose["y"]), theta=float(pose["yaw"]))


def _vehicle(name: str, entry: Mapping[str, Any]) -> VehicleReport:
    return VehicleReport(
        name=name, command_stamp=float(entry["command_stamp"]),
        start_pose=_pose(entry["start_pose"]), final_pose=_pose(entry["final_pose"]),
        inside_goal=bool(entry["inside_goal"]), goal_distance=float(entry["goal_distance"]),
        min_obstacle_clearance=_number(entry["min_obstacle_clearance"]),
        min_separation=_number(entry["min_separation"]),
        max_plan_deviation=_number(entry["max_plan_deviation"]),
        plan_matched=bool(entry["plan_matched"]), duration=float(entry["duration"]),
        samples=int(entry["samples"]), arrival_time=_number(entry["arrival_time"]),
        replans=int(entry["replans"]))


def report_message(report: Mapping[str, Any], stamp: Any) -> SimulatorReport:
    """``report`` (the JSON document's dict) as a SimulatorReport stamped ``stamp``."""
    message = SimulatorReport(
        time=float(report["time"]), replaying=list(report["replaying"]),
        arrival_spread=_number(report["arrival_spread"]),
        goal_x=float(report["goal"]["x"]), goal_y=float(report["goal"]["y"]),
        goal_radius=float(report["goal"]["radius"]),
        all_inside_goal=bool(report["all_inside_goal"]),
        min_obstacle_clearance=_number(report["min_obstacle_clearance"]),
        min_separation=_number(report["min_separation"]),
        max_plan_deviation=_number(report["max_plan_deviation"]),
        vehicles=[_vehicle(name, entry) for name, entry in report["vehicles"].items()])
    message.header.stamp = stamp
    return message
