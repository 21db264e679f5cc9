"""The robust 4-source method (docs/DESIGN.md §4), the ``robust`` entry of
:data:`pbrtex.registry.CPS_METHODS`.

Exactly 4 lights, as ``barsky_petrou``, with decisions that survive
partial shadows, sensor noise and highlights (docs/DESIGN.md §4).  A pixel whose
footprint is shadowed in part for light k is inconsistent by a small
residual that one pixel cannot attribute: a deficit in image k darkens
``r`` exactly as one in the opposite image does, and a partial *attached*
shadow makes image k brighter than the linear model, like a highlight.
So ``robust`` rejects the pixel rather than guess, and uses the
neighbourhood to find the shadows the residual cannot see:

1. dark and saturated flags as ``barsky_petrou`` (two or more: MULTIPLE);
2. one flag: solved from the other three — unless another image is dark
   within ``support`` pixels (the flagged pixel sits at a shadow
   boundary of a second light): :attr:`Reason.SUSPECT`;
3. no flag: the residual is significant where ``|r| / Σ g > residual``
   and either ``|r| > significance · σ_r`` or ``|r| / Σ g >
   residual_max``, with ``σ_r² = Σ_k w_k² var(g_k)`` from the noise model
   ``var(I_c) = a·I_c + b`` of each channel (``noise=(a, b)``,
   :func:`pbrtex.cps.noise.noise_model` for pbrtex.sensor's parameters, ``"estimate"``:
   :func:`pbrtex.cps.noise.estimate_noise` over the whole image, None: noiseless), so
   ``var(g_k) = (a g_k + b)/3``;
4. significant: the explanations of ``barsky_petrou`` are tried; a
   highlight (inside ``highlight_angle`` of the half-vector, colour not
   contradicting) is taken unless one of the shadow explanations has a
   dark image within ``support`` pixels; otherwise ``ambiguous`` decides:
   ``"invalid"`` (default, :attr:`Reason.AMBIGUOUS`), ``"support"`` (the
   one shadow explanation with a dark image nearby, else AMBIGUOUS),
   ``"cues"`` (Barsky–Petrou's choice) or ``"least_squares"`` (keep all
   four);
5. the crevice test: a pixel still valid whose ``Σ_k g_k`` is below
   ``crevice`` times the median over its 5 × 5 neighbourhood, and that
   shows shadow evidence (a dark image within ``support`` pixels, an image
   below ``2 · dark`` times the median, or a residual above half the
   significance level and the floor), is :attr:`Reason.SUSPECT`: gaps
   between objects are shadowed in part for several lights, which no
   residual of four images can show.

Masked pixels (``mask``) give no neighbourhood evidence; large images are
solved in overlapping row blocks, so the result does not depend on the
block size.  The defaults were measured by
``experiments/cps_robustness.py`` (docs/DESIGN.md §4).
"""

from __future__ import annotations

import warnings
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from ..registry import register_cps
from .core import (DEFAULT_DARK, DEFAULT_MIN_SIGNAL, DEFAULT_SATURATED, VALID_REASONS, WITH_IMAGE, CPSResult, Reason,
                   make_result, null_vector)
from .four_source import (DEFAULT_COLOUR_ANGLE, DEFAULT_HIGHLIGHT_ANGLE, DEFAULT_RESIDUAL, DEFAULT_SHADOW_RANK,
                          assemble, check_four_source, explanations, flag_step, rank_explanations)
from .noise import noise_params, residual_sigma

__all__ = [
    "solve_robust",
    "DEFAULT_ROBUST_RESIDUAL",
    "DEFAULT_NOISE",
    "DEFAULT_SIGNIFICANCE",
    "DEFAULT_SUPPORT",
    "DEFAULT_CREVICE",
    "DEFAULT_AMBIGUOUS",
    "AMBIGUOUS_CHOICES",
    "MAX_SUPPORT",
]

