"""Shared fixtures: the shipped scenarios and one Planner per test session (build once)."""

from __future__ import annotations

from pathlib import Path

import pytest

from collocation_planner.planner import Planner
from collocation_planner.scenario import Scenario, load_scenario

CONFIG = Path(__file__).resolve().parent.parent / "config"


@pytest.fixture(scope="session")
def seed_scenario() -> Scenario:
    return load_scenario(CONFIG / "seed_scenario.yaml")


@pytest.fixture(scope="session")
def near_goal_scenario() -> Scenario:
    return load_scenario(CONFIG / "near_goal_scenario.yaml")


@pytest.fixture(scope="session")
def planner() -> Planner:
    return Planner()
