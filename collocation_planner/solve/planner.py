"""Plan: turn a scenario into a verified multi-vehicle trajectory.

:class:`Planner` keeps one built NLP per problem shape (vehicles, obstacle slots, nodes) and
reuses it, so replanning costs a solve, not a rebuild. A plan runs these stages, each in its
own module:

1. a warm replan, if a previous plan of the same shape is given: one verified solve from its
   solution, multipliers and margins;
2. otherwise, or if that gives no verified plan, the candidates (:mod:`.screening`): the
   initial guesses, screened on a coarse mesh and carried to the full one (:mod:`.refinement`);
3. each candidate's simulation-verified solve (:mod:`.verification`), with the watched
   obstacles of every clearance point reassigned as the path moves (:mod:`.active_set`).

The best verified candidate is the plan. A failed plan is a :class:`~.result.PlanResult`
with ``success = False`` and the reason, never an exception.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import threading
import time
import traceback
from collections import OrderedDict
from collections.abc import Callable

import numpy as np

from collocation_planner.guesses.initial import NoRouteError
from collocation_planner.problem.collocation_method import CollocationMethod
from collocation_planner.problem.scenario import Scenario, SolverSettings
from collocation_planner.simulation.result import PlanResult, Progress
from collocation_planner.solve.continuation import (
    CONTINUATION_VEHICLES,
    FLEET_FINE_OPTIONS,
    FLEET_FINE_PROXIMAL,
    FLEET_ORDERING_OPTIONS,
    continued_size,
    continues,
    fleet_margins,
    tie_broken,
)
from collocation_planner.solve.refinement import refine, retimed_multipliers
from collocation_planner.solve.screening import (
    COARSE_NODES,
    Candidate,
    Stopped,
    candidates,
    resumed,
)
from collocation_planner.solve.session import CONVERGED, NEAR_FEASIBLE, Session, Solution
from collocation_planner.solve.verification import solve_verified
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.ipopt_monitor import FEASIBLE
from collocation_planner.transcriptions.layout import PROXIMAL_WEIGHT, ProblemShape, problem_shape
from collocation_planner.transcriptions.mesh import (
    CHORD_REACH,
    GRADE_ABOVE,
    RESCREEN_STRETCH,
    interval_lengths,
    mesh_fractions,
    turning_radius,
)
from collocation_planner.transcriptions.nlp_cache import NlpCache
from collocation_planner.transcriptions.radau.start import on_radau_points, radau_candidates
from collocation_planner.transcriptions.radau.transcription import (
    RadauShape,
    RadauTranscription,
    radau_shape,
)

__all__ = ["DEFAULT_SOLVER_OPTIONS", "WARM_CAP", "Planner", "plan", "scenario_shape"]

_LOG = logging.getLogger(__name__)

#: Built NLPs a Planner keeps (a plan uses two: the coarse screening mesh and the full one).
CACHED_SHAPES = 6

#: A warm replan still far from feasible (:data:`.session.NEAR_FEASIBLE`) after this many
#: iterations is abandoned for a cold plan: from a non-unique minimum-time path a warm solve
#: can take far longer than planning afresh (see docs/performance.md).
WARM_CAP = 30

#: On a graded mesh (a far goal) a fine solve or verification round still far from feasible
#: (:data:`.session.NEAR_FEASIBLE`) after this many iterations is stopped, so that the next
#: candidate or fallback starts: a solve that long had wandered off (tf 100-40000 s, hundreds
#: of restoration phases) and none that reached the scenario's 3000 converged, while the
#: longest that converged took 1242 (docs/performance.md, "Far goals").
FINE_CAP = 1500

#: On a graded mesh a fine solve that is infeasible again this many iterations after its
#: first feasible iterate is stopped and answers with its cheapest feasible iterate: from a
#: good coarse optimum the fine solves reached a feasible point within 26-37 iterations and
#: then wandered off ((350, 350): 1242 iterations to a 0.4 % better tf; docs/performance.md,
#: "Far goals").
AFTER_FEASIBLE = 200

#: Ipopt options, each measured on this NLP (docs/performance.md, "MUMPS options").
DEFAULT_SOLVER_OPTIONS = {
    "ipopt.linear_solver": "mumps",
    # Iteration limits come from the scenario, enforced per solve by the iteration hook.
    "ipopt.max_iter": 100000,
    # MC64 permuting scaling made single iterations on this KKT system 50x slower.
    "ipopt.mumps_permuting_scaling": 0,
    # QAMD ordering: tf enters every defect, a quasi-dense row it detects; faster at large N.
    "ipopt.mumps_pivot_order": 6,
    # Iterative refinement only when the residual asks for it: same iterations, less time.
    "ipopt.min_refinement_steps": 0,
    # The NLP is scaled by its units (m, rad, s ~ 1-150); MUMPS's scaling only costs time.
    "ipopt.mumps_scaling": 0,
    # Start from the given multipliers (zeros on a cold start) with a small barrier, which
    # halves cold iterations and makes warm replans a few iterations long.
    "ipopt.warm_start_init_point": "yes",
    "ipopt.mu_init": 1e-3,
}


def scenario_shape(
    scenario: Scenario, checks_per_interval: int = 1
) -> ProblemShape | RadauShape:
    """The NLP shape of ``scenario`` with its own collocation method
    (:func:`.layout.problem_shape` or :func:`.transcription_radau.radau_shape`)."""
    method = scenario.collocation
    if method.is_radau:
        return radau_shape(scenario, method.segments, method.degree, checks_per_interval)
    return problem_shape(scenario, checks_per_interval)


#: Ipopt options of the cold solves (no multipliers given) on a graded mesh (a far goal,
#: :mod:`.mesh`), over the defaults. A cold start from zero multipliers leaves the
#: Lagrangian's Hessian without constraint curvature: with nothing else on the positions (no
#: obstacle rows near) the first Newton step is 1e7 long and Ipopt never recovers (measured:
#: open ground, goal at (-300, 0), N = 33: 3000 iterations, no plan). Ipopt's own
#: least-squares multiplier estimate gives the first step its curvature (51 iterations).
#: Solves with multipliers (warm starts, the coarse-to-fine transfer) keep the defaults:
#: an estimate at a refined coarse solution cost 40 iterations of growing regularisation.
#: The larger first barrier keeps the cold (screening) solve of a far goal from wandering:
#: with mu_init = 1e-3 the coarse route solve of the seed field to (1000, 15) took 160
#: iterations to a local optimum 10 % slower, whose fine solve failed after 2940
#: (docs/performance.md, "Far goals").
GRADED_COLD_OPTIONS = {"ipopt.warm_start_init_point": "no", "ipopt.mu_init": 0.1}

#: Ipopt options of every Hermite-Simpson solve of a far goal (one whose coarse screening
#: mesh is graded, :func:`row_scaled`), over the defaults: each row of
#: g is scaled at the starting point so that its largest derivative is at most 1 (Ipopt's
#: gradient-based scaling; its default bound, 100, scales almost nothing of a near NLP). A far
#: NLP's rows span three orders there, from the yaw rows (1) through the defects of its long
#: intervals (hV, up to 60 m/rad) to the obstacle rows in m^2 hundreds of metres from their
#: obstacle (2d, up to 1200 m): the route's coarse solves took 126-315 iterations in a third
#: of the far goals measured, with the Hessian regularised by up to 1e11 and restoration
#: phases; with the rows scaled a median of 39 (docs/performance.md, "Far goals"). The fine
#: NLP needs it as much as the coarse one it starts from, even on an even mesh: with the
#: coarse solves scaled alone fine solves wandered for thousands of iterations.
GRADED_OPTIONS = {"ipopt.nlp_scaling_max_gradient": 1.0}


#: Near obstacles a far goal's first coarse screen (N = 17) has intervals of at most this
#: many times their distance to the obstacle's edge plus a turning radius
#: (:data:`.mesh.CHORD_REACH`; None: the stretch bound alone; a detour on the first screen is
#: screened again on the other mesh). Without the floor the first long interval past the
#: seed field inflated its last obstacles by its chord margin (up to 14 m): the coarse optima
#: to (800, 200), (900, 300) and (1000, 400) were detours (174-622 iterations), and fine
#: solves from optima near the field found worse local optima ((700, -700): 631 iterations in
#: all). With the far NLP's rows scaled the floor screens the 53 far goals measured in 6047
#: iterations instead of 10005, every tf within 0.1 % (docs/performance.md, "Far goals").
#: Before the row scaling the same floor had lost two far goals' plans, so it is measured
#: with the scaling only.
SCREEN_CHORD_REACH: float | None = CHORD_REACH


def row_scaled(scenario: Scenario) -> bool:
    """Whether ``scenario``'s NLPs get :data:`GRADED_OPTIONS`: a far goal (its coarse
    screening mesh is graded) planned with Hermite-Simpson (Radau far plans are unmeasured
    with it and keep the defaults)."""
    return (not scenario.collocation.is_radau
            and bool(mesh_fractions(scenario, COARSE_NODES)))


#: Ipopt options of warm replans (a previous plan's solution and multipliers), over the
#: defaults: a start that is nearly optimal should stay near its bounds and active
#: constraints rather than be pushed 1e-3 into the interior, and needs a smaller barrier.
#: Measured (docs/performance.md, "Warm replans"): with every start moved 0.5 m along its
#: heading, the defaults fell back to cold plans on near-goal, four vehicles, the disturbed
#: seed and 8 vehicles (189-309 iterations); these converged warm in 10, 31, 18 and 9.
WARM_OPTIONS = {
    "ipopt.mu_init": 1e-4,
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
}

#: Proximal weight [1/rad^2] of a warm replan of a fleet of :data:`.layout.PROXIMAL_VEHICLES`
#: to :data:`.continuation.CONTINUATION_VEHICLES` - 1 vehicles, over the cold stages'
#: :data:`.layout.PROXIMAL_WEIGHT`: its reference is the previous plan, whose paths the moved
#: starts barely change, so a stiffer pull there saves iterations (docs/performance.md,
#: "Fleets: 8 vehicles with the proximal tie-break, per stage").
WARM_PROXIMAL_WEIGHT = 1.0

#: Ipopt options of every proximal fleet's warm replans (:data:`.layout.PROXIMAL_VEHICLES`
#: or more vehicles), over :data:`WARM_OPTIONS`: a moved start moves every separation row
#: the previous plan held at its bound, and from slacks and multipliers pushed only 1e-6 off
#: their bounds the first ten steps were cut by the fraction to the boundary to 0.3-20 %
#: (docs/performance.md, "Fleets: 8 vehicles with the proximal tie-break, per stage").
#:
#: The start is near the new optimum, so each barrier problem is solved loosely
#: (``barrier_tol_factor`` 300 against 10) and the barrier falls faster
#: (``mu_superlinear_decrease_power`` 1.9 against 1.5): the replan spends its iterations on
#: the moved starts, not on re-centring at every barrier value. A start moved back makes the
#: filter cut the first steps to 1-3 % for ten iterations; the watchdog, tried after 5 such
#: steps instead of 10, takes the full ones. Together: the 8-vehicle benchmark replan 20 -> 17
#: iterations, starts moved -0.3 m warm in 17 (a cold plan of 159 before), 7 vehicles moved
#: +1.5 m warm in 38 (cold, 371), 5-10 vehicles over five moves 833 -> 616 iterations; a
#: ``barrier_tol_factor`` of 500 or more sent a start moved back to a cold plan. Its steps
#: are taken without the residual check (and refinement) of each linear solve
#: (``fast_step_computation``): the same iterations and tf on the 50 replans measured (5-10
#: vehicles), 7-13 % less time (docs/performance.md, "Fleets: the 8-vehicle warm replan, per
#: part"). On 12, 13, 14 and 16 vehicles, over 33 moved starts, 9 cold fallbacks -> 3
#: (docs/performance.md, "Fleets: warm replans of 12-16 vehicles").
FLEET_WARM_OPTIONS = {
    "ipopt.mu_init": 1e-3,
    "ipopt.warm_start_bound_push": 1e-3,
    "ipopt.warm_start_slack_bound_push": 1e-3,
    "ipopt.warm_start_mult_bound_push": 1e-3,
    "ipopt.barrier_tol_factor": 300.0,
    "ipopt.mu_superlinear_decrease_power": 1.9,
    "ipopt.watchdog_shortened_iter_trigger": 5,
    "ipopt.fast_step_computation": "yes",
}


class Planner:
    """Plans scenarios, reusing one built NLP per problem shape.

    Args:
        solver_options: extra CasADi/Ipopt options (``"ipopt.<name>": value``).
        checks_per_interval: clearance points enforced inside every collocation interval.
        method: the transcription (:class:`~.collocation_method.CollocationMethod`) that
            overrides every scenario's own (``scenario.collocation``); None plans each
            scenario with its own method. :meth:`plan` may override both per plan.
        cache: where built NLPs are kept across processes (:mod:`.nlp_cache`); None: what
            ``$COLLOCATION_PLANNER_CACHE`` names (by default no cache). What this Planner
            builds is written there after each :meth:`plan` or :meth:`prepare`.
        on_build: called with True when an NLP build starts and with False when it ends
            (a build has no iteration hook, so whoever waits for a plan learns this way that
            it cannot be stopped for a while; :mod:`.solver_process`).

    A Planner runs one plan at a time; use one per thread.
    """

    def __init__(
        self, solver_options: dict | None = None, checks_per_interval: int = 1,
        method: CollocationMethod | None = None, cache: NlpCache | None = None,
        on_build: Callable[[bool], None] | None = None,
    ) -> None:
        self._on_build = on_build
        self.cache = cache if cache is not None else NlpCache.from_environment()
        self._solver_options = dict(solver_options or {})
        self._checks_per_interval = checks_per_interval
        self.method = method
        # Most recently used last; bounded, since a node whose N changes at runtime would
        # otherwise keep every NLP it ever built.
        self._transcriptions: OrderedDict[
            tuple[ProblemShape | RadauShape, float, bool], Transcription
        ] = OrderedDict()
        self._session: Session | None = None

    @property
    def cached_shapes(self) -> int:
        """How many built NLPs this Planner holds (at most ``CACHED_SHAPES``)."""
        return len(self._transcriptions)

    def _effective(self, scenario: Scenario) -> Scenario:
        """``scenario`` with this Planner's method, if it has one."""
        return scenario if self.method is None else self.method.apply(scenario)

    def shape_for(self, scenario: Scenario) -> ProblemShape | RadauShape:
        """The NLP shape this Planner builds for ``scenario`` (:func:`scenario_shape` of it
        with this Planner's method, if it has one)."""
        return scenario_shape(self._effective(scenario), self._checks_per_interval)

    def prepare(self, scenario: Scenario) -> float:
        """Build the NLP ``scenario`` needs ahead of its first plan; the seconds it took
        (0 if it was built)."""
        try:
            started = time.perf_counter()
            built, elapsed = self.transcription(self.shape_for(scenario),
                                                scenario.solver.tolerance,
                                                row_scaled(self._effective(scenario)))
            built.prepare_variants()  # a node's first replan should not build one
            return time.perf_counter() - started if elapsed > 0.0 else 0.0
        finally:
            self._save_built()

    def close(self) -> None:
        """Drop the built NLPs (the :class:`~.solver_process.SolverProcess` interface)."""
        self._transcriptions.clear()

    def transcription(
        self, shape: ProblemShape | RadauShape, tolerance: float = SolverSettings.tolerance,
        scaled: bool = False,
    ) -> tuple[Transcription, float]:
        """The built NLP for ``shape`` and the time spent building it now [s] (0 if cached);
        ``scaled``: with :data:`GRADED_OPTIONS` (:func:`row_scaled` says which scenarios
        want it).

        Ipopt fixes its options when the solver is built, so they are part of the cache key.
        """
        key = (shape, tolerance, scaled)
        if key in self._transcriptions:
            self._transcriptions.move_to_end(key)
            return self._transcriptions[key], 0.0
        if self._on_build is not None:
            self._on_build(True)
        try:
            built, elapsed = self._new_transcription(shape, tolerance, scaled)
        finally:
            if self._on_build is not None:
                self._on_build(False)
        self._transcriptions[key] = built
        while len(self._transcriptions) > CACHED_SHAPES:
            self._transcriptions.popitem(last=False)
        if self._session is not None:
            self._session.build_time += elapsed
        return built, elapsed

    def _new_transcription(self, shape: ProblemShape | RadauShape, tolerance: float,
                           scaled: bool) -> tuple[Transcription, float]:
        """A new NLP for ``shape`` and its build time [s]."""
        started = time.perf_counter()
        continued = (isinstance(shape, ProblemShape)
                     and continued_size(shape.vehicles, shape.nodes, COARSE_NODES))
        # The defaults, then what the shape asks for, then this Planner's own options.
        options = dict(DEFAULT_SOLVER_OPTIONS)
        if isinstance(shape, ProblemShape) and shape.vehicles >= CONTINUATION_VEHICLES:
            options.update(FLEET_ORDERING_OPTIONS)
        if continued:
            options.update(FLEET_FINE_OPTIONS)
        if scaled:
            options.update(GRADED_OPTIONS)
        options.update(self._solver_options)
        options["ipopt.tol"] = tolerance
        warm_options = WARM_OPTIONS
        if getattr(shape, "proximal", False):
            warm_options = {**WARM_OPTIONS, **FLEET_WARM_OPTIONS}
        kind = RadauTranscription if isinstance(shape, RadauShape) else Transcription
        built = kind(shape, options, on_iteration=self._on_iteration, cache=self.cache,
                     cold_options=GRADED_COLD_OPTIONS if getattr(shape, "mesh", ()) else None,
                     warm_options=warm_options,
                     proximal_weight=FLEET_FINE_PROXIMAL if continued else PROXIMAL_WEIGHT)
        return built, time.perf_counter() - started

    def _save_built(self) -> None:
        """Hand the NLPs built since the last call to the cache (written in the background,
        so that no plan waits for it)."""
        for built in self._transcriptions.values():
            built.save_derivatives()

    def _coarse(
        self, scenario: Scenario, stretch: float | None = None, chord_reach: float | None = None
    ) -> Transcription:
        """The Hermite-Simpson NLP of ``scenario``, whatever this Planner's method (a Radau
        plan screens its guesses on the coarse Hermite-Simpson mesh); ``stretch`` bounds a
        graded mesh's intervals (the last fallback's :data:`.mesh.RESCREEN_STRETCH`),
        ``chord_reach`` those near obstacles (the first screen's
        :data:`SCREEN_CHORD_REACH`)."""
        shape = problem_shape(scenario, self._checks_per_interval, stretch, chord_reach)
        return self.transcription(shape, scenario.solver.tolerance, row_scaled(scenario))[0]

    def _rescreen_differs(self, scenario: Scenario) -> bool:
        """Whether the fallback's coarse mesh differs from the first screen's (else it would
        repeat it); a fine mesh too small for screening has none."""
        if scenario.nodes < 1.5 * COARSE_NODES:
            return False
        coarse = scenario.replace(nodes=COARSE_NODES)
        return (problem_shape(coarse, self._checks_per_interval, RESCREEN_STRETCH)
                != problem_shape(coarse, self._checks_per_interval))

    @staticmethod
    def _rows_of(shape: ProblemShape | RadauShape, warm_start: PlanResult | None
                 ) -> ProblemShape | RadauShape:
        """``shape`` with the separation rows ``warm_start`` was solved with, if it watches
        pairs (:mod:`.pair_watch`) and ``warm_start`` is a Hermite-Simpson plan of its size."""
        if (isinstance(shape, ProblemShape) and shape.watched_pairs and warm_start is not None
                and warm_start.method == "hermite_simpson" and warm_start.nodes == shape.nodes
                and len(warm_start.vehicles) == shape.vehicles):
            return dataclasses.replace(shape, watched_pairs=warm_start.watched_pairs)
        return shape

    def _built(self, scenario: Scenario, shape: ProblemShape | RadauShape | None = None
               ) -> Transcription:
        """The NLP of ``shape`` (default: that of ``scenario``, which carries the method it
        is planned with)."""
        if shape is None:
            shape = scenario_shape(scenario, self._checks_per_interval)
        return self.transcription(shape, scenario.solver.tolerance, row_scaled(scenario))[0]

    def _screening(self, scenario: Scenario) -> Transcription:
        """The coarse NLP a cold Hermite-Simpson plan screens its guesses on: a graded
        mesh gets the chord floor near obstacles (:data:`SCREEN_CHORD_REACH`; an even mesh,
        every near scenario, is unchanged)."""
        return self._coarse(scenario, chord_reach=SCREEN_CHORD_REACH)

    # -----------------------------------------------------------------------------------------

    def plan(
        self,
        scenario: Scenario,
        *,
        warm_start: PlanResult | None = None,
        progress: Callable[[Progress], None] | None = None,
        cancel: threading.Event | None = None,
        method: CollocationMethod | None = None,
    ) -> PlanResult:
        """Plan every vehicle of ``scenario`` to the goal; never raises for a valid scenario.

        Args:
            scenario: the problem.
            warm_start: a previous plan of the same shape; its solution is the first guess.
            progress: called with a :class:`~.result.Progress` at every Ipopt iteration.
            cancel: set it from another thread to stop the solve ("cancelled").
            method: the transcription for this plan only (default: the Planner's, else the
                scenario's own); a warm start is used only if it was planned with the same
                method and sizes.
        """
        # From here on the scenario carries the method it is planned with.
        scenario = self._effective(scenario) if method is None else method.apply(scenario)
        started = time.perf_counter()
        self._session = session = Session(
            started=started,
            deadline=started + scenario.solver.max_solve_time,
            max_iterations=scenario.solver.max_iterations,
            cancel=cancel,
            progress=progress,
        )
        try:
            shape = scenario_shape(scenario, self._checks_per_interval)
            warm_shape = self._rows_of(shape, warm_start)
            if warm_shape != shape:
                # A warm start solved on other watched pairs replans on its own NLP; if that
                # does not verify, the cold plan takes the rows this scenario's guess watches.
                result = self._plan(session, scenario, self._built(scenario, warm_shape),
                                    warm_start, cold=False)
                if result is not None:
                    return result
                warm_start = None
            transcription = self._built(scenario, shape)
            result = self._plan(session, scenario, transcription, warm_start)
            if (not result.success and not session.stop_reason
                    and getattr(transcription.shape, "watched_pairs", ())):
                # The replay checks every pair, the NLP only the watched ones: a plan it
                # rejected (an unwatched pair came near) is planned again with every row.
                every = dataclasses.replace(transcription.shape, watched_pairs=())
                result = self._plan(session, scenario, self._built(scenario, every), None)
            return result
        except Exception as error:  # a planner in a robot's stack answers, it does not crash
            _LOG.error("plan failed with an exception:\n%s", traceback.format_exc())
            return _failure(
                session, scenario, "error", f"internal error: {type(error).__name__}: {error}"
            )
        finally:
            self._session = None
            self._save_built()

    def _plan(
        self,
        session: Session,
        scenario: Scenario,
        transcription: Transcription,
        warm_start: PlanResult | None,
        cold: bool = True,
    ) -> PlanResult | None:
        """The plan from ``warm_start`` if it verifies, else (if ``cold``, else None) the
        cold plan in the time left."""
        solutions: list[Solution] = []
        if (warm_start is not None and warm_start.decision is None
                and len(warm_start.vehicles) == scenario.vehicle_count):
            # A trajectory without its decision vector (a plan re-timed by receding-horizon
            # replanning): its cubic on this mesh, with its multipliers re-timed too; on
            # Radau's state points without multipliers (their rows follow the polynomials).
            if isinstance(transcription, RadauTranscription):
                z = on_radau_points(scenario, transcription, warm_start.final_time,
                                    warm_start.vehicles)
                multipliers = None
            else:
                z = refine(scenario, transcription, warm_start.vehicles)
                multipliers = retimed_multipliers(scenario, transcription, z, warm_start)
            warm_start = dataclasses.replace(warm_start, nodes=transcription.shape.nodes,
                                             decision=z, multipliers=multipliers)
        if (
            warm_start is not None
            and warm_start.decision is not None
            and warm_start.nodes == transcription.shape.nodes
            and _same_method(warm_start, transcription)
            and len(warm_start.vehicles) == scenario.vehicle_count
            and warm_start.decision.size == transcription.layout.size
        ):
            if (warm_start.multipliers is not None
                    and warm_start.multipliers[1].size != transcription.constraint_count):
                # Multipliers of other rows (another NLP of the same variables) fit none of
                # these: the solution alone is the start.
                warm_start = dataclasses.replace(warm_start, multipliers=None)
            warm = _warm_solve(session, scenario, transcription, warm_start)
            if warm is not None:
                solutions.append(warm)
        # A warm start that gave no verified plan (stuck at its cap, or converged to one the
        # simulation rejects) is followed by a cold plan in the time left.
        if not any(s.verified for s in solutions) and not session.stop_reason and cold:
            stopped: list[Stopped] = []
            try:
                if scenario.collocation.is_radau:
                    starts = radau_candidates(session, scenario, transcription, self._coarse)
                else:
                    # The first screen is on the chord-floored coarse mesh; a detour there
                    # is screened again on the unfloored one.
                    starts = candidates(session, scenario, transcription, self._screening,
                                        stopped, self._coarse)
            except NoRouteError as error:
                return _failure(session, scenario, "no_route", str(error))
            solutions += self._solve_candidates(session, scenario, transcription, starts)
            # A far goal whose candidates converged but all failed the simulation: the
            # guesses the screening cap stopped get their full coarse solve and a fine one,
            # whose plan may pass. Never reached when one verifies (the far-goal benchmark's
            # plans are unchanged), nor after an infeasible one (there the fine mesh, not the
            # guess, failed; docs/performance.md, "Far goals").
            if (stopped and not session.stop_reason
                    and not any(s.verified for s in solutions)
                    and any(s.status == "verification_failed" for s in solutions)):
                more = resumed(session, scenario, transcription, self._screening, stopped)
                solutions += self._solve_candidates(session, scenario, transcription, more)
            # Still none verified on a graded mesh: screen the guesses again on a coarse mesh
            # with shorter intervals, where the coarse optimum cannot weave (the seed field to
            # (700, 700): 180 m coarse intervals, every fine plan from there failed).
            if (getattr(transcription.shape, "mesh", ()) and not session.stop_reason
                    and not any(s.verified for s in solutions)
                    and not scenario.collocation.is_radau
                    and self._rescreen_differs(scenario)):
                more = candidates(session, scenario, transcription,
                                  functools.partial(self._coarse, stretch=RESCREEN_STRETCH))
                solutions += self._solve_candidates(session, scenario, transcription, more)
        if not cold and not session.stop_reason and not any(s.verified for s in solutions):
            return None
        if not solutions:
            reason = session.stop_reason
            note = _mesh_note(scenario, transcription) if reason == "timeout" else ""
            return _failure(session, scenario, reason, _stop_message(reason, scenario) + note)
        return _result(session, scenario, transcription, solutions)

    @staticmethod
    def _solve_candidates(
        session: Session, scenario: Scenario, transcription: Transcription,
        starts: list[Candidate],
    ) -> list[Solution]:
        """Each candidate's verified solve, in order (cheapest coarse optimum first), until
        a timeout or cancel; on a graded mesh until the first verified one."""
        solutions: list[Solution] = []
        graded = bool(getattr(transcription.shape, "mesh", ()))
        for label, z0, multipliers in starts:
            if session.stop_reason:
                break
            # On a graded mesh (a far goal) the first verified plan is the answer: a later
            # candidate (its coarse optimum within SCREEN_TOLERANCE of the first's) never
            # gave a better tf over the 53 far goals measured, yet cost 10-70 iterations
            # more, and before it was capped its verification rounds ran to 925 iterations
            # after a 15-iteration verified plan (the seed field to (250, 15);
            # docs/performance.md, "Far goals").
            if graded and any(s.verified for s in solutions):
                break
            if graded:
                session.solve_cap = FINE_CAP
                session.after_feasible = AFTER_FEASIBLE
            try:
                solution = _candidate_verified(session, scenario, transcription, label, z0,
                                               multipliers)
                # A fleet's tie-break keeps each verification round near the previous one,
                # so a crossing between the separation's rows can stay where it is (6
                # vehicles: 2.247 m over every round); the scenario's own cost, solved from
                # the same start, moves it (docs/performance.md, "Fleets: a tie-break").
                if (solution.status == "verification_failed" and not session.stop_reason
                        and transcription.proximal_weight):
                    solutions.append(solution)
                    with transcription.weighted(0.0):
                        solution = _candidate_verified(session, scenario, transcription,
                                                       label, z0, multipliers)
            finally:
                session.solve_cap, session.capped = None, False
                session.after_feasible = None
            solutions.append(solution)
            if solution.status in ("timeout", "cancelled"):
                break
        return solutions

    def _on_iteration(self, iteration: int, objective: float, infeasibility: float) -> bool:
        """Ipopt's iteration hook: report progress; True stops the solve (cancel, time limit,
        the session's iteration cap or the scenario's iteration limit)."""
        session = self._session
        if session is None:
            return False
        session.report(iteration, objective, infeasibility)
        if iteration == 0:  # a new solve: its first feasible iterate is still to come
            session.feasible_at = None
        if session.cancel is not None and session.cancel.is_set():
            session.stop_reason = "cancelled"
            return True
        if time.perf_counter() > session.deadline:
            session.stop_reason = "timeout"
            return True
        if (
            session.solve_cap is not None
            and iteration >= session.solve_cap
            and infeasibility > NEAR_FEASIBLE
        ):
            session.capped = True
            return True
        if infeasibility <= FEASIBLE and session.feasible_at is None:
            session.feasible_at = iteration
        if (session.after_feasible is not None and session.feasible_at is not None
                and iteration >= session.feasible_at + session.after_feasible
                and infeasibility > NEAR_FEASIBLE):
            return True
        # The limit applies to each solve; Ipopt's own max_iter is fixed at build time.
        return iteration >= session.max_iterations


