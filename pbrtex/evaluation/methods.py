"""The registered prediction methods in the evaluation (:data:`pbrtex.registry.PREDICTIONS`).

A method registered with :func:`pbrtex.registry.register_prediction` — in any module or a
plug-in file — takes part in every prediction table: rows ``tB vs NAB`` (Table 6.1 and its split
and detail), ``tC vs NAC``, ``tC vs NBC`` (Table 6.4), shape rows where it predicts a shape
(Tables 6.2, 6.3, 6.5, 6.6, ``truth.surface``), the case ``N`` (columns ``N_texture``,
``N_illuminant``) of Tables 6.7 (references predicted from B's CPS at ratio 1) and 6.8 (from A's),
and the tilt figures.  The thesis' three (``ima``, ``sur``, ``ren``, :mod:`pbrtex.predict`) are
entries like any other; their labels give the thesis' row and column names.

Selection: ``config["predictions"]`` lists the methods a run evaluates (default None: every
registered one, so a method registered by a plug-in is on), checked against the registry by
:func:`pbrtex.evaluation.config.make_config` before any work starts.

In a run (:func:`image`, :func:`shape`) the evaluation calls the entry's ``predict(result, light,
ratio, view, *, seed, **options)`` with the near CPS result (:meth:`Context.cps`), the far frame's
view (:func:`far_view`, None without a pixel footprint), a seed stable in method, texture,
distances and light (:func:`seed`) and the options of ``config["predict"]`` the entry takes.  A
method whose evaluation needs the run's state (a cached surface, a loaded scene, per-run options,
availability) registers :class:`ContextHooks` for its name with :func:`register_hooks` in its own
module of the evaluation (``sur``: :mod:`~pbrtex.evaluation.prediction.registration`, ``ren``:
:mod:`~pbrtex.evaluation.rendered`); a plug-in may do the same.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from .. import cps as _cps
from .. import predict, registry, render
from ..conventions import finite_pixels
from ..renderjobs import stable_seed
from .context import Context

__all__ = ["ContextHooks", "HOOKS", "register_hooks", "entry", "selected", "unavailable", "available", "decide",
           "camera", "near_view", "far_view", "seed", "image", "shape", "reference", "caption", "source_tag",
           "method_of_source", "recognition_cases", "SOURCE_PREFIX", "batch", "shape_caption", "where",
           "recognition_note", "recognition_caption", "case_title", "unavailable_key"]


@dataclass(frozen=True)
class ContextHooks:
    """How the evaluation computes a registered prediction within a run (every field optional).

    Attributes
    ----------
    image : callable
        ``image(ctx, texture, near, far, light) -> (H', W', 3)`` instead of the entry's ``predict``.
    shape : callable
        ``shape(ctx, texture, near, far) -> (p, q, valid)`` instead of the entry's.
    reference : callable
        ``reference(ctx, texture, near, far, light)``: a recognition reference (default :attr:`image`).
    unavailable : callable
        ``unavailable(ctx, textures) -> str or None``: why the method is left out of this run for
        these textures (None: it runs); the evaluation says so once.
    decide : callable
        ``decide(ctx)``: run in the client before the texture jobs (an ``Experiment.shared``).
    caption : callable
        ``caption(ctx) -> str``: its sentence in the image tables' captions.
    batch : bool
        Compute all far test images of a (texture, near, far), then its shape, in one pass (e.g.
        while a scene is loaded).
    source : str
        The tag of its images among the recognition's image sources (part of the seeds of the
        training draws); default ``"prediction:<name>"``.
    where : str
        How error messages name its images (default ``"predicted"``).
    recognition_note : callable
        ``recognition_note(near, far) -> str``: the note of its case in Tables 6.7 / 6.8.
    recognition_caption : callable
        ``recognition_caption(ctx, near) -> str``: its sentence in their captions (``near`` None
        for Table 6.7).
    title : str
        Panel title of its case in the confusion figures.
    key : callable
        ``key(ctx, texture, near, far) -> str or None``: a store key (:func:`pbrtex.cache.stage_key`) of
        everything its images from ``near`` at ``far`` depend on besides the light, so that the tables
        computed from them persist across runs (:func:`pbrtex.evaluation.persist.prediction_key`; None,
        or no hook on a method that is not built in: they do not).
    """

    image: Callable[..., np.ndarray] | None = None
    shape: Callable[..., tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
    reference: Callable[..., np.ndarray] | None = None
    unavailable: Callable[..., str | None] | None = None
    decide: Callable[[Context], None] | None = None
    caption: Callable[[Context], str] | None = None
    batch: bool = False
    source: str | None = None
    where: str = "predicted"
    recognition_note: Callable[[str, str], str] | None = None
    recognition_caption: Callable[[Context, str | None], str] | None = None
    title: str | None = None
    key: Callable[..., str | None] | None = None


#: Method name -> its hooks (methods without hooks are evaluated through their entry alone).
HOOKS: dict[str, ContextHooks] = {}
_NONE = ContextHooks()

#: The prefix of the default recognition source tag of a method (:func:`source_tag`).
SOURCE_PREFIX = "prediction:"


def register_hooks(name: str, hooks: ContextHooks) -> ContextHooks:
    """Register the evaluation hooks of the prediction method ``name`` (replacing earlier ones)."""
    if not isinstance(hooks, ContextHooks):
        raise TypeError(f"register_hooks({name!r}): expected ContextHooks, got {type(hooks).__name__}")
    HOOKS[name] = hooks
    return hooks


def _hooks(name: str) -> ContextHooks:
    return HOOKS.get(name, _NONE)


def entry(name: str) -> registry.PredictionMethod:
    """The registered entry (RegistryError listing the registered names if none)."""
    return registry.PREDICTIONS.get(name)


def selected(ctx: Context) -> list[str]:
    """The methods this run evaluates, in registration order (``config["predictions"]``; None: every
    method registered with ``default=True``)."""
    want = ctx.config.get("predictions")
    if want is None:
        return [n for n, e in registry.PREDICTIONS.items() if e.default]
    return [n for n in registry.PREDICTIONS.names() if n in want]


def unavailable(ctx: Context, name: str, textures: Iterable[str] | None = None) -> str | None:
    """Why ``name`` is left out of this run for ``textures`` (None: it runs)."""
    h = _hooks(name)
    return None if h.unavailable is None else h.unavailable(ctx, None if textures is None else list(textures))


def available(ctx: Context, textures: Iterable[str] | None = None, *, shapes: bool = False) -> list[str]:
    """:func:`selected` methods that run for ``textures`` (with ``shapes``: those that predict a shape);
    each one left out is logged once per run and reason (:meth:`Context.note_once`)."""
    ts = None if textures is None else list(textures)
    out = []
    for n in selected(ctx):
        if shapes and not entry(n).has_shape:
            continue
        why = unavailable(ctx, n, ts)
        if why is None:
            out.append(n)
        else:
            ctx.note_once(unavailable_key(n, why), why)
    return out


def unavailable_key(name: str, why: str) -> str:
    """The :meth:`Context.note_once` key of the message that method ``name`` is left out (``why``)."""
    return f"prediction {name}: {why}"


def decide(ctx: Context) -> None:
    """The client's decisions of every selected method (:attr:`ContextHooks.decide`), before the
    texture jobs, so that every job follows the client's verdict (an ``Experiment.shared``)."""
    for n in selected(ctx):
        h = _hooks(n)
        if h.decide is not None:
            h.decide(ctx)


