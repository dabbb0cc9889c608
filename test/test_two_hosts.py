"""Planner and simulator on two "hosts": two network namespaces joined by a veth pair whose
addresses (10.233.7.1/30, 10.233.7.2/30) exist only inside them, discovery by
``ROS_STATIC_PEERS`` with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, and DDS over UDP only
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: both namespaces share this machine's /dev/shm, and Fast
DDS's shared memory would carry the traffic past the link).

The test's client runs inside the planner's namespace (a driver script, :data:`DRIVER`), as a
user's node on the planner's computer would. Skipped where ``ip netns`` is not allowed. The
namespaces are deleted after, on failure too.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import ros_harness as harness

pytestmark = pytest.mark.ros

PLANNER_IP, SIMULATOR_IP = "10.233.7.1", "10.233.7.2"
#: Replays of the seed plan (tf ~ 150 s) last ~7.5 s: long enough to cut the link mid-replay.
TIME_SCALE = 20.0
REPO = Path(__file__).resolve().parent.parent

#: The client, run in the planner's namespace: one command per call, one JSON line out.
DRIVER = r'''
import json, subprocess, sys, time
import ros_harness as h
from collocation_planner.ros.conversions import stamp_to_seconds
from collocation_planner.problem.scenario import load_scenario
from collocation_planner_msgs.action import PlanPaths
from geometry_msgs.msg import PoseStamped
from std_msgs.msg import String
command, link = sys.argv[1], sys.argv[2]
t = h.TestNode("two_hosts_test")
t.collect(String, "/vehicle_simulator/report", latched=True)
for name in ("rover1", "rover2"):
    t.collect(PoseStamped, f"/{name}/pose")
out = {}
try:
    if command == "stale":  # no simulator: wait for the planner's action server only
        h.wait_until(lambda: t.node.get_service_names_and_types() and any(
            n == "/collocation_planner/plan" for n, _ in t.node.get_service_names_and_types()),
            60.0)
        ok, answer = t.call_trigger("/collocation_planner/plan", 30.0)
        print("RESULT " + json.dumps({"status": answer.get("status")}), flush=True)
        t.close()
        sys.exit(0)
    h.wait_until_connected(t, ["rover1", "rover2"], 60.0)
    scenario = load_scenario(h.config_file("seed_scenario.yaml"))
    # From the starts: a fleet already inside the goal gets a plan of a few milliseconds.
    h.reset_simulator(t, list(scenario.vehicle_names), scenario.starts)
    def goal():
        # The graph can show a restarted simulator here before the planner's own reader has
        # matched it across the link: a stale-pose answer is asked again, for at most 30 s.
        deadline = time.monotonic() + 30.0
        while True:
            call = t.send_goal(PlanPaths, "/collocation_planner/plan_paths", PlanPaths.Goal(),
                               30.0)
            _, result = call.result(90.0)
            if (result.error_code != PlanPaths.Result.STALE_POSE
                    or time.monotonic() > deadline):
                return result
            time.sleep(1.0)
    def report(stamp):
        return h.wait_for_report(t, ["rover1", "rover2"], stamp, 60.0)
    result = goal()
    out["code"], out["error"] = int(result.error_code), result.error_msg
    stamp = stamp_to_seconds(result.paths[0].header.stamp) if result.paths else None
    if command == "outage" and stamp is not None:
        time.sleep(1.0)  # mid-replay
        subprocess.run(["ip", "link", "set", link, "down"], check=True)
        time.sleep(4.0)
        ok, answer = t.call_trigger("/collocation_planner/plan", 30.0)
        out["during"] = answer.get("status")
        subprocess.run(["ip", "link", "set", link, "up"], check=True)
    if stamp is not None:
        out["inside_goal"] = report(stamp)["all_inside_goal"]
    if command == "outage":
        h.wait_until_connected(t, ["rover1", "rover2"], 60.0)
        h.reset_simulator(t, list(scenario.vehicle_names), scenario.starts)
        out["after"] = int(goal().error_code)
finally:
    t.close()
print("RESULT " + json.dumps(out), flush=True)
'''


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], check=check, capture_output=True, text=True)


class Hosts:
    """The two namespaces, the link, and a planner and a simulator in them."""

    def __init__(self, tmp: Path) -> None:
        tag = os.getpid() % 100000
        self.planner_ns, self.simulator_ns = f"cp_planner_{tag}", f"cp_simulator_{tag}"
        self.planner_link, self.simulator_link = f"cpp{tag}", f"cps{tag}"
        self.tmp = tmp
        self.domain = harness.domain_id(salt=71)
        self.params_file = harness.config_file("seed_scenario.yaml")
        self.planner: harness.NodeProcess | None = None
        self.simulator: harness.NodeProcess | None = None
        _ip("netns", "add", self.planner_ns)
        try:
            _ip("netns", "add", self.simulator_ns)
            _ip("link", "add", self.planner_link, "type", "veth", "peer", "name",
                self.simulator_link)
            for ns, link, address in ((self.planner_ns, self.planner_link, PLANNER_IP),
                                      (self.simulator_ns, self.simulator_link, SIMULATOR_IP)):
                _ip("link", "set", link, "netns", ns)
                _ip("-n", ns, "addr", "add", f"{address}/30", "dev", link)
                _ip("-n", ns, "link", "set", link, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
        except BaseException:
            self.close()
            raise

    def env(self, peer: str) -> dict[str, str]:
        env = harness.ros_environment(self.domain)
        env["ROS_STATIC_PEERS"] = peer
        env["FASTDDS_BUILTIN_TRANSPORTS"] = "UDPv4"
        env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "tools"), env["PYTHONPATH"]])
        return env

    def start_planner(self) -> None:
        self.planner = harness.NodeProcess(
            "planner_node", self.params_file, self.domain, self.tmp,
            log_name=f"planner_{time.monotonic_ns()}", env=self.env(SIMULATOR_IP),
            prefix=["ip", "netns", "exec", self.planner_ns])

    def start_simulator(self) -> None:
        self.simulator = harness.NodeProcess(
            "simulator_node", self.params_file, self.domain, self.tmp,
            {"time_scale": TIME_SCALE}, log_name=f"simulator_{time.monotonic_ns()}",
            env=self.env(PLANNER_IP), prefix=["ip", "netns", "exec", self.simulator_ns])

    def drive(self, command: str) -> dict[str, Any]:
        """Run :data:`DRIVER` with ``command`` in the planner's namespace; its result."""
        run = subprocess.run(
            ["ip", "netns", "exec", self.planner_ns, sys.executable, "-c", DRIVER, command,
             self.planner_link], env=self.env(SIMULATOR_IP), capture_output=True, text=True,
            timeout=240)
        lines = [line for line in run.stdout.splitlines() if line.startswith("RESULT ")]
        assert lines, f"driver failed:\n{run.stdout}\n{run.stderr[-3000:]}"
        return json.loads(lines[-1][len("RESULT "):])

    def alive(self) -> None:
        for process in (self.planner, self.simulator):
            assert process is not None and process.alive(), process and process.log()

    def close(self) -> None:
        for process in (self.planner, self.simulator):
            if process is not None:
                process.stop()
        _ip("netns", "del", self.planner_ns, check=False)
        _ip("netns", "del", self.simulator_ns, check=False)


