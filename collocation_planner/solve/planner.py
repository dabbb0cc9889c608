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
from collocation_planner.guesses.pair_watch import node_rows_near
from collocation_planner.problem.collocation_method import CollocationMethod
from collocation_planner.problem.scenario import Scenario, SolverSettings
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.simulation.result import PlanResult, Progress
from collocation_planner.solve.continuation import (
    continues,
    fleet_margins,
    tie_broken,
    tied_fleet,
    warm_proximal_weight,
)
from collocation_planner.solve.screening import (
    Candidate,
    Stopped,
    candidates,
    has_fallback,
    resumed,
)
from collocation_planner.solve.session import CONVERGED, Session, Solution
from collocation_planner.solve.verification import solve_verified
from collocation_planner.transcriptions.base import (
    CollocationTranscription,
    MethodImplementation,
    implementation,
)
from collocation_planner.transcriptions.layout import TranscriptionShape, problem_shape
from collocation_planner.transcriptions.mesh import (
    interval_lengths,
    mesh_fractions,
    turning_radius,
)
from collocation_planner.transcriptions.nlp_cache import NlpCache

__all__ = ["Planner", "nlp_options", "plan", "resumes_stopped", "row_scaled", "scenario_shape"]

_LOG = logging.getLogger(__name__)

#: Built NLPs a Planner keeps (a plan uses two: the coarse screening mesh and the full one).
CACHED_SHAPES = 6


def scenario_shape(
    scenario: Scenario, checks_per_interval: int = 1, tuning: Tuning = DEFAULT_TUNING
) -> TranscriptionShape:
    """The NLP shape of ``scenario`` with its own collocation method (the method's
    :attr:`~.transcription_base.MethodImplementation.shape`)."""
    return implementation(scenario.collocation.name).shape(scenario, checks_per_interval,
                                                           tuning)


