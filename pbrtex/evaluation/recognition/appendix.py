"""The appendix A experiments (thesis A.3, A.4; Tables A.1, A.2), registered as
``A.4.1`` and ``A.4.2``.

8 directional upper-triangle contrasts at d = 1
(:func:`pbrtex.features.directional_contrast`), raw (no standardisation:
all 8 are the same measure).  The thesis has 4 physical patches per texture
and 24 tilts (15° steps); one patch at the 12 model tilts 0°, 30°, …, 330°
is the model, the other 3 at the other 12 tilts are the tests (36 per
texture).  Here the 4 patches are the 2 × 2 disjoint quadrants of the image
at the near distance A (the most pixels per patch); the top-left one is the
model patch.  ``model = "auto"``: the model is captured (thesis) when the
images at A include the model tilts and other test tilts (the thesis-scale
rig, 24 test tilts); otherwise (e.g. the default rig: 12 test tilts, all of
them model tilts) the model is *virtual*: A's CPS relit on the model patch
at model tilts shifted by half their step (15°, 45°, …) so that no test tilt
is a model tilt — noted in the tables.  A.4.1: each texture's tests against
its own model (:func:`pbrtex.classify.predict_tilt`); A.4.2: texture and
tilt together over all models (:func:`pbrtex.classify.classify_texture_and_tilt`),
once with every texture, once with the isotropic ones only.

Group mapping: the thesis' "anisotropic" textures (A.4: "the first 10 were
isotropic, the remaining five anisotropic"; A.5: the method assumes "that
the only anisotropy in the image is induced by the light") are structurally
oriented surfaces: our ``directional`` group.  ``isotropic`` and ``rough``
(very rough *isotropic* packings, thesis §6.2) count as isotropic.
``appendix.anisotropic`` overrides the list (e.g. to add oriented rough
textures such as spaghetti sticks).

Table A.1 (``table_A_1``): the absolute tilt error in degrees (thesis:
"average MSE", but its numbers are degrees: "an average error of 6°"), per
texture the mean over its tests, then mean and **sample** std (ddof = 1)
over the textures of a group — the thesis' 23.84 ± 28.86 overall follows
from its group rows (5.96 ± 1.85 over 10, 59.61 ± 22.57 over 5) only with
ddof = 1.  Table A.2 (``table_A_2``): texture classification in percent;
tilt error mean and sample std over all test patches (misclassified ones
included, tilt from the model of the predicted texture).

Options: ``config["appendix"]``, keys of
:data:`~pbrtex.evaluation.recognition.config.APPENDIX_DEFAULTS`; grey levels,
grey conversion and encoding are those of ``config["recognition"]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ... import classify, features
from ...conventions import tilt_difference, tilt_key_deg
from .. import Context, Experiment, Figure, Result, register
from ..tables import Table
from .config import RecognitionConfig, recognition_config
from .figures import _behaviour_figure, _error_figure, confusion_figure
from .images import _available_tilts, _elevation, _levels, _load, _shape, subimage_grid
from .tables import appendix_classification_table, confusion, tilt_error_table

__all__ = ["AppendixRun", "appendix_run"]


@dataclass
class AppendixRun:
    """Appendix A features.

    ``models[t]``: (tilts_deg ``(M,)``, features ``(M, 8)``) of the model
    patch; ``tests``: one row per test patch image (``texture, group,
    appendix_group, tilt_deg, patch``) with ``features`` ``(n, 8)`` in the
    same order.
    """

    models: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    tests: pd.DataFrame
    test_features: NDArray[np.float64]
    mode: str
    distance: str
    patch_size: int
    notes: list[str]


def _anisotropic(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str]) -> set[str]:
    a = cfg.appendix["anisotropic"]
    if a is None:
        return {t for t in textures if ctx.group(t) == "directional"}
    return {str(x) for x in a}


@dataclass(frozen=True)
class _Plan:
    """What appendix A's per-texture features depend on besides the texture (hashable)."""

    distance: str
    elevation_deg: float
    white: float
    mode: str
    model_tilts_deg: tuple[float, ...]
    anisotropic: tuple[str, ...]
    notes: tuple[str, ...]


