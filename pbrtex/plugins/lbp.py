"""Feature family ``lbp``: rotation-invariant uniform local binary patterns at several radii.

For each radius ``R`` (pixels) with ``P`` sampling points (default ``P = 8 R``) the code of a
pixel is scikit-image's ``local_binary_pattern(image, P, R, method="uniform")``: the ``P``
neighbours on the circle of radius ``R`` (bilinearly interpolated) are thresholded at the
centre's value (1 where the neighbour is ≥ the centre); a *uniform* pattern (at most two 0/1
transitions around the circle) is coded by its number of 1 bits, ``0 … P``, and every other
pattern by ``P + 1`` (Ojala, Pietikäinen & Mäenpää 2002, LBP^{riu2}_{P,R}).  The features are
the normalised histograms of these ``P + 2`` codes over the counted pixels of the image.

Masking: a pixel is *counted* only if it and every pixel that its code reads — for each
sampling point, the pixels its bilinear interpolation uses: the floor and ceiling of the
point's offset, rounded to 5 decimals as scikit-image does — are inside the image and valid
(:func:`counted`).  For ``P = 8 R`` that read set is the whole 3 × 3 square at R = 1, the whole
5 × 5 square at R = 2 and, at R = 3, the 7 × 7 square less the 8 pixels next to the centre
(never read); so changing an invalid pixel never changes a feature.  Histograms sum to 1 over the counted pixels;
with no counted pixel every bin of that radius is NaN.

The image is quantised to ``levels`` grey levels first (:func:`pbrtex.features.quantise`; 256
like the thesis' 8-bit images; ``levels=None`` keeps the float grey values): interpolated
neighbours equal to the centre in exact arithmetic are then decided by floating-point rounding
in scikit-image, which can move a pixel between bins on images with many such ties.

Features, per radius in the given order: ``r{R}p{P}_u{k}`` for ``k = 0 … P`` (uniform codes)
and ``r{R}p{P}_nonuniform``, e.g. ``"r1p8_u0"`` … ``"r1p8_u8"``, ``"r1p8_nonuniform"``.

References
----------
T. Ojala, M. Pietikäinen and T. Mäenpää, "Multiresolution gray-scale and rotation invariant
texture classification with local binary patterns", *IEEE Trans. Pattern Analysis and Machine
Intelligence* 24(7):971–987, 2002, doi:10.1109/TPAMI.2002.1017623.
"""

from __future__ import annotations

import warnings
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import features
from ..registry import register_features

__all__ = ["read_offsets", "counted", "lbp_features"]


def _settings(radii: Sequence[float], points: Sequence[int] | None,
              levels: int | None) -> list[tuple[float, int]]:
    r = np.atleast_1d(np.asarray(radii, dtype=np.float64))
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError(f"radii: expected a non-empty sequence of radii > 0 px, got {radii!r}")
    if len(set(r.tolist())) < r.size:
        raise ValueError(f"radii: repeated radius in {r.tolist()}")
    if points is None:
        p = [max(1, int(round(8 * x))) for x in r]
    else:
        p = list(np.atleast_1d(points))
        if len(p) != r.size or not all(isinstance(x, (int, np.integer)) and not isinstance(x, bool) and 1 <= x <= 64
                                       for x in p):
            raise ValueError(f"points: expected one integer in [1, 64] per radius {r.tolist()}, got {points!r}")
    if levels is not None and (isinstance(levels, bool) or not isinstance(levels, (int, np.integer))
                               or not 2 <= levels <= 65536):
        raise ValueError(f"levels: expected None or an integer in [2, 65536], got {levels!r}")
    return [(float(x), int(n)) for x, n in zip(r, p)]


