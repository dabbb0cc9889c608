"""What the planner node has heard, as plain Python: poses, obstacles, goal, rejections, and
the warm-start policy.

The planner node's subscription callbacks write into one :class:`PlannerInputs`; a plan call
reads the world from it (:meth:`PlannerInputs.world`) and reports what was heard
(:meth:`PlannerInputs.report`). It is thread-safe (callbacks and plan calls run on different
executor threads) and imports no ROS, so the bookkeeping is tested without a node.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from collocation_planner.problem.scenario import Circle, Pose, Scenario, ScenarioError
from collocation_planner.runtime.receding import ReplanRequest, replan_world
from collocation_planner.simulation.replay import inside_goal

__all__ = [
    "OBSTACLE_LOG_PERIOD",
    "OBSTACLE_NAMESPACE",
    "WARM_START_DISTANCE",
    "WARM_START_YAW",
    "MarkerKey",
    "PlannerInputs",
    "Throttle",
    "brief",
    "obstacle_store",
    "obstacles_from_store",
    "vehicles_in_goal",
    "warm_start_allowed",
    "world_scenario",
]

#: Marker namespace of the scenario file's obstacles: obstacle i is key (OBSTACLE_NAMESPACE, i),
#: so a MarkerArray with that namespace edits the file's obstacles in place.
OBSTACLE_NAMESPACE = "obstacles"

#: Warm-start only if nothing in the world moved more than this [m] ...
WARM_START_DISTANCE = 0.5
#: ... and no start yaw turned more than this [rad]: a warm start in a much changed world can
#: settle in a worse local optimum than a cold plan finds.
WARM_START_YAW = 0.35

#: Rejected inputs a report lists per source (its count covers all of them).
REJECTIONS_KEPT = 3

#: "N obstacles now" at most this often [s] for the same N (both nodes log it): a storm of
#: DELETEALL arrays logs a few lines, a new count is always logged.
OBSTACLE_LOG_PERIOD = 1.0

MarkerKey = tuple[str, int]


def obstacle_store(obstacles: Sequence[Circle]) -> dict[MarkerKey, Circle]:
    """Obstacles keyed as markers: the scenario's obstacle i is ``("obstacles", i)``."""
    return {(OBSTACLE_NAMESPACE, i): circle for i, circle in enumerate(obstacles)}


def obstacles_from_store(store: Mapping[MarkerKey, Circle]) -> tuple[Circle, ...]:
    """The obstacles of a store, in key order (so the same world gives the same NLP)."""
    return tuple(store[key] for key in sorted(store))


def brief(texts: Sequence[str], limit: int = 5) -> list[str]:
    """At most ``limit`` of ``texts``, then one line saying how many more there were (so that
    a MarkerArray of thousands of bad markers does not flood the log)."""
    if len(texts) <= limit:
        return list(texts)
    return [*texts[:limit], f"... and {len(texts) - limit} more like these"]


def world_scenario(
    base: Scenario,
    starts: Mapping[str, Pose],
    store: Mapping[MarkerKey, Circle],
    goal: Circle | None,
) -> Scenario:
    """``base`` (the parameters' scenario) in the world the topics describe.

    Args:
        base: the scenario of the parameters.
        starts: the latest pose of each vehicle that has one; the others keep their start.
        store: the obstacles, keyed as markers (:func:`obstacle_store`).
        goal: the goal circle to plan to, or None for the parameters' goal.

    Raises:
        ScenarioError: that world cannot be planned (a vehicle inside an obstacle, the goal
            covered, too many obstacles); an obstacle at fault is named by the marker it came
            from, e.g. ``obstacle 2 (marker test/7)``, and kept in ``obstacle`` as its index.
    """
    poses = tuple(starts.get(name, start) for name, start in zip(base.vehicle_names, base.starts))
    obstacles = tuple(dataclasses.replace(store[key], label=f"marker {key[0]}/{key[1]}")
                      for key in sorted(store))
    return base.replace(starts=poses, obstacles=obstacles,
                        goal=base.goal if goal is None else goal)


def vehicles_in_goal(scenario: Scenario) -> bool:
    """Whether every vehicle of ``scenario`` starts inside its goal circle, as a plan's
    checks count one in (:func:`~collocation_planner.simulation.replay.inside_goal`):
    nothing to plan.

    Such a plan would be a few hundredths of a second long, its stream points closer than
    any follower accepts; a node answers it at once instead (docs/answer_limits.md).
    """
    goal = scenario.goal
    return all(inside_goal(start.x, start.y, goal) for start in scenario.starts)


