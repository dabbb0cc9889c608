"""plot_plan draws what the paper's figures show: the world, planned (dense cubic + nodes) and
simulated paths of every vehicle, heading and steering against time; failed, empty and
duck-typed results plot too, and the figure saves as a PNG."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from collocation_planner.analysis.plotting import plot_plan, plot_world  # noqa: E402
from collocation_planner.problem.scenario import (  # noqa: E402
    Circle,
    Pose,
    Scenario,
    SolverSettings,
    load_scenario,
)
from collocation_planner.simulation.replay import simulate_plan  # noqa: E402
from collocation_planner.simulation.result import PlanResult  # noqa: E402
from collocation_planner.solve.planner import Planner  # noqa: E402

SEED = Path(__file__).resolve().parents[1] / "config" / "seed_scenario.yaml"
NODES = 21


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner()


@pytest.fixture(scope="module")
def seed() -> Scenario:
    return load_scenario(SEED).replace(nodes=NODES)


@pytest.fixture(scope="module")
def solved(planner, seed):
    result = planner.plan(seed)
    assert result.success, result.message
    return result, simulate_plan(seed, result.vehicles)


def _axes(fig: Figure) -> dict:
    return {ax.get_label(): ax for ax in fig.axes}


def _lines(ax, gid: str) -> list:
    return [line for line in ax.get_lines() if line.get_gid() == gid]


def _circles(ax, gid: str) -> list:
    return [p for p in ax.patches if p.get_gid() == gid]


def test_seed_plan_has_map_heading_and_steering_panels(seed, solved, tmp_path):
    result, simulated = solved
    fig = plot_plan(seed, result, simulated)
    axes = _axes(fig)
    assert {"map", "heading", "steering"} <= set(axes)
    ax_map = axes["map"]
    assert ax_map.get_aspect() == 1.0

    obstacles = _circles(ax_map, "obstacle")
    assert len(obstacles) == len(seed.obstacles)
    assert sorted((c.center, c.radius) for c in obstacles) == sorted(
        ((o.x, o.y), o.radius) for o in seed.obstacles
    )
    (goal,) = _circles(ax_map, "goal")
    assert goal.center == (seed.goal.x, seed.goal.y) and goal.radius == seed.goal.radius
    assert not _circles(ax_map, "obstacle_margin")  # the seed has no margin

    for plan, path in zip(result.vehicles, simulated):
        (planned,) = _lines(ax_map, f"planned:{plan.name}")
        (nodes,) = _lines(ax_map, f"nodes:{plan.name}")
        (sim,) = _lines(ax_map, f"simulated:{plan.name}")
        # Drawn densely from the collocation cubic, passing through every node.
        xs, ys = planned.get_data()
        assert len(xs) > 5 * len(plan.t)
        dense_x, dense_y, _ = plan.states_at(plan.dense_times(20), seed.vehicle)
        np.testing.assert_allclose(xs, dense_x)
        np.testing.assert_allclose(ys, dense_y)
        np.testing.assert_allclose(nodes.get_data()[0], plan.x)
        np.testing.assert_allclose(nodes.get_data()[1], plan.y)
        np.testing.assert_allclose(sim.get_data()[0], path.x)
        assert sim.get_linestyle() != planned.get_linestyle()
        assert _lines(ax_map, f"start:{plan.name}")

        # Heading in degrees, planned and simulated.
        heading = axes["heading"]
        (yaw_nodes,) = _lines(heading, f"nodes:{plan.name}")
        np.testing.assert_allclose(yaw_nodes.get_data()[1], np.degrees(plan.yaw))
        (yaw_sim,) = _lines(heading, f"simulated:{plan.name}")
        np.testing.assert_allclose(yaw_sim.get_data()[1], np.degrees(path.yaw), atol=1e-9)
        assert _lines(heading, f"planned:{plan.name}")

        # Steering in degrees, one vertex per node (linear between nodes).
        (steer,) = _lines(axes["steering"], f"planned:{plan.name}")
        np.testing.assert_allclose(steer.get_data()[0], plan.t)
        np.testing.assert_allclose(steer.get_data()[1], np.degrees(plan.steering))

    limits = sorted(line.get_ydata()[0] for line in _lines(axes["steering"], "steering_limit"))
    assert limits == pytest.approx([-90.0, 90.0])

    title = fig._suptitle.get_text()
    assert f"tf = {result.final_time:.2f} s" in title
    assert f"N = {NODES}" in title
    assert "max plan deviation" in title and "min obstacle clearance" in title

    out = tmp_path / "plan.png"
    fig.savefig(out, dpi=50)
    data = out.read_bytes()
    assert data.startswith(b"\x89PNG") and len(data) > 10_000


def test_simulates_when_no_paths_are_given(seed, solved):
    result, simulated = solved
    fig = plot_plan(seed, result)
    ax_map = _axes(fig)["map"]
    for path in simulated:
        (sim,) = _lines(ax_map, f"simulated:{path.name}")
        np.testing.assert_allclose(sim.get_data()[0], path.x, atol=1e-8)
    bare = plot_plan(seed, result, simulate=False)
    assert not [line for line in bare.axes[0].get_lines() if "simulated" in str(line.get_gid())]


def test_duck_typed_result_with_wrapped_yaw_and_margin(seed, solved):
    """A ROS script's own objects: plain namespaces, yaw wrapped to (-pi, pi]."""
    result, _ = solved
    scenario = seed.replace(obstacle_margin=0.3)
    plan = result.vehicles[0]
    wrapped = np.angle(np.exp(1j * (plan.yaw + 3.0)))  # forces a wrap somewhere
    vehicle = SimpleNamespace(
        name=plan.name, t=list(plan.t), x=list(plan.x), y=list(plan.y), yaw=list(wrapped),
        steering=list(plan.steering),
    )
    duck = SimpleNamespace(
        vehicles=[vehicle], final_time=plan.final_time, success=True, status="received",
        checks=None, nodes=len(plan.t),
    )
    fig = plot_plan(scenario, duck, simulated=())
    axes = _axes(fig)
    assert len(_circles(axes["map"], "obstacle_margin")) == len(scenario.obstacles)
    (yaw_nodes,) = _lines(axes["heading"], f"nodes:{plan.name}")
    steps = np.abs(np.diff(yaw_nodes.get_data()[1]))
    assert steps.max() < 90.0  # unwrapped: no 360 degree jumps
    assert "received" in fig._suptitle.get_text()


