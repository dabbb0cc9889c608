"""The prioritised initial guess for fleets: every vehicle its own place in the goal, and its
route timed around the vehicles planned before it.

The route guess sends every vehicle to the goal centre, so a fleet's guesses end on top of each
other and Ipopt spends most of a cold plan pulling them apart. Here, instead:

1. the goal circle gets one *slot* per vehicle, points of a hexagonal lattice at least
   ``min_separation`` apart, on the side the fleet arrives from;
2. the vehicles take the slots of least total squared travel time (:func:`assign_slots`),
   so no two of them head for each other's side;
3. each vehicle's shortest route around the obstacles leads to its slot;
4. in priority order (longest route first) each vehicle drives its route at full speed after
   a start delay, the earliest that keeps the first ``slot_spacing`` x ``min_separation`` from the
   vehicles already timed (moving obstacles to it), and turns on the spot while it waits.

A fleet of ``retimed_vehicles`` (:class:`.tuning.Tuning`) or more, whose routes run side by
side in two columns, gets two more steps, each worth little alone (docs/performance.md,
"Fleets: the 16-vehicle coarse screen with the tie-break"):

5. every vehicle still closer than that to another is timed again against all the others,
   not only those before it, until no delay changes (:func:`_retimed`);
6. its guess follows the kinematics at the start (:func:`_turning_start`): it waits
   spinning at full lock, where the ground speed is zero, and then drives a route that
   first turns on a circle from the heading it has, instead of sliding along a straight
   first leg while its heading catches up (metres of defect in the coarse intervals).

The result is an :class:`~.guess.InitialGuess` like the others, solved jointly afterwards, so
the shared final time and every hard constraint stay the joint problem's.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from collocation_planner.guesses.initial import (
    InitialGuess,
    _route_final_time,
    _route_for,
    _route_yaw,
    _turning_route,
    node_guess,
    route_length,
)
from collocation_planner.problem.scenario import Circle, Pose, Scenario, VehicleParams
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning

__all__ = ["PRIORITISED", "assign_slots", "goal_slots", "prioritised_guess", "slot_targets"]

#: The label of the prioritised guess (and of the candidates made from it).
PRIORITISED = "prioritised"

# The slots' spacings and reach, and the fleet size from which the guess is re-timed, are
# :class:`.tuning.Tuning`'s ``slot_spacing``, ``slot_reach`` and ``retimed_vehicles``.
# Measured on the first k vehicles of the 16-vehicle file and four start sets, the re-timing
# pays from 13 vehicles on and costs iterations at 12 (one more than the first fleet of
# :mod:`.continuation`) and on the 8-vehicle file (docs/performance.md, "Fleets: the
# 16-vehicle coarse screen with the tie-break").
#: Route end radius around a slot [m]: the route is cut where it enters 0.8 x this.
_SLOT_RADIUS = 0.25
#: Start delays tried per vehicle, evenly over its slack (tf - L / V).
_DELAY_STEPS = 12
#: Samples of the time grid the separations of the guess are measured at, per interval.
_SAMPLES_PER_INTERVAL = 4

#: Rounds of :func:`_retimed` at most, and the start delays it tries per vehicle.
_RETIME_ROUNDS = 3
_RETIME_DELAY_STEPS = 24


def _lattice(radius: float, spacing: float, offset: np.ndarray) -> np.ndarray:
    """Points of a hexagonal lattice (``spacing`` [m]) shifted by ``offset``, within
    ``radius`` of the origin."""
    reach = int(math.ceil(radius / spacing)) + 2
    i, j = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1))
    x = spacing * (i + 0.5 * j) + offset[0]
    y = spacing * (math.sqrt(3.0) / 2.0) * j + offset[1]
    points = np.column_stack([x.ravel(), y.ravel()])
    return points[np.hypot(*points.T) <= radius]


def goal_slots(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> np.ndarray | None:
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
    for reach in tuning.slot_reach:
        for factor in tuning.slot_spacing:
            spacing = factor * scenario.min_separation
            for offset in (np.zeros(2), np.array([0.5, 0.5 / math.sqrt(3.0)]) * spacing):
                points = centre + _lattice(reach * goal.radius, spacing, offset)
                gap = np.hypot(points[:, None, 0] - obstacles[:, 0],
                               points[:, None, 1] - obstacles[:, 1]) - obstacles[:, 2]
                points = points[(gap > tuning.route_clearance).all(axis=1)]
                if len(points) >= count:
                    entry = centre + towards * reach * goal.radius
                    order = np.argsort(np.hypot(*(points - entry).T), kind="stable")
                    return points[order[:count]]
    return None


def assign_slots(starts: np.ndarray, slots: np.ndarray, speeds: np.ndarray,
                 mirror_break: float = DEFAULT_TUNING.mirror_break) -> np.ndarray:
    """Slot index per vehicle: the assignment of least total squared travel time, distance
    from start to slot over the vehicle's speed (``starts``, ``slots`` [m]; ``speeds``
    [m/s], one per vehicle).

    For vehicles of one speed no two could swap slots for a smaller sum, so for every pair
    the start offset and the slot offset point the same way ((a_i - a_j) . (b_i - b_j) >= 0):
    two vehicles driving straight to their slots over the same time stay at least
    min(start gap, slot gap) / sqrt(2) apart (Turpin et al., "CAPT", 2014). Routes around
    obstacles and start delays void the bound; on the training corpus the plans still took
    fewer iterations, at an equal or shorter tf, than with the furthest vehicle sent first
    to its nearest slot, and the time (not the distance) keeps a slow vehicle off a far
    slot (docs/tuning.md, "Goal slots by least squared travel time").

    A fleet symmetric about its way to the goal (a column on the axis of a symmetric set of
    slots) has two mirror-image optima of exactly the same sum, which a 1e-6 m nudge would
    decide. A chirality term, ``mirror_break`` x (how far ahead the vehicle is) x (how far
    left of the axis the slot is), sends the front vehicles right and the rear ones left
    whenever the sums differ by less than it does (the tuning's ``mirror_break``: a 1e-6 m
    nudge moves a sum of squares 50 m long by 1e-4 m^2, the term 0.03 m^2).
    """
    axis = slots.mean(axis=0) - starts.mean(axis=0)
    axis = axis / max(float(np.hypot(*axis)), 1e-9)
    ahead = (starts - starts.mean(axis=0)) @ axis
    left = axis[0] * (slots[:, 1] - slots[:, 1].mean()) - axis[1] * (slots[:, 0]
                                                                      - slots[:, 0].mean())
    squared = ((starts[:, None, :] - slots[None, :, :]) ** 2).sum(axis=-1)
    cost = (squared + mirror_break * ahead[:, None] * left[None, :]) / (
        np.asarray(speeds, dtype=float)[:, None] ** 2)
    vehicles, chosen = linear_sum_assignment(cost)
    slot_of = np.zeros(len(starts), dtype=int)
    slot_of[vehicles] = chosen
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
    spin = _spin_rate(vehicle)
    towards = math.remainder(_first_leg_heading(route) - yaw0, 2.0 * math.pi)
    reach = spin * delay
    if abs(towards) >= reach:
        turned = math.copysign(reach, towards)  # not there yet: the route's ramp turns on
    else:  # whole turns on top, so that the spin ends facing the route at nearly full lock
        turned = towards + math.copysign(
            2.0 * math.pi * math.floor((reach - abs(towards)) / (2.0 * math.pi)), towards
        )
    turn = turned / delay if delay > 0.0 else 0.0
    return _driven_yaw(vehicle, route, yaw0 + turned, yaw0 + turn * np.minimum(times, delay),
                       delay, travel, times)


def _spin_rate(vehicle: VehicleParams) -> float:
    """Heading rate [rad/s] of ``vehicle`` turning on the spot (full lock)."""
    return vehicle.speed / vehicle.wheelbase * math.sin(vehicle.max_steering)


def _first_leg_heading(route: np.ndarray) -> float:
    """Heading [rad] of ``route``'s first leg."""
    first = route[min(1, len(route) - 1)] - route[0]
    return math.atan2(first[1], first[0])


