"""ROS messages <-> the planner's types, with no node machinery.

Everything here is a pure function of its arguments (messages in, core types out, or the
reverse), so the nodes stay thin and these conversions are tested without any node running.
Conventions: lengths in metres, times in seconds, yaw per REP-103 (counter-clockwise from +x,
taken from the quaternion), steering in radians with + = left.

Bad input raises :class:`ConversionError`, which names the field and the value at fault; the
nodes log it and keep running.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, PoseStamped, Quaternion
from geometry_msgs.msg import Pose as PoseMsg
from nav_msgs.msg import Path
from rclpy.duration import Duration as RosDuration
from rclpy.time import Time as RosTime
from std_msgs.msg import ColorRGBA, Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from collocation_planner.problem.parameters import (
    MAX_NODES,
    MAX_OBSTACLE_SPEED,
    ParameterError,
    check_number,
    quoted,
)
from collocation_planner.problem.scenario import (
    OBSTACLE_AXES,
    Circle,
    Pose,
    Scenario,
    VehicleParams,
)
from collocation_planner.runtime.inputs import OBSTACLE_NAMESPACE, MarkerKey
from collocation_planner.runtime.world import SteeringCommand
from collocation_planner.transcriptions.trajectory import VehiclePlan
from collocation_planner_msgs.msg import Obstacle, ObstacleArray

__all__ = [
    "STEERING_JOINT",
    "ConversionError",
    "MarkerUpdate",
    "add_seconds",
    "apply_markers",
    "apply_obstacle_array",
    "obstacle_array",
    "duration_to_seconds",
    "goal_from_msg",
    "obstacle_markers",
    "path_to_arrays",
    "plan_markers",
    "plan_to_path",
    "plan_to_steering",
    "pose_from_msg",
    "pose_to_msg",
    "quaternion_from_yaw",
    "samples_to_path",
    "seconds_to_duration",
    "stamp_from_nanoseconds",
    "stamp_nanoseconds",
    "stamp_to_seconds",
    "steering_from_msg",
    "steering_streams",
    "yaw_from_quaternion",
]

#: The one joint of a steering stream.
STEERING_JOINT = "steering"

#: Path poses per collocation interval: the chord error of the published polyline against
#: the cubic stays far below the 1e-3 m the checks resolve.
PATH_SAMPLES_PER_INTERVAL = 10

#: Steering commands may exceed the limit by this much (solver bound tolerance) [rad].
_STEERING_TOLERANCE = 1e-6

#: A quaternion shorter than this has no orientation.
_MIN_QUATERNION_NORM = 1e-9


class ConversionError(ValueError):
    """A message field cannot be turned into a planner value.

    Attributes:
        field: what was wrong, e.g. ``"/rover1/pose pose.orientation"`` or
            ``"marker obstacles/3 scale.x"``.
        value: the rejected value.
        reason: why.
    """

    def __init__(self, field: str, value: Any, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{field} = {quoted(value)}: {reason}")


# ---------------------------------------------------------------------------------------------
# Time
# ---------------------------------------------------------------------------------------------


def _nanoseconds(seconds: float) -> int:
    # Rounded, not truncated (Duration(seconds=...) truncates: 0.3 s would become 299999999 ns).
    return int(round(seconds * 1e9))


def stamp_nanoseconds(stamp: Time) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return RosTime.from_msg(stamp).nanoseconds


#: The last second a ``builtin_interfaces/Time`` holds (int32 seconds: 2038-01-19 03:14:07).
LAST_STAMP_SECOND = 2**31 - 1


def _check_stamp_seconds(seconds: int) -> None:
    """A stamp past :data:`LAST_STAMP_SECOND` would be serialised wrapped (to 1901)."""
    if seconds > LAST_STAMP_SECOND:
        raise ConversionError("header.stamp", f"{seconds} s", "lies past 2038-01-19, the end "
                              "of builtin_interfaces/Time (int32 seconds)")


def stamp_from_nanoseconds(nanoseconds: int) -> Time:
    """Integer nanoseconds as a ``builtin_interfaces/Time``.

    Raises:
        ConversionError: the time lies past what the message can hold (2038).
    """
    _check_stamp_seconds(nanoseconds // 1_000_000_000)
    return RosTime(nanoseconds=nanoseconds).to_msg()


def stamp_to_seconds(stamp: Time) -> float:
    """A ``builtin_interfaces/Time`` as seconds [s]."""
    return stamp_nanoseconds(stamp) * 1e-9


def add_seconds(stamp: Time, seconds: float) -> Time:
    """``stamp`` + ``seconds`` [s], exact to the nanosecond for plan-length offsets."""
    return stamp_from_nanoseconds(stamp_nanoseconds(stamp) + _nanoseconds(seconds))


def duration_to_seconds(duration: Duration) -> float:
    """A ``builtin_interfaces/Duration`` as seconds [s]."""
    return RosDuration.from_msg(duration).nanoseconds * 1e-9


def seconds_to_duration(seconds: float) -> Duration:
    """Seconds [s] as a ``builtin_interfaces/Duration``, rounded to the nanosecond."""
    return RosDuration(nanoseconds=_nanoseconds(seconds)).to_msg()


# ---------------------------------------------------------------------------------------------
# Poses
# ---------------------------------------------------------------------------------------------


def yaw_from_quaternion(q: Quaternion, field: str = "orientation") -> float:
    """REP-103 yaw [rad] in (-pi, pi] of a quaternion, normalised first.

    Raises:
        ConversionError: a component is NaN/inf, or the quaternion is (near) zero.
    """
    values = (q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise ConversionError(field, values, "quaternion components must be finite")
    if math.hypot(*values) < _MIN_QUATERNION_NORM:
        raise ConversionError(field, values, "quaternion has zero length (no orientation)")
    # Normalise by the largest component first: huge (unnormalised) ones must not overflow.
    largest = max(abs(v) for v in values)
    scaled = [v / largest for v in values]
    norm = math.hypot(*scaled)
    x, y, z, w = (v / norm for v in scaled)
    # Rotation about z of the full 3-D rotation (roll/pitch of a ground vehicle are ignored).
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """The unit quaternion of a rotation by ``yaw`` [rad] about +z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2.0), w=math.cos(yaw / 2.0))


