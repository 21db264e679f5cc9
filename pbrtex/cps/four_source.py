"""The steps the 4-source methods (``barsky_petrou``, ``robust``) share (docs/DESIGN.md §4): their
option checks, the dark / saturated flags and the 3-light solutions (steps 1–2), the residual cues'
explanations of an inconsistent pixel and Barsky–Petrou's ranking of them (step 4), and the
assembly of the chosen solutions.  The method descriptions are in :mod:`pbrtex.cps.barsky_petrou`
and :mod:`pbrtex.cps.robust`.

Threshold defaults (:data:`pbrtex.cps.core.DEFAULT_DARK`, :data:`DEFAULT_RESIDUAL`) were chosen
by ``experiments/cps_thresholds.py``; see the notes next to them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .core import (Reason, VALID_REASONS, dark_flags, lstsq_b, normal_albedo, relative_residual,
                   saturation_flags, white_level)

__all__ = [
    "DEFAULT_RESIDUAL",
    "DEFAULT_HIGHLIGHT_ANGLE",
    "DEFAULT_COLOUR_ANGLE",
    "DEFAULT_SHADOW_RANK",
    "check_four_source",
    "Explanations",
    "explanations",
    "rank_explanations",
    "assemble",
    "flag_step",
]

#: Relative consistency residual ``|Σ w_k g_k| / Σ g_k`` above which the cues
#: look for a culprit.  Measured with :data:`DEFAULT_DARK` (see there): 0.08
#: gives 1.805° (0.065 → 1.814°, 0.1 → 1.801°, no residual cue → 1.863°); the
#: culprit is right for 82 % of the pixels solved as residual shadows that
#: have exactly one shadowed image.
DEFAULT_RESIDUAL = 0.08
#: Highlight window: angle (radians) between the normal and the half-vector.
DEFAULT_HIGHLIGHT_ANGLE = float(np.radians(20.0))
#: The colour cue is used where albedo and light colours differ by more than
#: this angle (radians, angle between the RGB vectors).
DEFAULT_COLOUR_ANGLE = float(np.radians(5.0))

#: How the residual cue ranks competing cast-shadow explanations: ``"facing"``
#: (smallest ``n⁽ᵏ⁾·L_k``: the facet faces away from light k the most) or
#: ``"deficit"`` (smallest ``g_k / ĝ_k``: the image darkest relative to its
#: 3-light prediction).  experiments/cps_thresholds.py finds them equal within
#: 0.003° of mean angular error at every threshold pair; "facing" is the
#: direction cue of Barsky & Petrou.
DEFAULT_SHADOW_RANK = "facing"

_VIEW = np.array([0.0, 0.0, 1.0])


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)


def check_four_source(S: NDArray[np.float64], method: str, *, dark: float, min_signal: float, saturated: float,
                      residual: float, highlight_angle: float, light_colour: ArrayLike, colour_angle: float,
                      shadow_rank: str) -> tuple[NDArray[np.float64], list[list[int]]]:
    """Validate the options the 4-source methods share; returns the unit light colour and the 3-light subsets."""
    if shadow_rank not in ("facing", "deficit"):
        raise ValueError(f"shadow_rank: expected 'facing' or 'deficit', got {shadow_rank!r}")
    if S.shape[0] != 4:
        raise ValueError(f"lights: method {method!r} needs exactly 4 lights, got {S.shape[0]} (use 'least_squares')")
    for name, val, lo, hi in (("dark", dark, 0.0, 1.0), ("min_signal", min_signal, 0.0, 1.0),
                              ("residual", residual, 0.0, np.inf),
                              ("highlight_angle", highlight_angle, 0.0, np.pi / 2),
                              ("colour_angle", colour_angle, 0.0, np.pi / 2)):
        if not lo <= val <= hi:  # also rejects NaN
            raise ValueError(f"{name}: expected a value in [{lo}, {hi}], got {val}")
    if np.isnan(saturated):
        raise ValueError("saturated: must be a number (np.inf disables the flag)")
    lc = np.asarray(light_colour, dtype=np.float64)
    if lc.shape != (3,) or not np.all(np.isfinite(lc)) or np.any(lc < 0) or not np.any(lc > 0):
        raise ValueError(f"light_colour: expected 3 non-negative RGB values, not all 0, got {light_colour}")
    lc = lc / np.linalg.norm(lc)
    subsets = [[j for j in range(4) if j != k] for k in range(4)]
    for idx in subsets:
        if np.linalg.cond(S[idx]) > 1e8:
            raise ValueError(f"lights: lights {idx} are linearly dependent; {method} needs every 3 of 4 independent")
    return lc, subsets



@dataclass(frozen=True)
class Explanations:
    """The residual cues' per-candidate tests (:mod:`pbrtex.cps.barsky_petrou`, step 4), each ``(4, H, W)``:
    leaving out image k."""

    cast: NDArray[np.bool_]        # physical, darker than predicted, colour not contradicting
    attached: NDArray[np.bool_]    # physical, light k behind the facet
    highlight: NDArray[np.bool_]   # physical, brighter, inside the highlight window, colour not contradicting
    cos_l: NDArray[np.float64]     # n⁽ᵏ⁾·L_k
    cos_half: NDArray[np.float64]  # n⁽ᵏ⁾·H_k
    ratio: NDArray[np.float64]     # g_k / ĝ_k
    informative: NDArray[np.bool_]  # the colour cue can tell albedo from light colour


def explanations(I: NDArray[np.float64], g: NDArray[np.float64], S: NDArray[np.float64],
                 b3: list[NDArray[np.float64]], cue: NDArray[np.bool_], highlight_angle: float,
                 lc: NDArray[np.float64], colour_angle: float) -> Explanations:
    """The explanations of the pixels ``cue`` (H, W) by leaving out each image in turn (module docstring of
    :mod:`pbrtex.cps.barsky_petrou`, step 4), from the images ``I`` (4, H, W, C), their grey values ``g``
    (4, H, W), the lights ``S`` and the 3-light solutions ``b3`` (``b3[k]`` without image k, each
    (H, W, C, 3)); ``lc`` the unit light colour."""
    cos_h = np.cos(highlight_angle)
    cos_c = np.cos(colour_angle)
    out: dict[str, list[NDArray[Any]]] = {f: [] for f in Explanations.__dataclass_fields__}
    for k in range(4):
        bk = b3[k]
        n, alb, phys = normal_albedo(bk)
        Lk = S[k]
        pred_c = bk @ Lk                      # (H, W, C)
        pred = pred_c.mean(axis=-1)
        obs = g[k]
        e = I[k] - pred_c                     # excess colour
        cos_l = n @ Lk
        half = _unit(Lk + _VIEW)
        cos_half = n @ half
        # colour cue: e = α ρ̂ + β l̂
        rho_hat = _unit(np.where(np.isfinite(alb), np.maximum(alb, 0.0), 0.0))
        informative = (rho_hat @ lc) < cos_c
        m12 = rho_hat @ lc
        det = 1.0 - m12 ** 2
        er = np.einsum("hwc,hwc->hw", e, rho_hat)
        el = e @ lc
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = np.where(informative, (er - m12 * el) / np.where(informative, det, 1.0), 0.0)
            beta = np.where(informative, (el - m12 * er) / np.where(informative, det, 1.0), 0.0)
            ratio = obs / pred
        albedo_col = ~informative | (np.abs(alpha) > np.abs(beta))
        light_col = ~informative | (beta > np.abs(alpha))
        out["cast"].append(cue & phys & (obs < pred) & (pred > 0) & albedo_col)
        out["attached"].append(cue & phys & (pred <= 0) & albedo_col)
        out["highlight"].append(cue & phys & (obs > pred) & (pred > 0) & (cos_half >= cos_h) & light_col)
        out["cos_l"].append(cos_l)
        out["cos_half"].append(cos_half)
        out["ratio"].append(ratio)
        out["informative"].append(informative)
    return Explanations(**{f: np.stack(v) for f, v in out.items()})


def rank_explanations(ex: Explanations, shadow_rank: str) -> tuple[NDArray[np.int16], NDArray[np.int16],
                                                                    NDArray[np.bool_]]:
    """Barsky–Petrou's choice among the explanations: best shadow image, best highlight image (−1: none) and
    whether that highlight has an informative colour cue."""
    cast_score = ex.cos_l if shadow_rank == "facing" else ex.ratio
    # attached-shadow explanations rank after every cast-shadow one
    s_score = np.where(ex.cast, cast_score, np.where(ex.attached, 10.0 + ex.cos_l, np.inf))
    h_score = np.where(ex.highlight, -ex.cos_half, np.inf)
    k_s = np.where(np.isfinite(s_score).any(axis=0), np.argmin(s_score, axis=0), -1).astype(np.int16)
    k_h = np.where(np.isfinite(h_score).any(axis=0), np.argmin(h_score, axis=0), -1).astype(np.int16)
    colour_h = np.take_along_axis(ex.informative, np.maximum(k_h, 0)[None].astype(np.intp), axis=0)[0] & (k_h >= 0)
    return k_s, k_h, colour_h


def assemble(b_all: NDArray[np.float64], b3: list[NDArray[np.float64]], reason: NDArray[np.int16],
             image: NDArray[np.int16]) -> NDArray[np.float64]:
    """b from the chosen image subsets; NaN where the pixel is not reconstructed."""
    b = b_all.copy()
    for k in range(4):
        sel = image == k
        b[sel] = b3[k][sel]
    b[~np.isin(reason, np.array(VALID_REASONS))] = np.nan
    return b


def flag_step(I: NDArray[np.float64], S: NDArray[np.float64], subsets: list[list[int]], dark: float,
              min_signal: float, saturated: float, white: float | None, inside: NDArray[np.bool_] | None,
              saturated_mask: NDArray[np.bool_] | None = None
              ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.bool_], NDArray[np.float64],
                         NDArray[np.float64], list[NDArray[np.float64]], NDArray[np.int16], NDArray[np.int16]]:
    """Steps 1–2 of the 4-source methods: grey images, dark flags, all flags, relative residual, the
    4-light and the four 3-light solutions, and the reasons / rejected images they decide
    (MULTIPLE, DARK, SATURATED; OK elsewhere).  ``inside``: the pixels solved (None: all);
    ``saturated_mask`` (K, H, W): pixel-images known to be saturated, OR-ed with the saturation test."""
    g = I.mean(axis=-1)  # (K, H, W)
    if white is None:
        white = white_level(I, inside)
    dark_flag = dark_flags(g, dark, min_signal, white)
    if inside is not None:
        dark_flag &= inside
    sat_flag = saturation_flags(I, saturated)
    if saturated_mask is not None:
        sat_flag |= saturated_mask
    flag = dark_flag | sat_flag
    nflag = flag.sum(axis=0)
    b_all = lstsq_b(np.linalg.pinv(S), I)
    b3 = [lstsq_b(np.linalg.inv(S[idx]), I[idx]) for idx in subsets]
    reason = np.full(g.shape[1:], Reason.OK, np.int16)
    image = np.full(g.shape[1:], -1, np.int16)
    reason[nflag >= 2] = Reason.MULTIPLE
    one = nflag == 1
    k_one = np.argmax(flag, axis=0).astype(np.int16)
    sat_one = np.take_along_axis(sat_flag, k_one[None].astype(np.intp), axis=0)[0]
    reason[one] = np.where(sat_one[one], Reason.SATURATED, Reason.DARK)
    image[one] = k_one[one]
    return g, dark_flag, flag, relative_residual(g, S), b_all, b3, reason, image

