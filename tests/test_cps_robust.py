"""The ``robust`` 4-source method of pbrtex.cps: noise-aware residual, neighbourhood evidence, highlights."""

import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps, sensor
from pbrtex.cps import Reason

E55 = np.radians(55.0)
RIG = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), E55)


def facet_pixel(gradients, rho, lit):
    """Grey images (4,) of one camera pixel made of equal-area flat facets: the mean over the facets of
    ``ρ max(0, n̂·L_k) lit[k, facet]`` (a box filter over the footprint, docs/DESIGN.md §2), and the direction of the
    footprint mean of ρ n̂ (what photometric stereo recovers from unshadowed images)."""
    nf = np.array([cv.normal_from_gradient(np.float64(p), np.float64(q)) for p, q in gradients])
    g = np.array([np.mean(rho * np.maximum(0.0, nf @ L) * lit[k]) for k, L in enumerate(RIG)])
    b = rho * nf.mean(axis=0)
    return g, b / np.linalg.norm(b)


def rgb(grey):
    """(4, H, W) grey → (4, H, W, 3) grey RGB."""
    return np.repeat(np.asarray(grey, np.float64)[..., None], 3, axis=-1)


def angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


FACETS = [(0.25, 0.1), (0.35, 0.05), (0.2, 0.15), (0.3, 0.2)]


def test_noiseless_lambertian_exact():
    # smooth random normals and albedos, no shadow, no noise: every pixel uses all four images, exactly
    rng = np.random.default_rng(0)
    p, q = rng.uniform(-0.3, 0.3, (2, 12, 14))
    n = cv.normal_from_gradient(p, q)
    albedo = rng.uniform(0.1, 0.9, (12, 14, 3))
    images = np.stack([albedo * (n @ L)[..., None] for L in RIG])
    res = cps.solve(images, RIG, method="robust")
    assert res.method == "robust"
    assert np.all(res.code == 0) and res.valid.all()
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)
    np.testing.assert_allclose(res.p, p, atol=1e-12)
    # with a noise model the same exact data are still consistent
    res = cps.solve(images, RIG, method="robust", noise=cps.noise_model(4000.0, 2.0))
    assert np.all(res.code == 0)


def test_partial_shadow_rejected_where_barsky_petrou_keeps_it():
    """A pixel of four facets, 60 % of one facet in cast shadow for light 2 (tilt 180°), between a pixel
    fully shadowed for light 2 and a lit one.  Its relative residual (0.047) is under Barsky–Petrou's 0.08,
    so barsky_petrou uses all four images and its normal is degrees off; robust sees the residual and the
    dark image 2 next door: it declares the pixel ambiguous (default) or, with ambiguous="support",
    rejects image 2 and recovers the footprint-mean direction exactly."""
    lit = np.ones((4, 4))
    lit[2, 0] = 0.4
    g_part, b_dir = facet_pixel(FACETS, 0.6, lit)
    rel = abs(g_part @ cps.null_vector(RIG)) / g_part.sum()
    assert 0.04 < rel < cps.DEFAULT_RESIDUAL
    g_lit, b_lit = facet_pixel(FACETS, 0.6, np.ones((4, 4)))
    g_dark = g_lit.copy()
    g_dark[2] = 0.0                        # fully shadowed for light 2
    images = rgb(np.stack([g_dark, g_part, g_lit], axis=1)[:, None, :])     # (4, 1, 3, 3)

    bp = cps.solve(images, RIG, method="barsky_petrou")
    assert bp.code[0, 1] == 0 and angle_deg(bp.normal[0, 1], b_dir) > 3.0

    # (the crevice test is off: with three pixels the dark one is darker than the window median)
    rob = cps.solve(images, RIG, method="robust", noise=None, crevice=0.0)
    img, reason = rob.rejected()
    assert reason[0, 0] == Reason.DARK and img[0, 0] == 2
    assert reason[0, 1] == Reason.AMBIGUOUS and not rob.valid[0, 1]
    assert rob.code[0, 2] == 0

    sup = cps.solve(images, RIG, method="robust", noise=None, ambiguous="support", crevice=0.0)
    img, reason = sup.rejected()
    assert reason[0, 1] == Reason.RESIDUAL_SHADOW and img[0, 1] == 2
    np.testing.assert_allclose(sup.normal[0, 1], b_dir, atol=1e-12)
    np.testing.assert_allclose(sup.normal[0, 2], b_lit, atol=1e-12)


