"""Radau IIA (Legendre-Gauss-Radau) transcription of the same minimum-time problem.

The horizon [0, tf] is split into K equal segments of length h = tf / K. In every segment the
state of each vehicle is the degree-d polynomial through the segment start and its d Radau
points (:mod:`.radau`); neighbouring segments share their boundary point, so the states are
continuous. The kinematics hold at the d Radau points: ``D @ q = h f(q(c_i), u(c_i))``. The
steering is a variable at each Radau point only, interpolated by degree d - 1 in a segment
(:class:`~.radau_plan.RadauSteering`), which is what the simulation replays.

Everything else is every method's (:class:`~.transcription_base.CollocationTranscription`, whose
assembly this class reuses): tf shared and free, the same cost, start pose, steering limit,
goal circle, obstacle slots and separations. Clearance holds at every state point and at
``checks_per_interval`` points of the state polynomial between consecutive state points; as
the Radau points are not evenly spaced, each point's chord margin is half the longest
distance a vehicle can cover to either neighbouring point (ground speed at most V), so that
no straight chord between two points can cut an obstacle circle.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from collocation_planner.problem.dynamics import ros_rates
from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.transcriptions.base import CollocationTranscription
from collocation_planner.transcriptions.layout import DecisionLayout, TranscriptionShape
from collocation_planner.transcriptions.radau.plan import RadauVehiclePlan
from collocation_planner.transcriptions.radau.points import (
    differentiation_matrix,
    interpolation_matrix,
    lagrange_basis,
    radau_points,
    state_points,
)

__all__ = ["RadauLayout", "RadauShape", "RadauTranscription", "radau_shape"]


@dataclass(frozen=True)
class RadauLayout(DecisionLayout):
    """Where the Radau decision variables sit in ``z = [tf, vec(states), vec(steering)]``.

    * ``tf``: the shared final time [s], (1, 1);
    * ``states``: (3 * vehicles, N - 1) x [m], y [m], yaw [rad] per vehicle at state points
      1..N-1 (point 0 is the start pose, a parameter);
    * ``steering``: (vehicles, N - 1) steering [rad] at the Radau points, which are the
      state points 1..N-1.

    ``pack`` is the base class's (it fills the blocks of :attr:`shapes`; there are no
    midpoints to give).
    """

    degree: int = 3

    @property
    def shapes(self) -> dict[str, tuple[int, int]]:
        nv, n = self.vehicles, self.nodes
        return {"tf": (1, 1), "states": (3 * nv, n - 1), "steering": (nv, n - 1)}

    def node_values(
        self, z: np.ndarray, starts: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(tf [s], x, y, yaw, steering), each (vehicles, N); the steering at point 0 is
        segment 0's steering polynomial at its start."""
        tf, x, y, yaw, steering = super().node_values(z, starts)
        first = steering[:, : self.degree] @ _steering_at_start(self.degree)
        return tf, x, y, yaw, np.hstack([first[:, None], steering])


def _steering_at_start(degree: int) -> np.ndarray:
    """(d,) weights of the Radau-point steering giving its polynomial's value at s = 0."""
    return lagrange_basis(radau_points(degree), np.array([0.0]))[0]


def _steering_checks(degree: int) -> np.ndarray:
    """Normalised segment times where the steering limit is checked between the Radau
    points: the segment start and the midpoint of every gap between Radau points."""
    points = radau_points(degree)
    return np.concatenate([[0.0], 0.5 * (points[:-1] + points[1:])])


