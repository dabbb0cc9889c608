"""A steering stream and its interpolant: what the planner publishes on ``/<vehicle>/steering``
and what every replay integrates, the planner's own checks and the simulator node alike.

A stream is points ``(t_i, u_i)`` [s, rad], optionally with rates ``u'_i`` [rad/s] and
accelerations ``u''_i`` [rad/s^2]. Between consecutive points the steering is

* with accelerations (and rates): the quintic polynomial that matches position, rate and
  acceleration at both points, as ros2_control's joint_trajectory_controller interpolates
  such points. It reproduces every polynomial of degree <= 5 exactly, so a Radau stream of
  degree d <= 6 (steering polynomials of degree d - 1) carries its steering exactly
  (:meth:`.radau_plan.RadauSteering.stream`);
* otherwise: linear, the control Hermite-Simpson optimises. A Hermite-Simpson stream carries
  rates too (the averaged slopes at the points), for information only.

This module is the one implementation of that rule; the transcription-specific encodings
live with their plans (:meth:`.trajectory.VehiclePlan.steering_stream`,
:meth:`.radau_plan.RadauSteering.stream`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["JUMP_WIDTH", "Piece", "SteeringStream"]

#: A stream cannot jump (its times increase strictly; ROS consumers refuse equal times), so a
#: jump of the steering at time t_b is carried by two points t_b -/+ JUMP_WIDTH / 2, each on
#: its own side's polynomial, blended by the quintic in between [s]. Centred, the blend's
#: integral matches the jump's to first order: on the seed the replayed paths move by
#: < 1e-5 m. Twice the simulator's shortest accepted point spacing (1 ms), so that rounding
#: the times to nanoseconds cannot bring two points below it.
JUMP_WIDTH = 2e-3

#: (start [s], end [s], steering [rad] of time [s]): one smooth piece of a stream.
Piece = tuple[float, float, Callable[[float], np.ndarray]]


def _quintic_coefficients(
    h: float, p: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """(6, ...) monomial coefficients in s = (t - t0) / h of the quintic with positions p,
    rates v and accelerations a (each (2, ...): start, end) on an interval of length h."""
    p0, p1 = p
    v0, v1 = v[0] * h, v[1] * h
    a0, a1 = a[0] * h * h, a[1] * h * h
    dp = p1 - p0
    return np.array([
        p0, v0, 0.5 * a0,
        10.0 * dp - 6.0 * v0 - 4.0 * v1 - 1.5 * a0 + 0.5 * a1,
        -15.0 * dp + 8.0 * v0 + 7.0 * v1 + 1.5 * a0 - a1,
        6.0 * dp - 3.0 * v0 - 3.0 * v1 - 0.5 * a0 + 0.5 * a1,
    ])


@dataclass(frozen=True)
class SteeringStream:
    """Stream points (see the module docstring).

    Attributes:
        times: strictly increasing point times [s], shape (n,).
        positions: steering [rad], + = left, shape (..., n) (one row per vehicle of a fleet
            sharing the times).
        rates: steering rate [rad/s] at the points, like ``positions``, or None.
        accelerations: steering acceleration [rad/s^2], or None; with ``rates``, the stream
            is quintic between points, else linear.
    """

    times: np.ndarray
    positions: np.ndarray
    rates: np.ndarray | None = None
    accelerations: np.ndarray | None = None

    @property
    def quintic(self) -> bool:
        return self.rates is not None and self.accelerations is not None

    def _coefficients(self, i: int) -> np.ndarray:
        """(order + 1, ...) monomial coefficients of interval i in its normalised time."""
        h = float(self.times[i + 1] - self.times[i])
        pair = slice(i, i + 2)
        if self.rates is None or self.accelerations is None:
            p0, p1 = np.moveaxis(np.asarray(self.positions)[..., pair], -1, 0)
            return np.array([p0, p1 - p0])
        return _quintic_coefficients(
            h, *(np.moveaxis(q[..., pair], -1, 0)
                 for q in map(np.asarray, (self.positions, self.rates, self.accelerations))))

    def pieces(self, start: float | None = None, end: float | None = None) -> list[Piece]:
        """The stream between consecutive points, cut to [start, end] [s] (default: all of
        it); each piece is smooth, so an integrator may step across it, not across its
        ends."""
        t = np.asarray(self.times, dtype=float)
        lo = t[0] if start is None else max(start, t[0])
        hi = t[-1] if end is None else min(end, t[-1])
        out: list[Piece] = []
        for i in range(t.size - 1):
            a, b = max(t[i], lo), min(t[i + 1], hi)
            if b <= a:
                continue

            coefficients = self._coefficients(i)

            def steering(time: float, c=coefficients, t0=t[i],
                         span=t[i + 1] - t[i]) -> np.ndarray:
                s = (time - t0) / span
                result = c[-1].copy()
                for row in c[-2::-1]:
                    result = result * s + row
                return result

            out.append((float(a), float(b), steering))
        return out

    def at(self, times: np.ndarray) -> np.ndarray:
        """Steering [rad] at ``times`` [s], shape (..., len(times)); held outside the
        stream's span."""
        t = np.asarray(self.times, dtype=float)
        times = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), t[0], t[-1])
        index = np.clip(np.searchsorted(t, times, side="right") - 1, 0, t.size - 2)
        out = np.empty((*np.shape(self.positions)[:-1], times.size))
        for i in np.unique(index):
            chosen = index == i
            s = (times[chosen] - t[i]) / (t[i + 1] - t[i])
            c = self._coefficients(int(i))
            out[..., chosen] = sum(c[k][..., None] * s**k for k in range(c.shape[0]))
        return out