def test_partial_shadow_without_neighbours_is_not_named():
    """A pixel alone, of steeper facets (no 3-light normal near a half-vector, so no highlight explains
    the excess side either), partly shadowed for light 2: nothing tells image 2 from the opposite image 0
    (both darken the residual alike), so "support" does not guess; Barsky–Petrou keeps all four images."""
    facets = [(0.55, 0.3), (0.65, 0.25), (0.5, 0.35), (0.6, 0.4)]
    lit = np.ones((4, 4))
    lit[2, 0] = 0.4
    g, b_dir = facet_pixel(facets, 0.6, lit)
    images = rgb(g[:, None, None])
    res = cps.solve(images, RIG, method="robust", noise=None, ambiguous="support")
    assert res.code[0, 0] == cps.encode_code(Reason.AMBIGUOUS)
    bp = cps.solve(images, RIG, method="barsky_petrou")
    assert bp.code[0, 0] == 0 and angle_deg(bp.normal[0, 0], b_dir) > 3.0


def test_highlight_found_without_colour_evidence():
    """A grey pixel whose normal is 4.6° from the half-vector of light 0 and view, with a white specular
    excess of 0.15 in image 0.  The colour cue cannot help (grey albedo, white light), so Barsky–Petrou
    prefers a shadow in another image and gets the normal wrong; with no dark image nearby, robust takes
    the highlight and recovers the normal exactly."""
    h0 = RIG[0] + [0.0, 0.0, 1.0]
    n = h0 / np.linalg.norm(h0) + np.array([0.0, 0.08, 0.0])
    n /= np.linalg.norm(n)
    g = 0.5 * (RIG @ n)
    g[0] += 0.15
    images = rgb(g[:, None, None])
    bp = cps.solve(images, RIG, method="barsky_petrou")
    assert bp.rejected()[1][0, 0] == Reason.RESIDUAL_SHADOW and angle_deg(bp.normal[0, 0], n) > 10
    rob = cps.solve(images, RIG, method="robust", noise=None)
    assert rob.code[0, 0] == cps.encode_code(Reason.RESIDUAL_HIGHLIGHT, 0)
    np.testing.assert_allclose(rob.normal[0, 0], n, atol=1e-12)
    np.testing.assert_allclose(rob.albedo[0, 0], 0.5, atol=1e-12)
    # a dark image next to it makes the shadow explanations plausible: no highlight is taken
    dark = 0.5 * (RIG @ n)
    dark[1] = 0.0
    strip = rgb(np.stack([g, dark], axis=1)[:, None, :])
    assert cps.solve(strip, RIG, method="robust", noise=None).rejected()[1][0, 0] != Reason.RESIDUAL_HIGHLIGHT


def test_noise_model_closed_form():
    assert cps.noise_model(4000.0, 2.0) == pytest.approx((1 / 4000, (2 / 4000) ** 2), rel=1e-15)
    assert cps.noise_model(1000.0, 0.0, exposure=2.0) == pytest.approx((1 / 2000, 0.0))
    assert cps.noise_model(None, 0.01, exposure=0.5) == pytest.approx((0.0, 0.02 ** 2))


