"""The prediction experiments of thesis §6.3 (Tables 6.1–6.6) and their
ground-truth companions.

Notation (thesis Fig. 6.2): ``tB`` are the test images captured at distance B,
``BB`` the CPS result at B relit for the test light (:func:`pbrtex.relight.render`),
``imaAB`` the direct prediction from A's CPS (:func:`pbrtex.predict.direct`,
ratio ``d_B/d_A``), ``surAB`` the prediction via the surface
(:func:`pbrtex.predict.via_surface`); likewise with C.  The lights of a
prediction are those recorded for the far test image (the rig keeps lights
and object fixed when the camera moves).

Registration
    A prediction from the near distance covers the near view, the centre of
    the larger far view.  For every (texture, near, far) one shift is found
    (:func:`registration`): the surface predicted at the far resolution
    (:func:`pbrtex.predict.surface`) is correlated with the far CPS ``p`` and
    ``q`` (:func:`pbrtex.register.find_shift`, flagged pixels left out), and the
    far test images, far CPS maps and truth maps are cropped to the prediction
    (:func:`pbrtex.register.crop`).  All predictions of one pair share the
    far pixel grid, hence the one shift.  ``config["registration"] =
    "geometry"`` uses the offset implied by the cameras' common axis instead,
    ``((H_far − H_near/k)/2, (W_far − W_near/k)/2)`` rounded.

Image errors are :func:`pbrtex.metrics.image_error` (mean squared ΔE*uv);
comparisons at one distance (``tB vs BB``) use the full view, comparisons
with predictions the registered region.  Statistics over textures × tilts
(image errors) or over textures (shape errors): mean and population std.

Experiments registered here: ``6.3.1`` … ``6.3.5`` (thesis) and
``truth.cps``, ``truth.surface`` (ground truth: what the thesis could not
measure).  The split of the image error into its photometric-stereo and
distance-change parts is ``table_6_1_split`` / ``table_6_4_split`` (rows with
the ideal local model appear when the dataset has ground truth).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator

import numpy as np
import pandas as pd

from .. import cps as _cps
from .. import io, metrics, predict, register as _register, relight
from ..conventions import aasr, elevation_key_deg, finite_pixels, light_vector, normal_from_gradient, tilt_key_deg
from . import Context, Experiment, Figure, Result, register
from . import figures as _fig
from . import rendered as _ren
from .tables import Table, group_summary

__all__ = [
    "Registration",
    "registration",
    "expected_shift",
    "surface_prediction",
    "full_view_errors",
    "prediction_errors",
    "shape_records",
    "cps_truth_records",
    "shadow_detection",
    "SHADOW_DETECTION_MEASURES",
    "highlight_detection",
    "HIGHLIGHT_DETECTION_MEASURES",
    "HIGHLIGHT_SHARE",
    "IMAGE_COLUMNS",
    "SHAPE_COLUMNS",
]

#: Columns of the per-image long tables (``table_6_1_detail``, ``table_6_4_detail``).
IMAGE_COLUMNS = ["texture", "group", "comparison", "region", "near", "far", "elevation_deg", "tilt_deg",
                 "mse", "mean_delta_e", "n_pixels"]
#: Columns of the per-texture shape tables (``table_6_2_detail``, ``table_6_5_detail``).
SHAPE_COLUMNS = ["texture", "group", "prediction", "near", "far", "pdf_mse_p", "pdf_mse_q",
                 "pixel_mse_p", "pixel_mse_q", "aasr_prediction", "aasr_reference", "aasr_abs_diff",
                 "n_pixels", "pdf_outside_p_prediction", "pdf_outside_q_prediction",
                 "pdf_outside_p_reference", "pdf_outside_q_reference"]


# ---------------------------------------------------------------- shared steps

@dataclass(frozen=True)
class Registration:
    """Where a near-distance prediction lies in the far view.

    ``far[r + shift[0], c + shift[1]] ≈ prediction[r, c]``; ``shape`` is the
    prediction's ``(H', W')``; ``expected`` the common-axis offset (float);
    ``score`` the mean NCC of p and q (NaN for ``method="geometry"``).
    """

    shift: tuple[int, int]
    score: float
    shape: tuple[int, int]
    expected: tuple[float, float]
    method: str

    def crop(self, image: Any) -> np.ndarray:
        """The far image/map region aligned with the prediction."""
        return _register.crop(image, self.shift, self.shape)


def _via_surface(surf: predict.SurfacePrediction, light: np.ndarray, options: dict[str, Any]) -> np.ndarray:
    """``predict.via_surface`` from an already computed (cached) surface prediction.

    ``predict.via_surface(result, L, k, psf=…, min_coverage=…)`` is
    ``apply_psf(relight.render(surface(result, k, min_coverage), L), psf)``; reusing the
    surface avoids recomputing it for every light (tests check the two agree).
    """
    return predict.apply_psf(relight.render(surf, light), options.get("psf"))


def surface_prediction(ctx: Context, texture: str, near: str, far: str) -> predict.SurfacePrediction:
    """:func:`pbrtex.predict.surface` of the near CPS at ratio ``d_far/d_near`` (cached)."""
    opts = {k: v for k, v in ctx.config["predict"].items() if k in ("min_coverage", "method")}
    return ctx.memo(("surface", texture, near, far),
                    lambda: predict.surface(ctx.cps(texture, near), ctx.ratio(texture, near, far), **opts))


def expected_shift(near_shape: tuple[int, int], far_shape: tuple[int, int], ratio: float) -> tuple[float, float]:
    """Offset of a prediction in the far view when both cameras share the axis."""
    return ((far_shape[0] - near_shape[0] / ratio) / 2.0, (far_shape[1] - near_shape[1] / ratio) / 2.0)


def registration(ctx: Context, texture: str, near: str, far: str) -> Registration:
    """Register the predictions from ``near`` with the far CPS result (cached; see module doc)."""
    def compute() -> Registration:
        surf = surface_prediction(ctx, texture, near, far)
        far_res = ctx.cps(texture, far)
        exp = expected_shift(ctx.cps(texture, near).shape, far_res.shape, ctx.ratio(texture, near, far))
        win = ctx.config["registration_window"]
        r0, c0 = int(round(exp[0])), int(round(exp[1]))
        if ctx.config["registration"] == "geometry":
            reg = Registration((r0, c0), float("nan"), surf.shape, exp, "geometry")
        elif win is None or r0 < 0 or c0 < 0:
            dr, dc, score = _register.find_shift(surf.p, surf.q, far_res.p, far_res.q, valid_a=surf.valid,
                                                 valid_b=far_res.valid, **ctx.config["register"])
            reg = Registration((int(dr), int(dc)), float(score), surf.shape, exp, "correlate")
        else:
            # search only within ±win of the common-axis offset: pad the template by the
            # offset (NaN, left out of the correlation) and bound the residual shift
            h, w = surf.shape
            pad = lambda a: _register.crop(a, (-r0, -c0), (h + r0, w + c0))  # noqa: E731
            opts = {**ctx.config["register"], "max_shift": int(win)}
            dr, dc, score = _register.find_shift(pad(surf.p), pad(surf.q), far_res.p, far_res.q,
                                                 valid_a=pad(surf.valid), valid_b=far_res.valid, **opts)
            reg = Registration((r0 + int(dr), c0 + int(dc)), float(score), surf.shape, exp, f"correlate±{int(win)}")
        off = max(abs(reg.shift[0] - exp[0]), abs(reg.shift[1] - exp[1]))
        if off > 1.0:
            ctx.log(f"registration {texture} {near}->{far}: shift {reg.shift} is {off:.1f} px from the "
                    f"common-axis offset ({exp[0]:.2f}, {exp[1]:.2f}); score {reg.score:.3f}")
        return reg

    return ctx.memo(("registration", texture, near, far), compute)


def _registration_frame(ctx: Context, pairs: Iterable[tuple[str, str, str]]) -> pd.DataFrame:
    rows = []
    for t, n, f in pairs:
        r = registration(ctx, t, n, f)
        rows.append({"texture": t, "near": n, "far": f, "method": r.method, "drow": r.shift[0],
                     "dcol": r.shift[1], "score": r.score, "expected_drow": r.expected[0],
                     "expected_dcol": r.expected[1], "height": r.shape[0], "width": r.shape[1]})
    return pd.DataFrame(rows, columns=["texture", "near", "far", "method", "drow", "dcol", "score",
                                       "expected_drow", "expected_dcol", "height", "width"])


def _registration_table(ctx: Context, pairs: Iterable[tuple[str, str, str]]) -> Table:
    return Table("registration", _registration_frame(ctx, pairs),
                 caption=("Shift of each prediction in the far view: far[r + drow, c + dcol] ≈ prediction[r, c]; "
                          "score = mean masked NCC of p and q; expected = offset for cameras on a common axis."),
                 key=("texture", "near", "far"))


def _luv(ctx: Context, image: np.ndarray) -> np.ndarray:
    return metrics.luv_image(image, ctx.white_radiance)


def _err_row(a_luv: np.ndarray, b_luv: np.ndarray) -> dict[str, float]:
    """Image error (:func:`pbrtex.metrics.image_error`) of two images given in L*u*v* (:func:`_luv`)."""
    e = metrics.luv_error(a_luv, b_luv)
    return {"mse": e.mse, "mean_delta_e": e.mean, "n_pixels": e.n}


def _naive_image(ctx: Context, texture: str, d: str, elevation_deg: float) -> np.ndarray | None:
    """L*u*v* of the captured image at the naive tilt (None if there is none)."""
    tilt = float(ctx.config["naive_tilt_deg"])
    try:
        return ctx.memo(("naive", texture, d, elevation_deg, tilt),
                        lambda: _luv(ctx, ctx.image(texture, d, elevation_deg, tilt)))
    except ValueError:
        return None


def full_view_errors(ctx: Context, texture: str, d: str) -> list[dict[str, Any]]:
    """``t{d} vs {d}{d}`` and the naive ``t{d} vs t{d}(τ0)`` over the full view, per test image (cached)."""
    return _image_errors(ctx, ("full", texture, d))


def _full_view_rows(ctx: Context, texture: str, d: str, shared: "_Shared") -> Iterator[list[dict[str, Any]]]:
    """The rows of :func:`full_view_errors`, one list per test image."""
    res = ctx.cps(texture, d)
    base = {"texture": texture, "group": ctx.group(texture), "region": "full", "near": d, "far": d}
    naive_tilt = float(ctx.config["naive_tilt_deg"])
    for e, t in ctx.images(texture, d, "test"):
        img = shared.test(e, t)
        rendered = shared.relit(res, e, t)
        rows = [{**base, "comparison": f"t{d} vs {d}{d}", "elevation_deg": e, "tilt_deg": t, **_err_row(img, rendered)}]
        naive = _naive_image(ctx, texture, d, e)
        if naive is not None:
            rows.append({**base, "comparison": f"t{d} vs t{d}({naive_tilt:g}°)", "elevation_deg": e,
                         "tilt_deg": t, **_err_row(img, naive)})
        yield rows


def _ideal(ctx: Context, texture: str, d: str, light: np.ndarray) -> np.ndarray:
    """The ideal local model at ``d``, relit (no cast shadows).

    With a ``rho_normal`` truth map (exact truth): ``I_c = max(0, L·B_c)``, ``B_c`` the footprint mean of
    ``ρ_c n̂`` in image units — exactly what an unshadowed pixel records, so ``tX vs idealX`` is the lower
    bound of any shadow-free local per-pixel model.  Without it (datasets rendered before the exact truth)
    the old model: footprint-mean albedo ρ̄ (× E/π) and normalised mean normal n̄, ``ρ̄ (E/π) max(0, n̄·L)``,
    which differs from an unshadowed pixel by the foreshortening ``|mean n̂| < 1`` and albedo–slope
    correlation inside the pixel (not a lower bound); a message says so once per run.
    """
    if ctx.has_truth_map(texture, d, "rho_normal"):
        return relight.render_b(ctx.truth(texture, d, "rho_normal"), light)
    ctx.note_once("ideal-fallback", f"{texture}/{d}: no rho_normal truth map (dataset rendered before the exact "
                  "truth): the ideal rows use the footprint-mean albedo and normalised mean normal, which is not "
                  "a lower bound of the local model's error")
    return relight.render_maps(ctx.truth(texture, d, "normal"),
                               ctx.truth(texture, d, "albedo") * ctx.white_radiance, light)


def _ideal_caption(ctx: Context, textures: Iterable[str], d: str) -> str:
    """What the ideal rows at ``d`` are, for the textures evaluated (see :func:`_ideal`)."""
    with_b = [t for t in textures if ctx.has_truth(t, d) and ctx.has_truth_map(t, d, "rho_normal")]
    old = [t for t in textures if ctx.has_truth(t, d) and not ctx.has_truth_map(t, d, "rho_normal")]
    exact = (f"ideal{d} = max(0, L·B_c) with B_c the true footprint mean of ρ_c n̂ at {d} (truth map rho_normal): "
             "exactly what an unshadowed pixel records, the exact shadow-free local model; t"
             f"{d} vs ideal{d} is what it misses — cast and in-pixel attached shadows, inter-reflections and noise "
             "— the lower bound of a local per-pixel model with the true b (a b fitted to the shadowed "
             "photometric images, as CPS's, can score lower on shadowed pixels, where it absorbs part of the "
             "shadowing).")
    approx = (f"ideal{d} renders the true footprint-mean albedo and normalised mean normal at {d} (datasets "
              "without rho_normal): what an exact per-pixel (albedo, normal) description misses, including the "
              "pixel aggregation (|mean n̂| < 1, albedo-slope correlation), so it is not a lower bound and CPS, "
              "which fits the pixel's own b = mean(ρn̂), can beat it.")
    if with_b and old:
        return f"{exact} For {', '.join(old)}: {approx}"
    return approx if old else exact


def _lit(ctx: Context, texture: str, d: str, elevation_deg: float, tilt_deg: float) -> np.ndarray | None:
    """True lit fraction of each pixel for a light, or None if the dataset has no such map."""
    try:
        return np.asarray(ctx.dataset.truth(texture, d, "lit", tilt_deg=tilt_deg, elevation_deg=elevation_deg),
                          np.float64)
    except ValueError:
        return None


def prediction_errors(ctx: Context, texture: str, near: str, far: str) -> list[dict[str, Any]]:
    """Image errors of the predictions from ``near`` at ``far``, per far test image, on the
    registered region (cached).

    Comparisons: ``t{F} vs ima{N}{F}``, ``t{F} vs sur{N}{F}``, ``t{F} vs {F}{F}``
    (same region), ``{F}{F} vs ima{N}{F}``, ``{F}{F} vs sur{N}{F}``; where the
    rendered prediction runs (:mod:`pbrtex.evaluation.rendered`)
    ``t{F} vs ren{N}{F}`` and ``{F}{F} vs ren{N}{F}`` (the rendered image is NaN
    outside its support, so these rows cover the pixels it predicts); and, with
    ground truth at ``far``, ``t{F} vs ideal{F}``, ``ideal{F} vs {F}{F}`` and (with lit-fraction maps)
    ``t{F} vs ideal{F}×lit`` — the ideal model times the true lit fraction (cast shadows put back).
    """
    return _image_errors(ctx, ("pred", texture, near, far))


def _prediction_rows(ctx: Context, texture: str, near: str, far: str,
                     shared: "_Shared") -> Iterator[list[dict[str, Any]]]:
    """The rows of :func:`prediction_errors`, one list per far test image."""
    reg = registration(ctx, texture, near, far)
    res_n, res_f = ctx.cps(texture, near), ctx.cps(texture, far)
    k = ctx.ratio(texture, near, far)
    popts = ctx.config["predict"]
    truth = ctx.has_truth(texture, far)
    base = {"texture": texture, "group": ctx.group(texture), "region": f"{near} view", "near": near, "far": far}
    F, N = far, near
    surf = surface_prediction(ctx, texture, near, far)
    ren = _rendered_tests(ctx, texture, near, far) if _ren.log_unavailable(ctx, [texture]) else None
    for i, (e, t) in enumerate(ctx.images(texture, far, "test")):
        L = ctx.light(texture, far, e, t)
        tf = reg.crop(shared.test(e, t))
        ff = reg.crop(shared.relit(res_f, e, t))
        ima = _luv(ctx, predict.direct(res_n, L, k, **popts))
        sur = _luv(ctx, _via_surface(surf, L, popts))
        pairs = [(f"t{F} vs ima{N}{F}", tf, ima), (f"t{F} vs sur{N}{F}", tf, sur), (f"t{F} vs {F}{F}", tf, ff),
                 (f"{F}{F} vs ima{N}{F}", ff, ima), (f"{F}{F} vs sur{N}{F}", ff, sur)]
        if ren is not None:
            pairs += [(f"t{F} vs ren{N}{F}", tf, ren[i]), (f"{F}{F} vs ren{N}{F}", ff, ren[i])]
            ren[i] = None
        if truth:
            ideal_full, ideal_lit = shared.ideal(e, t)
            ideal = reg.crop(ideal_full)
            pairs += [(f"t{F} vs ideal{F}", tf, ideal), (f"ideal{F} vs {F}{F}", ideal, ff)]
            if ideal_lit is not None:
                pairs.append((f"t{F} vs ideal{F}×lit", tf, reg.crop(ideal_lit)))
        yield [{**base, "comparison": name, "elevation_deg": e, "tilt_deg": t, **_err_row(a, b)}
               for name, a, b in pairs]


def _rendered_tests(ctx: Context, texture: str, near: str, far: str) -> list[np.ndarray | None]:
    """L*u*v* of the rendered predictions from ``near`` at every far test light, in test order, and
    the rendered CPS (:func:`pbrtex.evaluation.rendered.rendered_cps`, the shape experiments' images):
    all rendered in one pass, while the pair's scene is loaded (:func:`_image_errors` runs the pairs
    of one far distance in lockstep, which would otherwise take turns loading their scenes)."""
    out: list[np.ndarray | None] = [
        _luv(ctx, _ren.rendered_image(ctx, texture, near, far, ctx.light(texture, far, e, t)))
        for e, t in ctx.images(texture, far, "test")]
    _ren.rendered_cps(ctx, texture, near, far)
    return out


class _Shared:
    """L*u*v* of the full-view images of one test image at ``far``, converted once and shared by
    the comparisons of :func:`_image_errors` (a crop of a converted image is the conversion of
    the crop).  A conversion that fails raises its error for every comparison that asks."""

    def __init__(self, ctx: Context, texture: str, far: str) -> None:
        self.ctx, self.texture, self.far = ctx, texture, far
        self._done: dict[Any, tuple[bool, Any]] = {}

    def clear(self) -> None:
        self._done.clear()

    def _get(self, key: Any, compute: Callable[[], Any]) -> Any:
        if key not in self._done:
            try:
                self._done[key] = (True, compute())
            except (ValueError, io.PbrtexIOError) as exc:
                self._done[key] = (False, exc)
        ok, v = self._done[key]
        if not ok:
            raise v
        return v

    def test(self, e: float, t: float) -> np.ndarray:
        """The captured test image."""
        c = self.ctx
        return self._get(("test", e, t), lambda: _luv(c, c.image(self.texture, self.far, e, t)))

    def relit(self, res: _cps.CPSResult, e: float, t: float) -> np.ndarray:
        """The far CPS result relit for the test light."""
        c = self.ctx
        return self._get(("relit", e, t), lambda: _luv(c, relight.render(res, c.light(self.texture, self.far, e, t))))

    def ideal(self, e: float, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        """The ideal local model for the test light, and times the true lit fraction (None without it)."""
        c, tex, far = self.ctx, self.texture, self.far

        def compute() -> tuple[np.ndarray, np.ndarray | None]:
            ideal_full = _ideal(c, tex, far, c.light(tex, far, e, t))
            lit = _lit(c, tex, far, e, t)
            return _luv(c, ideal_full), (None if lit is None else _luv(c, ideal_full * lit[..., None]))

        return self._get(("ideal", e, t), compute)


def _image_errors(ctx: Context, key: tuple) -> list[dict[str, Any]]:
    """The memoised rows of ``key`` = ``("full", texture, far)`` or ``("pred", texture, near, far)``.

    Not cached yet: computed with every other image-error table of ``(texture, far)`` that the
    run's experiments need (:func:`_image_error_keys`), image by image, so that each far test
    image, CPS rendering and ideal image is read and converted to L*u*v* once.  Each table is
    computed by its own generator in lockstep, and fails (its error memoised) exactly where it
    would alone.
    """
    if not ctx.cached(key):
        texture, far = key[1], key[-1]
        keys = [k for k in _image_error_keys(ctx, texture, far) if not ctx.cached(k)]
        if key not in keys:
            keys.append(key)
        shared = _Shared(ctx, texture, far)
        gens = {k: (_full_view_rows(ctx, texture, far, shared) if k[0] == "full"
                    else _prediction_rows(ctx, texture, k[2], far, shared)) for k in keys}
        rows: dict[tuple, list[dict[str, Any]]] = {k: [] for k in keys}
        while gens:
            shared.clear()
            for k, g in list(gens.items()):
                try:
                    rows[k] += next(g)
                except StopIteration:
                    del gens[k]
                    ctx.put(k, rows[k])
                except (ValueError, io.PbrtexIOError) as exc:
                    del gens[k]
                    ctx.put(k, error=exc)
    return ctx.memo(key, lambda: None)


#: The image-error tables of each experiment: ``(near, far)``, ``near`` None for the full view.
_IMAGE_ERROR_TABLES = {"6.3.1": ((None, "B"),), "6.3.2": ((None, "B"), ("A", "B")),
                       "6.3.4": ((None, "C"), ("A", "C"), ("B", "C"))}


def _image_error_keys(ctx: Context, texture: str, far: str | None = None) -> list[tuple]:
    """Memo keys of the image-error tables of ``texture`` (at ``far``) that the run's
    experiments need, in experiment order."""
    from . import EXPERIMENTS

    out: list[tuple] = []
    for eid in ctx.experiments:
        if eid not in _IMAGE_ERROR_TABLES or ctx.missing(texture, EXPERIMENTS[eid].requires):
            continue
        for n, f in _IMAGE_ERROR_TABLES[eid]:
            k = ("full", texture, f) if n is None else ("pred", texture, n, f)
            if (far is None or f == far) and k not in out:
                out.append(k)
    return out


def _prepare_image_errors(ctx: Context, texture: str) -> None:
    """Texture stage of 6.3.1, 6.3.2, 6.3.4: every image-error table they need, per far distance."""
    for k in _image_error_keys(ctx, texture):
        try:
            _image_errors(ctx, k)
        except (ValueError, io.PbrtexIOError):
            pass  # memoised: the experiment leaves the texture out with this message


def _predicted_cps(ctx: Context, texture: str, near: str, far: str) -> _cps.CPSResult:
    """CPS applied to the direct predictions at the far photometric lights ("imaAB" shape; cached)."""
    def compute() -> _cps.CPSResult:
        res_n = ctx.cps(texture, near)
        k = ctx.ratio(texture, near, far)
        lights = ctx.photometric_lights(texture, far)
        imgs = np.stack([predict.direct(res_n, L, k, **ctx.config["predict"]) for L in lights])
        good = np.logical_and.reduce([finite_pixels(x) for x in imgs])
        # far pixels that could not be predicted are masked out (not fed to CPS as black pixels)
        return _cps.solve(np.where(good[None, ..., None], imgs, 0.0), lights, mask=good, **ctx.config["cps"])

    return ctx.memo(("ima_cps", texture, near, far), compute)


def _shape_of(ctx: Context, texture: str, near: str, far: str, method: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if method in ("ima", "ren"):
        r = _predicted_cps(ctx, texture, near, far) if method == "ima" else _ren.rendered_cps(ctx, texture, near, far)
        return r.p, r.q, r.valid
    s = surface_prediction(ctx, texture, near, far)
    return s.p, s.q, s.valid


def shape_records(ctx: Context, texture: str, near: str, far: str, method: str, name: str) -> dict[str, Any]:
    """Shape errors of one prediction (``method`` ``"ima"``: CPS of the direct
    predictions; ``"ren"``: CPS of the rendered predictions; ``"sur"``: the
    surface prediction) against the far CPS on the registered region, over the
    pixels valid in both (cached)."""
    return ctx.memo(("shape", texture, near, far, method, name),
                    lambda: _shape_record(ctx, texture, near, far, method, name))


def _shape_record(ctx: Context, texture: str, near: str, far: str, method: str, name: str) -> dict[str, Any]:
    reg = registration(ctx, texture, near, far)
    far_res = ctx.cps(texture, far)
    fp, fq, fv = reg.crop(far_res.p), reg.crop(far_res.q), reg.crop(far_res.valid)
    p, q, v = _shape_of(ctx, texture, near, far, method)
    use = v & fv
    bins, rng = int(ctx.config["pdf_bins"]), tuple(ctx.config["pdf_range"])
    se = metrics.shape_errors(p, q, fp, fq, use, bins=bins, range=rng)
    a_pred, a_ref = aasr(p, q, use), aasr(fp, fq, use)
    return {"texture": texture, "group": ctx.group(texture), "prediction": name, "near": near, "far": far,
            "pdf_mse_p": se["pdf_mse_p"], "pdf_mse_q": se["pdf_mse_q"], "pixel_mse_p": se["pixel_mse_p"],
            "pixel_mse_q": se["pixel_mse_q"], "aasr_prediction": a_pred, "aasr_reference": a_ref,
            "aasr_abs_diff": abs(a_pred - a_ref), "n_pixels": se["n"],
            **{f"pdf_outside_{c}_{who}": se[f"outside_{c}_{ab}"]
               for who, ab in (("prediction", "a"), ("reference", "b")) for c in ("p", "q")}}


#: Measures of :func:`shadow_detection`, in table order.
SHADOW_DETECTION_MEASURES = ("shadowed_fraction", "multi_shadowed_fraction", "rejected_fraction",
                             "invalid_fraction", "shadow_recall", "shadow_recall_strong",
                             "shadow_precision", "culprit_accuracy")


def shadow_detection(code: np.ndarray, valid: np.ndarray, lit: np.ndarray | None, *,
                     tol: float = 1e-6, strong: float = 0.5) -> dict[str, float]:
    """How well the CPS rejection codes find the truly shadowed pixels.

    Parameters
    ----------
    code : ndarray of int, shape (H, W)
        :attr:`pbrtex.cps.CPSResult.code`: 0 = all images used; anything else
        = an image was rejected (reasons 1–4, rejected image ``code % 10``) or
        the pixel was flagged un-reconstructable (50, 60, and 80, 90 of the
        ``robust`` method) or masked (70).
    valid : ndarray of bool, shape (H, W)
        :attr:`pbrtex.cps.CPSResult.valid`.
    lit : ndarray, shape (K, H, W), or None
        True lit fraction in [0, 1] of each pixel's footprint for each
        photometric light, in the order of the CPS images (cast and attached
        shadows: 1 = fully lit).  None: the dataset has no lit maps; the
        shadow measures are NaN.
    tol : float
        A pixel is *shadowed* for light k where ``lit[k] < 1 − tol``.
    strong : float
        ``shadow_recall_strong`` counts the pixels whose smallest lit fraction
        is ``≤ strong`` (at least half of the footprint dark for 0.5).

    Returns
    -------
    dict of str -> float
        ``shadowed_fraction``: pixels shadowed for at least one light;
        ``multi_shadowed_fraction``: for two or more (not exactly solvable by
        a 3-light subset); ``rejected_fraction``: ``code != 0``;
        ``invalid_fraction``: ``~valid``; ``shadow_recall``: of the shadowed
        pixels, the fraction with ``code != 0``; ``shadow_recall_strong``: the
        same over the pixels with ``min_k lit ≤ strong``; ``shadow_precision``:
        of the ``code != 0`` pixels, the fraction truly shadowed;
        ``culprit_accuracy``: of the shadowed pixels solved without one image
        (reasons 1–4), the fraction whose rejected image is a least-lit one
        (``lit[k] ≤ min_j lit[j] + tol``).  A ratio over no pixel is NaN.
    """
    code = np.asarray(code)
    valid = np.asarray(valid, bool)
    if code.ndim != 2 or valid.shape != code.shape:
        raise ValueError(f"code, valid: expected two (H, W) arrays of one shape, got {code.shape} and {valid.shape}")
    rejected = code != 0
    out = {"rejected_fraction": float(rejected.mean()), "invalid_fraction": float((~valid).mean())}
    nan = float("nan")
    if lit is None:
        return {m: out.get(m, nan) for m in SHADOW_DETECTION_MEASURES}
    lit = np.asarray(lit, np.float64)
    if lit.ndim != 3 or lit.shape[1:] != code.shape:
        raise ValueError(f"lit: expected shape (K, {code.shape[0]}, {code.shape[1]}), got {lit.shape}")
    dark = lit < 1.0 - tol                      # (K, H, W)
    n_dark = dark.sum(axis=0)
    shadowed = n_dark >= 1
    lmin = lit.min(axis=0)
    strong_px = lmin <= strong

    def frac(num: np.ndarray, of: np.ndarray) -> float:
        n = int(of.sum())
        return float((num & of).sum() / n) if n else nan

    k_rej, _ = _cps.decode_code(code.astype(np.int64))
    single = k_rej >= 0
    k_safe = np.clip(k_rej, 0, lit.shape[0] - 1).astype(np.intp)
    lit_rej = np.take_along_axis(lit, k_safe[None], axis=0)[0]
    culprit = single & (lit_rej <= lmin + tol)
    out.update(shadowed_fraction=float(shadowed.mean()), multi_shadowed_fraction=float((n_dark >= 2).mean()),
               shadow_recall=frac(rejected, shadowed), shadow_recall_strong=frac(rejected, strong_px),
               shadow_precision=frac(shadowed, rejected), culprit_accuracy=frac(culprit, single & shadowed))
    return {m: out[m] for m in SHADOW_DETECTION_MEASURES}


#: Measures of :func:`highlight_detection`, in table order.
HIGHLIGHT_DETECTION_MEASURES = ("highlighted_fraction", "highlight_recall", "highlight_recall_named",
                                "highlight_precision", "one_highlight_valid_fraction",
                                "one_highlight_angular_error_deg")

#: A (pixel, image) pair is *highlighted* where the specular share of its radiance exceeds this: the
#: highlight moves the image by more than a tenth of its value (for the symmetric rig at 55° an excess of
#: 10 % in one image moves the 4-light normal by up to about 2 tan 55° · 0.1 / 4 rad ≈ 4°).
HIGHLIGHT_SHARE = 0.1


def highlight_detection(code: np.ndarray, valid: np.ndarray, share: np.ndarray | None, *,
                        threshold: float = HIGHLIGHT_SHARE, normal: np.ndarray | None = None,
                        normal_true: np.ndarray | None = None) -> dict[str, float]:
    """How well the CPS rejection codes find the truly highlighted (pixel, image) pairs.

    Parameters
    ----------
    code, valid : ndarray, shape (H, W)
        :attr:`pbrtex.cps.CPSResult.code` and ``valid``.
    share : ndarray, shape (K, H, W), or None
        True specular share of each pixel's radiance in [0, 1] for each
        photometric light, in the order of the CPS images (0 for a Lambertian
        render).  None: no specular truth; every measure but none is NaN.
    threshold : float
        A pair is *highlighted* where ``share > threshold`` (default
        :data:`HIGHLIGHT_SHARE`).
    normal, normal_true : ndarray, shape (H, W, 3), optional
        CPS and true normals, for ``one_highlight_angular_error_deg`` (NaN
        without them).

    Returns
    -------
    dict of str -> float
        ``highlighted_fraction``: pixels with at least one highlighted image;
        ``highlight_recall``: of the highlighted pairs, the fraction whose
        image is not used (rejected at that pixel for any reason 1–4, or the
        pixel not reconstructed); ``highlight_recall_named``: the fraction
        rejected by name as a highlight (saturated or residual-highlight, codes
        2k and 4k); ``highlight_precision``: of the pixels rejected as a
        highlight (2k, 4k), the fraction whose rejected image is highlighted;
        ``one_highlight_valid_fraction``: of the pixels with exactly one
        highlighted image, the fraction reconstructed;
        ``one_highlight_angular_error_deg``: their mean angle between CPS and
        true normal (valid ones).  A ratio over no pixel is NaN.
    """
    code = np.asarray(code)
    valid = np.asarray(valid, bool)
    if code.ndim != 2 or valid.shape != code.shape:
        raise ValueError(f"code, valid: expected two (H, W) arrays of one shape, got {code.shape} and {valid.shape}")
    if not (np.isfinite(threshold) and 0 <= threshold < 1):
        raise ValueError(f"threshold: expected a specular share in [0, 1), got {threshold}")
    nan = float("nan")
    if share is None:
        return {m: nan for m in HIGHLIGHT_DETECTION_MEASURES}
    share = np.asarray(share, np.float64)
    if share.ndim != 3 or share.shape[1:] != code.shape:
        raise ValueError(f"share: expected shape (K, {code.shape[0]}, {code.shape[1]}), got {share.shape}")
    K = share.shape[0]
    high = share > threshold                         # (K, H, W)
    n_high = high.sum(axis=0)
    k_rej, reason = _cps.decode_code(code.astype(np.int64))
    images = np.arange(K)[:, None, None]
    rejected_k = k_rej[None] == images               # (K, H, W): image k rejected by name
    not_used = rejected_k | ~valid[None]
    as_high = np.isin(reason, [_cps.Reason.SATURATED, _cps.Reason.RESIDUAL_HIGHLIGHT])

    def ratio(num: int, den: int) -> float:
        return float(num / den) if den else nan

    n_pairs = int(high.sum())
    hit = np.take_along_axis(high, np.clip(k_rej, 0, K - 1)[None].astype(np.intp), axis=0)[0] & (k_rej >= 0)
    one = n_high == 1
    ang = nan
    if normal is not None and normal_true is not None:
        use = one & valid
        ang = metrics.mean_angular_error_deg(normal, normal_true, use) if use.any() else nan
    out = {"highlighted_fraction": float((n_high >= 1).mean()),
           "highlight_recall": ratio(int((not_used & high).sum()), n_pairs),
           "highlight_recall_named": ratio(int((rejected_k & as_high[None] & high).sum()), n_pairs),
           "highlight_precision": ratio(int((as_high & hit).sum()), int(as_high.sum())),
           "one_highlight_valid_fraction": ratio(int((one & valid).sum()), int(one.sum())),
           "one_highlight_angular_error_deg": ang}
    return {m: out[m] for m in HIGHLIGHT_DETECTION_MEASURES}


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
    maps = [_lit(ctx, texture, d, e, t) for e, t in ctx.images(texture, d, "photometric")]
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


# ---------------------------------------------------------------- table builders

#: (approach, region) of each thesis-table row: the same-distance row over the full far view, each
#: prediction over the registered region of the far view that its near view covers.
TABLE_6_1_ROWS = [("tB vs BB", "full"), ("tB vs imaAB", "A view"), ("tB vs surAB", "A view"),
                  ("tB vs renAB", "A view")]
TABLE_6_4_ROWS = [("tC vs CC", "full"), ("tC vs AC", "A view"), ("tC vs BC", "B view"), ("tC vs renAC", "A view"),
                  ("tC vs renBC", "B view")]

_IMAGE_CAPTION = ("Mean squared colour difference ΔE*uv (CIE 1976 L*u*v*, white = radiance {w:g}) per image, "
                  "then mean and population std over textures × test tilts, by texture group.")


def _select(rows: list[dict[str, Any]], order: list[tuple[str, str]]) -> pd.DataFrame:
    """Long-form rows whose (comparison, region) is in ``order``; comparison renamed ``approach``."""
    long = pd.DataFrame(rows, columns=IMAGE_COLUMNS).rename(columns={"comparison": "approach"})
    keys = set(order)
    return long.loc[[(a, r) in keys for a, r in zip(long["approach"], long["region"])]]


def _image_table(name: str, rows: list[dict[str, Any]], order: list[tuple[str, str]], caption: str) -> Table:
    """Thesis-form table, one row per approach, each over its own region (``(approach, region)`` pairs).

    The same comparison name can occur for several regions (``tB vs BB`` over the full view and over
    the registered A view); selecting on the pair keeps each row over the region its caption names.
    """
    frame = group_summary(_select(rows, order), "mse", ["approach"], order=[(a,) for a, _ in order])
    return Table(name, frame, caption=caption, key=("approach",))


def _detail_table(name: str, rows: list[dict[str, Any]], caption: str) -> Table:
    return Table(name, pd.DataFrame(rows, columns=IMAGE_COLUMNS), caption=caption,
                 key=("comparison", "region", "texture", "elevation_deg", "tilt_deg"))


def _split_table(name: str, rows: list[dict[str, Any]], order: list[tuple[str, str]], caption: str) -> Table:
    frame = group_summary(_select(rows, order), "mse", ["approach", "region"], order=order)
    return Table(name, frame, caption=caption, key=("approach", "region"))


#: Rows of the shape tables: (measure label, record column without the ``_p``/``_q`` part, suffix).
#: The last two: the fraction of pixels outside the PDF range, which the PDFs leave out.
_SHAPE_MEASURES = (("PDF error", "pdf_mse", ""), ("pixel error", "pixel_mse", ""),
                   ("PDF outside range, prediction", "pdf_outside", "_prediction"),
                   ("PDF outside range, reference", "pdf_outside", "_reference"))


def _shape_table(name: str, recs: list[dict[str, Any]], predictions: list[str], caption: str) -> Table:
    long = pd.DataFrame(recs, columns=SHAPE_COLUMNS)
    parts = []
    for label, col, suffix in _SHAPE_MEASURES:
        for c in ("p", "q"):
            parts.append(pd.DataFrame({"measure": label, "prediction": long["prediction"], "component": c,
                                       "group": long["group"], "value": long[f"{col}_{c}{suffix}"]}))
    melted = pd.concat(parts, ignore_index=True)
    order = [(label, pr, c) for label, *_ in _SHAPE_MEASURES for c in ("p", "q") for pr in predictions]
    frame = group_summary(melted, "value", ["measure", "prediction", "component"], order=order)
    return Table(name, frame, caption=caption, key=("measure", "prediction", "component"))


def _aasr_table(name: str, recs: list[dict[str, Any]], predictions: list[str], caption: str) -> Table:
    long = pd.DataFrame(recs, columns=SHAPE_COLUMNS)
    frame = group_summary(long, "aasr_abs_diff", ["prediction"], order=[(p,) for p in predictions])
    return Table(name, frame, caption=caption, key=("prediction",))


def _pairs_for(ctx: Context, textures: list[str], near_far: list[tuple[str, str]]) -> list[tuple[str, str, str]]:
    return [(t, n, f) for t in textures for n, f in near_far]


def _figure_tilt(ctx: Context, texture: str, d: str) -> tuple[float, float]:
    want = ctx.config.get("figure_tilt_deg")
    tests = ctx.images(texture, d, "test")
    if want is not None:
        for e, t in tests:
            if tilt_key_deg(t) == tilt_key_deg(want):
                return e, t
    refs = ctx.images(texture, d, "reference")
    if want is None and refs:
        return refs[0]
    if want is not None:
        return (tests[0][0] if tests else refs[0][0]), float(want)
    return tests[0]


# ---------------------------------------------------------------- experiments

def _over_textures(ctx: Context, eid: str, textures: list[str], desc: str,
                   fn: Callable[[str], Any]) -> tuple[list[str], list[Any], list[str]]:
    """``fn(t)`` for each texture with progress; a texture whose data make a stage
    fail (ValueError, e.g. too few reconstructed pixels to register, or an
    unreadable file) is left out with a message instead of ending the run."""
    done, values, skipped = [], [], []
    for t in ctx.progress(textures, desc=desc, total=len(textures)):
        try:
            values.append(fn(t))
        except (ValueError, io.PbrtexIOError) as exc:
            msg = f"{eid}: texture {t} left out: {str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__}"
            ctx.log(msg)
            skipped.append(msg)
            continue
        done.append(t)
    return done, values, skipped

def _run_6_3_1(ctx: Context) -> Result:
    ts, vals, skipped = _over_textures(ctx, "6.3.1", ctx.textures_for(EXP_6_3_1.requires),
                                       "6.3.1 photometric stereo", lambda t: full_view_errors(ctx, t, "B"))
    rows: list[dict[str, Any]] = [r for v in vals for r in v]
    cap = (_IMAGE_CAPTION.format(w=ctx.white_radiance) +
           " tB vs BB: test images at B against B's CPS relit for the test light, full view (thesis 6.3.1).")
    res = Result(skipped=skipped, tables=[
        _image_table("table_6_1", rows, TABLE_6_1_ROWS[:1], cap),
        _detail_table("table_6_1_detail", rows, "Per test image: " + cap +
                      " The naive row compares each test image with the captured image at the naive tilt."),
    ])
    naive = next((r["comparison"] for r in rows if r["comparison"].startswith("tB vs tB(")), None)
    df = pd.DataFrame(rows, columns=IMAGE_COLUMNS)
    for t in ctx.figure_textures(ts):
        part = df.loc[df["texture"] == t]
        res.figures.append(Figure(f"fig_6_6_{t}", _fig.tilt_figure(
            f"{t}: photometric stereo vs naive reference at B", part,
            order=["tB vs BB"] + ([naive] if naive else []))))
    return res


def _run_6_3_2(ctx: Context) -> Result:
    ts, vals, skipped = _over_textures(
        ctx, "6.3.2", ctx.textures_for(EXP_6_3_2.requires), "6.3.2 image prediction A->B",
        lambda t: (full_view_errors(ctx, t, "B"), prediction_errors(ctx, t, "A", "B")))
    full = [r for v in vals for r in v[0]]
    region = [r for v in vals for r in v[1]]
    w = ctx.white_radiance
    cap = (_IMAGE_CAPTION.format(w=w) + " tB vs BB over the full B view; predictions imaAB (direct) and surAB "
           "(via the surface) from A's CPS over the registered part of the B view seen from A (thesis 6.3.1–6.3.2)"
           + _ren_caption(ctx))
    split_order = [("tB vs imaAB", "A view"), ("tB vs surAB", "A view"), ("tB vs renAB", "A view"),
                   ("tB vs BB", "A view"), ("BB vs imaAB", "A view"), ("BB vs surAB", "A view"),
                   ("BB vs renAB", "A view"),
                   ("tB vs idealB", "A view"), ("tB vs idealB×lit", "A view"), ("idealB vs BB", "A view")]
    split_cap = (_IMAGE_CAPTION.format(w=w) + " All rows over the same registered region (the A view). "
                 "Total error tB vs imaAB/surAB; photometric-stereo part tB vs BB; distance-change part "
                 "BB vs imaAB/surAB (prediction against what CPS at B itself gives). With ground truth: "
                 + _ideal_caption(ctx, ts, "B") + " tB vs idealB×lit multiplies idealB by the true lit fraction "
                 "(cast shadows put back); idealB vs BB compares the CPS rendering with the ideal one. "
                 "Mean squares of ΔE are not additive: the parts bound, not sum to, the total.")
    tables = [
        _image_table("table_6_1", full + region, TABLE_6_1_ROWS, cap),
        _detail_table("table_6_1_detail", full + region, "Per test image and comparison: " + cap),
        _split_table("table_6_1_split", region, split_order, split_cap),
        _registration_table(ctx, _pairs_for(ctx, ts, [("A", "B")])),
    ]
    res = Result(tables=tables, skipped=skipped)
    df = pd.DataFrame(full + region, columns=IMAGE_COLUMNS)
    naive = next((r["comparison"] for r in full if r["comparison"].startswith("tB vs tB(")), None)
    figs = ctx.figure_textures(ts)
    for t in figs:
        part = df.loc[(df["texture"] == t) & ((df["region"] == "full") |
                                              df["comparison"].isin(["tB vs imaAB", "tB vs surAB"]))]
        res.figures.append(Figure(f"fig_6_7_{t}", _fig.tilt_figure(
            f"{t}: accuracy of image prediction A→B", part,
            order=["tB vs BB", "tB vs imaAB", "tB vs surAB"] + ([naive] if naive else []))))
    if figs:
        sheet = {}
        tilt_label = ""
        for t in figs:
            e, tilt = _figure_tilt(ctx, t, "B")
            L = ctx.light(t, "B", e, tilt) if _has_image(ctx, t, "B", e, tilt) else _light_from_angles(e, tilt)
            sheet[t] = predict.direct(ctx.cps(t, "A"), L, ctx.ratio(t, "A", "B"), **ctx.config["predict"])
            tilt_label = f"tilt {tilt:g}°"
        res.figures.append(Figure("fig_6_13", _fig.contact_sheet(
            sheet, f"Predicted images imaAB ({tilt_label}); flagged pixels white", white_radiance=w)))
    return res


def _ren_caption(ctx: Context) -> str:
    """End of an image-table caption: what the ren rows are (or why they are missing)."""
    why = _ren.unavailable(ctx, ctx.textures)
    if why is not None:
        return f". No ren rows: {why}."
    return (f". {_ren.describe(ctx)}; over the far pixels it predicts (NaN where the near view gives no support, "
            "pbrtex.predict.rendered_predictor).")


def _has_image(ctx: Context, t: str, d: str, e: float, tilt: float) -> bool:
    return any(tilt_key_deg(x[1]) == tilt_key_deg(tilt) and elevation_key_deg(x[0]) == elevation_key_deg(e)
               for x in ctx.dataset.images(t, d))


def _light_from_angles(e: float, tilt: float) -> np.ndarray:
    return light_vector(np.radians(tilt), np.radians(e))


_SHAPE_CAPTION = ("Per texture, over the registered region and the pixels valid in both: MSE between the "
                  "{bins}-bin PDFs of p (q) on [{lo:g}, {hi:g}] (probability per bin) and mean squared per-pixel "
                  "difference of p (q); then mean and population std over textures by group. 'PDF outside "
                  "range': the fraction of those pixels whose p (q) lies outside [{lo:g}, {hi:g}] in the "
                  "prediction (reference), the mass the PDFs leave out.")
_AASR_CAPTION = ("|AASR(prediction) − AASR(reference)| per texture over the pixels valid in both "
                 "(AASR = mean(|p| + |q|)/2), then mean and population std over textures. The thesis calls this "
                 "the 'average MSE of the AASR parameter'; its magnitudes match an absolute difference.")


def _shape_captions(ctx: Context) -> tuple[str, str]:
    lo, hi = ctx.config["pdf_range"]
    return _SHAPE_CAPTION.format(bins=int(ctx.config["pdf_bins"]), lo=lo, hi=hi), _AASR_CAPTION


def _shape_experiment(ctx: Context, exp: Experiment, desc: str, specs: list[tuple[str, str, str, str]],
                      tables: tuple[str, str], ref: str, figure_stem: str) -> Result:
    """Shape experiment (6.3.3 / 6.3.5): PDF, per-pixel and AASR errors of predictions against the far CPS.

    ``specs`` lists ``(near, far, method, label)`` per prediction; ``tables`` names the shape and AASR
    tables (the shape table's ``_detail`` companion is added).
    """
    ts, vals, skipped = _over_textures(
        ctx, exp.id, ctx.textures_for(exp.requires), desc,
        lambda t: [shape_records(ctx, t, n, f, m, label) for n, f, m, label in specs])
    recs = [r for v in vals for r in v]
    shape_cap, aasr_cap = _shape_captions(ctx)
    preds = [label for *_, label in specs]
    shape_name, aasr_name = tables
    res = Result(skipped=skipped, tables=[
        _shape_table(shape_name, recs, preds, shape_cap + ref),
        _aasr_table(aasr_name, recs, preds, aasr_cap + ref),
        Table(f"{shape_name}_detail", pd.DataFrame(recs, columns=SHAPE_COLUMNS), caption="Per texture: " + shape_cap + ref,
              key=("texture", "prediction")),
        _registration_table(ctx, _pairs_for(ctx, ts, sorted({(n, f) for n, f, _, _ in specs}))),
    ])
    far = specs[0][1]
    res.figures += _pdf_figures(ctx, ctx.figure_textures(ts), specs[0][0], far, [(m, label) for _, _, m, label in specs],
                                figure_stem, nears={label: n for n, _, _, label in specs})
    return res


#: The predictions of the shape experiments: ``(near, far, method, label)``, and the pairs of
#: their rendered predictions (:func:`_ren_specs`).
_SHAPE_SPECS = {"6.3.3": [("A", "B", "ima", "imaAB"), ("A", "B", "sur", "surAB")],
                "6.3.5": [("A", "C", "sur", "AC"), ("B", "C", "sur", "BC")]}
_REN_PAIRS = {"6.3.3": [("A", "B")], "6.3.5": [("A", "C"), ("B", "C")]}


def _shape_specs(ctx: Context, eid: str) -> list[tuple[str, str, str, str]]:
    """The shape experiment's predictions, with the rendered ones where they run."""
    return _SHAPE_SPECS[eid] + _ren_specs(ctx, _REN_PAIRS[eid])


def _run_6_3_3(ctx: Context) -> Result:
    ref = (" Reference: CPS at B. imaAB: CPS applied to the direct predictions at B's photometric lights; "
           "surAB: the surface prediction (footprint means of A's p, q); renAB: CPS applied to the rendered "
           "predictions at B's photometric lights.")
    return _shape_experiment(ctx, EXP_6_3_3, "6.3.3 shape prediction A->B", _shape_specs(ctx, "6.3.3"),
                             ("table_6_2", "table_6_3"), ref, "fig_6_8")


def _ren_specs(ctx: Context, pairs: list[tuple[str, str]]) -> list[tuple[str, str, str, str]]:
    """Shape-table entries of the rendered predictions, if they run (else none, with a message)."""
    if not _ren.log_unavailable(ctx, ctx.textures):
        return []
    return [(n, f, "ren", f"ren{n}{f}") for n, f in pairs]


def _pdf_figures(ctx: Context, textures: list[str], near: str, far: str, methods: list[tuple[str, str]],
                 stem: str, nears: dict[str, str] | None = None) -> list[Figure]:
    out = []
    bins, rng = int(ctx.config["pdf_bins"]), tuple(ctx.config["pdf_range"])
    for t in textures:
        pdfs = {}
        image = None
        img_title = ""
        masks = []
        maps = []
        for method, label in methods:
            n = (nears or {}).get(label, near)
            reg = registration(ctx, t, n, far)
            far_res = ctx.cps(t, far)
            p, q, v = _shape_of(ctx, t, n, far, method)
            fv = reg.crop(far_res.valid)
            maps.append((label, p, q, v & fv, reg))
        # the far CPS on the region of the first prediction
        label0, _, _, use0, reg0 = maps[0]
        far_res = ctx.cps(t, far)
        pdfs[f"{far} (CPS)"] = (metrics.gradient_pdf(reg0.crop(far_res.p), use0, bins, rng),
                                metrics.gradient_pdf(reg0.crop(far_res.q), use0, bins, rng))
        for label, p, q, use, _ in maps:
            pdfs[label] = (metrics.gradient_pdf(p, use, bins, rng), metrics.gradient_pdf(q, use, bins, rng))
            masks.append(use)
        e, tilt = _figure_tilt(ctx, t, far)
        L = ctx.light(t, far, e, tilt) if _has_image(ctx, t, far, e, tilt) else _light_from_angles(e, tilt)
        n0 = (nears or {}).get(label0, near)
        image = predict.direct(ctx.cps(t, n0), L, ctx.ratio(t, n0, far), **ctx.config["predict"])
        img_title = f"ima{n0}{far}, tilt {tilt:g}°"
        out.append(Figure(f"{stem}_{t}", _fig.pdf_figure(f"{t}: gradient PDFs at {far}", image, pdfs, rng,
                                                         ctx.white_radiance, img_title)))
    return out


def _run_6_3_4(ctx: Context) -> Result:
    ts, vals, skipped = _over_textures(
        ctx, "6.3.4", ctx.textures_for(EXP_6_3_4.requires), "6.3.4 image prediction A,B->C",
        lambda t: (full_view_errors(ctx, t, "C"), prediction_errors(ctx, t, "A", "C") + prediction_errors(ctx, t, "B", "C")))
    full = [r for v in vals for r in v[0]]
    region = [r for v in vals for r in v[1]]
    # thesis names: direct predictions AC, BC
    ren = {"tC vs imaAC": "tC vs AC", "tC vs imaBC": "tC vs BC", "CC vs imaAC": "CC vs AC", "CC vs imaBC": "CC vs BC"}
    region = [{**r, "comparison": ren.get(r["comparison"], r["comparison"])} for r in region]
    w = ctx.white_radiance
    cap = (_IMAGE_CAPTION.format(w=w) + " tC vs CC over the full C view; AC, BC: direct predictions from A's and "
           "B's CPS, each over the registered part of the C view it covers (thesis 6.3.4)" + _ren_caption(ctx))
    split_order = []
    for n in ("A", "B"):
        split_order += [(f"tC vs {n}C", f"{n} view"), (f"tC vs sur{n}C", f"{n} view"), (f"tC vs ren{n}C", f"{n} view"),
                        ("tC vs CC", f"{n} view"), (f"CC vs {n}C", f"{n} view"), (f"CC vs sur{n}C", f"{n} view"),
                        (f"CC vs ren{n}C", f"{n} view"),
                        ("tC vs idealC", f"{n} view"), ("tC vs idealC×lit", f"{n} view"), ("idealC vs CC", f"{n} view")]
    split_cap = (_IMAGE_CAPTION.format(w=w) + " Each row over the region its prediction covers (A view or B view). "
                 "Photometric-stereo part tC vs CC, distance-change part CC vs AC / BC; with ground truth the local "
                 "model (tC vs idealC, with cast shadows put back: tC vs idealC×lit) and the CPS rendering against the ideal one "
                 "(idealC vs CC). " + _ideal_caption(ctx, ts, "C") + " Not additive.")
    res = Result(skipped=skipped, tables=[
        _image_table("table_6_4", full + region, TABLE_6_4_ROWS, cap),
        _detail_table("table_6_4_detail", full + region, "Per test image and comparison: " + cap),
        _split_table("table_6_4_split", region, split_order, split_cap),
        _registration_table(ctx, _pairs_for(ctx, ts, [("A", "C"), ("B", "C")])),
    ])
    df = pd.DataFrame(full + region, columns=IMAGE_COLUMNS)
    for t in ctx.figure_textures(ts):
        part = df.loc[(df["texture"] == t) & ((df["region"] == "full") | df["comparison"].isin(["tC vs AC", "tC vs BC"]))]
        res.figures.append(Figure(f"fig_tilt_C_{t}", _fig.tilt_figure(
            f"{t}: accuracy of image prediction A→C, B→C", part,
            order=["tC vs CC", "tC vs AC", "tC vs BC"])))
    return res


def _run_6_3_5(ctx: Context) -> Result:
    ref = (" Reference: CPS at C. AC, BC: surface predictions from A's and B's CPS (thesis 6.3.5); renAC, renBC: CPS "
           "applied to the rendered predictions at C's photometric lights.")
    return _shape_experiment(ctx, EXP_6_3_5, "6.3.5 shape prediction A,B->C", _shape_specs(ctx, "6.3.5"),
                             ("table_6_5", "table_6_6"), ref, "fig_pdf_C")


_TRUTH_CPS_MEASURES = ("angular_error_deg", "p_mse", "q_mse", "albedo_rel_error", "angular_error_rho_deg",
                       "b_rel_error", "valid_fraction", *SHADOW_DETECTION_MEASURES, *HIGHLIGHT_DETECTION_MEASURES)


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
    _, vals, failed = _over_textures(ctx, "truth.cps", ctx.textures_for(EXP_TRUTH_CPS.requires),
                                     "truth: CPS vs ground truth", lambda t: _truth_cps_texture(ctx, t, skipped))
    skipped += failed
    recs = [r for v in vals for r in v]
    long = pd.DataFrame(recs, columns=["texture", "group", "distance", *_TRUTH_CPS_MEASURES])
    melted = long.melt(id_vars=["texture", "group", "distance"], value_vars=list(_TRUTH_CPS_MEASURES),
                       var_name="measure", value_name="value")
    labels = list(dict.fromkeys(long["distance"]))
    order = [(d, m) for d in sorted(labels) for m in _TRUTH_CPS_MEASURES]
    frame = group_summary(melted, "value", ["distance", "measure"], order=order)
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
    """The records of :func:`_run_truth_surface` of one pair (cached): sur, ima, ren (where the
    rendered predictions run) and the far CPS."""
    def compute() -> list[dict[str, Any]]:
        reg = registration(ctx, t, n, f)
        s = surface_prediction(ctx, t, n, f)
        recs = [_surface_truth_record(ctx, t, f"sur{n}{f} vs true {f}", f, reg, s.p, s.q, s.valid)]
        r = _predicted_cps(ctx, t, n, f)
        recs.append(_surface_truth_record(ctx, t, f"ima{n}{f} vs true {f}", f, reg, r.p, r.q, r.valid))
        if _ren.log_unavailable(ctx, [t]):
            r = _ren.rendered_cps(ctx, t, n, f)
            recs.append(_surface_truth_record(ctx, t, f"ren{n}{f} vs true {f}", f, reg, r.p, r.q, r.valid))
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
    _, vals, failed = _over_textures(ctx, "truth.surface", ctx.textures_for(EXP_TRUTH_SURFACE.requires),
                                     "truth: predicted surface vs ground truth",
                                     lambda t: _truth_surface_texture(ctx, t, skipped))
    skipped += failed
    recs = [r for v in vals for r in v]
    cols = ["texture", "group", "comparison", "far", *_TRUTH_SURFACE_MEASURES, "n_pixels", *_TRUTH_SURFACE_OUTSIDE]
    long = pd.DataFrame(recs, columns=cols)
    measures = [*_TRUTH_SURFACE_MEASURES, *_TRUTH_SURFACE_OUTSIDE]
    melted = long.melt(id_vars=["texture", "group", "comparison"], value_vars=measures,
                       var_name="measure", value_name="value")
    comps = list(dict.fromkeys(long["comparison"]))
    # the outside-range rows after all the others
    order = [(c, m) for ms in (_TRUTH_SURFACE_MEASURES, _TRUTH_SURFACE_OUTSIDE) for c in comps for m in ms]
    frame = group_summary(melted, "value", ["comparison", "measure"], order=order)
    cap = ("Predicted far surface against the true far gradient (footprint means of p, q) on the registered region: "
           "surXY = surface prediction from X's CPS, imaXY = CPS of the direct predictions, renXY = CPS of the "
           "rendered predictions, 'CPS Y' = photometric "
           "stereo at Y itself on the same region (what the thesis used as reference). p/q: mean squared "
           "per-pixel error; angle between normal_from_gradient(p, q) and the true normal (degrees); PDF MSE; "
           "|AASR difference|; pdf_outside_p/q (…_truth): the fraction of the pixels whose p (q) of the "
           "prediction (of the truth) lies outside the PDF range, which the PDFs leave out. Mean and population "
           "std over textures.")
    return Result(tables=[Table("table_truth_surface", frame, caption=cap, key=("comparison", "measure")),
                          Table("table_truth_surface_detail", long, caption="Per texture: " + cap,
                                key=("texture", "comparison"))], skipped=skipped)


# ---------------------------------------------------------------- texture stages

def _prepare_shapes(eid: str) -> Callable[[Context, str], None]:
    def prepare(ctx: Context, texture: str) -> None:
        for n, f, m, label in _shape_specs(ctx, eid):
            shape_records(ctx, texture, n, f, m, label)
    return prepare


def _prepare_truth_cps(ctx: Context, texture: str) -> None:
    _truth_cps_texture(ctx, texture, [])


def _prepare_truth_surface(ctx: Context, texture: str) -> None:
    _truth_surface_texture(ctx, texture, [])


EXP_6_3_1 = register(Experiment("6.3.1", "Accuracy of photometric stereo (tB vs BB)", frozenset({"B"}), _run_6_3_1,
                                "Table 6.1 row 1, Fig. 6.6", stages=(("cps", _prepare_image_errors),)))
EXP_6_3_2 = register(Experiment("6.3.2", "Accuracy of image prediction when the distance changes (imaAB, surAB vs tB)",
                                frozenset({"A", "B"}), _run_6_3_2, "Table 6.1, Fig. 6.7, 6.13, error split",
                                stages=(("cps", _prepare_image_errors),), shared=_ren.decide))
EXP_6_3_3 = register(Experiment("6.3.3", "Accuracy of surface shape prediction (imaAB, surAB vs B)",
                                frozenset({"A", "B"}), _run_6_3_3, "Tables 6.2, 6.3, Fig. 6.8",
                                stages=(("cps", _prepare_shapes("6.3.3")),), shared=_ren.decide))
EXP_6_3_4 = register(Experiment("6.3.4", "Accuracy of image prediction from different distances (AC, BC vs tC)",
                                frozenset({"A", "B", "C"}), _run_6_3_4, "Table 6.4",
                                stages=(("cps", _prepare_image_errors),), shared=_ren.decide))
EXP_6_3_5 = register(Experiment("6.3.5", "Accuracy of surface shape prediction from different distances (AC, BC)",
                                frozenset({"A", "B", "C"}), _run_6_3_5, "Tables 6.5, 6.6",
                                stages=(("cps", _prepare_shapes("6.3.5")),), shared=_ren.decide))
EXP_TRUTH_CPS = register(Experiment("truth.cps", "Photometric stereo against ground truth", frozenset({"truth"}),
                                    _run_truth_cps, "table_truth_cps", stages=(("cps", _prepare_truth_cps),)))
EXP_TRUTH_SURFACE = register(Experiment("truth.surface", "Predicted far surface against ground truth",
                                        frozenset({"A", "B", "truth"}), _run_truth_surface, "table_truth_surface",
                                        stages=(("cps", _prepare_truth_surface),), shared=_ren.decide))
