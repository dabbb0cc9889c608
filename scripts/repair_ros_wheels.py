"""Repair the CMake exports of the ROS 2 wheels so that packages can be built against them.

Why: the ``ros-jazzy-*`` wheels are built in a manylinux container, and about 20 exported
CMake files (``share/*/cmake/*__rosidl_generator_pyExport.cmake``) keep that container's
include paths (``/opt/python/cp311-cp311/include/python3.11`` and the numpy include under
it) in ``INTERFACE_INCLUDE_DIRECTORIES``. CMake refuses such an imported target ("Imported
target ... includes non-existent path"), so ``rosidl_generate_interfaces`` of our own
``collocation_planner_msgs`` cannot configure. This script rewrites those paths to the
Python and numpy include directories of the interpreter that runs it (the venv's).

It is idempotent: a file already pointing at existing directories is left as it is. Run it
after every ``pip install`` (the Makefile's setup step does):

    .venv/bin/python scripts/repair_ros_wheels.py [PREFIX]

PREFIX is where the wheels put ``share/`` (default: ``sys.prefix``, the venv).
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

PATTERN = "share/*/cmake/*__rosidl_generator_pyExport.cmake"
_LINE = re.compile(r'(INTERFACE_INCLUDE_DIRECTORIES\s+")([^"]*)(")')
_PYTHON_INCLUDE = re.compile(r"/include/python\d+\.\d+$")
_NUMPY_INCLUDE = re.compile(r"/numpy/(_core|core)/include$")


def include_directories() -> tuple[str, str]:
    """This interpreter's Python and numpy include directories (both must exist)."""
    import numpy

    python_include = sysconfig.get_paths()["include"]
    numpy_include = numpy.get_include()
    for path in (python_include, numpy_include):
        if not Path(path).is_dir():
            raise SystemExit(f"repair_ros_wheels: include directory {path} does not exist")
    if not (Path(python_include) / "Python.h").is_file():
        raise SystemExit(f"repair_ros_wheels: no Python.h in {python_include} (install the "
                         "Python development headers)")
    return python_include, numpy_include


def repair_text(text: str, python_include: str, numpy_include: str) -> str:
    """``text`` with every missing Python/numpy include directory replaced by ours."""

    def fix(entry: str) -> str:
        if Path(entry).exists():
            return entry
        if _PYTHON_INCLUDE.search(entry):
            return python_include
        if _NUMPY_INCLUDE.search(entry):
            return numpy_include
        return entry

    def fix_line(match: re.Match[str]) -> str:
        entries = [fix(entry) for entry in match.group(2).split(";")]
        return match.group(1) + ";".join(entries) + match.group(3)

    return _LINE.sub(fix_line, text)


def repair(prefix: Path) -> tuple[int, int]:
    """Repair every export file under ``prefix``; (files seen, files rewritten)."""
    python_include, numpy_include = include_directories()
    files = sorted(prefix.glob(PATTERN))
    changed = 0
    for path in files:
        text = path.read_text(encoding="utf-8")
        fixed = repair_text(text, python_include, numpy_include)
        if fixed != text:
            path.write_text(fixed, encoding="utf-8")
            changed += 1
    return len(files), changed


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    prefix = Path(args[0]) if args else Path(sys.prefix)
    seen, changed = repair(prefix)
    if seen == 0:
        print(f"repair_ros_wheels: no {PATTERN} under {prefix}", file=sys.stderr)
        return 1
    print(f"repair_ros_wheels: {changed} of {seen} CMake exports rewritten under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