def _plan(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str]) -> _Plan:
    """Distance, elevation, white, model mode and tilts for ``textures`` (see the module doc)."""
    app = cfg.appendix
    d = str(app["distance"])
    e = _elevation(ctx, textures, d)
    white = cfg.white if cfg.white is not None else ctx.white_radiance
    aniso = _anisotropic(ctx, cfg, textures)
    model_tilts = app["model_tilts_deg"]
    mk = {tilt_key_deg(x) for x in model_tilts}
    test_avail = {t: _test_tilts(ctx, t, d, e) for t in textures}
    have = {t: _available_tilts(ctx, t, d, e) for t in textures}
    captured_ok = all(mk <= have[t] and any(tilt_key_deg(x) not in mk for x in test_avail[t]) for t in textures)
    mode = app["model"]
    notes = []
    if mode == "captured" and not captured_ok:
        bad = [t for t in textures if not (mk <= have[t] and any(tilt_key_deg(x) not in mk for x in test_avail[t]))]
        raise ValueError(f"appendix A: captured model needs images at {d} at the model tilts "
                         f"{sorted(mk)} and test images at other tilts; {bad[0]} has tilts {sorted(have[bad[0]])}")
    if mode == "auto":
        mode = "captured" if captured_ok else "virtual"
    if mode == "virtual":
        notes.append("model virtual: A's CPS relit on the model patch (the thesis captures it)")
    if mode == "virtual" and any(all(tilt_key_deg(x) in mk for x in test_avail[t]) for t in textures):
        steps = np.diff(np.sort(np.asarray(model_tilts) % 360.0))
        half = float(np.min(steps)) / 2.0 if steps.size else 15.0
        if app["model"] != "auto":
            raise ValueError(f"appendix A: every test tilt at {d} is a model tilt {sorted(mk)}; choose "
                             "other appendix.model_tilts_deg")
        model_tilts = tuple((x + half) % 360.0 for x in model_tilts)
        notes.append(f"every captured test tilt is a model tilt: the virtual model uses the model tilts "
                     f"shifted by {half:g} deg")
    return _Plan(d, float(e), float(white), mode, tuple(float(x) for x in model_tilts), tuple(sorted(aniso)),
                 tuple(notes))


def _test_tilts(ctx: Context, t: str, d: str, e: float) -> list[float]:
    return [x for el, x in ctx.images(t, d, "test") if round(el, 6) == round(e, 6)]


