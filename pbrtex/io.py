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
    return out
