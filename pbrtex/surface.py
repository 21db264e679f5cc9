"""Height (and filled albedo) of the surface recovered by CPS.

:func:`integrate` turns the CPS gradient ``p, q`` into a height map in world
units, :func:`fill_albedo` fills the albedo where CPS failed, and
:func:`from_cps` bundles both into a :class:`RecoveredSurface` for rendering
the recovered surface (cast shadows, parallax) instead of relighting it.

What is integrated, and where the heights sit
---------------------------------------------
A CPS pixel's gradient is the footprint mean of ``p = ∂h/∂x`` (and of ``q``)
over its ``s × s`` footprint (docs/DESIGN.md §2).  Differentiation commutes with the box
filter, so ``p̄`` *is* the exact derivative of the box-filtered height ``H̄``
at the pixel centre.  The integrators therefore return ``H̄`` at the pixel
centres — the footprint-mean height of each pixel, the quantity in a dataset's
``truth/height.exr`` — up to one constant: heights are defined up to a
constant, and the output has mean 0 over the valid pixels.  World frame
(:mod:`pbrtex.conventions`): x = +col, y = −row, so along a row
``H̄[r, c+1] − H̄[r, c] = ∫ p̄ dx`` and down a column
``H̄[r+1, c] − H̄[r, c] = −∫ q̄ dy`` over one footprint ``s``.

Per Fourier mode of phase step ``θ = k·s`` (radians per pixel) the methods
recover the footprint-mean height with these amplitude factors (exact for a
periodic sine; ``θ = π/2`` is a 4-pixel wavelength):

``"frankot_chellappa"``
    1 (the spectral derivative; exact below Nyquist).
``"poisson", stencil="cubic"`` (default)
    ``g₄(θ) = (13 cos(θ/2) − cos(3θ/2))/12 · (θ/2)/sin(θ/2)`` along an axis
    (0.9943 at 8 px, 0.916 at 4 px, 0.756 at 3 px).
``"poisson", stencil="trapezoid"``
    ``g₂(θ) = (θ/2) cot(θ/2)`` (0.948 at 8 px, 0.785 at 4 px, 0.605 at 3 px).

A mode oblique to the axes gets the mean of the two axis factors weighted by
``sin²(θ_x/2)`` and ``sin²(θ_y/2)`` (the least-squares compromise of the two
difference equations, see :func:`integrate`).  Relation to
:func:`pbrtex.conventions.gradient_from_height`: that is the central
difference of *point* heights (symbol ``sin θ / θ`` times the true slope), a
different discretisation from the footprint means CPS measures;
Frankot–Chellappa of its output returns the heights attenuated by
``sin θ / θ`` (zero at Nyquist, where central differences see nothing).

Methods (``method=``, registry :data:`METHODS`)
----------------------------------------------
``"poisson"`` (default)
    Masked least squares over the *valid* neighbour pairs only.  Each pair of
    4-neighbouring valid pixels gives one difference equation between their
    heights (the pair ``(r, c), (r, c+1)`` along x, ``(r, c), (r+1, c)`` along
    −y; with ``periodic=True`` also across the wrap-around edges):

    * ``stencil="trapezoid"``: the difference is ``s`` times the mean of the
      two pixels' gradients — the trapezoid rule; exact for quadratic ``H̄``;
    * ``stencil="cubic"``: ``s (−g₋₁ + 13 g₀ + 13 g₁ − g₂)/24``, the integral
      over the pair of the cubic through the gradients of the pair and of the
      next pixel on either side; exact for cubic ``H̄``.  Where one of those
      outer pixels is invalid or off the image, the pair falls back to the
      trapezoid.  Measured on catalogue textures it is closer to the
      footprint-mean truth than the trapezoid on every texture tried
      (``experiments/surface_integration.py``).

    The normal equations (the graph Laplacian of the valid pixels) are solved
    by preconditioned conjugate gradients; the preconditioner is the exact
    inverse of the full-grid Laplacian (a DCT, or an FFT with
    ``periodic=True``), so an image without invalid pixels converges in one
    step.  The valid pixels fall into connected components (4-neighbours;
    :func:`components`); each component's heights depend only on its own
    gradients and are exact for the stencil up to ``rtol``.  What the data
    cannot say — each component's constant, and the heights of invalid
    pixels — is decided in a second least-squares solve over the pairs that
    touch an invalid pixel, with the gradient filled into the invalid pixels
    (:func:`fill_invalid`, ``fill=``) as the target difference: the invalid
    pixels are integrated from the filled gradient with the valid heights
    around them as boundary values, and every component gets the offset that
    fits those bridges best.  (Anchoring every component's mean to 0 instead
    would break a sloped surface cut by a shadow line into level pieces; with
    bridging the slope carries across.)  A step hidden in the invalid pixels
    is not in the data and is lost either way.
``"frankot_chellappa"``
    Frankot & Chellappa's projection of the gradient onto the integrable
    (periodic) surfaces in Fourier space: R. T. Frankot and R. Chellappa, "A
    method for enforcing integrability in shape from shading algorithms",
    IEEE TPAMI 10(4):439–451, 1988, doi:10.1109/34.3909.  ``Ĥ = (−i ω_x P̂ −
    i ω_y Q̂)/(ω_x² + ω_y²)`` with the DFT of the gradient after filling the
    invalid pixels (``fill=``; holes get the filled gradient, like a
    guessed measurement).  The Nyquist frequency has no odd derivative on the
    samples, so its gradient content is dropped, and so is the mean gradient
    (the DC term): a tilted plane is not periodic, and FC returns it flat.
    (Adding the mean gradient back as a plane was tried and rejected: over
    CPS shadow holes the filled gradient is biased, and the plane it implied
    gave RMS height errors of 3.7–5.3 times the RMS relief on 408² maps of
    T15 and T20.)  The boundary is periodic: a surface that is not periodic
    in the image gets errors largest at the image border.

Which method (measured, ``experiments/surface_integration.py``)
--------------------------------------------------------------
Exact footprint-mean gradients of 408² catalogue maps (footprint 0.01) with
CPS-like shadow holes (T15, T19, T20: 6–9 % of the pixels), RMS height error
over the valid pixels relative to the RMS relief:

* rendered views are crops of a larger tile, not periodic: the default
  ``"poisson"`` gives 0.6 % (T3) to 13 % (T8) without holes and 23–28 % on
  the rough textures with holes, of which all but 7–12 % is a slow drift (a
  plane of slope ~2e-3 across the image: the integrated stencil error at the
  cliffs whose compensating pairs the holes removed); the trapezoid stencil
  is worse everywhere (2.7 %, 18 %, 27–43 %); Frankot–Chellappa is worse
  still (12 % on T3 from the non-periodic border, 51–56 % with holes, whose
  guessed gradient it integrates as data);
* on one full period (``periodic=True``) the Poisson drift goes (7–12 %
  with holes); Frankot–Chellappa is as good without holes (0.9 % on T3) and
  fastest, but still 47–49 % with them.

Time at 408² (CPU seconds, single-threaded, on a shared 2-core x86-64
machine): Poisson 0.04–0.07 without holes, 0.4–0.8 with them (about 75 CG
iterations); Frankot–Chellappa 0.006–0.08; :func:`fill_albedo` 0.02–0.03.

References
----------
R. T. Frankot, R. Chellappa (1988), IEEE TPAMI 10(4):439–451,
doi:10.1109/34.3909.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import scipy.fft as sfft
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray
from scipy.sparse.csgraph import connected_components

from .registry import register_surface

__all__ = [
    "RecoveredSurface",
    "integrate",
    "components",
    "fill_invalid",
    "fill_albedo",
    "from_cps",
    "reflectance",
    "footprint_means",
    "check_method",
    "check_footprint",
    "METHODS",
    "FILL_METHODS",
    "STENCILS",
    "DEFAULT_RTOL",
]

#: Difference stencils of the Poisson solve (module docstring).
STENCILS: tuple[str, ...] = ("cubic", "trapezoid")

#: Relative residual ``‖L h − b‖ / ‖b‖`` at which the conjugate-gradient solve
#: of the valid pixels' normal equations stops.  Measured on 408 × 408
#: catalogue textures T15 and T19 with shadow masks (8 % and 6 % invalid):
#: height error ≤ 5e-7 of the height range against ``rtol=1e-13``, in about
#: 75 iterations (1e-6: 6e-5, ~55 iterations; 1e-10: 5e-9, ~95).
DEFAULT_RTOL = 1e-8


# --------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class RecoveredSurface:
    """A surface recovered by CPS, ready to be rendered.

    Attributes
    ----------
    height : ndarray of float64, shape (H, W)
        Footprint-mean height at the pixel centres, world units, mean 0 over
        the valid pixels; invalid pixels filled (:func:`integrate`).
    albedo : ndarray of float64, shape (H, W, 3)
        CPS albedo in image units (``ρ E/π``), invalid pixels filled
        (:func:`fill_albedo`).
    valid : ndarray of bool, shape (H, W)
        The CPS valid mask: where ``height`` and ``albedo`` are measured
        rather than filled.
    footprint : float
        Pixel footprint ``s`` in world units (the grid spacing of ``height``).
    method : str
        Integration method used.
    n_components : int
        Connected components of the valid pixels (:func:`components`).
    """

    height: NDArray[np.float64]
    albedo: NDArray[np.float64]
    valid: NDArray[np.bool_]
    footprint: float
    method: str
    n_components: int

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        return self.valid.shape  # type: ignore[return-value]


# --------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------

def check_footprint(footprint: Any) -> float:
    """A footprint (world units per pixel) as a positive finite float (ValueError naming it otherwise)."""
    try:
        s = float(footprint)
    except (TypeError, ValueError):
        raise ValueError(f"footprint: expected a positive number of world units, got {footprint!r}") from None
    if not (np.isfinite(s) and s > 0):
        raise ValueError(f"footprint: expected a positive number of world units, got {footprint!r}")
    return s


def _check_valid(valid: ArrayLike | None, shape: tuple[int, int], finite: NDArray[np.bool_],
                 what: str) -> NDArray[np.bool_]:
    """The valid mask (default: ``finite``); ValueError if a valid pixel is not finite or none is valid."""
    if valid is None:
        v = finite.copy()
    else:
        v = np.asarray(valid)
        if v.shape != shape:
            raise ValueError(f"valid: expected shape {shape}, got {v.shape}")
        if v.dtype != np.bool_:
            raise ValueError(f"valid: expected a boolean mask, got dtype {v.dtype}")
        v = v.copy()
        bad = v & ~finite
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise ValueError(f"{what}: not finite at valid pixel ({r}, {c}) ({int(bad.sum())} such pixels)")
    if not v.any():
        raise ValueError("valid: no valid pixel")
    return v


def _check_image(image: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        x = np.asarray(image, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a numeric array") from None
    if x.ndim not in (2, 3) or x.shape[0] < 2 or x.shape[1] < 2:
        raise ValueError(f"{name}: expected shape (H, W) or (H, W, C) with H, W >= 2, got {x.shape}")
    return x


# --------------------------------------------------------------------------
# Grid graph: neighbour pairs, difference targets, components
# --------------------------------------------------------------------------

def _pairs(shape: tuple[int, int], periodic: bool) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Flat indices ``(a, b)`` of the 4-neighbour pairs: along x first (``b`` right of ``a``,
    in row-major order of ``a``), then along −y (``b`` below ``a``)."""
    H, W = shape
    idx = np.arange(H * W).reshape(H, W)
    if periodic:
        return (np.concatenate([idx.ravel(), idx.ravel()]),
                np.concatenate([np.roll(idx, -1, axis=1).ravel(), np.roll(idx, -1, axis=0).ravel()]))
    return (np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()]),
            np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()]))


