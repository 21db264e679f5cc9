"""Recognition: standardisation, sequential forward selection, 1-NN, tilt estimation.

Thesis §5.3.2 and §6.4 (docs/DESIGN.md §7):

* **References** are the feature vectors of the (virtual) database, one per
  texture and reference tilt; each carries a class label and a tilt.
* **Standardisation** (:class:`Standardiser`) is fitted on the references only
  and then applied to references, training and test vectors alike.
* **Sequential forward selection** (:func:`sequential_forward_selection`) selects among
  the columns it is given — the union of the chosen feature families
  (:func:`pbrtex.features.family_features`) — and uses
  as criterion the error of the 1-NN classifier when a separate *training*
  set (virtual sub-images) is classified against the references with the
  selected features.
* **1-NN** (:func:`nearest_neighbour`, Euclidean): the nearest reference gives
  the class *and* the tilt estimate (±45° with 4 reference tilts).
* **Appendix A** (:func:`predict_tilt`, :func:`classify_texture_and_tilt`):
  per texture a model of feature vectors at known tilts (e.g. every 30°);
  nearest model vector, second neighbour among its two adjacent tilts,
  per-feature linear interpolation, average.

Tilts are radians everywhere here.  Ties are broken deterministically: the
nearest reference is the one with the lowest index among equals; SFS picks
the lowest feature index among equally good candidates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.distance import cdist

from pbrtex.conventions import tilt_difference

__all__ = [
    "Standardiser",
    "STANDARDISATIONS",
    "nearest_reference",
    "nearest_neighbour",
    "nearest_reference_tilt",
    "SelectionResult",
    "sequential_forward_selection",
    "Recognition",
    "recognise",
    "predict_tilt",
    "classify_texture_and_tilt",
]


# ----------------------------------------------------------------- validation

def _matrix(X: ArrayLike, name: str, n_features: int | None = None) -> NDArray[np.float64]:
    a = np.asarray(X, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"{name}: expected a 2-D (n_samples, n_features) array, got shape {a.shape}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{name}: empty set of shape {a.shape}")
    if n_features is not None and a.shape[1] != n_features:
        raise ValueError(f"{name}: has {a.shape[1]} features, expected {n_features}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values (NaN/inf)")
    return a


def _vector(v: ArrayLike, name: str, n: int, *, float_: bool = False) -> NDArray:
    a = np.asarray(v, dtype=np.float64) if float_ else np.asarray(v)
    if a.ndim != 1 or a.shape[0] != n:
        raise ValueError(f"{name}: expected shape ({n},), got {a.shape}")
    if float_ and not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains non-finite values")
    return a


def _py(v):
    """A numpy scalar as a plain Python value (for readable messages)."""
    return v.item() if isinstance(v, np.generic) else v


def _check_classes(ref_labels: NDArray, classes: ArrayLike | None) -> None:
    if classes is None:
        return
    present = set(np.unique(ref_labels).tolist())
    for c in np.asarray(classes).tolist():
        if c not in present:
            raise ValueError(f"class {c!r} has no references")


# -------------------------------------------------------------- standardiser

@dataclass(frozen=True)
class Standardiser:
    """Per-feature affine standardisation ``(X − mean) / scale``.

    Fit it on the references only (:meth:`fit`) and transform every set with
    it.  A feature that is constant over the references gets ``scale = 1``
    (as scikit-learn's ``StandardScaler``), so it stays finite.

    Attributes
    ----------
    mean, scale : ndarray, shape ``(n_features,)``
        Reference mean and (population) standard deviation.
    """

    mean: NDArray[np.float64]
    scale: NDArray[np.float64]

    @classmethod
    def fit(cls, ref_X: ArrayLike, method: str = "zscore") -> "Standardiser":
        """Fit on reference vectors ``ref_X`` of shape ``(n_ref, n_features)``.

        ``method`` (a key of :data:`STANDARDISATIONS`): ``"zscore"`` (the default: reference mean and
        population standard deviation), ``"minmax"`` (reference minimum and range: the references span
        [0, 1] per feature) or ``"none"`` (mean 0, scale 1: the raw features, whose scales differ by
        orders of magnitude — GLCM contrast against energy).  A zero scale becomes 1.
        """
        X = _matrix(ref_X, "ref_X")
        if method not in STANDARDISATIONS:
            raise ValueError(f"method: unknown standardisation {method!r}; known: {', '.join(STANDARDISATIONS)}")
        centre, scale = STANDARDISATIONS[method](X)
        return cls(mean=centre, scale=np.where(scale > 0, scale, 1.0))

    def transform(self, X: ArrayLike) -> NDArray[np.float64]:
        """Standardise ``X`` of shape ``(n, n_features)`` with the reference statistics."""
        a = _matrix(X, "X", len(self.mean))
        return (a - self.mean) / self.scale


#: Standardisations of :meth:`Standardiser.fit`: name -> (centre, scale) of the reference matrix.
STANDARDISATIONS: dict[str, Any] = {
    "zscore": lambda X: (X.mean(axis=0), X.std(axis=0)),
    "minmax": lambda X: (X.min(axis=0), X.max(axis=0) - X.min(axis=0)),
    "none": lambda X: (np.zeros(X.shape[1]), np.ones(X.shape[1])),
}


# ------------------------------------------------------------------------ 1-NN

def nearest_reference(ref_X: ArrayLike, test_X: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Index of, and Euclidean distance to, the nearest reference of each test vector.

    Parameters
    ----------
    ref_X : array_like, shape ``(n_ref, n_features)``
    test_X : array_like, shape ``(n_test, n_features)``

    Returns
    -------
    index : ndarray of intp, shape ``(n_test,)``
        Lowest index among equally near references.
    distance : ndarray of float64, shape ``(n_test,)``
    """
    R = _matrix(ref_X, "ref_X")
    T = _matrix(test_X, "test_X", R.shape[1])
    d2 = cdist(T, R, "sqeuclidean")
    idx = np.argmin(d2, axis=1)
    return idx, np.sqrt(d2[np.arange(len(T)), idx])


def nearest_neighbour(ref_X: ArrayLike, ref_labels: ArrayLike, ref_tilts: ArrayLike | None,
                      test_X: ArrayLike, *, classes: ArrayLike | None = None
                      ) -> tuple[NDArray, NDArray[np.float64] | None, NDArray[np.float64]]:
    """1-NN (Euclidean) classification; the nearest reference's tilt is the tilt estimate.

    Parameters
    ----------
    ref_X : array_like, shape ``(n_ref, n_features)``
        Reference (database) vectors, already standardised / feature-selected.
    ref_labels : array_like, shape ``(n_ref,)``
        Class of each reference (any hashable values).
    ref_tilts : array_like, shape ``(n_ref,)``, or None
        Light tilt of each reference, radians.
    test_X : array_like, shape ``(n_test, n_features)``
    classes : array_like, optional
        All classes of the problem; each must have at least one reference.

    Returns
    -------
    labels : ndarray, shape ``(n_test,)``
    tilts : ndarray of float64, shape ``(n_test,)``, or None when ``ref_tilts`` is None
    distances : ndarray of float64, shape ``(n_test,)``
        Euclidean distance to the nearest reference.
    """
    R = _matrix(ref_X, "ref_X")
    labels = _vector(ref_labels, "ref_labels", len(R))
    tilts = None if ref_tilts is None else _vector(ref_tilts, "ref_tilts", len(R), float_=True)
    _check_classes(labels, classes)
    idx, dist = nearest_reference(R, test_X)
    return labels[idx], (None if tilts is None else tilts[idx]), dist


def nearest_reference_tilt(tilts: ArrayLike, ref_tilts: ArrayLike) -> NDArray[np.float64]:
    """The reference tilt nearest (circularly) to each tilt, radians.

    A 1-NN tilt estimate counts as correct (thesis Tables 6.7/6.8,
    "illuminant") when it equals ``nearest_reference_tilt(true_tilt,
    reference_tilts)``.  Ties go to the first of ``ref_tilts``.
    """
    t = np.asarray(tilts, dtype=np.float64)
    r = np.asarray(ref_tilts, dtype=np.float64).ravel()
    if r.size == 0:
        raise ValueError("ref_tilts: empty")
    k = np.argmin(tilt_difference(t[..., None], r), axis=-1)
    return r[k]


# ------------------------------------------------------------------------- SFS

@dataclass(frozen=True)
class SelectionResult:
    """Outcome of :func:`sequential_forward_selection`.

    Attributes
    ----------
    selected : tuple of int
        Feature (column) indices in the order they were added.
    errors : ndarray of float64, shape ``(len(selected),)``
        ``errors[k]`` = 1-NN error rate (in ``[0, 1]``) of the training set
        against the references using ``selected[:k + 1]``.
    """

    selected: tuple[int, ...]
    errors: NDArray[np.float64]

    @property
    def error(self) -> float:
        """Training error with all selected features."""
        return float(self.errors[-1])


def sequential_forward_selection(ref_X: ArrayLike, ref_y: ArrayLike, train_X: ArrayLike,
                                 train_y: ArrayLike, *, max_features: int | None = None,
                                 tol: float = 0.0, chunk_elements: int = 1 << 22) -> SelectionResult:
    """Sequential forward selection with the 1-NN training error as criterion.

    Starting from no feature, each step adds the feature that minimises the
    error rate of classifying ``train_X`` by its nearest neighbour (Euclidean)
    among ``ref_X``, using the selected features plus the candidate (thesis
    §5.3.2, §6.4.1: references = virtual database, training set = virtual
    sub-images).  The first feature is always taken; afterwards a feature is
    added only if it lowers the error by more than ``tol``, so with the
    default ``tol = 0`` the search stops as soon as the error no longer
    strictly decreases (in particular once it is 0).  Ties: the lowest
    feature index among equally good candidates; the lowest reference index
    among equally near references.  Deterministic.

    Why not scikit-learn / mlxtend: ``sklearn.feature_selection.
    SequentialFeatureSelector`` can express the reference/training split (as
    ``cv=[(ref_idx, train_idx)]`` on the stacked sets with a 1-NN estimator;
    the tests use it as a cross-check) but it returns no error curve, needs
    ``tol > 0`` and refits a ``KNeighborsClassifier`` per candidate and step
    (about 20× slower at thesis scale: 100 references, 600 training vectors,
    240 features, measured with 3 features selected); mlxtend is not a
    dependency.  This implementation is
    vectorised: the squared distances ``D`` (n_train × n_ref) of the selected
    features are kept, and each candidate ``f`` is scored on
    ``D + (x_f − r_f)²`` for all candidates at once (in chunks of about
    ``chunk_elements`` numbers).

    Parameters
    ----------
    ref_X : array_like, shape ``(n_ref, n_features)``
        Reference vectors (standardised with statistics of the references).
    ref_y : array_like, shape ``(n_ref,)``
        Reference classes.
    train_X : array_like, shape ``(n_train, n_features)``
        Training vectors, same features and standardisation.
    train_y : array_like, shape ``(n_train,)``
        Training classes; each must have references.
    max_features : int, optional
        Most features to select (default: all).
    tol : float
        Least decrease of the error rate for a feature to be added (after the
        first).  ``-inf`` selects exactly ``max_features`` features.
    chunk_elements : int
        Work-array size bound (numbers per chunk).

    Returns
    -------
    SelectionResult

    Raises
    ------
    ValueError
        Empty sets, mismatched shapes, non-finite values, a training class
        with no references, ``max_features < 1``.
    """
    R = _matrix(ref_X, "ref_X")
    T = _matrix(train_X, "train_X", R.shape[1])
    ry = _vector(ref_y, "ref_y", len(R))
    ty = _vector(train_y, "train_y", len(T))
    n_features = R.shape[1]
    if max_features is None:
        max_features = n_features
    if max_features < 1:
        raise ValueError(f"max_features: must be >= 1, got {max_features}")
    if np.isnan(tol):
        raise ValueError("tol: NaN")
    classes, rc = np.unique(ry, return_inverse=True)
    pos = np.searchsorted(classes, ty)
    pos = np.minimum(pos, len(classes) - 1)
    missing = classes[pos] != ty
    if missing.any():
        raise ValueError(f"train_y: class {_py(ty[missing][0])!r} of the training set has no references")
    tc = pos

    n_ref, n_train = len(R), len(T)
    D = np.zeros((n_train, n_ref))
    remaining = np.arange(n_features)
    selected: list[int] = []
    errors: list[float] = []
    best = np.inf  # error count of the current subset
    per_chunk = max(1, int(chunk_elements) // (n_train * n_ref))
    while remaining.size and len(selected) < max_features:
        counts = np.empty(remaining.size, dtype=np.int64)
        for s in range(0, remaining.size, per_chunk):
            c = remaining[s:s + per_chunk]
            cand = T[:, c].T[:, :, None] - R[:, c].T[:, None, :]  # (nc, n_train, n_ref)
            np.multiply(cand, cand, out=cand)
            cand += D
            nn = np.argmin(cand, axis=2)
            counts[s:s + len(c)] = np.count_nonzero(rc[nn] != tc[None, :], axis=1)
        k = int(np.argmin(counts))
        if selected and not counts[k] < best - tol * n_train:
            break
        f = int(remaining[k])
        selected.append(f)
        best = int(counts[k])
        errors.append(best / n_train)
        D += (T[:, f, None] - R[None, :, f]) ** 2
        remaining = np.delete(remaining, k)
        if best == 0 and tol >= 0:
            break
    return SelectionResult(selected=tuple(selected), errors=np.asarray(errors))


class Recognition(NamedTuple):
    """Output of :func:`recognise`."""

    labels: NDArray
    tilts: NDArray[np.float64] | None
    distances: NDArray[np.float64]
    selection: SelectionResult
    standardiser: Standardiser
    dropped: tuple[int, ...] = ()


def recognise(ref_X: ArrayLike, ref_labels: ArrayLike, ref_tilts: ArrayLike | None,
              train_X: ArrayLike, train_labels: ArrayLike, test_X: ArrayLike, *,
              max_features: int | None = None, tol: float = 0.0,
              drop_nonfinite: bool = False, standardise: str = "zscore") -> Recognition:
    """The thesis recognition chain (§6.4): standardise, select, classify.

    Standardisation (``standardise``, :meth:`Standardiser.fit`) fitted on ``ref_X`` only; SFS on (references, training
    set); 1-NN of ``test_X`` against the references on the selected features.
    Shapes as in :func:`sequential_forward_selection` and
    :func:`nearest_neighbour`; every training class must have references.

    With ``drop_nonfinite=True`` a feature (column) that is NaN or infinite in
    any vector of the three sets — a co-occurrence offset with no valid pixel
    pair in some window, :func:`pbrtex.features.cooccurrence_features` with
    ``empty="nan"``, or any feature-family value undefined on a window
    (:func:`pbrtex.features.family_features`: a Gabor frequency whose filter
    does not fit, say) — is left out before standardisation, so that every
    vector is compared on the same features; ``Recognition.dropped`` lists
    those columns, ``selection.selected`` indexes the original columns and
    ``standardiser`` covers the kept columns only.  Without it non-finite
    values raise ``ValueError``.
    """
    dropped: tuple[int, ...] = ()
    keep = None
    if drop_nonfinite:
        sets = [np.asarray(a, dtype=np.float64) for a in (ref_X, train_X, test_X)]
        if all(a.ndim == 2 and a.shape[1] == sets[0].shape[1] for a in sets):
            ok = np.logical_and.reduce([np.isfinite(a).all(axis=0) for a in sets])
            if not ok.any():
                raise ValueError("no feature is finite in every reference, training and test vector")
            if not ok.all():
                keep = np.flatnonzero(ok)
                dropped = tuple(int(i) for i in np.flatnonzero(~ok))
                ref_X, train_X, test_X = (a[:, keep] for a in sets)
    st = Standardiser.fit(ref_X, standardise)
    R = st.transform(ref_X)
    sel = sequential_forward_selection(R, ref_labels, st.transform(train_X), train_labels,
                                       max_features=max_features, tol=tol)
    cols = list(sel.selected)
    labels, tilts, dist = nearest_neighbour(R[:, cols], ref_labels, ref_tilts,
                                            st.transform(test_X)[:, cols])
    if keep is not None:
        sel = SelectionResult(selected=tuple(int(keep[i]) for i in cols), errors=sel.errors)
    return Recognition(labels, tilts, dist, sel, st, dropped)


# ---------------------------------------------------------------- appendix A

def _tilt_model(ref_features: ArrayLike, ref_tilts: ArrayLike,
                name: str = "ref_features") -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    Fm = _matrix(ref_features, name)
    t = np.mod(_vector(ref_tilts, "ref_tilts", len(Fm), float_=True), 2 * np.pi)
    if len(t) < 3:
        raise ValueError(f"ref_tilts: a tilt model needs >= 3 reference tilts, got {len(t)}")
    order = np.argsort(t, kind="stable")
    t, Fm = t[order], Fm[order]
    gaps = np.diff(np.concatenate([t, [t[0] + 2 * np.pi]]))
    if np.any(gaps < 1e-9):
        raise ValueError(f"ref_tilts: duplicate tilts (mod 2π) in {np.degrees(t).round(3).tolist()} deg")
    return Fm, t


def _predict_tilt_sorted(Fm: NDArray[np.float64], T: NDArray[np.float64], X: NDArray[np.float64],
                         flat_tol: float, clip: bool) -> NDArray[np.float64]:
    n_t = len(T)
    rows = np.arange(len(X))
    d2 = cdist(X, Fm, "sqeuclidean")
    k1 = np.argmin(d2, axis=1)
    left, right = (k1 - 1) % n_t, (k1 + 1) % n_t
    k2 = np.where(d2[rows, right] < d2[rows, left], right, left)
    dt = np.mod(T[k2] - T[k1] + np.pi, 2 * np.pi) - np.pi  # signed step, ±(tilt spacing)
    slope = Fm[k2] - Fm[k1]  # (n, F): feature change over the interval
    ptp = np.ptp(Fm, axis=0)
    use = np.abs(slope) > flat_tol * ptp
    frac = (X - Fm[k1]) / np.where(use, slope, 1.0)
    if clip:
        frac = np.clip(frac, 0.0, 1.0)
    n_use = use.sum(axis=1)
    mean = np.where(n_use > 0, np.where(use, frac, 0.0).sum(axis=1) / np.maximum(n_use, 1), 0.0)
    return np.mod(T[k1] + mean * dt, 2 * np.pi)


def predict_tilt(ref_features: ArrayLike, ref_tilts: ArrayLike, x: ArrayLike, *,
                 flat_tol: float = 0.05, clip: bool = True) -> float | NDArray[np.float64]:
    """Appendix A tilt estimate of one texture's test vector(s) from its tilt model.

    1. Nearest model vector (Euclidean): tilt ``t1``.
    2. Second neighbour: the nearer of the two model vectors at the adjacent
       reference tilts (``t1 ± 30°`` for a 30° model; tie → the preceding
       tilt): ``t2``.
    3. Per feature ``f``: linear interpolation ``t1 + (x_f − F1_f)/(F2_f −
       F1_f) · (t2 − t1)``; features whose change over the interval
       ``|F2_f − F1_f|`` is at most ``flat_tol`` × their peak-to-peak range
       over the model are skipped (near-flat slopes); with ``clip`` each
       estimate is clipped to the interval ``[t1, t2]``.
    4. The estimate is the average of the per-feature estimates (``t1`` when
       every feature is skipped).

    Parameters
    ----------
    ref_features : array_like, shape ``(n_tilts, n_features)``
        The texture's model: feature vectors at the reference tilts.
    ref_tilts : array_like, shape ``(n_tilts,)``
        Reference tilts, radians, distinct modulo 2π, at least 3 (any order).
    x : array_like, shape ``(n_features,)`` or ``(n, n_features)``
        Test feature vector(s).
    flat_tol : float
        Relative slope threshold, ``>= 0``.
    clip : bool
        Clip per-feature estimates to the interval (thesis: "the exact tilt
        angle is found in the current interval").

    Returns
    -------
    float or ndarray of shape ``(n,)``
        Tilt in ``[0, 2π)``, radians.
    """
    Fm, T = _tilt_model(ref_features, ref_tilts)
    xa = np.asarray(x, dtype=np.float64)
    single = xa.ndim == 1
    X = _matrix(xa[None] if single else xa, "x", Fm.shape[1])
    if not (np.isfinite(flat_tol) and flat_tol >= 0):
        raise ValueError(f"flat_tol: must be a finite number >= 0, got {flat_tol}")
    out = _predict_tilt_sorted(Fm, T, X, float(flat_tol), clip)
    return float(out[0]) if single else out


def classify_texture_and_tilt(ref_X: ArrayLike, ref_labels: ArrayLike, ref_tilts: ArrayLike,
                              test_X: ArrayLike, *, flat_tol: float = 0.05, clip: bool = True,
                              classes: ArrayLike | None = None
                              ) -> tuple[NDArray, NDArray[np.float64], NDArray[np.float64]]:
    """Appendix A.4.2: texture by 1-NN over all tilt models, tilt by :func:`predict_tilt`.

    Parameters
    ----------
    ref_X : array_like, shape ``(n_ref, n_features)``
        Model vectors of all textures (e.g. 15 textures × 12 tilts × 8
        directional contrasts).
    ref_labels : array_like, shape ``(n_ref,)``
        Texture of each model vector; each texture needs >= 3 distinct tilts.
    ref_tilts : array_like, shape ``(n_ref,)``
        Tilt of each model vector, radians.
    test_X : array_like, shape ``(n_test, n_features)``
    flat_tol, clip
        As in :func:`predict_tilt`.
    classes : array_like, optional
        All classes; each must have references.

    Returns
    -------
    labels : ndarray, shape ``(n_test,)``
        Texture of the nearest model vector.
    tilts : ndarray of float64, shape ``(n_test,)``
        Tilt predicted with the model of that texture, radians in ``[0, 2π)``.
    distances : ndarray of float64, shape ``(n_test,)``
        Distance to the nearest model vector.
    """
    R = _matrix(ref_X, "ref_X")
    labels = _vector(ref_labels, "ref_labels", len(R))
    tilts = _vector(ref_tilts, "ref_tilts", len(R), float_=True)
    _check_classes(labels, classes)
    if not (np.isfinite(flat_tol) and flat_tol >= 0):
        raise ValueError(f"flat_tol: must be a finite number >= 0, got {flat_tol}")
    models = {}
    for c in np.unique(labels):
        rows = labels == c
        try:
            models[c] = _tilt_model(R[rows], tilts[rows])
        except ValueError as exc:
            raise ValueError(f"class {_py(c)!r}: {exc}") from None
    idx, dist = nearest_reference(R, test_X)
    T = _matrix(test_X, "test_X", R.shape[1])
    pred = labels[idx]
    out = np.empty(len(T))
    for c, (Fm, Tt) in models.items():
        rows = pred == c
        if rows.any():
            out[rows] = _predict_tilt_sorted(Fm, Tt, T[rows], float(flat_tol), clip)
    return pred, out, dist
