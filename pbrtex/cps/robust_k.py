"""Robust photometric stereo for any K ≥ 4 lights (docs/DESIGN.md §4), the ``robust_k`` entry of
:data:`pbrtex.registry.CPS_METHODS`.

A per-pixel trimmed least-squares fit of the grey images ``g_k = L_k · b̄``: the images that the data
show to be shadowed (darker than the fit of the others) or highlighted (brighter) are left out one at a
time until the rest agree, and the normal and albedo are the least-squares solution of what is left
(:func:`pbrtex.cps.core.make_result`).  Per pixel:

1. **flags** as ``barsky_petrou``: image k is *dark* where ``g_k < dark · median_j g_j`` or
   ``g_k ≤ min_signal · G`` (``G`` the white level), *saturated* where a channel is ``≥ saturated``
   or ``saturated_mask`` says so; flagged images are left out (fewer than 3 left:
   :attr:`Reason.MULTIPLE`);
2. **trimming**.  For K > 4 it starts from a consensus: of the fits on 3 usable images (every
   well-conditioned subset, at most :data:`MAX_TRIPLETS` of them), the one that most images agree
   with (within ``max(significance · √2 σ_k, residual · |b̄|)``) gives the images in use (an image
   dark only relative to the median may take part), so that several outliers of one sign (a
   highlight spread over neighbouring lights) cannot swamp the first fit.  Then, while at least 4
   images are in use: the fit on the images in use U gives, for each
   k in U, the *deletion residual* ``d_k = g_k − ĝ_k⁽⁻ᵏ⁾`` (the observation minus its prediction by
   the fit on U without k: ``e_k / (1 − h_k)`` with the residual ``e_k`` and leverage ``h_k`` of the
   fit on U).  It is *significant* where ``|d_k| > max(significance · σ_k, residual · |b̄|)``, with
   ``σ_k² = var(g_k) / (1 − h_k)`` from the noise model ``var(I_c) = a I_c + b`` (``noise``;
   ``"estimate"``: :func:`pbrtex.cps.noise.estimate_noise`) and ``|b̄|`` the pixel's grey albedo
   (image units).  None significant: done.  Otherwise, with 5 or more images in use, the one with the
   largest ``|d_k| / threshold`` is left out (``d_k < 0``: a shadow, ``> 0``: a highlight) and the fit
   repeated.  With exactly 4 in use every ``|d_k|/σ_k`` is the same (the 4-source ambiguity: one
   residual, four suspects), so the culprit is chosen by the cues instead: a *shadow* of k (``d_k <
   0``, ``ĝ_k > 0``) with the smallest ``g_k / ĝ_k`` — the darkest image relative to its prediction,
   which for a cast shadow on one facet is always the shadowed image and not its opposite — or a
   *highlight* (``d_k > 0``, the fit without k within ``highlight_angle`` of k's half-vector; the one
   nearest it), which is preferred unless a shadow explanation has a deeply dark image (step 4)
   within ``max(support, 1)`` pixels; no explanation: :attr:`Reason.AMBIGUOUS`;
3. **re-admission**: a dark-flagged image, or one the consensus left out, that the final fit of at
   least 4 images (of 3 images for K = 4) predicts within the threshold of step 2 is used again (a
   dark but lit image at grazing light); the consensus' others are shadows or highlights by the sign
   of their residual;
4. **neighbourhood**: a fit on exactly 3 images cannot be checked; it is :attr:`Reason.SUSPECT` where
   one of its images is deeply dark (``g_j < deep · median``) within ``support`` pixels (a shadow
   boundary of that light runs next to the pixel, so the pixel is likely shadowed in part by it too).
   0 disables the test.

Codes (:class:`Reason`): 0 all images used; ``10·reason + k`` with one image k ≤ 9 left out (1k dark,
2k saturated, 3k shadow, 4k highlight found by the residual); :attr:`Reason.SUBSET` (100) several
images left out, or one with an index above 9; 50 fewer than 3 images left; 80 ambiguous; 90 suspect;
60 not physical.  :func:`fit_inliers` also returns which images each pixel used.

The defaults were chosen on the tuning scenes of ``experiments/cps_blobs.py`` (docs/DESIGN.md §4).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from ..registry import register_cps
from .core import (DEFAULT_DARK, DEFAULT_MIN_SIGNAL, DEFAULT_SATURATED, CPSResult, Reason, dark_flags, make_result,
                   relative_residual, saturation_flags, white_level)
from .four_source import DEFAULT_HIGHLIGHT_ANGLE
from .noise import noise_params

__all__ = [
    "solve_robust_k",
    "fit_inliers",
    "InlierFit",
    "DEFAULT_K_RESIDUAL",
    "DEFAULT_K_SIGNIFICANCE",
    "DEFAULT_K_SUPPORT",
    "DEFAULT_K_DEEP",
    "MAX_K_SUPPORT",
]

#: ``robust_k``: relative floor of a significant deletion residual, as a fraction of the pixel's grey albedo
#: ``|b̄|`` (for the symmetric 4-light rig at 55° this is about ``residual / 3.3`` of ``robust``'s ``|r|/Σg``).
DEFAULT_K_RESIDUAL = 0.01
#: ``robust_k``: a deletion residual is significant beyond this many standard deviations of the noise model.
DEFAULT_K_SIGNIFICANCE = 3.0
#: ``robust_k``: radius (pixels) of the neighbourhood test of the fits on 3 images (0 disables it).
DEFAULT_K_SUPPORT = 1
#: ``robust_k``: a neighbour whose image j is below this fraction of its median image shows a shadow of light j.
DEFAULT_K_DEEP = 0.35
#: The largest ``support`` accepted.
MAX_K_SUPPORT = 10

_VIEW = np.array([0.0, 0.0, 1.0])
#: Relative determinant below which a pixel's normal matrix ``Σ L Lᵀ`` over its images counts as singular.
_SINGULAR = 1e-9
#: Why an image is left out (internal codes of :attr:`InlierFit.why`).
_USED, _DARK, _SAT, _SHADOW, _HIGH, _OUT = 0, 1, 2, 3, 4, 5
#: Most 3-light subsets tried by the consensus start (all of them up to K = 9; a fixed sample beyond: on the
#: 16-light blob scenes of experiments/cps_blobs.py 100 of the 560 give the same errors in a third of the time).
MAX_TRIPLETS = 100
#: Condition number above which a 3-light subset is not used by the consensus start.
_TRIPLET_COND = 20.0
_WHY_REASON = {_DARK: Reason.DARK, _SAT: Reason.SATURATED, _SHADOW: Reason.RESIDUAL_SHADOW,
               _HIGH: Reason.RESIDUAL_HIGHLIGHT}


@dataclass(frozen=True)
class InlierFit:
    """What :func:`fit_inliers` decided.

    Attributes
    ----------
    b : ndarray, shape (H, W, C, 3)
        ``b_c`` from the images used (NaN where not reconstructed).
    used : ndarray of bool, shape (K, H, W)
        The images each pixel's solution uses.
    why : ndarray of int8, shape (K, H, W)
        0 used, 1 dark flag, 2 saturated, 3 left out as a shadow, 4 as a highlight.
    reason : ndarray of int16, shape (H, W)
        :class:`Reason` of each pixel (before the physical check of :func:`pbrtex.cps.core.make_result`).
    image : ndarray of int16, shape (H, W)
        The one image left out for reasons 1–4, else −1.
    """

    b: NDArray[np.float64]
    used: NDArray[np.bool_]
    why: NDArray[np.int8]
    reason: NDArray[np.int16]
    image: NDArray[np.int16]


def _inv3(A: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Inverses of the symmetric matrices ``A`` (P, 3, 3) by the adjugate, and which are regular."""
    c00 = A[:, 1, 1] * A[:, 2, 2] - A[:, 1, 2] * A[:, 2, 1]
    c01 = A[:, 1, 2] * A[:, 2, 0] - A[:, 1, 0] * A[:, 2, 2]
    c02 = A[:, 1, 0] * A[:, 2, 1] - A[:, 1, 1] * A[:, 2, 0]
    det = A[:, 0, 0] * c00 + A[:, 0, 1] * c01 + A[:, 0, 2] * c02
    adj = np.empty_like(A)
    adj[:, 0, 0] = c00
    adj[:, 1, 0] = c01
    adj[:, 2, 0] = c02
    adj[:, 0, 1] = A[:, 0, 2] * A[:, 2, 1] - A[:, 0, 1] * A[:, 2, 2]
    adj[:, 1, 1] = A[:, 0, 0] * A[:, 2, 2] - A[:, 0, 2] * A[:, 2, 0]
    adj[:, 2, 1] = A[:, 0, 1] * A[:, 2, 0] - A[:, 0, 0] * A[:, 2, 1]
    adj[:, 0, 2] = A[:, 0, 1] * A[:, 1, 2] - A[:, 0, 2] * A[:, 1, 1]
    adj[:, 1, 2] = A[:, 0, 2] * A[:, 1, 0] - A[:, 0, 0] * A[:, 1, 2]
    adj[:, 2, 2] = A[:, 0, 0] * A[:, 1, 1] - A[:, 0, 1] * A[:, 1, 0]
    scale = np.einsum("pii->p", A) ** 3
    ok = np.abs(det) > _SINGULAR * np.maximum(scale, 1e-300)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = adj / np.where(ok, det, 1.0)[:, None, None]
    return inv, ok


