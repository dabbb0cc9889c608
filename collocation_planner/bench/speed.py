"""Speed benchmark: ``python -m collocation_planner bench``.

Everything is measured in one run and compared as ratios, because the machine is shared and
absolute times are noisy. For every N the benchmark times, on the seed scenario:

* the **cold plan**: a new :class:`~.planner.Planner` and one ``plan()`` (building the NLP and
  solving it, with the planner's own guesses and verification), as wall time around the call
  and as the planner's ``build_time_s`` / ``solve_time_s``;
* the **warm replan**: the same planner, every start pose moved 0.5 m along its heading,
  ``plan(moved, warm_start=cold)``; the planner must reuse its built NLP (build time 0);
* two **baselines** on the same transcription (:mod:`.baselines`): the textbook CasADi
  ``Opti`` formulation and SciPy SLSQP with exact derivatives, both from the straight-line
  guess and capped in wall time. Once a baseline hits its cap it is skipped at larger N.

The planner's cold/warm pair is measured ``repeats`` times (3 from the command line) and the
median run reported; the baselines run once. Ipopt's ``max_wall_time`` caps the Opti
baseline's iterations, not its solver set-up inside ``opti.solve``, so a capped Opti run can
take longer than the cap.

The cold plans run without the on-disk NLP cache (:mod:`.nlp_cache`), so that they build;
``--cache-bench`` adds the first plans of fresh processes with and without it
(:mod:`.cache`).

It also plans the four-vehicle, twelve-obstacle scenario at N = 65 and compares its cold time
with the seed's, the two timed in turn at the end of the run (:func:`time_cold_interleaved`).
The planner is only called through its public API, so the benchmark measures whatever the
core currently does. The scenarios' ``max_solve_time`` is raised to the baseline
cap so that a slow plan is measured, not cut off.

Output: a table on stdout (progress on stderr), each target marked PASS or FAIL, and, with
``--output``, a JSON document with every raw number and the machine it ran on.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from collocation_planner.bench.baselines import DEFAULT_CAP_S, slsqp_plan, textbook_opti_plan
from collocation_planner.bench.cache import cache_targets, format_cache, run_cache_bench
from collocation_planner.bench.far import far_targets, format_far, run_far
from collocation_planner.bench.fleet import fleet_targets, format_fleet, run_fleet
from collocation_planner.bench.machine import machine_facts, warm_up_solver
from collocation_planner.bench.scenarios import (
    fleet_family_paths,
    fleet_scenario_path,
    seed_scenario_path,
    with_time_limit,
)
from collocation_planner.problem.scenario import Pose, Scenario, load_scenario
from collocation_planner.simulation.result import PlanResult, Progress, json_safe
from collocation_planner.solve.planner import Planner
from collocation_planner.transcriptions.nlp_cache import NlpCache

__all__ = [
    "DEFAULT_NODES",
    "main",
    "moved_starts",
    "print_report",
    "run_benchmark",
    "time_cold_and_warm",
    "time_cold_interleaved",
]

DEFAULT_NODES = (37, 65, 129, 257)

#: How far every start moves along its heading for the warm replan [m].
WARM_SHIFT_M = 0.5

#: N of the four-vehicle comparison and of the textbook-Opti target.
REFERENCE_NODES = 65

#: Baseline cap in ``--quick`` mode [s].
QUICK_CAP_S = 20.0

#: The speed targets: the planner against the textbook Opti baseline, its growth from N = 65
#: to 257, a warm replan against a cold plan, four vehicles against one seed plan.
OPTI_SPEEDUP_MIN = 20.0
SCALING_MAX = 5.0
WARM_RATIO_MAX = 0.2
FLEET_RATIO_MAX = 4.0

SCHEMA = "collocation_planner.bench.speed/1"

# ---------------------------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------------------------


def moved_starts(scenario: Scenario, distance: float = WARM_SHIFT_M) -> Scenario:
    """``scenario`` with every start pose moved ``distance`` [m] along its heading."""
    return scenario.with_starts(
        Pose(p.x + distance * math.cos(p.yaw), p.y + distance * math.sin(p.yaw), p.yaw)
        for p in scenario.starts
    )


def _plan_record(result: PlanResult, wall_s: float, solves: list[str]) -> dict:
    return {
        "total_s": wall_s,
        "build_s": result.build_time_s,
        "solve_s": result.solve_time_s,
        "iterations": result.iterations,
        "final_time": json_safe(result.final_time),
        "success": result.success,
        "status": result.status,
        "initial_guess": result.initial_guess,
        # Candidates the planner solved, in order (a label repeats for verification rounds
        # only when another candidate ran in between).
        "candidates": solves,
    }


def _timed_plan(
    planner: Planner, scenario: Scenario, warm_start: PlanResult | None = None
) -> tuple[PlanResult, dict]:
    solves: list[str] = []

    def progress(p: Progress) -> None:
        if p.is_iteration and (not solves or solves[-1] != p.candidate):
            solves.append(p.candidate)

    started = time.perf_counter()
    result = planner.plan(scenario, warm_start=warm_start, progress=progress)
    wall = time.perf_counter() - started
    return result, _plan_record(result, wall, solves)


def time_cold_and_warm(
    scenario: Scenario, warm: bool = True, repeats: int = 1
) -> tuple[dict, dict | None]:
    """(cold, warm) records: a new Planner plans ``scenario``, then replans it warm with the
    starts moved (:func:`moved_starts`).

    With ``repeats`` > 1 the pair is measured that many times (a new Planner each time) and
    each record is the run with the median total time, with every run's total time in
    ``total_s_samples``: single sub-second runs on a shared machine are noisy.
    """
    colds: list[dict] = []
    warms: list[dict] = []
    for _ in range(max(1, repeats)):
        planner = Planner(cache=NlpCache(None))  # cold means built, whatever is on disk
        cold_result, cold = _timed_plan(planner, scenario)
        colds.append(cold)
        if warm:
            warms.append(
                _timed_plan(planner, moved_starts(scenario), warm_start=cold_result)[1]
            )
    return _median_run(colds), _median_run(warms) if warm else None


def time_cold_interleaved(scenarios: Sequence[Scenario], repeats: int = 1) -> list[dict]:
    """Median cold records of ``scenarios``, measured in turn (a, b, a, b, ...).

    A ratio of two cold times is only as good as the conditions the two were measured under:
    timed back to back and interleaved, slow phases of a shared machine (or a process that
    has just run minutes of baselines) hit both sides alike.
    """
    runs: list[list[dict]] = [[] for _ in scenarios]
    for _ in range(max(1, repeats)):
        for records, scenario in zip(runs, scenarios):
            records.append(time_cold_and_warm(scenario, warm=False)[0])
    return [_median_run(records) for records in runs]


def _median_run(records: list[dict]) -> dict:
    ordered = sorted(records, key=lambda r: r["total_s"])
    chosen = dict(ordered[(len(ordered) - 1) // 2])
    chosen["total_s_samples"] = [r["total_s"] for r in records]
    return chosen


# ---------------------------------------------------------------------------------------------
# Ratios and targets
# ---------------------------------------------------------------------------------------------


def _ratio(numerator: dict | None, denominator: dict | None) -> float | None:
    if not numerator or not denominator or "total_s" not in numerator:
        return None
    if not denominator.get("total_s"):
        return None
    return numerator["total_s"] / denominator["total_s"]


def _row(rows: list[dict], nodes: int) -> dict | None:
    return next((r for r in rows if r["nodes"] == nodes), None)


def _target(
    name: str, description: str, value: float | None, limit: float, at_least: bool,
    ok: bool = True, note: str = "",
) -> dict:
    if value is None:
        verdict = None
    else:
        verdict = bool((value >= limit) if at_least else (value <= limit)) and ok
    return {
        "name": name,
        "description": description,
        "value": value,
        "limit": limit,
        "comparison": ">=" if at_least else "<=",
        "pass": verdict,
        "note": note,
    }


def _targets(rows: list[dict], fleet: dict | None) -> list[dict]:
    targets = []
    reference = _row(rows, REFERENCE_NODES)
    value, note, ok = None, "needs N = 65 with baselines", True
    if reference and reference.get("opti") and "total_s" in reference["opti"]:
        value = reference["ratios"]["opti_over_cold"]
        ok = reference["cold"]["success"]
        note = "" if ok else "the cold plan failed"
        if reference["opti"]["capped"]:
            note = "Opti capped: the ratio is a lower bound"
    targets.append(
        _target(
            "opti_over_cold_65", "cold plan at N = 65 vs textbook Opti (total time ratio)",
            value, OPTI_SPEEDUP_MIN, at_least=True, ok=ok, note=note,
        )
    )
    small, large = _row(rows, REFERENCE_NODES), _row(rows, 257)
    value, ok, note = None, True, "needs N = 65 and N = 257"
    if small and large:
        value = _ratio(large["cold"], small["cold"])
        ok = small["cold"]["success"] and large["cold"]["success"]
        note = "" if ok else "a cold plan failed"
    targets.append(
        _target(
            "cold_257_over_65", "cold time growth t(257) / t(65)", value, SCALING_MAX,
            at_least=False, ok=ok, note=note,
        )
    )
    warm_rows = [r for r in rows if r.get("warm")]
    value, ok, note = None, True, "no warm replans"
    if warm_rows:
        worst = max(warm_rows, key=lambda r: r["ratios"]["warm_over_cold"])
        value = worst["ratios"]["warm_over_cold"]
        ok = all(r["warm"]["success"] and r["cold"]["success"] for r in warm_rows)
        note = f"worst at N = {worst['nodes']}" + ("" if ok else "; a plan failed")
    targets.append(
        _target(
            "warm_over_cold", "warm replan / cold plan, worst N", value, WARM_RATIO_MAX,
            at_least=False, ok=ok, note=note,
        )
    )
    if warm_rows:
        rebuilt = [r["nodes"] for r in warm_rows if r["warm"]["build_s"] > 0.0]
        targets.append(
            {
                "name": "warm_reuses_nlp",
                "description": "the warm replan reuses the built NLP (build time 0)",
                "value": max(r["warm"]["build_s"] for r in warm_rows),
                "limit": 0.0,
                "comparison": "<=",
                "pass": not rebuilt,
                "note": f"rebuilt at N = {rebuilt}" if rebuilt else "",
            }
        )
    value, ok, note = None, True, "fleet comparison not run"
    if fleet:
        value = fleet["ratio"]
        ok = fleet["seed"]["success"] and fleet["four"]["success"]
        note = f"at N = {fleet['nodes']}" + ("" if ok else "; a plan failed")
    targets.append(
        _target(
            "four_over_seed", "4 vehicles / 12 obstacles vs the seed, cold time ratio", value,
            FLEET_RATIO_MAX, at_least=False, ok=ok, note=note,
        )
    )
    return targets


# ---------------------------------------------------------------------------------------------
# The benchmark
# ---------------------------------------------------------------------------------------------


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _seed_rows(
    seed: Scenario, nodes: Sequence[int], repeats: int, baselines: bool,
    baseline_cap_s: float, say: Callable[[str], None],
) -> list[dict]:
    """One row per N of the seed scenario: the planner cold and warm, and the baselines
    (each skipped at every N above the first at which it hit ``baseline_cap_s``)."""
    rows: list[dict] = []
    capped_at: dict[str, int] = {}
    for n in sorted(set(int(n) for n in nodes)):
        scenario = seed.replace(nodes=n)
        cold, warm = time_cold_and_warm(scenario, repeats=repeats)
        say(
            f"N={n:4d} cold {cold['total_s']:8.2f} s ({cold['iterations']} it, "
            f"{cold['status']}), warm {warm['total_s']:.2f} s ({warm['iterations']} it)"
        )
        row: dict = {"nodes": n, "cold": cold, "warm": warm, "opti": None, "slsqp": None}
        if baselines:
            row.update(_baseline_records(scenario, baseline_cap_s, capped_at, say))
        row["ratios"] = {
            "opti_over_cold": _ratio(row["opti"], cold),
            "slsqp_over_cold": _ratio(row["slsqp"], cold),
            "warm_over_cold": _ratio(warm, cold),
        }
        rows.append(row)
    return rows


def _baseline_records(
    scenario: Scenario, baseline_cap_s: float, capped_at: dict[str, int],
    say: Callable[[str], None],
) -> dict[str, dict]:
    """The Opti and SLSQP records of one N; ``capped_at`` (updated) holds the N at which
    each baseline first hit its cap."""
    n = scenario.nodes
    records: dict[str, dict] = {}
    for name, method in (("opti", textbook_opti_plan), ("slsqp", slsqp_plan)):
        if name in capped_at:
            records[name] = {"skipped": f"capped at N = {capped_at[name]}"}
            say(f"N={n:4d} {name} skipped (capped at N = {capped_at[name]})")
            continue
        record = method(scenario, baseline_cap_s)
        records[name] = record
        if record["capped"]:
            capped_at[name] = n
        say(
            f"N={n:4d} {name} {record['total_s']:8.2f} s ({record['iterations']} it, "
            f"{record['status']})"
        )
    return records


def _fleet_comparison(
    seed: Scenario, fleet_file: Path, fleet_nodes: int, repeats: int, baseline_cap_s: float,
    say: Callable[[str], None],
) -> dict:
    """The four-vehicle scenario against the seed at ``fleet_nodes``, interleaved."""
    four = with_time_limit(load_scenario(fleet_file), baseline_cap_s)
    seed_cold, four_cold = time_cold_interleaved(
        [seed.replace(nodes=fleet_nodes), four.replace(nodes=fleet_nodes)], repeats
    )
    say(
        f"N={fleet_nodes:4d} four vehicles {four_cold['total_s']:8.2f} s "
        f"({four_cold['iterations']} it, {four_cold['status']})"
    )
    return {
        "nodes": fleet_nodes,
        "scenario": str(fleet_file),
        "vehicles": four.vehicle_count,
        "obstacles": len(four.obstacles),
        "seed": seed_cold,
        "four": four_cold,
        "ratio": _ratio(four_cold, seed_cold),
    }


def _scaling(rows: list[dict]) -> float | None:
    """Cold time at N = 257 over N = 65, where both ran."""
    small, large = _row(rows, REFERENCE_NODES), _row(rows, 257)
    return _ratio(large["cold"], small["cold"]) if small and large else None


def _all_targets(
    rows: list[dict], fleet_report: dict | None, fleet_family: dict | None,
    cache_report: dict | None, far_report: dict | None,
) -> list[dict]:
    """Every section's targets, the seed's and the four-vehicle comparison's first."""
    return (
        _targets(rows, fleet_report)
        + (fleet_targets(fleet_family, _target) if fleet_family else [])
        + (cache_targets(cache_report, _target) if cache_report else [])
        + (far_targets(far_report, _target) if far_report else [])
    )


