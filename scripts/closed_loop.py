#!/usr/bin/env python3
"""The closed loop on one scenario, over ROS (``make run``).

    scripts/closed_loop.py SCENARIO.yaml --output DIR [--time-scale X] [--domain-id D]

Starts ``simulator_node`` and ``planner_node`` as their own processes (the installed
executables, as ``ros2 run`` would start them) with the scenario file, sends a goal to the
``/collocation_planner/plan_paths`` action from a client node (printing its feedback as it
comes), lets the simulator replay the published steering at ``X`` x real time, and waits for
its report. Then it prints the report, writes
``DIR/closed_loop_report.json`` and ``DIR/closed_loop.png`` (the last plan vs its simulated
replay, the whole driven paths as the poses said, where each replan started, and the track of
every moving obstacle), and stops both nodes with SIGINT. The nodes' logs are
``DIR/planner_node.log`` and ``DIR/simulator_node.log``.

Exit status: 0 only if the plan succeeded, every vehicle ended inside the goal circle with
obstacle clearance >= -1e-3 m, separation >= min_separation - 1e-3 m and deviation from its
plan <= 0.05 m (in a disturbed world: arrival spread <= 2 s instead), and both nodes exited
0 without a traceback; 1 otherwise; 2 for a bad
scenario file or arguments. Discovery stays on this machine, on a private domain id.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parent.parent
# The package from this checkout (the client side); its process helpers are the end-to-end
# tests' own, so both start nodes the same way.
sys.path.insert(0, str(REPO))

from collocation_planner.problem.scenario import (  # noqa: E402
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    load_scenario,
    read_parameters_file,
)
from collocation_planner.ros import testing as harness  # noqa: E402

ACTION = "/collocation_planner/plan_paths"
STAGE_NAMES = ("route search", "coarse screening", "fine solve", "verification")
REPORT = "/vehicle_simulator/report"
REPLAN = "/collocation_planner/replan"
CLEARANCE_TOLERANCE = 1e-3  # [m]
SEPARATION_TOLERANCE = 1e-3  # [m]
DEVIATION_LIMIT = 0.05  # [m]
SPREAD_LIMIT = 2.0  # [s] arrival-time spread of a disturbed fleet


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", type=Path, help="scenario file (ROS 2 parameters YAML)")
    parser.add_argument("--output", type=Path, required=True, help="directory for the results")
    parser.add_argument("--time-scale", type=float, default=None,
                        help="simulated seconds per real second (default: 100, or the "
                             "file's time_scale when it replans)")
    parser.add_argument("--replan-period", type=float, default=None,
                        help="planner's receding-horizon period [s, wall]; 0 = plan once "
                             "(default: the file's replan_period)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS domain id 1..232 (default: a private one from the pid)")
    return parser


def _checks(scenario: Scenario, report: dict[str, Any], disturbed: bool) -> dict[str, bool]:
    """What must hold for every vehicle of the report. In a disturbed world the vehicles
    cannot follow a plan exactly, so there the arrival spread is checked instead of the
    distance from the plan."""
    entries = [report["vehicles"][name] for name in scenario.vehicle_names]

    def holds(key: str, ok: Any) -> bool:
        return all(entry[key] is None or ok(entry[key]) for entry in entries)

    checks = {
        "inside_goal": all(entry["inside_goal"] for entry in entries),
        "obstacle_clearance": holds("min_obstacle_clearance",
                                    lambda v: v >= -CLEARANCE_TOLERANCE),
        "separation": holds("min_separation",
                            lambda v: v >= scenario.min_separation - SEPARATION_TOLERANCE),
    }
    if disturbed:
        spread = report.get("arrival_spread")
        checks["arrival_spread"] = spread is not None and spread <= SPREAD_LIMIT
    else:
        checks["plan_deviation"] = all(
            entry["max_plan_deviation"] is not None
            and entry["max_plan_deviation"] <= DEVIATION_LIMIT for entry in entries)
    return checks


def _print_report(scenario: Scenario, answer: dict[str, Any], report: dict[str, Any]) -> None:
    print(f"plan: {answer['status']}, tf = {answer['final_time']:.2f} s, "
          f"{answer['iterations']} iterations, planning time {answer['planning_time_s']:.2f} s")
    print(f"replay report (goal ({report['goal']['x']}, {report['goal']['y']}), "
          f"radius {report['goal']['radius']} m):")
    print(f"  {'vehicle':<10} {'final x':>9} {'final y':>9} {'in goal':>8} {'clearance':>10} "
          f"{'separation':>11} {'deviation':>10} {'arrival':>8} {'replans':>8}")
    for name in scenario.vehicle_names:
        entry = report["vehicles"][name]

        def number(value: float | None, width: int, digits: str = ".4f") -> str:
            return f"{'n/a':>{width}}" if value is None else f"{value:>{width}{digits}}"

        print(f"  {name:<10} {entry['final_pose']['x']:>9.3f} {entry['final_pose']['y']:>9.3f} "
              f"{str(entry['inside_goal']):>8} {number(entry['min_obstacle_clearance'], 10)} "
              f"{number(entry['min_separation'], 11)} "
              f"{number(entry['max_plan_deviation'], 10, '.2e')} "
              f"{number(entry.get('arrival_time'), 8, '.1f')} {entry.get('replans', 0):>8}")
    spread = report.get("arrival_spread")
    print(f"  arrival spread: {'n/a' if spread is None else f'{spread:.2f} s'}")


def _replan_statistics(client: harness.TestNode) -> dict[str, Any]:
    """What ~/replan said during the run: count, failures, latency median and max [s]."""
    replans = [json.loads(m.data) for m in client.received(REPLAN)]
    if not replans:
        return {"count": 0}
    latency = np.array([r["latency_s"] for r in replans])
    stats = {"count": len(replans), "failed": sum(not r["success"] for r in replans),
             "warm": sum(bool(r["warm_start"]) for r in replans),
             "latency_median_s": float(np.median(latency)), "latency_max_s": float(latency.max()),
             "iterations": [r["iterations"] for r in replans]}
    print(f"replans: {stats['count']} ({stats['warm']} warm, {stats['failed']} failed), latency "
          f"median {stats['latency_median_s']:.3f} s, max {stats['latency_max_s']:.3f} s")
    return stats


def _plan_through_the_action(client: harness.TestNode, scenario: Scenario) -> dict[str, Any]:
    """Send a PlanPaths goal, print its feedback as it comes; the result as a dict."""
    from collocation_planner.ros.conversions import duration_to_seconds, stamp_to_seconds
    from collocation_planner.simulation.result import json_safe
    from collocation_planner_msgs.action import PlanPaths

    print(f"goal to {ACTION} ...")
    call = client.send_goal(PlanPaths, ACTION, PlanPaths.Goal(), 60.0)
    shown = 0
    deadline = time.monotonic() + scenario.solver.max_solve_time + 60.0
    while not call.done and time.monotonic() < deadline:
        time.sleep(0.02)
        for _, feedback in call.feedback[shown:]:
            print(f"  feedback: {STAGE_NAMES[feedback.stage]:<16} {feedback.candidate:<17} "
                  f"iteration {feedback.iteration:>4}  objective {feedback.objective:10.4f}  "
                  f"violation {feedback.constraint_violation:9.2e}  "
                  f"{duration_to_seconds(feedback.elapsed_time):6.2f} s")
        shown = len(call.feedback)
    _, result = call.result(1.0)
    checks = result.checks
    return {
        "success": result.error_code == PlanPaths.Result.NONE,
        "status": result.status, "error_code": result.error_code, "error": result.error_msg,
        "final_time": duration_to_seconds(result.final_time),
        "planning_time_s": duration_to_seconds(result.planning_time),
        "iterations": result.iterations, "warm_start": result.warm_start,
        "plan_stamp": stamp_to_seconds(result.paths[0].header.stamp) if result.paths else None,
        "goal": [scenario.goal.x, scenario.goal.y, scenario.goal.radius],
        "obstacles": [[o.x, o.y, o.radius, o.vx, o.vy] for o in scenario.obstacles],
        "checks": json_safe({"goal_reached": checks.goal_reached,
                             "min_obstacle_clearance": checks.min_obstacle_clearance,
                             "min_separation": checks.min_separation,
                             "max_plan_deviation": checks.max_plan_deviation}),
    }


def _planned_world(scenario: Scenario, answer: dict[str, Any],
                   starts: list[Pose]) -> Scenario:
    """The scenario as the planner saw it (its answer names the goal and obstacles)."""
    goal = Circle(*answer["goal"])
    obstacles = tuple(Circle(x, y, r, vx=vx, vy=vy) for x, y, r, vx, vy in answer["obstacles"])
    return scenario.replace(starts=tuple(starts), goal=goal, obstacles=obstacles)


def _figure(scenario: Scenario, answer: dict[str, Any], client: harness.TestNode,
            path: Path) -> None:
    """The plan ``answer`` made (from /<v>/plan and /<v>/steering) vs its simulated replay
    (/<v>/simulated_path) when it was followed to its end; when it was replanned, the first
    plan, the driven paths and the replan starts (:func:`_draw_mission`) instead."""
    from collocation_planner.analysis.plotting import plot_plan
    from collocation_planner.ros.conversions import duration_to_seconds, path_to_arrays
    from collocation_planner.simulation.replay import PlanChecks, SimulatedPath
    from collocation_planner.transcriptions.trajectory import VehiclePlan

    stamp = answer["plan_stamp"]

    def stamped(topic: str) -> Any:
        return next((m for m in client.received(topic)
                     if abs(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - stamp) < 1e-6),
                    None)

    plans, simulated, starts = [], [], []
    for name in scenario.vehicle_names:
        t, x, y, yaw = path_to_arrays(stamped(f"/{name}/plan"))
        steering = stamped(f"/{name}/steering")
        node_t = np.array([duration_to_seconds(p.time_from_start) for p in steering.points])
        node_steering = np.array([p.positions[0] for p in steering.points])
        # The dense Path contains the nodes; the node states rebuild the same cubic.
        plans.append(VehiclePlan(name, node_t, np.interp(node_t, t, x), np.interp(node_t, t, y),
                                 np.interp(node_t, t, yaw), node_steering))
        starts.append(Pose(float(x[0]), float(y[0]), float(yaw[0])))
        replayed = stamped(f"/{name}/simulated_path")
        if replayed is not None:  # followed to its end: not replanned
            st, sx, sy, syaw = path_to_arrays(replayed)
            simulated.append(SimulatedPath(name, st, sx, sy, syaw))
    checks = answer.get("checks") or {}
    result = SimpleNamespace(
        vehicles=plans, final_time=answer["final_time"], success=answer["success"],
        status=answer["status"], nodes=len(plans[0].t),
        checks=PlanChecks(**{k: (math.inf if v is None else v) for k, v in checks.items()}),
    )
    # The figure's time 0 is the first plan's: obstacles are drawn where it saw them.
    world = _planned_world(scenario, answer, starts)
    figure = plot_plan(world, result, simulated,
                       title=f"closed loop over ROS: {', '.join(world.vehicle_names)}")
    _draw_mission(figure, scenario, client)
    figure.savefig(path, dpi=120)


def _draw_mission(figure: Any, scenario: Scenario, client: harness.TestNode) -> None:
    """On the map: each vehicle's driven path (every pose the simulator published, noise
    included) and a dot where each of its plans began (the first plan and every replan)."""
    from collocation_planner.analysis.plotting import vehicle_color
    from collocation_planner.ros.conversions import path_to_arrays, pose_from_msg

    ax = next(a for a in figure.axes if a.get_label() == "map")
    for i, name in enumerate(scenario.vehicle_names):
        poses = [pose_from_msg(m) for m in client.received(f"/{name}/pose")]
        if poses:
            ax.plot([p.x for p in poses], [p.y for p in poses], color=vehicle_color(i),
                    linewidth=0.8, alpha=0.6, gid=f"driven:{name}")
        starts = [path_to_arrays(m) for m in client.received(f"/{name}/plan") if m.poses]
        ax.plot([s[1][0] for s in starts], [s[2][0] for s in starts], linestyle="none",
                marker=".", markersize=5, color=vehicle_color(i), gid=f"replans:{name}")
    from matplotlib.lines import Line2D

    legend = ax.get_legend()
    handles = list(legend.legend_handles) if legend is not None else []
    handles += [Line2D([], [], color="0.3", linewidth=0.8, label="driven (poses)"),
                Line2D([], [], color="0.3", marker=".", linestyle="none",
                       label="plan starts (replans)")]
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.85)


def run(args: argparse.Namespace) -> int:
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    file_values = read_parameters_file(args.scenario)
    replan = (args.replan_period if args.replan_period is not None
              else float(file_values.get("replan_period", 0.0)))
    if args.time_scale is None:
        args.time_scale = float(file_values.get("time_scale", 1.0)) if replan > 0 else 100.0
    if not args.time_scale > 0 or not math.isfinite(args.time_scale):
        print(f"error: --time-scale = {args.time_scale}: must be > 0", file=sys.stderr)
        return 2
    output = args.output.resolve()
    output.mkdir(parents=True, exist_ok=True)
    domain = args.domain_id if args.domain_id is not None else harness.domain_id(salt=101)
    harness.pin_discovery(domain)
    params_file = args.scenario.resolve()
    names = list(scenario.vehicle_names)
    print(f"closed loop: {params_file.name}, vehicles {names}, time scale {args.time_scale}, "
          f"replan period {replan} s, ROS domain {domain}")

    document: dict[str, Any] = {"scenario": str(params_file), "time_scale": args.time_scale,
                                "replan_period": replan}
    simulator = harness.NodeProcess("simulator_node", params_file, domain, output,
                                    {"time_scale": args.time_scale})
    planner = harness.NodeProcess("planner_node", params_file, domain, output,
                                  {"replan_period": replan})
    client = None
    held = False
    try:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path as PathMsg
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory

        client = harness.TestNode("closed_loop")
        client.collect(String, REPORT, latched=True)
        client.collect(String, REPLAN)
        for name in names:
            client.collect(PoseStamped, f"/{name}/pose")
            client.collect(PathMsg, f"/{name}/plan", latched=True)
            client.collect(JointTrajectory, f"/{name}/steering", latched=True)
            client.collect(PathMsg, f"/{name}/simulated_path", latched=True)
        harness.wait_until_connected(client, names, 60.0)
        answer = _plan_through_the_action(client, scenario)
        document["plan"] = answer
        if not answer["success"]:
            print(f"plan failed ({answer.get('status')}): {answer.get('error')}")
        else:
            replay = answer["final_time"] / args.time_scale
            disturbed = any(value for name, value in file_values.items()
                            if name.startswith("disturbance.") and name != "disturbance.seed")
            report = harness.wait_for_report(client, names, answer["plan_stamp"], replay + 60.0,
                                             or_later=replan > 0, planned=not disturbed)
            document["report"] = report
            checks = _checks(scenario, report, disturbed)
            document["checks"] = checks
            _print_report(scenario, answer, report)
            document["replans"] = _replan_statistics(client)
            # The largest steering any stream commanded, per vehicle [rad]: within its limit.
            document["steering_peak"] = {
                name: max((abs(p.positions[0]) for m in client.received(f"/{name}/steering")
                           for p in m.points), default=None) for name in names}
            figure = output / "closed_loop.png"
            _figure(scenario, answer, client, figure)
            print(f"figure: {figure}")
            held = all(checks.values())
            for name, ok in checks.items():
                print(f"  {name}: {'ok' if ok else 'FAILED'}")
    except (TimeoutError, FileNotFoundError) as error:
        print(f"error: {error}", file=sys.stderr)
        document["error"] = str(error)
    finally:
        if client is not None:
            client.close()
        codes = {"simulator_node": simulator.interrupt(), "planner_node": planner.interrupt()}
    clean = {
        name: code == 0 and not harness.traceback_in(process.log())
        for (name, code), process in zip(codes.items(), (simulator, planner))
    }
    document["exit_codes"] = codes
    document["clean_exit"] = clean
    document["held"] = held and all(clean.values())
    path = output / "closed_loop_report.json"
    path.write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    print(f"nodes stopped with SIGINT: exit codes {codes}"
          + ("" if all(clean.values()) else f", NOT clean: see {output}/*.log"))
    print(f"report: {path}")
    print("closed loop: " + ("everything held" if document["held"] else "FAILED"))
    return 0 if document["held"] else 1


def main(argv: list[str] | None = None) -> int:
    return run(_parser().parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
