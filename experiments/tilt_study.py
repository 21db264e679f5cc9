"""Tilt study (project issue 21): what could have given the thesis its tilt rates.

With the camera looking straight down, the image of a surface S lit from τ + 180° is the image of
S turned by 180° lit from τ, turned back; GLCM contrast, homogeneity and energy do not change when
an image is turned by 180°, so for surface populations that are unchanged (statistically) by a
180° turn the thesis' features cannot tell τ from τ + 180°.  Here the best case's illuminant rate
is about 45 % and the model's about 38 % (thesis 97.06 % and 70.15 %); the 1-NN estimate is right
*modulo 180°* far more often.  Whatever gave the thesis its rates broke the symmetry; this script
renders one rig per candidate and evaluates it (``pbrtex evaluate``: Tables 6.7, 6.8, A.1 with the
tilt estimators of ``config["recognition"]["tilt_estimators"]``):

``ideal``                      the rig as given;
(a) the rig — each an uncorrected asymmetry (``config["flatfield"] = "none"``) and its ``_flatfield`` twin (the
same render with the flat-field correction, ``"common"``); the flat fields are recorded in every such render.
Strengths are chosen so that the irradiance at the sample changes by about ±10 % and ±30 % with the lamp's
position, as ``lamp_power``'s ε; the asymmetries point at τ0 = 55° (``LAMP_PHASE_DEG``: both reference axes
10°/190° and 100°/280° get the same asymmetry ±cos 45°):
``lamp_power_0.1``, ``_0.3``   unequal lamps: ``[lamp_power]`` gain ``1 + ε cos(τ − 55°)`` (directional lamps);
``point_lamps``, ``spot_lamps`` the controls of the finite-lamp rows: point lamps at R (below) / spots at R
                               (cutoff 40°, beam 5°) on the nominal circle, aimed at the sample (symmetric);
``offset_0.06``, ``_0.18``     the sample off the axis of the point lamps' circle: ``[lamp_offset]`` the circle
                               centred 0.06 R / 0.18 R from the sample toward 55° (irradiance on the sample
                               ``≈ 1 − 3 cos(55°) f cos(τ − 55°)``: 0.90–1.11 / 0.73–1.33 of the nominal at
                               B's centre over the test tilts; the light direction there up to 3.5° / 10.4° off);
``distance_0.05``, ``_0.15``   per-position lamp distance: ``[lamp_distance]`` ``R_τ = R (1 + ε cos(τ − 55°))``,
                               ±5 % / ±15 % of R (irradiance ``(R/R_τ)²``: 0.91–1.11 / 0.76–1.38);
``aim_3``, ``aim_8``           spots aimed off the sample: ``[lamp_aim]`` every spot's axis turned 3° / 8° toward
                               the azimuth 55°: the beam's linear falloff (1/35 per degree beyond 5°) moves
                               across the field, whose min/mean at B ranges over 0.60–0.74 / 0.54–0.79 with the
                               lamp's position (0.66–0.68 for ``spot_lamps``); the centre's irradiance is the
                               same for every lamp (0.91 of E at 8°);
``colour_0.1``, ``_0.3``       uncorrected lamp colour: ``[lamp_colour]`` factors
                               ``1 + ε (1, 0, −1) cos(τ − 55°)`` (the lamp at 55° warmer, the opposite one
                               cooler, channel mean 1; directional lamps), not recorded as ``light_colour``, so
                               only a flat field divides it out;
R, the finite lamps' distance, is 2.6 widths of the farthest view (``LAMP_DISTANCE_VIEWS``; 5 world units on the
default rig, as ``experiments/capture_effects.py``'s ``lamps``, 21.2 on the thesis rig).
(b) the protocol (the ``ideal`` render, ``config["recognition"]["reference_features"]``)
``same_cell``                  each test sub-image against the reference images' same cell: the same
                               physical patch (a fingerprint);
``centre``, ``whole``          the reference from the centre cell / one window over the whole image;
``disjoint``                   each test sub-image against the mean of the *other* cells (no shared patch);
(c) the surfaces
``relief``                     the isotropic textures replaced by the skewed reliefs T26–T29
                               (``scenes/relief.toml``: grit, pits, flakes, sandpaper; cycling);
``polar``                      the polar reliefs T30–T32 added to the textures (``scenes/polar.toml``).

Outputs in ``--out``: ``renders/<render>/`` (datasets; the two ``lamp_power`` evaluations of one
spread share a render, the protocol variants share ``ideal``'s), ``<configuration>/`` (the
``pbrtex evaluate`` results, with ``table_6_7_detail.csv``: every 1-NN and estimator answer),
``tilt_study.csv`` and ``.md`` (one row per configuration, ``ideal`` first, then ``thesis``),
``tilt_study.png`` and ``manifest.json``.  A rerun skips every configuration whose results are
complete for the same rig and evaluation config (a render resumes where it stopped).

Columns (percent, degrees): ``best_illuminant_B``, ``model_illuminant_B`` (Table 6.7 Overall),
``model_illuminant_AB`` (Table 6.8); ``best_axis_B``, ``model_axis_B`` (the same 1-NN estimates
right modulo 180°); ``opposite_share`` (best case at B: the share of 1-NN estimates 180° from the
true bin) and ``model_opposite_B``; ``axis_estimate_axis_B`` (the axis estimator on each test
sub-image, same tolerance); ``sense_right_B``, ``sense_undecided_B`` (the sense estimator against the
relit CPS at B), ``sense_right_skewed`` (the same over T26–T32; NaN without them);
``tilt_error_isotropic``, ``tilt_error_anisotropic`` (Table A.1), ``tilt_axis_error_isotropic``
(appendix A's estimate modulo 180°), ``axis_error_isotropic`` (the axis estimator on appendix A's
patches); ``best_texture_B``, ``model_texture_B`` for context.

``--quick``: the default rig (96 px, 12 test tilts) with four textures (T1, T5 isotropic, T11
directional, T15 rough) at 16 spp — 17 minutes on the shared 2 cores (renders 1.5–2 min each,
evaluations about 1 min each).  The full run (``RIG`` default ``scenes/thesis.toml``: 408 px, nine
textures) renders four rigs of nine thesis-size textures — about 4 × 9/25 of the 25-texture thesis
render's hour (docs/RESULTS.md), 1.5 h — and evaluates ten configurations (recognition and appendix
A only, no rendered predictions: 5–10 min each): about 3 hours on 2 quiet cores, not yet run.

Usage::

    python experiments/tilt_study.py --quick --out runs/tilt-quick
    python experiments/tilt_study.py scenes/thesis.toml --out runs/tilt --workers 2
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import click
import numpy as np
import pandas as pd

from pbrtex import io
from pbrtex.rig import Rig, RigError, load_rig
from study_runs import RELIEF_TEXTURES, check_size, merge, parse_ids, pyplot, relief_textures, render_and_evaluate, \
    results_frame, write_outputs

HERE = Path(__file__).resolve().parent
SCENES = HERE.parent / "scenes"

#: Phase of the rig asymmetries' laws: halfway between the reference axes 10° and 100°.
LAMP_PHASE_DEG = 55.0
#: The finite lamps' distance R in widths of the rig's farthest view.
LAMP_DISTANCE_VIEWS = 2.6
#: Strengths of the rig asymmetries (module doc): lamp power ε, offset in units of R, distance spread ε,
#: aim error in degrees, colour ε.
STRENGTHS = {"lamp_power": (0.1, 0.3), "offset": (0.06, 0.18), "distance": (0.05, 0.15), "aim": (3, 8),
             "colour": (0.1, 0.3)}
#: The spots of ``spot_lamps`` and ``aim_*``: half-angles (degrees) of the cutoff and the full beam.
SPOT_DEG = {"cutoff_deg": 40.0, "beam_width_deg": 5.0}
#: ``--quick``: the default rig with few textures, fewer samples.
QUICK = {"name": "tilt_quick", "textures": ["T1", "T5", "T11", "T15"], "spp": 16}
#: Textures of the full run: three of every group (as experiments/error_budget.py).
FULL_TEXTURES = ("T1", "T5", "T8", "T11", "T12", "T14", "T15", "T18", "T20")
#: The experiments evaluated (Tables 6.7, 6.8, A.1).
EXPERIMENTS = "6.4.1,6.4.2,6.4.3,6.4.4,A.4.1"

COLUMNS = ("best_illuminant_B", "model_illuminant_B", "model_illuminant_AB", "best_axis_B", "model_axis_B",
           "opposite_share", "model_opposite_B", "axis_estimate_axis_B", "sense_right_B", "sense_undecided_B",
           "sense_right_skewed", "tilt_error_isotropic", "tilt_error_anisotropic", "tilt_axis_error_isotropic",
           "axis_error_isotropic", "best_texture_B", "model_texture_B")
#: The thesis' values (X. Lladó, Tables 6.7, 6.8, A.1; NaN: not reported).
THESIS = {"best_illuminant_B": 97.06, "model_illuminant_B": 70.15, "model_illuminant_AB": 66.80,
          "tilt_error_isotropic": 5.96, "tilt_error_anisotropic": 59.61, "best_texture_B": 100.0,
          "model_texture_B": 97.04}


@dataclass(frozen=True)
class Configuration:
    """One row of the study: rig overrides (its render) and evaluation-config overrides."""

    name: str
    render: str
    rig: dict[str, Any] = field(default_factory=dict)
    evaluation: dict[str, Any] = field(default_factory=dict)
    what: str = ""


#: The polar reliefs (``scenes/polar.toml``): relief that a 180° turn changes.
POLAR_TEXTURES = ("T30", "T31", "T32")


def lamp_distance(rig: Rig) -> float:
    """R of the finite-lamp configurations: :data:`LAMP_DISTANCE_VIEWS` widths of the rig's farthest view."""
    return LAMP_DISTANCE_VIEWS * float(rig.view_size(rig.labels[-1])[1])


