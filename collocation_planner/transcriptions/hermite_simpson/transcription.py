"""Hermite-Simpson transcription of the multi-vehicle minimum-time problem into one NLP.

The NLP is built once per *shape* (number of vehicles, obstacles and nodes) and solved many
times: everything that describes the world (start poses, goal, obstacles, separation, weights,
speed, wheelbase) enters as NLP parameters, so replanning after a pose, obstacle or goal
update costs one Ipopt solve and no symbolic work.

Decision variables (laid out by :class:`~.layout.DecisionLayout`): the shared final time tf,
the states (x, y, yaw) of every vehicle at nodes 1..N-1 (node 0 is the start pose, a
parameter), the steering at all N nodes and the state at every interval midpoint (the
"separated" Hermite-Simpson form: the midpoint is tied to the cubic by an equality instead of
being substituted, which keeps every clearance row a function of two variables and the
Lagrangian's Hessian sparse).

Per interval [t_i, t_i+1] of length h = tf / (N - 1), the state is the cubic that matches the
node states and their kinematic derivatives f_i, f_i+1; its midpoint is

    x_c = (x_i + x_i+1) / 2 + h / 8 (f_i - f_i+1)

(the seed paper writes x_c = (x_i + x_i+1) / 2, which is not the cubic's midpoint) and the
defect x_i+1 - x_i - h / 6 (f_i + 4 f(x_c, u_c) + f_i+1) must vanish, u_c being the mean of the
two node controls (linear control). Obstacle clearance and separation are required at every
node *and* at ``checks_per_interval`` points of the cubic inside every interval, because the
paper's node-only constraints let paths cut through obstacles between nodes.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

from collocation_planner.problem.dynamics import ros_rates
from collocation_planner.transcriptions.base import CollocationTranscription
from collocation_planner.transcriptions.layout import (
    DecisionLayout,
    ProblemShape,
    WorldParameters,
    problem_shape,
)
from collocation_planner.transcriptions.trajectory import hermite_basis

__all__ = [
    "DecisionLayout",
    "ProblemShape",
    "Transcription",
    "WorldParameters",
    "cubic_midpoint",
    "problem_shape",
    "simpson_defect",
]


def cubic_midpoint(q0: Any, q1: Any, dq0: Any, dq1: Any, h: Any) -> Any:
    """Value at the interval midpoint of the cubic through (q0, dq0) and (q1, dq1) [units of q].

    Works on NumPy arrays and CasADi expressions alike; ``h`` is the interval length [s].
    """
    return 0.5 * (q0 + q1) + h / 8 * (dq0 - dq1)


def simpson_defect(q0: Any, q1: Any, dq0: Any, dq_mid: Any, dq1: Any, h: Any) -> Any:
    """Hermite-Simpson defect: zero exactly when the cubic's midpoint slope equals
    ``dq_mid``, the dynamics evaluated at the cubic's midpoint state."""
    return q1 - q0 - h / 6 * (dq0 + 4 * dq_mid + dq1)

def _per_row(value: float | np.ndarray, rows: int) -> np.ndarray:
    """One value per vehicle as a (vehicles, 1) column, to broadcast over nodes."""
    return np.broadcast_to(np.asarray(value, dtype=float).reshape(-1), (rows,))[:, None]


