"""The simulated world, as plain Python: vehicles following steering streams, obstacles,
the goal, and the report of what happened.

The simulator node (:mod:`.ros.simulator.node`) converts messages into
:class:`SteeringCommand` and planned paths, calls :meth:`World.advance` on its timer and
publishes :meth:`World.pose` and :meth:`World.report`. Replays integrate the kinematics with
:func:`~collocation_planner.simulation.replay.integrate_steering`, the same integrator and linear
steering interpolation as the planner's checks (a stream with accelerations, a Radau plan's:
:func:`~collocation_planner.simulation.replay.integrate_pieces` of its quintic pieces, as the
checks), and the report uses the same check functions
(:func:`~collocation_planner.simulation.replay.min_obstacle_clearance` ...), so the
planner's checks and the simulator's report cannot disagree by construction.

Streams that share a stamp (one plan's streams, published a few milliseconds apart) start at
the same simulated instant, however large the time scale is: a stream that arrives within
:data:`GROUP_WINDOW` s (wall) after another vehicle's stream with the same stamp starts at
that stream's start and catches up.
"""

from __future__ import annotations

import copy as _copy
import dataclasses
import math
import traceback
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from collocation_planner.problem.scenario import (
    OBSTACLE_AXES,
    Circle,
    Pose,
    Scenario,
    VehicleParams,
)
from collocation_planner.runtime.inputs import MarkerKey, obstacle_store, obstacles_from_store
from collocation_planner.simulation.replay import (
    arrival_time,
    goal_distance,
    inside_goal,
    integrate_intervals,
    integrate_pieces,
    max_deviation,
    min_obstacle_clearance,
    min_pair_separation,
)
from collocation_planner.simulation.result import json_safe
from collocation_planner.transcriptions.steering_stream import SteeringStream

__all__ = ["GROUP_WINDOW", "Disturbance", "Replay", "ReplayError", "ReplayStart",
           "SteeringCommand", "Track", "World"]

#: Streams with equal stamps arriving within this wall time [s] start together.
GROUP_WINDOW = 1.0

#: Report samples per steering interval (as the planner's own simulation check) ...
SAMPLES_PER_INTERVAL = 20
#: ... but none closer than this [s of stream time]: a stream of 4100 points 1 ms apart
#: would otherwise hand 10 000 samples per vehicle to every tick of the pose timer.
MIN_SAMPLE_SPACING = 0.01

#: Planned paths kept per vehicle to match against streams by stamp.
PLANS_KEPT = 8


@dataclass(frozen=True)
class SteeringCommand:
    """A validated steering stream.

    Attributes:
        stamp_ns: the stream's header stamp [ns] (the plan start it was made for).
        times: strictly increasing times from the stream start [s], starting at 0.
        steering: steering at those times [rad], + = left, linear in between ...
        rates, accelerations: ... unless both are given, [rad/s] and [rad/s^2] at those
            times: then quintic in between (a Radau plan's stream,
            :mod:`.steering_stream`).
    """

    stamp_ns: int
    times: np.ndarray
    steering: np.ndarray
    rates: np.ndarray | None = None
    accelerations: np.ndarray | None = None

    @property
    def stream(self) -> SteeringStream:
        """The steering as a :class:`~.steering_stream.SteeringStream` (its interpolant)."""
        return SteeringStream(self.times, self.steering, self.rates, self.accelerations)

    @property
    def duration(self) -> float:
        """[s]"""
        return float(self.times[-1])


