"""``planner_node``: the collocation planner as a ROS 2 node (node name ``collocation_planner``).

Glue only: subscription callbacks convert messages into the core's
:class:`~collocation_planner.runtime.inputs.PlannerInputs`; a plan call (the ``~/plan`` Trigger
service, or the ``~/plan_paths`` action) asks that for the world, hands it to the solver, and
publishes the result. The interfaces are listed in the README ("ROS 2 interfaces").

Concurrency, in two sentences: every callback runs on one multi-threaded executor, and a plan
call blocks its executor thread while the solver process (:class:`SolverProcess`, its own
interpreter) computes, so inputs and cancel requests keep being served meanwhile. A
:class:`~collocation_planner.runtime.plan_gate.PlanGate` admits one plan at a time: a Trigger call
while one runs answers ``busy``, an action goal preempts it.
"""

from __future__ import annotations

import json
import time
import traceback
from functools import partial
from typing import Any

from nav_msgs.msg import Path
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import MarkerArray

from collocation_planner.problem.scenario import OBSTACLE_AXES, Circle, Pose, ScenarioError
from collocation_planner.runtime.inputs import (
    PlannerInputs,
    obstacle_store,
    vehicles_in_goal,
    warm_start_allowed,
)
from collocation_planner.runtime.plan_gate import PlanGate, Ticket
from collocation_planner.runtime.receding import ReplanRequest
from collocation_planner.solve.solver_process import SolverProcess

from .answers import PlanOutcome, progress_document, refused_stream
from .conversions import (
    ConversionError,
    plan_markers,
    plan_to_path,
    samples_to_path,
    stamp_to_seconds,
    steering_streams,
)
from .main import run_node
from .params import (
    declare_node_parameters,
    guard_parameters,
    parameter_values,
    scenario_of,
)
from .plan_action import PlanPathsServer
from .plan_service import PlanServices
from .planner_inputs import PlannerSubscriptions
from .qos import LATCHED
from .replanner import Replanner

__all__ = ["NODE_NAME", "PlannerNode", "main"]

NODE_NAME = "collocation_planner"

#: Progress messages at most this often [s] (Ipopt iterates every few ms).
PROGRESS_PERIOD = 0.05
#: How often the graph is scanned for pose topics of vehicles not in the scenario [s].
GRAPH_SCAN_PERIOD = 2.0
_OBSTACLE_PARAMETERS = {f"obstacles.{axis}" for axis in OBSTACLE_AXES}


