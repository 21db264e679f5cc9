"""Disk I/O: EXR images, JSON manifests, hashes and atomic writes.

Only this module, :mod:`pbrtex.datasets`, the importer and the CLI touch the
disk.  Every write goes to a temporary file in the destination folder and is
then renamed over the target (``os.replace``), so a reader never sees a
half-written file and an interrupted run leaves only complete files behind.
EXR files are written with ZIP compression and no time stamps, so the same
array always gives the same bytes.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "PbrtexIOError",
    "atomic_path",
    "write_exr",
    "encode_exr",
    "write_bytes",
    "read_exr",
    "read_exr_channels",
    "write_json",
    "read_json",
    "sha256_file",
    "versions",
    "read_npy",
    "SURFACE_FORMAT",
    "SURFACE_MANIFEST",
    "SURFACE_UNITS",
    "world_unit",
    "write_surface",
    "read_surface_manifest",
]


class PbrtexIOError(RuntimeError):
    """A file is missing, unreadable, corrupt or cannot be written."""


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PbrtexIOError(f"cannot create folder {path.parent}: {exc.strerror}") from exc
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part" + path.suffix, dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def encode_exr(channels: Mapping[str, NDArray[Any]]) -> bytes:
    """The bytes of an EXR file of float32 channels (what :func:`write_exr` writes).

    Parameters
    ----------
    channels : mapping of str to ndarray
        Channel name to array.  ``"RGB"`` may map to an ``(H, W, 3)`` array
        (stored as channels R, G, B); any other name maps to an ``(H, W)``
        array.  All arrays share ``(H, W)``; they are stored as float32, ZIP
        compressed, without time stamps (the same arrays give the same bytes).
    """
    import io as io_mod

    import OpenEXR

    data: dict[str, NDArray[np.float32]] = {}
    shape = None
    for name, arr in channels.items():
        a = np.ascontiguousarray(np.asarray(arr, dtype=np.float32))
        want = 3 if name == "RGB" else 2
        if a.ndim != want or (name == "RGB" and a.shape[-1] != 3):
            raise ValueError(f"channel {name!r}: bad shape {a.shape}")
        if shape is not None and a.shape[:2] != shape:
            raise ValueError(f"channel {name!r}: shape {a.shape[:2]} differs from {shape}")
        shape = a.shape[:2]
        data[name] = a
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    buf = io_mod.BytesIO()
    try:
        OpenEXR.File(header, data).write(buf)
    except Exception as exc:  # OpenEXR raises plain RuntimeError/OSError
        raise PbrtexIOError(f"cannot encode an EXR image: {exc}") from exc
    return buf.getvalue()


def write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (e.g. :func:`encode_exr`'s bytes made elsewhere)."""
    with atomic_path(path) as tmp:
        try:
            tmp.write_bytes(data)
        except OSError as exc:
            raise PbrtexIOError(f"cannot write {path}: {exc.strerror or exc}") from exc


def write_exr(path: str | os.PathLike[str], channels: Mapping[str, NDArray[Any]]) -> None:
    """Write float32 channels to an EXR file atomically (:func:`encode_exr`'s bytes).

    Parameters
    ----------
    path : path-like
        Destination ``.exr`` file.
    channels : mapping of str to ndarray
        See :func:`encode_exr`.
    """
    write_bytes(path, encode_exr(channels))


def read_exr_channels(path: str | os.PathLike[str]) -> dict[str, NDArray[np.float32]]:
    """Read every channel of an EXR file as separate float32 ``(H, W)`` arrays."""
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise PbrtexIOError(f"{path}: no such file")
    try:
        with OpenEXR.File(str(path), separate_channels=True) as f:
            return {k: np.asarray(v.pixels, dtype=np.float32) for k, v in f.channels().items()}
    except Exception as exc:
        raise PbrtexIOError(f"{path}: not a readable EXR image ({exc})") from exc


