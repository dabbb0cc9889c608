"""``study methods``: Hermite-Simpson and Radau collocation over a range of sizes.

For each method and size one cold plan and one warm replan (every start moved 0.5 m along its
heading, as the benchmark's replans) of the same scenario. Each row: the number of decision
variables, tf [s], the largest plan-vs-simulation deviation [m], the smallest obstacle
clearance of the simulated path and of the planned path sampled densely (50 samples between
state points) [m], and the cold and warm solve times [s] (build time excluded, it is paid once
per shape). The figure is deviation against variables on log axes, one line per method and
degree, the counterpart of the paper's node study.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from collocation_planner.analysis.study import format_table
from collocation_planner.problem.collocation_method import CollocationMethod
from collocation_planner.problem.scenario import Pose, Scenario
from collocation_planner.simulation.replay import min_obstacle_clearance, simulate_plan
from collocation_planner.simulation.result import PlanResult, json_safe
from collocation_planner.solve.planner import Planner

__all__ = ["DEFAULT_SIZES", "plot_method_study", "run_method_study", "run_method_study_cli"]

#: (method, N or K, d): Hermite-Simpson at the node study's sizes, Radau of degrees 3-5.
DEFAULT_SIZES: tuple[tuple[str, int, int], ...] = (
    ("hermite_simpson", 17, 3), ("hermite_simpson", 33, 3), ("hermite_simpson", 65, 3),
    ("hermite_simpson", 129, 3),
    ("radau", 6, 3), ("radau", 10, 3), ("radau", 16, 3), ("radau", 24, 3),
    ("radau", 6, 4), ("radau", 8, 4), ("radau", 12, 4),
    ("radau", 5, 5), ("radau", 8, 5),
)

#: How far every start moves for the warm replan [m].
WARM_SHIFT = 0.5


def _moved(scenario: Scenario) -> Scenario:
    return scenario.with_starts(
        [Pose(p.x + WARM_SHIFT * math.cos(p.yaw), p.y + WARM_SHIFT * math.sin(p.yaw), p.yaw)
         for p in scenario.starts]
    )


def _planned_clearance(scenario: Scenario, result: PlanResult) -> float:
    """Smallest distance [m] of the planned paths, 50 samples between state points, to an
    obstacle edge."""
    clearance = math.inf
    for v, plan in enumerate(result.vehicles):
        times = plan.dense_times(50)
        x, y, _ = plan.states_at(times, scenario.vehicle.of(v))
        clearance = min(clearance, min_obstacle_clearance(x, y, scenario.obstacles, times))
    return clearance


def _segment_end_deviation(scenario: Scenario, result: PlanResult) -> float:
    """Largest simulated-vs-planned distance [m] at the segment ends only (every node for
    Hermite-Simpson, every d-th state point for Radau), where Radau is superconvergent."""
    if not result.vehicles:
        return math.nan
    stride = result.degree if result.method == "radau" else 1
    deviation = 0.0
    # simulate_plan samples every state point exactly (every 20th sample).
    for path, plan in zip(simulate_plan(scenario, result.vehicles), result.vehicles):
        x, y = path.x[:: 20 * stride], path.y[:: 20 * stride]
        gaps = np.hypot(x - plan.x[::stride], y - plan.y[::stride])
        deviation = max(deviation, float(gaps.max()))
    return deviation


def run_method_study(
    scenario: Scenario,
    sizes: Sequence[tuple[str, int, int]] = DEFAULT_SIZES,
    planner: Planner | None = None,
) -> list[dict[str, Any]]:
    """One row per (method, N for Hermite-Simpson or K for Radau, degree), in order."""
    planner = planner or Planner()
    rows = []
    for name, size, degree in sizes:
        if name == "radau":
            case = CollocationMethod("radau", size, degree).apply(scenario)
        else:
            case = CollocationMethod().apply(scenario.replace(nodes=size))
        planner.prepare(case)
        cold = planner.plan(case)
        warm = planner.plan(_moved(case), warm_start=cold)
        checks = cold.checks
        rows.append({
            "method": name,
            "segments": cold.segments,
            "degree": cold.degree,
            "nodes": cold.nodes,
            "variables": int(cold.decision.size) if cold.decision is not None else 0,
            "success": bool(cold.success),
            "final_time": float(cold.final_time),
            "max_plan_deviation": checks.max_plan_deviation if checks else math.nan,
            "segment_end_deviation": _segment_end_deviation(scenario, cold),
            "min_obstacle_clearance": checks.min_obstacle_clearance if checks else math.nan,
            "min_planned_clearance": _planned_clearance(scenario, cold),
            "iterations": int(cold.iterations),
            "cold_time_s": float(cold.solve_time_s),
            "warm_iterations": int(warm.iterations),
            "warm_time_s": float(warm.solve_time_s),
            "warm_success": bool(warm.success),
            "build_time_s": float(cold.build_time_s),
        })
    return rows


def plot_method_study(rows: Sequence[dict[str, Any]]) -> Figure:
    """Deviation and cold solve time against decision variables, log axes, per method and
    degree."""
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    series: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        label = ("Hermite-Simpson" if row["method"] == "hermite_simpson"
                 else f"Radau d = {row['degree']}")
        series.setdefault(label, []).append(row)
    for label, members in series.items():
        members = sorted(members, key=lambda r: r["variables"])
        x = np.array([r["variables"] for r in members], dtype=float)
        deviation = np.array([r["max_plan_deviation"] or math.nan for r in members]) * 1e3
        axes[0].plot(x, deviation, marker="o", label=label)
        axes[1].plot(x, [r["cold_time_s"] for r in members], marker="o", label=label)
    axes[0].set_ylabel("max plan deviation [mm]")
    axes[0].set_title("simulated vs planned path")
    axes[1].set_ylabel("cold solve time [s]")
    axes[1].set_title("cold plan (build excluded)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("decision variables")
        ax.grid(True, which="both", linewidth=0.4, alpha=0.5)
        ax.legend(fontsize=8)
    fig.suptitle("Study: Radau vs Hermite-Simpson collocation", fontsize=11)
    return fig


def run_method_study_cli(
    scenario: Scenario, output_dir: Path, sizes: Sequence[tuple[str, int, int]] = DEFAULT_SIZES
) -> list[dict[str, Any]]:
    """Run the study, print its table, write ``study_methods.json``, ``.txt`` and ``.png``
    into ``output_dir``; return the rows."""
    rows = run_method_study(scenario, sizes)
    table = format_table(rows)
    print(table)
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    units = {"final_time": "s", "max_plan_deviation": "m", "segment_end_deviation": "m",
             "min_obstacle_clearance": "m", "min_planned_clearance": "m", "cold_time_s": "s",
             "warm_time_s": "s",
             "build_time_s": "s"}
    (output_dir / "study_methods.json").write_text(
        json.dumps({"kind": "methods", "units": units, "rows": json_safe(rows)}, indent=2)
        + "\n", encoding="utf-8")
    (output_dir / "study_methods.txt").write_text(table + "\n", encoding="utf-8")
    plot_method_study(rows).savefig(output_dir / "study_methods.png", dpi=110)
    for suffix in ("json", "txt", "png"):
        print(f"wrote {output_dir / f'study_methods.{suffix}'}")
    return rows
