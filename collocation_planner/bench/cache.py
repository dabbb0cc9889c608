"""NLP-cache section of the benchmark (issue #11, "the first plan of a process"):
``python -m collocation_planner bench --cache-bench``.

For every N it times the first plan of a fresh process (a subprocess each, so that nothing
built or imported before counts) two ways, side by side:

* **before**: no cache and the solver built as before issue #11's change (CasADi's
  ``nlp_grad`` function generated too): what every new process paid, the issue's "today's
  cold time", which its targets are relative to;
* **cold**: no cache, the solver built as now;
* **warm cache**: the cache folder filled (compiled) by an earlier process, so the
  derivatives load.

A first process fills a fresh temporary folder (not timed); then before, cold and warm
processes take turns ``repeats`` times and the medians are compared. The time is the wall time of
``Planner.plan`` inside the child (import and interpreter start-up are the same on both sides
and are left out). The child also reports the plan's iterations and tf, which must be equal:
the cached functions are the generated ones.

``python -m collocation_planner.bench.cache SCENARIO N FOLDER|off`` is the child: it prints
one JSON line.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["CACHE_TARGETS", "cache_targets", "format_cache", "probe", "run_cache_bench"]

#: Issue #11's targets: warm-cache first plan / the first plan before the issue, per N.
CACHE_TARGETS = {65: 0.5, 257: 0.4}

DEFAULT_NODES = (65, 257)

#: The solver options that build the solver as before issue #11 (the "before" column).
BEFORE_OPTIONS = {"calc_lam_p": True, "no_nlp_grad": False}


def probe(
    scenario_path: str | Path, nodes: int, folder: str | None, limit_s: float,
    before: bool = False,
) -> dict:
    """The first plan of this process: ``scenario_path`` at ``nodes``, with the cache in
    ``folder`` (None: none; ``before``: no cache, :data:`BEFORE_OPTIONS`); its record, after
    waiting for the cache's compiles."""
    from collocation_planner.bench.speed import _with_time_limit
    from collocation_planner.problem.scenario import load_scenario
    from collocation_planner.solve.planner import Planner
    from collocation_planner.transcriptions.nlp_cache import NlpCache

    scenario = _with_time_limit(load_scenario(scenario_path), limit_s).replace(nodes=nodes)
    cache = NlpCache(None if before else folder)
    planner = Planner(solver_options=BEFORE_OPTIONS if before else None, cache=cache)
    started = time.perf_counter()
    result = planner.plan(scenario)
    wall = time.perf_counter() - started
    cache.wait()
    return {
        "total_s": wall,
        "build_s": result.build_time_s,
        "solve_s": result.solve_time_s,
        "iterations": result.iterations,
        "final_time": result.final_time if math.isfinite(result.final_time) else None,
        "success": result.success,
        "status": result.status,
        "cache_hits": cache.hits,
        "cache_stores": cache.stores,
    }


