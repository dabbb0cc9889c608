"""Radau IIA collocation on one segment: points, Lagrange interpolation and differentiation.

Everything is in normalised segment time ``s`` in [0, 1]. The state polynomial of degree d
interpolates the segment start (s = 0) and the d Radau IIA points ``c_1 < ... < c_d = 1``
(the roots of P_d - P_d-1 mapped from [-1, 1]); the steering polynomial of degree d - 1
interpolates the d Radau points only, as the collocation equations see the steering there
and nowhere else. The collocation equations of a segment of length h [s] are
``D @ q = h f(q(c_i), u(c_i))`` with :func:`differentiation_matrix` D; the method has stage
order d (the defect of an exact smooth motion is O(h^(d+1))) and order 2d - 1 at the segment
ends.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numpy.polynomial import legendre

__all__ = [
    "differentiation_matrix",
    "interpolation_matrix",
    "lagrange_basis",
    "radau_points",
    "state_points",
]


@cache
def _radau_points(degree: int) -> tuple[float, ...]:
    if degree < 1:
        raise ValueError(f"Radau degree must be >= 1, not {degree}")
    coefficients = np.zeros(degree + 1)
    coefficients[degree], coefficients[degree - 1] = 1.0, -1.0
    roots = np.sort(np.real(legendre.legroots(coefficients)))
    points = 0.5 * (roots + 1.0)
    points[-1] = 1.0  # the root at x = 1 is exact; keep it bit-exact for continuity
    return tuple(float(p) for p in points)


def radau_points(degree: int) -> np.ndarray:
    """The d Radau IIA points in (0, 1], increasing, the last exactly 1."""
    return np.array(_radau_points(degree))


def state_points(degree: int) -> np.ndarray:
    """The d + 1 interpolation points of the state polynomial: 0 and the Radau points."""
    return np.concatenate([[0.0], radau_points(degree)])


def lagrange_basis(nodes: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(len(s), len(nodes)) values at ``s`` of the Lagrange basis polynomials of ``nodes``."""
    nodes = np.asarray(nodes, dtype=float)
    s = np.atleast_1d(np.asarray(s, dtype=float))
    basis = np.ones((s.size, nodes.size))
    for j, node in enumerate(nodes):
        for m, other in enumerate(nodes):
            if m != j:
                basis[:, j] *= (s - other) / (node - other)
    return basis


def interpolation_matrix(degree: int, s: np.ndarray) -> np.ndarray:
    """(len(s), d + 1) matrix taking the state at :func:`state_points` to its polynomial's
    values at ``s``."""
    return lagrange_basis(state_points(degree), s)


@cache
def _differentiation(degree: int) -> tuple[tuple[float, ...], ...]:
    nodes = state_points(degree)
    # Derivative of basis j at node i: sum over m != j of 1/(x_j - x_m) * prod_{l != j, m}.
    size = nodes.size
    matrix = np.zeros((size, size))
    for j in range(size):
        for m in range(size):
            if m == j:
                continue
            term = np.full(size, 1.0 / (nodes[j] - nodes[m]))
            for other in range(size):
                if other not in (j, m):
                    term *= (nodes - nodes[other]) / (nodes[j] - nodes[other])
            matrix[:, j] += term
    return tuple(tuple(row) for row in matrix[1:])


def differentiation_matrix(degree: int) -> np.ndarray:
    """(d, d + 1) matrix taking the state at :func:`state_points` to its polynomial's
    derivative d/ds at the d Radau points."""
    return np.array(_differentiation(degree))
