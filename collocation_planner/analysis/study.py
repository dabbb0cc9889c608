"""The seed paper's two studies (section IV): number of nodes and control weight.

* :func:`run_node_study` plans one scenario at several node counts N. The paper's claim: more
  nodes make the collocation cubic a better model of the vehicle, so the simulated (integrated)
  path deviates less from the planned one.
* :func:`run_weight_study` plans it at several control weights (the weight on the squared
  steering change between nodes). The paper's claim: a larger weight gives smoother steering
  and a longer final time.

Each row is a flat, JSON-ready dict (NaN and inf become None only when written). Lengths are in
metres, angles in radians, times in seconds; :func:`format_table` prints them aligned,
:func:`plot_study` draws them and :func:`write_study` writes ``study_<kind>.json``, ``.png``
and ``.txt``. :func:`run_study` does all of it for the CLI.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import NullLocator

from collocation_planner.problem.scenario import Scenario
from collocation_planner.simulation.result import PlanResult, json_safe
from collocation_planner.solve.planner import Planner

__all__ = [
    "KINDS",
    "format_table",
    "plot_study",
    "run_node_study",
    "run_study",
    "run_weight_study",
    "write_study",
]

#: Study kinds, as the CLI names them.
KINDS = ("nodes", "weights")

DEFAULT_NODES = (37, 65, 67, 129)
DEFAULT_CONTROL_WEIGHTS = (0.0, 10.0, 50.0)
DEFAULT_WEIGHT_STUDY_NODES = 67


# ---------------------------------------------------------------------------------------------
# Rows
# ---------------------------------------------------------------------------------------------


def _steering_metrics(result: PlanResult) -> dict[str, float]:
    """Steering smoothness over all vehicles: total variation sum |dphi| [rad] (summed over
    vehicles), largest |dphi| between successive nodes [rad] and largest |phi| [rad]."""
    steps = [np.abs(np.diff(np.asarray(v.steering, dtype=float))) for v in result.vehicles]
    steps = [s for s in steps if s.size]
    if not steps:
        return {
            "steering_variation": math.nan,
            "max_steering_step": math.nan,
            "max_abs_steering": math.nan,
        }
    return {
        "steering_variation": float(sum(s.sum() for s in steps)),
        "max_steering_step": float(max(s.max() for s in steps)),
        "max_abs_steering": float(
            max(np.abs(np.asarray(v.steering, dtype=float)).max() for v in result.vehicles)
        ),
    }


def _row(result: PlanResult) -> dict[str, Any]:
    checks = result.checks
    return {
        "success": bool(result.success),
        "status": result.status,
        "final_time": float(result.final_time),
        "iterations": int(result.iterations),
        "build_time_s": float(result.build_time_s),
        "solve_time_s": float(result.solve_time_s),
        "total_time_s": float(result.build_time_s + result.solve_time_s),
        "max_plan_deviation": checks.max_plan_deviation if checks else math.nan,
        "min_obstacle_clearance": checks.min_obstacle_clearance if checks else math.nan,
        "min_separation": checks.min_separation if checks else math.nan,
        "goal_reached": bool(checks.goal_reached) if checks else False,
        **_steering_metrics(result),
    }


def run_node_study(
    scenario: Scenario,
    nodes: Iterable[int] = DEFAULT_NODES,
    planner: Planner | None = None,
) -> list[dict[str, Any]]:
    """Plan ``scenario`` once per node count; one row per N, in the given order.

    Row keys: ``nodes``, ``success``, ``status``, ``final_time`` [s], ``iterations``,
    ``build_time_s``, ``solve_time_s``, ``total_time_s`` (build + solve) [s],
    ``max_plan_deviation`` (simulated vs planned) [m], ``min_obstacle_clearance`` [m],
    ``min_separation`` [m], ``goal_reached``, ``steering_variation`` (sum |dphi| over nodes and
    vehicles) [rad], ``max_steering_step`` (largest |dphi| between nodes) [rad],
    ``max_abs_steering`` [rad].

    Raises:
        ScenarioError: a node count is not an integer >= 3.
    """
    planner = planner or Planner()
    rows = []
    for n in nodes:
        result = planner.plan(scenario.replace(nodes=_node_count(n)))
        rows.append({"nodes": result.nodes, **_row(result)})
    return rows


def run_weight_study(
    scenario: Scenario,
    control_weights: Iterable[float] = DEFAULT_CONTROL_WEIGHTS,
    nodes: int = DEFAULT_WEIGHT_STUDY_NODES,
    planner: Planner | None = None,
) -> list[dict[str, Any]]:
    """Plan ``scenario`` at ``nodes`` nodes once per control weight (the other weights as in
    the scenario); one row per weight, in the given order.

    Row keys: ``control_weight`` and then the keys of :func:`run_node_study` (``nodes`` too).

    Raises:
        ScenarioError: a weight is negative or not finite.
    """
    planner = planner or Planner()
    base = scenario.replace(nodes=_node_count(nodes))
    rows = []
    for weight in control_weights:
        weights = dataclasses.replace(base.weights, control=float(weight))
        result = planner.plan(base.replace(weights=weights))
        rows.append({"control_weight": float(weight), "nodes": result.nodes, **_row(result)})
    return rows


def _node_count(value: float) -> int:
    """``value`` as an int node count; floats are accepted only when integral (CLI values)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value  # type: ignore[return-value]  # Scenario validation names a bad value


