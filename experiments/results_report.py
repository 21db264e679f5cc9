"""Write docs/RESULTS.md from one thesis-scale run: every table generated, none copied.

Usage::

    python experiments/results_report.py --dataset runs/thesis --results runs/thesis-results \\
        [--protocol runs/protocol] [--tilt runs/tilt] [--budget docs/budget.md] \\
        [--timings runs/timings.json] --out docs/RESULTS.md

``--dataset`` is a ``pbrtex render`` folder, ``--results`` the ``pbrtex evaluate`` folder of it (all
experiments), ``--protocol`` an ``experiments/protocol_sensitivity.py`` folder on the same dataset,
``--tilt`` an ``experiments/tilt_study.py`` folder, ``--budget`` a Markdown file (the error budget's
section, written by ``experiments/error_budget.py`` with its own run and commit) included as it is,
``--variant LABEL=DIR`` (repeatable) another evaluation of the same dataset with one option
changed, its Tables 6.7 / 6.8 (and Table 6.1's rendered rows) next to the main run's;
``--surface-study`` the output of ``experiments/shadow_surface.py`` on the same dataset, included as
it is; ``--timings`` a JSON object ``{"render_s": ..., "evaluate_s": ..., "note": "..."}`` of the run's wall
times.  The commits come from the manifests (``versions.pbrtex_git``); the report names them and the
commit of the script that wrote it.

The sections: the dataset (rig, truth error), the thesis' tables and claims
(``experiments/thesis_report.py``), the rendered predictions and every registered prediction method's
rows, the recognition diagnosis (per-texture rates, the texture confusions, separability), the protocol
sensitivity, the tilt columns and the tilt study, the error budget, photometric stereo against the truth.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import click
import numpy as np
import pandas as pd

from pbrtex import io
import thesis_report

HERE = Path(__file__).resolve().parent


def _fmt(x: Any, nd: int = 4) -> str:
    if isinstance(x, str):
        return x
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return f"{x:.{nd}g}"


def _pct(x: Any) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.2f}"


def _md(df: pd.DataFrame, floatfmt: str = ".4g") -> str:
    return df.to_markdown(index=False, floatfmt=floatfmt)


def _short(sha: str) -> str:
    return sha if sha in ("unknown", "not recorded") else sha[:7] + ("+dirty" if sha.endswith("+dirty") else "")


def _table(results: Path, stem: str) -> pd.DataFrame | None:
    p = results / f"{stem}.csv"
    return pd.read_csv(p) if p.is_file() else None


def dataset_section(dataset: Path, results: Path, timings: dict[str, Any]) -> list[str]:
    """Commands, commits, timings, the rig and the truth error."""
    m = io.read_json(dataset / "manifest.json")
    r = io.read_json(results / "manifest.json")
    c = m["config"]
    rc, ec = m["versions"].get("pbrtex_git", "not recorded"), r["versions"].get("pbrtex_git", "not recorded")
    ts = [t for t in m["textures"]] if isinstance(m["textures"], list) else list(m["textures"])
    out = ["Reproduce (2 cores, no GPU):", "", "```bash",
           f".venv/bin/pbrtex render scenes/thesis.toml --out {dataset} --workers 2",
           f".venv/bin/pbrtex evaluate {dataset} --out {results} --workers 2"
           + (f" --config {timings['config']}" if timings.get("config") else ""),
           "python experiments/protocol_sensitivity.py " + f"{dataset} --out runs/protocol --workers 2",
           "python experiments/results_report.py --dataset ... --results ... --protocol ... --out docs/RESULTS.md",
           "```", "",
           f"Rendered at pbrtex commit {_short(rc)}, evaluated at {_short(ec)}, this report written at "
           f"{_short(io.source_commit())} (the manifests record config, seeds, versions and every file's SHA-256)."]
    if timings:
        bits = [f"{k.removesuffix('_s')} {v / 60:.1f} min" for k, v in timings.items() if k.endswith("_s")]
        out.append(f"Wall times: {', '.join(bits)}" + (f" ({timings['note']})" if timings.get("note") else "") + ".")
    def tilts(key: str) -> str:
        return ", ".join(f"{t:g}" for t in c.get(key, [])) or "—"

    size = c.get("image_size", ["?", "?"])
    out += ["", f"Dataset ({m.get('source', '?')}): {len(ts)} textures, {size[0]}×{size[1]} px, distances "
            + " : ".join(f"{k} {v:g}" for k, v in c.get("distances", {}).items())
            + f", {c.get('camera', '?')} camera ({c.get('fov_deg', '—')}° field of view), elevation "
            f"{c.get('elevation_deg', '?')}°, photometric tilts {tilts('photometric_tilts_deg')}, "
            f"{len(c.get('test_tilts_deg', []))} test tilts, reference tilts {tilts('reference_tilts_deg')}, "
            f"{m.get('render', {}).get('spp', '—')} spp, variant {m.get('variant', '—')}.", ""]
    te = m.get("truth_error", {})
    if te:
        out += ["Truth error of this render (`manifest.json` `truth_error`; standard error, 0 = exact; "
                "median / 99th percentile):", "",
                "| quantity | " + " | ".join(sorted(next(iter(te.values())))) + " |",
                "|---|" + "---:|" * len(next(iter(te.values())))]
        for q, per in te.items():
            if isinstance(per, dict) and all(isinstance(v, dict) for v in per.values()):
                out.append(f"| {q} | " + " | ".join(f"{_fmt(per[d].get('median'), 2)} / {_fmt(per[d].get('p99'), 2)}"
                                                    for d in sorted(per)) + " |")
        out.append("")
    return out


def rendered_section(results: Path) -> list[str]:
    """Every prediction method's rows of Tables 6.1 and 6.4, with the ratio to the direct prediction."""
    out = []
    t61, t64 = _table(results, "table_6_1"), _table(results, "table_6_4")
    groups = ("isotropic", "directional", "rough", "overall")
    rows = []
    for df, ref in ((t61, "tB vs imaAB"), (t64, "tC vs AC"), (t64, "tC vs BC")):
        if df is None or ref not in set(df["approach"]):
            continue
        base = df.loc[df["approach"] == ref].iloc[0]
        stem = ref.split(" vs ")[0]
        pair = ref[-2:]
        for _, r in df.iterrows():
            a = r["approach"]
            if not a.startswith(stem + " vs ") or not a.endswith(pair) or a.endswith(f"vs {pair[1]}{pair[1]}"):
                continue
            rows.append({"approach": a, **{g: r[f"{g}_avg"] for g in groups},
                         "ratio to " + "direct (rough / overall)": "" if a == ref else
                         f"{r['rough_avg'] / base['rough_avg']:.3f} / {r['overall_avg'] / base['overall_avg']:.3f}"})
    if rows:
        out += ["Image error (mean squared ΔE*uv) of every registered prediction method, by group; the ratio "
                "is to the direct prediction of the same pair (imaAB, AC, BC):", "", _md(pd.DataFrame(rows)), ""]
    det = _table(results, "table_6_1_detail")
    if det is not None and {"tB vs imaAB", "tB vs renAB"} <= set(det["comparison"]):
        rough = det.loc[det["group"] == "rough"].pivot_table(index="texture", columns="comparison", values="mse",
                                                             aggfunc="mean", sort=False)
        per = rough[["tB vs imaAB", "tB vs renAB"]].assign(ratio=lambda d: d["tB vs renAB"] / d["tB vs imaAB"])
        out += ["Rough textures, A → B (mean squared ΔE*uv over the test tilts, `table_6_1_detail`): the rendered "
                "prediction against the direct one, per texture:", "", _md(per.reset_index(), ".4g"), ""]
    ts = _table(results, "table_truth_surface")
    if ts is not None:
        out += ["Predicted far surface against the exact truth (`table_truth_surface`):", "", _md(ts), ""]
    return out


