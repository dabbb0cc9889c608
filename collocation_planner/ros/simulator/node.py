"""``simulator_node``: the world the planner plans in (node name ``vehicle_simulator``).
Its topic names are relative, as the planner's are: under ``--ros-args -r __ns:=/fleet_a``
every one of them is under ``/fleet_a``.

Glue around the ROS-free :class:`~collocation_planner.runtime.simulator.Simulator`, which
holds every rule. It replays every ``<vehicle>/steering`` stream (heard live, or latched if
at most :data:`~collocation_planner.runtime.simulator.FRESH_STREAM_AGE` s old) at
``time_scale`` x real time, follows ``obstacles``, ``goal_pose`` and each ``<vehicle>/plan``
(so the report checks against the world as it is now and against the plan), serves
``~/reset`` (std_srvs/Trigger: every vehicle back at its start pose) and publishes
``/diagnostics`` about once a second. What it publishes (poses at ``rate`` Hz, obstacles, the
simulated paths and the replay report) is listed in :mod:`.outputs`.

Poses keep their rate whatever the streams: the pose timer has an executor thread of its own,
each vehicle's streams another, and the steering readers keep just the newest stream per
vehicle (:data:`~..qos.LATEST`), so a burst never queues.
"""

from __future__ import annotations

import time
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from collocation_planner.runtime.inputs import OBSTACLE_LOG_PERIOD, Throttle, brief
from collocation_planner.runtime.simulator import (
    DROPPED_BY_INTEGRATION,
    DROPPED_BY_RESET,
    Simulator,
)
from collocation_planner.runtime.world import Disturbance, World

from ..conversions import (
    ConversionError,
    apply_markers,
    goal_from_msg,
    path_to_arrays,
    stamp_nanoseconds,
    stamp_to_seconds,
    steering_from_msg,
)
from ..diagnostics import (
    DIAGNOSTICS_PERIOD,
    DIAGNOSTICS_TOPIC,
    SimulatorHealth,
    diagnostic_array,
    simulator_statuses,
)
from ..main import run_node
from ..params import (
    declare_node_parameters,
    guard_parameters,
    parameter_values,
    scenario_of,
)
from ..qos import LATEST, subscribe_latched_and_live
from .outputs import SimulatorOutputs

__all__ = ["NODE_NAME", "SimulatorNode", "main"]

NODE_NAME = "vehicle_simulator"