def _twins(name: str, rig: dict[str, Any], what: str) -> list[Configuration]:
    """An asymmetry not corrected and its ``_flatfield`` twin (one render, flat fields recorded)."""
    return [Configuration(name, name, rig, {"flatfield": "none"}, f"(a) {what}, not corrected"),
            Configuration(f"{name}_flatfield", name, rig, {"flatfield": "common"}, f"(a) {what}, flat-field corrected")]


def study_configurations(textures: list[str], distance: float = 5.0) -> list[Configuration]:
    """Every configuration of the study, ``ideal`` first (module doc); ``distance``: the finite lamps' R."""
    out = [Configuration("ideal", "ideal", what="the rig as given")]
    directional = {"kind": "directional", "flat_fields": True}
    point = {"kind": "point", "distance": distance, "flat_fields": True}
    spot = {"kind": "spot", "distance": distance, **SPOT_DEG, "flat_fields": True}
    phase = LAMP_PHASE_DEG
    a = math.radians(phase)
    for eps in STRENGTHS["lamp_power"]:
        out += _twins(f"lamp_power_{eps:g}", {"lamp_power": {"spread": eps, "phase_deg": phase}, "lamps": directional},
                      f"unequal lamps, gain 1 + {eps:g} cos(tilt - {phase:g} deg)")
    out += _twins("point_lamps", {"lamps": point}, f"point lamps at R = {distance:.3g} on the nominal circle")
    out += _twins("spot_lamps", {"lamps": spot}, f"spots at R = {distance:.3g} (cutoff 40, beam 5 deg), aimed at "
                                                 "the sample")
    for f in STRENGTHS["offset"]:
        d = f * distance
        out += _twins(f"offset_{f:g}", {"lamps": point, "lamp_offset": {"dx": d * math.cos(a), "dy": d * math.sin(a)}},
                      f"point lamps' circle centred {f:g} R ({d:.3g}) off the sample toward {phase:g} deg")
    for eps in STRENGTHS["distance"]:
        out += _twins(f"distance_{eps:g}", {"lamps": point, "lamp_distance": {"spread": eps, "phase_deg": phase}},
                      f"point lamps at R (1 + {eps:g} cos(tilt - {phase:g} deg))")
    for deg in STRENGTHS["aim"]:
        out += _twins(f"aim_{deg:g}", {"lamps": spot, "lamp_aim": {"angle_deg": float(deg), "direction_deg": phase}},
                      f"spots aimed {deg:g} deg off the sample toward {phase:g} deg")
    for eps in STRENGTHS["colour"]:
        out += _twins(f"colour_{eps:g}", {"lamp_colour": {"spread": eps, "phase_deg": phase}, "lamps": directional},
                      f"uncorrected lamp colour 1 + {eps:g} (1, 0, -1) cos(tilt - {phase:g} deg)")
    for mode, what in (("same_cell", "each test sub-image against the references' same cell (same patch)"),
                       ("centre", "references from the centre cell"),
                       ("whole", "references from one window over the whole image"),
                       ("disjoint", "each test sub-image against the mean of the other cells (no shared patch)")):
        out.append(Configuration(mode, "ideal", {}, {"recognition": {"reference_features": mode}}, f"(b) {what}"))
    out.append(Configuration("relief", "relief", {"textures": relief_textures(textures)}, {},
                             "(c) isotropic textures replaced by the skewed reliefs T26-T29"))
    out.append(Configuration("polar", "polar", {"textures": list(dict.fromkeys([*textures, *POLAR_TEXTURES]))}, {},
                             "(c) the polar reliefs T30-T32 added to the textures"))
    return out