def pose_from_msg(msg: PoseStamped, source: str = "pose") -> Pose:
    """Planar pose of a PoseStamped (z, roll and pitch dropped).

    Args:
        msg: the message.
        source: how to name it in errors, e.g. ``"/rover1/pose"``.

    Raises:
        ConversionError: NaN/inf position or a zero/NaN quaternion.
    """
    position = msg.pose.position
    xy = (position.x, position.y)
    if not all(math.isfinite(v) for v in xy):
        raise ConversionError(f"{source} pose.position", xy, "must be finite")
    yaw = yaw_from_quaternion(msg.pose.orientation, f"{source} pose.orientation")
    return Pose(float(position.x), float(position.y), yaw)


def pose_to_msg(pose: Pose, frame_id: str, stamp: Time) -> PoseStamped:
    """A PoseStamped at ``pose`` (z = 0)."""
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.pose = _pose_msg(pose.x, pose.y, pose.yaw)
    return msg


def _pose_msg(x: float, y: float, yaw: float) -> PoseMsg:
    return PoseMsg(position=Point(x=float(x), y=float(y), z=0.0),
                   orientation=quaternion_from_yaw(float(yaw)))


def goal_from_msg(msg: PoseStamped, radius: float, source: str = "/goal_pose") -> Circle:
    """The goal circle centred at a goal pose (RViz "2D Goal Pose"); the radius stays.
    ``source`` names the topic in errors.

    Raises:
        ConversionError: NaN/inf position.
    """
    position = msg.pose.position
    xy = (position.x, position.y)
    if not all(math.isfinite(v) for v in xy):
        raise ConversionError(f"{source} pose.position", xy, "must be finite")
    return Circle(float(position.x), float(position.y), radius)


# ---------------------------------------------------------------------------------------------
# Obstacles
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class MarkerUpdate:
    """The result of applying a MarkerArray to an obstacle store.

    Attributes:
        obstacles: the new store (the input store is not modified).
        rejected: one sentence per marker that was refused, naming ns/id, field and value.
        ignored: one sentence per marker that was skipped (not a cylinder, unknown action).
        frames: the header frames the markers used (no transform is applied).
    """

    obstacles: dict[MarkerKey, Circle]
    rejected: list[str] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)
    frames: set[str] = field(default_factory=set)


