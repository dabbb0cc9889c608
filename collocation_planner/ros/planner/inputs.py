"""The planner node's subscriptions: poses, obstacles (``obstacles`` markers, standing;
``obstacle_states`` typed, with velocities) and the goal pose, converted into the core's
:class:`~collocation_planner.runtime.inputs.PlannerInputs`.

Every topic name is relative, as Nav2's are: in the default namespace they are ``/<vehicle>/pose``,
``/obstacles``, ``/obstacle_states`` and ``/goal_pose``; under ``__ns:=/fleet_a`` they are
``/fleet_a/<vehicle>/pose`` and so on, and every log line and answer names the resolved topic.

Bad input is refused naming field and value, logged at most once per kind every
:data:`WARNING_PERIOD`, and kept for the next plan answer. A pose stamped more than
:data:`FUTURE_STAMP_TOLERANCE` in the future (a clock off, or a bogus stamp) is used as if it
had been stamped on arrival, with a warning: its latency would be meaningless.
"""

from __future__ import annotations

import re
import time
from functools import partial
from typing import Any

from geometry_msgs.msg import PoseStamped
from visualization_msgs.msg import MarkerArray

from collocation_planner.problem.parameters import MAX_OBSTACLES
from collocation_planner.runtime.inputs import (
    OBSTACLE_LOG_PERIOD,
    PlannerInputs,
    Throttle,
    brief,
)
from collocation_planner_msgs.msg import ObstacleArray

from ..conversions import (
    ConversionError,
    MarkerUpdate,
    apply_markers,
    apply_obstacle_array,
    goal_from_msg,
    pose_from_msg,
    stamp_to_seconds,
)
from ..qos import POSES, subscribe_latched_and_live

__all__ = ["FUTURE_STAMP_TOLERANCE", "PlannerSubscriptions"]

#: Repeated bad input of one kind is logged at most this often [s].
WARNING_PERIOD = 5.0
#: A pose stamped further than this in the future [s] has a bogus stamp.
FUTURE_STAMP_TOLERANCE = 1.0


