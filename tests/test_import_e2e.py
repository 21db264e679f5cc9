"""End to end: render -> export to 8-bit sRGB PNGs -> ``pbrtex import`` -> evaluate.

A tiny rig (3 textures, one per group, 48 px, 4 spp, 24 test tilts) is
rendered.  It is exported as a real-format database with texture T15 missing
its distance C and texture T11 keeping only the 12 test tilts in 30° steps
(T1 keeps all 24), imported back, and evaluated.  The same subset of the
rendered dataset (same images, no ground truth) is evaluated directly, and
every table entry is compared within bounds derived from the quantisation
error, which the test measures itself:

* image errors (tables 6.1, 6.4): per image, ``q_i`` = RMS over pixels of the
  ΔE*uv between a rendered image and its 8-bit sRGB quantisation; ``q`` the
  largest.  With δ the per-pixel ΔE change of the test image and of the
  prediction, Minkowski's inequality gives ``|√MSE' − √MSE| ≤ RMS(δ_test) +
  RMS(δ_pred)``; relighting from the 4-light CPS set has a noise gain
  ``sqrt(Σ_k (cos Δτ_k / 2 + 1/4)²) = sqrt(3/4) < 1`` and the resampling
  predictions only average, so ``|√MSE' − √MSE| ≤ 2q``.  Group averages of
  MSE then move by at most ``2r√avg + r²`` with ``r = 2q`` (Jensen).
* shape (tables 6.2, 6.3, 6.5, 6.6): ``s_p``, ``s_q`` = largest RMS change of
  the CPS gradients p, q caused by quantising the photometric images
  (measured with :func:`pbrtex.cps.solve`); pixel MSEs of p, q obey the same
  Minkowski bound with ``2 s_p``, ``2 s_q``; AASR values move by at most
  ``s_p + s_q``.
"""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pandas as pd
import pytest

pytestmark = pytest.mark.render

TEXTURES = ["T1", "T11", "T15"]
KEEP_ALL, ONLY_12, NO_C = "T1", "T11", "T15"
PREDICTION = ("6.3.", "truth.")  # experiments compared within bounds; recognition: see the last test


def keep(rec) -> bool:
    """The export selection: T15 without C, T11 with the 12 test tilts (references kept)."""
    if rec["texture"] == NO_C and rec["distance"] == "C":
        return False
    if rec["texture"] == ONLY_12 and "test" in rec["roles"] and round(rec["tilt_deg"]) % 30 != 0:
        return False
    return True


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    from click.testing import CliRunner

    from pbrtex import datasets, importer
    from pbrtex import render as R
    from pbrtex.cli import main
    from pbrtex.renderjobs import render_dataset
    from pbrtex.rig import load_rig

    ok, msg = R.llvm_status()
    if not ok:
        pytest.skip(f"llvm_ad_rgb unusable here: {msg}")
    root = tmp_path_factory.mktemp("import_e2e")
    rig = load_rig(None, {"textures": TEXTURES, "image_size": [48, 48], "spp": 4, "truth_samples": 1,
                          "test_tilts_deg": [float(t) for t in range(0, 360, 15)], "variant": "llvm_ad_rgb"})
    render_dataset(rig, root / "render", progress=False)
    rendered = datasets.load(root / "render")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no clipping: the rig's radiances are within [0, 1]
        importer.export_database(rendered, root / "db", keep=keep)
    res = CliRunner().invoke(main, ["import", str(root / "db"), "--out", str(root / "imported")])
    assert res.exit_code == 0, res.output
    imported = datasets.load(root / "imported")
    imported.verify()
    man = copy.deepcopy(rendered.manifest)
    man["files"] = [r for r in man["files"] if r["kind"] == "image" and keep(r)]
    direct = datasets.Dataset(root=rendered.root, manifest=man, _records=man["files"])
    return {"root": root, "rendered": rendered, "imported": imported, "direct": direct}


@pytest.fixture(scope="module")
def tables(worlds):
    from pbrtex import evaluation as ev

    # no rendered predictions: they need the camera model, which an imported database does not record
    # (pbrtex.evaluation.rendered assumes orthographic; this set was rendered in perspective), so they
    # would differ by design, not by the quantisation this module bounds
    cfg = {"figure_textures": [], "render_prediction": False}
    ids = [i for i in ev.EXPERIMENTS if i.startswith(PREDICTION)]
    a = ev.run(worlds["direct"], ids, config=cfg)
    b = ev.run(worlds["imported"], ids, config=cfg)
    return a, b, ev.collect_tables(a), ev.collect_tables(b)


