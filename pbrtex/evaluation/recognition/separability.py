"""How separable the textures are in a recognition case's feature space (issue 20's diagnosis).

Two measures per texture, both in the space the 1-NN decides in (the standardised, SFS-selected
features of :func:`pbrtex.classify.recognise`):

* the **1-NN margin** of each test vector ``x`` of texture ``a``: ``min_{r ∉ a} |x − r| − min_{r ∈ a} |x − r|``
  over the references ``r`` (positive: the 1-NN names ``a``; its size: how far the nearest wrong
  reference is beyond the right one), summarised per texture by its median and the share > 0;
* the **Fisher ratio** of texture ``a`` against every other texture ``b`` on the test vectors,
  ``J(a, b) = |μ_a − μ_b|² / (σ²_a + σ²_b)`` with ``σ²`` the mean squared distance of a class's
  vectors to their mean; per texture the smallest (the most confusable texture) and which it is.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.distance import cdist

__all__ = ["SEPARABILITY_COLUMNS", "nn_margins", "fisher_ratios", "separability_table"]

#: Columns of :func:`separability_table`.
SEPARABILITY_COLUMNS = ["texture", "n_test", "margin_median", "margin_positive", "nearest_texture",
                        "fisher_nearest"]


def nn_margins(ref_X: ArrayLike, ref_labels: ArrayLike, test_X: ArrayLike,
               test_labels: ArrayLike) -> NDArray[np.float64]:
    """1-NN margin of each test vector (module docstring).

    Parameters
    ----------
    ref_X : array_like, shape ``(n_ref, n_features)``
    ref_labels : array_like, shape ``(n_ref,)``
    test_X : array_like, shape ``(n_test, n_features)``
    test_labels : array_like, shape ``(n_test,)``
        The true class of each test vector; every one must have references, and some other class too.

    Returns
    -------
    ndarray, shape ``(n_test,)``
        Distance to the nearest reference of another class minus distance to the nearest of its own
        (feature units).

    Raises
    ------
    ValueError
        A test class without references, or no reference of another class.
    """
    R, T = np.asarray(ref_X, dtype=np.float64), np.asarray(test_X, dtype=np.float64)
    ry, ty = np.asarray(ref_labels, dtype=object), np.asarray(test_labels, dtype=object)
    if R.ndim != 2 or T.ndim != 2 or R.shape[1] != T.shape[1] or len(ry) != len(R) or len(ty) != len(T):
        raise ValueError(f"shapes: ref_X {R.shape}, ref_labels {ry.shape}, test_X {T.shape}, test_labels {ty.shape}")
    missing = sorted(set(ty.tolist()) - set(ry.tolist()))
    if missing:
        raise ValueError(f"test classes without references: {missing}")
    if len(set(ry.tolist())) < 2:
        raise ValueError("a margin needs references of at least two classes")
    D = cdist(T, R)
    own = ty[:, None] == ry[None, :]
    return np.where(~own, D, np.inf).min(axis=1) - np.where(own, D, np.inf).min(axis=1)


def fisher_ratios(X: ArrayLike, labels: ArrayLike) -> tuple[list, NDArray[np.float64]]:
    """Pairwise Fisher ratios ``J(a, b)`` of the classes of ``X`` (module docstring).

    Parameters
    ----------
    X : array_like, shape ``(n, n_features)``
    labels : array_like, shape ``(n,)``

    Returns
    -------
    (list, ndarray)
        The classes (sorted) and ``J`` of shape ``(n_classes, n_classes)``, symmetric, ``inf`` on the
        diagonal; ``inf`` also where both classes have zero spread and different means, NaN where they
        coincide.
    """
    A = np.asarray(X, dtype=np.float64)
    y = np.asarray(labels, dtype=object)
    classes = sorted(set(y.tolist()))
    mu = np.stack([A[y == c].mean(axis=0) for c in classes])
    var = np.array([((A[y == c] - m) ** 2).sum(axis=1).mean() for c, m in zip(classes, mu)])
    num = cdist(mu, mu, "sqeuclidean")
    den = var[:, None] + var[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        J = num / den
    np.fill_diagonal(J, np.inf)
    return classes, J


def separability_table(ref_X: ArrayLike, ref_labels: ArrayLike, test_X: ArrayLike,
                       test_labels: ArrayLike) -> pd.DataFrame:
    """Per texture: test count, median 1-NN margin, % of positive margins, most confusable texture and
    its Fisher ratio (columns :data:`SEPARABILITY_COLUMNS`, one row per test class, sorted).  With
    references of one class only, nothing is separated: the margins are NaN and no texture is named."""
    ty = np.asarray(test_labels, dtype=object)
    if len(set(np.asarray(ref_labels, dtype=object).tolist())) < 2:
        m = np.full(len(ty), np.nan)
    else:
        m = nn_margins(ref_X, ref_labels, test_X, test_labels)
    classes, J = fisher_ratios(test_X, ty)
    rows = []
    for i, c in enumerate(classes):
        sel = ty == c
        j = int(np.nanargmin(np.where(np.isnan(J[i]), np.inf, J[i]))) if len(classes) > 1 else i
        rows.append({"texture": c, "n_test": int(sel.sum()), "margin_median": float(np.median(m[sel])),
                     "margin_positive": float(100.0 * np.mean(m[sel] > 0)),
                     "nearest_texture": classes[j] if j != i else "", "fisher_nearest": float(J[i, j])})
    return pd.DataFrame(rows, columns=SEPARABILITY_COLUMNS)
