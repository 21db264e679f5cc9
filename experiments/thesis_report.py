"""Compare a `pbrtex evaluate` run with the thesis' tables and check its claims.

Usage::

    python experiments/thesis_report.py RESULTS [RESULTS ...] [--explain STUDY ...] > report.md

RESULTS are folders written by ``pbrtex evaluate`` (several may be given when
the experiments were run in separate folders, e.g. prediction and recognition
in parallel).  The script prints Markdown: our overall rows next to the
thesis' (X. Lladó, ch. 6 and appendix A; the numbers below are copied from
the thesis' chapter 6 and appendix A), then each of the thesis' qualitative
claims marked **holds** / **does not hold** with the numbers that decide it.  With ``--explain STUDY``
(an ``experiments/error_budget.py`` or ``tilt_study.py`` folder; repeatable) it adds each claim's
status: holds under ideal (the main run), explained by the first configuration of the studies under
which it holds (with the values it takes there), or open.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pandas as pd

# The thesis' overall numbers (Tables 6.1, 6.4, 6.7, 6.8, A.1, A.2).
THESIS_6_1 = {"tB vs BB": (9.2512, 3.6690), "tB vs imaAB": (10.1352, 3.6501), "tB vs surAB": (10.2526, 3.7084)}
THESIS_6_4 = {"tC vs CC": (10.4412, 3.5115), "tC vs AC": (11.4239, 3.3770), "tC vs BC": (13.2937, 3.9568)}
THESIS_6_3 = {"imaAB": (0.0334, 0.0161), "surAB": (0.0095, 0.0085)}
THESIS_6_6 = {"AC": (0.0091, 0.0078), "BC": (0.0263, 0.0114)}
THESIS_6_7 = {"best_texture": 100.0, "best_illuminant": 97.06, "model_texture": 97.04,
              "model_illuminant": 70.15, "naive_texture": 87.73}
THESIS_6_8 = {"best_texture": 100.0, "best_illuminant": 97.06, "model_texture": 89.57,
              "model_illuminant": 66.80, "naive_texture": 34.35}
THESIS_A_1 = {"isotropic": (5.96, 1.85), "anisotropic": (59.61, 22.57), "overall": (23.84, 28.86)}
THESIS_A_2 = {"Isotropic textures": (79.09, 5.85, 4.80), "All textures": (82.63, 24.06, 43.07)}

#: The tilt claims' tags from the tilt study (project issue 21; ``experiments/tilt_study.py --quick``: the
#: default rig at 96 px with T1, T5, T11, T15, 16 spp, linear grey levels, 31 configurations; docs/RESULTS.md,
#: docs/DESIGN.md §7), appended where a claim does not hold: which configuration of the study explains it,
#: or "open" and why.  ``--explain STUDY`` computes the same from a study folder.
TILT_STUDY = {
    ("table_6_7", "best"): "explained in part by same_cell: references and test sub-images from the same physical "
                           "patch give 69.8 % (ideal 35.8 %, thesis 97.06 %); uncorrected rig asymmetries give at "
                           "most 52.4 % (lamp distances ±15 %, distance_0.15) and 51.7 % (lamp power ±30 %, "
                           "lamp_power_0.3), flat-field corrected ones ≤ 44.4 %; none reaches 97 %",
    ("table_6_7", "model"): "explained by same_cell: 58.3 % (ideal 38.2 %, thesis 70.15 %); uncorrected unequal "
                            "lamps 46.5 % (lamp_power_0.1), the lamps' circle 0.18 R off the sample 45.5–49.3 %",
    ("table_6_8", "best"): "the best case is 6.4.1's (see table_6_7 best)",
    ("table_6_8", "model"): "open: no configuration lifts it above 39.2 % (lamp_power_0.3; ideal 32.3 %); the "
                            "per-cell references do not apply across distance (the A→B prediction is another view)",
    "A.1": "open: no configuration brings the isotropic error near 6° (ideal 59.8°, lamp_power_0.3 42.1°, "
           "offset_0.18_flatfield 46.0°, skewed reliefs 51.6°); modulo 180° it is 28.7° (reliefs 18.2°), the axis "
           "estimator's on the same patches 11.8°: the axis is measurable, the sense is found by the sense "
           "estimator only on skewed and polar relief (96.5 % / 95.8 %)",
}


def _tilt_tag(key: object, holds: bool) -> str:
    """The tilt study's tag of a claim that does not hold (empty when it holds)."""
    return "" if holds else f"; tilt study (issue 21): {TILT_STUDY[key]}"


def _load(folders: list[Path]) -> dict[str, pd.DataFrame]:
    tables: dict[str, pd.DataFrame] = {}
    for f in folders:
        for csv in sorted(f.glob("table_*.csv")):
            tables[csv.stem] = pd.read_csv(csv)
    return tables


