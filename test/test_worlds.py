"""Generated worlds: valid by construction, the same for a seed everywhere, and written as
scenario files the loader reads back equal."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest

from collocation_planner.bench.worlds import (
    FAMILIES,
    FLEET_LAYOUTS,
    generate,
    layout_of,
    world,
    write_worlds,
)
from collocation_planner.guesses.initial import shortest_route
from collocation_planner.problem.packing import required_goal_radius
from collocation_planner.problem.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent

#: Vehicles, goal distance [m] and obstacle counts each family promises.
RANGES = {
    "cluttered": ((2, 4), (20.0, 100.0), (3, 12)),
    "fleet": ((5, 16), (25.0, 60.0), (3, 8)),
    "far": ((1, 3), (100.0, 1000.0), (0, 6)),
    "moving": ((2, 3), (20.0, 100.0), (1, 6)),
    "mixed": ((2, 4), (20.0, 100.0), (3, 12)),
}


@pytest.mark.parametrize("family", FAMILIES)
def test_every_world_is_valid_by_construction(family: str) -> None:
    (low_v, high_v), (near, far), (_, high_o) = RANGES[family]
    for scenario in generate(family, 1, 6):
        assert low_v <= scenario.vehicle_count <= high_v
        # The fleet's centre is the origin: the goal lies at the drawn distance from it.
        distance = math.hypot(scenario.goal.x, scenario.goal.y)
        assert near - 1e-3 <= distance <= far + 1e-3
        assert len(scenario.obstacles) <= high_o
        assert len(scenario.obstacles) >= (1 if family == "moving" else 0)
        assert scenario.goal.radius >= required_goal_radius(scenario.vehicle_count,
                                                            scenario.min_separation)
        for a in scenario.starts:
            for o in scenario.obstacles:
                assert math.hypot(a.x - o.x, a.y - o.y) > o.radius + 2.0
        for i, a in enumerate(scenario.starts):
            for b in scenario.starts[i + 1:]:
                assert math.hypot(a.x - b.x, a.y - b.y) >= scenario.min_separation
        standing = [o for o in scenario.obstacles if not o.moving]
        for pose in scenario.starts:  # raises NoRouteError if the goal cannot be reached
            route = shortest_route((pose.x, pose.y), scenario.goal, standing, 0.5)
            end = route[-1]
            assert math.hypot(end[0] - scenario.goal.x, end[1] - scenario.goal.y) \
                < scenario.goal.radius


def test_the_families_differ_as_promised() -> None:
    moving = generate("moving", 1, 4)
    assert all(any(o.moving for o in s.obstacles) for s in moving)
    assert all(o.radius <= 4.0 for s in moving for o in s.obstacles)
    mixed = generate("mixed", 1, 4)
    assert all(s.vehicle.mixed for s in mixed)
    for s in mixed:
        assert all(0.15 <= v <= 0.3 for v in s.per_vehicle("speed"))
        assert all(1.1 <= d <= math.pi / 2 for d in s.per_vehicle("max_steering"))
    assert not any(s.vehicle.mixed for s in generate("cluttered", 1, 4))
    assert {layout_of("fleet", s) for s in range(1, 4)} == set(FLEET_LAYOUTS)


def test_a_seed_names_one_world_and_count_only_extends_the_list() -> None:
    assert generate("cluttered", 5, 3) == generate("cluttered", 5, 3)
    assert generate("cluttered", 5, 3)[1] == world("cluttered", 6)
    assert world("cluttered", 5) != world("cluttered", 6)
    # The family is part of the stream: the same seed in two families is two worlds.
    assert world("cluttered", 5).starts != world("mixed", 5).starts


def test_generated_numbers_are_rounded_so_files_are_stable() -> None:
    for scenario in generate("moving", 1, 3) + generate("fleet", 1, 3):
        for value in [v for p in scenario.starts for v in (p.x, p.y)] + [
                v for o in scenario.obstacles for v in (o.x, o.y, o.radius, o.vx, o.vy)]:
            assert round(value, 3) == value
        for pose in scenario.starts:
            assert round(pose.yaw, 4) == pose.yaw


def test_written_worlds_load_back_equal(tmp_path: Path) -> None:
    for family in FAMILIES:
        paths = write_worlds(family, 11, 2, tmp_path)
        assert [p.name for p in paths] == [f"{family}_11.yaml", f"{family}_12.yaml"]
        for path, scenario in zip(paths, generate(family, 11, 2)):
            assert load_scenario(path) == scenario
    again = write_worlds("mixed", 11, 1, tmp_path / "again")[0]
    assert again.read_bytes() == (tmp_path / "mixed_11.yaml").read_bytes()


def test_the_worlds_command_writes_scenario_files(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "collocation_planner", "worlds", "far", "--seed", "3",
         "--count", "2", "--output", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["far_3.yaml", "far_4.yaml"]
    assert load_scenario(tmp_path / "far_4.yaml") == world("far", 4)
    bad = subprocess.run(
        [sys.executable, "-m", "collocation_planner", "worlds", "forest", "--output",
         str(tmp_path)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "forest" in bad.stderr


def test_the_corpus_benchmark_records_a_world_against_the_seed() -> None:
    from collocation_planner.bench.corpus import (
        NUDGE_M,
        corpus_targets,
        format_corpus,
        nudged,
        summarise,
        world_record,
    )

    scenario = world("cluttered", 1004)  # two vehicles, three obstacles: a quick world
    moved = nudged(scenario, 1004)
    for a, b in zip(scenario.starts, moved.starts):
        assert math.hypot(a.x - b.x, a.y - b.y) == pytest.approx(NUDGE_M, rel=1e-3)
    record = world_record("cluttered", 1004, restarts=False)
    assert record["vehicles"] == scenario.vehicle_count
    assert record["seed_plan"]["verified"] and record["cold"]["verified"]
    assert record["nudged"]["verified"]
    # The ratio is to the median of three seed plans timed around the world's.
    samples = record["seed_plan"]["wall_samples_s"]
    assert len(samples) == 3 and record["seed_plan"]["wall_s"] == sorted(samples)[1]
    assert record["wall_over_seed"] == pytest.approx(record["cold"]["wall_s"] / sorted(samples)[1])
    # The nudge keeps the optimum: the perturbation probe's own verdict.
    assert record["nudged_same_answer"]
    summary = summarise([record])
    assert (summary["worlds"], summary["planned"], summary["verified"]) == (1, 1, 1)
    # Both vehicles reach the goal in the replay, so the spread of their arrivals is known.
    assert 0.0 <= record["cold"]["arrival_spread_s"] < record["cold"]["final_time"]
    assert summary["arrival_spread_s"]["max"] == record["cold"]["arrival_spread_s"]
    targets = corpus_targets("cluttered", [record], summary)
    assert targets[0]["pass"] is True  # planned and verified
    report = {"seeds": [1004, 1004], "processes": 1,
              "families": {"cluttered": {"summary": summary, "worlds": [record],
                                         "targets": targets}}}
    assert "cluttered (1 worlds" in format_corpus(report)
    assert "| arrival spread (replay, first entry into the goal)" in format_corpus(report)


def test_the_corpus_workers_plan_with_one_blas_thread_each(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Two planning processes with numpy's default BLAS threads (one per core) took 36 % more
    # wall time over twelve training fleets than with one each: the workers get one, the
    # report says so, and the caller's environment is left as it was.
    import os

    from collocation_planner.bench.corpus import BLAS_THREADS, format_corpus, run_corpus

    monkeypatch.delenv(BLAS_THREADS, raising=False)
    report = run_corpus(["cluttered"], 1004, 2, processes=2, restarts=False,
                        say=lambda message: None)
    assert BLAS_THREADS not in os.environ
    assert report["blas_threads"] == "1"  # as the worker processes saw it
    assert [w["seed"] for w in report["families"]["cluttered"]["worlds"]] == [1004, 1005]
    assert all(w["cold"]["verified"] for w in report["families"]["cluttered"]["worlds"])
    assert f"2 processes with {BLAS_THREADS}=1" in format_corpus(report)


def test_the_corpus_benchmark_refuses_an_unknown_family() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "collocation_planner", "bench", "--corpus", "cluttered,forest"],
        cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "forest" in done.stderr


@pytest.mark.numerics
def test_a_training_world_that_once_timed_out_plans_and_verifies() -> None:
    # cluttered 72: its fine solve stopped at Ipopt's acceptable level and the verification
    # re-solve, started from those multipliers, left the optimum until the world's 120 s limit
    # (docs/tuning.md, "Multipliers only from a solve that converged"). Within that same
    # limit it now plans and its replay verifies.
    from collocation_planner.bench.corpus import replay_verified
    from collocation_planner.solve.planner import Planner
    from collocation_planner.transcriptions.nlp_cache import NlpCache

    scenario = world("cluttered", 72)
    result = Planner(cache=NlpCache(None)).plan(scenario)
    assert result.success, result.message
    assert replay_verified(scenario, result)
