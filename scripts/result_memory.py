#!/usr/bin/env python3
"""RSS of a planner node over many answered PlanPaths goals (how much a kept result costs).

    scripts/result_memory.py --output DIR [--goals 500] [--result-timeout 60]

Starts ``planner_node`` on the seed scenario (a private domain, as ``make run``), sends
``--goals`` goals one after another (each a real two-vehicle plan from the file's start
poses, given in the goal, so no simulator is needed and every plan is the same), and
prints the planner process's resident set size [MB] every 50 answered goals, with the wall
time since the first goal. The planner keeps each answered result ``--result-timeout`` s
(the node parameter), so its RSS levels off once results expire as fast as new ones come.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "tools"))

import ros_harness as harness  # noqa: E402


def rss_mb(pid: int) -> float:
    """Resident set size of process ``pid`` [MB] (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for pid {pid}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=Path, required=True, help="directory for the logs")
    parser.add_argument("--goals", type=int, default=500)
    parser.add_argument("--result-timeout", type=float, default=60.0, help="[s]")
    args = parser.parse_args(argv)
    from builtin_interfaces.msg import Time

    from collocation_planner.ros.conversions import pose_to_msg
    from collocation_planner_msgs.action import PlanPaths

    args.output.mkdir(parents=True, exist_ok=True)
    group = harness.NodeGroup(args.output, salt=151, test_name="result_memory",
                              planner={"result_timeout": args.result_timeout},
                              with_simulator=False)
    goal = PlanPaths.Goal(start_vehicles=group.names, start_poses=[
        pose_to_msg(start, group.scenario.frame_id, Time()) for start in group.scenario.starts])
    try:
        pid = group.planner.pid
        start = time.monotonic()
        print(f"result_timeout {args.result_timeout} s; goals, RSS [MB], wall [s], failures")
        failures = 0
        print(f"{0:6d} {rss_mb(pid):8.1f} {0.0:8.1f} {failures:4d}", flush=True)
        for answered in range(1, args.goals + 1):
            call = group.test.send_goal(PlanPaths, "/collocation_planner/plan_paths",
                                        goal, 60.0)
            _, result = call.result(120.0)
            failures += result.error_code != PlanPaths.Result.NONE
            if answered % 50 == 0:
                print(f"{answered:6d} {rss_mb(pid):8.1f} {time.monotonic() - start:8.1f} "
                      f"{failures:4d}", flush=True)
        group.alive()
    finally:
        group.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
