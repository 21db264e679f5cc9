"""Capture effects through the whole pipeline: rig → render jobs → dataset → evaluation (tiny rigs).

* a rig with every effect (specular, path, point lamps, light colours, flat
  fields) writes the per-light maps, flat fields and records, resumes to the
  same bytes, and records its effects in the manifest; a rig without effects
  writes exactly the files and records it wrote before;
* coloured lamps are recorded as ``light_colour`` and ``pbrtex evaluate``
  (the evaluation :class:`~pbrtex.evaluation.Context`) divides them out: the
  photometric stereo of a coloured render is that of the white render of the
  same seeds (to float32 rounding);
* the flat-field correction of ``pbrtex evaluate`` makes a rendered plane
  under point lamps uniform (to Monte Carlo noise), and a texture job on a
  packed dataset (a dask worker's) reads the flat fields from the pack;
* ``truth.cps`` reports highlight and shadow detection on a specular rough
  render; a render with coloured lights and highlights, exported to 16-bit
  PNG and imported back, gives the same photometric stereo within the 16-bit
  quantisation.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pbrtex import cps, datasets, evaluation, io
from pbrtex import render as R
from pbrtex import renderjobs as RJ
from pbrtex.evaluation import Context, EvaluationError
from pbrtex.evaluation.prediction import HIGHLIGHT_SHARE, highlight_detection
from pbrtex.rig import load_rig

pytestmark = [pytest.mark.render, pytest.mark.usefixtures("llvm")]

BASE = """
name = "{name}"
textures = {textures}
image_size = [24, 24]
footprint = 0.01
distances = {distances}
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [0.0, 45.0]
reference_tilts_deg = [10.0]
spp = 4
truth_samples = 2
margin = 0.06
seed = 3
"""

FX = BASE.format(name="fx", textures='["T1", "T15"]', distances="{ A = 1.0, B = 1.5 }") + """
irradiance = 2.5
integrator = "path"
max_depth = 3
[specular]
roughness = 0.2
[lamps]
kind = "point"
distance = 3.0
colour = [1.1, 1.0, 0.9]
colours = { "90" = [1.2, 1.0, 0.8] }
"""

#: Coloured directional lamps of channel mean 1 (the nominal strength), different per light.
COLOURS = {0: (1.2, 1.0, 0.8), 90: (0.9, 1.0, 1.1), 180: (1.1, 1.05, 0.85), 270: (1.0, 1.1, 0.9),
           45: (1.05, 1.0, 0.95), 10: (1.0, 1.0, 1.0)}
GLOSSY = BASE.format(name="glossy", textures='["T15"]', distances="{ A = 1.0 }") + """
[specular]
roughness = 0.2
"""
COLOURED = GLOSSY.replace('name = "glossy"', 'name = "glossy_coloured"') + "[lamps]\ncolours = { " + ", ".join(
    f'"{t}" = [{", ".join(str(c) for c in col)}]' for t, col in COLOURS.items()) + " }\n"


def rig_file(tmp_path_factory, text: str, name: str) -> Path:
    p = tmp_path_factory.mktemp("rig") / f"{name}.toml"
    p.write_text(text)
    return p


def render(tmp_path_factory, text: str, name: str) -> Path:
    out = tmp_path_factory.mktemp("ds") / name
    RJ.render_dataset(load_rig(rig_file(tmp_path_factory, text, name)), out, progress=False)
    return out


@pytest.fixture(scope="module")
def fx(tmp_path_factory) -> Path:
    return render(tmp_path_factory, FX, "fx")


@pytest.fixture(scope="module")
def glossy(tmp_path_factory) -> Path:
    return render(tmp_path_factory, GLOSSY, "glossy")


@pytest.fixture(scope="module")
def coloured(tmp_path_factory) -> Path:
    return render(tmp_path_factory, COLOURED, "coloured")


def hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): io.sha256_file(p) for p in sorted(root.rglob("*.exr"))}


# ------------------------------------------------------------------ layout, records, resume
def test_effect_files_records_and_manifest(fx):
    ds = datasets.load(fx)
    ds.verify()
    m = ds.manifest
    eff = m["effects"]
    assert eff["specular"] == {"model": "dichromatic", "weight": 1.0, "roughness": 0.2, "ior": 1.5}
    assert eff["interreflection"] == {"integrator": "path", "max_depth": 3}
    assert eff["finite_lamps"]["kind"] == "point" and eff["finite_lamps"]["distance"] == 3.0
    assert eff["flat_fields"] is True and eff["light_colours"]["90"] == [1.2, 1.0, 0.8]
    assert eff["specular_by_texture"] == {}
    assert m["config"]["lamps"]["colours"] == {"90": [1.2, 1.0, 0.8]} and m["config"]["specular"]["roughness"] == 0.2
    e = math.radians(55.0)
    for t in ("T1", "T15"):
        for d in ("A", "B"):
            for tilt in (0.0, 10.0, 45.0, 90.0, 180.0, 270.0):
                k = f"{t}/{d}"
                for name in ("specular", "indirect", "light", "lit"):
                    assert (fx / datasets.truth_relpath(t, d, name, e, math.radians(tilt))).is_file()
                assert (fx / datasets.flat_relpath(t, d, e, math.radians(tilt))).is_file(), k
    # 6 images + 6 x (lit, light, specular, indirect, flat) + 6 truth maps per (texture, distance)
    assert len(m["files"]) == 2 * 2 * (6 + 5 * 6 + 6)
    img = next(r for r in m["files"] if r["kind"] == "image" and r["tilt_deg"] == 90.0)
    assert img["light_colour"] == [1.2, 1.0, 0.8]
    np.testing.assert_allclose(img["lamp_position"], 3.0 * np.asarray(img["light"]), atol=1e-12)
    np.testing.assert_allclose(ds.light_colour("T1", "A", 0), [1.1, 1.0, 0.9])
    flat = next(r for r in m["files"] if r["kind"] == "flat")
    assert flat["albedo"] == 1.0 and "direct integrator" in flat["method"]
    methods = {r["name"]: r["truth_method"] for r in m["files"] if r["kind"] == "truth"}
    assert "albedo texture set to 0" in methods["specular"] and "max_depth 2" in methods["indirect"]
    assert "closed form" in methods["light"] and "truth/light_" in methods["lit"]
    assert "Lambertian body" in methods["rho_normal"] and "truth/indirect_" in methods["lit"]
    # flat fields of one light and distance are the same bytes for every texture
    h = hashes(fx)
    assert h["T1/B/flat/e055_t045.exr"] == h["T15/B/flat/e055_t045.exr"]
    assert h["T1/A/flat/e055_t045.exr"] != h["T1/B/flat/e055_t045.exr"]
    # the maps' values
    for t in ("T1", "T15"):
        sp = ds.truth(t, "A", "specular", tilt_deg=0)
        ind = ds.truth(t, "A", "indirect", tilt_deg=0)
        assert sp.shape == (24, 24) and 0 <= sp.min() and sp.max() <= 1 and sp.max() > HIGHLIGHT_SHARE
        assert 0 <= ind.min() and ind.max() <= 1 and ind.mean() > 0   # 1: lit by inter-reflection only
    lm = ds.truth("T1", "A", "light", tilt_deg=45)
    assert lm.shape == (24, 24, 4)
    np.testing.assert_allclose(np.linalg.norm(lm[..., :3], axis=-1), 1.0, atol=1e-6)
    # near the view centre the light is the nominal one and the irradiance E (the height moves it a little)
    c = lm[11:13, 11:13].reshape(-1, 4).mean(0)
    np.testing.assert_allclose(c[:3], ds.light("T1", "A", 45), atol=0.01)
    assert c[3] == pytest.approx(2.5, rel=0.02)
    assert ds.has_flat_fields("T1", "A") and ds.flat_field("T1", "A", 45).shape == (24, 24, 3)


def test_effect_files_resume_to_the_same_bytes(fx, tmp_path_factory, tmp_path):
    """Deleting a share map, a flat field or a light map re-renders its image (same bytes) and rewrites it."""
    import shutil

    want = hashes(fx)
    out = tmp_path / "fx"
    shutil.copytree(fx, out)
    for rel in ("T15/A/truth/specular_e055_t090.exr", "T1/B/flat/e055_t010.exr", "T1/A/truth/light_e055_t180.exr",
                "T15/B/truth/indirect_e055_t000.exr"):
        (out / rel).unlink()
    (out / "manifest.json").unlink()
    rig = load_rig(rig_file(tmp_path_factory, FX, "fx"))
    _, res = RJ.render_dataset(rig, out, progress=False)
    assert sum(r.rendered for r in res) == 3 and sum(r.truth for r in res) == 1
    assert hashes(out) == want
    assert datasets.load(out).manifest["files"] == datasets.load(fx).manifest["files"]


#: Fold rays per pixel of the BASE rig at distance A, by hand: footprint 0.01 and the default mesh
#: oversampling 2 give 2·2² = 8 mesh triangles per pixel; at least 8 rays each (truth.MIN_RAYS_PER_TRIANGLE)
#: need 2n² ≥ 64 over the two patterns, n = ⌈√32⌉ = 6 ≥ truth_samples = 2, so 2·6² = 72.
BASE_FOLD_RAYS = 72


def check_plain_truth_method(name: str, text: str) -> None:
    """The manifest's note on a truth map of the BASE rig (perspective, truth_samples 2), without effects."""
    import re

    assert not re.search(r"specular|indirect|lamp|inter-reflection|flat field", text), (name, text)
    if name == "stderr":
        assert text.startswith("estimated standard error"), text
        return
    rays = re.findall(r"(\d+) stratified jittered rays per pixel", text)
    assert rays == [str(BASE_FOLD_RAYS)], (name, text)             # perspective: fold pixels ray-traced
    if name in ("gradient", "normal"):
        assert text.startswith("exact: projected mesh triangles"), text
    elif name in ("height", "albedo", "rho_normal"):
        assert text.startswith("clipped: projected mesh triangles"), text
    else:
        assert name == "lit", name
        assert re.findall(r"\((\d+) per pixel width", text) == ["2"], text     # the rig's truth_samples


