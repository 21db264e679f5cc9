"""The synthetic capture rig: a validated, frozen description loaded from TOML.

A rig file (``scenes/default.toml``, ``scenes/thesis.toml``) says which
textures to render, with which cameras, lights and Mitsuba settings.
Degrees exist only here, at the configuration boundary (``*_deg`` fields);
:meth:`Rig.light_vector` converts to the library's radians-based light vectors.

Geometry (docs/DESIGN.md §3): the cameras look straight down at the surface plane.
The nearest camera (relative distance 1) has a pixel footprint of
``footprint`` world units; a camera at relative distance k has the same optics
(same image size and field of view), so its footprint is ``k·footprint``.
For the perspective camera the absolute distance of the near camera is
``d_near = H·footprint / 2 / tan(fov/2)``; the orthographic option emulates the
same footprints (a telecentric camera whose view grows with k) without
perspective parallax.

Textures come from one catalogue: the packaged ``textures.toml`` unless the key ``catalogue``
names another (relative to the rig file; an override: to the current folder).  The rig loads
it once and carries it; every stage asks the rig (:meth:`Rig.texture_spec`).  To add textures
(a ``file`` texture of a measured surface, say), copy the packaged catalogue and name the copy.

Every value is checked on loading; unknown keys are rejected.  Errors are
:class:`RigError` (a ``ValueError``) with a one-line message naming the file
and the key.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from dataclasses import asdict, dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping

import numpy as np
from numpy.typing import NDArray

from . import render
from .geometry import RenderSettings
from .registry import CAPTURE_EFFECTS
from .conventions import image_key, light_vector

if TYPE_CHECKING:  # pragma: no cover - typing only
    from .textures import TextureSpec

__all__ = [
    "RigError",
    "RigChecker",
    "Rig",
    "wrap_deg",
    "tilt_entry",
    "cosine_law",
    "load_rig",
    "default_rig_path",
    "CAMERAS",
    "INTEGRATORS",
    "VARIANTS",
    "SAMPLERS",
    "CAMERA_SAMPLES",
]

CAMERAS = ("perspective", "orthographic")
INTEGRATORS = ("direct", "path")
VARIANTS = (*render.VARIANTS, "auto")
SAMPLERS = ("multijitter", "stratified", "independent")
#: ``camera_samples``: the images of one (texture, distance) take the same camera samples (one Mitsuba
#: seed per job; with the direct integrator the camera rays are traced once), or each its own.
CAMERA_SAMPLES = ("shared", "per_light")
ROLES = ("photometric", "test", "reference")


class RigError(ValueError):
    """A rig file or override has a bad, missing or unknown value."""


@dataclass(frozen=True)
class Rig:
    """A validated capture rig (see ``scenes/default.toml`` for every key).

    ``truth_samples`` sets the sampled parts of the exact ground truth
    (:func:`pbrtex.truth.footprint_truth`): chords per pixel width of the lit
    maps and the least rays per axis of perspective fold pixels; the
    geometric truth maps are exact whatever its value.  (Renders made before
    the exact truth used it as rays per pixel per axis of a ray-cast estimate;
    rig files keep loading unchanged.)

    Capture effects (docs/DESIGN.md §15) are registered entries
    (:data:`pbrtex.registry.CAPTURE_EFFECTS`, the built-in ones in :mod:`pbrtex.plugins`):
    each is off unless its table ``[name]`` is given (or, for an effect without a table,
    the rig's own keys switch it on: inter-reflections with ``integrator = "path"``).
    ``capture_effects`` maps the active effects' names to their validated settings;
    ``rig.<name>`` reads them too (None when off), e.g. ``rig.sensor``.
    :meth:`effects` summarises them for the manifest.

    ``catalogue``: the absolute path of the rig's texture catalogue (None: the packaged one);
    ``texture_specs``: that catalogue as loaded (id -> :class:`pbrtex.textures.TextureSpec`, in file
    order), ``catalogue_sha256``: its file's SHA-256 (neither a rig key).
    """

    name: str
    textures: tuple[str, ...]
    image_size: tuple[int, int]
    footprint: float
    distances: dict[str, float]
    camera: str
    fov_deg: float
    elevation_deg: float
    photometric_tilts_deg: tuple[float, ...]
    test_tilts_deg: tuple[float, ...]
    reference_tilts_deg: tuple[float, ...]
    spp: int
    sampler: str
    camera_samples: str
    mesh_oversampling: int
    integrator: str
    max_depth: int
    variant: str
    seed: int
    truth_samples: int
    irradiance: float
    margin: float
    capture_effects: dict[str, Any] = field(default_factory=dict)
    catalogue: str | None = None
    texture_specs: dict[str, "TextureSpec"] = field(default_factory=dict, repr=False)
    catalogue_sha256: str = field(default="", repr=False)

    def __getattr__(self, name: str) -> Any:
        # rig.<effect name>: the settings of a registered capture effect, None when it is off
        if name.startswith("__"):
            raise AttributeError(name)
        on = self.__dict__.get("capture_effects")
        if on is not None and name in CAPTURE_EFFECTS:
            return on.get(name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def effect(self, name: str) -> Any:
        """The settings of the capture effect ``name`` (None when off; RegistryError if unknown)."""
        CAPTURE_EFFECTS.get(name)
        return self.capture_effects.get(name)

    # ----------------------------------------------------------------- textures
    def texture_spec(self, texture: str) -> "TextureSpec":
        """The entry of ``texture`` in the rig's catalogue (RigError naming the catalogue if it has none)."""
        try:
            return self.texture_specs[texture]
        except KeyError:
            raise RigError(f"{self.catalogue_path()}: unknown texture id {texture!r}; valid ids: "
                           f"{', '.join(self.texture_specs)}") from None

    def catalogue_path(self) -> Path:
        """The texture catalogue file of the rig (the packaged one when the rig names none)."""
        from .textures import default_catalogue_path  # local: textures imports nothing from here

        return Path(self.catalogue) if self.catalogue is not None else default_catalogue_path()

    # ------------------------------------------------------------------ geometry
    def _ratio(self, label: str) -> float:
        try:
            return self.distances[label]
        except KeyError:
            raise RigError(f"unknown distance label {label!r}; valid: {list(self.distances)}") from None

    @property
    def labels(self) -> tuple[str, ...]:
        """Distance labels, nearest first."""
        return tuple(self.distances)

    @property
    def spacing(self) -> float:
        """Mesh / surface sample spacing: ``footprint / mesh_oversampling`` world units."""
        return self.footprint / self.mesh_oversampling

    def ratio(self, label: str) -> float:
        """Distance of ``label`` relative to the nearest camera (``d/d_near``)."""
        return self._ratio(label) / next(iter(self.distances.values()))

    def view_offsets(self) -> dict[tuple[str, str], tuple[float, float]]:
        """Where each nearer view starts inside each farther image, in far pixels.

        Cameras share the optical axis, so the near view (``H/k`` far pixels,
        ``k = d_far/d_near``) sits centred in the far image, starting at
        ``((H − H/k)/2, (W − W/k)/2)``.  Only integral offsets put the near
        view's far-pixel grid (:mod:`pbrtex.resample`) on the far camera's
        pixels; a fractional one leaves a sub-pixel misalignment that an integer
        registration cannot remove.

        Returns
        -------
        dict of (near, far) label pairs -> (row, col) offsets
        """
        h, w = self.image_size
        out = {}
        labels = self.labels
        for i, near in enumerate(labels):
            for far in labels[i + 1:]:
                k = self.ratio(far) / self.ratio(near)
                out[(near, far)] = ((h - h / k) / 2.0, (w - w / k) / 2.0)
        return out

    def misaligned_views(self, tol: float = 1e-6) -> list[str]:
        """Human-readable list of the view offsets that are not whole far pixels."""
        return [f"{n}->{f} starts at ({r:g}, {c:g}) far pixels"
                for (n, f), (r, c) in self.view_offsets().items()
                if abs(r - round(r)) > tol or abs(c - round(c)) > tol]

    def footprint_at(self, label: str) -> float:
        """Pixel footprint (world units) of the camera at ``label``."""
        return self.footprint * self.ratio(label)

    def camera_distance(self, label: str) -> float:
        """Absolute camera height above the surface plane (world units).

        ``d = H·footprint / 2 / tan(fov/2) · ratio(label)``; for the
        orthographic camera the same value is used to place the camera.
        """
        h = self.image_size[0]
        d_near = h * self.footprint / 2.0 / math.tan(math.radians(self.fov_deg) / 2.0)
        return d_near * self.ratio(label)

    def view_size(self, label: str) -> tuple[float, float]:
        """``(height, width)`` in world units of the surface seen at ``label``."""
        f = self.footprint_at(label)
        return (self.image_size[0] * f, self.image_size[1] * f)

    def surface_size(self) -> tuple[float, float]:
        """``(height, width)`` world units of surface to build: farthest view + 2·margin."""
        vh, vw = self.view_size(self.labels[-1])
        return (vh + 2 * self.margin, vw + 2 * self.margin)

    # -------------------------------------------------------------------- lights
    def lights(self) -> list[tuple[float, tuple[str, ...]]]:
        """Unique tilts (degrees, in [0, 360)) with their roles, sorted by tilt.

        Returns
        -------
        list of (tilt_deg, roles)
            ``roles`` is a tuple drawn from ``("photometric", "test",
            "reference")`` in that order.
        """
        roles: dict[float, list[str]] = {}
        for role, tilts in zip(ROLES, (self.photometric_tilts_deg, self.test_tilts_deg,
                                       self.reference_tilts_deg)):
            for t in tilts:
                key = wrap_deg(t)
                roles.setdefault(key, [])
                if role not in roles[key]:
                    roles[key].append(role)
        return [(t, tuple(r for r in ROLES if r in roles[t])) for t in sorted(roles)]

    def light_vector(self, tilt_deg: float) -> NDArray[np.float64]:
        """Unit light vector L (surface → light) for a tilt at the rig's elevation."""
        return light_vector(np.radians(tilt_deg), np.radians(self.elevation_deg))

    def image_key(self, tilt_deg: float) -> str:
        """File stem ``eEEE_tTTT`` of the image lit from ``tilt_deg``."""
        return image_key(np.radians(self.elevation_deg), np.radians(tilt_deg))

    def render_settings(self, texture: str | None = None) -> RenderSettings:
        """The :class:`pbrtex.geometry.RenderSettings` of the rig, with every active effect's ``scene``
        hook applied (for ``texture``: its own values of an effect, e.g. its specular reflection; the
        hook receives the texture's entry in the rig's catalogue, :meth:`texture_spec`)."""
        st = RenderSettings(spp=int(self.spp), sampler=self.sampler, integrator=self.integrator,
                            max_depth=int(self.max_depth), irradiance=float(self.irradiance))
        spec = None if texture is None else self.texture_spec(texture)
        for name, entry in CAPTURE_EFFECTS.items():
            if name in self.capture_effects and entry.scene is not None:
                st = entry.scene(st, self.capture_effects[name], spec)
        return st

    def effects(self, textures: list[str] | None = None) -> dict[str, Any]:
        """Which capture effects are on (the manifest's ``effects``): every registered effect's
        ``summary`` (off: its None/False values), with per-texture values for ``textures``."""
        out: dict[str, Any] = {}
        for name, entry in CAPTURE_EFFECTS.items():
            if entry.summary is not None:
                out.update(entry.summary(self.capture_effects.get(name), self, textures))
        return out

    # ---------------------------------------------------------------- manifests
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict of every rig key (tuples become lists; ``catalogue`` the absolute path or
        None), each active effect's table under its name (its ``config``); an effect that is off is
        left out."""
        d: dict[str, Any] = {}
        for f in fields(self):
            if f.name in _NOT_KEYS:
                continue
            v = getattr(self, f.name)
            d[f.name] = list(v) if isinstance(v, tuple) else v
        d["distances"] = dict(self.distances)
        for name, entry in CAPTURE_EFFECTS.items():
            if name not in self.capture_effects:
                continue
            s = self.capture_effects[name]
            if entry.config is not None:
                d[name] = _jsonable(entry.config(s))
            elif entry.table:
                d[name] = _jsonable(asdict(s) if is_dataclass(s) else s)
        return d


def _jsonable(v: Any) -> Any:
    """Tuples as lists, recursively (so that a dict written back validates to the same rig)."""
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, Mapping):
        return {k: _jsonable(x) for k, x in v.items()}
    return v


# --------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------

def default_rig_path() -> Path:
    """The packaged default rig, ``pbrtex/data/default.toml`` (wherever pbrtex is installed).

    ``scenes/default.toml`` of the source tree is a byte-identical copy, for reading.
    """
    return Path(str(resources.files("pbrtex") / "data" / "default.toml"))


#: Defaults for keys a rig file may omit (docs/DESIGN.md §3).  ``name`` defaults to the file stem.
DEFAULTS: dict[str, Any] = {
    "textures": "all",
    "image_size": [96, 96],
    "footprint": 0.01,
    "distances": {"A": 1.0, "B": 1.5, "C": 2.0},
    "camera": "perspective",
    "fov_deg": 30.0,
    "elevation_deg": 55.0,
    "photometric_tilts_deg": [0.0, 90.0, 180.0, 270.0],
    "test_tilts_deg": [float(t) for t in range(0, 360, 30)],
    "reference_tilts_deg": [10.0, 100.0, 190.0, 280.0],
    "spp": 32,
    "sampler": "multijitter",
    "camera_samples": "shared",
    "mesh_oversampling": 2,
    "integrator": "direct",
    "max_depth": 2,
    "variant": "auto",
    "seed": 0,
    "truth_samples": 4,
    "irradiance": math.pi,
    "margin": 0.25,
    "catalogue": None,
}

#: Fields of :class:`Rig` that are no rig keys: the effects' settings, the loaded catalogue and its hash.
_NOT_KEYS = frozenset({"capture_effects", "texture_specs", "catalogue_sha256"})

#: The rig's own keys (the capture effects' tables come from :data:`pbrtex.registry.CAPTURE_EFFECTS`).
_RIG_KEYS = {f.name for f in fields(Rig)} - _NOT_KEYS


def _effect_tables() -> dict[str, Any]:
    """Registered capture effects switched on by a rig table, by table name."""
    return {name: e for name, e in CAPTURE_EFFECTS.items() if e.table}


def wrap_deg(t: float) -> float:
    """A tilt in degrees wrapped to [0, 360)."""
    w = float(t) % 360.0
    return 0.0 if w == 360.0 else w


def tilt_entry(table: Mapping[str, Any], tilt_deg: float, default: Any) -> Any:
    """The value of a per-tilt table (keys ``f"{wrap_deg(tilt):g}"``, :meth:`RigChecker.tilt_table`) at
    ``tilt_deg``, ``default`` where the table has none."""
    return table.get(f"{wrap_deg(tilt_deg):g}", default)


def cosine_law(tilt_deg: float, spread: float, phase_deg: float) -> float:
    """``1 + spread·cos(tilt − phase)`` (degrees in): the per-position law of the lamp effects."""
    return 1.0 + spread * math.cos(math.radians(float(tilt_deg) - phase_deg))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class RigChecker:
    """Checks rig values and builds error messages naming the source (file or overrides) and the key;
    a capture effect's ``validate`` receives one (:class:`pbrtex.registry.CaptureEffect`)."""

    def __init__(self, sources: Mapping[str, str]):
        self.sources = sources

    def fail(self, key: str, msg: str) -> RigError:
        top = key.split(".")[0].split("[")[0]
        return RigError(f"{self.sources.get(top, 'rig')}: {key}: {msg}")

    def number(self, key: str, v: Any, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, hi_open: bool = False) -> float:
        if not _is_number(v) or not math.isfinite(v):
            raise self.fail(key, f"expected a finite number, got {v!r}")
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise self.fail(key, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and (v > hi or (hi_open and v == hi)):
            raise self.fail(key, f"must be {'<' if hi_open else '<='} {hi:g}, got {v:g}")
        return v

    def integer(self, key: str, v: Any, *, lo: int | None = None) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            if isinstance(v, float) and v.is_integer():
                v = int(v)
            else:
                raise self.fail(key, f"expected an integer, got {v!r}")
        if lo is not None and v < lo:
            raise self.fail(key, f"must be >= {lo}, got {v}")
        return int(v)

    def choice(self, key: str, v: Any, valid: tuple[str, ...]) -> str:
        if v not in valid:
            raise self.fail(key, f"{v!r} is not one of {list(valid)}")
        return v

    def tilts(self, key: str, v: Any, *, min_count: int = 1) -> tuple[float, ...]:
        if not isinstance(v, (list, tuple)):
            raise self.fail(key, f"expected a list of tilts in degrees, got {v!r}")
        out = tuple(self.number(f"{key}[{i}]", t) for i, t in enumerate(v))
        if len(out) < min_count:
            raise self.fail(key, f"needs at least {min_count} tilts, got {len(out)}")
        wrapped = [wrap_deg(t) for t in out]
        if len(set(wrapped)) != len(wrapped):
            raise self.fail(key, f"duplicate tilts in {list(out)}")
        return out

    def boolean(self, key: str, v: Any) -> bool:
        if not isinstance(v, bool):
            raise self.fail(key, f"expected true or false, got {v!r}")
        return v

    def rgb(self, key: str, v: Any) -> tuple[float, float, float]:
        """A linear colour ``[r, g, b]``, each > 0."""
        if not isinstance(v, (list, tuple)) or len(v) != 3:
            raise self.fail(key, f"expected a linear colour [r, g, b], got {v!r}")
        return tuple(self.number(f"{key}[{i}]", x, lo=0.0, lo_open=True) for i, x in enumerate(v))  # type: ignore[return-value]

    def table(self, key: str, v: Any, known: Iterable[str]) -> Mapping[str, Any]:
        """A rig sub-table whose keys are all in ``known``."""
        if not isinstance(v, Mapping):
            raise self.fail(key, f"expected a table, got {v!r}")
        known = set(known)
        unknown = sorted(set(v) - known)
        if unknown:
            raise self.fail(f"{key}.{unknown[0]}", f"unknown key; valid keys: {', '.join(sorted(known))}")
        return v

    def law_or_table(self, section: str, t: Mapping[str, Any], rig: "Rig", table_key: str,
                     value: Callable[[str, Any], Any], law_keys: tuple[str, ...] = ("phase_deg",),
                     law_words: str = "and phase_deg") -> tuple[float, float, dict[str, Any]]:
        """A lamp effect's per-position law: ``spread`` in [0, 1), ``phase_deg`` (:func:`cosine_law`), or
        the per-tilt table ``table_key`` (each value checked by ``value(key, v)``), not both: (spread,
        phase_deg, table)."""
        spread = self.number(f"{section}.spread", t.get("spread", 0.0), lo=0.0, hi=1.0, hi_open=True)
        phase = self.number(f"{section}.phase_deg", t.get("phase_deg", 0.0))
        table = {k: value(f"{section}.{table_key}.{k}", x)
                 for k, x in self.tilt_table(f"{section}.{table_key}", t.get(table_key, {}), rig).items()}
        if table and (spread or any(k in t for k in law_keys)):
            raise self.fail(f"{section}.{table_key}", f"give either {table_key} or spread ({law_words}), not both")
        return spread, phase, table

    def tilt_table(self, key: str, v: Any, rig: "Rig") -> dict[str, Any]:
        """A table keyed by tilts in degrees, each a light of ``rig``: ``{f"{wrap_deg(tilt):g}": value}``."""
        if not isinstance(v, Mapping):
            raise self.fail(key, f"expected a table tilt_deg -> value, got {v!r}")
        tilts = {f"{t:g}" for t, _ in rig.lights()}
        out: dict[str, Any] = {}
        for k, x in v.items():
            try:
                tilt = float(k)
            except ValueError:
                raise self.fail(f"{key}.{k}", "key must be a tilt in degrees") from None
            w = f"{wrap_deg(tilt):g}"
            if w not in tilts:
                raise self.fail(f"{key}.{k}", f"tilt {k} is not a light of the rig (tilts: "
                                              f"{', '.join(sorted(tilts, key=float))})")
            out[w] = x
        return out


def _load_catalogue(ck: RigChecker, value: Any, base: Path) -> tuple[str | None, dict[str, Any], str]:
    """The rig's ``catalogue`` key: (absolute path or None, the loaded catalogue, its file's SHA-256)."""
    from .textures.catalogue import catalogue, catalogue_sha256  # local: textures imports nothing from here

    if value is not None and (not isinstance(value, str) or not value.strip()):
        raise ck.fail("catalogue", f"expected the path of a texture catalogue TOML file, got {value!r}")
    path = None if value is None else str((base / Path(value.strip()).expanduser()).resolve())
    try:
        return path, catalogue(path), catalogue_sha256(path)
    except ValueError as exc:
        raise ck.fail("catalogue", str(exc)) from None


def _validate(raw: Mapping[str, Any], sources: Mapping[str, str], bases: Mapping[str, Path]) -> Rig:
    ck = RigChecker(sources)
    tables = _effect_tables()
    unknown = sorted(set(raw) - _RIG_KEYS - set(tables))
    if unknown:
        k = unknown[0]
        effects = ", ".join(tables) or "none"
        if isinstance(raw[k], Mapping):
            raise ck.fail(k, f"unknown table [{k}]: not a registered capture effect (registered: {effects}; "
                             "a plug-in's effect needs --plugin MODULE_OR_PATH)")
        raise ck.fail(k, f"unknown key; valid keys: {', '.join(sorted(_RIG_KEYS))}; capture effect tables: {effects}")
    d = dict(DEFAULTS)
    d.update(raw)

    name = d.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ck.fail("name", f"expected a non-empty string, got {name!r}")

    # the texture catalogue (relative to the rig file, or to the current folder for an override)
    cat_path, specs, cat_sha = _load_catalogue(ck, d["catalogue"], bases.get("catalogue", Path.cwd()))
    # textures: "all", a list, or a comma-separated string; checked against the catalogue
    valid_ids = list(specs)
    tex = d["textures"]
    if isinstance(tex, str):
        tex = valid_ids if tex.strip().lower() == "all" else [t.strip() for t in tex.split(",") if t.strip()]
    if not isinstance(tex, (list, tuple)) or not tex or not all(isinstance(t, str) for t in tex):
        raise ck.fail("textures", f"expected \"all\" or a non-empty list of texture ids, got {d['textures']!r}")
    bad = [t for t in tex if t not in valid_ids]
    if bad:
        raise ck.fail("textures", f"unknown texture id(s) {bad} in {cat_path or 'the packaged catalogue'}; "
                                  f"valid ids: {', '.join(valid_ids)}")
    if len(set(tex)) != len(tex):
        raise ck.fail("textures", f"duplicate texture ids in {list(tex)}")

    size = d["image_size"]
    if isinstance(size, int) and not isinstance(size, bool):
        size = [size, size]
    if not isinstance(size, (list, tuple)) or len(size) != 2:
        raise ck.fail("image_size", f"expected [height, width] in pixels, got {d['image_size']!r}")
    size = tuple(ck.integer(f"image_size[{i}]", v, lo=1) for i, v in enumerate(size))

    footprint = ck.number("footprint", d["footprint"], lo=0.0, lo_open=True)

    dist = d["distances"]
    if not isinstance(dist, Mapping) or not dist:
        raise ck.fail("distances", f"expected a table label -> relative distance, got {dist!r}")
    distances: dict[str, float] = {}
    prev = 0.0
    for label, v in dist.items():
        if not isinstance(label, str) or not label or not label.replace("_", "").isalnum():
            raise ck.fail("distances", f"label {label!r} must be a non-empty alphanumeric name")
        x = ck.number(f"distances.{label}", v, lo=0.0, lo_open=True)
        if x <= prev:
            raise ck.fail(f"distances.{label}", f"distances must be strictly increasing, got {x:g} after {prev:g}")
        distances[label] = x
        prev = x

    camera = ck.choice("camera", d["camera"], CAMERAS)
    fov = ck.number("fov_deg", d["fov_deg"], lo=0.0, hi=180.0, lo_open=True, hi_open=True)
    elevation = ck.number("elevation_deg", d["elevation_deg"], lo=0.0, hi=90.0, lo_open=True)
    photometric = ck.tilts("photometric_tilts_deg", d["photometric_tilts_deg"], min_count=3)
    test = ck.tilts("test_tilts_deg", d["test_tilts_deg"])
    reference = ck.tilts("reference_tilts_deg", d["reference_tilts_deg"])

    spp = ck.integer("spp", d["spp"], lo=1)
    sampler = ck.choice("sampler", d["sampler"], SAMPLERS)
    camera_samples = ck.choice("camera_samples", d["camera_samples"], CAMERA_SAMPLES)
    overs = ck.integer("mesh_oversampling", d["mesh_oversampling"], lo=2)
    integrator = ck.choice("integrator", d["integrator"], INTEGRATORS)
    max_depth = ck.integer("max_depth", d["max_depth"], lo=1)
    variant = ck.choice("variant", d["variant"], VARIANTS)
    seed = ck.integer("seed", d["seed"], lo=0)
    truth = ck.integer("truth_samples", d["truth_samples"], lo=1)
    irradiance = ck.number("irradiance", d["irradiance"], lo=0.0, lo_open=True)
    margin = ck.number("margin", d["margin"], lo=0.0)

    rig = Rig(name=name.strip(), textures=tuple(tex), image_size=size, footprint=footprint,
              distances=distances, camera=camera, fov_deg=fov, elevation_deg=elevation,
              photometric_tilts_deg=photometric, test_tilts_deg=test, reference_tilts_deg=reference,
              spp=spp, sampler=sampler, camera_samples=camera_samples, mesh_oversampling=overs, integrator=integrator,
              max_depth=max_depth, variant=variant, seed=seed, truth_samples=truth,
              irradiance=irradiance, margin=margin, catalogue=cat_path, texture_specs=specs,
              catalogue_sha256=cat_sha)
    # distinct lights must have distinct file names (integer degrees)
    keys: dict[str, float] = {}
    for t, _ in rig.lights():
        k = rig.image_key(t)
        if k in keys:
            raise ck.fail("test_tilts_deg", f"tilts {keys[k]:g} and {t:g} give the same image name {k} "
                                            "(file names use integer degrees)")
        keys[k] = t
    # the capture effects, in registration order, each checked against the rig without effects
    on: dict[str, Any] = {}
    for ename, entry in CAPTURE_EFFECTS.items():
        if entry.table:
            v = raw.get(ename)
            if v is None or v is False:
                continue
            settings = entry.validate(ck.table(ename, v, entry.options), rig, ck)
        else:
            settings = entry.validate(None, rig, ck)
            if settings is None:
                continue
        on[ename] = settings
    return replace(rig, capture_effects=on)


def load_rig(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Rig:
    """Load and validate a rig description.

    Parameters
    ----------
    path : str or Path, optional
        TOML rig file; default :func:`default_rig_path` (the packaged ``default.toml``).
    overrides : mapping, optional
        Field → value applied over the file (e.g. from the command line:
        ``{"textures": "T1,T5", "variant": "scalar_rgb", "seed": 3}``).  Values
        that are None are ignored.  A mapping for a capture effect's table
        (``sensor``, ``specular``, ``lamps``, ...) is merged into the file's table of that name; other values
        replace the file's.  A relative ``catalogue`` here is relative to the current folder (in the
        file: to the file's folder).

    Returns
    -------
    Rig

    Raises
    ------
    RigError
        Missing or unparsable file, unknown key, or a bad value; the one-line
        message names the file (or "overrides") and the key.
    """
    p = Path(path) if path is not None else default_rig_path()
    try:
        with open(p, "rb") as fh:
            raw = tomllib.load(fh)
    except FileNotFoundError:
        raise RigError(f"{p}: rig file does not exist") from None
    except IsADirectoryError:
        raise RigError(f"{p}: is a folder, expected a rig TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise RigError(f"{p}: invalid TOML: {exc}") from None
    sources = {k: str(p) for k in set(raw) | _RIG_KEYS}
    bases = {"catalogue": p.resolve().parent}
    raw.setdefault("name", p.stem)
    for k, v in (overrides or {}).items():
        if v is None:
            continue
        sources[k] = "overrides"
        if k == "catalogue":
            bases[k] = Path.cwd()
        if k in _effect_tables() and isinstance(v, Mapping) and isinstance(raw.get(k), Mapping):
            raw[k] = {**raw[k], **v}
        else:
            raw[k] = v
    return _validate(raw, sources, bases)
