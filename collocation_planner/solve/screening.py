"""Candidates of a cold plan: the initial guesses, screened on a coarse mesh.

Each guess is first solved on a coarse mesh: that settles which side of each obstacle it
takes at a fraction of the cost, the coarse optimum (with its multipliers) is a far better
start for the fine mesh than the raw guess, and candidates whose coarse cost is clearly
worse than the best are dropped. Once one guess has converged, a later one that is still
far from feasible after as many iterations is stopped: it has a converged candidate to fall
back on; a screen whose violation stops halving for the tuning's ``screen_stall`` iterations
is stopped as well. On a far goal's graded mesh a later guess gets the tuning's
``graded_screen_cap`` iterations only (none: it waits unscreened), and the planner resumes
such a stopped guess (:func:`resumed`) if every candidate's plan fails the simulation.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from collocation_planner.guesses.fleet import (
    PRIORITISED,
    goal_slots,
    prioritised_guess,
    slot_targets,
)
from collocation_planner.guesses.initial import InitialGuess, route_guess, straight_guess
from collocation_planner.problem.scenario import Circle, Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.solve.active_set import initial_world
from collocation_planner.solve.continuation import continues, screen_proximal_weight
from collocation_planner.solve.refinement import guess_point, refine, refine_multipliers
from collocation_planner.solve.session import CONVERGED, Session, Solution, solve_once
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.layout import WorldParameters
from collocation_planner.transcriptions.mesh import route_time

__all__ = [
    "Candidate", "Stopped", "candidates", "guesses", "has_fallback", "loops", "resumed",
]

# The coarse mesh's nodes, the screening caps, the candidates' tolerance, the detour test and
# the fleet size that screens the prioritised guess alone are :class:`.tuning.Tuning`'s
# ``coarse_nodes``, ``first_screen_cap``, ``screen_min_cap`` / ``screen_cap_factor`` /
# ``graded_screen_cap``, ``screen_tolerance``, ``detour`` and ``fleet_vehicles``. On a graded
# mesh (a far goal) a later guess's cap does not scale with the first's count: there the count
# reflects the long intervals, not how near a guess is (docs/performance.md, "Far goals").

#: A fine-mesh starting point: (label, decision vector, multipliers or None).
Candidate = tuple[str, np.ndarray, tuple[np.ndarray, np.ndarray] | None]
#: A guess stopped at the screening cap on a graded mesh, or never screened: (label, its last
#: coarse iterate or its guess point, the NLP parameters there, the multipliers or None).
Stopped = tuple[str, np.ndarray, WorldParameters, tuple[np.ndarray, np.ndarray] | None]


def guesses(
    scenario: Scenario, nodes: int | None = None, fractions: tuple[float, ...] = (),
    tuning: Tuning = DEFAULT_TUNING, fallback: bool = False, far_goal: bool = False,
) -> list[InitialGuess]:
    """The initial guesses ``scenario.solver.initial_guess`` asks for, route first.

    In ``best`` mode a fleet whose goal slots fit (:func:`~.fleet.goal_slots`) is screened
    on guesses that end each vehicle in its own slot: from ``tuning.fleet_vehicles``
    vehicles on (``graded_fleet_vehicles`` for a ``far_goal``, a plan on a graded mesh) the
    prioritised guess alone, else from ``slot_guess_vehicles`` on the route and straight
    guesses to the slots. ``fallback``: the guesses those stood in for, for a plan whose
    candidates did not verify (see :func:`has_fallback`): the route and straight guesses to
    the goal centre, as without slots.

    Route and straight guesses are made at the node times ``fractions`` (of tf) of a graded
    mesh if given; the prioritised one is interpolated onto them.

    Raises:
        NoRouteError: the route guess finds no way to the goal.
    """
    if fallback:
        return (_route_and_straight(scenario, nodes, fractions, tuning, None)
                if has_fallback(scenario, tuning, far_goal) else [])
    stand_in = _slot_guesses(scenario, tuning, far_goal)
    if stand_in == PRIORITISED:
        prioritised = prioritised_guess(scenario, nodes, tuning)
        if prioritised is not None:
            return [prioritised.on(np.array(fractions)) if len(fractions) else prioritised]
    targets = slot_targets(scenario, tuning) if stand_in == _SLOT_ENDED else None
    return _route_and_straight(scenario, nodes, fractions, tuning, targets)


def has_fallback(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING,
                 far_goal: bool = False) -> bool:
    """Whether :func:`guesses` has ``fallback`` guesses: its first ones end in goal slots."""
    return (_slot_guesses(scenario, tuning, far_goal) is not None
            and goal_slots(scenario, tuning) is not None)


#: The stand-in of :func:`_slot_guesses` that is the route and straight guesses to the slots.
_SLOT_ENDED = "slot-ended route and straight"


def _slot_guesses(scenario: Scenario, tuning: Tuning, far_goal: bool) -> str | None:
    """Which guesses to the goal slots ``best`` mode screens in place of the route and
    straight guesses to the goal centre, by fleet size (if the slots fit):
    :data:`~.fleet.PRIORITISED`, :data:`_SLOT_ENDED`, or None (those to the centre)."""
    # An explicit "route" or "straight" asks for that guess as documented, to the goal centre.
    if scenario.solver.initial_guess != "best":
        return None
    fleet = tuning.graded_fleet_vehicles if far_goal else tuning.fleet_vehicles
    if scenario.vehicle_count >= fleet:
        return PRIORITISED
    if scenario.vehicle_count >= tuning.slot_guess_vehicles:
        return _SLOT_ENDED
    return None


def _route_and_straight(
    scenario: Scenario, nodes: int | None, fractions: tuple[float, ...], tuning: Tuning,
    targets: list[Circle] | None,
) -> list[InitialGuess]:
    """The route and straight guesses the mode asks for, to ``targets`` (None: the goal)."""
    mode = scenario.solver.initial_guess
    found: list[InitialGuess] = []
    if mode in ("best", "route"):
        found.append(route_guess(scenario, nodes, fractions=fractions, tuning=tuning,
                                 targets=targets))
    if mode in ("best", "straight"):
        found.append(straight_guess(scenario, nodes, fractions, targets))
    return found


def candidates(
    session: Session,
    scenario: Scenario,
    transcription: Transcription,
    built: Callable[[Scenario], Transcription],
    stopped: list[Stopped] | None = None,
    detour: Callable[[Scenario], Transcription] | None = None,
    fallback: bool = False,
) -> list[Candidate]:
    """Fine-mesh starting points of the candidates worth a full solve on ``transcription``
    (of :func:`guesses`' ``fallback`` guesses if asked); ``built`` gives the (cached) NLP of
    the coarse scenario. On a graded mesh the guesses
    stopped at the screening cap are appended to ``stopped``, for :func:`resumed`, and
    when the best coarse optimum is a detour (:func:`_is_detour`) the guesses are screened
    again on ``detour``'s coarse NLP (if given and different).

    Raises:
        NoRouteError: the route guess finds no way to the goal.
    """
    mode = scenario.solver.initial_guess
    tuning = session.tuning
    session.begin("route_search", "straight" if mode == "straight" else "route")
    if scenario.nodes < 1.5 * tuning.coarse_nodes:
        return _fine_points(session, scenario, transcription, fallback)
    coarse_scenario = scenario.replace(nodes=tuning.coarse_nodes)
    far = bool(transcription.shape.mesh)
    coarse = built(coarse_scenario)
    screened = _screened(session, coarse_scenario, coarse, stopped,
                         screen_proximal_weight(scenario, tuning), fallback, far)
    if (detour is not None and screened and coarse.shape.mesh and not session.stop_reason
            and _is_detour(coarse_scenario, min(screened, key=lambda c: c[0])[2], tuning)):
        # The coarse optimum is a detour: screen again on the other coarse mesh (the
        # planner's first screen is floored near obstacles, this one is not) and keep
        # whichever screen reached the cheaper optimum.
        other = detour(coarse_scenario)
        if other.shape != coarse.shape:
            again = _screened(session, coarse_scenario, other, None, None, fallback, far)
            if again and (min(c[0] for c in again) < min(c[0] for c in screened)):
                coarse, screened = other, again
    if not screened:
        return _fine_points(session, scenario, transcription, fallback)
    return _refined(session, scenario, transcription, coarse, screened)


def _screened(
    session: Session,
    coarse_scenario: Scenario,
    coarse: Transcription,
    stopped: list[Stopped] | None,
    proximal_weight: float | None = None,
    fallback: bool = False,
    far_goal: bool = False,
) -> list[tuple[float, str, Solution]]:
    """Every guess solved on the ``coarse`` NLP, capped (:func:`_screen_cap`): (cost, label,
    solution) of those that converged. On a graded mesh the guesses stopped
    at the cap, or left waiting unscreened (:func:`_screen_cap` None), are appended to
    ``stopped``. ``proximal_weight``: the tie-break's weight in
    these solves [1/rad^2] if the NLP has one (default: the NLP's own).

    A screen this plan already made (the same guesses on the same coarse NLP: the plan
    starts again watching other pairs, or every pair) is not solved again: its outcome is
    the same, and the session keeps it (:attr:`.session.Session.screens`)."""
    key = (coarse, proximal_weight, fallback, far_goal, stopped is not None)
    if key in session.screens:
        kept, waiting = session.screens[key]
        if stopped is not None:
            stopped.extend(waiting)
        return list(kept)
    first_stopped = len(stopped) if stopped is not None else 0
    screened: list[tuple[float, str, Solution]] = []
    fastest: int | None = None
    tuning = session.tuning
    graded = bool(coarse.shape.mesh)
    for guess in guesses(coarse_scenario, tuning.coarse_nodes, coarse.shape.mesh, tuning,
                         fallback, far_goal):
        if session.stop_reason:
            break
        z0 = guess_point(coarse_scenario, coarse, guess)
        world = initial_world(coarse_scenario, coarse, z0)
        cap = _screen_cap(tuning, fastest, graded, resumable=stopped is not None,
                          looped=bool(screened) and all(loops(s, tuning)
                                                        for _, _, s in screened))
        if cap is None:
            # Another guess converged: this one waits, unscreened, for the fallback.
            stopped.append((guess.label, z0, world, None))
            continue
        before = session.iterations
        # A capped (or stalled) solve ends as Maximum_Iterations_Exceeded: it is simply not
        # kept.
        with (session.stop_rules(solve_cap=cap, stall_window=tuning.screen_stall),
              coarse.weighted(proximal_weight)):
            solution = solve_once(
                session, coarse_scenario, coarse, f"{guess.label} (coarse)", z0, world,
                stage="coarse_screening",
            )
        if (stopped is not None and graded and solution.status not in CONVERGED
                and not session.stop_reason):
            stopped.append((guess.label, solution.decision, solution.world,
                            solution.multipliers))
        if solution.status in CONVERGED:
            used = session.iterations - before
            fastest = used if fastest is None else min(fastest, used)
            screened.append((solution.objective, guess.label, solution))
    if not session.stop_reason:  # a screen cut short by a timeout or cancel is not kept
        session.screens[key] = (list(screened),
                                list(stopped[first_stopped:]) if stopped is not None else [])
    return screened


def _screen_cap(tuning: Tuning, fastest: int | None, graded: bool,
                resumable: bool, looped: bool = False) -> int | None:
    """The coarse iterations a guess gets while far from feasible: ``first_screen_cap``
    before any converged (``fastest`` None); once one converged in ``fastest``, on an even
    mesh as many, at least ``screen_min_cap``; on a graded mesh ``graded_screen_cap`` where a
    stopped guess can be resumed (None if that is 0: the guess waits unscreened), else
    ``screen_min_cap``, as also when every converged screen ``looped`` (:func:`loops`)."""
    if fastest is None:
        return tuning.first_screen_cap
    if not graded:
        return max(tuning.screen_min_cap, int(tuning.screen_cap_factor * fastest))
    if not resumable or looped:
        # A loop inside a coarse interval is a turn the coarse mesh does not resolve, and
        # often a local optimum the next guess does not share, which a nudge of the starts
        # can take away (docs/tuning.md, "A coarse loop").
        return tuning.screen_min_cap
    return tuning.graded_screen_cap or None


def loops(solution: Solution, tuning: Tuning = DEFAULT_TUNING) -> bool:
    """Whether ``solution`` turns some vehicle more than ``tuning.loop_turn`` [rad] between two
    consecutive nodes: a loop inside one interval."""
    return any(v.yaw.size > 1 and float(np.max(np.abs(np.diff(v.yaw)))) > tuning.loop_turn
               for v in solution.vehicles)


def _is_detour(scenario: Scenario, solution: Solution, tuning: Tuning) -> bool:
    """Whether the coarse ``solution`` takes more than ``tuning.detour`` times the time of the
    longest route guess at its vehicle's speed (:attr:`.tuning.Tuning.detour`: the plans
    that verify take 0.998-1.017 times it, the seed field to (800, 200)'s coarse detour
    1.13; docs/performance.md, "Far goals")."""
    bound = route_time(scenario, tuning)
    return bound is not None and solution.vehicles[0].final_time > tuning.detour * bound


def resumed(
    session: Session,
    scenario: Scenario,
    transcription: Transcription,
    built: Callable[[Scenario], Transcription],
    stopped: list[Stopped],
) -> list[Candidate]:
    """The ``stopped`` guesses of a far goal screened on without the cap, each from its last
    iterate and multipliers (one that waited unscreened: from its guess point): the planner's
    fallback when no screened candidate verified
    (measured: the seed field to (400, -200), where the route's fine plan swaps the rovers'
    lanes inside a long interval, between the separation's check points; docs/performance.md,
    "Far goals"; resuming cost a third of the iterations of a restart from the guess)."""
    coarse_scenario = scenario.replace(nodes=session.tuning.coarse_nodes)
    coarse = built(coarse_scenario)
    screened: list[tuple[float, str, Solution]] = []
    for label, decision, world, multipliers in stopped:
        if session.stop_reason:
            break
        with coarse.weighted(screen_proximal_weight(scenario, session.tuning)):
            solution = solve_once(session, coarse_scenario, coarse, f"{label} (coarse)",
                                  decision, world, multipliers, stage="coarse_screening")
        if solution.status in CONVERGED:
            screened.append((solution.objective, label, solution))
    return _refined(session, scenario, transcription, coarse, screened) if screened else []


def _refined(
    session: Session,
    scenario: Scenario,
    transcription: Transcription,
    coarse: Transcription,
    screened: list[tuple[float, str, Solution]],
) -> list[Candidate]:
    """The converged coarse solutions within ``screen_tolerance`` of the best, cheapest
    first, carried to ``transcription`` with their multipliers (a large fleet without them,
    :mod:`.continuation`)."""
    tuning = session.tuning
    best = min(cost for cost, _, _ in screened)
    refined: list[Candidate] = []
    for cost, label, solution in sorted(screened, key=lambda c: c[0]):
        if cost > best + tuning.screen_tolerance * abs(best):
            continue
        z = refine(scenario, transcription, solution.vehicles)
        if continues(scenario, tuning):
            # Without multipliers and, since the proximal tie-break, without an intermediate
            # mesh: fewer iterations and one NLP fewer to build (docs/performance.md,
            # "Fleets: 16 vehicles with the proximal tie-break").
            refined.append((label, z, None))
            continue
        multipliers = refine_multipliers(scenario, transcription, z, coarse,
                                         solution.multipliers, solution.world.obstacle_slots)
        refined.append((label, z, multipliers))
    return refined


def _fine_points(
    session: Session, scenario: Scenario, transcription: Transcription, fallback: bool = False
) -> list[Candidate]:
    """The raw guesses (or the ``fallback`` ones) on the full mesh (no screening)."""
    return [
        (g.label, guess_point(scenario, transcription, g), None)
        for g in guesses(scenario, None, transcription.shape.mesh, session.tuning, fallback,
                         bool(transcription.shape.mesh))
    ]
