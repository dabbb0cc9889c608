"""The planner's tuning table: every constant that steers how a plan is searched for.

:class:`Tuning` is frozen; a :class:`~.planner.Planner` takes one (``Planner(tuning=...)``,
default ``Tuning()``) and hands it to every stage that reads it. A test or a study turns a
rule off or moves a threshold with :func:`dataclasses.replace`, e.g.
``dataclasses.replace(Tuning(), long_interval=math.inf)``, instead of patching a module.

Each field carries a one-line why in its metadata (``Tuning.why("warm_cap")``); the
measurements behind the values are in docs/performance.md, in the section each line names.
The default table gives exactly the plans of the constants it replaced.

Not here: physical and problem constants (the scenario's limits, the simulation's
tolerances), message and input limits, and numerical resolutions that only make a
computation deterministic (samples of a density, rounding digits).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

__all__ = ["DEFAULT_TUNING", "IpoptOptions", "Tuning"]

#: Ipopt options as CasADi takes them (``"ipopt.<name>": value``), read-only.
IpoptOptions = Mapping[str, Any]


def _why(default: Any, why: str) -> Any:
    """A field with ``default`` and its one-line reason."""
    if isinstance(default, dict):
        return field(default_factory=lambda: MappingProxyType(dict(default)),
                     metadata={"why": why})
    return field(default=default, metadata={"why": why})


@dataclass(frozen=True)
class Tuning:
    """How the planner searches: Ipopt option sets, iteration caps, margins, thresholds and
    the fleet-size and mesh gates of its rules. Units as each field says."""

    # --- Ipopt option sets -----------------------------------------------------------------
    solver_options: IpoptOptions = _why({
        "ipopt.linear_solver": "mumps",
        # Iteration limits come from the scenario, enforced per solve by the iteration hook.
        "ipopt.max_iter": 100000,
        # MC64 permuting scaling made single iterations on this KKT system 50x slower.
        "ipopt.mumps_permuting_scaling": 0,
        # QAMD ordering: tf enters every defect, a quasi-dense row it detects.
        "ipopt.mumps_pivot_order": 6,
        # Iterative refinement only when the residual asks for it: same iterations, less time.
        "ipopt.min_refinement_steps": 0,
        # MUMPS's automatic scaling: unscaled, the KKT systems of fleets and of mixed vehicles
        # delayed pivots until single iterations took 0.3 s (a small fleet's far goal has its
        # rows scaled by Ipopt instead, graded_few_vehicles_options).
        "ipopt.mumps_scaling": 77,
        # Start from the given multipliers (zeros on a cold start) with a small barrier: fewer
        # cold iterations, and warm replans a few iterations long.
        "ipopt.warm_start_init_point": "yes",
        "ipopt.mu_init": 1e-3,
        # Where a non-unique optimum keeps the dual residual above tol, stop after 3
        # iterations at the acceptable level instead of wandering along it.
        "ipopt.acceptable_iter": 3,
        "ipopt.acceptable_tol": 1e-5,
    }, "Every NLP's Ipopt options: MUMPS without MC64 scaling (50x slower steps) but with "
       "its automatic scaling (docs/tuning.md, 'MUMPS's scaling'), QAMD "
       "ordering for the quasi-dense tf row, refinement on demand, start from the given "
       "multipliers with a small barrier (docs/performance.md, 'MUMPS options'), stop 3 "
       "iterations into the acceptable level (docs/tuning.md, 'Tuned on the corpus'); the "
       "iteration limit is the scenario's, enforced by the iteration hook.")
    warm_options: IpoptOptions = _why({
        "ipopt.mu_init": 1e-4,
        "ipopt.warm_start_bound_push": 1e-6,
        "ipopt.warm_start_mult_bound_push": 1e-6,
        "ipopt.warm_start_slack_bound_push": 1e-6,
    }, "A warm replan's start is nearly optimal: keep it at its active bounds with a small "
       "barrier instead of pushing it into the interior (docs/performance.md, 'Warm "
       "replans').")
    fleet_warm_options: IpoptOptions = _why({
        "ipopt.mu_init": 1e-3,
        "ipopt.warm_start_bound_push": 1e-3,
        "ipopt.warm_start_slack_bound_push": 1e-3,
        "ipopt.warm_start_mult_bound_push": 1e-3,
        "ipopt.barrier_tol_factor": 300.0,
        "ipopt.mu_superlinear_decrease_power": 1.9,
        "ipopt.watchdog_shortened_iter_trigger": 5,
        "ipopt.fast_step_computation": "yes",
    }, "Over warm_options for a proximal fleet: moved starts move every separation row held "
       "at its bound, so push further off the bounds, solve each barrier problem loosely and "
       "let the watchdog take full steps (docs/performance.md, 'Fleets: the 8-vehicle warm "
       "replan, per part').")
    cold_options: IpoptOptions = _why(
        {}, "Over solver_options for every solve started without multipliers (a guess "
            "screened on the coarse mesh, a continued fleet's fine solve); none of the sets "
            "tried helped the training corpus (docs/tuning.md, 'Tried on the corpus').")
    screen_options: IpoptOptions = _why(
        {},
        "Over cold_options (and graded_cold_options) for a guess's coarse screen; none "
        "kept: least-squares multipliers (recalc_y) shortened training screens (far 1-199 "
        "10364 -> 10008 iterations) but lengthened held-out mixed ones (2000-2031: 2778 -> "
        "2872, p90 151 -> 199; docs/tuning.md, 'Least-squares multipliers in the screens').")
    graded_options: IpoptOptions = _why(
        {"ipopt.nlp_scaling_max_gradient": 1.0},
        "Every NLP of a far goal (row_scaled): its rows span three orders of magnitude in "
        "their largest derivative, so scale each to 1 at the start (docs/performance.md, "
        "'Far goals').")
    graded_few_vehicles_options: IpoptOptions = _why(
        {"ipopt.mumps_scaling": 0},
        "Over graded_options where separation rows sit at every point (fewer than "
        "separation_node_vehicles): far goals of 1-3 vehicles went astray with MUMPS's "
        "scaling on top of the row scaling; fleets keep it (training fleet 2: 200 iterations "
        "in 40.0 s without, 234 in 14.7 s with; docs/tuning.md, 'MUMPS's scaling').")
    graded_cold_options: IpoptOptions = _why(
        {"ipopt.warm_start_init_point": "no", "ipopt.mu_init": 0.1},
        "Cold solves on a graded mesh: zero multipliers leave the Hessian without constraint "
        "curvature, so let Ipopt estimate them, and a larger first barrier keeps the screen "
        "from wandering (docs/performance.md, 'Far goals').")
    fleet_fine_options: IpoptOptions = _why(
        {"ipopt.perturb_always_cd": "yes"},
        "The fine NLP of a continued fleet: a constant constraint regularisation where the "
        "active separation rows make the Jacobian rank-deficient (docs/performance.md, "
        "'Fleets').")
    fleet_ordering_options: IpoptOptions = _why(
        {"ipopt.mumps_pivot_order": 5},
        "Every NLP of a continued fleet: METIS ordering, cheaper steps where every vehicle's "
        "rows couple with every other's (docs/performance.md, 'Fleets: the KKT ordering').")

    # --- Iteration caps and stops ----------------------------------------------------------
    warm_cap: int = _why(
        30, "A warm replan still far from feasible after this many iterations gives way to a "
            "cold plan (docs/performance.md, 'Warm cap').")
    fine_cap: int | None = _why(
        1500, "A cold plan's fine solve still far from feasible after this many iterations "
              "had wandered off (measured on graded meshes): stop it for the next candidate "
              "(None: never; docs/performance.md, 'Far goals').")
    after_feasible: int | None = _why(
        200, "A cold plan's fine solve infeasible again this many iterations after its "
             "first feasible iterate answers with that iterate, on every mesh (None: never; "
             "docs/performance.md, 'Far goals'; docs/tuning.md, 'A feasible point, then "
             "lost').")
    near_feasible: float = _why(
        1e-2, "A cap stops a solve only while its largest violation [m, rad, m^2] exceeds "
              "this: a nearly feasible solve runs on.")
    feasible: float = _why(
        1e-6, "Largest violation [m, rad, m^2] of an iterate counted as feasible (the stop "
              "after a feasible point keeps the cheapest such iterate).")

    # --- Screening ---------------------------------------------------------------------------
    coarse_nodes: int = _why(
        17, "Nodes of the coarse mesh every guess is screened on: it settles each obstacle's "
            "side at a fraction of the fine cost.")
    fleet_vehicles: int = _why(
        2, "From this many vehicles on, 'best' screens the prioritised guess alone on an even "
           "mesh, route and straight only if its plan fails: theirs end with the fleet piled "
           "up on the goal centre (docs/tuning.md, 'Every fleet its goal slots').")
    graded_fleet_vehicles: int = _why(
        5, "The same on a graded mesh (far goals), where the prioritised guess lost 2- and "
           "3-vehicle far goals of the training corpus (docs/tuning.md, 'Every fleet its goal "
           "slots').")
    slot_guess_vehicles: int = _why(
        2, "From this many vehicles on, the route and straight guesses end each vehicle in "
           "its own goal slot, not all on the goal centre (docs/tuning.md, 'Route and "
           "straight guesses end in goal slots').")
    screen_tolerance: float = _why(
        0.01, "Screened candidates within this fraction of the best coarse cost get a fine "
              "solve.")
    first_screen_cap: int = _why(
        750, "A guess screened before any converged is stopped after this many coarse "
             "iterations while far from feasible, for the next guess or the raw guesses on "
             "the fine mesh: twice the longest converged screen of the training corpus (371, "
             "fleet 15); fleet 38's screen ran to 2003 without converging (docs/tuning.md, "
             "'MUMPS's scaling').")
    screen_stall: int | None = _why(
        320, "A screen whose largest violation has not halved in this many iterations, while "
             "far from feasible, is stopped as at a cap: twice the longest such stall of a "
             "converged screen in the training corpus (160, moving 33); fleet 38's stalled at "
             "0.3-0.6 from iteration 85 to its 750 cap (None: never; docs/tuning.md, 'A "
             "screen that stalls').")
    screen_min_cap: int = _why(
        40, "A later guess is stopped after at least this many coarse iterations while far "
            "from feasible once one has converged; on a graded mesh without a fallback to "
            "resume it (the detour's and the rescreen's screens) after exactly this many "
            "(docs/performance.md, 'Screening caps' and 'Far goals').")
    graded_screen_cap: int = _why(
        0, "On a graded mesh the coarse iterations a later guess gets once one converged; 0: "
           "it waits unscreened, resumed only if no plan verifies (far 1-199: the straight "
           "guess's coarse optimum was the route's in 130 of 138 converged screens; "
           "docs/tuning.md, 'Later guesses on a graded mesh wait').")
    loop_turn: float = _why(
        math.pi, "On a graded mesh a converged screen that turns a vehicle more than this [rad] "
                 "between two nodes loops inside a coarse interval, and the waiting guesses are "
                 "screened too: half a turn (far 1-199's route and straight screens turned at "
                 "most 91 degrees; docs/tuning.md, 'A coarse loop').")
    screen_cap_factor: float = _why(
        1.0, "On an even mesh a later guess gets this many times the converged guess's "
             "coarse iterations (at least screen_min_cap).")
    detour: float = _why(
        1.05, "A coarse optimum slower than this many times the route time is a detour and "
              "is screened again on the other coarse mesh (docs/performance.md, 'Far goals').")
    screen_chord_reach: float | None = _why(
        2.0, "A far goal's first screen keeps intervals near an obstacle within this many "
             "times their distance to its edge plus a turning radius, so chord margins do "
             "not inflate it (None: off; docs/performance.md, 'Far goals').")

    # --- Graded meshes (far goals) -----------------------------------------------------------
    grade_above: float = _why(
        1.5, "Even intervals longer than this many turning radii of travel get a graded mesh "
             "(the seed keeps its even mesh down to N = 12).")
    mesh_fine: float = _why(
        0.25, "A graded mesh's desired spacing at a turn or obstacle [turning radii]; only "
              "its ratio to mesh_growth matters.")
    mesh_growth: float = _why(
        0.25, "Growth of a graded mesh's desired spacing away from a feature [m per m].")
    max_stretch: float = _why(
        2.5, "No graded interval is longer than this many even ones: a small steering held "
             "over a long interval turns the vehicle more than the cubic follows "
             "(docs/performance.md, 'Far goals').")
    rescreen_stretch: float = _why(
        1.5, "The last fallback's coarse mesh bounds its intervals tighter, where the coarse "
             "optimum cannot weave (docs/performance.md, 'Far goals').")
    long_interval: float = _why(
        30.0, "Intervals longer than this many turning radii bound every vehicle's turn "
              "(max_long_interval_turn): across them the coarse optimum weaved (math.inf: "
              "off; docs/performance.md, 'Far goals').")
    max_long_interval_turn: float = _why(
        math.radians(30.0), "Heading change [rad] allowed over a long interval: 20, 25, 35 "
                            "and 45 degrees each lost a far goal.")

    # --- Fleets ------------------------------------------------------------------------------
    obstacle_slots: int = _why(
        3, "Obstacles each clearance point is kept clear of in the NLP: the nearest ones; "
           "the active set reassigns them as the path moves (docs/performance.md, "
           "'Obstacle slots').")
    separation_node_vehicles: int = _why(
        5, "From this many vehicles on, separation rows sit at the nodes only: there they "
           "dominate the factorisation (docs/performance.md, 'Fleets').")
    proximal_vehicles: int = _why(
        2, "From this many vehicles on the NLP's cost has the proximal tie-break: only the last "
           "vehicle fixes tf and Ipopt wandered along the others' non-unique paths, a run a "
           "1e-6 m nudge changed (docs/tuning.md, 'The fine solve's tie-break for every "
           "fleet').")
    graded_proximal_vehicles: int = _why(
        5, "The same on a graded mesh (far goals): on the training corpus's far fleets of 2-4 "
           "there it took 12 % more iterations for 2 of 83 steadier nudges (docs/tuning.md, "
           "'The fine solve's tie-break for every fleet').")
    tied_fleet_vehicles: int = _why(
        5, "From this many vehicles on every stage has the tie-break (coarse screen, warm "
           "replans); a smaller fleet's cold fine solve alone: the fine solve keeps the "
           "screen's arrivals, a screen pulled to the guess and tied warm replans spread them "
           "further (docs/tuning.md, 'The fine solve's tie-break for every fleet').")
    proximal_weight: float = _why(
        0.1, "Weight [1/rad^2] of the proximal tie-break, pulling each solve's steering to "
             "its start.")
    warm_proximal_weight: float = _why(
        1.0, "Proximal weight [1/rad^2] of a warm replan below continuation_vehicles: its "
             "reference, the previous plan, barely moves (docs/performance.md, 'Fleets: 8 "
             "vehicles with the proximal tie-break, per stage').")
    proximal_margins: tuple[float, float, float] = _why(
        (0.0, 0.003, 0.0005), "Margins (obstacle, separation, goal shrink [m]) a proximal "
        "fleet's fine solve starts with: its replay dipped below the separation between "
        "the rows (docs/performance.md, 'Fleets: 8 vehicles with the proximal tie-break, per "
        "stage').")
    continuation_vehicles: int = _why(
        12, "From this many vehicles on, the coarse optimum goes to the fine mesh without "
            "multipliers, with margins and tie-break weights of its own "
            "(docs/performance.md, 'Fleets: 16 vehicles with the proximal tie-break').")
    fleet_control_weight: float = _why(
        1e-3, "Least steering-change weight [1/rad^2] of a continued fleet's fine solves: "
              "without it Ipopt wandered among equally fast paths.")
    fleet_margins: tuple[float, float, float] = _why(
        (0.005, 0.05, 0.005), "Margins (obstacle, separation, goal shrink [m]) a continued "
        "fleet solves with from the start: a re-solve started with its rows violated "
        "stalled (docs/performance.md, 'Fleets').")
    fleet_screen_proximal: float = _why(
        1.0, "Proximal weight [1/rad^2] of a continued fleet's coarse screen: nearer the "
             "prioritised guess, a faster local optimum in fewer iterations.")
    fleet_fine_proximal: float = _why(
        0.3, "Proximal weight [1/rad^2] of a continued fleet's fine NLP: the fine solve "
             "stays near the refined coarse optimum.")
    retimed_vehicles: int = _why(
        13, "From this many vehicles on, the prioritised guess is re-timed so that no pair "
            "meets: it pays from 13 vehicles on and costs iterations at 12 "
            "(docs/performance.md, 'Fleets: the 16-vehicle coarse screen with the "
            "tie-break').")
    watched_pair_vehicles: int = _why(
        9, "From this many vehicles on, the NLP keeps a pair's separation rows only where "
           "the prioritised guess brings them near: fleets of 9-12 plan in less time "
           "(held out: 13 % in an interleaved run), those of 5-8 no faster (docs/tuning.md, "
           "'Watched pairs from 9 vehicles'; docs/performance.md, 'Fleets: watched pairs').")
    pair_watch_margin: float = _why(
        3.75, "A pair's row is watched where the guess has it closer than min_separation "
              "plus this [m] (docs/performance.md, 'Fleets: watched pairs').")
    slot_spacing: tuple[float, ...] = _why(
        (1.25, 1.15, 1.05), "Goal-slot spacings [min_separation] the prioritised guess tries "
                            "in turn until its slots fit: room for the collocation error.")
    slot_reach: tuple[float, ...] = _why(
        (0.8, 0.9), "Shares of the goal radius the prioritised guess's slots stay "
                    "within, tried in turn.")
    mirror_break: float = _why(
        1e-3, "Weight of the chirality term that decides mirror-image slot assignments of "
              "equal cost [1]: 0.03 m^2 for a 10 m column to slots 3 m apart, 300 times what "
              "a 1e-6 m nudge moves (docs/tuning.md, 'Goal slots by least squared travel "
              "time').")

    # --- Initial guesses -------------------------------------------------------------------
    route_clearance: float = _why(
        0.6, "Clearance [m] the route guess keeps beyond every obstacle radius + margin: it "
             "keeps guess nodes off the constraint boundaries, where the penalty and the "
             "Jacobians are steep (eased where it closes a gap).")
    guess_time_factor: float = _why(
        1.05, "The route guess's final time over route length / V: turning slows a "
              "car-like vehicle down.")
    graded_guess_time_factor: float = _why(
        1.0, "The same on a graded mesh: its route already holds the start turn, and 5 % of a "
             "long straight interval is metres of defect (docs/performance.md, 'Far goals').")

    # --- Verification and the active set -----------------------------------------------------
    clearance_target: float = _why(
        -2e-4, "Replay clearance [m] a verified plan must reach: stricter than the 1e-3 m "
               "users check against.")
    verify_rounds: int = _why(
        4, "Re-solves with tightened margins before a plan counts as failing verification.")
    margin_buffer: float = _why(
        5e-4, "Added to each measured shortfall [m] when a verification round tightens a "
              "margin.")
    margin_response_floor: float = _why(
        0.25, "Least share of a margin's last step a replay is taken to have given back: a "
              "round adds the shortfall over the share measured, clipped to [this, 1] (1: the "
              "bare shortfall); about half the least share measured on the training corpus "
              "(0.45; docs/tuning.md, 'Margins by their measured effect').")
    acceptable_multipliers: bool = _why(
        False, "Whether a verification round re-solves from the multipliers of a solve that "
               "stopped at Ipopt's acceptable level: unsettled, they led training world "
               "cluttered 72 off its optimum (docs/tuning.md, 'Multipliers only from a solve "
               "that converged').")
    slot_watch_distance: float = _why(
        0.5, "A clearance point nearer than this [m] to an obstacle it does not watch gets "
             "its slots reassigned.")
    guess_oversampling: int = _why(
        4, "Points of the even guess grid per Radau state point for a guess used raw: it "
           "then follows the route's corners as closely as the state points can.")

    def __post_init__(self) -> None:
        # An option set given as a plain dict is frozen like the defaults.
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, Mapping) and not isinstance(value, MappingProxyType):
                object.__setattr__(self, f.name, MappingProxyType(dict(value)))

    def __reduce__(self) -> tuple:
        # Picklable (a solver process receives its Planner's tuning): mappings go as dicts.
        return (_from_fields, (tuple(
            (f.name, dict(value) if isinstance(value, Mapping) else value)
            for f, value in ((f, getattr(self, f.name)) for f in dataclasses.fields(self))
        ),))

    def __hash__(self) -> int:
        # Hashable, so that cached geometry (meshes, watched pairs) can be keyed by it: the
        # option mappings hash as their items.
        return hash(tuple(
            tuple(sorted(value.items())) if isinstance(value, Mapping) else value
            for value in (getattr(self, f.name) for f in dataclasses.fields(self))
        ))

    @classmethod
    def why(cls, name: str) -> str:
        """The one-line reason for field ``name``."""
        return next(f.metadata["why"] for f in dataclasses.fields(cls) if f.name == name)

    def ipopt(self, *option_sets: str) -> dict[str, Any]:
        """The named option sets merged in order (later ones win), as a fresh dict."""
        merged: dict[str, Any] = {}
        for name in option_sets:
            merged.update(getattr(self, name))
        return merged


def _from_fields(items: tuple[tuple[str, Any], ...]) -> Tuning:
    """A :class:`Tuning` from (field, value) pairs (its pickled form)."""
    return Tuning(**dict(items))


#: The table a Planner uses unless given another.
DEFAULT_TUNING = Tuning()