def recognition_section(results: Path) -> list[str]:
    """Overall Tables 6.7 / 6.8 with every case's columns, per-texture rates, confusions, separability."""
    out = []
    for stem, title in (("table_6_7", "Table 6.7 (same distance B)"), ("table_6_8", "Table 6.8 (A predicted to B)")):
        df = _table(results, stem)
        if df is None:
            continue
        tex = [c for c in df.columns if c.endswith("_texture")]
        ill = [c for c in df.columns if c.endswith("_illuminant")]
        ov = df.loc[df["texture"] == "Overall"]
        out += [f"#### {title}: texture and illuminant rates (%), Overall", "",
                _md(ov[["texture", *tex, *ill]], ".2f"), ""]
        per = df.loc[df["texture"] != "Overall", ["texture", "group", *tex]]
        out += [f"Per texture ({title}, texture rate %):", "", _md(per, ".1f"), ""]
        conf = _table(results, f"{stem}_confusion_detail")
        if conf is not None:
            wrong = conf.loc[(conf["kind"] == "texture") & (conf["true"] != conf["predicted"]) & (conf["count"] > 0)]
            top = wrong.sort_values(["count", "case"], ascending=[False, True]).groupby("case").head(6)
            total = conf.loc[conf["kind"] == "texture"].groupby(["case", "true"])["count"].sum()
            top = top.assign(share=[100.0 * c / total[(k, t)] for k, t, c in zip(top["case"], top["true"], top["count"])])
            out += [f"Largest texture confusions ({title}; count of test sub-images, share of the true "
                    "texture's):", "", _md(top[["case", "true", "predicted", "count", "share"]], ".1f"), ""]
        sep = _table(results, f"{stem}_separability")
        if sep is not None and len(sep):
            piv = sep.pivot_table(index="texture", columns="case", values="margin_median", sort=False)
            near = sep.loc[sep["case"] == "best"].set_index("texture")[["nearest_texture", "fisher_nearest"]]
            tab = piv.join(near.rename(columns={"nearest_texture": "best: most confusable",
                                                "fisher_nearest": "best: Fisher ratio"})).reset_index()
            out += [f"Separability ({title}): median 1-NN margin per case (distance to the nearest wrong "
                    "reference minus the nearest right one, standardised selected features; > 0: recognised), "
                    "and in the best case the most confusable texture with its Fisher ratio:", "",
                    _md(tab, ".3g"), ""]
    return out


