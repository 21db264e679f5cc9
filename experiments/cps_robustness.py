"""How the CPS decisions survive capture effects: partial shadows, sensor noise and highlights (docs/DESIGN.md §4).

The photometric sets are those of experiments/cps_thresholds.py (``probe_set`` /
``shade``): catalogue textures (pbrtex.textures.make_surface) ray-cast on the
rendered mesh by pbrtex.render.probe_surface at ``rays²`` stratified rays per
camera pixel — exact face normals, albedo and cast / attached shadows per ray —
at three camera footprints (near pixel 0.01 world units and 1.5×, 2× that, as the
default rig's distances A, B, C; the mesh keeps 0.005 between vertices, so a far
pixel covers more relief and more partial shadow), Lambertian or with a white
Blinn–Phong lobe added per ray (``--specular``, ``--shininess``), then noiseless
or through pbrtex.sensor (Poisson shot noise at ``gain`` electrons full scale —
16 000 and 4 000 by default — read noise 2 e⁻, clip at 1).  Truth per pixel and light, exact for the rays: the
lit fraction (*shadowed*: < 1), the specular share of the pixel's grey radiance
(*highlighted*: > pbrtex.evaluation.prediction.HIGHLIGHT_SHARE = 0.1), and the
normalised mean face normal (the dataset's truth normal, docs/DESIGN.md §2); also the
direction of the footprint mean of ρ̄ n̂, which is what CPS recovers from an
unshadowed pixel (the two differ where albedo varies inside a pixel).

Texture sets (every rough texture of the catalogue, T15–T25): the decisions were
tuned on ``TUNE`` only; ``HELD_OUT`` gives the final numbers; ``OTHER`` (isotropic
and directional textures) checks that nothing gets worse elsewhere.

Measures per method and condition, pooled over the textures and footprints of a
set (the per-pixel arrays side by side):

* ``p95``, ``mean``, ``med``: angular error (degrees) over the pixels marked
  valid, against the truth normal; ``p95B`` against the mean ρ̄ n̂ direction;
  ``worst``: the largest per-(texture, footprint) ``p95``;
* ``valid``: valid fraction of all pixels; ``lit_v``: of the fully lit pixels
  (lit fraction 1 for all four lights), and ``lit_min`` the smallest per set;
* shadow detection per (pixel, image) pair against lit fraction < 1: an image is
  *not used* at a pixel where it is rejected there (codes 1k–4k) or the pixel is
  not reconstructed; ``s_rec`` / ``s_prec`` are recall and precision of *not used*;
  ``px_rec`` / ``px_prec`` the per-pixel ones of
  pbrtex.evaluation.prediction.shadow_detection (the truth.cps rows);
* the last row, ``oracle (truth-informed)``, takes its decisions from the truth
  (a pair is bad where shadowed or highlighted; one bad image: solved without
  it; two or more: invalid): the error and valid fraction that the noise and
  the truth-vs-recoverable difference leave to any decision on these images;
* with highlights (pbrtex.evaluation.prediction.highlight_detection): ``h_rec``
  (highlighted pairs not used), ``h_prec`` (pixels rejected as a highlight whose
  image is highlighted), and over the unshadowed pixels with exactly one
  highlighted image the valid fraction ``1h_v`` and angular errors ``1h_mean``,
  ``1h_p95``; ``clean_v``: valid fraction of the fully lit pixels with no
  highlighted image.

Usage::

    .venv/bin/python experiments/cps_robustness.py            # the tables (about 10 min on 2 shared cores)
    .venv/bin/python experiments/cps_robustness.py --sweep    # the option grid of 'robust' on TUNE
    .venv/bin/python experiments/cps_robustness.py --quick    # a smoke test

Needs Mitsuba (the llvm_ad_rgb variant) for the ray casts.
"""

from __future__ import annotations

import argparse
import itertools
import time
from dataclasses import dataclass

import numpy as np

from cps_thresholds import probe_set, shade
from pbrtex import cps, metrics, sensor
from pbrtex.evaluation import prediction as pr

