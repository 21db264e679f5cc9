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

Every value is checked on loading; unknown keys are rejected.  Errors are
:class:`RigError` (a ``ValueError``) with a one-line message naming the file
and the key.
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from . import colourspace, render
from . import sensor as sensor_model
from .conventions import image_key, lamp_position, light_vector
from .metrics import angular_error

__all__ = [
    "RigError",
    "SensorModel",
    "LampModel",
    "Rig",
    "specular_from",
    "SPECULAR_DEFAULTS",
    "load_rig",
    "default_rig_path",
    "CAMERAS",
    "INTEGRATORS",
    "VARIANTS",
    "SAMPLERS",
]

CAMERAS = ("perspective", "orthographic")
INTEGRATORS = ("direct", "path")
VARIANTS = (*render.VARIANTS, "auto")
SAMPLERS = ("multijitter", "stratified", "independent")
ROLES = ("photometric", "test", "reference")


class RigError(ValueError):
    """A rig file or override has a bad, missing or unknown value."""


@dataclass(frozen=True)
class SensorModel:
    """Optional camera sensor applied to rendered radiance (see :mod:`pbrtex.sensor`).

    Signal ``s = exposure · radiance`` as a fraction of full scale; shot noise
    ``Poisson(gain · s)/gain`` (none when ``gain`` is None); Gaussian read
    noise of ``read_noise`` electrons (full-scale units without ``gain``);
    clipping to ``[0, 1]``; gamma encoding and quantisation to
    ``bits`` bits (None = float); decoded back to linear radiance.  Optional
    vignetting and per-channel raw sensitivities (white-balanced in the camera).

    Attributes
    ----------
    exposure : float
        Radiance → full-scale factor (> 0); radiance 1 = white facet facing the light.
    gain : float or None
        Photo-electrons at full scale (> 0).
    read_noise : float
        Read-noise standard deviation in electrons (>= 0).
    bits : int or None
        Quantisation bits, 1–32, or None for no quantisation.
    gamma : "linear", "srgb" or float
        Encoding around the quantisation: linear, the sRGB curve
        (IEC 61966-2-1), or a power law ``y = s ** (1/g)`` with g > 0.
    vignetting : "cos4", "radial" or None
        Lens falloff applied to the signal before the noise
        (:func:`pbrtex.sensor.vignetting_gain`); None: none.
    vignetting_corner : float or None
        Relative illumination at the image corners, in (0, 1].  For
        ``"cos4"`` a rig file may omit it: it is then the natural vignetting
        of the rig's perspective camera, ``cos⁴`` of the corner ray's angle
        (:func:`pbrtex.sensor.cos4_corner` of ``image_size`` and ``fov_deg``),
        and the resolved value is what the manifest records.
    gain_rgb : (float, float, float)
        Relative raw sensitivities of the R, G, B channels in (0, 1]; the
        camera white balances them back, so they change the noise per channel,
        not the mean (:mod:`pbrtex.sensor`).
    """

    exposure: float = 1.0
    gain: float | None = None
    read_noise: float = 0.0
    bits: int | None = None
    gamma: str | float = "linear"
    vignetting: str | None = None
    vignetting_corner: float | None = None
    gain_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class LampModel:
    """The rig's light sources (the ``[lamps]`` table; docs/DESIGN.md §2, §3).

    Attributes
    ----------
    kind : {"directional", "point", "spot"}
        See :class:`pbrtex.render.Lamp`.
    distance : float or None
        ``R``: world units from the view centre along each light vector
        (point and spot lamps).
    cutoff_deg, beam_width_deg : float or None
        Spot half-angles (``beam_width_deg`` defaults to ¾ of ``cutoff_deg``).
    colour : (float, float, float) or None
        Linear colour factors of every lamp (each > 0; channel mean 1 keeps the
        nominal strength); None: white.
    colours : dict of str -> (float, float, float)
        Per-tilt colours overriding ``colour``, keyed by the tilt in degrees as
        written by ``f"{tilt:g}"``.
    flat_fields : bool
        Render a flat white target under every lamp at every distance
        (``flat/e055_tTTT.exr``); defaults to true for point and spot lamps.
    """

    kind: str = "directional"
    distance: float | None = None
    cutoff_deg: float | None = None
    beam_width_deg: float | None = None
    colour: tuple[float, float, float] | None = None
    colours: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    flat_fields: bool = False

    def lamp(self) -> render.Lamp:
        """The lamp as :mod:`pbrtex.render` takes it (radians inside)."""
        rad = (lambda v: None if v is None else math.radians(v))
        return render.Lamp(self.kind, self.distance, rad(self.cutoff_deg), rad(self.beam_width_deg))

    def colour_at(self, tilt_deg: float) -> tuple[float, float, float] | None:
        """Colour of the lamp at a tilt (None: white)."""
        return self.colours.get(f"{_wrap_deg(tilt_deg):g}", self.colour)


