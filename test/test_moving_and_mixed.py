"""Moving obstacles and mixed fleets (issue #12), in the core: the NLP plans around where an
obstacle will be, every check follows it in time, and each vehicle keeps its own limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collocation_planner.problem.scenario import (
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    VehicleParams,
    scenario_from_parameters,
    scenario_to_parameters,
)
from collocation_planner.runtime.world import SteeringCommand, World
from collocation_planner.simulation.replay import min_obstacle_clearance, simulate_plan
from collocation_planner.solve.planner import Planner

#: A disc coming down at 0.1 m/s (the world test below).
CROSSING = Circle(12.0, 22.0, 1.0, vx=0.0, vy=-0.1)


def _crossing(plan, vehicle: VehicleParams) -> Circle:
    """A disc of radius 1 m coming down at 0.1 m/s that is where ``plan``'s vehicle is at
    t = 100 s: across its route whichever of the equally fast routes the planner took."""
    x, y, _ = plan.states_at(np.array([100.0]), vehicle)
    return Circle(round(float(x[0]), 3), round(float(y[0]), 3) + 10.0, 1.0, vx=0.0, vy=-0.1)


def _dense_clearance(scenario: Scenario, result, obstacles) -> float:
    """Smallest distance [m] of the planned cubics, 20 samples per interval, to ``obstacles``
    where they are at each sample's time."""
    clearance = math.inf
    for v, plan in enumerate(result.vehicles):
        times = plan.dense_times(20)
        x, y, _ = plan.states_at(times, scenario.limits(v))
        clearance = min(clearance, min_obstacle_clearance(x, y, obstacles, times))
    return clearance


def test_clearance_follows_a_moving_obstacle_in_time() -> None:
    # A vehicle standing at the origin; a disc of radius 1 passes through it at t = 5 s.
    times = np.linspace(0.0, 10.0, 101)
    still = np.zeros_like(times)
    mover = Circle(-5.0, 0.0, 1.0, vx=1.0)
    assert min_obstacle_clearance(still, still, [mover], times) == pytest.approx(-1.0)
    # Until t = 3.9 s its centre is 1.1 m away at the closest: 0.1 m from its edge.
    assert min_obstacle_clearance(still[:40], still[:40], [mover], times[:40]) == \
        pytest.approx(0.1)
    with pytest.raises(ValueError, match="sample times"):
        min_obstacle_clearance(still, still, [mover])


def test_a_crossing_obstacle_is_planned_around_in_time(
    seed_scenario: Scenario, planner: Planner
) -> None:
    ignored = planner.plan(seed_scenario)
    assert ignored.success
    crossing = _crossing(ignored.vehicles[0], seed_scenario.limits(0))
    # The plan that knows nothing of it drives through it: the scenario matters.
    assert _dense_clearance(seed_scenario, ignored, [crossing]) < -0.3

    scenario = seed_scenario.replace(obstacles=seed_scenario.obstacles + (crossing,))
    result = planner.plan(scenario)
    assert result.success, result.message
    assert result.checks.goal_reached
    planned = _dense_clearance(scenario, result, scenario.obstacles)
    assert planned >= -1e-3
    simulated = simulate_plan(scenario, result.vehicles)
    driven = min(min_obstacle_clearance(p.x, p.y, [crossing], p.t) for p in simulated)
    assert driven >= -1e-3
    assert result.checks.min_obstacle_clearance >= -1e-3  # the verification saw it move


def test_obstacle_velocities_come_from_the_scenario_file_and_are_checked(
    seed_scenario: Scenario,
) -> None:
    parameters = scenario_to_parameters(seed_scenario)
    count = len(seed_scenario.obstacles)
    assert parameters["obstacles.vx"] == [0.0] * count
    moving = {**parameters, "obstacles.vx": [0.0] * (count - 1) + [0.25],
              "obstacles.vy": [0.0] * count}
    scenario = scenario_from_parameters(moving)
    assert scenario.obstacles[-1].vx == 0.25 and scenario.obstacles[-1].moving
    assert scenario_from_parameters(scenario_to_parameters(scenario)) == scenario
    assert scenario.obstacles[-1].at(4.0).x == pytest.approx(seed_scenario.obstacles[-1].x + 1.0)

    with pytest.raises(ScenarioError) as short:
        scenario_from_parameters({**parameters, "obstacles.vx": [0.1]})
    assert short.value.field == "obstacles" and "obstacles.vx" in short.value.reason
    with pytest.raises(ScenarioError) as not_finite:
        scenario_from_parameters({**moving, "obstacles.vy": [math.nan] * count})
    assert not_finite.value.field == "obstacles.vy[0]"
    with pytest.raises(ScenarioError) as too_fast:
        scenario_from_parameters({**moving, "obstacles.vx": [80.0] * count,
                                  "obstacles.vy": [80.0] * count})
    assert "moves at 113.137 m/s" in too_fast.value.reason and too_fast.value.value == (80.0, 80.0)


