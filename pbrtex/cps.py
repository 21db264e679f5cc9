"""Colour photometric stereo (docs/DESIGN.md §4): least squares for any K ≥ 3 lights and
the 4-source Barsky–Petrou scheme with shadow / highlight rejection.

Image model (docs/DESIGN.md §2): an unshadowed Lambertian pixel has, per colour channel
``c``, ``I_c = L · b_c`` with ``b_c = ρ_c (E/π) n̂`` (footprint mean of it for a
real camera pixel).  Stacking the K photometric images gives ``I_c = S b_c``
with the ``(K, 3)`` light matrix ``S`` whose rows are the light vectors ``L_k``
(surface → light, :func:`pbrtex.conventions.light_vector`).

Estimates returned (:class:`CPSResult`):

* ``b_c = S⁺ I_c`` per channel (``S⁺`` the pseudo-inverse; with 3 images the
  inverse), computed from the images used at that pixel;
* the **normal** from the grey vector ``b̄ = mean_c b_c`` (equivalently
  ``S⁺`` applied to the grey image ``g = mean_c I_c``): ``n̂ = b̄/|b̄|``;
* the **albedo** per channel as the projection ``ρ_c = b_c · n̂`` on that common
  normal.  For a noiseless Lambertian pixel ``b_c ∥ n̂`` and this is ``|b_c|``;
  with noise the projection does not pick up the noise components orthogonal
  to the normal (so it is not biased upward like ``|b_c|``) and it can be
  slightly negative in a channel whose albedo is ≈ 0.  Albedo is in *image
  units* (``ρ·E/π``) so :func:`pbrtex.relight.render` reproduces intensities;
* ``p, q`` from the normal (:func:`pbrtex.conventions.gradient_from_normal`).

Methods (``method=``):

``"least_squares"``
    Every image at every pixel; no rejection.  Any K ≥ 3.
``"barsky_petrou"``
    Exactly 4 lights (the symmetric rig, tilts 0/90/180/270, or any 4 lights of
    which every 3 are linearly independent).  Per pixel:

    1. flag image k **dark** if its grey value ``g_k < dark · median_j g_j``
       (the median over the 4 images is the pixel's typical brightness, robust
       to one shadowed or highlighted image) or ``g_k ≤ min_signal · G``
       (``G``: the 99th percentile over the pixels of ``max_j g_j``, the set's
       white level), and **saturated** if any channel ``≥ saturated`` or
       ``saturated_mask`` (an argument of :func:`solve`) marks it;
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
``"robust"``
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
       :func:`noise_model` for pbrtex.sensor's parameters, ``"estimate"``:
       :func:`estimate_noise` over the whole image, None: noiseless), so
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

Per-pixel codes: ``code = 10 · reason + k`` where ``k`` is the rejected image
(its index in ``images``) for reasons 1–4 and 0 otherwise (so 0 = all images
used, 12 = image 2 dark, 23 = image 3 saturated, 31 = image 1 residual-shadow,
40 = image 0 residual-highlight, 50 = two or more flagged, 60 = implausible,
70 = masked, 80 = ambiguous, 90 = suspect); see :class:`Reason`,
:func:`encode_code` and :func:`decode_code`.

Threshold defaults (:data:`DEFAULT_DARK`, :data:`DEFAULT_RESIDUAL`) were chosen
by ``experiments/cps_thresholds.py``; see the notes next to them.

References
----------
* R. J. Woodham, "Photometric method for determining surface orientation from
  multiple images", *Optical Engineering* 19(1):139–144, 1980,
  doi:10.1117/12.7972479 (photometric stereo, the least-squares method).
* S. Barsky and M. Petrou, "The 4-source photometric stereo technique for
  three-dimensional surfaces in the presence of highlights and shadows",
  *IEEE Trans. Pattern Analysis and Machine Intelligence* 25(10):1239–1252,
  2003, doi:10.1109/TPAMI.2003.1233898 (the 4-source colour method, its
  shadow and highlight cues).
* X. Lladó, *Texture recognition by surface rendering*, PhD thesis,
  Universitat de Girona, 2004, ch. 3 (photometric stereo) and ch. 4–5 (its
  use for texture prediction and recognition).
"""

from __future__ import annotations

import enum
import inspect
import warnings
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from .conventions import gradient_from_normal

__all__ = [
    "Reason",
    "CPSResult",
    "solve",
    "encode_code",
    "decode_code",
    "null_vector",
    "symmetric_gradient",
    "validate_lights",
    "resolve_method",
    "dark_flags",
    "saturation_flags",
    "white_level",
    "noise_model",
    "estimate_noise",
    "METHODS",
    "OPTIONS",
    "DEFAULT_DARK",
    "DEFAULT_MIN_SIGNAL",
    "DEFAULT_SATURATED",
    "DEFAULT_RESIDUAL",
    "DEFAULT_HIGHLIGHT_ANGLE",
    "DEFAULT_COLOUR_ANGLE",
    "DEFAULT_SHADOW_RANK",
    "DEFAULT_ROBUST_RESIDUAL",
    "DEFAULT_NOISE",
    "DEFAULT_SIGNIFICANCE",
    "DEFAULT_SUPPORT",
    "DEFAULT_CREVICE",
    "DEFAULT_AMBIGUOUS",
    "AMBIGUOUS_CHOICES",
]

