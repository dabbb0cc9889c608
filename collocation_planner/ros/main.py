"""A node process's life, and the console entry points (``ros2 run collocation_planner
planner_node`` / ``simulator_node``).

:func:`run_node` inits rclpy, spins until SIGINT or SIGTERM and shuts down cleanly, using its
own SIGINT handling instead of rclpy's, which shuts the context down at once: a node's
``close()`` still runs with the context alive, so a solve in progress is cancelled and its
caller answered. The signal only sets a flag that the main loop reads between short spin
slices: an exception raised from a signal handler lands at whatever bytecode runs, and inside
rclpy's executor that can be the middle of ``Task.__init__``, whose half-built Task then fails
in ``Future.__del__`` ("no attribute '_exception'") when it is collected at exit.
A SIGINT that arrives while rclpy, CasADi and SciPy are still being imported ends the
process quietly with exit code 0.
"""

from __future__ import annotations

import faulthandler
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["planner_node", "run_node", "simulator_node"]

#: How long one wait of the main loop lasts [s]: a SIGINT is acted on within this time.
SPIN_PERIOD = 0.1
#: Longest the shutdown may take [s] before the process ends anyway, with its exit code,
#: after writing every thread's stack to stderr. A node's close() is bounded by its own
#: timeouts (about 10 s at worst, a second in practice); in one CI run a planner node still
#: had not exited 15 s after its SIGINT, with nothing logged after its solve was cancelled.
SHUTDOWN_LIMIT = 12.0


class _InvalidArguments(ValueError):
    """The node's ROS command line (its parameters files included) cannot be parsed."""


def _exit_quietly(signum: int, frame: Any) -> None:
    # Not sys.exit: a SystemExit raised while a C extension (rclpy's pybind11 module) is
    # initialising comes out as an import error with a traceback. Nothing has started yet
    # that would need cleaning up.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


class _StopRequest:
    """Set by SIGINT/SIGTERM (the handler raises nothing); read by the main loop."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: Any) -> None:
        self.requested = True


def _ignore_interrupts() -> None:
    """During shutdown a second Ctrl-C must not cut the clean-up short with a traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)


def run_node(args: list[str] | None, node_name: str, make_node: Callable[[], Any],
             make_executor: Callable[[], Any]) -> int:
    """The whole life of a node process: init, spin until SIGINT/SIGTERM, clean shutdown.

    Returns:
        0 after a normal shutdown (SIGINT or SIGTERM included), 2 when the parameters are
        invalid (logged with the parameter and value) or rcl cannot parse the command line
        or a parameters file (logged with rcl's reason).
    """
    # Imported here, not at the top: the entry points import this module before they hand
    # SIGINT over (the node module that calls this has imported rclpy already).
    import rclpy
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation
    from rclpy.logging import get_logger
    from rclpy.signals import SignalHandlerOptions

    from collocation_planner.problem.scenario import ScenarioError

    node = executor = None
    code = 0
    stop = _StopRequest()
    try:  # from the first line: a Ctrl-C may come while rclpy is still initialising
        signal.signal(signal.SIGINT, stop)
        signal.signal(signal.SIGTERM, stop)  # ros2 launch's second step ends us too
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except rclpy_implementation.RCLError as error:
            # rcl cannot parse the command line, a --params-file included; its message names
            # the file and the line (cut before the C source locations it appends).
            raise _InvalidArguments(str(error).split(", at /")[0]) from None
        executor = make_executor()
        node = make_node()
        executor.add_node(node)
        while executor.context.ok() and not stop.requested:
            executor.spin_once(timeout_sec=SPIN_PERIOD)
    except (KeyboardInterrupt, ExternalShutdownException):  # a Ctrl-C before our handler
        pass
    except (ScenarioError, InvalidParameterTypeException, InvalidParameterValueException,
            _InvalidArguments) as error:
        get_logger(node_name).fatal(f"cannot start: {error}")
        code = 2
    finally:
        _ignore_interrupts()
        watchdog = _shutdown_watchdog(node_name, code)
        close = getattr(node, "close", None)
        if callable(close):
            close()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
            _drain_callbacks(executor)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        watchdog.cancel()
        faulthandler.cancel_dump_traceback_later()
    return code


def _drain_callbacks(executor: Any) -> None:
    """Wait for the callbacks still running on a multi-threaded executor's worker threads.

    rclpy 7.1's ``Executor.shutdown`` does not wait for them (its wait sits behind a check of
    the flag it has just set), so a callback still in flight could touch the node while it
    was destroyed: "cannot use Destroyable because destruction was requested", printed at
    exit as an exception never retrieved. The shutdown watchdog bounds this wait.
    """
    pool = getattr(executor, "_executor", None)  # MultiThreadedExecutor's ThreadPoolExecutor
    if pool is not None:
        pool.shutdown(wait=True)


def _shutdown_watchdog(node_name: str, code: int) -> threading.Timer:
    """Ends the process with ``code`` if the shutdown outlasts :data:`SHUTDOWN_LIMIT`, after
    faulthandler has written every thread's stack (from its own C thread, so even a thread
    that holds the GIL cannot stop the dump)."""
    faulthandler.dump_traceback_later(SHUTDOWN_LIMIT, exit=False)

    def give_up() -> None:
        sys.stderr.write(f"[{node_name}] shutdown did not finish in {SHUTDOWN_LIMIT:.0f} s "
                         "(thread stacks above); exiting anyway\n")
        sys.stderr.flush()
        os._exit(code)

    timer = threading.Timer(SHUTDOWN_LIMIT + 0.5, give_up)
    timer.daemon = True
    timer.start()
    return timer


def _run(module: str) -> int:
    signal.signal(signal.SIGINT, _exit_quietly)
    signal.signal(signal.SIGTERM, _exit_quietly)
    main = importlib.import_module(f"collocation_planner.ros.{module}").main
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    return main()


def planner_node() -> int:
    """``planner_node``: see :mod:`collocation_planner.ros.planner.node`."""
    return _run("planner.node")


def simulator_node() -> int:
    """``simulator_node``: see :mod:`collocation_planner.ros.simulator.node`."""
    return _run("simulator.node")
