"""The speed benchmark's baselines solve the planner's problem, and the benchmark writes its
documented report. No timing is asserted here: the speed targets live in the benchmark."""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import pytest
import yaml

from collocation_planner import Circle, Planner, Pose, Scenario, SolverSettings
from collocation_planner.bench.baselines import slsqp_plan, textbook_opti_plan
from collocation_planner.bench.speed import SCHEMA, fleet_scenario_path, main, moved_starts
from collocation_planner.problem.scenario import load_scenario, scenario_to_parameters
from collocation_planner.problem.tuning import Tuning

#: The planner from the same straight-line guess as the baselines, without verification
#: margins, so all three solve the same NLP from the same point.
STRAIGHT = SolverSettings(initial_guess="straight", verify=False)


def two_rovers(nodes: int, obstacles: tuple[Circle, ...] = ()) -> Scenario:
    """Two rovers whose goal is too small for both to stop at its centre: the separation
    constraint is active at the end."""
    return Scenario(
        vehicle_names=("a", "b"),
        starts=(Pose(0.0, 0.0, 0.0), Pose(0.0, -3.0, 0.0)),
        goal=Circle(12.0, 2.0, 1.5),
        obstacles=obstacles,
        nodes=nodes,
        solver=STRAIGHT,
    )


def one_rover(nodes: int) -> Scenario:
    """One rover that has to steer around an obstacle next to its straight line."""
    return Scenario(
        vehicle_names=("a",),
        starts=(Pose(0.0, 0.0, 0.0),),
        goal=Circle(12.0, 2.0, 1.5),
        obstacles=(Circle(6.0, 1.2, 1.5),),
        nodes=nodes,
        solver=STRAIGHT,
    )


#: The planner without the proximal tie-break of a small fleet's fine solve, whose pull to
#: the solve's start and starting margins leave tf a little above the NLP's own minimum.
UNTIED = dataclasses.replace(Tuning(), proximal_vehicles=3)


def planner_final_time(scenario: Scenario, tuning: Tuning = UNTIED) -> float:
    result = Planner(tuning=tuning).plan(scenario)
    assert result.success, result.message
    return result.final_time


@pytest.mark.parametrize(
    ("scenario", "rtol"),
    [
        # Defects, goal circle and separation only: the very same NLP as the planner's.
        (two_rovers(21), 1e-6),
        # The planner also keeps the chord between clearance points outside an obstacle, a
        # slightly larger radius than the textbook's d >= R (0.06 % of tf here).
        (two_rovers(21, (Circle(6.0, 1.2, 1.5),)), 3e-3),
    ],
    ids=["separation", "obstacle"],
)
def test_textbook_opti_reaches_the_planners_optimum(scenario: Scenario, rtol: float) -> None:
    record = textbook_opti_plan(scenario, max_time_s=60.0)
    assert record["success"], record["status"]
    assert not record["capped"]
    assert record["iterations"] > 0
    assert record["total_s"] == pytest.approx(record["build_s"] + record["solve_s"])
    assert record["final_time"] == pytest.approx(planner_final_time(scenario), rel=rtol)
    # With its tie-break (the default) the planner stays within 3e-4 of tf above it: the
    # tie-break's pull and its 3 mm starting separation margin (two rovers: 2.0e-4).
    tied, untied = planner_final_time(scenario, Tuning()), record["final_time"]
    assert untied * (1.0 - rtol) <= tied <= untied * (1.0 + 3e-4 + rtol)


def test_slsqp_solves_the_planners_nlp() -> None:
    scenario = one_rover(11)
    record = slsqp_plan(scenario, max_time_s=60.0)
    assert record["success"], record["status"]
    assert record["max_violation"] < 1e-6
    assert record["final_time"] == pytest.approx(planner_final_time(scenario), rel=1e-6)


def test_a_capped_baseline_says_so() -> None:
    record = slsqp_plan(two_rovers(21, (Circle(6.0, 1.2, 1.5),)), max_time_s=1e-3)
    assert record["capped"] and not record["success"]
    assert record["status"] == "capped at 0.001 s"
    assert math.isfinite(record["final_time"])


def test_the_warm_replan_moves_every_start_half_a_metre_ahead() -> None:
    scenario = two_rovers(11).with_starts([Pose(1.0, 2.0, math.pi / 2), Pose(0.0, -3.0, 0.0)])
    moved = moved_starts(scenario)
    assert moved.starts[0].x == pytest.approx(1.0)
    assert moved.starts[0].y == pytest.approx(2.5)
    assert moved.starts[1].x == pytest.approx(0.5)
    assert [p.yaw for p in moved.starts] == [p.yaw for p in scenario.starts]


def test_the_four_vehicle_scenario_matches_issue_4() -> None:
    scenario = load_scenario(fleet_scenario_path())
    assert scenario.vehicle_count == 4
    assert len(scenario.obstacles) == 12
    assert scenario.min_separation == 2.25
    moved_starts(scenario)  # the warm replan's starts are valid too


