"""Plan: turn a scenario into a verified multi-vehicle trajectory.

:class:`Planner` keeps one built NLP per problem shape (vehicles, obstacles, nodes) and reuses
it, so replanning costs a solve, not a rebuild. Every plan is proved by simulation
(:mod:`.simulate`); when the simulated paths, which follow the cubic only up to the
collocation error, dip into an obstacle, come too close to each other or end outside the goal,
the planner tightens an internal margin by the measured shortfall and solves again from the
previous solution. A failed solve is a :class:`PlanResult` with ``success = False`` and the
reason, never an exception.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .guess import InitialGuess, NoRouteError, route_guess, straight_guess
from .result import PlanResult, Progress
from .scenario import Scenario, SolverSettings
from .simulate import GOAL_TOLERANCE, PlanChecks, check_paths, simulate_plan
from .trajectory import VehiclePlan
from .transcription import ProblemShape, Transcription, WorldParameters, problem_shape

__all__ = ["PlanResult", "Planner", "Progress", "plan"]

_LOG = logging.getLogger(__name__)

#: Ipopt statuses that mean a usable optimum.
_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: Verification targets [m]: stricter than the 1e-3 m users check against, so a plan that
#: passes here passes there.
_CLEARANCE_TARGET = -2e-4
_VERIFY_ROUNDS = 4
_MARGIN_BUFFER = 5e-4

#: Built NLPs a Planner keeps (a plan uses two: the coarse screening mesh and the full one).
_CACHED_SHAPES = 6

#: An obstacle outside a point's slots that the solution passes closer than this [m] gets the
#: slots reassigned and the problem solved again.
_SLOT_WATCH_DISTANCE = 0.5

#: Nodes of the coarse mesh on which every initial guess is screened first.
_COARSE_NODES = 17
#: Candidates whose coarse cost is within this fraction of the best get a fine solve.
_SCREEN_TOLERANCE = 0.01
#: Once one guess has converged on the coarse mesh in K iterations, a later one is stopped
#: after max(_SCREEN_MIN_CAP, _SCREEN_CAP_FACTOR * K) iterations if it is still this far from
#: feasible (largest constraint violation, m / rad / m^2); a nearly feasible one runs on. On
#: the four-vehicle scenario the route guess converges in 61 iterations; the straight line,
#: which starts inside six obstacles, is still 3 m^2 infeasible there and needs 138-228 in
#: all (the count swings with MUMPS's pivoting) to reach a local optimum 9 % worse. On the
#: seed both converge (21 and 28 iterations).
_SCREEN_MIN_CAP = 40
_SCREEN_CAP_FACTOR = 1.0
_SCREEN_NEAR_FEASIBLE = 1e-2
#: A warm replan still this far from feasible (_SCREEN_NEAR_FEASIBLE) after this many
#: iterations is abandoned for a cold plan. Warm replans are feasible within 5 (seed) to 25
#: (four vehicles) iterations; with pure minimum time a vehicle that is not the last to arrive
#: has no unique optimal path, and from some of those paths the four-vehicle replan at N = 65
#: stayed 0.13 m^2 infeasible at iteration 30 and took 184 iterations and 13 s in all.
_WARM_CAP = 30

_DEFAULT_SOLVER_OPTIONS = {
    "ipopt.linear_solver": "mumps",
    # Iteration limits come from the scenario, enforced per solve by the iteration hook.
    "ipopt.max_iter": 100000,
    # MUMPS's permuting scaling (MC64) made single iterations on this KKT system take up to
    # 0.4 s instead of 7 ms (158 iterations: 61 s vs 1.1 s on the seed scenario).
    "ipopt.mumps_permuting_scaling": 0,
    # QAMD (approximate minimum degree that detects quasi-dense rows: tf enters every defect)
    # instead of MUMPS's automatic choice: at N = 257 its analysis takes 4 ms instead of 35-50
    # and an iteration 10-11 ms instead of 18 (warm replan 0.29 -> 0.17 s); no slower at small
    # N. It changes the pivoting, so iteration counts of long, ill-conditioned solves move.
    "ipopt.mumps_pivot_order": 6,
    # Iterative refinement only when the residual asks for it (Ipopt's default is at least
    # one step per solve): same iterations, 10-13 % less time per iteration at N = 257.
    "ipopt.min_refinement_steps": 0,
    # No MUMPS scaling: the NLP is scaled by its units (m, rad, s ~ 1-150); the automatic
    # scaling cost 10 % of a warm replan at N = 257 and changed no iteration count.
    "ipopt.mumps_scaling": 0,
    # Start from the given multipliers (zeros on a cold start) with a small barrier: on the
    # seed scenario cold 167 -> 83 iterations, warm replan 95 -> 12.
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-3,
}


class _Stopped(Exception):
    """The iteration hook asked Ipopt to stop (cancel or time limit)."""


@dataclass
class _Session:
    """State of the plan in progress, read by the iteration hook."""

    started: float
    deadline: float
    max_iterations: int
    cancel: threading.Event | None
    progress: Callable[[Progress], None] | None
    candidate: str = ""
    stop_reason: str = ""
    iterations: int = 0
    build_time: float = 0.0
    #: Iteration cap of the current screening or warm solve (None: only max_iterations)
    #: and whether the hook stopped a solve there.
    solve_cap: int | None = None
    capped: bool = False


@dataclass(frozen=True)
class _ActiveSet:
    """Which constraints a solve enforces at each clearance point.

    Attributes:
        separation_mask: (pairs * points,) 1 where the separation applies.
        obstacle_slots: (vehicles, points, slots) obstacle watched by each slot.
    """

    separation_mask: np.ndarray
    obstacle_slots: np.ndarray


@dataclass
class _Solution:
    status: str
    decision: np.ndarray
    objective: float
    vehicles: tuple[VehiclePlan, ...]
    checks: PlanChecks | None
    world: WorldParameters
    parameters: np.ndarray
    label: str
    multipliers: tuple[np.ndarray, np.ndarray] | None = None
    verified: bool = False
    note: str = ""
    #: Verification margins the solve used: obstacle extra, separation extra, goal shrink [m].
    margins: tuple[float, float, float] = (0.0, 0.0, 0.0)


class Planner:
    """Plans scenarios, reusing one built NLP per problem shape.

    Args:
        solver_options: extra CasADi/Ipopt options (``"ipopt.<name>": value``).
        checks_per_interval: clearance points enforced inside every collocation interval.

    A Planner runs one plan at a time; use one per thread.
    """

    def __init__(self, solver_options: dict | None = None, checks_per_interval: int = 1) -> None:
        self._solver_options = {**_DEFAULT_SOLVER_OPTIONS, **(solver_options or {})}
        self._checks_per_interval = checks_per_interval
        # Most recently used last; bounded, since a node whose N changes at runtime would
        # otherwise keep every NLP it ever built.
        self._transcriptions: OrderedDict[tuple[ProblemShape, float], Transcription] = (
            OrderedDict()
        )
        self._session: _Session | None = None

    @property
    def cached_shapes(self) -> int:
        """How many built NLPs this Planner holds (at most ``_CACHED_SHAPES``)."""
        return len(self._transcriptions)

    def shape_for(self, scenario: Scenario) -> ProblemShape:
        """The NLP shape this Planner builds for ``scenario`` (:func:`.layout.problem_shape`)."""
        return problem_shape(scenario, self._checks_per_interval)

    def prepare(self, scenario: Scenario) -> float:
        """Build the NLP ``scenario`` needs ahead of its first plan; the seconds it took
        (0 if it was built)."""
        return self.transcription(self.shape_for(scenario), scenario.solver.tolerance)[1]

    def close(self) -> None:
        """Drop the built NLPs (the :class:`~.solver_process.SolverProcess` interface)."""
        self._transcriptions.clear()

    def transcription(
        self, shape: ProblemShape, tolerance: float = SolverSettings.tolerance
    ) -> tuple[Transcription, float]:
        """The built NLP for ``shape`` and the time spent building it now [s] (0 if cached).

        Ipopt fixes its tolerance when the solver is built, so it is part of the cache key.
        """
        key = (shape, tolerance)
        if key in self._transcriptions:
            self._transcriptions.move_to_end(key)
            return self._transcriptions[key], 0.0
        started = time.perf_counter()
        options = {**self._solver_options, "ipopt.tol": tolerance}
        built = Transcription(shape, options, on_iteration=self._on_iteration)
        self._transcriptions[key] = built
        while len(self._transcriptions) > _CACHED_SHAPES:
            self._transcriptions.popitem(last=False)
        elapsed = time.perf_counter() - started
        if self._session is not None:
            self._session.build_time += elapsed
        return built, elapsed

    # -----------------------------------------------------------------------------------------

    def plan(
        self,
        scenario: Scenario,
        *,
        warm_start: PlanResult | None = None,
        progress: Callable[[Progress], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> PlanResult:
        """Plan every vehicle of ``scenario`` to the goal; never raises for a valid scenario.

        Args:
            scenario: the problem.
            warm_start: a previous plan of the same shape; its solution is the first guess.
            progress: called with a :class:`Progress` at every Ipopt iteration.
            cancel: set it from another thread to stop the solve ("cancelled").
        """
        started = time.perf_counter()
        self._session = _Session(
            started=started,
            deadline=started + scenario.solver.max_solve_time,
            max_iterations=scenario.solver.max_iterations,
            cancel=cancel,
            progress=progress,
        )
        try:
            transcription, _ = self.transcription(
                self.shape_for(scenario), scenario.solver.tolerance
            )
            return self._plan(scenario, transcription, warm_start, started)
        except Exception as error:  # a planner in a robot's stack answers, it does not crash
            _LOG.error("plan failed with an exception:\n%s", traceback.format_exc())
            return self._failure(
                scenario, "error", f"internal error: {type(error).__name__}: {error}", started
            )
        finally:
            self._session = None

    def _plan(
        self,
        scenario: Scenario,
        transcription: Transcription,
        warm_start: PlanResult | None,
        started: float,
    ) -> PlanResult:
        session = self._session
        assert session is not None
        solutions: list[_Solution] = []
        if (
            warm_start is not None
            and warm_start.decision is not None
            and warm_start.nodes == scenario.nodes
            and len(warm_start.vehicles) == scenario.vehicle_count
            and warm_start.decision.size == transcription.variable_count
        ):
            # A replan of a nearby world has nearly the same collocation error, so it starts
            # from the margins its predecessor needed instead of measuring them again (at
            # N = 37 the seed's simulated end misses the goal by 1e-5 m).
            session.solve_cap = _WARM_CAP
            try:
                warm = self._solve_verified(
                    scenario, transcription, "warm", warm_start.decision,
                    warm_start.multipliers, warm_start.margins,
                )
            finally:
                session.solve_cap = None
            capped, session.capped = session.capped, False
            if not capped:  # a stuck warm solve is not worth reporting
                solutions.append(warm)
        # A warm start that gave no verified plan (stuck at its cap, or converged to one the
        # simulation rejects) is followed by a cold plan in the time left.
        candidates: list[tuple[str, np.ndarray, tuple[np.ndarray, np.ndarray] | None]] = []
        if not any(s.verified for s in solutions) and not session.stop_reason:
            try:
                candidates = self._screen(scenario, transcription)
            except NoRouteError as error:
                return self._failure(scenario, "no_route", str(error), started)

        for label, z0, multipliers in candidates:
            if session.stop_reason:
                break
            solutions.append(
                self._solve_verified(scenario, transcription, label, z0, multipliers)
            )
            if solutions[-1].status in ("timeout", "cancelled"):
                break
        if not solutions:
            reason = session.stop_reason
            return self._failure(scenario, reason, self._stop_message(reason, scenario), started)
        good = [s for s in solutions if s.verified]
        if good:
            best = min(good, key=lambda s: s.objective)
        else:
            # Report the candidate that came closest: a converged-but-unverified one first.
            best = next((s for s in solutions if s.status in _CONVERGED), solutions[-1])
        elapsed = time.perf_counter() - started
        return PlanResult(
            success=best.verified,
            status=best.status,
            message=best.note or self._describe(best, scenario),
            final_time=float(best.vehicles[0].final_time) if best.vehicles else math.nan,
            nodes=scenario.nodes,
            iterations=session.iterations,
            build_time_s=session.build_time,
            solve_time_s=elapsed - session.build_time,
            vehicles=best.vehicles,
            checks=best.checks.public() if best.checks is not None else None,
            objective=best.objective,
            initial_guess=best.label,
            decision=best.decision,
            multipliers=best.multipliers,
            margins=best.margins,
        )

    def _guesses(self, scenario: Scenario, nodes: int | None = None) -> list[InitialGuess]:
        mode = scenario.solver.initial_guess
        guesses: list[InitialGuess] = []
        if mode in ("best", "route"):
            guesses.append(route_guess(scenario, nodes))
        if mode in ("best", "straight"):
            guesses.append(straight_guess(scenario, nodes))
        return guesses

    def _screen(
        self, scenario: Scenario, transcription: Transcription
    ) -> list[tuple[str, np.ndarray, tuple[np.ndarray, np.ndarray] | None]]:
        """Fine-mesh starting points of the candidates worth a full solve.

        Each guess is first solved on a coarse mesh: that settles which side of each obstacle
        it takes at a fraction of the cost, the coarse optimum is a far better start for the
        fine mesh than the raw guess, and candidates whose coarse cost is clearly worse than
        the best are dropped. Once one guess has converged, a later one that is still far
        from feasible after as many iterations is dropped too (see ``_SCREEN_CAP_FACTOR``):
        the cap only exists once there is a converged candidate to fall back on.
        """
        if scenario.nodes < 1.5 * _COARSE_NODES:
            return self._fine_points(scenario, transcription)
        session = self._session
        assert session is not None
        coarse_scenario = scenario.replace(nodes=_COARSE_NODES)
        coarse, _ = self.transcription(
            self.shape_for(coarse_scenario), scenario.solver.tolerance
        )
        screened: list[tuple[float, str, _Solution]] = []
        fastest: int | None = None
        for guess in self._guesses(coarse_scenario, _COARSE_NODES):
            if session.stop_reason:
                break
            z0 = self.initial_point(coarse_scenario, coarse, guess)
            world = self.world_for(coarse_scenario, coarse, z0)
            if fastest is not None:
                session.solve_cap = max(_SCREEN_MIN_CAP, int(_SCREEN_CAP_FACTOR * fastest))
            before = session.iterations
            try:
                solution = self._solve_once(
                    coarse_scenario, coarse, f"{guess.label} (coarse)", z0, world,
                    simulate=False,
                )
            finally:
                # A capped solve ends as Maximum_Iterations_Exceeded: it is simply not kept.
                session.solve_cap, session.capped = None, False
            if solution.status in _CONVERGED:
                used = session.iterations - before
                fastest = used if fastest is None else min(fastest, used)
                screened.append((solution.objective, guess.label, solution))
        if not screened:
            return self._fine_points(scenario, transcription)
        best = min(cost for cost, _, _ in screened)
        refined = []
        for cost, label, solution in sorted(screened, key=lambda c: c[0]):
            if cost > best + _SCREEN_TOLERANCE * abs(best):
                continue
            z = self._refine(scenario, transcription, solution.vehicles)
            multipliers = self._refine_multipliers(
                scenario, transcription, z, coarse, solution
            )
            refined.append((label, z, multipliers))
        return refined

    def _fine_points(
        self, scenario: Scenario, transcription: Transcription
    ) -> list[tuple[str, np.ndarray, None]]:
        """The raw guesses on the full mesh (no screening)."""
        return [
            (g.label, self.initial_point(scenario, transcription, g), None)
            for g in self._guesses(scenario)
        ]

    def _refine_multipliers(
        self, scenario: Scenario, fine: Transcription, z: np.ndarray,
        coarse: Transcription, solution: _Solution,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """Multipliers (lam_x, lam_g) for the fine-mesh start ``z``, interpolated in time from
        the coarse ``solution``'s.

        Without them the fine solve starts from zero multipliers: a Lagrangian Hessian with
        no constraint curvature, Newton steps of length ~100 that the line search cuts back
        for many iterations (four vehicles: 31 iterations, 10 with these). The defect
        multipliers approximate the costate and carry over as they are; the others act per
        point or per node, so they scale with the spacing (fine h / coarse h) to keep the
        same force per unit time. Obstacle multipliers follow the obstacle, whichever slot
        watches it on either mesh.
        """
        if solution.multipliers is None:
            return None
        lam_x_c, lam_g_c = solution.multipliers
        cs, fs = coarse.shape, fine.shape
        nv, nc, nf = cs.vehicles, cs.nodes, fs.nodes
        ratio = (nc - 1) / (nf - 1)
        intervals_c = (np.arange(nc - 1) + 0.5) / (nc - 1)
        intervals_f = (np.arange(nf - 1) + 0.5) / (nf - 1)
        points_c, points_f = coarse.point_times(1.0), fine.point_times(1.0)

        def along(values: np.ndarray, t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
            """Linear interpolation along the last axis (normalised time)."""
            flat = values.reshape(-1, values.shape[-1])
            out = np.array([np.interp(t_to, t_from, row) for row in flat])
            return out.reshape(*values.shape[:-1], t_to.size)

        def block(name: str, *shape: int) -> np.ndarray:
            return lam_g_c[coarse.rows[name]].reshape(*shape)

        lam_g = np.zeros(fine.constraint_count)
        lam_g[fine.rows["defects"]] = along(
            block("defects", nv, 3, nc - 1), intervals_c, intervals_f
        ).ravel()
        lam_g[fine.rows["midpoints"]] = ratio * along(
            block("midpoints", nv, 3, nc - 1), intervals_c, intervals_f
        ).ravel()
        lam_g[fine.rows["goal"]] = lam_g_c[coarse.rows["goal"]]
        if cs.pairs:
            lam_g[fine.rows["separation"]] = ratio * along(
                block("separation", len(cs.pairs), cs.points), points_c, points_f
            ).ravel()
        slots = cs.obstacles
        if slots:
            # Per obstacle instead of per slot, interpolated, then gathered by the fine slots
            # (the ones _solve_verified will assign from z).
            obstacle_rows = block("obstacles", nv, slots, cs.points)
            per_obstacle = np.zeros((nv, len(scenario.obstacles), cs.points))
            coarse_slots = solution.world.obstacle_slots  # (vehicles, points, slots)
            fine_slots = self._active_set(scenario, fine, z, None)[0].obstacle_slots
            rows = np.zeros((nv, slots, fs.points))
            for v in range(nv):
                for k in range(slots):
                    per_obstacle[v, coarse_slots[v, :, k], np.arange(cs.points)] += (
                        obstacle_rows[v, k]
                    )
            fine_per_obstacle = ratio * along(per_obstacle, points_c, points_f)
            for v in range(nv):
                for k in range(slots):
                    rows[v, k] = fine_per_obstacle[v, fine_slots[v, :, k], np.arange(fs.points)]
            lam_g[fine.rows["obstacles"]] = rows.ravel()
        # Bound multipliers: only the steering has finite bounds that can be active (tf's
        # lower bound of 0.01 s is not). Steering is stored node-major, vehicles inside.
        steering = coarse.layout.part(lam_x_c, "steering")
        lam_x = fine.layout.pack(
            steering=ratio * along(steering, np.linspace(0.0, 1.0, nc), np.linspace(0.0, 1.0, nf))
        )
        return lam_x, lam_g

    def _refine(
        self, scenario: Scenario, transcription: Transcription,
        vehicles: tuple[VehiclePlan, ...],
    ) -> np.ndarray:
        """Fine-mesh decision vector that interpolates a coarse solution."""
        final_time = vehicles[0].final_time
        times = np.linspace(0.0, final_time, scenario.nodes)
        states = [v.states_at(times, scenario.vehicle) for v in vehicles]
        return transcription.initial_point(
            final_time,
            np.array([x for x, _, _ in states]),
            np.array([y for _, y, _ in states]),
            np.array([yaw for _, _, yaw in states]),
            np.array([v.steering_at(times) for v in vehicles]),
            scenario.vehicle.speed,
            scenario.vehicle.wheelbase,
        )

    @staticmethod
    def initial_point(
        scenario: Scenario, transcription: Transcription, guess: InitialGuess
    ) -> np.ndarray:
        """The decision vector of ``guess`` for ``transcription``."""
        return transcription.initial_point(
            guess.final_time, guess.x, guess.y, guess.yaw, guess.steering,
            scenario.vehicle.speed, scenario.vehicle.wheelbase,
        )

    def world_for(
        self, scenario: Scenario, transcription: Transcription, z: np.ndarray
    ) -> WorldParameters:
        """The NLP parameters for ``scenario``, with separation releases and obstacle slots
        taken from ``z``'s trajectory and no verification margin."""
        active, _ = self._active_set(scenario, transcription, z, None)
        return self._world(scenario, active, 0.0, 0.0, 0.0)

    # -----------------------------------------------------------------------------------------

    def _world(
        self,
        scenario: Scenario,
        active: _ActiveSet,
        obstacle_extra: float,
        separation_extra: float,
        goal_shrink: float,
    ) -> WorldParameters:
        radius = np.array([o.radius + scenario.obstacle_margin for o in scenario.obstacles])
        w = scenario.weights
        return WorldParameters(
            starts=np.array([[p.x, p.y, p.yaw] for p in scenario.starts]),
            goal=np.array(
                [scenario.goal.x, scenario.goal.y, max(scenario.goal.radius - goal_shrink, 1e-3)]
            ),
            obstacles=np.array(
                [[o.x, o.y, r + obstacle_extra] for o, r in zip(scenario.obstacles, radius)]
            ).reshape(-1, 3),
            obstacle_slots=active.obstacle_slots,
            min_separation=scenario.min_separation + separation_extra,
            separation_mask=active.separation_mask,
            speed=scenario.vehicle.speed,
            wheelbase=scenario.vehicle.wheelbase,
            weights=np.array([w.time, w.goal, w.control, w.penalty]),
            penalty_obstacle_radius=radius,
        )

    def _active_set(
        self,
        scenario: Scenario,
        transcription: Transcription,
        z: np.ndarray,
        previous: _ActiveSet | None,
    ) -> tuple[_ActiveSet, bool]:
        """Which separations apply and which obstacles each clearance point watches, from
        ``z``'s trajectory; and whether that differs from ``previous`` enough to solve again.

        Separation is released at points where either vehicle of a pair is within
        ``separation_release_radius`` of the goal centre. Each point watches the obstacles
        nearest to it; a previous assignment is kept unless the trajectory comes within
        ``_SLOT_WATCH_DISTANCE`` of an obstacle it does not watch.
        """
        shape = transcription.shape
        vehicles = self._vehicle_plans(scenario, transcription, z)
        times = transcription.point_times(vehicles[0].final_time)
        positions = [plan.states_at(times, scenario.vehicle)[:2] for plan in vehicles]

        mask = np.ones((len(shape.pairs), shape.points))
        release = scenario.separation_release_radius
        if release > 0.0 and shape.pairs:
            near = [np.hypot(x - scenario.goal.x, y - scenario.goal.y) < release
                    for x, y in positions]
            for i, (a, b) in enumerate(shape.pairs):
                mask[i, near[a] | near[b]] = 0.0
        mask = mask.ravel()

        count = shape.obstacles
        slots = np.zeros((shape.vehicles, shape.points, count), dtype=int)
        surface = None
        if count:
            centres = np.array([[o.x, o.y] for o in scenario.obstacles])
            radii = np.array([o.radius + scenario.obstacle_margin for o in scenario.obstacles])
            surface = np.stack(
                [
                    np.hypot(x[:, None] - centres[:, 0], y[:, None] - centres[:, 1]) - radii
                    for x, y in positions
                ]
            )  # (vehicles, points, obstacles)
            slots = np.argsort(surface, axis=2, kind="stable")[:, :, :count]
        proposal = _ActiveSet(mask, slots)
        if previous is None:
            return proposal, True
        watched = np.zeros_like(surface, dtype=bool) if surface is not None else None
        if watched is not None:
            np.put_along_axis(watched, previous.obstacle_slots, True, axis=2)
            if np.any(~watched & (surface < _SLOT_WATCH_DISTANCE)):
                return proposal, True
        if not np.array_equal(mask, previous.separation_mask):
            return _ActiveSet(mask, previous.obstacle_slots), True
        return previous, False

    def _vehicle_plans(
        self, scenario: Scenario, transcription: Transcription, z: np.ndarray
    ) -> tuple[VehiclePlan, ...]:
        starts = np.array([[p.x, p.y, p.yaw] for p in scenario.starts])
        tf, x, y, yaw, steering = transcription.layout.node_values(z, starts)
        t = np.linspace(0.0, tf, scenario.nodes)
        return tuple(
            VehiclePlan(name, t, x[v], y[v], np.unwrap(yaw[v]), steering[v])
            for v, name in enumerate(scenario.vehicle_names)
        )

    def _solve_verified(
        self,
        scenario: Scenario,
        transcription: Transcription,
        label: str,
        z0: np.ndarray,
        multipliers: tuple[np.ndarray, np.ndarray] | None = None,
        margins: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> _Solution:
        """Solve from ``z0`` with the verification ``margins`` (obstacle extra, separation
        extra, goal shrink [m]); tighten them until the simulation agrees with the plan."""
        obstacle_extra, separation_extra, goal_shrink = margins
        z = z0
        active, _ = self._active_set(scenario, transcription, z, None)
        solution: _Solution | None = None
        for _ in range(_VERIFY_ROUNDS):
            world = self._world(scenario, active, obstacle_extra, separation_extra, goal_shrink)
            solution = self._solve_once(scenario, transcription, label, z, world, multipliers)
            solution.margins = (obstacle_extra, separation_extra, goal_shrink)
            if solution.status not in _CONVERGED:
                return solution
            z, multipliers = solution.decision, solution.multipliers
            active, active_changed = self._active_set(scenario, transcription, z, active)
            if not scenario.solver.verify:
                solution.verified = not active_changed
                if active_changed:
                    continue
                return solution
            checks = solution.checks
            assert checks is not None
            clearance_gap = _CLEARANCE_TARGET - checks.min_obstacle_clearance_inflated
            separation_gap = (scenario.min_separation + _CLEARANCE_TARGET) - checks.min_separation
            goal_gap = checks.final_goal_distance - scenario.goal.radius - GOAL_TOLERANCE
            if clearance_gap <= 0 and separation_gap <= 0 and goal_gap <= 0 and not active_changed:
                solution.verified = True
                return solution
            if clearance_gap > 0:
                obstacle_extra += clearance_gap + _MARGIN_BUFFER
            if separation_gap > 0:
                separation_extra += separation_gap + _MARGIN_BUFFER
            if goal_gap > 0:
                goal_shrink += goal_gap + _MARGIN_BUFFER
        assert solution is not None
        solution.status = "verification_failed"
        solution.note = (
            "the simulated paths still violate the constraints after "
            f"{_VERIFY_ROUNDS} tightened solves: " + self._describe_checks(scenario, solution)
        )
        return solution

    def _solve_once(
        self,
        scenario: Scenario,
        transcription: Transcription,
        label: str,
        z0: np.ndarray,
        world: WorldParameters,
        multipliers: tuple[np.ndarray, np.ndarray] | None = None,
        simulate: bool = True,
    ) -> _Solution:
        """One Ipopt solve from ``z0``; with ``simulate``, the result's simulation checks."""
        session = self._session
        assert session is not None
        session.candidate = label
        p = transcription.pack(world)
        lbx, ubx = transcription.bounds(scenario.vehicle.max_steering)
        z0 = np.clip(z0, lbx, ubx)
        result, stats = transcription.solve(z0, p, lbx, ubx, multipliers)
        session.iterations += int(stats.get("iter_count", 0))
        status = session.stop_reason or str(stats.get("return_status", "unknown"))
        if status == "User_Requested_Stop":
            status = "Maximum_Iterations_Exceeded"
        z = np.asarray(result["x"]).ravel()
        vehicles = self._vehicle_plans(scenario, transcription, z)
        checks = None
        if simulate and np.all(np.isfinite(z)):
            simulated = simulate_plan(scenario, vehicles)
            checks = _VerifiedChecks.of(scenario, simulated, vehicles)
        return _Solution(
            status=status,
            decision=z,
            objective=float(result["f"]),
            vehicles=vehicles,
            checks=checks,
            world=world,
            parameters=p,
            label=label,
            multipliers=(
                np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel()
            ),
        )

    def _on_iteration(self, iteration: int, objective: float, infeasibility: float) -> bool:
        session = self._session
        if session is None:
            return False
        now = time.perf_counter()
        if session.progress is not None:
            try:
                session.progress(
                    Progress(
                        session.candidate, iteration, objective, infeasibility,
                        now - session.started,
                    )
                )
            except Exception:  # a broken progress sink must not break the plan
                _LOG.exception("progress callback failed")
        if session.cancel is not None and session.cancel.is_set():
            session.stop_reason = "cancelled"
            return True
        if now > session.deadline:
            session.stop_reason = "timeout"
            return True
        if (
            session.solve_cap is not None
            and iteration >= session.solve_cap
            and infeasibility > _SCREEN_NEAR_FEASIBLE
        ):
            session.capped = True
            return True
        # The limit applies to each solve; Ipopt's own max_iter is fixed at build time.
        return iteration >= session.max_iterations

    # -----------------------------------------------------------------------------------------

    def _failure(
        self, scenario: Scenario, status: str, message: str, started: float
    ) -> PlanResult:
        session = self._session
        if session is None:
            return PlanResult.failure(scenario, status, message, started)
        return PlanResult.failure(scenario, status, message, started, session.iterations,
                                  session.build_time)

    @staticmethod
    def _stop_message(reason: str, scenario: Scenario) -> str:
        if reason == "timeout":
            return f"timeout: no plan within max_solve_time = {scenario.solver.max_solve_time} s"
        return "cancelled: the solve was stopped on request"

    def _describe(self, solution: _Solution, scenario: Scenario) -> str:
        if solution.verified:
            tf = solution.vehicles[0].final_time
            return f"planned {scenario.vehicle_count} vehicles to the goal in {tf:.2f} s"
        if solution.status in ("timeout", "cancelled"):
            return self._stop_message(solution.status, scenario)
        return f"solver failed ({solution.status}): " + self._describe_violations(
            solution, scenario
        )

    def _describe_violations(self, solution: _Solution, scenario: Scenario) -> str:
        transcription, _ = self.transcription(
            self.shape_for(scenario), scenario.solver.tolerance
        )
        tf = solution.vehicles[0].final_time if solution.vehicles else 0.0
        worst = transcription.violations(solution.decision, solution.parameters, tf)
        if not worst:
            return "no constraint is violated at the last iterate"
        names = scenario.vehicle_names
        parts = []
        for amount, kind, indices, at in worst[:3]:
            if kind == "separation":
                who = f"{names[indices[0]]} separation from {names[indices[1]]}"
            elif kind == "obstacle":
                vehicle, slot, point = indices
                obstacle = solution.world.obstacle_slots[vehicle, point, slot]
                who = f"{names[vehicle]} inside obstacle {obstacle}"
            else:
                who = f"{names[indices[0]]} {kind}"
            parts.append(f"{who} at t = {at:.1f} s (by {amount:.3g})")
        return "most violated: " + "; ".join(parts)

    def _describe_checks(self, scenario: Scenario, solution: _Solution) -> str:
        c = solution.checks
        if c is None:
            return "no trajectory"
        return (
            f"min obstacle clearance {c.min_obstacle_clearance:.4f} m, min separation "
            f"{c.min_separation:.4f} m (need {scenario.min_separation}), goal reached "
            f"{c.goal_reached}"
        )


@dataclass(frozen=True)
class _VerifiedChecks(PlanChecks):
    """PlanChecks plus what the verification loop needs: clearance to the inflated radius and
    the largest final distance to the goal centre."""

    min_obstacle_clearance_inflated: float = math.inf
    final_goal_distance: float = 0.0

    @classmethod
    def of(cls, scenario: Scenario, simulated, plans) -> _VerifiedChecks:
        base = check_paths(scenario, simulated, plans)
        final = max(
            math.hypot(p.x[-1] - scenario.goal.x, p.y[-1] - scenario.goal.y) for p in simulated
        )
        inflated = base.min_obstacle_clearance - scenario.obstacle_margin
        return cls(
            goal_reached=base.goal_reached,
            min_obstacle_clearance=base.min_obstacle_clearance,
            min_separation=base.min_separation,
            max_plan_deviation=base.max_plan_deviation,
            min_obstacle_clearance_inflated=inflated,
            final_goal_distance=final,
        )

    def public(self) -> PlanChecks:
        return PlanChecks(
            self.goal_reached, self.min_obstacle_clearance, self.min_separation,
            self.max_plan_deviation,
        )


def plan(scenario: Scenario, **kwargs) -> PlanResult:
    """Plan ``scenario`` with a fresh :class:`Planner` (see :meth:`Planner.plan`)."""
    return Planner().plan(scenario, **kwargs)
