"""The evaluation config: :data:`DEFAULT_CONFIG` and :func:`make_config`, which checks a config
whole before any work starts.

Keys (``run(config=...)`` overrides them)
    ``cps``: options for :func:`pbrtex.cps.solve` (``method`` and thresholds).
    ``predict``: options for :mod:`pbrtex.predict` (``min_coverage``, ``psf``).
    ``register``: options for :func:`pbrtex.register.find_shift` (``max_shift``,
    ``min_overlap``).  ``registration``: ``"correlate"`` (thesis: masked
    correlation of p and q) or ``"geometry"`` (the offset implied by
    cameras on a common axis and the distance ratio).
    ``registration_window``: search the correlation only within this many
    far pixels of that common-axis offset (default 3; ``None``: every shift,
    as in the thesis — periodic textures can then lock onto a wrong period).  ``white_radiance``: the
    radiance of the L*u*v* reference white (``E/π``); ``None`` takes
    ``irradiance/π`` from the dataset manifest's config, else 1.0.
    ``pdf_bins``, ``pdf_range``: the gradient PDFs.  ``naive_tilt_deg``: the
    fixed reference of the naive comparison.  ``figure_textures``: textures
    to draw per-texture figures for (``None``: all; ``[]``: none).
    ``figure_tilt_deg``: tilt of the contact sheet of predictions
    (``None``: the first reference tilt, else the first test tilt).
    ``elevation_deg``: only test images of this elevation (``None``: all).
    ``render_prediction``: options of the rendered predictions ("renAB",
    :data:`RENDER_OPTIONS`; ``true`` / ``false`` stand for ``{"enabled": ...}``).
    ``flatfield``: ``"common"``, ``"per-light"`` or ``"none"``
    (:mod:`pbrtex.calibration`).
    ``predictions``: the registered prediction methods to evaluate
    (:data:`pbrtex.registry.PREDICTIONS`: ``"ima"``, ``"sur"``, ``"ren"`` and any a plug-in
    registers), e.g. ``["ima", "my_method"]``; ``None`` (default): all of them, a plug-in's
    included.  Unknown names are errors before any work starts.  ``render_prediction.enabled =
    false`` still leaves ``ren`` out.
    ``recognition``, ``appendix``: options of the recognition experiments
    (§6.4) and of appendix A, defaults
    :data:`pbrtex.evaluation.recognition.config.RECOGNITION_DEFAULTS` and
    :data:`~pbrtex.evaluation.recognition.config.APPENDIX_DEFAULTS`; a given mapping
    overrides single keys, unknown keys are errors.  Keys starting with
    ``x_`` are passed through unchecked, for extensions.
"""

from __future__ import annotations

import copy
import inspect
from typing import Any, Callable, Mapping

import numpy as np

from .. import predict as _predict
from .. import register as _register
from .. import registry, render
from ..calibration import FLATFIELD_MODES
from . import options as op
from .experiments import EvaluationError
from .options import Option
from .recognition.config import APPENDIX_DEFAULTS, RECOGNITION_DEFAULTS, recognition_config

__all__ = ["DEFAULT_CONFIG", "make_config", "keyword_options", "FLATFIELD_MODES", "REGISTRATION_METHODS",
           "RENDER_OPTIONS", "RENDER_DEFAULTS", "render_options"]

#: Values of ``config["registration"]``.
REGISTRATION_METHODS = ("correlate", "geometry")

def _spp_check(v: Any, where: str) -> int | str:
    """Samples per pixel: an int >= 1 or ``"auto"``."""
    if isinstance(v, str) and v == "auto":
        return v
    if isinstance(v, str):
        raise EvaluationError(f"{where}: expected an int >= 1 or 'auto', got {v!r}")
    return op.integer(1)(v, where)


