"""The recognition experiments of thesis §6.4 (Tables 6.7, 6.8), registered as
``6.4.1`` … ``6.4.4``: the protocol (sets, cases, runs) and the experiments.

The options are :data:`~pbrtex.evaluation.recognition.config.RECOGNITION_DEFAULTS`
(config key ``recognition``); the tables and figures are built in
:mod:`~pbrtex.evaluation.recognition.tables` and
:mod:`~pbrtex.evaluation.recognition.figures`.

Protocol (thesis §5.3, §6.4.1–6.4.4; docs/DESIGN.md §7–§8)
--------------------------------------------------
Distances: the test images are captured at the far distance **B**; the
"different distance" experiments (6.4.3, 6.4.4) build the model from the
photometric set at the near distance **A**.

Virtual database ("model-based" case, thesis Fig. 5.4, §6.4.1)
    4 images per texture at the *reference tilts* (default 10°, 100°, 190°,
    280°, thesis Fig. 5.5 / 6.11b), at the elevation of the test images.
    Same distance: the CPS result at B relit (:func:`pbrtex.relight.render`,
    "BB"); different distance: the direct image prediction from A's CPS
    (:func:`pbrtex.predict.direct` with ratio ``d_B/d_A``, "imaAB"; thesis
    §6.4.3 uses the direct method because it predicts images best, §6.3.2),
    which is ``H/ratio`` pixels wide: its sub-images are taken inside it.
    Pixels flagged by CPS, or that cannot be predicted (NaN), take no part in
    any co-occurrence pair (docs/DESIGN.md §7, thesis §6.4.1).
Training set (sequential forward selection, thesis §6.4.1)
    "3 virtual images for each surface texture and each illuminant tilt
    angle … 600 rendered images = 25 textures × 8 illuminations × 3": 3
    sub-images per texture at each of 8 *training tilts*, drawn without
    replacement from the sub-image grid of the virtual image at that tilt
    (seeded, see ``seed``).  The thesis does not list the 8 tilts; we use
    0°, 45°, …, 315°, the only choice consistent with its test counts:
    2664 = 13 textures × 8 tilts × 9 + 12 × 16 × 9 — 12 captured tilts
    (30° steps) minus the 4 multiples of 45° leave 8, 24 tilts (15° steps)
    minus 8 leave 16 ("different tilt angles are used for training and
    testing").
Test set
    Every test image at B whose tilt is neither a reference nor a training
    tilt (nor the naive tilt): "test tilts never used for references".
    From each, the sub-images of a centred, non-overlapping grid of at most
    3 × 3 cells of ``subimage_size`` pixels (thesis: 9 sub-images of
    133 × 133 of a 400 × 400 image).
References
    One feature vector per (texture, reference tilt).  The thesis' reference
    "texture images" are whole images while its tests are 133 × 133
    sub-images; GLCM energy ``Σ P²`` of a window is biased upward by about
    ``1/n_pairs``, so whole-image references would sit systematically apart
    from sub-image tests.  Default ``reference_features = "mean"``: the mean
    of the feature vectors of the image's sub-image grid (the whole image
    used, the same window size as the tests).  ``"whole"`` (one window over
    the whole image) and ``"centre"`` (the grid cell nearest the centre) are
    the alternatives; per test sub-image (the tilt study's protocol variants):
    ``"same_cell"`` (the reference image's cell at the test's own cell: the
    same physical patch) and ``"disjoint"`` (the mean of the other cells).
    These two need references in the test's view (captured or relit at the
    test distance); the SFS and the standardisation use the mean references,
    only the 1-NN the per-cell ones.  Elsewhere (the A→B prediction) the mean
    is used, noted.
Recognition (thesis §5.3.2, :func:`pbrtex.classify.recognise`)
    240 features (contrast, homogeneity, energy × 4 directions × 20
    distances), standardised with the reference statistics; SFS with the
    1-NN training error as the criterion; 1-NN; the tilt of the nearest
    reference is the tilt estimate, counted correct when it equals the
    reference tilt nearest to the true tilt
    (:func:`pbrtex.classify.nearest_reference_tilt`: ±45° bins with 4
    references; the texture need not be right).
"Best" case (thesis §6.4.1, Fig. 6.12)
    The references are the *captured* images (role ``reference``) at the
    reference tilts at B; its SFS training set (the thesis does not say):
    ``best_training = "captured"`` (default) the captured images at B at
    the training tilts that exist (any role), 3 sub-images each — all 8 on
    the thesis-scale rig (24 test tilts), only 0/90/180/270° on the default
    rig (noted); the virtual training set where none exists (noted);
    ``"virtual"``: the model's virtual training set.  6.4.3 uses the same
    best case as 6.4.1 (thesis footnote to §6.4.4).
"Naive" case
    One captured image per texture at ``naive_tilt_deg`` (thesis: 0°) is the
    only reference, at B (6.4.1) or at the near distance A (6.4.3, "one
    captured from a different distance from that of the test image"); its
    SFS training set: 3 sub-images of that same image (the classifier knows
    one lighting only).  No illuminant estimate.
Feature selection criterion
    ``sfs_criterion = "texture"`` (thesis: the features "which can
    distinguish best between the different classes"): a training sub-image
    counts as an error when its nearest reference is of another texture.
    ``"texture+tilt"``: also when the nearest reference's tilt is not the
    reference tilt nearest to the training tilt.  With few textures the
    texture criterion reaches zero training error with one or two features
    and the tilt estimate is then close to chance.
The ±180° symmetry
    Contrast, homogeneity and energy (thesis Table 5.1) are unchanged when an
    image is negated (``i → L − 1 − i``) or turned by 180° (``P → Pᵀ``).  A
    shadow-free Lambertian surface lit from τ + 180° gives (to first order
    in the slopes) the negated image of light from τ, and a surface whose
    statistics do not change under a 180° turn gives the statistics of the
    turned image; so these features tell τ from τ + 180° only through what
    breaks both symmetries — cast shadows of asymmetric relief, albedo
    correlated with slope, the non-linear grey encoding.  The ``*_tilt``
    table counts how often the estimate is the opposite reference tilt.
    Appendix A's upper-triangle contrasts are built to break this (A.2.1).
Tilt estimators (issue 21, :mod:`~pbrtex.evaluation.recognition.estimates`)
    Beside the 1-NN: each case's rates modulo 180° (``*_axis``) and share 180°
    off (``*_opposite``), the axis estimator's rate and the sense estimator's
    against the model case's predictions (``config["recognition"]
    ["tilt_estimators"]``).
Grey levels
    :func:`pbrtex.features.to_levels`: grey ``luminance``, divided by the
    white radiance (config ``white_radiance``: ``E/π``, the radiance of a
    white facet facing the light), encoded with the sRGB transfer function
    and quantised to 256 levels — what an 8-bit camera such as the thesis'
    records.  All explicit in config ``recognition``.
Small rigs
    Sub-image size default ``min(133, H // 3, W // 3)`` of the B test images
    (96 px → 32), GLCM distances the thesis' 1, 4, …, 58 that are smaller
    than the sub-image size (32 px → 1 … 31, 11 distances, 132 features).
    Every table's notes record what was used.
Tables
    ``table_6_7`` (6.4.1, 6.4.2), ``table_6_8`` (6.4.3, 6.4.4): columns
    :data:`~pbrtex.evaluation.recognition.tables.TABLE_COLUMNS`, percent, one row per texture and a last row
    ``Overall`` (group ``all``) pooled over all test sub-images.  Also
    ``*_detail`` (one row per test sub-image and case), ``*_confusion_detail``
    and ``*_tilt_confusion_detail`` (long form) and ``*_tilt`` (illuminant
    accuracy per test tilt);
    figures ``fig_6_7_confusion`` … (texture confusion of best / model /
    naive), ``fig_6_7_tilt_confusion`` …, ``fig_6_11`` (the tilts).
"""

