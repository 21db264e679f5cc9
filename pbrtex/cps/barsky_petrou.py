"""The 4-source colour photometric stereo of Barsky & Petrou (docs/DESIGN.md §4), the
``barsky_petrou`` entry of :data:`pbrtex.registry.CPS_METHODS` (``"auto"`` for K = 4).

Exactly 4 lights (the symmetric rig, tilts 0/90/180/270, or any 4 lights of
which every 3 are linearly independent).  Per pixel:

1. flag image k **dark** if its grey value ``g_k < dark · median_j g_j``
   (the median over the 4 images is the pixel's typical brightness, robust
   to one shadowed or highlighted image) or ``g_k ≤ min_signal · G``
   (``G``: the 99th percentile over the pixels of ``max_j g_j``, the set's
   white level), and **saturated** if any channel ``≥ saturated`` or
   ``saturated_mask`` (an argument of :func:`pbrtex.cps.solve`) marks it;
2. two or more flagged → un-reconstructable (:attr:`Reason.MULTIPLE`);
   one flagged → solve from the other three (:attr:`Reason.DARK` /
   :attr:`Reason.SATURATED`);
3. none flagged: the consistency residual.  ``w`` is the null vector of
   ``Sᵀ`` (``Σ_k w_k L_k = 0``) scaled so that ``max |w_k| = 1`` and
   ``w_0 > 0``; for the symmetric rig ``w = (1, −1, 1, −1)``.  A Lambertian
   unshadowed pixel has ``r = Σ_k w_k g_k = 0``; the *relative residual*
   is ``|r| / Σ_k g_k`` (stored in :attr:`CPSResult.residual`).  If it is
   ``≤ residual`` all four images are used (:attr:`Reason.OK`);
4. otherwise the culprit is chosen among the four 3-light solutions
   (solution without image k: normal ``n⁽ᵏ⁾``, prediction ``ĝ_k = L_k·b̄⁽ᵏ⁾``
   of the left-out image, excess colour ``e = I_k − L_k·b⁽ᵏ⁾_c``):

   * *shadow* of image k is plausible if the 3-light solution is physical
     (``n_z > 0``) and either the observation is darker than predicted
     (``0 < ĝ_k``, ``g_k < ĝ_k``: cast shadow) or light k is behind the
     facet (``ĝ_k ≤ 0``: attached shadow), and the colour cue does not
     contradict it (the excess is albedo-coloured rather than
     light-coloured).  Ranking (``shadow_rank``): with ``"facing"`` (the
     direction cue, default) the cast shadow on the facet that faces
     away from its light the most (smallest ``n⁽ᵏ⁾·L_k``) wins, with
     ``"deficit"`` the one with the smallest ``g_k / ĝ_k``; attached-shadow
     explanations rank after every cast-shadow one (an attached shadow
     that is not dark is rare: the dark flag catches the usual ones);
   * *highlight* in image k is plausible if the observation is brighter
     than predicted (``g_k > ĝ_k > 0``), ``n⁽ᵏ⁾`` lies within
     ``highlight_angle`` of the half-vector of ``L_k`` and the view
     ``(0, 0, 1)``, and the colour cue does not contradict it (the excess
     is light-coloured rather than albedo-coloured); ranked by the angle
     to the half-vector;
   * the colour cue decomposes ``e = α ρ̂ + β l̂`` (``ρ̂``: albedo colour
     of the 3-light solution, ``l̂``: ``light_colour``), albedo-coloured
     meaning ``|α| > |β|``, light-coloured ``β > |α|``.  It is
     *informative* only where the albedo colour differs from the light
     colour by more than ``colour_angle``; elsewhere it contradicts
     nothing;
   * a highlight is preferred to a shadow only when the colour cue was
     informative (the rig is Lambertian: without colour evidence the
     common failure is a cast shadow); no plausible candidate →
     :attr:`Reason.IMPLAUSIBLE`.

Any solution whose normal has ``n_z ≤ 0`` (or ``b̄ = 0``) is
un-reconstructable (:attr:`Reason.IMPLAUSIBLE`).

The defaults were chosen by ``experiments/cps_thresholds.py`` (the notes next to
:data:`pbrtex.cps.core.DEFAULT_DARK` and :data:`pbrtex.cps.four_source.DEFAULT_RESIDUAL`).

Reference
---------
* S. Barsky and M. Petrou, "The 4-source photometric stereo technique for
  three-dimensional surfaces in the presence of highlights and shadows",
  *IEEE Trans. Pattern Analysis and Machine Intelligence* 25(10):1239–1252,
  2003, doi:10.1109/TPAMI.2003.1233898 (the 4-source colour method, its
  shadow and highlight cues).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..registry import register_cps
from .core import DEFAULT_DARK, DEFAULT_MIN_SIGNAL, DEFAULT_SATURATED, CPSResult, Reason, make_result
from .four_source import (DEFAULT_COLOUR_ANGLE, DEFAULT_HIGHLIGHT_ANGLE, DEFAULT_RESIDUAL, DEFAULT_SHADOW_RANK,
                          assemble, check_four_source, explanations, flag_step, rank_explanations)

__all__ = ["solve_barsky_petrou"]


def solve_barsky_petrou(I: NDArray[np.float64], S: NDArray[np.float64], *,
                        dark: float = DEFAULT_DARK,
                        min_signal: float = DEFAULT_MIN_SIGNAL,
                        saturated: float = DEFAULT_SATURATED,
                        residual: float = DEFAULT_RESIDUAL,
                        highlight_angle: float = DEFAULT_HIGHLIGHT_ANGLE,
                        light_colour: ArrayLike = (1.0, 1.0, 1.0),
                        colour_angle: float = DEFAULT_COLOUR_ANGLE,
                        shadow_rank: str = DEFAULT_SHADOW_RANK,
                        white: float | None = None,
                        saturated_mask: NDArray[np.bool_] | None = None) -> CPSResult:
    """Barsky & Petrou's 4-source method (module docstring).

    Parameters
    ----------
    I : ndarray, shape (4, H, W, 3)
        Linear RGB images (checked by :func:`pbrtex.cps.solve`).
    S : ndarray, shape (4, 3)
        Unit light vectors, every 3 of them independent (ValueError otherwise).
    dark, min_signal, saturated, residual, highlight_angle, light_colour, colour_angle, shadow_rank
        The options (:func:`pbrtex.cps.solve`).
    white : float, optional
        The set's white level (:func:`pbrtex.cps.core.white_level`); None: of ``I``.
    saturated_mask : ndarray of bool, shape (4, H, W), optional
        Pixel-images known to be saturated.

    Returns
    -------
    CPSResult
    """
    K, H, W, C = I.shape
    lc, subsets = check_four_source(S, "barsky_petrou", dark=dark, min_signal=min_signal, saturated=saturated,
                                    residual=residual, highlight_angle=highlight_angle,
                                    light_colour=light_colour, colour_angle=colour_angle, shadow_rank=shadow_rank)
    g, dark_flag, flag, rel, b_all, b3, reason, image = flag_step(I, S, subsets, dark, min_signal, saturated,
                                                                  white, None, saturated_mask)
    nflag = flag.sum(axis=0)
    cue = (nflag == 0) & ~(rel <= residual)  # NaN residual (Σg ≤ 0) goes to the cues
    if np.any(cue):
        ex = explanations(I, g, S, b3, cue, highlight_angle, lc, colour_angle)
        k_s, k_h, colour_h = rank_explanations(ex, shadow_rank)
        has_s = k_s >= 0
        has_h = k_h >= 0
        take_h = has_h & (colour_h | ~has_s)
        take_s = has_s & ~take_h
        reason[cue & take_h] = Reason.RESIDUAL_HIGHLIGHT
        image[cue & take_h] = k_h[cue & take_h]
        reason[cue & take_s] = Reason.RESIDUAL_SHADOW
        image[cue & take_s] = k_s[cue & take_s]
        reason[cue & ~take_h & ~take_s] = Reason.IMPLAUSIBLE
    return make_result(assemble(b_all, b3, reason, image), reason, image, rel, S, "barsky_petrou")


register_cps("barsky_petrou", solve_barsky_petrou, min_lights=4, max_lights=4, needs_white=True,
             uses_saturation_mask=True,
             description="4-source shadow and highlight rejection of Barsky & Petrou (2003); K = 4")
