import numpy as np
import pytest

from pbrtex import conventions as cv


def test_light_vector_hand_values():
    e = np.radians(55)
    L = cv.light_vector(0.0, e)
    np.testing.assert_allclose(L, [np.cos(e), 0, np.sin(e)], atol=1e-15)
    # tilt 90°: toward +y, i.e. toward the top of the image (row decreasing)
    L90 = cv.light_vector(np.pi / 2, e)
    np.testing.assert_allclose(L90, [0, np.cos(e), np.sin(e)], atol=1e-15)
    assert np.allclose(np.linalg.norm(cv.light_vector(np.linspace(0, 7, 9), e), axis=-1), 1)


def test_light_angles_round_trip():
    t = np.radians(np.arange(0, 360, 15.0))
    e = np.radians(np.array([5.0, 30, 55, 89.0]))[:, None]
    tt, ee = cv.light_angles(cv.light_vector(t, e))
    np.testing.assert_allclose(tt, np.broadcast_to(t, tt.shape), atol=1e-12)
    np.testing.assert_allclose(ee, np.broadcast_to(e, ee.shape), atol=1e-12)
    assert np.isclose(cv.slant(np.radians(55)), np.radians(35))


def test_gradient_normal_round_trip_and_sign():
    rng = np.random.default_rng(1)
    p, q = rng.normal(size=(2, 50))
    n = cv.normal_from_gradient(p, q)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1)
    p2, q2 = cv.gradient_from_normal(n)
    np.testing.assert_allclose(p2, p, atol=1e-12)
    np.testing.assert_allclose(q2, q, atol=1e-12)
    # a surface rising toward +x (p > 0) faces -x
    assert cv.normal_from_gradient(1.0, 0.0)[0] < 0
    # normals facing away from the camera have no gradient
    assert np.isnan(cv.gradient_from_normal([0.0, 0.0, -1.0])[0])


def test_gradient_from_height_axes():
    # h = a*x + b*y sampled on a periodic grid: interior central differences are exact.
    s = 0.1
    x, y = cv.pixel_centres((8, 8), s)
    h = 0.3 * x - 0.2 * y
    p, q = cv.gradient_from_height(h, s)
    np.testing.assert_allclose(p[1:-1, 1:-1], 0.3, atol=1e-12)
    np.testing.assert_allclose(q[1:-1, 1:-1], -0.2, atol=1e-12)


def test_pixel_centres_orientation():
    x, y = cv.pixel_centres((2, 4), 1.0)
    assert x[0, 0] == -1.5 and x[0, 3] == 1.5  # x grows with col
    assert y[0, 0] == 0.5 and y[1, 0] == -0.5  # y grows upward (row decreasing)


def test_aasr_of_plane_and_mask():
    p = np.full((4, 4), 0.2)
    q = np.full((4, 4), -0.1)
    assert cv.aasr(p, q) == pytest.approx(0.15)
    valid = np.zeros((4, 4), bool)
    assert np.isnan(cv.aasr(p, q, valid))
    p[0, 0] = np.nan
    assert cv.aasr(p, q) == pytest.approx(0.15)


def test_mitsuba_direction_is_travel_direction():
    L = cv.light_vector(np.radians(30), np.radians(55))
    d = cv.mitsuba_direction(L)
    np.testing.assert_allclose(d, -L)
    assert d[2] < 0  # light travels down onto the surface


def test_tilt_difference_and_key():
    assert np.isclose(cv.tilt_difference(np.radians(350), np.radians(10)), np.radians(20))
    assert cv.image_key(np.radians(55), np.radians(30)) == "e055_t030"
    assert cv.image_key(np.radians(55), np.radians(-90)) == "e055_t270"
