"""ament_flake8 (the ROS 2 linter) over the package, the tests, scripts and tools, with the
settings of ``setup.cfg``'s ``[flake8]`` section (ament's, agreeing with ``ruff.toml``)."""

from __future__ import annotations

from pathlib import Path

import pytest

ament_flake8 = pytest.importorskip("ament_flake8.main", reason="ros-jazzy-ament-flake8 missing")

ROOT = Path(__file__).resolve().parent.parent
CHECKED = ("collocation_planner", "test", "scripts", "tools")


@pytest.mark.linter
def test_flake8_finds_nothing() -> None:
    rc, errors = ament_flake8.main_with_errors(
        argv=["--config", str(ROOT / "setup.cfg"), *(str(ROOT / p) for p in CHECKED)]
    )
    assert rc == 0, f"{len(errors)} flake8 errors:\n" + "\n".join(errors)
