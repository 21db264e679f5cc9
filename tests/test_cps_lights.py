"""Light vectors written with rounding (norms 1 ± 4·10⁻⁵, as shipped with a public real capture) are accepted
by cps and relight and act as the unit vectors they stand for; a norm far from 1 is refused by name."""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps, relight

RIG = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))
ROUNDED = RIG * np.array([1 + 4e-5, 1 - 4e-5, 1 + 3e-5, 1 - 2e-5])[:, None]


def scene(shape=(9, 11), seed=0):
    rng = np.random.default_rng(seed)
    n = cv.normal_from_gradient(rng.uniform(-0.5, 0.5, shape), rng.uniform(-0.5, 0.5, shape))
    albedo = rng.uniform(0.1, 0.9, shape + (3,))
    images = np.stack([albedo * np.maximum(0.0, n @ L)[..., None] for L in RIG])
    images *= rng.uniform(0.3, 1.0, (4,) + shape + (1,)) ** (rng.uniform(size=(4,) + shape + (1,)) < 0.2)
    return images + rng.normal(0.0, 0.003, images.shape)   # shadows and noise: every code path


@pytest.mark.parametrize("method", ["least_squares", "barsky_petrou", "robust"])
def test_rounded_lights_give_the_result_of_the_unit_lights(method):
    assert np.abs(np.linalg.norm(ROUNDED, axis=1) - 1).max() == pytest.approx(4e-5, rel=1e-6)
    images = scene()
    ref = cps.solve(images, RIG, method=method)
    res = cps.solve(images, ROUNDED, method=method)
    np.testing.assert_allclose(np.linalg.norm(res.lights, axis=1), 1.0, rtol=0, atol=4e-16)
    np.testing.assert_allclose(res.lights, RIG, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(res.code, ref.code)
    if method != "least_squares":   # the rejections are exercised too
        assert len(np.unique(ref.code)) > 3
    for f in ("albedo", "normal", "p", "q", "residual"):
        np.testing.assert_allclose(getattr(res, f), getattr(ref, f), rtol=1e-12, atol=1e-13, err_msg=f)


def test_unit_lights_are_used_bit_for_bit():
    assert np.array_equal(cps.validate_lights(RIG), RIG)
    assert np.array_equal(cps.solve(scene(), RIG).lights, RIG)


def test_far_from_unit_is_refused_by_name():
    bad = RIG.copy()
    bad[2] *= 1.1
    with pytest.raises(ValueError, match=r"lights: light vectors must be unit length .*light 2 has norm 1\.1\b"):
        cps.solve(scene(), bad)
    with pytest.raises(ValueError, match=r"lights: .*light 0 has norm 1\.002"):
        cps.validate_lights(RIG * 1.002)


def test_relight_accepts_rounded_lights():
    images = scene()
    res = cps.solve(images, RIG, method="least_squares")
    for L, Lr in zip(RIG, ROUNDED):
        np.testing.assert_allclose(relight.render(res, Lr), relight.render(res, L), rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match=r"light: .*norm 1\.1"):
        relight.render(res, RIG[0] * 1.1)
