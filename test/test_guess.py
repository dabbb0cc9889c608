"""Initial guesses: the shortest route avoids the obstacles and reaches the goal; the guesses
have the shapes, start yaw, steering limits and final time the optimiser relies on."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from collocation_planner.guesses.initial import (
    InitialGuess,
    NoRouteError,
    route_guess,
    shortest_route,
    straight_guess,
)
from collocation_planner.problem.scenario import (
    Circle,
    Pose,
    Scenario,
    VehicleParams,
    load_scenario,
)
from collocation_planner.problem.tuning import Tuning

SEED = Path(__file__).resolve().parents[1] / "config" / "seed_scenario.yaml"


@pytest.fixture(scope="module")
def seed() -> Scenario:
    return load_scenario(SEED)


def _length(route: np.ndarray) -> float:
    return float(np.hypot(*np.diff(route, axis=0).T).sum())


def _dense(route: np.ndarray, step: float = 0.02) -> np.ndarray:
    """Points along the polyline no more than ``step`` [m] apart, corners included."""
    points = [route[:1]]
    for a, b in itertools.pairwise(route):
        count = max(2, math.ceil(np.hypot(*(b - a)) / step) + 1)
        points.append(a + np.linspace(0.0, 1.0, count)[1:, None] * (b - a))
    return np.concatenate(points)


def _min_clearance(points: np.ndarray, obstacles: tuple[Circle, ...]) -> float:
    """Smallest distance [m] from the points to any obstacle's boundary (negative: inside)."""
    return min(
        float(np.min(np.hypot(points[:, 0] - o.x, points[:, 1] - o.y))) - o.radius
        for o in obstacles
    )


def _tangent_arc_tangent(distance_a: float, distance_b: float, radius: float) -> float:
    """Length [m] of the shortest path between two points on opposite sides of a disc, both on
    a line through its centre, at ``distance_a`` and ``distance_b`` from the centre."""
    tangents = math.sqrt(distance_a**2 - radius**2) + math.sqrt(distance_b**2 - radius**2)
    arc = math.pi - math.acos(radius / distance_a) - math.acos(radius / distance_b)
    return tangents + radius * arc


def _ring(count: int, ring_radius: float, radius: float, skip: int | None = None) -> tuple:
    return tuple(
        Circle(
            ring_radius * math.cos(2 * math.pi * k / count),
            ring_radius * math.sin(2 * math.pi * k / count),
            radius,
        )
        for k in range(count)
        if k != skip
    )


def _one_vehicle(start: Pose, goal: Circle, obstacles: tuple = (), **kw) -> Scenario:
    return Scenario(
        vehicle_names=("rover1",), starts=(start,), goal=goal, obstacles=obstacles, **kw
    )


# ---------------------------------------------------------------------------------------------
# shortest_route
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("vehicle", [0, 1])
def test_seed_route_clears_inflated_obstacles_and_reaches_goal(seed: Scenario, vehicle: int):
    start = seed.starts[vehicle]
    clearance = seed.obstacle_margin + Tuning().route_clearance
    route = shortest_route((start.x, start.y), seed.goal, seed.obstacles, clearance)
    assert route.ndim == 2 and route.shape[1] == 2
    np.testing.assert_allclose(route[0], [start.x, start.y])
    end_distance = math.hypot(route[-1, 0] - seed.goal.x, route[-1, 1] - seed.goal.y)
    assert end_distance < seed.goal.radius
    assert _min_clearance(_dense(route), seed.obstacles) >= clearance - 1e-6
    # It is a real detour, not the straight line through the obstacle field.
    straight = math.hypot(seed.goal.x - start.x, seed.goal.y - start.y)
    assert straight - seed.goal.radius < _length(route) < 1.3 * straight


