"""The goal-circle packing bound: fleets that provably cannot fit are refused."""

import math
from pathlib import Path

import pytest

from collocation_planner.problem.packing import (
    goal_packing_error,
    required_goal_radius,
    unit_packing_radius,
)
from collocation_planner.problem.scenario import (
    Circle,
    ScenarioError,
    load_scenario,
    read_parameters_file,
    scenario_from_parameters,
)
from collocation_planner.solve.planner import Planner

CONFIG = Path(__file__).resolve().parent.parent / "config"


def test_two_vehicles_need_half_the_separation():
    # Two points min_separation apart fit in a circle of radius min_separation / 2.
    assert required_goal_radius(2, 2.25) == pytest.approx(1.125)


def test_seven_vehicles_fit_as_a_hexagon_around_the_centre():
    assert required_goal_radius(7, 2.0) == pytest.approx(2.0)


def test_above_the_exact_table_the_area_bound_holds():
    assert unit_packing_radius(25) == pytest.approx(5.0)
    assert required_goal_radius(25, 2.25) == pytest.approx(4 * 1.125)
    # Just above the table, the last exact radius is the stronger bound.
    assert unit_packing_radius(16) == pytest.approx(2 + math.sqrt(5))
    # The bound never falls as the fleet grows.
    radii = [unit_packing_radius(n) for n in range(1, 40)]
    assert radii == sorted(radii)


def test_sixteen_vehicles_in_a_three_metre_goal_are_refused_naming_the_radius():
    message = goal_packing_error(16, 2.25, 3.0)
    assert message is not None and "3.641" in message


def test_a_release_radius_lets_the_fleet_share_the_goal():
    assert goal_packing_error(16, 2.25, 3.0, separation_release_radius=5.0) is None


def test_one_vehicle_or_no_separation_always_fits():
    assert required_goal_radius(1, 2.25) == 0.0
    assert required_goal_radius(8, 0.0) == 0.0


@pytest.mark.parametrize("path", sorted(CONFIG.glob("*_scenario.yaml")), ids=lambda p: p.name)
def test_every_shipped_scenario_fits_its_goal(path: Path):
    s = load_scenario(path)
    assert goal_packing_error(
        s.vehicle_count, s.min_separation, s.goal.radius, s.separation_release_radius
    ) is None


def test_the_fleet_files_hold_their_fleets_with_room_to_spare():
    for name, vehicles in (("fleet8_scenario.yaml", 8), ("fleet16_scenario.yaml", 16)):
        s = load_scenario(CONFIG / name)
        assert s.vehicle_count == vehicles
        assert s.goal.radius > 1.5 * required_goal_radius(vehicles, s.min_separation)
        assert math.isclose(s.min_separation, 2.25)


SEED = CONFIG / "seed_scenario.yaml"


def test_a_goal_too_small_for_the_fleet_is_refused_naming_field_value_and_radius_needed():
    seed = load_scenario(SEED)
    with pytest.raises(ScenarioError) as refused:
        seed.replace(goal=Circle(seed.goal.x, seed.goal.y, 1.1))
    error = refused.value
    assert (error.field, error.value) == ("goal.radius", 1.1)
    assert "1.125 m" in error.reason and "separation_release_radius = 0" in error.reason
    # Parameters (the nodes' path, and their parameter changes) are refused the same way.
    parameters = {**read_parameters_file(SEED), "goal.radius": 1.1}
    with pytest.raises(ScenarioError) as from_parameters:
        scenario_from_parameters(parameters)
    assert (from_parameters.value.field, from_parameters.value.value) == ("goal.radius", 1.1)


def test_a_goal_inside_an_obstacle_is_named_as_such_before_the_packing_bound():
    seed = load_scenario(SEED)
    with pytest.raises(ScenarioError) as refused:
        seed.replace(goal=Circle(12.5, 6.5, 1.0))  # inside obstacle 0, and too small
    assert refused.value.field == "goal" and refused.value.obstacle == 0


def test_a_goal_just_big_enough_is_accepted_and_planned():
    seed = load_scenario(SEED)
    scenario = seed.replace(goal=Circle(seed.goal.x, seed.goal.y, 1.2))
    result = Planner().plan(scenario)
    assert result.success, result.message
    ends = [(v.x[-1], v.y[-1]) for v in result.vehicles]
    assert all(math.hypot(x - 25.0, y - 15.0) <= 1.2 + 1e-6 for x, y in ends)
    assert math.dist(*ends) >= 2.25 - 1e-6


def test_any_release_radius_lets_a_too_small_goal_through():
    # Released within 0.5 m of the goal centre: both vehicles may end at the centre.
    seed = load_scenario(SEED)
    released = seed.replace(separation_release_radius=0.5,
                            goal=Circle(seed.goal.x, seed.goal.y, 0.8))
    assert released.goal.radius == 0.8