def _circle_from_marker(marker: Marker) -> Circle:
    name = f"marker {marker.ns}/{marker.id}"
    position = marker.pose.position
    xy = (position.x, position.y)
    if not all(math.isfinite(v) for v in xy):
        raise ConversionError(f"{name} pose.position", xy, "must be finite")
    diameter = marker.scale.x
    # A subnormal diameter halves to a zero radius: no obstacle either.
    if not math.isfinite(diameter) or not diameter / 2.0 > 0.0:
        raise ConversionError(f"{name} scale.x", diameter, "the diameter must be finite and > 0")
    return Circle(float(position.x), float(position.y), float(diameter) / 2.0)


def apply_markers(store: Mapping[MarkerKey, Circle], msg: MarkerArray) -> MarkerUpdate:
    """Apply a MarkerArray to obstacles keyed by (ns, id), in message order, as RViz would.

    ADD/MODIFY of a CYLINDER sets the obstacle (centre = pose.position x/y, radius =
    scale.x / 2), DELETE removes (ns, id), DELETEALL removes everything (or only ``ns`` when it
    is not empty, as Marker.msg defines it). A marker that is refused leaves its key as it was.
    """
    obstacles = dict(store)
    update = MarkerUpdate(obstacles)
    for marker in msg.markers:
        name = f"marker {marker.ns}/{marker.id}"
        key = (marker.ns, marker.id)
        if marker.action == Marker.DELETEALL:
            for existing in list(obstacles):
                if not marker.ns or existing[0] == marker.ns:
                    del obstacles[existing]
        elif marker.action == Marker.DELETE:
            obstacles.pop(key, None)
        elif marker.action == Marker.ADD:
            if marker.type != Marker.CYLINDER:
                update.ignored.append(
                    f"{name}: type {marker.type} is not a CYLINDER ({Marker.CYLINDER}); ignored"
                )
                continue
            try:
                obstacles[key] = _circle_from_marker(marker)
            except ConversionError as error:
                update.rejected.append(str(error))
                continue
            if marker.header.frame_id:
                update.frames.add(marker.header.frame_id)
        else:
            update.ignored.append(f"{name}: action {marker.action} is not ADD, DELETE or "
                                  "DELETEALL; ignored")
    return update


def _key_of(obstacle: Obstacle, index: int) -> MarkerKey:
    """The store key an Obstacle's ``id`` names: ``"ns/7"`` is marker (ns, 7); empty is the
    scenario's obstacle ``index`` (its position in the array)."""
    if not obstacle.id:
        return (OBSTACLE_NAMESPACE, index)
    ns, _, number = obstacle.id.rpartition("/")
    try:
        return (ns, int(number))
    except ValueError:
        raise ConversionError(f"obstacles[{index}].id", obstacle.id,
                              "must be '<ns>/<integer id>' (as a marker) or empty") from None


def apply_obstacle_array(store: Mapping[MarkerKey, Circle], msg: ObstacleArray) -> MarkerUpdate:
    """Apply a ``collocation_planner_msgs/ObstacleArray``: each obstacle sets the store entry
    its ``id`` names (:func:`_key_of`) with centre, radius and velocity; nothing is deleted
    (a MarkerArray DELETE does that). A refused obstacle leaves its entry as it was."""
    obstacles = dict(store)
    update = MarkerUpdate(obstacles)
    if msg.header.frame_id:
        update.frames.add(msg.header.frame_id)
    for index, obstacle in enumerate(msg.obstacles):
        try:
            key = _key_of(obstacle, index)
            label = f"obstacles[{index}] ({obstacle.id or index})"
            values = {axis: float(getattr(obstacle, axis)) for axis in OBSTACLE_AXES}
            for axis, value in values.items():
                check_number(f"obstacles.{axis}", value, f"{label}.{axis}")
            speed = math.hypot(values["vx"], values["vy"])
            if speed > MAX_OBSTACLE_SPEED:
                raise ConversionError(f"{label}.vx, vy", (values["vx"], values["vy"]),
                                      f"moves at {speed:g} m/s, more than "
                                      f"{MAX_OBSTACLE_SPEED:g} m/s")
        except (ConversionError, ParameterError) as error:
            update.rejected.append(str(error))
            continue
        obstacles[key] = Circle(values["x"], values["y"], values["radius"],
                                label=f"obstacle {obstacle.id or index}",
                                vx=values["vx"], vy=values["vy"])
    return update


