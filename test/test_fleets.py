"""Fleets (issue #11): the prioritised guess and the 8-vehicle plan, verified densely."""

import collections
import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

from collocation_planner.bench.fleet import fleet_family
from collocation_planner.bench.speed import moved_starts
from collocation_planner.bench.worlds import world
from collocation_planner.guesses.fleet import (
    assign_slots,
    goal_slots,
    prioritised_guess,
    slot_targets,
)
from collocation_planner.problem.scenario import load_scenario
from collocation_planner.problem.tuning import Tuning
from collocation_planner.simulation.replay import simulate_plan
from collocation_planner.solve.active_set import initial_world
from collocation_planner.solve.continuation import (
    continues,
    fleet_margins,
    screen_proximal_weight,
    tie_broken,
    warm_proximal_weight,
)
from collocation_planner.solve.planner import Planner
from collocation_planner.solve.refinement import guess_point
from collocation_planner.solve.screening import guesses, has_fallback
from collocation_planner.transcriptions.layout import parameter_sizes, problem_shape
from collocation_planner.transcriptions.nlp_cache import NlpCache

TUNING = Tuning()
COARSE_NODES = TUNING.coarse_nodes

CONFIG = Path(__file__).resolve().parent.parent / "config"


@pytest.fixture(scope="module")
def eight():
    return load_scenario(CONFIG / "fleet8_scenario.yaml")


@pytest.mark.parametrize("name", ["fleet8_scenario.yaml", "fleet16_scenario.yaml"])
def test_goal_slots_are_apart_inside_the_goal_and_clear_of_obstacles(name):
    s = load_scenario(CONFIG / name)
    slots = goal_slots(s)
    assert slots is not None and len(slots) == s.vehicle_count
    gaps = [np.hypot(*(a - b)) for a, b in itertools.combinations(slots, 2)]
    assert min(gaps) > s.min_separation
    assert np.all(np.hypot(slots[:, 0] - s.goal.x, slots[:, 1] - s.goal.y) < s.goal.radius)
    for o in s.obstacles:
        assert np.all(np.hypot(slots[:, 0] - o.x, slots[:, 1] - o.y) > o.radius)


def test_the_prioritised_guess_ends_every_vehicle_in_its_own_slot(eight):
    guess = prioritised_guess(eight, 17)
    assert guess is not None and guess.label == "prioritised"
    ends = np.column_stack([guess.x[:, -1], guess.y[:, -1]])
    gaps = [np.hypot(*(a - b)) for a, b in itertools.combinations(ends, 2)]
    assert min(gaps) > eight.min_separation
    assert np.allclose(guess.x[:, 0], [p.x for p in eight.starts])
    assert np.allclose(guess.yaw[:, 0], [p.yaw for p in eight.starts])


def test_a_prioritised_guess_asked_for_again_is_the_same_and_its_own(eight):
    """A plan asks for the same guess more than once (its screen, its watched rows): each
    caller gets equal values in arrays of its own, so one that edits its guess cannot
    change another's."""
    first = prioritised_guess(eight, 17)
    second = prioritised_guess(eight, 17)
    for name in ("x", "y", "yaw", "steering"):
        assert np.array_equal(getattr(first, name), getattr(second, name))
        assert not np.shares_memory(getattr(first, name), getattr(second, name))
    first.x[:, -1] += 100.0
    assert np.array_equal(prioritised_guess(eight, 17).x, second.x)