from __future__ import annotations

from typing import Any, Callable, Iterator, Sequence

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ... import classify, features, registry
from ...conventions import elevation_key_deg, tilt_difference, tilt_key_deg
from ...io import PbrtexIOError
from .. import methods
from .. import figures as _fig
from .. import rendered as _ren
from ..context import Context
from ..experiments import Experiment, Figure, Result, register
from ..tables import Table
from .config import PER_CELL_REFERENCES, THESIS_REFERENCE_TILTS_DEG, RecognitionConfig, recognition_config
from .cells import CELL_REFERENCES, in_test_view, per_cell_nearest
from .estimates import axis_estimates, run_estimates, sense_estimates
from .figures import confusion_figure, confusion_panels, tilts_figure
from .images import (available_tilts, cell_features, recognition_families, default_subimage_size, draw_seed, glcm_distances, image_shape,
                     load_image, prediction_requests, subimage_grid, test_elevation)
from .runs import CaseResult, ClassificationRun, Setup
from .separability import separability_table
from .tables import (CASES, classification_table, confusion_long, detail_frame, run_cases, run_notes,
                     separability_frame, tilt_cases,
                     tilt_table)

__all__ = ["CaseResult", "ClassificationRun", "classification_run", "reference_requests"]

_NEAR, _FAR = "A", "B"


def _reference_tilts(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str], far: str) -> tuple[float, ...]:
    """Configured reference tilts, else every tilt of a ``reference`` image at ``far`` (any
    texture), else the thesis' 10/100/190/280."""
    if cfg.reference_tilts_deg is not None:
        return cfg.reference_tilts_deg
    found = sorted({tilt_key_deg(t) for x in textures for _, t in ctx.images(x, far, "reference")})
    return tuple(float(t) for t in found) if found else THESIS_REFERENCE_TILTS_DEG


def _setup(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str], far: str, near: str | None) -> Setup:
    """The recognition set-up of ``textures`` (classes) at ``far``, once per run (memo kind ``rec_setup``):
    every texture's stages and the render plan (:func:`reference_requests`) ask for the same one."""
    return ctx.memo(("rec_setup", repr(cfg), tuple(textures), far, near),
                    lambda: _make_setup(ctx, cfg, textures, far, near))


