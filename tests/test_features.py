import numpy as np
import pytest
from skimage.feature import graycomatrix

from pbrtex import features as F

# The 4x4 image of thesis Fig. 5.7 (Haralick et al. 1973's example): the thesis
# text says the symmetric count at P_{0°,1}(2, 2) is 6, which this image gives.
HARALICK = np.array([[0, 0, 1, 1],
                     [0, 0, 1, 1],
                     [0, 2, 2, 2],
                     [2, 2, 3, 3]])


def counts(P, n):
    """Normalised matrix back to integer counts of n pairs."""
    c = P * n
    np.testing.assert_allclose(c, np.round(c), atol=1e-12)
    return np.round(c).astype(int)


# ------------------------------------------------------------------ offsets

def test_offsets_thesis_angles_and_chessboard_diagonal():
    o = F.offsets([1], [0, 45, 90, 135])
    np.testing.assert_array_equal(o, [[0, 1], [-1, 1], [-1, 0], [-1, -1]])
    # chessboard: the 45° neighbour at d is (−d, +d), not Euclidean-rounded
    np.testing.assert_array_equal(F.offsets([7], [45]), [[-7, 7]])
    np.testing.assert_array_equal(
        F.offsets([2], F.DIRECTIONS_8_DEG),
        [[0, 2], [-2, 2], [-2, 0], [-2, -2], [0, -2], [2, -2], [2, 0], [2, 2]])
    np.testing.assert_array_equal(F.offsets([3], [-45, 360, 405]), [[3, 3], [0, 3], [-3, 3]])


def test_offsets_angle_major_order_and_names():
    o = F.offsets([1, 4], [0, 90])
    np.testing.assert_array_equal(o, [[0, 1], [0, 4], [-1, 0], [-4, 0]])
    names = F.feature_names([1, 4], [0, 90])
    assert names[:4] == ["contrast_d1_a0", "contrast_d4_a0", "contrast_d1_a90", "contrast_d4_a90"]
    assert names[4] == "homogeneity_d1_a0" and names[-1] == "energy_d4_a90"


def test_thesis_feature_set():
    assert F.THESIS_DISTANCES == tuple(1 + 3 * k for k in range(20))
    assert F.THESIS_DISTANCES[-1] == 58 and F.THESIS_ANGLES_DEG == (0, 45, 90, 135)
    o = F.offsets(F.THESIS_DISTANCES, F.THESIS_ANGLES_DEG)
    assert o.shape == (80, 2)
    names = F.feature_names(F.THESIS_DISTANCES, F.THESIS_ANGLES_DEG)
    assert len(names) == 240 and len(set(names)) == 240
    assert names[0] == "contrast_d1_a0" and names[79] == "contrast_d58_a135"
    assert names[80] == "homogeneity_d1_a0" and names[-1] == "energy_d58_a135"


@pytest.mark.parametrize("kw", [dict(distances=[0], angles_deg=[0]),
                                dict(distances=[1.5], angles_deg=[0]),
                                dict(distances=[], angles_deg=[0]),
                                dict(distances=[1], angles_deg=[30]),
                                dict(distances=[1], angles_deg=[])])
def test_offsets_bad_input(kw):
    with pytest.raises(ValueError):
        F.offsets(**kw)


# ------------------------------------------------------------------- matrices

def test_glcm_fig_5_7_hand_worked():
    P = F.glcm(HARALICK, None, F.offsets([1], [0, 135]), 4)
    assert P.shape == (4, 4, 2)
    np.testing.assert_allclose(P.sum(axis=(0, 1)), 1.0)
    # 0°: 12 horizontal pairs (pixel, right neighbour)
    c0 = counts(P[:, :, 0], 12)
    np.testing.assert_array_equal(c0, [[2, 2, 1, 0],
                                       [0, 2, 0, 0],
                                       [0, 0, 3, 1],
                                       [0, 0, 0, 1]])
    # 135°: 9 pairs (pixel, upper-left neighbour)
    c135 = counts(P[:, :, 1], 9)
    np.testing.assert_array_equal(c135, [[1, 0, 0, 0],
                                         [1, 1, 0, 0],
                                         [3, 1, 0, 0],
                                         [0, 0, 2, 0]])
    # symmetrised counts are the figure's / Haralick's matrices, 6 at (2, 2)
    s0 = c0 + c0.T
    assert s0[2, 2] == 6
    np.testing.assert_array_equal(s0, [[4, 2, 1, 0], [2, 4, 0, 0], [1, 0, 6, 1], [0, 0, 1, 2]])
    np.testing.assert_array_equal(c135 + c135.T,
                                  [[2, 1, 3, 0], [1, 2, 1, 0], [3, 1, 0, 2], [0, 0, 2, 0]])


