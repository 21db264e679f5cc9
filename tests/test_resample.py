import numpy as np
import pytest

from pbrtex.resample import METHODS, area_average, area_weights, far_size, moment_weights, pixel_slope

RATIOS = [1.0, 1.5, 4 / 3, 1.3333, 2.0, 2.5, 3.0, 7.0]


@pytest.mark.parametrize("ratio", RATIOS)
def test_weights_sum_and_support(ratio):
    n = 23
    w = area_weights(n, ratio)
    assert w.shape == (int(np.floor(n / ratio + 1e-9)), n)
    np.testing.assert_allclose(w.sum(axis=1), ratio, atol=1e-12)        # each far pixel covers k near ones
    assert np.all(w.sum(axis=0) <= 1 + 1e-12)                          # a near pixel is shared, not duplicated
    assert np.all((w >= 0) & (w <= 1 + 1e-12))
    # 2-D area of a far pixel = k²
    np.testing.assert_allclose(np.einsum("ir,jc->ij", w, w), ratio ** 2, atol=1e-12)
    # far pixel i starts at i·k (top-left anchoring)
    first = np.argmax(w > 0, axis=1)
    np.testing.assert_array_equal(first, np.floor(np.arange(w.shape[0]) * ratio + 1e-9).astype(int))


def test_weights_hand_values():
    np.testing.assert_allclose(area_weights(3, 1.5), [[1.0, 0.5, 0.0], [0.0, 0.5, 1.0]])
    np.testing.assert_allclose(area_weights(4, 2), [[1, 1, 0, 0], [0, 0, 1, 1]])
    np.testing.assert_array_equal(area_weights(5, 1), np.eye(5))
    w = area_weights(4, 4 / 3)
    assert w.shape == (3, 4)
    np.testing.assert_allclose(w, [[1, 1 / 3, 0, 0], [0, 2 / 3, 2 / 3, 0], [0, 0, 1 / 3, 1]], atol=1e-12)
    assert far_size(4, 4 / 3) == 3 and far_size(10, 3) == 3 and far_size(2, 2.5) == 0


@pytest.mark.parametrize("method", sorted(METHODS))
def test_ratio_one_is_identity(method):
    x = np.random.default_rng(0).normal(size=(7, 9, 3))
    out, cov = area_average(x, 1.0, method=method)
    np.testing.assert_array_equal(out, x)
    np.testing.assert_array_equal(cov, 1.0)


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("ratio", RATIOS)
def test_constant_stays_constant(ratio, method):
    x = np.full((20, 17, 3), [0.25, 0.5, 0.75])
    out, cov = area_average(x, ratio, method=method)
    assert out.shape == (int(20 / ratio + 1e-9), int(17 / ratio + 1e-9), 3)
    np.testing.assert_allclose(out, np.broadcast_to([0.25, 0.5, 0.75], out.shape), atol=1e-14)
    np.testing.assert_allclose(cov, 1.0, atol=1e-14)


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("ratio", [1.0, 2.0, 3.0, 5.0])
def test_linear_ramp_exact_at_far_centres_integer(ratio, method):
    # near pixel (r, c) holds f at its centre (r + ½, c + ½); a far pixel's mean is f at its centre
    H, W = 30, 31
    r, c = np.mgrid[0:H, 0:W] + 0.5
    f = lambda r, c: 0.3 * r - 0.7 * c + 2.0
    out, _ = area_average(f(r, c), ratio, method=method)
    rf, cf = (np.mgrid[0:out.shape[0], 0:out.shape[1]] + 0.5) * ratio
    np.testing.assert_allclose(out, f(rf, cf), atol=1e-12)


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.5])
def test_linear_ramp_non_integer(ratio):
    # the near image is piecewise constant over its pixels: far pixel = Σ_j w_ij f(j + ½) / k,
    # hand value for k = 1.5 in 1-D; pairs of far pixels straddling a shared near pixel
    # have errors of opposite sign, so the mean over far pixels is exact
    H = 12
    x = np.arange(H) + 0.5
    img = np.broadcast_to(x[:, None], (H, 6)).copy()
    out, _ = area_average(img, ratio)
    w = area_weights(H, ratio)
    np.testing.assert_allclose(out[:, 0], w @ x / ratio, atol=1e-12)
    centres = (np.arange(out.shape[0]) + 0.5) * ratio
    assert np.max(np.abs(out[:, 0] - centres)) <= 0.25 * ratio
    if ratio == 1.5:
        np.testing.assert_allclose(out[:2, 0], [(0.5 + 0.5 * 1.5) / 1.5, (0.5 * 1.5 + 2.5) / 1.5])
    period = {1.5: 2, 4 / 3: 3, 2.5: 2}[ratio]
    np.testing.assert_allclose(out[:period, 0].mean(), centres[:period].mean(), atol=1e-12)


