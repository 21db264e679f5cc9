"""Registration of a prediction with a separately captured far result (thesis §6.3.3).

The thesis finds which region of the far photometric-stereo result corresponds
to a prediction by correlating the surface shape: ``p`` and ``q`` separately,
leaving out the pixels flagged as not reconstructed, and choosing the common
shift that maximises both correlations.  Here both correlations are masked
normalised cross-correlations (Padfield, "Masked object registration in the
Fourier domain", IEEE TIP 2012) computed with FFTs for every integer shift at
once, and the shift maximises their mean.

Sign convention: the shift ``(drow, dcol)`` says that ``b[r + drow, c + dcol]``
corresponds to ``a[r, c]`` — with ``a`` the (smaller) prediction and ``b`` the
far result, ``crop(b, (drow, dcol), a.shape)`` cuts out the region of ``b``
aligned with ``a``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import fft as sfft

__all__ = ["masked_ncc", "find_shift", "crop", "register_prediction"]


def _corr(fa: NDArray[np.float64], fb: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.float64]:
    """``Σ_x a(x) b(x + s)`` for all s (circular index), from rfft2 spectra."""
    return sfft.irfft2(np.conj(fa) * fb, s=shape)


def masked_ncc(a: ArrayLike, b: ArrayLike, mask_a: ArrayLike | None = None, mask_b: ArrayLike | None = None
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
    """Masked normalised cross-correlation for every integer shift.

    Parameters
    ----------
    a : array_like, shape (Ha, Wa)
        Template (e.g. the prediction).
    b : array_like, shape (Hb, Wb)
        Image searched (e.g. the far result).
    mask_a, mask_b : array_like of bool, optional
        Pixels to use (default: the finite ones; non-finite pixels are always
        left out).

    Returns
    -------
    ncc : ndarray, shape (Ha + Hb − 1, Wa + Wb − 1)
        ``ncc[i, j]`` is the Pearson correlation of ``a[r, c]`` and
        ``b[r + drow[i], c + dcol[j]]`` over the pixels valid in both
        (NaN where the overlap has fewer than 2 pixels or no variance).
    overlap : ndarray, same shape
        Number of pixels valid in both.
    drow : ndarray, shape (Ha + Hb − 1,)
        ``−(Ha − 1) … Hb − 1``.
    dcol : ndarray, shape (Wa + Wb − 1,)
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    for name, x in (("a", a), ("b", b)):
        if x.ndim != 2 or 0 in x.shape:
            raise ValueError(f"{name}: expected a non-empty 2-D array, got shape {x.shape}")
    ma = np.isfinite(a) if mask_a is None else np.asarray(mask_a, bool) & np.isfinite(a)
    mb = np.isfinite(b) if mask_b is None else np.asarray(mask_b, bool) & np.isfinite(b)
    if ma.shape != a.shape:
        raise ValueError(f"mask_a: expected shape {a.shape}, got {ma.shape}")
    if mb.shape != b.shape:
        raise ValueError(f"mask_b: expected shape {b.shape}, got {mb.shape}")
    ha, wa = a.shape
    hb, wb = b.shape
    out_shape = (ha + hb - 1, wa + wb - 1)
    fshape = (sfft.next_fast_len(out_shape[0], real=True), sfft.next_fast_len(out_shape[1], real=True))
    # centre both images (reduces cancellation; NCC is offset-invariant anyway)
    a0 = np.where(ma, a - (a[ma].mean() if ma.any() else 0.0), 0.0)
    b0 = np.where(mb, b - (b[mb].mean() if mb.any() else 0.0), 0.0)
    fma = sfft.rfft2(ma.astype(np.float64), s=fshape)
    fmb = sfft.rfft2(mb.astype(np.float64), s=fshape)
    fa = sfft.rfft2(a0, s=fshape)
    fa2 = sfft.rfft2(a0 * a0, s=fshape)
    fb = sfft.rfft2(b0, s=fshape)
    fb2 = sfft.rfft2(b0 * b0, s=fshape)
    n = np.round(_corr(fma, fmb, fshape))
    sa = _corr(fa, fmb, fshape)
    sb = _corr(fma, fb, fshape)
    saa = _corr(fa2, fmb, fshape)
    sbb = _corr(fma, fb2, fshape)
    sab = _corr(fa, fb, fshape)
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = sab - sa * sb / n
        va = saa - sa * sa / n
        vb = sbb - sb * sb / n
        scale_a = np.maximum(saa, 0) * 1e-10 + 1e-300
        scale_b = np.maximum(sbb, 0) * 1e-10 + 1e-300
        ok = (n >= 2) & (va > scale_a) & (vb > scale_b)
        ncc = np.where(ok, cov / np.sqrt(np.where(ok, va * vb, 1.0)), np.nan)
    ncc = np.clip(ncc, -1.0, 1.0)
    drow = np.arange(-(ha - 1), hb)
    dcol = np.arange(-(wa - 1), wb)
    ri = np.mod(drow, fshape[0])
    ci = np.mod(dcol, fshape[1])
    return ncc[np.ix_(ri, ci)], n[np.ix_(ri, ci)], drow, dcol


