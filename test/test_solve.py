"""Planning against known optima and against re-simulation."""

import dataclasses
import math
import pickle
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from collocation_planner.problem.scenario import Circle, Pose, Scenario, SolverSettings
from collocation_planner.problem.tuning import Tuning
from collocation_planner.simulation.replay import check_paths, simulate_plan
from collocation_planner.simulation.result import STAGES, PlanResult
from collocation_planner.solve.planner import Planner
from collocation_planner.solve.session import FEASIBLE_POINT_KEPT
from collocation_planner.transcriptions.hermite_simpson.transcription import (
    ProblemShape,
    Transcription,
    WorldParameters,
    problem_shape,
)


def _far_plan(
    seed_scenario: Scenario, goal: tuple[float, float], max_iterations: int | None,
    progress: list | None = None, tuning: Tuning | None = None, **solver,
) -> tuple[Scenario, PlanResult]:
    """The seed field planned to ``goal`` [m] (``solver`` settings changed, with ``tuning``;
    every progress report appended to ``progress``), asserted to succeed (within
    ``max_iterations``, if given: a limit far above what rounding moves) with a replay that
    holds."""
    scenario = seed_scenario.replace(goal=Circle(*goal, seed_scenario.goal.radius))
    if solver:
        scenario = scenario.replace(solver=dataclasses.replace(scenario.solver, **solver))
    result = Planner(tuning=tuning).plan(
        scenario, progress=None if progress is None else progress.append)
    assert result.success, result.message
    assert max_iterations is None or result.iterations < max_iterations
    _assert_replay_holds(scenario, result)
    return scenario, result


def _progress_to(seed_scenario: Scenario, goal: tuple[float, float], tuning: Tuning
                 ) -> tuple[PlanResult, list]:
    """The seed field planned to ``goal`` [m] with ``tuning``, and every progress report."""
    seen: list = []
    scenario = seed_scenario.replace(goal=Circle(*goal, seed_scenario.goal.radius))
    return Planner(tuning=tuning).plan(scenario, progress=seen.append), seen


def _fine_solves(seen: list) -> list[list]:
    """The iteration reports of each fine solve among the progress reports ``seen``."""
    solves: list[list] = []
    for p in seen:
        if p.is_iteration and p.stage == "fine_solve":
            if p.iteration == 0:
                solves.append([])
            solves[-1].append(p)
    return solves


def _assert_replay_holds(scenario: Scenario, result: PlanResult) -> None:
    """The re-simulated plan reaches the goal, clear of the obstacles and of each other
    (to 1 mm: the collocation error of a verified plan)."""
    checks = check_paths(scenario, simulate_plan(scenario, result.vehicles), result.vehicles)
    assert checks.goal_reached
    assert checks.min_obstacle_clearance >= -1e-3
    assert checks.min_separation >= scenario.min_separation - 1e-3


def _straight_scenario(**changes) -> Scenario:
    goal = Circle(20.0, 10.0, 2.0)
    yaw = math.atan2(goal.y - 1.0, goal.x - 2.0)
    base = dict(
        vehicle_names=("solo",),
        starts=(Pose(2.0, 1.0, yaw),),
        goal=goal,
        nodes=15,
    )
    base.update(changes)
    return Scenario(**base)


def test_straight_run_takes_the_analytic_time(planner):
    scenario = _straight_scenario()
    result = planner.plan(scenario)
    assert result.success, result.message
    distance = math.hypot(20.0 - 2.0, 10.0 - 1.0) - 2.0
    assert result.final_time == pytest.approx(distance / 0.2, rel=1e-6)
    np.testing.assert_allclose(result.vehicles[0].steering, 0.0, atol=1e-6)


def test_two_vehicles_share_one_final_time(planner, seed_scenario):
    result = planner.plan(seed_scenario.replace(nodes=33))
    assert result.success, result.message
    assert [v.name for v in result.vehicles] == ["rover1", "rover2"]
    assert result.vehicles[0].t[-1] == result.vehicles[1].t[-1] == result.final_time


def test_seed_scenario_holds_in_simulation(planner, seed_scenario):
    result = planner.plan(seed_scenario)
    assert result.success, result.message
    assert result.nodes == 65
    checks = check_paths(
        seed_scenario, simulate_plan(seed_scenario, result.vehicles, 50), result.vehicles
    )
    assert checks.goal_reached
    assert checks.min_separation >= seed_scenario.min_separation - 1e-3
    assert checks.min_obstacle_clearance >= -1e-3
    assert checks.max_plan_deviation <= 0.05
    # Steering within its limit, start poses kept.
    for vehicle, start in zip(result.vehicles, seed_scenario.starts):
        assert np.abs(vehicle.steering).max() <= seed_scenario.vehicle.max_steering + 1e-9
        assert (vehicle.x[0], vehicle.y[0], vehicle.yaw[0]) == (start.x, start.y, start.yaw)


def test_near_goal_vehicle_waits_for_its_partner(planner, near_goal_scenario):
    result = planner.plan(near_goal_scenario)
    assert result.success, result.message
    near, far = result.vehicles
    direct = math.hypot(30.0 - 25.0, 15.0 - 15.0) - near_goal_scenario.goal.radius
    # Both arrive at tf, which the far vehicle needs; the near one spends the difference.
    assert result.final_time > 10 * direct / near_goal_scenario.vehicle.speed
    path = np.hypot(np.diff(near.x), np.diff(near.y)).sum()
    idle = result.final_time * near_goal_scenario.vehicle.speed - path
    assert idle > 0.5 * result.final_time * near_goal_scenario.vehicle.speed or path > 5 * direct
    assert result.checks.goal_reached


def test_constraints_see_an_obstacle_between_nodes_that_node_only_constraints_miss():
    # A straight run whose nodes straddle a small obstacle: the paper's node-only rows are all
    # satisfied, ours (cubic points inside every interval, chord margin) are not.
    nodes, tf = 5, 40.0
    shape = ProblemShape(vehicles=1, obstacles=1, nodes=nodes)
    transcription = Transcription(shape)
    t = np.linspace(0.0, tf, nodes)
    x, y = 0.2 * t, np.zeros(nodes)  # nodes at x = 0, 2, 4, 6, 8
    obstacle = (3.0, 0.0, 0.9)
    node_only = (x[1:] - obstacle[0]) ** 2 + (y[1:] - obstacle[1]) ** 2 - obstacle[2] ** 2
    assert node_only.min() > 0
    world = WorldParameters(
        starts=np.array([[0.0, 0.0, 0.0]]), goal=np.array([8.0, 0.0, 1.0]),
        obstacles=np.array([obstacle]),
        obstacle_slots=np.zeros((1, shape.points, 1), dtype=int),
        min_separation=0.0, separation_mask=np.zeros(0),
        speed=0.2, wheelbase=2.0, weights=np.array([1.0, 0.0, 0.0, 0.0]),
        penalty_obstacle_radius=np.array([0.9]),
    )
    z = transcription.initial_point(
        tf, x[None], y[None], np.zeros((1, nodes)), np.zeros((1, nodes)), 0.2, 2.0
    )
    g = transcription.constraints(z, transcription.pack(world))
    obstacle_rows = g[transcription.rows["obstacles"]]
    assert obstacle_rows.size == shape.points
    assert obstacle_rows.min() < 0


def test_planned_paths_stay_clear_between_nodes_in_simulation():
    obstacle = Circle(11.0, 5.5, 2.0)
    scenario = _straight_scenario(obstacles=(obstacle,), nodes=9)
    result = Planner().plan(scenario)
    assert result.success, result.message
    dense = check_paths(
        scenario, simulate_plan(scenario, result.vehicles, 200), result.vehicles
    )
    assert dense.min_obstacle_clearance >= -1e-3
    assert dense.goal_reached


def test_unreachable_goal_is_a_failed_result_not_an_exception(planner):
    goal = Circle(20.0, 10.0, 1.0)
    ring = tuple(
        Circle(goal.x + 4.0 * math.cos(a), goal.y + 4.0 * math.sin(a), 1.5)
        for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)
    )
    result = planner.plan(_straight_scenario(goal=goal, obstacles=ring))
    assert not result.success
    assert result.status == "no_route"
    assert "solo" in result.message


