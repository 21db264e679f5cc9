"""Shape errors of the prediction experiments: thesis §6.3.3, 6.3.5 (Tables 6.2, 6.3, 6.5, 6.6 and
their detail tables, Figs. 6.8 and the PDFs at C).

PDF, per-pixel and AASR errors of the predicted far surface against the far CPS on the registered
region, over the pixels valid in both; statistics over textures: mean and population std.
"""

from __future__ import annotations

from typing import Any, Callable

import pandas as pd

from ... import metrics, predict
from ...conventions import aasr
from .. import figures as _fig
from .. import methods
from ..context import Context
from ..experiments import Experiment, Figure, Result
from ..tables import Table, group_summary
from .common import figure_tilt, has_image, light_from_angles, over_textures, pairs_for
from .registration import registration, registration_table

__all__ = ["SHAPE_COLUMNS", "shape_records", "EXP_6_3_3", "EXP_6_3_5"]

#: Columns of the per-texture shape tables (``table_6_2_detail``, ``table_6_5_detail``).
SHAPE_COLUMNS = ["texture", "group", "prediction", "near", "far", "pdf_mse_p", "pdf_mse_q",
                 "pixel_mse_p", "pixel_mse_q", "aasr_prediction", "aasr_reference", "aasr_abs_diff",
                 "n_pixels", "pdf_outside_p_prediction", "pdf_outside_q_prediction",
                 "pdf_outside_p_reference", "pdf_outside_q_reference"]


def shape_records(ctx: Context, texture: str, near: str, far: str, method: str, name: str) -> dict[str, Any]:
    """Shape errors of one prediction (the far surface of the registered prediction ``method``,
    :func:`pbrtex.evaluation.methods.shape`: for ``"ima"`` and ``"ren"`` CPS of their predictions, for
    ``"sur"`` the surface prediction) against the far CPS on the registered region, over the
    pixels valid in both, labelled ``name`` (cached)."""
    return ctx.memo(("shape", texture, near, far, method, name),
                    lambda: _shape_record(ctx, texture, near, far, method, name))


def _shape_record(ctx: Context, texture: str, near: str, far: str, method: str, name: str) -> dict[str, Any]:
    reg = registration(ctx, texture, near, far)
    far_res = ctx.cps(texture, far)
    fp, fq, fv = reg.crop(far_res.p), reg.crop(far_res.q), reg.crop(far_res.valid)
    p, q, v = methods.shape(ctx, method, texture, near, far)
    use = v & fv
    bins, rng = int(ctx.config["pdf_bins"]), tuple(ctx.config["pdf_range"])
    se = metrics.shape_errors(p, q, fp, fq, use, bins=bins, range=rng)
    a_pred, a_ref = aasr(p, q, use), aasr(fp, fq, use)
    return {"texture": texture, "group": ctx.group(texture), "prediction": name, "near": near, "far": far,
            "pdf_mse_p": se["pdf_mse_p"], "pdf_mse_q": se["pdf_mse_q"], "pixel_mse_p": se["pixel_mse_p"],
            "pixel_mse_q": se["pixel_mse_q"], "aasr_prediction": a_pred, "aasr_reference": a_ref,
            "aasr_abs_diff": abs(a_pred - a_ref), "n_pixels": se["n"],
            **{f"pdf_outside_{c}_{who}": se[f"outside_{c}_{ab}"]
               for who, ab in (("prediction", "a"), ("reference", "b")) for c in ("p", "q")}}


#: Rows of the shape tables: (measure label, record column without the ``_p``/``_q`` part, suffix).
#: The last two: the fraction of pixels outside the PDF range, which the PDFs leave out.
_SHAPE_MEASURES = (("PDF error", "pdf_mse", ""), ("pixel error", "pixel_mse", ""),
                   ("PDF outside range, prediction", "pdf_outside", "_prediction"),
                   ("PDF outside range, reference", "pdf_outside", "_reference"))


