"""Direct prediction against the far render on shadow-free surfaces (docs/DESIGN.md §2, §5).

docs/DESIGN.md §2: where nothing is shadowed, a far pixel's radiance is the mean of the
near radiance over its footprint, so the direct prediction ``imaXY`` (CPS at
the near distance X, relit for the test light, area-averaged to Y's pixels) must
match the image rendered at Y up to Monte Carlo noise.  This script checks that
on rendered data, separating the parts of the error:

``ima``   :func:`pbrtex.predict.direct` of :func:`pbrtex.cps.solve` on the near
          photometric renders (what the evaluation calls imaXY);
``avg``   :func:`pbrtex.resample.area_average` of the *near render at the test
          light*: no photometric stereo at all, only the area weights (and, for
          the perspective camera, the change of viewpoint).  ``ima − avg`` is the
          photometric-stereo part;
``truth`` :func:`pbrtex.predict.direct` of a CPS result built from the near ground
          truth (albedo × E/π, normalised footprint-mean normal): the ideal local
          model.  It is *not* exact even without noise: a pixel's radiance is
          ``(E/π) L·mean(ρ n̂)`` and ``|mean n̂| < 1`` where the slope varies inside
          the pixel (see pbrtex.evaluation.prediction._ideal; the truth maps
          themselves are exact footprint means, :mod:`pbrtex.truth`);
``ima_lin`` ``ima`` with ``method="linear"`` (:func:`pbrtex.predict.direct`,
          :mod:`pbrtex.resample`): each near pixel reconstructed as linear
          (neighbour slopes) instead of uniform inside the area average; the
          same as ``ima`` at integer ratios.

Statistics (per texture, camera, ratio and prediction, pooled over the test
tilts and the far pixels of the registered region; every image is rendered
twice with independent seeds, r = 1, 2):

* ``mse``: the thesis' image error, mean squared ΔE*uv of prediction₁ vs far₁
  (:func:`pbrtex.metrics.luv_error`);
* ``floor``: the Monte Carlo noise floor of that number,
  ``MSE(far₁, far₂)/2 + MSE(pred₁, pred₂)/2`` — the far render's own noise plus
  the prediction's (the near images' noise carried through CPS and averaged
  down over the k² near pixels; 0 for ``truth``).  Noise of independent
  renders adds, so without a systematic error ``E[mse] = floor`` (to first
  order in the noise);
* ``sys``: the systematic part, ``mean((Luv pred₁ − Luv far₁)·(Luv pred₂ − Luv far₂))``
  over pixels: the noise of the two replicas is independent, so its
  expectation is the squared bias alone (no noise term), ± ``se`` its standard
  error (std of the per-pixel products / √n);
* verdict ``noise`` if ``sys ≤ 3 se`` (the prediction matches the far render
  within Monte Carlo noise: no systematic error detectable), else ``bias``;
  ``sys/floor`` gives the size of a detected bias in units of the noise.

Registration: the cameras share the axis, so the near view sits centred in the
far view at the integer offset ``N(k − 1)/(2k)`` far pixels (N = image size: a
multiple of 24 makes it an integer for k = 1.5, 2 and 4/3).  Exact for the
orthographic camera; for the perspective camera a point at height h is seen
displaced by ``x·h·(1/d_near − 1/d_far)`` relative to the two pixel grids.

Expectation under test: integer ratio (A→C = 2), orthographic: exact up to
noise.  Non-integer ratios (1.5, 4/3): the area-overlap weights assume every
partly covered near pixel is uniform, which is not exact when the radiance
varies inside a near pixel; the error should fall for smoother surfaces.  The
custom ``sine<λ>`` surfaces (plain albedo, one sinusoid of wavelength λ world
units = λ/footprint near pixels, slope amplitude fixed) measure that trend; for
them (orthographic) the script also computes the exact, noise-free area-weight
error of the *continuous* sine (:func:`oracle_rows`, footprint means by a
midpoint rule on one world grid nested in every pixel) to check the rendered
``sys`` against.

Surfaces: catalogue textures checked shadow-free at elevation 55°
(no shadowed point in ``render.probe_surface`` for T1, T2, T3, T12, T13; the rendered lit
fractions are reported) and the custom sines, via ``pbrtex.rig.load_rig``
overrides, ``pbrtex.renderjobs.surface_tile`` and ``pbrtex.render``.

Measured (defaults: 120 px, spp 64, 3 test tilts, seed 0; 7 min on 2 loaded cores):

* orthographic A→C (k = 2): all 9 surfaces within noise (|sys| ≤ 3 se, mse/floor
  0.96–1.03); ``ima`` ≈ ``avg``, so CPS adds no detectable error on shadow-free data;
* k = 1.5 and 4/3: a systematic error on every surface, ~7–180× the noise floor
  (ΔE² 0.009–1.0 at A→B, 0.015–2.3 at B→C; largest for T1, T13, whose albedo
  speckles are ~1 near pixel).  For the sines it falls about as 1/λ² (2.8–4.7× per doubling of λ: 0.45, 0.16, 0.041,
  0.0087 at λ = 3, 6, 12, 24 near px, A→B) and matches the noise-free oracle within
  1–8 %: it is the uniform-pixel assumption of the area weights, first order in the
  radiance gradient inside a near pixel.  Because the MC noise of smooth surfaces
  falls too, it stays ~40–180× the noise at every λ.  Linear reconstruction
  (``ima_lin``) cut it 1.5–5× at λ = 3 px and 500–10⁴× at λ = 24 px (not for
  T1/T13's pixel-size speckles).  These ``ima_lin`` numbers were measured with this
  script's former prototype (the same first-moment weights, no mixed term
  ``S_rc``, no mask), not yet rerun with the library's ``method="linear"``; the two
  agree except for the mixed term at partly covered corner pixels (a product of
  two first moments, ≤ 1/64) and next to invalid CPS pixels;
* perspective adds a viewpoint error already at k = 2 (ΔE² 0.003–0.22, rising with
  the relief height: T13 0.22), the same for ``ima`` and ``avg``.

Usage::

    .venv/bin/python experiments/prediction_vs_render.py [--size 120] [--spp 64]
        [--textures T1,T2,T3,T12,T13] [--sines 0.03,0.06,0.12,0.24]
        [--cameras orthographic,perspective] [--tilts 30,120,225] [--truth-samples 6]
        [--threads N] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pbrtex import cps, metrics, predict, render as R, renderjobs as RJ  # noqa: E402
from pbrtex.resample import area_average  # noqa: E402
from pbrtex.rig import load_rig  # noqa: E402

PAIRS = (("A", "B"), ("A", "C"), ("B", "C"))
#: Slope amplitude of the custom sines (max |∇h|; AASR ≈ 0.24 at 30°).
SINE_SLOPE = 0.35
SINE_ANGLE_DEG = 30.0
SINE_ALBEDO = (0.62, 0.45, 0.30)
#: Label of the direct prediction with linear near-pixel reconstruction.
LIN = "ima_lin"


# ------------------------------------------------------------------ surfaces

@dataclass(frozen=True)
class Sine:
    """``h = amp·sin(kx·x + ky·y)`` (world units), plain albedo ``SINE_ALBEDO``."""

    kx: float
    ky: float
    amp: float

    def radiance(self, x: np.ndarray, y: np.ndarray, light: np.ndarray, irradiance: float) -> np.ndarray:
        """Lambertian radiance ``(E/π) ρ max(0, n̂·L)`` of the continuous surface at world (x, y): (..., 3)."""
        c = np.cos(self.kx * x + self.ky * y)
        p, q = self.amp * self.kx * c, self.amp * self.ky * c
        shade = (-p * light[0] - q * light[1] + light[2]) / np.sqrt(1 + p * p + q * q)
        return (irradiance / math.pi) * np.asarray(SINE_ALBEDO)[None] * np.maximum(shade, 0.0)[..., None]


def sine_of(rig: Any, wavelength: float) -> Sine:
    """One plane sinusoid, wave vector at 30° from +x, snapped to the tile's harmonics."""
    n, m = RJ.tile_shape(rig)
    s = RJ.mesh_spacing(rig)
    py, px = n * s, m * s
    a = math.radians(SINE_ANGLE_DEG)
    fx = max(1, round(px * math.cos(a) / wavelength))
    fy = round(py * math.sin(a) / wavelength)
    kx, ky = 2 * math.pi * fx / px, 2 * math.pi * fy / py
    return Sine(kx, ky, SINE_SLOPE / math.hypot(kx, ky))


