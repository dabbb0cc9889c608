"""Console entry points of the nodes (``ros2 run collocation_planner planner_node``).

A SIGINT that arrives while rclpy, CasADi and SciPy are still being imported would otherwise
end the process with a KeyboardInterrupt traceback; until the node's own ``main()`` takes
over, it ends the process quietly with exit code 0.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from typing import Any


def _exit_quietly(signum: int, frame: Any) -> None:
    # Not sys.exit: a SystemExit raised while a C extension (rclpy's pybind11 module) is
    # initialising comes out as an import error with a traceback. Nothing has started yet
    # that would need cleaning up.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _run(module: str) -> int:
    signal.signal(signal.SIGINT, _exit_quietly)
    signal.signal(signal.SIGTERM, _exit_quietly)
    main = importlib.import_module(f"collocation_planner.{module}").main
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    return main()


def planner_node() -> int:
    """``planner_node``: see :mod:`collocation_planner.planner_node`."""
    return _run("planner_node")


def simulator_node() -> int:
    """``simulator_node``: see :mod:`collocation_planner.simulator_node`."""
    return _run("simulator_node")
