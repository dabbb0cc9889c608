"""Goals that arrive while the planner node builds its start-up NLP: answered within their
limits, and the build goes on in the same solver process for the next plan. A real planner
process with a slow (seconds) build, this test as the action client, over DDS."""

from __future__ import annotations

import os
import re
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ros_harness as harness
from action_msgs.msg import GoalStatus

from collocation_planner_msgs.action import PlanPaths

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

ACTION = "/collocation_planner/plan_paths"
#: The seed at this size takes 4-8 s to build here, far longer than SHORT_LIMIT; with the
#: penalty term (PENALTY) 6-8 s, which outlasts the seconds the test node can take to find
#: the planner's action server after it started building (3.1 s after "ready" once).
BIG_NODES = 1025
PENALTY = 1e-3
BUILT = "NLP built in"
#: The limit [s] of a goal sent during the build: an answer within it cannot have waited.
SHORT_LIMIT = 0.3
#: The planner's log line for the build's end, with its stamp [s since the epoch] (rcutils'
#: default format: "[INFO] [<stamp>] [<logger>]: <message>").
BUILT_LINE = re.compile(r"\[(\d+\.\d+)\] \[[^\]]*\]: " + BUILT)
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
                         planner={"collocation.nodes": BIG_NODES, "weights.penalty": PENALTY})

    def send(self, **fields: object) -> harness.GoalCall:
        return self.test.send_goal(PlanPaths, ACTION, PlanPaths.Goal(**fields), 60.0)

    def built(self) -> bool:
        return BUILT in self.planner.log()

    def built_at(self) -> float | None:
        """When [s since the epoch] the planner logged the end of its build; None before."""
        match = BUILT_LINE.search(self.planner.log())
        return float(match.group(1)) if match else None

    def answered_during_the_build(self, call: harness.GoalCall, due: float,
                                  what: str) -> None:
        """Fail if ``call``'s answer came after the build ended; skip if the build had ended
        before the answer was due (``due`` [s since the epoch]): then nothing tells an
        answer that waited from one that did not."""
        built_at = self.built_at()
        if built_at is not None and built_at < due:
            pytest.skip(f"the start-up build (N = {BIG_NODES}) ended before {what} was due")
        assert call.ended_at is not None
        assert built_at is None or call.ended_at < built_at, (
            f"{what}: the answer waited for the start-up build")


@pytest.fixture(scope="module")
def building(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Building]:
    yield from harness.module_group(Building(tmp_path_factory.mktemp("plan_during_build")))


def test_goals_during_the_start_up_build_answer_at_once_and_keep_it(building: Building) -> None:
    # A goal with a short limit: answered "timeout" while the build still runs. It is due
    # SHORT_LIMIT after it went out, which is after the action server was found (on a
    # loaded machine that took seconds of the build).
    call = building.send(max_solve_time=SHORT_LIMIT)
    status, result = call.result(60.0)
    assert call.sent_at is not None
    building.answered_during_the_build(call, call.sent_at + SHORT_LIMIT,
                                       "the goal with a short limit")
    assert status == GoalStatus.STATUS_ABORTED
    assert result.error_code == Result.TIMEOUT, result.error_msg
    solver = _children(building.planner.pid)
    assert len(solver) == 1, solver

    # A goal cancelled while the build runs: answered "cancelled", and the build goes on.
    call = building.send()
    time.sleep(0.2)
    asked_at = time.time()
    call.cancel()
    status, result = call.result(60.0)
    building.answered_during_the_build(call, asked_at, "the cancelled goal")
    assert status == GoalStatus.STATUS_CANCELED
    assert result.error_code == Result.CANCELED, result.error_msg

    # The same solver process finishes the build, and the next plan solves on it.
    harness.wait_until(building.built, 120.0, what="the start-up build")
    assert building.built_at() is not None, "the build's log line has no stamp"
    status, result = building.send(max_solve_time=2.0).result(60.0)
    assert result.error_code in (Result.NONE, Result.TIMEOUT), result.error_msg
    assert _children(building.planner.pid) == solver, "the solver process was replaced"
    assert building.planner.log().count(BUILT) == 1
    assert os.path.exists(f"/proc/{next(iter(solver))}")
    building.alive()
