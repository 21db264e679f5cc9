"""Shared pieces of the photometric-stereo stage (docs/DESIGN.md §4): the per-pixel codes, the
result, the input checks, the flags and the least-squares algebra that every method of
:mod:`pbrtex.cps` — and a plug-in method — builds on.

Image model (docs/DESIGN.md §2): an unshadowed Lambertian pixel has, per colour channel
``c``, ``I_c = L · b_c`` with ``b_c = ρ_c (E/π) n̂`` (footprint mean of it for a
real camera pixel).  Stacking the K photometric images gives ``I_c = S b_c``
with the ``(K, 3)`` light matrix ``S`` whose rows are the light vectors ``L_k``
(surface → light, :func:`pbrtex.conventions.light_vector`).

Estimates (:func:`make_result`, the same for every built-in method):

* ``b_c = S⁺ I_c`` per channel (``S⁺`` the pseudo-inverse; with 3 images the
  inverse), computed from the images used at that pixel (:func:`lstsq_b`);
* the **normal** from the grey vector ``b̄ = mean_c b_c`` (equivalently
  ``S⁺`` applied to the grey image ``g = mean_c I_c``): ``n̂ = b̄/|b̄|``;
* the **albedo** per channel as the projection ``ρ_c = b_c · n̂`` on that common
  normal.  For a noiseless Lambertian pixel ``b_c ∥ n̂`` and this is ``|b_c|``;
  with noise the projection does not pick up the noise components orthogonal
  to the normal (so it is not biased upward like ``|b_c|``) and it can be
  slightly negative in a channel whose albedo is ≈ 0.  Albedo is in *image
  units* (``ρ·E/π``) so :func:`pbrtex.relight.render` reproduces intensities;
* ``p, q`` from the normal (:func:`pbrtex.conventions.gradient_from_normal`).

Per-pixel codes: ``code = 10 · reason + k`` where ``k`` is the rejected image
(its index in ``images``) for reasons 1–4 and 0 otherwise (so 0 = all images
used, 12 = image 2 dark, 23 = image 3 saturated, 31 = image 1 residual-shadow,
40 = image 0 residual-highlight, 50 = two or more flagged, 60 = implausible,
70 = masked, 80 = ambiguous, 90 = suspect, 100 = solved from a subset without
several images); see :class:`Reason`,
:func:`encode_code` and :func:`decode_code`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..conventions import gradient_from_normal, unit_lights

__all__ = [
    "Reason",
    "CPSResult",
    "RESULT_FIELDS",
    "WITH_IMAGE",
    "VALID_REASONS",
    "encode_code",
    "decode_code",
    "validate_lights",
    "check_images",
    "null_vector",
    "symmetric_gradient",
    "white_level",
    "dark_flags",
    "saturation_flags",
    "lstsq_b",
    "normal_albedo",
    "relative_residual",
    "make_result",
    "DEFAULT_DARK",
    "DEFAULT_MIN_SIGNAL",
    "DEFAULT_SATURATED",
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

#: A light vector whose norm is 1 within this (4 ulp: the rounding of a normalised float64 vector, at most
#: 1.5 ulp measured) is used as given by :func:`validate_lights`, so that normalising it again does not move
#: its last bits (and every result computed from exactly normalised lights stays what it was).
_ROUNDING = 4 * float(np.finfo(np.float64).eps)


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
    #: un-reconstructable (``robust``, ``robust_k``): neighbourhood evidence that a second image is shadowed in
    #: part (a dark image next to a pixel with one flagged image, or a crevice)
    SUSPECT = 9
    #: reconstructed from a subset of at least 3 images with two or more left out, or one whose index is
    #: above 9 (methods for K > 4 lights, ``robust_k``): code 100
    SUBSET = 10



#: The reasons whose code carries the rejected image (1–4).
WITH_IMAGE = (Reason.DARK, Reason.SATURATED, Reason.RESIDUAL_SHADOW, Reason.RESIDUAL_HIGHLIGHT)
#: The reasons of a reconstructed pixel.
VALID_REASONS = (Reason.OK,) + WITH_IMAGE + (Reason.SUBSET,)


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
    has = np.isin(r, np.array(WITH_IMAGE, dtype=np.int16))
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
    has = np.isin(reason, np.array(WITH_IMAGE))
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


#: The per-pixel fields of a :class:`CPSResult` (``(H, W, ...)`` arrays), in order.
RESULT_FIELDS = ("albedo", "normal", "p", "q", "valid", "code", "residual")


# ----------------------------------------------------------------------------
# input checks


def validate_lights(lights: ArrayLike, name: str = "lights", *, min_count: int = 1) -> NDArray[np.float64]:
    """Check light vectors (:func:`pbrtex.conventions.unit_lights`): shape ``(K, 3)``, finite, unit
    within :data:`pbrtex.conventions.UNIT_TOLERANCE` (1e-3: the directions shipped with a real
    capture have norms 1 ± 4·10⁻⁵), above the horizon.

    Vectors off unit length by more than the rounding of a normalised vector are divided by their
    norms; the others are returned as given (bit for bit).

    Returns
    -------
    ndarray, shape (K, 3), float64
        Unit vectors.
    """
    S = unit_lights(lights, name, min_count=min_count)
    given = np.asarray(lights, dtype=np.float64).reshape(S.shape)
    keep = np.abs(np.linalg.norm(given, axis=1) - 1.0) <= _ROUNDING
    return np.where(keep[:, None], given, S)


def check_images(images: ArrayLike, k: int, mask: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
    """Check a photometric set and return it as float64.

    Parameters
    ----------
    images : array_like, shape (K, H, W, 3)
        Real numbers, finite (inside ``mask``).
    k : int
        The number of lights (K must equal it).
    mask : ndarray of bool, shape (H, W), optional
        The pixels used; the values elsewhere (NaN allowed) are replaced by 0.

    Returns
    -------
    ndarray, shape (K, H, W, 3), float64
    """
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


def lstsq_b(pinv: NDArray[np.float64], I: NDArray[np.float64]) -> NDArray[np.float64]:
    """``b_c = pinv · I_c``: pinv (3, K), I (K, H, W, C) → (H, W, C, 3)."""
    return np.einsum("xk,khwc->hwcx", pinv, I, optimize=True)


def normal_albedo(b: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Normal from the grey vector, albedo by projection, physical mask.

    Parameters
    ----------
    b : ndarray, shape (H, W, C, 3)
        ``b_c`` per pixel and channel.

    Returns
    -------
    normal : ndarray, shape (H, W, 3)
        ``b̄ / |b̄|`` (``b̄ = mean_c b_c``).
    albedo : ndarray, shape (H, W, C)
        ``b_c · n̂``.
    physical : ndarray of bool, shape (H, W)
        ``|b̄|`` finite and > 0 and ``n_z > 0``.
    """
    bg = b.mean(axis=2)  # (H, W, 3)
    norm = np.linalg.norm(bg, axis=-1)
    ok = (norm > 0) & np.isfinite(norm)
    with np.errstate(divide="ignore", invalid="ignore"):
        n = bg / np.where(ok, norm, 1.0)[..., None]
    ok &= n[..., 2] > 0
    albedo = np.einsum("hwcx,hwx->hwc", b, n)
    return n, albedo, ok


