"""Fleet section of the benchmark (issue #11): ``python -m collocation_planner bench --fleet``.

On the fleet family (the column of ``config/fleet16_scenario.yaml``: its first V vehicles,
the seed's obstacles, the goal radius growing with V) it measures, in one run:

* the seed and the 8- and 16-vehicle cold plans, in turn (a new Planner each; medians of
  ``repeats``), so that their ratios see the same machine;
* t(V) and iterations for V = 2, 4, 8, 16 (V = 8 and 16 are the shipped files);
* the warm replan of the 8-vehicle fleet, every start moved 0.5 m along its heading;
* the peak resident memory of a :class:`~.solver_process.SolverProcess` child that plans the
  16-vehicle fleet.

Each issue-#11 target is a PASS/FAIL line like the others (:func:`fleet_targets`).
"""

from __future__ import annotations

import math
import resource
from collections.abc import Callable
from pathlib import Path

from collocation_planner.problem.scenario import Scenario, load_scenario
from collocation_planner.solve.solver_process import SolverProcess

__all__ = ["FAMILY", "fleet_family", "fleet_targets", "format_fleet", "run_fleet"]

#: Vehicles of the family and their goal radius [m] (issue #11's table; 8 and 16 as shipped).
FAMILY = {2: 2.5, 4: 3.5, 8: 5.0, 16: 7.0}

#: Targets of issue #11.
EIGHT_OVER_SEED_MAX = 10.0
EIGHT_ITERATIONS_MAX = 250
#: The baseline's tf (198.6026 s at ba6e847), which the issue rounds to 198.6.
EIGHT_TF_MAX = 198.61
SIXTEEN_OVER_SEED_MAX = 40.0
SIXTEEN_OVER_EIGHT_MAX = 4.0
WARM_OVER_COLD_MAX = 0.2


def fleet_family(sixteen: Scenario, vehicles: int) -> Scenario:
    """The first ``vehicles`` of the 16-vehicle fleet (x = 0 column first), with the
    family's goal radius."""
    goal = sixteen.goal
    return sixteen.replace(
        vehicle_names=sixteen.vehicle_names[:vehicles],
        starts=sixteen.starts[:vehicles],
        goal=type(goal)(goal.x, goal.y, FAMILY[vehicles]),
    )


def _peak_memory_mb(scenario: Scenario) -> tuple[float | None, bool]:
    """(peak resident memory [MB] of a SolverProcess child planning ``scenario``, success)."""
    solver = SolverProcess()
    try:
        result = solver.plan(scenario)
        peak = None
        pid = solver.pid
        if pid is not None:
            try:
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        peak = int(line.split()[1]) / 1024.0
            except OSError:
                peak = None
    finally:
        solver.close()
    if peak is None:  # the child is gone: the largest child this process has waited for
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    return peak, result.success


def run_fleet(
    seed: Scenario,
    sixteen_path: Path,
    eight_path: Path,
    time_cold_interleaved: Callable[[list[Scenario], int], list[dict]],
    time_cold_and_warm: Callable[..., tuple[dict, dict | None]],
    with_time_limit: Callable[[Scenario], Scenario],
    repeats: int,
    say: Callable[[str], None],
) -> dict:
    """The fleet report (the JSON section); the timing helpers come from :mod:`.bench`."""
    sixteen = with_time_limit(load_scenario(sixteen_path))
    eight = with_time_limit(load_scenario(eight_path))
    seed_cold, eight_cold, sixteen_cold = time_cold_interleaved([seed, eight, sixteen], repeats)
    say(f"fleet: seed {seed_cold['total_s']:.2f} s, 8 vehicles {eight_cold['total_s']:.2f} s "
        f"({eight_cold['iterations']} it), 16 vehicles {sixteen_cold['total_s']:.2f} s "
        f"({sixteen_cold['iterations']} it)")
    growth = {8: eight_cold, 16: sixteen_cold}
    for vehicles in (2, 4):
        growth[vehicles] = time_cold_interleaved(
            [with_time_limit(fleet_family(sixteen, vehicles))], repeats
        )[0]
        say(f"fleet: {vehicles} vehicles {growth[vehicles]['total_s']:.2f} s "
            f"({growth[vehicles]['iterations']} it)")
    cold, warm = time_cold_and_warm(eight, repeats=repeats)
    say(f"fleet: 8 vehicles warm {warm['total_s']:.2f} s ({warm['iterations']} it, "
        f"from {warm['initial_guess']})")
    memory_mb, memory_success = _peak_memory_mb(sixteen)
    say(f"fleet: 16-vehicle solver process peak memory {memory_mb:.0f} MB")
    return {
        "obstacles": len(seed.obstacles),
        "nodes": eight.nodes,
        "seed": seed_cold,
        "eight": eight_cold,
        "sixteen": sixteen_cold,
        "growth": {str(v): growth[v] for v in sorted(growth)},
        "warm": {"cold": cold, "warm": warm},
        "peak_memory_mb_16": memory_mb,
        "peak_memory_success": memory_success,
    }


