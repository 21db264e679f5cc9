"""Plug-in registries: prediction methods, photometric-stereo methods, feature families and
capture effects (docs/DESIGN.md §9).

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


@dataclass(frozen=True)
class CPSMethod:
    """A photometric-stereo method.

    Attributes
    ----------
    name : str
        Selected by ``{"cps": {"method": name}}``.
    solve : callable
        ``solve(images (K, H, W, 3), lights (K, 3), **options) -> CPSResult``.
    options : tuple of str
        The options (keyword arguments) it accepts from a config.
    min_lights, max_lights : int, int or None
        The numbers of lights K it takes (``max_lights=None``: any K ≥ ``min_lights``).
    needs_white : bool
        Whether it is given the white level of the images (keyword ``white``).
    uses_saturation_mask : bool
        Whether it takes the known saturated pixel-images (keyword ``saturated_mask``
        ``(K, H, W)`` bool): the evaluation then passes the masks recorded on import, else it
        sets such pixels NaN itself.
    noise_model : bool
        Whether it takes a noise model or estimate (keyword ``noise``).
    halo : int
        Pixels of neighbourhood it reads around each solved pixel (0: per-pixel), so a caller
        that solves in blocks overlaps them by this much.
    description : str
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
        Default options (each a plain value), overridable by the config.
    description : str
    """

    name: str
    compute: Callable[..., dict[str, float]]
    options: Mapping[str, Any] = field(default_factory=dict)
    description: str = ""


@dataclass(frozen=True)
class CaptureEffect:
    """A capture effect of the rig (docs/DESIGN.md §3): something of the real capture that the
    renders may include.

    Attributes
    ----------
    name : str
        The rig TOML table ``[name]`` that switches it on (absent: off).
    options : mapping
        Option name -> default; an option the table gives that is not here is an error.
    validate : callable
        ``validate(table: Mapping) -> Any``: the checked options (raises ValueError naming the
        key); the result is what the other hooks receive as ``settings``.
    scene : callable or None
        ``scene(scene_dict, settings, *, texture, distance, light) -> scene_dict``: what it
        adds to (or changes in) the Mitsuba scene description of one image.
    image : callable or None
        ``image(image (H, W, 3), settings, *, texture, distance, light, rng) -> image``: what it
        does to a rendered image (linear radiance) before it is stored.
    truth_maps : mapping
        Truth map name -> channel names that it writes (``truth/<name>.exr``).
    truth : callable or None
        ``truth(settings, *, texture, distance, lights, view) -> dict[name, ndarray]``.
    describe : callable
        ``describe(settings) -> str``: the manifest's method text.
    """

    name: str
    options: Mapping[str, Any]
    validate: Callable[[Mapping[str, Any]], Any]
    describe: Callable[[Any], str]
    scene: Callable[..., Any] | None = None
    image: Callable[..., Any] | None = None
    truth_maps: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    truth: Callable[..., Any] | None = None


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
    """Register a photometric-stereo method; ``needs`` are :class:`CPSMethod`'s other fields."""
    try:
        entry = CPSMethod(name, fn, **needs)
    except TypeError as exc:
        raise RegistryError(f"register_cps({name!r}): {exc}") from None
    return CPS_METHODS.register(entry, replace=replace)


def register_features(name: str, fn: Callable[..., dict[str, float]], *, options: Mapping[str, Any] | None = None,
                      description: str = "", replace: bool = False) -> FeatureFamily:
    """Register a feature family (:class:`FeatureFamily`); returns the entry."""
    return FEATURE_FAMILIES.register(FeatureFamily(name, fn, dict(options or {}), description), replace=replace)


def register_effect(entry: CaptureEffect, *, replace: bool = False) -> CaptureEffect:
    """Register a capture effect (:class:`CaptureEffect`); returns it."""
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