# The defaults of the ``robust`` method (measured by experiments/cps_robustness.py; see docs/DESIGN.md §4).
#: Relative residual floor ``|r| / Σ g`` of ``robust``: below it all four images are used whatever the noise
#: model says (an undetected deficit of this size moves the normal of a near-level pixel by about
#: 2 tan ε · floor radians: 0.16° at ε = 55°).  Above ``residual_max`` (default :data:`DEFAULT_RESIDUAL`,
#: Barsky–Petrou's threshold) the residual is significant whatever the noise model says.
DEFAULT_ROBUST_RESIDUAL = 1e-3
#: ``robust``: the noise model ``(a, b)`` of ``var(I_c) = a·I_c + b``, None (noiseless) or ``"estimate"``
#: (:func:`pbrtex.cps.noise.estimate_noise`).  The estimate equals the sensor's model within 30 % on Lambertian
#: sets and is 0 on exact data; a specular lobe inflates it (its residuals look like noise), so give the model
#: where it is known (:func:`pbrtex.cps.noise.noise_model`).
DEFAULT_NOISE = "estimate"
#: ``robust``: the residual is significant where ``|r| > significance · σ_r`` (σ_r from the noise model).
DEFAULT_SIGNIFICANCE = 3.0
#: ``robust``: radius (pixels) of the neighbourhood searched for dark images.
DEFAULT_SUPPORT = 1
#: ``robust``: a pixel whose ``Σ_k g_k`` is below this fraction of its neighbourhood median (5 × 5) and that
#: shows shadow evidence is rejected (0 disables).
DEFAULT_CREVICE = 0.8
#: ``robust``: what to do with a significant residual that no highlight explains: ``"invalid"``
#: (:attr:`Reason.AMBIGUOUS`), ``"support"`` (the one shadow explanation with a dark image next to the pixel,
#: else invalid), ``"cues"`` (Barsky–Petrou's choice of the culprit) or ``"least_squares"`` (keep all four
#: images).
DEFAULT_AMBIGUOUS = "invalid"
AMBIGUOUS_CHOICES = ("invalid", "support", "cues", "least_squares")
#: Half-size of the crevice test's window (5 × 5 pixels).
_CREVICE_RADIUS = 2
#: The largest ``support`` radius accepted.
MAX_SUPPORT = 10


