"""Which intermediates of an evaluation run persist across runs, and their keys (docs/DESIGN.md §15).

:meth:`Context.memo <pbrtex.evaluation.context.Context.memo>` reads and writes the memo kinds
registered here (:func:`~pbrtex.evaluation.context.register_persisted`) in the run's store
(:attr:`Context.store <pbrtex.evaluation.context.Context.store>`, :mod:`pbrtex.cache`).  A
kind's key (:func:`pbrtex.cache.stage_key`) holds what its value depends on and nothing else:

========================  ==================================================================
kind (memo key)           key: inputs / config / code / extra / parents
========================  ==================================================================
(inputs of ``t``, ``d``)  not an entry: the files of kind ``image``, ``flat`` and ``mask`` at
                          (t, d) with their manifest SHA-256, their whole records (lights,
                          colours, roles, camera), the footprint and camera distance;
                          ``config["flatfield"]``; reading and calibration code
                          (``datasets``, ``io``, ``conventions``, ``calibration``, ``context``;
                          OpenEXR)
``cps`` (t, d)            ``config["cps"]``; ``pbrtex.cps`` and the resolved method's solver;
                          parent: the inputs of (t, d)
``surface`` (t, n, f)     ``config["predict"]``'s ``min_coverage`` and ``method``; the ratio;
                          ``predict``, ``resample``, ``relight``, the registration module;
                          parent: ``cps`` (t, n)
``pred_shape`` (m, t,     built-in methods only: ``config["predict"]`` (and ``config["cps"]``
n, f)                     for a CPS shape); the ratio and the far photometric lights; the
                          method's module, ``evaluation.methods``, ``predict``, ``resample``,
                          ``relight``, ``cps``, ``renderjobs`` (seeds); parent: ``cps`` (t, n)
``rec_features`` (…)      the memo key itself, one entry per feature family (sub-image size,
                          white, elevation, the family and its options — GLCM's hold the
                          levels and distances —, grey, encoding, gamma, grid, seed, source,
                          tilt, cells; nothing of SFS or the classification);
                          the feature code (``features``, ``colourspace``, the recognition's
                          ``images``, ``protocol``, ``runs``, every registered family); per
                          source (:data:`SOURCES`): captured — the inputs of (t, d); relit —
                          ``cps`` (t, d) and ``relight``; direct — ``cps`` (t, n),
                          ``config["predict"]``, the ratio, ``predict``; a source another
                          module registers (the rendered references, :mod:`.rendered`)
========================  ==================================================================

:mod:`.rendered` registers the rendered predictions (``ren_image``), their CPS (``ren_cps``) and
the recovered surfaces (``recovered``); :mod:`.recognition.estimates` the tilt estimates
(``rec_tilt_axis``, ``rec_tilt_sense``); :mod:`.prediction.image_errors` the image-error rows
(``full_errors``, ``pred_errors``, stage ``image_errors``: parents the inputs and CPS at both
distances, the surface prediction and every running method's :func:`prediction_key`; a method
without one keeps its pair's rows out of the store); :mod:`.prediction.registration` the
registrations (``registration``); :mod:`.prediction.truth` the records against the ground truth
(``cps_truth``, ``truth_surface``, stage ``truth_records``; the truth maps' hashes by
:func:`truth_files`); :mod:`.recognition.appendix` appendix A's per-texture features
(``rec_appendix_model``, ``rec_appendix_tests``; sources as ``rec_features``).  The prediction figures' PNGs persist too
(stage ``figure``, :func:`pbrtex.evaluation.figures.png`: keyed by what they show).  A kind not
registered lives for one run, as do tables and classification results: cheap next to their
inputs, or dependent on most of the config.

Code versions (:func:`code`) are computed once per process.  Any edit of a named module
invalidates its entries: safe rather than minimal.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from .. import cache as _cache
from .. import cps as _cps
from .. import registry
from . import methods
from .context import Context, register_persisted

__all__ = ["truth_files", "source_key", "code", "input_key", "cps_key", "cps_solver", "cps_code", "pred_key", "prediction_key",
           "SOURCES",
           "register_source", "READ_CODE", "FEATURE_CODE"]

#: The code every calibrated image passes through (reading, decoding, flat fields, the context).  Not
#: this module: its key functions decide what a key holds, not what a value is, so editing them (or
#: this table) does not invalidate every entry.
READ_CODE = ("pbrtex.datasets", "pbrtex.io", "pbrtex.conventions", "pbrtex.calibration", "pbrtex.evaluation.context")
#: The recognition's feature code (the families' own modules are added from the registry).
FEATURE_CODE = ("pbrtex.features", "pbrtex.colourspace", "pbrtex.evaluation.recognition.images",
                "pbrtex.evaluation.recognition.protocol", "pbrtex.evaluation.recognition.runs")
_CODES: dict[tuple, str] = {}


def code(*parts: Any, packages: Sequence[str] = ("numpy",)) -> str:
    """:func:`pbrtex.cache.code_version` of ``parts`` (modules, their names, functions), once per process."""
    k = (parts, tuple(packages))
    if k not in _CODES:
        _CODES[k] = _cache.code_version(*parts, packages=packages)
    return _CODES[k]


def input_key(ctx: Context, t: str, d: str) -> str | None:
    """The key of the calibrated images of ``t`` at ``d`` (module docstring; not an entry), None when a
    record has no SHA-256 (nothing computed from them persists)."""
    def make() -> str | None:
        recs = [r for r in ctx.dataset.manifest.get("files", []) if r.get("texture") == t
                and r.get("distance") == d and r.get("kind") in ("image", "flat", "mask")]
        if not recs or not all(isinstance(r.get("path"), str) and isinstance(r.get("sha256"), str) for r in recs):
            return None
        return _cache.stage_key(
            "data", inputs={r["path"]: r["sha256"] for r in recs}, config={"flatfield": ctx.config["flatfield"]},
            code=code(*READ_CODE, packages=("numpy", "OpenEXR")),
            extra={"records": sorted(recs, key=lambda r: r["path"]), "footprint": ctx.dataset.footprint(t, d),
                   "camera_distance": ctx.dataset.camera_distance(t, d)})

    return ctx.input_key(("data", t, d), make)


def truth_files(ctx: Context, t: str, d: str) -> dict[str, str] | None:
    """The truth maps of ``t`` at ``d``: path → manifest SHA-256 (the ``inputs`` of a key computed from
    them); None when a record has no SHA-256 (nothing computed from them persists)."""
    out: dict[str, str] = {}
    for r in ctx.dataset.records(t, d):
        if r.get("kind") == "truth":
            if not (isinstance(r.get("path"), str) and isinstance(r.get("sha256"), str)):
                return None
            out[r["path"]] = r["sha256"]
    return out


def cps_solver(ctx: Context, n_lights: int) -> Callable[..., Any]:
    """The solver of the photometric-stereo method ``config["cps"]`` gives for ``n_lights`` lights."""
    return registry.CPS_METHODS.get(_cps.resolve_method(ctx.config["cps"].get("method", "auto"), n_lights)).solve


def cps_code(ctx: Context, n_lights: int) -> str:
    """The code version of :func:`pbrtex.cps.solve` with ``config["cps"]`` for ``n_lights`` lights."""
    return code("pbrtex.cps", "pbrtex.registry", cps_solver(ctx, n_lights), packages=("numpy", "scipy"))


def cps_key(ctx: Context, t: str, d: str) -> str | None:
    """The key of ``ctx.cps(t, d)`` (None: it does not persist)."""
    return ctx.stage_key(("cps", t, d))


def _cps_entry(ctx: Context, key: tuple) -> str | None:
    _, t, d = key
    parent = input_key(ctx, t, d)
    if parent is None:
        return None
    return _cache.stage_key("cps", inputs={}, config={"cps": ctx.config["cps"]},
                            code=cps_code(ctx, len(ctx.images(t, d, "photometric"))), parents=[parent])


def _ratio(ctx: Context, t: str, n: str, f: str) -> float:
    return ctx.ratio(t, n, f) if n != f else 1.0


def _surface(ctx: Context, key: tuple) -> str | None:
    _, t, n, f = key
    parent = cps_key(ctx, t, n)
    if parent is None:
        return None
    opts = {k: v for k, v in ctx.config["predict"].items() if k in ("min_coverage", "method")}
    return _cache.stage_key("surface", inputs={}, config={"predict": opts},
                            code=code("pbrtex.predict", "pbrtex.resample", "pbrtex.relight",
                                      "pbrtex.evaluation.prediction.registration", packages=("numpy", "scipy")),
                            extra={"ratio": ctx.ratio(t, n, f)}, parents=[parent])


def pred_key(ctx: Context, name: str, t: str, n: str, f: str) -> tuple[str, dict[str, Any], tuple] | None:
    """``(parent, config, code parts)`` of what a built-in prediction method's images from ``n`` at ``f``
    depend on (``config["predict"]``, the method's module, the near CPS; the far view follows from the
    near inputs and the ratio), None for a plug-in's method (its dependencies are its own)."""
    e = methods.entry(name)
    parent = cps_key(ctx, t, n)
    if not e.builtin or parent is None:
        return None
    parts = tuple(p for p in (e.predict, e.shape) if p is not None)
    return parent, {"predict": ctx.config["predict"]}, (
        "pbrtex.evaluation.methods", "pbrtex.predict", "pbrtex.resample", "pbrtex.relight", "pbrtex.renderjobs", *parts)


