"""Issue #5 end to end: garbage in, two callers at once, problems with no solution, load.

The nodes run as their own processes (the installed executables, as ``ros2 run`` starts
them), each group on its own ROS domain, driven by a test node. Three groups, each shared by
the tests of one class (class-scoped, so a group's processes stop before the next starts):

* :class:`TestWorld`: simulator + planner, the seed scenario at N = 21: bad poses, markers,
  goals and parameters; solver faults (infeasible, time limit, cancel, the solver process
  killed mid-solve); bad steering streams.
* :class:`TestPoses`: the planner alone, fed poses by the test: missing and stale poses, 100
  plan calls and the resident memory of the planner and its solver process.
* :class:`TestCrowd`: the planner alone with five vehicles: five callers at once and poses
  at 100 Hz per vehicle during a solve.

Plus start-up rejections (one short-lived process per bad value) and an exception inside the
solve, which no valid input causes: it is injected into a planner node run in this process
(see :func:`test_an_exception_inside_the_solve_is_answered_and_logged_with_its_traceback`).
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import ros_harness as harness
import yaml
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from rclpy.duration import Duration as RclpyDuration
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from collocation_planner.problem.scenario import MAX_OBSTACLES, Pose
from collocation_planner.ros.conversions import (
    path_to_arrays,
    pose_to_msg,
    seconds_to_duration,
    stamp_to_seconds,
)
from collocation_planner.ros.planner import inputs as planner_inputs

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

PLAN = "/collocation_planner/plan"
CANCEL = "/collocation_planner/cancel"
PROGRESS = "/collocation_planner/progress"
RESET = harness.RESET_SERVICE
REPORT = "/vehicle_simulator/report"
SOLVE_TIMEOUT = 60.0
NODES = 21


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------


def python_pid(process: harness.NodeProcess) -> int:
    """The pid of the node's Python interpreter (the wheels re-exec in place; a child that
    runs the executable would be it otherwise)."""
    pid = process.pid
    for _ in range(3):
        children = []
        for task in Path(f"/proc/{pid}/task").glob("*/children"):
            children += [int(c) for c in task.read_text().split()]
        named = [c for c in children
                 if process.executable in Path(f"/proc/{c}/cmdline").read_text(errors="replace")]
        if not named:
            return pid
        pid = named[0]
    return pid


def descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (the planner's solver process, for one)."""
    found = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        for child in (int(c) for c in task.read_text().split()):
            found += [child, *descendants(child)]
    return found


def solver_pid(process: harness.NodeProcess) -> int:
    """The pid of the planner node's solver process (waited for: it starts with the node)."""
    def find() -> int | None:
        for pid in descendants(process.pid):
            try:
                if "collocation_planner.solve.solver_process" in Path(
                    f"/proc/{pid}/cmdline").read_text(errors="replace"):
                    return pid
            except FileNotFoundError:
                continue
        return None
    return harness.wait_until(find, 30.0, what="the planner's solver process")


def rss_mb(pid: int) -> float:
    """Resident memory of ``pid`` and all its descendants (the solver process too) [MB]."""
    total = 0.0
    for member in (pid, *descendants(pid)):
        try:
            lines = Path(f"/proc/{member}/status").read_text().splitlines()
        except FileNotFoundError:  # ended meanwhile
            continue
        total += sum(int(line.split()[1]) for line in lines if line.startswith("VmRSS:"))
    return total / 1024.0


def cylinder(ns: str, marker_id: int, x: float, y: float, radius: float,
             kind: int = Marker.CYLINDER, action: int = Marker.ADD) -> Marker:
    marker = Marker(ns=ns, id=marker_id, type=kind, action=action)
    marker.header.frame_id = "map"
    marker.pose.position.x, marker.pose.position.y = float(x), float(y)
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = 2.0 * radius
    marker.scale.z = 1.0
    return marker


def delete_all(ns: str) -> Marker:
    return Marker(ns=ns, action=Marker.DELETEALL)


def pose_msg(test: harness.TestNode, x: float, y: float, yaw: float = 0.0) -> PoseStamped:
    return pose_to_msg(Pose(x, y, yaw), "map", test.node.get_clock().now().to_msg())


def count_in(text: str, needle: str) -> int:
    return text.count(needle)


class Group(harness.NodeGroup):
    """Node processes on one private domain, the test node and what it collects (no
    simulator when ``simulator`` is None)."""

    def __init__(self, tmp: Path, salt: int, params_file: Path, planner: Mapping[str, Any],
                 simulator: Mapping[str, Any] | None) -> None:
        self._publishers: dict[str, Any] = {}
        super().__init__(tmp, salt, f"robustness_{salt}", params_file, planner, simulator,
                         with_simulator=simulator is not None)

    def connect(self) -> None:
        self.test.collect(String, PROGRESS)
        for name in self.names:
            self.test.collect(PathMsg, f"/{name}/plan", latched=True)
        if self.simulator is not None:
            self.test.collect(String, REPORT, latched=True)
            for name in self.names:
                self.test.collect(PoseStamped, f"/{name}/pose")
            self.test.wait_for_service(RESET, 30.0)
        self.test.wait_for_service(PLAN, 30.0)
        super().connect()

    def plan(self, timeout: float = SOLVE_TIMEOUT) -> dict[str, Any]:
        success, answer = self.test.call_trigger(PLAN, timeout)
        assert success == answer["success"], answer
        return answer

    def publisher(self, msg_type: Any, topic: str, subscribers: int = 1) -> Any:
        """A volatile publisher, once ``subscribers`` readers (planner, simulator) match."""
        new = topic not in self._publishers
        if new:
            self._publishers[topic] = self.test.publisher(msg_type, topic)
        publisher = self._publishers[topic]
        harness.wait_until(lambda: publisher.get_subscription_count() >= subscribers, 10.0,
                           what=f"{subscribers} subscribers of {topic}")
        if new:
            # Our side has matched; give the readers' side a moment to match us too (a
            # best-effort reader drops samples of a writer it does not know yet).
            time.sleep(0.3)
        return publisher

    def publish(self, msg_type: Any, topic: str, *messages: Any, subscribers: int = 1,
                settle: float = 0.5) -> None:
        publisher = self.publisher(msg_type, topic, subscribers)
        for msg in messages:
            publisher.publish(msg)
        time.sleep(settle)

    def publish_until(self, msg_type: Any, topic: str, message: Any,
                      arrived: Callable[[float], Any]) -> Any:
        """Publish ``message`` once a second until ``arrived`` says it took effect
        (:func:`harness.publish_until`); its value."""
        return harness.publish_until(self.publisher(msg_type, topic), message, arrived,
                                     timeout=10.0, resend=1.0)

    def wait_for_log(self, process: harness.NodeProcess, needle: str, timeout: float = 10.0,
                     times: int = 1) -> str:
        """The log once ``needle`` is in it ``times`` times."""
        return harness.wait_until(
            lambda: process.log() if process.log().count(needle) >= times else None,
            timeout, what=f"'{needle}' {times} x in the {process.executable} log",
        )


