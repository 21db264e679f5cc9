"""Error measures (pbrtex.metrics) on hand-worked values."""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import metrics
from pbrtex.conventions import normal_from_gradient


# ---------------------------------------------------------------- colour

def test_white_and_black_luv():
    luv = metrics.linear_rgb_to_luv(np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]]))
    assert luv[0, 0] == pytest.approx(100.0, abs=1e-9)
    # sRGB's rounded matrix puts white within 0.02 of the D65 white point
    assert np.abs(luv[0, 1:]).max() < 0.02
    np.testing.assert_allclose(luv[1], 0.0, atol=1e-12)


def test_white_radiance_scales():
    # a grey of radiance E/π is the reference white whatever E is
    luv = metrics.linear_rgb_to_luv(np.array([2.5, 2.5, 2.5]), white_radiance=2.5)
    assert luv[0] == pytest.approx(100.0)
    # L* of a mid grey: Y = 0.18 -> L* = 116 * 0.18^(1/3) - 16
    luv = metrics.linear_rgb_to_luv(np.array([0.18, 0.18, 0.18]))
    assert luv[0] == pytest.approx(116 * 0.18 ** (1 / 3) - 16, rel=1e-6)


def test_delta_e_white_black_is_100():
    a = np.ones((2, 3, 3))
    b = np.zeros((2, 3, 3))
    d = metrics.colour_difference(a, b)
    assert d.shape == (2, 3)
    # L* 100 vs 0, u*v* of white ~0.014: ΔE = sqrt(100² + small²)
    np.testing.assert_allclose(d, 100.0, atol=1e-5)
    e = metrics.image_error(a, b)
    assert e.n == 6
    assert e.mean == pytest.approx(100.0, abs=1e-5)
    assert e.mse == pytest.approx(1e4, rel=1e-6)


def test_delta_e_matches_colour_science_independently():
    import colour

    rgb_a = np.array([0.2, 0.5, 0.1])
    rgb_b = np.array([0.25, 0.4, 0.3])
    # independent path: explicit sRGB matrix, colour's Luv and its CIE 1976 delta
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    white = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    la = colour.XYZ_to_Luv(m @ rgb_a, white)
    lb = colour.XYZ_to_Luv(m @ rgb_b, white)
    want = colour.delta_E(la, lb, method="CIE 1976")
    got = metrics.colour_difference(rgb_a[None, None], rgb_b[None, None])[0, 0]
    assert got == pytest.approx(float(want), rel=1e-9)


def test_image_error_hand_worked_mask_and_nan():
    a = np.zeros((2, 2, 3))
    b = np.zeros((2, 2, 3))
    b[0, 0] = 1.0          # ΔE 100
    b[0, 1] = 0.18         # ΔE = L*(0.18) (u*v* of grey = white's tiny offset scaled)
    a[1, 0] = np.nan       # excluded
    valid = np.array([[True, True], [True, False]])  # (1, 1) excluded by mask
    e = metrics.image_error(a, b, valid)
    l18 = float(metrics.linear_rgb_to_luv(np.full(3, 0.18))[0])
    d18 = float(np.linalg.norm(metrics.linear_rgb_to_luv(np.full(3, 0.18))))
    assert l18 == pytest.approx(d18, rel=1e-6)
    assert e.n == 2
    assert e.mean == pytest.approx((100 + d18) / 2, rel=1e-6)
    assert e.mse == pytest.approx((1e4 + d18 ** 2) / 2, rel=1e-6)
    d = metrics.colour_difference(a, b, valid)
    assert np.isnan(d[1, 0]) and np.isnan(d[1, 1])


def test_image_error_identical_and_empty():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (5, 4, 3))
    e = metrics.image_error(a, a.copy())
    assert e.mse == 0.0 and e.mean == 0.0 and e.n == 20
    e = metrics.image_error(a, np.full_like(a, np.nan))
    assert e.n == 0 and np.isnan(e.mse) and np.isnan(e.mean)


def test_image_error_bad_input():
    a = np.zeros((3, 3, 3))
    with pytest.raises(ValueError, match="shapes differ"):
        metrics.image_error(a, np.zeros((3, 4, 3)))
    with pytest.raises(ValueError, match="RGB"):
        metrics.image_error(np.zeros((3, 4)), np.zeros((3, 4)))
    with pytest.raises(ValueError, match="valid"):
        metrics.image_error(a, a, np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="white_radiance"):
        metrics.image_error(a, a, white_radiance=0.0)


# ----------------------------------------------------------------- shape

def test_gradient_pdf_known_histogram():
    g = np.array([-1.0, -0.999, 0.0, 0.5, 0.999, 2.0, np.nan])
    pdf = metrics.gradient_pdf(g, bins=4)
    # bins [-1,-.5) [-.5,0) [0,.5) [.5,1]; 6 finite values, 2.0 is outside the range
    np.testing.assert_allclose(pdf, [2 / 6, 0, 1 / 6, 2 / 6])
    dens = metrics.gradient_pdf(g, bins=4, density=True)
    np.testing.assert_allclose(dens, pdf / 0.5)
    pdf256 = metrics.gradient_pdf(np.zeros(10))
    assert pdf256.shape == (256,) and pdf256[128] == 1.0 and pdf256.sum() == 1.0
    assert np.isnan(metrics.gradient_pdf(np.array([np.nan]), bins=3)).all()


