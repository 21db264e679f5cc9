"""Benchmark: the 240 masked thesis features vs scikit-image graycomatrix + graycoprops.

Target: :func:`pbrtex.features.cooccurrence_features` computes the 240
masked features (4 angles × 20 distances × contrast/homogeneity/energy) of a
133×133 sub-image at 256 levels in at most 1/4 of the time scikit-image takes
for the same 80 *unmasked* matrices and their properties, i.e. ratio >= 4.

Both sides run in one process on the same image, alternately, ``--repeats``
times each; the medians are compared.  scikit-image gets the exact same 80
offsets (axis-aligned at distance d, diagonals at distance d·√2 so that its
rounding gives the chessboard offset), ``symmetric=False`` and
``normed=False`` (``graycoprops`` normalises itself; ``normed=True`` would only
make scikit-image slower), then ``graycoprops`` for 'contrast',
'homogeneity' and 'ASM'.  As a sanity check the script prints the largest
difference in contrast and energy (= ASM) on the unmasked image.

Usage::

    .venv/bin/python experiments/bench_glcm.py [--size 133] [--levels 256]
        [--repeats 21] [--invalid 0.05] [--seed 0]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np
from scipy import ndimage
from skimage.feature import graycomatrix, graycoprops

from pbrtex import features as F


def make_image(size: int, levels: int, invalid: float, seed: int):
    """A smooth random texture quantised to ``levels`` and a random validity mask."""
    rng = np.random.default_rng(seed)
    g = ndimage.gaussian_filter(rng.normal(size=(size, size)), 2.0, mode="wrap")
    g = (g - g.min()) / (g.max() - g.min())
    img = np.minimum(np.floor(g * levels), levels - 1).astype(np.uint8 if levels <= 256 else np.uint16)
    valid = rng.random((size, size)) >= invalid
    return img, valid


def skimage_features(img, levels):
    d = np.asarray(F.THESIS_DISTANCES, dtype=np.float64)
    # our 0°, 90° (pixel above) ↔ skimage 0, 3π/2; our 45°, 135° ↔ skimage 7π/4, 5π/4 at d·√2
    pa = graycomatrix(img, d, [0.0, 1.5 * np.pi], levels=levels, symmetric=False, normed=False)
    pd = graycomatrix(img, d * np.sqrt(2), [1.75 * np.pi, 1.25 * np.pi], levels=levels,
                      symmetric=False, normed=False)
    out = {}
    for prop in ("contrast", "homogeneity", "ASM"):
        a, b = graycoprops(pa, prop), graycoprops(pd, prop)  # (20 distances, 2 angles) each
        # reorder to our angle-major order (0°, 45°, 90°, 135°) × distances
        out[prop] = np.concatenate([a[:, 0], b[:, 0], a[:, 1], b[:, 1]])
    return out


def timed(fn, repeats):
    fn()  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return ts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=133)
    ap.add_argument("--levels", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--invalid", type=float, default=0.05, help="fraction of invalid pixels (ours)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    img, valid = make_image(args.size, args.levels, args.invalid, args.seed)
    offs = F.offsets(F.THESIS_DISTANCES, F.THESIS_ANGLES_DEG)
    n = len(offs)

    # sanity: same numbers on the unmasked image
    ours_full = F.cooccurrence_features(img, None, offs, args.levels)
    sk = skimage_features(img, args.levels)
    dcon = np.max(np.abs(ours_full[:n] - sk["contrast"]))
    dene = np.max(np.abs(ours_full[2 * n:] - sk["ASM"]))

    t_ours, t_ours_full, t_sk = [], [], []
    for _ in range(args.repeats):  # interleave so machine load affects both alike
        t_ours += timed(lambda: F.cooccurrence_features(img, valid, offs, args.levels), 1)
        t_ours_full += timed(lambda: F.cooccurrence_features(img, None, offs, args.levels), 1)
        t_sk += timed(lambda: skimage_features(img, args.levels), 1)
    m_ours, m_full, m_sk = (float(np.median(t)) for t in (t_ours, t_ours_full, t_sk))

    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"image {args.size}x{args.size}, {args.levels} levels, {n} offsets "
          f"({3 * n} features), {valid.mean():.1%} valid pixels (ours), repeats {args.repeats}")
    print(f"check (unmasked): max |Δcontrast| = {dcon:.3g}, max |Δenergy(ASM)| = {dene:.3g}")
    print(f"pbrtex masked   median {m_ours * 1e3:8.2f} ms")
    print(f"pbrtex unmasked median {m_full * 1e3:8.2f} ms")
    print(f"skimage         median {m_sk * 1e3:8.2f} ms  (graycomatrix x2 + graycoprops x6, unmasked)")
    ratio = m_sk / m_ours
    print(f"ratio skimage / pbrtex masked = {ratio:.1f}x  (target >= 4x: {'met' if ratio >= 4 else 'NOT met'})")


if __name__ == "__main__":
    main()