def _driven_yaw(
    vehicle: VehicleParams, route: np.ndarray, spun: float, waiting: np.ndarray,
    delay: float, travel: float, times: np.ndarray, ramp: bool = True,
) -> np.ndarray:
    """Heading [rad] at ``times``: ``waiting`` (one per time) before ``delay`` [s], then
    along ``route`` from heading ``spun`` [rad] at full speed for ``travel`` [s]
    (:func:`.guess._route_yaw`, with its ``ramp``), then turning on the spot until tf."""
    s = np.linspace(0.0, route_length(route), 2 * len(times))
    along = _route_yaw(route, s, spun, vehicle.wheelbase, ramp=ramp)
    moving = np.clip((times - delay) / max(travel, 1e-9), 0.0, 1.0) * s[-1]
    yaw = np.where(times < delay, waiting, np.interp(moving, s, along))
    return np.where(times > delay + travel,
                    yaw + _spin_rate(vehicle) * (times - delay - travel), yaw)


def _gap(path: np.ndarray, others: np.ndarray) -> float:
    """Least distance [m] of ``path`` (samples, 2) to any of ``others`` (paths, samples, 2) at
    the same samples (inf if none)."""
    if not len(others):
        return math.inf
    return float(np.hypot(*(path - others).transpose(2, 0, 1)).min())


