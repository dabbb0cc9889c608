"""Shared fixtures: the shipped scenarios and one Planner per test session (build once).

Tests by tier (markers registered in ``pytest.ini``):

* ``ros``: needs ROS 2 (rclpy, message types, node processes). A module marked ``ros`` as a
  whole (``pytestmark = pytest.mark.ros``) imports messages at its top, so where rclpy is not
  installed it is skipped before it is imported, with the reason; a single ``ros`` test
  elsewhere is skipped when it would run. ``pytest -m "not ros"`` runs the ROS-free core.
* ``slow``: more than about 20 s here; ``pytest -m "not slow"`` is the quick pass.
* ``numerics``: plans whose solver path rounding can change (``pytest -m numerics``: what CI
  runs again under other arithmetic).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import pytest

from collocation_planner.problem.scenario import Scenario, load_scenario
from collocation_planner.solve.planner import Planner

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config"
# The node-process harness the tests share with scripts/closed_loop.py (``import ros_harness``).
sys.path.insert(0, str(ROOT / "tools"))

#: ROS 2 is installed (its Python client library can be found).
ROS_INSTALLED = importlib.util.find_spec("rclpy") is not None
NO_ROS = "needs ROS 2: rclpy is not installed"
#: How a test module marks itself ``ros`` as a whole.
_ROS_MODULE_MARK = "pytestmark = pytest.mark.ros"

#: Test files whose plans take a solver path that rounding can change: marked ``numerics``.
NUMERICS_FILES = frozenset({
    "test_solve.py", "test_fleets.py", "test_receding.py", "test_radau.py",
    "test_moving_and_mixed.py", "test_method_choice.py", "test_worlds.py",
})


class _SkippedModule(pytest.Module):
    """A ROS test module where ROS is missing: reported skipped, never imported."""

    def collect(self) -> list[pytest.Item]:
        raise pytest.skip.Exception(f"{self.path.name} {NO_ROS}")


def pytest_pycollect_makemodule(module_path: Path, parent: pytest.Collector) -> Any:
    if ROS_INSTALLED or _ROS_MODULE_MARK not in module_path.read_text(encoding="utf-8"):
        return None
    return _SkippedModule.from_parent(parent, path=module_path)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if item.path.name in NUMERICS_FILES:
            item.add_marker(pytest.mark.numerics)


def pytest_runtest_setup(item: pytest.Item) -> None:
    if not ROS_INSTALLED and item.get_closest_marker("ros") is not None:
        pytest.skip(NO_ROS)


@pytest.fixture(scope="session")
def seed_scenario() -> Scenario:
    return load_scenario(CONFIG / "seed_scenario.yaml")


@pytest.fixture(scope="session")
def near_goal_scenario() -> Scenario:
    return load_scenario(CONFIG / "near_goal_scenario.yaml")


@pytest.fixture(scope="session")
def planner() -> Planner:
    return Planner()