def _row(df: pd.DataFrame, **match: str) -> pd.Series:
    sel = df
    for k, v in match.items():
        sel = sel.loc[sel[k] == v]
    if len(sel) != 1:
        raise KeyError(f"no unique row {match}")
    return sel.iloc[0]


def _fmt(x: float) -> str:
    return f"{x:.4g}"


def _verdict(ok: bool) -> str:
    return "**holds**" if ok else "**does not hold**"


def report(folders: list[Path]) -> str:
    t = _load(folders)
    out: list[str] = []
    claims: list[str] = []
    groups = ("isotropic", "directional", "rough", "overall")

    if "table_6_1" in t:
        out.append("### Table 6.1 — image error (mean squared ΔE*uv), ours vs thesis\n")
        out.append("| approach | " + " | ".join(f"{g} ours" for g in groups) + " | overall thesis |")
        out.append("|---|" + "---:|" * (len(groups) + 1))
        for a, (m, s) in THESIS_6_1.items():
            r = _row(t["table_6_1"], approach=a)
            out.append(f"| {a} | " + " | ".join(f"{_fmt(r[g + '_avg'])} ± {_fmt(r[g + '_std'])}" for g in groups)
                       + f" | {m} ± {s} |")
        out.append("")
        r61 = t["table_6_1"]
        rough = _row(r61, approach="tB vs BB")["rough_avg"]
        others = max(_row(r61, approach="tB vs BB")[g + "_avg"] for g in ("isotropic", "directional"))
        claims.append(f"- Rough surfaces have larger errors (tB vs BB): rough {_fmt(rough)} vs ≤ {_fmt(others)} "
                      f"for the other groups — {_verdict(rough > others)}.")
        ima, sur = (_row(r61, approach=a)["overall_avg"] for a in ("tB vs imaAB", "tB vs surAB"))
        claims.append(f"- Direct prediction has smaller image error than via-surface (A→B): imaAB {_fmt(ima)} vs "
                      f"surAB {_fmt(sur)} — {_verdict(ima < sur)}.")
    if "table_6_1_split" in t:
        sp = t["table_6_1_split"]
        ps = _row(sp, approach="tB vs BB", region="A view")
        dist = _row(sp, approach="BB vs imaAB", region="A view")
        tot = _row(sp, approach="tB vs imaAB", region="A view")
        out.append("### Error split A→B (same registered region): total, photometric-stereo part, distance part\n")
        out.append("| part | " + " | ".join(groups) + " |")
        out.append("|---|" + "---:|" * len(groups))
        for name, r in (("total tB vs imaAB", tot), ("photometric stereo tB vs BB", ps),
                        ("distance change BB vs imaAB", dist)):
            out.append(f"| {name} | " + " | ".join(_fmt(r[g + "_avg"]) for g in groups) + " |")
        out.append("")
        for g in groups:
            claims.append(f"- Most image error comes from photometric stereo, not the distance change (A→B, {g}): "
                          f"PS part {_fmt(ps[g + '_avg'])} vs distance part {_fmt(dist[g + '_avg'])} — "
                          f"{_verdict(ps[g + '_avg'] > dist[g + '_avg'])}.")
    if "table_6_4_split" in t:
        sp = t["table_6_4_split"]
        for n, k in (("A", "2"), ("B", "4/3")):
            ps = _row(sp, approach="tC vs CC", region=f"{n} view")["overall_avg"]
            dist = _row(sp, approach=f"CC vs {n}C", region=f"{n} view")["overall_avg"]
            claims.append(f"- Same claim for {n}→C (ratio {k}, overall): PS part {_fmt(ps)} vs distance part "
                          f"{_fmt(dist)} — {_verdict(ps > dist)}.")
    if "table_6_2" in t:
        d = t["table_6_2"]
        for measure in ("PDF error", "pixel error"):
            for c in ("p", "q"):
                ima = _row(d, measure=measure, prediction="imaAB", component=c)["overall_avg"]
                sur = _row(d, measure=measure, prediction="surAB", component=c)["overall_avg"]
                claims.append(f"- Via-surface has smaller shape error ({measure}, {c}): surAB {_fmt(sur)} vs imaAB "
                              f"{_fmt(ima)} — {_verdict(sur < ima)}.")
    if "table_6_3" in t:
        d = t["table_6_3"]
        ima, sur = (_row(d, prediction=p)["overall_avg"] for p in ("imaAB", "surAB"))
        claims.append(f"- Via-surface has smaller AASR error: surAB {_fmt(sur)} vs imaAB {_fmt(ima)} (thesis "
                      f"{THESIS_6_3['surAB'][0]} vs {THESIS_6_3['imaAB'][0]}) — {_verdict(sur < ima)}.")
    if "table_6_4" in t:
        d = t["table_6_4"]
        out.append("### Table 6.4 — image error at C (overall), ours vs thesis\n")
        out.append("| approach | ours | thesis (15 textures) |")
        out.append("|---|---:|---:|")
        for a, (m, s) in THESIS_6_4.items():
            r = _row(d, approach=a)
            out.append(f"| {a} | {_fmt(r['overall_avg'])} ± {_fmt(r['overall_std'])} | {m} ± {s} |")
        out.append("")
        ac, bc = (_row(d, approach=a)["overall_avg"] for a in ("tC vs AC", "tC vs BC"))
        claims.append(f"- AC beats BC (image error): AC {_fmt(ac)} vs BC {_fmt(bc)} — {_verdict(ac < bc)}.")
    if "table_6_5" in t:
        d = t["table_6_5"]
        for measure in ("PDF error", "pixel error"):
            ac = _row(d, measure=measure, prediction="AC", component="p")["overall_avg"]
            bc = _row(d, measure=measure, prediction="BC", component="p")["overall_avg"]
            claims.append(f"- AC beats BC (shape, {measure} of p): AC {_fmt(ac)} vs BC {_fmt(bc)} — {_verdict(ac < bc)}.")
    if "table_6_6" in t:
        d = t["table_6_6"]
        ac, bc = (_row(d, prediction=p)["overall_avg"] for p in ("AC", "BC"))
        claims.append(f"- AC beats BC (AASR): AC {_fmt(ac)} vs BC {_fmt(bc)} (thesis {THESIS_6_6['AC'][0]} vs "
                      f"{THESIS_6_6['BC'][0]}) — {_verdict(ac < bc)}.")

    for name, thesis in (("table_6_7", THESIS_6_7), ("table_6_8", THESIS_6_8)):
        if name not in t:
            continue
        d = t[name]
        overall = _row(d, texture="Overall")
        out.append(f"### {name.replace('table_', 'Table ').replace('_', '.')} — classification rates (%), Overall\n")
        out.append("| | " + " | ".join(thesis) + " |")
        out.append("|---|" + "---:|" * len(thesis))
        out.append("| ours | " + " | ".join(_fmt(overall[c]) for c in thesis) + " |")
        out.append("| thesis | " + " | ".join(f"{v}" for v in thesis.values()) + " |")
        per = d.loc[d["texture"] != "Overall"]
        err = (100 - per["model_texture"]).groupby(per["group"]).sum()
        share = err / err.sum() * 100 if err.sum() > 0 else err
        out.append("\nShare of the model-based texture errors by group (%): "
                   + ", ".join(f"{g} {_fmt(v)}" for g, v in share.items()) + "\n")
        b, m, n = overall["best_texture"], overall["model_texture"], overall["naive_texture"]
        claims.append(f"- {name}: best ≥ model-based ≫ naive: {_fmt(b)} / {_fmt(m)} / {_fmt(n)} — "
                      f"{_verdict(b >= m - 1.0 and m > n + 10)} (≥ within 1 point, ≫ = more than 10 points).")
        claims.append(f"- {name}: rough textures cause most model-based errors: rough share "
                      f"{_fmt(share.get('rough', 0.0))} % — {_verdict(share.get('rough', 0.0) > 50)}.")
        for case in ("best", "model"):
            v = overall[f"{case}_illuminant"]
            claims.append(f"- {name}: tilt estimation well above chance ({case}): {_fmt(v)} % vs 25 % chance "
                          f"(thesis {thesis[case + '_illuminant']} %) — {_verdict(v > 50)} (well above = over 50 %)"
                          f"{_tilt_tag((name, case), v > 50)}.")
    if "table_6_7" in t and "table_6_8" in t:
        n7 = _row(t["table_6_7"], texture="Overall")["naive_texture"]
        n8 = _row(t["table_6_8"], texture="Overall")["naive_texture"]
        claims.append(f"- The naive case collapses across distance: {_fmt(n7)} % at the same distance → {_fmt(n8)} % "
                      f"across distance (thesis 87.73 → 34.35) — {_verdict(n8 < n7 - 20)}.")
    if "table_A_1" in t:
        d = _row(t["table_A_1"], measure="mean_abs_error_deg")
        out.append("### Table A.1 — tilt error (degrees), mean ± std over textures\n")
        out.append("| | isotropic | anisotropic | overall |")
        out.append("|---|---:|---:|---:|")
        out.append("| ours | " + " | ".join(f"{_fmt(d[g + '_avg'])} ± {_fmt(d[g + '_std'])}"
                                          for g in ("isotropic", "anisotropic", "overall")) + " |")
        out.append("| thesis | " + " | ".join(f"{m} ± {s}" for m, s in THESIS_A_1.values()) + " |\n")
        iso, ani = d["isotropic_avg"], d["anisotropic_avg"]
        claims.append(f"- Appendix A: tilt error small for isotropic, large for anisotropic textures: {_fmt(iso)}° vs "
                      f"{_fmt(ani)}° (thesis 5.96° vs 59.61°) — {_verdict(iso < 15 and ani > 2 * iso)} "
                      f"(small = under 15°, large = more than twice){_tilt_tag('A.1', iso < 15 and ani > 2 * iso)}.")
    if "table_A_2" in t:
        d = t["table_A_2"]
        out.append("### Table A.2 — texture classification (%) and tilt error (degrees)\n")
        out.append("| set | ours: rate, tilt error | thesis: rate, tilt error |")
        out.append("|---|---:|---:|")
        for s, (rate, m, sd) in THESIS_A_2.items():
            r = _row(d, set=s)
            out.append(f"| {s} | {_fmt(r['texture_classification'])}, {_fmt(r['tilt_error_avg'])} ± "
                       f"{_fmt(r['tilt_error_std'])} | {rate}, {m} ± {sd} |")
        out.append("")
    out.append("### The thesis' claims\n")
    out.extend(claims)
    return "\n".join(out) + "\n"


