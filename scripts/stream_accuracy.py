"""How well a steering stream carries a Radau plan's steering (issue #13): the seed scenario
planned with Radau at d = 2..9 (about 49 state points), each plan's steering sent through
candidate encodings and replayed, against the replay of the exact Lagrange polynomials.

    python scripts/stream_accuracy.py      (about 15 s; prints a Markdown table)

Encodings: the state-point values linear in between (what the simulator did with any
stream); the polynomials sampled 8 times per interval, linear in between; positions and
rates with cubic Hermite in between; the published stream (positions, rates and
accelerations, quintic in between; jumps blended over JUMP_WIDTH). Numbers: the largest
distance [m] between the replayed paths, both vehicles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from collocation_planner.problem.collocation_method import CollocationMethod
from collocation_planner.problem.scenario import load_scenario
from collocation_planner.simulation.replay import integrate_pieces
from collocation_planner.solve.planner import Planner
from collocation_planner.transcriptions.radau.points import radau_points
from collocation_planner.transcriptions.steering_stream import SteeringStream

SEED = Path(__file__).resolve().parents[1] / "config" / "seed_scenario.yaml"
SIZES = ((2, 24), (3, 16), (4, 12), (5, 10), (6, 8), (7, 7), (9, 5))


def exact_pieces(t: np.ndarray, values: np.ndarray, degree: int) -> list:
    vandermonde = np.vander(radau_points(degree), degree, increasing=True)
    pieces = []
    for k in range((t.size - 1) // degree):
        t0, t1 = t[k * degree], t[(k + 1) * degree]
        c = np.linalg.solve(vandermonde, values[:, k * degree + 1 : (k + 1) * degree + 1].T)
        pieces.append((float(t0), float(t1), lambda time, c=c, t0=t0, span=t1 - t0:
                       np.polynomial.polynomial.polyval((time - t0) / span, c)))
    return pieces


def cubic_pieces(stream: SteeringStream) -> list:
    t, p, v = stream.times, stream.positions, stream.rates
    pieces = []
    for i in range(t.size - 1):
        h = t[i + 1] - t[i]
        p0, p1, v0, v1 = p[:, i], p[:, i + 1], v[:, i] * h, v[:, i + 1] * h
        c = np.array([p0, v0, 3 * (p1 - p0) - 2 * v0 - v1, 2 * (p0 - p1) + v0 + v1])
        pieces.append((float(t[i]), float(t[i + 1]), lambda time, c=c, t0=t[i], h=h:
                       np.polynomial.polynomial.polyval((time - t0) / h, c)))
    return pieces


def dense_linear(t: np.ndarray, values: np.ndarray, degree: int, per_interval: int) -> list:
    fine = np.unique(np.concatenate([np.linspace(a, b, per_interval + 1)
                                     for a, b in zip(t[:-1], t[1:])]))
    # Each segment's polynomial, the jump at a join carried a millisecond after it.
    joins = t[::degree][1:-1]
    fine = np.sort(np.concatenate([fine, joins + 1e-3]))
    exact = exact_pieces(t, values, degree)
    starts = np.array([a for a, _, _ in exact])
    which = np.clip(np.searchsorted(starts, fine, side="left") - 1, 0, len(exact) - 1)
    samples = np.stack([exact[k][2](time) for k, time in zip(which, fine)], axis=-1)
    return SteeringStream(fine, samples).pieces()


def main() -> None:
    scenario = load_scenario(SEED)
    print("| d | K | points | linear at points | linear, 8 per interval | cubic (pos+vel) "
          "| quintic (published) | plan deviation |")
    print("|---|---|---|---|---|---|---|---|")
    for degree, segments in SIZES:
        result = Planner(method=CollocationMethod("radau", segments, degree)).plan(scenario)
        plans = result.vehicles
        t = plans[0].t
        values = np.array([plan.steering for plan in plans])
        times = plans[0].dense_times(20)
        stream = plans[0].steering_rule.stream(t, values)

        def gap(pieces: list, reference: tuple, times: np.ndarray = times) -> float:
            x, y, _ = integrate_pieces(scenario.starts, pieces, scenario.vehicle, times)
            return float(np.hypot(x - reference[0], y - reference[1]).max())

        reference = integrate_pieces(scenario.starts, exact_pieces(t, values, degree),
                                     scenario.vehicle, times)
        row = [gap(SteeringStream(t, values).pieces(), reference),
               gap(dense_linear(t, values, degree, 8), reference),
               gap(cubic_pieces(stream), reference), gap(stream.pieces(), reference)]
        print(f"| {degree} | {segments} | {stream.times.size} | "
              + " | ".join(f"{g:.1e}" for g in row)
              + f" | {result.checks.max_plan_deviation:.1e} |", flush=True)


if __name__ == "__main__":
    main()
