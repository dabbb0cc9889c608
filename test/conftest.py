"""Shared fixtures: the shipped scenarios and one Planner per test session (build once).

Tests that need ROS 2 (rclpy, message types, node processes) carry the ``ros`` marker, so
``pytest -m "not ros"`` runs the ROS-free core alone.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from collocation_planner.problem.scenario import Scenario, load_scenario
from collocation_planner.solve.planner import Planner

CONFIG = Path(__file__).resolve().parent.parent / "config"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "ros: needs ROS 2 (rclpy, messages, node processes)")


@pytest.fixture(scope="session")
def seed_scenario() -> Scenario:
    return load_scenario(CONFIG / "seed_scenario.yaml")


@pytest.fixture(scope="session")
def near_goal_scenario() -> Scenario:
    return load_scenario(CONFIG / "near_goal_scenario.yaml")


@pytest.fixture(scope="session")
def planner() -> Planner:
    return Planner()
