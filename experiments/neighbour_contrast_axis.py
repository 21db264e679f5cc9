"""Does the contrast of neighbouring pixels follow the light's axis?  (The cue behind Table 6.7's
rendered tilt columns, docs/DESIGN.md §10 "Correction (session 8)".)

For every test image of the chosen textures at one distance: the GLCM contrast (thesis Table 5.1,
:func:`pbrtex.features.cooccurrence_features`, 256 levels of the luminance over the image's own
maximum, inside the dataset's region mask) at distance 1 along x (0°) and along y (90°), and their
ratio x / y.  Shading varies most along the light's tilt, so on any surface, isotropic or not, the
ratio is above 1 for lights near the x axis and below 1 near the y axis; Monte Carlo noise adds the
same to both and pulls the ratio toward 1.  Prints the mean ratio per texture for lights within 45°
of the x axis, within 45° of the y axis and on the diagonals, and writes the per-image rows
(``neighbour_contrast_axis.csv``) and the table (``.md``) to --out.

Usage::

    .venv/bin/python experiments/neighbour_contrast_axis.py DATASET --out DIR [--distance B]
        [--textures T1,T2,...] [--role test]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pbrtex import datasets, features, io  # noqa: E402


def axis_class(tilt_deg: float) -> str:
    """``"diagonal"`` for tilts at 45° + k·90°, else the axis (x: 0°/180°, y: 90°/270°) within 45°."""
    t = tilt_deg % 180.0
    if np.isclose(t % 90.0, 45.0):
        return "diagonal"
    return "x (0/180)" if (t < 45.0 or t > 135.0) else "y (90/270)"


def ratio(image: np.ndarray, valid: np.ndarray | None) -> tuple[float, float]:
    """GLCM contrast at distance 1 along x and along y of a linear RGB image (256 levels)."""
    grey = features.to_grey(np.asarray(image, np.float64), white=float(np.nanmax(image)))
    lev = features.quantise(grey, 256, valid)
    cx, cy = features.cooccurrence_features(lev, valid, features.offsets([1], [0, 90]), 256)[:2]
    return float(cx), float(cy)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--distance", default="B")
    ap.add_argument("--textures", default=None, help="comma-separated (default: the isotropic group)")
    ap.add_argument("--role", default="test")
    a = ap.parse_args(argv)
    ds = datasets.load(a.dataset)
    textures = (a.textures.split(",") if a.textures
                else [t for t in ds.textures if ds.group(t) == "isotropic"])
    rows = []
    for t in textures:
        valid = ds.region_mask(t, a.distance)
        for el, tilt in ds.images(t, a.distance, a.role):
            cx, cy = ratio(ds.image(t, a.distance, tilt_deg=tilt, elevation_deg=el), valid)
            rows.append({"texture": t, "group": ds.group(t), "tilt_deg": float(tilt), "axis": axis_class(tilt),
                         "contrast_x": cx, "contrast_y": cy, "ratio_x_over_y": cx / cy})
    if not rows:
        print(f"no {a.role} images of {textures} at {a.distance}", file=sys.stderr)
        return 1
    d = pd.DataFrame(rows)
    table = d.groupby(["texture", "axis"], sort=False).ratio_x_over_y.mean().unstack()
    table = table.reindex(textures)[[c for c in ("x (0/180)", "diagonal", "y (90/270)") if c in table]]
    a.out.mkdir(parents=True, exist_ok=True)
    md = (f"Contrast of horizontal over vertical neighbours (GLCM d = 1, 256 levels), mean per light axis, "
          f"{a.role} images at {a.distance}\n\n" + table.round(3).to_markdown() + "\n")
    with io.atomic_path(a.out / "neighbour_contrast_axis.csv") as tmp:
        d.to_csv(tmp, index=False)
    with io.atomic_path(a.out / "neighbour_contrast_axis.md") as tmp:
        tmp.write_text(md, encoding="utf-8")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