def run_benchmark(
    nodes: Sequence[int] = DEFAULT_NODES,
    output: Path | None = None,
    baselines: bool = True,
    baseline_cap_s: float = DEFAULT_CAP_S,
    *,
    fleet: bool = True,
    fleet_nodes: int = REFERENCE_NODES,
    seed_path: Path | None = None,
    fleet_path: Path | None = None,
    repeats: int = 1,
    fleets: bool = False,
    cache_bench: bool = False,
    far: bool = False,
    log: Callable[[str], None] | None = _stderr,
) -> dict:
    """Run the benchmark and return its report (the JSON document).

    Args:
        nodes: the N to time on the seed scenario.
        output: where to write the JSON report (parent folders are created); None: nowhere.
        baselines: also time the textbook Opti and SLSQP baselines at every N.
        baseline_cap_s: wall-clock cap of every baseline solve [s]; also the planner's
            ``max_solve_time`` floor.
        fleet: also compare the four-vehicle scenario with the seed at ``fleet_nodes``.
        fleet_nodes: N of that comparison.
        seed_path, fleet_path: scenario files; default the ones in ``config/``.
        repeats: planner measurements per N (median reported, see
            :func:`time_cold_and_warm`); the baselines run once.
        fleets: also run the fleet section (:mod:`.fleet`).
        cache_bench: also time fresh processes' first plans, cold and with a warm NLP
            cache, at N = 65 and 257 (:mod:`.cache`).
        far: also plan the far goals (:mod:`.far`).
        log: progress sink (one line per run); None for silence.
    """
    say = log or (lambda _message: None)
    seed_file = Path(seed_path) if seed_path else seed_scenario_path()
    fleet_file = Path(fleet_path) if fleet_path else fleet_scenario_path()
    seed = with_time_limit(load_scenario(seed_file), baseline_cap_s)
    machine = machine_facts()
    warm_up_solver()
    started = time.perf_counter()

    rows = _seed_rows(seed, nodes, repeats, baselines, baseline_cap_s, say)

    fleet_report = None
    if fleet:
        fleet_report = _fleet_comparison(
            seed, fleet_file, fleet_nodes, repeats, baseline_cap_s, say
        )

    fleet_family = None
    if fleets:
        eight_path, sixteen_path = fleet_family_paths()
        fleet_family = run_fleet(
            seed.replace(nodes=REFERENCE_NODES), sixteen_path, eight_path,
            time_cold_interleaved, time_cold_and_warm,
            lambda s: with_time_limit(s, baseline_cap_s), repeats, say,
        )

    cache_report = None
    if cache_bench:
        cache_report = run_cache_bench(
            seed_file, repeats=repeats, limit_s=baseline_cap_s, log=say
        )
    far_report = None
    if far:
        far_report = run_far(with_time_limit(seed.replace(nodes=REFERENCE_NODES),
                                              baseline_cap_s),
                             time_cold_interleaved, repeats, say)

    machine["load_average_end"] = list(os.getloadavg())
    report = {
        "schema": SCHEMA,
        "machine": machine,
        "settings": {
            "nodes": [r["nodes"] for r in rows],
            "baselines": baselines,
            "baseline_cap_s": baseline_cap_s,
            "fleet_nodes": fleet_nodes if fleet else None,
            "seed_scenario": str(seed_file),
            "fleet_scenario": str(fleet_file) if fleet else None,
            "warm_shift_m": WARM_SHIFT_M,
            "repeats": repeats,
        },
        "rows": rows,
        "fleet": fleet_report,
        "fleets": fleet_family,
        "cache": cache_report,
        "far": far_report,
        "scaling": {"cold_257_over_65": _scaling(rows)},
        "targets": _all_targets(rows, fleet_report, fleet_family, cache_report, far_report),
        "elapsed_s": time.perf_counter() - started,
    }
    if output is not None:
        output = Path(output)
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(json.dumps(json_safe(report), indent=2) + "\n", encoding="utf-8")
    return report


