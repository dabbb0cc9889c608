"""What the nodes say on ``/diagnostics``: the level and the sentence for each state, from
plain values (no node), and the message they become."""

from __future__ import annotations

import pytest

from collocation_planner.ros.diagnostics import (
    ERROR,
    FAILURES_FOR_ERROR,
    OK,
    WARN,
    PlannerHealth,
    PlanRecord,
    SimulatorHealth,
    diagnostic_array,
    planner_statuses,
    simulator_statuses,
)

pytestmark = pytest.mark.ros  # diagnostic_array builds diagnostic_msgs messages

NODE = "/fleet_a/collocation_planner"


def health(**changes: object) -> PlannerHealth:
    values = dict(node=NODE, lifecycle="active", planning_for_s=None, record=PlanRecord(),
                  solver_alive=True, solver_pid=4242, pose_ages_s={"a": 0.1, "b": 0.2},
                  pose_topics={"a": "/fleet_a/a/pose", "b": "/fleet_a/b/pose"},
                  pose_timeout_s=2.0)
    values.update(changes)
    return PlannerHealth(**values)


def by_part(statuses: list) -> dict:
    return {status.name.split(": ", 1)[1]: status for status in statuses}


def test_an_active_idle_planner_with_fresh_poses_is_ok_and_names_itself() -> None:
    statuses = planner_statuses(health())
    assert [s.level for s in statuses] == [OK, OK, OK]
    assert all(s.name.startswith(f"{NODE}: ") for s in statuses)
    assert by_part(statuses)["planner"].values["state"] == "idle"


@pytest.mark.parametrize("state", ["unconfigured", "inactive"])
def test_a_planner_not_active_warns_and_says_how_to_activate_it(state: str) -> None:
    status = by_part(planner_statuses(health(lifecycle=state)))["planner"]
    assert status.level == WARN
    assert status.values["state"] == "inactive"
    assert f"{NODE}/change_state" in status.message and "refused" in status.message


def test_failures_in_a_row_warn_then_turn_to_an_error_and_a_plan_clears_them() -> None:
    record = PlanRecord()
    levels = []
    for _ in range(FAILURES_FOR_ERROR):
        record.add("Infeasible_Problem_Detected", False, "infeasible: goal.radius", 1.5, 80)
        status = by_part(planner_statuses(health(record=record)))["planner"]
        levels.append(status.level)
        assert status.values["state"] == "failing"
        assert "Infeasible_Problem_Detected" in status.message and "goal.radius" in status.message
    assert levels == [WARN] * (FAILURES_FOR_ERROR - 1) + [ERROR]
    # The caller's own refusals are not the planner failing; a good plan clears the count.
    record.add("cancelled", False, "cancelled", 0.1, 3)
    assert record.failures_in_a_row == FAILURES_FOR_ERROR
    record.add("Solve_Succeeded", True, "", 0.8, 41)
    status = by_part(planner_statuses(health(record=record)))["planner"]
    assert status.level == OK and status.values["last_iterations"] == "41"
    assert status.values["last_planning_time_s"] == "0.800"


def test_a_running_plan_is_reported_as_planning() -> None:
    status = by_part(planner_statuses(health(planning_for_s=2.5)))["planner"]
    assert status.level == OK and status.values["state"] == "planning"
    assert "2.5 s" in status.message


def test_a_stale_pose_is_an_error_naming_vehicle_topic_and_age_and_an_unheard_one_warns() -> None:
    stale = by_part(planner_statuses(health(pose_ages_s={"a": 3.25, "b": 0.1})))["poses"]
    assert stale.level == ERROR
    assert "/fleet_a/a/pose" in stale.message and "3.2 s" in stale.message
    assert "STALE_POSE" in stale.message and "/fleet_a/b/pose" not in stale.message
    unheard = by_part(planner_statuses(health(pose_ages_s={"a": None, "b": 0.1})))["poses"]
    assert unheard.level == WARN and "/fleet_a/a/pose" in unheard.message
    assert by_part(planner_statuses(health(pose_ages_s={"a": 99.0, "b": 0.1},
                                           pose_timeout_s=0.0)))["poses"].level == OK


def test_a_dead_solver_child_warns_and_a_released_one_does_not() -> None:
    dead = by_part(planner_statuses(health(solver_alive=False, solver_pid=None)))
    assert dead["solver process"].level == WARN
    assert "next plan starts a new one" in dead["solver process"].message
    released = by_part(planner_statuses(health(lifecycle="unconfigured", solver_alive=False)))
    assert released["solver process"].level == OK


def test_the_simulator_reports_its_replays_and_warns_about_a_refused_stream_for_a_while(
) -> None:
    quiet = simulator_statuses(SimulatorHealth("/vehicle_simulator", ["a"], [], 100.0))
    assert [s.level for s in quiet] == [OK, OK] and "replaying a" in quiet[0].message
    refused = [(95.0, "/a/steering", "a latched stream 7.0 s old")]
    recent = simulator_statuses(SimulatorHealth("/vehicle_simulator", [], refused, 100.0))
    assert recent[1].level == WARN and "/a/steering" in recent[1].message
    later = simulator_statuses(SimulatorHealth("/vehicle_simulator", [], refused, 200.0))
    assert later[1].level == OK


def test_statuses_become_a_diagnostic_array_with_levels_names_and_values() -> None:
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticStatus

    statuses = planner_statuses(health(pose_ages_s={"a": 5.0, "b": 0.1}))
    array = diagnostic_array(statuses, Time(sec=7), NODE)
    assert array.header.stamp.sec == 7
    assert [s.level for s in array.status] == [DiagnosticStatus.OK, DiagnosticStatus.OK,
                                               DiagnosticStatus.ERROR]
    assert all(s.hardware_id == NODE for s in array.status)
    assert {v.key: v.value for v in array.status[2].values}["a_age_s"] == "5.000"
