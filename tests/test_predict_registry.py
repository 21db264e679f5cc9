"""Registered prediction methods in the evaluation's tables (pbrtex.registry.PREDICTIONS,
pbrtex.evaluation.methods).

A method registered from this test module, exactly as a plug-in registers one, must add its rows
to Tables 6.1 and 6.4 (and their split and detail) and its columns to Tables 6.7 and 6.8, with
values computed here independently; the thesis' rows must not change.

Oracles
    * ``grey``: a constant grey image of radiance ``g``.  Its per-image error against a test image is
      computed here from the CIE formulas (linear sRGB → XYZ with the IEC 61966-2-1 matrix, D65
      white, CIE 1976 L*u*v*), not with pbrtex.metrics; the matrix differs from colour-science's
      (which pbrtex uses) in the 4th digit, so the MSE agrees to ~1e-3 relative.
    * ``direct2``: :func:`pbrtex.predict.direct` registered under another name.  The recognition's
      model-based case of Table 6.8 is the direct prediction reached by another code path (the
      protocol's own ``direct`` source), so with every sub-image drawn (no seeded draw) its
      columns must equal ``model_texture`` and ``model_illuminant`` exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import datasets, predict, registry
from pbrtex import evaluation as ev
from pbrtex.evaluation import methods

GREY = 0.3
IDS = ["6.3.2", "6.3.4"]
BASE = {"render_prediction": False, "figure_textures": []}

# IEC 61966-2-1 (sRGB) linear RGB -> XYZ, D65; the D65 white of the CIE 1931 observer.
M_XYZ = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
WHITE = np.array([0.95047, 1.0, 1.08883])


def luv(rgb: np.ndarray, white_radiance: float) -> np.ndarray:
    """CIE 1976 L*u*v* of linear sRGB radiance, Y = 1 at ``white_radiance``."""
    xyz = (np.asarray(rgb, np.float64) / white_radiance) @ M_XYZ.T
    X, Y, Z = np.moveaxis(xyz, -1, 0)
    yr = Y / WHITE[1]
    L = np.where(yr > (6 / 29) ** 3, 116 * np.cbrt(yr) - 16, (29 / 3) ** 3 * yr)
    d = X + 15 * Y + 3 * Z
    dn = WHITE[0] + 15 * WHITE[1] + 3 * WHITE[2]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(d > 0, 4 * X / d, 0.0) - 4 * WHITE[0] / dn
        v = np.where(d > 0, 9 * Y / d, 0.0) - 9 * WHITE[1] / dn
    return np.stack([L, 13 * L * u, 13 * L * v], axis=-1)


def _grey(result, light, ratio, view, *, seed):
    h, w = result.shape
    return np.full((int(h // ratio), int(w // ratio), 3), GREY)


def _direct2(result, light, ratio, view, *, seed, **options):
    return predict.direct(result, light, ratio, **options)


@pytest.fixture(scope="module")
def toy():
    """The two toy methods registered for this module's tests (and removed after)."""
    registry.register_prediction("grey", _grey, description="a constant grey image (test)", replace=True)
    registry.register_prediction("direct2", _direct2, options=("psf", "min_coverage", "method"),
                                 description="the direct prediction again (test)", replace=True)
    yield
    registry.PREDICTIONS.unregister("grey")
    registry.PREDICTIONS.unregister("direct2")


@pytest.fixture(scope="module")
def image_tables(exact_dataset, toy):
    ds = datasets.load(exact_dataset)
    with_toys = ev.collect_tables(ev.run(ds, IDS, config=BASE))
    thesis = ev.collect_tables(ev.run(ds, IDS, config={**BASE, "predictions": ["ima", "sur", "ren"]}))
    return ds, with_toys, thesis


def _rows(table):
    return list(table.frame["approach"])


def test_registered_method_adds_rows_to_tables_6_1_and_6_4(image_tables):
    _, t, thesis = image_tables
    assert _rows(t["table_6_1"]) == ["tB vs BB", "tB vs imaAB", "tB vs surAB", "tB vs greyAB", "tB vs direct2AB"]
    assert _rows(t["table_6_4"]) == ["tC vs CC", "tC vs AC", "tC vs BC", "tC vs greyAC", "tC vs greyBC",
                                     "tC vs direct2AC", "tC vs direct2BC"]
    split = set(zip(t["table_6_1_split"].frame["approach"], t["table_6_1_split"].frame["region"]))
    assert {("tB vs greyAB", "A view"), ("BB vs greyAB", "A view")} <= split
    split4 = set(zip(t["table_6_4_split"].frame["approach"], t["table_6_4_split"].frame["region"]))
    assert {("tC vs greyAC", "A view"), ("CC vs greyBC", "B view")} <= split4
    assert "registered prediction 'grey'" in t["table_6_1"].caption
    # the thesis' rows are the same numbers with or without the registered methods
    for name in ("table_6_1", "table_6_4", "table_6_1_split", "table_6_4_split"):
        a, b = t[name].frame, thesis[name].frame
        keep = a.loc[a["approach"].isin(set(b["approach"]))].reset_index(drop=True)
        assert keep.equals(b), name


def test_direct2_equals_ima_exactly(image_tables):
    _, t, _ = image_tables
    d = t["table_6_1_detail"].frame
    ima = d.loc[d["comparison"] == "tB vs imaAB", ["texture", "tilt_deg", "mse"]].reset_index(drop=True)
    dup = d.loc[d["comparison"] == "tB vs direct2AB", ["texture", "tilt_deg", "mse"]].reset_index(drop=True)
    assert len(ima) > 0 and ima.equals(dup)