class PlannerNode(Node):
    """The planner node; see the README for its interfaces.

    Args:
        solver: where plans are solved; by default a :class:`SolverProcess`; a Planner
            solves in this process.

    Raises (from the constructor):
        ScenarioError, InvalidParameterTypeException, InvalidParameterValueException: the
            parameters are invalid (the message names parameter and value).
    """

    def __init__(self, solver: Any = None) -> None:
        super().__init__(NODE_NAME)
        self._rows, self._values, base = declare_node_parameters(self, "planner")
        self._names = base.vehicle_names
        self._inputs = PlannerInputs(self._names, base.obstacles)
        self._gate = PlanGate()
        #: Set by close(): plan calls are answered "cancelled" from then on.
        self.closing = False
        #: The plan being followed: its scenario, result and publication time [s, monotonic].
        self._last_good: tuple[Any, Any, float] | None = None
        self._last_progress = 0.0
        self._planner = solver if solver is not None else SolverProcess()

        self._plans = ReentrantCallbackGroup()  # plan calls block while they solve
        self._control = MutuallyExclusiveCallbackGroup()
        self._subscriptions_kept = PlannerSubscriptions(
            self, self._inputs, lambda: self._values["frame_id"],
            MutuallyExclusiveCallbackGroup())
        self._path_publishers = {
            name: self.create_publisher(Path, f"/{name}/plan", LATCHED) for name in self._names}
        self._steering_publishers = {
            name: self.create_publisher(JointTrajectory, f"/{name}/steering", LATCHED)
            for name in self._names}
        self._markers_publisher = self.create_publisher(MarkerArray, "~/markers", LATCHED)
        self._progress_publisher = self.create_publisher(String, "~/progress", 10)
        self._plan_services = PlanServices(self, self._plans, self._control)
        self._kept = [
            self.create_timer(GRAPH_SCAN_PERIOD, self._subscriptions_kept.scan_graph,
                              callback_group=self._control),
        ]
        self._action = PlanPathsServer(self, self._plans)
        self._replanner = Replanner(self, self._plans)
        guard_parameters(self, lambda: self._values, self._apply_parameters)
        # The NLP of the file's shape is built ahead of the first call, on an executor
        # thread, so that the constructor returns at once.
        self._build_timer = self.create_timer(0.0, partial(self._build, base),
                                              callback_group=MutuallyExclusiveCallbackGroup())
        self.get_logger().info(
            f"ready: vehicles {list(self._names)}, {len(base.obstacles)} obstacles, "
            f"{base.collocation.summary(base.nodes)}; call "
            f"{self.resolve_service_name('~/plan')} to plan")

    @property
    def vehicle_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def inputs(self) -> PlannerInputs:
        return self._inputs

    @property
    def followed(self) -> tuple[Any, Any, float] | None:
        """The last good plan: (scenario, PlanResult, monotonic publication time [s])."""
        return self._last_good

    @property
    def values(self) -> dict[str, Any]:
        """The node's current parameter values."""
        return self._values

    @property
    def gate(self) -> PlanGate:
        """Admits one plan at a time (the action server preempts through it)."""
        return self._gate

    def _apply_parameters(self, parameters: list[Any]) -> None:
        changed = {p.name for p in parameters}
        self._values = parameter_values(self, self._rows)
        # The latest writer wins: new obstacle or goal parameters replace what topics said.
        if changed & _OBSTACLE_PARAMETERS:
            self._inputs.set_obstacles(obstacle_store(scenario_of(self._values).obstacles))
        if changed & {"goal.x", "goal.y"}:
            self._inputs.set_goal(None)
        if changed & {"collocation.method", "collocation.segments", "collocation.degree"}:
            # The next plan builds (or takes from the cache) the NLP of the new method.
            scenario = scenario_of(self._values)
            self.get_logger().info(
                f"plans now use {scenario.collocation.summary(scenario.nodes)}")
        if "replan_period" in changed:
            self._replanner.restart()
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

    # -- planning ----------------------------------------------------------------------------

    def _build(self, scenario: Any) -> None:
        self._build_timer.cancel()
        try:
            self.get_logger().info(f"NLP built in {self._planner.prepare(scenario):.2f} s")
        except Exception:  # the plan call will try again and answer with the reason
            self.get_logger().error("building the NLP failed:\n" + traceback.format_exc())

    def plan(self, ticket: Ticket, starts: dict[str, Pose] | None = None,
             goal: Circle | None = None, max_solve_time: float = 0.0,
             progress: Any = None, warm: Any = None,
             replan: ReplanRequest | None = None) -> PlanOutcome:
        """Plan the current world (with a request's overrides) and publish a good plan.

        ``warm`` is a warm start chosen by the caller (receding-horizon replanning); by
        default the last good plan is one when the world moved by little.
        A ``replan`` (receding horizon) plans in its world
        (:meth:`PlannerInputs.request_world <collocation_planner.runtime.inputs.PlannerInputs.
        request_world>`).
        Never raises: every failure is an outcome (the caller answers it).
        """
        if self.closing:
            # An action goal or a replan tick that got its ticket during close(): the solver
            # process is stopped (or stopping), and a solve now would start a new one.
            return PlanOutcome.shutting_down()
        try:
            return self._plan(ticket, starts, goal, max_solve_time, progress, warm, replan)
        except Exception as error:  # every call gets an answer; the node keeps running
            self.get_logger().error("plan call failed:\n" + traceback.format_exc())
            return PlanOutcome.refused("error", f"internal error: {type(error).__name__}: "
                                                f"{error}")

    def _plan(self, ticket: Ticket, starts: dict[str, Pose] | None, goal: Circle | None,
              max_solve_time: float, progress: Any, warm: Any,
              replan: ReplanRequest | None) -> PlanOutcome:
        now = time.monotonic()
        stale, text = self._inputs.stale_text(self._values["pose_timeout"], now)
        if stale:
            self.get_logger().warning(f"cannot plan: {text}")
            return PlanOutcome.refused("stale_pose", text, self._inputs, now, stale_poses=stale)
        try:
            scenario, sources = self._inputs.request_world(
                scenario_of(self._values), starts, goal, max_solve_time, replan)
        except ScenarioError as error:
            self.get_logger().warning(f"cannot plan the current world: {error}")
            return PlanOutcome.invalid("invalid_world", error,
                                       "the current world cannot be planned", self._inputs, now)
        if replan is None and vehicles_in_goal(scenario):
            return self._at_goal(ticket, scenario, sources)
        if warm is None and self._last_good is not None and warm_start_allowed(
                self._last_good[0], scenario,
                lambda a, b: self._planner.shape_for(a) == self._planner.shape_for(b)):
            warm = self._last_good[1]
        self.get_logger().info(
            f"planning {list(self._names)} from {sources} with {len(scenario.obstacles)} "
            f"obstacles, goal ({scenario.goal.x:.2f}, {scenario.goal.y:.2f}), "
            f"{'warm' if warm is not None else 'cold'} start")
        result = self._planner.plan(scenario, warm_start=warm, cancel=ticket.event,
                                    progress=partial(self._on_progress, progress))
        stamp = self.get_clock().now().to_msg()
        paths, steering, streams_s = (), (), None
        if result.success:
            try:
                steering = steering_streams(scenario, result.vehicles, stamp)
            except ConversionError as error:
                result = refused_stream(result, error)
        status = ticket.status(result.status)
        if result.success:
            paths, streams_s = self._publish(
                scenario, result.vehicles, steering, stamp, ticket.started)
            self._last_good = (scenario, result, time.monotonic())
            self.get_logger().info(f"plan: tf = {result.final_time:.2f} s, {result.iterations} "
                                   f"iterations; {result.checks}")
        else:
            if status == "error":
                self.get_logger().error(f"plan failed with an error: {result.message}")
            self.get_logger().warning(
                f"no plan ({status}): {result.message}; the last good plan stays latched")
        return PlanOutcome(
            status=status, error="" if result.success else result.message, result=result,
            scenario=scenario, sources=sources, inputs=self._inputs.report(time.monotonic()),
            wall_time_s=time.monotonic() - ticket.started, streams_s=streams_s,
            warm_start=result.initial_guess == "warm",
            plan_stamp=stamp_to_seconds(stamp) if result.success else None,
            paths=paths, steering=steering)

    def _on_progress(self, forward: Any, progress: Any) -> None:
        """At every Ipopt iteration, on the plan call's thread."""
        now = time.monotonic()
        if now - self._last_progress < PROGRESS_PERIOD and progress.iteration != 0:
            return
        self._last_progress = now
        document = progress_document(progress, self._inputs.pose_counts())
        self._progress_publisher.publish(String(data=json.dumps(document)))
        if forward is not None:
            forward(progress)

    def _at_goal(self, ticket: Ticket, scenario: Any, sources: dict[str, str]) -> PlanOutcome:
        """Every vehicle is inside the goal: the answer holds each where it is, and nothing
        is published (a plan would last hundredths of a second, its stream points closer
        than a follower accepts)."""
        stamp = self.get_clock().now().to_msg()
        paths = tuple(samples_to_path([0.0], [pose.x], [pose.y], [pose.yaw], scenario.frame_id,
                                      stamp) for pose in scenario.starts)
        self.get_logger().info("plan: every vehicle is inside the goal already; nothing to "
                               "plan, nothing published")
        now = time.monotonic()
        return PlanOutcome.at_goal(scenario, sources, self._inputs.report(now), paths,
                                   now - ticket.started)

    def _publish(self, scenario: Any, plans: Any, steering: tuple, stamp: Any,
                 started: float) -> tuple[tuple, float]:
        """Publish a good plan and its checked ``steering`` streams; returns the Path
        messages sent and the time from ``started`` [s, monotonic] until the steering
        streams were out [s].

        The streams go first, since the vehicles wait for them; the dense paths (a
        simulator compares a replay with them when it ends) and the markers follow.
        """
        frame = scenario.frame_id
        for plan, stream in zip(plans, steering):
            self._steering_publishers[plan.name].publish(stream)
        streams_s = time.monotonic() - started
        paths = tuple(plan_to_path(plan, scenario.limits(plan.name), frame, stamp)
                      for plan in plans)
        for plan, path in zip(plans, paths):
            self._path_publishers[plan.name].publish(path)
        self._markers_publisher.publish(plan_markers(scenario, plans, frame, stamp))
        return paths, streams_s

    def close(self) -> None:
        """Stop a running solve and let its call answer (the context is still valid), then
        stop the solver process; about a second at most."""
        self.closing = True
        if self._gate.stop("shutdown"):
            self._gate.wait_idle(5.0)
            time.sleep(0.1)  # rclpy sends the answer right after the callback returns
        self._action.destroy()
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
