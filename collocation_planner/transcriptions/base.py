"""What every collocation method's NLP shares, and the interface the planner sees.

A method (Hermite-Simpson, Radau, ...) is three things, each in the method's own modules:

* its **shape**, a frozen dataclass deriving :class:`~.layout.TranscriptionShape`: what fixes
  its NLP's structure, with the fleet and far-goal features (a graded ``mesh``, the
  ``proximal`` tie-break, ``watched_pairs``, ...) as attributes that default to off;
* its **transcription**, a :class:`CollocationTranscription`: the symbolic NLP and its Ipopt
  solvers, built from the rows the method defines (its collocation equations, the clearance
  points along its interpolant, its extra rows) around the machinery here (clearance and
  separation rows, the tie-break, the solver variants, the derivative cache, violations);
* its :class:`MethodImplementation`: how the shape is made for a scenario, the cold starting
  points (the screened guesses on its variables) and the warm point of a re-timed plan.

:data:`.collocation_method.IMPLEMENTATIONS` names the module of each method's
implementation, so the planner, the session, verification and refinement never ask which
method they hold, and a new method is its own module(s) plus a row of that table.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from collocation_planner.problem.collocation_method import IMPLEMENTATIONS
from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING
from collocation_planner.transcriptions.constraints import (
    Clearances,
    clearance_constraints,
    objective,
    squared_distances,
)
from collocation_planner.transcriptions.ipopt_monitor import IterationMonitor
from collocation_planner.transcriptions.layout import (
    SLOT_VALUES,
    TranscriptionShape,
    WorldParameters,
    pack_parameters,
    parameter_sizes,
    parameter_slice,
    vehicle_parameter_index,
)
from collocation_planner.transcriptions.nlp_cache import DERIVATIVES, NlpCache, NlpSizes, cache_key
from collocation_planner.transcriptions.separation_derivatives import (
    VehicleSplit,
    incidence,
    nlp_derivatives,
)
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = [
    "CollocationTranscription",
    "MethodImplementation",
    "TranscriptionShape",
    "implementation",
]


class CollocationTranscription:
    """The symbolic NLP of one :class:`~.layout.TranscriptionShape` and its Ipopt solver.

    A method subclasses it with its collocation rows: :meth:`_step` (the time step its
    equations scale with), :meth:`_vehicle_rows` (a vehicle's defects, ties and clearance
    points), :meth:`_half_chord` (the chord margin between clearance points),
    :meth:`_extra_blocks`, :meth:`_constraint_labels`, :meth:`initial_point` and
    :meth:`bounds`; :meth:`vehicle_plans` if its interpolant is not the cubic Hermite one.

    Attributes:
        shape: the problem shape.
        layout: where each variable sits in the decision vector.
        rows: rows of g by kind: "defects", "midpoints", "goal", "obstacles", "separation",
            and the method's extra blocks.
        lbg, ubg: bounds of g.
        variable_count, constraint_count: sizes of z and g.
        from_cache: whether the solver's derivatives came from ``cache`` (:mod:`.nlp_cache`).

    With a ``cache``, the derivative functions Ipopt needs are loaded from it when it holds
    this NLP (most of a cold build, :mod:`.nlp_cache`), else generated; freshly generated
    ones are left in :attr:`unsaved` for the caller to store (:meth:`save_derivatives`).
    """

    shape: Any

    def __init__(
        self,
        shape: TranscriptionShape,
        solver_options: dict | None = None,
        on_iteration: Callable[[int, float, float], bool] | None = None,
        cache: NlpCache | None = None,
        cold_options: dict | None = None,
        warm_options: dict | None = None,
        screen_options: dict | None = None,
        proximal_weight: float = DEFAULT_TUNING.proximal_weight,
        feasible: float = DEFAULT_TUNING.feasible,
        solver: bool = True,
    ) -> None:
        """``solver`` False: the expressions (:attr:`expressions`) and row blocks only, no
        Ipopt solver (a fleet NLP's one-vehicle share, :meth:`_vehicle_split`)."""
        self.shape = shape
        self._feasible = feasible
        nlp, parameters = self._symbolic(proximal_weight)
        self.variable_count = nlp["x"].numel()
        self.constraint_count = nlp["g"].numel()
        self._g_function = ca.Function("g", [nlp["x"], nlp["p"]], [nlp["g"]])
        if not solver:
            #: The NLP's expressions {x, p, f, g} (kept only without a solver).
            self.expressions = nlp
            # No solver, monitor, options or variants: the solver calls raise (:attr:`_solver`);
            # no derivatives were generated, so none came from a cache or wait to be saved.
            self._built, self._monitor, self._options, self._variant_options = None, None, {}, {}
            self.from_cache, self.unsaved = False, None
            return
        self._built, self._monitor = self._build_solver(
            nlp, nlp["p"].numel(), solver_options, on_iteration, cache,
            self._closed_form(parameters["separation_mask"]),
        )
        # Ipopt fixes its options when built: solves that want others get a solver of their
        # own, built on first use from the same NLP and derivative functions (cheap).
        self._variant_options = {"cold": cold_options, "warm": warm_options}
        if screen_options:
            self._variant_options["screen"] = {**(cold_options or {}), **screen_options}
        self._variants: dict[str, ca.Function] = {}

    def _symbolic(self, proximal_weight: float) -> tuple[dict[str, ca.SX], dict[str, ca.SX]]:
        """The NLP of :attr:`shape` as expressions ({x, p, f, g}) and its parameters by name;
        sets the row blocks, bounds and labels of g."""
        shape = self.shape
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
        watched = shape.watched_pairs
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
        self.proximal_weight = proximal_weight if shape.proximal else 0.0
        # (reference steering, weight) of the last solve's tie-break, to take it out of
        # every objective handed back.
        self._tie_break: tuple[np.ndarray, float] | None = None
        if shape.proximal:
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
        return {"x": z, "p": p, "f": cost, "g": g}, parameters

    def _closed_form(self, separation_mask: ca.SX) -> tuple[ca.DM, ca.DM, ca.SX] | None:
        """(E_x, E_y, mask) of the separation rows whose derivatives are built in closed form
        (:mod:`.separation_derivatives`): a shape's rows at the nodes only; else None."""
        if not self.shape.separation_at_nodes or not self.separation_index.size:
            return None
        e_x, e_y = incidence(self.shape, self.separation_index)
        return e_x, e_y, separation_mask[[int(i) for i in self.separation_index]]

    def _vehicle_split(self) -> VehicleSplit | None:
        """This NLP as one vehicle's NLP per vehicle (a
        :class:`~.separation_derivatives.VehicleSplit`), where it is one: without the
        penalty (its pair terms couple vehicles) and rows that interleave vehicles (turn
        bounds); else None."""
        if self.shape.penalty or self.shape.turn_bounds:
            return None
        # One vehicle has no pairs: the fleet's watched cells index none of its rows.
        one = type(self)(dataclasses.replace(self.shape, vehicles=1, watched_pairs=()),
                         proximal_weight=self.proximal_weight, feasible=self._feasible,
                         solver=False)
        vehicle_nlp = one.expressions
        vehicles = self.shape.vehicles
        rows = []
        for v in range(vehicles):
            own = []
            for name, block in one.rows.items():
                fleet = self.rows[name]
                size = block.stop - block.start
                if size and fleet.stop - fleet.start != vehicles * size:
                    return None  # not a block of one share per vehicle
                own.append(fleet.start + v * size + np.arange(size))
            rows.append(np.concatenate(own))
        return VehicleSplit(
            vehicle_nlp,
            np.array([self.layout.vehicle_index(v) for v in range(vehicles)]),
            np.array([vehicle_parameter_index(self.shape, v) for v in range(vehicles)]),
            np.array(rows),
        )

    def _separation_columns(self) -> np.ndarray:
        """The clearance points (columns of the pair-major (pairs, points) grid) where every
        pair gets a separation row: every point, or the nodes only
        (:attr:`~.layout.TranscriptionShape.separation_at_nodes`; a node ends each interval's
        points)."""
        shape = self.shape
        if shape.separation_at_nodes:
            stride = shape.checks_per_interval + 1
            return np.arange(stride - 1, shape.points, stride)
        return np.arange(shape.points)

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
                self.lbg, self.ubg, on_iteration, self._feasible,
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
            options.update(nlp_derivatives(nlp, self.rows["separation"], *closed_form,
                                           split=self._vehicle_split(),
                                           constraints=self._g_function))
        self._oracle, self._options = oracle, options
        return ca.nlpsol("collocation", "ipopt", oracle, options), monitor

    @property
    def _solver(self) -> ca.Function:
        """The main Ipopt solver; an NLP built with ``solver=False`` has none to solve or
        evaluate with, and says so rather than failing on a missing attribute."""
        if self._built is None:
            raise RuntimeError(
                f"this {type(self).__name__} was built with solver=False: it holds the NLP's "
                "expressions only and cannot solve or evaluate")
        return self._built

    def _solver_for(self, kind: str | None) -> ca.Function:
        """The solver of ``kind`` (``"cold"``, ``"warm"``, ``"screen"``; the main one when
        None or when no options were given for it)."""
        main = self._solver
        extra = self._variant_options.get(kind) if kind else None
        if not extra:
            return main
        if kind not in self._variants:
            derivatives = {option: main.get_function(name) for name, option in DERIVATIVES}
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
        (at most ``feasible`` off, :class:`.ipopt_monitor.IterationMonitor`; the objective
        without the tie-break, as :meth:`solve`'s), None if it had none or no monitor."""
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
        screen: bool = False,
    ) -> tuple[dict, dict]:
        """One Ipopt solve: (solution dict with x, f, g, lam_x, lam_g; solver stats).

        ``multipliers`` (lam_x, lam_g) of a nearby solution make a warm start; without them
        the multipliers start at zero, or as the ``cold_options`` solver sets them. A ``warm``
        solve (a replan from a previous plan) with multipliers uses the ``warm_options``
        solver; a ``screen`` (a guess's coarse screen) without them the ``cold_options``
        with the ``screen_options`` over them. On a
        :attr:`~.layout.TranscriptionShape.proximal` shape the steering reference in ``p`` is
        replaced by ``x0``'s steering, and ``f`` is the cost without that term (Ipopt's
        progress reports include it).
        """
        if self._monitor is not None:
            self._monitor.iteration, self._monitor.feasible = 0, None
        arguments = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": self.lbg, "ubg": self.ubg}
        if multipliers is not None:
            arguments["lam_x0"], arguments["lam_g0"] = multipliers
        # The warm solver keeps a start near its bounds because its multipliers say which
        # are active; without them (a re-timed Radau plan) that start stalls (38 iterations
        # against 13 on the seed), so it gets the solver of a start without multipliers.
        screened = screen and "screen" in self._variant_options
        kind = (("screen" if screened else "cold") if multipliers is None
                else "warm" if warm else None)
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

    def pack(self, world: WorldParameters) -> np.ndarray:
        """The NLP parameter vector for ``world``."""
        return pack_parameters(self.shape, world)

    def point_times(self, final_time: float) -> np.ndarray:
        """Times [s] of the clearance points (separation mask columns)."""
        return self._point_times * final_time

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

    # --- What a method defines ---------------------------------------------------------------

    def _step(self, final_time: ca.SX) -> ca.SX:
        """The time step [s] the collocation equations scale with."""
        raise NotImplementedError

    def _per_point(self, half_chord: ca.SX) -> ca.SX:
        """``half_chord`` per clearance point (as given: one value for every point)."""
        return half_chord

    def _half_chord(self, speed: ca.SX, final_time: ca.SX) -> ca.SX:
        """Half the largest distance [m] covered between consecutive clearance points."""
        raise NotImplementedError

    def _vehicle_rows(
        self, v: int, decision: dict[str, ca.SX], parameters: dict[str, ca.SX], h: ca.SX
    ) -> tuple[list[ca.SX], list[ca.SX], ca.SX, ca.SX]:
        """Vehicle ``v``'s (defects, ties, clearance point x, clearance point y)."""
        raise NotImplementedError

    def _extra_blocks(
        self, decision: dict[str, ca.SX]
    ) -> list[tuple[str, ca.SX, float | np.ndarray, float | np.ndarray]]:
        """Rows the method adds after the separations: (name, rows, lower, upper)."""
        return []

    def _constraint_labels(self) -> list[tuple[str, tuple[int, ...], float]]:
        """(kind, indices, time fraction of tf) for every row of g."""
        raise NotImplementedError

    def initial_point(
        self, final_time: float, x: np.ndarray, y: np.ndarray, yaw: np.ndarray,
        steering: np.ndarray, speed: float | np.ndarray, wheelbase: float | np.ndarray,
    ) -> np.ndarray:
        """Decision vector from values at the shape's nodes, each (vehicles, nodes)."""
        raise NotImplementedError

    def bounds(self, max_steering: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx) for a steering limit [rad] (one value or one per vehicle)."""
        raise NotImplementedError

    def vehicle_plans(self, scenario: Scenario, z: np.ndarray) -> tuple[VehiclePlan, ...]:
        """The node trajectories of decision vector ``z``, named after the scenario's
        vehicles (the cubic Hermite interpolant through the nodes).

        The heading is the NLP's as it is: two nodes may be more than pi apart (a vehicle
        loops between them on a coarse mesh), and unwrapping that reversed the turn in the
        plan and in the next mesh's start (docs/performance.md, "A plan's heading is its
        NLP's")."""
        starts = np.array([[p.x, p.y, p.yaw] for p in scenario.starts])
        tf, x, y, yaw, steering = self.layout.node_values(z, starts)
        t = tf * self.shape.node_fractions
        return tuple(
            VehiclePlan(name, t, x[v], y[v], yaw[v], steering[v])
            for v, name in enumerate(scenario.vehicle_names)
        )


