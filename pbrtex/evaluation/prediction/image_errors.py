"""Image errors of the prediction experiments: thesis §6.3.1, 6.3.2, 6.3.4 (Tables 6.1, 6.4 and
their split and detail tables, Figs. 6.6, 6.7, 6.13).

Image errors are :func:`pbrtex.metrics.image_error` (mean squared ΔE*uv);
comparisons at one distance (``tB vs BB``) use the full view, comparisons
with predictions the registered region (:mod:`~pbrtex.evaluation.prediction.registration`).
Statistics over textures × tilts: mean and population std.  The split of the image error into
its photometric-stereo and distance-change parts is ``table_6_1_split`` / ``table_6_4_split``
(rows with the ideal local model appear when the dataset has ground truth).
"""

from __future__ import annotations

from typing import Any, Callable, Iterable, Iterator

import numpy as np
import pandas as pd

from ... import cache as _cache
from ... import cps as _cps
from ... import io, predict, relight
from .. import figures as _fig
from .. import methods, persist
from ..context import Context, register_persisted
from ..experiments import EXPERIMENTS, Experiment, Figure, Result
from ..tables import Table, group_summary
from .common import error_row, figure_tilt, has_image, light_from_angles, lit_fraction, over_textures, pairs_for, to_luv
from .registration import registration, registration_table

__all__ = ["IMAGE_COLUMNS", "table_6_1_rows", "table_6_4_rows", "full_view_errors", "prediction_errors",
           "ideal_image", "ideal_caption", "image_errors", "image_error_keys", "prepare_image_errors", "render_requests",
           "EXP_6_3_1", "EXP_6_3_2", "EXP_6_3_4"]

#: Columns of the per-image long tables (``table_6_1_detail``, ``table_6_4_detail``).
IMAGE_COLUMNS = ["texture", "group", "comparison", "region", "near", "far", "elevation_deg", "tilt_deg",
                 "mse", "mean_delta_e", "n_pixels"]


def _naive_image(ctx: Context, texture: str, d: str, elevation_deg: float) -> np.ndarray | None:
    """L*u*v* of the captured image at the naive tilt (None if there is none)."""
    tilt = float(ctx.config["naive_tilt_deg"])
    try:
        return ctx.memo(("naive", texture, d, elevation_deg, tilt),
                        lambda: to_luv(ctx, ctx.image(texture, d, elevation_deg, tilt)))
    except ValueError:
        return None



def full_view_errors(ctx: Context, texture: str, d: str) -> list[dict[str, Any]]:
    """``t{d} vs {d}{d}`` and the naive ``t{d} vs t{d}(τ0)`` over the full view, per test image (cached)."""
    return image_errors(ctx, ("full_errors", texture, d))


def _full_view_rows(ctx: Context, texture: str, d: str, shared: "_Shared") -> Iterator[list[dict[str, Any]]]:
    """The rows of :func:`full_view_errors`, one list per test image."""
    res = ctx.cps(texture, d)
    base = {"texture": texture, "group": ctx.group(texture), "region": "full", "near": d, "far": d}
    naive_tilt = float(ctx.config["naive_tilt_deg"])
    for e, t in ctx.images(texture, d, "test"):
        img = shared.test(e, t)
        rendered = shared.relit(res, e, t)
        rows = [{**base, "comparison": f"t{d} vs {d}{d}", "elevation_deg": e, "tilt_deg": t, **error_row(img, rendered)}]
        naive = _naive_image(ctx, texture, d, e)
        if naive is not None:
            rows.append({**base, "comparison": f"t{d} vs t{d}({naive_tilt:g}°)", "elevation_deg": e,
                         "tilt_deg": t, **error_row(img, naive)})
        yield rows



def ideal_image(ctx: Context, texture: str, d: str, light: np.ndarray) -> np.ndarray:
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



def ideal_caption(ctx: Context, textures: Iterable[str], d: str) -> str:
    """What the ideal rows at ``d`` are, for the textures evaluated (see :func:`ideal_image`)."""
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



