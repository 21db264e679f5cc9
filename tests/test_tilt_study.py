"""experiments/tilt_study.py on a CI-sized rig (the --quick rig at 48 px, two textures, the ideal render
and two protocol variants of it).

The study's rows must be what its configurations' own ``pbrtex evaluate`` results record: the share of
1-NN tilt estimates 180° off is counted here by hand from the run's per-sub-image estimates
(``table_6_7_detail.csv``), and the rate modulo 180° must be the illuminant rate plus that share (the
4 reference tilts come in opposite pairs, so an estimate right modulo 180° is right or opposite).  The
thesis row carries the thesis' published values, and a rerun skips every finished configuration.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.render

ROOT = Path(__file__).resolve().parents[1]
ARGS = ["--quick", "--size", "48", "--textures", "T1,T11", "--configurations", "ideal,same_cell,disjoint"]


def _study(out: Path, *extra: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, str(ROOT / "experiments" / "tilt_study.py"), *ARGS, "--out", str(out), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("tilt") / "s"
    proc = _study(out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return out


def test_rows_ideal_first_and_thesis_last(study):
    frame = pd.read_csv(study / "tilt_study.csv")
    assert list(frame["configuration"]) == ["ideal", "same_cell", "disjoint", "thesis"]
    for c in ("configuration", "best_illuminant_B", "model_illuminant_B", "model_illuminant_AB", "best_axis_B",
              "model_axis_B", "opposite_share", "tilt_error_isotropic", "tilt_error_anisotropic",
              "axis_error_isotropic", "sense_right_skewed"):
        assert c in frame, c
    t = frame.set_index("configuration").loc["thesis"]
    # the thesis' published values (X. Lladó: Table 6.7 best / model illuminant, Table 6.8 model
    # illuminant, Table A.1 isotropic / anisotropic mean tilt error in degrees)
    published = {"best_illuminant_B": 97.06, "model_illuminant_B": 70.15, "model_illuminant_AB": 66.80,
                 "tilt_error_isotropic": 5.96, "tilt_error_anisotropic": 59.61}
    for k, v in published.items():
        assert t[k] == pytest.approx(v), k
    assert math.isnan(t["opposite_share"]) and math.isnan(t["best_axis_B"])
    ideal = frame.set_index("configuration").loc["ideal"]
    assert math.isnan(ideal["sense_right_skewed"])          # no skewed relief among T1, T11
    for c in ("best_illuminant_B", "model_illuminant_B", "best_axis_B", "opposite_share", "axis_estimate_axis_B"):
        assert 0.0 <= ideal[c] <= 100.0, c
    assert (study / "tilt_study.png").stat().st_size > 10_000
    assert "| ideal" in (study / "tilt_study.md").read_text()
    man = json.loads((study / "manifest.json").read_text())
    assert man["configurations"]["same_cell"]["render"] == "ideal"        # a protocol variant: no new render
    assert man["configurations"]["same_cell"]["evaluation"] == {"recognition": {"reference_features": "same_cell"}}


def test_opposite_share_is_the_hand_count_of_the_estimates(study):
    frame = pd.read_csv(study / "tilt_study.csv").set_index("configuration")
    for conf in ("ideal", "same_cell", "disjoint"):
        detail = pd.read_csv(study / conf / "table_6_7_detail.csv")
        for case, col, rate, axis in (("best", "opposite_share", "best_illuminant_B", "best_axis_B"),
                                      ("model", "model_opposite_B", "model_illuminant_B", "model_axis_B")):
            rows = detail.loc[detail["case"] == case]
            n = opposite = right = 0
            for p, b in zip(rows["predicted_tilt_deg"], rows["true_bin_deg"]):
                n += 1
                off = round(float(p) - float(b)) % 360
                opposite += off == 180
                right += off == 0
            assert n == 2 * 8 * 9                     # 2 textures x 8 test tilts x 9 sub-images
            assert frame.loc[conf, col] == pytest.approx(100.0 * opposite / n, abs=1e-4), (conf, case)
            assert frame.loc[conf, rate] == pytest.approx(100.0 * right / n, abs=1e-4), (conf, case)
            assert frame.loc[conf, axis] == pytest.approx(100.0 * (right + opposite) / n, abs=1e-4), (conf, case)


def test_rerun_skips_finished_configurations(study):
    before = {c: (study / c / "table_6_7.csv").stat().st_mtime_ns for c in ("ideal", "same_cell", "disjoint")}
    proc = _study(study)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for c in before:
        assert f"{c}: complete, skipped" in proc.stderr
        assert (study / c / "table_6_7.csv").stat().st_mtime_ns == before[c]


def test_bad_configuration_fails_with_one_line(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "tilt_study.py"), "--quick", "--out",
                           str(tmp_path / "x"), "--configurations", "ideal,glare"],
                          capture_output=True, text=True, cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode != 0 and "unknown configuration" in proc.stderr and "glare" in proc.stderr
    assert not (tmp_path / "x").exists()