TUNE = ["T15", "T17", "T20", "T22", "T25"]
HELD_OUT = ["T16", "T18", "T19", "T21", "T23", "T24"]
OTHER = ["T1", "T5", "T8", "T11", "T14"]
#: (footprint, mesh vertices per pixel per axis, rays per pixel per axis): 0.005 between vertices, about
#: 16 rays per 0.01² of surface
FOOTPRINTS = [(0.01, 2, 4), (0.015, 3, 6), (0.02, 4, 8)]
READ_NOISE = 2.0


def robust(gain: float | None, **extra) -> dict:
    """Options of the robust method with the sensor's own noise model (None: noiseless)."""
    return dict(method="robust", noise=None if gain is None else cps.noise_model(gain, READ_NOISE), **extra)


#: The methods compared in the tables: name -> options for cps.solve given the sensor gain.  "robust" is the
#: method with its defaults (the noise estimated from the images); "noise=model" gives it the sensor's model,
#: and the ablations below it start from there.
METHODS = {
    "least_squares": lambda gain: dict(method="least_squares"),
    "barsky_petrou": lambda gain: dict(method="barsky_petrou"),
    "robust": lambda gain: dict(method="robust"),
    "robust noise=model": robust,
    "robust noise=None": lambda gain: dict(method="robust", noise=None),
    "robust noise=model ambiguous=support": lambda gain: robust(gain, ambiguous="support"),
    "robust noise=model ambiguous=cues": lambda gain: robust(gain, ambiguous="cues"),
    "robust noise=model ambiguous=least_squares": lambda gain: robust(gain, ambiguous="least_squares"),
    "robust noise=model crevice=0": lambda gain: robust(gain, crevice=0.0),
    "robust noise=model support=0": lambda gain: robust(gain, support=0),
    "robust noise=model support=0 crevice=0": lambda gain: robust(gain, support=0, crevice=0.0),
    "robust noise=model highlight_angle=10°": lambda gain: robust(gain, highlight_angle=float(np.radians(10.0))),
}


#: The reference row: decisions taken from the truth (module docstring).
ORACLE = "oracle (truth-informed)"


def oracle(images: np.ndarray, lights: np.ndarray, truth: "Truth") -> "Outcome":
    """The decision an oracle would take: a pair is *bad* where shadowed (lit < 1) or highlighted; no bad
    image: the 4-light solution; one: the 3-light solution without it (reason 3k, or 4k for a highlight);
    two or more: not reconstructed (code 50).  The noise and the truth-vs-recoverable difference remain:
    no decision rule on these images can do better on both the error and the valid fraction."""
    high = truth.share > pr.HIGHLIGHT_SHARE
    bad = (truth.lit < 1 - 1e-9) | high
    n_bad = bad.sum(axis=0)
    k_bad = np.argmax(bad, axis=0)
    normal = cps.solve(images, lights, method="least_squares").normal
    code = np.zeros(n_bad.shape, np.int16)
    for k in range(4):
        idx = [j for j in range(4) if j != k]
        sel = (n_bad == 1) & (k_bad == k)
        normal[sel] = cps.solve(images[idx], lights[idx], method="least_squares").normal[sel]
        code[sel] = np.where(high[k][sel], cps.encode_code(cps.Reason.RESIDUAL_HIGHLIGHT, k),
                             cps.encode_code(cps.Reason.RESIDUAL_SHADOW, k))
    code[n_bad >= 2] = cps.encode_code(cps.Reason.MULTIPLE)
    valid = (n_bad <= 1) & np.isfinite(normal).all(axis=-1)
    normal[~valid] = np.nan
    return Outcome(code, valid, normal)


@dataclass
class Truth:
    lit: np.ndarray       # (4, H, W)
    share: np.ndarray     # (4, H, W)
    normal: np.ndarray    # (H, W, 3)
    b_grey: np.ndarray    # (H, W, 3)


@dataclass
class Outcome:
    code: np.ndarray
    valid: np.ndarray
    normal: np.ndarray


