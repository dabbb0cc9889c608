"""What a plan call answers: one :class:`PlanOutcome` per call, and its two forms, the Trigger
service's JSON document and the ``PlanPaths`` action result.

Both forms are made from the same outcome, so the service and the action cannot disagree.
The status words (``invalid_world``, ``stale_pose``, ``busy``, ``cancelled``, ``preempted``,
``timeout``, ``no_route``, ``error``, Ipopt's statuses ...) are the error vocabulary; the
action's ``error_code`` is a function of them (:func:`error_code`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..inputs import PlannerInputs
from ..result import json_safe
from ..scenario import Scenario, ScenarioError

if TYPE_CHECKING:
    from ..result import PlanResult

__all__ = ["PlanOutcome", "progress_document", "to_json"]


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
        warm_start: the plan came from a warm start.
        plan_stamp: header stamp of the published plan [s], or None.
        details: status-specific fields: ``field``/``value`` (invalid input),
            ``stale_poses`` (vehicle -> age [s]).
        obstacle: index of the obstacle an invalid start or goal lies in, or None.
    """

    status: str
    error: str = ""
    result: PlanResult | None = None
    scenario: Scenario | None = None
    sources: dict[str, str] = field(default_factory=dict)
    inputs: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    warm_start: bool = False
    plan_stamp: float | None = None
    details: dict[str, Any] = field(default_factory=dict)
    obstacle: int | None = None

    @property
    def success(self) -> bool:
        return self.result is not None and self.result.success

    @classmethod
    def refused(cls, status: str, error: str, inputs: PlannerInputs | None = None,
                now: float = math.nan, **details: Any) -> PlanOutcome:
        """An outcome without a solve; ``inputs`` (reported at ``now``) when it was read."""
        report = inputs.report(now) if inputs is not None else {}
        return cls(status=status, error=error, inputs=report, details=details)

    @classmethod
    def invalid(cls, status: str, error: ScenarioError, prefix: str,
                inputs: PlannerInputs | None = None, now: float = math.nan) -> PlanOutcome:
        """Refused input: ``error`` names the field and the value."""
        text = f"{prefix}: {error.field} = {error.value!r}: {error.reason}"
        outcome = cls.refused(status, text, inputs, now, field=error.field,
                              value=repr(error.value))
        return cls(**{**outcome.__dict__, "obstacle": error.obstacle})


def to_json(outcome: PlanOutcome) -> dict[str, Any]:
    """The Trigger service's JSON answer (README "The plan answer").

    With a solve: RESULT.json's fields (:meth:`PlanResult.to_dict`), ``error`` (= the message)
    on failure, and ``warm_start``, ``wall_time_s``, ``plan_stamp``, ``start_sources``,
    ``goal``, ``obstacles`` and the input report. Without: ``success`` (false), ``status``,
    ``error``, the details and, where the inputs were read, the input report.
    """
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
        **outcome.inputs,
    )
    return json_safe(answer)


def progress_document(progress: Any, poses_received: dict[str, int]) -> dict[str, Any]:
    """One Ipopt iteration (a :class:`~collocation_planner.result.Progress`) as the JSON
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