def row_scaled(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> bool:
    """Whether ``scenario``'s NLPs get ``tuning.graded_options``: a far goal (its coarse
    screening mesh is graded) planned with Hermite-Simpson (Radau far plans are unmeasured
    with it and keep the defaults). The fine NLP needs it as much as the coarse one it
    starts from, even on an even mesh: with the coarse solves scaled alone fine solves
    wandered for thousands of iterations (docs/performance.md, "Far goals")."""
    return (implementation(scenario.collocation.name).far_goal_scaling
            and bool(mesh_fractions(scenario, tuning.coarse_nodes, tuning=tuning)))


def nlp_options(shape: TranscriptionShape, tuning: Tuning = DEFAULT_TUNING,
                scaled: bool = False) -> dict:
    """The Ipopt options (``"ipopt.<name>": value``) of ``shape``'s NLP: the tuning's
    ``solver_options``, then the sets the shape asks for; ``scaled``: a far goal's
    (:func:`row_scaled`)."""
    sets = ["solver_options"]
    if shape.fleet_ordered(tuning):
        sets.append("fleet_ordering_options")
    if shape.continued(tuning):
        sets.append("fleet_fine_options")
    if scaled:
        sets.append("graded_options")
        if not shape.separation_at_nodes:
            sets.append("graded_few_vehicles_options")
    return tuning.ipopt(*sets)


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
        tuning: how plans are searched for (:class:`~.tuning.Tuning`: Ipopt option sets,
            caps, margins, thresholds); None: ``Tuning()``.
        on_build: called with True when an NLP build starts and with False when it ends
            (a build has no iteration hook, so whoever waits for a plan learns this way that
            it cannot be stopped for a while; :mod:`.solver_process`).

    A Planner runs one plan at a time; use one per thread.
    """

    def __init__(
        self, solver_options: dict | None = None, checks_per_interval: int = 1,
        method: CollocationMethod | None = None, cache: NlpCache | None = None,
        tuning: Tuning | None = None, on_build: Callable[[bool], None] | None = None,
    ) -> None:
        self.tuning = DEFAULT_TUNING if tuning is None else tuning
        self._on_build = on_build
        self.cache = cache if cache is not None else NlpCache.from_environment()
        self._solver_options = dict(solver_options or {})
        self._checks_per_interval = checks_per_interval
        self.method = method
        # Most recently used last; bounded, since a node whose N changes at runtime would
        # otherwise keep every NLP it ever built.
        self._transcriptions: OrderedDict[
            tuple[TranscriptionShape, float, bool], CollocationTranscription
        ] = OrderedDict()
        self._session: Session | None = None

    @property
    def cached_shapes(self) -> int:
        """How many built NLPs this Planner holds (at most ``CACHED_SHAPES``)."""
        return len(self._transcriptions)

    def _effective(self, scenario: Scenario) -> Scenario:
        """``scenario`` with this Planner's method, if it has one."""
        return scenario if self.method is None else scenario.with_method(self.method)

    def shape_for(self, scenario: Scenario) -> TranscriptionShape:
        """The NLP shape this Planner builds for ``scenario`` (:func:`scenario_shape` of it
        with this Planner's method, if it has one)."""
        return scenario_shape(self._effective(scenario), self._checks_per_interval,
                              self.tuning)

    def prepare(self, scenario: Scenario) -> float:
        """Build the NLP ``scenario`` needs ahead of its first plan; the seconds it took
        (0 if it was built)."""
        try:
            started = time.perf_counter()
            built, elapsed = self.transcription(self.shape_for(scenario),
                                                scenario.solver.tolerance,
                                                row_scaled(self._effective(scenario), self.tuning))
            built.prepare_variants()  # a node's first replan should not build one
            return time.perf_counter() - started if elapsed > 0.0 else 0.0
        finally:
            self._save_built()

    def close(self) -> None:
        """Drop the built NLPs (the :class:`~.solver_process.SolverProcess` interface)."""
        self._transcriptions.clear()

    def transcription(
        self, shape: TranscriptionShape, tolerance: float = SolverSettings.tolerance,
        scaled: bool = False,
    ) -> tuple[CollocationTranscription, float]:
        """The built NLP for ``shape`` and the time spent building it now [s] (0 if cached);
        ``scaled``: with the tuning's ``graded_options`` (:func:`row_scaled` says which
        scenarios want it).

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

    def _new_transcription(self, shape: TranscriptionShape, tolerance: float,
                           scaled: bool) -> tuple[CollocationTranscription, float]:
        """A new NLP for ``shape`` and its build time [s]."""
        started = time.perf_counter()
        tuning = self.tuning
        continued = shape.continued(tuning)
        # The tuning's sets for the shape, then this Planner's own options.
        options = nlp_options(shape, tuning, scaled)
        options.update(self._solver_options)
        options["ipopt.tol"] = tolerance
        warm_sets = ["warm_options"]
        if shape.proximal and tied_fleet(shape.vehicles, tuning):
            warm_sets.append("fleet_warm_options")
        kind = implementation(shape.method).transcription
        built = kind(shape, options, on_iteration=self._on_iteration, cache=self.cache,
                     cold_options=tuning.ipopt(
                         "cold_options", *(("graded_cold_options",) if shape.mesh else ())),
                     warm_options=tuning.ipopt(*warm_sets),
                     screen_options=tuning.screen_options,
                     proximal_weight=(tuning.fleet_fine_proximal if continued
                                      else tuning.proximal_weight),
                     feasible=tuning.feasible)
        return built, time.perf_counter() - started

    def _save_built(self) -> None:
        """Hand the NLPs built since the last call to the cache (written in the background,
        so that no plan waits for it)."""
        for built in self._transcriptions.values():
            built.save_derivatives()

    def coarse_nlp(
        self, scenario: Scenario, stretch: float | None = None, chord_reach: float | None = None
    ) -> CollocationTranscription:
        """The Hermite-Simpson NLP of ``scenario``, whatever this Planner's method (a Radau
        plan screens its guesses on the coarse Hermite-Simpson mesh); ``stretch`` bounds a
        graded mesh's intervals (the last fallback's ``rescreen_stretch``), ``chord_reach``
        those near obstacles (the first screen's ``screen_chord_reach``)."""
        shape = problem_shape(scenario, self._checks_per_interval, stretch, chord_reach,
                              self.tuning)
        return self.transcription(shape, scenario.solver.tolerance,
                                  row_scaled(scenario, self.tuning))[0]

    def _rescreen_differs(self, scenario: Scenario) -> bool:
        """Whether the fallback's coarse mesh differs from the first screen's (else it would
        repeat it); a fine mesh too small for screening has none."""
        tuning = self.tuning
        if scenario.nodes < 1.5 * tuning.coarse_nodes:
            return False
        coarse = scenario.replace(nodes=tuning.coarse_nodes)
        checks = self._checks_per_interval
        return (problem_shape(coarse, checks, tuning.rescreen_stretch, tuning=tuning)
                != problem_shape(coarse, checks, tuning=tuning))

    @staticmethod
    def _rows_of(shape: TranscriptionShape, warm_start: PlanResult | None
                 ) -> TranscriptionShape:
        """``shape`` with the separation rows ``warm_start`` was solved with, if it watches
        pairs (:mod:`.pair_watch`) and ``warm_start`` is a plan of its method and size."""
        if (shape.watched_pairs and warm_start is not None and shape.plans_alike(warm_start)
                and warm_start.nodes == shape.nodes
                and len(warm_start.vehicles) == shape.vehicles):
            return dataclasses.replace(shape, watched_pairs=warm_start.watched_pairs)
        return shape

    def _rewatched(self, scenario: Scenario, shape: TranscriptionShape,
                   failed: PlanResult) -> TranscriptionShape:
        """``shape`` watching also the node rows where the paths of ``failed`` (a plan on
        ``shape``) bring two vehicles near (:func:`.pair_watch.node_rows_near`)."""
        x = np.array([plan.x for plan in failed.vehicles])
        y = np.array([plan.y for plan in failed.vehicles])
        near = node_rows_near(scenario, x, y, shape.checks_per_interval, self.tuning)
        return dataclasses.replace(
            shape, watched_pairs=tuple(sorted(set(shape.watched_pairs) | set(near))))

    def _built(self, scenario: Scenario, shape: TranscriptionShape | None = None
               ) -> CollocationTranscription:
        """The NLP of ``shape`` (default: that of ``scenario``, which carries the method it
        is planned with)."""
        if shape is None:
            shape = scenario_shape(scenario, self._checks_per_interval, self.tuning)
        return self.transcription(shape, scenario.solver.tolerance,
                                  row_scaled(scenario, self.tuning))[0]

    def screening_nlp(self, scenario: Scenario) -> CollocationTranscription:
        """The coarse NLP a cold Hermite-Simpson plan screens its guesses on: a graded
        mesh gets the chord floor near obstacles (the tuning's ``screen_chord_reach``; an
        even mesh, every near scenario, is unchanged)."""
        return self.coarse_nlp(scenario, chord_reach=self.tuning.screen_chord_reach)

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
        scenario = (
            self._effective(scenario) if method is None else scenario.with_method(method)
        )
        started = time.perf_counter()
        self._session = session = Session(
            started=started,
            deadline=started + scenario.solver.max_solve_time,
            max_iterations=scenario.solver.max_iterations,
            cancel=cancel,
            progress=progress,
            tuning=self.tuning,
        )
        try:
            shape = scenario_shape(scenario, self._checks_per_interval, self.tuning)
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
                    and transcription.shape.watched_pairs and result.decision is not None):
                # The replay checks every pair, the NLP only the watched ones: a plan it
                # rejected (an unwatched pair came near) is solved again from where it
                # ended, watching also the rows its own paths come near.
                rewatched = self._rewatched(scenario, transcription.shape, result)
                if rewatched != transcription.shape:
                    result = self._plan(session, scenario, self._built(scenario, rewatched),
                                        result, warm_label=result.initial_guess,
                                        restart=True)
            if (not result.success and not session.stop_reason
                    and transcription.shape.watched_pairs):
                # Still not: planned again with every row.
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
        transcription: CollocationTranscription,
        warm_start: PlanResult | None,
        cold: bool = True,
        warm_label: str = "warm",
        restart: bool = False,
    ) -> PlanResult | None:
        """The plan from ``warm_start`` if it verifies, else (if ``cold``, else None) the
        cold plan in the time left; its solve from ``warm_start`` is labelled
        ``warm_label``, and is a ``restart`` of this plan's own (:func:`_warm_solve`)."""
        solutions: list[Solution] = []
        method = _method(transcription)
        if (warm_start is not None and warm_start.decision is None
                and len(warm_start.vehicles) == scenario.vehicle_count):
            # A trajectory without its decision vector (a plan re-timed by receding-horizon
            # replanning): the method's warm point of it.
            z, multipliers = method.warm_point(scenario, transcription, warm_start)
            warm_start = dataclasses.replace(warm_start, nodes=transcription.shape.nodes,
                                             decision=z, multipliers=multipliers)
        if (
            warm_start is not None
            and warm_start.decision is not None
            and warm_start.nodes == transcription.shape.nodes
            and transcription.shape.plans_alike(warm_start)
            and len(warm_start.vehicles) == scenario.vehicle_count
            and warm_start.decision.size == transcription.layout.size
        ):
            if (warm_start.multipliers is not None
                    and warm_start.multipliers[1].size != transcription.constraint_count):
                # Multipliers of other rows (another NLP of the same variables) fit none of
                # these: the solution alone is the start.
                warm_start = dataclasses.replace(warm_start, multipliers=None)
            warm = _warm_solve(session, scenario, transcription, warm_start, warm_label,
                               restart)
            if warm is not None:
                solutions.append(warm)
        # A warm start that gave no verified plan (stuck at its cap, or converged to one the
        # simulation rejects) is followed by a cold plan in the time left.
        if not any(s.verified for s in solutions) and not session.stop_reason and cold:
            stopped: list[Stopped] = []
            try:
                starts = method.cold_candidates(session, scenario, transcription, self, stopped)
            except NoRouteError as error:
                return _failure(session, scenario, "no_route", str(error))
            solutions += self._solve_candidates(session, scenario, transcription, starts)
            if (not any(s.verified for s in solutions) and not session.stop_reason
                    and not transcription.shape.watched_pairs
                    and has_fallback(scenario, self.tuning, bool(transcription.shape.mesh))):
                # The guesses to the goal slots (the prioritised one, or the route and
                # straight ones to the slots) stood in for the route and straight ones to
                # the goal centre; their plans failed, so those get their turn (a 2-vehicle
                # world of the moving training corpus, the seed field to (-500, -300);
                # docs/tuning.md). An NLP that watches pairs is planned
                # again with every pair first (plan()).
                more = method.cold_candidates(session, scenario, transcription, self, stopped,
                                              fallback=True)
                solutions += self._solve_candidates(session, scenario, transcription, more)
            # A far goal whose candidates converged but all failed the simulation: the
            # guesses the screening stopped or left waiting get a full coarse solve and a fine one,
            # whose plan may pass. Never reached when one verifies (the far-goal benchmark's
            # plans are unchanged), nor after an infeasible one (there the fine mesh, not the
            # guess, failed; docs/performance.md, "Far goals").
            if resumes_stopped(stopped, solutions, session.stop_reason):
                more = resumed(session, scenario, transcription, self.screening_nlp, stopped)
                solutions += self._solve_candidates(session, scenario, transcription, more)
            # Still none verified on a graded mesh: screen the guesses again on a coarse mesh
            # with shorter intervals, where the coarse optimum cannot weave (the seed field to
            # (700, 700): 180 m coarse intervals, every fine plan from there failed).
            if (transcription.shape.mesh and not session.stop_reason
                    and not any(s.verified for s in solutions)
                    and self._rescreen_differs(scenario)):
                more = candidates(session, scenario, transcription,
                                  functools.partial(self.coarse_nlp,
                                                    stretch=self.tuning.rescreen_stretch))
                solutions += self._solve_candidates(session, scenario, transcription, more)
        if not cold and not session.stop_reason and not any(s.verified for s in solutions):
            return None
        if not solutions:
            reason = session.stop_reason
            note = (_mesh_note(scenario, transcription, self.tuning)
                    if reason == "timeout" else "")
            return _failure(session, scenario, reason, _stop_message(reason, scenario) + note)
        return _result(session, scenario, transcription, solutions)

    @staticmethod
    def _solve_candidates(
        session: Session, scenario: Scenario, transcription: CollocationTranscription,
        starts: list[Candidate],
    ) -> list[Solution]:
        """Each candidate's verified solve, in order (cheapest coarse optimum first), until
        a timeout or cancel; on a graded mesh until the first verified one."""
        solutions: list[Solution] = []
        graded = bool(transcription.shape.mesh)
        tuning = session.tuning
        for label, z0, multipliers in starts:
            if session.stop_reason:
                break
            # On a graded mesh (a far goal) the first verified plan is the answer: a later
            # candidate (its coarse optimum within screen_tolerance of the first's) never
            # gave a better tf over the 53 far goals measured, yet cost 10-70 iterations
            # more, and before it was capped its verification rounds ran to 925 iterations
            # after a 15-iteration verified plan (the seed field to (250, 15);
            # docs/performance.md, "Far goals").
            if graded and any(s.verified for s in solutions):
                break
            with session.stop_rules(solve_cap=tuning.fine_cap,
                                    after_feasible=tuning.after_feasible):
                solution = _candidate_verified(session, scenario, transcription, label, z0,
                                               multipliers)
                # A fleet's tie-break keeps each verification round near the previous one,
                # so a crossing between the separation's rows can stay where it is (6
                # vehicles: 2.247 m over every round); the scenario's own cost, solved from
                # the same start, moves it (docs/performance.md, "Fleets: a tie-break").
                if (solution.status == "verification_failed" and not session.stop_reason
                        and transcription.proximal_weight and solution.unwatched is None):
                    solutions.append(solution)
                    with transcription.weighted(0.0):
                        solution = _candidate_verified(session, scenario, transcription,
                                                       label, z0, multipliers)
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
        near_feasible = session.tuning.near_feasible
        session.headway.update(iteration, infeasibility)
        if infeasibility > near_feasible and (
            (session.solve_cap is not None and iteration >= session.solve_cap)
            or (session.stall_window is not None
                and session.headway.stalled(iteration, session.stall_window, near_feasible))
        ):
            session.capped = True
            return True
        if infeasibility <= session.tuning.feasible and session.feasible_at is None:
            session.feasible_at = iteration
        if (session.after_feasible is not None and session.feasible_at is not None
                and iteration >= session.feasible_at + session.after_feasible
                and infeasibility > near_feasible):
            return True
        # The limit applies to each solve; Ipopt's own max_iter is fixed at build time.
        return iteration >= session.max_iterations


