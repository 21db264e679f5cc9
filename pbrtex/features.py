"""Masked grey-level co-occurrence matrices and their features (thesis ch. 5, app. A).

Conventions (docs/DESIGN.md §1, §7)
---------------------------
* An *offset* is an integer pair ``(Δrow, Δcol)`` in image (row, col)
  coordinates.  Directions are given as **world-frame angles**: counter-clockwise
  from +x (= +col) with y up (= −row), so 0° is the pixel to the right
  ``(0, +d)``, 90° the pixel *above* ``(−d, 0)``, 45° the upper-right pixel
  ``(−d, +d)`` and 135° the upper-left one ``(−d, −d)``.
* Distances are **chessboard** distances (Haralick et al. 1973): the 45°
  neighbour at distance ``d`` is ``(−d, +d)``, not the Euclidean-rounded
  pixel.  Only multiples of 45° are defined.
* ``P(i, j)`` (shape ``(levels, levels)``) is the probability that level ``j``
  is found at the offset *from* a pixel of level ``i``: the origin pixel gives
  the row index, its neighbour the column index.  Matrices are
  **non-symmetric** and normalised per offset to sum to 1.
* A pixel pair counts only when both pixels lie inside the image and both are
  valid (pixels flagged by photometric stereo are excluded).
* Features are thesis Table 5.1: contrast ``Σ (i−j)² P``, homogeneity
  ``Σ P / (1 + |i−j|)`` and energy ``Σ P²`` (scikit-image's ``homogeneity``
  uses ``(i−j)²`` and its ``energy`` is ``sqrt(Σ P²)``: different numbers).

Orderings
---------
* :func:`offsets` is **angle-major**: for angles ``a_0 … a_{A−1}`` and
  distances ``d_0 … d_{D−1}`` row ``k = ia · D + id`` holds angle ``a_ia`` at
  distance ``d_id`` (distances vary fastest).
* :func:`cooccurrence_features` returns **blocks** ``[contrast(N),
  homogeneity(N), energy(N)]``, each block in offset order; :func:`feature_names`
  gives the matching names, e.g. ``"contrast_d1_a0"``.  The thesis set
  (:data:`THESIS_ANGLES_DEG` × :data:`THESIS_DISTANCES`) gives 240 features.

Levels images
-------------
Co-occurrence functions take a *levels image*: a 2-D integer array with
values in ``[0, levels)`` on its valid pixels, plus a boolean mask ``valid``
of the same shape (``None`` = every pixel valid).  Values of invalid pixels
are never read (:func:`to_levels` sets them to 0), so the caller must pass the
mask.  :func:`to_levels` is the explicit, documented conversion of a linear
radiance image to such a levels image.

References
----------
* R. M. Haralick, K. Shanmugam and I. Dinstein, "Textural features for image
  classification", *IEEE Trans. Systems, Man, and Cybernetics* SMC-3(6):610–621,
  1973, doi:10.1109/TSMC.1973.4309314 (co-occurrence matrices and features).
* X. Lladó, *Texture recognition by surface rendering*, PhD thesis,
  Universitat de Girona, 2004, §5.3.2 and appendix A (the features,
  distances and directions used).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import colourspace
from .conventions import finite_pixels
from .registry import FEATURE_FAMILIES, register_features

__all__ = [
    "THESIS_DISTANCES",
    "THESIS_ANGLES_DEG",
    "DIRECTIONS_8_DEG",
    "FEATURE_KINDS",
    "GREY_METHODS",
    "ENCODINGS",
    "offsets",
    "feature_names",
    "glcm",
    "cooccurrence_features",
    "features_from_glcm",
    "directional_contrast",
    "to_grey",
    "quantise",
    "to_levels",
    "DEFAULT_FAMILIES",
    "FAMILY_SEPARATOR",
    "glcm_family",
    "resolve_families",
    "families_key",
    "family_input",
    "family_features",
    "family_features_cells",
]

#: Thesis GLCM distances d = 1, 4, …, 58 (20 values, step 3; thesis §6.4.1).
THESIS_DISTANCES: tuple[int, ...] = tuple(range(1, 59, 3))
#: Thesis GLCM directions in degrees (world frame).
THESIS_ANGLES_DEG: tuple[int, ...] = (0, 45, 90, 135)
#: The 8 directions of appendix A (degrees, world frame).
DIRECTIONS_8_DEG: tuple[int, ...] = (0, 45, 90, 135, 180, 225, 270, 315)
#: Feature blocks of :func:`cooccurrence_features`, in output order.
FEATURE_KINDS: tuple[str, ...] = ("contrast", "homogeneity", "energy")

# (Δrow, Δcol) unit steps for angle index k = angle / 45° (mod 8).
_UNIT_STEPS = np.array(
    [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)], dtype=np.int64
)
# Above this many bins, energy uses a sort instead of a bincount.
_MAX_BINCOUNT_BINS = 1 << 22


# --------------------------------------------------------------------------- offsets

def _angle_indices(angles_deg: ArrayLike) -> NDArray[np.int64]:
    a = np.asarray(angles_deg, dtype=np.float64)
    if a.ndim == 0:
        a = a[None]
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"angles_deg: expected a non-empty 1-D sequence, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"angles_deg: non-finite angle in {a.tolist()}")
    k = np.round(a / 45.0)
    bad = np.abs(a / 45.0 - k) > 1e-9
    if bad.any():
        raise ValueError(
            f"angles_deg: chessboard offsets exist only for multiples of 45°, got {a[bad].tolist()}"
        )
    return np.mod(k.astype(np.int64), 8)


def _distances(distances: ArrayLike) -> NDArray[np.int64]:
    d = np.asarray(distances)
    if d.ndim == 0:
        d = d[None]
    if d.ndim != 1 or d.size == 0:
        raise ValueError(f"distances: expected a non-empty 1-D sequence, got shape {d.shape}")
    if not (np.issubdtype(d.dtype, np.integer) or np.issubdtype(d.dtype, np.floating)):
        raise ValueError(f"distances: expected integers, got dtype {d.dtype}")
    if np.issubdtype(d.dtype, np.floating):
        if not np.all(np.isfinite(d)) or np.any(d != np.round(d)):
            raise ValueError(f"distances: expected integer values, got {d.tolist()}")
    di = d.astype(np.int64)
    if np.any(di < 1):
        raise ValueError(f"distances: must be >= 1, got {di.tolist()}")
    return di


def offsets(distances: ArrayLike, angles_deg: ArrayLike) -> NDArray[np.int64]:
    """Pixel offsets ``(Δrow, Δcol)`` for world-frame angles and chessboard distances.

    Parameters
    ----------
    distances : array_like of int, shape ``(D,)``
        Chessboard distances ``d >= 1`` in pixels.
    angles_deg : array_like of float, shape ``(A,)``
        Directions in degrees, counter-clockwise from +x with y up; multiples
        of 45° only (any multiple, e.g. −45 ≡ 315).

    Returns
    -------
    ndarray of int64, shape ``(A · D, 2)``
        Angle-major: row ``ia · D + id`` is the offset for ``angles_deg[ia]``
        at ``distances[id]``.  0° → ``(0, d)``, 45° → ``(−d, d)``,
        90° → ``(−d, 0)``, 135° → ``(−d, −d)``, 180° → ``(0, −d)``,
        225° → ``(d, −d)``, 270° → ``(d, 0)``, 315° → ``(d, d)``.

    Raises
    ------
    ValueError
        Empty inputs, non-integer or non-positive distances, angles that are
        not multiples of 45°.
    """
    d = _distances(distances)
    k = _angle_indices(angles_deg)
    out = _UNIT_STEPS[k][:, None, :] * d[None, :, None]
    return out.reshape(-1, 2)


def feature_names(distances: ArrayLike, angles_deg: ArrayLike) -> list[str]:
    """Names of the :func:`cooccurrence_features` output, in its order.

    ``"<kind>_d<d>_a<angle>"`` with kind in :data:`FEATURE_KINDS` (blocks of
    ``A · D`` names each), offsets in :func:`offsets` (angle-major) order and
    the angle as integer degrees in ``[0, 360)``: ``"contrast_d1_a0"``,
    ``"contrast_d4_a0"``, …, ``"energy_d58_a135"``.
    """
    d = _distances(distances)
    k = _angle_indices(angles_deg)
    pairs = [(int(45 * ka), int(dd)) for ka in k for dd in d]
    return [f"{kind}_d{dd}_a{aa}" for kind in FEATURE_KINDS for aa, dd in pairs]


# --------------------------------------------------------------------- validation

def _check_levels(levels: int) -> int:
    if isinstance(levels, (bool, np.bool_)) or not isinstance(levels, (int, np.integer)):
        raise ValueError(f"levels: expected an int, got {levels!r}")
    if levels < 1:
        raise ValueError(f"levels: must be >= 1, got {levels}")
    return int(levels)


def _check_image(levels_image: ArrayLike, valid: ArrayLike | None,
                 levels: int) -> tuple[NDArray[np.intp], NDArray[np.bool_] | None]:
    """Validate a levels image and mask; return (image as intp, mask or None if all valid)."""
    levels = _check_levels(levels)
    img = np.asarray(levels_image)
    if img.ndim != 2:
        raise ValueError(f"levels_image: expected a 2-D (H, W) array, got shape {img.shape}")
    if not np.issubdtype(img.dtype, np.integer):
        raise ValueError(f"levels_image: expected an integer dtype, got {img.dtype}")
    if img.size == 0:
        raise ValueError(f"levels_image: empty image of shape {img.shape}")
    if valid is None:
        m = None
    else:
        m = np.asarray(valid)
        if m.dtype != np.bool_:
            raise ValueError(f"valid: expected a bool array, got dtype {m.dtype}")
        if m.shape != img.shape:
            raise ValueError(f"valid: shape {m.shape} differs from levels_image shape {img.shape}")
        if not m.any():
            raise ValueError("valid: the mask is empty (no valid pixel)")
        if m.all():
            m = None
    vals = img if m is None else img[m]
    lo, hi = int(vals.min()), int(vals.max())
    if lo < 0 or hi >= levels:
        raise ValueError(
            f"levels_image: valid pixel values span [{lo}, {hi}], outside [0, levels) = [0, {levels})"
        )
    return img.astype(np.intp, copy=False), m


def _check_offsets(offs: ArrayLike, shape: tuple[int, int]) -> NDArray[np.int64]:
    o = np.asarray(offs)
    if o.ndim == 1 and o.shape == (2,):
        o = o[None]
    if o.ndim != 2 or o.shape[1] != 2 or o.shape[0] == 0:
        raise ValueError(f"offsets: expected a non-empty (N, 2) array of (Δrow, Δcol), got shape {o.shape}")
    if not np.issubdtype(o.dtype, np.integer):
        raise ValueError(f"offsets: expected integers, got dtype {o.dtype}")
    o = o.astype(np.int64)
    h, w = shape
    too_big = (np.abs(o[:, 0]) >= h) | (np.abs(o[:, 1]) >= w)
    if too_big.any():
        k = int(np.flatnonzero(too_big)[0])
        raise ValueError(
            f"levels_image of size {h}x{w} is too small for offset (Δrow, Δcol) = "
            f"({o[k, 0]}, {o[k, 1]}): no pixel pair fits in the image"
        )
    return o


def _pairs(img: NDArray[np.intp], mask: NDArray[np.bool_] | None,
           dr: int, dc: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Levels (a, b) of origin pixels and their neighbours at (dr, dc), both valid, inside."""
    h, w = img.shape
    r0, r1 = max(0, -dr), min(h, h - dr)
    c0, c1 = max(0, -dc), min(w, w - dc)
    sa = (slice(r0, r1), slice(c0, c1))
    sb = (slice(r0 + dr, r1 + dr), slice(c0 + dc, c1 + dc))
    if mask is None:
        return img[sa].ravel(), img[sb].ravel()
    m = mask[sa] & mask[sb]
    return img[sa][m], img[sb][m]


