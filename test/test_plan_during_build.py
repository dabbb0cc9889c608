"""Goals that arrive while the planner node builds its start-up NLP: answered within their
limits, and the build goes on in the same solver process for the next plan. A real planner
process with a slow (seconds) build, this test as the action client, over DDS."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from action_msgs.msg import GoalStatus

from collocation_planner.ros import testing as harness
from collocation_planner_msgs.action import PlanPaths

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

ACTION = "/collocation_planner/plan_paths"
#: The seed at this size takes about 8 s to build here, far longer than a goal's 1 s limit.
BIG_NODES = 1025
BUILT = "NLP built in"
Result = PlanPaths.Result


def _children(pid: int) -> set[int]:
    """Process ids whose parent is ``pid`` (the solver process of a planner node)."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            # Fields after the command's closing parenthesis: state, ppid, ...
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.add(int(entry.name))
    return found


class Building(harness.NodeGroup):
    """A planner (no simulator: it plans from the file's starts) with a slow start-up build."""

    def __init__(self, tmp: Path) -> None:
        super().__init__(tmp, 167, "build_test", with_simulator=False,
                         planner={"collocation.nodes": BIG_NODES})

    def send(self, **fields: object) -> harness.GoalCall:
        return self.test.send_goal(PlanPaths, ACTION, PlanPaths.Goal(**fields), 60.0)

    def built(self) -> bool:
        return BUILT in self.planner.log()


@pytest.fixture(scope="module")
def building(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Building]:
    yield from harness.module_group(Building(tmp_path_factory.mktemp("plan_during_build")))


def test_goals_during_the_start_up_build_answer_at_once_and_keep_it(building: Building) -> None:
    if building.built():
        pytest.skip(f"the start-up build (N = {BIG_NODES}) ended before a goal could be sent")
    # A goal with a 1 s limit: answered "timeout" while the build still runs.
    status, result = building.send(max_solve_time=1.0).result(60.0)
    assert not building.built(), "the answer waited for the start-up build"
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.TIMEOUT, result.error_msg
    solver = _children(building.planner.pid)
    assert len(solver) == 1, solver

    # A goal cancelled while the build runs: answered "cancelled", and the build goes on.
    call = building.send()
    time.sleep(0.5)
    call.cancel()
    status, result = call.result(60.0)
    assert not building.built(), "the cancel waited for the start-up build"
    assert status == GoalStatus.STATUS_CANCELED
    assert result.error_code == Result.CANCELED, result.error_msg

    # The same solver process finishes the build, and the next plan solves on it.
    harness.wait_until(building.built, 120.0, what="the start-up build")
    status, result = building.send(max_solve_time=2.0).result(60.0)
    assert result.error_code in (Result.NONE, Result.TIMEOUT), result.error_msg
    assert _children(building.planner.pid) == solver, "the solver process was replaced"
    assert building.planner.log().count(BUILT) == 1
    assert os.path.exists(f"/proc/{next(iter(solver))}")
    building.alive()