# ---------------------------------------------------------------------------------------------
# Table
# ---------------------------------------------------------------------------------------------

#: Column -> (header, formatter) for the columns the table shows, in order. Angles are shown in
#: degrees and small lengths in millimetres for reading; the JSON keeps SI units.
_COLUMNS: dict[str, tuple[str, Any]] = {
    "control_weight": ("weight", lambda v: f"{v:g}"),
    "nodes": ("N", lambda v: f"{v:d}"),
    "success": ("ok", lambda v: "yes" if v else "NO"),
    "final_time": ("tf [s]", lambda v: f"{v:.3f}"),
    "iterations": ("iter", lambda v: f"{v:d}"),
    "build_time_s": ("build [s]", lambda v: f"{v:.2f}"),
    "solve_time_s": ("solve [s]", lambda v: f"{v:.2f}"),
    "total_time_s": ("total [s]", lambda v: f"{v:.2f}"),
    "max_plan_deviation": ("max dev [mm]", lambda v: f"{v * 1e3:.4g}"),
    "min_obstacle_clearance": ("clearance [mm]", lambda v: f"{v * 1e3:.3g}"),
    "min_separation": ("separation [m]", lambda v: f"{v:.3f}"),
    "steering_variation": ("sum|dphi| [deg]", lambda v: f"{math.degrees(v):.1f}"),
    "max_steering_step": ("max|dphi| [deg]", lambda v: f"{math.degrees(v):.2f}"),
    "max_abs_steering": ("max|phi| [deg]", lambda v: f"{math.degrees(v):.1f}"),
    "status": ("status", str),
}

#: Columns shown when the rows have them; others (goal_reached) stay in the JSON.
_TABLE_ORDER = tuple(_COLUMNS)


def _cell(key: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    formatter = _COLUMNS.get(key, (key, None))[1]
    if formatter is None:
        if isinstance(value, float):
            return f"{value:.4g}"
        return str(value)
    try:
        return formatter(value)
    except (TypeError, ValueError):
        return str(value)


def format_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """The rows as an aligned text table (known columns in a fixed order with units, any
    other keys after them); numbers right-aligned, text left-aligned."""
    if not rows:
        return "(no rows)"
    present = [k for k in _TABLE_ORDER if any(k in r for r in rows)]
    extra = [k for r in rows for k in r if k not in _COLUMNS and k != "goal_reached"]
    keys = present + list(dict.fromkeys(extra))
    headers = [_COLUMNS.get(k, (k,))[0] for k in keys]
    cells = [[_cell(k, r.get(k)) for k in keys] for r in rows]
    widths = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(headers)]
    left = {"status"}

    def line(values: Sequence[str]) -> str:
        parts = [
            v.ljust(w) if k in left else v.rjust(w) for k, v, w in zip(keys, values, widths)
        ]
        return "  ".join(parts).rstrip()

    rule = "  ".join("-" * w for w in widths)
    return "\n".join([line(headers), rule, *(line(c) for c in cells)])


# ---------------------------------------------------------------------------------------------
# Figure
# ---------------------------------------------------------------------------------------------


