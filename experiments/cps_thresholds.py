"""Measure the Barsky–Petrou thresholds of pbrtex.cps (dark, residual, shadow_rank).

For catalogue textures (pbrtex.textures.make_surface, sampled as the default
rig does: footprint 0.01, ``mesh_oversampling`` 2 mesh vertices per pixel) the
four photometric images (elevation 55°, tilts 0/90/180/270) are computed on
the rendered mesh itself: pbrtex.render.probe_surface casts ``samples²``
stratified rays per camera pixel (the positions of the ground truth,
pbrtex.render.truth_pattern) straight down onto the mesh and, at each hit,
gives the exact face normal n̂ of the facet, the albedo texture and whether
each light reaches the point (n̂·L > 0 and Mitsuba's ``ray_test`` of the shadow
ray finds no occluder).  A pixel's radiance is the mean over its rays of
``ρ · max(0, n̂·L) · lit`` (irradiance E = π: a white facet facing the light
has radiance 1; box filter, so partial shadows occur), then the sensor model
(pbrtex.sensor: Poisson shot noise at ``gain`` electrons full scale + read
noise, clip at 1) is applied.
(``probe_set`` and ``shade``, shared with experiments/cps_robustness.py, which
adds a specular lobe.)

Ground truth per camera pixel and light: the lit fraction of the rays
(``shadowed`` = lit fraction < 1 − 1e-9) and the normalised mean of the face
normals over the rays (docs/DESIGN.md §2): the same estimators, on the same rays, as
the datasets' truth maps.  Angular errors: pbrtex.metrics.angular_error.

For every (dark, residual) pair of a grid, and both shadow rankings, it reports

* shadow detection per (pixel, image) pair: *detected* = the image was
  rejected as dark / residual-shadow, or flagged dark at a pixel declared
  MULTIPLE; precision, recall, F1 against ``shadowed``, and the recall of the
  pairs lit at most 50 % (``rec½``; a slightly shadowed footprint barely
  changes the intensity and cannot be detected);
* the angular error (degrees) of the normal against the truth over the valid
  pixels (mean, median, 95th percentile) and the valid fraction, next to the
  fraction of pixels that truly have at most one shadowed image;
* the culprit accuracy of the residual cue (pixels solved as RESIDUAL_SHADOW
  whose rejected image really is the only shadowed one).

Selection rule (printed with the numbers): the objective is the mean angular
error over *all* pixels that are truly reconstructable (at most one shadowed
image), where such a pixel wrongly declared invalid is charged the error the
4-light least-squares solution would have had there.  This prices a lost pixel
at what keeping it would have cost, so the rule favours neither flagging
everything nor nothing.  Pooled over the textures and noise levels.  The
objective turns out flat in ``dark``, so the smallest ``dark`` within 0.5 % of
the minimum is taken (fewest images flagged: a pixel keeps its budget of one
bad image for a saturated one), with its best ``residual``.  The last run's
numbers, and why the library defaults were kept although this rule now picks
(0.3, 0.1), are in the notes of ``pbrtex.cps.DEFAULT_DARK``.

Usage::

    .venv/bin/python experiments/cps_thresholds.py            # full (6 min on 2 shared cores)
    .venv/bin/python experiments/cps_thresholds.py --quick    # small, for a smoke test

Needs Mitsuba (the llvm_ad_rgb variant; scalar_rgb works but is very slow).
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from pbrtex import conventions as cv
from pbrtex import cps, metrics, render, sensor
from pbrtex import textures as tx

ELEVATION = np.radians(55.0)
TILTS = np.radians([0.0, 90.0, 180.0, 270.0])


def probe_set(texture: str, pixels: int, footprint: float, oversampling: int, samples: int, seed: int):
    """The mesh under ``samples²`` rays per camera pixel (pbrtex.render.probe_surface): per ray the face normal,
    albedo and lit flags (``normal`` (P, P, T, 3), ``albedo`` (P, P, T, 3), ``lit`` (4, P, P, T)), the lights
    and the texture's group."""
    spacing = footprint / oversampling
    n = pixels * oversampling
    surf = tx.make_surface(texture, (n, n), spacing, seed)
    lights = cv.light_vector(TILTS, ELEVATION)
    # world (x, y) of samples² rays per pixel of a camera looking straight down whose top-left pixel
    # corner is the world origin (so the pixels sit on whole mesh cells)
    xc, yc = cv.pixel_centres((pixels, pixels), footprint, (pixels * footprint / 2, -pixels * footprint / 2))
    off = (render.truth_pattern(samples).reshape(-1, 2) - 0.5) * footprint   # (T, 2): (x, y down) from the centre
    pts = np.stack([xc[..., None] + off[:, 0], yc[..., None] - off[:, 1]], axis=-1)   # (P, P, T, 2)
    probe = render.probe_surface(render.HeightTile.from_surface(surf), pts, lights)
    if not probe["hit"].all():
        raise RuntimeError(f"{texture}: {int((~probe['hit']).sum())} rays missed the mesh")
    return probe, lights, surf.group