def test_masked_average_ignores_invalid():
    rng = np.random.default_rng(1)
    x = rng.uniform(size=(6, 6))
    valid = np.ones((6, 6), bool)
    valid[0, 0] = valid[0, 1] = valid[1, 0] = False
    y = x.copy()
    y[~valid] = 1e6                                    # garbage where invalid
    out, cov = area_average(y, 2.0, valid=valid, min_coverage=0.0)
    assert out[0, 0] == pytest.approx(x[1, 1])          # only one valid pixel of four ...
    assert cov[0, 0] == pytest.approx(0.25)
    out5, _ = area_average(y, 2.0, valid=valid, min_coverage=0.25)
    assert out5[0, 0] == pytest.approx(x[1, 1])
    out6, _ = area_average(y, 2.0, valid=valid, min_coverage=0.5)
    assert np.isnan(out6[0, 0])                         # ... below the default min_coverage
    np.testing.assert_allclose(out6[1:, 1:], area_average(x, 2.0)[0][1:, 1:])
    # NaN pixels are treated as invalid, in any channel
    z = np.stack([x, x, x], -1)
    z[0, 0, 1] = np.nan
    outz, covz = area_average(z, 2.0, min_coverage=0.7)
    np.testing.assert_allclose(outz[0, 0], x[[0, 1, 1], [1, 0, 1]].mean())
    assert covz[0, 0] == pytest.approx(0.75)


def test_masked_average_non_integer_weights():
    x = np.arange(9.0).reshape(3, 3)
    valid = np.ones((3, 3), bool)
    valid[1, 1] = False
    out, cov = area_average(x, 1.5, valid=valid, min_coverage=0.0)
    w = area_weights(3, 1.5)
    ww = w[0][:, None] * w[0][None, :] * valid
    assert out[0, 0] == pytest.approx((ww * x).sum() / ww.sum())
    assert cov[0, 0] == pytest.approx(ww.sum() / 2.25)


def test_bad_input():
    with pytest.raises(ValueError, match="ratio"):
        area_weights(5, 0.9)
    with pytest.raises(ValueError, match=r"method: expected one of \['box', 'linear'\], got 'cubic'"):
        area_average(np.zeros((4, 4)), 2, method="cubic")
    with pytest.raises(ValueError, match="method"):
        area_average(np.zeros((4, 4)), 2, method=None)
    with pytest.raises(ValueError, match="ratio"):
        moment_weights(5, 0.5)
    with pytest.raises(ValueError, match="axis"):
        pixel_slope(np.zeros((4, 4)), 2)
    with pytest.raises(ValueError, match="image"):
        pixel_slope(np.zeros(4), 0)
    with pytest.raises(ValueError, match="ratio"):
        area_average(np.zeros((4, 4)), np.nan)
    with pytest.raises(ValueError, match="ratio"):
        area_average(np.zeros((4, 4)), "two")
    with pytest.raises(ValueError, match="image"):
        area_average(np.zeros(4), 2)
    with pytest.raises(ValueError, match="valid"):
        area_average(np.zeros((4, 4)), 2, valid=np.ones((3, 3), bool))
    with pytest.raises(ValueError, match="min_coverage"):
        area_average(np.zeros((4, 4)), 2, min_coverage=1.5)
    with pytest.raises(ValueError, match="n_near"):
        area_weights(-1, 2)


# ------------------------------------------------------------------ method="linear"

