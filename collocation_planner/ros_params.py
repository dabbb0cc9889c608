"""ROS plumbing the two nodes share: scenario parameters and QoS.

Parameters: every dotted name of :data:`~collocation_planner.scenario.PARAMETER_DEFAULTS` is
declared with a typed :class:`ParameterDescriptor` (ranges where the scenario has them), read
from the scenario file's ``/**:`` section; the whole scenario is re-validated through
:func:`~collocation_planner.scenario.scenario_from_parameters` on every runtime change, so a
rejected change names the parameter and value just as the CLI would.

QoS: latched topics (``/obstacles``, ``/goal_pose`` from a latched publisher, plans) are read
with two subscriptions, one TRANSIENT_LOCAL (gets what a latched publisher sent before we
started) and one VOLATILE (the only kind a volatile publisher, such as a test or an RViz tool,
can match); a message that reaches both is handled once.
"""

from __future__ import annotations

import math
import signal
import threading
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from .scenario import (
    MAX_NODES,
    PARAMETER_DEFAULTS,
    Scenario,
    ScenarioError,
    scenario_from_parameters,
)

__all__ = [
    "LATCHED",
    "declare_parameters",
    "ignore_interrupts",
    "interrupt_on_sigterm",
    "parameter_values",
    "scenario_descriptors",
    "spin_until_interrupted",
    "subscribe_latched_and_live",
    "validate_change",
]

#: Latched: a late subscriber still gets the last message.
LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

_LIVE = QoSProfile(
    depth=10,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

_INT_MAX = 2**31 - 1

_DOUBLE_ARRAYS = ("start.x", "start.y", "start.yaw", "obstacles.x", "obstacles.y",
                  "obstacles.radius")


def _at_least(low: float, text: str) -> ParameterDescriptor:
    return ParameterDescriptor(
        type=ParameterType.PARAMETER_DOUBLE,
        floating_point_range=[FloatingPointRange(from_value=low, to_value=math.inf)],
        additional_constraints=text,
    )


def scenario_descriptors() -> dict[str, ParameterDescriptor]:
    """A typed descriptor for every scenario parameter, with the ranges that can be declared.

    ROS ranges are inclusive, so "> 0" is declared as ">= 0" and the strict part is left to
    the scenario validation (which runs on every change too).
    """
    descriptors: dict[str, ParameterDescriptor] = {}
    for name, default in PARAMETER_DEFAULTS.items():
        if name == "vehicles":
            descriptors[name] = ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING_ARRAY,
                read_only=True,  # topics are made from the names at start-up
                description="vehicle names; ROS topics are /<name>/...",
            )
        elif name in _DOUBLE_ARRAYS:
            descriptors[name] = ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                description="[] or omitted means none" if name.startswith("obstacles") else "",
            )
        elif name in ("collocation.nodes", "solver.max_iterations"):
            low, high = (3, MAX_NODES) if name == "collocation.nodes" else (1, _INT_MAX)
            descriptors[name] = ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                integer_range=[IntegerRange(from_value=low, to_value=high, step=1)],
                additional_constraints=f">= {low}" + (f" and <= {high}" if high < _INT_MAX
                                                      else ""),
            )
        elif isinstance(default, bool):
            descriptors[name] = ParameterDescriptor(type=ParameterType.PARAMETER_BOOL)
        elif isinstance(default, str):
            descriptors[name] = ParameterDescriptor(type=ParameterType.PARAMETER_STRING)
        elif name in ("vehicle.speed", "vehicle.wheelbase", "goal.radius", "max_solve_time",
                      "solver.tolerance"):
            descriptors[name] = _at_least(0.0, "> 0")
        elif name == "vehicle.max_steering":
            descriptors[name] = ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE,
                floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.pi / 2)],
                additional_constraints="> 0 and <= pi/2 [rad]",
            )
        elif name.startswith("weights.") or name in (
            "min_separation", "separation_release_radius", "obstacle_margin",
        ):
            descriptors[name] = _at_least(0.0, ">= 0")
        else:  # start/goal coordinates: any finite number
            descriptors[name] = ParameterDescriptor(type=ParameterType.PARAMETER_DOUBLE)
    if "solver.initial_guess" in descriptors:
        descriptors["solver.initial_guess"].additional_constraints = "best, route or straight"
    return descriptors