def resumes_stopped(
    stopped: list[Stopped], solutions: list[Solution], stop_reason: str = ""
) -> bool:
    """Whether a cold plan resumes the guesses the screening cap ``stopped`` or left waiting
    (:func:`.screening.resumed`): some candidate's plan converged but failed the simulation
    and none verified, so the guess may be what failed; not after a timeout or cancel
    (``stop_reason``), nor when every candidate was infeasible (there the fine mesh, not
    the guess, failed)."""
    return (bool(stopped) and not stop_reason
            and not any(s.verified for s in solutions)
            and any(s.status == "verification_failed" for s in solutions))


def _candidate_verified(
    session: Session, scenario: Scenario, transcription: CollocationTranscription, label: str,
    z0: np.ndarray, multipliers: tuple[np.ndarray, np.ndarray] | None,
) -> Solution:
    """A cold candidate's verified solve, with the margins and steering-change weight a
    fleet starts with (:func:`.continuation.fleet_margins`, :func:`.continuation.tie_broken`;
    the proximal tie-break's margins only while its weight is on)."""
    tuning = session.tuning
    return solve_verified(
        session, tie_broken(scenario, tuning), transcription, label, z0, multipliers,
        margins=fleet_margins(scenario, bool(transcription.proximal_weight), tuning),
        resolve_multipliers=not continues(scenario, tuning),
    )


