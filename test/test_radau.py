"""Radau IIA collocation beside Hermite-Simpson: exact where it must be, converging at its
order, not cutting corners, chosen and refused by name."""

import json
import math

import numpy as np
import pytest
from test_cli import SEED, run_cli, write_scenario

from collocation_planner.problem.collocation_method import CollocationMethod
from collocation_planner.problem.scenario import Circle, Pose, Scenario, ScenarioError
from collocation_planner.simulation.replay import check_paths, simulate_plan
from collocation_planner.solve.planner import Planner
from collocation_planner.transcriptions.layout import ProblemShape, WorldParameters
from collocation_planner.transcriptions.radau.plan import RadauVehiclePlan
from collocation_planner.transcriptions.radau.points import (
    differentiation_matrix,
    radau_points,
    state_points,
)
from collocation_planner.transcriptions.radau.transcription import RadauShape, RadauTranscription

SPEED, WHEELBASE = 0.2, 2.0


def _world(shape: RadauShape, start, obstacles=()) -> WorldParameters:
    return WorldParameters(
        starts=np.array([start]), goal=np.array([0.0, 0.0, 1.0]),
        obstacles=np.asarray(obstacles, dtype=float).reshape(-1, 3),
        obstacle_slots=np.zeros((1, shape.points, shape.obstacles), dtype=int),
        min_separation=0.0, separation_mask=np.zeros(0), speed=SPEED, wheelbase=WHEELBASE,
        weights=np.array([1.0, 0.0, 0.0, 0.0]),
        penalty_obstacle_radius=np.full(len(obstacles), 0.9),
    )


def _arc(t, start, steering):
    """The exact motion under constant ``steering`` from ``start`` at times ``t``."""
    x0, y0, yaw0 = start
    rate = SPEED / WHEELBASE * math.sin(steering)
    ground = SPEED * math.cos(steering)
    yaw = yaw0 + rate * t
    return (x0 + ground / rate * (np.sin(yaw) - math.sin(yaw0)),
            y0 - ground / rate * (np.cos(yaw) - math.cos(yaw0)), yaw)


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5])
def test_radau_points_and_differentiation_are_exact_on_polynomials(degree):
    points = radau_points(degree)
    assert points[-1] == 1.0 and np.all(np.diff(points) > 0) and points[0] > 0
    nodes = state_points(degree)
    for power in range(degree + 1):
        slope = power * points ** max(power - 1, 0) if power else np.zeros(degree)
        np.testing.assert_allclose(differentiation_matrix(degree) @ nodes**power, slope,
                                   atol=1e-11)


@pytest.mark.parametrize("degree", [2, 3, 4])
def test_defects_on_an_exact_arc_shrink_at_the_stage_order(degree):
    start, tf, steering = (0.0, 0.0, 0.3), 120.0, 0.6
    worst = []
    for segments in (4, 8):
        shape = RadauShape(1, 0, segments, degree)
        transcription = RadauTranscription(shape)
        t = transcription.node_times(tf)
        x, y, yaw = _arc(t, start, steering)
        z = transcription.initial_point(
            tf, x[None], y[None], yaw[None], np.full((1, t.size), steering), SPEED, WHEELBASE
        )
        g = transcription.constraints(z, transcription.pack(_world(shape, start)))
        worst.append(np.abs(g[transcription.rows["defects"]]).max())
    assert worst[0] > 1e-6  # an arc is not a polynomial: the test can see a defect
    # Stage order d: the defect of a smooth motion is O(h^(d+1)); halving h divides it by
    # about 2^(d+1).
    assert worst[0] / worst[1] > 0.8 * 2 ** (degree + 1)


def test_straight_run_takes_the_analytic_time_with_radau(planner):
    goal = Circle(20.0, 10.0, 2.0)
    scenario = Scenario(vehicle_names=("solo",), goal=goal,
                        starts=(Pose(2.0, 1.0, math.atan2(9.0, 18.0)),))
    result = planner.plan(scenario, method=CollocationMethod("radau", 4, 3))
    assert result.success, result.message
    assert (result.method, result.segments, result.degree, result.nodes) == ("radau", 4, 3, 13)
    assert result.final_time == pytest.approx((math.hypot(18.0, 9.0) - 2.0) / SPEED, rel=1e-6)
    np.testing.assert_allclose(result.vehicles[0].steering, 0.0, atol=1e-6)
    # The method applied to that plan only: the scenario's own (Hermite-Simpson) stays.
    assert planner.method is None and isinstance(planner.shape_for(scenario), ProblemShape)


def test_clearance_rows_see_an_obstacle_between_the_radau_points():
    # A straight run whose state points straddle a small obstacle: rows at the points alone
    # are all satisfied, ours (polynomial points between them, per-point chord margin) not.
    shape = RadauShape(vehicles=1, obstacles=1, segments=2, degree=2)
    transcription = RadauTranscription(shape)
    tf = 60.0
    t = transcription.node_times(tf)  # x = 0, 2, 6, 8, 12 m
    x, y = SPEED * t, np.zeros(t.size)
    obstacle = (4.0, 0.0, 1.5)  # between the points at 2 m and 6 m
    at_points = np.hypot(x[1:] - obstacle[0], y[1:] - obstacle[1]) - obstacle[2]
    assert at_points.min() > 0
    z = transcription.initial_point(tf, x[None], y[None], np.zeros((1, t.size)),
                                    np.zeros((1, t.size)), SPEED, WHEELBASE)
    g = transcription.constraints(z, transcription.pack(_world(shape, (0, 0, 0), [obstacle])))
    assert g[transcription.rows["obstacles"]].size == shape.points
    assert g[transcription.rows["obstacles"]].min() < 0


