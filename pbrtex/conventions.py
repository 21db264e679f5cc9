"""Geometric conventions of pbrtex, stated once.

Everything else in the package imports these functions instead of re-deriving
them.  The conventions (docs/DESIGN.md §1):

* Images are arrays ``(row, col[, channel])`` with the origin at the top-left.
* World frame: the surface lies in the x–y plane, **x = +col, y = −row (up),
  z toward the camera**.  A height map ``h[row, col]`` sampled with spacing
  ``s`` world units therefore has ``p = ∂h/∂x = (∂h/∂col)/s`` and
  ``q = ∂h/∂y = −(∂h/∂row)/s``.
* Gradient ``(p, q)`` ↔ unit normal ``n = (−p, −q, 1)/sqrt(1 + p² + q²)``.
* A light vector ``L`` is a unit vector pointing from the surface *to* the
  light.  Tilt ``τ`` is its azimuth measured from +x counter-clockwise (toward
  +y); elevation ``ε`` is its angle above the surface plane; slant
  ``σ = π/2 − ε``.  ``L = (cos ε cos τ, cos ε sin τ, sin ε)``.
* Angles are radians everywhere inside the library.  Degrees exist only at the
  configuration / command-line boundary, in names ending in ``_deg``.
* Mitsuba's ``directional`` emitter takes the direction in which light
  *travels*, i.e. ``−L``: :func:`mitsuba_direction` is the one place where this
  conversion happens.
* A lamp at a finite distance R (rig option ``[lamps]``) sits at
  ``centre + R·L`` (:func:`lamp_position`): ``L`` is then its direction from
  the view centre, and the light vector of a surface point ``P`` is the unit
  vector from ``P`` to the lamp (:func:`lamp_vectors`).
* AASR (average absolute surface roughness, thesis §6.2) is
  ``mean(|p| + |q|) / 2`` over the known pixels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "light_vector",
    "light_angles",
    "slant",
    "normal_from_gradient",
    "gradient_from_normal",
    "gradient_from_height",
    "aasr",
    "mitsuba_direction",
    "lamp_position",
    "lamp_vectors",
    "pixel_centres",
    "tilt_difference",
    "image_key",
    "tilt_key_deg",
    "light_key_deg",
    "elevation_key_deg",
    "finite_pixels",
    "unit_lights",
    "UNIT_TOLERANCE",
]


def light_vector(tilt: ArrayLike, elevation: ArrayLike) -> NDArray[np.float64]:
    """Unit light vector(s) ``L`` (surface → light) from tilt and elevation.

    Parameters
    ----------
    tilt : array_like
        Azimuth τ in radians, counter-clockwise from +x (any real value).
    elevation : array_like
        Elevation ε above the surface plane in radians, in ``(0, π/2]`` for a
        light above the surface (not checked here; see the callers).

    Returns
    -------
    ndarray, shape ``broadcast(tilt, elevation).shape + (3,)``
        ``(cos ε cos τ, cos ε sin τ, sin ε)``.
    """
    t = np.asarray(tilt, dtype=np.float64)
    e = np.asarray(elevation, dtype=np.float64)
    ce = np.cos(e)
    return np.stack(np.broadcast_arrays(ce * np.cos(t), ce * np.sin(t), np.sin(e)), axis=-1)


def light_angles(light: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Tilt and elevation (radians) of light vector(s).

    Parameters
    ----------
    light : array_like, shape ``(..., 3)``
        Light vectors (need not be unit length; they are normalised).

    Returns
    -------
    tilt : ndarray, shape ``(...)``
        In ``[0, 2π)``.
    elevation : ndarray, shape ``(...)``
        In ``[−π/2, π/2]``.
    """
    v = np.asarray(light, dtype=np.float64)
    if v.shape[-1] != 3:
        raise ValueError(f"light: expected shape (..., 3), got {v.shape}")
    n = np.linalg.norm(v, axis=-1)
    tilt = np.mod(np.arctan2(v[..., 1], v[..., 0]), 2 * np.pi)
    elev = np.arcsin(np.clip(v[..., 2] / n, -1.0, 1.0))
    return tilt, elev