def test_rig_without_effects_writes_what_it_wrote_before(tmp_path):
    """No products, no new truth maps, no new record keys; settings without specular or lamp.  The truth
    maps' method notes state what this rig asked for: its perspective camera (the default), truth_samples = 2
    chords per pixel width for ``lit``, and the fold pixels' rays worked out by hand below."""
    p = tmp_path / "plain.toml"
    p.write_text(BASE.format(name="plain", textures='["T1"]', distances="{ A = 1.0 }"))
    rig = load_rig(p)
    job = RJ.make_jobs(rig, tmp_path / "out", "llvm_ad_rgb")[0]
    assert all(i.products == () for i in job.images())
    assert {n for n, _, _ in job.truth_files()} == {"height", "gradient", "albedo", "normal", "rho_normal",
                                                    "stderr", "lit"}
    st = job.settings()
    assert st.specular is None and st.lamp is None and st == R.RenderSettings(
        spp=4, sampler="multijitter", integrator="direct", max_depth=2, irradiance=math.pi)
    base = {"texture", "group", "distance", "camera_distance", "footprint", "camera", "image_size", "path", "kind"}
    for r in job.records("isotropic"):
        extra = {"image": {"elevation_deg", "tilt_deg", "roles", "seed", "light"},
                 "truth": {"name", "truth_method"} | ({"elevation_deg", "tilt_deg", "light"} if r.get("tilt_deg")
                                                      is not None else set())}[r["kind"]]
        assert set(r) == base | extra, r
        if r["kind"] == "truth":
            check_plain_truth_method(r["name"], r["truth_method"])
    eff = rig.effects()
    assert eff == {"specular": None, "interreflection": None, "finite_lamps": None, "light_colours": None,
                   "flat_fields": False, "sensor": False}


