"""The solver process (no ROS): same plans as in-process, progress, cancel, crashes, close."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from collocation_planner.problem.scenario import Scenario, load_scenario
from collocation_planner.simulation.result import Progress, json_safe
from collocation_planner.solve.planner import Planner
from collocation_planner.solve.solver_process import SolverProcess

CONFIG = Path(__file__).resolve().parents[1] / "config"
NODES = 21


@pytest.fixture(scope="module")
def seed() -> Scenario:
    return load_scenario(CONFIG / "seed_scenario.yaml").replace(nodes=NODES)


@pytest.fixture
def solver() -> Iterator[SolverProcess]:
    process = SolverProcess()
    try:
        yield process
    finally:
        process.close()


def test_a_plan_in_the_process_is_the_plan_of_an_in_process_planner(
    solver: SolverProcess, seed: Scenario
) -> None:
    local: list[Progress] = []
    here = Planner().plan(seed, progress=local.append)
    updates: list[tuple[Progress, str]] = []
    there = solver.plan(
        seed, progress=lambda p: updates.append((p, threading.current_thread().name))
    )
    assert here.success and there.success, (here.message, there.message)
    assert there.final_time == pytest.approx(here.final_time, rel=1e-9)
    assert there.iterations == here.iterations
    assert there.checks == here.checks
    assert solver.pid is not None and solver.pid != os.getpid()
    # The same progress, Ipopt iteration by iteration and stage by stage, delivered on the
    # calling thread (json_safe: a stage start's NaN objective compares as None).
    assert [json_safe((p.stage, p.candidate, p.iteration, p.objective)) for p, _ in updates] == [
        json_safe((p.stage, p.candidate, p.iteration, p.objective)) for p in local
    ]
    assert {thread for _, thread in updates} == {threading.current_thread().name}
    # The child keeps its NLP: a warm replan neither rebuilds nor starts a new process.
    again = solver.plan(seed, warm_start=there)
    assert again.success and again.build_time_s == 0.0 and solver.starts == 1


def test_cancel_stops_the_solve_and_the_next_plan_is_not_cancelled(
    solver: SolverProcess, seed: Scenario
) -> None:
    solver.prepare(seed)
    cancel = threading.Event()

    def cancel_at_first_iteration(update: Progress) -> None:
        cancel.set()

    result = solver.plan(seed, progress=cancel_at_first_iteration, cancel=cancel)
    assert not result.success and result.status == "cancelled", result.message
    assert solver.starts == 1, "stopped within an iteration, not killed"
    assert solver.plan(seed).success


#: A seed NLP whose build takes seconds (3 s here, about 2 s of it the fine NLP).
BIG_NODES = 513


def _big(seed: Scenario, max_solve_time: float | None = None) -> Scenario:
    big = seed.replace(nodes=BIG_NODES)
    if max_solve_time is None:
        return big
    return big.replace(solver=dataclasses.replace(big.solver, max_solve_time=max_solve_time))


def test_a_cancel_during_an_nlp_build_answers_at_once_and_keeps_the_build(
    solver: SolverProcess, seed: Scenario
) -> None:
    solver.prepare(seed)
    child = solver.pid
    cancel = threading.Event()
    # A plan builds its own NLP first (no iteration hook there); the cancel comes meanwhile.
    threading.Timer(0.2, cancel.set).start()
    asked = time.monotonic()
    result = solver.plan(_big(seed), cancel=cancel)
    answered = time.monotonic() - asked
    assert result.status == "cancelled", result.message
    assert "during an NLP build" in result.message
    # The child went on building: preparing the same shape now only waits for that build.
    assert solver.prepare(_big(seed)) == 0.0
    built = time.monotonic() - asked
    print(f"cancel answered after {answered:.2f} s, the build ended after {built:.2f} s")
    assert answered < 0.5 * built
    assert solver.pid == child and solver.starts == 1


def test_a_plan_queued_behind_a_build_answers_at_its_limit_and_keeps_the_build(
    solver: SolverProcess, seed: Scenario
) -> None:
    # The planner node's start-up build: prepare() on one thread, a plan on another.
    build: dict[str, float] = {}
    started = time.monotonic()

    def prepare() -> None:
        build["time"] = solver.prepare(_big(seed))
        build["ended"] = time.monotonic() - started

    building = threading.Thread(target=prepare)
    building.start()
    time.sleep(0.2)
    result = solver.plan(_big(seed, max_solve_time=0.5))
    answered = time.monotonic() - started
    child = solver.pid
    building.join()
    print(f"timeout answered after {answered:.2f} s, the build ended after "
          f"{build['ended']:.2f} s")
    assert result.status == "timeout", result.message
    assert build["time"] > 0.0 and answered < build["ended"]
    assert solver.prepare(_big(seed)) == 0.0
    assert solver.pid == child and solver.starts == 1
    assert solver.plan(seed).success, "the queued plan's late answer is not taken as this one's"


def test_a_killed_process_answers_error_and_the_next_plan_starts_a_new_one(
    solver: SolverProcess, seed: Scenario
) -> None:
    solver.prepare(seed)
    victim = solver.pid
    assert victim is not None

    def kill_at_first_iteration(update: Progress) -> None:
        os.kill(victim, signal.SIGKILL)

    result = solver.plan(seed.replace(nodes=NODES + 2), progress=kill_at_first_iteration)
    assert not result.success and result.status == "error"
    assert "solver process was killed by signal 9" in result.message
    assert solver.pid is None
    assert solver.plan(seed).success
    assert solver.pid not in (None, victim) and solver.starts == 2


def test_close_ends_the_process(seed: Scenario) -> None:
    solver = SolverProcess()
    solver.prepare(seed)
    pid = solver.pid
    solver.close()
    assert solver.pid is None
    with pytest.raises(ProcessLookupError):
        for _ in range(50):  # reaped by close; give the kernel a moment
            os.kill(pid, 0)
            time.sleep(0.05)


def test_a_script_without_a_main_guard_can_use_it(tmp_path: Path) -> None:
    """multiprocessing's spawn would re-run such a script in the child and fail."""
    script = tmp_path / "notebook_like.py"
    script.write_text(
        "from collocation_planner.problem.scenario import load_scenario\n"
        "from collocation_planner.solve.solver_process import SolverProcess\n"
        f"scenario = load_scenario({str(CONFIG / 'seed_scenario.yaml')!r})"
        f".replace(nodes={NODES})\n"
        "solver = SolverProcess()\n"
        "result = solver.plan(scenario)\n"
        "solver.close()\n"
        "print('PLANNED', result.success, result.final_time)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    assert "PLANNED True" in done.stdout, done.stdout + done.stderr


def test_alive_follows_the_child(solver: SolverProcess, seed: Scenario) -> None:
    """What the planner node's diagnostics report as "solver process alive"."""
    assert not solver.alive
    solver.prepare(seed)
    assert solver.alive and solver.pid is not None
    solver.close()
    assert not solver.alive
