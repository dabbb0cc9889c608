"""Receding-horizon replanning, as plain Python: where the fleet is along the plan it follows,
where it will be when the next plan is out, and the rest of the plan as a warm start.

A replan starts from poses that move on while it solves; planning from the poses as heard
would start every vehicle behind where it is when the new steering arrives (measured by
issue #12: at 1 Hz and 5x time scale the final separation came out 2.18 m for 2.25). So each
start is predicted forward along the followed plan by the expected latency, and the new plan
is warm-started from the old one re-timed to begin there: with the same free final time the
remaining time is the new final time, so the vehicles still arrive together.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from collocation_planner.problem.scenario import (
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    VehicleParams,
)
from collocation_planner.simulation.result import PlanResult
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = [
    "MARGIN_SPARE",
    "MIN_PACE_WALL",
    "Pace",
    "ReplanRequest",
    "fleet_progress",
    "margin_for_starts",
    "predicted_starts",
    "progress_along",
    "remaining_plan",
    "replan_world",
]

#: A replan whose start has drifted into an obstacle's margin plans with a margin this much
#: [m] smaller than the start's clearance (the margin is a buffer, the radius the obstacle).
MARGIN_SPARE = 0.01

#: Samples per collocation interval when a pose is located on a plan.
_SAMPLES = 20


def progress_along(plan: VehiclePlan, pose: Pose, vehicle: VehicleParams) -> float:
    """The plan time [s] whose planned position is nearest to ``pose``."""
    times = plan.dense_times(_SAMPLES)
    x, y, _ = plan.states_at(times, vehicle)
    return float(times[int(np.argmin(np.hypot(x - pose.x, y - pose.y)))])


def fleet_progress(
    plans: Sequence[VehiclePlan], poses: Sequence[Pose], vehicle: VehicleParams
) -> float:
    """The fleet's plan time [s]: the median of where each vehicle is on its plan (they
    follow one clock, so one vehicle far off its plan does not move it); ``vehicle``: the
    fleet's limits, shared or per vehicle."""
    return float(np.median([progress_along(p, pose, vehicle.of(i))
                            for i, (p, pose) in enumerate(zip(plans, poses))]))


def predicted_starts(
    plans: Sequence[VehiclePlan], poses: Sequence[Pose], vehicle: VehicleParams, now: float,
    ahead: float,
) -> tuple[list[Pose], float]:
    """Where the vehicles will be ``ahead`` [s of plan time] after plan time ``now`` [s]
    (:func:`fleet_progress`).

    Each start is its pose moved by what its plan does in those seconds, so an offset from
    the plan (a disturbance) is kept, not erased.

    Returns:
        the predicted poses and the plan time at which they hold [s].
    """
    later = min(now + max(ahead, 0.0), plans[0].final_time)
    starts = []
    for i, (plan, pose) in enumerate(zip(plans, poses)):
        x, y, yaw = plan.states_at(np.array([now, later]), vehicle.of(i))
        starts.append(Pose(pose.x + float(x[1] - x[0]), pose.y + float(y[1] - y[0]),
                           pose.yaw + float(yaw[1] - yaw[0])))
    return starts, later


def remaining_plan(result: PlanResult, elapsed: float, vehicle: VehicleParams) -> PlanResult:
    """``result`` from plan time ``elapsed`` [s] on, re-timed to start at 0, on the same number
    of nodes: a warm start for the replan (no decision vector: the planner interpolates the
    trajectory onto its mesh, and the multipliers over its ``window``; its verification
    margins are kept)."""
    final_time = result.final_time - elapsed
    if not final_time > 0.0 or not math.isfinite(final_time):
        raise ValueError(f"elapsed = {elapsed!r}: the plan ends at {result.final_time} s")
    times = elapsed + np.linspace(0.0, final_time, result.nodes)
    vehicles = []
    for i, plan in enumerate(result.vehicles):
        x, y, yaw = plan.states_at(times, vehicle.of(i))
        vehicles.append(VehiclePlan(plan.name, times - elapsed, x, y, yaw,
                                    plan.steering_at(times)))
    start, end = result.window
    share = start + (end - start) * elapsed / result.final_time
    return dataclasses.replace(result, final_time=final_time, vehicles=tuple(vehicles),
                               decision=None, window=(share, end))


#: The fleet's pace along a plan is only measured this long [s of wall time] after the plan
#: was published; earlier ticks keep the last measured pace. Just after a publish, the offset
#: between a vehicle and its plan's predicted start, divided by a short time, inflated the
#: pace: in one CI run a tick 0.21 s after a publish cut the remaining plan from 8.95 s to
#: 1.60 s (2.7 s of plan time had passed), and the vehicles stopped outside the goal.
MIN_PACE_WALL = 0.5


@dataclass
class Pace:
    """The fleet's pace along the plan it follows [plan s / wall s]: how far ahead a replan
    predicts its starts per second of expected latency."""

    value: float | None = None

    def update(self, progress: float, wall: float) -> float:
        """The pace after a tick that found the fleet ``progress`` [s of plan time] along a
        plan published ``wall`` [s] ago (> 0); measured from it only if ``wall`` >=
        :data:`MIN_PACE_WALL` or nothing was measured yet."""
        if wall >= MIN_PACE_WALL or self.value is None:
            self.value = progress / wall
        return self.value


@dataclass(frozen=True)
class ReplanRequest:
    """What makes a plan call a receding-horizon replan (:func:`replan_world`).

    Attributes:
        separation_margin: planned on top of ``min_separation`` where the starts allow [m].
        obstacle_lead: moving obstacles are planned from where they will be this long after
            they were heard [s] (the starts are predicted that far ahead).
    """

    separation_margin: float = 0.0
    obstacle_lead: float = 0.0


def margin_for_starts(margin: float, starts: Sequence[Pose], obstacles: Sequence[Circle]) -> float:
    """The largest obstacle margin [m], at most ``margin``, that every start keeps with
    :data:`MARGIN_SPARE` to spare; 0 when a start is closer than that to an obstacle itself
    (the scenario's validation then names it)."""
    clearances = [math.hypot(p.x - o.x, p.y - o.y) - o.radius for p in starts for o in obstacles]
    return max(0.0, min([margin, *(c - MARGIN_SPARE for c in clearances)]))


def replan_world(scenario: Scenario, margin: float, separation_margin: float,
                 obstacle_lead: float) -> Scenario:
    """The world a receding-horizon replan plans in, from ``scenario`` (its starts the
    predicted ones, any obstacle margin):

    * moving obstacles where they will be ``obstacle_lead`` [s] on (the starts are predicted
      that far ahead);
    * the obstacle ``margin`` [m], or less where a disturbed start has drifted into it
      (:func:`margin_for_starts`): a start inside a margin would make the world invalid and
      leave the fleet on its old plan, driving deeper in;
    * ``min_separation`` plus ``separation_margin`` [m] where the starts allow it.

    Raises:
        ScenarioError: the world cannot be planned even so (a start inside an obstacle).
    """
    obstacles = tuple(o.at(obstacle_lead) for o in scenario.obstacles)
    world = scenario.replace(
        obstacles=obstacles,
        obstacle_margin=margin_for_starts(margin, scenario.starts, obstacles))
    if separation_margin > 0.0:
        try:
            world = world.replace(min_separation=world.min_separation + separation_margin)
        except ScenarioError:
            pass  # the starts are closer than that already: plan without it
    return world