@dataclass(frozen=True)
class RadauShape(TranscriptionShape):
    """What fixes the Radau NLP's structure (the counterpart of
    :class:`~.layout.ProblemShape`): vehicles, obstacle slots, K segments of degree d,
    clearance checks between consecutive state points, whether the penalty is built, and
    the segment boundaries as fractions of tf (``breaks``, K + 1 increasing values from 0 to
    1; even when empty)."""

    vehicles: int
    obstacles: int
    segments: int
    degree: int
    checks_per_interval: int = 1
    penalty: bool = False
    breaks: tuple[float, ...] = ()

    method: ClassVar[str] = "radau"

    def sizes(self) -> dict[str, Any]:
        """K segments of degree d."""
        return {"method": self.method, "segments": self.segments, "degree": self.degree}

    @property
    def boundaries(self) -> np.ndarray:
        """The K + 1 segment boundaries as fractions of tf."""
        if self.breaks:
            return np.asarray(self.breaks, dtype=float)
        return np.linspace(0.0, 1.0, self.segments + 1)

    @property
    def widths(self) -> np.ndarray:
        """(K,) segment lengths as fractions of tf."""
        return np.diff(self.boundaries)

    @property
    def nodes(self) -> int:
        """State points per vehicle: K d + 1."""
        return self.segments * self.degree + 1

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(itertools.combinations(range(self.vehicles), 2))

    @property
    def node_fractions(self) -> np.ndarray:
        """Times of the state points as fractions of tf."""
        local, b = state_points(self.degree)[1:], self.boundaries
        return np.concatenate([[0.0], *(b[k] + local * (b[k + 1] - b[k])
                                        for k in range(self.segments))])

    @property
    def check_fractions(self) -> np.ndarray:
        """Fractions of the gap between consecutive state points where clearances are
        checked."""
        c = self.checks_per_interval
        return np.arange(1, c + 1) / (c + 1)

    @property
    def points(self) -> int:
        """Clearance points per vehicle: state points 1..N-1 and the checks between them."""
        return (self.nodes - 1) * (1 + self.checks_per_interval)

    def _local_points(self) -> np.ndarray:
        """Normalised segment times of a segment's clearance points, in row order."""
        nodes, inner = state_points(self.degree), self.check_fractions
        return np.concatenate(
            [nodes[i] + np.append(inner, 1.0) * (nodes[i + 1] - nodes[i])
             for i in range(self.degree)]
        )

    @property
    def point_fractions(self) -> np.ndarray:
        """Times of the clearance points as fractions of tf, in row order: per gap between
        state points the checks inside it, then its end point."""
        local, b = self._local_points(), self.boundaries
        return np.concatenate([b[k] + local * (b[k + 1] - b[k]) for k in range(self.segments)])

    @property
    def chord_fractions(self) -> np.ndarray:
        """Per clearance point, the longer of the time gaps to its neighbours (the start
        before the first) as a fraction of tf."""
        gaps = np.diff(np.concatenate([[0.0], self.point_fractions]))
        return np.maximum(gaps, np.append(gaps[1:], 0.0))

    @property
    def layout(self) -> RadauLayout:
        return RadauLayout(self.vehicles, self.nodes, self.degree)


def radau_shape(
    scenario: Scenario, segments: int, degree: int, checks_per_interval: int = 1,
    breaks: tuple[float, ...] = (), tuning: Tuning = DEFAULT_TUNING,
) -> RadauShape:
    """The Radau NLP shape for ``scenario`` with K = ``segments``, d = ``degree`` and the
    segment ``breaks`` (fractions of tf; even when empty)."""
    return RadauShape(
        scenario.vehicle_count,
        min(len(scenario.obstacles), tuning.obstacle_slots),
        segments,
        degree,
        checks_per_interval,
        penalty=scenario.weights.penalty > 0.0,
        breaks=tuple(float(b) for b in breaks),
    )


