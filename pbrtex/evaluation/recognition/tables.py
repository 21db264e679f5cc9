"""Tables of the recognition experiments (Tables 6.7, 6.8) and of appendix A (A.1, A.2)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ... import features, registry
from ...conventions import tilt_difference, tilt_key_deg
from .config import RecognitionConfig
from .runs import ClassificationRun

__all__ = ["TABLE_COLUMNS", "CASES", "run_cases", "tilt_cases", "confusion",
           "classification_table", "estimator_columns", "estimator_note", "detail_frame", "run_notes", "confusion_long", "separability_frame", "best_below_model_note", "tilt_table", "tilt_error_table",
           "appendix_classification_table"]

#: Columns of ``table_6_7`` and ``table_6_8`` (percent).
TABLE_COLUMNS = ["texture", "group", "best_texture", "best_illuminant", "model_texture",
                 "model_illuminant", "naive_texture"]
#: The three reference sets compared (thesis Fig. 6.12).
CASES = ("best", "model", "naive")


def run_cases(run: ClassificationRun) -> tuple[str, ...]:
    """The cases of a run, in table order (:data:`CASES`, then those of the prediction methods)."""
    return tuple(c for c in (*CASES, *run.predictions) if c in run.cases)


def tilt_cases(run: ClassificationRun) -> tuple[str, ...]:
    """The cases of a run that estimate the tilt (all but ``naive``)."""
    return tuple(c for c in run_cases(run) if c != "naive")


def _pct(x: ArrayLike) -> float:
    a = np.asarray(x, dtype=bool)
    return float(100.0 * a.mean()) if a.size else float("nan")


def _std(x: NDArray[np.float64]) -> float:
    return float(np.std(x, ddof=1)) if x.size > 1 else (0.0 if x.size else float("nan"))


def confusion(true: ArrayLike, pred: ArrayLike, classes: Sequence[Any]) -> NDArray[np.int64]:
    """Counts ``M[i, j]`` of samples of class ``classes[i]`` predicted as ``classes[j]``.

    Raises
    ------
    ValueError
        A label not in ``classes`` or lengths that differ.
    """
    t, p = list(true), list(pred)
    if len(t) != len(p):
        raise ValueError(f"true and pred differ in length ({len(t)} vs {len(p)})")
    index = {c: i for i, c in enumerate(classes)}
    m = np.zeros((len(classes), len(classes)), dtype=np.int64)
    for a, b in zip(t, p):
        if a not in index or b not in index:
            raise ValueError(f"label {a if a not in index else b!r} is not one of the classes {list(classes)}")
        m[index[a], index[b]] += 1
    return m


def classification_table(run: ClassificationRun, groups: Mapping[str, str]) -> pd.DataFrame:
    """Table 6.7 / 6.8: :data:`TABLE_COLUMNS`, then ``{case}_texture``, ``{case}_illuminant`` of each
    prediction method's case (``render`` for "ren"), one row per texture then ``Overall``.

    Percentages of the test sub-images of each texture; ``Overall`` (group
    ``all``) pools every test sub-image.
    """
    s = {c: r.samples for c, r in run.cases.items()}
    cases = run_cases(run)
    est = run.estimates

    def rates(pick: Any) -> dict[str, float]:
        row = {}
        for c in cases:
            part = s[c].loc[pick(s[c])]
            row[f"{c}_texture"] = _pct(part["texture_correct"])
            if c != "naive":
                row[f"{c}_illuminant"] = _pct(part["illuminant_correct"])
                row[f"{c}_axis"] = _pct(part["axis_correct"])
                row[f"{c}_opposite"] = _pct(part["opposite"])
        if est is not None:
            e = est.loc[pick(est)]
            row["axis_estimate_axis"] = _pct(e["axis_estimate_right"])
            row["axis_identifiable"] = _pct(e["axis_identifiable"])
            if "sense" in run.estimators:
                row["sense_right"] = _pct(e["sense_right"])
                row["sense_undecided"] = _pct(e["sense"].to_numpy() == 0)
        return row

    rows = [{"texture": t, "group": groups[t], **rates(lambda f, t=t: f["texture"] == t)} for t in run.setup.textures]
    rows.append({"texture": "Overall", "group": "all", **rates(lambda f: np.ones(len(f), bool))})
    extra = [f"{c}_{what}" for c in cases if c in run.predictions for what in ("texture", "illuminant")]
    return pd.DataFrame(rows, columns=TABLE_COLUMNS + extra + estimator_columns(run))


def estimator_columns(run: ClassificationRun) -> list[str]:
    """The columns of Tables 6.7 / 6.8 after the thesis' (issue 21): per tilt case ``{case}_axis``
    (1-NN estimate right modulo 180°) and ``{case}_opposite`` (180° off), then the axis estimator's
    ``axis_estimate_axis`` and ``axis_identifiable`` and the sense estimator's ``sense_right``,
    ``sense_undecided`` (where configured)."""
    cols = [f"{c}_{what}" for c in tilt_cases(run) for what in ("axis", "opposite")]
    if run.estimates is not None:
        cols += ["axis_estimate_axis", "axis_identifiable"]
        if "sense" in run.estimators:
            cols += ["sense_right", "sense_undecided"]
    return cols


def estimator_note(run: ClassificationRun) -> str:
    """The tables' note on the columns of :func:`estimator_columns`."""
    text = ("*_axis: 1-NN tilt estimate equal to the true bin modulo 180 deg; *_opposite: 180 deg from it")
    if "axis" in run.estimators:
        text += (f"; axis_estimate_axis: {run.estimators['axis']} ({registry.TILT_ESTIMATORS.get(run.estimators['axis']).description}) "
                 "on each test sub-image, right when its nearest reference axis (reference tilts mod 180 deg) is "
                 "the true tilt's; axis_identifiable: the estimator calls the axis identifiable")
    if "sense" in run.estimators:
        st = run.setup
        src = f"CPS at {st.far} relit" if st.near is None else f"direct prediction from {st.near}'s CPS"
        text += (f"; sense: {run.estimators['sense']} against the model's predictions ({src}) under the axis "
                 "estimate and its opposite: sense_right = decided and within 90 deg of the true tilt, "
                 "sense_undecided = not identifiable")
    return text


