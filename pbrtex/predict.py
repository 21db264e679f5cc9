"""Prediction of images and surfaces at a longer camera distance (docs/DESIGN.md §5).

``ratio = k = d_far / d_near ≥ 1``; far pixel ``(i, j)`` covers near pixels
``[i k, (i+1) k) × [j k, (j+1) k)`` (:mod:`pbrtex.resample`), so far pixel
(0, 0) starts at the near image's top-left corner and the far image has
``H' = floor(H / k)`` rows, ``W' = floor(W / k)`` columns.

* :func:`direct` (thesis "imaAB"): render the near CPS result for the new
  light, then area-average the image (masked: invalid near pixels are left
  out; far pixels with too little valid area are NaN).  Where nothing is
  shadowed this is exact (docs/DESIGN.md §2) at integer ratios; at non-integer ratios
  the default ``method="box"`` treats a partly covered near pixel as uniform
  (first-order error in the radiance gradient inside a near pixel) and
  ``method="linear"`` reconstructs it linearly (second order; identical at
  integer ratios) — see :mod:`pbrtex.resample`.
* :func:`surface`: the surface at the far resolution — footprint means of
  ``p``, ``q`` and of the albedo over the valid near pixels.
* :func:`via_surface` (thesis "surAB"): render that surface (normal of the
  mean gradient, mean albedo).
* :func:`rendered` ("renAB"), :func:`rendered_predictor`: build the surface
  recovered by CPS (:func:`pbrtex.surface.from_cps`: height, filled albedo)
  as a Mitsuba mesh and render it with the far camera of the rig
  (:mod:`pbrtex.render`), so that cast shadows and the perspective parallax
  come from the renderer — see :func:`rendered_predictor` for the surface
  model, what it reproduces exactly, and the border.

The three are registered prediction methods (:data:`pbrtex.registry.PREDICTIONS`: ``"ima"``,
``"sur"``, ``"ren"``, with their thesis row and column names as labels), so the evaluation's tables
treat them exactly as a plug-in's.

Optional PSF (applied after averaging, at the far resolution, NaN-aware:
normalised convolution over the finite pixels, NaN pixels stay NaN): a
Gaussian ``sigma`` in far pixels (float) or an explicit 2-D kernel.

Reference: X. Lladó, *Texture recognition by surface rendering*, PhD thesis,
Universitat de Girona, 2004, ch. 4 and §6.3 (image and surface prediction,
"imaAB" and "surAB").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from . import relight
from . import render as _render
from . import surface as _surface
from .conventions import finite_pixels, light_angles, normal_from_gradient
from .cps import validate_lights
from .registry import register_prediction
from .resample import area_average, check_method, check_ratio, far_size, pixel_slope

__all__ = ["SurfacePrediction", "surface", "direct", "via_surface", "apply_psf", "RenderedPredictor",
           "rendered_predictor", "rendered", "BORDERS", "DETRENDS", "detrend_height", "subfacet_shading",
           "frame_view"]


@dataclass(frozen=True)
class SurfacePrediction:
    """A surface predicted at the far resolution.  Invalid pixels are NaN.

    Attributes
    ----------
    p, q : ndarray, shape (H', W')
        Footprint means of the near gradient.
    albedo : ndarray, shape (H', W', 3)
        Footprint mean of the near albedo (image units).
    normal : ndarray, shape (H', W', 3)
        ``normal_from_gradient(p, q)``.
    valid : ndarray of bool, shape (H', W')
        Far pixels whose valid near area fraction is ≥ ``min_coverage``.
    coverage : ndarray, shape (H', W')
        Valid near area fraction.
    ratio : float
    """

    p: NDArray[np.float64]
    q: NDArray[np.float64]
    albedo: NDArray[np.float64]
    normal: NDArray[np.float64]
    valid: NDArray[np.bool_]
    coverage: NDArray[np.float64]
    ratio: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape  # type: ignore[return-value]


def _check_result(result: Any) -> None:
    for attr in ("p", "q", "albedo", "normal", "valid"):
        if not hasattr(result, attr):
            raise ValueError(f"result: has no attribute {attr!r} (expected a CPSResult)")


def apply_psf(image: ArrayLike, psf: float | ArrayLike | None) -> NDArray[np.float64]:
    """NaN-aware PSF at the far resolution.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
    psf : None, float or array_like (h, w)
        None: no PSF.  float: Gaussian standard deviation in pixels (> 0;
        0 = none).  Array: a 2-D kernel (finite, non-negative, positive sum;
        normalised here).

    Returns
    -------
    ndarray like ``image``: ``conv(x·m) / conv(m)`` over the finite pixels
    ``m`` (zero outside the image), NaN where ``image`` is NaN.
    """
    x = np.asarray(image, dtype=np.float64)
    if psf is None:
        return x.copy()
    if x.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {x.shape}")
    m = np.isfinite(x) if x.ndim == 2 else finite_pixels(x)
    if np.ndim(psf) == 0:
        sigma = float(psf)  # type: ignore[arg-type]
        if not np.isfinite(sigma) or sigma < 0:
            raise ValueError(f"psf: a Gaussian sigma must be finite and >= 0, got {psf!r}")
        if sigma == 0:
            return x.copy()

        def conv(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return ndimage.gaussian_filter(a, sigma, mode="constant", cval=0.0, truncate=4.0)
    else:
        ker = np.asarray(psf, dtype=np.float64)
        if ker.ndim != 2 or not np.all(np.isfinite(ker)) or np.any(ker < 0) or ker.sum() <= 0:
            raise ValueError(f"psf: a kernel must be a 2-D finite non-negative array with positive sum, "
                             f"got shape {ker.shape}")
        ker = ker / ker.sum()

        def conv(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return ndimage.convolve(a, ker, mode="constant", cval=0.0)
    mf = m.astype(np.float64)
    den = conv(mf)
    if x.ndim == 2:
        num = conv(np.where(m, x, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            out = num / den
    else:
        xz = np.where(m[..., None], x, 0.0)
        num = np.stack([conv(xz[..., c]) for c in range(x.shape[-1])], axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = num / den[..., None]
    out[~m] = np.nan
    return out


def surface(result: Any, ratio: float, *, min_coverage: float = 0.5, method: str = "box") -> SurfacePrediction:
    """Surface prediction: footprint means of ``p``, ``q`` and albedo.

    Parameters
    ----------
    result : CPSResult
        Near-distance photometric stereo.
    ratio : float
        ``d_far / d_near ≥ 1``.
    min_coverage : float in [0, 1]
        Minimum valid-area fraction of a far pixel.
    method : {"box", "linear"}
        Near-pixel reconstruction of the area average
        (:data:`pbrtex.resample.METHODS`).

    Returns
    -------
    SurfacePrediction, shape (floor(H / ratio), floor(W / ratio))
    """
    _check_result(result)
    k = check_ratio(ratio)
    check_method(method)
    v = np.asarray(result.valid, bool)
    opts = {"valid": v, "min_coverage": min_coverage, "method": method}
    p, cov = area_average(result.p, k, **opts)
    q, _ = area_average(result.q, k, **opts)
    alb, _ = area_average(result.albedo, k, **opts)
    valid = np.isfinite(p) & np.isfinite(q) & finite_pixels(alb)
    p = np.where(valid, p, np.nan)
    q = np.where(valid, q, np.nan)
    alb = np.where(valid[..., None], alb, np.nan)
    return SurfacePrediction(p=p, q=q, albedo=alb, normal=normal_from_gradient(p, q), valid=valid,
                             coverage=cov, ratio=k)


def direct(result: Any, light: ArrayLike, ratio: float, *, psf: float | ArrayLike | None = None,
           min_coverage: float = 0.5, method: str = "box") -> NDArray[np.float64]:
    """Direct image prediction ("imaAB"): relight at the near resolution, then
    area-average over each far pixel (masked), then the optional PSF.

    Parameters
    ----------
    result : CPSResult
    light : array_like, shape (3,)
        Unit light vector above the horizon.
    ratio : float
        ``d_far / d_near ≥ 1``.
    psf : None, float or 2-D array
        See :func:`apply_psf`.
    min_coverage : float in [0, 1]
    method : {"box", "linear"}
        Near-pixel reconstruction of the area average
        (:data:`pbrtex.resample.METHODS`; "box" = the thesis' area weights).

    Returns
    -------
    ndarray, shape (H', W', 3); NaN where it cannot be predicted.

    Examples
    --------
    A uniform facet seen from twice the distance: the 2 × 2 CPS result
    becomes one far pixel with the radiance the facet has under the light:

    >>> import numpy as np
    >>> from pbrtex import cps, predict
    >>> from pbrtex.conventions import light_vector, normal_from_gradient
    >>> lights = light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    >>> n = normal_from_gradient(np.full((2, 2), 0.2), np.full((2, 2), -0.1))
    >>> images = np.stack([np.repeat(0.5 * (n @ L)[..., None], 3, axis=-1) for L in lights])
    >>> far = predict.direct(cps.solve(images, lights), lights[0], 2.0)
    >>> far.shape, bool(np.allclose(far[0, 0], images[0, 0, 0]))
    ((1, 1, 3), True)
    """
    _check_result(result)
    k = check_ratio(ratio)
    check_method(method)
    near = relight.render(result, light)
    far, _ = area_average(near, k, valid=np.asarray(result.valid, bool), min_coverage=min_coverage,
                          method=method)
    return apply_psf(far, psf)


def via_surface(result: Any, light: ArrayLike, ratio: float, *, psf: float | ArrayLike | None = None,
                min_coverage: float = 0.5, method: str = "box") -> NDArray[np.float64]:
    """Prediction via the surface ("surAB"): render :func:`surface` for ``light``.

    Parameters and returns as :func:`direct` (``method`` is the area average of
    the surface's ``p``, ``q`` and albedo).
    """
    _check_result(result)
    surf = surface(result, ratio, min_coverage=min_coverage, method=method)
    return apply_psf(relight.render(surf, light), psf)


# ------------------------------------------------------------ rendered prediction
#: What a rendered prediction leaves out at the border of the near view (:func:`rendered_predictor`).
BORDERS = ("shadow", "view")
#: Polynomial trends removed from the recovered heights before rendering (:func:`detrend_height`).
DETRENDS = {"none": -1, "plane": 1, "quadratic": 2}


def detrend_height(height: ArrayLike, method: str = "quadratic") -> NDArray[np.float64]:
    """The height map minus its least-squares polynomial trend over the image.

    Heights integrated from a CPS gradient carry a slow error: a biased mean
    gradient adds a plane, a biased mean divergence (the gradient filled into
    shadow holes, which all lie on one side of the relief) a paraboloid.  The
    surfaces pbrtex studies are stationary textures whose mean plane is
    z = 0, so the trend is error, not relief; for the perspective camera it
    is harmful, since a point's parallax between two distances is
    proportional to its height (docs/DESIGN.md §5).  Measured on the thesis-scale
    T15 (408² at A): RMS height error 0.039 world units before (the true
    relief's RMS is 0.016), 0.0076 after removing the quadratic trend.

    Parameters
    ----------
    height : array_like, shape (H, W)
        Finite heights.
    method : {"quadratic", "plane", "none"}
        Degree of the polynomial in (row, col) removed (:data:`DETRENDS`);
        ``"none"`` only subtracts nothing.

    Returns
    -------
    ndarray, shape (H, W)
        Mean 0 unless ``method="none"``.
    """
    if method not in DETRENDS:
        raise ValueError(f"detrend: expected one of {sorted(DETRENDS)}, got {method!r}")
    h = np.asarray(height, np.float64)
    if h.ndim != 2 or not np.all(np.isfinite(h)):
        raise ValueError(f"height: expected finite values of shape (H, W), got shape {h.shape}")
    deg = DETRENDS[method]
    if deg < 0:
        return h.copy()
    H, W = h.shape
    r, c = np.meshgrid((np.arange(H) - (H - 1) / 2) / max(H, 1), (np.arange(W) - (W - 1) / 2) / max(W, 1),
                       indexing="ij")
    cols = [np.ones_like(r), r, c] + ([r * r, r * c, c * c] if deg >= 2 else [])
    X = np.stack([x.ravel() for x in cols], axis=1)
    coef = np.linalg.lstsq(X, h.ravel(), rcond=None)[0]
    return h - (X @ coef).reshape(H, W)


def subfacet_shading(albedo: ArrayLike, normal: ArrayLike, valid: ArrayLike, subdivision: int
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Shading of ``s × s`` sub-facets per pixel that keeps each pixel's mean exactly.

    A pixel's radiance is linear in ``b_c = albedo_c · n`` (docs/DESIGN.md §2).  The
    grey vector ``b̄ = mean_c(albedo_c) · n`` is reconstructed linearly inside
    each pixel — slopes from the valid neighbours and the mixed term, as
    :func:`pbrtex.resample.area_average` ``method="linear"`` does for an image
    — and evaluated at the sub-cell centres ``b̄_j``; sub-facet ``j`` gets the
    normal ``b̄_j/|b̄_j|`` and the albedo ``albedo_c |b̄_j| / mean_c albedo_c``
    (the pixel's colour).  Then ``albedo_cj n_j = (albedo_c/ā) b̄_j`` and,
    the sub-cell offsets being symmetric, ``mean_j albedo_cj n_j = albedo_c n``
    exactly: at the pixel's own resolution and wherever every sub-facet faces
    the light, the sub-facets give the pixel's radiance for any light, while a
    far pixel that covers part of a pixel gets the linear reconstruction.

    Parameters
    ----------
    albedo : array_like, shape (H, W, 3)
        Albedo (any units; filled where not valid).
    normal : array_like, shape (H, W, 3)
        Unit normals (filled where not valid).
    valid : array_like of bool, shape (H, W)
        Pixels whose values give slopes; the others are not subdivided.
    subdivision : int
        ``s >= 1`` (1: the pixels themselves).

    Returns
    -------
    normal, albedo : ndarray, shapes (s H, s W, 3)
        Sub-facet ``(s i + β, s j + α)`` of pixel ``(i, j)``.  A pixel with
        ``mean_c albedo_c <= 0`` or a sub-facet normal with ``n_z < 0.05`` is
        not subdivided (its sub-facets repeat the pixel).
    """
    a = np.asarray(albedo, np.float64)
    n = np.asarray(normal, np.float64)
    v = np.asarray(valid, bool)
    sub = int(subdivision)
    if sub != subdivision or sub < 1:
        raise ValueError(f"subdivision: expected an integer >= 1, got {subdivision!r}")
    if a.ndim != 3 or a.shape[-1] != 3 or n.shape != a.shape or v.shape != a.shape[:2]:
        raise ValueError(f"albedo, normal, valid: expected shapes (H, W, 3), (H, W, 3), (H, W), got "
                         f"{a.shape}, {n.shape}, {v.shape}")
    H, W = v.shape

    def rep(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.repeat(np.repeat(x, sub, axis=0), sub, axis=1)

    if sub == 1:
        return n.copy(), a.copy()
    abar = a.mean(axis=-1)
    b = abar[..., None] * n
    sr, sc = pixel_slope(b, 0, v), pixel_slope(b, 1, v)
    src = (pixel_slope(sr, 1, v) + pixel_slope(sc, 0, v)) / 2
    off = (np.arange(sub) + 0.5) / sub - 0.5
    # (H, s(β), W, s(α), 3)
    bj = (b[:, None, :, None] + sr[:, None, :, None] * off[None, :, None, None, None]
          + sc[:, None, :, None] * off[None, None, None, :, None]
          + src[:, None, :, None] * (off[:, None] * off[None, :])[None, :, None, :, None])
    mag = np.linalg.norm(bj, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        nj = bj / mag[..., None]
        scale = mag / abar[:, None, :, None]
    ok = (abar > 0) & v & np.all(np.isfinite(nj), axis=(1, 3, 4)) & (np.nan_to_num(nj[..., 2], nan=-1).min(axis=(1, 3)) >= 0.05)
    nj = np.where(ok[:, None, :, None, None], nj, n[:, None, :, None])
    aj = np.where(ok[:, None, :, None, None], a[:, None, :, None] * np.where(ok[:, None, :, None], scale, 1.0)[..., None],
                  a[:, None, :, None])
    return nj.reshape(sub * H, sub * W, 3), aj.reshape(sub * H, sub * W, 3)


def frame_view(near: _render.View, ratio: float) -> _render.View:
    """The far camera's window on the direct prediction's frame.

    Far pixel ``(i, j)`` of :func:`direct` covers near pixels
    ``[i k, (i+1) k) × [j k, (j+1) k)`` (far pixel (0, 0) starts at the near
    image's top-left corner, ``floor(H/k) × floor(W/k)`` pixels).  The far
    camera shares the near camera's axis (``near.centre``), has ``k`` times its
    height and footprint; the returned view is that camera's window of the
    frame: footprint ``k f``, height ``k d``, its centre the frame's centre at
    z = 0.  On a rig whose view offset ``(H − H/k)/2`` is whole, its pixels are
    the far camera's pixels ``[o, o + H')`` exactly.
    """
    k = check_ratio(ratio)
    h, w = near.image_size
    hf, wf = far_size(h, k), far_size(w, k)
    if hf < 1 or wf < 1:
        raise ValueError(f"ratio: {k:g} leaves no far pixel of a {h}x{w} near view")
    f = near.footprint
    cx = near.centre[0] - w * f / 2 + wf * k * f / 2
    cy = near.centre[1] + h * f / 2 - hf * k * f / 2
    return _render.View((hf, wf), k * f, near.camera, k * near.camera_distance, (cx, cy))


class RenderedPredictor:
    """The recovered surface loaded once as a Mitsuba scene; :meth:`predict` renders it for a light.

    Built by :func:`rendered_predictor`, which documents the model.

    Attributes
    ----------
    near : pbrtex.render.View
        The near camera (the CPS result's pixels).
    ratio : float
    frame : pbrtex.render.View
        The rendered window (:func:`frame_view`).
    coverage : ndarray, shape (H', W')
        Valid near area fraction of each far pixel (as for :func:`direct`).
    support : ndarray of bool, shape (H', W')
        Far pixels predictable for every light: coverage >= ``min_coverage``
        and the whole footprint on the recovered surface (perspective border).
    z_range : (float, float)
        Lowest and highest height of the mesh (world units).
    n_clipped : int
        Pixels whose gradient was scaled down (:func:`pbrtex.render.facet_mesh_arrays`).
    options : dict
        The options the predictor was built with.
    """

    def __init__(self, scene: Any, near: _render.View, ratio: float, frame: _render.View,
                 coverage: NDArray[np.float64], support: NDArray[np.bool_], z_low: NDArray[np.float64],
                 z_range: tuple[float, float], n_clipped: int, options: dict[str, Any]) -> None:
        self.scene = scene
        self.near = near
        self.ratio = ratio
        self.frame = frame
        self.coverage = coverage
        self.support = support
        self._z_low = z_low
        self.z_range = z_range
        self.n_clipped = n_clipped
        self.options = options

    @property
    def shape(self) -> tuple[int, int]:
        """``(H', W')``."""
        return tuple(self.frame.image_size)  # type: ignore[return-value]

    def shadow_border(self, light: ArrayLike) -> NDArray[np.bool_]:
        """Far pixels that a shadow cast from outside the near view could reach, for ``light``.

        The relief outside the near view is unknown; assuming it is no higher
        than the highest recovered point ``z_max``, a point at height ``z``
        can be shadowed only by an occluder within ``(z_max − z)/tan ε``
        horizontally toward the light (ε the elevation).  A far pixel is
        flagged when that reach, from any point of its footprint and its
        lowest recovered height (the pixel planes' corners), leaves the near
        view (at height ``z_max`` for the perspective camera, where the view
        is narrowest).

        Returns
        -------
        ndarray of bool, shape (H', W')
        """
        L = validate_lights(np.asarray(light, np.float64)[None], "light")[0]
        tilt, elev = light_angles(L)
        zmax = self.z_range[1]
        reach = (zmax - self._z_low) / np.tan(float(elev))                       # (H', W') world units
        dx, dy = np.cos(float(tilt)), np.sin(float(tilt))
        n = self.near
        h, w = n.image_size
        shrink = (n.camera_distance - zmax) / n.camera_distance if n.camera == "perspective" else 1.0
        half_w, half_h = w * n.footprint / 2 * shrink, h * n.footprint / 2 * shrink
        fr = self.frame
        hf, wf = fr.image_size
        s = fr.footprint
        x0 = fr.centre[0] - n.centre[0] + (np.arange(wf) - wf / 2) * s            # left edge, from the axis
        y0 = fr.centre[1] - n.centre[1] - (np.arange(hf) - hf / 2) * s            # top edge
        xl, xr = x0[None, :], x0[None, :] + s
        yt, yb = y0[:, None], y0[:, None] - s
        out = np.zeros((hf, wf), bool)
        tol = 1e-9 * s
        if dx > 1e-12:
            out |= xr + reach * dx > half_w + tol
        if dx < -1e-12:
            out |= xl + reach * dx < -half_w - tol
        if dy > 1e-12:
            out |= yt + reach * dy > half_h + tol
        if dy < -1e-12:
            out |= yb + reach * dy < -half_h - tol
        return out

    def supported(self, light: ArrayLike) -> NDArray[np.bool_]:
        """Far pixels predicted for ``light``: :attr:`support`, minus :meth:`shadow_border` with ``border="shadow"``."""
        if self.options["border"] == "shadow":
            return self.support & ~self.shadow_border(light)
        return self.support.copy()

    def predict(self, light: ArrayLike, seed: int) -> NDArray[np.float64]:
        """The far image for a light.

        Parameters
        ----------
        light : array_like, shape (3,)
            Unit light vector above the horizon.
        seed : int
            Monte Carlo seed in ``[0, 2³²)`` (same seed, same image, bitwise).

        Returns
        -------
        ndarray, shape (H', W', 3), float64
            Linear radiance in the CPS result's units; NaN outside
            :meth:`supported`; then the optional PSF.
        """
        if np.shape(light) != (3,):
            raise ValueError(f"light: expected shape (3,), got {np.shape(light)}")
        L = validate_lights(np.asarray(light, np.float64)[None], "light")[0]
        self.scene.set_light(L)
        img = self.scene.render(int(seed)).astype(np.float64)
        img[~self.supported(L)] = np.nan
        return apply_psf(img, self.options["psf"])


def rendered_predictor(result: Any, ratio: float, view: _render.View, *, recovered: Any = None,
                       height_method: str = "poisson", detrend: str = "quadratic", mesh: str = "continuous",
                       subdivision: int = 2,
                       spp: int = 16, sampler: str = "multijitter", integrator: str = "direct",
                       max_depth: int = 2, irradiance: float = float(np.pi), min_coverage: float = 0.5,
                       border: str = "shadow", psf: float | ArrayLike | None = None,
                       variant: str = "auto") -> RenderedPredictor:
    """Build the recovered surface as a Mitsuba scene seen by the far camera ("renAB").

    Surface model.  The surface recovered from the near CPS result
    (:func:`pbrtex.surface.from_cps`: footprint-mean heights at the pixel
    centres, invalid pixels filled, the integration's quadratic drift
    removed, :func:`detrend_height`; the gradient filled likewise) becomes one
    plane per near pixel, through the recovered height on the near camera's
    ray through the pixel centre, with the CPS gradient; each plane is cut
    along the near camera's rays through the pixel's corners
    (:func:`pbrtex.render.facet_mesh_arrays`), so the near camera sees pixel
    ``(i, j)`` exactly on its own facet, perspective included.  Each pixel is
    split into ``subdivision²`` sub-facets shaded by :func:`subfacet_shading`
    (the linear reconstruction of the pixel's ``b = albedo · n`` that keeps
    its mean).  ``mesh="continuous"`` joins the facets into one height field
    through averaged corner heights (default: no vertical walls, which on a
    smooth surface cast spurious thin shadows); ``"facets"`` keeps each plane
    and closes the steps with walls.  The far camera — ``ratio`` times the
    height and footprint, same axis — renders it with the rig's Mitsuba code
    (:func:`pbrtex.render.load_facet_scene`).

    What is exact (up to Monte Carlo noise).  Where nothing is shadowed and
    every sub-facet faces the light, each near pixel's facets reproduce
    :func:`pbrtex.relight.render` of that pixel, so at an integer ratio with
    the orthographic camera the rendered prediction equals :func:`direct`;
    at non-integer ratios a far pixel that covers part of a near pixel gets
    the sub-facets' linear reconstruction instead of the uniform pixel
    (``subdivision = 2`` puts the far-pixel borders of ratio 1.5 on sub-facet
    borders); the perspective camera sees each facet where it is, with the
    parallax between the two distances.  Cast shadows come from the
    recovered heights; how right they are depends on those heights.

    The border.  The far frame is the near view (the frame of :func:`direct`,
    :func:`frame_view`), and nothing outside it is invented: the mesh ends at
    the near view's edge.  Far pixels are NaN where the valid near area
    fraction is below ``min_coverage`` (as for :func:`direct`), where part of
    the footprint would be seen past the mesh's edge (perspective: a point at
    height z > 0 near the edge is seen further out from the far camera — a
    pixel or less on the rigs), and, with ``border="shadow"`` (default),
    where a shadow cast from outside the near view could fall
    (:meth:`RenderedPredictor.shadow_border`: within
    ``(z_max − z)/tan ε`` of the view's edge toward the light).  With
    ``border="view"`` those pixels are kept and simply lack such shadows.

    Parameters
    ----------
    result : CPSResult
        Near-distance photometric stereo (albedo in image units ``ρE/π``).
    ratio : float
        ``d_far / d_near ≥ 1`` (1: render at the near distance).
    view : pbrtex.render.View
        The near camera: ``image_size`` = the CPS result's shape, footprint,
        camera type and distance; its ``centre`` is the common axis.
    recovered : RecoveredSurface, optional
        :func:`pbrtex.surface.from_cps` of ``result`` (default: computed with
        ``height_method``).
    height_method : str
        :data:`pbrtex.surface.METHODS` key.
    detrend : {"quadratic", "plane", "none"}
        Trend removed from the heights before the mesh is built
        (:func:`detrend_height`: integration drift, not relief).
    mesh : {"continuous", "facets"}
    subdivision : int
        Sub-facets per pixel and axis (1: uniform pixels, as :func:`direct`
        with ``method="box"``).
    spp, sampler, integrator, max_depth
        :class:`pbrtex.render.RenderSettings`.
    irradiance : float
        ``E`` of the data (the CPS albedo is ``ρE/π``); the reflectance given
        to Mitsuba is ``albedo · π/E``.  Only the ``path`` integrator cares
        (it is clipped to [0, 1] there, with a warning); ``direct`` is linear
        in it and renders ``albedo · n̂·L`` in the CPS units whatever E is.
    min_coverage : float in [0, 1]
    border : {"shadow", "view"}
    psf : None, float or 2-D array
        :func:`apply_psf` after rendering.
    variant : str
        :func:`pbrtex.render.select_variant`.

    Returns
    -------
    RenderedPredictor
        Change the light and render with :meth:`RenderedPredictor.predict`.

    Raises
    ------
    ValueError
        Bad arguments (named), a view that does not match the result.
    """
    _check_result(result)
    k = check_ratio(ratio)
    if not isinstance(view, _render.View):
        raise ValueError(f"view: expected a pbrtex.render.View of the near camera, got {type(view).__name__}")
    v = np.asarray(result.valid, bool)
    if tuple(view.image_size) != v.shape:
        raise ValueError(f"view: image_size {tuple(view.image_size)} does not match the CPS result's {v.shape}")
    if mesh not in _render.FACET_MESHES:
        raise ValueError(f"mesh: expected one of {_render.FACET_MESHES}, got {mesh!r}")
    if border not in BORDERS:
        raise ValueError(f"border: expected one of {BORDERS}, got {border!r}")
    if detrend not in DETRENDS:
        raise ValueError(f"detrend: expected one of {sorted(DETRENDS)}, got {detrend!r}")
    if not 0.0 <= float(min_coverage) <= 1.0:
        raise ValueError(f"min_coverage: expected a value in [0, 1], got {min_coverage!r}")
    if not (np.isfinite(irradiance) and irradiance > 0):
        raise ValueError(f"irradiance: expected a number > 0, got {irradiance!r}")
    if psf is not None:
        apply_psf(np.zeros((1, 1)), psf)          # validates psf
    settings = _render.RenderSettings(spp=int(spp), sampler=sampler, integrator=integrator,
                                      max_depth=int(max_depth), irradiance=float(irradiance))
    if not v.any():
        raise ValueError("result: no valid pixel to build a surface from")
    rs = recovered if recovered is not None else _surface.from_cps(result, view.footprint, height_method)
    if tuple(rs.height.shape) != v.shape:
        raise ValueError(f"recovered: height shape {rs.height.shape} does not match the CPS result's {v.shape}")
    pq = _surface.fill_invalid(np.stack([np.asarray(result.p, np.float64), np.asarray(result.q, np.float64)], -1), v)
    p, q = pq[..., 0], pq[..., 1]
    normal = normal_from_gradient(p, q)
    n_sub, a_sub = subfacet_shading(rs.albedo, normal, v, subdivision)
    refl = a_sub * (np.pi / float(irradiance))
    if integrator == "path":
        out = (refl < 0) | (refl > 1)
        if out.any():
            import warnings

            warnings.warn(f"rendered prediction: {int(out.any(-1).sum())} sub-facet albedo value(s) outside [0, 1] "
                          "clipped for the path integrator", RuntimeWarning, stacklevel=2)
            refl = np.clip(refl, 0.0, 1.0)
    height = detrend_height(rs.height, detrend)
    arrays = _render.facet_mesh_arrays(height, p, q, n_sub, view, subdivision=subdivision, mesh=mesh)
    frame = frame_view(view, k)
    scene = _render.load_facet_scene(arrays, refl, frame, settings, axis=tuple(view.centre), variant=variant)
    # pixels predictable for every light
    ones = np.ones(v.shape)
    covered, coverage = area_average(ones, k, valid=v, min_coverage=min_coverage)
    cover_ok = np.isfinite(covered)
    # lowest and highest corner of each near pixel's plane
    z_low_near = height - (np.abs(p) + np.abs(q)) * view.footprint / 2
    z_high_near = height + (np.abs(p) + np.abs(q)) * view.footprint / 2
    support = cover_ok & _on_surface(view, frame, z_low_near, z_high_near)
    z_low = _block_min(z_low_near, k, frame.image_size)
    opts = {"height_method": rs.method, "detrend": detrend, "mesh": mesh, "subdivision": int(subdivision), "spp": scene.spp,
            "sampler": sampler, "integrator": integrator, "max_depth": int(max_depth),
            "irradiance": float(irradiance), "min_coverage": float(min_coverage), "border": border, "psf": psf,
            "variant": scene.variant}
    return RenderedPredictor(scene, view, k, frame, coverage, support, z_low, arrays.z_range, arrays.n_clipped, opts)


def _on_surface(near: _render.View, frame: _render.View, z_low: NDArray[np.float64], z_high: NDArray[np.float64]
                ) -> NDArray[np.bool_]:
    """Far pixels whose rays meet the mesh inside the near view.

    Perspective: a far ray through ``x`` (from the axis, at z = 0) is at
    ``x (D − z)/D`` at height z (``D = k d``), the near view's edge at
    ``X (d − z)/d``; the ray stays inside at every height in
    ``[z_lo, z_hi]`` (the condition is monotonic in z) where those bound the
    surface within ``2k + 1`` near pixels of that side of the view (``z_low``,
    ``z_high``: per near pixel, the lowest and highest corner of its plane).
    Orthographic: every frame pixel.
    """
    hf, wf = frame.image_size
    if near.camera != "perspective":
        return np.ones((hf, wf), bool)
    h, w = near.image_size
    d, D = near.camera_distance, frame.camera_distance
    s = frame.footprint
    band = int(np.ceil(2 * frame.footprint / near.footprint)) + 1
    sides = {"left": (slice(None), slice(0, band)), "right": (slice(None), slice(w - band, w)),
             "top": (slice(0, band), slice(None)), "bottom": (slice(h - band, h), slice(None))}
    x0 = frame.centre[0] - near.centre[0] + (np.arange(wf + 1) - wf / 2) * s   # column edges from the axis
    y0 = frame.centre[1] - near.centre[1] - (np.arange(hf + 1) - hf / 2) * s   # row edges
    ok = {}
    for side, (edges, half) in {"left": (-x0, w), "right": (x0, w), "top": (y0, h), "bottom": (-y0, h)}.items():
        good = np.ones(edges.shape, bool)
        for z in (float(z_low[sides[side]].min()), float(z_high[sides[side]].max())):
            lim = half * near.footprint / 2 * (d - z) / d * (1 + 1e-9)
            good &= edges * (D - z) / D <= lim
        ok[side] = good[:-1] & good[1:]
    return (ok["top"] & ok["bottom"])[:, None] & (ok["left"] & ok["right"])[None, :]


def _block_min(x: NDArray[np.float64], k: float, shape: tuple[int, int]) -> NDArray[np.float64]:
    """Minimum of ``x`` over the near pixels each far pixel (ratio ``k``) overlaps."""
    out = x
    for axis, nf in ((0, shape[0]), (1, shape[1])):
        i = np.arange(nf)
        lo = np.floor(i * k + 1e-9).astype(int)
        hi = np.minimum(np.ceil((i + 1) * k - 1e-9).astype(int), out.shape[axis])
        span = int((hi - lo).max())
        parts = [np.take(out, np.minimum(lo + o, hi - 1), axis=axis) for o in range(span)]
        out = np.minimum.reduce(parts)
    return out


def rendered(result: Any, light: ArrayLike, ratio: float, view: _render.View, *, seed: int = 0,
             **options: Any) -> NDArray[np.float64]:
    """Rendered prediction ("renAB") for one light: :func:`rendered_predictor` then
    :meth:`RenderedPredictor.predict`.

    Parameters
    ----------
    result, ratio, view, **options
        See :func:`rendered_predictor`.
    light : array_like, shape (3,)
        Unit light vector above the horizon.
    seed : int
        Monte Carlo seed.

    Returns
    -------
    ndarray, shape (floor(H / ratio), floor(W / ratio), 3)
        In the frame of :func:`direct`; NaN where not supported.

    For several lights build the predictor once (the scene is reused).
    """
    return rendered_predictor(result, ratio, view, **options).predict(light, seed)


# ------------------------------------------------------------ the registered built-ins
# The thesis' two predictions and the rendered one as entries of pbrtex.registry.PREDICTIONS, exactly
# as a plug-in registers its own: the evaluation's tables loop over the registry (labels: their thesis
# row and column names).

def _near_of_frame(frame: _render.View | None, ratio: float, shape: tuple[int, int]) -> _render.View:
    """The near camera whose :func:`frame_view` at ``ratio`` is ``frame`` (a near view of ``shape`` pixels)."""
    if frame is None:
        raise ValueError("rendered prediction: the dataset records no pixel footprint (world units), so the "
                         "recovered heights have no scale")
    k = check_ratio(ratio)
    h, w = int(shape[0]), int(shape[1])
    hf, wf = frame.image_size
    f = frame.footprint / k
    cx = frame.centre[0] + w * f / 2 - wf * k * f / 2
    cy = frame.centre[1] - h * f / 2 + hf * k * f / 2
    return _render.View((h, w), f, frame.camera, frame.camera_distance / k, (cx, cy))


def _direct_entry(result: Any, light: ArrayLike, ratio: float, view: Any, *, seed: int = 0,
                  **options: Any) -> NDArray[np.float64]:
    """:func:`direct` as a registered prediction (``view`` and ``seed`` unused)."""
    return direct(result, light, ratio, **options)


def _via_surface_entry(result: Any, light: ArrayLike, ratio: float, view: Any, *, seed: int = 0,
                       **options: Any) -> NDArray[np.float64]:
    """:func:`via_surface` as a registered prediction (``view`` and ``seed`` unused)."""
    return via_surface(result, light, ratio, **options)


def _surface_shape_entry(result: Any, ratio: float, view: Any, *, seed: int = 0, psf: Any = None,
                         **options: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """``(p, q, valid)`` of :func:`surface` (the shape of "surAB"; the PSF is an image option)."""
    s = surface(result, ratio, **options)
    return s.p, s.q, s.valid


def _rendered_entry(result: Any, light: ArrayLike, ratio: float, view: Any, *, seed: int = 0,
                    **options: Any) -> NDArray[np.float64]:
    """:func:`rendered` as a registered prediction: the near camera recovered from the far frame ``view``."""
    return rendered(result, light, ratio, _near_of_frame(view, ratio, result.shape), seed=seed, **options)


_PREDICT_OPTIONS = ("psf", "min_coverage", "method")

register_prediction("ima", _direct_entry, options=_PREDICT_OPTIONS, cps_shape=True, thesis=True, builtin=True,
                    labels={"table_6_4": "", "table_6_5": None, "recognition": None},
                    description="direct image prediction: the near CPS relit, then area-averaged (thesis imaAB)")
register_prediction("sur", _via_surface_entry, shape=_surface_shape_entry, options=_PREDICT_OPTIONS, thesis=True,
                    builtin=True, labels={"table_6_4": None, "table_6_5": "", "recognition": None},
                    description="prediction via the surface: footprint means of p, q and albedo, relit (thesis surAB)")
register_prediction("ren", _rendered_entry, options=("psf", "min_coverage"), cps_shape=True, builtin=True,
                    figures=False, labels={"recognition": "render"},
                    description="the surface recovered from the near CPS rendered by Mitsuba with the far camera")