def _fit(S: NDArray[np.float64], u: NDArray[np.bool_], y: NDArray[np.float64]
         ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Least squares of ``y`` (K, P, C) on the images ``u`` (K, P): ``b`` (P, C, 3), ``(Σ_u L Lᵀ)⁻¹`` (P, 3, 3),
    regular (P,)."""
    w = u.astype(np.float64)
    A = np.einsum("kp,kx,ky->pxy", w, S, S, optimize=True)
    inv, ok = _inv3(A)
    rhs = np.einsum("kp,kx,kpc->pcx", w, S, y, optimize=True)
    return np.einsum("pxy,pcy->pcx", inv, rhs, optimize=True), inv, ok


def _triplets(S: NDArray[np.float64]) -> NDArray[np.intp]:
    """The 3-light subsets of the consensus start: every well-conditioned one, or :data:`MAX_TRIPLETS` of them
    drawn with a fixed seed (so the result is deterministic) when there are more."""
    K = S.shape[0]
    idx = np.array(list(itertools.combinations(range(K), 3)), np.intp)
    cond = np.linalg.cond(S[idx])
    idx = idx[cond < _TRIPLET_COND]
    if len(idx) > MAX_TRIPLETS:
        idx = idx[np.sort(np.random.default_rng(0).choice(len(idx), MAX_TRIPLETS, replace=False))]
    return idx


def _consensus(S: NDArray[np.float64], g: NDArray[np.float64], u: NDArray[np.bool_], var_g: NDArray[np.float64],
               significance: float, residual: float) -> NDArray[np.bool_]:
    """Per pixel, the images (K, n) within the threshold of the 3-light fit that most images agree with (ties:
    the smallest sum of squared residuals of the agreeing images), among the fits on usable images ``u``."""
    K, n = g.shape
    best = np.full(n, -1)
    best_ss = np.full(n, np.inf)
    inl = u.copy()
    noise_thr = significance * np.sqrt(2.0 * var_g)                      # (K, n): the same for every subset
    for t in _triplets(S):
        ok = u[t[0]] & u[t[1]] & u[t[2]]
        if not ok.any():
            continue
        B = np.linalg.inv(S[t]) @ g[t]                                   # (3, n)
        e = np.abs(g - S @ B)
        thr = np.maximum(noise_thr, (residual * np.sqrt(np.einsum("xn,xn->n", B, B)))[None])
        agree = u & (e <= thr)
        count = np.where(ok, agree.sum(axis=0), -1)
        ss = np.einsum("kn,kn->n", np.where(agree, e, 0.0), e)
        better = (count > best) | ((count == best) & (ss < best_ss))
        best = np.where(better, count, best)
        best_ss = np.where(better, ss, best_ss)
        inl[:, better] = agree[:, better]
    inl[:, best < 3] = u[:, best < 3]
    return inl


def _check_options(dark: float, min_signal: float, saturated: float, residual: float, significance: float,
                   support: Any, deep: float, highlight_angle: float) -> None:
    for name, val, lo, hi in (("dark", dark, 0.0, 1.0), ("min_signal", min_signal, 0.0, 1.0),
                              ("residual", residual, 0.0, np.inf), ("deep", deep, 0.0, 1.0),
                              ("highlight_angle", highlight_angle, 0.0, np.pi / 2)):
        if not lo <= val <= hi:  # also rejects NaN
            raise ValueError(f"{name}: expected a value in [{lo}, {hi}], got {val}")
    if not (np.isfinite(significance) and significance >= 0):
        raise ValueError(f"significance: expected a finite number >= 0, got {significance}")
    if np.isnan(saturated):
        raise ValueError("saturated: must be a number (np.inf disables the flag)")
    if isinstance(support, bool) or not isinstance(support, (int, np.integer)) or not 0 <= support <= MAX_K_SUPPORT:
        raise ValueError(f"support: expected an integer radius in 0..{MAX_K_SUPPORT}, got {support!r}")


def fit_inliers(I: NDArray[np.float64], S: NDArray[np.float64], *,
                dark: float = DEFAULT_DARK,
                min_signal: float = DEFAULT_MIN_SIGNAL,
                saturated: float = DEFAULT_SATURATED,
                residual: float = DEFAULT_K_RESIDUAL,
                noise: Any = None,
                significance: float = DEFAULT_K_SIGNIFICANCE,
                support: int = DEFAULT_K_SUPPORT,
                deep: float = DEFAULT_K_DEEP,
                highlight_angle: float = DEFAULT_HIGHLIGHT_ANGLE,
                white: float | None = None,
                saturated_mask: NDArray[np.bool_] | None = None,
                inside: NDArray[np.bool_] | None = None) -> InlierFit:
    """The decisions of ``robust_k`` (module docstring), with the images each pixel uses.

    Parameters
    ----------
    I : ndarray, shape (K, H, W, C)
        Linear images, K ≥ 4 (0 outside ``inside``).
    S : ndarray, shape (K, 3)
        Unit light vectors of rank 3.
    dark, min_signal, saturated, residual, noise, significance, support, deep, highlight_angle
        The options of :func:`solve_robust_k` (``noise`` None or ``(a, b)``).
    white : float, optional
        White level (:func:`pbrtex.cps.core.white_level`); None: of ``I`` inside ``inside``.
    saturated_mask : ndarray of bool, shape (K, H, W), optional
        Pixel-images known to be saturated.
    inside : ndarray of bool, shape (H, W), optional
        The pixels solved (None: all); the others give no neighbourhood evidence.

    Returns
    -------
    InlierFit
    """
    K, H, W, C = I.shape
    if K < 4:
        raise ValueError(f"lights: method 'robust_k' needs at least 4 lights, got {K}")
    if np.linalg.matrix_rank(S, tol=1e-8) < 3:
        raise ValueError("lights: the light vectors are coplanar (rank < 3); photometric stereo is undetermined")
    _check_options(dark, min_signal, saturated, residual, significance, support, deep, highlight_angle)
    a, bn = noise_params(noise)
    inside = np.ones((H, W), bool) if inside is None else np.asarray(inside, bool)
    if white is None:
        white = white_level(I, inside)
    P = H * W
    y = I.reshape(K, P, C)
    g = y.mean(axis=-1)                                   # (K, P)
    dark_flag = dark_flags(g, dark, min_signal, white)
    sat_flag = saturation_flags(y, saturated)
    if saturated_mask is not None:
        sat_flag |= np.asarray(saturated_mask, bool).reshape(K, P)
    why = np.where(sat_flag, _SAT, np.where(dark_flag, _DARK, _USED)).astype(np.int8)
    var_g = (a * np.maximum(g, 0.0) + bn) / 3.0           # var of the grey value, per image
    half = S + _VIEW
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    cos_hl = np.cos(highlight_angle)
    med = np.median(g, axis=0)
    deep_dark = ((g < deep * med[None]) | (g <= min_signal * max(float(white), 0.0))) & inside.reshape(P)
    size = 2 * max(support, 1) + 1
    near_deep = np.stack([ndimage.maximum_filter(deep_dark[k].reshape(H, W), size=size, mode="constant", cval=False)
                          for k in range(K)]).reshape(K, P)
    # status: 0 being trimmed, 1 done, 2 ambiguous
    status = np.where(inside.reshape(P), 0, 1).astype(np.int8)

    def deletion(u: NDArray[np.bool_], sel: NDArray[np.intp]):
        """Deletion residuals d (K, n), their thresholds t (K, n), the grey fit b̄ (n, 3) and (Σ L Lᵀ)⁻¹ of the
        pixels ``sel`` using the images ``u`` (K, n)."""
        bg, inv, ok = _fit(S, u, g[:, sel, None])
        bg = bg[:, 0]
        h = np.einsum("kx,pxy,ky->kp", S, inv, S, optimize=True)
        e = g[:, sel] - S @ bg.T
        with np.errstate(divide="ignore", invalid="ignore"):
            one_h = np.where(u & (h < 1 - 1e-9), 1.0 - h, np.nan)
            d = e / one_h
            sig = np.sqrt(var_g[:, sel] / one_h)
        t = np.maximum(significance * sig, residual * np.linalg.norm(bg, axis=-1)[None])
        return np.where(u, d, 0.0), t, bg, inv, ok

    if K > 4:
        # consensus start: the images agreeing with the best 3-light fit (LS on all images is swamped where
        # several images are outliers of one sign, e.g. a highlight spread over neighbouring lights)
        # (an image dark only relative to the median may take part: with many lights it is often a lit one)
        act = np.flatnonzero(status == 0)
        if act.size:
            floor = g[:, act] <= min_signal * max(float(white), 0.0)
            usable = (why[:, act] == _USED) | ((why[:, act] == _DARK) & ~floor)
            inl = _consensus(S, g[:, act], usable, var_g[:, act], significance, residual)
            why[:, act] = np.where(usable & inl, _USED, np.where(usable, _OUT, why[:, act]))

    for _ in range(K - 3):
        n_used = (why == _USED).sum(axis=0)
        act = (status == 0) & (n_used >= 4)
        status[(status == 0) & (n_used < 4)] = 1
        if not act.any():
            break
        sel = np.flatnonzero(act)
        u = why[:, sel] == _USED
        d, t, bg, inv, ok = deletion(u, sel)
        with np.errstate(invalid="ignore"):
            score = np.where(u & (t > 0), np.abs(d) / np.where(t > 0, t, 1.0), np.where(u & (d != 0), np.inf, 0.0))
        score = np.nan_to_num(score, nan=0.0)
        significant = ok & (score.max(axis=0) > 1.0)
        status[sel[~significant]] = 1
        many = significant & (u.sum(axis=0) >= 5)
        if many.any():
            k = np.argmax(score[:, many], axis=0)
            cols = sel[many]
            why[k, cols] = np.where(d[k, np.flatnonzero(many)] < 0, _SHADOW, _HIGH)
        four = significant & (u.sum(axis=0) == 4)
        if four.any():
            f = np.flatnonzero(four)
            # the fit without k: b⁽⁻ᵏ⁾ = b̄ − (Σ L Lᵀ)⁻¹ L_k d_k (rank-one downdate), its prediction ĝ_k = g_k − d_k
            pred = g[:, sel[f]] - d[:, f]
            b_wo = bg[f][None] - np.einsum("pxy,ky->kpx", inv[f], S, optimize=True) * d[:, f, None]
            nz = b_wo[..., 2] > 0
            with np.errstate(divide="ignore", invalid="ignore"):
                cos_h = np.einsum("kpx,kx->kp", b_wo, half) / np.linalg.norm(b_wo, axis=-1)
                ratio = g[:, sel[f]] / pred
            uf = u[:, f]
            shadow = uf & nz & (d[:, f] < 0) & (pred > 0)
            high = uf & nz & (d[:, f] > 0) & (pred > 0) & (cos_h >= cos_hl)
            k_s = np.argmin(np.where(shadow, ratio, np.inf), axis=0)
            k_h = np.argmax(np.where(high, cos_h, -np.inf), axis=0)
            has_s, has_h = shadow.any(axis=0), high.any(axis=0)
            cols = sel[f]
            # a highlight unless a shadow explanation has a deeply dark image next to the pixel
            hh = has_h & ~(shadow & near_deep[:, cols]).any(axis=0)
            ss = has_s & ~hh
            why[k_s[ss], cols[ss]] = _SHADOW
            why[k_h[hh], cols[hh]] = _HIGH
            status[cols[~has_s & ~has_h]] = 2
            status[cols] = np.where(has_s | has_h, 1, status[cols])

    # re-admission of flagged (not saturated) images the final fit predicts
    used = why == _USED
    n_used = used.sum(axis=0)
    fitted = (status != 2) & (n_used >= 3)
    flagged_dark = (why == _DARK) | (why == _OUT)
    cand = fitted & flagged_dark.any(axis=0) & ((n_used >= 4) | (K == 4))
    if cand.any():
        sel = np.flatnonzero(cand)
        u = used[:, sel]
        bg, inv, ok = _fit(S, u, g[:, sel, None])
        bg = bg[:, 0]
        h = np.einsum("kx,pxy,ky->kp", S, inv, S, optimize=True)
        e = g[:, sel] - S @ bg.T
        sig = np.sqrt(var_g[:, sel] * (1.0 + h))
        t = np.maximum(significance * sig, residual * np.linalg.norm(bg, axis=-1)[None])
        back = flagged_dark[:, sel] & ok[None] & (np.abs(e) <= t)
        why[:, sel] = np.where(back, _USED, why[:, sel])
        # images left out by the consensus start and not taken back: a shadow or a highlight by their sign
        rest = why[:, sel] == _OUT
        why[:, sel] = np.where(rest, np.where(e < 0, _SHADOW, _HIGH), why[:, sel])
        used = why == _USED
        n_used = used.sum(axis=0)

    why[why == _OUT] = _SHADOW  # (only where the pixel was not fitted: no solution uses them)
    # reasons
    reason = np.full(P, Reason.OK, np.int16)
    image = np.full(P, -1, np.int16)
    n_out = K - n_used
    k_out = np.argmax(~used, axis=0)
    one = n_out == 1
    one_why = why[k_out, np.arange(P)]
    for w_, r_ in _WHY_REASON.items():
        m = one & (one_why == w_) & (k_out <= 9)
        reason[m] = r_
        image[m] = k_out[m]
    reason[(n_out >= 2) | (one & (k_out > 9))] = Reason.SUBSET
    reason[n_used < 3] = Reason.MULTIPLE
    reason[status == 2] = Reason.AMBIGUOUS
    image[(reason == Reason.MULTIPLE) | (reason == Reason.AMBIGUOUS)] = -1
    # neighbourhood test of the fits on exactly 3 images
    if support > 0:
        near = near_deep
        three = (n_used == 3) & np.isin(reason, np.array([Reason.OK, Reason.DARK, Reason.SATURATED,
                                                          Reason.RESIDUAL_SHADOW, Reason.RESIDUAL_HIGHLIGHT,
                                                          Reason.SUBSET]))
        sus = three & (near & used).any(axis=0)
        reason[sus] = Reason.SUSPECT
        image[sus] = -1
    reason[~inside.reshape(P)] = Reason.MASKED
    ok_px = np.isin(reason, np.array([Reason.OK, Reason.DARK, Reason.SATURATED, Reason.RESIDUAL_SHADOW,
                                      Reason.RESIDUAL_HIGHLIGHT, Reason.SUBSET]))
    b = np.full((P, C, 3), np.nan)
    if ok_px.any():
        sel = np.flatnonzero(ok_px)
        bs, _, okf = _fit(S, used[:, sel], y[:, sel])
        bs[~okf] = np.nan
        b[sel] = bs
    return InlierFit(b=b.reshape(H, W, C, 3), used=used.reshape(K, H, W), why=why.reshape(K, H, W),
                     reason=reason.reshape(H, W), image=image.reshape(H, W))


def solve_robust_k(I: NDArray[np.float64], S: NDArray[np.float64], *,
                   dark: float = DEFAULT_DARK,
                   min_signal: float = DEFAULT_MIN_SIGNAL,
                   saturated: float = DEFAULT_SATURATED,
                   residual: float = DEFAULT_K_RESIDUAL,
                   noise: Any = "estimate",
                   significance: float = DEFAULT_K_SIGNIFICANCE,
                   support: int = DEFAULT_K_SUPPORT,
                   deep: float = DEFAULT_K_DEEP,
                   highlight_angle: float = DEFAULT_HIGHLIGHT_ANGLE,
                   white: float | None = None,
                   saturated_mask: NDArray[np.bool_] | None = None,
                   inside: NDArray[np.bool_] | None = None) -> CPSResult:
    """Robust photometric stereo for K ≥ 4 lights (module docstring).

    Parameters
    ----------
    I : ndarray, shape (K, H, W, 3)
        Linear RGB images (checked by :func:`pbrtex.cps.solve`; 0 outside ``inside``).
    S : ndarray, shape (K, 3)
        Unit light vectors of rank 3, K ≥ 4.
    dark, min_signal, saturated : float
        The flags of ``barsky_petrou`` (:data:`pbrtex.cps.DEFAULT_DARK`, ...).
    residual : float
        Floor of a significant deletion residual, relative to the grey albedo (:data:`DEFAULT_K_RESIDUAL`).
    noise : None, (a, b) or "estimate"
        Noise model ``var(I_c) = a I_c + b`` (:func:`pbrtex.cps.solve` replaces ``"estimate"`` by
        :func:`pbrtex.cps.noise.estimate_noise`).
    significance : float
        Standard deviations of a significant deletion residual (:data:`DEFAULT_K_SIGNIFICANCE`).
    support : int
        Radius (pixels) of the neighbourhood test of 3-image fits, 0..:data:`MAX_K_SUPPORT`
        (:data:`DEFAULT_K_SUPPORT`; 0 disables it).
    deep : float
        A neighbour's image below ``deep`` times its median shows a shadow (:data:`DEFAULT_K_DEEP`).
    highlight_angle : float
        Radians between the normal and the half-vector of a highlight explanation (4 images in use).
    white, saturated_mask, inside
        Passed by :func:`pbrtex.cps.solve` (:class:`pbrtex.registry.CPSMethod`).

    Returns
    -------
    CPSResult
        ``residual``: the relative residual of the fit on all images (as ``least_squares``).
    """
    fit = fit_inliers(I, S, dark=dark, min_signal=min_signal, saturated=saturated, residual=residual,
                      noise=noise, significance=significance, support=support, deep=deep,
                      highlight_angle=highlight_angle, white=white, saturated_mask=saturated_mask, inside=inside)
    reason = fit.reason.copy()
    reason[reason == Reason.MASKED] = Reason.MULTIPLE  # never seen by solve(): it masks these pixels itself
    return make_result(fit.b, reason, fit.image, relative_residual(I.mean(axis=-1), S), S, "robust_k")


def _halo(options: Mapping[str, Any]) -> int:
    """Rows of neighbourhood read at ``options``: the ``support`` radius."""
    support = options.get("support", DEFAULT_K_SUPPORT)
    return int(support) if isinstance(support, (int, np.integer)) and 0 <= support <= MAX_K_SUPPORT else 0


register_cps("robust_k", solve_robust_k, min_lights=4, needs_white=True, uses_saturation_mask=True,
             noise_model=True, needs_inside=True, halo=MAX_K_SUPPORT, option_halo=_halo,
             description="trimmed least squares leaving out shadowed and highlighted images; any K >= 4")
