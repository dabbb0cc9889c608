"""The prioritised initial guess for fleets: every vehicle its own place in the goal, and its
route timed around the vehicles planned before it.

The route guess sends every vehicle to the goal centre, so a fleet's guesses end on top of each
other and Ipopt spends most of a cold plan pulling them apart. Here, instead:

1. the goal circle gets one *slot* per vehicle, points of a hexagonal lattice at least
   ``min_separation`` apart, on the side the fleet arrives from;
2. the vehicle furthest from the goal takes the slot nearest to it, then the next furthest:
   the furthest one sets the final time, so it must not be sent deep into the goal;
3. each vehicle's shortest route around the obstacles leads to its slot;
4. in priority order (longest route first) each vehicle drives its route at full speed after
   a start delay, the earliest that keeps ``SLOT_SPACING[0] x min_separation`` from the
   vehicles already timed (moving obstacles to it), and turns on the spot while it waits.

The result is an :class:`~.guess.InitialGuess` like the others, solved jointly afterwards, so
the shared final time and every hard constraint stay the joint problem's.
"""

from __future__ import annotations

import math

import numpy as np

from .guess import (
    DEFAULT_CLEARANCE,
    InitialGuess,
    _route_final_time,
    _route_for,
    _route_yaw,
    node_guess,
    route_length,
)
from .scenario import Circle, Scenario, VehicleParams

__all__ = ["SLOT_SPACING", "goal_slots", "prioritised_guess"]

#: Slot spacing as a multiple of ``min_separation``, tried in turn until the slots fit: room
#: for the collocation error and the vehicles' final approach.
SLOT_SPACING = (1.25, 1.15, 1.05)
#: Share of the goal radius the slots stay within, tried in turn.
SLOT_REACH = (0.8, 0.9)
#: Route end radius around a slot [m]: the route is cut where it enters 0.8 x this.
_SLOT_RADIUS = 0.25
#: Start delays tried per vehicle, evenly over its slack (tf - L / V).
_DELAY_STEPS = 12
#: Samples of the time grid the separations of the guess are measured at, per interval.
_SAMPLES_PER_INTERVAL = 4


def _lattice(radius: float, spacing: float, offset: np.ndarray) -> np.ndarray:
    """Points of a hexagonal lattice (``spacing`` [m]) shifted by ``offset``, within
    ``radius`` of the origin."""
    reach = int(math.ceil(radius / spacing)) + 2
    i, j = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1))
    x = spacing * (i + 0.5 * j) + offset[0]
    y = spacing * (math.sqrt(3.0) / 2.0) * j + offset[1]
    points = np.column_stack([x.ravel(), y.ravel()])
    return points[np.hypot(*points.T) <= radius]


def goal_slots(scenario: Scenario) -> np.ndarray | None:
    """(vehicles, 2) points [m] in the goal circle, pairwise further apart than
    ``min_separation`` and clear of the obstacles, nearest to the side the fleet comes from;
    None if they do not fit."""
    goal, count = scenario.goal, scenario.vehicle_count
    centre = np.array([goal.x, goal.y])
    starts = np.array([[p.x, p.y] for p in scenario.starts])
    towards = starts.mean(axis=0) - centre
    towards = towards / max(float(np.hypot(*towards)), 1e-9)
    obstacles = np.array([[o.x, o.y, o.radius + scenario.obstacle_margin]
                          for o in scenario.obstacles]).reshape(-1, 3)
    for reach in SLOT_REACH:
        for factor in SLOT_SPACING:
            spacing = factor * scenario.min_separation
            for offset in (np.zeros(2), np.array([0.5, 0.5 / math.sqrt(3.0)]) * spacing):
                points = centre + _lattice(reach * goal.radius, spacing, offset)
                gap = np.hypot(points[:, None, 0] - obstacles[:, 0],
                               points[:, None, 1] - obstacles[:, 1]) - obstacles[:, 2]
                points = points[(gap > DEFAULT_CLEARANCE).all(axis=1)]
                if len(points) >= count:
                    entry = centre + towards * reach * goal.radius
                    order = np.argsort(np.hypot(*(points - entry).T), kind="stable")
                    return points[order[:count]]
    return None