def test_moment_weights_hand_values():
    # M[i, j] = (hi − lo)((lo + hi)/2 − j − ½) over [i k, (i+1) k) ∩ [j, j+1)
    np.testing.assert_allclose(moment_weights(3, 1.5), [[0, -1 / 8, 0], [0, 1 / 8, 0]], atol=1e-15)
    np.testing.assert_allclose(moment_weights(4, 4 / 3), [[0, -1 / 9, 0, 0], [0, 1 / 9, -1 / 9, 0], [0, 0, 1 / 9, 0]],
                               atol=1e-12)
    for n, k in ((10, 1.0), (10, 2.0), (11, 3.0), (9, 7.0)):
        np.testing.assert_array_equal(moment_weights(n, k), 0.0)   # every near pixel wholly in or out


@pytest.mark.parametrize("ratio", RATIOS)
def test_moment_weights_integrate_t(ratio):
    n = 23
    w, m = area_weights(n, ratio), moment_weights(n, ratio)
    nf = w.shape[0]
    # ∫ t dt over far pixel i = Σ_j [W_ij (j + ½) + M_ij] = k² (i + ½)
    np.testing.assert_allclose(w @ (np.arange(n) + 0.5) + m.sum(axis=1), ratio ** 2 * (np.arange(nf) + 0.5),
                               atol=1e-11)
    # a near pixel wholly covered by the far grid has first moment 0 in total
    covered = int(np.floor(nf * ratio + 1e-9))
    np.testing.assert_allclose(m.sum(axis=0)[:covered], 0.0, atol=1e-12)
    assert np.all(np.abs(m) <= 1 / 8 + 1e-12)


def test_pixel_slope_hand_values():
    x = np.array([[0.0, 1.0, 4.0, 9.0, np.nan, 25.0, 36.0]])
    # one-sided at the border, central inside, one-sided next to the NaN, 0 at the NaN
    np.testing.assert_allclose(pixel_slope(x, 1), [[1, 2, 4, 5, 0, 11, 11]])
    np.testing.assert_allclose(pixel_slope(x.T, 0)[:, 0], [1, 2, 4, 5, 0, 11, 11])
    np.testing.assert_array_equal(pixel_slope(x, 0), 0.0)                  # one row: no neighbours
    valid = np.isfinite(x)
    valid[0, 2] = False                                                    # an invalid pixel is not used
    np.testing.assert_allclose(pixel_slope(np.nan_to_num(x, nan=-1e9), 1, valid), [[1, 1, 0, 0, 0, 11, 11]])
    np.testing.assert_array_equal(pixel_slope(np.array([[np.nan, 3.0, np.nan]]), 1), 0.0)   # isolated
    rgb = np.stack([x, 2 * x, -x], -1)
    np.testing.assert_allclose(pixel_slope(rgb, 1)[..., 1], 2 * pixel_slope(x, 1))


@pytest.mark.parametrize("ratio", [1.0, 2.0, 3.0, 4.0])
def test_linear_equals_box_at_integer_ratios(ratio):
    # every near pixel lies wholly inside one far pixel: its slope integrates to 0 and the
    # moment terms vanish, so the two methods agree bit for bit (masked, NaN and RGB included)
    rng = np.random.default_rng(7)
    x = rng.normal(size=(25, 26, 3))
    valid = rng.uniform(size=(25, 26)) > 0.2
    x[~valid] = np.nan
    for kw in ({}, {"min_coverage": 0.0}):
        b, cb = area_average(x, ratio, **kw)
        lin, cl = area_average(x, ratio, method="linear", **kw)
        np.testing.assert_array_equal(lin, b)
        np.testing.assert_array_equal(cl, cb)


