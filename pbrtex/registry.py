"""Plug-in registries: prediction methods, photometric-stereo methods, feature families,
capture effects, tilt estimators and surface recoveries (docs/DESIGN.md §9).

Every alternative a study may swap is an *entry*: a small frozen dataclass that names itself,
carries the function that does the work and says what it needs.  The built-in entries are
registered exactly as a plug-in registers its own: by calling :func:`register_prediction`,
:func:`register_cps`, :func:`register_features` or :func:`register_effect` when their module is
imported (the thesis' methods in their stage modules — :mod:`pbrtex.cps`, :mod:`pbrtex.predict`,
:mod:`pbrtex.features` — and the further built-ins, one module each, in the package
:mod:`pbrtex.plugins`).  Mitsuba's ``mi.register_bsdf(name, factory)`` is the model.

Discovery (:func:`load_plugins`, run once before any registry is read)
    1. every module of the package ``pbrtex.plugins`` (the built-in plug-ins);
    2. every module named in the entry-point group ``pbrtex.plugins`` of an installed
       distribution (as pytest finds ``pytest11`` plug-ins)::

           [project.entry-points."pbrtex.plugins"]
           my_method = "my_package.my_module"

    3. the modules given to ``load_plugins(extra)`` — the command line's ``--plugin
       MODULE_OR_PATH`` — by dotted name or by the path of a ``.py`` file.

    :func:`loaded_plugins` lists the extra ones, so that worker processes import the same
    (:mod:`pbrtex.executor` does for its local processes; dask workers need the plug-ins
    installed).

A name is registered once; registering it again with a different entry is an error unless
``replace=True`` (a research script that redefines a method while it is being developed).
Unknown names are :class:`RegistryError` (a ``ValueError``) listing the registered ones, so a
config can be checked before any work starts (:meth:`Registry.check`).
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Generic, Iterable, Iterator, Mapping, TypeVar

__all__ = [
    "RegistryError",
    "Registry",
    "PredictionMethod",
    "CPSMethod",
    "CPS_SOLVE_KEYWORDS",
    "FeatureFamily",
    "CaptureEffect",
    "PREDICTIONS",
    "CPS_METHODS",
    "FEATURE_FAMILIES",
    "CAPTURE_EFFECTS",
    "register_prediction",
    "register_cps",
    "register_features",
    "register_effect",
    "load_plugins",
    "loaded_plugins",
    "ENTRY_POINT_GROUP",
    "TiltEstimator",
    "TILT_ESTIMATORS",
    "TILT_KINDS",
    "register_tilt",
    "SurfaceMethod",
    "SURFACE_METHODS",
    "register_surface",
]

#: The entry-point group whose modules :func:`load_plugins` imports.
ENTRY_POINT_GROUP = "pbrtex.plugins"
#: The package of the built-in plug-ins (each module registers one or more entries).
BUILTIN_PACKAGE = "pbrtex.plugins"


class RegistryError(ValueError):
    """An unknown or clashing registered name, or a malformed entry."""


E = TypeVar("E")


@dataclass(frozen=True)
class PredictionMethod:
    """A prediction of the far view from the near photometric-stereo result.

    Attributes
    ----------
    name : str
        Registered name ``N``: rows ``tB vs NAB`` (Table 6.1 and its split), ``tC vs NAC`` and
        ``tC vs NBC`` (Table 6.4), columns ``N_texture`` and ``N_illuminant`` (Tables 6.7, 6.8).
    predict : callable
        ``predict(result, light, ratio, view, *, seed, **options) -> ndarray (H', W', 3)``: the far
        image in image units (NaN where not predicted) of the near CPS result ``result``
        (:class:`pbrtex.cps.CPSResult`) under the unit light vector ``light`` ``(3,)``, at
        ``ratio = d_far / d_near >= 1``, seen by the far camera ``view``
        (:class:`pbrtex.geometry.View`: :func:`pbrtex.predict.frame_view` of the near camera,
        the far camera's window on the ``floor(H / ratio) × floor(W / ratio)`` frame; None for a
        dataset that records no pixel footprint); ``seed`` for a stochastic method; ``options``
        those of :attr:`options` that the evaluation config gives.
    shape : callable or None
        Optional ``shape(result, ratio, view, *, seed, **options) -> (p, q, valid)`` at the far
        resolution (each ``(H', W')``; for the shape errors of Tables 6.2 and 6.5).
    description : str
        One line for table captions and ``pbrtex evaluate --list``.
    options : tuple of str
        The options of ``config["predict"]`` (:func:`pbrtex.predict.direct`'s keywords: ``psf``,
        ``min_coverage``, ``method``) it takes as keywords.
    cps_shape : bool
        Its shape (Tables 6.2, 6.5, ``truth.surface``) is photometric stereo applied to its
        predictions at the far photometric lights, as the thesis does for imaAB (instead of, or
        without, ``shape``).
    label : str or None
        Stem of its row and column names (default ``name``): ``tB vs {label}AB``.
    labels : mapping
        Per-table stems overriding ``label``: ``"table_6_4"`` (Table 6.4 and its split and detail;
        ``""`` gives the thesis' bare ``tC vs AC``; None leaves it out of Table 6.4 itself, the
        split and detail keep it under ``label``), ``"table_6_5"`` (Tables 6.5, 6.6 and their detail;
        None: no shape rows from two distances), ``"recognition"`` (the case of Tables 6.7, 6.8:
        columns ``{stem}_texture``, ``{stem}_illuminant``; None: no case).
    thesis : bool
        One of the thesis' own predictions (imaAB, surAB): its rows stand in the thesis' block of
        the detail tables (every ``tB vs`` row, ``tB vs BB``, then the ``BB vs`` rows); the other
        methods follow, each with its two rows.
    builtin : bool
        Described by the tables' own captions (pbrtex's methods); otherwise ``description`` is added
        to the captions.
    figures : bool
        Drawn in the per-texture tilt figures (Figs. 6.7, and 6.4's if it has Table 6.4 rows).
    default : bool
        Evaluated by a run that names no methods (``config["predictions"]`` None); False: only when
        named (an expensive or experimental method, e.g. the built-in ``shadowfit``).
    """

    name: str
    predict: Callable[..., Any]
    shape: Callable[..., Any] | None = None
    description: str = ""
    options: tuple[str, ...] = ()
    cps_shape: bool = False
    label: str | None = None
    labels: Mapping[str, str | None] = field(default_factory=dict)
    thesis: bool = False
    builtin: bool = False
    figures: bool = True
    default: bool = True

    #: The tables :attr:`labels` may name.
    LABEL_TABLES = ("table_6_4", "table_6_5", "recognition")

    def __post_init__(self) -> None:
        where = f"prediction method {self.name!r}"
        if not callable(self.predict) or (self.shape is not None and not callable(self.shape)):
            raise RegistryError(f"{where}: predict (and shape, if given) must be callable")
        bad = sorted(set(self.labels) - set(self.LABEL_TABLES))
        if bad:
            raise RegistryError(f"{where}: labels: unknown table(s) {bad}; known: {list(self.LABEL_TABLES)}")
        opts = (self.options,) if isinstance(self.options, str) else tuple(self.options)
        object.__setattr__(self, "options", opts)
        object.__setattr__(self, "labels", dict(self.labels))

    @property
    def stem(self) -> str:
        """:attr:`label`, else :attr:`name`."""
        return self.name if self.label is None else self.label

    def stem_in(self, table: str) -> str | None:
        """The stem in ``table`` (one of :attr:`LABEL_TABLES`): :attr:`labels`, else :attr:`stem`."""
        return self.labels.get(table, self.stem)

    @property
    def has_shape(self) -> bool:
        """Whether it predicts a shape (:attr:`shape` or :attr:`cps_shape`)."""
        return self.shape is not None or self.cps_shape


#: Keywords :func:`pbrtex.cps.solve` computes and passes to a photometric-stereo method itself, as its
#: :class:`CPSMethod` says (never config options): the white level, the known saturated pixel-images and the
#: solved pixels.
CPS_SOLVE_KEYWORDS = ("white", "saturated_mask", "inside")


@dataclass(frozen=True)
class CPSMethod:
    """A photometric-stereo method: what :func:`pbrtex.cps.solve` and the evaluation ask instead of
    testing names.

    Attributes
    ----------
    name : str
        Selected by ``{"cps": {"method": name}}`` (``cps.solve(method=name)``).
    solve : callable
        ``solve(images (K, H, W, 3), lights (K, 3), **options) -> CPSResult``: ``images`` float64,
        finite (0 outside :func:`pbrtex.cps.solve`'s ``mask``), ``lights`` unit vectors with
        ``L_z > 0`` (checked by :func:`pbrtex.cps.solve`); it also receives the keywords below
        that its entry asks for.  It may be handed a block of rows (:attr:`halo`).
    options : tuple of str
        The options (keyword arguments) it accepts from a config or from ``cps.solve(**options)``;
        any other is a ValueError before it is called.  Never one of
        :data:`CPS_SOLVE_KEYWORDS`.  :func:`register_cps` takes them from ``solve``'s signature
        when not given.
    min_lights, max_lights : int, int or None
        The numbers of lights K it takes (``max_lights=None``: any K ≥ ``min_lights``);
        :func:`pbrtex.cps.solve` refuses others with a message naming the method.
    needs_white : bool
        Whether it is given the white level of the images (keyword ``white``, a float:
        :func:`pbrtex.cps.white_level` over every solved pixel, the same for every block).
    uses_saturation_mask : bool
        Whether it takes the known saturated pixel-images (keyword ``saturated_mask``
        ``(K, H, W)`` bool, passed only when the caller has one): the evaluation then passes the
        masks recorded on import, else it sets such pixels NaN itself.  A method without it
        never sees the masks.
    noise_model : bool
        Whether it takes a noise model or estimate (keyword ``noise``, one of its
        :attr:`options`: None, ``(a, b)`` with ``var(I_c) = a I_c + b``, or ``"estimate"``, which
        :func:`pbrtex.cps.solve` replaces by :func:`pbrtex.cps.estimate_noise` of the whole
        image — also when the option is left out and ``solve``'s own default is
        ``"estimate"``).
    halo : int
        The most pixels of neighbourhood it reads around each solved pixel at any options
        (0: per-pixel), so a caller that solves in blocks and overlaps them by this much gets
        the result of one solve.  :meth:`halo_for` gives the halo at given options.
    needs_inside : bool
        Whether it is given the solved pixels (keyword ``inside`` ``(H, W)`` bool: False outside
        :func:`pbrtex.cps.solve`'s ``mask``, where the images are 0), so that a method reading
        neighbourhoods takes no evidence from left-out pixels.
    option_halo : callable or None
        ``option_halo(options) -> int`` (≤ :attr:`halo`): the halo at these options (a mapping
        of the options given, defaults left out); None: :attr:`halo` whatever the options.
    description : str
        One line for ``pbrtex evaluate --list`` and error messages.
    """

    name: str
    solve: Callable[..., Any]
    options: tuple[str, ...] = ()
    min_lights: int = 3
    max_lights: int | None = None
    needs_white: bool = False
    uses_saturation_mask: bool = False
    noise_model: bool = False
    halo: int = 0
    description: str = ""
    needs_inside: bool = False
    option_halo: Callable[[Mapping[str, Any]], int] | None = None

    def __post_init__(self) -> None:
        where = f"photometric-stereo method {self.name!r}"
        if not callable(self.solve):
            raise RegistryError(f"{where}: solve must be callable, got {type(self.solve).__name__}")
        opts = (self.options,) if isinstance(self.options, str) else tuple(self.options)
        if not all(isinstance(o, str) and o.isidentifier() for o in opts):
            raise RegistryError(f"{where}: options must be keyword names, got {self.options!r}")
        clash = sorted(set(opts) & set(CPS_SOLVE_KEYWORDS))
        if clash:
            raise RegistryError(f"{where}: {clash} are passed by pbrtex.cps.solve, not options")
        object.__setattr__(self, "options", opts)
        for f in ("min_lights", "halo"):
            v = getattr(self, f)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if f == "min_lights" else 0):
                raise RegistryError(f"{where}: {f} must be an integer >= {1 if f == 'min_lights' else 0}, got {v!r}")
        mx = self.max_lights
        if mx is not None and (isinstance(mx, bool) or not isinstance(mx, int) or mx < self.min_lights):
            raise RegistryError(f"{where}: max_lights must be None or an integer >= min_lights "
                                f"({self.min_lights}), got {mx!r}")
        for f in ("needs_white", "uses_saturation_mask", "noise_model", "needs_inside"):
            if not isinstance(getattr(self, f), bool):
                raise RegistryError(f"{where}: {f} must be True or False, got {getattr(self, f)!r}")
        if self.noise_model and "noise" not in opts:
            raise RegistryError(f"{where}: noise_model=True needs 'noise' among its options")
        if self.option_halo is not None and not callable(self.option_halo):
            raise RegistryError(f"{where}: option_halo must be callable or None")

    def accepts(self, k: int) -> bool:
        """Whether it takes ``k`` lights."""
        return k >= self.min_lights and (self.max_lights is None or k <= self.max_lights)

    def lights_text(self) -> str:
        """``"exactly 4"``, ``"at least 3"`` or ``"3 to 6"``: the numbers of lights it takes, for messages."""
        if self.max_lights is None:
            return f"at least {self.min_lights}"
        if self.max_lights == self.min_lights:
            return f"exactly {self.min_lights}"
        return f"{self.min_lights} to {self.max_lights}"

    def halo_for(self, options: Mapping[str, Any]) -> int:
        """The halo at ``options`` (:attr:`option_halo`, else :attr:`halo`), checked to lie in ``0..halo``."""
        if self.option_halo is None:
            return self.halo
        h = self.option_halo(options)
        if isinstance(h, bool) or not isinstance(h, int) or not 0 <= h <= self.halo:
            raise RegistryError(f"photometric-stereo method {self.name!r}: option_halo gave {h!r}, "
                                f"expected an integer in 0..{self.halo}")
        return h


@dataclass(frozen=True)
class FeatureFamily:
    """A family of texture features computed on one grey sub-image.

    Attributes
    ----------
    name : str
        Selected by ``{"recognition": {"features": [name, ...]}}``.
    compute : callable
        ``compute(image (h, w) float grey in [0, 1], valid (h, w) bool, **options) ->
        dict[str, float]``: named features (names stable across images of the same shape, so
        that vectors line up); invalid pixels take no part.  A feature undefined on an image
        (no valid pixel pair, say) is NaN.
    options : mapping
        Default options (each a plain value), overridable by the config; the config may give
        only these (:func:`pbrtex.features.resolve_families` rejects any other, by name).
    description : str
    check : callable or None
        Optional ``check(options) -> None``: raises ValueError naming a bad option value, so a
        config is checked before any work starts (given the full options, defaults filled in).
    """

    name: str
    compute: Callable[..., dict[str, float]]
    options: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""
    check: Callable[[Mapping[str, Any]], None] | None = None


@dataclass(frozen=True)
class CaptureEffect:
    """A capture effect of the rig (docs/DESIGN.md §3, §15): something of the real capture that the
    renders may include, described by what it needs from the rig and what it does to a render job.

    Every hook is optional except ``validate`` and ``describe``; the job calls the hooks of the
    rig's active effects in registration order.  The contexts (``job``, ``capture``) are the
    dataclasses of :mod:`pbrtex.capture`; ``settings`` is what ``validate`` returned.

    Attributes
    ----------
    name : str
        The rig TOML table ``[name]`` that switches it on (absent: off), and its key in the rig's
        ``capture_effects`` and in the manifest's ``capture_effects``.
    options : mapping
        The table's keys -> defaults (the option schema; a key not here is an error naming it).
    validate : callable
        ``validate(table, rig, check) -> settings``: the checked options (a frozen, picklable value);
        ``table`` holds known keys only, ``rig`` is the rig without its effects (for checks
        against its cameras and lights), ``check`` a :class:`pbrtex.rig.RigChecker` whose messages
        name the file and the key.  With ``table=False`` it is called for every rig with
        ``table=None`` and returns None when the effect is off.
    describe : callable
        ``describe(settings) -> str``: one line (the manifest's ``capture_effects`` method text, and
        what ``pbrtex render`` prints).
    table : bool
        False for an effect switched on by the rig's own keys instead of a table (inter-reflections:
        ``integrator = "path"``).
    summary : callable or None
        ``summary(settings or None, rig, textures or None) -> dict``: entries of the manifest's
        ``effects`` (called with None when the effect is off, so a reader sees every key).
    config : callable or None
        ``config(settings) -> JSON-able``: the table as the rig's ``to_dict`` (and so the render
        folder's fingerprint and the manifest's ``config``) records it; None: the settings themselves
        (a dataclass as a dict), or nothing for ``table=False``.
    scene : callable or None
        ``scene(render_settings, settings, texture or None) -> RenderSettings``: what it changes in
        the Mitsuba scene of a texture (:class:`pbrtex.geometry.RenderSettings`); ``texture`` is the
        texture's entry in the rig's catalogue (a :class:`pbrtex.textures.TextureSpec`).
    light : callable or None
        ``light(settings, tilt_deg) -> (r, g, b) or None``: factors of the light's strength for the
        image lit from ``tilt_deg`` (the effects' factors multiply; None: 1).
    image : callable or None
        ``image(radiance (H, W, 3), settings, capture) -> (H, W, 3)``: what it does to a rendered image
        (``capture.kind``: ``"image"`` for the photograph, with ``capture.rng``; ``"flat"`` for a
        flat field) before it is stored.
    products : callable or None
        ``products(settings, job) -> tuple of capture.Product``: files rendered with each image.
    render_product : callable or None
        ``render_product(name, settings, capture) -> dict channel -> (H, W)``.
    truth_maps : callable or None
        ``truth_maps(settings, job) -> {name: channels}``: the per-light truth maps it writes
        (``truth/<name>_eEEE_tTTT.exr``).
    truth : callable or None
        ``truth(name, settings, capture) -> dict channel -> (H, W)`` (a :class:`pbrtex.capture.TruthCapture`).
    method : callable or None
        ``method(name, settings, job) -> str``: the manifest's method text of its products and truth maps.
    note : callable or None
        ``note(name, settings, job) -> str``: appended to the method of a ground-truth map of the
        render (``height``, ``lit``, ...) whose meaning the effect changes ("" for none).
    record : callable or None
        ``record(settings, job, tilt_deg, light) -> dict``: fields added to an image's manifest record.
    seeds : callable or None
        ``seeds(settings) -> dict``: entries of the manifest's ``seeds``.
    """

    name: str
    options: Mapping[str, Any]
    validate: Callable[..., Any]
    describe: Callable[[Any], str]
    table: bool = True
    summary: Callable[..., dict[str, Any]] | None = None
    config: Callable[[Any], Any] | None = None
    scene: Callable[..., Any] | None = None
    light: Callable[..., Any] | None = None
    image: Callable[..., Any] | None = None
    products: Callable[..., Any] | None = None
    render_product: Callable[..., Any] | None = None
    truth_maps: Callable[..., Mapping[str, tuple[str, ...]]] | None = None
    truth: Callable[..., Any] | None = None
    method: Callable[..., str] | None = None
    note: Callable[..., str] | None = None
    record: Callable[..., dict[str, Any]] | None = None
    seeds: Callable[[Any], dict[str, str]] | None = None


class Registry(Generic[E]):
    """Name -> entry, in registration order.

    Parameters
    ----------
    kind : str
        What the entries are, for messages (``"prediction method"``).
    entry_type : type
        The entries' dataclass.
    reserved : iterable of str
        Names no entry may take (e.g. the thesis' own prediction rows).
    """

    def __init__(self, kind: str, entry_type: type, reserved: Iterable[str] = ()) -> None:
        self.kind = kind
        self.entry_type = entry_type
        self.reserved = frozenset(reserved)
        self._entries: dict[str, E] = {}

    def register(self, entry: E, *, replace: bool = False) -> E:
        """Add ``entry`` under ``entry.name`` (returns it)."""
        if not isinstance(entry, self.entry_type):
            raise RegistryError(f"{self.kind}: expected a {self.entry_type.__name__}, got {type(entry).__name__}")
        name = getattr(entry, "name")
        if not isinstance(name, str) or not name.isidentifier():
            raise RegistryError(f"{self.kind}: a name must be an identifier (letters, digits, '_'), got {name!r}")
        if name in self.reserved:
            raise RegistryError(f"{self.kind}: the name {name!r} is reserved ({', '.join(sorted(self.reserved))})")
        old = self._entries.get(name)
        if old is not None and old != entry and not replace:
            raise RegistryError(f"{self.kind} {name!r} is already registered (pass replace=True to redefine it)")
        self._entries[name] = entry
        return entry

    def unregister(self, name: str) -> None:
        """Remove an entry (tests and interactive sessions)."""
        self._entries.pop(name, None)

    def get(self, name: str) -> E:
        """The entry named ``name`` (RegistryError listing the registered names if none)."""
        load_plugins()
        try:
            return self._entries[name]
        except (KeyError, TypeError):
            raise RegistryError(f"unknown {self.kind} {name!r}; registered: {', '.join(self._entries) or 'none'}"
                                ) from None

    def check(self, names: Iterable[str], where: str) -> list[str]:
        """``names`` as a list, each registered (RegistryError naming ``where`` otherwise)."""
        load_plugins()
        out = list(names)
        bad = [n for n in out if n not in self._entries]
        if bad:
            raise RegistryError(f"{where}: unknown {self.kind}{'s' if len(bad) > 1 else ''} "
                                f"{', '.join(map(repr, bad))}; registered: {', '.join(self._entries) or 'none'}")
        return out

    def names(self) -> list[str]:
        """Registered names, in registration order."""
        load_plugins()
        return list(self._entries)

    def __contains__(self, name: object) -> bool:
        load_plugins()
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def items(self) -> list[tuple[str, E]]:
        load_plugins()
        return list(self._entries.items())


#: Prediction methods (rows and columns of Tables 6.1, 6.4, 6.7, 6.8).
PREDICTIONS: Registry[PredictionMethod] = Registry("prediction method", PredictionMethod)
#: Photometric-stereo methods (``config["cps"]["method"]``).
CPS_METHODS: Registry[CPSMethod] = Registry("photometric-stereo method", CPSMethod, reserved=("auto",))
#: Feature families (``config["recognition"]["features"]``).
FEATURE_FAMILIES: Registry[FeatureFamily] = Registry("feature family", FeatureFamily)
#: Capture effects (rig TOML tables).
CAPTURE_EFFECTS: Registry[CaptureEffect] = Registry("capture effect", CaptureEffect)


def register_prediction(name: str, fn: Callable[..., Any], *, shape: Callable[..., Any] | None = None,
                        description: str = "", replace: bool = False, **fields: Any) -> PredictionMethod:
    """Register a prediction method (:class:`PredictionMethod`; ``fields`` are its other fields,
    e.g. ``options=("psf",)``, ``label="dbl"``); returns the entry."""
    try:
        entry = PredictionMethod(name, fn, shape, description, **fields)
    except TypeError as exc:
        raise RegistryError(f"register_prediction({name!r}): {exc}") from None
    return PREDICTIONS.register(entry, replace=replace)


def register_cps(name: str, fn: Callable[..., Any], *, replace: bool = False, **needs: Any) -> CPSMethod:
    """Register a photometric-stereo method; ``needs`` are :class:`CPSMethod`'s other fields.

    ``options`` left out: the parameters of ``fn`` after the images and the lights (keyword-only
    ones included, ``*args`` / ``**kwargs`` not), less :data:`CPS_SOLVE_KEYWORDS`; e.g.
    ``fn(images, lights, *, level=1.0, white=None)`` takes the option ``level``.
    """
    if "options" not in needs and callable(fn):
        needs["options"] = _keyword_options(fn)
    try:
        entry = CPSMethod(name, fn, **needs)
    except TypeError as exc:
        raise RegistryError(f"register_cps({name!r}): {exc}") from None
    return CPS_METHODS.register(entry, replace=replace)


def _keyword_options(fn: Callable[..., Any]) -> tuple[str, ...]:
    params = list(inspect.signature(fn).parameters.values())
    out = []
    for i, p in enumerate(params):
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.name in CPS_SOLVE_KEYWORDS:
            continue
        if p.kind is p.KEYWORD_ONLY or (i >= 2 and p.kind is not p.POSITIONAL_ONLY):
            out.append(p.name)
    return tuple(out)


def register_features(name: str, fn: Callable[..., dict[str, float]], *, options: Mapping[str, Any] | None = None,
                      description: str = "", check: Callable[[Mapping[str, Any]], None] | None = None,
                      replace: bool = False) -> FeatureFamily:
    """Register a feature family (:class:`FeatureFamily`); returns the entry.  ``fn(image, valid,
    **options)`` is called with every option of ``options`` (the defaults updated by the config)."""
    return FEATURE_FAMILIES.register(FeatureFamily(name, fn, dict(options or {}), description, check),
                                     replace=replace)


def register_effect(entry: CaptureEffect | None = None, *, replace: bool = False, **fields: Any) -> CaptureEffect:
    """Register a capture effect: a :class:`CaptureEffect`, or its fields as keywords; returns the entry.

    ``register_effect(name="lamp_power", options={...}, validate=..., describe=..., light=...)``.
    """
    if entry is None:
        try:
            entry = CaptureEffect(**fields)
        except TypeError as exc:
            raise RegistryError(f"register_effect({fields.get('name')!r}): {exc}") from None
    elif fields:
        raise RegistryError("register_effect: pass a CaptureEffect or its fields, not both")
    if not callable(entry.validate) or not callable(entry.describe):
        raise RegistryError(f"capture effect {entry.name!r}: validate and describe must be callables")
    if not isinstance(entry.options, Mapping):
        raise RegistryError(f"capture effect {entry.name!r}: options must be a mapping of option -> default")
    return CAPTURE_EFFECTS.register(entry, replace=replace)


# ---------------------------------------------------------------------------- discovery

_lock = threading.RLock()
_loaded = False
_loading = False
_extra: list[str] = []


def _import_path(path: Path) -> None:
    name = "pbrtex_plugin_" + "".join(c if c.isalnum() else "_" for c in str(path.resolve()))
    if name in sys.modules:
        return
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise RegistryError(f"--plugin {path}: not an importable Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[name]
        raise


def _import_one(spec: str) -> None:
    p = Path(spec)
    if spec.endswith(".py") or p.suffix == ".py":
        if not p.is_file():
            raise RegistryError(f"--plugin {spec}: no such file")
        _import_path(p)
        return
    try:
        importlib.import_module(spec)
    except ModuleNotFoundError as exc:
        raise RegistryError(f"--plugin {spec}: cannot import it ({exc})") from None


def _builtin_modules() -> list[str]:
    import pkgutil

    try:
        pkg = importlib.import_module(BUILTIN_PACKAGE)
    except ModuleNotFoundError:
        return []
    return [f"{BUILTIN_PACKAGE}.{m.name}" for m in sorted(pkgutil.iter_modules(pkg.__path__), key=lambda m: m.name)
            if not m.name.startswith("_")]


def _entry_point_modules() -> list[str]:
    from importlib.metadata import entry_points

    return [ep.value.split(":")[0] for ep in entry_points(group=ENTRY_POINT_GROUP)]


def load_plugins(extra: Iterable[str] = ()) -> None:
    """Import the built-in plug-ins, the entry-point plug-ins (once) and ``extra`` (module names
    or ``.py`` paths; each once).  Idempotent; a plug-in that fails to import raises."""
    global _loaded, _loading
    with _lock:
        if not _loaded and not _loading:
            _loading = True
            try:
                for mod in _builtin_modules() + _entry_point_modules():
                    importlib.import_module(mod)
                _loaded = True
            finally:
                _loading = False
        for spec in extra:
            spec = str(spec)
            if spec in _extra:
                continue
            _import_one(spec)
            _extra.append(spec)


def loaded_plugins() -> list[str]:
    """The extra plug-ins :func:`load_plugins` imported (module names or paths), in order."""
    return list(_extra)


# ---------------------------------------------------------------------------- tilt estimators

#: The kinds of :class:`TiltEstimator`: the light's axis (tilt modulo π) or its sense along it.
TILT_KINDS: tuple[str, ...] = ("axis", "sense")


@dataclass(frozen=True)
class TiltEstimator:
    """An estimator of the light's tilt from one image (project issue 21; :mod:`pbrtex.tilt`).

    Attributes
    ----------
    name : str
        Registered name (``derivative_energy_axis``, ``skew_sense``, ...).
    kind : str
        ``"axis"``: ``fn(image (H, W[, 3]), valid (H, W) bool or None, **options) ->``
        :class:`pbrtex.tilt.AxisEstimate` (tilt in ``[0, π)`` radians, anisotropy, stderr,
        identifiable); ``"sense"``: ``fn(test_image, predicted_tau, predicted_tau_plus_180,
        valid=None, *, tilt, **options) ->`` :class:`pbrtex.tilt.SenseEstimate` (``sense`` +1 / −1
        / 0 = not identifiable, ``margin``, ``separation``).
    fn : callable
        The estimator.
    description : str
        One line for tables and listings.
    """

    name: str
    kind: str
    fn: Callable[..., Any]
    description: str = ""

    def __post_init__(self) -> None:
        if self.kind not in TILT_KINDS:
            raise RegistryError(f"tilt estimator {self.name!r}: kind must be one of {TILT_KINDS}, got {self.kind!r}")
        if not callable(self.fn):
            raise RegistryError(f"tilt estimator {self.name!r}: fn is not callable")


#: Tilt estimators (:mod:`pbrtex.tilt` registers its built-ins when it is imported).
TILT_ESTIMATORS: Registry[TiltEstimator] = Registry("tilt estimator", TiltEstimator)


def register_tilt(name: str, kind: str, fn: Callable[..., Any], *, description: str = "",
                  replace: bool = False) -> TiltEstimator:
    """Register a tilt estimator (:class:`TiltEstimator`) of ``kind`` ``"axis"`` or ``"sense"``;
    returns the entry."""
    return TILT_ESTIMATORS.register(TiltEstimator(name, kind, fn, description), replace=replace)


# ---------------------------------------------------------------------------- surface recoveries

@dataclass(frozen=True)
class SurfaceMethod:
    """A recovery of the near surface (heights and albedo) from a photometric-stereo result: what the
    rendered prediction renders (``config["render_prediction"]["height_method"]``).

    Attributes
    ----------
    name : str
        Registered name (``poisson``, ``frankot_chellappa``: :mod:`pbrtex.surface`; ``shadowfit``:
        :mod:`pbrtex.plugins.prediction_shadowfit`).
    fn : callable
        ``fn(result, footprint) ->`` :class:`pbrtex.surface.RecoveredSurface`: ``result`` a
        :class:`pbrtex.cps.CPSResult` of ``(H, W)`` pixels, ``footprint`` the pixel size in world units
        (> 0); heights in world units, albedo ``(H, W, 3)`` in image units.
    description : str
        One line for tables and listings.
    code : tuple of str
        Modules whose source reaches the result (the cache's code version, besides :attr:`fn`'s own).
    """

    name: str
    fn: Callable[..., Any]
    description: str = ""
    code: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise RegistryError(f"surface recovery {self.name!r}: fn is not callable")


#: Surface recoveries (:mod:`pbrtex.surface` registers the integrators when it is imported).
SURFACE_METHODS: Registry[SurfaceMethod] = Registry("surface recovery", SurfaceMethod)


def register_surface(name: str, fn: Callable[..., Any], *, description: str = "", code: Iterable[str] = (),
                     replace: bool = False) -> SurfaceMethod:
    """Register a surface recovery (:class:`SurfaceMethod`); returns the entry."""
    return SURFACE_METHODS.register(SurfaceMethod(name, fn, description, tuple(code)), replace=replace)