def prediction_errors(ctx: Context, texture: str, near: str, far: str) -> list[dict[str, Any]]:
    """Image errors of the predictions from ``near`` at ``far``, per far test image, on the
    registered region (cached).

    Comparisons, for the registered prediction methods that run
    (:func:`pbrtex.evaluation.methods.available`, stem ``M``): the thesis' block
    ``t{F} vs M{N}{F}`` of each thesis method (``ima``, ``sur``), ``t{F} vs {F}{F}`` (same region),
    ``{F}{F} vs M{N}{F}`` of each; then per further method (``ren``, plug-ins)
    ``t{F} vs M{N}{F}`` and ``{F}{F} vs M{N}{F}`` (a prediction is NaN outside its support, so
    its rows cover the pixels it predicts); and, with ground truth at ``far``,
    ``t{F} vs ideal{F}``, ``ideal{F} vs {F}{F}`` and (with lit-fraction maps)
    ``t{F} vs ideal{F}×lit`` — the ideal model times the true lit fraction (cast shadows put back).
    """
    return image_errors(ctx, ("pred_errors", texture, near, far))


def _prediction_rows(ctx: Context, texture: str, near: str, far: str,
                     shared: "_Shared") -> Iterator[list[dict[str, Any]]]:
    """The rows of :func:`prediction_errors`, one list per far test image."""
    reg = registration(ctx, texture, near, far)
    res_f = ctx.cps(texture, far)
    truth = ctx.has_truth(texture, far)
    base = {"texture": texture, "group": ctx.group(texture), "region": f"{near} view", "near": near, "far": far}
    F, N = far, near
    names = methods.available(ctx, [texture])
    thesis = [m for m in names if methods.entry(m).thesis]
    others = [m for m in names if m not in thesis]
    stem = {m: methods.entry(m).stem for m in names}
    tests = ctx.images(texture, far, "test")
    batched = {m: _batch(ctx, m, texture, near, far) for m in names if methods.batch(m)}
    for i, (e, t) in enumerate(tests):
        L = ctx.light(texture, far, e, t)
        tf = reg.crop(shared.test(e, t))
        ff = reg.crop(shared.relit(res_f, e, t))
        pred = {}
        for m in names:
            if m in batched:
                pred[m], batched[m][i] = batched[m][i], None
            else:
                pred[m] = to_luv(ctx, methods.image(ctx, m, texture, near, far, L))
        pairs = ([(f"t{F} vs {stem[m]}{N}{F}", tf, pred[m]) for m in thesis] + [(f"t{F} vs {F}{F}", tf, ff)]
                 + [(f"{F}{F} vs {stem[m]}{N}{F}", ff, pred[m]) for m in thesis])
        for m in others:
            pairs += [(f"t{F} vs {stem[m]}{N}{F}", tf, pred[m]), (f"{F}{F} vs {stem[m]}{N}{F}", ff, pred[m])]
        if truth:
            ideal_full, ideal_lit = shared.ideal(e, t)
            ideal = reg.crop(ideal_full)
            pairs += [(f"t{F} vs ideal{F}", tf, ideal), (f"ideal{F} vs {F}{F}", ideal, ff)]
            if ideal_lit is not None:
                pairs.append((f"t{F} vs ideal{F}×lit", tf, reg.crop(ideal_lit)))
        yield [{**base, "comparison": name, "elevation_deg": e, "tilt_deg": t, **error_row(a, b)}
               for name, a, b in pairs]


def _batch(ctx: Context, name: str, texture: str, near: str, far: str) -> list[np.ndarray | None]:
    """L*u*v* of method ``name``'s predictions from ``near`` at every far test light, in test order, and
    its shape (the shape experiments' input) where it predicts one: all in one pass, e.g. while the
    pair's scene is loaded (:func:`image_errors` runs the pairs of one far distance in lockstep, which
    would otherwise take turns loading their scenes)."""
    out: list[np.ndarray | None] = [
        to_luv(ctx, methods.image(ctx, name, texture, near, far, ctx.light(texture, far, e, t)))
        for e, t in ctx.images(texture, far, "test")]
    if methods.entry(name).has_shape:
        methods.shape(ctx, name, texture, near, far)
    return out


