"""Procedural surface catalogue T1–T25: periodic, seeded height and albedo maps.

The catalogue itself is data (``scenes/textures.toml``); this module holds the
generators it names and the function that turns a catalogue entry into a
sampled :class:`Surface`.

Conventions (DESIGN §1, :mod:`pbrtex.conventions`): a height map
``h[row, col]`` sampled every ``spacing`` world units has ``x = +col`` and
``y = −row``.  Heights are in world units.  Every map is **periodic** in both
axes with the tile period ``(N·spacing, M·spacing)``: frequencies are snapped to
tile harmonics and placed objects wrap around the tile edges, so a tile can be
repeated seamlessly.

Each catalogue entry names

* a **height generator** (:data:`HEIGHT_GENERATORS`) with feature sizes in world
  units, and a target ``aasr``: after generation the height is scaled so that
  ``conventions.aasr(*conventions.gradient_from_height(h, spacing))`` equals
  the target exactly (the AASR is linear in the amplitude).  Feature sizes and
  AASR therefore depend only on the spec and the sample spacing, not on the
  tile size or the seed;
* an **albedo generator** (:data:`ALBEDO_GENERATORS`) giving linear-RGB
  reflectance in ``[0, 1]``.  Colours are ``[r, g, b]`` lists or the name of an
  X-Rite ColorChecker patch (``"orange"``, ``"neutral 8 (.23 D)"``, …), converted
  from colour-science's xyY data to linear sRGB (Bradford adaptation to D65).

:func:`cast_shadow_mask` marches rays over a periodic height field toward a
distant light and reports which samples are in shadow.
"""

from __future__ import annotations

import copy
import inspect
import tomllib
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conventions import aasr as _aasr
from .conventions import gradient_from_height, light_angles

__all__ = [
    "GROUPS",
    "TextureSpec",
    "Surface",
    "HeightField",
    "HEIGHT_GENERATORS",
    "ALBEDO_GENERATORS",
    "catalogue",
    "make_surface",
    "cast_shadow_mask",
    "shadowed_fraction",
    "resolve_colour",
    "default_catalogue_path",
]

#: Texture groups of the thesis, in catalogue order.
GROUPS: tuple[str, ...] = ("isotropic", "directional", "rough")


# --------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class TextureSpec:
    """One catalogue entry (validated).

    Attributes
    ----------
    id : str
        Texture id, e.g. ``"T15"``.
    group : str
        ``"isotropic"``, ``"directional"`` or ``"rough"``.
    name : str
        Human-readable name.
    height : dict
        ``{"generator": <HEIGHT_GENERATORS key>, "aasr": <target>, **params}``;
        lengths in world units.
    albedo : dict
        ``{"generator": <ALBEDO_GENERATORS key>, **params}``.
    """

    id: str
    group: str
    name: str
    height: dict
    albedo: dict


@dataclass(frozen=True, eq=False)
class Surface:
    """A sampled periodic surface tile.

    Attributes
    ----------
    texture : str
        Texture id.
    group : str
        Texture group.
    height : ndarray of float32, shape ``(N, M)``
        Heights in world units (minimum 0), ``x = +col``, ``y = −row``.
    albedo : ndarray of float32, shape ``(N, M, 3)``
        Linear-RGB Lambertian reflectance in ``[0, 1]``.
    spacing : float
        World units between neighbouring samples.
    """

    texture: str
    group: str
    height: NDArray[np.float32]
    albedo: NDArray[np.float32]
    spacing: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(N, M)`` samples."""
        return tuple(self.height.shape)  # type: ignore[return-value]

    @property
    def period(self) -> tuple[float, float]:
        """Tile period ``(N·spacing, M·spacing)`` in world units (rows, cols)."""
        n, m = self.height.shape
        return (n * self.spacing, m * self.spacing)

    def gradient(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(p, q)`` by periodic central differences (see conventions)."""
        return gradient_from_height(self.height, self.spacing)

    def aasr(self) -> float:
        """AASR of the sampled true gradient."""
        return _aasr(*self.gradient())


@dataclass(frozen=True, eq=False)
class HeightField:
    """What a height generator returns (before amplitude normalisation).

    Attributes
    ----------
    height : ndarray of float64, shape ``(N, M)``
        Un-normalised heights (any positive scale).
    ids : ndarray of int32, shape ``(N, M)``, or None
        For object generators (packings, rods): index of the object seen at
        each sample, −1 for the floor.  Used by the ``"objects"`` albedo.
    """

    height: NDArray[np.float64]
    ids: NDArray[np.int32] | None = None
    extra: dict = field(default_factory=dict)


# --------------------------------------------------------------------------
# Helpers: grids, noise
# --------------------------------------------------------------------------

def _freqs(shape: tuple[int, int], spacing: float) -> tuple[NDArray, NDArray]:
    """Spatial frequencies (cycles per world unit) of an rfft2 grid.

    Returns fx (along +x = col) of shape (1, M//2+1) and fy (along rows) of
    shape (N, 1).  Only magnitudes matter for isotropic filters.
    """
    n, m = shape
    fy = np.fft.fftfreq(n, d=spacing)[:, None]
    fx = np.fft.rfftfreq(m, d=spacing)[None, :]
    return fx, fy