def warm_start_allowed(previous: Scenario, scenario: Scenario,
                       same_shape: Callable[[Scenario, Scenario], bool]) -> bool:
    """Whether a plan of ``previous`` is a safe warm start for ``scenario``: the same problem
    shape and settings, and a world that moved by little (starts, goal and obstacles within
    :data:`WARM_START_DISTANCE`, yaws within :data:`WARM_START_YAW`)."""
    if not same_shape(previous, scenario):
        return False
    try:
        same_settings = previous.replace(
            starts=scenario.starts, goal=scenario.goal, obstacles=scenario.obstacles
        ) == scenario
    except ScenarioError:
        return False
    if not same_settings:
        return False
    moves = [math.hypot(a.x - b.x, a.y - b.y) for a, b in zip(previous.starts, scenario.starts)]
    moves.append(math.hypot(previous.goal.x - scenario.goal.x,
                            previous.goal.y - scenario.goal.y))
    moves += [math.hypot(a.x - b.x, a.y - b.y) + abs(a.radius - b.radius)
              for a, b in zip(previous.obstacles, scenario.obstacles)]
    turns = [abs(math.remainder(a.yaw - b.yaw, math.tau))
             for a, b in zip(previous.starts, scenario.starts)]
    return max(moves) <= WARM_START_DISTANCE and max(turns) <= WARM_START_YAW