def _make_setup(ctx: Context, cfg: RecognitionConfig, textures: Sequence[str], far: str, near: str | None) -> Setup:
    e = test_elevation(ctx, textures, far)
    shapes = {t: image_shape(ctx, t, far) for t in textures}
    if cfg.subimage_size is not None:
        size = cfg.subimage_size
    else:
        size = min(default_subimage_size(s) for s in shapes.values())
        if size < 2:
            t = min(shapes, key=lambda x: min(shapes[x]))
            raise ValueError(f"test images of {t}/{far} are {shapes[t][0]}x{shapes[t][1]} px: too small "
                             "for sub-images (need >= 6 px, 3 sub-images of >= 2 px a side)")
    for t, s in shapes.items():
        if s[0] < size or s[1] < size:
            raise ValueError(f"test images of {t}/{far} are {s[0]}x{s[1]} px, smaller than the "
                             f"{size}-px sub-images")
    try:
        dists = glcm_distances(size, cfg.distances)
    except ValueError as exc:
        raise ValueError(f"distance {far}: {exc}") from None
    offs = features.offsets(dists, cfg.angles_deg)
    fams = recognition_families(cfg, dists)
    names = _feature_names(fams, size)
    ref = _reference_tilts(ctx, cfg, textures, far)
    naive = float(ctx.config["naive_tilt_deg"]) % 360.0
    excluded = {tilt_key_deg(t) for t in (*ref, *cfg.training_tilts_deg, naive)}
    test_tilts = {}
    for t in textures:
        tt = tuple(tilt for el, tilt in ctx.images(t, far, "test")
                   if elevation_key_deg(el) == elevation_key_deg(e) and tilt_key_deg(tilt) not in excluded)
        if not tt:
            have = sorted(tilt_key_deg(x) for _, x in ctx.images(t, far, "test"))
            raise ValueError(f"{t}/{far}: no test tilt left after excluding the reference, training and "
                             f"naive tilts {sorted(excluded)} (test tilts: {have})")
        test_tilts[t] = tt
    white = cfg.white if cfg.white is not None else ctx.white_radiance
    return Setup(textures=tuple(textures), far=far, near=near, elevation_deg=e, size=size, distances=dists,
                  offsets=offs, names=names, families=fams, reference_tilts_deg=ref, training_tilts_deg=cfg.training_tilts_deg,
                  naive_tilt_deg=naive, test_tilts=test_tilts, white=white)


_NAMES: dict[tuple, tuple[str, ...]] = {}


def _feature_names(fams: tuple[tuple[str, dict[str, Any]], ...], size: int) -> tuple[str, ...]:
    """The feature names of resolved families on ``size``-px windows (once per process per families, options,
    size and family functions): the names of a family depend on its options and the window size only
    (registry.FeatureFamily), so a ramp image gives them."""
    k = (features.families_key(fams), int(size), tuple(registry.FEATURE_FAMILIES.get(n).compute for n, _ in fams))
    if k not in _NAMES:
        ramp = np.linspace(0.0, 1.0, size * size).reshape(size, size)
        _NAMES[k] = tuple(features.family_features(ramp, None, fams)[0])
    return _NAMES[k]


def _features(ctx: Context, cfg: RecognitionConfig, st: Setup, src: tuple, tilt: float,
              which: Any) -> NDArray[np.float64]:
    """Feature vectors of an image: ``which`` = "cells" (all grid cells), "whole",
    "centre", or ("draw", n, salt) (n cells drawn without replacement, seeded).

    Each family's columns are a memo entry of their own (:func:`_feature_keys`), so a change of
    one family's options (the GLCM levels, say) leaves the others' read back; the image is loaded
    only if some family's entry is missing.  The columns are the families' in ``st.families``
    order, as :func:`~pbrtex.evaluation.recognition.images.cell_features` of all of them gives."""
    loaded: list[tuple[NDArray[np.float64], NDArray[np.bool_] | None, str]] = []

    def image() -> tuple[NDArray[np.float64], NDArray[np.bool_] | None, str]:
        if not loaded:
            loaded.append(load_image(ctx, src, st.elevation_deg, tilt))
        return loaded[0]

    def compute(family: tuple[str, Any]) -> NDArray[np.float64]:
        img, valid, where = image()
        if which == "whole":
            return cell_features(img, None, st.size, (family,), cfg, st.white, valid=valid, where=where)[1]
        try:
            cells = subimage_grid(img.shape[:2], st.size, cfg.grid)
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from None
        if which == "centre":
            h, w = img.shape[:2]
            k = int(np.argmin([(r + st.size / 2 - h / 2) ** 2 + (c + st.size / 2 - w / 2) ** 2 for r, c in cells]))
            cells = [cells[k]]
        elif isinstance(which, tuple) and which[0] == "draw":
            n = min(int(which[1]), len(cells))
            rng = np.random.default_rng(draw_seed(cfg.seed, *which[2:], *src, tilt_key_deg(tilt)))
            pick = np.sort(rng.choice(len(cells), size=n, replace=False))
            cells = [cells[i] for i in pick]
        elif which != "cells":
            raise ValueError(f"unknown sub-image selection {which!r}")
        return cell_features(img, cells, st.size, (family,), cfg, st.white, valid=valid, where=where)[1]

    parts = [ctx.memo(key, lambda f=family: compute(f))
             for family, key in zip(st.families, _feature_keys(cfg, st, src, tilt, which))]
    return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)


