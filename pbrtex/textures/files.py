"""Surfaces from data: the ``file`` height and albedo generators (docs/DESIGN.md §3).

A measured surface — a profilometer scan, or the surface :func:`pbrtex.surface.from_cps`
recovered from a capture and ``pbrtex surface`` wrote with :func:`pbrtex.io.write_surface` —
renders like any catalogue texture: a catalogue entry names the files instead of a procedural
generator, and the rig samples them on its tile at its mesh spacing::

    [S1]
    group = "rough"
    name = "scanned stucco"
    height = { generator = "file", path = "scans/stucco.npy", map_spacing = 2.0, units = "um", world_unit_m = 1e-3 }
    albedo = { generator = "file", path = "scans/stucco.png", map_spacing = 2.0, units = "um", world_unit_m = 1e-3 }

    [S2]   # a surface written by ``pbrtex surface`` (or pbrtex.io.write_surface)
    group = "isotropic"
    name = "recovered T1"
    height = { generator = "file", path = "recovered/surface.json" }
    albedo = { generator = "file", path = "recovered/surface.json" }

Keys (both generators)
    ``path``
        The map file, or a surface manifest (``.json``, :func:`pbrtex.io.write_surface`) that gives
        the file and the keys below.  A relative path is relative to the folder of the catalogue
        file that names it (:func:`pbrtex.textures.catalogue` resolves it).  Heights: ``.exr``
        (channel ``channel``, default ``Z`` or the only channel), ``.npy`` (2-D), ``.png`` (16-bit
        grey; heights ``code · z_step``).  Albedo: ``.exr`` (R, G, B or Y) and ``.npy`` ``(N, M, 3)``
        as linear reflectance, ``.png`` / ``.tif`` 8- or 16-bit decoded by
        :func:`pbrtex.colourspace.decode` with ``encoding`` (default ``"srgb"``; a float TIFF is
        linear).  Values above 1 are clipped to 1 by :func:`~pbrtex.textures.make_surface`.
    ``map_spacing``
        Distance between neighbouring samples of the file, in ``units`` (> 0).
    ``units``
        ``"world"`` (default), ``"m"``, ``"mm"`` or ``"um"``: the unit of ``map_spacing`` and of the
        heights.
    ``world_unit_m``
        Metres of one world unit, required with a physical unit.  pbrtex's *world unit* is the unit
        of every rig length (footprint, margin, camera distance, lamp distance) and of the heights;
        it has no physical size of its own — the catalogue's features are sized for a near pixel
        footprint of 0.01 — so a file in metres states the scale: with ``world_unit_m = 1e-3``
        (1 world unit = 1 mm) the default rig's near pixel covers 10 µm.  Lengths and heights are
        both multiplied by ``SURFACE_UNITS[units] / world_unit_m``, so slopes are unchanged.
    ``periodic``
        The map is one period of a periodic surface (default false: a non-periodic map).

Placement, tiling and cropping
    The map's centre lies on the view axis, the world origin, where every view of the rig is
    centred (:class:`pbrtex.render.View`): sample ``(r, c)`` at ``x = (c − (M − 1)/2)·d``,
    ``y = −(r − (N − 1)/2)·d`` (``d`` the map spacing in world units).  The rig asks for a tile
    of the farthest view plus its margins (:func:`pbrtex.renderjobs.tile_shape`) whose sample
    ``(i, j)`` is the world point ``(j·s, −i·s)`` with the indices taken in
    ``[−N_t/2, N_t/2)`` (the renderer repeats the tile, so index ``i`` stands for ``i mod N_t``).
    Where the map is larger than the tile it is cropped to it (what lies outside the tile is
    never seen).  Where the tile reaches beyond the map, a non-periodic map is **mirror-tiled**:
    reflected about its edges (half a sample beyond the outer samples), which makes it periodic
    (period ``2N·d``) and continuous, with no step at the seams.  Wrapping it instead would put
    a step at every map edge — a wall the renderer shades and that casts a false shadow, and a
    false gradient in the ground truth; cropping alone cannot fill a tile larger than the map.
    The slope changes sign across a mirror line, so a view that reaches past the map sees a
    crease there; a map should cover the farthest view (the margins may be mirrored).  A
    ``periodic`` map is repeated as it is.  The tile's own wrap, at the outer edge of the
    margins, joins the two ends of that window and may be a step; no view sees it, and with
    the rig's margin rule (margin ≥ height range / tan(elevation), ``scenes/default.toml``) no
    shadow from it reaches a view.

Resampling to the rig's spacing ``s`` (map spacing ``d``, both in world units)
    * ``s ≤ d`` (as fine or finer): cubic B-spline interpolation of the (mirror- or
      periodically extended) samples (:func:`scipy.ndimage.map_coordinates`, ``order=3``).  At
      the map's own sample positions it returns the samples (to float64 rounding).  For a
      surface ``h`` with bounded fourth derivatives whose samples the map holds, the error is
      ``|ĥ − h| ≤ (5/384)·d⁴·(max|∂⁴h/∂x⁴| + Λ·max|∂⁴h/∂y⁴|) + Λ²·ε`` (Hall & Meyer's bound per
      axis, ``Λ =`` :data:`CUBIC_SPLINE_NORM` ``= 1.549`` the max-norm of cubic cardinal spline
      interpolation carrying the first axis' error through the second, ``ε`` the error of the
      stored samples, e.g. float32 rounding).  Near a mirror line across which the slope is not
      zero the error is larger and decays by a factor ``2 − √3 ≈ 0.27`` per sample from it.
    * ``s > d`` (coarser): the mean of the map's bilinear interpolant over the sample's
      ``s × s`` cell (exact weights, :func:`area_weights`), so the tile does not alias the finer
      map.  Exact for a bilinear surface; against the cell mean of ``h`` the error is
      ``≤ (d²/8)·max(|∂²h/∂x²| + |∂²h/∂y²|)``.  (The cell mean differs from the point value at
      the sample by about ``(s²/24)·∇²h``: the coarser tile is the smoothed surface.)

Amplitude
    ``file`` heights keep their size (world units); the catalogue's ``aasr`` is optional for
    them (``keeps_scale``): given, the heights are scaled to it as for a procedural texture.
    Like every tile the heights are moved to minimum 0 (:func:`~pbrtex.textures.make_surface`)
    and rendered with mean 0 (:func:`pbrtex.renderjobs.surface_tile`).

Generator traits (read by :mod:`~pbrtex.textures.catalogue`)
    ``path_keys``: parameters that are file paths (resolved against the catalogue's folder);
    ``check_params(params, where)``: validation when the catalogue is loaded (the file is read
    and checked then, so a bad file fails before any rendering; reads are cached per file
    and modification time); ``keeps_scale``: ``aasr`` is optional.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import colourspace, io
from .albedo import ALBEDO_GENERATORS
from .heights import HEIGHT_GENERATORS, HeightField

__all__ = ["MapSource", "load_map", "resample_map", "area_weights", "height_file", "albedo_file",
           "CUBIC_SPLINE_NORM", "HEIGHT_SUFFIXES", "ALBEDO_SUFFIXES"]

#: Max-norm (Lebesgue constant) of cubic cardinal spline interpolation on a uniform grid,
#: ``3/2 + (√3 − 1)³/8``: how much an interpolated value can exceed the largest sample.
CUBIC_SPLINE_NORM = 1.5 + (math.sqrt(3.0) - 1.0) ** 3 / 8.0
#: File types of height maps and of albedo maps (besides a ``.json`` surface manifest).
HEIGHT_SUFFIXES = (".exr", ".npy", ".png")
ALBEDO_SUFFIXES = (".exr", ".npy", ".png", ".tif", ".tiff")
#: Keys a surface manifest gives (so a catalogue entry naming one must not).
#: Mirrored samples written around a non-periodic map for the spline (see resample_map).
_PAD = 32
_MANIFEST_KEYS = ("map_spacing", "units", "world_unit_m", "periodic", "channel", "z_step", "encoding")


@dataclass(frozen=True, eq=False)
class MapSource:
    """A height or albedo map read from a file, in world units.

    Attributes
    ----------
    path : Path
        The map file.
    values : ndarray of float64, shape (N, M) or (N, M, 3)
        Heights in world units, or linear reflectance (read-only).
    spacing : float
        World units between neighbouring samples.
    periodic : bool
        One period of a periodic surface (else mirror-tiled).
    """

    path: Path
    values: NDArray[np.float64]
    spacing: float
    periodic: bool


# --------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------

def _number(v: Any, where: str, *, positive: bool = True) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (positive and v <= 0):
        raise ValueError(f"{where}: expected a number > 0, got {v!r}")
    return float(v)


def _decode_height(path: Path, channel: str | None, z_step: float | None) -> NDArray[np.float64]:
    """Heights as stored (file units) from EXR, NPY or 16-bit PNG."""
    suffix = path.suffix.lower()
    if suffix == ".png" and z_step is None:
        raise ValueError("z_step: a PNG height map needs z_step (height per 16-bit code, in units)")
    if suffix != ".png" and z_step is not None:
        raise ValueError("z_step: only for PNG height maps")
    if suffix != ".exr" and channel is not None:
        raise ValueError("channel: only for EXR height maps")
    if suffix == ".exr":
        ch = io.read_exr_channels(path)
        name = channel if channel is not None else ("Z" if "Z" in ch else (next(iter(ch)) if len(ch) == 1 else None))
        if name is None or name not in ch:
            raise ValueError(f"channel: {'no channel Z and several' if name is None else repr(name) + ' missing'}; "
                             f"has {sorted(ch)} (set channel)")
        return np.asarray(ch[name], np.float64)
    if suffix == ".npy":
        return np.asarray(io.read_npy(path), np.float64)
    from ..importer.images import probe_image, read_image  # lazy: the importer package is not needed otherwise

    info = probe_image(path)
    if info.channels > 2 or info.bits != 16:
        raise ValueError(f"a PNG height map must be 16-bit grey, got {info.bits}-bit with {info.channels} channel(s)")
    codes, _ = read_image(path)
    return codes[..., 0].astype(np.float64) * float(z_step)  # type: ignore[arg-type]


def _decode_albedo(path: Path, encoding: Any) -> NDArray[np.float64]:
    """Linear reflectance ``(N, M, 3)`` from EXR / NPY (linear) or PNG / TIFF codes (decoded)."""
    suffix = path.suffix.lower()
    if suffix == ".npy":
        a = np.asarray(io.read_npy(path), np.float64)
        bits = None
    else:
        from ..importer.images import read_image  # lazy: the importer package is not needed otherwise

        codes, info = read_image(path)
        bits = info.bits
        a = codes.astype(np.float64) if bits is None else codes.astype(np.float64) / (2.0 ** bits - 1.0)
    if bits is None:
        if encoding not in (None, "linear"):
            raise ValueError(f"encoding: {path.suffix} albedo holds linear values, got encoding {encoding!r}")
        return a
    gamma = colourspace.parse_gamma("srgb" if encoding is None else encoding, "encoding")
    return np.asarray(colourspace.decode(a, gamma), np.float64)


@functools.lru_cache(maxsize=4)
def _read_cached(path: str, mtime_ns: int, size: int, role: str, channel: str | None, z_step: float | None,
                 encoding: Any) -> NDArray[np.float64]:
    p = Path(path)
    if role == "height":
        a = _decode_height(p, channel, z_step)
        if a.ndim != 2 or min(a.shape) < 2:
            raise ValueError(f"expected a 2-D height map of at least 2 × 2 samples, got shape {a.shape}")
    else:
        a = _decode_albedo(p, encoding)
        if a.ndim != 3 or a.shape[2] != 3 or min(a.shape[:2]) < 2:
            raise ValueError(f"expected an RGB albedo map (N, M, 3), got shape {a.shape}")
    bad = int(np.count_nonzero(~np.isfinite(a)))
    if bad:
        raise ValueError(f"{bad} NaN or infinite value(s)")
    if role == "albedo" and a.min() < 0:
        raise ValueError(f"negative reflectance (minimum {a.min():.4g})")
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def load_map(role: str, params: dict[str, Any], where: str = "") -> MapSource:
    """Read the map a ``file`` generator's parameters name, checked and in world units.

    Parameters
    ----------
    role : {"height", "albedo"}
    params : dict
        The generator's keys (module docstring): ``path`` and, unless it is a manifest,
        ``map_spacing``, ``units``, ``world_unit_m``, ``periodic``; heights ``channel``, ``z_step``;
        albedo ``encoding``.  ``None`` values count as absent.
    where : str
        Prefix of error messages (e.g. ``"textures.toml: [S1].height"``).

    Raises
    ------
    ValueError
        Missing or unreadable file, wrong shape, NaN or infinite values, negative reflectance,
        non-positive spacing, unknown units, a missing ``world_unit_m``, keys a manifest gives;
        the message names ``where``, the file and the key.
    """
    where = where or f"{role} file"
    given = {k: v for k, v in params.items() if v is not None}
    if "path" not in given or not isinstance(given["path"], (str, Path)) or not str(given["path"]):
        raise ValueError(f"{where}.path: expected a file name, got {params.get('path')!r}")
    path = Path(given["path"])
    if path.suffix.lower() == ".json":
        clash = sorted(k for k in _MANIFEST_KEYS if k in given)
        if clash:
            raise ValueError(f"{where}: {clash} are given by the surface manifest {path}; remove them")
        try:
            m = io.read_surface_manifest(path)
        except (io.PbrtexIOError, ValueError) as exc:
            raise ValueError(f"{where}.path: {exc}") from None
        if m[role] is None:
            raise ValueError(f"{where}.path: surface manifest {path} has no {role} map")
        file, units, wu, periodic = m[role], m["units"], m["world_unit_m"], m["periodic"]
        spacing, channel, z_step, encoding = m["spacing"], None, None, None
        shape = m["shape"]
    else:
        suffixes = HEIGHT_SUFFIXES if role == "height" else ALBEDO_SUFFIXES
        if path.suffix.lower() not in suffixes:
            raise ValueError(f"{where}.path: {path}: unsupported {role} file type {path.suffix!r}; use "
                             f"{', '.join(suffixes)} or a .json surface manifest")
        if "map_spacing" not in given:
            raise ValueError(f"{where}.map_spacing: missing (the distance between samples of {path.name}, in units)")
        spacing = _number(given["map_spacing"], f"{where}.map_spacing")
        units = given.get("units", "world")
        try:
            wu = io.world_unit(units, given.get("world_unit_m"))
        except ValueError as exc:
            raise ValueError(f"{where}.{exc}") from None
        periodic = given.get("periodic", False)
        if not isinstance(periodic, bool):
            raise ValueError(f"{where}.periodic: expected true or false, got {periodic!r}")
        channel, encoding = given.get("channel"), given.get("encoding")
        z_step = _number(given["z_step"], f"{where}.z_step") if "z_step" in given else None
        if channel is not None and not isinstance(channel, str):
            raise ValueError(f"{where}.channel: expected a channel name, got {channel!r}")
        file, shape = path, None
    try:
        st = file.stat()
    except OSError:
        raise ValueError(f"{where}.path: {file}: no such file") from None
    try:
        values = _read_cached(str(file), st.st_mtime_ns, st.st_size, role, channel, z_step, encoding)
    except (ValueError, io.PbrtexIOError) as exc:
        msg = str(exc)
        key = next((k for k in ("channel", "z_step", "encoding") if msg.startswith(k + ":")), None)
        if key is None:
            raise ValueError(f"{where}.path: {file}: {msg}") from None
        raise ValueError(f"{where}.{key}: {file}: {msg[len(key) + 1:].strip()}") from None
    if shape is not None and tuple(values.shape[:2]) != tuple(shape):
        raise ValueError(f"{where}.path: {file}: shape {values.shape[:2]} differs from the manifest's {tuple(shape)}")
    scale = 1.0 if wu is None else float(io.SURFACE_UNITS[units]) / wu  # type: ignore[arg-type]
    if role == "height" and scale != 1.0:
        values = values * scale
        values.setflags(write=False)
    return MapSource(path=file, values=values, spacing=spacing * scale, periodic=periodic)


# --------------------------------------------------------------------------
# Resampling (pure)
# --------------------------------------------------------------------------

def _tile_coordinates(n_tile: int, n_map: int, ratio: float) -> NDArray[np.float64]:
    """Map sample coordinates (0 … n_map − 1 inside the map) of the tile samples along one axis.

    Tile index ``i`` stands for ``ii = i`` or ``i − n_tile``, whichever is in ``[−n_tile/2, n_tile/2)``;
    its world offset from the axis is ``ii·s`` along the axis (rows: ``y = −ii·s``, and map rows
    run along −y too), i.e. map coordinate ``ii·s/d + (n_map − 1)/2``.
    """
    i = np.arange(n_tile)
    centred = (i + n_tile // 2) % n_tile - n_tile // 2
    return centred * ratio + (n_map - 1) / 2.0


def _fold(u: NDArray[np.float64], n: int, periodic: bool) -> NDArray[np.float64]:
    """Coordinates folded into one period: ``[0, n)`` (periodic) or ``[−½, n − ½]`` (mirror)."""
    if periodic:
        return np.mod(u, n)
    v = np.mod(u + 0.5, 2 * n)
    return np.where(v > n, 2 * n - v, v) - 0.5


def _fold_index(k: NDArray[np.int64], n: int, periodic: bool) -> NDArray[np.int64]:
    if periodic:
        return np.mod(k, n)
    k = np.mod(k, 2 * n)
    return np.where(k >= n, 2 * n - 1 - k, k)


def _hat_integral(t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``∫_{−∞}^{t} max(0, 1 − |x|) dx``."""
    t = np.clip(t, -1.0, 1.0)
    return np.where(t < 0, 0.5 * (t + 1.0) ** 2, 1.0 - 0.5 * (1.0 - t) ** 2)