NAMES = tuple(c.name for c in study_configurations(list(QUICK["textures"])))


# ----------------------------------------------------------------- measures
def _overall(df: pd.DataFrame | None, column: str) -> float:
    if df is None or column not in df:
        return math.nan
    sel = df.loc[df["texture"] == "Overall", column]
    return float(sel.iloc[0]) if len(sel) == 1 else math.nan


def _measure(df: pd.DataFrame | None, column: str, measure: str) -> float:
    if df is None or column not in df:
        return math.nan
    sel = df.loc[df["measure"] == measure, column]
    return float(sel.iloc[0]) if len(sel) == 1 else math.nan


def opposite_share(detail: pd.DataFrame, case: str = "best") -> float:
    """Percent of a case's 1-NN tilt estimates 180° from the reference tilt nearest to the true tilt,
    from a ``table_6_7_detail`` frame (``predicted_tilt_deg``, ``true_bin_deg``)."""
    d = detail.loc[detail["case"] == case]
    diff = np.mod(d["predicted_tilt_deg"].to_numpy(float) - d["true_bin_deg"].to_numpy(float), 360.0)
    return float(100.0 * np.mean(np.abs(diff - 180.0) < 1e-6)) if len(d) else math.nan


def measures(results: Path) -> dict[str, float]:
    """The study's columns from one ``pbrtex evaluate`` results folder (NaN where a table lacks them)."""
    def table(name: str) -> pd.DataFrame | None:
        p = results / f"{name}.csv"
        return pd.read_csv(p) if p.is_file() else None

    t7, t8, a1, det = table("table_6_7"), table("table_6_8"), table("table_A_1"), table("table_6_7_detail")
    out = {"best_illuminant_B": _overall(t7, "best_illuminant"), "model_illuminant_B": _overall(t7, "model_illuminant"),
           "model_illuminant_AB": _overall(t8, "model_illuminant"), "best_axis_B": _overall(t7, "best_axis"),
           "model_axis_B": _overall(t7, "model_axis"),
           "opposite_share": opposite_share(det) if det is not None else math.nan,
           "model_opposite_B": opposite_share(det, "model") if det is not None else math.nan,
           "axis_estimate_axis_B": _overall(t7, "axis_estimate_axis"), "sense_right_B": _overall(t7, "sense_right"),
           "sense_undecided_B": _overall(t7, "sense_undecided"), "sense_right_skewed": math.nan,
           "tilt_error_isotropic": _measure(a1, "isotropic_avg", "mean_abs_error_deg"),
           "tilt_error_anisotropic": _measure(a1, "anisotropic_avg", "mean_abs_error_deg"),
           "tilt_axis_error_isotropic": _measure(a1, "isotropic_avg", "mean_axis_error_deg"),
           "axis_error_isotropic": _measure(a1, "isotropic_avg", "estimator_axis_error_deg"),
           "best_texture_B": _overall(t7, "best_texture"), "model_texture_B": _overall(t7, "model_texture")}
    if det is not None and "sense_right" in det:
        sk = det.loc[(det["case"] == "model") & det["texture"].isin(RELIEF_TEXTURES + POLAR_TEXTURES), "sense_right"]
        if len(sk):
            out["sense_right_skewed"] = float(100.0 * sk.astype(bool).mean())
    return out