def _feature_keys(cfg: RecognitionConfig, st: Setup, src: tuple, tilt: float, which: Any) -> list[tuple]:
    """The memo keys of :func:`_features`, one per family of ``st.families`` (in order): the family
    and its options (the GLCM's hold the levels and the distances), the sub-image size, white,
    elevation, grey conversion, grid, seed, source, tilt and selection."""
    return [("rec_features", st.size, st.white, st.elevation_deg, features.families_key((family,)), cfg.grey,
             cfg.encoding, cfg.gamma, cfg.grid, cfg.seed, src, tilt_key_deg(tilt), which)
            for family in st.families]


def _reference_which(cfg: RecognitionConfig) -> Any:
    """The sub-image selection of a reference image's features (:func:`_features`)."""
    mode = cfg.reference_features
    return "cells" if mode in ("mean", *PER_CELL_REFERENCES) else mode


def _reference_vector(ctx: Context, cfg: RecognitionConfig, st: Setup, src: tuple, tilt: float) -> NDArray[np.float64]:
    return _features(ctx, cfg, st, src, tilt, _reference_which(cfg)).mean(axis=0)


def _test_set(ctx: Context, cfg: RecognitionConfig, st: Setup) -> tuple[NDArray[np.float64], pd.DataFrame]:
    def compute() -> tuple[NDArray[np.float64], pd.DataFrame]:
        X, rows = [], []
        for t in ctx.progress(st.textures, desc=f"recognition: test features at {st.far}", total=len(st.textures)):
            for tilt in st.test_tilts[t]:
                F = _features(ctx, cfg, st, ("captured", t, st.far), tilt, "cells")
                X.append(F)
                rows += [{"texture": t, "group": ctx.group(t), "tilt_deg": float(tilt), "cell": k}
                         for k in range(len(F))]
        return np.concatenate(X), pd.DataFrame(rows)
    return ctx.memo(("rec_test", st.key, st.textures, st.far, tuple(sorted(st.test_tilts.items())),
                     cfg.levels, cfg.grey, cfg.encoding, cfg.grid), compute)


def _case_sources(ctx: Context, cfg: RecognitionConfig, st: Setup, case: str, t: str
                  ) -> tuple[tuple, tuple[float, ...], tuple, tuple[float, ...], str | None]:
    """``(reference source, reference tilts, training source, training tilts, note)`` of class
    ``t`` in a case; ``note`` is ``"fallback"`` / ``"partial"`` for the best case's training set."""
    far, near = st.far, st.near
    note = None
    if case == "model":
        src = ("relit", t, far) if near is None else ("direct", t, near, far)
        return src, st.reference_tilts_deg, src, st.training_tilts_deg, None
    if case == "best":
        ref_src = ("captured", t, far)
        refs = st.reference_tilts_deg
        have = available_tilts(ctx, t, far, st.elevation_deg)
        trains = tuple(x for x in st.training_tilts_deg if tilt_key_deg(x) in have)
        tr_src = ref_src
        if cfg.best_training == "virtual":
            tr_src, trains = ("relit", t, far), st.training_tilts_deg
        elif not trains:
            tr_src, trains = ("relit", t, far), st.training_tilts_deg
            note = "fallback"
        elif len(trains) < len(st.training_tilts_deg):
            note = "partial"
        missing = [x for x in refs if tilt_key_deg(x) not in have]
        if missing:
            raise ValueError(f"best case: class {t} has no captured reference image at {far} for tilt(s) "
                             f"{[f'{x:g}°' for x in missing]} (elevation {st.elevation_deg:g}°)")
        return ref_src, refs, tr_src, trains, note
    if case == "naive":
        d = far if near is None else near
        src = ("captured", t, d)
        return src, (st.naive_tilt_deg,), src, (st.naive_tilt_deg,), None
    name = _case_method(ctx, case)
    if name is not None:
        # a prediction method's case: the model-based protocol with its predictions (ratio 1 at the same distance)
        src = (methods.source_tag(name), t, far if near is None else near, far)
        return src, st.reference_tilts_deg, src, st.training_tilts_deg, None
    raise ValueError(f"unknown case {case!r}")


def _case_method(ctx: Context, case: str) -> str | None:
    """The prediction method whose recognition case is ``case`` (None: a thesis case or unknown)."""
    return next((n for n in methods.selected(ctx) if methods.entry(n).stem_in("recognition") == case), None)


