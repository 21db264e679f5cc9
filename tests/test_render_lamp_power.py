"""The ``[lamp_power]`` capture effect (pbrtex/plugins/capture_lamp_power.py): the lamp's relative power per
position scales each image's light; the manifest records it as each image's truth.

Oracles: a flat Lambertian plane of albedo ρ under a directional light of irradiance E renders
``ρ·E·g·L_z/π`` exactly (one facet, one delta light: every sample has the same value), with the gain
``g = 1 + ε cos(τ − τ0)`` worked by hand; a rig rendered with the effect gives the images of the same rig
without it times g (the seeds do not depend on the effects), to float32 rounding.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pbrtex import datasets, io
from pbrtex import render as R
from pbrtex import renderjobs as RJ
from pbrtex.capture import light_strength
from pbrtex.conventions import light_vector
from pbrtex.rig import RigError, load_rig

pytestmark = [pytest.mark.render, pytest.mark.usefixtures("llvm")]

RIG = """
name = "lp"
textures = ["T1"]
image_size = [12, 12]
footprint = 0.01
distances = { A = 1.0 }
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [0.0, 45.0]
reference_tilts_deg = [10.0]
spp = 4
truth_samples = 2
margin = 0.06
seed = 5
"""


def test_gain_of_the_spread_law_hand_worked():
    r = load_rig(overrides={"lamp_power": {"spread": 0.2, "phase_deg": 30.0}})
    # 1 + 0.2 cos(τ − 30°): τ = 30 -> 1.2, 120 -> 1, 210 -> 0.8, 0 -> 1 + 0.2·√3/2
    assert r.lamp_power.gain(30.0) == pytest.approx(1.2, abs=1e-15)
    assert r.lamp_power.gain(120.0) == pytest.approx(1.0, abs=1e-15)
    assert r.lamp_power.gain(210.0) == pytest.approx(0.8, abs=1e-15)
    assert light_strength(r, 0.0) == pytest.approx((1 + 0.1 * math.sqrt(3),) * 3, abs=1e-15)
    assert load_rig().lamp_power is None and light_strength(load_rig(), 0.0) is None
    t = load_rig(overrides={"lamp_power": {"gains": {"90": 0.9, "-90": 1.1}}})
    assert t.lamp_power.gain(90.0) == 0.9 and t.lamp_power.gain(270.0) == 1.1 and t.lamp_power.gain(0.0) == 1.0
    # with coloured lamps the factors multiply
    c = load_rig(overrides={"lamp_power": {"gains": {"90": 0.5}}, "lamps": {"colour": [1.2, 1.0, 0.8]}})
    assert light_strength(c, 90.0) == pytest.approx((0.6, 0.5, 0.4), abs=1e-15)


def test_flat_lambertian_plane_scales_exactly_by_the_gain():
    rig = load_rig(overrides={"lamp_power": {"spread": 0.25, "phase_deg": 60.0}, "spp": 4, "irradiance": 2.0})
    rho = 0.4
    tile = R.HeightTile(np.zeros((8, 8), np.float32), np.full((8, 8, 3), rho, np.float32), 0.05)
    view = R.View((6, 6), 0.05, "orthographic", 3.0)
    scene = R.load_scene(tile, view, rig.render_settings("T1"), margin=0.1, variant="llvm_ad_rgb")
    for tilt in (0.0, 60.0, 150.0, 240.0):
        L = light_vector(math.radians(tilt), math.radians(55.0))
        g = 1.0 + 0.25 * math.cos(math.radians(tilt - 60.0))
        scene.set_light(L, light_strength(rig, tilt))
        img = scene.render(seed=1)
        np.testing.assert_allclose(img, rho * 2.0 * g * L[2] / math.pi, rtol=1e-5)


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("lp")
    plain, lp = d / "plain.toml", d / "lp.toml"
    plain.write_text(RIG)
    lp.write_text(RIG + '[lamp_power]\ngains = { "0" = 1.05, "90" = 0.9, "180" = 1.1, "45" = 0.95 }\n')
    outs = []
    for rig_file in (plain, lp):
        out = d / rig_file.stem
        RJ.render_dataset(load_rig(rig_file), out, progress=False)
        outs.append(out)
    return outs[0], outs[1]


def test_rendered_images_are_the_plain_ones_times_the_gain_and_recorded(pair):
    plain, lp = pair
    gains = {0.0: 1.05, 90.0: 0.9, 180.0: 1.1, 45.0: 0.95, 270.0: 1.0, 10.0: 1.0}
    a, b = datasets.load(plain), datasets.load(lp)
    b.verify()
    m = b.manifest
    assert m["capture_effects"][0]["name"] == "lamp_power" and m["effects"]["lamp_power"]["90"] == 0.9
    assert "lamp_power" not in a.manifest["effects"] and not any("lamp_power" in r for r in a.manifest["files"])
    imgs = [r for r in m["files"] if r["kind"] == "image"]
    assert sorted(r["tilt_deg"] for r in imgs) == sorted(gains)
    for r in imgs:
        g = gains[r["tilt_deg"]]
        assert r["lamp_power"] == g
        np.testing.assert_allclose(io.read_exr(lp / r["path"]), g * io.read_exr(plain / r["path"]), rtol=2e-6,
                                   atol=1e-7)
    # the render's own truth maps are the same files
    for name in ("height", "gradient", "albedo", "normal", "rho_normal"):
        rel = datasets.truth_relpath("T1", "A", name)
        assert (lp / rel).read_bytes() == (plain / rel).read_bytes()
    rn = next(r for r in m["files"] if r.get("name") == "rho_normal")
    assert "lamp_power" in rn["truth_method"]


@pytest.mark.parametrize("table, key, what", [
    ({"spread": 1.0}, "lamp_power.spread", "< 1"),
    ({"spread": -0.1}, "lamp_power.spread", ">= 0"),
    ({"gains": {"90": 0.0}}, "lamp_power.gains.90", "> 0"),
    ({"gains": {"33": 1.1}}, "lamp_power.gains.33", "not a light of the rig"),
    ({"gains": {"90": 1.1}, "spread": 0.1}, "lamp_power.gains", "not both"),
    ({"sigma": 0.1}, "lamp_power.sigma", "unknown key"),
])
def test_bad_tables_name_the_key(table, key, what):
    with pytest.raises(RigError, match=what) as ei:
        load_rig(overrides={"lamp_power": table})
    assert f"overrides: {key}" in str(ei.value)