def _config_diff(a: Any, b: Any, path: str = "") -> dict[str, Any]:
    """The entries of config ``b`` that differ from ``a`` (dotted paths -> ``b``'s values)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out: dict[str, Any] = {}
        for k in list(a) + [k for k in b if k not in a]:
            out.update(_config_diff(a.get(k), b.get(k), f"{path}.{k}" if path else str(k)))
        return out
    return {} if a == b else {path: b}


def variants_section(results: Path, variants: tuple[tuple[str, Path], ...]) -> list[str]:
    """Other evaluations of the same dataset that change one option (e.g. the surface recovery the
    rendered prediction renders): their config, commit, and the Overall rates of Tables 6.7 / 6.8 next to
    the main run's; per texture, the texture rates of every case that moves by more than 2 points."""
    out: list[str] = []
    base = io.read_json(results / "manifest.json").get("config", {})
    for label, folder in variants:
        man = io.read_json(folder / "manifest.json")
        diff = _config_diff(base, man.get("config", {}))
        out += [f"### {label}", "",
                f"`pbrtex evaluate` of the same dataset at `{_short(man.get('versions', {}).get('pbrtex_git', 'unknown'))}`"
                f", experiments {', '.join(man.get('experiments', [])) or '—'}; its config differs from the main "
                f"run's in: {', '.join(f'`{k}` = `{json.dumps(v)}`' for k, v in diff.items()) or 'nothing'}.", ""]
        a61, b61 = _table(results, "table_6_1"), _table(folder, "table_6_1")
        if a61 is not None and b61 is not None:
            rows = [r.assign(run=run) for run, r in (("main", a61), (label, b61))]
            t61 = pd.concat(rows)
            t61 = t61.loc[t61["approach"].str.contains("ren"), ["run", "approach", "rough_avg", "overall_avg"]]
            if len(t61):
                out += ["Table 6.1, the rendered rows (mean squared ΔE*uv):", "", _md(t61), ""]
        for stem, title in (("table_6_7", "Table 6.7"), ("table_6_8", "Table 6.8")):
            a, b = _table(results, stem), _table(folder, stem)
            if a is None or b is None:
                continue
            cols = [c for c in a.columns if c.endswith(("_texture", "_illuminant")) and c in b.columns]
            ov = pd.concat([a.loc[a["texture"] == "Overall", cols].assign(run="main"),
                            b.loc[b["texture"] == "Overall", cols].assign(run=label)])
            out += [f"{title}, Overall (%):", "", _md(ov[["run", *cols]], ".2f"), ""]
            tex = [c for c in cols if c.endswith("_texture")]
            m = a[["texture", *tex]].merge(b[["texture", *tex]], on="texture", suffixes=("_main", f"_{label}"))
            moved = m.loc[(m["texture"] != "Overall") & np.any(
                [np.abs(m[f"{c}_main"] - m[f"{c}_{label}"]) > 2.0 for c in tex], axis=0)]
            if len(moved):
                out += [f"{title}, the textures whose rate moves by more than 2 points (%):", "", _md(moved, ".1f"), ""]
    return out


