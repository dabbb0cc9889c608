"""Command line: ``python -m collocation_planner solve|study|bench|parameters|worlds ...``.

Exit codes of ``solve``: 0 a plan was made and passed its simulation checks, 1 the solver
failed (RESULT.json is still written, with the reason), 2 invalid input (the message names the
parameter and its value; nothing is written), checked before any solve: the scenario file
and the flags, ``--output`` and ``--plot`` included.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from collocation_planner.problem.scenario import Scenario, ScenarioError, load_scenario

EXIT_OK = 0
EXIT_PLAN_FAILED = 1
EXIT_INVALID_INPUT = 2


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m collocation_planner",
        description="Minimum-time collocation planning for several car-like vehicles.",
    )
    commands = parser.add_subparsers(dest="command", required=True)

    solve = commands.add_parser("solve", help="plan a scenario, check it by simulation")
    solve.add_argument("scenario", type=Path, help="ROS 2 parameters file (/**: section)")
    solve.add_argument("--output", type=Path, required=True, help="RESULT.json to write")
    solve.add_argument("--plot", type=Path, help="figure to write (PNG, PDF, SVG)")
    solve.add_argument("--nodes", type=int, help="collocation nodes N (overrides the file)")
    solve.add_argument("--method", help="hermite_simpson or radau (overrides the file)")
    solve.add_argument("--segments", type=int, help="Radau segments K (overrides the file)")
    solve.add_argument("--degree", type=int, help="Radau degree d (overrides the file)")
    cache = solve.add_mutually_exclusive_group()
    cache.add_argument(
        "--cache", type=Path, metavar="DIR",
        help="keep built NLPs in DIR for later processes (default: $COLLOCATION_PLANNER_CACHE)",
    )
    cache.add_argument("--no-cache", action="store_true", help="no NLP cache")

    study = commands.add_parser("study", help="the paper's node and control-weight studies")
    study.add_argument("kind", choices=("nodes", "weights", "methods"))
    study.add_argument("scenario", type=Path)
    study.add_argument("--output", type=Path, default=Path("out"), help="directory")
    study.add_argument(
        "--values", help="comma-separated N (nodes) or control weights (weights)"
    )

    commands.add_parser("parameters", help="print the parameter table as Markdown")

    from collocation_planner.bench.worlds import FAMILIES

    worlds = commands.add_parser("worlds", help="write seeded generated worlds as scenario files")
    worlds.add_argument("family", choices=FAMILIES)
    worlds.add_argument("--seed", type=int, default=1, help="first seed (default 1)")
    worlds.add_argument("--count", type=int, default=1, help="how many worlds (default 1)")
    worlds.add_argument("--output", type=Path, required=True, help="directory to write")

    bench = commands.add_parser("bench", help="speed benchmark against textbook baselines")
    bench.add_argument("args", nargs=argparse.REMAINDER, help="see 'bench --help'")
    return parser


def _load(path: Path, nodes: int | None = None) -> Scenario:
    scenario = load_scenario(path)
    if nodes is not None:
        try:
            scenario = scenario.replace(nodes=nodes)
        except ScenarioError as error:
            raise ScenarioError("--nodes", nodes, error.reason) from None
    return scenario


def _method(args: argparse.Namespace):
    """The scenario file and its collocation method with the command line's flags over it
    (the method is applied to the scenario by the caller)."""
    from collocation_planner.problem.collocation_method import CollocationMethod
    from collocation_planner.problem.scenario import load_scenario_and_method

    scenario, method = load_scenario_and_method(args.scenario)
    flags = {"--method": args.method, "--segments": args.segments, "--degree": args.degree}
    values = {
        "name": args.method or method.name,
        "segments": method.segments if args.segments is None else args.segments,
        "degree": method.degree if args.degree is None else args.degree,
    }
    try:
        return scenario, CollocationMethod(**values)
    except ScenarioError as error:
        flag = {"collocation.method": "--method", "collocation.segments": "--segments",
                "collocation.degree": "--degree"}.get(error.field, error.field)
        if flags.get(flag) is None:
            raise
        raise ScenarioError(flag, flags[flag], error.reason) from None


def _cache(args: argparse.Namespace):
    """The NLP cache the flags ask for; None: the environment's (:mod:`.nlp_cache`)."""
    from collocation_planner.transcriptions.nlp_cache import NlpCache

    if args.no_cache:
        return NlpCache(None)
    return NlpCache(args.cache) if args.cache is not None else None


