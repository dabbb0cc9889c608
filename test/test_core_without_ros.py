"""The core is usable where ROS is not installed: it imports, plans and simulates with rclpy
and every message package blocked."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_BLOCKED_RUN = r"""
import importlib.abc, sys

class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        top = name.split(".")[0]
        if (top.startswith(("rclpy", "rcl_", "rosidl", "rmw")) or top.endswith(("_msgs", "_srvs"))
                or top == "builtin_interfaces"):
            raise ImportError(f"ROS is blocked in this test: {name}")
        return None

sys.meta_path.insert(0, Block())
import pkgutil
import collocation_planner
core = [m.name for m in pkgutil.walk_packages(collocation_planner.__path__, "collocation_planner.")
        if not m.ispkg and not m.name.startswith("collocation_planner.ros")
        and m.name != "collocation_planner.__main__"]
for name in core:
    __import__(name)
from collocation_planner import Planner, load_scenario, simulate_plan
scenario = load_scenario(sys.argv[1]).replace(nodes=17)
result = Planner().plan(scenario)
assert result.success, result.message
simulate_plan(scenario, result.vehicles)
print("core modules:", len(core), "tf", round(result.final_time, 2))
"""


def test_every_core_module_imports_and_plans_with_ros_blocked() -> None:
    done = subprocess.run(
        [sys.executable, "-c", _BLOCKED_RUN, str(ROOT / "config" / "seed_scenario.yaml")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "core modules:" in done.stdout