def detail_frame(run: ClassificationRun) -> pd.DataFrame:
    """The ``*_detail`` table: every case's samples, one after another, with the estimators' columns
    of each test sub-image (the same in every case)."""
    parts = []
    for c in run_cases(run):
        f = run.cases[c].samples
        if run.estimates is not None:
            e = run.estimates
            f = f.assign(**{k: e[k].to_numpy() for k in ("axis_estimate_deg", "axis_identifiable",
                                                          "axis_estimate_right", "sense", "sense_right")})
        parts.append(f)
    return pd.concat(parts, ignore_index=True)


def run_notes(run: ClassificationRun, cfg: RecognitionConfig) -> list[str]:
    """The notes of Tables 6.7 / 6.8: sub-images, features, references, training sets, per case its SFS."""
    st = run.setup
    n_test = len(run.cases["model"].samples)
    tilts = sorted({tilt_key_deg(x) for v in st.test_tilts.values() for x in v})
    notes = [
        f"sub-images {st.size}x{st.size} px, grid at most {cfg.grid[0]}x{cfg.grid[1]} per image "
        f"(centred, disjoint); {n_test} test sub-images of {len(st.textures)} textures at test tilts "
        f"{tilts} deg, elevation {st.elevation_deg:g} deg",
        _features_note(run, cfg),
        f"references at tilts {[f'{x:g}' for x in st.reference_tilts_deg]} deg "
        f"(reference_features={cfg.reference_features}); SFS training sets: "
        f"{cfg.training_subimages} sub-images per texture and training tilt "
        f"{[f'{x:g}' for x in st.training_tilts_deg]} deg, drawn with seed {cfg.seed}; naive reference at "
        f"tilt {st.naive_tilt_deg:g} deg at {st.far if st.near is None else st.near}",
        ("model: CPS at " + (f"{st.far} relit ({st.far}{st.far})" if st.near is None else
                              f"{st.near} predicted to {st.far} by direct image prediction (ima{st.near}{st.far})")),
    ]
    notes += [run.case_notes[c] for c in run.predictions if c in run.cases and c in run.case_notes]
    notes.append(estimator_note(run))
    for c, r in run.cases.items():
        notes.append(f"{c}: {r.n_references} references, {r.n_training} training sub-images; SFS selected "
                     f"{len(r.selected)} feature(s) {list(r.selected)} (training error "
                     f"{100 * r.training_error:.2f}%)")
        notes += r.notes
    notes += run.skipped
    below = best_below_model_note(run.cases)
    return notes + ([below] if below else [])


def best_below_model_note(cases: Mapping[str, Any]) -> str | None:
    """The note of a run whose best case recognises fewer test sub-images than its model case (None if
    not, or without both cases): the two rates and both SFS outcomes."""
    if not {"best", "model"} <= set(cases):
        return None
    b, m = cases["best"], cases["model"]
    rb, rm = (_pct(c.samples["texture_correct"]) for c in (b, m))
    if not rb < rm:
        return None
    return (f"best < model ({rb:.2f} vs {rm:.2f} %): the best case is not an upper bound of this protocol (SFS "
            f"and 1-NN on few sub-images): its SFS stops at {len(b.selected)} feature(s) with training error "
            f"{100 * b.training_error:.2f}%, the model's at {len(m.selected)} ({100 * m.training_error:.2f}%)")


def confusion_long(run: ClassificationRun, cases: Sequence[str], kind: str) -> pd.DataFrame:
    """Confusion counts in long form (``case, kind, true, predicted, count``) of ``kind`` ``"texture"`` or ``"tilt"``."""
    rows = []
    for c in cases:
        s = run.cases[c].samples
        if kind == "texture":
            true, pred, classes = s["texture"], s["predicted_texture"], list(run.setup.textures)
        else:
            true, pred = s["true_bin_deg"], s["predicted_tilt_deg"]
            classes = [round(float(x) % 360.0, 6) for x in run.setup.reference_tilts_deg]
        m = confusion(true, pred, classes)
        for i, a in enumerate(classes):
            for j, b in enumerate(classes):
                rows.append({"case": c, "kind": kind, "true": a, "predicted": b, "count": int(m[i, j])})
    return pd.DataFrame(rows, columns=["case", "kind", "true", "predicted", "count"])


