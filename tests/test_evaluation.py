"""The evaluation engine, the prediction experiments and ``pbrtex evaluate`` on the
exact fixture datasets (tests/conftest.py).

The fixture's images are exact footprint means of a surface 4 × finer than an A pixel, so
the oracles here do not share the prediction's model: the direct prediction is exact at the
integer ratio A→C (to float32 storage) and has the first-order error of
:func:`conftest.box_error_1_5` at ratio 1.5 (A→B), derived from the analytic surface.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import box_error_1_5, exact_surfaces
from pbrtex import datasets, io, metrics
from pbrtex import evaluation as ev
from pbrtex.evaluation import prediction as pr
from pbrtex.evaluation import tables as tb

GROUP_COLS = ["isotropic_avg", "isotropic_std", "directional_avg", "directional_std",
              "rough_avg", "rough_std", "overall_avg", "overall_std"]
N_TEST_TILTS = 12
#: The experiments of pbrtex.evaluation.prediction (recognition has its own tests).
PRED_IDS = ["6.3.1", "6.3.2", "6.3.3", "6.3.4", "6.3.5", "truth.cps", "truth.surface"]
SURF = exact_surfaces()
#: The A view in B: 32 x 32 B pixels at (8, 8); it starts at A pixel 24 of the fixture's surface.
AB = {"size": 32, "offset": 8, "off_a": 24}
#: Relative tolerance on an MSE predicted from the first-order error: the neglected terms are of
#: relative size (ω a)²/48 (conftest), ω a ≤ 0.52 rad per A pixel for the surface's waves and up to
#: twice that for the second harmonic of n̂·L (which dominates T2 lit along its ridges): ≤ 2.3 % of
#: the error's RMS, so ≤ 4.7 % of its MSE.  (Observed: 0.4 %–3.9 %.)
FIRST_ORDER_RTOL = 0.05
#: Float32 storage bound on a ΔE*uv MSE of two renderings of the same radiance: relative rounding
#: 2⁻²⁴ ≈ 6e-8 per stored value, ΔE per unit radiance ≤ ~300 at the darkest fixture pixels
#: (Y ≳ 0.05), a few roundings per value: ΔE ≲ 1e-4, MSE ≲ 1e-8.
FLOAT32_MSE = 1e-8


@pytest.fixture(scope="module")
def exact(exact_dataset):
    ds = datasets.load(exact_dataset)
    results = ev.run(ds, PRED_IDS, config={"figure_textures": ["T1"]})
    return ds, results, ev.collect_tables(results)


@pytest.fixture(scope="module")
def exact_ab(exact_dataset_ab):
    ds = datasets.load(exact_dataset_ab)
    results = ev.run(ds, PRED_IDS, config={"figure_textures": []})
    return ds, results, ev.collect_tables(results)


def _row(frame, **key):
    sel = np.ones(len(frame), bool)
    for k, v in key.items():
        sel &= (frame[k] == v).to_numpy()
    assert sel.sum() == 1, f"expected one row for {key}, got {sel.sum()}"
    return frame.loc[sel].iloc[0]


# ------------------------------------------------------------------ tables

def _ima_ab_error(ds, texture: str, tilt: float) -> np.ndarray:
    """First-order error of imaAB over the A view in B for one test light (conftest)."""
    L = ds.light(texture, "B", tilt)
    return box_error_1_5(lambda x, y: SURF[texture].radiance(x, y, L), AB["size"], AB["off_a"])


def _a_view(a: np.ndarray) -> np.ndarray:
    o, n = AB["offset"], AB["size"]
    return a[o:o + n, o:o + n]


def test_table_6_1_schema_and_known_prediction_error(exact):
    ds, _, tables = exact
    t = tables["table_6_1"].frame
    assert list(t.columns) == ["approach"] + GROUP_COLS
    assert list(t["approach"]) == ["tB vs BB", "tB vs imaAB", "tB vs surAB", "tB vs renAB"]
    # imaAB at ratio 1.5 is not exact: every test image's error is that of the first-order box error
    d = tables["table_6_1_detail"].frame
    ima = d.loc[(d["comparison"] == "tB vs imaAB") & (d["region"] == "A view")]
    assert len(ima) == 3 * N_TEST_TILTS
    for _, row in ima.iterrows():
        tB = _a_view(ds.image(row["texture"], "B", row["tilt_deg"]).astype(np.float64))
        want = metrics.image_error(tB + _ima_ab_error(ds, row["texture"], row["tilt_deg"]), tB).mse
        assert want > 1e3 * FLOAT32_MSE                      # a real error, far above float precision
        assert row["mse"] == pytest.approx(want, rel=FIRST_ORDER_RTOL), (row["texture"], row["tilt_deg"])
    # CPS at B: the albedo of the 1.5 A pixels a B pixel covers differs in colour, so one normal for the
    # three channels cannot reproduce them exactly (with one colour it would be float-exact)
    assert _row(t, approach="tB vs BB")["overall_avg"] > 100 * FLOAT32_MSE
    assert _row(t, approach="tB vs surAB")["overall_avg"] > 1e3 * FLOAT32_MSE
    assert np.isfinite(t[GROUP_COLS].to_numpy()).all()


def test_thesis_rows_average_their_own_region(exact):
    """Each row of Tables 6.1/6.4 is the mean of its detail rows over the region the caption names
    (tB vs BB over the full view, not mixed with the same comparison over the registered A view)."""
    ds, _, tables = exact
    ctx = ev.Context(dataset=ds, config=ev.make_config({"figure_textures": ["T1"]}))
    for name, rows in (("table_6_1", pr.table_6_1_rows(ctx)), ("table_6_4", pr.table_6_4_rows(ctx))):
        t = tables[name].frame
        d = tables[name + "_detail"].frame
        for approach, region in rows:
            sel = d.loc[(d["comparison"] == approach) & (d["region"] == region), "mse"]
            assert len(sel) > 0, (name, approach, region)
            assert _row(t, approach=approach)["overall_avg"] == pytest.approx(sel.mean(), rel=1e-12)
        # the same comparison over another region exists and differs, so mixing would show
        other = d.loc[(d["comparison"] == rows[0][0]) & (d["region"] != "full"), "mse"]
        assert len(other) > 0 and other.mean() != pytest.approx(_row(t, approach=rows[0][0])["overall_avg"], rel=1e-9)


def test_table_6_1_detail_long_form(exact):
    _, _, tables = exact
    d = tables["table_6_1_detail"].frame
    assert list(d.columns) == pr.IMAGE_COLUMNS
    # every comparison of 6.3.1/6.3.2 (the split ones too), per texture and test tilt
    for comp, region in (("tB vs BB", "full"), ("tB vs tB(0°)", "full"), ("tB vs imaAB", "A view"),
                         ("tB vs surAB", "A view"), ("tB vs BB", "A view"), ("BB vs imaAB", "A view"),
                         ("tB vs idealB", "A view")):
        part = d.loc[(d["comparison"] == comp) & (d["region"] == region)]
        assert len(part) == 3 * N_TEST_TILTS, comp
        assert sorted(set(part["tilt_deg"])) == [float(x) for x in range(0, 360, 30)]
    # the naive comparison is exact at its own tilt and large elsewhere
    naive = d.loc[d["comparison"] == "tB vs tB(0°)"]
    assert naive.loc[naive["tilt_deg"] == 0.0, "mse"].max() == 0.0
    assert naive.loc[naive["tilt_deg"] == 180.0, "mse"].min() > 1.0
    # predictions over the 32 x 32 A view, BB over the full 48 x 48 view
    assert set(d.loc[d["comparison"] == "tB vs imaAB", "n_pixels"]) == {32 * 32}
    assert set(d.loc[(d["comparison"] == "tB vs BB") & (d["region"] == "full"), "n_pixels"]) == {48 * 48}


def test_split_table_with_truth(exact):
    _, _, tables = exact
    s = tables["table_6_1_split"].frame
    assert list(s.columns) == ["approach", "region"] + GROUP_COLS
    assert list(s["approach"]) == ["tB vs imaAB", "tB vs surAB", "tB vs renAB", "tB vs BB", "BB vs imaAB",
                                   "BB vs surAB", "BB vs renAB", "tB vs idealB", "tB vs idealB×lit", "idealB vs BB"]
    assert set(s["region"]) == {"A view"}
    # nothing is shadowed (lit ≡ 1): putting the cast shadows back changes nothing
    for c in GROUP_COLS:
        assert _row(s, approach="tB vs idealB×lit")[c] == _row(s, approach="tB vs idealB")[c]
    # ΔE*uv is a Euclidean distance, so per image (same pixels) the RMS errors obey the triangle
    # inequality (Minkowski): |√mse(x, z) − √mse(y, z)| ≤ √mse(x, y)
    d = tables["table_6_1_detail"].frame
    a = d.loc[d["region"] == "A view"].pivot_table(index=["texture", "tilt_deg"], columns="comparison", values="mse")
    r = np.sqrt(a)
    for x, y, z in (("tB", "BB", "imaAB"), ("tB", "BB", "surAB"), ("tB", "idealB", "BB")):
        xz, yz, xy = (r[f"{u} vs {v}"] if f"{u} vs {v}" in r else r[f"{v} vs {u}"] for u, v in ((x, z), (y, z), (x, y)))
        assert (np.abs(xz - yz) <= xy * (1 + 1e-9) + 1e-12).all(), (x, y, z)


def test_registration_finds_centre_offsets(exact):
    _, _, tables = exact
    r = tables["registration"].frame
    want = {("A", "B"): 8, ("A", "C"): 12, ("B", "C"): 6}
    assert len(r) == 9
    for _, row in r.iterrows():
        w = want[(row["near"], row["far"])]
        assert (row["drow"], row["dcol"]) == (w, w), row.to_dict()
        assert (row["expected_drow"], row["expected_dcol"]) == (w, w)
        assert row["score"] > 0.99


def test_registration_full_search(exact_dataset):
    ctx = ev.Context(dataset=datasets.load(exact_dataset), config=ev.make_config({"registration_window": None}))
    for t in ("T1", "T3"):
        reg = pr.registration(ctx, t, "A", "B")
        assert reg.shift == (8, 8) and reg.shape == (32, 32) and reg.method == "correlate"
    geo = ev.Context(dataset=ctx.dataset, config=ev.make_config({"registration": "geometry"}))
    assert pr.registration(geo, "T2", "B", "C").shift == (6, 6)


def test_shape_tables(exact):
    ds, _, tables = exact
    t2 = tables["table_6_2"].frame
    assert list(t2.columns) == ["measure", "prediction", "component"] + GROUP_COLS
    keys = list(zip(t2["measure"], t2["prediction"], t2["component"]))
    assert keys[:12] == [(m, p, c) for m in ("PDF error", "pixel error") for c in ("p", "q")
                         for p in ("imaAB", "surAB", "renAB")]
    # CPS of the direct predictions at B's 4 lights recovers the box average of A's grey vector
    # g = mean_c ρ_c n̂ exactly (the predictions are linear in L), CPS at B its B-footprint mean: the
    # difference δg is the first-order box error of g, and p = −g_x/g_z moves by δp = −(δg_x + p δg_z)/g_z
    det = tables["table_6_2_detail"].frame
    ctx = ev.Context(dataset=ds, config=ev.make_config({}))
    for tex, surf in SURF.items():
        dg = np.stack([box_error_1_5(lambda x, y, e=e: surf.radiance(x, y, e), AB["size"], AB["off_a"]).mean(-1)
                       for e in np.eye(3)], axis=-1)
        res = ctx.cps(tex, "B")
        g = _a_view(res.albedo.mean(-1))[..., None] * _a_view(res.normal)
        p, q = _a_view(res.p), _a_view(res.q)
        want_p = np.mean(((dg[..., 0] + p * dg[..., 2]) / g[..., 2]) ** 2)
        want_q = np.mean(((dg[..., 1] + q * dg[..., 2]) / g[..., 2]) ** 2)
        row = _row(det, texture=tex, prediction="imaAB")
        assert row["n_pixels"] == AB["size"] ** 2
        assert row["pixel_mse_p"] == pytest.approx(want_p, rel=FIRST_ORDER_RTOL), tex
        assert row["pixel_mse_q"] == pytest.approx(want_q, rel=FIRST_ORDER_RTOL), tex
    t3 = tables["table_6_3"].frame
    assert list(t3.columns) == ["prediction"] + GROUP_COLS and list(t3["prediction"]) == ["imaAB", "surAB", "renAB"]
    t5 = tables["table_6_5"].frame
    assert set(t5["prediction"]) == {"AC", "BC", "renAC", "renBC"}
    t6 = tables["table_6_6"].frame
    assert list(t6["prediction"]) == ["AC", "BC", "renAC", "renBC"]
    # AC (ratio 2) differs from CPS at C only at second order (mean of p vs p of the mean normal), BC
    # (ratio 4/3) at first order
    pix = t5.loc[t5["measure"] == "pixel error"].set_index(["prediction", "component"])["overall_avg"]
    assert pix["AC", "p"] < pix["BC", "p"] / 100 and pix["AC", "q"] < pix["BC", "q"] / 100
    assert _row(t6, prediction="AC")["overall_avg"] < _row(t6, prediction="BC")["overall_avg"]


def test_pdf_tables_report_the_mass_outside_the_range(exact, exact_dataset):
    """Every PDF table reports the fraction of pixels outside the PDF range (rows appended to the
    summaries, columns appended to the details; the existing rows and columns unchanged)."""
    _, _, tables = exact
    for name, preds in (("table_6_2", ("imaAB", "surAB", "renAB")), ("table_6_5", ("AC", "BC", "renAC", "renBC"))):
        keys = list(zip(*(tables[name].frame[k] for k in ("measure", "prediction", "component"))))
        assert keys == [(m, p, c) for m in ("PDF error", "pixel error", "PDF outside range, prediction",
                                            "PDF outside range, reference") for c in ("p", "q") for p in preds]
        assert list(tables[f"{name}_detail"].frame.columns) == pr.SHAPE_COLUMNS
    assert pr.SHAPE_COLUMNS[-4:] == ["pdf_outside_p_prediction", "pdf_outside_q_prediction",
                                     "pdf_outside_p_reference", "pdf_outside_q_reference"]
    # the fixture's slopes are sums of waves of slope ≤ 0.16 (rough: 5 of them) or 0.3 + 0.03: |p|, |q| ≤ 0.8
    for name in ("table_6_2_detail", "table_6_5_detail", "table_truth_surface_detail"):
        d = tables[name].frame
        out = [c for c in d.columns if c.startswith("pdf_outside")]
        assert len(out) == 4 and (d[out].to_numpy() == 0.0).all(), name
    ts = tables["table_truth_surface"].frame
    assert list(ts["measure"])[-4:] == ["pdf_outside_p", "pdf_outside_q", "pdf_outside_p_truth", "pdf_outside_q_truth"]
    # a narrow range: the reference's (CPS at B) fraction outside [-0.1, 0.1] lies between the true
    # gradient's fractions outside [-(0.1 - δ), 0.1 - δ] and [-(0.1 + δ), 0.1 + δ], δ = max |CPS − truth|
    ds = datasets.load(exact_dataset)
    cfg = {"figure_textures": [], "pdf_range": [-0.1, 0.1]}
    narrow = ev.collect_tables(ev.run(ds, ["6.3.3", "truth.surface"], config=cfg))
    det, tsd = narrow["table_6_2_detail"].frame, narrow["table_truth_surface_detail"].frame
    ctx = ev.Context(dataset=ds, config=ev.make_config(cfg))
    for tex in SURF:
        true = _a_view(ds.truth(tex, "B", "gradient").astype(np.float64))
        sur = pr.surface_prediction(ctx, tex, "A", "B")
        cps_b = ctx.cps(tex, "B")
        for k, c in enumerate("pq"):
            t_abs = np.abs(true[..., k])
            checks = ((_row(det, texture=tex, prediction="imaAB")[f"pdf_outside_{c}_reference"],
                       _a_view(getattr(cps_b, c))),
                      (_row(det, texture=tex, prediction="surAB")[f"pdf_outside_{c}_prediction"], getattr(sur, c)),
                      (_row(tsd, texture=tex, comparison="surAB vs true B")[f"pdf_outside_{c}"], getattr(sur, c)))
            for got, est in checks:
                delta = np.abs(est - true[..., k]).max()
                lo, hi = np.mean(t_abs > 0.1 + delta), np.mean(t_abs >= 0.1 - delta)
                assert lo <= got <= hi, (tex, c, lo, got, hi)
            if not (tex == "T2" and c == "q"):            # T2's q stays within ±0.1 (ridges along y)
                assert np.mean(t_abs > 0.15) > 0.05            # the narrow range really loses mass
            truth_out = _row(tsd, texture=tex, comparison="surAB vs true B")[f"pdf_outside_{c}_truth"]
            assert truth_out == pytest.approx(np.mean(t_abs > 0.1))


def test_table_6_4(exact):
    _, _, tables = exact
    t = tables["table_6_4"].frame
    assert list(t.columns) == ["approach"] + GROUP_COLS
    assert list(t["approach"]) == ["tC vs CC", "tC vs AC", "tC vs BC", "tC vs renAC", "tC vs renBC"]
    # integer ratio 2: a C pixel is exactly the mean of 2 x 2 A pixels, CPS at A is exact (the albedo is
    # constant in an A pixel): exact up to float32 storage.  Ratio 4/3: first-order error
    for c in GROUP_COLS[::2]:
        assert _row(t, approach="tC vs AC")[c] < FLOAT32_MSE, c
        assert _row(t, approach="tC vs BC")[c] > 1e3 * FLOAT32_MSE, c


def test_rendered_rows_on_exact_data(exact):
    """The rendered predictions on the shadow-free fixture (no camera recorded: orthographic): at the
    integer ratio A→C each C pixel covers 2 × 2 A pixels of 2 × 2 sub-facets, one multijitter stratum
    each (16 spp), so renAC is direct's AC up to float32 and the odd sample a mesh edge lets through
    (bound 1e-4, a tenth of the noise-free tC vs CC); at 1.5 and 4/3 the sub-facets' linear
    reconstruction removes most of the box weights' first-order error (test_predict_rendered has the
    Monte Carlo statistics): renAB and renBC beat imaAB and BC, except that on the isotropic textures
    (fine albedo, nearly flat) renAB's Monte Carlo noise is as large as imaAB's whole error (measured,
    render seeds 0-2, shared and per-light camera samples: 0.99-1.10 × imaAB), so there it is bounded
    by 1.2 × imaAB.  The ren rows cover the far pixels the rendering supports (the shadow border:
    fewer than imaAB's, more than half)."""
    _, _, tables = exact
    t1, t4 = tables["table_6_1"].frame, tables["table_6_4"].frame
    for c in GROUP_COLS[::2]:
        assert _row(t4, approach="tC vs renAC")[c] < 1e-4, c
        ren, ima = _row(t1, approach="tB vs renAB")[c], _row(t1, approach="tB vs imaAB")[c]
        assert ren < (1.2 if c == "isotropic_avg" else 1.0) * ima, c
        assert _row(t4, approach="tC vs renBC")[c] < _row(t4, approach="tC vs BC")[c], c
    assert _row(t1, approach="tB vs renAB")["overall_avg"] < 0.5 * _row(t1, approach="tB vs imaAB")["overall_avg"]
    d = tables["table_6_1_detail"].frame
    n_ren = d.loc[d["comparison"] == "tB vs renAB", "n_pixels"]
    assert len(n_ren) == 3 * N_TEST_TILTS and ((n_ren < 32 * 32) & (n_ren > 16 * 32)).all()
    assert "ren: the surface recovered" in tables["table_6_1"].caption


def test_rendered_rows_can_be_switched_off(exact_dataset):
    ds = datasets.load(exact_dataset)
    res = ev.run(ds, ["6.3.2"], textures=["T1"], config={"render_prediction": False, "figure_textures": []})
    t = ev.collect_tables(res)
    assert "tB vs renAB" not in set(t["table_6_1_detail"].frame["comparison"])
    assert "No ren rows: rendered predictions disabled" in t["table_6_1"].caption
    with pytest.raises(ev.EvaluationError, match="render_prediction.*spp"):
        ev.make_config({"render_prediction": {"spp": 0}})
    with pytest.raises(ev.EvaluationError, match="unknown key"):
        ev.make_config({"render_prediction": {"samples": 4}})
    assert ev.make_config({"render_prediction": False})["render_prediction"]["enabled"] is False


def test_truth_tables(exact):
    _, _, tables = exact
    c = tables["table_truth_cps"].frame
    assert list(c.columns) == ["distance", "measure"] + GROUP_COLS
    a = _row(c, distance="A", measure="angular_error_deg")
    # the albedo is constant in an A pixel, so CPS's normal (the grey vector ∝ mean n̂) is the true
    # normalised mean of n̂ up to float32 storage (~1e-7 rad ≈ 1e-5 degrees)
    assert a["overall_avg"] < 1e-4
    for d in "ABC":
        assert _row(c, distance=d, measure="valid_fraction")["overall_avg"] == 1.0
    # at B and C the albedo varies inside a pixel: CPS's normal is albedo-weighted, not the plain mean
    assert _row(c, distance="B", measure="angular_error_deg")["overall_avg"] > 10 * a["overall_avg"]
    # surAB's p is the box average of A's p: its error is the first-order box error of the p field
    # (plus p(mean n̂) − mean p inside an A pixel, second order: ≪ 1 % here)
    s = tables["table_truth_surface_detail"].frame
    for tex, surf in SURF.items():
        for comp, k in (("p", 0), ("q", 1)):
            eps = box_error_1_5(lambda x, y: surf.gradient(x, y)[k][..., None], AB["size"], AB["off_a"])
            got = _row(s, texture=tex, comparison="surAB vs true B")[f"{comp}_mse"]
            assert got == pytest.approx(np.mean(eps ** 2), rel=FIRST_ORDER_RTOL), (tex, comp)


def test_figures(exact):
    from matplotlib.figure import Figure

    from pbrtex.evaluation.figures import LazyFigure

    _, results, _ = exact
    names = {f.name: f.figure for r in results.values() for f in r.figures}
    for n in ("fig_6_6_T1", "fig_6_7_T1", "fig_6_8_T1", "fig_6_13", "fig_tilt_C_T1", "fig_pdf_C_T1"):
        fig = names.get(n)
        assert isinstance(fig.draw() if isinstance(fig, LazyFigure) else fig, Figure), n
    assert not any(n.endswith("_T2") for n in names)  # figure_textures = ["T1"]


def test_display_image_flags_white():
    from pbrtex.evaluation.figures import display_image

    img = np.zeros((2, 2, 3))
    img[0, 0] = np.nan
    img[1, 1] = 1.0
    d = display_image(img)
    np.testing.assert_allclose(d[0, 0], 1.0)
    np.testing.assert_allclose(d[1, 1], 1.0)
    np.testing.assert_allclose(d[0, 1], 0.0)


# ---------------------------------------------------------------- skipping

def test_missing_c_and_truth_are_skipped(exact_ab):
    _, results, tables = exact_ab
    for eid in ("6.3.1", "6.3.2", "6.3.3"):
        assert results[eid].status == "ran"
    for eid in ("6.3.4", "6.3.5"):
        assert results[eid].status == "skipped"
        assert any("no distance C" in m for m in results[eid].skipped)
    for eid in ("truth.cps", "truth.surface"):
        assert results[eid].status == "skipped"
        assert any("truth" in m for m in results[eid].skipped)
    assert "table_6_4" not in tables
    # without truth the split has no ideal-model rows
    assert "tB vs idealB" not in set(tables["table_6_1_split"].frame["approach"])


def test_texture_without_c_left_out(tmp_path):
    from conftest import make_exact_dataset

    root = make_exact_dataset(tmp_path / "ds", size=24, groups={"T1": "isotropic", "T3": "rough"},
                              distances={"T1": ("A", "B", "C"), "T3": ("A", "B")}, truth=False)
    res = ev.run(datasets.load(root), ids=["6.3.4"], config={"figure_textures": []})["6.3.4"]
    assert res.status == "ran"
    assert any("T3" in m and "no distance C" in m for m in res.skipped)
    t = ev.collect_tables({"6.3.4": res})["table_6_4"].frame
    assert np.isnan(t["rough_avg"]).all() and np.isfinite(t["isotropic_avg"]).all()


def test_unknown_ids_and_config():
    with pytest.raises(ev.EvaluationError, match="valid: 6.3.1"):
        ev.resolve_ids(["6.3.9"])
    with pytest.raises(ev.EvaluationError, match="unknown key"):
        ev.make_config({"no_such_option": 1})
    with pytest.raises(ev.EvaluationError, match="registration"):
        ev.make_config({"registration": "magic"})


@pytest.mark.parametrize("config, words", [
    ({"pdf_bins": None}, "pdf_bins=None"),
    ({"pdf_range": 3}, "pdf_range=3"),
    ({"predict": {"foo": 1}}, r"config\['predict'\]: unknown option\(s\) \['foo'\]"),
    ({"register": {"bar": 1}}, r"config\['register'\]: unknown option\(s\) \['bar'\]"),
    ({"naive_tilt_deg": None}, "naive_tilt_deg"),
    ({"elevation_deg": "55"}, "elevation_deg"),
    ({"figure_textures": "T1"}, "figure_textures"),
])
def test_bad_config_values_are_evaluation_errors(config, words):
    """Wrong types in --config stop with an EvaluationError naming the key, not a TypeError later."""
    with pytest.raises(ev.EvaluationError, match=words):
        ev.make_config(config)
    # the options the library functions take are accepted
    ev.make_config({"predict": {"method": "linear", "min_coverage": 0.3}, "registration_window": None,
                    "register": {"max_shift": 4}})


def test_group_summary_and_merge():
    import pandas as pd

    long = pd.DataFrame({"approach": ["x", "x", "x", "y"], "group": ["isotropic", "isotropic", "rough", "rough"],
                         "v": [1.0, 3.0, 5.0, np.nan]})
    s = tb.group_summary(long, "v", ["approach"], order=[("y",), ("x",)])
    assert list(s["approach"]) == ["y", "x"]
    x = s.iloc[1]
    assert x["isotropic_avg"] == 2.0 and x["isotropic_std"] == 1.0
    assert x["rough_avg"] == 5.0 and x["rough_std"] == 0.0
    assert np.isnan(x["directional_avg"]) and x["overall_avg"] == 3.0
    assert np.isnan(s.iloc[0]["overall_avg"])  # only a NaN sample
    a = tb.Table("t", s.iloc[:1].reset_index(drop=True), "cap", key=("approach",))
    b = tb.Table("t", s.reset_index(drop=True), "cap", key=("approach",))
    m = tb.merge_tables(a, b)
    assert list(m.frame["approach"]) == ["y", "x"]
    assert "| approach" in tb.to_markdown(m) and tb.to_csv(m).startswith("approach,")


# --------------------------------------------------------- non-exact data

def test_noisy_dataset_runs(tmp_path, exact_dataset_ab):
    """Noise, clipped and missing-looking pixels: nothing may assume exact data."""
    root = tmp_path / "noisy"
    shutil.copytree(exact_dataset_ab, root)
    man = io.read_json(root / "manifest.json")
    rng = np.random.default_rng(1)
    for r in man["files"]:
        if r["kind"] != "image":
            continue
        img = io.read_exr(root / r["path"])
        img = img + rng.normal(0, 0.01, img.shape)
        img[:3, :3] = 0.0  # a dark corner: CPS flags these pixels
        io.write_exr(root / r["path"], {"RGB": img})
        r["sha256"] = io.sha256_file(root / r["path"])
    io.write_json(root / "manifest.json", man)
    res = ev.run(datasets.load(root), ids=["6.3.1", "6.3.2", "6.3.3"], config={"figure_textures": ["T2"]})
    tables = ev.collect_tables(res)
    t = tables["table_6_1"].frame
    assert np.isfinite(t["overall_avg"]).all()
    bb = _row(t, approach="tB vs BB")["overall_avg"]
    ima = _row(t, approach="tB vs imaAB")["overall_avg"]
    assert bb > 1e-3 and ima > 1e-3
    assert np.isfinite(tables["table_6_2"].frame["overall_avg"]).all()
    r = tables["registration"].frame
    assert set(zip(r["drow"], r["dcol"])) == {(8, 8)}


# --------------------------------------------------------------------- CLI

def _cli(args):
    from pbrtex.cli import main

    res = CliRunner().invoke(main, args)
    text = res.output + (res.stderr if res.stderr_bytes is not None and res.stderr not in res.output else "")
    return res.exit_code, text


def test_cli_writes_tables_and_manifest(tmp_path, exact_dataset_ab):
    out = tmp_path / "res"
    code, text = _cli(["evaluate", str(exact_dataset_ab), "--out", str(out), "--experiments", "6.3.1,6.3.4",
                       "--textures", "T1", "--quiet"])
    assert code == 0, text
    assert (out / "table_6_1.csv").is_file() and (out / "table_6_1.md").is_file()
    assert (out / "table_6_1_detail.csv").is_file()
    assert (out / "fig_6_6_T1.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    man = json.loads((out / "manifest.json").read_text())
    assert man["dataset"]["manifest_sha256"] == io.sha256_file(Path(exact_dataset_ab) / "manifest.json")
    assert man["experiments"]["6.3.1"]["status"] == "ran"
    assert man["experiments"]["6.3.4"]["status"] == "skipped"
    assert "no distance C" in " ".join(man["experiments"]["6.3.4"]["skipped"])
    assert man["files"]["table_6_1.csv"] == io.sha256_file(out / "table_6_1.csv")
    assert man["textures"] == ["T1"] and man["dataset"]["verified"] is True
    md = (out / "table_6_1.md").read_text()
    assert "tB vs BB" in md and "overall_avg" in md
    assert not [p for p in out.iterdir() if ".part" in p.name]  # atomic writes leave no temporaries
    # an existing, non-empty results folder is refused without --force
    code, text = _cli(["evaluate", str(exact_dataset_ab), "--out", str(out), "-e", "6.3.1", "-t", "T1", "-q",
                       "--no-figures"])
    assert code == 2 and "--force" in text
    code, text = _cli(["evaluate", str(exact_dataset_ab), "--out", str(out), "-e", "6.3.1", "-t", "T1", "-q",
                       "--no-figures", "--force"])
    assert code == 0, text


def test_cli_not_a_dataset(tmp_path):
    (tmp_path / "empty").mkdir()
    code, text = _cli(["evaluate", str(tmp_path / "empty"), "--out", str(tmp_path / "r")])
    assert code == 2 and "not a pbrtex dataset" in text
    assert not (tmp_path / "r").exists()


def test_cli_hash_mismatch(tmp_path, exact_dataset_ab):
    root = tmp_path / "ds"
    shutil.copytree(exact_dataset_ab, root)
    p = root / "T1" / "B" / "images" / "e055_t030.exr"
    io.write_exr(p, {"RGB": io.read_exr(p) * 1.01})
    code, text = _cli(["evaluate", str(root), "--out", str(tmp_path / "r"), "-e", "6.3.1", "-q"])
    assert code == 2 and "SHA-256" in text and "e055_t030" in text
    code, text = _cli(["evaluate", str(root), "--out", str(tmp_path / "r2"), "-e", "6.3.1", "-q",
                       "--no-verify", "--no-figures", "-t", "T1"])
    assert code == 0, text
    assert json.loads((tmp_path / "r2" / "manifest.json").read_text())["dataset"]["verified"] is False


def test_cli_unknown_experiment_and_list(tmp_path, exact_dataset_ab):
    code, text = _cli(["evaluate", str(exact_dataset_ab), "--out", str(tmp_path / "r"), "-e", "6.3.1,9.9"])
    assert code == 2 and "9.9" in text and "6.3.5" in text
    code, text = _cli(["evaluate", "--list"])
    assert code == 0 and "6.3.3" in text and "truth.cps" in text


def test_experiment_script_runs_one_experiment(tmp_path, exact_dataset_ab):
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[1] / "experiments" / "exp_6_3_1.py"
    out = tmp_path / "r"
    proc = subprocess.run([sys.executable, str(script), str(exact_dataset_ab), "--out", str(out), "-q",
                           "--no-figures", "-t", "T2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "table_6_1" in proc.stdout and "BB " in proc.stdout            # the headline numbers
    assert "tB vs BB" in (out / "table_6_1.md").read_text()
    man = json.loads((out / "manifest.json").read_text())
    assert list(man["experiments"]) == ["6.3.1"]


def test_unusable_texture_is_left_out_not_fatal(tmp_path, exact_dataset_ab):
    """A texture whose B photometric set is black: CPS reconstructs nothing, registration
    cannot work, and the experiments leave the texture out with the reason."""
    root = tmp_path / "dark"
    shutil.copytree(exact_dataset_ab, root)
    man = io.read_json(root / "manifest.json")
    for r in man["files"]:
        if r["texture"] == "T2" and r["distance"] == "B" and "photometric" in r["roles"]:
            io.write_exr(root / r["path"], {"RGB": np.zeros((48, 48, 3))})
            r["sha256"] = io.sha256_file(root / r["path"])
    io.write_json(root / "manifest.json", man)
    res = ev.run(datasets.load(root), ids=["6.3.2", "6.3.3"], config={"figure_textures": []})
    for eid in ("6.3.2", "6.3.3"):
        assert res[eid].status == "ran"
        assert any("texture T2 left out" in m for m in res[eid].skipped), res[eid].skipped
    t = ev.collect_tables(res)["table_6_1"].frame
    assert np.isnan(_row(t, approach="tB vs imaAB")["directional_avg"])
    assert np.isfinite(_row(t, approach="tB vs imaAB")["isotropic_avg"])


def test_cached_via_surface_equals_predict(exact_dataset):
    from pbrtex import predict

    ctx = ev.Context(dataset=datasets.load(exact_dataset), config=ev.make_config({"predict": {"psf": 0.7}}))
    L = ctx.light("T3", "B", 55.0, 60.0)
    want = predict.via_surface(ctx.cps("T3", "A"), L, 1.5, psf=0.7)
    got = pr.surface_image(pr.surface_prediction(ctx, "T3", "A", "B"), L, ctx.config["predict"])
    np.testing.assert_array_equal(got, want)


# ------------------------------------------------------ shadow detection (truth.cps)

def test_truth_cps_shadow_rows_on_exact_fixture(exact):
    """No shadows in the exact fixture: nothing shadowed, nothing rejected, ratios over no pixel NaN."""
    _, _, tables = exact
    c = tables["table_truth_cps"].frame
    for d in ("A", "B", "C"):
        for m in ("shadowed_fraction", "multi_shadowed_fraction", "rejected_fraction", "invalid_fraction"):
            assert _row(c, distance=d, measure=m)["overall_avg"] == 0.0, (d, m)
        for m in ("shadow_recall", "shadow_recall_strong", "shadow_precision", "culprit_accuracy"):
            assert np.isnan(_row(c, distance=d, measure=m)["overall_avg"]), (d, m)
    detail = tables["table_truth_cps_detail"].frame
    assert set(pr.SHADOW_DETECTION_MEASURES) <= set(detail.columns)


def test_shadow_detection_hand_worked():
    K, H, W = 4, 2, 3
    lit = np.ones((K, H, W))
    lit[1, 0, 0] = 0.0                       # fully shadowed for light 1
    lit[2, 0, 1], lit[3, 0, 1] = 0.5, 0.8    # two lights, light 2 the darker
    lit[0, 0, 2] = 0.9                       # weakly shadowed
    code = np.array([[11, 33, 0],            # dark image 1 (right), residual-shadow image 3 (wrong), missed
                     [50, 0, 0]])            # a false alarm (two images flagged)
    valid = code < 50
    got = pr.shadow_detection(code, valid, lit)
    want = {"shadowed_fraction": 3 / 6, "multi_shadowed_fraction": 1 / 6, "rejected_fraction": 3 / 6,
            "invalid_fraction": 1 / 6, "shadow_recall": 2 / 3, "shadow_recall_strong": 1.0,
            "shadow_precision": 2 / 3, "culprit_accuracy": 1 / 2}
    assert list(got) == list(pr.SHADOW_DETECTION_MEASURES)
    for k, v in want.items():
        assert got[k] == pytest.approx(v), k
    # without lit maps only the CPS-side fractions are known
    none = pr.shadow_detection(code, valid, None)
    assert none["rejected_fraction"] == 0.5 and none["invalid_fraction"] == pytest.approx(1 / 6)
    assert np.isnan(none["shadowed_fraction"]) and np.isnan(none["shadow_recall"])
    # ties: two lights equally dark, either rejected image is a right culprit
    lit2 = np.ones((K, 1, 2))
    lit2[0], lit2[2] = 0.0, 0.0
    assert pr.shadow_detection(np.array([[10, 12]]), np.ones((1, 2), bool), lit2)["culprit_accuracy"] == 1.0
    with pytest.raises(ValueError, match="lit"):
        pr.shadow_detection(code, valid, np.ones((K, 3, 2)))


def test_truth_cps_highlight_rows(tmp_path, exact_dataset, monkeypatch):
    """A white specular excess painted into one photometric image of the exact fixture where the true
    normal is within 15° of the half-vector of its light and the view (a highlight), with its specular
    share served as the ``specular`` truth map (standing in for the renderer's truth/specular_* files):
    truth.cps reports the highlight rows next to the shadow rows.  robust (noiseless) rejects image 0 as a
    highlight at every painted pixel and recovers the normals as exactly as on the unpainted fixture;
    barsky_petrou, which prefers a shadow without colour evidence, does not."""
    root = tmp_path / "specular"
    shutil.copytree(exact_dataset, root)
    man = io.read_json(root / "manifest.json")
    ds0 = datasets.load(root)
    light0 = ds0.light("T1", "A", 0.0, 55.0)
    half = (light0 + [0.0, 0.0, 1.0]) / np.linalg.norm(light0 + [0.0, 0.0, 1.0])
    sq = np.degrees(np.arccos(np.clip(ds0.truth("T1", "A", "normal") @ half, -1, 1))) < 15.0
    assert 30 < sq.sum() < 48 ** 2 / 2
    shares = {}
    for r in man["files"]:
        if r["texture"] == "T1" and r["distance"] == "A" and r["kind"] == "image" and r.get("tilt_deg") == 0.0 \
                and "photometric" in r.get("roles", []):
            img = io.read_exr(root / r["path"])
            share = np.zeros(img.shape[:2], np.float32)
            grey = img[sq].mean(axis=-1)
            img[sq] += 0.1
            share[sq] = 0.1 / (grey + 0.1)
            io.write_exr(root / r["path"], {"RGB": img})
            r["sha256"] = io.sha256_file(root / r["path"])
            shares[(r["elevation_deg"], r["tilt_deg"])] = share
    assert shares
    io.write_json(root / "manifest.json", man)
    real = datasets.Dataset.truth

    def truth(self, texture, distance, name, tilt_deg=None, elevation_deg=None):
        if name != "specular":
            return real(self, texture, distance, name, tilt_deg=tilt_deg, elevation_deg=elevation_deg)
        shape = real(self, texture, distance, "height").shape
        return shares.get((elevation_deg, tilt_deg), np.zeros(shape, np.float32)) \
            if (texture, distance) == ("T1", "A") else np.zeros(shape, np.float32)

    monkeypatch.setattr(datasets.Dataset, "truth", truth)
    rows = {}
    for method in ("barsky_petrou", "robust"):
        res = ev.run(datasets.load(root), ids=["truth.cps"], textures=["T1"],
                     config={"cps": {"method": method, **({"noise": None} if method == "robust" else {})}})
        rows[method] = _row(ev.collect_tables(res)["table_truth_cps_detail"].frame, texture="T1", distance="A")
    n_sq = int(sq.sum())
    for method, a in rows.items():
        assert a["highlighted_fraction"] == pytest.approx(n_sq / 48 ** 2), method
        assert set(pr.SHADOW_DETECTION_MEASURES) <= set(a.index)
    rob = rows["robust"]
    assert rob["highlight_recall"] == 1.0 and rob["highlight_recall_named"] == 1.0 and rob["highlight_precision"] == 1.0
    assert rob["one_highlight_valid_fraction"] == 1.0
    # no worse than the unpainted fixture's own CPS-vs-truth error (the truth is the normalised mean n̂)
    assert rob["one_highlight_angular_error_deg"] < 0.05
    assert rows["barsky_petrou"]["highlight_recall_named"] < 1.0
    assert rows["barsky_petrou"]["one_highlight_angular_error_deg"] > rob["one_highlight_angular_error_deg"]
    # the rows of the summary table
    assert np.isnan(_row(ev.collect_tables(res)["table_truth_cps"].frame, distance="B",
                         measure="highlight_recall")["overall_avg"])


def test_highlight_detection_hand_worked():
    K, H, W = 4, 2, 3
    share = np.zeros((K, H, W))
    share[0, 0, 0] = 0.3                     # one highlighted image (0)
    share[1, 0, 1] = 0.5                     # one highlighted image (1)
    share[2, 0, 2] = 0.05                    # under the threshold: not a highlight
    share[3, 1, 0], share[0, 1, 0] = 0.2, 0.4  # two highlighted images
    code = np.array([[40, 42, 22],           # right highlight; wrong image named; a false alarm (saturated)
                     [50, 0, 0]])            # the two-highlight pixel flagged un-reconstructable
    valid = code < 50
    n_true = np.zeros((H, W, 3))
    n_true[..., 2] = 1.0
    normal = n_true.copy()
    normal[0, 1] = [np.sin(np.radians(10.0)), 0.0, np.cos(np.radians(10.0))]   # 10° off, 0° at (0, 0)
    got = pr.highlight_detection(code, valid, share, normal=normal, normal_true=n_true)
    assert list(got) == list(pr.HIGHLIGHT_DETECTION_MEASURES)
    want = {"highlighted_fraction": 3 / 6,
            # highlighted pairs: (0,0,0) rejected by name, (1,0,1) used (image 2 rejected instead),
            # (3,1,0) and (0,1,0) not used (pixel invalid)
            "highlight_recall": 3 / 4, "highlight_recall_named": 1 / 4,
            # rejected as a highlight: 40 (right), 42 (image 2 is not highlighted), 22 (not highlighted)
            "highlight_precision": 1 / 3,
            "one_highlight_valid_fraction": 1.0, "one_highlight_angular_error_deg": 5.0}
    for k, v in want.items():
        assert got[k] == pytest.approx(v), k
    # without normals the angle is unknown; without specular truth everything is
    assert np.isnan(pr.highlight_detection(code, valid, share)["one_highlight_angular_error_deg"])
    assert all(np.isnan(v) for v in pr.highlight_detection(code, valid, None).values())
    # a higher threshold drops the 0.2 pair: the pixel has one highlighted image, and it is invalid
    hi = pr.highlight_detection(code, valid, share, threshold=0.25)
    assert hi["highlight_recall"] == pytest.approx(2 / 3) and hi["one_highlight_valid_fraction"] == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="share"):
        pr.highlight_detection(code, valid, np.zeros((K, 3, 2)))
    with pytest.raises(ValueError, match="threshold"):
        pr.highlight_detection(code, valid, share, threshold=1.0)


def test_truth_cps_finds_a_painted_shadow(tmp_path, exact_dataset):
    """A square made black in one photometric image and marked unlit in its lit map is found
    exactly: CPS rejects that image there (dark flag), so recall, precision and culprit are 1."""
    root = tmp_path / "shadow"
    shutil.copytree(exact_dataset, root)
    man = io.read_json(root / "manifest.json")
    sq = (slice(10, 20), slice(5, 17))
    for r in man["files"]:
        if r["texture"] != "T1" or r["distance"] != "A" or r.get("tilt_deg") != 90.0:
            continue
        if r["kind"] == "image":
            img = io.read_exr(root / r["path"])
            img[sq] = 0.0
            io.write_exr(root / r["path"], {"RGB": img})
        elif r.get("name") == "lit":
            lit = io.read_exr(root / r["path"], "Y")
            lit[sq] = 0.0
            io.write_exr(root / r["path"], {"Y": lit})
        r["sha256"] = io.sha256_file(root / r["path"])
    io.write_json(root / "manifest.json", man)
    res = ev.run(datasets.load(root), ids=["truth.cps"], textures=["T1"])
    d = ev.collect_tables(res)["table_truth_cps_detail"].frame
    a = _row(d, texture="T1", distance="A")
    assert a["shadowed_fraction"] == pytest.approx(120 / 48 ** 2)
    assert a["rejected_fraction"] == pytest.approx(120 / 48 ** 2)
    assert a["multi_shadowed_fraction"] == 0.0 and a["invalid_fraction"] == 0.0
    for m in ("shadow_recall", "shadow_recall_strong", "shadow_precision", "culprit_accuracy"):
        assert a[m] == 1.0, m
    assert _row(d, texture="T1", distance="B")["shadowed_fraction"] == 0.0


# ------------------------------------------------------ exact truth (rho_normal) vs older datasets
def test_ideal_rows_use_rho_normal_and_are_exact(tmp_path):
    from conftest import make_exact_dataset

    ds = datasets.load(make_exact_dataset(tmp_path / "ds", groups={"T1": "isotropic"}, rho_normal=True))
    assert ds.truth_error is not None and ds.truth_note() is None
    assert ds.truth("T1", "B", "rho_normal").shape == (48, 48, 3, 3)
    res = ev.run(ds, ["6.3.2", "truth.cps"], config={"figure_textures": []})
    tables = ev.collect_tables(res)
    s = tables["table_6_1_split"]
    # the images are L·B exactly (no shadow): the ideal model with the true B is exact
    assert _row(s.frame, approach="tB vs idealB")["overall_avg"] < 1e-8
    assert "rho_normal" in s.caption and "lower bound" in s.caption and "not a lower bound" not in s.caption
    c = tables["table_truth_cps"].frame
    assert _row(c, distance="B", measure="angular_error_rho_deg")["overall_avg"] < 1e-3
    assert _row(c, distance="B", measure="b_rel_error")["overall_avg"] < 1e-5
    assert not any("rho_normal" in m for r in res.values() for m in r.skipped)


def test_dataset_without_exact_truth_is_reported_and_still_evaluates(exact):
    ds, results, tables = exact
    assert ds.truth_error is None and "truth_error" in ds.truth_note()
    s = tables["table_6_1_split"]
    assert "not a lower bound" in s.caption
    assert _row(s.frame, approach="tB vs idealB")["overall_avg"] > 1e-6   # foreshortening: the old model is not exact
    c = tables["table_truth_cps"].frame
    assert np.isnan(_row(c, distance="B", measure="angular_error_rho_deg")["overall_avg"])
    msgs = []
    ev.run(ds, ["6.3.2"], config={"figure_textures": []}, logger=msgs.append)
    assert any("truth_error" in m for m in msgs) and any("no rho_normal" in m for m in msgs)


# ------------------------------------------------------- CPS descriptor, names checked up front

def _with_saturation_mask(src: Path, dst: Path) -> tuple[str, float, np.ndarray]:
    """A copy of ``src`` whose first photometric image of T1 at A records a saturation mask (import-style)."""
    shutil.copytree(src, dst)
    man = json.loads((dst / "manifest.json").read_text())
    rec = next(r for r in man["files"] if r["kind"] == "image" and r["texture"] == "T1" and r["distance"] == "A"
               and "photometric" in r["roles"])
    size = datasets.load(src).image("T1", "A", rec["tilt_deg"]).shape[:2]
    mask = np.zeros(size, bool)
    mask[3, 5] = mask[10, 2] = True
    rel = datasets.mask_relpath("T1", "A", "saturated", np.radians(rec["elevation_deg"]), np.radians(rec["tilt_deg"]))
    io.write_exr(dst / rel, {"Y": mask.astype(np.float32)})
    rec["saturated_pixels"] = int(mask.sum())
    man["files"].append({"path": rel, "kind": "mask", "name": "saturated", "texture": "T1", "distance": "A",
                         "elevation_deg": rec["elevation_deg"], "tilt_deg": rec["tilt_deg"],
                         "sha256": io.sha256_file(dst / rel)})
    (dst / "manifest.json").write_text(json.dumps(man))
    return rec["tilt_deg"], rec["elevation_deg"], mask


@pytest.mark.parametrize("method, passed", [("robust", True), ("barsky_petrou", True), ("least_squares", False)])
def test_cps_gets_recorded_saturation_masks_by_its_descriptor(exact_dataset, tmp_path, monkeypatch, method, passed):
    """Context.cps asks the method's registry entry (uses_saturation_mask): robust, like barsky_petrou, is
    given the masks recorded on import and its own threshold is off; least_squares never sees them."""
    from pbrtex import cps, registry

    tilt, _, mask = _with_saturation_mask(exact_dataset, tmp_path / "ds")
    assert registry.CPS_METHODS.get(method).uses_saturation_mask is passed
    seen = {}
    real = cps.solve

    def spy(images, lights, **kw):
        seen.update(kw)
        return real(images, lights, **kw)

    monkeypatch.setattr(cps, "solve", spy)
    ds = datasets.load(tmp_path / "ds")
    ctx = ev.Context(dataset=ds, config=ev.make_config({"cps": {"method": method}}))
    ctx.cps("T1", "A")
    assert seen["method"] == method
    if not passed:
        assert seen["saturated_mask"] is None and "saturated" not in seen
        return
    k = [t for _, t in ds.images("T1", "A", "photometric")].index(tilt)
    np.testing.assert_array_equal(seen["saturated_mask"][k], mask)
    assert not np.delete(seen["saturated_mask"], k, axis=0).any()  # the fixture's values are < 1
    assert seen["saturated"] == np.inf


@pytest.mark.parametrize("config, culprit", [
    ({"cps": {"method": "robus"}}, r"config\['cps'\]\['method'\].*'robus'"),
    ({"cps": {"method": "least_squares", "dark": 0.1}}, r"config\['cps'\].*'dark'"),
    ({"predictions": ["ima", "nope"]}, r"config\['predictions'\].*'nope'"),
    ({"recognition": {"features": ["glcx"]}}, r"config\['recognition'\]\['features'\].*'glcx'"),
    ({"recognition": {"features": []}}, r"config\['recognition'\]\['features'\]"),
    ({"recognition": {"feature_options": {"glcm": {"no_such_option": 1}}}}, r"feature_options.*no_such_option"),
])
def test_bad_names_are_errors_before_any_work(config, culprit):
    with pytest.raises(ev.EvaluationError, match=culprit):
        ev.make_config(config)


def test_cli_rejects_an_unknown_cps_method_before_any_texture(exact_dataset, tmp_path):
    from pbrtex.cli import main

    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"cps": {"method": "robus"}}))
    r = CliRunner().invoke(main, ["evaluate", str(exact_dataset), "--out", str(tmp_path / "out"), "--config", str(cfg),
                                  "--quiet"])
    assert r.exit_code == 2
    assert "robus" in r.output and "left out" not in r.output
    assert not (tmp_path / "out").exists()