def _check_writable(flag: str, path: Path) -> None:
    """Refuse, naming ``flag`` and ``path``, an output file that cannot be written: a folder,
    a path under a file, or a folder this user may not write to (checked before the solve,
    which would otherwise be lost)."""
    if path.is_dir():
        raise ScenarioError(flag, str(path), "is a folder: give a file name")
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent  # the first existing one: the rest is created
    if not ancestor.is_dir():
        raise ScenarioError(flag, str(path), f"lies under {ancestor}, which is not a folder")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise ScenarioError(flag, str(path), f"cannot be written: {ancestor} is not writable")


def _check_outputs(args: argparse.Namespace) -> None:
    """``--output`` and ``--plot`` can be written, and the figure's format is one matplotlib
    writes (a name without a suffix is a PNG)."""
    _check_writable("--output", args.output)
    if args.plot is None:
        return
    _check_writable("--plot", args.plot)
    from matplotlib.backend_bases import FigureCanvasBase

    formats = sorted(FigureCanvasBase.get_supported_filetypes())
    suffix = args.plot.suffix.lower().lstrip(".")
    if suffix and suffix not in formats:
        raise ScenarioError(
            "--plot", str(args.plot),
            f"has an unknown figure format '.{suffix}': use one of "
            f"{', '.join('.' + f for f in formats)}")


def _solve(args: argparse.Namespace) -> int:
    from collocation_planner.simulation.replay import simulate_plan
    from collocation_planner.solve.planner import Planner

    _load(args.scenario, args.nodes)  # the scenario's own checks first, with --nodes
    _check_outputs(args)
    scenario, method = _method(args)
    if args.nodes is not None:
        scenario = scenario.replace(nodes=args.nodes)
    scenario = scenario.with_method(method)
    result = Planner(cache=_cache(args)).plan(scenario)
    document = result.to_dict()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    checks = result.checks
    print(
        f"{'OK' if result.success else 'FAILED'} [{result.status}] {result.message}; "
        f"{result.method} N = {result.nodes}, {result.iterations} iterations, "
        f"build {result.build_time_s:.2f} s + solve {result.solve_time_s:.2f} s"
    )
    if checks is not None:
        print(
            f"simulation: goal reached {checks.goal_reached}, min obstacle clearance "
            f"{checks.min_obstacle_clearance:.4f} m, min separation "
            f"{checks.min_separation:.4f} m, max plan deviation "
            f"{checks.max_plan_deviation:.2e} m"
        )
    if args.plot is not None:
        from collocation_planner.analysis.plotting import plot_plan

        simulated = simulate_plan(scenario, result.vehicles) if result.vehicles else None
        args.plot.parent.mkdir(parents=True, exist_ok=True)
        plot_plan(scenario, result, simulated).savefig(args.plot, dpi=120)
        print(f"figure: {args.plot}")
    print(f"result: {args.output}")
    return EXIT_OK if result.success else EXIT_PLAN_FAILED


def _study(args: argparse.Namespace) -> int:
    from collocation_planner.analysis.study import run_study

    if args.kind == "methods":
        from collocation_planner.analysis.study_methods import run_method_study_cli

        rows = run_method_study_cli(_load(args.scenario), args.output)
        return EXIT_OK if all(row.get("success") for row in rows) else EXIT_PLAN_FAILED

    scenario = _load(args.scenario)
    values = None
    if args.values:
        try:
            values = [float(v) for v in args.values.split(",")]
        except ValueError:
            raise ScenarioError(
                "--values", args.values, "must be comma-separated numbers"
            ) from None
    rows = run_study(args.kind, scenario, args.output, values)
    return EXIT_OK if all(row.get("success") for row in rows) else EXIT_PLAN_FAILED


def _worlds(args: argparse.Namespace) -> int:
    from collocation_planner.bench.worlds import write_worlds

    if args.count < 1:
        raise ScenarioError("--count", args.count, "must be at least 1")
    for path in write_worlds(args.family, args.seed, args.count, args.output):
        print(path)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["bench"]:
        # argparse's REMAINDER refuses a first argument that starts with "--".
        from collocation_planner.bench.speed import main as bench_main

        return bench_main(argv[1:])
    args = _parser().parse_args(argv)
    try:
        if args.command == "solve":
            return _solve(args)
        if args.command == "parameters":
            from collocation_planner.problem.parameters import markdown_table

            print(markdown_table(), end="")
            return EXIT_OK
        if args.command == "worlds":
            return _worlds(args)
        return _study(args)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return EXIT_INVALID_INPUT


if __name__ == "__main__":
    sys.exit(main())