@pytest.mark.parametrize("far_seed", [37, 2, 16])
def test_a_far_fleets_route_and_straight_guesses_end_each_vehicle_in_its_own_slot(far_seed):
    """On a graded mesh (a far goal of 2-4 vehicles) the route and straight guesses are
    screened, not the prioritised one: they end apart inside the goal, not on its centre."""
    s = world("far", far_seed)
    assert s.vehicle_count == 3
    found = guesses(s, COARSE_NODES, tuning=TUNING, far_goal=True)
    assert [g.label for g in found] == ["route", "straight"]
    for guess in found:
        np.testing.assert_allclose(guess.x[:, 0], [p.x for p in s.starts])
        ends = np.column_stack([guess.x[:, -1], guess.y[:, -1]])
        assert np.all(np.hypot(ends[:, 0] - s.goal.x, ends[:, 1] - s.goal.y) < s.goal.radius)
        gap = min(np.hypot(*(a - b)) for a, b in itertools.combinations(ends, 2))
        assert gap > s.min_separation, (guess.label, gap)
        # Each in the slot the prioritised guess would give it (its centre for straight).
        for end, slot in zip(ends, slot_targets(s, TUNING), strict=True):
            assert np.hypot(end[0] - slot.x, end[1] - slot.y) <= slot.radius + 1e-9
    # Their fallback, and a fleet below slot_guess_vehicles, drive to the goal centre.
    fallback = guesses(s, COARSE_NODES, tuning=TUNING, fallback=True, far_goal=True)[1]
    piled = guesses(s, COARSE_NODES, tuning=dataclasses.replace(TUNING, slot_guess_vehicles=4),
                    far_goal=True)[1]
    for guess in (fallback, piled):
        np.testing.assert_allclose(guess.x[:, -1], s.goal.x)
        np.testing.assert_allclose(guess.y[:, -1], s.goal.y)


@pytest.mark.parametrize("seed", range(1, 7))  # columns, blocks and scattered starts
def test_no_two_vehicles_of_the_guess_would_do_better_with_each_others_slots(seed):
    # The least-squares assignment: for every pair, start offset and slot offset point the
    # same way, so going straight at proportional pace they never meet.
    s = world("fleet", seed)
    starts = np.array([[p.x, p.y] for p in s.starts])
    slots = goal_slots(s)
    ends = slots[assign_slots(starts, slots, s.per_vehicle("speed"))]
    assert len(set(map(tuple, ends))) == s.vehicle_count
    for i, j in itertools.combinations(range(s.vehicle_count), 2):
        assert np.dot(starts[i] - starts[j], ends[i] - ends[j]) >= -1e-9, (i, j)


def test_best_mode_screens_the_prioritised_guess_alone_for_a_fleet(eight):
    four = fleet_family(load_scenario(CONFIG / "fleet16_scenario.yaml"), 4)
    seed = load_scenario(CONFIG / "seed_scenario.yaml")
    one = seed.replace(vehicle_names=seed.vehicle_names[:1], starts=seed.starts[:1])
    for fleet in (eight, four, seed):
        assert [g.label for g in guesses(fleet, 17)] == ["prioritised"]
        # The guesses it stands in for, if its plan fails.
        assert [g.label for g in guesses(fleet, 17, fallback=True)] == ["route", "straight"]
    # A far goal's plan on a graded mesh keeps route and straight below graded_fleet_vehicles
    # (to the goal slots, with those to the goal centre as the fallback), and a lone vehicle
    # has no slots to share.
    assert [g.label for g in guesses(four, 17, far_goal=True)] == ["route", "straight"]
    assert [g.label for g in guesses(four, 17, fallback=True, far_goal=True)] == [
        "route", "straight"]
    assert [g.label for g in guesses(eight, 17, far_goal=True)] == ["prioritised"]
    assert [g.label for g in guesses(one, 17)] == ["route", "straight"]
    assert guesses(one, 17, fallback=True) == []
    assert has_fallback(four, far_goal=True) and has_fallback(eight)
    assert not has_fallback(one)