def sine_tile(rig: Any, wavelength: float) -> R.HeightTile:
    """The mesh tile of :func:`sine_of` (heights sampled every mesh spacing), plain albedo."""
    sn = sine_of(rig, wavelength)
    n, m = RJ.tile_shape(rig)
    s = RJ.mesh_spacing(rig)
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    h = sn.amp * np.sin(sn.kx * j * s + sn.ky * (-i * s))
    alb = np.broadcast_to(np.asarray(SINE_ALBEDO, np.float32), (n, m, 3))
    return R.HeightTile(h.astype(np.float32), np.ascontiguousarray(alb), s)


def oracle_image(sine: Sine, size: int, footprint: float, light: np.ndarray, irradiance: float,
                 sub: int = 8) -> np.ndarray:
    """Noise-free orthographic image of the *continuous* sine: footprint means by a ``sub × sub``
    midpoint rule per pixel, view centred on the origin.  (H, W, 3)."""
    half = size * footprint / 2
    u = (np.arange(size * sub) + 0.5) / sub * footprint - half
    out = np.empty((size, size, 3))
    for r in range(size):
        y = -u[r * sub:(r + 1) * sub]
        xx, yy = np.meshgrid(u, y)
        out[r] = sine.radiance(xx, yy, light, irradiance).reshape(sub, size, sub, 3).mean(axis=(0, 2))
    return out


