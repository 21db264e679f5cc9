"""Prediction of images and surfaces at a longer camera distance (DESIGN §5).

``ratio = k = d_far / d_near ≥ 1``; far pixel ``(i, j)`` covers near pixels
``[i k, (i+1) k) × [j k, (j+1) k)`` (:mod:`pbrtex.resample`), so far pixel
(0, 0) starts at the near image's top-left corner and the far image has
``H' = floor(H / k)`` rows, ``W' = floor(W / k)`` columns.

* :func:`direct` (thesis "imaAB"): render the near CPS result for the new
  light, then area-average the image (masked: invalid near pixels are left
  out; far pixels with too little valid area are NaN).  Where nothing is
  shadowed this is exact (DESIGN §2) at integer ratios; at non-integer ratios
  the default ``method="box"`` treats a partly covered near pixel as uniform
  (first-order error in the radiance gradient inside a near pixel) and
  ``method="linear"`` reconstructs it linearly (second order; identical at
  integer ratios) — see :mod:`pbrtex.resample`.
* :func:`surface`: the surface at the far resolution — footprint means of
  ``p``, ``q`` and of the albedo over the valid near pixels.
* :func:`via_surface` (thesis "surAB"): render that surface (normal of the
  mean gradient, mean albedo).

Optional PSF (applied after averaging, at the far resolution, NaN-aware:
normalised convolution over the finite pixels, NaN pixels stay NaN): a
Gaussian ``sigma`` in far pixels (float) or an explicit 2-D kernel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from . import relight
from .conventions import finite_pixels, normal_from_gradient
from .resample import area_average, check_method, check_ratio

__all__ = ["SurfacePrediction", "surface", "direct", "via_surface", "apply_psf"]


@dataclass(frozen=True)
class SurfacePrediction:
    """A surface predicted at the far resolution.  Invalid pixels are NaN.

    Attributes
    ----------
    p, q : ndarray, shape (H', W')
        Footprint means of the near gradient.
    albedo : ndarray, shape (H', W', 3)
        Footprint mean of the near albedo (image units).
    normal : ndarray, shape (H', W', 3)
        ``normal_from_gradient(p, q)``.
    valid : ndarray of bool, shape (H', W')
        Far pixels whose valid near area fraction is ≥ ``min_coverage``.
    coverage : ndarray, shape (H', W')
        Valid near area fraction.
    ratio : float
    """

    p: NDArray[np.float64]
    q: NDArray[np.float64]
    albedo: NDArray[np.float64]
    normal: NDArray[np.float64]
    valid: NDArray[np.bool_]
    coverage: NDArray[np.float64]
    ratio: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape  # type: ignore[return-value]


def _check_result(result: Any) -> None:
    for attr in ("p", "q", "albedo", "normal", "valid"):
        if not hasattr(result, attr):
            raise ValueError(f"result: has no attribute {attr!r} (expected a CPSResult)")


def apply_psf(image: ArrayLike, psf: float | ArrayLike | None) -> NDArray[np.float64]:
    """NaN-aware PSF at the far resolution.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
    psf : None, float or array_like (h, w)
        None: no PSF.  float: Gaussian standard deviation in pixels (> 0;
        0 = none).  Array: a 2-D kernel (finite, non-negative, positive sum;
        normalised here).

    Returns
    -------
    ndarray like ``image``: ``conv(x·m) / conv(m)`` over the finite pixels
    ``m`` (zero outside the image), NaN where ``image`` is NaN.
    """
    x = np.asarray(image, dtype=np.float64)
    if psf is None:
        return x.copy()
    if x.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {x.shape}")
    m = np.isfinite(x) if x.ndim == 2 else finite_pixels(x)
    if np.ndim(psf) == 0:
        sigma = float(psf)  # type: ignore[arg-type]
        if not np.isfinite(sigma) or sigma < 0:
            raise ValueError(f"psf: a Gaussian sigma must be finite and >= 0, got {psf!r}")
        if sigma == 0:
            return x.copy()

        def conv(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return ndimage.gaussian_filter(a, sigma, mode="constant", cval=0.0, truncate=4.0)
    else:
        ker = np.asarray(psf, dtype=np.float64)
        if ker.ndim != 2 or not np.all(np.isfinite(ker)) or np.any(ker < 0) or ker.sum() <= 0:
            raise ValueError(f"psf: a kernel must be a 2-D finite non-negative array with positive sum, "
                             f"got shape {ker.shape}")
        ker = ker / ker.sum()

        def conv(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return ndimage.convolve(a, ker, mode="constant", cval=0.0)
    mf = m.astype(np.float64)
    den = conv(mf)
    if x.ndim == 2:
        num = conv(np.where(m, x, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            out = num / den
    else:
        xz = np.where(m[..., None], x, 0.0)
        num = np.stack([conv(xz[..., c]) for c in range(x.shape[-1])], axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = num / den[..., None]
    out[~m] = np.nan
    return out


def surface(result: Any, ratio: float, *, min_coverage: float = 0.5, method: str = "box") -> SurfacePrediction:
    """Surface prediction: footprint means of ``p``, ``q`` and albedo.

    Parameters
    ----------
    result : CPSResult
        Near-distance photometric stereo.
    ratio : float
        ``d_far / d_near ≥ 1``.
    min_coverage : float in [0, 1]
        Minimum valid-area fraction of a far pixel.
    method : {"box", "linear"}
        Near-pixel reconstruction of the area average
        (:data:`pbrtex.resample.METHODS`).

    Returns
    -------
    SurfacePrediction, shape (floor(H / ratio), floor(W / ratio))
    """
    _check_result(result)
    k = check_ratio(ratio)
    check_method(method)
    v = np.asarray(result.valid, bool)
    opts = {"valid": v, "min_coverage": min_coverage, "method": method}
    p, cov = area_average(result.p, k, **opts)
    q, _ = area_average(result.q, k, **opts)
    alb, _ = area_average(result.albedo, k, **opts)
    valid = np.isfinite(p) & np.isfinite(q) & finite_pixels(alb)
    p = np.where(valid, p, np.nan)
    q = np.where(valid, q, np.nan)
    alb = np.where(valid[..., None], alb, np.nan)
    return SurfacePrediction(p=p, q=q, albedo=alb, normal=normal_from_gradient(p, q), valid=valid,
                             coverage=cov, ratio=k)


def direct(result: Any, light: ArrayLike, ratio: float, *, psf: float | ArrayLike | None = None,
           min_coverage: float = 0.5, method: str = "box") -> NDArray[np.float64]:
    """Direct image prediction ("imaAB"): relight at the near resolution, then
    area-average over each far pixel (masked), then the optional PSF.

    Parameters
    ----------
    result : CPSResult
    light : array_like, shape (3,)
        Unit light vector above the horizon.
    ratio : float
        ``d_far / d_near ≥ 1``.
    psf : None, float or 2-D array
        See :func:`apply_psf`.
    min_coverage : float in [0, 1]
    method : {"box", "linear"}
        Near-pixel reconstruction of the area average
        (:data:`pbrtex.resample.METHODS`; "box" = the thesis' area weights).

    Returns
    -------
    ndarray, shape (H', W', 3); NaN where it cannot be predicted.
    """
    _check_result(result)
    k = check_ratio(ratio)
    check_method(method)
    near = relight.render(result, light)
    far, _ = area_average(near, k, valid=np.asarray(result.valid, bool), min_coverage=min_coverage,
                          method=method)
    return apply_psf(far, psf)


def via_surface(result: Any, light: ArrayLike, ratio: float, *, psf: float | ArrayLike | None = None,
                min_coverage: float = 0.5, method: str = "box") -> NDArray[np.float64]:
    """Prediction via the surface ("surAB"): render :func:`surface` for ``light``.

    Parameters and returns as :func:`direct` (``method`` is the area average of
    the surface's ``p``, ``q`` and albedo).
    """
    _check_result(result)
    surf = surface(result, ratio, min_coverage=min_coverage, method=method)
    return apply_psf(relight.render(surf, light), psf)