def obstacle_array(
    store: Mapping[MarkerKey, Circle], frame_id: str, stamp: Time
) -> ObstacleArray:
    """The obstacle world as a ``collocation_planner_msgs/ObstacleArray`` (centres at
    ``stamp``, velocities), ids ``"<ns>/<id>"`` in key order."""
    msg = ObstacleArray()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.obstacles = [
        Obstacle(id=f"{ns}/{marker_id}", x=float(c.x), y=float(c.y), radius=float(c.radius),
                 vx=float(c.vx), vy=float(c.vy))
        for (ns, marker_id), c in sorted(store.items())
    ]
    return msg


def obstacle_markers(
    store: Mapping[MarkerKey, Circle], frame_id: str, stamp: Time, height: float = 1.0
) -> MarkerArray:
    """The whole obstacle world as a MarkerArray: DELETEALL, then one CYLINDER per key."""
    markers = [Marker(action=Marker.DELETEALL)]
    markers[0].header.frame_id = frame_id
    markers[0].header.stamp = stamp
    for (ns, marker_id), circle in sorted(store.items()):
        markers.append(_cylinder(ns, marker_id, circle, height, frame_id, stamp,
                                 ColorRGBA(r=0.5, g=0.5, b=0.5, a=0.9)))
    return MarkerArray(markers=markers)


def _cylinder(
    ns: str, marker_id: int, circle: Circle, height: float, frame_id: str, stamp: Time,
    color: ColorRGBA,
) -> Marker:
    marker = Marker(ns=ns, id=marker_id, type=Marker.CYLINDER, action=Marker.ADD, color=color)
    marker.header.frame_id = frame_id
    marker.header.stamp = stamp
    marker.pose = _pose_msg(circle.x, circle.y, 0.0)
    marker.pose.position.z = height / 2.0
    marker.scale.x = marker.scale.y = 2.0 * circle.radius
    marker.scale.z = height
    return marker


# ---------------------------------------------------------------------------------------------
# Plans out
# ---------------------------------------------------------------------------------------------


def plan_to_path(
    plan: VehiclePlan,
    vehicle: VehicleParams,
    frame_id: str,
    stamp: Time,
    samples_per_interval: int = PATH_SAMPLES_PER_INTERVAL,
) -> Path:
    """The plan as a nav_msgs/Path sampled densely from the collocation cubic.

    Pose stamps are ``stamp`` (the plan start) + t; the first pose is the start pose, the last
    the arrival at the shared final time.
    """
    times = plan.dense_times(samples_per_interval)
    x, y, yaw = plan.states_at(times, vehicle)
    return samples_to_path(times, x, y, yaw, frame_id, stamp)


def samples_to_path(
    t: Sequence[float], x: Sequence[float], y: Sequence[float], yaw: Sequence[float],
    frame_id: str, stamp: Time,
) -> Path:
    """Sampled poses as a Path; pose ``k`` is stamped ``stamp + t[k]``.

    The stamps and quaternions are computed for all samples at once: a replan publishes
    about 1300 poses per vehicle, and building each stamp through rclpy's Time took most of
    a replan's latency beyond the solve (36 ms of ~120 for two vehicles).
    """
    path = Path()
    path.header.frame_id = frame_id
    path.header.stamp = stamp
    base = stamp_nanoseconds(stamp)
    nanoseconds = base + np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
    seconds, remainders = np.divmod(nanoseconds, 1_000_000_000)
    if len(seconds):
        _check_stamp_seconds(int(seconds.max()))
    half = 0.5 * np.asarray(yaw, dtype=float)
    columns = zip(seconds.tolist(), remainders.tolist(), np.asarray(x, dtype=float).tolist(),
                  np.asarray(y, dtype=float).tolist(), np.sin(half).tolist(),
                  np.cos(half).tolist())
    path.poses = [
        PoseStamped(header=Header(frame_id=frame_id, stamp=Time(sec=sec, nanosec=nsec)),
                    pose=PoseMsg(position=Point(x=xk, y=yk, z=0.0),
                                 orientation=Quaternion(x=0.0, y=0.0, z=qz, w=qw)))
        for sec, nsec, xk, yk, qz, qw in columns
    ]
    return path