def _column(rows: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    values = []
    for r in rows:
        v = r.get(key)
        values.append(math.nan if v is None else float(v))
    return np.array(values, dtype=float)


def _series(ax, x, y, ok, color, label, *, log=False) -> None:
    ax.plot(x, y, color=color, marker="o", label=label)
    if (~ok).any():
        ax.plot(x[~ok], y[~ok], linestyle="none", marker="x", markersize=10, color="tab:red",
                label="failed plan")
    if log and np.any(np.isfinite(y) & (y > 0)):
        ax.set_yscale("log")


def _power_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float] | None:
    """(p, c) of the least-squares fit y = c x^p over finite positive points, or None."""
    keep = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if np.unique(x[keep]).size < 2:
        return None
    slope, intercept = np.polyfit(np.log(x[keep]), np.log(y[keep]), 1)
    return float(slope), float(math.exp(intercept))


def _value_ticks(ax, x: np.ndarray) -> None:
    """Ticks at the studied values; a label that would overlap its left neighbour's is moved
    down a line (65 and 67 next to each other)."""
    values = np.unique(x[np.isfinite(x)])
    if values.size == 0:
        return
    positions = np.log(values) if ax.get_xscale() == "log" and values.min() > 0 else values
    span = float(positions.max() - positions.min()) or 1.0
    labels = []
    lowered = False
    for i, v in enumerate(values):
        crowded = i > 0 and (positions[i] - positions[i - 1]) / span < 0.06
        lowered = crowded and not lowered
        labels.append(("\n" if lowered else "") + f"{v:g}")
    ax.set_xticks(values, labels)
    ax.xaxis.set_minor_locator(NullLocator())


def plot_study(rows: Sequence[Mapping[str, Any]], kind: str) -> Figure:
    """A figure of a study's rows.

    ``kind = "nodes"``: final time, max plan deviation (log) and solve time against N.
    ``kind = "weights"``: final time, steering smoothness (sum |dphi| and max |dphi|) and max
    plan deviation (log) against the control weight. Failed plans are marked with a red x.
    """
    kind = _kind(kind)
    fig = Figure(figsize=(13.0, 4.2), layout="constrained")
    fig.get_layout_engine().set(wspace=0.06)
    axes = fig.subplots(1, 3)
    x_key = "nodes" if kind == "nodes" else "control_weight"
    x = _column(rows, x_key)
    ok = np.array([bool(r.get("success")) for r in rows], dtype=bool)
    order = np.argsort(x, kind="stable")
    x, ok = x[order], ok[order]
    sorted_rows = [rows[i] for i in order]

    def col(key: str) -> np.ndarray:
        return _column(sorted_rows, key)

    xlabel = "collocation nodes N" if kind == "nodes" else "control weight alpha3 [1/rad^2]"
    _series(axes[0], x, col("final_time"), ok, "tab:blue", "final time")
    axes[0].set_ylabel("final time tf [s]")
    axes[0].set_title("final time")
    if kind == "nodes":
        deviation = col("max_plan_deviation") * 1e3
        _series(axes[1], x, deviation, ok, "tab:orange", "max |simulated - planned|",
                log=True)
        order_fit = _power_fit(x[ok], deviation[ok])
        if order_fit is not None:
            slope, scale = order_fit
            fit_x = np.linspace(x[ok].min(), x[ok].max(), 50)
            axes[1].plot(fit_x, scale * fit_x**slope, color="0.5", linestyle=":",
                         label=f"fit: deviation ~ N^{slope:.2f}")
        axes[1].set_xscale("log")
        axes[1].set_ylabel("max plan deviation [mm]")
        axes[1].set_title("simulated vs planned path (log-log)")
        axes[2].plot(x, col("total_time_s"), marker="o", color="tab:green",
                     label="build + solve")
        axes[2].plot(x, col("solve_time_s"), marker="s", color="tab:olive", label="solve")
        axes[2].set_ylabel("wall time [s]")
        axes[2].set_title("planning time")
    else:
        _series(axes[1], x, np.degrees(col("steering_variation")), ok, "tab:purple",
                "sum |dphi| (all vehicles)")
        axes[1].set_ylabel("total steering variation [deg]")
        twin = axes[1].twinx()
        twin.plot(x, np.degrees(col("max_steering_step")), marker="s", linestyle="--",
                  color="tab:brown", label="max |dphi| between nodes")
        twin.set_ylabel("max steering step [deg]", color="tab:brown")
        twin.tick_params(axis="y", colors="tab:brown")
        twin.set_ylim(bottom=0)
        axes[1].set_ylim(bottom=0)
        handles = axes[1].get_legend_handles_labels()
        twin_handles = twin.get_legend_handles_labels()
        axes[1].legend(handles[0] + twin_handles[0], handles[1] + twin_handles[1],
                       fontsize=8, loc="best")
        axes[1].set_title("steering smoothness")
        _series(axes[2], x, col("max_plan_deviation") * 1e3, ok, "tab:orange",
                "max |simulated - planned|", log=True)
        axes[2].set_ylabel("max plan deviation [mm]")
        axes[2].set_title("simulated vs planned path")
    for i, ax in enumerate(axes):
        ax.set_xlabel(xlabel)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        if ax.get_yscale() == "linear":
            ax.ticklabel_format(axis="y", useOffset=False)
        _value_ticks(ax, x)
        if not (kind == "weights" and i == 1):
            ax.legend(fontsize=8, loc="best")
    nodes = sorted({int(r["nodes"]) for r in rows if r.get("nodes") is not None})
    subtitle = (
        "effect of the number of nodes" if kind == "nodes"
        else f"effect of the control weight (N = {', '.join(map(str, nodes))})"
    )
    fig.suptitle(f"Study: {subtitle}", fontsize=11)
    return fig