def test_cancel_stops_a_running_solve_within_a_second(seed_scenario):
    cancel = threading.Event()
    cancelled_at = []

    def cancel_midway(progress):
        # Another thread would set it; setting it from inside the solve is the hardest case.
        if progress.iteration == 3 and not cancel.is_set():
            cancel.set()
            cancelled_at.append(time.perf_counter())

    result = Planner().plan(seed_scenario, cancel=cancel, progress=cancel_midway)
    stopped_after = time.perf_counter() - cancelled_at[0]
    assert result.status == "cancelled" and not result.success
    assert "cancelled" in result.message
    assert stopped_after < 1.0


def test_time_limit_ends_a_long_solve(seed_scenario):
    # A tenth of what the same cold plan takes here, so that the limit ends it on a fast
    # machine as on a slow one (a fixed 0.2 s stopped nothing once the seed planned in less).
    started = time.perf_counter()
    assert Planner().plan(seed_scenario).success
    limit = 0.1 * (time.perf_counter() - started)
    limited = seed_scenario.replace(solver=SolverSettings(max_solve_time=limit))
    result = Planner().plan(limited)
    assert result.status == "timeout" and not result.success
    assert "max_solve_time" in result.message


def test_progress_reports_every_iteration(planner):
    seen = []
    result = planner.plan(_straight_scenario(), progress=seen.append)
    assert result.success
    iterations = [p for p in seen if p.is_iteration]
    assert len(iterations) >= result.iterations
    assert all(math.isfinite(p.objective) for p in iterations)
    assert iterations[-1].infeasibility < 1e-6


def test_a_seed_plan_reports_its_stages_in_order(planner, seed_scenario):
    seen = []
    first = planner.plan(seed_scenario, progress=seen.append)
    assert first.success, first.message
    assert all(p.stage in STAGES for p in seen)
    # Every stage, in the order a cold plan runs them (each stage change kept once).
    changes = [p.stage for i, p in enumerate(seen) if i == 0 or seen[i - 1].stage != p.stage]
    assert changes[0] == "route_search"
    remaining = iter(changes)
    assert all(stage in remaining for stage in STAGES), changes
    assert all(p.candidate.endswith("(coarse)") for p in seen if p.stage == "coarse_screening")
    # A stage start is iteration 0 with no objective; each simulation check begins one.
    route = seen[0]
    assert route.iteration == 0 and math.isnan(route.objective) and not route.is_iteration
    # A warm replan is a fine solve, then its verification.
    again = []
    planner.plan(seed_scenario, warm_start=first, progress=again.append)
    assert [p.stage for p in again if not p.is_iteration] == ["verification"]
    assert again[0].stage == "fine_solve" and again[-1].stage == "verification"


def test_warm_replan_reuses_the_built_nlp(planner, seed_scenario):
    scenario = seed_scenario.replace(nodes=33)
    first = planner.plan(scenario)
    moved = scenario.with_starts(
        Pose(p.x + 0.5 * math.cos(p.yaw), p.y + 0.5 * math.sin(p.yaw), p.yaw)
        for p in scenario.starts
    )
    again = planner.plan(moved, warm_start=first)
    assert again.success, again.message
    assert again.build_time_s == 0.0
    assert again.final_time < first.final_time  # half a metre closer


def test_a_warm_start_whose_multipliers_fit_other_rows_starts_from_its_solution(
    planner, seed_scenario
):
    # Multipliers of another NLP of the same variables (a fleet's other watched pairs) were
    # handed to Ipopt as they were: "lam_g0 has mismatching shape", an internal error.
    import dataclasses

    scenario = seed_scenario.replace(nodes=33)
    first = planner.plan(scenario)
    lam_x, lam_g = first.multipliers
    other = dataclasses.replace(first, multipliers=(lam_x, lam_g[:-1]))
    again = planner.plan(scenario, warm_start=other)
    assert again.success, again.message
    assert again.initial_guess == "warm"


def test_iteration_limit_from_the_scenario_is_honoured(seed_scenario):
    limited = seed_scenario.replace(
        nodes=33, solver=SolverSettings(max_iterations=3, initial_guess="straight")
    )
    result = Planner().plan(limited)
    assert not result.success
    assert result.status == "Maximum_Iterations_Exceeded"
    # The coarse screen and the fine solve each stop at the scenario's cap (+1 for the
    # iteration Ipopt counts at the start of each).
    cap = limited.solver.max_iterations
    assert result.iterations <= (cap + 1) * 2


def test_planner_keeps_a_bounded_number_of_built_nlps(planner):
    scenario = _straight_scenario()
    for nodes in range(5, 15):
        planner.transcription(planner.shape_for(scenario.replace(nodes=nodes)))
    assert planner.cached_shapes <= 6
    # The most recent shape is still cached: no rebuild.
    assert planner.transcription(planner.shape_for(scenario.replace(nodes=14)))[1] == 0.0


def test_best_mode_is_no_worse_than_either_guess_alone(planner, seed_scenario):
    scenario = seed_scenario.replace(nodes=33)
    results = {
        mode: planner.plan(scenario.replace(solver=SolverSettings(initial_guess=mode)))
        for mode in ("route", "straight", "best")
    }
    assert all(r.success for r in results.values()), {m: r.message for m, r in results.items()}
    best = results["best"].final_time
    assert best <= min(results["route"].final_time, results["straight"].final_time) + 1e-3
    # The straight line settles in the worse homotopy on the seed (the 156.9 s).
    assert results["straight"].final_time > results["route"].final_time + 5.0


def test_stacked_simulation_matches_the_node_to_node_integration(seed_scenario):
    # simulate_plan integrates all intervals as one system; integrate_fleet goes node to
    # node. Random steering, constant on one interval (the closed-form heading's 0/0 case).
    from collocation_planner.simulation.replay import integrate_fleet
    from collocation_planner.transcriptions.trajectory import VehiclePlan

    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 60.0, 13)
    steering = rng.uniform(-1.5, 1.5, (2, t.size))
    steering[0, 4] = steering[0, 5]
    plans = [
        VehiclePlan(name, t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t), u)
        for name, u in zip(seed_scenario.vehicle_names, steering)
    ]
    paths = simulate_plan(seed_scenario, plans, 7)
    x, y, yaw = integrate_fleet(
        seed_scenario.starts, t, steering, seed_scenario.vehicle, paths[0].t
    )
    for v, path in enumerate(paths):
        assert np.hypot(path.x - x[v], path.y - y[v]).max() < 1e-8
        assert np.abs(path.yaw - yaw[v]).max() < 1e-8


def test_warm_replan_starts_from_the_margins_its_predecessor_needed(seed_scenario):
    # At N = 37 the seed's simulated end misses the goal circle by ~1e-5 m, so the cold plan
    # shrinks the goal and solves again; the warm replan starts with that margin: one solve.
    scenario = seed_scenario.replace(nodes=37)
    planner = Planner()
    cold_solves, warm_solves = [], []

    def solves(into):
        return lambda p: into.append(p) if p.is_iteration and p.iteration == 0 else None

    first = planner.plan(scenario, progress=solves(cold_solves))
    assert first.success, first.message
    assert any(first.margins) and len(cold_solves) >= 2  # a screen and a fine solve
    moved = scenario.with_starts(
        Pose(p.x + 0.5 * math.cos(p.yaw), p.y + 0.5 * math.sin(p.yaw), p.yaw)
        for p in scenario.starts
    )
    again = planner.plan(moved, warm_start=first, progress=solves(warm_solves))
    assert again.success, again.message
    assert len(warm_solves) == 1
    # The same through a copy, as a PlanResult that crossed a process boundary arrives.
    copied_solves = []
    copied = planner.plan(
        moved, warm_start=pickle.loads(pickle.dumps(again)), progress=solves(copied_solves)
    )
    assert copied.success, copied.message
    assert len(copied_solves) == 1