def _shape_table(name: str, recs: list[dict[str, Any]], predictions: list[str], caption: str) -> Table:
    long = pd.DataFrame(recs, columns=SHAPE_COLUMNS)
    parts = []
    for label, col, suffix in _SHAPE_MEASURES:
        for c in ("p", "q"):
            parts.append(pd.DataFrame({"measure": label, "prediction": long["prediction"], "component": c,
                                       "group": long["group"], "value": long[f"{col}_{c}{suffix}"]}))
    melted = pd.concat(parts, ignore_index=True)
    order = [(label, pr, c) for label, *_ in _SHAPE_MEASURES for c in ("p", "q") for pr in predictions]
    frame = group_summary(melted, "value", ["measure", "prediction", "component"], order=order)
    return Table(name, frame, caption=caption, key=("measure", "prediction", "component"))


def _aasr_table(name: str, recs: list[dict[str, Any]], predictions: list[str], caption: str) -> Table:
    long = pd.DataFrame(recs, columns=SHAPE_COLUMNS)
    frame = group_summary(long, "aasr_abs_diff", ["prediction"], order=[(p,) for p in predictions])
    return Table(name, frame, caption=caption, key=("prediction",))


_SHAPE_CAPTION = ("Per texture, over the registered region and the pixels valid in both: MSE between the "
                  "{bins}-bin PDFs of p (q) on [{lo:g}, {hi:g}] (probability per bin) and mean squared per-pixel "
                  "difference of p (q); then mean and population std over textures by group. 'PDF outside "
                  "range': the fraction of those pixels whose p (q) lies outside [{lo:g}, {hi:g}] in the "
                  "prediction (reference), the mass the PDFs leave out.")
_AASR_CAPTION = ("|AASR(prediction) − AASR(reference)| per texture over the pixels valid in both "
                 "(AASR = mean(|p| + |q|)/2), then mean and population std over textures. The thesis calls this "
                 "the 'average MSE of the AASR parameter'; its magnitudes match an absolute difference.")


def _shape_captions(ctx: Context) -> tuple[str, str]:
    lo, hi = ctx.config["pdf_range"]
    return _SHAPE_CAPTION.format(bins=int(ctx.config["pdf_bins"]), lo=lo, hi=hi), _AASR_CAPTION


def _shape_experiment(ctx: Context, exp: Experiment, desc: str, specs: list[tuple[str, str, str, str]],
                      tables: tuple[str, str], ref: str, figure_stem: str) -> Result:
    """Shape experiment (6.3.3 / 6.3.5): PDF, per-pixel and AASR errors of predictions against the far CPS.

    ``specs`` lists ``(near, far, method, label)`` per prediction; ``tables`` names the shape and AASR
    tables (the shape table's ``_detail`` companion is added).
    """
    ts, vals, skipped = over_textures(
        ctx, exp.id, ctx.textures_for(exp.requires), desc,
        lambda t: [shape_records(ctx, t, n, f, m, label) for n, f, m, label in specs])
    recs = [r for v in vals for r in v]
    shape_cap, aasr_cap = _shape_captions(ctx)
    preds = [label for *_, label in specs]
    shape_name, aasr_name = tables
    res = Result(skipped=skipped, tables=[
        _shape_table(shape_name, recs, preds, shape_cap + ref),
        _aasr_table(aasr_name, recs, preds, aasr_cap + ref),
        Table(f"{shape_name}_detail", pd.DataFrame(recs, columns=SHAPE_COLUMNS), caption="Per texture: " + shape_cap + ref,
              key=("texture", "prediction")),
        registration_table(ctx, pairs_for(ctx, ts, sorted({(n, f) for n, f, _, _ in specs}))),
    ])
    far = specs[0][1]
    res.figures += _pdf_figures(ctx, ctx.figure_textures(ts), specs[0][0], far, [(m, label) for _, _, m, label in specs],
                                figure_stem, nears={label: n for n, _, _, label in specs})
    return res


def _shape_specs(ctx: Context, eid: str) -> list[tuple[str, str, str, str]]:
    """The shape experiment's predictions ``(near, far, method, label)``: every method that runs and predicts a
    shape (6.3.3: from A at B, ``{stem}AB``; 6.3.5: those with Table 6.5 rows, from A and from B at C, the
    thesis' surface prediction as ``AC``, ``BC``)."""
    names = methods.available(ctx, ctx.textures, shapes=True)
    if eid == "6.3.3":
        return [("A", "B", m, f"{methods.entry(m).stem}AB") for m in names]
    return [(n, "C", m, f"{methods.entry(m).stem_in('table_6_5')}{n}C") for m in names
            if methods.entry(m).stem_in("table_6_5") is not None for n in ("A", "B")]


