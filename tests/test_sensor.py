import math

import numpy as np
import pytest

from pbrtex import sensor


def rng(seed=0):
    return np.random.default_rng(seed)


def test_identity_defaults():
    img = np.linspace(0, 1, 300).reshape(10, 10, 3)
    out = sensor.apply(img, rng())
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, img.astype(np.float32))
    assert sensor.apply_model(img, None, rng()).dtype == np.float32


def test_exposure_round_trip_and_saturation():
    img = np.array([0.1, 0.4, 0.6, 2.0])
    out = sensor.apply(img, rng(), exposure=2.0)
    # back in radiance units; 0.6*2 and 2.0*2 saturate at full scale 1 -> 1/2
    np.testing.assert_allclose(out, [0.1, 0.4, 0.5, 0.5], rtol=1e-6)


def test_shot_noise_statistics():
    n = 200_000
    s, gain = 0.3, 500.0
    out = sensor.apply(np.full(n, s), rng(1), gain=gain).astype(np.float64)
    # Poisson(gain*s)/gain: mean s, variance s/gain
    se_mean = np.sqrt(s / gain / n)
    assert abs(out.mean() - s) < 5 * se_mean
    var = s / gain
    assert abs(out.var() / var - 1) < 5 * np.sqrt(2 / n)
    # values are multiples of 1/gain
    np.testing.assert_allclose(out * gain, np.round(out * gain), atol=1e-3)


def test_read_noise_statistics():
    n = 200_000
    out = sensor.apply(np.full(n, 0.5), rng(2), gain=100.0, read_noise=3.0).astype(np.float64)
    var = 0.5 / 100 + (3.0 / 100) ** 2
    assert abs(out.var() / var - 1) < 5 * np.sqrt(2 / n)


def test_quantisation_linear_and_gamma():
    img = np.linspace(0, 1, 10_001)
    q = sensor.apply(img, rng(), bits=8)
    assert np.max(np.abs(q - img)) <= 0.5 / 255 + 1e-6
    np.testing.assert_allclose(q * 255, np.round(q * 255), atol=1e-4)
    g = sensor.apply(img, rng(), bits=8, gamma=2.2).astype(np.float64)
    code = g ** (1 / 2.2) * 255
    np.testing.assert_allclose(code, np.round(code), atol=2e-3)
    # gamma encoding gives finer steps in the darks than linear quantisation
    dark = img < 0.05
    assert np.max(np.abs(g - img)[dark]) < np.max(np.abs(q - img)[dark])


def test_seeded_is_reproducible_and_nan_passes():
    img = np.full((4, 4, 3), 0.5)
    img[0, 0, 0] = np.nan
    a = sensor.apply(img, rng(5), gain=50.0, read_noise=1.0, bits=10)
    b = sensor.apply(img, rng(5), gain=50.0, read_noise=1.0, bits=10)
    np.testing.assert_array_equal(a, b)
    assert np.isnan(a[0, 0, 0]) and np.isfinite(a[1:]).all()
    c = sensor.apply(img, rng(6), gain=50.0, read_noise=1.0, bits=10)
    assert not np.array_equal(np.nan_to_num(a), np.nan_to_num(c))


def test_apply_model_from_mapping_and_object():
    class M:
        exposure = 1.0
        gain = None
        read_noise = 0.0
        bits = 4
        gamma = 1.0

    img = np.linspace(0, 1, 50)
    np.testing.assert_array_equal(sensor.apply_model(img, M(), rng()), sensor.apply(img, rng(), bits=4))
    np.testing.assert_array_equal(sensor.apply_model(img, {"bits": 4}, rng()), sensor.apply(img, rng(), bits=4))


@pytest.mark.parametrize("kw, word", [({"exposure": 0}, "exposure"), ({"gain": -1.0}, "gain"),
                                      ({"read_noise": -1}, "read_noise"), ({"bits": 0}, "bits"),
                                      ({"bits": 2.5}, "bits"), ({"gamma": 0}, "gamma"),
                                      ({"gamma": "log"}, "gamma")])
def test_bad_parameters(kw, word):
    with pytest.raises(ValueError, match=word):
        sensor.apply(np.ones(3), rng(), **kw)


def test_negative_image_rejected():
    with pytest.raises(ValueError, match="image"):
        sensor.apply(-np.ones(3), rng())


def test_srgb_curve_matches_colour_science():
    import colour

    img = np.linspace(0, 1, 2001)
    out = sensor.apply(img, rng(), bits=8, gamma="srgb").astype(np.float64)
    code = colour.models.eotf_inverse_sRGB(out) * 255
    np.testing.assert_allclose(code, np.round(code), atol=2e-3)
    # half a code step at the steepest point of the decoding curve (slope 2.4/1.055 at 1)
    assert np.max(np.abs(out - img)) <= 0.5 * 2.4 / 1.055 / 255 + 1e-6
    np.testing.assert_array_equal(sensor.apply(img, rng(), bits=8, gamma="linear"), sensor.apply(img, rng(), bits=8))


