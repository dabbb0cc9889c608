"""Two fleets in one ROS domain: each a planner and a simulator under its own namespace
(``--ros-args -r __ns:=/fleet_a``), as real processes, driven by one test node.

Each fleet's nodes must hear only each other: a plan of one fleet moves its vehicles and
no others, the other planner keeps planning from its own (unmoved) vehicles, and every topic
and service the nodes make is under their namespace (``/diagnostics``, ``/rosout`` and
``/parameter_events`` are global by design).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ros_harness as harness
from std_msgs.msg import String

from collocation_planner.problem.scenario import load_scenario
from collocation_planner.ros.conversions import path_to_arrays, stamp_to_seconds
from collocation_planner_msgs.action import PlanPaths

pytestmark = pytest.mark.ros

FLEETS = ("/fleet_a", "/fleet_b")
TIME_SCALE = 200.0
SOLVE_TIMEOUT = 90.0
#: Topics every node has whatever its namespace.
GLOBAL_TOPICS = {"/rosout", "/parameter_events", "/diagnostics"}


class Fleets(harness.ProcessGroup):
    """A planner and a simulator per namespace of :data:`FLEETS`, and the test node."""

    def __init__(self, tmp: Path) -> None:
        self.domain = harness.domain_id(salt=47)
        harness.pin_discovery(self.domain)
        self.params_file = harness.config_file("seed_scenario.yaml")
        self.scenario = load_scenario(self.params_file)
        self.names = list(self.scenario.vehicle_names)
        self.processes: list[harness.NodeProcess] = []
        self.test: harness.TestNode | None = None
        try:
            for fleet in FLEETS:
                tag = fleet.strip("/")
                self.processes.append(harness.NodeProcess(
                    "simulator_node", self.params_file, self.domain, tmp,
                    {"time_scale": TIME_SCALE}, namespace=fleet, log_name=f"simulator_{tag}"))
                self.processes.append(harness.NodeProcess(
                    "planner_node", self.params_file, self.domain, tmp, namespace=fleet,
                    log_name=f"planner_{tag}"))
            self.test = harness.TestNode("namespaces_test")
            for fleet in FLEETS:
                self.test.collect(String, f"{fleet}/vehicle_simulator/report", latched=True)
            for fleet in FLEETS:
                harness.wait_until_connected(self.test, self.names, namespace=fleet)
        except BaseException:
            self.close()
            raise

    def plan(self, fleet: str) -> tuple[float, dict[str, tuple[float, float]]]:
        """A PlanPaths goal to ``fleet``'s planner: the plan's stamp [s] and each path's first
        point [m]."""
        call = self.test.send_goal(PlanPaths, f"{fleet}/collocation_planner/plan_paths",
                                   PlanPaths.Goal(), 30.0)
        _, result = call.result(SOLVE_TIMEOUT)
        assert result.error_code == PlanPaths.Result.NONE, (result.status, result.error_msg)
        starts = {}
        for name, path in zip(result.vehicle_names, result.paths):
            _, x, y, _ = path_to_arrays(path)
            starts[name] = (float(x[0]), float(y[0]))
        return stamp_to_seconds(result.paths[0].header.stamp), starts

    def reports(self, fleet: str) -> list[dict]:
        return [json.loads(m.data) for m in self.test.received(
            f"{fleet}/vehicle_simulator/report")]


@pytest.fixture(scope="module")
def fleets(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Fleets]:
    group = Fleets(tmp_path_factory.mktemp("namespaces"))
    try:
        yield group
    finally:
        group.close()


def _far_from_starts(fleets: Fleets, points: dict[str, tuple[float, float]]) -> bool:
    return all(math.hypot(points[n][0] - s.x, points[n][1] - s.y) > 1.0
               for n, s in zip(fleets.names, fleets.scenario.starts))


def test_a_plan_of_one_fleet_moves_its_vehicles_and_no_others(fleets: Fleets) -> None:
    stamp_b, starts_b = fleets.plan("/fleet_b")
    for name, start in zip(fleets.names, fleets.scenario.starts):
        assert starts_b[name] == pytest.approx((start.x, start.y), abs=1e-6), name
    report_b = harness.wait_for_report(fleets.test, fleets.names, stamp_b, 60.0,
                                       topic="/fleet_b/vehicle_simulator/report")
    ends_b = {n: (report_b["vehicles"][n]["final_pose"]["x"],
                  report_b["vehicles"][n]["final_pose"]["y"]) for n in fleets.names}
    assert _far_from_starts(fleets, ends_b), "fleet b's vehicles drove"
    time.sleep(1.0)  # fleet a's poses would have moved by now if its simulator had replayed
    assert fleets.reports("/fleet_a") == [], "fleet a's simulator replayed nothing"

    # Fleet a's planner plans from fleet a's vehicles, still at their starts, not from
    # fleet b's, now near the goal.
    stamp_a, starts_a = fleets.plan("/fleet_a")
    for name, start in zip(fleets.names, fleets.scenario.starts):
        assert starts_a[name] == pytest.approx((start.x, start.y), abs=1e-6), name
    harness.wait_for_report(fleets.test, fleets.names, stamp_a, 60.0,
                            topic="/fleet_a/vehicle_simulator/report")
    latest_b = fleets.reports("/fleet_b")[-1]
    assert all(abs(latest_b["vehicles"][n]["command_stamp"] - stamp_b) < 1e-6
               for n in fleets.names), "fleet b's simulator did not replay fleet a's plan"
    fleets.alive()


def test_every_topic_and_service_of_the_nodes_is_under_their_namespace(fleets: Fleets) -> None:
    node = fleets.test.node
    ours = {"/collocation_planner", "/vehicle_simulator"}
    for names in (node.get_topic_names_and_types(), node.get_service_names_and_types()):
        for name, _ in names:
            if name in GLOBAL_TOPICS or name.startswith("/namespaces_test/"):
                continue
            assert name.startswith(tuple(f"{fleet}/" for fleet in FLEETS)), name
    for fleet in FLEETS:
        found = {ns for n, ns in node.get_node_names_and_namespaces()
                 if f"/{n}" in ours and ns == fleet}
        assert found == {fleet}
    topics = {name for name, _ in node.get_topic_names_and_types()}
    for fleet in FLEETS:
        for expected in ("obstacles", "obstacle_states", "collocation_planner/progress",
                         "vehicle_simulator/report",
                         *(f"{n}/{kind}" for n in fleets.names
                           for kind in ("pose", "plan", "steering"))):
            assert f"{fleet}/{expected}" in topics, f"{fleet}/{expected}"
