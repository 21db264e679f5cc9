"""Benchmark of pbrtex rendering (prints numbers; no assertions).

1. Throughput of pbrtex's per-image path (``LoadedScene.set_light`` +
   ``LoadedScene.render``, i.e. light update, render and conversion to numpy)
   against a bare ``mi.render`` loop on the same loaded scene (a thesis-size
   400x400 scene at spp 64 by default).  The ratio should be >= 0.9.
2. Bitwise determinism of one image for a fixed seed across repeated renders
   and Dr.Jit thread counts.
3. Whole (texture, distance) jobs of the rig (default ``scenes/thesis.toml``
   at full size: the 28 unique tilts, the ground truth, the EXR files), one
   Dr.Jit thread each as each of ``pbrtex render``'s 2 workers on 2 CPUs: CPU
   and wall seconds, the CPU seconds per phase (surface generation, scene
   build, image renders, truth, EXR encoding/writing, other), and, measured
   in the same run right after each job, a bare ``mi.render`` loop of the
   job's images on the job's scene (scene built before the clock starts):
   the ratio job / bare is what pbrtex adds to Mitsuba's own work.  The
   full-rig time is EXTRAPOLATED from the measured jobs (25 textures x the
   rig's distances, CPU seconds over the cores).
4. ``--survey LABEL``: the truth of every texture at one distance, to scale section 3's truth.
5. ``--baseline-rev REV``: whole ``pbrtex render RIG --textures ... --workers 2`` runs of the
   revision ``REV`` (its tree exported, as in ``experiments/bench_evaluate.py``) and of this
   checkout, alternated ``--rounds`` times, each into an empty folder: wall and CPU seconds
   (the process and its workers), the ratio, and the full rig EXTRAPOLATED by its number of
   textures over ``--whole-textures``'s; the files that are byte-identical between the two
   (the truth maps, unless the truth changed; not the images when this checkout shares the
   camera samples, ``camera_samples``) are counted.

Usage::

    .venv/bin/python experiments/bench_render.py [--rig scenes/thesis.toml] [--textures T15,T1]
        [--distances A,B,C] [--repeats 8] [--skip-jobs] [--skip-throughput] [--spp N] [--truth-samples N]
        [--baseline-rev 8855029 --whole-textures T1,T5,T11,T15,T20 --rounds 1]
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
from pbrtex import truth as T  # noqa: E402
from pbrtex.rig import load_rig  # noqa: E402
from bench_evaluate import export_tree, git, imported_from, run_timed  # noqa: E402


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


#: Phases of a job timed in section 3: (label, module attribute path).  Patched in place for the job's run;
#: a name missing in this revision is skipped (so the script also times older revisions).
PHASES = (("surface", "pbrtex.renderjobs:surface_tile"),
          ("scene", "pbrtex.render:load_scene"),
          ("images", "pbrtex.render:LoadedScene.render"),
          ("truth", "pbrtex.render:LoadedScene.truth"),
          ("exr", "pbrtex.io:encode_exr"),
          ("exr", "pbrtex.io:write_exr"),
          ("exr", "pbrtex.io:write_bytes"))


class PhaseTimer:
    """CPU and wall seconds spent inside the :data:`PHASES` functions (outermost call only)."""

    def __init__(self) -> None:
        self.cpu: dict[str, float] = {}
        self.wall: dict[str, float] = {}
        self._saved: list[tuple[object, str, object]] = []
        self._depth = 0

    def __enter__(self) -> "PhaseTimer":
        import importlib

        for label, target in PHASES:
            mod_name, attr = target.split(":")
            owner: object = importlib.import_module(mod_name)
            *path, name = attr.split(".")
            for part in path:
                owner = getattr(owner, part)
            fn = getattr(owner, name, None)
            if fn is None:
                continue
            self._saved.append((owner, name, fn))
            setattr(owner, name, self._wrap(label, fn))
        return self

    def _wrap(self, label: str, fn):
        def timed(*a, **k):
            if self._depth:
                return fn(*a, **k)
            self._depth += 1
            c0, t0 = time.process_time(), time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self._depth -= 1
                self.cpu[label] = self.cpu.get(label, 0.0) + time.process_time() - c0
                self.wall[label] = self.wall.get(label, 0.0) + time.perf_counter() - t0
        return timed

    def __exit__(self, *exc) -> None:
        for owner, name, fn in reversed(self._saved):
            setattr(owner, name, fn)


def bare_loop(rig, texture: str, label: str) -> tuple[float, float, int]:
    """CPU and wall seconds of a bare ``mi.render`` loop over the job's lights on the job's scene (built
    before the clock starts; one warm-up render first), and the number of renders."""
    import drjit as dr
    import mitsuba as mi

    job = RJ.RenderJob(rig, texture, label, "", R.resolve_variant(rig.variant), threads=1)
    tile = RJ.surface_tile(rig, texture)
    view = R.View(tuple(rig.image_size), rig.footprint_at(label), rig.camera, rig.camera_distance(label))
    scene = R.load_scene(tile, view, job.settings(), margin=rig.margin, variant=job.variant)
    imgs = job.images()
    scene.set_light(rig.light_vector(imgs[0].tilt_deg))
    dr.eval(mi.render(scene.scene, seed=0, spp=scene.spp))
    c0, t0 = time.process_time(), time.perf_counter()
    for img in imgs:
        scene.set_light(rig.light_vector(img.tilt_deg))
        out = mi.render(scene.scene, seed=img.seed, spp=scene.spp)
        dr.eval(out)
        dr.sync_thread()
    return time.process_time() - c0, time.perf_counter() - t0, len(imgs)


def job_vs_bare(rig, textures: list[str], labels: list[str]) -> tuple[dict[tuple[str, str], dict], float | None]:
    """Section 3: each whole job (CPU, wall, per phase) and the bare loop on its scene, in this run; and the CPU
    seconds of writing the manifest of the measured textures (the client's serial tail; None unless every
    distance was measured)."""
    out = {}
    manifest_cpu = None
    R.set_thread_count(1)
    variant = R.resolve_variant(rig.variant)
    with tempfile.TemporaryDirectory(prefix="pbrtex-bench-") as tmp:
        for texture in textures:
            for label in labels:
                job = RJ.RenderJob(rig, texture, label, tmp, variant, threads=1)
                if hasattr(RJ, "_tile"):
                    RJ._tile.cache_clear()     # every job makes its surface, as when each runs on another worker
                with PhaseTimer() as pt:
                    c0, t0 = time.process_time(), time.perf_counter()
                    res = job.run()
                    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
                bcpu, bwall, n = bare_loop(rig, texture, label)
                rec = {"cpu": cpu, "wall": wall, "phases": dict(pt.cpu), "bare_cpu": bcpu, "bare_wall": bwall,
                       "images": res.rendered, "truth_maps": res.truth}
                rec["phases"]["other"] = cpu - sum(pt.cpu.values())
                out[(texture, label)] = rec
                ph = "  ".join(f"{k} {v:.1f}" for k, v in rec["phases"].items())
                print(f"   {texture}/{label}: job {cpu:.1f} CPU-s ({wall:.1f} s wall; {ph}); bare mi.render loop "
                      f"({n} images) {bcpu:.1f} CPU-s ({bwall:.1f} s wall); job / bare = {cpu / bcpu:.2f} CPU, "
                      f"{wall / bwall:.2f} wall", flush=True)
        if set(labels) == set(rig.labels):
            c0 = time.process_time()
            RJ.write_manifest(rig, tmp, variant, textures)
            manifest_cpu = time.process_time() - c0
    return out, manifest_cpu


def truth_survey(rig, label: str) -> dict[str, float]:
    """CPU seconds of the exact truth (every light of the rig) of each texture of the rig at one distance."""
    view = R.View(tuple(rig.image_size), rig.footprint_at(label), rig.camera, rig.camera_distance(label))
    lights = [rig.light_vector(t) for t, _ in rig.lights()]
    out = {}
    for texture in rig.textures:
        tile = RJ.surface_tile(rig, texture)
        c0 = time.process_time()
        T.footprint_truth(tile, view, lights, margin=rig.margin, samples=int(rig.truth_samples),
                          irradiance=rig.irradiance, seed=0)
        out[texture] = time.process_time() - c0
        print(f"   {texture}/{label}: truth {out[texture]:.1f} CPU-s", flush=True)
    return out


def run_render(tree: Path, rig_path: str, textures: str, out: Path, workers: int) -> tuple[float, float]:
    """Wall and CPU seconds (the process and its workers) of one ``pbrtex render`` of ``tree``'s code."""
    cmd = [sys.executable, "-m", "pbrtex.cli", "render", rig_path, "--out", str(out), "--textures", textures,
           "--workers", str(workers), "--quiet"]
    return run_timed(cmd, tree)


