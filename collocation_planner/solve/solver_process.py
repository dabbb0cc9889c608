"""A :class:`~.planner.Planner` in its own process, so that the caller's threads cannot slow it.

Why a process and not a thread: a ROS node runs its subscription callbacks (five vehicles at
100 Hz are 500 Python callbacks a second) in the same interpreter as a solve on a thread.
CasADi releases the GIL inside Ipopt, but the solve keeps coming back to Python (the iteration
hook, the guesses, the verification by simulation), and each time it has to wait for a busy
executor thread to hand the GIL back, which made a solve many times slower under a pose flood
(docs/performance.md). A child process has its own interpreter; the node and the solve then
share only the CPU cores.

It also fences the node off from the solver: a child that dies (a native crash, the
out-of-memory killer) answers the call with status ``error`` and the next call starts a new
child; a child that does not stop when asked (cancel, ``max_solve_time``) is killed after a
grace period, so cancel and timeouts hold even inside an NLP build.

:class:`SolverProcess` has the interface of a :class:`~.planner.Planner` (``shape_for``,
``prepare``, ``plan``, ``close``), so a node can run either; the process is the default, a
Planner in the caller's process is for notebooks and for tests that patch the core.

Nothing here imports ROS.
"""

from __future__ import annotations

import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from typing import Any

from collocation_planner.problem.scenario import Scenario
from collocation_planner.simulation.result import PlanResult, Progress
from collocation_planner.solve.planner import Planner, scenario_shape
from collocation_planner.transcriptions.layout import ProblemShape
from collocation_planner.transcriptions.radau.transcription import RadauShape

__all__ = ["CANCEL_GRACE_S", "SolverProcess", "TIMEOUT_GRACE_S"]

#: How long a child may take to stop after a cancel before it is killed [s] (an Ipopt
#: iteration takes milliseconds; an NLP build, which has no iteration hook, up to seconds).
CANCEL_GRACE_S = 1.0
#: How long past ``max_solve_time`` a child may run before it is killed [s].
TIMEOUT_GRACE_S = 5.0
#: How often the parent looks at the cancel event and the child's health [s].
_POLL_S = 0.02