def path_to_arrays(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """t [s] relative to the path's header stamp, x [m], y [m], unwrapped yaw [rad]."""
    start = stamp_nanoseconds(path.header.stamp)
    t = np.array([(stamp_nanoseconds(p.header.stamp) - start) * 1e-9 for p in path.poses])
    x = np.array([p.pose.position.x for p in path.poses])
    y = np.array([p.pose.position.y for p in path.poses])
    yaw = np.unwrap([yaw_from_quaternion(p.pose.orientation) for p in path.poses])
    return t, x, y, np.asarray(yaw, dtype=float)


def plan_to_steering(plan: VehiclePlan, frame_id: str, stamp: Time) -> JointTrajectory:
    """The plan's steering stream (:meth:`VehiclePlan.steering_stream`): joint "steering",
    positions [rad, + = left], velocities [rad/s], and for a Radau plan accelerations
    [rad/s^2] (quintic between points, :mod:`~collocation_planner.transcriptions.steering_stream`);
    time_from_start from the plan start ``stamp``."""
    stream = plan.steering_stream()
    msg = JointTrajectory(joint_names=[STEERING_JOINT])
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    for k, t in enumerate(stream.times):
        point = JointTrajectoryPoint(positions=[float(stream.positions[k])],
                                     time_from_start=seconds_to_duration(float(t)))
        if stream.rates is not None:
            point.velocities = [float(stream.rates[k])]
        if stream.accelerations is not None:
            point.accelerations = [float(stream.accelerations[k])]
        msg.points.append(point)
    return msg


# ---------------------------------------------------------------------------------------------
# Steering in
# ---------------------------------------------------------------------------------------------


#: Most points a steering stream may have (four per node of the largest plan) ...
MAX_STEERING_POINTS = 4 * MAX_NODES
#: ... and the shortest time between two of them [s]: the simulator integrates every interval,
#: so a stream of thousands of microsecond intervals would stall its pose timer. Compared in
#: integer nanoseconds, as the times travel: 1 ms apart is accepted at any time from start.
MIN_STEERING_INTERVAL = 1e-3
_MIN_STEERING_INTERVAL_NS = 1_000_000


def steering_from_msg(
    msg: JointTrajectory, source: str = "steering", max_steering: float | None = None
) -> SteeringCommand:
    """Validate a steering stream and return its times and angles (and, when its points
    carry accelerations, their velocities and accelerations: the quintic stream of a Radau
    plan; :mod:`~collocation_planner.transcriptions.steering_stream`).

    A stream whose first point is later than 0 holds that first angle from 0 (a point at 0 is
    added, at rest), which is also what linear interpolation outside the nodes means.

    Raises:
        ConversionError: wrong joint names, no points, a point without exactly one position,
            NaN/inf values, negative or non-increasing times, a steering angle beyond
            ``max_steering``, or accelerations on some points only or without exactly one
            velocity and one acceleration.
    """
    if list(msg.joint_names) != [STEERING_JOINT]:
        raise ConversionError(
            f"{source} joint_names", list(msg.joint_names), f"must be ['{STEERING_JOINT}']"
        )
    if not msg.points:
        raise ConversionError(f"{source} points", [], "a steering stream needs points")
    if len(msg.points) > MAX_STEERING_POINTS:
        raise ConversionError(f"{source} points", len(msg.points),
                              f"more than the {MAX_STEERING_POINTS} points a stream may have")
    times: list[float] = []  # [s]
    times_ns: list[int] = []  # the same, exact, for the spacing rule
    angles = []
    quintic = any(len(point.accelerations) for point in msg.points)
    rates: list[float] = []
    accelerations: list[float] = []
    for k, point in enumerate(msg.points):
        name = f"{source} points[{k}]"
        if len(point.positions) != 1:
            raise ConversionError(
                f"{name}.positions", list(point.positions), "needs exactly one steering angle"
            )
        angle = float(point.positions[0])
        if not math.isfinite(angle):
            raise ConversionError(f"{name}.positions[0]", angle, "must be finite")
        if max_steering is not None and abs(angle) > max_steering + _STEERING_TOLERANCE:
            raise ConversionError(
                f"{name}.positions[0]", angle, f"exceeds the steering limit {max_steering} rad"
            )
        if not all(math.isfinite(v) for v in point.velocities):
            raise ConversionError(f"{name}.velocities", list(point.velocities), "must be finite")
        if quintic:
            for label, values, kept in (("velocities", point.velocities, rates),
                                        ("accelerations", point.accelerations, accelerations)):
                if len(values) != 1:
                    raise ConversionError(
                        f"{name}.{label}", list(values), "needs exactly one value: a stream "
                        "with accelerations has one velocity and one acceleration per point")
                if not math.isfinite(values[0]):
                    raise ConversionError(f"{name}.{label}", list(values), "must be finite")
                kept.append(float(values[0]))
        t_ns = RosDuration.from_msg(point.time_from_start).nanoseconds
        t = t_ns * 1e-9
        if t_ns < 0:
            raise ConversionError(f"{name}.time_from_start", t, "must be >= 0")
        if times_ns and t_ns <= times_ns[-1]:
            raise ConversionError(
                f"{name}.time_from_start", t,
                f"times must increase strictly (previous point at {times[-1]})",
            )
        if times_ns and t_ns - times_ns[-1] < _MIN_STEERING_INTERVAL_NS:
            raise ConversionError(
                f"{name}.time_from_start", t,
                f"less than {MIN_STEERING_INTERVAL} s after the previous point ({times[-1]})")
        times_ns.append(t_ns)
        times.append(t)
        angles.append(angle)
    if times[0] > 0.0:
        times.insert(0, 0.0)
        angles.insert(0, angles[0])
        if quintic:
            rates.insert(0, 0.0)
            accelerations.insert(0, 0.0)
    if len(times) < 2:
        raise ConversionError(
            f"{source} points", len(msg.points), "needs a point after time 0 (a duration)"
        )
    return SteeringCommand(
        stamp_nanoseconds(msg.header.stamp), np.array(times), np.array(angles),
        np.array(rates) if quintic else None, np.array(accelerations) if quintic else None)


def steering_streams(scenario: Scenario, plans: Sequence[VehiclePlan],
                     stamp: Time) -> tuple[JointTrajectory, ...]:
    """Each plan's steering stream (:func:`plan_to_steering`), checked by the rule every
    follower applies to it (:func:`steering_from_msg`, the simulator node's own check), so
    that the planner never publishes a stream its follower refuses.

    Raises:
        ConversionError: a stream the follower would refuse, naming its topic, the point and
            the value (e.g. a plan so short that its points are under 1 ms apart).
    """
    streams = tuple(plan_to_steering(plan, scenario.frame_id, stamp) for plan in plans)
    for plan, stream in zip(plans, streams):
        steering_from_msg(stream, f"/{plan.name}/steering",
                          scenario.limits(plan.name).max_steering)
    return streams


# ---------------------------------------------------------------------------------------------
# RViz
# ---------------------------------------------------------------------------------------------


def plan_markers(
    scenario: Scenario,
    plans: Sequence[VehiclePlan],
    frame_id: str,
    stamp: Time,
) -> MarkerArray:
    """Obstacles, the goal circle and the planned paths of ``scenario`` for RViz."""
    markers = [Marker(action=Marker.DELETEALL)]
    markers[0].header.frame_id = frame_id
    grey = ColorRGBA(r=0.5, g=0.5, b=0.5, a=0.9)
    for i, obstacle in enumerate(scenario.obstacles):
        markers.append(_cylinder("obstacles", i, obstacle, 1.0, frame_id, stamp, grey))
    markers.append(
        _cylinder("goal", 0, scenario.goal, 0.02, frame_id, stamp,
                  ColorRGBA(r=0.1, g=0.8, b=0.2, a=0.35))
    )
    palette = [(0.12, 0.47, 0.71), (1.0, 0.5, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16)]
    for v, plan in enumerate(plans):
        times = plan.dense_times(PATH_SAMPLES_PER_INTERVAL)
        x, y, _ = plan.states_at(times, scenario.limits(v))
        r, g, b = palette[v % len(palette)]
        line = Marker(ns="paths", id=v, type=Marker.LINE_STRIP, action=Marker.ADD,
                      color=ColorRGBA(r=r, g=g, b=b, a=1.0))
        line.header.frame_id = frame_id
        line.header.stamp = stamp
        line.pose.orientation.w = 1.0
        line.scale.x = 0.1  # line width [m]
        line.points = [Point(x=float(px), y=float(py), z=0.05) for px, py in zip(x, y)]
        markers.append(line)
    return MarkerArray(markers=markers)


# ---------------------------------------------------------------------------------------------
# The PlanPaths action
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanRequest:
    """What a ``PlanPaths`` goal asks for, validated.

    Attributes:
        starts: explicit start poses by vehicle name (the others start where they are).
        goal: the goal circle to plan to, or None for the node's.
        max_solve_time: wall-clock limit [s]; 0 = the node's parameter.
    """

    starts: dict[str, Pose] = field(default_factory=dict)
    goal: Circle | None = None
    max_solve_time: float = 0.0


def plan_request_from_goal(goal: Any, vehicle_names: Sequence[str],
                           frame_id: str | None = None) -> PlanRequest:
    """Validate a ``PlanPaths.Goal``: every number against the range of its scenario
    parameter (:data:`~collocation_planner.problem.parameters.PARAMETERS`: ``start.x``, ``goal.x``,
    ``goal.radius``, ``max_solve_time`` ...), so that a bad field is named as the goal's.

    Args:
        goal: the goal message.
        vehicle_names: the planner's vehicles.
        frame_id: the planner's frame; a start pose stamped in another frame is refused
            (the planner has no transforms), one with an empty ``frame_id`` is taken as in
            it. None accepts every frame.

    Raises:
        ConversionError: naming the goal field and value: starts for unknown or repeated
            vehicles, a different number of names and poses, a start pose in another frame,
            NaN/inf anywhere, a coordinate beyond the parameter table's range, a goal radius
            <= 0, a max_solve_time < 0 or beyond its range.
    """
    names = list(goal.start_vehicles)
    if len(names) != len(goal.start_poses):
        raise ConversionError("start_poses", len(goal.start_poses),
                              f"needs one pose per name in start_vehicles ({len(names)})")
    starts: dict[str, Pose] = {}
    for i, (name, pose) in enumerate(zip(names, goal.start_poses)):
        if name not in vehicle_names:
            raise ConversionError(f"start_vehicles[{i}]", name,
                                  f"is not one of the planner's vehicles {list(vehicle_names)}")
        if name in starts:
            raise ConversionError(f"start_vehicles[{i}]", name, "names a vehicle twice")
        label = f"start_poses[{i}]"
        stamped = pose.header.frame_id
        if frame_id is not None and stamped and stamped != frame_id:
            raise ConversionError(f"{label}.header.frame_id", stamped,
                                  f"the planner works in '{frame_id}' and has no transforms: "
                                  f"send start poses in '{frame_id}' (or with an empty "
                                  "frame_id)")
        starts[name] = pose_from_msg(pose, label)
        for axis in ("x", "y"):
            _goal_number(f"start.{axis}", getattr(starts[name], axis),
                         f"{label}.pose.position.{axis}")
    circle = None
    if goal.use_goal:
        values = [_goal_number(row, getattr(goal, name), name) for row, name in
                  (("goal.x", "goal_x"), ("goal.y", "goal_y"), ("goal.radius", "goal_radius"))]
        circle = Circle(*values)
    max_solve_time = float(goal.max_solve_time)
    if max_solve_time != 0.0:
        _goal_number("max_solve_time", max_solve_time, "max_solve_time",
                     " (or 0: the node's max_solve_time)")
    return PlanRequest(starts, circle, max_solve_time)


def _goal_number(row: str, value: float, field_name: str, note: str = "") -> float:
    """``value`` checked against the parameter table's row ``row``, named ``field_name``.

    Raises:
        ConversionError: not finite or out of the row's range.
    """
    try:
        return check_number(row, float(value), field_name)
    except ParameterError as error:
        raise ConversionError(field_name, value, error.reason + note) from None
