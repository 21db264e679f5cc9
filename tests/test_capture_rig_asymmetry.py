"""The rig asymmetries (pbrtex/plugins/capture_rig_geometry.py: ``[lamp_offset]``, ``[lamp_distance]``,
``[lamp_aim]``; pbrtex/plugins/capture_lamp_colour.py: ``[lamp_colour]``) and the true lamp placement of
:class:`pbrtex.geometry.Lamp` behind them.

Oracles: lamp positions, aim points and irradiances worked by hand (a 3-4-5 triangle, a spot turned
sideways by α meets the table at ``R tan α`` beside the centre, the linear spot ramp); a white plane
rendered under a displaced lamp against ``I·cos θ·falloff/(π r²)`` written out here from the lamp's
hand-placed position (not :func:`pbrtex.geometry.lamp_field`), within 5 σ of the pixel's samples; a
flat Lambertian plane under an uncoloured lamp of factors c renders ``ρ E c L_z/π`` exactly; effects of
zero strength give the same render settings and the same files as the rig without them.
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
from pbrtex.geometry import Lamp, RenderSettings, View, lamp_field
from pbrtex.rig import RigError, load_rig

E = math.pi
L345 = np.array([0.6, 0.0, 0.8])           # tilt 0, elevation asin 0.8


def _centre_view() -> View:
    return View((1, 1), 1e-6, "orthographic", 3.0)   # one pixel, at the origin


# ----------------------------------------------------------------- the model, by hand
def test_offset_lamp_position_direction_and_irradiance_by_hand():
    lamp = Lamp("point", 5.0, axis_offset=(1.0, 0.0))
    np.testing.assert_allclose(lamp.position(L345), [4.0, 0.0, 4.0], atol=1e-12)        # (1,0,0) + 5·L
    vec, irr = lamp_field(_centre_view(), np.zeros((1, 1)), L345, RenderSettings(lamp=lamp))
    # r² = 4² + 4² = 32, intensity E·5²: E·25/32 across the beam, from 45° above +x
    assert irr[0, 0] == pytest.approx(E * 25.0 / 32.0, rel=1e-12)
    np.testing.assert_allclose(vec[0, 0], [2 ** -0.5, 0.0, 2 ** -0.5], atol=1e-12)
    # the nominal lamp: E at the centre, along L
    vec0, irr0 = lamp_field(_centre_view(), np.zeros((1, 1)), L345, RenderSettings(lamp=Lamp("point", 5.0)))
    assert irr0[0, 0] == pytest.approx(E, rel=1e-12) and np.allclose(vec0[0, 0], L345, atol=1e-12)


def test_per_position_distance_by_hand():
    lamp = Lamp("point", 5.0, distances=((0.0, 4.0), (math.pi, 10.0)))
    np.testing.assert_allclose(lamp.position(L345), [2.4, 0.0, 3.2], atol=1e-12)
    _, irr = lamp_field(_centre_view(), np.zeros((1, 1)), L345, RenderSettings(lamp=lamp))
    assert irr[0, 0] == pytest.approx(E * 25.0 / 16.0, rel=1e-12)                        # same lamp, 4 instead of 5
    back = np.array([-0.6, 0.0, 0.8])
    _, irr = lamp_field(_centre_view(), np.zeros((1, 1)), back, RenderSettings(lamp=lamp))
    assert irr[0, 0] == pytest.approx(E / 4.0, rel=1e-12)
    side = np.array([0.0, 0.6, 0.8])                                                     # not listed: nominal
    np.testing.assert_allclose(lamp.position(side), [0.0, 3.0, 4.0], atol=1e-12)


def test_aim_error_turns_the_spot_sideways_by_alpha_by_hand():
    alpha = math.radians(15.0)
    lamp = Lamp("spot", 5.0, math.radians(20.0), math.radians(10.0), aims=((0.0, alpha, math.pi / 2),))
    pos = lamp.position(L345)
    axis = lamp.aim_target(L345) - pos
    # turned toward +y: the axis meets z = 0 at (0, R tan α) beside the centre
    hit = pos - pos[2] / axis[2] * axis
    np.testing.assert_allclose(hit, [0.0, 5.0 * math.tan(alpha), 0.0], atol=1e-12)
    # at the centre the spot's falloff is (20 − 15)/(20 − 10) = 1/2 of the beam
    _, irr = lamp_field(_centre_view(), np.zeros((1, 1)), L345, RenderSettings(lamp=lamp))
    assert irr[0, 0] == pytest.approx(E * 0.5, rel=1e-9)
    # the same spot without the aim error: E
    _, irr = lamp_field(_centre_view(), np.zeros((1, 1)), L345,
                        RenderSettings(lamp=Lamp("spot", 5.0, math.radians(20.0), math.radians(10.0))))
    assert irr[0, 0] == pytest.approx(E, rel=1e-12)


def test_offset_spot_aims_at_the_circle_centre():
    lamp = Lamp("spot", 5.0, math.radians(30.0), math.radians(20.0), axis_offset=(0.5, -0.25))
    np.testing.assert_allclose(lamp.aim_target(L345, (0.0, 0.0, 0.0)), [0.5, -0.25, 0.0], atol=1e-15)


@pytest.mark.parametrize("kw, what", [
    ({"kind": "directional", "axis_offset": (0.1, 0.0)}, "point or spot"),
    ({"kind": "point", "distance": 1.0, "distances": ((0.0, -1.0),)}, "> 0"),
    ({"kind": "point", "distance": 1.0, "aims": ((0.0, 0.1, 0.0),)}, "only a spot"),
    ({"kind": "point", "distance": 1.0, "axis_offset": (math.nan, 0.0)}, "finite"),
])
def test_lamp_rejects_impossible_placements(kw, what):
    with pytest.raises(ValueError, match=what):
        Lamp(**kw)


# ----------------------------------------------------------------- rig tables
POINT = {"kind": "point", "distance": 5.0}
SPOT = {"kind": "spot", "distance": 5.0, "cutoff_deg": 40.0, "beam_width_deg": 5.0}


def test_tables_give_the_lamp_placement_and_zero_strength_is_the_nominal_rig():
    r = load_rig(overrides={"lamps": POINT, "lamp_offset": {"dx": 0.3, "dy": -0.1},
                            "lamp_distance": {"spread": 0.1, "phase_deg": 90.0}})
    lamp = r.render_settings("T1").lamp
    L = r.light_vector(90.0)   # R_90 = 5·1.1 from the circle centre (0.3, −0.1)
    np.testing.assert_allclose(lamp.position(L), np.array([0.3, -0.1, 0.0]) + 5.5 * L, atol=1e-12)
    assert r.effects()["lamp_distance"]["270"] == pytest.approx(4.5, abs=1e-12)
    assert r.effects()["lamp_axis_offset"] == [0.3, -0.1]
    nominal = load_rig(overrides={"lamps": SPOT}).render_settings("T1")
    zero = load_rig(overrides={"lamps": SPOT, "lamp_offset": {"dx": 0.0}, "lamp_distance": {"spread": 0.0},
                               "lamp_aim": {"angle_deg": 0.0, "direction_deg": 30.0}}).render_settings("T1")
    assert zero == nominal
    assert "lamp_offset" not in load_rig().effects() and "lamp_colour" not in load_rig().effects()


@pytest.mark.parametrize("over, key, what", [
    ({"lamp_offset": {"dx": "far"}}, "lamp_offset.dx", "finite number"),
    ({"lamp_offset": {"dz": 1.0}}, "lamp_offset.dz", "unknown key"),
    ({"lamp_distance": {"spread": 1.0}}, "lamp_distance.spread", "< 1"),
    ({"lamp_distance": {"distances": {"90": 0.0}}}, "lamp_distance.distances.90", "> 0"),
    ({"lamp_distance": {"distances": {"33": 5.0}}}, "lamp_distance.distances.33", "not a light of the rig"),
    ({"lamp_distance": {"distances": {"90": 5.0}, "spread": 0.1}}, "lamp_distance.distances", "not both"),
    ({"lamp_aim": {"angle_deg": 90.0}}, "lamp_aim.angle_deg", "< 90"),
    ({"lamp_aim": {"angles_deg": {"0": -1.0}}}, "lamp_aim.angles_deg.0", ">= 0"),
    ({"lamp_colour": {"spread": -0.1}}, "lamp_colour.spread", ">= 0"),
    ({"lamp_colour": {"weights": [1.0, 0.0]}}, "lamp_colour.weights", "three numbers"),
    ({"lamp_colour": {"weights": [2.0, 0.0, -1.0]}}, "lamp_colour.weights[0]", "<= 1"),
    ({"lamp_colour": {"colours": {"90": [1.0, 0.0, 1.0]}}}, "lamp_colour.colours.90[1]", "> 0"),
    ({"lamp_colour": {"colours": {"90": [1.0, 1.0, 1.0]}, "spread": 0.1}}, "lamp_colour.colours", "not both"),
])
def test_bad_tables_name_the_key(over, key, what):
    with pytest.raises(RigError, match=what) as ei:
        load_rig(overrides={"lamps": SPOT, **over})
    assert f"overrides: {key}" in str(ei.value)


@pytest.mark.parametrize("over, what", [
    ({"lamp_offset": {"dx": 0.1}}, r"\[lamp_offset\]: needs finite lamps"),
    ({"lamp_distance": {"spread": 0.1}}, r"\[lamp_distance\]: needs finite lamps"),
    ({"lamps": POINT, "lamp_aim": {"angle_deg": 2.0}}, r"\[lamp_aim\]: needs spot lamps.*got 'point'"),
    ({"lamps": SPOT, "lamp_aim": {"angle_deg": 41.0}}, r"\[lamp_aim\]: angle_deg: .*cutoff 40"),
    ({"lamps": SPOT, "lamp_offset": {"dx": 3.0}}, r"\[lamp_offset\]: the spot at tilt .* no longer lights"),
])
def test_placements_the_lamps_cannot_take_are_refused_before_any_render(over, what):
    rig = load_rig(overrides=over)
    with pytest.raises(RigError, match=what):
        rig.render_settings("T1")


def test_uncorrected_colour_law_by_hand():
    r = load_rig(overrides={"lamp_colour": {"spread": 0.2, "phase_deg": 30.0}})
    # 1 + 0.2·(1, 0, −1)·cos(τ − 30°): τ = 30 -> (1.2, 1, 0.8); 120 -> white; 210 -> (0.8, 1, 1.2)
    assert light_strength(r, 30.0) == pytest.approx((1.2, 1.0, 0.8), abs=1e-15)
    assert light_strength(r, 120.0) == pytest.approx((1.0, 1.0, 1.0), abs=1e-15)
    assert r.lamp_colour.colour(210.0) == pytest.approx((0.8, 1.0, 1.2), abs=1e-15)
    t = load_rig(overrides={"lamp_colour": {"colours": {"90": [1.1, 1.0, 0.9]}}, "lamp_power": {"gains": {"90": 0.5}}})
    assert light_strength(t, 90.0) == pytest.approx((0.55, 0.5, 0.45), abs=1e-15)   # factors multiply
    assert light_strength(t, 0.0) == pytest.approx((1.0, 1.0, 1.0), abs=1e-15)


# ----------------------------------------------------------------- renders
def _closed_form(view: View, pos: np.ndarray, intensity: float, sub: int, axis: np.ndarray | None = None,
                 cut: float = 0.0, beam: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Footprint mean and half-range over each pixel of I·cos θ·falloff/(π r²) on z = 0 (white plane),
    with the lamp at ``pos`` (orthographic view at the origin)."""
    h, w = view.image_size
    f = view.footprint / sub
    xs = (np.arange(w * sub) + 0.5) * f - w * view.footprint / 2
    ys = h * view.footprint / 2 - (np.arange(h * sub) + 0.5) * f
    X, Y = np.meshgrid(xs, ys)
    d = np.stack([pos[0] - X, pos[1] - Y, np.full_like(X, pos[2])], axis=-1)
    r = np.linalg.norm(d, axis=-1)
    val = intensity * (d[..., 2] / r) / r ** 2 / np.pi
    if axis is not None:
        theta = np.arccos(np.clip(-(d / r[..., None]) @ axis, -1, 1))      # angle off the spot's axis
        val = val * np.where(theta <= beam, 1.0, np.clip((cut - theta) / (cut - beam), 0.0, 1.0))
    v = val.reshape(h, sub, w, sub)
    return v.mean(axis=(1, 3)), (v.max(axis=(1, 3)) - v.min(axis=(1, 3))) / 2