def write_scenario(path: Path, scenario: Scenario) -> Path:
    path.write_text(
        yaml.safe_dump({"/**": {"ros__parameters": scenario_to_parameters(scenario)}}),
        encoding="utf-8",
    )
    return path


def test_bench_main_writes_the_documented_report(tmp_path: Path, capsys) -> None:
    # Tiny stand-ins for the seed and the four-vehicle scenario keep this test short.
    seed = write_scenario(tmp_path / "seed.yaml", one_rover(11).replace(solver=SolverSettings()))
    fleet = write_scenario(tmp_path / "fleet.yaml", two_rovers(11).replace(
        solver=SolverSettings()
    ))
    output = tmp_path / "out" / "bench.json"
    status = main(
        [
            "--quick", "--nodes", "11", "--output", str(output),
            "--seed-scenario", str(seed), "--fleet-scenario", str(fleet),
        ]
    )
    assert status == 0
    report = json.loads(output.read_text(encoding="utf-8"))
    assert set(report) == {
        "schema", "machine", "settings", "rows", "fleet", "fleets", "cache", "far",
        "scaling", "targets", "elapsed_s",
    }
    assert report["fleets"] is None  # the fleet family runs with --fleet only
    assert report["cache"] is None  # the fresh-process cache section with --cache-bench only
    assert report["far"] is None  # the far goals run with --far only
    assert report["schema"] == SCHEMA
    assert {"date", "cpu_count", "casadi"} <= set(report["machine"])
    (row,) = report["rows"]
    assert row["nodes"] == 11
    for run in ("cold", "warm"):
        assert {"total_s", "build_s", "solve_s", "iterations", "final_time", "success"} <= set(
            row[run]
        )
    assert row["warm"]["build_s"] == 0.0  # the warm replan reuses the built NLP
    for baseline in ("opti", "slsqp"):
        assert {"total_s", "build_s", "solve_s", "iterations", "final_time", "success",
                "status", "capped"} <= set(row[baseline])
    assert set(row["ratios"]) == {"opti_over_cold", "slsqp_over_cold", "warm_over_cold"}
    assert report["fleet"]["nodes"] == 11 and report["fleet"]["ratio"] > 0
    targets = report["targets"]
    assert [t["name"] for t in targets] == [
        "opti_over_cold_65", "cold_257_over_65", "warm_over_cold", "warm_reuses_nlp",
        "four_over_seed",
    ]
    for target in targets:
        assert set(target) == {
            "name", "description", "value", "limit", "comparison", "pass", "note"
        }
        # A verdict exactly when there is a value: at N = 11 only the N = 65 / 257 ones lack it.
        assert (target["pass"] is None) == (target["value"] is None), target
    assert [t["pass"] is None for t in targets] == [True, True, False, False, False]

    # One printed line per target, in order: its verdict, then its description and limit.
    printed = capsys.readouterr().out.splitlines()
    start = printed.index("Targets") + 1
    lines = printed[start : start + len(targets)]
    assert printed[start + len(targets)] == f"wrote {output}"
    for line, target in zip(lines, targets):
        verdict = {True: "PASS", False: "FAIL", None: "n/a"}[target["pass"]]
        assert re.match(rf"  {re.escape(verdict)} +{re.escape(target['description'])}: ", line)
        assert f"(target {target['comparison']} {target['limit']:g})" in line, line


def test_bench_main_rejects_bad_node_lists() -> None:
    with pytest.raises(SystemExit):
        main(["--nodes", "65,two"])


def test_the_cache_section_times_fresh_processes_side_by_side(tmp_path: Path) -> None:
    """Cold and warm-cache first plans, each in a process of its own: the warm ones load
    every NLP (the coarse mesh and the full one) and plan the same as the cold one."""
    from collocation_planner.bench.cache import cache_targets, format_cache, run_cache_bench
    from collocation_planner.bench.speed import _target

    seed = write_scenario(tmp_path / "seed.yaml", one_rover(11).replace(solver=SolverSettings()))
    report = run_cache_bench(seed, nodes=(11,), repeats=1, limit_s=60.0)
    (row,) = report["rows"]
    assert row["nodes"] == 11 and row["same_plan"] and row["all_hits"]
    assert row["fill"]["cache_stores"] >= 1 and row["cold"]["cache_hits"] == 0
    assert row["warm"]["cache_hits"] == row["fill"]["cache_stores"]
    assert row["before"]["cache_hits"] == 0
    assert row["ratio"] == row["warm"]["total_s"] / row["before"]["total_s"]
    assert row["warm_over_cold"] == row["warm"]["total_s"] / row["cold"]["total_s"]
    assert cache_targets(report, _target) == []  # targets at N = 65 and 257 only
    assert format_cache(report)[-1].split()[0] == "11"