class PlannerInputs:
    """The latest world the planner node heard, and what it heard since the last answer.

    Args:
        vehicle_names: the scenario's vehicles (poses of others are not recorded here).
        obstacles: the scenario file's obstacles (markers ``obstacles``/i).

    Times are monotonic seconds the caller passes in, so that tests need no clock.
    """

    def __init__(self, vehicle_names: Sequence[str], obstacles: Sequence[Circle]) -> None:
        self._names = tuple(vehicle_names)
        self._lock = threading.Lock()
        self._poses: dict[str, Pose] = {}
        self._counts = {name: 0 for name in self._names}
        self._arrivals: dict[str, float] = {}
        self._latency: dict[str, float] = {}
        self._obstacles = obstacle_store(obstacles)
        self._goal_xy: tuple[float, float] | None = None
        self._rejections: dict[str, tuple[int, list[str]]] = {}

    @property
    def vehicle_names(self) -> tuple[str, ...]:
        return self._names

    def poses(self) -> dict[str, Pose]:
        """The latest pose of every vehicle that has one."""
        with self._lock:
            return dict(self._poses)

    def pose_counts(self) -> dict[str, int]:
        """Poses heard per vehicle so far."""
        with self._lock:
            return dict(self._counts)

    def record_pose(self, name: str, pose: Pose, arrival: float, latency: float | None) -> None:
        """A valid pose of ``name`` arrived at ``arrival`` [s], ``latency`` [s] after its stamp
        (None: unstamped)."""
        with self._lock:
            self._poses[name] = pose
            self._counts[name] += 1
            self._arrivals[name] = arrival
            if latency is not None:
                self._latency[name] = max(latency, self._latency.get(name, -math.inf))

    def set_obstacles(self, store: Mapping[MarkerKey, Circle]) -> None:
        with self._lock:
            self._obstacles = dict(store)

    def update_obstacles(self, change: Callable[[dict[MarkerKey, Circle]], Any]) -> Any:
        """Apply ``change(store) -> result`` (with ``result.obstacles`` the new store) under
        the lock, so that two updates cannot interleave; returns the result."""
        with self._lock:
            result = change(dict(self._obstacles))
            self._obstacles = dict(result.obstacles)
            return result

    def set_goal(self, xy: tuple[float, float] | None) -> None:
        """The goal centre from ``/goal_pose`` [m], or None for the parameters' goal."""
        with self._lock:
            self._goal_xy = xy

    def reject(self, source: str, texts: Sequence[str]) -> None:
        """Remember refused inputs for the next report (the caller logs them)."""
        if not texts:
            return
        with self._lock:
            count, kept = self._rejections.get(source, (0, []))
            self._rejections[source] = (count + len(texts), [*kept, *texts][-REJECTIONS_KEPT:])

    def world(self, base: Scenario, overrides: Mapping[str, Pose] | None = None,
              goal: Circle | None = None) -> tuple[Scenario, dict[str, str]]:
        """The scenario to plan now and where each start came from.

        Args:
            base: the parameters' scenario.
            overrides: explicit start poses by vehicle (a request's), before the heard ones.
            goal: an explicit goal circle (a request's), before ``/goal_pose``.

        Returns:
            the scenario and, per vehicle, ``"request"``, ``"pose"`` or ``"scenario"``.

        Raises:
            ScenarioError: that world cannot be planned (see :func:`world_scenario`).
        """
        overrides = dict(overrides or {})
        with self._lock:
            poses = {**self._poses, **overrides}
            store = dict(self._obstacles)
            goal_xy = self._goal_xy
        if goal is None and goal_xy is not None:
            goal = Circle(goal_xy[0], goal_xy[1], base.goal.radius)
        sources = {name: ("request" if name in overrides else
                          "pose" if name in poses else "scenario") for name in self._names}
        return world_scenario(base, poses, store, goal), sources

    def request_world(
        self, base: Scenario, starts: Mapping[str, Pose] | None = None,
        goal: Circle | None = None, max_solve_time: float = 0.0,
        replan: ReplanRequest | None = None,
    ) -> tuple[Scenario, dict[str, str]]:
        """:meth:`world` for one plan call: a request's ``max_solve_time`` [s] (0 = the
        parameter's) and, for a receding-horizon ``replan``, its world
        (:func:`~.receding.replan_world`; validated without the obstacle margin first, which
        that gives back where the starts allow it).

        Raises:
            ScenarioError: that world cannot be planned, naming field and value.
        """
        if max_solve_time > 0.0:
            base = base.replace(solver=dataclasses.replace(base.solver,
                                                           max_solve_time=max_solve_time))
        if replan is None:
            return self.world(base, starts, goal)
        scenario, sources = self.world(base.replace(obstacle_margin=0.0), starts, goal)
        return replan_world(scenario, base.obstacle_margin, replan.separation_margin,
                            replan.obstacle_lead), sources

    def stale_text(self, timeout: float, now: float) -> tuple[dict[str, float], str]:
        """(:meth:`stale` poses, the sentence that refuses a plan for them, '' if none)."""
        stale = self.stale(timeout, now)
        if not stale:
            return stale, ""
        ages = ", ".join(f"{name} ({age:.1f} s ago)" for name, age in stale.items())
        return stale, f"no fresh pose for {ages}: older than pose_timeout = {timeout} s"

    def stale(self, timeout: float, now: float) -> dict[str, float]:
        """Vehicles whose latest pose is older than ``timeout`` [s] (0 = never): name -> age."""
        if timeout <= 0.0:
            return {}
        with self._lock:
            arrivals = dict(self._arrivals)
        return {name: now - arrivals[name] for name in self._names
                if name in arrivals and now - arrivals[name] > timeout}

    def pose_ages(self, now: float) -> dict[str, float | None]:
        """How old each vehicle's latest pose is at ``now`` [s] (None: none heard yet)."""
        with self._lock:
            arrivals = dict(self._arrivals)
        return {name: now - arrivals[name] if name in arrivals else None
                for name in self._names}

    def report(self, now: float) -> dict[str, Any]:
        """What an answer says about the inputs; resets the per-answer records (latency and
        rejections)."""
        with self._lock:
            rejections, self._rejections = self._rejections, {}
            latency, self._latency = self._latency, {}
            counts = dict(self._counts)
            arrivals = dict(self._arrivals)
        return {
            "poses_received": counts,
            "missing_poses": [name for name in self._names if name not in arrivals],
            "pose_age_s": {name: (now - arrivals[name] if name in arrivals else None)
                           for name in self._names},
            "pose_latency_s": {name: latency.get(name) for name in self._names},
            "rejected_inputs": {source: {"count": count, "errors": texts}
                                for source, (count, texts) in rejections.items()},
        }


class Throttle:
    """Say a thing at most once per ``period`` [s] for each key (``period`` inf: once ever),
    so that a flood of bad input names each kind of fault without flooding the log."""

    def __init__(self, period: float) -> None:
        self.period = period
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()

    def due(self, key: str, now: float) -> bool:
        """Whether a message for ``key`` may be said at ``now`` [s] (and record it if so)."""
        with self._lock:
            last = self._last.get(key)
            if last is not None and now - last < self.period:
                return False
            self._last[key] = now
            return True
