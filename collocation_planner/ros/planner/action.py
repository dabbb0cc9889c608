"""The ``~/plan_paths`` action server (``collocation_planner_msgs/action/PlanPaths``) of the
planner node, in Nav2's idiom: goal, feedback at most every ``PROGRESS_PERIOD`` (one per Ipopt
iteration, throttled), cancel, preemption by a newer goal, and a typed result with
``error_code`` and ``error_msg``.

It converts the goal (:func:`~..conversions.plan_request_from_goal`), runs the node's one plan
path (:meth:`PlannerNode.plan <.planner_node.PlannerNode.plan>`, the Trigger service's too),
and converts the outcome (:func:`~.answers.to_result`).
"""

from __future__ import annotations

from typing import Any

from rclpy.action import ActionServer, CancelResponse, GoalResponse

from collocation_planner_msgs.action import PlanPaths

from ..conversions import ConversionError, plan_request_from_goal
from .answers import PlanOutcome, to_feedback, to_result

__all__ = ["PREEMPT_WAIT", "PlanPathsServer"]

#: How long a new goal waits for a preempted plan to answer [s] (a cancel takes < 1 s, a
#: solver that ignores it is killed within its grace, 5 s).
PREEMPT_WAIT = 10.0


class PlanPathsServer:
    """Serves ``PlanPaths`` goals for ``node`` (a PlannerNode: ``plan()``, ``gate``,
    ``vehicle_names``, ``values``), with its callbacks in ``callback_group``; a goal's result
    is kept ``result_timeout`` [s] after it ended (the node parameter)."""

    def __init__(self, node: Any, callback_group: Any) -> None:
        self._node = node
        self._tickets: dict[bytes, Any] = {}
        self._server = ActionServer(
            node, PlanPaths, "~/plan_paths", execute_callback=self._execute,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=self._cancel, callback_group=callback_group,
            result_timeout=node.values["result_timeout"])

    def _cancel(self, goal_handle: Any) -> CancelResponse:
        ticket = self._tickets.get(bytes(goal_handle.goal_id.uuid))
        if ticket is not None:
            ticket.stop("cancelled")
        self._node.get_logger().info("plan_paths: cancel requested")
        return CancelResponse.ACCEPT

    def _execute(self, goal_handle: Any) -> Any:
        node = self._node
        try:
            request = plan_request_from_goal(goal_handle.request, node.vehicle_names,
                                             node.values["frame_id"])
        except ConversionError as error:
            node.get_logger().warning(f"plan_paths: refused goal: {error}")
            goal_handle.abort()
            return to_result(PlanOutcome.invalid("invalid_request", error, "invalid goal"))
        ticket = node.gate.enter_preempting(PREEMPT_WAIT)
        if ticket is None:
            goal_handle.abort()
            return to_result(PlanOutcome.refused(
                "busy", f"busy: the running plan did not stop within {PREEMPT_WAIT} s"))
        key = bytes(goal_handle.goal_id.uuid)
        self._tickets[key] = ticket
        try:
            if goal_handle.is_cancel_requested:
                ticket.stop("cancelled")
            if ticket.reason:  # overtaken by a newer goal, or cancelled, while it waited
                outcome = PlanOutcome.refused(
                    "preempted" if ticket.reason == "preempted" else "cancelled",
                    f"{ticket.reason} before planning began")
            else:
                outcome = node.plan(
                    ticket, request.starts, request.goal, request.max_solve_time,
                    progress=lambda p: goal_handle.publish_feedback(to_feedback(p)))
        finally:
            self._tickets.pop(key, None)
            node.gate.leave(ticket)
        if outcome.success:
            goal_handle.succeed()
        elif outcome.status == "cancelled" and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return to_result(outcome)

    def destroy(self) -> None:
        self._server.destroy()