def camera(ctx: Context, texture: str, d: str) -> str:
    """The camera model of a texture's images at ``d`` (``"perspective"`` or ``"orthographic"``; an imported
    database records none: orthographic, as its distances need not be absolute)."""
    def compute() -> str:
        for r in ctx.dataset.manifest.get("files", []):
            if r.get("texture") == texture and r.get("distance") == d and r.get("kind") == "image":
                cam = r.get("camera")
                return cam if cam in ("perspective", "orthographic") else "orthographic"
        return "orthographic"

    return ctx.memo(("camera", texture, d), compute)


def near_view(ctx: Context, texture: str, d: str) -> render.View:
    """The camera of a texture at distance ``d`` (the CPS result's pixels; axis at the world origin).

    Raises
    ------
    ValueError
        The dataset records no pixel footprint at ``d``.
    """
    fp = ctx.dataset.footprint(texture, d)
    if fp is None:
        raise ValueError(f"{texture}/{d}: no pixel footprint in the dataset (needed to render the recovered surface)")
    shape_ = ctx.cps(texture, d).shape
    return render.View(tuple(shape_), float(fp), camera(ctx, texture, d), ctx.dataset.camera_distance(texture, d))


def far_view(ctx: Context, texture: str, near: str, far: str) -> render.View | None:
    """The far camera's window on the frame of a prediction from ``near`` (:func:`pbrtex.predict.frame_view`),
    None where the dataset records no pixel footprint."""
    if ctx.dataset.footprint(texture, near) is None:
        return None
    k = ctx.ratio(texture, near, far) if near != far else 1.0
    return predict.frame_view(near_view(ctx, texture, near), k)