def tile_for(rig: Any, name: str) -> R.HeightTile:
    if name.startswith("sine"):
        return sine_tile(rig, float(name[4:]))
    return RJ.surface_tile(rig, name)


def group_of(name: str) -> str:
    if name.startswith("sine"):
        return "sine"
    from pbrtex import textures

    return textures.catalogue()[name].group


# ------------------------------------------------------------------ rendering

@dataclass
class Captured:
    """Renders of one (surface, camera, distance): replica r -> tilt -> image, plus truth."""

    photometric: list[dict[float, np.ndarray]]
    test: list[dict[float, np.ndarray]]
    truth: dict[str, np.ndarray]
    lights: dict[float, np.ndarray]


def capture(rig: Any, tile: R.HeightTile, name: str, label: str, photometric: bool, tilts: list[float],
            truth_samples: int) -> Captured:
    view = R.View(tuple(rig.image_size), float(rig.footprint_at(label)), rig.camera,
                  float(rig.camera_distance(label)))
    settings = R.RenderSettings(spp=int(rig.spp), sampler=rig.sampler, integrator="direct",
                                irradiance=float(rig.irradiance))
    scene = R.load_scene(tile, view, settings, margin=float(rig.margin), variant=rig.variant)
    ph_tilts = list(rig.photometric_tilts_deg) if photometric else []
    all_tilts = ph_tilts + [t for t in tilts if t not in ph_tilts]
    lights = {t: rig.light_vector(t) for t in all_tilts}
    ph: list[dict[float, np.ndarray]] = [{}, {}]
    te: list[dict[float, np.ndarray]] = [{}, {}]
    for t in all_tilts:
        scene.set_light(lights[t])
        for r in (0, 1):
            img = scene.render(RJ.stable_seed(rig.seed, name, rig.camera, label, int(t), "replica", r)).astype(np.float64)
            if t in ph_tilts:
                ph[r][t] = img
            if t in tilts:
                te[r][t] = img
    tr = scene.truth([lights[t] for t in all_tilts], samples=truth_samples)
    truth = {"normal": tr["normal"].astype(np.float64), "albedo": tr["albedo"].astype(np.float64),
             "min_lit": tr["lit"].min(axis=0).astype(np.float64), "hit": tr["hit"]}
    del scene
    return Captured(ph, te, truth, lights)


def truth_result(c: Captured, white: float) -> cps.CPSResult:
    """A CPSResult from the ground truth (ideal local model)."""
    from pbrtex.conventions import gradient_from_normal

    n = c.truth["normal"]
    p, q = gradient_from_normal(n)
    h, w = p.shape
    return cps.CPSResult(albedo=c.truth["albedo"] * white, normal=n, p=p, q=q, valid=np.ones((h, w), bool),
                         code=np.zeros((h, w), np.int16), residual=np.zeros((h, w)),
                         lights=np.eye(3), method="truth")


# ------------------------------------------------------------------ statistics