@pytest.fixture(scope="module")
def quantisation(worlds):
    """q (ΔE RMS of 8-bit sRGB quantisation, worst image) and s_p, s_q (CPS gradient RMS change, worst)."""
    from pbrtex import cps, importer, metrics

    ds = worlds["direct"]

    def quant(img):
        return importer.decode_values(importer.encode_values(img, 8), 8).astype(np.float64)

    q = 0.0
    for r in ds.manifest["files"]:
        img = ds.image(r["texture"], r["distance"], r["tilt_deg"]).astype(np.float64)
        q = max(q, float(np.sqrt(np.mean(metrics.colour_difference(img, quant(img)) ** 2))))
    sp = sq = 0.0
    for t in ds.textures:
        for d in ds.distances(t):
            ph = ds.images(t, d, "photometric")
            imgs = np.stack([ds.image(t, d, tl).astype(np.float64) for _, tl in ph])
            lights = np.stack([ds.light(t, d, tl) for _, tl in ph])
            a, b = cps.solve(imgs, lights), cps.solve(quant(imgs), lights)
            m = a.valid & b.valid
            sp = max(sp, float(np.sqrt(np.mean((a.p[m] - b.p[m]) ** 2))))
            sq = max(sq, float(np.sqrt(np.mean((a.q[m] - b.q[m]) ** 2))))
    return q, sp, sq


def test_imported_dataset_has_the_selection(worlds):
    imp, ren = worlds["imported"], worlds["rendered"]
    assert imp.textures == TEXTURES and imp.manifest["source"] == "import"
    assert imp.distances(NO_C) == ["A", "B"] and imp.distances(KEEP_ALL) == ["A", "B", "C"]
    assert len(imp.images(KEEP_ALL, "B", "test")) == 24 and len(imp.images(ONLY_12, "B", "test")) == 12
    assert len(imp.images(ONLY_12, "A", "reference")) == 4
    for t in TEXTURES:
        assert imp.group(t) == ren.group(t)
        for d in imp.distances(t):
            assert imp.ratio(t, "A", d) == pytest.approx(ren.ratio(t, "A", d))
            assert imp.footprint(t, d) == pytest.approx(ren.footprint(t, d))
            assert imp.images(t, d, "photometric") == ren.images(t, d, "photometric")
    assert not imp.has_truth


def test_same_experiments_run_and_truth_ones_skipped(tables):
    a, b, ta, tb = tables
    assert {k: r.status for k, r in a.items()} == {k: r.status for k, r in b.items()}
    for k, r in b.items():
        if k.startswith("truth"):
            assert r.status == "skipped" and "truth" in r.skipped[0]
    assert any(f"texture {NO_C} left out: no distance C" in m for m in b["6.3.4"].skipped)
    assert sorted(ta) == sorted(tb)


def _detail_keys(frame):
    return [c for c in ("texture", "comparison", "prediction", "region", "near", "far", "elevation_deg", "tilt_deg")
            if c in frame.columns]


def test_image_error_tables_within_quantisation(tables, quantisation):
    _, _, ta, tb = tables
    q, _, _ = quantisation
    assert 0.05 < q < 1.0  # 8-bit sRGB: a few tenths of a ΔE*uv unit
    r = 2 * q
    for name in ("table_6_1_detail", "table_6_4_detail"):
        fa, fb = ta[name].frame, tb[name].frame
        m = fa.merge(fb, on=_detail_keys(fa), suffixes=("_a", "_b"), validate="one_to_one")
        assert len(m) == len(fa) == len(fb) > 0
        d = np.abs(np.sqrt(m["mse_a"]) - np.sqrt(m["mse_b"]))
        assert d.max() <= r, (name, d.max(), r)
        assert (np.abs(m["n_pixels_a"] - m["n_pixels_b"]) <= 0.01 * m["n_pixels_a"]).all()
    for name in ("table_6_1", "table_6_4", "table_6_1_split", "table_6_4_split"):
        fa, fb = ta[name].frame, tb[name].frame
        assert fa.shape == fb.shape and list(fa.columns) == list(fb.columns)
        for c in [c for c in fa.columns if c.endswith("_avg")]:
            va, vb = fa[c].to_numpy(float), fb[c].to_numpy(float)
            assert np.array_equal(np.isnan(va), np.isnan(vb)), (name, c)
            ok = ~np.isnan(va)
            bound = 2 * r * np.sqrt(va[ok]) + r * r
            assert (np.abs(va[ok] - vb[ok]) <= bound).all(), (name, c, va, vb)
    ra, rb = ta["registration"].frame, tb["registration"].frame
    assert ra[["texture", "near", "far", "drow", "dcol"]].equals(rb[["texture", "near", "far", "drow", "dcol"]])


