"""Exact area-overlap resampling to a longer camera distance (docs/DESIGN.md §2, §5).

A camera at ``ratio = k = d_far / d_near`` times the distance, same optics,
sees each far pixel cover ``k × k`` near pixels.  In near-pixel coordinates
(``[j, j+1)`` is near pixel ``j``, centre ``j + ½``) far pixel ``i`` covers
``[i k, (i+1) k)``: far pixel 0 starts at the near image's top-left corner,
and there are ``floor(n_near / k)`` complete far pixels.  A box-filter camera
pixel is the area mean over its footprint, so a far pixel's value is the mean,
over its footprint, of a reconstruction of the near image inside each near
pixel.  Reconstructions (``method=``, registry :data:`METHODS`):

``"box"`` (default; the thesis' method)
    Each near pixel is uniform: the far pixel is the overlap-weighted mean of
    the near pixels it covers.  Exact at integer ratios (every near pixel then
    lies wholly inside one far pixel, and its mean is all that matters); at
    non-integer ratios a partly covered near pixel is treated as uniform, an
    error of first order in the image gradient inside a near pixel.
``"linear"``
    Each near pixel is linear about its centre ``c = (r + ½, s + ½)`` with
    slopes from its valid neighbours (:func:`pixel_slope`) plus the mixed
    term: ``X + S_r (u − c_r) + S_c (v − c_c) + S_rc (u − c_r)(v − c_c)``.
    Its integral over an overlap rectangle is separable: per axis, the
    overlap length (:func:`area_weights`) and the first moment about the near
    pixel centre (:func:`moment_weights`).  Exact for bilinear images (where
    each near pixel holds the function's footprint mean) at every ratio;
    bit-identical to ``"box"`` at integer ratios, where every first moment is
    0.  Error of second order in the gradient for smooth images.

Both keep constants exactly, and a masked near pixel contributes nothing (nor
to any slope); far pixels with too little valid area are NaN.

Reference: X. Lladó, *Texture recognition by surface rendering*, PhD thesis,
Universitat de Girona, 2004, ch. 4 (the area-overlap weights of image
prediction to a longer distance).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conventions import finite_pixels

__all__ = ["area_weights", "moment_weights", "pixel_slope", "area_average", "far_size", "check_ratio",
           "check_method", "METHODS"]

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


@lru_cache(maxsize=64)
def _overlaps(n_near: int, k: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(lo, hi, length)`` of ``[i k, (i+1) k) ∩ [j, j+1)``, each (n_far, n_near); length 0 where
    disjoint.  Cached: the arrays are read-only."""
    nf = far_size(n_near, k)
    i = np.arange(nf, dtype=np.float64)[:, None]
    j = np.arange(n_near, dtype=np.float64)[None, :]
    lo = np.maximum(i * k, j)
    hi = np.minimum(np.minimum((i + 1) * k, float(n_near)), j + 1)
    w = np.clip(hi - lo, 0.0, None)
    w[w < 1e-12] = 0.0
    for a in (lo, hi, w):
        a.setflags(write=False)
    return lo, hi, w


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
    return _overlaps(int(n_near), check_ratio(ratio))[2].copy()


def moment_weights(n_near: int, ratio: float) -> NDArray[np.float64]:
    """First moments of the far/near overlaps about the near pixel centres, along one axis.

    Parameters
    ----------
    n_near : int
        Number of near pixels.
    ratio : float
        ``k ≥ 1``.

    Returns
    -------
    ndarray, shape (n_far, n_near)
        ``M[i, j] = ∫ (t − j − ½) dt`` over ``[lo, hi) = [i k, (i+1) k) ∩ [j, j+1)``,
        i.e. ``(hi − lo)((lo + hi)/2 − j − ½)``, in ``[−⅛, ⅛]`` near px²: the
        integral of a unit slope inside near pixel ``j`` over far pixel ``i``.
        Exactly 0 where the near pixel is wholly inside (or outside) the far
        pixel, so all 0 at integer ratios.
    """
    return _moments(int(n_near), check_ratio(ratio)).copy()


@lru_cache(maxsize=64)
def _moments(n_near: int, k: float) -> NDArray[np.float64]:
    lo, hi, w = _overlaps(n_near, k)
    j = np.arange(n_near, dtype=np.float64)[None, :]
    m = np.where(w > 0, w * ((lo + hi) / 2 - j - 0.5), 0.0)
    m.setflags(write=False)
    return m


