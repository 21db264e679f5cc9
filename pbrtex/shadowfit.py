"""Heights recovered so that their cast shadows match the near photometric images (project issue 20).

:func:`pbrtex.surface.from_cps` integrates the CPS gradient.  On rough textures those heights are
too flat (regression slope 0.66 against the exact footprint-mean truth on the default set's T15,
0.72 on T20; ``experiments/shadow_surface.py``), so the surface rendered from them casts almost no
shadows: 0.2 % of T15's (pixel, light) pairs are shadowed at the pixel centre for the rig's four
lights where the images show 2.7 % flagged by CPS and the truth 4.8 % lit less than half.  The
cause is not shadow handling: integrating the exact truth *normal* (the normalised footprint mean
of n̂ — what an ideal, shadow-free photometric stereo measures) gives 0.57, flatter still.  A pixel
that holds part of a steep face averages ``n̂``, which weights the face by its projected area, so
the gradient of the mean normal is below the mean gradient (docs/DESIGN.md §5, *Limits*).  The
shading is right (it is what the images show); what the images also show, and the gradient
misses, is how far each relief casts its shadow.

The model (:func:`shadow_fit`).  Heights ``h = h₀ + δ``, ``h₀`` the plain integration
(:func:`pbrtex.surface.from_cps`).  ``δ`` minimises

    Σ_pairs w_ab (δ_b − δ_a)²  +  μ Σ_active (h(c) − h(x) − r s tan ε − [m s])²

over the 4-neighbour pairs (``w = 1`` between valid pixels, ``invalid_weight`` where a pair
touches an invalid pixel, whose gradient was only filled) and the *active shadow constraints*:

* a pixel ``x`` observed in shadow under light ``k`` whose heights do not shadow it: its caster
  ``c`` — the point ahead along the light (``x + r ℓ``, bilinear between pixel centres) where
  the surface rises most above the light ray — is raised relative to ``x`` until the ray from
  ``x`` passes ``margin`` pixel footprints (``m s``) below it;
* a pixel observed lit whose heights shadow it: its caster is lowered until the ray just
  clears it.

Observed shadows (:func:`observed_shadows`): from the CPS codes alone (a pixel solved without
image k because k was dark or a residual shadow: shadowed under k; the others valid: lit), and,
with the images, also the dark flags of :func:`pbrtex.cps.dark_flags` at every pixel (the
invalid pixels with two or more dark images among them), where the image is below half the
shading its normal predicts.  A dark pair that the shading explains (a facet lit at grazing
incidence, not shadowed) is left out (``shading_test``).

The constraints are an active set: a constraint once violated stays active (its caster re-chosen
from the current heights) and the least-squares problem is re-solved (SuperLU of the normal
equations) until no new constraint becomes active or ``iterations`` is reached.  With
no observed shadow, or none violated, ``δ = 0`` and the result *is* :func:`~pbrtex.surface.from_cps`'s
(same arrays).  The shadows are tested on the quadratically detrended heights (what
:func:`pbrtex.predict.rendered_predictor` renders); ``δ`` is added to the heights as integrated.

What was considered and not chosen (measured on the default set, ``experiments/shadow_surface.py``):

* a global height scale ``s·h₀`` fitted to the observed shadows: the CPS heights are locally too
  smooth, so a scale that gives the observed shadow *count* overshoots the relief (T15: the
  misclassification of the CPS codes is smallest at s = 1.8, slope 1.19; T20: 1.8, 1.29), and
  the fractional lit estimates from the images pick s = 1.4 (T15, slope 0.93) but 1.1 on T20
  (0.79): not reliable across textures (:func:`fit_height_scale` stays for that comparison);
* re-solving the gradient with the images predicted in shadow left out (``resolve=True``):
  shadow-free normals are flatter (the 0.57 above); measured in the experiment.

Geometry.  The heights are on the pixel grid ``x = col·s, y = −row·s`` (orthographic): a
perspective near view displaces a point at height z by ``x z/d`` (under a pixel on the default
rig), which the shadow test ignores.

Measured (``experiments/shadow_surface.py /work/baseline/demo --render``: 96 px default rig, A → B,
defaults; slope and correlation of the detrended heights against the exact truth; tB vs renAB the
mean squared ΔE*uv of the rendered prediction at tilts 30/120/210/300°):

=======  ===============  ===============  ===============  ==========================
texture  plain            codes            images           tB vs renAB plain/codes/img
=======  ===============  ===============  ===============  ==========================
T15      0.661 (0.918)    0.892 (0.948)    0.904 (0.949)    10.25 / 9.61 / 9.05
T20      0.719 (0.910)    0.900 (0.936)    0.888 (0.939)    11.42 / 10.87 / 10.58
T5       0.928 (0.994)    0.971 (0.997)    0.950 (0.996)    1.05 / 1.02 / 1.04
T1       0.991 (0.999)    unchanged        unchanged        0.54
=======  ===============  ===============  ===============  ==========================

(the true heights, CPS shading kept, give 8.4 on T15: docs/DESIGN.md §5).  Thesis scale (T15, 408 px,
``scenes/thesis.toml``): slope 0.720 (0.891) plain, 0.905 (0.935) codes, 0.928 (0.912) images;
tB vs renAB 11.97 / 10.74 / 10.38 (true heights: 8.8); the fit 22–25 s on a loaded 2-core machine
(plain integration 1.1 s).  Every dark pair as a
shadow (``shading_test=False``) gives slopes 1.02 / 1.02 but worse predictions (13.9 / 13.5), the
global scale (1.5 on T15: slope 0.99) 12.2.  The fit takes 0.3–0.9 s per 96² texture.  The
correction ``δ`` is a membrane pulled at points (the casters), so it is peaked there: the
geometry's normal (CPS gradient plus ∇δ) is 7–8° from the truth normal on T15 (plain 2.7°).  The
rendered prediction shades with the CPS normals either way; only its cast shadows use ``δ``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from . import surface as _surface
from .conventions import gradient_from_normal, light_angles, normal_from_gradient, unit_lights
from .cps import DEFAULT_DARK, DEFAULT_MIN_SIGNAL, dark_flags, decode_code, white_level
from .cps.core import Reason
from .predict import detrend_height

__all__ = [
    "ShadowFit",
    "shadow_fit",
    "shadow_consistent_surface",
    "observed_shadows",
    "horizon",
    "cast_lit",
    "fit_height_scale",
    "DEFAULT_WEIGHT",
    "DEFAULT_MARGIN",
    "DEFAULT_INVALID_WEIGHT",
    "DEFAULT_ITERATIONS",
    "DEFAULT_LIT_FRACTION",
]

#: Weight μ of a shadow constraint relative to one neighbour pair (default of :func:`shadow_fit`).
#: Measured on the default set's T15 / T20 with the images and every dark pair as a shadow
#: (``shading_test=False``, margin 0.25, an earlier draft's lit constraints): slope 0.931 / 0.924 and
#: correlation 0.948 / 0.929 with μ = 10; 0.955 / 0.940, 0.939 / 0.912 with μ = 30; 0.954 / 0.945,
#: 0.929 / 0.899 with μ = 100 (margin 0: 0.914 / 0.916; margin 0.5: 0.925 / 0.862).
DEFAULT_WEIGHT = 30.0
#: Margin of a shadow constraint in pixel footprints (the ray passes this far from the caster).
DEFAULT_MARGIN = 0.25
#: Weight of a neighbour pair touching an invalid pixel (its gradient was filled, not measured).
DEFAULT_INVALID_WEIGHT = 0.1
#: Active-set iterations (each one sparse solve); the default set converges in 3–8.
DEFAULT_ITERATIONS = 20
#: With the images, the largest ratio of an image to the shading its pixel's normal and albedo
#: predict that counts as a cast shadow (:func:`observed_shadows`).
DEFAULT_LIT_FRACTION = 0.5


# --------------------------------------------------------------------------- kernels
@numba.njit(cache=True)
def _bilinear(h: Any, r: float, c: float) -> float:
    H, W = h.shape
    r = min(max(r, 0.0), H - 1.0)
    c = min(max(c, 0.0), W - 1.0)
    i = min(int(r), H - 2)
    j = min(int(c), W - 2)
    fr = r - i
    fc = c - j
    return (h[i, j] * (1 - fr) * (1 - fc) + h[i + 1, j] * fr * (1 - fc) + h[i, j + 1] * (1 - fr) * fc
            + h[i + 1, j + 1] * fr * fc)


@numba.njit(cache=True)
def _horizon(h: Any, rise: float, dc: float, dr: float, reach: float, step: float, r0: Any, c0: Any,
             h0: Any, t_out: Any, phi_out: Any) -> None:
    """For start points (r0, c0) at heights h0 (pixel units, rise = s tan ε per pixel): the maximum of
    ``h(x + tℓ) − h0 − t·rise`` over ``t = step, 2 step, … ≤ reach`` inside the grid, and its t."""
    H, W = h.shape
    for n in range(r0.size):
        best = -np.inf
        tb = 0.0
        t = step
        while t <= reach:
            rr = r0[n] + t * dr
            cc = c0[n] + t * dc
            if rr < 0.0 or cc < 0.0 or rr > H - 1.0 or cc > W - 1.0:
                break
            v = _bilinear(h, rr, cc) - h0[n] - t * rise
            if v > best:
                best = v
                tb = t
            t += step
        phi_out[n] = best
        t_out[n] = tb


def _light_frame(light: ArrayLike) -> tuple[float, float, float]:
    """``(dc, dr, tan ε)``: the light's horizontal direction in (col, row) pixel steps and tan ε."""
    L = unit_lights(np.asarray(light, np.float64).reshape(1, 3), "light")[0]
    tilt, elev = light_angles(L)
    return math.cos(float(tilt)), -math.sin(float(tilt)), math.tan(float(elev))