def pooled(truths: list[Truth], outs: list[Outcome]) -> dict:
    """The measures over the sets side by side (module docstring)."""
    cat = lambda xs, ax: np.concatenate(xs, axis=ax)  # noqa: E731
    lit = cat([t.lit for t in truths], 2)
    share = cat([t.share for t in truths], 2)
    tn = cat([t.normal for t in truths], 1)
    bg = cat([t.b_grey for t in truths], 1)
    code = cat([o.code for o in outs], 1)
    valid = cat([o.valid for o in outs], 1)
    n = cat([o.normal for o in outs], 1)
    err = np.degrees(metrics.angular_error(n, tn))
    err_b = np.degrees(metrics.angular_error(n, bg))
    v = valid & np.isfinite(err)
    shadowed = lit < 1 - 1e-9
    full = ~shadowed.any(axis=0)
    k_rej, _ = cps.decode_code(code.astype(np.int64))
    not_used = (k_rej[None] == np.arange(4)[:, None, None]) | ~valid[None]
    sd = pr.shadow_detection(code, valid, lit)
    n_high = (share > pr.HIGHLIGHT_SHARE).sum(axis=0)
    one_h = (n_high == 1) & full
    hd = pr.highlight_detection(code, valid, share, normal=n, normal_true=tn)
    e1 = err[one_h & v]
    per_set = [(np.percentile(e[vv], 95) if vv.any() else np.nan, vv[~s.any(0)].mean() if (~s.any(0)).any() else np.nan)
               for e, vv, s in ((np.degrees(metrics.angular_error(o.normal, t.normal)), o.valid, t.lit < 1 - 1e-9)
                                for t, o in zip(truths, outs))]
    q = lambda x, p: float(np.percentile(x, p)) if x.size else np.nan  # noqa: E731
    return {"p95": q(err[v], 95), "mean": float(err[v].mean()) if v.any() else np.nan, "med": q(err[v], 50),
            "p95B": q(err_b[v], 95), "worst": max(p for p, _ in per_set),
            "valid": float(valid.mean()), "lit_v": float(valid[full].mean()), "lit_min": min(f for _, f in per_set),
            "s_rec": float((not_used & shadowed).sum() / max(shadowed.sum(), 1)),
            "s_prec": float((not_used & shadowed).sum() / max(not_used.sum(), 1)),
            "px_rec": sd["shadow_recall"], "px_prec": sd["shadow_precision"], "culprit": sd["culprit_accuracy"],
            "h_rec": hd["highlight_recall"], "h_prec": hd["highlight_precision"],
            "clean_v": float(valid[full & (n_high == 0)].mean()),
            "1h_v": float(v[one_h].mean()) if one_h.any() else np.nan,
            "1h_mean": float(e1.mean()) if e1.size else np.nan, "1h_p95": q(e1, 95)}


COLUMNS = [("p95", "p95°", 6, 2), ("mean", "mean°", 6, 2), ("med", "med°", 5, 2), ("p95B", "p95B°", 6, 2),
           ("worst", "worst°", 6, 2), ("valid", "valid", 5, 3), ("lit_v", "lit_v", 5, 3), ("lit_min", "lit_min", 7, 3),
           ("s_rec", "s_rec", 5, 3), ("s_prec", "s_prec", 6, 3), ("px_rec", "px_rec", 6, 3),
           ("px_prec", "px_prec", 7, 3), ("culprit", "culprit", 7, 3)]
H_COLUMNS = [("clean_v", "clean_v", 7, 3), ("h_rec", "h_rec", 5, 3), ("h_prec", "h_prec", 6, 3), ("1h_v", "1h_v", 5, 3),
             ("1h_mean", "1h_mean°", 8, 2), ("1h_p95", "1h_p95°", 7, 2)]