# ---------------------------------------------------------------------------------------------
# Simulator + planner: bad input, solver faults, steering streams
# ---------------------------------------------------------------------------------------------


#: A world with no plan (see the infeasible test), and the values it replaces (set in this
#: order, each step a valid world). The goal circle (18.5, 15.5), radius 1.15 m, is big enough
#: for the packing bound (1.125 m for two vehicles 2.25 m apart) but the seed's obstacle 4 at
#: (17.5, 15.5), radius 1.8 m, covers all of it but a cap 2.11 m across: no two points of it
#: are 2.25 m apart. At N = 65 Ipopt takes about 990 iterations (7 s here) to say so.
INFEASIBLE = {"goal.x": 18.5, "goal.y": 15.5, "goal.radius": 1.15, "collocation.nodes": 65}
FEASIBLE = {"goal.x": 25.0, "goal.y": 15.0, "goal.radius": 2.5, "collocation.nodes": NODES}


class World(Group):
    def reset(self) -> None:
        """Vehicles back at their starts, and the planner has heard it."""
        harness.reset_simulator(self.test, self.names, self.scenario.starts, settle=0.2)

    def markers(self, *markers: Marker, resend: float = 2.0) -> None:
        """Publish one MarkerArray; return once planner and simulator have both taken it."""
        publisher = self.publisher(MarkerArray, "/obstacles", subscribers=2)
        harness.publish_until_logged(publisher, MarkerArray(markers=list(markers)),
                                     [self.planner, self.simulator], "obstacles now",
                                     resend=resend)

    def latched_plan_stamp(self, vehicle: str) -> float:
        """What a subscriber that starts now receives on ``/<vehicle>/plan``."""
        late = harness.TestNode("late_subscriber")
        try:
            late.collect(PathMsg, f"/{vehicle}/plan", latched=True)
            message = harness.wait_until(lambda: late.received(f"/{vehicle}/plan"), 10.0,
                                         what="the latched plan")[0]
            return stamp_to_seconds(message.header.stamp)
        finally:
            late.close()


#: Replays at this speed-up (a 150 s plan replays in 0.15 s).
TIME_SCALE = 1000.0


@pytest.fixture(scope="class")
def world(tmp_path_factory: pytest.TempPathFactory) -> Iterator[World]:
    common = {"collocation.nodes": NODES}
    group = World(
        tmp_path_factory.mktemp("robust_world"), 41, harness.config_file("seed_scenario.yaml"),
        planner=common, simulator={**common, "time_scale": TIME_SCALE, "rate": 50.0},
    )
    # A pose stream of a vehicle the scenario does not have, from the start (the planner
    # scans the graph every 2 s; test_unknown_vehicle... looks at its log much later).
    group.ghost = group.test.publisher(PoseStamped, "/ghost/pose")
    group.ghost.publish(pose_msg(group.test, 1.0, 2.0))
    try:
        yield group
    finally:
        group.close()


def set_planner_parameters(world: World, values: Mapping[str, Any]) -> None:
    """Set the planner's parameters in ``values``' order (each step a valid world)."""
    for name, value in values.items():
        assert harness.set_parameter(world.test, "collocation_planner", name, value).successful


@pytest.fixture
def good_plan(world: World) -> dict[str, Any]:
    """A successful plan of the world as it is (vehicles at their starts), made for the test
    that asks: the latest plan the planner latched."""
    world.reset()
    answer = world.plan()
    assert answer["success"], answer
    return answer


