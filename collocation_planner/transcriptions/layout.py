"""The NLP's structure without CasADi: its shape, where each variable sits in the decision
vector and how a world becomes the parameter vector, so that planners, warm starts, baselines
and callers computing shapes share one layout instead of index arithmetic of their own."""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from collocation_planner.problem.scenario import Scenario
from collocation_planner.problem.tuning import DEFAULT_TUNING, Tuning

__all__ = [
    "continued_size",
    "SLOT_VALUES",
    "DecisionLayout",
    "ProblemShape",
    "TranscriptionShape",
    "WorldParameters",
    "pack_parameters",
    "parameter_sizes",
    "parameter_slice",
    "problem_shape",
    "vehicle_parameter_index",
]

# How many obstacle slots a clearance point has, the fleet sizes from which separation rows
# sit at the nodes only and the cost gets the proximal tie-break, and its weight, are
# :class:`.tuning.Tuning`'s ``obstacle_slots``, ``separation_node_vehicles``,
# ``proximal_vehicles`` (``graded_proximal_vehicles`` on a graded mesh) and
# ``proximal_weight``. The tie-break: only the vehicle that arrives last sets tf, so the
# others' minimum-time paths are not unique (at the 8-vehicle optimum the only active
# inequality is that vehicle's goal row) and Ipopt wandered along them (docs/performance.md,
# "Fleets: a tie-break on every stage").

#: NLP parameters per clearance point and obstacle slot: x, y [m] at plan time 0, vx, vy
#: [m/s], constraint radius [m], penalty radius [m], speed |v| [m/s] (given, not computed in
#: the NLP: the derivative of a norm at 0 is NaN).
SLOT_VALUES = 7


class TranscriptionShape:
    """Base of every method's NLP shape (each a frozen dataclass; only those fields decide
    whether a built NLP, and so a warm start, can be reused).

    The features below default to off; a method whose NLP has one makes it a field.

    Attributes:
        method: the method's name (a key of :data:`.collocation_method.IMPLEMENTATIONS`).
        mesh: node times as fractions of tf on a graded mesh; () for evenly spaced nodes.
        proximal: the cost has the proximal tie-break on the steering.
        watched_pairs: the only separation rows kept, as flat (pairs, points) indices; ()
            for every row.
        separation_at_nodes: separation rows at the nodes only.
        turn_bounds: per interval the largest heading change [rad]; () for none.
    """

    method: ClassVar[str] = ""
    mesh: tuple[float, ...] = ()
    proximal: bool = False
    watched_pairs: tuple[int, ...] = ()
    separation_at_nodes: bool = False
    turn_bounds: tuple[float, ...] = ()

    def sizes(self) -> dict[str, Any]:
        """The result's ``method``, ``segments`` and ``degree`` (:class:`~.result.PlanResult`)."""
        raise NotImplementedError

    def plans_alike(self, plan: Any) -> bool:
        """Whether ``plan`` (a :class:`~.result.PlanResult`) was planned by this method with
        these sizes, so that its decision vector fits (two sizes can share a length)."""
        return (plan.method, plan.segments, plan.degree) == tuple(self.sizes().values())

    def continued(self, tuning: Tuning) -> bool:
        """Whether this NLP is a continued fleet's fine mesh (:mod:`.continuation`: its own
        Ipopt options and tie-break weight); never, unless the method has fleet features."""
        return False

    def fleet_ordered(self, tuning: Tuning) -> bool:
        """Whether this NLP gets the fleets' KKT ordering (``fleet_ordering_options``)."""
        return False


