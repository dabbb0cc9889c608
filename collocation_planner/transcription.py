"""Hermite-Simpson transcription of the multi-vehicle minimum-time problem into one NLP.

The NLP is built once per *shape* (number of vehicles, obstacles and nodes) and solved many
times: everything that describes the world (start poses, goal, obstacles, separation, weights,
speed, wheelbase) enters as NLP parameters, so replanning after a pose, obstacle or goal
update costs one Ipopt solve and no symbolic work.

Decision variables: the shared final time tf, the states (x, y, yaw) of every vehicle at nodes
1..N-1 (node 0 is the start pose, a parameter), the steering at all N nodes and the state at
every interval midpoint (the "separated" Hermite-Simpson form: the midpoint is tied to the
cubic by an equality instead of being substituted, which keeps every clearance row a function
of two variables and the Lagrangian's Hessian sparse).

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

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from .constraints import clearance_constraints, objective, squared_distances
from .dynamics import ros_rates
from .trajectory import hermite_basis

__all__ = [
    "ProblemShape",
    "Transcription",
    "WorldParameters",
    "cubic_midpoint",
    "simpson_defect",
]


@dataclass(frozen=True)
class ProblemShape:
    """What fixes the NLP's structure; anything else is a parameter.

    Attributes:
        vehicles: number of vehicles.
        obstacles: obstacle slots per clearance point: each point is kept clear of this many
            obstacles, the nearest ones, assigned per solve (see
            :attr:`WorldParameters.obstacle_slots`). Obstacles far from a path cannot be
            active, and leaving them out keeps the NLP small and independent of how many
            obstacles the world holds.
        nodes: collocation nodes N.
        checks_per_interval: points inside each interval where clearances are enforced.
        penalty: include the inverse-square penalty term; it is a large expression (about
            half of the Lagrangian's Hessian), so it is only built when its weight is > 0.
    """

    vehicles: int
    obstacles: int
    nodes: int
    checks_per_interval: int = 1
    penalty: bool = False

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(itertools.combinations(range(self.vehicles), 2))

    @property
    def check_fractions(self) -> np.ndarray:
        """Normalised times inside an interval where clearances are enforced."""
        c = self.checks_per_interval
        return np.arange(1, c + 1) / (c + 1)

    @property
    def points(self) -> int:
        """Clearance points per vehicle: nodes 1..N-1 and the checks inside every interval."""
        return (self.nodes - 1) * (1 + self.checks_per_interval)


@dataclass(frozen=True)
class WorldParameters:
    """Numeric values of the NLP parameters for one solve (see :meth:`Transcription.pack`).

    Attributes:
        starts: (vehicles, 3) start x [m], y [m], yaw [rad].
        goal: goal centre x, y [m] and the radius the final positions must be within [m].
        obstacles: (obstacles, 3) centre x, y [m] and the radius to stay out of [m].
        obstacle_slots: (vehicles, points, slots) index into ``obstacles`` of the obstacle
            each slot of each clearance point is kept clear of.
        min_separation: centre distance every constrained pair must keep [m].
        separation_mask: (pairs, points) 1 where separation is enforced, 0 where released.
        speed: V [m/s].
        wheelbase: L [m].
        weights: time, goal, control, penalty weights.
        penalty_obstacle_radius: (obstacles,) radius below which the penalty starts [m].
    """

    def __post_init__(self) -> None:
        if self.obstacle_slots.size and (
            self.obstacle_slots.min() < 0 or self.obstacle_slots.max() >= len(self.obstacles)
        ):
            raise ValueError("obstacle_slots index an obstacle that does not exist")

    starts: np.ndarray
    goal: np.ndarray
    obstacles: np.ndarray
    obstacle_slots: np.ndarray
    min_separation: float
    separation_mask: np.ndarray
    speed: float
    wheelbase: float
    weights: np.ndarray
    penalty_obstacle_radius: np.ndarray


def cubic_midpoint(q0: Any, q1: Any, dq0: Any, dq1: Any, h: Any) -> Any:
    """Value at the interval midpoint of the cubic through (q0, dq0) and (q1, dq1) [units of q].

    Works on NumPy arrays and CasADi expressions alike; ``h`` is the interval length [s].
    """
    return 0.5 * (q0 + q1) + h / 8 * (dq0 - dq1)


def simpson_defect(q0: Any, q1: Any, dq0: Any, dq_mid: Any, dq1: Any, h: Any) -> Any:
    """Hermite-Simpson defect: zero exactly when the cubic's midpoint slope equals
    ``dq_mid``, the dynamics evaluated at the cubic's midpoint state."""
    return q1 - q0 - h / 6 * (dq0 + 4 * dq_mid + dq1)


class Transcription:
    """The symbolic NLP of one :class:`ProblemShape` and its Ipopt solver."""

    def __init__(
        self,
        shape: ProblemShape,
        solver_options: dict | None = None,
        on_iteration: Callable[[int, float, float], bool] | None = None,
    ) -> None:
        self.shape = shape
        nv, m, n = shape.vehicles, shape.obstacles, shape.nodes
        self._tf = ca.SX.sym("tf")
        self._states = ca.SX.sym("states", 3 * nv, n - 1)
        self._steering = ca.SX.sym("steering", nv, n)
        self._midpoints = ca.SX.sym("midpoints", 3 * nv, n - 1)
        z = ca.vertcat(
            self._tf, ca.vec(self._states), ca.vec(self._steering), ca.vec(self._midpoints)
        )

        p_starts = ca.SX.sym("starts", 3 * nv)
        p_goal = ca.SX.sym("goal", 3)
        # Per clearance point and slot: x, y, constraint radius, penalty radius.
        p_obstacles = ca.SX.sym("obstacle_slots", 4 * nv * m * shape.points)
        p_separation = ca.SX.sym("min_separation")
        p_mask = ca.SX.sym("separation_mask", len(shape.pairs) * shape.points)
        p_speed = ca.SX.sym("speed")
        p_wheelbase = ca.SX.sym("wheelbase")
        p_weights = ca.SX.sym("weights", 4)
        p = ca.vertcat(
            p_starts,
            p_goal,
            p_obstacles,
            p_separation,
            p_mask,
            p_speed,
            p_wheelbase,
            p_weights,
        )
        self._parameter_count = p.numel()

        h = self._tf / (n - 1)
        fractions = shape.check_fractions
        basis = [np.array(b) for b in hermite_basis(fractions)]
        defects, midpoint_ties = [], []
        points_x, points_y = [], []
        for v in range(nv):
            start = p_starts[3 * v : 3 * v + 3]
            px = ca.horzcat(start[0], self._states[3 * v, :])
            py = ca.horzcat(start[1], self._states[3 * v + 1, :])
            pyaw = ca.horzcat(start[2], self._states[3 * v + 2, :])
            u = self._steering[v, :]
            fx, fy, fyaw = ros_rates(pyaw, u, p_speed, p_wheelbase)
            node_values = (px, py, pyaw)
            node_rates = (fx, fy, fyaw)
            mid = [self._midpoints[3 * v + axis, :] for axis in range(3)]
            for q, dq, qm in zip(node_values, node_rates, mid):
                midpoint_ties.append(
                    qm - cubic_midpoint(q[:, :-1], q[:, 1:], dq[:, :-1], dq[:, 1:], h)
                )
            u_mid = 0.5 * (u[:, :-1] + u[:, 1:])
            fmid = ros_rates(mid[2], u_mid, p_speed, p_wheelbase)
            for q, dq, dqm in zip(node_values, node_rates, fmid):
                defects.append(
                    simpson_defect(q[:, :-1], q[:, 1:], dq[:, :-1], dqm, dq[:, 1:], h)
                )

            # Clearance points: node k (k >= 1), then the checks inside interval k-1..k.
            def cubic(q: ca.SX, dq: ca.SX, qm: ca.SX, j: int) -> ca.SX:
                if fractions[j] == 0.5:
                    return qm  # the midpoint variable is the cubic there
                h00, h10, h01, h11 = (b[j] for b in basis)
                return (
                    h00 * q[:, :-1] + h10 * h * dq[:, :-1] + h01 * q[:, 1:] + h11 * h * dq[:, 1:]
                )

            checks = range(len(fractions))
            rows_x = [cubic(px, fx, mid[0], j) for j in checks] + [px[:, 1:]]
            rows_y = [cubic(py, fy, mid[1], j) for j in checks] + [py[:, 1:]]
            # Column-major vec of (checks + 1, N - 1) keeps each interval's points in time order.
            points_x.append(ca.vec(ca.vertcat(*rows_x)))
            points_y.append(ca.vec(ca.vertcat(*rows_y)))
        self._point_times = np.concatenate(
            [(k + np.append(fractions, 1.0)) / (n - 1) for k in range(n - 1)]
        )

        slots = ca.reshape(p_obstacles, shape.points, 4 * nv * m) if m else None

        def slot(v: int, k: int, component: int) -> ca.SX:
            return slots[:, (v * m + k) * 4 + component]

        slot_centres = [[(slot(v, k, 0), slot(v, k, 1)) for k in range(m)] for v in range(nv)]
        slot_radii = [[slot(v, k, 2) for k in range(m)] for v in range(nv)]
        slot_penalty_radii = [[slot(v, k, 3) for k in range(m)] for v in range(nv)]
        clearances = squared_distances(points_x, points_y, slot_centres, shape.pairs)
        # The ground speed is at most V, so consecutive clearance points are at most this
        # far apart.
        half_chord = p_speed * h / (2 * (shape.checks_per_interval + 1))
        obstacle_rows, separation_rows = clearance_constraints(
            clearances, slot_radii, p_separation, p_mask, half_chord
        )
        final_x = ca.vertcat(*[self._states[3 * v, -1] for v in range(nv)])
        final_y = ca.vertcat(*[self._states[3 * v + 1, -1] for v in range(nv)])
        goal_gap = (final_x - p_goal[0]) ** 2 + (final_y - p_goal[1]) ** 2 - p_goal[2] ** 2
        cost = objective(
            self._tf, final_x, final_y, p_goal, self._steering,
            clearances if shape.penalty else None, slot_penalty_radii, p_separation, p_weights,
        )

        defect_vector = ca.vertcat(*[ca.vec(d) for d in defects])
        tie_vector = ca.vertcat(*[ca.vec(t) for t in midpoint_ties])
        blocks = [
            ("defects", defect_vector, 0.0, 0.0),
            ("midpoints", tie_vector, 0.0, 0.0),
            ("goal", goal_gap, -np.inf, 0.0),
            ("obstacles", obstacle_rows, 0.0, np.inf),
            ("separation", separation_rows, 0.0, np.inf),
        ]
        #: Rows of g by kind: "defects", "midpoints", "goal", "obstacles", "separation".
        self.rows: dict[str, slice] = {}
        offset = 0
        for name, block, _, _ in blocks:
            self.rows[name] = slice(offset, offset + block.numel())
            offset += block.numel()
        g = ca.vertcat(*[block for _, block, _, _ in blocks])
        self.lbg = np.concatenate([np.full(b.numel(), lo) for _, b, lo, _ in blocks])
        self.ubg = np.concatenate([np.full(b.numel(), hi) for _, b, _, hi in blocks])
        self._labels = self._constraint_labels()
        self._g_function = ca.Function("g", [z, p], [g])
        self.variable_count = z.numel()
        self.constraint_count = g.numel()

        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            **(solver_options or {}),
        }
        self._monitor = None
        if on_iteration is not None:
            self._monitor = _IterationMonitor(
                self.variable_count, self.constraint_count, self._parameter_count,
                self.lbg, self.ubg, on_iteration,
            )
            options["iteration_callback"] = self._monitor
        self.solver = ca.nlpsol(
            "collocation", "ipopt", {"x": z, "p": p, "f": cost, "g": g}, options
        )

    def solve(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        multipliers: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[dict, dict]:
        """One Ipopt solve: (solution dict with x, f, g, lam_x, lam_g; solver stats).

        ``multipliers`` (lam_x, lam_g) of a nearby solution make a warm start; without them
        the multipliers start at zero.
        """
        if self._monitor is not None:
            self._monitor.iteration = 0
        arguments = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": self.lbg, "ubg": self.ubg}
        if multipliers is not None:
            arguments["lam_x0"], arguments["lam_g0"] = multipliers
        solution = self.solver(**arguments)
        return solution, self.solver.stats()

    # -----------------------------------------------------------------------------------------

    def _constraint_labels(self) -> list[tuple[str, tuple[int, ...], float]]:
        """(kind, indices, time fraction of tf) for every row of g, to explain violations."""
        nv, n = self.shape.vehicles, self.shape.nodes
        labels: list[tuple[str, tuple[int, ...], float]] = []
        for kind in ("defect", "midpoint"):
            for v in range(nv):
                for axis in ("x", "y", "yaw"):
                    labels += [
                        (f"{axis} {kind}", (v,), (k + 0.5) / (n - 1)) for k in range(n - 1)
                    ]
        labels += [("goal", (v,), 1.0) for v in range(nv)]
        for v in range(nv):
            for k in range(self.shape.obstacles):
                labels += [
                    ("obstacle", (v, k, j), f) for j, f in enumerate(self._point_times)
                ]
        for a, b in self.shape.pairs:
            labels += [("separation", (a, b), f) for f in self._point_times]
        return labels

    def pack(self, world: WorldParameters) -> np.ndarray:
        """The NLP parameter vector for ``world``."""
        nv, m, points = self.shape.vehicles, self.shape.obstacles, self.shape.points
        per_obstacle = np.column_stack(
            [np.reshape(world.obstacles, (-1, 3)), world.penalty_obstacle_radius]
        )
        slot_values = np.zeros((points, 4 * nv * m))
        for v in range(nv):
            for k in range(m):
                columns = slice((v * m + k) * 4, (v * m + k) * 4 + 4)
                slot_values[:, columns] = per_obstacle[world.obstacle_slots[v, :, k]]
        return np.concatenate(
            [
                np.ravel(world.starts),
                np.ravel(world.goal),
                slot_values.ravel(order="F"),
                [world.min_separation],
                np.ravel(world.separation_mask),
                [world.speed, world.wheelbase],
                np.ravel(world.weights),
            ]
        ).astype(float)

    def point_times(self, final_time: float) -> np.ndarray:
        """Times [s] of the clearance points (separation mask columns)."""
        return self._point_times * final_time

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
        """Decision vector from node values, each (vehicles, nodes); node 0 states unused.

        The midpoint variables are set on the cubic through the nodes, with the node
        derivatives of the kinematics (``speed`` V [m/s], ``wheelbase`` L [m]).
        """
        nv, n = self.shape.vehicles, self.shape.nodes
        nodes = [np.asarray(a, dtype=float).reshape(nv, n) for a in (x, y, yaw, steering)]
        rates = ros_rates(nodes[2], nodes[3], speed, wheelbase)
        h = final_time / (n - 1)
        mids = [
            cubic_midpoint(q[:, :-1], q[:, 1:], dq[:, :-1], dq[:, 1:], h)
            for q, dq in zip(nodes[:3], rates)
        ]
        states = np.stack([q[:, 1:] for q in nodes[:3]], axis=1).reshape(3 * nv, n - 1)
        midpoints = np.stack(mids, axis=1).reshape(3 * nv, n - 1)
        return np.concatenate(
            [
                [final_time],
                states.ravel(order="F"),
                nodes[3].ravel(order="F"),
                midpoints.ravel(order="F"),
            ]
        )

    def unpack(
        self, z: np.ndarray, starts: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(tf [s], x, y, yaw, steering), each (vehicles, nodes), from a decision vector."""
        nv, n = self.shape.vehicles, self.shape.nodes
        z = np.asarray(z, dtype=float).ravel()
        states = z[1 : 1 + 3 * nv * (n - 1)].reshape(3 * nv, n - 1, order="F")
        first = 1 + 3 * nv * (n - 1)
        steering = z[first : first + nv * n].reshape(nv, n, order="F")
        starts = np.asarray(starts, dtype=float).reshape(nv, 3)
        node = [
            np.hstack([starts[:, axis : axis + 1], states[axis::3, :]]) for axis in range(3)
        ]
        return float(z[0]), node[0], node[1], node[2], steering

    def bounds(self, max_steering: float) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx): tf >= 0.01 s, |steering| <= max_steering [rad]."""
        nv, n = self.shape.vehicles, self.shape.nodes
        lbx = np.full(self.variable_count, -np.inf)
        ubx = np.full(self.variable_count, np.inf)
        lbx[0] = 1e-2
        steering = slice(1 + 3 * nv * (n - 1), 1 + 3 * nv * (n - 1) + nv * n)
        lbx[steering] = -max_steering
        ubx[steering] = max_steering
        return lbx, ubx

    def constraints(self, z: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The constraint vector g at ``z`` (defects first, one row per vehicle, axis and
        interval, in that order)."""
        return np.asarray(self._g_function(z, p)).ravel()

    def violations(
        self, z: np.ndarray, p: np.ndarray, final_time: float
    ) -> list[tuple[float, str, tuple[int, ...], float]]:
        """Violated constraints, worst first: (amount, kind, indices, time [s])."""
        g = self.constraints(z, p)
        amount = np.maximum(self.lbg - g, 0.0) + np.maximum(g - self.ubg, 0.0)
        worst = np.argsort(-amount)
        return [
            (float(amount[i]), *self._labels[i][:2], self._labels[i][2] * final_time)
            for i in worst
            if amount[i] > 1e-6
        ]


class _IterationMonitor(ca.Callback):
    """Ipopt iteration callback: reports (iteration, objective, infeasibility) and lets the
    caller stop the solve (cancel, time limit) by returning True."""

    def __init__(
        self, nx: int, ng: int, np_: int, lbg: np.ndarray, ubg: np.ndarray,
        on_iteration: Callable[[int, float, float], bool],
    ) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self._lbg, self._ubg = lbg, ubg
        self.on_iteration = on_iteration
        self.iteration = 0
        self.construct("iteration_monitor", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        size = self._sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(size, 1) if size else ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
        infeasibility = float(
            np.max(np.maximum(self._lbg - g, 0.0) + np.maximum(g - self._ubg, 0.0), initial=0.0)
        )
        objective = float(arg[ca.nlpsol_out().index("f")])
        stop = self.on_iteration(self.iteration, objective, infeasibility)
        self.iteration += 1
        return [1 if stop else 0]