def test_eight_vehicles_plan_verified_with_separation_along_the_simulated_paths(eight):
    planner = Planner()
    # A fleet's separation rows sit at the nodes only: between them the simulated paths
    # below must still keep the separation (the verification replay re-solves if not).
    assert planner.shape_for(eight).separation_at_nodes
    seen: list = []
    result = planner.plan(eight, progress=seen.append)
    assert result.success, result.message
    # Its iteration budget (250) lives in the fleet benchmark (`bench --fleet`), which
    # measures it with a margin instead of pinning this machine's count here.
    # The fine solve starts with the margins its replay asks for: no verification re-solve.
    assert not any(p.stage == "verification" and p.is_iteration for p in seen)
    # The tie-break does not slow the fleet: 198.60 s measured, to the 0.1 % that a 1e-6 m
    # nudge of the starts may move it.
    assert result.final_time <= 198.6 * 1.001
    assert len({v.final_time for v in result.vehicles}) == 1  # one shared final time
    paths = simulate_plan(eight, result.vehicles)
    for a, b in itertools.combinations(paths, 2):
        assert np.min(np.hypot(a.x - b.x, a.y - b.y)) >= eight.min_separation - 1e-3
    for p in paths:
        assert np.hypot(p.x[-1] - eight.goal.x, p.y[-1] - eight.goal.y) <= eight.goal.radius


def test_the_continuation_gate_takes_sixteen_vehicles_and_leaves_eight_alone(eight):
    # The 16-vehicle plan itself takes minutes (docs/performance.md): here only the gate
    # that keeps fleets of 8 and fewer on their measured path (84 iterations).
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    assert continues(sixteen)
    assert fleet_margins(sixteen)[1] > 0  # separation extra from the start
    assert not continues(eight)
    assert fleet_margins(eight) == (0.0, 0.0, 0.0)
    # With its proximal tie-break on, eight start with their own small margins; sixteen
    # (continued) keeps its own.
    assert fleet_margins(eight, proximal=True) == TUNING.proximal_margins
    assert fleet_margins(sixteen, proximal=True) == fleet_margins(sixteen)
    assert tie_broken(eight) is eight
    # The screen's tie-break: 1.0 for the large fleet, the coarse NLP's own for eight.
    assert screen_proximal_weight(sixteen) == TUNING.fleet_screen_proximal
    assert screen_proximal_weight(eight) is None
    # The gate moves with the tuning.
    assert continues(eight, dataclasses.replace(TUNING, continuation_vehicles=8))


def test_a_continued_fleets_fine_nlp_gets_its_own_proximal_weight(eight):
    # 12 vehicles (the gate's smallest fleet) at N = 35 stand in for 16 at N = 65, whose NLP
    # takes seconds to build: the fine mesh's tie-break is fleet_fine_proximal (16 vehicles:
    # 351 -> 206 iterations, tf 208.70 -> 203.24 s with the screen's weight; see
    # docs/performance.md), 8 vehicles keep proximal_weight (115 iterations).
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    twelve = sixteen.replace(vehicle_names=sixteen.vehicle_names[:12],
                             starts=sixteen.starts[:12], nodes=35)
    assert continues(twelve)
    planner = Planner()
    fine, _ = planner.transcription(planner.shape_for(twelve))
    assert fine.proximal_weight == TUNING.fleet_fine_proximal != TUNING.proximal_weight
    # Its coarse NLP keeps the default: the screen sets fleet_screen_proximal per solve.
    coarse, _ = planner.transcription(planner.shape_for(twelve.replace(nodes=COARSE_NODES)))
    assert coarse.proximal_weight == TUNING.proximal_weight
    built, _ = planner.transcription(planner.shape_for(eight.replace(nodes=35)))
    assert built.proximal_weight == TUNING.proximal_weight


def test_a_large_fleets_nlps_are_ordered_by_metis_unless_the_planner_says_otherwise(eight):
    # METIS costs a 16-vehicle iteration ~16 % less and the four-vehicle plan 25 % more
    # (docs/performance.md, "Fleets: the KKT ordering"); a Planner's own options still win.
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    twelve = sixteen.replace(vehicle_names=sixteen.vehicle_names[:12],
                             starts=sixteen.starts[:12], nodes=COARSE_NODES)
    order = "ipopt.mumps_pivot_order"
    planner = Planner()
    fleet, _ = planner.transcription(planner.shape_for(twelve))
    assert fleet.solver_options[order] == TUNING.fleet_ordering_options[order]
    small, _ = planner.transcription(planner.shape_for(eight.replace(nodes=COARSE_NODES)))
    assert (small.solver_options[order] == TUNING.solver_options[order]
            != TUNING.fleet_ordering_options[order])
    mine = Planner(solver_options={order: 6})
    built, _ = mine.transcription(mine.shape_for(twelve))
    assert built.solver_options[order] == 6