def _case(ctx: Context, cfg: RecognitionConfig, st: Setup, case: str) -> CaseResult:
    """Reference and training sets of a case, then standardise, SFS, 1-NN."""
    ref_X, ref_y, ref_t, tr_X, tr_y, tr_t = [], [], [], [], [], []
    notes: list[str] = []
    n_draw = cfg.training_subimages
    far = st.far
    fallback: list[str] = []
    partial: list[str] = []
    per_cell, views, cell_refs = cfg.reference_features in PER_CELL_REFERENCES, True, []
    for t in st.textures:
        ref_src, refs, tr_src, trains, note = _case_sources(ctx, cfg, st, case, t)
        if note == "fallback":
            fallback.append(t)
        elif note == "partial":
            partial.append(t)
        views &= in_test_view(ref_src, far)
        for tilt in refs:
            ref_X.append(_reference_vector(ctx, cfg, st, ref_src, tilt))
            if per_cell:
                cell_refs.append(_features(ctx, cfg, st, ref_src, tilt, "cells"))
            ref_y.append(t)
            ref_t.append(float(tilt))
        for tilt in trains:
            F = _features(ctx, cfg, st, tr_src, tilt, ("draw", n_draw, case))
            tr_X.append(F)
            tr_y += [t] * len(F)
            tr_t += [float(tilt)] * len(F)
    if case == "best":
        notes.append(f"best: SFS training sub-images {'virtual (relit CPS at ' + far + ')' if cfg.best_training == 'virtual' else 'captured at ' + far}")
    if partial:
        notes.append(f"best case: only some training tilts are captured for {', '.join(partial)}; their SFS "
                     "training set uses those")
    if fallback:
        notes.append(f"best case: no captured image at the training tilts for {', '.join(fallback)}; their SFS "
                     "training sub-images are virtual (relit CPS)")
    test_X, samples = _test_set(ctx, cfg, st)
    R, T = np.stack(ref_X), np.concatenate(tr_X)
    ref_lab, tr_lab = np.array(ref_y, dtype=object), np.array(tr_y, dtype=object)
    if cfg.sfs_criterion == "texture+tilt" and case != "naive":
        # a training sub-image is right only if its nearest reference has its texture and the
        # reference tilt nearest to its own tilt
        bins = np.radians(st.reference_tilts_deg)
        rbin = np.degrees(classify.nearest_reference_tilt(np.radians(ref_t), bins))
        tbin = np.degrees(classify.nearest_reference_tilt(np.radians(tr_t), bins))
        ref_lab = np.array([f"{a}|{tilt_key_deg(b)}" for a, b in zip(ref_y, rbin)], dtype=object)
        tr_lab = np.array([f"{a}|{tilt_key_deg(b)}" for a, b in zip(tr_y, tbin)], dtype=object)
    rec = classify.recognise(R, ref_lab, np.radians(ref_t), T, tr_lab, test_X,
                             max_features=cfg.max_features, tol=cfg.tol, drop_nonfinite=True,
                             standardise=cfg.standardise)
    if rec.dropped:
        names = [st.names[i] for i in rec.dropped]
        notes = [*notes, f"{case}: {len(names)} feature(s) left out, undefined (NaN) in some sub-image "
                         f"(a GLCM offset without a valid pixel pair, a Gabor filter larger than the "
                         f"valid window): {', '.join(names[:6])}{' …' if len(names) > 6 else ''}"]
    labels, tilts = rec.labels, rec.tilts
    if per_cell:
        cells = samples["cell"].to_numpy(int)
        if views and all(len(C) > cells.max() for C in cell_refs) and (
                cfg.reference_features != "disjoint" or min(len(C) for C in cell_refs) > 1):
            labels, tilts = per_cell_nearest(rec, cell_refs, ref_lab, np.radians(ref_t), test_X, cells,
                                         CELL_REFERENCES[cfg.reference_features])
        else:
            notes.append(f"{case}: reference_features={cfg.reference_features} needs references on the test "
                         f"images' grid at {far}; the mean of each reference image's grid is used")
    out = samples.copy()
    out.insert(0, "case", case)
    out["predicted_texture"] = [str(x).split("|")[0] for x in labels]
    truth_bin = np.degrees(classify.nearest_reference_tilt(np.radians(out["tilt_deg"].to_numpy()),
                                                           np.radians(st.reference_tilts_deg))) % 360.0
    out["true_bin_deg"] = np.round(truth_bin, 6)
    out["texture_correct"] = out["predicted_texture"].to_numpy() == out["texture"].to_numpy()
    if case == "naive":
        out["predicted_tilt_deg"] = np.nan
        out["illuminant_correct"] = False
        out["axis_correct"] = False
        out["opposite"] = False
    else:
        pt = np.degrees(np.asarray(tilts, dtype=np.float64)) % 360.0
        out["predicted_tilt_deg"] = np.round(pt, 6)
        diff = np.degrees(tilt_difference(np.radians(pt), np.radians(truth_bin)))
        out["illuminant_correct"] = diff < 1e-6
        out["axis_correct"] = (diff < 1e-6) | (np.abs(diff - 180.0) < 1e-6)
        out["opposite"] = np.abs(diff - 180.0) < 1e-6
    sel = tuple(st.names[i] for i in rec.selection.selected)
    return CaseResult(case=case, samples=out, selected=sel, training_error=rec.selection.error,
                      n_references=len(R), n_training=len(T), notes=notes,
                      separability=_separability(rec, R, np.array(ref_y, dtype=object), test_X,
                                                 samples["texture"].to_numpy(object)))


