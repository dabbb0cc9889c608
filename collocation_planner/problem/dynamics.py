"""The paper's car-like kinematics, in its convention and in ROS's.

The paper (seed, section I) measures the heading theta from the +y axis towards +x and the
steering phi positive to the right:

    xdot = V cos(phi) sin(theta),  ydot = V cos(phi) cos(theta),  thetadot = (V / L) sin(phi).

ROS (REP-103) measures yaw counter-clockwise from +x and steering positive to the left, so
yaw = pi/2 - theta and steering = -phi, and the same motion reads

    xdot = V cos(steering) cos(yaw),  ydot = V cos(steering) sin(yaw),
    yawdot = (V / L) sin(steering).

The planner works in the ROS convention throughout. The functions are written once on
"array-like" values so the same code serves NumPy (simulation, checks) and CasADi (the NLP).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "paper_rates",
    "paper_to_ros",
    "ros_rates",
    "ros_to_paper",
]


def _backend(value: Any) -> Any:
    """The module whose sin/cos fit ``value``: casadi for symbols, numpy otherwise."""
    if type(value).__module__.startswith("casadi"):
        import casadi

        return casadi
    return np


def ros_rates(yaw: Any, steering: Any, speed: Any, wheelbase: Any) -> tuple[Any, Any, Any]:
    """State derivative in the ROS convention.

    Args:
        yaw: heading [rad], CCW from +x.
        steering: steering angle [rad], + = left.
        speed: commanded speed V [m/s].
        wheelbase: L [m].

    Returns:
        (xdot [m/s], ydot [m/s], yawdot [rad/s]); NumPy arrays or CasADi expressions.
    """
    lib = _backend(yaw) if _backend(yaw) is not np else _backend(steering)
    ground_speed = speed * lib.cos(steering)
    return (
        ground_speed * lib.cos(yaw),
        ground_speed * lib.sin(yaw),
        speed / wheelbase * lib.sin(steering),
    )


def paper_rates(theta: Any, phi: Any, speed: Any, wheelbase: Any) -> tuple[Any, Any, Any]:
    """State derivative exactly as the seed paper writes it.

    Args:
        theta: heading [rad], measured from +y towards +x.
        phi: steering [rad], + = right (towards +theta).
        speed: V [m/s].
        wheelbase: L [m].

    Returns:
        (xdot [m/s], ydot [m/s], thetadot [rad/s]).
    """
    lib = _backend(theta) if _backend(theta) is not np else _backend(phi)
    return (
        speed * lib.cos(phi) * lib.sin(theta),
        speed * lib.cos(phi) * lib.cos(theta),
        speed / wheelbase * lib.sin(phi),
    )


def paper_to_ros(theta: Any, phi: Any) -> tuple[Any, Any]:
    """(theta, phi) of the paper -> (yaw, steering) of REP-103 [rad]."""
    return math.pi / 2 - theta, -phi


def ros_to_paper(yaw: Any, steering: Any) -> tuple[Any, Any]:
    """(yaw, steering) of REP-103 -> (theta, phi) of the paper [rad]."""
    return math.pi / 2 - yaw, -steering
