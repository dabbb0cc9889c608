"""A Radau plan between its points: the interpolants the Radau transcription optimised.

The N = K d + 1 state points of a plan are the segment starts and each segment's d Radau
points. In segment k, covering (t[k d], t[(k + 1) d]]:

* the state is the degree-d Lagrange polynomial through the points t[k d], ..., t[(k + 1) d];
* the steering is the degree-(d - 1) Lagrange polynomial through the d Radau points
  t[k d + 1], ..., t[(k + 1) d] only; it may jump at a segment start, and ``steering[0]`` is
  segment 0's polynomial extended to t = 0.

:class:`RadauSteering` is that steering rule for the simulator (:mod:`.simulate`), and
:class:`RadauVehiclePlan` a :class:`~.trajectory.VehiclePlan` that evaluates both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .radau import lagrange_basis, radau_points, state_points
from .scenario import VehicleParams
from .trajectory import VehiclePlan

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

    def pieces(
        self, node_times: np.ndarray, values: np.ndarray
    ) -> list[tuple[float, float, Callable[[float], np.ndarray]]]:
        """(start [s], end [s], steering of time [rad] per row of ``values``) per segment:
        each piece is smooth, so an integrator may step across it but not across its ends."""
        node_times = np.asarray(node_times, dtype=float)
        values = np.atleast_2d(np.asarray(values, dtype=float))
        d = self.degree
        # Monomial coefficients in local time per segment: one small solve, then Horner.
        vandermonde = np.vander(radau_points(d), d, increasing=True)
        out = []
        for k in range((node_times.size - 1) // d):
            t0, t1 = node_times[k * d], node_times[(k + 1) * d]
            coefficients = np.linalg.solve(vandermonde, values[:, k * d + 1 : (k + 1) * d + 1].T)

            def steering(t: float, c=coefficients, t0=t0, span=t1 - t0) -> np.ndarray:
                s = (t - t0) / span
                result = c[-1].copy()
                for row in c[-2::-1]:
                    result = result * s + row
                return result

            out.append((float(t0), float(t1), steering))
        return out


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