def find_shift(p_a: ArrayLike, q_a: ArrayLike, p_b: ArrayLike, q_b: ArrayLike, *,
               valid_a: ArrayLike | None = None, valid_b: ArrayLike | None = None,
               max_shift: int | tuple[int, int] | None = None, min_overlap: float = 0.5,
               subpixel: bool = False) -> tuple[Any, Any, float]:
    """Shift maximising the masked NCC of ``p`` and of ``q`` together.

    Parameters
    ----------
    p_a, q_a : array_like, shape (Ha, Wa)
        Gradient of the prediction (template).
    p_b, q_b : array_like, shape (Hb, Wb)
        Gradient of the far result (usually ``Hb ≥ Ha``, ``Wb ≥ Wa``).
    valid_a, valid_b : array_like of bool, optional
        Reconstructed pixels; non-finite ``p`` or ``q`` are left out anyway.
    max_shift : int or (int, int), optional
        Largest ``|drow|``, ``|dcol|`` searched.
    min_overlap : float in (0, 1]
        Shifts whose common valid area is below this fraction of ``a``'s
        valid pixels are not considered.
    subpixel : bool
        Refine each coordinate by a parabola through the score at the best
        integer shift and its two neighbours (then ``drow``, ``dcol`` are
        floats).

    Returns
    -------
    drow, dcol : int (float with ``subpixel``)
        ``b[r + drow, c + dcol] ≈ a[r, c]``.
    score : float
        ``(NCC_p + NCC_q) / 2`` at the shift, in [−1, 1].
    """
    arrs = [np.asarray(x, dtype=np.float64) for x in (p_a, q_a, p_b, q_b)]
    names = ("p_a", "q_a", "p_b", "q_b")
    for nm, x in zip(names, arrs):
        if x.ndim != 2 or 0 in x.shape:
            raise ValueError(f"{nm}: expected a non-empty 2-D array, got shape {x.shape}")
    if arrs[0].shape != arrs[1].shape:
        raise ValueError(f"q_a: shape {arrs[1].shape} differs from p_a {arrs[0].shape}")
    if arrs[2].shape != arrs[3].shape:
        raise ValueError(f"q_b: shape {arrs[3].shape} differs from p_b {arrs[2].shape}")
    pa, qa, pb, qb = arrs
    ma = np.isfinite(pa) & np.isfinite(qa)
    mb = np.isfinite(pb) & np.isfinite(qb)
    if valid_a is not None:
        va = np.asarray(valid_a, bool)
        if va.shape != pa.shape:
            raise ValueError(f"valid_a: expected shape {pa.shape}, got {va.shape}")
        ma &= va
    if valid_b is not None:
        vb = np.asarray(valid_b, bool)
        if vb.shape != pb.shape:
            raise ValueError(f"valid_b: expected shape {pb.shape}, got {vb.shape}")
        mb &= vb
    if not 0 < float(min_overlap) <= 1:
        raise ValueError(f"min_overlap: expected a fraction in (0, 1], got {min_overlap!r}")
    if ma.sum() < 2 or mb.sum() < 2:
        raise ValueError("valid_a/valid_b: fewer than 2 usable pixels to correlate")
    ncc_p, n, drow, dcol = masked_ncc(pa, pb, ma, mb)
    ncc_q, _, _, _ = masked_ncc(qa, qb, ma, mb)
    score = 0.5 * (ncc_p + ncc_q)
    allowed = n >= float(min_overlap) * ma.sum()
    if max_shift is not None:
        ms = np.broadcast_to(np.asarray(max_shift), (2,))
        if np.any(ms < 0) or np.any(ms != np.round(ms)):
            raise ValueError(f"max_shift: expected non-negative integers, got {max_shift!r}")
        allowed &= (np.abs(drow)[:, None] <= ms[0]) & (np.abs(dcol)[None, :] <= ms[1])
    score = np.where(allowed & np.isfinite(score), score, -np.inf)
    if not np.isfinite(score).any():
        raise ValueError("max_shift/min_overlap: no admissible shift with enough common valid pixels")
    i, j = np.unravel_index(int(np.argmax(score)), score.shape)
    best = float(score[i, j])
    if not subpixel:
        return int(drow[i]), int(dcol[j]), best

    def refine(s_m: float, s_0: float, s_p: float) -> float:
        if not (np.isfinite(s_m) and np.isfinite(s_p)):
            return 0.0
        den = s_m - 2 * s_0 + s_p
        return float(np.clip(0.5 * (s_m - s_p) / den, -0.5, 0.5)) if den < 0 else 0.0

    di = refine(score[i - 1, j] if i > 0 else -np.inf, best, score[i + 1, j] if i + 1 < score.shape[0] else -np.inf)
    dj = refine(score[i, j - 1] if j > 0 else -np.inf, best, score[i, j + 1] if j + 1 < score.shape[1] else -np.inf)
    return float(drow[i] + di), float(dcol[j] + dj), best