def relative_residual(g: NDArray[np.float64], S: NDArray[np.float64]) -> NDArray[np.float64]:
    """Relative residual of grey images ``g`` (K, H, W) under lights ``S`` (K, 3): for K = 4
    ``|Σ_k w_k g_k| / Σ_k g_k`` (:func:`null_vector`), otherwise ``‖g − S S⁺ g‖₂ / Σ_k g_k``; NaN where
    ``Σ g ≤ 0``."""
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


def make_result(b: NDArray[np.float64], reason: NDArray[np.int16], image: NDArray[np.int16],
                residual: NDArray[np.float64], S: NDArray[np.float64], method: str) -> CPSResult:
    """The :class:`CPSResult` of ``b`` (H, W, C, 3) with the decided ``reason`` and rejected ``image``
    (H, W) per pixel: a pixel with a valid reason whose solution is not physical becomes
    :attr:`Reason.IMPLAUSIBLE`; invalid pixels are NaN."""
    n, albedo, phys = normal_albedo(b)
    reason = reason.copy()
    valid = np.isin(reason, np.array(VALID_REASONS)) & phys
    reason[~valid & np.isin(reason, np.array(VALID_REASONS))] = Reason.IMPLAUSIBLE
    code = encode_code(reason, np.where(valid, image, -1))
    n = np.where(valid[..., None], n, np.nan)
    albedo = np.where(valid[..., None], albedo, np.nan)
    p, q = gradient_from_normal(n)
    return CPSResult(albedo=albedo, normal=n, p=p, q=q, valid=valid, code=code,
                     residual=residual, lights=S.copy(), method=method)
