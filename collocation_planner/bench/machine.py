"""The machine a benchmark runs on: what its report says of it, and the solver's one-time
warm-up before anything is timed."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
from pathlib import Path

import casadi as ca
import numpy as np
import scipy

__all__ = ["machine_facts", "warm_up_solver"]


def machine_facts() -> dict:
    """What a benchmark report says of the machine and the code it ran on: CPU, versions,
    git commit, load average at the start."""
    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(
                ["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True,
                text=True, timeout=10, check=True,
            )
            return out.stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    model = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    status = git("status", "--porcelain", "--untracked-files=no")
    return {
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "cpu_count": os.cpu_count(),
        "cpus_usable": usable,
        "cpu_model": model,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "casadi": ca.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "git_commit": git("rev-parse", "HEAD"),
        "git_dirty": None if status is None else bool(status),
        "load_average_start": list(os.getloadavg()),
    }


def warm_up_solver() -> None:
    """Load the Ipopt plugin once, so the first timed run does not pay for it."""
    x = ca.SX.sym("x")
    solver = ca.nlpsol(
        "warm_up", "ipopt", {"x": x, "f": (x - 1) ** 2},
        {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"},
    )
    solver(x0=0.0)
