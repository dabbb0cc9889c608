"""Starting points on a mesh: from an initial guess, and from a solution on another mesh
(the coarse-to-fine transfer of the trajectory and of its multipliers)."""

from __future__ import annotations

import numpy as np

from collocation_planner.guesses.initial import InitialGuess
from collocation_planner.problem.scenario import Scenario
from collocation_planner.simulation.result import PlanResult
from collocation_planner.solve.active_set import assign
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.trajectory import VehiclePlan

__all__ = ["guess_point", "refine", "refine_multipliers", "retimed_multipliers"]


def guess_point(
    scenario: Scenario, transcription: Transcription, guess: InitialGuess
) -> np.ndarray:
    """The decision vector of ``guess`` for ``transcription`` (interpolated in time onto its
    mesh if the guess was made for another one)."""
    mesh = transcription.shape.node_fractions
    if len(guess.times) != len(mesh) or np.any(guess.times != mesh):
        guess = guess.on(mesh)
    return transcription.initial_point(
        guess.final_time, guess.x, guess.y, guess.yaw, guess.steering,
        *_limits(scenario),
    )


def refine(
    scenario: Scenario, transcription: Transcription, vehicles: tuple[VehiclePlan, ...]
) -> np.ndarray:
    """Decision vector on ``transcription``'s mesh that interpolates a solution on another
    mesh (its collocation cubic at the new nodes)."""
    final_time = vehicles[0].final_time
    times = final_time * transcription.shape.node_fractions
    states = [v.states_at(times, scenario.vehicle.of(i)) for i, v in enumerate(vehicles)]
    return transcription.initial_point(
        final_time,
        np.array([x for x, _, _ in states]),
        np.array([y for _, y, _ in states]),
        np.array([yaw for _, _, yaw in states]),
        np.array([v.steering_at(times) for v in vehicles]),
        *_limits(scenario),
    )