def read_exr(path: str | os.PathLike[str], channels: str | tuple[str, ...] = ("R", "G", "B")) -> NDArray[np.float32]:
    """Read named channels of an EXR file.

    Parameters
    ----------
    path : path-like
    channels : str or tuple of str
        One channel name gives an ``(H, W)`` array; a tuple gives
        ``(H, W, len(channels))``.

    Raises
    ------
    PbrtexIOError
        If the file is missing, corrupt or lacks a channel.
    """
    ch = read_exr_channels(path)
    names = (channels,) if isinstance(channels, str) else tuple(channels)
    missing = [n for n in names if n not in ch]
    if missing:
        raise PbrtexIOError(f"{path}: missing channel(s) {missing}; has {sorted(ch)}")
    if isinstance(channels, str):
        return ch[channels]
    return np.stack([ch[n] for n in names], axis=-1)


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write ``obj`` as indented, key-sorted JSON, atomically."""
    text = json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file, with a clear error naming the file if it is bad."""
    path = Path(path)
    if not path.is_file():
        raise PbrtexIOError(f"{path}: no such file")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PbrtexIOError(f"{path}: not valid JSON ({exc})") from exc


def read_json_object(path: str | os.PathLike[str], what: str = "") -> dict[str, Any]:
    """Read a JSON file that must hold an object (e.g. an evaluation config).

    Raises :class:`PbrtexIOError` naming ``what`` (e.g. ``"--config"``) and the file when it is
    missing, not JSON, or not an object."""
    tag = f"{what} " if what else ""
    try:
        value = read_json(path)
    except PbrtexIOError as exc:
        raise PbrtexIOError(f"{tag}{exc}") from exc
    if not isinstance(value, dict):
        raise PbrtexIOError(f"{tag}{path}: expected a JSON object")
    return value


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def versions() -> dict[str, str]:
    """Versions of Python, pbrtex and the main dependencies (for manifests)."""
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for dist in ("pbrtex", "mitsuba", "drjit", "numpy", "scikit-image", "scikit-learn",
                 "colour-science", "OpenEXR", "pandas", "scipy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "absent"
    out["pbrtex_git"] = source_commit()
    return out


def source_commit() -> str:
    """The git commit of the pbrtex source that runs (``"<sha>"``, ``"<sha>+dirty"`` when files of the
    package differ from it, or ``"unknown"`` outside a git checkout), for manifests."""
    import subprocess

    root = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", "--", "."],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{sha}+dirty" if dirty else (sha or "unknown")


# --------------------------------------------------------------------------
# Height maps and recovered surfaces (the ``file`` generators of pbrtex.textures read them)
# --------------------------------------------------------------------------

def read_npy(path: str | os.PathLike[str]) -> NDArray[Any]:
    """Read a ``.npy`` array (no pickles), with errors naming the file.

    Raises
    ------
    PbrtexIOError
        If the file is missing or not a readable ``.npy`` array of numbers.
    """
    path = Path(path)
    if not path.is_file():
        raise PbrtexIOError(f"{path}: no such file")
    try:
        a = np.load(path, allow_pickle=False)
    except Exception as exc:  # ValueError, OSError, EOFError from a corrupt or foreign file
        raise PbrtexIOError(f"{path}: not a readable .npy array ({exc})") from exc
    if not isinstance(a, np.ndarray) or not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_):
        raise PbrtexIOError(f"{path}: not a numeric .npy array")
    return a


#: ``format`` of a surface manifest (:func:`write_surface`).
SURFACE_FORMAT = "pbrtex-surface/1"
#: File name of the manifest :func:`write_surface` writes in its folder.
SURFACE_MANIFEST = "surface.json"
#: Length units of a surface file and their size in metres (``"world"``: the rig's world units, no
#: physical size; a physical unit needs ``world_unit_m``, the metres of one world unit).
SURFACE_UNITS: dict[str, float | None] = {"world": None, "m": 1.0, "mm": 1e-3, "um": 1e-6}