def test_best_mode_with_a_capped_screen_is_no_worse_than_either_guess_alone():
    # On the four-vehicle scenario the straight line starts inside obstacles and is still far
    # from feasible when the route guess has converged; the screen stops it there. The
    # result must still be no worse than either guess solved alone. 'best' screens route and
    # straight where no prioritised guess stands in for them: a far goal's, or with the
    # prioritised guess moved out of reach as here.
    from pathlib import Path

    from collocation_planner.problem.scenario import load_scenario

    config = Path(__file__).resolve().parents[1] / "config" / "four_vehicle_scenario.yaml"
    scenario = load_scenario(config).replace(nodes=33)
    planner = Planner(tuning=dataclasses.replace(Tuning(), fleet_vehicles=5))
    results = {}
    straight_iterations = {}
    for mode in ("best", "route", "straight"):
        seen = []
        results[mode] = planner.plan(
            scenario.replace(solver=SolverSettings(initial_guess=mode)), progress=seen.append
        )
        straight_iterations[mode] = sum(1 for p in seen if p.candidate == "straight (coarse)")
    assert all(r.success for r in results.values()), {m: r.message for m, r in results.items()}
    assert results["best"].final_time <= min(
        results["route"].final_time, results["straight"].final_time
    ) + 1e-3
    assert 0 < straight_iterations["best"] < straight_iterations["straight"]


def test_coarse_multipliers_carried_to_the_same_mesh_are_unchanged(seed_scenario):
    # The coarse-to-fine multiplier transfer is an interpolation in time; onto the same mesh
    # (and the same obstacle slots) it must give back the multipliers it was given.
    from collocation_planner.solve.active_set import initial_world
    from collocation_planner.solve.refinement import refine_multipliers, retimed_multipliers

    scenario = seed_scenario.replace(nodes=17)
    planner = Planner()
    result = planner.plan(scenario)
    assert result.success, result.message
    transcription, _ = planner.transcription(planner.shape_for(scenario))
    world = initial_world(scenario, transcription, result.decision)
    lam_x, lam_g = refine_multipliers(
        scenario, transcription, result.decision, transcription, result.multipliers,
        world.obstacle_slots,
    )
    # A plan re-timed over its whole window is the plan: the same multipliers again, up to
    # the far, inactive obstacles, which may fill the slots of a point in another order or
    # give their slot to another such obstacle: the obstacle rows are compared sorted over the
    # slots of each point, to within their own size (the barrier's last, 1e-9 to 4e-8 here).
    again = retimed_multipliers(scenario, transcription, result.decision, result)
    shape = transcription.shape
    rows = transcription.rows["obstacles"]

    def by_point(lam_g: np.ndarray) -> np.ndarray:
        return np.sort(lam_g[rows].reshape(shape.vehicles, shape.obstacles, -1), axis=1)

    others = np.ones(lam_g.size, dtype=bool)
    others[rows] = False
    np.testing.assert_allclose(again[1][others], result.multipliers[1][others], atol=1e-9)
    np.testing.assert_allclose(by_point(again[1]), by_point(result.multipliers[1]), atol=1e-8)
    np.testing.assert_allclose(lam_g, result.multipliers[1], atol=1e-12)
    steering = transcription.layout.steering
    np.testing.assert_allclose(lam_x[steering], result.multipliers[0][steering], atol=1e-12)


def test_a_warm_start_that_stays_infeasible_falls_back_to_a_cold_plan():
    # A "previous plan" on the straight lines through six obstacles: the warm solve is still
    # far from feasible after warm_cap iterations, so the planner plans from scratch.
    from pathlib import Path

    from collocation_planner.guesses.initial import straight_guess
    from collocation_planner.problem.scenario import load_scenario
    from collocation_planner.solve.refinement import guess_point

    config = Path(__file__).resolve().parents[1] / "config" / "four_vehicle_scenario.yaml"
    scenario = load_scenario(config).replace(nodes=33)
    planner = Planner()
    cold = planner.plan(scenario)
    assert cold.success, cold.message
    transcription, _ = planner.transcription(planner.shape_for(scenario))
    bad = dataclasses.replace(
        cold,
        decision=guess_point(scenario, transcription, straight_guess(scenario)),
        multipliers=None,
    )
    seen = []
    result = planner.plan(scenario, warm_start=bad, progress=seen.append)
    assert result.success, result.message
    assert result.initial_guess != "warm"
    warm_iterations = [p.iteration for p in seen if p.candidate == "warm"]
    assert max(warm_iterations) == Tuning().warm_cap
    assert result.final_time == pytest.approx(cold.final_time, abs=1e-3)


# ---------------------------------------------------------------------------------------------
# Far goals (issue #8 item 1): a graded mesh, the same guarantees
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("goal", "obstacles"),
    [
        ((250.0, 15.0), "seed"), ((0.0, 300.0), "seed"), ((1000.0, 15.0), "seed"),
        ((-300.0, 0.0), "open"), ((-1000.0, 0.0), "far"),
    ],
)
def test_a_goal_250_m_to_1_km_away_plans_and_verifies(
    goal: tuple[float, float], obstacles: str, seed_scenario: Scenario
) -> None:
    from collocation_planner.bench.far import FAR_OBSTACLE
    from collocation_planner.transcriptions.mesh import mesh_fractions

    seed = seed_scenario
    scenario = seed.replace(
        goal=Circle(goal[0], goal[1], seed.goal.radius),
        obstacles={"seed": seed.obstacles, "open": (), "far": (FAR_OBSTACLE,)}[obstacles],
    )
    mesh = mesh_fractions(scenario, scenario.nodes)
    assert mesh and len(mesh) == scenario.nodes  # graded: dense at the start, sparse after
    assert mesh[1] - mesh[0] < 0.5 / (scenario.nodes - 1)
    result = Planner().plan(scenario)
    assert result.success, result.message
    distance = math.hypot(goal[0], goal[1])
    assert result.final_time > (distance - 10.0) / scenario.vehicle.speed
    # The planner's own verification, and once more here from the published trajectory.
    _assert_replay_holds(scenario, result)
    times = result.vehicles[0].t / result.final_time
    assert np.allclose(times, mesh)


def test_near_scenarios_keep_the_even_mesh(seed_scenario: Scenario) -> None:
    from collocation_planner.transcriptions.mesh import mesh_fractions

    seed = seed_scenario
    for nodes in (17, 21, 65, 129):
        assert mesh_fractions(seed, nodes) == ()


@pytest.mark.parametrize("nodes", [17, 65])
def test_no_interval_of_a_far_goals_mesh_is_longer_than_its_stretch_bound(
    nodes: int, seed_scenario: Scenario
) -> None:
    # Before the bound was enforced one interval of the coarse mesh to (0, 300) held 32 % of
    # tf (about 100 m): Ipopt wandered there for hundreds of iterations.
    from collocation_planner.transcriptions.mesh import mesh_fractions

    for goal in ((0.0, 300.0), (1000.0, 15.0)):
        scenario = seed_scenario.replace(goal=Circle(*goal, seed_scenario.goal.radius))
        mesh = np.array(mesh_fractions(scenario, nodes))
        assert len(mesh) == nodes and mesh[0] == 0.0 and mesh[-1] == 1.0
        assert np.diff(mesh).max() <= Tuning().max_stretch / (nodes - 1) + 1e-6
        assert np.diff(mesh)[0] < 0.5 / (nodes - 1)  # still dense at the start turn


def test_the_rescreen_mesh_of_a_far_goal_keeps_its_tighter_bound(
    seed_scenario: Scenario,
) -> None:
    # The planner's last fallback for a far goal screens again on a coarse mesh whose
    # intervals are at most rescreen_stretch even ones: there the coarse optimum to (700, 700)
    # stopped weaving across 180 m intervals and the plan verified.
    from collocation_planner.transcriptions.mesh import mesh_fractions

    rescreen = Tuning().rescreen_stretch
    scenario = seed_scenario.replace(goal=Circle(700.0, 700.0, seed_scenario.goal.radius))
    mesh = np.array(mesh_fractions(scenario, 17, rescreen))
    assert len(mesh) == 17 and mesh[0] == 0.0 and mesh[-1] == 1.0
    assert np.diff(mesh).max() <= rescreen / 16 + 1e-6
    assert np.diff(mesh)[0] < 0.5 / 16  # still dense at the start turn
    assert tuple(mesh) != mesh_fractions(scenario, 17)  # a different shape, a new screen


@pytest.mark.parametrize("stop", [{"first_screen_cap": 3}, {"screen_stall": 1}],
                         ids=["at_its_cap", "on_a_stall"])