def _warm_solve(
    session: Session, scenario: Scenario, transcription: CollocationTranscription,
    warm_start: PlanResult, label: str = "warm", restart: bool = False,
) -> Solution | None:
    """The verified solve from ``warm_start`` (labelled ``label``); None if it was stuck at
    the tuning's ``warm_cap`` (from a non-unique minimum-time path a warm solve can take far
    longer than planning afresh; docs/performance.md, "Warm replans").

    A ``restart`` (this plan's own plan, rejected for pairs its NLP did not watch, solved
    again watching them) is stopped by the tuning's ``screen_stall`` instead: planning
    afresh on the larger NLP is no cheaper there (docs/tuning.md, "A restart runs while it
    makes headway").

    A replan of a nearby world has nearly the same collocation error, so it starts from the
    margins its predecessor needed instead of measuring them again.
    """
    tuning = session.tuning
    stop = ({"stall_window": tuning.screen_stall} if restart
            else {"solve_cap": tuning.warm_cap})
    with (session.stop_rules(**stop, warm=True),
          transcription.weighted(warm_proximal_weight(scenario, tuning))):
        warm = solve_verified(
            session, scenario, transcription, label, warm_start.decision,
            warm_start.multipliers, warm_start.margins,
        )
        capped = session.capped
    return None if capped else warm  # a stuck warm solve is not worth reporting