#: Relative dark threshold: image k is flagged as shadowed where
#: ``g_k < dark · median_j g_j``.  Measured by experiments/cps_thresholds.py (10
#: catalogue textures of all groups, 128² px; the rendered mesh, 2 × 2 vertices
#: per pixel, ray-cast at 4 × 4 points per pixel by pbrtex.render.probe_surface:
#: exact face normals and cast / attached shadows; noiseless and Poisson noise
#: at 4000 / 1000 e⁻ full scale).  The mean angular error over the truly
#: reconstructable pixels (a lost one charged its least-squares error) is flat
#: in ``dark`` and ``residual``: 1.797° at the minimum (0.4, 0.1, "deficit"),
#: 1.798° at (0.5, 0.1), 1.801° at (0.35, 0.1), 1.805° at these defaults
#: (0.35, 0.08), 1.806° at (0.3, 0.1), 1.866° at (0.1, 0.05) and 1.928° with no
#: rejection at all.  The experiment's rule (smallest ``dark`` within 0.5 % of
#: the minimum, then its best ``residual``) picks (0.3, 0.1), 0.001° worse than
#: the defaults, which were chosen by the same rule on the earlier estimated
#: shadows (a numpy ray-marcher) and central-difference normals; the
#: differences are below 0.5 % of the objective, so the defaults are kept.  At
#: the defaults: shadow-detection precision 0.95, recall 0.40 over all
#: shadowed (pixel, image) pairs and 0.69 over those lit ≤ 50 %.
DEFAULT_DARK = 0.35
#: Absolute floor relative to the set's white level (99th percentile over the
#: pixels of the brightest image's grey value): ``g_k ≤ min_signal · G`` is dark.
DEFAULT_MIN_SIGNAL = 0.02
#: Saturation level (any channel ``≥ saturated``): 1.0 is the clip level of
#: pbrtex.sensor and of decoded 8-bit data, and the radiance of a white facet
#: facing the light at pbrtex.render's default irradiance E = π (so Lambertian
#: renders stay below it).  ``np.inf`` disables the flag.
DEFAULT_SATURATED = 1.0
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

# The defaults of the ``robust`` method (measured by experiments/cps_robustness.py; see docs/DESIGN.md §4).
#: Relative residual floor ``|r| / Σ g`` of ``robust``: below it all four images are used whatever the noise
#: model says (an undetected deficit of this size moves the normal of a near-level pixel by about
#: 2 tan ε · floor radians: 0.16° at ε = 55°).  Above ``residual_max`` (default :data:`DEFAULT_RESIDUAL`,
#: Barsky–Petrou's threshold) the residual is significant whatever the noise model says.
DEFAULT_ROBUST_RESIDUAL = 1e-3
#: ``robust``: the noise model ``(a, b)`` of ``var(I_c) = a·I_c + b``, None (noiseless) or ``"estimate"``
#: (:func:`estimate_noise`).  The estimate equals the sensor's model within 30 % on Lambertian sets and is 0 on
#: exact data; a specular lobe inflates it (its residuals look like noise), so give the model where it is
#: known (:func:`noise_model`).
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

_UNIT_TOL = 1e-6
_VIEW = np.array([0.0, 0.0, 1.0])


class Reason(enum.IntEnum):
    """Why a pixel was solved the way it was (the tens digit of the code)."""

    #: all images used
    OK = 0
    #: image k rejected: flagged dark (shadow); solved from the others
    DARK = 1
    #: image k rejected: flagged saturated (highlight); solved from the others
    SATURATED = 2
    #: image k rejected by the residual + cues as a shadow
    RESIDUAL_SHADOW = 3
    #: image k rejected by the residual + cues as a highlight
    RESIDUAL_HIGHLIGHT = 4
    #: un-reconstructable: two or more images flagged dark / saturated
    MULTIPLE = 5
    #: un-reconstructable: no plausible explanation / non-physical solution
    IMPLAUSIBLE = 6
    #: not solved: outside the ``mask`` given to :func:`solve`
    MASKED = 7
    #: un-reconstructable (``robust``): the residual shows an inconsistent image and no explanation is
    #: certain enough (``ambiguous="invalid"``)
    AMBIGUOUS = 8
    #: un-reconstructable (``robust``): neighbourhood evidence that a second image is shadowed in part (a
    #: dark image next to a pixel with one flagged image, or a crevice)
    SUSPECT = 9


_WITH_IMAGE = (Reason.DARK, Reason.SATURATED, Reason.RESIDUAL_SHADOW, Reason.RESIDUAL_HIGHLIGHT)
_VALID_REASONS = (Reason.OK,) + _WITH_IMAGE


def encode_code(reason: ArrayLike, image: ArrayLike = -1) -> NDArray[np.int16]:
    """Per-pixel code ``10 · reason + k`` (``k`` = rejected image, or 0).

    Parameters
    ----------
    reason : array_like of int
        :class:`Reason` values.
    image : array_like of int
        Index of the rejected image (0–9) for reasons 1–4; ignored (use −1)
        for the others.
    """
    r = np.asarray(reason, dtype=np.int16)
    k = np.asarray(image, dtype=np.int16)
    has = np.isin(r, np.array(_WITH_IMAGE, dtype=np.int16))
    if np.any(has & ((k < 0) | (k > 9))):
        raise ValueError("image: a rejected image index must be in 0..9 for reasons 1-4")
    return (10 * r + np.where(has, k, 0)).astype(np.int16)