def test_cli_prints_headline_numbers_not_every_table(exact_dataset, tmp_path):
    from pbrtex.cli import main
    from pbrtex.registry import loaded_plugins as registry_plugins

    r = CliRunner().invoke(main, ["evaluate", str(exact_dataset), "--out", str(tmp_path / "out"), "-e", "6.3.2",
                                  "--quiet", "--no-figures", "--no-verify", "--workers", "1"])
    assert r.exit_code == 0, r.output
    frame = __import__("pandas").read_csv(tmp_path / "out" / "table_6_1.csv")
    ima = float(frame.loc[frame["approach"] == "tB vs imaAB", "overall_avg"].iloc[0])
    assert f"imaAB {ima:.4g}" in r.output
    assert "table_6_1_split" not in r.output and len(r.output.splitlines()) < 10
    man = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert man["plugins"] == registry_plugins() and [p["name"] for p in man["predictions"]][:3] == ["ima", "sur", "ren"]
    rv = CliRunner().invoke(main, ["evaluate", str(exact_dataset), "--out", str(tmp_path / "out"), "-e", "6.3.2",
                                   "--quiet", "--no-figures", "--no-verify", "--force", "--verbose", "--workers", "1"])
    assert "table_6_1_split" in rv.output


def test_lazy_figure_png_is_read_back_from_the_cache(tmp_path):
    """A figure's PNG is the figure's own savefig bytes; a second figure showing the same data (a copy of
    the table) is read from the cache without being drawn; other data or another resolution is drawn."""
    import io as _io

    import pandas as pd

    from pbrtex import cache as C
    from pbrtex.evaluation import figures as F

    calls = []

    def counted(*a, **k):
        calls.append(1)
        return F.tilt_figure(*a, **k)

    frame = pd.DataFrame({"tilt_deg": [0.0, 90.0, 180.0], "comparison": ["tB vs BB"] * 3, "mse": [1.0, 2.0, 1.5]})
    buf = _io.BytesIO()
    F.tilt_figure("T1", frame).savefig(buf, format="png", dpi=40)
    store = C.Cache(tmp_path / "c")
    first = F.png(F.lazy(counted, "T1", frame), 40, store)
    assert first == buf.getvalue() and calls == [1]
    assert F.png(F.lazy(counted, "T1", frame.copy()), 40, store) == first and calls == [1]
    assert store.stage_stats()["figure"]["hits"] == 1
    other = frame.assign(mse=[1.0, 2.0, 1.25])
    assert F.png(F.lazy(counted, "T1", other), 40, store) != first and calls == [1, 1]
    F.png(F.lazy(counted, "T1", frame), 41, store)
    F.png(F.lazy(counted, "T2", frame), 40, store)
    assert calls == [1, 1, 1, 1]
    assert F.png(F.lazy(counted, "T1", frame), 40, None) == first and len(calls) == 5  # no store: drawn
    lz = F.lazy(counted, "T1", frame)
    assert lz.axes[0].get_title() == "T1"  # the drawn figure's attributes