def test_a_first_screen_stopped_far_from_feasible_plans_from_the_raw_guess(
    seed_scenario: Scenario, stop: dict,
) -> None:
    # A first screen that never converges (training fleet 38's ran 2003 coarse iterations)
    # is stopped while far from feasible, at first_screen_cap or once its violation stops
    # halving for screen_stall iterations; the guess then starts the fine solve raw, which
    # no stall stops, and the plan is verified as any other.
    from collocation_planner.solve.session import Headway

    tuning = dataclasses.replace(Tuning(), **stop)
    near = tuning.near_feasible
    seen: list = []
    result = Planner(tuning=tuning).plan(seed_scenario, progress=seen.append)
    assert result.success, result.message
    coarse = [p for p in seen if p.stage == "coarse_screening" and p.is_iteration]
    assert coarse and coarse[-1].infeasibility > near
    # Stopped at the first iterate its rule names, not later (and not earlier).
    if "first_screen_cap" in stop:
        assert coarse[-1].iteration == tuning.first_screen_cap
        assert all(p.infeasibility <= near for p in coarse if p.iteration > 3)
    else:
        headway, stalls = Headway(), []
        for p in coarse:
            headway.update(p.iteration, p.infeasibility)
            stalls.append(p.infeasibility > near
                          and headway.stalled(p.iteration, tuning.screen_stall, near))
        assert stalls.index(True) == len(coarse) - 1
    assert any(p.stage == "fine_solve" and p.is_iteration for p in seen)

    # The fine solve starts where it does without a screen (a coarse mesh no coarser than
    # the fine one is skipped): at the raw guess's point.
    unscreened: list = []
    Planner(tuning=dataclasses.replace(Tuning(), coarse_nodes=seed_scenario.nodes)).plan(
        seed_scenario, progress=unscreened.append)

    def first_fine(progress: list) -> tuple:
        start = next(p for p in progress if p.stage == "fine_solve" and p.is_iteration)
        return start.candidate, start.iteration, (start.objective, start.infeasibility)

    label, iteration, values = first_fine(seen)
    assert (label, iteration) == first_fine(unscreened)[:2]
    assert values == pytest.approx(first_fine(unscreened)[2], rel=1e-9)


def test_a_far_goals_first_guess_is_screened_whatever_its_cap(
    seed_scenario: Scenario,
) -> None:
    # On a graded mesh a guess waits unscreened only once another converged; a first
    # screen's cap of 0 stops it at once but does not skip it.
    result, seen = _progress_to(seed_scenario, (900.0, -400.0),
                                dataclasses.replace(Tuning(), first_screen_cap=0))
    assert result.success, result.message
    assert any(p.stage == "coarse_screening" and p.is_iteration for p in seen)


def test_a_solves_headway_stalls_only_while_far_from_feasible() -> None:
    # The stall rule by itself: a violation that keeps halving, or that stays low, is never
    # stalled; one that hovers far from feasible is, after exactly the window; every new
    # solve (iteration 0) starts afresh.
    from collocation_planner.solve.session import Headway

    near = Tuning().near_feasible

    def stalled_at(violations: list[float], window: int) -> int | None:
        headway = Headway()
        for iteration, violation in enumerate(violations):
            headway.update(iteration, violation)
            if headway.stalled(iteration, window, near):
                return iteration
        return None

    halving = [3.0 * 0.45 ** k for k in range(40)]
    assert stalled_at(halving, 2) is None
    hovering = [3.0, 1.0, 0.45] + [0.3 + 0.2 * (k % 2) for k in range(50)]
    assert stalled_at(hovering, 10) == 2 + 10  # 0.45 was the last halving (below 1.0 / 2)
    assert stalled_at([3.0, 1e-3] + [5e-3] * 50, 10) is None  # near feasible: runs on
    headway = Headway()
    for iteration, violation in enumerate(hovering):
        headway.update(iteration, violation)
    headway.update(0, 0.5)
    assert not headway.stalled(10, 11, near)
    assert headway.stalled(11, 11, near)


def test_the_screening_cap_rule_by_stage_and_mesh() -> None:
    # A first screen gets first_screen_cap whatever its value and mesh; only a later guess
    # on a graded mesh with a fallback to resume it can wait unscreened (None).
    from collocation_planner.solve.screening import _screen_cap

    tuning = dataclasses.replace(Tuning(), first_screen_cap=0)
    for graded in (False, True):
        assert _screen_cap(tuning, None, graded, resumable=True) == 0
    assert _screen_cap(tuning, 10, True, resumable=True) is None  # graded_screen_cap 0
    assert _screen_cap(tuning, 10, True, resumable=False) == tuning.screen_min_cap
    assert _screen_cap(tuning, 10, False, resumable=True) == tuning.screen_min_cap
    assert _screen_cap(tuning, 100, False, resumable=True) == int(
        tuning.screen_cap_factor * 100)
    later = dataclasses.replace(tuning, graded_screen_cap=25)
    assert _screen_cap(later, 10, True, resumable=True) == 25
    # After a screen that loops inside a coarse interval the next guess does not wait.
    assert _screen_cap(tuning, 10, True, resumable=True, looped=True) == tuning.screen_min_cap
    assert _screen_cap(tuning, 10, False, resumable=True, looped=True) == tuning.screen_min_cap


def test_a_screen_loops_when_a_vehicle_turns_more_than_the_loop_turn_between_two_nodes(
) -> None:
    from collocation_planner.solve.screening import loops
    from collocation_planner.transcriptions.trajectory import VehiclePlan

    tuning = Tuning()
    t = np.linspace(0.0, 30.0, 4)

    def screen(*yaws: list[float]):
        plans = tuple(VehiclePlan(f"v{k}", t, t, t, np.array(yaw), np.zeros(4))
                      for k, yaw in enumerate(yaws))
        return dataclasses.replace(_solution("Solve_Succeeded"), vehicles=plans)

    turn = tuning.loop_turn
    assert not loops(screen([0.0, 0.5, 1.0, 1.2]), tuning)
    # Headings are continuous: a full turn over three intervals is no loop, the same turn
    # between two nodes is, in either direction and in any vehicle of the fleet.
    assert not loops(screen([0.0, 0.9 * turn, 1.8 * turn, 2.0 * math.pi]), tuning)
    assert loops(screen([0.0, 0.1, 0.1 - 1.05 * turn, 0.0]), tuning)
    assert loops(screen([0.0, 0.1, 0.2, 0.3], [1.0, 1.0 + 1.05 * turn, 1.0, 1.0]), tuning)
    assert not loops(screen([0.0, 0.1, 0.2, 0.3]),
                     dataclasses.replace(tuning, loop_turn=math.inf))


def test_a_far_goals_second_guess_is_screened_for_the_minimum_cap_only(
    seed_scenario: Scenario,
) -> None:
    # On a graded mesh the route's coarse solve is long (to (0, 300) 99 iterations before
    # its rows were scaled; to (900, -400) 55 with the chord floor); the straight guess used
    # to get as many and never converged in them. Where it is screened after a converged
    # guess (the detour's and the rescreen's screens, or a graded_screen_cap) it runs past
    # the cap only while nearly feasible, and the plan is verified. The guesses end on the
    # goal centre, as when the cap was made: to the rovers' goal slots the route's coarse
    # solve is shorter than it.
    tuning = dataclasses.replace(Tuning(), slot_guess_vehicles=99,
                                 graded_screen_cap=Tuning().screen_min_cap)

    scenario = seed_scenario.replace(goal=Circle(900.0, -400.0, seed_scenario.goal.radius))
    seen: list = []
    result = Planner(tuning=tuning).plan(scenario, progress=seen.append)
    assert result.success, result.message
    route = [p for p in seen if p.candidate == "route (coarse)" and p.is_iteration]
    straight = [p for p in seen if p.candidate == "straight (coarse)" and p.is_iteration]
    assert max(p.iteration for p in route) > tuning.screen_min_cap  # room for the cap
    assert straight and max(p.iteration for p in straight) < max(p.iteration for p in route)
    late = [p for p in straight[:-1] if p.iteration >= tuning.screen_min_cap]
    assert all(p.infeasibility <= tuning.near_feasible for p in late)


