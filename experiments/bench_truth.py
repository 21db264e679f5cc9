"""Benchmark: render time of a rig with the exact truth against the earlier ray-cast truth (prints; no assertions).

For every (texture, distance) job of the rig (default ``scenes/default.toml``),
in one run and one process, with one Dr.Jit thread per job as ``pbrtex render``
gives each of its workers on a 2-CPU machine:

1. the whole job (:meth:`pbrtex.renderjobs.RenderJob.run`: surface, scene,
   every image, the exact truth, all EXR writes) into a temporary folder;
   its CPU time ``t_job`` and the part spent in the truth ``t_exact``;
2. on a fresh scene of the same job, the exact truth and the earlier
   ray-cast truth (``LoadedScene.truth(method="raycast")``, ``truth_samples²``
   rays per pixel) timed alternately ``--repeats`` times, the minimum of each
   kept (``t_exact``, ``t_raycast``; one warm-up ray cast first, so that
   Dr.Jit's kernel compilation is not counted against it).

With ``rest = t_job − (the job's own exact-truth time)`` (images, surface,
EXR writes, the two new EXR files included), the job takes
``rest + t_exact`` with the exact truth and ``rest + t_raycast`` with the
ray-cast one.  Prints per job and the totals' ratio new/old: the
render-time rise.  CPU times (``time.process_time``) and minima of
interleaved runs, so that other users' load matters less.

Usage::

    .venv/bin/python experiments/bench_truth.py [RIG] [--textures T1,T15] [--distances A,C]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pbrtex import render as R  # noqa: E402
from pbrtex import renderjobs as RJ  # noqa: E402
from pbrtex.rig import load_rig  # noqa: E402


def truth_seconds(rig, texture: str, label: str, repeats: int) -> tuple[float, float]:
    """Minimum CPU seconds of the exact and of the ray-cast truth of one job, interleaved on one scene."""
    tile = RJ.surface_tile(rig, texture)
    view = R.View(tuple(rig.image_size), rig.footprint_at(label), rig.camera, rig.camera_distance(label))
    settings = R.RenderSettings(spp=rig.spp, sampler=rig.sampler, integrator=rig.integrator,
                                max_depth=rig.max_depth, irradiance=rig.irradiance)
    scene = R.load_scene(tile, view, settings, margin=rig.margin, variant=rig.variant)
    lights = [rig.light_vector(t) for t, _ in rig.lights()]
    scene.truth(lights[:1], samples=int(rig.truth_samples), method="raycast")     # warm-up (kernel compile)
    seed = RJ.stable_seed(rig.seed, texture, label, "truth")
    best = {"exact": float("inf"), "raycast": float("inf")}
    for _ in range(repeats):
        for method in ("raycast", "exact"):
            c0 = time.process_time()
            scene.truth(lights, samples=int(rig.truth_samples), method=method, seed=seed)
            best[method] = min(best[method], time.process_time() - c0)
    return best["exact"], best["raycast"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rig", nargs="?", default=None)
    ap.add_argument("--textures", default=None)
    ap.add_argument("--distances", default=None)
    ap.add_argument("--repeats", type=int, default=2, help="interleaved timings of each truth per job (minimum kept)")
    args = ap.parse_args()
    rig = load_rig(args.rig, {"textures": args.textures.split(",") if args.textures else None})
    variant = R.resolve_variant(rig.variant)
    R.select_variant(variant)
    R.set_thread_count(1)
    labels = args.distances.split(",") if args.distances else list(rig.labels)
    print(f"truth benchmark: rig {rig.name}, variant {variant}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}; truth_samples {rig.truth_samples}; CPU seconds, 1 Dr.Jit thread")
    print(f"{'job':8s} {'t_job':>7s} {'t_exact':>8s} {'t_raycast':>10s} {'new job':>8s} {'old job':>8s} {'ratio':>6s}")
    tot_new = tot_old = tot_exact = tot_ray = 0.0
    with tempfile.TemporaryDirectory(prefix="pbrtex-bench-truth-") as tmp:
        for t in rig.textures:
            for d in labels:
                job = RJ.RenderJob(rig, t, d, tmp, variant, threads=1)
                c0 = time.process_time()
                res = job.run()
                t_job = time.process_time() - c0
                t_ex, t_ray = truth_seconds(rig, t, d, args.repeats)
                rest = t_job - res.truth_cpu_seconds          # everything but the truth (incl. the new EXRs)
                new, old = rest + t_ex, rest + t_ray
                tot_new += new
                tot_old += old
                tot_exact += t_ex
                tot_ray += t_ray
                print(f"{t + '/' + d:8s} {t_job:7.2f} {t_ex:8.2f} {t_ray:10.2f} {new:8.2f} {old:8.2f} "
                      f"{new / old:6.3f}", flush=True)
    print(f"{'total':8s} {'':7s} {tot_exact:8.1f} {tot_ray:10.1f} {tot_new:8.1f} {tot_old:8.1f} {tot_new / tot_old:6.3f}")
    print(f"render time new/old = {tot_new / tot_old:.3f} (target <= 1.25); truth alone exact/raycast = "
          f"{tot_exact / tot_ray:.2f}")


if __name__ == "__main__":
    main()
