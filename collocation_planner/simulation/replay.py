"""Replay planned steering through the kinematics with a real integrator, and check the result.

This is the paper's "system vs fmincon" comparison: integrate the vehicle equations from the
start pose with the planned steering, interpolated between nodes exactly as the
transcription assumed (linear for Hermite-Simpson; a Radau plan's steering stream,
:mod:`.steering_stream`), and measure how far the simulated path is from the planned one and
whether it still meets the goal, obstacle and separation requirements.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from collocation_planner.problem.dynamics import ros_rates
from collocation_planner.problem.scenario import Circle, Pose, Scenario, VehicleParams
from collocation_planner.simulation.result import PlanChecks
from collocation_planner.transcriptions.steering_stream import Piece
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = [
    "PlanChecks",
    "SimulatedPath",
    "arrival_spread",
    "arrival_time",
    "check_paths",
    "goal_distance",
    "inside_goal",
    "integrate_fleet",
    "integrate_intervals",
    "integrate_pieces",
    "integrate_rule",
    "integrate_steering",
    "max_deviation",
    "min_obstacle_clearance",
    "min_pair_separation",
    "simulate_plan",
]

#: A simulated end this far outside the goal circle still counts as inside [m]: the
#: integrator's own error is of this order, the planner's end point lies on the circle.
GOAL_TOLERANCE = 1e-6

#: Integrator tolerances: far below the 1e-3 m the checks resolve.
RELATIVE_TOLERANCE = 1e-10
ABSOLUTE_TOLERANCE = 1e-10


@dataclass(frozen=True)
class SimulatedPath:
    """A vehicle's integrated motion sampled at times ``t`` [s]: x, y [m], yaw [rad]."""

    name: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray


