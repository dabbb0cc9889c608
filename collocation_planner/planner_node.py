"""``planner_node``: the collocation planner as a ROS 2 node (node name ``collocation_planner``).

Thin by design: it keeps the latest world from its topics, and on ``~/plan`` hands a scenario
to the core :class:`~collocation_planner.solve.Planner`, which runs in its own process
(:class:`~collocation_planner.solver_process.SolverProcess`: the node's callbacks cannot slow
it down, and a solver crash answers one call with ``error``), then publishes the result.
Interfaces (issue #3; ``~`` is ``/collocation_planner``):

* subscribes ``/<vehicle>/pose`` (PoseStamped), ``/obstacles`` (MarkerArray of CYLINDERs,
  keyed by ns/id; the scenario file's obstacle i is ``obstacles``/i), ``/goal_pose``
  (PoseStamped: moves the goal centre). Until a topic has spoken, the scenario file's values
  stand (a vehicle with no pose yet plans from its file start; the answer names it in
  ``missing_poses``). A pose that has spoken and then fell silent for more than the
  ``pose_timeout`` parameter [s] (default 2; 0 = never stale) is stale: plan calls are
  refused with status ``stale_pose``, naming the vehicle and the age, until it speaks again.
  Bad input (NaN/inf positions, zero quaternions, NaN or non-positive marker scales, NaN goal
  poses) is refused, logged naming the field and value (once per kind every few seconds),
  and listed in the next plan answer; markers other than CYLINDERs are ignored the same way.
  Poses of vehicles the scenario does not have are ignored and logged once.
* ``~/plan`` (std_srvs/Trigger): plans every vehicle from the latest world; ``message`` is JSON:
  ``success, status, final_time, solve_time_s, iterations, vehicles, checks`` as the CLI has
  them, ``error`` on failure, and ``plan_stamp`` (the header stamp of the published Paths and
  steering streams, [s]), ``warm_start``, ``wall_time_s``, ``start_sources`` (per vehicle
  "pose" or "scenario"), ``goal`` and ``obstacles`` as planned, and what the node heard:
  ``poses_received`` (per vehicle, so far), ``missing_poses``, ``pose_age_s`` (per vehicle,
  since its latest pose arrived), ``pose_latency_s`` (per vehicle, the largest arrival time
  minus header stamp since the previous answer: a backlog would show here) and
  ``rejected_inputs`` (per topic since the previous answer: ``count`` and the latest
  ``errors``). Without a solve: ``{"success": false, "status", "error"}`` with status
  ``invalid_world`` (the world cannot be planned: a vehicle or the whole goal inside an
  obstacle, named by its marker, two vehicles closer than ``min_separation``, or more than
  :data:`~collocation_planner.scenario.MAX_OBSTACLES` obstacles; ``field`` and ``value`` say
  which), ``stale_pose`` (``stale_poses``: vehicle ->
  age [s]), ``busy`` or ``cancelled``. A call while a solve runs is answered at once with
  ``busy`` (not queued: the caller decides whether to wait, cancel or retry). A solve that
  fails answers the core's status: Ipopt's with the most violated constraints, ``timeout``
  (``max_solve_time``), ``cancelled``, ``no_route`` or ``error`` (an exception, logged with
  its traceback).
* ``~/cancel`` (std_srvs/Trigger): stops the running solve within an Ipopt iteration; that
  plan call answers ``"status": "cancelled"``.
* publishes ``/<vehicle>/plan`` (Path), ``/<vehicle>/steering`` (JointTrajectory), both
  latched, ``~/markers`` (MarkerArray, latched) and ``~/progress`` (String JSON: Ipopt
  iteration, objective, infeasibility, and how many poses have arrived, so a caller can see
  that the node keeps listening while it solves).

Parameters: the scenario's (typed, ranged descriptors; every change re-validates the whole
scenario and a refusal names the parameter and value) and ``pose_timeout``.

A failed plan publishes nothing: the last good plan stays latched. Replans start warm from the
last plan only when the problem shape and every setting are unchanged and the world moved by
little (starts, goal and obstacles within :data:`WARM_START_DISTANCE`, yaws within
:data:`WARM_START_YAW`); otherwise the planner starts cold from its route and straight-line
guesses (a warm start that gives no plan is followed by a cold one in the time left, by the
core). ``warm_start`` in the answer says whether the plan came from the warm start. A warm
start in a changed world can settle in a worse local optimum, which is why big changes start
cold.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import re
import threading
import time
import traceback
from collections.abc import Sequence
from functools import partial
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, ParameterType
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from .conversions import (
    ConversionError,
    apply_markers,
    brief,
    error_answer,
    goal_from_msg,
    obstacle_store,
    plan_answer,
    plan_markers,
    plan_to_path,
    plan_to_steering,
    pose_from_msg,
    progress_to_dict,
    stamp_to_seconds,
    world_scenario,
)
from .planner import Planner
from .result import PlanResult, Progress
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
    MAX_OBSTACLES,
    PARAMETER_DEFAULTS,
    Pose,
    Scenario,
    ScenarioError,
    scenario_from_parameters,
)
from .solver_process import SolverProcess

__all__ = ["NODE_NAME", "PlannerNode", "main"]

NODE_NAME = "collocation_planner"

#: Warm-start only if nothing in the world moved more than this [m] ...
WARM_START_DISTANCE = 0.5
#: ... and no start yaw turned more than this [rad].
WARM_START_YAW = 0.35

#: Progress messages at most this often [s] (Ipopt iterates every few ms).
PROGRESS_PERIOD = 0.05
#: Repeated bad poses of one vehicle are reported at most this often [s].
POSE_WARNING_PERIOD = 5.0
#: How often the graph is scanned for pose topics of vehicles not in the scenario [s].
GRAPH_SCAN_PERIOD = 2.0
#: Rejected inputs the plan answer lists per source (the count covers all of them).
REJECTIONS_KEPT = 3

#: Parameters of this node only (not of the scenario).
PLANNER_DEFAULTS: dict[str, Any] = {"pose_timeout": 2.0}

_POSE_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)  # hears any publisher
_OBSTACLE_PARAMETERS = {"obstacles.x", "obstacles.y", "obstacles.radius"}
_POSE_TOPIC = re.compile(r"/([^/]+)/pose")


def _planner_descriptors() -> dict[str, ParameterDescriptor]:
    return {
        "pose_timeout": ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description="a vehicle's pose older than this [s] is stale: plan calls are "
                        "refused naming it; 0 = poses never go stale",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)],
            additional_constraints=">= 0",
        ),
    }


def _check_planner_values(values: dict[str, Any]) -> None:
    value = values["pose_timeout"]
    if not isinstance(value, float) or not math.isfinite(value) or value < 0.0:
        raise ScenarioError("pose_timeout", value, "must be a finite number >= 0")


class PlannerNode(Node):
    """The planner node; see the module docstring for its interfaces.

    Raises (from the constructor):
        ScenarioError, InvalidParameterTypeException, InvalidParameterValueException: the
            scenario parameters are invalid (the message names parameter and value).
    """

    def __init__(self, solver: SolverProcess | Planner | None = None) -> None:
        """Args:
            solver: where plans are solved; by default a :class:`SolverProcess` (its own
                process, so this node's callbacks cannot slow a solve down); a Planner
                solves in this process.
        """
        super().__init__(NODE_NAME)
        self._defaults = {**PARAMETER_DEFAULTS, **PLANNER_DEFAULTS}
        self._values = declare_parameters(
            self, {**scenario_descriptors(), **_planner_descriptors()}, self._defaults
        )
        _check_planner_values(self._values)
        base = self._base_scenario()
        self._names: tuple[str, ...] = base.vehicle_names

        # World inputs, written by subscription callbacks, read by the plan call.
        self._world_lock = threading.Lock()
        self._poses: dict[str, Pose] = {}
        self._pose_counts = {name: 0 for name in self._names}
        #: Monotonic time each vehicle's latest pose arrived [s].
        self._pose_arrivals: dict[str, float] = {}
        #: Largest arrival - header stamp of each vehicle's poses since the last answer [s].
        self._pose_latency: dict[str, float] = {}
        self._obstacles = obstacle_store(base.obstacles)
        self._goal_xy: tuple[float, float] | None = None
        #: Inputs refused since the last plan answer: source -> (count, latest reasons).
        self._rejections: dict[str, tuple[int, list[str]]] = {}
        self._warned_at: dict[str, float] = {}
        self._warned_once: set[str] = set()

        # Inputs never wait for a solve: plan calls run in their own reentrant group (so a
        # second call gets "busy" at once), cancel and housekeeping in a third.
        inputs = MutuallyExclusiveCallbackGroup()
        plans = ReentrantCallbackGroup()
        control = MutuallyExclusiveCallbackGroup()

        self._subscriptions_kept = [
            self.create_subscription(
                PoseStamped, f"/{name}/pose", partial(self._on_pose, name), _POSE_QOS,
                callback_group=inputs,
            )
            for name in self._names
        ]
        self._subscriptions_kept += subscribe_latched_and_live(
            self, MarkerArray, "/obstacles", self._on_obstacles, inputs
        )
        self._subscriptions_kept += subscribe_latched_and_live(
            self, PoseStamped, "/goal_pose", self._on_goal, inputs
        )
        self._path_publishers = {
            name: self.create_publisher(Path, f"/{name}/plan", LATCHED) for name in self._names
        }
        self._steering_publishers = {
            name: self.create_publisher(JointTrajectory, f"/{name}/steering", LATCHED)
            for name in self._names
        }
        self._markers_publisher = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self._progress_publisher = self.create_publisher(String, "~/progress", 10)
        self._plan_service = self.create_service(
            Trigger, "~/plan", self._on_plan, callback_group=plans
        )
        self._cancel_service = self.create_service(
            Trigger, "~/cancel", self._on_cancel, callback_group=control
        )
        self._graph_timer = self.create_timer(
            GRAPH_SCAN_PERIOD, self._scan_graph, callback_group=control
        )
        guard_parameters(
            self, lambda: self._values, _check_planner_values, self._apply_parameters
        )

        # One solver for the node's lifetime, used only from its one solver thread: it keeps
        # each built NLP, so replans cost a solve, not a rebuild.
        self._planner = solver if solver is not None else SolverProcess()
        self._solver = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="collocation_solve"
        )
        self._solver.submit(self._build, base)
        self._busy = threading.Lock()
        self._cancel: threading.Event | None = None
        self._solve_started = 0.0
        self._closing = threading.Event()
        self._last_good: tuple[Scenario, PlanResult] | None = None
        self._last_progress = 0.0
        self.get_logger().info(
            f"ready: vehicles {list(self._names)}, {len(base.obstacles)} obstacles, "
            f"N = {base.nodes}; call {self.resolve_service_name('~/plan')} to plan"
        )

    # -- world inputs --------------------------------------------------------------------------

    def _warn_every(self, key: str, text: str) -> None:
        """Warn, at most once per POSE_WARNING_PERIOD for the same ``key``."""
        now = time.monotonic()
        if now - self._warned_at.get(key, -math.inf) >= POSE_WARNING_PERIOD:
            self._warned_at[key] = now
            self.get_logger().warning(text)

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned_once:
            self._warned_once.add(key)
            self.get_logger().warning(text)

    def _frame_check(self, source: str, frame_id: str) -> None:
        frame = self._values["frame_id"]
        if frame_id and frame_id != frame:
            self._warn_once(
                f"frame:{source}",
                f"{source} is in frame '{frame_id}', the planner works in '{frame}'; "
                "used as is (no transform)",
            )

    def _reject(self, source: str, texts: Sequence[str]) -> None:
        """Remember refused inputs for the next plan answer (the caller logs them)."""
        if not texts:
            return
        with self._world_lock:
            count, kept = self._rejections.get(source, (0, []))
            self._rejections[source] = (count + len(texts), [*kept, *texts][-REJECTIONS_KEPT:])

    def _on_pose(self, name: str, msg: PoseStamped) -> None:
        source = f"/{name}/pose"
        try:
            pose = pose_from_msg(msg, source)
        except ConversionError as error:
            self._reject(source, [str(error)])
            # One line per vehicle and field at most every POSE_WARNING_PERIOD: a stream of
            # bad poses must not flood the log, but each kind of fault is named.
            self._warn_every(f"pose:{error.field}", f"rejected a pose of vehicle '{name}': "
                                                    f"{error}")
            return
        self._frame_check(source, msg.header.frame_id)
        arrival = time.monotonic()
        latency = None
        if msg.header.stamp.sec or msg.header.stamp.nanosec:
            latency = (stamp_to_seconds(self.get_clock().now().to_msg())
                       - stamp_to_seconds(msg.header.stamp))
        with self._world_lock:
            self._poses[name] = pose
            self._pose_counts[name] += 1
            self._pose_arrivals[name] = arrival
            if latency is not None:
                self._pose_latency[name] = max(latency, self._pose_latency.get(name, -math.inf))

    def _on_obstacles(self, msg: MarkerArray) -> None:
        with self._world_lock:
            update = apply_markers(self._obstacles, msg)
            self._obstacles = update.obstacles
            count = len(update.obstacles)
        self._reject("/obstacles", update.rejected + update.ignored)
        for text in brief(update.rejected):
            self.get_logger().warning(f"rejected obstacle {text}")
        for text in brief(update.ignored):
            self.get_logger().warning(f"/obstacles: {text}")
        for frame in update.frames:
            self._frame_check("/obstacles", frame)
        if count > MAX_OBSTACLES:
            self.get_logger().warning(
                f"/obstacles: {count} obstacles now, more than the {MAX_OBSTACLES} the planner "
                "can plan around; plan calls are refused until some are deleted"
            )
        else:
            self.get_logger().info(f"/obstacles: {count} obstacles now")

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            goal = goal_from_msg(msg, radius=1.0)  # the radius stays the parameter's
        except ConversionError as error:
            self._reject("/goal_pose", [str(error)])
            self.get_logger().warning(f"rejected goal: {error}")
            return
        self._frame_check("/goal_pose", msg.header.frame_id)
        with self._world_lock:
            self._goal_xy = (goal.x, goal.y)
        self.get_logger().info(f"/goal_pose: goal centre now ({goal.x:.3f}, {goal.y:.3f})")

    def _scan_graph(self) -> None:
        """Log, once per name, pose topics of vehicles the scenario does not have."""
        for topic, types in self.get_topic_names_and_types():
            match = _POSE_TOPIC.fullmatch(topic)
            if match and match.group(1) not in self._names:
                if "geometry_msgs/msg/PoseStamped" in types:
                    self._warn_once(
                        f"unknown:{match.group(1)}",
                        f"ignoring {topic}: vehicle '{match.group(1)}' is not one of the "
                        f"scenario's vehicles {list(self._names)}",
                    )

    def _base_scenario(self) -> Scenario:
        return scenario_from_parameters(
            {k: v for k, v in self._values.items() if k in PARAMETER_DEFAULTS}
        )

    def _world_scenario(self) -> tuple[Scenario, dict[str, str]]:
        """The parameters' scenario with the latest poses, obstacles and goal.

        Raises:
            ScenarioError: that world cannot be planned (e.g. a vehicle inside an obstacle).
        """
        base = self._base_scenario()
        with self._world_lock:
            poses = dict(self._poses)
            store = dict(self._obstacles)
            goal_xy = self._goal_xy
        sources = {name: ("pose" if name in poses else "scenario") for name in self._names}
        return world_scenario(base, poses, store, goal_xy), sources

    def _stale_poses(self) -> dict[str, float]:
        """Vehicles whose latest pose is older than ``pose_timeout``: name -> age [s]."""
        timeout = self._values["pose_timeout"]
        if timeout <= 0.0:
            return {}
        now = time.monotonic()
        with self._world_lock:
            arrivals = dict(self._pose_arrivals)
        return {name: now - arrivals[name] for name in self._names
                if name in arrivals and now - arrivals[name] > timeout}

    def _input_report(self) -> dict[str, Any]:
        """What the answer says about the inputs; resets the per-answer records."""
        now = time.monotonic()
        with self._world_lock:
            rejections, self._rejections = self._rejections, {}
            latency, self._pose_latency = self._pose_latency, {}
            counts = dict(self._pose_counts)
            arrivals = dict(self._pose_arrivals)
        return {
            "poses_received": counts,
            "missing_poses": [name for name in self._names if name not in arrivals],
            "pose_age_s": {name: (now - arrivals[name] if name in arrivals else None)
                           for name in self._names},
            "pose_latency_s": {name: latency.get(name) for name in self._names},
            "rejected_inputs": {source: {"count": count, "errors": texts}
                                for source, (count, texts) in rejections.items()},
        }

    # -- parameters ----------------------------------------------------------------------------

    def _apply_parameters(self, parameters: list[Parameter]) -> None:
        changed = {p.name for p in parameters}
        self._values = parameter_values(self, self._defaults)
        scenario = self._base_scenario()
        with self._world_lock:
            # The latest writer wins: new obstacle or goal parameters replace what the topics
            # had said.
            if changed & _OBSTACLE_PARAMETERS:
                self._obstacles = obstacle_store(scenario.obstacles)
            if changed & {"goal.x", "goal.y"}:
                self._goal_xy = None
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

    # -- planning ------------------------------------------------------------------------------

    def _build(self, scenario: Scenario) -> None:
        """Build the NLP of the file's problem shape ahead of the first call."""
        try:
            seconds = self._planner.prepare(scenario)
            self.get_logger().info(f"NLP built in {seconds:.2f} s")
        except Exception:  # the plan call will try again and answer with the reason
            self.get_logger().error("building the NLP failed:\n" + traceback.format_exc())

    def _on_plan(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self._closing.is_set():
            answer = error_answer("the node is shutting down", status="cancelled")
        elif not self._busy.acquire(blocking=False):
            answer = error_answer(
                f"busy: a plan has been solving for {time.monotonic() - self._solve_started:.1f}"
                f" s; call {self.resolve_service_name('~/cancel')} to stop it, or call again "
                "when it has answered",
                status="busy",
            )
        else:
            # From here on a cancel call stops this plan, even before its solve has begun.
            self._cancel = threading.Event()
            try:
                answer = self._plan(self._cancel)
            except Exception as error:  # every call gets an answer; the node keeps running
                self.get_logger().error("plan call failed:\n" + traceback.format_exc())
                answer = error_answer(f"internal error: {type(error).__name__}: {error}")
            finally:
                self._cancel = None
                self._busy.release()
        response.success = bool(answer["success"])
        response.message = json.dumps(answer)
        return response

    def _plan(self, cancel: threading.Event) -> dict[str, Any]:
        self._solve_started = time.monotonic()
        stale = self._stale_poses()
        if stale:
            ages = ", ".join(f"{name} ({age:.1f} s ago)" for name, age in stale.items())
            text = (f"no fresh pose for {ages}: older than pose_timeout = "
                    f"{self._values['pose_timeout']} s")
            self.get_logger().warning(f"cannot plan: {text}")
            answer = error_answer(text, status="stale_pose")
            answer["stale_poses"] = stale
            return {**answer, **self._input_report()}
        try:
            scenario, sources = self._world_scenario()
        except ScenarioError as error:
            text = f"{error.field} = {error.value!r}: {error.reason}"
            self.get_logger().warning(f"cannot plan the current world: {text}")
            answer = error_answer(f"the current world cannot be planned: {text}",
                                  status="invalid_world")
            answer.update(field=error.field, value=repr(error.value))
            return {**answer, **self._input_report()}
        warm = self._warm_start_for(scenario)
        self.get_logger().info(
            f"planning {list(self._names)} from {sources} with {len(scenario.obstacles)} "
            f"obstacles, goal ({scenario.goal.x:.2f}, {scenario.goal.y:.2f}), "
            f"{'warm' if warm is not None else 'cold'} start"
        )
        result = self._solve(scenario, warm, cancel)
        # The core follows a warm start that gave no plan with a cold one itself.
        started_warm = result.initial_guess == "warm"
        if warm is not None and not started_warm and result.status not in (
            "cancelled", "timeout",
        ):
            self.get_logger().info("the warm start gave no plan; planned cold instead")
        wall = time.monotonic() - self._solve_started
        if self._closing.is_set():
            return error_answer("the node is shutting down", status="cancelled")
        stamp = self.get_clock().now().to_msg()
        if result.success:
            self._publish_plan(scenario, result.vehicles, stamp)
            self._last_good = (scenario, result)
            self.get_logger().info(
                f"plan: tf = {result.final_time:.2f} s, {result.iterations} iterations, "
                f"{wall:.2f} s; {result.checks}"
            )
        else:
            if result.status == "error":
                self.get_logger().error(f"plan failed with an error: {result.message}")
            self.get_logger().warning(
                f"no plan ({result.status}): {result.message}; the last good plan stays latched"
            )
        answer = plan_answer(result)
        answer.update(
            warm_start=started_warm,
            wall_time_s=wall,
            plan_stamp=stamp_to_seconds(stamp) if result.success else None,
            start_sources=sources,
            goal=[scenario.goal.x, scenario.goal.y, scenario.goal.radius],
            obstacles=[[o.x, o.y, o.radius] for o in scenario.obstacles],
            **self._input_report(),
        )
        return answer

    def _solve(
        self, scenario: Scenario, warm: PlanResult | None, cancel: threading.Event
    ) -> PlanResult:
        """Run one Planner.plan on the solver thread and wait for it."""
        future = self._solver.submit(
            self._planner.plan, scenario, warm_start=warm, progress=self._on_progress,
            cancel=cancel,
        )
        while True:
            try:
                return future.result(timeout=0.2)
            except concurrent.futures.TimeoutError:
                if self._closing.is_set():
                    cancel.set()

    def _warm_start_for(self, scenario: Scenario) -> PlanResult | None:
        """The last good plan if it is a safe warm start for ``scenario`` (see module doc)."""
        if self._last_good is None:
            return None
        previous, result = self._last_good
        if self._planner.shape_for(previous) != self._planner.shape_for(scenario):
            return None
        try:
            same_settings = previous.replace(
                starts=scenario.starts, goal=scenario.goal, obstacles=scenario.obstacles
            ) == scenario
        except ScenarioError:
            return None
        if not same_settings:
            return None
        moves = [math.hypot(a.x - b.x, a.y - b.y) for a, b in zip(previous.starts,
                                                                    scenario.starts)]
        moves.append(math.hypot(previous.goal.x - scenario.goal.x,
                                previous.goal.y - scenario.goal.y))
        moves += [
            math.hypot(a.x - b.x, a.y - b.y) + abs(a.radius - b.radius)
            for a, b in zip(previous.obstacles, scenario.obstacles)
        ]
        turns = [abs(math.remainder(a.yaw - b.yaw, math.tau))
                 for a, b in zip(previous.starts, scenario.starts)]
        if max(moves) <= WARM_START_DISTANCE and max(turns) <= WARM_START_YAW:
            return result
        return None

    def _on_progress(self, progress: Progress) -> None:
        """Runs on the solver thread at every Ipopt iteration."""
        now = time.monotonic()
        if self._closing.is_set() or (
            now - self._last_progress < PROGRESS_PERIOD and progress.iteration != 0
        ):
            return
        self._last_progress = now
        document = progress_to_dict(progress)
        with self._world_lock:
            document["poses_received"] = dict(self._pose_counts)
        self._progress_publisher.publish(String(data=json.dumps(document)))

    def _publish_plan(self, scenario: Scenario, plans: Sequence[Any], stamp: Any) -> None:
        frame = scenario.frame_id
        # Paths first: a simulator replaying the steering can then compare with them.
        for plan in plans:
            self._path_publishers[plan.name].publish(
                plan_to_path(plan, scenario.vehicle, frame, stamp)
            )
        for plan in plans:
            self._steering_publishers[plan.name].publish(plan_to_steering(plan, frame, stamp))
        self._markers_publisher.publish(plan_markers(scenario, plans, frame, stamp))

    def _on_cancel(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        cancel = self._cancel
        if cancel is None:
            response.success = False
            response.message = json.dumps(error_answer("no solve is running", status="idle"))
        else:
            cancel.set()
            self.get_logger().info("cancel requested")
            response.success = True
            response.message = json.dumps({
                "success": True,
                "status": "cancel_requested",
                "message": "the running solve stops within an iteration; its plan call "
                           "answers 'cancelled'",
            })
        return response

    # -- shutdown ------------------------------------------------------------------------------

    def close(self) -> None:
        """Stop a running solve, let its plan call answer, and stop the solver thread.

        Called while the context is still valid, so that the interrupted call still gets its
        "cancelled" answer; takes about a second at most.
        """
        self._closing.set()
        cancel = self._cancel
        if cancel is not None:
            cancel.set()
        if self._busy.acquire(timeout=5.0):
            self._busy.release()
        if cancel is not None:
            time.sleep(0.1)  # rclpy sends the answer right after the callback returns
        self._solver.shutdown(wait=True, cancel_futures=True)
        self._planner.close()


def main(args: list[str] | None = None) -> int:
    """``ros2 run collocation_planner planner_node --ros-args --params-file SCENARIO.yaml``.

    Returns:
        0 after a normal shutdown (SIGINT or SIGTERM included), 2 when the parameters are
        invalid.
    """
    return run_node(args, NODE_NAME, PlannerNode, lambda: MultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    raise SystemExit(main())
