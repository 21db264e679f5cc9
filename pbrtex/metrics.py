"""Error measures of the thesis' chapter 6 (docs/DESIGN.md §6).

Image error
    Per pixel, the Euclidean colour difference ΔE in CIE 1976 L*u*v*
    (:func:`colour_difference`).  Linear RGB radiance (sRGB primaries, D65
    white) is converted to XYZ with colour-science, scaled so that ``Y = 1`` at
    the radiance ``white_radiance`` — the radiance of a white Lambertian facet
    facing the light, ``E/π`` (with pbrtex's default irradiance ``E = π`` that
    is ``1.0``) — and then to L*u*v* relative to the D65 white.  An image's
    error (:func:`image_error`) is the mean of the squared ΔE over the pixels
    usable in both images — what the thesis calls the "MSE" — together with
    the mean ΔE.

Shape error
    256-bin probability distributions of ``p`` and ``q`` on ``[−1, 1]``
    (:func:`gradient_pdf`), the mean squared difference between two of them
    (:func:`pdf_mse`), the per-pixel mean squared difference of ``p`` and ``q``
    (:func:`shape_errors`), the AASR difference (:func:`aasr_difference`) and,
    with ground truth, the angle between normals (:func:`angular_error`, in
    radians; :func:`mean_angular_error_deg` for reports).

NaN policy
    Every measure takes an optional ``valid`` mask.  A pixel counts only where
    ``valid`` is True *and* every input value at that pixel is finite, so NaN
    (pbrtex's marker of an unpredictable or unreconstructed pixel) is always
    excluded and never propagates.  A measure with no usable pixel returns NaN
    (and ``n = 0`` where a count is reported); it does not raise.

Photometric stereo against the truth
    How well the rejection codes of a CPS result find the truly shadowed pixels
    (:func:`shadow_detection`, from the true lit fractions) and the truly
    highlighted pixel-images (:func:`highlight_detection`, from the true
    specular shares): the ``truth.cps`` rows of the evaluation.

Bad input (arrays of different shapes, wrong channel count, a mask of the
wrong shape, a non-positive ``white_radiance``) raises :class:`ValueError`
naming the argument.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import cps
from .conventions import aasr, finite_pixels

__all__ = [
    "shadow_detection",
    "SHADOW_DETECTION_MEASURES",
    "highlight_detection",
    "HIGHLIGHT_DETECTION_MEASURES",
    "HIGHLIGHT_SHARE",
    "D65",
    "ImageError",
    "linear_rgb_to_xyz",
    "linear_rgb_to_luv",
    "colour_difference",
    "image_error",
    "luv_image",
    "luv_error",
    "gradient_pdf",
    "outside_fraction",
    "pdf_mse",
    "shape_errors",
    "aasr_difference",
    "angular_error",
    "mean_angular_error",
    "mean_angular_error_deg",
]

#: CIE 1931 2° chromaticity of illuminant D65, the white of sRGB and of L*u*v*.
D65: NDArray[np.float64] = np.array([0.3127, 0.3290])


@dataclass(frozen=True)
class ImageError:
    """Error between two colour images.

    Attributes
    ----------
    mse : float
        Mean of the squared per-pixel ΔE (L*u*v* units²) — the thesis' "MSE".
    mean : float
        Mean per-pixel ΔE (L*u*v* units).
    n : int
        Number of pixels used (valid and finite in both images).
    """

    mse: float
    mean: float
    n: int


# ----------------------------------------------------------------- colour

def _rgb(a: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"{name}: expected linear RGB of shape (..., 3), got shape {arr.shape}")
    return arr


def linear_rgb_to_xyz(rgb: ArrayLike, white_radiance: float = 1.0) -> NDArray[np.float64]:
    """CIE XYZ of linear RGB radiance (sRGB primaries, D65), with ``Y = 1`` at ``white_radiance``.

    Parameters
    ----------
    rgb : array_like, shape ``(..., 3)``
        Linear (not gamma-encoded) RGB radiance.  Any real values; NaN passes
        through as NaN.
    white_radiance : float
        Radiance of the reference white, ``E/π`` (> 0).  ``(w, w, w)`` maps to
        the D65 white with ``Y = 1``.

    Returns
    -------
    ndarray, shape ``(..., 3)``
    """
    arr = _rgb(rgb, "rgb")
    _check_white(white_radiance)
    return _xyz(arr, white_radiance)


def _check_white(white_radiance: float) -> None:
    if not np.isfinite(white_radiance) or white_radiance <= 0:
        raise ValueError(f"white_radiance must be a finite number > 0, got {white_radiance!r}")


def _xyz(arr: NDArray[np.float64], white_radiance: float) -> NDArray[np.float64]:
    """``(arr / w) @ Mᵀ`` with colour-science's sRGB matrix M; ``arr`` float64 ``(..., 3)``.

    ``colour.RGB_to_XYZ(x, RGB_COLOURSPACES["sRGB"], illuminant=None, apply_cctf_decoding=False)``
    is this product.  The matrix is passed as a C-contiguous ``Mᵀ`` and the pixels as one
    ``(N, 3)`` block: numpy's matmul with the transposed view ``M.T`` takes a generic loop
    about 25× slower, with the same result (measured on the thesis-scale images: bitwise
    equal).  Each output row depends only on its input row, so converting an image and
    cropping it equals converting the crop.
    """
    x = arr if white_radiance == 1.0 else arr / white_radiance  # x / 1.0 is x exactly
    with np.errstate(invalid="ignore", over="ignore"):
        return (x.reshape(-1, 3) @ _constants()[0]).reshape(arr.shape)


def _constants() -> tuple[NDArray[np.float64], float, float, float]:
    """``(Mᵀ, Y_n, 4 X_n/D_n, 9 Y_n/D_n)`` with ``D_n = X_n + 15 Y_n + 3 Z_n``: the sRGB→XYZ
    matrix (transposed, C-contiguous) and the D65 white of L*u*v*, from colour-science (once)."""
    global _CONSTANTS
    if _CONSTANTS is None:
        import colour

        m = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_RGB_to_XYZ, np.float64)
        xr, yr, zr = (float(v) for v in colour.xyY_to_XYZ(colour.xy_to_xyY(D65)))
        dr = xr + 15 * yr + 3 * zr
        _CONSTANTS = (np.ascontiguousarray(m.T), yr, 4 * (xr / dr), 9 * (yr / dr))
    return _CONSTANTS


_CONSTANTS: tuple[NDArray[np.float64], float, float, float] | None = None

#: CIE 1976 lightness: ``f(t) = t^(1/3)`` above ``(6/29)³ = (24/116)³``, else ``(841/108) t + 16/116``.
_LIGHTNESS_KNEE = (24 / 116) ** 3


def _xyz_to_luv(xyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """CIE 1976 L*u*v* of XYZ (``Y = 1`` at the white) relative to D65, ``(..., 3)`` float64.

    The formulas and the order of the floating-point operations of colour-science's
    ``colour.XYZ_to_Luv(xyz, D65)`` (``lightness_CIE1976``, and its safe division in the
    default mode, which turns the NaN and ±inf of 0/0 and x/0 into 0), without its per-call
    overhead: the results are bitwise equal (tests/test_metrics.py checks it against
    colour-science).

    ``L* = 116 f(Y/Y_n) − 16``; ``u* = 13 L* (u′ − u′_n)``, ``v* = 13 L* (v′ − v′_n)`` with
    ``u′ = 4X/(X + 15Y + 3Z)``, ``v′ = 9Y/(X + 15Y + 3Z)``.
    """
    _, yr, ur, vr = _constants()
    shape = xyz.shape
    xyz = xyz.reshape(-1, 3)
    X, Y, Z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    out = np.empty(xyz.shape, np.float64)
    L = out[:, 0]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        t = Y if yr == 1.0 else Y / yr  # Y / 1.0 is Y exactly
        # colour: where(t > knee, sign(t)·|t|^(1/3), (841/108) t + 16/116); above the knee t > 0,
        # so sign(t)·|t|^(1/3) is t^(1/3) exactly
        np.power(t, 1 / 3, out=L)
        low = ~(t > _LIGHTNESS_KNEE)
        if low.any():
            L[low] = (841 / 108) * t[low] + 16 / 116
        L *= 116
        L -= 16
        d = np.multiply(Y, 15)               # X + 15 Y + 3 Z, added in that order
        d += X
        tmp = np.multiply(Z, 3)
        d += tmp
        L13 = np.multiply(L, 13, out=tmp)    # 13 L*, for u* and v*
        q = np.empty_like(d)
        for c, num, k, ref in ((1, X, 4, ur), (2, Y, 9, vr)):
            np.divide(num, d, out=q)
            bad = ~np.isfinite(q)
            if bad.any():
                q[bad] = 0.0
            q *= k
            q -= ref
            np.multiply(L13, q, out=out[:, c])
    return out.reshape(shape)


def linear_rgb_to_luv(rgb: ArrayLike, white_radiance: float = 1.0) -> NDArray[np.float64]:
    """CIE 1976 L*u*v* of linear RGB radiance.

    Parameters
    ----------
    rgb : array_like, shape ``(..., 3)``
        Linear RGB radiance (sRGB primaries, D65 white).
    white_radiance : float
        Radiance that maps to ``L* = 100`` for a grey (``E/π``; default 1.0).

    Returns
    -------
    ndarray, shape ``(..., 3)``
        ``L*`` in ``[0, 100]`` for radiances in ``[0, white_radiance]`` (it
        exceeds 100 above the white and is negative below 0), ``u*``, ``v*``
        unbounded.  Black maps to ``(0, 0, 0)``.  Equal to
        ``colour.XYZ_to_Luv(linear_rgb_to_xyz(rgb, white_radiance), D65)``
        (:func:`_xyz_to_luv`).
    """
    return _xyz_to_luv(linear_rgb_to_xyz(rgb, white_radiance))


def _mask(shape: tuple[int, ...], valid: ArrayLike | None, name: str = "valid") -> NDArray[np.bool_]:
    if valid is None:
        return np.ones(shape, bool)
    v = np.asarray(valid)
    if v.shape != shape:
        raise ValueError(f"{name}: shape {v.shape} does not match the data's {shape}")
    return v.astype(bool)


def colour_difference(a: ArrayLike, b: ArrayLike, valid: ArrayLike | None = None,
                      white_radiance: float = 1.0) -> NDArray[np.float64]:
    """Per-pixel Euclidean colour difference ΔE*uv (CIE 1976) of two linear RGB images.

    Parameters
    ----------
    a, b : array_like, shape ``(H, W, 3)`` (any ``(..., 3)``)
        Linear RGB radiance, same shape.
    valid : array_like of bool, shape ``(H, W)``, optional
        Pixels to compare.
    white_radiance : float
        See :func:`linear_rgb_to_luv`.

    Returns
    -------
    ndarray, shape ``(H, W)``
        ΔE ≥ 0; NaN where ``valid`` is False or either pixel has a non-finite
        channel.
    """
    a = _rgb(a, "a")
    b = _rgb(b, "b")
    if a.shape != b.shape:
        raise ValueError(f"a and b: shapes differ, {a.shape} vs {b.shape}")
    m = _mask(a.shape[:-1], valid) & finite_pixels(a) & finite_pixels(b)
    out = np.full(a.shape[:-1], np.nan)
    if m.any():
        la = linear_rgb_to_luv(a[m], white_radiance)
        lb = linear_rgb_to_luv(b[m], white_radiance)
        out[m] = np.sqrt(np.sum((la - lb) ** 2, axis=-1))
    return out


def luv_image(rgb: ArrayLike, white_radiance: float = 1.0) -> NDArray[np.float64]:
    """L*u*v* of a linear RGB image with non-finite pixels kept NaN (for :func:`luv_error`).

    Converting an image once and comparing it (or crops of it: the conversion is per pixel)
    with several others through :func:`luv_error` gives the same numbers as
    :func:`image_error` at a fraction of the cost.

    Parameters
    ----------
    rgb : array_like, shape (H, W, 3)
    white_radiance : float

    Returns
    -------
    ndarray, shape (H, W, 3), float64; all three values NaN where any channel is non-finite.
    Bitwise equal to :func:`linear_rgb_to_luv` of the finite pixels.
    """
    a = _rgb(rgb, "rgb")
    _check_white(white_radiance)
    out = _xyz_to_luv(_xyz(a, white_radiance))
    bad = ~finite_pixels(a)
    if bad.any():
        out[bad] = np.nan
    return out


def luv_error(luv_a: ArrayLike, luv_b: ArrayLike, valid: ArrayLike | None = None) -> ImageError:
    """:func:`image_error` of two images already converted with :func:`luv_image`.

    Per pixel ``ΔE² = ΔL*² + Δu*² + Δv*²`` (summed in that order), then the mean of ``ΔE²``
    and of ``ΔE`` over the usable pixels in row-major order (numpy's pairwise sum), computed
    in one pass over the whole image.  :func:`image_error` squares ``ΔE = √ΔE²`` again, so the
    two MSEs agree to rounding (a relative 1e-15), the means and counts exactly.
    """
    a = _rgb(luv_a, "luv_a")
    b = _rgb(luv_b, "luv_b")
    if a.shape != b.shape:
        raise ValueError(f"luv_a and luv_b: shapes differ, {a.shape} vs {b.shape}")
    with np.errstate(invalid="ignore", over="ignore"):
        d = a - b
        np.square(d, out=d)
        d2 = d[..., 0] + d[..., 1]
        d2 += d[..., 2]
    # d2 is finite exactly where both pixels are finite, except where a square overflows to
    # inf (finite inputs) or inf − inf gives NaN: decide those few pixels from the inputs
    m = np.isfinite(d2)
    odd = ~m
    if odd.any():
        odd &= np.isinf(d2)
        if odd.any():
            m[odd] = finite_pixels(a[odd]) & finite_pixels(b[odd])
    if valid is not None:
        m &= _mask(a.shape[:-1], valid)
    n = int(np.count_nonzero(m))
    if n == 0:
        return ImageError(float("nan"), float("nan"), 0)
    d2 = d2[m]
    return ImageError(float(np.mean(d2)), float(np.mean(np.sqrt(d2))), n)


def image_error(a: ArrayLike, b: ArrayLike, valid: ArrayLike | None = None,
                white_radiance: float = 1.0) -> ImageError:
    """Image error of the thesis: mean squared ΔE*uv (and mean ΔE) over usable pixels.

    Parameters
    ----------
    a, b : array_like, shape ``(H, W, 3)``
        Linear RGB radiance images, pixel-aligned (register first).
    valid : array_like of bool, shape ``(H, W)``, optional
        Pixels to compare; pixels with a NaN in either image are excluded too.
    white_radiance : float
        See :func:`linear_rgb_to_luv`.

    Returns
    -------
    ImageError
        ``mse`` and ``mean`` are NaN and ``n = 0`` if no pixel is usable.
    """
    d = colour_difference(a, b, valid, white_radiance)
    m = np.isfinite(d)
    n = int(m.sum())
    if n == 0:
        return ImageError(float("nan"), float("nan"), 0)
    return ImageError(float(np.mean(d[m] ** 2)), float(np.mean(d[m])), n)


# ------------------------------------------------------------------ shape

def _maps(arrays: dict[str, ArrayLike]) -> dict[str, NDArray[np.float64]]:
    out = {k: np.asarray(v, dtype=np.float64) for k, v in arrays.items()}
    shapes = {k: v.shape for k, v in out.items()}
    first = next(iter(shapes.values()))
    bad = {k: s for k, s in shapes.items() if s != first}
    if bad:
        raise ValueError(f"shape mismatch: {shapes}")
    return out


def gradient_pdf(g: ArrayLike, valid: ArrayLike | None = None, bins: int = 256,
                 range: tuple[float, float] = (-1.0, 1.0), density: bool = False) -> NDArray[np.float64]:
    """Discrete PDF (normalised histogram) of a gradient component.

    Parameters
    ----------
    g : array_like
        Gradient values ``p`` or ``q`` (any shape).
    valid : array_like of bool, same shape, optional
        Pixels to include; non-finite values are always excluded.
    bins : int
        Number of equal bins (thesis: 256).
    range : (float, float)
        Histogram range (thesis: ``[−1, 1]``).
    density : bool
        False (default): probability per bin, normalised by the number of
        usable pixels — so the bins sum to the fraction of pixels inside
        ``range`` (1 if none falls outside; the mass outside is *not* folded
        into the end bins).  True: divide further by the bin width.

    Returns
    -------
    ndarray, shape ``(bins,)``
        All NaN if no pixel is usable.
    """
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    v, lo, hi = _usable(g, valid, range)
    n = v.size
    if n == 0:
        return np.full(bins, np.nan)
    h, _ = np.histogram(v, bins=bins, range=(lo, hi))
    pdf = h / n
    if density:
        pdf = pdf / ((hi - lo) / bins)
    return pdf


def outside_fraction(g: ArrayLike, valid: ArrayLike | None = None,
                     range: tuple[float, float] = (-1.0, 1.0)) -> float:
    """Fraction of the usable values of a gradient component outside ``range``.

    The mass that :func:`gradient_pdf` leaves out (its bins sum to one minus
    this): values ``< lo`` or ``> hi`` (``hi`` itself falls in the last bin).
    Parameters as :func:`gradient_pdf`.

    Returns
    -------
    float in [0, 1]
        NaN if no pixel is usable.
    """
    v, lo, hi = _usable(g, valid, range)
    if v.size == 0:
        return float("nan")
    return float(np.count_nonzero((v < lo) | (v > hi)) / v.size)


def _usable(g: ArrayLike, valid: ArrayLike | None, range: tuple[float, float]
            ) -> tuple[NDArray[np.float64], float, float]:
    """The finite values of ``g`` at ``valid`` pixels (1-D) and the checked ``range``."""
    a = np.asarray(g, dtype=np.float64)
    m = _mask(a.shape, valid) & np.isfinite(a)
    lo, hi = float(range[0]), float(range[1])
    if not hi > lo:
        raise ValueError(f"range must be increasing, got {range}")
    return a[m], lo, hi


def pdf_mse(pdf_a: ArrayLike, pdf_b: ArrayLike) -> float:
    """Mean over bins of the squared difference of two PDFs of the same binning."""
    a = np.asarray(pdf_a, np.float64)
    b = np.asarray(pdf_b, np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(f"pdf_a and pdf_b: need equal 1-D shapes, got {a.shape} and {b.shape}")
    return float(np.mean((a - b) ** 2))


def _common(valid: ArrayLike | None, *maps: NDArray[np.float64]) -> NDArray[np.bool_]:
    m = _mask(maps[0].shape, valid)
    for x in maps:
        m &= np.isfinite(x)
    return m


def shape_errors(p_a: ArrayLike, q_a: ArrayLike, p_b: ArrayLike, q_b: ArrayLike,
                 valid: ArrayLike | None = None, bins: int = 256,
                 range: tuple[float, float] = (-1.0, 1.0)) -> dict[str, float]:
    """Shape errors of the thesis' Table 6.2 between two registered gradient maps.

    Parameters
    ----------
    p_a, q_a, p_b, q_b : array_like, shape ``(H, W)``
        Gradients of the prediction (a) and the reference (b), pixel-aligned.
    valid : array_like of bool, shape ``(H, W)``, optional
        Pixels known in both (usually ``valid_a & valid_b``); pixels with a
        non-finite gradient in either map are excluded as well.  Both PDFs are
        computed over the same pixels.
    bins, range
        PDF binning (see :func:`gradient_pdf`).

    Returns
    -------
    dict
        ``pdf_mse_p``, ``pdf_mse_q`` (MSE between the PDFs), ``pixel_mse_p``,
        ``pixel_mse_q`` (mean of the squared per-pixel differences), ``n``
        (pixels used) and ``outside_p_a``, ``outside_p_b``, ``outside_q_a``,
        ``outside_q_b``: the fraction of the used pixels of each map outside
        ``range``, which the PDFs leave out (:func:`outside_fraction`).  NaN
        (and ``n = 0``) if no pixel is usable.
    """
    m = _maps({"p_a": p_a, "q_a": q_a, "p_b": p_b, "q_b": q_b})
    use = _common(valid, *m.values())
    n = int(use.sum())
    out: dict[str, float] = {"n": n}
    for c in ("p", "q"):
        a, b = m[f"{c}_a"], m[f"{c}_b"]
        if n == 0:
            out[f"pdf_mse_{c}"] = out[f"pixel_mse_{c}"] = float("nan")
        else:
            out[f"pdf_mse_{c}"] = pdf_mse(gradient_pdf(a, use, bins, range), gradient_pdf(b, use, bins, range))
            out[f"pixel_mse_{c}"] = float(np.mean((a[use] - b[use]) ** 2))
        out[f"outside_{c}_a"] = outside_fraction(a, use, range)
        out[f"outside_{c}_b"] = outside_fraction(b, use, range)
    return out


def aasr_difference(p_a: ArrayLike, q_a: ArrayLike, p_b: ArrayLike, q_b: ArrayLike,
                    valid: ArrayLike | None = None) -> float:
    """Signed AASR difference ``AASR(a) − AASR(b)`` over the pixels usable in both.

    AASR is :func:`pbrtex.conventions.aasr`, ``mean(|p| + |q|)/2``.

    Parameters
    ----------
    p_a, q_a, p_b, q_b : array_like, shape ``(H, W)``
        Registered gradient maps.
    valid : array_like of bool, shape ``(H, W)``, optional
        Common mask; non-finite pixels of either map are excluded.

    Returns
    -------
    float
        NaN if no pixel is usable.
    """
    m = _maps({"p_a": p_a, "q_a": q_a, "p_b": p_b, "q_b": q_b})
    use = _common(valid, *m.values())
    if not use.any():
        return float("nan")
    return aasr(m["p_a"], m["q_a"], use) - aasr(m["p_b"], m["q_b"], use)


def angular_error(n_a: ArrayLike, n_b: ArrayLike, valid: ArrayLike | None = None) -> NDArray[np.float64]:
    """Per-pixel angle (radians) between two normal maps (or any two sets of 3-vectors).

    The one home of the angle between two vectors in pbrtex: every angle
    between directions (normals, light or lamp directions, truth estimates)
    is computed here.

    Parameters
    ----------
    n_a, n_b : array_like, shape ``(H, W, 3)`` (any ``(..., 3)``, the same for both)
        Normals (need not be unit length: both are normalised).
    valid : array_like of bool, shape ``(H, W)`` (the leading shape), optional

    Returns
    -------
    ndarray, shape ``(H, W)`` (the leading shape)
        Angle in ``[0, π]`` (computed as ``atan2(|a × b|, a · b)``, accurate
        for small angles, where ``arccos`` of the dot product loses half the
        digits: about 1.5e-8 rad at float64); NaN where invalid, non-finite or
        a vector is zero.
    """
    a = np.asarray(n_a, np.float64)
    b = np.asarray(n_b, np.float64)
    if a.shape != b.shape or a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"n_a and n_b: need equal shapes (..., 3), got {a.shape} and {b.shape}")
    m = _mask(a.shape[:-1], valid) & finite_pixels(a) & finite_pixels(b)
    na = np.linalg.norm(np.where(m[..., None], a, 0.0), axis=-1)
    nb = np.linalg.norm(np.where(m[..., None], b, 0.0), axis=-1)
    m &= (na > 0) & (nb > 0)
    out = np.full(a.shape[:-1], np.nan)
    if m.any():
        ua, ub = a[m] / na[m][:, None], b[m] / nb[m][:, None]
        out[m] = np.arctan2(np.linalg.norm(np.cross(ua, ub), axis=-1), np.sum(ua * ub, axis=-1))
    return out


def mean_angular_error(n_a: ArrayLike, n_b: ArrayLike, valid: ArrayLike | None = None) -> float:
    """Mean of :func:`angular_error` over usable pixels, radians (NaN if none)."""
    e = angular_error(n_a, n_b, valid)
    m = np.isfinite(e)
    return float(np.mean(e[m])) if m.any() else float("nan")


def mean_angular_error_deg(n_a: ArrayLike, n_b: ArrayLike, valid: ArrayLike | None = None) -> float:
    """:func:`mean_angular_error` in degrees, for reports and tables."""
    return float(np.degrees(mean_angular_error(n_a, n_b, valid)))


# ------------------------------------------------- photometric stereo against the truth

SHADOW_DETECTION_MEASURES = ("shadowed_fraction", "multi_shadowed_fraction", "rejected_fraction",
                             "invalid_fraction", "shadow_recall", "shadow_recall_strong",
                             "shadow_precision", "culprit_accuracy")


def shadow_detection(code: np.ndarray, valid: np.ndarray, lit: np.ndarray | None, *,
                     tol: float = 1e-6, strong: float = 0.5) -> dict[str, float]:
    """How well the CPS rejection codes find the truly shadowed pixels.

    Parameters
    ----------
    code : ndarray of int, shape (H, W)
        :attr:`pbrtex.cps.CPSResult.code`: 0 = all images used; anything else
        = an image was rejected (reasons 1–4, rejected image ``code % 10``) or
        the pixel was flagged un-reconstructable (50, 60, and 80, 90 of the
        ``robust`` method) or masked (70).
    valid : ndarray of bool, shape (H, W)
        :attr:`pbrtex.cps.CPSResult.valid`.
    lit : ndarray, shape (K, H, W), or None
        True lit fraction in [0, 1] of each pixel's footprint for each
        photometric light, in the order of the CPS images (cast and attached
        shadows: 1 = fully lit).  None: the dataset has no lit maps; the
        shadow measures are NaN.
    tol : float
        A pixel is *shadowed* for light k where ``lit[k] < 1 − tol``.
    strong : float
        ``shadow_recall_strong`` counts the pixels whose smallest lit fraction
        is ``≤ strong`` (at least half of the footprint dark for 0.5).

    Returns
    -------
    dict of str -> float
        ``shadowed_fraction``: pixels shadowed for at least one light;
        ``multi_shadowed_fraction``: for two or more (not exactly solvable by
        a 3-light subset); ``rejected_fraction``: ``code != 0``;
        ``invalid_fraction``: ``~valid``; ``shadow_recall``: of the shadowed
        pixels, the fraction with ``code != 0``; ``shadow_recall_strong``: the
        same over the pixels with ``min_k lit ≤ strong``; ``shadow_precision``:
        of the ``code != 0`` pixels, the fraction truly shadowed;
        ``culprit_accuracy``: of the shadowed pixels solved without one image
        (reasons 1–4), the fraction whose rejected image is a least-lit one
        (``lit[k] ≤ min_j lit[j] + tol``).  A ratio over no pixel is NaN.
    """
    code = np.asarray(code)
    valid = np.asarray(valid, bool)
    if code.ndim != 2 or valid.shape != code.shape:
        raise ValueError(f"code, valid: expected two (H, W) arrays of one shape, got {code.shape} and {valid.shape}")
    rejected = code != 0
    out = {"rejected_fraction": float(rejected.mean()), "invalid_fraction": float((~valid).mean())}
    nan = float("nan")
    if lit is None:
        return {m: out.get(m, nan) for m in SHADOW_DETECTION_MEASURES}
    lit = np.asarray(lit, np.float64)
    if lit.ndim != 3 or lit.shape[1:] != code.shape:
        raise ValueError(f"lit: expected shape (K, {code.shape[0]}, {code.shape[1]}), got {lit.shape}")
    dark = lit < 1.0 - tol                      # (K, H, W)
    n_dark = dark.sum(axis=0)
    shadowed = n_dark >= 1
    lmin = lit.min(axis=0)
    strong_px = lmin <= strong

    def frac(num: np.ndarray, of: np.ndarray) -> float:
        n = int(of.sum())
        return float((num & of).sum() / n) if n else nan

    k_rej, _ = cps.decode_code(code.astype(np.int64))
    single = k_rej >= 0
    k_safe = np.clip(k_rej, 0, lit.shape[0] - 1).astype(np.intp)
    lit_rej = np.take_along_axis(lit, k_safe[None], axis=0)[0]
    culprit = single & (lit_rej <= lmin + tol)
    out.update(shadowed_fraction=float(shadowed.mean()), multi_shadowed_fraction=float((n_dark >= 2).mean()),
               shadow_recall=frac(rejected, shadowed), shadow_recall_strong=frac(rejected, strong_px),
               shadow_precision=frac(shadowed, rejected), culprit_accuracy=frac(culprit, single & shadowed))
    return {m: out[m] for m in SHADOW_DETECTION_MEASURES}


#: Measures of :func:`highlight_detection`, in table order.
HIGHLIGHT_DETECTION_MEASURES = ("highlighted_fraction", "highlight_recall", "highlight_recall_named",
                                "highlight_precision", "one_highlight_valid_fraction",
                                "one_highlight_angular_error_deg")

#: A (pixel, image) pair is *highlighted* where the specular share of its radiance exceeds this: the
#: highlight moves the image by more than a tenth of its value (for the symmetric rig at 55° an excess of
#: 10 % in one image moves the 4-light normal by up to about 2 tan 55° · 0.1 / 4 rad ≈ 4°).
HIGHLIGHT_SHARE = 0.1


def highlight_detection(code: np.ndarray, valid: np.ndarray, share: np.ndarray | None, *,
                        threshold: float = HIGHLIGHT_SHARE, normal: np.ndarray | None = None,
                        normal_true: np.ndarray | None = None) -> dict[str, float]:
    """How well the CPS rejection codes find the truly highlighted (pixel, image) pairs.

    Parameters
    ----------
    code, valid : ndarray, shape (H, W)
        :attr:`pbrtex.cps.CPSResult.code` and ``valid``.
    share : ndarray, shape (K, H, W), or None
        True specular share of each pixel's radiance in [0, 1] for each
        photometric light, in the order of the CPS images (0 for a Lambertian
        render).  None: no specular truth; every measure but none is NaN.
    threshold : float
        A pair is *highlighted* where ``share > threshold`` (default
        :data:`HIGHLIGHT_SHARE`).
    normal, normal_true : ndarray, shape (H, W, 3), optional
        CPS and true normals, for ``one_highlight_angular_error_deg`` (NaN
        without them).

    Returns
    -------
    dict of str -> float
        ``highlighted_fraction``: pixels with at least one highlighted image;
        ``highlight_recall``: of the highlighted pairs, the fraction whose
        image is not used (rejected at that pixel for any reason 1–4, or the
        pixel not reconstructed); ``highlight_recall_named``: the fraction
        rejected by name as a highlight (saturated or residual-highlight, codes
        2k and 4k); ``highlight_precision``: of the pixels rejected as a
        highlight (2k, 4k), the fraction whose rejected image is highlighted;
        ``one_highlight_valid_fraction``: of the pixels with exactly one
        highlighted image, the fraction reconstructed;
        ``one_highlight_angular_error_deg``: their mean angle between CPS and
        true normal (valid ones).  A ratio over no pixel is NaN.
    """
    code = np.asarray(code)
    valid = np.asarray(valid, bool)
    if code.ndim != 2 or valid.shape != code.shape:
        raise ValueError(f"code, valid: expected two (H, W) arrays of one shape, got {code.shape} and {valid.shape}")
    if not (np.isfinite(threshold) and 0 <= threshold < 1):
        raise ValueError(f"threshold: expected a specular share in [0, 1), got {threshold}")
    nan = float("nan")
    if share is None:
        return {m: nan for m in HIGHLIGHT_DETECTION_MEASURES}
    share = np.asarray(share, np.float64)
    if share.ndim != 3 or share.shape[1:] != code.shape:
        raise ValueError(f"share: expected shape (K, {code.shape[0]}, {code.shape[1]}), got {share.shape}")
    K = share.shape[0]
    high = share > threshold                         # (K, H, W)
    n_high = high.sum(axis=0)
    k_rej, reason = cps.decode_code(code.astype(np.int64))
    images = np.arange(K)[:, None, None]
    rejected_k = k_rej[None] == images               # (K, H, W): image k rejected by name
    not_used = rejected_k | ~valid[None]
    as_high = np.isin(reason, [cps.Reason.SATURATED, cps.Reason.RESIDUAL_HIGHLIGHT])

    def ratio(num: int, den: int) -> float:
        return float(num / den) if den else nan

    n_pairs = int(high.sum())
    hit = np.take_along_axis(high, np.clip(k_rej, 0, K - 1)[None].astype(np.intp), axis=0)[0] & (k_rej >= 0)
    one = n_high == 1
    ang = nan
    if normal is not None and normal_true is not None:
        use = one & valid
        ang = mean_angular_error_deg(normal, normal_true, use) if use.any() else nan
    out = {"highlighted_fraction": float((n_high >= 1).mean()),
           "highlight_recall": ratio(int((not_used & high).sum()), n_pairs),
           "highlight_recall_named": ratio(int((rejected_k & as_high[None] & high).sum()), n_pairs),
           "highlight_precision": ratio(int((as_high & hit).sum()), int(as_high.sum())),
           "one_highlight_valid_fraction": ratio(int((one & valid).sum()), int(one.sum())),
           "one_highlight_angular_error_deg": ang}
    return {m: out[m] for m in HIGHLIGHT_DETECTION_MEASURES}