def _candidate_verified(
    session: Session, scenario: Scenario, transcription: Transcription, label: str,
    z0: np.ndarray, multipliers: tuple[np.ndarray, np.ndarray] | None,
) -> Solution:
    """A cold candidate's verified solve, with the margins and steering-change weight a
    fleet starts with (:func:`.continuation.fleet_margins`, :func:`.continuation.tie_broken`;
    the proximal tie-break's margins only while its weight is on)."""
    return solve_verified(
        session, tie_broken(scenario, COARSE_NODES), transcription, label, z0, multipliers,
        margins=fleet_margins(scenario, COARSE_NODES, bool(transcription.proximal_weight)),
        resolve_multipliers=not continues(scenario, COARSE_NODES),
    )


def _warm_solve(
    session: Session, scenario: Scenario, transcription: Transcription, warm_start: PlanResult
) -> Solution | None:
    """The verified solve from ``warm_start``; None if it was stuck at :data:`WARM_CAP`.

    A replan of a nearby world has nearly the same collocation error, so it starts from the
    margins its predecessor needed instead of measuring them again.
    """
    session.solve_cap, session.warm = WARM_CAP, True
    weight = WARM_PROXIMAL_WEIGHT if scenario.vehicle_count < CONTINUATION_VEHICLES else None
    try:
        with transcription.weighted(weight):
            warm = solve_verified(
                session, scenario, transcription, "warm", warm_start.decision,
                warm_start.multipliers, warm_start.margins,
            )
    finally:
        session.solve_cap, session.warm = None, False
    capped, session.capped = session.capped, False
    return None if capped else warm  # a stuck warm solve is not worth reporting


