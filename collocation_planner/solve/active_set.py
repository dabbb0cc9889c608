"""Which constraints a solve enforces: the separations that apply and the obstacles each
clearance point watches, taken from a trajectory, and the NLP parameters that follow.

The NLP has a fixed number of obstacle slots per clearance point
(:attr:`.tuning.Tuning.obstacle_slots`), so which obstacle a slot watches is a parameter:
each point watches the obstacles nearest to it. A solution that passes close to an obstacle
its point does not watch gets the slots reassigned and is solved again, as is one whose
separation releases near the goal changed. """

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING
from collocation_planner.solve.session import vehicle_plans
from collocation_planner.transcriptions.base import CollocationTranscription
from collocation_planner.transcriptions.layout import WorldParameters
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = [
    "ActiveSet", "assign", "initial_world", "point_positions", "shrunk_goal_radius",
    "world_parameters",
]


@dataclass(frozen=True)
class ActiveSet:
    """Which constraints a solve enforces at each clearance point.

    Attributes:
        separation_mask: (pairs * points,) 1 where the separation applies.
        obstacle_slots: (vehicles, points, slots) obstacle watched by each slot.
    """

    separation_mask: np.ndarray
    obstacle_slots: np.ndarray


def assign(
    scenario: Scenario,
    transcription: CollocationTranscription,
    z: np.ndarray,
    previous: ActiveSet | None,
    watch_distance: float = DEFAULT_TUNING.slot_watch_distance,
) -> tuple[ActiveSet, bool]:
    """Which separations apply and which obstacles each clearance point watches, from
    ``z``'s trajectory; and whether that differs from ``previous`` enough to solve again.

    Separation is released at points where either vehicle of a pair is within
    ``separation_release_radius`` of the goal centre. Each point watches the obstacles
    nearest to it; a previous assignment is kept unless the trajectory comes within
    ``watch_distance`` [m] of an obstacle it does not watch (then the problem is solved
    again).
    """
    shape = transcription.shape
    times, positions = point_positions(scenario, transcription,
                                       vehicle_plans(scenario, transcription, z))

    mask = np.ones((len(shape.pairs), shape.points))
    release = scenario.separation_release_radius
    if release > 0.0 and shape.pairs:
        near = [np.hypot(x - scenario.goal.x, y - scenario.goal.y) < release
                for x, y in positions]
        for i, (a, b) in enumerate(shape.pairs):
            mask[i, near[a] | near[b]] = 0.0
    mask = mask.ravel()

    count = shape.obstacles
    slots = np.zeros((shape.vehicles, shape.points, count), dtype=int)
    surface = None
    if count:
        # Where each obstacle is at each point's time: (points, obstacles).
        centres_x = np.array([o.x + o.vx * times for o in scenario.obstacles]).T
        centres_y = np.array([o.y + o.vy * times for o in scenario.obstacles]).T
        radii = np.array([o.radius + scenario.obstacle_margin for o in scenario.obstacles])
        surface = np.stack(
            [np.hypot(x[:, None] - centres_x, y[:, None] - centres_y) - radii
             for x, y in positions]
        )  # (vehicles, points, obstacles)
        slots = np.argsort(surface, axis=2, kind="stable")[:, :, :count]
    proposal = ActiveSet(mask, slots)
    if previous is None:
        return proposal, True
    if surface is not None:
        watched = np.zeros_like(surface, dtype=bool)
        np.put_along_axis(watched, previous.obstacle_slots, True, axis=2)
        if np.any(~watched & (surface < watch_distance)):
            return proposal, True
    if not np.array_equal(mask, previous.separation_mask):
        return ActiveSet(mask, previous.obstacle_slots), True
    return previous, False


def point_positions(
    scenario: Scenario, transcription: CollocationTranscription,
    vehicles: Sequence[VehiclePlan],
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The times [s] of ``transcription``'s clearance points on the plans ``vehicles``, and
    each vehicle's (x, y) [m] there, on its collocation cubic."""
    times = transcription.point_times(vehicles[0].final_time)
    return times, [plan.states_at(times, scenario.limits(v))[:2]
                   for v, plan in enumerate(vehicles)]


def shrunk_goal_radius(scenario: Scenario, goal_shrink: float) -> float:
    """The goal radius [m] an NLP solved with verification shrink ``goal_shrink`` [m] asks
    its vehicles to end within (never below 1 mm, so that its row stays well defined)."""
    return max(scenario.goal.radius - goal_shrink, 1e-3)


def world_parameters(
    scenario: Scenario,
    active: ActiveSet,
    margins: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> WorldParameters:
    """The NLP parameters of ``scenario`` under ``active``, with the verification
    ``margins`` (obstacle extra, separation extra, goal shrink [m]) applied."""
    obstacle_extra, separation_extra, goal_shrink = margins
    radius = np.array([o.radius + scenario.obstacle_margin for o in scenario.obstacles])
    w = scenario.weights
    return WorldParameters(
        starts=np.array([[p.x, p.y, p.yaw] for p in scenario.starts]),
        goal=np.array(
            [scenario.goal.x, scenario.goal.y, shrunk_goal_radius(scenario, goal_shrink)]
        ),
        obstacles=np.array(
            [[o.x, o.y, r + obstacle_extra] for o, r in zip(scenario.obstacles, radius)]
        ).reshape(-1, 3),
        obstacle_slots=active.obstacle_slots,
        obstacle_velocities=np.array([[o.vx, o.vy] for o in scenario.obstacles]).reshape(-1, 2),
        min_separation=scenario.min_separation + separation_extra,
        separation_mask=active.separation_mask,
        speed=scenario.per_vehicle("speed"),
        wheelbase=scenario.per_vehicle("wheelbase"),
        weights=np.array([w.time, w.goal, w.control, w.penalty]),
        penalty_obstacle_radius=radius,
    )


def initial_world(
    scenario: Scenario, transcription: CollocationTranscription, z: np.ndarray
) -> WorldParameters:
    """The NLP parameters for ``scenario``, with separation releases and obstacle slots
    taken from ``z``'s trajectory and no verification margin."""
    return world_parameters(scenario, assign(scenario, transcription, z, None)[0])
