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
child; a child that does not stop a solve when asked (cancel, ``max_solve_time``) is killed
after a grace period.

An NLP build has no iteration hook and cannot be stopped, but it is worth keeping: the child
says when one starts and ends, and a plan that is cancelled or runs out of time while the
child builds (its own NLP, or the start-up build it queued behind) is answered at once and
the child goes on building; the next plan finds the NLP built. Requests carry ids, so a late
answer to a request that was already answered is dropped, and a cancel reaches only the
request it was meant for.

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
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.simulation.result import PlanResult, Progress
from collocation_planner.solve.planner import Planner, scenario_shape
from collocation_planner.transcriptions.layout import TranscriptionShape

__all__ = ["CANCEL_GRACE_S", "SolverProcess", "TIMEOUT_GRACE_S"]

#: How long a child may take to stop a solve after a cancel before it is killed [s] (an
#: Ipopt iteration takes milliseconds). A cancel during an NLP build is answered at once.
CANCEL_GRACE_S = 1.0
#: How long past ``max_solve_time`` a solve may run before its child is killed [s]; a plan
#: still waiting for an NLP build at ``max_solve_time`` is answered then.
TIMEOUT_GRACE_S = 5.0
#: How often the parent looks at the cancel event and the child's health [s].
_POLL_S = 0.02

#: What the child is doing for its current request (its "phase" messages).
_IDLE, _BUILDING, _SOLVING = "idle", "building", "solving"