def area_weights(centres: NDArray[np.float64], width: float, n: int, periodic: bool) -> Any:
    """Sparse weights ``(T, n)``: the mean of a sequence's linear interpolant over windows.

    Row ``t`` gives the mean over ``[centres[t] − width/2, centres[t] + width/2]`` (in sample
    units) of the piecewise-linear interpolant of samples ``0 … n − 1`` extended periodically or
    by half-sample mirroring; each row sums to 1.  Exact: the weight of sample ``k`` is the
    integral of its hat function over the window, divided by ``width``.
    """
    import scipy.sparse as sp

    c = np.asarray(centres, np.float64)
    lo, hi = c - width / 2.0, c + width / 2.0
    span = int(math.ceil(width)) + 3
    k = np.floor(lo).astype(np.int64)[:, None] - 1 + np.arange(span)[None, :]
    w = (_hat_integral(hi[:, None] - k) - _hat_integral(lo[:, None] - k)) / width
    rows = np.repeat(np.arange(c.size), span)
    return sp.csr_matrix((w.ravel(), (rows, _fold_index(k, n, periodic).ravel())), shape=(c.size, n))


def resample_map(values: NDArray[Any], map_spacing: float, shape: tuple[int, int], spacing: float, *,
                 periodic: bool) -> NDArray[np.float64]:
    """Sample a map on a rig tile (placement, tiling and method: module docstring).

    Parameters
    ----------
    values : ndarray, shape (n, m) or (n, m, C)
        The map, sample ``(r, c)`` at world ``((c − (m−1)/2)·d, −(r − (n−1)/2)·d)``.
    map_spacing : float
        ``d``, world units between the map's samples (> 0).
    shape : (N, M)
        Tile samples; tile sample ``(i, j)`` is the world point ``(j·s, −i·s)`` with ``i, j`` taken
        in ``[−N/2, N/2)``, ``[−M/2, M/2)``.
    spacing : float
        ``s``, world units between the tile's samples (> 0).
    periodic : bool
        Repeat the map as it is (else mirror-tile it).

    Returns
    -------
    ndarray of float64, shape (N, M) or (N, M, C)
        Cubic B-spline values for ``s ≤ d``; means over the ``s × s`` cells of the bilinear
        interpolant for ``s > d`` (errors: module docstring).
    """
    from scipy import ndimage

    v = np.asarray(values, np.float64)
    n, m = v.shape[:2]
    nt, mt = (int(x) for x in shape)
    ratio = float(spacing) / float(map_spacing)
    rows = _tile_coordinates(nt, n, ratio)
    cols = _tile_coordinates(mt, m, ratio)
    chans = v.reshape(n, m, -1)
    out = np.empty((nt, mt, chans.shape[2]))
    if ratio <= 1.0 + 1e-9:
        rr, cc = np.meshgrid(_fold(rows, n, periodic), _fold(cols, m, periodic), indexing="ij")
        if periodic:
            mode, data = "grid-wrap", chans
        else:
            # the half-sample mirror images written out _PAD samples deep (scipy's own "reflect" spline
            # boundary is truncated on short maps); the boundary beyond them reaches the map's samples
            # attenuated by (2 − √3)^_PAD < 1e-18
            mode, data = "mirror", np.pad(chans, ((_PAD, _PAD), (_PAD, _PAD), (0, 0)), mode="symmetric")
            rr, cc = rr + _PAD, cc + _PAD
        for k in range(chans.shape[2]):
            out[..., k] = ndimage.map_coordinates(data[..., k], [rr, cc], order=3, mode=mode, prefilter=True)
    else:
        wr = area_weights(rows, ratio, n, periodic)
        wc = area_weights(cols, ratio, m, periodic)
        for k in range(chans.shape[2]):
            out[..., k] = (wc @ (wr @ chans[..., k]).T).T
    return out.reshape((nt, mt) + v.shape[2:])