@pytest.mark.parametrize("nudge", [0.0, 1e-9, 1e-6])
def test_a_far_goals_later_guesses_wait_unscreened_and_resume_from_their_guess_point(
    nudge: float, seed_scenario: Scenario,
) -> None:
    # Far 1-199 (training): where both converged, the straight guess's coarse optimum was
    # the route's in 130 of 138 screens, and screening it took 27 % of the iterations. On a
    # graded mesh a guess after one that converged is not screened: it waits at its guess
    # point for the fallback that resumes stopped guesses, which solves it from there.
    from collocation_planner.solve.planner import row_scaled
    from collocation_planner.solve.refinement import guess_point
    from collocation_planner.solve.screening import candidates, guesses, resumed
    from collocation_planner.solve.session import Session

    planner = Planner()
    tuning = planner.tuning
    starts = tuple(dataclasses.replace(p, x=p.x + nudge, y=p.y - nudge)
                   for p in seed_scenario.starts)
    scenario = seed_scenario.replace(goal=Circle(900.0, -400.0, seed_scenario.goal.radius),
                                     starts=starts)
    coarse_scenario = scenario.replace(nodes=tuning.coarse_nodes)
    coarse = planner.screening_nlp(coarse_scenario)
    fine = planner.transcription(planner.shape_for(scenario), scenario.solver.tolerance,
                                 row_scaled(scenario, tuning))[0]
    assert fine.shape.mesh  # graded
    order = guesses(coarse_scenario, tuning.coarse_nodes, coarse.shape.mesh, tuning,
                    far_goal=True)
    assert [g.label for g in order] == ["route", "straight"]
    session = Session(started=time.perf_counter(), deadline=math.inf, max_iterations=3000,
                      cancel=None, progress=None, tuning=tuning)
    stopped: list = []
    found = candidates(session, scenario, fine, planner.screening_nlp, stopped)
    assert len(found) == 1  # the first guess to converge, alone
    first = [g.label for g in order].index(found[0][0])
    # The last Ipopt solve was that guess's: none of the later ones was screened.
    assert session.candidate == f"{found[0][0]} (coarse)"
    waiting = [entry for entry in stopped if entry[3] is None]
    assert waiting, "a later guess waits"
    assert [label for label, *_ in waiting] == [g.label for g in order[first + 1:]]
    for (_, z, _, _), guess in zip(waiting, order[first + 1:], strict=True):
        np.testing.assert_array_equal(z, guess_point(coarse_scenario, coarse, guess))
    before = session.iterations
    more = resumed(session, scenario, fine, planner.screening_nlp, waiting)
    assert [label for label, _, _ in more] == [label for label, *_ in waiting]
    assert session.iterations > before  # solved only now, from its guess point


@pytest.mark.parametrize("goal", [None, (900.0, -400.0)], ids=["even_mesh", "far_goal"])
def test_a_plan_that_starts_again_reuses_its_screens(
    goal: tuple[float, float] | None, seed_scenario: Scenario,
) -> None:
    # A plan that starts again (other watched pairs, then every pair: training fleets 15,
    # 62, 66 screened the same guesses two or three times) gets the screens it made: the
    # same fine starts and stopped guesses, no Ipopt iteration. A new plan screens afresh;
    # a screen cut short by a timeout is not kept.
    from collocation_planner.solve.planner import row_scaled
    from collocation_planner.solve.screening import candidates
    from collocation_planner.solve.session import Session

    planner = Planner()
    tuning = planner.tuning
    scenario = (seed_scenario if goal is None else seed_scenario.replace(
        goal=Circle(*goal, seed_scenario.goal.radius)))
    fine = planner.transcription(planner.shape_for(scenario), scenario.solver.tolerance,
                                 row_scaled(scenario, tuning))[0]

    def screen(session: Session) -> tuple[list, list]:
        stopped: list = []
        planner._session = session  # the iteration hook's (deadline, caps) as in plan()
        try:
            return candidates(session, scenario, fine, planner.screening_nlp, stopped), stopped
        finally:
            planner._session = None

    def new_session(deadline: float = math.inf) -> Session:
        return Session(started=time.perf_counter(), deadline=deadline, max_iterations=3000,
                       cancel=None, progress=None, tuning=tuning)

    session = new_session()
    first, first_stopped = screen(session)
    solved = session.iterations
    assert first and solved > 0
    again, again_stopped = screen(session)
    assert session.iterations == solved
    assert [label for label, _, _ in again] == [label for label, _, _ in first]
    for (_, z_again, _), (_, z_first, _) in zip(again, first, strict=True):
        np.testing.assert_array_equal(z_again, z_first)
    assert [entry[0] for entry in again_stopped] == [entry[0] for entry in first_stopped]
    assert bool(first_stopped) == (goal is not None)  # the far goal's later guess waits

    fresh = new_session()
    screen(fresh)
    assert fresh.iterations > 0
    late = new_session(deadline=time.perf_counter())
    screen(late)
    assert late.stop_reason == "timeout" and not late.screens


def _solution(status: str, verified: bool = False):
    """A stand-in Solution with only what the planner's fallback rules read."""
    from collocation_planner.solve.session import Solution

    return Solution(status=status, decision=np.zeros(1), objective=0.0, vehicles=(),
                    checks=None, world=None, parameters=np.zeros(0), label="route",
                    verified=verified)


def test_capped_guesses_are_resumed_only_when_a_converged_candidate_failed_verification(
) -> None:
    # The fallback exists for a plan whose candidates converged but failed the replay (the
    # seed field to (400, -200): the route's fine plan swaps the rovers' lanes inside a
    # long interval). It must not run when a plan verified, when every candidate was
    # infeasible (the mesh failed, not the guess), or after a timeout or cancel.
    from collocation_planner.solve.planner import resumes_stopped

    stopped = [("straight", _solution("Maximum_Iterations_Exceeded"))]
    failed = _solution("verification_failed")
    assert resumes_stopped(stopped, [failed])
    assert resumes_stopped(stopped, [_solution("Infeasible_Problem_Detected"), failed])
    assert not resumes_stopped([], [failed])  # nothing was capped
    assert not resumes_stopped(stopped, [failed, _solution("Solve_Succeeded", True)])
    assert not resumes_stopped(stopped, [_solution("Infeasible_Problem_Detected")])
    assert not resumes_stopped(stopped, [failed], "timeout")
    assert not resumes_stopped(stopped, [failed], "cancelled")


def test_a_guess_stopped_at_the_screening_cap_resumes_from_its_last_iterate(
    seed_scenario: Scenario,
) -> None:
    # A guess the screening cap stopped is resumed from where it stopped (its iterate and
    # multipliers), not restarted, runs to convergence without the cap and becomes a fine
    # candidate with its multipliers.
    from collocation_planner.guesses.initial import straight_guess
    from collocation_planner.solve.active_set import initial_world
    from collocation_planner.solve.refinement import guess_point
    from collocation_planner.solve.screening import resumed
    from collocation_planner.solve.session import CONVERGED, Session, solve_once

    cap = 10
    reports: list[list[tuple[float, float]]] = []  # per solve: (objective, infeasibility)

    def hook(iteration: int, objective: float, infeasibility: float) -> bool:
        if iteration == 0:
            reports.append([])
        reports[-1].append((objective, infeasibility))
        return cap is not None and iteration >= cap

    tuning = Tuning()
    options = {**tuning.solver_options, "ipopt.tol": seed_scenario.solver.tolerance}
    coarse_scenario = seed_scenario.replace(nodes=tuning.coarse_nodes)
    coarse = Transcription(problem_shape(coarse_scenario), options, on_iteration=hook)
    fine = Transcription(problem_shape(seed_scenario), options)
    session = Session(started=time.perf_counter(), deadline=math.inf, max_iterations=3000,
                      cancel=None, progress=None)
    guess = straight_guess(coarse_scenario, tuning.coarse_nodes)
    z0 = guess_point(coarse_scenario, coarse, guess)
    capped = solve_once(session, coarse_scenario, coarse, "straight (coarse)", z0,
                        initial_world(coarse_scenario, coarse, z0), stage="coarse_screening")
    assert capped.status not in CONVERGED  # the cap stopped it

    cap = None
    more = resumed(session, seed_scenario, fine, lambda _: coarse,
                   [("straight", capped.decision, capped.world, capped.multipliers)])
    assert [label for label, _, _ in more] == ["straight"]  # it converged when resumed
    label, z, multipliers = more[0]
    assert z.size == fine.layout.size and multipliers is not None
    assert multipliers[1].size == fine.constraint_count
    # The resumed solve started at the capped iterate (up to Ipopt's push of the start into
    # the bounds' interior), not at the raw guess: its first cost and violation are those
    # where the capped solve stopped.
    raw, stopped_at, resumed_start = reports[0][0], reports[0][-1], reports[1][0]
    for k in range(2):
        assert abs(resumed_start[k] - stopped_at[k]) < 0.1 * abs(raw[k] - stopped_at[k])


