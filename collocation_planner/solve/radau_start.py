"""Cold starting points of a Radau plan: the initial guesses screened on the coarse
Hermite-Simpson mesh, moved onto the Radau points.

The Hermite-Simpson multiplier transfer (:mod:`.refinement`) is built around evenly spaced
nodes and midpoint variables, so a Radau plan takes the simpler path: each guess is solved
on the coarse 17-node Hermite-Simpson mesh (which settles which side of each obstacle it
passes at a fraction of the cost), the converged ones are interpolated to the (unevenly
spaced) Radau state points, and each gets one verified Radau solve, without multipliers. A
guess whose coarse solve does not converge is used raw.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import Tuning
from collocation_planner.simulation.result import PlanResult
from collocation_planner.solve.active_set import initial_world
from collocation_planner.solve.refinement import guess_point
from collocation_planner.solve.screening import Candidate, Stopped, guesses
from collocation_planner.solve.session import CONVERGED, Session, solve_once
from collocation_planner.transcriptions.base import MethodImplementation
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.radau.transcription import (
    RadauShape,
    RadauTranscription,
    radau_shape,
)
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = ["METHOD", "on_radau_points", "radau_candidates"]


def on_radau_points(
    scenario: Scenario, transcription: RadauTranscription, final_time: float,
    plans: tuple[VehiclePlan, ...],
) -> np.ndarray:
    """The decision vector of ``plans`` (any interpolant) at the Radau state points."""
    times = transcription.node_times(final_time)
    states = [plan.states_at(times, scenario.vehicle.of(v)) for v, plan in enumerate(plans)]
    return transcription.initial_point(
        final_time, *(np.array([s[axis] for s in states]) for axis in range(3)),
        np.array([plan.steering_at(times) for plan in plans]),
        scenario.vehicle.column("speed", len(plans)),
        scenario.vehicle.column("wheelbase", len(plans)),
    )


def _raw(
    session: Session, scenario: Scenario, transcription: RadauTranscription,
    fallback: bool = False,
) -> list[Candidate]:
    """The raw guesses on the Radau points, each made on an even grid
    ``guess_oversampling`` (:class:`.tuning.Tuning`) times finer than the points: the
    interpolated guess then follows the route's corners as closely as the points can."""
    count = session.tuning.guess_oversampling * (transcription.shape.nodes - 1) + 1
    out: list[Candidate] = []
    for guess in guesses(scenario, count, tuning=session.tuning, fallback=fallback):
        t = np.linspace(0.0, guess.final_time, count)
        plans = tuple(
            VehiclePlan(name, t, guess.x[v], guess.y[v], guess.yaw[v], guess.steering[v])
            for v, name in enumerate(scenario.vehicle_names)
        )
        out.append((guess.label, on_radau_points(scenario, transcription, guess.final_time, plans),
                    None))
    return out


def radau_candidates(
    session: Session, scenario: Scenario, transcription: RadauTranscription,
    coarse_built: Callable[[Scenario], Transcription], fallback: bool = False,
) -> list[Candidate]:
    """(label, Radau decision vector, no multipliers) per initial guess (per ``fallback``
    guess if asked, :func:`.screening.guesses`), best coarse cost first; ``coarse_built``
    gives the (cached) coarse Hermite-Simpson NLP.

    Raises:
        NoRouteError: the route guess finds no way to the goal.
    """
    mode = scenario.solver.initial_guess
    session.begin("route_search", "straight" if mode == "straight" else "route")
    nodes = session.tuning.coarse_nodes
    coarse_scenario = scenario.replace(nodes=nodes)
    coarse = coarse_built(coarse_scenario)
    screened = []
    for guess in guesses(coarse_scenario, nodes, tuning=session.tuning, fallback=fallback):
        if session.stop_reason:
            break
        z0 = guess_point(coarse_scenario, coarse, guess)
        solution = solve_once(
            session, coarse_scenario, coarse, f"{guess.label} (coarse)", z0,
            initial_world(coarse_scenario, coarse, z0), stage="coarse_screening",
        )
        if solution.status in CONVERGED:
            screened.append((solution.objective, guess.label, solution))
    if not screened:
        return _raw(session, scenario, transcription, fallback)
    return [
        (label, on_radau_points(scenario, transcription, s.vehicles[0].final_time,
                                 s.vehicles), None)
        for _, label, s in sorted(screened, key=lambda c: c[0])
    ]


def _shape(scenario: Scenario, checks_per_interval: int, tuning: Tuning) -> RadauShape:
    method = scenario.collocation
    return radau_shape(scenario, method.segments, method.degree, checks_per_interval,
                       tuning=tuning)


def _cold_candidates(
    session: Session, scenario: Scenario, transcription: RadauTranscription, screens: object,
    stopped: list[Stopped], fallback: bool = False,
) -> list[Candidate]:
    # Screened on the coarse Hermite-Simpson mesh; no guess is left stopped at a cap.
    return radau_candidates(session, scenario, transcription, screens.coarse_nlp, fallback)


def _warm_point(
    scenario: Scenario, transcription: RadauTranscription, plan: PlanResult
) -> tuple[np.ndarray, None]:
    # On the state points, without multipliers: the rows follow the polynomials.
    return on_radau_points(scenario, transcription, plan.final_time, plan.vehicles), None


#: Radau IIA for :data:`.collocation_method.IMPLEMENTATIONS` (far goals keep Ipopt's
#: default scaling: unmeasured with the row scaling).
METHOD = MethodImplementation(
    name="radau",
    transcription=RadauTranscription,
    shape=_shape,
    cold_candidates=_cold_candidates,
    warm_point=_warm_point,
)
