"""Least-squares photometric stereo of the fully lit pixels against the exact truth (prints a table).

On a pixel that no light of the photometric set shadows (true lit fraction 1
for all of them), the render is ``I_c = L · B_c`` with ``B_c`` the footprint
mean of ``ρ_c n̂`` (truth map ``rho_normal``, docs/DESIGN.md §2), so plain least
squares ``b_c = pinv(S) I_c`` over the photometric lights recovers ``B_c`` up
to the render's Monte Carlo noise.  Per texture and distance, over the fully
lit pixels: the median angle between the grey vectors ``Σ_c b_c`` and
``Σ_c B_c``, the median relative error of ``|b_c|`` against ``|B_c|`` (all
channels), and the median angle between ``Σ_c b_c`` and the ``normal`` map
(the normalised footprint-mean normal, which differs from the direction of
``B`` where albedo varies inside a pixel).  Datasets without ``rho_normal``
(rendered before the exact truth) get the last column only.

Usage::

    .venv/bin/python experiments/truth_ps_check.py DATASET [--textures T1,T15]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pbrtex import datasets  # noqa: E402
from pbrtex.metrics import angular_error  # noqa: E402


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(angular_error(a, b))


def check(ds: datasets.Dataset, texture: str, distance: str) -> dict[str, float]:
    ph = ds.images(texture, distance, "photometric")
    S = np.stack([ds.light(texture, distance, t, e) for e, t in ph])
    I = np.stack([ds.image(texture, distance, t, e) for e, t in ph]).astype(np.float64)     # (K, H, W, 3)
    lit = np.stack([ds.truth(texture, distance, "lit", tilt_deg=t, elevation_deg=e) for e, t in ph])
    full = np.all(lit == 1, axis=0)
    b = np.einsum("kl,khwc->hwcl", np.linalg.pinv(S).T, I)[full]                       # (n, 3ch, 3xyz)
    out = {"pixels": int(full.sum()), "fully_lit_fraction": float(full.mean())}
    normal = ds.truth(texture, distance, "normal").astype(np.float64)[full]
    out["angle_vs_normal_deg"] = float(np.median(angle_deg(b.sum(axis=1), normal)))
    if ds.has_truth_map(texture, distance, "rho_normal"):
        B = ds.truth(texture, distance, "rho_normal").astype(np.float64)[full]
        out["angle_vs_rho_normal_deg"] = float(np.median(angle_deg(b.sum(axis=1), B.sum(axis=1))))
        nb, nB = np.linalg.norm(b, axis=-1), np.linalg.norm(B, axis=-1)
        out["b_rel_error"] = float(np.median(np.abs(nb - nB) / nB))
        out["b_rel_error_p90"] = float(np.percentile(np.abs(nb - nB) / nB, 90))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--textures", default=None)
    args = ap.parse_args()
    ds = datasets.load(args.dataset)
    textures = args.textures.split(",") if args.textures else ds.textures
    note = ds.truth_note()
    if note:
        print(note)
    print("| texture | distance | fully lit px | median angle vs rho_normal (°) | median |b| rel. error "
          "| p90 |b| rel. error | median angle vs normal (°) |")
    print("|---|---|---:|---:|---:|---:|---:|")
    nan = float("nan")
    for t in textures:
        for d in ds.distances(t):
            r = check(ds, t, d)
            print(f"| {t} | {d} | {r['pixels']} ({r['fully_lit_fraction']:.0%}) | "
                  f"{r.get('angle_vs_rho_normal_deg', nan):.3f} | {r.get('b_rel_error', nan):.2%} | "
                  f"{r.get('b_rel_error_p90', nan):.2%} | {r['angle_vs_normal_deg']:.3f} |")


if __name__ == "__main__":
    main()
