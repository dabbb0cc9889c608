"""The planner node's ``/diagnostics`` (about 1 Hz, in every lifecycle state) and the logging
of its lifecycle transitions.

Thin glue: it gathers plain values from the node (:class:`~..diagnostics.PlannerHealth`) and
publishes what :func:`~..diagnostics.planner_statuses` makes of them.
"""

from __future__ import annotations

import functools
import threading
import time
import traceback
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import TransitionCallbackReturn

from ..diagnostics import (
    DIAGNOSTICS_PERIOD,
    DIAGNOSTICS_TOPIC,
    PlannerHealth,
    PlanRecord,
    diagnostic_array,
    planner_statuses,
)

__all__ = ["PlannerHealthPublisher", "logged_transition"]


def logged_transition(callback: Callable[..., TransitionCallbackReturn]) -> Callable[..., Any]:
    """A transition callback whose exception is logged with its traceback and answered
    ERROR (rclpy would turn it into ERROR without a word)."""

    @functools.wraps(callback)
    def run(node: Any, state: Any) -> TransitionCallbackReturn:
        try:
            return callback(node, state)
        except Exception:
            node.get_logger().error(f"{callback.__name__} failed:\n{traceback.format_exc()}")
            return TransitionCallbackReturn.ERROR

    return run


class PlannerHealthPublisher:
    """Publishes ``node``'s diagnostics every :data:`DIAGNOSTICS_PERIOD` s; ``solver`` is the
    node's solver (a SolverProcess has a child to report on)."""

    def __init__(self, node: Any, solver: Any) -> None:
        self._node = node
        self._solver = solver
        self._lock = threading.Lock()
        self._record = PlanRecord()
        self._publisher = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = node.create_timer(DIAGNOSTICS_PERIOD, self.publish,
                                        callback_group=MutuallyExclusiveCallbackGroup())

    def record(self, outcome: Any) -> None:
        """A plan call's outcome (a PlanOutcome)."""
        plan = outcome.result
        with self._lock:
            self._record.add(outcome.status, outcome.success, outcome.error,
                             outcome.wall_time_s, plan.iterations if plan is not None else None)

    def health(self) -> PlannerHealth:
        node, now = self._node, time.monotonic()
        inputs = node.inputs
        running = node.gate.running
        ages: dict[str, float | None] = {name: None for name in node.vehicle_names}
        if inputs is not None:
            ages.update(inputs.pose_ages(now))
        with self._lock:
            record = PlanRecord(**vars(self._record))
        alive = getattr(self._solver, "alive", None)
        return PlannerHealth(
            node=node.get_fully_qualified_name(), lifecycle=node.state,
            planning_for_s=None if running is None else now - running.started,
            record=record, solver_alive=alive, solver_pid=getattr(self._solver, "pid", None),
            pose_ages_s=ages,
            pose_topics={name: node.resolve_topic_name(f"{name}/pose")
                         for name in node.vehicle_names},
            pose_timeout_s=node.values["pose_timeout"])

    def publish(self) -> None:
        node = self._node
        self._publisher.publish(diagnostic_array(
            planner_statuses(self.health()), node.get_clock().now().to_msg(),
            node.get_fully_qualified_name()))

    def destroy(self) -> None:
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._publisher)
