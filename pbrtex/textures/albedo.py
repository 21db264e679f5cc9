"""Albedo generators of the surface catalogue: linear-RGB reflectance in ``[0, 1]``.

Signature: ``gen(shape, spacing, rng, hf, **params) -> (N, M, 3) array`` with
``hf`` the texture's :class:`~pbrtex.textures.heights.HeightField` (the
``"objects"`` albedo colours each object of a packing or rod generator).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .colours import resolve_colour, resolve_colours
from .heights import HeightField, bandlimited_noise, gaussian_blur_periodic, world_xy

__all__ = ["ALBEDO_GENERATORS", "albedo_plain", "albedo_speckled", "albedo_patterned", "albedo_objects"]


def _variation(shape, spacing, rng, noise: float, wavelength: float) -> NDArray | float:
    """Multiplicative smooth brightness variation ``1 + noise·n`` (or 1)."""
    if noise <= 0:
        return 1.0
    n = np.clip(bandlimited_noise(shape, spacing, rng, wavelength, 8 * wavelength, 1.0), -2.0, 2.0)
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
    spk = resolve_colours(speckles, "albedo.speckles")
    fr = np.asarray(fractions, dtype=np.float64)
    if fr.shape != (len(spk),) or fr.min() <= 0 or fr.sum() >= 1:
        raise ValueError(f"albedo.fractions: need one positive fraction per speckle colour, sum < 1, got {fractions}")
    out = np.broadcast_to(base, shape + (3,)).copy()
    free = np.ones(shape, bool)
    for col, f in zip(spk, fr):
        n = gaussian_blur_periodic(rng.standard_normal(shape), spacing, size)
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
    cols = resolve_colours(colours, "albedo.colours")
    if len(cols) != 2:
        raise ValueError(f"albedo.colours: patterned needs exactly 2 colours, got {len(cols)}")
    n, m = shape
    x, y = world_xy(shape, spacing)
    if pattern == "blotches":
        s = bandlimited_noise(shape, spacing, rng, size / 2, 2 * size, 2.0)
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
    pal = resolve_colours(palette, "albedo.palette")
    fl = resolve_colour(floor, "albedo.floor")
    k = int(hf.ids.max()) + 1
    pick = rng.integers(0, len(pal), max(k, 1))
    # bounded (uniform) jitter with standard deviation ``jitter``
    bright = np.clip(1.0 + jitter * np.sqrt(3.0) * rng.uniform(-1.0, 1.0, max(k, 1)), 0.3, None)
    table = np.concatenate([pal[pick] * bright[:, None], fl[None, :]], axis=0)  # id −1 -> last row
    out = table[hf.ids]
    if speckles is not None and speckle_fraction > 0:
        sc = resolve_colour(speckles, "albedo.speckles")
        nz = gaussian_blur_periodic(rng.standard_normal(shape), spacing, speckle_size)
        out[nz > np.quantile(nz, 1.0 - speckle_fraction)] = sc
    return out * _variation(shape, spacing, rng, noise, noise_wavelength)


#: Albedo generators by catalogue name.
ALBEDO_GENERATORS: dict[str, Callable[..., NDArray]] = {
    "plain": albedo_plain,
    "speckled": albedo_speckled,
    "patterned": albedo_patterned,
    "objects": albedo_objects,
}

