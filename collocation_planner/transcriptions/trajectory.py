"""A planned trajectory as the collocation method defines it between its nodes.

The transcription assumes cubic (Hermite) states and linear controls on every interval: the
cubic matches the node states and the node state derivatives given by the kinematics. This
module evaluates exactly that interpolant, so dense paths, constraint checks between nodes and
published ROS paths all show what the optimiser actually optimised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from collocation_planner.problem.dynamics import ros_rates
from collocation_planner.problem.scenario import VehicleParams
from collocation_planner.transcriptions.steering_stream import SteeringStream

__all__ = ["VehiclePlan", "hermite_basis"]


def hermite_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite basis (h00, h10, h01, h11) at normalised interval time ``s`` in [0, 1].

    ``p(s) = h00 p0 + h10 h v0 + h01 p1 + h11 h v1`` with interval length ``h``.
    """
    s2 = s * s
    s3 = s2 * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's plan at the collocation nodes.

    Attributes:
        name: vehicle name.
        t: node times from the plan start [s], shape (N,).
        x, y: node positions [m].
        yaw: node headings [rad], CCW from +x, continuous: the NLP's own, so two nodes
            may be more than pi apart (a loop between them).
        steering: node steering angles [rad], + = left.
    """

    name: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    steering: np.ndarray

    @property
    def final_time(self) -> float:
        return float(self.t[-1])

    def node_rates(self, vehicle: VehicleParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """State derivatives at the nodes [m/s, m/s, rad/s] from the kinematics."""
        return ros_rates(self.yaw, self.steering, vehicle.speed, vehicle.wheelbase)

    def steering_at(self, times: np.ndarray) -> np.ndarray:
        """Steering [rad] at ``times`` [s], linear between nodes, held outside [0, tf]."""
        return np.interp(times, self.t, self.steering)

    def steering_stream(self) -> SteeringStream:
        """The steering as published on ``/<vehicle>/steering``: the node values, linear in
        between, with :meth:`steering_rate` for information (:mod:`.steering_stream`)."""
        return SteeringStream(self.t, self.steering, self.steering_rate())

    def steering_rate(self) -> np.ndarray:
        """Steering rate at the nodes [rad/s]: the slope of the linear control, averaged at
        inner nodes where two intervals meet."""
        return np.gradient(self.steering, self.t)

    def states_at(
        self, times: np.ndarray, vehicle: VehicleParams
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """x [m], y [m], yaw [rad] of the collocation cubic at ``times`` [s] (clipped to the
        plan's time span)."""
        times = np.clip(np.asarray(times, dtype=float), self.t[0], self.t[-1])
        index = np.clip(np.searchsorted(self.t, times, side="right") - 1, 0, len(self.t) - 2)
        h = self.t[index + 1] - self.t[index]
        s = np.where(h > 0, (times - self.t[index]) / np.where(h > 0, h, 1.0), 0.0)
        h00, h10, h01, h11 = hermite_basis(s)
        rates = self.node_rates(vehicle)
        values = []
        for node_values, node_rates in zip((self.x, self.y, self.yaw), rates):
            values.append(
                h00 * node_values[index]
                + h10 * h * node_rates[index]
                + h01 * node_values[index + 1]
                + h11 * h * node_rates[index + 1]
            )
        return values[0], values[1], values[2]

    def dense_times(self, samples_per_interval: int) -> np.ndarray:
        """Node times with ``samples_per_interval - 1`` evenly spaced times inside each
        interval [s]."""
        fractions = np.arange(samples_per_interval) / samples_per_interval
        inner = self.t[:-1, None] + np.diff(self.t)[:, None] * fractions[None, :]
        return np.append(inner.ravel(), self.t[-1])
