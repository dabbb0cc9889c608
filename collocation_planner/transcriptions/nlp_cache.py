"""Built NLP derivatives kept on disk as compiled code, so that a new process does not pay for
them again.

What is cached, and why that and not the solver: most of a cold NLP build is CasADi generating
the derivative functions Ipopt needs (the objective gradient, the constraint Jacobian and the
Lagrangian's Hessian: about 0.8 of the build at N = 65 and 0.9 at N = 257; the SX graph of the
constraints is the rest). The solver itself cannot be stored: its iteration callback
(:class:`~.ipopt_monitor.IterationMonitor`) is Python. So the three derivative functions are
stored and the solver is built from them (:meth:`~.transcription.Transcription._build_solver`).

Stored as what (docs/performance.md, "NLP cache"): CasADi's serialisation was measured first
and saves nothing, because reading a serialised SX function rebuilds its expression graph,
which costs what the AD spends generating it. Compiled C code loads in milliseconds, so an
entry is a shared library: CasADi generates the C source (work vector on the heap), it is cut
into functions of :data:`CHUNK_STATEMENTS` statements in translation units of
:data:`UNIT_STATEMENTS` (gcc's time and memory grow faster than linearly with a function's
and a file's size: one function for N = 257 took 2 min and 5 GB), and a detached, niced child
process compiles it (:data:`COMPILE_FLAGS`) one unit at a time after the plan that built the
NLP: about 50 s of CPU and 120 MB for N = 257. The next process finds it. Without a C
compiler nothing is stored (logged once).

Where: ``$COLLOCATION_PLANNER_CACHE``: unset, empty or ``off``: no cache (the default, since
an entry costs that compile); ``on``: ``$XDG_CACHE_HOME/collocation_planner`` (else
``~/.cache/collocation_planner``); anything else: that folder. A missing folder is created
0700 (its missing parents with the umask, as pip does); one that cannot be created or written
to only means nothing is kept.

Whom it trusts (docs/nlp_cache_security.md): an entry is machine code this process runs, so
the cache is used only from a folder owned by the current user and not writable by group or
others (else it is disabled, logged once, as pip does with a cache it does not own), and an
entry only if it is a regular file owned by the user and not writable by group or others,
opened without following a link and without blocking (a FIFO is refused, not waited on) and
read from the descriptor that was checked. A library must be a complete ELF file for this
machine (every segment and the section table inside the file: ``dlopen`` of a truncated one
dies of SIGBUS) and match its header's size and SHA-256; the verified bytes are then copied to
a private file that is what is loaded, so nothing can swap the file between check and load.

One entry per :func:`cache_key`: the problem shape, the transcription class, the CasADi
version, the CasADi-level solver options and a hash of the package's source files (any edit
of the package invalidates every entry, which is coarser than needed but never stale). An
entry is the library and a JSON header (key, the library's size and SHA-256, the NLP sizes),
each written to a temporary name and renamed, the header last. On load it is trusted only if
the header's key, size and checksum match, the library loads, its functions have the NLP's
sizes and they give the same f and g as the freshly built constraint graph at a test point.
Anything else is a miss: the NLP is built as without a cache (logged once per reason) and the
entry compiled again.

Nothing here imports ROS.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import logging
import os
import re
import shutil
import stat
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

__all__ = [
    "CACHE_ENV",
    "DERIVATIVES",
    "NlpCache",
    "cache_key",
    "default_folder",
    "environment_folder",
    "source_files",
    "source_hash",
]

_LOG = logging.getLogger(__name__)

#: The environment variable naming the cache folder ("on": the default folder).
CACHE_ENV = "COLLOCATION_PLANNER_CACHE"

#: The derivative functions an Ipopt solver is built from: (name in the solver, option name).
DERIVATIVES = (("nlp_grad_f", "grad_f"), ("nlp_jac_g", "jac_g"), ("nlp_hess_l", "hess_lag"))

#: Version of the file layout below; part of the key.
FORMAT = 1

#: The package's folder (``collocation_planner/``); this module lives in a sub-package.
_PACKAGE = Path(__file__).resolve().parents[1]
_logged: set[str] = set()
_logged_lock = threading.Lock()


def _log_once(reason: str, message: str) -> None:
    """Warn about ``reason`` the first time this process meets it (a cache that cannot be
    used says so once, not at every plan)."""
    with _logged_lock:
        if reason in _logged:
            return
        _logged.add(reason)
    _LOG.warning("NLP cache: %s", message)


def default_folder() -> Path:
    """``$XDG_CACHE_HOME/collocation_planner``, else ``~/.cache/collocation_planner``."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "collocation_planner"


