"""experiments/error_budget.py on a CI-sized fixture of its --quick rig.

The budget's ``ideal`` row must be what ``pbrtex evaluate`` reports for the same
rig: the test evaluates the ideal render again in a separate folder and reads
the numbers from those tables itself.  The thesis row must carry the thesis'
published values, written out in this test with the tables they come from (and
experiments/thesis_report.py's copy of them must agree), and switching the sensor
noise on must raise the photometric-stereo error (a noisy image cannot be
predicted better than a noise-free one of the same scene).
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.render

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"pbrtex_{name}", ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def budget(tmp_path_factory):
    out = tmp_path_factory.mktemp("budget") / "b"
    cmd = [sys.executable, str(ROOT / "experiments" / "error_budget.py"), "--quick", "--size", "24",
           "--textures", "T1,T11,T15", "--configurations", "ideal,sensor", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={**__import__("os").environ,
                                                                              "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out, proc


def test_ideal_row_is_what_pbrtex_evaluate_reports(budget, tmp_path):
    out, _ = budget
    frame = pd.read_csv(out / "budget.csv").set_index("configuration")
    assert list(frame.index) == ["ideal", "sensor", "thesis"]
    cfg = out / "renders" / "ideal-evaluation.json"
    again = tmp_path / "again"
    proc = subprocess.run([sys.executable, "-m", "pbrtex.cli", "evaluate", str(out / "renders" / "ideal"),
                           "--out", str(again), "--quiet", "--no-figures", "--config", str(cfg)],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    t61 = pd.read_csv(again / "table_6_1.csv").set_index("approach")
    t64 = pd.read_csv(again / "table_6_4.csv").set_index("approach")
    t67 = pd.read_csv(again / "table_6_7.csv").set_index("texture")
    t68 = pd.read_csv(again / "table_6_8.csv").set_index("texture")
    split = pd.read_csv(again / "table_6_1_split.csv")
    a1 = pd.read_csv(again / "table_A_1.csv").set_index("measure")
    ideal = frame.loc["ideal"]
    want = {
        "tB_vs_BB": t61.loc["tB vs BB", "overall_avg"],
        "tB_vs_BB_rough": t61.loc["tB vs BB", "rough_avg"],
        "tB_vs_BB_isotropic": t61.loc["tB vs BB", "isotropic_avg"],
        "tB_vs_imaAB": t61.loc["tB vs imaAB", "overall_avg"],
        "tB_vs_surAB": t61.loc["tB vs surAB", "overall_avg"],
        "tC_vs_AC": t64.loc["tC vs AC", "overall_avg"],
        "tC_vs_BC": t64.loc["tC vs BC", "overall_avg"],
        "ps_part": split[(split.approach == "tB vs BB") & (split.region == "A view")].overall_avg.item(),
        "distance_part": split[(split.approach == "BB vs imaAB") & (split.region == "A view")].overall_avg.item(),
        "model_texture_B": t67.loc["Overall", "model_texture"],
        "naive_texture_B": t67.loc["Overall", "naive_texture"],
        "illuminant_B": t67.loc["Overall", "model_illuminant"],
        "model_texture_AB": t68.loc["Overall", "model_texture"],
        "render_texture_AB": t68.loc["Overall", "render_texture"],
        "tilt_error_isotropic": a1.loc["mean_abs_error_deg", "isotropic_avg"],
    }
    for k, v in want.items():
        assert ideal[k] == pytest.approx(float(v), rel=1e-5), k      # budget.csv keeps 6 significant digits
    assert 0 <= ideal["claims_hold"] <= ideal["claims_total"] and ideal["claims_total"] >= 20


#: The thesis' published numbers (X. Lladó's thesis; published constants, not results of this code), by
#: the budget's column names: Table 6.1 (image error tB vs BB overall and per group — isotropic,
#: directional, rough — and tB vs imaAB, tB vs surAB, overall means), Table 6.4 (tC vs AC, tC vs BC),
#: Table 6.7 (classification rates at distance B: best texture, model texture, naive texture, model
#: illuminant), Table 6.8 (prediction A→B: model texture, naive texture), Table A.1 (mean absolute tilt
#: error of the isotropic textures, degrees).
THESIS_PUBLISHED = {
    "tB_vs_BB": 9.2512, "tB_vs_BB_isotropic": 7.2346, "tB_vs_BB_directional": 6.7650, "tB_vs_BB_rough": 11.9886,
    "tB_vs_imaAB": 10.1352, "tB_vs_surAB": 10.2526,                                          # Table 6.1
    "tC_vs_AC": 11.4239, "tC_vs_BC": 13.2937,                                                # Table 6.4
    "best_texture_B": 100.0, "model_texture_B": 97.04, "naive_texture_B": 87.73, "illuminant_B": 70.15,  # 6.7
    "model_texture_AB": 89.57, "naive_texture_AB": 34.35,                                    # Table 6.8
    "tilt_error_isotropic": 5.96,                                                            # Table A.1
}
#: Budget columns the thesis does not report (blank in the thesis row).
NOT_IN_THESIS = ("ps_part", "distance_part", "claims_hold", "claims_total", "render_texture_AB")


def test_thesis_row_and_the_sensor_effect(budget):
    out, proc = budget
    frame = pd.read_csv(out / "budget.csv").set_index("configuration")
    thesis = frame.loc["thesis"]
    assert set(thesis.index) == set(THESIS_PUBLISHED) | set(NOT_IN_THESIS)
    for k, v in THESIS_PUBLISHED.items():
        assert thesis[k] == pytest.approx(v, rel=1e-6), k               # budget.csv keeps 6 significant digits
    for k in NOT_IN_THESIS:
        assert math.isnan(thesis[k]), k
    # thesis_report.py compares with its own copy of the same published tables: it must agree
    tr = _module("thesis_report")
    for k, (table, key) in {"tB_vs_BB": ("THESIS_6_1", "tB vs BB"), "tB_vs_imaAB": ("THESIS_6_1", "tB vs imaAB"),
                            "tB_vs_surAB": ("THESIS_6_1", "tB vs surAB"), "tC_vs_AC": ("THESIS_6_4", "tC vs AC"),
                            "tC_vs_BC": ("THESIS_6_4", "tC vs BC"),
                            "tilt_error_isotropic": ("THESIS_A_1", "isotropic")}.items():
        assert getattr(tr, table)[key][0] == THESIS_PUBLISHED[k], k
    for k, key in (("model_texture", "model_texture"), ("naive_texture", "naive_texture"),
                   ("illuminant", "model_illuminant"), ("best_texture", "best_texture")):
        for table, suffix in (("THESIS_6_7", "_B"), ("THESIS_6_8", "_AB")):
            if k + suffix in THESIS_PUBLISHED:
                assert getattr(tr, table)[key] == THESIS_PUBLISHED[k + suffix], (table, key)
    # 8-bit sRGB capture with shot and read noise: the photometric-stereo error can only grow
    assert frame.loc["sensor", "tB_vs_BB"] > frame.loc["ideal", "tB_vs_BB"]
    assert (out / "budget.png").stat().st_size > 10_000
    man = json.loads((out / "manifest.json").read_text())
    assert man["configurations"]["sensor"]["overrides"]["sensor"]["bits"] == 8
    assert man["configurations"]["ideal"]["overrides"] == {}
    assert "| tB_vs_BB" in (out / "budget.md").read_text()


def test_rerun_skips_complete_configurations(budget):
    out, _ = budget
    before = (out / "ideal" / "table_6_1.csv").stat().st_mtime_ns
    cmd = [sys.executable, str(ROOT / "experiments" / "error_budget.py"), "--quick", "--size", "24",
           "--textures", "T1,T11,T15", "--configurations", "ideal,sensor", "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env={**__import__("os").environ,
                                                                              "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "ideal: complete, skipped" in proc.stderr and "sensor: complete, skipped" in proc.stderr
    assert (out / "ideal" / "table_6_1.csv").stat().st_mtime_ns == before


def test_bad_options_fail_with_one_line(tmp_path):
    for args, msg in ((["--configurations", "ideal,glare"], "unknown configuration"),
                      (["--size", "50"], "multiple of 24")):
        proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "error_budget.py"), "--quick",
                               "--out", str(tmp_path / "x"), *args], capture_output=True, text=True, cwd=ROOT)
        assert proc.returncode == 2 and msg in proc.stderr


def test_budget_compare_marks_an_effect_that_changes_direction(tmp_path):
    """Hand-made budgets: sensor raises m1 in both (no mark), lowers m2 at 144 px and raises it at 408 px
    (marked), and a change within 2 % of |ideal| is no direction (no mark)."""
    cmp = _module("budget_compare")
    a = pd.DataFrame({"configuration": ["ideal", "sensor", "thesis"], "m1": [1.0, 2.0, 9.0],
                      "m2": [10.0, 8.0, 5.0], "m3": [100.0, 101.0, float("nan")]})
    b = pd.DataFrame({"configuration": ["ideal", "sensor", "relief", "thesis"], "m1": [2.0, 3.0, 2.5, 9.0],
                      "m2": [10.0, 12.0, 10.0, 5.0], "m3": [100.0, 99.5, 100.0, float("nan")]})
    pa, pb = tmp_path / "a.csv", tmp_path / "b.csv"
    a.to_csv(pa, index=False)
    b.to_csv(pb, index=False)
    text, flips = cmp.compare(cmp.read_budget(pa), cmp.read_budget(pb), ("144 px", "408 px"))
    assert flips == ["m2/sensor"]
    rows = {ln.split(" | ")[0].strip("| `"): ln for ln in text.splitlines() if ln.startswith("| `")}
    assert "8 → 12 **⇄**" in rows["m2"] and "1 → 2 |" in rows["m1"] and "⇄" not in rows["m3"]
    assert "relief" not in text.splitlines()[2]            # only the configurations of both
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "budget_compare.py"), str(pa),
                           str(tmp_path / "missing.csv")], capture_output=True, text=True)
    assert proc.returncode != 0 and "missing.csv" in proc.stderr
