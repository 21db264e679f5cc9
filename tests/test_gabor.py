"""The ``gabor`` feature family (pbrtex/plugins/gabor.py): matched gratings, zero DC, masking,
rotation."""

import numpy as np
import pytest

from pbrtex import features as F
from pbrtex import registry
from pbrtex.plugins import gabor as G

FREQS = (0.05, 0.1, 0.2, 0.4)
ANGLES = (0, 45, 90, 135)


def grating(n, f, angle_deg, amplitude=0.4):
    """0.5 + A sin(2π f (x cos θ + y sin θ)) with x = col, y = −row (world frame)."""
    r, c = np.mgrid[:n, :n].astype(float)
    t = np.radians(angle_deg)
    return 0.5 + amplitude * np.sin(2 * np.pi * f * (c * np.cos(t) - r * np.sin(t)))


def test_registered_names_and_sizes():
    e = registry.FEATURE_FAMILIES.get("gabor")
    assert e.compute is G.gabor_features
    f = G.gabor_features(np.full((80, 80), 0.5), None)
    assert list(f) == [f"f{x:g}_a{a}" for x in FREQS for a in ANGLES]
    assert list(f)[0] == "f0.05_a0" and list(f)[-1] == "f0.4_a135"
    # 1-octave filters: sigma = sqrt(ln2/2) / (pi f) * 3, square half-width ceil(3 sigma)
    for x, side in zip(FREQS, (69, 35, 19, 11)):
        assert G.sigma(x) == pytest.approx(np.sqrt(np.log(2) / 2) * 3 / (np.pi * x))
        assert G.kernel(x, 45).shape == (side, side) == G.kernel(x, 0).shape


def test_zero_dc_constant_image_has_no_energy():
    for x in FREQS:
        for a in ANGLES:
            assert abs(G.kernel(x, a).sum()) < 1e-15
    f = G.gabor_features(np.full((80, 80), 0.7), None)
    assert max(f.values()) < 1e-12


@pytest.mark.parametrize("f0", FREQS)
@pytest.mark.parametrize("a0", ANGLES)
def test_grating_peaks_at_its_filter_with_half_its_amplitude(f0, a0):
    # the envelope sums to 1, so exp(i k·x) gives |response| = 1 - S (S ~ e^{-2 pi^2 sigma^2 f^2}
    # ~ 0.002): a sine of amplitude A gives ~ A / 2, the -k half adding a ripple of ~1%
    f = G.gabor_features(grating(128, f0, a0), None)
    key = f"f{f0:g}_a{a0}"
    assert max(f, key=f.get) == key
    assert f[key] == pytest.approx(0.2, rel=0.02)
    others = sorted(v for k, v in f.items() if k != key)
    assert others[-1] < 0.3 * f[key]


def test_invalid_pixels_do_not_matter_and_only_full_windows_count():
    rng = np.random.default_rng(0)
    im = rng.random((40, 40))
    valid = np.ones(im.shape, bool)
    valid[20, 20] = False
    valid[3, 30] = False
    f = G.gabor_features(im, valid, frequencies=[0.4, 0.2])
    other = im.copy()
    other[20, 20], other[3, 30] = 50.0, np.nan
    assert G.gabor_features(other, valid, frequencies=[0.4, 0.2]) == f
    # brute force at f = 0.4 (11x11 windows, 30x30 positions): the windows holding an invalid
    # pixel are left out of the mean
    g = G.kernel(0.4, 45)
    k = g.shape[0] // 2
    mags = []
    for r in range(k, 40 - k):
        for c in range(k, 40 - k):
            if valid[r - k:r + k + 1, c - k:c + k + 1].all():
                mags.append(abs(np.sum(g * im[r - k:r + k + 1, c - k:c + k + 1])))
    # (20, 20) is in 11 x 11 windows; (3, 30) in those centred on rows 5-8 and cols 25-34
    assert len(mags) == 30 * 30 - 11 * 11 - 4 * 10
    assert f["f0.4_a45"] == pytest.approx(np.mean(mags), rel=1e-12)


def test_rotation_by_90_degrees_permutes_orientations():
    rng = np.random.default_rng(1)
    im = rng.random((72, 75))
    valid = rng.random(im.shape) > 0.0005
    f = G.gabor_features(im, valid)
    g = G.gabor_features(np.rot90(im), np.rot90(valid))  # counter-clockwise: theta -> theta + 90
    for x in FREQS:
        for a in ANGLES:
            src = f"f{x:g}_a{(a - 90) % 180}"
            if np.isnan(f[src]):
                assert np.isnan(g[f"f{x:g}_a{a}"])
            else:
                assert g[f"f{x:g}_a{a}"] == pytest.approx(f[src], rel=1e-9)
    assert f["f0.2_a0"] != pytest.approx(f["f0.2_a90"], rel=1e-6)  # the permutation is not trivial


def test_nan_where_no_window_fits():
    f = G.gabor_features(np.full((30, 30), 0.5), None)
    assert all(np.isnan(f[f"f0.05_a{a}"]) and np.isnan(f[f"f0.1_a{a}"]) for a in ANGLES)
    assert all(np.isfinite(f[f"f0.2_a{a}"]) and np.isfinite(f[f"f0.4_a{a}"]) for a in ANGLES)
    valid = np.ones((30, 30), bool)
    valid[::5, ::5] = False  # every 19x19 window holds an invalid pixel
    assert np.isnan(G.gabor_features(np.full((30, 30), 0.5), valid)["f0.2_a0"])


def test_through_the_family_path_and_bad_options():
    im = grating(40, 0.2, 90)
    names, x = F.family_features(im, None, ["gabor"])
    assert names == list(G.gabor_features(im, None))
    names, x = F.family_features(im, None, ["glcm", ("gabor", {"frequencies": [0.2]})])
    assert names[-4:] == ["gabor:f0.2_a0", "gabor:f0.2_a45", "gabor:f0.2_a90", "gabor:f0.2_a135"]
    assert np.argmax(x[-4:]) == 2
    for bad in ({"frequencies": [0.6]}, {"frequencies": [0]}, {"angles_deg": [0, 0]}, {"bandwidth": -1},
                {"n_stds": 0}):
        with pytest.raises(ValueError, match="feature family 'gabor'"):
            F.resolve_families([("gabor", bad)])
    with pytest.raises(ValueError, match="no option 'orientations'; its options: frequencies, angles_deg"):
        F.resolve_families([("gabor", {"orientations": 4})])
