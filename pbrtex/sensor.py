"""Optional camera sensor model applied to rendered linear images (pure numpy).

The model turns a noise-free linear radiance image ``I`` into what a simple
camera would record, expressed back in the same linear radiance units so that
every downstream stage (CPS, prediction, errors) reads it like a clean render:

1. exposure: ``s = exposure · I`` is the signal as a fraction of full scale
   (``s = 1`` saturates);
2. shot noise: ``Poisson(gain · s) / gain`` where ``gain`` is the number of
   photo-electrons at full scale (``None``: no shot noise);
3. read noise: ``+ N(0, read_noise²) / gain`` with ``read_noise`` in electrons
   (in full-scale units when ``gain`` is None);
4. saturation: clip to ``[0, 1]``;
5. encoding (``gamma``: ``"linear"``, ``"srgb"`` — the IEC 61966-2-1
   curve — or a number g for ``y^(1/g)``; :mod:`pbrtex.colourspace`),
   quantisation to ``bits`` bits (``None``: none), and decoding with the
   inverse curve;
6. back to radiance units: divide by ``exposure``.

The result stays *linear* radiance (DESIGN §1: display-referred values exist
only at I/O boundaries); what the sensor leaves in it is saturation, noise and
the quantisation error of an encoded ``bits``-bit camera.  With ``bits=None``
the encoding is an identity and is skipped.

Each channel is noised independently.  All randomness comes from the
``numpy.random.Generator`` passed in, so a seeded generator gives identical
results.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import colourspace

__all__ = ["apply", "apply_model", "FIELDS"]

#: Parameters of the model and their defaults (identity).
FIELDS: dict[str, Any] = {"exposure": 1.0, "gain": None, "read_noise": 0.0, "bits": None, "gamma": 1.0}


def apply(image: ArrayLike, rng: np.random.Generator, *, exposure: float = 1.0, gain: float | None = None,
          read_noise: float = 0.0, bits: int | None = None, gamma: float | str = 1.0) -> NDArray[np.float32]:
    """Apply the sensor model to a linear image.

    Parameters
    ----------
    image : array_like, shape (..., 3) or any
        Linear radiance (>= 0; NaN passes through).
    rng : numpy.random.Generator
        Source of the noise.
    exposure : float
        Radiance → full-scale factor (> 0).
    gain : float or None
        Photo-electrons at full scale (> 0); None disables shot noise.
    read_noise : float
        Read-noise standard deviation in electrons (>= 0; in full-scale units
        when ``gain`` is None).
    bits : int or None
        Quantisation depth, 1..32; None disables quantisation.
    gamma : float or {"linear", "srgb"}
        Encoding used around the quantisation: a gamma g > 0 (``y^(1/g)``;
        1 is linear), ``"linear"`` or ``"srgb"``.

    Returns
    -------
    ndarray, float32, same shape as ``image``
        Recorded image in radiance units, in ``[0, 1/exposure]``.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a numpy Generator, got {type(rng).__name__}")
    if not (exposure and exposure > 0 and np.isfinite(exposure)):
        raise ValueError(f"sensor exposure must be a finite number > 0, got {exposure}")
    if gain is not None and not (gain > 0 and np.isfinite(gain)):
        raise ValueError(f"sensor gain must be > 0 (electrons at full scale) or None, got {gain}")
    if not (read_noise >= 0 and np.isfinite(read_noise)):
        raise ValueError(f"sensor read_noise must be >= 0, got {read_noise}")
    if bits is not None and not (isinstance(bits, (int, np.integer)) and 1 <= bits <= 32):
        raise ValueError(f"sensor bits must be an integer in 1..32 or None, got {bits!r}")
    g = colourspace.parse_gamma(gamma, "sensor gamma")
    img = np.asarray(image, np.float64)
    if np.nanmin(img, initial=0.0) < 0:
        raise ValueError("image: linear radiance must be >= 0")
    nan = np.isnan(img)
    s = np.where(nan, 0.0, img) * exposure
    scale = 1.0 if gain is None else float(gain)
    if gain is not None:
        s = rng.poisson(np.minimum(s, 1e6) * scale).astype(np.float64) / scale
    if read_noise > 0:
        s = s + rng.normal(0.0, read_noise, size=s.shape) / scale
    s = np.clip(s, 0.0, 1.0)
    if bits is not None:
        levels = float(2 ** int(bits) - 1)
        s = colourspace.decode(np.round(colourspace.encode(s, g) * levels) / levels, g)
    out = s / exposure
    out[nan] = np.nan
    return out.astype(np.float32)


def apply_model(image: ArrayLike, model: Any, rng: np.random.Generator) -> NDArray[np.float32]:
    """:func:`apply` with parameters from ``model``.

    ``model`` is a mapping or an object with (some of) the attributes
    ``exposure, gain, read_noise, bits, gamma`` (missing ones take the
    identity defaults in :data:`FIELDS`); None means no sensor model and
    returns the image unchanged (as float32).
    """
    if model is None:
        return np.asarray(image, np.float32)
    get = model.get if isinstance(model, Mapping) else (lambda k, d: getattr(model, k, d))
    kw = {k: get(k, d) for k, d in FIELDS.items()}
    if kw["bits"] is not None:
        kw["bits"] = int(kw["bits"])
    return apply(image, rng, **kw)
