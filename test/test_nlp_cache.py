"""The on-disk NLP cache (issue #11, "the first plan of a process"): a warm cache plans what a
cold build plans, and an entry that is corrupt, truncated, for another NLP or for another
source/CasADi version is never used. Real Ipopt solves, real gcc, real files and processes."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from collocation_planner.solve.planner import Planner
from collocation_planner.transcriptions import nlp_cache
from collocation_planner.transcriptions.hermite_simpson.transcription import Transcription
from collocation_planner.transcriptions.layout import ProblemShape, problem_shape
from collocation_planner.transcriptions.nlp_cache import (
    CACHE_ENV,
    DERIVATIVES,
    NlpCache,
    NlpSizes,
    cache_key,
    environment_folder,
)
from collocation_planner.transcriptions.radau.transcription import RadauShape, RadauTranscription

ROOT = Path(__file__).resolve().parent.parent
SEED = ROOT / "config" / "seed_scenario.yaml"
NODES = 21

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs a C compiler")


@pytest.fixture
def small(seed_scenario):
    return seed_scenario.replace(nodes=NODES)


@pytest.fixture(scope="session")
def compiled(tmp_path_factory, seed_scenario) -> Path:
    """A folder holding the compiled entries a plan of the seed at N = 21 builds (compiled
    once per session: a compile takes seconds)."""
    folder = tmp_path_factory.mktemp("compiled")
    cache = NlpCache(folder)
    Planner(cache=cache).plan(seed_scenario.replace(nodes=NODES))
    cache.wait()
    assert cache.stores >= 1 and cache.hits == 0
    return folder


@pytest.fixture
def filled(compiled, tmp_path) -> Path:
    """A copy of :func:`compiled` this test may damage."""
    return Path(shutil.copytree(compiled, tmp_path / "cache"))


def entry(folder: Path, shape) -> tuple[Path, Path]:
    """(library, header) of ``shape``'s Hermite-Simpson NLP in ``folder``."""
    library, header = NlpCache(folder).paths(cache_key(shape, Transcription))
    assert library.exists() and header.exists()
    return library, header


def derivatives(built: Transcription) -> tuple[NlpSizes, dict]:
    sizes = NlpSizes(built.variable_count, built._solver.size1_in(1), built.constraint_count)
    return sizes, {name: built._solver.get_function(name) for name, _ in DERIVATIVES}


def test_a_warm_cache_plans_what_a_cold_build_plans(filled, small):
    cold = Planner(cache=NlpCache(None)).plan(small)
    cache = NlpCache(filled)
    warm = Planner(cache=cache).plan(small)
    cache.wait()
    assert cache.hits >= 1 and (cache.misses, cache.stores) == (0, 0)
    assert cold.success and warm.success
    assert warm.iterations == cold.iterations
    assert warm.final_time == cold.final_time
    np.testing.assert_array_equal(warm.decision, cold.decision)


