"""The scenario file: the contract's names, validation that names the field and the value."""

import math
from pathlib import Path

import pytest
import yaml

from collocation_planner.problem.scenario import (
    MAX_OBSTACLES,
    MAX_SCENARIO_BYTES,
    PARAMETER_DEFAULTS,
    Circle,
    Pose,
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


# --- files no one should have to parse --------------------------------------------------------

SEED_TEXT = (CONFIG / "seed_scenario.yaml").read_text()


def alias_bomb(levels: int, fan_out: int = 9) -> str:
    """The seed with ``min_separation`` an alias tree of fan_out**levels numbers, in a file
    of about 40 * fan_out * levels bytes more."""
    lines = ["bomb:", f"  l0: &l0 [{', '.join(['1.0'] * fan_out)}]"]
    for level in range(1, levels + 1):
        lines.append(f"  l{level}: &l{level} [{', '.join([f'*l{level - 1}'] * fan_out)}]")
    assert "min_separation: 2.25" in SEED_TEXT
    return "\n".join(lines) + "\n" + SEED_TEXT.replace(
        "min_separation: 2.25", f"min_separation: *l{levels}")


def test_an_alias_bomb_is_refused_at_once_naming_the_file(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb(levels=5))  # 9**5 = 59049 numbers behind one key
    assert path.stat().st_size < 2000
    with pytest.raises(ScenarioError) as raised:
        load_scenario(path)
    assert raised.value.field == "file" and str(path) in str(raised.value)
    assert "aliases" in raised.value.reason and len(str(raised.value)) < 1000


def test_a_few_aliases_still_load(tmp_path):
    text = SEED_TEXT.replace("radius: 2.5}", "radius: &r 2.5}").replace(
        "separation_release_radius: 0.0", "separation_release_radius: *r")
    path = tmp_path / "few.yaml"
    path.write_text(text)
    assert load_scenario(path).separation_release_radius == 2.5


def test_every_quoted_value_is_capped():
    """A value of 100 000 numbers (or what aliases expand to) is quoted in a few hundred
    characters; a short one exactly as repr gives it."""
    error = ScenarioError("obstacles.x", [[0.5] * 1000] * 100, "must be a list of numbers")
    assert len(str(error)) < 400 and "obstacles.x" in str(error)
    assert "'goal.radius' = -2.5:" in str(ScenarioError("goal.radius", -2.5, "must be > 0"))
    assert str(ScenarioError("file", "a" * 10_000, "cannot be read")).count("a") < 300


def test_a_file_above_the_size_limit_is_refused_before_it_is_parsed(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text(SEED_TEXT + ("# padding\n" * (MAX_SCENARIO_BYTES // 10 + 1)))
    with pytest.raises(ScenarioError) as raised:
        load_scenario(path)
    assert raised.value.field == "file" and "larger than" in raised.value.reason


def test_the_size_limit_is_far_above_the_largest_valid_scenario(tmp_path):
    """500 obstacles and 64 vehicles, every number with 17 significant digits: a valid file
    an order of magnitude below the limit."""
    base = scenario_from_parameters(seed_parameters())
    odd = 0.12345678901234567
    names = tuple(f"vehicle_{i:02d}" for i in range(64))
    largest = base.replace(
        vehicle_names=names,
        starts=tuple(Pose(3.0 * i + odd, -100.0 + odd, odd) for i in range(64)),
        goal=Circle(100.0 + odd, -2000.0 + odd, 500.0 + odd),
        obstacles=tuple(Circle(1000.0 + 3.0 * (i % 50) + odd, 1000.0 + 3.0 * (i // 50) + odd,
                               1.0 + odd) for i in range(MAX_OBSTACLES)),
    )
    path = tmp_path / "largest.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": scenario_to_parameters(largest)}}))
    assert load_scenario(path) == largest
    assert path.stat().st_size * 10 < MAX_SCENARIO_BYTES, path.stat().st_size


def test_a_key_given_twice_is_refused_naming_the_key_and_both_lines(tmp_path):
    lines = SEED_TEXT.splitlines()
    at = next(i for i, line in enumerate(lines) if line.strip().startswith("min_separation"))
    lines.insert(at + 1, lines[at].replace(lines[at].split(":")[1], " 9.0"))
    path = tmp_path / "twice.yaml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ScenarioError) as raised:
        load_scenario(path)
    assert raised.value.field == "file"
    assert f"'min_separation' twice in one mapping (lines {at + 1} and {at + 2})" in str(
        raised.value)


def test_a_file_that_is_not_utf8_is_refused_naming_the_byte(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(SEED_TEXT.encode() + "# caf\xe9\n".encode("latin-1"))
    with pytest.raises(ScenarioError) as raised:
        load_scenario(path)
    assert raised.value.field == "file" and "not UTF-8" in raised.value.reason
    assert "0xe9" in raised.value.reason


def test_a_goal_no_plan_can_reach_before_2038_is_refused_naming_the_fields():
    """1e6 m at 0.002 m/s is a plan of 5e8 s (its stamps would wrap to 1901); 1e6 m at
    0.2 m/s (5e6 s) is still a scenario."""
    params = seed_parameters()
    params["goal"] = {"x": 1.0e6, "y": 0.0, "radius": 2.5}
    assert scenario_from_parameters(params).goal.x == 1.0e6
    params["vehicle"]["speed"] = 0.002
    with pytest.raises(ScenarioError) as raised:
        scenario_from_parameters(params)
    assert raised.value.field == "goal, vehicle.speed (rover1)"
    assert "2038" in raised.value.reason and "goal.x" in raised.value.reason
