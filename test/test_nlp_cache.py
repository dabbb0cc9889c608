"""The on-disk NLP cache (issue #11, "the first plan of a process"): a warm cache plans what a
cold build plans, and an entry that is corrupt, truncated, for another NLP or for another
source/CasADi version is never used. Real Ipopt solves, real files, real processes."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from collocation_planner.layout import problem_shape
from collocation_planner.nlp_cache import (
    CACHE_ENV,
    DERIVATIVES,
    NlpCache,
    NlpSizes,
    cache_key,
    environment_folder,
)
from collocation_planner.planner import Planner
from collocation_planner.transcription import Transcription
from collocation_planner.transcription_radau import RadauShape, RadauTranscription

ROOT = Path(__file__).resolve().parent.parent
SEED = ROOT / "config" / "seed_scenario.yaml"
NODES = 21


@pytest.fixture
def small(seed_scenario):
    return seed_scenario.replace(nodes=NODES)


def filled(folder: Path, shape) -> NlpCache:
    """A cache in ``folder`` holding the NLP of ``shape``."""
    cache = NlpCache(folder)
    built = Transcription(shape, cache=cache)
    assert not built.from_cache
    built.save_derivatives()
    cache.wait()
    assert cache.stores == 1
    return cache


def test_a_warm_cache_plans_what_a_cold_build_plans(tmp_path, small):
    cold = Planner(cache=NlpCache(None)).plan(small)
    first = NlpCache(tmp_path)
    Planner(cache=first).plan(small)
    first.wait()
    assert first.hits == 0 and first.stores >= 1  # every NLP the plan built
    again = NlpCache(tmp_path)
    warm = Planner(cache=again).plan(small)
    again.wait()
    assert (again.hits, again.misses, again.stores) == (first.stores, 0, 0)
    assert cold.success and warm.success
    assert warm.iterations == cold.iterations
    assert warm.final_time == cold.final_time
    np.testing.assert_array_equal(warm.decision, cold.decision)


def test_a_fresh_process_plans_from_the_cache_an_earlier_one_filled(tmp_path):
    def child() -> dict:
        done = subprocess.run(
            [sys.executable, "-m", "collocation_planner.cache_bench", str(SEED), str(NODES),
             str(tmp_path), "60"],
            cwd=ROOT, capture_output=True, text=True, timeout=300,
        )
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout.splitlines()[-1])

    first, second = child(), child()
    assert first["cache_hits"] == 0 and first["cache_stores"] >= 1
    assert (second["cache_hits"], second["cache_stores"]) == (first["cache_stores"], 0)
    assert first["success"] and second["success"]
    assert (second["iterations"], second["final_time"]) == (
        first["iterations"], first["final_time"])


@pytest.mark.parametrize("damage", ["truncate", "flip", "header", "empty"])
def test_a_damaged_entry_is_ignored_and_rebuilt(tmp_path, small, damage):
    shape = problem_shape(small)
    filled(tmp_path, shape)
    (entry,) = tmp_path.glob("nlp-*.casadi")
    data = bytearray(entry.read_bytes())
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        data[-100] ^= 0x01
    elif damage == "header":
        data[:20] = b"x" * 20
    else:
        data = bytearray()
    entry.write_bytes(bytes(data))

    cache = NlpCache(tmp_path)
    rebuilt = Transcription(shape, cache=cache)
    assert not rebuilt.from_cache and (cache.hits, cache.misses) == (0, 1)
    rebuilt.save_derivatives()
    cache.wait()
    assert Transcription(shape, cache=NlpCache(tmp_path)).from_cache  # replaced by a good one


def test_an_entry_of_another_nlp_is_not_used(tmp_path, small):
    """An entry whose header names this NLP but holds another one: wrong sizes (a larger N)
    or the right sizes with another cost (the penalty term), as a stale entry would."""
    shape = problem_shape(small)
    for other in (dataclasses.replace(shape, nodes=NODES + 2),
                  dataclasses.replace(shape, penalty=True)):
        cache = NlpCache(tmp_path / f"n{other.nodes}-penalty{other.penalty}")
        donor = Transcription(other)
        functions = {name: donor._solver.get_function(name) for name, _ in DERIVATIVES}
        sizes = NlpSizes(donor.variable_count, donor._solver.size1_in(1),
                         donor.constraint_count)
        assert cache.save(cache_key(shape, Transcription), sizes, functions)
        built = Transcription(shape, cache=cache)
        assert not built.from_cache and cache.misses == 1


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


def test_an_entry_of_another_version_misses(tmp_path, small):
    """The entry a different source tree or CasADi wrote, under this NLP's file name: its
    header's key is not this one."""
    shape = problem_shape(small)
    for other_key in (cache_key(shape, Transcription, sources="0" * 64),
                      cache_key(shape, Transcription, casadi_version="0.0.0")):
        cache = NlpCache(tmp_path)
        donor = Transcription(shape)
        functions = {name: donor._solver.get_function(name) for name, _ in DERIVATIVES}
        sizes = NlpSizes(donor.variable_count, donor._solver.size1_in(1),
                         donor.constraint_count)
        assert cache.save(other_key, sizes, functions)
        cache.path(other_key).replace(cache.path(cache_key(shape, Transcription)))
        assert not Transcription(shape, cache=cache).from_cache and cache.misses == 1


def test_an_unwritable_or_missing_folder_plans_fine(tmp_path, small):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    for folder in (blocker / "cache", tmp_path / "not" / "yet" / "there"):
        cache = NlpCache(folder)
        result = Planner(cache=cache).plan(small)
        cache.wait()
        assert result.success, result.message
        assert cache.hits == 0
    assert NlpCache(blocker / "cache").stores == 0
    assert list((tmp_path / "not" / "yet" / "there").glob("nlp-*.casadi"))  # created


def test_radau_nlps_are_cached_too(tmp_path, small):
    shape = RadauShape(2, 3, 6, 3)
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
