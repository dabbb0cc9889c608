"""What the nodes say on ``/diagnostics``: levels and messages from plain values.

The decisions (which level, and what a person should do about it) are plain Python on plain
values (:class:`PlannerHealth`, :class:`SimulatorHealth` -> :class:`Status`), so they are
tested without a node; :func:`diagnostic_array` makes the ``diagnostic_msgs/DiagnosticArray``
the nodes publish about once a second (:data:`DIAGNOSTICS_PERIOD`). Each status is named
``"<node's full name>: <part>"``, as ``diagnostic_updater`` names its tasks, so two fleets'
planners stay apart on the one global topic.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["DIAGNOSTICS_PERIOD", "DIAGNOSTICS_TOPIC", "ERROR", "FAILURES_FOR_ERROR", "NO_VALUE",
           "OK", "WARN", "PlanRecord", "PlannerHealth", "SimulatorHealth", "Status",
           "diagnostic_array", "planner_statuses", "pose_age_key", "pose_status_name",
           "simulator_statuses"]

#: How often the nodes publish their diagnostics [s].
DIAGNOSTICS_PERIOD = 1.0
#: Global, as every ROS diagnostics publisher's (an aggregator reads this one topic).
DIAGNOSTICS_TOPIC = "/diagnostics"
#: Levels, as diagnostic_msgs/DiagnosticStatus numbers them.
OK, WARN, ERROR = 0, 1, 2
#: This many failed plans in a row make the planner's status an error, fewer a warning.
FAILURES_FOR_ERROR = 3
#: A refused or stale steering stream is reported for this long after it came [s].
STREAM_MEMORY = 10.0
#: A value with no number (a pose never heard, a plan never made).
NO_VALUE = "none"
#: Outcomes that say nothing about the planner's health (the caller's or the node's choice).
_NOT_FAILURES = {"cancelled", "preempted", "busy", "inactive"}


@dataclass(frozen=True)
class Status:
    """One ``DiagnosticStatus``: level (:data:`OK`, :data:`WARN`, :data:`ERROR`), the part of
    the node it is about, a sentence, and key/values."""

    level: int
    name: str
    message: str
    values: dict[str, str] = field(default_factory=dict)


@dataclass
class PlanRecord:
    """What the planner's last plan calls did (updated on the plan thread, read by the
    diagnostics timer)."""

    plans: int = 0
    failures_in_a_row: int = 0
    last_status: str = ""
    last_error: str = ""
    last_planning_time_s: float | None = None
    last_iterations: int | None = None

    def add(self, status: str, success: bool, error: str, wall_time_s: float,
            iterations: int | None) -> None:
        """One plan call's outcome; calls refused for the caller's reasons (busy, cancelled,
        preempted, inactive) leave the failure count as it is."""
        if status in _NOT_FAILURES:
            return
        self.plans += 1
        self.last_status, self.last_error = status, error
        self.last_planning_time_s, self.last_iterations = wall_time_s, iterations
        self.failures_in_a_row = 0 if success else self.failures_in_a_row + 1


@dataclass(frozen=True)
class PlannerHealth:
    """A planner node's state, as plain values.

    Attributes:
        node: the node's full name (``/fleet_a/collocation_planner``).
        lifecycle: its lifecycle state label (``unconfigured``, ``inactive``, ``active`` ...).
        planning_for_s: how long the running plan has run [s], or None when idle.
        record: the recent plans.
        solver_alive: the solver child runs; None where there is no child (an in-process
            solver).
        solver_pid: its process id, or None.
        pose_ages_s: vehicle -> age of its latest pose [s] (None: never heard).
        pose_topics: vehicle -> the topic its pose comes on.
        pose_timeout_s: the ``pose_timeout`` parameter [s] (0: poses never go stale).
    """

    node: str
    lifecycle: str
    planning_for_s: float | None
    record: PlanRecord
    solver_alive: bool | None
    solver_pid: int | None
    pose_ages_s: Mapping[str, float | None]
    pose_topics: Mapping[str, str]
    pose_timeout_s: float


def pose_status_name(node: str) -> str:
    """The name of the planner ``node``'s (fully qualified) poses status."""
    return f"{node}: poses"


def pose_age_key(vehicle: str) -> str:
    """The key of ``vehicle``'s pose age [s] in the poses status (:data:`NO_VALUE`: unheard)."""
    return f"{vehicle}_age_s"


def _seconds(value: float | None) -> str:
    return NO_VALUE if value is None or not math.isfinite(value) else f"{value:.3f}"


def planner_statuses(health: PlannerHealth) -> list[Status]:
    """The planner's three statuses: its state, its solver process, its vehicles' poses."""
    return [_planner_state(health), _solver_status(health), _pose_status(health)]