#: Options of ``config["render_prediction"]`` (the rendered predictions, :mod:`pbrtex.evaluation.rendered`):
#: default, check, meaning.
RENDER_OPTIONS: dict[str, Option] = {
    "enabled": Option(True, op.boolean, "add the rendered predictions (skipped with a message without Mitsuba)"),
    "spp": Option(16, _spp_check, "samples per pixel (multijitter rounds to a grid), or \"auto\": chosen per "
                  "(texture, near, far) from the Monte Carlo noise of a pilot (pbrtex.evaluation.rendered.auto_spp)"),
    "noise_fraction": Option(0.1, op.number(0.0, lo_open=True),
                             "spp = auto: MC noise RMS at most this fraction of the RMS image error it sits in"),
    "pilot_spp": Option(4, op.integer(1), "spp = auto: samples per pixel of the two pilot renders"),
    "max_spp": Option(256, op.integer(1), "spp = auto: at most this many samples per pixel"),
    "jobs": Option("split", op.choice(("split", "texture")),
                   "split: rendered predictions in executor jobs of their own per (texture, near, far) before the "
                   "texture jobs; texture: inside the texture jobs (the earlier schedule; same results)"),
    "sampler": Option("multijitter", op.choice(("multijitter", "stratified", "independent")), "Mitsuba sampler"),
    "camera_samples": Option("shared", op.choice(("shared", "per_light")),
                             "shared: every light's prediction of a (texture, near, far) takes the same camera "
                             "samples (one seed; the direct integrator traces the camera rays once), as the rig's "
                             "camera_samples; per_light: a seed per light (before this option)"),
    "integrator": Option("direct", op.choice(("direct", "path")), "direct light + cast shadows, or path"),
    "max_depth": Option(2, op.integer(-1), "path length of the path integrator"),
    "mesh": Option("continuous", op.choice(render.FACET_MESHES), "pbrtex.render.facet_mesh_arrays mesh"),
    "subdivision": Option(2, op.integer(1, 8), "sub-facets per pixel and axis (pbrtex.predict.subfacet_shading)"),
    "height_method": Option("shadowfit", op.registered_one(registry.SURFACE_METHODS),
                            "the surface recovery rendered (pbrtex.registry.SURFACE_METHODS: shadowfit — "
                            "pbrtex.shadowfit, Poisson heights corrected to cast the near images' shadows; the "
                            "default, docs/DESIGN.md §7 —, poisson, frankot_chellappa — pbrtex.surface.integrate)"),
    "detrend": Option("quadratic", op.choice(tuple(_predict.DETRENDS)),
                      "polynomial trend removed from the heights (integration drift)"),
    "border": Option("shadow", op.choice(_predict.BORDERS),
                     "shadow: also NaN where a shadow from outside the near view could fall"),
    "seed": Option(0, op.integer(0), "master seed of the renders (stable_seed with texture, distances and, per_light, the light)"),
    "variant": Option("auto", op.choice(("auto",) + render.VARIANTS), "Mitsuba variant"),
    "cache": Option(1, op.integer(1, 16), "scenes kept loaded at once (each holds the mesh of one view)"),
    "reference_fill": Option("direct", op.choice(("direct", "none")),
                             "recognition references: far pixels the render does not support taken from the direct "
                             "prediction (direct) or left NaN (none)"),
}

#: Defaults of ``config["render_prediction"]``.
RENDER_DEFAULTS: dict[str, Any] = op.defaults(RENDER_OPTIONS)


def render_options(config: Mapping[str, Any]) -> dict[str, Any]:
    """Validated ``config["render_prediction"]`` (a bool stands for ``{"enabled": bool}``)."""
    raw = config.get("render_prediction")
    if isinstance(raw, (bool, np.bool_)):
        raw = {"enabled": bool(raw)}
    return op.validate({"render_prediction": raw}, "render_prediction", RENDER_OPTIONS)


DEFAULT_CONFIG: dict[str, Any] = {
    "cps": {},
    "predict": {},
    "register": {},
    "registration": "correlate",
    "registration_window": 3,
    "white_radiance": None,
    "pdf_bins": 256,
    "pdf_range": [-1.0, 1.0],
    "naive_tilt_deg": 0.0,
    "figure_textures": None,
    "figure_tilt_deg": None,
    "elevation_deg": None,
    "flatfield": "common",
    # the registered prediction methods a run evaluates (pbrtex.registry.PREDICTIONS); None: every one
    # registered, so that a method a plug-in registers is on
    "predictions": None,
    "render_prediction": RENDER_DEFAULTS,
    "recognition": RECOGNITION_DEFAULTS,
    "appendix": APPENDIX_DEFAULTS,
}


def keyword_options(func: Callable[..., Any]) -> set[str]:
    """Names of a function's keyword-only parameters (the options a config section may set)."""
    return {n for n, p in inspect.signature(func).parameters.items() if p.kind is p.KEYWORD_ONLY}


def _cps_options(cps: Mapping[str, Any]) -> set[str]:
    """The options ``config["cps"]`` may give: ``method`` (``"auto"`` or a registered photometric-stereo
    method, :data:`pbrtex.registry.CPS_METHODS`) and that method's options (for ``"auto"``: those of
    any registered method, as the number of lights decides)."""
    method = cps.get("method", "auto")
    if method == "auto":
        entries = [e for _, e in registry.CPS_METHODS.items()]
    else:
        if not isinstance(method, str):
            raise EvaluationError(f"config['cps']['method']: expected a method name, got {method!r}")
        try:
            entries = [registry.CPS_METHODS.get(method)]
        except registry.RegistryError as exc:
            raise EvaluationError(f"config['cps']['method']: {exc} (or 'auto')") from None
    return {"method"} | {o for e in entries for o in e.options}


