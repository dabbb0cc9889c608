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

and CasADi differentiates only the rest of the NLP, which couples no two vehicles.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.sparse import csc_matrix

from collocation_planner.transcriptions.layout import ProblemShape

__all__ = ["incidence", "nlp_derivatives"]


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


def nlp_derivatives(
    nlp: dict[str, ca.SX], rows: slice, e_x: ca.DM, e_y: ca.DM, mask: ca.SX
) -> dict[str, ca.Function]:
    """The ``jac_g`` and ``hess_lag`` functions Ipopt's nlpsol takes as options, for the NLP
    ``nlp`` (x, p, f, g) whose g ``rows`` are the separation rows ``mask * (|E p|^2 - d^2)``
    (``mask``: their mask parameters, (len(rows), 1))."""
    z, p, f, g = nlp["x"], nlp["p"], nlp["f"], nlp["g"]
    count = g.numel()
    rest = np.r_[0:rows.start, rows.stop:count].tolist()
    g_rest = g[rest]
    dx, dy = ca.mtimes(e_x, z), ca.mtimes(e_y, z)
    jacobian_rest = ca.jacobian(g_rest, z)
    jacobian_separation = (ca.mtimes(ca.diag(2 * mask * dx), e_x)
                           + ca.mtimes(ca.diag(2 * mask * dy), e_y))
    before = rows.start
    jacobian = ca.vertcat(jacobian_rest[:before, :], jacobian_separation,
                          jacobian_rest[before:, :])
    lam_f = ca.SX.sym("lam_f")
    lam_g = ca.SX.sym("lam_g", count)
    lagrangian_rest = lam_f * f + ca.dot(lam_g[rest], g_rest)
    hessian_rest, _ = ca.hessian(lagrangian_rest, z)
    weight = ca.diag(2 * mask * lam_g[rows.start:rows.stop])
    hessian = hessian_rest + (ca.mtimes([e_x.T, weight, e_x])
                              + ca.mtimes([e_y.T, weight, e_y]))
    return {
        "jac_g": ca.Function("nlp_jac_g", [z, p], [g, jacobian], ["x", "p"],
                             ["g", "jac_g_x"]),
        "hess_lag": ca.Function("nlp_hess_l", [z, p, lam_f, lam_g], [ca.triu(hessian)],
                                ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
    }
