"""The Ipopt iteration callback through which a plan reports progress and is stopped."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

__all__ = ["IterationMonitor"]


class IterationMonitor(ca.Callback):
    """Ipopt iteration callback: reports (iteration, objective, infeasibility) and lets the
    caller stop the solve (cancel, time limit) by returning True.

    It also keeps the cheapest iterate violating no constraint by more than ``feasible``
    (m, rad, m^2; :attr:`.tuning.Tuning.feasible`) as the solve's fallback: a far goal's
    fine solve can pass a feasible, near-optimal point and then wander off for a thousand
    iterations (docs/performance.md, "Far goals").
    """

    def __init__(
        self, nx: int, ng: int, np_: int, lbg: np.ndarray, ubg: np.ndarray,
        on_iteration: Callable[[int, float, float], bool], feasible: float,
    ) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self._lbg, self._ubg = lbg, ubg
        self.on_iteration = on_iteration
        self._feasible = feasible
        self._index = {name: i for i, name in enumerate(ca.nlpsol_out())}
        self.iteration = 0
        #: (objective, x, lam_x, lam_g) of the cheapest iterate of the current solve whose
        #: largest violation was at most ``feasible``; reset with ``iteration``.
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

    def has_eval_buffer(self) -> bool:
        return True

    def eval_buffer(self, arg: tuple[memoryview, ...], res: tuple[memoryview, ...]) -> int:
        """The iteration's report, read from CasADi's raw buffers: building DMs of Ipopt's
        iterate and arrays of those was two thirds of the hook's time on a fleet (x, g and
        their multipliers are 3600 + 7900 values on 8 vehicles at N = 65)."""
        def values(name: str) -> np.ndarray:
            return np.frombuffer(arg[self._index[name]], dtype=np.float64)

        g = values("g")
        infeasibility = float(
            np.max(np.maximum(self._lbg - g, 0.0) + np.maximum(g - self._ubg, 0.0), initial=0.0)
        )
        objective = float(values("f")[0])
        if infeasibility <= self._feasible and (
                self.feasible is None or objective < self.feasible[0]):
            # The buffers are Ipopt's own, reused after this call: keep copies.
            self.feasible = (objective, *(values(n).copy() for n in ("x", "lam_x", "lam_g")))
        stop = self.on_iteration(self.iteration, objective, infeasibility)
        self.iteration += 1
        np.frombuffer(res[0], dtype=np.float64)[0] = 1.0 if stop else 0.0
        return 0