# ---------------------------------------------------------------------------------------------
# Files and the CLI entry
# ---------------------------------------------------------------------------------------------


def _kind(kind: str) -> str:
    aliases = {"nodes": "nodes", "node": "nodes", "weights": "weights", "weight": "weights"}
    if kind not in aliases:
        raise ValueError(f"unknown study kind {kind!r}: use one of {KINDS}")
    return aliases[kind]


def write_study(
    kind: str, rows: Sequence[Mapping[str, Any]], output_dir: Path, *, dpi: int = 110
) -> dict[str, Path]:
    """Write ``study_<kind>.json`` (``{"kind", "units", "rows"}``, NaN/inf as null),
    ``study_<kind>.txt`` (:func:`format_table`) and ``study_<kind>.png`` (:func:`plot_study`)
    into ``output_dir`` (created if missing).

    Returns:
        ``{"json": path, "txt": path, "png": path}``.
    """
    kind = _kind(kind)
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": output_dir / f"study_{kind}.json",
        "txt": output_dir / f"study_{kind}.txt",
        "png": output_dir / f"study_{kind}.png",
    }
    document = {
        "kind": kind,
        "units": {
            "final_time": "s", "build_time_s": "s", "solve_time_s": "s", "total_time_s": "s",
            "max_plan_deviation": "m", "min_obstacle_clearance": "m", "min_separation": "m",
            "steering_variation": "rad", "max_steering_step": "rad", "max_abs_steering": "rad",
            "control_weight": "1/rad^2",
        },
        "rows": json_safe(list(rows)),
    }
    paths["json"].write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    paths["txt"].write_text(format_table(rows) + "\n", encoding="utf-8")
    plot_study(rows, kind).savefig(paths["png"], dpi=dpi)
    return paths


def run_study(
    kind: str,
    scenario: Scenario,
    output_dir: Path,
    values: Sequence[float] | None = None,
    *,
    planner: Planner | None = None,
) -> list[dict[str, Any]]:
    """Run a study, print its table to stdout, write its files; return the rows.

    Args:
        kind: ``"nodes"`` or ``"weights"``.
        scenario: the problem; the weight study plans it at
            ``DEFAULT_WEIGHT_STUDY_NODES`` (67, as the paper) nodes.
        output_dir: where :func:`write_study` puts its files.
        values: node counts or control weights (the paper's when None).

    Raises:
        ValueError: unknown kind. ScenarioError: a value the scenario rejects.
    """
    kind = _kind(kind)
    if kind == "nodes":
        rows = run_node_study(
            scenario, DEFAULT_NODES if values is None else values, planner=planner
        )
    else:
        rows = run_weight_study(
            scenario, DEFAULT_CONTROL_WEIGHTS if values is None else values, planner=planner
        )
    print(format_table(rows))
    paths = write_study(kind, rows, output_dir)
    for path in paths.values():
        print(f"wrote {path}")
    return rows