def test_a_fresh_process_plans_from_the_cache_an_earlier_one_filled(filled, small):
    done = subprocess.run(
        [sys.executable, "-m", "collocation_planner.bench.cache", str(SEED), str(NODES),
         str(filled), "60"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout.splitlines()[-1])
    assert record["cache_hits"] >= 1 and record["cache_stores"] == 0 and record["success"]
    cold = Planner(cache=NlpCache(None)).plan(small)
    assert (record["iterations"], record["final_time"]) == (cold.iterations, cold.final_time)


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncate", "flip", "header", "no library"])
def test_a_damaged_entry_is_ignored_and_rebuilt(filled, small, damage):
    shape = problem_shape(small)
    library, header = entry(filled, shape)
    if damage == "truncate":
        library.write_bytes(library.read_bytes()[:5000])
    elif damage == "flip":
        data = bytearray(library.read_bytes())
        data[len(data) // 2] ^= 0x01
        library.write_bytes(bytes(data))
    elif damage == "header":
        header.write_text("{not json", encoding="utf-8")
    else:
        library.unlink()

    cache = NlpCache(filled)
    rebuilt = Transcription(shape, cache=cache)
    assert not rebuilt.from_cache and (cache.hits, cache.misses) == (0, 1)
    if damage == "truncate":  # and the entry is compiled again, good this time
        rebuilt.save_derivatives()
        cache.wait()
        assert cache.stores == 1
        assert Transcription(shape, cache=NlpCache(filled)).from_cache


@pytest.mark.slow
def test_an_entry_of_another_nlp_is_not_used(tmp_path, small):
    """An entry whose header names this NLP but holds another one: wrong sizes (a larger N)
    or the right sizes with another cost (the penalty term), as a stale entry would."""
    shape = problem_shape(small)
    for other in (dataclasses.replace(shape, nodes=NODES + 2),
                  dataclasses.replace(shape, penalty=True)):
        cache = NlpCache(tmp_path / f"n{other.nodes}-penalty{other.penalty}")
        assert cache.save(cache_key(shape, Transcription), *derivatives(Transcription(other)))
        built = Transcription(shape, cache=cache)
        assert not built.from_cache and cache.misses == 1


def test_an_entry_of_another_version_misses(filled, small):
    """The entry a different source tree or CasADi wrote, under this NLP's file names: its
    header's key is not this one."""
    shape = problem_shape(small)
    _, header = entry(filled, shape)
    document = json.loads(header.read_text(encoding="utf-8"))
    assert Transcription(shape, cache=NlpCache(filled)).from_cache  # as written, it loads
    for other_key in (cache_key(shape, Transcription, sources="0" * 64),
                      cache_key(shape, Transcription, casadi_version="0.0.0")):
        header.write_text(json.dumps({**document, "key": other_key}), encoding="utf-8")
        cache = NlpCache(filled)
        assert not Transcription(shape, cache=cache).from_cache and cache.misses == 1


def test_the_key_changes_with_sources_casadi_kind_and_shape_not_tolerance(small):
    shape = problem_shape(small)
    key = cache_key(shape, Transcription, {"ipopt.tol": 1e-8})
    assert key == cache_key(shape, Transcription, {"ipopt.tol": 1e-6})
    assert key != cache_key(shape, Transcription, sources="0" * 64)
    assert key != cache_key(shape, Transcription, casadi_version="0.0.0")
    assert key != cache_key(shape, Transcription, {"expand": True})
    assert key != cache_key(dataclasses.replace(shape, nodes=NODES + 1), Transcription)
    radau = RadauShape(shape.vehicles, shape.obstacles, 4, 3)
    assert cache_key(radau, RadauTranscription) != cache_key(
        dataclasses.replace(radau, breaks=(0.0, 0.2, 0.5, 0.7, 1.0)), RadauTranscription)


@pytest.mark.slow
def test_an_unwritable_or_missing_folder_or_no_compiler_plans_fine(tmp_path, small):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    created = tmp_path / "not" / "yet" / "there"
    for cache in (NlpCache(blocker / "cache"), NlpCache(created),
                  NlpCache(tmp_path / "no-cc", compiler=str(tmp_path / "no-such-cc"))):
        result = Planner(cache=cache).plan(small)
        cache.wait()
        assert result.success, result.message
        assert cache.hits == 0
        assert cache.stores == (1 if cache.folder == created else 0), cache.folder
    assert list(created.glob("nlp-*.so"))


def test_radau_nlps_are_cached_too(tmp_path):
    shape = RadauShape(2, 3, 5, 3)
    cache = NlpCache(tmp_path)
    cold = RadauTranscription(shape, cache=cache)
    cold.save_derivatives()
    cache.wait()
    warm = RadauTranscription(shape, cache=NlpCache(tmp_path))
    assert warm.from_cache and not cold.from_cache
    z = np.linspace(0.5, 1.5, warm.variable_count)
    p = np.linspace(1.0, 2.0, warm._solver.size1_in(1))
    np.testing.assert_array_equal(
        warm.constraints_and_jacobian(z, p)[1], cold.constraints_and_jacobian(z, p)[1]
    )


def test_a_fleets_per_vehicle_derivatives_are_cached_too(tmp_path):
    """A fleet's Jacobian and Hessian are MX functions evaluating one vehicle's per vehicle
    (separation_derivatives.py); the cache stores them expanded and loads what they give."""
    import casadi as ca

    shape = ProblemShape(vehicles=5, obstacles=1, nodes=6, separation_at_nodes=True,
                         proximal=True)
    cache = NlpCache(tmp_path)
    cold = Transcription(shape, cache=cache)
    cold.save_derivatives()
    cache.wait()
    assert cache.stores == 1
    warm = Transcription(shape, cache=NlpCache(tmp_path))
    assert warm.from_cache and not cold.from_cache
    rng = np.random.default_rng(5)
    z = rng.normal(size=warm.variable_count)
    p = rng.uniform(0.5, 2.0, size=warm._solver.size1_in(1))
    lam_g = rng.normal(size=warm.constraint_count)
    for name, arguments in (("nlp_jac_g", [z, p]), ("nlp_hess_l", [z, p, 0.7, lam_g])):
        loaded, built = (t._solver.get_function(name) for t in (warm, cold))
        for ours, expected in zip(loaded.call(arguments), built.call(arguments)):
            np.testing.assert_allclose(np.asarray(ca.DM(ours)), np.asarray(ca.DM(expected)),
                                       rtol=1e-12, atol=1e-12)


def test_the_environment_chooses_the_folder(monkeypatch, tmp_path):
    monkeypatch.delenv(CACHE_ENV, raising=False)
    assert environment_folder() is None  # off unless asked for
    monkeypatch.setenv(CACHE_ENV, "off")
    assert environment_folder() is None
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    assert environment_folder() == tmp_path
    monkeypatch.setenv(CACHE_ENV, "on")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert environment_folder() == tmp_path / "collocation_planner"
    assert NlpCache.from_environment().folder == tmp_path / "collocation_planner"


# --- whom the cache trusts --------------------------------------------------------------------

OTHER_USER = 65534  # nobody
as_root = pytest.mark.skipif(os.geteuid() != 0, reason="giving a file to another user needs root")


@pytest.fixture
def fresh_log(monkeypatch):
    """Every reason is logged afresh (the cache logs each reason once per process)."""
    monkeypatch.setattr(nlp_cache, "_logged", set())


def cache_warnings(caplog) -> list[str]:
    return [r.getMessage() for r in caplog.records
            if r.name == nlp_cache.__name__ and r.levelno == logging.WARNING]


@pytest.mark.parametrize("how", [
    pytest.param("another owner", marks=as_root), "group-writable", "world-writable",
    pytest.param("planted", marks=as_root),
])
def test_a_folder_others_may_write_is_not_used(filled, small, fresh_log, caplog, how):
    """The entry loads from the folder as it was made; once another user owns the folder or
    others may write to it, nothing in it is loaded and nothing is written to it, and that is
    said once. ``planted``: the whole entry (library and a matching header) and its folder
    belong to another user and the folder is writable by all."""
    shape = problem_shape(small)
    library, header = entry(filled, shape)
    assert Transcription(shape, cache=NlpCache(filled)).from_cache
    if how in ("another owner", "planted"):
        os.chown(filled, OTHER_USER, OTHER_USER)
    if how == "planted":
        for path in (library, header):
            os.chown(path, OTHER_USER, OTHER_USER)
    os.chmod(filled, {"group-writable": 0o770, "world-writable": 0o777,
                      "planted": 0o777}.get(how, 0o755))
    before = sorted(p.name for p in filled.iterdir())
    cache = NlpCache(filled)
    for _ in range(2):
        built = Transcription(shape, cache=cache)
        assert not built.from_cache
        built.save_derivatives()
    cache.wait()
    assert (cache.hits, cache.misses, cache.stores) == (0, 2, 0)
    assert sorted(p.name for p in filled.iterdir()) == before  # nothing written either
    warnings = cache_warnings(caplog)
    assert len(warnings) == 1 and str(filled) in warnings[0], warnings


@pytest.mark.parametrize("how", [
    "library is a link", "header is a link",
    pytest.param("library of another user", marks=as_root),
    pytest.param("header of another user", marks=as_root), "library writable by others",
])
def test_an_entry_that_is_not_a_regular_file_of_this_user_is_not_used(
    filled, small, tmp_path, fresh_log, caplog, how
):
    shape = problem_shape(small)
    library, header = entry(filled, shape)
    target = library if how.startswith("library") else header
    if how.endswith("link"):  # to an identical copy: only the link itself is wrong
        copy = tmp_path / ("copy" + target.suffix)
        shutil.copyfile(target, copy)
        target.unlink()
        target.symlink_to(copy)
    elif how.endswith("another user"):
        os.chown(target, OTHER_USER, OTHER_USER)
    else:
        os.chmod(target, 0o666)
    cache = NlpCache(filled)
    assert not Transcription(shape, cache=cache).from_cache
    assert (cache.hits, cache.misses) == (0, 1)
    warnings = cache_warnings(caplog)
    assert len(warnings) == 1 and target.name in warnings[0], warnings


def test_a_missing_folder_is_made_private_and_entries_are_the_users_alone(
    compiled, tmp_path, small
):
    folder = tmp_path / "not" / "yet" / "cache"
    cache = NlpCache(folder)
    assert not Transcription(problem_shape(small), cache=cache).from_cache
    assert folder.is_dir() and folder.stat().st_mode & 0o777 == 0o700
    for path in entry(compiled, problem_shape(small)):
        assert path.stat().st_mode & 0o777 == 0o600, path


def solve_with_cache(folder: Path, tmp_path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "collocation_planner", "solve", str(SEED), "--nodes", str(NODES),
         "--cache", str(folder), "--output", str(tmp_path / "RESULT.json")],
        cwd=ROOT, capture_output=True, text=True, timeout=240,
    )


@pytest.mark.parametrize("which", ["header", "library"])
def test_a_fifo_in_the_cache_does_not_hang_the_cli(filled, small, tmp_path, which):
    library, header = entry(filled, problem_shape(small))
    target = header if which == "header" else library
    target.unlink()
    os.mkfifo(target)
    try:
        done = solve_with_cache(filled, tmp_path)
    except subprocess.TimeoutExpired:
        pytest.fail(f"solve --cache waited on a FIFO in place of the {which}")
    assert done.returncode == 0, done.stderr
    assert "is not a regular file" in done.stderr


def test_a_truncated_library_with_a_matching_header_does_not_kill_the_process(
    filled, small, tmp_path
):
    """The header's size and checksum are the truncated file's (as the user's own header
    would be for a library cut short after it was written): only the ELF check stands
    between it and a SIGBUS in dlopen."""
    library, header = entry(filled, problem_shape(small))
    data = library.read_bytes()[: library.stat().st_size // 2]
    library.write_bytes(data)
    document = json.loads(header.read_text(encoding="utf-8"))
    document.update(bytes=len(data), sha256=hashlib.sha256(data).hexdigest())
    header.write_text(json.dumps(document), encoding="utf-8")
    done = solve_with_cache(filled, tmp_path)
    assert done.returncode != -signal.SIGBUS, "dlopen of the truncated library: SIGBUS"
    assert done.returncode == 0, done.stderr
    assert "truncated" in done.stderr


def test_an_edit_anywhere_in_the_core_changes_the_key(tmp_path):
    """The source hash covers every sub-package (an edit of the dynamics must not reuse an
    entry), not the ROS layer (a node edit keeps the cache)."""
    def hash_of(edited: str | None) -> str:
        copy = tmp_path / (edited or "none").replace("/", "_")
        shutil.copytree(ROOT / "collocation_planner", copy / "collocation_planner",
                        ignore=shutil.ignore_patterns("__pycache__"))
        if edited is not None:
            with open(copy / "collocation_planner" / edited, "a", encoding="utf-8") as file:
                file.write("\n# edited\n")
        done = subprocess.run(
            [sys.executable, "-c", "from collocation_planner.transcriptions.nlp_cache import "
             "source_hash; print(source_hash())"],
            cwd=copy, capture_output=True, text=True, timeout=120, check=True,
            env={**os.environ, "PYTHONPATH": str(copy)},
        )
        return done.stdout.strip()

    unchanged = hash_of(None)
    assert hash_of("problem/dynamics.py") != unchanged
    assert hash_of("transcriptions/hermite_simpson/transcription.py") != unchanged
    assert hash_of("ros/planner/node.py") == unchanged
