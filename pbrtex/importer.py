"""Import real photometric image databases into the pbrtex dataset layout.

A *real-format database* is a folder of ordinary image files plus a few CSV
tables (the format is specified in ``docs/IMPORT.md``)::

    SRC/index.csv        one row per image: texture, group, distance,
                         elevation_deg, tilt_deg, path [, roles]
    SRC/lights.csv       optional: measured light vectors
    SRC/flatfield.csv    optional: flat-field (white reference) image per light
    SRC/distances.csv    optional: camera distance (and pixel footprint) per label

:func:`import_database` validates all of it first (headers of every image
included; PNG and EXR images are decoded for that), then decodes each image
to linear float32 RGB (sRGB or a stated gamma, integer codes scaled by the
declared bit depth), divides by the normalised flat field of its light, and
writes the DESIGN §3 layout with a ``pbrtex-dataset/1`` manifest into a
temporary folder next to the destination, which is renamed into place only
when everything succeeded.  Ground-truth maps are simply absent.

:func:`make_index` builds the index from a *mapping* (TOML) that describes a
database's own file naming, and :func:`export_database` writes a real-format
database from any pbrtex dataset (for tests and for sharing data).

Value conventions: integer sample codes ``v`` of a ``b``-bit image are scaled
to ``v / (2**b − 1)`` in ``[0, 1]`` and then decoded (``"srgb"``: the IEC
61966-2-1 decoding of colour-science; a number ``γ``: ``V**γ``; ``"linear"``:
unchanged).  EXR and floating-point TIFF files are taken as linear already.
"""

from __future__ import annotations

import csv
import fnmatch
import functools
import math
import os
import re
import shutil
import tomllib
import uuid
import warnings
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import io
from .conventions import image_key, light_vector
from .datasets import FORMAT, MANIFEST, Dataset, image_relpath, load

__all__ = [
    "DatabaseError",
    "INDEX_COLUMNS",
    "DEFAULT_DISTANCES",
    "DEFAULT_PHOTOMETRIC_TILTS_DEG",
    "DEFAULT_REFERENCE_TILTS_DEG",
    "ROLES",
    "ImportOptions",
    "IndexRow",
    "ImageInfo",
    "ImportPlan",
    "parse_gamma",
    "parse_distances",
    "parse_tilts",
    "decode_values",
    "encode_values",
    "flatfield_gain",
    "apply_flatfield",
    "probe_image",
    "read_image",
    "write_png",
    "read_index",
    "parse_index_rows",
    "write_index",
    "load_mapping",
    "make_index",
    "plan_import",
    "check_destination",
    "load_rows",
    "import_database",
    "write_plan",
    "export_database",
]


class DatabaseError(ValueError):
    """A real-format database (index, side tables, images, mapping) is invalid.

    The message names the file, and the CSV line where there is one.
    """


#: Columns of ``index.csv``: required ones, then optional ones.
INDEX_COLUMNS: tuple[str, ...] = ("texture", "group", "distance", "elevation_deg", "tilt_deg", "path", "roles")
_INDEX_REQUIRED = ("texture", "distance", "elevation_deg", "tilt_deg", "path")
_INDEX_OPTIONAL = ("group", "roles")

#: Relative camera distances assumed when neither ``--distances`` nor
#: ``distances.csv`` gives them (DESIGN §3 default ratios 1 : 1.5 : 2).
DEFAULT_DISTANCES: dict[str, float] = {"A": 1.0, "B": 1.5, "C": 2.0}
DEFAULT_PHOTOMETRIC_TILTS_DEG: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
#: The thesis' reference ("virtual database") tilts, §6.4.1.
DEFAULT_REFERENCE_TILTS_DEG: tuple[float, ...] = (10.0, 100.0, 190.0, 280.0)
ROLES: tuple[str, ...] = ("photometric", "test", "reference")

_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")
_IMAGE_EXTS = {".png": "png", ".tif": "tiff", ".tiff": "tiff", ".exr": "exr",
               ".jpg": "pillow", ".jpeg": "pillow", ".bmp": "pillow"}
_FLATFIELD_NORMALISE = ("common", "per-light")


# ============================================================ value transforms
def parse_gamma(gamma: str | float) -> str | float:
    """Normalise a gamma specification.

    Parameters
    ----------
    gamma : str or float
        ``"srgb"`` (case-insensitive), ``"linear"``, or a number ``γ > 0``
        (given as float or numeric string) meaning ``linear = V**γ``.

    Returns
    -------
    str or float
        ``"srgb"``, ``"linear"`` or the float ``γ``.
    """
    if isinstance(gamma, str):
        g = gamma.strip().lower()
        if g in ("srgb", "linear"):
            return g
        try:
            value = float(g)
        except ValueError:
            raise ValueError(f"gamma: expected 'srgb', 'linear' or a number > 0, got {gamma!r}") from None
    else:
        value = float(gamma)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"gamma: a numeric gamma must be finite and > 0, got {gamma!r}")
    if value == 1.0:
        return "linear"
    return value


def _decode_unit(v: NDArray[np.float64], gamma: str | float) -> NDArray[np.float64]:
    """Display values in [0, 1] -> linear values in [0, 1]."""
    if gamma == "linear":
        return v
    if gamma == "srgb":
        import colour

        return np.asarray(colour.cctf_decoding(v, function="sRGB"), np.float64)
    return np.power(v, float(gamma))


def _encode_unit(v: NDArray[np.float64], gamma: str | float) -> NDArray[np.float64]:
    if gamma == "linear":
        return v
    if gamma == "srgb":
        import colour

        return np.asarray(colour.cctf_encoding(v, function="sRGB"), np.float64)
    return np.power(v, 1.0 / float(gamma))


def decode_values(samples: ArrayLike, bits: int | None, gamma: str | float = "srgb") -> NDArray[np.float32]:
    """Image samples -> linear float32.

    Parameters
    ----------
    samples : array_like
        Integer codes in ``[0, 2**bits − 1]`` (any shape), or, with
        ``bits=None``, floating-point values that are already linear.
    bits : {8, 16} or None
        Bit depth that scales integer codes to ``[0, 1]``; None for float data.
    gamma : {"srgb", "linear"} or float
        Transfer function of the integer codes (see :func:`parse_gamma`).
        Ignored for float data.

    Returns
    -------
    ndarray of float32, same shape
        Linear values; integer input maps into ``[0, 1]``.
    """
    a = np.asarray(samples)
    if bits is None:
        if not np.issubdtype(a.dtype, np.floating):
            raise ValueError(f"samples: bits=None needs floating-point data, got {a.dtype}")
        return a.astype(np.float32)
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, got {bits!r}")
    if not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"samples: {bits}-bit decoding needs integer codes, got {a.dtype}")
    top = (1 << bits) - 1
    if a.size and (a.min() < 0 or a.max() > top):
        raise ValueError(f"samples: codes outside [0, {top}] for {bits}-bit data")
    return _lut(bits, parse_gamma(gamma))[a.astype(np.intp)]


@functools.lru_cache(maxsize=8)
def _lut(bits: int, gamma: str | float) -> NDArray[np.float32]:
    """Linear value of every code of a bit depth (read-only)."""
    top = (1 << bits) - 1
    lut = _decode_unit(np.arange(top + 1, dtype=np.float64) / top, gamma).astype(np.float32)
    lut.flags.writeable = False
    return lut


def encode_values(linear: ArrayLike, bits: int = 8, gamma: str | float = "srgb") -> NDArray[np.unsignedinteger]:
    """Linear values -> integer codes (the inverse of :func:`decode_values`).

    Parameters
    ----------
    linear : array_like
        Linear values; clipped to ``[0, 1]`` (NaN becomes 0).
    bits : {8, 16}
    gamma : {"srgb", "linear"} or float

    Returns
    -------
    ndarray of uint8 (bits=8) or uint16 (bits=16), same shape
        ``round(encode(clip(linear)) · (2**bits − 1))``.
    """
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, got {bits!r}")
    g = parse_gamma(gamma)
    v = np.nan_to_num(np.asarray(linear, np.float64), nan=0.0)
    v = _encode_unit(np.clip(v, 0.0, 1.0), g)
    top = (1 << bits) - 1
    return np.rint(np.clip(v, 0.0, 1.0) * top).astype(np.uint8 if bits == 8 else np.uint16)


def flatfield_gain(flat: ArrayLike, sin_elevation: float) -> NDArray[np.float64]:
    """Relative irradiance gain of one light from its flat-field image.

    A flat white (or grey) target lit by a light of elevation ε has linear
    radiance ``∝ E(x) · c(x) · sin ε`` (irradiance pattern E, camera gain c):
    the gain is the flat field divided by ``sin ε``, so that the ``sin ε``
    factor, which the Lambertian model itself predicts, stays in the images.

    Parameters
    ----------
    flat : array_like, shape ``(H, W, 3)``
        Linear flat-field image, > 0 everywhere.
    sin_elevation : float
        ``sin ε`` of the light (``L_z`` of the unit light vector), in (0, 1].

    Returns
    -------
    ndarray, shape ``(H, W, 3)``
    """
    f = np.asarray(flat, np.float64)
    if not (0 < sin_elevation <= 1.0 + 1e-12):
        raise ValueError(f"sin_elevation must be in (0, 1], got {sin_elevation}")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError("flat field must be finite and > 0 everywhere")
    return f / sin_elevation