def test_grey_rows_match_the_cie_formula(image_tables):
    ds, t, _ = image_tables
    w = ev.Context(dataset=ds, config=ev.make_config(BASE)).white_radiance
    reg = t["registration"].frame
    detail = t["table_6_1_detail"].frame
    rows = detail.loc[detail["comparison"] == "tB vs greyAB"]
    assert len(rows) == len(ds.textures) * len(ds.images(ds.textures[0], "B", "test"))
    for _, r in rows.iterrows():
        g = reg.loc[(reg["texture"] == r["texture"]) & (reg["near"] == "A") & (reg["far"] == "B")].iloc[0]
        test = np.asarray(ds.image(r["texture"], "B", r["tilt_deg"]), np.float64)
        crop = test[g["drow"]:g["drow"] + g["height"], g["dcol"]:g["dcol"] + g["width"]]
        d2 = np.sum((luv(crop, w) - luv(np.full(crop.shape, GREY), w)) ** 2, axis=-1)
        assert r["n_pixels"] == crop.shape[0] * crop.shape[1]
        assert r["mse"] == pytest.approx(float(np.mean(d2)), rel=2e-3)


def test_summary_row_is_the_mean_of_the_detail_rows(image_tables):
    _, t, _ = image_tables
    detail = t["table_6_4_detail"].frame
    row = t["table_6_4"].frame.set_index("approach").loc["tC vs greyBC"]
    assert row["overall_avg"] == pytest.approx(detail.loc[detail["comparison"] == "tC vs greyBC", "mse"].mean(),
                                               rel=1e-12)


def test_config_selects_predictions_and_rejects_unknown_ones(toy):
    cfg = ev.make_config({"predictions": ["grey", "ima"]})
    assert cfg["predictions"] == ["grey", "ima"]
    ctx = ev.Context(dataset=None, config=cfg, textures=["x"], experiments=("6.3.2",))  # no data needed
    assert methods.selected(ctx) == ["ima", "grey"]  # registration order
    with pytest.raises(ev.EvaluationError, match=r"config\['predictions'\].*'gery'.*registered: .*grey"):
        ev.make_config({"predictions": ["gery"]})
    with pytest.raises(ev.EvaluationError, match="predictions"):
        ev.make_config({"predictions": "grey"})


def test_entry_labels_give_the_thesis_names():
    ima, sur, ren = (registry.PREDICTIONS.get(n) for n in ("ima", "sur", "ren"))
    assert (ima.stem, ima.stem_in("table_6_4"), ima.stem_in("table_6_5"), ima.stem_in("recognition")) == \
        ("ima", "", None, None)
    assert (sur.stem_in("table_6_4"), sur.stem_in("table_6_5")) == (None, "")
    assert ren.stem_in("recognition") == "render"
    with pytest.raises(registry.RegistryError, match="labels"):
        registry.PredictionMethod("bad", _grey, labels={"table_9": ""})


def test_recognition_columns_of_a_registered_method(tmp_path_factory, toy):
    from test_recognition import CFG, write_rec_dataset

    ds = datasets.load(write_rec_dataset(tmp_path_factory.mktemp("rec_reg") / "ds"))
    # every sub-image of the grid drawn for training: no seeded draw, so the sources' tags do not matter
    cfg = {**CFG, "recognition": {**CFG["recognition"], "training_subimages": 9}, "figure_textures": [],
           "predictions": ["ima", "direct2"]}
    t = ev.collect_tables(ev.run(ds, ["6.4.1", "6.4.3"], config=cfg))
    t7, t8 = t["table_6_7"].frame, t["table_6_8"].frame
    for f in (t7, t8):
        assert list(f.columns)[7:9] == ["direct2_texture", "direct2_illuminant"]  # after the thesis' 7 (then issue 21's)
        assert f[["direct2_texture", "direct2_illuminant"]].apply(lambda c: c.between(0, 100)).all().all()
    # Table 6.8's model case is the direct prediction from A: the registered copy gives the same rates
    assert t8["direct2_texture"].tolist() == t8["model_texture"].tolist()
    assert t8["direct2_illuminant"].tolist() == t8["model_illuminant"].tolist()
    assert any(n.startswith("direct2: the same protocol as model") for n in t["table_6_8"].notes)


def test_a_method_registered_off_by_default_runs_only_when_named(exact_dataset):
    """``default=False`` (e.g. the built-in ``shadowfit``): no rows unless ``config['predictions']`` names it."""
    registry.register_prediction("grey_off", _grey, description="grey, off by default (test)", default=False,
                                 replace=True)
    try:
        ds = datasets.load(exact_dataset)
        plain = ev.collect_tables(ev.run(ds, ["6.3.2"], config=BASE))
        named = ev.collect_tables(ev.run(ds, ["6.3.2"], config={**BASE, "predictions": ["ima", "grey_off"]}))
        assert "tB vs grey_offAB" not in _rows(plain["table_6_1"])
        assert _rows(named["table_6_1"]) == ["tB vs BB", "tB vs imaAB", "tB vs grey_offAB"]
        assert not registry.PREDICTIONS.get("shadowfit").default
    finally:
        registry.PREDICTIONS.unregister("grey_off")
