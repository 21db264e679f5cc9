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

With rendered predictions available (:mod:`pbrtex.evaluation.rendered`)
both experiments are repeated with a *rendered* model — the model patch
images rendered from the recovered surface at the patch distance, at the
same model tilts — in ``table_A_1_render`` and ``table_A_2_render`` (and
their ``_detail`` tables): whether cast shadows in the model help the tilt.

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

from ... import cache as _cache
from ... import classify, features, registry
from ...tilt import axis_error
from ...conventions import elevation_key_deg, tilt_difference, tilt_key_deg
from ...io import PbrtexIOError
from .. import figures as _fig
from .. import rendered as _ren
from .. import persist
from ..context import Context, register_persisted
from ..experiments import Experiment, Figure, Result, register
from ..tables import Table
from .config import RecognitionConfig, recognition_config
from .figures import behaviour_figure, confusion_figure, error_figure
from .estimates import patch_axes
from .images import (available_tilts, grey_levels, image_shape, load_image, prediction_requests, subimage_grid,
                     test_elevation)
from .runs import AppendixRun
from .tables import appendix_classification_table, confusion, tilt_error_table

__all__ = ["AppendixRun", "appendix_run", "model_requests"]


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
    e = test_elevation(ctx, textures, d)
    white = cfg.white if cfg.white is not None else ctx.white_radiance
    aniso = _anisotropic(ctx, cfg, textures)
    model_tilts = app["model_tilts_deg"]
    mk = {tilt_key_deg(x) for x in model_tilts}
    test_avail = {t: _test_tilts(ctx, t, d, e) for t in textures}
    have = {t: available_tilts(ctx, t, d, e) for t in textures}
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
    return [x for el, x in ctx.images(t, d, "test") if elevation_key_deg(el) == elevation_key_deg(e)]