def _coerce_integer_overrides(node: Node, descriptors: Mapping[str, ParameterDescriptor]) -> None:
    """Let ``x: 25`` in the file mean 25.0 where a double is declared, as the CLI reads it.

    rclpy keeps the file's values in ``Node._parameter_overrides`` and would reject an integer
    for a double parameter outright; there is no public hook before declaration.
    """
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(overrides, dict):
        return
    for name, descriptor in descriptors.items():
        override = overrides.get(name)
        if override is None:
            continue
        if (descriptor.type == ParameterType.PARAMETER_DOUBLE
                and override.type_ == Parameter.Type.INTEGER):
            overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))
        elif (descriptor.type == ParameterType.PARAMETER_DOUBLE_ARRAY
              and override.type_ == Parameter.Type.INTEGER_ARRAY):
            overrides[name] = Parameter(
                name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in override.value]
            )


def _plain(value: Any) -> Any:
    """rclpy array values (array.array, tuples) as lists; other values unchanged."""
    if isinstance(value, (str, bytes)) or value is None:
        return value
    if isinstance(value, Iterable):
        return list(value)
    return value


def declare_parameters(
    node: Node, descriptors: Mapping[str, ParameterDescriptor], defaults: Mapping[str, Any]
) -> dict[str, Any]:
    """Declare typed parameters and return their values (plain Python).

    Array parameters are declared by type only: an empty YAML list arrives as "not set" and an
    empty Python list would be typed as a byte array, so "not set" reads as the default.

    Raises:
        rclpy.exceptions.InvalidParameterTypeException / InvalidParameterValueException:
            a file value of the wrong type or out of its declared range.
    """
    _coerce_integer_overrides(node, descriptors)
    for name, descriptor in descriptors.items():
        default = defaults[name]
        if isinstance(default, list):
            node.declare_parameter(name, Parameter.Type(descriptor.type), descriptor)
        else:
            node.declare_parameter(name, default, descriptor)
    return parameter_values(node, defaults)


def parameter_values(node: Node, defaults: Mapping[str, Any]) -> dict[str, Any]:
    """Current values of the declared parameters ``defaults`` names; unset -> default."""
    values: dict[str, Any] = {}
    for name, default in defaults.items():
        try:
            value = node.get_parameter(name).value
        except ParameterUninitializedException:
            value = None
        values[name] = _plain(default) if value is None else _plain(value)
    return values


def validate_change(
    current: Mapping[str, Any],
    changes: Iterable[Parameter],
    extra: Callable[[Mapping[str, Any]], None] | None = None,
) -> tuple[SetParametersResult, Scenario | None]:
    """Check a parameter change by validating the whole scenario it would give.

    Args:
        current: the node's current values (dotted names).
        changes: the parameters being set.
        extra: checks of node-only parameters; raises ScenarioError to reject.

    Returns:
        the result for rclpy (``reason`` names the parameter and value) and the new scenario
        (None when rejected).
    """
    values = dict(current)
    for parameter in changes:
        if parameter.name in values:
            value = parameter.value
            if value is None:
                value = PARAMETER_DEFAULTS.get(parameter.name)
            values[parameter.name] = _plain(value)
    try:
        scenario = scenario_from_parameters(
            {k: v for k, v in values.items() if k in PARAMETER_DEFAULTS}
        )
        if extra is not None:
            extra(values)
    except ScenarioError as error:
        return SetParametersResult(successful=False, reason=str(error)), None
    return SetParametersResult(successful=True), scenario


def guard_parameters(
    node: Node,
    current: Callable[[], Mapping[str, Any]],
    extra: Callable[[Mapping[str, Any]], None] | None,
    on_change: Callable[[list[Parameter]], None],
) -> None:
    """Validate every parameter change as a whole scenario before rclpy accepts it (a
    rejection is logged and answered with the parameter and value), then call ``on_change``.

    Args:
        node: the node whose parameters to guard.
        current: the node's current values (dotted names).
        extra: checks of node-only parameters (see :func:`validate_change`).
        on_change: called with the accepted parameters.
    """

    def check(parameters: list[Parameter]) -> SetParametersResult:
        result, _ = validate_change(current(), parameters, extra=extra)
        if not result.successful:
            node.get_logger().warning(f"rejected parameter change: {result.reason}")
        return result

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(on_change)


