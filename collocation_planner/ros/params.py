"""ROS parameters from the one parameter table (:mod:`collocation_planner.problem.parameters`).

Every row a node uses is declared with a :class:`ParameterDescriptor` made from the table
(description with the unit, range, read-only), so ``ros2 param describe`` prints what the CLI
enforces. Doubles are declared with dynamic typing: ``x: 25`` in a file means 25.0, as the CLI
reads it (a statically typed double refuses an integer outright); the scenario validation,
which runs on every change, refuses anything that is not a finite number in range. The whole
scenario is re-validated on every runtime change, so a refusal names parameter and value just
as the CLI would.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from rcl_interfaces.msg import (
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter
from rclpy.utilities import remove_ros_args

from collocation_planner.problem.parameters import (
    PARAMETERS,
    Parameter,
    check_number,
    defaults,
    node_parameters,
    unknown_keys,
)
from collocation_planner.problem.scenario import (
    PARAMETER_DEFAULTS,
    Scenario,
    ScenarioError,
    read_parameters_file,
    scenario_from_parameters,
)

__all__ = [
    "check_node_values",
    "checked_scenario",
    "declare_node_parameters",
    "declare_parameters",
    "descriptor",
    "guard_parameters",
    "params_files",
    "parameter_values",
    "scenario_of",
    "validate_change",
    "warn_unknown_keys",
]

_TYPES = {
    "double": ParameterType.PARAMETER_DOUBLE,
    "integer": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "string": ParameterType.PARAMETER_STRING,
    "double_array": ParameterType.PARAMETER_DOUBLE_ARRAY,
    "string_array": ParameterType.PARAMETER_STRING_ARRAY,
}


def descriptor(row: Parameter) -> ParameterDescriptor:
    """The ROS descriptor of a table row: description with its unit, the range as
    ``additional_constraints``, an ``integer_range`` for integers."""
    unit = f" [{row.unit}]" if row.unit else ""
    result = ParameterDescriptor(
        description=row.description + unit,
        additional_constraints=row.constraint,
        read_only=row.read_only,
    )
    if row.kind in ("double", "double_array"):
        # The range is in additional_constraints, not a floating_point_range: rclpy would
        # refuse with its own words before the validation names field, value and unit.
        result.dynamic_typing = True
    else:
        result.type = _TYPES[row.kind]
    if row.kind == "integer":
        result.integer_range = [IntegerRange(
            from_value=int(row.low), to_value=int(row.high), step=1)]
    return result


def _plain(row: Parameter, value: Any) -> Any:
    """A ROS value as the core takes it: arrays as lists, integers as floats for doubles."""
    if row.kind.endswith("array") and not isinstance(value, (str, bytes, int, float, bool)):
        value = list(value)
        return [float(v) if row.kind == "double_array" and isinstance(v, int)
                and not isinstance(v, bool) else v for v in value]
    if row.kind == "double" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if row.per_vehicle and not isinstance(value, (str, bytes, int, float, bool)):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                for v in value]
    return value


def declare_parameters(node: Node, rows: Mapping[str, Parameter]) -> dict[str, Any]:
    """Declare ``rows`` on ``node`` and return their values (plain Python).

    Raises:
        rclpy.exceptions.InvalidParameterTypeException / InvalidParameterValueException:
            a file value of the wrong type or out of its declared range.
    """
    for name, row in rows.items():
        described = descriptor(row)
        if row.kind.endswith("array") or row.default is None:
            # Declared unset: an empty YAML list arrives as "not set", which reads as the
            # default.
            if described.dynamic_typing:
                node.declare_parameter(name, None, described)
            else:
                node.declare_parameter(name, RosParameter.Type(described.type), described)
        else:
            node.declare_parameter(name, row.default, described)
    return parameter_values(node, rows)


def declare_node_parameters(
    node: Node, kind: str
) -> tuple[dict[str, Parameter], dict[str, Any], Scenario]:
    """Declare every parameter a ``kind`` node (``"planner"``, ``"simulator"``) has, check
    them, and warn about keys of its parameter files that the table does not know.

    Returns:
        the node's rows, their values and the scenario they describe.

    Raises:
        ScenarioError (and rclpy's parameter exceptions): a value is invalid, named.
    """
    rows = node_parameters(kind)
    values = declare_parameters(node, rows)
    check_node_values(values)
    warn_unknown_keys(node, sys.argv)
    return rows, values, scenario_of(values)


def parameter_values(node: Node, rows: Mapping[str, Parameter]) -> dict[str, Any]:
    """Current values of the declared ``rows``; unset -> the table's default."""
    fallback = defaults(rows)
    values: dict[str, Any] = {}
    for name, row in rows.items():
        try:
            value = node.get_parameter(name).value
        except ParameterUninitializedException:
            value = None
        values[name] = fallback[name] if value is None else _plain(row, value)
    return values


def scenario_of(values: Mapping[str, Any]) -> Scenario:
    """The scenario of a node's parameter values (node-only values are ignored), its
    collocation method (``collocation.method``, ``.segments``, ``.degree``) included.

    Raises:
        ScenarioError: naming the parameter and value at fault.
    """
    return scenario_from_parameters({k: v for k, v in values.items() if k in PARAMETER_DEFAULTS})


def checked_scenario(values: Mapping[str, Any]) -> Scenario:
    """The scenario of a node's values after every node-only value is range-checked.

    Raises:
        ScenarioError: naming the parameter and value.
    """
    check_node_values(values)
    return scenario_of(values)


def check_node_values(values: Mapping[str, Any]) -> None:
    """Range-check the node-only parameters among ``values``.

    Raises:
        ScenarioError: naming the parameter and value.
    """
    for name, value in values.items():
        row = PARAMETERS.get(name)
        if row is not None and row.node is not None and row.kind in ("double", "integer"):
            check_number(name, value)


def validate_change(
    current: Mapping[str, Any], changes: Iterable[RosParameter]
) -> tuple[SetParametersResult, Scenario | None]:
    """Check a parameter change by validating the whole scenario (and the node's own
    parameters) it would give.

    Returns:
        the result for rclpy (``reason`` names the parameter and value) and the new scenario
        (None when refused).
    """
    values = dict(current)
    for parameter in changes:
        row = PARAMETERS.get(parameter.name)
        if row is not None and parameter.name in values:
            value = parameter.value
            values[parameter.name] = (defaults({row.name: row})[row.name] if value is None
                                      else _plain(row, value))
    try:
        scenario = scenario_of(values)
        check_node_values(values)
    except ScenarioError as error:
        return SetParametersResult(successful=False, reason=str(error)), None
    return SetParametersResult(successful=True), scenario


def guard_parameters(
    node: Node,
    current: Callable[[], Mapping[str, Any]],
    on_change: Callable[[list[RosParameter]], None],
) -> None:
    """Validate every parameter change as a whole before rclpy accepts it (a refusal is
    logged and answered naming the parameter and value), then call ``on_change``."""

    def check(parameters: list[RosParameter]) -> SetParametersResult:
        result, _ = validate_change(current(), parameters)
        if not result.successful:
            node.get_logger().warning(f"rejected parameter change: {result.reason}")
        return result

    node.add_on_set_parameters_callback(check)
    node.add_post_set_parameters_callback(on_change)


def params_files(args: Sequence[str]) -> list[str]:
    """The ``--params-file`` paths of a node's command line (within ``--ros-args``)."""
    ros_only = [a for a in args if a not in remove_ros_args(list(args))]
    return [ros_only[i + 1] for i, arg in enumerate(ros_only[:-1]) if arg == "--params-file"]


def warn_unknown_keys(node: Node, args: Sequence[str]) -> None:
    """Warn, naming it and the closest known name, about every key of the node's parameter
    files that the table does not know: rclpy silently ignores overrides nobody declares, so
    ``min_seperation: 5.0`` would otherwise plan with the default."""
    for path in params_files(args):
        try:
            names = read_parameters_file(path)
        except ScenarioError:
            continue  # rclpy has read the file already; a broken one failed there
        for name, closest in unknown_keys(names):
            hint = f"; did you mean '{closest}'?" if closest else ""
            node.get_logger().warning(f"{path}: unknown parameter '{name}' ignored{hint}")