def _check_height(height: ArrayLike) -> NDArray[np.float64]:
    h = np.ascontiguousarray(height, dtype=np.float64)
    if h.ndim != 2 or min(h.shape) < 2 or not np.all(np.isfinite(h)):
        raise ValueError(f"height: expected finite values of shape (H, W), H, W >= 2, got shape {h.shape}")
    return h


def _reach(h: NDArray[np.float64], s: float, tan_e: float, reach: float | None) -> float:
    if reach is None:
        return float(np.ptp(h)) / (s * tan_e) + 2.0
    r = float(reach)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(f"reach: expected a positive number of pixels, got {reach!r}")
    return r


def horizon(height: ArrayLike, footprint: float, light: ArrayLike, *, reach: float | None = None,
            step: float = 0.5) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """How far the surface ahead of each pixel centre rises above the light ray through it.

    The surface is the bilinear interpolant of ``height`` between pixel centres (spacing
    ``footprint``, x = +col, y = −row); the ray from pixel centre ``x`` toward the light rises
    by ``tan ε`` per unit of horizontal distance.  Sampled every ``step`` pixels along the
    light's horizontal direction up to ``reach`` pixels or the grid's border (nothing outside
    casts shadows).

    Parameters
    ----------
    height : array_like, shape (H, W)
        Heights in world units.
    footprint : float
        Pixel spacing in world units (> 0).
    light : array_like, shape (3,)
        Unit light vector (surface → light), ``L_z > 0``.
    reach : float, optional
        Pixels searched (default: ``ptp(height)/(footprint tan ε) + 2``, beyond which nothing can rise
        above the ray).
    step : float
        Sample spacing along the light, pixels (> 0).

    Returns
    -------
    phi : ndarray, shape (H, W)
        ``max_t h(x + tℓ) − h(x) − t·s·tan ε`` in world units: > 0 where the pixel centre is in a
        cast shadow; ``−inf`` where no sample lies inside the grid.
    t : ndarray, shape (H, W)
        The distance in pixels of that maximum (the caster).

    Examples
    --------
    A wall of height 0.1 two pixels to the right of column 0, light from the right at 45°:

    >>> import numpy as np
    >>> h = np.zeros((3, 8)); h[:, 2:] = 0.1
    >>> phi, t = horizon(h, 0.01, [np.sqrt(0.5), 0.0, np.sqrt(0.5)])
    >>> bool(phi[1, 0] > 0), bool(phi[1, 5] > 0)
    (True, False)
    """
    h = _check_height(height)
    s = _surface.check_footprint(footprint)
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"step: expected a positive number of pixels, got {step!r}")
    dc, dr, tan_e = _light_frame(light)
    H, W = h.shape
    rr, cc = np.meshgrid(np.arange(H, dtype=np.float64), np.arange(W, dtype=np.float64), indexing="ij")
    phi = np.empty(H * W)
    t = np.empty(H * W)
    _horizon(h, s * tan_e, dc, dr, _reach(h, s, tan_e, reach), float(step), rr.ravel(), cc.ravel(), h.ravel(),
             t, phi)
    return phi.reshape(H, W), t.reshape(H, W)