#: A measured number; digits inside a name (``table_6_7``, ``T15``) are not numbers.
_NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def claim_lines(text: str) -> dict[str, tuple[str, bool]]:
    """The claims of a :func:`report` text: key -> (line, holds).

    The key is the claim's line with every number replaced by ``#`` and its verdict removed, so the
    same claim has the same key in the report of another run (another configuration)."""
    out = {}
    for ln in text.splitlines():
        if not ln.startswith("- ") or ("**holds**" not in ln and "**does not hold**" not in ln):
            continue
        body = ln.split(" — **")[0]
        out[_NUMBER.sub("#", body)] = (ln, "**holds**" in ln)
    return out


def _values(line: str) -> str:
    """The measured part of a claim line (after its first ': ', before the verdict)."""
    body = line.split(" — **")[0]
    return body.rsplit(": ", 1)[1] if ": " in body else body


def claim_statuses(main: list[Path], configurations: dict[str, list[Path]], most: int = 4) -> list[tuple[str, str]]:
    """Each claim of the main run with its status.

    ``holds under ideal`` where it holds in ``main`` (the ideal run); else ``explained by <name>
    (<values there>)`` naming every configuration (in the order given, at most ``most``) whose report
    makes it hold; else ``open``.  Returns (claim line of the main run, status) in the report's order.
    """
    base = claim_lines(report(main))
    others = {name: claim_lines(report(folders)) for name, folders in configurations.items()}
    out = []
    for key, (line, holds) in base.items():
        status = "holds under ideal" if holds else "open"
        if not holds:
            why = [f"{name} ({_values(claims[key][0])})" for name, claims in others.items()
                   if key in claims and claims[key][1]]
            if why:
                status = "explained by " + "; ".join(why[:most]) + (f"; and {len(why) - most} more" if len(why) > most else "")
        out.append((line, status))
    return out