def _patches(ctx: Context, cfg: RecognitionConfig, t: str, d: str) -> tuple[int, list[tuple[int, int]]]:
    """Patch size and the patches' top-left corners ``(row, col)``, row-major, of ``t`` at ``d``."""
    app = cfg.appendix
    pr, pc = app["patches"]
    shape = image_shape(ctx, t, d)
    size_p = min(shape[0] // pr, shape[1] // pc)
    if size_p <= int(app["d"]):
        raise ValueError(f"appendix A: images of {t}/{d} ({shape[0]}x{shape[1]} px) give "
                         f"{size_p}-px patches, too small for co-occurrence distance {app['d']}")
    return size_p, subimage_grid(shape, size_p, (pr, pc))


def _patch_features(cfg: RecognitionConfig, white: float, size_p: int, image: Any, valid: Any,
                    cells: Sequence[tuple[int, int]], where: str) -> list[NDArray[np.float64]]:
    """The 8 directional contrasts of each patch of ``cells`` in an image."""
    app = cfg.appendix
    lev, ok = grey_levels(image, cfg, white, valid, where)
    out = []
    for r, c in cells:
        try:
            out.append(features.directional_contrast(lev[r:r + size_p, c:c + size_p],
                                                     ok[r:r + size_p, c:c + size_p], cfg.levels, d=int(app["d"])))
        except ValueError as exc:
            raise ValueError(f"{where}, patch at (row {r}, col {c}) of {size_p} px: {exc}") from None
    return out


def _model_source(plan: _Plan, t: str, rendered: bool) -> tuple:
    """The image source of ``t``'s model patch: rendered, captured or relit (module doc)."""
    d = plan.distance
    return ("rendered", t, d, d) if rendered else ("captured", t, d) if plan.mode == "captured" else ("relit", t, d)


def _model_features(ctx: Context, cfg: RecognitionConfig, plan: _Plan, t: str, rendered: bool = False
                    ) -> tuple[int, tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """``(patch size, (model tilts, model features))`` of one texture (cached)."""
    def compute() -> tuple:
        size_p, cells = _patches(ctx, cfg, t, plan.distance)
        src = _model_source(plan, t, rendered)
        mt, mf = [], []
        for tilt in plan.model_tilts_deg:
            img, valid, where = load_image(ctx, src, plan.elevation_deg, tilt)
            mt.append(float(tilt))
            mf += _patch_features(cfg, plan.white, size_p, img, valid, [cells[int(cfg.appendix["model_patch"])]],
                                  where)
        return size_p, (np.asarray(mt), np.stack(mf))

    return ctx.memo(_model_key(cfg, plan, t, rendered), compute)


def _feature_options(cfg: RecognitionConfig, *extra: Any) -> tuple:
    """The recognition options a texture's appendix features depend on: the grey levels and their
    encoding and every ``appendix`` option (SFS, standardisation and the GLCM protocol do not reach
    them), then ``extra``."""
    return (cfg.levels, cfg.grey, cfg.encoding, cfg.gamma, tuple(sorted((k, repr(v)) for k, v in cfg.appendix.items())),
            *extra)


def _model_key(cfg: RecognitionConfig, plan: _Plan, t: str, rendered: bool) -> tuple:
    """The memo key of :func:`_model_features` (persisted, :func:`_entry_key`)."""
    return ("rec_appendix_model", t, _feature_options(cfg), plan, _model_source(plan, t, rendered))


def _test_features(ctx: Context, cfg: RecognitionConfig, plan: _Plan, t: str
                   ) -> tuple[list[dict[str, Any]], list[NDArray[np.float64]]]:
    """``(test rows, test features)`` of one texture: the patches other than the model's at the
    test tilts that are not model tilts (cached)."""
    def compute() -> tuple:
        d, e = plan.distance, plan.elevation_deg
        size_p, cells = _patches(ctx, cfg, t, d)
        mk = {tilt_key_deg(x) for x in plan.model_tilts_deg}
        tests = [x for x in _test_tilts(ctx, t, d, e) if tilt_key_deg(x) not in mk]
        if not tests:
            raise ValueError(f"appendix A: {t}/{d} has no test tilt apart from the model tilts {sorted(mk)}")
        others = [k for k in range(len(cells)) if k != int(cfg.appendix["model_patch"])]
        rows, F = [], []
        axis = cfg.tilt_estimator("axis")
        for tilt in tests:
            img, valid, where = load_image(ctx, ("captured", t, d), e, tilt)
            F += _patch_features(cfg, plan.white, size_p, img, valid, [cells[k] for k in others], where)
            axes = patch_axes(axis, img, valid, [cells[k] for k in others], size_p)
            rows += [{"texture": t, "group": ctx.group(t),
                      "appendix_group": "anisotropic" if t in plan.anisotropic else "isotropic",
                      "tilt_deg": float(tilt), "patch": k, **({"estimator_axis_deg": a} if axis else {})}
                     for k, a in zip(others, axes)]
        return rows, F

    return ctx.memo(("rec_appendix_tests", t, _feature_options(cfg, cfg.tilt_estimator("axis")), plan,
                     ("captured", t, plan.distance)), compute)


def _entry_key(ctx: Context, key: tuple) -> str | None:
    """Store key of a texture's appendix features (``rec_appendix_model``, ``rec_appendix_tests``): the
    memo key (options, plan, source), the source's own dependencies (:data:`persist.SOURCES`: the input
    files, the CPS, the rendered references' key), the texture's group (the rows name it), the feature
    code, this module and the axis estimator of the test rows; None for a source no module names."""
    kind, t, opts, plan, src = key
    found = persist.source_key(ctx, src)
    if found is None:
        return None
    parents, cfg, version = found
    axis = opts[-1] if kind == "rec_appendix_tests" and opts[-1] is not None else None
    parts = (*persist.FEATURE_CODE, __name__, "pbrtex.evaluation.recognition.estimates",
             *((registry.TILT_ESTIMATORS.get(axis).fn,) if axis is not None else ()))
    return _cache.stage_key(kind, inputs={}, config=cfg, code=persist.code(*parts, packages=("numpy", "scipy")),
                            extra={"memo": [t, list(opts), plan], "src": list(src), "source": version, "group": ctx.group(t)},
                            parents=parents)


register_persisted("rec_appendix_model", _entry_key)
register_persisted("rec_appendix_tests", _entry_key)


def _texture_features(ctx: Context, cfg: RecognitionConfig, plan: _Plan, t: str, rendered: bool = False
                      ) -> tuple[int, tuple[NDArray[np.float64], NDArray[np.float64]], list[dict[str, Any]],
                                 list[NDArray[np.float64]]]:
    """``(patch size, (model tilts, model features), test rows, test features)`` of one texture:
    the model first, so that a texture fails with the error a single pass would meet first."""
    size_p, model = _model_features(ctx, cfg, plan, t, rendered)
    rows, F = _test_features(ctx, cfg, plan, t)
    return size_p, model, rows, F


def appendix_run(ctx: Context, textures: Sequence[str], rendered: bool = False) -> AppendixRun:
    """Models and test features of appendix A (cached; see the module doc).

    ``rendered``: the model patch images are rendered from the recovered
    surface at the patch distance (``("rendered", t, d, d)``,
    :mod:`pbrtex.evaluation.rendered`) at the tilts the model would have
    otherwise (captured, or virtual and shifted); the tests are the same.
    """
    cfg = recognition_config(ctx.config)
    app = cfg.appendix

    def compute() -> AppendixRun:
        plan = _plan(ctx, cfg, textures)
        notes = list(plan.notes)
        models, rows, F = {}, [], []
        pr, pc = app["patches"]
        size_p = None
        for t in ctx.progress(list(textures), desc="appendix A features", total=len(textures)):
            size_p, models[t], rows_t, F_t = _texture_features(ctx, cfg, plan, t, rendered)
            rows += rows_t
            F += F_t
        notes.insert(0, f"distance {plan.distance}, elevation {plan.elevation_deg:g} deg; {pr}x{pc} disjoint patches "
                        f"of {size_p} px per image, patch {int(app['model_patch'])} (row-major) is the model; model "
                        f"{plan.mode} at tilts {[f'{x:g}' for x in plan.model_tilts_deg]} deg; 8 upper-triangle "
                        f"contrasts at d = {app['d']}, {cfg.levels} levels of {cfg.grey} grey / {plan.white:g}, "
                        f"{cfg.encoding} encoding; anisotropic: {list(plan.anisotropic) or 'none'}")
        if rendered:
            d = plan.distance
            notes.append(f"model rendered: {d}'s recovered surface rendered with the camera at {d} on the model "
                         f"patch at the model tilts ({_ren.describe(ctx)}); references from the direct prediction "
                         "where the render has no support (reference_fill)")
        return AppendixRun(models=models, tests=pd.DataFrame(rows), test_features=np.stack(F),
                           mode="rendered" if rendered else plan.mode, distance=plan.distance,
                           patch_size=int(size_p or 0), notes=notes)

    return ctx.memo(("rec_appendix", tuple(textures), repr(cfg), bool(rendered)), compute)


def _prepare(requires: frozenset[str], job: str) -> Callable[[Context, str], None]:
    """Texture stage of A.4.1 / A.4.2: the texture's model and test features.  ``job``
    ``"images"``: the test features and a captured model; ``"cps"``: a relit (virtual) model
    and, where the rendered predictions run, the rendered model (both need photometric stereo)."""
    def prepare(ctx: Context, texture: str) -> None:
        cfg = recognition_config(ctx.config)
        ts = ctx.textures_for(requires)
        plan = _plan(ctx, cfg, ts)
        if job == "images":
            if plan.mode == "captured":
                _model_features(ctx, cfg, plan, texture)
            _test_features(ctx, cfg, plan, texture)
            return
        if plan.mode != "captured":
            _model_features(ctx, cfg, plan, texture)
        if _ren.log_unavailable(ctx, list(ts)):
            _model_features(ctx, cfg, plan, texture, rendered=True)
    return prepare


def model_requests(ctx: Context, texture: str) -> list[tuple[str, str, str, list[NDArray[np.float64]], bool]]:
    """What the ``cps`` stage of the run's appendix A experiments will ask the batched prediction
    methods for (:func:`pbrtex.evaluation.rendered.register_requests`): where the rendered predictions
    run, the rendered model ``("rendered", t, d, d)`` at the model tilts and the elevation of the test
    images at ``d`` (:func:`~pbrtex.evaluation.recognition.images.prediction_requests`), unless the
    memo or the store holds it.  Bad data asks nothing (the stage meets it; nothing is raised here)."""
    cfg = recognition_config(ctx.config)
    asks: list[tuple[tuple, float, float]] = []
    for eid in ctx.experiments:
        if eid not in _REQUIRES or ctx.missing(texture, _REQUIRES[eid]):
            continue
        ts = ctx.textures_for(_REQUIRES[eid])
        try:
            plan = _plan(ctx, cfg, ts)
            mkey = _model_key(cfg, plan, texture, True)
            if _ren.unavailable(ctx, list(ts)) is not None or ctx.cached(mkey) or _ren.stored(ctx, mkey):
                continue
            _patches(ctx, cfg, texture, plan.distance)  # the model's first failure, before any image
        except (ValueError, PbrtexIOError):
            continue
        asks += [(_model_source(plan, texture, True), plan.elevation_deg, tilt) for tilt in plan.model_tilts_deg]
    return prediction_requests(asks)


def _decide(ctx: Context) -> None:
    _ren.decide(ctx)


def _stages(requires: frozenset[str]) -> tuple[tuple[str, Callable[[Context, str], None]], ...]:
    return (("images", _prepare(requires, "images")), ("cps", _prepare(requires, "cps")))


def _a41(ctx: Context, ar: AppendixRun, app: Mapping[str, Any]) -> pd.DataFrame:
    out = ar.tests.copy()
    pred = np.empty(len(out))
    for t, (mt, mf) in ar.models.items():
        rows = (out["texture"] == t).to_numpy()
        pred[rows] = classify.predict_tilt(mf, np.radians(mt), ar.test_features[rows],
                                           flat_tol=float(app["flat_tol"]), clip=bool(app["clip"]))
    out["predicted_tilt_deg"] = np.degrees(pred) % 360.0
    true = np.radians(out["tilt_deg"].to_numpy())
    out["abs_error_deg"] = np.degrees(tilt_difference(pred, true))
    # issue 21: the same estimate modulo 180°, and the axis estimator's error (where configured)
    out["axis_error_deg"] = np.degrees(axis_error(pred, true))
    if "estimator_axis_deg" in out:
        out["estimator_axis_error_deg"] = np.degrees(axis_error(np.radians(out["estimator_axis_deg"].to_numpy(float)),
                                                                true))
    return out


def _appendix_textures(ctx: Context, exp: Experiment) -> list[str]:
    return ctx.textures_for(exp.requires)


def _with_rendered(ctx: Context, ts: Sequence[str]) -> list[tuple[str, AppendixRun]]:
    """``[("", run), ("_render", rendered-model run)]``, the second where the rendered predictions run."""
    out = [("", appendix_run(ctx, ts))]
    if _ren.log_unavailable(ctx, list(ts)):
        out.append(("_render", appendix_run(ctx, ts, rendered=True)))
    return out


def _run_a_4_1(ctx: Context) -> Result:
    cfg = recognition_config(ctx.config)
    ts = _appendix_textures(ctx, EXP_A_4_1)
    tables, figs = [], []
    for suffix, ar in _with_rendered(ctx, ts):
        per_test = _a41(ctx, ar, cfg.appendix)
        per_tex = (per_test.groupby("texture", sort=False)
                   .agg(group=("group", "first"), appendix_group=("appendix_group", "first"),
                        n_test=("abs_error_deg", "size"), mean_abs_error_deg=("abs_error_deg", "mean"),
                        rms_error_deg=("abs_error_deg", lambda x: float(np.sqrt(np.mean(np.square(x))))),
                        max_abs_error_deg=("abs_error_deg", "max"),
                        mean_axis_error_deg=("axis_error_deg", "mean"),
                        **({"estimator_axis_error_deg": ("estimator_axis_error_deg", "mean")}
                           if "estimator_axis_error_deg" in per_test else {}))
                   .reset_index())
        cap = ("Illuminant tilt prediction of appendix A (thesis Table A.1): absolute tilt error in degrees, per "
               "texture the mean (and RMS) over its test patches against its own model, then mean and sample std "
               "(ddof = 1) over the textures of each group.  mean_axis_error_deg: the same estimate's error "
               "modulo 180 deg; estimator_axis_error_deg: the axis estimator "
               f"{cfg.tilt_estimator('axis') or '(none configured)'} on each test patch, modulo 180 deg.")
        if suffix:
            cap += " Model rendered from the recovered surface (cast shadows) instead of " + \
                ("captured." if "model captured" in " ".join(appendix_run(ctx, ts).notes) else "relit.")
        tables += [Table(f"table_A_1{suffix}", tilt_error_table(per_tex), caption=cap, notes=list(ar.notes),
                         key=("measure",)),
                   Table(f"table_A_1{suffix}_detail", per_tex, caption="Per texture: " + cap, notes=list(ar.notes),
                         key=("texture",)),
                   Table(f"table_A_1{suffix}_tests_detail", per_test,
                         caption="Per test patch: true and predicted tilt (degrees).",
                         key=("texture", "tilt_deg", "patch"))]
        sel = ctx.figure_textures(ts)
        if sel and not suffix:
            figs = [Figure("fig_A_5", _fig.lazy(error_figure, per_test, sel)), Figure("fig_A_2", _fig.lazy(behaviour_figure, ar, sel))]
    return Result(tables=tables, figures=figs)


def _run_a_4_2(ctx: Context) -> Result:
    cfg = recognition_config(ctx.config)
    app = cfg.appendix
    ts = _appendix_textures(ctx, EXP_A_4_2)
    tables, figs = [], []
    for suffix, ar in _with_rendered(ctx, ts):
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
               "patches, misclassified ones included) when each test patch is classified against the models of "
               "every texture of the set (thesis Table A.2; the thesis calls the tilt error 'MSE').")
        if suffix:
            cap += " Models rendered from the recovered surface (cast shadows)."
        tables += [Table(f"table_A_2{suffix}", appendix_classification_table(sets), caption=cap, notes=notes,
                         key=("set",)),
                   Table(f"table_A_2{suffix}_detail", pd.concat(list(sets.values()), ignore_index=True),
                         caption="Per test patch: " + cap, notes=notes, key=("set", "texture", "tilt_deg", "patch"))]
        if panels and ctx.figure_textures(ts) and not suffix:
            figs = [Figure("fig_A_2_confusion", _fig.lazy(confusion_figure, "Texture confusion, appendix A", panels))]
    return Result(tables=tables, figures=figs)


EXP_A_4_1 = register(Experiment("A.4.1", "Appendix A: accuracy of the tilt angle prediction",
                                frozenset({"A"}), _run_a_4_1, "Table A.1, Fig. A.2, A.5",
                                stages=_stages(frozenset({"A"})), shared=_decide))
EXP_A_4_2 = register(Experiment("A.4.2", "Appendix A: texture classification with tilt prediction",
                                frozenset({"A"}), _run_a_4_2, "Table A.2",
                                stages=_stages(frozenset({"A"})), shared=_decide))

#: The ``requires`` of each appendix A experiment (their ``cps`` stage asks for the rendered model).
_REQUIRES = {e.id: e.requires for e in (EXP_A_4_1, EXP_A_4_2)}
_ren.register_requests(model_requests)
