"""The evaluation engine: an experiment registry, a shared context and :func:`run`.

An :class:`Experiment` is a function of a :class:`Context` returning a
:class:`Result` (tables, figures and messages about what was skipped).  The
registry :data:`EXPERIMENTS` maps an id (``"6.3.1"``) to it; prediction
experiments live in :mod:`pbrtex.evaluation.prediction`, recognition ones are
added by their own module with :func:`register`.

The context caches what several experiments share, above all the
photometric-stereo result of each texture and distance (:meth:`Context.cps`),
computed once from the images whose role is ``photometric`` and reused by
every experiment, prediction and recognition alike.

Light colour, saturation and region masks (``pbrtex.datasets``)
    Every image an experiment sees (:meth:`Context.image`) is divided by its
    recorded light colour (:meth:`pbrtex.datasets.Dataset.light_colour`;
    white when none is recorded, then the image is unchanged) and is NaN
    outside the texture and distance's region mask, if the dataset has one.
    For a Lambertian surface the division is exact
    (``I_c = colour_c · (E/π) ρ_c max(0, n̂·L)``): the experiments, and the
    colour cue of photometric stereo, see white light of the nominal
    strength whatever the lights' colours, equal or different per light, and
    relit predictions compare with white-balanced captures.  Photometric
    stereo (:meth:`Context.cps`) solves only inside the region (outside:
    code 70, invalid, so every measure built on its validity leaves those
    pixels out, and the NaN images leave them out of the others) and flags
    saturated pixel-images: for an image checked on import
    (:meth:`~pbrtex.datasets.Dataset.saturation_mask`: the pixels at
    full-scale codes, before any flat field, which moves the clip level
    away from 1) the recorded mask, for any other image the threshold
    ``config["cps"]["saturated"]`` on the values as stored, before the white
    balance, since that is where a sensor clips.

Flat fields (datasets with records of kind ``flat``, e.g. renders with finite lamps)
    Every image is first corrected by the flat field of its light exactly as
    ``pbrtex import`` corrects imported images (the same functions,
    :mod:`pbrtex.importer.values`): gain ``G = flat / sin ε`` (ε from the
    image's light vector), ``corrected = image · N / G`` with the normaliser
    ``N`` of ``config["flatfield"]`` (``"common"``, the default: the mean gain
    of the photometric lights of that texture and distance; ``"per-light"``:
    the image's own mean gain; ``"none"``: no correction, the recorded light
    colours apply), and the light colour is then the correction's, ``N / s``
    (:func:`~pbrtex.importer.values.light_normalisers`), not the recorded
    ``light_colour`` (which the flat field already contains).  So an imported
    database and the rendered dataset it was exported from are evaluated
    alike.

Requirements
    ``Experiment.requires`` is a set of tokens a texture must satisfy to take
    part: a distance label (``"A"``, ``"B"``, ``"C"``: the texture has
    photometric and test images at that label), ``"truth"`` (ground-truth
    normal, gradient and albedo maps at every required label) or an image
    role (``"reference"``: images of that role at every required label).
    Textures that do not qualify are left out with a message; an experiment
    no texture qualifies for is skipped with a message saying why.

Configuration (:data:`DEFAULT_CONFIG`; ``run(config=...)`` overrides keys)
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
    :data:`pbrtex.evaluation.rendered.RENDER_DEFAULTS`; ``true`` / ``false``
    stand for ``{"enabled": ...}``).
    ``flatfield``: ``"common"``, ``"per-light"`` or ``"none"`` (above).
    ``recognition``, ``appendix``: options of the recognition experiments
    (§6.4) and of appendix A, defaults
    :data:`pbrtex.evaluation.recognition.RECOGNITION_DEFAULTS` and
    :data:`~pbrtex.evaluation.recognition.APPENDIX_DEFAULTS`; a given mapping
    overrides single keys, unknown keys are errors.  Keys starting with
    ``x_`` are passed through unchecked, for extensions.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .. import cps as _cps
from .. import predict as _predict
from .. import register as _register
from ..conventions import light_key_deg
from ..datasets import Dataset, DatasetError
from ..importer.values import apply_flatfield, flatfield_gain, light_normalisers
from ..io import PbrtexIOError
from .tables import Table, merge_tables

__all__ = [
    "EvaluationError",
    "Table",
    "Figure",
    "Result",
    "Experiment",
    "Context",
    "EXPERIMENTS",
    "DEFAULT_CONFIG",
    "make_config",
    "register",
    "run",
    "collect_tables",
    "resolve_ids",
]


class EvaluationError(ValueError):
    """Bad request to the evaluation (unknown experiment id, bad config)."""


@dataclass
class Figure:
    """A figure produced by an experiment; saved by the caller (``<name>.png``)."""

    name: str
    figure: Any  # matplotlib.figure.Figure


@dataclass
class Result:
    """What one experiment produced.

    ``status`` is ``"ran"`` or ``"skipped"``; ``skipped`` holds one message per
    texture (or the whole experiment) that was left out, and why.
    """

    experiment_id: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    status: str = "ran"


@dataclass(frozen=True)
class Experiment:
    """A registered experiment: ``run(ctx) -> Result``.

    ``stages``: the experiment's per-texture work, pairs ``(job, prepare)``.  Each
    ``prepare(ctx, texture)`` computes, through :meth:`Context.memo`, part of what ``run``
    will ask for about one qualifying texture; it runs in a texture job
    (:func:`texture_job`), possibly in another process, before ``run`` combines the textures.
    It must not depend on other textures' images; errors it meets are left to ``run``
    (memoised failures are raised again there).  Stages with the same ``job`` name run in
    one job per texture and share what they compute (e.g. photometric stereo); jobs of
    different names run side by side.  ``shared(ctx)``, optional, runs in the client before
    the texture jobs; what it memoises (small, dataset-wide facts such as image shapes) is
    given to every texture job.
    """

    id: str
    title: str
    requires: frozenset[str]
    run: Callable[["Context"], Result]
    description: str = ""
    stages: tuple[tuple[str, Callable[["Context", str], None]], ...] = ()
    shared: Callable[["Context"], None] | None = None


#: Registry id -> experiment, in registration order (the order :func:`run` uses).
EXPERIMENTS: dict[str, Experiment] = {}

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
    # "render_prediction", "recognition", "appendix": added at the end of this module from
    # pbrtex.evaluation.recognition (which imports this module), so that
    # their defaults are defined there only.
}

_REGISTRATION_METHODS = ("correlate", "geometry")
#: Values of ``config["flatfield"]``: the normalisation of ``pbrtex import`` (docs/IMPORT.md), or "none".
FLATFIELD_MODES = ("common", "per-light", "none")
_TRUTH_MAPS = ("normal", "gradient", "albedo")
_ROLES = ("photometric", "test", "reference")


def register(experiment: Experiment) -> Experiment:
    """Add an experiment to :data:`EXPERIMENTS` (an id may be registered once)."""
    if experiment.id in EXPERIMENTS and EXPERIMENTS[experiment.id] is not experiment:
        raise EvaluationError(f"experiment id {experiment.id!r} is already registered")
    EXPERIMENTS[experiment.id] = experiment
    return experiment


def _identity_progress(iterable: Iterable[Any], **_: Any) -> Iterable[Any]:
    return iterable


def make_config(config: Mapping[str, Any] | None) -> dict[str, Any]:
    """:data:`DEFAULT_CONFIG` updated by ``config`` (unknown keys → EvaluationError).

    ``recognition``, ``appendix`` and ``render_prediction`` are merged key by
    key over their defaults (the last checked by
    :func:`pbrtex.evaluation.rendered.render_options`, the others by
    :func:`pbrtex.evaluation.recognition.recognition_config`); every other key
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
    cps_known = (_keyword_options(_cps.solve) - {"mask", "saturated_mask"}) | {
        o for opts in _cps.OPTIONS.values() for o in opts}
    for k, known in (("cps", cps_known), ("predict", _keyword_options(_predict.direct)),
                     ("register", _keyword_options(_register.find_shift) - {"valid_a", "valid_b"})):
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
    if out["registration"] not in _REGISTRATION_METHODS:
        raise EvaluationError(f"config['registration']: expected one of {_REGISTRATION_METHODS}, "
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
    recognition_config(out)
    for k, defaults in (("recognition", RECOGNITION_DEFAULTS), ("appendix", APPENDIX_DEFAULTS)):
        out[k] = {**copy.deepcopy(defaults), **(out[k] or {})}
    out["render_prediction"] = render_options(out)
    return out


def _keyword_options(func: Callable[..., Any]) -> set[str]:
    """Names of a function's keyword-only parameters (the options a config section may set)."""
    import inspect

    return {n for n, p in inspect.signature(func).parameters.items() if p.kind is p.KEYWORD_ONLY}


def _find_key(obj: Any, key: str) -> Any:
    if isinstance(obj, Mapping):
        if key in obj:
            return obj[key]
        for v in obj.values():
            r = _find_key(v, key)
            if r is not None:
                return r
    return None


class _Failed:
    """A memoised computation that raised a ValueError or PbrtexIOError (bad or unusable
    data): every later request raises a copy of the same error."""

    __slots__ = ("error",)

    def __init__(self, error: BaseException) -> None:
        self.error = _fresh(error)  # no traceback: it would keep the failed computation's arrays alive

    def __reduce__(self) -> tuple:
        return (_Failed, (self.error,))

    def raise_(self) -> None:
        raise _fresh(self.error)


def _fresh(error: BaseException) -> BaseException:
    """A copy of an exception without traceback (the same type and message)."""
    try:
        return copy.copy(error).with_traceback(None)
    except Exception:  # noqa: BLE001 - an exception type whose arguments do not round-trip
        return type(error)(str(error)) if isinstance(error, (ValueError, RuntimeError)) else error


#: Memo kinds a texture job keeps to itself: inputs and intermediates only its own stages use
#: (``ren_lru`` holds loaded Mitsuba scenes, ``recovered`` the integrated heights; ``note_once``
#: is merged through the messages, see :class:`TextureOutput`).
LOCAL_KINDS = frozenset({"image", "flat", "truth", "naive", "region", "ren_lru", "recovered", "note_once"})
#: Memo kinds only figures ask for again: a texture job returns them for figure textures only.
FIGURE_KINDS = frozenset({"cps", "surface", "ima_cps", "ren_cps"})


@dataclass
class Context:
    """Shared state of one evaluation run.

    Attributes
    ----------
    dataset : Dataset
    config : dict
        :func:`make_config` output.
    progress : callable
        ``progress(iterable, desc=..., total=...)`` returns an iterable
        (a tqdm factory, or the identity).
    textures : list of str
        Textures selected for this run (default: all of the dataset).
    messages : list of str
        Everything passed to :meth:`log`.
    experiments : tuple of str
        Ids of the experiments of this run (default: all registered); a stage
        shared by several experiments computes what all of them need at once.
    cache_images : bool
        Keep every image read (float32, as stored): texture jobs set it, so that a
        texture's images are read once whatever the experiments.
    once : dict of int -> str
        The messages logged by :meth:`note_once`: index in ``messages`` -> key.
    """

    dataset: Dataset
    config: dict[str, Any] = field(default_factory=lambda: make_config(None))
    progress: Callable[..., Iterable[Any]] = _identity_progress
    textures: list[str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    logger: Callable[[str], None] | None = None
    experiments: tuple[str, ...] = ()
    cache_images: bool = False
    once: dict[int, str] = field(default_factory=dict, repr=False)
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        if not self.textures:
            self.textures = list(self.dataset.textures)
        if not self.experiments:
            self.experiments = tuple(EXPERIMENTS)

    # ------------------------------------------------------------ messages
    def log(self, msg: str) -> None:
        """Record a message (and pass it to ``logger`` if one is set)."""
        self.messages.append(msg)
        if self.logger is not None:
            self.logger(msg)

    # -------------------------------------------------------------- caching
    def memo(self, key: Any, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per ``key`` for this run.

        A ``compute`` that raises ValueError or :class:`~pbrtex.io.PbrtexIOError` (bad or
        unusable data) is not run again: later requests raise the same error.
        """
        try:
            v = self._cache[key]
        except KeyError:
            try:
                v = compute()
            except (ValueError, PbrtexIOError) as exc:
                self._cache[key] = _Failed(exc)
                raise
            self._cache[key] = v
            return v
        if isinstance(v, _Failed):
            v.raise_()
        return v

    def cached(self, key: Any) -> bool:
        """Whether ``key`` is memoised (a value or an error)."""
        return key in self._cache

    def put(self, key: Any, value: Any = None, error: BaseException | None = None) -> None:
        """Memoise ``value`` for ``key`` (or the ``error`` later requests raise)."""
        self._cache[key] = _Failed(error) if error is not None else value

    def export(self, *, figures: bool, exclude: Iterable[Any] = ()) -> dict[Any, Any]:
        """The memo entries worth returning from a texture job: all but :data:`LOCAL_KINDS`,
        :data:`FIGURE_KINDS` unless ``figures``, and the keys in ``exclude``."""
        skip = set(exclude)
        return {k: v for k, v in self._cache.items()
                if k not in skip and not (isinstance(k, tuple) and k and (
                    k[0] in LOCAL_KINDS or (not figures and k[0] in FIGURE_KINDS)))}

    def clear_cache(self) -> None:
        self._cache.clear()

    # ------------------------------------------------------------- dataset
    def labels(self, texture: str) -> list[str]:
        """Distance labels of a texture, nearest first."""
        return self.dataset.distances(texture)

    def group(self, texture: str) -> str:
        """The texture's group, ``"unknown"`` if the dataset gives none."""
        return self.dataset.group(texture) or "unknown"

    def ratio(self, texture: str, near: str, far: str) -> float:
        """``d_far / d_near``."""
        return self.dataset.ratio(texture, near, far)

    def images(self, texture: str, distance: str, role: str) -> list[tuple[float, float]]:
        """(elevation_deg, tilt_deg) of the images of a role, honouring ``elevation_deg``."""
        out = self.dataset.images(texture, distance, role)
        e = self.config.get("elevation_deg")
        if e is not None and role != "photometric":
            out = [x for x in out if round(x[0]) == round(float(e))]
        return out

    def image(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """Linear RGB image ``(H, W, 3)`` float64, flat-field corrected and divided by its light colour,
        NaN outside the region mask (a new array on every call).

        See the module docstring; without flat fields, a recorded colour or a
        region mask this is the image as stored.
        """
        return self._balanced(texture, distance, elevation_deg, tilt_deg,
                              self._recorded(texture, distance, elevation_deg, tilt_deg))

    def _recorded(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """The image as stored, float64 (a new array on every call); with ``cache_images`` the stored
        float32 image is read once and kept (the light colour and region mask apply on the way out)."""
        if not self.cache_images:
            return np.asarray(self.dataset.image(texture, distance, tilt_deg, elevation_deg), np.float64)
        stored = self.memo(("image", texture, distance, *light_key_deg(elevation_deg, tilt_deg)),
                           lambda: self.dataset.image(texture, distance, tilt_deg, elevation_deg))
        return np.array(stored, np.float64)

    def _balanced(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float,
                  image: np.ndarray) -> np.ndarray:
        ff = self._flatfield(texture, distance)
        if ff is not None:
            gain = self._flat_gain(texture, distance, elevation_deg, tilt_deg)
            image = np.asarray(apply_flatfield(image, gain, ff[light_key_deg(elevation_deg, tilt_deg)][0]), np.float64)
        colour = self.light_colour(texture, distance, elevation_deg, tilt_deg)
        if np.any(colour != 1.0):
            image = image / colour
        region = self.region(texture, distance)
        return image if region is None else np.where(region[..., None], image, np.nan)

    def light_colour(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """``(3,)`` colour and relative strength of an image's light: after a flat-field correction the
        correction's (module docstring), else the recorded one (white if none)."""
        ff = self._flatfield(texture, distance)
        if ff is not None:
            return ff[light_key_deg(elevation_deg, tilt_deg)][1]
        return self.dataset.light_colour(texture, distance, tilt_deg, elevation_deg)

    def _flat_gain(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """``G = flat / sin ε`` of an image's light (:func:`pbrtex.importer.values.flatfield_gain`); with
        ``cache_images`` the stored flat field is read once and kept, like the images."""
        def read() -> np.ndarray | None:
            return self.dataset.flat_field(texture, distance, tilt_deg, elevation_deg)

        flat = self.memo(("flat", texture, distance, *light_key_deg(elevation_deg, tilt_deg)), read) if self.cache_images \
            else read()
        if flat is None:
            raise DatasetError(f"{self.dataset.root}: {texture}/{distance} has flat fields, but none for the "
                               f"light at tilt {tilt_deg:g}°, elevation {elevation_deg:g}°")
        sin_e = float(self.light(texture, distance, elevation_deg, tilt_deg)[2])
        try:
            return flatfield_gain(flat, sin_e)
        except ValueError as exc:
            raise DatasetError(f"{self.dataset.root}: flat field of {texture}/{distance} at tilt {tilt_deg:g}°: "
                               f"{exc}") from None

    def _flatfield(self, texture: str, distance: str) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] | None:
        """Per image ``(normaliser N, colour N/s)`` of the flat-field correction, None without one (cached)."""
        def compute() -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] | None:
            mode = self.config.get("flatfield", "common")
            if mode == "none" or not self.dataset.has_flat_fields(texture, distance):
                return None
            ims = self.dataset.images(texture, distance)
            photometric = {light_key_deg(e, t) for e, t in self.dataset.images(texture, distance, "photometric")}
            means = [self._flat_gain(texture, distance, e, t).mean(axis=(0, 1)) for e, t in ims]
            norms, colours = light_normalisers(means, [light_key_deg(e, t) in photometric for e, t in ims], mode)
            return {light_key_deg(e, t): (n, c) for (e, t), n, c in zip(ims, norms, colours)}

        return self.memo(("flatfield", texture, distance), compute)

    def region(self, texture: str, distance: str) -> np.ndarray | None:
        """The region mask ``(H, W)`` of a texture and distance (True inside), None for the whole view (cached)."""
        return self.memo(("region", texture, distance), lambda: self.dataset.region_mask(texture, distance))

    def light(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """Unit light vector of an image."""
        return self.dataset.light(texture, distance, tilt_deg, elevation_deg)

    def photometric_lights(self, texture: str, distance: str) -> np.ndarray:
        """``(K, 3)`` lights of the photometric set."""
        return np.stack([self.light(texture, distance, e, t)
                         for e, t in self.images(texture, distance, "photometric")])

    def cps(self, texture: str, distance: str) -> _cps.CPSResult:
        """Photometric stereo of a texture at a distance, computed once per run.

        From the images of role ``photometric`` (:meth:`image`: flat-field
        corrected and divided by their light colours), their recorded lights, the region mask
        (``mask``), the recorded saturation masks (``saturated_mask``), with
        the options ``config["cps"]``; see the module docstring.
        """
        def compute() -> _cps.CPSResult:
            ph = self.images(texture, distance, "photometric")
            if len(ph) < 3:
                raise DatasetError(f"{texture}/{distance}: {len(ph)} photometric image(s), need >= 3")
            raw = np.stack([self._recorded(texture, distance, e, t) for e, t in ph])
            imgs = np.stack([self._balanced(texture, distance, e, t, im) for (e, t), im in zip(ph, raw)])
            lights = self.photometric_lights(texture, distance)
            opts = dict(self.config["cps"])
            method = _cps.resolve_method(opts.pop("method", "auto"), len(ph))
            sat = None
            if method == "barsky_petrou":
                # per image: the mask recorded on import (full-scale codes), else the threshold on the
                # recorded values (not on the white-balanced ones: the sensor clips what it records)
                level = opts.get("saturated", _cps.DEFAULT_SATURATED)
                if isinstance(level, bool) or not isinstance(level, (int, float)) or np.isnan(level):
                    raise EvaluationError(f"config['cps']['saturated']: expected a number, got {level!r}")
                masks = [self.dataset.saturation_mask(texture, distance, t, e) for e, t in ph]
                sat = np.stack([_cps.saturation_flags(r[None], level)[0] if m is None else m
                                for r, m in zip(raw, masks)])
                opts["saturated"] = np.inf
            return _cps.solve(imgs, lights, method=method, mask=self.region(texture, distance),
                              saturated_mask=sat, **opts)

        return self.memo(("cps", texture, distance), compute)

    def has_truth(self, texture: str, distance: str) -> bool:
        """Whether normal, gradient and albedo truth maps exist at a distance."""
        recs = self.dataset.manifest.get("files", [])
        names = {r.get("name") for r in recs if r.get("kind") == "truth"
                 and r.get("texture") == texture and r.get("distance") == distance}
        return all(n in names for n in _TRUTH_MAPS)

    def has_truth_map(self, texture: str, distance: str, name: str) -> bool:
        """Whether the dataset records truth map ``name`` (e.g. ``rho_normal``) at a distance."""
        return self.dataset.has_truth_map(texture, distance, name)

    def note_once(self, key: str, msg: str) -> None:
        """:meth:`log` a message the first time ``key`` is seen in this run (texture jobs' notes
        included: the client replays a job's note only if it has not logged that key yet)."""
        seen = self._cache.setdefault(("note_once",), set())
        if key not in seen:
            seen.add(key)
            self.once[len(self.messages)] = key
            self.log(msg)

    def truth(self, texture: str, distance: str, name: str) -> np.ndarray:
        """A ground-truth map as float64 (cached)."""
        return self.memo(("truth", texture, distance, name),
                         lambda: np.asarray(self.dataset.truth(texture, distance, name), np.float64))

    @property
    def white_radiance(self) -> float:
        """Radiance of the L*u*v* white: config, else manifest ``irradiance``/π, else 1."""
        wr = self.config.get("white_radiance")
        if wr is not None:
            return float(wr)
        e = _find_key(self.dataset.manifest.get("config", {}), "irradiance")
        if isinstance(e, (int, float)) and e > 0:
            return float(e) / np.pi
        return 1.0

    # --------------------------------------------------------- requirements
    def missing(self, texture: str, requires: Iterable[str]) -> list[str]:
        """Why a texture does not meet ``requires`` (empty list: it does)."""
        req = set(requires)
        have = self.labels(texture)
        labels = sorted(r for r in req if r not in ("truth", *_ROLES))
        why = []
        for d in labels:
            if d not in have:
                why.append(f"no distance {d} (has {', '.join(have) or 'none'})")
                continue
            if len(self.images(texture, d, "photometric")) < 3:
                why.append(f"fewer than 3 photometric images at {d}")
            if not self.images(texture, d, "test"):
                why.append(f"no test images at {d}")
        for role in sorted(req & set(_ROLES)):
            for d in labels or have:
                if d in have and not self.images(texture, d, role):
                    why.append(f"no {role} images at {d}")
        if "truth" in req:
            for d in labels or have:
                if d in have and not self.has_truth(texture, d):
                    why.append(f"no ground truth at {d}")
        return why

    def textures_for(self, requires: Iterable[str]) -> list[str]:
        """Selected textures meeting ``requires``, in dataset order."""
        req = list(requires)
        return [t for t in self.textures if not self.missing(t, req)]

    def figure_textures(self, textures: Iterable[str]) -> list[str]:
        """The textures to draw per-texture figures for."""
        sel = self.config.get("figure_textures")
        return [t for t in textures if sel is None or t in sel]


def resolve_ids(ids: Iterable[str] | None) -> list[str]:
    """Experiment ids in registry order; unknown ids → EvaluationError listing the valid ones."""
    if ids is None:
        return list(EXPERIMENTS)
    ids = [i.strip() for i in ids if i and i.strip()]
    unknown = [i for i in ids if i not in EXPERIMENTS]
    if unknown:
        raise EvaluationError(f"unknown experiment id(s) {unknown}; valid: {', '.join(EXPERIMENTS)}")
    if not ids:
        raise EvaluationError(f"no experiment ids given; valid: {', '.join(EXPERIMENTS)}")
    return [i for i in EXPERIMENTS if i in ids]


@dataclass(frozen=True)
class TextureJob:
    """The per-texture stages of one run, for one texture (picklable; :func:`texture_job`).

    ``dataset`` is the :class:`~pbrtex.datasets.Dataset` (read where it is: this process or a
    local worker) or a :class:`~pbrtex.datasets.DatasetPack` carrying the texture's files (a
    dask worker).  ``experiments``: the run's; ``stages``: ``(experiment id, index into its
    stages)`` of the stages this job runs (one job name).  ``shared``: the memo entries of
    :attr:`Experiment.shared`.  ``figures``: also return what the figures of this texture
    need (:data:`FIGURE_KINDS`).
    """

    texture: str
    dataset: Any
    config: dict[str, Any]
    textures: tuple[str, ...]
    experiments: tuple[str, ...]
    stages: tuple[tuple[str, int], ...]
    shared: dict[Any, Any]
    figures: bool


@dataclass
class TextureOutput:
    """What a texture job returns: memo entries for the client, its log messages, its time, and
    which of the messages are once-per-run notes (:meth:`Context.note_once`: index -> key)."""

    texture: str
    entries: dict[Any, Any]
    messages: list[str]
    seconds: float
    once: dict[int, str] = field(default_factory=dict)


def texture_job(job: TextureJob) -> TextureOutput:
    """Run the job's stages of the experiments that the texture qualifies for, in a fresh
    context (images read once), and return its memo entries (less
    :data:`LOCAL_KINDS`).  Errors of the data are memoised, not raised: the experiments report
    them.  The result depends only on the job, not on where it runs."""
    import time

    from .. import datasets

    t0 = time.perf_counter()
    with _one_blas_thread(), datasets.opened(job.dataset) as ds:
        ctx = Context(dataset=ds, config=job.config, textures=list(job.textures), experiments=job.experiments,
                      cache_images=True)
        ctx._cache.update(job.shared)
        for eid, k in job.stages:
            exp = EXPERIMENTS[eid]
            if ctx.missing(job.texture, exp.requires):
                continue
            try:
                exp.stages[k][1](ctx, job.texture)
            except (ValueError, PbrtexIOError):
                pass  # memoised where it arose; run() reports it as the serial computation would
        entries = ctx.export(figures=job.figures, exclude=job.shared)
    return TextureOutput(job.texture, entries, list(ctx.messages), time.perf_counter() - t0, dict(ctx.once))


def _one_blas_thread() -> Any:
    """BLAS limited to one thread: jobs run side by side (the parallelism is theirs), a busy
    machine makes OpenBLAS's spinning threads 30× slower on these small products, and a dot
    product's sum depends on its thread count, so every job computes the same bits wherever
    it runs."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def _texture_stages(ctx: Context, executor: Any) -> None:
    """Run the texture jobs of ``ctx.experiments`` (on ``executor``) and merge their results
    into ``ctx``, in texture order, so the result does not depend on where or in which order
    the jobs ran."""
    exps = [EXPERIMENTS[e] for e in ctx.experiments if ctx.textures_for(EXPERIMENTS[e].requires)]
    staged = [(e, k, name) for e in exps for k, (name, _) in enumerate(e.stages)]
    # one job per (job name, texture), name-major: the names' jobs run side by side
    pairs = [(g, t) for g in dict.fromkeys(name for _, _, name in staged) for t in ctx.textures
             if any(name == g and not ctx.missing(t, e.requires) for e, _, name in staged)]
    if not pairs:
        return
    for e in exps:
        if e.shared is not None:
            try:
                e.shared(ctx)
            except (ValueError, PbrtexIOError):
                pass  # the experiment meets it again
    shared = dict(ctx._cache)
    figures = set(ctx.figure_textures(ctx.textures))
    if executor is None:
        from ..executor import SerialExecutor

        executor = SerialExecutor()
    carry = getattr(executor, "name", "") == "dask"

    def job(pair: tuple[str, str]) -> TextureJob:
        from .. import datasets

        g, t = pair
        data = datasets.pack(ctx.dataset, [t]) if carry else ctx.dataset
        stages = tuple((e.id, k) for e, k, name in staged if name == g)
        return TextureJob(t, data, ctx.config, tuple(ctx.textures), tuple(ctx.experiments), stages, shared,
                          t in figures)

    jobs = _LazyJobs(pairs, job)
    bar = iter(ctx.progress(range(len(pairs)), desc="per-texture stages", total=len(pairs)))
    outs: dict[int, TextureOutput] = {}
    for i, out in executor.map(texture_job, jobs, progress=lambda _n: next(bar, None)):
        outs[i] = out
    for _ in bar:
        pass
    for i in range(len(pairs)):
        ctx._cache.update(outs[i].entries)
        for j, m in enumerate(outs[i].messages):
            if j in outs[i].once:
                ctx.note_once(outs[i].once[j], m)
            else:
                ctx.log(m)


class _LazyJobs:
    """A sequence of jobs built when an executor asks for one (a packed job holds a texture's
    files: only the jobs in flight are in memory)."""

    def __init__(self, items: list[Any], make: Callable[[Any], TextureJob]) -> None:
        self._items, self._make = items, make

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, i: int) -> TextureJob:
        return self._make(self._items[i])


def run(dataset: Dataset, ids: Iterable[str] | None = None, config: Mapping[str, Any] | None = None,
        progress: Callable[..., Iterable[Any]] | None = None, textures: Iterable[str] | None = None,
        logger: Callable[[str], None] | None = None,
        on_result: Callable[[Result], None] | None = None, executor: Any = None) -> dict[str, Result]:
    """Run experiments on a dataset.

    Two stages: the per-texture work of every experiment (:attr:`Experiment.stages`: CPS,
    predictions, image and shape errors, features), one :class:`TextureJob` per texture run on
    ``executor``; then each experiment's ``run``, which combines the textures (tables,
    classification).  The results are the same for every executor.

    Parameters
    ----------
    dataset : Dataset
        From :func:`pbrtex.datasets.load` (verify it first if wanted).
    ids : iterable of str, optional
        Experiment ids (default: all registered), run in registry order.
    config : mapping, optional
        Overrides of :data:`DEFAULT_CONFIG`.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, e.g. ``tqdm.tqdm``.
    textures : iterable of str, optional
        Restrict to these textures (unknown ones → DatasetError).
    logger : callable, optional
        Receives every message of :meth:`Context.log`.
    on_result : callable, optional
        Called with each experiment's :class:`Result` as soon as it is done
        (the CLI saves and drops the figures there, to bound memory).
    executor : pbrtex.executor.Executor, optional
        Where the texture jobs run (default: this process, one after the other;
        :func:`pbrtex.executor.make_executor` for local processes or a dask cluster).

    Returns
    -------
    dict of id -> Result
        Skipped experiments have ``status == "skipped"`` and the reasons in
        ``skipped``.
    """
    order = resolve_ids(ids)
    cfg = make_config(config)
    sel: list[str] = []
    if textures is not None:
        for t in textures:
            dataset.group(t)  # raises DatasetError for an unknown texture
            sel.append(t)
        if not sel:
            raise EvaluationError("textures: empty selection")
    ctx = Context(dataset=dataset, config=cfg, progress=progress or _identity_progress,
                  textures=sel, logger=logger, experiments=tuple(order))
    note = dataset.truth_note()
    if note is not None and any(EXPERIMENTS[e].requires & {"truth"} or e.startswith("6.3") for e in order):
        ctx.log(note)
    with _one_blas_thread():
        return _run(ctx, order, executor, on_result)


def _run(ctx: Context, order: list[str], executor: Any, on_result: Callable[[Result], None] | None
         ) -> dict[str, Result]:
    _texture_stages(ctx, executor)
    results: dict[str, Result] = {}
    for eid in order:
        exp = EXPERIMENTS[eid]
        skipped = []
        for t in ctx.textures:
            why = ctx.missing(t, exp.requires)
            if why:
                skipped.append(f"{eid}: texture {t} left out: {'; '.join(why)}")
        if not ctx.textures_for(exp.requires):
            msg = (f"{eid} skipped: no texture has what it needs "
                   f"({', '.join(sorted(exp.requires))})")
            ctx.log(msg)
            results[eid] = Result(experiment_id=eid, skipped=[msg] + skipped, status="skipped")
            if on_result is not None:
                on_result(results[eid])
            continue
        for m in skipped:
            ctx.log(m)
        res = exp.run(ctx)
        res.experiment_id = eid
        res.skipped = skipped + res.skipped
        results[eid] = res
        if on_result is not None:
            on_result(res)
    return results


def collect_tables(results: Mapping[str, Result]) -> dict[str, Table]:
    """All tables of ``results`` by name, merging tables that several experiments contribute to."""
    out: dict[str, Table] = {}
    for res in results.values():
        for t in res.tables:
            out[t.name] = merge_tables(out[t.name], t) if t.name in out else t
    return out


# Experiments register themselves on import.
from . import prediction  # noqa: E402,F401
from .recognition import APPENDIX_DEFAULTS, RECOGNITION_DEFAULTS, recognition_config  # noqa: E402
from .rendered import RENDER_DEFAULTS, render_options  # noqa: E402

DEFAULT_CONFIG["render_prediction"] = RENDER_DEFAULTS
DEFAULT_CONFIG["recognition"] = RECOGNITION_DEFAULTS
DEFAULT_CONFIG["appendix"] = APPENDIX_DEFAULTS
