"""Height from the gradient: accuracy against the footprint-mean truth, and timings.

For each catalogue texture the surface is sampled ``--oversampling`` times
finer than the pixel footprint (0.01, the rig's distance A) over one period of
``--size``² pixels; :func:`pbrtex.surface.footprint_means` gives the exact
footprint means of its bilinear interpolant (height, p, q) — the gradient an
ideal CPS would measure, and the height it should integrate to.  Pixels that
CPS would reject are emulated from cast and attached shadows, ray-cast on the
rendered mesh (:func:`pbrtex.render.probe_surface`, 2 × 2 points per mesh
cell), for the four photometric lights (elevation 55°, tilts 0/90/180/270): a
light is "dark" at a pixel where more than 25 % of the pixel's points are
shadowed, and a pixel with two or more
dark lights is invalid (CPS solves a pixel with one dark light from the other
three).  Their gradient is withheld (NaN).

Two images per texture: "period", one period of the texture (where
``periodic=True`` is right), and "crop", the centre of a tile 1.5 times as
wide, like a rendered view (the renderer crops each view from a larger tile,
so rendered images are not periodic).  Printed per image and method: the RMS
height error over the valid pixels, the same after removing the error's
least-squares plane (a slow drift across the image), and over the invalid
(filled) pixels, each relative to the RMS of the truth over the valid pixels
(truth and result both with mean 0 over the valid pixels); the number of
valid components and the time of ``surface.integrate``.  Then
the time of ``surface.fill_albedo`` on a 3-channel map with the same mask.
Timings are the median of ``--repeats`` runs, wall clock and CPU time of this
process (on a machine shared with other jobs the CPU time is the better
estimate of an idle machine's wall clock: the code is single-threaded but for
scipy's sparse LU), and are also printed as ratios
to a baseline measured in the same run: one full-grid Neumann Poisson solve by
DCT (``scipy.fft.dctn`` + ``idctn``) of the same size — the floor for any
integrator of a 2-D gradient.

Usage::

    .venv/bin/python experiments/surface_integration.py [--size 408] [--oversampling 2]
        [--textures T1,T3,T8,T15,T19,T20] [--repeats 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy.fft as sfft

from pbrtex import conventions, render, surface, textures

#: (scenario, method, options).  "period": the image is one period of the texture;
#: "crop": the image is the centre of a tile 1.5 times as wide, like a rendered view.
CONFIGS = [
    ("period", "frankot_chellappa", {}),
    ("period", "poisson", {"periodic": True}),
    ("period", "poisson", {}),
    ("crop", "frankot_chellappa", {}),
    ("crop", "poisson", {}),
    ("crop", "poisson", {"stencil": "trapezoid"}),
    ("crop", "poisson", {"fill": "harmonic"}),
]
FOOTPRINT = 0.01


def shadow_mask(height: np.ndarray, m: int, spacing: float) -> np.ndarray:
    """Valid pixels: fewer than two of the four photometric lights dark (module docstring)."""
    N, M = height.shape[0] // m, height.shape[1] // m
    tile = render.HeightTile(height, np.zeros(height.shape + (3,), np.float32), spacing)
    lights = [conventions.light_vector(np.radians(t), np.radians(55.0)) for t in (0, 90, 180, 270)]
    lit = render.probe_surface(tile, render.cell_points(height.shape, spacing, 2), lights)["lit"]
    frac = 1.0 - lit[:, :N * m, :M * m].reshape(len(lights), N, m, M, m, -1).mean(axis=(2, 4, 5))
    return (frac > 0.25).sum(axis=0) < 2


def median_time(fn, repeats: int) -> tuple[float, float, object]:
    """Median wall-clock and CPU (this process) seconds of ``fn()``, and its last result."""
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.median(cpu)), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=408)
    ap.add_argument("--oversampling", type=int, default=2)
    ap.add_argument("--textures", default="T1,T3,T8,T15,T19,T20")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    n, m, s = args.size, args.oversampling, FOOTPRINT
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, numpy {np.__version__}")
    x = np.random.default_rng(args.seed).normal(size=(n, n))
    base, base_cpu, _ = median_time(lambda: sfft.idctn(sfft.dctn(x, type=2, norm="ortho"), type=2, norm="ortho"),
                                    max(args.repeats, 5))
    print(f"baseline: one {n}x{n} DCT Poisson solve {base * 1e3:.1f} ms (CPU {base_cpu * 1e3:.1f} ms)\n")
    print("| texture | image | invalid | components | method | options | rms valid | rms valid − plane "
          "| rms invalid | wall s | CPU s | CPU / baseline CPU |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    xx, yy = conventions.pixel_centres((n, n), s)
    fills: dict[str, list[tuple[float, float]]] = {k: [] for k in surface.FILL_METHODS}
    for tex in args.textures.split(","):
        scenes = {}
        for scenario, size in (("period", n), ("crop", int(np.ceil(1.5 * n / 2)) * 2)):
            surf = textures.make_surface(tex, (size * m, size * m), s / m, args.seed)
            hbar, p, q = surface.footprint_means(surf.height, m, s)
            valid = shadow_mask(surf.height, m, s / m)
            o = (size - n) // 2
            crop = (slice(o, o + n), slice(o, o + n))
            scenes[scenario] = (hbar[crop], p[crop], q[crop], valid[crop])
            if scenario == "period":
                albedo = np.where(valid[..., None], np.asarray(surf.albedo[::m, ::m], np.float64), np.nan)
        for scenario, method, opts in CONFIGS:
            hbar, p, q, valid = scenes[scenario]
            pn, qn = np.where(valid, p, np.nan), np.where(valid, q, np.nan)
            truth = hbar - hbar[valid].mean()
            scale = np.sqrt(np.mean(truth[valid] ** 2))
            wall, cpu, h = median_time(lambda: surface.integrate(pn, qn, s, valid, method, **opts), args.repeats)
            err = h - truth
            ev = np.sqrt(np.mean(err[valid] ** 2)) / scale
            A = np.stack([xx[valid], yy[valid], np.ones(int(valid.sum()))], axis=1)
            resid = err[valid] - A @ np.linalg.lstsq(A, err[valid], rcond=None)[0]
            ep = np.sqrt(np.mean(resid ** 2)) / scale
            ei = np.sqrt(np.mean(err[~valid] ** 2)) / scale if (~valid).any() else float("nan")
            print(f"| {tex} | {scenario} | {1 - valid.mean():.3f} | {surface.components(valid)[0]} | {method} "
                  f"| {opts or ''} | {ev:.4f} | {ep:.4f} | {ei:.4f} | {wall:.3f} | {cpu:.3f} | {cpu / base_cpu:.0f} |")
        valid = scenes["period"][3]
        for name in fills:
            wall, cpu, _ = median_time(lambda: surface.fill_albedo(albedo, valid, name), args.repeats)
            fills[name].append((wall, cpu))
    print()
    for name, tc in fills.items():
        t, c = np.array(tc).T
        print(f"fill_albedo {name}: median over textures {np.median(t):.3f} s wall, {np.median(c):.3f} s CPU "
              f"(max {t.max():.3f} s wall; CPU {np.median(c) / base_cpu:.0f}x baseline)")


if __name__ == "__main__":
    main()
