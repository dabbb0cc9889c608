"""``planner_node``: the collocation planner as a ROS 2 managed node (node name
``collocation_planner``; its interfaces are listed in the README, "ROS 2 interfaces"). Glue
only: a plan call (the ``~/plan`` Trigger service, or the ``~/plan_paths`` action) asks the
inputs heard (:class:`~collocation_planner.runtime.inputs.PlannerInputs`) for the world,
hands it to the solver, and publishes the result.

A lifecycle node, as Nav2's planner server is (standard ``~/get_state``, ``~/change_state``
...): ``configure`` validates the parameters, makes the interfaces
(:class:`~.interfaces.PlannerInterfaces`) and builds the NLP ahead; ``activate`` lets
plans run; ``deactivate`` stops a running plan and answers new ones ``inactive``; ``cleanup``
and ``shutdown`` destroy the interfaces and stop the solver process. ``autostart`` (default)
configures and activates it at start-up. ``/diagnostics`` comes in every state.

Concurrency, in two sentences: every callback runs on one multi-threaded executor, and a plan
call blocks its executor thread while the solver process (:class:`SolverProcess`, its own
interpreter) computes, so inputs and cancel requests keep being served meanwhile. A
:class:`~collocation_planner.runtime.plan_gate.PlanGate` admits one plan at a time: a Trigger call
while one runs answers ``busy``, an action goal preempts it.
"""

from __future__ import annotations

import time
import traceback
from functools import partial
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from collocation_planner.problem.scenario import Circle, Pose, ScenarioError
from collocation_planner.runtime.inputs import vehicles_in_goal, warm_start_allowed
from collocation_planner.runtime.plan_gate import PlanGate, Ticket
from collocation_planner.runtime.receding import ReplanRequest
from collocation_planner.solve.solver_process import SolverProcess

from ..conversions import ConversionError, stamp_to_seconds, steering_streams
from ..main import run_node
from ..params import (
    checked_scenario,
    declare_node_parameters,
    guard_parameters,
    parameter_values,
    scenario_of,
)
from .action import PlanPathsServer
from .answers import PlanOutcome, refused_stream
from .health import PlannerHealthPublisher, logged_transition
from .interfaces import PlannerInterfaces
from .service import PlanServices

__all__ = ["NODE_NAME", "PlannerNode", "main"]

NODE_NAME = "collocation_planner"

#: How long deactivate waits for a running plan to answer [s] (a cancel takes < 1 s).
DEACTIVATE_WAIT = 5.0
_DONE, _FAILED = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE


class PlannerNode(LifecycleNode):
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
        self.vehicle_names: tuple[str, ...] = base.vehicle_names
        #: Admits one plan at a time (the action server preempts through it).
        self.gate = PlanGate()
        #: Set by close(): plan calls are answered "cancelled" from then on.
        self.closing = False
        #: The lifecycle state's label, as the transitions leave it.
        self.state = "unconfigured"
        #: The plan being followed: its scenario, result and publication time [s, monotonic].
        self._last_good: tuple[Any, Any, float] | None = None
        self._planner = solver if solver is not None else SolverProcess()
        self._interfaces: PlannerInterfaces | None = None
        self._plans = ReentrantCallbackGroup()  # plan calls block while they solve
        self._control = MutuallyExclusiveCallbackGroup()
        # A call in any lifecycle state is answered ("inactive" unless active).
        self._plan_services = PlanServices(self, self._plans, self._control)
        self._action = PlanPathsServer(self, self._plans)
        guard_parameters(self, lambda: self._values, self._apply_parameters)
        self.health = PlannerHealthPublisher(self, self._planner)
        if not self._values["autostart"]:
            self.get_logger().info(f"unconfigured (autostart false): configure and activate "
                                   f"it through {self.resolve_service_name('~/change_state')}")
        elif self.trigger_configure() != _DONE or self.trigger_activate() != _DONE:
            raise ScenarioError("autostart", True, "configure or activate failed (logged)")

    @property
    def inputs(self) -> Any:
        """The inputs heard (:class:`PlannerInputs`), or None while unconfigured."""
        return self._interfaces.inputs if self._interfaces is not None else None

    @property
    def followed(self) -> tuple[Any, Any, float] | None:
        """The last good plan: (scenario, PlanResult, monotonic publication time [s])."""
        return self._last_good

    @property
    def values(self) -> dict[str, Any]:
        """The node's current parameter values."""
        return self._values

    def _apply_parameters(self, parameters: list[Any]) -> None:
        changed = {p.name for p in parameters}
        self._values = parameter_values(self, self._rows)
        if self._interfaces is not None:  # else configure reads them all
            self._interfaces.apply(changed, self._values, self.state == "active")
        self.get_logger().info(f"parameters changed: {sorted(changed)}")

    # -- lifecycle -----------------------------------------------------------------------------

    @logged_transition
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self._values = parameter_values(self, self._rows)
            scenario = checked_scenario(self._values)
        except ScenarioError as error:
            self.get_logger().error(f"configure failed: {error}")
            return _FAILED
        self._interfaces = PlannerInterfaces(self, scenario, self._plans, self._control,
                                             self._planner)
        self.state = "inactive"
        self.get_logger().info("configured")
        return _DONE

    @logged_transition
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.state = "active"
        self._interfaces.replanner.restart()
        scenario = scenario_of(self._values)
        self.get_logger().info(
            f"ready: vehicles {list(self.vehicle_names)}, {len(scenario.obstacles)} obstacles, "
            f"{scenario.collocation.summary(scenario.nodes)}; call "
            f"{self.resolve_service_name('~/plan')} to plan")
        return super().on_activate(state)

    @logged_transition
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.state = "inactive"
        self._interfaces.replanner.stop()
        if self.gate.stop("deactivated"):
            self.gate.wait_idle(DEACTIVATE_WAIT)
        self.get_logger().info("inactive: plan calls are answered 'inactive'")
        return super().on_deactivate(state)

    @logged_transition
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._release()
        self.get_logger().info("unconfigured: interfaces destroyed, solver process stopped")
        return super().on_cleanup(state)

    @logged_transition
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.closing = True
        if self.gate.stop("shutdown"):
            self.gate.wait_idle(DEACTIVATE_WAIT)
            time.sleep(0.1)  # rclpy sends the answer right after the callback returns
        self._action.destroy()
        self._release()
        self.state = "finalized"
        return super().on_shutdown(state)

    def _release(self) -> None:  # the solver process starts again on demand
        if self._interfaces is not None:
            self._interfaces.destroy()
            self._interfaces = None
        self._last_good = None
        self._planner.close()
        self.state = "unconfigured"

    # -- planning ----------------------------------------------------------------------------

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
        if self.state != "active":
            return PlanOutcome.inactive(self.state, self.resolve_service_name("~/change_state"))
        try:
            outcome = self._plan(ticket, starts, goal, max_solve_time, progress, warm, replan)
        except Exception as error:  # every call gets an answer; the node keeps running
            self.get_logger().error("plan call failed:\n" + traceback.format_exc())
            outcome = PlanOutcome.refused("error", f"internal error: {type(error).__name__}: "
                                                   f"{error}")
        if ticket.reason == "deactivated":
            outcome = outcome.deactivated()
        self.health.record(outcome)
        return outcome

    def _plan(self, ticket: Ticket, starts: dict[str, Pose] | None, goal: Circle | None,
              max_solve_time: float, progress: Any, warm: Any,
              replan: ReplanRequest | None) -> PlanOutcome:
        now = time.monotonic()
        stale, text = self.inputs.stale_text(self._values["pose_timeout"], now)
        if stale:
            self.get_logger().warning(f"cannot plan: {text}")
            return PlanOutcome.refused("stale_pose", text, self.inputs, now, stale_poses=stale)
        try:
            scenario, sources = self.inputs.request_world(
                scenario_of(self._values), starts, goal, max_solve_time, replan)
        except ScenarioError as error:
            self.get_logger().warning(f"cannot plan the current world: {error}")
            return PlanOutcome.invalid("invalid_world", error,
                                       "the current world cannot be planned", self.inputs, now)
        if replan is None and vehicles_in_goal(scenario):
            return self._interfaces.at_goal(scenario, sources, ticket.started)
        if warm is None and self._last_good is not None and warm_start_allowed(
                self._last_good[0], scenario,
                lambda a, b: self._planner.shape_for(a) == self._planner.shape_for(b)):
            warm = self._last_good[1]
        self.get_logger().info(
            f"planning {list(self.vehicle_names)} from {sources} with {len(scenario.obstacles)} "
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
            paths, streams_s = self._interfaces.publish(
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
            scenario=scenario, sources=sources, inputs=self.inputs.report(time.monotonic()),
            wall_time_s=time.monotonic() - ticket.started, streams_s=streams_s,
            warm_start=result.initial_guess == "warm",
            plan_stamp=stamp_to_seconds(stamp) if result.success else None,
            paths=paths, steering=steering)

    def _on_progress(self, forward: Any, progress: Any) -> None:
        """At every Ipopt iteration, on the plan call's thread."""
        if self._interfaces.publish_progress(progress, self.get_clock().now().to_msg()) and (
                forward is not None):
            forward(progress)

    def close(self) -> None:
        """Stop a running solve and let its call answer (the context is still valid), then
        destroy the interfaces and stop the solver process; about a second at most."""
        if self.state != "finalized":
            self.trigger_shutdown()
        self.health.destroy()


def main(args: list[str] | None = None) -> int:
    """``ros2 run collocation_planner planner_node --ros-args --params-file SCENARIO.yaml``.

    Returns:
        0 after a normal shutdown (SIGINT or SIGTERM included), 2 when the parameters are
        invalid.
    """
    return run_node(args, NODE_NAME, PlannerNode, lambda: MultiThreadedExecutor(num_threads=4))


if __name__ == "__main__":
    raise SystemExit(main())