def _no_pair_error(dr: int, dc: int, shape: tuple[int, int]) -> ValueError:
    return ValueError(
        f"offset (Δrow, Δcol) = ({dr}, {dc}): no pair of valid pixels in the "
        f"{shape[0]}x{shape[1]} image (empty co-occurrence matrix)"
    )


# ---------------------------------------------------------------------- matrices

def glcm(levels_image: ArrayLike, valid: ArrayLike | None, offsets: ArrayLike,
         levels: int) -> NDArray[np.float64]:
    """Normalised, non-symmetric, masked grey-level co-occurrence matrices.

    Parameters
    ----------
    levels_image : array_like of int, shape ``(H, W)``
        Grey levels in ``[0, levels)`` on valid pixels (others are ignored).
    valid : array_like of bool, shape ``(H, W)``, or None
        Pixels that may take part in a pair; ``None`` means all.
    offsets : array_like of int, shape ``(N, 2)``
        ``(Δrow, Δcol)`` per matrix, e.g. from :func:`offsets`.
    levels : int
        Number of grey levels (matrix size).

    Returns
    -------
    ndarray of float64, shape ``(levels, levels, N)``
        ``P[i, j, k]`` = fraction of valid pairs (pixel, pixel + offset_k)
        whose origin has level ``i`` and whose neighbour has level ``j``; each
        ``P[:, :, k]`` sums to 1.  On a fully valid image this equals
        ``skimage.feature.graycomatrix(img, [d], [θ], levels, symmetric=False,
        normed=True)`` for scikit-image's offset ``(round(d sin θ), round(d cos θ))``
        equal to ``offsets[k]``.

    Raises
    ------
    ValueError
        Bad shapes or dtypes, values outside ``[0, levels)``, an empty mask,
        an offset that does not fit in the image, an offset with no valid pair.

    References
    ----------
    Haralick, Shanmugam & Dinstein (1973), doi:10.1109/TSMC.1973.4309314.

    Examples
    --------
    The 4 × 4 image of Haralick et al.'s Fig. 2 (thesis Fig. 5.7), pairs to
    the right (0°, d = 1): 12 pairs, counted origin level → neighbour level:

    >>> import numpy as np
    >>> from pbrtex import features
    >>> img = np.array([[0, 0, 1, 1], [0, 0, 1, 1], [0, 2, 2, 2], [2, 2, 3, 3]])
    >>> P = features.glcm(img, None, features.offsets([1], [0]), 4)
    >>> P.shape
    (4, 4, 1)
    >>> (12 * P[:, :, 0]).round().astype(int).tolist()
    [[2, 2, 1, 0], [0, 2, 0, 0], [0, 0, 3, 1], [0, 0, 0, 1]]
    """
    img, m = _check_image(levels_image, valid, levels)
    offs = _check_offsets(offsets, img.shape)
    out = np.zeros((levels, levels, len(offs)), dtype=np.float64)
    for k, (dr, dc) in enumerate(offs):
        a, b = _pairs(img, m, int(dr), int(dc))
        if a.size == 0:
            raise _no_pair_error(int(dr), int(dc), img.shape)
        counts = np.bincount(a * levels + b, minlength=levels * levels)
        out[:, :, k] = counts.reshape(levels, levels) / a.size
    return out