@pytest.fixture
def infeasible(world: World, good_plan: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """The planner's world made INFEASIBLE (at N = 65 Ipopt needs ~990 iterations, several
    seconds, to say so) after ``good_plan``, which it yields; FEASIBLE again afterwards."""
    set_planner_parameters(world, INFEASIBLE)
    try:
        yield good_plan
    finally:
        set_planner_parameters(world, FEASIBLE)


class TestWorld:
    def test_bad_poses_are_refused_naming_field_and_value_and_the_plan_uses_good_ones(
        self, world: World
    ) -> None:
        world.reset()
        nan_pose = pose_msg(world.test, math.nan, 0.0)
        inf_pose = pose_msg(world.test, 0.0, math.inf)
        zero_q = pose_msg(world.test, 1.0, 1.0)
        zero_q.pose.orientation.w = 0.0
        # The planner reads poses best-effort: until it has matched our new publisher it
        # drops what we send, so send until it has said so (it says so once per kind of
        # fault and vehicle every few seconds, however many come).
        expected = {
            "/rover1/pose": ((nan_pose, zero_q), (
                "/rover1/pose pose.position = (nan, 0.0): must be finite",
                "/rover1/pose pose.orientation = (0.0, 0.0, 0.0, 0.0): quaternion has zero "
                "length")),
            "/rover2/pose": ((inf_pose,), ("/rover2/pose pose.position = (0.0, inf): must be "
                                           "finite",)),
        }

        def logged() -> bool:
            log = world.planner.log()
            return all(text in log for _, texts in expected.values() for text in texts)

        deadline = time.monotonic() + 10.0
        while not logged() and time.monotonic() < deadline:
            for topic, (messages, _) in expected.items():
                world.publish(PoseStamped, topic, *messages, subscribers=2, settle=0.0)
            time.sleep(0.3)
        assert logged(), world.planner.log()

        answer = world.plan()
        assert answer["success"], answer
        assert answer["start_sources"] == {"rover1": "pose", "rover2": "pose"}
        rejected = answer["rejected_inputs"]
        assert rejected["/rover1/pose"]["count"] >= 2, rejected
        assert any("nan" in e for e in rejected["/rover1/pose"]["errors"]), rejected
        assert any("zero length" in e for e in rejected["/rover1/pose"]["errors"]), rejected
        assert any("inf" in e for e in rejected["/rover2/pose"]["errors"]), rejected
        # Planned from the simulator's poses (the starts), not from the refused ones.
        for name, start in zip(world.names, world.scenario.starts):
            path = next(m for m in world.test.received(f"/{name}/plan")
                        if abs(stamp_to_seconds(m.header.stamp) - answer["plan_stamp"]) < 1e-6)
            _, x, y, _ = path_to_arrays(path)
            assert (x[0], y[0]) == pytest.approx((start.x, start.y), abs=1e-9)
        # The next answer reports only what was refused since this one.
        assert "rejected_inputs" in answer
        world.alive()

    def test_bad_markers_are_refused_and_non_cylinders_ignored_with_a_warning(
        self, world: World
    ) -> None:
        world.reset()
        nan_marker = cylinder("bad", 0, math.nan, 3.0, 1.0)
        zero = cylinder("bad", 1, 40.0, 3.0, 0.0)
        negative = cylinder("bad", 2, 40.0, 6.0, -0.5)
        cube = cylinder("bad", 3, 40.0, 9.0, 1.0, kind=Marker.CUBE)
        good = cylinder("ok", 0, 40.0, -10.0, 0.5)
        world.markers(nan_marker, zero, negative, cube, good)
        for process in (world.planner, world.simulator):
            log = world.wait_for_log(process, "marker bad/3: type 1 is not a CYLINDER")
            assert "marker bad/0 pose.position = (nan, 3.0): must be finite" in log
            assert "marker bad/1 scale.x = 0.0" in log
            assert "marker bad/2 scale.x = -1.0" in log

        answer = world.plan()
        assert answer["success"], answer
        assert [40.0, -10.0, 0.5] in answer["obstacles"]
        assert len(answer["obstacles"]) == len(world.scenario.obstacles) + 1
        assert answer["rejected_inputs"]["/obstacles"]["count"] == 4, answer["rejected_inputs"]
        assert "/rover1/pose" not in answer["rejected_inputs"]
        world.markers(delete_all("ok"))
        world.alive()

    def test_thousands_of_markers_get_a_clear_refusal_and_a_short_log(
        self, world: World
    ) -> None:
        crowd = [cylinder("crowd", i, 100.0 + (i % 50), 100.0 + i // 50, 0.2)
                 for i in range(3000)]
        cubes = [cylinder("cubes", i, 0.0, 0.0, 1.0, kind=Marker.CUBE) for i in range(1000)]
        world.markers(*crowd, *cubes, resend=30.0)  # a resend would double the log
        log = world.wait_for_log(world.planner, "3006 obstacles now")
        assert count_in(log, "is not a CYLINDER") <= 10, "the log is summarised"
        assert "and 995 more like these" in log

        answer = world.plan()
        assert not answer["success"] and answer["status"] == "invalid_world", answer
        assert answer["field"] == "obstacles" and answer["value"] == "3006", answer
        assert f"at most {MAX_OBSTACLES}" in answer["error"], answer
        assert answer["rejected_inputs"]["/obstacles"]["count"] == 1000
        assert len(answer["rejected_inputs"]["/obstacles"]["errors"]) <= 3

        already = count_in(world.planner.log(), "/obstacles: 6 obstacles now")
        world.markers(delete_all("crowd"))
        world.wait_for_log(world.planner, "/obstacles: 6 obstacles now", times=already + 1)
        world.alive()

    def test_an_obstacle_over_a_start_or_over_the_whole_goal_is_named(
        self, world: World
    ) -> None:
        world.reset()
        start = world.scenario.starts[1]
        world.markers(cylinder("block", 7, start.x + 0.3, start.y, 1.0))
        answer = world.plan()
        assert answer["status"] == "invalid_world", answer
        assert answer["field"] == "start (rover2)", answer
        assert "marker block/7" in answer["error"] and "rover2" in answer["error"], answer

        goal = world.scenario.goal
        world.markers(cylinder("block", 7, goal.x + 0.5, goal.y, goal.radius + 1.0))
        answer = world.plan()
        assert answer["status"] == "invalid_world", answer
        assert answer["field"] == "goal", answer
        assert "the whole goal circle lies inside obstacle" in answer["error"], answer
        assert "marker block/7" in answer["error"], answer
        world.markers(Marker(ns="block", id=7, action=Marker.DELETE))
        world.alive()

    def test_a_nan_goal_is_refused_and_an_enclosed_goal_fails_with_a_reason(
        self, world: World
    ) -> None:
        world.reset()
        goal = world.scenario.goal
        harness.publish_until_logged(
            world.publisher(PoseStamped, "/goal_pose", subscribers=2),
            pose_msg(world.test, math.nan, goal.y), [world.planner, world.simulator],
            "rejected goal: /goal_pose pose.position = (nan, 15.0)")
        ring = [cylinder("ring", i, goal.x + 4.5 * math.cos(a), goal.y + 4.5 * math.sin(a), 2.0)
                for i, a in enumerate(np.linspace(0, 2 * math.pi, 8, endpoint=False))]
        world.markers(*ring)
        answer = world.plan()
        assert not answer["success"] and answer["status"] == "no_route", answer
        assert "rover1" in answer["error"] and "enclosed" in answer["error"], answer
        assert answer["goal"] == [goal.x, goal.y, goal.radius], "the NaN goal was not taken"
        assert "/goal_pose" in answer["rejected_inputs"]
        world.markers(delete_all("ring"))
        world.alive()

    def test_overlapping_obstacles_are_planned_around_and_replayed_clear(
        self, world: World, good_plan: dict[str, Any]
    ) -> None:
        good = good_plan
        world.reset()
        path = next(m for m in world.test.received("/rover1/plan")
                    if abs(stamp_to_seconds(m.header.stamp) - good["plan_stamp"]) < 1e-6)
        _, x, y, _ = path_to_arrays(path)
        cx, cy = float(x[len(x) // 2]), float(y[len(y) // 2])
        pair = [(cx - 0.6, cy, 1.2), (cx + 0.6, cy + 0.3, 1.2)]  # overlap by 1.1 m
        world.markers(*(cylinder("pair", i, *c) for i, c in enumerate(pair)))
        answer = world.plan()
        assert answer["success"], answer
        for name in world.names:
            path = next(m for m in world.test.received(f"/{name}/plan")
                        if abs(stamp_to_seconds(m.header.stamp) - answer["plan_stamp"]) < 1e-6)
            _, px, py, _ = path_to_arrays(path)
            for ox, oy, r in pair:
                assert np.hypot(px - ox, py - oy).min() - r >= -1e-3, (name, ox, oy)
        report = harness.wait_for_report(world.test, world.names, answer["plan_stamp"], 30.0)
        for name in world.names:
            assert report["vehicles"][name]["min_obstacle_clearance"] >= -1e-3, report
            assert report["vehicles"][name]["inside_goal"], report
        world.markers(delete_all("pair"))

    def test_a_pose_of_an_unknown_vehicle_is_ignored_and_logged_once(self, world: World) -> None:
        world.ghost.publish(pose_msg(world.test, 1.0, 2.0))
        log = world.wait_for_log(world.planner, "ignoring /ghost/pose")
        # Logged once, however many graph scans (every 2 s) have seen it since.
        time.sleep(2.5)
        assert count_in(world.planner.log(), "ignoring /ghost/pose") == 1, log
        world.alive()

    @pytest.mark.parametrize(
        ("name", "value", "shown"),
        [
            # Out of an integer's declared range (rclpy's reason) ...
            ("collocation.nodes", 2, "value: 2"),
            ("collocation.nodes", 5000, "value: 5000"),
            # ... or out of the table's range, refused by the validation with field and unit.
            ("vehicle.speed", -1.0, "= -1.0: must be >= 0.001 and <= 100 [m/s]"),
            ("vehicle.speed", 1e300, "= 1e+300: must be >= 0.001 and <= 100 [m/s]"),
            ("weights.control", -1.0, "= -1.0: must be >= 0"),
            ("weights.time", -0.5, "= -0.5: must be >= 0"),
            ("pose_timeout", -1.0, "= -1.0: must be >= 0"),
            ("goal.x", 1e300, "= 1e+300: must be >= -1e+06 and <= 1e+06 [m]"),
            ("vehicle.speed", 0.0, "= 0.0: must be >= 0.001"),
            ("vehicle.wheelbase", 0.0, "= 0.0: must be >= 0.01"),
            ("goal.radius", 0.0, "= 0.0: must be > 0"),
            ("start.x", [0.0, 0.0, 5.0], "= [0.0, 0.0, 5.0]: has 3 entries for 2 vehicles"),
            ("goal.x", math.nan, "= nan: must be finite"),
        ],
    )
    def test_out_of_range_parameters_are_rejected_at_runtime_naming_the_value(
        self, world: World, name: str, value: Any, shown: str
    ) -> None:
        before = harness.get_parameter(world.test, "collocation_planner", name)
        result = harness.set_parameter(world.test, "collocation_planner", name, value)
        assert not result.successful
        assert name in result.reason and shown in result.reason, result.reason
        assert harness.get_parameter(world.test, "collocation_planner", name) == before
        if name != "pose_timeout":  # the simulator has no such parameter
            result = harness.set_parameter(world.test, "vehicle_simulator", name, value)
            assert not result.successful and name in result.reason, result.reason
        world.alive()

    def test_a_pose_rate_the_timer_cannot_run_is_refused_and_poses_keep_flowing(
        self, world: World
    ) -> None:
        result = harness.set_parameter(world.test, "vehicle_simulator", "rate", 1e-12)
        assert not result.successful, result.reason
        assert "'rate' = 1e-12: must be >= 0.01" in result.reason, result.reason
        world.alive()

    def test_a_valid_runtime_change_is_taken(self, world: World) -> None:
        result = harness.set_parameter(world.test, "collocation_planner", "weights.control", 0.5)
        assert result.successful, result.reason
        assert harness.get_parameter(world.test, "collocation_planner", "weights.control") == 0.5
        assert harness.set_parameter(world.test, "collocation_planner", "weights.control",
                             0.0).successful

    def test_a_goal_too_small_for_the_fleet_is_refused_and_the_node_keeps_running(
        self, world: World
    ) -> None:
        # Two vehicles kept 2.25 m apart need a goal radius of 1.125 m (packing bound).
        result = harness.set_parameter(world.test, "collocation_planner", "goal.radius", 1.0)
        assert not result.successful
        assert "'goal.radius' = 1.0" in result.reason and "1.125 m" in result.reason, \
            result.reason
        assert harness.get_parameter(world.test, "collocation_planner", "goal.radius") == \
            FEASIBLE["goal.radius"]
        world.alive()

    @pytest.mark.slow
    def test_an_infeasible_problem_names_the_violated_constraints_and_keeps_the_last_plan(
        self, world: World, infeasible: dict[str, Any]
    ) -> None:
        good = infeasible
        world.reset()
        # Two vehicles 2.25 m apart cannot both end in the free cap of the goal circle
        # (INFEASIBLE), which no up-front check can prove. Ipopt needs ~990 iterations to say
        # so: several seconds alone, near a minute on a loaded machine.
        answer = world.plan(timeout=4 * SOLVE_TIMEOUT)
        assert not answer["success"], answer
        assert answer["status"] not in ("timeout", "cancelled", "error"), answer
        assert answer["status"] in answer["error"], "Ipopt's status is named"
        assert "most violated:" in answer["error"], answer
        assert "rover" in answer["error"] and "at t = " in answer["error"], answer
        assert answer["plan_stamp"] is None
        for name in world.names:
            assert world.latched_plan_stamp(name) == pytest.approx(good["plan_stamp"])
        world.alive()

    def test_max_solve_time_ends_a_long_solve_with_timeout(
        self, world: World, infeasible: dict[str, Any]
    ) -> None:
        # Unlimited, Ipopt takes ~990 iterations to call INFEASIBLE infeasible.
        assert harness.set_parameter(world.test, "collocation_planner", "max_solve_time",
                             0.3).successful
        try:
            answer = world.plan()
        finally:
            assert harness.set_parameter(world.test, "collocation_planner", "max_solve_time",
                                 120.0).successful
        assert not answer["success"] and answer["status"] == "timeout", answer
        assert "max_solve_time = 0.3 s" in answer["error"], answer
        assert answer["wall_time_s"] >= 0.3

    def test_cancel_aborts_a_running_solve_within_a_second(
        self, world: World, infeasible: dict[str, Any]
    ) -> None:
        world.test.clear(PROGRESS)
        call = world.test.call_trigger_async(PLAN, 10.0)
        # Well into the (infeasible, long) solve.
        harness.wait_until(
            lambda: any(json.loads(m.data)["iteration"] >= 30
                        for m in world.test.received(PROGRESS)),
            30.0, what="30 Ipopt iterations",
        )
        cancelled_at = time.monotonic()
        ok, ack = world.test.call_trigger(CANCEL, 5.0)
        ok_plan, answer = call(5.0)
        latency = time.monotonic() - cancelled_at
        assert ok and ack["status"] == "cancel_requested", ack
        assert not ok_plan and answer["status"] == "cancelled", answer
        assert latency < 1.0, latency
        print(f"cancel latency {latency:.3f} s")
        world.alive()

    def test_a_solver_process_killed_mid_solve_is_answered_and_the_next_call_plans(
        self, world: World, infeasible: dict[str, Any]
    ) -> None:
        good = infeasible
        victim = solver_pid(world.planner)
        world.test.clear(PROGRESS)
        call = world.test.call_trigger_async(PLAN, 30.0)  # infeasible: a long solve
        harness.wait_until(
            lambda: any(json.loads(m.data)["iteration"] >= 5
                        for m in world.test.received(PROGRESS)),
            30.0, what="5 Ipopt iterations",
        )
        os.kill(victim, signal.SIGKILL)  # as the out-of-memory killer would
        ok, answer = call(10.0)
        assert not ok and answer["status"] == "error", answer
        assert "solver process was killed by signal 9" in answer["error"], answer
        for name in world.names:
            assert world.latched_plan_stamp(name) == pytest.approx(good["plan_stamp"])
        set_planner_parameters(world, FEASIBLE)
        world.reset()
        answer = world.plan()
        assert answer["success"], answer
        assert solver_pid(world.planner) != victim, "a new solver process"
        world.alive()

    def test_bad_steering_streams_are_rejected_with_a_logged_error(self, world: World) -> None:
        world.reset()
        stamp = world.test.node.get_clock().now().to_msg()

        def stream(times: Sequence[float], angles: Sequence[float],
                   joints: Sequence[str] = ("steering",)) -> JointTrajectory:
            msg = JointTrajectory(joint_names=list(joints))
            msg.header.stamp = stamp
            msg.points = [
                JointTrajectoryPoint(positions=[a], time_from_start=seconds_to_duration(t))
                for t, a in zip(times, angles)
            ]
            return msg

        bad = [
            (stream([0.0, 1.0, 1.0], [0.0, 0.1, 0.2]), "points[2].time_from_start = 1.0"),
            (stream([], []), "points = []: a steering stream needs points"),
            (stream([0.0, 1.0], [0.0, math.nan]), "points[1].positions[0] = nan"),
            (stream([0.0, 1.0], [0.0, 0.1], ("wheel",)), "joint_names = ['wheel']"),
        ]
        # One at a time: the simulator keeps only the newest stream a vehicle was sent (a
        # burst of them is not a queue), so each waits for its answer in the log.
        for msg, text in bad:
            world.publish(JointTrajectory, "/rover2/steering", msg)
            log = world.wait_for_log(world.simulator, f"/rover2/steering {text}")
        assert count_in(log, "rejected steering stream for 'rover2'") == len(bad)
        # rover2 has not moved.
        world.test.clear("/rover2/pose")
        pose = harness.wait_until(lambda: world.test.received("/rover2/pose"), 5.0)[-1]
        start = world.scenario.starts[1]
        assert (pose.pose.position.x, pose.pose.position.y) == (start.x, start.y)
        world.alive()

    def test_a_new_stream_during_a_replay_replaces_it(self, world: World) -> None:
        world.reset()
        clock = world.test.node.get_clock()

        def straight(duration: float, angle: float) -> JointTrajectory:
            msg = JointTrajectory(joint_names=["steering"])
            msg.header.stamp = clock.now().to_msg()
            msg.points = [JointTrajectoryPoint(positions=[angle], time_from_start=Duration()),
                          JointTrajectoryPoint(positions=[angle],
                                               time_from_start=seconds_to_duration(duration))]
            return msg

        long = straight(20000.0, 0.0)  # 20 s of wall time at TIME_SCALE
        world.test.clear("/rover2/pose")

        def along() -> bool:
            return any(p.pose.position.x > 20.0 for p in world.test.received("/rover2/pose"))

        # Until rover2 is 20 m along (else the short stream starts where the long never began).
        world.publish_until(JointTrajectory, "/rover2/steering", long,
                            lambda s: harness.wait_until(along, s, what="rover2 along +x"))
        short = straight(100.0, -0.2)
        world.publish(JointTrajectory, "/rover2/steering", short, settle=0.0)
        report = harness.wait_for_report(world.test, ["rover2"],
                                         stamp_to_seconds(short.header.stamp), 10.0)
        entry = report["vehicles"]["rover2"]
        assert entry["duration"] == pytest.approx(100.0)
        # It started where the long replay had taken rover2 (straight along +x).
        assert entry["start_pose"]["x"] > 20.0, entry
        assert entry["start_pose"]["y"] == pytest.approx(world.scenario.starts[1].y, abs=1e-6)
        assert "replacing the running replay" in world.simulator.log()
        world.alive()

    def test_a_plan_that_comes_after_its_replay_ended_revises_the_report(
        self, world: World
    ) -> None:
        # At a high time_scale a stall of the machine between a plan's steering stream and
        # its Path outlasts the replay; here the Path comes a whole second late.
        world.reset()
        msg = JointTrajectory(joint_names=["steering"])
        msg.header.stamp = world.test.node.get_clock().now().to_msg()
        msg.points = [JointTrajectoryPoint(positions=[0.1], time_from_start=Duration()),
                      JointTrajectoryPoint(positions=[-0.1],
                                           time_from_start=seconds_to_duration(120.0))]
        stamp = stamp_to_seconds(msg.header.stamp)
        driven = world.test.collect(PathMsg, "/rover2/simulated_path", latched=True)
        world.publish(JointTrajectory, "/rover2/steering", msg, settle=0.0)
        report = harness.wait_for_report(world.test, ["rover2"], stamp, 10.0)
        assert not report["vehicles"]["rover2"]["plan_matched"], report
        path = harness.wait_until(
            lambda: next((m for m in driven if abs(stamp_to_seconds(m.header.stamp) - stamp)
                          < 1e-6), None), 10.0, what="rover2's simulated path")
        time.sleep(1.0)
        # The plan it drove exactly, until a report compares it (this /rover2/plan writer is new).
        report = world.publish_until(
            PathMsg, "/rover2/plan", path,
            lambda s: harness.wait_for_report(world.test, ["rover2"], stamp, s, planned=True))
        assert report["vehicles"]["rover2"]["max_plan_deviation"] < 1e-6, report
        assert "rover2: the plan came after its replay ended" in world.simulator.log()
        world.alive()


# ---------------------------------------------------------------------------------------------
# The planner alone, poses from the test: missing and stale poses, 100 calls
# ---------------------------------------------------------------------------------------------

POSE_TIMEOUT = 1.0


class PosePump:
    """Publishes each vehicle's pose at ``rate`` Hz on a thread, stamped now (plus
    ``ahead[name]`` seconds for a vehicle whose clock runs ahead)."""

    def __init__(self, group: Group, poses: Mapping[str, Pose], rate: float,
                 ahead: Mapping[str, float] | None = None) -> None:
        self.group = group
        self.poses = dict(poses)
        self.ahead = {name: RclpyDuration(seconds=s) for name, s in (ahead or {}).items()}
        self.period = 1.0 / rate
        self.sent = {name: 0 for name in poses}
        self.publishers = {name: group.publisher(PoseStamped, f"/{name}/pose")
                           for name in poses}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        clock = self.group.test.node.get_clock()
        next_time = time.monotonic()
        while not self._stop.is_set():
            now = clock.now()
            for name, pose in list(self.poses.items()):
                stamp = (now + self.ahead[name]).to_msg() if name in self.ahead else now.to_msg()
                self.publishers[name].publish(pose_to_msg(pose, "map", stamp))
                self.sent[name] += 1
            next_time += self.period
            self._stop.wait(max(0.0, next_time - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


def plan_until(group: Group, condition: Callable[[dict[str, Any]], bool],
               timeout: float = 15.0) -> dict[str, Any]:
    """Plan until an answer meets ``condition`` (a new best-effort pose publisher may take a
    moment to be heard); that answer."""
    deadline = time.monotonic() + timeout
    while True:
        answer = group.plan()
        if condition(answer) or time.monotonic() > deadline:
            return answer
        time.sleep(0.2)


@pytest.fixture(scope="class")
def lone(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Group]:
    group = Group(tmp_path_factory.mktemp("robust_lone"), 43,
                  harness.config_file("seed_scenario.yaml"),
                  planner={"collocation.nodes": NODES, "pose_timeout": POSE_TIMEOUT},
                  simulator=None)
    try:
        yield group
    finally:
        group.close()


class TestPoses:
    def test_a_vehicle_without_a_pose_plans_from_its_scenario_start_and_is_named(
        self, lone: Group
    ) -> None:
        answer = lone.plan()
        assert answer["success"], answer
        assert answer["missing_poses"] == ["rover1", "rover2"]
        assert answer["start_sources"] == {"rover1": "scenario", "rover2": "scenario"}

        # Only rover1 speaks: rover2 is still named.
        pump = PosePump(lone, {"rover1": Pose(0.3, 0.2, 0.0)}, rate=20.0)
        try:
            answer = plan_until(lone, lambda a: a["start_sources"]["rover1"] == "pose")
        finally:
            pump.stop()
        assert answer["success"], answer
        assert answer["missing_poses"] == ["rover2"]
        assert answer["start_sources"] == {"rover1": "pose", "rover2": "scenario"}

    def test_a_pose_that_went_stale_is_named_and_no_plan_is_made(self, lone: Group) -> None:
        starts = dict(zip(lone.names, lone.scenario.starts))
        pump = PosePump(lone, starts, rate=20.0)
        try:
            answer = plan_until(lone, lambda a: not a["missing_poses"])
            assert answer["success"], answer
            assert all(age < POSE_TIMEOUT for age in answer["pose_age_s"].values()), answer
            del pump.poses["rover2"]  # rover2 falls silent
            time.sleep(POSE_TIMEOUT + 0.3)
            answer = lone.plan()
            assert not answer["success"] and answer["status"] == "stale_pose", answer
            assert list(answer["stale_poses"]) == ["rover2"], answer
            assert answer["stale_poses"]["rover2"] > POSE_TIMEOUT
            assert "rover2" in answer["error"] and "rover1" not in answer["error"], answer
            pump.poses["rover2"] = starts["rover2"]  # speaks again
            time.sleep(0.3)
            answer = lone.plan()
            assert answer["success"], answer
        finally:
            pump.stop()

    def test_a_pose_stamped_far_in_the_future_is_warned_about_and_used_as_if_stamped_now(
        self, lone: Group
    ) -> None:
        # rover1's clock runs 1000 s ahead; rover2's is right. ros.planner.inputs documents: the
        # pose is used (as the start), its latency is not reported, and a warning names it.
        ahead = 1000.0
        assert ahead > planner_inputs.FUTURE_STAMP_TOLERANCE
        poses = {"rover1": Pose(0.4, 0.3, 0.0), "rover2": lone.scenario.starts[1]}
        pump = PosePump(lone, poses, rate=20.0, ahead={"rover1": ahead})
        try:
            # The warning shows the future-stamped poses arrive; the first plan after it
            # closes the answer window of the previous test's poses (stamped now, from the
            # same publishers), the second reports only this pump's.
            log = lone.wait_for_log(lone.planner, "in the future", timeout=15.0)
            time.sleep(0.3)
            lone.plan()
            time.sleep(0.3)
            answer = lone.plan()
        finally:
            pump.stop()
        assert answer["success"], answer
        assert answer["start_sources"] == {"rover1": "pose", "rover2": "pose"}, answer
        # Used as if stamped on arrival: not refused as stale, no negative latency.
        assert answer["pose_latency_s"]["rover1"] is None, answer
        assert answer["pose_latency_s"]["rover2"] is not None, answer
        assert 0.0 <= answer["pose_latency_s"]["rover2"] < ahead, answer
        warning = [line for line in log.splitlines() if "in the future" in line]
        assert warning and "rover1" in warning[0] and "used as if stamped now" in warning[0]
        shown = float(warning[0].split("stamped ")[1].split(" s in the future")[0])
        assert abs(shown - ahead) < 5.0, warning[0]
        assert not any("rover2" in line for line in warning), warning
        # The plan starts from the future-stamped pose, not from the scenario's start.
        seen: list[tuple[float, float]] = []

        def first_point() -> tuple[float, float] | None:
            paths = lone.test.received("/rover1/plan")
            if not paths:
                return None
            _, x, y, _ = path_to_arrays(paths[-1])
            seen.append((float(x[0]), float(y[0])))
            return seen[-1] if math.hypot(x[0] - 0.4, y[0] - 0.3) < 1e-6 else None

        harness.wait_until(first_point, 10.0,
                           what=f"rover1's plan from the future-stamped pose ({seen[-1:]})")
        lone.alive()

    @pytest.mark.slow
    def test_a_hundred_plan_calls_are_all_answered_and_memory_stays_flat(
        self, lone: Group
    ) -> None:
        # Stale poses have their own test; here a pump stall on a loaded machine (3 s seen in
        # CI) must not turn calls into stale_pose refusals.
        assert harness.set_parameter(lone.test, "collocation_planner", "pose_timeout",
                                     0.0).successful
        pump = PosePump(lone, dict(zip(lone.names, lone.scenario.starts)), rate=20.0)
        pid = python_pid(lone.planner)
        try:
            # A new publisher takes a moment to be heard; until then the previous test's poses
            # age past pose_timeout.
            plan_until(lone, lambda a: a["success"] and not a["missing_poses"])
            answers = []
            rss = {}
            started = time.monotonic()
            for k in range(100):
                answers.append(lone.plan())
                if k + 1 in (10, 100):
                    rss[k + 1] = rss_mb(pid)
            elapsed = time.monotonic() - started
        finally:
            pump.stop()
        failed = [a for a in answers if not a["success"]]
        assert len(answers) == 100 and not failed, failed[:3]
        growth = rss[100] - rss[10]
        print(f"100 calls in {elapsed:.1f} s; planner RSS {rss[10]:.1f} -> {rss[100]:.1f} MB "
              f"(+{growth:.1f} MB after the first ten); "
              f"{sum(a['warm_start'] for a in answers)} warm starts")
        assert growth < 50.0, rss
        lone.alive()


# ---------------------------------------------------------------------------------------------
# Five vehicles: five callers at once, poses at 100 Hz during a solve
# ---------------------------------------------------------------------------------------------

FIVE = {
    "vehicles": ["car1", "car2", "car3", "car4", "car5"],
    "start": {"x": [0.0] * 5, "y": [0.0, 4.0, 8.0, 12.0, 16.0], "yaw": [0.0] * 5},
    "vehicle": {"speed": 0.2, "wheelbase": 2.0, "max_steering": 1.5707963267948966},
    "goal": {"x": 20.0, "y": 8.0, "radius": 3.0},
    "obstacles": {"x": [10.0], "y": [3.0], "radius": [1.5]},
    "min_separation": 2.25,
    "collocation": {"nodes": NODES},
    "frame_id": "map",
}


@pytest.fixture(scope="class")
def crowd(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Group]:
    tmp = tmp_path_factory.mktemp("robust_crowd")
    params = tmp / "five.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": FIVE}}))
    group = Group(tmp, 47, params, planner={"pose_timeout": 0.0}, simulator=None)
    try:
        yield group
    finally:
        group.close()


class TestCrowd:
    def test_five_callers_at_once_all_get_a_plan_or_busy_and_the_node_answers_after(
        self, crowd: Group
    ) -> None:
        from std_srvs.srv import Trigger

        clients = [crowd.test.node.create_client(Trigger, PLAN) for _ in range(5)]
        for client in clients:
            assert client.wait_for_service(timeout_sec=10.0)
        done = [threading.Event() for _ in clients]
        futures = []
        for client, event in zip(clients, done):
            future = client.call_async(Trigger.Request())
            future.add_done_callback(lambda _f, event=event: event.set())
            futures.append(future)
        for event in done:
            assert event.wait(SOLVE_TIMEOUT), "every call is answered"
        answers = [json.loads(f.result().message) for f in futures]
        planned = [a for a in answers if a["success"]]
        busy = [a for a in answers if a["status"] == "busy"]
        print(f"5 callers at once: {len(planned)} planned, {len(busy)} busy")
        assert len(planned) + len(busy) == 5, answers
        assert planned, answers
        assert all("busy" in a["error"] and "cancel" in a["error"] for a in busy)
        # The node still serves.
        answer = crowd.plan()
        assert answer["success"], answer
        crowd.alive()

    def test_poses_at_100_hz_for_five_vehicles_during_a_solve_leave_no_backlog_or_growth(
        self, crowd: Group
    ) -> None:
        pid = python_pid(crowd.planner)
        moved = {name: Pose(start.x - 1.0, start.y + 0.2, 0.1)  # a new world: a cold solve
                 for name, start in zip(crowd.names, crowd.scenario.starts)}
        before = rss_mb(pid)
        crowd.test.clear(PROGRESS)
        pump = PosePump(crowd, moved, rate=100.0)
        try:
            time.sleep(0.5)
            sent_before = dict(pump.sent)
            # What is asserted is that poses are heard promptly and nothing piles up, not the
            # solve time (printed: with the solve in its own process it is no longer held up
            # by the pose callbacks, but the 2 cores are shared with the test's own pump).
            answer = crowd.plan(timeout=240.0)
            sent_during = {n: pump.sent[n] - sent_before[n] for n in crowd.names}
            time.sleep(2.0)
        finally:
            pump.stop()
        after = rss_mb(pid)
        assert answer["success"], answer
        assert not answer["warm_start"], "a cold solve, long enough to hear many poses"
        assert answer["start_sources"] == {n: "pose" for n in crowd.names}
        progress = [json.loads(m.data) for m in crowd.test.received(PROGRESS)]
        first = next(p for p in progress if p["iteration"] == 0)["poses_received"]
        received_during = {n: answer["poses_received"][n] - first[n] for n in crowd.names}
        latency = answer["pose_latency_s"]
        print(f"poses during the solve: sent {sent_during}, received {received_during}; "
              f"worst pose latency {max(latency.values()):.3f} s; planner RSS "
              f"{before:.1f} -> {after:.1f} MB")
        for name in crowd.names:
            # Heard while solving, not only after it (poses are read best-effort, keep-last:
            # on a loaded machine some are dropped, never queued) ...
            assert received_during[name] >= 0.1 * sent_during[name], (name, received_during)
            # ... and each one promptly: a backlog of queued poses would show a latency of
            # the order of the solve.
            assert latency[name] < 0.5, latency
        final = crowd.plan()
        assert final["success"], final
        print(f"poses in all: sent {sum(pump.sent.values())}, received "
              f"{sum(final['poses_received'].values())}; cold solve "
              f"{answer['solve_time_s']:.2f} s under the flood")
        assert after - before < 20.0, (before, after)
        crowd.alive()


# ---------------------------------------------------------------------------------------------
# Start-up rejections: each node exits 2 naming the parameter and the value
# ---------------------------------------------------------------------------------------------

STARTUP_CASES = [
    ("planner_node", {"collocation.nodes": 2}, ("collocation.nodes", "2")),
    ("planner_node", {"vehicle.speed": 0.0}, ("vehicle.speed", "0.0")),
    ("planner_node", {"vehicle.wheelbase": -2.0}, ("vehicle.wheelbase", "-2.0")),
    ("planner_node", {"weights.goal": -1.0}, ("weights.goal", "-1.0")),
    ("planner_node", {"start.y": "[0.0]"}, ("start.y", "1 entries for 2 vehicles")),
    ("planner_node", {"pose_timeout": -3.0}, ("pose_timeout", "-3.0")),
    ("simulator_node", {"vehicle.speed": -0.2}, ("vehicle.speed", "-0.2")),
    ("simulator_node", {"time_scale": 0.0}, ("time_scale", "0.0")),
    # Issue #8: accepted once, then create_timer raised a TypeError with a traceback.
    ("simulator_node", {"rate": 1e-12}, ("rate", "1e-12", ">= 0.01")),
    ("planner_node", {"vehicle.speed": 1e300}, ("vehicle.speed", "1e+300", "<= 100")),
]


def test_a_misspelt_key_in_the_scenario_file_is_warned_about_at_start_up(
    tmp_path: Path
) -> None:
    document = yaml.safe_load(harness.config_file("seed_scenario.yaml").read_text())
    document["/**"]["ros__parameters"]["min_seperation"] = 5.0
    params = tmp_path / "misspelt.yaml"
    params.write_text(yaml.safe_dump(document))
    process = harness.NodeProcess("planner_node", params, harness.domain_id(salt=59), tmp_path)
    try:
        log = harness.wait_until(
            lambda: "ready:" in process.log() and process.log(), 60.0, what="the planner ready")
        assert "unknown parameter 'min_seperation' ignored; did you mean 'min_separation'?" in log
        assert process.alive()
    finally:
        process.stop()


def test_out_of_range_parameters_stop_both_nodes_at_start_up_naming_the_value(
    tmp_path: Path
) -> None:
    processes = []
    for k, (executable, parameters, _) in enumerate(STARTUP_CASES):
        log_dir = tmp_path / str(k)
        log_dir.mkdir()
        processes.append(harness.NodeProcess(
            executable, harness.config_file("seed_scenario.yaml"),
            harness.domain_id(salt=60 + k), log_dir, parameters,
        ))
    try:  # nodes that do not exit must not outlive the test (they would keep publishing)
        codes = [process.process.wait(60.0) for process in processes]
    finally:
        for process in processes:
            process.stop()
    for process, code, (_, _, shown) in zip(processes, codes, STARTUP_CASES):
        log = process.log()
        assert code == 2, (process.command, log)
        assert all(text in log for text in shown), (process.command, log)
        assert "cannot start" in log and not harness.traceback_in(log), log


@pytest.mark.parametrize("text", [
    "/**:\n  ros__parameters:\n    vehicles: [rover1, 3.5\n",  # not YAML
    "/**:\n  ros__parameters:\n    a: &a 1.0\n    b: *a\n",  # rcl refuses aliases
])
def test_a_params_file_rcl_cannot_parse_stops_both_nodes_with_exit_2(
    tmp_path: Path, text: str
) -> None:
    """rcl's RCLError from rclpy.init ended both nodes with a traceback and exit 1."""
    params = tmp_path / "broken.yaml"
    params.write_text(text)
    processes = [harness.NodeProcess(executable, params, harness.domain_id(salt=80 + k),
                                     tmp_path, {})
                 for k, executable in enumerate(("planner_node", "simulator_node"))]
    try:
        codes = [process.process.wait(60.0) for process in processes]
    finally:
        for process in processes:
            process.stop()
    for process, code in zip(processes, codes):
        log = process.log()
        assert code == 2, (process.command, log)
        assert "cannot start" in log and str(params) in log, log
        assert not harness.traceback_in(log), log


def test_a_second_planner_of_the_same_name_warns_at_start_up(tmp_path: Path) -> None:
    """Two planner nodes named /collocation_planner on one domain: ROS lets both run and
    answer; the node that finds its twin in the graph says so (ros.planner.inputs.scan_graph)."""
    domain = harness.domain_id(salt=71)
    first_dir, second_dir = tmp_path / "first", tmp_path / "second"
    first_dir.mkdir()
    second_dir.mkdir()
    params = harness.config_file("seed_scenario.yaml")
    first = harness.NodeProcess("planner_node", params, domain, first_dir,
                                {"collocation.nodes": NODES})
    second = None
    try:
        harness.wait_until(lambda: "ready:" in first.log(), 60.0, what="the first planner")
        assert "nodes are named" not in first.log()
        second = harness.NodeProcess("planner_node", params, domain, second_dir,
                                     {"collocation.nodes": NODES})
        needle = "2 nodes are named /collocation_planner"
        log = harness.wait_until(lambda: needle in second.log() and second.log(), 60.0,
                                 what="the twin warning in the second planner's log")
        line = next(line for line in log.splitlines() if needle in line)
        assert "WARN" in line and "start one" in line, line
        assert log.count(needle) == 1  # once, not every graph scan
        assert first.alive() and second.alive(), (first.log(), second.log())
        assert not harness.traceback_in(first.log() + log)
    finally:
        if second is not None:
            second.stop()
        first.stop()


# ---------------------------------------------------------------------------------------------
# An exception inside the solve
# ---------------------------------------------------------------------------------------------


def test_an_exception_inside_the_solve_is_answered_and_logged_with_its_traceback(
    monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    """No valid input makes the solve raise (bad values are refused before it, and the core
    answers its own numeric failures with a status), so the fault is injected. The planner
    node therefore runs in this process, with its real executor and services, and the test
    node calls it over DDS as in the other tests: first the core raises inside Planner.plan
    (caught there: status "error"), then Planner.plan itself raises (caught by the node:
    status "error"); after both, the node still plans."""
    import rclpy
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from collocation_planner.ros.planner import node as planner_node
    from collocation_planner.solve import planner, verification

    harness.pin_discovery(harness.domain_id(salt=53))
    rclpy.init(
        args=["--ros-args", "--params-file", str(harness.config_file("seed_scenario.yaml")),
              "-p", f"collocation.nodes:={NODES}"],
        signal_handler_options=SignalHandlerOptions.NO,
    )
    # In this process, so that the patches below reach the core.
    node = planner_node.PlannerNode(solver=planner.Planner())
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    test = harness.TestNode("exception_test")
    try:
        def broken_simulation(*args: Any, **kwargs: Any) -> Any:
            raise RuntimeError("injected fault in the simulation check")

        with monkeypatch.context() as patch:
            patch.setattr(verification, "simulate_plan", broken_simulation)
            ok, answer = test.call_trigger(PLAN, SOLVE_TIMEOUT)
        assert not ok and answer["status"] == "error", answer
        assert "RuntimeError: injected fault in the simulation check" in answer["error"]

        def broken_plan(*args: Any, **kwargs: Any) -> Any:
            raise ZeroDivisionError("injected fault in Planner.plan")

        with monkeypatch.context() as patch:
            patch.setattr(node._planner, "plan", broken_plan)
            ok, answer = test.call_trigger(PLAN, SOLVE_TIMEOUT)
        assert not ok and answer["status"] == "error", answer
        assert "ZeroDivisionError: injected fault in Planner.plan" in answer["error"]

        ok, answer = test.call_trigger(PLAN, SOLVE_TIMEOUT)
        assert ok and answer["success"], answer
    finally:
        test.close()
        node.close()
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
        spinner.join(5.0)
    # The core logs its traceback through Python logging, the node through its ROS logger.
    assert "Traceback (most recent call last)" in caplog.text
    assert "injected fault in the simulation check" in caplog.text
    err = capfd.readouterr().err
    assert "plan failed with an error: internal error: RuntimeError" in err
    assert "plan call failed:\nTraceback (most recent call last)" in err and "broken_plan" in err


def test_a_plan_that_gets_its_ticket_during_shutdown_is_refused_without_a_solve(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """An action goal or a replan tick can hold the plan gate while close() runs (their
    callbacks do not look at ``closing`` before entering it): once the node is closing, the
    node's one plan path answers "cancelled" and starts no solve, which would otherwise
    start a new solver process after close() stopped the node's. In this process, as the
    test above, so that the solver can be watched."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from collocation_planner.ros.planner import node as planner_node
    from collocation_planner.solve import planner

    harness.pin_discovery(harness.domain_id(salt=54))
    rclpy.init(args=["--ros-args", "--params-file",
                     str(harness.config_file("seed_scenario.yaml"))],
               signal_handler_options=SignalHandlerOptions.NO)
    node = planner_node.PlannerNode(solver=planner.Planner())
    try:
        solves: list[Any] = []
        monkeypatch.setattr(node._planner, "plan", lambda *a, **k: solves.append(a))
        node.close()
        ticket = node.gate.try_enter()
        assert ticket is not None
        try:
            outcome = node.plan(ticket)
        finally:
            node.gate.leave(ticket)
        assert outcome.status == "cancelled" and not outcome.success, outcome
        assert outcome.error == "the node is shutting down", outcome
        assert solves == []
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
