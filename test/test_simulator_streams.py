"""The simulator's poses keep their rate whatever the steering streams: a real
``simulator_node`` process, a test node that publishes valid but heavy streams and measures
the gaps between the poses it hears (the planner refuses to plan from a pose older than its
``pose_timeout``, 2 s by default)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator

import pytest
import ros_harness as harness
import yaml
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from collocation_planner.ros.conversions import seconds_to_duration, stamp_to_seconds
from collocation_planner.ros.qos import POSES

pytestmark = pytest.mark.ros

VEHICLES = [f"v{k}" for k in range(1, 6)]
#: Longest silence of a vehicle's pose the test accepts [s]: half the planner's pose_timeout.
MAX_POSE_GAP = 1.0
REPORT = "/vehicle_simulator/report"


class PoseClock:
    """When the simulator published each vehicle's poses: their stamps [s since the epoch].

    The stamps, not this process's arrival times: a planner judges a pose by its stamp, and
    this test process, busy publishing the storm, may itself be late to take the poses. The
    reader keeps every pose of a minute until it takes them."""

    def __init__(self, test: harness.TestNode) -> None:
        self._lock = threading.Lock()
        self.stamps: dict[str, list[float]] = {name: [] for name in VEHICLES}
        every_pose = QoSProfile(depth=1000, history=POSES.history,
                                reliability=POSES.reliability, durability=POSES.durability)
        self._kept = [test.node.create_subscription(
            PoseStamped, f"/{name}/pose", lambda msg, name=name: self._heard(name, msg),
            every_pose) for name in VEHICLES]

    def _heard(self, name: str, msg: PoseStamped) -> None:
        with self._lock:
            self.stamps[name].append(stamp_to_seconds(msg.header.stamp))

    def worst_gap(self, since: float, until: float) -> tuple[float, str]:
        """The longest time without a pose within [since, until] [s since the epoch], and
        whose."""
        with self._lock:
            gaps = []
            for name, times in self.stamps.items():
                inside = [since] + sorted(t for t in times if since <= t <= until) + [until]
                gaps.append((max(b - a for a, b in zip(inside, inside[1:])), name))
        return max(gaps)


def _stream(points: int, spacing: float, steering: float, stamp: object) -> JointTrajectory:
    msg = JointTrajectory(joint_names=["steering"])
    msg.header.frame_id = "map"
    msg.header.stamp = stamp
    msg.points = [JointTrajectoryPoint(positions=[steering * (k % 2)],
                                       time_from_start=seconds_to_duration(k * spacing))
                  for k in range(points)]
    return msg


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple]:
    tmp = tmp_path_factory.mktemp("streams")
    params = tmp / "five.yaml"
    params.write_text(yaml.safe_dump({"/**": {"ros__parameters": {
        "vehicles": VEHICLES,
        "start": {"x": [0.0] * 5, "y": [10.0 * k for k in range(5)], "yaw": [0.0] * 5},
        "goal": {"x": 200.0, "y": 20.0, "radius": 30.0},
        "rate": 10.0, "time_scale": 5.0}}}))
    domain = harness.domain_id(salt=141)
    harness.pin_discovery(domain)
    simulator = harness.NodeProcess("simulator_node", params, domain, tmp)
    test = None
    try:
        test = harness.TestNode("streams_test")
        clock = PoseClock(test)
        test.collect(String, REPORT, latched=True)
        publishers = {name: test.publisher(JointTrajectory, f"/{name}/steering")
                      for name in VEHICLES}
        harness.wait_until(lambda: all(clock.stamps.values()) and all(
            p.get_subscription_count() for p in publishers.values()), 60.0,
            what="the simulator's poses and steering readers")
        yield test, clock, publishers, simulator
    finally:
        if test is not None:
            test.close()
        code = simulator.interrupt()
        assert code == 0, simulator.log()


def _final_stream_followed(test: harness.TestNode, stamp: float) -> bool:
    for message in reversed(test.received(REPORT)):
        entries = json.loads(message.data)["vehicles"]
        if all(abs(entries.get(name, {}).get("command_stamp", 0.0) - stamp) < 1e-6
               for name in VEHICLES):
            return True
    return False


def test_a_dense_stream_per_vehicle_does_not_silence_the_poses(world: tuple) -> None:
    # 4100 points 1.001 ms apart for each of five vehicles once: silenced /v1/pose for
    # 2.5-4.9 s when the pose timer integrated them.
    test, clock, publishers, simulator = world
    began = time.time()
    stamp = test.node.get_clock().now().to_msg()
    for publisher in publishers.values():
        publisher.publish(_stream(4100, 1.001e-3, 0.2, stamp))
    harness.wait_until(lambda: _final_stream_followed(test, stamp_to_seconds(stamp)), 60.0,
                       spin=lambda dt: time.sleep(0.2), what="the dense streams replayed")
    time.sleep(1.0)
    ended = time.time()
    time.sleep(0.5)  # the poses published until then reach the reader
    gap, name = clock.worst_gap(began, ended)
    assert gap <= MAX_POSE_GAP, f"/{name}/pose silent for {gap:.2f} s\n{simulator.log()[-3000:]}"
    assert simulator.alive()


def test_a_storm_of_streams_keeps_the_pose_rate_and_the_newest_stream_wins(
        world: tuple) -> None:
    # Every 30 ms a 2000-point stream for each of five vehicles, for 4 s: left the poses at
    # 0.4 Hz while the streams queued behind each other.
    test, clock, publishers, simulator = world
    began = time.time()
    storm = _stream(2000, 0.01, 0.1, test.node.get_clock().now().to_msg())
    while time.time() - began < 4.0:
        storm.header.stamp = test.node.get_clock().now().to_msg()
        for publisher in publishers.values():
            publisher.publish(storm)
        time.sleep(0.03)
    # The last stream, short: it replaces whatever runs and is the one the report describes.
    stamp = test.node.get_clock().now().to_msg()
    for publisher in publishers.values():
        publisher.publish(_stream(100, 0.01, 0.0, stamp))
    harness.wait_until(lambda: _final_stream_followed(test, stamp_to_seconds(stamp)), 20.0,
                       spin=lambda dt: time.sleep(0.2), what="the newest stream replayed")
    ended = time.time()
    time.sleep(0.5)  # the poses published until then reach the reader
    gap, name = clock.worst_gap(began, ended)
    assert gap <= MAX_POSE_GAP, f"/{name}/pose silent for {gap:.2f} s\n{simulator.log()[-3000:]}"
    assert simulator.alive()