class SolverProcess:
    """A Planner living in a child process; one plan at a time, callable from any thread.

    The child starts on first use and keeps its built NLPs between calls, like a Planner.

    Args:
        solver_options: extra CasADi/Ipopt options for the child's Planner.
        checks_per_interval: clearance points per collocation interval (the Planner's).
    """

    def __init__(self, solver_options: dict | None = None, checks_per_interval: int = 1) -> None:
        self._planner_args = (solver_options, checks_per_interval)
        self._checks_per_interval = checks_per_interval
        self._lock = threading.Lock()  # one request at a time
        self._send_lock = threading.Lock()  # a cancel may come from another thread
        self._process: subprocess.Popen | None = None
        self._connection: Connection | None = None
        self.starts = 0  #: children started so far (more than one: one died or was killed)

    @property
    def pid(self) -> int | None:
        """The child's process id, or None when no child runs."""
        return self._process.pid if self._process is not None else None

    def shape_for(self, scenario: Scenario) -> ProblemShape | RadauShape:
        """The NLP shape the child builds for ``scenario``
        (:func:`.planner.scenario_shape`: its own collocation method)."""
        return scenario_shape(scenario, self._checks_per_interval)

    def prepare(self, scenario: Scenario) -> float:
        """Start the child and build the NLP ``scenario`` needs (ahead of the first plan).

        Returns:
            the child's build time [s] (0 if it was built).

        Raises:
            RuntimeError: the child could not start or failed to build (with its traceback).
        """
        with self._lock:
            connection = self._started()
            self._send(connection, ("build", scenario))
            kind, payload = self._receive(connection)
        if kind != "built":
            raise RuntimeError(f"the solver process failed to build the NLP:\n{payload}")
        return float(payload)

    def plan(
        self,
        scenario: Scenario,
        *,
        warm_start: PlanResult | None = None,
        progress: Callable[[Progress], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> PlanResult:
        """:meth:`Planner.plan <.planner.Planner.plan>` in the child; never raises.

        ``progress`` runs on the calling thread. Setting ``cancel`` stops the child's solve
        within an iteration, or kills the child after :data:`CANCEL_GRACE_S`.
        """
        started = time.perf_counter()
        with self._lock:
            try:
                connection = self._started()
                self._send(connection, ("plan", scenario, warm_start))
            except Exception as error:  # noqa: BLE001 - every call gets an answer
                self._discard()
                return PlanResult.failure(
                    scenario, "error", "internal error: the solver process could not take the "
                    f"plan: {type(error).__name__}: {error}", started,
                )
            return self._await_result(connection, scenario, progress, cancel, started)

    def close(self) -> None:
        """Stop the child (a running plan is cancelled first)."""
        self._send_cancel()
        if not self._lock.acquire(timeout=CANCEL_GRACE_S + 2.0):
            process = self._process  # a build that does not stop: no need to wait for it
            if process is not None:
                process.kill()
            return
        try:
            if self._connection is not None:
                try:
                    self._send(self._connection, ("stop",))
                except OSError:
                    pass
            if self._process is not None:
                try:
                    self._process.wait(2.0)
                except subprocess.TimeoutExpired:
                    pass
            self._discard()
        finally:
            self._lock.release()

    # -----------------------------------------------------------------------------------------

    def _started(self) -> Connection:
        """The connection to a live child, starting one if there is none."""
        if self._alive() and self._connection is not None:
            return self._connection
        self._discard()
        # A fresh interpreter running this module (not fork: a ROS node's DDS and executor
        # threads must not be copied; not multiprocessing's spawn: it re-runs the caller's
        # main script). One socket carries pickled requests one way and answers the other.
        ours, theirs = socket.socketpair()
        command = [sys.executable, "-m", __name__, str(theirs.fileno()),
                   repr(self._planner_args)]
        # The child imports exactly the modules this process has (e.g. an installed package
        # that was found through the start script's location, not through PYTHONPATH).
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        try:
            self._process = subprocess.Popen(command, pass_fds=(theirs.fileno(),),
                                             stdin=subprocess.DEVNULL, env=env)
        finally:
            theirs.close()
        self.starts += 1
        self._connection = Connection(ours.detach())
        return self._connection

    def _alive(self) -> bool:
        return self._process is not None and self._process.poll() is None

    def _send(self, connection: Connection, message: tuple) -> None:
        with self._send_lock:
            connection.send(message)

    def _send_cancel(self) -> None:
        connection = self._connection
        if connection is not None:
            try:
                self._send(connection, ("cancel",))
            except OSError:
                pass

    def _discard(self) -> None:
        """Forget the child, killing it if it still runs."""
        if self._alive():
            self._process.kill()
        if self._process is not None:
            try:
                self._process.wait(2.0)
            except subprocess.TimeoutExpired:
                pass
        if self._connection is not None:
            self._connection.close()
        self._process = self._connection = None

    def _next_message(self, connection: Connection) -> tuple[str, Any] | None:
        """The child's next message, or None if it has sent none within a poll period.

        Raises:
            _ChildDied: the child is gone (the message says how); it has been discarded.
        """
        try:
            if connection.poll(_POLL_S) or (not self._alive() and connection.poll(0)):
                return connection.recv()
        except (EOFError, OSError):
            raise _ChildDied(self._died()) from None
        if not self._alive():
            raise _ChildDied(self._died())
        return None

    def _receive(self, connection: Connection) -> tuple[str, Any]:
        """The child's next message, however long it takes ("died", text if it died)."""
        while True:
            try:
                message = self._next_message(connection)
            except _ChildDied as died:
                return "died", str(died)
            if message is not None:
                return message

    def _died(self) -> str:
        try:
            code = self._process.wait(2.0)
        except subprocess.TimeoutExpired:
            code = None
        self._discard()
        how = (f"was killed by signal {-code}" if code is not None and code < 0
               else f"ended with exit code {code}")
        return f"the solver process {how}; the next plan starts a new one"

    def _await_result(
        self,
        connection: Connection,
        scenario: Scenario,
        progress: Callable[[Progress], None] | None,
        cancel: threading.Event | None,
        started: float,
    ) -> PlanResult:
        kill_at = time.monotonic() + scenario.solver.max_solve_time + TIMEOUT_GRACE_S
        cancelled_at = math.inf
        while True:
            if cancel is not None and cancel.is_set() and not math.isfinite(cancelled_at):
                self._send_cancel()
                cancelled_at = time.monotonic()
            try:
                message = self._next_message(connection)
            except _ChildDied as died:
                return PlanResult.failure(scenario, "error", f"internal error: {died}", started)
            if message is None:
                if time.monotonic() >= min(kill_at, cancelled_at + CANCEL_GRACE_S):
                    self._discard()  # it did not stop when asked
                    return self._stopped(scenario, cancelled_at, started)
                continue
            kind, payload = message
            if kind == "progress" and progress is not None:
                progress(payload)
            elif kind == "result":
                return payload

    @staticmethod
    def _stopped(scenario: Scenario, cancelled_at: float, started: float) -> PlanResult:
        if math.isfinite(cancelled_at):
            return PlanResult.failure(
                scenario, "cancelled", "cancelled: the solve was stopped on request (the "
                "solver process did not stop and was restarted)", started,
            )
        return PlanResult.failure(
            scenario, "timeout", f"timeout: no plan within max_solve_time = "
            f"{scenario.solver.max_solve_time} s (the solver process did not stop and was "
            "restarted)", started,
        )


class _ChildDied(Exception):
    """The solver process is gone."""


def _serve(connection: Connection, solver_options: dict | None,
           checks_per_interval: int) -> None:
    """The child: answer requests until told to stop or the parent goes away.

    A reader thread takes every request as it comes, so that a cancel reaches the solve
    while the main thread is busy in it; it clears the cancel flag before handing on a plan,
    so a cancel that arrives too late for one plan cannot stop the next.
    """
    # A terminal's Ctrl-C reaches the whole process group; the parent decides what stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    cancel = threading.Event()
    requests: queue.Queue = queue.Queue()

    def read() -> None:
        while True:
            try:
                request = connection.recv()
            except (EOFError, OSError):
                request = ("stop",)
            if request[0] == "cancel":
                cancel.set()
                continue
            if request[0] == "plan":
                cancel.clear()
            requests.put(request)
            if request[0] == "stop":
                return

    threading.Thread(target=read, name="requests", daemon=True).start()
    solver = Planner(solver_options, checks_per_interval)
    while True:
        request = requests.get()
        try:
            if request[0] == "stop":
                return
            if request[0] == "build":
                try:
                    connection.send(("built", solver.prepare(request[1])))
                except Exception:  # noqa: BLE001 - reported to the parent
                    connection.send(("build_failed", traceback.format_exc()))
            elif request[0] == "plan":
                _, scenario, warm_start = request
                result = solver.plan(
                    scenario, warm_start=warm_start, cancel=cancel,
                    progress=lambda update: connection.send(("progress", update)),
                )
                connection.send(("result", result))
        except OSError:  # the parent has gone
            return


if __name__ == "__main__":
    import ast

    _serve(Connection(int(sys.argv[1])), *ast.literal_eval(sys.argv[2]))