def test_route_without_obstacles_is_the_straight_line_cut_at_the_goal():
    goal = Circle(10.0, 5.0, 2.0)
    route = shortest_route((1.0, -1.0), goal, (), 0.6)
    straight = math.hypot(9.0, 6.0)
    assert _length(route) == pytest.approx(straight - 0.8 * goal.radius, abs=1e-9)
    assert len(route) == 2
    assert math.hypot(route[-1, 0] - goal.x, route[-1, 1] - goal.y) == pytest.approx(1.6)


def test_route_goes_around_an_obstacle_on_the_straight_line():
    goal = Circle(20.0, 0.0, 1.5)
    obstacle = Circle(10.0, 0.0, 2.0)
    clearance = 0.5
    route = shortest_route((0.0, 0.0), goal, (obstacle,), clearance)
    inflated = obstacle.radius + clearance
    # The exact detour around the inflated disc to the goal centre, minus the cut at 0.8 r.
    detour = _tangent_arc_tangent(10.0, 10.0, inflated) - 0.8 * goal.radius
    assert _length(route) > 20.0 - 0.8 * goal.radius
    assert detour - 1e-9 <= _length(route) <= 1.03 * detour
    assert _min_clearance(_dense(route), (obstacle,)) >= clearance - 1e-6


def test_route_goes_around_overlapping_obstacles_not_between_them():
    # Two overlapping discs form one wall across the straight line.
    obstacles = (Circle(10.0, 1.5, 2.0), Circle(10.0, -1.5, 2.0))
    goal = Circle(20.0, 0.0, 2.0)
    route = shortest_route((0.0, 0.0), goal, obstacles, 0.5)
    assert _min_clearance(_dense(route), obstacles) >= 0.5 - 1e-6
    assert np.max(np.abs(route[:, 1])) > 1.5 + 2.0 + 0.5 - 1e-6


def test_route_reaches_the_free_part_of_a_goal_whose_centre_is_covered():
    goal = Circle(20.0, 0.0, 2.5)
    obstacle = Circle(21.0, 0.5, 1.5)  # covers the goal centre, not the whole goal
    route = shortest_route((0.0, 0.0), goal, (obstacle,), 0.3)
    end = route[-1]
    assert math.hypot(end[0] - goal.x, end[1] - goal.y) < goal.radius
    assert _min_clearance(_dense(route), (obstacle,)) >= 0.3 - 1e-6


def test_route_from_inside_the_goal_is_the_start():
    route = shortest_route((1.0, 1.0), Circle(0.0, 0.0, 2.0), (Circle(5.0, 0.0, 1.0),), 0.6)
    np.testing.assert_array_equal(route, [[1.0, 1.0]])


def test_route_from_a_start_within_the_clearance_leaves_without_going_deeper():
    obstacle = Circle(0.0, 1.0, 0.8)  # the start is 0.2 m from its edge, clearance is 0.6 m
    route = shortest_route((0.0, 0.0), Circle(0.0, -10.0, 1.0), (obstacle,), 0.6)
    assert _min_clearance(_dense(route), (obstacle,)) >= 0.2 - 1e-6
    assert route[-1, 1] < -9.0


def test_enclosed_goal_raises_no_route_error():
    ring = _ring(12, 4.0, 1.2)
    with pytest.raises(NoRouteError):
        shortest_route((15.0, 0.0), Circle(0.0, 0.0, 1.0), ring, 0.1)


def test_goal_behind_a_gap_in_the_ring_is_reached_through_the_gap():
    ring = _ring(12, 4.0, 1.2, skip=0)
    route = shortest_route((15.0, 0.0), Circle(0.0, 0.0, 1.0), ring, 0.1)
    assert _min_clearance(_dense(route), ring) >= 0.1 - 1e-6
    assert _length(route) < 15.0  # straight in through the gap, not around the ring