# --------------------------------------------------------------------------
# The generators
# --------------------------------------------------------------------------

def height_file(shape, spacing, rng, *, path: str, map_spacing: float | None = None, units: str | None = None,
                world_unit_m: float | None = None, periodic: bool | None = None, channel: str | None = None,
                z_step: float | None = None) -> HeightField:
    """Heights from a file: a measured or recovered height map (module docstring).

    Parameters
    ----------
    path : str
        EXR, NPY or 16-bit PNG height map, or a ``.json`` surface manifest
        (:func:`pbrtex.io.write_surface`); relative to the catalogue's folder.
    map_spacing : float
        Sample spacing of the file, in ``units`` (not with a manifest).
    units : {"world", "m", "mm", "um"}, default "world"
        Unit of ``map_spacing`` and of the heights.
    world_unit_m : float
        Metres of one world unit (physical ``units`` only).
    periodic : bool, default False
        The map is one period of a periodic surface; otherwise it is mirror-tiled where the tile
        reaches beyond it, and cropped where it is larger.
    channel : str, optional
        EXR channel of the heights (default ``Z``, or the only channel).
    z_step : float
        PNG: height of one 16-bit code, in ``units``.

    The map is resampled to the tile's ``spacing`` by cubic B-splines (finer or equal) or by the
    area mean of its bilinear interpolant (coarser); ``rng`` is not used.
    """
    params = dict(path=path, map_spacing=map_spacing, units=units, world_unit_m=world_unit_m, periodic=periodic,
                  channel=channel, z_step=z_step)
    src = load_map("height", params, "height (generator 'file')")
    h = resample_map(src.values, src.spacing, shape, spacing, periodic=src.periodic)
    return HeightField(h, extra={"file": str(src.path)})