def _skimage_equivalent(img, dr, dc, levels):
    # scikit-image uses (round(d sin θ), round(d cos θ)); choose d, θ to hit (dr, dc) exactly
    d, theta = np.hypot(dr, dc), np.arctan2(dr, dc)
    return graycomatrix(img, [d], [theta], levels=levels, symmetric=False, normed=True)[:, :, 0, 0]


def test_glcm_equals_skimage_axis_aligned():
    rng = np.random.default_rng(5)
    img = rng.integers(0, 6, size=(17, 21)).astype(np.uint8)
    for d in (1, 2, 5):
        P = F.glcm(img, None, F.offsets([d], [0, 90, 180, 270]), 6)
        np.testing.assert_allclose(P[:, :, 0], graycomatrix(img, [d], [0], 6, normed=True)[:, :, 0, 0])
        # scikit-image's π/2 is the pixel *below*: our 270°; our 90° is its 3π/2
        np.testing.assert_allclose(P[:, :, 3], graycomatrix(img, [d], [np.pi / 2], 6, normed=True)[:, :, 0, 0])
        np.testing.assert_allclose(P[:, :, 1], graycomatrix(img, [d], [3 * np.pi / 2], 6, normed=True)[:, :, 0, 0])
        np.testing.assert_allclose(P[:, :, 2], graycomatrix(img, [d], [np.pi], 6, normed=True)[:, :, 0, 0])


def test_glcm_equals_skimage_all_directions_and_distances():
    rng = np.random.default_rng(6)
    img = rng.integers(0, 8, size=(23, 19)).astype(np.uint8)
    offs = F.offsets([1, 2, 4, 7], F.DIRECTIONS_8_DEG)
    P = F.glcm(img, np.ones(img.shape, bool), offs, 8)
    for k, (dr, dc) in enumerate(offs):
        np.testing.assert_allclose(P[:, :, k], _skimage_equivalent(img, dr, dc, 8), atol=1e-15)


def test_glcm_masked_pairs_excluded_hand_worked():
    img = HARALICK.copy()
    img[2, 1] = 99  # invalid pixel: its value must never be read
    valid = np.ones((4, 4), bool)
    valid[2, 1] = False
    P = F.glcm(img, valid, F.offsets([1], [0]), 4)[:, :, 0]
    # row 2 loses the pairs (2,0)-(2,1) and (2,1)-(2,2): 10 pairs left
    np.testing.assert_array_equal(counts(P, 10), [[2, 2, 0, 0],
                                                  [0, 2, 0, 0],
                                                  [0, 0, 2, 1],
                                                  [0, 0, 0, 1]])
    # 90° (pixel above): pairs through (2,1) are (3,1)->(2,1) and (2,1)->(1,1)
    P90 = F.glcm(img, valid, F.offsets([1], [90]), 4)[:, :, 0]
    # full 90° counts minus (2->2) from (3,1)->(2,1) and (2->0) from (2,1)->(1,1)
    full = counts(F.glcm(HARALICK, None, F.offsets([1], [90]), 4)[:, :, 0], 12)
    expect = full.copy()
    expect[2, 2] -= 1
    expect[2, 0] -= 1
    np.testing.assert_array_equal(counts(P90, 10), expect)


def test_masked_equals_unmasked_on_subimage():
    # masking everything outside a window = computing on the window itself
    rng = np.random.default_rng(2)
    img = rng.integers(0, 16, size=(30, 30))
    valid = np.zeros(img.shape, bool)
    valid[5:25, 8:22] = True
    offs = F.offsets([1, 3, 6], F.THESIS_ANGLES_DEG)
    np.testing.assert_allclose(F.glcm(img, valid, offs, 16), F.glcm(img[5:25, 8:22], None, offs, 16))


# ------------------------------------------------------------------- features

