"""What a configured planner node serves and publishes, made by its ``configure`` transition
and destroyed by ``cleanup`` (or ``shutdown``), as Nav2's planner server does.

:class:`PlannerInterfaces` holds the inputs heard (:class:`~collocation_planner.runtime.
inputs.PlannerInputs` and their subscriptions), the plan publishers (``<vehicle>/plan``,
``<vehicle>/steering``, ``~/markers``, ``~/progress``, ``~/plan_progress``) and the
receding-horizon replanner. They exist while the node is inactive too: the inputs keep being
heard, so that poses are fresh when it activates. (The ``~/plan`` and ``~/cancel`` services
and the ``~/plan_paths`` action live as long as the node: a call in any state is answered,
``inactive`` unless the node is active.)
"""

from __future__ import annotations

import json
import time
import traceback
from functools import partial
from typing import Any

from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from collocation_planner.problem.scenario import OBSTACLE_AXES, Scenario
from collocation_planner.runtime.inputs import PlannerInputs, obstacle_store
from collocation_planner_msgs.msg import PlanProgress

from ..conversions import plan_markers, plan_to_path, samples_to_path
from ..params import scenario_of
from ..qos import LATCHED
from .answers import PlanOutcome, progress_document, progress_message
from .inputs import PlannerSubscriptions
from .replanner import Replanner

__all__ = ["GRAPH_SCAN_PERIOD", "PROGRESS_PERIOD", "PlannerInterfaces"]

#: How often the graph is scanned for pose topics of vehicles not in the scenario [s].
GRAPH_SCAN_PERIOD = 2.0
#: Progress messages at most this often [s] (Ipopt iterates every few ms).
PROGRESS_PERIOD = 0.05
_OBSTACLE_PARAMETERS = {f"obstacles.{axis}" for axis in OBSTACLE_AXES}


