"""Which transcription a plan uses: Hermite-Simpson on ``scenario.nodes`` nodes (the default)
or Radau IIA collocation on K segments of degree d.

The choice is part of the scenario (its fields ``method``, ``segments``, ``degree``, read from
the keys ``collocation.method``, ``collocation.segments`` and ``collocation.degree`` of a
scenario file or of the nodes' parameters); :attr:`.scenario.Scenario.collocation` is the
:class:`CollocationMethod` that validates them. The CLI flags and the Python API may override
it per plan (:meth:`.scenario.Scenario.with_method`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from collocation_planner.problem.parameters import MAX_NODES
from collocation_planner.problem.parameters import ParameterError as ScenarioError

__all__ = [
    "DEFAULT_DEGREE",
    "DEFAULT_SEGMENTS",
    "IMPLEMENTATIONS",
    "MAX_DEGREE",
    "METHODS",
    "CollocationMethod",
]

#: The method table: each transcription a plan can use, and the module whose ``METHOD`` is
#: its :class:`~.transcription_base.MethodImplementation` (its shape, NLP, cold starting
#: points and warm point). A new method is its own module(s) and a row here.
IMPLEMENTATIONS = {
    "hermite_simpson": "collocation_planner.solve.hermite_simpson_start",
    "radau": "collocation_planner.solve.radau_start",
}
#: Transcriptions a plan can use.
METHODS = tuple(IMPLEMENTATIONS)
#: Radau sizes: on the seed the Hermite-Simpson N = 65 final time within 0.01 % at 43 % of
#: its variables, but a larger deviation (docs/performance.md, "Radau vs Hermite-Simpson").
DEFAULT_SEGMENTS = 16
DEFAULT_DEGREE = 3
#: Above this degree the Lagrange basis on Radau points is badly conditioned for little gain.
MAX_DEGREE = 9


def _integer(name: str, value: Any, low: int, high: int) -> int:
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(name, value, "must be an integer")
    if not low <= value <= high:
        raise ScenarioError(name, value, f"must be within [{low}, {high}]")
    return value


@dataclass(frozen=True)
class CollocationMethod:
    """A transcription choice.

    Attributes:
        name: ``"hermite_simpson"`` (N = ``scenario.nodes`` nodes) or ``"radau"``.
        segments: Radau segments K (1 to 128); unused by Hermite-Simpson.
        degree: Radau state polynomial degree d (1 to :data:`MAX_DEGREE`); K d + 1 state
            points, at most the scenario's node limit.

    Raises:
        ScenarioError: naming ``collocation.method``, ``.segments`` or ``.degree`` and the
            value at fault.
    """

    name: str = "hermite_simpson"
    segments: int = DEFAULT_SEGMENTS
    degree: int = DEFAULT_DEGREE

    def __post_init__(self) -> None:
        if self.name not in METHODS:
            raise ScenarioError("collocation.method", self.name, f"must be one of {METHODS}")
        object.__setattr__(
            self, "segments", _integer("collocation.segments", self.segments, 1, 128)
        )
        object.__setattr__(
            self, "degree", _integer("collocation.degree", self.degree, 1, MAX_DEGREE)
        )
        if self.is_radau and self.segments * self.degree + 1 > MAX_NODES:
            raise ScenarioError(
                "collocation.segments", self.segments,
                f"gives {self.segments * self.degree + 1} state points at degree "
                f"{self.degree}; at most {MAX_NODES}",
            )

    @property
    def is_radau(self) -> bool:
        return self.name == "radau"

    def summary(self, nodes: int) -> str:
        """The method in a few words, for logs: "hermite_simpson, N = 65" (``nodes`` N) or
        "radau, K = 16, d = 3"."""
        if self.is_radau:
            return f"radau, K = {self.segments}, d = {self.degree}"
        return f"hermite_simpson, N = {nodes}"

    def nodes(self, scenario_nodes: int) -> int:
        """State points per vehicle: N (``scenario_nodes``) for Hermite-Simpson, K d + 1
        for Radau."""
        return self.segments * self.degree + 1 if self.is_radau else scenario_nodes