def test_the_world_moves_obstacles_from_the_mission_start(seed_scenario: Scenario) -> None:
    scenario = seed_scenario.replace(obstacles=(CROSSING,))
    world = World(scenario)
    world.advance(50.0)  # nothing followed yet: it stands where the file put it
    assert world.obstacles_at(world.time)[("obstacles", 0)].y == pytest.approx(22.0)
    times = np.array([0.0, 10.0])
    world.start("rover1", SteeringCommand(1, times, np.zeros(2)), wall=0.0)
    world.advance(10.0)
    assert world.obstacles_at(world.time)[("obstacles", 0)].y == pytest.approx(21.0)
    world.reset()
    assert world.obstacles_at(world.time)[("obstacles", 0)].y == pytest.approx(22.0)


def test_the_report_measures_clearance_to_the_obstacle_as_it_moved() -> None:
    # rover1 drives 2 m along +x in 10 s; a disc of radius 0.5 comes down across x = 1 and
    # is at y = 0 at t = 5 s, when rover1 is there: it is hit, though at t = 0 the disc is
    # 5 m away and where it ends (y = -5) it is 5 m away too.
    mover = Circle(1.0, 5.0, 0.5, vx=0.0, vy=-1.0)
    scenario = Scenario(vehicle_names=("rover1",), starts=(Pose(0.0, 0.0, 0.0),),
                        goal=Circle(2.0, 0.0, 0.5), obstacles=(mover,),
                        vehicle=VehicleParams(speed=0.2))
    world = World(scenario)
    world.start("rover1", SteeringCommand(1, np.array([0.0, 10.0]), np.zeros(2)), wall=0.0)
    world.advance(11.0)
    entry = world.report()["vehicles"]["rover1"]
    assert entry["min_obstacle_clearance"] == pytest.approx(-0.5, abs=1e-3)


def test_a_mixed_fleet_plans_each_vehicle_within_its_own_limits(
    seed_scenario: Scenario, planner: Planner
) -> None:
    vehicle = VehicleParams(speed=(0.2, 0.3), wheelbase=(2.0, 3.0), max_steering=(1.2, 0.5))
    scenario = seed_scenario.replace(vehicle=vehicle)
    result = planner.plan(scenario)
    assert result.success, result.message
    assert result.checks.goal_reached
    steering = [np.abs(plan.steering).max() for plan in result.vehicles]
    assert steering[0] <= 1.2 + 1e-6 and steering[1] <= 0.5 + 1e-6  # Ipopt's bound relax
    # The replay drives each vehicle at its own speed and wheelbase; it only matches the
    # plan if the NLP used them too.
    assert result.checks.max_plan_deviation < 1e-3
    uniform = planner.plan(seed_scenario.replace(vehicle=VehicleParams(speed=0.2)))
    # rover2 is 50 % faster, rover1 as fast as before: the shared arrival is not later.
    assert result.final_time <= uniform.final_time * 1.05


def test_per_vehicle_limits_are_checked_naming_vehicle_and_value(
    seed_scenario: Scenario,
) -> None:
    parameters = scenario_to_parameters(seed_scenario)
    scenario = scenario_from_parameters({**parameters, "vehicle.speed": [0.2, 0.4]})
    assert scenario.limits("rover2").speed == 0.4 and scenario.limits(0).speed == 0.2
    assert scenario_to_parameters(scenario)["vehicle.speed"] == [0.2, 0.4]
    with pytest.raises(ScenarioError) as wrong_length:
        scenario_from_parameters({**parameters, "vehicle.speed": [0.2, 0.3, 0.4]})
    assert wrong_length.value.field == "vehicle.speed"
    assert "3 entries for 2 vehicles" in wrong_length.value.reason
    with pytest.raises(ScenarioError) as out_of_range:
        scenario_from_parameters({**parameters, "vehicle.max_steering": [1.0, 2.0]})
    assert out_of_range.value.field == "vehicle.max_steering[1] (rover2)"
    assert out_of_range.value.value == 2.0
