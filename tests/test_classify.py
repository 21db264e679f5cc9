import numpy as np
import pytest

from pbrtex import classify as C
from pbrtex.conventions import tilt_difference

RAD = np.radians


# -------------------------------------------------------------- standardiser

def test_standardiser_fitted_on_references_only():
    rng = np.random.default_rng(0)
    ref = rng.normal(3.0, 2.0, size=(50, 4))
    ref[:, 2] = 7.0  # constant feature: scale 1, stays finite
    st = C.Standardiser.fit(ref)
    z = st.transform(ref)
    np.testing.assert_allclose(z.mean(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(z.std(axis=0)[[0, 1, 3]], 1)
    assert st.scale[2] == 1 and np.all(z[:, 2] == 0)
    test = rng.normal(100.0, 1.0, size=(5, 4))
    np.testing.assert_allclose(st.transform(test), (test - ref.mean(0)) / st.scale)
    with pytest.raises(ValueError, match="features"):
        st.transform(test[:, :3])


def test_standardiser_minmax_and_none_hand_worked():
    ref = np.array([[0.0, 10.0, 5.0], [2.0, 30.0, 5.0], [1.0, 20.0, 5.0]])
    mm = C.Standardiser.fit(ref, "minmax")
    # per column: min 0 / 10 / 5, range 2 / 20 / 0 -> 1
    np.testing.assert_array_equal(mm.mean, [0.0, 10.0, 5.0])
    np.testing.assert_array_equal(mm.scale, [2.0, 20.0, 1.0])
    np.testing.assert_allclose(mm.transform([[1.0, 40.0, 6.0]]), [[0.5, 1.5, 1.0]])
    raw = C.Standardiser.fit(ref, "none")
    np.testing.assert_array_equal(raw.transform(ref), ref)
    with pytest.raises(ValueError, match="unknown standardisation 'rank'"):
        C.Standardiser.fit(ref, "rank")


def test_recognise_fits_the_chosen_standardisation_on_the_references():
    ref = np.array([[0.0, 0.0], [1.0, 100.0], [0.5, 20.0]])
    y = np.array(["a", "b", "c"], dtype=object)
    test = np.array([[0.1, 60.0]])
    mm = C.recognise(ref, y, None, ref, y, test, standardise="minmax")
    np.testing.assert_array_equal(mm.standardiser.scale, [1.0, 100.0])
    raw = C.recognise(ref, y, None, ref, y, test, standardise="none")
    np.testing.assert_array_equal(raw.standardiser.scale, [1.0, 1.0])


# ---------------------------------------------------------------------- 1-NN

def _clusters(rng, n_classes, n_per, n_features, spread=0.1, sep=10.0):
    centres = rng.normal(size=(n_classes, n_features)) * sep
    y = np.repeat(np.arange(n_classes), n_per)
    X = centres[y] + rng.normal(scale=spread, size=(len(y), n_features))
    return X, y


def test_nearest_neighbour_perfect_on_separable_data_and_tilt_of_nearest():
    rng = np.random.default_rng(1)
    ref, ry = _clusters(rng, 5, 4, 6)
    tilts = np.tile(RAD([10, 100, 190, 280]), 5)
    # test vectors: tiny perturbations of known references
    pick = rng.integers(0, len(ref), size=30)
    test = ref[pick] + rng.normal(scale=1e-3, size=(30, 6))
    labels, t, d = C.nearest_neighbour(ref, [f"T{c}" for c in ry], tilts, test)
    np.testing.assert_array_equal(labels, [f"T{c}" for c in ry[pick]])
    np.testing.assert_array_equal(t, tilts[pick])
    np.testing.assert_allclose(d, np.linalg.norm(test - ref[pick], axis=1))
    labels, t, _ = C.nearest_neighbour(ref, ry, None, test)
    assert t is None and np.all(labels == ry[pick])


def test_nearest_reference_tie_goes_to_lowest_index():
    ref = np.array([[1.0, 0.0], [-1.0, 0.0], [1.0, 0.0]])
    idx, d = C.nearest_reference(ref, [[0.0, 0.0], [1.0, 0.1]])
    np.testing.assert_array_equal(idx, [0, 0])
    np.testing.assert_allclose(d, [1.0, 0.1])


def test_nearest_reference_tilt():
    refs = RAD([10, 100, 190, 280])
    got = C.nearest_reference_tilt(RAD([0, 30, 60, 150, 330, 345]), refs)
    np.testing.assert_allclose(got, RAD([10, 10, 100, 190, 10, 10]))


def test_nearest_neighbour_bad_input():
    ref = np.zeros((4, 3))
    with pytest.raises(ValueError, match="no references"):
        C.nearest_neighbour(ref, [0, 0, 1, 1], None, ref, classes=[0, 1, 2])
    with pytest.raises(ValueError, match="ref_labels"):
        C.nearest_neighbour(ref, [0, 0, 1], None, ref)
    with pytest.raises(ValueError, match="ref_tilts"):
        C.nearest_neighbour(ref, [0, 0, 1, 1], [0.0], ref)
    with pytest.raises(ValueError, match="features"):
        C.nearest_neighbour(ref, [0, 0, 1, 1], None, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="empty"):
        C.nearest_neighbour(ref, [0, 0, 1, 1], None, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="empty"):
        C.nearest_neighbour(np.zeros((0, 3)), [], None, ref)
    with pytest.raises(ValueError, match="non-finite"):
        C.nearest_neighbour(ref, [0, 0, 1, 1], None, np.full((1, 3), np.nan))


# ----------------------------------------------------------------------- SFS

def _toy(rng, informative, n_features=12, n_classes=3, n_ref=4, n_train=20, noise=3.0):
    """Classes separated only along the `informative` features; others pure noise."""
    def draw(n):
        y = np.repeat(np.arange(n_classes), n)
        X = rng.normal(scale=noise, size=(len(y), n_features))
        for f, means in informative.items():
            X[:, f] = np.asarray(means)[y] + rng.normal(scale=0.05, size=len(y))
        return X, y
    return draw(n_ref) + draw(n_train)


def test_sfs_picks_the_one_informative_feature():
    rng = np.random.default_rng(42)
    ref, ry, tr, ty = _toy(rng, {7: [0.0, 1.0, 2.0]})
    res = C.sequential_forward_selection(ref, ry, tr, ty)
    assert res.selected == (7,)
    np.testing.assert_array_equal(res.errors, [0.0])
    assert res.error == 0.0


def test_sfs_adds_features_while_error_decreases():
    rng = np.random.default_rng(3)
    # 4 classes on a 2x2 grid of features 2 and 9: each alone halves the classes
    ref, ry, tr, ty = _toy(rng, {2: [0, 0, 1, 1], 9: [0, 1, 0, 1]}, n_classes=4, noise=0.5)
    res = C.sequential_forward_selection(ref, ry, tr, ty)
    assert set(res.selected) == {2, 9} and len(res.selected) == 2
    assert res.errors[0] > res.errors[1] == 0.0
    assert np.all(np.diff(res.errors) < 0)
    # deterministic
    again = C.sequential_forward_selection(ref, ry, tr, ty)
    assert again.selected == res.selected and np.array_equal(again.errors, res.errors)


def test_sfs_stops_when_error_does_not_decrease_and_max_features():
    rng = np.random.default_rng(5)
    ref, ry, tr, ty = _toy(rng, {}, n_features=6, noise=1.0)  # nothing informative
    res = C.sequential_forward_selection(ref, ry, tr, ty)
    assert np.all(np.diff(res.errors) < 0)
    full = C.sequential_forward_selection(ref, ry, tr, ty, tol=-np.inf)
    assert len(full.selected) == 6 and sorted(full.selected) == list(range(6))
    assert full.selected[:len(res.selected)] == res.selected
    assert len(C.sequential_forward_selection(ref, ry, tr, ty, max_features=3, tol=-np.inf).selected) == 3
    # chunking does not change the result
    small = C.sequential_forward_selection(ref, ry, tr, ty, tol=-np.inf, chunk_elements=1)
    assert small.selected == full.selected
    np.testing.assert_array_equal(small.errors, full.errors)


def test_sfs_matches_scikit_learn_with_reference_split():
    from sklearn.feature_selection import SequentialFeatureSelector
    from sklearn.neighbors import KNeighborsClassifier

    rng = np.random.default_rng(11)
    ref, ry, tr, ty = _toy(rng, {1: [0, 1, 2], 4: [0, 0.5, 0.2]}, n_features=8, noise=1.0)
    X = np.vstack([ref, tr])
    y = np.concatenate([ry, ty])
    split = [(np.arange(len(ref)), np.arange(len(ref), len(X)))]
    for k in (1, 2, 3):
        sk = SequentialFeatureSelector(KNeighborsClassifier(n_neighbors=1, algorithm="brute"),
                                       n_features_to_select=k, direction="forward", cv=split)
        sk.fit(X, y)
        ours = C.sequential_forward_selection(ref, ry, tr, ty, max_features=k, tol=-np.inf)
        assert set(ours.selected) == set(np.flatnonzero(sk.get_support()).tolist())


def test_sfs_bad_input():
    ref = np.zeros((4, 3))
    with pytest.raises(ValueError, match="no references"):
        C.sequential_forward_selection(ref, [0, 0, 1, 1], ref, [0, 1, 2, 1])
    with pytest.raises(ValueError, match="features"):
        C.sequential_forward_selection(ref, [0, 0, 1, 1], np.zeros((4, 2)), [0, 0, 1, 1])
    with pytest.raises(ValueError, match="train_y"):
        C.sequential_forward_selection(ref, [0, 0, 1, 1], ref, [0, 0, 1])
    with pytest.raises(ValueError, match="empty"):
        C.sequential_forward_selection(ref, [0, 0, 1, 1], np.zeros((0, 3)), [])
    with pytest.raises(ValueError, match="max_features"):
        C.sequential_forward_selection(ref, [0, 0, 1, 1], ref, [0, 0, 1, 1], max_features=0)


def test_recognise_chain():
    rng = np.random.default_rng(8)
    ref, ry, tr, ty = _toy(rng, {5: [0.0, 10.0, 20.0]}, noise=1.0)
    te, tey = tr + rng.normal(scale=0.01, size=tr.shape), ty
    tilts = np.tile(RAD([10, 100, 190, 280]), 3)
    out = C.recognise(ref, ry, tilts, tr, ty, te)
    assert out.selection.selected == (5,)
    np.testing.assert_array_equal(out.labels, tey)
    assert out.tilts.shape == (len(te),)
    np.testing.assert_allclose(out.standardiser.mean, ref.mean(axis=0))


# ---------------------------------------------------------------- appendix A

REF_TILTS = RAD(np.arange(0, 360, 30))


def _linear_model(phases_deg, scales, offsets):
    """Features varying linearly with tilt between the 30° reference tilts.

    Feature m is the piecewise-linear interpolant (knots at the reference
    tilts) of a_m·cos(τ − φ_m) + b_m.  Returns the model and a function giving
    the exact feature vector at any tilt.
    """
    ph, a, b = RAD(np.asarray(phases_deg, float)), np.asarray(scales, float), np.asarray(offsets, float)
    knots = a * np.cos(REF_TILTS[:, None] - ph) + b

    def at(tau):
        tau = np.mod(np.atleast_1d(tau), 2 * np.pi)
        k = np.floor(tau / RAD(30)).astype(int) % 12
        s = (tau - REF_TILTS[k]) / RAD(30)
        return (1 - s)[:, None] * knots[k] + s[:, None] * knots[(k + 1) % 12]
    return knots, at


def test_predict_tilt_exact_on_features_linear_in_tilt():
    knots, at = _linear_model(np.arange(0, 360, 45), np.ones(8), np.zeros(8))
    true = RAD(np.arange(0.0, 360.0, 7.0) + 0.5)
    est = C.predict_tilt(knots, REF_TILTS, at(true))
    np.testing.assert_allclose(tilt_difference(est, true), 0, atol=1e-9)
    # one vector in, one float out; reference order does not matter
    perm = np.random.default_rng(0).permutation(12)
    one = C.predict_tilt(knots[perm], REF_TILTS[perm] - 2 * np.pi, at(RAD(95.0))[0])
    assert isinstance(one, float) and np.isclose(one, RAD(95.0))
    # exactly at a reference tilt
    np.testing.assert_allclose(C.predict_tilt(knots, REF_TILTS, knots), REF_TILTS, atol=1e-12)


def test_predict_tilt_skips_flat_features():
    knots, at = _linear_model(np.arange(0, 360, 45), np.ones(8), np.zeros(8))
    # add a constant feature (slope 0 everywhere) and give the test a wrong value for it
    knots2 = np.hstack([knots, np.full((12, 1), 2.0)])
    true = RAD(np.array([40.0, 130.0, 311.0]))
    x = np.hstack([at(true), np.full((3, 1), 2.05)])
    np.testing.assert_allclose(tilt_difference(C.predict_tilt(knots2, REF_TILTS, x), true), 0, atol=1e-9)


def test_predict_tilt_hand_worked_interval_and_threshold():
    tilts = RAD([0.0, 30.0, 60.0, 90.0])
    # feature 0 rises 0,1,2,3 ; feature 1 rises 0, 0.01, 0.02, 10 (near flat on the first intervals)
    Fm = np.array([[0.0, 0.0], [1.0, 0.01], [2.0, 0.02], [3.0, 10.0]])
    x = np.array([1.25, 0.0])  # nearest 30°, then 60° ; feature 0 says 37.5°, feature 1 clips to 30°
    assert np.isclose(np.degrees(C.predict_tilt(Fm, tilts, x, flat_tol=0.05)), 37.5)
    assert np.isclose(np.degrees(C.predict_tilt(Fm, tilts, x, flat_tol=0.0)), (37.5 + 30.0) / 2)
    # without clipping feature 1 extrapolates to 30 + (0 − 0.01)/0.01·30 = 0°
    assert np.isclose(np.degrees(C.predict_tilt(Fm, tilts, x, flat_tol=0.0, clip=False)), (37.5 + 0.0) / 2)
    # every feature flat: the nearest tilt
    assert np.isclose(C.predict_tilt(Fm[:, 1:], tilts, [0.012], flat_tol=0.5), RAD(30))


def test_classify_texture_and_tilt():
    kA, atA = _linear_model(np.arange(0, 360, 45), np.ones(8), np.zeros(8))
    kB, atB = _linear_model(np.arange(0, 360, 45) + 20, 2 * np.ones(8), 5 * np.ones(8))
    ref = np.vstack([kA, kB])
    labels = np.repeat(["A", "B"], 12)
    tilts = np.concatenate([REF_TILTS, REF_TILTS])
    true = RAD(np.arange(15.0, 360.0, 30.0))
    test = np.vstack([atA(true), atB(true)])
    lab, t, d = C.classify_texture_and_tilt(ref, labels, tilts, test)
    np.testing.assert_array_equal(lab, np.repeat(["A", "B"], 12))
    np.testing.assert_allclose(tilt_difference(t, np.concatenate([true, true])), 0, atol=1e-9)
    assert np.all(d > 0)


def test_tilt_bad_input():
    Fm = np.zeros((3, 2))
    with pytest.raises(ValueError, match=">= 3"):
        C.predict_tilt(Fm[:2], RAD([0, 30]), [0.0, 0.0])
    with pytest.raises(ValueError, match="duplicate"):
        C.predict_tilt(Fm, [0.0, 2 * np.pi, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="features"):
        C.predict_tilt(Fm, RAD([0, 30, 60]), [0.0])
    with pytest.raises(ValueError, match="ref_tilts"):
        C.predict_tilt(Fm, RAD([0, 30]), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="flat_tol"):
        C.predict_tilt(Fm, RAD([0, 30, 60]), [0.0, 0.0], flat_tol=-1)
    with pytest.raises(ValueError, match="class 'B'"):
        C.classify_texture_and_tilt(np.zeros((5, 2)), ["A", "A", "A", "B", "B"],
                                    RAD([0, 30, 60, 0, 30]), np.zeros((1, 2)))
    with pytest.raises(ValueError, match="no references"):
        C.classify_texture_and_tilt(Fm, ["A"] * 3, RAD([0, 30, 60]), np.zeros((1, 2)), classes=["A", "B"])


def test_recognise_drop_nonfinite_leaves_out_columns_nan_anywhere():
    # Column 0 separates the classes perfectly on references and training vectors but is NaN
    # in one test vector; column 1 separates them too (less cleanly), column 2 is noise.  With
    # drop_nonfinite the chain must never use column 0, select column 1 (index in the original
    # columns), and classify the test vectors by column 1 alone.
    rng = np.random.default_rng(3)
    ref_y = np.repeat(["a", "b"], 5)
    tr_y = np.repeat(["a", "b"], 20)
    te_y = np.array(["a", "b", "a", "b"])

    def make(y):
        s = np.where(y == "a", 0.0, 10.0)
        return np.stack([s, s + rng.normal(0, 1.0, len(y)), rng.normal(0, 1, len(y))], axis=1)

    R, T, X = make(ref_y), make(tr_y), make(te_y)
    X[2, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        C.recognise(R, ref_y, None, T, tr_y, X)
    rec = C.recognise(R, ref_y, None, T, tr_y, X, drop_nonfinite=True)
    assert rec.dropped == (0,)
    assert 0 not in rec.selection.selected and rec.selection.selected[0] == 1
    assert list(rec.labels) == list(te_y)
    assert rec.standardiser.mean.shape == (2,)
    # a set without non-finite values is untouched by the option
    X[2, 0] = 0.0
    a = C.recognise(R, ref_y, None, T, tr_y, X)
    b = C.recognise(R, ref_y, None, T, tr_y, X, drop_nonfinite=True)
    assert a.selection.selected == b.selection.selected and b.dropped == ()
    np.testing.assert_array_equal(a.distances, b.distances)
    X[:, :] = np.nan
    with pytest.raises(ValueError, match="no feature is finite"):
        C.recognise(R, ref_y, None, T, tr_y, X, drop_nonfinite=True)


# ------------------------------------------------- the union of feature families

def test_recognise_on_a_union_of_feature_families_drops_the_undefined_family_columns():
    """Gratings at 0° and 90° in 32-px windows: the union of glcm and gabor has the Gabor
    f = 0.05 columns NaN (its 69-px filter does not fit), which drop_nonfinite leaves out; the
    rest separates the two orientations, so every test window is recognised."""
    from pbrtex import features as F

    rng = np.random.default_rng(0)
    fams = [("glcm", {"levels": 16, "distances": [1], "angles_deg": [0, 90]}),
            ("gabor", {"frequencies": [0.05, 0.2], "angles_deg": [0, 90]})]
    r, c = np.mgrid[:32, :32].astype(float)

    def window(angle_deg):
        t = np.radians(angle_deg)
        g = 0.5 + 0.3 * np.sin(2 * np.pi * 0.2 * (c * np.cos(t) - r * np.sin(t)) + rng.uniform(0, 2 * np.pi))
        return np.clip(g + rng.normal(0, 0.03, g.shape), 0, 1)

    def sample(n):
        names, X, y = None, [], []
        for label, a in ((0, 0.0), (1, 90.0)):
            for _ in range(n):
                names, x = F.family_features(window(a), None, fams)
                X.append(x)
                y.append(label)
        return names, np.array(X), np.array(y)

    names, ref_X, ref_y = sample(2)
    _, train_X, train_y = sample(4)
    _, test_X, test_y = sample(5)
    rec = C.recognise(ref_X, ref_y, None, train_X, train_y, test_X, drop_nonfinite=True)
    assert [names[i] for i in rec.dropped] == ["gabor:f0.05_a0", "gabor:f0.05_a90"]
    assert rec.selection.selected and not set(rec.selection.selected) & set(rec.dropped)
    np.testing.assert_array_equal(rec.labels, test_y)