def test_noise_model_matches_the_sensor():
    """Per channel var(I) = a·I + b of noise_model against pbrtex.sensor's own noise, at two levels.
    The sample variance of N values has relative standard error √(2/N) (Gaussian approximation of the
    Poisson counts, which hold ~ 1000 electrons here); N = 200 000 gives 0.32 %, bound 5σ = 1.6 %."""
    rng = np.random.default_rng(1)
    gain, read, exposure = 3000.0, 5.0, 1.5
    a, b = cps.noise_model(gain, read, exposure)
    for level in (0.2, 0.6):
        x = sensor.apply(np.full((200_000,), level), rng, gain=gain, read_noise=read, exposure=exposure)
        var = np.var(x.astype(np.float64), ddof=1)
        assert var == pytest.approx(a * level + b, rel=5 * np.sqrt(2 / x.size))


def test_residual_threshold_scales_with_the_noise_model():
    """σ_r for the symmetric rig: w = (1, −1, 1, −1), var(g_k) = (a g_k + b)/3, so
    σ_r² = (a Σ_k g_k + 4 b)/3.  A flat grey pixel darkened by d in image 1 has |r| = d: with the relative
    floor off it is consistent (code 0) for d just under significance·σ_r and inconsistent just above."""
    a, b = 1e-3, 4e-6
    base = np.full(4, 0.5 * np.sin(E55))
    for z in (2.0, 3.0):
        for eps, consistent in ((-1e-4, True), (1e-4, False)):
            # σ_r depends on g through Σg, which d changes: solve d = z·σ_r(d) by fixed point
            d = 0.0
            for _ in range(50):
                d = z * np.sqrt((a * (base.sum() - d) + 4 * b) / 3)
            g = base.copy()
            g[1] -= d * (1 + eps)
            res = cps.solve(rgb(g[:, None, None]), RIG, method="robust", noise=(a, b), significance=z,
                            residual=0.0, crevice=0.0)
            assert (res.code[0, 0] == 0) == consistent, (z, eps)


def test_significance_zero_and_noiseless_floor():
    # without a noise model only the relative floor decides; a residual under it keeps all four images
    g = np.full(4, 0.4)
    g[0] += 0.4 * 4 * 5e-4               # relative residual 5e-4
    images = rgb(g[:, None, None])
    assert cps.solve(images, RIG, method="robust", noise=None, residual=1e-3).code[0, 0] == 0
    assert cps.solve(images, RIG, method="robust", noise=None, residual=1e-4).code[0, 0] != 0


def test_one_dark_image_with_a_second_dark_image_nearby_is_suspect():
    # two pixels: the left one has image 0 dark, the right one image 1 dark: each sees the other's dark
    # image next to it, so neither trusts its three-light solution; without support both are DARK
    rng = np.random.default_rng(2)
    n = cv.normal_from_gradient(rng.uniform(-0.2, 0.2, (1, 2)), rng.uniform(-0.2, 0.2, (1, 2)))
    g = np.stack([0.5 * (n @ L) for L in RIG])
    g[0, 0, 0] = 0.0
    g[1, 0, 1] = 0.0
    res = cps.solve(rgb(g), RIG, method="robust")
    assert np.all(res.rejected()[1] == Reason.SUSPECT) and not res.valid.any()
    res = cps.solve(rgb(g), RIG, method="robust", support=0)
    img, reason = res.rejected()
    assert np.all(reason == Reason.DARK) and img.tolist() == [[0, 1]]
    np.testing.assert_allclose(res.normal, n, atol=1e-12)


def test_crevice_test():
    """A consistent pixel much darker than its 5 × 5 neighbourhood is rejected only with shadow evidence
    (here: a dark image next to it); a dark spot of albedo alone is kept."""
    H = W = 7
    n = np.broadcast_to(cv.normal_from_gradient(np.float64(0.1), np.float64(0.05)), (H, W, 3))
    albedo = np.full((H, W), 0.6)
    albedo[3, 3] = 0.2                     # dark spot: Σg at 1/3 of the neighbourhood median
    g = np.stack([albedo * (n @ L) for L in RIG])
    assert np.all(cps.solve(rgb(g), RIG, method="robust").code == 0)
    g[2, 3, 4] = 0.0                       # a pixel next to the spot is dark in image 2
    res = cps.solve(rgb(g), RIG, method="robust")
    assert res.code[3, 3] == cps.encode_code(Reason.SUSPECT)
    assert cps.solve(rgb(g), RIG, method="robust", crevice=0.0).code[3, 3] == 0