def test_only_the_long_intervals_of_a_far_goals_coarse_mesh_bound_the_turn(
    seed_scenario: Scenario,
) -> None:
    # Across 150 m coarse intervals to (700, 700) the coarse optimum weaved (rover1's yaw
    # swung 95 degrees between two nodes while its positions ran straight), and no fine plan
    # from it verified. The turn rows bound the long intervals only: the start turn, the
    # corners and the goal, and the N = 65 fine mesh, keep their NLP.
    from collocation_planner.transcriptions.layout import problem_shape
    from collocation_planner.transcriptions.mesh import _longest_route, turning_radius

    tuning = Tuning()
    turn = tuning.max_long_interval_turn

    scenario = seed_scenario.replace(goal=Circle(700.0, 700.0, seed_scenario.goal.radius))
    coarse = problem_shape(scenario.replace(nodes=17))
    bounds = np.array(coarse.turn_bounds)
    assert len(bounds) == 16 and not np.isfinite(bounds[0])  # the start turn is free
    route = _longest_route(scenario)  # 992 m
    long = (np.diff(coarse.mesh) * route
            > tuning.long_interval * turning_radius(scenario) + 1.0)
    assert long.sum() >= 5
    assert np.all(bounds[long] == turn)
    assert not np.isfinite(bounds[np.diff(coarse.mesh) * route < 20.0]).any()
    assert problem_shape(scenario).turn_bounds == ()  # N = 65: no interval is that long
    assert problem_shape(seed_scenario).turn_bounds == ()  # the seed keeps its NLP
    built = Transcription(coarse)
    rows = built.rows["turns"]
    assert rows.stop - rows.start == 3 * 2 * int(np.isfinite(bounds).sum())
    assert np.all(built.ubg[rows] == turn)
    assert np.all(built.lbg[rows] == -turn)


@pytest.mark.parametrize("goal", [(700.0, -700.0), (-500.0, -300.0)])
def test_a_far_goal_that_had_no_plan_plans_in_its_first_screen(
    goal: tuple[float, float], seed_scenario: Scenario
) -> None:
    # Before the long intervals' turn bound both ran every fallback and ended with no plan
    # after 6411-6559 iterations (up to 112 s); now 164 and 273, the route's first candidate.
    scenario, result = _far_plan(seed_scenario, goal, 1000)
    assert result.final_time > (math.hypot(*goal) - 10.0) / scenario.vehicle.speed


def test_a_far_goal_whose_coarse_optimum_is_a_detour_plans_near_its_route_time(
    seed_scenario: Scenario,
) -> None:
    # To (800, 200) the unfloored coarse optimum detoured (4645 s against the route's 4120 s:
    # the first long interval's chord margin inflated the field's last obstacles by 14 m).
    # The first screen is chord-floored now and no longer detours there, so the detour test
    # is made to fire (a detour bound below 1): the guesses are screened again on the other
    # coarse mesh, the cheaper screen is kept, and the plan is at the route's time.
    from collocation_planner.transcriptions.mesh import route_time

    seen: list = []
    scenario, result = _far_plan(seed_scenario, (800.0, 200.0), 1000, seen,
                                 dataclasses.replace(Tuning(), detour=0.5),
                                 max_solve_time=10.0)
    assert result.final_time < 1.01 * route_time(scenario)
    first_fine = next(i for i, p in enumerate(seen) if p.stage == "fine_solve")
    route_screens = {i for i, p in enumerate(seen[:first_fine]) if p.is_iteration
                     and p.candidate == "route (coarse)" and p.iteration == 0}
    assert len(route_screens) == 2  # the first screen and the detour's


def test_a_far_goal_stops_a_wandering_fine_solve_for_its_next_fallback(
    seed_scenario: Scenario,
) -> None:
    # To (900, -400), before the far NLP's rows were scaled and its first screen floored, the
    # resumed straight guess's fine solve wandered for the whole 3000-iteration limit; stopped
    # at fine_cap the plan came in 2051 (docs/performance.md, "Far goals"). Whether a solve
    # wanders that long moves with rounding (it did not with one BLAS thread), so the rule is
    # tested by a cap every fine solve of this goal reaches far from feasible (its
    # violation at iteration 2 is 0.11-0.18 on starts nudged 0 to 1e-6 m, with one BLAS
    # thread or numpy's default): each is stopped there, the next fallback gets its turn,
    # and the plan answers with the stop rather than running to the iteration limit.
    tuning = dataclasses.replace(Tuning(), fine_cap=2)
    result, seen = _progress_to(seed_scenario, (900.0, -400.0), tuning)
    solves = _fine_solves(seen)
    assert len(solves) >= 2  # stopped, then a fallback
    for solve in solves:
        assert solve[-1].iteration == tuning.fine_cap
        assert solve[-1].infeasibility > tuning.near_feasible
    assert not result.success and result.status == "Maximum_Iterations_Exceeded"
    # Stopped by the caps, not by the scenario's own iteration limit.
    assert result.iterations < seed_scenario.solver.max_iterations


def test_the_fine_solves_stop_rules_hold_on_an_even_mesh_too(seed_scenario: Scenario) -> None:
    # The cap and the stop after a feasible point were made on far goals' graded meshes and
    # now stop every cold plan's fine solve. The seed's mesh is even; with every violation
    # counted as far from feasible, a cap of two stops each of its fine solves there, and a
    # window of none stops each at its first feasible iterate (or the next, should that one
    # violate nothing at all), which is then its answer.
    assert not Planner().shape_for(seed_scenario).mesh
    goal = (seed_scenario.goal.x, seed_scenario.goal.y)
    capped = dataclasses.replace(Tuning(), fine_cap=2, near_feasible=0.0)
    result, seen = _progress_to(seed_scenario, goal, capped)
    solves = _fine_solves(seen)
    assert solves and all(solve[-1].iteration == capped.fine_cap for solve in solves)
    assert not result.success
    at_once = dataclasses.replace(Tuning(), after_feasible=0, near_feasible=0.0)
    result, seen = _progress_to(seed_scenario, goal, at_once)
    solves = _fine_solves(seen)
    assert solves
    for solve in solves:
        first = next(i for i, p in enumerate(solve) if p.infeasibility <= at_once.feasible)
        assert len(solve) - 1 - first <= 1
    assert result.status == FEASIBLE_POINT_KEPT


def test_a_far_goal_whose_fine_solve_wanders_off_a_feasible_point_answers_with_it(
    seed_scenario: Scenario,
) -> None:
    # To (350, 350) the fine solve from a good coarse optimum is feasible at iteration 26
    # (tf 2491.4 s), then wanders for 1200 iterations to a 0.3 % better tf (1347 in all).
    # Stopped 200 iterations after its first feasible point, it answers with that point and
    # the verification re-solve from it ends at tf 2483.0 s. With the far NLP's rows scaled
    # that fine solve converges in 73, so the scaling is turned off here to keep the rule
    # tested, and so is the chord floor of the first screen (with it the route's coarse
    # optimum is another one); an acceptable stop's multipliers are kept, as when measured
    # (MUMPS's scaling stays off on these 2-rover NLPs: graded_few_vehicles_options).
    from collocation_planner.transcriptions.mesh import route_time

    tuning = dataclasses.replace(Tuning(), graded_options={},
                                 screen_chord_reach=None, acceptable_multipliers=True)
    seen: list = []
    scenario, result = _far_plan(seed_scenario, (350.0, 350.0), 700, seen, tuning)
    assert result.final_time < 1.005 * route_time(scenario)
    # The route's fine solve was stopped by the rule (ran past after_feasible, not to 1242).
    fine = [p.iteration for p in seen
            if p.is_iteration and p.stage == "fine_solve" and p.candidate == "route"]
    assert tuning.after_feasible <= max(fine) < tuning.after_feasible + 100


