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
    from pbrtex.rig import SensorModel

    m = SensorModel(exposure=1.0, gain=1000.0, read_noise=2.0, bits=12, gamma="srgb")
    a = sensor.apply_model(np.full((8, 8, 3), 0.4), m, rng(3))
    b = sensor.apply(np.full((8, 8, 3), 0.4), rng(3), gain=1000.0, read_noise=2.0, bits=12, gamma="srgb")
    np.testing.assert_array_equal(a, b)