def test_rig_sensor_model_is_accepted():
    from pbrtex.sensor import SensorModel

    m = SensorModel(exposure=1.0, gain=1000.0, read_noise=2.0, bits=12, gamma="srgb")
    a = sensor.apply_model(np.full((8, 8, 3), 0.4), m, rng(3))
    b = sensor.apply(np.full((8, 8, 3), 0.4), rng(3), gain=1000.0, read_noise=2.0, bits=12, gamma="srgb")
    np.testing.assert_array_equal(a, b)


# ------------------------------------------------ Poisson–Gaussian statistics, channel gains, vignetting

def _srgb_encode(x):
    """IEC 61966-2-1 sRGB encoding, written out (independent of pbrtex.colourspace)."""
    x = np.asarray(x, np.float64)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(np.maximum(x, 0.0031308), 1 / 2.4) - 0.055)


def _srgb_slopes(x):
    """First and second derivatives of the sRGB encoding above the linear toe."""
    d1 = 1.055 / 2.4 * x ** (1 / 2.4 - 1)
    d2 = d1 * (1 / 2.4 - 1) / x
    return d1, d2


def test_poisson_gaussian_statistics_per_channel():
    """A constant input s: channel c has mean s (white balanced) and variance
    s/(gain g_c) + (read/(gain g_c))², the Poisson–Gaussian closed form with gain·g_c electrons.
    Bounds: 5 standard errors, σ/√n for the mean and var·√(2/n) for the variance (near-Gaussian
    counts: the Poisson excess kurtosis 1/(gain g s) >= 1/750 changes the latter by < 0.1 %)."""
    n, s, gain, read = 400_000, 0.3, 5000.0, 12.0
    g = np.array([0.7, 1.0, 0.5])
    out = sensor.apply(np.full((n, 3), s), rng(11), gain=gain, read_noise=read, gain_rgb=g).astype(np.float64)
    var = s / (gain * g) + (read / (gain * g)) ** 2
    np.testing.assert_array_less(np.abs(out.mean(axis=0) - s), 5 * np.sqrt(var / n))
    np.testing.assert_array_less(np.abs(out.var(axis=0) / var - 1), 5 * np.sqrt(2 / n))
    # the channels really differ: blue (g = 0.5) has twice green's shot variance
    assert out[:, 2].var() / out[:, 1].var() == pytest.approx(var[2] / var[1], rel=0.03)


def test_quantised_srgb_statistics_in_the_encoded_domain():
    """8-bit sRGB: the recorded values are integer codes of the sRGB curve; in code units their
    variance is f'(s)² var_lin + 1/12 (uniform rounding, Sheppard; for near-Gaussian noise its
    error is of order exp(−2π²σ²) codes², < 1e-8 with σ ≈ 1 code here) and their mean f(s) + f''(s) var_lin / 2 (delta method; the
    next terms are relatively O(σ_lin²/s²) < 3e-4).  Bounds: 5 standard errors as above."""
    n, s, gain, read = 1_000_000, 0.3, 15000.0, 10.0
    out = sensor.apply(np.full(n, s), rng(12), gain=gain, read_noise=read, bits=8, gamma="srgb")
    code = _srgb_encode(out.astype(np.float64)) * 255
    np.testing.assert_allclose(code, np.round(code), atol=2e-3)      # integer codes
    code = np.round(code)
    var_lin = s / gain + (read / gain) ** 2
    d1, d2 = _srgb_slopes(s)
    var_code = d1 ** 2 * var_lin * 255 ** 2
    want_var = var_code + 1 / 12
    assert 0.5 < var_code < 2                                          # σ ≈ 1 code: the regime stated
    assert abs(code.var() / want_var - 1) < 5 * np.sqrt(2 / n)
    want_mean = (_srgb_encode(s) + 0.5 * d2 * var_lin) * 255
    assert abs(code.mean() - want_mean) < 5 * np.sqrt(want_var / n)
    # without the 1/12 the variance would be off by far more than the bound: the test has power
    assert abs(code.var() / var_code - 1) > 10 * np.sqrt(2 / n)


def test_quantised_linear_adds_one_twelfth_lsb():
    n, s, gain = 1_000_000, 0.5, 40000.0          # σ = √(s/gain)·1023 ≈ 3.6 codes at 10 bits
    out = sensor.apply(np.full(n, s), rng(13), gain=gain, bits=10).astype(np.float64) * 1023
    np.testing.assert_allclose(out, np.round(out), atol=1e-3)
    want = s / gain * 1023 ** 2 + 1 / 12
    assert abs(out.var() / want - 1) < 5 * np.sqrt(2 / n)


