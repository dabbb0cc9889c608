"""The paper's path constraints and cost terms, as CasADi expressions.

Everything here works on the clearance points the transcription hands over (positions of each
vehicle at nodes and between them) so that constraints and penalties see the same points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca

__all__ = ["Clearances", "clearance_constraints", "objective", "squared_distances"]

#: Keeps 1 / d^2 finite when two released vehicles share a point [m^2].
_PENALTY_EPSILON = 1e-6


@dataclass(frozen=True)
class Clearances:
    """Squared distances [m^2] at every clearance point.

    Attributes:
        obstacle: per vehicle and obstacle slot, a column of squared distances from each
            clearance point to the obstacle assigned to that slot at that point.
        pair: per vehicle pair, a column of squared centre distances.
    """

    obstacle: list[list[ca.SX]]
    pair: list[ca.SX]


def squared_distances(
    points_x: list[ca.SX],
    points_y: list[ca.SX],
    slot_centres: list[list[tuple[ca.SX, ca.SX]]],
    pairs: list[tuple[int, int]],
) -> Clearances:
    """Squared distances from each vehicle's points to the obstacle centres of its slots
    (``slot_centres[v][k]`` = (x, y) columns, one entry per point) and between the vehicles
    of each pair."""
    obstacle = [
        [(px - ox) ** 2 + (py - oy) ** 2 for ox, oy in centres]
        for px, py, centres in zip(points_x, points_y, slot_centres)
    ]
    pair = [
        (points_x[a] - points_x[b]) ** 2 + (points_y[a] - points_y[b]) ** 2 for a, b in pairs
    ]
    return Clearances(obstacle, pair)


def clearance_constraints(
    clearances: Clearances,
    slot_radii: list[list[ca.SX]],
    min_separation: ca.SX,
    separation_mask: ca.SX,
    half_chords: list[list[ca.SX]],
    separation_index: Sequence[int] | None = None,
) -> tuple[ca.SX, ca.SX]:
    """(obstacle rows, separation rows), each required >= 0.

    Obstacle rows are d^2 - (R^2 + c^2), vehicle-major then slot then point, with
    ``half_chords[v][k]`` c half the largest distance vehicle v covers, relative to the
    obstacle of slot k, between two clearance points:
    if both ends of a straight chord of length 2c lie at sqrt(R^2 + c^2) from the centre, no
    point of it is closer than R, so the path cannot cut the circle between the points.
    Separation rows are mask * (d^2 - d_min^2), pair-major then point; the mask is 0 where
    the separation is released near the goal. With ``separation_index`` (flat indices into
    that pair-major grid) only those rows are made.
    """
    obstacle_rows = [
        d2 - (radius**2 + half_chord**2)
        for per_vehicle, radii, chords in zip(clearances.obstacle, slot_radii, half_chords)
        for d2, radius, half_chord in zip(per_vehicle, radii, chords)
    ]
    d2 = ca.vertcat(*clearances.pair)
    index = (list(range(d2.numel())) if separation_index is None
             else [int(i) for i in separation_index])
    separation_rows = separation_mask[index] * (d2[index] - min_separation**2)
    return ca.vertcat(*obstacle_rows), separation_rows


def objective(
    final_time: ca.SX,
    final_x: ca.SX,
    final_y: ca.SX,
    goal: ca.SX,
    steering: ca.SX,
    clearances: Clearances | None,
    penalty_radii: list[list[ca.SX]],
    min_separation: ca.SX,
    weights: ca.SX,
) -> ca.SX:
    """J = alpha1 tf + alpha2 sum |p_i(tf) - goal|^2 + alpha3 sum dphi^2 + beta J_p.

    The paper's penalty is beta / r^2 once a distance r falls below its limit and 0 above,
    which jumps at the limit; a gradient-based solver needs it continuous, so J_p sums
    max(0, 1 / r^2 - 1 / limit^2) over every clearance point (obstacles and vehicle pairs).
    It only acts where the hard constraints allow r below the limit: separations released
    near the goal, or obstacle penalty radii larger than the constraint radii. Without
    ``clearances`` the penalty term is left out.
    """
    time_cost = final_time
    goal_cost = ca.sum1((final_x - goal[0]) ** 2 + (final_y - goal[1]) ** 2)
    control_cost = ca.sumsqr(steering[:, 1:] - steering[:, :-1])
    penalty = 0
    for per_vehicle, radii in zip(clearances.obstacle if clearances else (), penalty_radii):
        for d2, radius in zip(per_vehicle, radii):
            penalty += ca.sum1(ca.fmax(0, 1 / d2 - 1 / radius**2))
    for d2 in clearances.pair if clearances is not None else ():
        penalty += ca.sum1(
            ca.fmax(0, 1 / (d2 + _PENALTY_EPSILON) - 1 / (min_separation**2 + _PENALTY_EPSILON))
        )
    return (
        weights[0] * time_cost
        + weights[1] * goal_cost
        + weights[2] * control_cost
        + weights[3] * penalty
    )