def _stacked(paths: list[np.ndarray]) -> np.ndarray:
    """``paths`` (each (samples, 2)) as one (paths, samples, 2) array: one distance
    computation for a whole fleet instead of one per vehicle."""
    return np.array(paths) if paths else np.empty((0, 0, 2))


def _best_delay(
    path_of: Callable[[float], np.ndarray], others: np.ndarray, slack: float,
    steps: int, clearance: float, best: tuple[float, float] = (0.0, -math.inf),
) -> float:
    """The earliest of ``steps`` start delays [s] over ``slack`` [s] whose path
    (``path_of(delay)``) keeps ``clearance`` [m] from ``others`` ((paths, samples, 2), see
    :func:`_stacked`), else the one that comes closest; ``best``, a (delay, gap [m]) already
    had, is kept unless one beats it."""
    best_delay, best_gap = best
    for delay in np.linspace(0.0, slack, steps):
        gap = _gap(path_of(float(delay)), others)
        if gap > best_gap + 1e-9:
            best_delay, best_gap = float(delay), gap
        if gap >= clearance:
            break
    return best_delay


def _retimed(
    delays: dict[int, float],
    path_of: Callable[[int, float], np.ndarray],
    slack: dict[int, float],
    order: list[int],
    clearance: float,
) -> dict[int, float]:
    """``delays`` [s] with each vehicle (in ``order``) that comes closer than ``clearance``
    [m] to another re-timed against all the others: the earliest of
    :data:`_RETIME_DELAY_STEPS` delays over its ``slack`` [s] that keeps the clearance, else
    the one that comes closest, if it is better than its own; for up to
    :data:`_RETIME_ROUNDS` rounds, until no delay changes. ``path_of(v, delay)``: vehicle
    v's positions at the separation samples.

    The first pass times each vehicle against those before it only, so a vehicle timed early
    is never moved for one timed after it: in a column the one behind, with the longer
    route, goes first and keeps its start delay of 0 while the one ahead cannot wait for it.
    """
    delays = dict(delays)
    paths = {v: path_of(v, delays[v]) for v in order}
    for _ in range(_RETIME_ROUNDS):
        changed = False
        for v in order:
            others = _stacked([paths[u] for u in order if u != v])
            gap = _gap(paths[v], others)
            if gap >= clearance:
                continue
            delay = _best_delay(functools.partial(path_of, v), others, slack[v],
                                   _RETIME_DELAY_STEPS, clearance, (delays[v], gap))
            if delay != delays[v]:
                delays[v], paths[v], changed = delay, path_of(v, delay), True
        if not changed:
            break
    return delays