def _netns_allowed() -> str:
    """'' if this process may make network namespaces, else why not."""
    probe = f"cp_probe_{os.getpid()}"
    try:
        made = _ip("netns", "add", probe, check=False)
    except FileNotFoundError:
        return "no `ip` command"
    if made.returncode != 0:
        return f"`ip netns add` is not allowed here: {made.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return ""


@pytest.fixture(scope="module")
def hosts(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Hosts]:
    reason = _netns_allowed()
    if reason:
        pytest.skip(f"two hosts need network namespaces: {reason}")
    group = Hosts(tmp_path_factory.mktemp("two_hosts"))
    try:
        group.start_simulator()
        group.start_planner()
        yield group
    finally:
        group.close()


def test_a_goal_crosses_the_link_and_the_report_comes_back(hosts: Hosts) -> None:
    answer = hosts.drive("plan")
    assert answer["code"] == 0, answer
    assert answer["inside_goal"], answer
    hosts.alive()


def test_a_link_down_4_s_mid_replay_gives_stale_poses_then_the_next_plan(hosts: Hosts) -> None:
    answer = hosts.drive("outage")
    assert answer["code"] == 0, answer
    assert answer["during"] == "stale_pose", answer  # the planner heard no pose for 4 s
    assert answer["inside_goal"], answer  # the simulator kept its stream: the replay ended
    assert answer["after"] == 0, answer
    hosts.alive()


def test_a_restarted_planner_serves_and_the_simulator_keeps_its_stream(hosts: Hosts) -> None:
    assert hosts.planner is not None
    hosts.planner.interrupt()
    hosts.start_planner()
    answer = hosts.drive("plan")
    assert answer["code"] == 0, answer
    hosts.alive()


def test_a_restarted_simulator_is_planned_for_again(hosts: Hosts) -> None:
    assert hosts.simulator is not None
    hosts.simulator.interrupt()
    time.sleep(2.5)  # longer than pose_timeout (2 s): the poses the planner has are stale
    assert hosts.drive("stale")["status"] == "stale_pose"
    hosts.start_simulator()
    answer = hosts.drive("plan")
    assert answer["code"] == 0 and answer["inside_goal"], answer
    hosts.alive()