def _window_median(x: NDArray[np.float64], radius: int) -> NDArray[np.float64]:
    """Median of the finite values of ``x`` (H, W) in the (2·radius+1)² window around each pixel (NaN: left
    out, also beyond the image)."""
    pad = np.pad(x, radius, mode="constant", constant_values=np.nan)
    win = np.lib.stride_tricks.sliding_window_view(pad, (2 * radius + 1, 2 * radius + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows (only around left-out pixels)
        return np.nanmedian(win.reshape(x.shape + (-1,)), axis=-1)


def solve_robust(I: NDArray[np.float64], S: NDArray[np.float64], *,
                 dark: float = DEFAULT_DARK,
                 min_signal: float = DEFAULT_MIN_SIGNAL,
                 saturated: float = DEFAULT_SATURATED,
                 residual: float = DEFAULT_ROBUST_RESIDUAL,
                 residual_max: float = DEFAULT_RESIDUAL,
                 noise: Any = DEFAULT_NOISE,
                 significance: float = DEFAULT_SIGNIFICANCE,
                 support: int = DEFAULT_SUPPORT,
                 crevice: float = DEFAULT_CREVICE,
                 ambiguous: str = DEFAULT_AMBIGUOUS,
                 highlight_angle: float = DEFAULT_HIGHLIGHT_ANGLE,
                 light_colour: ArrayLike = (1.0, 1.0, 1.0),
                 colour_angle: float = DEFAULT_COLOUR_ANGLE,
                 shadow_rank: str = DEFAULT_SHADOW_RANK,
                 white: float | None = None,
                 saturated_mask: NDArray[np.bool_] | None = None,
                 inside: NDArray[np.bool_] | None = None) -> CPSResult:
    """The robust 4-source method (module docstring).

    Parameters
    ----------
    I : ndarray, shape (4, H, W, 3)
        Linear RGB images (checked by :func:`pbrtex.cps.solve`; 0 outside ``inside``).
    S : ndarray, shape (4, 3)
        Unit light vectors, every 3 of them independent (ValueError otherwise).
    dark, min_signal, saturated, residual, residual_max, noise, significance, support, crevice, ambiguous
        The options (:func:`pbrtex.cps.solve`); ``noise`` None or ``(a, b)`` (:func:`pbrtex.cps.solve`
        replaces ``"estimate"`` by :func:`pbrtex.cps.noise.estimate_noise`).
    highlight_angle, light_colour, colour_angle, shadow_rank
        As for ``barsky_petrou``.
    white : float, optional
        The set's white level (:func:`pbrtex.cps.core.white_level`); None: of ``I`` inside ``inside``.
    saturated_mask : ndarray of bool, shape (4, H, W), optional
        Pixel-images known to be saturated.
    inside : ndarray of bool, shape (H, W), optional
        The pixels solved (None: all); the others give no neighbourhood evidence.

    Returns
    -------
    CPSResult
    """
    K, H, W, C = I.shape
    lc, subsets = check_four_source(S, "robust", dark=dark, min_signal=min_signal, saturated=saturated,
                                    residual=residual, highlight_angle=highlight_angle,
                                    light_colour=light_colour, colour_angle=colour_angle, shadow_rank=shadow_rank)
    a, b = noise_params(noise)  # solve() has replaced "estimate" by the estimate
    if not residual <= residual_max:  # also rejects NaN
        raise ValueError(f"residual_max: expected a value >= residual ({residual}), got {residual_max}")
    if not (np.isfinite(significance) and significance >= 0):
        raise ValueError(f"significance: expected a finite number >= 0, got {significance}")
    if isinstance(support, bool) or not isinstance(support, (int, np.integer)) or not 0 <= support <= MAX_SUPPORT:
        raise ValueError(f"support: expected an integer radius in 0..{MAX_SUPPORT}, got {support!r}")
    if not 0.0 <= crevice <= 1.0:  # also rejects NaN
        raise ValueError(f"crevice: expected a value in [0, 1] (0 disables the test), got {crevice}")
    if ambiguous not in AMBIGUOUS_CHOICES:
        raise ValueError(f"ambiguous: expected one of {AMBIGUOUS_CHOICES}, got {ambiguous!r}")
    inside = np.ones((H, W), bool) if inside is None else inside

    g, dark_flag, flag, rel, b_all, b3, reason, image = flag_step(I, S, subsets, dark, min_signal, saturated,
                                                                  white, inside, saturated_mask)
    nflag = flag.sum(axis=0)
    w = null_vector(S)
    r = np.abs(np.tensordot(w, g, axes=1))
    sigma = residual_sigma(g, w, a, b)
    # step 3 with the noise model: inconsistent where the residual exceeds the relative floor and either
    # `significance` σ_r or the relative cap (whatever the noise model says)
    inconsistent = (nflag == 0) & ~((rel <= residual) | ((r <= significance * sigma) & (rel <= residual_max)))
    # a dark image within `support` pixels (the pixel itself included)
    size = 2 * support + 1
    near = np.stack([ndimage.maximum_filter(dark_flag[k], size=size, mode="constant", cval=False)
                     for k in range(K)])

    one = nflag == 1
    # one image flagged, but another image is dark next to the pixel: likely shadowed in part here too
    reason[one & (near & ~flag).any(axis=0)] = Reason.SUSPECT

    cue = inconsistent
    if np.any(cue):
        ex = explanations(I, g, S, b3, cue, highlight_angle, lc, colour_angle)
        k_s, k_h, colour_h = rank_explanations(ex, shadow_rank)
        shadow_support = ((ex.cast | ex.attached) & near).any(axis=0)
        # a highlight is taken where no shadow explanation has a dark image next to it
        take_h = cue & (k_h >= 0) & ~shadow_support
        reason[take_h] = Reason.RESIDUAL_HIGHLIGHT
        image[take_h] = k_h[take_h]
        rest = cue & ~take_h
        if ambiguous == "cues":   # Barsky–Petrou's choice
            th = (k_h >= 0) & (colour_h | (k_s < 0))
            ts = (k_s >= 0) & ~th
            reason[rest & th] = Reason.RESIDUAL_HIGHLIGHT
            image[rest & th] = k_h[rest & th]
            reason[rest & ts] = Reason.RESIDUAL_SHADOW
            image[rest & ts] = k_s[rest & ts]
            reason[rest & ~th & ~ts] = Reason.IMPLAUSIBLE
        elif ambiguous == "support":  # the one shadow explanation with a dark image next to it
            supported = (ex.cast | ex.attached) & near
            ts = rest & (supported.sum(axis=0) == 1)
            reason[ts] = Reason.RESIDUAL_SHADOW
            image[ts] = np.argmax(supported, axis=0)[ts]
            reason[rest & ~ts] = Reason.AMBIGUOUS
        elif ambiguous == "invalid":
            reason[rest] = Reason.AMBIGUOUS
        # "least_squares": keep all four images (reason OK)

    if crevice > 0:
        # much darker than the neighbourhood in Σ_k g_k (4 sin ε · B_z where unshadowed, symmetric rig) with shadow
        # evidence: a gap between objects, shadowed in part in several images
        sumg = np.where(inside, g.sum(axis=0), np.nan)
        evidence = (near.any(axis=0) | (g.min(axis=0) < 2 * dark * np.median(g, axis=0))
                    | ((rel > residual) & (r > 0.5 * significance * sigma)))
        crev = evidence & (sumg < crevice * _window_median(sumg, _CREVICE_RADIUS))
        reason[crev & np.isin(reason, np.array(VALID_REASONS))] = Reason.SUSPECT
    image[~np.isin(reason, np.array(WITH_IMAGE))] = -1
    return make_result(assemble(b_all, b3, reason, image), reason, image, rel, S, "robust")


def _halo(options: Mapping[str, Any]) -> int:
    """Rows of neighbourhood read at ``options``: the ``support`` radius and the crevice window's."""
    support = options.get("support", DEFAULT_SUPPORT)
    return int(max(support if isinstance(support, (int, np.integer)) and 0 <= support <= MAX_SUPPORT else 0,
                   _CREVICE_RADIUS if options.get("crevice", DEFAULT_CREVICE) else 0))


register_cps("robust", solve_robust, min_lights=4, max_lights=4, needs_white=True, uses_saturation_mask=True,
             noise_model=True, needs_inside=True, halo=max(MAX_SUPPORT, _CREVICE_RADIUS), option_halo=_halo,
             description="4-source rejection robust to partial shadows, noise and highlights; K = 4")