def _separability(rec: classify.Recognition, R: NDArray[np.float64], ref_textures: NDArray,
                  test_X: NDArray[np.float64], test_textures: NDArray) -> pd.DataFrame:
    """The case's separability (:mod:`.separability`) in its decision space: the standardised, selected
    features against the mean references (per-cell modes decide against other references)."""
    dropped = set(rec.dropped)
    kept = [i for i in range(R.shape[1]) if i not in dropped]
    pos = {k: j for j, k in enumerate(kept)}
    cols = [pos[i] for i in rec.selection.selected]
    Rs = rec.standardiser.transform(R[:, kept])[:, cols]
    Ts = rec.standardiser.transform(test_X[:, kept])[:, cols]
    return separability_table(Rs, ref_textures, Ts, test_textures)


def _model_sources(ctx: Context, cfg: RecognitionConfig, st: Setup) -> dict[str, tuple]:
    return {t: _case_sources(ctx, cfg, st, "model", t)[0] for t in st.textures}


def _qualifying(ctx: Context, textures: Sequence[str], far: str) -> tuple[list[str], list[str]]:
    keep, skipped = [], []
    for t in textures:
        if ctx.images(t, far, "reference"):
            keep.append(t)
        else:
            skipped.append(f"texture {t} left out of the classification: no captured reference images at {far} "
                           "(the best case needs them, and the three cases share one set of classes)")
    return keep, skipped


def classification_run(ctx: Context, textures: Sequence[str], far: str = _FAR,
                       near: str | None = None) -> ClassificationRun:
    """Run the best, model-based and naive cases, and the case of every registered prediction method
    with a recognition case that runs (:func:`pbrtex.evaluation.methods.recognition_cases`; e.g.
    ``render``: references rendered, :mod:`pbrtex.evaluation.rendered`); cached per context.

    Parameters
    ----------
    ctx : Context
    textures : sequence of str
        Candidate classes (textures without captured references at ``far``
        are left out, with a message in ``skipped``).
    far : str
        Distance label of the test images (thesis: B).
    near : str or None
        None: same distance (6.4.1/6.4.2, model from ``far``'s CPS); else the
        label of the photometric set the model is predicted from (6.4.3/6.4.4).

    Raises
    ------
    ValueError
        Bad images or sets, naming texture, distance and tilt (see module doc).
    """
    cfg = recognition_config(ctx.config)

    def compute() -> ClassificationRun:
        keep, skipped = _qualifying(ctx, textures, far)
        if not keep:
            raise ValueError(f"no texture has captured reference images at {far}: the best case has no "
                             "classes")
        st = _setup(ctx, cfg, keep, far, near)
        cases = {}
        extra = methods.recognition_cases(ctx, keep)
        for case in CASES + tuple(c for c, _ in extra):
            if case == "best":
                st_b = _setup(ctx, cfg, keep, far, None)
                cases[case] = ctx.memo(("rec_case", "best", st_b.run_key, repr(cfg)),
                                       lambda: _case(ctx, cfg, st_b, "best"))
            else:
                cases[case] = _case(ctx, cfg, st, case)
        d = far if near is None else near
        used = {k: n for k in ("axis", "sense") if (n := cfg.tilt_estimator(k)) is not None}
        return ClassificationRun(setup=st, cases=cases, skipped=skipped, predictions=dict(extra),
                                 case_notes={c: methods.recognition_note(n, d, far) for c, n in extra},
                                 case_titles={c: methods.case_title(n) for c, n in extra},
                                 estimates=run_estimates(ctx, cfg, st, _model_sources(ctx, cfg, st)),
                                 estimators=used)

    return ctx.memo(("rec_run", tuple(textures), far, near, repr(cfg), float(ctx.config["naive_tilt_deg"]),
                     ctx.config.get("elevation_deg")), compute)


_CAPTION = {
    "table_6_7": ("Texture and illuminant classification rates (%) for the best, model-based and naive cases when "
                  "the photometric sets from distance B create the references for distance B (thesis Table 6.7, "
                  "experiments 6.4.1 and 6.4.2). Per texture over its test sub-images; Overall pools all. "
                  "Illuminant: the nearest reference's tilt equals the reference tilt nearest to the true tilt."),
    "table_6_8": ("Texture and illuminant classification rates (%) for the best, model-based and naive cases when "
                  "the direct image prediction creates the references for distance B from the photometric sets "
                  "from distance A (thesis Table 6.8, experiments 6.4.3 and 6.4.4); the naive reference is "
                  "captured at A. Per texture over its test sub-images; Overall pools all."),
}


