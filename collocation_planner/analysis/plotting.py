"""Figures of a plan, as the seed paper shows them (section IV).

:func:`plot_plan` draws one figure with three panels:

* ``map``: obstacles (filled, with a dashed outline at radius + ``obstacle_margin`` when the
  margin is positive), the goal circle, each start pose with a heading arrow, each planned path
  drawn densely from the collocation cubic with its nodes marked, and the simulated path (the
  planned steering integrated through the kinematics) dashed on top.
* ``heading``: yaw [deg] against time, planned (cubic + nodes) and simulated.
* ``steering``: steering [deg] against time, linear between nodes as the transcription assumes,
  with the +-max_steering limits.

Only the object-oriented :class:`matplotlib.figure.Figure` API is used (no pyplot state), so
figures can be made from any thread, in notebooks and in headless scripts alike; save them with
``fig.savefig(path, dpi=...)``.

``plot_plan`` duck-types its ``result``: anything with ``vehicles`` (objects with ``name``,
``t``, ``x``, ``y``, ``yaw``, ``steering``), ``final_time``, ``success``, ``status``,
``checks`` and ``nodes`` will do, e.g. a plan received over ROS. Missing attributes are shown
as unknown rather than raising.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle as CirclePatch
from matplotlib.patches import Patch

from collocation_planner.problem.scenario import Pose, Scenario
from collocation_planner.simulation.replay import (
    SimulatedPath,
    integrate_steering,
    max_deviation,
    min_obstacle_clearance,
)
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = ["plot_plan", "plot_world", "vehicle_color"]

#: Line styles: planned = solid collocation cubic with round node markers, simulated = dashed.
PLANNED_STYLE = {"linestyle": "-", "linewidth": 1.8}
NODE_STYLE = {"linestyle": "none", "marker": "o", "markersize": 3.5}
SIMULATED_STYLE = {"linestyle": "--", "linewidth": 1.4, "color": "black", "alpha": 0.75}

OBSTACLE_COLOR = "0.55"
GOAL_COLOR = "tab:green"


def vehicle_color(index: int) -> str:
    """The colour of the ``index``-th vehicle (tab10, cycling)."""
    return f"C{index % 10}"


# ---------------------------------------------------------------------------------------------
# World
# ---------------------------------------------------------------------------------------------


def plot_world(ax: Axes, scenario: Scenario, *, starts: bool = True,
               until: float = 0.0) -> Axes:
    """Draw the scenario's obstacles, goal circle and (optionally) start poses on ``ax``.

    Artists carry a ``gid`` so scripts and tests can find them: ``"obstacle"``,
    ``"obstacle_margin"`` (dashed radius + margin outline, only when the margin is > 0),
    ``"obstacle_track"`` (a moving obstacle's centre from time 0 to ``until`` [s], and its
    outline then, dotted), ``"goal"``, ``"goal_centre"``, ``"start:<name>"``. The axes get an
    equal aspect ratio.
    """
    margin = scenario.obstacle_margin
    moving = [o for o in scenario.obstacles if o.moving]
    for i, obstacle in enumerate(moving if until > 0.0 else ()):
        end = obstacle.at(until)
        ax.plot([obstacle.x, end.x], [obstacle.y, end.y], color="0.3", linestyle=":",
                marker=">", markevery=[1], gid="obstacle_track",
                label=f"moving obstacle, 0 to {until:.0f} s" if i == 0 else None)
        ax.add_patch(CirclePatch((end.x, end.y), end.radius, fill=False, edgecolor="0.3",
                                 linestyle=":", linewidth=0.8, zorder=1, gid="obstacle_track"))
    for i, obstacle in enumerate(scenario.obstacles):
        ax.add_patch(
            CirclePatch(
                (obstacle.x, obstacle.y),
                obstacle.radius,
                facecolor=OBSTACLE_COLOR,
                edgecolor="0.3",
                linewidth=0.8,
                alpha=0.8,
                zorder=1,
                gid="obstacle",
                label="obstacle" if i == 0 else None,
            )
        )
        if margin > 0:
            ax.add_patch(
                CirclePatch(
                    (obstacle.x, obstacle.y),
                    obstacle.radius + margin,
                    fill=False,
                    edgecolor="0.3",
                    linestyle="--",
                    linewidth=0.8,
                    zorder=1,
                    gid="obstacle_margin",
                    label="obstacle + margin" if i == 0 else None,
                )
            )
    goal = scenario.goal
    ax.add_patch(
        CirclePatch(
            (goal.x, goal.y),
            goal.radius,
            facecolor=GOAL_COLOR,
            edgecolor=GOAL_COLOR,
            alpha=0.25,
            linewidth=1.5,
            zorder=1,
            gid="goal",
            label="goal",
        )
    )
    ax.plot([goal.x], [goal.y], marker="+", color=GOAL_COLOR, markersize=10, gid="goal_centre")
    if starts:
        for i, (name, pose) in enumerate(zip(scenario.vehicle_names, scenario.starts)):
            arrow = max(scenario.limits(i).wheelbase, 1e-3)
            _start_pose(ax, name, pose, vehicle_color(i), arrow)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    return ax


def _start_pose(ax: Axes, name: str, pose: Pose, color: str, length: float) -> None:
    ax.plot(
        [pose.x], [pose.y], marker="o", markersize=7, markerfacecolor="white",
        markeredgecolor=color, markeredgewidth=1.8, linestyle="none", zorder=4,
        gid=f"start:{name}",
    )
    tip = (pose.x + length * math.cos(pose.yaw), pose.y + length * math.sin(pose.yaw))
    ax.annotate(
        "", xy=tip, xytext=(pose.x, pose.y),
        arrowprops={"arrowstyle": "-|>", "color": color, "linewidth": 1.8},
        zorder=4,
    )
    # An invisible point at the tip so autoscaling keeps the arrow inside the axes.
    ax.plot([tip[0]], [tip[1]], linestyle="none", marker="none")
    ax.annotate(
        name, (pose.x, pose.y), xytext=(-6, -12), textcoords="offset points",
        ha="right", fontsize=8, color=color,
    )


# ---------------------------------------------------------------------------------------------
# Plan
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Shown:
    """One vehicle's plan as drawn: node arrays and the dense cubic."""

    index: int
    plan: VehiclePlan
    dense_t: np.ndarray
    dense_x: np.ndarray
    dense_y: np.ndarray
    dense_yaw: np.ndarray