def test_outside_fraction_is_the_mass_the_pdf_leaves_out():
    g = np.array([-1.0, -0.999, 0.0, 0.5, 0.999, 2.0, np.nan, -1.5, 1.0])
    # 8 finite values; 2.0 and -1.5 outside [-1, 1] (both ends belong to the range)
    assert metrics.outside_fraction(g) == pytest.approx(2 / 8)
    assert metrics.outside_fraction(g, range=(-0.5, 0.5)) == pytest.approx(6 / 8)
    valid = np.ones(g.shape, bool)
    valid[5] = False
    assert metrics.outside_fraction(g, valid) == pytest.approx(1 / 7)
    assert np.isnan(metrics.outside_fraction(np.array([np.nan])))
    # what the histogram misses is exactly this fraction, for any data and binning
    x = np.random.default_rng(0).normal(0, 0.8, 5000)
    for bins, rng in ((256, (-1.0, 1.0)), (7, (-0.3, 2.0))):
        pdf = metrics.gradient_pdf(x, bins=bins, range=rng)
        assert 1 - pdf.sum() == pytest.approx(metrics.outside_fraction(x, range=rng), abs=1e-12)
    assert metrics.outside_fraction(x) > 0.2        # N(0, 0.8): P(|x| > 1) = 2(1 − Φ(1.25)) = 0.211
    with pytest.raises(ValueError, match="range"):
        metrics.outside_fraction(x, range=(1.0, -1.0))


def test_pdf_mse_known():
    a = np.array([1.0, 0.0, 0.0, 0.0])
    b = np.array([0.0, 0.0, 0.5, 0.5])
    assert metrics.pdf_mse(a, b) == pytest.approx((1 + 0.25 + 0.25) / 4)
    assert metrics.pdf_mse(a, a) == 0.0
    with pytest.raises(ValueError):
        metrics.pdf_mse(a, b[:3])


def test_shape_errors_hand_worked():
    p_a = np.array([[0.1, 0.2], [0.3, 9.0]])
    q_a = np.zeros((2, 2))
    p_b = np.array([[0.1, 0.0], [0.3, np.nan]])
    q_b = np.full((2, 2), 0.5)
    e = metrics.shape_errors(p_a, q_a, p_b, q_b)
    assert e["n"] == 3  # NaN pixel excluded from both maps
    assert e["pixel_mse_p"] == pytest.approx(0.04 / 3)
    assert e["pixel_mse_q"] == pytest.approx(0.25)
    # q: all of a in bin of 0, all of b in bin of 0.5 -> two bins differ by 1
    assert e["pdf_mse_q"] == pytest.approx(2 / 256)
    # p: values 0.2 and 0.0 fall in different bins, 0.1 and 0.3 shared
    assert e["pdf_mse_p"] == pytest.approx(2 * (1 / 3) ** 2 / 256)
    # everything inside [-1, 1] (the 9.0 is at the NaN pixel, not used)
    assert e["outside_p_a"] == e["outside_p_b"] == e["outside_q_a"] == e["outside_q_b"] == 0.0
    wide = metrics.shape_errors(p_a, q_a, p_b, q_b, range=(0.05, 0.25))
    assert (wide["outside_p_a"], wide["outside_p_b"]) == pytest.approx((1 / 3, 2 / 3))   # 0.3 | 0.0, 0.3
    assert (wide["outside_q_a"], wide["outside_q_b"]) == pytest.approx((1.0, 1.0))       # 0 and 0.5
    with pytest.raises(ValueError, match="shape mismatch"):
        metrics.shape_errors(p_a, q_a, p_b[:1], q_b)


def test_aasr_of_a_plane():
    # plane h = 0.2 x − 0.1 y: p = 0.2, q = −0.1 everywhere: AASR = 0.15
    p = np.full((4, 5), 0.2)
    q = np.full((4, 5), -0.1)
    flat = np.zeros((4, 5))
    assert metrics.aasr_difference(p, q, flat, flat) == pytest.approx(0.15)
    assert metrics.aasr_difference(flat, flat, p, q) == pytest.approx(-0.15)
    valid = np.zeros((4, 5), bool)
    assert np.isnan(metrics.aasr_difference(p, q, flat, flat, valid))


def test_angular_error_known_normals():
    n_up = np.array([[[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]]])
    n_b = np.array([[[1.0, 0.0, 1.0], [0.0, -1.0, 0.0]]])
    e = metrics.angular_error(n_up, n_b)
    np.testing.assert_allclose(e, [[np.pi / 4, np.pi / 2]])
    # a gradient tilted by atan(0.1)
    n1 = normal_from_gradient(np.zeros((3, 3)), np.zeros((3, 3)))
    n2 = normal_from_gradient(np.full((3, 3), 0.1), np.zeros((3, 3)))
    assert metrics.mean_angular_error(n1, n2) == pytest.approx(np.arctan(0.1))
    assert metrics.mean_angular_error_deg(n1, n2) == pytest.approx(np.degrees(np.arctan(0.1)))
    # tiny angles stay accurate (no arccos cancellation)
    n3 = normal_from_gradient(np.full((1, 1), 1e-8), np.zeros((1, 1)))
    assert metrics.angular_error(n1[:1, :1], n3)[0, 0] == pytest.approx(1e-8, rel=1e-6)
    valid = np.zeros((3, 3), bool)
    assert np.isnan(metrics.mean_angular_error(n1, n2, valid))
    with pytest.raises(ValueError):
        metrics.angular_error(n1, n2[:2])