def _run_6_3_3(ctx: Context) -> Result:
    specs = _shape_specs(ctx, "6.3.3")
    ref = (" Reference: CPS at B. imaAB: CPS applied to the direct predictions at B's photometric lights; "
           "surAB: the surface prediction (footprint means of A's p, q); renAB: CPS applied to the rendered "
           "predictions at B's photometric lights." + methods.shape_caption(ctx, dict.fromkeys(m for _, _, m, _ in specs), ("AB",)))
    return _shape_experiment(ctx, EXP_6_3_3, "6.3.3 shape prediction A->B", specs,
                             ("table_6_2", "table_6_3"), ref, "fig_6_8")


def _pdf_figures(ctx: Context, textures: list[str], near: str, far: str, specs: list[tuple[str, str]],
                 stem: str, nears: dict[str, str] | None = None) -> list[Figure]:
    out = []
    bins, rng = int(ctx.config["pdf_bins"]), tuple(ctx.config["pdf_range"])
    for t in textures:
        pdfs = {}
        image = None
        img_title = ""
        masks = []
        maps = []
        for method, label in specs:
            n = (nears or {}).get(label, near)
            reg = registration(ctx, t, n, far)
            far_res = ctx.cps(t, far)
            p, q, v = methods.shape(ctx, method, t, n, far)
            fv = reg.crop(far_res.valid)
            maps.append((label, p, q, v & fv, reg))
        # the far CPS on the region of the first prediction
        label0, _, _, use0, reg0 = maps[0]
        far_res = ctx.cps(t, far)
        pdfs[f"{far} (CPS)"] = (metrics.gradient_pdf(reg0.crop(far_res.p), use0, bins, rng),
                                metrics.gradient_pdf(reg0.crop(far_res.q), use0, bins, rng))
        for label, p, q, use, _ in maps:
            pdfs[label] = (metrics.gradient_pdf(p, use, bins, rng), metrics.gradient_pdf(q, use, bins, rng))
            masks.append(use)
        e, tilt = figure_tilt(ctx, t, far)
        L = ctx.light(t, far, e, tilt) if has_image(ctx, t, far, e, tilt) else light_from_angles(e, tilt)
        n0 = (nears or {}).get(label0, near)
        image = predict.direct(ctx.cps(t, n0), L, ctx.ratio(t, n0, far), **ctx.config["predict"])
        img_title = f"ima{n0}{far}, tilt {tilt:g}°"
        out.append(Figure(f"{stem}_{t}", _fig.lazy(_fig.pdf_figure, f"{t}: gradient PDFs at {far}", image, pdfs, rng,
                                                         ctx.white_radiance, img_title)))
    return out


def _run_6_3_5(ctx: Context) -> Result:
    specs = _shape_specs(ctx, "6.3.5")
    ref = (" Reference: CPS at C. AC, BC: surface predictions from A's and B's CPS (thesis 6.3.5); renAC, renBC: CPS "
           "applied to the rendered predictions at C's photometric lights."
           + methods.shape_caption(ctx, dict.fromkeys(m for _, _, m, _ in specs), ("AC", "BC"), "table_6_5"))
    return _shape_experiment(ctx, EXP_6_3_5, "6.3.5 shape prediction A,B->C", specs,
                             ("table_6_5", "table_6_6"), ref, "fig_pdf_C")


def _prepare_shapes(eid: str) -> Callable[[Context, str], None]:
    def prepare(ctx: Context, texture: str) -> None:
        for n, f, m, label in _shape_specs(ctx, eid):
            shape_records(ctx, texture, n, f, m, label)
    return prepare


EXP_6_3_3 = Experiment("6.3.3", "Accuracy of surface shape prediction (imaAB, surAB vs B)",
                       frozenset({"A", "B"}), _run_6_3_3, "Tables 6.2, 6.3, Fig. 6.8",
                       stages=(("cps", _prepare_shapes("6.3.3")),), shared=methods.decide)
EXP_6_3_5 = Experiment("6.3.5", "Accuracy of surface shape prediction from different distances (AC, BC)",
                       frozenset({"A", "B", "C"}), _run_6_3_5, "Tables 6.5, 6.6",
                       stages=(("cps", _prepare_shapes("6.3.5")),), shared=methods.decide)
