import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps
from pbrtex.cps import Reason

E55 = np.radians(55.0)
RIG = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), E55)


def lambertian(normal, albedo, lights):
    """(K, H, W, 3) images ρ·max(0, n·L)."""
    return np.stack([albedo * np.maximum(0.0, normal @ L)[..., None] for L in lights])


def smooth_scene(shape=(12, 14), slope=0.4, seed=0):
    """Random normals with no attached shadow for lights at 55° elevation."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-slope, slope, shape)
    q = rng.uniform(-slope, slope, shape)
    albedo = rng.uniform(0.1, 0.9, shape + (3,))
    return p, q, cv.normal_from_gradient(p, q), albedo


@pytest.mark.parametrize("method", ["least_squares", "barsky_petrou"])
def test_noiseless_rig_exact(method):
    p, q, n, albedo = smooth_scene()
    res = cps.solve(lambertian(n, albedo, RIG), RIG, method=method, dark=0.0) if method == "barsky_petrou" \
        else cps.solve(lambertian(n, albedo, RIG), RIG, method=method)
    assert res.valid.all()
    assert np.all(res.code == 0)
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)
    np.testing.assert_allclose(res.p, p, atol=1e-12)
    np.testing.assert_allclose(res.q, q, atol=1e-12)
    np.testing.assert_allclose(res.residual, 0.0, atol=1e-12)
    assert res.method == method
    np.testing.assert_array_equal(res.lights, RIG)


@pytest.mark.parametrize("tilts_deg, elev_deg", [
    ([10, 100, 190, 280], [55, 55, 55, 55]),          # the thesis' virtual database
    ([0, 120, 240], [50, 60, 70]),                     # K = 3
    ([0, 60, 120, 180, 240, 300], [40, 50, 60, 45, 55, 65]),
])
def test_general_light_sets_exact(tilts_deg, elev_deg):
    lights = cv.light_vector(np.radians(tilts_deg), np.radians(elev_deg))
    p, q, n, albedo = smooth_scene(slope=0.3, seed=3)
    res = cps.solve(lambertian(n, albedo, lights), lights, **({"dark": 0.0} if len(lights) == 4 else {}))
    assert res.method == ("barsky_petrou" if len(lights) == 4 else "least_squares")
    assert res.valid.all()
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)
    np.testing.assert_allclose(res.residual, 0.0, atol=1e-12)


def test_closed_form_agrees_with_least_squares():
    p, q, n, albedo = smooth_scene(seed=5)
    images = lambertian(n, albedo, RIG)
    pc, qc = cps.symmetric_gradient(images, E55)
    ls = cps.solve(images, RIG, method="least_squares")
    np.testing.assert_allclose(pc, ls.p, atol=1e-12)
    np.testing.assert_allclose(qc, ls.q, atol=1e-12)
    np.testing.assert_allclose(pc, p, atol=1e-12)
    # hand value: a plane facing +x tilt (p < 0, normal toward light 1) is brighter in image 1
    assert pc[0, 0] == pytest.approx(p[0, 0])


def test_closed_form_holds_with_noise_too():
    # both are the same linear estimator for the symmetric rig, so they agree on any data
    rng = np.random.default_rng(11)
    images = rng.uniform(0.2, 0.8, (4, 6, 7, 3))
    pc, qc = cps.symmetric_gradient(images, E55)
    ls = cps.solve(images, RIG, method="least_squares")
    ok = ls.valid
    np.testing.assert_allclose(pc[ok], ls.p[ok], atol=1e-12)
    np.testing.assert_allclose(qc[ok], ls.q[ok], atol=1e-12)


def test_null_vector_of_symmetric_rig():
    np.testing.assert_allclose(cps.null_vector(RIG), [1, -1, 1, -1], atol=1e-12)
    lights = cv.light_vector(np.radians([10, 100, 190, 280]), np.radians([50, 55, 60, 65]))
    w = cps.null_vector(lights)
    np.testing.assert_allclose(w @ lights, 0.0, atol=1e-12)
    assert np.max(np.abs(w)) == pytest.approx(1.0) and w[0] > 0


def test_residual_definition_hand_value():
    # flat grey pixel: g_k = ρ sin ε; darken image 2 by d: r = |g1 - g2 + g3 - g4| = d
    g = np.full(4, 0.5 * np.sin(E55))
    g[1] -= 0.1
    images = np.broadcast_to(g[:, None, None, None], (4, 1, 1, 3)).copy()
    res = cps.solve(images, RIG, method="least_squares")
    assert res.residual[0, 0] == pytest.approx(0.1 / g.sum())


@pytest.mark.parametrize("k", range(4))
def test_one_dark_image_recovered_from_three(k):
    p, q, n, albedo = smooth_scene(seed=k)
    images = lambertian(n, albedo, RIG)
    images[k, 2:6, 3:9] = 0.0                          # cast shadow: black
    images[k, 8:10, :] *= 0.01                         # deep but not black
    res = cps.solve(images, RIG)
    bad = np.zeros(res.shape, bool)
    bad[2:6, 3:9] = True
    bad[8:10, :] = True
    img, reason = res.rejected()
    assert np.all(reason[bad] == Reason.DARK) and np.all(img[bad] == k)
    assert res.valid.all()
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)


def test_one_saturated_image_recovered_from_three():
    p, q, n, albedo = smooth_scene(seed=1)
    images = lambertian(n, albedo, RIG)
    assert images.max() < 1
    images[2, 4:7, 4:7, 1] = 1.0                       # one clipped channel
    images[2, 0, 0] = 3.0
    res = cps.solve(images, RIG)
    img, reason = res.rejected()
    assert np.all(reason[4:7, 4:7] == Reason.SATURATED) and np.all(img[4:7, 4:7] == 2)
    assert res.code[0, 0] == cps.encode_code(Reason.SATURATED, 2)
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)
    # a higher saturation level ignores them (and the residual cue takes over)
    assert not np.any(cps.solve(images, RIG, saturated=np.inf).rejected()[1] == Reason.SATURATED)


def test_two_corrupted_images_flagged():
    p, q, n, albedo = smooth_scene(seed=2)
    images = lambertian(n, albedo, RIG)
    images[0, 1:3, 1:3] = 0.0
    images[3, 1:3, 1:3] = 0.0                          # two dark
    images[1, 5, 5] = 0.0
    images[2, 5, 5] = 1.5                              # one dark, one saturated
    res = cps.solve(images, RIG)
    for sl in [(slice(1, 3), slice(1, 3)), (5, 5)]:
        assert np.all(~res.valid[sl])
        assert np.all(res.code[sl] == cps.encode_code(Reason.MULTIPLE))
        assert np.all(np.isnan(res.normal[sl])) and np.all(np.isnan(res.albedo[sl]))
        assert np.all(np.isnan(res.p[sl])) and np.all(np.isnan(res.q[sl]))
    assert res.valid.sum() == res.valid.size - 5


def test_black_pixel_is_unreconstructable():
    p, q, n, albedo = smooth_scene(seed=4)
    images = lambertian(n, albedo, RIG)
    images[:, 0, 0] = 0.0
    res = cps.solve(images, RIG)
    assert not res.valid[0, 0] and res.rejected()[1][0, 0] == Reason.MULTIPLE


def shadow_case(k, frac, colour, max_slope=0.6):
    """Pixels facing away from light k (where cast shadows fall), image k reduced to ``frac``."""
    rng = np.random.default_rng(20 + k)
    tilt = np.radians([0.0, 90.0, 180.0, 270.0])[k] + np.pi + rng.uniform(-0.6, 0.6, (8, 8))
    slope = rng.uniform(0.05, max_slope, (8, 8))
    p, q = -slope * np.cos(tilt), -slope * np.sin(tilt)   # normal tilted toward tilt
    n = cv.normal_from_gradient(p, q)
    albedo = np.broadcast_to(np.asarray(colour, float), (8, 8, 3)).copy()
    images = lambertian(n, albedo, RIG)
    images[k] *= frac
    return n, albedo, images


@pytest.mark.parametrize("k", range(4))
@pytest.mark.parametrize("colour", [(0.5, 0.5, 0.5), (0.8, 0.35, 0.1)])
def test_cast_shadow_found_by_residual_cue(k, colour):
    n, albedo, images = shadow_case(k, 0.5, colour)
    res = cps.solve(images, RIG, dark=0.1, residual=0.05)
    # no flag threshold is crossed: the darkened value is above dark * max
    g = images.mean(-1)
    assert np.all(g[k] >= 0.1 * g.max(0))
    assert np.all(res.residual > 0.05)
    img, reason = res.rejected()
    assert np.all(reason == Reason.RESIDUAL_SHADOW)
    assert np.all(img == k)
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)


@pytest.mark.parametrize("k", range(4))
def test_cast_shadow_found_by_residual_cue_default_thresholds(k):
    n, albedo, images = shadow_case(k, 0.55, (0.6, 0.5, 0.3), max_slope=0.15)
    g = images.mean(-1)
    assert np.all(g[k] >= cps.DEFAULT_DARK * g.max(0))
    res = cps.solve(images, RIG)
    assert np.all(res.residual > cps.DEFAULT_RESIDUAL)
    img, reason = res.rejected()
    assert np.all(reason == Reason.RESIDUAL_SHADOW) and np.all(img == k)
    np.testing.assert_allclose(res.normal, n, atol=1e-12)


def test_small_residual_is_kept():
    n, albedo, images = shadow_case(0, 0.99, (0.5, 0.5, 0.5))
    res = cps.solve(images, RIG)
    assert np.all(res.residual < cps.DEFAULT_RESIDUAL)
    assert np.all(res.code == 0)


def test_highlight_found_by_colour_cue():
    # red albedo, a white specular lobe in image 1 at a normal near its half-vector
    half = RIG[1] + np.array([0.0, 0.0, 1.0])
    half /= np.linalg.norm(half)
    tilt = np.radians(90.0)
    rng = np.random.default_rng(3)
    zen = np.arccos(half[2]) + rng.uniform(-0.1, 0.1, (5, 5))
    az = tilt + rng.uniform(-0.2, 0.2, (5, 5))
    n = np.stack([np.sin(zen) * np.cos(az), np.sin(zen) * np.sin(az), np.cos(zen)], -1)
    albedo = np.broadcast_to([0.7, 0.15, 0.1], (5, 5, 3)).copy()
    images = lambertian(n, albedo, RIG)
    images[1] += 0.3                                    # white highlight, below saturation
    assert images.max() < 1
    res = cps.solve(images, RIG)
    img, reason = res.rejected()
    assert np.all(reason == Reason.RESIDUAL_HIGHLIGHT) and np.all(img == 1)
    np.testing.assert_allclose(res.normal, n, atol=1e-12)
    np.testing.assert_allclose(res.albedo, albedo, atol=1e-12)


def test_nothing_plausible_is_flagged():
    # red pixel, image 0 gets a green excess with a normal far from the half-vector:
    # neither albedo-coloured (shadow) nor light-coloured near the half-vector (highlight)
    n = np.broadcast_to(cv.normal_from_gradient(0.3, -0.2), (2, 2, 3))
    albedo = np.broadcast_to([0.8, 0.1, 0.1], (2, 2, 3)).copy()
    images = lambertian(n, albedo, RIG)
    images[0, ..., 1] += 0.4
    res = cps.solve(images, RIG)
    assert np.all(res.code == cps.encode_code(Reason.IMPLAUSIBLE))
    assert not res.valid.any() and np.all(np.isnan(res.normal))


def test_code_round_trip():
    for reason in Reason:
        for k in (range(4) if reason in (1, 2, 3, 4) else [-1]):
            c = cps.encode_code(reason, k)
            assert cps.decode_code(int(c)) == (k, reason)
    codes = np.array([[0, 12], [23, 50]], np.int16)
    img, rea = cps.decode_code(codes)
    np.testing.assert_array_equal(img, [[-1, 2], [3, -1]])
    np.testing.assert_array_equal(rea, [[0, 1], [2, 5]])
    assert cps.decode_code(12) == (2, Reason.DARK)
    with pytest.raises(ValueError, match="code"):
        cps.decode_code(np.array([1.5]))
    with pytest.raises(ValueError, match="code"):
        cps.decode_code(99)


def test_noise_statistics_least_squares():
    # unbiased estimator: with Gaussian noise, the mean albedo error is ~0 and the
    # angular error is small and shrinks with the noise level
    p, q, n, albedo = smooth_scene(shape=(64, 64), seed=9)
    clean = lambertian(n, albedo, RIG)
    rng = np.random.default_rng(0)
    errs = []
    for sigma in (0.002, 0.008):
        res = cps.solve(clean + rng.normal(0, sigma, clean.shape), RIG, method="least_squares")
        errs.append(np.degrees(np.arccos(np.clip(np.sum(res.normal * n, -1), -1, 1))).mean())
        bias = np.mean(res.albedo - albedo)
        assert abs(bias) < 4 * sigma / np.sqrt(res.albedo.size)
    assert errs[0] < errs[1] < 4 * errs[0] * 1.5


# ---------------------------------------------------------------------------
# bad input

def test_bad_images():
    p, q, n, albedo = smooth_scene()
    images = lambertian(n, albedo, RIG)
    with pytest.raises(ValueError, match="images"):
        cps.solve(images[..., :2], RIG)
    with pytest.raises(ValueError, match="images"):
        cps.solve(images[0], RIG)
    with pytest.raises(ValueError, match="images"):
        cps.solve(images[:3], RIG)
    for bad in (np.nan, np.inf, -np.inf):
        im = images.copy()
        im[1, 2, 3, 0] = bad
        with pytest.raises(ValueError, match="images.*NaN or inf"):
            cps.solve(im, RIG)


def test_bad_lights():
    p, q, n, albedo = smooth_scene()
    images = lambertian(n, albedo, RIG)
    with pytest.raises(ValueError, match="lights.*at least 3"):
        cps.solve(images[:2], RIG[:2])
    with pytest.raises(ValueError, match="lights.*shape"):
        cps.solve(images, RIG[:, :2])
    with pytest.raises(ValueError, match="lights.*unit"):
        cps.solve(images, RIG * 1.01)
    below = RIG.copy()
    below[2, 2] *= -1
    with pytest.raises(ValueError, match="lights.*horizon"):
        cps.solve(images, below)
    nanl = RIG.copy()
    nanl[0, 0] = np.nan
    with pytest.raises(ValueError, match="lights.*NaN"):
        cps.solve(images, nanl)
    coplanar = cv.light_vector(np.radians([0.0, 180.0, 0.0]), np.radians([55.0, 55.0, 90.0]))  # x-z plane
    with pytest.raises(ValueError, match="lights.*coplanar"):
        cps.solve(images[:3], coplanar)
    four = cv.light_vector(np.radians([0.0, 180.0, 0.0, 90.0]), np.radians([55.0, 55.0, 90.0, 55.0]))
    with pytest.raises(ValueError, match="lights.*linearly dependent"):
        cps.solve(images, four, method="barsky_petrou")


def test_bad_options():
    p, q, n, albedo = smooth_scene()
    images = lambertian(n, albedo, RIG)
    with pytest.raises(ValueError, match="method"):
        cps.solve(images, RIG, method="magic")
    six = cv.light_vector(np.radians(np.arange(0, 360, 60.0)), E55)
    with pytest.raises(ValueError, match="exactly 4"):
        cps.solve(lambertian(n, albedo, six), six, method="barsky_petrou")
    with pytest.raises(ValueError, match="least_squares"):
        cps.solve(images, RIG, method="least_squares", dark=0.1)
    with pytest.raises(ValueError, match="unknown"):
        cps.solve(images, RIG, darkness=0.1)
    for name, val in [("dark", -0.1), ("dark", 1.5), ("dark", np.nan), ("residual", -1.0),
                      ("min_signal", 2.0), ("highlight_angle", 3.0), ("shadow_rank", "x"),
                      ("light_colour", (1, 1)), ("saturated", np.nan)]:
        with pytest.raises(ValueError, match=name):
            cps.solve(images, RIG, **{name: val})


def test_row_blocks_give_the_same_result(monkeypatch):
    rng = np.random.default_rng(5)
    p, q, n, albedo = smooth_scene(shape=(23, 9), seed=6)
    images = lambertian(n, albedo, RIG) * rng.uniform(0.3, 1.0, (4, 23, 9, 1))  # many culprits
    whole = cps.solve(images, RIG)
    monkeypatch.setattr(cps, "_BLOCK_PIXELS", 20)   # 2 rows per block
    blocks = cps.solve(images, RIG)
    np.testing.assert_array_equal(blocks.code, whole.code)
    np.testing.assert_array_equal(blocks.valid, whole.valid)
    for f in ("albedo", "normal", "p", "q", "residual"):   # BLAS may round differently per block size
        np.testing.assert_allclose(getattr(blocks, f), getattr(whole, f), rtol=0, atol=1e-13)
    assert len(np.unique(whole.code)) > 3


@pytest.mark.parametrize("method", ["least_squares", "barsky_petrou"])
def test_mask_leaves_pixels_out(method):
    p, q, n, albedo = smooth_scene(seed=8)
    images = lambertian(n, albedo, RIG)
    mask = np.ones(images.shape[1:3], bool)
    mask[2:4, 5] = False
    images[:, 2:4, 5] = np.nan                      # allowed outside the mask
    res = cps.solve(images, RIG, method=method, mask=mask)
    assert not res.valid[~mask].any() and res.valid[mask].all()
    assert np.all(res.code[~mask] == cps.encode_code(Reason.MASKED))
    assert np.all(np.isnan(res.normal[~mask])) and np.all(np.isnan(res.residual[~mask]))
    np.testing.assert_allclose(res.normal[mask], n[mask], atol=1e-12)
    images[0, 0, 0, 0] = np.inf
    with pytest.raises(ValueError, match="images.*inside mask"):
        cps.solve(images, RIG, method=method, mask=mask)
    with pytest.raises(ValueError, match="mask"):
        cps.solve(images, RIG, mask=mask[:-1])
    with pytest.raises(ValueError, match="mask"):
        cps.solve(images, RIG, mask=mask.astype(int))


# ------------------------------------------------------------------ saturated_mask (import of real captures)
def test_saturated_mask_flags_pixel_images_or_ed_with_threshold(monkeypatch):
    """A marked pixel-image is rejected as saturated (code 20 + k) and the pixel solved exactly from the
    other three; a marked image plus one above the threshold is two flags (50).  Unmarked pixels are as
    without the mask.  Solving in row blocks slices the mask with the images."""
    p, q, n, albedo = smooth_scene(shape=(9, 10), slope=0.3, seed=11)
    albedo = 0.5 * albedo  # every value below the threshold 1.0
    images = lambertian(n, albedo, RIG)
    sm = np.zeros(images.shape[:3], bool)
    sm[2, 1, 3] = True            # image 2 at (1, 3): marked only
    sm[0, 4, 4] = True            # image 0 at (4, 4): marked, and image 3 there is above the threshold
    images[3, 4, 4] = 1.5
    images[2, 1, 3] *= 1.8        # what the recorded mask is about: the value is wrong there,
    assert images[2, 1, 3].max() < 1.0  # and the threshold does not see it
    base = cps.solve(images, RIG, dark=0.0)
    res = cps.solve(images, RIG, dark=0.0, saturated_mask=sm)
    assert res.code[1, 3] == 22 and res.valid[1, 3]
    np.testing.assert_allclose(res.normal[1, 3], n[1, 3], atol=1e-12)
    np.testing.assert_allclose(res.albedo[1, 3], albedo[1, 3], atol=1e-12)
    assert base.code[1, 3] != 22  # without the mask the cues had to explain it
    assert res.code[4, 4] == 50 and not res.valid[4, 4]
    assert base.code[4, 4] == 23
    other = np.ones(res.shape, bool)
    other[1, 3] = other[4, 4] = False
    np.testing.assert_array_equal(res.code[other], base.code[other])
    np.testing.assert_array_equal(res.normal[other], base.normal[other])
    monkeypatch.setattr(cps, "_BLOCK_PIXELS", 20)  # 2 rows per block
    blocked = cps.solve(images, RIG, dark=0.0, saturated_mask=sm)
    np.testing.assert_array_equal(blocked.code, res.code)
    # least squares rejects nothing and ignores the mask
    ls = cps.solve(images, RIG, method="least_squares", saturated_mask=sm)
    np.testing.assert_array_equal(ls.code, cps.solve(images, RIG, method="least_squares").code)


def test_saturated_mask_checked_and_saturation_flags():
    images = lambertian(*smooth_scene(shape=(3, 4))[2:], RIG)
    with pytest.raises(ValueError, match=r"saturated_mask: expected shape \(4, 3, 4\)"):
        cps.solve(images, RIG, saturated_mask=np.zeros((4, 3, 5), bool))
    with pytest.raises(ValueError, match="saturated_mask: expected a boolean array"):
        cps.solve(images, RIG, saturated_mask=np.zeros((4, 3, 4)))
    img = np.zeros((2, 1, 2, 3))
    img[0, 0, 1, 2] = 1.0
    img[1, 0, 0, 0] = 0.999
    assert cps.saturation_flags(img).tolist() == [[[False, True]], [[False, False]]]
    assert not cps.saturation_flags(img, np.inf).any()


def test_resolve_method():
    assert cps.resolve_method("auto", 4) == "barsky_petrou"
    assert cps.resolve_method("auto", 3) == "least_squares"
    assert cps.resolve_method("least_squares", 4) == "least_squares"
    with pytest.raises(ValueError, match="method: unknown 'nope'"):
        cps.resolve_method("nope", 4)
