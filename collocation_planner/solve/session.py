"""The plan in progress and the one Ipopt solve every stage of it is made of.

A :class:`Session` holds what the iteration hook reads and writes while a plan runs (clock,
limits, cancel, counters, the candidate being solved); :func:`solve_once` is one Ipopt solve of
one candidate, the building block of screening, the fine solves and verification.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.simulation.replay import PlanChecks
from collocation_planner.simulation.result import Progress
from collocation_planner.transcriptions.base import CollocationTranscription
from collocation_planner.transcriptions.layout import WorldParameters
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = [
    "CONVERGED", "FEASIBLE_POINT_KEPT", "Headway", "Session", "Solution", "solve_once",
    "vehicle_plans",
]

_LOG = logging.getLogger(__name__)

#: The status of a solve stopped after it passed a feasible point and wandered off, answered
#: with its cheapest feasible iterate (:attr:`Session.after_feasible`): not Ipopt's own word,
#: since Ipopt judged no optimality there; the verification replay judges the plan.
FEASIBLE_POINT_KEPT = "Feasible_Point_Kept"

#: Statuses that mean a usable solution: Ipopt's two for an optimum, and a kept feasible point.
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level", FEASIBLE_POINT_KEPT)


@dataclass
class Headway:
    """A solve's way toward feasibility: the largest violation at its last halving.

    Attributes:
        level: the violation [m, rad, m^2] when it last fell below half the level before
            (at the solve's first iterate: that iterate's).
        at: the iteration it did so.
    """

    level: float = math.inf
    at: int = 0

    def update(self, iteration: int, violation: float) -> None:
        """Take iterate ``iteration`` of the solve (0: a new solve) with its ``violation``."""
        if iteration == 0 or violation < 0.5 * self.level:
            self.level, self.at = violation, iteration

    def stalled(self, iteration: int, window: int, near_feasible: float) -> bool:
        """Whether the violation has not halved for ``window`` iterations up to ``iteration``
        while its level stays above ``near_feasible`` [m, rad, m^2]."""
        return iteration - self.at >= window and self.level > near_feasible


@dataclass
class Session:
    """State of the plan in progress, read by the iteration hook.

    Attributes:
        started: the plan's ``perf_counter()`` start [s].
        deadline: ``perf_counter()`` time after which the hook stops the solve [s].
        max_iterations: Ipopt iterations allowed per solve.
        cancel: set by another thread to stop the plan.
        progress: called with every :class:`Progress`.
        candidate: label of the candidate being solved.
        stage: the stage running (one of :data:`.result.STAGES`).
        stop_reason: "timeout" or "cancelled" once the hook has stopped a solve for good.
        iterations: Ipopt iterations of the plan so far.
        build_time: time spent building NLPs during the plan [s].
        solve_cap: iteration cap of the current screening or warm solve (None: only
            ``max_iterations``); ``capped`` says whether the hook stopped a solve there.
            It, ``stall_window``, ``after_feasible`` and ``warm`` are set for a block of
            solves by :meth:`stop_rules`.
        stall_window: a solve whose violation has not halved in this many iterations while
            far from feasible is stopped as at the cap (None: never; see ``headway``).
        headway: the current solve's way toward feasibility (:class:`Headway`).
        after_feasible: a solve infeasible again this many iterations after its first
            feasible iterate (within the tuning's ``feasible``, at ``feasible_at``) is
            stopped and ends at its cheapest feasible iterate (None: never).
        tuning: the plan's :class:`~.tuning.Tuning`, which every stage reads its caps,
            margins and thresholds from.
        screens: the coarse screens this plan has made, by their inputs (the coarse NLP,
            the tie-break weight, which guesses): their converged (cost, label, solution)
            and the guesses they stopped; a plan that starts again (other watched pairs)
            reuses them instead of solving the same NLPs from the same points again.
    """

    started: float
    deadline: float
    max_iterations: int
    cancel: threading.Event | None
    progress: Callable[[Progress], None] | None
    candidate: str = ""
    stage: str = ""
    stop_reason: str = ""
    iterations: int = 0
    build_time: float = 0.0
    solve_cap: int | None = None
    capped: bool = False
    stall_window: int | None = None
    headway: Headway = field(default_factory=Headway)
    after_feasible: int | None = None
    feasible_at: int | None = None
    warm: bool = False
    tuning: Tuning = DEFAULT_TUNING
    screens: dict[tuple, tuple[list, list]] = field(default_factory=dict)

    def report(self, iteration: int, objective: float, infeasibility: float) -> None:
        """Hand one :class:`Progress` to the callback; a failing callback is logged, since a
        broken progress sink must not break the plan."""
        if self.progress is None:
            return
        update = Progress(
            self.candidate, iteration, objective, infeasibility,
            time.perf_counter() - self.started, self.stage,
        )
        try:
            self.progress(update)
        except Exception:
            _LOG.exception("progress callback failed")

    @contextlib.contextmanager
    def stop_rules(
        self, *, solve_cap: int | None = None, stall_window: int | None = None,
        after_feasible: int | None = None, warm: bool = False,
    ) -> Iterator[None]:
        """The rules that stop the solves made inside the block (``solve_cap``,
        ``stall_window``, ``after_feasible``) and whether they are ``warm``; all cleared on
        leaving, with ``capped``, which the caller reads inside the block."""
        self.solve_cap, self.stall_window = solve_cap, stall_window
        self.after_feasible, self.warm, self.capped = after_feasible, warm, False
        try:
            yield
        finally:
            self.solve_cap = self.stall_window = self.after_feasible = None
            self.warm = self.capped = False

    def begin(self, stage: str, candidate: str | None = None) -> None:
        """Enter ``stage`` (for ``candidate``, if given) and report its start."""
        self.stage = stage
        if candidate is not None:
            self.candidate = candidate
        self.report(0, math.nan, math.nan)


@dataclass
class Solution:
    """One solved candidate.

    Attributes:
        status: Ipopt's return status, "timeout", "cancelled" or "verification_failed".
        decision: the decision vector z.
        objective: the cost at z.
        vehicles: node trajectories of z.
        checks: simulation checks of z (None until verified, or without a finite z).
        world: the NLP parameters the solve used; ``parameters`` is its packed vector.
        label: the candidate ("route", "straight", "warm", "... (coarse)").
        multipliers: (lam_x, lam_g) of the solution.
        verified: the simulation (or, without verification, the active set) agrees.
        note: why verification failed, for the result's message.
        margins: verification margins the solve used: obstacle extra, separation extra,
            goal shrink [m].
        unwatched: (vehicle, vehicle, distance [m]) of a pair the plan brought closer than
            the separation where its NLP has no row (:func:`.verification.unwatched_pair_gap`),
            else None.
    """

    status: str
    decision: np.ndarray
    objective: float
    vehicles: tuple[VehiclePlan, ...]
    checks: PlanChecks | None
    world: WorldParameters
    parameters: np.ndarray
    label: str
    multipliers: tuple[np.ndarray, np.ndarray] | None = None
    verified: bool = False
    note: str = ""
    margins: tuple[float, float, float] = (0.0, 0.0, 0.0)
    unwatched: tuple[int, int, float] | None = None


def vehicle_plans(
    scenario: Scenario, transcription: CollocationTranscription, z: np.ndarray
) -> tuple[VehiclePlan, ...]:
    """The node trajectories of decision vector ``z``, named after the scenario's vehicles
    (the method's own interpolant: ``transcription.vehicle_plans``)."""
    return transcription.vehicle_plans(scenario, z)


def solve_once(
    session: Session,
    scenario: Scenario,
    transcription: CollocationTranscription,
    label: str,
    z0: np.ndarray,
    world: WorldParameters,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
    stage: str = "fine_solve",
) -> Solution:
    """One Ipopt solve of candidate ``label`` from ``z0`` (clipped to the bounds) in
    ``world``, reported as ``stage``; its iterations count towards the session's. A
    ``coarse_screening`` solve is a screen (the tuning's ``screen_options``)."""
    session.candidate, session.stage = label, stage
    p = transcription.pack(world)
    lbx, ubx = transcription.bounds(scenario.per_vehicle("max_steering"))
    result, stats = transcription.solve(np.clip(z0, lbx, ubx), p, lbx, ubx, multipliers,
                                        warm=session.warm, screen=stage == "coarse_screening")
    session.iterations += int(stats.get("iter_count", 0))
    status = session.stop_reason or str(stats.get("return_status", "unknown"))
    if status == "User_Requested_Stop":  # the hook's iteration limit, not a cancel
        status = "Maximum_Iterations_Exceeded"
    z = np.asarray(result["x"]).ravel()
    objective = float(result["f"])
    multipliers = (np.asarray(result["lam_x"]).ravel(), np.asarray(result["lam_g"]).ravel())
    feasible = transcription.feasible_iterate if session.after_feasible is not None else None
    if status not in CONVERGED and not session.stop_reason and feasible is not None:
        # It passed a feasible point and wandered off: that point is the solve's answer
        # (the verification's simulation judges it like any other).
        objective, z, *kept = feasible
        multipliers = (kept[0], kept[1])
        status = FEASIBLE_POINT_KEPT
    return Solution(
        status=status,
        decision=z,
        objective=objective,
        vehicles=vehicle_plans(scenario, transcription, z),
        checks=None,
        world=world,
        parameters=p,
        label=label,
        multipliers=multipliers,
    )
