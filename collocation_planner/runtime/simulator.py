"""The simulator node's logic as plain Python: the world under one lock, the clock that
advances it, the steering streams it replays or refuses, and the reports due when replays end.

The node (:mod:`collocation_planner.ros.simulator.node`) converts messages into the calls
below and publishes what they return; every rule lives here. Locking: :meth:`Simulator.locked`
wraps a callback so that it holds the world's lock; :meth:`Simulator.drive` takes it itself,
twice and briefly, so that integrating a stream (the expensive part) runs outside it and the
pose clock never waits for it.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from collocation_planner.runtime.report_worker import ReportWorker
from collocation_planner.runtime.world import Replay, ReplayError, SteeringCommand, World

__all__ = ["DROPPED_BY_INTEGRATION", "DROPPED_BY_RESET", "FRESH_STREAM_AGE", "Driven",
           "ReportsDue", "Simulator"]

#: A latched steering stream older than this [s] is history, not a command.
FRESH_STREAM_AGE = 5.0
#: Why :meth:`Simulator.drive` dropped a stream (:attr:`Driven.dropped`): its replay could not
#: be integrated (the vehicle keeps its old one), or a reset came while it was integrated.
DROPPED_BY_INTEGRATION = "integration"
DROPPED_BY_RESET = "reset"
#: Refused streams kept for diagnostics.
REFUSED_KEPT = 32

#: Reports to publish, each (vehicle names, with their simulated paths?).
ReportsDue = list[tuple[list[str], bool]]


@dataclass(frozen=True)
class Driven:
    """What became of a steering stream (:meth:`Simulator.drive`).

    Attributes:
        replay: the replay now running, or None if the stream was dropped.
        replacing: it replaced a replay that was still running.
        dropped: why it was dropped ('' if it runs): :data:`DROPPED_BY_INTEGRATION` or
            :data:`DROPPED_BY_RESET`.
        error: the integration's error, for :data:`DROPPED_BY_INTEGRATION`.
    """

    replay: Replay | None
    replacing: bool = False
    dropped: str = ""
    error: Exception | None = None


class Simulator:
    """The world of the simulator node and what its callbacks do to it.

    Args:
        world: the simulated world.
        publish: publishes a batch of due reports from a snapshot of the world (called on the
            reports thread, without the lock).
        on_report_error: gets the traceback text of a batch of reports that failed.
        now: the monotonic clock [s].
    """

    def __init__(self, world: World, publish: Callable[[World, ReportsDue], None],
                 on_report_error: Callable[[str], None],
                 now: Callable[[], float]) -> None:
        self.world = world
        self._publish = publish
        self._now = now
        self._lock = threading.Lock()
        self._last_wall = now()
        #: (time [s, monotonic], topic, why) of the steering streams not replayed.
        self.refused: deque[tuple[float, str, str]] = deque(maxlen=REFUSED_KEPT)
        self._reports: ReportWorker[tuple[list[str], bool]] = ReportWorker(
            self._publish_due, on_report_error)
        self._reports.start()

    def close(self) -> None:
        """Publish the reports still due, then stop their thread."""
        self._reports.close()

    def locked(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        """``callback`` holding the world's lock."""
        def locked(*args: Any) -> Any:
            with self._lock:
                return callback(*args)
        return locked

    # -- steering streams ----------------------------------------------------------------------

    def refuse(self, topic: str, why: str) -> None:
        """Keep for diagnostics that the stream on ``topic`` was not replayed, and why."""
        self.refused.append((self._now(), topic, why))

    def latched_is_fresh(self, topic: str, age: float) -> bool:
        """Whether a latched stream ``age`` [s] old is a command (refused as history if not)."""
        if 0.0 <= age <= FRESH_STREAM_AGE:
            return True
        self.refuse(topic, f"a latched stream {age:.1f} s old (history, not a command: older "
                           f"than {FRESH_STREAM_AGE:g} s); plan again to drive")
        return False

    def drive(self, name: str, command: SteeringCommand) -> Driven:
        """Replay ``command`` on vehicle ``name`` from now, replacing its running replay.
        Takes the lock itself: the stream is integrated without it."""
        with self._lock:
            start = self.world.prepare(name, command, self._now())
        try:
            replay = start.replay()
        except Exception as error:  # the world goes on; this vehicle keeps its replay
            return Driven(None, dropped=DROPPED_BY_INTEGRATION, error=error)
        with self._lock:
            replacing = self.world.tracks[name].replay is not None
            if not self.world.install(name, replay):
                return Driven(None, dropped=DROPPED_BY_RESET)
        return Driven(replay, replacing)

    def replaying(self) -> list[str]:
        """The vehicles whose replay is running."""
        return [name for name, track in self.world.tracks.items() if track.replay]

    # -- the clock and the reports (callers hold the lock) -------------------------------------

    def tick(self, time_scale: float) -> ReplayError | None:
        """Advance the world by the wall time since the last tick times ``time_scale`` and
        have the reports of the replays that ended published; the error of replays dropped
        on the way, if any."""
        wall = self._now()
        failed = None
        try:
            ended = self.world.advance((wall - self._last_wall) * time_scale)
        except ReplayError as error:
            failed, ended = error, error.ended
        self._last_wall = wall
        if ended:
            self._reports.put((list(ended), True))
        return failed

    def add_plan(self, name: str, stamp_key: int, *path: Any) -> bool:
        """Keep vehicle ``name``'s plan (:meth:`World.add_plan`); if it is that of a replay
        that already ended, its report is published again, now against the plan (True)."""
        late = self.world.add_plan(name, stamp_key, *path)
        if late:
            self._reports.put(([name], False))
        return late

    def _publish_due(self, due: ReportsDue) -> None:
        """On the reports thread: a snapshot taken under the lock, published without it
        (over a long, dense replay a report takes a good part of a second)."""
        with self._lock:
            world = self.world.snapshot()
        self._publish(world, due)