def read_offsets(radius: float, points: int) -> NDArray[np.int64]:
    """The pixels a code at radius ``radius`` with ``points`` samples reads, as offsets.

    Returns
    -------
    ndarray of int64, shape ``(M, 2)``
        Distinct ``(Δrow, Δcol)``, the centre ``(0, 0)`` first: for each sampling point at
        ``(−R sin φ, R cos φ)``, ``φ = 2π p / P``, rounded to 5 decimals, the floor and the
        ceiling of each coordinate (the pixels of its bilinear interpolation).
    """
    phi = 2 * np.pi * np.arange(points) / points
    rr = np.round(-radius * np.sin(phi), 5)
    cc = np.round(radius * np.cos(phi), 5)
    out = {(0, 0)}
    for a, b in zip(rr, cc):
        for i in {int(np.floor(a)), int(np.ceil(a))}:
            for j in {int(np.floor(b)), int(np.ceil(b))}:
                out.add((i, j))
    return np.array([(0, 0)] + sorted(out - {(0, 0)}), dtype=np.int64)


def counted(valid: ArrayLike, radius: float, points: int) -> NDArray[np.bool_]:
    """Pixels whose code at ``(radius, points)`` reads only valid pixels inside the image.

    Parameters
    ----------
    valid : array_like of bool, shape ``(h, w)``

    Returns
    -------
    ndarray of bool, shape ``(h, w)``
        True where the pixel and every pixel at its :func:`read_offsets` are inside the image
        and valid.
    """
    v = np.asarray(valid, dtype=bool)
    h, w = v.shape
    out = v.copy()
    for dr, dc in read_offsets(radius, points):
        shifted = np.zeros_like(v)
        r0, r1 = max(0, -dr), min(h, h - dr)
        c0, c1 = max(0, -dc), min(w, w - dc)
        if r0 < r1 and c0 < c1:
            shifted[r0:r1, c0:c1] = v[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
        out &= shifted
    return out


def _names(settings: list[tuple[float, int]]) -> list[str]:
    return [f"r{r:g}p{p}_{k}" for r, p in settings for k in [f"u{i}" for i in range(p + 1)] + ["nonuniform"]]


def lbp_features(image: ArrayLike, valid: ArrayLike | None, *, radii: Sequence[float] = (1, 2, 3),
                 points: Sequence[int] | None = None, levels: int | None = 256) -> dict[str, float]:
    """Masked rotation-invariant uniform LBP histograms of a grey image (the ``lbp`` family).

    Parameters
    ----------
    image : array_like of float, shape ``(h, w)``
        Grey values in ``[0, 1]`` on the valid pixels.
    valid : array_like of bool, shape ``(h, w)``, or None
        Valid pixels (``None``: the finite ones); non-finite pixels are invalid.
    radii : sequence of float
        Radii ``R`` in pixels (default 1, 2, 3).
    points : sequence of int or None
        Sampling points per radius; ``None``: ``P = 8 R``.
    levels : int or None
        Grey levels the image is quantised to first (:func:`pbrtex.features.quantise`);
        ``None``: the float values.

    Returns
    -------
    dict of str to float
        Module docstring's names → fraction of the counted pixels with that code, each radius'
        ``P + 2`` bins summing to 1; NaN for a radius with no counted pixel.
    """
    from skimage.feature import local_binary_pattern

    settings = _settings(radii, points, levels)
    img, ok = features.family_input(image, valid)
    x = features.quantise(img, levels, ok) if levels is not None else np.where(ok, img, 0.0)
    values: list[float] = []
    for r, p in settings:
        use = counted(ok, r, p)
        n = int(use.sum())
        if n == 0:
            values += [float("nan")] * (p + 2)
            continue
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*floating-point images.*")  # levels=None only
            codes = local_binary_pattern(x, p, r, method="uniform")
        hist = np.bincount(codes[use].astype(np.int64), minlength=p + 2)
        values += (hist / n).tolist()
    return dict(zip(_names(settings), values))


def _check(options: Mapping[str, Any]) -> None:
    _settings(options["radii"], options["points"], options["levels"])


register_features("lbp", lbp_features, options={"radii": [1, 2, 3], "points": None, "levels": 256}, check=_check,
                  description="rotation-invariant uniform LBP histograms, radii 1-3 px, P = 8R "
                              "(Ojala, Pietikäinen & Mäenpää 2002)")
