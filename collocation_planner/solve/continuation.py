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
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning
from collocation_planner.transcriptions.layout import continued_size

__all__ = [
    "continued_size", "continues", "fleet_margins", "screen_proximal_weight", "tie_broken",
    "tied_fleet", "warm_proximal_weight",
]

# The transfer's thresholds, margins, weights and Ipopt options are fields of
# :class:`.tuning.Tuning`: ``continuation_vehicles`` (the fleets that get it),
# ``fleet_fine_options`` and ``fleet_ordering_options``, ``fleet_control_weight``,
# ``fleet_margins``, ``fleet_screen_proximal``, ``fleet_fine_proximal`` and, for the smaller
# proximal fleets, ``proximal_margins`` (and ``tied_fleet_vehicles``: the fleets whose every
# stage has the tie-break).


def screen_proximal_weight(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> float | None:
    """The proximal weight of ``scenario``'s coarse screen: ``tuning.fleet_screen_proximal``
    if it :func:`continues`, 0 (the scenario's own cost) for a fleet of fewer than
    ``tuning.tied_fleet_vehicles``, else None (the coarse NLP's own)."""
    if continues(scenario, tuning):
        return tuning.fleet_screen_proximal
    return None if tied_fleet(scenario.vehicle_count, tuning) else 0.0


def tied_fleet(vehicles: int, tuning: Tuning = DEFAULT_TUNING) -> bool:
    """Whether a fleet of ``vehicles`` has the tie-break in every stage (its screens and warm
    replans too, ``tuning.tied_fleet_vehicles``), not only in its cold fine solve."""
    return vehicles >= tuning.tied_fleet_vehicles


def warm_proximal_weight(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> float | None:
    """The proximal weight of ``scenario``'s warm replans: 0 (the scenario's own cost) for a
    fleet of fewer than ``tuning.tied_fleet_vehicles``, ``tuning.warm_proximal_weight`` below
    ``continuation_vehicles``, else None (the fine NLP's own)."""
    if not tied_fleet(scenario.vehicle_count, tuning):
        return 0.0
    return (tuning.warm_proximal_weight
            if scenario.vehicle_count < tuning.continuation_vehicles else None)


def fleet_margins(
    scenario: Scenario, proximal: bool = False, tuning: Tuning = DEFAULT_TUNING
) -> tuple[float, float, float]:
    """The margins ``scenario``'s fine solve starts with: ``tuning.fleet_margins`` if it
    :func:`continues`, ``tuning.proximal_margins`` for a smaller fleet whose NLP has the
    ``proximal`` tie-break, else none."""
    if continues(scenario, tuning):
        return tuning.fleet_margins
    if proximal and scenario.vehicle_count < tuning.continuation_vehicles:
        return tuning.proximal_margins
    return (0.0, 0.0, 0.0)


def tie_broken(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> Scenario:
    """``scenario`` with ``tuning.fleet_control_weight`` if it :func:`continues`."""
    weight = tuning.fleet_control_weight
    if not continues(scenario, tuning) or scenario.weights.control >= weight:
        return scenario
    return scenario.replace(weights=dataclasses.replace(scenario.weights, control=weight))


def continues(scenario: Scenario, tuning: Tuning = DEFAULT_TUNING) -> bool:
    """Whether ``scenario``'s coarse solution is carried to its fine mesh this module's
    way (zero multipliers, the margins and weights above)."""
    return continued_size(scenario.vehicle_count, scenario.nodes, tuning)
