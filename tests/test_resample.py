import numpy as np
import pytest

from pbrtex.resample import area_average, area_weights, far_size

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


def test_ratio_one_is_identity():
    x = np.random.default_rng(0).normal(size=(7, 9, 3))
    out, cov = area_average(x, 1.0)
    np.testing.assert_array_equal(out, x)
    np.testing.assert_array_equal(cov, 1.0)


@pytest.mark.parametrize("ratio", RATIOS)
def test_constant_stays_constant(ratio):
    x = np.full((20, 17, 3), [0.25, 0.5, 0.75])
    out, cov = area_average(x, ratio)
    assert out.shape == (int(20 / ratio + 1e-9), int(17 / ratio + 1e-9), 3)
    np.testing.assert_allclose(out, np.broadcast_to([0.25, 0.5, 0.75], out.shape), atol=1e-14)
    np.testing.assert_allclose(cov, 1.0, atol=1e-14)


@pytest.mark.parametrize("ratio", [1.0, 2.0, 3.0, 5.0])
def test_linear_ramp_exact_at_far_centres_integer(ratio):
    # near pixel (r, c) holds f at its centre (r + ½, c + ½); a far pixel's mean is f at its centre
    H, W = 30, 31
    r, c = np.mgrid[0:H, 0:W] + 0.5
    f = lambda r, c: 0.3 * r - 0.7 * c + 2.0
    out, _ = area_average(f(r, c), ratio)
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