def _as_plan(vehicle: Any) -> VehiclePlan | None:
    """A VehiclePlan from anything with name, t, x, y, yaw, steering (None if unusable)."""
    try:
        t = np.asarray(vehicle.t, dtype=float).ravel()
        columns = [np.asarray(getattr(vehicle, k), dtype=float).ravel() for k in ("x", "y")]
        yaw = np.asarray(vehicle.yaw, dtype=float).ravel()
        steering = getattr(vehicle, "steering", None)
        steering = (
            np.full(t.shape, np.nan) if steering is None
            else np.asarray(steering, dtype=float).ravel()
        )
    except (AttributeError, TypeError, ValueError):
        return None
    if t.size == 0 or any(a.shape != t.shape for a in (*columns, yaw, steering)):
        return None
    if np.all(np.isfinite(yaw)):
        yaw = np.unwrap(yaw)  # yaw received as quaternions wraps at +-pi
    return VehiclePlan(str(vehicle.name), t, columns[0], columns[1], yaw, steering)


def _dense(plan: VehiclePlan, scenario: Scenario, samples: int) -> tuple[np.ndarray, ...]:
    """The collocation cubic at ``samples`` points per interval (nodes only if it cannot be
    evaluated: one node, unordered times or unknown steering)."""
    t = plan.t
    ok = (
        t.size >= 2
        and np.all(np.isfinite(t))
        and np.all(np.diff(t) > 0)
        and np.all(np.isfinite(plan.steering))
        and np.all(np.isfinite(plan.yaw))
    )
    if not ok:
        return t, plan.x, plan.y, plan.yaw
    times = plan.dense_times(samples)
    x, y, yaw = plan.states_at(times, scenario.limits(plan.name))
    return times, x, y, yaw