def _result(
    session: Session, scenario: Scenario, transcription: CollocationTranscription,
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
        message=best.note or _describe(best, scenario, transcription, session.tuning),
        final_time=float(best.vehicles[0].final_time) if best.vehicles else math.nan,
        nodes=transcription.shape.nodes,
        **transcription.shape.sizes(),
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
        watched_pairs=transcription.shape.watched_pairs,
    )


def _method(transcription: CollocationTranscription) -> MethodImplementation:
    """The implementation of the method ``transcription`` belongs to."""
    return implementation(transcription.shape.method)


def _failure(session: Session, scenario: Scenario, status: str, message: str) -> PlanResult:
    return PlanResult.failure(
        scenario, status, message, session.started, session.iterations, session.build_time
    )


def _stop_message(reason: str, scenario: Scenario) -> str:
    if reason == "timeout":
        return f"timeout: no plan within max_solve_time = {scenario.solver.max_solve_time} s"
    return "cancelled: the solve was stopped on request"


def _describe(
    solution: Solution, scenario: Scenario, transcription: CollocationTranscription, tuning: Tuning
) -> str:
    if solution.verified:
        tf = solution.vehicles[0].final_time
        return f"planned {scenario.vehicle_count} vehicles to the goal in {tf:.2f} s"
    if solution.status == "timeout":
        return (_stop_message(solution.status, scenario)
                + _mesh_note(scenario, transcription, tuning))
    if solution.status == "cancelled":
        return _stop_message(solution.status, scenario)
    return f"solver failed ({solution.status}): " + _describe_violations(
        solution, scenario, transcription
    ) + _mesh_note(scenario, transcription, tuning)


