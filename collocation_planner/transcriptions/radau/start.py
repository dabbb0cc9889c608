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
from collocation_planner.solve.active_set import initial_world
from collocation_planner.solve.refinement import guess_point
from collocation_planner.solve.screening import COARSE_NODES, Candidate, guesses
from collocation_planner.solve.session import CONVERGED, Session, solve_once
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.radau.transcription import RadauTranscription
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = ["GUESS_OVERSAMPLING", "radau_candidates"]

#: Points of the even guess grid per Radau state point, for a guess used raw: the
#: interpolated guess then follows the route's corners as closely as the state points can.
GUESS_OVERSAMPLING = 4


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


def _raw(scenario: Scenario, transcription: RadauTranscription) -> list[Candidate]:
    count = GUESS_OVERSAMPLING * (transcription.shape.nodes - 1) + 1
    out: list[Candidate] = []
    for guess in guesses(scenario, count):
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
    coarse_built: Callable[[Scenario], Transcription],
) -> list[Candidate]:
    """(label, Radau decision vector, no multipliers) per initial guess, best coarse cost
    first; ``coarse_built`` gives the (cached) coarse Hermite-Simpson NLP.

    Raises:
        NoRouteError: the route guess finds no way to the goal.
    """
    mode = scenario.solver.initial_guess
    session.begin("route_search", "straight" if mode == "straight" else "route")
    coarse_scenario = scenario.replace(nodes=COARSE_NODES)
    coarse = coarse_built(coarse_scenario)
    screened = []
    for guess in guesses(coarse_scenario, COARSE_NODES):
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
        return _raw(scenario, transcription)
    return [
        (label, on_radau_points(scenario, transcription, s.vehicles[0].final_time,
                                 s.vehicles), None)
        for _, label, s in sorted(screened, key=lambda c: c[0])
    ]
