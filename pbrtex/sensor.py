"""Optional camera sensor model applied to rendered linear images (pure numpy).

The model turns a noise-free linear radiance image ``I`` into what a simple
camera would record, expressed back in the same linear radiance units so that
every downstream stage (CPS, prediction, errors) reads it like a clean render:

1. exposure: ``s = exposure · I`` is the signal as a fraction of full scale
   (``s = 1`` saturates);
2. vignetting (optional): ``s ← V(x, y) · s``, a per-pixel relative
   illumination of the lens (:func:`vignetting_gain`): ``V = 1`` on the
   optical axis and ``vignetting_corner`` at the image corners;
3. channel sensitivity: channel ``c`` fills the fraction ``r_c = g_c · s_c``
   of its full well, ``g = gain_rgb`` (relative raw sensitivities in
   ``(0, 1]``, e.g. a CCD's green channel 1 and its red and blue channels
   less under a halogen lamp);
4. shot noise: ``Poisson(gain · r_c) / gain`` where ``gain`` is the number of
   photo-electrons at full well (``None``: no shot noise);
5. read noise: ``+ N(0, read_noise²) / gain`` with ``read_noise`` in
   electrons (in full-scale units when ``gain`` is None);
6. raw saturation: clip to ``[0, 1]`` (the full well);
7. in-camera white balance: ``r_c / g_c`` (the multipliers ``1/g_c ≥ 1``
   that make a white surface grey again), clipped to the output range
   ``[0, 1]``;
8. encoding (``gamma``: ``"linear"``, ``"srgb"`` — the IEC 61966-2-1
   curve — or a number g for ``y^(1/g)``; :mod:`pbrtex.colourspace`),
   quantisation to ``bits`` bits (``None``: none), and decoding with the
   inverse curve;
9. back to radiance units: divide by ``exposure``.

The result stays *linear* radiance (docs/DESIGN.md §1: display-referred values exist
only at I/O boundaries); what the sensor leaves in it is saturation, noise,
vignetting and the quantisation error of an encoded ``bits``-bit camera.
With ``bits=None`` the encoding is an identity and is skipped.

**Statistics** (the closed forms the tests check).  Away from the clip
limits, for a constant input ``s`` (full-scale units, after vignetting) the
white-balanced linear value of channel c has mean ``s`` and variance

    var_c = s / (gain · g_c) + (read_noise / (gain · g_c))²,

so a channel with sensitivity ``g_c`` is as noisy as a camera with
``gain · g_c`` electrons at full scale: white balance restores the mean, not
the noise.  Quantisation to ``bits`` bits adds ``Δ²/12`` in the *encoded*
domain (``Δ = 1/(2^bits − 1)``, the uniform rounding error; for Gaussian
noise of standard deviation σ in that domain the error of ``Δ²/12`` is of
order ``Δ²·exp(−2π²σ²/Δ²)``, negligible once σ ≳ Δ/2), where the noise
variance is ``f′(s)² var_c`` to first order (``f`` the encoding curve).

**What the camera corrects.**  The model is an in-camera 8-bit pipeline: the
camera white balances (so the image is colour-correct, but its less
sensitive channels are noisier), and it does not flat-field: vignetting stays
in the image.

Each channel is noised independently.  All randomness comes from the
``numpy.random.Generator`` passed in, so a seeded generator gives identical
results.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import colourspace

__all__ = ["apply", "apply_model", "SensorModel", "FIELDS", "VIGNETTING", "vignetting_profile", "vignetting_gain",
           "cos4_corner"]

#: Parameters of the model and their defaults (identity).
FIELDS: dict[str, Any] = {"exposure": 1.0, "gain": None, "read_noise": 0.0, "bits": None, "gamma": 1.0,
                          "vignetting": None, "vignetting_corner": None, "gain_rgb": (1.0, 1.0, 1.0)}


@dataclass(frozen=True)
class SensorModel:
    """The camera sensor of a rig's ``[sensor]`` table (:mod:`pbrtex.plugins.capture_sensor`), as :func:`apply_model` takes it.

    Signal ``s = exposure · radiance`` as a fraction of full scale; shot noise
    ``Poisson(gain · s)/gain`` (none when ``gain`` is None); Gaussian read
    noise of ``read_noise`` electrons (full-scale units without ``gain``);
    clipping to ``[0, 1]``; gamma encoding and quantisation to
    ``bits`` bits (None = float); decoded back to linear radiance.  Optional
    vignetting and per-channel raw sensitivities (white-balanced in the camera).

    Attributes
    ----------
    exposure : float
        Radiance → full-scale factor (> 0); radiance 1 = white facet facing the light.
    gain : float or None
        Photo-electrons at full scale (> 0).
    read_noise : float
        Read-noise standard deviation in electrons (>= 0).
    bits : int or None
        Quantisation bits, 1–32, or None for no quantisation.
    gamma : "linear", "srgb" or float
        Encoding around the quantisation: linear, the sRGB curve
        (IEC 61966-2-1), or a power law ``y = s ** (1/g)`` with g > 0.
    vignetting : "cos4", "radial" or None
        Lens falloff applied to the signal before the noise
        (:func:`vignetting_gain`); None: none.
    vignetting_corner : float or None
        Relative illumination at the image corners, in (0, 1].  For
        ``"cos4"`` a rig file may omit it: it is then the natural vignetting
        of the rig's perspective camera, ``cos⁴`` of the corner ray's angle
        (:func:`cos4_corner` of ``image_size`` and ``fov_deg``),
        and the resolved value is what the manifest records.
    gain_rgb : (float, float, float)
        Relative raw sensitivities of the R, G, B channels in (0, 1]; the
        camera white balances them back, so they change the noise per channel,
        not the mean (module notes).
    """

    exposure: float = 1.0
    gain: float | None = None
    read_noise: float = 0.0
    bits: int | None = None
    gamma: str | float = "linear"
    vignetting: str | None = None
    vignetting_corner: float | None = None
    gain_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)



def _cos4(rho: NDArray[np.float64], corner: float) -> NDArray[np.float64]:
    # cos⁴θ with tan θ = ρ · tan θ_c and cos⁴θ_c = corner: cos²θ = 1/(1 + tan²θ)
    t2 = 1.0 / math.sqrt(corner) - 1.0          # tan²θ_c
    return 1.0 / (1.0 + rho * rho * t2) ** 2


def _radial(rho: NDArray[np.float64], corner: float) -> NDArray[np.float64]:
    return 1.0 - (1.0 - corner) * rho * rho


#: Vignetting laws by name: ``law(rho, corner) -> relative illumination``,
#: ``rho`` the distance from the image centre over the half-diagonal.
VIGNETTING: dict[str, Callable[[NDArray[np.float64], float], NDArray[np.float64]]] = {
    "cos4": _cos4,
    "radial": _radial,
}


def cos4_corner(image_size: tuple[int, int], fov_deg: float) -> float:
    """Relative illumination ``cos⁴θ_c`` at the corner of a pinhole camera (natural vignetting).

    Parameters
    ----------
    image_size : (H, W)
        Pixels; square pixels.
    fov_deg : float
        Vertical field of view (the rig's ``fov_deg``, in (0, 180)): the
        half-height ``H/2`` is seen at ``tan(fov/2)``.

    Returns
    -------
    float
        ``1 / (1 + tan²θ_c)²`` with ``tan θ_c = tan(fov/2) · √(H² + W²) / H``
        (exact); 0.7647 for a square image and 30°.
    """
    h, w = (int(v) for v in image_size)
    if h < 1 or w < 1:
        raise ValueError(f"image_size: expected two positive integers, got {image_size!r}")
    if not (0 < fov_deg < 180):
        raise ValueError(f"fov_deg: expected a field of view in (0, 180) degrees, got {fov_deg!r}")
    t = math.tan(math.radians(fov_deg) / 2.0) * math.hypot(h, w) / h
    return 1.0 / (1.0 + t * t) ** 2


def _check_vignetting(law: str, corner: Any) -> float:
    if law not in VIGNETTING:
        raise ValueError(f"sensor vignetting: {law!r} is not one of {sorted(VIGNETTING)}")
    if corner is None or isinstance(corner, bool) or not (isinstance(corner, (int, float, np.number))
                                                          and 0 < corner <= 1):
        raise ValueError(f"sensor vignetting_corner: expected the relative illumination at the image corner "
                         f"in (0, 1], got {corner!r}")
    return float(corner)


def vignetting_profile(rho: ArrayLike, law: str, corner: float) -> NDArray[np.float64]:
    """Relative illumination as a function of the normalised image radius.

    Parameters
    ----------
    rho : array_like
        Distance from the image centre over the half-diagonal (0 on the axis,
        1 at the corners; >= 0).
    law : {"cos4", "radial"}
        ``"cos4"``: the natural vignetting ``cos⁴θ`` of a pinhole whose corner
        ray is at the angle with ``cos⁴θ_c = corner``; ``"radial"``: the
        quadratic falloff ``1 − (1 − corner)·ρ²``.
    corner : float
        Relative illumination at ``ρ = 1``, in (0, 1].

    Returns
    -------
    ndarray of float64, shape of ``rho``
        1 at ``ρ = 0`` and ``corner`` at ``ρ = 1`` (exact up to rounding),
        decreasing in between.
    """
    corner = _check_vignetting(law, corner)
    r = np.asarray(rho, np.float64)
    if np.any(~np.isfinite(r)) or np.any(r < 0):
        raise ValueError("rho: expected finite radii >= 0")
    return VIGNETTING[law](r, corner)


def vignetting_gain(shape: tuple[int, int], law: str, corner: float) -> NDArray[np.float64]:
    """Per-pixel relative illumination of an ``(H, W)`` image (at the pixel centres).

    The optical axis passes through the image centre; pixel ``(r, c)`` lies
    at ``(r + ½ − H/2, c + ½ − W/2)`` pixels from it (square pixels) and its
    ``ρ`` is that distance over the half-diagonal ``√(H² + W²)/2``.  The far
    cameras of a rig have the same optics, so every distance gets the same map.

    Returns
    -------
    ndarray of float64, shape (H, W)
        :func:`vignetting_profile` at every pixel centre, in ``[corner, 1]``.
    """
    h, w = (int(v) for v in shape)
    if h < 1 or w < 1:
        raise ValueError(f"shape: expected (H, W) with H, W >= 1, got {shape!r}")
    y = np.arange(h) + 0.5 - h / 2.0
    x = np.arange(w) + 0.5 - w / 2.0
    rho = np.hypot(y[:, None], x[None, :]) / (0.5 * math.hypot(h, w))
    return vignetting_profile(rho, law, corner)


def _check_gain_rgb(gain_rgb: Any) -> NDArray[np.float64]:
    try:
        g = np.asarray(gain_rgb, np.float64)
    except (TypeError, ValueError):
        g = None
    if g is None or g.shape != (3,) or not np.all(np.isfinite(g)) or np.any(g <= 0) or np.any(g > 1):
        raise ValueError(f"sensor gain_rgb: expected three relative channel sensitivities in (0, 1], "
                         f"got {gain_rgb!r}")
    return g


def apply(image: ArrayLike, rng: np.random.Generator, *, exposure: float = 1.0, gain: float | None = None,
          read_noise: float = 0.0, bits: int | None = None, gamma: float | str = 1.0,
          vignetting: str | None = None, vignetting_corner: float | None = None,
          gain_rgb: ArrayLike = (1.0, 1.0, 1.0)) -> NDArray[np.float32]:
    """Apply the sensor model to a linear image.

    Parameters
    ----------
    image : array_like, shape (H, W, 3), or any shape without vignetting and channel gains
        Linear radiance (>= 0; NaN passes through).
    rng : numpy.random.Generator
        Source of the noise.
    exposure : float
        Radiance → full-scale factor (> 0).
    gain : float or None
        Photo-electrons at full well of a channel of sensitivity 1 (> 0);
        None disables shot noise.
    read_noise : float
        Read-noise standard deviation in electrons (>= 0; in full-scale units
        when ``gain`` is None).
    bits : int or None
        Quantisation depth, 1..32; None disables quantisation.
    gamma : float or {"linear", "srgb"}
        Encoding used around the quantisation: a gamma g > 0 (``y^(1/g)``;
        1 is linear), ``"linear"`` or ``"srgb"``.
    vignetting : {"cos4", "radial"} or None
        Vignetting law (:func:`vignetting_gain`); None: none.  Needs an image
        of at least 2 dimensions ``(H, W[, C])``.
    vignetting_corner : float
        Relative illumination at the image corners, in (0, 1]; required with
        ``vignetting``.
    gain_rgb : (3,) floats in (0, 1]
        Relative raw sensitivity of the R, G, B channels; the camera white
        balances by ``1/g_c`` (module docstring).  Other than all ones it
        needs an image whose last axis is 3.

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
    channel = _check_gain_rgb(gain_rgb)
    img = np.asarray(image, np.float64)
    if np.nanmin(img, initial=0.0) < 0:
        raise ValueError("image: linear radiance must be >= 0")
    unit = bool(np.all(channel == 1.0))
    if not unit and (img.ndim < 1 or img.shape[-1] != 3):
        raise ValueError(f"image: gain_rgb needs RGB images (last axis 3), got shape {img.shape}")
    nan = np.isnan(img)
    s = np.where(nan, 0.0, img) * exposure
    if vignetting is not None:
        corner = _check_vignetting(vignetting, vignetting_corner)
        if img.ndim < 2:
            raise ValueError(f"image: vignetting needs an (H, W[, C]) image, got shape {img.shape}")
        v = vignetting_gain(img.shape[:2], vignetting, corner)
        s = s * (v if img.ndim == 2 else v.reshape(v.shape + (1,) * (img.ndim - 2)))
    if not unit:
        s = s * channel                            # fraction of each channel's full well
    scale = 1.0 if gain is None else float(gain)
    if gain is not None:
        s = rng.poisson(np.minimum(s, 1e6) * scale).astype(np.float64) / scale
    if read_noise > 0:
        s = s + rng.normal(0.0, read_noise, size=s.shape) / scale
    s = np.clip(s, 0.0, 1.0)
    if not unit:
        s = np.clip(s / channel, 0.0, 1.0)         # in-camera white balance, clipped to the output range
    if bits is not None:
        levels = float(2 ** int(bits) - 1)
        s = colourspace.decode(np.round(colourspace.encode(s, g) * levels) / levels, g)
    out = s / exposure
    out[nan] = np.nan
    return out.astype(np.float32)


def apply_model(image: ArrayLike, model: Any, rng: np.random.Generator) -> NDArray[np.float32]:
    """:func:`apply` with parameters from ``model``.

    ``model`` is a mapping or an object with (some of) the attributes named
    in :data:`FIELDS` (``exposure, gain, read_noise, bits, gamma,
    vignetting, vignetting_corner, gain_rgb``; missing ones take the identity
    defaults there); None means no sensor model and returns the image
    unchanged (as float32).
    """
    if model is None:
        return np.asarray(image, np.float32)
    get = model.get if isinstance(model, Mapping) else (lambda k, d: getattr(model, k, d))
    kw = {k: get(k, d) for k, d in FIELDS.items()}
    if kw["bits"] is not None:
        kw["bits"] = int(kw["bits"])
    return apply(image, rng, **kw)