def pooled_stats(pred: list[tuple[np.ndarray, np.ndarray]], far: list[tuple[np.ndarray, np.ndarray]],
                 white: float) -> dict[str, float]:
    """Pooled over tilts: ``pred`` and ``far`` lists of (replica 1, replica 2) RGB images."""
    d1s, d2s, ff, pp = [], [], [], []
    for (p1, p2), (f1, f2) in zip(pred, far):
        lp1, lp2 = metrics.luv_image(p1, white), metrics.luv_image(p2, white)
        lf1, lf2 = metrics.luv_image(f1, white), metrics.luv_image(f2, white)
        ok = np.isfinite(lp1).all(-1) & np.isfinite(lp2).all(-1) & np.isfinite(lf1).all(-1) & np.isfinite(lf2).all(-1)
        d1s.append((lp1 - lf1)[ok])
        d2s.append((lp2 - lf2)[ok])
        ff.append(np.sum((lf1 - lf2)[ok] ** 2, -1))
        pp.append(np.sum((lp1 - lp2)[ok] ** 2, -1))
    d1, d2 = np.concatenate(d1s), np.concatenate(d2s)
    n = d1.shape[0]
    prod = np.sum(d1 * d2, -1)
    mse = float(np.mean(np.sum(d1 ** 2, -1)))
    noise_far = float(np.mean(np.concatenate(ff))) / 2
    noise_pred = float(np.mean(np.concatenate(pp))) / 2
    sys_ = float(np.mean(prod))
    se = float(np.std(prod) / math.sqrt(n))
    floor = noise_far + noise_pred
    return {"n": n, "mse": mse, "noise_far": noise_far, "noise_pred": noise_pred, "floor": floor,
            "mse/floor": mse / floor if floor > 0 else np.nan, "sys": sys_, "se": se,
            "sys/floor": sys_ / floor if floor > 0 else np.nan,
            "verdict": "noise" if sys_ <= 3 * se else "bias"}


def offset(n_near: int, n_far: int, k: float) -> int:
    off = (n_far - n_near / k) / 2.0
    if abs(off - round(off)) > 1e-9:
        raise ValueError(f"size {n_near}: common-axis offset {off} is not an integer (use a multiple of 24)")
    return int(round(off))


def compare(near: Captured, far: Captured, k: float, tilts: list[float], white: float,
            res_near: list[cps.CPSResult], tres: cps.CPSResult) -> list[dict[str, Any]]:
    n_near = near.truth["normal"].shape[0]
    n_far = far.truth["normal"].shape[0]
    o = offset(n_near, n_far, k)
    m = int(math.floor(n_near / k + 1e-9))
    crop = (slice(o, o + m), slice(o, o + m))
    preds: dict[str, list] = {"ima": [], "avg": [], "truth": [], LIN: []}
    fars = []
    for t in tilts:
        L = far.lights[t]
        fars.append((far.test[0][t][crop], far.test[1][t][crop]))
        preds["ima"].append(tuple(predict.direct(res_near[r], L, k) for r in (0, 1)))
        preds[LIN].append(tuple(predict.direct(res_near[r], L, k, method="linear") for r in (0, 1)))
        preds["avg"].append(tuple(area_average(near.test[r][t], k)[0] for r in (0, 1)))
        tp = predict.direct(tres, L, k)
        preds["truth"].append((tp, tp))
    out = []
    for name, pr in preds.items():
        out.append({"prediction": name, **pooled_stats(pr, fars, white)})
    # the same with the prediction misregistered by one far pixel (power check: must be 'bias')
    shifted = [(np.roll(a, 1, axis=1), np.roll(b, 1, axis=1)) for a, b in preds["ima"]]
    out.append({"prediction": "ima shifted 1 px", **pooled_stats(shifted, fars, white)})
    return out