@pytest.mark.render
@pytest.mark.parametrize("case", ["offset", "distance", "aim"])
def test_white_plane_under_the_displaced_lamp_is_the_closed_form(case, llvm):
    """Render vs the closed form of the hand-placed lamp (each pixel a mean of spp i.i.d. samples of the
    independent sampler: within 5 σ, σ ≤ (max − min over the pixel)/2/√spp, plus the quadrature's change)."""
    R0, el, spp = 1.2, math.radians(60.0), 64
    L = light_vector(math.radians(30.0), el)
    if case == "offset":
        lamp = Lamp("point", R0, axis_offset=(0.3, -0.2))
        pos = np.array([0.3, -0.2, 0.0]) + R0 * L
        axis = None
    elif case == "distance":
        lamp = Lamp("point", R0, distances=((math.radians(30.0), 0.9),))
        pos = 0.9 * L
        axis = None
    else:   # aimed 10° off toward −x: the axis turned in the plane of the line to the centre and −x
        alpha, psi = math.radians(10.0), math.pi
        lamp = Lamp("spot", R0, math.radians(35.0), math.radians(15.0), aims=((math.radians(30.0), alpha, psi),))
        pos = R0 * L
        n0 = -L
        u = np.array([-1.0, 0.0, 0.0])
        w = u - (u @ n0) * n0
        axis = math.cos(alpha) * n0 + math.sin(alpha) * w / np.linalg.norm(w)
    view = View((16, 16), 0.05, "orthographic", 3.0)
    settings = RenderSettings(spp=spp, sampler="independent", lamp=lamp)
    tile = R.HeightTile(np.zeros((8, 8), np.float32), np.ones((8, 8, 3), np.float32), 0.05)
    s = R.load_scene(tile, view, settings, margin=0.1, variant="llvm_ad_rgb")
    s.set_light(L)
    img = s.render(seed=3).astype(np.float64)
    kw = {} if axis is None else {"axis": axis, "cut": lamp.cutoff, "beam": lamp.beam_width}
    want, half = _closed_form(view, pos, E * R0 ** 2, 16, **kw)
    quad = np.abs(want - _closed_form(view, pos, E * R0 ** 2, 8, **kw)[0])
    for c in range(3):
        assert (np.abs(img[..., c] - want) <= 5 * half / math.sqrt(spp) + 2 * quad + 1e-6).all()
    # the closed form of the nominal lamp differs by far more than the bound
    nominal, _ = _closed_form(view, R0 * L, E * R0 ** 2, 8,
                              **({} if axis is None else {"axis": -L, "cut": lamp.cutoff, "beam": lamp.beam_width}))
    assert np.abs(nominal - want).max() > 0.05 * want.max()