def test_shape_tables_within_quantisation(tables, quantisation):
    _, _, ta, tb = tables
    _, sp, sq = quantisation
    assert 0 < sp < 0.1 and 0 < sq < 0.1
    for name in ("table_6_2_detail", "table_6_5_detail"):
        fa, fb = ta[name].frame, tb[name].frame
        m = fa.merge(fb, on=_detail_keys(fa), suffixes=("_a", "_b"), validate="one_to_one")
        assert len(m) == len(fa) == len(fb) > 0
        for comp, s in (("p", sp), ("q", sq)):
            d = np.abs(np.sqrt(m[f"pixel_mse_{comp}_a"]) - np.sqrt(m[f"pixel_mse_{comp}_b"]))
            assert d.max() <= 2 * s, (name, comp, d.max(), s)
        for c in ("aasr_prediction", "aasr_reference"):
            assert np.abs(m[f"{c}_a"] - m[f"{c}_b"]).max() <= sp + sq, (name, c)
        assert np.abs(m["aasr_abs_diff_a"] - m["aasr_abs_diff_b"]).max() <= 2 * (sp + sq)
        for c in ("pdf_mse_p", "pdf_mse_q"):
            assert np.isfinite(m[f"{c}_b"]).all()
    s = 2 * max(sp, sq)
    for name in ("table_6_2", "table_6_5"):
        fa, fb = ta[name].frame, tb[name].frame
        assert fa.shape == fb.shape
        keys = ["measure", "prediction", "component"]
        assert fa[keys].equals(fb[keys])
        num = [c for c in fa.columns if pd.api.types.is_float_dtype(fa[c])]
        assert np.array_equal(fa[num].isna().to_numpy(), fb[num].isna().to_numpy()), name
        # group means of per-texture pixel MSEs: each texture's moves by at most 2 r √m + r² (r = 2 s)
        # (Jensen, as for the image errors), so their mean by at most 2 r √avg + r²
        pix = (fa["measure"] == "pixel error").to_numpy()
        for c in [c for c in fa.columns if c.endswith("_avg")]:
            va, vb = fa.loc[pix, c].to_numpy(float), fb.loc[pix, c].to_numpy(float)
            ok = ~np.isnan(va)
            assert (np.abs(va[ok] - vb[ok]) <= 2 * s * np.sqrt(va[ok]) + s * s + 1e-15).all(), (name, c)
    for name in ("table_6_3", "table_6_6"):
        fa, fb = ta[name].frame, tb[name].frame
        assert fa.shape == fb.shape and fa["prediction"].equals(fb["prediction"])
        # |AASR difference| per texture moves by at most 2 (s_p + s_q) (see the detail check), so does the mean
        for c in [c for c in fa.columns if c.endswith("_avg")]:
            va, vb = fa[c].to_numpy(float), fb[c].to_numpy(float)
            assert np.array_equal(np.isnan(va), np.isnan(vb)), (name, c)
            ok = ~np.isnan(va)
            assert (np.abs(va[ok] - vb[ok]) <= 2 * (sp + sq) + 1e-15).all(), (name, c)


def test_cli_evaluate_on_imported(worlds):
    from click.testing import CliRunner

    from pbrtex import io
    from pbrtex.cli import main

    out = worlds["root"] / "results"
    res = CliRunner().invoke(main, ["evaluate", str(worlds["root"] / "imported"), "--out", str(out),
                                    "--no-figures", "--quiet", "-e", "6.3.1,6.3.4,truth.cps"])
    assert res.exit_code == 0, res.output
    man = io.read_json(out / "manifest.json")
    assert man["dataset"]["source"] == "import"
    assert man["experiments"]["truth.cps"]["status"] == "skipped"
    assert man["experiments"]["6.3.4"]["status"] == "ran"
    assert (out / "table_6_1.csv").is_file()


def test_recognition_runs_alike_on_imported(worlds):
    """Recognition (6.4.x, A.4.x) on the imported data: the same experiments run or skip with the same
    protocol — the same test sub-images, tilts, true tilt bins, appendix patches and counts.  (The
    accuracies themselves are 1-NN decisions, which quantisation may flip near a tie: no bound follows
    from the quantisation error, so they are not compared.)"""
    from pbrtex import evaluation as ev

    ids = [i for i in ev.EXPERIMENTS if not i.startswith(PREDICTION)]
    assert set(ids) >= {"6.4.1", "6.4.2", "6.4.3", "6.4.4", "A.4.1", "A.4.2"}
    cfg = {"figure_textures": []}
    a = ev.run(worlds["direct"], ids, config=cfg)
    b = ev.run(worlds["imported"], ids, config=cfg)
    assert {k: r.status for k, r in a.items()} == {k: r.status for k, r in b.items()}
    assert all(r.status == "ran" for r in a.values())
    ta, tb = ev.collect_tables(a), ev.collect_tables(b)
    assert sorted(ta) == sorted(tb)
    protocol = {"table_6_7_detail": ["case", "texture", "group", "tilt_deg", "cell", "true_bin_deg"],
                "table_6_8_detail": ["case", "texture", "group", "tilt_deg", "cell", "true_bin_deg"],
                "table_A_1_tests_detail": ["texture", "group", "appendix_group", "tilt_deg", "patch"],
                "table_A_1_detail": ["texture", "group", "appendix_group", "n_test"],
                "table_A_2": ["set", "n_textures", "n_test"]}
    for name, cols in protocol.items():
        fa, fb = ta[name].frame, tb[name].frame
        assert len(fa) > 0 and fa[cols].reset_index(drop=True).equals(fb[cols].reset_index(drop=True)), name
    for name in ("table_6_7", "table_6_8"):
        fa, fb = ta[name].frame, tb[name].frame
        assert fa[["texture", "group"]].equals(fb[["texture", "group"]]), name
        assert list(fa.columns) == list(fb.columns)
