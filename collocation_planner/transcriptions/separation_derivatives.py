"""Closed-form derivatives of a fleet's separation rows, for the NLP's Jacobian and Hessian.

A fleet's separation rows sit at the nodes (:attr:`~.layout.ProblemShape.separation_at_nodes`),
where each is ``mask (dx^2 + dy^2 - d_min^2)`` of two vehicles' node positions, themselves
decision variables. Every vehicle meets every other at every node, so CasADi's generic
sparse AD has to colour a Jacobian and a Hessian whose position blocks are dense across the
fleet, and that was half of a 16-vehicle NLP's build (docs/performance.md, "Fleets: the
separation rows' derivatives"). In closed form they are two constant incidence matrices:
with ``E`` the rows' +1 / -1 selection of the pair's x (or y) coordinates,

    J = diag(2 mask dx) E_x + diag(2 mask dy) E_y,
    H = E_x' diag(2 mask lam) E_x + E_y' diag(2 mask lam) E_y,

and CasADi differentiates only the rest of the NLP, which couples no two vehicles but through
the shared tf and the penalty's pair terms.

Where the rest is a sum of one term per vehicle (:class:`VehicleSplit`: no pair penalty, no
rows mixing vehicles), its Jacobian and Hessian are generated once, for a one-vehicle NLP,
and evaluated per vehicle: generating them for the whole fleet took time growing faster than
the fleet, and was most of a large fleet's build (docs/performance.md, "Fleets: derivatives
per vehicle").
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.sparse import csc_matrix

from collocation_planner.transcriptions.layout import ProblemShape

__all__ = ["VehicleSplit", "incidence", "nlp_derivatives"]


def incidence(shape: ProblemShape, flat_index: np.ndarray) -> tuple[ca.DM, ca.DM]:
    """(E_x, E_y) of ``shape``'s separation rows ``flat_index`` (into its pair-major (pairs,
    points) grid, every one at a node: point ``k * stride + stride - 1`` is node ``k + 1``,
    states column ``k``): per row +1 at the first vehicle's x (y) in the decision vector and
    -1 at the second's."""
    points, stride = shape.points, shape.checks_per_interval + 1
    layout = shape.layout
    states_start, vehicles, size = layout.states.start, shape.vehicles, layout.size
    flat_index = np.asarray(flat_index, dtype=int)
    pair = np.array(shape.pairs, dtype=int)[flat_index // points]
    column = (flat_index % points) // stride
    if np.any(flat_index % points % stride != stride - 1):
        raise ValueError("closed-form separation derivatives need every row at a node")
    rows = np.arange(flat_index.size)
    matrices = []
    for axis in (0, 1):
        first = states_start + column * 3 * vehicles + 3 * pair[:, 0] + axis
        second = states_start + column * 3 * vehicles + 3 * pair[:, 1] + axis
        values = np.concatenate([np.ones(rows.size), -np.ones(rows.size)])
        matrices.append(ca.DM(csc_matrix(
            (values, (np.concatenate([rows, rows]), np.concatenate([first, second]))),
            shape=(rows.size, size),
        )))
    return matrices[0], matrices[1]


@dataclass(frozen=True)
class VehicleSplit:
    """A fleet NLP whose rows and cost, but for the separation rows and a term linear in
    shared variables, are one vehicle's NLP per vehicle.

    Attributes:
        vehicle_nlp: the one-vehicle NLP's expressions (x, p, f, g).
        variables: (vehicles, one vehicle's x) where each vehicle's x sits in the fleet's.
        parameters: (vehicles, one vehicle's p) where each vehicle's p sits in the fleet's.
        rows: (vehicles, one vehicle's g) the fleet's g rows of each vehicle's.
    """

    vehicle_nlp: dict[str, ca.SX]
    variables: np.ndarray
    parameters: np.ndarray
    rows: np.ndarray


def nlp_derivatives(
    nlp: dict[str, ca.SX], rows: slice, e_x: ca.DM, e_y: ca.DM, mask: ca.SX,
    split: VehicleSplit | None = None, constraints: ca.Function | None = None,
) -> dict[str, ca.Function]:
    """The ``jac_g`` and ``hess_lag`` functions Ipopt's nlpsol takes as options, for the NLP
    ``nlp`` (x, p, f, g) whose g ``rows`` are the separation rows ``mask * (|E p|^2 - d^2)``
    (``mask``: their mask parameters, (len(rows), 1)); the rest of it differentiated per
    vehicle with a ``split``, whose ``jac_g`` evaluates g by ``constraints`` ((x, p) -> g,
    the transcription's own; built here without one)."""
    z, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
    count = g.numel()
    dx, dy = ca.mtimes(e_x, z), ca.mtimes(e_y, z)
    jacobian_separation = (ca.mtimes(ca.diag(2 * mask * dx), e_x)
                           + ca.mtimes(ca.diag(2 * mask * dy), e_y))
    lam_g = ca.SX.sym("lam_g", count)
    weight = ca.diag(2 * mask * lam_g[rows.start:rows.stop])
    hessian_separation = (ca.mtimes([e_x.T, weight, e_x]) + ca.mtimes([e_y.T, weight, e_y]))
    if split is not None:
        return _split_derivatives(nlp, rows, jacobian_separation, hessian_separation, lam_g,
                                  split, constraints)
    rest = np.r_[0:rows.start, rows.stop:count].tolist()
    g_rest = g[rest]
    jacobian_rest = ca.jacobian(g_rest, z)
    before = rows.start
    jacobian = ca.vertcat(jacobian_rest[:before, :], jacobian_separation,
                          jacobian_rest[before:, :])
    lam_f = ca.SX.sym("lam_f")
    lagrangian_rest = lam_f * f + ca.dot(lam_g[rest], g_rest)
    hessian_rest, _ = ca.hessian(lagrangian_rest, z)
    hessian = hessian_rest + hessian_separation
    return {
        "jac_g": ca.Function("nlp_jac_g", [z, p], [g, jacobian], ["x", "p"],
                             ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [z, p, lam_f, lam_g], [ca.triu(hessian)],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }


def _split_derivatives(
    nlp: dict[str, ca.SX], rows: slice, jacobian_separation: ca.SX,
    hessian_separation: ca.SX, lam_g: ca.SX, split: VehicleSplit,
    constraints: ca.Function | None = None,
) -> dict[str, ca.Function]:
    """:func:`nlp_derivatives` with the rest generated for one vehicle (``split``) and
    evaluated for each, as MX functions around the one-vehicle SX ones."""
    z, p, g = nlp["x"], nlp["p"], nlp["g"]
    one = split.vehicle_nlp
    one_lam_f, one_lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", one["g"].numel())
    one_hessian, _ = ca.hessian(one_lam_f * one["f"] + ca.dot(one_lam_g, one["g"]), one["x"])
    vehicle_jacobian = ca.Function("vehicle_jac_g", [one["x"], one["p"]],
                                   [ca.jacobian(one["g"], one["x"])])
    vehicle_hessian = ca.Function("vehicle_hess_l", [one["x"], one["p"], one_lam_f, one_lam_g],
                                  [one_hessian])
    separation_jacobian = ca.Function("separation_jac_g", [z, p], [jacobian_separation])
    separation_hessian = ca.Function("separation_hess_l", [z, p, lam_g], [hessian_separation])
    if constraints is None:
        constraints = ca.Function("g", [z, p], [g])
    vehicles = split.variables.shape[0]
    x, q = ca.MX.sym("x", z.numel()), ca.MX.sym("p", p.numel())
    mx_lam_f, mx_lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())

    def per_vehicle(symbol: ca.MX, index: np.ndarray) -> ca.MX:
        return ca.reshape(symbol[index.ravel().tolist()], index.shape[1], vehicles)

    xs, qs = per_vehicle(x, split.variables), per_vehicle(q, split.parameters)
    jacobians = vehicle_jacobian.map(vehicles)(xs, qs)
    hessians = vehicle_hessian.map(vehicles)(xs, qs, mx_lam_f, per_vehicle(mx_lam_g, split.rows))
    separation_rows = ca.vertcat(ca.MX(rows.start, z.numel()), separation_jacobian(x, q),
                                 ca.MX(g.numel() - rows.stop, z.numel()))
    jacobian = _scattered(jacobians, vehicle_jacobian.sparsity_out(0), split.rows,
                          split.variables, (g.numel(), z.numel())) + separation_rows
    hessian = (_scattered(hessians, vehicle_hessian.sparsity_out(0), split.variables,
                          split.variables, (z.numel(), z.numel()), upper=True)
               + ca.triu(separation_hessian(x, q, mx_lam_g)))
    return {
        "jac_g": ca.Function("nlp_jac_g", [x, q], [constraints(x, q), jacobian], ["x", "p"],
                             ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [x, q, mx_lam_f, mx_lam_g], [hessian],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }


def _scattered(
    blocks: ca.MX, block: ca.Sparsity, row_index: np.ndarray, column_index: np.ndarray,
    size: tuple[int, int], upper: bool = False,
) -> ca.MX:
    """The (size) matrix that is the sum over vehicles v of the v-th ``block``-sparse matrix
    of ``blocks`` (their horizontal concatenation) placed at rows ``row_index[v]`` and
    columns ``column_index[v]``; with ``upper`` only its upper triangle (each entry of a
    symmetric block then comes from whichever of its two places lands there)."""
    vehicles = row_index.shape[0]
    block_rows, block_columns = block.get_triplet()
    block_rows, block_columns = np.array(block_rows), np.array(block_columns)
    rows = row_index[:, block_rows].ravel()
    columns = column_index[:, block_columns].ravel()
    source = np.arange(vehicles * block.nnz())
    if upper:
        keep = rows <= columns
        rows, columns, source = rows[keep], columns[keep], source[keep]
    # Each entry's place among the pattern's nonzeros (column-major, as CasADi stores them):
    # duplicates (a shared variable's entries, one per vehicle) add up.
    keys, places = np.unique(columns * size[0] + rows, return_inverse=True)
    pattern = ca.Sparsity.triplet(size[0], size[1], (keys % size[0]).tolist(),
                                  (keys // size[0]).tolist())
    # One 1 per kept source column, at its place, built from its compressed columns: CasADi
    # converts a scipy matrix of this size slowly.
    kept = np.zeros(vehicles * block.nnz(), dtype=int)
    kept[source] = 1
    gather = ca.DM(ca.Sparsity(pattern.nnz(), kept.size,
                               np.concatenate([[0], np.cumsum(kept)]).tolist(), places.tolist()),
                   np.ones(source.size))
    return ca.MX(pattern, ca.mtimes(gather, blocks.nz[:]))
