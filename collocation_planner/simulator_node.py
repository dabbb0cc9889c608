"""``simulator_node``: the world the planner plans in (node name ``vehicle_simulator``).

It publishes each vehicle's ``/<vehicle>/pose`` at ``rate`` Hz (the scenario's start pose, the
moving pose during a replay, the final pose after it) and ``/obstacles`` (latched). A
``/<vehicle>/steering`` stream (heard live, or latched if at most :data:`FRESH_STREAM_AGE` s old)
is replayed by integrating the kinematics with
:func:`~collocation_planner.simulate.integrate_steering`, the same integrator and the same
linear steering interpolation the planner's checks use, at ``time_scale`` x real time. A new
stream for a vehicle replaces the one it is following, from where the vehicle is.

Streams that share a header stamp (one plan's streams, published a few milliseconds apart)
start at the same simulated instant, however large ``time_scale`` is: a stream that arrives
within :data:`GROUP_WINDOW` s (wall) after another vehicle's stream with the same stamp
starts at that stream's start and catches up.

When a replay ends the node publishes ``/<vehicle>/simulated_path`` (latched) and
``~/report`` (String JSON, latched) with, for every vehicle that finished a replay, its final
pose, whether it is inside the goal circle (within the core's ``GOAL_TOLERANCE``, the
integrator's own error), its minimum obstacle clearance, its minimum
separation to the other vehicles (over its replay, the others wherever they were then) and its
largest distance from its ``/<vehicle>/plan`` at the same time from the plan start (the plan
whose stamp equals the stream's). It follows ``/obstacles`` and ``/goal_pose`` too, so the
report checks against the world as it is now. ``~/reset`` (std_srvs/Trigger) puts every
vehicle back at its start pose.
"""

from __future__ import annotations

import json
import math
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from .conversions import (
    ConversionError,
    SteeringCommand,
    apply_markers,
    brief,
    goal_from_msg,
    obstacle_markers,
    obstacle_store,
    obstacles_from_store,
    path_to_arrays,
    pose_to_msg,
    samples_to_path,
    stamp_to_seconds,
    steering_from_msg,
)
from .ros_params import (
    LATCHED,
    declare_parameters,
    guard_parameters,
    parameter_values,
    run_node,
    scenario_descriptors,
    subscribe_latched_and_live,
)
from .scenario import (
    PARAMETER_DEFAULTS,
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    VehicleParams,
    scenario_from_parameters,
)
from .simulate import GOAL_TOLERANCE, integrate_steering

__all__ = ["NODE_NAME", "Replay", "ReplayError", "SimulatorNode", "World", "main"]

NODE_NAME = "vehicle_simulator"

#: Streams with equal stamps arriving within this wall time [s] start together.
GROUP_WINDOW = 1.0

#: A latched steering stream older than this [s] is history, not a command.
FRESH_STREAM_AGE = 5.0

#: Report samples per steering interval (as the planner's own simulation check).
SAMPLES_PER_INTERVAL = 20

SIMULATOR_DEFAULTS: dict[str, Any] = {"rate": 10.0, "time_scale": 1.0}