def _classification_result(ctx: Context, exp: Experiment, name: str, near: str | None, part: str) -> Result:
    cfg = recognition_config(ctx.config)
    ts = ctx.textures_for(exp.requires)
    run = classification_run(ctx, ts, _FAR, near)
    groups = {t: ctx.group(t) for t in run.setup.textures}
    notes = run_notes(run, cfg)
    cap = _CAPTION[name]
    for n in run.predictions.values():
        cap += methods.recognition_caption(ctx, n, near)
    table = Table(name, classification_table(run, groups), caption=cap, notes=notes, key=("texture",))
    tables = [table]
    figures: list[Figure] = []
    fig_stem = name.replace("table", "fig")
    draw = bool(ctx.figure_textures(run.setup.textures))  # config figure_textures = []: no figures
    if part == "texture":
        detail = detail_frame(run)
        tables.append(Table(f"{name}_detail", detail, caption="One row per case and test sub-image. " + table.caption,
                            notes=notes, key=("case", "texture", "tilt_deg", "cell")))
        tables.append(Table(f"{name}_confusion_detail", confusion_long(run, run_cases(run), "texture"),
                            caption="Texture confusion counts (rows: true texture).", key=("case", "kind", "true", "predicted")))
        tables.append(Table(f"{name}_separability", separability_frame(run),
                            caption="Per case and texture, in the space the 1-NN decides in (standardised, "
                                    "selected features, mean references): margin = distance to the nearest "
                                    "reference of another texture minus distance to the nearest of its own "
                                    "(median over the test sub-images; margin_positive: % > 0); "
                                    "nearest_texture: the texture of least Fisher ratio |mu_a - mu_b|^2 / "
                                    "(s_a^2 + s_b^2) over the test vectors, fisher_nearest its value.",
                            notes=notes, key=("case", "texture")))
        if draw:
            figures.append(Figure(f"{fig_stem}_confusion", _fig.lazy(confusion_figure,
                f"Texture confusion ({'same distance B' if near is None else 'A predicted to B'})",
                confusion_panels(run, run_cases(run), "texture"))))
    else:
        tables.append(Table(f"{name}_tilt", tilt_table(run),
                            caption="Illuminant (and texture) classification rate (%) per true test tilt; "
                                    "true_bin_deg is the reference tilt nearest to it; opposite: % of estimates "
                                    "180 deg from it (contrast, homogeneity and energy do not change when an image "
                                    "is negated or turned by 180 deg, so light from τ and τ + 180° is told apart "
                                    "only through what breaks that symmetry: shadows, asymmetric relief, albedo "
                                    "correlated with slope, the grey encoding).",
                            notes=notes, key=("case", "tilt_deg")))
        tables.append(Table(f"{name}_tilt_confusion_detail", confusion_long(run, tilt_cases(run), "tilt"),
                            caption="Illuminant confusion counts (rows: reference tilt nearest to the true tilt).",
                            key=("case", "kind", "true", "predicted")))
        if draw:
            figures.append(Figure(f"{fig_stem}_tilt_confusion", _fig.lazy(confusion_figure,
                f"Illuminant tilt confusion ({'same distance B' if near is None else 'A predicted to B'})",
                confusion_panels(run, tilt_cases(run), "tilt"), label="tilt bin")))
        if draw and near is None:
            figures.append(Figure("fig_6_11", _fig.lazy(tilts_figure, run.setup)))
    return Result(tables=tables, figures=figures, skipped=list(run.skipped))


def _shared(requires: frozenset[str]) -> Callable[[Context], None]:
    """Client side, before the texture jobs: the shapes of the classes' far test images (the
    sub-image size depends on all of them) and whether the run renders (the render case)."""
    def shared(ctx: Context) -> None:
        methods.decide(ctx)
        for t in _qualifying(ctx, ctx.textures_for(requires), _FAR)[0]:
            if ctx.images(t, _FAR, "test"):
                image_shape(ctx, t, _FAR)
    return shared


def _prepare(requires: frozenset[str], near: str | None, cases: tuple[str, ...], tests: bool
             ) -> Callable[[Context, str], None]:
    """Texture stage: every feature vector of one class that ``cases`` (and, with ``tests``,
    the test set) of the run will ask for.  The model case renders CPS results and the render
    case renders the recovered surface (the ``cps`` job, with the prediction experiments; the
    render case only where :func:`classification_run` runs it); the others read captured
    images only."""
    def prepare(ctx: Context, texture: str) -> None:
        cfg = recognition_config(ctx.config)
        keep, _ = _qualifying(ctx, ctx.textures_for(requires), _FAR)
        if texture not in keep:
            return
        st = _setup(ctx, cfg, keep, _FAR, near)
        for sc, src, tilt, which in _asked(ctx, cfg, keep, st, cases, texture):
            _features(ctx, cfg, sc, src, tilt, which)
        if tests:
            for tilt in st.test_tilts[texture]:
                _features(ctx, cfg, st, ("captured", texture, _FAR), tilt, "cells")
            if cfg.tilt_estimator("axis") is not None:
                axis_estimates(ctx, cfg, st, texture)
        if "model" in cases and cfg.tilt_estimator("sense") is not None:
            sense_estimates(ctx, cfg, st, texture, _case_sources(ctx, cfg, st, "model", texture)[0])
    return prepare