def test_features_on_known_matrices():
    L = 5
    diag = np.eye(L)[:, :, None] / L
    con, hom, ene = F.features_from_glcm(diag)
    assert con == 0 and np.isclose(hom, 1) and np.isclose(ene, 1 / L)
    uni = np.full((L, L), 1 / L**2)
    con, hom, ene = F.features_from_glcm(uni)
    assert np.isclose(con, (L**2 - 1) / 6)  # E(i−j)² of two independent uniform levels
    k = np.arange(-(L - 1), L)
    assert np.isclose(hom, np.sum((L - np.abs(k)) / (1 + np.abs(k))) / L**2)
    assert np.isclose(ene, 1 / L**2)
    # a 2-level matrix where thesis homogeneity differs from scikit-image's
    P = np.array([[0.0, 0.5, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])
    con, hom, ene = F.features_from_glcm(P)
    assert np.isclose(con, 0.5 * 1 + 0.5 * 4)
    assert np.isclose(hom, 0.5 / 2 + 0.5 / 3)  # skimage: 0.5/2 + 0.5/5
    assert np.isclose(ene, 0.5)  # skimage "energy" would be sqrt(0.5)


def test_features_of_constant_and_checkerboard_images():
    f = F.cooccurrence_features(np.full((6, 6), 3), None, F.offsets([1, 2], [0, 45]), 4)
    np.testing.assert_allclose(f, [0] * 4 + [1] * 4 + [1] * 4)
    cb = (np.indices((6, 6)).sum(axis=0) % 2)
    f = F.cooccurrence_features(cb, None, F.offsets([1], [0, 45]), 2)
    # 0°: every pair differs, 15 are 0->1 and 15 are 1->0; 45°: every pair equal,
    # 13 of the 25 pairs are 0->0 and 12 are 1->1
    np.testing.assert_allclose(f, [1, 0, 0.5, 1, 0.5, (13**2 + 12**2) / 25**2])


def test_fast_features_equal_matrix_features():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 32, size=(40, 37))
    valid = rng.random(img.shape) > 0.2
    offs = F.offsets([1, 4, 7, 10], F.THESIS_ANGLES_DEG)
    fast = F.cooccurrence_features(img, valid, offs, 32)
    slow = F.features_from_glcm(F.glcm(img, valid, offs, 32))
    np.testing.assert_allclose(fast, slow, rtol=1e-12)
    assert fast.shape == (48,)


def test_energy_sort_path_matches_bincount(monkeypatch):
    rng = np.random.default_rng(4)
    img = rng.integers(0, 10, size=(20, 20))
    valid = rng.random(img.shape) > 0.25
    offs = F.offsets([1, 2, 7], [0, 45, 90, 135])
    ref = F.cooccurrence_features(img, None, offs, 10)
    ref_m = F.cooccurrence_features(img, valid, offs, 10)
    monkeypatch.setattr(F, "_MAX_BINCOUNT_BINS", 1)
    # both paths count exact integers (pair counts, Σ n²) before the same float operations: equal bits
    np.testing.assert_array_equal(F.cooccurrence_features(img, None, offs, 10), ref)
    np.testing.assert_array_equal(F.cooccurrence_features(img, valid, offs, 10), ref_m)


def test_compiled_pass_on_large_windows_and_many_offsets(monkeypatch):
    """The compiled pass keeps its counts tagged by offset: int32 entries below 2^16 pixels, int64
    above, and a restart when the tags run out.  Each case against the sort path (an independent
    count, :func:`_sum_sq_counts`)."""
    rng = np.random.default_rng(8)
    big = rng.integers(0, 12, size=(300, 260))              # 78 000 pixels: the int64 entries
    big[rng.random(big.shape) > 0.01] = 3                   # code (3, 3) counted about 76 000 > 2^16 times
    valid = rng.random(big.shape) > 0.1
    offs = F.offsets([1, 5], F.THESIS_ANGLES_DEG)
    small = rng.integers(0, 5, size=(9, 8))
    many = np.repeat(F.offsets([1], [0, 45, 90]), 11_000, axis=0)     # 33 000 offsets > 2^15 tags
    fast = [F.cooccurrence_features(big, None, offs, 12), F.cooccurrence_features(big, valid, offs, 12),
            F.cooccurrence_features(small, None, many, 5)]
    monkeypatch.setattr(F, "_MAX_BINCOUNT_BINS", 1)
    np.testing.assert_array_equal(fast[0], F.cooccurrence_features(big, None, offs, 12))
    np.testing.assert_array_equal(fast[1], F.cooccurrence_features(big, valid, offs, 12))
    np.testing.assert_array_equal(fast[2], F.cooccurrence_features(small, None, many[::11_000], 5).reshape(3, 3)
                                  .repeat(11_000, axis=1).ravel())


