"""Light colour, saturation and region masks through the import.

Databases are written here: coloured lights as calibrated intensities
(``lights.csv`` columns r, g, b) or as flat fields, integer images with
full-scale codes, region masks (``masks.csv``).  The oracles are hand-worked
values (normalisers, colours, masks) and photometric stereo of images
white-balanced by hand from the known scene.  The last test is the issue's
"must show": a render with coloured lights and highlights, emulated by a
synthetic dataset, exported to 16-bit PNG and imported back, gives the same
CPS result as the dataset itself within a bound derived from the 16-bit LSB.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps, datasets, importer, io
from pbrtex.evaluation import Context
from pbrtex.evaluation.prediction import full_view_errors
from pbrtex.importer import DatabaseError, ImportOptions

E55 = math.radians(55.0)
TILTS = (0, 90, 180, 270)
LIGHTS = cv.light_vector(np.radians(TILTS), E55)
#: Per-light linear colours of the hand-worked import tests: photometric mean M = (1.2, 1.0, 0.6),
#: channel mean s = 14/15, so the recorded common colour is M / s = (9/7, 15/14, 9/14).
COL = {0: (1.2, 0.9, 0.6), 90: (1.2, 1.1, 0.6), 180: (1.4, 1.0, 0.4), 270: (1.0, 1.0, 0.8), 30: (1.1, 1.0, 0.7)}
M_HAND = np.array([1.2, 1.0, 0.6])
S_HAND = 14 / 15
COMMON_HAND = np.array([9 / 7, 15 / 14, 9 / 14])


def assert_nothing_written(out: Path):
    assert not out.exists()
    assert [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")] == []


def write_db(src: Path, images: dict, *, rgb: dict | None = None, flats: dict | None = None, ext="exr") -> None:
    """A one-texture (T1/A) database: ``images`` {tilt: linear (H, W, 3) or integer codes}."""
    src.mkdir(parents=True, exist_ok=True)

    def put(stem: str, t: int, img: np.ndarray) -> str:
        rel = f"{stem}_{t:03d}.{ext}"
        if ext == "exr":
            io.write_exr(src / rel, {"RGB": img})
        else:
            importer.write_png(src / rel, img)
        return rel

    rows = [{"texture": "T1", "distance": "A", "elevation_deg": 55, "tilt_deg": t, "path": put("img", t, img)}
            for t, img in images.items()]
    importer.write_index(rows, src / "index.csv")
    if rgb is not None:
        importer._write_csv(src / "lights.csv", ["tilt_deg", "r", "g", "b"],
                            [{"tilt_deg": t, "r": c[0], "g": c[1], "b": c[2]} for t, c in rgb.items()])
    if flats is not None:
        importer._write_csv(src / "flatfield.csv", ["tilt_deg", "path"],
                            [{"tilt_deg": t, "path": put("flat", t, f)} for t, f in flats.items()])


def record(ds, tilt):
    return next(r for r in ds.manifest["files"] if r["kind"] == "image" and r["tilt_deg"] == float(tilt))


# ------------------------------------------------------------------ recorded light colours
@pytest.fixture
def white_images():
    rng = np.random.default_rng(3)
    return {t: rng.uniform(0.1, 0.6, size=(5, 6, 3)) for t in COL}


def test_rgb_intensities_common_per_light_and_white_balance(tmp_path, white_images):
    """Images B_t · col_t with lights.csv r, g, b = col_t: hand-worked corrections and colours."""
    src = tmp_path / "db"
    write_db(src, {t: b * np.array(COL[t]) for t, b in white_images.items()}, rgb=COL)
    ds = importer.import_database(src, tmp_path / "common")
    for t, b in white_images.items():
        # common: image · M / col_t = B_t · M; every light then has the colour M / s
        np.testing.assert_allclose(ds.image("T1", "A", t), b * M_HAND, rtol=2e-6)
        np.testing.assert_allclose(ds.light_colour("T1", "A", t), COMMON_HAND, rtol=1e-12)
        rec = record(ds, t)
        assert rec["intensity"]["rgb"] == list(COL[t]) and "flatfield" not in rec
        np.testing.assert_allclose(rec["intensity"]["normaliser"], M_HAND, rtol=1e-12)
        assert "saturated_pixels" not in rec  # float source: nothing to check
    assert ds.manifest["config"]["lights_intensities"] is True
    # per-light: the images are unchanged (a uniform gain is no spatial correction); colour col_t / s
    ds2 = importer.import_database(src, tmp_path / "per", options=ImportOptions(flatfield_normalise="per-light"))
    for t, b in white_images.items():
        np.testing.assert_allclose(ds2.image("T1", "A", t), b * np.array(COL[t]), rtol=2e-6)
        np.testing.assert_allclose(ds2.light_colour("T1", "A", t), np.array(COL[t]) / S_HAND, rtol=1e-12)
    # white balance on import: B_t · M / (M / s) = B_t · s, no colour recorded (white)
    ds3 = importer.import_database(src, tmp_path / "wb", options=ImportOptions(white_balance=True))
    for t, b in white_images.items():
        np.testing.assert_allclose(ds3.image("T1", "A", t), b * S_HAND, rtol=2e-6)
        assert ds3.light_colour("T1", "A", t).tolist() == [1.0, 1.0, 1.0]
        np.testing.assert_allclose(record(ds3, t)["white_balance"], COMMON_HAND, rtol=1e-12)
    from click.testing import CliRunner

    from pbrtex.cli import main

    res = CliRunner().invoke(main, ["import", str(src), "--out", str(tmp_path / "wb_cli"), "--white-balance"])
    assert res.exit_code == 0, res.output
    assert "5 with calibrated intensities" in res.stderr
    ds4 = datasets.load(tmp_path / "wb_cli")
    assert ds4.manifest["config"]["white_balance"] is True
    np.testing.assert_array_equal(ds4.image("T1", "A", 30), ds3.image("T1", "A", 30))


def test_flat_fields_record_the_same_colour(tmp_path, white_images):
    """Uniform flat fields 0.9 · col_t · sin ε (a grey target under coloured lights) give the colours
    of the intensities route: gain G_t = 0.9 col_t, normaliser 0.9 M, colour M / s."""
    src = tmp_path / "db"
    write_db(src, {t: b * np.array(COL[t]) for t, b in white_images.items()},
             flats={t: np.broadcast_to(0.9 * np.array(COL[t]) * math.sin(E55), (5, 6, 3)) for t in COL})
    ds = importer.import_database(src, tmp_path / "ds")
    for t, b in white_images.items():
        np.testing.assert_allclose(ds.image("T1", "A", t), b * M_HAND, rtol=2e-6)
        np.testing.assert_allclose(ds.light_colour("T1", "A", t), COMMON_HAND, rtol=1e-6)  # flats are float32
        np.testing.assert_allclose(record(ds, t)["flatfield"]["normaliser"], 0.9 * M_HAND, rtol=1e-6)


def test_no_intensities_no_colour(tmp_path, white_images):
    src = tmp_path / "db"
    write_db(src, white_images)
    ds = importer.import_database(src, tmp_path / "ds")
    assert all("light_colour" not in r for r in ds.manifest["files"])
    assert ds.light_colour("T1", "A", 90).tolist() == [1.0, 1.0, 1.0]


# ------------------------------------------------------------------ a coloured Lambertian scene with highlights
#: Light colours of the CPS scene (channel mean 1 each; photometric mean (1.0125, 1, 0.9875), s = 1).
SCENE_COL = {0: (1.2, 1.0, 0.8), 90: (0.9, 1.0, 1.1), 180: (1.1, 0.95, 0.95), 270: (0.85, 1.05, 1.1),
             30: (1.05, 1.0, 0.95)}
HL = (slice(4, 8), slice(14, 18))    # light-coloured highlight in image 0 (tilt 0)
SAT = (slice(16, 19), slice(4, 7))   # red channel of image 2 (tilt 180) above full scale
HIGHLIGHT = 0.2


def coloured_scene(n=24):
    """Smooth coloured Lambertian surface; images × per-light colour, a highlight and a saturated patch.

    Returns the true normals and albedo, the white-light images and the coloured images
    (all ``{tilt: (n, n, 3)}``, tilt 30 a test image).
    """
    yy, xx = np.mgrid[0:n, 0:n] / n
    normal = cv.normal_from_gradient(0.15 * np.sin(2 * np.pi * xx), 0.12 * np.cos(2 * np.pi * yy))
    albedo = np.stack([0.55 + 0.08 * np.sin(2 * np.pi * yy), 0.32 + 0.05 * np.cos(2 * np.pi * xx),
                       0.2 + 0.04 * np.sin(2 * np.pi * (xx + yy))], axis=-1)
    white, coloured = {}, {}
    for t, c in SCENE_COL.items():
        shade = np.maximum(0.0, normal @ cv.light_vector(math.radians(t), E55))
        white[t] = albedo * shade[..., None]
        coloured[t] = white[t] * np.array(c)
    for imgs, c in ((white, (1.0, 1.0, 1.0)), (coloured, SCENE_COL[0])):
        imgs[0][HL] += HIGHLIGHT * np.array(c)   # the specular excess has the light's colour
        imgs[180][SAT + (0,)] = 1.2
    for t, img in coloured.items():  # no value near full scale except the saturated patch
        rest = img.copy()
        rest[SAT] = 0
        assert rest.max() < 0.95, t
    return normal, albedo, white, coloured


def check_scene_cps(res: cps.CPSResult, normal, albedo, valid=None, atol=1e-9):
    """The scene's CPS, independently of the code: exact normals (albedo in white-light units) where all
    four images are used, the highlight patch rejected as a highlight in image 0 (code 40), the saturated
    patch as saturated in image 2 (code 22), both solved exactly from the other three."""
    valid = np.ones(res.shape, bool) if valid is None else valid
    want = np.zeros(res.shape, np.int16)
    want[HL], want[SAT] = 40, 22
    want[~valid] = 70
    np.testing.assert_array_equal(res.code, want)
    np.testing.assert_allclose(res.normal[valid], normal[valid], atol=atol)
    np.testing.assert_allclose(res.albedo[valid], albedo[valid], atol=atol)


def test_evaluate_white_balances_recorded_colours(tmp_path):
    """Context.cps (what pbrtex evaluate uses) on imports that record the colours (common: one colour for
    all lights; per-light: a colour per light) and on a white-balanced import equals CPS of the images
    white-balanced by hand, which recovers the scene; CPS of the coloured images as if the light were
    white does not."""
    normal, albedo, white, coloured = coloured_scene()
    src = tmp_path / "db"
    write_db(src, coloured, rgb=SCENE_COL)
    m = np.mean([SCENE_COL[t] for t in TILTS], axis=0)
    s = m.mean()
    by_hand = cps.solve(np.stack([coloured[t] / np.array(SCENE_COL[t]) * s for t in TILTS]), LIGHTS)
    check_scene_cps(by_hand, normal, albedo * s)
    for name, opts in (("common", ImportOptions()), ("per", ImportOptions(flatfield_normalise="per-light")),
                       ("wb", ImportOptions(white_balance=True))):
        ds = importer.import_database(src, tmp_path / name, options=opts)
        if name == "per":
            assert len({tuple(ds.light_colour("T1", "A", t)) for t in TILTS}) == 4
        res = Context(dataset=ds).cps("T1", "A")
        np.testing.assert_array_equal(res.code, by_hand.code, err_msg=name)
        np.testing.assert_allclose(res.normal, by_hand.normal, atol=1e-6, err_msg=name)  # float32 storage
        np.testing.assert_allclose(res.albedo, by_hand.albedo, atol=1e-6, err_msg=name)
    naive = cps.solve(np.stack([coloured[t] for t in TILTS]), LIGHTS)
    assert (naive.code != by_hand.code).any()


# ------------------------------------------------------------------ saturation masks
@pytest.mark.parametrize("bits", [8, 16])
def test_saturation_mask_from_full_scale_codes(tmp_path, bits):
    """Pixels with a channel at code 2^bits − 1, before the flat field, are recorded and flagged
    saturated by Context.cps (code 21 for image 1); a pixel that the flat field pushes above 1 without
    a full-scale code is not."""
    top = (1 << bits) - 1
    dt = np.uint8 if bits == 8 else np.uint16
    rng = np.random.default_rng(bits)
    codes = {t: np.rint(rng.uniform(0.45, 0.55, (5, 6, 3)) * top).astype(dt) for t in TILTS}
    codes[90][1, 2, 1] = top
    codes[90][3, 4, [0, 2]] = top
    codes[0][2, 2] = round(0.98 * top)
    flat_codes = {t: round((0.9 if t == 90 else 0.7) * top) for t in TILTS}
    src = tmp_path / "db"
    write_db(src, codes, ext="png", flats={t: np.full((5, 6, 3), v, dt) for t, v in flat_codes.items()})
    ds = importer.import_database(src, tmp_path / "ds", options=ImportOptions(bits=bits, gamma="linear"))
    want = np.zeros((5, 6), bool)
    want[1, 2] = want[3, 4] = True
    np.testing.assert_array_equal(ds.saturation_mask("T1", "A", 90), want)
    assert record(ds, 90)["saturated_pixels"] == 2
    for t in (0, 180, 270):
        assert record(ds, t)["saturated_pixels"] == 0
        assert not ds.saturation_mask("T1", "A", t).any()
    assert sum(r["kind"] == "mask" for r in ds.manifest["files"]) == 1
    ds.verify()
    # after the flat field (N / G = mean flat / own flat) the clip level is no longer 1
    gain = np.mean(list(flat_codes.values())) / flat_codes[90]
    np.testing.assert_allclose(ds.image("T1", "A", 90)[1, 2, 1], gain, rtol=1e-6)
    assert ds.image("T1", "A", 0)[2, 2].min() > 1.0
    res = Context(dataset=ds).cps("T1", "A")
    assert res.code[1, 2] == 21 and res.code[3, 4] == 21
    assert res.code[2, 2] // 10 != 2
    raw = np.stack([ds.image("T1", "A", t) for t in TILTS])
    thresholded = cps.solve(raw, LIGHTS)  # the clip level 1.0 on flat-fielded values: wrong both ways
    assert thresholded.code[2, 2] == 20 and thresholded.code[1, 2] != 21


# ------------------------------------------------------------------ region masks
def test_region_mask_restricts_cps_and_errors(tmp_path):
    rng = np.random.default_rng(5)
    imgs = {t: rng.uniform(0.3, 0.6, (6, 7, 3)) for t in TILTS + (30,)}
    src = tmp_path / "db"
    write_db(src, imgs)
    region = np.zeros((6, 7), bool)
    region[1:5, 2:6] = True
    region[0, 0] = True
    importer.write_png(src / "masks/T1_A.png", np.where(region, 255, 0).astype(np.uint8))
    importer._write_csv(src / "masks.csv", ["texture", "distance", "path"],
                        [{"texture": "T1", "distance": "A", "path": "masks/T1_A.png"}])
    ds = importer.import_database(src, tmp_path / "ds")
    np.testing.assert_array_equal(ds.region_mask("T1", "A"), region)
    rec = next(r for r in ds.manifest["files"] if r["kind"] == "mask")
    assert rec["name"] == "region" and rec["source"]["path"] == "masks/T1_A.png" and rec["n_pixels"] == 17
    ctx = Context(dataset=ds)
    res = ctx.cps("T1", "A")
    assert (res.code[~region] == 70).all() and not res.valid[~region].any()
    full = cps.solve(np.stack([ds.image("T1", "A", t) for t in TILTS]), LIGHTS)
    np.testing.assert_array_equal(res.code[region], full.code[region])
    np.testing.assert_allclose(res.normal[region], full.normal[region], atol=1e-12)
    assert np.isnan(ctx.image("T1", "A", 55.0, 30.0)[~region]).all()
    rows = full_view_errors(ctx, "T1", "A")
    naive = [r for r in rows if "(0°)" in r["comparison"]]
    assert naive and all(r["n_pixels"] == region.sum() for r in naive)
    assert all(r["n_pixels"] == int((res.valid & region).sum()) for r in rows if r not in naive)


def test_colours_and_masks_reach_a_texture_job(tmp_path):
    """A texture job reads a packed copy of the dataset (a dask worker's, datasets.pack / opened)
    and keeps the stored images (cache_images): the light colours and the region mask apply there
    as in a plain context — the same balanced images, again on a second request (the cache holds
    the stored image, not the balanced one), and the same CPS."""
    rng = np.random.default_rng(7)
    write_db(tmp_path / "db", {t: rng.uniform(0.3, 0.6, (6, 7, 3)) for t in TILTS + (30,)}, rgb=COL)
    region = np.ones((6, 7), bool)
    region[2:4, 1:3] = False
    importer.write_png(tmp_path / "db/masks/T1_A.png", np.where(region, 255, 0).astype(np.uint8))
    importer._write_csv(tmp_path / "db/masks.csv", ["texture", "distance", "path"],
                        [{"texture": "T1", "distance": "A", "path": "masks/T1_A.png"}])
    ds = importer.import_database(tmp_path / "db", tmp_path / "ds")
    plain = Context(dataset=ds)
    want = plain.image("T1", "A", 55.0, 90.0)
    assert np.isnan(want[~region]).all() and np.isfinite(want[region]).all()
    with datasets.opened(datasets.pack(ds, ["T1"])) as packed:
        np.testing.assert_array_equal(packed.region_mask("T1", "A"), region)
        job = Context(dataset=packed, cache_images=True)
        for _ in range(2):
            np.testing.assert_array_equal(job.image("T1", "A", 55.0, 90.0), want)
        a, b = job.cps("T1", "A"), plain.cps("T1", "A")
        np.testing.assert_array_equal(a.code, b.code)
        np.testing.assert_array_equal(a.normal, b.normal)


# ------------------------------------------------------------------ bad input
def _db_with_rgb(src: Path, **cells):
    rng = np.random.default_rng(0)
    write_db(src, {t: rng.uniform(0.2, 0.6, (4, 5, 3)) for t in TILTS}, rgb=COL)
    rows = [{"tilt_deg": t, "r": c[0], "g": c[1], "b": c[2]} for t, c in COL.items() if t in TILTS]
    rows[1].update(cells)
    importer._write_csv(src / "lights.csv", ["tilt_deg", "r", "g", "b"], rows)


def _mask_db(src: Path, mask: np.ndarray):
    rng = np.random.default_rng(0)
    write_db(src, {t: rng.uniform(0.2, 0.6, (4, 5, 3)) for t in TILTS})
    importer.write_png(src / "m.png", mask)
    importer._write_csv(src / "masks.csv", ["path"], [{"path": "m.png"}])


def _bad_nonbinary():
    m = np.zeros((4, 5), np.uint8)
    m[0, 1] = 7
    return m


@pytest.mark.parametrize("make, msg", [
    (lambda s: _db_with_rgb(s, r=0), r"lights.csv line 3: r '0' must be > 0"),
    (lambda s: _db_with_rgb(s, g=-0.5), r"lights.csv line 3: g '-0.5' must be > 0"),
    (lambda s: _db_with_rgb(s, b="blue"), r"lights.csv line 3: b 'blue' is not a number"),
    (lambda s: _db_with_rgb(s, b="inf"), r"lights.csv line 3: b 'inf' is not a finite number"),
    (lambda s: _db_with_rgb(s, g=""), r"lights.csv line 3: give all of r, g, b .* g is empty"),
    (lambda s: _db_with_rgb(s, tilt_deg=45), r"index.csv line 3 \(img_090.exr\): no intensities \(r, g, b\)"),
    (lambda s: (_db_with_rgb(s), importer._write_csv(s / "flatfield.csv", ["tilt_deg", "path"],
                                                     [{"tilt_deg": 0, "path": "img_000.exr"}])),
     r"lights.csv line 2: gives intensities \(r, g, b\) but .*flatfield.csv exists too"),
    (lambda s: _mask_db(s, np.full((4, 6), 255, np.uint8)), r"masks.csv line 2 \(m.png\): mask is 4×6 but .* is 4×5"),
    (lambda s: _mask_db(s, np.zeros((4, 5), np.uint8)), r"masks.csv line 2 \(m.png\): mask is empty"),
    (lambda s: _mask_db(s, _bad_nonbinary()), r"masks.csv line 2 \(m.png\): mask is not binary: pixel \(row 0, col 1\)"),
    (lambda s: (_mask_db(s, np.full((4, 5), 255, np.uint8)),
                importer._write_csv(s / "masks.csv", ["texture", "path"], [{"texture": "T9", "path": "m.png"}])),
     r"masks.csv line 2: applies to no image"),
    (lambda s: (_mask_db(s, np.full((4, 5), 255, np.uint8)),
                importer._write_csv(s / "masks.csv", ["path"], [{"path": "nope.png"}])),
     r"masks.csv line 2 \(nope.png\): file not found"),
])
def test_bad_input_one_line_naming_file(tmp_path, make, msg):
    src, out = tmp_path / "db", tmp_path / "ds"
    make(src)
    with pytest.raises(DatabaseError, match=msg) as info:
        importer.import_database(src, out)
    assert "\n" not in str(info.value)
    assert_nothing_written(out)


def test_dataset_light_colour_validated(tmp_path, white_images):
    src = tmp_path / "db"
    write_db(src, white_images, rgb=COL)
    ds = importer.import_database(src, tmp_path / "ds")
    m = io.read_json(ds.root / "manifest.json")
    m["files"][1]["light_colour"] = [1.0, 0.0, 1.0]
    io.write_json(ds.root / "manifest.json", m)
    with pytest.raises(datasets.DatasetError, match=r"file record 1 \(T1/A/images/e055_t030.exr\): 'light_colour' "
                                                    r"must be 3 finite numbers > 0"):
        datasets.load(ds.root)


# ------------------------------------------------------------------ the must-show
def write_scene_dataset(root: Path, images: dict, region: np.ndarray) -> datasets.Dataset:
    """The coloured scene as a dataset the renderer would write: a light colour per image record."""
    recs = []
    for t, img in images.items():
        rel = datasets.image_relpath("T1", "A", E55, math.radians(t))
        io.write_exr(root / rel, {"RGB": img})
        recs.append({"path": rel, "kind": "image", "texture": "T1", "group": "rough", "distance": "A",
                     "camera_distance": 1.0, "footprint": 0.01, "elevation_deg": 55.0, "tilt_deg": float(t),
                     "roles": (["photometric", "test"] if t in TILTS else ["test"]), "size": list(img.shape[:2]),
                     "light_colour": list(SCENE_COL[t])})
    rel = datasets.mask_relpath("T1", "A", "region")
    io.write_exr(root / rel, {"Y": region.astype(np.float32)})
    recs.append({"path": rel, "kind": "mask", "name": "region", "texture": "T1", "distance": "A"})
    for r in recs:
        r["sha256"] = io.sha256_file(root / r["path"])
    io.write_json(root / "manifest.json", {"format": datasets.FORMAT, "source": "test-fixture", "config": {},
                                           "seeds": {}, "versions": {}, "variant": None,
                                           "textures": {"T1": {"group": "rough"}}, "files": recs})
    return datasets.load(root)


def test_coloured_render_export_import_same_cps_within_quantisation(tmp_path):
    """A render with coloured lights and highlights (emulated: the coloured
    Lambertian scene with a light-coloured highlight, a saturated patch and a region mask, written as a
    dataset with per-image light colours), exported to 16-bit linear PNG with ``pbrtex export`` and
    imported back with ``pbrtex import`` (lights.csv r, g, b, masks.csv, saturation from the full-scale
    codes), gives the same CPS result as the dataset itself: the same code at every pixel, and normals
    and albedo within the bound the 16-bit quantisation allows.

    Bound: a sample changes by at most δ = LSB/2 + float32 rounding (LSB = 1/65535); the evaluation
    divides it by the light colour (≥ c_min), so a white-balanced sample moves by ε ≤ δ / c_min.  A pixel
    solved from the images J has b_c = S_J⁺ I_c, so |Δb_c| ≤ ‖S_J⁺‖₂ √|J| ε = √|J| ε / σ_min(S_J), and the
    normal (direction of b̄ = mean_c b_c) turns by at most θ = asin(|Δb̄| / |b̄|); the albedo b_c · n̂
    moves by at most |Δb_c| + |b_c| θ."""
    from click.testing import CliRunner

    from pbrtex.cli import main

    normal, albedo, white, coloured = coloured_scene()
    region = np.ones(normal.shape[:2], bool)
    region[:, :2] = False
    ds0 = write_scene_dataset(tmp_path / "render", coloured, region)
    res0 = Context(dataset=ds0).cps("T1", "A")
    check_scene_cps(res0, normal, albedo, region, atol=1e-6)  # the dataset itself (float32): the scene

    runner = CliRunner()
    out = runner.invoke(main, ["export", str(ds0.root), "--out", str(tmp_path / "db"), "--bits", "16",
                               "--gamma", "linear"])
    assert out.exit_code == 0, out.output
    assert "clipped" in out.stderr  # the saturated patch
    header = (tmp_path / "db/lights.csv").read_text().splitlines()[0]
    assert header == "texture,distance,elevation_deg,tilt_deg,r,g,b"
    assert (tmp_path / "db/masks.csv").is_file()
    out = runner.invoke(main, ["import", str(tmp_path / "db"), "--out", str(tmp_path / "ds"), "--bits", "16",
                               "--gamma", "linear"])
    assert out.exit_code == 0, out.output
    ds1 = datasets.load(tmp_path / "ds")
    np.testing.assert_array_equal(ds1.region_mask("T1", "A"), region)
    sat = np.zeros(region.shape, bool)
    sat[SAT] = True
    np.testing.assert_array_equal(ds1.saturation_mask("T1", "A", 180), sat)
    m = np.mean([SCENE_COL[t] for t in TILTS], axis=0)
    s = m.mean()
    np.testing.assert_allclose(ds1.light_colour("T1", "A", 90), m / s, rtol=1e-12)

    res1 = Context(dataset=ds1).cps("T1", "A")
    np.testing.assert_array_equal(res1.code, res0.code)
    c_min = min(min(SCENE_COL[t]) for t in TILTS)
    eps = (0.5 / 65535 + 4 * 2.0 ** -24) / c_min
    sigma = {k: np.linalg.svd(LIGHTS[[j for j in range(4) if j != k]], compute_uv=False)[-1] for k in range(4)}
    sigma[-1] = np.linalg.svd(LIGHTS, compute_uv=False)[-1]
    image, _ = cps.decode_code(res0.code)
    v = res0.valid
    n_used = np.where(image >= 0, 3, 4)[v]
    db = np.sqrt(n_used) * eps / np.vectorize(sigma.get)(image[v])
    theta = np.arcsin(np.minimum(1.0, db / res0.albedo[v].mean(axis=-1)))
    angle = np.arccos(np.clip(np.sum(res0.normal[v] * res1.normal[v], axis=-1), -1, 1))
    assert (angle <= theta).all(), float((angle / theta).max())
    dalb = np.abs(res1.albedo[v] / s - res0.albedo[v])
    assert (dalb <= db[:, None] + res0.albedo[v] * theta[:, None]).all()
    assert theta.max() < np.radians(0.05)  # the bound is tight enough to mean something