def separability_frame(run: ClassificationRun) -> pd.DataFrame:
    """Every case's separability table (:class:`~.runs.CaseResult` ``separability``), a ``case`` column first."""
    parts = [c.separability.assign(case=name) for name, c in ((n, run.cases[n]) for n in run_cases(run))
             if c.separability is not None]
    if not parts:
        return pd.DataFrame(columns=["case"])
    df = pd.concat(parts, ignore_index=True)
    return df[["case", *[c for c in df.columns if c != "case"]]]


def tilt_table(run: ClassificationRun) -> pd.DataFrame:
    """Per case and true test tilt: illuminant and texture rates (%) and the share of opposite estimates."""
    rows = []
    for c in tilt_cases(run):
        s = run.cases[c].samples
        for tilt, part in s.groupby("tilt_deg", sort=True):
            diff = np.degrees(tilt_difference(np.radians(part["predicted_tilt_deg"].to_numpy(float)),
                                              np.radians(part["true_bin_deg"].to_numpy(float))))
            rows.append({"case": c, "tilt_deg": float(tilt), "true_bin_deg": float(part["true_bin_deg"].iloc[0]),
                         "n": len(part), "illuminant": _pct(part["illuminant_correct"]),
                         "opposite": _pct(np.abs(diff - 180.0) < 1e-6),
                         "texture": _pct(part["texture_correct"])})
    return pd.DataFrame(rows, columns=["case", "tilt_deg", "true_bin_deg", "n", "illuminant", "opposite", "texture"])


def tilt_error_table(per_texture: pd.DataFrame) -> pd.DataFrame:
    """Table A.1 from per-texture errors (columns ``appendix_group``,
    ``mean_abs_error_deg``, ``rms_error_deg``): rows ``mean_abs_error_deg``
    (the thesis' numbers) and ``rms_error_deg``, then (issue 21) those of the
    optional columns ``mean_axis_error_deg`` (the same estimate modulo 180°)
    and ``estimator_axis_error_deg`` (the axis estimator's); columns mean and
    sample std over the textures of each group (NaN for an empty group)."""
    rows = []
    extra = [m for m in ("mean_axis_error_deg", "estimator_axis_error_deg") if m in per_texture]
    for measure in ("mean_abs_error_deg", "rms_error_deg", *extra):
        row = {"measure": measure}
        for g in ("isotropic", "anisotropic", "overall"):
            v = per_texture[measure].to_numpy(float) if g == "overall" else \
                per_texture.loc[per_texture["appendix_group"] == g, measure].to_numpy(float)
            row[f"{g}_avg"] = float(np.mean(v)) if v.size else float("nan")
            row[f"{g}_std"] = _std(v)
        rows.append(row)
    return pd.DataFrame(rows, columns=["measure", "isotropic_avg", "isotropic_std", "anisotropic_avg",
                                       "anisotropic_std", "overall_avg", "overall_std"])


def appendix_classification_table(samples: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Table A.2 from the per-test results of each set (``isotropic``, ``all``)."""
    rows = []
    label = {"isotropic": "Isotropic textures", "all": "All textures"}
    for name, s in samples.items():
        err = s["abs_error_deg"].to_numpy(float)
        rows.append({"set": label.get(name, name), "texture_classification": _pct(s["texture_correct"]),
                     "tilt_error_avg": float(np.mean(err)) if err.size else float("nan"),
                     "tilt_error_std": _std(err), "n_textures": int(s["texture"].nunique()), "n_test": len(s)})
    return pd.DataFrame(rows, columns=["set", "texture_classification", "tilt_error_avg", "tilt_error_std",
                                       "n_textures", "n_test"])


def _features_note(run: Any, cfg: Any) -> str:
    """The caption's line on the features: the thesis' GLCM protocol, or the chosen families."""
    st = run.setup
    grey = (f"{cfg.grey} grey / {st.white:g} (white radiance), {cfg.encoding} encoding; pixels flagged by CPS "
            "or NaN excluded")
    if tuple(cfg.features) == features.DEFAULT_FAMILIES:
        return (f"GLCM: {len(st.names)} features = contrast, homogeneity, energy x angles "
                f"{[int(a) for a in cfg.angles_deg]} deg x distances {list(st.distances)} px (thesis 1..58 limited "
                f"to < sub-image size); {cfg.levels} levels of {grey} from the pairs")
    fams = "; ".join(f"{name} ({registry.FEATURE_FAMILIES.get(name).description}; options {opts})"
                     for name, opts in st.families)
    return f"features: {len(st.names)} from the families {fams}; {grey}"
