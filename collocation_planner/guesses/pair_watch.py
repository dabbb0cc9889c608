"""Which separation rows a large fleet's NLP keeps: the pairs that come near each other.

Every pair of vehicles meets at every node's separation rows, so a fleet's KKT system
couples each vehicle with every other and an iteration grows with the square of the fleet
(16 vehicles: 80 ms on the fine mesh against 20 ms for 8). Along the prioritised guess
(:mod:`.fleet`, re-timed for the largest fleets) most pairs stay metres apart at most nodes:
a fleet of :attr:`~.tuning.Tuning.watched_pair_vehicles` or more keeps a node's row for a pair only
where the guess has them closer than ``min_separation + pair_watch_margin`` (16 vehicles: a
third of the rows). No guarantee is given up: the verification replay checks every pair at
every sample; a plan of the watched rows that it does not verify is solved again from where
it ended, also watching the node rows its own paths come near (:func:`node_rows_near`), and
if that fails too planned again with every row (:meth:`.planner.Planner.plan`). A warm
replan keeps the rows its warm start was solved with, and its cold fallback takes its own
scenario's. Which local optimum a fleet
settles in can change (docs/performance.md, "Fleets: watched pairs").
"""

from __future__ import annotations

import functools
import itertools

import numpy as np

from collocation_planner.guesses.fleet import prioritised_guess
from collocation_planner.guesses.initial import NoRouteError
from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning

__all__ = ["node_rows_near", "watched_pairs"]

# The fleet size that watches pairs and the margin are :class:`.tuning.Tuning`'s
# ``watched_pair_vehicles`` (the pairs are read off the prioritised guess, re-timed from
# ``retimed_vehicles`` on) and ``pair_watch_margin``: at 3.75 m (6 m for
# the 16-vehicle file) the rows left out are at least 4.29 m apart in that fleet's plan
# (docs/performance.md, "Fleets: watched pairs").


def watched_pairs(
    scenario: Scenario, checks_per_interval: int, tuning: Tuning = DEFAULT_TUNING
) -> tuple[int, ...]:
    """Flat indices into the pair-major (pairs, clearance points) grid of the node rows a
    fleet's NLP keeps (:attr:`~.layout.ProblemShape.watched_pairs`), on an even mesh of
    ``scenario.nodes`` nodes with ``checks_per_interval`` points inside each interval; ()
    (every row) for a smaller fleet, when the fleet's goal slots do not fit or a vehicle
    has no route."""
    if scenario.vehicle_count < tuning.watched_pair_vehicles:
        return ()
    return _watched(scenario, checks_per_interval, tuning)


@functools.lru_cache(maxsize=8)
def _watched(scenario: Scenario, checks_per_interval: int, tuning: Tuning) -> tuple[int, ...]:
    # Cached: a plan asks for its shapes several times, and the guess takes ~0.1 s.
    try:
        guess = prioritised_guess(scenario, None, tuning)
    except NoRouteError:  # the plan's own guesses report it, as the failure's reason
        return ()
    if guess is None:
        return ()
    return node_rows_near(scenario, guess.x, guess.y, checks_per_interval, tuning)


def node_rows_near(
    scenario: Scenario, x: np.ndarray, y: np.ndarray, checks_per_interval: int,
    tuning: Tuning = DEFAULT_TUNING,
) -> tuple[int, ...]:
    """Flat (pairs, clearance points) indices of the node rows where two vehicles of paths
    ``x``, ``y`` [m] ((vehicles, N) at the nodes of an even mesh) are closer than
    ``min_separation`` plus the tuning's ``pair_watch_margin``."""
    reach = scenario.min_separation + tuning.pair_watch_margin
    stride = checks_per_interval + 1
    points = (scenario.nodes - 1) * stride
    kept = []
    for index, (a, b) in enumerate(itertools.combinations(range(scenario.vehicle_count), 2)):
        gaps = np.hypot(x[a, 1:] - x[b, 1:], y[a, 1:] - y[b, 1:])
        nodes = np.flatnonzero(gaps < reach)  # node k + 1 ends interval k
        kept.append(index * points + nodes * stride + stride - 1)
    return tuple(int(i) for i in np.concatenate(kept))