def decode_code(code: ArrayLike) -> tuple[Any, Any]:
    """Rejected image and reason of code(s).

    Parameters
    ----------
    code : int or array_like of int
        Codes as in :attr:`CPSResult.code`.

    Returns
    -------
    image : int or ndarray of int
        Index of the rejected image, −1 where no single image was rejected.
    reason : Reason or ndarray of int
        The :class:`Reason` (an array of its integer values for array input).

    Examples
    --------
    >>> decode_code(12)
    (2, <Reason.DARK: 1>)
    >>> decode_code(50)
    (-1, <Reason.MULTIPLE: 5>)
    """
    c = np.asarray(code)
    if not np.issubdtype(c.dtype, np.integer):
        raise ValueError(f"code: expected integers, got dtype {c.dtype}")
    reason = c // 10
    k = c % 10
    if np.any((reason < 0) | (reason > max(Reason))):
        raise ValueError("code: contains values that are not CPS codes")
    has = np.isin(reason, np.array(_WITH_IMAGE))
    if np.any(~has & (k != 0)):
        raise ValueError("code: contains values that are not CPS codes (an image index on a reason without one)")
    image = np.where(has, k, -1)
    if c.ndim == 0:
        return int(image), Reason(int(reason))
    return image.astype(np.int16), reason.astype(np.int16)


@dataclass(frozen=True)
class CPSResult:
    """Output of :func:`solve`.  Invalid pixels are NaN in the float fields.

    Attributes
    ----------
    albedo : ndarray, shape (H, W, 3)
        Per-channel albedo in image units (``ρ_c E/π``).
    normal : ndarray, shape (H, W, 3)
        Unit normals (world frame, ``n_z > 0``).
    p, q : ndarray, shape (H, W)
        Gradient ``∂h/∂x``, ``∂h/∂y`` of the normal.
    valid : ndarray of bool, shape (H, W)
        Pixels with a reconstruction.
    code : ndarray of int16, shape (H, W)
        ``10 · reason + rejected image`` (:func:`decode_code`).
    residual : ndarray, shape (H, W)
        Relative residual of the grey images before any rejection: for K = 4
        ``|Σ_k w_k g_k| / Σ_k g_k`` (module docstring), otherwise
        ``‖g − S b̄‖₂ / Σ_k g_k``; 0 for K = 3, NaN where ``Σ g ≤ 0``.
    lights : ndarray, shape (K, 3)
        The light vectors used.
    method : str
        The method that produced the result.
    """

    albedo: NDArray[np.float64]
    normal: NDArray[np.float64]
    p: NDArray[np.float64]
    q: NDArray[np.float64]
    valid: NDArray[np.bool_]
    code: NDArray[np.int16]
    residual: NDArray[np.float64]
    lights: NDArray[np.float64]
    method: str

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        return self.valid.shape  # type: ignore[return-value]

    def rejected(self) -> tuple[NDArray[np.int16], NDArray[np.int16]]:
        """``decode_code(self.code)``: (rejected image or −1, reason) per pixel."""
        return decode_code(self.code)


# ----------------------------------------------------------------------------
# input checks


def validate_lights(lights: ArrayLike, name: str = "lights", *, min_count: int = 1) -> NDArray[np.float64]:
    """Check light vectors: shape ``(K, 3)``, finite, unit, above the horizon.

    Returns
    -------
    ndarray, shape (K, 3), float64
    """
    S = np.asarray(lights, dtype=np.float64)
    if S.ndim != 2 or S.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (K, 3), got {S.shape}")
    if S.shape[0] < min_count:
        raise ValueError(f"{name}: need at least {min_count} lights, got {S.shape[0]}")
    if not np.all(np.isfinite(S)):
        raise ValueError(f"{name}: contains NaN or inf")
    norms = np.linalg.norm(S, axis=1)
    if np.any(np.abs(norms - 1.0) > _UNIT_TOL):
        raise ValueError(f"{name}: light vectors must be unit length, got norms {norms}")
    if np.any(S[:, 2] <= 0):
        raise ValueError(f"{name}: every light must be above the horizon (L_z > 0), got L_z = {S[:, 2]}")
    return S