@dataclass(frozen=True)
class Disturbance:
    """How the simulated world departs from the planner's model (all off by default).

    Attributes:
        seed: seed of every random draw: the same seed, the same run.
        steering_bias: added to every commanded steering angle [rad].
        steering_noise: standard deviation of an error drawn at every stream point, linear
            in between, as the commanded steering is [rad].
        speed_scale_error: the vehicles drive at ``speed * (1 + speed_scale_error)`` [-].
        position_noise: standard deviation of the noise on measured positions [m].
        yaw_noise: standard deviation of the noise on measured yaws [rad].
    """

    seed: int = 0
    steering_bias: float = 0.0
    steering_noise: float = 0.0
    speed_scale_error: float = 0.0
    position_noise: float = 0.0
    yaw_noise: float = 0.0

    @classmethod
    def from_parameters(cls, values: dict[str, Any]) -> Disturbance:
        """From the ``disturbance.*`` parameters (missing ones are off)."""
        return cls(**{name: values[f"disturbance.{name}"] for name in cls.__dataclass_fields__
                      if f"disturbance.{name}" in values})

    def driven(self, command: SteeringCommand, vehicle: VehicleParams, rng: np.random.Generator,
               ) -> tuple[SteeringCommand, VehicleParams]:
        """The steering the wheels really follow and the vehicle that really drives."""
        steering = command.steering + self.steering_bias
        if self.steering_noise > 0.0:
            steering = steering + rng.normal(0.0, self.steering_noise, steering.shape)
        # The wheels stop at the mechanical limit, whatever the command plus the error.
        steering = np.clip(steering, -math.pi / 2, math.pi / 2)
        speed = vehicle.speed * (1.0 + self.speed_scale_error)
        # A quintic stream keeps its rates: the errors are blended by its quintics.
        return (dataclasses.replace(command, steering=steering),
                dataclasses.replace(vehicle, speed=speed))

    def measured(self, pose: Pose, rng: np.random.Generator) -> Pose:
        """``pose`` as a noisy sensor reports it."""
        if self.position_noise <= 0.0 and self.yaw_noise <= 0.0:
            return pose
        dx, dy = rng.normal(0.0, self.position_noise, 2) if self.position_noise > 0 else (0, 0)
        dyaw = rng.normal(0.0, self.yaw_noise) if self.yaw_noise > 0 else 0.0
        return Pose(pose.x + float(dx), pose.y + float(dy), pose.yaw + float(dyaw))


def _pose_dict(x: float, y: float, yaw: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "yaw": float(math.remainder(yaw, math.tau))}


class ReplayError(RuntimeError):
    """Some replays could not be integrated (see :meth:`World.advance`).

    Attributes:
        ended: vehicles whose replay ended normally in the same step.
    """

    def __init__(self, ended: list[str], failures: list[str]) -> None:
        self.ended = ended
        super().__init__("; ".join(failures))


@dataclass(frozen=True)
class ReplayStart:
    """A replay about to start (:meth:`World.prepare`): the driven command, the pose at
    its time 0, that time [s of simulated time], the vehicle that drives, the wall time it
    arrived [s], and the world's reset count then."""

    command: SteeringCommand
    start: Pose
    t0: float
    vehicle: VehicleParams
    created: float
    resets: int

    def replay(self) -> Replay:
        """Integrate it (the expensive part: the whole stream)."""
        return Replay(self.command, self.start, self.t0, self.vehicle, self.created,
                      self.resets)