def prediction_key(ctx: Context, name: str, t: str, n: str, f: str) -> str | None:
    """A store key (no entry's) of everything method ``name``'s images from ``n`` at ``f`` depend on
    besides the light: its :attr:`~pbrtex.evaluation.methods.ContextHooks.key`, else for a built-in
    method :func:`pred_key` (with the module of its image hook, if any), else None (a plug-in's
    method: what is computed from its images does not persist)."""
    h = methods.HOOKS.get(name)
    if h is not None and h.key is not None:
        return h.key(ctx, t, n, f)
    base = pred_key(ctx, name, t, n, f)
    if base is None:
        return None
    parent, cfg, parts = base
    if h is not None and h.image is not None:
        parts = (*parts, h.image)
    return ctx.input_key(("prediction", name, t, n, f), lambda: _cache.stage_key(
        "prediction", inputs={}, config=cfg, code=code(*parts, packages=("numpy", "scipy")),
        extra={"method": name, "ratio": _ratio(ctx, t, n, f)}, parents=[parent]))


def _pred_shape(ctx: Context, key: tuple) -> str | None:
    _, name, t, n, f = key
    base = pred_key(ctx, name, t, n, f)
    if base is None:
        return None
    parent, cfg, parts = base
    extra: dict[str, Any] = {"method": name, "ratio": _ratio(ctx, t, n, f)}
    if methods.entry(name).cps_shape:
        lights = ctx.photometric_lights(t, f)
        cfg = {**cfg, "cps": ctx.config["cps"]}
        extra["lights"] = lights
        parts = (*parts, "pbrtex.cps", cps_solver(ctx, len(lights)))
    return _cache.stage_key("pred_shape", inputs={}, config=cfg, code=code(*parts, packages=("numpy", "scipy")),
                            extra=extra, parents=[parent])