def study_configurations(study: Path) -> dict[str, list[Path]]:
    """The configurations of a study folder (``experiments/error_budget.py``, ``tilt_study.py``): every
    sub-folder with a results ``manifest.json`` and tables, named ``<study>/<sub-folder>``, except
    ``ideal`` (the main run's own configuration)."""
    out = {}
    for sub in sorted(p for p in study.iterdir() if p.is_dir()):
        if sub.name != "ideal" and (sub / "manifest.json").is_file() and any(sub.glob("table_*.csv")):
            out[f"{study.name}/{sub.name}"] = [sub]
    return out


def statuses_markdown(rows: list[tuple[str, str]]) -> str:
    held = sum(s == "holds under ideal" for _, s in rows)
    expl = sum(s.startswith("explained") for _, s in rows)
    lines = [f"### Claim statuses ({held} hold under ideal, {expl} explained by a configuration, "
             f"{len(rows) - held - expl} open, of {len(rows)})", ""]
    lines += [f"{line} Status: {status}." for line, status in rows]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="thesis_report.py", description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", type=Path, help="pbrtex evaluate folders of the main (ideal) run")
    ap.add_argument("--explain", action="append", type=Path, default=[],
                    help="a study folder (error_budget.py, tilt_study.py) whose configurations may explain a "
                         "claim that does not hold; repeatable, tried in order")
    args = ap.parse_args(argv)
    missing = [str(f) for f in [*args.results, *args.explain] if not f.is_dir()]
    if missing:
        print(f"thesis_report: not a folder: {', '.join(missing)}", file=sys.stderr)
        return 2
    sys.stdout.write(report(args.results))
    if args.explain:
        confs: dict[str, list[Path]] = {}
        for study in args.explain:
            confs.update(study_configurations(study))
        sys.stdout.write("\n" + statuses_markdown(claim_statuses(args.results, confs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
