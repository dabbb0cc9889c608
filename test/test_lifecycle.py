"""The managed (lifecycle) planner node as a real process, driven through the standard
lifecycle services (``/collocation_planner/get_state``, ``change_state``) from a test node,
and ``/diagnostics`` from both nodes.

One planner with ``autostart`` (the default) and a simulator serve the module's first tests
in file order: active after start-up, deactivate mid-plan, cleanup and configure again,
shutdown. A second planner, in its own namespace, starts with ``autostart:=false``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ros_harness as harness
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from std_msgs.msg import String

from collocation_planner.ros.conversions import stamp_to_seconds
from collocation_planner_msgs.action import PlanPaths
from collocation_planner_msgs.msg import PlanProgress, SimulatorReport

pytestmark = pytest.mark.ros

NODE = "/collocation_planner"
MANUAL = "/manual"  # the namespace of the planner without autostart
SOLVE_TIMEOUT = 90.0
#: An action goal whose circle is too small for the fleet: Ipopt runs ~1000 iterations.
INFEASIBLE = PlanPaths.Goal(use_goal=True, goal_x=18.5, goal_y=15.5, goal_radius=1.15)
Result = PlanPaths.Result


class Lifecycle(harness.NodeGroup):
    def __init__(self, tmp: Path) -> None:
        super().__init__(tmp, 53, "lifecycle_test", simulator={"time_scale": 200.0})

    def connect(self) -> None:
        self.test.collect(DiagnosticArray, "/diagnostics")
        self.test.collect(String, "/vehicle_simulator/report", latched=True)
        self.test.collect(SimulatorReport, "/vehicle_simulator/replay_report", latched=True)
        self.test.collect(String, f"{NODE}/progress")
        self.test.collect(PlanProgress, f"{NODE}/plan_progress")
        for name in self.names:
            self.test.collect(PoseStamped, f"/{name}/pose")
        super().connect()

    def state(self, node: str = NODE) -> tuple[int, str]:
        response = self.test.call(GetState, f"{node}/get_state", GetState.Request())
        return response.current_state.id, response.current_state.label

    def change(self, transition: int, node: str = NODE) -> bool:
        request = ChangeState.Request(transition=Transition(id=transition))
        return self.test.call(ChangeState, f"{node}/change_state", request, 30.0).success

    def goal(self, goal: PlanPaths.Goal | None = None, node: str = NODE) -> harness.GoalCall:
        """A goal to ``node``; to the simulated fleet's planner from the starts (a fleet
        inside the goal already is answered without a solve)."""
        if node == NODE and self.simulator is not None and self.simulator.alive():
            harness.reset_simulator(self.test, self.names, self.scenario.starts)
        return self.test.send_goal(PlanPaths, f"{node}/plan_paths", goal or PlanPaths.Goal(),
                                   30.0)

    def diagnostics(self, name: str, since: float) -> DiagnosticStatus:
        """The latest status called ``name`` published after ``since`` [s, this clock]."""
        return harness.wait_until(lambda: harness.latest_status(self.test, name, since), 10.0,
                                  what=f"a diagnostics status '{name}'")


@pytest.fixture(scope="module")
def group(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lifecycle]:
    yield from harness.module_group(Lifecycle(tmp_path_factory.mktemp("lifecycle")))


def test_autostart_leaves_the_planner_active_and_a_goal_is_planned(group: Lifecycle) -> None:
    assert group.state() == (State.PRIMARY_STATE_ACTIVE, "active")
    _, result = group.goal().result(SOLVE_TIMEOUT)
    assert result.error_code == Result.NONE, result.error_msg
    assert harness.solver_pids(group.planner), "the plan ran in the solver process"

    # The typed twins carry what the JSON topics carry.
    stamp = stamp_to_seconds(result.paths[0].header.stamp)
    report = harness.wait_for_report(group.test, group.names, stamp, 60.0, planned=True)
    typed = harness.wait_until(lambda: next(
        (m for m in reversed(group.test.received("/vehicle_simulator/replay_report"))
         if len(m.vehicles) == len(group.names) and not m.replaying
         and all(v.plan_matched for v in m.vehicles)
         and all(abs(v.command_stamp - stamp) < 1e-6 for v in m.vehicles)), None),
        10.0, what="the typed report of the plan")
    assert typed.all_inside_goal == report["all_inside_goal"]
    assert typed.min_separation == pytest.approx(report["min_separation"])
    for vehicle in typed.vehicles:
        entry = report["vehicles"][vehicle.name]
        assert vehicle.final_pose.x == pytest.approx(entry["final_pose"]["x"])
        assert vehicle.max_plan_deviation == pytest.approx(entry["max_plan_deviation"])
    harness.wait_until(lambda: 0 < len(group.test.received(f"{NODE}/progress")) == len(
        group.test.received(f"{NODE}/plan_progress")), 10.0, what="both progress topics")
    progress = [json.loads(m.data) for m in group.test.received(f"{NODE}/progress")]
    typed_progress = group.test.received(f"{NODE}/plan_progress")
    last, typed_last = progress[-1], typed_progress[-1]
    assert (typed_last.stage_name, typed_last.iteration) == (last["stage"], last["iteration"])
    assert dict(zip(typed_last.vehicle_names, typed_last.poses_received)) == (
        last["poses_received"])


def test_diagnostics_name_both_nodes_with_their_state(group: Lifecycle) -> None:
    since = time.time()
    planner = group.diagnostics(f"{NODE}: planner", since)
    assert planner.level == DiagnosticStatus.OK
    values = {v.key: v.value for v in planner.values}
    assert values["state"] == "idle" and int(values["plans"]) >= 1
    assert float(values["last_planning_time_s"]) > 0.0
    assert int(values["last_iterations"]) > 0
    solver = group.diagnostics(f"{NODE}: solver process", since)
    assert solver.level == DiagnosticStatus.OK and "running" in solver.message
    poses = group.diagnostics(f"{NODE}: poses", since)
    assert poses.level == DiagnosticStatus.OK
    replays = group.diagnostics("/vehicle_simulator: replays", since)
    assert replays.level == DiagnosticStatus.OK


def test_deactivate_stops_the_running_plan_and_new_goals_are_answered_inactive(
    group: Lifecycle
) -> None:
    running = group.goal(INFEASIBLE)
    harness.wait_until(lambda: any(f.iteration >= 5 for _, f in running.feedback), 60.0,
                       what="5 Ipopt iterations of the long plan")
    assert group.change(Transition.TRANSITION_DEACTIVATE)
    _, stopped = running.result(15.0)
    assert stopped.error_code == Result.CANCELED, (stopped.status, stopped.error_msg)
    assert "deactivated" in stopped.error_msg
    assert group.state() == (State.PRIMARY_STATE_INACTIVE, "inactive")

    _, refused = group.goal().result(15.0)
    assert refused.error_code == Result.INACTIVE
    assert "inactive" in refused.error_msg and f"{NODE}/change_state" in refused.error_msg
    ok, answer = group.test.call_trigger(f"{NODE}/plan", 15.0)
    assert not ok and answer["status"] == "inactive", answer
    since = time.time()
    status = group.diagnostics(f"{NODE}: planner", since)
    assert status.level == DiagnosticStatus.WARN and "change_state" in status.message

    assert group.change(Transition.TRANSITION_ACTIVATE)
    _, result = group.goal().result(SOLVE_TIMEOUT)
    assert result.error_code == Result.NONE, result.error_msg
    group.alive()


def test_cleanup_releases_the_solver_process_and_configure_brings_the_planner_back(
    group: Lifecycle
) -> None:
    before = harness.solver_pids(group.planner)
    assert before
    assert group.change(Transition.TRANSITION_DEACTIVATE)
    assert group.change(Transition.TRANSITION_CLEANUP)
    assert group.state() == (State.PRIMARY_STATE_UNCONFIGURED, "unconfigured")
    harness.wait_until(lambda: not harness.solver_pids(group.planner), 10.0,
                       what="the solver process gone")
    # Every call is still answered, and says why it is not planned.
    _, refused = group.goal().result(15.0)
    assert refused.error_code == Result.INACTIVE and "unconfigured" in refused.error_msg
    assert not harness.solver_pids(group.planner), "no plan started a solver process"

    assert group.change(Transition.TRANSITION_CONFIGURE)
    assert group.change(Transition.TRANSITION_ACTIVATE)
    _, result = group.goal().result(SOLVE_TIMEOUT)
    assert result.error_code == Result.NONE, result.error_msg
    after = harness.solver_pids(group.planner)
    assert after and not set(after) & set(before), "a new solver process"


def test_shutdown_finalizes_the_planner_and_stops_its_solver_process(group: Lifecycle) -> None:
    assert group.change(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert group.state() == (State.PRIMARY_STATE_FINALIZED, "finalized")
    harness.wait_until(lambda: not harness.solver_pids(group.planner), 10.0,
                       what="the solver process gone")
    assert group.planner.interrupt() == 0, group.planner.log()
    assert not harness.traceback_in(group.planner.log())


def test_without_autostart_the_planner_waits_unconfigured_until_told(
    group: Lifecycle, tmp_path: Path
) -> None:
    manual = harness.NodeProcess("planner_node", group.params_file, group.domain, tmp_path,
                                 {"autostart": "false"}, namespace=MANUAL)
    node = f"{MANUAL}/collocation_planner"
    try:
        harness.wait_until(lambda: node + "/get_state" in {
            n for n, _ in group.test.node.get_service_names_and_types()}, 30.0,
            what=f"{node}/get_state")
        assert group.state(node) == (State.PRIMARY_STATE_UNCONFIGURED, "unconfigured")
        status = group.diagnostics(f"{node}: planner", time.time())
        assert status.level == DiagnosticStatus.WARN and "configure" in status.message
        assert not harness.solver_pids(manual)

        assert group.change(Transition.TRANSITION_CONFIGURE, node)
        assert group.state(node) == (State.PRIMARY_STATE_INACTIVE, "inactive")
        _, refused = group.goal(node=node).result(15.0)
        assert refused.error_code == Result.INACTIVE, refused.error_msg
        assert group.change(Transition.TRANSITION_ACTIVATE, node)
        _, result = group.goal(node=node).result(SOLVE_TIMEOUT)
        # No vehicle in this namespace speaks: it plans from the file's starts.
        assert result.error_code == Result.NONE, result.error_msg
        assert manual.interrupt() == 0, manual.log()
        assert not harness.traceback_in(manual.log())
    finally:
        manual.stop()
