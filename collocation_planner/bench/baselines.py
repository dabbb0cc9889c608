"""Baselines for the speed benchmark (issue #4): the same Hermite-Simpson NLP, solved the way a
newcomer would solve it.

* :func:`textbook_opti_plan` is what a new user writes from CasADi's ``Opti`` examples: an MX
  ``Opti`` stack, the states of every node (node 0 included, pinned by an equality
  constraint), one ``subject_to`` per node and interval in Python loops, Ipopt with its
  default options and the straight-line initial guess.
* :func:`slsqp_plan` hands the core's own NLP (:class:`~.transcription.Transcription`) to
  SciPy's SLSQP with exact first derivatives from CasADi, as a MATLAB ``fmincon`` user would.

:func:`slsqp_plan` solves exactly the NLP the planner builds. The textbook formulation writes
the same problem by hand: the same variables up to node 0, the same defects with the cubic's
midpoint, obstacle clearance (d >= R) and separation at nodes 1..N-1 and at the interval
midpoints, the goal circle at the end and the same cost; where the core refines its rows
(e.g. a tighter obstacle radius between clearance points) the optima differ slightly. Both
baselines solve once from the straight line, without the planner's route guess and
simulation-verified margins, and both have a wall-clock cap so that large N cannot run for
ever; a capped run reports ``capped = True``.

These are measuring sticks for the benchmark, not planners: they take the scenario's
``obstacle_margin`` into account but not ``separation_release_radius`` (it must be 0).
"""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np
from scipy.optimize import minimize

from collocation_planner.guesses.initial import straight_guess
from collocation_planner.problem.scenario import Scenario
from collocation_planner.solve.active_set import initial_world
from collocation_planner.solve.refinement import guess_point
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.layout import problem_shape

__all__ = ["DEFAULT_CAP_S", "slsqp_plan", "textbook_opti_plan"]

#: Default wall-clock cap of one baseline solve [s].
DEFAULT_CAP_S = 300.0

#: Keeps 1 / d^2 finite when two vehicles share a point [m^2] (as the core's penalty).
_PENALTY_EPSILON = 1e-6


def _require_supported(scenario: Scenario) -> None:
    if scenario.separation_release_radius > 0.0:
        raise ValueError(
            "the baselines enforce the separation everywhere: "
            "separation_release_radius must be 0"
        )
    if scenario.vehicle.mixed or any(o.moving for o in scenario.obstacles):
        raise ValueError("the baselines plan uniform fleets around standing obstacles")


def _obstacle_radii(scenario: Scenario) -> list[float]:
    return [o.radius + scenario.obstacle_margin for o in scenario.obstacles]


# ---------------------------------------------------------------------------------------------
# Textbook CasADi Opti
# ---------------------------------------------------------------------------------------------


