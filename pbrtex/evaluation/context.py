"""The shared state of one evaluation run: :class:`Context`.

The context caches what several experiments share, above all the
photometric-stereo result of each texture and distance (:meth:`Context.cps`),
computed once from the images whose role is ``photometric`` and reused by
every experiment, prediction and recognition alike.

Every image an experiment sees (:meth:`Context.image`) is calibrated by
:func:`pbrtex.calibration.calibrate` — corrected by the flat field of its light
(``config["flatfield"]``), divided by its light colour, NaN outside the region
mask — and photometric stereo solves :func:`pbrtex.calibration.photometric_set`:
the same code path as a research script's (the module docstring of
:mod:`pbrtex.calibration` says what each step does).  Photometric stereo solves
only inside the region (outside: code 70, invalid, so every measure built on its
validity leaves those pixels out, and the NaN images leave them out of the others).

Across runs
    The memo kinds registered in :data:`PERSISTED` (photometric stereo, predictions, rendered
    predictions, recovered surfaces, feature vectors: :mod:`.persist`, :mod:`.rendered`) are read
    from the run's store (:attr:`Context.store`, :mod:`pbrtex.cache`) where an earlier run with
    the same inputs, config parts and code stored them, and stored when computed
    (docs/DESIGN.md §15).

Requirements
    ``Experiment.requires`` is a set of tokens a texture must satisfy to take
    part: a distance label (``"A"``, ``"B"``, ``"C"``: the texture has
    photometric and test images at that label), ``"truth"`` (ground-truth
    normal, gradient and albedo maps at every required label) or an image
    role (``"reference"``: images of that role at every required label).
    Textures that do not qualify are left out with a message; an experiment
    no texture qualifies for is skipped with a message saying why.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from .. import cache as _store
from .. import calibration
from .. import cps as _cps
from .. import registry
from ..conventions import elevation_key_deg, light_key_deg
from ..datasets import Dataset
from ..io import PbrtexIOError
from .config import make_config
from .experiments import EXPERIMENTS

__all__ = ["Context", "Failed", "fresh", "identity_progress", "find_key", "LOCAL_KINDS", "FIGURE_KINDS",
           "TRUTH_MAPS", "ROLES", "PERSISTED", "register_persisted"]

#: The ground-truth maps every ``"truth"`` requirement needs.
TRUTH_MAPS = ("normal", "gradient", "albedo")
#: Image roles a requirement may name.
ROLES = ("photometric", "test", "reference")


def identity_progress(iterable: Iterable[Any], **_: Any) -> Iterable[Any]:
    """The progress callback that shows nothing: returns ``iterable``."""
    return iterable


def find_key(obj: Any, key: str) -> Any:
    """The value of the first ``key`` found in a nested mapping (depth first), None if none."""
    if isinstance(obj, Mapping):
        if key in obj:
            return obj[key]
        for v in obj.values():
            r = find_key(v, key)
            if r is not None:
                return r
    return None


class Failed:
    """A memoised computation that raised a ValueError or PbrtexIOError (bad or unusable
    data): every later request raises a copy of the same error."""

    __slots__ = ("error",)

    def __init__(self, error: BaseException) -> None:
        self.error = fresh(error)  # no traceback: it would keep the failed computation's arrays alive

    def __reduce__(self) -> tuple:
        return (Failed, (self.error,))

    def raise_(self) -> None:
        raise fresh(self.error)


def fresh(error: BaseException) -> BaseException:
    """A copy of an exception without traceback (the same type and message)."""
    try:
        return copy.copy(error).with_traceback(None)
    except Exception:  # noqa: BLE001 - an exception type whose arguments do not round-trip
        return type(error)(str(error)) if isinstance(error, (ValueError, RuntimeError)) else error


#: Memo kinds a texture job keeps to itself: inputs and intermediates only its own stages use
#: (``ren_lru`` holds loaded Mitsuba scenes, ``recovered`` the integrated heights; ``note_once``
#: is merged through the messages, see :class:`TextureOutput`).
LOCAL_KINDS = frozenset({"image", "flat", "truth", "naive", "region", "ren_lru", "recovered", "note_once"})
#: Memo kind -> ``key(ctx, memo_key) -> str | None``: the :func:`pbrtex.cache.stage_key` of a memo entry
#: that persists across runs in the run's store (:attr:`Context.store`; None: this entry does not).  The
#: modules that compute a kind register it (:func:`register_persisted`; :mod:`.persist`, :mod:`.rendered`).
PERSISTED: dict[str, Callable[["Context", tuple], str | None]] = {}


def register_persisted(kind: str, key: Callable[["Context", tuple], str | None]) -> None:
    """Persist memo ``kind`` across runs (docs/DESIGN.md §15): ``key(ctx, memo_key)`` gives the entry's
    :func:`pbrtex.cache.stage_key` from everything the value depends on (the input files' hashes, the
    config parts that reach it, the code version of its stage, its parents' keys), or None where it
    cannot say (the value is then computed as without a store).  Replaces an earlier registration."""
    if not isinstance(kind, str) or not callable(key):
        raise TypeError(f"register_persisted: expected a kind name and a callable, got {kind!r}, {key!r}")
    PERSISTED[kind] = key


#: Memo kinds only figures ask for again: a texture job returns them for figure textures only.
FIGURE_KINDS = frozenset({"cps", "surface", "pred_shape", "ren_cps"})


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
    store : pbrtex.cache.Cache
        The cache across runs (default :class:`~pbrtex.cache.NullCache`: none).  :meth:`memo` and
        :meth:`recall` read and write the kinds of :data:`PERSISTED` there; values only, and only
        those whose computation logged nothing (a hit would lose the message).
    """

    dataset: Dataset
    config: dict[str, Any] = field(default_factory=lambda: make_config(None))
    progress: Callable[..., Iterable[Any]] = identity_progress
    textures: list[str] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    logger: Callable[[str], None] | None = None
    experiments: tuple[str, ...] = ()
    cache_images: bool = False
    once: dict[int, str] = field(default_factory=dict, repr=False)
    store: _store.Cache = field(default_factory=_store.NullCache, repr=False)
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False)
    _keys: dict[Any, str | None] = field(default_factory=dict, repr=False)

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
        """``compute()`` once per ``key`` for this run; for a kind of :data:`PERSISTED`, read from
        :attr:`store` if an earlier run stored it, else computed and stored.

        A ``compute`` that raises ValueError or :class:`~pbrtex.io.PbrtexIOError` (bad or
        unusable data) is not run again: later requests raise the same error (failures are
        not stored).
        """
        try:
            v = self._cache[key]
        except KeyError:
            skey = self.stage_key(key)
            v = self._stored(skey)
            if v is not _store.MISSING:
                self._cache[key] = v
                return v
            try:
                v = self._compute_and_store(skey, compute)
            except (ValueError, PbrtexIOError) as exc:
                self._cache[key] = Failed(exc)
                raise
            self._cache[key] = v
            return v
        if isinstance(v, Failed):
            v.raise_()
        return v

    def recall(self, key: tuple, compute: Callable[[], Any]) -> Any:
        """The stored value of a :data:`PERSISTED` kind's ``key``, else ``compute()`` (stored): like
        :meth:`memo` but not kept in this run's memo (values too large to keep, asked for once)."""
        skey = self.stage_key(key)
        v = self._stored(skey)
        return v if v is not _store.MISSING else self._compute_and_store(skey, compute)

    def restore(self, key: tuple) -> bool:
        """Memoise the stored value of a :data:`PERSISTED` kind's ``key`` if an earlier run stored it;
        whether it did (a value computed by several memo keys at once: :meth:`store_value`)."""
        v = self._stored(self.stage_key(key))
        if v is _store.MISSING:
            return False
        self._cache[key] = v
        return True

    def _stored(self, skey: str | None) -> Any:
        """The store's value of store key ``skey`` (MISSING: none, or ``skey`` None)."""
        return _store.MISSING if skey is None else self.store.get(skey)

    def store_value(self, key: tuple, value: Any) -> None:
        """Store ``value`` as a :data:`PERSISTED` kind's ``key`` (nothing if it does not persist); the
        caller decides that its computation logged nothing (see :meth:`memo`)."""
        skey = self.stage_key(key)
        if skey is not None:
            self.store.put(skey, value)

    def _compute_and_store(self, skey: str | None, compute: Callable[[], Any]) -> Any:
        n0 = len(self.messages)
        v = compute()
        if skey is not None and len(self.messages) == n0:
            self.store.put(skey, v)
        return v

    def stage_key(self, key: Any) -> str | None:
        """The store key of memo ``key`` (:data:`PERSISTED`), None if it does not persist or the store is
        off; computed once per run.  A key function that meets bad data (ValueError, PbrtexIOError)
        gives None: the computation meets the error itself."""
        if not (self.store.enabled and isinstance(key, tuple) and key and key[0] in PERSISTED):
            return None
        try:
            return self._keys[key]
        except KeyError:
            pass
        try:
            skey = PERSISTED[key[0]](self, key)
        except (ValueError, PbrtexIOError):
            skey = None
        self._keys[key] = skey
        return skey

    def input_key(self, tag: tuple, make: Callable[[], str | None]) -> str | None:
        """A store key that is no entry's but the parent of several (e.g. the images of a texture and
        distance, :mod:`.persist`): ``make()`` once per run and ``tag``."""
        k = ("input", *tag)
        if k not in self._keys:
            self._keys[k] = make()
        return self._keys[k]

    def cached(self, key: Any) -> bool:
        """Whether ``key`` is memoised (a value or an error)."""
        return key in self._cache

    def put(self, key: Any, value: Any = None, error: BaseException | None = None) -> None:
        """Memoise ``value`` for ``key`` (or the ``error`` later requests raise)."""
        self._cache[key] = Failed(error) if error is not None else value

    def export(self, *, figures: bool, exclude: Iterable[Any] = ()) -> dict[Any, Any]:
        """The memo entries worth returning from a texture job: all but :data:`LOCAL_KINDS`,
        :data:`FIGURE_KINDS` unless ``figures``, and the keys in ``exclude``."""
        skip = set(exclude)
        return {k: v for k, v in self._cache.items()
                if k not in skip and not (isinstance(k, tuple) and k and (
                    k[0] in LOCAL_KINDS or (not figures and k[0] in FIGURE_KINDS)))}

    def clear_cache(self) -> None:
        """Forget every memoised value (the store keeps its entries)."""
        self._cache.clear()
        self._keys.clear()

    def entries(self) -> dict[Any, Any]:
        """A shallow copy of the memo (what :attr:`Experiment.shared` computed, for the texture jobs)."""
        return dict(self._cache)

    def merge(self, entries: dict[Any, Any]) -> None:
        """Add memo entries (a texture job's, or the client's shared ones)."""
        self._cache.update(entries)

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
            out = [x for x in out if elevation_key_deg(x[0]) == elevation_key_deg(e)]
        return out

    def image(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """Linear RGB image ``(H, W, 3)`` float64, flat-field corrected and divided by its light colour,
        NaN outside the region mask (a new array on every call): :func:`pbrtex.calibration.calibrate`.

        Without flat fields, a recorded colour or a region mask this is the image as stored.
        """
        return self.calibrated(texture, distance, elevation_deg, tilt_deg,
                               self.stored(texture, distance, elevation_deg, tilt_deg))

    def stored(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """The image as stored, float64 (a new array on every call); with ``cache_images`` the stored
        float32 image is read once and kept (the calibration applies on the way out)."""
        if not self.cache_images:
            return np.asarray(self.dataset.image(texture, distance, tilt_deg, elevation_deg), np.float64)
        stored = self.memo(("image", texture, distance, *light_key_deg(elevation_deg, tilt_deg)),
                           lambda: self.dataset.image(texture, distance, tilt_deg, elevation_deg))
        return np.array(stored, np.float64)

    def calibrated(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float,
                   image: np.ndarray) -> np.ndarray:
        """:func:`pbrtex.calibration.calibrate` of a stored image with this run's flat-field correction
        (``config["flatfield"]``) and region mask."""
        return calibration.calibrate(image, self.dataset, texture, distance, elevation_deg, tilt_deg,
                                     correction=self.flatfield(texture, distance),
                                     gain=lambda e, t: self.flat_gain(texture, distance, e, t),
                                     region=self.region(texture, distance))

    def light_colour(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """``(3,)`` colour and relative strength of an image's light (:func:`pbrtex.calibration.light_colour`):
        after a flat-field correction the correction's, else the recorded one (white if none)."""
        return calibration.light_colour(self.dataset, texture, distance, elevation_deg, tilt_deg,
                                        self.flatfield(texture, distance))

    def _read_flat(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray | None:
        def read() -> np.ndarray | None:
            return self.dataset.flat_field(texture, distance, tilt_deg, elevation_deg)

        if not self.cache_images:
            return read()
        return self.memo(("flat", texture, distance, *light_key_deg(elevation_deg, tilt_deg)), read)

    def flat_gain(self, texture: str, distance: str, elevation_deg: float, tilt_deg: float) -> np.ndarray:
        """``G = flat / sin ε`` of an image's light (:func:`pbrtex.calibration.light_gain`); with
        ``cache_images`` the stored flat field is read once and kept, like the images."""
        return calibration.light_gain(self.dataset, texture, distance, elevation_deg, tilt_deg,
                                      read_flat=self._read_flat)

    def flatfield(self, texture: str, distance: str) -> calibration.Correction | None:
        """Per image ``(normaliser N, colour N/s)`` of the flat-field correction
        (:func:`pbrtex.calibration.flatfield_correction`), None without one (cached)."""
        return self.memo(("flatfield", texture, distance), lambda: calibration.flatfield_correction(
            self.dataset, texture, distance, self.config.get("flatfield", "common"),
            gain=lambda e, t: self.flat_gain(texture, distance, e, t)))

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

        From :func:`pbrtex.calibration.photometric_set` (the images of role ``photometric``
        calibrated, their recorded lights, the region mask as ``mask``, the saturated pixel-images)
        with the options ``config["cps"]``.  A method that takes the saturated pixel-images is given
        them (``saturated_mask``: the masks recorded on import, else the threshold
        ``config["cps"]["saturated"]`` on the stored values) and its own threshold is switched off,
        since the calibrated values are white-balanced, not what the sensor clipped.  Which method
        takes them is its registry entry's :attr:`pbrtex.registry.CPSMethod.uses_saturation_mask`
        (and whether it has the option ``saturated``: :attr:`~pbrtex.registry.CPSMethod.options`),
        for the method :func:`pbrtex.cps.resolve_method` resolves ``"auto"`` to.
        """
        def compute() -> _cps.CPSResult:
            ps = calibration.photometric_set(self.dataset, texture, distance, self.config,
                                             read_image=self.stored, read_flat=self._read_flat,
                                             correction=self.flatfield(texture, distance),
                                             region=self.region(texture, distance))
            opts = dict(self.config["cps"])
            method = _cps.resolve_method(opts.pop("method", "auto"), len(ps.lights))
            desc = registry.CPS_METHODS.get(method)
            sat = None
            if desc.uses_saturation_mask:
                sat = ps.saturated
                if "saturated" in desc.options:
                    opts["saturated"] = np.inf  # the masks say it; the balanced values are not what was clipped
            return _cps.solve(ps.images, ps.lights, method=method, mask=ps.mask, saturated_mask=sat, **opts)

        return self.memo(("cps", texture, distance), compute)

    def has_truth(self, texture: str, distance: str) -> bool:
        """Whether normal, gradient and albedo truth maps exist at a distance."""
        names = {r.get("name") for r in self.dataset.records(texture, distance) if r.get("kind") == "truth"}
        return all(n in names for n in TRUTH_MAPS)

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
        e = find_key(self.dataset.manifest.get("config", {}), "irradiance")
        if isinstance(e, (int, float)) and e > 0:
            return float(e) / np.pi
        return 1.0

    # --------------------------------------------------------- requirements
    def missing(self, texture: str, requires: Iterable[str]) -> list[str]:
        """Why a texture does not meet ``requires`` (empty list: it does)."""
        req = set(requires)
        have = self.labels(texture)
        labels = sorted(r for r in req if r not in ("truth", *ROLES))
        why = []
        for d in labels:
            if d not in have:
                why.append(f"no distance {d} (has {', '.join(have) or 'none'})")
                continue
            if len(self.images(texture, d, "photometric")) < 3:
                why.append(f"fewer than 3 photometric images at {d}")
            if not self.images(texture, d, "test"):
                why.append(f"no test images at {d}")
        for role in sorted(req & set(ROLES)):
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


