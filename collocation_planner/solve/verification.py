"""The simulation-verified solve: solve, replay the steering through the kinematics, and
tighten internal margins by the measured shortfall until the simulation agrees with the plan.

The simulated paths follow the collocation cubic only up to its error, so a plan whose cubic
just touches an obstacle, the separation or the goal circle can miss them in simulation; each
round adds the shortfall (plus a buffer) to the obstacle radii, the separation or the goal
shrink and solves again from the previous solution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from collocation_planner.problem.packing import goal_packing_error
from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.simulation.replay import (
    GOAL_TOLERANCE,
    PlanChecks,
    SimulatedPath,
    check_paths,
    goal_distance,
    simulate_plan,
)
from collocation_planner.solve.active_set import (
    assign,
    point_positions,
    shrunk_goal_radius,
    world_parameters,
)
from collocation_planner.solve.session import CONVERGED, Session, Solution, solve_once
from collocation_planner.transcriptions.base import CollocationTranscription
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = [
    "VerifiedChecks", "describe_checks", "leaves_no_room", "margin_response",
    "margin_shortfalls", "margin_step", "solve_verified", "unwatched_pair_gap",
]

# The clearance target (stricter than the 1e-3 m users check against, so that a plan that
# passes here passes there), the rounds, the buffer added to each shortfall and the least
# response a margin is scaled by are :class:`.tuning.Tuning`'s ``clearance_target``,
# ``verify_rounds``, ``margin_buffer`` and ``margin_response_floor``.


@dataclass(frozen=True)
class VerifiedChecks(PlanChecks):
    """PlanChecks plus what the verification loop needs: clearance to the inflated radius [m]
    and the largest final distance to the goal centre [m]."""

    min_obstacle_clearance_inflated: float = math.inf
    final_goal_distance: float = 0.0

    @classmethod
    def of(
        cls, scenario: Scenario, simulated: tuple[SimulatedPath, ...],
        plans: tuple[VehiclePlan, ...],
    ) -> VerifiedChecks:
        base = check_paths(scenario, simulated, plans)
        final = max(goal_distance(p.x[-1], p.y[-1], scenario.goal) for p in simulated)
        inflated = base.min_obstacle_clearance - scenario.obstacle_margin
        return cls(
            goal_reached=base.goal_reached,
            min_obstacle_clearance=base.min_obstacle_clearance,
            min_separation=base.min_separation,
            max_plan_deviation=base.max_plan_deviation,
            min_obstacle_clearance_inflated=inflated,
            final_goal_distance=final,
        )

    def public(self) -> PlanChecks:
        """The checks a :class:`~.result.PlanResult` reports."""
        return PlanChecks(
            self.goal_reached, self.min_obstacle_clearance, self.min_separation,
            self.max_plan_deviation,
        )


def _simulation_checks(
    session: Session, scenario: Scenario, solution: Solution
) -> VerifiedChecks | None:
    if not np.all(np.isfinite(solution.decision)):
        return None
    session.begin("verification")
    simulated = simulate_plan(scenario, solution.vehicles)
    return VerifiedChecks.of(scenario, simulated, solution.vehicles)


def solve_verified(
    session: Session,
    scenario: Scenario,
    transcription: CollocationTranscription,
    label: str,
    z0: np.ndarray,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
    margins: tuple[float, float, float] = (0.0, 0.0, 0.0),
    resolve_multipliers: bool = True,
) -> Solution:
    """Solve from ``z0`` with the verification ``margins`` (obstacle extra, separation
    extra, goal shrink [m]); tighten them until the simulation agrees with the plan. Each
    re-solve starts from the previous solution's multipliers unless ``resolve_multipliers``
    is False (a large fleet, :mod:`.continuation`, whose re-solves stall on them)."""
    obstacle_extra, separation_extra, goal_shrink = margins
    tuning = session.tuning
    z = z0
    active, _ = assign(scenario, transcription, z, None)
    solution: Solution | None = None
    # Each margin's last shortfall [m] and the step [m] added for it (0: none).
    last_gaps, last_steps = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for round_ in range(tuning.verify_rounds):
        used = (obstacle_extra, separation_extra, goal_shrink)
        world = world_parameters(scenario, active, used)
        solution = solve_once(
            session, scenario, transcription, label, z, world, multipliers,
            stage="fine_solve" if round_ == 0 else "verification",
        )
        solution.checks = _simulation_checks(session, scenario, solution)
        solution.margins = used
        if solution.status not in CONVERGED:
            return solution
        z = solution.decision
        # A solve stopped at Ipopt's acceptable level has not settled its multipliers: a
        # re-solve started from them can leave the optimum for good (``acceptable_multipliers``).
        settled = solution.status == "Solve_Succeeded" or tuning.acceptable_multipliers
        multipliers = solution.multipliers if resolve_multipliers and settled else None
        active, active_changed = assign(scenario, transcription, z, active,
                                        tuning.slot_watch_distance)
        if not scenario.solver.verify:
            solution.verified = not active_changed
            if active_changed:
                continue
            return solution
        checks = solution.checks
        assert checks is not None
        unwatched = unwatched_pair_gap(scenario, transcription, solution,
                                       active.separation_mask,
                                       scenario.min_separation + separation_extra)
        if unwatched is not None:
            # A margin cannot help: the NLP has no row there. The planner plans again with
            # every row (:meth:`.planner.Planner.plan`).
            solution.status, solution.unwatched = "verification_failed", unwatched
            solution.note = (f"vehicles {unwatched[0]} and {unwatched[1]} come "
                             f"{unwatched[2]:.3f} m apart where the NLP does not watch them")
            return solution
        gaps = margin_shortfalls(scenario, checks, tuning, active_changed)
        if all(gap <= 0 for gap in gaps) and not active_changed:
            solution.verified = True
            return solution
        steps = tuple(
            margin_step(gap, last_gap, last_step, tuning) if gap > 0 else 0.0
            for gap, last_gap, last_step in zip(gaps, last_gaps, last_steps)
        )
        last_gaps, last_steps = gaps, steps
        obstacle_extra += steps[0]
        separation_extra += steps[1]
        goal_shrink += steps[2]
        if leaves_no_room(scenario, (obstacle_extra, separation_extra, goal_shrink)):
            # A replay this far off its plan is not closed by margins, and the next NLP
            # would be infeasible: move on to the next candidate instead of solving it.
            solution.status = "verification_failed"
            solution.note = (
                "the simulated paths ask for margins that leave the goal no room for the "
                f"fleet (separation {separation_extra:.3f} m wider, goal {goal_shrink:.3f} m "
                "smaller): " + describe_checks(scenario, solution))
            return solution
    assert solution is not None
    solution.status = "verification_failed"
    solution.note = (
        "the simulated paths still violate the constraints after "
        f"{tuning.verify_rounds} tightened solves: " + describe_checks(scenario, solution)
    )
    return solution


def margin_shortfalls(
    scenario: Scenario, checks: VerifiedChecks, tuning: Tuning = DEFAULT_TUNING,
    slots_changed: bool = False,
) -> tuple[float, float, float]:
    """How far the replay ``checks`` fall short [m] of the obstacle clearance (inflated,
    ``tuning.clearance_target``), the separation (``min_separation`` plus that target) and
    the goal; > 0 asks for that margin. After a solve whose obstacle slots changed
    (``slots_changed``) the obstacle's is 0: the replay may have met an obstacle the NLP did
    not watch, which the new slots hold off, where a margin would keep every path that much
    further from every obstacle (docs/tuning.md, "The fine solve's tie-break for every
    fleet")."""
    target = tuning.clearance_target
    return (
        0.0 if slots_changed else target - checks.min_obstacle_clearance_inflated,
        (scenario.min_separation + target) - checks.min_separation,
        checks.final_goal_distance - scenario.goal.radius - GOAL_TOLERANCE,
    )


def margin_response(shortfall: float, last_shortfall: float, last_step: float) -> float | None:
    """How much of a margin's last ``last_step`` [m] the replay gave back: the fall of the
    shortfall [m] from ``last_shortfall`` to ``shortfall`` per metre of margin; None without
    a step, or where the shortfall did not fall (another pair or obstacle may now be the
    closest, so the ratio says nothing about this one)."""
    if last_step <= 0.0 or last_shortfall <= 0.0 or shortfall >= last_shortfall:
        return None
    return (last_shortfall - shortfall) / last_step


def margin_step(shortfall: float, last_shortfall: float, last_step: float,
                tuning: Tuning = DEFAULT_TUNING) -> float:
    """The margin [m] a verification round adds for a replay ``shortfall`` [m] > 0: the
    shortfall over the response the last step measured (:func:`margin_response`, clipped to
    [``margin_response_floor``, 1]; 1 without one), plus ``margin_buffer``.

    Where a fleet's pair passes between its separation rows, the NLP meets a wider margin
    partly by moving the pass along the interval rather than apart, so the dip between the
    rows rises by only a share of each step; adding the bare shortfall then closes it by that
    share a round, and the rounds can run out a fraction of a millimetre short."""
    response = margin_response(shortfall, last_shortfall, last_step)
    if response is None:
        response = 1.0
    response = min(1.0, max(tuning.margin_response_floor, response))
    return shortfall / response + tuning.margin_buffer


def leaves_no_room(scenario: Scenario, margins: tuple[float, float, float]) -> bool:
    """Whether verification ``margins`` (obstacle extra, separation extra, goal shrink [m])
    make ``scenario``'s NLP infeasible by the packing bound: its vehicles, kept the widened
    separation apart, cannot all end inside the shrunk goal (:mod:`.problem.packing`)."""
    _, separation_extra, goal_shrink = margins
    return goal_packing_error(
        scenario.vehicle_count, scenario.min_separation + separation_extra,
        shrunk_goal_radius(scenario, goal_shrink), scenario.separation_release_radius,
    ) is not None


def unwatched_pair_gap(
    scenario: Scenario, transcription: CollocationTranscription, solution: Solution,
    separation_mask: np.ndarray, separation: float,
) -> tuple[int, int, float] | None:
    """The closest pair of the planned paths, (vehicle, vehicle, distance [m]), where the NLP
    of a fleet that watches pairs (:mod:`.pair_watch`) has no separation row, if closer than
    ``separation`` [m] there; else None.

    Only intervals of that pair with no watched row at either end count: between watched
    rows the plan may dip a little below the separation, which the margins handle.
    """
    shape = transcription.shape
    if not shape.watched_pairs or not solution.vehicles:
        return None
    stride = shape.checks_per_interval + 1
    intervals = shape.nodes - 1
    watched = np.zeros((len(shape.pairs), intervals), dtype=bool)
    rows = np.asarray(shape.watched_pairs)
    watched[rows // shape.points, (rows % shape.points) // stride] = True
    covered = watched.copy()
    covered[:, 1:] |= watched[:, :-1]  # interval k starts at the node that ends k - 1
    applies = separation_mask.reshape(len(shape.pairs), shape.points) > 0
    _, positions = point_positions(scenario, transcription, solution.vehicles)
    worst: tuple[int, int, float] | None = None
    for index, (a, b) in enumerate(shape.pairs):
        open_rows = applies[index] & ~np.repeat(covered[index], stride)
        if not open_rows.any():
            continue
        gap = float(np.hypot(positions[a][0] - positions[b][0],
                             positions[a][1] - positions[b][1])[open_rows].min())
        if gap < separation and (worst is None or gap < worst[2]):
            worst = (a, b, gap)
    return worst


def describe_checks(scenario: Scenario, solution: Solution) -> str:
    """The simulation checks of ``solution`` in a sentence, for a failure message."""
    c = solution.checks
    if c is None:
        return "no trajectory"
    return (
        f"min obstacle clearance {c.min_obstacle_clearance:.4f} m, min separation "
        f"{c.min_separation:.4f} m (need {scenario.min_separation}), goal reached "
        f"{c.goal_reached}"
    )
