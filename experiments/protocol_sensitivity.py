"""Protocol sensitivity (project issue 20): each recognition choice the thesis leaves open, varied alone.

The thesis (§6.4) fixes the features (GLCM contrast, homogeneity and energy at 20 distances 1–55 in 4
directions), the sub-image size (133 px), the training set (3 sub-images per texture and training
tilt), SFS with a 1-NN criterion and the 1-NN classifier.  It leaves open, or does not say, how the
8-bit images were quantised for the co-occurrence matrices (levels, transfer function), how a reference
vector is made from a reference image, whether and how the features are scaled, and when the SFS
stops.  Each choice below is varied alone, with every other option at the defaults of
``pbrtex.evaluation.DEFAULT_CONFIG`` (or of ``--base``), on one dataset; every run evaluates Tables
6.7 and 6.8 (experiments 6.4.1–6.4.4: best, model, render and naive cases) through the cache
(``pbrtex evaluate --cache``), so that the photometric stereo, the predictions and the rendered
references are computed once and each choice recomputes only the features it changes.

Outputs in ``--out``: ``<choice>/`` (each ``pbrtex evaluate`` run's tables and manifest),
``protocol_sensitivity.csv`` / ``.md`` (one row per choice: the option, its value, the 6.7 and 6.8
texture rates of the four cases and the illuminant rates, the change of each rate from the default
row; the thesis' row last; the rows that move a rate by more than 2 points named), ``.png`` and
``manifest.json`` (config, commit, the dataset's manifest hash, per-run wall times).  A rerun skips
every choice whose results are complete for the same dataset and config.

Usage::

    python experiments/protocol_sensitivity.py runs/thesis --out runs/protocol --workers 2
    python experiments/protocol_sensitivity.py runs/thesis --out runs/protocol --choices default,levels_32
    python experiments/protocol_sensitivity.py runs/thesis --out runs/protocol-glcm --base glcm_poisson.json \
        --cache runs/cache --cache-max-gb 60

The choices vary around pbrtex's defaults, or around ``--base``: the study in docs/RESULTS.md was
run when the defaults were GLCM features and the plain Poisson surface (the defaults it then chose
are the union of families and ``shadowfit``, docs/DESIGN.md §7); today the same baseline is
``--base`` with ``{"recognition": {"features": ["glcm"]}, "render_prediction": {"height_method":
"poisson"}}``.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click
import pandas as pd

from pbrtex import io
from pbrtex.evaluation.recognition.config import RECOGNITION_DEFAULTS
from study_runs import complete, evaluate, merge, parse_ids, pyplot, write_outputs

#: The recognition experiments (Tables 6.7 and 6.8).
EXPERIMENTS = "6.4.1,6.4.2,6.4.3,6.4.4"
#: Marker file of a complete run (its fingerprint: dataset manifest hash and evaluation config).
MARKER = "protocol_sensitivity_run.json"
#: The order of the cases in the rate columns (a registered prediction method's case after them).
CASES = ("best", "model", "render", "naive")
TABLES = {"6.7": "table_6_7", "6.8": "table_6_8"}
#: The thesis' overall rates (X. Lladó, Tables 6.7 and 6.8; NaN where not reported).
THESIS = {"6.7": {"best_texture": 100.0, "model_texture": 97.04, "naive_texture": 87.73,
                  "best_illuminant": 97.06, "model_illuminant": 70.15},
          "6.8": {"best_texture": 100.0, "model_texture": 89.57, "naive_texture": 34.35,
                  "best_illuminant": 97.06, "model_illuminant": 66.80}}
#: A change of a rate (points) that the study names.
MOVES = 2.0


@dataclass(frozen=True)
class Choice:
    """One row: ``config["recognition"]`` overrides, the option it varies and what the thesis says of it."""

    name: str
    option: str
    value: str
    recognition: dict[str, Any] = field(default_factory=dict)
    thesis: str = ""


#: What the thesis says of each option (§6.4, §5.3).
SAYS = {
    "levels": "8-bit camera images; the GLCM quantisation is not stated",
    "encoding": "8-bit camera images (gamma-encoded as cameras write them, presumably); not stated",
    "subimage_size": "133 × 133 sub-images of the 400-px images",
    "reference_features": "'a representative feature vector for each texture image in the virtual database'",
    "training_subimages": "3 virtual images per texture and training tilt (600 = 25 × 8 × 3)",
    "sfs_criterion": "SFS evaluated by the 1-NN over the virtual training images (texture)",
    "max_features": "SFS until the criterion stops improving (the stopping rule is not stated)",
    "standardise": "not stated",
    "features": "GLCM contrast, homogeneity, energy (240 features)",
}


def choices() -> list[Choice]:
    """Every row of the study, ``default`` first; ``thesis_faithful`` is every stated thesis choice with
    the unstated ones at their most literal reading (8-bit sRGB levels, one vector per whole image)."""
    c = [Choice("default", "—", "defaults", {}, "")]
    c += [Choice(f"levels_{n}", "levels", str(n), {"levels": n}, SAYS["levels"]) for n in (16, 32, 64, 256)]
    c += [Choice(f"encoding_{e}", "encoding", e, {"encoding": e}, SAYS["encoding"]) for e in ("linear", "srgb")]
    c += [Choice(f"subimage_{n}", "subimage_size", str(n), {"subimage_size": n}, SAYS["subimage_size"])
          for n in (64, 96, 133)]
    c += [Choice(f"reference_{m}", "reference_features", m, {"reference_features": m}, SAYS["reference_features"])
          for m in ("mean", "whole", "centre")]
    c += [Choice(f"training_{n}", "training_subimages", str(n), {"training_subimages": n},
                 SAYS["training_subimages"]) for n in (1, 3, 9)]
    c += [Choice(f"sfs_{k.replace('+', '_')}", "sfs_criterion", k, {"sfs_criterion": k}, SAYS["sfs_criterion"])
          for k in ("texture", "texture+tilt")]
    c += [Choice(f"max_features_{n}", "max_features", str(n), {"max_features": n}, SAYS["max_features"])
          for n in (5, 10, 20)]
    c += [Choice("sfs_tol_0.01", "tol", "0.01", {"tol": 0.01}, SAYS["max_features"])]
    c += [Choice(f"standardise_{m}", "standardise", m, {"standardise": m}, SAYS["standardise"])
          for m in ("zscore", "minmax", "none")]
    c += [Choice(f"features_{'_'.join(f)}", "features", "+".join(f), {"features": list(f)}, SAYS["features"])
          for f in (("glcm",), ("lbp",), ("gabor",), ("glcm", "lbp", "gabor"))]
    c += [Choice("thesis_faithful", "several", "levels 256, srgb, 133 px, whole-image references, 3 training "
                 "sub-images, SFS on texture", {"levels": 256, "encoding": "srgb", "subimage_size": 133,
                                                "reference_features": "whole", "training_subimages": 3,
                                                "sfs_criterion": "texture"},
                 "every stated choice; the unstated ones read literally")]
    return c


def effective(base: dict[str, Any], c: Choice) -> dict[str, Any]:
    """The recognition options a choice runs with (defaults, then ``base``, then the choice's)."""
    return {**RECOGNITION_DEFAULTS, **base.get("recognition", {}), **c.recognition}


def rates(results: Path) -> dict[str, float]:
    """The Overall rates of Tables 6.7 and 6.8 in ``results``: ``"<table>_<case>_<what>"`` -> percent."""
    out: dict[str, float] = {}
    for tab, stem in TABLES.items():
        df = pd.read_csv(results / f"{stem}.csv")
        row = df.loc[df["texture"] == "Overall"].iloc[0]
        for col in df.columns:   # the thesis' cases and every registered prediction method's (render, ...)
            if col.endswith(("_texture", "_illuminant")) and col != "naive_illuminant":
                out[f"{tab}_{col}"] = float(row[col])
    return out


def run_choice(c: Choice, data: Path, out: Path, base: dict[str, Any], workers: int, dataset_hash: str,
               cache: str | None, cache_max_gb: float | None = None) -> tuple[Path, float]:
    """Evaluate one choice (skipped when complete): its results folder and the seconds taken (0 if skipped)."""
    evaluation = merge(base, {"recognition": c.recognition})
    fp = json.loads(json.dumps({"dataset": dataset_hash, "evaluation": evaluation}, sort_keys=True))
    results = out / c.name
    if complete(results, fp, MARKER):
        return results, 0.0
    t0 = time.perf_counter()
    evaluate(data, results, evaluation, out / "configs" / f"{c.name}.json", f"choice {c.name}",
             ["--no-figures", "--experiments", EXPERIMENTS, "--workers", str(workers),
              *(["--cache", cache] if cache else []),
              *(["--cache-max-gb", f"{cache_max_gb:g}"] if cache_max_gb is not None else [])])
    io.write_json(results / MARKER, fp)
    return results, time.perf_counter() - t0


def study_frame(rows: dict[str, dict[str, float]], confs: list[Choice]) -> pd.DataFrame:
    """One row per choice (``default`` first), the change from ``default`` of every rate, then the thesis."""
    by = {c.name: c for c in confs}
    cols = sorted({k for r in rows.values() for k in r}, key=lambda k: (k[:3], CASES.index(k.split("_")[1]) if
                                                                       k.split("_")[1] in CASES else 9, k))
    base = rows.get("default", {})
    recs = []
    for name, r in rows.items():
        c = by[name]
        moves = {k: r[k] - base[k] for k in cols if k in base and k in r}
        big = [k for k, d in moves.items() if abs(d) > MOVES] if name != "default" else []
        recs.append({"choice": name, "option": c.option, "value": c.value, **{k: r.get(k, math.nan) for k in cols},
                     "largest_move": max(moves.values(), key=abs) if moves and name != "default" else 0.0,
                     "moves_over_2": ", ".join(big), "thesis_says": c.thesis})
    thesis = {f"{t}_{k}": v for t, d in THESIS.items() for k, v in d.items()}
    recs.append({"choice": "thesis", "option": "", "value": "X. Lladó, Tables 6.7, 6.8",
                 **{k: thesis.get(k, math.nan) for k in cols}, "largest_move": math.nan, "moves_over_2": "",
                 "thesis_says": ""})
    return pd.DataFrame(recs, columns=["choice", "option", "value", *cols, "largest_move", "moves_over_2",
                                       "thesis_says"])


def study_markdown(frame: pd.DataFrame, data: Path, commit: str, times: dict[str, float]) -> str:
    """The table of texture rates (the illuminant rates are in the CSV) and the named moves."""
    tex = [c for c in frame.columns if c.endswith("_texture")]
    head = ["choice", "value", *tex]
    lines = [f"Dataset `{data}`; pbrtex commit {commit}; each choice varied alone, the rest at the defaults. "
             "Texture rates (%), Overall; 6.7: same distance (B), 6.8: across distance (A → B).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * 2 + "---:|" * len(tex)]
    for _, r in frame.iterrows():
        cells = [f"**{r['choice']}**" if r["choice"] in ("default", "thesis_faithful") else str(r["choice"]),
                 str(r["value"])]
        cells += ["" if pd.isna(r[c]) else f"{r[c]:.2f}" for c in tex]
        lines.append("| " + " | ".join(cells) + " |")
    moved = frame.loc[frame["moves_over_2"].astype(str).str.len() > 0]
    lines += ["", f"Choices that move a rate by more than {MOVES:g} points from the default "
              "(largest change, points):", ""]
    for _, r in moved.iterrows():
        lines.append(f"- `{r['choice']}` ({r['option']} = {r['value']}): {r['largest_move']:+.2f}; "
                     f"moves {r['moves_over_2']}. Thesis: {r['thesis_says']}.")
    total = sum(times.values())
    lines += ["", f"Wall time of the evaluations in this run: {total:.0f} s "
              f"({', '.join(f'{k} {v:.0f} s' for k, v in times.items() if v > 0) or 'all reused'})."]
    return "\n".join(lines) + "\n"


def study_figure(frame: pd.DataFrame) -> Any:
    """Texture rates per choice (6.7 left, 6.8 right), the default and the thesis as lines."""
    plt = pyplot()
    rows = frame.loc[frame["choice"] != "thesis"]
    fig, axes = plt.subplots(1, 2, figsize=(13, 0.28 * len(rows) + 1.5), sharey=True)
    y = range(len(rows))
    for ax, tab in zip(axes, TABLES):
        for k, case in enumerate(CASES):
            col = f"{tab}_{case}_texture"
            if col in rows:
                ax.plot(rows[col], list(y), "o", label=case, ms=4, color=f"C{k}")
                th = THESIS[tab].get(f"{case}_texture")
                if th is not None:
                    ax.axvline(th, color=f"C{k}", lw=0.8, ls=":")
        ax.set_title(f"Table {tab}: texture rate (%)  (dotted: thesis)")
        ax.set_xlim(0, 101)
        ax.grid(alpha=0.3)
    axes[0].set_yticks(list(y), rows["choice"].tolist(), fontsize=7)
    axes[0].invert_yaxis()
    axes[1].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return fig


@click.command()
@click.argument("dataset", type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--out", required=True, type=click.Path(file_okay=False, path_type=Path), help="Study folder.")
@click.option("--choices", "only", default=None, help="Comma-separated choice names (default: all; see --list).")
@click.option("--base", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="JSON evaluation config under every choice (default: pbrtex's defaults).")
@click.option("--workers", type=click.IntRange(min=1), default=2, show_default=True)
@click.option("--cache", default=None, help="pbrtex evaluate --cache folder (default: the user cache).")
@click.option("--cache-max-gb", type=click.FloatRange(min=0.0), default=None,
              help="pbrtex evaluate --cache-max-gb (default: its default, 5 GB; a thesis-scale study needs more, "
                   "or each choice prunes what the next one reads)")
@click.option("--list", "list_", is_flag=True, help="List the choices and exit.")
def main(dataset: Path, out: Path, only: str | None, base: Path | None, workers: int, cache: str | None,
         cache_max_gb: float | None, list_: bool) -> None:
    """Vary each recognition choice alone on DATASET; write protocol_sensitivity.csv/md/png to --out."""
    confs = choices()
    if list_:
        for c in confs:
            click.echo(f"{c.name:22s} {c.option} = {c.value}")
        return
    if only:
        want = parse_ids(only)
        bad = sorted(set(want) - {c.name for c in confs})
        if bad:
            raise click.BadParameter(f"unknown choice(s) {bad}; see --list", param_hint="--choices")
        confs = [c for c in confs if c.name in want or c.name == "default"]
    manifest = dataset / "manifest.json"
    if not manifest.is_file():
        raise click.BadParameter(f"{manifest}: not a pbrtex dataset (no manifest.json)", param_hint="DATASET")
    base_cfg = io.read_json(base) if base else {}
    out.mkdir(parents=True, exist_ok=True)
    ds_hash, commit = io.sha256_file(manifest), io.source_commit()
    rows, times = {}, {}
    same = {c.name for c in confs if c.name != "default" and effective(base_cfg, c) == effective(base_cfg, confs[0])}
    for c in confs:
        if c.name in same:      # the default's options exactly: its results
            rows[c.name], times[c.name] = rows["default"], 0.0
            continue
        click.echo(f"{c.name}: ...", err=True)
        results, secs = run_choice(c, dataset, out, base_cfg, workers, ds_hash, cache, cache_max_gb)
        rows[c.name], times[c.name] = rates(results), secs
        click.echo(f"{c.name}: {'reused' if secs == 0 else f'{secs:.0f} s'}; "
                   f"6.8 model/render {rows[c.name].get('6.8_model_texture', math.nan):.2f} / "
                   f"{rows[c.name].get('6.8_render_texture', math.nan):.2f}", err=True)
    frame = study_frame(rows, confs)
    hashes = write_outputs(out, "protocol_sensitivity", frame, study_markdown(frame, dataset, commit, times),
                           study_figure(frame))
    io.write_json(out / "manifest.json", {"dataset": str(dataset), "dataset_manifest_sha256": ds_hash,
                                         "commit": commit, "base": base_cfg, "experiments": EXPERIMENTS,
                                         "choices": {c.name: c.recognition for c in confs},
                                         "seconds": times, "files": hashes})
    click.echo((out / "protocol_sensitivity.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