def test_eight_vehicles_replan_warm_after_their_starts_moved(eight):
    # Issue #11's warm replan: every start 0.5 m along its heading, from the cold plan's
    # solution and multipliers, without falling back to a cold plan.
    cold, warm = _cold_then_warm(eight)
    assert warm.iterations <= cold.iterations / 2
    # Issue #11 asks for a fifth of the cold plan's time, a target of the benchmark
    # (bench --fleet): the fleet's warm options take 17 iterations (20 before their loose
    # barrier problems, 25 with WARM_OPTIONS alone), too near any fixed count for a test.


def test_eight_vehicles_replan_warm_after_their_starts_moved_back(eight):
    # Every start 0.3 m back: the filter cut the first steps to a few per cent until the warm
    # cap sent the replan to a cold plan (159 iterations); the fleet's warm options (the
    # earlier watchdog, the loose barrier problems) keep it warm, in 17.
    cold, warm = _cold_then_warm(eight, distance=-0.3)
    assert warm.iterations <= cold.iterations / 2


@pytest.mark.slow
def test_sixteen_vehicles_replan_warm_after_their_starts_moved_back():
    # Every start 0.5 m back: with warm_options alone the first 35 steps barely moved the
    # start's defect, the warm cap sent the replan to a cold plan (139 iterations in all);
    # the fleet's warm options keep it warm, in 27.
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    cold, warm = _cold_then_warm(sixteen, distance=-0.5)
    assert warm.iterations <= cold.iterations / 2


def test_every_fleet_gets_the_proximal_term_and_only_larger_fleets_screen_with_it(eight):
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    seed = load_scenario(CONFIG / "seed_scenario.yaml")
    four = fleet_family(sixteen, 4)
    for fleet in (seed, four, eight, sixteen):
        assert problem_shape(fleet).proximal
        assert "steering_reference" in parameter_sizes(problem_shape(fleet))
    # A vehicle alone fixes tf itself: its path is unique and its NLP has no tie-break.
    alone = seed.replace(vehicle_names=seed.vehicle_names[:1], starts=seed.starts[:1])
    assert not problem_shape(alone).proximal
    assert "steering_reference" not in parameter_sizes(problem_shape(alone))
    # A small fleet to a far goal (a graded fine mesh) keeps its NLP without it, as measured;
    # eight there have it.

    def far(fleet):
        return fleet.replace(goal=dataclasses.replace(fleet.goal, x=fleet.goal.x + 900.0))

    assert problem_shape(far(seed)).mesh and not problem_shape(far(seed)).proximal
    assert problem_shape(far(eight)).mesh and problem_shape(far(eight)).proximal
    # Below tied_fleet_vehicles the screen and the warm replans solve the scenario's own cost
    # (the fine solve keeps its tie-break's margins); from five on the coarse NLP's weight.
    # the coarse NLP's weight, and the gate moves with the tuning.
    assert screen_proximal_weight(seed) == screen_proximal_weight(four) == 0.0
    assert screen_proximal_weight(eight) is None
    assert screen_proximal_weight(
        four, dataclasses.replace(TUNING, tied_fleet_vehicles=4)) is None
    assert warm_proximal_weight(seed) == warm_proximal_weight(four) == 0.0
    assert warm_proximal_weight(eight) == TUNING.warm_proximal_weight
    assert fleet_margins(four, proximal=True) == TUNING.proximal_margins