def cast_lit(height: ArrayLike, footprint: float, light: ArrayLike, *, samples: int = 2, step: float = 0.5,
             reach: float | None = None) -> NDArray[np.float64]:
    """Fraction of each pixel not in a cast shadow (attached shadows not included).

    ``samples × samples`` points per pixel (at the sub-cell centres, on the bilinear surface of
    :func:`horizon`), each lit or not by the horizon test.

    Returns
    -------
    ndarray, shape (H, W), values in [0, 1] (multiples of ``1/samples²``).
    """
    h = _check_height(height)
    s = _surface.check_footprint(footprint)
    n = int(samples)
    if n != samples or n < 1:
        raise ValueError(f"samples: expected an integer >= 1, got {samples!r}")
    dc, dr, tan_e = _light_frame(light)
    H, W = h.shape
    off = (np.arange(n) + 0.5) / n - 0.5
    rows = np.arange(H)[:, None] + off[None, :]                      # (H, n)
    cols = np.arange(W)[:, None] + off[None, :]                      # (W, n)
    r0 = np.ascontiguousarray(np.broadcast_to(rows[:, :, None, None], (H, n, W, n))).ravel()
    c0 = np.ascontiguousarray(np.broadcast_to(cols[None, None, :, :], (H, n, W, n))).ravel()
    h0 = _bilinear_many(h, r0, c0)
    phi = np.empty(r0.size)
    t = np.empty(r0.size)
    _horizon(h, s * tan_e, dc, dr, _reach(h, s, tan_e, reach), float(step), r0, c0, h0, t, phi)
    lit = (phi <= 0).reshape(H, n, W, n)
    return lit.mean(axis=(1, 3))


