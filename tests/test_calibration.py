"""pbrtex.calibration: flat fields, light colours, saturation and region masks, photometric_set.

A duck-typed dataset of 2 × 3 pixel images with uniform flat fields whose gains are hand-picked,
so every calibrated value is worked out here: with per-channel gains ``G_k`` and the photometric
mean ``M``, ``s = mean(M)``, both normalisations give ``image · s / G_k`` (the normaliser cancels
against the light colour ``N / s``), and the light colours differ: common ``M / s``, per-light
``G_k / s``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pbrtex import calibration as cal
from pbrtex.conventions import light_vector
from pbrtex.datasets import DatasetError

ELEV = 30.0  # sin = 0.5
TILTS = (0.0, 120.0, 240.0)
GAINS = {0.0: (2.0, 1.0, 1.0), 120.0: (2.0, 3.0, 1.0), 240.0: (2.0, 2.0, 1.0)}  # M = (2, 2, 1), s = 5/3
S = 5.0 / 3.0


class FakeDataset:
    root = Path("fake")

    def __init__(self, flats=True, colour=(1.0, 1.0, 1.0), region=None, recorded=None):
        self.flats, self.colour, self.region, self.recorded = flats, np.asarray(colour), region, recorded or {}
        self.values = {t: np.full((2, 3, 3), 0.6) for t in TILTS}
        self.values[0.0][0, 0] = (1.2, 0.3, 0.3)

    def images(self, texture, distance, role=None):
        return [(ELEV, t) for t in TILTS]

    def image(self, texture, distance, tilt_deg, elevation_deg=None):
        return self.values[tilt_deg].astype(np.float32)

    def light(self, texture, distance, tilt_deg, elevation_deg=None):
        return light_vector(np.radians(tilt_deg), np.radians(ELEV))

    def light_colour(self, texture, distance, tilt_deg, elevation_deg=None):
        return self.colour

    def has_flat_fields(self, texture, distance):
        return self.flats

    def flat_field(self, texture, distance, tilt_deg, elevation_deg=None):
        if tilt_deg == 240.0 and self.flats == "missing":
            return None
        return np.broadcast_to(np.asarray(GAINS[tilt_deg]) * 0.5, (2, 3, 3)).astype(np.float32)

    def region_mask(self, texture, distance):
        return self.region

    def saturation_mask(self, texture, distance, tilt_deg, elevation_deg=None):
        return self.recorded.get(tilt_deg)


@pytest.mark.parametrize("mode, colours", [("common", {t: (1.2, 1.2, 0.6) for t in TILTS}),
                                           ("per-light", {t: np.asarray(g) / S for t, g in GAINS.items()})])
def test_flat_field_correction_by_hand(mode, colours):
    ds = FakeDataset()
    corr = cal.flatfield_correction(ds, "T", "A", mode)
    for t in TILTS:
        np.testing.assert_allclose(cal.light_colour(ds, "T", "A", ELEV, t, corr), colours[t], rtol=1e-12)
        got = cal.calibrate(ds.image("T", "A", t), ds, "T", "A", ELEV, t, correction=corr)
        want = ds.values[t] * S / np.asarray(GAINS[t])
        np.testing.assert_allclose(got, want, rtol=2e-7)  # float32 rounding of the corrected image


def test_no_flat_field_divides_by_the_recorded_colour_and_masks_the_region():
    region = np.array([[True, False, True], [True, True, False]])
    ds = FakeDataset(flats=False, colour=(2.0, 1.0, 0.5), region=region)
    assert cal.flatfield_correction(ds, "T", "A") is None
    assert cal.flatfield_correction(FakeDataset(), "T", "A", "none") is None
    got = cal.calibrate(ds.image("T", "A", 0.0), ds, "T", "A", ELEV, 0.0, correction=None, region=region)
    want = ds.values[0.0] / np.array([2.0, 1.0, 0.5])
    np.testing.assert_allclose(got[region], want[region], rtol=1e-7)
    assert np.isnan(got[~region]).all()


def test_photometric_set_is_what_cps_gets():
    region = np.ones((2, 3), bool)
    region[1, 2] = False
    rec = np.zeros((2, 3), bool)
    rec[0, 1] = True
    ds = FakeDataset(region=region, recorded={120.0: rec})
    images, lights, mask, sat = cal.photometric_set(ds, "T", "A", {"cps": {"saturated": 1.0}})
    assert images.shape == (3, 2, 3, 3) and lights.shape == (3, 3) and mask is region
    np.testing.assert_allclose(images[0][region], (ds.values[0.0] * S / np.asarray(GAINS[0.0]))[region], rtol=2e-7)
    np.testing.assert_allclose(lights[1], light_vector(np.radians(120.0), np.radians(ELEV)))
    # image 0: threshold on the stored values (pixel (0, 0) has red 1.2 >= 1); image 1: the recorded mask
    np.testing.assert_array_equal(sat[0], np.array([[True, False, False], [False, False, False]]))
    np.testing.assert_array_equal(sat[1], rec)
    assert not sat[2].any()
    _, _, _, sat_hi = cal.photometric_set(ds, "T", "A", {"cps": {"saturated": 2.0}})
    assert not sat_hi[0].any()


def test_bad_input_names_the_culprit():
    with pytest.raises(DatasetError, match="tilt 240"):
        cal.flatfield_correction(FakeDataset(flats="missing"), "T", "A")
    with pytest.raises(ValueError, match="flatfield"):
        cal.flatfield_correction(FakeDataset(), "T", "A", "sometimes")
    with pytest.raises(ValueError, match=r"config\['cps'\]\['saturated'\]"):
        cal.saturated_pixels(FakeDataset(), "T", "A", ELEV, 0.0, np.zeros((2, 3, 3)), "high")


def test_importer_uses_the_same_functions():
    from pbrtex.importer import values

    assert values.flatfield_gain is cal.flatfield_gain and values.light_normalisers is cal.light_normalisers