def test_luv_error_equals_image_error():
    rng = np.random.default_rng(3)
    a = rng.uniform(0, 1.2, (6, 5, 3))
    b = a + rng.normal(0, 0.05, a.shape)
    b[0, 0, 1] = np.nan
    valid = rng.uniform(size=(6, 5)) > 0.2
    want = metrics.image_error(a, b, valid, white_radiance=0.8)
    got = metrics.luv_error(metrics.luv_image(a, 0.8), metrics.luv_image(b, 0.8), valid)
    assert got.n == want.n
    assert got.mse == pytest.approx(want.mse, rel=1e-12)
    assert got.mean == pytest.approx(want.mean, rel=1e-12)
    assert np.isnan(metrics.luv_image(b)[0, 0]).all()


def test_xyz_matches_colour_rgb_to_xyz():
    import colour

    rgb = np.random.default_rng(4).uniform(-0.1, 1.5, (20, 3))
    want = colour.RGB_to_XYZ(rgb / 2.0, colour.RGB_COLOURSPACES["sRGB"], illuminant=None,
                             apply_cctf_decoding=False)
    np.testing.assert_allclose(metrics.linear_rgb_to_xyz(rgb, 2.0), want, rtol=1e-12, atol=1e-15)


def test_luv_is_colour_science_bit_for_bit():
    """The fused CIE 1976 conversion against colour-science's XYZ_to_Luv (the oracle), on
    values across the lightness knee (Y/Y_n = (6/29)^3), negatives, zero denominators (black,
    X + 15Y + 3Z = 0 with X != 0) and NaN."""
    import colour

    rng = np.random.default_rng(11)
    xyz = np.concatenate([rng.uniform(-0.05, 1.3, (500, 3)),
                          rng.uniform(0, 0.02, (200, 3)),                  # around the knee
                          [[0, 0, 0], [1e-300, 0, 0], [3.0, 0.0, -1.0], [0.0, 1e-9, 0.0],
                           [(6 / 29) ** 3, (6 / 29) ** 3, (6 / 29) ** 3], [np.nan, 0.2, 0.2]]])
    white = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    with np.errstate(all="ignore"):
        want = colour.XYZ_to_Luv(xyz, white)
    got = metrics._xyz_to_luv(xyz)
    np.testing.assert_array_equal(got, want)
    rgb = rng.uniform(-0.1, 1.5, (40, 3))
    np.testing.assert_array_equal(metrics.linear_rgb_to_luv(rgb, 0.7),
                                  colour.XYZ_to_Luv(metrics.linear_rgb_to_xyz(rgb, 0.7), white))


def test_luv_image_crop_equals_crop_of_luv_and_errors_are_exact():
    rng = np.random.default_rng(12)
    a = rng.uniform(0, 1.1, (37, 41, 3))
    b = a * rng.uniform(0.9, 1.1, a.shape)
    a[3, 4, 2] = np.nan
    b[5, 6, 0] = np.inf
    la, lb = metrics.luv_image(a), metrics.luv_image(b)
    np.testing.assert_array_equal(metrics.luv_image(a[5:30, 7:29]), la[5:30, 7:29])
    assert np.isnan(lb[5, 6]).all() and np.isfinite(lb[5, 7]).all()
    valid = rng.uniform(size=a.shape[:2]) > 0.3
    got = metrics.luv_error(la, lb, valid)
    want = metrics.image_error(a, b, valid)
    assert (got.mean, got.n) == (want.mean, want.n)
    assert got.mse == pytest.approx(want.mse, rel=1e-14)  # image_error squares a square root
    # by hand: the usable pixels' squared L*u*v* distances, gathered first
    use = valid & np.isfinite(la).all(-1) & np.isfinite(lb).all(-1)
    d2 = np.sum((la[use] - lb[use]) ** 2, axis=-1)
    assert got.n == use.sum()
    assert (got.mse, got.mean) == (np.mean(d2), np.mean(np.sqrt(d2)))


def test_luv_error_overflowing_square_counts_like_image_error():
    a = np.zeros((1, 2, 3))
    b = np.zeros((1, 2, 3))
    a[0, 0] = (1e200, 0.0, 0.0)  # finite, squared difference overflows: used, MSE inf
    e = metrics.luv_error(a, b)
    assert e.n == 2 and e.mse == np.inf
    a[0, 0] = (np.inf, 0.0, 0.0)  # not finite: left out
    e = metrics.luv_error(a, b)
    assert e.n == 1 and e.mse == 0.0