class _Shared:
    """L*u*v* of the full-view images of one test image at ``far``, converted once and shared by
    the comparisons of :func:`image_errors` (a crop of a converted image is the conversion of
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
        return self._get(("test", e, t), lambda: to_luv(c, c.image(self.texture, self.far, e, t)))

    def relit(self, res: _cps.CPSResult, e: float, t: float) -> np.ndarray:
        """The far CPS result relit for the test light."""
        c = self.ctx
        return self._get(("relit", e, t), lambda: to_luv(c, relight.render(res, c.light(self.texture, self.far, e, t))))

    def ideal(self, e: float, t: float) -> tuple[np.ndarray, np.ndarray | None]:
        """The ideal local model for the test light, and times the true lit fraction (None without it)."""
        c, tex, far = self.ctx, self.texture, self.far

        def compute() -> tuple[np.ndarray, np.ndarray | None]:
            ideal_full = ideal_image(c, tex, far, c.light(tex, far, e, t))
            lit = lit_fraction(c, tex, far, e, t)
            return to_luv(c, ideal_full), (None if lit is None else to_luv(c, ideal_full * lit[..., None]))

        return self._get(("ideal", e, t), compute)


def image_errors(ctx: Context, key: tuple) -> list[dict[str, Any]]:
    """The memoised rows of ``key`` = ``("full_errors", texture, far)`` or ``("pred_errors", texture, near, far)``.

    Not cached yet: read from the run's store where an earlier run stored them (:func:`_errors_key`),
    else computed with every other image-error table of ``(texture, far)`` that the run's experiments
    need (:func:`image_error_keys`), image by image, so that each far test image, CPS rendering and
    ideal image is read and converted to L*u*v* once.  Each table is computed by its own generator in
    lockstep, and fails (its error memoised) exactly where it would alone.  Computed rows are stored
    when nothing was logged while computing them (a stored table would lose the message).
    """
    if not ctx.cached(key):
        texture, far = key[1], key[-1]
        keys = [k for k in image_error_keys(ctx, texture, far) if not ctx.cached(k) and not ctx.restore(k)]
        if key not in keys and not ctx.cached(key):
            keys.append(key)
        for k in keys:  # registrations log their own notes: before the count of messages below
            if k[0] == "pred_errors":
                try:
                    registration(ctx, texture, k[2], far)
                except (ValueError, io.PbrtexIOError):
                    pass  # memoised: the table's generator meets it
        n0 = len(ctx.messages)
        shared = _Shared(ctx, texture, far)
        gens = {k: (_full_view_rows(ctx, texture, far, shared) if k[0] == "full_errors"
                    else _prediction_rows(ctx, texture, k[2], far, shared)) for k in keys}
        rows: dict[tuple, list[dict[str, Any]]] = {k: [] for k in keys}
        done: list[tuple] = []
        while gens:
            shared.clear()
            for k, g in list(gens.items()):
                try:
                    rows[k] += next(g)
                except StopIteration:
                    del gens[k]
                    ctx.put(k, rows[k])
                    done.append(k)
                except (ValueError, io.PbrtexIOError) as exc:
                    del gens[k]
                    ctx.put(k, error=exc)
        if len(ctx.messages) == n0:
            for k in done:
                ctx.store_value(k, rows[k])
    return ctx.memo(key, lambda: None)


def _errors_key(ctx: Context, key: tuple) -> str | None:
    """The store key of image-error rows ``key`` (:func:`image_errors`; None: they do not persist).

    What the rows read: the images at ``far`` (and at ``near`` through the prediction), the CPS at
    ``far`` and ``near``, the surface prediction the registration correlates, every prediction
    method that runs (:func:`pbrtex.evaluation.persist.prediction_key`; a method without a key keeps
    the table out of the store), the truth maps at ``far`` (their manifest SHA-256); the config parts
    that select images, lights and comparisons; the code of the comparisons, the L*u*v* conversion and
    the relighting."""
    if key[0] == "full_errors":
        _, t, f = key
        n = None
    else:
        _, t, n, f = key
    parents = [persist.input_key(ctx, t, f), persist.cps_key(ctx, t, f)]
    extra: dict[str, Any] = {"memo": list(key), "white": ctx.white_radiance}
    config: dict[str, Any] = {k: ctx.config.get(k) for k in ("elevation_deg", "naive_tilt_deg")}
    parts: tuple[Any, ...] = (__name__, "pbrtex.evaluation.prediction.common", "pbrtex.metrics", "pbrtex.relight",
                              "pbrtex.colourspace")
    inputs: dict[str, str] = {}
    if n is not None:
        names = methods.available(ctx, [t])
        parents += [persist.cps_key(ctx, t, n), ctx.stage_key(("surface", t, n, f))]
        parents += [persist.prediction_key(ctx, m, t, n, f) for m in names]
        config.update({k: ctx.config.get(k) for k in ("registration", "registration_window", "register", "predict")})
        extra["methods"] = names
        parts += ("pbrtex.evaluation.prediction.registration", "pbrtex.register", "pbrtex.evaluation.methods")
        truth = persist.truth_files(ctx, t, f)
        if truth is None:
            return None
        inputs = truth
    if any(p is None for p in parents):
        return None
    return _cache.stage_key("image_errors", inputs=inputs, config=config,
                            code=persist.code(*parts, packages=("numpy", "scipy")), extra=extra, parents=parents)


register_persisted("full_errors", _errors_key)
register_persisted("pred_errors", _errors_key)


#: The image-error tables of each experiment: ``(near, far)``, ``near`` None for the full view.
_IMAGE_ERROR_TABLES = {"6.3.1": ((None, "B"),), "6.3.2": ((None, "B"), ("A", "B")),
                       "6.3.4": ((None, "C"), ("A", "C"), ("B", "C"))}


def image_error_keys(ctx: Context, texture: str, far: str | None = None) -> list[tuple]:
    """Memo keys of the image-error tables of ``texture`` (at ``far``) that the run's
    experiments need, in experiment order."""
    out: list[tuple] = []
    for eid in ctx.experiments:
        if eid not in _IMAGE_ERROR_TABLES or ctx.missing(texture, EXPERIMENTS[eid].requires):
            continue
        for n, f in _IMAGE_ERROR_TABLES[eid]:
            k = ("full_errors", texture, f) if n is None else ("pred_errors", texture, n, f)
            if (far is None or f == far) and k not in out:
                out.append(k)
    return out


def render_requests(ctx: Context, texture: str) -> list[tuple[str, str, str, list[np.ndarray], bool]]:
    """What the image-error tables of ``texture`` will ask the batched prediction methods for
    (:func:`pbrtex.evaluation.rendered.register_requests`): per prediction table ``(near, far)`` and
    method, ``(method, near, far, lights, shape)`` with the far test lights in test order and, where the
    method predicts a shape (:func:`_batch`), the far photometric lights after them."""
    names = [m for m in methods.available(ctx, [texture]) if methods.batch(m)]
    out: list[tuple[str, str, str, list[np.ndarray], bool]] = []
    for k in image_error_keys(ctx, texture):
        if k[0] != "pred_errors":
            continue
        near, far = k[2], k[3]
        tests = [ctx.light(texture, far, e, t) for e, t in ctx.images(texture, far, "test")]
        for m in names:
            shape = methods.entry(m).has_shape
            out.append((m, near, far, tests + (list(ctx.photometric_lights(texture, far)) if shape else []), shape))
    return out


def prepare_image_errors(ctx: Context, texture: str) -> None:
    """Texture stage of 6.3.1, 6.3.2, 6.3.4: every image-error table they need, per far distance."""
    for k in image_error_keys(ctx, texture):
        try:
            image_errors(ctx, k)
        except (ValueError, io.PbrtexIOError):
            pass  # memoised: the experiment leaves the texture out with this message



def table_6_1_rows(ctx: Context) -> list[tuple[str, str]]:
    """(approach, region) of each row of Table 6.1: the same-distance row over the full far view, each
    selected prediction method over the registered region of the far view that its near view covers."""
    return [("tB vs BB", "full")] + [(f"tB vs {methods.entry(m).stem}AB", "A view") for m in methods.selected(ctx)]


def _label_6_4(m: str) -> str:
    """Method ``m``'s stem in Table 6.4's split and detail (its ``table_6_4`` label, else its stem)."""
    e = methods.entry(m)
    label = e.stem_in("table_6_4")
    return e.stem if label is None else label


def table_6_4_rows(ctx: Context) -> list[tuple[str, str]]:
    """(approach, region) of each row of Table 6.4: ``tC vs CC`` over the full view, then per method with
    Table 6.4 rows its predictions from A and from B (the thesis' direct prediction: ``tC vs AC``)."""
    return [("tC vs CC", "full")] + [(f"tC vs {methods.entry(m).stem_in('table_6_4')}{n}C", f"{n} view")
                                     for m in methods.selected(ctx) if methods.entry(m).stem_in("table_6_4") is not None
                                     for n in ("A", "B")]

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


def _run_6_3_1(ctx: Context) -> Result:
    ts, vals, skipped = over_textures(ctx, "6.3.1", ctx.textures_for(EXP_6_3_1.requires),
                                       "6.3.1 photometric stereo", lambda t: full_view_errors(ctx, t, "B"))
    rows: list[dict[str, Any]] = [r for v in vals for r in v]
    cap = (_IMAGE_CAPTION.format(w=ctx.white_radiance) +
           " tB vs BB: test images at B against B's CPS relit for the test light, full view (thesis 6.3.1).")
    res = Result(skipped=skipped, tables=[
        _image_table("table_6_1", rows, table_6_1_rows(ctx)[:1], cap),
        _detail_table("table_6_1_detail", rows, "Per test image: " + cap +
                      " The naive row compares each test image with the captured image at the naive tilt."),
    ])
    naive = next((r["comparison"] for r in rows if r["comparison"].startswith("tB vs tB(")), None)
    df = pd.DataFrame(rows, columns=IMAGE_COLUMNS)
    for t in ctx.figure_textures(ts):
        part = df.loc[df["texture"] == t]
        res.figures.append(Figure(f"fig_6_6_{t}", _fig.lazy(_fig.tilt_figure,
            f"{t}: photometric stereo vs naive reference at B", part,
            order=["tB vs BB"] + ([naive] if naive else []))))
    return res


def _split_order(ctx: Context, far: str, near: str, label: Callable[[str], str]) -> list[tuple[str, str]]:
    """Rows of a split table over the ``near`` view: every method's total error, the photometric-stereo part,
    every method's distance-change part, the ideal rows."""
    names = methods.selected(ctx)
    F, region = far, f"{near} view"
    return ([(f"t{F} vs {label(m)}{near}{F}", region) for m in names] + [(f"t{F} vs {F}{F}", region)]
            + [(f"{F}{F} vs {label(m)}{near}{F}", region) for m in names]
            + [(f"t{F} vs ideal{F}", region), (f"t{F} vs ideal{F}×lit", region), (f"ideal{F} vs {F}{F}", region)])


def _figure_methods(ctx: Context, table: str | None = None) -> list[str]:
    """The selected methods drawn in the tilt figures (with ``table``: those with rows in it)."""
    return [m for m in methods.selected(ctx) if methods.entry(m).figures
            and (table is None or methods.entry(m).stem_in(table) is not None)]


def _run_6_3_2(ctx: Context) -> Result:
    ts, vals, skipped = over_textures(
        ctx, "6.3.2", ctx.textures_for(EXP_6_3_2.requires), "6.3.2 image prediction A->B",
        lambda t: (full_view_errors(ctx, t, "B"), prediction_errors(ctx, t, "A", "B")))
    full = [r for v in vals for r in v[0]]
    region = [r for v in vals for r in v[1]]
    w = ctx.white_radiance
    cap = (_IMAGE_CAPTION.format(w=w) + " tB vs BB over the full B view; predictions imaAB (direct) and surAB "
           "(via the surface) from A's CPS over the registered part of the B view seen from A (thesis 6.3.1–6.3.2)"
           + methods.caption(ctx))
    split_order = _split_order(ctx, "B", "A", lambda m: methods.entry(m).stem)
    split_cap = (_IMAGE_CAPTION.format(w=w) + " All rows over the same registered region (the A view). "
                 "Total error tB vs imaAB/surAB; photometric-stereo part tB vs BB; distance-change part "
                 "BB vs imaAB/surAB (prediction against what CPS at B itself gives). With ground truth: "
                 + ideal_caption(ctx, ts, "B") + " tB vs idealB×lit multiplies idealB by the true lit fraction "
                 "(cast shadows put back); idealB vs BB compares the CPS rendering with the ideal one. "
                 "Mean squares of ΔE are not additive: the parts bound, not sum to, the total.")
    tables = [
        _image_table("table_6_1", full + region, table_6_1_rows(ctx), cap),
        _detail_table("table_6_1_detail", full + region, "Per test image and comparison: " + cap),
        _split_table("table_6_1_split", region, split_order, split_cap),
        registration_table(ctx, pairs_for(ctx, ts, [("A", "B")])),
    ]
    res = Result(tables=tables, skipped=skipped)
    df = pd.DataFrame(full + region, columns=IMAGE_COLUMNS)
    naive = next((r["comparison"] for r in full if r["comparison"].startswith("tB vs tB(")), None)
    figs = ctx.figure_textures(ts)
    drawn = [f"tB vs {methods.entry(m).stem}AB" for m in _figure_methods(ctx)]
    for t in figs:
        part = df.loc[(df["texture"] == t) & ((df["region"] == "full") | df["comparison"].isin(drawn))]
        res.figures.append(Figure(f"fig_6_7_{t}", _fig.lazy(_fig.tilt_figure,
            f"{t}: accuracy of image prediction A→B", part,
            order=["tB vs BB", *drawn] + ([naive] if naive else []))))
    if figs:
        sheet = {}
        tilt_label = ""
        for t in figs:
            e, tilt = figure_tilt(ctx, t, "B")
            L = ctx.light(t, "B", e, tilt) if has_image(ctx, t, "B", e, tilt) else light_from_angles(e, tilt)
            sheet[t] = predict.direct(ctx.cps(t, "A"), L, ctx.ratio(t, "A", "B"), **ctx.config["predict"])
            tilt_label = f"tilt {tilt:g}°"
        res.figures.append(Figure("fig_6_13", _fig.lazy(_fig.contact_sheet, 
            sheet, f"Predicted images imaAB ({tilt_label}); flagged pixels white", white_radiance=w)))
    return res


def _run_6_3_4(ctx: Context) -> Result:
    ts, vals, skipped = over_textures(
        ctx, "6.3.4", ctx.textures_for(EXP_6_3_4.requires), "6.3.4 image prediction A,B->C",
        lambda t: (full_view_errors(ctx, t, "C"), prediction_errors(ctx, t, "A", "C") + prediction_errors(ctx, t, "B", "C")))
    full = [r for v in vals for r in v[0]]
    region = [r for v in vals for r in v[1]]
    # the thesis' names in Table 6.4 (labels "table_6_4"): its direct predictions are AC, BC
    rename = {}
    for m in methods.selected(ctx):
        stem, label = methods.entry(m).stem, _label_6_4(m)
        if label != stem:
            for n in ("A", "B"):
                rename.update({f"tC vs {stem}{n}C": f"tC vs {label}{n}C", f"CC vs {stem}{n}C": f"CC vs {label}{n}C"})
    region = [{**r, "comparison": rename.get(r["comparison"], r["comparison"])} for r in region]
    w = ctx.white_radiance
    cap = (_IMAGE_CAPTION.format(w=w) + " tC vs CC over the full C view; AC, BC: direct predictions from A's and "
           "B's CPS, each over the registered part of the C view it covers (thesis 6.3.4)" + methods.caption(ctx))
    split_order = [row for n in ("A", "B") for row in _split_order(ctx, "C", n, _label_6_4)]
    split_cap = (_IMAGE_CAPTION.format(w=w) + " Each row over the region its prediction covers (A view or B view). "
                 "Photometric-stereo part tC vs CC, distance-change part CC vs AC / BC; with ground truth the local "
                 "model (tC vs idealC, with cast shadows put back: tC vs idealC×lit) and the CPS rendering against the ideal one "
                 "(idealC vs CC). " + ideal_caption(ctx, ts, "C") + " Not additive.")
    res = Result(skipped=skipped, tables=[
        _image_table("table_6_4", full + region, table_6_4_rows(ctx), cap),
        _detail_table("table_6_4_detail", full + region, "Per test image and comparison: " + cap),
        _split_table("table_6_4_split", region, split_order, split_cap),
        registration_table(ctx, pairs_for(ctx, ts, [("A", "C"), ("B", "C")])),
    ])
    df = pd.DataFrame(full + region, columns=IMAGE_COLUMNS)
    drawn = [f"tC vs {_label_6_4(m)}{n}C" for m in _figure_methods(ctx, "table_6_4") for n in ("A", "B")]
    for t in ctx.figure_textures(ts):
        part = df.loc[(df["texture"] == t) & ((df["region"] == "full") | df["comparison"].isin(drawn))]
        res.figures.append(Figure(f"fig_tilt_C_{t}", _fig.lazy(_fig.tilt_figure,
            f"{t}: accuracy of image prediction A→C, B→C", part,
            order=["tC vs CC", *drawn])))
    return res


EXP_6_3_1 = Experiment("6.3.1", "Accuracy of photometric stereo (tB vs BB)", frozenset({"B"}), _run_6_3_1,
                       "Table 6.1 row 1, Fig. 6.6", stages=(("cps", prepare_image_errors),))
EXP_6_3_2 = Experiment("6.3.2", "Accuracy of image prediction when the distance changes (imaAB, surAB vs tB)",
                       frozenset({"A", "B"}), _run_6_3_2, "Table 6.1, Fig. 6.7, 6.13, error split",
                       stages=(("cps", prepare_image_errors),), shared=methods.decide)
EXP_6_3_4 = Experiment("6.3.4", "Accuracy of image prediction from different distances (AC, BC vs tC)",
                       frozenset({"A", "B", "C"}), _run_6_3_4, "Table 6.4",
                       stages=(("cps", prepare_image_errors),), shared=methods.decide)