def make_config(config: Mapping[str, Any] | None) -> dict[str, Any]:
    """:data:`DEFAULT_CONFIG` updated by ``config``, every key checked before any work starts (unknown keys,
    unknown method or feature-family names, bad values → EvaluationError naming the key).

    ``recognition``, ``appendix`` and ``render_prediction`` are merged key by
    key over their defaults (the last checked by :func:`render_options`, the others by
    :func:`pbrtex.evaluation.recognition.config.recognition_config`); every other key
    is replaced whole.
    """
    out = copy.deepcopy(DEFAULT_CONFIG)
    for k, v in (config or {}).items():
        if k == "x_recognition":
            raise EvaluationError("config: 'x_recognition' is now the key 'recognition' (its 'appendix' "
                                  "options the top-level key 'appendix')")
        if k not in DEFAULT_CONFIG and not k.startswith("x_"):
            raise EvaluationError(f"config: unknown key {k!r}; known: {sorted(DEFAULT_CONFIG)} "
                                  "(keys starting with 'x_' are passed through for extensions)")
        out[k] = copy.deepcopy(v)
    for k in ("cps", "predict", "register"):
        if not isinstance(out[k], Mapping):
            raise EvaluationError(f"config[{k!r}]: expected a mapping of options, got {out[k]!r}")
    cps_known = _cps_options(out["cps"])
    for k, known in (("cps", cps_known), ("predict", keyword_options(_predict.direct)),
                     ("register", keyword_options(_register.find_shift) - {"valid_a", "valid_b"})):
        unknown = sorted(set(out[k]) - known)
        if unknown:
            raise EvaluationError(f"config[{k!r}]: unknown option(s) {unknown}; known: {sorted(known)}")
    for k in ("naive_tilt_deg", "figure_tilt_deg", "elevation_deg"):
        v = out[k]
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v)):
            raise EvaluationError(f"config[{k!r}]: expected a number{'' if k == 'naive_tilt_deg' else ' or null'}, "
                                  f"got {v!r}")
    if out["naive_tilt_deg"] is None:
        raise EvaluationError("config['naive_tilt_deg']: expected a number, got None")
    ft = out["figure_textures"]
    if ft is not None and (isinstance(ft, str) or not all(isinstance(t, str) for t in ft)):
        raise EvaluationError(f"config['figure_textures']: expected a list of texture ids or null, got {ft!r}")
    if out["flatfield"] not in FLATFIELD_MODES:
        raise EvaluationError(f"config['flatfield']: expected one of {FLATFIELD_MODES}, got {out['flatfield']!r}")
    if out["registration"] not in REGISTRATION_METHODS:
        raise EvaluationError(f"config['registration']: expected one of {REGISTRATION_METHODS}, "
                              f"got {out['registration']!r}")
    win = out["registration_window"]
    if win is not None and not (isinstance(win, int) and not isinstance(win, bool) and win >= 0):
        raise EvaluationError(f"config['registration_window']: expected an integer >= 0 or null, got {win!r}")
    if win is not None and "max_shift" in out["register"]:
        raise EvaluationError("config: give either registration_window or register.max_shift, not both "
                              "(set registration_window to null to use max_shift)")
    wr = out["white_radiance"]
    if wr is not None and not (isinstance(wr, (int, float)) and np.isfinite(wr) and wr > 0):
        raise EvaluationError(f"config['white_radiance']: expected a number > 0 or null, got {wr!r}")
    bins, rng = out["pdf_bins"], out["pdf_range"]
    ok_bins = isinstance(bins, int) and not isinstance(bins, bool) and bins >= 1
    ok_rng = (isinstance(rng, (list, tuple)) and len(rng) == 2
              and all(isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) for x in rng)
              and rng[1] > rng[0])
    if not (ok_bins and ok_rng):
        raise EvaluationError(f"config: bad PDF binning pdf_bins={bins!r} (an integer >= 1) on "
                              f"pdf_range={rng!r} (two increasing numbers)")
    preds = out["predictions"]
    if preds is not None:
        if isinstance(preds, str) or not all(isinstance(n, str) for n in preds):
            raise EvaluationError(f"config['predictions']: expected a list of prediction method names or null, "
                                  f"got {preds!r}")
        try:
            out["predictions"] = registry.PREDICTIONS.check(preds, "config['predictions']")
        except registry.RegistryError as exc:
            raise EvaluationError(str(exc)) from None
    recognition_config(out)
    for k, defaults in (("recognition", RECOGNITION_DEFAULTS), ("appendix", APPENDIX_DEFAULTS)):
        out[k] = {**copy.deepcopy(defaults), **(out[k] or {})}
    out["render_prediction"] = render_options(out)
    return out
