"""experiments/thesis_report.py's claim statuses on hand-made Table 6.1 folders."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("thesis_report_t", ROOT / "experiments" / "thesis_report.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _table_6_1(folder: Path, rough_bb: float, ima: float, sur: float) -> Path:
    """A results folder with only Table 6.1: groups' avg (std 0) per approach."""
    folder.mkdir(parents=True)
    rows = []
    for a, v in (("tB vs BB", {"isotropic": 1.0, "directional": 2.0, "rough": rough_bb}),
                 ("tB vs imaAB", {"isotropic": ima, "directional": ima, "rough": ima}),
                 ("tB vs surAB", {"isotropic": sur, "directional": sur, "rough": sur})):
        r = {"approach": a}
        for g in ("isotropic", "directional", "rough"):
            r[f"{g}_avg"], r[f"{g}_std"] = v[g], 0.0
        r["overall_avg"], r["overall_std"] = sum(v.values()) / 3, 0.0
        rows.append(r)
    pd.DataFrame(rows).to_csv(folder / "table_6_1.csv", index=False)
    (folder / "manifest.json").write_text("{}")
    return folder


def test_statuses_hold_explained_open(tmp_path):
    tr = _module()
    # ideal: rough 1.5 < directional 2 (does not hold), imaAB 3 > surAB 2 (does not hold)
    main = _table_6_1(tmp_path / "main", rough_bb=1.5, ima=3.0, sur=2.0)
    study = tmp_path / "budget"
    _table_6_1(study / "ideal", rough_bb=9.0, ima=1.0, sur=2.0)      # the study's ideal: never used
    _table_6_1(study / "noise", rough_bb=1.8, ima=4.0, sur=2.0)       # neither holds
    _table_6_1(study / "relief", rough_bb=7.0, ima=5.0, sur=2.0)      # rough claim holds: 7 > 2
    confs = tr.study_configurations(study)
    assert list(confs) == ["budget/noise", "budget/relief"]
    got = dict((line.split(":")[0], status) for line, status in tr.claim_statuses([main], confs))
    assert got["- Rough surfaces have larger errors (tB vs BB)"] == \
        "explained by budget/relief (rough 7 vs ≤ 2 for the other groups)"
    assert got["- Direct prediction has smaller image error than via-surface (A→B)"] == "open"
    held = _table_6_1(tmp_path / "good", rough_bb=5.0, ima=1.0, sur=2.0)
    assert all(s == "holds under ideal" for _, s in tr.claim_statuses([held], confs))


def test_cli_prints_the_statuses(tmp_path):
    main = _table_6_1(tmp_path / "main", rough_bb=1.5, ima=1.0, sur=2.0)
    _table_6_1(tmp_path / "study" / "relief", rough_bb=7.0, ima=1.0, sur=2.0)
    proc = subprocess.run([sys.executable, str(ROOT / "experiments" / "thesis_report.py"), str(main), "--explain",
                           str(tmp_path / "study")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "1 hold under ideal, 1 explained by a configuration, 0 open, of 2" in proc.stdout
    bad = subprocess.run([sys.executable, str(ROOT / "experiments" / "thesis_report.py"), str(tmp_path / "nope")],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "nope" in bad.stderr


def test_claims_of_tables_6_7_and_6_8_are_distinct():
    """A claim's key drops its measured numbers, not the digits of a name: Table 6.7's and Table 6.8's
    otherwise identical claims stay two claims (they collapsed into one before, 27 claims read as 23)."""
    tr = _module()
    text = ("- table_6_7: rough textures cause most model-based errors: rough share 25.93 % — **does not hold**.\n"
            "- table_6_8: rough textures cause most model-based errors: rough share 80.06 % — **holds**.\n"
            "- Same claim for A→C (ratio 2, overall): PS part 3.254 vs distance part 3.131 — **holds**.\n")
    keys = tr.claim_lines(text)
    assert len(keys) == 3
    assert [h for _, h in keys.values()] == [False, True, True]
    # the same claim of another run (other numbers) has the same key
    other = tr.claim_lines(text.replace("25.93", "61.2").replace("3.254", "2.9e-01"))
    assert list(other) == list(keys)
