"""The collocation method is chosen where every other setting is: in the scenario (file or
parameters), overridden by the CLI flags or the Python API (issue #13)."""

import json
import math

import pytest
from test_cli import SEED, run_cli, write_scenario

from collocation_planner.problem.collocation_method import CollocationMethod
from collocation_planner.problem.scenario import (
    Circle,
    Pose,
    Scenario,
    ScenarioError,
    load_scenario,
    scenario_from_parameters,
    scenario_to_parameters,
)
from collocation_planner.solve.planner import Planner, scenario_shape
from collocation_planner.transcriptions.radau.plan import RadauVehiclePlan
from collocation_planner.transcriptions.radau.transcription import RadauShape


def test_a_scenario_file_chooses_radau_and_its_sizes(tmp_path):
    path = write_scenario(tmp_path, collocation={"nodes": 65, "method": "radau",
                                                 "segments": 12, "degree": 4})
    scenario = load_scenario(path)
    assert (scenario.method, scenario.segments, scenario.degree) == ("radau", 12, 4)
    assert scenario.collocation == CollocationMethod("radau", 12, 4)
    shape = scenario_shape(scenario)
    assert isinstance(shape, RadauShape) and shape.nodes == 12 * 4 + 1
    assert scenario_from_parameters(scenario_to_parameters(scenario)) == scenario
    # A file that says nothing keeps Hermite-Simpson on its N nodes.
    seed = load_scenario(SEED)
    assert seed.method == "hermite_simpson" and scenario_shape(seed).nodes == 65


@pytest.mark.parametrize(
    ("collocation", "field", "shown"),
    [({"method": "gauss"}, "collocation.method", "gauss"),
     ({"method": "radau", "segments": 0}, "collocation.segments", "0"),
     ({"method": "radau", "degree": 2.5}, "collocation.degree", "2.5"),
     ({"method": "radau", "degree": "3"}, "collocation.degree", "'3'"),
     ({"method": "radau", "segments": 128, "degree": 9}, "collocation.segments", "128")],
)
def test_bad_method_keys_in_a_file_are_refused_naming_field_and_value(
    tmp_path, collocation, field, shown
):
    path = write_scenario(tmp_path, collocation={"nodes": 65, **collocation})
    with pytest.raises(ScenarioError) as error:
        load_scenario(path)
    assert error.value.field == field and shown in str(error.value)


def test_a_scenario_field_is_validated_like_the_file_key():
    scenario = load_scenario(SEED)
    with pytest.raises(ScenarioError) as error:
        scenario.replace(method="radau", degree=3.0)
    assert error.value.field == "collocation.degree"
    with pytest.raises(ScenarioError) as error:
        scenario.replace(method="Radau")
    assert error.value.field == "collocation.method" and "Radau" in str(error.value)


def test_the_planner_plans_with_the_scenarios_method_unless_told_otherwise():
    scenario = Scenario(vehicle_names=("solo",), goal=Circle(20.0, 10.0, 2.0),
                        starts=(Pose(2.0, 1.0, math.atan2(9.0, 18.0)),),
                        method="radau", segments=4, degree=2)
    planner = Planner()
    result = planner.plan(scenario)
    assert result.success, result.message
    assert (result.method, result.segments, result.degree, result.nodes) == ("radau", 4, 2, 9)
    assert isinstance(result.vehicles[0], RadauVehiclePlan)
    # The API's per-plan method wins over the scenario's ...
    other = planner.plan(scenario, method=CollocationMethod("hermite_simpson"))
    assert other.success and other.method == "hermite_simpson" and other.nodes == 65
    # ... and so does a Planner's own.
    fixed = Planner(method=CollocationMethod("radau", 3, 3)).plan(scenario)
    assert (fixed.method, fixed.segments, fixed.degree) == ("radau", 3, 3)


def test_cli_flags_override_the_files_method(tmp_path):
    path = write_scenario(tmp_path, collocation={"nodes": 65, "method": "radau",
                                                 "segments": 12, "degree": 4})
    out = tmp_path / "result.json"
    done = run_cli("solve", str(path), "--output", str(out), "--degree", "2")
    assert done.returncode == 0, done.stdout + done.stderr
    document = json.loads(out.read_text())
    assert (document["method"], document["segments"], document["degree"]) == ("radau", 12, 2)
    assert len(document["vehicles"][0]["t"]) == 12 * 2 + 1
    done = run_cli("solve", str(path), "--output", str(out), "--method", "hermite_simpson",
                   "--nodes", "33")
    assert done.returncode == 0, done.stdout + done.stderr
    document = json.loads(out.read_text())
    assert (document["method"], document["nodes"]) == ("hermite_simpson", 33)
