"""Error budget: which physical effect explains the thesis' numbers.

Renders one rig once per *configuration* — ``ideal`` (the rig as given), one
configuration per capture effect switched on alone, and ``all`` — with the
same seeds (so the surfaces, the lights and the Monte Carlo sampling are the
same), runs ``pbrtex evaluate`` on each, and collects the headline measures of
every configuration next to the thesis' values:

``OUT/renders/<configuration>/``  the rendered dataset (``pbrtex render``)
``OUT/<configuration>/``          its ``pbrtex evaluate`` results (the usual tables)
``OUT/budget.csv``, ``budget.md``  one row per configuration plus ``thesis``
``OUT/budget.png``                each measure's change from ``ideal`` per effect,
                                  next to the thesis' value's
``OUT/manifest.json``             configurations, rig overrides, seeds, versions,
                                  the SHA-256 of every file written

Configurations (the effects of docs/EFFECTS.md, each a rig option):

``ideal``            the rig as given (linear float images of Lambertian
                     surfaces under distant white lights, direct lighting);
``sensor``           the ``[sensor]`` table of ``scenes/thesis_camera.toml``:
                     8-bit sRGB, 15 000 e⁻ full well, 10 e⁻ read noise,
                     halogen channel gains, white-balanced in the camera;
``specular``         a dielectric coating on every texture (``[specular]``:
                     dichromatic, Fresnel of ior 1.5, GGX roughness 0.3) —
                     a weak sheen between the two values of docs/EFFECTS.md;
``interreflection``  the path integrator with ``max_depth = 4`` (up to two
                     inter-reflections);
``lights``           point lamps at 5 near-view widths from the view centre
                     along each light direction, with their flat fields
                     (evaluated with the flat-field correction, as an import
                     of real data with flat fields would be);
``relief``           the isotropic textures replaced by the skewed reliefs
                     T26–T29 (grit, pits, flakes, sandpaper: real cast shadows
                     at 55°), in order, cycling;
``all``              every effect above together.

Measures (``budget.csv`` columns): ``tB_vs_BB`` (table_6_1 ``tB vs BB``
overall_avg) and per group; ``tB_vs_imaAB``, ``tB_vs_surAB`` (overall);
``ps_part``, ``distance_part`` (table_6_1_split: ``tB vs BB`` and ``BB vs
imaAB`` on the A view, overall); ``tC_vs_AC``, ``tC_vs_BC`` (table_6_4);
``best_texture_B``, ``model_texture_B``, ``naive_texture_B``, ``illuminant_B``
(table 6.7 Overall: best, model-based and naive texture rates, model-based
illuminant rate); ``model_texture_AB``, ``naive_texture_AB`` (table 6.8);
``tilt_error_isotropic`` (table A.1 mean absolute tilt error, isotropic);
``claims_hold`` (how many of the thesis' claims checked by
``experiments/thesis_report.py`` hold; ``claims_total`` gives their number);
``render_texture_AB`` (table 6.8 ``render_texture``, references rendered from
the recovered surface).  The ``thesis`` row holds the thesis' published values
(Tables 6.1, 6.4, 6.7, 6.8, A.1); the split and the rendered prediction have
no thesis value.

``--quick`` uses a small built-in rig (two textures of every group, 48 px,
8 test tilts, 16 spp) whose ``ideal`` results sit in ``OUT/ideal/`` like the
others; without it the rig is ``RIG`` (default ``scenes/thesis.toml``) with
``--textures`` (default: three textures of every group, T1 T5 T8 / T11 T12 T14 /
T15 T18 T20) and, unless ``--all-tilts``, the thesis' 12 test tilts in 30°
steps (the thesis captured 13 of its 25 textures so).  Rerunning skips every
configuration whose results are complete for the same rig and evaluation
config (a render is resumed where it stopped).

Usage::

    python experiments/error_budget.py --quick --out runs/budget-quick
    python experiments/error_budget.py scenes/thesis.toml --out runs/budget --workers 2
"""

from __future__ import annotations

import importlib.util
import json
import math
import tomllib
from pathlib import Path
from typing import Any, Callable

import click
import numpy as np
import pandas as pd

from pbrtex import io
from pbrtex.rig import Rig, RigError, load_rig
from study_runs import check_size, parse_ids, pyplot, relief_textures, render_and_evaluate, results_frame, \
    write_outputs

HERE = Path(__file__).resolve().parent
SCENES = HERE.parent / "scenes"

CONFIGURATIONS = ("ideal", "sensor", "specular", "interreflection", "lights", "relief", "all")
EFFECTS = CONFIGURATIONS[1:-1]

