import numpy as np
import pytest

from conftest import FixtureSurface, block_mean, box_error_1_5, facet_centres, fixture_surface
from pbrtex import conventions as cv
from pbrtex import cps, predict, relight
from pbrtex.resample import area_average

RIG = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))
NEW = cv.light_vector(np.radians(30.0), np.radians(55.0))


def result_of(n, albedo):
    images = np.stack([albedo * np.maximum(0, n @ L)[..., None] for L in RIG])
    return cps.solve(images, RIG, dark=0.0)


def rough(shape=(24, 30), seed=0, slope=0.4):
    rng = np.random.default_rng(seed)
    n = cv.normal_from_gradient(rng.uniform(-slope, slope, shape), rng.uniform(-slope, slope, shape))
    return n, rng.uniform(0.1, 0.9, shape + (3,))


def test_ratio_one_is_identity():
    n, albedo = rough()
    res = result_of(n, albedo)
    near = relight.render(res, NEW)
    np.testing.assert_allclose(predict.direct(res, NEW, 1.0), near, atol=1e-12)
    np.testing.assert_allclose(predict.via_surface(res, NEW, 1.0), near, atol=1e-12)
    s = predict.surface(res, 1)
    np.testing.assert_allclose(s.p, res.p, atol=1e-12)
    np.testing.assert_allclose(s.albedo, res.albedo, atol=1e-12)
    assert s.valid.all() and s.ratio == 1.0


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.0, 2.5, 3.0])
def test_constant_surface_stays_constant(ratio):
    shape = (20, 23)
    n = np.broadcast_to(cv.normal_from_gradient(0.2, -0.1), shape + (3,))
    albedo = np.broadcast_to([0.3, 0.5, 0.7], shape + (3,))
    res = result_of(n, albedo)
    expect = np.array([0.3, 0.5, 0.7]) * (n[0, 0] @ NEW)
    for out in (predict.direct(res, NEW, ratio), predict.via_surface(res, NEW, ratio)):
        assert out.shape == (int(np.floor(20 / ratio + 1e-9)), int(np.floor(23 / ratio + 1e-9)), 3)
        np.testing.assert_allclose(out, np.broadcast_to(expect, out.shape), atol=1e-12)
    s = predict.surface(res, ratio)
    np.testing.assert_allclose(s.p, 0.2, atol=1e-12)
    np.testing.assert_allclose(s.q, -0.1, atol=1e-12)


@pytest.mark.parametrize("ratio", [2, 3])
def test_direct_prediction_exact_without_shadows_at_integer_ratios(ratio):
    # a far box-filter pixel is the mean of the k x k near pixels it covers (docs/DESIGN.md §2): the oracle is a
    # plain block mean, not the area weights predict.direct uses
    n, albedo = rough(shape=(36, 36), seed=4, slope=0.3)
    res = result_of(n, albedo)
    near = albedo * (n @ NEW)[..., None]
    truth_far = near.reshape(36 // ratio, ratio, 36 // ratio, ratio, 3).mean(axis=(1, 3))
    np.testing.assert_allclose(predict.direct(res, NEW, ratio), truth_far, atol=1e-12)


def test_direct_prediction_ratio_1_5_hand_worked():
    # far pixel (0, 0) covers near rows/cols [0, 1.5): weights 1, 1/2 per axis, area 2.25
    n = np.broadcast_to([0.0, 0.0, 1.0], (3, 3, 3))
    albedo = np.arange(27.0).reshape(3, 3, 3) / 27 + 0.1
    res = result_of(n, albedo)
    near = albedo * NEW[2]
    w = np.array([1.0, 0.5, 0.0])
    want00 = np.einsum("i,j,ijc->c", w, w, near) / 2.25
    want11 = np.einsum("i,j,ijc->c", w[::-1], w[::-1], near) / 2.25
    out = predict.direct(res, NEW, 1.5)
    assert out.shape == (2, 2, 3)
    np.testing.assert_allclose(out[0, 0], want00, atol=1e-12)
    np.testing.assert_allclose(out[1, 1], want11, atol=1e-12)


def _fine_images(surf: FixtureSurface, n_a: int, lights):
    """Near (A: 4 x 4 facets per pixel) images for ``lights`` and the exact far truth at ratio 1.5
    (6 x 6 facets) for NEW, from a surface finer than the near pixels (tests/conftest.py)."""
    x, y = facet_centres(4 * n_a)
    near = np.stack([block_mean(surf.radiance(x, y, L), 4) for L in lights])
    far = block_mean(surf.radiance(x, y, NEW), 6)
    return near, far


@pytest.mark.parametrize("group, seed", [("isotropic", 1), ("directional", 0), ("rough", 2)])
def test_direct_prediction_at_ratio_1_5_has_the_known_first_order_error(group, seed):
    """Near pixels that are true footprint means of a finer surface: at ratio 1.5 the box weights treat
    a half-covered near pixel as uniform, and the prediction differs from the exact far image by the
    first-order error of conftest.box_error_1_5 (derived from the analytic surface).  The neglected
    terms are of relative size (ω a)²/48 with ω a ≤ 1.04 for the second harmonic of n̂·L: ≤ 2.3 %."""
    surf = fixture_surface(group, seed)
    near, truth = _fine_images(surf, 48, RIG)
    res = cps.solve(near, RIG, dark=0.0)
    assert res.valid.all()
    err = predict.direct(res, NEW, 1.5) - truth
    est = box_error_1_5(lambda x, y: surf.radiance(x, y, NEW), 32)
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))  # noqa: E731
    assert rms(err) > 3e-4                                  # not exact: ~1e-3 of a radiance ~0.5
    assert rms(err - est) < 0.023 * rms(err), (rms(err), rms(err - est))
    # but a 2 x 2 block of far pixels covers exactly 3 x 3 whole near pixels: its mean is exact (the
    # error alternates in sign: far pixels 2m and 2m + 1 cover the two halves of near pixel 3m + 1)
    np.testing.assert_allclose(err.reshape(16, 2, 16, 2, 3).mean(axis=(1, 3)), 0.0, atol=1e-12)