def _shifted(a: NDArray, k: int, periodic: bool, outside: Any) -> NDArray:
    """``a[:, c + k]`` for the pair columns ``c`` (every column if ``periodic``, wrapping; else
    ``0 .. W − 2``, with ``outside`` where ``c + k`` is off the image)."""
    if periodic:
        return np.roll(a, -k, axis=1)
    W = a.shape[1]
    out = np.full((a.shape[0], W - 1), outside, dtype=a.dtype)
    lo, hi = max(0, -k), min(W - 1, W - k)
    if hi > lo:
        out[:, lo:hi] = a[:, lo + k:hi + k]
    return out


def _axis_targets(g: NDArray[np.float64], ok: NDArray[np.bool_], s: float, stencil: str,
                  periodic: bool) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Height differences ``h[:, c+1] − h[:, c]`` from the slope ``g`` along axis 1 (per world unit).

    Returns the targets and whether both ends of the pair are ``ok``, each
    (H, W) with ``periodic`` (the last column pairs with the first), else
    (H, W − 1).  The cubic stencil is used where the outer pixels ``c − 1``
    and ``c + 2`` exist and are ``ok``, the trapezoid elsewhere.
    """
    g0, g1 = _shifted(g, 0, periodic, 0.0), _shifted(g, 1, periodic, 0.0)
    pair_ok = _shifted(ok, 0, periodic, False) & _shifted(ok, 1, periodic, False)
    t = s * (g0 + g1) / 2
    if stencil == "cubic":
        outer = _shifted(ok, -1, periodic, False) & _shifted(ok, 2, periodic, False)
        cubic = s * (13 * (g0 + g1) - _shifted(g, -1, periodic, 0.0) - _shifted(g, 2, periodic, 0.0)) / 24
        t = np.where(outer, cubic, t)
    return t, pair_ok


def _targets(p: NDArray[np.float64], q: NDArray[np.float64], ok: NDArray[np.bool_], s: float,
             stencil: str, periodic: bool) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Targets ``h[b] − h[a]`` and pair validity for the pairs of :func:`_pairs` (same order).

    Along x the slope of the heights is ``p``; down the rows it is ``−q``
    (y = −row).  ``p, q`` must be finite (zero where not ``ok``).
    """
    tx, okx = _axis_targets(p, ok, s, stencil, periodic)
    ty, oky = _axis_targets(-q.T, ok.T, s, stencil, periodic)
    return (np.concatenate([tx.ravel(), ty.T.ravel()]),
            np.concatenate([okx.ravel(), oky.T.ravel()]))