class SolverProcess:
    """A Planner living in a child process; one plan at a time, callable from any thread.

    The child starts on first use and keeps its built NLPs between calls, like a Planner.

    Args:
        solver_options: extra CasADi/Ipopt options for the child's Planner.
        checks_per_interval: clearance points per collocation interval (the Planner's).
        tuning: the child's Planner's :class:`~.tuning.Tuning` (None: ``Tuning()``).
    """

    def __init__(
        self, solver_options: dict | None = None, checks_per_interval: int = 1,
        tuning: Tuning | None = None,
    ) -> None:
        self._planner_args = (solver_options, checks_per_interval)
        self.tuning = DEFAULT_TUNING if tuning is None else tuning
        self._checks_per_interval = checks_per_interval
        self._lock = threading.Lock()  # one plan at a time; a build only while it is sent
        self._child: _Child | None = None
        self.starts = 0  #: children started so far (more than one: one died or was killed)

    @property
    def pid(self) -> int | None:
        """The child's process id, or None when no child runs."""
        child = self._child
        return child.pid if child is not None else None

    @property
    def alive(self) -> bool:
        """A child runs now (none before the first use, after close(), or once it died)."""
        child = self._child
        return child is not None and child.alive()

    def shape_for(self, scenario: Scenario) -> TranscriptionShape:
        """The NLP shape the child builds for ``scenario``
        (:func:`.planner.scenario_shape`: its own collocation method)."""
        return scenario_shape(scenario, self._checks_per_interval, self.tuning)

    def prepare(self, scenario: Scenario) -> float:
        """Start the child and build the NLP ``scenario`` needs (ahead of the first plan).

        A plan called meanwhile does not wait for this call: it is queued in the child and
        answered within its own limits.

        Returns:
            the child's build time [s] (0 if it was built).

        Raises:
            RuntimeError: the child could not start or failed to build (with its traceback).
        """
        with self._lock:
            child = self._started()
            request, box = child.request("build", scenario)
        try:
            while True:
                kind, payload = box.get()
                if kind != "progress":
                    break
        finally:
            child.forget(request)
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
        within an iteration, or kills the child after :data:`CANCEL_GRACE_S`; during an NLP
        build it answers at once and the build goes on.
        """
        started = time.perf_counter()
        with self._lock:
            try:
                child = self._started()
                request, box = child.request("plan", scenario, warm_start)
            except Exception as error:  # noqa: BLE001 - every call gets an answer
                self._discard()
                return PlanResult.failure(
                    scenario, "error", "internal error: the solver process could not take the "
                    f"plan: {type(error).__name__}: {error}", started,
                )
            waiting = _Wait(self, child, request, box, scenario, warm_start, progress, cancel,
                            started)
            try:
                return waiting.answer()
            finally:
                waiting.child.forget(waiting.request)  # it may have been sent again

    def close(self) -> None:
        """Stop the child (a running plan is cancelled first; a build is not waited for)."""
        child = self._child
        if child is not None:
            child.cancel_all()
        if not self._lock.acquire(timeout=CANCEL_GRACE_S + 2.0):
            if child is not None:
                child.kill()
            return
        try:
            child = self._child
            if child is not None and child.idle_within(CANCEL_GRACE_S):
                child.stop(2.0)
            self._discard()
        finally:
            self._lock.release()

    # -----------------------------------------------------------------------------------------

    def _started(self) -> _Child:
        """A live child, starting one if there is none."""
        child = self._child
        if child is not None and child.alive():
            return child
        self._discard()
        self._child = _Child(self._planner_args, self.tuning)
        self.starts += 1
        return self._child

    def _discard(self) -> None:
        """Forget the child, killing it if it still runs."""
        child, self._child = self._child, None
        if child is not None:
            child.kill()


class _Wait:
    """One plan call waiting for its answer from the child (see :meth:`SolverProcess.plan`)."""

    def __init__(self, owner: SolverProcess, child: _Child, request: int, box: queue.Queue,
                 scenario: Scenario, warm_start: PlanResult | None,
                 progress: Callable[[Progress], None] | None,
                 cancel: threading.Event | None, started: float) -> None:
        self.owner, self.child, self.request, self.box = owner, child, request, box
        self.scenario, self.warm_start = scenario, warm_start
        self.progress, self.cancel, self.started = progress, cancel, started
        self.limit_at = time.monotonic() + scenario.solver.max_solve_time
        self.cancelled_at = math.inf

    def answer(self) -> PlanResult:
        while True:
            if (self.cancel is not None and self.cancel.is_set()
                    and not math.isfinite(self.cancelled_at)):
                self.child.cancel(self.request)
                self.cancelled_at = time.monotonic()
            try:
                kind, payload = self.box.get(timeout=_POLL_S)
            except queue.Empty:
                if not self.child.alive():
                    kind, payload = self._last_word()
                else:
                    kind, payload = "", None
            if not kind:
                stopped = self._overdue()
                if stopped is not None:
                    return stopped
                continue
            if kind == "progress" and self.progress is not None:
                self.progress(payload)
            elif kind == "result":
                return payload
            elif kind == "died":
                self.owner._discard()
                return self._failure("error", f"internal error: {payload}")

    def _last_word(self) -> tuple[str, Any]:
        """The message of a child that has ended: what it still sent, else that it died (its
        reader says so once the socket closes; a grandchild may hold it open)."""
        try:
            return self.box.get(timeout=1.0)
        except queue.Empty:
            return "died", self.child.death()

    def _overdue(self) -> PlanResult | None:
        """The answer when the plan must end now without the child's, else None."""
        now = time.monotonic()
        current, phase, cancelled = self.child.doing()
        if current != self.request or phase == _BUILDING:
            # Building its NLP, or not begun (queued behind a build or a cancelled plan):
            # answer on time and let the child go on; it skips or stops this request later.
            if math.isfinite(self.cancelled_at):
                return self._failure("cancelled", "cancelled: the solve was stopped on "
                                     f"request {self._note(current, phase)}")
            if now >= self.limit_at:
                self.child.cancel(self.request)
                return self._failure("timeout", "timeout: no plan within max_solve_time = "
                                     f"{self.scenario.solver.max_solve_time} s "
                                     f"{self._note(current, phase)}")
            if phase == _SOLVING and now >= cancelled + CANCEL_GRACE_S:
                # An earlier plan that ignores its cancel: replace the child, send this again.
                self.owner._discard()
                return None if self._resent() else self._failure(
                    "error", "internal error: the solver process could not take the plan")
            return None
        if now >= min(self.limit_at + TIMEOUT_GRACE_S, self.cancelled_at + CANCEL_GRACE_S):
            self.owner._discard()  # it did not stop when asked
            return self._stopped()
        return None

    def _note(self, current: int, phase: str) -> str:
        if phase != _BUILDING:
            return "(before the solver process began it)"
        what = "while it waited for" if current != self.request else "during"
        return (f"({what} an NLP build in the solver process, which goes on: the next plan "
                "uses the NLP)")

    def _resent(self) -> bool:
        try:
            child = self.owner._started()
            request, box = child.request("plan", self.scenario, self.warm_start)
        except Exception:  # noqa: BLE001 - answered by the caller
            return False
        self.child.forget(self.request)
        self.child, self.request, self.box = child, request, box
        if math.isfinite(self.cancelled_at):
            child.cancel(request)
        return True

    def _failure(self, status: str, message: str) -> PlanResult:
        return PlanResult.failure(self.scenario, status, message, self.started)

    def _stopped(self) -> PlanResult:
        if math.isfinite(self.cancelled_at):
            return self._failure("cancelled", "cancelled: the solve was stopped on request (the "
                                 "solver process did not stop and was restarted)")
        return self._failure(
            "timeout", f"timeout: no plan within max_solve_time = "
            f"{self.scenario.solver.max_solve_time} s (the solver process did not stop and "
            "was restarted)")


