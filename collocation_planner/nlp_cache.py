"""Built NLP derivatives kept on disk, so that a new process does not pay for them again.

What is cached, and why that and not the solver: most of a cold NLP build is CasADi generating
the derivative functions Ipopt needs (the objective gradient, the constraint Jacobian and the
Lagrangian's Hessian: about 0.8 of the build at N = 65 and 0.9 at N = 257; the SX graph of the
constraints is the rest). The solver itself cannot be stored: its iteration callback
(:class:`~.ipopt_monitor.IterationMonitor`) is Python. So the three derivative functions are
serialised (CasADi's own format) and the solver is built from them, which skips their
generation (:meth:`~.transcription.Transcription._build_solver`).

What it saves, measured (docs/performance.md, "NLP cache"): little. Deserialising an SX
function rebuilds its expression graph, which costs about as much as CasADi's AD generating it
(seed at N = 65 and 257: the same build time either way; eight vehicles: about 0.6x). Compiled
C code would load in milliseconds, but gcc needs 10 s and 1 GB for N = 65 and 2 min and 5 GB
for N = 257. So the cache is off unless asked for.

Where: ``$COLLOCATION_PLANNER_CACHE``: unset, empty or ``off``: no cache; ``on``:
``$XDG_CACHE_HOME/collocation_planner`` (else ``~/.cache/collocation_planner``); anything
else: that folder. A missing folder is created; one that cannot be created or written to only
means nothing is kept.

One file per :func:`cache_key`: the problem shape, the transcription class, the CasADi
version, the CasADi-level solver options and a hash of the package's source files (any edit
of the package invalidates every entry, which is coarser than needed but never stale). A file
is a JSON header line (key, payload size and SHA-256, the NLP sizes) and the payload; it is
written to a temporary file and renamed, and on load it is trusted only if the header's key,
size and checksum match, it deserialises, the functions have the NLP's sizes and they give
the same f and g as the freshly built constraint graph at a test point. Anything else is a
miss: the NLP is built as without a cache (logged once per reason) and the file replaced.

Nothing here imports ROS.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import tempfile
import threading
from collections.abc import Sequence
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
    "source_hash",
]

_LOG = logging.getLogger(__name__)

#: The environment variable naming the cache folder ("on": the default folder).
CACHE_ENV = "COLLOCATION_PLANNER_CACHE"

#: The derivative functions an Ipopt solver is built from: (name in the solver, option name).
DERIVATIVES = (("nlp_grad_f", "grad_f"), ("nlp_jac_g", "jac_g"), ("nlp_hess_l", "hess_lag"))

#: Version of the file layout below; part of the key.
FORMAT = 1

_PACKAGE = Path(__file__).resolve().parent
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


def source_hash() -> str:
    """SHA-256 of the package's core source files (every ``*.py`` beside this module, by
    name and content). All of them, not a list of the modules that build the NLP today: a
    list would go stale when a new module starts shaping the NLP."""
    global _source_hash
    if _source_hash is None:
        digest = hashlib.sha256()
        for path in sorted(_PACKAGE.glob("*.py")):
            digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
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
    """The on-disk store of derivative functions, one file per :func:`cache_key`.

    Args:
        folder: where the files live; None disables the cache (every load misses, nothing
            is written).

    ``hits``, ``misses`` and ``stores`` count this object's loads and completed writes;
    writes run on background threads (:meth:`save_later`), :meth:`wait` joins them.
    """

    def __init__(self, folder: str | Path | None) -> None:
        self.folder = Path(folder).expanduser() if folder is not None else None
        self.hits = 0
        self.misses = 0
        self.stores = 0
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()

    @classmethod
    def from_environment(cls) -> NlpCache:
        """The cache ``$COLLOCATION_PLANNER_CACHE`` asks for (:func:`environment_folder`)."""
        return cls(environment_folder())

    @property
    def enabled(self) -> bool:
        return self.folder is not None

    def path(self, key: str) -> Path:
        """The file of ``key`` (the folder must be set)."""
        assert self.folder is not None
        return self.folder / f"nlp-{key[:32]}.casadi"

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
        path = self.path(key)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            self._count(hit=False)
            return None
        except OSError as error:
            return self._reject("unreadable", f"cannot read {path}: {error}")
        try:
            functions = _decode(data, key, sizes, reference)
        except _Rejected as error:
            return self._reject(error.reason, f"ignoring {path}: {error}; building the NLP")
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
        """Write ``functions`` under ``key`` (temporary file, then rename); whether it was
        written. An unwritable folder is logged once, never raised."""
        if self.folder is None:
            return False
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            data = _encode(key, sizes, functions)
            descriptor, temporary = tempfile.mkstemp(
                prefix=".nlp-", suffix=".tmp", dir=self.folder
            )
            try:
                with os.fdopen(descriptor, "wb") as stream:
                    stream.write(data)
                # The rename is atomic: a reader sees the old file or the whole new one.
                os.replace(temporary, self.path(key))
            except BaseException:
                Path(temporary).unlink(missing_ok=True)
                raise
        except OSError as error:
            _log_once("unwritable", f"cannot write to {self.folder} ({error}); not caching")
            return False
        with self._lock:
            self.stores += 1
        return True

    def save_later(
        self, key: str, sizes: NlpSizes, functions: dict[str, ca.Function]
    ) -> None:
        """:meth:`save` on a background thread. Serialising releases the GIL and takes as
        long as 0.3-0.7 s for N = 257, so it must not sit between a plan and its caller;
        the thread is not a daemon, so a process that plans and exits still writes."""
        if self.folder is None:
            return
        thread = threading.Thread(
            target=self.save, args=(key, sizes, functions), name="nlp-cache-save"
        )
        with self._lock:
            self._threads = [t for t in self._threads if t.is_alive()]
            self._threads.append(thread)
        thread.start()

    def wait(self, timeout_s: float | None = None) -> None:
        """Wait for the background writes started so far."""
        with self._lock:
            threads = list(self._threads)
        for thread in threads:
            thread.join(timeout_s)


class _Rejected(Exception):
    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def _encode(key: str, sizes: NlpSizes, functions: dict[str, ca.Function]) -> bytes:
    serializer = ca.StringSerializer()
    serializer.pack([functions[name] for name, _ in DERIVATIVES])
    payload = serializer.encode().encode("ascii")
    header = {
        "format": FORMAT,
        "key": key,
        "bytes": len(payload),
        "sha256": hashlib.sha256(payload).hexdigest(),
        "sizes": dataclasses.asdict(sizes),
        "casadi": ca.__version__,
    }
    return json.dumps(header).encode() + b"\n" + payload


def _decode(
    data: bytes, key: str, sizes: NlpSizes, reference: ca.Function
) -> dict[str, ca.Function]:
    line, _, payload = data.partition(b"\n")
    try:
        header = json.loads(line)
    except ValueError:
        raise _Rejected("corrupt", "its header is not JSON") from None
    if not isinstance(header, dict) or header.get("key") != key:
        raise _Rejected("mismatch", "its header names another NLP")
    if header.get("bytes") != len(payload):
        raise _Rejected("truncated", f"{len(payload)} payload bytes, {header.get('bytes')} "
                                     "written")
    if header.get("sha256") != hashlib.sha256(payload).hexdigest():
        raise _Rejected("corrupt", "its checksum does not match")
    try:
        loaded = ca.StringDeserializer(payload.decode("ascii")).unpack()
    except Exception as error:  # noqa: BLE001 - a bad entry is a miss, whatever CasADi says
        raise _Rejected("corrupt", f"it does not deserialise ({type(error).__name__})") from None
    if not isinstance(loaded, Sequence) or len(loaded) != len(DERIVATIVES):
        raise _Rejected("mismatch", "it holds other functions")
    functions = dict(zip((name for name, _ in DERIVATIVES), loaded))
    _check(functions, sizes, reference)
    return functions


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