def integrate_fleet(
    starts: Sequence[Pose],
    node_times: np.ndarray,
    node_steering: np.ndarray,
    vehicle: VehicleParams,
    sample_times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate several vehicles that share command times, as one stacked system.

    Args:
        starts: initial pose of each vehicle.
        node_times: strictly increasing command times [s].
        node_steering: (vehicles, nodes) steering at those times [rad], + = left; linear
            in between, as the transcription assumes.
        vehicle: speed and wheelbase (one for all, or one per vehicle).
        sample_times: where to report the state [s], within [node_times[0], node_times[-1]].

    Returns:
        x [m], y [m], yaw [rad], each (vehicles, samples).
    """
    node_times = np.asarray(node_times, dtype=float)
    steering = np.atleast_2d(np.asarray(node_steering, dtype=float))
    sample_times = np.asarray(sample_times, dtype=float)
    count = len(starts)
    out = np.empty((3 * count, sample_times.size))
    state = np.ravel([[p.x, p.y, p.yaw] for p in starts]).astype(float)
    speed, wheelbase = vehicle.column("speed", count), vehicle.column("wheelbase", count)
    # The steering has a kink at every node; integrating node to node keeps the error
    # controller from stepping across one (and is 3x faster than one call over [0, tf]).
    for k in range(node_times.size - 1):
        t0, t1 = node_times[k], node_times[k + 1]
        last = k == node_times.size - 2
        inside = (sample_times >= t0) & ((sample_times <= t1) if last else (sample_times < t1))
        if t1 <= t0:
            out[:, inside] = state[:, None]
            continue
        u0 = steering[:, k]
        slope = (steering[:, k + 1] - u0) / (t1 - t0)

        def rhs(t: float, z: np.ndarray, u0=u0, slope=slope, t0=t0) -> np.ndarray:
            rates = np.empty_like(z)
            rates[0::3], rates[1::3], rates[2::3] = ros_rates(
                z[2::3], u0 + slope * (t - t0), speed, wheelbase
            )
            return rates

        solution = solve_ivp(
            rhs,
            (t0, t1),
            state,
            method="DOP853",
            rtol=RELATIVE_TOLERANCE,
            atol=ABSOLUTE_TOLERANCE,
            # An interval is short and smooth: try it in one step; the error control still
            # shortens the step where it must.
            first_step=t1 - t0,
            dense_output=bool(inside.any()),
        )
        if inside.any():
            out[:, inside] = solution.sol(sample_times[inside])
        state = solution.y[:, -1]
    if node_times.size == 1:
        out[:] = state[:, None]
    return out[0::3], out[1::3], out[2::3]


def integrate_rule(
    starts: Sequence[Pose],
    node_times: np.ndarray,
    node_steering: np.ndarray,
    rule: Any,
    vehicle: VehicleParams,
    sample_times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`integrate_fleet` for steering given by node times, values and a ``rule``:
    :func:`integrate_pieces` of ``rule.pieces(node_times, node_steering)`` (e.g.
    :class:`~.radau_plan.RadauSteering`). Returns x [m], y [m], yaw [rad], (vehicles,
    samples).
    """
    return integrate_pieces(starts, rule.pieces(node_times, node_steering), vehicle,
                            sample_times)


def integrate_pieces(
    starts: Sequence[Pose],
    pieces: Sequence[Piece],
    vehicle: VehicleParams,
    sample_times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate several vehicles from ``starts`` under steering given piece by piece.

    ``pieces`` are (start [s], end [s], steering of time [rad] per vehicle), consecutive and
    each smooth inside (:meth:`.steering_stream.SteeringStream.pieces`); every piece is one
    DOP853 call, so the error control never steps across a kink. Samples before the first
    piece hold the start. Returns x [m], y [m], yaw [rad], (vehicles, samples).
    """
    sample_times = np.asarray(sample_times, dtype=float)
    state = np.ravel([[p.x, p.y, p.yaw] for p in starts]).astype(float)
    out = np.tile(state[:, None], (1, sample_times.size))
    speed = vehicle.column("speed", len(starts))
    wheelbase = vehicle.column("wheelbase", len(starts))
    for t0, t1, steering in pieces:
        inside = (sample_times > t0) & (sample_times <= t1)
        if t1 <= t0:
            continue

        def rhs(t: float, z: np.ndarray, steering=steering) -> np.ndarray:
            rates = np.empty_like(z)
            rates[0::3], rates[1::3], rates[2::3] = ros_rates(
                z[2::3], steering(t), speed, wheelbase
            )
            return rates

        solution = solve_ivp(
            rhs, (t0, t1), state, method="DOP853", rtol=RELATIVE_TOLERANCE,
            atol=ABSOLUTE_TOLERANCE, dense_output=bool(inside.any()),
        )
        if inside.any():
            out[:, inside] = solution.sol(sample_times[inside])
        state = solution.y[:, -1]
    return out[0::3], out[1::3], out[2::3]


def integrate_steering(
    start: Pose,
    node_times: np.ndarray,
    node_steering: np.ndarray,
    vehicle: VehicleParams,
    sample_times: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate one vehicle from ``start``: :func:`integrate_fleet` for a single vehicle,
    ``node_steering`` of shape (nodes,); returns x [m], y [m], yaw [rad] at ``sample_times``.
    """
    x, y, yaw = integrate_fleet([start], node_times, node_steering, vehicle, sample_times)
    return x[0], y[0], yaw[0]


def integrate_intervals(
    starts: Sequence[Pose],
    node_times: np.ndarray,
    node_steering: np.ndarray,
    vehicle: VehicleParams,
    fractions: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`integrate_fleet` sampled at the same ``fractions`` of every interval, with all
    intervals integrated at once.

    The kinematics do not depend on position, and with steering linear in time the heading
    has a closed form, so the motion over each interval depends only on that interval's
    steering and its start heading; the start headings follow from the closed form. So every
    interval of every vehicle is one block of a single stacked system in normalised interval
    time, integrated by one DOP853 call (one call per interval costs ~0.3 ms of Python each,
    most of a plan's verification at large N), and the intervals are chained afterwards by
    adding up the position increments.

    Returns:
        x [m], y [m], yaw [rad], each (vehicles, intervals * len(fractions) + 1): the samples
        of interval 0 in ``fractions`` order, then interval 1, ..., then the final state.
    """
    node_times = np.asarray(node_times, dtype=float)
    steering = np.atleast_2d(np.asarray(node_steering, dtype=float))
    fractions = np.asarray(fractions, dtype=float)
    count, intervals = steering.shape[0], node_times.size - 1
    speed = vehicle.column("speed", count)[:, None]
    turn = speed / vehicle.column("wheelbase", count)[:, None]
    start = np.array([[p.x, p.y, p.yaw] for p in starts], dtype=float).reshape(count, 3)
    h = np.diff(node_times)[None, :]  # (1, intervals)
    u0, du = steering[:, :-1], np.diff(steering, axis=1)  # (vehicles, intervals)

    def heading_change(tau: np.ndarray | float) -> np.ndarray:
        # h V/L * integral_0^tau sin(u0 + du s) ds = h V/L tau sin(u0 + du tau/2) sinc(du tau/2)
        # (np.sinc(x) = sin(pi x) / (pi x)): no division by a vanishing du.
        return turn * h * tau * np.sin(u0 + 0.5 * du * tau) * np.sinc(0.5 * du * tau / np.pi)

    yaw_start = start[:, 2:3] + np.hstack(
        [np.zeros((count, 1)), np.cumsum(heading_change(1.0), axis=1)]
    )  # (vehicles, nodes)
    first_yaw = yaw_start[:, :-1]
    size = count * intervals

    def rhs(tau: float, _z: np.ndarray) -> np.ndarray:
        yaw = first_yaw + heading_change(tau)
        ground = h * speed * np.cos(u0 + du * tau)
        return np.concatenate([(ground * np.cos(yaw)).ravel(), (ground * np.sin(yaw)).ravel()])

    # solve_ivp's error norm is the RMS over all components; dividing the tolerances by the
    # square root of the number of blocks bounds every block's error as strictly as its own
    # integration at the nominal tolerances would.
    scale = math.sqrt(max(size, 1))
    solution = solve_ivp(
        rhs,
        (0.0, 1.0),
        np.zeros(2 * size),
        method="DOP853",
        rtol=max(RELATIVE_TOLERANCE / scale, 1e-13),
        atol=ABSOLUTE_TOLERANCE / scale,
        first_step=1.0,
        dense_output=True,
    )
    taus = np.append(fractions, 1.0)
    increments = solution.sol(taus).reshape(2, count, intervals, taus.size)
    # Position at every node: the start plus the full increments of the earlier intervals.
    ends = increments[:, :, :, -1]
    origin = start[:, :2].T[:, :, None]  # (2, vehicles, 1)
    node_xy = origin + np.concatenate(
        [np.zeros((2, count, 1)), np.cumsum(ends, axis=2)], axis=2
    )  # (2, vehicles, nodes)
    inner = node_xy[:, :, :-1, None] + increments[:, :, :, :-1]  # (2, vehicles, intervals, f)
    yaw_inner = first_yaw[:, :, None] + np.stack(
        [heading_change(tau) for tau in fractions], axis=2
    )
    x = np.hstack([inner[0].reshape(count, -1), node_xy[0, :, -1:]])
    y = np.hstack([inner[1].reshape(count, -1), node_xy[1, :, -1:]])
    yaw = np.hstack([yaw_inner.reshape(count, -1), yaw_start[:, -1:]])
    return x, y, yaw


def simulate_plan(
    scenario: Scenario, plans: Sequence[VehiclePlan], samples_per_interval: int = 20
) -> tuple[SimulatedPath, ...]:
    """Integrate every vehicle's planned steering; sample densely between nodes.

    The kinematics and tolerances of :func:`integrate_fleet`, with the heading in closed form
    and all intervals' positions in one stacked DOP853 system (see
    :func:`integrate_intervals`).
    """
    if not plans:
        return ()
    times = plans[0].dense_times(samples_per_interval)
    rule = getattr(plans[0], "steering_rule", None)
    if rule is not None:  # not linear steering: integrate the plan's own interpolant
        x, y, yaw = integrate_rule(
            scenario.starts[: len(plans)], plans[0].t,
            np.array([plan.steering for plan in plans]), rule, scenario.vehicle, times,
        )
        return tuple(
            SimulatedPath(plan.name, times, x[v], y[v], yaw[v]) for v, plan in enumerate(plans)
        )
    x, y, yaw = integrate_intervals(
        scenario.starts[: len(plans)],
        plans[0].t,
        np.array([plan.steering for plan in plans]),
        scenario.vehicle,
        np.arange(samples_per_interval) / samples_per_interval,
    )
    return tuple(
        SimulatedPath(plan.name, times, x[v], y[v], yaw[v]) for v, plan in enumerate(plans)
    )


def min_obstacle_clearance(
    x: np.ndarray, y: np.ndarray, obstacles: Sequence[Circle], t: np.ndarray | None = None,
) -> float:
    """Smallest distance [m] from the samples to any obstacle edge; inf with no obstacles.

    The edge is at the obstacle's ``radius`` (a scenario's ``obstacle_margin`` is not added).
    A moving obstacle is where it is at each sample's time ``t`` [s from plan time 0]
    (required when an obstacle moves).
    """
    x, y = np.asarray(x, dtype=float).ravel(), np.asarray(y, dtype=float).ravel()
    if not obstacles or x.size == 0:
        return math.inf
    circles = np.array([[o.x, o.y, o.radius, o.vx, o.vy] for o in obstacles], dtype=float)
    centre_x, centre_y = circles[:, 0][None, :], circles[:, 1][None, :]
    if np.any(circles[:, 3:] != 0.0):
        if t is None:
            raise ValueError("moving obstacles need the sample times t")
        times = np.asarray(t, dtype=float).ravel()[:, None]
        centre_x = centre_x + circles[:, 3][None, :] * times
        centre_y = centre_y + circles[:, 4][None, :] * times
    gaps = np.hypot(x[:, None] - centre_x, y[:, None] - centre_y) - circles[:, 2]
    return float(gaps.min())


def min_pair_separation(
    xa: np.ndarray, ya: np.ndarray, xb: np.ndarray, yb: np.ndarray,
    goal: Circle, release_radius: float,
) -> float:
    """Smallest distance [m] between two vehicles sampled at the same times, over the samples
    where both are at least ``release_radius`` [m] from the goal centre (the separation is
    released as soon as either is inside); inf if there is no such sample."""
    xa, ya, xb, yb = (np.asarray(a, dtype=float).ravel() for a in (xa, ya, xb, yb))
    applies = (np.hypot(xa - goal.x, ya - goal.y) >= release_radius) & (
        np.hypot(xb - goal.x, yb - goal.y) >= release_radius
    )
    if not applies.any():
        return math.inf
    return float(np.hypot(xa - xb, ya - yb)[applies].min())


def max_deviation(x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray) -> float:
    """Largest distance [m] between simulated (x, y) and planned (px, py) at the same times;
    NaN without samples."""
    gaps = np.hypot(np.asarray(x, dtype=float) - px, np.asarray(y, dtype=float) - py)
    return float(gaps.max()) if gaps.size else math.nan


def goal_distance(x: float | np.ndarray, y: float | np.ndarray, goal: Circle
                  ) -> float | np.ndarray:
    """Distance [m] from the point ``x``, ``y`` [m] to the centre of ``goal`` (elementwise
    for arrays); the one distance :func:`inside_goal` and every report use."""
    distance = np.hypot(np.asarray(x, dtype=float) - goal.x, np.asarray(y, dtype=float) - goal.y)
    return float(distance) if distance.ndim == 0 else distance


def inside_goal(x: float | np.ndarray, y: float | np.ndarray, goal: Circle
                ) -> bool | np.ndarray:
    """Whether the point ``x``, ``y`` [m] is inside ``goal``, as every check counts a vehicle
    in: its :func:`goal_distance` within :data:`GOAL_TOLERANCE` [m] of the circle
    (elementwise for arrays)."""
    inside = np.asarray(goal_distance(x, y, goal)) <= goal.radius + GOAL_TOLERANCE
    return bool(inside) if inside.ndim == 0 else inside


def arrival_time(t: np.ndarray, x: np.ndarray, y: np.ndarray, goal: Circle) -> float:
    """When a path first enters ``goal`` (:func:`inside_goal`) [s after ``t[0]``]; NaN if it
    never does. A vehicle that arrives early circles in the goal until tf."""
    inside = inside_goal(x, y, goal)
    return float(t[np.argmax(inside)] - t[0]) if inside.any() else math.nan


def arrival_spread(simulated: Sequence[SimulatedPath], goal: Circle) -> float:
    """The latest :func:`arrival_time` minus the earliest [s] (NaN if one never arrives)."""
    arrivals = np.array([arrival_time(p.t, p.x, p.y, goal) for p in simulated])
    return float(np.ptp(arrivals)) if arrivals.size else math.nan


def check_paths(
    scenario: Scenario,
    simulated: Sequence[SimulatedPath],
    plans: Sequence[VehiclePlan] | None = None,
) -> PlanChecks:
    """Goal, clearance, separation and plan-deviation checks of simulated paths.

    All paths must share their sample times (as :func:`simulate_plan` makes them).
    Without ``plans`` the deviation is reported as NaN.
    """
    goal = scenario.goal
    goal_reached = all(inside_goal(p.x[-1], p.y[-1], goal) for p in simulated)
    clearance = min(
        (min_obstacle_clearance(p.x, p.y, scenario.obstacles, p.t) for p in simulated),
        default=math.inf,
    )
    separation = min(
        (
            min_pair_separation(a.x, a.y, b.x, b.y, goal, scenario.separation_release_radius)
            for i, a in enumerate(simulated)
            for b in simulated[i + 1 :]
        ),
        default=math.inf,
    )
    deviation = math.nan
    if plans is not None:
        deviation = 0.0
        for v, (path, plan) in enumerate(zip(simulated, plans)):
            px, py, _ = plan.states_at(path.t, scenario.limits(v))
            deviation = max(deviation, max_deviation(path.x, path.y, px, py))
    return PlanChecks(goal_reached, clearance, separation, deviation)
