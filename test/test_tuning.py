"""The tuning table: one frozen Tuning a Planner takes, each field with its reason."""

import dataclasses
import math
import pickle
import re
from collections.abc import Mapping
from pathlib import Path

import pytest

from collocation_planner import Planner, Tuning
from collocation_planner.problem.scenario import Circle, load_scenario
from collocation_planner.transcriptions.layout import problem_shape

CONFIG = Path(__file__).resolve().parent.parent / "config"


def test_every_field_says_why_and_the_table_is_frozen() -> None:
    tuning = Tuning()
    for field in dataclasses.fields(Tuning):
        assert len(Tuning.why(field.name)) > 20, field.name
    with pytest.raises(dataclasses.FrozenInstanceError):
        tuning.warm_cap = 5  # type: ignore[misc]
    with pytest.raises(TypeError):
        tuning.warm_options["ipopt.mu_init"] = 1.0  # type: ignore[index]


def test_a_changed_table_is_frozen_hashable_and_survives_pickling() -> None:
    # A solver process receives its Planner's table pickled; cached meshes are keyed by it.
    changed = dataclasses.replace(Tuning(), long_interval=math.inf,
                                  warm_options={"ipopt.mu_init": 1e-5})
    with pytest.raises(TypeError):
        changed.warm_options["ipopt.mu_init"] = 1.0  # type: ignore[index]
    again = pickle.loads(pickle.dumps(changed))
    assert again == changed and hash(again) == hash(changed)
    assert again != Tuning() and hash(Tuning()) == hash(Tuning())


def test_a_tuning_turns_a_rule_off_for_the_planner_that_holds_it() -> None:
    # The long intervals' turn bound of a far goal's coarse mesh, on by default.
    seed = load_scenario(CONFIG / "seed_scenario.yaml")
    coarse = seed.replace(goal=Circle(700.0, 700.0, seed.goal.radius), nodes=17)
    assert problem_shape(coarse).turn_bounds
    off = dataclasses.replace(Tuning(), long_interval=math.inf)
    assert problem_shape(coarse, tuning=off).turn_bounds == ()
    assert Planner(tuning=off).shape_for(coarse).turn_bounds == ()
    assert Planner().shape_for(coarse).turn_bounds


def test_a_solver_process_plans_with_its_tuning() -> None:
    # The child's Planner gets the parent's table: here two obstacle slots per clearance
    # point instead of three, which the plan's obstacle assignment shows.
    from collocation_planner.solve.solver_process import SolverProcess

    seed = load_scenario(CONFIG / "seed_scenario.yaml").replace(nodes=33)
    two = dataclasses.replace(Tuning(), obstacle_slots=2)
    process = SolverProcess(tuning=two)
    try:
        assert process.shape_for(seed).obstacles == 2
        result = process.plan(seed)
    finally:
        process.close()
    assert result.success, result.message
    assert result.obstacle_slots.shape[2] == 2
    assert Planner().plan(seed).obstacle_slots.shape[2] == 3


def _shown(value: object, nested: bool = False) -> str:
    """A default as docs/tuning.md's table shows it: option sets without their ``ipopt.``
    prefix, top-level floats to six digits, floats inside a set or tuple as Python writes
    them."""
    if isinstance(value, Mapping):
        return ", ".join(f"{name.removeprefix('ipopt.')}={_shown(v, True)}"
                         for name, v in value.items()) or "(none)"
    if isinstance(value, tuple):
        return "(" + ", ".join(_shown(v, True) for v in value) + ")"
    if isinstance(value, float) and not nested:
        return f"{value:g}"
    return str(value)


def test_the_documented_field_table_is_the_tuning_table() -> None:
    # docs/tuning.md lists every field with its default and its why, as the code has them:
    # a default changed in the code and not in the docs (or back) fails here.
    text = (Path(__file__).resolve().parent.parent / "docs" / "tuning.md").read_text(
        encoding="utf-8")
    rows = {}
    for line in text.split("### The fields", 1)[1].splitlines():
        row = re.match(r"^\| `([a-z_0-9]+)` \| (.*?) \| (.*) \|$", line)
        if row:
            rows[row.group(1)] = (row.group(2), row.group(3))
    tuning = Tuning()
    fields = [field.name for field in dataclasses.fields(Tuning)]
    assert sorted(rows) == sorted(fields)
    for name in fields:
        assert rows[name] == (_shown(getattr(tuning, name)), Tuning.why(name)), name


def _deepest_iterations(tuning: Tuning, scenario) -> dict[str, int]:
    """The highest Ipopt iteration any solve of each stage reached in a plan of
    ``scenario`` (which must succeed)."""
    reached: dict[str, int] = {}

    def progress(update) -> None:
        if update.is_iteration:
            reached[update.stage] = max(reached.get(update.stage, 0), update.iteration)

    result = Planner(tuning=tuning).plan(scenario, progress=progress)
    assert result.success, result.message
    return reached


def test_the_screen_options_reach_the_coarse_screens_and_no_other_solve() -> None:
    # An iteration limit of one in screen_options stops every coarse screen after its first
    # iteration; the fine solve, with the main options, iterates on and plans the seed.
    seed = load_scenario(CONFIG / "seed_scenario.yaml")
    one = dataclasses.replace(Tuning(), screen_options={"ipopt.max_iter": 1})
    limited = _deepest_iterations(one, seed)
    assert limited["coarse_screening"] == 1
    assert limited["fine_solve"] > 1
    assert _deepest_iterations(Tuning(), seed)["coarse_screening"] > 1
