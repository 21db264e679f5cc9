"""Shadow-consistent heights (pbrtex.shadowfit) against the plain integration, on a rendered dataset.

Per texture and near distance: photometric stereo of the four photometric images
(:func:`pbrtex.cps.solve`, default method), then

``plain``        :func:`pbrtex.surface.from_cps` (what the rendered prediction renders today);
``codes``        :func:`pbrtex.shadowfit.shadow_fit` from the CPS codes alone (the registered
                 prediction method ``shadowfit``);
``images``       the same with the photometric images (dark flags and the lit fraction test);
``images-all``   images, ``shading_test=False`` (every dark pair taken as a shadow);
``images+resolve`` images, ``resolve=True`` (the images the fitted heights shadow left out per
                 pixel, re-integrated, fitted again);
``scale``        the plain heights times the global scale of :func:`pbrtex.shadowfit.fit_height_scale`
                 (fitted to the image observations).

Measured against the exact truth of the dataset (``truth/height``, ``truth/normal``,
``truth/gradient``): the height regression slope ``Σ h t / Σ t²`` and the correlation, both after
removing the quadratic trend of each map (:func:`pbrtex.predict.detrend_height`, as the rendered
prediction does) over all pixels; the mean angle between the geometry's normal (the CPS gradient
plus the gradient of the height correction, central differences) and the truth normal (the
normalised footprint mean of n̂, what photometric stereo measures) and the normal of the truth's
footprint-mean gradient; the fraction of the observed shadow pairs reproduced (pixel centres); the
time of the fit (wall clock, one process).

With ``--render`` also ``tB vs renAB`` on the test tilts (``--tilts``): the rendered prediction
(:func:`pbrtex.predict.rendered_predictor`, 16 spp, default options) of each surface, compared with
the far image (centred crop: the cameras share the axis) by the thesis' error (mean squared
ΔE*uv, :func:`pbrtex.metrics.image_error`), mean over the tilts.

Usage::

    PYTHONPATH=$PWD .venv/bin/python experiments/shadow_surface.py /work/baseline/demo
        [--textures T15,T20] [--distances A] [--far B] [--render] [--tilts 30,120,210,300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pbrtex import conventions, cps, datasets, metrics, predict, render, shadowfit, surface


def detrended_slope(h: np.ndarray, t: np.ndarray) -> tuple[float, float]:
    """Regression slope of ``h`` on ``t`` and their correlation, each map's quadratic trend removed."""
    a, b = predict.detrend_height(h).ravel(), predict.detrend_height(t).ravel()
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / (b * b).sum()), float(np.corrcoef(a, b)[0, 1])


def geometry_normal(res: cps.CPSResult, plain: surface.RecoveredSurface, rs: surface.RecoveredSurface,
                    s: float) -> np.ndarray:
    """Normal of the CPS gradient (filled) plus the gradient of ``rs.height − plain.height``."""
    v = res.valid
    pq = surface.fill_invalid(np.stack([np.where(v, res.p, np.nan), np.where(v, res.q, np.nan)], -1), v)
    dp, dq = conventions.gradient_from_height(np.asarray(rs.height) - np.asarray(plain.height), s)
    return conventions.normal_from_gradient(pq[..., 0] + dp, pq[..., 1] + dq)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset")
    ap.add_argument("--textures", default=None, help="comma-separated (default: every texture)")
    ap.add_argument("--distances", default="A")
    ap.add_argument("--far", default="B")
    ap.add_argument("--render", action="store_true")
    ap.add_argument("--tilts", default="30,120,210,300")
    args = ap.parse_args()
    ds = datasets.load(args.dataset)
    texs = args.textures.split(",") if args.textures else list(ds.textures)
    print("| texture | distance | surface | slope | corr | normal err vs truth normal ° | vs truth gradient ° "
          "| shadows reproduced | fit s |" + (" tB vs ren |" if args.render else ""))
    print("| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |" + (" ---: |" if args.render else ""))
    for tex in texs:
        for d in args.distances.split(","):
            ph = ds.images(tex, d, "photometric")
            imgs = np.stack([ds.image(tex, d, t, e) for e, t in ph]).astype(np.float64)
            L = np.stack([ds.light(tex, d, t, e) for e, t in ph])
            res = cps.solve(imgs, L)
            s = float(ds.footprint(tex, d))
            th = np.asarray(ds.truth(tex, d, "height"), np.float64)
            tn = np.asarray(ds.truth(tex, d, "normal"), np.float64)
            tg = np.asarray(ds.truth(tex, d, "gradient"), np.float64)
            tgn = conventions.normal_from_gradient(tg[..., 0], tg[..., 1])
            rows = {}
            t0 = time.perf_counter()
            plain = surface.from_cps(res, s)
            rows["plain"] = (plain, time.perf_counter() - t0, None)
            for name, images, opts in (("codes", None, {}), ("images", imgs, {}),
                                       ("images-all", imgs, {"shading_test": False}),
                                       ("images+resolve", imgs, {"resolve": True})):
                t0 = time.perf_counter()
                fit = shadowfit.shadow_fit(images, L, res, s, **opts)
                rows[name] = (fit.surface, time.perf_counter() - t0, fit)
            obs = rows["images"][2].observed
            t0 = time.perf_counter()
            k, _ = shadowfit.fit_height_scale(predict.detrend_height(plain.height), s, L, *obs)
            scaled = surface.RecoveredSurface(height=k * np.asarray(plain.height), albedo=plain.albedo,
                                              valid=plain.valid, footprint=s, method=f"poisson x{k:g}",
                                              n_components=plain.n_components)
            rows[f"scale {k:g}"] = (scaled, time.perf_counter() - t0, None)
            ren: dict[str, float] = {}
            if args.render:
                far_ph = ds.images(tex, args.far)
                tilts = [float(t) for t in args.tilts.split(",")]
                el = ph[0][0]
                rec = [r for r in ds.manifest["files"] if r.get("texture") == tex and r.get("distance") == d
                       and r.get("kind") == "image"][0]
                view = render.View(tuple(res.shape), s, rec.get("camera", "orthographic"),
                                   ds.camera_distance(tex, d))
                ratio = ds.ratio(tex, d, args.far)
                del far_ph
                for name, (rs, _, _) in rows.items():
                    pr = predict.rendered_predictor(res, ratio, view, recovered=rs)
                    errs = []
                    for ti, t in enumerate(tilts):
                        far = np.asarray(ds.image(tex, args.far, t, el), np.float64)
                        pred = pr.predict(ds.light(tex, args.far, t, el), 1000 + ti)
                        hf, wf = pred.shape[:2]
                        o0, o1 = (far.shape[0] - hf) // 2, (far.shape[1] - wf) // 2
                        errs.append(metrics.image_error(pred, far[o0:o0 + hf, o1:o1 + wf]).mse)
                    ren[name] = float(np.mean(errs))
            for name, (rs, dt, fit) in rows.items():
                sl, co = detrended_slope(rs.height, th)
                gn = geometry_normal(res, plain, rs, s)
                e_n = float(np.degrees(np.nanmean(metrics.angular_error(gn, tn))))
                e_g = float(np.degrees(np.nanmean(metrics.angular_error(gn, tgn))))
                agree = f"{fit.agreement['before']:.4f} → {fit.agreement['after']:.4f}" if fit is not None else ""
                print(f"| {tex} | {d} | {name} | {sl:.3f} | {co:.3f} | {e_n:.2f} | {e_g:.2f} | {agree} | {dt:.2f} |"
                      + (f" {ren[name]:.2f} |" if args.render else ""))


if __name__ == "__main__":
    main()