class PlannerInterfaces:
    """The interfaces of ``node`` (a PlannerNode) for the vehicles of ``scenario``.

    Args:
        plans: the callback group of plan calls (they block while they solve).
        control: the group of the graph scan.
        solver: the node's solver (a SolverProcess), which builds the NLP ahead.
    """

    def __init__(self, node: Any, scenario: Scenario, plans: Any, control: Any,
                 solver: Any) -> None:
        self._node = node
        self._solver = solver
        self._destroyed = False
        self._last_progress = 0.0
        names = scenario.vehicle_names
        self.inputs = PlannerInputs(names, scenario.obstacles)
        self.subscriptions = PlannerSubscriptions(
            node, self.inputs, lambda: node.values["frame_id"], MutuallyExclusiveCallbackGroup())
        self._paths = {name: node.create_publisher(Path, f"{name}/plan", LATCHED)
                       for name in names}
        self._steering = {name: node.create_publisher(JointTrajectory, f"{name}/steering",
                                                      LATCHED) for name in names}
        self._markers = node.create_publisher(MarkerArray, "~/markers", LATCHED)
        self.progress = node.create_publisher(String, "~/progress", 10)
        self.typed_progress = node.create_publisher(PlanProgress, "~/plan_progress", 10)
        self._scan = node.create_timer(GRAPH_SCAN_PERIOD, self.subscriptions.scan_graph,
                                       callback_group=control)
        self.replanner = Replanner(node, plans)
        # The NLP of the file's shape is built ahead of the first call, on an executor
        # thread, so that the configure transition returns at once.
        self._build_timer = node.create_timer(0.0, partial(self._build, scenario),
                                              callback_group=MutuallyExclusiveCallbackGroup())

    def _build(self, scenario: Scenario) -> None:
        self._build_timer.cancel()
        try:
            self._node.get_logger().info(f"NLP built in {self._solver.prepare(scenario):.2f} s")
        except Exception:  # the plan call will try again and answer with the reason
            if self._destroyed:
                # Cleanup or shutdown stopped the solver process under the build: the build
                # did not fail, it was called off.
                self._node.get_logger().info("NLP build stopped: the node is unconfiguring")
                return
            self._node.get_logger().error("building the NLP failed:\n" + traceback.format_exc())

    def apply(self, changed: set[str], values: dict[str, Any], active: bool) -> None:
        """Take the parameters ``changed`` (now ``values``) of a configured node."""
        # The latest writer wins: new obstacle or goal parameters replace what topics said.
        if changed & _OBSTACLE_PARAMETERS:
            self.inputs.set_obstacles(obstacle_store(scenario_of(values).obstacles))
        if changed & {"goal.x", "goal.y"}:
            self.inputs.set_goal(None)
        if changed & {"collocation.method", "collocation.segments", "collocation.degree"}:
            # The next plan builds (or takes from the cache) the NLP of the new method.
            scenario = scenario_of(values)
            self._node.get_logger().info(
                f"plans now use {scenario.collocation.summary(scenario.nodes)}")
        if "replan_period" in changed and active:
            self.replanner.restart()

    def publish_progress(self, progress: Any, stamp: Any) -> bool:
        """One Ipopt iteration (a :class:`~collocation_planner.simulation.result.Progress`) on
        ``~/progress`` (JSON) and ``~/plan_progress`` (typed), at most every
        :data:`PROGRESS_PERIOD` (every stage start); whether it was published."""
        now = time.monotonic()
        if now - self._last_progress < PROGRESS_PERIOD and progress.iteration != 0:
            return False
        self._last_progress = now
        counts = self.inputs.pose_counts()
        self.progress.publish(String(data=json.dumps(progress_document(progress, counts))))
        self.typed_progress.publish(progress_message(progress, counts, stamp))
        return True

    def at_goal(self, scenario: Scenario, sources: dict[str, str],
                started: float) -> PlanOutcome:
        """Every vehicle is inside the goal: the answer holds each where it is, and nothing
        is published (a plan would last hundredths of a second, its stream points closer
        than a follower accepts). ``started``: the call's start [s, monotonic]."""
        node = self._node
        stamp = node.get_clock().now().to_msg()
        paths = tuple(samples_to_path([0.0], [pose.x], [pose.y], [pose.yaw], scenario.frame_id,
                                      stamp) for pose in scenario.starts)
        node.get_logger().info("plan: every vehicle is inside the goal already; nothing to "
                               "plan, nothing published")
        now = time.monotonic()
        return PlanOutcome.at_goal(scenario, sources, self.inputs.report(now), paths,
                                   now - started)

    def publish(self, scenario: Scenario, plans: Any, steering: tuple, stamp: Any,
                started: float) -> tuple[tuple, float]:
        """Publish a good plan and its checked ``steering`` streams; returns the Path
        messages sent and the time from ``started`` [s, monotonic] until the steering
        streams were out [s].

        The streams go first, since the vehicles wait for them; the dense paths (a
        simulator compares a replay with them when it ends) and the markers follow.
        """
        frame = scenario.frame_id
        for plan, stream in zip(plans, steering):
            self._steering[plan.name].publish(stream)
        streams_s = time.monotonic() - started
        paths = tuple(plan_to_path(plan, scenario.limits(plan.name), frame, stamp)
                      for plan in plans)
        for plan, path in zip(plans, paths):
            self._paths[plan.name].publish(path)
        self._markers.publish(plan_markers(scenario, plans, frame, stamp))
        return paths, streams_s

    def destroy(self) -> None:
        """Destroy every interface."""
        self._destroyed = True
        node = self._node
        self.replanner.stop()
        node.destroy_timer(self._build_timer)
        node.destroy_timer(self._scan)
        for publisher in (*self._paths.values(), *self._steering.values(), self._markers,
                          self.progress, self.typed_progress, self.replanner.publisher,
                          self.replanner.typed_publisher):
            node.destroy_publisher(publisher)
        self.subscriptions.destroy()