def test_cli_render_names_the_effects(fx):
    from pbrtex.cli_render import effects_line

    line = effects_line(fx / "manifest.json")
    assert line.startswith("capture effects: specular (dichromatic, weight 1, GGX alpha 0.2")
    assert "path, max_depth 3" in line and "point lamps at distance 3" in line and "flat fields" in line


def test_flat_field_carries_the_sensor_vignetting_only():
    from pbrtex import sensor
    from pbrtex.plugins.capture_sensor import flat_field
    from pbrtex.sensor import SensorModel

    img = np.full((6, 8, 3), 0.5, np.float32)
    assert flat_field(img) is not img and np.array_equal(flat_field(img), img)
    noisy = SensorModel(gain=10.0, read_noise=3.0, bits=8)            # noise and quantisation: not applied
    np.testing.assert_array_equal(flat_field(img, noisy), img)
    vig = SensorModel(vignetting="radial", vignetting_corner=0.8)
    np.testing.assert_allclose(flat_field(img, vig), img * sensor.vignetting_gain((6, 8), "radial", 0.8)[..., None],
                               rtol=1e-6)


def test_texture_catalogue_overrides_the_rig_specular():
    from dataclasses import replace

    from pbrtex import textures
    from pbrtex.plugins.capture_gloss import texture_specular

    cat = dict(textures.catalogue())
    cat["T1"] = replace(cat["T1"], specular={"roughness": 0.05, "weight": 0.5})
    cat["T5"] = replace(cat["T5"], specular={"weight": 0.0})
    rig = replace(load_rig(overrides={"specular": {"roughness": 0.2}}), texture_specs=cat)   # the rig's catalogue
    assert texture_specular(rig, "T1") == R.Specular(weight=0.5, roughness=0.05)
    assert texture_specular(rig, "T5") is None                         # weight 0: a matte texture
    assert texture_specular(rig, "T11") == rig.specular
    assert texture_specular(load_rig(), "T1") is None                  # no [specular]: no effect
    summary = RJ.effects_summary(rig, ["T1", "T5", "T11"])
    assert summary["specular_by_texture"] == {"T1": {"model": "dichromatic", "weight": 0.5, "roughness": 0.05,
                                                     "ior": 1.5}, "T5": None}
    job = RJ.RenderJob(rig, "T5", "A", "out", "llvm_ad_rgb")
    assert job.share_maps() == [] and job.settings().specular is None