def tree_rig(tree: Path, rig_path: str) -> str:
    """The rig file of ``tree``: the same path inside it for a rig of this repository (each revision reads
    its own copy, with the keys it knows), else the file itself."""
    p = Path(rig_path).resolve()
    try:
        return str(tree / p.relative_to(ROOT))
    except ValueError:
        return str(p)


def side_by_side(rig, rig_path: str, rev: str, textures: list[str], rounds: int, workers: int) -> None:
    """Section 5: whole renders of ``rev`` and of this checkout, alternated."""
    import statistics

    sha = git("rev-parse", rev)
    with tempfile.TemporaryDirectory(prefix="pbrtex-bench-render-") as tmp:
        base = Path(tmp) / "baseline"
        export_tree(sha, base)
        for tree in (base, ROOT):
            where = imported_from(tree)
            if not where.startswith(str(tree)):
                raise SystemExit(f"{tree}: imported pbrtex from {where}")
        times: dict[str, list[tuple[float, float]]] = {"baseline": [], "new": []}
        outs = {}
        for r in range(rounds):
            for name, tree in (("baseline", base), ("new", ROOT)):
                out = Path(tmp) / f"{name}-{r}"
                times[name].append(run_render(tree, tree_rig(tree, rig_path), ",".join(textures), out, workers))
                outs[name] = out
                print(f"   round {r + 1}: {name} {times[name][-1][0]:.1f} s wall, {times[name][-1][1]:.1f} CPU-s",
                      flush=True)
        med = {k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v)) for k, v in times.items()}
        a, b = (sorted(p.relative_to(outs[k]) for p in outs[k].rglob("*.exr")) for k in ("baseline", "new"))
        same = [p for p in set(a) & set(b) if (outs["baseline"] / p).read_bytes() == (outs["new"] / p).read_bytes()]
        kinds = {k: sum(1 for p in same if p.parts[2] == k) for k in ("images", "truth")}
    scale = len(rig.textures) / len(textures)
    print(f"   median of {rounds} round(s): baseline {rev} ({sha[:7]}) {med['baseline'][0]:.1f} s wall "
          f"({med['baseline'][1]:.0f} CPU-s), this checkout {med['new'][0]:.1f} s wall ({med['new'][1]:.0f} CPU-s): "
          f"{med['baseline'][0] / med['new'][0]:.2f}x faster (wall), {med['baseline'][1] / med['new'][1]:.2f}x (CPU)")
    print(f"   EXTRAPOLATED full rig ({len(rig.textures)} textures, x {scale:.2f}): baseline "
          f"{med['baseline'][0] * scale / 60:.1f} min, this checkout {med['new'][0] * scale / 60:.1f} min")
    print(f"   files: baseline {len(a)}, this checkout {len(b)}; byte-identical: {len(same)} "
          f"(images {kinds['images']}, truth {kinds['truth']})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rig", default=str(ROOT / "scenes" / "thesis.toml"))
    ap.add_argument("--textures", default="T15", help="comma-separated: section 3's jobs (section 1: the first)")
    ap.add_argument("--distances", default=None, help="labels for the job timing (default: all of the rig's)")
    ap.add_argument("--repeats", type=int, default=8)
    ap.add_argument("--skip-jobs", action="store_true")
    ap.add_argument("--skip-throughput", action="store_true", help="only section 3")
    ap.add_argument("--survey", default=None, metavar="LABEL",
                    help="also time the truth of every texture of the rig at this distance, and scale section 3's "
                         "truth by it in the extrapolation")
    ap.add_argument("--spp", type=int, default=None, help="override the rig's spp")
    ap.add_argument("--truth-samples", type=int, default=None, help="override the rig's truth_samples")
    ap.add_argument("--baseline-rev", default=None, metavar="REV",
                    help="section 5: whole renders of REV against this checkout (e.g. 8855029)")
    ap.add_argument("--whole-textures", default="T1,T5,T11,T15,T20", help="section 5's textures")
    ap.add_argument("--rounds", type=int, default=1, help="section 5's alternated rounds")
    ap.add_argument("--workers", type=int, default=2, help="section 5's render workers")
    args = ap.parse_args()

    rig = load_rig(args.rig, {"spp": args.spp, "truth_samples": args.truth_samples})
    variant = R.select_variant(rig.variant)
    print(f"pbrtex render benchmark: rig {rig.name}, variant {variant}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f} (other users' work slows wall times)")
    textures = args.textures.split(",")
    if not args.skip_throughput:
        near = rig.labels[0]
        tp = throughput(rig, textures[0], near, args.repeats)
        print(f"1. throughput on {tp['texture']}/{tp['distance']} ({tp['size'][0]}x{tp['size'][1]}, spp {tp['spp']}, "
              f"{tp['mesh_triangles']} triangles, scene load {tp['scene_load_s']:.2f} s, {tp['threads']} threads):")
        print(f"   bare mi.render loop : {tp['bare_img_per_s']:.3f} images/s")
        print(f"   pbrtex set_light+render(+numpy): {tp['pbrtex_img_per_s']:.3f} images/s")
        print(f"   ratio pbrtex / bare = {tp['ratio']:.3f}  (target >= 0.9)")
        print(f"2. bitwise deterministic for a fixed seed across repeats and thread counts: {tp['deterministic']} "
              f"{tp['digests']}")
    if args.skip_jobs:
        if args.baseline_rev:
            whole_renders(args, rig)
        return
    labels = args.distances.split(",") if args.distances else list(rig.labels)
    print(f"3. whole jobs ({len(rig.lights())} unique tilts + truth, truth_samples {rig.truth_samples}, one Dr.Jit "
          "thread, as each of 2 workers on 2 CPUs) against a bare mi.render loop of the same images on the same "
          "scene; CPU seconds per phase:", flush=True)
    jobs, manifest_cpu = job_vs_bare(rig, textures, labels)
    cpu = sum(r["cpu"] for r in jobs.values())
    bare = sum(r["bare_cpu"] for r in jobs.values())
    phases: dict[str, float] = {}
    for r in jobs.values():
        for k, v in r["phases"].items():
            phases[k] = phases.get(k, 0.0) + v
    print(f"   measured jobs: {cpu:.1f} CPU-s, bare loop {bare:.1f} CPU-s: job / bare = {cpu / bare:.2f}; "
          + ", ".join(f"{k} {v / cpu:.0%}" for k, v in phases.items()))
    scale = len(rig.textures) * len(rig.labels) / len(jobs)
    ncpu = os.cpu_count() or 1
    total = cpu * scale
    print(f"   EXTRAPOLATED full rig ({len(rig.textures)} textures x {len(rig.labels)} distances = "
          f"{len(rig.textures) * len(rig.labels)} jobs, {len(rig.textures) * len(rig.labels) * len(rig.lights())} "
          f"images) as {len(jobs)} measured job(s) x {scale:.1f}: {total:.0f} CPU-s -> {total / ncpu / 60:.1f} min on "
          f"{ncpu} idle cores ({ncpu} workers; textures differ in surface generation and shadows, so this is a "
          f"guess of +-20% unless the measured textures are typical); bare renders alone {bare * scale / ncpu / 60:.1f} min")
    if args.survey:
        print(f"4. the truth of every texture at {args.survey} (where the measured textures stand among the rig's):",
              flush=True)
        sv = truth_survey(rig, args.survey)
        mean_all = sum(sv.values()) / len(sv)
        mean_meas = sum(sv[t] for t in textures) / len(textures)
        k = mean_all / mean_meas
        truth = phases.get("truth", 0.0)
        total2 = (cpu - truth + truth * k) * scale
        print(f"   mean truth over the rig's textures / over the measured ones = {k:.2f}: EXTRAPOLATED full rig with "
              f"the truth so scaled: {total2:.0f} CPU-s -> {total2 / ncpu / 60:.1f} min on {ncpu} idle cores")
        total = total2
    if manifest_cpu is not None:
        per_tex = manifest_cpu / len(textures)
        print(f"   manifest of the {len(textures)} texture(s) (hashes, truth errors; in the client after the jobs, "
              f"serial): {manifest_cpu:.1f} CPU-s -> {per_tex * len(rig.textures):.0f} s for the rig, to add to the "
              f"{total / ncpu / 60:.1f} min: {(total / ncpu + per_tex * len(rig.textures)) / 60:.1f} min")
    if args.baseline_rev:
        whole_renders(args, rig)
    print(f"   (load average now {os.getloadavg()[0]:.2f}: other users' work slows wall times, CPU times less)")


def whole_renders(args, rig) -> None:
    textures = args.whole_textures.split(",")
    print(f"5. whole renders of {len(textures)} textures ({', '.join(textures)}; {len(rig.labels)} distances, "
          f"{len(rig.lights())} unique tilts, {args.workers} workers) against {args.baseline_rev}, in empty folders:",
          flush=True)
    side_by_side(rig, args.rig, args.baseline_rev, textures, args.rounds, args.workers)
    print(f"   (load average now {os.getloadavg()[0]:.2f}: other users' work slows wall times, CPU times less)")


if __name__ == "__main__":
    main()
