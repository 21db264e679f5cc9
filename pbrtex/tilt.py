"""The light's tilt from one image: its axis (tilt modulo π) and, where the relief allows, its sense.

Project issue 21; docs/DESIGN.md §7 ("Tilt from one image").  Pure functions on numpy arrays;
angles in radians (world frame of :mod:`pbrtex.conventions`: x = +col, y = −row, tilt
counter-clockwise from +x).

**Axis** (:func:`derivative_energy_axis`).  For Lambertian shading ``I = ρ E/π n·L`` of a
surface with small slopes, ``I ≈ ρ E/π (sin ε − cos ε ∂h/∂u)`` with ``u = (cos τ, sin τ)``: the
image is the slope along the light's tilt.  For a statistically isotropic relief with height
spectrum ``S(k)`` the image spectrum is ``cos²(φ − τ) |k|² S(|k|)``, so the energy of the
directional derivative ``∂I/∂θ`` is

    E[(∂I/∂θ)²] = a + b cos 2(θ − τ),   b / a = 1/2 (for every spectrum S),

largest along the tilt axis: the structure tensor ``J = mean(∇I ∇Iᵀ)`` is that fit in closed
form (``a = (Jxx + Jyy)/2``, ``b cos 2τ = (Jxx − Jyy)/2``, ``b sin 2τ = Jxy``).  The axis is
taken from the tensor of gradients clipped at their median length, so that sparse strong albedo
edges weigh no more than shading, on the image over its local mean (default).  The plain
tensor's ``b/a`` is the confidence: at most about 1/2 for an isotropic relief (less where albedo
or noise adds isotropic energy), near 1 where the texture's own direction dominates (ridges):
the axis is then the texture's and the estimate says *not identifiable*.  Its sampling error is
a block jackknife.  ∇I → −∇I under a 180° turn of the image, so the axis says nothing of the
sense.

**Sense** (:func:`skew_sense`).  Given the test image and the images predicted (from the
photometric set) under τ and τ + π, compare statistics that tell the two apart: the skewness of
the directional derivative ``∂I/∂u`` along ``u = (cos τ, sin τ)`` (odd under a 180° turn of the
image; first order ``−cos ε ∂²h/∂u²``: polar relief, bumps against pits) and the skewness of the
intensity (first order ``−∂h/∂u``: asymmetric slopes, sawtooth ridges across the axis).  Their
block-jackknife covariance measures how far apart the two predictions are in noise units; below
Hotelling's critical value the answer is 0, *not identifiable* (a relief statistically unchanged by a
180° turn and by h → −h), otherwise the sign of the test's position between the predictions.

Normalisations (:data:`NORMALISATIONS`): ``"linear"`` (I; the sense's default), ``"log"``
(pixels ≤ 0 dropped), ``"local_mean"`` (I over its masked Gaussian local mean; the axis'
default).  Pixels flagged invalid or non-finite never enter a statistic: their values do not
matter.

The estimators are entries of :data:`pbrtex.registry.TILT_ESTIMATORS`, registered when this
module is imported, as a plug-in registers its own: ``derivative_energy_axis`` and
``lattice_contrast_axis`` (kind ``"axis"``), ``skew_sense`` (kind ``"sense"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage, stats

from .conventions import finite_pixels
from .features import GREY_METHODS
from .registry import register_tilt

__all__ = [
    "NORMALISATIONS",
    "AxisEstimate",
    "SenseEstimate",
    "grey_image",
    "normalise",
    "cell_gradient",
    "block_index",
    "derivative_energy_axis",
    "lattice_contrast_axis",
    "axis_error",
    "sense_statistics",
    "skew_sense",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# ----------------------------------------------------------------------------- preparation

def grey_image(image: ArrayLike, valid: ArrayLike | None = None, *, grey: str = "luminance",
               name: str = "image") -> tuple[FloatArray, BoolArray]:
    """A grey image and its valid pixels.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
        Linear intensities (any scale); NaN or ±inf marks an invalid pixel (any channel).
    valid : array_like of bool, shape (H, W), optional
        Pixels to use (default all); combined with the finite ones.
    grey : str
        For ``C = 3``: a key of :data:`pbrtex.features.GREY_METHODS` (default luminance).
    name : str
        Argument name for messages.

    Returns
    -------
    grey : ndarray, shape (H, W), float64
        0 at invalid pixels.
    valid : ndarray of bool, shape (H, W)
    """
    a = np.asarray(image, dtype=np.float64)
    if a.ndim == 3 and a.shape[-1] == 1:
        a = a[..., 0]
    if a.ndim == 3:
        if a.shape[-1] != 3:
            raise ValueError(f"{name}: expected (H, W) or (H, W, 3), got shape {a.shape}")
        if grey not in GREY_METHODS:
            raise ValueError(f"grey: unknown method {grey!r}; choose one of {sorted(GREY_METHODS)}")
        ok = finite_pixels(a)
        g = GREY_METHODS[grey](np.where(ok[..., None], a, 0.0))
    elif a.ndim == 2:
        ok = np.isfinite(a)
        g = np.where(ok, a, 0.0)
    else:
        raise ValueError(f"{name}: expected (H, W) or (H, W, 3), got shape {a.shape}")
    if min(g.shape) < 2:
        raise ValueError(f"{name}: needs at least 2 × 2 pixels, got shape {g.shape[:2]}")
    if valid is not None:
        v = np.asarray(valid)
        if v.shape != g.shape:
            raise ValueError(f"valid: shape {v.shape} does not match {name} {g.shape}")
        ok = ok & v.astype(bool)
    return np.where(ok, g, 0.0), ok


def _linear(g: FloatArray, ok: BoolArray, window: float) -> tuple[FloatArray, BoolArray]:
    return g, ok


def _log(g: FloatArray, ok: BoolArray, window: float) -> tuple[FloatArray, BoolArray]:
    ok = ok & (g > 0)
    return np.log(np.where(ok, g, 1.0)), ok


def _local_mean(g: FloatArray, ok: BoolArray, window: float) -> tuple[FloatArray, BoolArray]:
    w = ok.astype(np.float64)
    num = ndimage.gaussian_filter(g * w, window, mode="reflect", truncate=3.0)
    den = ndimage.gaussian_filter(w, window, mode="reflect", truncate=3.0)
    mean = np.divide(num, den, out=np.zeros_like(num), where=den > 1e-6)
    ok = ok & (mean > 0)
    return np.where(ok, g / np.where(ok, mean, 1.0), 0.0), ok


#: Normalisations of the grey image before any statistic: name -> ``fn(grey, valid, window)``
#: ``-> (normalised, valid)`` (``window``: the local mean's Gaussian σ in pixels).
NORMALISATIONS: dict[str, Callable[[FloatArray, BoolArray, float], tuple[FloatArray, BoolArray]]] = {
    "linear": _linear,
    "log": _log,
    "local_mean": _local_mean,
}


def normalise(grey: FloatArray, valid: BoolArray, how: str = "linear", *, window: float = 8.0
              ) -> tuple[FloatArray, BoolArray]:
    """Apply the normalisation ``how`` (a key of :data:`NORMALISATIONS`).

    Parameters
    ----------
    grey, valid : ndarray, shape (H, W)
        From :func:`grey_image`.
    how : str
        ``"linear"``, ``"log"`` (pixels ≤ 0 become invalid) or ``"local_mean"``.
    window : float
        Gaussian σ (pixels, > 0) of the local mean (``"local_mean"`` only).

    Returns
    -------
    normalised : ndarray, shape (H, W), float64 (0 at invalid pixels)
    valid : ndarray of bool, shape (H, W)
    """
    if how not in NORMALISATIONS:
        raise ValueError(f"normalisation: unknown {how!r}; choose one of {sorted(NORMALISATIONS)}")
    if not (np.isfinite(window) and window > 0):
        raise ValueError(f"window: must be a positive number of pixels, got {window!r}")
    out, ok = NORMALISATIONS[how](grey, valid, float(window))
    return np.where(ok, out, 0.0), ok


def _smooth(g: FloatArray, ok: BoolArray, sigma: float) -> FloatArray:
    """Masked Gaussian smoothing (normalised convolution) at the valid pixels."""
    if sigma <= 0:
        return g
    w = ok.astype(np.float64)
    num = ndimage.gaussian_filter(g * w, sigma, mode="reflect", truncate=3.0)
    den = ndimage.gaussian_filter(w, sigma, mode="reflect", truncate=3.0)
    return np.where(ok, num / np.where(ok, den, 1.0), 0.0)


def cell_gradient(image: FloatArray, valid: BoolArray) -> tuple[FloatArray, FloatArray, BoolArray]:
    """World-frame gradient at the centres of the 2 × 2 pixel cells.

    ``gx = ((I[r, c+1] − I[r, c]) + (I[r+1, c+1] − I[r+1, c]))/2`` and
    ``gy = ((I[r, c] − I[r+1, c]) + (I[r, c+1] − I[r+1, c+1]))/2`` (y = −row), per pixel.
    Its frequency response ``(sin(kx/2) cos(ky/2), cos(kx/2) sin(ky/2))`` is symmetric in x and y
    and its structure tensor of an isotropic image is isotropic.

    Parameters
    ----------
    image : ndarray, shape (H, W)
    valid : ndarray of bool, shape (H, W)

    Returns
    -------
    gx, gy : ndarray, shape (H−1, W−1)
        0 where the cell is invalid.
    valid : ndarray of bool, shape (H−1, W−1)
        Cells whose four pixels are valid.
    """
    a, b, c, d = image[:-1, :-1], image[:-1, 1:], image[1:, :-1], image[1:, 1:]
    ok = valid[:-1, :-1] & valid[:-1, 1:] & valid[1:, :-1] & valid[1:, 1:]
    gx = np.where(ok, 0.5 * ((b - a) + (d - c)), 0.0)
    gy = np.where(ok, 0.5 * ((a - c) + (b - d)), 0.0)
    return gx, gy, ok


def block_index(shape: tuple[int, int], blocks: int) -> NDArray[np.int64]:
    """Block number ``(row block) · blocks + (column block)`` of each element of a ``shape`` grid
    split into ``blocks × blocks`` near-equal rectangles (the block jackknife's blocks)."""
    if not (isinstance(blocks, (int, np.integer)) and 2 <= blocks <= min(shape)):
        raise ValueError(f"blocks: must be an integer in [2, {min(shape)}] for shape {shape}, got {blocks!r}")
    rb = (np.arange(shape[0]) * blocks) // shape[0]
    cb = (np.arange(shape[1]) * blocks) // shape[1]
    return (rb[:, None] * blocks + cb[None, :]).astype(np.int64)


def _block_sums(values: list[FloatArray], ok: BoolArray, blocks: int,
                index: NDArray[np.int64] | None = None) -> FloatArray:
    """Per-block sums ``(B, 1 + len(values))``: count, then each value (valid elements only);
    ``index`` gives the elements' block numbers (default :func:`block_index` of ``ok.shape``)."""
    idx = (block_index(ok.shape, blocks) if index is None else index)[ok]
    n = blocks * blocks
    cols = [np.bincount(idx, minlength=n).astype(np.float64)]
    cols += [np.bincount(idx, weights=v[ok], minlength=n) for v in values]
    return np.stack(cols, axis=1)


def _prepare(image: ArrayLike, valid: ArrayLike | None, normalisation: str, window: float, sigma: float,
             grey: str, name: str) -> tuple[FloatArray, BoolArray]:
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ValueError(f"sigma: must be a non-negative number of pixels, got {sigma!r}")
    g, ok = grey_image(image, valid, grey=grey, name=name)
    g, ok = normalise(g, ok, normalisation, window=window)
    return _smooth(g, ok, sigma), ok


# ----------------------------------------------------------------------------------- axis

@dataclass(frozen=True)
class AxisEstimate:
    """The light's axis from one image.

    Attributes
    ----------
    tilt : float
        Axis in radians, in ``[0, π)`` (the light's tilt is ``tilt`` or ``tilt + π``).
    anisotropy : float
        ``b / a`` in ``[0, 1]`` of ``E[(∂I/∂θ)²] = a + b cos 2(θ − tilt)``: 1/2 for the first-order
        shading of an isotropic relief, less with isotropic albedo or noise, near 1 where the
        texture's own direction dominates.
    stderr : float
        Block-jackknife standard error of ``tilt`` (radians; inf when fewer than 2 blocks hold
        valid data).
    identifiable : bool
        ``min_anisotropy ≤ anisotropy ≤ max_anisotropy`` and ``stderr ≤ max_stderr``.
    n : int
        Number of valid samples used (cells or pixel pairs).
    """

    tilt: float
    anisotropy: float
    stderr: float
    identifiable: bool
    n: int


def _axis_from_components(c: FloatArray, s: FloatArray, a: FloatArray) -> FloatArray:
    return np.mod(0.5 * np.arctan2(s, c), np.pi)


def _axis_result(tot: FloatArray, per_block: FloatArray, comps: Callable[[FloatArray], tuple[FloatArray, ...]],
                 anisotropy: float, min_anisotropy: float, max_anisotropy: float, max_stderr: float) -> AxisEstimate:
    """Axis of the summed components ``tot``, its block-jackknife error from ``per_block``."""
    tilt = _axis_from_components(*comps(tot))
    used = per_block[per_block[:, 0] > 0]
    if len(used) >= 2:
        t_i = _axis_from_components(*comps(tot[None, :] - used))
        d = 0.5 * np.angle(np.exp(2j * (t_i - tilt)))  # doubled-angle differences, wrapped
        se = float(np.sqrt((len(used) - 1) / len(used) * np.sum((d - d.mean()) ** 2)))
    else:
        se = float("inf")
    ok = bool(min_anisotropy <= anisotropy <= max_anisotropy and se <= max_stderr)
    return AxisEstimate(float(tilt), float(anisotropy), se, ok, int(tot[0]))


def _check_limits(min_anisotropy: float, max_anisotropy: float, max_stderr: float, min_samples: int) -> None:
    if not (0 <= min_anisotropy <= max_anisotropy <= 1):
        raise ValueError(f"min_anisotropy, max_anisotropy: need 0 <= min <= max <= 1, got "
                         f"{min_anisotropy!r}, {max_anisotropy!r}")
    if not max_stderr > 0:
        raise ValueError(f"max_stderr: must be > 0 radians, got {max_stderr!r}")
    if not (isinstance(min_samples, (int, np.integer)) and min_samples >= 1):
        raise ValueError(f"min_samples: must be a positive integer, got {min_samples!r}")


def _tensor(t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(c, s, a)`` = ``((Jxx − Jyy)/2, Jxy, (Jxx + Jyy)/2)`` from sums (count, Σxx, Σxy, Σyy) ``(..., 4)``."""
    t = np.asarray(t, np.float64)
    xx, xy, yy = t[..., 1] / t[..., 0], t[..., 2] / t[..., 0], t[..., 3] / t[..., 0]
    return 0.5 * (xx - yy), xy, 0.5 * (xx + yy)


def derivative_energy_axis(image: ArrayLike, valid: ArrayLike | None = None, *, normalisation: str = "local_mean",
                           clip: float | None = 1.0, window: float = 8.0, sigma: float = 0.0,
                           grey: str = "luminance", blocks: int = 4, min_anisotropy: float = 0.02,
                           max_anisotropy: float = 0.6, max_stderr: float = np.radians(10.0),
                           min_samples: int = 16) -> AxisEstimate:
    """The light's axis from the directional energy of the image's derivatives (structure tensor).

    The axis is that of the tensor ``mean(g gᵀ)`` of the 2 × 2-cell gradients ``g``
    (:func:`cell_gradient`) of the normalised image, each clipped to the length
    ``clip · median |g|`` (Huber): albedo edges and speckles, few but strong, then weigh no more
    than a shading gradient (on the demo dataset this takes the mean axis error at B of T5, a
    pebble texture with one albedo per pebble, from 12° to 3°).  The anisotropy is that of the
    plain (unclipped) tensor, whose ceiling for an isotropic relief is the closed-form 1/2.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, 3)
        Linear image (any scale), camera looking down the surface normal; NaN = invalid.
    valid : array_like of bool, shape (H, W), optional
        Pixels to use (with the finite ones).
    normalisation : str
        :data:`NORMALISATIONS` key applied first.  Default ``"local_mean"``: dividing by the local
        mean cancels the gradient of a slowly varying albedo to first order
        (``∇(I/m) ≈ ∇s/s̄``), which ``"log"`` only turns into an additive term; on the demo
        dataset the three are equal within the sampling error once the gradients are clipped
        (without clipping ``"log"`` is the worst: dark pixels' log-gradients dominate).
    clip : float or None
        Gradients longer than ``clip`` times their median length are shortened to it (> 0);
        None: the plain structure tensor (the fit ``E[(∂I/∂θ)²] = a + b cos 2(θ − τ)``).
    window : float
        σ (pixels) of the ``"local_mean"`` normalisation.
    sigma : float
        σ (pixels) of a masked Gaussian pre-smoothing (0: none): the derivative's scale.
    grey : str
        Grey conversion of an RGB image (:data:`pbrtex.features.GREY_METHODS`).
    blocks : int
        The jackknife uses ``blocks × blocks`` blocks of the cell grid.
    min_anisotropy, max_anisotropy : float
        Range of the plain ``b/a`` in which the axis is called identifiable: below, no
        measurable light direction; above, more anisotropy than the light can make on an
        isotropic relief (1/2 at first order, plus sampling and higher-order terms): the
        texture's own direction dominates (ridges: close to 1).
    max_stderr : float
        Largest jackknife standard error (radians) of an identifiable axis.
    min_samples : int
        Fewest valid cells (ValueError below).

    Returns
    -------
    AxisEstimate
    """
    _check_limits(min_anisotropy, max_anisotropy, max_stderr, min_samples)
    if clip is not None and not (np.isfinite(clip) and clip > 0):
        raise ValueError(f"clip: must be a positive multiple of the median gradient or None, got {clip!r}")
    g, ok = _prepare(image, valid, normalisation, window, sigma, grey, "image")
    gx, gy, cell = cell_gradient(g, ok)
    n = int(cell.sum())
    if n < min_samples:
        raise ValueError(f"image: {n} valid 2 × 2 cells, fewer than min_samples = {min_samples}")
    plain = _block_sums([gx * gx, gx * gy, gy * gy], cell, blocks).sum(axis=0)
    c, s, a = _tensor(plain)
    anisotropy = float(np.hypot(c, s) / a) if a > 0 else 0.0
    if clip is not None:
        m = np.hypot(gx, gy)
        limit = clip * np.median(m[cell])
        f = np.where(m > limit, limit / np.where(m > limit, m, 1.0), 1.0)
        gx, gy = gx * f, gy * f
    per_block = _block_sums([gx * gx, gx * gy, gy * gy], cell, blocks)
    return _axis_result(per_block.sum(axis=0), per_block, _tensor, anisotropy, min_anisotropy, max_anisotropy,
                        max_stderr)


#: Lattice directions of :func:`lattice_contrast_axis`: (Δrow, Δcol) at 0°, 45°, 90°, 135°.
_LATTICE = ((0, 1), (-1, 1), (-1, 0), (-1, -1))


def _lattice(t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(c, s, 1)`` from sums (n0, Σd0², n45, Σd45², ...) ``(..., 8)``."""
    t = np.asarray(t, np.float64)
    D = [t[..., 2 * k + 1] / t[..., 2 * k] for k in range(4)]
    c = (D[0] - D[2]) / (D[0] + D[2])
    return c, (D[1] - D[3]) / (D[1] + D[3]), np.ones_like(c)


def lattice_contrast_axis(image: ArrayLike, valid: ArrayLike | None = None, *, distance: int = 1,
                          normalisation: str = "local_mean", window: float = 8.0, sigma: float = 0.0,
                          grey: str = "luminance", blocks: int = 4, min_anisotropy: float = 0.02,
                          max_anisotropy: float = 0.6, max_stderr: float = np.radians(10.0),
                          min_samples: int = 16) -> AxisEstimate:
    """The light's axis from the co-occurrence contrast against direction.

    The contrast (mean squared difference) ``D(θ)`` of pixel pairs at chessboard distance
    ``distance`` in the four lattice directions θ = 0°, 45°, 90°, 135° (the thesis' GLCM
    directions, here on the normalised float image) gives ``cos 2τ ∝ (D0 − D90)/(D0 + D90)`` and
    ``sin 2τ ∝ (D45 − D135)/(D45 + D135)`` (each pair has one length, so each ratio is
    ``b/a`` of its length times the harmonic).  The two ratios' ``b/a`` are equal only where the
    contrast's anisotropy does not depend on the pair's length (small distances on a smooth
    image): a cruder, GLCM-like cross-check of :func:`derivative_energy_axis`, without its
    clipping.  The anisotropy reported is ``hypot`` of the two ratios (ceiling 1/2 for an
    isotropic relief at small distances).  Parameters as :func:`derivative_energy_axis`;
    ``distance`` ≥ 1 pixels.  Returns :class:`AxisEstimate` (``n``: pairs at 0°).
    """
    _check_limits(min_anisotropy, max_anisotropy, max_stderr, min_samples)
    if not (isinstance(distance, (int, np.integer)) and distance >= 1):
        raise ValueError(f"distance: must be a positive integer, got {distance!r}")
    g, ok = _prepare(image, valid, normalisation, window, sigma, grey, "image")
    H, W = g.shape
    d = int(distance)
    if d >= min(H, W):
        raise ValueError(f"distance: {d} does not fit the image {g.shape}")
    # Every pair inside the image in each direction (so a 180° turn of the image gives the same
    # sums); a pair's block is its origin pixel's.
    full = block_index((H, W), blocks)

    def span(step: int, size: int) -> tuple[slice, slice]:
        return ((slice(0, size), slice(0, size)) if step == 0 else
                (slice(0, size - d), slice(d, size)) if step > 0 else (slice(d, size), slice(0, size - d)))

    sums = []
    for dr, dc in _LATTICE:
        (ro, rp), (co, cp) = span(dr, H), span(dc, W)
        a, b = (ro, co), (rp, cp)
        sums.append(_block_sums([(g[b] - g[a]) ** 2], ok[a] & ok[b], blocks, full[a]))
    per_block = np.concatenate(sums, axis=1)  # n0, Σd0², n45, Σd45², ...
    tot = per_block.sum(axis=0)
    if min(tot[0::2]) < min_samples:
        raise ValueError(f"image: {int(min(tot[0::2]))} valid pixel pairs in some direction, fewer than "
                         f"min_samples = {min_samples}")
    c, s, _ = _lattice(tot)
    return _axis_result(tot, per_block[np.all(per_block[:, 0::2] > 0, axis=1)], _lattice, float(np.hypot(c, s)),
                        min_anisotropy, max_anisotropy, max_stderr)


def axis_error(estimate: ArrayLike, tilt: ArrayLike) -> FloatArray:
    """Angle between an axis and a tilt modulo π, in ``[0, π/2]`` (radians)."""
    d = np.mod(np.asarray(estimate, np.float64) - np.asarray(tilt, np.float64), np.pi)
    return np.minimum(d, np.pi - d)


# ----------------------------------------------------------------------------------- sense

class SenseEstimate(NamedTuple):
    """The light's sense along a known axis.

    Attributes
    ----------
    sense : int
        +1: the light is at the tilt of the first prediction (τ); −1: at τ + π; 0: not
        identifiable (the predictions' statistics do not differ by more than their sampling
        noise: parameter ``alpha`` of :func:`skew_sense`).
    margin : float
        Position of the test's statistics between the predictions', ``+1`` at τ's and ``−1`` at
        τ + π's (Mahalanobis projection; its sign is the sense when decided).
    separation : float
        Distance between the two predictions' statistics in units of its block-jackknife noise.
    """

    sense: int
    margin: float
    separation: float


def _skew(t: FloatArray, k: int) -> FloatArray:
    """Skewness from block sums (count, Σx, Σx², Σx³) at columns ``k .. k+3`` of ``t`` (B, ·)."""
    n, s1, s2, s3 = t[:, k], t[:, k + 1], t[:, k + 2], t[:, k + 3]
    m = s1 / n
    m2 = s2 / n - m * m
    m3 = s3 / n - 3 * m * s2 / n + 2 * m ** 3
    return np.divide(m3, m2 ** 1.5, out=np.zeros_like(m3), where=m2 > 0)


def _sense_sums(image: ArrayLike, valid: ArrayLike | None, tilt: float, normalisation: str, window: float,
                sigma: float, grey: str, blocks: int, name: str, min_samples: int) -> FloatArray:
    """Per-block power sums ``(B, 8)`` of the intensity and of ∂I/∂u (each: n, Σx, Σx², Σx³)."""
    g, ok = _prepare(image, valid, normalisation, window, sigma, grey, name)
    gx, gy, cell = cell_gradient(g, ok)
    if int(cell.sum()) < min_samples:
        raise ValueError(f"{name}: {int(cell.sum())} valid 2 × 2 cells, fewer than min_samples = {min_samples}")
    du = np.cos(tilt) * gx + np.sin(tilt) * gy
    # Centre first (the global means), so the raw power sums do not cancel.
    gi = g - g[ok].mean()
    du = du - du[cell].mean()
    return np.concatenate([_block_sums([gi, gi ** 2, gi ** 3], ok, blocks),
                           _block_sums([du, du ** 2, du ** 3], cell, blocks)], axis=1)


def _stats(t: FloatArray) -> FloatArray:
    t = np.atleast_2d(t)
    return np.stack([_skew(t, 0), _skew(t, 4)], axis=1)


def sense_statistics(image: ArrayLike, tilt: float, valid: ArrayLike | None = None, *,
                     normalisation: str = "linear", window: float = 8.0, sigma: float = 0.0,
                     grey: str = "luminance") -> FloatArray:
    """The two statistics :func:`skew_sense` compares: ``[skewness of I, skewness of ∂I/∂u]``
    ``(2,)`` with ``u = (cos tilt, sin tilt)``, after the normalisation (``I`` stands for the
    normalised image).  Under a 180° turn of the image the second changes sign, the first not."""
    tilt = _check_tilt(tilt)
    return _stats(_sense_sums(image, valid, tilt, normalisation, window, sigma, grey, 4, "image", 1)
                  .sum(axis=0))[0]


def _check_tilt(tilt: float) -> float:
    t = np.asarray(tilt, dtype=np.float64)
    if t.shape != () or not np.isfinite(t):
        raise ValueError(f"tilt: expected one finite angle in radians, got {tilt!r}")
    return float(t)


def skew_sense(test_image: ArrayLike, predicted_tau: ArrayLike, predicted_tau_plus_180: ArrayLike,
               valid: ArrayLike | None = None, *, tilt: float, valid_predicted: ArrayLike | None = None,
               normalisation: str = "linear", window: float = 8.0, sigma: float = 0.0, grey: str = "luminance",
               blocks: int = 4, alpha: float = 0.01, min_samples: int = 64) -> SenseEstimate:
    """τ or τ + π: the skewness of the intensity and of ∂I/∂u of the test image against the two
    predicted images'.

    Parameters
    ----------
    test_image : array_like, shape (H, W) or (H, W, 3)
        The image whose light's sense is wanted (linear, any scale); NaN = invalid.
    predicted_tau, predicted_tau_plus_180 : array_like, shape (H', W') or (H', W', 3)
        The images predicted under tilt ``tilt`` and ``tilt + π`` (same shape as each other; any
        shape relative to the test, as only statistics are compared); NaN = not predicted.
    valid : array_like of bool, shape (H, W), optional
        Test pixels to use.
    tilt : float
        τ in radians (the axis direction ``u = (cos τ, sin τ)`` of the derivative).
    valid_predicted : array_like of bool, shape (H', W'), optional
        Prediction pixels to use (with the finite ones of both predictions).
    normalisation, window, sigma, grey
        As :func:`derivative_energy_axis`; the default ``"linear"`` (``"log"`` makes the skewness
        that of the few darkest pixels; ``"local_mean"`` does as well as ``"linear"`` on the test
        reliefs).
    blocks : int
        The predictions' noise is the block jackknife over ``blocks × blocks`` blocks (the same
        blocks in both, so the covariance of their difference includes their correlation).
    alpha : float
        In (0, 1): the chance that two predictions whose statistics are equal in expectation (a
        relief that cannot tell τ from τ + π) are called different.  The decision needs a
        separation ``s`` with ``s²`` above Hotelling's ``T²`` quantile ``p(m−1)/(m−p) ·
        F(1−alpha; p, m−p)`` for ``p = 2`` statistics and ``m`` jackknife blocks (3.7 noise
        units for the default 16 blocks); below it the sense is 0.
    min_samples : int
        Fewest valid cells in each image (ValueError below).

    Returns
    -------
    SenseEstimate
        ``(sense, margin, separation)``.
    """
    tilt = _check_tilt(tilt)
    if not (isinstance(alpha, (float, int)) and 0 < alpha < 1):
        raise ValueError(f"alpha: must be in (0, 1), got {alpha!r}")
    pa, pb = np.asarray(predicted_tau, np.float64), np.asarray(predicted_tau_plus_180, np.float64)
    if pa.shape != pb.shape:
        raise ValueError(f"predicted_tau_plus_180: shape {pb.shape} differs from predicted_tau's {pa.shape}")
    both = finite_pixels(pa if pa.ndim == 3 else pa[..., None]) & finite_pixels(pb if pb.ndim == 3 else pb[..., None])
    if valid_predicted is not None:
        vp = np.asarray(valid_predicted)
        if vp.shape != both.shape:
            raise ValueError(f"valid_predicted: shape {vp.shape} does not match the predictions {both.shape}")
        both = both & vp.astype(bool)
    opts = dict(normalisation=normalisation, window=window, sigma=sigma, grey=grey, min_samples=min_samples)
    test = _stats(_sense_sums(test_image, valid, tilt, blocks=blocks, name="test_image", **opts).sum(axis=0))[0]
    # The two predictions on the same valid pixels (the log may drop a pixel in one of them only).
    ta = _sense_sums(pa, both, tilt, blocks=blocks, name="predicted_tau", **opts)
    tb = _sense_sums(pb, both, tilt, blocks=blocks, name="predicted_tau_plus_180", **opts)
    sa, sb = _stats(ta.sum(axis=0))[0], _stats(tb.sum(axis=0))[0]
    delta = sa - sb
    used = (ta[:, 0] > 0) & (tb[:, 0] > 0) & (ta[:, 4] > 0) & (tb[:, 4] > 0)
    p = 2
    if used.sum() < p + 2:
        raise ValueError(f"predictions: valid data in only {int(used.sum())} of {blocks * blocks} blocks; "
                         f"the jackknife needs at least {p + 2}")
    d_i = _stats(ta.sum(axis=0) - ta[used]) - _stats(tb.sum(axis=0) - tb[used])
    m = len(d_i)
    cov = (m - 1) / m * (d_i - d_i.mean(axis=0)).T @ (d_i - d_i.mean(axis=0))
    prec = np.linalg.pinv(cov)
    q = float(delta @ prec @ delta)
    separation = float(np.sqrt(max(q, 0.0)))
    margin = float(2.0 * (test - 0.5 * (sa + sb)) @ prec @ delta / q) if q > 0 else 0.0
    critical = np.sqrt(p * (m - 1) / (m - p) * stats.f.ppf(1.0 - alpha, p, m - p))
    sense = int(np.sign(margin)) if separation > critical else 0
    return SenseEstimate(sense, margin, separation)


# ----------------------------------------------------------------------------- registration

register_tilt("derivative_energy_axis", "axis", derivative_energy_axis,
              description="axis (tilt mod 180°) from the structure tensor of the normalised image: "
                          "E[(dI/dθ)²] = a + b cos 2(θ − τ); confidence b/a")
register_tilt("lattice_contrast_axis", "axis", lattice_contrast_axis,
              description="axis from the pixel-pair contrast at 0/45/90/135° (GLCM directions)")
register_tilt("skew_sense", "sense", skew_sense,
              description="sense (τ or τ+180°) from the skewness of I and of dI/du against the two "
                          "predictions'; 0 where they differ by less than their noise")
