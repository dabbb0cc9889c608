"""``simulator_node``: the world the planner plans in (node name ``vehicle_simulator``).
Its topic names are relative, as the planner's are: under ``--ros-args -r __ns:=/fleet_a``
every one of them is under ``/fleet_a``.

Glue around the ROS-free :class:`~collocation_planner.runtime.world.World`. It replays every
``<vehicle>/steering`` stream (heard live, or latched if at most :data:`FRESH_STREAM_AGE` s
old) at ``time_scale`` x real time, follows ``obstacles``, ``goal_pose`` and each
``<vehicle>/plan`` (so the report checks against the world as it is now and against the plan),
serves ``~/reset`` (std_srvs/Trigger: every vehicle back at its start pose) and publishes
``/diagnostics`` about once a second. What it publishes (poses at ``rate`` Hz, obstacles, the
simulated paths and the replay report, again when a replay's plan comes after it ended) is
listed in :mod:`.simulator_outputs`.

Poses keep their rate whatever the streams: the pose timer has an executor thread of its
own, a stream is checked and integrated whole on another (:meth:`World.prepare
<collocation_planner.runtime.world.World.prepare>`) and only then replaces the vehicle's
replay, reports are made on a thread of their own
(:class:`~collocation_planner.runtime.report_worker.ReportWorker`), and the steering readers
keep just the newest stream per vehicle (:data:`~.qos.LATEST`), so a burst never queues.
"""

from __future__ import annotations

import threading
import time
from collections import deque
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

from collocation_planner.runtime.inputs import Throttle, brief
from collocation_planner.runtime.report_worker import ReportWorker
from collocation_planner.runtime.world import Disturbance, ReplayError, World

from .conversions import (
    ConversionError,
    apply_markers,
    goal_from_msg,
    path_to_arrays,
    stamp_nanoseconds,
    stamp_to_seconds,
    steering_from_msg,
)
from .diagnostics import (
    DIAGNOSTICS_PERIOD,
    DIAGNOSTICS_TOPIC,
    SimulatorHealth,
    diagnostic_array,
    simulator_statuses,
)
from .main import run_node
from .params import (
    declare_node_parameters,
    guard_parameters,
    parameter_values,
    scenario_of,
)
from .qos import LATEST, subscribe_latched_and_live
from .simulator_outputs import SimulatorOutputs

__all__ = ["NODE_NAME", "SimulatorNode", "main"]

NODE_NAME = "vehicle_simulator"

#: A latched steering stream older than this [s] is history, not a command.
FRESH_STREAM_AGE = 5.0

