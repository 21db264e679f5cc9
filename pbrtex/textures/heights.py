"""Height generators of the surface catalogue: periodic, seeded height fields.

Signature: ``gen(shape, spacing, rng, **params) -> HeightField``.  All lengths
in world units, angles in degrees (they come from the catalogue file).  Every
field is periodic over the tile: frequencies are snapped to tile harmonics and
placed objects wrap around the tile edges.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from numpy.typing import NDArray

__all__ = ["HeightField", "HEIGHT_GENERATORS", "OBJECT_GENERATORS", "height_fbm", "height_ridges",
           "height_packing", "height_rods", "height_flakes", "bandlimited_noise", "gaussian_blur_periodic",
           "world_xy", "ridge_phase", "stamp_ellipses", "object_count"]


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
# Helpers: grids, noise (public: the albedo generators use them too)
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


def bandlimited_noise(shape: tuple[int, int], spacing: float, rng: np.random.Generator,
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


def gaussian_blur_periodic(img: NDArray, spacing: float, sigma: float) -> NDArray:
    """Periodic Gaussian blur of a 2-D array (sigma in world units)."""
    fx, fy = _freqs(img.shape, spacing)
    g = np.exp(-2.0 * (np.pi * sigma) ** 2 * (fx ** 2 + fy ** 2))
    return np.fft.irfft2(np.fft.rfft2(img) * g, s=img.shape)


def world_xy(shape: tuple[int, int], spacing: float) -> tuple[NDArray, NDArray]:
    """World x (cols) and y (−rows) of sample positions, broadcastable."""
    n, m = shape
    x = (np.arange(m) * spacing)[None, :]
    y = (-np.arange(n) * spacing)[:, None]
    return x, y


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
    n = bandlimited_noise(shape, spacing, rng, wavelength_min, wavelength_max, beta,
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


def ridge_phase(shape: tuple[int, int], spacing: float, rng: np.random.Generator, wavelength: float,
                wave_deg: float, warp: float = 0.0, warp_wavelength: float = 0.5,
                name: str = "ridges") -> NDArray[np.float64]:
    """Phase of periodic parallel ridges, in cycles, at the samples of a tile.

    The wave vector points along ``wave_deg`` (degrees, ccw from +x) with the period
    ``wavelength`` (world units), snapped to the nearest tile harmonic so that the phase
    changes by an integer across the tile (the ridges wrap); ``warp > 0`` adds a periodic
    wobble of that amplitude (world units, band ``[warp_wavelength/2, 2·warp_wavelength]``,
    drawn from ``rng``).  ``name`` prefixes the error messages.

    Returns
    -------
    ndarray of float64, shape ``(N, M)``
        The phase ``u`` (cycles); ``u mod 1`` is the position within a ridge period.
    """
    if wavelength <= 0:
        raise ValueError(f"{name}: wavelength must be > 0, got {wavelength}")
    n, m = shape
    px, py = m * spacing, n * spacing
    a = np.radians(wave_deg)
    kx = int(round(np.cos(a) * px / wavelength))
    ky = int(round(np.sin(a) * py / wavelength))
    if kx == 0 and ky == 0:
        raise ValueError(f"{name}: wavelength {wavelength} does not fit the tile {py}x{px}")
    x, y = world_xy(shape, spacing)
    u = kx * x / px + ky * y / py          # cycles; integer steps over the tile
    if warp > 0:
        w = bandlimited_noise(shape, spacing, rng, warp_wavelength / 2.0, warp_wavelength * 2.0, 0.0)
        u = u + warp * w / wavelength
    return u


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
    u = ridge_phase(shape, spacing, rng, wavelength, angle_deg + 90.0, warp, warp_wavelength, "ridges")
    t = np.mod(u, 1.0)
    h = _RIDGE_PROFILES[profile](t)
    if noise > 0:
        h = h + noise * bandlimited_noise(shape, spacing, rng, noise_wavelength, 4 * noise_wavelength, 2.0)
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


def object_count(coverage: float, tile_area: float, object_area: float, rng: np.random.Generator) -> int:
    """Number of objects for a mean ``coverage`` (Poisson draw from ``rng``, at least 1): mean
    ``coverage · tile_area / object_area`` (areas in world units²)."""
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
    k = object_count(coverage, px * py, np.pi * a0 * b0, rng)
    scale = np.exp(size_jitter * rng.standard_normal(k) - 0.5 * size_jitter ** 2)
    a = a0 * scale
    b = b0 * scale
    cx = rng.uniform(0.0, m, k)        # continuous col
    cy = rng.uniform(0.0, n, k)        # continuous row
    phi = _orientations(rng, k, orientation_deg, spread_deg)
    z0 = rng.uniform(0.0, layer_depth, k) * b
    c = thickness * b

    def value(sl: slice, r2: NDArray, dx: NDArray, dy: NDArray, z0: NDArray, c: NDArray) -> NDArray:
        return z0[sl, None, None] + c[sl, None, None] * _profile_values(profile, np.minimum(r2, 1.0), exponent)

    hf = stamp_ellipses(shape, spacing, a, b, cx, cy, phi, value, z0, c)
    if sign < 0:
        return HeightField(-hf.height, hf.ids)
    return hf


def stamp_ellipses(shape: tuple[int, int], spacing: float, a: NDArray, b: NDArray, cx: NDArray, cy: NDArray,
                   phi: NDArray, value: Callable[..., NDArray], *per_object: NDArray) -> HeightField:
    """Max-combine elliptic objects on a floor at 0 (periodic), biggest first.

    Object ``i`` has semi-axes ``a[i] >= b[i]`` (world units), centre at the
    continuous (col, row) ``(cx[i], cy[i])`` and major axis at ``phi[i]``
    (radians, ccw from +x).  ``value(sl, r2, dx, dy, *per_object)`` gives the
    heights of the objects ``sl`` (a slice into the sorted arrays) at the
    samples of their windows, shape ``(objects, rows, cols)``: ``r2`` the
    normalised radius² (< 1 inside), ``dx, dy`` the world offsets from the
    centre; ``per_object`` arrays are sorted like the objects and passed on.
    Samples outside an ellipse get nothing.  Object ids are the sorted indices.
    """
    k = a.size
    sp = _Splatter(shape, floor=0.0)
    order = np.argsort(-a, kind="stable")      # big first: windows sized per chunk
    a, b, cx, cy, phi = (v[order] for v in (a, b, cx, cy, phi))
    extra = [v[order] for v in per_object]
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
        val = value(slice(s, e), r2, dx, dy, *extra)
        val = np.where(r2 < 1.0, val, -np.inf)
        sp.add(rows, cols, val, np.arange(s, e, dtype=np.int32)[:, None, None])
        s = e
    return sp.finish()


def height_flakes(shape, spacing, rng, *, semi_axes: list, coverage: float = 1.0, size_jitter: float = 0.2,
                  tilt_deg: float = 10.0, thickness: float = 0.3, layer_depth: float = 0.0) -> HeightField:
    """Random periodic scatter of flat, tilted plates with sharp edges (flaked stucco, paint chips, mica).

    Each flake is an elliptic plate whose top is a plane: at its centre it
    stands ``thickness·b`` above its resting height ``U(0, layer_depth)·b``
    and it is tilted by ``tilt_deg·|N(0, 1)|`` (at most 60°) toward a uniformly random
    azimuth.  Flakes are max-combined on a flat floor, so every plate edge is
    a step (a wall one sample wide on the mesh) that casts a shadow on what
    lies below it; the plates themselves are planar.

    Parameters
    ----------
    semi_axes : [a, b]
        In-plane semi-axes of a flake, world units (a ≥ b), orientation random.
    coverage : float
        Mean number of flakes over a point (Σ flake area / tile area).
    size_jitter : float
        Relative standard deviation of the flake size (log-normal).
    tilt_deg : float
        Scale of the plate tilts (half-normal), degrees, in [0, 60).
    thickness : float
        Height of a plate's centre above its resting height, as a multiple of
        ``b`` (before the catalogue's AASR normalisation fixes the scale).
    layer_depth : float
        Resting heights ``U(0, layer_depth)·b`` (0: every flake on the floor).
    """
    a0, b0 = (float(v) for v in semi_axes)
    if not 0 < b0 <= a0:
        raise ValueError(f"flakes: semi_axes must satisfy 0 < b <= a, got {semi_axes}")
    if not 0 <= tilt_deg < 60:
        raise ValueError(f"flakes: tilt_deg must be in [0, 60), got {tilt_deg}")
    if thickness <= 0 or layer_depth < 0:
        raise ValueError(f"flakes: need thickness > 0 and layer_depth >= 0, got {thickness}, {layer_depth}")
    n, m = shape
    k = object_count(coverage, m * spacing * n * spacing, np.pi * a0 * b0, rng)
    scale = np.exp(size_jitter * rng.standard_normal(k) - 0.5 * size_jitter ** 2)
    a, b = a0 * scale, b0 * scale
    cx = rng.uniform(0.0, m, k)
    cy = rng.uniform(0.0, n, k)
    phi = _orientations(rng, k, None, 0.0)
    slope = np.tan(np.minimum(np.radians(tilt_deg) * np.abs(rng.standard_normal(k)), np.radians(60.0)))
    azimuth = rng.uniform(0.0, 2.0 * np.pi, k)
    top = (rng.uniform(0.0, layer_depth, k) + thickness) * b
    sx, sy = slope * np.cos(azimuth), slope * np.sin(azimuth)

    def value(sl: slice, r2: NDArray, dx: NDArray, dy: NDArray, top: NDArray, sx: NDArray, sy: NDArray) -> NDArray:
        return top[sl, None, None] + sx[sl, None, None] * dx + sy[sl, None, None] * dy

    return stamp_ellipses(shape, spacing, a, b, cx, cy, phi, value, top, sx, sy)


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
    k = object_count(coverage, px * py, 2.0 * radius * length, rng)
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
    "flakes": height_flakes,
}

#: Height generators that report object ids (usable with the "objects" albedo).  A module that adds
#: a generator to :data:`HEIGHT_GENERATORS` adds its name here when it reports ids
#: (:mod:`pbrtex.textures.polar`).
OBJECT_GENERATORS: set[str] = {"packing", "rods", "flakes"}