@dataclass(frozen=True)
class Rig:
    """A validated capture rig (see ``scenes/default.toml`` for every key).

    ``truth_samples`` sets the sampled parts of the exact ground truth
    (:func:`pbrtex.truth.footprint_truth`): chords per pixel width of the lit
    maps and the least rays per axis of perspective fold pixels; the
    geometric truth maps are exact whatever its value.  (Renders made before
    the exact truth used it as rays per pixel per axis of a ray-cast estimate;
    rig files keep loading unchanged.)

    Capture effects, each off unless its table is given: ``sensor``
    (:class:`SensorModel`), ``specular`` (:class:`pbrtex.render.Specular`; a
    texture's catalogue entry may override its weight, roughness and ior),
    ``lamps`` (:class:`LampModel`: finite lamps, light colours, flat fields)
    and inter-reflections (``integrator = "path"``).  :meth:`effects`
    summarises them for the manifest.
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
    mesh_oversampling: int
    integrator: str
    max_depth: int
    variant: str
    seed: int
    truth_samples: int
    irradiance: float
    margin: float
    sensor: SensorModel | None = None
    specular: render.Specular | None = None
    lamps: LampModel | None = None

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
                key = _wrap_deg(t)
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

    def light_colour(self, tilt_deg: float) -> tuple[float, float, float] | None:
        """Colour of the light at a tilt (linear factors), None for white (no ``[lamps]`` colour)."""
        return None if self.lamps is None else self.lamps.colour_at(tilt_deg)

    @property
    def flat_fields(self) -> bool:
        """Whether the render writes flat fields (``[lamps] flat_fields``)."""
        return self.lamps is not None and self.lamps.flat_fields

    def render_settings(self) -> render.RenderSettings:
        """The :class:`pbrtex.render.RenderSettings` of the rig (the rig's specular reflection, not a texture's)."""
        return render.RenderSettings(spp=int(self.spp), sampler=self.sampler, integrator=self.integrator,
                                     max_depth=int(self.max_depth), irradiance=float(self.irradiance),
                                     specular=self.specular,
                                     lamp=None if self.lamps is None or self.lamps.kind == "directional"
                                     else self.lamps.lamp())

    def effects(self) -> dict[str, Any]:
        """Which capture effects are on (for the manifest's ``effects``); every value None/False when off."""
        lam = self.lamps
        finite = lam is not None and lam.kind != "directional"
        coloured = lam is not None and (lam.colour is not None or bool(lam.colours))
        return {
            "specular": None if self.specular is None else asdict(self.specular),
            "interreflection": ({"integrator": "path", "max_depth": int(self.max_depth)}
                                if self.integrator == "path" else None),
            "finite_lamps": ({"kind": lam.kind, "distance": lam.distance, "cutoff_deg": lam.cutoff_deg,
                              "beam_width_deg": lam.beam_width_deg} if finite else None),
            "light_colours": ({f"{t:g}": list(c) for t, _ in self.lights()
                               if (c := self.light_colour(t)) is not None} if coloured else None),
            "flat_fields": self.flat_fields,
            "sensor": self.sensor is not None,
        }

    # ---------------------------------------------------------------- manifests
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict of every field (tuples become lists).

        ``specular`` and ``lamps`` appear only when set, so that rigs without
        them give the same dict (and the same render-folder fingerprint) as
        before these effects existed.
        """
        d = asdict(self)
        for k, v in list(d.items()):
            if isinstance(v, tuple):
                d[k] = list(v)
        d["distances"] = dict(self.distances)
        for k in ("specular", "lamps"):
            if d[k] is None:
                del d[k]
        if "lamps" in d:
            d["lamps"] = {k: (list(v) if isinstance(v, tuple) else
                              {t: list(c) for t, c in v.items()} if isinstance(v, dict) else v)
                          for k, v in d["lamps"].items()}
        return d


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
    "mesh_oversampling": 2,
    "integrator": "direct",
    "max_depth": 2,
    "variant": "auto",
    "seed": 0,
    "truth_samples": 4,
    "irradiance": math.pi,
    "margin": 0.25,
    "sensor": None,
    "specular": None,
    "lamps": None,
}

#: Defaults of the ``[specular]`` table (:class:`pbrtex.render.Specular`).
SPECULAR_DEFAULTS: dict[str, Any] = {"model": "dichromatic", "weight": 1.0, "roughness": 0.2, "ior": 1.5}
_SPECULAR_KEYS = set(SPECULAR_DEFAULTS)
_LAMP_KEYS = {f.name for f in fields(LampModel)}

_SENSOR_KEYS = {f.name for f in fields(SensorModel)}
_RIG_KEYS = {f.name for f in fields(Rig)}


def _wrap_deg(t: float) -> float:
    w = float(t) % 360.0
    return 0.0 if w == 360.0 else w


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Checker:
    """Builds error messages naming the source (file or overrides) and the key."""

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
        wrapped = [_wrap_deg(t) for t in out]
        if len(set(wrapped)) != len(wrapped):
            raise self.fail(key, f"duplicate tilts in {list(out)}")
        return out


def _validate(raw: Mapping[str, Any], sources: Mapping[str, str]) -> Rig:
    ck = _Checker(sources)
    unknown = sorted(set(raw) - _RIG_KEYS)
    if unknown:
        k = unknown[0]
        raise ck.fail(k, f"unknown key; valid keys: {', '.join(sorted(_RIG_KEYS))}")
    d = dict(DEFAULTS)
    d.update(raw)

    name = d.get("name")
    if not isinstance(name, str) or not name.strip():
        raise ck.fail("name", f"expected a non-empty string, got {name!r}")

    # textures: "all", a list, or a comma-separated string; checked against the catalogue
    from .textures import catalogue  # local: textures imports nothing from here

    valid_ids = list(catalogue())
    tex = d["textures"]
    if isinstance(tex, str):
        tex = valid_ids if tex.strip().lower() == "all" else [t.strip() for t in tex.split(",") if t.strip()]
    if not isinstance(tex, (list, tuple)) or not tex or not all(isinstance(t, str) for t in tex):
        raise ck.fail("textures", f"expected \"all\" or a non-empty list of texture ids, got {d['textures']!r}")
    bad = [t for t in tex if t not in valid_ids]
    if bad:
        raise ck.fail("textures", f"unknown texture id(s) {bad}; valid ids: {', '.join(valid_ids)}")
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
    overs = ck.integer("mesh_oversampling", d["mesh_oversampling"], lo=2)
    integrator = ck.choice("integrator", d["integrator"], INTEGRATORS)
    max_depth = ck.integer("max_depth", d["max_depth"], lo=1)
    if integrator == "path" and max_depth < 2:
        raise ck.fail("max_depth", f"the path integrator needs max_depth >= 2, got {max_depth}")
    variant = ck.choice("variant", d["variant"], VARIANTS)
    seed = ck.integer("seed", d["seed"], lo=0)
    truth = ck.integer("truth_samples", d["truth_samples"], lo=1)
    irradiance = ck.number("irradiance", d["irradiance"], lo=0.0, lo_open=True)
    margin = ck.number("margin", d["margin"], lo=0.0)
    sensor = _validate_sensor(d["sensor"], ck, camera=camera, image_size=size, fov_deg=fov)
    specular = _validate_specular(d["specular"], ck)
    lamps = _validate_lamps(d["lamps"], ck)

    rig = Rig(name=name.strip(), textures=tuple(tex), image_size=size, footprint=footprint,
              distances=distances, camera=camera, fov_deg=fov, elevation_deg=elevation,
              photometric_tilts_deg=photometric, test_tilts_deg=test, reference_tilts_deg=reference,
              spp=spp, sampler=sampler, mesh_oversampling=overs, integrator=integrator,
              max_depth=max_depth, variant=variant, seed=seed, truth_samples=truth,
              irradiance=irradiance, margin=margin, sensor=sensor, specular=specular, lamps=lamps)
    # distinct lights must have distinct file names (integer degrees)
    keys: dict[str, float] = {}
    for t, _ in rig.lights():
        k = rig.image_key(t)
        if k in keys:
            raise ck.fail("test_tilts_deg", f"tilts {keys[k]:g} and {t:g} give the same image name {k} "
                                            "(file names use integer degrees)")
        keys[k] = t
    if lamps is not None:
        _check_lamps(rig, ck)
    return rig


def _table(v: Any, ck: _Checker, key: str, known: set[str]) -> Mapping[str, Any] | None:
    """A rig sub-table, or None when absent / false; unknown keys are errors."""
    if v is None or v is False:
        return None
    if not isinstance(v, Mapping):
        raise ck.fail(key, f"expected a table, got {v!r}")
    unknown = sorted(set(v) - known)
    if unknown:
        raise ck.fail(f"{key}.{unknown[0]}", f"unknown key; valid keys: {', '.join(sorted(known))}")
    return v


def _rgb(ck: _Checker, key: str, v: Any) -> tuple[float, float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 3:
        raise ck.fail(key, f"expected a linear colour [r, g, b], got {v!r}")
    return tuple(ck.number(f"{key}[{i}]", x, lo=0.0, lo_open=True) for i, x in enumerate(v))  # type: ignore[return-value]


def specular_from(table: Mapping[str, Any], ck: _Checker | None = None, key: str = "specular",
                  base: Mapping[str, Any] | None = None) -> render.Specular:
    """A :class:`pbrtex.render.Specular` from a ``[specular]`` table over ``base`` (default :data:`SPECULAR_DEFAULTS`).

    Raises
    ------
    RigError
        A bad value (the message names ``key`` and the field).
    """
    ck = ck or _Checker({})
    s = {**(base or SPECULAR_DEFAULTS), **table}
    model = ck.choice(f"{key}.model", s["model"], render.SPECULAR_MODELS)
    weight = ck.number(f"{key}.weight", s["weight"], lo=0.0, hi=1.0)
    rough = ck.number(f"{key}.roughness", s["roughness"], lo=0.0, hi=1.0, lo_open=True)
    ior = ck.number(f"{key}.ior", s["ior"], lo=1.0, lo_open=True)
    return render.Specular(model=model, weight=weight, roughness=rough, ior=ior)


def _validate_specular(v: Any, ck: _Checker) -> render.Specular | None:
    t = _table(v, ck, "specular", _SPECULAR_KEYS)
    return None if t is None else specular_from(t, ck)


def _validate_lamps(v: Any, ck: _Checker) -> LampModel | None:
    t = _table(v, ck, "lamps", _LAMP_KEYS)
    if t is None:
        return None
    kind = ck.choice("lamps.kind", t.get("kind", "directional"), render.LAMP_KINDS)
    dist = cut = beam = None
    if kind == "directional":
        for k in ("distance", "cutoff_deg", "beam_width_deg"):
            if t.get(k) is not None:
                raise ck.fail(f"lamps.{k}", f"given for kind 'directional' (set kind = \"point\" or \"spot\")")
    else:
        if t.get("distance") is None:
            raise ck.fail("lamps.distance", f"required for kind {kind!r} (world units from the view centre)")
        dist = ck.number("lamps.distance", t["distance"], lo=0.0, lo_open=True)
    if kind == "spot":
        if t.get("cutoff_deg") is None:
            raise ck.fail("lamps.cutoff_deg", "required for kind 'spot' (half-angle of the beam)")
        cut = ck.number("lamps.cutoff_deg", t["cutoff_deg"], lo=0.0, hi=90.0, lo_open=True)
        beam = ck.number("lamps.beam_width_deg", t.get("beam_width_deg", 0.75 * cut), lo=0.0, hi=cut,
                         lo_open=True, hi_open=True)
    elif kind == "point" and (t.get("cutoff_deg") is not None or t.get("beam_width_deg") is not None):
        raise ck.fail("lamps.cutoff_deg", "given for kind 'point' (set kind = \"spot\")")
    colour = None if t.get("colour") is None else _rgb(ck, "lamps.colour", t["colour"])
    cols = t.get("colours", {})
    if not isinstance(cols, Mapping):
        raise ck.fail("lamps.colours", f"expected a table tilt_deg -> [r, g, b], got {cols!r}")
    colours: dict[str, tuple[float, float, float]] = {}
    for k, c in cols.items():
        try:
            tilt = float(k)
        except ValueError:
            raise ck.fail(f"lamps.colours.{k}", "key must be a tilt in degrees") from None
        colours[f"{_wrap_deg(tilt):g}"] = _rgb(ck, f"lamps.colours.{k}", c)
    flat = t.get("flat_fields", kind != "directional")
    if not isinstance(flat, bool):
        raise ck.fail("lamps.flat_fields", f"expected true or false, got {flat!r}")
    return LampModel(kind=kind, distance=dist, cutoff_deg=cut, beam_width_deg=beam, colour=colour,
                     colours=colours, flat_fields=flat)


def _check_lamps(rig: Rig, ck: _Checker) -> None:
    """Per-tilt colours name rig tilts; a lamp lies above the surface; a spot covers every view."""
    lam = rig.lamps
    assert lam is not None
    tilts = {f"{t:g}" for t, _ in rig.lights()}
    for k in lam.colours:
        if k not in tilts:
            raise ck.fail(f"lamps.colours.{k}", f"tilt {k} is not a light of the rig (tilts: {', '.join(sorted(tilts, key=float))})")
    if lam.kind == "directional":
        return
    far = rig.labels[-1]
    vh, vw = rig.view_size(far)
    corners = np.array([[sx * vw / 2, sy * vh / 2, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
    for t, _ in rig.lights():
        pos = lamp_position(rig.light_vector(t), float(lam.distance))
        if lam.kind == "spot":
            axis = -pos / np.linalg.norm(pos)
            d = corners - pos
            ang = np.degrees(angular_error(d, np.broadcast_to(axis, d.shape))).max()
            if ang >= float(lam.cutoff_deg):
                raise ck.fail("lamps.cutoff_deg", f"the spot at tilt {t:g} does not light the whole view at "
                                                  f"{far} (its corner is {ang:.3g} deg off the axis)")


def _validate_sensor(v: Any, ck: _Checker, *, camera: str, image_size: tuple[int, int],
                     fov_deg: float) -> SensorModel | None:
    if v is None or v is False:
        return None
    if not isinstance(v, Mapping):
        raise ck.fail("sensor", f"expected a table of sensor settings, got {v!r}")
    unknown = sorted(set(v) - _SENSOR_KEYS)
    if unknown:
        raise ck.fail(f"sensor.{unknown[0]}", f"unknown key; valid keys: {', '.join(sorted(_SENSOR_KEYS))}")
    s = {**asdict(SensorModel()), **v}
    exposure = ck.number("sensor.exposure", s["exposure"], lo=0.0, lo_open=True)
    gain = s["gain"]
    if gain is not None:
        gain = ck.number("sensor.gain", gain, lo=0.0, lo_open=True)
    read_noise = ck.number("sensor.read_noise", s["read_noise"], lo=0.0)
    bits = s["bits"]
    if bits is not None:
        bits = ck.integer("sensor.bits", bits, lo=1)
        if bits > 32:
            raise ck.fail("sensor.bits", f"must be <= 32, got {bits}")
    try:
        gamma = colourspace.parse_gamma(s["gamma"], "gamma")
    except ValueError as exc:
        raise ck.fail("sensor.gamma", str(exc).removeprefix("gamma: ")) from None
    if not isinstance(s["gamma"], str):
        gamma = float(s["gamma"])  # a number stays a number (1.0 is recorded as 1.0, not "linear")
    law = s["vignetting"]
    if law is False or (isinstance(law, str) and law.strip().lower() == "none"):
        law = None
    corner = s["vignetting_corner"]
    if law is None:
        if corner is not None:
            raise ck.fail("sensor.vignetting_corner", "given without sensor.vignetting (set vignetting = "
                                                      f"{' or '.join(repr(k) for k in sensor_model.VIGNETTING)})")
    else:
        law = ck.choice("sensor.vignetting", law, tuple(sensor_model.VIGNETTING))
        if corner is None:
            if law != "cos4" or camera != "perspective":
                raise ck.fail("sensor.vignetting_corner", "required (the relative illumination at the image "
                                                          "corners, in (0, 1]); only \"cos4\" with the perspective "
                                                          "camera derives it from fov_deg")
            corner = sensor_model.cos4_corner(image_size, fov_deg)
        else:
            corner = ck.number("sensor.vignetting_corner", corner, lo=0.0, hi=1.0, lo_open=True)
    g = s["gain_rgb"]
    if not isinstance(g, (list, tuple)) or len(g) != 3:
        raise ck.fail("sensor.gain_rgb", f"expected three relative channel sensitivities [r, g, b], got {g!r}")
    gain_rgb = tuple(ck.number(f"sensor.gain_rgb[{i}]", x, lo=0.0, hi=1.0, lo_open=True) for i, x in enumerate(g))
    return SensorModel(exposure=exposure, gain=gain, read_noise=read_noise, bits=bits, gamma=gamma,
                       vignetting=law, vignetting_corner=corner, gain_rgb=gain_rgb)


def load_rig(path: str | Path | None = None, overrides: Mapping[str, Any] | None = None) -> Rig:
    """Load and validate a rig description.

    Parameters
    ----------
    path : str or Path, optional
        TOML rig file; default :func:`default_rig_path` (the packaged ``default.toml``).
    overrides : mapping, optional
        Field → value applied over the file (e.g. from the command line:
        ``{"textures": "T1,T5", "variant": "scalar_rgb", "seed": 3}``).  Values
        that are None are ignored.  A ``sensor``, ``specular`` or ``lamps``
        mapping is merged into the file's table of that name; other values
        replace the file's.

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
    raw.setdefault("name", p.stem)
    for k, v in (overrides or {}).items():
        if v is None:
            continue
        sources[k] = "overrides"
        if k in ("sensor", "specular", "lamps") and isinstance(v, Mapping) and isinstance(raw.get(k), Mapping):
            raw[k] = {**raw[k], **v}
        else:
            raw[k] = v
    return _validate(raw, sources)
