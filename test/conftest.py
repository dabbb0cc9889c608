"""Shared fixtures: the shipped scenarios and one Planner per test session (build once).

Tests that need ROS 2 (rclpy, message types, node processes) carry the ``ros`` marker, so
``pytest -m "not ros"`` runs the ROS-free core alone; tests that plan carry ``numerics``
(``pytest -m numerics``: what CI runs again under other arithmetic). The markers are
registered in ``pytest.ini``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from collocation_planner.problem.scenario import Scenario, load_scenario
from collocation_planner.solve.planner import Planner

CONFIG = Path(__file__).resolve().parent.parent / "config"

#: Test files whose plans take a solver path that rounding can change: marked ``numerics``.
NUMERICS_FILES = frozenset({
    "test_solve.py", "test_fleets.py", "test_receding.py", "test_radau.py",
    "test_moving_and_mixed.py", "test_method_choice.py", "test_worlds.py",
})


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in NUMERICS_FILES:
            item.add_marker(pytest.mark.numerics)


@pytest.fixture(scope="session")
def seed_scenario() -> Scenario:
    return load_scenario(CONFIG / "seed_scenario.yaml")


@pytest.fixture(scope="session")
def near_goal_scenario() -> Scenario:
    return load_scenario(CONFIG / "near_goal_scenario.yaml")


@pytest.fixture(scope="session")
def planner() -> Planner:
    return Planner()