def test_flat_plane_under_uncorrected_colour_is_exact(llvm):
    rig = load_rig(overrides={"lamp_colour": {"spread": 0.25, "phase_deg": 60.0}, "spp": 4, "irradiance": 2.0})
    rho = 0.4
    tile = R.HeightTile(np.zeros((8, 8), np.float32), np.full((8, 8, 3), rho, np.float32), 0.05)
    scene = R.load_scene(tile, View((6, 6), 0.05, "orthographic", 3.0), rig.render_settings("T1"), margin=0.1,
                         variant="llvm_ad_rgb")
    for tilt in (0.0, 150.0, 240.0):
        L = light_vector(math.radians(tilt), math.radians(55.0))
        c = 0.25 * math.cos(math.radians(tilt - 60.0))
        scene.set_light(L, light_strength(rig, tilt))
        img = scene.render(seed=1)
        for k, f in enumerate((1 + c, 1.0, 1 - c)):
            np.testing.assert_allclose(img[..., k], rho * 2.0 * f * L[2] / math.pi, rtol=1e-5)


RIG = """
name = "asym"
textures = ["T1"]
image_size = [12, 12]
footprint = 0.02
distances = { A = 1.0 }
camera = "orthographic"
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [0.0]
reference_tilts_deg = [10.0]
spp = 4
truth_samples = 2
margin = 0.06
seed = 5

[lamps]
kind = "point"
distance = 2.0
"""