# ---------------------------------------------------------------------------------------------
# Printing
# ---------------------------------------------------------------------------------------------


def _seconds(record: dict | None) -> str:
    if not record:
        return "-"
    if "skipped" in record:
        return "skip"
    text = f"{record['total_s']:.2f}"
    return (">" + text) if record.get("capped") else text


def _times(value: float | None, capped: bool = False) -> str:
    if value is None:
        return "-"
    digits = 2 if value < 10 else 1
    return (">" if capped else "") + f"{value:.{digits}f}x"


def _tf(record: dict | None) -> str:
    if not record or record.get("final_time") is None:
        return "-"
    mark = "" if record.get("success") else "*"
    return f"{record['final_time']:.2f}{mark}"


def _iterations(record: dict | None) -> str:
    if not record or "iterations" not in record:
        return "-"
    return str(record["iterations"])


def _table(header: Sequence[str], rows: list[Sequence[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    lines = ["  ".join(h.rjust(w) for h, w in zip(header, widths))]
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return "\n".join(lines)


def format_report(report: dict) -> str:
    """The human-readable tables and the target verdicts."""
    m = report["machine"]
    out = [
        f"collocation_planner speed benchmark ({m['date']}, {m['cpus_usable']} CPUs, "
        f"casadi {m['casadi']}, load {m['load_average_start'][0]:.2f} -> "
        f"{m['load_average_end'][0]:.2f})",
        "",
        "Seed scenario, times [s] (cold = new Planner: build + solve; warm = starts moved "
        f"{report['settings']['warm_shift_m']} m, warm-started; > = capped)",
    ]
    time_rows, tf_rows = [], []
    for r in report["rows"]:
        cold, warm, opti, slsqp, ratios = r["cold"], r["warm"], r["opti"], r["slsqp"], r["ratios"]
        time_rows.append(
            [
                str(r["nodes"]),
                f"{cold['total_s']:.2f}",
                f"{cold['build_s']:.2f}",
                f"{cold['solve_s']:.2f}",
                _seconds(warm),
                _times(ratios["warm_over_cold"]),
                _seconds(opti),
                _times(ratios["opti_over_cold"], bool(opti and opti.get("capped"))),
                _seconds(slsqp),
                _times(ratios["slsqp_over_cold"], bool(slsqp and slsqp.get("capped"))),
            ]
        )
        tf_rows.append(
            [
                str(r["nodes"]),
                _tf(cold), _iterations(cold), "+".join(cold.get("candidates", [])) or "-",
                _tf(warm), _iterations(warm),
                _tf(opti), _iterations(opti),
                _tf(slsqp), _iterations(slsqp),
            ]
        )
    out.append(
        _table(
            ["N", "cold", "build", "solve", "warm", "warm/cold", "opti", "opti/cold", "slsqp",
             "slsqp/cold"],
            time_rows,
        )
    )
    out += ["", "Final time tf [s] (* = not converged / not verified) and iterations"]
    out.append(
        _table(
            ["N", "tf cold", "it", "candidates", "tf warm", "it", "tf opti", "it", "tf slsqp",
             "it"],
            tf_rows,
        )
    )
    fleet = report.get("fleet")
    if fleet:
        out += [
            "",
            f"Four vehicles / {fleet['obstacles']} obstacles at N = {fleet['nodes']}: "
            f"{fleet['four']['total_s']:.2f} s ({fleet['four']['iterations']} it, tf "
            f"{_tf(fleet['four'])}) vs seed {fleet['seed']['total_s']:.2f} s "
            f"({fleet['seed']['iterations']} it): {_times(fleet['ratio'])}",
        ]
    if report.get("fleets"):
        out += format_fleet(report["fleets"])
    if report.get("cache"):
        out += format_cache(report["cache"])
    if report.get("far"):
        out += format_far(report["far"])
    out += ["", "Targets"]
    for t in report["targets"]:
        verdict = {True: "PASS", False: "FAIL", None: "n/a "}[t["pass"]]
        value = "-" if t["value"] is None else f"{t['value']:.3g}"
        note = f"  ({t['note']})" if t["note"] else ""
        out.append(
            f"  {verdict}  {t['description']}: {value} (target {t['comparison']} "
            f"{t['limit']:g}){note}"
        )
    return "\n".join(out)


def print_report(report: dict) -> None:
    print(format_report(report), flush=True)


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------


def _node_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"not a comma-separated list of integers: {text!r}"
        ) from None
    if not values or any(v < 3 for v in values):
        raise argparse.ArgumentTypeError(f"every N must be an integer >= 3: {text!r}")
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="collocation_planner bench",
        description="Time cold plans, warm replans and two baselines on the seed scenario.",
    )
    parser.add_argument("--output", type=Path, help="write the JSON report here")
    parser.add_argument(
        "--nodes", type=_node_list, default=list(DEFAULT_NODES),
        help="comma-separated N (default: 37,65,129,257)",
    )
    parser.add_argument(
        "--no-baselines", action="store_true", help="skip the textbook Opti and SLSQP runs"
    )
    parser.add_argument(
        "--quick", action="store_true",
        help=f"smoke run: baselines capped at {QUICK_CAP_S:g} s, four-vehicle comparison at "
        "the smallest N",
    )
    parser.add_argument(
        "--baseline-cap", type=float, default=None, metavar="SECONDS",
        help=f"wall-clock cap of each baseline solve (default {DEFAULT_CAP_S:g} s)",
    )
    parser.add_argument(
        "--repeats", type=int, default=None, metavar="K",
        help="planner measurements per N, median reported (default 3; 1 with --quick)",
    )
    parser.add_argument(
        "--no-fleet", action="store_true", help="skip the four-vehicle comparison"
    )
    parser.add_argument(
        "--fleet", action="store_true",
        help="also time the fleet family (2-16 vehicles, warm replan, memory)",
    )
    parser.add_argument(
        "--cache-bench", action="store_true",
        help="also time fresh processes' first plans, cold and with a warm NLP cache "
        "(N = 65, 257)",
    )
    parser.add_argument(
        "--far", action="store_true",
        help="also plan the far goals (250 m - 1 km), iterations vs the seed",
    )
    parser.add_argument(
        "--corpus", metavar="FAMILY[,FAMILY]",
        help="instead: plan generated worlds of these families (cluttered, fleet, far, moving, "
        "mixed) against the seed, with restarts and a 1e-6 m perturbation probe",
    )
    parser.add_argument("--seed", type=int, default=1000,
                        help="--corpus: first world seed (default 1000, held out)")
    parser.add_argument("--count", type=int, default=8,
                        help="--corpus: worlds per family (default 8)")
    parser.add_argument("--jobs", type=int, default=1, choices=(1, 2),
                        help="--corpus: worker processes (default 1)")
    parser.add_argument("--time-limit", type=float, default=None, metavar="SECONDS",
                        help="--corpus: max_solve_time of every plan (default: the world's)")
    parser.add_argument("--no-restarts", action="store_true",
                        help="--corpus: skip the restarts from the route and straight guesses")
    parser.add_argument(
        "--seed-scenario", type=Path, default=None, metavar="YAML",
        help="scenario timed at every N (default config/seed_scenario.yaml)",
    )
    parser.add_argument(
        "--fleet-scenario", type=Path, default=None, metavar="YAML",
        help="scenario compared with it (default config/four_vehicle_scenario.yaml)",
    )
    return parser


def _corpus_main(args: argparse.Namespace) -> int:
    """``bench --corpus``: the generated-world benchmark alone (:mod:`.corpus`)."""
    from collocation_planner.bench.corpus import format_corpus, run_corpus
    from collocation_planner.bench.worlds import FAMILIES

    families = [f.strip() for f in args.corpus.split(",") if f.strip()]
    unknown = [f for f in families if f not in FAMILIES]
    if not families or unknown or args.count < 1:
        print(f"bench: --corpus takes families from {', '.join(FAMILIES)} (got "
              f"{args.corpus!r}) and --count >= 1 (got {args.count})", file=sys.stderr)
        return 2
    report = run_corpus(families, args.seed, args.count, args.jobs, not args.no_restarts,
                        args.time_limit)
    report["command"] = "python -m collocation_planner bench " + " ".join(sys.argv[2:])
    print(format_corpus(report))
    if args.output is not None:
        args.output.parent.mkdir(parents=True, exist_ok=True)
        args.output.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.output}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m collocation_planner bench [options]``; returns the exit status (0 when the
    benchmark ran, whatever the targets say: they are printed)."""
    args = build_parser().parse_args(argv)
    if args.corpus is not None:
        return _corpus_main(args)
    cap = args.baseline_cap
    if cap is None:
        cap = QUICK_CAP_S if args.quick else DEFAULT_CAP_S
    if cap <= 0:
        print("bench: --baseline-cap must be > 0", file=sys.stderr)
        return 2
    fleet_nodes = min(args.nodes) if args.quick else REFERENCE_NODES
    repeats = args.repeats if args.repeats is not None else (1 if args.quick else 3)
    if repeats < 1:
        print("bench: --repeats must be >= 1", file=sys.stderr)
        return 2
    report = run_benchmark(
        nodes=args.nodes,
        output=args.output,
        baselines=not args.no_baselines,
        baseline_cap_s=cap,
        fleet=not args.no_fleet,
        fleet_nodes=fleet_nodes,
        seed_path=args.seed_scenario,
        fleet_path=args.fleet_scenario,
        repeats=repeats,
        fleets=args.fleet,
        cache_bench=args.cache_bench,
        far=args.far,
    )
    print_report(report)
    if args.output is not None:
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