def test_values_of_invalid_pixels_are_never_read():
    """Any value may sit on an invalid pixel (out of range, huge): the features are those of the same
    image with 0 there."""
    rng = np.random.default_rng(6)
    img = rng.integers(0, 16, size=(30, 31))
    valid = rng.random(img.shape) > 0.3
    offs = F.offsets([1, 3, 9], F.THESIS_ANGLES_DEG)
    ref = F.cooccurrence_features(np.where(valid, img, 0), valid, offs, 16)
    for junk in (16, -5, 10**12):
        np.testing.assert_array_equal(F.cooccurrence_features(np.where(valid, img, junk), valid, offs, 16), ref)


def test_compiled_features_equal_skimage_matrices_at_256_levels():
    """The compiled single pass against scikit-image's matrices (an independent count), 256 levels."""
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, size=(61, 58))
    img[:20, :20] = 7                      # repeated codes: Σ n² far from the number of pairs
    offs = F.offsets([1, 4, 19], F.THESIS_ANGLES_DEG)
    fast = F.cooccurrence_features(img, None, offs, 256)
    i, j = np.ogrid[:256, :256]
    for k, (dr, dc) in enumerate(offs):
        P = _skimage_equivalent(img, int(dr), int(dc), 256)
        n = len(offs)
        assert np.isclose(fast[k], np.sum((i - j) ** 2 * P), rtol=1e-12)
        assert np.isclose(fast[n + k], np.sum(P / (1.0 + np.abs(i - j))), rtol=1e-12)
        assert np.isclose(fast[2 * n + k], np.sum(P ** 2), rtol=1e-12)


def test_directional_contrast_upper_triangle_hand_worked():
    img = np.array([[0, 1],
                    [2, 4]])
    dc = F.directional_contrast(img, None, 5)
    # 0°: 0->1, 2->4 rise: (1 + 4)/2; 180°: none; 90° (above): 2->0, 4->1 none;
    # 270° (below): 0->2, 1->4: (4 + 9)/2; 45°: 2->1 none; 225°: 1->2: 1;
    # 135°: 4->0 none; 315°: 0->4: 16
    np.testing.assert_allclose(dc, [2.5, 0, 0, 0, 0, 1, 6.5, 16])


def test_directional_contrast_halves_sum_to_full_contrast():
    rng = np.random.default_rng(7)
    img = rng.integers(0, 20, size=(25, 25))
    valid = rng.random(img.shape) > 0.1
    dc = F.directional_contrast(img, valid, 20)
    full = F.cooccurrence_features(img, valid, F.offsets([1], F.DIRECTIONS_8_DEG[:4]), 20)[:4]
    np.testing.assert_allclose(dc[:4] + dc[4:], full)
    # equals the upper triangle of the masked matrix
    P = F.glcm(img, valid, F.offsets([1], F.DIRECTIONS_8_DEG), 20)
    i, j = np.indices((20, 20))
    np.testing.assert_allclose(dc, np.einsum("ij,ijk->k", np.where(j > i, (i - j) ** 2, 0), P))


# --------------------------------------------------------------- bad input

