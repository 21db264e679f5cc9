"""Benchmark: what the cache across runs (pbrtex.cache) costs and saves.

On one CPS result (default): photometric stereo of four synthetic Lambertian images (the
baseline: what a hit saves), a cache write of its result (what a miss adds) and a read (what a
hit costs), with the ratios, so the figures do not depend on the machine's load; the value
read back is checked bit for bit.

    python experiments/bench_cache.py [--size 256] [--repeat 5]

On a dataset (``--dataset``): ``pbrtex evaluate DATASET --no-figures`` five times in one
invocation, in a fresh temporary cache folder: uncached (``--no-cache``), cold (empty cache),
warm (the same again), and a study's next step, only the recognition's grey levels changed
(``{"recognition": {"levels": 64}}``), cached and uncached.  Prints wall and CPU seconds (the
process and its workers) of each and the ratios to the uncached run of the same config, the
cache's size, and whether every table (.csv and .md) is byte-identical to the uncached run of
its config (exit status 1 if not).

    python experiments/bench_cache.py --dataset DIR [--workers 2] [--experiments IDS] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pbrtex import cache as pc
from pbrtex import cps
from pbrtex.conventions import light_vector


def _images(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Four images of a sinusoidal Lambertian height field with a colour albedo, lights at 55°."""
    y, x = np.mgrid[0:size, 0:size] / size * 2 * np.pi
    p, q = 0.3 * np.cos(3 * x), 0.2 * np.cos(2 * y)
    n = np.stack([-p, -q, np.ones_like(p)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    albedo = np.stack([0.5 + 0.2 * np.sin(x), 0.6 + 0.1 * np.cos(y), np.full_like(x, 0.4)], -1)
    lights = np.stack([light_vector(np.radians(t), np.radians(55.0)) for t in (0, 90, 180, 270)])
    imgs = np.stack([albedo * np.clip(n @ L, 0, None)[..., None] for L in lights])
    return imgs, lights


def _best(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def _evaluate(dataset: Path, out: Path, extra: list[str]) -> tuple[float, float, str]:
    """Wall and CPU seconds (this child and its workers) of one evaluate run, and its cache line."""
    cmd = [sys.executable, "-m", "pbrtex.cli", "evaluate", str(dataset), "--out", str(out), "--force",
           "--no-figures", "--quiet", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    line = next((x for x in proc.stdout.splitlines() if x.startswith("cache")), "")
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), line


def _differ(a: Path, b: Path) -> list[str]:
    names = sorted({p.name for p in a.iterdir() if p.suffix in (".csv", ".md")}
                   | {p.name for p in b.iterdir() if p.suffix in (".csv", ".md")})
    return [n for n in names if not ((a / n).is_file() and (b / n).is_file()
                                     and (a / n).read_bytes() == (b / n).read_bytes())]


def bench_dataset(args: argparse.Namespace) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="pbrtex-bench-cache-"))
    out = args.keep or tmp
    common = (["--workers", str(args.workers)] if args.workers else []) + \
        (["--experiments", args.experiments] if args.experiments else [])
    (tmp / "levels.json").write_text(json.dumps({"recognition": {"levels": 64}}))
    cache = ["--cache", str(tmp / "cache")]
    levels = ["--config", str(tmp / "levels.json")]
    runs = [("uncached", ["--no-cache"], "uncached"), ("cold", cache, "uncached"), ("warm", cache, "uncached"),
            ("levels uncached", ["--no-cache", *levels], "levels uncached"),
            ("levels cached", [*cache, *levels], "levels uncached")]
    res: dict[str, tuple[float, float, str]] = {}
    bad = []
    try:
        for name, extra, ref in runs:
            folder = out / name.replace(" ", "-")
            res[name] = _evaluate(args.dataset, folder, [*common, *extra])
            w, c, line = res[name]
            ratio = "" if name == ref else f"   {res[ref][0] / w:5.2f}x wall, {res[ref][1] / c:5.2f}x cpu vs {ref}"
            print(f"{name:16s} wall {w:7.1f} s   cpu {c:7.1f} s{ratio}", flush=True)
            if line and "cache: off" not in line:
                print(f"{'':16s} {line}")
            if name != ref:
                d = _differ(out / ref.replace(" ", "-"), folder)
                bad += [f"{name}: {n}" for n in d]
                n_tab = len([p for p in folder.iterdir() if p.suffix in (".csv", ".md")])
                print(f"{'':16s} tables: {n_tab - len(d)} of {n_tab} files byte-identical to {ref}")
    finally:
        shutil.rmtree(tmp / "cache", ignore_errors=True)
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)
    print(f"\ndataset {args.dataset}; python {sys.version.split()[0]}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f} at the end; workers {args.workers or 'default'}")
    if bad:
        print("tables differ:\n  " + "\n  ".join(bad))
        raise SystemExit(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256, help="image side in pixels")
    ap.add_argument("--repeat", type=int, default=5, help="runs per timing (the best is kept)")
    ap.add_argument("--dataset", type=Path, default=None, help="benchmark pbrtex evaluate on this dataset instead")
    ap.add_argument("--workers", type=int, default=None, help="--workers of the evaluate runs")
    ap.add_argument("--experiments", default=None, help="--experiments of the evaluate runs")
    ap.add_argument("--keep", type=Path, default=None, help="keep the results folders here")
    args = ap.parse_args()
    if args.dataset is not None:
        bench_dataset(args)
        return
    imgs, lights = _images(args.size)
    result = cps.solve(imgs, lights)
    key = pc.stage_key("cps", inputs={}, config={"size": args.size}, code=pc.code_version(cps))
    with tempfile.TemporaryDirectory() as root:
        store = pc.Cache(root)
        t_solve = _best(lambda: cps.solve(imgs, lights), args.repeat)
        t_put = _best(lambda: store.put(key, result), args.repeat)
        t_get = _best(lambda: store.get(key), args.repeat)
        t_key = _best(lambda: pc.stage_key("cps", inputs={f"f{i}": "0" * 64 for i in range(8)},
                                           config={"cps": {}, "flatfield": "common"}, code="x",
                                           extra={"lights": lights}), args.repeat)
        back = store.get(key)
        same = all(np.asarray(getattr(result, f)).tobytes() == np.asarray(getattr(back, f)).tobytes()
                   for f in ("albedo", "normal", "p", "q", "valid", "code", "residual", "lights"))
        entries, nbytes = store.size()
    print(f"CPS result {args.size}x{args.size}: entry {nbytes / 1e6:.2f} MB ({entries} entry), "
          f"read back bit-identical: {same}")
    print(f"  solve {t_solve * 1e3:8.2f} ms   (baseline)")
    print(f"  put   {t_put * 1e3:8.2f} ms   = {t_put / t_solve:.3f} x solve (added by a miss)")
    print(f"  get   {t_get * 1e3:8.2f} ms   = {t_get / t_solve:.3f} x solve (cost of a hit; saves "
          f"{t_solve / t_get:.0f}x)")
    print(f"  key   {t_key * 1e3:8.3f} ms   = {t_key / t_solve:.4f} x solve")


if __name__ == "__main__":
    main()
