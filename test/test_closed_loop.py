"""The disturbed closed loop end to end (issue #12): planner and simulator as processes, the
seeded disturbed world, planned once versus replanned every second."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from collocation_planner.problem.scenario import load_scenario
from collocation_planner.ros import testing as harness

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "config" / "disturbed_scenario.yaml"


def _closed_loop(tmp: Path, salt: int, *options: str) -> tuple[int, dict]:
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "closed_loop.py"), str(SCENARIO),
         "--output", str(tmp), "--domain-id", str(harness.domain_id(salt=salt)), *options],
        capture_output=True, text=True, timeout=240,
    )
    report = json.loads((tmp / "closed_loop_report.json").read_text())
    return done.returncode, report


def test_the_disturbed_fleet_misses_open_loop_and_arrives_when_replanned(
    tmp_path: Path,
) -> None:
    code, open_loop = _closed_loop(tmp_path / "open", 81, "--replan-period", "0",
                                   "--time-scale", "20")
    assert code == 1, open_loop
    assert not open_loop["checks"]["inside_goal"], "the disturbance must matter"

    code, replanned = _closed_loop(tmp_path / "closed", 83)  # the file: 1 s period, 5x
    checks = replanned["checks"]
    assert code == 0 and all(checks.values()), (checks, replanned["replans"])
    assert replanned["replans"]["count"] >= 10 and replanned["replans"]["warm"] >= 5
    for entry in replanned["report"]["vehicles"].values():
        assert entry["inside_goal"] and entry["replans"] >= 10
        # Against every obstacle as it moved, the crossing one included, over the mission.
        assert entry["min_obstacle_clearance"] >= 0.0
    assert replanned["report"]["arrival_spread"] <= 2.0
    # A mixed fleet: rover2 steers at most 1.2 rad in every stream it was sent.
    scenario = load_scenario(SCENARIO)
    for name, peak in replanned["steering_peak"].items():
        assert peak <= scenario.limits(name).max_steering + 1e-6, (name, peak)
    assert replanned["steering_peak"]["rover2"] <= 1.2 + 1e-6
