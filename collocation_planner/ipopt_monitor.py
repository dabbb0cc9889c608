"""The Ipopt iteration callback through which a plan reports progress and is stopped."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

__all__ = ["FEASIBLE", "IterationMonitor"]

#: An iterate violating no constraint by more than this (m, rad, m^2) is kept as the solve's
#: fallback: a far goal's fine solve can pass a feasible, near-optimal point and then wander
#: off for a thousand iterations (docs/performance.md, "Far goals").
FEASIBLE = 1e-6


class IterationMonitor(ca.Callback):
    """Ipopt iteration callback: reports (iteration, objective, infeasibility) and lets the
    caller stop the solve (cancel, time limit) by returning True."""

    def __init__(
        self, nx: int, ng: int, np_: int, lbg: np.ndarray, ubg: np.ndarray,
        on_iteration: Callable[[int, float, float], bool],
    ) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self._lbg, self._ubg = lbg, ubg
        self.on_iteration = on_iteration
        self.iteration = 0
        #: (objective, x, lam_x, lam_g) of the cheapest iterate of the current solve whose
        #: largest violation was at most :data:`FEASIBLE`; reset with ``iteration``.
        self.feasible: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self.construct("iteration_monitor", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        size = self._sizes.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(size, 1) if size else ca.Sparsity(0, 0)

    def eval(self, arg: list) -> list:
        g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
        infeasibility = float(
            np.max(np.maximum(self._lbg - g, 0.0) + np.maximum(g - self._ubg, 0.0), initial=0.0)
        )
        objective = float(arg[ca.nlpsol_out().index("f")])
        if infeasibility <= FEASIBLE and (self.feasible is None or objective < self.feasible[0]):
            names = ca.nlpsol_out()
            self.feasible = (objective, *(np.asarray(arg[names.index(n)]).ravel().copy()
                                          for n in ("x", "lam_x", "lam_g")))
        stop = self.on_iteration(self.iteration, objective, infeasibility)
        self.iteration += 1
        return [1 if stop else 0]