def _validate_images(images: ArrayLike, k: int, mask: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
    I = np.asarray(images)
    if I.ndim != 4 or I.shape[-1] != 3:
        raise ValueError(f"images: expected shape (K, H, W, 3), got {I.shape}")
    if I.shape[0] != k:
        raise ValueError(f"images: {I.shape[0]} images but {k} lights")
    if I.shape[1] == 0 or I.shape[2] == 0:
        raise ValueError(f"images: empty image shape {I.shape}")
    if not np.issubdtype(I.dtype, np.number) or np.issubdtype(I.dtype, np.complexfloating):
        raise ValueError(f"images: expected real numbers, got dtype {I.dtype}")
    I = I.astype(np.float64, copy=False)
    if mask is None:
        if not np.all(np.isfinite(I)):
            raise ValueError("images: contains NaN or inf pixels (pass mask= to leave pixels out)")
        return I
    if not np.all(np.isfinite(I[:, mask])):
        raise ValueError("images: contains NaN or inf pixels inside mask")
    return np.where(mask[None, ..., None], I, 0.0)


# ----------------------------------------------------------------------------
# helpers


def null_vector(lights: ArrayLike) -> NDArray[np.float64]:
    """Null vector ``w`` of ``Sᵀ`` for 4 lights: ``Σ_k w_k L_k = 0``.

    Scaled so that ``max |w_k| = 1`` and ``w_0 ≥ 0``; the symmetric rig
    (tilts 0/90/180/270, one elevation) gives ``(1, −1, 1, −1)``.
    """
    S = np.asarray(lights, dtype=np.float64)
    if S.shape != (4, 3):
        raise ValueError(f"lights: expected shape (4, 3), got {S.shape}")
    _, sv, vt = np.linalg.svd(S.T)
    w = vt[-1]
    w = w / np.max(np.abs(w))
    if w[0] < 0 or (w[0] == 0 and w[np.argmax(np.abs(w))] < 0):
        w = -w
    return w


def symmetric_gradient(images: ArrayLike, elevation: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Closed-form gradient for the symmetric 4-light rig (docs/DESIGN.md §4 oracle).

    With lights at tilts 0, 90, 180, 270° (in this order) and one elevation
    ``ε`` (``a = cos ε``, ``c = sin ε``), grey images ``g_k = ρ n̂·L_k`` give
    ``g1 − g3 = −2aρp/N``, ``g2 − g4 = −2aρq/N`` and ``Σg = 4cρ/N``
    (``N = sqrt(1+p²+q²)``), hence::

        p = −(2c/a)(g1 − g3)/Σg,   q = −(2c/a)(g2 − g4)/Σg

    which is the form of docs/DESIGN.md §4 (consistent with pbrtex.conventions).

    Parameters
    ----------
    images : array_like, shape (4, H, W) grey or (4, H, W, 3) RGB
        RGB images are averaged over the channels.
    elevation : float
        Elevation ε in radians, in (0, π/2).
    """
    g = np.asarray(images, dtype=np.float64)
    if g.ndim == 4:
        g = g.mean(axis=-1)
    if g.ndim != 3 or g.shape[0] != 4:
        raise ValueError(f"images: expected shape (4, H, W[, 3]), got {np.shape(images)}")
    if not 0 < elevation < np.pi / 2:
        raise ValueError(f"elevation: expected radians in (0, pi/2), got {elevation}")
    a, c = np.cos(elevation), np.sin(elevation)
    s = g.sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        p = -(2 * c / a) * (g[0] - g[2]) / s
        q = -(2 * c / a) * (g[1] - g[3]) / s
    return p, q


def white_level(images: ArrayLike, mask: ArrayLike | None = None) -> float:
    """White level ``G`` of a photometric set: the 99th percentile over the
    pixels (inside ``mask``) of the brightest image's grey value; 0 if empty.

    Parameters
    ----------
    images : array_like, shape (K, H, W, 3)
    mask : array_like of bool, shape (H, W), optional
    """
    gmax = np.asarray(images, dtype=np.float64).mean(axis=-1).max(axis=0)
    if mask is not None:
        gmax = gmax[np.asarray(mask, bool)]
    return float(np.percentile(gmax, 99)) if gmax.size else 0.0


def dark_flags(grey: ArrayLike, dark: float = DEFAULT_DARK, min_signal: float = DEFAULT_MIN_SIGNAL,
               white: float = 0.0) -> NDArray[np.bool_]:
    """The dark flags of the Barsky–Petrou method.

    Parameters
    ----------
    grey : array_like, shape (K, H, W)
        Grey images ``g_k`` (channel means).
    dark : float
        Relative threshold: ``g_k < dark · median_j g_j`` is dark.  The median
        over the K images is the pixel's typical brightness, robust to one
        shadowed or highlighted image (the maximum is not: a highlight would
        make the other images look dark).
    min_signal : float
        ``g_k ≤ min_signal · white`` is dark too (all-dark pixels).
    white : float
        White level (:func:`white_level`).

    Returns
    -------
    ndarray of bool, shape (K, H, W)
    """
    g = np.asarray(grey, dtype=np.float64)
    ref = np.median(g, axis=0)
    return (g < dark * ref[None]) | (g <= min_signal * max(float(white), 0.0))


def saturation_flags(images: ArrayLike, saturated: float = DEFAULT_SATURATED) -> NDArray[np.bool_]:
    """The saturation flags of the Barsky–Petrou method: any channel ``≥ saturated``.

    Parameters
    ----------
    images : array_like, shape (K, H, W, 3)
        Linear RGB images as recorded (before any white balance: the clip
        level applies to the recorded values).
    saturated : float
        Saturation level (:data:`DEFAULT_SATURATED`; ``np.inf`` flags nothing).

    Returns
    -------
    ndarray of bool, shape (K, H, W)
    """
    return np.any(np.asarray(images) >= saturated, axis=-1)


def _lstsq_b(pinv: NDArray[np.float64], I: NDArray[np.float64]) -> NDArray[np.float64]:
    """``b_c = pinv · I_c``: pinv (3, K), I (K, H, W, C) → (H, W, C, 3)."""
    return np.einsum("xk,khwc->hwcx", pinv, I, optimize=True)


def _normal_albedo(b: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Normal from the grey vector, albedo by projection, physical mask."""
    bg = b.mean(axis=2)  # (H, W, 3)
    norm = np.linalg.norm(bg, axis=-1)
    ok = (norm > 0) & np.isfinite(norm)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = bg / np.where(ok, norm, 1.0)[..., None]
    ok &= n[..., 2] > 0
    albedo = np.einsum("hwcx,hwx->hwc", b, n)
    return n, albedo, ok


def _relative_residual(g: NDArray[np.float64], S: NDArray[np.float64]) -> NDArray[np.float64]:
    K = S.shape[0]
    sumg = g.sum(axis=0)
    if K == 4:
        w = null_vector(S)
        r = np.abs(np.tensordot(w, g, axes=1))
    else:
        fit = np.tensordot(S @ np.linalg.pinv(S), g, axes=1)
        r = np.linalg.norm(g - fit, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sumg > 0, r / np.where(sumg > 0, sumg, 1.0), np.nan)


def _result(b: NDArray[np.float64], reason: NDArray[np.int16], image: NDArray[np.int16],
            residual: NDArray[np.float64], S: NDArray[np.float64], method: str) -> CPSResult:
    n, albedo, phys = _normal_albedo(b)
    reason = reason.copy()
    valid = np.isin(reason, np.array(_VALID_REASONS)) & phys
    reason[~valid & np.isin(reason, np.array(_VALID_REASONS))] = Reason.IMPLAUSIBLE
    code = encode_code(reason, np.where(valid, image, -1))
    n = np.where(valid[..., None], n, np.nan)
    albedo = np.where(valid[..., None], albedo, np.nan)
    p, q = gradient_from_normal(n)
    return CPSResult(albedo=albedo, normal=n, p=p, q=q, valid=valid, code=code,
                     residual=residual, lights=S.copy(), method=method)


# ----------------------------------------------------------------------------
# methods


def _solve_least_squares(I: NDArray[np.float64], S: NDArray[np.float64], **_: Any) -> CPSResult:
    if np.linalg.matrix_rank(S, tol=1e-8) < 3:
        raise ValueError("lights: the light vectors are coplanar (rank < 3); photometric stereo is undetermined")
    b = _lstsq_b(np.linalg.pinv(S), I)
    shape = I.shape[1:3]
    reason = np.zeros(shape, np.int16)
    image = np.full(shape, -1, np.int16)
    return _result(b, reason, image, _relative_residual(I.mean(axis=-1), S), S, "least_squares")


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > 0, v / np.where(n > 0, n, 1.0), 0.0)


def _check_four_source(S: NDArray[np.float64], method: str, *, dark: float, min_signal: float, saturated: float,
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
class _Explanations:
    """The residual cues' per-candidate tests (module docstring, step 4), each ``(4, H, W)``: leaving out image k."""

    cast: NDArray[np.bool_]        # physical, darker than predicted, colour not contradicting
    attached: NDArray[np.bool_]    # physical, light k behind the facet
    highlight: NDArray[np.bool_]   # physical, brighter, inside the highlight window, colour not contradicting
    cos_l: NDArray[np.float64]     # n⁽ᵏ⁾·L_k
    cos_half: NDArray[np.float64]  # n⁽ᵏ⁾·H_k
    ratio: NDArray[np.float64]     # g_k / ĝ_k
    informative: NDArray[np.bool_]  # the colour cue can tell albedo from light colour


def _explanations(I: NDArray[np.float64], g: NDArray[np.float64], S: NDArray[np.float64],
                  b3: list[NDArray[np.float64]], cue: NDArray[np.bool_], highlight_angle: float,
                  lc: NDArray[np.float64], colour_angle: float) -> _Explanations:
    cos_h = np.cos(highlight_angle)
    cos_c = np.cos(colour_angle)
    out: dict[str, list[NDArray[Any]]] = {f: [] for f in _Explanations.__dataclass_fields__}
    for k in range(4):
        bk = b3[k]
        n, alb, phys = _normal_albedo(bk)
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
    return _Explanations(**{f: np.stack(v) for f, v in out.items()})


def _rank_explanations(ex: _Explanations, shadow_rank: str) -> tuple[NDArray[np.int16], NDArray[np.int16],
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


def _assemble(b_all: NDArray[np.float64], b3: list[NDArray[np.float64]], reason: NDArray[np.int16],
              image: NDArray[np.int16]) -> NDArray[np.float64]:
    """b from the chosen image subsets; NaN where the pixel is not reconstructed."""
    b = b_all.copy()
    for k in range(4):
        sel = image == k
        b[sel] = b3[k][sel]
    b[~np.isin(reason, np.array(_VALID_REASONS))] = np.nan
    return b


def _flag_step(I: NDArray[np.float64], S: NDArray[np.float64], subsets: list[list[int]], dark: float,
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
    b_all = _lstsq_b(np.linalg.pinv(S), I)
    b3 = [_lstsq_b(np.linalg.inv(S[idx]), I[idx]) for idx in subsets]
    reason = np.full(g.shape[1:], Reason.OK, np.int16)
    image = np.full(g.shape[1:], -1, np.int16)
    reason[nflag >= 2] = Reason.MULTIPLE
    one = nflag == 1
    k_one = np.argmax(flag, axis=0).astype(np.int16)
    sat_one = np.take_along_axis(sat_flag, k_one[None].astype(np.intp), axis=0)[0]
    reason[one] = np.where(sat_one[one], Reason.SATURATED, Reason.DARK)
    image[one] = k_one[one]
    return g, dark_flag, flag, _relative_residual(g, S), b_all, b3, reason, image


def _solve_barsky_petrou(I: NDArray[np.float64], S: NDArray[np.float64], *,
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
    K, H, W, C = I.shape
    lc, subsets = _check_four_source(S, "barsky_petrou", dark=dark, min_signal=min_signal, saturated=saturated,
                                     residual=residual, highlight_angle=highlight_angle,
                                     light_colour=light_colour, colour_angle=colour_angle, shadow_rank=shadow_rank)
    g, dark_flag, flag, rel, b_all, b3, reason, image = _flag_step(I, S, subsets, dark, min_signal, saturated,
                                                                   white, None, saturated_mask)
    nflag = flag.sum(axis=0)
    cue = (nflag == 0) & ~(rel <= residual)  # NaN residual (Σg ≤ 0) goes to the cues
    if np.any(cue):
        ex = _explanations(I, g, S, b3, cue, highlight_angle, lc, colour_angle)
        k_s, k_h, colour_h = _rank_explanations(ex, shadow_rank)
        has_s = k_s >= 0
        has_h = k_h >= 0
        take_h = has_h & (colour_h | ~has_s)
        take_s = has_s & ~take_h
        reason[cue & take_h] = Reason.RESIDUAL_HIGHLIGHT
        image[cue & take_h] = k_h[cue & take_h]
        reason[cue & take_s] = Reason.RESIDUAL_SHADOW
        image[cue & take_s] = k_s[cue & take_s]
        reason[cue & ~take_h & ~take_s] = Reason.IMPLAUSIBLE
    return _result(_assemble(b_all, b3, reason, image), reason, image, rel, S, "barsky_petrou")


# ------------------------------------------------------------------ the robust 4-source method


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


def _noise_params(noise: Any) -> tuple[float, float]:
    """The ``noise`` option as ``(a, b)`` (None → no noise: (0, 0))."""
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


def _residual_sigma(g: NDArray[np.float64], w: NDArray[np.float64], a: float, b: float) -> NDArray[np.float64]:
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
    """Shot-noise level ``(a, 0)`` of a 4-light set, estimated from its consistency residuals.

    On an unshadowed Lambertian pixel ``r = Σ_k w_k g_k`` is pure noise, with
    ``var(r) = a Σ_k w_k² g_k / 3`` under shot noise ``var(I_c) = a·I_c``
    (:func:`noise_model`).  ``z = r / √(Σ_k w_k² g_k / 3)`` is then ``N(0, a)``
    and ``a`` is estimated from the lower quartile of ``|z|`` over the pixels
    with no dark or saturated image: ``a = (q₂₅(|z|) / Φ⁻¹(0.625))²``.  The
    quartile is robust to shadowed or highlighted pixels up to about half of
    the pixels (they make ``|z|`` larger, so the estimate errs upward: fewer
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
    if S.shape[0] != 4:
        raise ValueError(f"lights: estimate_noise needs exactly 4 lights, got {S.shape[0]}")
    m = None if mask is None else np.asarray(mask, bool)
    I = _validate_images(images, 4, m)
    g = I.mean(axis=-1)
    flag = dark_flags(g, dark, min_signal, white_level(I, m)) | saturation_flags(I, saturated)
    if saturated_mask is not None:
        flag |= np.asarray(saturated_mask, bool)
    w = null_vector(S)
    scale = np.sqrt(np.tensordot(w ** 2, np.maximum(g, 0.0), axes=1) / 3.0)
    use = ~flag.any(axis=0) & (scale > 0)
    if m is not None:
        use &= m
    if not use.any():
        return 0.0, 0.0
    z = np.abs(np.tensordot(w, g, axes=1))[use] / scale[use]
    return float((np.quantile(z, 0.25) / _Q25_ABS_NORMAL) ** 2), 0.0


def _window_median(x: NDArray[np.float64], radius: int) -> NDArray[np.float64]:
    """Median of the finite values of ``x`` (H, W) in the (2·radius+1)² window around each pixel (NaN: left
    out, also beyond the image)."""
    pad = np.pad(x, radius, mode="constant", constant_values=np.nan)
    win = np.lib.stride_tricks.sliding_window_view(pad, (2 * radius + 1, 2 * radius + 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows (only around left-out pixels)
        return np.nanmedian(win.reshape(x.shape + (-1,)), axis=-1)


def _solve_robust(I: NDArray[np.float64], S: NDArray[np.float64], *,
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
    K, H, W, C = I.shape
    lc, subsets = _check_four_source(S, "robust", dark=dark, min_signal=min_signal, saturated=saturated,
                                     residual=residual, highlight_angle=highlight_angle,
                                     light_colour=light_colour, colour_angle=colour_angle, shadow_rank=shadow_rank)
    a, b = _noise_params(noise)  # solve() has replaced "estimate" by the estimate
    if not residual <= residual_max:  # also rejects NaN
        raise ValueError(f"residual_max: expected a value >= residual ({residual}), got {residual_max}")
    if not (np.isfinite(significance) and significance >= 0):
        raise ValueError(f"significance: expected a finite number >= 0, got {significance}")
    if isinstance(support, bool) or not isinstance(support, (int, np.integer)) or not 0 <= support <= 10:
        raise ValueError(f"support: expected an integer radius in 0..10, got {support!r}")
    if not 0.0 <= crevice <= 1.0:  # also rejects NaN
        raise ValueError(f"crevice: expected a value in [0, 1] (0 disables the test), got {crevice}")
    if ambiguous not in AMBIGUOUS_CHOICES:
        raise ValueError(f"ambiguous: expected one of {AMBIGUOUS_CHOICES}, got {ambiguous!r}")
    inside = np.ones((H, W), bool) if inside is None else inside

    g, dark_flag, flag, rel, b_all, b3, reason, image = _flag_step(I, S, subsets, dark, min_signal, saturated,
                                                                   white, inside, saturated_mask)
    nflag = flag.sum(axis=0)
    w = null_vector(S)
    r = np.abs(np.tensordot(w, g, axes=1))
    sigma = _residual_sigma(g, w, a, b)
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
        ex = _explanations(I, g, S, b3, cue, highlight_angle, lc, colour_angle)
        k_s, k_h, colour_h = _rank_explanations(ex, shadow_rank)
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
        reason[crev & np.isin(reason, np.array(_VALID_REASONS))] = Reason.SUSPECT
    image[~np.isin(reason, np.array(_WITH_IMAGE))] = -1
    return _result(_assemble(b_all, b3, reason, image), reason, image, rel, S, "robust")


#: Registry of photometric-stereo methods.
METHODS: dict[str, Callable[..., CPSResult]] = {
    "least_squares": _solve_least_squares,
    "barsky_petrou": _solve_barsky_petrou,
    "robust": _solve_robust,
}

#: Keyword arguments :func:`solve` computes and passes to a method itself (not options): the white level and
#: the noise estimate over the whole image, the known saturated pixel-images, the solved pixels.
_INTERNAL = ("white", "saturated_mask", "inside")

#: Options each method takes (its keyword-only parameters, less the internal ones).
OPTIONS: dict[str, tuple[str, ...]] = {
    name: tuple(n for n, p in inspect.signature(f).parameters.items()
                if p.kind is p.KEYWORD_ONLY and n not in _INTERNAL)
    for name, f in METHODS.items()
}


def resolve_method(method: str, k: int) -> str:
    """The method :func:`solve` uses for ``method`` and ``k`` lights.

    ``"auto"`` is ``"barsky_petrou"`` for K = 4 and ``"least_squares"``
    otherwise; any other name must be in :data:`METHODS` (ValueError).
    """
    if method == "auto":
        return "barsky_petrou" if k == 4 else "least_squares"
    if method not in METHODS:
        raise ValueError(f"method: unknown {method!r}; choose from {sorted(METHODS)} or 'auto'")
    return method


def solve(images: ArrayLike, lights: ArrayLike, *, method: str = "auto", mask: ArrayLike | None = None,
          saturated_mask: ArrayLike | None = None, **options: Any) -> CPSResult:
    """Colour photometric stereo.

    Parameters
    ----------
    images : array_like, shape (K, H, W, 3)
        Linear RGB intensities (any real values; noise may make some slightly
        negative), image k lit by ``lights[k]``.  NaN / inf → ValueError
        (unless outside ``mask``).
    lights : array_like, shape (K, 3)
        Unit light vectors (surface → light) with ``L_z > 0``; K ≥ 3, rank 3.
    method : {"auto", "barsky_petrou", "robust", "least_squares"}
        ``"auto"`` (default): ``"barsky_petrou"`` for K = 4, otherwise
        ``"least_squares"``.  See the module docstring.
    mask : array_like of bool, shape (H, W), optional
        Pixels to solve; the others are invalid with :attr:`Reason.MASKED`
        (their image values, NaN included, are ignored, also for the white
        level of ``min_signal``).
    saturated_mask : array_like of bool, shape (K, H, W), optional
        Pixel-images known to be saturated (e.g. recorded at full-scale
        codes on import, ``pbrtex.datasets.Dataset.saturation_mask``).
        ``barsky_petrou`` and ``robust`` flag them saturated in addition to
        their own test (any channel ``≥ saturated``: the two are OR-ed);
        ``least_squares``, which rejects nothing, ignores it.
    **options
        ``barsky_petrou`` only: ``dark`` (default :data:`DEFAULT_DARK`),
        ``min_signal`` (:data:`DEFAULT_MIN_SIGNAL`), ``saturated``
        (:data:`DEFAULT_SATURATED`), ``residual`` (:data:`DEFAULT_RESIDUAL`),
        ``highlight_angle`` (radians, :data:`DEFAULT_HIGHLIGHT_ANGLE`),
        ``light_colour`` (RGB, default white), ``colour_angle`` (radians,
        :data:`DEFAULT_COLOUR_ANGLE`), ``shadow_rank`` (``"facing"`` or
        ``"deficit"``, :data:`DEFAULT_SHADOW_RANK`).  ``robust``: the same
        (``residual`` is its floor, default :data:`DEFAULT_ROBUST_RESIDUAL`)
        and ``residual_max`` (:data:`DEFAULT_RESIDUAL`), ``noise`` (None,
        ``(a, b)`` or ``"estimate"``, :data:`DEFAULT_NOISE`), ``significance``
        (:data:`DEFAULT_SIGNIFICANCE`), ``support`` (pixels,
        :data:`DEFAULT_SUPPORT`), ``crevice`` (:data:`DEFAULT_CREVICE`, 0
        disables), ``ambiguous`` (:data:`AMBIGUOUS_CHOICES`,
        :data:`DEFAULT_AMBIGUOUS`).

    Returns
    -------
    CPSResult

    References
    ----------
    Woodham (1980) for least squares, Barsky & Petrou (2003) for the
    4-source method (full references in the module docstring).

    Examples
    --------
    Four images of one tilted facet (``p = 0.2``, ``q = −0.1``, grey albedo
    0.5 in image units) under the symmetric rig:

    >>> import numpy as np
    >>> from pbrtex import cps
    >>> from pbrtex.conventions import light_vector, normal_from_gradient
    >>> lights = light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    >>> n = normal_from_gradient(np.full((2, 2), 0.2), np.full((2, 2), -0.1))
    >>> images = np.stack([np.repeat(0.5 * (n @ L)[..., None], 3, axis=-1) for L in lights])
    >>> res = cps.solve(images, lights)
    >>> res.method, bool(res.valid.all())
    ('barsky_petrou', True)
    >>> np.round([res.p[0, 0], res.q[0, 0], res.albedo[0, 0, 0]], 6).tolist()
    [0.2, -0.1, 0.5]
    """
    S = validate_lights(lights, "lights", min_count=3)
    m = None
    if mask is not None:
        m = np.asarray(mask)
        if m.dtype != bool:
            raise ValueError(f"mask: expected a boolean array, got dtype {m.dtype}")
        if m.shape != np.shape(images)[1:3]:
            raise ValueError(f"mask: expected shape {np.shape(images)[1:3]} (H, W), got {m.shape}")
    I = _validate_images(images, S.shape[0], m)
    sm = None
    if saturated_mask is not None:
        sm = np.asarray(saturated_mask)
        if sm.dtype != bool:
            raise ValueError(f"saturated_mask: expected a boolean array, got dtype {sm.dtype}")
        if sm.shape != I.shape[:3]:
            raise ValueError(f"saturated_mask: expected shape {I.shape[:3]} (K, H, W), got {sm.shape}")
    method = resolve_method(method, S.shape[0])
    if not OPTIONS[method] and options:
        raise ValueError(f"options: method {method!r} takes no options, got {sorted(options)}")
    unknown = set(options) - set(OPTIONS[method])
    if unknown:
        raise ValueError(f"options: unknown {sorted(unknown)}; known: {sorted(OPTIONS[method])}")
    solver = METHODS[method]
    halo = 0
    inside = np.ones(I.shape[1:3], bool) if m is None else m
    if method in ("barsky_petrou", "robust"):
        # the white level is global (over the solved pixels), also when solving in blocks
        options = dict(options, white=white_level(I, m))
    if method == "robust":
        noise = options.get("noise", DEFAULT_NOISE)
        if isinstance(noise, str):
            if noise != "estimate":
                raise ValueError(f"noise: expected None, 'estimate' or two numbers (a, b), got {noise!r}")
            flags = {k: options[k] for k in ("dark", "min_signal", "saturated") if k in options}
            if S.shape[0] == 4:  # (otherwise the solver says what is wrong)
                options["noise"] = estimate_noise(I, S, m, saturated_mask=sm, **flags)
        # neighbourhood tests: blocks overlap by the largest window radius
        support = options.get("support", DEFAULT_SUPPORT)
        halo = max(support if isinstance(support, (int, np.integer)) else 0,
                   _CREVICE_RADIUS if options.get("crevice", DEFAULT_CREVICE) else 0)
    H = I.shape[1]
    rows = max(1, _BLOCK_PIXELS // max(I.shape[2], 1))

    def block(r0: int, r1: int) -> CPSResult:
        lo, hi = max(0, r0 - halo), min(H, r1 + halo)
        extra: dict[str, Any] = {"inside": inside[lo:hi]} if method == "robust" else {}
        if sm is not None and method in ("barsky_petrou", "robust"):
            extra["saturated_mask"] = sm[:, lo:hi]
        part = solver(I[:, lo:hi], S, **options, **extra)
        if (lo, hi) == (r0, r1):
            return part
        cut = {f: getattr(part, f)[r0 - lo:r1 - lo] for f in _FIELDS}
        return CPSResult(**cut, lights=S.copy(), method=method)

    if H <= rows:
        res = block(0, H)
    else:  # large images: solve in row blocks (bounded memory)
        parts = [block(r0, min(H, r0 + rows)) for r0 in range(0, H, rows)]
        cat = {f: np.concatenate([getattr(r, f) for r in parts], axis=0) for f in _FIELDS}
        res = CPSResult(**cat, lights=S.copy(), method=method)
    if m is None or m.all():
        return res
    out = {f: getattr(res, f).copy() for f in _FIELDS}
    for f in ("albedo", "normal", "p", "q", "residual"):
        out[f][~m] = np.nan
    out["valid"][~m] = False
    out["code"][~m] = encode_code(Reason.MASKED)
    return CPSResult(**out, lights=S.copy(), method=method)


_FIELDS = ("albedo", "normal", "p", "q", "valid", "code", "residual")


#: Pixels per block when solving large images (bounds the memory to ~1 GB).
_BLOCK_PIXELS = 1 << 16
