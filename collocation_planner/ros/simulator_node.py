"""``simulator_node``: the world the planner plans in (node name ``vehicle_simulator``).
Its topic names are relative, as the planner's are: the names below are those of the default
namespace; under ``--ros-args -r __ns:=/fleet_a`` every one of them is under ``/fleet_a``.

Glue around the ROS-free :class:`~collocation_planner.runtime.world.World`: it publishes each
vehicle's ``/<vehicle>/pose`` at ``rate`` Hz, ``/obstacles`` (latched markers, where the
obstacles stand at mission time 0) and ``/obstacle_states``
(``collocation_planner_msgs/ObstacleArray``: where they are now, with their velocities; at
every tick while one moves, markers of those on ``~/moving_obstacles``), replays every
``/<vehicle>/steering`` stream (heard live, or latched if at most :data:`FRESH_STREAM_AGE` s
old) at ``time_scale`` x real time, and when a replay ends publishes
``/<vehicle>/simulated_path`` and ``~/report`` (String JSON, latched; see
:meth:`World.report <collocation_planner.runtime.world.World.report>`; the same typed on
``~/replay_report``, ``collocation_planner_msgs/SimulatorReport``), again when a replay's
``/<vehicle>/plan`` comes after the replay ended (``plan_matched`` turns true). It follows
``/obstacles`` and ``/goal_pose`` too, so the report checks against the world as it is now.
``~/reset`` (std_srvs/Trigger) puts every vehicle back at its start pose. About once a second
it publishes ``/diagnostics`` (the replays running, the streams it did not replay).

Poses keep their rate whatever the streams: the pose timer has an executor thread of its
own, a stream is checked and integrated whole on another (:meth:`World.prepare
<collocation_planner.runtime.world.World.prepare>`) and only then replaces the vehicle's
replay, so a tick only hands out samples; the steering readers keep just the newest stream
per vehicle (:data:`~.qos.LATEST`), so a burst of streams never queues.
"""

from __future__ import annotations

import json
import queue
import threading
import time
import traceback
from collections import deque
from functools import partial
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from collocation_planner.problem.scenario import OBSTACLE_AXES, Circle
from collocation_planner.runtime.inputs import Throttle, brief, obstacle_store
from collocation_planner.runtime.world import Disturbance, ReplayError, World
from collocation_planner_msgs.msg import ObstacleArray, SimulatorReport

