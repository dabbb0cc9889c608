"""Far-goal section of the benchmark (issue #8 item 1): ``bench --far``.

The seed scenario with its goal moved a few hundred metres to 1 km away, in the seed's
obstacle field and on open ground (no obstacles, or one far off at (100, 100), r = 1 m),
each planned cold by a new Planner in turn with the seed itself, so that the iteration
ratios see the same run. The target: every far goal plans, verified, within
:data:`FAR_ITERATIONS_OVER_SEED_MAX` times the seed's iterations.
"""

from __future__ import annotations

from collections.abc import Callable

from collocation_planner.problem.scenario import Circle, Scenario

__all__ = ["FAR_CASES", "FAR_ITERATIONS_OVER_SEED_MAX", "far_scenario", "far_targets",
           "format_far", "run_far"]

#: Target of issue #8 item 1.
FAR_ITERATIONS_OVER_SEED_MAX = 3.0

#: The far obstacle of the open-ground cases (x, y, radius) [m].
FAR_OBSTACLE = Circle(100.0, 100.0, 1.0)

#: name -> (goal x, goal y [m], ground: "seed" field, "open" or "open + far obstacle").
FAR_CASES = {
    "seed (250, 15)": (250.0, 15.0, "seed"),
    "seed (300, 15)": (300.0, 15.0, "seed"),
    "seed (0, 300)": (0.0, 300.0, "seed"),
    "seed (212, 212)": (212.0, 212.0, "seed"),
    "seed (1000, 15)": (1000.0, 15.0, "seed"),
    "open (-300, 0)": (-300.0, 0.0, "open"),
    "open (-300, 0) + far obstacle": (-300.0, 0.0, "far"),
    "open (-1000, 0)": (-1000.0, 0.0, "open"),
    "open (-1000, 0) + far obstacle": (-1000.0, 0.0, "far"),
}


def far_scenario(seed: Scenario, name: str) -> Scenario:
    """Case ``name`` of :data:`FAR_CASES` made from ``seed``."""
    x, y, ground = FAR_CASES[name]
    obstacles = {"seed": seed.obstacles, "open": (), "far": (FAR_OBSTACLE,)}[ground]
    return seed.replace(goal=Circle(x, y, seed.goal.radius), obstacles=obstacles)


def run_far(
    seed: Scenario,
    time_cold_interleaved: Callable[[list[Scenario], int], list[dict]],
    repeats: int,
    say: Callable[[str], None],
) -> dict:
    """The far-goal report (the JSON section); the timing helper comes from :mod:`.bench`."""
    names = list(FAR_CASES)
    records = time_cold_interleaved([seed, *(far_scenario(seed, n) for n in names)], repeats)
    seed_record, cases = records[0], dict(zip(names, records[1:]))
    for name, record in cases.items():
        say(f"far: {name} {record['total_s']:.2f} s ({record['iterations']} it, "
            f"{record['status']})")
    seed_iterations = max(seed_record["iterations"], 1)
    return {
        "nodes": seed.nodes,
        "seed": seed_record,
        "cases": cases,
        "iterations_over_seed": {
            name: record["iterations"] / seed_iterations for name, record in cases.items()
        },
    }


def far_targets(far: dict, target: Callable[..., dict]) -> list[dict]:
    """The issue-#8 far-goal target; ``target`` is :func:`.bench._target`."""
    failed = [name for name, record in far["cases"].items() if not record["success"]]
    return [
        target("far_iterations_over_seed",
               "far goals 250 m - 1 km, worst Ipopt iterations / the seed's (all verified)",
               max(far["iterations_over_seed"].values()), FAR_ITERATIONS_OVER_SEED_MAX,
               at_least=False, ok=not failed,
               note=f"no verified plan: {', '.join(failed)}" if failed else ""),
    ]


def format_far(far: dict) -> list[str]:
    """The far-goal table: status, iterations and their ratio to the seed's, time, tf."""
    seed = far["seed"]
    lines = ["", f"Far goals (N = {far['nodes']}; seed {seed['iterations']} it, "
             f"{seed['total_s']:.2f} s, tf {seed['final_time']:.2f} s):",
             f"  {'case':32s} {'status':28s} {'it':>5s} {'x seed':>6s} {'time [s]':>8s} "
             f"{'tf [s]':>8s}"]
    for name, record in far["cases"].items():
        tf = record["final_time"]
        lines.append(
            f"  {name:32s} {record['status'] + ('' if record['success'] else ' *'):28s} "
            f"{record['iterations']:5d} {far['iterations_over_seed'][name]:6.1f} "
            f"{record['total_s']:8.2f} {'-' if tf is None else f'{tf:.1f}':>8s}"
        )
    lines.append("  (* no verified plan)")
    return lines