def test_a_tie_broken_fleet_candidate_that_fails_to_verify_is_solved_again_from_its_start(eight):
    # A fleet's tie-break keeps each verification round near the previous one, so a crossing
    # between the separation's node rows can stay where it is (six of the column once kept
    # 2.247 m of 2.25 through every round). The rule: a tie-broken candidate that fails
    # verification is solved again from the same start with the scenario's own cost. Here
    # it is made to fail: no margins to start from and a single round, so its plan touches
    # the separation and the replay's clearance target rejects it.
    failing = dataclasses.replace(TUNING, proximal_margins=(0.0, 0.0, 0.0), verify_rounds=1)
    six = eight.replace(vehicle_names=eight.vehicle_names[:6], starts=eight.starts[:6])
    seen: list = []
    result = Planner(tuning=failing).plan(six, progress=seen.append)
    fine_solves = [p.candidate for p in seen if p.is_iteration and p.stage == "fine_solve"
                   and p.iteration == 0]
    # The tie-broken one, then the one without it, from the same candidate.
    assert fine_solves[:2] == ["prioritised", "prioritised"], fine_solves
    assert result.success, result.message


def test_six_vehicles_replan_warm_with_the_stiffer_warm_tie_break(eight):
    # Six of the column, starts moved 0.5 m: with the cold stages' proximal weight the warm
    # replan failed verification three rounds running and fell back to a cold plan (149-191
    # iterations); with warm_proximal_weight it stays near the previous plan and verifies.
    six = eight.replace(vehicle_names=eight.vehicle_names[:6], starts=eight.starts[:6])
    cold, warm = _cold_then_warm(six)
    # Warm, verified and no fallback (asserted by the helper), and cheaper than its own
    # world's cold plan (about 30 against 67 measured here).
    assert warm.iterations < cold.iterations


def _cold_then_warm(fleet, distance=0.5):
    """A verified cold plan of ``fleet`` and its verified warm replan from every start moved
    ``distance`` [m] along its heading, without a fallback to a cold plan."""
    planner = Planner()
    cold = planner.plan(fleet)
    assert cold.success, cold.message
    warm = planner.plan(moved_starts(fleet, distance), warm_start=cold)
    assert warm.success, warm.message
    assert warm.initial_guess == "warm"
    return cold, warm


def test_a_fleets_cost_outside_a_solve_is_the_scenarios_own(eight):
    # The proximal tie-break belongs to the solves (each sets its reference and weight): the
    # cost evaluated at the packed parameters is the scenario's, here tf alone (0.765 more
    # when the packed weight was the tie-break's).
    five = eight.replace(vehicle_names=eight.vehicle_names[:5], starts=eight.starts[:5],
                         nodes=17)
    planner = Planner()
    transcription, _ = planner.transcription(planner.shape_for(five))
    assert transcription.shape.proximal
    z = transcription.layout.pack(tf=150.0, states=1.0, steering=0.3, midpoints=1.0)
    p = transcription.pack(initial_world(five, transcription, z))
    assert transcription.objective_and_gradient(z, p)[0] == pytest.approx(150.0)


def test_sixteen_vehicles_coarse_start_is_nearer_feasible_than_the_first_pass_timing():
    # Issue #11: the coarse screen of the 16-vehicle plan crawled for ~40 iterations through
    # the guess's overlaps and start defects (the first-pass timing, and a start that slides
    # along its route while the heading catches up). Re-timed and turning from its heading,
    # the same slots start nearer feasible (measured: separation rows 259 -> 165 m^2,
    # position defects 108 -> 56 m).
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml").replace(nodes=COARSE_NODES)
    planner = Planner(cache=NlpCache(None))
    coarse, _ = planner.transcription(planner.shape_for(sixteen))
    violated: dict[str, dict[str, float]] = {}
    first_pass = dataclasses.replace(TUNING, retimed_vehicles=sixteen.vehicle_count + 1)
    for name, tuning in (("retimed", TUNING), ("first pass", first_pass)):
        guess = prioritised_guess(sixteen, COARSE_NODES, tuning)
        assert guess is not None
        z0 = guess_point(sixteen, coarse, guess)
        totals = violated.setdefault(name, {})
        for amount, kind, _, _ in coarse.violations(
                z0, coarse.pack(initial_world(sixteen, coarse, z0)), guess.final_time):
            totals[kind] = totals.get(kind, 0.0) + amount
    retimed, plain = violated["retimed"], violated["first pass"]
    assert retimed["separation"] < 0.8 * plain["separation"]
    assert retimed["x defect"] + retimed["y defect"] < 0.8 * (plain["x defect"]
                                                              + plain["y defect"])
    # Every vehicle still starts where it is, heading as it does, and ends in its own slot.
    guess = prioritised_guess(sixteen, COARSE_NODES)
    assert np.allclose(guess.x[:, 0], [p.x for p in sixteen.starts])
    assert np.allclose(guess.yaw[:, 0], [p.yaw for p in sixteen.starts])
    ends = np.column_stack([guess.x[:, -1], guess.y[:, -1]])
    assert min(np.hypot(*(a - b)) for a, b in itertools.combinations(ends, 2)) > (
        sixteen.min_separation)