def _simulate(plan: VehiclePlan, scenario: Scenario, samples: int) -> SimulatedPath | None:
    """Integrate the plan's steering from its own first node (so replans from a later pose
    work too); None if the plan has no usable steering."""
    values = (plan.t, plan.x, plan.y, plan.yaw, plan.steering)
    if plan.t.size < 2 or not all(np.all(np.isfinite(v)) for v in values):
        return None
    if not np.all(np.diff(plan.t) > 0):
        return None
    times = plan.dense_times(samples)
    start = Pose(float(plan.x[0]), float(plan.y[0]), float(plan.yaw[0]))
    x, y, yaw = integrate_steering(start, plan.t, plan.steering, scenario.limits(plan.name),
                                 times)
    return SimulatedPath(plan.name, times, x, y, yaw)


def _finite_or_nan(value: Any) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        return math.nan
    return value


def _length(value: float) -> str:
    """A length for a title: mm below 0.1 m, m above; "n/a" when unknown."""
    if not math.isfinite(value):
        return "n/a" if math.isnan(value) else "inf"
    if abs(value) < 0.1:
        return f"{value * 1e3:.3g} mm"
    return f"{value:.3g} m"


def _measured(
    scenario: Scenario,
    shown: Sequence[_Shown],
    simulated: Sequence[SimulatedPath],
    checks: Any,
) -> tuple[float, float, str]:
    """(max plan deviation, min obstacle clearance, source) of what the figure shows.

    With simulated paths both come from them (deviation against the planned cubic of the same
    vehicle, at the simulated times inside the plan's span); otherwise from ``checks``.
    """
    if simulated:
        plans = {s.plan.name: s.plan for s in shown}
        clearance = min(
            (min_obstacle_clearance(p.x, p.y, scenario.obstacles, p.t) for p in simulated),
            default=math.inf,
        )
        deviations = []
        for path in simulated:
            plan = plans.get(path.name)
            if plan is None or plan.t.size < 2:
                continue
            pt = np.asarray(path.t, dtype=float)
            inside = (pt >= plan.t[0]) & (pt <= plan.t[-1])
            if not inside.any():
                continue
            qx, qy, _ = plan.states_at(pt[inside], scenario.limits(plan.name))
            deviations.append(
                max_deviation(np.asarray(path.x)[inside], np.asarray(path.y)[inside], qx, qy)
            )
        deviation = max(deviations) if deviations else math.nan
        return deviation, clearance, "simulated"
    deviation = _finite_or_nan(getattr(checks, "max_plan_deviation", math.nan))
    clearance = _finite_or_nan(getattr(checks, "min_obstacle_clearance", math.nan))
    return deviation, clearance, "checks"


def _style_legend(ax: Axes, *, world: bool, simulated: bool, scenario: Scenario | None) -> None:
    handles: list[Any] = [
        Line2D([], [], color="0.2", marker="o", markersize=3.5, label="planned (cubic, nodes)",
               **PLANNED_STYLE),
    ]
    if simulated:
        handles.append(Line2D([], [], label="simulated (integrated)", **SIMULATED_STYLE))
    if world and scenario is not None:
        if scenario.obstacles:
            handles.append(Patch(facecolor=OBSTACLE_COLOR, edgecolor="0.3", label="obstacle"))
        if any(o.moving for o in scenario.obstacles):
            handles.append(Line2D([], [], color="0.3", linestyle=":", marker=">",
                                  label="moving obstacle's track"))
        if scenario.obstacles and scenario.obstacle_margin > 0:
            handles.append(
                Patch(fill=False, edgecolor="0.3", linestyle="--", label="obstacle + margin")
            )
        handles.append(Patch(facecolor=GOAL_COLOR, alpha=0.4, label="goal"))
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.85)


