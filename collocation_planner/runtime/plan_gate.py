"""One plan at a time: admission, cancel and preemption, as plain Python.

A plan call holds the gate while it solves. Another call either gets no ticket (the Trigger
service answers ``busy``) or preempts the running plan (the action server, as Nav2's planner
server does): the running plan's ticket is stopped with the reason ``"preempted"`` and the new
call enters as soon as the old one has answered. A cancel stops the running plan with the
reason ``"cancelled"``. The core's
:meth:`Planner.plan <collocation_planner.solve.planner.Planner.plan>` sees only the ticket's event.
"""

from __future__ import annotations

import threading
import time

__all__ = ["PlanGate", "Ticket"]


class Ticket:
    """The right to run one plan; ``event`` is the core's cancel event.

    Attributes:
        event: set when the plan must stop.
        reason: why it was stopped (``"cancelled"``, ``"preempted"``, ``"shutdown"``), or ''.
        started: monotonic time the plan was admitted [s].
    """

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason = ""
        self.started = time.monotonic()

    def stop(self, reason: str) -> None:
        """Ask the plan to stop; the first reason given is kept."""
        if not self.reason:
            self.reason = reason
        self.event.set()

    def status(self, solver_status: str) -> str:
        """The plan's status word: the core says only ``"cancelled"`` for a stopped solve;
        a stop by preemption says ``"preempted"``."""
        if solver_status == "cancelled" and self.reason == "preempted":
            return "preempted"
        return solver_status


class PlanGate:
    """Admits one plan at a time (see the module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._guard = threading.Lock()  # protects _running
        self._running: Ticket | None = None
        self._latest = 0  # the newest preempting request; older waiters give way to it

    @property
    def running(self) -> Ticket | None:
        """The ticket of the plan that runs now, or None."""
        with self._guard:
            return self._running

    def try_enter(self) -> Ticket | None:
        """A ticket if no plan runs, else None (the caller answers busy)."""
        if not self._lock.acquire(blocking=False):
            return None
        return self._admit()

    def enter_preempting(self, timeout: float) -> Ticket | None:
        """Stop the running plan (reason ``"preempted"``) and wait up to ``timeout`` [s] for
        the gate; None if it did not free in time.

        A request that a newer preempting one overtook while both waited gets a ticket that
        is already stopped (reason ``"preempted"``): it answers without planning, so that
        nothing queues up.
        """
        with self._guard:
            self._latest += 1
            mine = self._latest
            running = self._running
        if running is not None:
            running.stop("preempted")
        if not self._lock.acquire(timeout=timeout):
            return None
        ticket = self._admit()
        with self._guard:
            if mine != self._latest:
                ticket.stop("preempted")
        return ticket

    def _admit(self) -> Ticket:
        ticket = Ticket()
        with self._guard:
            self._running = ticket
        return ticket

    def leave(self, ticket: Ticket) -> None:
        """The plan of ``ticket`` has answered."""
        with self._guard:
            if self._running is ticket:
                self._running = None
        self._lock.release()

    def stop(self, reason: str) -> bool:
        """Stop the running plan, if any; whether one was running."""
        running = self.running
        if running is None:
            return False
        running.stop(reason)
        return True

    def wait_idle(self, timeout: float) -> bool:
        """Wait until no plan runs (at most ``timeout`` [s]); whether it is idle."""
        if not self._lock.acquire(timeout=timeout):
            return False
        self._lock.release()
        return True