def features_from_glcm(P: ArrayLike) -> NDArray[np.float64]:
    """Thesis Table 5.1 features of normalised matrices.

    Parameters
    ----------
    P : array_like, shape ``(levels, levels)`` or ``(levels, levels, N)``
        Normalised co-occurrence matrices (each sums to 1).

    Returns
    -------
    ndarray, shape ``(3 · N,)``
        ``[contrast(N), homogeneity(N), energy(N)]`` with contrast
        ``Σ (i−j)² P``, homogeneity ``Σ P/(1+|i−j|)``, energy ``Σ P²``.
    """
    p = np.asarray(P, dtype=np.float64)
    if p.ndim == 2:
        p = p[:, :, None]
    if p.ndim != 3 or p.shape[0] != p.shape[1]:
        raise ValueError(f"P: expected shape (levels, levels[, N]), got {p.shape}")
    i, j = np.ogrid[: p.shape[0], : p.shape[1]]
    diff = (i - j).astype(np.float64)
    con = np.einsum("ij,ijk->k", diff**2, p)
    hom = np.einsum("ij,ijk->k", 1.0 / (1.0 + np.abs(diff)), p)
    ene = np.einsum("ijk,ijk->k", p, p)
    return np.concatenate([con, hom, ene])


def _sum_sq_counts(codes: NDArray[np.intp], nbins: int) -> float:
    """Σ_c count(c)² over the distinct values of ``codes`` (all in [0, nbins))."""
    if nbins <= _MAX_BINCOUNT_BINS:
        c = np.bincount(codes)
        # Σ_c n_c² = Σ_x n_{code(x)}: a gather of the n codes beats a dot over all the bins when
        # there are fewer codes than bins (a small window, 256² bins); exact integers either way.
        return float(c[codes].sum() if codes.size < c.size else np.dot(c, c))
    s = np.sort(codes)
    edges = np.flatnonzero(np.diff(s)) + 1
    runs = np.diff(np.concatenate([[0], edges, [s.size]]))
    return float(np.dot(runs, runs))


def cooccurrence_features(levels_image: ArrayLike, valid: ArrayLike | None, offsets: ArrayLike,
                          levels: int, *, empty: str = "raise") -> NDArray[np.float64]:
    """Contrast, homogeneity and energy (thesis Table 5.1) of masked GLCMs.

    Same inputs, conventions and errors as :func:`glcm`, except that with
    ``empty="nan"`` an offset with no pair of valid pixels (e.g. offset
    ``(31, 31)`` in a 32 × 32 window whose corner pixel is masked) gives NaN
    for its three features instead of raising; the result equals
    ``features_from_glcm(glcm(levels_image, valid, offsets, levels))`` (up to
    rounding) but the matrices are never formed: contrast and homogeneity
    come from the histogram of ``i − j`` over the valid pairs, energy from the
    sum of squared pair counts ``Σ n(i, j)² / n²`` (a ``bincount`` of the
    codes ``i · levels + j``).

    Returns
    -------
    ndarray of float64, shape ``(3 · N,)``
        ``[contrast(N), homogeneity(N), energy(N)]`` in offset order, named by
        :func:`feature_names` when the offsets come from :func:`offsets`.
        Ranges: contrast in ``[0, (levels−1)²]``, homogeneity in ``(0, 1]``,
        energy in ``(0, 1]``; NaN for an empty offset when ``empty="nan"``.
    """
    if empty not in ("raise", "nan"):
        raise ValueError(f"empty: expected 'raise' or 'nan', got {empty!r}")
    img, m = _check_image(levels_image, valid, levels)
    offs = _check_offsets(offsets, img.shape)
    n_off = len(offs)
    diff = np.arange(-(levels - 1), levels, dtype=np.float64)
    w = np.stack([diff**2, 1.0 / (1.0 + np.abs(diff))])  # (2, 2·levels − 1)
    counts, sumsq, npairs = _pair_statistics(img, m, offs, levels)
    empty_k = np.flatnonzero(npairs == 0)
    if empty_k.size and empty == "raise":
        dr, dc = (int(x) for x in offs[empty_k[0]])
        raise _no_pair_error(dr, dc, img.shape)
    n = np.where(npairs > 0, npairs, 1).astype(np.float64)
    dh = counts / n[:, None]
    energy = sumsq.astype(np.float64) / (n * n)
    dh[empty_k] = np.nan
    energy[empty_k] = np.nan
    ch = dh @ w.T  # (N, 2): contrast, homogeneity
    return np.concatenate([ch[:, 0], ch[:, 1], energy])


