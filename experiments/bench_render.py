"""Benchmark of pbrtex rendering (prints numbers; no assertions).

1. Throughput of pbrtex's per-image path (``LoadedScene.set_light`` +
   ``LoadedScene.render``, i.e. light update, render and conversion to numpy)
   against a bare ``mi.render`` loop on the same loaded scene (a thesis-size
   400x400 scene at spp 64 by default).  The ratio should be >= 0.9.
2. Bitwise determinism of one image for a fixed seed across repeated renders
   and Dr.Jit thread counts.
3. Time of whole (texture, distance) jobs of ``scenes/thesis.toml`` at full
   size (render of the 28 unique tilts, ground truth, EXR writes), and the
   full-rig time EXTRAPOLATED from them (25 textures x the measured distances).

Usage::

    .venv/bin/python experiments/bench_render.py [--rig scenes/thesis.toml] [--texture T15]
        [--distances A,B,C] [--repeats 8] [--skip-jobs] [--spp N] [--truth-samples N]
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pbrtex import render as R  # noqa: E402
from pbrtex import renderjobs as RJ  # noqa: E402
from pbrtex.rig import load_rig  # noqa: E402


def throughput(rig, texture: str, label: str, repeats: int) -> dict:
    import drjit as dr
    import mitsuba as mi

    tile = RJ.surface_tile(rig, texture)
    view = R.View(tuple(rig.image_size), rig.footprint_at(label), rig.camera, rig.camera_distance(label))
    settings = R.RenderSettings(spp=rig.spp, sampler=rig.sampler, integrator=rig.integrator,
                                max_depth=rig.max_depth, irradiance=rig.irradiance)
    t0 = time.perf_counter()
    scene = R.load_scene(tile, view, settings, margin=rig.margin, variant=rig.variant)
    load_s = time.perf_counter() - t0
    tilts = [t for t, _ in rig.lights()]
    lights = [rig.light_vector(t) for t in tilts]
    # warm-up (kernel compilation) for both paths
    scene.set_light(lights[0])
    scene.render(seed=0)
    img = mi.render(scene.scene, seed=0, spp=scene.spp)
    dr.eval(img)

    bare, ours = [], []
    for rep in range(repeats):           # interleave the two so machine load hits both alike
        t0 = time.perf_counter()
        img = mi.render(scene.scene, seed=rep, spp=scene.spp)
        dr.eval(img)
        dr.sync_thread()
        bare.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        scene.set_light(lights[rep % len(lights)])
        scene.render(seed=rep)
        ours.append(time.perf_counter() - t0)
    bare_ips = 1.0 / np.median(bare)
    ours_ips = 1.0 / np.median(ours)

    # determinism: same seed, repeated, and with other thread counts
    scene.set_light(lights[1])
    before = dr.thread_count()
    digests = {}
    for threads in (before, 1, max(2, before * 2)):
        dr.set_thread_count(threads)
        digests[threads] = hashlib.sha256(scene.render(seed=123).tobytes()).hexdigest()[:16]
    dr.set_thread_count(before)
    digests["repeat"] = hashlib.sha256(scene.render(seed=123).tobytes()).hexdigest()[:16]
    return {"texture": texture, "distance": label, "size": tuple(rig.image_size), "spp": scene.spp,
            "mesh_triangles": int(scene.scene.shapes()[0].face_count()), "scene_load_s": load_s,
            "bare_img_per_s": bare_ips, "pbrtex_img_per_s": ours_ips, "ratio": ours_ips / bare_ips,
            "deterministic": len(set(digests.values())) == 1, "digests": digests,
            "threads": before}


def job_times(rig, texture: str, labels: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    out, cpu = {}, {}
    with tempfile.TemporaryDirectory(prefix="pbrtex-bench-") as tmp:
        for label in labels:
            job = RJ.RenderJob(rig, texture, label, tmp, R.resolve_variant(rig.variant))
            t0, c0 = time.perf_counter(), time.process_time()
            res = job.run()
            out[label] = time.perf_counter() - t0
            cpu[label] = time.process_time() - c0
            print(f"   job {texture}/{label}: {res.rendered} images + {res.truth} truth maps in {out[label]:.1f} s wall, "
                  f"{cpu[label]:.1f} CPU-s", flush=True)
    return out, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rig", default=str(ROOT / "scenes" / "thesis.toml"))
    ap.add_argument("--texture", default="T15")
    ap.add_argument("--distances", default=None, help="labels for the job timing (default: all of the rig's)")
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--skip-jobs", action="store_true")
    ap.add_argument("--spp", type=int, default=None, help="override the rig's spp")
    ap.add_argument("--truth-samples", type=int, default=None, help="override the rig's truth_samples")
    args = ap.parse_args()

    rig = load_rig(args.rig, {"spp": args.spp, "truth_samples": args.truth_samples})
    variant = R.select_variant(rig.variant)
    print(f"pbrtex render benchmark: rig {rig.name}, variant {variant}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f} (other users' work slows wall times)")
    near = rig.labels[0]
    tp = throughput(rig, args.texture, near, args.repeats)
    print(f"1. throughput on {tp['texture']}/{tp['distance']} ({tp['size'][0]}x{tp['size'][1]}, spp {tp['spp']}, "
          f"{tp['mesh_triangles']} triangles, scene load {tp['scene_load_s']:.2f} s, {tp['threads']} threads):")
    print(f"   bare mi.render loop : {tp['bare_img_per_s']:.3f} images/s")
    print(f"   pbrtex set_light+render(+numpy): {tp['pbrtex_img_per_s']:.3f} images/s")
    print(f"   ratio pbrtex / bare = {tp['ratio']:.3f}  (target >= 0.9)")
    print(f"2. bitwise deterministic for a fixed seed across repeats and thread counts: {tp['deterministic']} "
          f"{tp['digests']}")
    if args.skip_jobs:
        return
    labels = args.distances.split(",") if args.distances else list(rig.labels)
    print(f"3. full-size jobs of {args.texture} ({len(rig.lights())} unique tilts + truth, "
          f"truth_samples {rig.truth_samples}):", flush=True)
    jt, jc = job_times(rig, args.texture, labels)
    scale = len(rig.labels) / len(labels) * len(rig.textures)
    total, total_cpu = sum(jt.values()) * scale, sum(jc.values()) * scale
    ncpu = os.cpu_count() or 1
    print(f"   EXTRAPOLATED full rig ({len(rig.textures)} textures x {len(rig.labels)} distances, "
          f"{len(rig.textures) * len(rig.labels) * len(rig.lights())} images) from these jobs:")
    print(f"     wall time at this load : {total:.0f} s = {total / 3600:.2f} h (1 worker)")
    print(f"     CPU time               : {total_cpu:.0f} CPU-s -> about {total_cpu / ncpu / 3600:.2f} h on an idle "
          f"{ncpu}-core machine")
    print(f"   (textures differ in cost only through surface generation and shadows; load average now "
          f"{os.getloadavg()[0]:.2f})")


if __name__ == "__main__":
    main()