def _field(count: int, seed: int, half: float, keep_off: tuple[tuple[float, float, float], ...]):
    """``count`` random discs in [-half, half]^2, none within (x, y, gap) of the given points."""
    rng = np.random.default_rng(seed)
    obstacles: list[Circle] = []
    while len(obstacles) < count:
        x, y = rng.uniform(-half, half, 2)
        radius = float(rng.uniform(0.3, 1.5))
        if all(math.hypot(x - px, y - py) >= radius + gap for px, py, gap in keep_off):
            obstacles.append(Circle(float(x), float(y), radius))
    return tuple(obstacles)


def test_grid_route_through_a_field_of_150_obstacles_clears_every_inflated_obstacle():
    start, goal, clearance = (-25.0, -25.0), Circle(25.0, 25.0, 2.0), 0.6
    field = _field(150, 7, 30.0, ((*start, 2.0), (goal.x, goal.y, goal.radius + 2.0)))
    route = shortest_route(start, goal, field, clearance)
    np.testing.assert_array_equal(route[0], start)
    assert math.hypot(route[-1, 0] - goal.x, route[-1, 1] - goal.y) < goal.radius
    assert _min_clearance(_dense(route), field) >= clearance - 1e-6
    assert len(route) < 40, "string pulling leaves a short polyline, not the grid's cells"
    assert _length(route) < 1.3 * math.hypot(50.0, 50.0)


@pytest.mark.parametrize("seed", range(4))
def test_grid_route_is_about_as_short_as_the_visibility_graph_route(seed: int):
    start, goal, clearance = (-12.0, 0.5), Circle(12.0, -0.5, 1.5), 0.5
    blocker = Circle(0.0, 0.2 * seed - 0.3, 1.5)  # on the straight line: a real detour
    field = (blocker, *_field(5, seed, 7.0, ((*start, 2.0), (goal.x, goal.y, goal.radius + 2.0),
                                              (blocker.x, blocker.y, blocker.radius + 0.5))))
    exact = shortest_route(start, goal, field, clearance)
    grid = shortest_route(start, goal, field, clearance, _grid_above=0)
    assert _min_clearance(_dense(grid), field) >= clearance - 1e-6
    assert math.hypot(grid[-1, 0] - goal.x, grid[-1, 1] - goal.y) < goal.radius
    assert _length(exact) > math.hypot(24.0, 1.0) - 0.8 * goal.radius + 0.05
    assert _length(grid) == pytest.approx(_length(exact), rel=0.05)


def test_grid_route_from_a_start_within_the_clearance_leaves_without_going_deeper():
    obstacle = Circle(0.0, 1.0, 0.8)  # the start is 0.2 m from its edge, clearance is 0.6 m
    route = shortest_route((0.0, 0.0), Circle(0.0, -10.0, 1.0), (obstacle,), 0.6, _grid_above=0)
    assert _min_clearance(_dense(route), (obstacle,)) >= 0.2 - 1e-6
    assert route[-1, 1] < -9.0


def test_grid_route_to_an_enclosed_goal_among_many_obstacles_raises_no_route_error():
    ring = _ring(40, 6.0, 0.6)
    field = _field(60, 3, 30.0, ((15.0, 15.0, 2.0), (0.0, 0.0, 9.0)))
    with pytest.raises(NoRouteError) as raised:
        shortest_route((15.0, 15.0), Circle(0.0, 0.0, 1.0), ring + field, 0.1)
    assert raised.value.vehicle is None
    # The same world with one gap in the ring is reached through it.
    open_ring = _ring(40, 6.0, 0.6, skip=5)
    route = shortest_route((15.0, 15.0), Circle(0.0, 0.0, 1.0), open_ring + field, 0.1)
    assert _min_clearance(_dense(route), open_ring + field) >= 0.1 - 1e-6


# ---------------------------------------------------------------------------------------------
# route_guess
# ---------------------------------------------------------------------------------------------