@pytest.mark.parametrize("goal", [(-300.0, -600.0), (-900.0, -100.0)])
def test_a_far_goals_scaled_rows_keep_its_coarse_solve_short(
    goal: tuple[float, float], seed_scenario: Scenario
) -> None:
    # Both goals planned in 348 and 329 iterations, 315 and 260 of them the route's coarse
    # solve, whose rows ranged from 1 (yaw) to 1200 (obstacle rows in m^2 far from their
    # obstacle) in their largest derivative. With the far NLP's rows scaled to 1 the coarse
    # solve takes about 40 and the plan 101 and 159. The plan's budget (3 x the seed's
    # iterations) is a target of the benchmark (bench --far, bench --corpus far): 159 is too
    # near 178 for a test that must hold on another CPU.
    seen: list = []
    _far_plan(seed_scenario, goal, None, seen)
    coarse = [p.iteration for p in seen
              if p.is_iteration and p.candidate == "route (coarse)"]
    assert max(coarse) < 80


@pytest.mark.parametrize("goal", [(800.0, 200.0), (700.0, -700.0)])
def test_a_far_goal_past_the_obstacle_field_plans_near_its_route_time_in_one_screen(
    goal: tuple[float, float], seed_scenario: Scenario
) -> None:
    # Past the seed field the coarse mesh's first long interval (55 m to (800, 200)) inflated
    # the last obstacles by its chord margin: the route's coarse optimum was a detour (174
    # iterations, then the detour rescreen: 307 in all), and to (700, -700) the fine solve
    # from it found a local optimum 4.5 % slower that failed verification (631 in all). With
    # the chord floor on the first screen both plan from it in about 100, near the route time
    # (the 3 x seed budget is the benchmark's: bench --far).
    from collocation_planner.transcriptions.mesh import route_time

    seen: list = []
    scenario, result = _far_plan(seed_scenario, goal, None, seen)
    assert result.final_time < 1.01 * route_time(scenario)
    coarse = {p.candidate for p in seen if p.is_iteration and p.stage == "coarse_screening"}
    starts = [p for p in seen if p.is_iteration and p.iteration == 0
              and p.stage == "coarse_screening"]
    assert len(starts) == len(coarse)  # one screen: no guess screened again


def test_a_far_goal_answers_with_its_first_verified_plan(seed_scenario: Scenario) -> None:
    # To (900, 300) both guesses' coarse optima are within the screening tolerance: the
    # straight candidate's plan verified in 19 iterations, then the route candidate's fine
    # solve and a verification round stopped at its cap cost 67 more for the same tf
    # (214 in all). Over the 53 far goals measured a later candidate never gave a better tf.
    seen: list = []
    _far_plan(seed_scenario, (900.0, 300.0), None, seen)
    fine = {p.candidate for p in seen if p.is_iteration and p.stage != "coarse_screening"}
    assert len(fine) == 1


def test_a_far_goal_on_an_even_fine_mesh_is_scaled_as_its_coarse_screen(
    seed_scenario: Scenario,
) -> None:
    # At N = 129 the seed field to (0, 300) has even fine intervals (2.4 m) but a graded
    # coarse screen. With the coarse rows scaled and the fine ones not, the first
    # verification round from the fine plan wandered off (docs/performance.md, "Far goals"):
    # the fine NLP is scaled as its coarse screen, whatever its own mesh.
    from collocation_planner.solve.planner import row_scaled
    from collocation_planner.transcriptions.mesh import mesh_fractions
    scenario = seed_scenario.replace(nodes=129,
                                     goal=Circle(0.0, 300.0, seed_scenario.goal.radius))
    assert mesh_fractions(scenario, scenario.nodes) == ()  # the fine mesh is even
    assert mesh_fractions(scenario, Tuning().coarse_nodes) != ()  # a graded coarse screen
    assert row_scaled(scenario)
    assert not row_scaled(seed_scenario) and not row_scaled(seed_scenario.replace(nodes=129))
    # The fine NLP the planner builds for the scenario is the row-scaled one. (Whether its
    # plans then verify is the far-goal benchmark's to measure: this goal's plan moves with a
    # 1e-6 m nudge of the starts.)
    planner = Planner()
    planner.prepare(scenario)
    built, elapsed = planner.transcription(planner.shape_for(scenario),
                                           scenario.solver.tolerance, scaled=True)
    assert elapsed == 0.0  # prepare built this one
    scaling = "ipopt.nlp_scaling_max_gradient"
    assert built.solver_options[scaling] == Tuning().graded_options[scaling]
    near, _ = planner.transcription(planner.shape_for(seed_scenario))
    assert scaling not in near.solver_options
    # Its rows are scaled by Ipopt, so not by MUMPS as well; every other NLP is (unscaled,
    # fleets' and mixed fleets' factorisations delayed pivots until an iteration took 0.3 s).
    mumps = "ipopt.mumps_scaling"
    assert built.solver_options[mumps] == Tuning().graded_few_vehicles_options[mumps] == 0
    assert near.solver_options[mumps] == Tuning().solver_options[mumps] != 0


@pytest.mark.parametrize("vehicles", [1, 3, 4, 5, 8, 16])
def test_a_fleets_far_goal_keeps_mumps_scaling_under_the_row_scaling(vehicles: int) -> None:
    # Fleets (separation rows at the nodes) need MUMPS's scaling on a graded mesh too
    # (training fleet 2, 11 vehicles: 200 iterations in 40 s without it, 234 in 14.7 s with);
    # far goals of fewer vehicles keep it off under the row scaling.
    from collocation_planner.solve.planner import nlp_options

    tuning = Tuning()
    shape = problem_shape(
        Scenario(vehicle_names=tuple(f"v{i}" for i in range(vehicles)),
                 starts=tuple(Pose(0.0, -6.0 * i, 0.0) for i in range(vehicles)),
                 goal=Circle(0.0, 600.0, 30.0)).replace(nodes=tuning.coarse_nodes),
        tuning=tuning)
    scaled, even = nlp_options(shape, tuning, scaled=True), nlp_options(shape, tuning)
    fleet = vehicles >= tuning.separation_node_vehicles
    assert shape.separation_at_nodes == fleet
    assert scaled["ipopt.nlp_scaling_max_gradient"] == 1.0
    assert "ipopt.nlp_scaling_max_gradient" not in even
    assert (scaled["ipopt.mumps_scaling"] != 0) == fleet
    assert even["ipopt.mumps_scaling"] == tuning.solver_options["ipopt.mumps_scaling"] != 0


def test_a_far_goal_that_fails_says_how_long_its_intervals_are(
    seed_scenario: Scenario,
) -> None:
    # A failure on a graded mesh names the mesh as the likely cause, in metres and turning
    # radii, with the node count from which even intervals resolve a turn; a timeout too.
    import dataclasses

    scenario = seed_scenario.replace(goal=Circle(800.0, 200.0, seed_scenario.goal.radius))
    started = time.perf_counter()
    Planner().plan(scenario)
    # A tenth of the whole plan here, so that the limit stops it on any machine.
    limit = 0.1 * (time.perf_counter() - started)
    for solver in (dataclasses.replace(scenario.solver, max_iterations=5),
                   dataclasses.replace(scenario.solver, max_solve_time=limit)):
        result = Planner().plan(scenario.replace(solver=solver))
        assert not result.success
        assert "the goal is far for N = 65" in result.message, result.message
        assert "intervals up to 32 m (16 turning radii" in result.message
        assert "from N = 276 on" in result.message
        assert "not the world infeasible" in result.message


@pytest.mark.parametrize("name", ["near_goal", "four_vehicle"])
def test_a_warm_replan_after_every_start_moved_half_a_metre_finds_the_cold_plans_optimum(
    name: str,
) -> None:
    # With Ipopt's default warm-start pushes these replans drifted off their start for ~200
    # iterations and fell back to cold plans; the warm solver keeps them near it (10
    # iterations for near_goal). Whether the replan stays warm is the benchmark's to measure
    # (bench: warm replan / cold plan): with the starts moved 1e-9 m more, near_goal's cold
    # plan took 127 iterations instead of 298 and its warm replan fell back to a cold one
    # (212), both at the same tf. What holds on any machine is the answer.
    from collocation_planner.bench.speed import moved_starts
    from collocation_planner.problem.scenario import load_scenario

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "config"
                             / f"{name}_scenario.yaml")
    planner = Planner()
    cold = planner.plan(scenario)
    assert cold.success, cold.message
    moved = moved_starts(scenario)
    warm = planner.plan(moved, warm_start=cold)
    assert warm.success, warm.message
    _assert_replay_holds(moved, warm)
    reference = Planner().plan(moved)  # the moved world planned cold, from nothing
    assert reference.success, reference.message
    assert warm.final_time == pytest.approx(reference.final_time, rel=1e-3)


