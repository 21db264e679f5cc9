"""Sample values of a real-format database: integer codes <-> linear values, flat fields.

Integer sample codes ``v`` of a ``b``-bit image are scaled to ``v / (2**b − 1)``
in ``[0, 1]`` and then decoded with the transfer function ``gamma``
(:func:`pbrtex.colourspace.parse_gamma`, re-exported here as
:func:`parse_gamma`); float data is linear already.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import colourspace
from ..colourspace import parse_gamma

__all__ = ["parse_gamma", "decode_values", "encode_values", "flatfield_gain", "apply_flatfield", "light_normalisers",
           "saturated_codes"]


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
    return _lut(bits, colourspace.parse_gamma(gamma))[a.astype(np.intp)]


@functools.lru_cache(maxsize=8)
def _lut(bits: int, gamma: str | float) -> NDArray[np.float32]:
    """Linear value of every code of a bit depth (read-only)."""
    top = (1 << bits) - 1
    lut = colourspace.decode(np.arange(top + 1, dtype=np.float64) / top, gamma).astype(np.float32)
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
    v = np.nan_to_num(np.asarray(linear, np.float64), nan=0.0)
    v = colourspace.encode(np.clip(v, 0.0, 1.0), gamma)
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
    gain : array_like, shape ``(H, W, 3)`` or ``(3,)``
        :func:`flatfield_gain` of the image's light, or its calibrated
        per-channel intensities (``lights.csv`` columns r, g, b: a uniform gain).
    normaliser : array_like, shape ``(3,)``
        Per-channel level the gain is normalised to (for ``"common"``
        normalisation the mean gain of the photometric lights of the same
        texture and distance, so that all lights are equalised; for
        ``"per-light"`` the image's own mean gain; :func:`light_normalisers`).

    Returns
    -------
    ndarray of float32, shape ``(H, W, 3)``
    """
    return (np.asarray(image, np.float64) * np.asarray(normaliser, np.float64) / np.asarray(gain, np.float64)).astype(np.float32)



def light_normalisers(mean_gains: ArrayLike, photometric: ArrayLike, mode: str = "common"
                      ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Normaliser and resulting light colour of each image of one texture and distance.

    Image i, lit by a light of per-channel gain ``G_i`` (flat field over
    ``sin ε``, or calibrated intensities), is corrected to
    ``image · N_i / G_i`` (:func:`apply_flatfield`).  In the corrected image a
    white facet facing the light has radiance ∝ ``N_i``: ``N_i`` is the
    light's colour and strength after the correction.  With ``s`` the channel
    mean of the photometric lights' mean gain ``M = mean_{k photometric} ḡ_k``
    (``ḡ_k`` the pixel mean of ``G_k``), the recorded light colour is
    ``N_i / s``, so the photometric lights' colours average to channel mean 1
    (the dataset's nominal white light has the grey level ``s``).

    Parameters
    ----------
    mean_gains : array_like, shape ``(n, 3)``
        ``ḡ_i``, each > 0.
    photometric : array_like of bool, shape ``(n,)``
        The images of the photometric set (at least one).
    mode : {"common", "per-light"}
        ``"common"``: ``N_i = M`` for every image, which equalises the lights
        (they then share the colour ``M / s``); ``"per-light"``:
        ``N_i = ḡ_i``, spatial correction only (each light keeps its colour
        and strength ``ḡ_i / s``).

    Returns
    -------
    normaliser : ndarray, shape ``(n, 3)``
        ``N_i``.
    colour : ndarray, shape ``(n, 3)``
        ``N_i / s``.

    Examples
    --------
    Two photometric lights of gains (2, 1, 1) and (2, 3, 1): M = (2, 2, 1), s = 5/3.

    >>> n, c = light_normalisers([[2, 1, 1], [2, 3, 1]], [True, True])
    >>> n[0].tolist(), c[0].tolist()
    ([2.0, 2.0, 1.0], [1.2, 1.2, 0.6])
    >>> light_normalisers([[2, 1, 1], [2, 3, 1]], [True, True], "per-light")[1].round(12).tolist()
    [[1.2, 0.6, 0.6], [1.2, 1.8, 0.6]]
    """
    g = np.asarray(mean_gains, np.float64)
    ph = np.asarray(photometric, bool)
    if g.ndim != 2 or g.shape[1] != 3 or ph.shape != g.shape[:1]:
        raise ValueError(f"mean_gains: expected (n, 3) with photometric (n,), got {g.shape} and {ph.shape}")
    if not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError("mean_gains: must be finite and > 0")
    if not ph.any():
        raise ValueError("photometric: no photometric image")
    if mode not in ("common", "per-light"):
        raise ValueError(f"mode must be 'common' or 'per-light', got {mode!r}")
    m = g[ph].mean(axis=0)
    norm = np.broadcast_to(m, g.shape).copy() if mode == "common" else g.copy()
    return norm, norm / m.mean()


def saturated_codes(samples: ArrayLike, bits: int | None) -> NDArray[np.bool_] | None:
    """Pixels of an integer image with any channel at the full-scale code ``2**bits − 1``.

    Parameters
    ----------
    samples : array_like, shape ``(H, W, C)``
        Codes as stored (before decoding or any flat field).
    bits : {8, 16} or None
        None (floating-point data, which has no full-scale code) gives None.

    Returns
    -------
    ndarray of bool, shape ``(H, W)``, or None
    """
    if bits is None:
        return None
    return np.any(np.asarray(samples) == (1 << bits) - 1, axis=-1)