def test_estimate_noise():
    """Shot noise var(I_c) = a·I_c on unshadowed pixels: the lower-quartile estimate of a.  The sample
    quartile q̂ of |z| (z ~ N(0, a)) over N pixels has standard deviation √(p(1−p)/N) / f(q) with
    f = 2φ(Φ⁻¹(0.625)) the density of |Z| there (p = 0.25): 0.3 % of q for N = 40 000, so 0.6 % of a;
    bound 5σ = 3 %."""
    rng = np.random.default_rng(3)
    H, W = 200, 200
    n = cv.normal_from_gradient(rng.uniform(-0.3, 0.3, (H, W)), rng.uniform(-0.3, 0.3, (H, W)))
    albedo = rng.uniform(0.2, 0.8, (H, W, 3))
    clean = np.stack([albedo * (n @ L)[..., None] for L in RIG])
    a = 2e-4
    noisy = clean + rng.standard_normal(clean.shape) * np.sqrt(a * clean)
    est, b = cps.estimate_noise(noisy, RIG)
    assert b == 0.0
    assert est == pytest.approx(a, rel=0.03)
    assert cps.estimate_noise(clean, RIG) == pytest.approx((0.0, 0.0), abs=1e-20)
    # noise="estimate" in solve is the same as passing the estimate
    r1 = cps.solve(noisy, RIG, method="robust", noise="estimate")
    r2 = cps.solve(noisy, RIG, method="robust", noise=(est, 0.0))
    np.testing.assert_array_equal(r1.code, r2.code)
    # and about 0.27 % of these consistent pixels exceed 3σ (the two-sided Gaussian tail; the count over
    # 40 000 pixels has a standard deviation of 0.026 %): allow 0.1-0.6 %.  (The crevice test is off: it
    # would also reject some dark-albedo pixels whose residual is above 1.5σ.)
    r3 = cps.solve(noisy, RIG, method="robust", noise=(a, 0.0), crevice=0.0)
    assert 0.001 < np.mean(r3.code != 0) < 0.006


def test_saturated_mask_is_honoured():
    # a pixel-image marked saturated (e.g. full-scale codes on import) is rejected like a clipped one
    rng = np.random.default_rng(5)
    n = cv.normal_from_gradient(rng.uniform(-0.2, 0.2, (3, 4)), rng.uniform(-0.2, 0.2, (3, 4)))
    images = np.stack([0.5 * (n @ L)[..., None] * np.ones(3) for L in RIG])
    images[2, 1, 1] *= 1.5                 # not clipped, but known to be wrong
    sm = np.zeros((4, 3, 4), bool)
    sm[2, 1, 1] = True
    res = cps.solve(images, RIG, method="robust", noise=None, saturated_mask=sm)
    assert res.code[1, 1] == cps.encode_code(Reason.SATURATED, 2)
    np.testing.assert_allclose(res.normal, n, atol=1e-12)


@pytest.mark.parametrize("opts", [dict(), dict(support=2), dict(ambiguous="support"), dict(crevice=0.0), "sat"])
def test_row_blocks_give_the_same_result(monkeypatch, opts):
    # neighbourhood tests see across block boundaries (the blocks overlap by the window radius)
    rng = np.random.default_rng(4)
    H, W = 40, 16
    n = cv.normal_from_gradient(rng.uniform(-0.4, 0.4, (H, W)), rng.uniform(-0.4, 0.4, (H, W)))
    albedo = rng.uniform(0.1, 0.9, (H, W, 3))
    images = np.stack([albedo * (n @ L)[..., None] for L in RIG])
    images[1, 5:25:3, 3:9] *= rng.uniform(0, 1, (7, 6, 1))      # shadows in stripes crossing the blocks
    images[3, 10:30:4] *= 0.5
    images += rng.normal(0, 0.01, images.shape)
    mask = rng.uniform(size=(H, W)) > 0.05
    if opts == "sat":
        opts = dict(saturated_mask=rng.uniform(size=(4, H, W)) > 0.97)
    whole = cps.solve(images, RIG, method="robust", mask=mask, **opts)
    monkeypatch.setattr(cps, "_BLOCK_PIXELS", 5 * W)             # 5-row blocks
    blocks = cps.solve(images, RIG, method="robust", mask=mask, **opts)
    for f in ("albedo", "normal", "valid", "code", "residual"):
        np.testing.assert_array_equal(getattr(blocks, f), getattr(whole, f), err_msg=f)
    assert len(np.unique(whole.code)) > 3


