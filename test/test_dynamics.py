"""The kinematics against the seed paper's equations, in both conventions."""

import math

import casadi as ca
import numpy as np
import pytest

from collocation_planner.problem.dynamics import paper_rates, paper_to_ros, ros_rates, ros_to_paper

V, L = 0.2, 2.0


def test_paper_equations_by_hand():
    # theta = 0 points along +y; phi = 0 drives straight at V.
    assert paper_rates(0.0, 0.0, V, L) == pytest.approx((0.0, V, 0.0))
    # theta = pi/2 points along +x.
    assert paper_rates(math.pi / 2, 0.0, V, L) == pytest.approx((V, 0.0, 0.0), abs=1e-15)
    # Full lock: no translation, heading turns at V / L.
    assert paper_rates(0.3, math.pi / 2, V, L) == pytest.approx((0.0, 0.0, V / L), abs=1e-15)
    # Half lock slows the vehicle to V cos(phi).
    xdot, ydot, _ = paper_rates(0.0, 0.5, V, L)
    assert math.hypot(xdot, ydot) == pytest.approx(V * math.cos(0.5))


def test_ros_convention_is_the_paper_rotated_and_mirrored():
    rng = np.random.default_rng(1)
    theta = rng.uniform(-4, 4, 200)
    phi = rng.uniform(-math.pi / 2, math.pi / 2, 200)
    yaw, steering = paper_to_ros(theta, phi)
    px, py, ptheta = paper_rates(theta, phi, V, L)
    rx, ry, ryaw = ros_rates(yaw, steering, V, L)
    np.testing.assert_allclose(rx, px, atol=1e-15)
    np.testing.assert_allclose(ry, py, atol=1e-15)
    np.testing.assert_allclose(ryaw, -ptheta, atol=1e-15)  # yaw = pi/2 - theta
    back_theta, back_phi = ros_to_paper(yaw, steering)
    np.testing.assert_allclose(back_theta, theta)
    np.testing.assert_allclose(back_phi, phi)


def test_rep103_yaw_zero_drives_along_x_and_left_steering_turns_left():
    xdot, ydot, yawdot = ros_rates(0.0, 0.3, V, L)
    assert xdot > 0 and abs(ydot) < 1e-15
    assert yawdot > 0  # CCW, i.e. to the left


def test_casadi_and_numpy_agree():
    yaw, steering = ca.SX.sym("yaw"), ca.SX.sym("steering")
    f = ca.Function("f", [yaw, steering], list(ros_rates(yaw, steering, V, L)))
    for y, s in [(0.1, -0.4), (2.0, 1.2), (-3.0, 0.0)]:
        np.testing.assert_allclose(
            [float(v) for v in f(y, s)], ros_rates(np.float64(y), np.float64(s), V, L)
        )