def _child(scenario_path: Path, nodes: int, folder: str | None, limit_s: float) -> dict:
    """:func:`probe` in a new process (``folder``: a path, None or "before")."""
    command = [
        sys.executable, "-m", "collocation_planner.bench.cache", str(scenario_path),
        str(nodes), folder or "off", str(limit_s),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=30 * limit_s)
    if done.returncode != 0:
        raise RuntimeError(f"cache bench child failed ({done.returncode}):\n{done.stderr}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def _median(records: list[dict]) -> dict:
    ordered = sorted(records, key=lambda r: r["total_s"])
    chosen = dict(ordered[(len(ordered) - 1) // 2])
    chosen["total_s_samples"] = [r["total_s"] for r in records]
    return chosen


def run_cache_bench(
    scenario_path: Path,
    nodes: Sequence[int] = DEFAULT_NODES,
    repeats: int = 3,
    limit_s: float = 120.0,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Cold and warm-cache first plans of fresh processes, per N (see the module text)."""
    say = log or (lambda _message: None)
    rows = []
    for n in nodes:
        with tempfile.TemporaryDirectory(prefix="nlp-cache-bench-") as folder:
            fill = _child(scenario_path, n, folder, limit_s)
            befores, colds, warms = [], [], []
            for _ in range(max(1, repeats)):
                befores.append(_child(scenario_path, n, "before", limit_s))
                colds.append(_child(scenario_path, n, None, limit_s))
                warms.append(_child(scenario_path, n, folder, limit_s))
        before, cold, warm = _median(befores), _median(colds), _median(warms)
        same = all(
            (r["iterations"], r["final_time"]) == (cold["iterations"], cold["final_time"])
            for r in warms + befores
        )
        row = {
            "nodes": n, "fill": fill, "before": before, "cold": cold, "warm": warm,
            "ratio": warm["total_s"] / before["total_s"] if before["total_s"] else None,
            "warm_over_cold": warm["total_s"] / cold["total_s"] if cold["total_s"] else None,
            "same_plan": same,
            "all_hits": all(w["cache_hits"] > 0 and w["cache_stores"] == 0 for w in warms),
        }
        rows.append(row)
        say(
            f"N={n:4d} first plan of a process: before {before['total_s']:.2f} s, cold "
            f"{cold['total_s']:.2f} s (build {cold['build_s']:.2f}), warm cache "
            f"{warm['total_s']:.2f} s (build {warm['build_s']:.2f}): {row['ratio']:.2f}x "
            f"before, {row['warm_over_cold']:.2f}x cold"
        )
    return {"scenario": str(scenario_path), "repeats": repeats, "rows": rows}


def cache_targets(report: dict, target: Callable[..., dict]) -> list[dict]:
    """The PASS/FAIL lines of :data:`CACHE_TARGETS` (``target`` is the benchmark's)."""
    lines = []
    for row in report["rows"]:
        limit = CACHE_TARGETS.get(row["nodes"])
        if limit is None:
            continue
        ok = row["same_plan"] and row["all_hits"] and row["cold"]["success"]
        note = (f"{row['warm_over_cold']:.2f}x the cold plan as now" if ok
                else "the warm-cache plans differ from the cold one or missed")
        lines.append(
            target(
                f"cache_warm_over_before_{row['nodes']}",
                f"first plan of a process at N = {row['nodes']}, warm cache / before #11",
                row["ratio"], limit, at_least=False, ok=ok, note=note,
            )
        )
    return lines


def format_cache(report: dict) -> list[str]:
    """The section's table (times [s], medians of fresh processes)."""
    out = [
        "",
        f"First plan of a fresh process (NLP cache, issue #11), medians of "
        f"{report['repeats']}: before = as before #11, cold = no cache, warm = cache filled by "
        "an earlier process",
        "    N  before  build   cold  build   warm  build  warm/before  warm/cold   it  "
        "tf cold  same plan",
    ]
    for r in report["rows"]:
        before, cold, warm = r["before"], r["cold"], r["warm"]
        tf = "-" if cold["final_time"] is None else f"{cold['final_time']:.2f}"
        out.append(
            f"  {r['nodes']:3d}  {before['total_s']:6.2f}  {before['build_s']:5.2f}  "
            f"{cold['total_s']:5.2f}  {cold['build_s']:5.2f}  "
            f"{warm['total_s']:5.2f}  {warm['build_s']:5.2f}  {r['ratio']:10.2f}x  "
            f"{r['warm_over_cold']:8.2f}x  {cold['iterations']:3d}  {tf:>7}  "
            f"{'yes' if r['same_plan'] else 'NO'}"
        )
    return out


if __name__ == "__main__":
    path, count, where, limit = sys.argv[1:5]
    record = probe(path, int(count), None if where in ("off", "before") else where,
                   float(limit), before=where == "before")
    print(json.dumps(record))
