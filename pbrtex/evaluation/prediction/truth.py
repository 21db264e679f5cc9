"""The ground-truth experiments: what the thesis could not measure (``truth.cps``,
``truth.surface``).

``truth.cps``: photometric stereo at each distance against the true normals, gradient and
albedo, its shadow detection against the true lit fractions
(:func:`pbrtex.metrics.shadow_detection`) and its highlight detection against the true specular
shares (:func:`pbrtex.metrics.highlight_detection`).  ``truth.surface``: every predicted far
surface against the true far gradient on the registered region.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from ... import cache as _cache
from ... import metrics
from ...conventions import normal_from_gradient
from ...metrics import HIGHLIGHT_DETECTION_MEASURES, HIGHLIGHT_SHARE, SHADOW_DETECTION_MEASURES, highlight_detection, shadow_detection
from .. import methods, persist
from ..context import Context, register_persisted
from ..experiments import Experiment, Result
from ..tables import Table, group_summary
from .common import lit_fraction, over_textures
from .registration import Registration, registration

__all__ = ["cps_truth_records", "EXP_TRUTH_CPS", "EXP_TRUTH_SURFACE"]


def _photometric_specular(ctx: Context, texture: str, d: str) -> np.ndarray | None:
    """``(K, H, W)`` true specular shares at the photometric lights (``truth/specular_*`` maps), in CPS image
    order; None if the dataset has none (a Lambertian render, or a reader that does not know the maps)."""
    maps = []
    for e, t in ctx.images(texture, d, "photometric"):
        try:
            maps.append(np.asarray(ctx.dataset.truth(texture, d, "specular", tilt_deg=t, elevation_deg=e),
                                   np.float64))
        except ValueError:
            return None
    return np.stack(maps) if maps else None


def _photometric_lit(ctx: Context, texture: str, d: str) -> np.ndarray | None:
    """``(K, H, W)`` true lit fractions at the photometric lights, in CPS image order (None if any is missing)."""
    maps = [lit_fraction(ctx, texture, d, e, t) for e, t in ctx.images(texture, d, "photometric")]
    if not maps or any(m is None for m in maps):
        return None
    return np.stack(maps)


def cps_truth_records(ctx: Context, texture: str, d: str) -> dict[str, Any]:
    """CPS at ``d`` against the ground truth at ``d`` (normals, gradient, albedo), its
    shadow detection against the true lit fractions (:func:`shadow_detection`) and its
    highlight detection against the true specular shares (:func:`highlight_detection`,
    NaN where the dataset has no ``truth/specular_*`` maps; cached)."""
    return ctx.memo(("cps_truth", texture, d), lambda: _cps_truth_record(ctx, texture, d))


def _cps_truth_record(ctx: Context, texture: str, d: str) -> dict[str, Any]:
    res = ctx.cps(texture, d)
    n_true = ctx.truth(texture, d, "normal")
    g_true = ctx.truth(texture, d, "gradient")
    a_true = ctx.truth(texture, d, "albedo")
    v = res.valid
    ang = metrics.mean_angular_error_deg(res.normal, n_true, v)
    pe = res.p - g_true[..., 0]
    qe = res.q - g_true[..., 1]
    m = v & np.isfinite(pe) & np.isfinite(qe)
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.abs(res.albedo / ctx.white_radiance - a_true) / a_true
    rm = m[..., None] & np.isfinite(rel)
    ang_b = b_rel = np.nan
    if ctx.has_truth_map(texture, d, "rho_normal"):
        # what CPS estimates: the grey direction of B = mean(ρ n̂) and the projections B_c · n̂
        B = ctx.truth(texture, d, "rho_normal")
        g = B.sum(axis=2)
        n_b = g / np.linalg.norm(g, axis=-1, keepdims=True)
        ang_b = metrics.mean_angular_error_deg(res.normal, n_b, v)
        a_b = np.einsum("hwcx,hwx->hwc", B, n_b)
        with np.errstate(divide="ignore", invalid="ignore"):
            rb = np.abs(res.albedo - a_b) / a_b
        bm = v[..., None] & np.isfinite(rb)
        b_rel = float(np.mean(rb[bm])) if bm.any() else np.nan
    return {"texture": texture, "group": ctx.group(texture), "distance": d,
            "angular_error_deg": ang,
            "p_mse": float(np.mean(pe[m] ** 2)) if m.any() else np.nan,
            "q_mse": float(np.mean(qe[m] ** 2)) if m.any() else np.nan,
            "albedo_rel_error": float(np.mean(rel[rm])) if rm.any() else np.nan,
            "angular_error_rho_deg": ang_b, "b_rel_error": b_rel,
            "valid_fraction": float(v.mean()),
            **shadow_detection(res.code, res.valid, _photometric_lit(ctx, texture, d)),
            **highlight_detection(res.code, res.valid, _photometric_specular(ctx, texture, d),
                                  normal=res.normal, normal_true=n_true)}



_TRUTH_CPS_MEASURES = ("angular_error_deg", "p_mse", "q_mse", "albedo_rel_error", "angular_error_rho_deg",
                       "b_rel_error", "valid_fraction", *SHADOW_DETECTION_MEASURES, *HIGHLIGHT_DETECTION_MEASURES)


def _measure_summary(long: pd.DataFrame, key: str, measures: Any, order: list[tuple[Any, str]]) -> pd.DataFrame:
    """``group_summary`` of a wide per-texture frame (columns ``texture``, ``group``, ``key`` and
    ``measures``), one row per ``(key, measure)`` in ``order``."""
    melted = long.melt(id_vars=["texture", "group", key], value_vars=list(measures),
                       var_name="measure", value_name="value")
    return group_summary(melted, "value", [key, "measure"], order=order)


def _truth_cps_texture(ctx: Context, t: str, skipped: list[str]) -> list[dict[str, Any]]:
    """:func:`cps_truth_records` of every distance of ``t`` with a photometric set and truth."""
    out = []
    for d in ctx.labels(t):
        if len(ctx.images(t, d, "photometric")) < 3 or not ctx.has_truth(t, d):
            skipped.append(f"truth.cps: {t}/{d} left out: no photometric set or no truth")
            continue
        out.append(cps_truth_records(ctx, t, d))
    return out


def _run_truth_cps(ctx: Context) -> Result:
    skipped: list[str] = []
    _, vals, failed = over_textures(ctx, "truth.cps", ctx.textures_for(EXP_TRUTH_CPS.requires),
                                     "truth: CPS vs ground truth", lambda t: _truth_cps_texture(ctx, t, skipped))
    skipped += failed
    recs = [r for v in vals for r in v]
    long = pd.DataFrame(recs, columns=["texture", "group", "distance", *_TRUTH_CPS_MEASURES])
    labels = list(dict.fromkeys(long["distance"]))
    order = [(d, m) for d in sorted(labels) for m in _TRUTH_CPS_MEASURES]
    frame = _measure_summary(long, "distance", _TRUTH_CPS_MEASURES, order)
    cap = ("Photometric stereo against ground truth, per distance: mean angle between CPS and true normals "
           "(degrees), mean squared error of p and q, mean relative albedo error (CPS albedo / (E/π) vs the true "
           "footprint-mean albedo), fraction of pixels CPS reconstructed. Over CPS-valid pixels of the full view; "
           "mean and population std over textures. The true normal is the normalised footprint mean of n̂, so "
           "even exact data differ slightly where albedo varies inside a pixel; what CPS recovers on an "
           "unshadowed pixel is B_c = mean(ρ_c n̂) (truth map rho_normal): angular_error_rho_deg is the angle to "
           "the direction of Σ_c B_c and b_rel_error the mean relative error of the albedo against B_c·n̂ "
           "(NaN for datasets rendered before the exact truth, which lack rho_normal). Shadow detection (over the full "
           "view, from the true lit-fraction maps at the photometric lights; NaN without them): shadowed = lit "
           "fraction < 1 for at least one light (multi: for two or more), rejected = CPS code != 0 (an image "
           "rejected or the pixel flagged), invalid = not reconstructed; recall = rejected among shadowed "
           "(strong: among pixels at most half lit for some light), precision = shadowed among rejected, "
           "culprit accuracy = among shadowed pixels solved without one image, the rejected image is a "
           "least-lit one. Highlight detection (from the true specular-share maps; NaN without them): a "
           f"(pixel, image) pair is highlighted where the specular share of its radiance exceeds {HIGHLIGHT_SHARE}; "
           "recall = highlighted pairs whose image CPS did not use (rejected, or the pixel not reconstructed), "
           "named: rejected as a highlight (saturated or residual highlight); precision = of the pixels "
           "rejected as a highlight, the rejected image is highlighted; pixels with exactly one highlighted "
           "image: fraction reconstructed and mean angular error (degrees).")
    return Result(tables=[Table("table_truth_cps", frame, caption=cap, key=("distance", "measure")),
                          Table("table_truth_cps_detail", long, caption="Per texture and distance: " + cap,
                                key=("texture", "distance"))], skipped=skipped)


_TRUTH_SURFACE_MEASURES = ("p_mse", "q_mse", "angular_error_deg", "pdf_mse_p", "pdf_mse_q", "aasr_abs_diff")
#: Fraction of the pixels outside the PDF range (left out of the PDFs), of the prediction and of the truth.
_TRUTH_SURFACE_OUTSIDE = ("pdf_outside_p", "pdf_outside_q", "pdf_outside_p_truth", "pdf_outside_q_truth")


def _surface_truth_record(ctx: Context, t: str, name: str, far: str, reg: Registration,
                          p: np.ndarray, q: np.ndarray, v: np.ndarray) -> dict[str, Any]:
    g = reg.crop(ctx.truth(t, far, "gradient"))
    n_true = reg.crop(ctx.truth(t, far, "normal"))
    gp, gq = g[..., 0], g[..., 1]
    use = v & np.isfinite(gp) & np.isfinite(gq)
    bins, rng = int(ctx.config["pdf_bins"]), tuple(ctx.config["pdf_range"])
    se = metrics.shape_errors(p, q, gp, gq, use, bins=bins, range=rng)
    return {"texture": t, "group": ctx.group(t), "comparison": name, "far": far,
            "p_mse": se["pixel_mse_p"], "q_mse": se["pixel_mse_q"],
            "angular_error_deg": metrics.mean_angular_error_deg(normal_from_gradient(p, q), n_true, use),
            "pdf_mse_p": se["pdf_mse_p"], "pdf_mse_q": se["pdf_mse_q"],
            "aasr_abs_diff": abs(metrics.aasr_difference(p, q, gp, gq, use)), "n_pixels": se["n"],
            "pdf_outside_p": se["outside_p_a"], "pdf_outside_q": se["outside_q_a"],
            "pdf_outside_p_truth": se["outside_p_b"], "pdf_outside_q_truth": se["outside_q_b"]}


def _surface_truth_records(ctx: Context, t: str, n: str, f: str) -> list[dict[str, Any]]:
    """The records of :func:`_run_truth_surface` of one pair (cached): every method that runs and predicts a
    shape — those with a shape of their own first (sur), then those whose shape is CPS of their
    predictions (ima, ren) — and the far CPS."""
    def compute() -> list[dict[str, Any]]:
        reg = registration(ctx, t, n, f)
        names = sorted(methods.available(ctx, [t], shapes=True), key=lambda m: methods.entry(m).cps_shape)
        recs = []
        for m in names:
            p, q, v = methods.shape(ctx, m, t, n, f)
            recs.append(_surface_truth_record(ctx, t, f"{methods.entry(m).stem}{n}{f} vs true {f}", f, reg, p, q, v))
        fr = ctx.cps(t, f)
        recs.append(_surface_truth_record(ctx, t, f"CPS {f} vs true {f} ({n} view)", f, reg,
                                          reg.crop(fr.p), reg.crop(fr.q), reg.crop(fr.valid)))
        return recs

    return ctx.memo(("truth_surface", t, n, f), compute)


def _truth_surface_texture(ctx: Context, t: str, skipped: list[str]) -> list[dict[str, Any]]:
    """:func:`_surface_truth_records` of every pair of distances of ``t`` with truth at the far one."""
    recs = []
    labels = ctx.labels(t)
    pairs = [(n, f) for n, f in (("A", "B"), ("A", "C"), ("B", "C")) if n in labels and f in labels]
    for n, f in pairs:
        if not ctx.has_truth(t, f):
            skipped.append(f"truth.surface: {t} {n}->{f} left out: no truth at {f}")
            continue
        recs += _surface_truth_records(ctx, t, n, f)
    return recs


def _run_truth_surface(ctx: Context) -> Result:
    skipped: list[str] = []
    _, vals, failed = over_textures(ctx, "truth.surface", ctx.textures_for(EXP_TRUTH_SURFACE.requires),
                                     "truth: predicted surface vs ground truth",
                                     lambda t: _truth_surface_texture(ctx, t, skipped))
    skipped += failed
    recs = [r for v in vals for r in v]
    cols = ["texture", "group", "comparison", "far", *_TRUTH_SURFACE_MEASURES, "n_pixels", *_TRUTH_SURFACE_OUTSIDE]
    long = pd.DataFrame(recs, columns=cols)
    measures = [*_TRUTH_SURFACE_MEASURES, *_TRUTH_SURFACE_OUTSIDE]
    comps = list(dict.fromkeys(long["comparison"]))
    # the outside-range rows after all the others
    order = [(c, m) for ms in (_TRUTH_SURFACE_MEASURES, _TRUTH_SURFACE_OUTSIDE) for c in comps for m in ms]
    frame = _measure_summary(long, "comparison", measures, order)
    cap = ("Predicted far surface against the true far gradient (footprint means of p, q) on the registered region: "
           "surXY = surface prediction from X's CPS, imaXY = CPS of the direct predictions, renXY = CPS of the "
           "rendered predictions, 'CPS Y' = photometric "
           "stereo at Y itself on the same region (what the thesis used as reference). p/q: mean squared "
           "per-pixel error; angle between normal_from_gradient(p, q) and the true normal (degrees); PDF MSE; "
           "|AASR difference|; pdf_outside_p/q (…_truth): the fraction of the pixels whose p (q) of the "
           "prediction (of the truth) lies outside the PDF range, which the PDFs leave out. Mean and population "
           "std over textures.")
    cap += methods.shape_caption(ctx, methods.available(ctx, ctx.textures, shapes=True), ("XY",))
    return Result(tables=[Table("table_truth_surface", frame, caption=cap, key=("comparison", "measure")),
                          Table("table_truth_surface_detail", long, caption="Per texture: " + cap,
                                key=("texture", "comparison"))], skipped=skipped)



def _prepare_truth_cps(ctx: Context, texture: str) -> None:
    _truth_cps_texture(ctx, texture, [])


def _prepare_truth_surface(ctx: Context, texture: str) -> None:
    _truth_surface_texture(ctx, texture, [])


def _truth_key(ctx: Context, key: tuple) -> str | None:
    """Store key of a texture's truth records: ``cps_truth`` (t, d) — the CPS at ``d`` and the truth maps at
    ``d``; ``truth_surface`` (t, n, f) — the registration, the CPS at both distances, every running
    shape method's :func:`~pbrtex.evaluation.persist.prediction_key` (a method without one keeps the
    records out of the store) and the truth maps at ``f``, with ``pdf_bins`` and ``pdf_range``.  Both:
    the white radiance, the texture's group, this module and :mod:`pbrtex.metrics`."""
    t, far = key[1], key[-1]
    truth = persist.truth_files(ctx, t, far)
    config: dict[str, Any] | None = None
    extra: dict[str, Any] = {"memo": list(key), "white": ctx.white_radiance, "group": ctx.group(t)}
    if key[0] == "cps_truth":
        parents = [persist.cps_key(ctx, t, far)]
    else:
        n = key[2]
        names = list(methods.available(ctx, [t], shapes=True))  # in the order the records follow
        parents = [ctx.stage_key(("registration", t, n, far)), persist.cps_key(ctx, t, n), persist.cps_key(ctx, t, far),
                   *(persist.prediction_key(ctx, m, t, n, far) for m in names)]
        config = {k: ctx.config.get(k) for k in ("pdf_bins", "pdf_range")}
        extra["methods"] = names
    if truth is None or any(p is None for p in parents):
        return None
    return _cache.stage_key("truth_records", inputs=truth, config=config,
                            code=persist.code(__name__, "pbrtex.evaluation.prediction.common", "pbrtex.metrics",
                                              "pbrtex.evaluation.methods", packages=("numpy", "scipy")),
                            extra=extra, parents=parents)  # type: ignore[arg-type]


register_persisted("cps_truth", _truth_key)
register_persisted("truth_surface", _truth_key)


EXP_TRUTH_CPS = Experiment("truth.cps", "Photometric stereo against ground truth", frozenset({"truth"}),
                           _run_truth_cps, "table_truth_cps", stages=(("cps", _prepare_truth_cps),))
EXP_TRUTH_SURFACE = Experiment("truth.surface", "Predicted far surface against ground truth",
                               frozenset({"A", "B", "truth"}), _run_truth_surface, "table_truth_surface",
                               stages=(("cps", _prepare_truth_surface),), shared=methods.decide)
