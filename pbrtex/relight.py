"""Lambertian rendering of a photometric-stereo result (docs/DESIGN.md §5).

``I_c(L') = ρ_c · max(0, n̂ · L')`` per valid pixel — the local model: no cast
shadows, no inter-reflections.  Because the albedo of a
:class:`pbrtex.cps.CPSResult` is in image units (``ρ E/π``), rendering with the
photometric lights gives back the (unshadowed) input images.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .cps import validate_lights

__all__ = ["render", "render_maps", "render_b"]


def render_maps(normal: ArrayLike, albedo: ArrayLike, light: ArrayLike,
                valid: ArrayLike | None = None) -> NDArray[np.float64]:
    """Lambertian image from normal and albedo maps.

    Parameters
    ----------
    normal : array_like, shape (H, W, 3)
        Unit normals (NaN allowed: those pixels render NaN).
    albedo : array_like, shape (H, W, C)
        Albedo in image units.
    light : array_like, shape (3,)
        Unit light vector (surface → light), ``L_z > 0``.
    valid : array_like of bool, shape (H, W), optional
        Pixels to render; the others are NaN.

    Returns
    -------
    ndarray, shape (H, W, C), float64
    """
    L = _one_light(light)
    n = np.asarray(normal, dtype=np.float64)
    a = np.asarray(albedo, dtype=np.float64)
    if n.ndim != 3 or n.shape[-1] != 3:
        raise ValueError(f"normal: expected shape (H, W, 3), got {n.shape}")
    if a.ndim != 3 or a.shape[:2] != n.shape[:2]:
        raise ValueError(f"albedo: expected shape {n.shape[:2] + ('C',)}, got {a.shape}")
    shade = np.maximum(0.0, n @ L[0])
    out = a * shade[..., None]
    bad = ~np.isfinite(shade)
    if valid is not None:
        v = np.asarray(valid, dtype=bool)
        if v.shape != n.shape[:2]:
            raise ValueError(f"valid: expected shape {n.shape[:2]}, got {v.shape}")
        bad |= ~v
    out[bad] = np.nan
    return out


def render(result: Any, light: ArrayLike) -> NDArray[np.float64]:
    """Render a CPS result (or any object with ``normal``, ``albedo``, ``valid``).

    Parameters
    ----------
    result : CPSResult or SurfacePrediction
        Needs attributes ``normal`` (H, W, 3), ``albedo`` (H, W, C) and
        ``valid`` (H, W).
    light : array_like, shape (3,)
        Unit light vector above the horizon.

    Returns
    -------
    ndarray, shape (H, W, C)
        ``albedo · max(0, n·L)`` on valid pixels, NaN elsewhere.
    """
    for attr in ("normal", "albedo", "valid"):
        if not hasattr(result, attr):
            raise ValueError(f"result: has no attribute {attr!r} (expected a CPSResult or SurfacePrediction)")
    return render_maps(result.normal, result.albedo, light, result.valid)


def render_b(b: ArrayLike, light: ArrayLike) -> NDArray[np.float64]:
    """Local Lambertian image of per-channel vectors ``b_c``: ``I_c = max(0, b_c · L)``.

    With ``b_c`` the footprint mean of ``ρ_c n̂`` in image units (the truth map
    ``rho_normal``), this is exactly what an unshadowed pixel records (docs/DESIGN.md §2),
    the image of the exact shadow-free local model.

    Parameters
    ----------
    b : array_like, shape (H, W, C, 3)
        Vectors ``b_c`` per pixel and channel (image units).
    light : array_like, shape (3,)
        Unit light vector (surface → light), ``L_z > 0``.

    Returns
    -------
    ndarray, shape (H, W, C), float64
    """
    L = _one_light(light)
    bb = np.asarray(b, dtype=np.float64)
    if bb.ndim != 4 or bb.shape[-1] != 3:
        raise ValueError(f"b: expected shape (H, W, C, 3), got {bb.shape}")
    return np.maximum(0.0, bb @ L[0])


def _one_light(light: ArrayLike) -> NDArray[np.float64]:
    """A single validated light vector as a ``(1, 3)`` array."""
    if np.shape(light) != (3,):
        raise ValueError(f"light: expected shape (3,), got {np.shape(light)}")
    return validate_lights(np.asarray(light, dtype=np.float64)[None], "light")