def test_glcm_bad_input():
    img = np.zeros((10, 12), int)
    off = F.offsets([1], [0])
    with pytest.raises(ValueError, match=r"10x12.*\(-10, 10\)"):
        F.glcm(img, None, F.offsets([10], [45]), 4)
    with pytest.raises(ValueError, match=r"10x12.*\(0, 12\)"):
        F.cooccurrence_features(img, None, F.offsets([12], [0]), 4)
    with pytest.raises(ValueError, match="empty"):
        F.glcm(img, np.zeros((10, 12), bool), off, 4)
    with pytest.raises(ValueError, match="dtype"):
        F.glcm(img.astype(float), None, off, 4)
    with pytest.raises(ValueError, match="2-D"):
        F.glcm(np.zeros((4, 4, 3), int), None, off, 4)
    with pytest.raises(ValueError, match="bool"):
        F.glcm(img, np.ones((10, 12), int), off, 4)
    with pytest.raises(ValueError, match="shape"):
        F.glcm(img, np.ones((10, 11), bool), off, 4)
    with pytest.raises(ValueError, match=r"outside \[0, levels\)"):
        F.glcm(img + 4, None, off, 4)
    with pytest.raises(ValueError, match=r"outside \[0, levels\)"):
        F.cooccurrence_features(img - 1, None, off, 4)
    with pytest.raises(ValueError, match="levels"):
        F.glcm(img, None, off, 0)
    with pytest.raises(ValueError, match="offsets"):
        F.glcm(img, None, np.array([[0.5, 1.0]]), 4)
    # valid pixels exist but no valid pair at this offset
    v = np.zeros((10, 12), bool)
    v[:, ::2] = True
    with pytest.raises(ValueError, match=r"offset \(Δrow, Δcol\) = \(0, 1\)"):
        F.cooccurrence_features(img, v, off, 4)
    with pytest.raises(ValueError, match="too small"):
        F.directional_contrast(np.zeros((1, 5), int), None, 2)


# --------------------------------------------------------------- to_levels