def _check_shapes_and_limits(guess: InitialGuess, scenario: Scenario, nodes: int) -> None:
    shape = (scenario.vehicle_count, nodes)
    for array in (guess.x, guess.y, guess.yaw, guess.steering):
        assert array.shape == shape
        assert np.all(np.isfinite(array))
    assert math.isfinite(guess.final_time) and guess.final_time > 0.0
    np.testing.assert_array_equal(guess.yaw[:, 0], [p.yaw for p in scenario.starts])
    assert np.all(np.abs(guess.steering) <= scenario.vehicle.max_steering + 1e-12)


def test_route_guess_on_seed(seed: Scenario):
    guess = route_guess(seed)
    assert guess.label == "route"
    _check_shapes_and_limits(guess, seed, seed.nodes)
    for v, start in enumerate(seed.starts):
        nodes = np.stack([guess.x[v], guess.y[v]], axis=1)
        np.testing.assert_allclose(nodes[0], [start.x, start.y])
        assert math.hypot(*(nodes[-1] - [seed.goal.x, seed.goal.y])) < seed.goal.radius
        assert _min_clearance(nodes, seed.obstacles) >= seed.obstacle_margin + 0.5
        # Continuous heading: no jumps at the corners or at the start.
        assert np.max(np.abs(np.diff(guess.yaw[v]))) < 0.3
    assert not np.allclose(guess.x[0], guess.x[1]) or not np.allclose(guess.y[0], guess.y[1])


def test_route_guess_final_time_covers_the_longest_route(seed: Scenario):
    guess = route_guess(seed)
    lengths = [
        _length(np.stack([guess.x[v], guess.y[v]], axis=1)) for v in range(seed.vehicle_count)
    ]
    longest = max(lengths) / seed.vehicle.speed
    assert 1.02 * longest < guess.final_time <= 1.1 * longest


def test_route_guess_steering_follows_the_yaw_rate(seed: Scenario):
    guess = route_guess(seed, nodes=41)
    _check_shapes_and_limits(guess, seed, 41)
    rate = np.gradient(guess.yaw, guess.final_time / 40, axis=1)
    wanted = seed.vehicle.wheelbase * rate / seed.vehicle.speed
    unclipped = np.abs(wanted) < math.sin(seed.vehicle.max_steering)
    np.testing.assert_allclose(np.sin(guess.steering)[unclipped], wanted[unclipped], atol=1e-9)


