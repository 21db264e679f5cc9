"""A prediction method registered from outside pbrtex and evaluated like the thesis' own.

The method, ``smooth``: the direct prediction (thesis imaAB) blurred by a Gaussian of ``sigma``
far pixels (NaN-aware), a stand-in for a research idea ("does a softer prediction match the far
capture better?").  One :func:`pbrtex.registry.register_prediction` call adds its rows
``tB vs smoothAB`` (Table 6.1), ``tC vs smoothAC`` / ``tC vs smoothBC`` (Table 6.4), its split and
detail rows and the columns ``smooth_texture`` / ``smooth_illuminant`` of Tables 6.7 and 6.8; this
script prints them next to imaAB's.  The same file works as a plug-in of the command line::

    pbrtex evaluate runs/demo --out runs/demo-eval --plugin experiments/plugin_example.py

Usage::

    python experiments/plugin_example.py [DATASET] [--sigma 1.0] [--experiments 6.3.2,6.3.4,6.4.3]

Without DATASET the default rig's tiny dataset is rendered to a temporary folder first
(``pbrtex render`` of ``pbrtex/data/default.toml`` with ``--textures T1,T11,T20``: about a
minute on 2 cores).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from pbrtex import predict, registry

SIGMA = 1.0  # far pixels; --sigma changes it


def smooth(result, light, ratio, view, *, seed, psf=None, min_coverage=0.5, method="box"):
    """The direct prediction blurred by a Gaussian of SIGMA far pixels (NaN where not predicted)."""
    image = predict.direct(result, light, ratio, psf=psf, min_coverage=min_coverage, method=method)
    return predict.apply_psf(image, SIGMA)


registry.register_prediction("smooth", smooth, options=("psf", "min_coverage", "method"), replace=True,
                             description="the direct prediction blurred by a Gaussian (plug-in example)")


def main(argv: list[str] | None = None) -> int:
    global SIGMA
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", nargs="?", type=Path, help="a pbrtex dataset (default: render a tiny one)")
    ap.add_argument("--sigma", type=float, default=SIGMA, help="blur in far pixels (default %(default)s)")
    ap.add_argument("--experiments", default="6.3.2,6.3.4,6.4.3", help="experiment ids (default %(default)s)")
    args = ap.parse_args(argv)
    SIGMA = args.sigma

    from pbrtex import datasets
    from pbrtex import evaluation as ev

    with tempfile.TemporaryDirectory() as tmp:
        root = args.dataset
        if root is None:
            root = Path(tmp) / "demo"
            rig = Path(__file__).resolve().parents[1] / "pbrtex" / "data" / "default.toml"
            print(f"rendering {rig.name} (T1, T11, T20) to {root} ...", file=sys.stderr)
            subprocess.run([sys.executable, "-m", "pbrtex.cli", "render", str(rig), "--out", str(root),
                            "--textures", "T1,T11,T20", "--quiet"], check=True)
        ds = datasets.load(root)
        results = ev.run(ds, args.experiments.split(","), config={"figure_textures": [],
                                                                  "predictions": ["ima", "smooth"]})
    tables = ev.collect_tables(results)
    for name in ("table_6_1", "table_6_4"):
        if name in tables:
            f = tables[name].frame
            print(f"\n{name} (mean squared ΔE*uv, overall over textures × test tilts):")
            print(f[["approach", "overall_avg", "overall_std"]].to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    for name in ("table_6_7", "table_6_8"):
        if name in tables:
            f = tables[name].frame
            cols = ["texture"] + [c for c in f.columns if c.startswith(("model_", "smooth_"))]
            print(f"\n{name} (classification rates, %):")
            print(f[cols].to_string(index=False, float_format=lambda v: f"{v:.1f}"))
    d = tables.get("table_6_1_detail")
    if d is not None:
        a = d.frame.loc[d.frame["comparison"] == "tB vs imaAB", "mse"].to_numpy()
        b = d.frame.loc[d.frame["comparison"] == "tB vs smoothAB", "mse"].to_numpy()
        print(f"\nsmoothAB better than imaAB on {int(np.sum(b < a))} of {len(a)} test images "
              f"(sigma = {SIGMA:g} far pixels)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