def seed(ctx: Context, name: str, texture: str, near: str, far: str, light: np.ndarray) -> int:
    """The seed of one prediction of a method without its own (stable in method, texture, distances, light)."""
    return stable_seed(0, "prediction", name, texture, near, far,
                       *[f"{float(x):.9f}" for x in np.asarray(light, np.float64)])


def _options(ctx: Context, e: registry.PredictionMethod) -> dict[str, Any]:
    return {k: v for k, v in ctx.config["predict"].items() if k in e.options}


def image(ctx: Context, name: str, texture: str, near: str, far: str, light: np.ndarray) -> np.ndarray:
    """The prediction ``(H', W', 3)`` of method ``name`` from ``near``'s CPS at ``far`` for a unit light
    (image units, NaN where not predicted)."""
    h = _hooks(name)
    if h.image is not None:
        return h.image(ctx, texture, near, far, light)
    e = entry(name)
    k = ctx.ratio(texture, near, far) if near != far else 1.0
    out = e.predict(ctx.cps(texture, near), light, k, far_view(ctx, texture, near, far),
                    seed=seed(ctx, name, texture, near, far, light), **_options(ctx, e))
    return np.asarray(out, np.float64)


def shape(ctx: Context, name: str, texture: str, near: str, far: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, q, valid)`` of the far surface method ``name`` predicts from ``near`` (cached): its hook, else
    photometric stereo of its predictions at the far photometric lights (``cps_shape``), else its
    ``shape`` function."""
    h = _hooks(name)
    if h.shape is not None:
        return h.shape(ctx, texture, near, far)
    e = entry(name)

    def compute() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if e.cps_shape:
            lights = ctx.photometric_lights(texture, far)
            imgs = np.stack([image(ctx, name, texture, near, far, L) for L in lights])
            good = np.logical_and.reduce([finite_pixels(x) for x in imgs])
            # far pixels that could not be predicted are masked out (not fed to CPS as black pixels)
            r = _cps.solve(np.where(good[None, ..., None], imgs, 0.0), lights, mask=good, **ctx.config["cps"])
            return r.p, r.q, r.valid
        if e.shape is None:
            raise ValueError(f"prediction method {name!r} predicts no shape")
        k = ctx.ratio(texture, near, far) if near != far else 1.0
        p, q, v = e.shape(ctx.cps(texture, near), k, far_view(ctx, texture, near, far),
                          seed=seed(ctx, name, texture, near, far, np.zeros(3)), **_options(ctx, e))
        return np.asarray(p, np.float64), np.asarray(q, np.float64), np.asarray(v, bool)

    return ctx.memo(("pred_shape", name, texture, near, far), compute)


def reference(ctx: Context, name: str, texture: str, near: str, far: str, light: np.ndarray) -> np.ndarray:
    """A recognition reference image of method ``name`` (its hook, else :func:`image`)."""
    h = _hooks(name)
    if h.reference is not None:
        return h.reference(ctx, texture, near, far, light)
    return image(ctx, name, texture, near, far, light)


def batch(name: str) -> bool:
    """Whether the image errors compute all far test images of a pair at once (:attr:`ContextHooks.batch`)."""
    return _hooks(name).batch


def caption(ctx: Context) -> str:
    """The end of an image table's caption: a sentence per selected method its own caption does not
    describe, or why its rows are missing; ends with a full stop."""
    parts = []
    for n in selected(ctx):
        e, h = entry(n), _hooks(n)
        why = unavailable(ctx, n, ctx.textures)
        if why is not None:
            parts.append(f"No {e.stem} rows: {why}")
        elif h.caption is not None:
            parts.append(h.caption(ctx))
        elif not e.builtin:
            parts.append(f"{e.stem}: {e.description or 'prediction method ' + n} (registered prediction {n!r})")
    return "".join(f". {p}" for p in parts) + "."


def shape_caption(ctx: Context, names: Iterable[str], pairs: Iterable[str], table: str | None = None) -> str:
    """Sentences of the shape tables' captions for the methods their own caption does not describe
    (``pairs``: the distance suffixes of their rows, ``"AB"``; ``table``: the labels' table)."""
    out = []
    for n in names:
        e = entry(n)
        if not e.builtin:
            stem = e.stem if table is None else e.stem_in(table)
            out.append(f" {', '.join(f'{stem}{p}' for p in pairs)}: {e.description or 'prediction method ' + n}"
                       f" (registered prediction {n!r}).")
    return "".join(out)


def source_tag(name: str) -> str:
    """The tag of method ``name``'s images among the recognition's image sources."""
    return _hooks(name).source or SOURCE_PREFIX + name


def method_of_source(tag: str) -> str | None:
    """The method whose images have the source tag ``tag`` (None: not a prediction's)."""
    if tag.startswith(SOURCE_PREFIX):
        return tag[len(SOURCE_PREFIX):]
    return next((n for n, h in HOOKS.items() if h.source == tag), None)


def where(name: str) -> str:
    """How error messages name method ``name``'s images (``"predicted"``, ``"rendered"``)."""
    return _hooks(name).where


def recognition_cases(ctx: Context, textures: Iterable[str]) -> list[tuple[str, str]]:
    """``(case, method)`` of the recognition cases of the available methods with a recognition stem."""
    out = []
    for n in available(ctx, textures):
        case = entry(n).stem_in("recognition")
        if case is not None:
            out.append((case, n))
    return out


def recognition_note(name: str, near: str, far: str) -> str:
    """The note of method ``name``'s case in Tables 6.7 / 6.8 (``near``: where its CPS is from)."""
    h, e = _hooks(name), entry(name)
    if h.recognition_note is not None:
        return h.recognition_note(near, far)
    return (f"{e.stem_in('recognition')}: the same protocol as model, references and training images predicted by "
            f"{name} from {near}'s CPS for the camera at {far} ({e.stem}{near}{far})")


def recognition_caption(ctx: Context, name: str, near: str | None) -> str:
    """Method ``name``'s sentence in the captions of Tables 6.7 / 6.8."""
    h, e = _hooks(name), entry(name)
    if h.recognition_caption is not None:
        return h.recognition_caption(ctx, near)
    c = e.stem_in("recognition")
    return (f" {c}_texture, {c}_illuminant: the model-based case with its references and training images "
            f"predicted by {name} ({e.description or 'registered prediction'}).")


def case_title(name: str) -> str:
    """Panel title of method ``name``'s case in the confusion figures."""
    h = _hooks(name)
    return h.title if h.title is not None else str(entry(name).stem_in("recognition"))
