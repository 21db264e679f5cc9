"""The ``lbp`` feature family (pbrtex/plugins/lbp.py): hand-worked codes, rotation invariance,
masking."""

import numpy as np
import pytest

from pbrtex import features as F
from pbrtex import registry
from pbrtex.plugins import lbp


def hist(f, r, p):
    return np.array([f[f"r{r}p{p}_u{k}"] for k in range(p + 1)] + [f[f"r{r}p{p}_nonuniform"]])


def test_registered_and_discovered():
    assert "lbp" in registry.FEATURE_FAMILIES
    e = registry.FEATURE_FAMILIES.get("lbp")
    assert e.compute is lbp.lbp_features and dict(e.options) == {"radii": [1, 2, 3], "points": None, "levels": 256}


def test_names_and_shape():
    f = lbp.lbp_features(np.full((9, 9), 0.5), None)
    assert len(f) == (8 + 2) + (16 + 2) + (24 + 2)
    assert list(f)[:3] == ["r1p8_u0", "r1p8_u1", "r1p8_u2"] and list(f)[9] == "r1p8_nonuniform"
    assert list(f)[-1] == "r3p24_nonuniform"


@pytest.mark.parametrize("value", [0.0, 0.3, 1.0])
def test_constant_image_is_all_code_p(value):
    # every neighbour equals the centre: all P bits are 1, a uniform pattern with P ones
    f = lbp.lbp_features(np.full((12, 12), value), None)
    for r in (1, 2, 3):
        expect = np.zeros(8 * r + 2)
        expect[8 * r] = 1.0
        np.testing.assert_array_equal(hist(f, r, 8 * r), expect)


def test_single_bright_pixel_hand_worked():
    # 7x7 black image, one bright pixel at the centre; r = 1 counts the 5x5 interior (25 px).
    # The bright pixel: all 8 neighbours darker -> code 0.  Every other pixel: its neighbours are
    # >= it (0 or brighter) -> code 8.
    im = np.zeros((7, 7))
    im[3, 3] = 1.0
    f = lbp.lbp_features(im, None, radii=[1])
    np.testing.assert_allclose(hist(f, 1, 8), np.array([1, 0, 0, 0, 0, 0, 0, 0, 24, 0]) / 25)


def test_single_dark_pixel_hand_worked():
    # 7x7 bright image, one dark pixel at the centre, r = 1, 25 counted pixels:
    #  * the dark pixel: every neighbour brighter -> 8 ones -> code 8;
    #  * its 4 edge neighbours: the sample towards it and the two diagonal samples beside it
    #    interpolate the dark pixel (weight > 0) -> 3 consecutive zeros, 5 ones -> code 5;
    #  * its 4 diagonal neighbours: only the diagonal sample towards it reads it -> code 7;
    #  * the 16 others: all neighbours equal -> code 8.
    im = np.ones((7, 7))
    im[3, 3] = 0.0
    f = lbp.lbp_features(im, None, radii=[1])
    np.testing.assert_allclose(hist(f, 1, 8), np.array([0, 0, 0, 0, 0, 4, 0, 4, 17, 0]) / 25)


def test_checkerboard_hand_worked():
    # 1-px checkerboard, r = 1: a bright pixel's 4-neighbours are dark and its diagonal samples
    # interpolate two dark and two bright pixels, 0.5 + 0.0858 < 1 -> all zeros -> code 0; a
    # dark pixel's samples are all >= 0 -> code 8.  The 6x6 interior of an 8x8 board holds 18 of each.
    im = (np.indices((8, 8)).sum(axis=0) % 2).astype(float)
    f = lbp.lbp_features(im, None, radii=[1])
    np.testing.assert_allclose(hist(f, 1, 8), np.array([0.5, 0, 0, 0, 0, 0, 0, 0, 0.5, 0]))


def test_counted_hand_worked():
    # r = 1: a pixel counts when its 3x3 block is inside the image and valid
    valid = np.ones((7, 7), bool)
    valid[3, 3] = False
    c = lbp.counted(valid, 1, 8)
    expect = np.zeros((7, 7), bool)
    expect[1:6, 1:6] = True
    expect[2:5, 2:5] = False
    np.testing.assert_array_equal(c, expect)
    # r = 3 reads a ring: an invalid pixel next to the centre leaves the centre counted
    valid = np.ones((9, 9), bool)
    valid[4, 5] = False
    assert lbp.counted(valid, 3, 24)[4, 4] and not lbp.counted(valid, 2, 16)[4, 4]
    assert {tuple(o) for o in lbp.read_offsets(1, 8)} == {(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)}


@pytest.mark.parametrize("levels", [None, 256])
def test_rotation_by_90_degrees_leaves_histograms_unchanged(levels):
    rng = np.random.default_rng(3)
    im = rng.random((40, 33))
    valid = rng.random(im.shape) > 0.03
    f = lbp.lbp_features(im, valid, levels=levels)
    for k in (1, 2, 3):
        g = lbp.lbp_features(np.rot90(im, k), np.rot90(valid, k), levels=levels)
        assert list(g) == list(f)
        np.testing.assert_allclose(list(g.values()), list(f.values()), rtol=0, atol=1e-15)


def test_invalid_pixels_do_not_matter_and_each_histogram_sums_to_one():
    rng = np.random.default_rng(4)
    im = rng.random((30, 30))
    valid = np.ones(im.shape, bool)
    valid[rng.random(im.shape) < 0.05] = False
    valid[10:14, 5:20] = False
    f = lbp.lbp_features(im, valid)
    other = np.where(valid, im, rng.random(im.shape))
    other[11, 6] = np.nan  # inside the invalid block
    assert lbp.lbp_features(other, valid) == f
    for r in (1, 2, 3):
        assert hist(f, r, 8 * r).sum() == pytest.approx(1.0)
    # a pixel next to the invalid block changes its code (and so the histogram) when counted
    assert lbp.lbp_features(im, None) != f


def test_nan_when_no_pixel_counted():
    f = lbp.lbp_features(np.full((6, 6), 0.5), None)  # r = 3 needs 7x7
    assert np.isnan(hist(f, 3, 24)).all()
    assert hist(f, 1, 8)[8] == 1.0


def test_through_the_family_path_and_bad_options():
    rng = np.random.default_rng(5)
    g = rng.random((20, 20))
    names, x = F.family_features(g, None, [("lbp", {"radii": [1, 2]}), "glcm"])
    assert names[0] == "lbp:r1p8_u0" and names[28] == "glcm:contrast_d1_a0"
    np.testing.assert_array_equal(x[:28], list(lbp.lbp_features(g, None, radii=[1, 2]).values()))
    for bad in ({"radii": [0]}, {"radii": [1, 1]}, {"points": [8, 8]}, {"levels": 1}, {"levels": 2.5}):
        with pytest.raises(ValueError, match="feature family 'lbp'"):
            F.resolve_families([("lbp", bad)])
    with pytest.raises(ValueError, match="no option 'radius'; its options: radii, points, levels"):
        F.resolve_families([("lbp", {"radius": 1})])