class RadauTranscription(CollocationTranscription):
    """The symbolic Radau NLP of one :class:`RadauShape` and its Ipopt solver.

    The interface of :class:`~.transcription_base.CollocationTranscription` (rows "defects",
    "goal", "obstacles", "separation", "steering"; an empty "midpoints"), so the planner's
    warm starts, active sets and verification work on either.
    """

    method = "radau"
    shape: RadauShape

    def _step(self, final_time: ca.SX) -> ca.SX:
        """tf [s]: each segment's collocation equations scale with its share of it."""
        return final_time

    def _half_chord(self, speed: ca.SX, final_time: ca.SX) -> ca.SX:
        """Per clearance point, half the largest distance [m] to a neighbouring point."""
        return speed * final_time / 2 * ca.DM(self.shape.chord_fractions)

    def _extra_blocks(self, decision: dict[str, ca.SX]) -> list[tuple[str, ca.SX, float, float]]:
        """The steering polynomial at each segment start and between its Radau points: the
        limit binds along the interpolant the replay follows, not only at the points (a
        waiting vehicle's free steering otherwise swings past it between them). Bounds are
        set by :meth:`bounds`, as the limit is not an NLP parameter."""
        d = self.shape.degree
        if d < 2:  # piecewise-constant steering is its Radau-point values
            return [("steering", ca.SX(0, 1), -np.inf, np.inf)]
        weights = ca.DM(lagrange_basis(radau_points(d), _steering_checks(d)).T)  # (d, d)
        u = decision["steering"]
        rows = [ca.vec((u[:, k * d : (k + 1) * d] @ weights).T)
                for k in range(self.shape.segments)]
        return [("steering", ca.vertcat(*rows), -np.inf, np.inf)]

    def _vehicle_rows(
        self, v: int, decision: dict[str, ca.SX], parameters: dict[str, ca.SX], h: ca.SX
    ) -> tuple[list[ca.SX], list[ca.SX], ca.SX, ca.SX]:
        """Vehicle ``v``'s (defects per axis, no ties, clearance point x, y columns)."""
        shape, d = self.shape, self.shape.degree
        states = decision["states"]
        start = parameters["starts"][3 * v : 3 * v + 3]
        q = [ca.horzcat(start[axis], states[3 * v + axis, :]) for axis in range(3)]
        u = decision["steering"][v, :]
        rates = ros_rates(q[2][:, 1:], u, parameters["speed"][v], parameters["wheelbase"][v])
        derivative = ca.DM(differentiation_matrix(d).T)  # (d + 1, d)
        to_points = ca.DM(interpolation_matrix(d, shape._local_points()).T)
        defects, points = [], []
        for axis in range(3):
            rows = []
            for k in range(shape.segments):
                segment = q[axis][:, k * d : (k + 1) * d + 1]
                step = h * float(shape.widths[k])
                rows.append(segment @ derivative - step * rates[axis][:, k * d : (k + 1) * d])
                if axis < 2:
                    points.append(segment @ to_points)
            defects.append(ca.horzcat(*rows))
        count = shape.segments
        return defects, [], ca.vec(ca.horzcat(*points[:count])), ca.vec(
            ca.horzcat(*points[count:])
        )

    def _constraint_labels(self) -> list[tuple[str, tuple[int, ...], float]]:
        """(kind, indices, time fraction of tf) for every row of g."""
        nv, fractions = self.shape.vehicles, self.shape.node_fractions[1:]
        labels: list[tuple[str, tuple[int, ...], float]] = []
        for v in range(nv):
            for axis in ("x", "y", "yaw"):
                labels += [(f"{axis} defect", (v,), f) for f in fractions]
        labels += [("goal", (v,), 1.0) for v in range(nv)]
        for v in range(nv):
            for k in range(self.shape.obstacles):
                labels += [("obstacle", (v, k, j), f) for j, f in enumerate(self._point_times)]
        for a, b in self.shape.pairs:
            labels += [("separation", (a, b), f) for f in self._point_times]
        if self.shape.degree > 1:
            b, between = self.shape.boundaries, _steering_checks(self.shape.degree)
            for k in range(self.shape.segments):
                times = b[k] + between * (b[k + 1] - b[k])
                labels += [("steering", (v,), f) for v in range(nv) for f in times]
        return labels

    def node_times(self, final_time: float) -> np.ndarray:
        """Times [s] of the N state points."""
        return self.shape.node_fractions * final_time

    def initial_point(
        self,
        final_time: float,
        x: np.ndarray,
        y: np.ndarray,
        yaw: np.ndarray,
        steering: np.ndarray,
        speed: float,
        wheelbase: float,
    ) -> np.ndarray:
        """Decision vector from values at the state points, each (vehicles, N); point 0's
        states and steering are unused (``speed``, ``wheelbase`` too: no midpoints)."""
        nv, n = self.shape.vehicles, self.shape.nodes
        nodes = [np.asarray(a, dtype=float).reshape(nv, n) for a in (x, y, yaw, steering)]
        return self.layout.pack(
            tf=final_time,
            states=np.stack([q[:, 1:] for q in nodes[:3]], axis=1).reshape(3 * nv, n - 1),
            steering=nodes[3][:, 1:],
        )

    def bounds(self, max_steering: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx): tf >= 0.01 s, |steering| <= max_steering [rad] (one value, or one per
        vehicle) at the Radau points; also sets the bounds of the "steering" rows (the limit
        between the points)."""
        nv, segments = self.shape.vehicles, self.shape.segments
        limit = np.broadcast_to(np.asarray(max_steering, dtype=float).reshape(-1), (nv,))
        rows = self.rows["steering"]
        if rows.stop > rows.start:  # per segment, each vehicle's checks in turn
            checks = (rows.stop - rows.start) // (segments * nv)
            self.lbg[rows] = -np.tile(np.repeat(limit, checks), segments)
            self.ubg[rows] = np.tile(np.repeat(limit, checks), segments)
        column = limit[:, None]
        lbx = self.layout.pack(tf=1e-2, states=-np.inf, steering=-column)
        ubx = self.layout.pack(tf=np.inf, states=np.inf, steering=column)
        return lbx, ubx

    def vehicle_plans(self, scenario: Scenario, z: np.ndarray) -> tuple[RadauVehiclePlan, ...]:
        """The state-point trajectories of ``z``, named after the scenario's vehicles."""
        starts = np.array([[p.x, p.y, p.yaw] for p in scenario.starts])
        tf, x, y, yaw, steering = self.layout.node_values(z, starts)
        t = self.node_times(tf)
        return tuple(
            RadauVehiclePlan(name, t, x[v], y[v], yaw[v], steering[v],
                             degree=self.shape.degree)
            for v, name in enumerate(scenario.vehicle_names)
        )
