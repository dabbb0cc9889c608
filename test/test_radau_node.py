"""Radau through the nodes (issue #13): the planner node plans with the collocation method of
its parameters (at start-up or set at run time), publishes the Radau steering as a quintic
stream, and the simulator node drives it as closely as the planner's own replay says; a bad
method or size is refused naming field and value while the node keeps running."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from collocation_planner.ros import testing as harness
from collocation_planner.ros.conversions import (
    ConversionError,
    duration_to_seconds,
    plan_to_steering,
    stamp_to_seconds,
    steering_from_msg,
)
from collocation_planner.transcriptions.radau.plan import RadauVehiclePlan
from collocation_planner.transcriptions.radau.transcription import RadauShape
from collocation_planner.transcriptions.trajectory import VehiclePlan

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

PLANNER = "collocation_planner"
PLAN = "/collocation_planner/plan"
REPORT = "/vehicle_simulator/report"
TIME_SCALE = 500.0
SOLVE_TIMEOUT = 120.0
RADAU = {"collocation.method": "radau", "collocation.segments": 16, "collocation.degree": 3}


# -- the stream as a message -----------------------------------------------------------------


def _radau_plan() -> RadauVehiclePlan:
    t = RadauShape(1, 0, 4, 3).node_fractions * 40.0
    steering = np.random.default_rng(3).uniform(-0.4, 0.4, t.size)
    return RadauVehiclePlan("solo", t, t, t, t, steering, degree=3)


def test_a_radau_stream_message_carries_the_quintic_and_reads_back_as_one() -> None:
    plan = _radau_plan()
    msg = plan_to_steering(plan, "map", Time(sec=5))
    stream = plan.steering_stream()
    assert len(msg.points) == stream.times.size == 4 * 3 + 1 + 3  # + one per segment join
    assert all(len(p.velocities) == 1 == len(p.accelerations) for p in msg.points)
    command = steering_from_msg(msg, "/solo/steering", max_steering=math.pi / 2)
    assert command.stream.quintic
    np.testing.assert_allclose(command.times, stream.times, atol=1e-9)
    np.testing.assert_allclose(command.steering, stream.positions, atol=0)
    np.testing.assert_allclose(command.rates, stream.rates, atol=0)
    np.testing.assert_allclose(command.accelerations, stream.accelerations, atol=0)


def test_a_hermite_simpson_stream_message_stays_linear() -> None:
    t = np.linspace(0.0, 20.0, 5)
    plan = VehiclePlan("solo", t, t, t, t, np.array([0.0, 0.2, -0.1, 0.3, 0.0]))
    msg = plan_to_steering(plan, "map", Time(sec=5))
    assert all(len(p.velocities) == 1 and not p.accelerations for p in msg.points)
    command = steering_from_msg(msg)
    assert not command.stream.quintic and command.rates is None


def test_accelerations_on_some_points_only_are_refused_naming_the_point() -> None:
    msg = plan_to_steering(_radau_plan(), "map", Time(sec=5))
    msg.points[4] = JointTrajectoryPoint(positions=list(msg.points[4].positions),
                                         time_from_start=msg.points[4].time_from_start)
    with pytest.raises(ConversionError) as error:
        steering_from_msg(msg, "/solo/steering")
    assert error.value.field == "/solo/steering points[4].velocities"


# -- the nodes -------------------------------------------------------------------------------


class Graph(harness.NodeGroup):
    """Simulator and planner (collocation.method radau) processes and the test node."""

    def __init__(self, tmp: Path) -> None:
        self.answers: dict[str, dict[str, Any]] = {}
        super().__init__(tmp, 113, "radau_test", planner=RADAU,
                         simulator={"time_scale": TIME_SCALE, "rate": 100.0})

    def connect(self) -> None:
        self.test.collect(String, REPORT, latched=True)
        for name in self.names:
            self.test.collect(JointTrajectory, f"/{name}/steering", latched=True)
            self.test.collect(PoseStamped, f"/{name}/pose")
        self.test.wait_for_service(PLAN, 30.0)
        super().connect()

    def plan_and_replay(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """A plan from the start poses, and the simulator's report of its replay."""
        harness.reset_simulator(self.test, self.names, self.scenario.starts)
        success, answer = self.test.call_trigger(PLAN, SOLVE_TIMEOUT)
        assert success, answer
        report = harness.wait_for_report(self.test, self.names, answer["plan_stamp"], 60.0,
                                         planned=True)
        return answer, report

    def stream(self, name: str, stamp: float) -> JointTrajectory:
        return harness.wait_until(
            lambda: next((m for m in self.test.received(f"/{name}/steering")
                          if abs(stamp_to_seconds(m.header.stamp) - stamp) < 1e-6), None),
            10.0, what=f"/{name}/steering stamped {stamp}")

    def set(self, name: str, value: Any) -> Any:
        return harness.set_parameter(self.test, PLANNER, name, value)

    def alive(self) -> None:
        super().alive()
        assert not harness.traceback_in(self.planner.log())



@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Graph]:
    yield from harness.module_group(Graph(tmp_path_factory.mktemp("radau_node")))