def test_to_levels_hand_values_and_mask():
    im = np.array([[[0.5, 0.5, 0.5], [1.0, 1.0, 1.0]],
                   [[2.0, 2.0, 2.0], [np.nan, 0.2, 0.2]],
                   [[-0.1, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    lev, ok = F.to_levels(im, 256, grey="mean")
    np.testing.assert_array_equal(lev, [[128, 255], [255, 0], [0, 85]])
    np.testing.assert_array_equal(ok, [[1, 1], [1, 0], [1, 1]])
    lev, _ = F.to_levels(im, 256, grey="luminance")
    assert lev[2, 1] == int(0.7152 * 256)
    lev, _ = F.to_levels(im, 4, grey="green", white=2.0)
    np.testing.assert_array_equal(lev, [[1, 2], [3, 0], [0, 2]])
    given = np.ones((3, 2), bool)
    given[0, 0] = False
    lev, ok = F.to_levels(im, 256, grey="mean", valid=given)
    assert not ok[0, 0] and lev[0, 0] == 0 and not ok[1, 1]


def test_to_levels_encodings():
    import colour

    v = np.linspace(0, 1, 101)[None, :]
    lev, _ = F.to_levels(v, 256, encoding="srgb")
    expect = np.minimum(np.floor(colour.models.eotf_inverse_sRGB(v) * 256), 255)
    np.testing.assert_array_equal(lev, expect)
    lev, _ = F.to_levels(v, 256, encoding="gamma", gamma=2.0)
    np.testing.assert_array_equal(lev, np.minimum(np.floor(np.sqrt(v) * 256), 255))


def test_to_levels_bad_input():
    im = np.ones((4, 4, 3))
    for kw in (dict(levels=1), dict(levels=70000), dict(grey="hue"), dict(encoding="log"),
               dict(white=0.0), dict(encoding="gamma", gamma=-1.0),
               dict(valid=np.ones((4, 3), bool)), dict(valid=np.zeros((4, 4), bool))):
        with pytest.raises(ValueError):
            F.to_levels(im, **kw)
    with pytest.raises(ValueError, match="shape"):
        F.to_levels(np.ones((4, 4, 2)))
    with pytest.raises(ValueError, match="no valid pixel"):
        F.to_levels(np.full((3, 3), np.nan))


def test_empty_offset_nan_option_hand_worked():
    # 32x32 window: offset (31, 31) has exactly one pair, (0, 0) -> (31, 31).  Masking (31, 31)
    # leaves none: the default raises, empty="nan" gives NaN for that offset's contrast,
    # homogeneity and energy, and the other offsets keep the values of a direct computation.
    rng = np.random.default_rng(0)
    img = rng.integers(0, 4, (32, 32))
    ok = np.ones((32, 32), bool)
    ok[31, 31] = False
    offs = np.array([[0, 1], [31, 31], [1, 0]])
    with pytest.raises(ValueError, match="no pair of valid pixels"):
        F.cooccurrence_features(img, ok, offs, 4)
    f = F.cooccurrence_features(img, ok, offs, 4, empty="nan")
    n = len(offs)
    assert np.isnan(f[[1, n + 1, 2 * n + 1]]).all()
    rest = F.cooccurrence_features(img, ok, offs[[0, 2]], 4)
    np.testing.assert_array_equal(f[[0, 2, n, n + 2, 2 * n, 2 * n + 2]], rest)
    # the single pair (0,0)->(31,31) when valid: contrast = (a-b)^2, homogeneity 1/(1+|a-b|), energy 1
    g = F.cooccurrence_features(img, None, offs[[1]], 4)
    a, b = int(img[0, 0]), int(img[31, 31])
    np.testing.assert_allclose(g, [(a - b) ** 2, 1 / (1 + abs(a - b)), 1.0])
    with pytest.raises(ValueError, match="empty"):
        F.cooccurrence_features(img, ok, offs, 4, empty="zero")


# ------------------------------------------------- to_grey, quantise (the family path)

from pbrtex import colourspace  # noqa: E402
from pbrtex.conventions import finite_pixels  # noqa: E402


def _to_levels_at_f93120e(image, levels, grey, white, encoding, gamma):
    """The regression oracle: to_levels' arithmetic as it stood at commit f93120e, before it was
    split into to_grey and quantise (kept verbatim, validation left out)."""
    im = np.asarray(image, dtype=np.float64)
    if im.ndim == 3:
        finite = finite_pixels(im)
        g = F.GREY_METHODS[grey](np.where(finite[..., None], im, 0.0))
    else:
        finite = np.isfinite(im)
        g = np.where(finite, im, 0.0)
    v = np.clip(g / white, 0.0, 1.0)
    if encoding != "linear":
        v = colourspace.encode(v, "srgb" if encoding == "srgb" else gamma)
    lev = np.minimum(np.floor(v * levels), levels - 1).astype(np.int64)
    lev[~finite] = 0
    return lev, finite


def _boundary_image(rng, shape, levels, white, encoding, gamma):
    """Random RGB radiance with NaNs, negatives, values above white and grey pixels whose
    encoded value lands exactly on (or one ulp either side of) a level boundary k / levels."""
    im = rng.uniform(-0.2, 1.6, shape + (3,)) * white
    n = shape[0] * shape[1] // 3
    k = rng.integers(0, levels + 1, n) / levels
    k = np.concatenate([k, np.nextafter(k[: n // 3], 0), np.nextafter(k[: n // 3], 2)])
    enc = "srgb" if encoding == "srgb" else gamma
    lin = k if encoding == "linear" else colourspace.decode(np.clip(k, 0, 1), enc)
    flat = im.reshape(-1, 3)
    idx = rng.choice(len(flat), size=len(k), replace=False)
    flat[idx] = (lin * white)[:, None]
    flat[rng.choice(len(flat), size=len(flat) // 20, replace=False), rng.integers(0, 3)] = np.nan
    return im


@pytest.mark.parametrize("encoding", ["linear", "srgb", "gamma"])
@pytest.mark.parametrize("grey", ["luminance", "mean", "green"])
@pytest.mark.parametrize("levels", [2, 16, 256, 1000])
def test_quantise_of_to_grey_is_to_levels_bit_for_bit(encoding, grey, levels):
    rng = np.random.default_rng(levels + len(grey) + len(encoding))
    for white in (1.0, 0.25, 1 / np.pi):
        im = _boundary_image(rng, (48, 40), levels, white, encoding, 2.2)
        expect, ok_expect = _to_levels_at_f93120e(im, levels, grey, white, encoding, 2.2)
        g = F.to_grey(im, grey=grey, white=white, encoding=encoding, gamma=2.2)
        assert g.shape == im.shape[:2]
        np.testing.assert_array_equal(np.isfinite(g), ok_expect)
        assert np.nanmin(g) >= 0.0 and np.nanmax(g) <= 1.0
        np.testing.assert_array_equal(F.quantise(g, levels), expect)
        lev, ok = F.to_levels(im, levels, grey=grey, white=white, encoding=encoding, gamma=2.2)
        np.testing.assert_array_equal(lev, expect)
        np.testing.assert_array_equal(ok, ok_expect)
    # a 2-D radiance image takes the same path
    im2 = im[..., 1]
    expect, _ = _to_levels_at_f93120e(im2, levels, grey, 1.0, encoding, 2.2)
    np.testing.assert_array_equal(F.quantise(F.to_grey(im2, encoding=encoding)), F.to_levels(im2, 256, encoding=encoding)[0])
    np.testing.assert_array_equal(F.quantise(F.to_grey(im2, encoding=encoding), levels), expect)


def test_quantise_hand_values():
    # 4 levels: [0, 1/4) -> 0, [1/4, 1/2) -> 1, ..., 1 -> 3 (the top level includes white)
    v = np.array([[0.0, np.nextafter(0.25, 0), 0.25, 0.5, 0.75, np.nextafter(1.0, 0), 1.0]])
    np.testing.assert_array_equal(F.quantise(v, 4), [[0, 0, 1, 2, 3, 3, 3]])
    # above white clips to the top level, negatives to 0 (to_grey clips before encoding)
    g = F.to_grey(np.array([[2.0, -1.0, 0.5]]), white=1.0)
    np.testing.assert_array_equal(g, [[1.0, 0.0, 0.5]])
    np.testing.assert_array_equal(F.quantise(g, 256), [[255, 0, 128]])
    # invalid and non-finite pixels are 0 and are never range-checked
    np.testing.assert_array_equal(F.quantise(np.array([[np.nan, 0.5, 7.0]]), 2, np.array([[False, True, False]])),
                                  [[0, 1, 0]])
    for bad, kw in ((np.array([[1.5]]), {}), (np.array([[-0.1]]), {}), (np.array([[0.5]]), {"levels": 1}),
                    (np.array([[np.nan]]), {"valid": np.array([[True]])}),
                    (np.array([[0.5]]), {"valid": np.array([[1]])})):
        with pytest.raises(ValueError):
            F.quantise(bad, **kw)


# ------------------------------------------------------------ feature families

def _thesis_cells(rng, size=40, n=3):
    g = rng.random((size * n, size * n))
    ok = rng.random(g.shape) > 0.05
    g[~ok & (rng.random(g.shape) < 0.5)] = np.nan  # some invalid pixels NaN, some masked only
    cells = [(r, c) for r in range(0, size * n, size) for c in range(0, size * n, size)]
    return g, ok, cells


def test_glcm_family_alone_reproduces_today_names_and_values():
    rng = np.random.default_rng(7)
    g, ok, cells = _thesis_cells(rng)
    size = 40
    dists = tuple(d for d in F.THESIS_DISTANCES if d < size)
    offs = F.offsets(dists, F.THESIS_ANGLES_DEG)
    lev = F.quantise(g, 256, ok & np.isfinite(g))
    valid = ok & np.isfinite(g)
    today = np.stack([F.cooccurrence_features(lev[r:r + size, c:c + size], valid[r:r + size, c:c + size],
                                              offs, 256, empty="nan") for r, c in cells])
    for fam in (None, ["glcm"], [("glcm", {})], [{"glcm": {"distances": list(dists)}}]):
        names, X = F.family_features_cells(g, ok, cells, size, fam)
        assert names == F.feature_names(dists, F.THESIS_ANGLES_DEG)
        assert names[0] == "contrast_d1_a0" and names[-1] == f"energy_d{dists[-1]}_a135" and len(names) == 3 * len(offs)
        np.testing.assert_array_equal(X, today)
    names1, x1 = F.family_features(g[40:80, 80:120], ok[40:80, 80:120])
    assert names1 == names
    np.testing.assert_array_equal(x1, today[5])


def test_glcm_family_options_levels_kinds_and_hand_worked_values():
    # Haralick's 4x4 image as grey values (level + 0.5) / 4: 0° d=1 pairs give the Fig. 5.7 counts,
    # contrast = (2·0 + 2·1 + 1·4 + 2·0 + 3·0 + 1·1 + 1·0) / 12 = 7/12
    g = (HARALICK + 0.5) / 4
    f = F.glcm_family(g, None, levels=4, distances=[1], angles_deg=[0], kinds=["energy", "contrast"])
    assert list(f) == ["energy_d1_a0", "contrast_d1_a0"]
    assert f["contrast_d1_a0"] == pytest.approx(7 / 12)
    assert f["energy_d1_a0"] == pytest.approx((4 + 4 + 1 + 4 + 9 + 1 + 1) / 144)
    # no valid pixel: every feature NaN (the family contract), names unchanged
    nan = F.glcm_family(g, np.zeros((4, 4), bool), levels=4, distances=[1], angles_deg=[0])
    assert list(nan) == ["contrast_d1_a0", "homogeneity_d1_a0", "energy_d1_a0"] and np.isnan(list(nan.values())).all()
    # a NaN pixel takes no part even where the mask says valid
    g2 = g.copy()
    g2[1, 1] = np.nan
    ok = np.ones((4, 4), bool)
    ok[1, 1] = False
    kw = dict(levels=4, distances=[1], angles_deg=[0, 90])
    assert F.glcm_family(g2, np.ones((4, 4), bool), **kw) == F.glcm_family(g, ok, **kw)


def test_family_union_prefixed_in_given_order():
    from pbrtex import registry

    def mean_grey(image, valid, *, scale=1.0):
        return {"mean": scale * float(image[valid].mean()), "n": float(valid.sum())}

    registry.register_features("test_mean_grey", mean_grey, options={"scale": 1.0}, replace=True)
    try:
        g = (HARALICK + 0.5) / 4
        ok = np.ones((4, 4), bool)
        ok[0, 0] = False
        fams = [("test_mean_grey", {"scale": 2.0}), ("glcm", {"levels": 4, "distances": [1], "angles_deg": [0]})]
        names, x = F.family_features(g, ok, fams)
        assert names == ["test_mean_grey:mean", "test_mean_grey:n", "glcm:contrast_d1_a0",
                         "glcm:homogeneity_d1_a0", "glcm:energy_d1_a0"]
        assert x[0] == pytest.approx(2 * g[ok].mean()) and x[1] == 15
        # the prefix strips back to the family's own names and values
        n_g, x_g = F.family_features(g, ok, fams[1:])
        assert [n.split(F.FAMILY_SEPARATOR, 1)[1] for n in names[2:]] == n_g
        np.testing.assert_array_equal(x[2:], x_g)
        # NaN pixels are invalid like masked ones
        g2 = g.copy()
        g2[0, 0] = np.nan
        np.testing.assert_array_equal(F.family_features(g2, None, fams)[1], x)
    finally:
        registry.FEATURE_FAMILIES.unregister("test_mean_grey")


def test_family_validation_names_the_culprit():
    g = np.full((8, 8), 0.5)
    with pytest.raises(ValueError, match=r"unknown feature family 'nope'; registered: .*glcm"):
        F.family_features(g, None, ["nope"])
    with pytest.raises(ValueError, match=r"glcm.*no option 'level'; its options: levels, distances, angles_deg, kinds"):
        F.family_features(g, None, [("glcm", {"level": 8})])
    with pytest.raises(ValueError, match="more than once"):
        F.resolve_families(["glcm", "glcm"])
    with pytest.raises(ValueError, match="kinds"):
        F.resolve_families([("glcm", {"kinds": ["contrast", "entropy"]})])
    with pytest.raises(ValueError, match="multiples of 45"):
        F.resolve_families([("glcm", {"angles_deg": [30]})])
    with pytest.raises(ValueError, match=r"options.*unknown feature family 'glcn'"):
        F.resolve_families(["glcm"], {"glcn": {}})
    with pytest.raises(ValueError, match=r"outside \[0, 1\]"):
        F.family_features(np.full((8, 8), 1.5), None)
    with pytest.raises(ValueError, match="no valid pixel"):
        F.family_features(g, np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match=r"sub-image 1 at \(row 4, col 4\).*outside"):
        F.family_features_cells(g, None, [(0, 0), (4, 4)], 5)
    ok = np.ones((8, 8), bool)
    ok[4:, 4:] = False
    with pytest.raises(ValueError, match=r"sub-image 1 .*no valid pixel"):
        F.family_features_cells(g, ok, [(0, 0), (4, 4)], 4)
    with pytest.raises(ValueError, match="too small for any GLCM distance"):
        F.family_features(np.full((1, 5), 0.5), None)
    # the resolved form carries every option, and its key is hashable and order-preserving
    r = F.resolve_families([("glcm", {"levels": 8})])
    assert r[0][0] == "glcm" and r[0][1]["levels"] == 8 and r[0][1]["distances"] is None
    assert hash(F.families_key(r)) == hash(F.families_key(F.resolve_families([{"glcm": {"levels": 8}}])))
    assert F.families_key(r) != F.families_key(F.resolve_families(None))