def environment_folder() -> Path | None:
    """The folder ``$COLLOCATION_PLANNER_CACHE`` asks for (None: no cache)."""
    chosen = os.environ.get(CACHE_ENV, "").strip()
    if chosen.lower() in ("", "off", "none", "0"):
        return None
    return default_folder() if chosen.lower() in ("on", "1", "default") else Path(chosen)


_source_hash: str | None = None


def source_files() -> list[Path]:
    """The package's core source files, every ``*.py`` in it and its sub-packages except
    the ROS layer (``ros/``), in a fixed order."""
    return sorted(path for path in _PACKAGE.rglob("*.py")
                  if path.relative_to(_PACKAGE).parts[0] != "ros")


def source_hash() -> str:
    """SHA-256 of :func:`source_files`, by path and content. All of them, not a list of the
    modules that build the NLP today: a list would go stale when a new module starts shaping
    the NLP."""
    global _source_hash
    if _source_hash is None:
        digest = hashlib.sha256()
        for path in source_files():
            name = path.relative_to(_PACKAGE).as_posix()
            digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
        _source_hash = digest.hexdigest()
    return _source_hash


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    return repr(value)


def cache_key(
    shape: Any,
    kind: type,
    options: dict | None = None,
    *,
    sources: str | None = None,
    casadi_version: str | None = None,
) -> str:
    """The cache key (hex SHA-256) of the NLP of ``shape`` built by class ``kind``.

    Args:
        shape: a frozen dataclass (:class:`~.layout.ProblemShape` or
            :class:`~.transcription_radau.RadauShape`).
        kind: the transcription class.
        options: the solver options; the Ipopt ones (``ipopt.*``) do not change the
            derivative functions and are left out, so every tolerance shares an entry.
        sources, casadi_version: default :func:`source_hash` and ``casadi.__version__``.
    """
    casadi_options = {
        k: v for k, v in (options or {}).items()
        if not k.startswith("ipopt.") and k not in ("print_time", "iteration_callback")
    }
    description = {
        "format": FORMAT,
        "kind": f"{kind.__module__}.{kind.__qualname__}",
        "shape": type(shape).__name__,
        "fields": _jsonable(dataclasses.asdict(shape)),
        "casadi": casadi_version or ca.__version__,
        "sources": sources or source_hash(),
        "options": _jsonable(casadi_options),
    }
    text = json.dumps(description, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclasses.dataclass(frozen=True)
class NlpSizes:
    """What a cached entry must fit: decision variables, parameters, constraints."""

    variables: int
    parameters: int
    constraints: int


class NlpCache:
    """The on-disk store of compiled derivative functions, one entry per :func:`cache_key`.

    Args:
        folder: where the entries live; None disables the cache (every load misses, nothing
            is written).
        compiler: the C compiler (default ``$CC``, else ``gcc``).

    ``hits`` and ``misses`` count this object's loads; ``stores`` the entries its compiles
    put in place, as far as :meth:`save` or :meth:`wait` saw them finish.
    """

    def __init__(self, folder: str | Path | None, compiler: str | None = None) -> None:
        self.folder = Path(folder).expanduser() if folder is not None else None
        self.compiler = compiler or os.environ.get("CC") or "gcc"
        self.hits = 0
        self.misses = 0
        self.stores = 0
        self._threads: list[threading.Thread] = []
        self._children: list[subprocess.Popen] = []
        self._lock = threading.Lock()

    @classmethod
    def from_environment(cls) -> NlpCache:
        """The cache ``$COLLOCATION_PLANNER_CACHE`` asks for (:func:`environment_folder`)."""
        return cls(environment_folder())

    @property
    def enabled(self) -> bool:
        return self.folder is not None

    def paths(self, key: str) -> tuple[Path, Path]:
        """(library, header) of ``key`` (the folder must be set)."""
        assert self.folder is not None
        stem = self.folder / f"nlp-{key[:32]}"
        return stem.with_suffix(".so"), stem.with_suffix(".json")

    # -----------------------------------------------------------------------------------------

    def load(
        self, key: str, sizes: NlpSizes, reference: ca.Function
    ) -> dict[str, ca.Function] | None:
        """The derivative functions stored under ``key`` ({solver name: Function}), or None.

        ``reference`` is the freshly built (z, p) -> (f, g): a stored entry must give the
        same values at a test point, which catches an entry that fits the sizes but not the
        NLP. Every failure is a miss, logged once per reason.
        """
        if self.folder is None:
            return None
        library, header_path = self.paths(key)
        try:
            folder = _open_folder(self.folder)
        except _Rejected as error:
            return self._reject(error.reason, str(error))
        try:
            try:
                header = _read_entry(folder, header_path, HEADER_LIMIT)
            except FileNotFoundError:
                self._count(hit=False)
                return None
            try:
                data = _read_entry(folder, library, LIBRARY_LIMIT)
            except FileNotFoundError:
                raise _Rejected("unreadable", "the library is missing") from None
            functions = _open(data, header, key, sizes, reference)
        except _Rejected as error:
            return self._reject(error.reason, f"ignoring {library}: {error}; building the NLP")
        finally:
            os.close(folder)
        self._count(hit=True)
        return functions

    def _reject(self, reason: str, message: str) -> None:
        _log_once(reason, message)
        self._count(hit=False)
        return None

    def _count(self, hit: bool) -> None:
        with self._lock:
            if hit:
                self.hits += 1
            else:
                self.misses += 1

    def save(self, key: str, sizes: NlpSizes, functions: dict[str, ca.Function]) -> bool:
        """Compile ``functions`` into the entry of ``key`` and wait for it; whether it is in
        place. An unwritable folder or a missing compiler is logged once, never raised."""
        child = self._start(key, sizes, functions)
        return child is not None and self._finished(child)

    def save_later(
        self, key: str, sizes: NlpSizes, functions: dict[str, ca.Function]
    ) -> None:
        """:meth:`save` without waiting: the C source is generated on a thread and compiled
        by a detached child, which finishes even if this process exits first (a CLI call
        leaves its entry for the next one)."""
        if self.folder is None:
            return

        def start() -> None:
            try:
                child = self._start(key, sizes, functions)
            except Exception as error:  # noqa: BLE001 - a cache must never break a plan
                _log_once("generate", f"cannot generate an entry ({error}); not caching")
                return
            if child is not None:
                with self._lock:
                    self._children.append(child)

        thread = threading.Thread(target=start, name="nlp-cache-save")
        with self._lock:
            self._threads = [t for t in self._threads if t.is_alive()]
            self._threads.append(thread)
        thread.start()

    def wait(self, timeout_s: float | None = None) -> None:
        """Wait for the compiles started so far (tests, benchmarks)."""
        with self._lock:
            threads = list(self._threads)
        for thread in threads:
            thread.join(timeout_s)
        with self._lock:
            children, self._children = self._children, []
        for child in children:
            self._finished(child, timeout_s)

    def _finished(self, child: subprocess.Popen, timeout_s: float | None = None) -> bool:
        try:
            code = child.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return False
        if code == 0:
            with self._lock:
                self.stores += 1
            return True
        _log_once("compile", f"compiling an entry failed (exit {code}; log kept in "
                             f"{self.folder}/.build-*)")
        return False

    def _start(
        self, key: str, sizes: NlpSizes, functions: dict[str, ca.Function]
    ) -> subprocess.Popen | None:
        """Generate the sources of ``key``'s entry and start its compile; None when there is
        nothing to do (no folder, no compiler, another process compiling it) or it failed."""
        if self.folder is None:
            return None
        if shutil.which(self.compiler) is None:
            _log_once("compiler", f"no C compiler {self.compiler!r}; not caching")
            return None
        library, header = self.paths(key)
        lock = library.with_suffix(".lock")
        build: Path | None = None
        locked = False
        try:
            os.close(_open_folder(self.folder))
        except _Rejected as error:
            _log_once(error.reason, str(error))
            return None
        try:
            locked = _take(lock)
            if not locked:
                return None  # another process is compiling this entry
            build = Path(tempfile.mkdtemp(prefix=".build-", dir=self.folder))
            units = _sources(build, key, functions)
            manifest = {
                "key": key, "sizes": dataclasses.asdict(sizes), "compiler": self.compiler,
                "units": units, "library": str(library), "header": str(header),
                "lock": str(lock),
            }
            (build / "manifest.json").write_text(json.dumps(manifest), encoding="utf-8")
            # The child imports this module from where this process found it.
            paths = [str(_PACKAGE.parent), *filter(None, [os.environ.get("PYTHONPATH")])]
            with open(build / "compile.log", "wb") as log:
                return subprocess.Popen(
                    [sys.executable, "-m", __name__, str(build)],
                    stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                    env={**os.environ, "PYTHONPATH": os.pathsep.join(paths)},
                    start_new_session=True,  # outlives this process and its signals
                )
        except (OSError, RuntimeError) as error:
            if isinstance(error, OSError):
                _log_once("unwritable", f"cannot write to {self.folder} ({error}); not caching")
            else:
                _log_once("generate", f"cannot generate an entry ({error}); not caching")
            if locked:
                lock.unlink(missing_ok=True)
            if build is not None:
                shutil.rmtree(build, ignore_errors=True)
            return None


#: A compile lock older than this is taken to be a dead process's [s].
STALE_LOCK_S = 3600.0
#: Statements per generated C function and per translation unit (see the module text).
CHUNK_STATEMENTS = 400
UNIT_STATEMENTS = 12000
#: -O1, not -O0: the -O0 library for N = 257 is 13.5 MB of straight-line code, which Ipopt's
#: calls fetch from memory after every factorisation has evicted it (its Jacobian took 6 ms a
#: call in a solve, against 0.9 ms on CasADi's virtual machine); -O1 is 5.2 MB and as fast
#: as the virtual machine there, and compiles in about the same time. No contraction into
#: fused multiply-adds, so that the library computes exactly what CasADi does.
COMPILE_FLAGS = ("-O1", "-ffp-contract=off", "-fPIC", "-w")


def _take(lock: Path) -> bool:
    """Create ``lock`` exclusively; a stale one is replaced."""
    for _ in range(2):
        try:
            os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
            return True
        except FileExistsError:
            try:
                if time.time() - lock.stat().st_mtime < STALE_LOCK_S:
                    return False
                lock.unlink()
            except FileNotFoundError:
                pass
    return False


#: Largest header read [bytes]: a real one is about 300 bytes.
HEADER_LIMIT = 64 * 1024
#: Largest library read [bytes]: the N = 257 seed's is 5.2 MB; this only bounds the memory a
#: planted file can make a load take.
LIBRARY_LIMIT = 1 << 30


def _untrusted(status: os.stat_result) -> str | None:
    """Why a folder or file with ``status`` may hold what someone else wrote, or None."""
    user = os.geteuid()
    if status.st_uid != user:
        return f"is owned by uid {status.st_uid}, not by this user (uid {user})"
    if status.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return f"is writable by group or others (mode {stat.S_IMODE(status.st_mode):04o})"
    return None


def _open_folder(folder: Path) -> int:
    """A descriptor of the cache ``folder`` (created 0700 if missing, its missing parents with
    the umask), once its owner and mode are checked on that descriptor.

    Raises:
        _Rejected: it cannot be made or opened, or it is not to be trusted.
    """
    try:
        folder.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(folder, 0o700)
        except FileExistsError:
            pass
        descriptor = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError as error:
        raise _Rejected("unwritable", f"cannot use {folder} ({error.strerror}); "
                                      "not caching") from None
    problem = _untrusted(os.fstat(descriptor))
    if problem is not None:
        os.close(descriptor)
        raise _Rejected("untrusted folder", f"the folder {folder} {problem}: it could hold "
                                            "code someone else planted; not using the cache")
    return descriptor


def _read_entry(folder: int, path: Path, limit: int) -> bytes:
    """The bytes of entry ``path`` in the open ``folder``, read from the descriptor whose
    type, owner and mode were checked: no link is followed and nothing blocks (a FIFO is
    refused, not waited on).

    Raises:
        FileNotFoundError: there is no such entry.
        _Rejected: it is not a regular file of this user's, or too big, or unreadable.
    """
    flags = os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC
    try:
        descriptor = os.open(path.name, flags, dir_fd=folder)
    except FileNotFoundError:
        raise
    except OSError as error:
        if error.errno == errno.ELOOP:
            raise _Rejected("untrusted entry", f"{path.name} is a symbolic link") from None
        raise _Rejected("unreadable", f"{path.name} cannot be opened ({error.strerror})"
                        ) from None
    try:
        status = os.fstat(descriptor)
        if not stat.S_ISREG(status.st_mode):
            raise _Rejected("untrusted entry", f"{path.name} is not a regular file")
        problem = _untrusted(status)
        if problem is not None:
            raise _Rejected("untrusted entry", f"{path.name} {problem}")
        if status.st_size > limit:
            raise _Rejected("oversized", f"{path.name} has {status.st_size} bytes, more than "
                                         f"{limit}")
        chunks, remaining = [], status.st_size + 1  # one more: a file still growing shows
        while remaining > 0:
            chunk = os.read(descriptor, remaining)
            if not chunk:
                break
            chunks.append(chunk)
            remaining -= len(chunk)
    except OSError as error:
        raise _Rejected("unreadable", f"{path.name} cannot be read ({error.strerror})"
                        ) from None
    finally:
        os.close(descriptor)
    data = b"".join(chunks)
    if len(data) != status.st_size:
        raise _Rejected("truncated", f"{path.name} changed while it was read")
    return data


def _host_elf_ident() -> bytes:
    """The ELF identification and machine bytes (``e_ident[0:7]``, ``e_machine``) of this
    interpreter: a library must have the same to load here."""
    global _host_ident
    if _host_ident is None:
        try:
            with open("/proc/self/exe", "rb") as executable:
                head = executable.read(20)
        except OSError:
            head = b""
        _host_ident = head[:7] + head[18:20] if head[:4] == b"\x7fELF" else b""
    return _host_ident


_host_ident: bytes | None = None


def _elf_problem(data: bytes) -> str | None:
    """Why ``data`` is not a complete 64-bit ELF shared library for this machine, or None.

    Complete means the program headers, every segment's file bytes and the section table
    lie inside the file: ``dlopen`` maps segments past a truncated file's end and the
    process dies of SIGBUS when it touches them.
    """
    if len(data) < 64 or data[:4] != b"\x7fELF":
        return "it is not an ELF file"
    host = _host_elf_ident()
    if data[4] != 2 or (host and data[:7] + data[18:20] != host):
        return "it is not a library for this machine"
    order = "<" if data[5] == 1 else ">"
    (kind,) = struct.unpack_from(order + "H", data, 16)
    if kind != 3:  # ET_DYN
        return "it is not a shared library"
    program_offset, section_offset = struct.unpack_from(order + "QQ", data, 32)
    program_size, programs, section_size, sections = struct.unpack_from(order + "HHHH", data, 54)
    size = len(data)
    if programs and program_size < 56:  # an ELF64 program header is 56 bytes
        return "it is not a shared library"
    if program_offset + programs * program_size > size or (
        section_offset and section_offset + sections * section_size > size
    ):
        return f"it is truncated ({size} bytes, its tables lie beyond)"
    for k in range(programs):
        entry = program_offset + k * program_size
        (offset,) = struct.unpack_from(order + "Q", data, entry + 8)  # p_offset
        (file_size,) = struct.unpack_from(order + "Q", data, entry + 32)  # p_filesz
        if offset + file_size > size:
            return f"it is truncated ({size} bytes, segment {k} ends at {offset + file_size})"
    return None


class _Rejected(Exception):
    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


_FUNCTION = re.compile(
    r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
    r"casadi_int\* iw, casadi_real\* w, int mem\) \{$"
)
_STATEMENT = re.compile(
    r"^  (w\[\d+\]=[^;]*;|if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]=w\[\d+\];)$"
)
_CHUNK = ("__attribute__((visibility(\"hidden\"))) void nlpc_chunk{}"
          "(const casadi_real** arg, casadi_real** res, casadi_real* w)")


def _sources(build: Path, key: str, functions: dict[str, ca.Function]) -> list[str]:
    """Write the entry's C sources into ``build``; their file names, main unit first.

    CasADi writes each SX function as one flat list of single-line statements on a heap work
    vector (``avoid_stack``); those lists are cut into chunk functions, which cannot change
    what is computed, and the chunks spread over units that share the file's preamble (its
    helpers renamed per unit by CasADi's own prefix macro, so that they do not collide). An
    MX function (a fleet's derivatives evaluated per vehicle) is expanded to SX first.
    """
    name = f"nlp_{key[:16]}"
    generator = ca.CodeGenerator(f"{name}.c", {"with_header": False, "avoid_stack": True})
    for solver_name, _ in DERIVATIVES:
        function = functions[solver_name]
        generator.add(function if function.is_a("SXFunction") else function.expand())
    generator.generate(str(build) + os.sep)
    lines = (build / f"{name}.c").read_text(encoding="utf-8").split("\n")
    preamble = lines[: lines.index("/* Configuration this file was compiled with */")]
    main: list[str] = []
    chunks: list[list[str]] = []
    i = 0
    while i < len(lines):
        match = _FUNCTION.match(lines[i])
        if match is None:
            main.append(lines[i])
            i += 1
            continue
        end = lines.index("  return 0;", i)
        body = lines[i + 1 : end]
        if lines[end + 1] != "}" or not all(_STATEMENT.match(line) for line in body):
            # Cutting is only sound for flat single-line statements; anything else (a newer
            # CasADi's code) is not cached rather than cut wrong.
            raise RuntimeError(f"unexpected generated code in {match.group(1)}")
        first = len(chunks)
        chunks += [body[k : k + CHUNK_STATEMENTS] for k in range(0, len(body), CHUNK_STATEMENTS)]
        calls = range(first, len(chunks))
        main += [_CHUNK.format(k) + ";" for k in calls] + [lines[i]]
        main += [f"  nlpc_chunk{k}(arg, res, w);" for k in calls] + ["  return 0;", "}"]
        i = end + 2
    (build / f"{name}.c").write_text("\n".join(main), encoding="utf-8")
    units = [f"{name}.c"]
    per_unit = max(1, UNIT_STATEMENTS // CHUNK_STATEMENTS)
    for u, first in enumerate(range(0, len(chunks), per_unit)):
        text = [f"#define CASADI_CODEGEN_PREFIX\n#define CODEGEN_PREFIX nlpc_unit{u}_",
                *preamble]
        for k in range(first, min(first + per_unit, len(chunks))):
            text += [_CHUNK.format(k) + " {", *chunks[k], "}"]
        units.append(f"unit{u}.c")
        (build / units[-1]).write_text("\n".join(text) + "\n", encoding="utf-8")
    return units


def _compile(build: Path) -> None:
    """The child's work: compile and link ``build``'s units one at a time (bounded memory,
    one core, lowest priority), then put the library and its header in place."""
    manifest = json.loads((build / "manifest.json").read_text(encoding="utf-8"))
    library, header, lock = (Path(manifest[k]) for k in ("library", "header", "lock"))
    try:
        os.nice(19)
        objects = []
        for unit in manifest["units"]:
            objects.append(str(build / (unit + ".o")))
            subprocess.run([manifest["compiler"], *COMPILE_FLAGS, "-c", unit,
                            "-o", objects[-1]], cwd=build, check=True)
        built = build / "entry.so"
        subprocess.run([manifest["compiler"], "-shared", "-o", str(built), *objects, "-lm"],
                       cwd=build, check=True)
        data = built.read_bytes()
        document = {
            "format": FORMAT, "key": manifest["key"], "bytes": len(data),
            "sha256": hashlib.sha256(data).hexdigest(), "sizes": manifest["sizes"],
            "casadi": ca.__version__,
        }
        staged = build / "entry.json"
        staged.write_text(json.dumps(document), encoding="utf-8")
        # Whatever the umask: a loader refuses an entry that group or others may write.
        for path in (built, staged):
            os.chmod(path, 0o600)
        # Each rename is atomic; the header goes last, so a reader that finds it finds the
        # library it describes (or, mid-replacement, one whose checksum then fails: a miss).
        os.replace(built, library)
        os.replace(staged, header)
        shutil.rmtree(build, ignore_errors=True)
    finally:
        lock.unlink(missing_ok=True)


def _open(
    data: bytes, header_bytes: bytes, key: str, sizes: NlpSizes, reference: ca.Function
) -> dict[str, ca.Function]:
    """The functions of an entry's library ``data``, checked against its header and the NLP."""
    try:
        header = json.loads(header_bytes.decode("utf-8"))
    except ValueError:  # UnicodeDecodeError included
        raise _Rejected("corrupt", "its header is not JSON") from None
    if not isinstance(header, dict) or header.get("key") != key:
        raise _Rejected("mismatch", "its header names another NLP")
    if header.get("bytes") != len(data):
        raise _Rejected("truncated", f"{len(data)} bytes, {header.get('bytes')} written")
    if header.get("sha256") != hashlib.sha256(data).hexdigest():
        raise _Rejected("corrupt", "its checksum does not match")
    problem = _elf_problem(data)
    if problem is not None:
        raise _Rejected("corrupt", problem)
    functions = _load_private_copy(data)
    _check(functions, sizes, reference)
    return functions


def _load_private_copy(data: bytes) -> dict[str, ca.Function]:
    """The derivative functions of library ``data``, loaded from a private copy of the very
    bytes that were checked (in a fresh 0700 folder; removed once loaded: the mapping stays),
    so that no one can change the file between the check and ``dlopen``."""
    private = tempfile.mkdtemp(prefix="collocation-planner-nlp-")
    try:
        descriptor, path = tempfile.mkstemp(suffix=".so", dir=private)
        with os.fdopen(descriptor, "wb") as file:
            file.write(data)
        try:
            return {name: ca.external(name, path) for name, _ in DERIVATIVES}
        except Exception as error:  # noqa: BLE001 - a bad entry is a miss, whatever CasADi says
            raise _Rejected("corrupt", f"it does not load ({type(error).__name__})") from None
    finally:
        shutil.rmtree(private, ignore_errors=True)


def _check(functions: dict[str, ca.Function], sizes: NlpSizes, reference: ca.Function) -> None:
    """Sizes of every input and output, then f and g at a test point against ``reference``."""
    nx, np_, ng = sizes.variables, sizes.parameters, sizes.constraints
    expected = {
        "nlp_grad_f": ([(nx, 1), (np_, 1)], [(1, 1), (nx, 1)]),
        "nlp_jac_g": ([(nx, 1), (np_, 1)], [(ng, 1), (ng, nx)]),
        "nlp_hess_l": ([(nx, 1), (np_, 1), (1, 1), (ng, 1)], [(nx, nx)]),
    }
    for name, (inputs, outputs) in expected.items():
        f = functions[name]
        if not isinstance(f, ca.Function) or (
            [f.size_in(i) for i in range(f.n_in())] != inputs
            or [f.size_out(i) for i in range(f.n_out())] != outputs
        ):
            raise _Rejected("mismatch", f"its {name} does not fit the NLP's sizes")
    # A fixed test point away from the usual zeros, so that no term vanishes by accident.
    generator = np.random.default_rng(20261216)
    z, p = generator.uniform(0.5, 1.5, nx), generator.uniform(0.5, 1.5, np_)
    f_ref, g_ref = (np.asarray(v).ravel() for v in reference(z, p))
    f_cached = np.asarray(functions["nlp_grad_f"](z, p)[0]).ravel()
    g_cached = np.asarray(functions["nlp_jac_g"](z, p)[0]).ravel()
    for cached, fresh in ((f_cached, f_ref), (g_cached, g_ref)):
        if not np.allclose(cached, fresh, rtol=1e-12, atol=1e-12, equal_nan=True):
            raise _Rejected("stale", "its functions give other values than the NLP")


if __name__ == "__main__":
    _compile(Path(sys.argv[1]))
