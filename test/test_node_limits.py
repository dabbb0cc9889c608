"""What a planner node keeps and how fast it ticks are bounded: answered PlanPaths results
expire after ``result_timeout``, and ``replan_period`` has a floor (0 = off stays allowed)."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ros_harness as harness
from action_msgs.msg import GoalStatus

from collocation_planner.problem.parameters import ParameterError, check_number
from collocation_planner_msgs.action import PlanPaths

pytestmark = pytest.mark.ros

RESULT_TIMEOUT = 1.0  # [s]


@pytest.fixture(scope="module")
def group(tmp_path_factory: pytest.TempPathFactory) -> Iterator[harness.NodeGroup]:
    yield from harness.module_group(harness.NodeGroup(
        tmp_path_factory.mktemp("limits"), salt=131, test_name="limits_test",
        planner={"result_timeout": RESULT_TIMEOUT}, with_simulator=False))


def test_a_replan_period_below_the_floor_is_refused_naming_it() -> None:
    for period in (0.0, 0.05, 1.0):
        assert check_number("replan_period", period) == period
    for period in (0.001, 0.049, -1.0):
        with pytest.raises(ParameterError, match="replan_period"):
            check_number("replan_period", period)


def test_the_node_refuses_a_replan_period_that_would_burn_a_core(
        group: harness.NodeGroup) -> None:
    refused = harness.set_parameter(group.test, "collocation_planner", "replan_period", 0.001)
    assert not refused.successful
    assert "replan_period" in refused.reason and "0.05" in refused.reason, refused.reason
    assert harness.set_parameter(group.test, "collocation_planner", "replan_period",
                                 0.05).successful
    assert harness.set_parameter(group.test, "collocation_planner", "replan_period",
                                 0.0).successful
    group.alive()


def test_an_answered_goal_is_forgotten_after_the_result_timeout(
        group: harness.NodeGroup) -> None:
    # Answered at once (a bad field), so that only the server's keeping is measured.
    call = group.test.send_goal(PlanPaths, "/collocation_planner/plan_paths",
                                PlanPaths.Goal(max_solve_time=-1.0), 30.0)
    _, result = call.result(30.0)
    assert result.error_code == PlanPaths.Result.INVALID_REQUEST
    assert call.status_again() == GoalStatus.STATUS_ABORTED  # kept while fresh
    harness.wait_until(lambda: call.status_again() == GoalStatus.STATUS_UNKNOWN,
                       RESULT_TIMEOUT + 30.0, spin=lambda dt: time.sleep(0.5),
                       what="the result to expire")
    group.alive()


def test_results_are_kept_for_the_default_timeout_otherwise(tmp_path: Path) -> None:
    assert check_number("result_timeout", 60.0) == 60.0
    with pytest.raises(ParameterError, match="result_timeout"):
        check_number("result_timeout", 0.0)
