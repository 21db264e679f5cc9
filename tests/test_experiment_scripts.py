"""The ``experiments/exp_*.py`` wrappers share one behaviour for ``--experiments``: refused, exit 2."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


@pytest.mark.parametrize("script, ids", [("exp_6_3_1.py", "6.3.1"), ("exp_6_4.py", "6.4.1,6.4.2,6.4.3,6.4.4"),
                                         ("exp_appendix_a.py", "A.4.1,A.4.2")])
@pytest.mark.parametrize("flag", [["--experiments", "6.3.2"], ["--experiments=6.3.2"], ["-e", "6.3.2"], ["-e6.3.2"]])
def test_exp_scripts_refuse_experiments(tmp_path, script, ids, flag):
    proc = subprocess.run([sys.executable, str(EXPERIMENTS / script), str(tmp_path), "--out", str(tmp_path / "r"),
                           *flag], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"{script}: error: --experiments is fixed by this script ({ids})")
    assert not (tmp_path / "r").exists()


def test_every_exp_script_uses_the_one_entry_point():
    for f in sorted(EXPERIMENTS.glob("exp_*.py")):
        assert "from evaluate_ids import main" in f.read_text(), f.name
