"""Property-based: random scenario parameters give a valid Scenario or a ScenarioError naming
a parameter, never another exception."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from collocation_planner.scenario import (
    PARAMETER_DEFAULTS,
    Scenario,
    ScenarioError,
    scenario_from_parameters,
)

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(min_value=-10**6, max_value=10**6),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300]),
)
junk = st.one_of(st.none(), st.text(max_size=5), st.booleans(), st.lists(st.text(max_size=3)))
values = st.one_of(numbers, st.lists(numbers, max_size=4), junk)
names = st.lists(
    st.one_of(st.sampled_from(["rover1", "rover2", "r3"]), st.text(max_size=6)), max_size=4
)


@st.composite
def parameter_dicts(draw):
    params = {
        "vehicles": draw(st.one_of(names, junk)),
        "start.x": draw(st.lists(numbers, max_size=4)),
        "start.y": draw(st.lists(numbers, max_size=4)),
        "start.yaw": draw(st.lists(numbers, max_size=4)),
        "goal.x": draw(numbers),
        "goal.y": draw(numbers),
    }
    for name in draw(st.lists(st.sampled_from(sorted(PARAMETER_DEFAULTS)), max_size=6)):
        params[name] = draw(values)
    for name in draw(st.lists(st.sampled_from(sorted(params)), max_size=2)):
        params.pop(name, None)
    return params


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(parameter_dicts())
def test_random_parameters_validate_or_raise_a_named_error(params):
    try:
        scenario = scenario_from_parameters(params)
    except ScenarioError as error:
        assert error.field
        assert error.field.split(" ")[0].split("[")[0] in PARAMETER_DEFAULTS or error.field in (
            "obstacles", "start", "goal", "--nodes",
        ) or error.field.startswith(("start", "obstacles"))
        return
    assert isinstance(scenario, Scenario)
    assert len(scenario.starts) == len(scenario.vehicle_names) >= 1
    assert scenario.goal.radius > 0 and math.isfinite(scenario.goal.x)
    assert all(o.radius > 0 for o in scenario.obstacles)
    assert scenario.nodes >= 3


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
