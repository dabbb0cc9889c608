"""Receding-horizon replanning in the core: the fleet located on its plan, starts predicted
ahead, and the rest of the plan as a warm start the planner converges from quickly."""

from __future__ import annotations

import math

import pytest

from collocation_planner.problem.scenario import Circle, Pose, Scenario, ScenarioError
from collocation_planner.runtime.receding import (
    MARGIN_SPARE,
    Pace,
    fleet_progress,
    predicted_starts,
    progress_along,
    remaining_plan,
    replan_world,
)


def test_a_pose_is_located_on_its_plan_and_its_offset_is_kept_ahead(
    planner, seed_scenario: Scenario
) -> None:
    result = planner.plan(seed_scenario)
    assert result.success, result.message
    plans = result.vehicles
    x, y, yaw = plans[0].states_at([30.0], seed_scenario.vehicle)
    assert progress_along(plans[0], Pose(float(x[0]), float(y[0]), 0.0),
                          seed_scenario.vehicle) == pytest.approx(30.0, abs=0.5)
    # Both vehicles 30 s along, rover1 0.3 m off its plan to the north.
    poses = []
    for plan, dy in zip(plans, (0.3, 0.0)):
        px, py, pyaw = plan.states_at([30.0], seed_scenario.vehicle)
        poses.append(Pose(float(px[0]), float(py[0]) + dy, float(pyaw[0])))
    now = fleet_progress(plans, poses, seed_scenario.vehicle)
    assert now == pytest.approx(30.0, abs=1.0)
    starts, later = predicted_starts(plans, poses, seed_scenario.vehicle, now, ahead=4.0)
    assert later == pytest.approx(now + 4.0)
    # The offset from the plan is carried ahead, not erased.
    for start, dy, plan in zip(starts, (0.3, 0.0), plans):
        ahead_x, ahead_y, _ = plan.states_at([later], seed_scenario.vehicle)
        offset = math.hypot(start.x - float(ahead_x[0]), start.y - float(ahead_y[0]))
        assert offset == pytest.approx(dy, abs=0.15)


def test_the_rest_of_a_plan_warm_starts_the_replan_at_the_same_arrival(
    planner, seed_scenario: Scenario
) -> None:
    result = planner.plan(seed_scenario)
    elapsed = 50.0
    rest = remaining_plan(result, elapsed, seed_scenario.vehicle)
    assert rest.final_time == pytest.approx(result.final_time - elapsed)
    assert rest.decision is None and rest.vehicles[0].t[0] == 0.0
    starts = [Pose(float(p.x[0]), float(p.y[0]), float(p.yaw[0])) for p in rest.vehicles]
    replan = planner.plan(seed_scenario.with_starts(starts), warm_start=rest)
    assert replan.success and replan.initial_guess == "warm", replan.message
    # One shared, free final time: the remaining time, not a new mission.
    assert replan.final_time == pytest.approx(result.final_time - elapsed, rel=1e-3)
    # Warm: a fraction of the cold plan of the same world (100-150 iterations).
    cold = planner.plan(seed_scenario.with_starts(starts))
    assert cold.success, cold.message
    assert replan.iterations < cold.iterations / 2
    with pytest.raises(ValueError, match="elapsed"):
        remaining_plan(result, result.final_time + 1.0, seed_scenario.vehicle)
    assert math.isfinite(replan.checks.max_plan_deviation)


def test_a_replan_from_inside_an_obstacle_margin_plans_with_what_the_start_keeps(
    planner, seed_scenario: Scenario
) -> None:
    # Disturbed, rover1 has drifted 0.3 m into the 0.5 m margin of obstacle 1 (5, 4, r 2):
    # the scenario refuses such a start, the replan world shrinks the margin to 0.2 m for it.
    obstacle = seed_scenario.obstacles[1]
    start = Pose(obstacle.x - obstacle.radius - 0.2, obstacle.y, math.pi / 2)
    with pytest.raises(ScenarioError) as refused:
        seed_scenario.replace(obstacle_margin=0.5,
                              starts=(start, seed_scenario.starts[1]))
    assert refused.value.obstacle == 1
    drifted = seed_scenario.replace(obstacle_margin=0.0, starts=(start, seed_scenario.starts[1]))
    world = replan_world(drifted, margin=0.5, separation_margin=0.2, obstacle_lead=0.0)
    assert world.obstacle_margin == pytest.approx(0.2 - MARGIN_SPARE)
    assert world.min_separation == pytest.approx(seed_scenario.min_separation + 0.2)
    result = planner.plan(world)
    assert result.success, result.message
    # An obstacle that will cover a start by the time the replan starts is refused, named.
    coming = Circle(start.x - 3.0, start.y, 1.0, vx=1.0)
    with pytest.raises(ScenarioError) as covered:
        replan_world(drifted.replace(obstacles=drifted.obstacles + (coming,)), margin=0.5,
                     separation_margin=0.0, obstacle_lead=3.0)
    assert covered.value.obstacle == len(drifted.obstacles)


def test_a_replan_meets_moving_obstacles_where_they_will_be(seed_scenario: Scenario) -> None:
    mover = Circle(10.0, 20.0, 1.0, vx=0.5, vy=-0.1)
    scenario = seed_scenario.replace(obstacles=seed_scenario.obstacles + (mover,))
    world = replan_world(scenario, margin=0.0, separation_margin=0.0, obstacle_lead=4.0)
    assert world.obstacles[-1] == Circle(12.0, 19.6, 1.0, vx=0.5, vy=-0.1)
    assert world.obstacles[:-1] == seed_scenario.obstacles, "standing ones stay"


def test_a_radau_plan_replans_warm_from_its_remaining_part(seed_scenario: Scenario) -> None:
    from collocation_planner.solve.planner import Planner

    scenario = seed_scenario.replace(method="radau", segments=12, degree=3)
    planner = Planner()
    result = planner.plan(scenario)
    assert result.success and result.method == "radau", result.message
    elapsed = 40.0
    rest = remaining_plan(result, elapsed, scenario.vehicle)
    starts = tuple(Pose(float(p.x[0]), float(p.y[0]), float(p.yaw[0])) for p in rest.vehicles)
    replan = planner.plan(scenario.with_starts(starts), warm_start=rest)
    assert replan.success, replan.message
    assert replan.initial_guess == "warm" and replan.method == "radau"
    assert replan.iterations < result.iterations / 2
    # The same shared arrival: what remained of the plan, within what a replan may gain.
    assert replan.final_time == pytest.approx(result.final_time - elapsed, rel=0.01)


def test_the_pace_along_a_plan_is_not_measured_right_after_a_publish() -> None:
    # At 5x a tick 1 s after a publish finds the fleet 5 s along. A tick 0.21 s after the next
    # publish found it 1.5 s along (the vehicles were past their predicted starts): 7x that
    # pace, which predicted the starts so far ahead that the rest of the plan was cut short.
    pace = Pace()
    assert pace.update(5.0, 1.0) == pytest.approx(5.0)
    assert pace.update(1.5, 0.21) == pytest.approx(5.0), "kept, not 7.1"
    assert pace.update(2.4, 0.6) == pytest.approx(4.0), "measured again once long enough"