def _stamp_key(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _pose_dict(x: float, y: float, yaw: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "yaw": float(math.remainder(yaw, math.tau))}


def _number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


# ---------------------------------------------------------------------------------------------
# The simulated world (no ROS node machinery)
# ---------------------------------------------------------------------------------------------


class ReplayError(RuntimeError):
    """Some replays could not be integrated (see :meth:`World.advance`).

    Attributes:
        ended: vehicles whose replay ended normally in the same step.
    """

    def __init__(self, ended: list[str], failures: list[str]) -> None:
        self.ended = ended
        super().__init__("; ".join(failures))


class Replay:
    """One vehicle following one steering stream, integrated as simulated time advances.

    Args:
        command: the validated stream (times from 0 [s], steering [rad]).
        start: the pose at the stream's time 0.
        t0: simulated time of the stream's time 0 [s].
        vehicle: speed and wheelbase.
        created: wall time the stream arrived [s] (for grouping).
    """

    def __init__(
        self, command: SteeringCommand, start: Pose, t0: float, vehicle: VehicleParams,
        created: float,
    ) -> None:
        self.command = command
        self.stamp_key = _stamp_key(command.stamp)
        self.start = start
        self.t0 = t0
        self.vehicle = vehicle
        self.created = created
        times = command.times
        fractions = np.arange(SAMPLES_PER_INTERVAL) / SAMPLES_PER_INTERVAL
        inner = times[:-1, None] + np.diff(times)[:, None] * fractions[None, :]
        self._grid = np.append(inner.ravel(), times[-1])
        self.elapsed = 0.0
        self._state = Pose(start.x, start.y, start.yaw)
        self.t = [0.0]
        self.x = [start.x]
        self.y = [start.y]
        self.yaw = [start.yaw]

    @property
    def duration(self) -> float:
        return self.command.duration

    @property
    def done(self) -> bool:
        return self.elapsed >= self.duration

    def advance(self, until: float) -> None:
        """Integrate on to ``until`` [s of stream time] (at most the stream's end)."""
        a, b = self.elapsed, min(until, self.duration)
        if b <= a:
            return
        times, steering = self.command.times, self.command.steering
        # Integrate [a, b] under the same linear steering: the stream's nodes inside it plus
        # both ends (linear interpolation of a linear function is exact).
        nodes = np.concatenate(([a], times[(times > a) & (times < b)], [b]))
        samples = np.append(self._grid[(self._grid > a) & (self._grid < b)], b)
        x, y, yaw = integrate_steering(
            self._state, nodes, np.interp(nodes, times, steering), self.vehicle, samples
        )
        self.t += samples.tolist()
        self.x += x.tolist()
        self.y += y.tolist()
        self.yaw += yaw.tolist()
        self._state = Pose(float(x[-1]), float(y[-1]), float(yaw[-1]))
        self.elapsed = b

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Samples so far: stream time [s], x [m], y [m], yaw [rad]."""
        return np.array(self.t), np.array(self.x), np.array(self.y), np.array(self.yaw)


@dataclass
class Track:
    """One vehicle: where it has been (simulated time, pose) and what it is following."""

    name: str
    start: Pose
    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    replay: Replay | None = None
    #: The last replay that ran to its end (the one the report describes).
    finished: Replay | None = None

    def reset(self, time_now: float) -> None:
        self.t, self.x, self.y, self.yaw = [time_now], [self.start.x], [self.start.y], [
            self.start.yaw]
        self.replay = None
        self.finished = None

    def pose_at(self, t: float) -> Pose:
        """The pose at simulated time ``t`` (held before the first and after the last)."""
        if not self.t:
            return self.start
        return Pose(
            float(np.interp(t, self.t, self.x)),
            float(np.interp(t, self.t, self.y)),
            float(np.interp(t, self.t, self.yaw)),
        )

    def positions_at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.interp(times, self.t, self.x), np.interp(times, self.t, self.y)

    def restart_at(self, t: float) -> Pose:
        """Forget everything after ``t`` (a new stream starts there); the pose at ``t``."""
        pose = self.pose_at(t)
        keep = int(np.searchsorted(self.t, t, side="right"))
        del self.t[keep:], self.x[keep:], self.y[keep:], self.yaw[keep:]
        self.t.append(t)
        self.x.append(pose.x)
        self.y.append(pose.y)
        self.yaw.append(pose.yaw)
        return pose

    def record(self, replay: Replay, first: int) -> None:
        """Append the replay's samples from index ``first`` on to the history."""
        self.t += [replay.t0 + s for s in replay.t[first:]]
        self.x += replay.x[first:]
        self.y += replay.y[first:]
        self.yaw += replay.yaw[first:]


class World:
    """The simulated vehicles, obstacles and goal, advanced by simulated time.

    Args:
        scenario: start poses, vehicle limits, obstacles, goal, separation settings.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.time = 0.0
        self.obstacles = obstacle_store(scenario.obstacles)
        self.goal = scenario.goal
        self.tracks = {
            name: Track(name, start) for name, start in zip(scenario.vehicle_names,
                                                             scenario.starts)
        }
        for track in self.tracks.values():
            track.reset(self.time)
        #: Planned paths per vehicle, keyed by stamp: t from the plan start [s], x, y.
        self.plans: dict[str, OrderedDict[int, tuple[np.ndarray, ...]]] = {
            name: OrderedDict() for name in self.tracks
        }

    def reset(self) -> None:
        for track in self.tracks.values():
            track.reset(self.time)

    def add_plan(self, name: str, stamp_key: int, t: np.ndarray, x: np.ndarray,
                 y: np.ndarray) -> None:
        plans = self.plans[name]
        plans[stamp_key] = (t, x, y)
        while len(plans) > 8:
            plans.popitem(last=False)

    def start(self, name: str, command: SteeringCommand, wall: float) -> Replay:
        """Begin replaying ``command`` for vehicle ``name``; returns the new replay."""
        key = _stamp_key(command.stamp)
        t0 = self.time
        for other in self.tracks.values():
            candidate = other.replay or other.finished
            if (other.name != name and candidate is not None and candidate.stamp_key == key
                    and wall - candidate.created <= GROUP_WINDOW):
                t0 = min(candidate.t0, self.time)
                break
        track = self.tracks[name]
        start = track.restart_at(t0)
        track.replay = Replay(command, start, t0, self.scenario.vehicle, wall)
        return track.replay

    def advance(self, dt: float) -> list[str]:
        """Move simulated time on by ``dt`` [s]; returns the vehicles whose replay ended.

        Raises:
            ReplayError: integrating a vehicle failed; that replay is dropped (the vehicle
                stays where it was), the others have advanced.
        """
        self.time += max(dt, 0.0)
        ended = []
        failed = []
        for track in self.tracks.values():
            replay = track.replay
            if replay is None:
                continue
            first = len(replay.t)
            try:
                replay.advance(self.time - replay.t0)
            except Exception as error:  # the world goes on for the other vehicles
                track.replay = None
                failed.append(f"{track.name}: {type(error).__name__}: {error}\n"
                              + traceback.format_exc())
                continue
            track.record(replay, first)
            if replay.done:
                track.finished = replay
                track.replay = None
                ended.append(track.name)
        if failed:
            raise ReplayError(ended, failed)
        return ended

    def pose(self, name: str) -> Pose:
        return self.tracks[name].pose_at(self.time)

    def vehicle_report(self, name: str) -> dict[str, Any] | None:
        track = self.tracks[name]
        replay = track.finished
        if replay is None:
            return None
        t_rel, x, y, yaw = replay.arrays()
        times = replay.t0 + t_rel
        goal = self.goal
        goal_distance = math.hypot(x[-1] - goal.x, y[-1] - goal.y)
        clearance = math.inf
        for circle in obstacles_from_store(self.obstacles):
            distance = np.hypot(x - circle.x, y - circle.y) - circle.radius
            clearance = min(clearance, float(distance.min()))
        separation = math.inf
        release = self.scenario.separation_release_radius
        own_far = np.hypot(x - goal.x, y - goal.y) >= release
        for other in self.tracks.values():
            if other.name == name:
                continue
            ox, oy = other.positions_at(times)
            applies = own_far & (np.hypot(ox - goal.x, oy - goal.y) >= release)
            if applies.any():
                separation = min(separation, float(np.hypot(x - ox, y - oy)[applies].min()))
        deviation = math.nan
        plan = self.plans[name].get(replay.stamp_key)
        if plan is not None:
            pt, px, py = plan
            deviation = float(
                np.hypot(x - np.interp(t_rel, pt, px), y - np.interp(t_rel, pt, py)).max()
            )
        return {
            "command_stamp": stamp_to_seconds(replay.command.stamp),
            "start_pose": _pose_dict(replay.start.x, replay.start.y, replay.start.yaw),
            "final_pose": _pose_dict(x[-1], y[-1], yaw[-1]),
            "inside_goal": bool(goal_distance <= goal.radius + GOAL_TOLERANCE),
            "goal_distance": goal_distance,
            "min_obstacle_clearance": _number(clearance),
            "min_separation": _number(separation),
            "max_plan_deviation": _number(deviation),
            "plan_matched": plan is not None,
            "duration": replay.duration,
            "samples": int(t_rel.size),
        }

    def report(self) -> dict[str, Any]:
        """Every vehicle's last finished replay, and the worst values over them."""
        vehicles = {}
        for name in self.tracks:
            entry = self.vehicle_report(name)
            if entry is not None:
                vehicles[name] = entry

        def worst(key: str, pick: Any) -> float | None:
            values = [v[key] for v in vehicles.values() if v[key] is not None]
            return pick(values) if values else None

        return {
            "time": self.time,
            "replaying": [name for name, track in self.tracks.items() if track.replay],
            "goal": {"x": self.goal.x, "y": self.goal.y, "radius": self.goal.radius},
            "all_inside_goal": bool(vehicles) and all(v["inside_goal"] for v in vehicles.values()),
            "min_obstacle_clearance": worst("min_obstacle_clearance", min),
            "min_separation": worst("min_separation", min),
            "max_plan_deviation": worst("max_plan_deviation", max),
            "vehicles": vehicles,
        }


# ---------------------------------------------------------------------------------------------
# The node
# ---------------------------------------------------------------------------------------------


def _simulator_descriptors() -> dict[str, ParameterDescriptor]:
    return {
        "rate": ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description="pose publication rate [Hz]",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=1000.0)],
            additional_constraints="> 0 and <= 1000",
        ),
        "time_scale": ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description="simulated seconds per wall-clock second",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            additional_constraints="> 0",
        ),
    }


