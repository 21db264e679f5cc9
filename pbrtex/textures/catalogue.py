"""The texture catalogue (TOML data) and the sampled :class:`Surface` of an entry.

The default catalogue is the package data file ``pbrtex/data/textures.toml``
(a byte-identical copy is ``scenes/textures.toml``, for reading).

A generator may carry traits (function attributes) that the catalogue honours, so that no
generator is named here:

``path_keys`` (tuple of str)
    Parameters holding file paths; a relative path is resolved against the folder of the
    catalogue file that names it (the spec holds the absolute path).
``check_params(params, where)``
    Called with the entry's (resolved) parameters when the catalogue is loaded, to reject a bad
    entry before any rendering (the ``file`` generators read and check their files then).
``keeps_scale`` (bool)
    The generator's heights are in world units already: ``aasr`` is optional (given, the heights
    are still scaled to it).

The ``file`` generators (:mod:`pbrtex.textures.files`) have all three.
"""

from __future__ import annotations

import copy
import hashlib
import inspect
import tomllib
import zlib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from ..conventions import aasr as _aasr
from ..conventions import gradient_from_height
from .albedo import ALBEDO_GENERATORS
from .heights import HEIGHT_GENERATORS, OBJECT_GENERATORS

__all__ = ["GROUPS", "TextureSpec", "Surface", "catalogue", "catalogue_sha256", "make_surface",
           "default_catalogue_path"]

#: Texture groups of the thesis, in catalogue order.
GROUPS: tuple[str, ...] = ("isotropic", "directional", "rough")


# --------------------------------------------------------------------------
# Data classes
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class TextureSpec:
    """One catalogue entry (validated).

    Attributes
    ----------
    id : str
        Texture id, e.g. ``"T15"``.
    group : str
        ``"isotropic"``, ``"directional"`` or ``"rough"``.
    name : str
        Human-readable name.
    height : dict
        ``{"generator": <HEIGHT_GENERATORS key>, "aasr": <target>, **params}``;
        lengths in world units (``aasr`` optional for a generator that ``keeps_scale``; file
        paths absolute, see the module notes).
    albedo : dict
        ``{"generator": <ALBEDO_GENERATORS key>, **params}``.
    specular : dict or None
        Optional ``{"weight": ..., "roughness": ..., "ior": ...}`` (any of
        them): the texture's own values for a rig that renders specular
        reflection (the rig's ``[specular]`` table; without it the entry
        has no effect).  Checked like the rig's table.
    """

    id: str
    group: str
    name: str
    height: dict
    albedo: dict
    specular: dict | None = None


@dataclass(frozen=True, eq=False)
class Surface:
    """A sampled periodic surface tile.

    Attributes
    ----------
    texture : str
        Texture id.
    group : str
        Texture group.
    height : ndarray of float32, shape ``(N, M)``
        Heights in world units (minimum 0), ``x = +col``, ``y = −row``.
    albedo : ndarray of float32, shape ``(N, M, 3)``
        Linear-RGB Lambertian reflectance in ``[0, 1]``.
    spacing : float
        World units between neighbouring samples.
    """

    texture: str
    group: str
    height: NDArray[np.float32]
    albedo: NDArray[np.float32]
    spacing: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(N, M)`` samples."""
        return tuple(self.height.shape)  # type: ignore[return-value]

    @property
    def period(self) -> tuple[float, float]:
        """Tile period ``(N·spacing, M·spacing)`` in world units (rows, cols)."""
        n, m = self.height.shape
        return (n * self.spacing, m * self.spacing)

    def gradient(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(p, q)`` by periodic central differences (see conventions)."""
        return gradient_from_height(self.height, self.spacing)

    def aasr(self) -> float:
        """AASR of the sampled true gradient."""
        return _aasr(*self.gradient())



def default_catalogue_path() -> Path:
    """The packaged default catalogue, ``pbrtex/data/textures.toml`` (wherever pbrtex is installed)."""
    return Path(str(resources.files("pbrtex") / "data" / "textures.toml"))


def _check_params(gen: Callable, params: Mapping[str, Any], where: str, skip: int) -> None:
    """Reject unknown / missing keyword parameters of a generator."""
    sig = inspect.signature(gen)
    kw = {k: p for k, p in list(sig.parameters.items())[skip:]}
    unknown = sorted(set(params) - set(kw))
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(kw)}")
    missing = sorted(k for k, p in kw.items() if p.default is inspect.Parameter.empty and k not in params)
    if missing:
        raise ValueError(f"{where}: missing key(s) {missing}")


def _resolve_paths(gen: Callable, params: dict, base: Path | None) -> None:
    """Make the generator's path parameters absolute, relative to ``base`` (the catalogue's folder)."""
    for k in getattr(gen, "path_keys", ()):
        v = params.get(k)
        if isinstance(v, str) and v:
            p = Path(v).expanduser()
            params[k] = str(p if p.is_absolute() or base is None else (base / p).resolve())


