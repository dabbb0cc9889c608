"""A small, kinematically exact plan for tests of conversions and the world model."""

from __future__ import annotations

import numpy as np

from collocation_planner.problem.scenario import Pose, VehicleParams
from collocation_planner.simulation.replay import integrate_steering
from collocation_planner.transcriptions.trajectory import VehiclePlan

VEHICLE = VehicleParams(speed=0.2, wheelbase=2.0)
START = Pose(1.0, 2.0, 0.3)


def small_plan(name: str = "rover1", start: Pose = START) -> VehiclePlan:
    """A 7-node plan whose node states follow the kinematics (so it is a real trajectory)."""
    t = np.linspace(0.0, 12.0, 7)
    steering = np.array([0.0, 0.3, 0.5, 0.2, -0.4, -0.1, 0.0])
    x, y, yaw = integrate_steering(start, t, steering, VEHICLE, t)
    return VehiclePlan(name, t, x, y, yaw, steering)