def test_verification_gives_up_on_margins_that_leave_the_fleet_no_room_in_its_goal(
    seed_scenario: Scenario,
) -> None:
    # A far goal's fine plan whose replay ended 30 m from the goal (training world far 128)
    # asked for a goal shrink larger than the goal; its next NLP was infeasible by the
    # packing bound and took hundreds of iterations to say so. The rule on its own:
    from collocation_planner.solve.verification import leaves_no_room

    radius, wider = seed_scenario.goal.radius, 0.1
    needed = (seed_scenario.min_separation + wider) / 2  # two vehicles side by side
    assert not leaves_no_room(seed_scenario, (0.0, 0.0, 0.0))
    assert not leaves_no_room(seed_scenario, (1.0, wider, radius - needed - 0.01))
    assert leaves_no_room(seed_scenario, (0.0, wider, radius - needed + 0.01))
    assert leaves_no_room(seed_scenario, (0.0, 2 * radius, 0.0))  # the separation alone
    lone = seed_scenario.replace(vehicle_names=seed_scenario.vehicle_names[:1],
                                 starts=seed_scenario.starts[:1])
    assert not leaves_no_room(lone, (0.0, 0.0, 2 * radius))  # a 1 mm goal still holds one
    released = seed_scenario.replace(separation_release_radius=1.0)
    assert not leaves_no_room(released, (0.0, 0.0, 2 * radius))  # the pair may share it


def test_a_replay_that_meets_an_obstacle_its_nlp_did_not_watch_asks_for_no_margin(
    seed_scenario,
) -> None:
    """The shortfall rule called directly: after a solve whose obstacle slots changed, an
    obstacle dip is the new slots' to hold off (a 1.47 m dip taken as a margin kept every path
    1.47 m further from every obstacle); the other margins are asked for either way."""
    from collocation_planner.solve.verification import VerifiedChecks, margin_shortfalls

    tuning = Tuning()
    goal = seed_scenario.goal
    checks = VerifiedChecks(
        goal_reached=False, min_obstacle_clearance=-1.47, min_separation=0.0,
        max_plan_deviation=0.0, min_obstacle_clearance_inflated=-1.47,
        final_goal_distance=goal.radius + 0.01,
    )
    kept = margin_shortfalls(seed_scenario, checks, tuning)
    moved = margin_shortfalls(seed_scenario, checks, tuning, slots_changed=True)
    assert kept[0] == pytest.approx(1.47 + tuning.clearance_target)
    assert moved[0] == 0.0
    assert moved[1:] == kept[1:] and all(gap > 0 for gap in kept[1:])


def test_an_arrival_is_the_first_entry_into_the_goal() -> None:
    from collocation_planner.simulation.replay import SimulatedPath, arrival_spread, arrival_time

    goal = Circle(10.0, 0.0, 2.0)
    t = np.linspace(5.0, 15.0, 101)  # 1 m/s along x from x = 0, entering at x = 8 (t = 13)
    x, y = t - 5.0, np.zeros_like(t)
    assert arrival_time(t, x, y, goal) == pytest.approx(8.0)
    assert arrival_time(t, x, y, Circle(10.0, 0.0, 20.0)) == 0.0  # starts inside
    assert math.isnan(arrival_time(t, x, y + 5.0, goal))  # passes by
    early = SimulatedPath("a", t, x + 4.0, y, np.zeros_like(t))  # enters 4 s sooner
    late = SimulatedPath("b", t, x, y, np.zeros_like(t))
    assert arrival_spread((early, late), goal) == pytest.approx(4.0)
    astray = SimulatedPath("c", t, x, y + 5.0, np.zeros_like(t))
    assert math.isnan(arrival_spread((late, astray), goal))
    assert math.isnan(arrival_spread((astray, late), goal))


def test_inside_the_goal_is_one_rule_for_the_checks_the_arrivals_and_the_nodes() -> None:
    """A point on the goal circle's rim plus less than the tolerance counts in, one beyond it
    does not, in :func:`inside_goal` and in three of its callers: the replay's goal check,
    the arrival time and the node's "already there" answer (the simulator world's report,
    the fourth, is not exercised here)."""
    from collocation_planner.problem.scenario import load_scenario
    from collocation_planner.runtime.inputs import vehicles_in_goal
    from collocation_planner.simulation.replay import (
        GOAL_TOLERANCE,
        SimulatedPath,
        arrival_time,
        check_paths,
        inside_goal,
    )

    scenario = load_scenario(Path(__file__).resolve().parent.parent / "config"
                             / "seed_scenario.yaml")
    goal = scenario.goal
    rim, beyond = goal.radius + 0.5 * GOAL_TOLERANCE, goal.radius + 2.0 * GOAL_TOLERANCE
    assert inside_goal(goal.x + rim, goal.y, goal) is True
    assert inside_goal(goal.x, goal.y - beyond, goal) is False
    assert inside_goal(goal.x + np.array([rim, beyond]), np.full(2, goal.y), goal).tolist() == [
        True, False]
    t = np.array([0.0, 1.0])
    for edge, counted in ((rim, True), (beyond, False)):
        x, y = np.array([goal.x + 50.0, goal.x + edge]), np.full(2, goal.y)
        paths = [SimulatedPath(f"v{k}", t, x, y, np.zeros(2))
                 for k in range(scenario.vehicle_count)]
        assert check_paths(scenario, paths).goal_reached is counted
        assert (arrival_time(t, x, y, goal) == 1.0) is counted
        angles = np.linspace(0.0, 2.0 * math.pi, scenario.vehicle_count, endpoint=False)
        there = scenario.with_starts(Pose(goal.x + edge * math.cos(a), goal.y + edge * math.sin(a),
                                          0.0) for a in angles)
        assert vehicles_in_goal(there) is counted


def test_a_verification_margin_is_scaled_by_the_share_its_last_step_gave_back() -> None:
    """The margin rule called directly: a replay whose dip rises by a fixed share of each
    margin step (a fleet's pair passing between its separation rows) is closed in two steps,
    where adding the bare shortfall takes more rounds than verification has."""
    from collocation_planner.solve.verification import margin_response, margin_step

    tuning = Tuning()
    buffer, floor = tuning.margin_buffer, tuning.margin_response_floor
    assert 0.0 < floor < 1.0
    # No step yet, or a shortfall that did not fall (another pair is now the closest): the
    # bare shortfall.
    assert margin_step(0.017, 0.0, 0.0, tuning) == pytest.approx(0.017 + buffer)
    assert margin_response(0.004, 0.003, 0.0035) is None
    assert margin_step(0.004, 0.003, 0.0035, tuning) == pytest.approx(0.004 + buffer)
    # A step that gave back more than itself is not taken to shrink the next one; one that
    # gave back almost nothing is not taken at its word.
    assert margin_step(0.001, 0.010, 0.005, tuning) == pytest.approx(0.001 + buffer)
    assert margin_step(0.0099, 0.010, 0.0105, tuning) == pytest.approx(0.0099 / floor + buffer)

    def rounds(share: float, rule: Tuning) -> int:
        dip_at_zero, margin, last_gap, last_step = -0.017, 0.0, 0.0, 0.0
        for count in range(1, 50):
            gap = -(dip_at_zero + share * margin)
            if gap <= 0.0:
                return count - 1
            step = margin_step(gap, last_gap, last_step, rule)
            last_gap, last_step, margin = gap, step, margin + step
        raise AssertionError("never closed")

    bare = dataclasses.replace(tuning, margin_response_floor=1.0)
    for share in (floor, 0.4, 0.6, 0.65, 0.8, 1.0):
        assert rounds(share, tuning) <= 2, share
    assert rounds(0.65, bare) >= tuning.verify_rounds  # 66's rate: the rounds ran out
    assert rounds(1.0, bare) == 1
