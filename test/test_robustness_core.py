"""Issue #5 without ROS nodes: the CLI's answers to bad scenario files, the core Planner's
catch-all, and the world the planner node assembles from its topics."""

from __future__ import annotations

import json
import logging
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from collocation_planner import cli
from collocation_planner.problem.scenario import (
    MAX_NODES,
    MAX_OBSTACLES,
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    load_scenario,
)
from collocation_planner.runtime.inputs import brief, obstacle_store, world_scenario
from collocation_planner.simulation.result import Progress
from collocation_planner.solve import planner, session, verification

ROOT = Path(__file__).resolve().parent.parent
SEED = ROOT / "config" / "seed_scenario.yaml"


def seed_document() -> dict[str, Any]:
    return yaml.safe_load(SEED.read_text())


def write(tmp_path: Path, document: Any, name: str = "scenario.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document) if not isinstance(document, str) else document)
    return path


def with_changes(**changes: Any) -> dict[str, Any]:
    """The seed file's document with ``ros__parameters`` keys replaced (nested dicts merge)."""
    document = seed_document()
    parameters = document["/**"]["ros__parameters"]
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(parameters.get(key), dict):
            parameters[key] = {**parameters[key], **value}
        else:
            parameters[key] = value
    return document


NAN, INF = float("nan"), float("inf")
SEED_OBSTACLES = seed_document()["/**"]["ros__parameters"]["obstacles"]

#: (scenario changes, text the message must hold: the field and the value).
BAD_FILES = {
    "nan start": ({"start": {"x": [NAN, 0.0]}}, ("'start.x[0]'", "nan", "must be finite")),
    "inf start": ({"start": {"y": [0.0, -INF]}}, ("'start.y[1]'", "-inf")),
    "nan yaw": ({"start": {"yaw": [0.0, NAN]}}, ("'start.yaw[1]'", "nan")),
    "unequal starts": ({"start": {"x": [0.0, 0.0, 1.0]}},
                       ("'start.x'", "3 entries for 2 vehicles")),
    "nan obstacle": ({"obstacles": {"y": [6.5, NAN, -3.0, 9.5, 15.5, 3.5]}},
                     ("'obstacles.y[1]'", "nan")),
    "zero radius": ({"obstacles": {"radius": [3.5, 0.0, 1.8, 2.0, 1.8, 2.0]}},
                    ("'obstacles.radius[1]'", "0.0", "must be > 0")),
    "negative radius": ({"obstacles": {"radius": [3.5, 2.0, 1.8, -2.0, 1.8, 2.0]}},
                        ("'obstacles.radius[3]'", "-2.0")),
    "unequal obstacles": ({"obstacles": {"x": [12.5]}}, ("'obstacles'", "'x': 1", "'y': 6")),
    "thousands of obstacles": (
        {"obstacles": {"x": [100.0 + i % 50 for i in range(3000)],
                       "y": [100.0 + i // 50 for i in range(3000)], "radius": [0.2] * 3000}},
        ("'obstacles' = 3000", f"at most {MAX_OBSTACLES}"),
    ),
    "obstacle over a start": (
        {"obstacles": {"x": [0.5], "y": [-4.0], "radius": [1.0]}},
        ("'start (rover2)'", "(0.0, -4.0)", "inside obstacle 0"),
    ),
    "obstacle over the goal": (
        {"obstacles": {"x": [25.0], "y": [15.0], "radius": [3.0]}},
        ("'goal'", "(25.0, 15.0, 2.5)", "the whole goal circle lies inside obstacle 0"),
    ),
    "nan goal": ({"goal": {"x": NAN}}, ("'goal.x'", "nan")),
    "zero goal radius": ({"goal": {"radius": 0.0}}, ("'goal.radius'", "0.0", "must be > 0")),
    "negative goal radius": ({"goal": {"radius": -2.5}}, ("'goal.radius'", "-2.5")),
    "two nodes": ({"collocation": {"nodes": 2}}, ("'collocation.nodes'", "= 2", ">= 3")),
    "too many nodes": ({"collocation": {"nodes": 100000}},
                       ("'collocation.nodes' = 100000", f"<= {MAX_NODES}")),
    "zero speed": ({"vehicle": {"speed": 0.0}}, ("'vehicle.speed'", "0.0", "must be >= 0.001")),
    "negative speed": ({"vehicle": {"speed": -0.2}}, ("'vehicle.speed'", "-0.2")),
    "zero wheelbase": ({"vehicle": {"wheelbase": 0.0}}, ("'vehicle.wheelbase'", "0.0")),
    "negative wheelbase": ({"vehicle": {"wheelbase": -2.0}}, ("'vehicle.wheelbase'", "-2.0")),
    "negative control weight": ({"weights": {"control": -1.0}},
                                ("'weights.control'", "-1.0", "must be >= 0")),
    "negative time weight": ({"weights": {"time": -1.0}}, ("'weights.time'", "-1.0")),
    "negative penalty weight": ({"weights": {"penalty": -0.1}}, ("'weights.penalty'", "-0.1")),
    "no vehicles": ({"vehicles": [], "start": {"x": [], "y": [], "yaw": []}},
                    ("'vehicles'", "at least one vehicle")),
    # Issue #10: a misspelt key planned with the default and exited 0.
    "misspelt key": ({"min_seperation": 5.0},
                     ("'min_seperation' = 5.0", "did you mean 'min_separation'?")),
    "unknown nested key": ({"obstacles": {"spin": [0.1]}},
                           ("'obstacles.spin'", "is not a known parameter")),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_a_bad_scenario_file_exits_2_naming_field_and_value(
    case: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    changes, shown = BAD_FILES[case]
    scenario = write(tmp_path, with_changes(**changes))
    out = tmp_path / "result.json"
    code = cli.main(["solve", str(scenario), "--output", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("error: invalid parameter "), err
    for text in shown:
        assert text in err, (text, err)
    assert "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "shown"),
    [
        ("/**:\n  ros__parameters: [1, 2\n", "is not valid YAML"),
        ("just a string\n", "is not a ROS 2 parameters file"),
        ("/**:\n  ros__parameters: 3\n", "needs a '/**:' section with 'ros__parameters'"),
    ],
)
def test_a_file_that_is_not_a_scenario_exits_2(
    text: str, shown: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = cli.main(["solve", str(write(tmp_path, text)), "--output", str(tmp_path / "r.json")])
    err = capsys.readouterr().err
    assert code == 2 and "'file'" in err and shown in err, err


def test_the_cli_process_exits_2_with_the_message(tmp_path: Path) -> None:
    """The exit code of the real process, for one bad file (the cases above call main())."""
    scenario = write(tmp_path, with_changes(**BAD_FILES["thousands of obstacles"][0]))
    done = subprocess.run(
        [sys.executable, "-m", "collocation_planner", "solve", str(scenario),
         "--output", str(tmp_path / "r.json")],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 2, done.stderr
    assert "error: invalid parameter 'obstacles' = 3000" in done.stderr
    assert "Traceback" not in done.stderr


# ---------------------------------------------------------------------------------------------
# The Planner never raises
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_seed() -> Scenario:
    return load_scenario(SEED).replace(nodes=21)


def test_an_exception_inside_the_solve_is_a_failed_result_with_its_traceback_logged(
    small_seed: Scenario, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def broken(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError("injected fault in the simulation check")

    monkeypatch.setattr(verification, "simulate_plan", broken)
    with caplog.at_level(logging.ERROR, logger="collocation_planner.solve.planner"):
        result = planner.Planner().plan(small_seed)
    assert not result.success and result.status == "error"
    assert result.message == "internal error: RuntimeError: injected fault in the simulation check"
    assert math.isnan(result.final_time) and result.vehicles == ()
    json.dumps(result.to_dict(), allow_nan=False)  # a valid RESULT.json
    assert "Traceback (most recent call last)" in caplog.text
    assert "in broken" in caplog.text and "injected fault" in caplog.text


def test_a_progress_callback_that_raises_does_not_break_the_plan(
    small_seed: Scenario, caplog: pytest.LogCaptureFixture
) -> None:
    calls = []

    def broken(progress: Progress) -> None:
        calls.append(progress.iteration)
        raise ValueError("a broken progress sink")

    with caplog.at_level(logging.ERROR, logger=session.__name__):
        result = planner.Planner().plan(small_seed, progress=broken)
    assert result.success, result.message
    assert len(calls) >= result.iterations
    assert "progress callback failed" in caplog.text and "a broken progress sink" in caplog.text


# ---------------------------------------------------------------------------------------------
# The world the planner node plans in
# ---------------------------------------------------------------------------------------------


def test_world_takes_the_latest_poses_and_keeps_the_file_start_of_the_others(
    small_seed: Scenario
) -> None:
    store = obstacle_store(small_seed.obstacles)
    store[("user", 3)] = Circle(40.0, 40.0, 1.0)
    world = world_scenario(small_seed, {"rover2": Pose(1.0, -5.0, 0.5)}, store,
                           Circle(24.0, 14.0, small_seed.goal.radius))
    assert world.starts == (small_seed.starts[0], Pose(1.0, -5.0, 0.5))
    assert world.goal == Circle(24.0, 14.0, small_seed.goal.radius)
    assert world.obstacles[:len(small_seed.obstacles)] == small_seed.obstacles
    assert world.obstacles[-1] == Circle(40.0, 40.0, 1.0)
    # No goal pose: the parameters' goal.
    assert world_scenario(small_seed, {}, store, None).goal == small_seed.goal


def test_world_errors_name_the_vehicle_and_the_marker_of_the_obstacle(
    small_seed: Scenario
) -> None:
    store = obstacle_store(small_seed.obstacles)
    store[("block", 7)] = Circle(3.0, 3.0, 1.0)
    with pytest.raises(ScenarioError) as raised:
        world_scenario(small_seed, {"rover1": Pose(3.2, 3.0, 0.0)}, store, None)
    assert raised.value.field == "start (rover1)"
    assert raised.value.value == (3.2, 3.0)
    assert "inside obstacle 0 (marker block/7) at (3.0, 3.0)" in raised.value.reason

    store[("block", 7)] = Circle(30.0, 30.0, 5.0)
    with pytest.raises(ScenarioError) as raised:
        world_scenario(small_seed, {}, store, Circle(30.5, 30.0, small_seed.goal.radius))
    assert raised.value.field == "goal"
    assert "lies inside obstacle 0 (marker block/7)" in raised.value.reason

    # The scenario file's own obstacles are markers obstacles/<i>.
    with pytest.raises(ScenarioError) as raised:
        world_scenario(small_seed, {"rover2": Pose(12.5, 6.5, 0.0)},
                       obstacle_store(small_seed.obstacles), None)
    assert "obstacle 0 (marker obstacles/0)" in raised.value.reason


def test_world_refuses_more_obstacles_than_the_planner_can_handle(small_seed: Scenario) -> None:
    store = {("crowd", i): Circle(100.0 + i, 100.0, 0.2) for i in range(MAX_OBSTACLES + 1)}
    with pytest.raises(ScenarioError) as raised:
        world_scenario(small_seed, {}, store, None)
    assert raised.value.field == "obstacles" and raised.value.value == MAX_OBSTACLES + 1
    del store[("crowd", 0)]
    assert len(world_scenario(small_seed, {}, store, None).obstacles) == MAX_OBSTACLES


def test_brief_keeps_a_few_lines_and_counts_the_rest() -> None:
    assert brief(["a", "b"], limit=3) == ["a", "b"]
    assert brief([str(i) for i in range(1000)], limit=5) == [
        "0", "1", "2", "3", "4", "... and 995 more like these"]