def apply_flatfield(image: ArrayLike, gain: ArrayLike, normaliser: ArrayLike) -> NDArray[np.float32]:
    """Flat-field correction ``image · normaliser / gain``.

    Parameters
    ----------
    image : array_like, shape ``(H, W, 3)``
        Linear image.
    gain : array_like, shape ``(H, W, 3)``
        :func:`flatfield_gain` of the image's light.
    normaliser : array_like, shape ``(3,)``
        Per-channel level the gain is normalised to (for ``"common"``
        normalisation the mean gain of the photometric lights of the same
        texture and distance, so that all lights are equalised; for
        ``"per-light"`` the image's own mean gain).

    Returns
    -------
    ndarray of float32, shape ``(H, W, 3)``
    """
    return (np.asarray(image, np.float64) * np.asarray(normaliser, np.float64) / np.asarray(gain, np.float64)).astype(np.float32)


# ============================================================ image files
@dataclass(frozen=True)
class ImageInfo:
    """What a file's header says.

    Attributes
    ----------
    shape : (int, int)
        ``(H, W)``.
    channels : int
        Channels stored (1 grey, 2 grey+alpha, 3 RGB, 4 RGBA).
    bits : int or None
        8 or 16 for integer samples, None for floating point (linear) data.
    kind : str
        ``png``, ``tiff``, ``exr`` or ``pillow`` (JPEG, BMP).
    """

    shape: tuple[int, int]
    channels: int
    bits: int | None
    kind: str


def _decode_png(path: Path) -> NDArray[np.unsignedinteger]:
    """All samples of a PNG file, as stored: ``(H, W)`` or ``(H, W, C)``, uint8 or uint16.

    Decoded by libpng (``imagecodecs.png_decode``; Pillow reduces 16-bit
    colour PNGs to 8 bits).  Grey of 1, 2 or 4 bits is expanded to 8-bit codes
    ``0..255``, palette images to RGB (RGBA with a transparency chunk), and a
    transparency chunk on grey or RGB becomes an alpha channel.
    """
    import imagecodecs

    data = path.read_bytes()
    if not imagecodecs.png_check(data):
        raise ValueError("not a PNG file (bad signature)")
    try:
        a = imagecodecs.png_decode(data)
    except Exception as exc:  # imagecodecs.PngError (a RuntimeError) and others
        raise ValueError(f"corrupt PNG ({exc})") from None
    if a.dtype not in (np.uint8, np.uint16) or a.ndim not in (2, 3) or 0 in a.shape:
        raise ValueError(f"PNG decoded to an unsupported array ({a.dtype}, shape {a.shape})")
    return a


def _png_info(a: NDArray[np.unsignedinteger]) -> ImageInfo:
    return ImageInfo(a.shape[:2], 1 if a.ndim == 2 else a.shape[2], 8 if a.dtype == np.uint8 else 16, "png")


def write_png(path: str | os.PathLike[str], codes: ArrayLike) -> None:
    """Write an 8- or 16-bit grey or RGB(A) PNG (libpng, zlib level 6), atomically.

    Parameters
    ----------
    path : path-like
    codes : array_like of uint8 or uint16, shape ``(H, W)`` or ``(H, W, C)``, C in 1..4
        The bit depth follows the dtype; C = 2 is grey + alpha.
    """
    import imagecodecs

    a = np.asarray(codes)
    if a.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"codes: expected uint8 or uint16, got {a.dtype}")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4) or 0 in a.shape[:2]:
        raise ValueError(f"codes: expected (H, W[, 1..4]), got shape {np.shape(codes)}")
    data = imagecodecs.png_encode(np.ascontiguousarray(a[:, :, 0] if a.shape[2] == 1 else a), level=6)
    with io.atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _kind(path: Path) -> str:
    k = _IMAGE_EXTS.get(path.suffix.lower())
    if k is None:
        raise ValueError(f"unsupported image format {path.suffix!r}; use PNG, TIFF, EXR (or JPEG/BMP)")
    return k


_PIL_MODES = {"L": 1, "LA": 2, "RGB": 3, "RGBA": 4, "P": 3, "PA": 4}


def probe_image(path: str | os.PathLike[str]) -> ImageInfo:
    """Read an image file's header: size, channels, bit depth.

    TIFF, JPEG and BMP files are read only as far as their headers; PNG and EXR
    files are decoded whole (their libraries read no header alone; a PNG's
    channels and bit depth are those of the decoded samples, see
    :func:`read_image`).

    Parameters
    ----------
    path : path-like
        PNG, TIFF, EXR, JPEG or BMP file (by extension).

    Raises
    ------
    ValueError
        If the file is not a readable image of a supported kind.
    """
    path = Path(path)
    kind = _kind(path)
    if kind == "png":  # no header-only reader in the library: decode
        return _png_info(_decode_png(path))
    if kind == "tiff":
        import tifffile

        try:
            with tifffile.TiffFile(path) as tif:
                s = tif.series[0]
                shape, axes, dtype = tuple(s.shape), s.axes, np.dtype(s.dtype)
        except Exception as exc:
            raise ValueError(f"not a readable TIFF ({exc})") from None
        return ImageInfo(*_tiff_layout(shape, axes), _dtype_bits(dtype), kind)  # type: ignore[misc]
    if kind == "exr":
        ch = io.read_exr_channels(path)
        arr = _exr_rgb(ch)
        return ImageInfo(arr.shape[:2], arr.shape[2], None, kind)
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            mode, (w, h) = im.mode, im.size
    except (UnidentifiedImageError, OSError) as exc:
        raise ValueError(f"not a readable image ({exc})") from None
    if mode not in _PIL_MODES:
        raise ValueError(f"image mode {mode!r} is not supported (8-bit grey/RGB only)")
    return ImageInfo((h, w), _PIL_MODES[mode], 8, kind)


def _tiff_layout(shape: tuple[int, ...], axes: str) -> tuple[tuple[int, int], int]:
    if axes == "YX":
        return (shape[0], shape[1]), 1
    if axes == "YXS" and shape[2] in (1, 2, 3, 4):
        return (shape[0], shape[1]), shape[2]
    if axes == "SYX" and shape[0] in (1, 2, 3, 4):
        return (shape[1], shape[2]), shape[0]
    raise ValueError(f"TIFF layout {axes} {shape} is not a single grey/RGB image")


def _dtype_bits(dtype: np.dtype) -> int | None:
    if dtype == np.uint8:
        return 8
    if dtype == np.uint16:
        return 16
    if np.issubdtype(dtype, np.floating):
        return None
    raise ValueError(f"sample type {dtype} is not supported (uint8, uint16 or float)")


def _exr_rgb(ch: Mapping[str, NDArray[np.float32]]) -> NDArray[np.float32]:
    if all(k in ch for k in "RGB"):
        return np.stack([ch["R"], ch["G"], ch["B"]], axis=-1)
    if "Y" in ch:
        return ch["Y"][:, :, None]
    raise ValueError(f"EXR has no R, G, B or Y channels (has {sorted(ch)})")


def _decode_other(path: Path, info: ImageInfo) -> NDArray[Any]:
    """Samples of a TIFF, EXR or Pillow-read file: ``(H, W)`` or ``(H, W, C)``."""
    if info.kind == "tiff":
        import tifffile

        try:
            with tifffile.TiffFile(path) as tif:
                s = tif.series[0]
                a = np.asarray(s.asarray())
                axes = s.axes
        except Exception as exc:
            raise ValueError(f"TIFF does not decode ({exc})") from None
        if axes == "SYX":
            a = np.moveaxis(a, 0, -1)
    elif info.kind == "exr":
        a = _exr_rgb(io.read_exr_channels(path))
    else:
        from PIL import Image

        try:
            with Image.open(path) as im:
                im.load()
                if im.mode in ("P", "PA"):
                    im = im.convert("RGBA" if im.mode == "PA" or "transparency" in im.info else "RGB")
                a = np.asarray(im)
        except Exception as exc:
            raise ValueError(f"image does not decode ({exc})") from None
        if a.dtype != np.uint8:
            raise ValueError(f"expected 8-bit samples, decoder gave {a.dtype}")
    return a


