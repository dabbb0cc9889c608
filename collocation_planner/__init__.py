"""Minimum-time collocation planning for several car-like vehicles that reach a goal together.

The core imports no ROS and serves notebooks, the CLI and the nodes alike::

    from collocation_planner import load_scenario, Planner, simulate_plan, plot_plan

    scenario = load_scenario("config/seed_scenario.yaml")
    result = Planner().plan(scenario)          # PlanResult; never raises for a valid scenario
    paths = simulate_plan(scenario, result.vehicles)
    plot_plan(scenario, result, paths).savefig("seed.png")
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Public name -> the module that defines it. Loaded on first use: importing the package stays
#: cheap (no CasADi, SciPy or matplotlib), which lets the node entry points take over SIGINT
#: before anything heavy is imported.
_EXPORTS = {
    "Circle": "scenario",
    "Pose": "scenario",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "SolverSettings": "scenario",
    "VehicleParams": "scenario",
    "Weights": "scenario",
    "load_scenario": "scenario",
    "scenario_from_parameters": "scenario",
    "scenario_to_parameters": "scenario",
    "PlanChecks": "simulate",
    "SimulatedPath": "simulate",
    "check_paths": "simulate",
    "integrate_steering": "simulate",
    "simulate_plan": "simulate",
    "PlanResult": "result",
    "Planner": "planner",
    "Progress": "result",
    "STAGES": "result",
    "json_safe": "result",
    "plan": "planner",
    "problem_shape": "layout",
    "max_deviation": "simulate",
    "min_obstacle_clearance": "simulate",
    "min_pair_separation": "simulate",
    "SolverProcess": "solver_process",
    "Tuning": "tuning",
    "VehiclePlan": "trajectory",
    "plot_plan": "plotting",
}

__all__ = [
    "STAGES",
    "Circle",
    "PlanChecks",
    "PlanResult",
    "Planner",
    "Pose",
    "Progress",
    "Scenario",
    "ScenarioError",
    "SimulatedPath",
    "SolverProcess",
    "SolverSettings",
    "Tuning",
    "VehicleParams",
    "VehiclePlan",
    "Weights",
    "check_paths",
    "integrate_steering",
    "json_safe",
    "load_scenario",
    "max_deviation",
    "min_obstacle_clearance",
    "min_pair_separation",
    "plan",
    "plot_plan",
    "problem_shape",
    "scenario_from_parameters",
    "scenario_to_parameters",
    "simulate_plan",
]

if TYPE_CHECKING:
    from .layout import problem_shape
    from .planner import Planner, plan
    from .plotting import plot_plan
    from .result import STAGES, PlanResult, Progress, json_safe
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
    from .simulate import (
        PlanChecks,
        SimulatedPath,
        check_paths,
        integrate_steering,
        max_deviation,
        min_obstacle_clearance,
        min_pair_separation,
        simulate_plan,
    )
    from .solver_process import SolverProcess
    from .trajectory import VehiclePlan
    from .tuning import Tuning


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'collocation_planner' has no attribute '{name}'")
    return getattr(importlib.import_module(f".{module}", __name__), name)