def _texture_features(ctx: Context, cfg: RecognitionConfig, plan: _Plan, t: str
                      ) -> tuple[int, tuple[NDArray[np.float64], NDArray[np.float64]], list[dict[str, Any]],
                                 list[NDArray[np.float64]]]:
    """``(patch size, (model tilts, model features), test rows, test features)`` of one texture (cached)."""
    app = cfg.appendix

    def compute() -> tuple:
        d, e, white = plan.distance, plan.elevation_deg, plan.white
        mk = {tilt_key_deg(x) for x in plan.model_tilts_deg}
        pr, pc = app["patches"]
        shape = _shape(ctx, t, d)
        size_p = min(shape[0] // pr, shape[1] // pc)
        if size_p <= int(app["d"]):
            raise ValueError(f"appendix A: images of {t}/{d} ({shape[0]}x{shape[1]} px) give "
                             f"{size_p}-px patches, too small for co-occurrence distance {app['d']}")
        cells = subimage_grid(shape, size_p, (pr, pc))
        mp = int(app["model_patch"])
        src = ("captured", t, d) if plan.mode == "captured" else ("relit", t, d)

        def patch_feats(image: Any, valid: Any, cells_: Sequence[tuple[int, int]], where: str) -> list:
            lev, ok = _levels(image, cfg, white, valid, where)
            out = []
            for r, c in cells_:
                try:
                    out.append(features.directional_contrast(lev[r:r + size_p, c:c + size_p],
                                                             ok[r:r + size_p, c:c + size_p], cfg.levels,
                                                             d=int(app["d"])))
                except ValueError as exc:
                    raise ValueError(f"{where}, patch at (row {r}, col {c}) of {size_p} px: {exc}") from None
            return out

        mt, mf = [], []
        for tilt in plan.model_tilts_deg:
            img, valid, where = _load(ctx, src, e, tilt)
            mt.append(float(tilt))
            mf += patch_feats(img, valid, [cells[mp]], where)
        tests = [x for x in _test_tilts(ctx, t, d, e) if tilt_key_deg(x) not in mk]
        if not tests:
            raise ValueError(f"appendix A: {t}/{d} has no test tilt apart from the model tilts {sorted(mk)}")
        others = [k for k in range(len(cells)) if k != mp]
        rows, F = [], []
        for tilt in tests:
            img, valid, where = _load(ctx, ("captured", t, d), e, tilt)
            F += patch_feats(img, valid, [cells[k] for k in others], where)
            rows += [{"texture": t, "group": ctx.group(t),
                      "appendix_group": "anisotropic" if t in plan.anisotropic else "isotropic",
                      "tilt_deg": float(tilt), "patch": k} for k in others]
        return size_p, (np.asarray(mt), np.stack(mf)), rows, F

    return ctx.memo(("rec_appendix_texture", t, repr(cfg), plan), compute)


def appendix_run(ctx: Context, textures: Sequence[str]) -> AppendixRun:
    """Models and test features of appendix A (cached; see the module doc)."""
    cfg = recognition_config(ctx.config)
    app = cfg.appendix

    def compute() -> AppendixRun:
        plan = _plan(ctx, cfg, textures)
        notes = list(plan.notes)
        models, rows, F = {}, [], []
        pr, pc = app["patches"]
        size_p = None
        for t in ctx.progress(list(textures), desc="appendix A features", total=len(textures)):
            size_p, models[t], rows_t, F_t = _texture_features(ctx, cfg, plan, t)
            rows += rows_t
            F += F_t
        notes.insert(0, f"distance {plan.distance}, elevation {plan.elevation_deg:g} deg; {pr}x{pc} disjoint patches "
                        f"of {size_p} px per image, patch {int(app['model_patch'])} (row-major) is the model; model "
                        f"{plan.mode} at tilts {[f'{x:g}' for x in plan.model_tilts_deg]} deg; 8 upper-triangle "
                        f"contrasts at d = {app['d']}, {cfg.levels} levels of {cfg.grey} grey / {plan.white:g}, "
                        f"{cfg.encoding} encoding; anisotropic: {list(plan.anisotropic) or 'none'}")
        return AppendixRun(models=models, tests=pd.DataFrame(rows), test_features=np.stack(F), mode=plan.mode,
                           distance=plan.distance, patch_size=int(size_p or 0), notes=notes)

    return ctx.memo(("rec_appendix", tuple(textures), repr(cfg)), compute)


def _prepare(requires: frozenset[str]) -> Callable[[Context, str], None]:
    """Texture stage of A.4.1 / A.4.2: the texture's model and test features."""
    def prepare(ctx: Context, texture: str) -> None:
        cfg = recognition_config(ctx.config)
        ts = ctx.textures_for(requires)
        _texture_features(ctx, cfg, _plan(ctx, cfg, ts), texture)
    return prepare


def _a41(ctx: Context, ar: AppendixRun, app: Mapping[str, Any]) -> pd.DataFrame:
    out = ar.tests.copy()
    pred = np.empty(len(out))
    for t, (mt, mf) in ar.models.items():
        rows = (out["texture"] == t).to_numpy()
        pred[rows] = classify.predict_tilt(mf, np.radians(mt), ar.test_features[rows],
                                           flat_tol=float(app["flat_tol"]), clip=bool(app["clip"]))
    out["predicted_tilt_deg"] = np.degrees(pred) % 360.0
    out["abs_error_deg"] = np.degrees(tilt_difference(pred, np.radians(out["tilt_deg"].to_numpy())))
    return out


def _appendix_textures(ctx: Context, exp: Experiment) -> list[str]:
    return ctx.textures_for(exp.requires)


def _run_a_4_1(ctx: Context) -> Result:
    cfg = recognition_config(ctx.config)
    ts = _appendix_textures(ctx, EXP_A_4_1)
    ar = appendix_run(ctx, ts)
    per_test = _a41(ctx, ar, cfg.appendix)
    per_tex = (per_test.groupby("texture", sort=False)
               .agg(group=("group", "first"), appendix_group=("appendix_group", "first"), n_test=("abs_error_deg", "size"),
                    mean_abs_error_deg=("abs_error_deg", "mean"),
                    rms_error_deg=("abs_error_deg", lambda x: float(np.sqrt(np.mean(np.square(x))))),
                    max_abs_error_deg=("abs_error_deg", "max"))
               .reset_index())
    cap = ("Illuminant tilt prediction of appendix A (thesis Table A.1): absolute tilt error in degrees, per texture "
           "the mean (and RMS) over its test patches against its own model, then mean and sample std (ddof = 1) "
           "over the textures of each group.")
    tables = [Table("table_A_1", tilt_error_table(per_tex), caption=cap, notes=list(ar.notes), key=("measure",)),
              Table("table_A_1_detail", per_tex, caption="Per texture: " + cap, notes=list(ar.notes), key=("texture",)),
              Table("table_A_1_tests_detail", per_test, caption="Per test patch: true and predicted tilt (degrees).",
                    key=("texture", "tilt_deg", "patch"))]
    figs = []
    sel = ctx.figure_textures(ts)
    if sel:
        figs = [Figure("fig_A_5", _error_figure(per_test, sel)), Figure("fig_A_2", _behaviour_figure(ar, sel))]
    return Result(tables=tables, figures=figs)


def _run_a_4_2(ctx: Context) -> Result:
    cfg = recognition_config(ctx.config)
    app = cfg.appendix
    ts = _appendix_textures(ctx, EXP_A_4_2)
    ar = appendix_run(ctx, ts)
    sets: dict[str, pd.DataFrame] = {}
    panels = {}
    notes = list(ar.notes)
    iso = [t for t in ts if t not in _anisotropic(ctx, cfg, ts)]
    for name, members in (("isotropic", iso), ("all", list(ts))):
        if not members:
            notes.append(f"set {name}: no texture, row left out")
            continue
        rX = np.concatenate([ar.models[t][1] for t in members])
        ry = np.concatenate([[t] * len(ar.models[t][0]) for t in members])
        rt = np.radians(np.concatenate([ar.models[t][0] for t in members]))
        rows = ar.tests["texture"].isin(members).to_numpy()
        s = ar.tests.loc[rows].reset_index(drop=True).copy()
        lab, tilt, _ = classify.classify_texture_and_tilt(rX, ry, rt, ar.test_features[rows],
                                                          flat_tol=float(app["flat_tol"]), clip=bool(app["clip"]))
        s["predicted_texture"] = lab
        s["texture_correct"] = s["predicted_texture"].to_numpy() == s["texture"].to_numpy()
        s["predicted_tilt_deg"] = np.degrees(tilt) % 360.0
        s["abs_error_deg"] = np.degrees(tilt_difference(tilt, np.radians(s["tilt_deg"].to_numpy())))
        s.insert(0, "set", name)
        sets[name] = s
        panels[f"{name} textures"] = (confusion(s["texture"], s["predicted_texture"], members), members)
    cap = ("Texture classification rate (%) and absolute tilt error (degrees; mean and sample std over all test "
           "patches, misclassified ones included) when each test patch is classified against the models of every "
           "texture of the set (thesis Table A.2; the thesis calls the tilt error 'MSE').")
    tables = [Table("table_A_2", appendix_classification_table(sets), caption=cap, notes=notes, key=("set",)),
              Table("table_A_2_detail", pd.concat(list(sets.values()), ignore_index=True),
                    caption="Per test patch: " + cap, notes=notes, key=("set", "texture", "tilt_deg", "patch"))]
    figs = []
    if panels and ctx.figure_textures(ts):
        figs = [Figure("fig_A_2_confusion", confusion_figure("Texture confusion, appendix A", panels))]
    return Result(tables=tables, figures=figs)


EXP_A_4_1 = register(Experiment("A.4.1", "Appendix A: accuracy of the tilt angle prediction",
                                frozenset({"A"}), _run_a_4_1, "Table A.1, Fig. A.2, A.5",
                                stages=(("images", _prepare(frozenset({"A"}))),)))
EXP_A_4_2 = register(Experiment("A.4.2", "Appendix A: texture classification with tilt prediction",
                                frozenset({"A"}), _run_a_4_2, "Table A.2",
                                stages=(("images", _prepare(frozenset({"A"}))),)))