def _labels(valid: NDArray[np.bool_], a: NDArray[np.intp], b: NDArray[np.intp]) -> tuple[int, NDArray[np.intp]]:
    """Connected components of the valid pixels under the pairs ``(a, b)``: (count, (H·W,) labels, −1 invalid)."""
    v = valid.ravel()
    n = v.size
    keep = v[a] & v[b]
    g = sp.coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    # renumber the valid pixels' components 0..n_comp-1 in order of first appearance
    out = np.full(n, -1, dtype=np.intp)
    uniq, first, inv = np.unique(lab[v], return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    out[v] = order[inv]
    return len(uniq), out


def components(valid: ArrayLike, *, periodic: bool = False) -> tuple[int, NDArray[np.intp]]:
    """Connected components of the valid pixels (4-neighbours), as the Poisson solve sees them.

    Parameters
    ----------
    valid : array_like of bool, shape (H, W)
    periodic : bool
        Pixels across opposite image edges are neighbours too.

    Returns
    -------
    n : int
        Number of components.
    labels : ndarray of intp, shape (H, W)
        Component of each valid pixel, numbered ``0 .. n − 1`` in row-major
        order of their first pixel; −1 at invalid pixels.

    Examples
    --------
    >>> import numpy as np
    >>> v = np.ones((3, 5), bool); v[:, 2] = False
    >>> n, lab = components(v)
    >>> n, lab[0].tolist()
    (2, [0, 0, -1, 1, 1])
    >>> components(v, periodic=True)[0]
    1
    """
    v = np.asarray(valid)
    if v.ndim != 2 or v.dtype != np.bool_:
        raise ValueError(f"valid: expected a 2-D boolean mask, got {v.dtype} array of shape {v.shape}")
    if not v.any():
        return 0, np.full(v.shape, -1, dtype=np.intp)
    n, lab = _labels(v, *_pairs(v.shape, periodic))
    return n, lab.reshape(v.shape)


def _laplacian(n: int, a: NDArray[np.intp], b: NDArray[np.intp]) -> sp.csr_matrix:
    """Graph Laplacian ``DᵀD`` of the difference operator ``(D h)_k = h[b_k] − h[a_k]`` on ``n`` nodes."""
    adj = sp.coo_matrix((np.ones(2 * a.size), (np.concatenate([a, b]), np.concatenate([b, a]))), shape=(n, n))
    deg = np.bincount(a, minlength=n) + np.bincount(b, minlength=n)
    return (sp.diags(deg.astype(np.float64)) - adj).tocsr()


def _divergence(n: int, a: NDArray[np.intp], b: NDArray[np.intp], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """``Dᵀ t`` for the difference operator of :func:`_laplacian`."""
    return np.bincount(b, weights=t, minlength=n) - np.bincount(a, weights=t, minlength=n)


# --------------------------------------------------------------------------
# Sparse solves
# --------------------------------------------------------------------------

def _grid_inverse(shape: tuple[int, int], periodic: bool) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """Pseudo-inverse of the full-grid 5-point Laplacian (Neumann: DCT-II; periodic: FFT)."""
    H, W = shape
    if periodic:
        lam = ((2 - 2 * np.cos(2 * np.pi * np.arange(H) / H))[:, None]
               + (2 - 2 * np.cos(2 * np.pi * np.arange(W // 2 + 1) / W))[None, :])
    else:
        lam = ((2 - 2 * np.cos(np.pi * np.arange(H) / H))[:, None]
               + (2 - 2 * np.cos(np.pi * np.arange(W) / W))[None, :])
    with np.errstate(divide="ignore"):
        inv = np.where(lam > 1e-12, 1.0 / lam, 0.0)

    if periodic:
        def apply(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return sfft.irfft2(sfft.rfft2(x) * inv, s=shape)
    else:
        def apply(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return sfft.idctn(sfft.dctn(x, type=2, norm="ortho") * inv, type=2, norm="ortho")
    return apply


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """``a · b`` without BLAS (a multi-threaded BLAS dot of ~10⁵ elements is slower than this
    on a busy machine, and gains nothing on an idle one)."""
    return float(np.add.reduce(a * b))


def _pcg(A: sp.csr_matrix, b: NDArray[np.float64], prec: Callable[[NDArray[np.float64]], NDArray[np.float64]],
         rtol: float, maxiter: int) -> NDArray[np.float64]:
    """Preconditioned conjugate gradients for a consistent SPSD system; RuntimeError if not converged."""
    x = np.zeros_like(b)
    nb = np.sqrt(_dot(b, b))
    if nb == 0.0:
        return x
    r = b.copy()
    z = prec(r)
    d = z.copy()
    rz = _dot(r, z)
    for _ in range(maxiter):
        Ad = A @ d
        dAd = _dot(d, Ad)
        if dAd <= 0.0:          # d in the null space (per-component constants): nothing left to solve
            return x
        alpha = rz / dAd
        x += alpha * d
        r -= alpha * Ad
        if np.sqrt(_dot(r, r)) <= rtol * nb:
            return x
        z = prec(r)
        rz_new = _dot(r, z)
        d *= rz_new / rz
        d += z
        rz = rz_new
    raise RuntimeError(f"poisson: conjugate gradients did not reach rtol={rtol:g} in {maxiter} iterations")


def _solve_components(shape: tuple[int, int], v: NDArray[np.bool_], a: NDArray[np.intp], b: NDArray[np.intp],
                      t: NDArray[np.float64], periodic: bool, rtol: float) -> NDArray[np.float64]:
    """Least-squares heights (H·W,) of the valid pixels from the valid pairs ``(a, b)`` with targets ``t``
    (each component up to a constant; 0 at invalid pixels)."""
    n_all = v.size
    vid = np.full(n_all, -1, dtype=np.intp)
    pix = np.flatnonzero(v)
    vid[pix] = np.arange(pix.size)
    ia, ib = vid[a], vid[b]
    L = _laplacian(pix.size, ia, ib)
    rhs = _divergence(pix.size, ia, ib, t)
    grid_inv = _grid_inverse(shape, periodic)

    def prec(r: NDArray[np.float64]) -> NDArray[np.float64]:
        full = np.zeros(n_all)
        full[pix] = r
        return grid_inv(full.reshape(shape)).ravel()[pix]

    x = _pcg(L, rhs, prec, rtol, maxiter=max(1000, 4 * int(np.sqrt(n_all))))
    h = np.zeros(n_all)
    h[pix] = x
    return h


def _bridge(known: NDArray[np.float64], v: NDArray[np.bool_], a: NDArray[np.intp], b: NDArray[np.intp],
            t: NDArray[np.float64], labels: NDArray[np.intp] | None) -> NDArray[np.float64]:
    """Fill the invalid pixels by least squares over the pairs ``(a, b)`` that touch one.

    Minimises ``Σ (X[b] − X[a] − t)²`` over those pairs, where ``X`` is the
    unknown value at an invalid pixel and ``known + c_k`` at a valid pixel of
    component ``labels = k``.  With ``labels`` None the valid values are fixed
    (``c = 0``); otherwise every component but the largest gets a free offset
    ``c_k``.  ``known``: (H·W,) or (H·W, C) (then ``t`` is (P, C) and every
    channel is solved with one factorisation).  Returns ``X`` for all pixels.
    """
    n_all = v.size
    touch = ~(v[a] & v[b])
    a, b, t = a[touch], b[touch], t[touch]
    inv_pix = np.flatnonzero(~v)
    col = np.full(n_all, -1, dtype=np.intp)
    col[inv_pix] = np.arange(inv_pix.size)
    ncol = inv_pix.size
    offsets = np.zeros(0, dtype=np.intp)
    if labels is not None:
        n_comp = int(labels.max()) + 1
        ref = int(np.argmax(np.bincount(labels[v], minlength=n_comp)))
        offsets = np.delete(np.arange(n_comp, dtype=np.intp), ref)
        comp_col = np.full(n_comp, -1, dtype=np.intp)
        comp_col[offsets] = ncol + np.arange(offsets.size)
        col[v] = comp_col[labels[v]]
        ncol += offsets.size
    if inv_pix.size == 0 and offsets.size == 0:
        return known.copy()
    # D z = t − (known[b]·valid[b] − known[a]·valid[a]) with z = (invalid values, component offsets)
    kv = np.where(v[:, None] if known.ndim == 2 else v, known, 0.0)
    rhs = t - (kv[b] - kv[a])
    rows = np.arange(a.size)
    ca, cb = col[a], col[b]
    ua, ub = ca >= 0, cb >= 0
    D = sp.coo_matrix((np.concatenate([-np.ones(int(ua.sum())), np.ones(int(ub.sum()))]),
                       (np.concatenate([rows[ua], rows[ub]]), np.concatenate([ca[ua], cb[ub]]))),
                      shape=(a.size, ncol)).tocsr()
    N = (D.T @ D).tocsc()
    z = spla.splu(N, permc_spec="MMD_AT_PLUS_A").solve(np.asarray(D.T @ rhs))
    out = np.array(known, dtype=np.float64, copy=True)
    out[inv_pix] = z[:inv_pix.size]
    if labels is not None and offsets.size:
        c = np.zeros((int(labels.max()) + 1,) + known.shape[1:])
        c[offsets] = z[inv_pix.size:]
        out[v] = out[v] + c[labels[v]]
    return out


# --------------------------------------------------------------------------
# Filling invalid pixels
# --------------------------------------------------------------------------

def _fill_biharmonic(x: NDArray[np.float64], v: NDArray[np.bool_]) -> NDArray[np.float64]:
    from skimage.restoration import inpaint_biharmonic

    xz = np.where(v if x.ndim == 2 else v[..., None], x, 0.0)
    return inpaint_biharmonic(xz, ~v, split_into_regions=False,
                              channel_axis=None if x.ndim == 2 else -1).astype(np.float64)


def _fill_harmonic(x: NDArray[np.float64], v: NDArray[np.bool_]) -> NDArray[np.float64]:
    a, b = _pairs(v.shape, periodic=False)
    flat = x.reshape(v.size, -1) if x.ndim == 3 else x.ravel()
    t = np.zeros((a.size,) + flat.shape[1:])
    return _bridge(flat, v.ravel(), a, b, t, labels=None).reshape(x.shape)


#: Fills of invalid pixels (:func:`fill_invalid`): name -> function
#: ``(image (H, W[, C]), valid (H, W)) -> filled image``.
#:
#: ``"biharmonic"``: scikit-image's ``inpaint_biharmonic`` (each hole solved in
#: its bounding box): continues values and slopes smoothly; exact for linear
#: functions in holes at least 2 pixels from the image edge; may overshoot.
#: ``"harmonic"``: the discrete Laplace equation in the holes with the valid
#: pixels as boundary values (least squares over the 4-neighbour pairs that
#: touch a hole): exact for linear functions in holes off the image edge;
#: never leaves the range of the values around the hole (maximum principle).
FILL_METHODS: dict[str, Callable[[NDArray[np.float64], NDArray[np.bool_]], NDArray[np.float64]]] = {
    "biharmonic": _fill_biharmonic,
    "harmonic": _fill_harmonic,
}


def fill_invalid(image: ArrayLike, valid: ArrayLike | None = None, method: str = "biharmonic"
                 ) -> NDArray[np.float64]:
    """Fill the invalid pixels of an image from the valid ones.

    Parameters
    ----------
    image : array_like, shape (H, W) or (H, W, C)
        Any units; values at invalid pixels are ignored (may be NaN).
    valid : array_like of bool, shape (H, W), optional
        Pixels to keep (default: pixels finite in every channel).  Valid
        pixels must be finite.
    method : {"biharmonic", "harmonic"}
        See :data:`FILL_METHODS`.

    Returns
    -------
    ndarray of float64, like ``image``
        Valid pixels unchanged, invalid ones filled.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.add.outer(np.arange(8.0), 2 * np.arange(9.0))   # linear: r + 2c
    >>> v = np.ones(x.shape, bool); v[2:6, 3:6] = False
    >>> bool(np.allclose(fill_invalid(np.where(v, x, np.nan), v), x))
    True
    """
    x = _check_image(image, "image")
    if not isinstance(method, str) or method not in FILL_METHODS:
        raise ValueError(f"method: expected one of {sorted(FILL_METHODS)}, got {method!r}")
    finite = np.isfinite(x) if x.ndim == 2 else np.all(np.isfinite(x), axis=-1)
    v = _check_valid(valid, x.shape[:2], finite, "image")
    if v.all():
        return x.copy()
    out = FILL_METHODS[method](x, v)
    vv = v if x.ndim == 2 else np.broadcast_to(v[..., None], x.shape)
    out[vv] = x[vv]
    return out


def fill_albedo(albedo: ArrayLike, valid: ArrayLike | None = None, method: str = "biharmonic"
                ) -> NDArray[np.float64]:
    """The CPS albedo with its invalid pixels filled (:func:`fill_invalid`).

    Parameters
    ----------
    albedo : array_like, shape (H, W, 3)
        Albedo in image units (``ρ E/π``, :class:`pbrtex.cps.CPSResult`); NaN
        allowed at invalid pixels.
    valid : array_like of bool, shape (H, W), optional
        Default: pixels finite in all three channels.
    method : {"biharmonic", "harmonic"}

    Returns
    -------
    ndarray of float64, shape (H, W, 3)
        Valid pixels unchanged.  The biharmonic fill can over- or undershoot
        the surrounding values a little (it continues slopes); it is not
        clipped, as albedo in image units has no fixed upper bound.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.full((8, 8, 3), [0.2, 0.4, 0.6]); v = np.ones((8, 8), bool); v[3:5, 3:6] = False
    >>> a[~v] = np.nan
    >>> fill_albedo(a, v)[4, 4].round(6).tolist()
    [0.2, 0.4, 0.6]
    """
    x = np.asarray(albedo)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"albedo: expected shape (H, W, 3), got {x.shape}")
    return fill_invalid(x, valid, method)


# --------------------------------------------------------------------------
# Integrators
# --------------------------------------------------------------------------

def _fill_gradient(p: NDArray[np.float64], q: NDArray[np.float64], v: NDArray[np.bool_], fill: str
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``p, q`` with the invalid pixels filled (both in one call of the fill)."""
    pq = fill_invalid(np.stack([p, q], axis=-1), v, fill)
    return pq[..., 0], pq[..., 1]


def _poisson(p: NDArray[np.float64], q: NDArray[np.float64], v: NDArray[np.bool_], s: float, *,
             stencil: str = "cubic", periodic: bool = False, fill: str = "biharmonic",
             rtol: float = DEFAULT_RTOL) -> NDArray[np.float64]:
    if stencil not in STENCILS:
        raise ValueError(f"stencil: expected one of {list(STENCILS)}, got {stencil!r}")
    if not isinstance(periodic, (bool, np.bool_)):
        raise ValueError(f"periodic: expected True or False, got {periodic!r}")
    if not (isinstance(rtol, (int, float)) and 0 < rtol < 1):
        raise ValueError(f"rtol: expected a number in (0, 1), got {rtol!r}")
    if periodic and min(p.shape) < 3:
        raise ValueError(f"periodic: needs H, W >= 3, got shape {p.shape}")
    a, b = _pairs(p.shape, bool(periodic))
    pz, qz = np.where(v, p, 0.0), np.where(v, q, 0.0)
    t, both = _targets(pz, qz, v, s, stencil, bool(periodic))
    h = _solve_components(p.shape, v.ravel(), a[both], b[both], t[both], bool(periodic), float(rtol))
    if v.all():
        return h.reshape(p.shape)
    _, lab = _labels(v, a, b)
    pf, qf = _fill_gradient(p, q, v, fill)
    tf, _ = _targets(pf, qf, np.ones_like(v), s, stencil, bool(periodic))
    return _bridge(h, v.ravel(), a, b, tf, lab).reshape(p.shape)


def _frankot_chellappa(p: NDArray[np.float64], q: NDArray[np.float64], v: NDArray[np.bool_], s: float, *,
                       fill: str = "biharmonic") -> NDArray[np.float64]:
    H, W = p.shape
    if not v.all():
        p, q = _fill_gradient(p, q, v, fill)
    # ∂/∂x along +col: i ω_c;  ∂/∂y = −∂/∂(row·s): −i ω_r  (ω in radians per world unit)
    wc = 2 * np.pi * sfft.rfftfreq(W, d=s)[None, :]
    wr = 2 * np.pi * sfft.fftfreq(H, d=s)[:, None]
    if W % 2 == 0:
        wc = wc.copy()
        wc[0, -1] = 0.0            # Nyquist: no odd derivative on the samples
    if H % 2 == 0:
        wr = wr.copy()
        wr[H // 2, 0] = 0.0
    dx, dy = 1j * wc, -1j * wr
    den = np.abs(dx) ** 2 + np.abs(dy) ** 2
    num = np.conj(dx) * sfft.rfft2(p) + np.conj(dy) * sfft.rfft2(q)
    with np.errstate(divide="ignore", invalid="ignore"):
        spec = np.where(den > 0, num / den, 0.0)
    h = sfft.irfft2(spec, s=(H, W))
    return h


#: Integrators for :func:`integrate`: name -> function
#: ``(p, q, valid, footprint, **options) -> heights (H, W)`` (module docstring).
METHODS: dict[str, Callable[..., NDArray[np.float64]]] = {
    "poisson": _poisson,
    "frankot_chellappa": _frankot_chellappa,
}

_OPTIONS: dict[str, tuple[str, ...]] = {
    "poisson": ("stencil", "periodic", "fill", "rtol"),
    "frankot_chellappa": ("fill",),
}


def check_method(method: str, name: str = "method") -> str:
    """``method`` if it names an entry of :data:`METHODS`, else ValueError listing them."""
    if not isinstance(method, str) or method not in METHODS:
        raise ValueError(f"{name}: expected one of {sorted(METHODS)}, got {method!r}")
    return method


def integrate(p: ArrayLike, q: ArrayLike, footprint: float, valid: ArrayLike | None = None,
              method: str = "poisson", **options: Any) -> NDArray[np.float64]:
    """Height map from a (CPS) gradient map.

    Parameters
    ----------
    p, q : array_like, shape (H, W), H, W >= 2
        Footprint-mean gradient ``∂h/∂x``, ``∂h/∂y`` (dimensionless; x = +col,
        y = −row).  Values at invalid pixels are ignored (may be NaN).
    footprint : float
        Pixel footprint ``s`` in world units (> 0): the spacing of the height
        samples.
    valid : array_like of bool, shape (H, W), optional
        Pixels whose gradient is known (default: where ``p`` and ``q`` are
        both finite).  Valid pixels must have finite ``p``, ``q``.
    method : {"poisson", "frankot_chellappa"}
        See the module docstring and :data:`METHODS`.
    **options
        ``"poisson"``: ``stencil`` ("cubic" default, or "trapezoid"),
        ``periodic`` (False; True adds the wrap-around pairs, for a full
        period of a periodic texture), ``fill`` (gradient fill for the
        invalid pixels, :data:`FILL_METHODS`, "biharmonic"), ``rtol``
        (:data:`DEFAULT_RTOL`).  ``"frankot_chellappa"``: ``fill``.

    Returns
    -------
    ndarray of float64, shape (H, W)
        Footprint-mean height at each pixel centre in world units, mean 0
        over the valid pixels; invalid pixels filled (module docstring).

    Raises
    ------
    ValueError
        Bad shapes, non-finite gradient at a valid pixel, no valid pixel,
        footprint not > 0, unknown method or option.
    RuntimeError
        The Poisson solve did not converge (not seen in practice: an image
        without holes converges in one step).

    Examples
    --------
    A plane of slope 0.1 along x and −0.2 along y, footprint 0.01:

    >>> import numpy as np
    >>> p, q = np.full((4, 5), 0.1), np.full((4, 5), -0.2)
    >>> h = integrate(p, q, 0.01)
    >>> np.round(h[0, :3] - h[0, 0], 6).tolist(), np.round(h[:3, 0] - h[0, 0], 6).tolist()
    ([0.0, 0.001, 0.002], [0.0, 0.002, 0.004])

    Frankot–Chellappa sees only periodic surfaces; the mean gradient is lost:

    >>> bool(np.allclose(integrate(p, q, 0.01, method="frankot_chellappa"), 0.0, atol=1e-15))
    True
    """
    check_method(method)
    unknown = set(options) - set(_OPTIONS[method])
    if unknown:
        raise ValueError(f"options: unknown {sorted(unknown)} for method {method!r}; known: {list(_OPTIONS[method])}")
    if "fill" in options and options["fill"] not in FILL_METHODS:
        raise ValueError(f"fill: expected one of {sorted(FILL_METHODS)}, got {options['fill']!r}")
    s = check_footprint(footprint)
    pp, qq = _check_image(p, "p"), _check_image(q, "q")
    if pp.ndim != 2 or qq.shape != pp.shape:
        raise ValueError(f"p, q: expected two arrays of one shape (H, W), got {pp.shape} and {qq.shape}")
    v = _check_valid(valid, pp.shape, np.isfinite(pp) & np.isfinite(qq), "p, q")
    h = METHODS[method](pp, qq, v, s, **options)
    return h - float(h[v].mean())


def from_cps(result: Any, footprint: float, method: str = "poisson", *, fill: str = "biharmonic",
             **options: Any) -> RecoveredSurface:
    """The surface recovered by CPS: height and filled albedo.

    Parameters
    ----------
    result : pbrtex.cps.CPSResult
        Needs ``p``, ``q`` (H, W), ``albedo`` (H, W, 3), ``valid`` (H, W).
    footprint : float
        Pixel footprint in world units (e.g. ``Dataset.footprint(texture, distance)``).
    method : {"poisson", "frankot_chellappa"}
        Integration method (:func:`integrate`).
    fill : {"biharmonic", "harmonic"}
        Fill of the invalid pixels, for the gradient and the albedo.
    **options
        Further options of the integration method (:func:`integrate`).

    Returns
    -------
    RecoveredSurface

    Examples
    --------
    >>> import numpy as np
    >>> from pbrtex import cps, conventions
    >>> L = conventions.light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    >>> n = conventions.normal_from_gradient(np.full((6, 6), 0.2), np.zeros((6, 6)))
    >>> images = np.repeat(0.5 * np.einsum("hwj,kj->khw", n, L)[..., None], 3, axis=-1)   # (4, 6, 6, 3)
    >>> rs = from_cps(cps.solve(images, L), 0.01)
    >>> rs.shape, rs.n_components, round(float(rs.height[0, 1] - rs.height[0, 0]), 6)
    ((6, 6), 1, 0.002)
    """
    for attr in ("p", "q", "albedo", "valid"):
        if not hasattr(result, attr):
            raise ValueError(f"result: has no attribute {attr!r} (expected a CPSResult)")
    valid = np.array(result.valid, copy=True)
    height = integrate(result.p, result.q, footprint, valid, method, fill=fill, **options)
    albedo = fill_albedo(result.albedo, valid, fill)
    n, _ = components(valid, periodic=bool(options.get("periodic", False)))
    for arr in (height, albedo, valid):
        arr.setflags(write=False)
    return RecoveredSurface(height=height, albedo=albedo, valid=valid, footprint=check_footprint(footprint),
                            method=method, n_components=n)


def _integrated(method: str) -> Callable[[Any, float], RecoveredSurface]:
    def recover(result: Any, footprint: float) -> RecoveredSurface:
        return from_cps(result, footprint, method)
    recover.__name__ = recover.__qualname__ = f"from_cps_{method}"
    return recover


# The integrators as surface recoveries of the rendered prediction (pbrtex.registry.SURFACE_METHODS),
# exactly as a plug-in registers one.
for _name, _text in (("poisson", "from_cps with the Poisson integration (cubic stencil, biharmonic fill)"),
                     ("frankot_chellappa", "from_cps with the Frankot-Chellappa integration (biharmonic fill)")):
    register_surface(_name, _integrated(_name), description=_text, code=("pbrtex.surface",))


def reflectance(surface: RecoveredSurface, white_radiance: float) -> NDArray[np.float64]:
    """The recovered albedo as linear reflectance ``ρ``, for writing the surface as a texture.

    CPS measures the albedo in image units, ``ρ·E/π``; dividing by the radiance of a white facet
    facing the light, ``E/π`` (e.g. :attr:`pbrtex.evaluation.Context.white_radiance`), gives
    ``ρ`` (:func:`pbrtex.io.write_surface` writes it; the ``file`` albedo generator clips to
    ``[0, 1]``).

    Parameters
    ----------
    surface : RecoveredSurface
    white_radiance : float
        ``E/π`` (> 0), in the images' units.

    Returns
    -------
    ndarray of float64, shape (H, W, 3)
        ``surface.albedo / white_radiance`` (negative values, from noise in filled pixels, set to 0).
    """
    w = float(white_radiance)
    if not (np.isfinite(w) and w > 0):
        raise ValueError(f"white_radiance: expected a number > 0, got {white_radiance!r}")
    return np.maximum(np.asarray(surface.albedo, np.float64) / w, 0.0)


# --------------------------------------------------------------------------
# Footprint means of a sampled surface (ground truth without a renderer)
# --------------------------------------------------------------------------

def footprint_means(height: ArrayLike, oversampling: int, footprint: float, *, periodic: bool = True
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact footprint means of height and gradient of a bilinearly interpolated height map.

    The surface is the bilinear interpolant of ``height`` samples spaced
    ``footprint / oversampling`` world units; pixel ``(i, j)`` covers the
    samples ``[i m, (i+1) m] × [j m, (j+1) m]`` (``m = oversampling``; with
    ``periodic`` the last pixels wrap to sample 0).  The mean of a bilinear
    function over a cell is the mean of its corners, so the footprint-mean
    height is the trapezoid rule over the pixel's ``(m+1)²`` samples; the
    footprint-mean ``p`` is (mean height along the right edge − along the
    left edge) / footprint, each edge mean the trapezoid rule of the
    (linear between samples) edge profile; ``q`` likewise with the top minus
    the bottom edge (y = −row).  All exact.

    Parameters
    ----------
    height : array_like, shape (N, M)
        Height samples in world units.  With ``periodic`` ``N`` and ``M``
        must be multiples of ``m``; otherwise ``N − 1`` and ``M − 1``.
    oversampling : int
        Samples per pixel along each axis, ``m >= 1``.
    footprint : float
        Pixel footprint in world units (> 0).
    periodic : bool
        ``height`` is one period of a periodic surface (e.g.
        :func:`pbrtex.textures.make_surface`).

    Returns
    -------
    height, p, q : ndarray of float64, shape (N // m, M // m) (periodic) or ((N − 1) // m, (M − 1) // m)

    Examples
    --------
    >>> import numpy as np
    >>> h = np.add.outer(np.zeros(3), [0.0, 1.0, 4.0])   # one row of pixels, h = x² at x = 0, 1, 2 samples
    >>> [a.round(6).tolist() for a in footprint_means(h, 2, 2.0, periodic=False)]
    [[[1.5]], [[2.0]], [[0.0]]]
    """
    h = np.asarray(height, dtype=np.float64)
    m = int(oversampling)
    if m != oversampling or m < 1:
        raise ValueError(f"oversampling: expected an integer >= 1, got {oversampling!r}")
    s = check_footprint(footprint)
    if h.ndim != 2:
        raise ValueError(f"height: expected shape (N, M), got {h.shape}")
    if periodic:
        if h.shape[0] % m or h.shape[1] % m:
            raise ValueError(f"height: shape {h.shape} is not a multiple of oversampling {m}")
        h = np.pad(h, ((0, 1), (0, 1)), mode="wrap")
    elif (h.shape[0] - 1) % m or (h.shape[1] - 1) % m or min(h.shape) < 2:
        raise ValueError(f"height: shape {h.shape} is not 1 + a multiple of oversampling {m}")
    w = np.full(m + 1, 1.0 / m)
    w[0] = w[-1] = 0.5 / m                                # trapezoid weights over one pixel
    N, M = (h.shape[0] - 1) // m, (h.shape[1] - 1) // m
    r = np.arange(N)[:, None] * m + np.arange(m + 1)[None, :]
    c = np.arange(M)[:, None] * m + np.arange(m + 1)[None, :]
    blk = h[r[:, None, :, None], c[None, :, None, :]]     # (N, M, m+1, m+1)
    mean = np.einsum("ijab,a,b->ij", blk, w, w)
    right, left = blk[:, :, :, -1] @ w, blk[:, :, :, 0] @ w
    top, bottom = blk[:, :, 0, :] @ w, blk[:, :, -1, :] @ w
    return mean, (right - left) / s, (top - bottom) / s