def _turning_start(
    scenario: Scenario, v: int, slot: Circle, plain_route: np.ndarray, delay: float,
    final_time: float, times: np.ndarray, clearance: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Positions (len(times), 2) [m] and headings [rad] at ``times`` of vehicle ``v`` that
    spins at full lock for ``delay`` [s] (towards the first leg of its ``plain_route``),
    drives to ``slot`` at full speed on a route that first turns from the heading it then
    has (:func:`.guess._turning_route`), and spins at full lock from its arrival to
    ``final_time`` [s]: dynamically consistent but for the corners of the route."""
    pose, vehicle = scenario.starts[v], scenario.limits(v)
    spin = _spin_rate(vehicle)
    side = 1.0 if math.remainder(_first_leg_heading(plain_route) - pose.yaw,
                                 2.0 * math.pi) >= 0.0 else -1.0
    spun = pose.yaw + side * spin * delay
    route = _turning_route(scenario, scenario.vehicle_names[v], Pose(pose.x, pose.y, spun),
                           clearance, slot)
    length = route_length(route)
    travel = min(length / vehicle.speed, final_time - delay)
    points = _along(route, _pace(length, delay, travel, times))
    return points, _driven_yaw(vehicle, route, spun, pose.yaw + side * spin * times, delay,
                               travel, times, ramp=False)


def slot_targets(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> list[Circle] | None:
    """Per vehicle, a circle of :data:`_SLOT_RADIUS` around its goal slot (:func:`goal_slots`
    taken by :func:`assign_slots`): where its guess ends. None if the slots do not fit."""
    slots = goal_slots(scenario, tuning)
    if slots is None:
        return None
    starts = np.array([[p.x, p.y] for p in scenario.starts])
    slot_of = assign_slots(starts, slots, scenario.per_vehicle("speed"), tuning.mirror_break)
    return [Circle(*slots[slot_of[v]], _SLOT_RADIUS) for v in range(len(starts))]


def prioritised_guess(
    scenario: Scenario, nodes: int | None = None, tuning: Tuning = DEFAULT_TUNING
) -> InitialGuess | None:
    """The prioritised guess (see the module docstring) at ``nodes`` nodes (default
    ``scenario.nodes``); None if the goal slots do not fit.

    Raises:
        NoRouteError: a vehicle cannot reach its slot or the goal.
    """
    guess = _prioritised(scenario, scenario.nodes if nodes is None else nodes, tuning)
    if guess is None:
        return None
    return dataclasses.replace(guess, x=guess.x.copy(), y=guess.y.copy(), yaw=guess.yaw.copy(),
                               steering=guess.steering.copy())


@functools.lru_cache(maxsize=8)
def _prioritised(scenario: Scenario, count: int, tuning: Tuning) -> InitialGuess | None:
    # Cached: a fleet's plan asks for the same guess for its coarse screen and for the rows
    # its coarse NLP watches (:mod:`.pair_watch`), and at 16 vehicles it takes 0.2-0.6 s.
    targets = slot_targets(scenario, tuning)
    if targets is None:
        return None
    routes = [
        _route_for(scenario, name, pose, tuning.route_clearance, targets[v])
        for v, (name, pose) in enumerate(zip(scenario.vehicle_names, scenario.starts))
    ]
    lengths = np.array([route_length(r) for r in routes])
    speeds = scenario.per_vehicle("speed")
    final_time = _route_final_time(scenario, lengths, tuning.guess_time_factor)
    samples = np.linspace(0.0, final_time, _SAMPLES_PER_INTERVAL * (count - 1) + 1)
    clearance = scenario.min_separation * tuning.slot_spacing[0]
    travels = {v: min(lengths[v] / speeds[v], final_time) for v in range(len(routes))}

    def path_of(v: int, delay: float) -> np.ndarray:
        return _along(routes[v], _pace(lengths[v], delay, travels[v], samples))

    order = [int(v) for v in np.argsort(-lengths, kind="stable")]
    timed: list[np.ndarray] = []  # positions at ``samples`` of the vehicles timed so far
    delays: dict[int, float] = {}
    for v in order:
        delays[v] = _best_delay(functools.partial(path_of, v), _stacked(timed),
                                   final_time - travels[v], _DELAY_STEPS, clearance)
        timed.append(path_of(v, delays[v]))

    node_times = np.linspace(0.0, final_time, count)
    large = scenario.vehicle_count >= tuning.retimed_vehicles
    if large:
        delays = _retimed(delays, path_of, {v: final_time - travels[v] for v in order}, order,
                          clearance)
    xs, ys, yaws = [], [], []
    for v, (route, pose) in enumerate(zip(routes, scenario.starts)):
        if large:
            points, yaw = _turning_start(scenario, v, targets[v], route, delays[v],
                                         final_time, node_times, tuning.route_clearance)
        else:
            points = _along(route, _pace(lengths[v], delays[v], travels[v], node_times))
            yaw = _timed_yaw(scenario.limits(v), route, pose.yaw, delays[v], travels[v],
                             node_times)
        xs.append(points[:, 0])
        ys.append(points[:, 1])
        yaws.append(yaw)
    return node_guess(scenario, final_time, xs, ys, yaws, PRIORITISED)
