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


def test_neighbour_contrast_follows_the_light_axis_of_an_isotropic_surface():
    """experiments/neighbour_contrast_axis.py: Lambertian shading of a small-slope isotropic height field
    is ``∝ h_x cos τ + h_y sin τ``; the image's x derivative is then ``h_xx`` (τ = 0), its y derivative
    ``h_xy``, whose mean squares are in the ratio ∫cos⁴/∫cos²sin² = 3 for any isotropic spectrum: the
    x / y contrast ratio is well above 1 for a light along x and below 1 along y."""
    import importlib.util

    import numpy as np
    from scipy import ndimage

    spec = importlib.util.spec_from_file_location("nca", EXPERIMENTS / "neighbour_contrast_axis.py")
    nca = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(nca)
    h = ndimage.gaussian_filter(np.random.default_rng(0).normal(size=(256, 256)), 3.0, mode="wrap")
    hy, hx = np.gradient(h)
    rx = [nca.ratio(np.repeat((0.5 + 8.0 * (np.cos(t) * hx + np.sin(t) * -hy))[..., None], 3, axis=2), None)
          for t in (0.0, np.pi / 2)]
    along_x, along_y = (cx / cy for cx, cy in rx)
    assert 2.0 < along_x < 4.0 and 0.25 < along_y < 0.5
    assert [nca.axis_class(t) for t in (0, 15, 45, 90, 100, 135, 170, 225)] == \
        ["x (0/180)", "x (0/180)", "diagonal", "y (90/270)", "y (90/270)", "diagonal", "x (0/180)", "diagonal"]
