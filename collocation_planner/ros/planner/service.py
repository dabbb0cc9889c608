"""The planner node's Trigger services: ``~/plan`` (plan now, JSON answer) and ``~/cancel``.

``~/plan`` runs the node's one plan path (:meth:`PlannerNode.plan
<.planner_node.PlannerNode.plan>`, the action's too) if no plan runs, and answers ``busy`` at
once otherwise: the caller decides whether to wait, cancel or retry. ``~/cancel`` stops the
running plan, whichever kind, within an Ipopt iteration.
"""

from __future__ import annotations

import json
import time
from typing import Any

from std_srvs.srv import Trigger

from .answers import PlanOutcome, to_json

__all__ = ["PlanServices"]


class PlanServices:
    """``~/plan`` in ``plans`` (it blocks while it solves) and ``~/cancel`` in ``control``."""

    def __init__(self, node: Any, plans: Any, control: Any) -> None:
        self._node = node
        self._services = [
            node.create_service(Trigger, "~/plan", self._on_plan, callback_group=plans),
            node.create_service(Trigger, "~/cancel", self._on_cancel, callback_group=control),
        ]

    def _on_plan(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        node, gate = self._node, self._node.gate
        ticket = None if node.closing else gate.try_enter()
        if node.closing:
            outcome = PlanOutcome.shutting_down()
        elif ticket is None:
            running = gate.running
            age = time.monotonic() - running.started if running else 0.0
            outcome = PlanOutcome.refused(
                "busy", f"busy: a plan has been solving for {age:.1f} s; call "
                f"{node.resolve_service_name('~/cancel')} to stop it, or call again when it "
                "has answered")
        else:
            try:
                outcome = node.plan(ticket)
            finally:
                gate.leave(ticket)
        response.success = outcome.success
        response.message = json.dumps(to_json(outcome))
        return response

    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        response.success = self._node.gate.stop("cancelled")
        if response.success:
            self._node.get_logger().info("cancel requested")
            answer = {"success": True, "status": "cancel_requested", "message": "the running "
                      "solve stops within an iteration; its plan call answers 'cancelled'"}
        else:
            answer = {"success": False, "status": "idle", "error": "no solve is running"}
        response.message = json.dumps(answer)
        return response