#: "N obstacles now" at most this often [s] for the same N: a storm of DELETEALL arrays logs
#: a few lines, a new count is always logged.
OBSTACLE_LOG_PERIOD = 1.0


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
        self._world = World(scenario, Disturbance.from_parameters(self._values))
        #: Held by every callback while it reads or changes the world, briefly: integrating
        #: a stream happens outside it.
        self._lock = threading.Lock()
        self._clock_group = MutuallyExclusiveCallbackGroup()  # the pose timer, alone
        #: Reports to publish, each (vehicle names, with their simulated paths?).
        self._reports: ReportWorker[tuple[list[str], bool]] = ReportWorker(
            self._publish_reports,
            lambda text: self.get_logger().error(f"report failed:\n{text}"))
        self._names = scenario.vehicle_names

        self._out = SimulatorOutputs(self, self._names)
        #: (time [s, monotonic], topic, why) of the steering streams not replayed.
        self._refused: deque[tuple[float, str, str]] = deque(maxlen=32)
        self._diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._kept = []
        for name in self._names:
            # Live streams always; a latched one only if it is fresh, i.e. published just
            # before we matched the planner (never an old plan replayed after a restart).
            self._kept += subscribe_latched_and_live(
                self, JointTrajectory, f"{name}/steering", partial(self._on_steering, name),
                # A group per vehicle: one vehicle's streams never wait for another's.
                callback_group=MutuallyExclusiveCallbackGroup(),
                accept_latched=partial(self._fresh, name), live=LATEST,
            )
            self._kept += subscribe_latched_and_live(
                self, Path, f"{name}/plan", self._locked(partial(self._on_plan, name))
            )
        self._kept += subscribe_latched_and_live(self, MarkerArray, "obstacles",
                                                 self._locked(self._on_obstacles))
        self._kept += subscribe_latched_and_live(self, PoseStamped, "goal_pose",
                                                 self._locked(self._on_goal))
        self._reset_service = self.create_service(Trigger, "~/reset", self._locked(self._on_reset))
        guard_parameters(self, lambda: self._values, self._locked(self._apply_parameters))

        self._last_wall = time.monotonic()
        self._timer = self._pose_timer()
        self._reports.start()
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD,
                                                    self._locked(self._publish_health))
        self._publish_obstacles()
        self.get_logger().info(
            f"world: vehicles {list(self._names)}, {len(scenario.obstacles)} obstacles; poses "
            f"at {self._values['rate']} Hz, replays at {self._values['time_scale']} x real time"
        )

    def close(self) -> None:
        """Publish the reports still due, then stop their thread."""
        self._reports.close()

    def _pose_timer(self) -> Any:
        return self.create_timer(1.0 / self._values["rate"], self._locked(self._tick),
                                 callback_group=self._clock_group)

    def _locked(self, callback: Any) -> Any:
        """``callback`` holding the world's lock."""
        def locked(*args: Any) -> Any:
            with self._lock:
                return callback(*args)
        return locked

    def _now(self) -> Any:
        return self.get_clock().now().to_msg()

    def _fresh(self, name: str, msg: JointTrajectory) -> bool:
        age = stamp_to_seconds(self._now()) - stamp_to_seconds(msg.header.stamp)
        if 0.0 <= age <= FRESH_STREAM_AGE:
            return True
        self._refused.append((time.monotonic(), self.resolve_topic_name(f"{name}/steering"),
                              f"a latched stream {age:.1f} s old (history, not a command: "
                              f"older than {FRESH_STREAM_AGE:g} s); plan again to drive"))
        return False

    def _publish_health(self) -> None:
        name = self.get_fully_qualified_name()
        health = SimulatorHealth(
            node=name, refused_streams=list(self._refused), now=time.monotonic(),
            replaying=[n for n, track in self._world.tracks.items() if track.replay])
        self._diagnostics.publish(diagnostic_array(simulator_statuses(health), self._now(),
                                                   name))

    # -- inputs --------------------------------------------------------------------------------

    def _on_steering(self, name: str, msg: JointTrajectory) -> None:
        try:
            command = steering_from_msg(
                msg, self.resolve_topic_name(f"{name}/steering"),
                self._world.scenario.limits(name).max_steering
            )
        except ConversionError as error:
            self.get_logger().error(f"rejected steering stream for '{name}': {error}")
            self._refused.append((time.monotonic(),
                                  self.resolve_topic_name(f"{name}/steering"), str(error)))
            return
        with self._lock:
            start = self._world.prepare(name, command, time.monotonic())
        try:
            replay = start.replay()
        except Exception as error:  # the world goes on; this vehicle keeps its replay
            self.get_logger().error(f"{name}: steering stream dropped, its replay could not "
                                    f"be integrated: {type(error).__name__}: {error}")
            return
        with self._lock:
            replacing = self._world.tracks[name].replay is not None
            if not self._world.install(name, replay):
                self.get_logger().info(f"{name}: a reset came while the stream was being "
                                       "integrated; it is dropped")
                return
        self.get_logger().info(
            f"{name}: {'replacing the running replay with ' if replacing else ''}"
            f"{len(command.times)} steering points over {command.duration:.2f} s from "
            f"({replay.start.x:.3f}, {replay.start.y:.3f}, {replay.start.yaw:.3f})"
        )

    def _on_plan(self, name: str, msg: Path) -> None:
        if not msg.poses:
            return
        try:
            t, x, y, _ = path_to_arrays(msg)
        except ConversionError as error:
            self.get_logger().warning(f"{self.resolve_topic_name(f'{name}/plan')} ignored: "
                                      f"{error}")
            return
        if self._world.add_plan(name, stamp_nanoseconds(msg.header.stamp), t, x, y):
            # The replay ended before its plan came (at a high time_scale a stall of a few
            # tenths of a second is a whole replay): report it again, now against the plan.
            self.get_logger().info(f"{name}: the plan came after its replay ended; "
                                   "the report compares them now")
            self._report_due([name], with_paths=False)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        update = apply_markers(self._world.obstacles, msg)
        self._world.obstacles = update.obstacles
        for text in brief(update.rejected + update.ignored):
            self.get_logger().warning(f"{self.resolve_topic_name('obstacles')}: {text}")
        if self._obstacle_log.due(f"obstacles:{len(update.obstacles)}", time.monotonic()):
            self.get_logger().info(f"{self.resolve_topic_name('obstacles')}: "
                                   f"{len(update.obstacles)} obstacles now")

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal = goal_from_msg(msg, self._world.goal.radius,
                                 self.resolve_topic_name("goal_pose"))
        except ConversionError as error:
            self.get_logger().warning(f"rejected goal: {error}")
            return
        self._world.goal = goal
        self.get_logger().info(f"{self.resolve_topic_name('goal_pose')}: goal centre now "
                               f"({goal.x:.3f}, {goal.y:.3f})")

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self._world.reset()
        response.success = True
        response.message = "every vehicle is back at its start pose"
        self.get_logger().info(response.message)
        return response

    # -- parameters ----------------------------------------------------------------------------

    def _apply_parameters(self, parameters: list[Any]) -> None:
        changed = {p.name for p in parameters}
        self._values = parameter_values(self, self._rows)
        self._world.disturbance = Disturbance.from_parameters(self._values)
        if self._world.apply_scenario(scenario_of(self._values), changed):
            self._publish_obstacles()
        if "rate" in changed:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self._pose_timer()
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

    def _publish_obstacles(self) -> None:
        self._out.obstacles(self._world, self._now())

    # -- the clock -----------------------------------------------------------------------------

    def _tick(self) -> None:
        wall = time.monotonic()
        try:
            ended = self._world.advance((wall - self._last_wall) * self._values["time_scale"])
        except ReplayError as error:
            self.get_logger().error(f"replay dropped: {error}")
            ended = error.ended
        self._last_wall = wall
        self._out.poses(self._world, self._now())
        if ended:
            self._report_due(ended, with_paths=True)

    def _report_due(self, names: list[str], with_paths: bool) -> None:
        """Have the report (and, ``with_paths``, the finished replays' simulated paths) of
        ``names`` published on the reports thread: over a long, dense replay they take a
        good part of a second, which the pose timer must not wait for. Holds the lock."""
        self._reports.put((list(names), with_paths))

    def _publish_reports(self, due: list[tuple[list[str], bool]]) -> None:
        """On the reports thread: what :meth:`_report_due` asked for, from a snapshot of the
        world taken under the lock and read without it."""
        with self._lock:
            world = self._world.snapshot()
        self._out.replays_ended(world, due, self._now())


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