@numba.njit(cache=True)
def _bilinear_many_k(h: Any, r: Any, c: Any, out: Any) -> None:
    for n in range(r.size):
        out[n] = _bilinear(h, r[n], c[n])


def _bilinear_many(h: NDArray[np.float64], r: NDArray[np.float64], c: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.empty(r.size)
    _bilinear_many_k(h, r, c, out)
    return out


# --------------------------------------------------------------------------- observations
def observed_shadows(result: Any, images: ArrayLike | None = None, *, dark: float = DEFAULT_DARK,
                     min_signal: float = DEFAULT_MIN_SIGNAL, lit_fraction: float = DEFAULT_LIT_FRACTION,
                     normal: ArrayLike | None = None, albedo: ArrayLike | None = None,
                     shading_test: bool = True) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which (light, pixel) pairs the near photometric set shows in cast shadow, and which lit.

    A pair is *shadowed* where the image is dark or darker than the Lambertian shading of the
    pixel's normal and albedo predicts, ``ĝ_k = mean_c(albedo_c) · max(0, n̂·L_k)``, and that
    shading does not explain it:

    * from the CPS codes: the pixel was solved without image ``k`` because it was dark
      (:attr:`~pbrtex.cps.Reason.DARK`) — shadowed if ``ĝ_k >= dark · median_j ĝ_j`` (unshadowed,
      image k would not have been dark; otherwise the facet is merely turned away) — or because
      of the residual's shadow cue (:attr:`~pbrtex.cps.Reason.RESIDUAL_SHADOW`, darker than
      predicted);
    * with the images, also every pixel (the invalid ones included, with the filled ``normal`` and
      ``albedo``) whose grey image is below ``lit_fraction · ĝ_k`` and is flagged dark
      (:func:`pbrtex.cps.dark_flags`) or was rejected as above.

    A valid pixel is *lit* under every light it is not shadowed under (a highlight is lit too).

    Parameters
    ----------
    result : pbrtex.cps.CPSResult
        ``code``, ``valid``, ``normal``, ``albedo``, ``lights`` are used.
    images : array_like, shape (K, H, W, 3), optional
        The photometric images.
    dark, min_signal : float
        The dark flags' thresholds (:func:`pbrtex.cps.dark_flags`).
    lit_fraction : float
        With the images: the largest ``g_k / ĝ_k`` taken as a cast shadow.
    normal, albedo : array_like, shapes (H, W, 3), optional
        Normals and albedo for the invalid pixels (e.g. from the filled gradient and
        :func:`pbrtex.surface.fill_albedo`); without them invalid pixels are unknown.
    shading_test : bool
        False: every dark or rejected pair is shadowed, explained by shading or not (more shadows
        and steeper fits; on the default set T15 slope 0.95 instead of 0.88, but T11 1.02 with its
        correlation 0.984 → 0.949, and shadow-free Gaussian bumps 13 % too high: dark by grazing
        light is not a shadow).

    Returns
    -------
    shadowed, lit : ndarray of bool, shape (K, H, W)
        Disjoint; pairs in neither are unknown.
    """
    for attr in ("code", "valid", "normal", "albedo", "lights"):
        if not hasattr(result, attr):
            raise ValueError(f"result: has no attribute {attr!r} (expected a CPSResult)")
    S = np.asarray(result.lights, np.float64)
    K = S.shape[0]
    valid = np.asarray(result.valid, bool)
    shape = valid.shape
    img, reason = decode_code(np.asarray(result.code))
    n = np.where(valid[..., None], np.nan_to_num(np.asarray(result.normal, np.float64)), np.nan)
    a = np.where(valid, np.nan_to_num(np.asarray(result.albedo, np.float64)).mean(axis=-1), np.nan)
    for name, x in (("normal", normal), ("albedo", albedo)):
        if x is not None and np.shape(x) != shape + (3,):
            raise ValueError(f"{name}: expected shape {shape + (3,)}, got {np.shape(x)}")
    if normal is not None:
        n = np.where(valid[..., None], n, np.asarray(normal, np.float64))
    if albedo is not None:
        a = np.where(valid, a, np.asarray(albedo, np.float64).mean(axis=-1))
    g_hat = a[None] * np.clip(np.einsum("hwj,kj->khw", n, S), 0.0, None)          # (K, H, W), NaN unknown
    with np.errstate(invalid="ignore"):
        not_shading = g_hat >= dark * np.median(g_hat, axis=0)[None]
    dark_k = np.stack([(reason == int(Reason.DARK)) & (img == k) for k in range(K)])
    cue_k = np.stack([(reason == int(Reason.RESIDUAL_SHADOW)) & (img == k) for k in range(K)])
    if not shading_test:
        not_shading = np.ones_like(not_shading)
    shadowed = (dark_k & not_shading) | cue_k
    if images is not None:
        I = np.asarray(images, np.float64)
        if I.ndim != 4 or I.shape[0] != K or I.shape[1:3] != shape:
            raise ValueError(f"images: expected shape ({K}, {shape[0]}, {shape[1]}, C), got {I.shape}")
        g = I.mean(axis=-1)
        flagged = dark_flags(g, dark, min_signal, white_level(I)) | dark_k | cue_k
        with np.errstate(invalid="ignore"):
            shadowed = flagged & ((g < lit_fraction * g_hat) | (not shading_test))
    lit = valid[None] & ~shadowed
    return shadowed, lit


# --------------------------------------------------------------------------- the fit
@dataclass(frozen=True, eq=False)
class ShadowFit:
    """Result of :func:`shadow_fit`.

    Attributes
    ----------
    surface : pbrtex.surface.RecoveredSurface
        Heights ``h₀ + δ`` (mean 0 over the valid pixels), the CPS albedo filled as
        :func:`pbrtex.surface.from_cps` fills it; ``method`` is the integration method plus
        ``"+shadowfit"`` (or the plain method where ``δ = 0``).
    plain : pbrtex.surface.RecoveredSurface
        :func:`pbrtex.surface.from_cps` of the result (``h₀``).
    iterations : int
        Active-set iterations run (sparse solves: ``iterations`` or one fewer).
    active : ndarray of int, shape (K, H, W)
        +1 where a "shadowed" constraint is active, −1 a "lit" one, 0 none.
    observed : tuple of (K, H, W) bool arrays
        ``(shadowed, lit)`` of :func:`observed_shadows`.
    agreement : dict
        ``{"before": f0, "after": f1}``: fraction of the observed (shadowed or lit) pairs that the
        heights reproduce at the pixel centres (:func:`horizon`).
    """

    surface: Any
    plain: Any
    iterations: int
    active: NDArray[np.int8]
    observed: tuple[NDArray[np.bool_], NDArray[np.bool_]]
    agreement: dict[str, float] = field(default_factory=dict)


def _membrane(valid: NDArray[np.bool_], invalid_weight: float) -> sp.csr_matrix:
    """``Dᵀ W D`` of the 4-neighbour differences (``W``: 1 between valid pixels, else ``invalid_weight``)."""
    H, W = valid.shape
    idx = np.arange(H * W).reshape(H, W)
    a = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
    b = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
    v = valid.ravel()
    w = np.where(v[a] & v[b], 1.0, float(invalid_weight))
    m = a.size
    D = sp.csr_matrix((np.concatenate([-np.ones(m), np.ones(m)]),
                       (np.concatenate([np.arange(m), np.arange(m)]), np.concatenate([a, b]))), shape=(m, H * W))
    return (D.T @ sp.diags(w) @ D).tocsr()


def _caster_rows(h: NDArray[np.float64], s: float, frame: tuple[float, float, float], reach: float, step: float,
                 sel: NDArray[np.bool_]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64],
                                                  NDArray[np.float64], NDArray[np.float64]]:
    """For the selected pixels: their flat index, the caster's 4 bilinear pixel indices and weights, the
    caster distance ``t`` (pixels) and whether a caster exists (finite φ)."""
    dc, dr, tan_e = frame
    H, W = h.shape
    r, c = np.nonzero(sel)
    rf, cf = r.astype(np.float64), c.astype(np.float64)
    phi = np.empty(r.size)
    t = np.empty(r.size)
    _horizon(h, s * tan_e, dc, dr, reach, step, rf, cf, h[r, c].copy(), t, phi)
    rr, cc = rf + t * dr, cf + t * dc
    i = np.clip(np.floor(rr).astype(np.intp), 0, H - 2)
    j = np.clip(np.floor(cc).astype(np.intp), 0, W - 2)
    fr, fc = rr - i, cc - j
    ci = np.stack([i * W + j, (i + 1) * W + j, i * W + j + 1, (i + 1) * W + j + 1], axis=1)
    cw = np.stack([(1 - fr) * (1 - fc), fr * (1 - fc), (1 - fr) * fc, fr * fc], axis=1)
    return r * W + c, ci, cw, t, phi


def _agreement(h: NDArray[np.float64], s: float, lights: NDArray[np.float64], shadowed: NDArray[np.bool_],
               lit: NDArray[np.bool_], step: float) -> float:
    known = shadowed | lit
    if not known.any():
        return 1.0
    ok = 0
    for k, L in enumerate(lights):
        phi, _ = horizon(h, s, L, step=step)
        pred = phi > 0
        ok += int(((pred == shadowed[k]) & known[k]).sum())
    return ok / int(known.sum())


def _resolved_result(result: Any, images: NDArray[np.float64], lights: NDArray[np.float64],
                     h: NDArray[np.float64], s: float, step: float) -> Any:
    """``result`` with its pixels re-solved from the images whose light the heights do not shadow
    (where at least 3 remain and some image CPS used is predicted in shadow)."""
    K = lights.shape[0]
    valid = np.asarray(result.valid, bool)
    img, reason = decode_code(np.asarray(result.code))
    use = np.ones((K,) + valid.shape, bool)
    for k in range(K):
        use[k] &= ~(np.isin(reason, [int(r) for r in (Reason.DARK, Reason.SATURATED, Reason.RESIDUAL_SHADOW,
                                                      Reason.RESIDUAL_HIGHLIGHT)]) & (img == k))
    pred = np.stack([horizon(h, s, L, step=step)[0] > 0 for L in lights])
    new_use = use & ~pred
    change = valid & (new_use.sum(axis=0) >= 3) & (new_use != use).any(axis=0)
    if not change.any():
        return result
    albedo = np.array(result.albedo, np.float64, copy=True)
    normal = np.array(result.normal, np.float64, copy=True)
    pats, inv = np.unique(new_use[:, change].T, axis=0, return_inverse=True)
    rr, cc = np.nonzero(change)
    inv = np.asarray(inv).ravel()
    for pi, pat in enumerate(pats):
        sel = inv == pi
        r, c = rr[sel], cc[sel]
        P = np.linalg.pinv(lights[pat])                          # (3, k)
        b = np.einsum("jk,kpc->pcj", P, images[pat][:, r, c, :])   # (n, 3 channels, 3)
        bbar = b.mean(axis=1)
        nrm = np.linalg.norm(bbar, axis=-1)
        ok = (nrm > 0) & (bbar[:, 2] > 0)
        nh = bbar[ok] / nrm[ok, None]
        normal[r[ok], c[ok]] = nh
        albedo[r[ok], c[ok]] = np.einsum("pcj,pj->pc", b[ok], nh)
    p, q = gradient_from_normal(normal)
    p = np.where(valid, p, np.nan)
    q = np.where(valid, q, np.nan)
    normal = np.where(valid[..., None], normal_from_gradient(np.nan_to_num(p), np.nan_to_num(q)), np.nan)
    return dataclasses.replace(result, albedo=albedo, normal=normal, p=p, q=q)


def shadow_fit(images: ArrayLike | None, lights: ArrayLike, result: Any, footprint: float, *,
               iterations: int = DEFAULT_ITERATIONS, weight: float = DEFAULT_WEIGHT,
               margin: float = DEFAULT_MARGIN, invalid_weight: float = DEFAULT_INVALID_WEIGHT,
               lit_fraction: float = DEFAULT_LIT_FRACTION, shading_test: bool = True, resolve: bool = False, step: float = 0.5,
               method: str = "poisson", fill: str = "biharmonic", **options: Any) -> ShadowFit:
    """Heights whose cast shadows reproduce the shadows of the near photometric images (module docstring).

    Parameters
    ----------
    images : array_like, shape (K, H, W, 3), or None
        The photometric images of ``result`` (linear, as given to :func:`pbrtex.cps.solve`); None:
        the observed shadows come from the CPS codes alone.
    lights : array_like, shape (K, 3)
        Their unit light vectors (surface → light).
    result : pbrtex.cps.CPSResult
        Photometric stereo of the images.
    footprint : float
        Pixel footprint in world units (> 0).
    iterations : int
        Maximum active-set iterations (>= 1).
    weight : float
        μ, the weight of a shadow constraint (> 0).
    margin : float
        Pixel footprints by which a constrained ray must pass the caster (>= 0).
    invalid_weight : float
        Weight of a neighbour pair that touches an invalid pixel (> 0).
    lit_fraction, shading_test
        See :func:`observed_shadows`.
    resolve : bool
        Before the fit, re-solve the pixels whose CPS solution used an image that the plain heights
        shadow, from the other images (needs ``images``; module docstring).
    step : float
        Sample spacing of the horizon test, pixels.
    method, fill, **options
        Integration (:func:`pbrtex.surface.from_cps`).

    Returns
    -------
    ShadowFit
    """
    S = unit_lights(lights, "lights", min_count=1)
    for attr in ("p", "q", "albedo", "valid", "code", "normal"):
        if not hasattr(result, attr):
            raise ValueError(f"result: has no attribute {attr!r} (expected a CPSResult)")
    valid = np.asarray(result.valid, bool)
    if np.asarray(result.lights).shape != S.shape:
        raise ValueError(f"lights: {S.shape[0]} lights but the CPS result was solved with "
                         f"{np.asarray(result.lights).shape[0]}")
    s = _surface.check_footprint(footprint)
    it_max = int(iterations)
    if it_max != iterations or it_max < 1:
        raise ValueError(f"iterations: expected an integer >= 1, got {iterations!r}")
    for name, val, lo in (("weight", weight, 0.0), ("invalid_weight", invalid_weight, 0.0)):
        if not (np.isfinite(val) and val > lo):
            raise ValueError(f"{name}: expected a number > 0, got {val!r}")
    if not (np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin: expected a number >= 0, got {margin!r}")
    I = None
    if images is not None:
        I = np.asarray(images, np.float64)
        if I.ndim != 4 or I.shape[0] != S.shape[0] or I.shape[1:3] != valid.shape:
            raise ValueError(f"images: expected shape ({S.shape[0]}, {valid.shape[0]}, {valid.shape[1]}, C), "
                             f"got {I.shape}")
    elif resolve:
        raise ValueError("resolve: needs the images")
    plain = _surface.from_cps(result, s, method, fill=fill, **options)
    pq = _surface.fill_invalid(np.stack([np.where(valid, result.p, np.nan), np.where(valid, result.q, np.nan)], -1),
                               valid)
    shadowed, lit = observed_shadows(result, I, lit_fraction=lit_fraction, shading_test=bool(shading_test),
                                     normal=normal_from_gradient(pq[..., 0], pq[..., 1]), albedo=plain.albedo)
    before = _agreement(detrend_height(plain.height), s, S, shadowed, lit, step)
    base = plain
    hd, active, n_it = _fit_delta(detrend_height(plain.height), valid, s, S, shadowed, lit, it_max, float(weight),
                                  float(margin), float(invalid_weight), step)
    if resolve and active.any():
        # the images the fitted heights shadow, left out per pixel; then integrate and fit again
        res2 = _resolved_result(result, I, S, detrend_height(plain.height) + hd, s, step)
        if res2 is not result:
            base = _surface.from_cps(res2, s, method, fill=fill, **options)
            hd, active, n2 = _fit_delta(detrend_height(base.height), valid, s, S, shadowed, lit, it_max,
                                        float(weight), float(margin), float(invalid_weight), step)
            n_it += n2
    if not active.any() and base is plain:
        return ShadowFit(plain, plain, n_it, active, (shadowed, lit), {"before": before, "after": before})
    after = _agreement(detrend_height(base.height) + hd, s, S, shadowed, lit, step)
    height = np.asarray(base.height, np.float64) + hd
    height = height - float(height[valid].mean())
    height.setflags(write=False)
    out = _surface.RecoveredSurface(height=height, albedo=base.albedo, valid=base.valid, footprint=s,
                                    method=f"{base.method}+shadowfit", n_components=base.n_components)
    return ShadowFit(out, plain, n_it, active, (shadowed, lit), {"before": before, "after": after})


def _fit_delta(h0: NDArray[np.float64], valid: NDArray[np.bool_], s: float, S: NDArray[np.float64],
               shadowed: NDArray[np.bool_], lit: NDArray[np.bool_], it_max: int, weight: float, margin: float,
               invalid_weight: float, step: float) -> tuple[NDArray[np.float64], NDArray[np.int8], int]:
    """The active-set fit of ``δ`` on the (detrended) heights ``h0``: ``(δ (H, W), active (K, H, W), iterations)``."""
    H, W = valid.shape
    K = S.shape[0]
    frames = [_light_frame(L) for L in S]
    active = np.zeros((K, H, W), np.int8)
    delta = np.zeros(H * W)
    lap = None
    n_it = 0
    h0f = h0.ravel()
    for n_it in range(1, it_max + 1):
        h = h0 + delta.reshape(H, W)
        rows: list[tuple[NDArray, NDArray, NDArray, NDArray]] = []
        new = 0
        for k, fr in enumerate(frames):
            reach = 2.0 * float(np.ptp(h)) / (s * fr[2]) + 2.0
            phi, _ = horizon(h, s, S[k], reach=reach, step=step)
            up = shadowed[k] & np.isfinite(phi) & ((active[k] > 0) | (phi <= margin * s))
            dn = lit[k] & ~up & ((active[k] < 0) | (phi > 0))
            new += int((up & (active[k] <= 0)).sum() + (dn & (active[k] >= 0)).sum())
            active[k][up] = 1
            active[k][dn] = -1
            for sel, sign in ((up, 1.0), (dn, -1.0)):
                if not sel.any():
                    continue
                xi, ci, cw, t, ph = _caster_rows(h, s, fr, reach, step, sel)
                keep = np.isfinite(ph)
                xi, ci, cw, t = xi[keep], ci[keep], cw[keep], t[keep]
                # δ(c) − δ(x) = t s tan ε (+ m s for a shadow) − (h0(c) − h0(x))
                target = t * s * fr[2] + max(sign, 0.0) * margin * s - ((h0f[ci] * cw).sum(axis=1) - h0f[xi])
                rows.append((xi, ci, cw, target))
        if new == 0 or not rows:
            break
        if lap is None:
            lap = _membrane(valid, invalid_weight) + 1e-9 * sp.eye(H * W, format="csr")
        sizes = [r[0].size for r in rows]
        offs = np.cumsum([0] + sizes)[:-1]
        ri = np.concatenate([np.concatenate([o + np.repeat(np.arange(n), 4), o + np.arange(n)])
                             for o, n in zip(offs, sizes)])
        cj = np.concatenate([np.concatenate([r[1].ravel(), r[0]]) for r in rows])
        vv = np.concatenate([np.concatenate([r[2].ravel(), -np.ones(r[0].size)]) for r in rows])
        C = sp.csr_matrix((vv, (ri, cj)), shape=(int(sum(sizes)), H * W))
        tg = np.concatenate([r[3] for r in rows])
        delta = spla.spsolve((lap + weight * (C.T @ C)).tocsc(), weight * (C.T @ tg))
    return delta.reshape(H, W), active, n_it


def shadow_consistent_surface(images: ArrayLike | None, lights: ArrayLike, result: Any, footprint: float,
                              **options: Any) -> Any:
    """The shadow-consistent :class:`pbrtex.surface.RecoveredSurface`: :func:`shadow_fit`'s ``surface``.

    Parameters as :func:`shadow_fit` (``images`` None: the CPS codes' shadows only).
    """
    return shadow_fit(images, lights, result, footprint, **options).surface


def fit_height_scale(height: ArrayLike, footprint: float, lights: ArrayLike, shadowed: ArrayLike, lit: ArrayLike,
                     scales: ArrayLike = tuple(np.round(np.arange(1.0, 2.51, 0.1), 2)), *, step: float = 0.5
                     ) -> tuple[float, NDArray[np.float64]]:
    """The global height scale whose cast shadows (pixel centres) best match the observations.

    Considered as an alternative to :func:`shadow_fit` and kept for that comparison
    (``experiments/shadow_surface.py``; module docstring).

    Returns
    -------
    scale : float
        The scale of ``scales`` with the fewest mismatches over the observed pairs (first on ties).
    mismatch : ndarray, shape (len(scales),)
        Fraction of the observed pairs mismatched at each scale.
    """
    h = _check_height(height)
    s = _surface.check_footprint(footprint)
    S = unit_lights(lights, "lights", min_count=1)
    sh, li = np.asarray(shadowed, bool), np.asarray(lit, bool)
    sc = np.asarray(scales, np.float64).ravel()
    if sc.size == 0 or np.any(~np.isfinite(sc)) or np.any(sc <= 0):
        raise ValueError(f"scales: expected positive numbers, got {scales!r}")
    mis = np.array([1.0 - _agreement(x * h, s, S, sh, li, step) for x in sc])
    return float(sc[int(np.argmin(mis))]), mis
