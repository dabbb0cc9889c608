"""What the simulator node publishes: each vehicle's ``<vehicle>/pose`` and
``<vehicle>/simulated_path``, ``obstacles`` (latched markers, where the obstacles stand at
mission time 0), ``obstacle_states`` (where they are now, with their velocities),
``~/moving_obstacles`` (markers of those that move) and the replay report on ``~/report``
(String JSON) and ``~/replay_report`` (``collocation_planner_msgs/SimulatorReport``).

Every method reads a :class:`~collocation_planner.runtime.world.World` (the live one under the
node's lock, or a snapshot) and publishes; none of them changes it.
"""

from __future__ import annotations

import json
from typing import Any

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from collocation_planner.runtime.world import World
from collocation_planner_msgs.msg import ObstacleArray, SimulatorReport

from ..conversions import (
    obstacle_array,
    obstacle_markers,
    pose_to_msg,
    samples_to_path,
    stamp_from_nanoseconds,
)
from ..qos import LATCHED
from .report_messages import report_message

__all__ = ["SimulatorOutputs"]


class SimulatorOutputs:
    """The publishers of ``node`` (a SimulatorNode) for the vehicles ``names``."""

    def __init__(self, node: Any, names: list[str]) -> None:
        self._node = node
        self._poses = {name: node.create_publisher(PoseStamped, f"{name}/pose", 10)
                       for name in names}
        self._paths = {name: node.create_publisher(Path, f"{name}/simulated_path", LATCHED)
                       for name in names}
        self._obstacles = node.create_publisher(MarkerArray, "obstacles", LATCHED)
        # For planners, at every tick while any obstacle moves; RViz gets the same as markers.
        self._states = node.create_publisher(ObstacleArray, "obstacle_states", LATCHED)
        self._moving = node.create_publisher(MarkerArray, "~/moving_obstacles", LATCHED)
        self._report = node.create_publisher(String, "~/report", LATCHED)
        self._typed_report = node.create_publisher(SimulatorReport, "~/replay_report", LATCHED)

    def poses(self, world: World, stamp: Any) -> None:
        """Every vehicle's measured pose now; the obstacle states too while any moves."""
        frame = world.scenario.frame_id
        for name, publisher in self._poses.items():
            publisher.publish(pose_to_msg(world.measured_pose(name), frame, stamp))
        if any(circle.moving for circle in world.obstacles.values()):
            self.states(world, stamp)

    def obstacles(self, world: World, stamp: Any) -> None:
        """The obstacle world as markers (where they stand at mission time 0) and as typed
        obstacle states (where they are now)."""
        self._obstacles.publish(obstacle_markers(world.obstacles, world.scenario.frame_id,
                                                 stamp))
        self.states(world, stamp)

    def states(self, world: World, stamp: Any) -> None:
        """Where the obstacles are now, typed, and the moving ones as markers."""
        frame = world.scenario.frame_id
        now = world.obstacles_at(world.time)
        self._states.publish(obstacle_array(now, frame, stamp))
        moving = {("moving", i): circle for i, ((_, _), circle)
                  in enumerate(sorted(now.items())) if circle.moving}
        self._moving.publish(obstacle_markers(moving, frame, stamp))

    def replays_ended(self, world: World, due: list[tuple[list[str], bool]],
                      stamp: Any) -> None:
        """For each ``(names, with_paths)`` in ``due``: the simulated paths of those finished
        replays (``with_paths``), then one report of every vehicle's last finished replay,
        logging the vehicles named."""
        frame = world.scenario.frame_id
        for names, with_paths in due:
            for name in names if with_paths else ():
                replay = world.tracks[name].finished
                if replay is None:  # a reset came before this report's turn
                    continue
                t, x, y, yaw = replay.arrays()
                self._paths[name].publish(samples_to_path(
                    t, x, y, yaw, frame, stamp_from_nanoseconds(replay.command.stamp_ns)))
        report = world.report()
        self._report.publish(String(data=json.dumps(report)))
        self._typed_report.publish(report_message(report, stamp))
        # A vehicle reset since its replay ended has nothing to report any more.
        named = dict.fromkeys(name for names, _ in due for name in names)
        for name in (n for n in named if n in report["vehicles"]):
            entry = report["vehicles"][name]
            self._node.get_logger().info(
                f"{name}: replay ended at {entry['final_pose']}, inside goal "
                f"{entry['inside_goal']}, clearance {entry['min_obstacle_clearance']}, "
                f"separation {entry['min_separation']}, deviation "
                f"{entry['max_plan_deviation']}"
            )