def plot_plan(
    scenario: Scenario,
    result: Any,
    simulated: Sequence[SimulatedPath] | None = None,
    *,
    simulate: bool = True,
    samples_per_interval: int = 20,
    figsize: tuple[float, float] = (15.0, 7.5),
    title: str | None = None,
) -> Figure:
    """One figure of a plan: map, heading and steering panels (see the module docstring).

    Args:
        scenario: the world the plan was made for (obstacles, goal, starts, vehicle limits).
        result: a :class:`~collocation_planner.simulation.result.PlanResult` or anything
            shaped like one.
        simulated: paths to overlay as "simulated", e.g. from
            :func:`~collocation_planner.simulation.replay.simulate_plan` or a closed-loop
            run; matched to the planned vehicles by name.
        simulate: when ``simulated`` is None, integrate each plan's steering from its first
            node here (pass ``simulate=False`` or ``simulated=()`` to show plans only).
        samples_per_interval: dense samples of the collocation cubic per node interval.
        figsize: figure size [in].
        title: replaces the first title line (the status line).

    Returns:
        the figure; its axes are labelled ``"map"``, ``"heading"``, ``"steering"``
        (``ax.get_label()``), and the per-vehicle lines carry gids ``"planned:<name>"``,
        ``"nodes:<name>"`` and ``"simulated:<name>"`` in every panel.
    """
    fig = Figure(figsize=figsize, layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0))
    ax_map = fig.add_subplot(grid[:, 0], label="map")
    ax_yaw = fig.add_subplot(grid[0, 1], label="heading")
    ax_steer = fig.add_subplot(grid[1, 1], label="steering", sharex=ax_yaw)

    final_time = _finite_or_nan(getattr(result, "final_time", math.nan))
    plot_world(ax_map, scenario, until=final_time if math.isfinite(final_time) else 0.0)

    names = list(scenario.vehicle_names)
    shown: list[_Shown] = []
    for vehicle in tuple(getattr(result, "vehicles", None) or ()):
        plan = _as_plan(vehicle)
        if plan is None:
            continue
        index = names.index(plan.name) if plan.name in names else len(names) + len(shown)
        t, x, y, yaw = _dense(plan, scenario, samples_per_interval)
        shown.append(_Shown(index, plan, t, x, y, yaw))

    if simulated is None:
        simulated = []
        if simulate:
            for item in shown:
                path = _simulate(item.plan, scenario, samples_per_interval)
                if path is not None:
                    simulated.append(path)
    simulated = list(simulated)

    for item in shown:
        color = vehicle_color(item.index)
        name = item.plan.name
        ax_map.plot(item.dense_x, item.dense_y, color=color, label=name, gid=f"planned:{name}",
                    zorder=3, **PLANNED_STYLE)
        ax_map.plot(item.plan.x, item.plan.y, color=color, gid=f"nodes:{name}", zorder=3,
                    **NODE_STYLE)
        ax_yaw.plot(item.dense_t, np.degrees(item.dense_yaw), color=color, label=name,
                    gid=f"planned:{name}", **PLANNED_STYLE)
        ax_yaw.plot(item.plan.t, np.degrees(item.plan.yaw), color=color, gid=f"nodes:{name}",
                    **NODE_STYLE)
        ax_steer.plot(item.plan.t, np.degrees(item.plan.steering), color=color, label=name,
                      gid=f"planned:{name}", marker="o", markersize=3.0, linestyle="-",
                      linewidth=1.4)
        # The final planned position, so a path that stops short of the goal is obvious.
        ax_map.plot(item.plan.x[-1:], item.plan.y[-1:], color=color, marker="s", markersize=5,
                    linestyle="none", zorder=4, gid=f"end:{name}")

    for path in simulated:
        name = str(path.name)
        style = dict(SIMULATED_STYLE)
        match = next((s for s in shown if s.plan.name == name), None)
        if match is None:
            index = names.index(name) if name in names else len(names)
            style["color"] = vehicle_color(index)
        yaw = np.asarray(path.yaw, dtype=float)
        if yaw.size and np.all(np.isfinite(yaw)):
            yaw = np.unwrap(yaw)
            if match is not None and match.plan.yaw.size and np.isfinite(match.plan.yaw[0]):
                # Put the simulated heading on the same 2 pi branch as the plan.
                turns = np.round((match.plan.yaw[0] - yaw[0]) / (2 * math.pi))
                yaw = yaw + 2 * math.pi * turns
        ax_map.plot(path.x, path.y, gid=f"simulated:{name}", zorder=3.5, **style)
        ax_yaw.plot(path.t, np.degrees(yaw), gid=f"simulated:{name}", **style)

    limits = sorted(set(scenario.per_vehicle("max_steering")))
    for i, limit in enumerate(np.degrees(limits)):
        for sign in (1, -1):
            ax_steer.axhline(sign * limit, color="tab:red", linestyle=":", linewidth=1.2,
                             label="±max steering" if sign > 0 and i == 0 else None,
                             gid="steering_limit")

    ax_map.set_title("paths")
    ax_yaw.set_title("heading (yaw, CCW from +x)")
    ax_yaw.set_ylabel("yaw [deg]")
    ax_steer.set_title("steering (+ = left), linear between nodes")
    ax_steer.set_ylabel("steering [deg]")
    ax_steer.set_xlabel("time [s]")
    for ax in (ax_yaw, ax_steer):
        ax.grid(True, linewidth=0.4, alpha=0.5)
    ax_yaw.tick_params(labelbottom=True)
    ax_yaw.set_xlabel("time [s]")

    if shown:
        _style_legend(ax_map, world=True, simulated=bool(simulated), scenario=scenario)
        vehicle_handles = [
            Line2D([], [], color=vehicle_color(s.index), linewidth=2, label=s.plan.name)
            for s in shown
        ]
        ax_yaw.legend(handles=vehicle_handles + ([Line2D([], [], label="simulated",
                      **SIMULATED_STYLE)] if simulated else []), loc="best", fontsize=8)
        ax_steer.legend(loc="best", fontsize=8)
    else:
        _style_legend(ax_map, world=True, simulated=False, scenario=scenario)
        for ax in (ax_yaw, ax_steer):
            ax.text(0.5, 0.5, "no trajectory", transform=ax.transAxes, ha="center",
                    va="center", fontsize=12, color="0.4")

    fig.suptitle(_title(scenario, result, shown, simulated, title), fontsize=11,
                 color="black" if bool(getattr(result, "success", False)) else "tab:red")
    return fig