# ----------------------------------------------------------------- running
def run_configuration(c: Configuration, rig: Rig, out: Path, evaluation: dict[str, Any], workers: int,
                      log: Callable[[str], None]) -> tuple[Path, float]:
    """Render (resuming) and evaluate one configuration, skipped when complete; its results folder, seconds."""
    return render_and_evaluate(c.name, rig, out, evaluation, workers, log, "tilt-configuration.json",
                               render=c.render, extra_args=["--no-figures", "--experiments", EXPERIMENTS,
                                                            "--workers", str(workers)])


# ----------------------------------------------------------------- outputs
def study_frame(rows: dict[str, dict[str, float]]) -> pd.DataFrame:
    """One row per configuration (in run order, ``ideal`` first), then ``thesis``."""
    return results_frame(rows, THESIS, COLUMNS)


def study_markdown(frame: pd.DataFrame, rig: Rig, confs: list[Configuration], notes: list[str]) -> str:
    what = {c.name: c.what for c in confs}
    lines = [f"# Tilt study — rig `{rig.name}`, textures {', '.join(rig.textures)}", "",
             "Rates in % of the test sub-images (B: Table 6.7, AB: Table 6.8), tilt errors in degrees "
             "(Table A.1, mean over the textures of a group); `thesis`: the thesis' published values "
             "(blank: not reported).", "",
             frame.to_markdown(index=False, floatfmt=".4g"), "", "Configurations:", ""]
    lines += [f"- `{n}`: {what[n]}" for n in frame["configuration"] if n in what]
    lines += ["", *[f"- {n}" for n in notes]]
    return "\n".join(lines) + "\n"