def tilt_section(results: Path, tilt: Path | None) -> list[str]:
    out = []
    for stem in ("table_6_7", "table_6_8"):
        df = _table(results, stem)
        if df is None:
            continue
        cols = [c for c in df.columns if c.endswith(("_axis", "_opposite")) or c.startswith(("axis_", "sense_"))]
        if cols:
            out += [f"{stem.replace('table_', 'Table ').replace('_', '.')}: the light's axis (1-NN right modulo 180°), "
                    "estimates 180° off, the axis estimator and the sense estimator (%), Overall:", "",
                    _md(df.loc[df["texture"] == "Overall", ["texture", *cols]], ".2f"), ""]
    a1 = _table(results, "table_A_1")
    if a1 is not None:
        out += ["Table A.1 (degrees), every measure:", "", _md(a1), ""]
    if tilt is not None and (tilt / "tilt_study.md").is_file():
        out += ["Tilt study (`experiments/tilt_study.py`; its own run, see its manifest):", "",
                (tilt / "tilt_study.md").read_text(encoding="utf-8"), ""]
    return out


#: The options that name a run's feature families and rendered surface: (config section, key).
_BASELINE_KEYS = (("recognition", "features"), ("render_prediction", "height_method"))


def _baseline(config: dict[str, Any]) -> str:
    """The families and the rendered surface a resolved config uses, as ``features …, surface …``."""
    got = [config.get(sec, {}).get(key) if isinstance(config.get(sec), dict) else None for sec, key in _BASELINE_KEYS]
    feats = "+".join(got[0]) if isinstance(got[0], list) else str(got[0])
    return f"features {feats}, rendered surface {got[1]}"


def protocol_section(protocol: Path | None, results: Path | None = None) -> list[str]:
    """The study's table, with the baseline it varies around (its ``default`` row's config) named next to
    the main run's when they differ."""
    if protocol is None or not (protocol / "protocol_sensitivity.md").is_file():
        return ["Not run with this report (`experiments/protocol_sensitivity.py`)."]
    out = []
    row = protocol / "default" / "manifest.json"
    if row.is_file() and results is not None:
        study, main = (_baseline(io.read_json(f).get("config", {})) for f in (row, results / "manifest.json"))
        out += [f"The study varies each choice around its `default` row: {study}"
                + ("." if study == main else f" — not the main run's defaults ({main}), which the study chose "
                   "(docs/DESIGN.md §7); to vary around the same baseline with today's defaults, give the study "
                   "`--base` a config that sets those two options.") + "", ""]
    return out + [(protocol / "protocol_sensitivity.md").read_text(encoding="utf-8")]


def truth_cps_section(results: Path) -> list[str]:
    d = _table(results, "table_truth_cps")
    return [] if d is None else ["Photometric stereo against the exact truth (`table_truth_cps`):", "", _md(d), ""]