def oracle_rows(rig: Any, wavelength: float, tilts: list[float], white: float) -> list[dict[str, Any]]:
    """Area-weight bias of the continuous sine without any noise (orthographic): ``mse`` of the
    area-averaged near oracle image against the far one, pooled over the test tilts."""
    sine = sine_of(rig, wavelength)
    n = int(rig.image_size[0])
    # one world-space sample grid for every distance (12 samples per A pixel, 18 per B, 24 per C),
    # so the far quadrature points are exactly the union of the near ones: the oracle's error
    # is the area-weight error alone (0 at integer ratios up to rounding)
    imgs = {(d, t): oracle_image(sine, n, float(rig.footprint_at(d)), rig.light_vector(t), float(rig.irradiance),
                                 sub=int(round(12 * rig.ratio(d))))
            for d in ("A", "B", "C") for t in tilts}
    rows = []
    for near, far in PAIRS:
        k = rig.ratio(far) / rig.ratio(near)
        o = offset(n, n, k)
        m = int(math.floor(n / k + 1e-9))
        errs = [metrics.image_error(area_average(imgs[near, t], k)[0], imgs[far, t][o:o + m, o:o + m],
                                    white_radiance=white) for t in tilts]
        mse = float(np.sum([e.mse * e.n for e in errs]) / np.sum([e.n for e in errs]))
        rows.append({"pair": f"{near}→{far}", "k": round(k, 4), "oracle_mse": mse})
    return rows


# ------------------------------------------------------------------ main