def _over(a: dict, b: dict) -> float | None:
    return a["total_s"] / b["total_s"] if b.get("total_s") else None


def fleet_targets(fleet: dict, target: Callable[..., dict]) -> list[dict]:
    """The issue-#11 targets of a fleet report; ``target`` is :func:`.bench._target`."""
    seed, eight, sixteen = fleet["seed"], fleet["eight"], fleet["sixteen"]
    ok8 = bool(eight["success"] and seed["success"])
    tf8 = eight["final_time"] if eight["final_time"] is not None else math.inf
    warm, cold = fleet["warm"]["warm"], fleet["warm"]["cold"]
    warm_ok = bool(warm["success"] and warm["initial_guess"] == "warm")
    return [
        target("eight_over_seed", "8 vehicles vs the seed, cold time ratio", _over(eight, seed),
               EIGHT_OVER_SEED_MAX, at_least=False, ok=ok8),
        target("eight_iterations", "8 vehicles, Ipopt iterations in all", eight["iterations"],
               EIGHT_ITERATIONS_MAX, at_least=False, ok=ok8),
        target("eight_final_time", "8 vehicles, tf [s]", tf8, EIGHT_TF_MAX, at_least=False,
               ok=ok8),
        target("sixteen_over_seed", "16 vehicles vs the seed, cold time ratio (verified)",
               _over(sixteen, seed), SIXTEEN_OVER_SEED_MAX, at_least=False,
               ok=bool(sixteen["success"]),
               note="" if sixteen["success"] else "no verified plan"),
        target("sixteen_over_eight", "cold time growth t(16) / t(8)", _over(sixteen, eight),
               SIXTEEN_OVER_EIGHT_MAX, at_least=False),
        target("eight_warm_over_cold", "8 vehicles warm replan / cold plan, no cold fallback",
               _over(warm, cold), WARM_OVER_COLD_MAX, at_least=False, ok=warm_ok,
               note="" if warm_ok else f"plan came from {warm['initial_guess']!r}"),
    ]


def format_fleet(fleet: dict) -> list[str]:
    """The fleet table: t(V), iterations, tf, and the peak memory."""
    lines = ["", f"Fleet family ({fleet['obstacles']} obstacles, N = {fleet['nodes']}; seed "
             f"{fleet['seed']['total_s']:.2f} s):", "   V   cold [s]  x seed    it      tf"]
    for vehicles, record in fleet["growth"].items():
        tf = record["final_time"]
        lines.append(
            f"  {int(vehicles):2d}  {record['total_s']:9.2f}  {_over(record, fleet['seed']):6.1f}"
            f"  {record['iterations']:4d}  {tf if tf is None else round(tf, 2)}"
            f"{'' if record['success'] else ' (failed)'}"
        )
    warm = fleet["warm"]
    lines.append(
        f"  8 vehicles warm replan {warm['warm']['total_s']:.2f} s "
        f"({warm['warm']['iterations']} it, from {warm['warm']['initial_guess']}) vs cold "
        f"{warm['cold']['total_s']:.2f} s"
    )
    lines.append(f"  16 vehicles: SolverProcess peak memory {fleet['peak_memory_mb_16']:.0f} MB")
    return lines