class Replay:
    """One vehicle following one steering stream.

    The whole stream is integrated when the replay is made (linear streams in one stacked
    DOP853 system, :func:`~collocation_planner.simulation.replay.integrate_intervals`, as the
    planner's checks; quintic ones piece by piece), so that advancing it on the pose timer
    only hands out samples: however dense a stream is, a tick costs a slice.

    Args:
        command: the validated stream (times from 0 [s], steering [rad]).
        start: the pose at the stream's time 0.
        t0: simulated time of the stream's time 0 [s].
        vehicle: speed and wheelbase.
        created: wall time the stream arrived [s] (for grouping).
        resets: the world's reset count when it was prepared.
    """

    def __init__(
        self, command: SteeringCommand, start: Pose, t0: float, vehicle: VehicleParams,
        created: float, resets: int = 0,
    ) -> None:
        self.command = command
        self.resets = resets
        self.stamp_key = command.stamp_ns
        self.start = start
        self.t0 = t0
        self.vehicle = vehicle
        self.created = created
        times = command.times
        fractions = np.arange(SAMPLES_PER_INTERVAL) / SAMPLES_PER_INTERVAL
        steps = np.diff(times)
        inner = times[:-1, None] + steps[:, None] * fractions[None, :]
        grid = np.append(inner.ravel(), times[-1])
        if command.stream.quintic:
            # The stream's own pieces: the interpolant the planner replayed.
            path = integrate_pieces([start], command.stream.pieces(), vehicle, grid)
        else:
            path = integrate_intervals([start], times, command.steering, vehicle, fractions)
        # Every node, and between nodes every stride-th sample (stride 1 but in short steps).
        stride = np.clip(np.ceil(MIN_SAMPLE_SPACING * SAMPLES_PER_INTERVAL / steps), 1,
                         SAMPLES_PER_INTERVAL)
        keep = np.append((np.arange(SAMPLES_PER_INTERVAL)[None, :] % stride[:, None] == 0)
                         .ravel(), True)
        self._grid = grid[keep]
        self._x, self._y, self._yaw = (q[0][keep] for q in path)
        self._next = 1  # the first grid sample not handed out yet (sample 0 is the start)
        #: The last sample is the pose at the last ``until``, between two grid samples.
        self.provisional = False
        self.elapsed = 0.0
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
        """Move on to ``until`` [s of stream time] (at most the stream's end): the grid
        samples up to it, and the pose at ``until`` itself (linear between the two grid
        samples around it, 1/SAMPLES_PER_INTERVAL of an interval apart: on the chord)."""
        a, b = self.elapsed, min(until, self.duration)
        if b <= a:
            return
        if self.provisional:
            for kept in (self.t, self.x, self.y, self.yaw):
                kept.pop()
        stop = int(np.searchsorted(self._grid, b, side="right"))
        chosen = slice(self._next, stop)
        self.t += self._grid[chosen].tolist()
        self.x += self._x[chosen].tolist()
        self.y += self._y[chosen].tolist()
        self.yaw += self._yaw[chosen].tolist()
        self._next = max(self._next, stop)
        self.provisional = self.t[-1] < b
        if self.provisional:  # replaced by the grid samples at the next advance
            self.t.append(b)
            for kept, values in ((self.x, self._x), (self.y, self._y), (self.yaw, self._yaw)):
                kept.append(float(np.interp(b, self._grid, values)))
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
    #: Streams started since the last reset, and when the first one started [s].
    streams: int = 0
    mission_start: float | None = None

    def reset(self, time_now: float) -> None:
        self.t, self.x, self.y, self.yaw = [time_now], [self.start.x], [self.start.y], [
            self.start.yaw]
        self.replay = None
        self.finished = None
        self.streams = 0
        self.mission_start = None

    def mission(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time [s], x, y of everything driven since the first stream after the reset."""
        t = np.array(self.t)
        keep = t >= (self.mission_start if self.mission_start is not None else t[-1])
        return t[keep], np.array(self.x)[keep], np.array(self.y)[keep]

    def pose_at(self, t: float) -> Pose:
        """The pose at simulated time ``t`` (held before the first and after the last)."""
        if not self.t:
            return self.start
        if t >= self.t[-1]:  # now, at every tick: no interpolation over the whole history
            return Pose(self.x[-1], self.y[-1], self.yaw[-1])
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

    def forget_last(self) -> None:
        """Drop the last sample (a replay's provisional one, about to be replaced)."""
        for kept in (self.t, self.x, self.y, self.yaw):
            kept.pop()

    def record(self, replay: Replay, first: int) -> None:
        """Append the replay's samples from index ``first`` on to the history."""
        self.t += (replay.t0 + np.asarray(replay.t[first:])).tolist()
        self.x += replay.x[first:]
        self.y += replay.y[first:]
        self.yaw += replay.yaw[first:]


class World:
    """The simulated vehicles, obstacles and goal, advanced by simulated time.

    Args:
        scenario: start poses, vehicle limits, obstacles, goal, separation settings.
        disturbance: how the world departs from the planner's model.
    """

    def __init__(self, scenario: Scenario, disturbance: Disturbance | None = None) -> None:
        self.scenario = scenario
        self.disturbance = disturbance or Disturbance()
        self._rng = np.random.default_rng([self.disturbance.seed, 1])
        self._resets = 0  # how many resets so far: a replay prepared before one is stale
        self.time = 0.0
        self.obstacles: dict[MarkerKey, Circle] = obstacle_store(scenario.obstacles)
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

    @property
    def mission_origin(self) -> float | None:
        """Simulated time [s] the first stream since the reset started; None before."""
        starts = [t.mission_start for t in self.tracks.values() if t.mission_start is not None]
        return min(starts) if starts else None

    def obstacles_at(self, time: float) -> dict[MarkerKey, Circle]:
        """The obstacles at simulated ``time`` [s]. Moving obstacles stand where the scenario
        (or the last obstacle message) put them until the mission starts and move from then
        on, so a plan made from the scenario file meets them where it predicted."""
        origin = self.mission_origin
        elapsed = 0.0 if origin is None else max(time - origin, 0.0)
        return {key: circle.at(elapsed) for key, circle in self.obstacles.items()}

    def reset(self) -> None:
        """Every vehicle back at its start; the random generators restart from the seed."""
        self._rng = np.random.default_rng([self.disturbance.seed, 1])
        self._resets += 1
        for track in self.tracks.values():
            track.reset(self.time)

    def apply_scenario(self, scenario: Scenario, changed: set[str]) -> bool:
        """Take a scenario made from new parameters, ``changed`` naming those that changed.

        Start poses and vehicle limits always follow it. The obstacles and the goal follow only
        when their own parameters changed, so what ``/obstacles`` and ``/goal_pose`` said
        stays otherwise; a new ``goal.radius`` alone keeps the goal's centre.

        Returns:
            whether the obstacles were replaced (they need publishing again).
        """
        self.scenario = scenario
        for name, start in zip(scenario.vehicle_names, scenario.starts):
            self.tracks[name].start = start
        if changed & {"goal.x", "goal.y"}:
            self.goal = scenario.goal
        elif "goal.radius" in changed:
            self.goal = Circle(self.goal.x, self.goal.y, scenario.goal.radius)
        if not changed & {f"obstacles.{axis}" for axis in OBSTACLE_AXES}:
            return False
        self.obstacles = obstacle_store(scenario.obstacles)
        return True

    def add_plan(self, name: str, stamp_key: int, t: np.ndarray, x: np.ndarray,
                 y: np.ndarray) -> bool:
        """Keep vehicle ``name``'s planned path of stamp ``stamp_key`` [ns]: t from the plan
        start [s], x [m], y [m].

        Returns:
            whether it is the plan of the vehicle's finished replay and came after that
            replay ended (its report, made without it, can now compare the replay with it).
        """
        plans = self.plans[name]
        finished = self.tracks[name].finished
        late = (finished is not None and finished.stamp_key == stamp_key
                and stamp_key not in plans)
        plans[stamp_key] = (t, x, y)
        while len(plans) > PLANS_KEPT:
            plans.popitem(last=False)
        return late

    def start(self, name: str, command: SteeringCommand, wall: float) -> Replay:
        """Begin replaying ``command`` for vehicle ``name``; returns the new replay
        (:meth:`prepare`, :meth:`ReplayStart.replay` and :meth:`install` in one)."""
        replay = self.prepare(name, command, wall).replay()
        self.install(name, replay)
        return replay

    def prepare(self, name: str, command: SteeringCommand, wall: float) -> ReplayStart:
        """Where and when vehicle ``name``'s replay of ``command`` (arrived at ``wall`` [s])
        starts, with the steering the wheels will really follow; cheap. Integrating it
        (:meth:`ReplayStart.replay`) needs no world, so a node may do it outside its lock,
        then :meth:`install` it."""
        key = command.stamp_ns
        t0 = self.time
        for other in self.tracks.values():
            candidate = other.replay or other.finished
            if (other.name != name and candidate is not None and candidate.stamp_key == key
                    and wall - candidate.created <= GROUP_WINDOW):
                t0 = min(candidate.t0, self.time)
                break
        track = self.tracks[name]
        # The steering error of a stream depends on the seed, the vehicle and how many
        # streams it followed, not on how many poses were published before: the same seed
        # drives the same paths at any rate and time scale.
        index = list(self.tracks).index(name)
        rng = np.random.default_rng([self.disturbance.seed, 0, index, track.streams])
        driven, vehicle = self.disturbance.driven(command, self.scenario.limits(name), rng)
        track.streams += 1
        return ReplayStart(driven, track.pose_at(t0), t0, vehicle, wall, self._resets)

    def install(self, name: str, replay: Replay) -> bool:
        """Make ``replay`` vehicle ``name``'s running one, replacing any other (its history
        after the replay's start is forgotten); False (and nothing changes) if the world was
        reset since it was prepared."""
        if replay.resets != self._resets:
            return False
        track = self.tracks[name]
        track.restart_at(replay.t0)
        track.replay = replay
        if track.mission_start is None:
            track.mission_start = replay.t0
        return True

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
            provisional = replay.provisional
            first = len(replay.t) - provisional
            try:
                replay.advance(self.time - replay.t0)
            except Exception as error:  # the world goes on for the other vehicles
                track.replay = None
                failed.append(f"{track.name}: {type(error).__name__}: {error}\n"
                              + traceback.format_exc())
                continue
            if provisional:
                track.forget_last()
            track.record(replay, first)
            if replay.done:
                track.finished = replay
                track.replay = None
                ended.append(track.name)
        if failed:
            raise ReplayError(ended, failed)
        return ended

    def snapshot(self) -> World:
        """A copy to read while this world goes on (a report made outside a lock): the
        histories are copied, replays shared (a finished one no longer changes)."""
        copy = _copy.copy(self)
        copy.tracks = {name: dataclasses.replace(
            track, t=list(track.t), x=list(track.x), y=list(track.y), yaw=list(track.yaw))
            for name, track in self.tracks.items()}
        copy.plans = {name: OrderedDict(plans) for name, plans in self.plans.items()}
        copy.obstacles = dict(self.obstacles)
        return copy

    def pose(self, name: str) -> Pose:
        """Where vehicle ``name`` is now."""
        return self.tracks[name].pose_at(self.time)

    def measured_pose(self, name: str) -> Pose:
        """Where a (noisy) sensor says vehicle ``name`` is now."""
        return self.disturbance.measured(self.pose(name), self._rng)

    def vehicle_report(self, name: str) -> dict[str, Any] | None:
        track = self.tracks[name]
        replay = track.finished
        if replay is None:
            return None
        t_rel, x, y, yaw = replay.arrays()
        goal = self.goal
        # Clearance and separation over the whole mission (every stream it followed).
        mt, mx, my = track.mission()
        origin = self.mission_origin if self.mission_origin is not None else 0.0
        clearance = min_obstacle_clearance(mx, my, obstacles_from_store(self.obstacles),
                                           np.maximum(mt - origin, 0.0))
        separation = min(
            (min_pair_separation(mx, my, *other.positions_at(mt), goal,
                                 self.scenario.separation_release_radius)
             for other in self.tracks.values() if other.name != name),
            default=math.inf,
        )
        arrival = arrival_time(mt, mx, my, goal)
        deviation = math.nan
        plan = self.plans[name].get(replay.stamp_key)
        if plan is not None:
            pt, px, py = plan
            deviation = max_deviation(x, y, np.interp(t_rel, pt, px), np.interp(t_rel, pt, py))
        return {
            "command_stamp": replay.command.stamp_ns * 1e-9,
            "start_pose": _pose_dict(replay.start.x, replay.start.y, replay.start.yaw),
            "final_pose": _pose_dict(x[-1], y[-1], yaw[-1]),
            "inside_goal": inside_goal(x[-1], y[-1], goal),
            "goal_distance": goal_distance(x[-1], y[-1], goal),
            "min_obstacle_clearance": json_safe(clearance),
            "min_separation": json_safe(separation),
            "max_plan_deviation": json_safe(deviation),
            "plan_matched": plan is not None,
            "duration": replay.duration,
            "samples": int(t_rel.size),
            "arrival_time": json_safe(arrival),
            "replans": track.streams - 1,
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

        arrivals = [v["arrival_time"] for v in vehicles.values()]
        spread = (max(arrivals) - min(arrivals)
                  if vehicles and None not in arrivals else None)
        return {
            "time": self.time,
            "replaying": [name for name, track in self.tracks.items() if track.replay],
            "arrival_spread": spread,
            "goal": {"x": self.goal.x, "y": self.goal.y, "radius": self.goal.radius},
            "all_inside_goal": bool(vehicles) and all(v["inside_goal"] for v in vehicles.values()),
            "min_obstacle_clearance": worst("min_obstacle_clearance", min),
            "min_separation": worst("min_separation", min),
            "max_plan_deviation": worst("max_plan_deviation", max),
            "vehicles": vehicles,
        }
