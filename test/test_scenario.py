"""The scenario file: the contract's names, validation that names the field and the value."""

import math
from pathlib import Path

import pytest
import yaml

from collocation_planner.problem.scenario import (
    PARAMETER_DEFAULTS,
    ScenarioError,
    load_scenario,
    scenario_from_parameters,
    scenario_to_parameters,
)

CONFIG = Path(__file__).resolve().parent.parent / "config"


def seed_parameters() -> dict:
    return yaml.safe_load((CONFIG / "seed_scenario.yaml").read_text())["/**"]["ros__parameters"]


def test_seed_file_is_the_papers_setup():
    s = load_scenario(CONFIG / "seed_scenario.yaml")
    assert s.vehicle_names == ("rover1", "rover2")
    assert [(p.x, p.y, p.yaw) for p in s.starts] == [(0.0, 0.0, 0.0), (0.0, -4.0, 0.0)]
    assert (s.vehicle.speed, s.vehicle.wheelbase) == (0.2, 2.0)
    assert s.vehicle.max_steering == pytest.approx(math.pi / 2)
    assert (s.goal.x, s.goal.y, s.goal.radius) == (25.0, 15.0, 2.5)
    assert s.min_separation == 2.25 and s.nodes == 65
    assert [(o.x, o.y, o.radius) for o in s.obstacles] == [
        (12.5, 6.5, 3.5), (5.0, 4.0, 2.0), (7.0, -3.0, 1.8),
        (19.0, 9.5, 2.0), (17.5, 15.5, 1.8), (21.5, 3.5, 2.0),
    ]
    assert (s.weights.time, s.weights.goal, s.weights.control, s.weights.penalty) == (
        1.0, 0.0, 0.0, 0.0,
    )


def test_near_goal_file_moves_rover1_beside_the_goal():
    s = load_scenario(CONFIG / "near_goal_scenario.yaml")
    assert [(p.x, p.y) for p in s.starts] == [(30.0, 15.0), (0.0, -4.0)]


def test_parameters_round_trip():
    s = scenario_from_parameters(seed_parameters())
    flat = scenario_to_parameters(s)
    # Every scenario row, the collocation method's included (issue #13).
    assert set(flat) == set(PARAMETER_DEFAULTS)
    assert scenario_from_parameters(flat) == s


def test_obstacle_keys_may_be_omitted():
    params = seed_parameters()
    del params["obstacles"]
    assert scenario_from_parameters(params).obstacles == ()


@pytest.mark.parametrize(
    ("path", "value", "field", "shown"),
    [
        (("start", "y"), [0.0], "start.y", "[0.0]"),
        (("goal", "radius"), -1.0, "goal.radius", "-1.0"),
        (("goal", "x"), float("nan"), "goal.x", "nan"),
        (("vehicle", "speed"), 0.0, "vehicle.speed", "0.0"),
        (("vehicle", "wheelbase"), -2.0, "vehicle.wheelbase", "-2.0"),
        (("vehicle", "max_steering"), 2.0, "vehicle.max_steering", "2.0"),
        (("collocation", "nodes"), 2, "collocation.nodes", "2"),
        (("weights", "control"), -1.0, "weights.control", "-1.0"),
        (("obstacles", "radius"), [3.5, 2.0, -1.8, 2.0, 1.8, 2.0], "obstacles.radius[2]", "-1.8"),
        (("obstacles", "x"), [12.5, 5.0], "obstacles", "'x': 2"),
        (("start", "x"), [0.0, float("inf")], "start.x[1]", "inf"),
        (("vehicles",), ["rover1", "rover1"], "vehicles", "'rover1', 'rover1'"),
    ],
)
def test_bad_values_name_the_field_and_the_value(path, value, field, shown):
    params = seed_parameters()
    target = params
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    with pytest.raises(ScenarioError) as raised:
        scenario_from_parameters(params)
    assert raised.value.field == field
    assert f"'{field}'" in str(raised.value)
    assert shown in str(raised.value)


def test_start_inside_an_obstacle_names_the_vehicle_and_obstacle():
    params = seed_parameters()
    params["start"]["x"] = [0.0, 7.0]
    params["start"]["y"] = [0.0, -3.0]
    with pytest.raises(ScenarioError, match=r"rover2.*obstacle 2"):
        scenario_from_parameters(params)


def test_starts_closer_than_min_separation_name_both_vehicles_unless_released():
    params = seed_parameters()
    params["start"]["y"] = [0.0, -1.0]
    with pytest.raises(ScenarioError) as raised:
        scenario_from_parameters(params)
    assert raised.value.field == "start (rover1, rover2)"
    assert "1.000 m apart" in str(raised.value) and "min_separation = 2.25" in str(raised.value)
    # Exactly min_separation apart is allowed.
    params["start"]["y"] = [0.0, -2.25]
    assert scenario_from_parameters(params).starts[1].y == -2.25
    # Near the goal the separation is released, so close starts there are fine.
    params["start"] = {"x": [24.0, 25.0], "y": [15.0, 15.0], "yaw": [0.0, 0.0]}
    with pytest.raises(ScenarioError, match="apart"):
        scenario_from_parameters(params)
    params["separation_release_radius"] = 5.0
    assert len(scenario_from_parameters(params).starts) == 2


def test_goal_covered_by_an_obstacle_is_rejected():
    params = seed_parameters()
    params["obstacles"] = {"x": [25.0], "y": [15.0], "radius": [3.0]}
    with pytest.raises(ScenarioError, match="goal"):
        scenario_from_parameters(params)


def test_missing_section_and_missing_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("just: text\n")
    with pytest.raises(ScenarioError, match="ros__parameters"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="cannot be read"):
        load_scenario(tmp_path / "missing.yaml")