def _bandlimited_noise(shape: tuple[int, int], spacing: float, rng: np.random.Generator,
                       wavelength_min: float, wavelength_max: float, beta: float = 2.0,
                       anisotropy: float = 1.0, angle: float = 0.0) -> NDArray[np.float64]:
    """Periodic Gaussian noise with a band-limited power-law spectrum.

    Power ``∝ f^(−β)`` between ``1/wavelength_max`` and ``1/wavelength_min``
    (cycles per world unit) with smooth Gaussian roll-offs; zero mean, unit
    standard deviation.  ``anisotropy > 1`` stretches features along
    ``angle`` (radians, ccw from +x) by that factor.
    """
    n, m = shape
    white = rng.standard_normal(shape)
    spec = np.fft.rfft2(white)
    fx, fy_rows = _freqs(shape, spacing)
    fy = -fy_rows  # rows run along −y
    if anisotropy != 1.0:
        c, s = np.cos(angle), np.sin(angle)
        fu = fx * c + fy * s          # along the stretch direction
        fv = -fx * s + fy * c
        f = np.sqrt((fu * anisotropy) ** 2 + fv ** 2)
    else:
        f = np.sqrt(fx ** 2 + fy ** 2)
    fmin = 1.0 / wavelength_max
    fmax = 1.0 / wavelength_min
    with np.errstate(divide="ignore"):
        amp = np.where(f > 0, f, np.inf) ** (-beta / 2.0)
    amp = amp * (1.0 - np.exp(-((f / fmin) ** 4))) * np.exp(-((f / fmax) ** 4))
    amp[0, 0] = 0.0
    out = np.fft.irfft2(spec * amp, s=shape)
    sd = out.std()
    if not np.isfinite(sd) or sd == 0:
        raise ValueError(
            f"noise band [{wavelength_min}, {wavelength_max}] world units has no frequencies on a "
            f"{shape} tile of spacing {spacing}")
    return (out - out.mean()) / sd


def _gaussian_blur_periodic(img: NDArray, spacing: float, sigma: float) -> NDArray:
    """Periodic Gaussian blur of a 2-D array (sigma in world units)."""
    fx, fy = _freqs(img.shape, spacing)
    g = np.exp(-2.0 * (np.pi * sigma) ** 2 * (fx ** 2 + fy ** 2))
    return np.fft.irfft2(np.fft.rfft2(img) * g, s=img.shape)


def _world_xy(shape: tuple[int, int], spacing: float) -> tuple[NDArray, NDArray]:
    """World x (cols) and y (−rows) of sample positions, broadcastable."""
    n, m = shape
    x = (np.arange(m) * spacing)[None, :]
    y = (-np.arange(n) * spacing)[:, None]
    return x, y


# --------------------------------------------------------------------------
# Height generators
# --------------------------------------------------------------------------
# Signature: gen(shape, spacing, rng, **params) -> HeightField.  All lengths in
# world units, angles in degrees (they come from the catalogue file).

def height_fbm(shape, spacing, rng, *, wavelength_min: float, wavelength_max: float,
               beta: float = 2.0, fold: str = "none", anisotropy: float = 1.0,
               angle_deg: float = 0.0) -> HeightField:
    """Fractional-Brownian-like band-limited Gaussian noise.

    Parameters
    ----------
    wavelength_min, wavelength_max : float
        Band of feature wavelengths, world units.
    beta : float
        Spectral exponent (power ∝ f^−β); 2–3 gives natural rough surfaces,
        0 a narrow-band "orange peel" when the band is narrow.
    fold : {"none", "ridged", "billow"}
        ``ridged``: ``−|n|`` (sharp creases pointing down, like crumpled
        paper); ``billow``: ``|n|`` (rounded lumps, sharp valleys).
    anisotropy, angle_deg : float
        Optional elongation of features along ``angle_deg``.
    """
    if not 0 < wavelength_min < wavelength_max:
        raise ValueError(f"fbm: need 0 < wavelength_min < wavelength_max, got {wavelength_min}, {wavelength_max}")
    n = _bandlimited_noise(shape, spacing, rng, wavelength_min, wavelength_max, beta,
                           anisotropy, np.radians(angle_deg))
    if fold == "none":
        h = n
    elif fold == "ridged":
        h = -np.abs(n)
    elif fold == "billow":
        h = np.abs(n)
    else:
        raise ValueError(f"fbm: fold must be 'none', 'ridged' or 'billow', got {fold!r}")
    return HeightField(h)


_RIDGE_PROFILES: dict[str, Callable[[NDArray], NDArray]] = {
    "sine": lambda t: 0.5 * (1.0 - np.cos(2 * np.pi * t)),
    "round": lambda t: np.sqrt(np.clip(1.0 - (2.0 * t - 1.0) ** 2, 0.0, None)),
    "triangle": lambda t: 1.0 - np.abs(2.0 * t - 1.0),
    "sawtooth": lambda t: t,
}