def _limits(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """(speed [m/s], wheelbase [m]) of each vehicle."""
    count = scenario.vehicle_count
    return scenario.vehicle.column("speed", count), scenario.vehicle.column("wheelbase", count)


def _along(values: np.ndarray, t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """Linear interpolation along the last axis (normalised time)."""
    flat = values.reshape(-1, values.shape[-1])
    out = np.array([np.interp(t_to, t_from, row) for row in flat])
    return out.reshape(*values.shape[:-1], t_to.size)


def retimed_multipliers(
    scenario: Scenario, transcription: Transcription, z: np.ndarray, plan: PlanResult
) -> tuple[np.ndarray, np.ndarray] | None:
    """Multipliers for ``z`` on ``transcription`` from a plan re-timed to start on the way
    (``plan.window``), whose multipliers were solved on the same shape; None when they
    cannot be (no multipliers, or another shape)."""
    if (plan.multipliers is None or plan.obstacle_slots is None
            or plan.multipliers[1].size != transcription.constraint_count):
        return None
    return refine_multipliers(scenario, transcription, z, transcription, plan.multipliers,
                              plan.obstacle_slots, plan.window)


def refine_multipliers(
    scenario: Scenario, fine: Transcription, z: np.ndarray,
    coarse: Transcription, multipliers: tuple[np.ndarray, np.ndarray] | None,
    coarse_slots: np.ndarray, window: tuple[float, float] = (0.0, 1.0),
) -> tuple[np.ndarray, np.ndarray] | None:
    """Multipliers (lam_x, lam_g) for the fine-mesh start ``z``, interpolated in time from
    a coarse solution's ``multipliers`` (its obstacle slots ``coarse_slots``) over the share
    ``window`` of its time that the fine mesh covers.

    Without them the fine solve starts from zero multipliers: a Lagrangian Hessian with no
    constraint curvature, Newton steps that the line search cuts back for many iterations
    (see docs/performance.md). The defect multipliers approximate the costate and carry over
    as they are; the others act per point or per node, so they scale with the spacing (fine
    h / coarse h) to keep the same force per unit time. Obstacle multipliers follow the
    obstacle, whichever slot watches it on either mesh.
    """
    if multipliers is None:
        return None
    lam_x_c, lam_g_c = multipliers
    cs, fs = coarse.shape, fine.shape
    nv, nc, nf = cs.vehicles, cs.nodes, fs.nodes
    start, end = window

    def within(fractions: np.ndarray) -> np.ndarray:
        """Fine-mesh fractions of its tf as fractions of the coarse solve's tf."""
        return start + (end - start) * fractions

    nodes_c, nodes_f = cs.node_fractions, within(fs.node_fractions)
    intervals_c = 0.5 * (nodes_c[:-1] + nodes_c[1:])
    intervals_f = 0.5 * (nodes_f[:-1] + nodes_f[1:])
    points_c, points_f = coarse.point_times(1.0), within(fine.point_times(1.0))
    if cs.mesh or fs.mesh:
        # Local spacing ratios (fine / coarse) at the fine intervals, points and nodes.
        ratio = (end - start) * fs.interval_fractions / np.interp(
            intervals_f, intervals_c, cs.interval_fractions)
        point_ratio = np.interp(points_f, intervals_f, ratio)
        node_ratio = np.interp(nodes_f, intervals_f, ratio)
    else:
        ratio = point_ratio = node_ratio = (nc - 1) / (nf - 1) * (end - start)

    def block(name: str, *shape: int) -> np.ndarray:
        return lam_g_c[coarse.rows[name]].reshape(*shape)

    lam_g = np.zeros(fine.constraint_count)
    lam_g[fine.rows["defects"]] = _along(
        block("defects", nv, 3, nc - 1), intervals_c, intervals_f
    ).ravel()
    lam_g[fine.rows["midpoints"]] = (ratio * _along(
        block("midpoints", nv, 3, nc - 1), intervals_c, intervals_f
    )).ravel()
    lam_g[fine.rows["goal"]] = lam_g_c[coarse.rows["goal"]]
    if cs.pairs and not (cs.watched_pairs or fs.watched_pairs):
        # Each pair's rows sit at the same points of a mesh (every point, or the nodes), and
        # a row's multiplier scales with the spacing of the rows, not of the points.
        rows_c, rows_f = coarse.separation_points, fine.separation_points
        stride = (fs.points / max(rows_f.size, 1)) / (cs.points / max(rows_c.size, 1))
        row_ratio = np.broadcast_to(point_ratio, points_f.shape)[rows_f] * stride
        lam_g[fine.rows["separation"]] = (row_ratio * _along(
            block("separation", len(cs.pairs), rows_c.size), points_c[rows_c], points_f[rows_f]
        )).ravel()
    slots = cs.obstacles
    if slots:
        # Per obstacle instead of per slot, interpolated, then gathered by the fine slots
        # (the ones the verified solve will assign from z).
        obstacle_rows = block("obstacles", nv, slots, cs.points)
        per_obstacle = np.zeros((nv, len(scenario.obstacles), cs.points))
        fine_slots = assign(scenario, fine, z, None)[0].obstacle_slots
        rows = np.zeros((nv, slots, fs.points))
        for v in range(nv):
            for k in range(slots):
                per_obstacle[v, coarse_slots[v, :, k], np.arange(cs.points)] += (
                    obstacle_rows[v, k]
                )
        fine_per_obstacle = point_ratio * _along(per_obstacle, points_c, points_f)
        for v in range(nv):
            for k in range(slots):
                rows[v, k] = fine_per_obstacle[v, fine_slots[v, :, k], np.arange(fs.points)]
        lam_g[fine.rows["obstacles"]] = rows.ravel()
    # Bound multipliers: only the steering has finite bounds that can be active (tf's lower
    # bound of 0.01 s is not).
    steering = coarse.layout.part(lam_x_c, "steering")
    lam_x = fine.layout.pack(
        steering=node_ratio * _along(steering, nodes_c, nodes_f)
    )
    return lam_x, lam_g