class Transcription(CollocationTranscription):
    """The Hermite-Simpson NLP of one :class:`ProblemShape` and its Ipopt solver (the
    interface and the shared rows are :class:`~.transcription_base.CollocationTranscription`'s;
    the rows here are the cubic's: "defects", "midpoints" and, on a graded mesh, "turns")."""

    shape: ProblemShape

    def _step(self, final_time: ca.SX) -> ca.SX:
        """The time step the collocation equations scale with: one interval [s] (a row of
        N - 1 interval lengths on a graded mesh)."""
        if self.shape.mesh:
            return final_time * ca.DM(self.shape.interval_fractions).T
        return final_time / (self.shape.nodes - 1)

    def _per_point(self, half_chord: ca.SX) -> ca.SX:
        """``half_chord`` per clearance point: on a graded mesh a row per interval becomes a
        column per point, the end node of an interval taking the larger of the chords on
        either side of it (both ends of a chord need its margin)."""
        if not self.shape.mesh:
            return half_chord
        per_interval = ca.vec(half_chord)
        inner = self.shape.checks_per_interval
        rows = []
        for k in range(self.shape.nodes - 1):
            rows += [per_interval[k]] * inner
            after = per_interval[k + 1] if k + 2 < self.shape.nodes else per_interval[k]
            rows.append(ca.fmax(per_interval[k], after))
        return ca.vertcat(*rows)

    def _half_chord(self, speed: ca.SX, final_time: ca.SX) -> ca.SX:
        """Half the largest distance [m] covered between consecutive clearance points at
        ``speed`` [m/s] (the vehicle's V, plus an obstacle's speed for a moving one): the
        ground speed is at most V and the points are evenly spaced."""
        return speed * self._step(final_time) / (2 * (self.shape.checks_per_interval + 1))

    def _extra_blocks(
        self, decision: dict[str, ca.SX]
    ) -> list[tuple[str, ca.SX, float | np.ndarray, float | np.ndarray]]:
        """Rows a transcription adds after the separations (linear steering is within its
        limit wherever its nodes are): the heading changes over the bounded intervals of a
        graded mesh (:attr:`~.layout.ProblemShape.turn_bounds`), node to node, first node
        to midpoint and midpoint to end node, each within the bound (a yaw that swings out
        and back inside the interval shows at its midpoint)."""
        bounds = self.shape.turn_bounds
        if not bounds:
            return []
        # Interval 0 (the start turn) is never bounded, so both of an interval's nodes are
        # decision variables: states column k - 1 is node k.
        yaw = decision["states"][2::3, :]
        middle = decision["midpoints"][2::3, :]
        rows, limits = [], []
        for k, bound in enumerate(bounds):
            if math.isfinite(bound):
                rows += [yaw[:, k] - yaw[:, k - 1], middle[:, k] - yaw[:, k - 1],
                         yaw[:, k] - middle[:, k]]
                limits += [bound] * (3 * self.shape.vehicles)
        limit = np.array(limits)
        return [("turns", ca.vertcat(*rows), -limit, limit)]

    def _vehicle_rows(
        self, v: int, decision: dict[str, ca.SX], parameters: dict[str, ca.SX], h: ca.SX
    ) -> tuple[list[ca.SX], list[ca.SX], ca.SX, ca.SX]:
        """Vehicle ``v``'s (defects, midpoint ties, clearance point x, clearance point y).

        The defects and ties are one row vector per axis x, y, yaw over the intervals; the
        clearance points are per interval the checks inside it, then its end node.
        """
        states, midpoints = decision["states"], decision["midpoints"]
        speed, wheelbase = parameters["speed"][v], parameters["wheelbase"][v]
        start = parameters["starts"][3 * v : 3 * v + 3]
        px, py, pyaw = (ca.horzcat(start[axis], states[3 * v + axis, :]) for axis in range(3))
        u = decision["steering"][v, :]
        node_values = (px, py, pyaw)
        node_rates = ros_rates(pyaw, u, speed, wheelbase)
        mid = [midpoints[3 * v + axis, :] for axis in range(3)]
        ties = [
            qm - cubic_midpoint(q[:, :-1], q[:, 1:], dq[:, :-1], dq[:, 1:], h)
            for q, dq, qm in zip(node_values, node_rates, mid)
        ]
        mid_rates = ros_rates(mid[2], 0.5 * (u[:, :-1] + u[:, 1:]), speed, wheelbase)
        defects = [
            simpson_defect(q[:, :-1], q[:, 1:], dq[:, :-1], dqm, dq[:, 1:], h)
            for q, dq, dqm in zip(node_values, node_rates, mid_rates)
        ]
        fractions = self.shape.check_fractions
        basis = [np.array(b) for b in hermite_basis(fractions)]

        def cubic(q: ca.SX, dq: ca.SX, qm: ca.SX, j: int) -> ca.SX:
            if fractions[j] == 0.5:
                return qm  # the midpoint variable is the cubic there
            h00, h10, h01, h11 = (b[j] for b in basis)
            return h00 * q[:, :-1] + h10 * h * dq[:, :-1] + h01 * q[:, 1:] + h11 * h * dq[:, 1:]

        checks = range(len(fractions))
        rows_x = [cubic(px, node_rates[0], mid[0], j) for j in checks] + [px[:, 1:]]
        rows_y = [cubic(py, node_rates[1], mid[1], j) for j in checks] + [py[:, 1:]]
        # Column-major vec of (checks + 1, N - 1) keeps each interval's points in time order.
        return defects, ties, ca.vec(ca.vertcat(*rows_x)), ca.vec(ca.vertcat(*rows_y))

    def _constraint_labels(self) -> list[tuple[str, tuple[int, ...], float]]:
        """(kind, indices, time fraction of tf) for every row of g, to explain violations."""
        nv = self.shape.vehicles
        nodes = self.shape.node_fractions
        middles = 0.5 * (nodes[:-1] + nodes[1:])
        labels: list[tuple[str, tuple[int, ...], float]] = []
        for kind in ("defect", "midpoint"):
            for v in range(nv):
                for axis in ("x", "y", "yaw"):
                    labels += [
                        (f"{axis} {kind}", (v,), float(t)) for t in middles
                    ]
        labels += [("goal", (v,), 1.0) for v in range(nv)]
        for v in range(nv):
            for k in range(self.shape.obstacles):
                labels += [
                    ("obstacle", (v, k, j), f) for j, f in enumerate(self._point_times)
                ]
        points = len(self._point_times)
        pairs = self.shape.pairs
        labels += [("separation", pairs[i // points], float(self._point_times[i % points]))
                   for i in self.separation_index]
        for k, bound in enumerate(self.shape.turn_bounds):
            if math.isfinite(bound):  # rows as _extra_blocks: 3 kinds, each per vehicle
                labels += [("turn", (v,), float(middles[k])) for _ in range(3) for v in range(nv)]
        return labels

    def initial_point(
        self,
        final_time: float,
        x: np.ndarray,
        y: np.ndarray,
        yaw: np.ndarray,
        steering: np.ndarray,
        speed: float | np.ndarray,
        wheelbase: float | np.ndarray,
    ) -> np.ndarray:
        """Decision vector from node values, each (vehicles, nodes); node 0 states unused.

        The midpoint variables are set on the cubic through the nodes, with the node
        derivatives of the kinematics (``speed`` V [m/s], ``wheelbase`` L [m], one value or
        one per vehicle).
        """
        nv, n = self.shape.vehicles, self.shape.nodes
        nodes = [np.asarray(a, dtype=float).reshape(nv, n) for a in (x, y, yaw, steering)]
        rates = ros_rates(nodes[2], nodes[3], _per_row(speed, nv), _per_row(wheelbase, nv))
        h = final_time * self.shape.interval_fractions if self.shape.mesh else (
            final_time / (n - 1))
        mids = [
            cubic_midpoint(q[:, :-1], q[:, 1:], dq[:, :-1], dq[:, 1:], h)
            for q, dq in zip(nodes[:3], rates)
        ]
        return self.layout.pack(
            tf=final_time,
            states=np.stack([q[:, 1:] for q in nodes[:3]], axis=1).reshape(3 * nv, n - 1),
            steering=nodes[3],
            midpoints=np.stack(mids, axis=1).reshape(3 * nv, n - 1),
        )

    def bounds(self, max_steering: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx): tf >= 0.01 s, |steering| <= max_steering [rad], one value or one per
        vehicle."""
        column = np.broadcast_to(np.asarray(max_steering, dtype=float).reshape(-1),
                                 (self.shape.vehicles,))[:, None]
        lbx = self.layout.pack(tf=1e-2, states=-np.inf, steering=-column, midpoints=-np.inf)
        ubx = self.layout.pack(tf=np.inf, states=np.inf, steering=column, midpoints=np.inf)
        return lbx, ubx