def height_ridges(shape, spacing, rng, *, wavelength: float, angle_deg: float = 90.0,
                  profile: str = "round", warp: float = 0.0, warp_wavelength: float = 0.5,
                  noise: float = 0.0, noise_wavelength: float = 0.05) -> HeightField:
    """Parallel ridges (corduroy, ribs, twill).

    Parameters
    ----------
    wavelength : float
        Ridge period, world units.  The wave vector is snapped to the nearest
        tile harmonic, so on small tiles period and angle shift slightly.
    angle_deg : float
        Direction in which the ridges *run*, ccw from +x (90 = vertical cords).
    profile : {"sine", "round", "triangle", "sawtooth"}
        Cross-section; ``round`` is a row of half-cylinders (cords).
    warp, warp_wavelength : float
        Lateral wobble amplitude and wavelength of the ridge lines, world units.
    noise, noise_wavelength : float
        Additive fine noise, as a fraction of the ridge height, and its
        shortest wavelength.
    """
    if profile not in _RIDGE_PROFILES:
        raise ValueError(f"ridges: unknown profile {profile!r}; valid: {sorted(_RIDGE_PROFILES)}")
    if wavelength <= 0:
        raise ValueError(f"ridges: wavelength must be > 0, got {wavelength}")
    n, m = shape
    px, py = m * spacing, n * spacing
    a = np.radians(angle_deg + 90.0)  # wave-vector direction
    kx = int(round(np.cos(a) * px / wavelength))
    ky = int(round(np.sin(a) * py / wavelength))
    if kx == 0 and ky == 0:
        raise ValueError(f"ridges: wavelength {wavelength} does not fit the tile {py}x{px}")
    x, y = _world_xy(shape, spacing)
    u = kx * x / px + ky * y / py          # cycles; integer steps over the tile
    if warp > 0:
        w = _bandlimited_noise(shape, spacing, rng, warp_wavelength / 2.0, warp_wavelength * 2.0, 0.0)
        u = u + warp * w / wavelength
    t = np.mod(u, 1.0)
    h = _RIDGE_PROFILES[profile](t)
    if noise > 0:
        h = h + noise * _bandlimited_noise(shape, spacing, rng, noise_wavelength, 4 * noise_wavelength, 2.0)
    return HeightField(np.asarray(h, np.float64))


def _profile_values(profile: str, r2: NDArray, exponent: float) -> NDArray:
    """Bump profile on normalised radius² ``r2`` (< 1 inside)."""
    if profile == "ellipsoid":
        if exponent == 2.0:
            return np.sqrt(np.clip(1.0 - r2, 0.0, None))
        r = np.sqrt(r2)
        return np.clip(1.0 - r ** exponent, 0.0, None) ** (1.0 / exponent)
    if profile == "cosine":
        return 0.5 * (1.0 + np.cos(np.pi * np.sqrt(r2)))
    raise ValueError(f"unknown bump profile {profile!r}; valid: ['cosine', 'ellipsoid']")


class _Splatter:
    """Max-combine many small periodic stamps into a height field with ids."""

    def __init__(self, shape: tuple[int, int], floor: float = 0.0):
        self.shape = shape
        self.height = np.full(shape[0] * shape[1], floor, dtype=np.float64)
        self._chunks: list[tuple[NDArray, NDArray, NDArray]] = []

    def add(self, rows: NDArray, cols: NDArray, values: NDArray, ids: NDArray) -> None:
        """Stamp ``values`` at integer (possibly out-of-tile) positions."""
        n, m = self.shape
        flat = np.broadcast_to(np.mod(rows, n) * m + np.mod(cols, m), values.shape).ravel()
        ids = np.broadcast_to(ids, values.shape).ravel()
        values = values.ravel()
        keep = np.isfinite(values)
        flat, values, ids = flat[keep], values[keep], ids[keep]
        np.maximum.at(self.height, flat, values)
        self._chunks.append((flat, values, ids.astype(np.int32)))

    def finish(self) -> HeightField:
        n, m = self.shape
        ids = np.full(n * m, -1, dtype=np.int32)
        for flat, values, oid in self._chunks:
            win = values >= self.height[flat]
            ids[flat[win]] = oid[win]
        return HeightField(self.height.reshape(n, m), ids.reshape(n, m))


def _count(coverage: float, tile_area: float, object_area: float, rng: np.random.Generator) -> int:
    """Number of objects for a mean coverage (Poisson, at least 1)."""
    mean = coverage * tile_area / object_area
    return max(1, int(rng.poisson(mean)))


def _orientations(rng: np.random.Generator, k: int, orientation_deg: float | None,
                  spread_deg: float) -> NDArray:
    if orientation_deg is None:
        return rng.uniform(0.0, np.pi, k)
    return np.radians(orientation_deg) + np.radians(spread_deg) * rng.standard_normal(k)


