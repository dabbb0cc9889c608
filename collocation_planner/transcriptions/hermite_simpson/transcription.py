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

import contextlib
import math
from collections.abc import Callable, Iterator
from typing import Any

import casadi as ca
import numpy as np

from collocation_planner.problem.dynamics import ros_rates
from collocation_planner.transcriptions.constraints import (
    Clearances,
    clearance_constraints,
    objective,
    squared_distances,
)
from collocation_planner.transcriptions.ipopt_monitor import IterationMonitor
from collocation_planner.transcriptions.layout import (
    PROXIMAL_WEIGHT,
    SLOT_VALUES,
    DecisionLayout,
    ProblemShape,
    WorldParameters,
    pack_parameters,
    parameter_sizes,
    parameter_slice,
    problem_shape,
)
from collocation_planner.transcriptions.nlp_cache import DERIVATIVES, NlpCache, NlpSizes, cache_key
from collocation_planner.transcriptions.separation_derivatives import incidence, nlp_derivatives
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


class Transcription:
    """The symbolic NLP of one :class:`ProblemShape` and its Ipopt solver.

    Attributes:
        shape: the problem shape.
        layout: where each variable sits in the decision vector.
        rows: rows of g by kind: "defects", "midpoints", "goal", "obstacles", "separation".
        lbg, ubg: bounds of g.
        variable_count, constraint_count: sizes of z and g.
        from_cache: whether the solver's derivatives came from ``cache`` (:mod:`.nlp_cache`).

    With a ``cache``, the derivative functions Ipopt needs are loaded from it when it holds
    this NLP (most of a cold build, :mod:`.nlp_cache`), else generated; freshly generated
    ones are left in :attr:`unsaved` for the caller to store (:meth:`save_derivatives`).
    """

    def __init__(
        self,
        shape: ProblemShape,
        solver_options: dict | None = None,
        on_iteration: Callable[[int, float, float], bool] | None = None,
        cache: NlpCache | None = None,
        cold_options: dict | None = None,
        warm_options: dict | None = None,
        proximal_weight: float = PROXIMAL_WEIGHT,
    ) -> None:
        self.shape = shape
        self.layout = shape.layout
        decision = {name: ca.SX.sym(name, *size) for name, size in self.layout.shapes.items()}
        z = ca.vertcat(*(ca.vec(block) for block in decision.values()))
        parameters = {name: ca.SX.sym(name, size)
                      for name, size in parameter_sizes(shape).items()}
        p = ca.vertcat(*parameters.values())
        self._point_times = shape.point_fractions

        h = self._step(decision["tf"])
        defects, ties, points_x, points_y = [], [], [], []
        for v in range(shape.vehicles):
            vehicle = self._vehicle_rows(v, decision, parameters, h)
            defects += vehicle[0]
            ties += vehicle[1]
            points_x.append(vehicle[2])
            points_y.append(vehicle[3])
        clearances, slot_radii, penalty_radii, slot_speeds = self._clearances(
            points_x, points_y, parameters["obstacle_slots"], decision["tf"]
        )
        # Between two points the vehicle moves at most its speed and the obstacle at its own,
        # so the chord margin grows with their sum.
        unit_chord = self._per_point(self._half_chord(1.0, decision["tf"]))
        half_chords = [
            [(parameters["speed"][v] + speed) * unit_chord for speed in slot_speeds[v]]
            for v in range(shape.vehicles)
        ]
        # Which cells of the (pairs, points) grid have a separation row, as flat indices.
        self.separation_points = self._separation_columns()
        watched = getattr(shape, "watched_pairs", ())
        self.separation_index = np.array(watched, dtype=int) if watched else (
            np.arange(len(shape.pairs))[:, None] * shape.points + self.separation_points
        ).ravel()
        obstacle_rows, separation_rows = clearance_constraints(
            clearances, slot_radii, parameters["min_separation"],
            parameters["separation_mask"], half_chords, self.separation_index,
        )
        states, goal = decision["states"], parameters["goal"]
        final_x = ca.vertcat(*[states[3 * v, -1] for v in range(shape.vehicles)])
        final_y = ca.vertcat(*[states[3 * v + 1, -1] for v in range(shape.vehicles)])
        goal_gap = (final_x - goal[0]) ** 2 + (final_y - goal[1]) ** 2 - goal[2] ** 2
        cost = objective(
            decision["tf"], final_x, final_y, goal, decision["steering"],
            clearances if shape.penalty else None, penalty_radii,
            parameters["min_separation"], parameters["weights"],
        )
        self._reference = None  # where steering_reference sits in p
        #: Weight [1/rad^2] of a proximal shape's tie-break in the next solves (0: the
        #: scenario's own cost, for a solve the tie-break held back; always 0 without it).
        self.proximal_weight = proximal_weight if getattr(shape, "proximal", False) else 0.0
        # (reference steering, weight) of the last solve's tie-break, to take it out of
        # every objective handed back.
        self._tie_break: tuple[np.ndarray, float] | None = None
        if getattr(shape, "proximal", False):
            reference = ca.reshape(parameters["steering_reference"], *decision["steering"].shape)
            cost += parameters["proximal_weight"] * ca.sumsqr(decision["steering"] - reference)
            self._reference = parameter_slice(shape, "steering_reference")
            self._weight = parameter_slice(shape, "proximal_weight")
        g = self._constraint_blocks(
            [
                ("defects", ca.vertcat(*[ca.vec(d) for d in defects]), 0.0, 0.0),
                ("midpoints", ca.vertcat(*[ca.vec(t) for t in ties]), 0.0, 0.0),
                ("goal", goal_gap, -np.inf, 0.0),
                ("obstacles", obstacle_rows, 0.0, np.inf),
                ("separation", separation_rows, 0.0, np.inf),
                *self._extra_blocks(decision),
            ]
        )
        self._labels = self._constraint_labels()
        self._g_function = ca.Function("g", [z, p], [g])
        self.variable_count = z.numel()
        self.constraint_count = g.numel()
        nlp = {"x": z, "p": p, "f": cost, "g": g}
        self._solver, self._monitor = self._build_solver(
            nlp, p.numel(), solver_options, on_iteration, cache,
            self._closed_form(parameters["separation_mask"]),
        )
        # Ipopt fixes its options when built: solves that want others get a solver of their
        # own, built on first use from the same NLP and derivative functions (cheap).
        self._variant_options = {"cold": cold_options, "warm": warm_options}
        self._variants: dict[str, ca.Function] = {}

    def _closed_form(self, separation_mask: ca.SX) -> tuple[ca.DM, ca.DM, ca.SX] | None:
        """(E_x, E_y, mask) of the separation rows whose derivatives are built in closed form
        (:mod:`.separation_derivatives`): a shape's rows at the nodes only; else None."""
        if not getattr(self.shape, "separation_at_nodes", False) or not self.separation_index.size:
            return None
        e_x, e_y = incidence(self.shape, self.separation_index)
        return e_x, e_y, separation_mask[[int(i) for i in self.separation_index]]

    def _separation_columns(self) -> np.ndarray:
        """The clearance points (columns of the pair-major (pairs, points) grid) where every
        pair gets a separation row: every point, or the nodes only
        (:attr:`~.layout.ProblemShape.separation_at_nodes`; a node ends each interval's
        points)."""
        shape = self.shape
        if getattr(shape, "separation_at_nodes", False):
            stride = shape.checks_per_interval + 1
            return np.arange(stride - 1, shape.points, stride)
        return np.arange(shape.points)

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
        if not getattr(self.shape, "mesh", ()):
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

    def _clearances(
        self, points_x: list[ca.SX], points_y: list[ca.SX], obstacle_slots: ca.SX,
        final_time: ca.SX,
    ) -> tuple[Clearances, list[list[ca.SX]], list[list[ca.SX]], list[list[ca.SX]]]:
        """(squared distances, constraint radii, penalty radii, obstacle speeds [m/s]) of
        every point and slot; a moving obstacle is where it is at the point's time, a
        function of the free final time."""
        nv, m = self.shape.vehicles, self.shape.obstacles
        slots = (ca.reshape(obstacle_slots, self.shape.points, SLOT_VALUES * nv * m)
                 if m else None)
        times = ca.DM(self._point_times) * final_time

        def slot(v: int, k: int, component: int) -> ca.SX:
            return slots[:, (v * m + k) * SLOT_VALUES + component]

        centres = [[(slot(v, k, 0) + slot(v, k, 2) * times, slot(v, k, 1) + slot(v, k, 3) * times)
                    for k in range(m)] for v in range(nv)]
        radii = [[slot(v, k, 4) for k in range(m)] for v in range(nv)]
        penalty_radii = [[slot(v, k, 5) for k in range(m)] for v in range(nv)]
        speeds = [[slot(v, k, 6) for k in range(m)] for v in range(nv)]
        clearances = squared_distances(points_x, points_y, centres, self.shape.pairs)
        return clearances, radii, penalty_radii, speeds

    def _constraint_blocks(self, blocks: list[tuple[str, ca.SX, float, float]]) -> ca.SX:
        """g from its named blocks (name, rows, lower, upper); sets rows, lbg and ubg."""
        self.rows: dict[str, slice] = {}
        offset = 0
        for name, block, _, _ in blocks:
            self.rows[name] = slice(offset, offset + block.numel())
            offset += block.numel()
        self.lbg = np.concatenate([np.full(b.numel(), lo) for _, b, lo, _ in blocks])
        self.ubg = np.concatenate([np.full(b.numel(), hi) for _, b, _, hi in blocks])
        return ca.vertcat(*[block for _, block, _, _ in blocks])

    def _build_solver(
        self, nlp: dict[str, ca.SX], parameter_count: int, solver_options: dict | None,
        on_iteration: Callable[[int, float, float], bool] | None,
        cache: NlpCache | None = None,
        closed_form: tuple[ca.DM, ca.DM, ca.SX] | None = None,
    ) -> tuple[ca.Function, IterationMonitor | None]:
        options = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            # lam_p (the parameters' multipliers) is never read; its gradient function is a
            # derivative generation of its own at every build.
            "calc_lam_p": False,
            "no_nlp_grad": True,
            **(solver_options or {}),
        }
        monitor = None
        if on_iteration is not None:
            monitor = IterationMonitor(
                self.variable_count, self.constraint_count, parameter_count,
                self.lbg, self.ubg, on_iteration,
            )
            options["iteration_callback"] = monitor
        # The solver is built from a Function rather than the expressions, so that the same
        # (z, p) -> (f, g) checks a cached entry against this NLP.
        oracle = ca.Function(
            "nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"]
        )
        self.from_cache = False
        self.unsaved: tuple[str, NlpSizes, NlpCache] | None = None
        if cache is not None and cache.enabled:
            key = cache_key(self.shape, type(self), solver_options)
            sizes = NlpSizes(self.variable_count, parameter_count, self.constraint_count)
            derivatives = cache.load(key, sizes, oracle)
            if derivatives is not None:
                options.update({option: derivatives[name] for name, option in DERIVATIVES})
                self.from_cache = True
            else:
                self.unsaved = (key, sizes, cache)
        if closed_form is not None and not self.from_cache:
            options.update(nlp_derivatives(nlp, self.rows["separation"], *closed_form))
        self._oracle, self._options = oracle, options
        return ca.nlpsol("collocation", "ipopt", oracle, options), monitor

    def _solver_for(self, kind: str | None) -> ca.Function:
        """The solver of ``kind`` (``"cold"``, ``"warm"``; the main one when None or when no
        options were given for it)."""
        extra = self._variant_options.get(kind) if kind else None
        if not extra:
            return self._solver
        if kind not in self._variants:
            derivatives = {option: self._solver.get_function(name) for name, option in DERIVATIVES}
            self._variants[kind] = ca.nlpsol(f"collocation_{kind}", "ipopt", self._built_oracle(),
                                             {**self._options, **extra, **derivatives})
        return self._variants[kind]

    @property
    def solver_options(self) -> dict:
        """The CasADi/Ipopt options this NLP's main solver was built with (a copy)."""
        return dict(self._options)

    def _built_oracle(self) -> ca.Function:
        """(z, p) -> (f, g) as calls of the main solver's own f and g functions: a solver
        built on the symbolic oracle generates both again from its expression graph, which
        was nearly all of a variant's build (21 ms of 22 on 8 vehicles at N = 65; the first
        warm replan waits for it)."""
        z = ca.MX.sym("x", self._oracle.sparsity_in(0))
        p = ca.MX.sym("p", self._oracle.sparsity_in(1))
        f, g = (self._solver.get_function(name) for name in ("nlp_f", "nlp_g"))
        return ca.Function("nlp", [z, p], [f(z, p), g(z, p)], ["x", "p"], ["f", "g"])

    def prepare_variants(self) -> None:
        """Build every solver variant now rather than at its first solve."""
        for kind in self._variant_options:
            self._solver_for(kind)

    def save_derivatives(self) -> None:
        """Store this NLP's generated derivatives in the cache it was built with, on a
        background thread (nothing to do if they came from it or there is no cache)."""
        if self.unsaved is None:
            return
        key, sizes, cache = self.unsaved
        self.unsaved = None
        try:
            functions = {name: self._solver.get_function(name) for name, _ in DERIVATIVES}
        except RuntimeError:  # e.g. a quasi-Newton Hessian: no nlp_hess_l to keep
            return
        cache.save_later(key, sizes, functions)

    @contextlib.contextmanager
    def weighted(self, proximal_weight: float | None) -> Iterator[None]:
        """Solves inside run with this :attr:`proximal_weight` [1/rad^2] (None, or a shape
        without the tie-break: unchanged); the previous weight is restored after."""
        saved = self.proximal_weight
        if proximal_weight is not None and saved:
            self.proximal_weight = proximal_weight
        try:
            yield
        finally:
            self.proximal_weight = saved

    @property
    def feasible_iterate(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray] | None:
        """(objective, x, lam_x, lam_g) of the last solve's cheapest feasible iterate
        (:data:`.ipopt_monitor.FEASIBLE`; the objective without the tie-break, as
        :meth:`solve`'s), None if it had none or no monitor."""
        if self._monitor is None or self._monitor.feasible is None:
            return None
        objective, x, lam_x, lam_g = self._monitor.feasible
        return self._scenario_cost(objective, x), x, lam_x, lam_g

    def _scenario_cost(self, objective: float, z: np.ndarray) -> float:
        """``objective`` of the last solve at ``z`` without its proximal tie-break."""
        if self._tie_break is None:
            return objective
        reference, weight = self._tie_break
        steering = self.layout.part(np.ravel(z), "steering")
        return objective - weight * float(np.sum((steering - reference) ** 2))

    def solve(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        multipliers: tuple[np.ndarray, np.ndarray] | None = None,
        warm: bool = False,
    ) -> tuple[dict, dict]:
        """One Ipopt solve: (solution dict with x, f, g, lam_x, lam_g; solver stats).

        ``multipliers`` (lam_x, lam_g) of a nearby solution make a warm start; without them
        the multipliers start at zero, or as the ``cold_options`` solver sets them. A ``warm``
        solve (a replan from a previous plan) with multipliers uses the ``warm_options``
        solver. On a :attr:`~.layout.ProblemShape.proximal` shape the steering reference
        in ``p`` is replaced by ``x0``'s steering, and ``f`` is the cost without that term
        (Ipopt's progress reports include it).
        """
        if self._monitor is not None:
            self._monitor.iteration, self._monitor.feasible = 0, None
        arguments = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": self.lbg, "ubg": self.ubg}
        if multipliers is not None:
            arguments["lam_x0"], arguments["lam_g0"] = multipliers
        # The warm solver keeps a start near its bounds because its multipliers say which
        # are active; without them (a re-timed Radau plan) that start stalls (38 iterations
        # against 13 on the seed), so it gets the solver of a start without multipliers.
        kind = "cold" if multipliers is None else "warm" if warm else None
        solver = self._solver_for(kind)
        self._tie_break = None
        if self._reference is not None:
            # A proximal shape: the tie-break's reference is this solve's start, and the
            # cost handed back is the scenario's, without it.
            reference = self.layout.part(x0, "steering")
            arguments["p"] = np.array(p, dtype=float)
            arguments["p"][self._reference] = reference.ravel(order="F")
            arguments["p"][self._weight] = self.proximal_weight
            self._tie_break = (reference, self.proximal_weight)
        solution = solver(**arguments)
        solution["f"] = self._scenario_cost(float(solution["f"]), np.asarray(solution["x"]))
        return solution, solver.stats()

    def objective_and_gradient(self, z: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray]:
        """The cost and its gradient with respect to z (CasADi's exact derivatives)."""
        value, gradient = self._solver.get_function("nlp_grad_f")(z, p)
        return float(value), np.asarray(gradient).ravel()

    def constraints_and_jacobian(
        self, z: np.ndarray, p: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """g and its dense Jacobian (constraints x variables) at ``z``."""
        value, jacobian = self._solver.get_function("nlp_jac_g")(z, p)
        return np.asarray(value).ravel(), np.asarray(ca.densify(jacobian))

    # -----------------------------------------------------------------------------------------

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

    def pack(self, world: WorldParameters) -> np.ndarray:
        """The NLP parameter vector for ``world``."""
        return pack_parameters(self.shape, world)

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
