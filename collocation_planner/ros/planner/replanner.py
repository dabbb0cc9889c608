"""Receding-horizon replanning in the planner node (``replan_period`` > 0).

Every ``replan_period`` seconds (wall clock), while a plan is being followed, the fleet is
located on it from the latest poses, each start is predicted forward by the expected latency
(the last replans' wall time) at the rate the fleet advances along the plan, and the node
plans from there, warm-started from the rest of the followed plan
(:mod:`collocation_planner.runtime.receding`), to a goal circle :data:`GOAL_BUFFER` smaller. A new
plan publishes like any other; the simulator
follows the new streams from where the vehicles are. Each replan's outcome and latency (from
the timer tick to the new steering streams on the wire; ``call_s``: the whole plan call,
paths and markers included) are published on ``~/replan`` (std_msgs/String JSON) and
``~/replan_events`` (``collocation_planner_msgs/ReplanEvent``, the same fields). A
replan never waits: if another plan runs it is skipped.
"""

from __future__ import annotations

import json
import math
import time
from typing import Any

from std_msgs.msg import String

from collocation_planner.problem.scenario import Circle
from collocation_planner.runtime.receding import (
    Pace,
    ReplanRequest,
    fleet_progress,
    predicted_starts,
    remaining_plan,
)
from collocation_planner_msgs.msg import ReplanEvent

__all__ = ["Replanner"]

#: No replan when less than this much of the followed plan is left [s of plan time]: the last
#: second is driven open loop.
MIN_REMAINING = 1.0
#: Replans aim this much inside the goal circle [m]: the open-loop tail of a disturbed
#: vehicle (up to a replan period plus MIN_REMAINING) must not leave it outside a circle that
#: a minimum-time plan only touches.
GOAL_BUFFER = 0.3
#: ... and keep this much more than min_separation [m], since a disturbed fleet drifts
#: towards a separation that a minimum-time plan only touches.
SEPARATION_BUFFER = 0.2
#: Weight of the newest latency in the running estimate.
LATENCY_WEIGHT = 0.5


class Replanner:
    """The replan timer of ``node`` (a PlannerNode), in ``callback_group``."""

    def __init__(self, node: Any, callback_group: Any) -> None:
        self._node = node
        self._group = callback_group
        self._timer: Any = None
        self._latency = 0.1  # [s] until a replan has been measured
        self._pace = Pace()
        self.publisher = node.create_publisher(String, "~/replan", 10)
        self.typed_publisher = node.create_publisher(ReplanEvent, "~/replan_events", 10)

    def stop(self) -> None:
        """Stop the timer (the node is no longer active)."""
        if self._timer is not None:
            self._timer.cancel()
            self._node.destroy_timer(self._timer)
            self._timer = None

    def restart(self) -> None:
        """(Re)start the timer at the ``replan_period`` parameter; 0 stops it."""
        self.stop()
        period = self._node.values["replan_period"]
        if period > 0.0:
            self._timer = self._node.create_timer(period, self._tick,
                                                  callback_group=self._group)

    def _tick(self) -> None:
        started = time.monotonic()
        node = self._node
        followed = node.followed
        poses = node.inputs.poses()
        if followed is None or any(name not in poses for name in node.vehicle_names):
            return
        scenario, result, published = followed
        heard = [poses[name] for name in node.vehicle_names]
        now = fleet_progress(result.vehicles, heard, scenario.vehicle)
        wall = time.monotonic() - published
        if now <= 0.0 or wall <= 0.0:
            return  # not moving along it (yet)
        ahead = self._pace.update(now, wall) * self._latency  # plan s per wall s x latency
        if result.final_time - now - ahead < MIN_REMAINING:
            return
        ticket = node.gate.try_enter()
        if ticket is None:
            return
        ticket_wait = ticket.started - started
        try:
            starts, later = predicted_starts(result.vehicles, heard, scenario.vehicle, now,
                                             ahead)
            # The centre as planned (a goal pose may have moved it), the radius of the
            # parameter: the followed plan's own circle is already the smaller one.
            radius = node.values["goal.radius"]
            inner = Circle(scenario.goal.x, scenario.goal.y,
                           max(radius - GOAL_BUFFER, radius / 2))
            outcome = node.plan(ticket, starts=dict(zip(node.vehicle_names, starts)),
                                goal=inner, warm=remaining_plan(result, later, scenario.vehicle),
                                replan=ReplanRequest(SEPARATION_BUFFER, obstacle_lead=ahead))
        finally:
            node.gate.leave(ticket)
        # Latency: from this tick to the new streams on the wire (what the vehicles wait for).
        latency = time.monotonic() - started if outcome.streams_s is None else (
            outcome.streams_s + ticket_wait)
        self._latency += LATENCY_WEIGHT * (latency - self._latency)
        plan = outcome.result
        event = {
            "success": outcome.success, "status": outcome.status,
            "latency_s": latency, "call_s": outcome.wall_time_s,
            "plan_time_s": now, "ahead_s": ahead,
            "warm_start": outcome.warm_start,
            "final_time": plan.final_time if outcome.success else None,
            "iterations": plan.iterations if plan is not None else 0,
        }
        self.publisher.publish(String(data=json.dumps(event)))
        typed = ReplanEvent(**{**event, "final_time": math.nan if event["final_time"] is None
                               else float(event["final_time"]),
                               "iterations": int(event["iterations"])})
        typed.header.stamp = node.get_clock().now().to_msg()
        self.typed_publisher.publish(typed)