class PlannerSubscriptions:
    """Subscribes ``node`` to the world topics and writes what it hears into ``inputs``.

    Args:
        node: the planner node (its logger, clock and graph).
        inputs: where heard values go.
        frame_id: a callable giving the planner's frame (a parameter that may change).
        callback_group: the group of the input callbacks.
    """

    def __init__(self, node: Any, inputs: PlannerInputs, frame_id: Any,
                 callback_group: Any) -> None:
        self._node = node
        self._inputs = inputs
        self._frame_id = frame_id
        self._names = inputs.vehicle_names
        self._every = Throttle(WARNING_PERIOD)
        self._once = Throttle(float("inf"))
        self._obstacle_log = Throttle(OBSTACLE_LOG_PERIOD)
        #: Relative name -> the name it resolves to in this node's namespace.
        self.topics = {relative: node.resolve_topic_name(relative) for relative in (
            *(f"{name}/pose" for name in self._names), "obstacles", "obstacle_states",
            "goal_pose")}
        self._pose_topic = re.compile(re.escape(node.resolve_topic_name("x")[:-1])
                                      + r"([^/]+)/pose")
        self._kept = [
            node.create_subscription(PoseStamped, f"{name}/pose", partial(self._on_pose, name),
                                     POSES, callback_group=callback_group)
            for name in self._names
        ]
        self._kept += subscribe_latched_and_live(node, MarkerArray, "obstacles",
                                                 self._on_obstacles, callback_group)
        self._kept += subscribe_latched_and_live(node, ObstacleArray, "obstacle_states",
                                                 self._on_obstacle_states, callback_group)
        self._typed_count: int | None = None
        self._kept += subscribe_latched_and_live(node, PoseStamped, "goal_pose",
                                                 self._on_goal, callback_group)

    def destroy(self) -> None:
        for subscription in self._kept:
            self._node.destroy_subscription(subscription)

    def _warn(self, throttle: Throttle, key: str, text: str) -> None:
        if throttle.due(key, time.monotonic()):
            self._node.get_logger().warning(text)

    def _frame_check(self, source: str, frame_id: str) -> None:
        frame = self._frame_id()
        if frame_id and frame_id != frame:
            self._warn(self._once, f"frame:{source}", f"{source} is in frame '{frame_id}', the "
                       f"planner works in '{frame}'; used as is (no transform)")

    def _on_pose(self, name: str, msg: PoseStamped) -> None:
        source = self.topics[f"{name}/pose"]
        try:
            pose = pose_from_msg(msg, source)
        except ConversionError as error:
            self._inputs.reject(source, [str(error)])
            self._warn(self._every, f"pose:{error.field}",
                       f"rejected a pose of vehicle '{name}': {error}")
            return
        self._frame_check(source, msg.header.frame_id)
        latency = None
        if msg.header.stamp.sec or msg.header.stamp.nanosec:
            latency = (stamp_to_seconds(self._node.get_clock().now().to_msg())
                       - stamp_to_seconds(msg.header.stamp))
            if latency < -FUTURE_STAMP_TOLERANCE:
                self._warn(self._every, f"future:{name}", f"a pose of vehicle '{name}' is "
                           f"stamped {-latency:.3g} s in the future; used as if stamped now")
                latency = None
        self._inputs.record_pose(name, pose, time.monotonic(), latency)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        update = self._inputs.update_obstacles(lambda store: apply_markers(store, msg))
        source = self.topics["obstacles"]
        self._heard_obstacles(source, update)
        count = len(update.obstacles)
        if count <= MAX_OBSTACLES and self._obstacle_log.due(f"obstacles:{count}",
                                                              time.monotonic()):
            self._node.get_logger().info(f"{source}: {count} obstacles now")

    def _on_obstacle_states(self, msg: ObstacleArray) -> None:
        """Typed obstacles (a simulator publishes them at its rate while they move): logged
        when their count changes, not per message."""
        update = self._inputs.update_obstacles(lambda store: apply_obstacle_array(store, msg))
        source = self.topics["obstacle_states"]
        self._heard_obstacles(source, update)
        count = len(update.obstacles)
        if count != self._typed_count and count <= MAX_OBSTACLES:
            self._node.get_logger().info(f"{source}: {count} obstacles now")
        self._typed_count = count

    def _heard_obstacles(self, source: str, update: MarkerUpdate) -> None:
        self._inputs.reject(source, update.rejected + update.ignored)
        for text in brief(update.rejected):
            self._node.get_logger().warning(f"rejected obstacle {text}")
        for text in brief(update.ignored):
            self._node.get_logger().warning(f"{source}: {text}")
        for frame in update.frames:
            self._frame_check(source, frame)
        count = len(update.obstacles)
        if count > MAX_OBSTACLES:
            self._node.get_logger().warning(
                f"{source}: {count} obstacles now, more than the {MAX_OBSTACLES} the planner "
                "can plan around; plan calls are refused until some are deleted")

    def _on_goal(self, msg: PoseStamped) -> None:
        source = self.topics["goal_pose"]
        try:
            goal = goal_from_msg(msg, 1.0, source)  # the radius stays the parameter's
        except ConversionError as error:
            self._inputs.reject(source, [str(error)])
            self._node.get_logger().warning(f"rejected goal: {error}")
            return
        self._frame_check(source, msg.header.frame_id)
        self._inputs.set_goal((goal.x, goal.y))
        self._node.get_logger().info(f"{source}: goal centre now ({goal.x:.3f}, {goal.y:.3f})")

    def scan_graph(self) -> None:
        """Warn once about another node of this node's name (ROS does not: both would answer
        every call and publish every plan), and once per name about pose topics of vehicles
        the scenario does not have."""
        node = self._node
        twins = [n for n, ns in node.get_node_names_and_namespaces()
                 if n == node.get_name() and ns == node.get_namespace()]
        if len(twins) > 1:
            self._warn(self._once, "twin", f"{len(twins)} nodes are named "
                       f"{node.get_fully_qualified_name()}: every call is answered by each of "
                       "them and the simulator follows whichever plan came last; start one")
        for topic, types in self._node.get_topic_names_and_types():
            match = self._pose_topic.fullmatch(topic)
            if match and match.group(1) not in self._names and (
                    "geometry_msgs/msg/PoseStamped" in types):
                self._warn(self._once, f"unknown:{match.group(1)}", f"ignoring {topic}: vehicle "
                           f"'{match.group(1)}' is not one of {list(self._names)}")