def textbook_opti_plan(scenario: Scenario, max_time_s: float = DEFAULT_CAP_S) -> dict:
    """Solve ``scenario`` as CasADi's ``Opti`` examples teach, and time it.

    Args:
        scenario: the problem (N = ``scenario.nodes``).
        max_time_s: Ipopt's ``max_wall_time`` [s], the only option besides printing. It caps
            Ipopt's iterations; ``opti.solve`` first builds the solver (derivatives through
            MX), which comes on top and takes minutes at N = 257.

    Returns:
        ``final_time`` [s] (of the last iterate if the solve failed), ``success`` (Ipopt
        converged), ``iterations``, ``build_s`` (everything before ``opti.solve``: variables,
        constraints, cost, guess), ``solve_s`` (``opti.solve``, which also creates the Ipopt
        instance), ``total_s``, ``status`` (Ipopt's return status), ``capped``, ``cap_s``.
    """
    _require_supported(scenario)
    started = time.perf_counter()
    n = scenario.nodes
    speed, wheelbase = scenario.vehicle.speed, scenario.vehicle.wheelbase
    goal = scenario.goal
    radii = _obstacle_radii(scenario)
    w = scenario.weights

    def f(x: ca.MX, u: ca.MX) -> ca.MX:
        return ca.vertcat(
            speed * ca.cos(u) * ca.cos(x[2]),
            speed * ca.cos(u) * ca.sin(x[2]),
            speed / wheelbase * ca.sin(u),
        )

    opti = ca.Opti()
    T = opti.variable()
    X = [opti.variable(3, n) for _ in scenario.starts]
    U = [opti.variable(1, n) for _ in scenario.starts]
    h = T / (n - 1)

    # Positions where clearances hold: nodes 1..N-1 and the midpoint of every interval.
    points: list[list[tuple[ca.MX, ca.MX]]] = []
    for v, start in enumerate(scenario.starts):
        opti.subject_to(X[v][:, 0] == ca.DM([start.x, start.y, start.yaw]))
        vehicle_points = []
        for k in range(n - 1):
            x_k, x_next = X[v][:, k], X[v][:, k + 1]
            u_k, u_next = U[v][:, k], U[v][:, k + 1]
            f_k, f_next = f(x_k, u_k), f(x_next, u_next)
            x_mid = 0.5 * (x_k + x_next) + h / 8 * (f_k - f_next)
            u_mid = 0.5 * (u_k + u_next)
            opti.subject_to(x_next - x_k == h / 6 * (f_k + 4 * f(x_mid, u_mid) + f_next))
            vehicle_points.append((x_next[0], x_next[1]))
            vehicle_points.append((x_mid[0], x_mid[1]))
        points.append(vehicle_points)
        max_steering = scenario.vehicle.max_steering
        opti.subject_to(opti.bounded(-max_steering, U[v], max_steering))
        final_gap2 = (X[v][0, -1] - goal.x) ** 2 + (X[v][1, -1] - goal.y) ** 2
        opti.subject_to(final_gap2 <= goal.radius**2)
    opti.subject_to(T >= 1e-2)

    penalty = 0
    for vehicle_points in points:
        for (px, py) in vehicle_points:
            for obstacle, radius in zip(scenario.obstacles, radii):
                d2 = (px - obstacle.x) ** 2 + (py - obstacle.y) ** 2
                opti.subject_to(d2 >= radius**2)
                if w.penalty > 0:
                    penalty += ca.fmax(0, 1 / d2 - 1 / radius**2)
    d_min2 = scenario.min_separation**2
    for a in range(len(points)):
        for b in range(a + 1, len(points)):
            for (ax, ay), (bx, by) in zip(points[a], points[b]):
                d2 = (ax - bx) ** 2 + (ay - by) ** 2
                opti.subject_to(d2 >= d_min2)
                if w.penalty > 0:
                    penalty += ca.fmax(
                        0, 1 / (d2 + _PENALTY_EPSILON) - 1 / (d_min2 + _PENALTY_EPSILON)
                    )

    cost = w.time * T
    for v in range(len(X)):
        cost += w.goal * ((X[v][0, -1] - goal.x) ** 2 + (X[v][1, -1] - goal.y) ** 2)
        cost += w.control * ca.sumsqr(U[v][:, 1:] - U[v][:, :-1])
    opti.minimize(cost + w.penalty * penalty)

    guess = straight_guess(scenario)
    opti.set_initial(T, guess.final_time)
    for v in range(len(X)):
        opti.set_initial(X[v], np.vstack([guess.x[v], guess.y[v], guess.yaw[v]]))
        opti.set_initial(U[v], guess.steering[v : v + 1])
    opti.solver(
        "ipopt",
        {"print_time": False},
        {"print_level": 0, "sb": "yes", "max_wall_time": float(max_time_s)},
    )
    built = time.perf_counter()

    try:
        solution = opti.solve()
        final_time = float(solution.value(T))
    except RuntimeError:  # Opti raises when Ipopt does not converge; the iterate is in debug
        final_time = float(opti.debug.value(T))
    solved = time.perf_counter()
    stats = opti.stats()
    status = str(stats.get("return_status", "unknown"))
    return {
        "final_time": final_time,
        "success": bool(stats.get("success", False)),
        "iterations": int(stats.get("iter_count", 0)),
        "build_s": built - started,
        "solve_s": solved - built,
        "total_s": solved - started,
        "status": status,
        "capped": status == "Maximum_WallTime_Exceeded",
        "cap_s": float(max_time_s),
    }


# ---------------------------------------------------------------------------------------------
# SciPy SLSQP on the core's NLP
# ---------------------------------------------------------------------------------------------


class _Capped(Exception):
    """The wall-clock cap passed during an SLSQP evaluation."""


