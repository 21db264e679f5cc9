"""Benchmark: what the cache across runs (pbrtex.cache) costs and saves on one CPS result.

Measures, in one run, photometric stereo of four synthetic Lambertian images (the baseline:
what a hit saves), a cache write of its result (what a miss adds) and a read (what a hit
costs), and prints the ratios, so the figures do not depend on the machine's load.  Also
checks that the value read back is the stored one bit for bit.

    python experiments/bench_cache.py [--size 256] [--repeat 5]
"""

from __future__ import annotations

import argparse
import tempfile
import time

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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256, help="image side in pixels")
    ap.add_argument("--repeat", type=int, default=5, help="runs per timing (the best is kept)")
    args = ap.parse_args()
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