def test_markdown_is_read_back_for_the_same_content_only(tmp_path):
    """A table's Markdown through a store is the text formatted without one; a table of the same
    name, caption, notes and values (a copy) is read back; a value changed below the printed digits,
    an int column that was float, a note or another digit count is formatted anew."""
    import pandas as pd

    from pbrtex import cache as C
    from pbrtex.evaluation import tables as tb

    frame = pd.DataFrame({"texture": ["T1", "T2"], "mse": [0.123456, 2.5], "n": [3, 4]})
    table = tb.Table("table_x", frame, caption="c", notes=["n1"])
    store = C.Cache(tmp_path / "c")
    plain = tb.to_markdown(table)
    assert tb.to_markdown(table, store=store) == plain
    assert tb.to_markdown(tb.Table("table_x", frame.copy(), caption="c", notes=["n1"]), store=store) == plain
    assert store.stage_stats()["markdown"] == {**store.stage_stats()["markdown"], "hits": 1, "misses": 1}
    tiny = frame.assign(mse=[0.1234561, 2.5])  # prints the same at 4 digits: a new entry all the same
    assert tb.to_markdown(tb.Table("table_x", tiny, caption="c", notes=["n1"]), store=store) == plain
    as_float = frame.assign(n=[3.0, 4.0])
    assert tb.to_markdown(tb.Table("table_x", as_float, caption="c", notes=["n1"]), store=store) == \
        tb.to_markdown(tb.Table("table_x", as_float, caption="c", notes=["n1"]))
    tb.to_markdown(tb.Table("table_x", frame, caption="c", notes=["n2"]), store=store)
    six = tb.to_markdown(table, digits=6, store=store)
    assert six == tb.to_markdown(table, digits=6) and six != plain
    assert store.stage_stats()["markdown"]["hits"] == 1 and store.stage_stats()["markdown"]["misses"] == 5
