"""Whether a fleet can fit in the goal circle at all: a circle-packing bound.

Every vehicle must end inside the goal circle of radius R, every pair at least ``s =
min_separation`` apart. Disks of radius s/2 around the final positions are then disjoint and
lie inside the circle of radius R + s/2, so the fleet fits only if n disks of radius s/2 can be
packed into that circle. With r_n the radius of the smallest circle holding n unit disks, this
needs R + s/2 >= r_n s/2, i.e. R >= (r_n - 1) s/2.

r_n is known exactly for small n (proven optimal up to n = 13); beyond, the area bound
n (s/2)^2 <= (R + s/2)^2 gives r_n >= sqrt(n), and r_n >= r_13. All are lower bounds, so a
fleet this module refuses provably cannot fit, and one it accepts may still be hard to plan.

With ``separation_release_radius`` > 0 the separation is released for every pair with a
vehicle within that distance of the goal centre. The released disc and the goal circle share
their centre, so however small the release radius, the whole fleet may end together inside
both (each vehicle released once it is in): no packing bound holds and nothing is refused.

:func:`collocation_planner.problem.scenario.load_scenario` (so the CLI, the nodes, their parameter
changes and the action's goal overrides) refuses a world this module refuses, naming
``goal.radius``, its value and the radius needed.
"""

from __future__ import annotations

import math

__all__ = ["goal_packing_error", "required_goal_radius", "unit_packing_radius"]

#: Radius of the smallest circle holding n disjoint unit disks, n = 1..13 (proven optima:
#: Graham 1968 for n <= 7, Pirl 1969 for n <= 10, Melissen 1994 for 11, Fodor for 12 and 13),
#: rounded down so that the bound stays a bound.
_EXACT = (
    1.0,
    2.0,
    1.0 + 2.0 / math.sqrt(3.0),
    1.0 + math.sqrt(2.0),
    1.0 + math.sqrt(2.0 * (1.0 + 1.0 / math.sqrt(5.0))),
    3.0,
    3.0,
    1.0 + 1.0 / math.sin(math.pi / 7.0),
    1.0 + math.sqrt(2.0 * (2.0 + math.sqrt(2.0))),
    3.813026,
    1.0 + 1.0 / math.sin(math.pi / 9.0),
    4.029944,
    2.0 + math.sqrt(5.0),
)


def unit_packing_radius(count: int) -> float:
    """A lower bound on the radius of the smallest circle holding ``count`` disjoint unit
    disks: exact for count <= 13, above the larger of the area bound sqrt(count) and r_13."""
    if count < 1:
        return 0.0
    if count <= len(_EXACT):
        return _EXACT[count - 1] * (1.0 - 1e-9)
    # More disks never fit in a smaller circle, so the last exact radius bounds them too.
    return max(math.sqrt(count), unit_packing_radius(len(_EXACT)))


def required_goal_radius(vehicles: int, min_separation: float) -> float:
    """The smallest goal radius [m] the packing bound allows for ``vehicles`` vehicles that
    keep ``min_separation`` [m] from each other (0 for one vehicle or no separation)."""
    if vehicles < 2 or min_separation <= 0.0:
        return 0.0
    return (unit_packing_radius(vehicles) - 1.0) * min_separation / 2.0


def goal_packing_error(
    vehicles: int, min_separation: float, goal_radius: float,
    separation_release_radius: float = 0.0,
) -> str | None:
    """Why the fleet cannot fit in the goal circle (radius ``goal_radius`` [m]), or None if
    the bound allows it or a release radius > 0 lets the vehicles share the goal.

    The reason names the radius needed and says what holds: with no release the separation
    is kept up to and inside the goal."""
    if separation_release_radius > 0.0:
        return None
    needed = required_goal_radius(vehicles, min_separation)
    if goal_radius >= needed:
        return None
    return (
        f"{vehicles} vehicles kept {min_separation} m apart cannot all end inside a goal "
        f"circle of radius {goal_radius} m: it needs a radius of at least {needed:.3f} m "
        f"(disks of radius min_separation / 2 around the vehicles must fit, disjoint, in the "
        f"circle of radius goal.radius + min_separation / 2). With separation_release_radius "
        f"= 0 the separation holds inside the goal too; a release radius > 0 lets the "
        f"vehicles share the goal"
    )
