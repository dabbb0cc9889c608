"""Cold starting points of a Radau plan: the initial guesses, moved onto the Radau points.

The Hermite-Simpson screening and coarse-to-fine transfer (:mod:`.screening`,
:mod:`.refinement`) are built around evenly spaced nodes and midpoint variables; a Radau plan
takes the simpler path: each guess on a fine even grid, interpolated to the (unevenly spaced)
state points, then one verified solve per guess.
"""

from __future__ import annotations

import numpy as np

from .scenario import Scenario
from .screening import Candidate, guesses
from .session import Session
from .transcription_radau import RadauTranscription

__all__ = ["GUESS_OVERSAMPLING", "radau_candidates"]

#: Points of the even guess grid per Radau state point: the interpolated guess then follows
#: the route's corners as closely as the state points can.
GUESS_OVERSAMPLING = 4


def radau_candidates(
    session: Session, scenario: Scenario, transcription: RadauTranscription
) -> list[Candidate]:
    """(label, decision vector, no multipliers) per initial guess, route first.

    Raises:
        NoRouteError: the route guess finds no way to the goal.
    """
    mode = scenario.solver.initial_guess
    session.begin("route_search", "straight" if mode == "straight" else "route")
    count = GUESS_OVERSAMPLING * (transcription.shape.nodes - 1) + 1
    even, at = np.linspace(0.0, 1.0, count), transcription.shape.node_fractions

    def moved(values: np.ndarray) -> np.ndarray:
        return np.array([np.interp(at, even, row) for row in values])

    out: list[Candidate] = []
    for guess in guesses(scenario, count):
        z0 = transcription.initial_point(
            guess.final_time, moved(guess.x), moved(guess.y), moved(guess.yaw),
            moved(guess.steering), scenario.vehicle.speed, scenario.vehicle.wheelbase,
        )
        out.append((guess.label, z0, None))
    return out