def _check_simulator_values(values: dict[str, Any]) -> None:
    for name in SIMULATOR_DEFAULTS:
        value = values[name]
        if not isinstance(value, float) or not math.isfinite(value) or value <= 0.0:
            raise ScenarioError(name, value, "must be a finite number > 0")


class SimulatorNode(Node):
    """The simulator node; see the module docstring for its interfaces.

    Raises (from the constructor):
        ScenarioError, InvalidParameterTypeException, InvalidParameterValueException: the
            parameters are invalid (the message names parameter and value).
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._defaults = {**PARAMETER_DEFAULTS, **SIMULATOR_DEFAULTS}
        descriptors = {**scenario_descriptors(), **_simulator_descriptors()}
        self._values = declare_parameters(self, descriptors, self._defaults)
        _check_simulator_values(self._values)
        scenario = scenario_from_parameters(
            {k: v for k, v in self._values.items() if k in PARAMETER_DEFAULTS}
        )
        self._world = World(scenario)
        self._names = scenario.vehicle_names

        self._pose_publishers = {
            name: self.create_publisher(PoseStamped, f"/{name}/pose", 10) for name in self._names
        }
        self._path_publishers = {
            name: self.create_publisher(Path, f"/{name}/simulated_path", LATCHED)
            for name in self._names
        }
        self._obstacle_publisher = self.create_publisher(MarkerArray, "/obstacles", LATCHED)
        self._report_publisher = self.create_publisher(String, "~/report", LATCHED)
        self._kept = []
        for name in self._names:
            # Live streams always; a latched one only if it is fresh, i.e. published just
            # before we matched the planner (never an old plan replayed after a restart).
            self._kept += subscribe_latched_and_live(
                self, JointTrajectory, f"/{name}/steering", partial(self._on_steering, name),
                accept_latched=self._fresh,
            )
            self._kept += subscribe_latched_and_live(
                self, Path, f"/{name}/plan", partial(self._on_plan, name)
            )
        self._kept += subscribe_latched_and_live(self, MarkerArray, "/obstacles",
                                                 self._on_obstacles)
        self._kept += subscribe_latched_and_live(self, PoseStamped, "/goal_pose", self._on_goal)
        self._reset_service = self.create_service(Trigger, "~/reset", self._on_reset)
        guard_parameters(
            self, lambda: self._values, _check_simulator_values, self._apply_parameters
        )

        self._last_wall = time.monotonic()
        self._timer = self.create_timer(1.0 / self._values["rate"], self._tick)
        self._obstacle_publisher.publish(
            obstacle_markers(self._world.obstacles, scenario.frame_id, self._now())
        )
        self.get_logger().info(
            f"world: vehicles {list(self._names)}, {len(scenario.obstacles)} obstacles; poses "
            f"at {self._values['rate']} Hz, replays at {self._values['time_scale']} x real time"
        )

    def _now(self) -> Any:
        return self.get_clock().now().to_msg()

    def _fresh(self, msg: JointTrajectory) -> bool:
        age = stamp_to_seconds(self._now()) - stamp_to_seconds(msg.header.stamp)
        return 0.0 <= age <= FRESH_STREAM_AGE

    # -- inputs --------------------------------------------------------------------------------

    def _on_steering(self, name: str, msg: JointTrajectory) -> None:
        try:
            command = steering_from_msg(
                msg, f"/{name}/steering", self._world.scenario.vehicle.max_steering
            )
        except ConversionError as error:
            self.get_logger().error(f"rejected steering stream for '{name}': {error}")
            return
        replacing = self._world.tracks[name].replay is not None
        replay = self._world.start(name, command, time.monotonic())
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
            self.get_logger().warning(f"/{name}/plan ignored: {error}")
            return
        self._world.add_plan(name, _stamp_key(msg.header.stamp), t, x, y)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        update = apply_markers(self._world.obstacles, msg)
        self._world.obstacles = update.obstacles
        for text in brief(update.rejected + update.ignored):
            self.get_logger().warning(f"/obstacles: {text}")
        self.get_logger().info(f"/obstacles: {len(update.obstacles)} obstacles now")

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal = goal_from_msg(msg, self._world.goal.radius)
        except ConversionError as error:
            self.get_logger().warning(f"rejected goal: {error}")
            return
        self._world.goal = goal
        self.get_logger().info(f"/goal_pose: goal centre now ({goal.x:.3f}, {goal.y:.3f})")

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self._world.reset()
        response.success = True
        response.message = "every vehicle is back at its start pose"
        self.get_logger().info(response.message)
        return response

    # -- parameters ----------------------------------------------------------------------------

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        changed = {p.name for p in parameters}
        self._values = parameter_values(self, self._defaults)
        scenario = scenario_from_parameters(
            {k: v for k, v in self._values.items() if k in PARAMETER_DEFAULTS}
        )
        world = self._world
        world.scenario = scenario
        for name, start in zip(scenario.vehicle_names, scenario.starts):
            world.tracks[name].start = start
        if changed & {"obstacles.x", "obstacles.y", "obstacles.radius"}:
            world.obstacles = obstacle_store(scenario.obstacles)
            self._obstacle_publisher.publish(
                obstacle_markers(world.obstacles, scenario.frame_id, self._now())
            )
        if changed & {"goal.x", "goal.y", "goal.radius"}:
            world.goal = scenario.goal if changed & {"goal.x", "goal.y"} else Circle(
                world.goal.x, world.goal.y, scenario.goal.radius)
        if "rate" in changed:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / self._values["rate"], self._tick)
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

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
            publisher.publish(pose_to_msg(self._world.pose(name), frame, stamp))
        for name in ended:
            replay = self._world.tracks[name].finished
            assert replay is not None
            t, x, y, yaw = replay.arrays()
            self._path_publishers[name].publish(
                samples_to_path(t, x, y, yaw, frame, replay.command.stamp)
            )
        if ended:
            report = self._world.report()
            self._report_publisher.publish(String(data=json.dumps(report)))
            for name in ended:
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
    return run_node(args, NODE_NAME, SimulatorNode, SingleThreadedExecutor)


if __name__ == "__main__":
    raise SystemExit(main())