@pytest.mark.parametrize("group, seed", [("isotropic", 1), ("directional", 0), ("rough", 2)])
def test_linear_reconstruction_removes_the_first_order_error(group, seed):
    """On a surface with smooth albedo, ``method="linear"`` reconstructs the radiance slope inside a near
    pixel from central differences of its neighbours; what is left is the slope's error,
    (1/6 + 1/24)(ω a)² ≤ 0.23 of the first-order error (ω a ≤ 1.04, second harmonic)."""
    s = fixture_surface(group, seed)
    smooth = FixtureSurface(s.waves, (0.5, 0.4, 0.3), (0.0, 0.0, 0.0), (1, 1))   # one albedo everywhere
    near, truth = _fine_images(smooth, 48, RIG)
    res = cps.solve(near, RIG, dark=0.0)
    box = predict.direct(res, NEW, 1.5) - truth
    lin = predict.direct(res, NEW, 1.5, method="linear") - truth
    assert np.sqrt(np.mean(lin ** 2)) < 0.23 * np.sqrt(np.mean(box ** 2))


def test_surface_prediction_footprint_means():
    n, albedo = rough(seed=2)
    res = result_of(n, albedo)
    s = predict.surface(res, 2)
    np.testing.assert_allclose(s.p[1, 2], res.p[2:4, 4:6].mean(), atol=1e-12)
    np.testing.assert_allclose(s.q[1, 2], res.q[2:4, 4:6].mean(), atol=1e-12)
    np.testing.assert_allclose(s.albedo[1, 2], res.albedo[2:4, 4:6].mean(axis=(0, 1)), atol=1e-12)
    np.testing.assert_allclose(s.normal, cv.normal_from_gradient(s.p, s.q))
    np.testing.assert_allclose(predict.via_surface(res, NEW, 2),
                               s.albedo * np.maximum(0, s.normal @ NEW)[..., None], atol=1e-12)


def test_invalid_near_pixels_masked():
    n, albedo = rough(seed=3)
    images = np.stack([albedo * np.maximum(0, n @ L)[..., None] for L in RIG])
    images[:2, 0:2, 0:2] = 0.0          # far pixel (0, 0) of ratio 2: all four near pixels invalid
    images[:2, 2, 2] = 0.0              # far pixel (1, 1): one of four invalid
    res = cps.solve(images, RIG, dark=0.0)
    assert res.valid.sum() == res.valid.size - 5
    d = predict.direct(res, NEW, 2)
    v = predict.via_surface(res, NEW, 2)
    s = predict.surface(res, 2)
    assert np.all(np.isnan(d[0, 0])) and np.all(np.isnan(v[0, 0])) and not s.valid[0, 0]
    near = relight.render(res, NEW)
    np.testing.assert_allclose(d[1, 1], np.nanmean(near[2:4, 2:4].reshape(-1, 3), axis=0), atol=1e-12)
    assert s.coverage[1, 1] == pytest.approx(0.75) and s.valid[1, 1]
    assert np.isnan(predict.direct(res, NEW, 2, min_coverage=0.8)[1, 1]).all()
    assert np.isfinite(d[1:, 1:]).all()


