"""The paper's two studies on a small problem: more nodes shrink the deviation between the
simulated and the planned path; a larger control weight gives smoother steering and a longer
final time. Rows have the documented keys and the study files are written."""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402

from collocation_planner.analysis.study import (  # noqa: E402
    format_table,
    plot_study,
    run_node_study,
    run_study,
    run_weight_study,
    write_study,
)
from collocation_planner.problem.scenario import Circle, Pose, Scenario, ScenarioError  # noqa: E402
from collocation_planner.solve.planner import Planner  # noqa: E402

#: One vehicle that must steer around one obstacle to reach the goal: ~0.2 s per plan.
SMALL = Scenario(
    vehicle_names=("solo",),
    starts=(Pose(0.0, 0.0, 0.0),),
    goal=Circle(20.0, 4.0, 1.5),
    obstacles=(Circle(10.0, 1.5, 2.5),),
    nodes=21,
)

COMMON_KEYS = {
    "nodes", "success", "status", "final_time", "iterations", "build_time_s", "solve_time_s",
    "total_time_s", "max_plan_deviation", "min_obstacle_clearance", "min_separation",
    "goal_reached", "steering_variation", "max_steering_step", "max_abs_steering",
}


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner()


@pytest.fixture(scope="module")
def node_rows(planner):
    return run_node_study(SMALL, nodes=(11, 31), planner=planner)


@pytest.fixture(scope="module")
def weight_rows(planner):
    return run_weight_study(SMALL, control_weights=(0.0, 10.0, 50.0), nodes=21, planner=planner)


def test_node_study_rows(node_rows):
    assert [r["nodes"] for r in node_rows] == [11, 31]
    for row in node_rows:
        assert set(row) == COMMON_KEYS
        assert row["success"] and row["goal_reached"], row["status"]
        assert row["total_time_s"] == pytest.approx(row["build_time_s"] + row["solve_time_s"])
        assert row["min_obstacle_clearance"] > -1e-3
        assert math.isinf(row["min_separation"])  # one vehicle


def test_more_nodes_shrink_the_plan_deviation(node_rows):
    coarse, fine = node_rows
    # Hermite-Simpson: the local error falls like h^4; tripling N must cut it well below half.
    assert fine["max_plan_deviation"] < 0.5 * coarse["max_plan_deviation"]
    assert coarse["max_plan_deviation"] > 0.0


def test_weight_study_rows(weight_rows):
    assert [r["control_weight"] for r in weight_rows] == [0.0, 10.0, 50.0]
    for row in weight_rows:
        assert set(row) == COMMON_KEYS | {"control_weight"}
        assert row["nodes"] == 21
        assert row["success"], row["status"]


def test_control_weight_smooths_steering_and_costs_time(weight_rows):
    variation = [r["steering_variation"] for r in weight_rows]
    steps = [r["max_steering_step"] for r in weight_rows]
    final = [r["final_time"] for r in weight_rows]
    assert variation[0] > variation[1] > variation[2]
    assert steps[0] > steps[1] >= steps[2] - 1e-6
    # The paper: a weight on the control cost lengthens the final time.
    assert final[0] < final[1] < final[2]


def test_weight_study_keeps_the_other_weights(planner):
    scenario = SMALL.replace(weights=SMALL.weights.__class__(time=2.0, goal=0.5))
    (row,) = run_weight_study(scenario, control_weights=(5.0,), nodes=11, planner=planner)
    assert row["control_weight"] == 5.0 and row["success"]


def test_bad_values_are_rejected(planner):
    with pytest.raises(ScenarioError):
        run_node_study(SMALL, nodes=(2,), planner=planner)
    with pytest.raises(ScenarioError):
        run_weight_study(SMALL, control_weights=(-1.0,), nodes=11, planner=planner)
    with pytest.raises(ValueError, match="unknown study kind"):
        plot_study([], "speed")


def test_format_table_aligns_columns(weight_rows):
    text = format_table(weight_rows)
    lines = text.splitlines()
    assert len(lines) == 2 + len(weight_rows)
    header = lines[0]
    for column in ("weight", "N", "tf [s]", "max dev [mm]", "sum|dphi| [deg]", "status"):
        assert column in header
    # Right-aligned numbers: every row's tf cell ends where the header's does.
    end = header.index("tf [s]") + len("tf [s]")
    for line, row in zip(lines[2:], weight_rows):
        assert line[:end].endswith(f"{row['final_time']:.3f}")
    assert format_table([]) == "(no rows)"
    nan_row = dict(weight_rows[0], final_time=math.nan, max_plan_deviation=None)
    assert "-" in format_table([nan_row]).splitlines()[2].split()


def test_write_study_writes_json_png_and_table(node_rows, tmp_path):
    rows = [*node_rows, dict(node_rows[0], nodes=5, success=False, final_time=math.nan)]
    paths = write_study("nodes", rows, tmp_path / "out")
    assert set(paths) == {"json", "png", "txt"}
    assert {p.name for p in paths.values()} == {
        "study_nodes.json", "study_nodes.png", "study_nodes.txt",
    }
    document = json.loads(paths["json"].read_text())
    assert document["kind"] == "nodes"
    assert [r["nodes"] for r in document["rows"]] == [11, 31, 5]
    assert document["rows"][2]["final_time"] is None  # NaN -> null, valid JSON
    assert document["rows"][0]["min_separation"] is None  # inf -> null
    assert paths["png"].read_bytes().startswith(b"\x89PNG")
    assert paths["png"].stat().st_size > 10_000
    assert paths["txt"].read_text() == format_table(rows) + "\n"


def test_plot_study_axes(node_rows, weight_rows):
    fig = plot_study(node_rows, "nodes")
    titles = [ax.get_title() for ax in fig.axes]
    assert any("final time" in t for t in titles)
    assert any("simulated vs planned" in t for t in titles)
    fig = plot_study(weight_rows, "weights")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert "total steering variation [deg]" in labels and "final time tf [s]" in labels


def test_run_study_prints_and_writes(planner, tmp_path, capsys):
    rows = run_study("weights", SMALL, tmp_path, values=[0.0, 20.0], planner=planner)
    assert [r["control_weight"] for r in rows] == [0.0, 20.0]
    assert all(r["nodes"] == 67 for r in rows)  # the paper's N for this study
    out = capsys.readouterr().out
    assert format_table(rows) in out
    assert (tmp_path / "study_weights.json").exists()
    assert (tmp_path / "study_weights.png").exists()
    assert (tmp_path / "study_weights.txt").exists()
    rows = run_study("nodes", SMALL, tmp_path, values=[11.0], planner=planner)  # CLI floats
    assert rows[0]["nodes"] == 11