def slant(elevation: ArrayLike) -> NDArray[np.float64]:
    """Slant ``σ = π/2 − ε`` (radians) of a light of elevation ``ε``."""
    return np.pi / 2 - np.asarray(elevation, dtype=np.float64)


def normal_from_gradient(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Unit surface normal(s) ``(−p, −q, 1)/sqrt(1 + p² + q²)``.

    Parameters
    ----------
    p, q : array_like
        Surface gradient ``∂h/∂x`` and ``∂h/∂y`` (dimensionless slopes).

    Returns
    -------
    ndarray, shape ``broadcast(p, q).shape + (3,)``
    """
    p, q = np.broadcast_arrays(np.asarray(p, np.float64), np.asarray(q, np.float64))
    n = np.stack([-p, -q, np.ones_like(p)], axis=-1)
    return n / np.sqrt(1.0 + p * p + q * q)[..., None]


def gradient_from_normal(normal: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gradient ``(p, q) = (−n_x/n_z, −n_y/n_z)`` of normal(s).

    Parameters
    ----------
    normal : array_like, shape ``(..., 3)``
        Normals (any length) with ``n_z > 0``; where ``n_z <= 0`` the gradient
        is undefined and NaN is returned.

    Returns
    -------
    p, q : ndarray, shape ``(...)``
    """
    n = np.asarray(normal, dtype=np.float64)
    if n.shape[-1] != 3:
        raise ValueError(f"normal: expected shape (..., 3), got {n.shape}")
    nz = np.where(n[..., 2] > 0, n[..., 2], np.nan)
    return -n[..., 0] / nz, -n[..., 1] / nz


def gradient_from_height(height: ArrayLike, spacing: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gradient of a *periodic* height map by central differences.

    Parameters
    ----------
    height : array_like, shape ``(H, W)``
        Heights in world units, sampled on a grid of ``spacing`` world units,
        periodic in both axes.
    spacing : float
        Sample spacing in world units (> 0).

    Returns
    -------
    p, q : ndarray, shape ``(H, W)``
        ``p = ∂h/∂x`` (x = +col), ``q = ∂h/∂y`` (y = −row).
    """
    h = np.asarray(height, dtype=np.float64)
    if spacing <= 0:
        raise ValueError(f"spacing must be > 0, got {spacing}")
    dcol = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) / (2 * spacing)
    drow = (np.roll(h, -1, axis=0) - np.roll(h, 1, axis=0)) / (2 * spacing)
    return dcol, -drow


def aasr(p: ArrayLike, q: ArrayLike, valid: ArrayLike | None = None) -> float:
    """Average absolute surface roughness ``mean(|p| + |q|)/2`` (thesis §6.2).

    Parameters
    ----------
    p, q : array_like, shape ``(H, W)``
        Surface gradient.
    valid : array_like of bool, optional
        Pixels to include; NaN pixels are always excluded.

    Returns
    -------
    float
        NaN if no pixel is usable.
    """
    p = np.asarray(p, np.float64)
    q = np.asarray(q, np.float64)
    m = np.isfinite(p) & np.isfinite(q)
    if valid is not None:
        m &= np.asarray(valid, bool)
    if not m.any():
        return float("nan")
    return float(np.mean(np.abs(p[m]) + np.abs(q[m])) / 2.0)


def mitsuba_direction(light: ArrayLike) -> NDArray[np.float64]:
    """Direction of travel for Mitsuba's ``directional`` emitter: ``−L``.

    Parameters
    ----------
    light : array_like, shape ``(3,)``
        Light vector ``L`` (surface → light), in pbrtex world coordinates,
        which are also the Mitsuba scene coordinates.
    """
    v = np.asarray(light, dtype=np.float64)
    return -v / np.linalg.norm(v)


def lamp_position(light: ArrayLike, distance: float,
                  centre: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
    """World position of a lamp at ``distance`` from ``centre`` in the direction of the light vector.

    Parameters
    ----------
    light : array_like, shape (3,)
        Light vector ``L`` (surface → light; normalised here).
    distance : float
        ``R`` in world units (> 0).
    centre : array_like, shape (3,)
        The point the lamp is placed from (the view centre on ``z = 0``).

    Returns
    -------
    ndarray, shape (3,)
        ``centre + R·L/|L|``.

    Examples
    --------
    >>> lamp_position([0.6, 0.0, 0.8], 5.0).tolist()
    [3.0, 0.0, 4.0]
    """
    L = np.asarray(light, np.float64)
    if not distance > 0:
        raise ValueError(f"lamp distance must be > 0, got {distance}")
    return np.asarray(centre, np.float64) + float(distance) * L / np.linalg.norm(L)


def lamp_vectors(points: ArrayLike, position: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Light vectors of surface points lit by a lamp at ``position``.

    Parameters
    ----------
    points : array_like, shape (..., 3)
        World points ``P``.
    position : array_like, shape (3,)
        The lamp (:func:`lamp_position`).

    Returns
    -------
    light : ndarray, shape (..., 3)
        Unit vectors from ``P`` to the lamp.
    distance : ndarray, shape (...)
        ``|lamp − P|`` (world units).

    Examples
    --------
    >>> L, r = lamp_vectors([[3.0, 0.0, 0.0]], [3.0, 0.0, 4.0])
    >>> L.tolist(), r.tolist()
    ([[0.0, 0.0, 1.0]], [4.0])
    """
    d = np.asarray(position, np.float64) - np.asarray(points, np.float64)
    r = np.linalg.norm(d, axis=-1)
    return d / r[..., None], r


def pixel_centres(shape: tuple[int, int], footprint: float,
                  centre: tuple[float, float] = (0.0, 0.0)) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World x, y of pixel centres for a camera looking straight down.

    The image of ``shape = (H, W)`` pixels, each covering ``footprint`` world
    units on the surface plane, is centred on the world point ``centre``.

    Returns
    -------
    x, y : ndarray, shape ``(H, W)``
        ``x = cx + (col + ½ − W/2)·s``, ``y = cy − (row + ½ − H/2)·s``.
    """
    h, w = shape
    col = np.arange(w) + 0.5 - w / 2.0
    row = np.arange(h) + 0.5 - h / 2.0
    x = centre[0] + col[None, :] * footprint
    y = centre[1] - row[:, None] * footprint
    return np.broadcast_to(x, (h, w)).copy(), np.broadcast_to(y, (h, w)).copy()


def tilt_difference(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Absolute angular difference of two tilts, in ``[0, π]`` (radians)."""
    d = np.mod(np.asarray(a, np.float64) - np.asarray(b, np.float64), 2 * np.pi)
    return np.minimum(d, 2 * np.pi - d)


def tilt_key_deg(tilt_deg: float) -> int:
    """Integer-degree key of a tilt given in degrees, in ``[0, 360)``.

    The tilt part of an image's file name (:func:`image_key`): two tilts are
    the same light direction for the dataset when their keys are equal.
    ``round`` is Python's (halves to even).

    >>> tilt_key_deg(-90.0), tilt_key_deg(359.6), tilt_key_deg(30.2)
    (270, 0, 30)
    """
    return int(round(float(tilt_deg))) % 360


def elevation_key_deg(elevation_deg: float) -> int:
    """Integer-degree key of an elevation given in degrees (the ``eNNN`` of :func:`image_key`)."""
    return int(round(float(elevation_deg)))


def light_key_deg(elevation_deg: float, tilt_deg: float) -> tuple[int, int]:
    """Integer-degree key ``(elevation, tilt)`` of a light given in degrees (:func:`elevation_key_deg`,
    :func:`tilt_key_deg`): two lights are the same for the dataset when their keys are equal.

    >>> light_key_deg(54.6, -90.0)
    (55, 270)
    """
    return elevation_key_deg(elevation_deg), tilt_key_deg(tilt_deg)


def image_key(elevation: float, tilt: float) -> str:
    """File stem of the image lit from (elevation, tilt) given in radians.

    ``image_key(radians(55), radians(30)) == 'e055_t030'`` (integer degrees,
    zero-padded, tilt wrapped into ``[0, 360)``: :func:`elevation_key_deg`,
    :func:`tilt_key_deg`).
    """
    e = elevation_key_deg(np.degrees(elevation))
    t = tilt_key_deg(np.degrees(tilt))
    return f"e{e:03d}_t{t:03d}"


def finite_pixels(image: ArrayLike) -> NDArray[np.bool_]:
    """Pixels whose every channel is finite (the docs/DESIGN.md §1 convention: a NaN in any channel
    marks an invalid pixel).

    Parameters
    ----------
    image : array_like, shape (..., C)
        Channels last (an ``(H, W)`` array counts as ``W`` channels: pass ``image[..., None]``).

    Returns
    -------
    ndarray of bool, shape (...)
        Equal to ``np.isfinite(image).all(axis=-1)``, computed channel by channel (numpy's
        reduction over a short last axis is about 10× slower).
    """
    a = np.asarray(image)
    if a.ndim == 0 or a.shape[-1] == 0:
        return np.isfinite(a).all(axis=-1) if a.ndim else np.bool_(np.isfinite(a))
    out = np.isfinite(a[..., 0])
    for c in range(1, a.shape[-1]):
        out &= np.isfinite(a[..., c])
    return out


#: Largest ``| |L| − 1 |`` that :func:`unit_lights` accepts as a unit vector written with rounding
#: (the light directions shipped with public photometric captures have norms 1 ± 4·10⁻⁵).
UNIT_TOLERANCE = 1e-3


def unit_lights(lights: ArrayLike, name: str = "lights", *, min_count: int = 1,
                tol: float | None = UNIT_TOLERANCE) -> NDArray[np.float64]:
    """Check and normalise light vectors: the one validator of light vectors in pbrtex.

    Parameters
    ----------
    lights : array_like, shape (K, 3) or (3,)
        Light vectors (surface → light, docs/DESIGN.md §1); a single vector is taken as K = 1.
    name : str
        The argument's name in error messages.
    min_count : int
        The fewest lights accepted.
    tol : float or None
        Largest accepted deviation of a norm from 1 (the vectors are then divided by their
        norms); ``None`` accepts any non-zero length (a direction given by a point, say).

    Returns
    -------
    ndarray, shape (K, 3), float64
        Unit vectors with ``L_z > 0``.

    Raises
    ------
    ValueError
        Wrong shape, too few lights, NaN/inf, a zero vector, a norm off 1 by more than ``tol``,
        or a light at or below the horizon (``L_z <= 0``); the message names ``name`` and the
        offending value.

    >>> unit_lights([0.0, 0.0, 1.00004]).tolist()
    [[0.0, 0.0, 1.0]]
    """
    S = np.asarray(lights, dtype=np.float64)
    if S.ndim == 1 and S.shape == (3,):
        S = S[None]
    if S.ndim != 2 or S.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (K, 3), got {S.shape}")
    if S.shape[0] < min_count:
        raise ValueError(f"{name}: need at least {min_count} lights, got {S.shape[0]}")
    if not np.all(np.isfinite(S)):
        raise ValueError(f"{name}: contains NaN or inf")
    norms = np.linalg.norm(S, axis=1)
    if np.any(norms == 0):
        raise ValueError(f"{name}: light {int(np.argmin(norms))} is the zero vector")
    if tol is not None and np.any(np.abs(norms - 1.0) > tol):
        k = int(np.argmax(np.abs(norms - 1.0)))
        raise ValueError(f"{name}: light vectors must be unit length (within {tol:g}), "
                         f"light {k} has norm {norms[k]:.6g}")
    S = S / norms[:, None]
    if np.any(S[:, 2] <= 0):
        raise ValueError(f"{name}: every light must be above the horizon (L_z > 0), got L_z = {S[:, 2]}")
    return S
