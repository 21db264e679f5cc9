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

Two more measurements on a dataset, in one run each:

``--schedule DATASET``: ``pbrtex evaluate`` (in this process, ``--workers`` local processes, no cache, no
figures) with the rendered predictions inside the texture jobs (``render_prediction.jobs = "texture"``,
the earlier schedule) and in jobs of their own (``"split"``), alternating for ``--rounds``; prints the
wall times, their ratio, the machine's load (``uptime``), every job's time (the render jobs' sizes are
the measurement behind their granularity) and whether the tables are identical.

``--noise DATASET``: the Monte Carlo noise of the rendered predictions (two independent seeds,
:func:`pbrtex.evaluation.rendered.mc_noise_ms`, over the registered region) at ``--noise-spp`` samples
per pixel, against the image error ``t{F} vs ren{N}{F}`` of the same test image (its mean squared
ΔE*uv, which the noise's mean square adds to in expectation), per pair, every ``--every``-th test tilt.

Usage::

    .venv/bin/python experiments/bench_rendered_prediction.py --schedule DATASET [--workers 2] [--rounds 1]
        [--textures T1,T5]
    .venv/bin/python experiments/bench_rendered_prediction.py --noise DATASET [--noise-spp 4,16,64] [--every 4]
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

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


def uptime() -> str:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "load average %.2f, %.2f, %.2f" % os.getloadavg()


class TimedExecutor:
    """An executor whose maps record every job's (kind, label, seconds, finished at)."""

    def __init__(self, inner, t0: float) -> None:
        self.inner, self.t0, self.log = inner, t0, []
        self.name = inner.name

    def session(self):
        return self.inner.session()

    def map(self, fn, jobs, *, progress=None):
        for i, out in self.inner.map(fn, jobs, progress=progress):
            job = jobs[i]
            pl = getattr(job, "planned", None)
            label = (f"{pl.texture} {pl.near}->{pl.far} ({len(pl.lights)} lights)" if pl is not None
                     else f"{job.texture} {'+'.join(sorted({n for n, _ in job.stages}))}")
            self.log.append((fn.__name__, label, out.seconds, time.perf_counter() - self.t0))
            yield i, out


def schedule_benchmark(dataset: Path, workers: int, rounds: int, only: list[str] | None = None) -> None:
    from pbrtex import datasets
    from pbrtex import evaluation as ev
    from pbrtex.evaluation import tables as tb
    from pbrtex.executor import make_executor

    ds = datasets.load(dataset)
    sel = only or list(ds.textures)
    print(f"dataset {dataset}: textures {', '.join(sel)}; {workers} worker(s); {os.cpu_count()} CPUs")
    walls: dict[str, list[float]] = {"texture": [], "split": []}
    tables: dict[str, dict] = {}
    for r in range(rounds):
        for sched in ("texture", "split"):
            print(f"round {r + 1}, {sched:7s}: before: {uptime()}", flush=True)
            t0 = time.perf_counter()
            with make_executor(workers) as inner:
                ex = TimedExecutor(inner, t0)
                res = ev.run(ds, config={"render_prediction": {"jobs": sched}}, executor=ex, textures=sel)
            wall = time.perf_counter() - t0
            walls[sched].append(wall)
            tables[sched] = {n: (tb.to_csv(t), tb.to_markdown(t)) for n, t in ev.collect_tables(res).items()}
            print(f"round {r + 1}, {sched:7s}: wall {wall:6.1f} s; after: {uptime()}", flush=True)
            jobs = ex.log
            for kind in dict.fromkeys(k for k, *_ in jobs):
                ts = [s for k, _, s, _ in jobs if k == kind]
                print(f"    {kind}: {len(ts)} jobs, {sum(ts):.1f} s in all, median {np.median(ts):.2f} s, "
                      f"max {max(ts):.2f} s; last done at {max(e for k, *_, e in jobs if k == kind):.1f} s")
            for kind, label, sec, end in jobs:
                print(f"      {kind:12s} {label:32s} {sec:6.2f} s  done at {end:6.1f} s")
    wt, ws = float(np.median(walls["texture"])), float(np.median(walls["split"]))
    print(f"\nmedian wall: texture schedule {wt:.1f} s, split schedule {ws:.1f} s, ratio texture/split {wt / ws:.2f}")
    print("tables identical: " + ("yes" if tables["texture"] == tables["split"] else "NO"))


def noise_benchmark(dataset: Path, spps: list[int], every: int) -> None:
    import pandas as pd

    from pbrtex import datasets
    from pbrtex import evaluation as ev
    from pbrtex.evaluation import rendered
    from pbrtex.evaluation.prediction import image_errors
    from pbrtex.evaluation.prediction.registration import registration
    from pbrtex.metrics import luv_image

    ds = datasets.load(dataset)
    names = list(ds.textures)
    base = ev.make_config({})
    ctx0 = ev.Context(dataset=ds, config=base, textures=names)
    errs = {}
    for t in names:
        for near, far in (("A", "B"), ("A", "C"), ("B", "C")):
            for r in image_errors.prediction_errors(ctx0, t, near, far):
                if r["comparison"] == f"t{far} vs ren{near}{far}":
                    errs[(t, near + far, float(r["tilt_deg"]))] = r["mse"]
    print(f"dataset {dataset}: {len(names)} textures; {uptime()}")
    for spp in spps:
        ctx = ev.Context(dataset=ds, config=ev.make_config({"render_prediction": {"spp": spp}}), textures=names)
        rows = []
        for t in names:
            for near, far in (("A", "B"), ("A", "C"), ("B", "C")):
                pr = rendered.predictor(ctx, t, near, far)
                reg = registration(ctx, t, near, far)
                for e, tilt in ctx.images(t, far, "test")[::every]:
                    L = ctx.light(t, far, e, tilt)
                    pair = np.stack([reg.crop(luv_image(pr.predict(L, s), ctx.white_radiance)) for s in (11, 12345)])
                    rows.append((t, near + far, tilt, rendered.mc_noise_ms(pair), errs[(t, near + far, float(tilt))]))
        df = pd.DataFrame(rows, columns=["texture", "pair", "tilt_deg", "noise_ms", "error_ms"])
        df["share"] = df.noise_ms / df.error_ms
        print(f"\n{spp} spp: MC noise mean square {df.noise_ms.mean():.4f} ΔE² (median {df.noise_ms.median():.4f}) "
              f"against t vs ren {df.error_ms.mean():.3f} ΔE²: share of the mean square {df.share.mean():.3f} mean, "
              f"{df.share.max():.3f} max; noise RMS / error RMS {np.sqrt(df.share).mean():.3f} mean, "
              f"{np.sqrt(df.share).max():.3f} max ({len(df)} images)")
        print(df.groupby("pair")[["noise_ms", "error_ms", "share"]].mean().round(4).to_string())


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
    ap.add_argument("--schedule", type=Path, default=None, metavar="DATASET",
                    help="compare the texture and split schedules of pbrtex evaluate on DATASET")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--textures", default=None, help="--schedule: comma-separated textures (default: all)")
    ap.add_argument("--noise", type=Path, default=None, metavar="DATASET",
                    help="measure the rendered predictions' MC noise against their image errors on DATASET")
    ap.add_argument("--noise-spp", default="4,16,64")
    ap.add_argument("--every", type=int, default=4)
    a = ap.parse_args()
    if a.schedule is not None:
        schedule_benchmark(a.schedule, a.workers, a.rounds, a.textures.split(",") if a.textures else None)
        return
    if a.noise is not None:
        noise_benchmark(a.noise, [int(x) for x in a.noise_spp.split(",")], a.every)
        return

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