def test_white_balance_exact_without_noise_and_clips_at_full_scale():
    img = np.array([[0.1, 0.5, 0.9], [1.2, 0.3, 2.0], [0.0, 1.0, 0.25]])
    out = sensor.apply(img, rng(), gain_rgb=[0.6, 1.0, 0.3])
    # mean restored by the white balance; every channel clips at the output full scale 1
    np.testing.assert_allclose(out, np.minimum(img, 1.0), rtol=1e-6)
    with pytest.raises(ValueError, match="gain_rgb"):
        sensor.apply(np.ones((4, 2)), rng(), gain_rgb=[0.5, 1.0, 1.0])  # not RGB


@pytest.mark.parametrize("gain_rgb", [[1.0, 1.0], [0.0, 1.0, 1.0], [1.0, 1.5, 1.0], "red", [np.nan, 1, 1]])
def test_bad_gain_rgb(gain_rgb):
    with pytest.raises(ValueError, match="gain_rgb"):
        sensor.apply(np.ones((2, 2, 3)), rng(), gain_rgb=gain_rgb)


def test_cos4_corner_hand_computed():
    # tan 15° √2 = 0.378937; 1/(1 + 0.143593)² = 0.764640
    assert sensor.cos4_corner((96, 96), 30.0) == pytest.approx(0.764640, abs=2e-6)
    # a 2:1 wide image: tan θ_c = tan 15° · √5
    t = math.tan(math.radians(15.0)) * math.sqrt(5.0)
    assert sensor.cos4_corner((10, 20), 30.0) == pytest.approx(math.cos(math.atan(t)) ** 4, rel=1e-12)


def test_vignetting_profile_limits():
    for law in sensor.VIGNETTING:
        v = sensor.vignetting_profile([0.0, 0.5, 1.0], law, 0.8)
        assert v[0] == 1.0 and v[2] == pytest.approx(0.8, rel=1e-12)
        assert 0.8 < v[1] < 1.0
    # radial: the quadratic at half radius
    assert sensor.vignetting_profile(0.5, "radial", 0.8) == pytest.approx(1 - 0.2 * 0.25)


def test_cos4_vignetting_is_the_pinhole_law_per_pixel():
    """Odd image: the centre pixel is on the axis (gain 1); every pixel's gain is cos⁴ of the angle of
    its centre ray through a pinhole whose half-height is seen at fov/2 (square pixels)."""
    h, w, fov = 7, 11, 40.0
    corner = sensor.cos4_corner((h, w), fov)
    v = sensor.vignetting_gain((h, w), "cos4", corner)
    assert v[3, 5] == 1.0
    pitch = 2 * math.tan(math.radians(fov / 2)) / h            # tan-space per pixel
    r, c = np.mgrid[0:h, 0:w]
    tan_t = np.hypot(r + 0.5 - h / 2, c + 0.5 - w / 2) * pitch
    np.testing.assert_allclose(v, np.cos(np.arctan(tan_t)) ** 4, rtol=1e-12)
    assert v.min() == v[0, 0] > corner                         # the corner pixel's centre is inside


def test_vignetting_applied_before_the_noise():
    """Corner pixel of a 3×3 image: mean V·s and variance V·s/gain + (read/gain)² (shot noise of the
    dimmed signal); the centre pixel is undimmed.  Bounds: 5 standard errors (see above)."""
    n, s, gain, read = 200_000, 0.6, 2000.0, 5.0
    out = sensor.apply(np.full((3, 3, n), s), rng(14), gain=gain, read_noise=read,
                       vignetting="radial", vignetting_corner=0.5).astype(np.float64)
    rho = math.hypot(1.0, 1.0) / (0.5 * math.hypot(3, 3))       # corner pixel centre: (−1, −1) px
    v = 1 - 0.5 * rho ** 2
    for pix, vv in (((0, 0), v), ((1, 1), 1.0)):
        x = out[pix]
        var = vv * s / gain + (read / gain) ** 2
        assert abs(x.mean() - vv * s) < 5 * np.sqrt(var / n), pix
        assert abs(x.var() / var - 1) < 5 * np.sqrt(2 / n), pix


@pytest.mark.parametrize("kw, word", [({"vignetting": "cos5", "vignetting_corner": 0.8}, "vignetting"),
                                      ({"vignetting": "cos4"}, "vignetting_corner"),
                                      ({"vignetting": "radial", "vignetting_corner": 1.5}, "vignetting_corner"),
                                      ({"vignetting": "radial", "vignetting_corner": 0.0}, "vignetting_corner")])
def test_bad_vignetting(kw, word):
    with pytest.raises(ValueError, match=word):
        sensor.apply(np.ones((4, 4, 3)), rng(), **kw)
    with pytest.raises(ValueError, match="image"):
        sensor.apply(np.ones(4), rng(), vignetting="radial", vignetting_corner=0.9)