def _result(
    session: Session, scenario: Scenario, transcription: Transcription,
    solutions: list[Solution],
) -> PlanResult:
    """The plan: the best verified solution, else the one that came closest."""
    good = [s for s in solutions if s.verified]
    if good:
        best = min(good, key=lambda s: s.objective)
    else:
        # Report the candidate that came closest: a converged-but-unverified one first.
        best = next((s for s in solutions if s.status in CONVERGED), solutions[-1])
    elapsed = time.perf_counter() - session.started
    return PlanResult(
        success=best.verified,
        status=best.status,
        message=best.note or _describe(best, scenario, transcription),
        final_time=float(best.vehicles[0].final_time) if best.vehicles else math.nan,
        nodes=transcription.shape.nodes,
        **_sizes(transcription),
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
        obstacle_slots=best.world.obstacle_slots if best.world is not None else None,
        watched_pairs=getattr(transcription.shape, "watched_pairs", ()),
    )


def _sizes(transcription: Transcription) -> dict:
    """The result's method, segments and degree (Hermite-Simpson: N - 1 cubic intervals)."""
    shape = transcription.shape
    if isinstance(shape, RadauShape):
        return {"method": "radau", "segments": shape.segments, "degree": shape.degree}
    return {"method": "hermite_simpson", "segments": shape.nodes - 1, "degree": 3}