def _pair_statistics(img: NDArray[np.intp], m: NDArray[np.bool_] | None, offs: NDArray[np.int64],
                     levels: int) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """Per offset, the integer statistics of the valid pairs (origin level ``a``, neighbour ``b``).

    Returns ``counts`` (N, 2·levels − 1), the histogram of ``a − b + levels − 1``; ``sumsq`` (N,),
    ``Σ n(i, j)²`` over the pair counts ``n(i, j)``; ``npairs`` (N,).  All are exact integers, so
    the features made from them do not depend on how they were counted: a compiled single pass
    (:func:`_pair_kernel`) where the ``levels²`` counts fit in memory, else numpy (a sort).
    """
    n_off = len(offs)
    nbins = levels * levels
    counts = np.zeros((n_off, 2 * levels - 1), np.int64)
    sumsq = np.zeros(n_off, np.int64)
    npairs = np.zeros(n_off, np.int64)
    if nbins <= _MAX_BINCOUNT_BINS:
        # invalid pixels set to level 0 (any value may sit there), so that every code is in range
        lev = np.ascontiguousarray(img if m is None else np.where(m, img, 0), np.uint16)
        mask = np.ones((1, 1), np.uint8) if m is None else np.ascontiguousarray(m, np.uint8)
        work, shift = (np.zeros(nbins, np.int32), 16) if img.size < (1 << 16) else (np.zeros(nbins, np.int64), 32)
        _pair_kernel()(lev, mask, m is not None, np.ascontiguousarray(offs), levels, work, shift, counts, sumsq,
                       npairs)
        return counts, sumsq, npairs
    for k, (dr, dc) in enumerate(offs):
        a, b = _pairs(img, m, int(dr), int(dc))
        npairs[k] = a.size
        if a.size:
            counts[k] = np.bincount(a - b + (levels - 1), minlength=2 * levels - 1)
            sumsq[k] = int(_sum_sq_counts(a * levels + b, nbins))
    return counts, sumsq, npairs


@lru_cache(maxsize=1)
def _pair_kernel() -> Callable[..., None]:
    """The compiled pass of :func:`_pair_statistics` (numba, loaded on first use).

    One pass over the pairs of each offset, without branches: ``lev`` (uint16) holds a level at
    every pixel (0 at the invalid ones) and a pair's weight is ``mask[origin] & mask[neighbour]``
    (1 without a mask).  The ``levels²`` pair counts live in ``work`` tagged with the offset:
    entry ``(k + 1)·2^shift + n`` is count ``n`` of offset ``k``, and an entry of an earlier offset
    reads as 0, so nothing is reset between offsets (counts < ``2^shift``: the caller takes
    ``shift`` 16 with int32 entries for windows under 2^16 pixels and 32 with int64 otherwise).
    The difference histogram is kept in 4 interleaved copies (by column), summed per offset, so
    that equal neighbouring differences do not wait on each other's stores.
    """
    import numba

    @numba.njit(cache=True, nogil=True)
    def kernel(lev, mask, masked, offs, levels, work, shift, counts, sumsq, npairs):  # type: ignore[no-untyped-def]
        h, w = lev.shape
        nb = 2 * levels - 1
        sub = np.zeros((4, nb), np.int64)
        limit = (1 << (31 if shift == 16 else 62)) >> shift          # tags that fit in an entry
        epoch = 0
        for k in range(offs.shape[0]):
            if k + 1 - epoch >= limit:         # tags exhausted (only for very many offsets): start again
                work[:] = 0
                epoch = k
            base = np.int64(k + 1 - epoch) << shift
            dr, dc = offs[k, 0], offs[k, 1]
            r0, r1 = max(0, -dr), min(h, h - dr)
            c0, c1 = max(0, -dc), min(w, w - dc)
            s = 0
            n = 0
            for r in range(r0, r1):
                for c in range(c0, c1):
                    a = np.int64(lev[r, c])
                    b = np.int64(lev[r + dr, c + dc])
                    v = np.int64(mask[r, c] & mask[r + dr, c + dc]) if masked else np.int64(1)
                    sub[c & 3, a - b + levels - 1] += v
                    code = a * levels + b
                    x = max(np.int64(work[code]) - base, np.int64(0))
                    s += v * (2 * x + 1)          # (x + 1)² − x²: Σ n² kept as the counts grow
                    work[code] = base + x + v
                    n += v
            sumsq[k] = s
            npairs[k] = n
            for j in range(nb):
                counts[k, j] = sub[0, j] + sub[1, j] + sub[2, j] + sub[3, j]
                sub[0, j] = 0
                sub[1, j] = 0
                sub[2, j] = 0
                sub[3, j] = 0

    return kernel