def subscribe_latched_and_live(
    node: Node,
    msg_type: Any,
    topic: str,
    callback: Callable[[Any], None],
    callback_group: CallbackGroup | None = None,
    accept_latched: Callable[[Any], bool] | None = None,
) -> list[Any]:
    """Subscribe so both latched and volatile publishers are heard, each message once.

    Args:
        accept_latched: a filter for what the latched reader delivers (which may be history
            from before we started); a refused message still gets through if the volatile
            reader hears it live.

    Returns:
        the two subscriptions (keep them alive).
    """
    seen: deque[tuple[Any, Any]] = deque(maxlen=64)
    lock = threading.Lock()  # the two readers may run on different executor threads

    def once(msg: Any, info: Mapping[str, Any]) -> None:
        # The writer's timestamp and sequence number identify one sample across both readers.
        key = (info.get("source_timestamp"), info.get("publication_sequence_number"))
        if None not in key:
            with lock:
                if key in seen:
                    return
                seen.append(key)
        callback(msg)

    def latched(msg: Any, info: Mapping[str, Any]) -> None:
        if accept_latched is None or accept_latched(msg):
            once(msg, info)

    # A volatile publisher is an incompatible match for the latched reader; that is expected
    # (the volatile reader hears it), so don't warn about it.
    quiet = SubscriptionEventCallbacks(incompatible_qos=lambda _event: None)
    return [
        node.create_subscription(msg_type, topic, latched, LATCHED,
                                 callback_group=callback_group, event_callbacks=quiet),
        node.create_subscription(msg_type, topic, once, _LIVE, callback_group=callback_group),
    ]


# ---------------------------------------------------------------------------------------------
# Spinning and signals
# ---------------------------------------------------------------------------------------------

#: How long one wait of the main loop lasts [s]: a SIGINT is acted on within this time.
SPIN_PERIOD = 0.1


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def interrupt_on_sigterm() -> None:
    """Make SIGTERM (``ros2 launch``'s second step) end the node like SIGINT does."""
    signal.signal(signal.SIGTERM, _interrupt)


def ignore_interrupts() -> None:
    """During shutdown a second Ctrl-C must not cut the clean-up short with a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def spin_until_interrupted(executor: Executor) -> None:
    """Spin until KeyboardInterrupt (SIGINT) or the context is shut down.

    Waits in short slices so that Python's SIGINT handler, which runs only between waits,
    raises KeyboardInterrupt here promptly even when no message arrives.
    """
    context = executor.context
    while context.ok():
        executor.spin_once(timeout_sec=SPIN_PERIOD)


def run_node(
    args: list[str] | None,
    node_name: str,
    make_node: Callable[[], Node],
    make_executor: Callable[[], Executor],
) -> int:
    """The whole life of a node process: init, spin until SIGINT/SIGTERM, clean shutdown.

    Uses its own SIGINT handling (KeyboardInterrupt between spin slices) instead of rclpy's,
    which shuts the context down at once: a node's ``close()`` (if it has one) still runs with
    the context alive, so e.g. a solve in progress is cancelled and its caller answered.

    Returns:
        0 after a normal shutdown (SIGINT or SIGTERM included), 2 when the parameters are
        invalid (logged with the parameter and value).
    """
    node: Node | None = None
    executor: Executor | None = None
    code = 0
    try:  # from the first line: a Ctrl-C may come while rclpy is still initialising
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        interrupt_on_sigterm()
        executor = make_executor()
        node = make_node()
        executor.add_node(node)
        spin_until_interrupted(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ScenarioError, InvalidParameterTypeException, InvalidParameterValueException) as error:
        rclpy.logging.get_logger(node_name).fatal(f"cannot start: {error}")
        code = 2
    finally:
        ignore_interrupts()
        close = getattr(node, "close", None)
        if callable(close):
            close()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