def world_unit(units: Any, world_unit_m: Any) -> float | None:
    """Check a surface file's ``units`` and ``world_unit_m``; the metres of one world unit (None: ``"world"``).

    Raises
    ------
    ValueError
        Unknown units, a physical unit without a positive ``world_unit_m``, or ``world_unit_m`` with
        ``"world"``; the message starts with the key (``"units: ..."``, ``"world_unit_m: ..."``).
    """
    if not isinstance(units, str) or units not in SURFACE_UNITS:
        raise ValueError(f"units: {units!r} is not one of {sorted(SURFACE_UNITS)}")
    if units == "world":
        if world_unit_m is not None:
            raise ValueError("world_unit_m: only with physical units (m, mm, um), not 'world'")
        return None
    if isinstance(world_unit_m, bool) or not isinstance(world_unit_m, (int, float)) or not (
            np.isfinite(world_unit_m) and world_unit_m > 0):
        raise ValueError(f"world_unit_m: units {units!r} need the metres of one world unit (a number > 0), "
                         f"got {world_unit_m!r}")
    return float(world_unit_m)


def write_surface(out: str | os.PathLike[str], height: NDArray[Any], spacing: float, units: str = "world",
                  albedo: NDArray[Any] | None = None, *, periodic: bool = False, world_unit_m: float | None = None,
                  source: Mapping[str, Any] | None = None) -> Path:
    """Write a surface (height map, optional albedo) in the format of the ``file`` texture generators.

    Writes, each atomically, into the folder ``out``:

    * ``height.exr``: channel ``Z``, the heights (float32) in ``units``;
    * ``albedo.exr`` (if ``albedo`` is given): channels ``R, G, B``, linear reflectance (float32);
    * ``surface.json`` (:data:`SURFACE_MANIFEST`): ``format`` (:data:`SURFACE_FORMAT`), ``shape``,
      ``spacing``, ``units``, ``world_unit_m`` (physical units only), ``periodic``, ``height`` and
      ``albedo`` (``{"file": ..., "sha256": ...}``, names relative to the folder) and ``source``.

    A catalogue entry then names the manifest: ``height = { generator = "file", path =
    "OUT/surface.json" }`` and ``albedo = { generator = "file", path = "OUT/surface.json" }``
    (:mod:`pbrtex.textures.files`).

    Parameters
    ----------
    out : path-like
        Folder to write (created if needed; files of the same names are replaced).
    height : ndarray, shape (N, M)
        Finite heights in ``units``; sample ``(r, c)`` at ``x = +c·spacing``, ``y = −r·spacing``
        (docs/DESIGN.md §1), the map's centre on the view axis when rendered.
    spacing : float
        Distance between neighbouring samples, in ``units`` (> 0).
    units : {"world", "m", "mm", "um"}
        Unit of ``spacing`` and of the heights (:data:`SURFACE_UNITS`).
    albedo : ndarray, shape (N, M, 3), optional
        Finite linear reflectance, ``>= 0`` (values above 1 are kept; the generator clips to [0, 1]).
    periodic : bool
        ``height`` is one period of a periodic surface (repeated as is); otherwise it is mirror-tiled
        where a tile needs more than it covers.
    world_unit_m : float, optional
        Metres of one world unit; required for a physical ``units``, refused for ``"world"``.
    source : mapping, optional
        Provenance recorded as ``source`` (e.g. the dataset, texture, distance and method).

    Returns
    -------
    Path
        The manifest ``out/surface.json``.

    Raises
    ------
    ValueError
        Bad shape, non-finite values, non-positive spacing, unknown units or a missing ``world_unit_m``.
    PbrtexIOError
        A file cannot be written.
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2 or min(h.shape) < 2:
        raise ValueError(f"height: expected shape (N, M) with N, M >= 2, got {np.shape(height)}")
    if not np.all(np.isfinite(h)):
        raise ValueError(f"height: {int(np.sum(~np.isfinite(h)))} non-finite value(s)")
    if isinstance(spacing, bool) or not isinstance(spacing, (int, float, np.floating)) or not (
            np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing: expected a number > 0, got {spacing!r}")
    wu = world_unit(units, world_unit_m)
    if albedo is not None:
        a = np.asarray(albedo, dtype=np.float64)
        if a.shape != h.shape + (3,):
            raise ValueError(f"albedo: expected shape {h.shape + (3,)}, got {a.shape}")
        if not np.all(np.isfinite(a)) or a.min() < 0:
            raise ValueError("albedo: values must be finite and >= 0")
    out = Path(out)
    manifest: dict[str, Any] = {"format": SURFACE_FORMAT, "shape": list(h.shape), "spacing": float(spacing),
                                "units": units, "periodic": bool(periodic), "source": dict(source or {})}
    if wu is not None:
        manifest["world_unit_m"] = wu
    write_exr(out / "height.exr", {"Z": h})
    manifest["height"] = {"file": "height.exr", "sha256": sha256_file(out / "height.exr")}
    if albedo is not None:
        write_exr(out / "albedo.exr", {"RGB": a})
        manifest["albedo"] = {"file": "albedo.exr", "sha256": sha256_file(out / "albedo.exr")}
    write_json(out / SURFACE_MANIFEST, manifest)
    return out / SURFACE_MANIFEST


def read_surface_manifest(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and check a surface manifest written by :func:`write_surface`.

    Returns
    -------
    dict
        ``shape`` (N, M), ``spacing`` (float, in ``units``), ``units``, ``world_unit_m`` (float or
        None), ``periodic`` (bool), ``height`` and ``albedo`` (absolute :class:`~pathlib.Path` of
        each file, ``albedo`` None if absent), ``source`` (dict).

    Raises
    ------
    PbrtexIOError
        Missing or unreadable file.
    ValueError
        Not a surface manifest, or a key is missing or bad (the message names the file and key).
    """
    path = Path(path)
    m = read_json_object(path)
    where = f"{path}: "
    if m.get("format") != SURFACE_FORMAT:
        raise ValueError(f"{where}format: expected {SURFACE_FORMAT!r}, got {m.get('format')!r}")
    for k in ("shape", "spacing", "units", "height"):
        if k not in m:
            raise ValueError(f"{where}missing key {k!r}")
    sp = m["spacing"]
    if isinstance(sp, bool) or not isinstance(sp, (int, float)) or not (np.isfinite(sp) and sp > 0):
        raise ValueError(f"{where}spacing: expected a number > 0, got {sp!r}")
    shape = m["shape"]
    if not (isinstance(shape, list) and len(shape) == 2 and all(isinstance(v, int) and v >= 2 for v in shape)):
        raise ValueError(f"{where}shape: expected [N, M] with N, M >= 2, got {shape!r}")
    try:
        wu = world_unit(m["units"], m.get("world_unit_m"))
    except ValueError as exc:
        raise ValueError(f"{where}{exc}") from None
    periodic = m.get("periodic", False)
    if not isinstance(periodic, bool):
        raise ValueError(f"{where}periodic: expected true or false, got {periodic!r}")
    files: dict[str, Path | None] = {}
    for k in ("height", "albedo"):
        entry = m.get(k)
        if entry is None and k == "albedo":
            files[k] = None
            continue
        if not isinstance(entry, dict) or not isinstance(entry.get("file"), str) or not entry["file"]:
            raise ValueError(f"{where}{k}: expected {{'file': NAME}}, got {entry!r}")
        files[k] = (path.parent / entry["file"]).resolve()
    source = m.get("source", {})
    return {"shape": (shape[0], shape[1]), "spacing": float(sp), "units": m["units"], "world_unit_m": wu,
            "periodic": periodic, "height": files["height"], "albedo": files["albedo"],
            "source": source if isinstance(source, dict) else {}}