def bilinear(r, c):
    return 2.0 + 0.3 * r - 0.7 * c + 0.05 * r * c


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 1.3333, 2.5, 3.7])
def test_linear_exact_for_bilinear_any_ratio(ratio):
    # the mean of a bilinear f over a near pixel is f at its centre; a far pixel's mean is f at
    # the far centre.  "linear" (slopes and mixed slope exact for bilinear f, borders included)
    # reproduces it at every ratio; "box" only at integer ratios (test_linear_ramp_non_integer)
    H, W = 30, 31
    r, c = np.mgrid[0:H, 0:W] + 0.5
    out, cov = area_average(bilinear(r, c), ratio, method="linear")
    rf, cf = (np.mgrid[0:out.shape[0], 0:out.shape[1]] + 0.5) * ratio
    np.testing.assert_allclose(out, bilinear(rf, cf), atol=1e-11)
    np.testing.assert_allclose(cov, 1.0, atol=1e-12)
    box, _ = area_average(bilinear(r, c), ratio)
    assert np.max(np.abs(box - bilinear(rf, cf))) > 0.01               # the box weights are not


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.5])
def test_linear_ramp_non_integer_linear_method(ratio):
    # the 1-D ramp of test_linear_ramp_non_integer: "linear" gives the far centres exactly
    H = 12
    img = np.broadcast_to((np.arange(H) + 0.5)[:, None], (H, 6)).copy()
    out, _ = area_average(img, ratio, method="linear")
    np.testing.assert_allclose(out[:, 0], (np.arange(out.shape[0]) + 0.5) * ratio, atol=1e-12)


def _rect_means(n, step, alpha, beta, phase):
    """Exact means of sin(α u + β v + φ) over the pixels [i s, (i+1) s)² of an n × n grid."""
    e = np.arange(n + 1) * step

    def m(w):  # mean of exp(i w t) over [e_j, e_{j+1})
        return (np.exp(1j * w * e[1:]) - np.exp(1j * w * e[:-1])) / (1j * w * step)

    return np.imag(np.exp(1j * phase) * m(alpha)[:, None] * m(beta)[None, :])


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.0])
def test_smooth_sine_against_continuous_oracle(ratio):
    # near pixels = exact means of a continuous sine over the near footprints, the oracle = its
    # exact means over the far footprints.  Box: error first order in the gradient inside a near
    # pixel (∝ 1/λ); linear: at least second order (∝ 1/λ² or better), ≪ box
    n = 72
    errs = {}
    for lam in (24.0, 48.0):
        w = 2 * np.pi / lam
        args = (w * np.cos(np.radians(30)), w * np.sin(np.radians(30)), 0.3)
        near = _rect_means(n, 1.0, *args)
        far = _rect_means(int(np.floor(n / ratio + 1e-9)), ratio, *args)
        for method in METHODS:
            errs[method, lam] = np.max(np.abs(area_average(near, ratio, method=method)[0] - far))
    if ratio == 2.0:                                                  # exact at integer ratios (and the oracle too)
        assert max(errs.values()) < 1e-12
        return
    # Box, first order: a far pixel's error is (σ_r ∂f/∂r + σ_c ∂f/∂c)/12 (σ = ±1 by far index; 0 for
    # the middle pixel of three at 4/3) — a half (third) covered near pixel has first moment ∓1/8
    # (∓1/9) — so its largest value is (|α| + |β|)/12 for the unit sine, up to (ω/2)²/6 ≈ 0.3 % (the
    # pixel-mean attenuation) and the grid's sampling of the phase.  (Measured: 0.0297 at λ = 24.)
    for lam in (24.0, 48.0):
        w = 2 * np.pi / lam
        first_order = w * (np.cos(np.radians(30)) + np.sin(np.radians(30))) / 12
        assert errs["box", lam] == pytest.approx(first_order, rel=0.03), lam
    # Linear: the slope from central differences of pixel means errs by (1/6 + 1/24) ω² ≈ 1.4 % at
    # λ = 24, and at k = 4/3 (a third of a pixel does not hold a third of its second moment) a curvature
    # term ≈ 0.056 ω ≈ 1.5 % of the first-order error remains: < 5 % at λ = 24, < 2.5 % at λ = 48
    assert errs["linear", 24.0] < 0.05 * errs["box", 24.0]
    assert errs["linear", 48.0] < 0.025 * errs["box", 48.0]
    assert 1.8 < errs["box", 24.0] / errs["box", 48.0] < 2.2          # first order: 2
    assert errs["linear", 24.0] / errs["linear", 48.0] > 3.5          # second order or better: ≥ 4