from .conversions import (
    ConversionError,
    apply_markers,
    goal_from_msg,
    obstacle_array,
    obstacle_markers,
    path_to_arrays,
    pose_to_msg,
    samples_to_path,
    stamp_from_nanoseconds,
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
from .qos import LATCHED, LATEST, subscribe_latched_and_live
from .report_messages import report_message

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
        #: Reports to publish: (vehicle names, with their simulated paths?), None to stop.
        self._due: queue.Queue[tuple[list[str], bool] | None] = queue.Queue()
        self._reporter = threading.Thread(target=self._publish_reports, name="reports",
                                          daemon=True)
        self._names = scenario.vehicle_names

        self._pose_publishers = {
            name: self.create_publisher(PoseStamped, f"{name}/pose", 10) for name in self._names
        }
        self._path_publishers = {
            name: self.create_publisher(Path, f"{name}/simulated_path", LATCHED)
            for name in self._names
        }
        self._obstacle_publisher = self.create_publisher(MarkerArray, "obstacles", LATCHED)
        # Where the obstacles are now, with their velocities, for planners (at every tick
        # while any moves); RViz gets the same as markers in namespace "moving".
        self._states_publisher = self.create_publisher(ObstacleArray, "obstacle_states",
                                                       LATCHED)
        self._moving_publisher = self.create_publisher(MarkerArray, "~/moving_obstacles",
                                                       LATCHED)
        self._report_publisher = self.create_publisher(String, "~/report", LATCHED)
        self._typed_report_publisher = self.create_publisher(SimulatorReport,
                                                             "~/replay_report", LATCHED)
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
        self._reporter.start()
        self._diagnostics_timer = self.create_timer(DIAGNOSTICS_PERIOD,
                                                    self._locked(self._publish_health))
        self._publish_obstacles()
        self.get_logger().info(
            f"world: vehicles {list(self._names)}, {len(scenario.obstacles)} obstacles; poses "
            f"at {self._values['rate']} Hz, replays at {self._values['time_scale']} x real time"
        )

    def close(self) -> None:
        """Publish the reports still due, then stop their thread."""
        self._due.put(None)
        self._reporter.join(5.0)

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
        scenario = scenario_of(self._values)
        world = self._world
        world.scenario = scenario
        for name, start in zip(scenario.vehicle_names, scenario.starts):
            world.tracks[name].start = start
        if changed & {f"obstacles.{axis}" for axis in OBSTACLE_AXES}:
            world.obstacles = obstacle_store(scenario.obstacles)
            self._publish_obstacles()
        if changed & {"goal.x", "goal.y", "goal.radius"}:
            world.goal = scenario.goal if changed & {"goal.x", "goal.y"} else Circle(
                world.goal.x, world.goal.y, scenario.goal.radius)
        if "rate" in changed:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self._pose_timer()
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

    def _publish_obstacles(self) -> None:
        """The obstacle world as markers (where they stand at mission time 0) and as typed
        obstacle states (where they are now)."""
        frame, stamp = self._world.scenario.frame_id, self._now()
        self._obstacle_publisher.publish(obstacle_markers(self._world.obstacles, frame, stamp))
        self._publish_states(frame, stamp)

    def _publish_states(self, frame: str, stamp: Any) -> None:
        now = self._world.obstacles_at(self._world.time)
        self._states_publisher.publish(obstacle_array(now, frame, stamp))
        moving = {("moving", i): circle for i, ((_, _), circle)
                  in enumerate(sorted(now.items())) if circle.moving}
        self._moving_publisher.publish(obstacle_markers(moving, frame, stamp))

    # -- the clock -----------------------------------------------------------------------------

    def _tick(self) -> None:
        wall = time.monotonic()
        try:
            ended = self._world.advance((wall - self._last_wall) * self._values["time_scale"])
        except ReplayError as error:
            self.get_logger().error(f"replay dropped: {error}")
            ended = error.ended
        self._last_wall = wall
        stamp = self._now()
        frame = self._world.scenario.frame_id
        for name, publisher in self._pose_publishers.items():
            publisher.publish(pose_to_msg(self._world.measured_pose(name), frame, stamp))
        if any(circle.moving for circle in self._world.obstacles.values()):
            self._publish_states(frame, stamp)
        if ended:
            self._report_due(ended, with_paths=True)

    def _report_due(self, names: list[str], with_paths: bool) -> None:
        """Have the report (and, ``with_paths``, the finished replays' simulated paths) of
        ``names`` published on the reports thread: over a long, dense replay they take a
        good part of a second, which the pose timer must not wait for. Holds the lock."""
        self._due.put((list(names), with_paths))

    def _publish_reports(self) -> None:
        """The reports thread: what :meth:`_report_due` asked for, from a snapshot of the
        world taken under the lock and read without it, until :meth:`close`."""
        while True:
            due = [self._due.get()]
            while not self._due.empty():
                due.append(self._due.get())
            stop = None in due
            jobs = [job for job in due if job is not None]
            if jobs:
                with self._lock:
                    world = self._world.snapshot()
                try:
                    self._publish_snapshot(world, jobs)
                except Exception:  # a report that fails must not end the reports
                    self.get_logger().error("report failed:\n" + traceback.format_exc())
            if stop:
                return

    def _publish_snapshot(self, world: World, due: list[tuple[list[str], bool]]) -> None:
        frame = world.scenario.frame_id
        for names, with_paths in due:
            for name in names if with_paths else ():
                replay = world.tracks[name].finished
                if replay is None:  # a reset came before this report's turn
                    continue
                t, x, y, yaw = replay.arrays()
                self._path_publishers[name].publish(samples_to_path(
                    t, x, y, yaw, frame, stamp_from_nanoseconds(replay.command.stamp_ns)))
        self._publish_report(world, [name for names, _ in due for name in names])

    def _publish_report(self, world: World, names: list[str]) -> None:
        """The report of every vehicle's last finished replay, logging those of ``names``."""
        report = world.report()
        self._report_publisher.publish(String(data=json.dumps(report)))
        self._typed_report_publisher.publish(report_message(report, self._now()))
        # A vehicle reset since its replay ended has nothing to report any more.
        for name in dict.fromkeys(n for n in names if n in report["vehicles"]):
            entry = report["vehicles"][name]
            self.get_logger().info(
                f"{name}: replay ended at {entry['final_pose']}, inside goal "
                f"{entry['inside_goal']}, clearance {entry['min_obstacle_clearance']}, "
                f"separation {entry['min_separation']}, deviation "
                f"{entry['max_plan_deviation']}"
            )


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
