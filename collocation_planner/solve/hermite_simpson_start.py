"""The Hermite-Simpson method as the planner sees it (:mod:`.transcription_base`): its shape
(:func:`.layout.problem_shape`), its NLP (:class:`.transcription.Transcription`), the cold
starting points (the guesses screened on the coarse mesh, :func:`.screening.candidates`) and
the warm point of a re-timed plan (its cubic on this mesh, with its multipliers re-timed)."""

from __future__ import annotations

import numpy as np

from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import Tuning
from collocation_planner.simulation.result import PlanResult
from collocation_planner.solve.refinement import refine, retimed_multipliers
from collocation_planner.solve.screening import Candidate, Stopped, candidates
from collocation_planner.solve.session import Session
from collocation_planner.transcriptions.base import MethodImplementation
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.layout import ProblemShape, problem_shape

__all__ = ["METHOD"]


def _shape(scenario: Scenario, checks_per_interval: int, tuning: Tuning) -> ProblemShape:
    return problem_shape(scenario, checks_per_interval, tuning=tuning)


def _cold_candidates(
    session: Session, scenario: Scenario, transcription: Transcription, screens: object,
    stopped: list[Stopped], fallback: bool = False,
) -> list[Candidate]:
    # The first screen is on the chord-floored coarse mesh; a detour there is screened again
    # on the unfloored one.
    return candidates(session, scenario, transcription, screens.screening_nlp, stopped,
                      screens.coarse_nlp, fallback)


def _warm_point(
    scenario: Scenario, transcription: Transcription, plan: PlanResult
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    z = refine(scenario, transcription, plan.vehicles)
    return z, retimed_multipliers(scenario, transcription, z, plan)


#: Hermite-Simpson for :data:`.collocation_method.IMPLEMENTATIONS`.
METHOD = MethodImplementation(
    name="hermite_simpson",
    transcription=Transcription,
    shape=_shape,
    cold_candidates=_cold_candidates,
    warm_point=_warm_point,
    far_goal_scaling=True,
)