def _planner_state(health: PlannerHealth) -> Status:
    record = health.record
    values = {
        "lifecycle_state": health.lifecycle,
        "plans": str(record.plans),
        "failures_in_a_row": str(record.failures_in_a_row),
        "last_status": record.last_status or "none",
        "last_planning_time_s": _seconds(record.last_planning_time_s),
        "last_iterations": "none" if record.last_iterations is None
        else str(record.last_iterations),
    }
    name = f"{health.node}: planner"
    if health.lifecycle != "active":
        values["state"] = "inactive"
        verb = "configure and activate" if health.lifecycle == "unconfigured" else "activate"
        return Status(WARN, name, f"inactive (lifecycle state '{health.lifecycle}'): goals "
                      f"are refused; {verb} it through {health.node}/change_state", values)
    if health.planning_for_s is not None:
        values["state"] = "planning"
        values["planning_for_s"] = _seconds(health.planning_for_s)
        return Status(OK, name, f"planning for {health.planning_for_s:.1f} s", values)
    if record.failures_in_a_row:
        values["state"] = "failing"
        level = ERROR if record.failures_in_a_row >= FAILURES_FOR_ERROR else WARN
        return Status(level, name, f"{record.failures_in_a_row} plan(s) in a row failed, the "
                      f"last with '{record.last_status}': {record.last_error}; check the world "
                      "(obstacles, goal, poses) or raise max_solve_time; the last good plan "
                      "stays latched", values)
    values["state"] = "idle"
    if record.plans == 0:
        return Status(OK, name, "idle, no plan yet", values)
    iterations = "no" if record.last_iterations is None else record.last_iterations
    return Status(OK, name, f"idle; the last plan took {record.last_planning_time_s:.2f} s, "
                  f"{iterations} iterations", values)


def _solver_status(health: PlannerHealth) -> Status:
    name = f"{health.node}: solver process"
    values = {"alive": str(health.solver_alive).lower(), "pid": str(health.solver_pid or "none")}
    if health.solver_alive is None:
        return Status(OK, name, "solves in the node's own process", values)
    if health.lifecycle in ("unconfigured", "finalized"):
        return Status(OK, name, "released (the node is not configured)", values)
    if health.solver_alive:
        return Status(OK, name, f"running (pid {health.solver_pid})", values)
    return Status(WARN, name, "not running: it died or has not started; the next plan starts "
                  "a new one (a plan whose child died is answered 'error')", values)


def _pose_status(health: PlannerHealth) -> Status:
    name = pose_status_name(health.node)
    values = {pose_age_key(vehicle): _seconds(age) for vehicle, age in health.pose_ages_s.items()}
    timeout = health.pose_timeout_s
    stale = {v: age for v, age in health.pose_ages_s.items()
             if age is not None and timeout > 0.0 and age > timeout}
    unheard = [v for v, age in health.pose_ages_s.items() if age is None]
    if stale:
        ages = ", ".join(f"{v} on {health.pose_topics.get(v, v)} ({age:.1f} s old)"
                         for v, age in stale.items())
        return Status(ERROR, name, f"stale poses: {ages}, older than pose_timeout = "
                      f"{timeout:g} s; plans are refused with STALE_POSE until they come "
                      "again: check the vehicle (or simulator) and the link to it", values)
    if unheard:
        topics = ", ".join(health.pose_topics.get(v, v) for v in unheard)
        return Status(WARN, name, f"no pose heard yet on {topics}: those vehicles plan from "
                      "the scenario file's start; check that their pose topics are published "
                      "in this namespace and domain", values)
    return Status(OK, name, "every vehicle's pose is fresh", values)


@dataclass(frozen=True)
class SimulatorHealth:
    """A simulator node's state, as plain values.

    Attributes:
        node: the node's full name.
        replaying: the vehicles whose steering stream is being replayed.
        refused_streams: (time [s, monotonic], topic, why) of the steering streams it did not
            replay: stale latched history, or invalid.
        now: the time to judge ``refused_streams`` at [s, monotonic].
    """

    node: str
    replaying: Sequence[str]
    refused_streams: Sequence[tuple[float, str, str]]
    now: float


def simulator_statuses(health: SimulatorHealth) -> list[Status]:
    """The simulator's statuses: its replays and the streams it refused."""
    replaying = list(health.replaying)
    replays = Status(OK, f"{health.node}: replays",
                     f"replaying {', '.join(replaying)}" if replaying else "no replay running",
                     {"replaying": ",".join(replaying), "count": str(len(replaying))})
    recent = [(at, topic, why) for at, topic, why in health.refused_streams
              if health.now - at <= STREAM_MEMORY]
    name = f"{health.node}: steering streams"
    if not recent:
        return [replays, Status(OK, name, "every stream heard was replayed")]
    _, topic, why = recent[-1]
    return [replays, Status(WARN, name, f"{len(recent)} stream(s) not replayed in the last "
                            f"{STREAM_MEMORY:g} s, the latest on {topic}: {why}",
                            {"refused": str(len(recent)), "latest_topic": topic})]


def diagnostic_array(statuses: Sequence[Status], stamp: Any, hardware_id: str) -> Any:
    """The ``diagnostic_msgs/DiagnosticArray`` of ``statuses``, stamped ``stamp``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    array = DiagnosticArray()
    array.header.stamp = stamp
    array.status = [DiagnosticStatus(
        level=bytes([status.level]), name=status.name, message=status.message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=v) for k, v in status.values.items()])
        for status in statuses]
    return array