def _deviations(graph: Graph, answer: dict[str, Any], report: dict[str, Any]) -> float:
    """The simulator's largest deviation from the plan, after checking the replay is good
    and deviates from the plan as the planner's own replay said it would (within 1 mm: the
    simulator compares against the published, polyline Path)."""
    for name in graph.names:
        entry = report["vehicles"][name]
        assert entry["inside_goal"] and entry["plan_matched"], (name, entry)
        assert entry["min_obstacle_clearance"] >= -1e-3, (name, entry)
        assert entry["min_separation"] >= graph.scenario.min_separation - 1e-3, (name, entry)
        assert entry["duration"] == pytest.approx(answer["final_time"], abs=1e-6)
    deviation = report["max_plan_deviation"]
    assert abs(deviation - answer["checks"]["max_plan_deviation"]) < 1e-3, (deviation, answer)
    return deviation


def test_the_node_plans_with_radau_and_the_simulator_drives_its_interpolant(
    graph: Graph,
) -> None:
    answer, report = graph.plan_and_replay()
    assert (answer["method"], answer["segments"], answer["degree"]) == ("radau", 16, 3)
    assert answer["nodes"] == 49 and all(len(v["t"]) == 49 for v in answer["vehicles"])
    for name in graph.names:
        stream = graph.stream(name, answer["plan_stamp"])
        assert len(stream.points) == 49 + 15  # two points where two segments meet
        assert all(len(p.accelerations) == 1 for p in stream.points)
        times = [duration_to_seconds(p.time_from_start) for p in stream.points]
        assert times[0] == 0.0 and times[-1] == pytest.approx(answer["final_time"], abs=1e-6)
    graph.answers["radau"] = {"deviation": _deviations(graph, answer, report), **answer}
    assert graph.answers["radau"]["deviation"] < 0.02


def test_set_parameters_switch_the_method_and_the_next_plan_uses_it(graph: Graph) -> None:
    assert graph.set("collocation.method", "hermite_simpson").successful
    answer, report = graph.plan_and_replay()
    assert (answer["method"], answer["nodes"]) == ("hermite_simpson", 65)
    hermite = _deviations(graph, answer, report)
    for name in graph.names:
        stream = graph.stream(name, answer["plan_stamp"])
        assert len(stream.points) == 65 and not any(p.accelerations for p in stream.points)
    # Back to Radau with other sizes: a new NLP, built on this plan call.
    assert graph.set("collocation.method", "radau").successful
    assert graph.set("collocation.segments", 12).successful
    assert graph.set("collocation.degree", 4).successful
    answer, report = graph.plan_and_replay()
    assert (answer["method"], answer["segments"], answer["degree"]) == ("radau", 12, 4)
    assert answer["nodes"] == 49
    radau = _deviations(graph, answer, report)
    # The seed: Hermite-Simpson's N = 65 cubics ~2e-4 m, Radau's 49 points ~6e-3 m (its
    # polynomials are a coarser model of the motion there: docs/performance.md).
    print(f"simulator deviation: hermite_simpson {hermite:.2e} m, radau 16x3 "
          f"{graph.answers['radau']['deviation']:.2e} m, radau 12x4 {radau:.2e} m")
    assert max(hermite, radau) < 0.02
    graph.alive()


@pytest.mark.parametrize(
    ("name", "value", "shown"),
    [("collocation.method", "gauss", "'gauss'"),
     ("collocation.method", "Radau", "'Radau'"),
     ("collocation.segments", 0, "0")],
)
def test_a_bad_method_or_size_is_refused_naming_field_and_value(
    graph: Graph, name: str, value: Any, shown: str
) -> None:
    before = harness.get_parameter(graph.test, PLANNER, name)
    result = graph.set(name, value)
    assert not result.successful
    assert name in result.reason and shown in result.reason, result.reason
    assert harness.get_parameter(graph.test, PLANNER, name) == before
    graph.alive()


def test_too_many_radau_points_are_refused_and_the_node_still_plans(graph: Graph) -> None:
    assert graph.set("collocation.degree", 9).successful
    try:
        result = graph.set("collocation.segments", 128)
        assert not result.successful
        assert "'collocation.segments' = 128" in result.reason, result.reason
        assert "1153 state points" in result.reason, result.reason
    finally:
        assert graph.set("collocation.degree", 4).successful
    answer, report = graph.plan_and_replay()
    assert (answer["method"], answer["segments"], answer["degree"]) == ("radau", 12, 4)
    _deviations(graph, answer, report)
    graph.alive()


def test_the_action_result_says_which_method_planned(graph: Graph) -> None:
    from collocation_planner_msgs.action import PlanPaths

    # From the start poses, heard afresh: right after the last replay's report the planner
    # once had no pose younger than pose_timeout (2.6 s) when the goal came.
    harness.reset_simulator(graph.test, graph.names, graph.scenario.starts)
    call = graph.test.send_goal(PlanPaths, f"/{PLANNER}/plan_paths", PlanPaths.Goal(), 30.0)
    _, result = call.result(120.0)
    assert result.error_code == PlanPaths.Result.NONE, result.error_msg
    assert (result.method, result.nodes, result.segments, result.degree) == (
        "radau", 49, 12, 4)
    assert all(len(p.accelerations) == 1 for p in result.steering[0].points)


def test_a_bad_method_at_start_up_stops_the_node_naming_it(graph: Graph) -> None:
    logs = graph.tmp / "bad_start"
    logs.mkdir()
    bad = harness.NodeProcess("planner_node", graph.params_file, harness.domain_id(salt=114),
                              logs, {"collocation.method": "gauss"})
    try:
        assert bad.process.wait(60.0) == 2
        assert "invalid parameter 'collocation.method' = 'gauss'" in bad.log(), bad.log()
    finally:
        bad.stop()
