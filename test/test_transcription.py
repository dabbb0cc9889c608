"""The Hermite-Simpson transcription: exact on cubics, right on exact motions, converging."""

import math

import numpy as np
import pytest

from collocation_planner.problem.scenario import Circle, Pose, Scenario
from collocation_planner.solve.refinement import refine
from collocation_planner.transcriptions.hermite_simpson.transcription import (
    ProblemShape,
    Transcription,
    WorldParameters,
    cubic_midpoint,
    simpson_defect,
)


def cubic(t):
    return 1.0 - 2.0 * t + 0.5 * t**2 + 0.3 * t**3


def cubic_slope(t):
    return -2.0 + t + 0.9 * t**2


def test_midpoint_is_the_cubics_midpoint_and_defect_vanishes_on_a_cubic():
    t0, t1 = 0.7, 2.3
    h, tm = t1 - t0, 0.5 * (t0 + t1)
    mid = cubic_midpoint(cubic(t0), cubic(t1), cubic_slope(t0), cubic_slope(t1), h)
    assert mid == pytest.approx(cubic(tm), abs=1e-13)
    # The paper's x_c = (x_i + x_i+1) / 2 is not the cubic's midpoint.
    assert abs(0.5 * (cubic(t0) + cubic(t1)) - cubic(tm)) > 1e-2
    defect = simpson_defect(
        cubic(t0), cubic(t1), cubic_slope(t0), cubic_slope(tm), cubic_slope(t1), h
    )
    assert defect == pytest.approx(0.0, abs=1e-13)
    # A wrong midpoint slope leaves a defect: the constraint can fail.
    wrong = simpson_defect(cubic(t0), cubic(t1), cubic_slope(t0), 0.0, cubic_slope(t1), h)
    assert abs(wrong) > 0.1


def _one_vehicle(nodes: int) -> tuple[Transcription, callable]:
    shape = ProblemShape(vehicles=1, obstacles=0, nodes=nodes)
    transcription = Transcription(shape)

    def parameters(start):
        return transcription.pack(
            WorldParameters(
                starts=np.array([start]),
                goal=np.array([0.0, 0.0, 1.0]),
                obstacles=np.zeros((0, 3)),
                obstacle_slots=np.zeros((1, shape.points, 0), dtype=int),
                min_separation=0.0,
                separation_mask=np.zeros(0),
                speed=0.2,
                wheelbase=2.0,
                weights=np.array([1.0, 0.0, 0.0, 0.0]),
                penalty_obstacle_radius=np.zeros(0),
            )
        )

    return transcription, parameters


def _exact_point(transcription, start, tf, steering):
    """Decision vector of the exact motion (V 0.2 m/s, L 2 m) under constant ``steering``."""
    n = transcription.shape.nodes
    t = np.linspace(0.0, tf, n)
    x0, y0, yaw0 = start
    speed, wheelbase = 0.2, 2.0
    if steering == 0.0:
        yaw = np.full(n, yaw0)
        x = x0 + speed * t * math.cos(yaw0)
        y = y0 + speed * t * math.sin(yaw0)
    else:
        rate = speed / wheelbase * math.sin(steering)
        ground = speed * math.cos(steering)
        yaw = yaw0 + rate * t
        x = x0 + ground / rate * (np.sin(yaw) - math.sin(yaw0))
        y = y0 - ground / rate * (np.cos(yaw) - math.cos(yaw0))
    return transcription.initial_point(
        tf, x[None], y[None], yaw[None], np.full((1, n), steering), speed, wheelbase
    )


def _defects(transcription, parameters, start, tf, steering):
    """Defect rows of g for the exact motion under constant ``steering``."""
    g = transcription.constraints(_exact_point(transcription, start, tf, steering),
                                  parameters(start))
    return g[transcription.rows["defects"]]


def test_defects_vanish_on_an_exact_straight_run():
    transcription, parameters = _one_vehicle(9)
    defects = _defects(transcription, parameters, (1.0, -2.0, 0.7), 40.0, 0.0)
    np.testing.assert_allclose(defects, 0.0, atol=1e-12)


def test_defects_on_an_exact_arc_shrink_at_fourth_order():
    start, tf, steering = (0.0, 0.0, 0.3), 120.0, 0.6
    coarse = np.abs(_defects(*_one_vehicle(9), start, tf, steering)).max()
    fine = np.abs(_defects(*_one_vehicle(17), start, tf, steering)).max()
    assert coarse > 1e-8  # an arc is not a cubic: the test can see a defect
    # Local error of Hermite-Simpson is O(h^5): halving h divides it by about 32.
    assert coarse / fine > 20