@pytest.mark.parametrize("ratio", [1.5, 4 / 3, 2.0])
def test_method_passed_through(ratio):
    n, albedo = rough(shape=(24, 24), seed=6, slope=0.3)
    images = np.stack([albedo * np.maximum(0, n @ L)[..., None] for L in RIG])
    images[:2, 5, 7] = 0.0                                            # one invalid near pixel
    res = cps.solve(images, RIG, dark=0.0)
    near = relight.render(res, NEW)
    d = predict.direct(res, NEW, ratio, method="linear")
    np.testing.assert_allclose(d, area_average(near, ratio, valid=res.valid, method="linear")[0], atol=1e-12)
    s = predict.surface(res, ratio, method="linear")
    for attr in ("p", "q", "albedo"):
        np.testing.assert_allclose(getattr(s, attr),
                                   area_average(getattr(res, attr), ratio, valid=res.valid, method="linear")[0],
                                   atol=1e-12)
    np.testing.assert_allclose(predict.via_surface(res, NEW, ratio, method="linear"),
                               relight.render(s, NEW), atol=1e-12)
    box = predict.direct(res, NEW, ratio)
    if ratio == 2.0:                                                  # identical at integer ratios
        np.testing.assert_array_equal(d, box)
        np.testing.assert_array_equal(s.p, predict.surface(res, ratio).p)
    else:
        assert np.nanmax(np.abs(d - box)) > 1e-3


def test_psf():
    x = np.full((12, 13, 3), 0.4)
    x[5, 6] = np.nan
    for psf in (1.2, np.ones((3, 5))):
        y = predict.apply_psf(x, psf)
        assert np.isnan(y[5, 6]).all()
        np.testing.assert_allclose(y[np.isfinite(y)], 0.4, atol=1e-12)   # NaN-aware, borders too
    z = np.random.default_rng(0).uniform(size=(8, 8))
    np.testing.assert_allclose(predict.apply_psf(z, np.array([[0, 0, 0], [0, 2.0, 0], [0, 0, 0]])), z)
    np.testing.assert_allclose(predict.apply_psf(z, 0.0), z)
    np.testing.assert_allclose(predict.apply_psf(z, None), z)
    # a blur preserves the mean of a periodic-free interior impulse
    imp = np.zeros((21, 21))
    imp[10, 10] = 1
    assert predict.apply_psf(imp, 1.5).sum() == pytest.approx(1.0, abs=1e-6)
    # through the predictors
    n, albedo = rough(seed=5)
    res = result_of(n, albedo)
    np.testing.assert_allclose(predict.direct(res, NEW, 2, psf=1.0),
                               predict.apply_psf(predict.direct(res, NEW, 2), 1.0))


def test_bad_input():
    n, albedo = rough()
    res = result_of(n, albedo)
    for f in (predict.direct, predict.via_surface):
        with pytest.raises(ValueError, match="ratio"):
            f(res, NEW, 0.5)
        with pytest.raises(ValueError, match="light"):
            f(res, -NEW, 2)
        with pytest.raises(ValueError, match="result"):
            f(object(), NEW, 2)
        with pytest.raises(ValueError, match="psf"):
            f(res, NEW, 2, psf=-1.0)
        with pytest.raises(ValueError, match="psf"):
            f(res, NEW, 2, psf=np.ones(3))
        with pytest.raises(ValueError, match="min_coverage"):
            f(res, NEW, 2, min_coverage=2.0)
        with pytest.raises(ValueError, match=r"method: expected one of \['box', 'linear'\]"):
            f(res, NEW, 2, method="bilinear")
    with pytest.raises(ValueError, match="ratio"):
        predict.surface(res, 0.99)
    with pytest.raises(ValueError, match="ratio"):
        predict.surface(res, np.inf)
    with pytest.raises(ValueError, match="method"):
        predict.surface(res, 2, method="Box")