def directional_contrast(levels_image: ArrayLike, valid: ArrayLike | None, levels: int,
                         d: int = 1) -> NDArray[np.float64]:
    """Appendix A features: upper-triangle contrast in the 8 directions.

    For each direction θ in :data:`DIRECTIONS_8_DEG` (0°, 45°, …, 315°,
    world frame) at chessboard distance ``d``, the masked normalised GLCM
    ``P`` of :func:`glcm` gives ``Σ_{j > i} (i − j)² P(i, j)``: only pairs in
    which the intensity *rises* from the origin pixel (level ``i``) to its
    neighbour (level ``j``) along θ contribute (thesis §A.2.1).  Unlike the
    full contrast, the values for θ and θ + 180° differ.

    Returns
    -------
    ndarray of float64, shape ``(8,)``
        In :data:`DIRECTIONS_8_DEG` order; each in ``[0, (levels−1)²]``.
    """
    img, m = _check_image(levels_image, valid, levels)
    offs = _check_offsets(offsets([d], DIRECTIONS_8_DEG), img.shape)
    out = np.empty(len(offs), dtype=np.float64)
    for k, (dr, dc) in enumerate(offs):
        a, b = _pairs(img, m, int(dr), int(dc))
        if a.size == 0:
            raise _no_pair_error(int(dr), int(dc), img.shape)
        rise = np.maximum(b - a, 0).astype(np.float64)
        out[k] = np.dot(rise, rise) / a.size
    return out


# ------------------------------------------------------- grey conversion, levels

def _grey_luminance(rgb: NDArray[np.float64]) -> NDArray[np.float64]:
    # Relative luminance Y of linear sRGB / Rec. 709 primaries (Mitsuba's RGB).
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def _channel(c: int) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    return lambda rgb: rgb[..., c]


#: Registry of grey conversions of linear RGB ``(..., 3)`` → ``(...)``.
GREY_METHODS: dict[str, Callable[[NDArray[np.float64]], NDArray[np.float64]]] = {
    "luminance": _grey_luminance,
    "mean": lambda rgb: rgb.mean(axis=-1),
    "red": _channel(0),
    "green": _channel(1),
    "blue": _channel(2),
}

#: Encodings of :func:`to_levels` (``"gamma"``: the power law of its ``gamma``).
ENCODINGS: tuple[str, ...] = ("linear", "srgb", "gamma")


def to_grey(image: ArrayLike, *, grey: str = "luminance", white: float = 1.0, encoding: str = "linear",
            gamma: float = 2.2) -> NDArray[np.float64]:
    """The encoded grey image of a linear radiance image, before quantisation.

    Steps (1)–(3) of :func:`to_levels`: grey value ``g`` = ``GREY_METHODS[grey]`` of the RGB
    channels (an ``(H, W)`` image is used as it is), ``v = clip(g / white, 0, 1)``, then the
    encoding.  ``quantise(to_grey(image, ...), levels)`` is ``to_levels(image, levels, ...)[0]``
    bit for bit, and ``isfinite(to_grey(image, ...))`` its mask (without ``valid``).

    Parameters
    ----------
    image : array_like, shape ``(H, W)`` or ``(H, W, 3)``
        Linear radiance (float), NaN where unknown.
    grey, white, encoding, gamma
        As in :func:`to_levels`.

    Returns
    -------
    ndarray of float64, shape ``(H, W)``
        Values in ``[0, 1]``; NaN where any channel is non-finite.

    Raises
    ------
    ValueError
        Bad shape, unknown ``grey`` or ``encoding``, ``white`` or ``gamma`` not > 0.
    """
    if grey not in GREY_METHODS:
        raise ValueError(f"grey: unknown method {grey!r}; choose one of {sorted(GREY_METHODS)}")
    if encoding not in ENCODINGS:
        raise ValueError(f"encoding: unknown {encoding!r}; choose one of {ENCODINGS}")
    if not (np.isfinite(white) and white > 0):
        raise ValueError(f"white: must be a finite radiance > 0, got {white}")
    if encoding == "gamma" and not (np.isfinite(gamma) and gamma > 0):
        raise ValueError(f"gamma: must be > 0, got {gamma}")
    im = np.asarray(image, dtype=np.float64)
    if im.ndim == 3 and im.shape[2] == 3:
        finite = finite_pixels(im)
        g = GREY_METHODS[grey](np.where(finite[..., None], im, 0.0))
    elif im.ndim == 2:
        finite = np.isfinite(im)
        g = np.where(finite, im, 0.0)
    else:
        raise ValueError(f"image: expected shape (H, W) or (H, W, 3), got {im.shape}")
    v = np.clip(g / white, 0.0, 1.0)
    if encoding != "linear":
        v = colourspace.encode(v, "srgb" if encoding == "srgb" else gamma)
    v = np.array(v, dtype=np.float64, copy=True)
    v[~finite] = np.nan
    return v


def quantise(grey: ArrayLike, levels: int = 256, valid: ArrayLike | None = None) -> NDArray[np.int64]:
    """Grey values in ``[0, 1]`` to levels ``min(floor(v · levels), levels − 1)``.

    Parameters
    ----------
    grey : array_like of float, shape ``(H, W)``
        E.g. :func:`to_grey` output; values in ``[0, 1]`` on valid pixels (1 is the top level).
    levels : int
        ``2 <= levels <= 65536``.
    valid : array_like of bool, shape ``(H, W)``, optional
        Pixels to quantise; default: the finite ones.

    Returns
    -------
    ndarray of int64, shape ``(H, W)``
        Values in ``[0, levels)``; **invalid (and non-finite) pixels are 0**.

    Raises
    ------
    ValueError
        ``levels`` out of range, a valid pixel non-finite or outside ``[0, 1]``, bad mask.
    """
    levels = _check_levels(levels)
    if not 2 <= levels <= 65536:
        raise ValueError(f"levels: must be in [2, 65536], got {levels}")
    v = np.asarray(grey, dtype=np.float64)
    ok = np.isfinite(v)
    if valid is not None:
        vm = np.asarray(valid)
        if vm.dtype != np.bool_ or vm.shape != v.shape:
            raise ValueError(f"valid: expected a bool array of shape {v.shape}, got {vm.dtype} {vm.shape}")
        if not np.all(ok[vm]):
            raise ValueError("grey: a valid pixel is not finite")
        ok = vm
    v = np.where(ok, v, 0.0)
    if v.size and (v.min() < 0.0 or v.max() > 1.0):
        raise ValueError(f"grey: values span [{v.min():g}, {v.max():g}], outside [0, 1]")
    return np.minimum(np.floor(v * levels), levels - 1).astype(np.int64)


