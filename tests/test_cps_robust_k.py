"""The ``robust_k`` method of pbrtex.cps: trimmed least squares for any K ≥ 4 lights.

Oracles: images rendered analytically here (``ρ max(0, n̂·L)`` with a cast-shadow mask built by hand and an
additive highlight), whose true normals are known exactly; a Lambertian pixel with at least 3 unshadowed,
unhighlighted lights is then recovered exactly by the least-squares fit on those lights."""

import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps
from pbrtex.cps import Reason
from pbrtex.cps.robust_k import fit_inliers
from pbrtex.registry import CPS_METHODS


def many_lights(k):
    """K lights, tilts evenly spaced (offset 7°), elevations cycling through 30, 40, 50, 60°."""
    tilts = np.radians(7.0 + 360.0 * np.arange(k) / k)
    elev = np.radians(np.array([30.0, 40.0, 50.0, 60.0])[np.arange(k) % 4])
    return cv.light_vector(tilts, elev)


def angle_deg(a, b):
    c = np.sum(a * b, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def sphere_field(lights, n=40, seed=0):
    """Spherical caps on a plane (heights of spheres of radius 9 px centred 3 px below the plane), the exact
    per-pixel normal (pixel centres), an albedo ramp, the Lambertian images ``ρ max(0, n̂·L)`` with every
    pixel within 6 px of a cap on the side away from light k set to 0 in image k when its cap is between it
    and the light (a cast-shadow mask built by hand: the plane pixels at distance 9..13 px from a centre, in
    the half-plane facing away from light k), and an additive white highlight of 0.3 on the first 3 lights
    over a disc of the first cap."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n] + 0.5
    R, depth = 9.0, 3.0
    centres = [(12.0, 12.0), (28.0, 27.0)]
    h = np.zeros((n, n))
    nrm = np.zeros((n, n, 3))
    nrm[..., 2] = 1.0
    for cy, cx in centres:
        r2 = (yy - cy) ** 2 + (xx - cx) ** 2
        z = np.sqrt(np.maximum(R ** 2 - r2, 0.0)) - depth
        cap = z > h
        h = np.where(cap, z, h)
        v = np.stack([xx - cx, -(yy - cy), z + depth], axis=-1) / R   # world x right, y up
        nrm = np.where(cap[..., None], v, nrm)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    albedo = np.stack([0.4 + 0.3 * xx / n, 0.5 + 0.0 * xx, 0.6 - 0.2 * yy / n], axis=-1)
    shading = np.maximum(0.0, np.einsum("hwx,kx->khw", nrm, lights))
    cast = np.zeros(shading.shape, bool)
    for k, L in enumerate(lights):
        away = np.array([-L[0], L[1]]) / np.hypot(L[0], L[1])        # (col, row) direction away from the light
        for cy, cx in centres:
            d = np.stack([xx - cx, yy - cy], axis=-1)
            r = np.hypot(d[..., 0], d[..., 1])
            cast[k] |= (h == 0) & (r > np.sqrt(R ** 2 - depth ** 2)) & (r < 13.0) & (d @ away > 0.5 * r)
    images = albedo[None] * (shading * ~cast)[..., None]
    high = np.zeros(shading.shape, bool)
    cy, cx = centres[0]
    high[:3] = ((yy - cy) ** 2 + (xx - cx) ** 2 < 16.0)[None]
    images = images + 0.3 * high[..., None]
    attached = np.einsum("hwx,kx->khw", nrm, lights) <= 0
    good = ~(cast | high | attached)                                   # (K, H, W): Lambertian, lit, exact
    del rng
    return images, nrm, good


def test_registered_for_any_k_at_least_4():
    entry = CPS_METHODS.get("robust_k")
    assert entry.accepts(4) and entry.accepts(24) and not entry.accepts(3)
    with pytest.raises(ValueError, match="robust_k"):
        cps.solve(np.ones((3, 2, 2, 3)), many_lights(3), method="robust_k")


@pytest.mark.parametrize("k", [8, 16])
def test_sphere_field_many_lights_exact_where_three_clean(k):
    """Every pixel with at least 4 clean lights is recovered to ≤ 0.5° (exactly, up to rounding, where its
    outliers are all left out); least squares on all images errs by more there."""
    lights = many_lights(k)
    images, nrm, good = sphere_field(lights)
    res = cps.solve(images, lights, method="robust_k", noise=None)
    ls = cps.solve(images, lights, method="least_squares")
    n_good = good.sum(axis=0)
    some_bad = n_good < k
    test = (n_good >= 4) & some_bad
    assert test.sum() > 200
    err = angle_deg(res.normal, nrm)
    err_ls = angle_deg(ls.normal, nrm)
    assert res.valid[test].mean() > 0.97
    tv = test & res.valid
    assert np.percentile(err[tv], 95) <= 0.5
    assert np.median(err_ls[test]) > 2.0 and np.mean(err_ls[test]) > 4 * max(np.mean(err[tv]), 0.1)
    # the pixels with no outlier use every image, exactly
    clean = n_good == k
    assert np.all(res.code[clean] == 0) and np.max(err[clean]) < 1e-5   # arccos rounding near 1
    # several images left out: reason SUBSET (code 100), a valid reason
    assert np.any(res.code[test] == cps.encode_code(Reason.SUBSET))
    assert set(np.unique(res.code[res.valid] // 10)) <= {int(r) for r in cps.core.VALID_REASONS}


def test_images_left_out_are_the_outliers():
    """The images each pixel leaves out are its shadowed (dark) and highlighted ones: of the left-out pairs,
    ≥ 95 % are truly bad, and the highlighted pairs (brighter than the fit) are named highlights."""
    lights = many_lights(12)
    images, nrm, good = sphere_field(lights)
    fit = fit_inliers(images, lights, white=cps.white_level(images))
    px = good.sum(axis=0) >= 4
    out = ~fit.used & px[None]
    assert (out & ~good).sum() / out.sum() >= 0.95
    high_pairs = np.zeros_like(good)
    high_pairs[:3] = (images[:3].min(axis=-1) > 0.3)            # the highlight disc is brighter than 0.3 + 0
    named = (fit.why == 4) & high_pairs & px[None]
    assert named.sum() >= 0.9 * (high_pairs & px[None] & ~fit.used).sum() > 0


def test_k4_one_shadow_solved_and_neighbourhood_rejects_second_partial_shadow():
    """K = 4: a plane pixel fully shadowed for light 0 is solved from the others exactly (code 10); a pixel
    whose other images include one (light 1) that is deeply dark next door is SUSPECT; a partial cast shadow
    on light 2 alone (its residual names image 2: darker relative to its prediction than image 0) is solved
    without it."""
    rig = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))
    n = np.array([0.0, 0.0, 1.0])
    g = 0.5 * np.maximum(0.0, rig @ n)                           # (4,) unshadowed plane
    px = np.tile(g, (7, 1))                                      # 7 pixels in a row
    px[0, 0] = 0.0                                               # fully shadowed for light 0
    px[2, 0] = 0.0
    px[3, 1] = 0.0                                               # pixel 3: light 1 deeply dark ...
    px[2, 1] *= 0.6                                              # ... and pixel 2 partly shadowed for it
    px[6, 2] *= 0.7                                              # partial shadow of light 2 alone
    images = np.repeat(px.T[:, None, :, None], 3, axis=-1)      # (4, 1, 7, 3)
    res = cps.solve(images, rig, method="robust_k", noise=None)
    img, reason = res.rejected()
    assert reason[0, 0] == Reason.DARK and img[0, 0] == 0
    np.testing.assert_allclose(res.normal[0, 0], n, atol=1e-12)
    assert reason[0, 2] == Reason.SUSPECT and not res.valid[0, 2]
    assert reason[0, 6] == Reason.RESIDUAL_SHADOW and img[0, 6] == 2
    np.testing.assert_allclose(res.normal[0, 6], n, atol=1e-12)
    # without the neighbourhood test pixel 2 is solved from images 1-3, and its normal is off
    res0 = cps.solve(images, rig, method="robust_k", noise=None, support=0)
    assert res0.valid[0, 2] and angle_deg(res0.normal[0, 2], n) > 5.0


def test_k4_highlight_left_out():
    """K = 4: an additive highlight on image 1 of a facet tilted toward light 1's half-vector is named a
    highlight (code 41) and the normal is exact."""
    rig = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))
    half = rig[1] + np.array([0.0, 0.0, 1.0])
    n = half / np.linalg.norm(half)
    g = 0.5 * np.maximum(0.0, rig @ n)
    g[1] += 0.2
    images = np.repeat(g[:, None, None, None], 3, axis=-1) * np.ones((4, 2, 2, 3))
    res = cps.solve(images, rig, method="robust_k", noise=None)
    assert np.all(res.code == cps.encode_code(Reason.RESIDUAL_HIGHLIGHT, 1))
    np.testing.assert_allclose(res.normal, np.broadcast_to(n, (2, 2, 3)), atol=1e-12)


def test_consistent_dark_image_is_used_again():
    """A lit image below ``dark`` times the median (grazing light) that the fit of the others predicts is used:
    all images, code 0, exact."""
    lights = many_lights(8)
    p, q = 0.5, 0.0                                              # steep facet: the light behind it is dim
    n = cv.normal_from_gradient(np.float64(p), np.float64(q))
    g = 0.6 * (lights @ n)
    assert np.all(g > 0) and np.any(g < cps.DEFAULT_DARK * np.median(g))
    images = np.repeat(g[:, None, None, None], 3, axis=-1) * np.ones((8, 3, 3, 3))
    res = cps.solve(images, lights, method="robust_k", noise=None)
    assert np.all(res.code == 0)
    np.testing.assert_allclose(res.normal[0, 0], n, atol=1e-12)


def test_noise_estimate_many_lights_matches_shot_noise():
    """estimate_noise for K = 12 on unshadowed shot-noise data: within 10 % of the true a (statistical bound:
    the quartile of 6400 chi-square values has a relative standard error under 3 %)."""
    rng = np.random.default_rng(3)
    lights = many_lights(12)
    p, q = rng.uniform(-0.3, 0.3, (2, 80, 80))
    n = cv.normal_from_gradient(p, q)
    clean = 0.6 * np.einsum("hwx,kx->khw", n, lights)[..., None] * np.ones(3)
    a = 1.0 / 4000.0
    noisy = clean + rng.standard_normal(clean.shape) * np.sqrt(a * clean)
    est, b = cps.estimate_noise(noisy, lights)
    assert b == 0.0 and abs(est / a - 1.0) < 0.1
    assert cps.estimate_noise(clean, lights)[0] < 1e-20


def test_options_checked():
    lights = many_lights(6)
    images = np.ones((6, 2, 2, 3)) * 0.3
    for bad in (dict(support=-1), dict(support=1.5), dict(deep=2.0), dict(residual=-1.0),
                dict(significance=np.nan), dict(highlight_angle=3.0)):
        with pytest.raises(ValueError, match=next(iter(bad))):
            cps.solve(images, lights, method="robust_k", noise=None, **bad)
    with pytest.raises(ValueError, match="unknown"):
        cps.solve(images, lights, method="robust_k", ambiguous="invalid")


def test_block_solve_equals_one_solve(monkeypatch):
    """Solved in row blocks overlapping by the support radius: the same result."""
    lights = many_lights(6)
    images, _, _ = sphere_field(lights)
    one = cps.solve(images, lights, method="robust_k", noise=None, support=2)
    monkeypatch.setattr(cps, "_BLOCK_PIXELS", 40 * 7)
    blocks = cps.solve(images, lights, method="robust_k", noise=None, support=2)
    np.testing.assert_array_equal(one.code, blocks.code)
    np.testing.assert_array_equal(one.normal, blocks.normal)
