"""Minimum-time collocation planning for several car-like vehicles that reach a goal together.

The core imports no ROS and serves notebooks, the CLI and the nodes alike::

    from collocation_planner import load_scenario, Planner, simulate_plan, plot_plan

    scenario = load_scenario("config/seed_scenario.yaml")
    result = Planner().plan(scenario)          # PlanResult; never raises for a valid scenario
    paths = simulate_plan(scenario, result.vehicles)
    plot_plan(scenario, result, paths).savefig("seed.png")
"""

from __future__ import annotations

from typing import Any

from .scenario import (
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    SolverSettings,
    VehicleParams,
    Weights,
    load_scenario,
    scenario_from_parameters,
    scenario_to_parameters,
)
from .simulate import PlanChecks, SimulatedPath, check_paths, integrate_steering, simulate_plan
from .solve import Planner, PlanResult, Progress, plan
from .trajectory import VehiclePlan

__all__ = [
    "Circle",
    "PlanChecks",
    "PlanResult",
    "Planner",
    "Pose",
    "Progress",
    "Scenario",
    "ScenarioError",
    "SimulatedPath",
    "SolverSettings",
    "VehicleParams",
    "VehiclePlan",
    "Weights",
    "check_paths",
    "integrate_steering",
    "load_scenario",
    "plan",
    "plot_plan",
    "scenario_from_parameters",
    "scenario_to_parameters",
    "simulate_plan",
]


def __getattr__(name: str) -> Any:
    # matplotlib costs a noticeable start-up time; only plotting users pay for it.
    if name == "plot_plan":
        from .plotting import plot_plan

        return plot_plan
    raise AttributeError(f"module 'collocation_planner' has no attribute '{name}'")
