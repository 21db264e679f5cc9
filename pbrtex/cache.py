"""A cache across runs: expensive intermediates on disk, addressed by what they depend on
(docs/DESIGN.md §15).

A study varies one option and runs ``pbrtex evaluate`` again; what the option does not reach
(photometric stereo, predictions, renders, recovered surfaces, feature vectors) is read back
instead of recomputed.  An entry's key (:func:`stage_key`) is a SHA-256 of the canonical JSON
of the stage name, the input files' SHA-256 (as the dataset manifest records them), the
configuration parts that reach the stage, its code version (:func:`code_version`: the source
of the modules that compute it and the versions of the packages that reach the numbers), the
keys of the cached stages it is computed from (``parents``) and anything else it depends on
(``extra``).  Nothing about where or when a run happens enters a key.

Location (:func:`default_root`): the user's cache folder, not the dataset's.  Entries are
pickles, and reading a pickle runs whatever code its writer put in, so a run reads only
entries from a folder its user chose; the keys are content addressed, so one folder serves
every dataset and every copy of it, read-only datasets included.  ``Cache(DIR)`` (``--cache
DIR``) chooses another (a shared team folder, or one kept with the data).

Files ``ROOT/<stage>/<hex[:2]>/<hex>.pkl``: magic, header (format, key, payload length and
SHA-256), payload (``pickle`` protocol 5: arrays come back bit for bit, dataclasses of arrays
round-trip).  A write goes to a temporary file in the entry's folder and is renamed onto it
(``os.replace``), so readers see a complete entry or none and two processes writing one key
both succeed; there are no locks (two runs missing one key both compute it).  An entry that
fails its length, checksum or unpickling is a miss, removed and recomputed.  Trouble with the
disk or an unpicklable value gives a :class:`CacheWarning`; the run goes on uncached.

Failures are not cached: :meth:`Cache.get_or_compute` stores values only (an exception
propagates, nothing is written; :meth:`Cache.put` refuses exception instances).  A failure
may be transient (a missing file fixed before the next run, memory, a dependency's bug the
code version does not see), its message names this run's paths, and it is cheap to meet
again; the evaluation's per-run memo still remembers it within the run.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import math
import os
import pickle
import re
import secrets
import struct
import sys
import time
import types
import warnings
from pathlib import Path, PurePath
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

__all__ = ["MISSING", "Cache", "NullCache", "CacheKeyError", "CacheWarning", "stage_key", "code_version",
           "default_root", "open_cache"]

#: Default packages whose versions enter every :func:`code_version` (numpy reaches every stage).
DEFAULT_PACKAGES = ("numpy",)
_MAGIC = b"PBRTXC1\n"
_FORMAT = 1
_STAGE_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")
_KEY_RE = re.compile(r"([A-Za-z0-9][A-Za-z0-9_-]{0,63}):([0-9a-f]{64})")
_HEX_RE = re.compile(r"[0-9a-f]{64}")
#: A temporary file older than this (seconds) is left by a killed writer: :meth:`Cache.clear` and
#: :meth:`Cache.prune` remove it.  A live writer's temporary lives for one write (well under this).
STALE_TEMP_S = 3600.0
_CACHEDIR_TAG = ("Signature: 8a477f597d28d172789f06886806bc55\n"
                 "# This file is a cache directory tag created by pbrtex (pbrtex.cache).\n"
                 "# For information about cache directory tags see https://bford.info/cachedir/\n")


class _Missing:
    """The result of a lookup that found nothing (:data:`MISSING`; one instance, also unpickled)."""

    def __repr__(self) -> str:
        return "MISSING"

    def __bool__(self) -> bool:
        return False

    def __reduce__(self) -> str:
        return "MISSING"


#: Returned by :meth:`Cache.get` when there is no (usable) entry; test with ``is MISSING``.
MISSING = _Missing()


class CacheKeyError(ValueError):
    """A key cannot be built (a value with no canonical encoding) or is malformed."""


class CacheWarning(UserWarning):
    """The cache could not read or write; the run goes on without it."""


# ----------------------------------------------------------------------------- keys


def _canonical(obj: Any, where: str) -> Any:
    """A JSON value that encodes ``obj`` the same way in every process, or CacheKeyError.

    Mappings with string keys become objects (sorted on output); other mappings, pairs
    ``[key, value]`` sorted by their encoding; tuples and lists, lists; sets, sorted lists;
    numpy scalars, Python numbers (float32 values exactly, as float64); arrays, their dtype,
    shape and the SHA-256 of their C-order bytes; dataclasses, their class name and fields;
    enums, their class and value.  Floats are written by ``repr`` (shortest round trip), so
    ``0.1`` and ``0.1000000001`` differ; ``1`` and ``1.0`` and ``True`` differ too.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, enum.Enum):
        return {"__enum__": f"{type(obj).__module__}.{type(obj).__qualname__}",
                "value": _canonical(obj.value, where)}
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return _float(obj)
    if isinstance(obj, np.generic):
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating) and obj.dtype.itemsize <= 8:
            return _float(float(obj))
        return _canonical(np.asarray(obj), where)
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            return {"__objarray__": list(obj.shape), "items": [_canonical(x, f"{where}[{i}]")
                                                               for i, x in enumerate(obj.ravel().tolist())]}
        a = np.ascontiguousarray(obj)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        return {"__ndarray__": a.dtype.str, "shape": list(a.shape),
                "sha256": hashlib.sha256(a.view(np.uint8).reshape(-1) if a.size else b"").hexdigest()}
    if isinstance(obj, Mapping):
        if all(isinstance(k, str) for k in obj):
            return {k: _canonical(v, f"{where}[{k!r}]") for k, v in obj.items()}
        pairs = [[_canonical(k, f"{where} key {k!r}"), _canonical(v, f"{where}[{k!r}]")] for k, v in obj.items()]
        return {"__map__": sorted(pairs, key=_dumps)}
    if isinstance(obj, (list, tuple)):
        return [_canonical(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, (set, frozenset)):
        return {"__set__": sorted((_canonical(v, f"{where} item") for v in obj), key=_dumps)}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {"__dataclass__": f"{type(obj).__module__}.{type(obj).__qualname__}",
                "fields": {f.name: _canonical(getattr(obj, f.name), f"{where}.{f.name}")
                           for f in dataclasses.fields(obj)}}
    if isinstance(obj, PurePath):
        return {"__path__": obj.as_posix()}
    if isinstance(obj, (bytes, bytearray, memoryview)):
        return {"__bytes__": hashlib.sha256(bytes(obj)).hexdigest()}
    raise CacheKeyError(f"{where}: a {type(obj).__module__}.{type(obj).__qualname__} value has no canonical "
                        f"encoding for a cache key (use numbers, strings, lists, mappings, arrays or dataclasses)")


def _float(x: float) -> Any:
    # repr is the shortest string that reads back as the same double; non-finite values are
    # tagged (JSON has no NaN), and a NaN's payload is not distinguished
    return x if math.isfinite(x) else {"__float__": repr(x)}


def _dumps(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


def stage_key(stage: str, *, inputs: Mapping[str, str], config: Any, code: str, extra: Any = None,
              parents: Sequence[str] = ()) -> str:
    """The key of a stage's result: ``"<stage>:<64 hex digits>"``.

    Parameters
    ----------
    stage : str
        The stage's name, also the entry's folder: letters, digits, ``_``, ``-``
        (at most 64; e.g. ``"cps"``).
    inputs : mapping of str to str
        Input file (a path relative to the dataset root) → its SHA-256 (64 hex digits, as
        the manifest's ``files[].sha256``).  Only the hashes' pairing with the names counts,
        not the mapping's order.
    config : JSON-able
        The configuration parts that reach the stage (e.g. ``{"cps": config["cps"]}``).
    code : str
        The stage's code version (:func:`code_version`).
    extra : JSON-able, optional
        Anything else the result depends on (texture, distance labels, light vectors,
        manifest fields such as the recorded light colours).
    parents : sequence of str, optional
        Keys of the cached stages the result is computed from (their inputs, config and
        code then need not be repeated).

    Returns
    -------
    str
        Stable across processes, machines, Python hash seeds and mapping orders.

    Raises
    ------
    CacheKeyError
        A value without a canonical encoding (the message names where it sits), a bad
        stage name, a hash that is not 64 hex digits, or a parent that is not a key.
    """
    if not isinstance(stage, str) or not _STAGE_RE.fullmatch(stage):
        raise CacheKeyError(f"stage: expected a name of letters, digits, '_' or '-' (at most 64), got {stage!r}")
    if not isinstance(inputs, Mapping):
        raise CacheKeyError(f"stage_key({stage!r}): inputs: expected a mapping file -> sha256, "
                            f"got {type(inputs).__name__}")
    for name, digest in inputs.items():
        if not isinstance(name, str) or not isinstance(digest, str) or not _HEX_RE.fullmatch(digest.lower()):
            raise CacheKeyError(f"stage_key({stage!r}): inputs[{name!r}]: expected a SHA-256 as 64 hex digits, "
                                f"got {digest!r}")
    if not isinstance(code, str) or not code:
        raise CacheKeyError(f"stage_key({stage!r}): code: expected a non-empty code version string, got {code!r}")
    if isinstance(parents, str):
        parents = (parents,)
    for p in parents:
        if not isinstance(p, str) or not _KEY_RE.fullmatch(p):
            raise CacheKeyError(f"stage_key({stage!r}): parents: {p!r} is not a cache key")
    doc = {
        "stage": stage,
        "inputs": {k: v.lower() for k, v in inputs.items()},
        "config": _canonical(config, f"stage_key({stage!r}): config"),
        "code": code,
        "extra": _canonical(extra, f"stage_key({stage!r}): extra"),
        "parents": list(parents),
    }
    return f"{stage}:{hashlib.sha256(_dumps(doc).encode('ascii')).hexdigest()}"


# ----------------------------------------------------------------------------- code versions

_FILE_DIGESTS: dict[tuple[str, int, int], str] = {}


def _file_digest(path: Path) -> str:
    st = path.stat()
    k = (str(path), st.st_size, st.st_mtime_ns)
    if k not in _FILE_DIGESTS:
        _FILE_DIGESTS[k] = hashlib.sha256(path.read_bytes()).hexdigest()
    return _FILE_DIGESTS[k]


def _module_files(mod: types.ModuleType) -> list[tuple[str, Path]]:
    """(display name, file) of a module, or of every ``.py`` file of a package, sorted."""
    f = getattr(mod, "__file__", None)
    if not f:
        return []
    path = Path(f)
    if path.name == "__init__.py" and getattr(mod, "__path__", None):
        return [(f"{mod.__name__}/{p.relative_to(path.parent).as_posix()}", p)
                for p in sorted(path.parent.rglob("*.py")) if "__pycache__" not in p.parts]
    return [(mod.__name__, path)]


def code_version(*parts: types.ModuleType | Callable[..., Any] | type | str,
                 packages: Iterable[str] = DEFAULT_PACKAGES) -> str:
    """The code version of a stage: a SHA-256 over the source of the code that computes it.

    Parameters
    ----------
    *parts : module, function, class or str
        The code of the stage.  A module counts with its source file, a package with every
        ``.py`` file under it; a function or class with its defining module's whole file
        (the helpers it calls there included; for one defined in a package's
        ``__init__.py``, that file only); a string is a module name to import.  Name every
        module whose code reaches the result: a helper in a module not named is not seen.
    packages : iterable of str
        Distributions whose versions enter the key (default: numpy, which reaches every
        stage); add ``scipy``, ``scikit-image``, ``mitsuba``, … where they reach the
        numbers.  A dependency not listed can change unseen.

    Returns
    -------
    str
        64 hex digits.  Also covers pbrtex's version and Python's ``major.minor``.  Any edit
        of a named file, even of a comment, changes it (safe, not minimal).

    Raises
    ------
    CacheKeyError
        An argument that is not a module, function, class or importable module name.
    """
    import importlib
    from importlib import metadata

    from . import __version__

    files: dict[str, str] = {}
    for part in parts:
        if isinstance(part, str):
            try:
                mod = importlib.import_module(part)
            except ImportError as exc:
                raise CacheKeyError(f"code_version: cannot import module {part!r} ({exc})") from None
        elif isinstance(part, types.ModuleType):
            mod = part
        elif callable(part) and getattr(part, "__module__", None) in sys.modules:
            mod = sys.modules[part.__module__]
            f = getattr(mod, "__file__", None)
            if f:  # its own file, not the whole package around it
                files[f"{mod.__name__}/__init__.py" if hasattr(mod, "__path__") else mod.__name__] = \
                    _file_digest(Path(f))
                continue
        else:
            raise CacheKeyError(f"code_version: expected a module, function, class or module name, got {part!r}")
        found = _module_files(mod)
        if not found:  # a built-in module: its name and Python's version stand for it
            files[mod.__name__] = "builtin"
        for name, path in found:
            files[name] = _file_digest(path)
    versions = {}
    for dist in packages:
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "absent"
    doc = {"pbrtex": __version__, "python": "%d.%d" % sys.version_info[:2], "files": files, "packages": versions}
    return hashlib.sha256(_dumps(doc).encode("ascii")).hexdigest()


# ----------------------------------------------------------------------------- location


def default_root() -> Path:
    """The default cache folder: ``$PBRTEX_CACHE_DIR``, else ``$XDG_CACHE_HOME/pbrtex``, else
    ``~/.cache/pbrtex`` (module docstring: why not the dataset's folder)."""
    env = os.environ.get("PBRTEX_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "pbrtex"


def open_cache(directory: str | os.PathLike[str] | None = None, *, enabled: bool = True) -> "Cache":
    """The cache a command uses: ``NullCache()`` when not ``enabled`` (``--no-cache``), else a
    :class:`Cache` at ``directory`` (``--cache DIR``) or :func:`default_root`.

    A folder that cannot be created or written gives a :class:`CacheWarning` and a
    :class:`NullCache` (the run goes on uncached)."""
    if not enabled:
        return NullCache()
    root = Path(directory).expanduser() if directory is not None else default_root()
    try:
        root.mkdir(parents=True, exist_ok=True)
        ok = os.access(root, os.W_OK | os.X_OK)
    except OSError:
        ok = False
    if not ok:
        warnings.warn(f"cache folder {root} cannot be created or written: running without a cache",
                      CacheWarning, stacklevel=2)
        return NullCache()
    return Cache(root)


# ----------------------------------------------------------------------------- the store


@dataclasses.dataclass
class _Stats:
    hits: int = 0
    misses: int = 0
    writes: int = 0
    corrupt: int = 0
    errors: int = 0


class Cache:
    """Entries on disk under ``root``, by :func:`stage_key` keys (module docstring).

    Parameters
    ----------
    root : path-like or None
        The cache folder (created on the first write).
    enabled : bool
        False: behave as :class:`NullCache` (read nothing, write nothing, touch nothing).

    A ``Cache`` pickles as its root and flag, so texture jobs in local worker processes
    share the folder; the counters stay with each process.
    """

    def __init__(self, root: str | os.PathLike[str] | None, enabled: bool = True) -> None:
        if enabled and root is None:
            raise ValueError("Cache: root: a folder is needed when the cache is enabled")
        self.root = None if root is None else Path(root)
        self.enabled = bool(enabled)
        self._stats = _Stats()
        self._by_stage: dict[str, _Stats] = {}
        self._last_ns = 0

    def __getstate__(self) -> dict[str, Any]:
        return {"root": self.root, "enabled": self.enabled}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["root"], state["enabled"])  # type: ignore[misc]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({str(self.root)!r}, enabled={self.enabled})"

    def stats(self) -> dict[str, int]:
        """This process's counters: ``hits``, ``misses``, ``writes``, ``corrupt`` (bad entries
        found and removed) and ``errors`` (writes that failed), plus those :meth:`absorb` added."""
        return dataclasses.asdict(self._stats)

    def stage_stats(self) -> dict[str, dict[str, int]]:
        """The counters of :meth:`stats` per stage (the part of a key before ``:``), stages in name order."""
        return {s: dataclasses.asdict(self._by_stage[s]) for s in sorted(self._by_stage)}

    def absorb(self, stage_stats: Mapping[str, Mapping[str, int]]) -> None:
        """Add another process's :meth:`stage_stats` (a worker's copy of this cache) to these counters."""
        for stage, counts in stage_stats.items():
            for name, n in counts.items():
                self._count(stage, name, int(n))

    def fork(self) -> "Cache":
        """The same folder with counters of its own (what a worker process gets by pickling)."""
        return pickle.loads(pickle.dumps(self))

    def _count(self, stage: str, name: str, n: int = 1) -> None:
        if name not in _Stats.__dataclass_fields__:
            raise ValueError(f"cache counters: unknown counter {name!r}")
        setattr(self._stats, name, getattr(self._stats, name) + n)
        st = self._by_stage.setdefault(stage, _Stats())
        setattr(st, name, getattr(st, name) + n)

    # ------------------------------------------------------------------ paths
    def path(self, key: str) -> Path:
        """The entry file of ``key`` (``root/<stage>/<hex[:2]>/<hex>.pkl``)."""
        m = _KEY_RE.fullmatch(key) if isinstance(key, str) else None
        if m is None:
            raise CacheKeyError(f"cache key: expected '<stage>:<64 hex digits>' (stage_key), got {key!r}")
        if self.root is None:
            raise ValueError("Cache: disabled cache has no folder")
        stage, digest = m.groups()
        return self.root / stage / digest[:2] / f"{digest}.pkl"

    def _now_ns(self) -> int:
        # strictly increasing within a process, so LRU order is that of the calls
        self._last_ns = max(time.time_ns(), self._last_ns + 1)
        return self._last_ns

    # ------------------------------------------------------------------ get / put
    def get(self, key: str) -> Any:
        """The stored value of ``key``, or :data:`MISSING` (no entry, or a bad one: removed).

        A hit marks the entry as used now (its access time; :meth:`prune`)."""
        if not self.enabled:
            return MISSING
        path = self.path(key)
        stage = key.split(":", 1)[0]
        try:
            f = open(path, "rb")
        except OSError:
            self._count(stage, "misses")
            return MISSING
        with f:
            try:
                data = f.read()
                st = os.fstat(f.fileno())
            except OSError:
                self._count(stage, "misses")
                return MISSING
        try:
            value = _decode(data, key)
        except Exception:  # noqa: BLE001 - any bad entry (truncated, garbage, stale class) is a miss
            self._count(stage, "corrupt")
            self._count(stage, "misses")
            self._remove_if_same(path, st)
            return MISSING
        try:
            os.utime(path, ns=(self._now_ns(), st.st_mtime_ns))
        except OSError:
            pass  # a read-only cache still serves hits; its LRU order stays the writes'
        self._count(stage, "hits")
        return value

    def put(self, key: str, value: Any) -> bool:
        """Store ``value`` under ``key`` atomically; True if stored.

        Not stored (False): a disabled cache, an exception instance (failures are not cached:
        module docstring), a value that does not pickle or a write that fails (both with a
        :class:`CacheWarning`)."""
        if not self.enabled:
            return False
        path = self.path(key)
        if isinstance(value, BaseException):
            return False
        try:
            payload = pickle.dumps(value, protocol=5)
        except Exception as exc:  # noqa: BLE001 - pickle raises TypeError, AttributeError, PicklingError...
            self._count(key.split(":", 1)[0], "errors")
            warnings.warn(f"cache: {key.split(':')[0]} value of type {type(value).__name__} not stored: "
                          f"it does not pickle ({exc})", CacheWarning, stacklevel=2)
            return False
        header = _dumps({"format": _FORMAT, "key": key, "size": len(payload),
                         "sha256": hashlib.sha256(payload).hexdigest()}).encode("ascii")
        blob = b"".join((_MAGIC, struct.pack("<I", len(header)), header, payload))
        for attempt in range(2):  # a concurrent clear() may remove the folder between mkdir and open
            try:
                self._write(path, blob)
                self._count(key.split(":", 1)[0], "writes")
                return True
            except FileNotFoundError:
                if attempt:
                    break
            except OSError as exc:
                self._warn_write(path, exc)
                return False
        self._warn_write(path, FileNotFoundError("folder removed while writing"))
        return False

    def _warn_write(self, path: Path, exc: OSError) -> None:
        assert self.root is not None
        self._count(path.relative_to(self.root).parts[0], "errors")
        warnings.warn(f"cache: cannot write {path} ({exc.strerror or exc}); going on without storing it",
                      CacheWarning, stacklevel=3)

    def _write(self, path: Path, blob: bytes) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._tag()
        tmp = path.parent / f".{path.stem}.{secrets.token_hex(6)}.part"
        # os.open honours the umask (mkstemp would make the entry private to this user)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(blob)
            now = self._now_ns()
            os.utime(tmp, ns=(now, now))
            os.replace(tmp, path)
        except BaseException:
            try:
                tmp.unlink()
            except OSError:
                pass
            raise

    def _tag(self) -> None:
        assert self.root is not None
        tag = self.root / "CACHEDIR.TAG"
        if not tag.exists():
            tmp = self.root / f".CACHEDIR.TAG.{secrets.token_hex(6)}.part"
            tmp.write_text(_CACHEDIR_TAG, encoding="ascii")
            os.replace(tmp, tag)

    def _remove_if_same(self, path: Path, st: os.stat_result) -> None:
        """Remove a bad entry unless a writer has replaced it since it was read."""
        try:
            now = os.stat(path)
            if (now.st_ino, now.st_dev, now.st_mtime_ns, now.st_size) == (st.st_ino, st.st_dev, st.st_mtime_ns,
                                                                          st.st_size):
                path.unlink()
        except OSError:
            pass

    def get_or_compute(self, key: str, compute: Callable[[], Any]) -> Any:
        """The stored value of ``key``; on a miss ``compute()``, stored and returned.

        An exception of ``compute`` propagates and nothing is stored."""
        value = self.get(key)
        if value is MISSING:
            value = compute()
            self.put(key, value)
        return value

    # ------------------------------------------------------------------ housekeeping
    def _entries(self, stage: str | None = None) -> Iterator[tuple[str, Path, os.stat_result]]:
        """(stage, file, stat) of every entry (``*.pkl`` in a shard folder), stage by stage."""
        if stage is not None and not (isinstance(stage, str) and _STAGE_RE.fullmatch(stage)):
            raise ValueError(f"stage: expected a stage name (letters, digits, '_', '-'), got {stage!r}")
        if not self.enabled or self.root is None or not self.root.is_dir():
            return
        stages = [stage] if stage is not None else sorted(
            p.name for p in self.root.iterdir() if p.is_dir() and _STAGE_RE.fullmatch(p.name))
        for s in stages:
            for shard in sorted((self.root / s).glob("[0-9a-f][0-9a-f]")):
                for p in sorted(shard.glob("*.pkl")):
                    if _HEX_RE.fullmatch(p.stem):
                        try:
                            yield s, p, p.stat()
                        except OSError:
                            continue  # removed meanwhile

    def _temporaries(self, stage: str | None = None) -> Iterator[tuple[Path, os.stat_result]]:
        if not self.enabled or self.root is None or not self.root.is_dir():
            return
        base = self.root / stage if stage is not None else self.root
        for p in base.rglob(".*.part"):
            try:
                yield p, p.stat()
            except OSError:
                continue

    def size(self) -> tuple[int, int]:
        """``(entries, bytes)``: the number of entries and the sum of their file sizes."""
        n = b = 0
        for _, _, st in self._entries():
            n += 1
            b += st.st_size
        return n, b

    def sizes(self) -> dict[str, tuple[int, int]]:
        """Per stage ``(entries, bytes)``, stages in name order."""
        out: dict[str, tuple[int, int]] = {}
        for s, _, st in self._entries():
            n, b = out.get(s, (0, 0))
            out[s] = (n + 1, b + st.st_size)
        return out

    def report(self) -> str:
        """A table of entries and MB (10⁶ bytes) per stage and in total, this process's hits
        and misses, and temporary files left by killed writers (if any)."""
        if not self.enabled:
            return "cache: disabled"
        sizes = self.sizes()
        width = max([len("stage"), len("total"), *map(len, sizes)])
        lines = [f"cache {self.root}", f"  {'stage':<{width}}  {'entries':>8}  {'MB':>10}"]
        for s, (n, b) in sizes.items():
            lines.append(f"  {s:<{width}}  {n:>8d}  {b / 1e6:>10.3f}")
        n, b = (sum(v[0] for v in sizes.values()), sum(v[1] for v in sizes.values()))
        lines.append(f"  {'total':<{width}}  {n:>8d}  {b / 1e6:>10.3f}")
        st = self._stats
        lines.append(f"  this run: {st.hits} hit(s), {st.misses} miss(es), {st.writes} written"
                     + (f", {st.corrupt} bad entr{'y' if st.corrupt == 1 else 'ies'} removed" if st.corrupt else "")
                     + (f", {st.errors} write(s) failed" if st.errors else ""))
        temps = list(self._temporaries())
        if temps:
            lines.append(f"  {len(temps)} temporary file(s), {sum(t.st_size for _, t in temps) / 1e6:.3f} MB "
                         "(writes in progress or left by killed runs; clear/prune remove the stale ones)")
        return "\n".join(lines)

    def summary(self) -> str:
        """One line: the folder, this run's hits, misses and writes (:meth:`stats`), and the folder's
        entries and size in MB (10⁶ bytes; :meth:`size`)."""
        if not self.enabled:
            return "cache: off"
        n, b = self.size()
        st = self._stats
        return (f"cache {self.root}: {st.hits} hit(s), {st.misses} miss(es), {st.writes} written"
                + (f", {st.corrupt} bad removed" if st.corrupt else "")
                + (f", {st.errors} write(s) failed" if st.errors else "")
                + f"; {n} entries, {b / 1e6:.1f} MB")

    def _stale_temporaries(self, stage: str | None = None) -> int:
        cutoff = time.time() - STALE_TEMP_S
        n = 0
        for p, st in self._temporaries(stage):
            if st.st_mtime < cutoff:
                try:
                    p.unlink()
                    n += 1
                except OSError:
                    pass
        return n

    def clear(self, stage: str | None = None) -> int:
        """Remove every entry (of one ``stage``), and stale temporary files; returns the
        number of entries removed.  Empty folders are removed too."""
        if not self.enabled:
            return 0
        n = 0
        for _, p, _ in list(self._entries(stage)):
            try:
                p.unlink()
                n += 1
            except OSError:
                pass
        self._stale_temporaries(stage)
        assert self.root is not None
        if stage is not None:
            stages = [self.root / stage]
        else:
            stages = [p for p in self.root.iterdir() if p.is_dir()] if self.root.is_dir() else []
        for s in stages:
            for shard in list(s.glob("*")):
                try:
                    shard.rmdir()
                except OSError:
                    pass  # not empty (a writer's temporary) or gone
            try:
                s.rmdir()
            except OSError:
                pass
        return n

    def prune(self, max_bytes: int) -> tuple[int, int]:
        """Keep the most recently used entries, as many as fit in ``max_bytes`` together, and
        remove the others (from the first that does not fit on), and stale temporary files.

        "Used" is the last :meth:`get` hit or :meth:`put` (the entry's access time, which
        both set explicitly).  Returns ``(entries removed, bytes freed)``."""
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) or max_bytes < 0:
            raise ValueError(f"prune: max_bytes: expected an integer >= 0, got {max_bytes!r}")
        if not self.enabled:
            return 0, 0
        entries = sorted(self._entries(), key=lambda e: e[2].st_atime_ns, reverse=True)
        kept = removed = freed = 0
        full = False
        for _, p, st in entries:
            full = full or kept + st.st_size > max_bytes
            if not full:
                kept += st.st_size
                continue
            try:
                p.unlink()
                removed += 1
                freed += st.st_size
            except OSError:
                pass
        self._stale_temporaries()
        return removed, freed


class NullCache(Cache):
    """A disabled :class:`Cache` (``--no-cache``): every lookup misses, nothing is written."""

    def __init__(self) -> None:
        super().__init__(None, enabled=False)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__()  # type: ignore[misc]


def _decode(data: bytes, key: str) -> Any:
    """The value of an entry file's bytes; ValueError for anything but a complete entry of ``key``."""
    if data[:len(_MAGIC)] != _MAGIC:
        raise ValueError("not a pbrtex cache entry")
    (hlen,) = struct.unpack_from("<I", data, len(_MAGIC))
    start = len(_MAGIC) + 4
    header = json.loads(data[start:start + hlen].decode("ascii"))
    payload = memoryview(data)[start + hlen:]
    if (header.get("format") != _FORMAT or header.get("key") != key or header.get("size") != len(payload)
            or header.get("sha256") != hashlib.sha256(payload).hexdigest()):
        raise ValueError("entry header does not match its key or payload")
    return pickle.loads(payload)
