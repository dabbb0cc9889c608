"""Far goals beyond the benchmark (issue #8 item 1): status, iterations, time per goal.

The nine ``bench --far`` cases and twelve more far goals (the seed scenario with only the
goal moved, in its obstacle field or on open ground), each planned cold by a new Planner,
with a seed plan interleaved before each one so that time ratios see the same load. Prints
one line per goal with its per-solve breakdown (stage, candidate, iterations) and a summary.

    PYTHONPATH=$PWD .venv/bin/python scripts/far_goals.py [--nodes 65] [--only NAME ...]
        [--extra-only] [--goal X Y GROUND ...] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from collocation_planner.bench.far import FAR_CASES, FAR_OBSTACLE
from collocation_planner.problem.scenario import Circle, Scenario, load_scenario
from collocation_planner.solve.planner import Planner

#: name -> (goal x, goal y [m], ground): the goals measured beyond the benchmark.
EXTRA_CASES = {
    "seed (400, -200)": (400.0, -200.0, "seed"),
    "seed (700, 700)": (700.0, 700.0, "seed"),
    "seed (-700, 700)": (-700.0, 700.0, "seed"),
    "seed (500, 500)": (500.0, 500.0, "seed"),
    "seed (0, -600)": (0.0, -600.0, "seed"),
    "seed (700, -700)": (700.0, -700.0, "seed"),
    "seed (-500, -300)": (-500.0, -300.0, "seed"),
    "seed (500, 15)": (500.0, 15.0, "seed"),
    "seed (-250, 100)": (-250.0, 100.0, "seed"),
    "seed (150, 150)": (150.0, 150.0, "seed"),
    "open (600, 300)": (600.0, 300.0, "open"),
    "open (0, -500) + far obstacle": (0.0, -500.0, "far"),
}

SEED = Path(__file__).resolve().parent.parent / "config" / "seed_scenario.yaml"


def scenario_for(seed: Scenario, goal: tuple[float, float, str]) -> Scenario:
    """``seed`` with its goal at (x, y) [m] on ``ground``: "seed" (its obstacle field),
    "open" (none) or "far" (the far obstacle of ``bench --far``)."""
    x, y, ground = goal
    obstacles = {"seed": seed.obstacles, "open": (), "far": (FAR_OBSTACLE,)}[ground]
    return seed.replace(goal=Circle(x, y, seed.goal.radius), obstacles=obstacles)


def planned(scenario: Scenario) -> dict:
    """One cold plan by a new Planner: its record and per-solve breakdown (stage, candidate,
    Ipopt iterations of each solve, from the progress reports)."""
    solves: list[list] = []

    def progress(update) -> None:
        key = (update.stage, update.candidate)
        if not update.is_iteration:
            return
        if not solves or solves[-1][0] != key or update.iteration < solves[-1][1]:
            solves.append([key, update.iteration])
        solves[-1][1] = update.iteration

    started = time.perf_counter()
    result = Planner().plan(scenario, progress=progress)
    seconds = time.perf_counter() - started
    return {
        "status": result.status,
        "verified": bool(result.success),
        "iterations": result.iterations,
        "seconds": seconds,
        "final_time": result.final_time,
        "message": result.message if not result.success else "",
        "solves": [f"{stage[:6]}:{cand}:{it}" for (stage, cand), it in solves],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nodes", type=int, default=65)
    parser.add_argument("--only", nargs="*", help="case names (substrings) to run")
    parser.add_argument("--extra-only", action="store_true", help="skip the bench cases")
    parser.add_argument("--json", help="write the records here")
    parser.add_argument("--goal", nargs=3, action="append", metavar=("X", "Y", "GROUND"),
                        help="a further goal [m] on ground seed, open or far (repeatable); "
                             "with it only the goals given run")
    args = parser.parse_args()
    seed = load_scenario(SEED).replace(nodes=args.nodes)
    cases = {} if args.extra_only else dict(FAR_CASES)
    cases.update(EXTRA_CASES)
    if args.goal:
        cases = {f"{g} ({float(x):g}, {float(y):g})": (float(x), float(y), g)
                 for x, y, g in args.goal}
    if args.only:
        cases = {n: c for n, c in cases.items() if any(o in n for o in args.only)}
    records = {}
    for name, goal in cases.items():
        seed_record = planned(seed)
        record = planned(scenario_for(seed, goal))
        record["seed_iterations"] = seed_record["iterations"]
        record["over_seed_s"] = record["seconds"] / max(seed_record["seconds"], 1e-9)
        records[name] = record
        print(f"{name:32s} {record['status']:28s} {record['iterations']:5d} it "
              f"{'verified' if record['verified'] else 'NO PLAN ':8s} "
              f"{record['seconds']:6.1f} s ({record['over_seed_s']:5.0f}x seed "
              f"{seed_record['iterations']} it) tf {record['final_time']:.1f}  "
              f"{' '.join(record['solves'])}", flush=True)
        if record["message"]:
            print(f"    {record['message']}", flush=True)
    failed = [n for n, r in records.items() if not r["verified"]]
    over = [n for n, r in records.items() if r["iterations"] > 177]
    print(f"no plan: {failed or 'none'}; over 177 iterations: {over or 'none'}")
    if args.json:
        Path(args.json).write_text(json.dumps(records, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