#: Default textures of the full run: three of every group.
FULL_TEXTURES = ("T1", "T5", "T8", "T11", "T12", "T14", "T15", "T18", "T20")
#: The ``--quick`` rig: the default rig made smaller (two textures of every group).
QUICK = {"name": "budget_quick", "textures": ["T1", "T5", "T11", "T14", "T15", "T20"], "image_size": [48, 48],
         "test_tilts_deg": [30.0, 60.0, 120.0, 150.0, 210.0, 240.0, 300.0, 330.0], "spp": 16}


def quick_evaluation(size: int) -> dict[str, Any]:
    """Evaluation config of a small rig: the thesis' GLCM distances 1, 4, 7, ... that fit its sub-images
    (a third of the image: the thesis' 3 x 3 grid)."""
    return {"recognition": {"distances": list(range(1, max(2, size // 3), 3))}}

SPECULAR = {"model": "dichromatic", "weight": 1.0, "roughness": 0.3, "ior": 1.5}
INTERREFLECTION = {"integrator": "path", "max_depth": 4}
#: Lamp distance in widths of the nearest camera's view.
LAMP_DISTANCE_VIEWS = 5.0

MEASURES = ("tB_vs_BB", "tB_vs_BB_isotropic", "tB_vs_BB_directional", "tB_vs_BB_rough", "tB_vs_imaAB",
            "tB_vs_surAB", "ps_part", "distance_part", "tC_vs_AC", "tC_vs_BC", "best_texture_B",
            "model_texture_B", "naive_texture_B", "model_texture_AB", "naive_texture_AB", "illuminant_B",
            "tilt_error_isotropic", "claims_hold", "claims_total", "render_texture_AB")

#: The thesis' values (X. Lladó, Tables 6.1, 6.4, 6.7, 6.8, A.1; NaN: not reported).
THESIS = {"tB_vs_BB": 9.2512, "tB_vs_BB_isotropic": 7.2346, "tB_vs_BB_directional": 6.7650,
          "tB_vs_BB_rough": 11.9886, "tB_vs_imaAB": 10.1352, "tB_vs_surAB": 10.2526, "ps_part": math.nan,
          "distance_part": math.nan, "tC_vs_AC": 11.4239, "tC_vs_BC": 13.2937, "best_texture_B": 100.0,
          "model_texture_B": 97.04, "naive_texture_B": 87.73, "model_texture_AB": 89.57, "naive_texture_AB": 34.35,
          "illuminant_B": 70.15, "tilt_error_isotropic": 5.96, "claims_hold": math.nan, "claims_total": math.nan,
          "render_texture_AB": math.nan}


# ----------------------------------------------------------------- configurations
def thesis_sensor() -> dict[str, Any]:
    """The ``[sensor]`` table of ``scenes/thesis_camera.toml``."""
    with open(SCENES / "thesis_camera.toml", "rb") as fh:
        return dict(tomllib.load(fh)["sensor"])


def effect_overrides(effect: str, rig: Rig) -> dict[str, Any]:
    """Rig overrides that switch one effect on (on top of ``rig``)."""
    if effect == "sensor":
        return {"sensor": thesis_sensor()}
    if effect == "specular":
        return {"specular": dict(SPECULAR)}
    if effect == "interreflection":
        return dict(INTERREFLECTION)
    if effect == "lights":
        width = rig.image_size[1] * rig.footprint
        return {"lamps": {"kind": "point", "distance": LAMP_DISTANCE_VIEWS * width, "flat_fields": True}}
    if effect == "relief":
        return {"textures": relief_textures(rig.textures)}
    raise ValueError(f"unknown effect {effect!r}; valid: {', '.join(EFFECTS)}")


def configuration_overrides(name: str, rig: Rig) -> dict[str, Any]:
    """Rig overrides of a configuration (``{}`` for ``ideal``)."""
    if name == "ideal":
        return {}
    if name == "all":
        out: dict[str, Any] = {}
        for e in EFFECTS:
            out.update(effect_overrides(e, rig))
        return out
    return effect_overrides(name, rig)


# ----------------------------------------------------------------- measures
def _thesis_report() -> Any:
    spec = importlib.util.spec_from_file_location("pbrtex_thesis_report", HERE / "thesis_report.py")
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _value(df: pd.DataFrame, column: str, **match: Any) -> float:
    sel = df
    for k, v in match.items():
        sel = sel.loc[sel[k] == v]
    if len(sel) != 1 or column not in sel:
        return math.nan
    return float(sel.iloc[0][column])


def measures(results: Path) -> dict[str, float]:
    """The headline measures of one ``pbrtex evaluate`` results folder (NaN where a table lacks them)."""
    def table(name: str) -> pd.DataFrame | None:
        p = results / f"{name}.csv"
        return pd.read_csv(p) if p.is_file() else None

    out = {m: math.nan for m in MEASURES}
    t = table("table_6_1")
    if t is not None:
        out["tB_vs_BB"] = _value(t, "overall_avg", approach="tB vs BB")
        for g in ("isotropic", "directional", "rough"):
            out[f"tB_vs_BB_{g}"] = _value(t, f"{g}_avg", approach="tB vs BB")
        out["tB_vs_imaAB"] = _value(t, "overall_avg", approach="tB vs imaAB")
        out["tB_vs_surAB"] = _value(t, "overall_avg", approach="tB vs surAB")
    t = table("table_6_1_split")
    if t is not None:
        out["ps_part"] = _value(t, "overall_avg", approach="tB vs BB", region="A view")
        out["distance_part"] = _value(t, "overall_avg", approach="BB vs imaAB", region="A view")
    t = table("table_6_4")
    if t is not None:
        out["tC_vs_AC"] = _value(t, "overall_avg", approach="tC vs AC")
        out["tC_vs_BC"] = _value(t, "overall_avg", approach="tC vs BC")
    t = table("table_6_7")
    if t is not None:
        for col, m in (("best_texture", "best_texture_B"), ("model_texture", "model_texture_B"),
                       ("naive_texture", "naive_texture_B"), ("model_illuminant", "illuminant_B")):
            out[m] = _value(t, col, texture="Overall")
    t = table("table_6_8")
    if t is not None:
        for col, m in (("model_texture", "model_texture_AB"), ("naive_texture", "naive_texture_AB"),
                       ("render_texture", "render_texture_AB")):
            out[m] = _value(t, col, texture="Overall")
    t = table("table_A_1")
    if t is not None:
        out["tilt_error_isotropic"] = _value(t, "isotropic_avg", measure="mean_abs_error_deg")
    text = _thesis_report().report([results])
    claims = [ln for ln in text.splitlines() if ln.startswith("- ") and "**" in ln]
    out["claims_hold"] = float(sum("**holds**" in ln for ln in claims))
    out["claims_total"] = float(len(claims))
    return out


# ----------------------------------------------------------------- running
def run_configuration(name: str, rig: Rig, out: Path, evaluation: dict[str, Any], workers: int,
                      log: Callable[[str], None]) -> tuple[Path, float]:
    """Render and evaluate one configuration (skipped when complete); returns its results folder, seconds."""
    return render_and_evaluate(name, rig, out, evaluation, workers, log, "budget-configuration.json",
                               extra_args=["--workers", str(workers)] if workers != 1 else [],
                               json_default=io._json_default)


# ----------------------------------------------------------------- outputs
def budget_frame(rows: dict[str, dict[str, float]]) -> pd.DataFrame:
    """The budget table: one row per configuration, then ``thesis``."""
    return results_frame(rows, THESIS, MEASURES)


def budget_markdown(frame: pd.DataFrame, rig: Rig, notes: list[str]) -> str:
    """``budget.md``: the table (transposed: a column per configuration) and how it was made."""
    t = frame.set_index("configuration").T
    t.index.name = "measure"
    lines = [f"# Error budget — rig `{rig.name}`, textures {', '.join(rig.textures)}", "",
             "Each configuration switches one capture effect on over `ideal` (same seeds); `all` switches "
             "every effect on; `thesis` is the thesis' published value (blank: not reported). Image errors "
             "are mean squared ΔE*uv, rates in %, tilt error in degrees.", "",
             t.to_markdown(floatfmt=".4g"), ""]
    lines += [f"- {n}" for n in notes]
    return "\n".join(lines) + "\n"


def budget_figure(frame: pd.DataFrame) -> Any:
    """Each measure's change from ``ideal`` per configuration, and the thesis' (hatched)."""
    plt = pyplot()
    f = frame.set_index("configuration")
    shown = [m for m in MEASURES if m != "claims_total" and np.isfinite(f.loc["ideal", m])]
    cols = 4
    rows = int(math.ceil(len(shown) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.6 * rows), squeeze=False)
    names = [c for c in f.index if c not in ("ideal",)]
    for ax, m in zip(axes.ravel(), shown):
        delta = [f.loc[c, m] - f.loc["ideal", m] for c in names]
        colours = ["0.55" if c == "thesis" else ("C3" if c == "all" else "C0") for c in names]
        ax.barh(range(len(names)), [0 if not np.isfinite(v) else v for v in delta], color=colours,
                hatch=None)
        for i, (c, v) in enumerate(zip(names, delta)):
            if not np.isfinite(v):
                ax.text(0, i, " n/a", va="center", fontsize=7, color="0.4")
        ax.axvline(0, color="k", lw=0.6)
        ax.set_yticks(range(len(names)), names, fontsize=7)
        ax.invert_yaxis()
        ax.set_title(f"{m} (ideal {f.loc['ideal', m]:.3g})", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
    for ax in axes.ravel()[len(shown):]:
        ax.axis("off")
    fig.suptitle("Change from the ideal rig per capture effect (grey: the thesis' value minus ideal)", fontsize=10)
    fig.tight_layout()
    return fig


@click.command()
@click.argument("rig_path", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--out", "out", required=True, type=click.Path(file_okay=False, path_type=Path),
              help="Folder for the renders, results and the budget.")
@click.option("--textures", default=None, help="Comma-separated texture ids (default: see the module doc).")
@click.option("--quick", is_flag=True, help="The small built-in rig (a CI-sized run).")
@click.option("--configurations", default=None,
              help=f"Comma-separated subset of {', '.join(CONFIGURATIONS)} (default: all; ideal is always run).")
@click.option("--size", default=None, type=int,
              help="Image size in pixels (a multiple of 24, so that the views align; default: the rig's).")
@click.option("--all-tilts", is_flag=True, help="Keep the rig's test tilts (default for a full run: 30° steps).")
@click.option("--workers", default=1, show_default=True, help="Local worker processes (render and evaluate).")
@click.option("--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="JSON evaluation config for every configuration (pbrtex evaluate --config).")
def main(rig_path: Path | None, out: Path, textures: str | None, quick: bool, configurations: str | None,
         size: int | None, all_tilts: bool, workers: int, config_path: Path | None) -> None:
    """Render and evaluate every configuration of RIG and write the error budget to --out."""
    if quick and rig_path is not None:
        raise click.UsageError("--quick uses its own rig; give either RIG or --quick")
    names = list(CONFIGURATIONS)
    if configurations:
        want = parse_ids(configurations)
        bad = [c for c in want if c not in CONFIGURATIONS]
        if bad:
            raise click.BadParameter(f"unknown configuration(s) {bad}; valid: {', '.join(CONFIGURATIONS)}",
                                     param_hint="--configurations")
        names = ["ideal"] + [c for c in CONFIGURATIONS if c in want and c != "ideal"]
    base: dict[str, Any] = dict(QUICK) if quick else {}
    if not quick and not all_tilts:
        base["test_tilts_deg"] = [float(t) for t in range(0, 360, 30)]
    if size is not None:
        check_size(size)
        base["image_size"] = [size, size]
    if textures:
        base["textures"] = parse_ids(textures)
    elif not quick:
        base["textures"] = list(FULL_TEXTURES)
    evaluation: dict[str, Any] = quick_evaluation(base["image_size"][0]) if quick else {}
    if config_path is not None:
        try:
            extra = io.read_json_object(config_path, "--config:")
        except io.PbrtexIOError as exc:
            raise click.ClickException(str(exc)) from exc
        evaluation.update(extra)
    path = rig_path if rig_path is not None else (SCENES / ("default.toml" if quick else "thesis.toml"))
    try:
        ideal = load_rig(path, overrides=base)
        rigs = {n: load_rig(path, overrides={**base, **configuration_overrides(n, ideal)}) for n in names}
    except RigError as exc:
        raise click.ClickException(str(exc)) from exc

    out.mkdir(parents=True, exist_ok=True)
    rows: dict[str, dict[str, float]] = {}
    seconds: dict[str, float] = {}

    def log(msg: str) -> None:
        click.echo(msg, err=True)

    for n in names:
        results, s = run_configuration(n, rigs[n], out, evaluation, workers, log)
        rows[n] = measures(results)
        seconds[n] = s
    frame = budget_frame(rows)
    notes = [f"`{n}`: rig overrides {json.dumps(configuration_overrides(n, ideal), default=str)}" for n in names]
    notes.append(f"evaluation config: {json.dumps(evaluation)}")
    notes.append("claims_hold counts the thesis' claims of experiments/thesis_report.py that hold "
                 "(of claims_total).")
    written = write_outputs(out, "budget", frame, budget_markdown(frame, ideal, notes), budget_figure(frame))
    io.write_json(out / "manifest.json", {
        "format": "pbrtex-error-budget/1", "rig": str(path), "base_overrides": base, "evaluation": evaluation,
        "configurations": {n: {"overrides": configuration_overrides(n, ideal), "rig": rigs[n].to_dict(),
                               "dataset": str(out / "renders" / n), "results": str(out / n),
                               "seconds": seconds[n]} for n in names},
        "seed": int(ideal.seed), "versions": io.versions(), "files": written})
    click.echo(budget_markdown(frame, ideal, notes))


if __name__ == "__main__":
    main()