def test_a_large_fleet_watches_only_the_pairs_that_come_near(eight):
    # Issue #11's active set of separation pairs: 16 vehicles keep a node's row for a pair
    # only where the re-timed guess has them within min_separation + pair_watch_margin (a
    # third of the rows; the plan 121 -> 97 iterations, 8.0 -> ~5 s); 8 vehicles keep all.
    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    shape = Planner().shape_for(sixteen)
    watched = np.array(shape.watched_pairs)
    grid = len(shape.pairs) * shape.points
    stride = shape.checks_per_interval + 1
    assert 0 < watched.size < 0.5 * grid / stride
    assert np.all(watched % shape.points % stride == stride - 1)  # node rows only
    guess = prioritised_guess(sixteen)
    reach = sixteen.min_separation + TUNING.pair_watch_margin
    kept = set(watched.tolist())
    for index, (a, b) in enumerate(shape.pairs):
        gaps = np.hypot(guess.x[a, 1:] - guess.x[b, 1:], guess.y[a, 1:] - guess.y[b, 1:])
        rows = index * shape.points + np.arange(shape.nodes - 1) * stride + stride - 1
        assert all((int(r) in kept) == (gap < reach) for r, gap in zip(rows, gaps))
    assert Planner().shape_for(eight).watched_pairs == ()
    # The gate is the tuning's: a fleet below watched_pair_vehicles keeps every row.
    every_row = dataclasses.replace(TUNING, watched_pair_vehicles=sixteen.vehicle_count + 1)
    assert Planner(tuning=every_row).shape_for(sixteen).watched_pairs == ()