def _same_method(warm_start: PlanResult, transcription: Transcription) -> bool:
    """Whether ``warm_start`` was planned by ``transcription``'s method and sizes (two Radau
    sizes can share a decision vector length)."""
    sizes = _sizes(transcription)
    if sizes["method"] != "radau":
        return warm_start.method == "hermite_simpson"
    return (warm_start.method, warm_start.segments, warm_start.degree) == tuple(sizes.values())


def _failure(session: Session, scenario: Scenario, status: str, message: str) -> PlanResult:
    return PlanResult.failure(
        scenario, status, message, session.started, session.iterations, session.build_time
    )


def _stop_message(reason: str, scenario: Scenario) -> str:
    if reason == "timeout":
        return f"timeout: no plan within max_solve_time = {scenario.solver.max_solve_time} s"
    return "cancelled: the solve was stopped on request"


def _describe(solution: Solution, scenario: Scenario, transcription: Transcription) -> str:
    if solution.verified:
        tf = solution.vehicles[0].final_time
        return f"planned {scenario.vehicle_count} vehicles to the goal in {tf:.2f} s"
    if solution.status == "timeout":
        return _stop_message(solution.status, scenario) + _mesh_note(scenario, transcription)
    if solution.status == "cancelled":
        return _stop_message(solution.status, scenario)
    return f"solver failed ({solution.status}): " + _describe_violations(
        solution, scenario, transcription
    ) + _mesh_note(scenario, transcription)