def albedo_file(shape, spacing, rng, hf: HeightField, *, path: str, map_spacing: float | None = None,
                units: str | None = None, world_unit_m: float | None = None, periodic: bool | None = None,
                encoding: Any = None) -> NDArray[np.float64]:
    """Albedo from a file: linear EXR / NPY, or an 8/16-bit sRGB PNG or TIFF (module docstring).

    Parameters
    ----------
    path : str
        The albedo map or a ``.json`` surface manifest; relative to the catalogue's folder.
    map_spacing, units, world_unit_m, periodic
        As for :func:`height_file` (the albedo map is placed and resampled the same way).
    encoding : {"srgb", "linear"} or float, optional
        Transfer function of integer codes (:func:`pbrtex.colourspace.decode`; default
        ``"srgb"``); EXR, NPY and float TIFF are linear.

    Returns
    -------
    ndarray of float64, shape (N, M, 3)
        Linear reflectance (spline overshoot and values above 1 are clipped to ``[0, 1]`` by
        :func:`~pbrtex.textures.make_surface`).
    """
    params = dict(path=path, map_spacing=map_spacing, units=units, world_unit_m=world_unit_m, periodic=periodic,
                  encoding=encoding)
    src = load_map("albedo", params, "albedo (generator 'file')")
    return resample_map(src.values, src.spacing, shape, spacing, periodic=src.periodic)


def _checker(role: str):
    def check_params(params: dict[str, Any], where: str) -> None:
        """Read and check the file when the catalogue is loaded."""
        load_map(role, params, where)

    return check_params


for _gen, _role in ((height_file, "height"), (albedo_file, "albedo")):
    _gen.path_keys = ("path",)              # type: ignore[attr-defined]
    _gen.check_params = _checker(_role)     # type: ignore[attr-defined]
height_file.keeps_scale = True              # type: ignore[attr-defined]

HEIGHT_GENERATORS["file"] = height_file
ALBEDO_GENERATORS["file"] = albedo_file