@pytest.mark.slow
@pytest.mark.parametrize(("rows_near", "warm_cap"), [(True, None), (True, 1), (False, None)])
def test_a_plan_the_watched_pairs_cannot_verify_watches_the_rows_it_came_near(
    monkeypatch, rows_near, warm_cap,
):
    # An NLP that misses the rows of the three pairs the guess brings nearest lets them
    # overlap. The replay, which checks every pair, rejects that plan; no margin can mend a
    # missing row, so the planner solves it again from where it ended, also watching the
    # rows its own paths come near (13 vehicles at N = 33; from there, or cold if that does
    # not verify). Should that add no row, it plans again with every row. That restart is
    # not a warm replan: a warm cap of one iteration does not send it to a cold plan.
    from collocation_planner.guesses import pair_watch
    from collocation_planner.solve import planner as planner_module

    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    thirteen = sixteen.replace(vehicle_names=sixteen.vehicle_names[:13],
                               starts=sixteen.starts[:13], nodes=33)
    tuning = TUNING if warm_cap is None else dataclasses.replace(TUNING, warm_cap=warm_cap)
    planner = Planner(cache=NlpCache(None), tuning=tuning)
    real = pair_watch._watched.__wrapped__
    checks = planner.shape_for(thirteen).checks_per_interval

    def pair_of(scenario, row):
        return row // ((scenario.nodes - 1) * (checks + 1))

    rows = real(thirteen, checks, planner.tuning)
    counts = collections.Counter(pair_of(thirteen, r) for r in rows)
    nearest = {pair for pair, _ in counts.most_common(3)}
    missing = tuple(r for r in rows if pair_of(thirteen, r) not in nearest)
    monkeypatch.setattr(pair_watch, "_watched", lambda scenario, c, tuning: tuple(
        r for r in real(scenario, c, tuning) if pair_of(scenario, r) not in nearest))
    if not rows_near:
        monkeypatch.setattr(planner_module, "node_rows_near", lambda *args: ())
    assert planner.shape_for(thirteen).watched_pairs == missing
    stages = []
    result = planner.plan(thirteen, progress=lambda p: stages.append(p.stage))
    assert result.success, result.message
    assert result.checks.min_separation >= thirteen.min_separation
    assert result.margins[1] < 0.25 * thirteen.min_separation  # a row, not a margin
    entered = [b for a, b in zip(["start"] + stages, stages) if a != b]
    if rows_near:
        assert set(missing) < set(result.watched_pairs)
        assert result.initial_guess == "prioritised"  # its own candidate, not a user's start
        assert entered.count("route_search") == 1, entered  # verified from where it ended
    else:
        # Two cold plans, the watched one, then this: the second takes the first's coarse
        # screen (the same guess on the same coarse NLP) instead of solving it again.
        assert result.watched_pairs == ()
        assert entered.count("route_search") == 2, entered
        assert entered.count("coarse_screening") == 1, entered


def test_a_large_fleet_with_no_route_fails_as_no_route():
    # The watched pairs come from the fleet's guess, which needs every vehicle's route: an
    # enclosed goal is still the plan's "no_route" answer, not an internal error.
    import math

    from collocation_planner.problem.scenario import Circle

    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    goal = sixteen.goal
    ring = tuple(Circle(goal.x + (goal.radius + 3.0) * math.cos(a),
                        goal.y + (goal.radius + 3.0) * math.sin(a), 2.5)
                 for a in np.linspace(0, 2 * math.pi, 16, endpoint=False))
    enclosed = sixteen.replace(obstacles=ring)
    assert Planner().shape_for(enclosed).watched_pairs == ()
    result = Planner(cache=NlpCache(None)).plan(enclosed)
    assert not result.success
    assert result.status == "no_route", result.message


@pytest.mark.slow
def test_a_warm_replan_solves_on_the_rows_its_warm_start_was_planned_with(monkeypatch):
    # The moved starts' own guess watches other rows than the cold plan's NLP: the warm
    # replan still solves on the cold plan's NLP (its multipliers fit no other).
    from collocation_planner.guesses import pair_watch

    sixteen = load_scenario(CONFIG / "fleet16_scenario.yaml")
    thirteen = sixteen.replace(vehicle_names=sixteen.vehicle_names[:13],
                               starts=sixteen.starts[:13], nodes=33)
    planner = Planner(cache=NlpCache(None))
    cold = planner.plan(thirteen)
    assert cold.success, cold.message
    assert cold.watched_pairs
    moved = moved_starts(thirteen, 0.5)
    other = cold.watched_pairs[1:]  # the moved scenario's guess watches one row fewer
    real = pair_watch._watched
    monkeypatch.setattr(pair_watch, "_watched",
                        lambda scenario, checks, tuning: other if scenario == moved else real(
                            scenario, checks, tuning))
    assert planner.shape_for(moved).watched_pairs == other
    seen: list = []
    warm = planner.plan(moved, warm_start=cold, progress=seen.append)
    assert warm.success, warm.message
    assert seen[0].candidate == "warm"  # tried first, on the NLP its multipliers fit
    if warm.initial_guess == "warm":
        assert warm.watched_pairs == cold.watched_pairs
    else:  # it did not verify within the warm cap: the cold plan takes its own guess's rows
        assert warm.watched_pairs == other