class SimulatorNode(Node):
    """The simulator node; see the module docstring for its interfaces.

    Raises (from the constructor):
        ScenarioError, InvalidParameterTypeException, InvalidParameterValueException: the
            parameters are invalid (the message names parameter and value).
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._rows, self._values, scenario = declare_node_parameters(self, "simulator")
        self._obstacle_log = Throttle(OBSTACLE_LOG_PERIOD)
        self._out = SimulatorOutputs(self, scenario.vehicle_names)
        self._sim = Simulator(
            World(scenario, Disturbance.from_parameters(self._values)),
            lambda world, due: self._out.replays_ended(world, due, self._now()),
            lambda text: self.get_logger().error(f"report failed:\n{text}"), time.monotonic)
        self._world = self._sim.world
        locked = self._sim.locked
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._kept = []
        for name in scenario.vehicle_names:
            # Live streams always; a latched one only if it is fresh, i.e. published just
            # before we matched the planner (never an old plan replayed after a restart).
            self._kept += subscribe_latched_and_live(
                self, JointTrajectory, f"{name}/steering", partial(self._on_steering, name),
                # A group per vehicle: one vehicle's streams never wait for another's.
                callback_group=MutuallyExclusiveCallbackGroup(),
                accept_latched=partial(self._fresh, name), live=LATEST,
            )
            self._kept += subscribe_latched_and_live(
                self, Path, f"{name}/plan", locked(partial(self._on_plan, name)))
        self._kept += subscribe_latched_and_live(self, MarkerArray, "obstacles",
                                                 locked(self._on_obstacles))
        self._kept += subscribe_latched_and_live(self, PoseStamped, "goal_pose",
                                                 locked(self._on_goal))
        self._reset_service = self.create_service(Trigger, "~/reset", locked(self._on_reset))
        guard_parameters(self, lambda: self._values, locked(self._apply_parameters))

        self._clock_group = MutuallyExclusiveCallbackGroup()  # the pose timer, alone
        self._timer = self._pose_timer()
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD,
                                                    locked(self._publish_health))
        self._out.obstacles(self._world, self._now())
        self.get_logger().info(
            f"world: vehicles {list(scenario.vehicle_names)}, {len(scenario.obstacles)} "
            f"obstacles; poses at {self._values['rate']} Hz, replays at "
            f"{self._values['time_scale']} x real time")

    def close(self) -> None:
        """Publish the reports still due, then stop their thread."""
        self._sim.close()

    def _pose_timer(self) -> Any:
        return self.create_timer(1.0 / self._values["rate"], self._sim.locked(self._tick),
                                 callback_group=self._clock_group)

    def _now(self) -> Any:
        return self.get_clock().now().to_msg()

    def _steering_topic(self, name: str) -> str:
        return self.resolve_topic_name(f"{name}/steering")

    def _fresh(self, name: str, msg: JointTrajectory) -> bool:
        age = stamp_to_seconds(self._now()) - stamp_to_seconds(msg.header.stamp)
        return self._sim.latched_is_fresh(self._steering_topic(name), age)

    def _publish_health(self) -> None:
        name = self.get_fully_qualified_name()
        health = SimulatorHealth(node=name, refused_streams=list(self._sim.refused),
                                 now=time.monotonic(), replaying=self._sim.replaying())
        self._diagnostics.publish(diagnostic_array(simulator_statuses(health), self._now(),
                                                   name))

    # -- inputs --------------------------------------------------------------------------------

    def _on_steering(self, name: str, msg: JointTrajectory) -> None:
        topic = self._steering_topic(name)
        try:
            command = steering_from_msg(msg, topic,
                                        self._world.scenario.limits(name).max_steering)
        except ConversionError as error:
            self.get_logger().error(f"rejected steering stream for '{name}': {error}")
            self._sim.refuse(topic, str(error))
            return
        driven = self._sim.drive(name, command)
        if driven.dropped == DROPPED_BY_INTEGRATION:
            self.get_logger().error(
                f"{name}: steering stream dropped, its replay could not be integrated: "
                f"{type(driven.error).__name__}: {driven.error}")
        elif driven.dropped == DROPPED_BY_RESET:
            self.get_logger().info(f"{name}: a reset came while the stream was being "
                                   "integrated; it is dropped")
        else:
            start = driven.replay.start
            self.get_logger().info(
                f"{name}: {'replacing the running replay with ' if driven.replacing else ''}"
                f"{len(command.times)} steering points over {command.duration:.2f} s from "
                f"({start.x:.3f}, {start.y:.3f}, {start.yaw:.3f})")

    def _on_plan(self, name: str, msg: Path) -> None:
        if not msg.poses:
            return
        try:
            t, x, y, _ = path_to_arrays(msg)
        except ConversionError as error:
            self.get_logger().warning(f"{self.resolve_topic_name(f'{name}/plan')} ignored: "
                                      f"{error}")
            return
        # At a high time_scale a stall of a few tenths of a second is a whole replay.
        if self._sim.add_plan(name, stamp_nanoseconds(msg.header.stamp), t, x, y):
            self.get_logger().info(f"{name}: the plan came after its replay ended; "
                                   "the report compares them now")

    def _on_obstacles(self, msg: MarkerArray) -> None:
        update = apply_markers(self._world.obstacles, msg)
        self._world.obstacles = update.obstacles
        topic = self.resolve_topic_name("obstacles")
        for text in brief(update.rejected + update.ignored):
            self.get_logger().warning(f"{topic}: {text}")
        if self._obstacle_log.due(f"obstacles:{len(update.obstacles)}", time.monotonic()):
            self.get_logger().info(f"{topic}: {len(update.obstacles)} obstacles now")

    def _on_goal(self, msg: PoseStamped) -> None:
        topic = self.resolve_topic_name("goal_pose")
        try:
            goal = goal_from_msg(msg, self._world.goal.radius, topic)
        except ConversionError as error:
            self.get_logger().warning(f"rejected goal: {error}")
            return
        self._world.goal = goal
        self.get_logger().info(f"{topic}: goal centre now ({goal.x:.3f}, {goal.y:.3f})")

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self._world.reset()
        response.success = True
        response.message = "every vehicle is back at its start pose"
        self.get_logger().info(response.message)
        return response

    def _apply_parameters(self, parameters: list[Any]) -> None:
        changed = {p.name for p in parameters}
        self._values = parameter_values(self, self._rows)
        self._world.disturbance = Disturbance.from_parameters(self._values)
        if self._world.apply_scenario(scenario_of(self._values), changed):
            self._out.obstacles(self._world, self._now())
        if "rate" in changed:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self._pose_timer()
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

    # -- the clock -----------------------------------------------------------------------------

    def _tick(self) -> None:
        failed = self._sim.tick(self._values["time_scale"])
        if failed is not None:
            self.get_logger().error(f"replay dropped: {failed}")
        self._out.poses(self._world, self._now())


def main(args: list[str] | None = None) -> int:
    """``ros2 run collocation_planner simulator_node --ros-args --params-file SCENARIO.yaml``.

    Returns:
        0 after a normal shutdown (SIGINT or SIGTERM included), 2 when the parameters are
        invalid.
    """
    # Threads for the pose timer, streams being integrated, everything else (a node of many
    # vehicles takes more streams at once: the pose timer still gets the GIL every 5 ms).
    return run_node(args, NODE_NAME, SimulatorNode, lambda: MultiThreadedExecutor(num_threads=6))


if __name__ == "__main__":
    raise SystemExit(main())