def report(dataset: Path, results: Path, protocol: Path | None, tilt: Path | None, budget: Path | None,
           timings: dict[str, Any], reading: str, explain: tuple[Path, ...] = (),
           variants: tuple[tuple[str, Path], ...] = (), surface_study: Path | None = None) -> str:
    """The whole of docs/RESULTS.md (``explain``: study folders for the claims' statuses)."""
    parts = ["# Results on the thesis-scale synthetic dataset", "",
             "<!-- generated by experiments/results_report.py: edit the script, not this file -->", ""]
    parts += dataset_section(dataset, results, timings)
    if reading:
        parts += ["## Reading", "", reading.strip(), ""]
    parts += ["## The thesis' tables and claims", "", thesis_report.report([results]).strip(), ""]
    if explain:
        confs: dict[str, list[Path]] = {}
        for study in explain:
            confs.update(thesis_report.study_configurations(study))
        parts += [thesis_report.statuses_markdown(thesis_report.claim_statuses([results], confs)).strip(), ""]
    parts += ["## Predictions of the far view, every registered method", ""] + rendered_section(results)
    if surface_study is not None:
        parts += ["## The shadow-consistent surface against the exact truth", "",
                  "`experiments/shadow_surface.py` on the same dataset (its output, verbatim; `codes` is the "
                  "registered `shadowfit` recovery the rendered prediction uses by default, `plain` the Poisson "
                  "integration):", "", surface_study.read_text(encoding="utf-8").strip(), ""]
    parts += ["## Recognition across distance: diagnosis", ""] + recognition_section(results)
    if variants:
        parts += ["## Variants of the evaluation", ""] + variants_section(results, variants)
    parts += ["## Protocol sensitivity", ""] + protocol_section(protocol, results) + [""]
    parts += ["## The light's tilt", ""] + tilt_section(results, tilt)
    parts += ["## Photometric stereo against ground truth", ""] + truth_cps_section(results)
    parts += ["## Where the thesis' errors come from (error budget)", ""]
    parts += [budget.read_text(encoding="utf-8").strip() if budget is not None and budget.is_file()
              else "Not run with this report (`experiments/error_budget.py`)."]
    return "\n".join(parts).rstrip() + "\n"


@click.command()
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--results", required=True, type=click.Path(exists=True, file_okay=False, path_type=Path))
@click.option("--protocol", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None)
@click.option("--tilt", type=click.Path(exists=True, file_okay=False, path_type=Path), default=None)
@click.option("--budget", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None)
@click.option("--timings", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None)
@click.option("--reading", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Markdown file with the reading of the numbers (written for this run), included after "
                   "the dataset section.")
@click.option("--explain", multiple=True, type=click.Path(exists=True, file_okay=False, path_type=Path),
              help="Study folder whose configurations may explain a claim (thesis_report.py --explain).")
@click.option("--variant", "variants", multiple=True, metavar="LABEL=DIR",
              help="Another pbrtex evaluate folder of the same dataset (one option changed), shown next to the main "
                   "run's Tables 6.7 / 6.8.")
@click.option("--surface-study", type=click.Path(exists=True, dir_okay=False, path_type=Path), default=None,
              help="Output of experiments/shadow_surface.py on the same dataset, included as its own section.")
@click.option("--out", required=True, type=click.Path(dir_okay=False, path_type=Path))
def main(dataset: Path, results: Path, protocol: Path | None, tilt: Path | None, budget: Path | None,
         timings: Path | None, reading: Path | None, explain: tuple[Path, ...], variants: tuple[str, ...],
         surface_study: Path | None, out: Path) -> None:
    """Write the results report (module docstring)."""
    parsed = []
    for v in variants:
        label, sep, folder = v.partition("=")
        if not sep or not label.isidentifier() or not (Path(folder) / "manifest.json").is_file():
            raise click.BadParameter(f"{v!r}: expected LABEL=DIR, LABEL an identifier and DIR a pbrtex evaluate "
                                     "folder (with manifest.json)", param_hint="--variant")
        parsed.append((label, Path(folder)))
    for f in (dataset / "manifest.json", results / "manifest.json"):
        if not f.is_file():
            raise click.BadParameter(f"{f}: missing (not a pbrtex dataset / results folder)")
    tm = json.loads(timings.read_text(encoding="utf-8")) if timings else {}
    text = report(dataset, results, protocol, tilt, budget, tm, reading.read_text(encoding="utf-8") if reading else "",
                  explain, tuple(parsed), surface_study)
    with io.atomic_path(out) as tmp:
        tmp.write_text(text, encoding="utf-8")
    click.echo(f"wrote {out} ({len(text.splitlines())} lines)")


if __name__ == "__main__":
    main()
