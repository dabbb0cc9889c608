"""The offline CLI: exit codes, RESULT.json, figure, clear errors and no traceback."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
SEED = ROOT / "config" / "seed_scenario.yaml"


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "collocation_planner", *args],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )


def write_scenario(tmp_path: Path, **changes) -> Path:
    document = yaml.safe_load(SEED.read_text())
    document["/**"]["ros__parameters"].update(changes)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def test_solve_writes_the_documented_result_and_figure(tmp_path):
    result_path, figure = tmp_path / "result.json", tmp_path / "fig.png"
    done = run_cli("solve", str(SEED), "--output", str(result_path), "--plot", str(figure),
                   "--nodes", "37")
    assert done.returncode == 0, done.stderr
    result = json.loads(result_path.read_text())
    for key, kind in [("success", bool), ("status", str), ("message", str),
                      ("final_time", float), ("nodes", int), ("iterations", int),
                      ("build_time_s", float), ("solve_time_s", float)]:
        assert isinstance(result[key], kind), key
    assert result["success"] and result["nodes"] == 37
    assert [v["name"] for v in result["vehicles"]] == ["rover1", "rover2"]
    for vehicle in result["vehicles"]:
        for key in ("t", "x", "y", "yaw", "steering"):
            assert len(vehicle[key]) == 37
        assert vehicle["t"][-1] == result["final_time"]
    checks = result["checks"]
    assert checks["goal_reached"] is True
    assert checks["min_obstacle_clearance"] >= -1e-3
    assert checks["min_separation"] >= 2.25 - 1e-3
    assert set(checks) == {"goal_reached", "min_obstacle_clearance", "min_separation",
                           "max_plan_deviation"}
    assert figure.stat().st_size > 10_000
    assert "Traceback" not in done.stderr


def test_invalid_scenario_exits_2_naming_the_parameter_and_writes_nothing(tmp_path):
    bad = write_scenario(tmp_path, goal={"x": 25.0, "y": 15.0, "radius": -2.5})
    out = tmp_path / "result.json"
    done = run_cli("solve", str(bad), "--output", str(out))
    assert done.returncode == 2
    assert "goal.radius" in done.stderr and "-2.5" in done.stderr
    assert "Traceback" not in done.stderr
    assert not out.exists()


def test_a_goal_too_small_for_the_fleet_exits_2_naming_the_radius_it_needs(tmp_path):
    # Two vehicles 2.25 m apart need a goal radius of 1.125 m (the packing bound).
    bad = write_scenario(tmp_path, goal={"x": 25.0, "y": 15.0, "radius": 1.0})
    out = tmp_path / "result.json"
    done = run_cli("solve", str(bad), "--output", str(out))
    assert done.returncode == 2, done.stderr
    assert "'goal.radius' = 1.0" in done.stderr and "1.125 m" in done.stderr, done.stderr
    assert "Traceback" not in done.stderr
    assert not out.exists()


def test_unequal_vehicle_lists_and_bad_nodes_exit_2(tmp_path):
    bad = write_scenario(tmp_path, start={"x": [0.0, 0.0], "y": [0.0], "yaw": [0.0, 0.0]})
    done = run_cli("solve", str(bad), "--output", str(tmp_path / "r.json"))
    assert done.returncode == 2 and "start.y" in done.stderr
    done = run_cli("solve", str(SEED), "--output", str(tmp_path / "r.json"), "--nodes", "2")
    assert done.returncode == 2 and "--nodes" in done.stderr and "2" in done.stderr


def test_unreachable_goal_exits_1_with_the_reason_in_the_result(tmp_path):
    ring = [(25.0 + 4.5 * c, 15.0 + 4.5 * s) for c, s in
            [(1, 0), (0.7071, 0.7071), (0, 1), (-0.7071, 0.7071), (-1, 0),
             (-0.7071, -0.7071), (0, -1), (0.7071, -0.7071)]]
    enclosed = write_scenario(
        tmp_path,
        obstacles={"x": [p[0] for p in ring], "y": [p[1] for p in ring], "radius": [2.0] * 8},
    )
    out = tmp_path / "result.json"
    done = run_cli("solve", str(enclosed), "--output", str(out))
    assert done.returncode == 1
    result = json.loads(out.read_text())
    assert result["success"] is False and result["status"] == "no_route"
    assert "rover1" in result["message"]


def test_bench_subcommand_takes_its_own_options(tmp_path):
    out = tmp_path / "bench.json"
    done = run_cli("bench", "--quick", "--nodes", "21", "--no-baselines", "--no-fleet",
                   "--output", str(out))
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert [row["nodes"] for row in report["rows"]] == [21]



def test_solve_cache_flags(tmp_path):
    """--cache DIR keeps the built NLPs for the next call, which plans the same; --no-cache
    writes nothing even when the environment names a folder."""
    folder = tmp_path / "cache"
    first, second = tmp_path / "first.json", tmp_path / "second.json"
    written = []
    for out in (first, second):
        done = run_cli("solve", str(SEED), "--output", str(out), "--nodes", "21",
                       "--cache", str(folder))
        assert done.returncode == 0, done.stderr
        # The CLI has exited; the detached compile it started puts the entry in place.
        deadline = time.monotonic() + 240
        while list(folder.glob("*.lock")) and time.monotonic() < deadline:
            time.sleep(0.2)
        written.append({p.name: p.stat().st_mtime_ns for p in folder.glob("nlp-*")})
    assert written[0] and written[1] == written[0]  # the second call loaded, rewrote nothing
    a, b = (json.loads(p.read_text()) for p in (first, second))
    assert (a["iterations"], a["final_time"]) == (b["iterations"], b["final_time"])

    elsewhere = tmp_path / "env-cache"
    done = subprocess.run(
        [sys.executable, "-m", "collocation_planner", "solve", str(SEED), "--output",
         str(tmp_path / "third.json"), "--nodes", "21", "--no-cache"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**os.environ, "COLLOCATION_PLANNER_CACHE": str(elsewhere)},
    )
    assert done.returncode == 0, done.stderr
    assert not elsewhere.exists()


def assert_refused_before_solving(done: subprocess.CompletedProcess, *shown: str) -> None:
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr and len(done.stderr) < 2000, done.stderr
    assert all(text in done.stderr for text in shown), done.stderr
    assert "result:" not in done.stdout and "iterations" not in done.stdout, done.stdout


def test_an_output_that_cannot_be_written_exits_2_before_solving(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for output in (tmp_path, blocker / "result.json", blocker / "deeper" / "result.json"):
        done = run_cli("solve", str(SEED), "--nodes", "21", "--output", str(output))
        assert_refused_before_solving(done, "--output", str(output))
    figure = blocker / "fig.png"
    done = run_cli("solve", str(SEED), "--nodes", "21", "--output",
                   str(tmp_path / "result.json"), "--plot", str(figure))
    assert_refused_before_solving(done, "--plot", str(figure))
    assert not (tmp_path / "result.json").exists()


def test_a_figure_of_an_unknown_format_exits_2_before_solving(tmp_path):
    result = tmp_path / "result.json"
    done = run_cli("solve", str(SEED), "--nodes", "21", "--output", str(result),
                   "--plot", str(tmp_path / "x.xyz"))
    assert_refused_before_solving(done, "--plot", "x.xyz", ".png", ".svg")
    assert not result.exists()


def test_files_no_one_should_parse_exit_2_at_once_naming_the_file(tmp_path):
    seed = SEED.read_text()
    bomb = tmp_path / "bomb.yaml"  # 9**8 = 43 million numbers behind one key, in 1.3 kB
    levels = ["bomb:", f"  l0: &l0 [{', '.join(['1.0'] * 9)}]"]
    levels += [f"  l{k}: &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]" for k in range(1, 9)]
    bomb.write_text("\n".join(levels) + "\n" + seed.replace("min_separation: 2.25",
                                                            "min_separation: *l8"))
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes(seed.encode() + "# caf\xe9\n".encode("latin-1"))
    twice = tmp_path / "twice.yaml"
    twice.write_text(seed.replace("min_separation: 2.25", "min_separation: 2.25\n"
                                                          "    min_separation: 9.0"))
    huge = tmp_path / "huge.yaml"
    with open(huge, "w") as file:
        file.write(seed)
        file.write("# padding to 100 MB\n" * 5_000_000)
    for path, shown in ((bomb, "aliases"), (latin1, "UTF-8"), (twice, "twice"),
                        (huge, "larger than")):
        done = run_cli("solve", str(path), "--output", str(tmp_path / "result.json"))
        assert_refused_before_solving(done, str(path), shown)