def _title(
    scenario: Scenario,
    result: Any,
    shown: Sequence[_Shown],
    simulated: Sequence[SimulatedPath],
    first_line: str | None,
) -> str:
    success = bool(getattr(result, "success", False))
    status = str(getattr(result, "status", "") or "unknown")
    if first_line is None:
        vehicles = ", ".join(scenario.vehicle_names)
        first_line = (
            f"{vehicles}: plan succeeded ({status})" if success
            else f"{vehicles}: PLAN FAILED, status {status}"
        )
    final_time = _finite_or_nan(getattr(result, "final_time", math.nan))
    if math.isnan(final_time) and shown:
        final_time = float(shown[0].plan.t[-1])
    nodes = getattr(result, "nodes", None)
    if nodes is None and shown:
        nodes = shown[0].plan.t.size
    deviation, clearance, source = _measured(
        scenario, shown, simulated, getattr(result, "checks", None)
    )
    tf_text = f"{final_time:.2f} s" if math.isfinite(final_time) else "n/a"
    parts = [
        f"tf = {tf_text}",
        f"N = {nodes if nodes is not None else 'n/a'}",
        f"max plan deviation = {_length(deviation)}",
        f"min obstacle clearance = {_length(clearance)}",
    ]
    suffix = "" if source == "simulated" or not shown else " (from the plan's checks)"
    if not scenario.obstacles:
        parts[-1] = "no obstacles"
    return first_line + "\n" + ", ".join(parts) + suffix