def shade(probe: dict, lights: np.ndarray, specular: float = 0.0, shininess: float = 100.0):
    """Pixel radiance of the probed rays (box filter): the Lambertian term ``ρ · max(0, n̂·L) · lit`` (E = π) plus,
    if ``specular > 0``, a white Blinn–Phong lobe ``specular · (n̂·ĥ)^shininess · lit`` where ``n̂·L > 0``
    (``ĥ`` the half-vector of L and the view (0, 0, 1)), per ray, exactly.

    Returns images (4, P, P, 3), lit fraction (4, P, P), the truth normal (normalised mean face normal),
    the footprint mean of ``ρ̄ n̂`` (``ρ̄`` the grey albedo: the direction CPS recovers, docs/DESIGN.md §2) and the
    specular share of each pixel's grey radiance (4, P, P) in [0, 1] (0 where the pixel is black).
    """
    nrm, albedo, lit = probe["normal"], probe["albedo"], probe["lit"].astype(np.float64)
    cos = np.einsum("...x,kx->k...", nrm, lights)                                  # (4, P, P, T)
    diffuse = albedo[None] * (np.maximum(0.0, cos) * lit)[..., None]                 # E = π: ρ·E/π·cos = ρ·cos
    images = diffuse.mean(axis=3)
    spec = np.zeros(lit.shape[:3])
    if specular > 0:
        half = lights + np.array([0.0, 0.0, 1.0])
        half /= np.linalg.norm(half, axis=1, keepdims=True)
        lobe = specular * np.maximum(0.0, np.einsum("...x,kx->k...", nrm, half)) ** shininess * (cos > 0) * lit
        spec = lobe.mean(axis=3)
        images = images + spec[..., None]
    grey = images.mean(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(grey > 0, spec / np.where(grey > 0, grey, 1.0), 0.0)
    truth_n = nrm.mean(axis=2)
    truth_n /= np.linalg.norm(truth_n, axis=-1, keepdims=True)
    b_grey = (albedo.mean(axis=-1)[..., None] * nrm).mean(axis=2)
    return images, lit.mean(axis=3), truth_n, b_grey, np.clip(share, 0.0, 1.0)


def render_set(texture: str, pixels: int, footprint: float, oversampling: int, samples: int, seed: int):
    """Noiseless photometric images, lit fractions and truth normals of one texture (ray-cast on the mesh)."""
    probe, lights, group = probe_set(texture, pixels, footprint, oversampling, samples, seed)
    images, lit, truth_n, _, _ = shade(probe, lights)
    return images, lit, truth_n, lights, group


def angular_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel angle in degrees (pbrtex.metrics.angular_error; NaN where a normal is invalid)."""
    return np.degrees(metrics.angular_error(a, b))


def evaluate(res: cps.CPSResult, dark_flag: np.ndarray, shadowed: np.ndarray, deep: np.ndarray,
             truth_n: np.ndarray, ls_err: np.ndarray) -> dict:
    img, reason = res.rejected()
    K = shadowed.shape[0]
    det = np.zeros_like(shadowed)
    for k in range(K):
        det[k] = ((img == k) & np.isin(reason, [cps.Reason.DARK, cps.Reason.RESIDUAL_SHADOW])) | \
                 ((reason == cps.Reason.MULTIPLE) & dark_flag[k])
    tp = np.sum(det & shadowed)
    fp = np.sum(det & ~shadowed)
    fn = np.sum(~det & shadowed)
    prec = tp / max(tp + fp, 1)
    rec = tp / max(tp + fn, 1)
    f1 = 2 * prec * rec / max(prec + rec, 1e-12)
    err = angular_error_deg(res.normal, truth_n)
    v = res.valid
    nshadow = shadowed.sum(axis=0)
    recon = nshadow <= 1
    charged = np.where(v, err, ls_err)[recon]
    single = (nshadow == 1)
    rs = (reason == cps.Reason.RESIDUAL_SHADOW) & single
    culprit = np.argmax(shadowed, axis=0)
    return dict(tp=tp, fp=fp, fn=fn, prec=prec, rec=rec, f1=f1,
                deep_tp=int(np.sum(det & deep)), deep_n=int(deep.sum()),
                err_sum=float(np.sum(err[v])), err_n=int(v.sum()), err_all=err[v],
                charged_sum=float(charged.sum()), charged_n=int(recon.sum()),
                valid=int(v.sum()), pixels=int(v.size), recon=int(recon.sum()),
                rs_n=int(rs.sum()), rs_ok=int(np.sum(rs & (img == culprit))),
                n_high=int(np.sum(reason == cps.Reason.RESIDUAL_HIGHLIGHT)),
                n_impl=int(np.sum(reason == cps.Reason.IMPLAUSIBLE)),
                n_multi=int(np.sum(reason == cps.Reason.MULTIPLE)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args()
    t0 = time.time()
    if args.quick:
        textures = ["T1", "T15"]
        pixels, samples = 64, 2
        gains = [None, 1000.0]
        darks = [0.05, 0.1, 0.2]
        residuals = [0.02, 0.05, 0.1, np.inf]
    else:
        textures = ["T1", "T5", "T8", "T11", "T14", "T15", "T18", "T20", "T22", "T25"]
        pixels, samples = 128, 4
        gains = [None, 4000.0, 1000.0]
        darks = [0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.5, 0.6]
        residuals = [0.01, 0.02, 0.03, 0.05, 0.065, 0.08, 0.1, 0.12, 0.2, np.inf]
    footprint, oversampling = 0.01, 2
    rng = np.random.default_rng(args.seed)
    ranks = ["facing", "deficit"]
    acc = {}
    groups = {}
    print(f"textures {textures}, {pixels}x{pixels} px, mesh {oversampling}x{oversampling} vertices/px, "
          f"{samples}x{samples} rays/px, "
          f"gains {gains} e- full scale (None = noiseless), read noise 2 e-")
    for tex in textures:
        clean, lit, truth_n, lights, group = render_set(tex, pixels, footprint, oversampling, samples, args.seed)
        groups[tex] = group
        shadowed = lit < 1 - 1e-9
        deep = lit <= 0.5
        for gain in gains:
            imgs = clean if gain is None else np.stack(
                [sensor.apply(im, rng, gain=gain, read_noise=2.0) for im in clean]).astype(np.float64)
            ls = cps.solve(imgs, lights, method="least_squares")
            ls_err = np.nan_to_num(angular_error_deg(ls.normal, truth_n), nan=90.0)
            g = imgs.mean(axis=-1)
            white = cps.white_level(imgs)
            for dark, resid, rank in itertools.product(darks, residuals, ranks):
                dark_flag = cps.dark_flags(g, dark, cps.DEFAULT_MIN_SIGNAL, white)
                res = cps.solve(imgs, lights, dark=dark, residual=resid, shadow_rank=rank)
                e = evaluate(res, dark_flag, shadowed, deep, truth_n, ls_err)
                acc.setdefault((dark, resid, rank), []).append((tex, gain, e))
        print(f"  {tex} ({group}): shadowed pairs {shadowed.mean():.3f}, pixels with >=2 shadowed images "
              f"{np.mean(shadowed.sum(0) >= 2):.3f}   [{time.time() - t0:.0f} s]")

    def pooled(key, sel=lambda tex, gain: True):
        rows = [e for tex, gain, e in acc[key] if sel(tex, gain)]
        tp = sum(r["tp"] for r in rows); fp = sum(r["fp"] for r in rows); fn = sum(r["fn"] for r in rows)
        prec = tp / max(tp + fp, 1); rec = tp / max(tp + fn, 1)
        errs = np.concatenate([r["err_all"] for r in rows])
        rec_deep = sum(r["deep_tp"] for r in rows) / max(sum(r["deep_n"] for r in rows), 1)
        return dict(prec=prec, rec=rec, f1=2 * prec * rec / max(prec + rec, 1e-12), rec_deep=rec_deep,
                    mean=float(errs.mean()), median=float(np.median(errs)), p95=float(np.percentile(errs, 95)),
                    charged=sum(r["charged_sum"] for r in rows) / sum(r["charged_n"] for r in rows),
                    valid=sum(r["valid"] for r in rows) / sum(r["pixels"] for r in rows),
                    recon=sum(r["recon"] for r in rows) / sum(r["pixels"] for r in rows),
                    culprit=sum(r["rs_ok"] for r in rows) / max(sum(r["rs_n"] for r in rows), 1),
                    rs_n=sum(r["rs_n"] for r in rows),
                    **{k: sum(r[k] for r in rows) / sum(r["pixels"] for r in rows)
                       for k in ("n_high", "n_impl", "n_multi")})

    hdr = f"{'dark':>5} {'resid':>6} {'rank':>8} | {'prec':>5} {'rec':>5} {'F1':>5} {'rec½':>5} | " \
          f"{'mean°':>6} {'med°':>5} {'p95°':>6} | {'charged°':>8} | {'valid':>5} {'recon':>5} | {'culprit':>7} {'n_rs':>6}"
    print("\nPooled over textures and noise levels (angular errors over valid pixels):")
    print(hdr)
    table = {}
    for key in acc:
        table[key] = pooled(key)
    for key in sorted(table, key=lambda k: (k[2], k[0], k[1])):
        s = table[key]
        print(f"{key[0]:5.2f} {key[1]:6.3f} {key[2]:>8} | {s['prec']:5.3f} {s['rec']:5.3f} {s['f1']:5.3f} {s['rec_deep']:5.3f} | "
              f"{s['mean']:6.2f} {s['median']:5.2f} {s['p95']:6.2f} | {s['charged']:8.3f} | "
              f"{s['valid']:5.3f} {s['recon']:5.3f} | {s['culprit']:7.3f} {s['rs_n']:6d}")

    argmin = min(table, key=lambda k: table[k]["charged"])
    print(f"\nMinimum of the mean angular error over truly reconstructable pixels (a lost one charged its "
          f"least-squares error): {table[argmin]['charged']:.3f}° at dark = {argmin[0]}, residual = {argmin[1]}, "
          f"shadow_rank = {argmin[2]!r}")
    # tie-break: the objective is flat in dark; prefer the smallest dark (fewest images flagged, so
    # more pixels keep their one-bad-image budget for a saturated one) within TOL of the minimum
    tol = 0.005 * table[argmin]["charged"]
    near_best = [k for k in table if table[k]["charged"] <= table[argmin]["charged"] + tol]
    d_sel = min(k[0] for k in near_best)
    # the two shadow rankings tie (see their rows); report the direction cue ("facing") unless only
    # "deficit" is near the minimum
    cands = [k for k in near_best if k[0] == d_sel]
    cands = [k for k in cands if k[2] == "facing"] or cands
    best = min(cands, key=lambda k: table[k]["charged"])
    s = table[best]
    print(f"Selected (smallest dark within 0.5 % of that minimum, then the best residual): dark = {best[0]}, "
          f"residual = {best[1]}, shadow_rank = {best[2]!r}")
    print(f"  charged error {s['charged']:.3f}°, valid-pixel error mean {s['mean']:.2f}° median {s['median']:.2f}°, "
          f"shadow detection precision {s['prec']:.3f} recall {s['rec']:.3f} (recall of pairs lit <= 50 %: {s['rec_deep']:.3f}), valid {s['valid']:.3f} "
          f"(truly reconstructable {s['recon']:.3f}), residual-cue culprit accuracy {s['culprit']:.3f}")
    print(f"  pixel fractions: multiple {s['n_multi']:.4f}, implausible {s['n_impl']:.4f}, "
          f"residual-highlight {s['n_high']:.4f} (no highlights exist in these Lambertian images)")
    for rank in ranks:
        kr = min((k for k in table if k[2] == rank), key=lambda k: table[k]["charged"])
        print(f"  best with shadow_rank={rank!r}: dark {kr[0]}, residual {kr[1]}: charged {table[kr]['charged']:.3f}°, "
              f"culprit accuracy {table[kr]['culprit']:.3f}")
    noflag = (best[0], np.inf, best[2])
    if noflag in table:
        print(f"  same dark without the residual cue (residual = inf): charged {table[noflag]['charged']:.3f}°, "
              f"recall {table[noflag]['rec']:.3f}")
    cur = (cps.DEFAULT_DARK, cps.DEFAULT_RESIDUAL, cps.DEFAULT_SHADOW_RANK)
    if cur in table:
        print(f"  current library defaults {cur}: charged {table[cur]['charged']:.3f}°")

    for gain in gains:
        per = {k: pooled(k, lambda t, gn, gain=gain: gn == gain) for k in acc}
        kg = min(per, key=lambda k: per[k]["charged"])
        print(f"  best for gain {gain} alone: dark {kg[0]}, residual {kg[1]}, {kg[2]!r}: charged {per[kg]['charged']:.3f}° "
              f"(selected: {per[best]['charged']:.3f}°)")

    print("\nAt the selected thresholds, per group and noise level:")
    print(f"{'group':>12} {'gain':>6} | {'prec':>5} {'rec':>5} {'rec½':>5} | {'mean°':>6} {'med°':>5} | {'valid':>5} {'recon':>5}")
    for grp in tx.GROUPS:
        for gain in gains:
            if not any(groups[t] == grp for t in textures):
                continue
            s = pooled(best, lambda t, gn: groups[t] == grp and gn == gain)
            print(f"{grp:>12} {str(gain):>6} | {s['prec']:5.3f} {s['rec']:5.3f} {s['rec_deep']:5.3f} | {s['mean']:6.2f} {s['median']:5.2f} | "
                  f"{s['valid']:5.3f} {s['recon']:5.3f}")
    print(f"\n[{time.time() - t0:.0f} s]")


if __name__ == "__main__":
    main()