def run(args: argparse.Namespace) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    surfaces = [t for t in args.textures.split(",") if t] + [f"sine{w}" for w in args.sines.split(",") if w]
    tilts = [float(t) for t in args.tilts.split(",")]
    rows = []
    lit_rows = []
    oracle: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    for camera in args.cameras.split(","):
        rig = load_rig(None, {"textures": ["T1"], "image_size": [args.size, args.size], "spp": args.spp,
                              "camera": camera, "truth_samples": args.truth_samples, "seed": args.seed,
                              "distances": {"A": 1.0, "B": 1.5, "C": 2.0}, "test_tilts_deg": tilts,
                              "margin": args.margin, "variant": args.variant})
        white = float(rig.irradiance) / math.pi
        for name in surfaces:
            t0 = time.perf_counter()
            tile = tile_for(rig, name)
            cap = {d: capture(rig, tile, name, d, d in ("A", "B"), tilts, args.truth_samples) for d in ("A", "B", "C")}
            for d, c in cap.items():
                lit_rows.append({"surface": name, "camera": camera, "distance": d,
                                 "shadowed_fraction": float((c.truth["min_lit"] < 1).mean()),
                                 "min_lit": float(c.truth["min_lit"].min()), "hit_min": float(c.truth["hit"].min())})
            res = {}
            for d in ("A", "B"):
                ph = list(rig.photometric_tilts_deg)
                S = np.stack([cap[d].lights[t] for t in ph])
                res[d] = [cps.solve(np.stack([cap[d].photometric[r][t] for t in ph]), S) for r in (0, 1)]
            for near, far in PAIRS:
                k = rig.ratio(far) / rig.ratio(near)
                tres = truth_result(cap[near], white)
                for r in compare(cap[near], cap[far], k, tilts, white, res[near], tres):
                    rows.append({"surface": name, "group": group_of(name), "camera": camera,
                                 "pair": f"{near}→{far}", "k": round(k, 4),
                                 "cps_code0": float(np.mean([(x.code == 0).mean() for x in res[near]])), **r})
            if name.startswith("sine") and camera == "orthographic":
                for r in oracle_rows(rig, float(name[4:]), tilts, white):
                    oracle.append({"surface": name, "camera": camera, **r})
            print(f"# {camera} {name}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    print(f"# total {time.perf_counter() - t_start:.1f} s", file=sys.stderr)
    return pd.DataFrame(rows), pd.DataFrame(lit_rows), pd.DataFrame(oracle)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=120, help="image size in px (a multiple of 24)")
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--textures", default="T1,T2,T3,T12,T13", help="shadow-free catalogue textures")
    ap.add_argument("--sines", default="0.03,0.06,0.12,0.24", help="wavelengths (world units) of custom sines")
    ap.add_argument("--cameras", default="orthographic,perspective")
    ap.add_argument("--tilts", default="30,120,225", help="test tilts (degrees)")
    ap.add_argument("--truth-samples", type=int, default=6)
    ap.add_argument("--margin", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--variant", default="auto")
    args = ap.parse_args(argv)
    if args.size % 24:
        ap.error("--size must be a multiple of 24 (integer common-axis offsets at k = 1.5, 2, 4/3)")
    R.set_thread_count(args.threads)
    df, lit, oracle = run(args)
    pd.set_option("display.width", 200)
    print(f"## Setup\n\nsize {args.size} px, spp {args.spp} (multijitter), footprint 0.01 at A, distances "
          f"A:B:C = 1:1.5:2, elevation 55°, test tilts {args.tilts}, truth {args.truth_samples}² rays, "
          f"seed {args.seed}; every image rendered twice (independent seeds).\n")
    print("## Shadow check (rendered truth, photometric + test lights)\n")
    print(lit.groupby(["surface", "camera"]).agg(shadowed_fraction=("shadowed_fraction", "max"),
                                                 min_lit=("min_lit", "min"), hit_min=("hit_min", "min"))
          .reset_index().to_markdown(index=False, floatfmt=".4g"))
    lin = LIN
    key = ["camera", "pair", "surface"]
    ima = df[df["prediction"] == "ima"].set_index(key)
    comp = pd.DataFrame({
        "group": ima["group"], "ima mse": ima["mse"], "floor": ima["floor"], "ima sys": ima["sys"],
        "± se": ima["se"], "sys/floor": ima["sys/floor"], "verdict": ima["verdict"],
        "avg sys": df[df["prediction"] == "avg"].set_index(key)["sys"],
        "truth sys": df[df["prediction"] == "truth"].set_index(key)["sys"],
        "lin sys": df[df["prediction"] == lin].set_index(key)["sys"],
        "lin verdict": df[df["prediction"] == lin].set_index(key)["verdict"],
    }).reset_index()
    print("\n## Direct prediction vs far render (ΔE*uv², pooled over test tilts and far pixels)\n")
    print("ima = predict.direct of the near CPS; floor = MC noise of that mse; sys = systematic part "
          "(cross-replica) ± se; verdict noise if sys ≤ 3 se. avg / truth / lin: sys of the area-averaged "
          "near render, of the ideal model from the near truth, and of predict.direct(method='linear').\n")
    print(comp.to_markdown(index=False, floatfmt=".3g"))
    print("\n## Verdict per ratio and camera\n")
    rows = []
    for (cam, pair), g in df.groupby(["camera", "pair"], sort=False):
        for pred in ("ima", lin):
            h = g[g["prediction"] == pred]
            rows.append({"camera": cam, "pair": pair, "prediction": pred, "surfaces": len(h),
                         "within_noise": int((h["verdict"] == "noise").sum()),
                         "median mse/floor": h["mse/floor"].median(), "max sys/floor": h["sys/floor"].max(),
                         "max sys": h["sys"].max()})
    print(pd.DataFrame(rows).to_markdown(index=False, floatfmt=".3g"))
    sines = df[(df["group"] == "sine") & df["prediction"].isin(["avg", "ima", lin])].copy()
    if len(sines):
        sines["wavelength_px"] = [float(s[4:]) / 0.01 for s in sines["surface"]]
        piv = sines.pivot_table(index=["camera", "pair", "prediction"], columns="wavelength_px", values="sys")
        if len(oracle):
            oracle["wavelength_px"] = [float(s[4:]) / 0.01 for s in oracle["surface"]]
            oracle["prediction"] = "oracle (continuous sine, no noise)"
            opiv = oracle.pivot_table(index=["camera", "pair", "prediction"], columns="wavelength_px",
                                      values="oracle_mse")
            piv = pd.concat([piv, opiv]).sort_index()
        print("\n## Sines: systematic part (ΔE*uv²) against wavelength (near pixels); oracle = exact "
              "area-weight error of the continuous sine (uniform-pixel weights)\n")
        print(piv.reset_index().to_markdown(index=False, floatfmt=".3g"))
        piv = sines.pivot_table(index=["camera", "pair", "prediction"], columns="wavelength_px", values="sys/floor")
        print("\n## Sines: systematic part / noise floor against wavelength (near pixels)\n")
        print(piv.reset_index().to_markdown(index=False, floatfmt=".3g"))
    cols = ["surface", "group", "camera", "pair", "k", "prediction", "n", "mse", "noise_far", "noise_pred",
            "floor", "mse/floor", "sys", "se", "sys/floor", "verdict"]
    print("\n## All comparisons (ΔE*uv², pooled over test tilts and far pixels)\n")
    print(df[cols].to_markdown(index=False, floatfmt=".3g"))


if __name__ == "__main__":
    main()
