"""A Radau plan between its points: the interpolants the Radau transcription optimised.

The N = K d + 1 state points of a plan are the segment starts and each segment's d Radau
points. In segment k, covering (t[k d], t[(k + 1) d]]:

* the state is the degree-d Lagrange polynomial through the points t[k d], ..., t[(k + 1) d];
* the steering is the degree-(d - 1) Lagrange polynomial through the d Radau points
  t[k d + 1], ..., t[(k + 1) d] only; it may jump at a segment start, and ``steering[0]`` is
  segment 0's polynomial extended to t = 0.

:class:`RadauSteering` is that steering rule, and :class:`RadauVehiclePlan` a
:class:`~.trajectory.VehiclePlan` that evaluates both.

Replays (the planner's checks, :mod:`.simulate`, and the simulator node, :mod:`.world`)
integrate the steering as its stream (:meth:`RadauSteering.stream`,
:mod:`.steering_stream`): the polynomials' positions, rates and accelerations at the points,
quintic in between. That is exact for the steering polynomials of degree d - 1 <= 5 (d <= 6)
and, with each interval halved, within 3e-6 rad of them at d = 7 and 9; the jumps at segment
starts are blended over :data:`~.steering_stream.JUMP_WIDTH`. On the seed the replayed paths
stay within 1e-5 m of the exact polynomials' at every d from 2 to 9, 100 times less than the
plans' own deviation (scripts/stream_accuracy.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collocation_planner.problem.scenario import VehicleParams
from collocation_planner.transcriptions.radau.points import (
    lagrange_basis,
    radau_points,
    state_points,
)
from collocation_planner.transcriptions.steering_stream import JUMP_WIDTH, Piece, SteeringStream
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = ["RadauSteering", "RadauVehiclePlan"]


def _segments_of(node_times: np.ndarray, degree: int, times: np.ndarray) -> np.ndarray:
    """Segment index of each time: k for t in (t[k d], t[(k + 1) d]], 0 at and before t[0]."""
    starts = node_times[::degree]
    k = np.searchsorted(starts, times, side="left") - 1
    return np.clip(k, 0, starts.size - 2)


def _local_time(node_times: np.ndarray, degree: int, k: np.ndarray, times: np.ndarray):
    t0, t1 = node_times[k * degree], node_times[(k + 1) * degree]
    return (times - t0) / np.where(t1 > t0, t1 - t0, 1.0)


@dataclass(frozen=True)
class RadauSteering:
    """The Radau steering rule of degree d (see the module docstring)."""

    degree: int

    def evaluate(self, node_times: np.ndarray, values: np.ndarray, times: np.ndarray):
        """Steering [rad] at ``times`` [s] from the values (..., N) at ``node_times``."""
        node_times = np.asarray(node_times, dtype=float)
        values = np.asarray(values, dtype=float)
        times = np.atleast_1d(np.asarray(times, dtype=float))
        d = self.degree
        k = _segments_of(node_times, d, times)
        basis = lagrange_basis(radau_points(d), _local_time(node_times, d, k, times))
        index = k[:, None] * d + 1 + np.arange(d)[None, :]  # (times, d)
        return np.sum(basis * values[..., index], axis=-1)

    def stream(
        self, node_times: np.ndarray, values: np.ndarray, jump_width: float = JUMP_WIDTH
    ) -> SteeringStream:
        """The steering of the values (..., N) at ``node_times`` [s] as a quintic stream.

        Per segment: its start and its Radau points, each with the segment polynomial's
        value [rad], rate [rad/s] and acceleration [rad/s^2]; where two segments meet, the
        point at the shared time is replaced by one ``jump_width / 2`` [s] before it on the
        segment ending there and one as much after it on the segment starting there. Above
        d = 6 every interval is halved (its midpoint added): the quintics then stay within
        3e-6 rad of the polynomials (d = 7, 9 on the seed).
        """
        node_times = np.asarray(node_times, dtype=float)
        values = np.asarray(values, dtype=float)
        rows = values.reshape(-1, values.shape[-1])
        d = self.degree
        segments = (node_times.size - 1) // d
        inner = radau_points(d)[:-1]
        if d > 6:
            edges = np.concatenate([[0.0], radau_points(d)])
            inner = np.sort(np.concatenate([inner, 0.5 * (edges[:-1] + edges[1:])]))
        # Monomial coefficients in local time per segment: one small solve each.
        vandermonde = np.vander(radau_points(d), d, increasing=True)
        polynomial = np.polynomial.polynomial
        times, columns = [], []
        for k in range(segments):
            t0, t1 = node_times[k * d], node_times[(k + 1) * d]
            span = t1 - t0
            half = 0.5 * jump_width / span
            s = np.concatenate([[0.0 if k == 0 else half], inner,
                                [1.0 if k == segments - 1 else 1.0 - half]])
            c = np.linalg.solve(vandermonde, rows[:, k * d + 1 : (k + 1) * d + 1].T)
            columns.append(np.stack([
                polynomial.polyval(s, polynomial.polyder(c, order, axis=0)) / span**order
                for order in range(3)]))  # (3, rows, points)
            times.append(t0 + s * span)
        shape = (*values.shape[:-1], -1)
        position, rate, acceleration = (q.reshape(shape) for q in np.concatenate(columns, -1))
        return SteeringStream(np.concatenate(times), position, rate, acceleration)

    def pieces(self, node_times: np.ndarray, values: np.ndarray) -> list[Piece]:
        """The :meth:`stream`'s smooth pieces (start [s], end [s], steering of time [rad]
        per row of ``values``), which the replay integrates one by one."""
        return self.stream(node_times, values).pieces()


@dataclass(frozen=True)
class RadauVehiclePlan(VehiclePlan):
    """A :class:`~.trajectory.VehiclePlan` at the K d + 1 Radau state points.

    Attributes:
        degree: the state polynomial degree d (``steering_rule`` interpolates the steering).
    """

    degree: int = 3

    @property
    def steering_rule(self) -> RadauSteering:
        return RadauSteering(self.degree)

    @property
    def segments(self) -> int:
        return (self.t.size - 1) // self.degree

    def steering_stream(self) -> SteeringStream:
        """The steering as published and replayed (:meth:`RadauSteering.stream`)."""
        return self.steering_rule.stream(self.t, self.steering)

    def steering_at(self, times: np.ndarray) -> np.ndarray:
        """Steering [rad] at ``times`` [s] by the Radau rule, held outside [0, tf]."""
        times = np.clip(np.asarray(times, dtype=float), self.t[0], self.t[-1])
        return self.steering_rule.evaluate(self.t, self.steering, times)

    def states_at(
        self, times: np.ndarray, vehicle: VehicleParams
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x [m], y [m], yaw [rad] of the segments' state polynomials at ``times`` [s]
        (clipped to the plan's time span; ``vehicle`` is unused, kept for the interface)."""
        times = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), self.t[0], self.t[-1])
        d = self.degree
        k = _segments_of(self.t, d, times)
        basis = lagrange_basis(state_points(d), _local_time(self.t, d, k, times))
        index = k[:, None] * d + np.arange(d + 1)[None, :]
        x, y, yaw = (np.sum(basis * q[index], axis=-1) for q in (self.x, self.y, self.yaw))
        return x, y, yaw
