"""The steering stream carries each method's own interpolant: Hermite-Simpson's linear
control, Radau's steering polynomials (quintic between points); the planner's replay and the
simulator's world integrate the same stream (issue #13)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from collocation_planner.problem.scenario import Circle, Pose, Scenario, VehicleParams
from collocation_planner.runtime.world import SteeringCommand, World
from collocation_planner.simulation.replay import integrate_pieces, simulate_plan
from collocation_planner.transcriptions.radau.plan import RadauSteering, RadauVehiclePlan
from collocation_planner.transcriptions.radau.transcription import RadauShape
from collocation_planner.transcriptions.steering_stream import JUMP_WIDTH
from collocation_planner.transcriptions.trajectory import VehiclePlan

VEHICLE = VehicleParams(speed=0.5, wheelbase=2.0)
START = Pose(1.0, -2.0, 0.3)


def _radau_plan(segments: int, degree: int, final_time: float = 60.0,
                seed: int = 0) -> RadauVehiclePlan:
    """Steering values that jump between segments (states are not used by a replay)."""
    t = RadauShape(1, 0, segments, degree).node_fractions * final_time
    steering = np.random.default_rng(seed).uniform(-0.4, 0.4, t.size)
    return RadauVehiclePlan("solo", t, t, t, t, steering, degree=degree)


def _away_from_joins(plan: RadauVehiclePlan, times: np.ndarray) -> np.ndarray:
    joins = plan.t[:: plan.degree][1:-1]
    return np.min(np.abs(times[:, None] - joins[None, :]), axis=1) > JUMP_WIDTH / 2


@pytest.mark.parametrize("degree", [1, 2, 3, 4, 5, 6])
def test_a_radau_stream_is_the_steering_polynomial_between_its_points(degree):
    plan = _radau_plan(5, degree)
    stream = plan.steering_stream()
    assert stream.quintic and np.all(np.diff(stream.times) >= JUMP_WIDTH * (1 - 1e-9))
    times = np.linspace(0.0, plan.final_time, 20001)
    away = _away_from_joins(plan, times)
    np.testing.assert_allclose(stream.at(times)[away], plan.steering_at(times)[away],
                               atol=1e-11)
    # Linear interpolation of the same values (what the simulator did with them) is not it.
    linear = np.interp(times, plan.t, plan.steering)
    if degree > 1:
        assert np.abs(linear - plan.steering_at(times))[away].max() > 1e-2


@pytest.mark.parametrize("degree", [7, 9])
def test_above_degree_six_the_halved_quintics_stay_close(degree):
    plan = _radau_plan(3, degree)
    times = np.linspace(0.0, plan.final_time, 20001)
    away = _away_from_joins(plan, times)
    gap = np.abs(plan.steering_stream().at(times) - plan.steering_at(times))[away].max()
    assert gap < 1e-4


def test_a_hermite_simpson_stream_is_linear_with_its_rates_for_information():
    t = np.linspace(0.0, 30.0, 7)
    steering = np.array([0.0, 0.3, -0.2, 0.1, 0.4, 0.0, -0.3])
    stream = VehiclePlan("solo", t, t, t, t, steering).steering_stream()
    assert not stream.quintic and stream.rates is not None
    times = np.linspace(0.0, 30.0, 301)
    np.testing.assert_allclose(stream.at(times), np.interp(times, t, steering), atol=1e-15)


def test_the_simulator_world_drives_the_radau_plan_as_the_planners_replay():
    plan = _radau_plan(6, 3, final_time=80.0)
    scenario = Scenario(vehicle_names=("solo",), starts=(START,), goal=Circle(0.0, 0.0, 1.0),
                        vehicle=VEHICLE)
    stream = plan.steering_stream()
    world = World(scenario)
    world.start("solo", SteeringCommand(0, stream.times, stream.positions, stream.rates,
                                        stream.accelerations), wall=0.0)
    ended = []
    for _ in range(20):  # uneven slices that cut the pieces anywhere
        ended += world.advance(4.3)
    assert ended == ["solo"]
    t, x, y, _ = world.tracks["solo"].finished.arrays()
    # The planner's replay (simulate_plan) of the same plan, sampled where the world was.
    (planned,) = simulate_plan(scenario, (plan,))
    ex, ey, _ = (q[0] for q in integrate_pieces(
        [START], RadauSteering(3).pieces(plan.t, plan.steering[None]), VEHICLE, t))
    assert np.hypot(x - ex, y - ey).max() < 1e-7
    assert math.hypot(x[-1] - planned.x[-1], y[-1] - planned.y[-1]) < 1e-7
    # The same points replayed linearly, as before, end somewhere else.
    world.start("solo", SteeringCommand(0, stream.times, stream.positions), wall=10.0)
    world.advance(100.0)
    _, lx, ly, _ = world.tracks["solo"].finished.arrays()
    assert math.hypot(lx[-1] - x[-1], ly[-1] - y[-1]) > 1e-2


def test_a_stream_piece_cut_anywhere_is_the_same_function():
    plan = _radau_plan(4, 4)
    stream = plan.steering_stream()
    cut = stream.pieces(10.0, 33.3)
    assert cut[0][0] == 10.0 and cut[-1][1] == 33.3
    for a, b, f in cut:
        middle = 0.5 * (a + b)
        reference = stream.at(np.array([middle]))[0]
        assert f(middle) == pytest.approx(reference, abs=1e-12)
    assert sum(b - a for a, b, _ in cut) == pytest.approx(23.3, abs=1e-12)