# ----------------------------------------------------------------------------- recognition features

#: Recognition image source tag -> ``(ctx, source) -> (parents, config, code) or None``: what an image of
#: that source (:func:`pbrtex.evaluation.recognition.images.load_image`) depends on.
SOURCES: dict[str, Callable[[Context, tuple], tuple[list[str], Any, str] | None]] = {}


def register_source(tag: str, key: Callable[[Context, tuple], tuple[list[str], Any, str] | None]) -> None:
    """Let the recognition features of images of source ``tag`` persist (:data:`SOURCES`)."""
    SOURCES[tag] = key


def source_key(ctx: Context, src: tuple) -> tuple[list[str], Any, str] | None:
    """``(parents, config, code version)`` of an image source (:data:`SOURCES`), None for a source no
    module registered (a plug-in's method) or whose dependencies do not persist."""
    return SOURCES[src[0]](ctx, src) if src and src[0] in SOURCES else None


def _parents(*keys: str | None) -> list[str] | None:
    return None if any(k is None for k in keys) else list(keys)  # type: ignore[arg-type]


def _captured(ctx: Context, src: tuple) -> tuple[list[str], Any, str] | None:
    p = _parents(input_key(ctx, src[1], src[2]))
    return None if p is None else (p, None, code("pbrtex.evaluation.recognition.images"))


def _relit(ctx: Context, src: tuple) -> tuple[list[str], Any, str] | None:
    p = _parents(cps_key(ctx, src[1], src[2]))
    return None if p is None else (p, None, code("pbrtex.relight"))


def _direct(ctx: Context, src: tuple) -> tuple[list[str], Any, str] | None:
    _, t, n, f = src
    p = _parents(cps_key(ctx, t, n))
    return None if p is None else (p, {"predict": ctx.config["predict"], "ratio": ctx.ratio(t, n, f)},
                                   code("pbrtex.predict", "pbrtex.resample", "pbrtex.relight", packages=("numpy", "scipy")))


register_source("captured", _captured)
register_source("relit", _relit)
register_source("direct", _direct)


def _features(ctx: Context, key: tuple) -> str | None:
    found_src = [x for x in key[1:] if isinstance(x, tuple) and len(x) >= 3 and isinstance(x[0], str)
                 and x[0] in SOURCES]
    if len(found_src) != 1:
        return None  # no source this module knows (a plug-in's method), or an ambiguous key
    src = found_src[0]
    found = source_key(ctx, src)
    if found is None:
        return None
    parents, cfg, version = found
    fams = [e.compute for _, e in registry.FEATURE_FAMILIES.items()]
    return _cache.stage_key("rec_features", inputs={}, config=cfg,
                            code=code(*FEATURE_CODE, *fams, packages=("numpy", "scipy")),
                            extra={"memo": list(key[1:]), "source": version}, parents=parents)


register_persisted("cps", _cps_entry)
register_persisted("surface", _surface)
register_persisted("pred_shape", _pred_shape)
register_persisted("rec_features", _features)
