import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps, relight

RIG = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))


def scene(seed=0, shape=(9, 11)):
    rng = np.random.default_rng(seed)
    n = cv.normal_from_gradient(rng.uniform(-0.5, 0.5, shape), rng.uniform(-0.5, 0.5, shape))
    albedo = rng.uniform(0.1, 0.9, shape + (3,))
    images = np.stack([albedo * np.maximum(0, n @ L)[..., None] for L in RIG])
    return n, albedo, images


def test_photometric_lights_reproduce_inputs():
    n, albedo, images = scene()
    res = cps.solve(images, RIG)
    for k, L in enumerate(RIG):
        np.testing.assert_allclose(relight.render(res, L), images[k], atol=1e-12)


def test_shadowed_input_renders_unshadowed():
    n, albedo, images = scene(1)
    clean = images.copy()
    images[2, 3:5, 3:5] = 0.0                    # cast shadow, recovered from three images
    res = cps.solve(images, RIG)
    np.testing.assert_allclose(relight.render(res, RIG[2]), clean[2], atol=1e-12)


def test_new_light_hand_value_and_attached_shadow():
    # flat facet, albedo (0.2, 0.4, 0.6): I = ρ sin ε for any tilt
    n = np.broadcast_to([0.0, 0.0, 1.0], (2, 3, 3))
    albedo = np.broadcast_to([0.2, 0.4, 0.6], (2, 3, 3))
    images = np.stack([albedo * (n @ L)[..., None] for L in RIG])
    res = cps.solve(images, RIG)
    L = cv.light_vector(np.radians(37.0), np.radians(30.0))
    np.testing.assert_allclose(relight.render(res, L), albedo * 0.5, atol=1e-12)
    # a steep facet facing away from a grazing light renders 0, not negative
    out = relight.render_maps(cv.normal_from_gradient(np.full((1, 1), 2.0), np.zeros((1, 1))), np.ones((1, 1, 3)),
                              cv.light_vector(0.0, np.radians(10.0)))
    assert np.all(out == 0.0)


def test_invalid_pixels_are_nan():
    n, albedo, images = scene(2)
    images[0, 1, 1] = 0.0
    images[1, 1, 1] = 0.0
    res = cps.solve(images, RIG)
    out = relight.render(res, RIG[0])
    assert np.all(np.isnan(out[1, 1])) and np.isfinite(np.delete(out.reshape(-1, 3), 1 * 11 + 1, 0)).all()


def test_bad_light():
    n, albedo, images = scene()
    res = cps.solve(images, RIG)
    with pytest.raises(ValueError, match="light.*shape"):
        relight.render(res, RIG)
    with pytest.raises(ValueError, match="light.*unit"):
        relight.render(res, 2 * RIG[0])
    with pytest.raises(ValueError, match="light.*horizon"):
        relight.render(res, RIG[0] * [1, 1, -1])
    with pytest.raises(ValueError, match="light.*NaN"):
        relight.render(res, [np.nan, 0, 1])
    with pytest.raises(ValueError, match="result"):
        relight.render(object(), RIG[0])
    with pytest.raises(ValueError, match="albedo"):
        relight.render_maps(n, albedo[:3], RIG[0])
    with pytest.raises(ValueError, match="valid"):
        relight.render_maps(n, albedo, RIG[0], valid=np.ones((2, 2), bool))
