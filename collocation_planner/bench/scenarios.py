"""The scenarios the benchmark sections share: the shipped files they plan, and adjustments."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from collocation_planner.problem.scenario import Scenario

__all__ = [
    "fleet_family_paths", "fleet_scenario_path", "seed_scenario_path", "with_time_limit",
]

_CONFIG = Path(__file__).resolve().parents[2] / "config"


def _config_file(name: str) -> Path:
    """A scenario shipped in ``config/``: the source tree, else the installed share dir."""
    source = _CONFIG / name
    if source.exists():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("collocation_planner")) / "config" / name
    except Exception:  # no ROS environment: report the source-tree path that is missing
        return source


def seed_scenario_path() -> Path:
    return _config_file("seed_scenario.yaml")


def fleet_scenario_path() -> Path:
    return _config_file("four_vehicle_scenario.yaml")


def fleet_family_paths() -> tuple[Path, Path]:
    """The 8- and 16-vehicle fleet files."""
    return _config_file("fleet8_scenario.yaml"), _config_file("fleet16_scenario.yaml")


def with_time_limit(scenario: Scenario, limit_s: float) -> Scenario:
    """``scenario`` with a wall-time budget of at least ``limit_s`` [s] per plan, so that a
    timed run is not cut short by the scenario's own ``solver.max_solve_time``."""
    solver = dataclasses.replace(
        scenario.solver, max_solve_time=max(scenario.solver.max_solve_time, limit_s)
    )
    return scenario.replace(solver=solver)