def _mesh_note(scenario: Scenario, transcription: CollocationTranscription, tuning: Tuning) -> str:
    """For a failure on a graded mesh (a far goal): that the mesh, not the world, may be
    what has no solution, with the mesh's longest interval (in travel along the longest
    route and in turning radii) and the node count from which even intervals would resolve
    a turn."""
    shape = transcription.shape
    if not shape.mesh:
        return ""
    share = float(max(shape.interval_fractions))
    # A graded mesh exists only where every vehicle has a route, so the lengths do too.
    lengths = interval_lengths(scenario, shape.mesh, tuning)
    radius = turning_radius(scenario)
    route = float(lengths.sum())
    even = math.ceil(route / (tuning.grade_above * radius)) + 1
    return (f"; the goal is far for N = {shape.nodes}: its graded mesh has intervals up to "
            f"{lengths.max():.0f} m ({lengths.max() / radius:.0f} turning radii of "
            f"{radius:.1f} m, {100.0 * share:.1f} % of tf) along a {route:.0f} m route, so the "
            "mesh may be too coarse, not the world infeasible; even intervals would resolve "
            f"a turn from N = {even} on; a nearer waypoint (a few hundred metres) plans more "
            "reliably")


def _describe_violations(
    solution: Solution, scenario: Scenario, transcription: CollocationTranscription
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
