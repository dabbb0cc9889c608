"""Scenario adjustments the benchmark sections share."""

from __future__ import annotations

import dataclasses

from collocation_planner.problem.scenario import Scenario

__all__ = ["with_time_limit"]


def with_time_limit(scenario: Scenario, limit_s: float) -> Scenario:
    """``scenario`` with a wall-time budget of at least ``limit_s`` [s] per plan, so that a
    timed run is not cut short by the scenario's own ``solver.max_solve_time``."""
    solver = dataclasses.replace(
        scenario.solver, max_solve_time=max(scenario.solver.max_solve_time, limit_s)
    )
    return scenario.replace(solver=solver)