def _assign_slots(starts: np.ndarray, slots: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Slot index per vehicle: the vehicle furthest from the goal ``centre`` takes the free
    slot nearest to it, then the next furthest, and so on.

    The furthest vehicle sets the final time, so it must not be sent deep into the goal; a
    minimum-cost assignment that also minimises the longest distance crosses fewer lines
    but made the 8-vehicle plan's verification diverge (docs/performance.md, "Fleets").
    """
    free = list(range(len(slots)))
    slot_of = np.zeros(len(starts), dtype=int)
    for v in np.argsort(-np.hypot(*(starts - centre).T), kind="stable"):
        nearest = min(free, key=lambda k: float(np.hypot(*(slots[k] - starts[v]))))
        slot_of[v] = nearest
        free.remove(nearest)
    return slot_of


def _pace(length: float, delay: float, travel: float, times: np.ndarray) -> np.ndarray:
    """Arc length [m] at ``times`` of a vehicle that waits ``delay`` [s], then covers
    ``length`` [m] at a constant pace in ``travel`` [s] and stays."""
    return length * np.clip((times - delay) / max(travel, 1e-9), 0.0, 1.0)


def _along(route: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points (len(s), 2) [m] at arc lengths ``s`` along ``route``."""
    steps = np.hypot(*np.diff(route, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(steps)])
    return np.column_stack([np.interp(s, arc, route[:, 0]), np.interp(s, arc, route[:, 1])])


def _timed_yaw(
    vehicle: VehicleParams, route: np.ndarray, yaw0: float, delay: float, travel: float,
    times: np.ndarray,
) -> np.ndarray:
    """Heading [rad] at ``times`` of a vehicle that turns on the spot for ``delay`` [s]
    (towards its route), drives the route at full speed for ``travel`` [s], then turns on the
    spot until tf: at full lock the ground speed is V cos(max_steering), zero for a lock of
    pi/2, so waiting this way is what the kinematics allow (``vehicle``: its limits)."""
    spin = vehicle.speed / vehicle.wheelbase * math.sin(vehicle.max_steering)  # [rad/s]
    first = route[min(1, len(route) - 1)] - route[0]
    towards = math.remainder(math.atan2(first[1], first[0]) - yaw0, 2.0 * math.pi)
    reach = spin * delay
    if abs(towards) >= reach:
        turned = math.copysign(reach, towards)  # not there yet: the route's ramp turns on
    else:  # whole turns on top, so that the spin ends facing the route at nearly full lock
        turned = towards + math.copysign(
            2.0 * math.pi * math.floor((reach - abs(towards)) / (2.0 * math.pi)), towards
        )
    turn = turned / delay if delay > 0.0 else 0.0
    spun = yaw0 + turned
    s = np.linspace(0.0, route_length(route), 2 * len(times))
    along = _route_yaw(route, s, spun, vehicle.wheelbase)
    moving = np.clip((times - delay) / max(travel, 1e-9), 0.0, 1.0) * s[-1]
    yaw = np.interp(moving, s, along)
    yaw = np.where(times < delay, yaw0 + turn * np.minimum(times, delay), yaw)
    return np.where(times > delay + travel, yaw + spin * (times - delay - travel), yaw)


def prioritised_guess(scenario: Scenario, nodes: int | None = None) -> InitialGuess | None:
    """The prioritised guess (see the module docstring) at ``nodes`` nodes (default
    ``scenario.nodes``); None if the goal slots do not fit.

    Raises:
        NoRouteError: a vehicle cannot reach its slot or the goal.
    """
    count = scenario.nodes if nodes is None else nodes
    slots = goal_slots(scenario)
    if slots is None:
        return None
    starts = np.array([[p.x, p.y] for p in scenario.starts])
    slot_of = _assign_slots(starts, slots, np.array([scenario.goal.x, scenario.goal.y]))
    routes = [
        _route_for(scenario, name, pose, DEFAULT_CLEARANCE,
                   Circle(*slots[slot_of[v]], _SLOT_RADIUS))
        for v, (name, pose) in enumerate(zip(scenario.vehicle_names, scenario.starts))
    ]
    lengths = np.array([route_length(r) for r in routes])
    speeds = scenario.per_vehicle("speed")
    final_time = _route_final_time(scenario, lengths)
    samples = np.linspace(0.0, final_time, _SAMPLES_PER_INTERVAL * (count - 1) + 1)
    clearance = scenario.min_separation * SLOT_SPACING[0]

    timed: list[np.ndarray] = []  # positions at ``samples`` of the vehicles timed so far
    delays: dict[int, float] = {}
    for v in np.argsort(-lengths, kind="stable"):
        travel = min(lengths[v] / speeds[v], final_time)
        best, best_gap = 0.0, -math.inf
        # The earliest start that keeps the clearance wins; else the one that comes closest.
        for delay in np.linspace(0.0, final_time - travel, _DELAY_STEPS):
            path = _along(routes[v], _pace(lengths[v], delay, travel, samples))
            gap = min(
                (float(np.hypot(*(path - other).T).min()) for other in timed), default=math.inf
            )
            if gap > best_gap + 1e-9:
                best, best_gap = float(delay), gap
            if gap >= clearance:
                break
        delays[int(v)] = best
        timed.append(_along(routes[v], _pace(lengths[v], best, travel, samples)))

    node_times = np.linspace(0.0, final_time, count)
    xs, ys, yaws = [], [], []
    for v, (route, pose) in enumerate(zip(routes, scenario.starts)):
        travel = min(lengths[v] / speeds[v], final_time)
        points = _along(route, _pace(lengths[v], delays[v], travel, node_times))
        xs.append(points[:, 0])
        ys.append(points[:, 1])
        yaws.append(_timed_yaw(scenario.limits(v), route, pose.yaw, delays[v], travel,
                               node_times))
    return node_guess(scenario, final_time, xs, ys, yaws, "prioritised")