@dataclass(frozen=True)
class MethodImplementation:
    """What the planner needs of a collocation method besides its NLP.

    Attributes:
        name: the method's name (``scenario.collocation.name``).
        transcription: its :class:`CollocationTranscription` subclass.
        shape: ``(scenario, checks_per_interval, tuning)`` -> its shape for the scenario.
        cold_candidates: ``(session, scenario, transcription, screens, stopped,
            fallback=False)`` -> the cold plan's starting points, (label, z, multipliers or
            None), cheapest first (with ``fallback``: those of the guesses a prioritised
            guess stood in for, :func:`.screening.guesses`);
            ``screens`` gives the coarse screening NLPs (``screening_nlp(scenario)`` with
            the first screen's chord floor, ``coarse_nlp(scenario)`` without), and guesses
            stopped at the screening cap are appended to ``stopped`` (for the planner's
            resume fallback).
        warm_point: ``(scenario, transcription, plan)`` -> (z, multipliers or None) of a plan
            without its decision vector (re-timed by receding-horizon replanning).
        far_goal_scaling: far goals' NLPs get the row scaling (``graded_options``).
    """

    name: str
    transcription: type[CollocationTranscription]
    shape: Callable[..., TranscriptionShape]
    cold_candidates: Callable[..., list]
    warm_point: Callable[..., tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]]
    far_goal_scaling: bool = False


def implementation(name: str) -> MethodImplementation:
    """The :class:`MethodImplementation` of method ``name``: the ``METHOD`` of the module
    :data:`.collocation_method.IMPLEMENTATIONS` names (imported on first use, since the
    implementations build on this module)."""
    return importlib.import_module(IMPLEMENTATIONS[name]).METHOD