@pytest.fixture(scope="module")
def renders(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("asym")
    tables = {"plain": "",
              "zero": "[lamp_offset]\ndx = 0.0\n[lamp_distance]\nspread = 0.0\n",
              "offset": "[lamp_offset]\ndx = 0.25\ndy = -0.1\n[lamp_colour]\ncolours = { \"90\" = [1.1, 1.0, 0.9] }\n"}
    out = {}
    for name, extra in tables.items():
        (d / f"{name}.toml").write_text(RIG + extra)
        out[name] = d / name
        RJ.render_dataset(load_rig(d / f"{name}.toml"), out[name], progress=False)
    return out


@pytest.mark.render
def test_zero_offset_and_spread_write_the_files_of_the_plain_rig(renders, llvm):
    plain, zero = datasets.load(renders["plain"]), datasets.load(renders["zero"])
    files = {r["path"]: r for r in plain.manifest["files"]}
    zfiles = {r["path"]: r for r in zero.manifest["files"]}
    assert set(files) == set(zfiles)
    for rel, r in files.items():
        assert (renders["zero"] / rel).read_bytes() == (renders["plain"] / rel).read_bytes(), rel
        z = zfiles[rel]
        own = {"lamp_axis_offset", "lamp_distance"}
        assert {k: v for k, v in z.items() if k not in own | {"sha256", "truth_method"}} == \
               {k: v for k, v in r.items() if k not in {"sha256", "truth_method"}}
        if r["kind"] == "image":
            assert z["lamp_axis_offset"] == [0.0, 0.0] and z["lamp_distance"] == 2.0


@pytest.mark.render
def test_offset_rig_records_the_true_lamp_and_its_flat_field_is_the_closed_form(renders, llvm):
    ds = datasets.load(renders["offset"])
    ds.verify()
    m = ds.manifest
    assert {e["name"] for e in m["capture_effects"]} >= {"lamps", "lamp_offset", "lamp_colour"}
    assert m["effects"]["lamp_axis_offset"] == [0.25, -0.1] and m["effects"]["lamp_colour"]["90"] == [1.1, 1.0, 0.9]
    for r in (r for r in m["files"] if r["kind"] == "image"):
        L = np.asarray(r["light"])
        pos = np.array([0.25, -0.1, 0.0]) + 2.0 * L
        np.testing.assert_allclose(r["lamp_position"], pos, atol=1e-12)
        assert r["lamp_axis_offset"] == [0.25, -0.1]
        assert "light_colour" not in r                    # the pipeline is not told the colour
        assert r["lamp_colour"] == ([1.1, 1.0, 0.9] if r["tilt_deg"] == 90.0 else [1.0, 1.0, 1.0])
    # flat field at tilt 0 (white) against E·R²·cos θ/(π r²) of the hand-placed lamp (orthographic camera):
    # any mean of samples over a pixel lies between the integrand's min and max there
    flat = next(r for r in m["files"] if r["kind"] == "flat" and r["tilt_deg"] == 0.0)
    img = io.read_exr(renders["offset"] / flat["path"]).astype(np.float64)
    pos = np.array([0.25, -0.1, 0.0]) + 2.0 * np.asarray(flat["light"])
    view = View((12, 12), 0.02, "orthographic", 3.0)
    want, half = _closed_form(view, pos, E * 4.0, 16)
    quad = np.abs(want - _closed_form(view, pos, E * 4.0, 8)[0])
    for c in range(3):
        assert (np.abs(img[..., c] - want) <= 2 * half + 2 * quad + 1e-6).all()
    nominal, _ = _closed_form(view, 2.0 * np.asarray(flat["light"]), E * 4.0, 8)
    assert np.abs(nominal - want).min() > 4 * (2 * half + 2 * quad).max()   # the offset lamp, not the nominal one


# ----------------------------------------------------------------- the tilt study's configurations
def _tilt_study():
    import importlib.util
    import sys

    exp = Path(__file__).resolve().parents[1] / "experiments"
    sys.path.insert(0, str(exp))          # tilt_study imports its sibling study_runs
    try:
        spec = importlib.util.spec_from_file_location("pbrtex_tilt_study_asym", exp / "tilt_study.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = mod      # its dataclasses look their module up
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(exp))
    return mod


def test_tilt_study_asymmetries_load_with_their_stated_strengths():
    ts = _tilt_study()
    base = load_rig(overrides=dict(ts.QUICK))
    R0 = ts.lamp_distance(base)
    assert R0 == pytest.approx(2.6 * 96 * 0.02)                # 2.6 widths of the default rig's C view
    confs = {c.name: c for c in ts.study_configurations(list(ts.QUICK["textures"]), R0)}
    for stem in ("lamp_power_0.1", "point_lamps", "spot_lamps", "offset_0.06", "offset_0.18", "distance_0.05",
                 "distance_0.15", "aim_3", "aim_8", "colour_0.1", "colour_0.3"):
        a, b = confs[stem], confs[f"{stem}_flatfield"]
        assert a.render == b.render == stem and a.rig == b.rig
        assert (a.evaluation, b.evaluation) == ({"flatfield": "none"}, {"flatfield": "common"})
        rig = load_rig(overrides={**ts.QUICK, **a.rig})
        st = rig.render_settings("T1")                          # every check of the tables passes
        assert rig.effects()["flat_fields"] is True
        if stem.startswith("offset_"):
            f = float(stem.split("_")[1])
            assert math.hypot(*st.lamp.axis_offset) == pytest.approx(f * R0, rel=1e-12)
            assert math.degrees(math.atan2(st.lamp.axis_offset[1], st.lamp.axis_offset[0])) == pytest.approx(55.0)
        if stem.startswith("distance_"):
            eps = float(stem.split("_")[1])
            d = rig.effects()["lamp_distance"]
            assert max(d.values()) <= R0 * (1 + eps) + 1e-12 and min(d.values()) >= R0 * (1 - eps) - 1e-12
        if stem.startswith("aim_"):
            assert {tuple(v) for v in rig.effects()["lamp_aim_deg"].values()} == {(float(stem[4:]), 55.0)}
