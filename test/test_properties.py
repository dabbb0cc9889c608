"""Property-based: a parameter inside its table range is taken, one outside is refused naming
it and its value, and any valid world leaves its starts outside the obstacles."""

import math
from pathlib import Path

from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from collocation_planner.problem.parameters import PARAMETERS, scenario_parameters
from collocation_planner.problem.scenario import (
    ScenarioError,
    flatten_parameters,
    read_parameters_file,
    scenario_from_parameters,
    scenario_to_parameters,
)

SEED = flatten_parameters(
    read_parameters_file(Path(__file__).resolve().parent.parent / "config" / "seed_scenario.yaml"))
#: Scalar numbers of the scenario, with the table's range.
SCALARS = sorted(name for name, row in scenario_parameters().items()
                 if row.kind in ("double", "integer") and row.low is not None
                 # validated by CollocationMethod beside the scenario (test_radau.py)
                 and name not in ("collocation.segments", "collocation.degree"))


@st.composite
def one_change(draw):
    """The seed's parameters with one scalar set to a value inside or outside its range."""
    name = draw(st.sampled_from(SCALARS))
    row = PARAMETERS[name]
    inside = draw(st.booleans())
    if inside:
        high = min(row.high, 1e4)
        value = draw(st.floats(row.low, high, exclude_min=row.low_open)
                     if row.kind == "double" else st.integers(int(row.low), int(min(high, 300))))
    else:
        value = draw(st.one_of(
            st.sampled_from([math.nan, math.inf, -math.inf, "3", None, True]),
            st.floats(max_value=row.low, exclude_max=not row.low_open),
            st.floats(min_value=row.high, exclude_min=True),
        ))
    return name, value, inside


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(one_change())
def test_a_value_in_range_is_taken_and_one_out_of_range_is_refused_by_name(change):
    name, value, inside = change
    params = {**SEED, name: value}
    event("inside" if inside else "outside")
    try:
        scenario = scenario_from_parameters(params)
    except ScenarioError as error:
        if inside:
            # Only the world can refuse a value in range: a start or the goal now inside an
            # obstacle, the starts closer than a new min_separation, or a goal circle too
            # small for the fleet at its min_separation (packing bound).
            assert error.field in ("goal", "goal.radius", "start (rover1)", "start (rover2)",
                                   "start (rover1, rover2)", "weights.time"), error
            if error.field == "goal.radius":
                assert name in ("goal.radius", "min_separation"), error
            return
        assert error.field == name, error
        if PARAMETERS[name].kind == "double":
            assert f"{value!r}" in str(error), error
        return
    assert not inside or scenario_to_parameters(scenario)[name] == value
    assert inside, f"{name} = {value!r} was accepted"


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-50, 50), st.floats(-50, 50), st.floats(0.01, 20),
        ),
        max_size=8,
    ),
    st.floats(-50, 50), st.floats(-50, 50),
)
def test_any_valid_world_leaves_starts_outside_obstacles(obstacles, x, y):
    params = {
        "vehicles": ["a"], "start.x": [x], "start.y": [y], "start.yaw": [0.0],
        "goal.x": 25.0, "goal.y": 15.0, "goal.radius": 2.5,
        "obstacles.x": [o[0] for o in obstacles], "obstacles.y": [o[1] for o in obstacles],
        "obstacles.radius": [o[2] for o in obstacles],
    }
    try:
        scenario = scenario_from_parameters(params)
    except ScenarioError as error:
        assert error.field in ("start (a)", "goal")
        return
    for o in scenario.obstacles:
        assert math.hypot(x - o.x, y - o.y) >= o.radius