def crop(image: ArrayLike, shift: tuple[int, int], shape: tuple[int, int]) -> NDArray[Any]:
    """Region of ``image`` aligned with a template of ``shape`` at ``shift``.

    Parameters
    ----------
    image : array_like, shape (H, W[, C])
    shift : (int, int)
        ``(drow, dcol)`` as returned by :func:`find_shift`.
    shape : (int, int)
        Template shape ``(h, w)``.

    Returns
    -------
    ndarray, shape (h, w[, C])
        ``out[r, c] = image[r + drow, c + dcol]``; parts outside ``image``
        are NaN (False for a boolean image).
    """
    x = np.asarray(image)
    if x.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {x.shape}")
    if len(shift) != 2 or any(float(s) != int(round(float(s))) for s in shift):
        raise ValueError(f"shift: expected two integers (drow, dcol), got {shift!r}")
    if len(shape) != 2 or any(int(s) != s or s < 0 for s in shape):
        raise ValueError(f"shape: expected two non-negative integers, got {shape!r}")
    dr, dc = int(round(float(shift[0]))), int(round(float(shift[1])))
    h, w = int(shape[0]), int(shape[1])
    if x.dtype == bool:
        out = np.zeros((h, w) + x.shape[2:], bool)
    else:
        out = np.full((h, w) + x.shape[2:], np.nan, dtype=np.result_type(x.dtype, np.float32))
    r0, r1 = max(0, -dr), min(h, x.shape[0] - dr)
    c0, c1 = max(0, -dc), min(w, x.shape[1] - dc)
    if r1 > r0 and c1 > c0:
        out[r0:r1, c0:c1] = x[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
    return out


def _pqv(obj: Any, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_] | None]:
    if hasattr(obj, "p") and hasattr(obj, "q"):
        return np.asarray(obj.p), np.asarray(obj.q), (np.asarray(obj.valid) if hasattr(obj, "valid") else None)
    if isinstance(obj, (tuple, list)) and len(obj) in (2, 3):
        return np.asarray(obj[0]), np.asarray(obj[1]), (np.asarray(obj[2]) if len(obj) == 3 else None)
    raise ValueError(f"{name}: expected an object with p, q[, valid] or a tuple (p, q[, valid])")


def register_prediction(prediction: Any, far_result: Any, **options: Any) -> tuple[Any, Any, float]:
    """:func:`find_shift` between a prediction and a far CPS result.

    Parameters
    ----------
    prediction : SurfacePrediction, CPSResult or (p, q[, valid])
    far_result : CPSResult or (p, q[, valid])
    **options
        Passed to :func:`find_shift` (``max_shift``, ``min_overlap``, ``subpixel``).

    Returns
    -------
    (drow, dcol, score) with ``far[r + drow, c + dcol] ≈ prediction[r, c]``.
    """
    pa, qa, va = _pqv(prediction, "prediction")
    pb, qb, vb = _pqv(far_result, "far_result")
    return find_shift(pa, qa, pb, qb, valid_a=va, valid_b=vb, **options)