def test_radau_plans_stay_clear_between_points_in_simulation(planner):
    obstacle = Circle(11.0, 5.5, 2.0)
    goal = Circle(20.0, 10.0, 2.0)
    scenario = Scenario(vehicle_names=("solo",), goal=goal, obstacles=(obstacle,),
                        starts=(Pose(2.0, 1.0, math.atan2(9.0, 18.0)),))
    result = planner.plan(scenario, method=CollocationMethod("radau", 3, 3))
    assert result.success, result.message
    assert isinstance(result.vehicles[0], RadauVehiclePlan)
    dense = check_paths(scenario, simulate_plan(scenario, result.vehicles, 200),
                        result.vehicles)
    assert dense.min_obstacle_clearance >= -1e-3 and dense.goal_reached


def test_the_replay_integrates_the_radau_steering_interpolant():
    # The exact arc under constant steering at the Radau points: the replay of the steering
    # polynomial (constant) follows it to the integrator's tolerance.
    start, steering = (1.0, -2.0, 0.4), 0.5
    t = RadauShape(1, 0, 5, 4).node_fractions * 80.0
    x, y, yaw = _arc(t, start, steering)
    plan = RadauVehiclePlan("solo", t, x, y, yaw, np.full(t.size, steering), degree=4)
    scenario = Scenario(vehicle_names=("solo",), goal=Circle(x[-1], y[-1], 1.0),
                        starts=(Pose(*start),))
    (path,) = simulate_plan(scenario, (plan,))
    ex, ey, _ = _arc(path.t, start, steering)
    assert np.hypot(path.x - ex, path.y - ey).max() < 1e-7
    np.testing.assert_allclose(plan.steering_at(path.t), steering, atol=1e-12)


def test_both_methods_reach_the_same_seed_optimum_and_radau_warm_starts(planner, seed_scenario):
    hermite = planner.plan(seed_scenario)
    radau = Planner(method=CollocationMethod("radau", 16, 3))
    cold = radau.plan(seed_scenario)
    assert hermite.success and cold.success, cold.message
    assert cold.final_time == pytest.approx(hermite.final_time, rel=1e-3)
    built = radau.cached_shapes
    moved = seed_scenario.with_starts([Pose(p.x + 0.5, p.y, p.yaw) for p in seed_scenario.starts])
    warm = radau.plan(moved, warm_start=cold)
    assert warm.success and warm.initial_guess == "warm" and radau.cached_shapes == built
    # A Hermite-Simpson result never warm-starts a Radau plan (and the other way round).
    assert radau.plan(moved, warm_start=hermite).initial_guess != "warm"


@pytest.mark.parametrize(
    ("values", "field", "shown"),
    [({"name": "rk4"}, "collocation.method", "rk4"),
     ({"name": "radau", "segments": 0}, "collocation.segments", "0"),
     ({"name": "radau", "degree": 10}, "collocation.degree", "10"),
     ({"name": "radau", "degree": 2.5}, "collocation.degree", "2.5"),
     ({"name": "radau", "segments": 128, "degree": 9}, "collocation.segments", "128")],
)
def test_bad_methods_and_sizes_are_refused_naming_field_and_value(values, field, shown):
    with pytest.raises(ScenarioError) as error:
        CollocationMethod(**values)
    assert error.value.field == field and shown in str(error.value)


def test_cli_method_radau_writes_a_result_saying_radau(tmp_path):
    out = tmp_path / "result.json"
    done = run_cli("solve", str(SEED), "--output", str(out), "--method", "radau",
                   "--segments", "12", "--degree", "3")
    assert done.returncode == 0, done.stdout + done.stderr
    document = json.loads(out.read_text())
    assert (document["method"], document["segments"], document["degree"]) == ("radau", 12, 3)
    assert document["nodes"] == 37 == len(document["vehicles"][0]["t"])


def test_cli_refuses_a_bad_method_from_the_flag_or_the_file(tmp_path):
    out = tmp_path / "result.json"
    done = run_cli("solve", str(SEED), "--output", str(out), "--method", "gauss")
    assert done.returncode == 2 and "--method" in done.stderr and "gauss" in done.stderr
    bad = write_scenario(tmp_path, collocation={"nodes": 65, "method": "radau", "degree": 0})
    done = run_cli("solve", str(bad), "--output", str(out))
    assert done.returncode == 2 and "collocation.degree" in done.stderr
    assert "Traceback" not in done.stderr and not out.exists()


def test_the_steering_limit_binds_between_the_radau_points():
    # Steering that zigzags within the limit at the Radau points swings past it between them
    # (the replay follows the polynomial): the "steering" rows see that.
    shape = RadauShape(vehicles=1, obstacles=0, segments=2, degree=3)
    transcription = RadauTranscription(shape)
    t = transcription.node_times(30.0)
    zigzag = np.where(np.arange(t.size) % 2 == 0, 1.5, -1.5)
    z = transcription.initial_point(30.0, np.zeros((1, t.size)), np.zeros((1, t.size)),
                                    np.zeros((1, t.size)), zigzag[None], SPEED, WHEELBASE)
    lbx, ubx = transcription.bounds(math.pi / 2)
    assert np.all((z >= lbx) & (z <= ubx))
    p = transcription.pack(_world(shape, (0.0, 0.0, 0.0)))
    kinds = {kind for _, kind, _, _ in transcription.violations(z, p, 30.0)}
    assert "steering" in kinds
    swing = np.abs(RadauVehiclePlan("solo", t, t, t, t, zigzag, 3).steering_at(t[0] + 0.1))
    assert swing.max() > math.pi / 2