def height_packing(shape, spacing, rng, *, semi_axes: list, coverage: float = 2.0,
                   size_jitter: float = 0.15, profile: str = "ellipsoid", exponent: float = 2.0,
                   thickness: float = 1.0, layer_depth: float = 1.0, sign: float = 1.0,
                   orientation_deg: float | None = None, spread_deg: float = 0.0) -> HeightField:
    """Random periodic packing of elliptic bumps, max-combined (beans, lentils, pebbles).

    Parameters
    ----------
    semi_axes : [a, b]
        In-plane semi-axes of an object, world units (a ≥ b).
    coverage : float
        Mean number of objects covering a point (Σ object area / tile area);
        the bare floor shows on about ``exp(−coverage)`` of the tile.
    size_jitter : float
        Relative standard deviation of object size (log-normal).
    profile : {"ellipsoid", "cosine"}
        ``ellipsoid``: super-ellipsoid ``(1 − r^n)^(1/n)`` with ``exponent`` n
        (2 = ellipsoid; larger = flatter top and steeper sides; vertical rim,
        casts shadows); ``cosine``: smooth raised-cosine lump (bounded slope).
    thickness : float
        Object height as a multiple of its minor semi-axis b (before the
        catalogue's AASR normalisation fixes the overall scale).
    layer_depth : float
        Objects rest at random heights ``U(0, layer_depth)·b`` (piles).
    sign : {+1, −1}
        −1 turns bumps into dimples (hammered metal).
    orientation_deg, spread_deg : float, optional
        Mean major-axis direction (ccw from +x) and its spread; random if
        ``orientation_deg`` is omitted.
    """
    a0, b0 = (float(v) for v in semi_axes)
    if not 0 < b0 <= a0:
        raise ValueError(f"packing: semi_axes must satisfy 0 < b <= a, got {semi_axes}")
    _profile_values(profile, np.zeros(1), exponent)  # validates the profile name
    n, m = shape
    py, px = n * spacing, m * spacing
    k = _count(coverage, px * py, np.pi * a0 * b0, rng)
    scale = np.exp(size_jitter * rng.standard_normal(k) - 0.5 * size_jitter ** 2)
    a = a0 * scale
    b = b0 * scale
    cx = rng.uniform(0.0, m, k)        # continuous col
    cy = rng.uniform(0.0, n, k)        # continuous row
    phi = _orientations(rng, k, orientation_deg, spread_deg)
    z0 = rng.uniform(0.0, layer_depth, k) * b
    c = thickness * b
    sp = _Splatter(shape, floor=0.0)
    order = np.argsort(-a, kind="stable")      # big first: windows sized per chunk
    a, b, c, cx, cy, phi, z0 = (v[order] for v in (a, b, c, cx, cy, phi, z0))
    s = 0
    while s < k:
        half = int(np.ceil(a[s] / spacing)) + 1
        off = np.arange(-half, half + 1)
        e = min(k, s + max(1, 2_000_000 // (off.size ** 2)))
        r0 = np.floor(cy[s:e]).astype(np.int64)[:, None, None]
        c0 = np.floor(cx[s:e]).astype(np.int64)[:, None, None]
        rows = r0 + off[None, :, None]
        cols = c0 + off[None, None, :]
        dx = ((cols + 0.5) - cx[s:e, None, None]) * spacing   # sample centres at +0.5
        dy = -((rows + 0.5) - cy[s:e, None, None]) * spacing
        cp, sn = np.cos(phi[s:e])[:, None, None], np.sin(phi[s:e])[:, None, None]
        u = (dx * cp + dy * sn) / a[s:e, None, None]
        v = (-dx * sn + dy * cp) / b[s:e, None, None]
        r2 = u * u + v * v
        val = z0[s:e, None, None] + c[s:e, None, None] * _profile_values(profile, np.minimum(r2, 1.0), exponent)
        val = np.where(r2 < 1.0, val, -np.inf)
        sp.add(rows, cols, val, np.arange(s, e, dtype=np.int32)[:, None, None])
        s = e
    hf = sp.finish()
    if sign < 0:
        return HeightField(-hf.height, hf.ids)
    return hf


def height_rods(shape, spacing, rng, *, radius: float, length: float, coverage: float = 1.5,
                curvature: float = 0.0, size_jitter: float = 0.1, layer_depth: float = 1.0,
                orientation_deg: float | None = None, spread_deg: float = 0.0) -> HeightField:
    """Random periodic pile of round rods (spaghetti, rice sticks, macaroni).

    Each rod is a chain of short capsule segments with a round (half-cylinder)
    cross-section, resting at a random height ``U(0, layer_depth)·radius``.

    Parameters
    ----------
    radius, length : float
        Rod radius and length, world units.
    coverage : float
        Mean number of rods over a point (Σ 2·radius·length / tile area).
    curvature : float
        Random-walk bending of the rod direction, radians per √(world unit);
        0 gives straight rods.
    size_jitter : float
        Relative spread of the length.
    orientation_deg, spread_deg : float, optional
        Mean direction and spread; random if omitted.
    """
    if radius <= 0 or length <= 0:
        raise ValueError(f"rods: radius and length must be > 0, got {radius}, {length}")
    n, m = shape
    py, px = n * spacing, m * spacing
    k = _count(coverage, px * py, 2.0 * radius * length, rng)
    ds = 1.5 * radius
    nseg = max(1, int(np.ceil(length / ds)))
    lengths = length * np.clip(1.0 + size_jitter * rng.standard_normal(k), 0.3, None)
    seg_len = lengths / nseg                               # (k,)
    phi0 = _orientations(rng, k, orientation_deg, spread_deg)
    dphi = curvature * np.sqrt(seg_len)[:, None] * rng.standard_normal((k, nseg))
    phi = phi0[:, None] + np.cumsum(dphi, axis=1) - dphi[:, :1]
    # segment start points, world x/y relative to the rod start
    stepx = np.cos(phi) * seg_len[:, None]
    stepy = np.sin(phi) * seg_len[:, None]
    sx = np.concatenate([np.zeros((k, 1)), np.cumsum(stepx, axis=1)], axis=1)
    sy = np.concatenate([np.zeros((k, 1)), np.cumsum(stepy, axis=1)], axis=1)
    # centre the rod on a random point; positions in world units, x = col·s, y = −row·s
    ox = rng.uniform(0.0, px, k)[:, None] - sx[:, -1:] / 2
    oy = -rng.uniform(0.0, py, k)[:, None] - sy[:, -1:] / 2
    x0 = (ox + sx[:, :-1]).ravel()
    y0 = (oy + sy[:, :-1]).ravel()
    x1 = (ox + sx[:, 1:]).ravel()
    y1 = (oy + sy[:, 1:]).ravel()
    rid = np.repeat(np.arange(k, dtype=np.int32), nseg)
    z0 = np.repeat(rng.uniform(0.0, layer_depth, k) * radius, nseg)
    mx, my = (x0 + x1) / 2, (y0 + y1) / 2
    half = int(np.ceil((seg_len.max() / 2 + radius) / spacing)) + 1
    off = np.arange(-half, half + 1)
    sp = _Splatter(shape, floor=0.0)
    total = x0.size
    chunk = max(1, 4_000_000 // (off.size ** 2))
    for s in range(0, total, chunk):
        e = min(total, s + chunk)
        c0 = np.floor(mx[s:e] / spacing).astype(np.int64)[:, None, None]
        r0 = np.floor(-my[s:e] / spacing).astype(np.int64)[:, None, None]
        rows = r0 + off[None, :, None]
        cols = c0 + off[None, None, :]
        px_ = (cols + 0.5) * spacing
        py_ = -(rows + 0.5) * spacing
        ax, ay = x0[s:e, None, None], y0[s:e, None, None]
        bx, by = x1[s:e, None, None] - ax, y1[s:e, None, None] - ay
        t = np.clip(((px_ - ax) * bx + (py_ - ay) * by) / (bx * bx + by * by), 0.0, 1.0)
        d2 = (px_ - ax - t * bx) ** 2 + (py_ - ay - t * by) ** 2
        r2 = d2 / radius ** 2
        val = z0[s:e, None, None] + radius * np.sqrt(np.clip(1.0 - r2, 0.0, None))
        val = np.where(r2 < 1.0, val, -np.inf)
        sp.add(rows, cols, val, rid[s:e, None, None])
    return sp.finish()


#: Height generators by catalogue name.
HEIGHT_GENERATORS: dict[str, Callable[..., HeightField]] = {
    "fbm": height_fbm,
    "ridges": height_ridges,
    "packing": height_packing,
    "rods": height_rods,
}

#: Height generators that report object ids (usable with the "objects" albedo).
_OBJECT_GENERATORS = frozenset({"packing", "rods"})


# --------------------------------------------------------------------------
# Colours and albedo generators
# --------------------------------------------------------------------------

@lru_cache(maxsize=1)
def _colorchecker_linear_srgb() -> dict[str, tuple[float, float, float]]:
    """ColorChecker 24 patches (after Nov. 2014) as linear sRGB, clipped to [0, 1]."""
    import colour  # lazy: importing colour-science takes about a second

    cc = colour.CCS_COLOURCHECKERS["ColorChecker24 - After November 2014"]
    names = list(cc.data.keys())
    xyy = np.array([cc.data[k] for k in names])
    rgb = colour.XYZ_to_RGB(colour.xyY_to_XYZ(xyy), "sRGB", illuminant=cc.illuminant,
                            chromatic_adaptation_transform="Bradford", apply_cctf_encoding=False)
    rgb = np.clip(rgb, 0.0, 1.0)
    return {k: tuple(float(v) for v in rgb[i]) for i, k in enumerate(names)}


def resolve_colour(value: Any, where: str = "colour") -> NDArray[np.float64]:
    """A catalogue colour as a linear-RGB array of shape ``(3,)`` in ``[0, 1]``.

    Parameters
    ----------
    value : list of 3 floats, or str
        ``[r, g, b]`` linear reflectances in ``[0, 1]``, or a ColorChecker patch
        name (case-insensitive, e.g. ``"orange yellow"``), optionally scaled as
        ``"orange yellow*0.8"``.
    where : str
        Name used in error messages.
    """
    if isinstance(value, str):
        name, _, factor = value.partition("*")
        table = _colorchecker_linear_srgb()
        lut = {k.lower(): v for k, v in table.items()}
        key = name.strip().lower()
        if key not in lut:
            raise ValueError(f"{where}: unknown ColorChecker patch {name.strip()!r}; valid: {sorted(table)}")
        try:
            f = float(factor) if factor else 1.0
        except ValueError:
            raise ValueError(f"{where}: bad scale factor {factor!r} in {value!r}") from None
        rgb = np.asarray(lut[key]) * f
    else:
        try:
            rgb = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: expected [r, g, b] or a ColorChecker name, got {value!r}") from None
        if rgb.shape != (3,):
            raise ValueError(f"{where}: expected 3 components, got {value!r}")
    if not np.all(np.isfinite(rgb)) or rgb.min() < 0 or rgb.max() > 1:
        raise ValueError(f"{where}: linear RGB components must be in [0, 1], got {value!r}")
    return rgb


def _colours(values: Any, where: str) -> NDArray[np.float64]:
    if not isinstance(values, (list, tuple)) or not values:
        raise ValueError(f"{where}: expected a non-empty list of colours, got {values!r}")
    return np.stack([resolve_colour(v, f"{where}[{i}]") for i, v in enumerate(values)])


def _variation(shape, spacing, rng, noise: float, wavelength: float) -> NDArray | float:
    """Multiplicative smooth brightness variation ``1 + noise·n`` (or 1)."""
    if noise <= 0:
        return 1.0
    n = np.clip(_bandlimited_noise(shape, spacing, rng, wavelength, 8 * wavelength, 1.0), -2.0, 2.0)
    return 1.0 + noise * n[..., None]


def albedo_plain(shape, spacing, rng, hf: HeightField, *, colour: Any, noise: float = 0.0,
                 noise_wavelength: float = 0.05) -> NDArray:
    """Uniform colour, with optional smooth relative brightness noise."""
    rgb = resolve_colour(colour, "albedo.colour")
    return np.broadcast_to(rgb, shape + (3,)) * _variation(shape, spacing, rng, noise, noise_wavelength)


def albedo_speckled(shape, spacing, rng, hf: HeightField, *, colour: Any, speckles: list,
                    fractions: list, size: float = 0.02, noise: float = 0.0,
                    noise_wavelength: float = 0.05) -> NDArray:
    """Base colour with random speckles (granite, sand).

    Parameters
    ----------
    colour : colour
        Base colour.
    speckles : list of colours
        Speckle colours.
    fractions : list of float
        Area fraction of each speckle colour (sum < 1).
    size : float
        Typical speckle radius, world units.
    """
    base = resolve_colour(colour, "albedo.colour")
    spk = _colours(speckles, "albedo.speckles")
    fr = np.asarray(fractions, dtype=np.float64)
    if fr.shape != (len(spk),) or fr.min() <= 0 or fr.sum() >= 1:
        raise ValueError(f"albedo.fractions: need one positive fraction per speckle colour, sum < 1, got {fractions}")
    out = np.broadcast_to(base, shape + (3,)).copy()
    free = np.ones(shape, bool)
    for col, f in zip(spk, fr):
        n = _gaussian_blur_periodic(rng.standard_normal(shape), spacing, size)
        thr = np.quantile(n, 1.0 - f)
        msk = (n > thr) & free
        out[msk] = col
        free &= ~msk
    return out * _variation(shape, spacing, rng, noise, noise_wavelength)


def albedo_patterned(shape, spacing, rng, hf: HeightField, *, colours: list, pattern: str = "blotches",
                     size: float = 0.2, angle_deg: float = 0.0, softness: float = 0.2,
                     noise: float = 0.0, noise_wavelength: float = 0.05) -> NDArray:
    """Two-colour pattern: ``"blotches"`` (smooth noise), ``"stripes"`` or ``"checker"``.

    Parameters
    ----------
    colours : [colour, colour]
    pattern : {"blotches", "stripes", "checker"}
    size : float
        Blotch wavelength / stripe period / checker square side, world units
        (stripes and checkers snapped to the tile).
    angle_deg : float
        Stripe direction (ccw from +x).
    softness : float
        Width of the transition as a fraction of ``size`` (0 = hard edges).
    """
    cols = _colours(colours, "albedo.colours")
    if len(cols) != 2:
        raise ValueError(f"albedo.colours: patterned needs exactly 2 colours, got {len(cols)}")
    n, m = shape
    x, y = _world_xy(shape, spacing)
    if pattern == "blotches":
        s = _bandlimited_noise(shape, spacing, rng, size / 2, 2 * size, 2.0)
        w = 0.5 + 0.5 * np.tanh(s / max(softness, 1e-6) / 2)
    elif pattern in ("stripes", "checker"):
        px, py = m * spacing, n * spacing
        if pattern == "stripes":
            a = np.radians(angle_deg + 90.0)
            kx = int(round(np.cos(a) * px / size))
            ky = int(round(np.sin(a) * py / size))
            if kx == 0 and ky == 0:
                raise ValueError(f"albedo: stripe period {size} does not fit the tile")
            ph = np.sin(2 * np.pi * (kx * x / px + ky * y / py))
        else:
            kx = max(1, int(round(px / (2 * size))))
            ky = max(1, int(round(py / (2 * size))))
            ph = np.sin(2 * np.pi * kx * x / px) * np.sin(2 * np.pi * ky * y / py)
        w = 0.5 + 0.5 * np.tanh(ph / max(softness, 1e-6))
    else:
        raise ValueError(f"albedo: unknown pattern {pattern!r}; valid: ['blotches', 'checker', 'stripes']")
    w = np.broadcast_to(w, shape)[..., None]
    out = cols[0] * (1 - w) + cols[1] * w
    return out * _variation(shape, spacing, rng, noise, noise_wavelength)


def albedo_objects(shape, spacing, rng, hf: HeightField, *, palette: list, floor: Any,
                   jitter: float = 0.08, noise: float = 0.0, noise_wavelength: float = 0.02,
                   speckles: Any = None, speckle_fraction: float = 0.0, speckle_size: float = 0.01) -> NDArray:
    """One colour per object (bean, rod) from a palette, brightness-jittered.

    Parameters
    ----------
    palette : list of colours
        Each object picks one at random.
    floor : colour
        Colour where no object is seen.
    jitter : float
        Relative per-object brightness standard deviation.
    speckles, speckle_fraction, speckle_size : optional
        Speckle colour, area fraction and radius (world units) over everything.
    """
    if hf.ids is None:
        raise ValueError("albedo generator 'objects' needs a height generator with objects (packing, rods)")
    pal = _colours(palette, "albedo.palette")
    fl = resolve_colour(floor, "albedo.floor")
    k = int(hf.ids.max()) + 1
    pick = rng.integers(0, len(pal), max(k, 1))
    # bounded (uniform) jitter with standard deviation ``jitter``
    bright = np.clip(1.0 + jitter * np.sqrt(3.0) * rng.uniform(-1.0, 1.0, max(k, 1)), 0.3, None)
    table = np.concatenate([pal[pick] * bright[:, None], fl[None, :]], axis=0)  # id −1 -> last row
    out = table[hf.ids]
    if speckles is not None and speckle_fraction > 0:
        sc = resolve_colour(speckles, "albedo.speckles")
        nz = _gaussian_blur_periodic(rng.standard_normal(shape), spacing, speckle_size)
        out[nz > np.quantile(nz, 1.0 - speckle_fraction)] = sc
    return out * _variation(shape, spacing, rng, noise, noise_wavelength)


#: Albedo generators by catalogue name.
ALBEDO_GENERATORS: dict[str, Callable[..., NDArray]] = {
    "plain": albedo_plain,
    "speckled": albedo_speckled,
    "patterned": albedo_patterned,
    "objects": albedo_objects,
}


# --------------------------------------------------------------------------
# Catalogue
# --------------------------------------------------------------------------

def default_catalogue_path() -> Path:
    """``scenes/textures.toml`` next to the package."""
    return Path(__file__).resolve().parents[1] / "scenes" / "textures.toml"


def _check_params(gen: Callable, params: Mapping[str, Any], where: str, skip: int) -> None:
    """Reject unknown / missing keyword parameters of a generator."""
    sig = inspect.signature(gen)
    kw = {k: p for k, p in list(sig.parameters.items())[skip:]}
    unknown = sorted(set(params) - set(kw))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(kw)}")
    missing = sorted(k for k, p in kw.items() if p.default is inspect.Parameter.empty and k not in params)
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")


def _validate_entry(tid: str, entry: Any, src: str) -> TextureSpec:
    where = f"{src}: [{tid}]"
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected a table, got {type(entry).__name__}")
    allowed = {"group", "name", "height", "albedo"}
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(allowed)}")
    for k in sorted(allowed):
        if k not in entry:
            raise ValueError(f"{where}: missing key {k!r}")
    group = entry["group"]
    if group not in GROUPS:
        raise ValueError(f"{where}.group: {group!r} is not one of {list(GROUPS)}")
    name = entry["name"]
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}.name: expected a non-empty string, got {name!r}")
    height = dict(entry["height"]) if isinstance(entry["height"], dict) else None
    albedo = dict(entry["albedo"]) if isinstance(entry["albedo"], dict) else None
    if height is None or albedo is None:
        raise ValueError(f"{where}: 'height' and 'albedo' must be tables")
    hg = height.get("generator")
    if hg not in HEIGHT_GENERATORS:
        raise ValueError(f"{where}.height.generator: {hg!r} is not one of {sorted(HEIGHT_GENERATORS)}")
    target = height.get("aasr")
    if not isinstance(target, (int, float)) or isinstance(target, bool) or not (0 < target < 2):
        raise ValueError(f"{where}.height.aasr: expected a number in (0, 2), got {target!r}")
    _check_params(HEIGHT_GENERATORS[hg], {k: v for k, v in height.items() if k not in ("generator", "aasr")},
                  f"{where}.height", skip=3)
    ag = albedo.get("generator")
    if ag not in ALBEDO_GENERATORS:
        raise ValueError(f"{where}.albedo.generator: {ag!r} is not one of {sorted(ALBEDO_GENERATORS)}")
    if ag == "objects" and hg not in _OBJECT_GENERATORS:
        raise ValueError(f"{where}.albedo: generator 'objects' needs height generator "
                         f"{sorted(_OBJECT_GENERATORS)}, got {hg!r}")
    _check_params(ALBEDO_GENERATORS[ag], {k: v for k, v in albedo.items() if k != "generator"},
                  f"{where}.albedo", skip=4)
    return TextureSpec(id=tid, group=group, name=name, height=height, albedo=albedo)


