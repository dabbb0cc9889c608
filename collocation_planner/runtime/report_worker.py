"""Work done off the caller's thread, in batches: the simulator's reports.

A replay that ends asks for its report from the pose timer; building and publishing it (a long,
dense replay's simulated path) takes a good part of a second, which the timer must not wait
for. :class:`ReportWorker` runs it on a thread of its own, and runs every request queued while
it was busy as one batch, so a burst of ended replays makes one report, not one per replay.
"""

from __future__ import annotations

import queue
import threading
import traceback
from collections.abc import Callable
from typing import Generic, TypeVar

__all__ = ["ReportWorker"]

Job = TypeVar("Job")


class ReportWorker(Generic[Job]):
    """A thread calling ``handle(batch)`` for each batch of jobs put since its last call.

    Args:
        handle: does one batch (in the order the jobs were put).
        on_error: gets the traceback text of a batch that raised; the worker goes on.
        name: the thread's name.
    """

    def __init__(self, handle: Callable[[list[Job]], None], on_error: Callable[[str], None],
                 name: str = "reports") -> None:
        self._handle = handle
        self._on_error = on_error
        #: Jobs not yet handled; None asks the thread to stop after the jobs before it.
        self._due: queue.Queue[Job | None] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        """Start the thread."""
        self._thread.start()

    def put(self, job: Job) -> None:
        """Have ``job`` handled soon; never blocks."""
        self._due.put(job)

    def close(self, timeout: float = 5.0) -> None:
        """Handle the jobs still due, then stop the thread (waiting at most ``timeout`` [s])."""
        self._due.put(None)
        if self._thread.is_alive():
            self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            due = [self._due.get()]
            while not self._due.empty():
                due.append(self._due.get())
            jobs = [job for job in due if job is not None]
            if jobs:
                try:
                    self._handle(jobs)
                except Exception:  # a batch that fails must not end the worker
                    self._on_error(traceback.format_exc())
            if len(jobs) < len(due):
                return