def study_figure(frame: pd.DataFrame) -> Any:
    """Rates and tilt errors per configuration; the thesis' values as dashed lines."""
    plt = pyplot()
    f = frame.set_index("configuration")
    names = [n for n in f.index if n != "thesis"]
    panels = (("illuminant rate (%)", ("best_illuminant_B", "model_illuminant_B", "model_illuminant_AB")),
              ("modulo 180° and opposite (%)",
               ("best_axis_B", "model_axis_B", "opposite_share", "axis_estimate_axis_B")),
              ("sense (%)", ("sense_right_B", "sense_undecided_B", "sense_right_skewed")),
              ("appendix A error (°)", ("tilt_error_isotropic", "tilt_error_anisotropic", "tilt_axis_error_isotropic",
                                        "axis_error_isotropic")))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 0.32 * len(names) + 2.8), squeeze=False)
    y = np.arange(len(names))
    for ax, (title, cols) in zip(axes[0], panels):
        h = 0.8 / len(cols)
        for i, col in enumerate(cols):
            v = np.nan_to_num(f.loc[names, col].to_numpy(float))
            ax.barh(y + (i - (len(cols) - 1) / 2) * h, v, height=h, color=f"C{i}", label=col)
            thesis = f.loc["thesis", col]
            if np.isfinite(thesis):
                ax.axvline(thesis, color=f"C{i}", ls="--", lw=1.0)
        ax.set_yticks(y, names, fontsize=7)
        ax.invert_yaxis()
        ax.set_title(title, fontsize=9)
        ax.tick_params(axis="x", labelsize=7)
        ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2, frameon=False)
    fig.suptitle("Tilt study: which asymmetry gives the thesis' tilt rates (dashed: thesis)", fontsize=10)
    fig.tight_layout()
    return fig