class _Band:
    """An (n_far, n_near) weight matrix that is zero outside each far footprint, a run of
    adjacent near pixels (``support``, the non-zero overlaps): ``cols[i, t]`` and ``w[i, t]``,
    ``t < taps``, in increasing column order; shorter runs are padded with weight 0."""

    def __init__(self, matrix: NDArray[np.float64], support: NDArray[np.float64]) -> None:
        nz = support != 0
        n_far, n_near = matrix.shape
        count = nz.sum(axis=1)
        first = np.where(count > 0, nz.argmax(axis=1), 0)
        taps = max(int(count.max()) if count.size else 0, 1)
        cols = first[:, None] + np.arange(taps)[None, :]
        inside = cols < n_near
        cols = np.minimum(cols, max(n_near - 1, 0))
        w = np.where(inside, np.take_along_axis(matrix, cols, axis=1) if n_near else 0.0, 0.0)
        # each footprint is one run of near pixels starting at `first`, and the matrix is 0 outside it
        assert np.array_equal(np.where(inside, np.take_along_axis(nz, cols, axis=1), False).sum(axis=1), count)
        assert np.count_nonzero(matrix) == np.count_nonzero(w), "weights outside the footprints"
        self.any = bool(np.any(matrix != 0))
        self.cols, self.w, self.taps = cols, w, taps

    def apply(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """``matrix @ x`` along the first axis of ``x`` (n_near, ...) -> (n_far, ...): the
        products summed left to right in column order."""
        shape = (-1,) + (1,) * (x.ndim - 1)
        out = self.w[:, 0].reshape(shape) * x[self.cols[:, 0]]
        for t in range(1, self.taps):
            out += self.w[:, t].reshape(shape) * x[self.cols[:, t]]
        return out


@lru_cache(maxsize=64)
def _band(n_near: int, k: float, kind: str) -> _Band:
    """Banded :func:`area_weights` (``kind="area"``) or :func:`moment_weights` (``"moment"``)."""
    area = _overlaps(n_near, k)[2]
    return _Band(area if kind == "area" else _moments(n_near, k), area)


def pixel_slope(image: ArrayLike, axis: int, valid: ArrayLike | None = None) -> NDArray[np.float64]:
    """Per-pixel slope of an image along one axis, from its valid neighbours.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
        Values at invalid pixels are ignored (may be NaN).
    axis : {0, 1}
        0: along rows (``∂/∂r``), 1: along columns.
    valid : array_like of bool, shape (H, W), optional
        Pixels to use (default: all pixels whose channels are all finite).

    Returns
    -------
    ndarray like ``image``, in value units per pixel
        Central difference ``(x[j+1] − x[j−1]) / 2`` where both neighbours are
        valid, one-sided ``x[j+1] − x[j]`` or ``x[j] − x[j−1]`` where only one
        is (image borders included), 0 where none is and at invalid pixels.
    """
    x = np.asarray(image, dtype=np.float64)
    if x.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {x.shape}")
    if axis not in (0, 1):
        raise ValueError(f"axis: expected 0 or 1, got {axis!r}")
    v = _valid_mask(x, valid)
    return _slope(np.where(v if x.ndim == 2 else v[..., None], x, 0.0), v, axis)


def _slope(xz: NDArray[np.float64], v: NDArray[np.bool_], axis: int) -> NDArray[np.float64]:
    """:func:`pixel_slope` of ``xz`` (zero at invalid pixels) with mask ``v`` (H, W)."""
    x = np.moveaxis(xz, axis, 0)
    m = np.moveaxis(v, axis, 0)
    n = x.shape[0]
    prev_ok = np.zeros_like(m)
    next_ok = np.zeros_like(m)
    prev_ok[1:] = m[:-1]
    next_ok[:-1] = m[1:]
    prev_ok &= m
    next_ok &= m
    xp = np.zeros_like(x)
    xn = np.zeros_like(x)
    if n > 1:
        xp[1:] = x[:-1]
        xn[:-1] = x[1:]
    if x.ndim == 3:
        prev_ok, next_ok = prev_ok[..., None], next_ok[..., None]
    s = np.where(prev_ok & next_ok, (xn - xp) / 2,
                 np.where(next_ok, xn - x, np.where(prev_ok, x - xp, 0.0)))
    return np.moveaxis(s, 0, axis)


def _valid_mask(x: NDArray[np.float64], valid: ArrayLike | None) -> NDArray[np.bool_]:
    H, W = x.shape[:2]
    finite = np.isfinite(x) if x.ndim == 2 else finite_pixels(x)
    if valid is None:
        return finite
    v = np.asarray(valid, dtype=bool)
    if v.shape != (H, W):
        raise ValueError(f"valid: expected shape {(H, W)}, got {v.shape}")
    return v & finite


def _sandwich(br: _Band, x: NDArray[np.float64], bc: _Band) -> NDArray[np.float64]:
    """``W_r x W_cᵀ`` (per channel) for banded ``W_r``, ``W_c``: (H', W'[, C]).

    Along the rows, then along the columns; each far value is the sum of its few non-zero
    products left to right (equal to the dense product up to rounding: bitwise where the
    products are exact, e.g. the weights 1 and ½ of the ratios 2 and 1.5; within an ulp or
    so otherwise, where a BLAS matrix product may fuse the multiply-adds).
    """
    y = br.apply(x)                                        # (H', W[, C])
    y = np.ascontiguousarray(np.swapaxes(y, 0, 1))         # (W, H'[, C])
    return np.swapaxes(bc.apply(y), 0, 1)                  # (H', W'[, C])


def _box_integral(xz: NDArray[np.float64], v: NDArray[np.bool_], k: float) -> NDArray[np.float64]:
    """Integral of the piecewise-constant image over each far footprint: ``W_r X W_cᵀ``."""
    return _sandwich(_band(xz.shape[0], k, "area"), xz, _band(xz.shape[1], k, "area"))


def _linear_integral(xz: NDArray[np.float64], v: NDArray[np.bool_], k: float) -> NDArray[np.float64]:
    """Integral of the piecewise-linear image (with mixed term) over each far footprint:
    ``W_r X W_cᵀ + M_r S_r W_cᵀ + W_r S_c M_cᵀ + M_r S_rc M_cᵀ``."""
    H, W = xz.shape[:2]
    wr, wc = _band(H, k, "area"), _band(W, k, "area")
    mr, mc = _band(H, k, "moment"), _band(W, k, "moment")
    sr = _slope(xz, v, 0)
    sc = _slope(xz, v, 1)
    # mixed slope ∂²/∂r∂c: the two orders agree without a mask; their mean keeps transposition symmetry
    src = (_slope(sr, v, 1) + _slope(sc, v, 0)) / 2
    out = _sandwich(wr, xz, wc)
    if mr.any:
        out = out + _sandwich(mr, sr, wc)
    if mc.any:
        out = out + _sandwich(wr, sc, mc)
    if mr.any and mc.any:
        out = out + _sandwich(mr, src, mc)
    return out


#: Near-pixel reconstructions for :func:`area_average`: name -> function
#: ``(image zeroed at invalid pixels (H, W[, C]), valid (H, W), k) -> integral over
#: each far footprint (H', W'[, C])`` in value × near px².
METHODS: dict[str, Callable[[NDArray[np.float64], NDArray[np.bool_], float], NDArray[np.float64]]] = {
    "box": _box_integral,
    "linear": _linear_integral,
}


def check_method(method: str, name: str = "method") -> str:
    """``method`` if it names an entry of :data:`METHODS`, else ValueError listing them."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"{name}: expected one of {sorted(METHODS)}, got {method!r}")
    return method


def area_average(image: ArrayLike, ratio: float, valid: ArrayLike | None = None,
                 min_coverage: float = 0.5, *, method: str = "box"
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Masked area average of an image over the far pixels' footprints.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
        Near-resolution values (footprint means of the near pixels).
        Non-finite values (in any channel) mark the pixel invalid, like
        ``valid = False``.
    ratio : float
        ``k ≥ 1``.
    valid : array_like of bool, shape (H, W), optional
        Near pixels to use (default: all finite ones).
    min_coverage : float in [0, 1]
        Far pixels whose valid-area fraction (valid near area / k²) is below
        this are NaN.
    method : {"box", "linear"}
        Reconstruction inside a near pixel (module doc, :data:`METHODS`):
        uniform (default) or linear with neighbour slopes.

    Returns
    -------
    averaged : ndarray, shape (H', W') or (H', W', C)
        ``H' = floor(H / k)``, ``W' = floor(W / k)``: the mean of the
        reconstruction over the valid part of each footprint; for ``"box"``
        ``(W_r (v·X) W_cᵀ) / (W_r v W_cᵀ)``.
    coverage : ndarray, shape (H', W')
        Valid-area fraction in [0, 1].

    Examples
    --------
    At ratio 2 each far pixel is the mean of 2 × 2 near pixels; at 1.5 the
    near pixels are weighted by their overlap (far pixel 0 covers near
    ``[0, 1.5)``: weights 1 and ½ per axis):

    >>> import numpy as np
    >>> from pbrtex import resample
    >>> avg, coverage = resample.area_average(np.arange(16.0).reshape(4, 4), 2)
    >>> avg.tolist(), coverage.tolist()
    ([[2.5, 4.5], [10.5, 12.5]], [[1.0, 1.0], [1.0, 1.0]])
    >>> avg, _ = resample.area_average(np.arange(9.0).reshape(3, 3), 1.5)
    >>> avg.round(6).tolist()
    [[1.333333, 2.666667], [5.333333, 6.666667]]
    """
    k = check_ratio(ratio)
    check_method(method)
    x = np.asarray(image, dtype=np.float64)
    if x.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {x.shape}")
    if not 0.0 <= float(min_coverage) <= 1.0:
        raise ValueError(f"min_coverage: expected a value in [0, 1], got {min_coverage!r}")
    H, W = x.shape[:2]
    v = _valid_mask(x, valid)
    xz = np.where(v if x.ndim == 2 else v[..., None], x, 0.0)
    den = _sandwich(_band(H, k, "area"), v.astype(np.float64), _band(W, k, "area"))
    num = METHODS[method](xz, v, k)
    coverage = den / (k * k)
    keep = (coverage >= min_coverage - 1e-12) & (den > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / (den if x.ndim == 2 else den[..., None])
    out[~keep] = np.nan
    return out, np.clip(coverage, 0.0, 1.0)
