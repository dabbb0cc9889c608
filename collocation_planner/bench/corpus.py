"""The generated-world benchmark: ``python -m collocation_planner bench --corpus FAMILY,...``.

Worlds ``seed`` .. ``seed + count - 1`` of each family
(:mod:`collocation_planner.bench.worlds`) are planned, one world at a time, each by a fresh
:class:`~collocation_planner.solve.planner.Planner` (no on-disk NLP cache, so every cold plan
builds). Each world's cold plan is timed between cold plans of the seed scenario in the same
process (one before it, one right after it, one after the world's other plans), so that its
wall time is a ratio to the seed's under the same load: to the median of the three, since one
seed plan of 0.3 s swings by half with the other worker's load. Per world it then records:

* an independent replay: the plan's steering integrated again
  (:func:`~collocation_planner.simulation.replay.simulate_plan`) and checked against the goal, the
  obstacles and the separation to :data:`REPLAY_TOLERANCE`;
* restarts: the same world planned from the route guess alone and from the straight guess
  alone (``solver.initial_guess``), so that a cold plan stuck in a poorer local optimum shows
  as a gap to the best tf found;
* a perturbation probe: every start moved :data:`NUDGE_M` in a direction drawn from the
  world's seed, planned cold again: verified again, tf within :data:`SAME_TF` and iterations
  within :data:`SAME_ITERATIONS` of the cold plan.

With ``--jobs 2`` the worlds are shared between two worker processes (each times its own seed
plans), each with one BLAS thread unless ``OPENBLAS_NUM_THREADS`` says otherwise
(:data:`BLAS_THREADS`). Percentiles are numpy's linear interpolation; with 8 worlds the p90
lies between the two slowest.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from collocation_planner.bench.machine import machine_facts, warm_up_solver
from collocation_planner.bench.scenarios import seed_scenario_path
from collocation_planner.bench.worlds import FAMILIES, layout_of, world
from collocation_planner.problem.scenario import Pose, Scenario, load_scenario
from collocation_planner.simulation.replay import arrival_spread, check_paths, simulate_plan
from collocation_planner.simulation.result import PlanResult, json_safe
from collocation_planner.solve.planner import Planner
from collocation_planner.transcriptions.nlp_cache import NlpCache

__all__ = ["NUDGE_M", "corpus_targets", "format_corpus", "nudged", "run_corpus",
           "summarise", "world_record"]

SCHEMA = "collocation_planner.bench.corpus/1"

#: How far the perturbation probe moves every start [m].
NUDGE_M = 1e-6
#: The probe's plan is "the same answer" when verified and its tf within this fraction.
SAME_TF = 1e-3
#: ... and "the same run" when its iterations are within this fraction of the cold plan's.
SAME_ITERATIONS = 0.3
#: Slack of the independent replay's checks [m] (what users check plans against).
REPLAY_TOLERANCE = 1e-3
#: The guesses each restart is planned from alone.
RESTART_GUESSES = ("route", "straight")

#: Targets on held-out seeds: (iterations median, p90, max; wall x seed median, p90).
NEAR_TARGETS = {"iterations": (120, 300, 600), "wall": (4.0, 10.0)}
#: Fleet wall p90 targets by size: up to 8 vehicles 12x the seed, up to 16 vehicles 30x.
FLEET_WALL_P90 = ((8, 12.0), (16, 30.0))
FAR_ITERATIONS_P90_OVER_SEED = 3.0
SAME_ANSWER_SHARE = 0.98
SAME_ITERATIONS_SHARE = 0.90

_seed_scenario: Scenario | None = None


def nudged(scenario: Scenario, seed: int, distance: float = NUDGE_M) -> Scenario:
    """``scenario`` with every start moved ``distance`` [m] in a direction drawn from
    ``seed`` (the same on every machine)."""
    angles = np.random.default_rng([7, seed]).uniform(-math.pi, math.pi, scenario.vehicle_count)
    return scenario.with_starts(
        Pose(p.x + distance * math.cos(a), p.y + distance * math.sin(a), p.yaw)
        for p, a in zip(scenario.starts, angles)
    )


def replay_verified(scenario: Scenario, result: PlanResult) -> bool:
    """Whether ``result``'s steering, integrated again, reaches the goal and keeps clear of
    the obstacles and of the other vehicles (to :data:`REPLAY_TOLERANCE`)."""
    return _replayed(scenario, result)[0]


def _replayed(scenario: Scenario, result: PlanResult) -> tuple[bool, float | None]:
    """(:func:`replay_verified`, the replay's arrival spread [s]; None without a plan)."""
    if not result.success or not result.vehicles:
        return False, None
    simulated = simulate_plan(scenario, result.vehicles)
    checks = check_paths(scenario, simulated, result.vehicles)
    verified = bool(checks.goal_reached
                    and checks.min_obstacle_clearance >= -REPLAY_TOLERANCE
                    and checks.min_separation >= scenario.min_separation - REPLAY_TOLERANCE)
    return verified, json_safe(arrival_spread(simulated, scenario.goal))


def _record(result: PlanResult, scenario: Scenario, wall_s: float | None = None) -> dict:
    verified, spread = _replayed(scenario, result)
    return {
        "success": result.success,
        "verified": verified,
        "arrival_spread_s": spread,
        "status": result.status,
        "iterations": result.iterations,
        "final_time": json_safe(result.final_time),
        "initial_guess": result.initial_guess,
        "wall_s": wall_s,
    }


def _cold(scenario: Scenario) -> tuple[Planner, PlanResult, float]:
    planner = Planner(cache=NlpCache(None))  # cold means built, whatever is on disk
    started = time.perf_counter()
    result = planner.plan(scenario)
    return planner, result, time.perf_counter() - started


def _seed() -> Scenario:
    """The seed scenario, loaded once per process (the Ipopt plugin warmed up with it)."""
    global _seed_scenario
    if _seed_scenario is None:

        warm_up_solver()
        _seed_scenario = load_scenario(seed_scenario_path())
    return _seed_scenario


def world_record(family: str, seed: int, restarts: bool = True,
                 time_limit_s: float | None = None) -> dict:
    """Everything measured on world ``seed`` of ``family`` (the module docstring says what);
    ``time_limit_s`` [s] replaces the world's own ``max_solve_time`` if given."""
    scenario = world(family, seed)
    if time_limit_s is not None:
        scenario = scenario.replace(
            solver=dataclasses.replace(scenario.solver, max_solve_time=time_limit_s))
    seed_scenario = _seed()
    _, seed_result, seed_wall = _cold(seed_scenario)
    planner, result, wall = _cold(scenario)
    seed_walls = [seed_wall, _cold(seed_scenario)[2]]
    record = {
        "family": family,
        "seed": seed,
        "layout": layout_of(family, seed),
        "vehicles": scenario.vehicle_count,
        "obstacles": len(scenario.obstacles),
        "moving_obstacles": sum(o.moving for o in scenario.obstacles),
        "goal_distance_m": round(math.hypot(scenario.goal.x, scenario.goal.y), 1),
        "cold": _record(result, scenario, wall),
        "restarts": {},
    }
    if restarts:
        for guess in RESTART_GUESSES:
            forced = scenario.replace(
                solver=dataclasses.replace(scenario.solver, initial_guess=guess))
            record["restarts"][guess] = _record(planner.plan(forced), forced)
    probe = nudged(scenario, seed)
    record["nudged"] = _record(Planner(cache=NlpCache(None)).plan(probe), probe)
    seed_walls.append(_cold(seed_scenario)[2])
    typical = float(np.median(seed_walls))
    record["seed_plan"] = {**_record(seed_result, seed_scenario, typical),
                           "wall_samples_s": seed_walls}
    record["wall_over_seed"] = wall / typical
    record.update(_comparisons(record))
    return record


def _comparisons(record: dict) -> dict:
    """The tf gap to the best plan found and the perturbation probe's verdicts."""
    cold, probe = record["cold"], record["nudged"]
    found = [r["final_time"] for r in (cold, *record["restarts"].values())
             if r["verified"] and r["final_time"] is not None]
    best = min(found) if found else None
    gap = None
    if cold["verified"] and best:
        gap = cold["final_time"] / best - 1.0
    same_answer = bool(cold["verified"] and probe["verified"]
                       and abs(probe["final_time"] / cold["final_time"] - 1.0) <= SAME_TF)
    same_iterations = bool(
        cold["iterations"] and abs(probe["iterations"] / cold["iterations"] - 1.0)
        <= SAME_ITERATIONS)
    return {"best_final_time": best, "tf_gap_to_best": gap, "nudged_same_answer": same_answer,
            "nudged_same_iterations": same_iterations}


# ---------------------------------------------------------------------------------------------
# Summaries and targets
# ---------------------------------------------------------------------------------------------


def _spread(values: Sequence[float]) -> dict:
    if not values:
        return {"median": None, "p90": None, "max": None}
    array = np.asarray(values, dtype=float)
    return {"median": float(np.median(array)), "p90": float(np.percentile(array, 90)),
            "max": float(array.max())}


def summarise(records: list[dict]) -> dict:
    """The per-family numbers of the table (JSON-ready)."""
    count = len(records)
    gaps = [r["tf_gap_to_best"] for r in records if r["tf_gap_to_best"] is not None]
    seed_walls = [r["seed_plan"]["wall_s"] for r in records]
    return {
        "worlds": count,
        "planned": sum(r["cold"]["success"] for r in records),
        "verified": sum(r["cold"]["verified"] for r in records),
        "iterations": _spread([r["cold"]["iterations"] for r in records]),
        "arrival_spread_s": _spread([r["cold"]["arrival_spread_s"] for r in records
                                     if r["cold"].get("arrival_spread_s") is not None]),
        "wall_over_seed": _spread([r["wall_over_seed"] for r in records]),
        "seed_wall_s_median": float(np.median(seed_walls)) if seed_walls else None,
        "seed_iterations": records[0]["seed_plan"]["iterations"] if records else None,
        "tf_gap_to_best": _spread(gaps),
        "cold_is_best": sum(g <= SAME_TF for g in gaps),
        "nudged_verified": sum(r["nudged"]["verified"] for r in records),
        "nudged_same_answer": sum(r["nudged_same_answer"] for r in records),
        "nudged_same_iterations": sum(r["nudged_same_iterations"] for r in records),
    }


def _limit(name: str, value: float | None, limit: float, at_least: bool = False) -> dict:
    verdict = None if value is None else bool(value >= limit if at_least else value <= limit)
    return {"name": name, "value": value, "limit": limit,
            "comparison": ">=" if at_least else "<=", "pass": verdict}


def corpus_targets(family: str, records: list[dict], summary: dict) -> list[dict]:
    """The issue's targets for one family, each with its value and PASS/FAIL."""
    count = max(summary["worlds"], 1)
    targets = [
        _limit("planned and verified [share]", summary["verified"] / count, 1.0, at_least=True),
        _limit("perturbed: same answer [share]", summary["nudged_same_answer"] / count,
               SAME_ANSWER_SHARE, at_least=True),
        _limit("perturbed: iterations within 30 % [share]",
               summary["nudged_same_iterations"] / count, SAME_ITERATIONS_SHARE, at_least=True),
    ]
    iterations, wall = summary["iterations"], summary["wall_over_seed"]
    if family in ("cluttered", "moving", "mixed"):
        for key, limit in zip(("median", "p90", "max"), NEAR_TARGETS["iterations"]):
            targets.append(_limit(f"iterations {key}", iterations[key], limit))
        for key, limit in zip(("median", "p90"), NEAR_TARGETS["wall"]):
            targets.append(_limit(f"wall x seed {key}", wall[key], limit))
    elif family == "far":
        seed_iterations = summary["seed_iterations"] or 1
        p90 = iterations["p90"]
        targets.append(_limit("iterations p90 / seed's", None if p90 is None
                              else p90 / seed_iterations, FAR_ITERATIONS_P90_OVER_SEED))
    elif family == "fleet":
        targets += _fleet_targets(records)
    return targets


def _fleet_targets(records: list[dict]) -> list[dict]:
    """Wall p90 by fleet size (up to 8, 9 to 16 vehicles) and start layout."""
    targets = []
    smallest = 0
    for largest, limit in FLEET_WALL_P90:
        for layout in sorted({r["layout"] for r in records}):
            walls = [r["wall_over_seed"] for r in records
                     if r["layout"] == layout and smallest < r["vehicles"] <= largest]
            if walls:
                targets.append(_limit(
                    f"{smallest + 1}-{largest} vehicles, {layout}: wall x seed p90 "
                    f"({len(walls)} worlds)", _spread(walls)["p90"], limit))
        smallest = largest
    return targets


# ---------------------------------------------------------------------------------------------
# Running and printing
# ---------------------------------------------------------------------------------------------


#: The variable that sets numpy's BLAS threads in the worker processes (1 unless set): with a
#: thread per core in each, the threads of one process spun on the core the other plans on
#: (docs/performance.md, "BLAS threads in the corpus workers").
BLAS_THREADS = "OPENBLAS_NUM_THREADS"


def _blas_threads() -> str | None:
    """This process's :data:`BLAS_THREADS` setting (None: numpy's default)."""
    return os.environ.get(BLAS_THREADS)


def _run_worlds(jobs: list[tuple[str, int]], processes: int, restarts: bool,
                time_limit_s: float | None, say: Callable[[str], None]
                ) -> tuple[list[dict], str | None]:
    """The world records, and the planning processes' :data:`BLAS_THREADS` setting."""
    def told(record: dict) -> dict:
        cold = record["cold"]
        say(f"corpus: {record['family']} {record['seed']}: {record['vehicles']} vehicles, "
            f"{'verified' if cold['verified'] else 'NOT verified'} [{cold['status']}], "
            f"{cold['iterations']} it, {record['wall_over_seed']:.1f}x seed, "
            f"nudged {record['nudged']['iterations']} it")
        return record

    if processes <= 1:
        return [told(world_record(family, seed, restarts, time_limit_s))
                for family, seed in jobs], _blas_threads()
    context = multiprocessing.get_context("spawn")
    # Spawned workers read the environment when they load numpy.
    unset = BLAS_THREADS not in os.environ
    if unset:
        os.environ[BLAS_THREADS] = "1"
    try:
        with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
            threads = pool.submit(_blas_threads)
            futures = [pool.submit(world_record, family, seed, restarts, time_limit_s)
                       for family, seed in jobs]
            return [told(f.result()) for f in futures], threads.result()
    finally:
        if unset:
            del os.environ[BLAS_THREADS]


def run_corpus(families: Sequence[str], seed: int, count: int, processes: int = 1,
               restarts: bool = True, time_limit_s: float | None = None,
               say: Callable[[str], None] | None = None) -> dict:
    """The corpus report (JSON-ready): worlds ``seed`` .. ``seed + count - 1`` of each of
    ``families``, in ``processes`` worker processes, each plan limited to ``time_limit_s``
    [s] (None: the worlds' own 120 s)."""
    say = say or (lambda message: print(message, file=sys.stderr, flush=True))
    unknown = [f for f in families if f not in FAMILIES]
    if unknown:
        raise ValueError(f"unknown world families {unknown}: choose from {', '.join(FAMILIES)}")
    jobs = [(family, seed + k) for family in families for k in range(count)]
    records, blas_threads = _run_worlds(jobs, processes, restarts, time_limit_s, say)
    report: dict = {"schema": SCHEMA, "machine": machine_facts(), "processes": processes,
                    # The planning processes' BLAS threads (None: numpy's default).
                    "blas_threads": blas_threads,
                    "seeds": [seed, seed + count - 1], "restarts": restarts,
                    "time_limit_s": time_limit_s, "families": {}}
    for family in families:
        mine = [r for r in records if r["family"] == family]
        summary = summarise(mine)
        report["families"][family] = {"summary": summary, "worlds": mine,
                                      "targets": corpus_targets(family, mine, summary)}
    return json_safe(report)


def _triple(spread: dict, digits: int = 0, suffix: str = "") -> str:
    if spread["median"] is None:
        return "-"
    return " / ".join(f"{spread[k]:.{digits}f}{suffix}" for k in ("median", "p90", "max"))


def _blas(report: dict) -> str:
    """How many BLAS threads the worker processes had, if the report says."""
    threads = report.get("blas_threads")
    return f" with {BLAS_THREADS}={threads}" if threads is not None else ""


def format_corpus(report: dict) -> str:
    """The per-family tables of a corpus report."""
    first, last = report["seeds"]
    limit = report.get("time_limit_s")
    restarts = "restarts: route, straight" if report.get("restarts", True) else "no restarts"
    lines = [f"Generated-world corpus, seeds {first}-{last}, worlds planned in "
             f"{report['processes']} process{'es' if report['processes'] > 1 else ''}"
             f"{_blas(report)}; "
             "each world's wall time over the seed's cold plan timed just before it; "
             f"{restarts}; plans limited to "
             f"{'the worlds own 120 s' if limit is None else f'{limit:g} s'}"]
    for family, section in report["families"].items():
        s = section["summary"]
        n = s["worlds"]
        gap = s["tf_gap_to_best"]
        lines += [
            "",
            f"{family} ({n} worlds; seed scenario {s['seed_wall_s_median']:.2f} s cold, "
            f"{s['seed_iterations']} iterations)",
            "| measure | value |",
            "|---|---|",
            f"| planned / verified by replay | {s['planned']}/{n} / {s['verified']}/{n} |",
            f"| iterations median / p90 / max | {_triple(s['iterations'])} |",
            f"| wall x seed median / p90 / max | {_triple(s['wall_over_seed'], 1)} |",
            f"| tf over best of cold + restarts median / p90 / max | "
            f"{_triple({k: None if v is None else 100 * v for k, v in gap.items()}, 2, ' %')} "
            f"(cold is best on {s['cold_is_best']}/{n}) |",
            f"| arrival spread (replay, first entry into the goal) median / p90 / max | "
            f"{_triple(s['arrival_spread_s'], 1, ' s')} |",
            f"| nudged 1e-6 m: verified / same tf (0.1 %) / iterations within 30 % | "
            f"{s['nudged_verified']}/{n} / {s['nudged_same_answer']}/{n} / "
            f"{s['nudged_same_iterations']}/{n} |",
        ]
        for target in section["targets"]:
            verdict = {True: "PASS", False: "FAIL", None: "n/a"}[target["pass"]]
            value = target["value"]
            shown = "-" if value is None else f"{value:.3g}"
            lines.append(f"  {verdict}  {target['name']}: {shown} "
                         f"{target['comparison']} {target['limit']:g}")
        lines.append("  world  vehicles  obstacles  goal [m]  it  x seed  tf [s]  nudged it"
                     "  guess")
        for r in section["worlds"]:
            cold = r["cold"]
            tf = "-" if cold["final_time"] is None else f"{cold['final_time']:.2f}"
            lines.append(
                f"  {r['seed']:5d}  {r['vehicles']:8d}  {r['obstacles']:9d}  "
                f"{r['goal_distance_m']:8.1f}  {cold['iterations']:3d}  "
                f"{r['wall_over_seed']:6.1f}  {tf:>7}  {r['nudged']['iterations']:9d}  "
                f"{cold['initial_guess'] or cold['status']}"
                f"{'' if cold['verified'] else ' (NOT verified)'}"
                f"{'' if r['layout'] == 'scattered' else ' ' + r['layout']}")
    return "\n".join(lines)