def slsqp_plan(
    scenario: Scenario, max_time_s: float = DEFAULT_CAP_S, max_iterations: int = 3000,
    tolerance: float = 1e-8,
) -> dict:
    """Solve the core's NLP for ``scenario`` with SciPy's SLSQP, exact first derivatives.

    The NLP is the one :class:`~.planner.Planner` builds for ``scenario``
    (:func:`~.layout.problem_shape`), with the world parameters the planner uses before any
    verification margin (:func:`~.active_set.initial_world`). The objective, its gradient,
    the constraints and their (dense) Jacobian are CasADi's exact derivatives
    (:meth:`~.transcription.Transcription.objective_and_gradient`,
    :meth:`~.transcription.Transcription.constraints_and_jacobian`); the Hessian is SLSQP's own
    BFGS update. Rows with ``lbg == ubg`` are equalities, the others become
    ``g - lbg >= 0`` and ``ubg - g >= 0``.

    Args:
        scenario: the problem (N = ``scenario.nodes``).
        max_time_s: wall-clock cap [s], checked at every function evaluation; a capped run
            returns the last iterate SLSQP accepted.
        max_iterations: SLSQP's ``maxiter``.
        tolerance: SLSQP's ``ftol``.

    Returns:
        ``final_time`` [s], ``success`` (SLSQP converged), ``iterations``, ``build_s``
        (building the NLP and its functions), ``solve_s``, ``total_s``, ``status`` (SLSQP's
        message or "capped at X s"), ``capped``, ``cap_s``, ``max_violation`` (largest
        constraint violation of the returned point).
    """
    _require_supported(scenario)
    started = time.perf_counter()
    # The very NLP the planner builds for this scenario, in the world it solves first.
    transcription = Transcription(problem_shape(scenario))
    z0 = guess_point(scenario, transcription, straight_guess(scenario))
    p = transcription.pack(initial_world(scenario, transcription, z0))
    lbg, ubg = transcription.lbg, transcription.ubg
    equal = lbg == ubg
    lower = ~equal & np.isfinite(lbg)
    upper = ~equal & np.isfinite(ubg)
    lbx, ubx = transcription.bounds(scenario.per_vehicle("max_steering"))
    bounds = [
        (lo if math.isfinite(lo) else None, hi if math.isfinite(hi) else None)
        for lo, hi in zip(lbx, ubx)
    ]
    z0 = np.clip(z0, lbx, ubx)
    built = time.perf_counter()
    deadline = built + max_time_s

    def check_time() -> None:
        if time.perf_counter() > deadline:
            raise _Capped

    # SLSQP asks for f and grad f (g and jac g) at the same points: evaluate each pair once.
    cache: dict[str, tuple[bytes, tuple]] = {}

    def evaluate(kind: str, z: np.ndarray) -> tuple:
        check_time()
        key = z.tobytes()
        if kind not in cache or cache[kind][0] != key:
            if kind == "f":
                pair = transcription.objective_and_gradient(z, p)
            else:
                pair = transcription.constraints_and_jacobian(z, p)
            cache[kind] = (key, pair)
        return cache[kind][1]

    constraints = [
        {
            "type": "eq",
            "fun": lambda z: evaluate("g", z)[0][equal] - lbg[equal],
            "jac": lambda z: evaluate("g", z)[1][equal],
        },
        {
            "type": "ineq",
            "fun": lambda z: np.concatenate(
                [evaluate("g", z)[0][lower] - lbg[lower], ubg[upper] - evaluate("g", z)[0][upper]]
            ),
            "jac": lambda z: np.vstack(
                [evaluate("g", z)[1][lower], -evaluate("g", z)[1][upper]]
            ),
        },
    ]
    accepted = {"z": z0, "iterations": 0}

    def on_iteration(z: np.ndarray) -> None:
        accepted["z"] = np.array(z, copy=True)
        accepted["iterations"] += 1
        check_time()

    capped = False
    try:
        result = minimize(
            lambda z: evaluate("f", z)[0],
            z0,
            jac=lambda z: evaluate("f", z)[1],
            method="SLSQP",
            bounds=bounds,
            constraints=constraints,
            callback=on_iteration,
            options={"maxiter": max_iterations, "ftol": tolerance},
        )
        z, success, iterations = result.x, bool(result.success), int(result.nit)
        status = str(result.message)
    except _Capped:
        capped = True
        z, success, iterations = accepted["z"], False, accepted["iterations"]
        status = f"capped at {max_time_s:g} s"
    solved = time.perf_counter()
    g = transcription.constraints(z, p)
    violation = float(np.max(np.maximum(lbg - g, 0.0) + np.maximum(g - ubg, 0.0), initial=0.0))
    return {
        "final_time": float(z[transcription.layout.tf][0]),
        "success": success,
        "iterations": iterations,
        "build_s": built - started,
        "solve_s": solved - built,
        "total_s": solved - started,
        "status": status,
        "capped": capped,
        "cap_s": float(max_time_s),
        "max_violation": violation,
    }