# ------------------------------------------------------------------ light colours
def test_coloured_lamps_are_recorded_and_divided_out_by_the_evaluation(glossy, coloured):
    """Same seeds, so the coloured images are the white ones times the colour per channel (float32 rounding),
    and the evaluation's photometric stereo of the coloured render is the white render's, except where CPS's
    saturation test, which looks at the recorded values (before the white balance, where a sensor clips),
    flags a coloured channel at or above 1 that the white image has below 1 (or the reverse)."""
    dw, dc = datasets.load(glossy), datasets.load(coloured)
    for t, col in COLOURS.items():
        np.testing.assert_allclose(dc.light_colour("T15", "A", t), col)
        np.testing.assert_allclose(dc.image("T15", "A", t), dw.image("T15", "A", t) * np.array(col, np.float32),
                                   rtol=4e-7, atol=1e-9)
    off = evaluation.make_config({"cps": {"saturated": np.inf}})
    for cfg in (off, None):
        rw = Context(dataset=dw, config=cfg or evaluation.make_config(None)).cps("T15", "A")
        rc = Context(dataset=dc, config=cfg or evaluation.make_config(None)).cps("T15", "A")
        same = rc.code == rw.code
        if cfg is off:
            assert same.all()
        else:
            ph = [t for _, t in dw.images("T15", "A", "photometric")]
            sat_w = cps.saturation_flags(np.stack([dw.image("T15", "A", t) for t in ph]), cps.DEFAULT_SATURATED)
            sat_c = cps.saturation_flags(np.stack([dc.image("T15", "A", t) for t in ph]), cps.DEFAULT_SATURATED)
            assert (same | (sat_w != sat_c).any(axis=0)).all()
            assert same.mean() > 0.95
        v = rw.valid & same
        np.testing.assert_allclose(rc.normal[v], rw.normal[v], atol=2e-6)
        np.testing.assert_allclose(rc.albedo[v], rw.albedo[v], rtol=1e-5, atol=1e-7)
    assert (rw.code // 10 == cps.Reason.RESIDUAL_HIGHLIGHT).any()       # highlights CPS rejects by name


def test_truth_cps_reports_highlight_and_shadow_detection_on_a_specular_rough_render(glossy):
    ds = datasets.load(glossy)
    res = evaluation.run(ds, ["truth.cps"])
    t = evaluation.collect_tables(res)["table_truth_cps_detail"].frame
    row = t[(t.texture == "T15") & (t.distance == "A")].iloc[0]
    share = np.stack([ds.truth("T15", "A", "specular", tilt_deg=tl) for _, tl in ds.images("T15", "A", "photometric")])
    lit = np.stack([ds.truth("T15", "A", "lit", tilt_deg=tl) for _, tl in ds.images("T15", "A", "photometric")])
    # the table's fractions are those of the truth maps
    assert row["highlighted_fraction"] == pytest.approx(float((share > HIGHLIGHT_SHARE).any(axis=0).mean()))
    assert row["shadowed_fraction"] == pytest.approx(float((lit < 1 - 1e-6).any(axis=0).mean()))
    assert 0 < row["highlighted_fraction"] < 1 and 0 < row["shadowed_fraction"] < 1
    for m in ("highlight_recall", "highlight_recall_named", "highlight_precision", "shadow_recall",
              "shadow_precision"):
        assert 0 <= row[m] <= 1, m
    # and they are the counts of the CPS codes against the truth maps, by the measures' definitions
    # (code = 10·reason + rejected image; reasons 1–4 reject one image, 2 and 4 name it a highlight)
    r = Context(dataset=ds).cps("T15", "A")
    reason, k = r.code // 10, r.code % 10
    one_image = (reason >= 1) & (reason <= 4)
    high = share > HIGHLIGHT_SHARE                                       # (K, H, W) highlighted pairs
    n_pairs = int(high.sum())
    assert n_pairs > 0
    named = one_image & np.isin(reason, [2, 4])
    rejected = np.stack([one_image & (k == i) for i in range(len(share))])
    unused = rejected | ~r.valid[None]
    assert row["highlight_recall"] == pytest.approx((unused & high).sum() / n_pairs)
    assert row["highlight_recall_named"] == pytest.approx((rejected & named[None] & high).sum() / n_pairs)
    assert named.any()
    named_hit = sum(bool(high[k[i, j], i, j]) for i, j in zip(*np.nonzero(named)))
    assert row["highlight_precision"] == pytest.approx(named_hit / named.sum())


def test_highlight_detection_hand_worked():
    """Two images, a 1 x 3 view: pixel 0 has image 1 highlighted and rejected as a highlight (41), pixel 1 has
    image 0 highlighted but nothing rejected, pixel 2 rejects image 0 as saturated (20) without a highlight."""
    code = np.array([[41, 0, 20]])
    valid = np.ones((1, 3), bool)
    share = np.array([[[0.0, 0.5, 0.05]], [[0.3, 0.0, 0.0]]])
    hd = highlight_detection(code, valid, share)
    ang = hd.pop("one_highlight_angular_error_deg")
    assert np.isnan(ang)                                   # no normals given
    # pixels 0 and 1 have exactly one highlighted image, both reconstructed
    assert hd == {"highlighted_fraction": pytest.approx(2 / 3), "highlight_recall": 0.5,
                  "highlight_recall_named": 0.5, "highlight_precision": 0.5, "one_highlight_valid_fraction": 1.0}
    assert all(np.isnan(v) for v in highlight_detection(code, valid, None).values())
    with pytest.raises(ValueError, match="share"):
        highlight_detection(code, valid, share[:, :, :2])
    with pytest.raises(ValueError, match="threshold"):
        highlight_detection(code, valid, share, threshold=1.0)


def test_coloured_glossy_render_export_import_same_cps_within_quantisation(coloured, tmp_path):
    """The issue's must-show: a render with coloured lights and highlights, exported to 16-bit linear PNG
    with ``pbrtex export`` and imported back with ``pbrtex import`` (lights.csv r, g, b), gives the same CPS
    as the render: the same code wherever the decision is not within quantisation of a threshold (all but
    a few pixels), normals and albedo within the bound the 16-bit quantisation allows (as in
    tests/test_import_colour.py: a sample moves by at most δ = LSB/2 + float32 rounding, a white-balanced
    one by δ / c_min; a pixel solved from the images J moves b_c by ≤ √|J| ε / σ_min(S_J), its normal by
    θ ≤ asin(|Δb̄| / |b̄|), its albedo by ≤ |Δb_c| + |b_c| θ).  The import normalises the colours to the
    photometric lights' mean, whose channel mean s is 1 here (every colour has channel mean 1)."""
    from click.testing import CliRunner

    from pbrtex.cli import main

    ds0 = datasets.load(coloured)
    runner = CliRunner()
    out = runner.invoke(main, ["export", str(coloured), "--out", str(tmp_path / "db"), "--bits", "16",
                               "--gamma", "linear"])
    assert out.exit_code == 0, out.output
    assert (tmp_path / "db/lights.csv").read_text().splitlines()[0] == "texture,distance,elevation_deg,tilt_deg,x,y,z,r,g,b"
    out = runner.invoke(main, ["import", str(tmp_path / "db"), "--out", str(tmp_path / "ds"), "--bits", "16",
                               "--gamma", "linear"])
    assert out.exit_code == 0, out.output
    ds1 = datasets.load(tmp_path / "ds")
    ph = [t for _, t in ds0.images("T15", "A", "photometric")]
    s = float(np.mean([COLOURS[int(t)] for t in ph]))
    assert s == pytest.approx(1.0)
    c_min = min(min(COLOURS[int(t)]) for t in ph)
    eps = np.full((24, 24), (0.5 / 65535 + 4 * 2.0 ** -24) / c_min)
    assert_same_cps_within(ds0, ds1, "T15", "A", eps, s)
    # the highlights are clipped at full scale by the export and flagged saturated on import, as CPS's
    # own threshold (1.0) flags them in the float render
    sat0 = cps.saturation_flags(np.stack([ds0.image("T15", "A", t) for t in ph]), cps.DEFAULT_SATURATED)
    sat1 = np.stack([ds1.saturation_mask("T15", "A", t) for t in ph])
    np.testing.assert_array_equal(sat0, sat1)


def assert_same_cps_within(ds0: datasets.Dataset, ds1: datasets.Dataset, texture: str, distance: str,
                           eps: np.ndarray, s: float) -> None:
    """CPS of two datasets agree: the same code (on all but ≤ 1 % of pixels, whose decisions may lie within
    quantisation of a threshold), normals within θ and albedos within |Δb_c| + |b_c| θ, from the largest
    change ``eps`` (H, W) of a white-balanced sample (the docstring above); ds1's albedo is s times ds0's."""
    res0, res1 = Context(dataset=ds0).cps(texture, distance), Context(dataset=ds1).cps(texture, distance)
    same = res0.code == res1.code
    assert same.mean() >= 0.99, float(same.mean())
    ph = [t for _, t in ds0.images(texture, distance, "photometric")]
    lights = np.stack([ds0.light(texture, distance, t) for t in ph])
    sigma = {k: np.linalg.svd(lights[[j for j in range(4) if j != k]], compute_uv=False)[-1] for k in range(4)}
    sigma[-1] = np.linalg.svd(lights, compute_uv=False)[-1]
    image, _ = cps.decode_code(res0.code)
    v = res0.valid & res1.valid & same
    n_used = np.where(image >= 0, 3, 4)[v]
    db = np.sqrt(n_used) * eps[v] / np.vectorize(sigma.get)(image[v])
    theta = np.arcsin(np.minimum(1.0, db / np.abs(res0.albedo[v]).mean(axis=-1)))
    angle = np.arccos(np.clip(np.sum(res0.normal[v] * res1.normal[v], axis=-1), -1, 1))
    assert (angle <= theta + 1e-7).all(), float((angle / theta).max())
    dalb = np.abs(res1.albedo[v] / s - res0.albedo[v])
    assert (dalb <= db[:, None] + np.abs(res0.albedo[v]) * theta[:, None] + 1e-7).all()
    assert np.median(theta) < np.radians(0.05)          # the bound is tight enough to mean something


def test_finite_lamp_render_export_import_same_cps_within_quantisation(fx, tmp_path):
    """A render with point lamps and flat fields is exported with its flat fields (flatfield.csv, 16-bit,
    no colours in lights.csv: the flat fields carry them) and imported, where the import applies them:
    the same CPS as ``pbrtex evaluate``'s own correction of the render, within the quantisation of images
    and flat fields: the white-balanced sample w = image · s sin ε / flat moves by at most
    s sin ε δ (1 + image/flat) / flat (δ = LSB/2 + float32 rounding of both), the largest over the four
    photometric images of the pixel."""
    import warnings

    from pbrtex import importer

    with warnings.catch_warnings(record=True) as caught:        # the lamps (E = 2.5) keep the flat fields < 1
        warnings.simplefilter("always")
        importer.export_database(fx, tmp_path / "db", bits=16, gamma="linear",
                                 keep=lambda r: r["texture"] == "T1")
    assert not [w for w in caught if "flat-field" in str(w.message)]
    assert (tmp_path / "db/flatfield.csv").is_file()
    assert (tmp_path / "db/lights.csv").read_text().splitlines()[0].split(",")[-3:] == ["x", "y", "z"]
    ds1 = importer.import_database(tmp_path / "db", tmp_path / "ds",
                                   options=importer.ImportOptions(bits=16, gamma="linear"))
    ds0 = datasets.load(fx)
    ctx = Context(dataset=ds0)
    for d in ("A", "B"):
        np.testing.assert_allclose(ds1.light_colour("T1", d, 90), ctx.light_colour("T1", d, 55.0, 90.0), rtol=1e-5)
        ph = [t for _, t in ds0.images("T1", d, "photometric")]
        gains = [ds0.flat_field("T1", d, t) / ds0.light("T1", d, t)[2] for t in ph]
        s = float(np.mean([g.mean(axis=(0, 1)) for g in gains]))
        delta = 0.5 / 65535 + 4 * 2.0 ** -24
        eps = np.max([s * ds0.light("T1", d, t)[2] * delta * (1 + ds0.image("T1", d, t) / f) / f
                      for t, f in ((t, ds0.flat_field("T1", d, t).astype(np.float64)) for t in ph)], axis=(0, 3))
        assert_same_cps_within(ds0, ds1, "T1", d, eps, 1.0)


# ------------------------------------------------------------------ flat fields
def plane_dataset(root: Path, rho=(0.3, 0.5, 0.7), spp: int = 64) -> tuple[datasets.Dataset, dict]:
    """A flat plane of albedo ρ under point lamps (R = 1.2, a view of 1.2 x 1.2) at the four photometric tilts,
    with flat fields (independent seeds), written as the renderer writes a dataset."""
    from pbrtex.conventions import light_vector

    view = R.View((24, 24), 0.05, "orthographic", 3.0)
    settings = R.RenderSettings(spp=spp, sampler="independent", lamp=R.Lamp("point", 1.2))
    tile = R.HeightTile(np.zeros((8, 8), np.float32), np.broadcast_to(np.float32(rho), (8, 8, 3)).copy(), 0.05)
    scene = R.load_scene(tile, view, settings, margin=0.1, variant="llvm_ad_rgb")
    flat = R.load_flat_scene(view, settings, variant="llvm_ad_rgb")
    e = math.radians(55.0)
    recs, raw = [], {}
    for k, t in enumerate((0, 90, 180, 270)):
        L = light_vector(math.radians(t), e)
        base = {"texture": "T1", "group": "isotropic", "distance": "A", "camera_distance": 3.0, "footprint": 0.05,
                "elevation_deg": 55.0, "tilt_deg": float(t), "light": [float(x) for x in L]}
        for s in (scene, flat):
            s.set_light(L)
        img, ff = scene.render(seed=10 + k), flat.render(seed=100 + k)
        raw[t] = (img, ff)
        rel = datasets.image_relpath("T1", "A", e, math.radians(t))
        io.write_exr(root / rel, {"RGB": img})
        recs.append({**base, "path": rel, "kind": "image", "roles": ["photometric", "test"]})
        rel = datasets.flat_relpath("T1", "A", e, math.radians(t))
        io.write_exr(root / rel, {"RGB": ff})
        recs.append({**base, "path": rel, "kind": "flat"})
    for r in recs:
        r["sha256"] = io.sha256_file(root / r["path"])
    io.write_json(root / "manifest.json", {"format": datasets.FORMAT, "source": "test-fixture", "config": {},
                                           "seeds": {}, "versions": {}, "variant": None,
                                           "textures": {"T1": {"group": "isotropic"}}, "files": recs})
    return datasets.load(root), raw


def test_flat_field_correction_of_a_rendered_plane_is_uniform(tmp_path):
    """Corrected = image · N / G with G = flat / sin ε (docs/IMPORT.md): for a plane of albedo ρ, image / flat
    = ρ at every pixel, so the corrected image is uniform up to the Monte Carlo noise of both renders.  Each
    is a mean of spp i.i.d. samples of a smooth integrand: its relative error is within
    5 · (max − min)/(2 · mean)/√spp over the pixel (max − min: the change between neighbouring pixels, 1–15 %
    here, as the lamp's 1/r² and cos θ vary smoothly); the corrected image has the error of both."""
    ds, raw = plane_dataset(tmp_path / "plane")
    ctx = Context(dataset=ds)
    spp = 64
    for t, (img, ff) in raw.items():
        cor = ctx.image("T1", "A", 55.0, float(t))
        g = ff.mean(axis=-1).astype(np.float64)
        spread = max((np.abs(np.diff(g, axis=0)) / np.minimum(g[1:], g[:-1])).max(),
                     (np.abs(np.diff(g, axis=1)) / np.minimum(g[:, 1:], g[:, :-1])).max())
        assert 0.01 < spread < 0.15
        bound = 5 * np.sqrt(2) * spread / 2 / np.sqrt(spp)
        rel = cor / cor.mean(axis=(0, 1)) - 1
        assert np.abs(rel).max() < bound, (np.abs(rel).max(), bound)
        np.testing.assert_allclose(cor.mean(axis=(0, 1)) / cor.mean(axis=(0, 1))[1], np.array([0.3, 0.5, 0.7]) / 0.5,
                                   rtol=1e-3)
        # without the correction the lamp's falloff is plain to see
        unc = Context(dataset=ds, config=evaluation.make_config({"flatfield": "none"})).image("T1", "A", 55.0, float(t))
        assert np.abs(unc / unc.mean(axis=(0, 1)) - 1).max() > 10 * bound
    # the light colour after the common correction is the photometric lights' mean gain over its channel mean
    c = ctx.light_colour("T1", "A", 55.0, 90.0)
    np.testing.assert_allclose(c, 1.0, atol=1e-3)
    # photometric stereo of the corrected plane: a flat normal up to the lamp's direction changes
    r = ctx.cps("T1", "A")
    assert r.valid.all() and np.degrees(np.arccos(np.clip(r.normal[..., 2], -1, 1))).max() < 5.0


def test_flatfield_config_is_checked():
    with pytest.raises(EvaluationError, match="flatfield"):
        evaluation.make_config({"flatfield": "sometimes"})
    assert evaluation.make_config(None)["flatfield"] == "common"


def test_evaluation_of_finite_lamps_uses_their_flat_fields(fx):
    """On the rendered dataset the evaluation corrects with the flat fields (common normalisation): the light
    colour is the correction's (the flat fields carry the lamps' colours), and the corrected image is the
    recorded one times s / G."""
    from pbrtex.importer.values import flatfield_gain

    ds = datasets.load(fx)
    ctx = Context(dataset=ds)
    raw = ds.image("T1", "A", 90).astype(np.float64)
    ph = ds.images("T1", "A", "photometric")
    gains = [flatfield_gain(ds.flat_field("T1", "A", t), ds.light("T1", "A", t)[2]) for _, t in ph]
    M = np.mean([g.mean(axis=(0, 1)) for g in gains], axis=0)
    s = M.mean()
    np.testing.assert_allclose(ctx.light_colour("T1", "A", 55.0, 90.0), M / s, rtol=1e-9)
    G = flatfield_gain(ds.flat_field("T1", "A", 90), ds.light("T1", "A", 90)[2])
    np.testing.assert_allclose(ctx.image("T1", "A", 55.0, 90.0), raw * s / G, rtol=2e-6)
    plain = Context(dataset=ds, config=evaluation.make_config({"flatfield": "none"}))
    np.testing.assert_allclose(plain.image("T1", "A", 55.0, 90.0), raw / np.array([1.2, 1.0, 0.8]), rtol=1e-12)
    # per-light normalisation keeps each lamp's colour and strength: its mean gain over s
    own = Context(dataset=ds, config=evaluation.make_config({"flatfield": "per-light"}))
    np.testing.assert_allclose(own.light_colour("T1", "A", 55.0, 90.0), G.mean(axis=(0, 1)) / s, rtol=1e-9)
    c90 = own.light_colour("T1", "A", 55.0, 90.0) / own.light_colour("T1", "A", 55.0, 0.0)
    np.testing.assert_allclose(c90, np.array([1.2, 1.0, 0.8]) / np.array([1.1, 1.0, 0.9]), rtol=0.02)


def test_flat_fields_reach_a_texture_job(tmp_path):
    """A texture job on a packed copy of the dataset (a dask worker's, datasets.pack / opened) reads the
    flat fields from the pack, not from the dataset folder (moved away here), and keeps the stored flat
    fields with the images (cache_images): the same corrected images, again on a second request, the
    same light colours and the same CPS as a plain context on the dataset."""
    ds, _ = plane_dataset(tmp_path / "plane", spp=4)
    plain = Context(dataset=ds)
    tilts = (0.0, 90.0, 180.0, 270.0)
    want = {t: plain.image("T1", "A", 55.0, t) for t in tilts}
    colours = {t: plain.light_colour("T1", "A", 55.0, t) for t in tilts}
    b = plain.cps("T1", "A")
    assert not np.allclose(want[0.0], ds.image("T1", "A", 0.0))       # the correction does something
    pk = datasets.pack(ds, ["T1"])
    (tmp_path / "plane").rename(tmp_path / "away")
    with datasets.opened(pk) as packed:
        assert packed.root == tmp_path / "plane" and packed.has_flat_fields("T1", "A")
        job = Context(dataset=packed, cache_images=True)
        for _ in range(2):
            for t in tilts:
                np.testing.assert_array_equal(job.image("T1", "A", 55.0, t), want[t])
                np.testing.assert_array_equal(job.light_colour("T1", "A", 55.0, t), colours[t])
        a = job.cps("T1", "A")
        np.testing.assert_array_equal(a.code, b.code)
        np.testing.assert_array_equal(a.normal, b.normal)