def test_wrong_motion_is_not_feasible():
    transcription, parameters = _one_vehicle(9)
    n = 9
    t = np.linspace(0.0, 40.0, n)
    # Twice the physical speed along a straight line violates the dynamics.
    z = transcription.initial_point(
        40.0, (0.4 * t)[None], np.zeros((1, n)), np.zeros((1, n)), np.zeros((1, n)), 0.2, 2.0
    )
    g = transcription.constraints(z, parameters((0.0, 0.0, 0.0)))
    assert np.abs(g[transcription.rows["defects"]]).max() > 0.1


def test_a_plan_keeps_a_turn_of_more_than_half_a_circle_between_two_nodes():
    # A coarse optimum can turn a vehicle by more than pi between two nodes (a loop inside
    # one interval). Its plan must carry the NLP's heading as it is: unwrapped
    # to within pi of the previous node, the next mesh started from a heading a turn off,
    # defects of 2 pi on every interval after it.
    transcription, parameters = _one_vehicle(5)
    start, tf, steering = (1.0, -2.0, 0.3), 240.0, 0.6
    n = transcription.shape.nodes
    rate = 0.2 / 2.0 * math.sin(steering)
    assert rate * tf / (n - 1) > math.pi  # each interval turns more than half a circle
    yaw = start[2] + rate * np.linspace(0.0, tf, n)
    z = _exact_point(transcription, start, tf, steering)
    scenario = Scenario(vehicle_names=("rover",), starts=(Pose(*start),),
                        goal=Circle(0.0, 0.0, 1.0), nodes=n)
    (plan,) = transcription.vehicle_plans(scenario, z)
    np.testing.assert_allclose(plan.yaw, yaw, rtol=0, atol=1e-12)
    # Between the nodes too: the heading cubic follows the turn (linear in time here), the
    # way the next mesh's start reads it.
    middles = 0.5 * (plan.t[:-1] + plan.t[1:])
    _, _, middle_yaw = plan.states_at(middles, scenario.vehicle)
    np.testing.assert_allclose(middle_yaw, start[2] + rate * middles, rtol=0, atol=1e-9)
    again = refine(scenario, transcription, (plan,))
    np.testing.assert_allclose(again, z, rtol=0, atol=1e-9)
    g = transcription.constraints(again, parameters(start))
    before = transcription.constraints(z, parameters(start))
    rows = transcription.rows["defects"]
    assert np.abs(g[rows]).max() <= np.abs(before[rows]).max() + 1e-9


def _three_vehicles(nodes: int, at_nodes: bool) -> Transcription:
    return Transcription(
        ProblemShape(vehicles=3, obstacles=0, nodes=nodes, separation_at_nodes=at_nodes)
    )


def _world(shape: ProblemShape, min_separation: float) -> WorldParameters:
    return WorldParameters(
        starts=np.array([[0.0, 0.0, 0.0], [0.0, 3.0, 0.0], [0.0, -4.0, 0.0]]),
        goal=np.array([20.0, 0.0, 5.0]),
        obstacles=np.zeros((0, 3)),
        obstacle_slots=np.zeros((3, shape.points, 0), dtype=int),
        min_separation=min_separation,
        separation_mask=np.ones(len(shape.pairs) * shape.points),
        speed=0.2,
        wheelbase=2.0,
        weights=np.array([1.0, 0.0, 0.0, 0.0]),
        penalty_obstacle_radius=np.zeros(0),
    )