def to_levels(image: ArrayLike, levels: int = 256, *, grey: str = "luminance", white: float = 1.0,
              encoding: str = "linear", gamma: float = 2.2,
              valid: ArrayLike | None = None) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Quantise a linear radiance image to grey levels, with its validity mask.

    Steps: (1) grey value ``g`` = ``GREY_METHODS[grey]`` of the RGB channels
    (an ``(H, W)`` image is used as it is); (2) ``v = clip(g / white, 0, 1)``;
    (3) encoding: ``"linear"`` keeps ``v``, ``"srgb"`` applies the sRGB
    transfer function, ``"gamma"`` gives ``v ** (1/gamma)``; (4) level
    ``min(floor(v · levels), levels − 1)``.  That is :func:`quantise` of
    :func:`to_grey`.

    Parameters
    ----------
    image : array_like, shape ``(H, W)`` or ``(H, W, 3)``
        Linear radiance (float), NaN where unknown (e.g. :mod:`pbrtex.relight`
        output on invalid pixels).
    levels : int
        Number of grey levels, ``2 <= levels <= 65536`` (thesis: 256).
    grey : str
        Key of :data:`GREY_METHODS`: ``"luminance"`` (Y = 0.2126 R + 0.7152 G
        + 0.0722 B, linear sRGB primaries), ``"mean"``, ``"red"``, ``"green"``,
        ``"blue"``.
    white : float
        Grey radiance mapped to the top of the range (> 0); brighter values
        are clipped.  Default 1: in pbrtex images radiance 1 is a white
        (ρ = 1) facet facing the light (docs/DESIGN.md §6), so a flat white surface at
        elevation 55° maps to level ``floor(0.819 · levels)``.
    encoding : {"linear", "srgb", "gamma"}
        Transfer function applied after normalisation.
    gamma : float
        Exponent for ``encoding="gamma"`` (> 0), ignored otherwise.
    valid : array_like of bool, shape ``(H, W)``, optional
        Pixels known to be valid; the returned mask also excludes pixels with
        any non-finite channel.

    Returns
    -------
    levels_image : ndarray of int64, shape ``(H, W)``
        Values in ``[0, levels)``; **invalid pixels are 0** and must be
        excluded through the returned mask.
    valid : ndarray of bool, shape ``(H, W)``

    Raises
    ------
    ValueError
        Bad shapes, ``levels`` outside ``[2, 65536]``, unknown ``grey`` or
        ``encoding``, ``white`` or ``gamma`` not > 0, no valid pixel.
    """
    levels = _check_levels(levels)
    if not 2 <= levels <= 65536:
        raise ValueError(f"levels: must be in [2, 65536], got {levels}")
    v = to_grey(image, grey=grey, white=white, encoding=encoding, gamma=gamma)
    ok = np.isfinite(v)
    if valid is not None:
        vm = np.asarray(valid)
        if vm.dtype != np.bool_ or vm.shape != ok.shape:
            raise ValueError(f"valid: expected a bool array of shape {ok.shape}, got {vm.dtype} {vm.shape}")
        ok = ok & vm
    if not ok.any():
        raise ValueError("image: no valid pixel (all masked or non-finite)")
    return quantise(v, levels, ok), ok


# ------------------------------------------------------------ feature families

#: The feature families of the recognition when the config names none (the thesis' GLCM set).
DEFAULT_FAMILIES: tuple[str, ...] = ("glcm",)
#: Separates a family's name from its feature's name when several families are chosen.
FAMILY_SEPARATOR = ":"


def family_input(image: ArrayLike, valid: ArrayLike | None,
                 name: str = "image") -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Check a feature family's input and combine its masks.

    Parameters
    ----------
    image : array_like, shape (h, w)
        Grey values (any float range; NaN or inf mark pixels that do not count).
    valid : array_like of bool, shape (h, w), or None
        Pixels that count (``None``: every finite pixel).
    name : str
        The argument's name in the error messages.

    Returns
    -------
    img : ndarray of float64, shape (h, w)
        ``image`` as float64.
    ok : ndarray of bool, shape (h, w)
        The finite pixels of ``image`` that ``valid`` marks (may be all False: the caller decides).

    Raises
    ------
    ValueError
        If ``image`` is not 2-D, or ``valid`` is not a bool array of ``image``'s shape.
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D (h, w) grey array, got shape {img.shape}")
    ok = np.isfinite(img)
    if valid is not None:
        vm = np.asarray(valid)
        if vm.dtype != np.bool_ or vm.shape != img.shape:
            raise ValueError(f"valid: expected a bool array of shape {img.shape}, got {vm.dtype} {vm.shape}")
        ok &= vm
    return img, ok


@lru_cache(maxsize=64)
def _glcm_names(distances: tuple[int, ...], angles_deg: tuple[float, ...], kinds: tuple[str, ...]) -> tuple[str, ...]:
    names = feature_names(distances, angles_deg)
    n = len(names) // len(FEATURE_KINDS)
    return tuple(x for k in kinds for x in names[FEATURE_KINDS.index(k) * n:(FEATURE_KINDS.index(k) + 1) * n])


def _glcm_settings(levels: int, distances: Sequence[int] | None, angles_deg: Sequence[float], kinds: Sequence[str],
                   shape: tuple[int, int]) -> tuple[tuple[int, ...], tuple[float, ...], tuple[str, ...]]:
    """Checked ``(distances, angles_deg, kinds)`` of the ``glcm`` family for images of ``shape``."""
    levels = _check_levels(levels)
    if not 2 <= levels <= 65536:
        raise ValueError(f"levels: must be in [2, 65536], got {levels}")
    if isinstance(kinds, str) or not kinds or any(k not in FEATURE_KINDS for k in kinds) or len(set(kinds)) < len(kinds):
        raise ValueError(f"kinds: expected distinct names among {FEATURE_KINDS}, got {kinds!r}")
    angles = tuple(float(a) for a in np.atleast_1d(np.asarray(angles_deg, dtype=np.float64)))
    _angle_indices(angles)
    if distances is None:
        d = tuple(x for x in THESIS_DISTANCES if x < min(shape))
        if not d:
            raise ValueError(f"image of {shape[0]}x{shape[1]} px is too small for any GLCM distance (need >= 2 px)")
    else:
        d = tuple(int(x) for x in _distances(distances))
    return d, angles, tuple(kinds)


def glcm_family(image: ArrayLike, valid: ArrayLike | None, *, levels: int = 256,
                distances: Sequence[int] | None = None, angles_deg: Sequence[float] = THESIS_ANGLES_DEG,
                kinds: Sequence[str] = FEATURE_KINDS) -> dict[str, float]:
    """The thesis' GLCM features of a grey image: the registered feature family ``glcm``.

    The image is quantised by :func:`quantise` to ``levels`` levels and
    :func:`cooccurrence_features` computed (``empty="nan"``) for
    ``offsets(distances, angles_deg)``, so that on ``to_grey`` of an image this is
    ``cooccurrence_features(to_levels(image, levels, ...))`` bit for bit.

    Parameters
    ----------
    image : array_like of float, shape ``(h, w)``
        Grey values in ``[0, 1]`` on the valid pixels (:func:`to_grey`).
    valid : array_like of bool, shape ``(h, w)``, or None
        Pixels taking part (``None``: every one); non-finite pixels never do.
    levels : int
        Grey levels, ``2 <= levels <= 65536`` (thesis: 256).
    distances : sequence of int or None
        Chessboard distances; ``None``: :data:`THESIS_DISTANCES` smaller than ``min(h, w)``.
    angles_deg : sequence of float
        World-frame directions, multiples of 45° (thesis: :data:`THESIS_ANGLES_DEG`).
    kinds : sequence of str
        Blocks of :data:`FEATURE_KINDS` to return, in this order (default all three).

    Returns
    -------
    dict of str to float
        ``feature_names(distances, angles_deg)`` of the chosen kinds (e.g. ``"contrast_d1_a0"``)
        → value, in block order; NaN for an offset with no valid pair, all NaN without a valid
        pixel.
    """
    img, ok = family_input(image, valid)
    d, a, k = _glcm_settings(levels, distances, angles_deg, kinds, img.shape)
    names = _glcm_names(d, a, k)
    lev = quantise(img, levels, ok)
    if not ok.any():
        return dict.fromkeys(names, float("nan"))
    vals = cooccurrence_features(lev, ok, offsets(d, a), levels, empty="nan")
    if k != FEATURE_KINDS:
        n = len(vals) // len(FEATURE_KINDS)
        vals = np.concatenate([vals[FEATURE_KINDS.index(x) * n:(FEATURE_KINDS.index(x) + 1) * n] for x in k])
    return dict(zip(names, vals.tolist()))


def _check_glcm_options(options: Mapping[str, Any]) -> None:
    d = options["distances"]
    _glcm_settings(options["levels"], d, options["angles_deg"], options["kinds"],
                   (1 << 30, 1 << 30) if d is None else (max(_distances(d)) + 1,) * 2)


register_features("glcm", glcm_family,
                  options={"levels": 256, "distances": None, "angles_deg": list(THESIS_ANGLES_DEG),
                           "kinds": list(FEATURE_KINDS)},
                  check=_check_glcm_options,
                  description="thesis GLCM contrast, homogeneity, energy (Haralick et al. 1973; thesis Table 5.1)")


def resolve_families(families: Sequence[str | tuple[str, Mapping[str, Any]] | Mapping[str, Mapping[str, Any]]]
                     | None = None, options: Mapping[str, Mapping[str, Any]] | None = None, *,
                     where: str = "recognition.features") -> tuple[tuple[str, dict[str, Any]], ...]:
    """Checked feature families with their full options, as :func:`family_features` takes them.

    Parameters
    ----------
    families : sequence or None
        Items ``name``, ``(name, options)`` or ``{name: options}``, each a registered
        :data:`pbrtex.registry.FEATURE_FAMILIES` name at most once; ``None``:
        :data:`DEFAULT_FAMILIES`.
    options : mapping, optional
        ``name -> options`` applied before an item's own options.
    where : str
        Names the config key in error messages.

    Returns
    -------
    tuple of (name, dict)
        In the given order; each dict the registered defaults updated by the given options.

    Raises
    ------
    ValueError
        An unknown family (listing the registered ones), a family chosen twice, an unknown
        option (listing the family's options), an option value its family rejects.
    """
    items = DEFAULT_FAMILIES if families is None else families
    if isinstance(items, (str, Mapping)) or not isinstance(items, Sequence):
        items = [items]
    pairs: list[tuple[Any, Mapping[str, Any]]] = []
    for it in items:
        if isinstance(it, str):
            pairs.append((it, {}))
        elif isinstance(it, Mapping) and len(it) == 1:
            pairs.append(next(iter(it.items())))
        elif isinstance(it, (tuple, list)) and len(it) == 2 and isinstance(it[1], Mapping):
            pairs.append((it[0], it[1]))
        else:
            raise ValueError(f"{where}: expected a family name, (name, options) or {{name: options}}, got {it!r}")
    names = FEATURE_FAMILIES.check([p[0] for p in pairs], where)
    if not names:
        raise ValueError(f"{where}: no feature family chosen; registered: {', '.join(FEATURE_FAMILIES.names())}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"{where}: feature famil{'ies' if len(twice) > 1 else 'y'} {', '.join(map(repr, twice))} "
                         "chosen more than once")
    extra = dict(options or {})
    bad = [n for n in extra if n not in FEATURE_FAMILIES]
    if bad:
        FEATURE_FAMILIES.check(bad, f"{where} options")
    out = []
    for name, own in pairs:
        entry = FEATURE_FAMILIES.get(name)
        opts = dict(entry.options)
        for src in (extra.get(name, {}), own):
            if not isinstance(src, Mapping):
                raise ValueError(f"{where}: options of feature family {name!r} must be a mapping, got {src!r}")
            unknown = [k for k in src if k not in entry.options]
            if unknown:
                raise ValueError(f"{where}: feature family {name!r} has no option{'s' if len(unknown) > 1 else ''} "
                                 f"{', '.join(map(repr, unknown))}; its options: {', '.join(entry.options) or 'none'}")
            opts.update(src)
        if entry.check is not None:
            try:
                entry.check(opts)
            except ValueError as exc:
                raise ValueError(f"{where}: feature family {name!r}: {exc}") from None
        out.append((name, opts))
    return tuple(out)


def _freeze(v: Any) -> Any:
    if isinstance(v, Mapping):
        return tuple(sorted((str(k), _freeze(x)) for k, x in v.items()))
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_freeze(x) for x in v)
    if isinstance(v, np.generic):
        return v.item()
    return v


def families_key(families: Sequence[tuple[str, Mapping[str, Any]]]) -> tuple:
    """A hashable, order-preserving key of resolved families (for caches)."""
    return tuple((name, _freeze(opts)) for name, opts in families)


def _grey_and_mask(grey: ArrayLike, valid: ArrayLike | None) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    shape = np.shape(grey)
    if len(shape) != 2 or 0 in shape:
        raise ValueError(f"grey: expected a non-empty 2-D (h, w) array, got shape {shape}")
    g, ok = family_input(grey, valid, "grey")
    if not ok.any():
        raise ValueError("grey: no valid pixel (all masked or non-finite)")
    lo, hi = float(g[ok].min()), float(g[ok].max())
    if lo < 0.0 or hi > 1.0:
        raise ValueError(f"grey: valid values span [{lo:g}, {hi:g}], outside [0, 1]")
    return g, ok


def _one_window(g: NDArray[np.float64], ok: NDArray[np.bool_], resolved: Sequence[tuple[str, Mapping[str, Any]]],
                entries: Sequence[Any], prefix: bool) -> tuple[list[str], list[float]]:
    names: list[str] = []
    vals: list[float] = []
    for (name, opts), entry in zip(resolved, entries):
        try:
            out = entry.compute(g, ok, **opts)
        except ValueError as exc:
            raise ValueError(f"feature family {name!r}: {exc}") from None
        if not isinstance(out, Mapping):
            raise ValueError(f"feature family {name!r}: returned {type(out).__name__}, expected a dict of features")
        names += [f"{name}{FAMILY_SEPARATOR}{k}" for k in out] if prefix else list(out)
        vals += out.values()
    return names, vals


def family_features(grey: ArrayLike, valid: ArrayLike | None,
                    families: Sequence[Any] | None = None) -> tuple[list[str], NDArray[np.float64]]:
    """The union of the chosen feature families of one grey (sub-)image.

    Parameters
    ----------
    grey : array_like of float, shape ``(h, w)``
        Grey values in ``[0, 1]`` on the valid pixels (:func:`to_grey`); non-finite pixels
        are invalid.
    valid : array_like of bool, shape ``(h, w)``, or None
        Further invalid pixels (``None``: every finite pixel is valid).
    families : sequence, optional
        ``(name, options)`` pairs or anything :func:`resolve_families` takes (``None``: the
        default, the thesis' ``glcm``); options not given take the registered defaults.

    Returns
    -------
    names : list of str
        The families' feature names in the given family order.  With one family they are the
        family's own names (``glcm`` alone: ``"contrast_d1_a0"`` … as
        :func:`feature_names`); with several, each is prefixed by its family and
        :data:`FAMILY_SEPARATOR` (``"glcm:contrast_d1_a0"``, ``"lbp:r1_code0"``), so the
        names stay unique; strip the prefix to recover a family's own name.
    values : ndarray of float64, shape ``(F,)``
        NaN where a feature is undefined on this image.

    Raises
    ------
    ValueError
        Bad shapes, no valid pixel, grey values outside ``[0, 1]``, an unknown family or
        option (listing the registered ones), an error of a family (named).
    """
    names, X = family_features_cells(grey, valid, None, 0, families)
    return names, X[0]


def family_features_cells(grey: ArrayLike, valid: ArrayLike | None, cells: Sequence[tuple[int, int]] | None,
                          size: int, families: Sequence[Any] | None = None, *,
                          where: str = "image") -> tuple[list[str], NDArray[np.float64]]:
    """:func:`family_features` of many ``size × size`` sub-images of one grey image.

    The families are resolved once; each window is computed on its own (a family sees only
    the sub-image and its mask), so this equals :func:`family_features` of each slice.

    Parameters
    ----------
    grey, valid, families
        As in :func:`family_features`, for the whole image ``(H, W)``.
    cells : sequence of (row, col) or None
        Top-left corners of the sub-images; ``None``: one window, the whole image.
    size : int
        Sub-image side in pixels (ignored when ``cells`` is None).
    where : str
        Names the image in error messages.

    Returns
    -------
    names : list of str
    values : ndarray of float64, shape ``(n_cells, F)``

    Raises
    ------
    ValueError
        As :func:`family_features`, naming ``where`` and the cell; a cell outside the image, a
        cell with no valid pixel, a family whose names differ between windows.
    """
    resolved = resolve_families(families)
    entries = [FEATURE_FAMILIES.get(n) for n, _ in resolved]
    prefix = len(resolved) > 1
    try:
        g, ok = _grey_and_mask(grey, valid)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    if cells is None:
        try:
            names, vals = _one_window(g, ok, resolved, entries, prefix)
        except ValueError as exc:
            raise ValueError(f"{where} (whole image): {exc}") from None
        return names, np.asarray(vals, dtype=np.float64)[None]
    h, w = g.shape
    names = None
    rows = []
    for k, (r, c) in enumerate(cells):
        tag = f"{where}, sub-image {k} at (row {r}, col {c}) of {size}x{size} px"
        if size < 1 or r < 0 or c < 0 or r + size > h or c + size > w:
            raise ValueError(f"{tag}: outside the {h}x{w} image")
        m = ok[r:r + size, c:c + size]
        if not m.any():
            raise ValueError(f"{tag}: no valid pixel")
        try:
            nk, vals = _one_window(g[r:r + size, c:c + size], m, resolved, entries, prefix)
        except ValueError as exc:
            raise ValueError(f"{tag}: {exc}") from None
        if names is None:
            names = nk
        elif nk != names:
            raise ValueError(f"{tag}: the features' names differ from those of sub-image 0")
        rows.append(vals)
    if names is None:
        raise ValueError(f"{where}: no sub-image given")
    return names, np.asarray(rows, dtype=np.float64)