def test_linear_masked_hand_values():
    # every row is [0, 1, 4], k = 1.5: column slopes [1, 2, 3] (one-sided, central, one-sided);
    # far 0 = (0·1 + 1·½ + 2·(−⅛)) / 1.5, far 1 = (1·½ + 2·⅛ + 4·1) / 1.5
    x = np.tile([0.0, 1.0, 4.0], (3, 1))
    out, _ = area_average(x, 1.5, method="linear")
    np.testing.assert_allclose(out, [[1 / 6, 19 / 6]] * 2, atol=1e-14)
    np.testing.assert_allclose(area_average(x, 1.5)[0], [[1 / 3, 3]] * 2, atol=1e-14)
    # column 0 invalid: pixel 1 takes the one-sided slope 4 − 1 = 3 and the garbage is not used;
    # far 0 = (1·½ + 3·(−⅛)) / ½ over the valid area ½ · 1.5 (coverage ⅓)
    y = x.copy()
    y[:, 0] = 1e6
    valid = np.ones((3, 3), bool)
    valid[:, 0] = False
    out, cov = area_average(y, 1.5, valid=valid, min_coverage=0.0, method="linear")
    np.testing.assert_allclose(out, [[0.25, 3.25]] * 2, atol=1e-12)
    np.testing.assert_allclose(cov, [[1 / 3, 1.0]] * 2, atol=1e-12)
    y[:, 0] = np.nan                                                  # NaN = invalid, same result
    np.testing.assert_allclose(area_average(y, 1.5, min_coverage=0.0, method="linear")[0], out, atol=1e-12)
    assert np.isnan(area_average(y, 1.5, method="linear")[0][:, 0]).all()   # below min_coverage ½


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.5])
def test_linear_masked_ramp_is_mean_over_valid_area(ratio):
    # a linear f with holes: slopes stay exact (one-sided next to a hole), so each far pixel is the
    # exact mean of f over the valid part of its footprint: Σ area · f(centroid) / Σ area
    H, W = 14, 15
    f = lambda r, c: 1.0 + 0.4 * r - 0.25 * c
    r, c = np.mgrid[0:H, 0:W] + 0.5
    valid = np.ones((H, W), bool)
    valid[3:5, 4:7] = False
    valid[10, 2] = valid[0, 11] = valid[13, 14] = False
    x = np.where(valid, f(r, c), np.nan)
    out, cov = area_average(x, ratio, min_coverage=0.0, method="linear")
    wr, wc = area_weights(H, ratio), area_weights(W, ratio)
    (lo_r, hi_r), (lo_c, hi_c) = [
        (np.maximum(np.arange(w.shape[0])[:, None] * ratio, np.arange(n)[None]),
         np.minimum((np.arange(w.shape[0])[:, None] + 1) * ratio, np.arange(n)[None] + 1)) for w, n in ((wr, H), (wc, W))]
    expect = np.empty(out.shape)
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            area = wr[i][:, None] * wc[j][None, :] * valid
            cen = f(((lo_r[i] + hi_r[i]) / 2)[:, None], ((lo_c[j] + hi_c[j]) / 2)[None, :])
            expect[i, j] = (area * cen).sum() / area.sum() if area.sum() > 0 else np.nan
    assert np.isnan(expect).sum() == (1 if ratio == 1.5 else 0)       # k = 1.5: far (2, 3) lies in the hole
    np.testing.assert_allclose(out, expect, atol=1e-12)
    np.testing.assert_allclose(cov, area_average(x, ratio, min_coverage=0.0)[1], atol=1e-15)


@pytest.mark.parametrize("method", sorted(METHODS))
@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.0])
def test_transpose_and_channels(method, ratio):
    # the axes are treated alike (mask included) and RGB channels independently
    rng = np.random.default_rng(3)
    x = rng.normal(size=(17, 19, 3))
    valid = rng.uniform(size=(17, 19)) > 0.25
    out, cov = area_average(x, ratio, valid=valid, method=method)
    outt, covt = area_average(x.transpose(1, 0, 2), ratio, valid=valid.T, method=method)
    np.testing.assert_allclose(outt, out.transpose(1, 0, 2), atol=1e-12)
    np.testing.assert_allclose(covt, cov.T, atol=1e-15)
    np.testing.assert_allclose(area_average(x[..., 1], ratio, valid=valid, method=method)[0], out[..., 1],
                               atol=1e-13)
