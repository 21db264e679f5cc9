"""Rendered predictions in the evaluation: the scene cache, seeds, availability — the
:class:`~pbrtex.evaluation.methods.ContextHooks` of the registered prediction ``"ren"``
(:mod:`pbrtex.predict`), through which every table computes it.

A *rendered prediction* ("renAB") renders the surface recovered from the near
CPS result with the far camera (:func:`pbrtex.predict.rendered_predictor`,
docs/DESIGN.md §5), so that cast shadows and parallax come from Mitsuba.  The
prediction experiments add ``t{F} vs ren{N}{F}`` rows and the shape of the
rendered predictions (``ren{N}{F}``: CPS applied to them at the far
photometric lights); the recognition experiments add the case ``render``
(references rendered instead of predicted: columns ``render_texture``,
``render_illuminant``); appendix A adds tables with a rendered model.

Options (``config["render_prediction"]``; ``true`` / ``false`` stand for
``{"enabled": ...}``): :data:`RENDER_OPTIONS` (declared with the other config keys in
:mod:`pbrtex.evaluation.config`, re-exported here).  ``config["predict"]``'s
``min_coverage`` and ``psf`` apply as for the direct prediction.

Availability.  The rows need Mitsuba (a usable variant,
:func:`pbrtex.render.resolve_variant`) and the camera geometry of the data:
per distance the pixel footprint (world units) and the camera distance in
the same units; the camera model is the records' ``camera`` (an imported
database records none: orthographic, as its distances need not be absolute).
When either is missing the rows are left out with one message
(:func:`unavailable`).

Cost.  Building a scene (heights, mesh, Mitsuba load) takes a few seconds at
408² pixels and is done once per (texture, near, far) while consecutive
predictions use it (:func:`predictor` keeps the last one); every image is
rendered with a seed derived from texture, distances and light
(:func:`seed`), so a prediction rendered twice is the same bitwise.

Across runs (docs/DESIGN.md §15).  The rendered predictions (``ren_image``, read back without
keeping them in the run's memo: :meth:`~pbrtex.evaluation.context.Context.recall`), their CPS
(``ren_cps``), the recovered surfaces (``recovered``) and the features of rendered references
persist in the run's store, keyed by the near CPS, the rendering options that reach the image
(all but ``enabled``, ``cache``, ``jobs`` and ``reference_fill``; the options of ``spp = "auto"`` only with it), ``predict``'s ``min_coverage`` and
``psf``, the ratio, the white radiance, the Mitsuba variant resolved, the light and seed, the
rendering code and the versions of Mitsuba and Dr.Jit (:func:`render_key`).

Texture jobs and render jobs (docs/DESIGN.md §14).  The client decides whether the run renders
(:func:`decide`, an ``Experiment.shared``) and every job follows it.  With ``jobs = "split"``
(default) the client first plans render jobs (:func:`plan`): what the texture stages declared they
will ask (:data:`REQUESTS`; the image errors' far test lights and the shape's photometric lights,
:func:`pbrtex.evaluation.prediction.image_errors.render_requests`; the recognition's rendered references,
:func:`pbrtex.evaluation.recognition.protocol.reference_requests` and
:func:`pbrtex.evaluation.recognition.appendix.model_requests`), one job per (texture, near, far)
less the images the store holds (a cache hit is no job); they run on the executor before the
texture jobs (:func:`pbrtex.evaluation.runner.render_stages`), and the texture jobs read their
images from the store or, without one, from the entries the render jobs returned.  A request no
stage declared is rendered where it is asked, as with
``jobs = "texture"``, where each texture job renders its own images.  Every image is seeded per
image, so the bits are the same wherever it is rendered.

Samples per pixel.  ``spp`` is a fixed count (16 by default) or ``"auto"``: per (texture, near, far)
the count whose Monte Carlo noise RMS is at most ``noise_fraction`` of the RMS image error it sits
in, from pilot renders at two spp levels (:func:`auto_spp`, :func:`mc_noise_ms`,
:func:`noise_exponent`, :func:`spp_for_noise`).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from typing import Any, Callable, Iterable

from .. import cache as _cache
from .. import cps as _cps
from .. import predict, registry, render
from ..conventions import finite_pixels
from ..io import PbrtexIOError
from ..renderjobs import stable_seed
from . import methods, persist
from .config import RENDER_DEFAULTS, RENDER_OPTIONS, render_options
from .context import Context, register_persisted
from .prediction import image_errors

__all__ = ["RENDER_OPTIONS", "RENDER_DEFAULTS", "render_options", "unavailable", "log_unavailable", "decide",
           "near_view", "predictor", "seed", "rendered_image", "reference_image", "rendered_cps", "describe", "HOOKS",
           "render_key", "RENDER_CODE", "RENDER_PACKAGES", "image_key", "Planned", "REQUESTS",
           "register_requests", "stored", "plan", "run_planned", "mc_variance", "mc_noise_ms", "spp_for_noise", "noise_exponent",
           "auto_spp", "NAME"]


def unavailable(ctx: Context, textures: list[str] | None = None) -> str | None:
    """Why the rendered predictions are left out of this run (None: they are not).

    Checked once per run (cached): the option ``enabled``, a usable Mitsuba
    variant, and a pixel footprint for every distance of the textures.
    """
    def compute() -> str | None:
        opts = render_options(ctx.config)
        if not opts["enabled"]:
            return "rendered predictions disabled (config render_prediction.enabled = false)"
        try:
            import mitsuba  # noqa: F401

            render.resolve_variant(opts["variant"])
        except (ImportError, ValueError, RuntimeError) as exc:
            return f"rendered predictions left out: Mitsuba is not usable ({str(exc).splitlines()[0]})"
        return None

    why = ctx.memo(("ren_unavailable",), compute)
    if why is None:
        for t in textures or []:
            for d in ctx.labels(t):
                if ctx.dataset.footprint(t, d) is None:
                    return (f"rendered predictions left out: {t}/{d} has no pixel footprint (world units) in the "
                            "dataset, so the recovered heights have no scale")
    return why


def log_unavailable(ctx: Context, textures: list[str] | None = None) -> bool:
    """True if the rendered predictions run; else logs why (once per run and reason,
    :meth:`~pbrtex.evaluation.context.Context.note_once`) and returns False."""
    why = unavailable(ctx, textures)
    if why is None:
        return True
    ctx.note_once(methods.unavailable_key("ren", why), why)  # the same note as the tables' (methods.available)
    return False


def decide(ctx: Context) -> None:
    """Decide in the client whether this run renders (:func:`unavailable`'s per-run part), before
    the texture jobs (``Experiment.shared``): every job then follows the client's verdict rather
    than its own worker's, so that no texture has rendered rows another lacks."""
    unavailable(ctx)


def near_view(ctx: Context, texture: str, d: str) -> render.View:
    """The camera of a texture at distance ``d`` (:func:`pbrtex.evaluation.methods.near_view`)."""
    return methods.near_view(ctx, texture, d)


def predictor(ctx: Context, texture: str, near: str, far: str) -> predict.RenderedPredictor:
    """The rendered predictor of ``near``'s CPS at ``far`` (cached: the last ``cache`` scenes)."""
    opts = render_options(ctx.config)
    lru: OrderedDict = ctx.memo(("ren_lru",), OrderedDict)
    key = (texture, near, far)
    if key in lru:
        lru.move_to_end(key)
        return lru[key]
    spp = opts["spp"] if opts["spp"] != "auto" else auto_spp(ctx, texture, near, far)
    pr = _build(ctx, texture, near, far, spp)
    while len(lru) >= opts["cache"]:
        lru.popitem(last=False)
    lru[key] = pr
    return pr


def _build(ctx: Context, texture: str, near: str, far: str, spp: int) -> predict.RenderedPredictor:
    opts = render_options(ctx.config)
    popts = ctx.config["predict"]
    res = ctx.cps(texture, near)
    view = near_view(ctx, texture, near)
    ratio = ctx.ratio(texture, near, far) if near != far else 1.0
    recover = registry.SURFACE_METHODS.get(opts["height_method"]).fn
    recovered = ctx.memo(("recovered", texture, near, opts["height_method"]), lambda: recover(res, view.footprint))
    pr = predict.rendered_predictor(
        res, ratio, view, recovered=recovered, detrend=opts["detrend"], mesh=opts["mesh"], subdivision=opts["subdivision"],
        spp=int(spp), sampler=opts["sampler"], integrator=opts["integrator"], max_depth=opts["max_depth"],
        irradiance=float(np.pi * ctx.white_radiance), min_coverage=float(popts.get("min_coverage", 0.5)),
        border=opts["border"], psf=popts.get("psf"), variant=opts["variant"])
    pr.scene.keep_hits = opts["camera_samples"] == "shared"
    return pr


def seed(ctx: Context, texture: str, near: str, far: str, light: np.ndarray) -> int:
    """Monte Carlo seed of one rendered prediction: stable in texture and distances, and in the light with
    ``camera_samples = "per_light"`` (with ``"shared"`` every light's takes the same camera samples)."""
    o = render_options(ctx.config)
    if o["camera_samples"] == "shared":
        return stable_seed(o["seed"], texture, near, far, "rendered prediction camera")
    return stable_seed(o["seed"], texture, near, far, *[f"{float(x):.9f}" for x in np.asarray(light, np.float64)],
                       "rendered prediction")


def image_key(texture: str, near: str, far: str, light: Any) -> tuple:
    """The memo key of one rendered prediction (``("ren_image", texture, near, far, light)``)."""
    return ("ren_image", texture, near, far, tuple(float(x) for x in np.asarray(light, np.float64)))


def _never() -> Any:
    raise AssertionError("memoised")


def rendered_image(ctx: Context, texture: str, near: str, far: str, light: np.ndarray) -> np.ndarray:
    """The rendered prediction of ``near``'s CPS at ``far`` for one light (NaN: not predictable; read
    from the run's store if an earlier run rendered it)."""
    key = image_key(texture, near, far, light)
    if ctx.cached(key):  # shipped by a render job (runner.render_stages)
        return ctx.memo(key, _never)
    return ctx.recall(key, lambda: predictor(ctx, texture, near, far).predict(light, seed(ctx, texture, near, far,
                                                                                        light)))


def reference_image(ctx: Context, texture: str, near: str, far: str, light: np.ndarray) -> np.ndarray:
    """A rendered recognition reference: :func:`rendered_image`, its unsupported pixels filled from
    :func:`pbrtex.predict.direct` with ``reference_fill = "direct"`` (default).

    The unsupported pixels are the border of the frame (the shadow strip, the perspective edge); a
    co-occurrence offset as long as the sub-image (small rigs: distances up to the sub-image size
    minus 1) has its only pixel pairs there, so leaving them NaN can empty a matrix.  The direct
    prediction is NaN where it too has too little coverage, so the filled image is as complete as
    the direct one.
    """
    img = rendered_image(ctx, texture, near, far, light)
    if render_options(ctx.config)["reference_fill"] == "direct":
        gap = ~finite_pixels(img)
        if gap.any():
            k = ctx.ratio(texture, near, far) if near != far else 1.0
            direct = predict.direct(ctx.cps(texture, near), light, k, **ctx.config["predict"])
            img = np.where(gap[..., None], direct, img)
    return img


def rendered_cps(ctx: Context, texture: str, near: str, far: str) -> _cps.CPSResult:
    """CPS of the rendered predictions at the far photometric lights ("ren" shape; cached)."""
    def compute() -> _cps.CPSResult:
        lights = ctx.photometric_lights(texture, far)
        imgs = np.stack([rendered_image(ctx, texture, near, far, L) for L in lights])
        good = np.isfinite(imgs).all(axis=(0, 3))
        return _cps.solve(np.where(good[None, ..., None], imgs, 0.0), lights, mask=good, **ctx.config["cps"])

    return ctx.memo(("ren_cps", texture, near, far), compute)


#: The code a rendered prediction passes through, and the packages that reach its numbers.
RENDER_CODE = ("pbrtex.render", "pbrtex.geometry", "pbrtex.predict", "pbrtex.surface", "pbrtex.resample", "pbrtex.relight",
               "pbrtex.renderjobs", "pbrtex.evaluation.methods", "pbrtex.evaluation.rendered")
RENDER_PACKAGES = ("numpy", "scipy", "mitsuba", "drjit")


#: Rendering options that do not reach an image; those that reach it only with ``spp = "auto"``.
_NOT_IN_IMAGE = ("enabled", "cache", "reference_fill", "jobs")
_AUTO_SPP = ("noise_fraction", "pilot_spp", "max_spp")


def render_key(ctx: Context, texture: str, near: str, far: str) -> str | None:
    """What every rendered prediction of ``(texture, near, far)`` depends on besides its light (a store
    key that is no entry's: module docstring), None when the near CPS does not persist."""
    def make() -> str | None:
        parent = persist.cps_key(ctx, texture, near)
        if parent is None:
            return None
        opts = {k: v for k, v in render_options(ctx.config).items() if k not in _NOT_IN_IMAGE}
        if opts["spp"] != "auto":
            opts = {k: v for k, v in opts.items() if k not in _AUTO_SPP}
        popts = ctx.config["predict"]
        return _cache.stage_key(
            "ren", inputs={}, config={"render_prediction": opts,
                                      "predict": {k: popts.get(k) for k in ("min_coverage", "psf")}},
            code=persist.code(*_render_code(ctx), packages=RENDER_PACKAGES),
            extra={"ratio": ctx.ratio(texture, near, far) if near != far else 1.0, "white": ctx.white_radiance,
                   "variant": render.resolve_variant(opts["variant"])}, parents=[parent])

    return ctx.input_key(("ren", texture, near, far), make)


def _image_key(ctx: Context, key: tuple) -> str | None:
    _, t, n, f, light = key
    base = render_key(ctx, t, n, f)
    return None if base is None else _cache.stage_key(
        "ren_image", inputs={}, config=None, code=persist.code(*_render_code(ctx), packages=RENDER_PACKAGES),
        extra={"light": list(light), "seed": seed(ctx, t, n, f, np.asarray(light))}, parents=[base])


def _cps_key(ctx: Context, key: tuple) -> str | None:
    _, t, n, f = key
    base = render_key(ctx, t, n, f)
    lights = ctx.photometric_lights(t, f)
    return None if base is None else _cache.stage_key(
        "ren_cps", inputs={}, config={"cps": ctx.config["cps"]},
        code=persist.code("pbrtex.evaluation.rendered", "pbrtex.cps", persist.cps_solver(ctx, len(lights)),
                          packages=("numpy", "scipy")),
        extra={"lights": lights}, parents=[base])


def _recovered_key(ctx: Context, key: tuple) -> str | None:
    _, t, n, method = key
    parent = persist.cps_key(ctx, t, n)
    return None if parent is None else _cache.stage_key(
        "recovered", inputs={}, config={"height_method": method},
        code=persist.code(*_surface_code(method), packages=("numpy", "scipy")),
        extra={"footprint": ctx.dataset.footprint(t, n)}, parents=[parent])


def _surface_code(method: str) -> tuple[str, ...]:
    """The modules whose source reaches a surface recovery's result (its entry's ``code``, else the
    module of its function)."""
    e = registry.SURFACE_METHODS.get(method)
    return e.code or (e.fn.__module__,)


def _render_code(ctx: Context) -> tuple[str, ...]:
    """:data:`RENDER_CODE` and the modules of the run's surface recovery not already in it."""
    return RENDER_CODE + tuple(m for m in _surface_code(render_options(ctx.config)["height_method"])
                               if m not in RENDER_CODE)


def _reference_source(ctx: Context, src: tuple) -> tuple[list[str], Any, str] | None:
    _, t, n, f = src
    base = render_key(ctx, t, n, f)
    return None if base is None else (
        [base], {"reference_fill": render_options(ctx.config)["reference_fill"], "predict": ctx.config["predict"],
                 "ratio": ctx.ratio(t, n, f) if n != f else 1.0},
        persist.code(*_render_code(ctx), packages=RENDER_PACKAGES))


register_persisted("ren_image", _image_key)
register_persisted("ren_cps", _cps_key)
register_persisted("recovered", _recovered_key)


# ----------------------------------------------------------------------------- render jobs

@dataclass(frozen=True)
class Planned:
    """One render job (:func:`pbrtex.evaluation.runner.render_job`): the images of ``(texture, near,
    far)`` for ``lights`` not stored yet, and with ``shape`` the rendered CPS."""

    texture: str
    near: str
    far: str
    lights: tuple[tuple[float, float, float], ...]
    shape: bool


#: ``provider(ctx, texture) -> [(method, near, far, lights, shape), ...]``: what a texture stage will ask
#: the prediction methods for (:func:`register_requests`; the image errors' is registered below).
REQUESTS: list[Callable[[Context, str], Iterable[tuple[str, str, str, Any, bool]]]] = []


def register_requests(provider: Callable[[Context, str], Iterable[tuple[str, str, str, Any, bool]]]) -> None:
    """Let the rendered predictions a texture stage asks for be rendered in render jobs of their own
    (:func:`plan`).  A request left undeclared is rendered where it is asked, with the same bits."""
    if provider not in REQUESTS:
        REQUESTS.append(provider)


def stored(ctx: Context, key: tuple) -> bool:
    """Whether the run's store holds memo ``key`` (an entry file exists; read or checked nowhere else)."""
    skey = ctx.stage_key(key)
    return skey is not None and ctx.store.enabled and ctx.store.path(skey).exists()


def plan(ctx: Context, textures: Iterable[str]) -> list[Planned]:
    """The render jobs of a run: per texture (in order) and ``(near, far)`` (in the order first
    requested, :data:`REQUESTS`), the lights asked for (first-asked order, no repeats) less those the
    store holds; a pair with nothing left is no job (a cache hit).  Empty when the run does not
    render (:func:`unavailable`).  A texture whose requests meet bad data is left to its texture job."""
    if unavailable(ctx) is not None:
        return []
    out: list[Planned] = []
    for t in textures:
        try:
            if unavailable(ctx, [t]) is not None:
                continue
            pairs: dict[tuple[str, str], tuple[dict[tuple, None], list[bool]]] = {}
            for provider in REQUESTS:
                for method, n, f, lights, shape in provider(ctx, t):
                    if method != NAME:
                        continue
                    got = pairs.setdefault((n, f), ({}, [False]))
                    for L in lights:
                        got[0].setdefault(image_key(t, n, f, L)[-1], None)
                    got[1][0] = got[1][0] or bool(shape)
            for (n, f), (lights, shape) in pairs.items():
                todo = tuple(L for L in lights if not stored(ctx, image_key(t, n, f, L)))
                need_shape = shape[0] and not stored(ctx, ("ren_cps", t, n, f))
                if todo or need_shape:
                    out.append(Planned(t, n, f, todo, need_shape))  # type: ignore[arg-type]
        except (ValueError, PbrtexIOError):
            continue
    return out


def run_planned(ctx: Context, job: Planned) -> None:
    """Render a planned job's images (each stored in the run's store as it is rendered) and its
    rendered CPS into ``ctx``'s memo."""
    for L in job.lights:
        key = image_key(job.texture, job.near, job.far, L)
        ctx.put(key, rendered_image(ctx, job.texture, job.near, job.far, np.asarray(L)))
    if job.shape:
        rendered_cps(ctx, job.texture, job.near, job.far)


# ----------------------------------------------------------------------------- Monte Carlo noise

def mc_variance(samples: np.ndarray) -> np.ndarray:
    """Per-element unbiased variance of ``k >= 2`` independent estimates (along axis 0).

    Parameters
    ----------
    samples : ndarray, shape (k, ...)
        ``k`` independent Monte Carlo estimates of the same quantity (e.g. renders with
        independent seeds).

    Returns
    -------
    ndarray, shape (...)
        ``Σ (x_i - x̄)² / (k - 1)``: the variance of one estimate (NaN where any estimate is NaN).
    """
    a = np.asarray(samples, np.float64)
    if a.ndim < 1 or a.shape[0] < 2:
        raise ValueError(f"samples: need at least 2 independent estimates along axis 0, got shape {a.shape}")
    return a.var(axis=0, ddof=1)


def mc_noise_ms(luv_renders: np.ndarray) -> float:
    """Mean squared ΔE*uv of one render from its expectation, from ``k >= 2`` independent renders.

    Parameters
    ----------
    luv_renders : ndarray, shape (k, H, W, 3)
        The same image rendered with ``k`` independent seeds, in L*u*v*.

    Returns
    -------
    float
        The mean over the pixels finite in every render of ``Σ_c var_c`` (:func:`mc_variance`):
        what the noise adds, in expectation, to a mean squared ΔE*uv image error (NaN: no pixel).
    """
    v = mc_variance(luv_renders)
    if v.ndim < 1 or v.shape[-1] != 3:
        raise ValueError(f"luv_renders: expected shape (k, H, W, 3), got {np.shape(luv_renders)}")
    v = v.sum(axis=-1)
    m = np.isfinite(v)
    return float(v[m].mean()) if m.any() else float("nan")


def spp_for_noise(noise_ms: float, pilot_spp: int, error_ms: float, fraction: float, max_spp: int,
                  exponent: float = 1.0) -> int:
    """Samples per pixel whose Monte Carlo noise RMS is at most ``fraction`` of an image error's RMS.

    With a noise mean square ``noise_ms`` (ΔE*uv², :func:`mc_noise_ms`) measured at ``pilot_spp``
    and a noise variance ∝ spp^-``exponent`` (1: independent samples; stratified samplers reach
    about 1.5 on the shadow edges here, see :func:`noise_exponent`): the least ``s`` with
    ``noise_ms · (pilot_spp / s)^exponent <= fraction² · error_ms``, in ``[1, max_spp]``;
    ``max_spp`` when the error is not positive or not finite.
    """
    if pilot_spp < 1 or max_spp < 1 or not fraction > 0 or not exponent > 0:
        raise ValueError(f"spp_for_noise: pilot_spp {pilot_spp}, max_spp {max_spp} must be >= 1, fraction "
                         f"{fraction} and exponent {exponent} > 0")
    if not (np.isfinite(error_ms) and error_ms > 0 and np.isfinite(noise_ms)):
        return int(max_spp)
    s = int(np.ceil(pilot_spp * (max(noise_ms, 0.0) / (fraction ** 2 * error_ms)) ** (1.0 / exponent) - 1e-9))
    return int(min(max(s, 1), max_spp))


def noise_exponent(noise_low: float, noise_high: float, ratio: float) -> float:
    """The exponent ``a`` of noise variance ∝ spp^-a from the noise mean squares at ``spp`` and
    ``ratio × spp``: ``log(noise_low / noise_high) / log(ratio)``, clipped to [1, 2] (1: independent
    samples, the conservative law; 2: what stratification gives a smooth integrand in 2-D); 1 when
    either is not positive and finite."""
    if not (np.isfinite(noise_low) and np.isfinite(noise_high) and noise_low > 0 and noise_high > 0 and ratio > 1):
        return 1.0
    return float(np.clip(np.log(noise_low / noise_high) / np.log(ratio), 1.0, 2.0))


def auto_spp(ctx: Context, texture: str, near: str, far: str) -> int:
    """``spp = "auto"``: the samples per pixel of ``(texture, near, far)`` from pilots (cached).

    For each of the first two far test lights, two renders with independent seeds at ``pilot_spp``
    and two at ``4 × pilot_spp`` give the noise mean squares (:func:`mc_noise_ms`), hence the decay
    exponent (:func:`noise_exponent`), and the image error ``t{F} vs ren{N}{F}`` the noise sits in
    (the mean of the finer pilots against the registered test image, less that mean's own noise);
    then :func:`spp_for_noise` from the finer pilots with ``noise_fraction`` and ``max_spp``.
    Without test images: ``max_spp``.
    """
    def compute() -> int:
        from .. import metrics
        from .prediction.registration import registration

        o = render_options(ctx.config)
        tests = ctx.images(texture, far, "test")[:2]
        if not tests:
            return int(o["max_spp"])
        reg = registration(ctx, texture, near, far)
        levels = (int(o["pilot_spp"]), 4 * int(o["pilot_spp"]))
        scenes = [_build(ctx, texture, near, far, s) for s in levels]
        noise: list[list[float]] = [[], []]
        err = []
        for e, tilt in tests:
            L = ctx.light(texture, far, e, tilt)
            parts = [f"{float(x):.9f}" for x in L]
            pil = [np.stack([metrics.luv_image(pr.predict(L, stable_seed(o["seed"], texture, near, far, *parts, "pilot",
                                                                         str(s), str(k))), ctx.white_radiance)
                             for k in range(2)]) for pr, s in zip(scenes, levels)]
            nms = [mc_noise_ms(x) for x in pil]
            test = reg.crop(metrics.luv_image(ctx.image(texture, far, e, tilt), ctx.white_radiance))
            d2 = ((test - pil[1].mean(axis=0)) ** 2).sum(axis=-1)
            m = np.isfinite(d2)
            if m.any() and np.all(np.isfinite(nms)):
                noise[0].append(nms[0])
                noise[1].append(nms[1])
                err.append(float(d2[m].mean()) - nms[1] / 2)
        if not err:
            return int(o["max_spp"])
        lo, hi = float(np.mean(noise[0])), float(np.mean(noise[1]))
        return spp_for_noise(hi, levels[1], float(np.mean(err)), o["noise_fraction"], o["max_spp"],
                             noise_exponent(lo, hi, levels[1] / levels[0]))

    return ctx.memo(("ren_spp", texture, near, far), compute)


def describe(ctx: Context) -> str:
    """One line naming the rendered prediction's options (for table notes and captions)."""
    o = render_options(ctx.config)
    return (f"ren: the surface recovered from the near CPS ({o['height_method']} heights, {o['detrend']} trend "
            f"removed) rendered by Mitsuba with "
            f"the far camera ({o['mesh']} mesh, {o['subdivision']}x{o['subdivision']} sub-facets per pixel, "
            f"{o['integrator']} integrator, {o['spp']} spp {o['sampler']}, border {o['border']}, seed {o['seed']})")


def _caption(ctx: Context) -> str:
    return (f"{describe(ctx)}; over the far pixels it predicts (NaN where the near view gives no support, "
            "pbrtex.predict.rendered_predictor)")


def _recognition_note(d: str, far: str) -> str:
    return (f"render: the same protocol as model, references and training images rendered from {d}'s "
            f"recovered surface with the camera at {far} (ren{d}{far})")


def _recognition_caption(ctx: Context, near: str | None) -> str:
    return (" render_texture, render_illuminant: the model-based case with its references and training images "
            "rendered instead of " + ("relit" if near is None else "predicted") + " (" + describe(ctx) + ").")


def _shape(ctx: Context, texture: str, near: str, far: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r = rendered_cps(ctx, texture, near, far)
    return r.p, r.q, r.valid


#: The registered prediction method these hooks compute.
NAME = "ren"

#: How the evaluation computes the registered prediction "ren" (:mod:`pbrtex.predict`) in a run: the
#: scenes kept loaded, the options of ``config["render_prediction"]``, Mitsuba's availability.
HOOKS = methods.register_hooks(NAME, methods.ContextHooks(
    image=rendered_image, shape=_shape, reference=reference_image, unavailable=unavailable, decide=decide,
    caption=_caption, batch=True, source="rendered", where="rendered", recognition_note=_recognition_note,
    recognition_caption=_recognition_caption, title="rendered model", key=render_key))
persist.register_source(HOOKS.source, _reference_source)
register_requests(image_errors.render_requests)
