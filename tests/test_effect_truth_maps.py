"""A capture effect of a plug-in declares a per-light truth map of its own (``truth_maps``): the
render writes it beside the image it belongs to, the manifest records its channels, and
:meth:`pbrtex.datasets.Dataset.truth` reads it back by name and tilt — no list in the dataset
module to extend."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pbrtex import datasets, registry
from pbrtex import renderjobs as RJ
from pbrtex.rig import load_rig

pytestmark = pytest.mark.render

RIG = """
name = "tiny-gain-map"
textures = ["T1"]
image_size = [8, 10]
footprint = 0.01
distances = { A = 1.0 }
camera = "perspective"
fov_deg = 30.0
elevation_deg = 55.0
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [0.0]
reference_tilts_deg = [10.0]
spp = 2
truth_samples = 2
margin = 0.06
seed = 3

[gain_map]
slope = 0.25
"""


def _gain(tilt_deg: float, slope: float) -> float:
    """The value the test's effect writes: a function of the tilt worked out here, 1 + slope·cos τ."""
    return 1.0 + slope * math.cos(math.radians(tilt_deg))


@pytest.fixture
def gain_map_effect():
    entry = registry.register_effect(
        name="gain_map", options={"slope": 0.0},
        validate=lambda t, rig, ck: ck.number("gain_map.slope", t.get("slope", 0.0)),
        describe=lambda s: f"gain map (slope {s:g})",
        truth_maps=lambda s, job: {"gain": ("Y",), "gainxy": ("X", "Y")},
        truth=lambda name, s, cap: {c: np.full(cap.maps["height"].shape, _gain(cap.tilt_deg, s) * (k + 1),
                                               np.float32) for k, c in enumerate(("Y",) if name == "gain" else ("X", "Y"))},
        method=lambda name, s, job: f"{name}: 1 + {s:g} cos(tilt)",
    )
    yield entry
    registry.CAPTURE_EFFECTS.unregister("gain_map")


def test_plugin_truth_map_round_trip(gain_map_effect, tmp_path, llvm):
    rig_file = tmp_path / "rig.toml"
    rig_file.write_text(RIG)
    out = tmp_path / "ds"
    RJ.render_dataset(load_rig(rig_file), out, progress=False)
    ds = datasets.load(out)
    ds.verify()
    recs = [r for r in ds.manifest["files"] if r.get("name") == "gain"]
    assert sorted(r["tilt_deg"] for r in recs) == [0.0, 10.0, 90.0, 180.0, 270.0]
    assert all(r["channels"] == ["Y"] and r["path"].endswith(f"gain_e055_t{int(r['tilt_deg']):03d}.exr") for r in recs)
    for tilt in (0.0, 90.0, 180.0):
        g = ds.truth("T1", "A", "gain", tilt_deg=tilt)
        assert g.shape == (8, 10)
        np.testing.assert_array_equal(g, np.float32(_gain(tilt, 0.25)))
        xy = ds.truth("T1", "A", "gainxy", tilt_deg=tilt)
        assert xy.shape == (8, 10, 2)
        np.testing.assert_array_equal(xy[..., 1], np.float32(2 * _gain(tilt, 0.25)))
    with pytest.raises(datasets.DatasetError, match="needs tilt_deg"):
        ds.truth("T1", "A", "gain")
    with pytest.raises(datasets.DatasetError, match="unknown truth map 'nogain'"):
        ds.truth("T1", "A", "nogain", tilt_deg=0.0)
