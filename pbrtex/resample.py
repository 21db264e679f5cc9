"""Exact area-overlap resampling to a longer camera distance (DESIGN §2, §5).

A camera at ``ratio = k = d_far / d_near`` times the distance, same optics,
sees each far pixel cover ``k × k`` near pixels.  In near-pixel coordinates
(``[j, j+1)`` is near pixel ``j``) far pixel ``i`` covers ``[i k, (i+1) k)``:
far pixel 0 starts at the near image's top-left corner, and there are
``floor(n_near / k)`` complete far pixels.  A box-filter camera pixel is the
area mean over its footprint, so a far pixel's value is the overlap-weighted
mean of the near pixels it covers.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["area_weights", "area_average", "far_size", "check_ratio"]

_EPS = 1e-9


def check_ratio(ratio: float, name: str = "ratio") -> float:
    """``float(ratio)`` if it is finite and ≥ 1, else ValueError naming it."""
    try:
        r = float(ratio)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number >= 1, got {ratio!r}") from None
    if not np.isfinite(r) or r < 1.0:
        raise ValueError(f"{name}: expected a finite number >= 1 (d_far / d_near), got {ratio!r}")
    return r


def far_size(n_near: int, ratio: float) -> int:
    """Number of complete far pixels ``floor(n_near / ratio)`` (tolerant of rounding,
    so ``far_size(4, 4/3) == 3``)."""
    r = check_ratio(ratio)
    if int(n_near) != n_near or n_near < 0:
        raise ValueError(f"n_near: expected a non-negative integer, got {n_near!r}")
    return int(np.floor(n_near / r + _EPS))


def area_weights(n_near: int, ratio: float) -> NDArray[np.float64]:
    """Overlap lengths between far and near pixels along one axis.

    Parameters
    ----------
    n_near : int
        Number of near pixels.
    ratio : float
        ``k = d_far / d_near ≥ 1`` (non-integer allowed).

    Returns
    -------
    ndarray, shape (n_far, n_near)
        ``W[i, j] = |[i k, (i+1) k) ∩ [j, j+1)|``; each row sums to ``k``
        (to rounding), ``n_far = floor(n_near / k)``.
    """
    k = check_ratio(ratio)
    nf = far_size(n_near, k)
    i = np.arange(nf, dtype=np.float64)[:, None]
    j = np.arange(n_near, dtype=np.float64)[None, :]
    lo = np.maximum(i * k, j)
    hi = np.minimum(np.minimum((i + 1) * k, float(n_near)), j + 1)
    w = np.clip(hi - lo, 0.0, None)
    w[w < 1e-12] = 0.0
    return w


def area_average(image: ArrayLike, ratio: float, valid: ArrayLike | None = None,
                 min_coverage: float = 0.5) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Masked area average of an image over the far pixels' footprints.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
        Near-resolution values.  Non-finite values (in any channel) mark the
        pixel invalid, like ``valid = False``.
    ratio : float
        ``k ≥ 1``.
    valid : array_like of bool, shape (H, W), optional
        Near pixels to use (default: all finite ones).
    min_coverage : float in [0, 1]
        Far pixels whose valid-area fraction (valid near area / k²) is below
        this are NaN.

    Returns
    -------
    averaged : ndarray, shape (H', W') or (H', W', C)
        ``H' = floor(H / k)``, ``W' = floor(W / k)``: the mean over the valid
        part of each footprint, ``(W_r (v·X) W_cᵀ) / (W_r v W_cᵀ)``.
    coverage : ndarray, shape (H', W')
        Valid-area fraction in [0, 1].
    """
    k = check_ratio(ratio)
    x = np.asarray(image, dtype=np.float64)
    if x.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {x.shape}")
    if not 0.0 <= float(min_coverage) <= 1.0:
        raise ValueError(f"min_coverage: expected a value in [0, 1], got {min_coverage!r}")
    H, W = x.shape[:2]
    finite = np.isfinite(x) if x.ndim == 2 else np.all(np.isfinite(x), axis=-1)
    if valid is None:
        v = finite
    else:
        v = np.asarray(valid, dtype=bool)
        if v.shape != (H, W):
            raise ValueError(f"valid: expected shape {(H, W)}, got {v.shape}")
        v = v & finite
    wr = area_weights(H, k)
    wc = area_weights(W, k)
    vf = v.astype(np.float64)
    xz = np.where(v if x.ndim == 2 else v[..., None], x, 0.0)
    den = wr @ vf @ wc.T
    if x.ndim == 2:
        num = wr @ xz @ wc.T
    else:
        num = np.einsum("ih,hwc,jw->ijc", wr, xz, wc, optimize=True)
    coverage = den / (k * k)
    keep = (coverage >= min_coverage - 1e-12) & (den > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / (den if x.ndim == 2 else den[..., None])
    if x.ndim == 2:
        out[~keep] = np.nan
    else:
        out[~keep] = np.nan
    return out, np.clip(coverage, 0.0, 1.0)