def test_failed_result_still_plots_its_vehicles(planner, seed, tmp_path):
    scenario = seed.replace(solver=SolverSettings(max_solve_time=1e-6))
    result = planner.plan(scenario)
    assert not result.success and result.status == "timeout" and result.vehicles
    fig = plot_plan(scenario, result)
    title = fig._suptitle.get_text()
    assert "FAILED" in title and "timeout" in title
    ax_map = _axes(fig)["map"]
    for name in scenario.vehicle_names:
        assert _lines(ax_map, f"planned:{name}") and _lines(ax_map, f"simulated:{name}")
    fig.savefig(tmp_path / "failed.png", dpi=30)
    assert (tmp_path / "failed.png").stat().st_size > 0


def test_non_finite_vehicles_do_not_raise(seed, tmp_path):
    nan = np.full(NODES, np.nan)
    vehicle = SimpleNamespace(name="rover1", t=np.linspace(0, 10, NODES), x=nan, y=nan,
                              yaw=nan, steering=nan)
    broken = SimpleNamespace(name="rover2", t=[0.0], x=[1.0], y=[2.0], yaw=[0.0],
                             steering=None)
    duck = SimpleNamespace(vehicles=(vehicle, broken), final_time=math.nan, success=False,
                           status="Invalid_Number_Detected", checks=None, nodes=NODES)
    fig = plot_plan(seed, duck)
    assert "Invalid_Number_Detected" in fig._suptitle.get_text()
    assert not [g for g in (ln.get_gid() for ln in fig.axes[0].get_lines())
                if str(g).startswith("simulated")]
    fig.savefig(tmp_path / "nan.png", dpi=30)


def test_empty_result_plots_the_world(seed, tmp_path):
    result = PlanResult(
        success=False, status="no_route", message="no route", final_time=math.nan,
        nodes=NODES, iterations=0, build_time_s=0.0, solve_time_s=0.0,
    )
    fig = plot_plan(seed, result)
    axes = _axes(fig)
    assert len(_circles(axes["map"], "obstacle")) == len(seed.obstacles)
    assert not [line for line in axes["map"].get_lines() if "planned" in str(line.get_gid())]
    assert "no_route" in fig._suptitle.get_text() and "tf = n/a" in fig._suptitle.get_text()
    fig.savefig(tmp_path / "empty.png", dpi=30)
    assert (tmp_path / "empty.png").stat().st_size > 0


def test_plot_world_on_a_foreign_axes():
    scenario = Scenario(
        vehicle_names=("a", "b"),
        starts=(Pose(0.0, 0.0, 0.0), Pose(0.0, 5.0, math.pi / 2)),
        goal=Circle(10.0, 0.0, 1.2),  # big enough for two vehicles 2.25 m apart (packing)
        obstacles=(Circle(5.0, 0.0, 1.0),),
        obstacle_margin=0.5,
    )
    fig = Figure()
    ax = fig.add_subplot()
    assert plot_world(ax, scenario) is ax
    gids = sorted(p.get_gid() for p in ax.patches)
    assert gids == ["goal", "obstacle", "obstacle_margin"]
    margin = _circles(ax, "obstacle_margin")[0]
    assert margin.radius == pytest.approx(1.5) and margin.get_linestyle() == "--"
    assert _lines(ax, "start:a") and _lines(ax, "start:b")


def test_vehicle_plan_dataclass_is_accepted_unchanged(seed, solved):
    """plot_plan must not mutate the result it draws."""
    result, simulated = solved
    before = [dataclasses.astuple(v) for v in result.vehicles]
    plot_plan(seed, result, simulated)
    after = [dataclasses.astuple(v) for v in result.vehicles]
    for b, a in zip(before, after):
        for x, y in zip(b, a):
            np.testing.assert_array_equal(x, y)