def test_route_guess_is_deterministic(seed: Scenario):
    a, b = route_guess(seed), route_guess(seed)
    for name in ("x", "y", "yaw", "steering"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.final_time == b.final_time


def test_route_guess_spreads_the_turn_from_a_start_facing_away():
    scenario = _one_vehicle(
        Pose(0.0, 0.0, math.pi + 0.1 + 4.0 * math.pi),
        Circle(20.0, 0.0, 2.0),
        vehicle=VehicleParams(max_steering=0.6),
    )
    guess = route_guess(scenario)
    _check_shapes_and_limits(guess, scenario, scenario.nodes)
    assert guess.yaw[0, 0] == scenario.starts[0].yaw
    assert np.max(np.abs(np.diff(guess.yaw[0]))) < math.pi / 8
    # It ends heading at the goal (0 mod 2 pi), having turned the short way round.
    assert guess.yaw[0, -1] == pytest.approx(4.0 * math.pi + 2.0 * math.pi, abs=1e-6)


def test_route_guess_squeezes_through_a_gap_narrower_than_the_clearance():
    # The only way in is a 1.0 m gap: closed at the default clearance, open at less.
    ring = _ring(12, 4.0, 1.5, skip=0)
    scenario = _one_vehicle(Pose(15.0, 0.0, math.pi), Circle(0.0, 0.0, 1.0), ring)
    guess = route_guess(scenario)
    _check_shapes_and_limits(guess, scenario, scenario.nodes)
    nodes = np.stack([guess.x[0], guess.y[0]], axis=1)
    assert _min_clearance(nodes, ring) > 0.0
    assert math.hypot(*nodes[-1]) < 1.0


def test_route_guess_reaches_a_sliver_of_free_goal_at_its_edge():
    # Only a crescent under 0.1 m deep at the far edge of the goal is outside the obstacle.
    goal = Circle(20.0, 0.0, 2.5)
    obstacle = Circle(19.5, 0.0, 2.9)
    scenario = _one_vehicle(Pose(0.0, 0.0, 0.0), goal, (obstacle,))
    guess = route_guess(scenario)
    _check_shapes_and_limits(guess, scenario, scenario.nodes)
    nodes = np.stack([guess.x[0], guess.y[0]], axis=1)
    assert _min_clearance(nodes, (obstacle,)) > 0.0
    assert math.hypot(nodes[-1, 0] - goal.x, nodes[-1, 1] - goal.y) < goal.radius


def test_route_guess_names_the_vehicle_whose_goal_is_enclosed():
    scenario = Scenario(
        vehicle_names=("rover1", "rover2"),
        starts=(Pose(15.0, 0.0, 0.0), Pose(15.0, 5.0, 0.0)),
        goal=Circle(0.0, 0.0, 1.2),  # big enough for two vehicles 2.25 m apart (packing)
        obstacles=_ring(12, 4.0, 1.2),
    )
    with pytest.raises(NoRouteError, match="rover1: no collision-free route") as error:
        route_guess(scenario)
    assert error.value.vehicle == "rover1"


def test_route_guess_for_a_vehicle_starting_in_the_goal_stays_put(seed: Scenario):
    starts = (seed.starts[0], Pose(seed.goal.x + 1.0, seed.goal.y, 0.3))
    scenario = seed.with_starts(starts)
    guess = route_guess(scenario)
    _check_shapes_and_limits(guess, scenario, scenario.nodes)
    np.testing.assert_allclose(guess.x[1], seed.goal.x + 1.0)
    np.testing.assert_allclose(guess.yaw[1], 0.3)
    # The other vehicle still sets the final time.
    assert guess.final_time > 100.0


def test_route_guess_when_every_vehicle_starts_in_the_goal():
    scenario = _one_vehicle(Pose(0.0, 0.0, 1.0), Circle(0.0, 0.0, 2.0))
    guess = route_guess(scenario, nodes=5)
    _check_shapes_and_limits(guess, scenario, 5)


# ---------------------------------------------------------------------------------------------
# straight_guess
# ---------------------------------------------------------------------------------------------


def test_straight_guess_on_seed(seed: Scenario):
    guess = straight_guess(seed, nodes=30)
    assert guess.label == "straight"
    _check_shapes_and_limits(guess, seed, 30)
    distances = [math.hypot(seed.goal.x - p.x, seed.goal.y - p.y) for p in seed.starts]
    assert guess.final_time == pytest.approx(max(distances) / seed.vehicle.speed, rel=1e-12)
    np.testing.assert_array_equal(guess.steering, 0.0)
    for v, start in enumerate(seed.starts):
        np.testing.assert_allclose([guess.x[v, 0], guess.y[v, 0]], [start.x, start.y])
        np.testing.assert_allclose([guess.x[v, -1], guess.y[v, -1]], [seed.goal.x, seed.goal.y])
        bearing = math.atan2(seed.goal.y - start.y, seed.goal.x - start.x)
        np.testing.assert_allclose(guess.yaw[v, 1:], bearing)


def test_straight_guess_bearing_is_unwrapped_near_the_start_yaw():
    start_yaw = 6.0 * math.pi - 0.2
    scenario = _one_vehicle(Pose(0.0, 0.0, start_yaw), Circle(-10.0, 0.0, 1.0))
    guess = straight_guess(scenario)
    assert guess.yaw[0, 0] == start_yaw
    assert abs(guess.yaw[0, 1] - start_yaw) <= math.pi
    assert math.cos(guess.yaw[0, 1]) == pytest.approx(-1.0)
    assert guess.final_time == pytest.approx(10.0 / scenario.vehicle.speed)
