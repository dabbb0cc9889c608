"""The Hermite-Simpson transcription: exact on cubics, right on exact motions, converging."""

import math

import numpy as np
import pytest

from collocation_planner.transcription import (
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


def _defects(transcription, parameters, start, tf, steering):
    """Defect rows of g for the exact motion under constant ``steering``."""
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
    z = transcription.initial_point(
        tf, x[None], y[None], yaw[None], np.full((1, n), steering), 0.2, 2.0
    )
    g = transcription.constraints(z, parameters(start))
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
