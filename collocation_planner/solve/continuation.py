"""The coarse-to-fine transfer of a large fleet: from zero multipliers, with the margins
from the start and the proximal tie-break's own weights.

A coarse solution holds the separation only at its own rows (every 13 s of a 200 s plan at
N = 17), and between them a 16-vehicle fleet's refined paths overlap (by 3.3 m^2 at the new
nodes of N = 65). Before the proximal tie-break the fine solve did not recover from that
start, and the transfer went through an intermediate mesh of twice the coarse intervals;
with the tie-break the coarse optimum goes to the fine mesh directly (16 vehicles: 206
iterations against 268 through the intermediate mesh; docs/performance.md, "Fleets: 16
vehicles with the proximal tie-break"). Both solves start with the verification margins, so
the replay of the fine plan passes without a re-solve (which, started with its rows violated,
stalled at seconds an iteration).
"""

from __future__ import annotations

import dataclasses

from collocation_planner.problem.scenario import Scenario

__all__ = [
    "CONTINUATION_VEHICLES", "FLEET_CONTROL_WEIGHT", "FLEET_FINE_OPTIONS", "FLEET_FINE_PROXIMAL",
    "FLEET_MARGINS", "FLEET_ORDERING_OPTIONS", "FLEET_SCREEN_PROXIMAL", "PROXIMAL_MARGINS",
    "continued_size", "continues", "fleet_margins", "screen_proximal_weight", "tie_broken",
]

#: Fleets of this many vehicles or more get this module's transfer (before the proximal
#: tie-break 16 vehicles did not plan without it; 8 vehicles plan from the coarse
#: solution's multipliers in tens of fine iterations).
CONTINUATION_VEHICLES = 12

#: Ipopt options of those fleets' fine meshes: with 120 pairs' separation rows at every node
#: the Jacobian of the active rows was rank-deficient, MUMPS misjudged the inertia and Ipopt
#: raised the Hessian regularisation instead; a constant constraint regularisation kept the
#: steps (measured before the proximal tie-break, in docs/performance.md; since the re-timed
#: guess the 16-vehicle fine solve takes 55 iterations with or without it).
FLEET_FINE_OPTIONS = {"ipopt.perturb_always_cd": "yes"}

#: Ipopt options of every NLP of those fleets, coarse and fine: MUMPS's METIS ordering
#: (nested dissection) instead of QAMD (:data:`.planner.DEFAULT_SOLVER_OPTIONS`). Their KKT
#: systems couple every vehicle with every other at each node's separation rows, and there
#: an iteration costs ~16 % less: 16 vehicles 14.3 -> 12.1 s a cold plan (208 iterations
#: against 206, the same tf), while for 2-8 vehicles it is no faster (the four-vehicle plan
#: 25 % slower; docs/performance.md, "Fleets: the KKT ordering").
FLEET_ORDERING_OPTIONS = {"ipopt.mumps_pivot_order": 5}


#: Steering-change weight [1/rad^2] of those fleets' fine solves, at least: only the last
#: vehicle fixes tf, the others' minimum-time paths are not unique, and on the fine mesh Ipopt
#: wandered among them at a constant tf for 1700 iterations; this tie-break costs ~1e-3 s of
#: tf (measured in docs/performance.md).
FLEET_CONTROL_WEIGHT = 1e-3


#: Verification margins (obstacle extra, separation extra, goal shrink [m]) those fleets
#: solve with from the start: their converged fine plan replayed 0.036 m closer than the
#: separation between the node rows, and the re-solve with that margin, starting with its
#: node rows violated, stalled at 4-6 s an iteration (docs/performance.md).
FLEET_MARGINS = (0.005, 0.05, 0.005)


#: Weight [1/rad^2] of the proximal tie-break (:data:`.layout.PROXIMAL_WEIGHT` elsewhere) in
#: those fleets' coarse screen: held nearer the prioritised guess, the screen settles in a
#: faster local optimum than at 0.1 (the 16-vehicle file: tf 203.02 s against 208.70 s) and
#: in fewer iterations (docs/performance.md, "Fleets: 16 vehicles with the proximal
#: tie-break").
FLEET_SCREEN_PROXIMAL = 1.0

#: Weight [1/rad^2] of the proximal tie-break on those fleets' fine mesh (its NLP's default,
#: so the fine solve, the verification rounds and the warm replans): the fine solve from
#: the refined coarse optimum stays nearer its start, in fewer iterations, each of which
#: costs several of the coarse mesh's (docs/performance.md, as above).
FLEET_FINE_PROXIMAL = 0.3


def screen_proximal_weight(scenario: Scenario, coarse_nodes: int) -> float | None:
    """The proximal weight of ``scenario``'s coarse screen: :data:`FLEET_SCREEN_PROXIMAL` if
    it :func:`continues`, else None (the coarse NLP's own)."""
    return FLEET_SCREEN_PROXIMAL if continues(scenario, coarse_nodes) else None


#: Verification margins (obstacle extra, separation extra, goal shrink [m]) the fine solve of
#: a fleet with the proximal tie-break (:data:`.layout.PROXIMAL_VEHICLES` to
#: :data:`CONTINUATION_VEHICLES` - 1 vehicles) starts with: the tie-break keeps the paths
#: side by side at the separation on the node rows, their replay dipped 0.0002-0.0021 m below
#: it between the rows and ended 0.0005 m short of the goal tolerance, and the re-solve
#: that margin asked for cost 18-80 iterations a round (docs/performance.md, "Fleets:
#: 8 vehicles with the proximal tie-break, per stage").
PROXIMAL_MARGINS = (0.0, 0.003, 0.0005)


def fleet_margins(
    scenario: Scenario, coarse_nodes: int, proximal: bool = False
) -> tuple[float, float, float]:
    """The margins ``scenario``'s fine solve starts with: :data:`FLEET_MARGINS` if it
    :func:`continues`, :data:`PROXIMAL_MARGINS` for a smaller fleet whose NLP has the
    ``proximal`` tie-break, else none."""
    if continues(scenario, coarse_nodes):
        return FLEET_MARGINS
    if proximal and scenario.vehicle_count < CONTINUATION_VEHICLES:
        return PROXIMAL_MARGINS
    return (0.0, 0.0, 0.0)


def tie_broken(scenario: Scenario, coarse_nodes: int) -> Scenario:
    """``scenario`` with :data:`FLEET_CONTROL_WEIGHT` if it :func:`continues`."""
    if not continues(scenario, coarse_nodes) or scenario.weights.control >= FLEET_CONTROL_WEIGHT:
        return scenario
    return scenario.replace(
        weights=dataclasses.replace(scenario.weights, control=FLEET_CONTROL_WEIGHT))


def continues(scenario: Scenario, coarse_nodes: int) -> bool:
    """Whether ``scenario``'s coarse solution is carried to its fine mesh this module's
    way (zero multipliers, the margins and weights above)."""
    return continued_size(scenario.vehicle_count, scenario.nodes, coarse_nodes)


def continued_size(vehicles: int, nodes: int, coarse_nodes: int) -> bool:
    """Whether a fleet of ``vehicles`` planned at ``nodes`` nodes is one that
    :func:`continues` (the NLP of such a mesh also gets :data:`FLEET_FINE_OPTIONS` and
    :data:`FLEET_FINE_PROXIMAL`)."""
    return vehicles >= CONTINUATION_VEHICLES and nodes > 2 * coarse_nodes - 1