def _asked(ctx: Context, cfg: RecognitionConfig, keep: Sequence[str], st: Setup, cases: tuple[str, ...], texture: str
           ) -> Iterator[tuple[Setup, tuple, float, Any]]:
    """The feature vectors of class ``texture`` that ``cases`` (with ``"model"``: and every prediction
    method's case) ask for, in the order :func:`_prepare` computes them: ``(setup, source, tilt,
    which)`` of :func:`_features` (its references, then its training images)."""
    extra = tuple(c for c, _ in methods.recognition_cases(ctx, keep)) if "model" in cases else ()
    for case in cases + extra:
        sc = _setup(ctx, cfg, keep, _FAR, None) if case == "best" else st
        ref_src, refs, tr_src, trains, _ = _case_sources(ctx, cfg, sc, case, texture)
        for tilt in refs:
            yield sc, ref_src, tilt, _reference_which(cfg)
        for tilt in trains:
            yield sc, tr_src, tilt, ("draw", cfg.training_subimages, case)


def reference_requests(ctx: Context, texture: str) -> list[tuple[str, str, str, list[NDArray[np.float64]], bool]]:
    """What the ``cps`` stage of the run's recognition experiments will ask the batched prediction
    methods for (:func:`pbrtex.evaluation.rendered.register_requests`): the references and training
    images of each prediction method's case (e.g. ``render``: ``("rendered", t, near, far)`` at the
    reference and training tilts, at the test elevation) whose features are neither in the memo nor
    in the store, through :func:`~pbrtex.evaluation.recognition.images.prediction_requests`.  Bad data
    asks nothing further (the stage meets it; nothing is raised here)."""
    cfg = recognition_config(ctx.config)
    asks: list[tuple[tuple, float, float]] = []
    for eid in ctx.experiments:
        if eid not in _CPS_STAGES or ctx.missing(texture, _CPS_STAGES[eid][0]):
            continue
        requires, near = _CPS_STAGES[eid]
        try:
            keep, _ = _qualifying(ctx, ctx.textures_for(requires), _FAR)
            if texture not in keep:
                continue
            for sc, src, tilt, which in _asked(ctx, cfg, keep, _setup(ctx, cfg, keep, _FAR, near), ("model",), texture):
                keys = _feature_keys(cfg, sc, src, tilt, which)
                if methods.method_of_source(src[0]) is not None and not all(ctx.cached(k) or _ren.stored(ctx, k)
                                                                           for k in keys):
                    asks.append((src, sc.elevation_deg, tilt))
        except (ValueError, PbrtexIOError):
            continue
    return prediction_requests(asks)


def _stages(requires: frozenset[str], near: str | None) -> tuple[tuple[str, Callable[[Context, str], None]], ...]:
    return (("cps", _prepare(requires, near, ("model",), False)),
            ("images", _prepare(requires, near, tuple(c for c in CASES if c != "model"), True)))


def _run_6_4_1(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_1, "table_6_7", None, "texture")


def _run_6_4_2(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_2, "table_6_7", None, "illuminant")


def _run_6_4_3(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_3, "table_6_8", _NEAR, "texture")


def _run_6_4_4(ctx: Context) -> Result:
    return _classification_result(ctx, EXP_6_4_4, "table_6_8", _NEAR, "illuminant")


EXP_6_4_1 = register(Experiment("6.4.1", "Texture classification, photometric and test images at the same distance",
                                frozenset({"B"}), _run_6_4_1, "Table 6.7 (texture), confusion matrices",
                                stages=_stages(frozenset({"B"}), None),
                                shared=_shared(frozenset({"B"}))))
EXP_6_4_2 = register(Experiment("6.4.2", "Illuminant estimation, photometric and test images at the same distance",
                                frozenset({"B"}), _run_6_4_2, "Table 6.7 (illuminant), Fig. 6.11",
                                stages=_stages(frozenset({"B"}), None),
                                shared=_shared(frozenset({"B"}))))
EXP_6_4_3 = register(Experiment("6.4.3", "Texture classification, photometric set at A, test images at B",
                                frozenset({"A", "B"}), _run_6_4_3, "Table 6.8 (texture), confusion matrices",
                                stages=_stages(frozenset({"A", "B"}), _NEAR),
                                shared=_shared(frozenset({"A", "B"}))))
EXP_6_4_4 = register(Experiment("6.4.4", "Illuminant estimation, photometric set at A, test images at B",
                                frozenset({"A", "B"}), _run_6_4_4, "Table 6.8 (illuminant)",
                                stages=_stages(frozenset({"A", "B"}), _NEAR),
                                shared=_shared(frozenset({"A", "B"}))))

#: Per recognition experiment, its ``requires`` and near distance (the ``cps`` stage of :func:`_stages`).
_CPS_STAGES = {e.id: (e.requires, n) for e, n in ((EXP_6_4_1, None), (EXP_6_4_2, None), (EXP_6_4_3, _NEAR),
                                                  (EXP_6_4_4, _NEAR))}
_ren.register_requests(reference_requests)