def test_masked_pixels_give_no_neighbourhood_evidence():
    # a pixel with one dark image next to masked pixels (whose images are ignored, here NaN) stays DARK
    n = np.broadcast_to(cv.normal_from_gradient(np.float64(0.1), np.float64(0.0)), (1, 3, 3))
    g = np.stack([0.5 * (n @ L) for L in RIG])
    g[0, 0, 1] = 0.0
    images = rgb(g)
    images[:, 0, [0, 2]] = np.nan
    mask = np.array([[False, True, False]])
    res = cps.solve(images, RIG, method="robust", mask=mask)
    assert res.code[0, 1] == cps.encode_code(Reason.DARK, 0) and res.valid[0, 1]
    assert np.all(res.code[0, [0, 2]] == cps.encode_code(Reason.MASKED))


def test_bad_options():
    g = rgb(np.full((4, 2, 2), 0.4))
    for opts, name in [(dict(noise="estimated"), "noise"), (dict(noise=(1e-3,)), "noise"),
                       (dict(noise=(-1e-3, 0.0)), "noise"), (dict(noise=(np.nan, 0.0)), "noise"),
                       (dict(noise="abc"), "noise"),
                       (dict(significance=-1.0), "significance"), (dict(significance=np.nan), "significance"),
                       (dict(support=1.5), "support"), (dict(support=-1), "support"), (dict(support=True), "support"),
                       (dict(crevice=1.5), "crevice"), (dict(crevice=np.nan), "crevice"),
                       (dict(ambiguous="guess"), "ambiguous"), (dict(residual=-0.1), "residual"),
                       (dict(residual=0.1, residual_max=0.05), "residual_max"),
                       (dict(dark=2.0), "dark"), (dict(shadow_rank="x"), "shadow_rank"),
                       (dict(colour=1), "options")]:
        with pytest.raises(ValueError, match=name):
            cps.solve(g, RIG, method="robust", **opts)
    three = RIG[:3]
    with pytest.raises(ValueError, match="exactly 4 lights"):
        cps.solve(g[:3], three, method="robust")
    with pytest.raises(ValueError, match="gain"):
        cps.noise_model(0.0)
    with pytest.raises(ValueError, match="read_noise"):
        cps.noise_model(100.0, -1.0)
    with pytest.raises(ValueError, match="exposure"):
        cps.noise_model(100.0, exposure=0.0)
    with pytest.raises(ValueError, match="at least 4 lights"):
        cps.estimate_noise(g[:3], three)
    assert set(cps.OPTIONS["robust"]) >= {"noise", "significance", "support", "crevice", "ambiguous"}
    assert "inside" not in cps.OPTIONS["robust"] and "white" not in cps.OPTIONS["robust"]


def test_codes_of_the_new_reasons():
    assert cps.decode_code(80) == (-1, Reason.AMBIGUOUS)
    assert cps.decode_code(90) == (-1, Reason.SUSPECT)
    assert cps.decode_code(100) == (-1, Reason.SUBSET)     # robust_k: several images left out
    for bad in (51, 85, 99, 101, 110):
        with pytest.raises(ValueError, match="code"):
            cps.decode_code(bad)
