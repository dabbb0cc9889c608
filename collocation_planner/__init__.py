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
    "Circle": "problem.scenario",
    "Pose": "problem.scenario",
    "Scenario": "problem.scenario",
    "ScenarioError": "problem.scenario",
    "SolverSettings": "problem.scenario",
    "VehicleParams": "problem.scenario",
    "Weights": "problem.scenario",
    "load_scenario": "problem.scenario",
    "scenario_from_parameters": "problem.scenario",
    "scenario_to_parameters": "problem.scenario",
    "PlanChecks": "simulation.replay",
    "SimulatedPath": "simulation.replay",
    "check_paths": "simulation.replay",
    "integrate_steering": "simulation.replay",
    "simulate_plan": "simulation.replay",
    "PlanResult": "simulation.result",
    "Planner": "solve.planner",
    "Progress": "simulation.result",
    "STAGES": "simulation.result",
    "json_safe": "simulation.result",
    "plan": "solve.planner",
    "problem_shape": "transcriptions.layout",
    "max_deviation": "simulation.replay",
    "min_obstacle_clearance": "simulation.replay",
    "min_pair_separation": "simulation.replay",
    "SolverProcess": "solve.solver_process",
    "Tuning": "problem.tuning",
    "VehiclePlan": "transcriptions.trajectory",
    "plot_plan": "analysis.plotting",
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
    from collocation_planner.analysis.plotting import plot_plan
    from collocation_planner.problem.scenario import (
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
    from collocation_planner.problem.tuning import Tuning
    from collocation_planner.simulation.replay import (
        PlanChecks,
        SimulatedPath,
        check_paths,
        integrate_steering,
        max_deviation,
        min_obstacle_clearance,
        min_pair_separation,
        simulate_plan,
    )
    from collocation_planner.simulation.result import STAGES, PlanResult, Progress, json_safe
    from collocation_planner.solve.planner import Planner, plan
    from collocation_planner.solve.solver_process import SolverProcess
    from collocation_planner.transcriptions.layout import problem_shape
    from collocation_planner.transcriptions.trajectory import VehiclePlan


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'collocation_planner' has no attribute '{name}'")
    return getattr(importlib.import_module(f".{module}", __name__), name)