@click.command()
@click.argument("rig_path", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the renders, results and the study.")
@click.option("--quick", is_flag=True, help="The default rig with four textures at 16 spp (minutes on 2 cores).")
@click.option("--textures", default=None, help="Comma-separated texture ids (default: see the module doc).")
@click.option("--configurations", default=None,
              help=f"Comma-separated subset of {', '.join(NAMES)} (ideal is always run).")
@click.option("--size", default=None, type=int, help="Image size in pixels, a multiple of 24 (default: the rig's).")
@click.option("--workers", default=1, show_default=True, help="Local worker processes (render and evaluate).")
def main(rig_path: Path | None, out: Path, quick: bool, textures: str | None, configurations: str | None,
         size: int | None, workers: int) -> None:
    """Render and evaluate every configuration of the tilt study and write tilt_study.csv/.md/.png to --out."""
    if quick and rig_path is not None:
        raise click.UsageError("--quick uses the default rig; give either RIG or --quick")
    base: dict[str, Any] = dict(QUICK) if quick else {"textures": list(FULL_TEXTURES)}
    if textures:
        base["textures"] = parse_ids(textures)
    if size is not None:
        check_size(size)
        base["image_size"] = [size, size]
    path = rig_path if rig_path is not None else SCENES / ("default.toml" if quick else "thesis.toml")
    try:
        distance = lamp_distance(load_rig(path, overrides=base))
    except RigError as exc:
        raise click.ClickException(str(exc)) from exc
    confs = study_configurations(list(base["textures"]), distance)
    if configurations:
        want = parse_ids(configurations)
        bad = [c for c in want if c not in NAMES]
        if bad:
            raise click.BadParameter(f"unknown configuration(s) {bad}; valid: {', '.join(NAMES)}",
                                     param_hint="--configurations")
        confs = [c for c in confs if c.name == "ideal" or c.name in want]
    evaluation: dict[str, Any] = {"render_prediction": False}
    try:
        rigs = {c.name: load_rig(path, overrides={**base, **c.rig}) for c in confs}
    except RigError as exc:
        raise click.ClickException(str(exc)) from exc
    out.mkdir(parents=True, exist_ok=True)

    def log(msg: str) -> None:
        click.echo(msg, err=True)

    rows: dict[str, dict[str, float]] = {}
    seconds: dict[str, float] = {}
    for c in confs:
        results, seconds[c.name] = run_configuration(c, rigs[c.name], out, merge(evaluation, c.evaluation),
                                                     workers, log)
        rows[c.name] = measures(results)
    frame = study_frame(rows)
    ideal = rigs["ideal"]
    notes = [f"`{c.name}`: rig overrides {json.dumps(c.rig)}, evaluation {json.dumps(merge(evaluation, c.evaluation))}"
             for c in confs]
    notes.append(f"experiments {EXPERIMENTS}; tilt estimators: the recognition config's default "
                 "(derivative_energy_axis, skew_sense)")
    written = write_outputs(out, "tilt_study", frame, study_markdown(frame, ideal, confs, notes),
                            study_figure(frame))
    io.write_json(out / "manifest.json", {
        "format": "pbrtex-tilt-study/1", "rig": str(path), "base_overrides": base, "evaluation": evaluation,
        "configurations": {c.name: {"render": c.render, "rig_overrides": c.rig, "evaluation": c.evaluation,
                                    "dataset": str(out / "renders" / c.render), "results": str(out / c.name),
                                    "seconds": seconds[c.name]} for c in confs},
        "seed": int(ideal.seed), "versions": io.versions(), "files": written})
    click.echo(study_markdown(frame, ideal, confs, notes))


if __name__ == "__main__":
    main()
