"""Sample values of a real-format database: integer codes <-> linear values, flat fields.

Integer sample codes ``v`` of a ``b``-bit image are scaled to ``v / (2**b − 1)``
in ``[0, 1]`` and then decoded with the transfer function ``gamma``
(:func:`pbrtex.colourspace.parse_gamma`, re-exported here as
:func:`parse_gamma`); float data is linear already.

The flat-field correction and the saturation of full-scale codes are the calibration of captured
images, shared with the evaluation: :mod:`pbrtex.calibration` (:func:`flatfield_gain`,
:func:`apply_flatfield`, :func:`light_normalisers`, :func:`saturated_codes`, re-exported here for
the importer).
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import colourspace
from ..calibration import apply_flatfield, flatfield_gain, light_normalisers, saturated_codes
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