def _validate_entry(tid: str, entry: Any, src: str) -> TextureSpec:
    where = f"{src}: [{tid}]"
    base = Path(src).parent
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: expected a table, got {type(entry).__name__}")
    required = {"group", "name", "height", "albedo"}
    allowed = required | {"specular"}
    unknown = sorted(set(entry) - allowed)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; valid: {sorted(allowed)}")
    for k in sorted(required):
        if k not in entry:
            raise ValueError(f"{where}: missing key {k!r}")
    group = entry["group"]
    if group not in GROUPS:
        raise ValueError(f"{where}.group: {group!r} is not one of {list(GROUPS)}")
    name = entry["name"]
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}.name: expected a non-empty string, got {name!r}")
    height = dict(entry["height"]) if isinstance(entry["height"], dict) else None
    albedo = dict(entry["albedo"]) if isinstance(entry["albedo"], dict) else None
    if height is None or albedo is None:
        raise ValueError(f"{where}: 'height' and 'albedo' must be tables")
    hg = height.get("generator")
    if hg not in HEIGHT_GENERATORS:
        raise ValueError(f"{where}.height.generator: {hg!r} is not one of {sorted(HEIGHT_GENERATORS)}")
    target = height.get("aasr")
    hgen = HEIGHT_GENERATORS[hg]
    optional = getattr(hgen, "keeps_scale", False) and target is None
    if not optional and (not isinstance(target, (int, float)) or isinstance(target, bool) or not (0 < target < 2)):
        raise ValueError(f"{where}.height.aasr: expected a number in (0, 2), got {target!r}")
    hparams = {k: v for k, v in height.items() if k not in ("generator", "aasr")}
    _check_params(hgen, hparams, f"{where}.height", skip=3)
    _resolve_paths(hgen, height, base)
    ag = albedo.get("generator")
    if ag not in ALBEDO_GENERATORS:
        raise ValueError(f"{where}.albedo.generator: {ag!r} is not one of {sorted(ALBEDO_GENERATORS)}")
    if ag == "objects" and hg not in OBJECT_GENERATORS:
        raise ValueError(f"{where}.albedo: generator 'objects' needs height generator "
                         f"{sorted(OBJECT_GENERATORS)}, got {hg!r}")
    agen = ALBEDO_GENERATORS[ag]
    _check_params(agen, {k: v for k, v in albedo.items() if k != "generator"}, f"{where}.albedo", skip=4)
    _resolve_paths(agen, albedo, base)
    for gen, params, key in ((hgen, height, "height"), (agen, albedo, "albedo")):
        check = getattr(gen, "check_params", None)
        if check is not None:
            check({k: v for k, v in params.items() if k not in ("generator", "aasr")}, f"{where}.{key}")
    specular = entry.get("specular")
    if specular is not None:
        if not isinstance(specular, dict):
            raise ValueError(f"{where}.specular: expected a table of weight, roughness, ior, got {specular!r}")
        bad = sorted(set(specular) - set(SPECULAR_KEYS))
        if bad:
            raise ValueError(f"{where}.specular: unknown key(s) {bad}; valid: {list(SPECULAR_KEYS)}")
        for k, v in specular.items():
            lo, hi = SPECULAR_KEYS[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (lo <= v <= hi) or (k != "weight" and v == lo):
                raise ValueError(f"{where}.specular.{k}: expected a number in {'[' if k == 'weight' else '('}{lo:g}, "
                                 f"{hi:g}], got {v!r}")
        specular = {k: float(v) for k, v in specular.items()}
    return TextureSpec(id=tid, group=group, name=name, height=height, albedo=albedo, specular=specular)


#: Keys of a catalogue entry's optional ``specular`` table and their ranges (weight: closed; the others open
#: at the lower end), as for the rig's ``[specular]`` table (:class:`pbrtex.render.Specular`).
SPECULAR_KEYS: dict[str, tuple[float, float]] = {"weight": (0.0, 1.0), "roughness": (0.0, 1.0),
                                                 "ior": (1.0, float("inf"))}


@lru_cache(maxsize=8)
def _load_catalogue(path: str, mtime: float) -> dict[str, TextureSpec]:
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ValueError(f"texture catalogue {path} does not exist") from None
    except IsADirectoryError:
        raise ValueError(f"texture catalogue {path} is a folder, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"texture catalogue {path}: invalid TOML: {exc}") from None
    if not data:
        raise ValueError(f"texture catalogue {path}: no textures")
    return {tid: _validate_entry(tid, entry, path) for tid, entry in data.items()}


def catalogue(path: str | Path | None = None) -> dict[str, TextureSpec]:
    """Load and validate a texture catalogue.

    Parameters
    ----------
    path : str or Path, optional
        TOML file with one table per texture; default
        :func:`default_catalogue_path` (the packaged ``textures.toml``).

    Returns
    -------
    dict
        Texture id → :class:`TextureSpec`, in file order.

    Raises
    ------
    ValueError
        Missing/invalid file, unknown or missing keys, unknown generators.
    """
    p = Path(path) if path is not None else default_catalogue_path()
    p = p.resolve()
    try:
        mtime = p.stat().st_mtime
    except FileNotFoundError:
        raise ValueError(f"texture catalogue {p} does not exist") from None
    # deep copies: callers may modify their specs without touching the cache
    return copy.deepcopy(_load_catalogue(str(p), mtime))


def catalogue_sha256(path: str | Path | None = None) -> str:
    """SHA-256 (hex) of a catalogue file (default: the packaged one), what a render records of it.

    Raises
    ------
    ValueError
        The file cannot be read.
    """
    p = Path(path) if path is not None else default_catalogue_path()
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError as exc:
        raise ValueError(f"texture catalogue {p}: cannot read it: {exc.strerror or exc}") from None


def _rngs(seed: int | np.random.Generator, texture: str) -> tuple[np.random.Generator, np.random.Generator]:
    """Independent height and albedo streams for one texture and seed."""
    if isinstance(seed, np.random.Generator):
        a, b = seed.spawn(2)
        return a, b
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int or a numpy Generator, got {seed!r}")
    ss = np.random.SeedSequence([int(seed), zlib.crc32(texture.encode())])
    h, a = ss.spawn(2)
    return np.random.default_rng(h), np.random.default_rng(a)


def make_surface(texture: str | TextureSpec, shape: tuple[int, int], spacing: float,
                 seed: int | np.random.Generator) -> Surface:
    """Sample one periodic surface tile of a catalogue texture.

    Parameters
    ----------
    texture : str or TextureSpec
        Catalogue id (``"T1"``…``"T25"`` in the default catalogue) or a spec.
    shape : (N, M)
        Samples (rows, cols); the tile period is ``(N·spacing, M·spacing)``.
    spacing : float
        World units between samples (> 0); e.g. 0.005 for a near pixel
        footprint of 0.01 and mesh oversampling 2.
    seed : int or numpy.random.Generator
        Same int seed (and texture, shape, spacing) → identical arrays.  An
        int seed is combined with the texture id, so textures get independent
        streams.

    Returns
    -------
    Surface
        Height (float32, world units, minimum 0) scaled so the AASR of its
        central-difference gradient equals the spec's ``aasr`` (a generator that
        ``keeps_scale`` without ``aasr``: unscaled); albedo (float32, linear RGB
        in [0, 1]).

    Raises
    ------
    ValueError
        Unknown texture id (the message lists the valid ids), bad shape or
        spacing, or a tile too small for the texture's features.
    """
    if isinstance(texture, TextureSpec):
        spec = texture
    else:
        cat = catalogue()
        if texture not in cat:
            raise ValueError(f"unknown texture {texture!r}; valid ids: {', '.join(cat)}")
        spec = cat[texture]
    try:
        n, m = (int(v) for v in shape)
    except (TypeError, ValueError):
        raise ValueError(f"shape must be (rows, cols), got {shape!r}") from None
    if n < 4 or m < 4 or (n, m) != tuple(shape):
        raise ValueError(f"shape must be two integers >= 4, got {shape!r}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive number of world units, got {spacing!r}")
    spacing = float(spacing)
    hrng, arng = _rngs(seed, spec.id)
    hp = {k: v for k, v in spec.height.items() if k not in ("generator", "aasr")}
    hf = HEIGHT_GENERATORS[spec.height["generator"]]((n, m), spacing, hrng, **hp)
    h = np.asarray(hf.height, np.float64)
    h = h - h.min()
    if spec.height.get("aasr") is not None:
        a = _aasr(*gradient_from_height(h, spacing))
        if not (np.isfinite(a) and a > 0):
            raise ValueError(f"texture {spec.id}: flat height field on a {shape} tile of spacing {spacing}")
        h *= float(spec.height["aasr"]) / a
    ap = {k: v for k, v in spec.albedo.items() if k != "generator"}
    alb = ALBEDO_GENERATORS[spec.albedo["generator"]]((n, m), spacing, arng, hf, **ap)
    alb = np.clip(np.asarray(alb, np.float64), 0.0, 1.0).astype(np.float32)
    hh = h.astype(np.float32)
    hh.setflags(write=False)
    alb.setflags(write=False)
    return Surface(texture=spec.id, group=spec.group, height=hh, albedo=alb, spacing=spacing)