def _mesh_note(scenario: Scenario, transcription: Transcription) -> str:
    """For a failure on a graded mesh (a far goal): that the mesh, not the world, may be
    what has no solution, with the mesh's longest interval (in travel along the longest
    route and in turning radii) and the node count from which even intervals would resolve
    a turn."""
    shape = transcription.shape
    if not getattr(shape, "mesh", ()):
        return ""
    share = float(max(shape.interval_fractions))
    # A graded mesh exists only where every vehicle has a route, so the lengths do too.
    lengths = interval_lengths(scenario, shape.mesh)
    radius = turning_radius(scenario)
    route = float(lengths.sum())
    even = math.ceil(route / (GRADE_ABOVE * radius)) + 1
    return (f"; the goal is far for N = {shape.nodes}: its graded mesh has intervals up to "
            f"{lengths.max():.0f} m ({lengths.max() / radius:.0f} turning radii of "
            f"{radius:.1f} m, {100.0 * share:.1f} % of tf) along a {route:.0f} m route, so the "
            "mesh may be too coarse, not the world infeasible; even intervals would resolve "
            f"a turn from N = {even} on; a nearer waypoint (a few hundred metres) plans more "
            "reliably")


def _describe_violations(
    solution: Solution, scenario: Scenario, transcription: Transcription
) -> str:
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


def plan(scenario: Scenario, **kwargs) -> PlanResult:
    """Plan ``scenario`` with a fresh :class:`Planner` (see :meth:`Planner.plan`)."""
    return Planner().plan(scenario, **kwargs)