def test_a_fleet_shape_has_separation_rows_at_the_nodes_only():
    # Three vehicles driving straight along +x, 3 m, 4 m and 7 m apart: each separation row
    # is d^2 - d_min^2 of its pair at its node, and its label says which pair and when.
    nodes, d_min = 5, 2.0
    full, fleet = _three_vehicles(nodes, False), _three_vehicles(nodes, True)
    pairs = full.shape.pairs
    assert full.rows["separation"].stop - full.rows["separation"].start == 3 * 2 * (nodes - 1)
    assert fleet.rows["separation"].stop - fleet.rows["separation"].start == 3 * (nodes - 1)
    tf = 40.0
    x = np.tile(np.linspace(0.0, 0.2 * tf, nodes), (3, 1))
    y = np.array([[0.0], [3.0], [-4.0]]) * np.ones((1, nodes))
    zeros = np.zeros((3, nodes))
    gap = {(0, 1): 3.0, (0, 2): 4.0, (1, 2): 7.0}
    for t in (full, fleet):
        z = t.initial_point(tf, x, y, zeros, zeros, 0.2, 2.0)
        rows = t.constraints(z, t.pack(_world(t.shape, d_min)))[t.rows["separation"]]
        expected = np.repeat([gap[p] ** 2 - d_min**2 for p in pairs], rows.size // 3)
        np.testing.assert_allclose(rows, expected, atol=1e-9)
    labels = [label for label in fleet._constraint_labels() if label[0] == "separation"]
    assert [label[1] for label in labels] == [p for p in pairs for _ in range(nodes - 1)]
    np.testing.assert_allclose([label[2] for label in labels],
                               np.tile(fleet.shape.node_fractions[1:], 3))


@pytest.mark.parametrize("coarse_at_nodes, fine_at_nodes", [(False, False), (True, True),
                                                            (False, True)])
def test_separation_multipliers_keep_their_force_per_unit_time_onto_a_finer_mesh(
    coarse_at_nodes, fine_at_nodes
):
    # A multiplier acts on one row; rows twice as dense carry half of it each, whether rows
    # sit at every clearance point or at the nodes only (a node row stands for two points).
    from collocation_planner.solve.refinement import refine_multipliers

    coarse, fine = _three_vehicles(5, coarse_at_nodes), _three_vehicles(9, fine_at_nodes)
    lam_g = np.zeros(coarse.constraint_count)
    lam_g[coarse.rows["separation"]] = 0.8
    z = fine.initial_point(40.0, *np.zeros((4, 3, 9)), 0.2, 2.0)
    _, fine_lam_g = refine_multipliers(
        None, fine, z, coarse, (np.zeros(coarse.layout.size), lam_g),
        np.zeros((3, coarse.shape.points, 0), dtype=int),
    )
    per_row = 0.8 * (4 / 8) * (2 if fine_at_nodes and not coarse_at_nodes else 1)
    np.testing.assert_allclose(fine_lam_g[fine.rows["separation"]], per_row)


@pytest.mark.parametrize("vehicles, obstacles, penalty, watched, graded", [
    (4, 1, False, (), False),
    (4, 1, True, (), False),
    (6, 2, False, (1, 9, 3 * 10 + 5, 14 * 10 + 9), False),
    (5, 1, False, (), True),
])
def test_a_fleets_closed_form_derivatives_are_the_nlps_own(vehicles, obstacles, penalty,
                                                           watched, graded):
    # The node separation rows' Jacobian and Hessian are built in closed form, the rest per
    # vehicle where it is one vehicle's NLP per vehicle (no penalty) (separation_derivatives.py);
    # CasADi's AD of the same NLP is the reference, at a random point with random parameters
    # (every vehicle its own speed, wheelbase, start and slots; a separation mask of zeros and
    # ones) and multipliers; a graded mesh with turn bounds (rows interleaving the vehicles)
    # keeps the whole-fleet derivatives.
    import casadi as ca

    from collocation_planner.transcriptions.layout import parameter_slice

    mesh = (0.0, 0.05, 0.15, 0.35, 0.65, 1.0) if graded else ()
    shape = ProblemShape(vehicles=vehicles, obstacles=obstacles, nodes=6,
                         separation_at_nodes=True, penalty=penalty, proximal=True,
                         watched_pairs=watched, mesh=mesh,
                         turn_bounds=(math.inf, 0.5, math.inf, 0.5, 0.5) if graded else ())
    built = Transcription(shape)
    reference = ca.nlpsol("reference", "ipopt", built._oracle,
                          {"print_time": False, "ipopt.print_level": 0})
    rng = np.random.default_rng(3)
    z = rng.normal(size=built.variable_count) * 5.0
    p = rng.uniform(0.5, 2.0, size=built._oracle.size1_in(1))
    mask = parameter_slice(shape, "separation_mask")
    p[mask] = rng.integers(0, 2, size=mask.stop - mask.start)
    lam_g = rng.normal(size=built.constraint_count)
    for name, arguments in (("nlp_jac_g", [z, p]), ("nlp_hess_l", [z, p, 0.7, lam_g])):
        mine, theirs = built._solver.get_function(name), reference.get_function(name)
        for ours, expected in zip(mine.call(arguments), theirs.call(arguments)):
            np.testing.assert_allclose(np.asarray(ca.DM(ours)), np.asarray(ca.DM(expected)),
                                       rtol=1e-10, atol=1e-9)


def test_an_nlp_built_without_a_solver_evaluates_g_and_refuses_to_solve_by_name():
    # A fleet's one-vehicle share is built with solver=False (expressions only): its g is the
    # NLP's own, and asking it to solve says what it is instead of a missing attribute.
    shape = ProblemShape(vehicles=1, obstacles=1, nodes=6)
    full, bare = Transcription(shape), Transcription(shape, solver=False)
    rng = np.random.default_rng(5)
    z = rng.normal(size=full.variable_count)
    p = rng.uniform(0.5, 2.0, size=full._oracle.size1_in(1))
    np.testing.assert_array_equal(bare.constraints(z, p), full.constraints(z, p))
    lbx, ubx = full.bounds(0.5)
    for call in (lambda: bare.solve(z, p, lbx, ubx),
                 lambda: bare.objective_and_gradient(z, p),
                 lambda: bare.constraints_and_jacobian(z, p)):
        with pytest.raises(RuntimeError, match="solver=False"):
            call()
    # It generated no derivatives: none came from a cache and there are none to store.
    assert not bare.from_cache
    bare.save_derivatives()