def read_image(path: str | os.PathLike[str]) -> tuple[NDArray[Any], ImageInfo]:
    """Read an image's samples as ``(H, W, 3)``: grey replicated, alpha dropped.

    PNGs are decoded by libpng (``imagecodecs``): 8- and 16-bit grey, grey +
    alpha, RGB and RGBA exactly, interlaced or not; 1/2/4-bit grey as 8-bit
    codes ``0..255``; palette images as 8-bit RGB.

    Returns
    -------
    samples : ndarray, shape ``(H, W, 3)``
        uint8 / uint16 codes, or float32 linear values (EXR, float TIFF).
    info : ImageInfo
        As :func:`probe_image`.

    Raises
    ------
    ValueError
        If the file does not decode.
    """
    path = Path(path)
    if _kind(path) == "png":  # decoded once (the probe of a PNG decodes it too)
        a = _decode_png(path)
        info = _png_info(a)
    else:
        info = probe_image(path)
        a = _decode_other(path, info)
    if a.ndim == 2:
        a = a[:, :, None]
    if a.shape[:2] != info.shape:
        raise ValueError(f"decoded size {a.shape[:2]} differs from the header's {info.shape}")
    c = a.shape[2]
    if c in (1, 2):
        a = np.repeat(a[:, :, :1], 3, axis=2)
    elif c == 4:
        a = a[:, :, :3]
    if info.bits is None:
        a = a.astype(np.float32)
    return np.ascontiguousarray(a), info


