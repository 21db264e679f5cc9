"""Tests of the rig description (pbrtex.rig)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pbrtex import rig as rigmod
from pbrtex.rig import Rig, RigError, load_rig
from pbrtex.sensor import SensorModel

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def test_default_rig_loads():
    r = load_rig()
    assert isinstance(r, Rig)
    assert r.name == "default"
    assert r.textures == ("T1", "T5", "T11", "T14", "T15", "T20")
    assert r.image_size == (96, 96)
    assert r.footprint == 0.01
    assert r.distances == {"A": 1.0, "B": 1.5, "C": 2.0}
    assert r.elevation_deg == 55.0
    assert r.photometric_tilts_deg == (0.0, 90.0, 180.0, 270.0)
    assert r.test_tilts_deg == tuple(float(t) for t in range(0, 360, 30))
    assert r.reference_tilts_deg == (10.0, 100.0, 190.0, 280.0)
    assert r.irradiance == pytest.approx(math.pi)
    assert r.camera == "perspective" and r.integrator == "direct"
    assert r.mesh_oversampling >= 2 and r.sensor is None
    assert load_rig(None) == r


def test_thesis_rig_loads():
    r = load_rig(SCENES / "thesis.toml")
    assert r.name == "thesis"
    assert r.textures == tuple(f"T{i}" for i in range(1, 26))
    assert r.image_size == (408, 408)
    for k in (1.5, 2.0, 4 / 3):  # near views sit on whole far pixels (integral offsets)
        off = (r.image_size[0] - r.image_size[0] / k) / 2
        assert abs(off - round(off)) < 1e-9, k
    assert r.test_tilts_deg == tuple(float(t) for t in range(0, 360, 15))
    assert 3 * 133 <= min(r.image_size)  # 9 sub-images of 133x133 fit (thesis protocol)
    assert list(r.distances) == ["A", "B", "C"]


def test_both_rig_files_list_every_field():
    """The shipped files document every key explicitly (the effect tables and the optional catalogue
    as commented examples: a copied rig file keeps reading the packaged catalogue)."""
    import tomllib

    fields = set(Rig.__dataclass_fields__) - rigmod._NOT_KEYS - {"catalogue"}
    for name in ("default.toml", "thesis.toml", "relief.toml", "thesis_camera.toml"):
        with open(SCENES / name, "rb") as fh:
            assert set(tomllib.load(fh)) == fields | ({"sensor"} if name == "thesis_camera.toml" else set()), name
        assert '\n# catalogue = "' in (SCENES / name).read_text(), name


def test_relief_rig_is_the_default_rig_with_the_relief_textures():
    from pbrtex import textures

    a, b = load_rig(), load_rig(SCENES / "relief.toml")
    cat = textures.catalogue()
    assert {"T26", "T27", "T28", "T29"} <= set(b.textures)
    assert all(cat[t].group == "isotropic" for t in b.textures)
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        d.pop("name")
        d.pop("textures")
    assert da == db


def test_thesis_camera_is_the_thesis_rig_with_a_camera():
    """Same rig as thesis.toml but for the name and the sensor: 8-bit sRGB, shot and read noise,
    white-balanced channel gains, exposure 1 (the clip level is CPS's saturation level)."""
    from pbrtex import cps

    a, b = load_rig(SCENES / "thesis.toml"), load_rig(SCENES / "thesis_camera.toml")
    assert b.name == "thesis_camera" and a.sensor is None
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        d.pop("name")
        d.pop("sensor", None)
    assert da == db
    s = b.sensor
    assert s.bits == 8 and s.gamma == "srgb" and s.gain and 10_000 <= s.gain <= 20_000
    assert 5 <= s.read_noise <= 20 and max(s.gain_rgb) == 1.0 and s.vignetting is None
    assert s.exposure == 1.0 == cps.DEFAULT_SATURATED
    assert a.textures == tuple(f"T{i}" for i in range(1, 26))


def test_derived_geometry_hand_computed():
    r = load_rig()
    d_near = 96 * 0.01 / 2 / math.tan(math.radians(15.0))      # 1.791384...
    assert r.camera_distance("A") == pytest.approx(1.7913843, rel=1e-6)
    assert r.camera_distance("A") == pytest.approx(d_near)
    assert r.camera_distance("B") == pytest.approx(1.5 * d_near)
    assert r.camera_distance("C") == pytest.approx(3.5827687, rel=1e-6)
    assert r.footprint_at("A") == pytest.approx(0.01)
    assert r.footprint_at("B") == pytest.approx(0.015)
    assert r.footprint_at("C") == pytest.approx(0.02)
    assert r.view_size("C") == pytest.approx((1.92, 1.92))
    assert r.spacing == pytest.approx(0.005)
    assert r.surface_size() == pytest.approx((1.92 + 0.5, 1.92 + 0.5))
    with pytest.raises(RigError, match="'D'"):
        r.footprint_at("D")
    # non-unit first distance: footprint refers to the first (nearest) label
    r2 = load_rig(overrides={"distances": {"near": 2.0, "far": 3.0}, "image_size": [40, 60], "fov_deg": 90.0})
    assert r2.footprint_at("far") == pytest.approx(0.015)
    assert r2.camera_distance("near") == pytest.approx(40 * 0.01 / 2 / 1.0)
    assert r2.camera_distance("far") == pytest.approx(0.3)
    assert r2.view_size("far") == pytest.approx((0.6, 0.9))


def test_lights_and_vectors():
    r = load_rig()
    lights = r.lights()
    tilts = [t for t, _ in lights]
    assert tilts == sorted(tilts) and len(tilts) == 16
    roles = dict(lights)
    assert roles[0.0] == ("photometric", "test")
    assert roles[30.0] == ("test",)
    assert roles[10.0] == ("reference",)
    e = math.radians(55)
    np.testing.assert_allclose(r.light_vector(90.0), [0.0, math.cos(e), math.sin(e)], atol=1e-15)
    np.testing.assert_allclose(r.light_vector(0.0), [math.cos(e), 0.0, math.sin(e)])
    assert r.image_key(30.0) == "e055_t030"
    # negative / >360 tilts are wrapped; a tilt in two roles appears once
    r2 = load_rig(overrides={"test_tilts_deg": [-90.0, 45.0], "reference_tilts_deg": [370.0, 100, 190, 280]})
    t2 = dict(r2.lights())
    assert t2[270.0] == ("photometric", "test")
    assert t2[10.0] == ("reference",)
    assert 45.0 in t2


def test_to_dict_is_json_and_complete():
    r = load_rig(overrides={"sensor": {"gain": 1000.0, "bits": 12, "gamma": "srgb"}})
    d = r.to_dict()
    s = json.dumps(d)
    back = json.loads(s)
    assert back["distances"] == {"A": 1.0, "B": 1.5, "C": 2.0}
    assert back["image_size"] == [96, 96]
    assert back["sensor"] == {"exposure": 1.0, "gain": 1000.0, "read_noise": 0.0, "bits": 12, "gamma": "srgb",
                              "vignetting": None, "vignetting_corner": None, "gain_rgb": [1.0, 1.0, 1.0]}
    # the effect tables appear only when set (old render folders keep their fingerprint)
    assert set(back) == set(Rig.__dataclass_fields__) - rigmod._NOT_KEYS | {"sensor"}
    assert back["catalogue"] is None                   # the packaged catalogue
    # a dict written back (with tuples as lists) validates to the same rig
    d2 = dict(back)
    assert load_rig(overrides=d2) == r


def test_overrides():
    r = load_rig(overrides={"textures": "T1, T15", "variant": "scalar_rgb", "seed": 3, "spp": None})
    assert r.textures == ("T1", "T15")
    assert r.variant == "scalar_rgb" and r.seed == 3
    assert r.spp == load_rig().spp          # None is ignored
    from pbrtex import textures

    assert load_rig(overrides={"textures": "all"}).textures == tuple(textures.catalogue())
    assert load_rig(overrides={"textures": "all"}).textures[:25] == tuple(f"T{i}" for i in range(1, 26))
    assert load_rig(overrides={"textures": ["T2"]}).textures == ("T2",)
    assert load_rig(overrides={"image_size": 64}).image_size == (64, 64)


def test_sensor_table_and_merge(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text('textures = ["T1"]\n[sensor]\ngain = 500.0\nread_noise = 3.0\n')
    r = load_rig(p)
    assert r.name == "r"                               # defaults to the file stem
    assert r.sensor == SensorModel(gain=500.0, read_noise=3.0)
    r2 = load_rig(p, overrides={"sensor": {"bits": 8}})
    assert r2.sensor == SensorModel(gain=500.0, read_noise=3.0, bits=8)
    assert r.elevation_deg == 55.0                     # omitted keys take the defaults


def test_sensor_vignetting_and_channel_gains():
    """cos4 without a corner value: the natural vignetting of the rig's camera, resolved on loading
    (1/(1 + tan²θ_c)² with tan θ_c = tan(fov/2)·√2 for a square image), recorded and round-tripped."""
    r = load_rig(overrides={"sensor": {"vignetting": "cos4", "gain_rgb": [0.7, 1, 0.4]}})
    t = math.tan(math.radians(15.0)) * math.sqrt(2.0)
    assert r.sensor.vignetting == "cos4"
    assert r.sensor.vignetting_corner == pytest.approx(1 / (1 + t * t) ** 2, rel=1e-12)
    assert r.sensor.gain_rgb == (0.7, 1.0, 0.4)
    back = json.loads(json.dumps(r.to_dict()))
    assert back["sensor"]["vignetting_corner"] == pytest.approx(0.76464, abs=1e-5)
    assert load_rig(overrides=back) == r
    wide = load_rig(overrides={"fov_deg": 60.0, "sensor": {"vignetting": "cos4"}})
    assert wide.sensor.vignetting_corner < r.sensor.vignetting_corner
    given = load_rig(overrides={"sensor": {"vignetting": "radial", "vignetting_corner": 0.9}})
    assert given.sensor.vignetting_corner == 0.9
    assert load_rig(overrides={"sensor": {"vignetting": "none"}}).sensor.vignetting is None


BAD = [
    ({"elevation_deg": 0.0}, "elevation_deg", "> 0"),
    ({"elevation_deg": 90.5}, "elevation_deg", "<= 90"),
    ({"elevation_deg": -10}, "elevation_deg", "> 0"),
    ({"elevation_deg": "high"}, "elevation_deg", "number"),
    ({"photometric_tilts_deg": [0.0, 120.0]}, "photometric_tilts_deg", "at least 3"),
    ({"photometric_tilts_deg": [0.0, 120.0, float("nan")]}, r"photometric_tilts_deg\[2\]", "finite"),
    ({"test_tilts_deg": [0.0, float("inf")]}, r"test_tilts_deg\[1\]", "finite"),
    ({"test_tilts_deg": [0.0, 360.0]}, "test_tilts_deg", "duplicate"),
    ({"test_tilts_deg": [10.2, 10.4]}, "test_tilts_deg", "same image name"),
    ({"reference_tilts_deg": 10}, "reference_tilts_deg", "list"),
    ({"distances": {"A": 1.0, "B": 1.0}}, "distances.B", "strictly increasing"),
    ({"distances": {"A": 2.0, "B": 1.5}}, "distances.B", "strictly increasing"),
    ({"distances": {"A": -1.0, "B": 1.5}}, "distances.A", "> 0"),
    ({"distances": {}}, "distances", "table"),
    ({"distances": {"A B": 1.0}}, "distances", "alphanumeric"),
    ({"image_size": [0, 96]}, r"image_size\[0\]", ">= 1"),
    ({"image_size": [96, 96, 3]}, "image_size", "height, width"),
    ({"image_size": [96.5, 96]}, r"image_size\[0\]", "integer"),
    ({"footprint": 0.0}, "footprint", "> 0"),
    ({"fov_deg": 180.0}, "fov_deg", "< 180"),
    ({"spp": 0}, "spp", ">= 1"),
    ({"spp": True}, "spp", "integer"),
    ({"mesh_oversampling": 1}, "mesh_oversampling", ">= 2"),
    ({"truth_samples": 0}, "truth_samples", ">= 1"),
    ({"max_depth": 0}, "max_depth", ">= 1"),
    ({"integrator": "path", "max_depth": 1}, "max_depth", "path"),
    ({"integrator": "volpath"}, "integrator", "volpath"),
    ({"camera": "fisheye"}, "camera", "fisheye"),
    ({"variant": "cuda_ad_rgb"}, "variant", "cuda_ad_rgb"),
    ({"sampler": "sobol"}, "sampler", "sobol"),
    ({"seed": -1}, "seed", ">= 0"),
    ({"irradiance": 0.0}, "irradiance", "> 0"),
    ({"margin": -0.1}, "margin", ">= 0"),
    ({"textures": ["T1", "T99"]}, "textures", "T99"),
    ({"textures": []}, "textures", "non-empty"),
    ({"textures": ["T1", "T1"]}, "textures", "duplicate"),
    ({"name": ""}, "name", "non-empty"),
    ({"sensor": {"gain": -1.0}}, "sensor.gain", "> 0"),
    ({"sensor": {"bits": 0}}, "sensor.bits", ">= 1"),
    ({"sensor": {"bits": 40}}, "sensor.bits", "<= 32"),
    ({"sensor": {"gamma": "log"}}, "sensor.gamma", "srgb"),
    ({"sensor": {"gamma": -2.0}}, "sensor.gamma", "> 0"),
    ({"sensor": {"exposure": 0.0}}, "sensor.exposure", "> 0"),
    ({"sensor": {"noise": 1.0}}, "sensor.noise", "unknown key"),
    ({"sensor": 3}, "sensor", "table"),
    ({"sensor": {"vignetting": "cos5"}}, "sensor.vignetting", "not one of"),
    ({"sensor": {"vignetting": "radial"}}, "sensor.vignetting_corner", "required"),
    ({"camera": "orthographic", "sensor": {"vignetting": "cos4"}}, "sensor.vignetting_corner", "required"),
    ({"sensor": {"vignetting": "radial", "vignetting_corner": 1.2}}, "sensor.vignetting_corner", "<= 1"),
    ({"sensor": {"vignetting_corner": 0.8}}, "sensor.vignetting_corner", "without"),
    ({"sensor": {"gain_rgb": [1.0, 0.5]}}, "sensor.gain_rgb", "three"),
    ({"sensor": {"gain_rgb": [1.0, 0.5, 0.0]}}, r"sensor.gain_rgb\[2\]", "> 0"),
    ({"sensor": {"gain_rgb": [1.0, 1.5, 0.5]}}, r"sensor.gain_rgb\[1\]", "<= 1"),
    ({"elevation": 55.0}, "elevation", "unknown key"),
    ({"specular": {"weight": 1.5}}, "specular.weight", "<= 1"),
    ({"specular": {"roughness": 0.0}}, "specular.roughness", "> 0"),
    ({"specular": {"ior": 1.0}}, "specular.ior", "> 1"),
    ({"specular": {"model": "phong"}}, "specular.model", "not one of"),
    ({"specular": {"shininess": 3}}, "specular.shininess", "unknown key"),
    ({"specular": 1}, "specular", "table"),
    ({"lamps": {"kind": "laser"}}, "lamps.kind", "not one of"),
    ({"lamps": {"kind": "point"}}, "lamps.distance", "required"),
    ({"lamps": {"kind": "point", "distance": -1.0}}, "lamps.distance", "> 0"),
    ({"lamps": {"distance": 5.0}}, "lamps.distance", "directional"),
    ({"lamps": {"kind": "point", "distance": 5.0, "cutoff_deg": 30.0}}, "lamps.cutoff_deg", "spot"),
    ({"lamps": {"kind": "spot", "distance": 5.0}}, "lamps.cutoff_deg", "required"),
    ({"lamps": {"kind": "spot", "distance": 5.0, "cutoff_deg": 30.0, "beam_width_deg": 30.0}},
     "lamps.beam_width_deg", "< 30"),
    ({"lamps": {"kind": "spot", "distance": 2.0, "cutoff_deg": 20.0}}, "lamps.cutoff_deg", "whole view"),
    ({"lamps": {"colour": [1.0, 0.0, 1.0]}}, r"lamps.colour\[1\]", "> 0"),
    ({"lamps": {"colour": [1.0, 1.0]}}, "lamps.colour", r"\[r, g, b\]"),
    ({"lamps": {"colours": {"45": [1.0, 1.0, 1.0]}}}, "lamps.colours.45", "not a light of the rig"),
    ({"lamps": {"colours": {"up": [1.0, 1.0, 1.0]}}}, "lamps.colours.up", "tilt in degrees"),
    ({"lamps": {"flat_fields": "yes"}}, "lamps.flat_fields", "true or false"),
    ({"lamps": {"brightness": 2.0}}, "lamps.brightness", "unknown key"),
]


@pytest.mark.parametrize("override, key, what", BAD)
def test_bad_values_in_overrides(override, key, what):
    with pytest.raises(RigError, match=what) as ei:
        load_rig(overrides=override)
    msg = str(ei.value)
    assert "\n" not in msg
    assert msg.startswith("overrides: ")
    assert pytest.importorskip("re").search(rf"\b{key}", msg), msg
    assert isinstance(ei.value, ValueError)


def test_bad_values_in_file_name_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('elevation_deg = 95.0\n')
    with pytest.raises(RigError, match=r"bad\.toml: elevation_deg: must be <= 90"):
        load_rig(p)
    p.write_text('spp = 16\ncolour = "red"\n')
    with pytest.raises(RigError, match=r"bad\.toml: colour: unknown key") as ei:
        load_rig(p)
    assert "\n" not in str(ei.value)
    p.write_text('[distances]\nA = 1.0\nB = 0.5\n')
    with pytest.raises(RigError, match=r"bad\.toml: distances\.B"):
        load_rig(p)
    p.write_text('[sensor]\nbitz = 8\n')
    with pytest.raises(RigError, match=r"bad\.toml: sensor\.bitz: unknown key"):
        load_rig(p)


def test_unreadable_files(tmp_path):
    with pytest.raises(RigError, match="does not exist"):
        load_rig(tmp_path / "nope.toml")
    with pytest.raises(RigError, match="folder"):
        load_rig(tmp_path)
    p = tmp_path / "broken.toml"
    p.write_text("spp = \n")
    with pytest.raises(RigError, match=r"broken\.toml: invalid TOML"):
        load_rig(p)


def test_effect_tables_defaults_merge_and_round_trip(tmp_path):
    """Each effect is off without its table; a table fills in its defaults; overrides merge into the file's
    table; to_dict of a rig with effects loads back to the same rig."""
    from pbrtex import render as R

    from pbrtex.capture import light_strength

    r = load_rig()
    assert r.specular is None and r.lamps is None and light_strength(r, 0.0) is None and r.capture_effects == {}
    assert r.render_settings() == R.RenderSettings(spp=36, sampler="multijitter", integrator="direct", max_depth=2,
                                                   irradiance=math.pi)
    p = tmp_path / "fx.toml"
    p.write_text(SCENES.joinpath("default.toml").read_text() + '\n[specular]\nroughness = 0.1\n[lamps]\nkind = "spot"\n'
                 'distance = 10.0\ncutoff_deg = 30.0\ncolour = [1.1, 1.0, 0.9]\ncolours = { "90" = [1.2, 1.0, 0.8], '
                 '"-90" = [0.9, 1.0, 1.1] }\n')
    r = load_rig(p, {"lamps": {"flat_fields": False}, "specular": {"weight": 0.5}})
    assert r.specular == R.Specular(model="dichromatic", weight=0.5, roughness=0.1, ior=1.5)
    assert r.lamps.kind == "spot" and r.lamps.beam_width_deg == pytest.approx(22.5) and not r.lamps.flat_fields
    assert light_strength(r, 90.0) == (1.2, 1.0, 0.8) and light_strength(r, 270.0) == (0.9, 1.0, 1.1)
    assert light_strength(r, 0.0) == (1.1, 1.0, 0.9)
    st = r.render_settings()
    assert st.lamp == R.Lamp("spot", 10.0, math.radians(30.0), math.radians(22.5)) and st.specular == r.specular
    back = json.loads(json.dumps(r.to_dict()))
    assert back["lamps"]["colours"] == {"90": [1.2, 1.0, 0.8], "270": [0.9, 1.0, 1.1]}
    assert load_rig(overrides=back) == r
    eff = r.effects()
    assert eff["finite_lamps"]["cutoff_deg"] == 30.0 and eff["light_colours"]["270"] == [0.9, 1.0, 1.1]
    # a point lamp flat-fields by default; a directional one only when asked
    assert load_rig(overrides={"lamps": {"kind": "point", "distance": 5.0}}).lamps.flat_fields
    assert not load_rig(overrides={"lamps": {"colour": [1.0, 1.0, 1.0]}}).lamps.flat_fields
    assert load_rig(overrides={"lamps": {"flat_fields": True}}).lamps.flat_fields


def test_rig_is_frozen():
    r = load_rig()
    with pytest.raises(Exception):
        r.spp = 3  # type: ignore[misc]
    assert rigmod.default_rig_path().read_bytes() == (SCENES / "default.toml").read_bytes()


def test_view_offsets_hand_worked():
    r = load_rig(overrides={"image_size": [400, 400]})
    off = r.view_offsets()
    assert off[("A", "C")] == (100.0, 100.0)               # (400 - 200) / 2
    assert off[("A", "B")][0] == pytest.approx(200 / 3)    # (400 - 266.67) / 2
    assert off[("B", "C")] == (50.0, 50.0)                 # (400 - 300) / 2
    assert [m.split(" ")[0] for m in r.misaligned_views()] == ["A->B"]
    assert load_rig(overrides={"image_size": [96, 96]}).misaligned_views() == []


# ------------------------------------------------------------------ capture-effect registry
PLUGIN = '''
from dataclasses import dataclass

from pbrtex.registry import register_effect


@dataclass(frozen=True)
class Haze:
    density: float


def validate(table, rig, ck):
    return Haze(ck.number("haze.density", table.get("density", 0.1), lo=0.0))


register_effect(name="haze", options={"density": 0.1}, validate=validate,
                describe=lambda s: f"haze (density {s.density:g})",
                summary=lambda s, rig, textures: {"haze": None if s is None else s.density},
                config=lambda s: {"density": s.density})
'''


@pytest.fixture()
def haze_plugin(tmp_path, monkeypatch):
    """A capture effect defined in a plug-in file, loaded as ``--plugin PATH`` loads it (unregistered, and
    the list of loaded plug-ins restored, after)."""
    from pbrtex import registry

    monkeypatch.setattr(registry, "_extra", list(registry._extra))
    path = tmp_path / "haze_plugin.py"
    path.write_text(PLUGIN)
    registry.load_plugins([str(path)])
    yield path
    registry.CAPTURE_EFFECTS.unregister("haze")


def test_unknown_table_names_the_key_and_lists_the_registered_effects(tmp_path):
    from pbrtex.registry import CAPTURE_EFFECTS

    p = tmp_path / "fog.toml"
    p.write_text('[fog]\ndensity = 0.2\n')
    with pytest.raises(RigError) as ei:
        load_rig(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}: fog: unknown table [fog]") and "--plugin" in msg
    for name in ("specular", "lamps", "sensor"):
        assert name in msg and name in CAPTURE_EFFECTS
    assert "interreflection" not in msg.split("registered:")[1].split(";")[0]   # no table of its own


def test_a_plugin_effect_table_validates_records_and_round_trips(haze_plugin):
    with pytest.raises(RigError, match=r"overrides: haze\.thickness: unknown key; valid keys: density"):
        load_rig(overrides={"haze": {"thickness": 1.0}})
    with pytest.raises(RigError, match=r"haze\.density: must be >= 0"):
        load_rig(overrides={"haze": {"density": -1.0}})
    r = load_rig(overrides={"haze": {"density": 0.3}})
    assert r.haze.density == 0.3 and r.effect("haze") == r.haze and load_rig().haze is None
    assert r.effects()["haze"] == 0.3 and load_rig().effects()["haze"] is None
    back = json.loads(json.dumps(r.to_dict()))
    assert back["haze"] == {"density": 0.3} and load_rig(overrides=back) == r
    # the effect changes nothing it does not declare
    assert r.render_settings() == load_rig().render_settings()


def test_register_effect_rejects_malformed_entries():
    from pbrtex.registry import RegistryError, register_effect

    with pytest.raises(RegistryError, match="unexpected keyword"):
        register_effect(name="bad", options={}, validate=lambda t, r, c: t, describe=str, colour=1)
    with pytest.raises(RegistryError, match="callables"):
        register_effect(name="bad", options={}, validate=None, describe=str)
    with pytest.raises(RegistryError, match="options must be a mapping"):
        register_effect(name="bad", options=["a"], validate=lambda t, r, c: t, describe=str)
    with pytest.raises(RegistryError, match="already registered"):
        register_effect(name="sensor", options={}, validate=lambda t, r, c: t, describe=str)


# ------------------------------------------------------------------ the rig's texture catalogue
MY_CATALOGUE = """
[G1]
group = "isotropic"
name = "glossy bumps"
height = { generator = "fbm", aasr = 0.3, wavelength_min = 0.03, wavelength_max = 0.12 }
albedo = { generator = "plain", colour = [0.5, 0.4, 0.3] }
specular = { weight = 0.5, roughness = 0.05 }

[G2]
group = "rough"
name = "matte bumps"
height = { generator = "fbm", aasr = 0.2, wavelength_min = 0.03, wavelength_max = 0.12 }
albedo = { generator = "plain", colour = [0.3, 0.3, 0.3] }
"""


def test_catalogue_key_is_relative_to_the_rig_file_and_carried_by_the_rig(tmp_path, monkeypatch):
    import hashlib

    from pbrtex import textures

    cat = tmp_path / "project" / "cats" / "my.toml"
    cat.parent.mkdir(parents=True)
    cat.write_text(MY_CATALOGUE)
    rig_file = tmp_path / "project" / "rig.toml"
    rig_file.write_text('catalogue = "cats/my.toml"\ntextures = "all"\n')
    monkeypatch.chdir(tmp_path)                       # not the rig's folder
    r = load_rig(rig_file)
    assert r.catalogue == str(cat.resolve()) and r.textures == ("G1", "G2")
    assert r.texture_spec("G1").name == "glossy bumps" and r.texture_spec("G2").group == "rough"
    assert r.catalogue_sha256 == hashlib.sha256(cat.read_bytes()).hexdigest()
    assert r.catalogue_path() == cat.resolve()
    with pytest.raises(RigError, match=r"my\.toml: unknown texture id 'T1'; valid ids: G1, G2"):
        r.texture_spec("T1")
    # a packaged id is unknown here, and a G id in the packaged catalogue
    with pytest.raises(RigError, match=r"overrides: textures: unknown texture id\(s\) \[.T1.\] in .*my\.toml"):
        load_rig(rig_file, overrides={"textures": "T1"})
    with pytest.raises(RigError, match=r"textures: unknown texture id\(s\) \['G1'\] in the packaged catalogue"):
        load_rig(overrides={"textures": "G1"})
    # an override is relative to the current folder
    assert load_rig(overrides={"catalogue": "project/cats/my.toml", "textures": "G2"}).catalogue == str(cat.resolve())
    # the record round-trips (the absolute path), and the default rig reads the packaged catalogue
    back = json.loads(json.dumps(r.to_dict()))
    assert back["catalogue"] == str(cat.resolve()) and load_rig(overrides=back) == r
    d = load_rig()
    assert d.catalogue is None and d.texture_specs == textures.catalogue()
    assert d.catalogue_path() == textures.default_catalogue_path()
    assert d.catalogue_sha256 == hashlib.sha256(textures.default_catalogue_path().read_bytes()).hexdigest()


def test_catalogue_of_the_rig_gives_the_textures_own_specular(tmp_path):
    """A catalogue entry's specular values reach the render settings through the rig, not the packaged
    catalogue (which sets none)."""
    from pbrtex.geometry import Specular
    from pbrtex.plugins.capture_gloss import texture_specular

    (tmp_path / "my.toml").write_text(MY_CATALOGUE)
    (tmp_path / "rig.toml").write_text('catalogue = "my.toml"\ntextures = ["G1", "G2"]\n[specular]\nroughness = 0.3\n')
    r = load_rig(tmp_path / "rig.toml")
    assert texture_specular(r, "G1") == Specular(weight=0.5, roughness=0.05)
    assert r.render_settings("G1").specular == Specular(weight=0.5, roughness=0.05)
    assert r.render_settings("G2").specular == Specular(roughness=0.3) == r.specular
    assert r.effects(["G1", "G2"])["specular_by_texture"] == {
        "G1": {"model": "dichromatic", "weight": 0.5, "roughness": 0.05, "ior": 1.5}}


@pytest.mark.parametrize("text, needle", [
    ('catalogue = "nope.toml"\n', r"rig\.toml: catalogue: texture catalogue .*nope\.toml does not exist"),
    ('catalogue = "sub"\n', r"rig\.toml: catalogue: .*sub is a folder"),
    ('catalogue = 3\n', r"rig\.toml: catalogue: expected the path of a texture catalogue"),
    ('catalogue = "broken.toml"\n', r"rig\.toml: catalogue: texture catalogue .*broken\.toml: invalid TOML"),
    ('catalogue = "bad.toml"\n', r"rig\.toml: catalogue: .*bad\.toml: \[X1\]\.group: 'wavy' is not one of"),
])
def test_bad_catalogue_names_the_rig_file_and_the_key(tmp_path, text, needle):
    (tmp_path / "sub").mkdir()
    (tmp_path / "broken.toml").write_text("[X1\n")
    (tmp_path / "bad.toml").write_text(MY_CATALOGUE.replace("[G1]", "[X1]").replace('"isotropic"', '"wavy"'))
    (tmp_path / "rig.toml").write_text(text)
    with pytest.raises(RigError, match=needle) as ei:
        load_rig(tmp_path / "rig.toml")
    assert "\n" not in str(ei.value)