@dataclass(frozen=True)
class DecisionLayout:
    """Where the decision variables sit in the decision vector ``z``.

    ``z = [tf, vec(states), vec(steering), vec(midpoints)]``, every block column-major
    (CasADi's ``vec``), so each block is node-major:

    * ``tf``: the shared final time [s], shape (1, 1);
    * ``states``: (3 * vehicles, N - 1), rows x [m], y [m], yaw [rad] of vehicle 0, then of
      vehicle 1, ...; columns nodes 1..N-1 (node 0 is the start pose, a parameter);
    * ``steering``: (vehicles, N) steering [rad] at every node;
    * ``midpoints``: (3 * vehicles, N - 1) the state at every interval midpoint, rows as
      ``states``.
    """

    vehicles: int
    nodes: int

    @property
    def shapes(self) -> dict[str, tuple[int, int]]:
        """Block name -> (rows, columns), in the order of ``z``."""
        nv, n = self.vehicles, self.nodes
        return {
            "tf": (1, 1),
            "states": (3 * nv, n - 1),
            "steering": (nv, n),
            "midpoints": (3 * nv, n - 1),
        }

    def _slices(self) -> dict[str, slice]:
        offsets = itertools.accumulate(
            (rows * columns for rows, columns in self.shapes.values()), initial=0
        )
        bounds = list(offsets)
        return {name: slice(bounds[i], bounds[i + 1]) for i, name in enumerate(self.shapes)}

    @property
    def size(self) -> int:
        return sum(rows * columns for rows, columns in self.shapes.values())

    def vehicle_index(self, v: int) -> np.ndarray:
        """Where vehicle ``v``'s variables sit in ``z``, in the order of a one-vehicle
        layout's ``z``: a block with a row per vehicle (or several) gives v's rows, one whose
        rows do not grow with the fleet (tf) is shared."""
        one = dataclasses.replace(self, vehicles=1).shapes
        index, offset = [], 0
        for name, (rows, columns) in self.shapes.items():
            per_vehicle = one[name][0]
            first = 0 if rows == per_vehicle else per_vehicle * v
            grid = offset + np.arange(columns)[:, None] * rows + first + np.arange(per_vehicle)
            index.append(grid.ravel())
            offset += rows * columns
        return np.concatenate(index)

    #: Where each block sits in ``z``: ``z[layout.steering]`` is the steering, node-major.
    tf = property(lambda self: self._slices()["tf"])
    states = property(lambda self: self._slices()["states"])
    steering = property(lambda self: self._slices()["steering"])
    midpoints = property(lambda self: self._slices()["midpoints"])

    def part(self, z: np.ndarray, name: str) -> np.ndarray:
        """Block ``name`` of ``z`` (or of a vector laid out like it, e.g. lam_x) in its shape."""
        block = np.asarray(z, dtype=float).ravel()[self._slices()[name]]
        return block.reshape(self.shapes[name], order="F")

    def pack(
        self,
        tf: float | np.ndarray = 0.0,
        states: float | np.ndarray = 0.0,
        steering: float | np.ndarray = 0.0,
        midpoints: float | np.ndarray = 0.0,
    ) -> np.ndarray:
        """A vector laid out like ``z`` from its blocks, each of its shape or a scalar that
        fills it (so ``pack(steering=s)`` is a lam_x with only steering multipliers)."""
        values = {"tf": tf, "states": states, "steering": steering, "midpoints": midpoints}
        return np.concatenate(
            [
                np.broadcast_to(np.asarray(values[name], dtype=float), shape).ravel(order="F")
                for name, shape in self.shapes.items()
            ]
        )

    def node_values(
        self, z: np.ndarray, starts: np.ndarray
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(tf [s], x, y, yaw, steering), each (vehicles, nodes), with node 0 from ``starts``
        ((vehicles, 3) x [m], y [m], yaw [rad])."""
        states = self.part(z, "states")
        starts = np.asarray(starts, dtype=float).reshape(self.vehicles, 3)
        x, y, yaw = (
            np.hstack([starts[:, axis : axis + 1], states[axis::3, :]]) for axis in range(3)
        )
        return float(self.part(z, "tf")[0, 0]), x, y, yaw, self.part(z, "steering")


@dataclass(frozen=True)
class ProblemShape(TranscriptionShape):
    """What fixes the Hermite-Simpson NLP's structure; anything else is a parameter.

    Attributes:
        vehicles: number of vehicles.
        obstacles: obstacle slots per clearance point: each point is kept clear of this many
            obstacles, the nearest ones, assigned per solve (see
            :attr:`~.transcription.WorldParameters.obstacle_slots`). Obstacles far from a path
            cannot be active, and leaving them out keeps the NLP small and independent of how
            many obstacles the world holds.
        nodes: collocation nodes N.
        checks_per_interval: points inside each interval where clearances are enforced.
        penalty: include the inverse-square penalty term; it is a large expression (about
            half of the Lagrangian's Hessian), so it is only built when its weight is > 0.
        mesh: node times as fractions of tf (N values from 0 to 1, increasing), or () for
            evenly spaced nodes; a far goal gets a graded mesh (:mod:`.mesh`).
        separation_at_nodes: separation rows at nodes 1..N-1 only instead of at every
            clearance point: half the separation rows, for fleets, where they are most of
            the NLP (``separation_node_vehicles``). Between the rows, as between the
            points of the full rows, the separation is held by the verification replay,
            which checks it densely and re-solves with a margin (:mod:`.verification`);
            obstacle rows stay at every point with their chord margins.
        turn_bounds: per interval the largest heading change [rad] of every vehicle, from
            node to node and from either node to the midpoint; inf where unbounded, () for
            none (every even mesh): a graded mesh's long intervals (:func:`.mesh.turn_bounds`).
        proximal: the cost has a weight (the parameter ``proximal_weight``, which every solve
            sets to :attr:`.transcription.Transcription.proximal_weight`, by default
            the tuning's ``proximal_weight``) times the squared distance of the
            steering from the parameter ``steering_reference``, which every solve sets to its
            start (:meth:`.transcription.Transcription.solve`): a strictly convex tie-break
            with its minimum where the solve starts, so among equally fast paths a solve keeps
            the nearest instead of wandering (fleets, ``proximal_vehicles``).
        watched_pairs: flat indices into the pair-major (pairs, points) grid of the only
            separation rows the NLP has, () for every row (:mod:`.pair_watch`: a large fleet
            on an even mesh keeps the pairs that come near each other).
    """

    vehicles: int
    obstacles: int
    nodes: int
    checks_per_interval: int = 1
    penalty: bool = False
    mesh: tuple[float, ...] = ()
    separation_at_nodes: bool = False
    turn_bounds: tuple[float, ...] = ()
    proximal: bool = False
    watched_pairs: tuple[int, ...] = ()

    @property
    def pairs(self) -> list[tuple[int, int]]:
        return list(itertools.combinations(range(self.vehicles), 2))

    @property
    def check_fractions(self) -> np.ndarray:
        """Normalised times inside an interval where clearances are enforced."""
        c = self.checks_per_interval
        return np.arange(1, c + 1) / (c + 1)

    @property
    def points(self) -> int:
        """Clearance points per vehicle: nodes 1..N-1 and the checks inside every interval."""
        return (self.nodes - 1) * (1 + self.checks_per_interval)

    @property
    def node_fractions(self) -> np.ndarray:
        """Times of the nodes as fractions of tf."""
        if self.mesh:
            return np.array(self.mesh, dtype=float)
        return np.linspace(0.0, 1.0, self.nodes)

    @property
    def interval_fractions(self) -> np.ndarray:
        """Length of every interval as a fraction of tf, (N - 1,)."""
        if self.mesh:
            return np.diff(self.mesh)
        return np.full(self.nodes - 1, 1.0 / (self.nodes - 1))

    @property
    def point_fractions(self) -> np.ndarray:
        """Times of the clearance points as fractions of tf, in row order: per interval the
        checks inside it, then its end node."""
        n, inner = self.nodes, self.check_fractions
        if self.mesh:
            t, w = self.node_fractions, self.interval_fractions
            return np.concatenate(
                [t[k] + w[k] * np.append(inner, 1.0) for k in range(n - 1)]
            )
        return np.concatenate([(k + np.append(inner, 1.0)) / (n - 1) for k in range(n - 1)])

    @property
    def layout(self) -> DecisionLayout:
        return DecisionLayout(self.vehicles, self.nodes)

    method: ClassVar[str] = "hermite_simpson"

    def sizes(self) -> dict[str, Any]:
        """N - 1 cubic intervals."""
        return {"method": self.method, "segments": self.nodes - 1, "degree": 3}

    def plans_alike(self, plan: Any) -> bool:
        """A Hermite-Simpson plan: its node count is what decides (the caller compares it)."""
        return plan.method == self.method

    def continued(self, tuning: Tuning) -> bool:
        return continued_size(self.vehicles, self.nodes, tuning)

    def fleet_ordered(self, tuning: Tuning) -> bool:
        return self.vehicles >= tuning.continuation_vehicles


def problem_shape(
    scenario: Scenario, checks_per_interval: int = 1, stretch: float | None = None,
    chord_reach: float | None = None, tuning: Tuning = DEFAULT_TUNING,
) -> ProblemShape:
    """The NLP shape a planner builds for ``scenario`` (the shape decides whether a built NLP,
    and so a warm start, can be reused); ``stretch`` overrides the graded mesh's bound on an
    interval, in even intervals, ``chord_reach`` bounds the intervals near obstacles
    (:func:`.mesh.mesh_fractions`); its long intervals get turn bounds
    (:func:`.mesh.turn_bounds`)."""
    # The mesh needs the route guess, which needs scenario; the watched pairs the fleet guess.
    from collocation_planner.guesses.pair_watch import watched_pairs
    from collocation_planner.transcriptions.mesh import mesh_fractions, turn_bounds

    mesh = mesh_fractions(scenario, scenario.nodes, stretch, chord_reach, tuning)
    at_nodes = scenario.vehicle_count >= tuning.separation_node_vehicles
    return ProblemShape(
        scenario.vehicle_count,
        min(len(scenario.obstacles), tuning.obstacle_slots),
        scenario.nodes,
        checks_per_interval,
        penalty=scenario.weights.penalty > 0.0,
        mesh=mesh,
        separation_at_nodes=at_nodes,
        turn_bounds=turn_bounds(scenario, mesh, tuning),
        proximal=scenario.vehicle_count >= (tuning.graded_proximal_vehicles if mesh
                                            else tuning.proximal_vehicles),
        watched_pairs=(watched_pairs(scenario, checks_per_interval, tuning)
                       if at_nodes and not mesh else ()),
    )


@dataclass(frozen=True)
class WorldParameters:
    """Numeric values of the NLP parameters for one solve (see :func:`pack_parameters`).

    Attributes:
        starts: (vehicles, 3) start x [m], y [m], yaw [rad].
        goal: goal centre x, y [m] and the radius the final positions must be within [m].
        obstacles: (obstacles, 3) centre x, y [m] and the radius to stay out of [m].
        obstacle_slots: (vehicles, points, slots) index into ``obstacles`` of the obstacle
            each slot of each clearance point is kept clear of.
        min_separation: centre distance every constrained pair must keep [m].
        separation_mask: (pairs, points) 1 where separation is enforced, 0 where released.
        speed: (vehicles,) V [m/s] of each vehicle (a scalar: all the same).
        wheelbase: (vehicles,) L [m] of each vehicle (a scalar: all the same).
        weights: time, goal, control, penalty weights.
        penalty_obstacle_radius: (obstacles,) radius below which the penalty starts [m].
        obstacle_velocities: (obstacles, 2) vx, vy [m/s]: an obstacle is at its centre at
            plan time 0 and moves on at this velocity; None = all stand still.
    """

    def __post_init__(self) -> None:
        if self.obstacle_slots.size and (
            self.obstacle_slots.min() < 0 or self.obstacle_slots.max() >= len(self.obstacles)
        ):
            raise ValueError("obstacle_slots index an obstacle that does not exist")

    starts: np.ndarray
    goal: np.ndarray
    obstacles: np.ndarray
    obstacle_slots: np.ndarray
    min_separation: float
    separation_mask: np.ndarray
    speed: float | np.ndarray
    wheelbase: float | np.ndarray
    weights: np.ndarray
    penalty_obstacle_radius: np.ndarray
    obstacle_velocities: np.ndarray | None = None


def parameter_sizes(shape: ProblemShape) -> dict[str, int]:
    """NLP parameter name -> length, in the order of the parameter vector p."""
    nv, m = shape.vehicles, shape.obstacles
    sizes = {
        "starts": 3 * nv,
        "goal": 3,
        # Per clearance point and slot: see SLOT_VALUES.
        "obstacle_slots": SLOT_VALUES * nv * m * shape.points,
        "min_separation": 1,
        "separation_mask": len(shape.pairs) * shape.points,
        "speed": nv,
        "wheelbase": nv,
        "weights": 4,
    }
    if shape.proximal:
        # (vehicles, nodes) column-major, like the steering block of z; then the term's
        # weight, so that a solve can drop the term without a rebuild.
        sizes["steering_reference"] = nv * shape.nodes
        sizes["proximal_weight"] = 1
    return sizes


def vehicle_parameter_index(shape: ProblemShape, v: int) -> np.ndarray:
    """Where the parameters of vehicle ``v`` sit in ``shape``'s parameter vector, in the
    order of a one-vehicle shape's (its start, the obstacle slots of its points, its speed,
    wheelbase and steering reference; the goal, separation, weights and the tie-break's
    weight shared; a one-vehicle shape has no separation mask)."""
    nv = shape.vehicles
    index, offset = [], 0
    for name, size in parameter_sizes(shape).items():
        if name in ("starts", "obstacle_slots", "speed", "wheelbase"):
            per_vehicle = size // nv  # vehicle-major: a contiguous share each
            index.append(offset + per_vehicle * v + np.arange(per_vehicle))
        elif name == "steering_reference":  # (vehicles, nodes) column-major
            index.append(offset + v + nv * np.arange(size // nv))
        elif name != "separation_mask":
            index.append(offset + np.arange(size))
        offset += size
    return np.concatenate(index)


def parameter_slice(shape: ProblemShape, name: str) -> slice:
    """Where the parameter block ``name`` sits in the NLP parameter vector p."""
    offset = 0
    for block, size in parameter_sizes(shape).items():
        if block == name:
            return slice(offset, offset + size)
        offset += size
    raise KeyError(name)


def pack_parameters(shape: ProblemShape, world: WorldParameters) -> np.ndarray:
    """The NLP parameter vector of ``shape`` for ``world``."""
    nv, m, points = shape.vehicles, shape.obstacles, shape.points
    circles = np.reshape(world.obstacles, (-1, 3))
    velocities = (np.zeros((len(circles), 2)) if world.obstacle_velocities is None
                  else np.reshape(world.obstacle_velocities, (-1, 2)))
    per_obstacle = np.column_stack(
        [circles[:, :2], velocities, circles[:, 2], world.penalty_obstacle_radius,
         np.hypot(velocities[:, 0], velocities[:, 1])]
    )
    slot_values = np.zeros((points, SLOT_VALUES * nv * m))
    for v in range(nv):
        for k in range(m):
            columns = slice((v * m + k) * SLOT_VALUES, (v * m + k + 1) * SLOT_VALUES)
            slot_values[:, columns] = per_obstacle[world.obstacle_slots[v, :, k]]
    values = {
        "starts": np.ravel(world.starts),
        "goal": np.ravel(world.goal),
        "obstacle_slots": slot_values.ravel(order="F"),
        "min_separation": [world.min_separation],
        "separation_mask": np.ravel(world.separation_mask),
        "speed": np.broadcast_to(world.speed, (nv,)),
        "wheelbase": np.broadcast_to(world.wheelbase, (nv,)),
        "weights": np.ravel(world.weights),
    }
    sizes = parameter_sizes(shape)
    if "steering_reference" in sizes:
        # Every Transcription.solve sets both; outside a solve (a cost evaluated at p) the
        # weight 0 leaves the scenario's own cost.
        values["steering_reference"] = np.zeros(sizes["steering_reference"])
        values["proximal_weight"] = [0.0]
    for name, size in sizes.items():
        if np.size(values[name]) != size:
            raise ValueError(f"{name} has {np.size(values[name])} values, the shape needs {size}")
    return np.concatenate([values[name] for name in sizes]).astype(float)


def continued_size(vehicles: int, nodes: int, tuning: Tuning = DEFAULT_TUNING) -> bool:
    """Whether a fleet of ``vehicles`` planned at ``nodes`` nodes is one that
    :func:`~collocation_planner.solve.continuation.continues` (the NLP of such a mesh also
    gets ``tuning.fleet_fine_options`` and ``tuning.fleet_fine_proximal``)."""
    return (vehicles >= tuning.continuation_vehicles
            and nodes > 2 * tuning.coarse_nodes - 1)
