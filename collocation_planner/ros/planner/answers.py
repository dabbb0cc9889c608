"""What a plan call answers: one :class:`PlanOutcome` per call, and its two forms, the Trigger
service's JSON document and the ``PlanPaths`` action result.

Both forms are made from the same outcome, so the service and the action cannot disagree.
The status words (``invalid_world``, ``stale_pose``, ``busy``, ``cancelled``, ``preempted``,
``timeout``, ``no_route``, ``error``, ``stream_refused``, Ipopt's statuses ...) are the error
vocabulary; the action's ``error_code`` is a function of them (:func:`error_code`).
``at_goal`` is a success without a solve: every vehicle is inside the goal already.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from collocation_planner.problem.parameters import quoted
from collocation_planner.problem.scenario import Scenario, ScenarioError
from collocation_planner.runtime.inputs import PlannerInputs
from collocation_planner.simulation.result import STAGES, json_safe
from collocation_planner_msgs.action import PlanPaths
from collocation_planner_msgs.msg import PlanChecks, PlanProgress

from ..conversions import seconds_to_duration

if TYPE_CHECKING:
    from collocation_planner.simulation.result import PlanResult

__all__ = ["AT_GOAL", "PlanOutcome", "error_code", "progress_document", "progress_message",
           "refused_stream", "to_feedback", "to_json", "to_result"]

#: The status of a plan call whose vehicles are all inside the goal already: answered at once
#: with success, final time 0 and a one-pose path per vehicle (where it is), and nothing
#: published, as Nav2's planners answer a goal equal to the start.
AT_GOAL = "at_goal"

#: Status words of failures that are not the solver's, and their PlanPaths result codes.
_CODES = {
    "invalid_world": "INVALID_WORLD",
    "invalid_request": "INVALID_REQUEST",
    "stale_pose": "STALE_POSE",
    "timeout": "TIMEOUT",
    "cancelled": "CANCELED",
    "preempted": "PREEMPTED",
    "no_route": "NO_ROUTE",
    "busy": "BUSY",
    "inactive": "INACTIVE",
    "error": "UNKNOWN",
    "stream_refused": "SOLVER_FAILED",
}


@dataclass(frozen=True)
class PlanOutcome:
    """The outcome of one plan call, whether or not a solve ran.

    Attributes:
        status: the status word (the solver's status when a solve ran).
        error: the failure sentence, naming field and value on invalid input ('' on success).
        result: the solver's result, or None when no solve ran.
        scenario: the world that was planned (None when none could be made).
        sources: per vehicle where its start came from (request, pose, scenario).
        inputs: what the node heard (:meth:`PlannerInputs.report`), or {}.
        wall_time_s: wall time of the call [s].
        streams_s: wall time from the call's start until the new steering streams were
            published [s] (None without a plan): what a following vehicle waits for.
        warm_start: the plan came from a warm start.
        plan_stamp: header stamp of the published plan [s], or None.
        details: status-specific fields: ``field``/``value`` (invalid input),
            ``stale_poses`` (vehicle -> age [s]).
        obstacle: index of the obstacle an invalid start or goal lies in, or None.
        paths, steering: the nav_msgs/Path and trajectory_msgs/JointTrajectory messages
            published for a good plan, per vehicle.
    """

    status: str
    error: str = ""
    result: PlanResult | None = None
    scenario: Scenario | None = None
    sources: dict[str, str] = field(default_factory=dict)
    inputs: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    streams_s: float | None = None
    warm_start: bool = False
    plan_stamp: float | None = None
    details: dict[str, Any] = field(default_factory=dict)
    obstacle: int | None = None
    paths: tuple[Any, ...] = ()
    steering: tuple[Any, ...] = ()

    @property
    def success(self) -> bool:
        return self.status == AT_GOAL or (self.result is not None and self.result.success)

    @classmethod
    def at_goal(cls, scenario: Scenario, sources: dict[str, str], inputs: dict[str, Any],
                paths: tuple[Any, ...], wall_time_s: float) -> PlanOutcome:
        """Every vehicle of ``scenario`` is inside its goal: ``paths`` hold each where it is."""
        return cls(status=AT_GOAL, scenario=scenario, sources=sources, inputs=inputs,
                   wall_time_s=wall_time_s, paths=paths)

    @classmethod
    def shutting_down(cls) -> PlanOutcome:
        """The answer to a plan call once the node is closing: no new solve starts."""
        return cls.refused("cancelled", "the node is shutting down")

    @classmethod
    def inactive(cls, state: str, change_state: str) -> PlanOutcome:
        """The answer to a plan call while the (lifecycle) node is not active."""
        return cls.refused("inactive", f"the planner is not active (lifecycle state '{state}')"
                           f"; activate it through {change_state}")

    def deactivated(self) -> PlanOutcome:
        """This outcome of a plan that deactivate stopped, saying so."""
        return dataclasses.replace(self, error=f"{self.error or self.status}: the planner was "
                                   "deactivated while it planned")

    @classmethod
    def refused(cls, status: str, error: str, inputs: PlannerInputs | None = None,
                now: float = math.nan, **details: Any) -> PlanOutcome:
        """An outcome without a solve; ``inputs`` (reported at ``now``) when it was read."""
        report = inputs.report(now) if inputs is not None else {}
        return cls(status=status, error=error, inputs=report, details=details)

    @classmethod
    def invalid(cls, status: str, error: ScenarioError | Any, prefix: str,
                inputs: PlannerInputs | None = None, now: float = math.nan) -> PlanOutcome:
        """Refused input: ``error`` (a ScenarioError or ConversionError) names the field and
        the value."""
        text = f"{prefix}: {error.field} = {quoted(error.value)}: {error.reason}"
        outcome = cls.refused(status, text, inputs, now, field=error.field,
                              value=quoted(error.value))
        return dataclasses.replace(outcome, obstacle=getattr(error, "obstacle", None))


def refused_stream(result: PlanResult, error: Any) -> PlanResult:
    """``result`` as a failure (``stream_refused``): a steering stream of its plan would be
    refused by the follower (``error``, a ConversionError naming topic, point and value), so
    it is not published."""
    return dataclasses.replace(
        result, success=False, status="stream_refused",
        message=f"the plan (tf = {result.final_time:.3g} s) is not published: its follower "
                f"would refuse the steering stream: {error}")


def to_json(outcome: PlanOutcome) -> dict[str, Any]:
    """The Trigger service's JSON answer (README "The plan answer").

    With a solve: RESULT.json's fields (:meth:`PlanResult.to_dict`), ``error`` (= the message)
    on failure, and ``warm_start``, ``wall_time_s``, ``plan_stamp``, ``start_sources``,
    ``goal``, ``obstacles`` (x, y, radius at the plan's time 0), ``obstacle_velocities``
    (vx, vy) and the input report. Without: ``success`` (false), ``status``,
    ``error``, the details and, where the inputs were read, the input report.
    """
    if outcome.status == AT_GOAL:
        scenario = outcome.scenario
        return json_safe({
            "success": True, "status": AT_GOAL, "final_time": 0.0,
            "message": "every vehicle is inside the goal already: nothing to plan",
            "vehicles": [{"name": name, "x": pose.x, "y": pose.y, "yaw": pose.yaw}
                         for name, pose in zip(scenario.vehicle_names, scenario.starts)],
            "wall_time_s": outcome.wall_time_s, "start_sources": outcome.sources,
            "goal": [scenario.goal.x, scenario.goal.y, scenario.goal.radius],
            **outcome.inputs})
    if outcome.result is None:
        return json_safe({"success": False, "status": outcome.status, "error": outcome.error,
                          **outcome.details, **outcome.inputs})
    answer = outcome.result.to_dict()
    if not outcome.result.success:
        answer["error"] = outcome.result.message
    scenario = outcome.scenario
    answer.update(
        status=outcome.status,
        warm_start=outcome.warm_start,
        wall_time_s=outcome.wall_time_s,
        plan_stamp=outcome.plan_stamp,
        start_sources=outcome.sources,
        goal=[scenario.goal.x, scenario.goal.y, scenario.goal.radius] if scenario else None,
        obstacles=[[o.x, o.y, o.radius] for o in scenario.obstacles] if scenario else [],
        obstacle_velocities=[[o.vx, o.vy] for o in scenario.obstacles] if scenario else [],
        **outcome.inputs,
    )
    return json_safe(answer)


def progress_document(progress: Any, poses_received: dict[str, int]) -> dict[str, Any]:
    """One Ipopt iteration (a :class:`~collocation_planner.simulation.result.Progress`) as the JSON
    of ``~/progress``."""
    return json_safe({
        "stage": progress.stage,
        "candidate": progress.candidate,
        "iteration": int(progress.iteration),
        "objective": float(progress.objective),
        "infeasibility": float(progress.infeasibility),
        "elapsed_s": float(progress.elapsed_s),
        "poses_received": poses_received,
    })


def progress_message(progress: Any, poses_received: dict[str, int], stamp: Any) -> Any:
    """One Ipopt iteration as ``collocation_planner_msgs/PlanProgress`` (the fields of
    :func:`progress_document`), stamped ``stamp``."""
    message = PlanProgress(stage=STAGES.index(progress.stage), stage_name=progress.stage,
                           candidate=progress.candidate, iteration=int(progress.iteration),
                           objective=float(progress.objective),
                           infeasibility=float(progress.infeasibility),
                           elapsed_s=float(progress.elapsed_s),
                           vehicle_names=list(poses_received),
                           poses_received=[int(n) for n in poses_received.values()])
    message.header.stamp = stamp
    return message


def error_code(outcome: PlanOutcome) -> int:
    """The ``PlanPaths.Result`` code of an outcome: NONE for a plan; START_OCCUPIED or
    GOAL_OCCUPIED when an invalid world has a start or the goal inside an obstacle; the code
    of the status word; SOLVER_FAILED for every other solver status (infeasible, iteration
    limit, verification failed ...)."""
    if outcome.success:
        return PlanPaths.Result.NONE
    if outcome.status == "invalid_world" and outcome.obstacle is not None:
        field_name = str(outcome.details.get("field", ""))
        return (PlanPaths.Result.START_OCCUPIED if field_name.startswith("start")
                else PlanPaths.Result.GOAL_OCCUPIED)
    return getattr(PlanPaths.Result, _CODES.get(outcome.status, "SOLVER_FAILED"))


def to_result(outcome: PlanOutcome) -> Any:
    """The ``PlanPaths.Result`` of an outcome (paths and steering exactly as published)."""
    result = PlanPaths.Result(error_code=error_code(outcome), error_msg=outcome.error,
                              status=outcome.status)
    result.planning_time = seconds_to_duration(outcome.wall_time_s)
    if outcome.status == AT_GOAL:
        result.vehicle_names = list(outcome.scenario.vehicle_names)
        result.paths = list(outcome.paths)  # final_time 0, no steering: nothing to drive
        return result
    plan = outcome.result
    if plan is not None:
        result.iterations = int(plan.iterations)
        result.warm_start = outcome.warm_start
        result.method = plan.method
        result.nodes = int(plan.nodes)
        result.segments, result.degree = (int(size) for size in plan.sizes)
        if math.isfinite(plan.final_time):
            result.final_time = seconds_to_duration(plan.final_time)
        if plan.checks is not None:
            result.checks = PlanChecks(
                goal_reached=bool(plan.checks.goal_reached),
                min_obstacle_clearance=_nan_if_infinite(plan.checks.min_obstacle_clearance),
                min_separation=_nan_if_infinite(plan.checks.min_separation),
                max_plan_deviation=float(plan.checks.max_plan_deviation))
    if outcome.success:
        result.vehicle_names = [v.name for v in plan.vehicles]
        result.paths = list(outcome.paths)
        result.steering = list(outcome.steering)
    return result


def _nan_if_infinite(value: float) -> float:
    # PlanChecks.msg says NaN where there is nothing to measure (no obstacles, one vehicle).
    return float(value) if math.isfinite(value) else math.nan


def to_feedback(progress: Any) -> Any:
    """One iteration or stage start as ``PlanPaths.Feedback``."""
    feedback = PlanPaths.Feedback(stage=STAGES.index(progress.stage),
                                  candidate=progress.candidate,
                                  iteration=int(progress.iteration),
                                  objective=float(progress.objective),
                                  constraint_violation=float(progress.infeasibility))
    feedback.elapsed_time = seconds_to_duration(progress.elapsed_s)
    return feedback