@lru_cache(maxsize=8)
def _load_catalogue(path: str, mtime: float) -> dict[str, TextureSpec]:
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"texture catalogue {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"texture catalogue {path}: invalid TOML: {exc}") from None
    if not data:
        raise ValueError(f"texture catalogue {path}: no textures")
    return {tid: _validate_entry(tid, entry, path) for tid, entry in data.items()}


def catalogue(path: str | Path | None = None) -> dict[str, TextureSpec]:
    """Load and validate a texture catalogue.

    Parameters
    ----------
    path : str or Path, optional
        TOML file with one table per texture; default
        :func:`default_catalogue_path` (``scenes/textures.toml``).

    Returns
    -------
    dict
        Texture id → :class:`TextureSpec`, in file order.

    Raises
    ------
    ValueError
        Missing/invalid file, unknown or missing keys, unknown generators.
    """
    p = Path(path) if path is not None else default_catalogue_path()
    p = p.resolve()
    try:
        mtime = p.stat().st_mtime
    except FileNotFoundError:
        raise ValueError(f"texture catalogue {p} does not exist") from None
    # deep copies: callers may modify their specs without touching the cache
    return copy.deepcopy(_load_catalogue(str(p), mtime))


def _rngs(seed: int | np.random.Generator, texture: str) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent height and albedo streams for one texture and seed."""
    if isinstance(seed, np.random.Generator):
        a, b = seed.spawn(2)
        return a, b
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int or a numpy Generator, got {seed!r}")
    ss = np.random.SeedSequence([int(seed), zlib.crc32(texture.encode())])
    h, a = ss.spawn(2)
    return np.random.default_rng(h), np.random.default_rng(a)


def make_surface(texture: str | TextureSpec, shape: tuple[int, int], spacing: float,
                 seed: int | np.random.Generator) -> Surface:
    """Sample one periodic surface tile of a catalogue texture.

    Parameters
    ----------
    texture : str or TextureSpec
        Catalogue id (``"T1"``…``"T25"`` in the default catalogue) or a spec.
    shape : (N, M)
        Samples (rows, cols); the tile period is ``(N·spacing, M·spacing)``.
    spacing : float
        World units between samples (> 0); e.g. 0.005 for a near pixel
        footprint of 0.01 and mesh oversampling 2.
    seed : int or numpy.random.Generator
        Same int seed (and texture, shape, spacing) → identical arrays.  An
        int seed is combined with the texture id, so textures get independent
        streams.

    Returns
    -------
    Surface
        Height (float32, world units, minimum 0) scaled so the AASR of its
        central-difference gradient equals the spec's ``aasr``; albedo
        (float32, linear RGB in [0, 1]).

    Raises
    ------
    ValueError
        Unknown texture id (the message lists the valid ids), bad shape or
        spacing, or a tile too small for the texture's features.
    """
    if isinstance(texture, TextureSpec):
        spec = texture
    else:
        cat = catalogue()
        if texture not in cat:
            raise ValueError(f"unknown texture {texture!r}; valid ids: {', '.join(cat)}")
        spec = cat[texture]
    try:
        n, m = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, cols), got {shape!r}") from None
    if n < 4 or m < 4 or (n, m) != tuple(shape):
        raise ValueError(f"shape must be two integers >= 4, got {shape!r}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive number of world units, got {spacing!r}")
    spacing = float(spacing)
    hrng, arng = _rngs(seed, spec.id)
    hp = {k: v for k, v in spec.height.items() if k not in ("generator", "aasr")}
    hf = HEIGHT_GENERATORS[spec.height["generator"]]((n, m), spacing, hrng, **hp)
    h = np.asarray(hf.height, np.float64)
    h = h - h.min()
    a = _aasr(*gradient_from_height(h, spacing))
    if not (np.isfinite(a) and a > 0):
        raise ValueError(f"texture {spec.id}: flat height field on a {shape} tile of spacing {spacing}")
    h *= float(spec.height["aasr"]) / a
    ap = {k: v for k, v in spec.albedo.items() if k != "generator"}
    alb = ALBEDO_GENERATORS[spec.albedo["generator"]]((n, m), spacing, arng, hf, **ap)
    alb = np.clip(np.asarray(alb, np.float64), 0.0, 1.0).astype(np.float32)
    hh = h.astype(np.float32)
    hh.setflags(write=False)
    alb.setflags(write=False)
    return Surface(texture=spec.id, group=spec.group, height=hh, albedo=alb, spacing=spacing)


# --------------------------------------------------------------------------
# Shadows
# --------------------------------------------------------------------------

def cast_shadow_mask(height: ArrayLike, spacing: float, light: ArrayLike, *,
                     attached: bool = True) -> NDArray[np.bool_]:
    """Samples of a periodic height field that a distant light does not reach.

    A sample at height ``h0`` is in cast shadow if, marching from it toward
    the light along the light's tilt, the surface anywhere rises *strictly*
    above the ray ``h0 + t·tan ε`` (t = horizontal distance).  The march steps
    one sample along the dominant axis of the tilt direction (exact for tilts
    along the axes), interpolating linearly along the other axis, wrapping
    periodically, up to the distance where the ray clears the highest point.
    Against the triangulated mesh a renderer sees, this tests the ray at the
    crossings of one family of grid lines only, so it can miss a grazing
    occluder between crossings (an estimate, exact for axis-aligned tilts on
    surfaces constant along the other axis).

    Parameters
    ----------
    height : array_like, shape ``(N, M)``
        Periodic heights, world units; ``x = +col``, ``y = −row``.
    spacing : float
        Sample spacing, world units.
    light : array_like, shape ``(3,)``
        Light vector L (surface → light), any length, elevation > 0.
    attached : bool
        Also mark samples whose facet faces away from the light
        (``n·L <= 0`` with the central-difference gradient).

    Returns
    -------
    ndarray of bool, shape ``(N, M)``
        True where shadowed.
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2:
        raise ValueError(f"height: expected a 2-D array, got shape {h.shape}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be > 0, got {spacing!r}")
    L = np.asarray(light, dtype=np.float64)
    if L.shape != (3,) or not np.all(np.isfinite(L)):
        raise ValueError(f"light: expected a finite 3-vector, got {light!r}")
    tilt, elev = light_angles(L)
    if elev <= 0:
        raise ValueError(f"light: elevation must be > 0, got {np.degrees(elev):.3g} degrees")
    n, m = h.shape
    mask = np.zeros((n, m), bool)
    if attached:
        p, q = gradient_from_height(h, spacing)
        mask |= (-p * L[0] - q * L[1] + L[2]) <= 0
    if elev >= np.pi / 2 - 1e-12:
        return mask
    dx, dy = np.cos(tilt), np.sin(tilt)
    dcol, drow = dx, -dy                       # image-axis direction toward the light
    big = max(abs(dcol), abs(drow))
    dcol, drow = dcol / big, drow / big        # dominant axis steps exactly one sample
    step = spacing / big                       # horizontal world distance per step
    rise = step * np.tan(elev)
    span = float(h.max() - h.min())
    nsteps = int(np.ceil(span / rise)) if rise > 0 else 0
    nsteps = min(nsteps, 4 * max(n, m))
    rows = np.arange(n)[:, None]
    cols = np.arange(m)[None, :]
    along_cols = abs(dcol) >= abs(drow)
    for k in range(1, nsteps + 1):
        ray = h + k * rise
        if along_cols:
            c = np.mod(cols + int(round(k * dcol)), m)
            r = rows + k * drow
            r0 = np.floor(r)
            f = r - r0
            r0 = r0.astype(np.int64)
            s = (1 - f) * h[np.mod(r0, n), c] + f * h[np.mod(r0 + 1, n), c]
        else:
            r = np.mod(rows + int(round(k * drow)), n)
            c = cols + k * dcol
            c0 = np.floor(c)
            f = c - c0
            c0 = c0.astype(np.int64)
            s = (1 - f) * h[r, np.mod(c0, m)] + f * h[r, np.mod(c0 + 1, m)]
        mask |= s > ray
    return mask


def shadowed_fraction(surface: Surface, light: ArrayLike) -> float:
    """Fraction of a surface's samples in shadow (cast or attached) for ``light``."""
    return float(cast_shadow_mask(surface.height, surface.spacing, light).mean())
