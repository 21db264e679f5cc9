"""Benchmark: a rendered prediction ("renAB") of a 408² view at 16 spp against the direct prediction.

Target: one rendered prediction of a thesis-size view (408 × 408 near pixels, ratio
1.5: a 272 × 272 far frame) at 16 samples per pixel costs at most about 1 s on 2 cores once the scene
is built — the scene is built once per (texture, near, far) and only the light changes between
predictions (:class:`pbrtex.predict.RenderedPredictor`).

The input is a CPS-like result built without rendering: the exact footprint means
(:func:`pbrtex.surface.footprint_means`) of a catalogue height tile's gradient, its albedo at the pixel
centres, and the rig's cast-shadow-free CPS convention of image units (albedo × E/π, E = π), with 2 %
of the pixels marked invalid (as CPS leaves shadow holes).  The script times, in one run:

* ``build``: :func:`pbrtex.predict.rendered_predictor` (heights, sub-facet shading, mesh, Mitsuba load);
* ``rendered``: :meth:`RenderedPredictor.predict` per light (median over ``--lights`` lights, after one
  warm-up render that compiles the kernels);
* ``direct``: :func:`pbrtex.predict.direct` per light (median), the baseline;

and prints the per-prediction times, their ratio, and the build time amortised over 24 lights (the
thesis rig's test tilts).

Usage::

    .venv/bin/python experiments/bench_rendered_prediction.py [--size 408] [--ratio 1.5] [--spp 16]
        [--texture T15] [--lights 12] [--threads 2] [--subdivision 2] [--mesh continuous]

Measured (shared 2-core x86-64 machine with a load average of about 5, llvm_ad_rgb, --threads 2,
defaults: T15, 408², ratio 1.5, 16 spp, subdivision 2, continuous mesh, perspective): 0.23 s per
rendered prediction against 0.057 s for the direct one (ratio 4.0); build 4.5 s, first render
0.4 s; with the build spread over 24 lights 0.42 s per light.  Target met.
"""

from __future__ import annotations

import argparse
import platform
import time
from dataclasses import dataclass

import numpy as np

from pbrtex import predict, render, surface, textures
from pbrtex.conventions import light_vector, normal_from_gradient


@dataclass
class FakeCPS:
    """The fields of a CPS result that the predictions read."""

    p: np.ndarray
    q: np.ndarray
    albedo: np.ndarray
    normal: np.ndarray
    valid: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape


def make_result(texture: str, size: int, footprint: float, seed: int) -> FakeCPS:
    m = 2
    surf = textures.make_surface(texture, (size * m, size * m), footprint / m, seed)
    _, p, q = surface.footprint_means(surf.height, m, footprint)
    alb = np.asarray(surf.albedo, np.float64)[::m, ::m]
    rng = np.random.default_rng(seed)
    valid = rng.random((size, size)) >= 0.02
    n = normal_from_gradient(p, q)
    nan = np.where(valid, 1.0, np.nan)
    return FakeCPS(p * nan, q * nan, alb * nan[..., None], n * nan[..., None], valid)


def median_time(fn, n: int) -> float:
    ts = []
    for i in range(n):
        t0 = time.perf_counter()
        fn(i)
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=408)
    ap.add_argument("--ratio", type=float, default=1.5)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--texture", default="T15")
    ap.add_argument("--lights", type=int, default=12)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--subdivision", type=int, default=2)
    ap.add_argument("--mesh", default="continuous", choices=render.FACET_MESHES)
    ap.add_argument("--camera", default="perspective", choices=("perspective", "orthographic"))
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()

    variant = render.select_variant("auto")
    render.set_thread_count(a.threads)
    f = 0.01
    res = make_result(a.texture, a.size, f, a.seed)
    d = a.size * f / 2 / np.tan(np.radians(15.0))
    view = render.View((a.size, a.size), f, a.camera, d)
    lights = light_vector(np.radians(np.linspace(0, 360, a.lights, endpoint=False) + 7.5), np.radians(55.0))

    t0 = time.perf_counter()
    pr = predict.rendered_predictor(res, a.ratio, view, spp=a.spp, subdivision=a.subdivision, mesh=a.mesh)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    pr.predict(lights[0], seed=0)                     # compiles the kernels
    warm = time.perf_counter() - t0
    t_ren = median_time(lambda i: pr.predict(lights[i], seed=i), len(lights))
    t_dir = median_time(lambda i: predict.direct(res, lights[i], a.ratio), len(lights))
    h, w = pr.shape
    print(f"machine: {platform.processor() or platform.machine()}, variant {variant}, {a.threads} Dr.Jit thread(s)")
    print(f"view {a.size}x{a.size} near px, ratio {a.ratio:g}: far frame {h}x{w}, {pr.options['spp']} spp, "
          f"{a.mesh} mesh, subdivision {a.subdivision}, {a.camera}; texture {a.texture}")
    print(f"build (heights, shading, mesh, Mitsuba load): {build:.2f} s; first render (kernel compile): {warm:.2f} s")
    print(f"rendered prediction: {t_ren:.3f} s per light (median of {len(lights)})")
    print(f"direct prediction:   {t_dir:.3f} s per light (median of {len(lights)})")
    print(f"ratio rendered / direct: {t_ren / t_dir:.2f}")
    print(f"rendered, build amortised over 24 lights: {t_ren + build / 24:.3f} s per light "
          f"(target: <= ~1 s per rendered prediction: {'met' if t_ren <= 1.0 else 'NOT met'})")


if __name__ == "__main__":
    main()