# ============================================================ CSV tables
def _read_csv(path: Path, required: Sequence[str], optional: Sequence[str],
              allow_empty: bool = False) -> list[tuple[int, dict[str, str]]]:
    """Rows of a CSV file as (line number, {column: stripped cell}).

    Blank lines and lines whose first cell starts with ``#`` are skipped.
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise DatabaseError(f"{path}: not UTF-8 text") from None
    except OSError as exc:
        raise DatabaseError(f"{path}: cannot read ({exc.strerror})") from None
    reader = csv.reader(text.splitlines())
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, dict[str, str]]] = []
    for cells in reader:
        line = reader.line_num
        if not cells or all(not c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in cells]
        if header is None:
            header, header_line = cells, line
            unknown = [c for c in header if c not in required and c not in optional]
            if unknown:
                raise DatabaseError(f"{path} line {line}: unknown column(s) {unknown}; "
                                    f"known: {list(required) + list(optional)}")
            dup = sorted({c for c in header if header.count(c) > 1})
            if dup:
                raise DatabaseError(f"{path} line {line}: column(s) {dup} given twice")
            missing = [c for c in required if c not in header]
            if missing:
                raise DatabaseError(f"{path} line {line}: missing column(s) {missing}")
            continue
        if len(cells) != len(header):
            raise DatabaseError(f"{path} line {line}: {len(cells)} cells, the header has {len(header)}")
        rows.append((line, dict(zip(header, cells))))
    if header is None:
        raise DatabaseError(f"{path}: empty (no header row)")
    if not rows and not allow_empty:
        raise DatabaseError(f"{path}: has a header (line {header_line}) but no rows")
    return rows


def _where(file: str | Path, line: int) -> str:
    return f"{file} line {line}"


def _parse_id(value: str, column: str, where: str) -> str:
    if not value:
        raise DatabaseError(f"{where}: {column} is empty")
    if not _ID_RE.match(value) or value in (".", ".."):
        raise DatabaseError(f"{where}: {column} {value!r} is not a valid name (letters, digits, _ . + -; "
                            "it becomes a folder name)")
    return value


def _parse_float(value: str, column: str, where: str) -> float:
    if not value:
        raise DatabaseError(f"{where}: {column} is empty")
    try:
        v = float(value)
    except ValueError:
        raise DatabaseError(f"{where}: {column} {value!r} is not a number") from None
    if not math.isfinite(v):
        raise DatabaseError(f"{where}: {column} {value!r} is not a finite number")
    return v


def _parse_elevation(value: str, where: str, column: str = "elevation_deg") -> float:
    e = _parse_float(value, column, where)
    if not (0.0 < e <= 90.0):
        raise DatabaseError(f"{where}: {column} {value!r} is outside (0, 90] (elevation above the surface plane)")
    return e


def _key(elevation_deg: float, tilt_deg: float) -> str:
    """Image key (file stem) of a light: ``e055_t030``."""
    return image_key(math.radians(elevation_deg), math.radians(tilt_deg))


def _tilt_key(tilt_deg: float) -> int:
    return int(round(tilt_deg)) % 360


def _elev_key(elevation_deg: float) -> int:
    return int(round(elevation_deg))


@dataclass(frozen=True)
class IndexRow:
    """One validated row of the index.

    Attributes
    ----------
    line : int
        Line in ``where`` (the header is line 1 of a file without comments).
    where : str
        The index file (or ``"<index from mapping M>"``) for messages.
    texture, distance : str
    group : str or None
    elevation_deg, tilt_deg : float
        Nominal light angles; ``tilt_deg`` wrapped into ``[0, 360)``.
    path : str
        As given (relative to the database folder, or absolute).
    roles : tuple of str or None
        Explicit roles, or None to infer them.
    """

    line: int
    where: str
    texture: str
    group: str | None
    distance: str
    elevation_deg: float
    tilt_deg: float
    path: str
    roles: tuple[str, ...] | None = None

    @property
    def at(self) -> str:
        """``"<index> line N (<path>)"`` for messages."""
        return f"{self.where} line {self.line} ({self.path})"

    @property
    def key(self) -> str:
        return _key(self.elevation_deg, self.tilt_deg)


def parse_index_rows(rows: Iterable[tuple[int, Mapping[str, str]]], where: str) -> list[IndexRow]:
    """Validate index rows given as (line, {column: text}) pairs.

    Checks each cell (names, finite angles, elevation in (0, 90], roles) and
    the rows together (duplicate lights per texture/distance, a texture given
    two groups, a file named twice).  Checks that need the files or the
    options are in :func:`plan_import`.

    Raises
    ------
    DatabaseError
        Naming ``where`` and the line.
    """
    out: list[IndexRow] = []
    seen: dict[tuple[str, str, str], IndexRow] = {}
    paths: dict[str, IndexRow] = {}
    groups: dict[str, tuple[str, int]] = {}
    for line, r in rows:
        w = _where(where, line)
        unknown = [k for k in r if k not in INDEX_COLUMNS]
        if unknown:
            raise DatabaseError(f"{w}: unknown column(s) {unknown}; known: {list(INDEX_COLUMNS)}")
        texture = _parse_id(r.get("texture", ""), "texture", w)
        distance = _parse_id(r.get("distance", ""), "distance", w)
        group = r.get("group", "") or None
        if group is not None:
            if texture in groups and groups[texture][0] != group:
                raise DatabaseError(f"{w}: texture {texture!r} has group {group!r} here but "
                                    f"{groups[texture][0]!r} on line {groups[texture][1]}")
            groups.setdefault(texture, (group, line))
        elev = _parse_elevation(r.get("elevation_deg", ""), w)
        tilt = _parse_float(r.get("tilt_deg", ""), "tilt_deg", w) % 360.0
        path = r.get("path", "")
        if not path:
            raise DatabaseError(f"{w}: path is empty")
        roles = None
        if r.get("roles"):
            roles = tuple(dict.fromkeys(x for x in re.split(r"[\s;|]+", r["roles"]) if x))
            bad = [x for x in roles if x not in ROLES]
            if bad:
                raise DatabaseError(f"{w}: unknown role(s) {bad}; known: {list(ROLES)}")
        row = IndexRow(line, where, texture, group, distance, elev, float(tilt), path, roles)
        k = (texture, distance, row.key)
        if k in seen:
            raise DatabaseError(f"{row.at}: duplicate of line {seen[k].line}: both are {texture}/{distance} "
                                f"lit at elevation {_elev_key(elev)}°, tilt {_tilt_key(tilt)}°")
        seen[k] = row
        norm = os.path.normpath(path)
        if norm in paths:
            raise DatabaseError(f"{row.at}: the same file is already named on line {paths[norm].line}")
        paths[norm] = row
        out.append(row)
    if not out:
        raise DatabaseError(f"{where}: the index lists no images")
    return out


def read_index(src: str | os.PathLike[str]) -> list[IndexRow]:
    """Read and validate ``SRC/index.csv`` (see :func:`parse_index_rows`)."""
    path = Path(src) / "index.csv"
    if not path.is_file():
        raise DatabaseError(f"{path}: no such file (a database folder needs index.csv, or use a mapping)")
    return parse_index_rows(_read_csv(path, _INDEX_REQUIRED, _INDEX_OPTIONAL), str(path))


def write_index(rows: Iterable[Mapping[str, Any] | IndexRow], path: str | os.PathLike[str]) -> None:
    """Write index rows (dicts with the :data:`INDEX_COLUMNS`, or IndexRow) as CSV, atomically."""
    dicts = []
    for r in rows:
        if isinstance(r, IndexRow):
            r = {"texture": r.texture, "group": r.group or "", "distance": r.distance,
                 "elevation_deg": _fmt_num(r.elevation_deg), "tilt_deg": _fmt_num(r.tilt_deg),
                 "path": r.path, "roles": " ".join(r.roles) if r.roles else ""}
        dicts.append(r)
    cols = [c for c in INDEX_COLUMNS if c in _INDEX_REQUIRED or any(d.get(c) for d in dicts)]
    _write_csv(Path(path), cols, dicts)


def _fmt_num(v: Any) -> str:
    if v is None or v == "":
        return ""
    f = float(v)
    return str(int(f)) if f == int(f) else repr(f)


def _write_csv(path: Path, cols: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    import io as _io

    buf = _io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(cols)
    for r in rows:
        wr.writerow(["" if r.get(c) is None else str(r.get(c)) for c in cols])
    with io.atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")


# ------------------------------------------------------------ side tables
@dataclass(frozen=True)
class _SideRow:
    """A row of lights.csv / flatfield.csv / distances.csv: keys (None = any) and values."""

    line: int
    keys: tuple[tuple[str, Any], ...]
    values: Mapping[str, Any]

    @property
    def specificity(self) -> int:
        return sum(v is not None for _, v in self.keys)

    def matches(self, img: Mapping[str, Any]) -> bool:
        return all(v is None or img[k] == v for k, v in self.keys)


def _image_keys(row: IndexRow) -> dict[str, Any]:
    return {"texture": row.texture, "distance": row.distance,
            "elevation": _elev_key(row.elevation_deg), "tilt": _tilt_key(row.tilt_deg)}


def _side_keys(r: Mapping[str, str], w: str, fields: Sequence[str]) -> tuple[tuple[str, Any], ...]:
    out = []
    for f in fields:
        if f == "texture":
            out.append(("texture", _parse_id(r["texture"], "texture", w) if r.get("texture") else None))
        elif f == "distance":
            out.append(("distance", _parse_id(r["distance"], "distance", w) if r.get("distance") else None))
        elif f == "elevation":
            out.append(("elevation", _elev_key(_parse_elevation(r["elevation_deg"], w)) if r.get("elevation_deg") else None))
        elif f == "tilt":
            out.append(("tilt", _tilt_key(_parse_float(r.get("tilt_deg", ""), "tilt_deg", w))))
    return tuple(out)


def _check_side_dups(rows: list[_SideRow], where: Path) -> None:
    seen: dict[tuple, int] = {}
    for r in rows:
        if r.keys in seen:
            raise DatabaseError(f"{_where(where, r.line)}: duplicate of line {seen[r.keys]} (same "
                                + ", ".join(f"{k}={'any' if v is None else v}" for k, v in r.keys) + ")")
        seen[r.keys] = r.line


def _match_side(rows: Sequence[_SideRow], img: IndexRow, where: Path) -> _SideRow | None:
    keys = _image_keys(img)
    cands = [r for r in rows if r.matches(keys)]
    if not cands:
        return None
    best = max(r.specificity for r in cands)
    top = [r for r in cands if r.specificity == best]
    if len(top) > 1:
        raise DatabaseError(f"{img.at}: ambiguous: lines {[r.line for r in top]} of {where} all apply to it "
                            "equally; make one more specific")
    return top[0]


def _read_lights(path: Path) -> list[_SideRow]:
    out = []
    for line, r in _read_csv(path, ("tilt_deg", "x", "y", "z"), ("texture", "distance", "elevation_deg")):
        w = _where(path, line)
        keys = _side_keys(r, w, ("texture", "distance", "elevation", "tilt"))
        v = np.array([_parse_float(r[c], c, w) for c in "xyz"])
        n = float(np.linalg.norm(v))
        if n == 0:
            raise DatabaseError(f"{w}: light vector is zero")
        if v[2] <= 0:
            raise DatabaseError(f"{w}: light vector has z = {v[2]} <= 0 (below the surface; "
                                "L points from the surface to the light, z toward the camera)")
        out.append(_SideRow(line, keys, {"light": (v / n).tolist()}))
    _check_side_dups(out, path)
    return out


def _read_flatfields(path: Path) -> list[_SideRow]:
    out = []
    for line, r in _read_csv(path, ("tilt_deg", "path"), ("texture", "distance", "elevation_deg")):
        w = _where(path, line)
        keys = _side_keys(r, w, ("texture", "distance", "elevation", "tilt"))
        if not r["path"]:
            raise DatabaseError(f"{w}: path is empty")
        out.append(_SideRow(line, keys, {"path": r["path"]}))
    _check_side_dups(out, path)
    return out


def _read_distances(path: Path) -> list[_SideRow]:
    out = []
    for line, r in _read_csv(path, ("distance", "camera_distance"), ("texture", "footprint")):
        w = _where(path, line)
        keys = _side_keys(r, w, ("texture", "distance"))
        d = _parse_float(r["camera_distance"], "camera_distance", w)
        if d <= 0:
            raise DatabaseError(f"{w}: camera_distance must be > 0, got {d}")
        fp = None
        if r.get("footprint"):
            fp = _parse_float(r["footprint"], "footprint", w)
            if fp <= 0:
                raise DatabaseError(f"{w}: footprint must be > 0, got {fp}")
        out.append(_SideRow(line, keys, {"camera_distance": d, "footprint": fp}))
    _check_side_dups(out, path)
    return out


def parse_distances(text: str | Mapping[str, float]) -> dict[str, float]:
    """``"A=1,B=1.5,C=2"`` (or a mapping) -> ``{"A": 1.0, "B": 1.5, "C": 2.0}``.

    Values are relative (or absolute) camera distances, > 0; only their ratios
    matter for prediction.
    """
    if isinstance(text, Mapping):
        items = [(str(k), v) for k, v in text.items()]
    else:
        items = []
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            if "=" not in part:
                raise ValueError(f"distances: expected LABEL=VALUE items like 'A=1,B=1.5', got {part!r}")
            k, v = part.split("=", 1)
            items.append((k.strip(), v.strip()))
    out: dict[str, float] = {}
    for k, v in items:
        _parse_id(k, "distance label", "distances")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"distances: {k}={v!r} is not a number") from None
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"distances: {k}={v!r} must be a finite number > 0")
        if k in out:
            raise ValueError(f"distances: label {k!r} given twice")
        out[k] = f
    if not out:
        raise ValueError("distances: no LABEL=VALUE items")
    return out


def parse_tilts(text: str | Iterable[float], name: str = "tilts") -> tuple[float, ...]:
    """``"0,90,180,270"`` (or numbers) -> tilts in degrees, wrapped into [0, 360), distinct."""
    parts: list[Any] = [p for p in text.replace(" ", ",").split(",") if p] if isinstance(text, str) else list(text)
    out = []
    for p in parts:
        try:
            f = float(p)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {p!r} is not a number") from None
        if not math.isfinite(f):
            raise ValueError(f"{name}: {p!r} is not finite")
        out.append(f % 360.0)
    keys = [_tilt_key(t) for t in out]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{name}: a tilt is given twice ({list(parts)})")
    return tuple(out)


# ============================================================ mapping (own naming)
_NUM_RE = r"[-+]?\d+(?:\.\d+)?"
_FIELD_DEFAULT_RE = {"texture": r"[^/]+?", "group": r"[^/]+?", "distance": r"[^/]+?",
                     "elevation_deg": _NUM_RE, "tilt_deg": _NUM_RE}
_MAPPING_KEYS = {"files", "values", "groups", "ignore"}
_FILES_KEYS = {"pattern", "texture", "group", "distance", "elevation_deg", "tilt_deg", "roles"}


def _compile_pattern(pattern: str, where: str) -> tuple[re.Pattern[str], list[str]]:
    """Compile ``{field}`` / ``{field:REGEX}`` templates to a regex over '/'-separated paths."""
    out = []
    names: list[str] = []
    i = 0
    n_anon = 0
    while i < len(pattern):
        ch = pattern[i]
        if ch == "}":
            raise DatabaseError(f"{where}: pattern {pattern!r}: unmatched '}}' at {i}")
        if ch != "{":
            j = i
            while j < len(pattern) and pattern[j] not in "{}":
                j += 1
            lit = pattern[i:j]
            # '*' in literals is a wildcard within one path component
            out.append(".*?".join("[^/]*?".join(re.escape(s) for s in part.split("*")) for part in lit.split("**")))
            i = j
            continue
        depth, j = 1, i + 1
        while j < len(pattern) and depth:
            depth += {"{": 1, "}": -1}.get(pattern[j], 0)
            j += 1
        if depth:
            raise DatabaseError(f"{where}: pattern {pattern!r}: unmatched '{{' at {i}")
        body = pattern[i + 1:j - 1]
        name, _, rx = body.partition(":")
        name = name.strip()
        if name.startswith("_") or name == "":
            n_anon += 1
            rx = rx or r"[^/]*?"
            out.append(f"(?:{rx})")
        else:
            if name not in _FIELD_DEFAULT_RE:
                raise DatabaseError(f"{where}: pattern {pattern!r}: unknown field {{{name}}}; known: "
                                    f"{sorted(_FIELD_DEFAULT_RE)} (or {{_...}} to ignore a part)")
            if name in names:
                out.append(f"(?P={name})")
            else:
                names.append(name)
                out.append(f"(?P<{name}>{rx or _FIELD_DEFAULT_RE[name]})")
        i = j
    try:
        return re.compile("".join(out) + r"\Z"), names
    except re.error as exc:
        raise DatabaseError(f"{where}: pattern {pattern!r} is not a valid template ({exc})") from None


def load_mapping(path: str | os.PathLike[str] | Mapping[str, Any]) -> dict[str, Any]:
    """Read and check a mapping (TOML) that describes a database's own file naming.

    Format (see ``docs/IMPORT.md`` and ``scenes/import_example/``)::

        ignore = ["*.txt"]                    # globs (relative paths) to skip
        [[files]]                             # tried in order; first match wins
        pattern = "{texture}/{distance}/{texture}_{tilt_deg:\\d{3}}.png"
        elevation_deg = 55                    # constants for fields not in the name
        [values.distance]                     # text in the name -> value
        dist1 = "A"
        [groups]                              # group -> textures
        isotropic = ["T1", "T2"]

    Returns
    -------
    dict
        The mapping with compiled patterns under ``"_compiled"``.
    """
    where = str(path) if not isinstance(path, Mapping) else "<mapping>"
    if isinstance(path, Mapping):
        m = dict(path)
    else:
        p = Path(path)
        try:
            m = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise DatabaseError(f"{p}: no such mapping file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise DatabaseError(f"{p}: not valid TOML ({exc})") from None
    unknown = set(m) - _MAPPING_KEYS
    if unknown:
        raise DatabaseError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_MAPPING_KEYS)}")
    files = m.get("files")
    if not isinstance(files, list) or not files:
        raise DatabaseError(f"{where}: needs at least one [[files]] table with a pattern")
    compiled = []
    for i, f in enumerate(files, 1):
        w = f"{where} [[files]] #{i}"
        if not isinstance(f, dict) or "pattern" not in f:
            raise DatabaseError(f"{w}: needs a 'pattern'")
        bad = set(f) - _FILES_KEYS
        if bad:
            raise DatabaseError(f"{w}: unknown key(s) {sorted(bad)}; known: {sorted(_FILES_KEYS)}")
        rx, names = _compile_pattern(str(f["pattern"]), w)
        consts = {k: v for k, v in f.items() if k not in ("pattern",)}
        both = set(names) & set(consts)
        if both:
            raise DatabaseError(f"{w}: {sorted(both)} both in the pattern and given as constants")
        have = set(names) | set(consts)
        missing = [c for c in _INDEX_REQUIRED if c != "path" and c not in have]
        if missing:
            raise DatabaseError(f"{w}: pattern {f['pattern']!r} gives no {missing}: add fields or constants")
        compiled.append((rx, names, consts))
    values = m.get("values", {})
    if not isinstance(values, dict) or any(k not in _FIELD_DEFAULT_RE or not isinstance(v, dict) for k, v in values.items()):
        raise DatabaseError(f"{where}: [values.<field>] tables must name fields among {sorted(_FIELD_DEFAULT_RE)}")
    groups = m.get("groups", {})
    tex_group: dict[str, str] = {}
    if not isinstance(groups, dict):
        raise DatabaseError(f"{where}: [groups] must map group names to lists of textures")
    for g, texs in groups.items():
        if not isinstance(texs, list):
            raise DatabaseError(f"{where}: [groups] {g} must be a list of textures")
        for t in texs:
            if str(t) in tex_group:
                raise DatabaseError(f"{where}: texture {t!r} is in groups {tex_group[str(t)]!r} and {g!r}")
            tex_group[str(t)] = str(g)
    ignore = m.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(g, str) for g in ignore):
        raise DatabaseError(f"{where}: ignore must be a list of glob patterns (strings), got {ignore!r}")
    out = dict(m)
    out["_compiled"] = compiled
    out["_tex_group"] = tex_group
    out["_where"] = where
    return out


def make_index(src: str | os.PathLike[str], mapping: str | os.PathLike[str] | Mapping[str, Any],
               *, exclude: Iterable[str] = ()) -> list[dict[str, str]]:
    """Build index rows from a database's own file naming.

    Every image file (by extension) under ``src`` is matched against the
    mapping's patterns (paths relative to ``src`` with '/' separators); the
    first matching pattern gives its fields, the ``[values.<field>]`` tables
    translate them, constants fill the rest, ``[groups]`` gives the groups.

    Parameters
    ----------
    src : path-like
        Database folder.
    mapping : path-like or dict
        See :func:`load_mapping`.
    exclude : iterable of str
        Relative paths to leave out (e.g. the flat-field images).

    Returns
    -------
    list of dict
        Rows with the :data:`INDEX_COLUMNS` as strings, sorted by texture,
        distance, elevation and tilt (numerically), then path; row
        ``i`` is line ``i + 2`` of the file :func:`write_index` writes.

    Raises
    ------
    DatabaseError
        If an image file matches no pattern (and no ``ignore`` glob), or no
        file matches at all.
    """
    m = mapping if isinstance(mapping, Mapping) and "_compiled" in mapping else load_mapping(mapping)
    root = Path(src)
    if not root.is_dir():
        raise DatabaseError(f"{root}: not a folder")
    skip = {os.path.normpath(e) for e in exclude}
    rows: list[dict[str, str]] = []
    unmatched: list[str] = []
    for p in sorted(root.rglob("*")):
        if not p.is_file() or p.suffix.lower() not in _IMAGE_EXTS:
            continue
        rel = p.relative_to(root).as_posix()
        if os.path.normpath(rel) in skip or any(fnmatch.fnmatchcase(rel, g) for g in m.get("ignore", [])):
            continue
        for rx, names, consts in m["_compiled"]:
            mt = rx.match(rel)
            if mt:
                break
        else:
            unmatched.append(rel)
            continue
        row: dict[str, str] = {}
        for k, v in consts.items():
            row[k] = " ".join(v) if k == "roles" and isinstance(v, list) else str(v)
        for name in names:
            text = mt.group(name)
            vmap = m.get("values", {}).get(name, {})
            row[name] = str(vmap.get(text, text))
        if not row.get("group") and row.get("texture") in m["_tex_group"]:
            row["group"] = m["_tex_group"][row["texture"]]
        row["path"] = rel
        rows.append({c: row.get(c, "") for c in INDEX_COLUMNS})
    if unmatched:
        more = f" and {len(unmatched) - 5} more" if len(unmatched) > 5 else ""
        raise DatabaseError(f"{m['_where']}: {len(unmatched)} image file(s) under {root} match no pattern: "
                            f"{unmatched[:5]}{more} (add a pattern or an 'ignore' glob)")
    if not rows:
        raise DatabaseError(f"{m['_where']}: no image file under {root} matches a pattern")

    def num(v: str) -> tuple[int, float, str]:
        try:
            return (0, float(v), "")
        except ValueError:
            return (1, 0.0, v)

    rows.sort(key=lambda r: (r["texture"], r["distance"], num(r["elevation_deg"]), num(r["tilt_deg"]), r["path"]))
    return rows


# ============================================================ plan (validation)
@dataclass(frozen=True)
class ImportOptions:
    """Options of an import (recorded in the manifest's config).

    Attributes
    ----------
    gamma : "srgb", "linear" or float
        Transfer function of integer images.
    bits : {8, 16}
        Declared bit depth of integer images; every integer file must have it.
    photometric_tilts_deg : tuple of float
        Tilts of the photometric (CPS) set; each texture/distance needs all.
    reference_tilts_deg : tuple of float
        Tilts whose images get the role ``reference`` instead of ``test``.
    photometric_elevation_deg : float or None
        Elevation of the photometric set; None: the only one present.
    distances : dict or None
        Camera distance per label; None: ``distances.csv`` if present,
        else :data:`DEFAULT_DISTANCES`.
    flatfield_normalise : {"common", "per-light"}
        See :func:`apply_flatfield`.
    max_light_deviation_deg : float
        Largest angle allowed between a measured light and its nominal angles.
    """

    gamma: str | float = "srgb"
    bits: int = 8
    photometric_tilts_deg: tuple[float, ...] = DEFAULT_PHOTOMETRIC_TILTS_DEG
    reference_tilts_deg: tuple[float, ...] = DEFAULT_REFERENCE_TILTS_DEG
    photometric_elevation_deg: float | None = None
    distances: Mapping[str, float] | None = None
    flatfield_normalise: str = "common"
    max_light_deviation_deg: float = 20.0

    def checked(self) -> "ImportOptions":
        """A copy with every value validated and normalised (ValueError on bad ones)."""
        if self.bits not in (8, 16):
            raise ValueError(f"bits must be 8 or 16, got {self.bits!r}")
        ph = parse_tilts(self.photometric_tilts_deg, "photometric tilts")
        if len(ph) < 3:
            raise ValueError(f"photometric tilts: photometric stereo needs >= 3 lights, got {list(ph)}")
        ref = parse_tilts(self.reference_tilts_deg, "reference tilts")
        pe = self.photometric_elevation_deg
        if pe is not None and not (0 < float(pe) <= 90):
            raise ValueError(f"photometric elevation must be in (0, 90], got {pe}")
        if self.flatfield_normalise not in _FLATFIELD_NORMALISE:
            raise ValueError(f"flatfield_normalise must be one of {_FLATFIELD_NORMALISE}, got {self.flatfield_normalise!r}")
        if not (0 < float(self.max_light_deviation_deg) <= 180):
            raise ValueError(f"max_light_deviation_deg must be in (0, 180], got {self.max_light_deviation_deg}")
        d = None if self.distances is None else parse_distances(self.distances)
        return replace(self, gamma=parse_gamma(self.gamma), photometric_tilts_deg=ph, reference_tilts_deg=ref,
                       photometric_elevation_deg=None if pe is None else float(pe), distances=d,
                       max_light_deviation_deg=float(self.max_light_deviation_deg))


@dataclass
class PlannedImage:
    """One image to import: its index row and everything validated about it."""

    row: IndexRow
    source: Path
    info: ImageInfo
    roles: tuple[str, ...]
    camera_distance: float
    footprint: float | None
    light: tuple[float, float, float] | None = None
    flatfield: Path | None = None
    flatfield_info: ImageInfo | None = None

    @property
    def relpath(self) -> str:
        return image_relpath(self.row.texture, self.row.distance,
                             math.radians(self.row.elevation_deg), math.radians(self.row.tilt_deg))


@dataclass
class ImportPlan:
    """A fully validated import: nothing has been written.

    Attributes
    ----------
    src : Path
    options : ImportOptions
    textures : dict
        ``{texture: {"group": group or None}}`` in index order.
    groups : dict
        ``{(texture, distance): [PlannedImage, ...]}`` sorted by tilt.
    config : dict
        What goes into the manifest's ``config``.
    """

    src: Path
    options: ImportOptions
    textures: dict[str, dict[str, Any]]
    groups: dict[tuple[str, str], list[PlannedImage]]
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def images(self) -> list[PlannedImage]:
        return [im for g in self.groups.values() for im in g]

    def summary(self) -> str:
        """One line: counts of textures, distances, images by role."""
        n = len(self.images)
        cd = {d: ims[0].camera_distance for (_, d), ims in self.groups.items()}
        dists = sorted(cd, key=lambda d: (cd[d], d))
        roles = {r: sum(r in im.roles for im in self.images) for r in ROLES}
        ff = sum(im.flatfield is not None for im in self.images)
        lt = sum(im.light is not None for im in self.images)
        return (f"{n} images of {len(self.textures)} textures at distances "
                + ", ".join(f"{d} ({cd[d]:g})" for d in dists)
                + f"; roles: {roles['photometric']} photometric, {roles['test']} test, "
                f"{roles['reference']} reference; {lt} measured lights; {ff} flat-fielded")


def _resolve(src: Path, rel: str) -> Path:
    p = Path(rel)
    return p if p.is_absolute() else src / p


def _infer_roles(row: IndexRow, opts: ImportOptions, photometric_elevation: int | None) -> tuple[str, ...]:
    if row.roles is not None:
        return row.roles
    t = _tilt_key(row.tilt_deg)
    roles = []
    if t in {_tilt_key(x) for x in opts.photometric_tilts_deg} and (
            photometric_elevation is None or _elev_key(row.elevation_deg) == photometric_elevation):
        roles.append("photometric")
    if t in {_tilt_key(x) for x in opts.reference_tilts_deg}:
        roles.append("reference")
    else:
        roles.append("test")
    return tuple(roles)


def plan_import(src: str | os.PathLike[str], options: ImportOptions | None = None, *,
                rows: Sequence[IndexRow] | None = None) -> ImportPlan:
    """Validate a database completely without writing anything.

    Reads the index (or takes ``rows``, e.g. from a mapping), the optional
    side tables, and every image's and flat field's header (PNG and EXR files
    are decoded for it); checks that every file exists and opens, bit depths
    match the declaration, sizes agree within each texture and distance, each
    texture and distance has the full photometric set, and measured lights
    agree with their nominal angles.

    Parameters
    ----------
    src : path-like
        Database folder.
    options : ImportOptions, optional
    rows : sequence of IndexRow, optional
        Validated index rows; default :func:`read_index` ``(src)``.

    Returns
    -------
    ImportPlan

    Raises
    ------
    DatabaseError
        The first problem found, naming the file and the index line.
    """
    opts = (options or ImportOptions()).checked()
    src = Path(src)
    if not src.is_dir():
        raise DatabaseError(f"{src}: not a folder")
    if rows is None:
        rows = read_index(src)
    if not rows:
        raise DatabaseError(f"{src}: the index lists no images")
    textures: dict[str, dict[str, Any]] = {}
    for r in rows:
        textures.setdefault(r.texture, {"group": None})
        if r.group is not None:
            textures[r.texture]["group"] = r.group

    # ---- side tables
    lights = _read_lights(src / "lights.csv") if (src / "lights.csv").is_file() else []
    flats = _read_flatfields(src / "flatfield.csv") if (src / "flatfield.csv").is_file() else []
    if opts.distances is not None:
        dist_rows = [_SideRow(0, (("texture", None), ("distance", k)), {"camera_distance": v, "footprint": None})
                     for k, v in opts.distances.items()]
        dist_src, dist_where = "option", Path("--distances")
    elif (src / "distances.csv").is_file():
        dist_rows = _read_distances(src / "distances.csv")
        dist_src, dist_where = "distances.csv", src / "distances.csv"
    else:
        dist_rows = [_SideRow(0, (("texture", None), ("distance", k)), {"camera_distance": v, "footprint": None})
                     for k, v in DEFAULT_DISTANCES.items()]
        dist_src, dist_where = "default", Path("default distances A=1,B=1.5,C=2")

    # ---- photometric elevation per texture/distance, roles
    by_group: dict[tuple[str, str], list[IndexRow]] = {}
    for r in rows:
        by_group.setdefault((r.texture, r.distance), []).append(r)
    ph_keys = {_tilt_key(t) for t in opts.photometric_tilts_deg}
    ph_elev: dict[tuple[str, str], int | None] = {}
    for g, rs in by_group.items():
        if opts.photometric_elevation_deg is not None:
            ph_elev[g] = _elev_key(opts.photometric_elevation_deg)
            continue
        elevs = sorted({_elev_key(r.elevation_deg) for r in rs if _tilt_key(r.tilt_deg) in ph_keys})
        if len(elevs) > 1:
            raise DatabaseError(f"{rs[0].where}: {g[0]}/{g[1]} has photometric tilts at elevations {elevs}°: "
                                "say which set is photometric (--photometric-elevation)")
        ph_elev[g] = elevs[0] if elevs else None

    used_lights: set[int] = set()
    used_flats: set[int] = set()
    used_dists: set[int] = set()
    groups: dict[tuple[str, str], list[PlannedImage]] = {}
    for g, rs in by_group.items():
        planned = []
        for r in rs:
            p = _resolve(src, r.path)
            info = _probe_checked(p, opts.bits, r.at)
            dr = _match_side(dist_rows, r, dist_where)
            if dr is None:
                raise DatabaseError(f"{r.at}: no camera distance for distance label {r.distance!r} in {dist_where} "
                                    "(give --distances LABEL=VALUE,... or a distances.csv row)")
            used_dists.add(id(dr))
            im = PlannedImage(r, p, info, _infer_roles(r, opts, ph_elev[g]),
                              float(dr.values["camera_distance"]), dr.values["footprint"])
            if lights:
                lr = _match_side(lights, r, src / "lights.csv")
                if lr is not None:
                    used_lights.add(id(lr))
                    v = np.asarray(lr.values["light"])
                    nominal = light_vector(math.radians(r.tilt_deg), math.radians(r.elevation_deg))
                    dev = math.degrees(math.acos(float(np.clip(v @ nominal, -1, 1))))
                    if dev > opts.max_light_deviation_deg:
                        raise DatabaseError(
                            f"{_where(src / 'lights.csv', lr.line)}: measured light {np.round(v, 4).tolist()} is "
                            f"{dev:.1f}° from the nominal elevation {r.elevation_deg:g}°, tilt {r.tilt_deg:g}° of "
                            f"{r.at} (limit {opts.max_light_deviation_deg:g}°; x = +col, y = up the image, "
                            "z toward the camera)")
                    im.light = tuple(float(x) for x in v)  # type: ignore[assignment]
            if flats:
                fr = _match_side(flats, r, src / "flatfield.csv")
                if fr is None:
                    raise DatabaseError(f"{r.at}: no flat field for this light in {src / 'flatfield.csv'} "
                                        "(every image needs one when flatfield.csv exists)")
                used_flats.add(id(fr))
                fp = _resolve(src, fr.values["path"])
                fw = f"{_where(src / 'flatfield.csv', fr.line)} ({fr.values['path']})"
                finfo = _probe_checked(fp, opts.bits, fw)
                if finfo.shape != info.shape:
                    raise DatabaseError(f"{fw}: flat field is {finfo.shape[0]}×{finfo.shape[1]} but {r.at} is "
                                        f"{info.shape[0]}×{info.shape[1]}")
                im.flatfield, im.flatfield_info = fp, finfo
            planned.append(im)
        first = planned[0]
        for im in planned[1:]:
            if im.info.shape != first.info.shape:
                raise DatabaseError(f"{im.row.at}: image is {im.info.shape[0]}×{im.info.shape[1]} (rows×cols) but "
                                    f"{first.row.at} is {first.info.shape[0]}×{first.info.shape[1]}; all images of "
                                    f"{g[0]}/{g[1]} must be pixel-aligned")
        ph = [im for im in planned if "photometric" in im.roles]
        have = {_tilt_key(im.row.tilt_deg) for im in ph}
        want = sorted(ph_keys)
        if sorted(have) != want or len(ph) != len(want) or len({_elev_key(im.row.elevation_deg) for im in ph}) > 1:
            missing = sorted(set(want) - have)
            extra = sorted(have - set(want))
            lines = sorted(r.line for r in rs)
            raise DatabaseError(
                f"{rs[0].where} lines {lines[0]}-{lines[-1]}: {g[0]}/{g[1]} lacks a complete photometric set at "
                f"one elevation: needs tilts {want}°"
                + (f", missing {missing}°" if missing else "") + (f", unexpected {extra}°" if extra else "")
                + (f" (photometric images at elevations {sorted({_elev_key(im.row.elevation_deg) for im in ph})}°)"
                   if len({_elev_key(im.row.elevation_deg) for im in ph}) > 1 else ""))
        planned.sort(key=lambda im: (_tilt_key(im.row.tilt_deg), _elev_key(im.row.elevation_deg)))
        groups[g] = planned

    for table, used, name in ((lights, used_lights, "lights.csv"), (flats, used_flats, "flatfield.csv")):
        for sr in table:
            if id(sr) not in used:
                raise DatabaseError(f"{_where(src / name, sr.line)}: applies to no image of the index")
    if dist_src == "distances.csv":
        for sr in dist_rows:
            if id(sr) not in used_dists:
                raise DatabaseError(f"{_where(dist_where, sr.line)}: applies to no image of the index")
    # ---- distances must be consistent with the order of labels per texture: strictly positive, distinct
    for t in textures:
        cds: dict[float, str] = {}
        for (tt, d), ims in groups.items():
            if tt == t:
                cd = ims[0].camera_distance
                if cd in cds:
                    raise DatabaseError(f"{dist_where}: texture {t!r}: distances {cds[cd]!r} and {d!r} have the "
                                        f"same camera distance {cd:g}")
                cds[cd] = d

    config = {
        "importer": "pbrtex.importer",
        "src": str(src.resolve()),
        "gamma": opts.gamma,
        "bits": opts.bits,
        "photometric_tilts_deg": list(opts.photometric_tilts_deg),
        "reference_tilts_deg": list(opts.reference_tilts_deg),
        "photometric_elevation_deg": opts.photometric_elevation_deg,
        "distances": {d: ims[0].camera_distance for (_, d), ims in sorted(groups.items())},
        "distances_source": dist_src,
        "lights_csv": bool(lights),
        "flatfield_csv": bool(flats),
        "flatfield_normalise": opts.flatfield_normalise if flats else None,
        "max_light_deviation_deg": opts.max_light_deviation_deg,
    }
    for name in ("index.csv", "lights.csv", "flatfield.csv", "distances.csv"):
        if (src / name).is_file():
            config.setdefault("source_sha256", {})[name] = io.sha256_file(src / name)
    return ImportPlan(src, opts, textures, groups, config)


def _probe_checked(path: Path, bits: int, where: str) -> ImageInfo:
    """:func:`probe_image` of a file that must exist, decode and match the declared bit depth."""
    if not path.is_file():
        raise DatabaseError(f"{where}: file not found: {path}")
    try:
        info = probe_image(path)
    except (ValueError, OSError, io.PbrtexIOError) as exc:
        raise DatabaseError(f"{where}: {path} does not decode: {exc}") from None
    _check_bits(info, bits, f"{where}: {path}")
    return info


def _check_bits(info: ImageInfo, bits: int, where: str) -> None:
    if info.bits is not None and info.bits != bits:
        raise DatabaseError(f"{where}: the file has {info.bits}-bit samples but {bits}-bit was declared "
                            f"(--bits {info.bits} if the whole database is {info.bits}-bit)")


# ============================================================ execution
@contextmanager
def _staged_folder(out: Path, force: bool, what: str) -> Iterator[Path]:
    """Yield a temporary folder next to ``out``; on success it replaces ``out``.

    On any exception (including KeyboardInterrupt) the temporary folder is
    removed and ``out`` is untouched.
    """
    created = []  # parent folders made here, removed again on failure
    p = out.parent
    while not p.exists():
        created.append(p)
        p = p.parent
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.{what}-{uuid.uuid4().hex[:8]}"
    try:
        tmp.mkdir()
    except BaseException:
        for c in created:
            with suppress(OSError):
                c.rmdir()
        raise
    try:
        yield tmp
        if out.exists():
            if not force:  # appeared meanwhile
                raise DatabaseError(f"{out}: exists (use --force to replace it)")
            trash = out.parent / f".{out.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(out, trash)
            os.replace(tmp, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for c in created:  # innermost first; only if still empty
            with suppress(OSError):
                c.rmdir()
        raise


def check_destination(out: Path, force: bool, protect: Sequence[Path] = (), marker: str = MANIFEST) -> None:
    """Refuse destinations that exist (without force), that are not ours to replace, or overlap sources."""
    ro = out.resolve()
    for p in protect:
        rp = p.resolve()
        if ro == rp or rp.is_relative_to(ro) or ro.is_relative_to(rp):
            raise DatabaseError(f"{out}: the output folder must not be, contain or lie inside the source {p}")
    if out.exists():
        if not out.is_dir():
            raise DatabaseError(f"{out}: exists and is not a folder")
        if any(out.iterdir()):
            if not force:
                raise DatabaseError(f"{out}: exists and is not empty (use --force to replace it)")
            if not (out / marker).is_file():
                kind = "a pbrtex dataset" if marker == MANIFEST else "a real-format database"
                raise DatabaseError(f"{out}: exists and is not {kind} (no {marker}); not replacing it even with --force")


def _decode_file(path: Path, info: ImageInfo, opts: ImportOptions, where: str) -> NDArray[np.float32]:
    try:
        samples, got = read_image(path)
    except (ValueError, OSError, io.PbrtexIOError) as exc:
        raise DatabaseError(f"{where}: {path} does not decode: {exc}") from None
    if got != info:
        raise DatabaseError(f"{where}: {path} changed during the import")
    lin = decode_values(samples, info.bits, opts.gamma)
    if not np.all(np.isfinite(lin)):
        raise DatabaseError(f"{where}: {path} has non-finite values")
    return lin


def load_rows(src: str | os.PathLike[str], mapping: str | os.PathLike[str] | Mapping[str, Any] | None = None
              ) -> tuple[list[IndexRow], dict[str, Any] | None]:
    """The validated index rows of a database: from ``index.csv``, or built by a mapping.

    Returns
    -------
    rows : list of IndexRow
    mapping_config : dict or None
        With a mapping: ``{"mapping": <its tables>, "source_sha256": {"mapping": ...}}``
        for the manifest's config; None without.
    """
    src = Path(src)
    if mapping is None:
        return read_index(src), None
    if (src / "index.csv").is_file():
        raise DatabaseError(f"{src / 'index.csv'}: exists, and a mapping was given too: use one of them")
    m = load_mapping(mapping)
    exclude = [fr.values["path"] for fr in _read_flatfields(src / "flatfield.csv")] \
        if (src / "flatfield.csv").is_file() else []
    raw = make_index(src, m, exclude=exclude)
    rows = parse_index_rows([(i + 2, r) for i, r in enumerate(raw)], f"<index from {m['_where']}>")
    cfg: dict[str, Any] = {"mapping": {k: v for k, v in m.items() if not k.startswith("_")}}
    if not isinstance(mapping, Mapping):
        cfg["mapping_sha256"] = io.sha256_file(mapping)
    return rows, cfg


def import_database(src: str | os.PathLike[str], out: str | os.PathLike[str], *,
                    options: ImportOptions | None = None, mapping: str | os.PathLike[str] | Mapping[str, Any] | None = None,
                    force: bool = False, progress: Callable[[int, int], None] | None = None) -> Dataset:
    """Convert a real-format database into a pbrtex dataset.

    Parameters
    ----------
    src : path-like
        Database folder (``index.csv`` and images, see ``docs/IMPORT.md``).
    out : path-like
        Dataset folder to create.  It must not exist or be empty, unless
        ``force``, which replaces an existing pbrtex dataset (never another
        kind of folder).
    options : ImportOptions, optional
    mapping : path-like or dict, optional
        Build the index from the database's own file naming instead of
        ``index.csv`` (see :func:`make_index`).
    force : bool
    progress : callable ``(done, total)``, optional

    Returns
    -------
    Dataset
        The new dataset (:func:`pbrtex.datasets.load`).

    Raises
    ------
    DatabaseError
        If anything is invalid; then nothing is written.
    """
    src, out = Path(src), Path(out)
    check_destination(out, force, protect=[src])
    rows, mapping_cfg = load_rows(src, mapping)
    plan = plan_import(src, options, rows=rows)
    if mapping_cfg is not None:
        plan.config.update(mapping_cfg)
    return write_plan(plan, out, force=force, progress=progress)


def write_plan(plan: ImportPlan, out: str | os.PathLike[str], *, force: bool = False,
               progress: Callable[[int, int], None] | None = None) -> Dataset:
    """Carry out a validated :class:`ImportPlan` (see :func:`import_database`)."""
    out = Path(out)
    check_destination(out, force, protect=[plan.src])
    opts = plan.options
    total = len(plan.images)
    done = 0
    records: list[dict[str, Any]] = []
    with _staged_folder(out, force, "importing") as tmp:
        for (texture, distance), ims in plan.groups.items():
            gains: dict[int, NDArray[np.float64]] = {}
            flat_cache: dict[Path, NDArray[np.float32]] = {}
            for i, im in enumerate(ims):
                if im.flatfield is None:
                    continue
                fw = f"flat field of {im.row.at}"
                if im.flatfield not in flat_cache:
                    flat_cache[im.flatfield] = _decode_file(im.flatfield, im.flatfield_info, opts, fw)  # type: ignore[arg-type]
                sin_e = im.light[2] if im.light is not None else math.sin(math.radians(im.row.elevation_deg))
                try:
                    gains[i] = flatfield_gain(flat_cache[im.flatfield], sin_e)
                except ValueError:
                    f = flat_cache[im.flatfield]
                    raise DatabaseError(f"{fw}: {im.flatfield} has {int(np.sum(~(f > 0)))} pixel values <= 0; "
                                        "a flat field must be > 0 everywhere") from None
            common = None
            if gains and opts.flatfield_normalise == "common":
                common = np.mean([gains[i].mean(axis=(0, 1)) for i, im in enumerate(ims) if "photometric" in im.roles],
                                 axis=0)
            for i, im in enumerate(ims):
                img = _decode_file(im.source, im.info, opts, im.row.at)
                ffrec = None
                if i in gains:
                    norm = common if common is not None else gains[i].mean(axis=(0, 1))
                    img = apply_flatfield(img, gains[i], norm)
                    ffrec = {"path": _rel_or_abs(im.flatfield, plan.src), "sha256": io.sha256_file(im.flatfield),
                             "normaliser": [float(x) for x in norm]}
                rel = im.relpath
                io.write_exr(tmp / rel, {"RGB": img})
                rec: dict[str, Any] = {
                    "path": rel, "kind": "image", "texture": texture, "group": plan.textures[texture]["group"],
                    "distance": distance, "camera_distance": im.camera_distance, "footprint": im.footprint,
                    "elevation_deg": float(im.row.elevation_deg), "tilt_deg": float(im.row.tilt_deg),
                    "roles": list(im.roles), "size": list(im.info.shape),
                    "sha256": io.sha256_file(tmp / rel),
                    "source": {"path": im.row.path, "sha256": io.sha256_file(im.source), "line": im.row.line,
                               "bits": im.info.bits},
                }
                if im.light is not None:
                    rec["light"] = list(im.light)
                if ffrec is not None:
                    rec["flatfield"] = ffrec
                records.append(rec)
                done += 1
                if progress is not None:
                    progress(done, total)
        manifest = {
            "format": FORMAT, "source": "import", "config": plan.config, "seeds": {},
            "versions": io.versions(), "variant": None, "textures": plan.textures, "files": records,
        }
        io.write_json(tmp / MANIFEST, manifest)
    return load(out)


def _rel_or_abs(p: Path, root: Path) -> str:
    try:
        return p.relative_to(root).as_posix()
    except ValueError:
        return str(p)


# ============================================================ export
def export_database(dataset: Dataset | str | os.PathLike[str], dst: str | os.PathLike[str], *,
                    bits: int = 8, gamma: str | float = "srgb", fmt: str = "png",
                    keep: Callable[[Mapping[str, Any]], bool] | None = None,
                    force: bool = False) -> Path:
    """Write a real-format database (index.csv + image files) from a pbrtex dataset.

    The inverse of :func:`import_database` up to quantisation: each image is
    clipped to ``[0, 1]``, encoded with ``gamma`` and quantised to ``bits``.
    ``index.csv`` carries the roles, ``distances.csv`` the camera distances
    and footprints, ``lights.csv`` the measured lights if any.  Ground-truth
    maps are not exported.

    Parameters
    ----------
    dataset : Dataset or path-like
    dst : path-like
        Folder to create (must not exist or be empty, unless ``force``).
    bits : {8, 16}
    gamma : {"srgb", "linear"} or float
    fmt : {"png", "tiff"}
    keep : callable, optional
        ``keep(record) -> bool`` on the manifest's image records (keys
        ``texture``, ``distance``, ``tilt_deg``, ``roles``, ...): only kept
        images are exported.
    force : bool

    Returns
    -------
    Path
        ``dst``.

    Warns
    -----
    UserWarning
        If some pixel values were outside ``[0, 1]`` and had to be clipped.
    """
    ds = dataset if isinstance(dataset, Dataset) else load(dataset)
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, got {bits!r}")
    if fmt not in ("png", "tiff"):
        raise ValueError(f"fmt must be 'png' or 'tiff', got {fmt!r}")
    g = parse_gamma(gamma)
    dst = Path(dst)
    check_destination(dst, force, protect=[ds.root], marker="index.csv")
    recs = [r for r in ds.manifest["files"] if r["kind"] == "image" and (keep is None or keep(r))]
    if not recs:
        raise ValueError("export_database: no image selected")
    groups = {t: ds.manifest["textures"][t].get("group") for t in ds.textures}
    index_rows, dist_rows, light_rows = [], {}, []
    clipped = n_px = 0
    ext = ".png" if fmt == "png" else ".tif"
    with _staged_folder(dst, force, "exporting") as tmp:
        for r in recs:
            img = io.read_exr(ds.root / r["path"], ("R", "G", "B"))
            clipped += int(np.sum((img < 0) | (img > 1) | ~np.isfinite(img)))
            n_px += img.size
            codes = encode_values(img, bits, g)
            key = _key(float(r["elevation_deg"]), float(r["tilt_deg"]))
            rel = f"{r['texture']}/{r['distance']}/{key}{ext}"
            if fmt == "png":
                write_png(tmp / rel, codes)
            else:
                import tifffile

                with io.atomic_path(tmp / rel) as t:
                    tifffile.imwrite(t, codes, photometric="rgb")
            index_rows.append({"texture": r["texture"], "group": groups.get(r["texture"]) or "",
                               "distance": r["distance"], "elevation_deg": _fmt_num(r["elevation_deg"]),
                               "tilt_deg": _fmt_num(r["tilt_deg"]), "path": rel,
                               "roles": " ".join(r.get("roles", []))})
            dist_rows[(r["texture"], r["distance"])] = {
                "texture": r["texture"], "distance": r["distance"],
                "camera_distance": repr(float(r["camera_distance"])),
                "footprint": "" if r.get("footprint") is None else repr(float(r["footprint"]))}
            if r.get("light") is not None:
                lx, ly, lz = (repr(float(v)) for v in r["light"])
                light_rows.append({"texture": r["texture"], "distance": r["distance"],
                                   "elevation_deg": _fmt_num(r["elevation_deg"]), "tilt_deg": _fmt_num(r["tilt_deg"]),
                                   "x": lx, "y": ly, "z": lz})
        write_index(index_rows, tmp / "index.csv")
        cols = ["texture", "distance", "camera_distance"] + (
            ["footprint"] if any(d["footprint"] for d in dist_rows.values()) else [])
        _write_csv(tmp / "distances.csv", cols, dist_rows.values())
        if light_rows:
            _write_csv(tmp / "lights.csv", ["texture", "distance", "elevation_deg", "tilt_deg", "x", "y", "z"],
                       light_rows)
    if clipped:
        warnings.warn(f"export_database: {clipped} of {n_px} sample values ({100 * clipped / n_px:.3g}%) were "
                      "outside [0, 1] and were clipped", UserWarning, stacklevel=2)
    return dst
