"""experiments/protocol_sensitivity.py on the exact fixture dataset (recognition only, no renderer).

Each row of the study must be what its own ``pbrtex evaluate`` run wrote (the Overall rows of
table_6_7.csv / table_6_8.csv, read here directly); a choice whose options equal the defaults is the
default's row without a run of its own; the named moves are exactly the rates that differ from the
default's by more than 2 points; a rerun reuses every finished run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]
CHOICES = "levels_16,levels_256,standardise_none"


def _run(dataset: Path, out: Path, base: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(ROOT / "experiments" / "protocol_sensitivity.py"), str(dataset), "--out", str(out),
           "--choices", CHOICES, "--base", str(base), "--workers", "1"]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.fixture(scope="module")
def study(exact_dataset, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("protocol")
    base = tmp / "base.json"
    base.write_text(json.dumps({"predictions": ["ima"], "recognition": {"tilt_estimators": []}}))
    out = tmp / "s"
    proc = _run(exact_dataset, out, base)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return exact_dataset, out, base


def _overall(results: Path, stem: str) -> pd.Series:
    df = pd.read_csv(results / f"{stem}.csv")
    return df.loc[df["texture"] == "Overall"].iloc[0]


def test_rows_are_their_runs_overall_rates(study):
    _, out, _ = study
    frame = pd.read_csv(out / "protocol_sensitivity.csv").set_index("choice")
    assert list(frame.index) == ["default", "levels_16", "levels_256", "standardise_none", "thesis"]
    for choice in ("default", "levels_16", "standardise_none"):
        for tab, stem in (("6.7", "table_6_7"), ("6.8", "table_6_8")):
            row = _overall(out / choice, stem)
            for case in ("best", "model", "naive"):
                assert frame.loc[choice, f"{tab}_{case}_texture"] == pytest.approx(row[f"{case}_texture"], abs=1e-4)
    # 256 levels are the default: its row is the default's, without a run of its own
    assert not (out / "levels_256").exists()
    rates = [c for c in frame.columns if c[:3] in ("6.7", "6.8")]
    pd.testing.assert_series_equal(frame.loc["levels_256", rates], frame.loc["default", rates], check_names=False)
    # the thesis' published rates (Tables 6.7 and 6.8)
    assert frame.loc["thesis", "6.8_model_texture"] == pytest.approx(89.57)
    assert frame.loc["thesis", "6.7_naive_texture"] == pytest.approx(87.73)


def test_named_moves_are_the_rates_beyond_two_points(study):
    _, out, _ = study
    frame = pd.read_csv(out / "protocol_sensitivity.csv", keep_default_na=False).set_index("choice")
    rates = [c for c in frame.columns if c[:3] in ("6.7", "6.8")]
    for choice in ("levels_16", "standardise_none"):
        d = {c: float(frame.loc[choice, c]) - float(frame.loc["default", c]) for c in rates}
        want = sorted(c for c, v in d.items() if abs(v) > 2.0)
        got = sorted(x for x in str(frame.loc[choice, "moves_over_2"]).split(", ") if x)
        assert got == want, choice


def test_rerun_reuses_the_finished_runs(study):
    dataset, out, base = study
    before = {p: p.stat().st_mtime_ns for p in out.glob("*/table_6_7.csv")}
    proc = _run(dataset, out, base)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/table_6_7.csv")} == before
    assert "levels_16: reused" in proc.stderr


def test_unknown_choice_is_refused(exact_dataset, tmp_path):
    cmd = [sys.executable, str(ROOT / "experiments" / "protocol_sensitivity.py"), str(exact_dataset),
           "--out", str(tmp_path / "s"), "--choices", "levels_17"]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 2 and "levels_17" in proc.stderr


def test_results_report_carries_the_runs_numbers(study, tmp_path):
    """experiments/results_report.py on the default run: its Table 6.8 row and the sensitivity table are
    the runs' numbers (read from their CSVs here), and the commits are named."""
    dataset, out, _ = study
    md = tmp_path / "RESULTS.md"
    cmd = [sys.executable, str(ROOT / "experiments" / "results_report.py"), "--dataset", str(dataset),
           "--results", str(out / "default"), "--protocol", str(out), "--out", str(md)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = md.read_text(encoding="utf-8")
    row = _overall(out / "default", "table_6_8")
    assert f"| ours | {row['best_texture']:.4g} | {row['best_illuminant']:.4g} | {row['model_texture']:.4g}" in text
    assert (out / "protocol_sensitivity.md").read_text(encoding="utf-8").strip() in text
    assert "evaluated at" in text and "## Recognition across distance: diagnosis" in text
    # the baseline the study varies around, from its default run's resolved config
    cfg = json.loads((out / "default" / "manifest.json").read_text(encoding="utf-8"))["config"]
    said = (f"around its `default` row: features {'+'.join(cfg['recognition']['features'])}, rendered surface "
            f"{cfg['render_prediction']['height_method']}.")
    assert said in text
    # a main run with other families: both named
    other = tmp_path / "other"
    other.mkdir()
    man = json.loads((out / "default" / "manifest.json").read_text(encoding="utf-8"))
    man["config"]["recognition"]["features"] = ["lbp"]
    (other / "manifest.json").write_text(json.dumps(man), encoding="utf-8")
    sys.path.insert(0, str(ROOT / "experiments"))
    import results_report

    lines = results_report.protocol_section(out, other)
    assert said[:-1] + " — not the main run's defaults (features lbp, rendered surface" in lines[0]


def test_results_report_shows_a_variant_next_to_the_main_run(study, tmp_path):
    """--variant LABEL=DIR: the variant's Overall Table 6.8 row (read from its CSV here) beside the main
    run's, and the one option it changes named; a malformed --variant stops with exit 2."""
    dataset, out, _ = study
    md = tmp_path / "RESULTS.md"
    cmd = [sys.executable, str(ROOT / "experiments" / "results_report.py"), "--dataset", str(dataset),
           "--results", str(out / "default"), "--variant", f"levels16={out / 'levels_16'}", "--out", str(md)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = md.read_text(encoding="utf-8")
    sec = text[text.index("## Variants of the evaluation"):text.index("## Protocol sensitivity")]
    assert "`recognition.levels` = `16`" in sec
    for run, folder in (("main", out / "default"), ("levels16", out / "levels_16")):
        row = _overall(folder, "table_6_8")
        assert f"| {run} " in sec and f"{row['model_texture']:.2f}" in sec
    bad = subprocess.run(cmd[:-4] + ["--variant", str(out / "levels_16"), "--out", str(md)], capture_output=True,
                         text=True, cwd=ROOT, env=env)
    assert bad.returncode == 2 and "expected LABEL=DIR" in bad.stderr


def test_results_report_rough_ratio_and_a_variants_rendered_rows(tmp_path):
    """The per-texture rough ratio tB vs renAB / tB vs imaAB (hand-made detail rows: mean over the
    tilts, then the ratio) and Table 6.1's rendered rows of a variant beside the main run's."""
    sys.path.insert(0, str(ROOT / "experiments"))
    import results_report

    main, var = tmp_path / "main", tmp_path / "var"
    for folder, ren in ((main, 12.0), (var, 13.5)):
        folder.mkdir()
        (folder / "manifest.json").write_text(json.dumps({"config": {"x": 1 if folder == main else 2}}))
        pd.DataFrame([{"approach": a, "isotropic_avg": 1.0, "directional_avg": 1.0, "rough_avg": v,
                       "overall_avg": v / 2} for a, v in (("tB vs BB", 9.0), ("tB vs imaAB", 16.0),
                                                          ("tB vs renAB", ren))]).to_csv(folder / "table_6_1.csv",
                                                                                           index=False)
    rows = [{"texture": "T15", "group": "rough", "comparison": c, "tilt_deg": t, "mse": v}
            for c, vals in (("tB vs imaAB", (10.0, 14.0)), ("tB vs renAB", (6.0, 9.0))) for t, v in zip((0, 90), vals)]
    rows += [{"texture": "T1", "group": "isotropic", "comparison": "tB vs renAB", "tilt_deg": 0, "mse": 1.0},
             {"texture": "T1", "group": "isotropic", "comparison": "tB vs imaAB", "tilt_deg": 0, "mse": 2.0}]
    pd.DataFrame(rows).to_csv(main / "table_6_1_detail.csv", index=False)
    import re

    text = re.sub(" +", " ", "\n".join(results_report.rendered_section(main)))
    assert "| T15 | 12 | 7.5 | 0.625 |" in text and "T1 |" not in text  # (6 + 9) / 2 over (10 + 14) / 2
    var_text = re.sub(" +", " ", "\n".join(results_report.variants_section(main, (("other", var),))))
    assert "`x` = `2`" in var_text
    assert "| main | tB vs renAB | 12 | 6 |" in var_text and "| other | tB vs renAB | 13.5 | 6.75 |" in var_text
