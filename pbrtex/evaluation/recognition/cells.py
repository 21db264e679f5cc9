"""Per-cell references of the recognition protocol (``reference_features`` ``"same_cell"`` and
``"disjoint"``; the tilt study's protocol variants, project issue 21).

The thesis' references are whole texture images and its tests sub-images of other images of the same
physical patch; how much of its tilt rate comes from that shared patch (a fingerprint) is what these
modes measure: each test sub-image is answered against its own grid cell of the reference images
(``same_cell``: the same patch under the reference lights) or against the mean of the other cells
(``disjoint``: no shared patch).  Standardisation and feature selection are those of the mean
references (:func:`pbrtex.classify.recognise`); only the 1-NN uses the per-cell references.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ... import classify

__all__ = ["CELL_REFERENCES", "in_test_view", "per_cell_nearest"]


#: Per-cell references (``reference_features``): the cells ``(n_cells, F)`` of a reference image and a
#: test's cell -> its reference vector ``(F,)``.
CELL_REFERENCES: dict[str, Callable[[NDArray[np.float64], int], NDArray[np.float64]]] = {
    "same_cell": lambda C, k: C[k],
    "disjoint": lambda C, k: np.delete(C, k, axis=0).mean(axis=0),
}


def in_test_view(src: tuple, far: str) -> bool:
    """Whether an image source shows the test images' view at ``far`` (its grid cells are theirs)."""
    return (src[0] in ("captured", "relit") and src[2] == far) or (len(src) == 4 and src[2] == src[3] == far)


def per_cell_nearest(rec: classify.Recognition, cell_refs: Sequence[NDArray[np.float64]], ref_lab: NDArray,
                     ref_tilts: NDArray[np.float64], test_X: NDArray[np.float64], cells: NDArray[np.int64],
                     pick: Callable[[NDArray[np.float64], int], NDArray[np.float64]]) -> tuple[NDArray, NDArray]:
    """1-NN of each test sub-image against its cell's references, on the standardisation and the
    features ``rec`` selected (with the mean references).

    Parameters
    ----------
    rec : pbrtex.classify.Recognition
        The recognition with the mean references (its standardiser, selection, dropped columns).
    cell_refs : sequence of ndarray, shape (n_cells, F)
        Per reference (in ``ref_lab`` order) the feature vectors of its image's grid cells.
    ref_lab, ref_tilts : ndarray, shape (n_ref,)
        Labels and tilts (radians) of the references.
    test_X : ndarray, shape (n_test, F)
    cells : ndarray of int, shape (n_test,)
        Grid cell of each test sub-image (an index into every ``cell_refs`` entry).
    pick : callable
        ``pick(cells (n_cells, F), k) -> (F,)``: a :data:`CELL_REFERENCES` entry.

    Returns
    -------
    labels : ndarray of object, shape (n_test,)
    tilts : ndarray of float64, shape (n_test,)
        The nearest reference's label and tilt (radians).
    """
    kept = np.setdiff1d(np.arange(test_X.shape[1]), rec.dropped)
    pos = {int(i): j for j, i in enumerate(kept)}
    cols = [pos[int(i)] for i in rec.selection.selected]
    labels, tilts = np.empty(len(test_X), dtype=object), np.empty(len(test_X))
    for k in np.unique(cells):
        rows = cells == k
        R = rec.standardiser.transform(np.stack([pick(C, int(k)) for C in cell_refs])[:, kept])[:, cols]
        lab, tl, _ = classify.nearest_neighbour(R, ref_lab, ref_tilts,
                                                rec.standardiser.transform(test_X[rows][:, kept])[:, cols])
        labels[rows], tilts[rows] = lab, tl
    return labels, tilts
