"""End to end over ROS: simulator_node and planner_node as their own processes (started as
``ros2 run`` would start them), driven by a test node, as another node on the graph would.

One pair of processes serves the whole module (a cold N = 65 solve of the seed scenario takes
a second or two, the replays run at ``time_scale`` x real time), and the tests run in file
order: plan and replay the seed scenario, change the world and replan, cancel, and finally
SIGINT both nodes.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import ros_harness as harness
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path as PathMsg
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from collocation_planner.problem.scenario import Pose
from collocation_planner.ros.conversions import (
    duration_to_seconds,
    path_to_arrays,
    pose_to_msg,
    stamp_to_seconds,
)

#: Needs ROS 2 (rclpy, messages): deselect with -m "not ros".
pytestmark = pytest.mark.ros

TIME_SCALE = 500.0
#: Poses at 100 Hz, so that even a fast solve sees several arrive while it runs.
POSE_RATE = 100.0
PLAN = "/collocation_planner/plan"
CANCEL = "/collocation_planner/cancel"
RESET = harness.RESET_SERVICE
REPORT = "/vehicle_simulator/report"
PROGRESS = "/collocation_planner/progress"
SOLVE_TIMEOUT = 90.0


class Graph(harness.NodeGroup):
    """The two node processes, the test node and what it has collected."""

    def __init__(self, tmp: Path) -> None:
        super().__init__(tmp, 31, "e2e_test",
                         simulator={"time_scale": TIME_SCALE, "rate": POSE_RATE})

    def connect(self) -> None:
        self.test.collect(String, REPORT, latched=True)
        self.test.collect(String, PROGRESS)
        for name in self.names:
            self.test.collect(PathMsg, f"/{name}/plan", latched=True)
            self.test.collect(JointTrajectory, f"/{name}/steering", latched=True)
            self.test.collect(PoseStamped, f"/{name}/pose")
        self.test.wait_for_service(PLAN, 30.0)
        self.test.wait_for_service(RESET, 30.0)
        super().connect()

    def plan(self) -> dict[str, Any]:
        success, answer = self.test.call_trigger(PLAN, SOLVE_TIMEOUT)
        assert success == answer["success"]
        return answer

    def latest(self, topic: str, stamp: float) -> Any:
        """The message of ``topic`` stamped ``stamp``, waited for."""
        return harness.wait_until(
            lambda: next((m for m in self.test.received(topic)
                          if abs(stamp_to_seconds(m.header.stamp) - stamp) < 1e-6), None),
            10.0, what=f"{topic} stamped {stamp}",
        )

    def reset_simulator(self) -> None:
        """Vehicles back to their starts, and wait until the simulator says so."""
        harness.reset_simulator(self.test, self.names, self.scenario.starts)

    def publish_world(self, msg_type: Any, topic: str, msg: Any, needle: str) -> None:
        """Publish like a user would (default, volatile QoS) until planner and simulator
        both log ``needle``."""
        publisher = self.test.publisher(msg_type, topic)
        harness.wait_until(lambda: publisher.get_subscription_count() >= 2, 10.0,
                           what=f"planner and simulator subscribed to {topic}")
        harness.publish_until_logged(publisher, msg, [self.planner, self.simulator], needle)


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Graph]:
    yield from harness.module_group(Graph(tmp_path_factory.mktemp("ros_e2e")))


def _check_streams(graph: Graph, answer: dict[str, Any], goal: Any) -> dict[str, np.ndarray]:
    """Both Paths and both steering streams of the plan arrived and agree with it."""
    stamp = answer["plan_stamp"]
    paths = {}
    for name, start in zip(graph.names, graph.scenario.starts):
        path = graph.latest(f"/{name}/plan", stamp)
        steering = graph.latest(f"/{name}/steering", stamp)
        assert path.header.frame_id == "map"
        t, x, y, _ = path_to_arrays(path)
        assert len(t) > 10 * graph.scenario.nodes - 10, "densely sampled"
        assert (x[0], y[0]) == pytest.approx((start.x, start.y), abs=1e-9), "from the pose"
        assert t[-1] == pytest.approx(answer["final_time"], abs=1e-6)
        assert math.hypot(x[-1] - goal[0], y[-1] - goal[1]) <= goal[2] + 1e-6
        assert steering.joint_names == ["steering"]
        assert len(steering.points) == graph.scenario.nodes
        times = [duration_to_seconds(p.time_from_start) for p in steering.points]
        assert times[0] == 0.0 and np.all(np.diff(times) > 0)
        assert times[-1] == pytest.approx(answer["final_time"], abs=1e-6)
        assert all(abs(p.positions[0]) <= math.pi / 2 + 1e-6 for p in steering.points)
        assert all(len(p.velocities) == 1 for p in steering.points)
        paths[name] = np.stack([x, y])
    return paths


def _check_report(graph: Graph, report: dict[str, Any]) -> None:
    for name in graph.names:
        entry = report["vehicles"][name]
        assert entry["inside_goal"], (name, entry)
        assert entry["min_obstacle_clearance"] >= -1e-3, (name, entry)
        assert entry["min_separation"] >= graph.scenario.min_separation - 1e-3, (name, entry)
        assert entry["plan_matched"] and entry["max_plan_deviation"] <= 0.05, (name, entry)


def test_seed_plan_replays_inside_the_goal_clear_and_on_the_plan(graph: Graph) -> None:
    graph.test.clear(PROGRESS)
    first = graph.test.call_trigger_async(PLAN, 10.0)
    # A second call while the first is being solved is answered at once, not queued.
    started = time.monotonic()
    second_ok, second = graph.test.call_trigger(PLAN, 10.0)
    second_wait = time.monotonic() - started
    first_ok, answer = first(SOLVE_TIMEOUT)
    if answer.get("status") == "busy":  # the executor may dispatch the two either way round
        (first_ok, answer), (second_ok, second) = (second_ok, second), (first_ok, answer)
    assert not second_ok and second["status"] == "busy" and "busy" in second["error"]
    assert second_wait < 2.0
    assert first_ok, answer
    for key in ("success", "status", "final_time", "solve_time_s", "iterations", "vehicles",
                "checks"):
        assert key in answer
    assert [v["name"] for v in answer["vehicles"]] == graph.names
    assert all(len(v["x"]) == answer["nodes"] for v in answer["vehicles"])
    assert answer["start_sources"] == {name: "pose" for name in graph.names}
    assert answer["checks"]["goal_reached"]

    # Poses kept arriving while the solver thread worked: more had come by the answer than
    # when Ipopt's first iteration was reported.
    progress = [json.loads(m.data) for m in graph.test.received(PROGRESS)]
    assert progress, "progress is published while solving"
    for name in graph.names:
        assert answer["poses_received"][name] > progress[0]["poses_received"][name], (
            name, progress[0], answer["poses_received"])

    goal = graph.scenario.goal
    _check_streams(graph, answer, (goal.x, goal.y, goal.radius))
    report = harness.wait_for_report(graph.test, graph.names, answer["plan_stamp"], 30.0,
                                     planned=True)
    _check_report(graph, report)


#: RViz display class -> the message type it shows.
RVIZ_TYPES = {
    "rviz_default_plugins/Path": "nav_msgs/msg/Path",
    "rviz_default_plugins/MarkerArray": "visualization_msgs/msg/MarkerArray",
    "rviz_default_plugins/Pose": "geometry_msgs/msg/PoseStamped",
}


def test_the_installed_rviz_view_shows_topics_the_nodes_publish_with_compatible_qos(
    graph: Graph
) -> None:
    """Every display of rviz/collocation_planner.rviz would receive data: its topic is
    published with its type, and its QoS matches (a Transient Local display of a volatile
    publisher, or a Reliable one of a best-effort publisher, shows nothing)."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    view = harness.package_prefix() / "share" / "collocation_planner" / "rviz"
    config = yaml.safe_load((view / "collocation_planner.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == graph.scenario.frame_id
    shown = set()
    for display in manager["Displays"]:
        if "Topic" not in display:
            continue
        topic = display["Topic"]["Value"]
        publishers = graph.test.node.get_publishers_info_by_topic(topic)
        assert publishers, f"{display['Name']}: nobody publishes {topic}"
        for info in publishers:
            assert info.topic_type == RVIZ_TYPES[display["Class"]], (topic, info.topic_type)
            if display["Topic"]["Durability Policy"] == "Transient Local":
                assert info.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
            if display["Topic"]["Reliability Policy"] == "Reliable":
                assert info.qos_profile.reliability == ReliabilityPolicy.RELIABLE, topic
        shown.add(topic)
    for name in graph.names:
        assert {f"/{name}/plan", f"/{name}/simulated_path", f"/{name}/pose"} <= shown
    assert "/collocation_planner/markers" in shown
    # Its "2D Goal Pose" tool publishes where the planner listens.
    goal_tool = next(t for t in manager["Tools"] if t["Class"] == "rviz_default_plugins/SetGoal")
    listeners = graph.test.node.get_subscriptions_info_by_topic(goal_tool["Topic"]["Value"])
    assert "collocation_planner" in {info.node_name for info in listeners}


def good_plan(graph: Graph) -> dict[str, Any]:
    """A plan of the world as it stands, from the starts, made by the test that needs one."""
    graph.reset_simulator()
    answer = graph.plan()
    assert answer["success"], answer
    return answer


def test_replan_respects_a_moved_obstacle_and_a_moved_goal(graph: Graph) -> None:
    seed = good_plan(graph)
    old = {name: graph.latest(f"/{name}/plan", seed["plan_stamp"]) for name in graph.names}
    graph.reset_simulator()
    # Put obstacle 4 on rover1's planned path, halfway, and move the goal 3 m.
    _, x, y, _ = path_to_arrays(old[graph.names[0]])
    centre, radius = (float(x[len(x) // 2]), float(y[len(y) // 2])), 1.5
    marker = Marker(ns="obstacles", id=4, type=Marker.CYLINDER, action=Marker.ADD)
    marker.header.frame_id = "map"
    marker.pose.position.x, marker.pose.position.y = centre
    marker.scale.x = marker.scale.y = 2 * radius
    marker.scale.z = 1.0
    graph.publish_world(MarkerArray, "/obstacles", MarkerArray(markers=[marker]),
                        "obstacles now")
    goal = (graph.scenario.goal.x - 3.0, graph.scenario.goal.y + 1.0, graph.scenario.goal.radius)
    graph.publish_world(PoseStamped, "/goal_pose",
                        pose_to_msg(Pose(goal[0], goal[1], 0.0), "map", Time()),
                        f"goal centre now ({goal[0]:.3f}, {goal[1]:.3f})")

    answer = graph.plan()
    assert answer["success"], answer
    assert [centre[0], centre[1], radius] in answer["obstacles"]
    assert answer["goal"] == list(goal)
    assert not answer["warm_start"], "a changed world starts cold"
    # The world enters the built NLP as parameters: same vehicles, obstacle count and N, no
    # rebuild (the node built its NLP at start-up, before the first call).
    assert answer["build_time_s"] == 0.0, answer
    paths = _check_streams(graph, answer, goal)
    for name, (px, py) in paths.items():
        clearance = np.hypot(px - centre[0], py - centre[1]).min() - radius
        assert clearance >= -1e-3, (name, clearance)
    report = harness.wait_for_report(graph.test, graph.names, answer["plan_stamp"], 30.0,
                                     planned=True)
    assert report["goal"] == {"x": goal[0], "y": goal[1], "radius": goal[2]}
    _check_report(graph, report)


def test_a_typed_moving_obstacle_is_planned_around_in_time(graph: Graph) -> None:
    from collocation_planner_msgs.msg import Obstacle, ObstacleArray

    moved = good_plan(graph)
    graph.reset_simulator()
    # A disc that comes down at 0.1 m/s onto rover1's last plan and is on it at its middle:
    # only a plan that knows when it will be there can keep clear of it.
    t, x, y, _ = path_to_arrays(graph.latest(f"/{graph.names[0]}/plan", moved["plan_stamp"]))
    middle = len(t) // 2
    speed, radius = 0.1, 1.0
    start = (float(x[middle]), float(y[middle]) + speed * float(t[middle]))
    mover = Obstacle(id="obstacles/6", x=start[0], y=start[1], radius=radius, vx=0.0,
                     vy=-speed)
    msg = ObstacleArray(obstacles=[mover])
    msg.header.frame_id = "map"
    publisher = graph.test.publisher(ObstacleArray, "/obstacle_states")
    harness.publish_until_logged(publisher, msg, [graph.planner],
                                 "/obstacle_states: 7 obstacles now")

    def clearance(px: np.ndarray, py: np.ndarray, pt: np.ndarray) -> float:
        return float((np.hypot(px - start[0], py - (start[1] - speed * pt)) - radius).min())

    assert clearance(x, y, t) < -0.5, "the plan that ignores it drives through it"
    answer = graph.plan()
    assert answer["success"], answer
    assert [start[0], start[1], radius] in answer["obstacles"]
    assert answer["obstacle_velocities"][answer["obstacles"].index(
        [start[0], start[1], radius])] == [0.0, -speed]
    for name in graph.names:
        pt, px, py, _ = path_to_arrays(graph.latest(f"/{name}/plan", answer["plan_stamp"]))
        assert clearance(px, py, pt) >= -1e-3, name


def test_cancel_stops_a_solve_and_the_last_good_plan_stays_latched(graph: Graph) -> None:
    good = good_plan(graph)
    graph.reset_simulator()
    # A cold seed plan is over in a fraction of a second, before a cancel could reach it. The
    # goal circle (18.5, 15.5), radius 1.15 m, passes the packing bound (1.125 m for two
    # vehicles 2.25 m apart), but the seed's obstacle 4 at (17.5, 15.5), radius 1.8 m, leaves
    # free only a cap 2.11 m across: no plan, and Ipopt needs about 990 iterations (7 s at
    # N = 65 here) to find that out. This world stays for the SIGINT test below. The file's
    # obstacles first: the tests above moved obstacle 4 by a marker and added a typed one, and
    # setting an obstacle parameter replaces what the topics said.
    xs = [o.x for o in graph.scenario.obstacles]
    for name, value in (("obstacles.x", xs), ("goal.x", 18.5), ("goal.y", 15.5),
                        ("goal.radius", 1.15)):
        result = harness.set_parameter(graph.test, "collocation_planner", name, value)
        assert result.successful, result.reason
    graph.test.clear(PROGRESS)
    call = graph.test.call_trigger_async(PLAN, 10.0)
    harness.wait_until(lambda: graph.test.received(PROGRESS), 30.0, what="solve progress")
    cancelled_at = time.monotonic()
    ok, ack = graph.test.call_trigger(CANCEL, 5.0)
    assert ok and ack["status"] == "cancel_requested", ack
    ok, answer = call(10.0)
    assert time.monotonic() - cancelled_at < 1.0 + 0.5  # within a second (+ call overhead)
    assert not ok and answer["status"] == "cancelled", answer
    ok, idle = graph.test.call_trigger(CANCEL, 5.0)
    assert not ok and idle["status"] == "idle"

    # A late subscriber still gets the last good plan.
    late = harness.TestNode("late_subscriber")
    try:
        late.collect(PathMsg, f"/{graph.names[0]}/plan", latched=True)
        message = harness.wait_until(lambda: late.received(f"/{graph.names[0]}/plan"), 10.0,
                                     what="the latched plan")[0]
        assert stamp_to_seconds(message.header.stamp) == pytest.approx(good["plan_stamp"])
    finally:
        late.close()


def test_sigint_stops_both_nodes_cleanly_even_during_a_solve(graph: Graph) -> None:
    graph.test.clear(PROGRESS)
    call = graph.test.call_trigger_async(PLAN, 10.0)  # the world with no plan: a long solve
    harness.wait_until(lambda: graph.test.received(PROGRESS), 30.0, what="solve progress")
    for process in (graph.planner, graph.simulator):
        assert process.alive(), process.log()
        code = process.interrupt(timeout=15.0)
        log = process.log()
        assert code == 0, log
        assert not harness.traceback_in(log), log
        assert "never retrieved" not in log, log
    # The interrupted call was answered before the planner went.
    ok, answer = call(1.0)
    assert not ok and answer["status"] == "cancelled", answer


@pytest.mark.parametrize(("executable", "name", "value"), [
    ("planner_node", "goal.radius", "-2.5"),
    # Issue #12's bad input: a negative standard deviation, a per-vehicle list of the wrong
    # length, an obstacle velocity past the limit.
    ("simulator_node", "disturbance.steering_noise", "-0.1"),
    ("simulator_node", "vehicle.speed", [0.2, 0.3, 0.4]),
    ("planner_node", "obstacles.vx", "[0.0, 0.0, 0.0, 0.0, 0.0, 500.0]"),
])
def test_invalid_parameters_stop_the_node_at_start_up_naming_the_value(
    tmp_path: Path, executable: str, name: str, value: Any
) -> None:
    params_file, overrides = harness.config_file("seed_scenario.yaml"), {name: value}
    if isinstance(value, list):
        # In the file: rclpy ignores a -p list over a value the file gives as one number.
        document = yaml.safe_load(params_file.read_text())
        section, key = name.split(".")
        document["/**"]["ros__parameters"][section][key] = value
        params_file, overrides = tmp_path / "bad.yaml", {}
        params_file.write_text(yaml.safe_dump(document))
    process = harness.NodeProcess(executable, params_file, harness.domain_id(salt=77),
                                  tmp_path, overrides)
    try:  # a node that does not exit must not outlive the test (it would keep publishing)
        code = process.process.wait(30.0)
    finally:
        process.stop()
    log = process.log()
    assert code == 2, log
    assert name in log, log
    assert not harness.traceback_in(log), log


HANGING_NODE = """
import signal
import sys
import threading

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from collocation_planner.ros import main as node_main

node_main.SHUTDOWN_LIMIT = 1.0
# As the entry points do: a process started from a background job has SIGINT ignored.
signal.signal(signal.SIGINT, signal.default_int_handler)


class Hanging(Node):
    def __init__(self):
        super().__init__("hanging_node")
        self.create_timer(0.1, lambda: print("spinning", flush=True))

    def close(self):
        threading.Event().wait()  # a teardown that never returns


sys.exit(node_main.run_node(None, "hanging_node", Hanging, SingleThreadedExecutor))
"""


def test_a_shutdown_that_hangs_still_ends_the_process_and_logs_where(tmp_path: Path) -> None:
    # The nodes' own run_node, with a close() that never returns: the process still exits,
    # with its code, and its log shows every thread's stack, the hanging call among them.
    script = tmp_path / "hanging_node.py"
    script.write_text(HANGING_NODE)
    log_path = tmp_path / "hanging_node.log"
    with open(log_path, "w", encoding="utf-8") as log:
        process = subprocess.Popen(
            [sys.executable, str(script)], stdout=log, stderr=subprocess.STDOUT,
            env=harness.ros_environment(harness.domain_id(salt=79)), start_new_session=True)
    try:
        harness.wait_until(lambda: "spinning" in log_path.read_text(), 30.0,
                           what="the node spinning")
        process.send_signal(signal.SIGINT)
        code = process.wait(10.0)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(5.0)
    text = log_path.read_text()
    assert code == 0, text
    assert "shutdown did not finish in 1 s" in text, text
    # faulthandler's frame of the hanging close(), in the dump of the main thread.
    assert any("hanging_node.py" in line and line.endswith(" in close")
               for line in text.splitlines()), text


@pytest.mark.parametrize("executable", ["planner_node", "simulator_node"])
def test_sigint_while_the_node_is_still_starting_exits_cleanly(
    executable: str, tmp_path: Path
) -> None:
    # Ctrl-C right after `ros2 run`: while rclpy and CasADi are still being imported, while
    # rclpy initialises and while the node is being made (which phase a delay hits depends on
    # the machine's load).
    for delay in (0.2, 0.6, 1.2):
        process = harness.NodeProcess(
            executable, harness.config_file("seed_scenario.yaml"),
            harness.domain_id(salt=78), tmp_path,
        )
        time.sleep(delay)
        code = process.interrupt()
        log = process.log()
        assert code == 0, log
        assert not harness.traceback_in(log), log


SIGNAL_IN_TASK_NODE = """
import os
import signal
import sys

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from collocation_planner.ros import main as node_main

signal.signal(signal.SIGINT, signal.default_int_handler)  # as the entry points do


class Ticking(Node):
    def __init__(self):
        super().__init__("ticking_node")
        self.create_timer(0.001, lambda: None)


calls = 0


def deliver_sigint_inside_task_init(frame, event, arg):
    # The moment a Ctrl-C can hit at random (1 run of 4 of `make run`), made certain: the
    # signal is handled at the next bytecode boundary, inside rclpy's Task.__init__.
    global calls
    code = frame.f_code
    if event == "call" and code.co_name == "__init__" and code.co_filename.endswith("task.py"):
        calls += 1
        if calls == 50:
            sys.setprofile(None)
            os.kill(os.getpid(), signal.SIGINT)


def make_node():
    node = Ticking()
    sys.setprofile(deliver_sigint_inside_task_init)
    return node


sys.exit(node_main.run_node(None, "ticking_node", make_node, SingleThreadedExecutor))
"""


def test_sigint_inside_the_executor_leaves_no_half_built_task(tmp_path: Path) -> None:
    # A SIGINT that arrives while the executor is making a Task (a timer at 1 kHz makes
    # one every millisecond) must end the node as cleanly as any other: exit 0 and no
    # "Exception ignored in: <function Future.__del__>" at exit.
    script = tmp_path / "ticking_node.py"
    script.write_text(SIGNAL_IN_TASK_NODE)
    env = harness.ros_environment(harness.domain_id(salt=83))
    env["PYTHONPATH"] = f"{harness.REPO}:{env['PYTHONPATH']}"  # this checkout's run_node
    result = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=60.0,
        env=env, start_new_session=True)
    text = result.stdout + result.stderr
    assert result.returncode == 0, text
    assert "Exception ignored" not in text, text
    assert not harness.traceback_in(text), text
