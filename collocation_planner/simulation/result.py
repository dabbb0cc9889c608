"""What a plan reports: :class:`PlanResult` at the end, :class:`Progress` on the way, and
:func:`json_safe`, the one conversion of them (and of every other report) to strict JSON."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from collocation_planner.problem.scenario import Scenario
    from collocation_planner.simulation.replay import PlanChecks
    from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = ["STAGES", "PlanResult", "Progress", "json_safe"]

#: The stages of a plan, in the order a cold plan runs them (:attr:`Progress.stage`):
#: building the initial guesses, solving them on the coarse mesh, the full-mesh solves, and
#: the simulation checks with the re-solves they call for.
STAGES = ("route_search", "coarse_screening", "fine_solve", "verification")


def json_safe(value: Any) -> Any:
    """``value`` with NaN and inf turned into None, recursively through dicts, lists and
    tuples (tuples become lists); NumPy scalars and arrays become Python values, so that
    ``json.dumps(..., allow_nan=False)`` accepts the result."""
    if isinstance(value, Mapping):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


@dataclass(frozen=True)
class Progress:
    """One Ipopt iteration, or the start of a stage, as reported to a progress callback.

    A stage start (route search, a simulation check) has iteration 0 and NaN objective and
    infeasibility (:attr:`is_iteration` is False).

    Attributes:
        candidate: which initial guess is being solved ("route", "straight", "warm"; the
            coarse screening's are "route (coarse)", "straight (coarse)").
        iteration: Ipopt iteration number within this solve.
        objective: current cost.
        infeasibility: largest constraint violation (defects in m or rad, clearances in m^2).
        elapsed_s: wall time since the plan started [s].
        stage: one of :data:`STAGES`.
    """

    candidate: str
    iteration: int
    objective: float
    infeasibility: float
    elapsed_s: float
    stage: str

    @property
    def is_iteration(self) -> bool:
        """True for an Ipopt iteration, False for the start of a stage."""
        return not (
            self.iteration == 0 and math.isnan(self.objective) and math.isnan(self.infeasibility)
        )


@dataclass(frozen=True)
class PlanResult:
    """The outcome of one plan; serialises to the CLI's RESULT.json.

    Attributes:
        success: a plan was found and it passed the simulation checks.
        status: Ipopt's return status, or "timeout", "cancelled", "no_route", "error",
            "verification_failed".
        message: a sentence for humans: what happened, and why a failure failed.
        final_time: shared arrival time tf [s] (NaN when there is no trajectory).
        nodes: state points per vehicle: collocation nodes N (Hermite-Simpson) or K d + 1
            (Radau).
        method: ``"hermite_simpson"`` or ``"radau"``.
        segments: collocation segments (Hermite-Simpson: its N - 1 intervals).
        degree: state polynomial degree per segment (Hermite-Simpson: 3, the cubic).
        iterations: Ipopt iterations, all candidates and verification rounds together.
        build_time_s: time spent building NLPs for this plan (0 when reused) [s].
        solve_time_s: time spent in everything else: guesses, solves, simulations [s].
        vehicles: per-vehicle node trajectories (empty when the solve never started).
        checks: simulation checks of the returned trajectory.
        objective: final cost value.
        initial_guess: the candidate that produced the plan.
    """

    success: bool
    status: str
    message: str
    final_time: float
    nodes: int
    iterations: int
    build_time_s: float
    solve_time_s: float
    vehicles: tuple[VehiclePlan, ...] = ()
    checks: PlanChecks | None = None
    objective: float = math.nan
    initial_guess: str = ""
    method: str = "hermite_simpson"
    segments: int | None = None
    degree: int | None = None
    #: Decision vector and multipliers (lam_x, lam_g) of the solution, for warm starts with
    #: the same problem shape.
    decision: np.ndarray | None = field(default=None, repr=False, compare=False)
    multipliers: tuple[np.ndarray, np.ndarray] | None = field(
        default=None, repr=False, compare=False
    )
    #: Verification margins the plan needed (obstacle extra, separation extra, goal shrink
    #: [m]): a warm replan of a nearby world starts from them instead of measuring them again.
    margins: tuple[float, float, float] = field(
        default=(0.0, 0.0, 0.0), repr=False, compare=False
    )
    #: The obstacle each slot of each clearance point watched, (vehicles, points, slots), so
    #: that obstacle multipliers can follow their obstacle onto another mesh.
    obstacle_slots: np.ndarray | None = field(default=None, repr=False, compare=False)
    #: The share [start, end] of the solve that ``multipliers`` and ``obstacle_slots`` belong
    #: to that this result covers: (0, 1) for a plan as solved, later for one re-timed to
    #: start on the way (:func:`~.receding.remaining_plan`).
    window: tuple[float, float] = field(default=(0.0, 1.0), repr=False, compare=False)
    #: The separation rows the plan's NLP had (:attr:`~.layout.ProblemShape.watched_pairs`,
    #: () for every row): a warm replan is solved on the same NLP.
    watched_pairs: tuple[int, ...] = field(default=(), repr=False, compare=False)

    @classmethod
    def failure(
        cls, scenario: Scenario, status: str, message: str, started: float,
        iterations: int = 0, build_time_s: float = 0.0,
    ) -> PlanResult:
        """A plan that produced no trajectory; ``started`` is the plan's ``perf_counter()``
        start, so ``solve_time_s`` is the time since then minus the build time [s]."""
        return cls(
            success=False, status=status, message=message, final_time=math.nan,
            nodes=scenario.nodes, iterations=iterations, build_time_s=build_time_s,
            solve_time_s=time.perf_counter() - started - build_time_s,
        )

    @property
    def sizes(self) -> tuple[int, int]:
        """(segments, degree) of the transcription (Hermite-Simpson: N - 1 cubics)."""
        return (self.segments if self.segments is not None else self.nodes - 1,
                self.degree if self.degree is not None else 3)

    def to_dict(self) -> dict:
        """The RESULT.json document (issue #2); NaN and inf become None."""
        return json_safe(
            {
                "success": self.success,
                "status": self.status,
                "message": self.message,
                "final_time": self.final_time,
                "nodes": self.nodes,
                "method": self.method,
                "segments": self.sizes[0],
                "degree": self.sizes[1],
                "iterations": self.iterations,
                "build_time_s": self.build_time_s,
                "solve_time_s": self.solve_time_s,
                "initial_guess": self.initial_guess,
                "objective": self.objective,
                "vehicles": [
                    {
                        "name": v.name,
                        "t": v.t,
                        "x": v.x,
                        "y": v.y,
                        "yaw": v.yaw,
                        "steering": v.steering,
                    }
                    for v in self.vehicles
                ],
                "checks": self.checks.to_dict() if self.checks is not None else None,
            }
        )