class _Child:
    """One child process, the thread that reads its messages, and a mailbox per request.

    Messages are ``(kind, request id, payload)``; the child works through its requests in
    the order they were sent and says which one it works on with ``("phase", id, phase)``.
    """

    def __init__(self, planner_args: tuple, tuning: Tuning) -> None:
        # A fresh interpreter running this module (not fork: a ROS node's DDS and executor
        # threads must not be copied; not multiprocessing's spawn: it re-runs the caller's
        # main script). One socket carries pickled requests one way and answers the other.
        ours, theirs = socket.socketpair()
        command = [sys.executable, "-m", __name__, str(theirs.fileno()), repr(planner_args)]
        # The child imports exactly the modules this process has (e.g. an installed package
        # that was found through the start script's location, not through PYTHONPATH).
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        try:
            self._process = subprocess.Popen(command, pass_fds=(theirs.fileno(),),
                                             stdin=subprocess.DEVNULL, env=env)
        finally:
            theirs.close()
        self._connection = Connection(ours.detach())
        # The tuning goes first, pickled (it is no literal for the command line).
        self._connection.send(("tuning", tuning))
        self._send_lock = threading.Lock()  # a cancel may come from another thread
        self._guard = threading.Lock()  # the fields below
        self._next_id = 0
        self._boxes: dict[int, queue.Queue] = {}
        self._cancelled: dict[int, float] = {}  # request id -> monotonic time of its cancel
        self._phase: tuple[int, str] = (0, _IDLE)
        self._died: str | None = None
        threading.Thread(target=self._read, name="solver-process-reader", daemon=True).start()

    @property
    def pid(self) -> int:
        return self._process.pid

    def alive(self) -> bool:
        return self._died is None and self._process.poll() is None

    def request(self, kind: str, *payload: Any) -> tuple[int, queue.Queue]:
        """Send a request; its id and the mailbox its answers arrive in."""
        with self._guard:
            self._next_id += 1
            request = self._next_id
            box: queue.Queue = queue.Queue()
            self._boxes[request] = box
        self._send((kind, request, *payload))
        return request, box

    def forget(self, request: int) -> None:
        """The request has been answered: drop whatever the child still says about it."""
        with self._guard:
            self._boxes.pop(request, None)

    def cancel(self, request: int) -> None:
        with self._guard:
            self._cancelled.setdefault(request, time.monotonic())
        try:
            self._send(("cancel", request))
        except OSError:
            pass

    def cancel_all(self) -> None:
        with self._guard:
            requests = list(self._boxes)
        for request in requests:
            self.cancel(request)

    def doing(self) -> tuple[int, str, float]:
        """(the request the child works on, its phase, when that request was cancelled [s,
        monotonic; inf if not])."""
        with self._guard:
            current, phase = self._phase
            return current, phase, self._cancelled.get(current, math.inf)

    def idle_within(self, timeout: float) -> bool:
        """Whether the child finishes its requests within ``timeout`` [s]."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._guard:
                if self._phase[1] == _IDLE:
                    return True
            time.sleep(_POLL_S)
        return False

    def stop(self, timeout: float) -> None:
        """Ask the child to end and wait up to ``timeout`` [s] for it."""
        try:
            self._send(("stop", 0))
            self._process.wait(timeout)
        except (OSError, subprocess.TimeoutExpired):
            pass

    def kill(self) -> None:
        if self._process.poll() is None:
            self._process.kill()
        try:
            self._process.wait(2.0)
        except subprocess.TimeoutExpired:
            pass

    def _send(self, message: tuple) -> None:
        with self._send_lock:
            self._connection.send(message)

    def _read(self) -> None:
        while True:
            try:
                kind, request, payload = self._connection.recv()
            except (EOFError, OSError, TypeError, ValueError):
                break
            with self._guard:
                if kind == "phase":
                    self._phase = (request, payload)
                    # The child serves requests in order: earlier ones are done or skipped.
                    done = [r for r in self._cancelled
                            if r < request or (r == request and payload == _IDLE)]
                    for r in done:
                        del self._cancelled[r]
                    continue
                box = self._boxes.get(request)
            if box is not None:
                box.put((kind, payload))
        self._connection.close()
        text = self.death()
        with self._guard:
            self._died = text
            boxes = list(self._boxes.values())
        for box in boxes:
            box.put(("died", text))

    def death(self) -> str:
        """How the (ended) child ended, as a sentence."""
        try:
            code = self._process.wait(2.0)
        except subprocess.TimeoutExpired:
            code = None
        how = (f"was killed by signal {-code}" if code is not None and code < 0
               else f"ended with exit code {code}")
        return f"the solver process {how}; the next plan starts a new one"


def _serve(connection: Connection, solver_options: dict | None,
           checks_per_interval: int) -> None:
    """The child: answer requests until told to stop or the parent goes away.

    A reader thread takes every request as it comes, so that a cancel reaches the solve
    while the main thread is busy in it; a cancel names its request, so one that arrives too
    late for one plan cannot stop the next, and a request cancelled before it began is
    skipped.
    """
    # A terminal's Ctrl-C reaches the whole process group; the parent decides what stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        _, tuning = connection.recv()  # the parent's first message: the Planner's tuning
    except (EOFError, OSError):
        return
    requests: queue.Queue = queue.Queue()
    guard = threading.Lock()
    cancelled: set[int] = set()
    running: dict[int, threading.Event] = {}
    begun = [0]  # the newest request taken up: a cancel of an older one that is not running
    # came too late and is dropped

    def read() -> None:
        while True:
            try:
                request = connection.recv()
            except (EOFError, OSError):
                request = ("stop", 0)
            if request[0] == "cancel":
                with guard:
                    if request[1] in running:
                        running[request[1]].set()
                    elif request[1] > begun[0]:
                        cancelled.add(request[1])
                continue
            requests.put(request)
            if request[0] == "stop":
                return

    threading.Thread(target=read, name="requests", daemon=True).start()
    phase = [0, _IDLE]  # the request being served and what it does when not building

    def on_build(building: bool) -> None:
        connection.send(("phase", phase[0], _BUILDING if building else phase[1]))

    solver = Planner(solver_options, checks_per_interval, tuning=tuning, on_build=on_build)
    while True:
        kind, request, *payload = requests.get()
        if kind == "stop":
            return
        event = threading.Event()
        with guard:
            begun[0] = request
            if request in cancelled:  # answered already: nothing waits for it
                cancelled.discard(request)
                continue
            running[request] = event
        phase[:] = [request, _BUILDING if kind == "build" else _SOLVING]
        try:
            connection.send(("phase", request, phase[1]))
            if kind == "build":
                _build(connection, solver, request, payload[0])
            elif kind == "plan":
                scenario, warm_start = payload
                result = solver.plan(
                    scenario, warm_start=warm_start, cancel=event,
                    progress=lambda update, r=request: connection.send(("progress", r, update)),
                )
                connection.send(("result", request, result))
            connection.send(("phase", request, _IDLE))
        except OSError:  # the parent has gone
            return
        finally:
            with guard:
                running.pop(request, None)
                cancelled.discard(request)


def _build(connection: Connection, solver: Planner, request: int, scenario: Scenario) -> None:
    try:
        connection.send(("built", request, solver.prepare(scenario)))
    except OSError:
        raise
    except Exception:  # noqa: BLE001 - reported to the parent
        connection.send(("build_failed", request, traceback.format_exc()))


if __name__ == "__main__":
    import ast

    _serve(Connection(int(sys.argv[1])), *ast.literal_eval(sys.argv[2]))
