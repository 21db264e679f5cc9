"""The noise model of the photometric images (docs/DESIGN.md §4): the Poisson–Gaussian model of
:mod:`pbrtex.sensor` as ``var(I_c) = a·I_c + b``, the standard deviation it gives the 4-light
consistency residual, and its estimate from the residuals of a set of K ≥ 4.  Used by ``robust``, ``robust_k``
and by :func:`pbrtex.cps.solve` for any method whose entry says ``noise_model=True``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats

from .core import (DEFAULT_DARK, DEFAULT_MIN_SIGNAL, DEFAULT_SATURATED, check_images, dark_flags, null_vector,
                   saturation_flags, validate_lights, white_level)

__all__ = ["noise_model", "noise_params", "residual_sigma", "estimate_noise"]


def noise_model(gain: float | None, read_noise: float = 0.0, exposure: float = 1.0) -> tuple[float, float]:
    """The Poisson–Gaussian noise of :func:`pbrtex.sensor.apply` as ``var(I_c) = a·I_c + b`` (image units).

    The sensor records ``(Poisson(gain·exposure·I) + N(0, read_noise²)) / (gain·exposure)``, so
    ``a = 1 / (gain·exposure)`` and ``b = (read_noise / (gain·exposure))²`` exactly (before clipping and
    quantisation, which the model leaves out).  With ``gain=None`` (no shot noise) ``read_noise`` is in
    full-scale units: ``a = 0``, ``b = (read_noise / exposure)²``.

    Parameters
    ----------
    gain : float or None
        Photo-electrons at full scale (> 0), as in :func:`pbrtex.sensor.apply`.
    read_noise : float
        Read-noise standard deviation in electrons (≥ 0).
    exposure : float
        Radiance → full-scale factor (> 0).

    Returns
    -------
    (a, b) : tuple of float
        The ``noise`` option of the ``robust`` method.

    Examples
    --------
    >>> noise_model(4000.0, read_noise=2.0)
    (0.00025, 2.5e-07)
    """
    if not (np.isfinite(exposure) and exposure > 0):
        raise ValueError(f"exposure: expected a finite number > 0, got {exposure}")
    if not (np.isfinite(read_noise) and read_noise >= 0):
        raise ValueError(f"read_noise: expected a finite number >= 0, got {read_noise}")
    if gain is None:
        return 0.0, float((read_noise / exposure) ** 2)
    if not (np.isfinite(gain) and gain > 0):
        raise ValueError(f"gain: expected a finite number > 0 or None, got {gain}")
    return float(1.0 / (gain * exposure)), float((read_noise / (gain * exposure)) ** 2)


def noise_params(noise: Any) -> tuple[float, float]:
    """The ``noise`` option (None or two numbers ``(a, b)``) as ``(a, b)`` (None → no noise: (0, 0));
    ValueError naming ``noise`` otherwise."""
    if noise is None:
        return 0.0, 0.0
    try:
        a, b = (float(x) for x in noise)
    except (TypeError, ValueError):
        raise ValueError(f"noise: expected None, 'estimate' or two numbers (a, b) with var(I) = a·I + b, "
                         f"got {noise!r}") from None
    if not (np.isfinite(a) and np.isfinite(b) and a >= 0 and b >= 0):
        raise ValueError(f"noise: a and b must be finite and >= 0, got {noise!r}")
    return a, b


def residual_sigma(g: NDArray[np.float64], w: NDArray[np.float64], a: float, b: float) -> NDArray[np.float64]:
    """Standard deviation of ``r = Σ_k w_k g_k`` when every channel has ``var(I_c) = a·I_c + b`` independently:
    ``var(g_k) = (a·g_k + b)/3`` (the mean of three channels), ``σ_r² = Σ_k w_k² var(g_k)``."""
    var_g = (a * np.maximum(g, 0.0) + b) / 3.0
    return np.sqrt(np.tensordot(w ** 2, var_g, axes=1))


#: Φ⁻¹(0.625): the lower quartile of |Z| for a standard normal Z (P(|Z| ≤ q) = 0.25).
_Q25_ABS_NORMAL = 0.31863936396437514


def estimate_noise(images: ArrayLike, lights: ArrayLike, mask: ArrayLike | None = None, *,
                   dark: float = DEFAULT_DARK, min_signal: float = DEFAULT_MIN_SIGNAL,
                   saturated: float = DEFAULT_SATURATED,
                   saturated_mask: ArrayLike | None = None) -> tuple[float, float]:
    """Shot-noise level ``(a, 0)`` of a set of K ≥ 4 lights, estimated from its consistency residuals.

    K = 4: on an unshadowed Lambertian pixel ``r = Σ_k w_k g_k`` is pure noise, with
    ``var(r) = a Σ_k w_k² g_k / 3`` under shot noise ``var(I_c) = a·I_c``
    (:func:`noise_model`).  ``z = r / √(Σ_k w_k² g_k / 3)`` is then ``N(0, a)``
    and ``a`` is estimated from the lower quartile of ``|z|`` over the pixels
    with no dark or saturated image: ``a = (q₂₅(|z|) / Φ⁻¹(0.625))²``.

    K > 4: the least-squares residuals ``e = g − S S⁺ g`` of such a pixel have
    ``E[Σ_k e_k²] = (a/3) Σ_k g_k (1 − h_k)`` (``h_k`` the leverages, the
    diagonal of ``S S⁺``), so ``Q = 3 Σ_k e_k² / Σ_k g_k (1 − h_k)`` is about
    ``a χ²_ν / ν`` with ``ν = K − 3`` (exactly so for equal ``g_k``), and
    ``a = q₂₅(Q) · ν / F⁻¹_{χ²_ν}(0.25)``.

    The quartile is robust to shadowed or highlighted pixels up to about half of
    the pixels (they make ``|z|`` or ``Q`` larger, so the estimate errs upward: fewer
    rejections).  Read noise is not separated (``b = 0``); exact data give
    ``a = 0``.

    Parameters
    ----------
    images : array_like, shape (4, H, W, 3)
        Linear RGB images.
    lights : array_like, shape (4, 3)
        Unit light vectors.
    mask : array_like of bool, shape (H, W), optional
        Pixels to use.
    dark, min_signal, saturated : float
        The flags of :func:`dark_flags` and the saturation level; flagged pixels are left out.
    saturated_mask : array_like of bool, shape (4, H, W), optional
        Pixel-images known to be saturated (left out too).

    Returns
    -------
    (a, b) : tuple of float
        ``b`` is 0.
    """
    S = validate_lights(lights, "lights", min_count=3)
    K = S.shape[0]
    if K < 4:
        raise ValueError(f"lights: estimate_noise needs at least 4 lights, got {K}")
    m = None if mask is None else np.asarray(mask, bool)
    I = check_images(images, K, m)
    g = I.mean(axis=-1)
    flag = dark_flags(g, dark, min_signal, white_level(I, m)) | saturation_flags(I, saturated)
    if saturated_mask is not None:
        flag |= np.asarray(saturated_mask, bool)
    if K > 4:
        return _estimate_noise_many(g, S, flag, m), 0.0
    w = null_vector(S)
    scale = np.sqrt(np.tensordot(w ** 2, np.maximum(g, 0.0), axes=1) / 3.0)
    use = ~flag.any(axis=0) & (scale > 0)
    if m is not None:
        use &= m
    if not use.any():
        return 0.0, 0.0
    z = np.abs(np.tensordot(w, g, axes=1))[use] / scale[use]
    return float((np.quantile(z, 0.25) / _Q25_ABS_NORMAL) ** 2), 0.0



def _estimate_noise_many(g: NDArray[np.float64], S: NDArray[np.float64], flag: NDArray[np.bool_],
                         mask: NDArray[np.bool_] | None) -> float:
    """The shot-noise ``a`` of :func:`estimate_noise` for K > 4 lights: grey images ``g`` (K, H, W), flags
    (K, H, W), the pixels ``mask`` (None: all)."""
    K = S.shape[0]
    hat = S @ np.linalg.pinv(S)
    one_h = 1.0 - np.diag(hat)
    e = g - np.tensordot(hat, g, axes=1)
    scale = np.tensordot(one_h, np.maximum(g, 0.0), axes=1) / 3.0
    use = ~flag.any(axis=0) & (scale > 0)
    if mask is not None:
        use &= mask
    if not use.any():
        return 0.0
    q = (e ** 2).sum(axis=0)[use] / scale[use]
    nu = K - 3
    return float(np.quantile(q, 0.25) * nu / stats.chi2.ppf(0.25, nu))