def print_table(title: str, rows: dict[str, dict], specular: bool) -> None:
    cols = COLUMNS + (H_COLUMNS if specular else [])
    width = max(len(k) for k in rows) + 1
    print(f"\n{title}")
    print(f"{'method':<{width}}| " + " ".join(f"{h:>{w}}" for _, h, w, _ in cols))
    for name, r in rows.items():
        print(f"{name:<{width}}| " + " ".join(f"{r[k]:{w}.{d}f}" for k, _, w, d in cols))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="two textures, 64 px, one footprint: a smoke test")
    ap.add_argument("--sweep", action="store_true", help="the option grid of 'robust' on the TUNE textures")
    ap.add_argument("--pixels", type=int, default=128)
    ap.add_argument("--gains", default="none,16000,4000", help="sensor gains, comma-separated ('none': noiseless)")
    ap.add_argument("--specular", type=float, default=0.5, help="weight of the Blinn-Phong lobe of the specular runs")
    ap.add_argument("--shininess", type=float, default=200.0)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    t0 = time.time()
    gains = [None if g.strip().lower() == "none" else float(g) for g in args.gains.split(",")]
    pixels, footprints = args.pixels, FOOTPRINTS
    sets = {"TUNE": TUNE, "HELD_OUT": HELD_OUT, "OTHER": OTHER}
    methods = METHODS
    if args.quick:
        sets, pixels, footprints = {"TUNE": ["T15"], "HELD_OUT": ["T16"]}, 64, FOOTPRINTS[:1]
    if args.sweep:
        sets = {"TUNE": TUNE}
        grid = itertools.product([0.35, 0.5], [2.0, 3.0, 4.0], [1e-4, 1e-3, 3e-3], [0, 1, 2], [0.0, 0.7, 0.8, 0.9])
        methods = {"barsky_petrou": METHODS["barsky_petrou"]}
        for dk, z, fl, sup, crev in grid:
            methods[f"robust dark={dk} sig={z} res={fl:g} sup={sup} crev={crev}"] = (
                lambda gain, dk=dk, z=z, fl=fl, sup=sup, crev=crev:
                robust(gain, dark=dk, significance=z, residual=fl, support=sup, crevice=crev))
    speculars = [0.0] if args.sweep else [0.0, args.specular]
    print(f"sets {sets}, {pixels}x{pixels} px, footprints/mesh/rays {footprints}, gains {gains} e- full scale "
          f"(read noise {READ_NOISE} e-), specular weights {speculars} (shininess {args.shininess}), "
          f"highlight: specular share > {pr.HIGHLIGHT_SHARE}")
    rng = np.random.default_rng(args.seed)
    truths: dict[tuple, Truth] = {}
    outs: dict[tuple, Outcome] = {}
    timing: dict[str, float] = {}
    for set_name, texs in sets.items():
        for tex in texs:
            for fp, ov, rays in footprints:
                probe, lights, _ = probe_set(tex, pixels, fp, ov, rays, args.seed)
                for spec in speculars:
                    clean, lit, tn, bg, share = shade(probe, lights, spec, args.shininess)
                    for gain in gains:
                        key = (set_name, tex, fp, spec, gain)
                        truths[key] = Truth(lit, share, tn, bg)
                        imgs = clean if gain is None else np.stack(
                            [sensor.apply(im, rng, gain=gain, read_noise=READ_NOISE) for im in clean]).astype(np.float64)
                        for name, opts in methods.items():
                            t1 = time.perf_counter()
                            res = cps.solve(imgs, lights, **opts(gain))
                            timing[name] = timing.get(name, 0.0) + time.perf_counter() - t1
                            outs[key + (name,)] = Outcome(res.code, res.valid, res.normal)
                        outs[key + (ORACLE,)] = oracle(imgs, lights, truths[key])
                del probe
            print(f"  {set_name} {tex} done [{time.time() - t0:.0f} s]", flush=True)

    for set_name in sets:
        for spec in speculars:
            for gain in gains:
                keys = [k for k in truths if k[0] == set_name and k[3] == spec and k[4] == gain]
                rows = {name: pooled([truths[k] for k in keys], [outs[k + (name,)] for k in keys])
                        for name in list(methods) + [ORACLE]}
                if args.sweep:
                    rows = dict(sorted(rows.items(), key=lambda kv: kv[1]["p95"]))
                print_table(f"{set_name} ({', '.join(sets[set_name])}), specular {spec}, gain {gain}:", rows, spec > 0)
    n_solves = len(outs) / max(len(methods), 1)
    print("\nCPS time per solve (mean over the sets): " +
          ", ".join(f"{k} {1000 * v / n_solves:.0f} ms" for k, v in timing.items() if not args.sweep or k == "barsky_petrou"))
    print(f"[{time.time() - t0:.0f} s]")


if __name__ == "__main__":
    main()
