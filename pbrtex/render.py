"""Mitsuba 3 rendering of Lambertian height fields, and exact ground truth.

This is the only pbrtex module that imports :mod:`mitsuba` / :mod:`drjit`
(lazily: importing :mod:`pbrtex.render` itself does not load them).  The scene's Mitsuba-free
description -- :class:`View`, :class:`HeightTile`, the mesh arrays, :class:`Specular`,
:class:`Lamp`, :class:`RenderSettings`, the lamp's closed-form field, the facet meshes -- is
:mod:`pbrtex.geometry`; its names are re-exported here, as the arguments of the functions below.

Scene model (docs/DESIGN.md §2)
-----------------------
* The surface is a periodic height tile ``h[i, j]`` (world units) sampled with
  spacing ``s``; sample ``(i, j)`` (any integers, taken modulo the tile) sits at
  world ``x = j·s, y = −i·s`` (x = +col, y = −row).  The tile is repeated to
  cover a rectangular *region*, so every view (distance) sees the **same world
  surface**; only the crop differs.
* The mesh has one vertex per height sample and two triangles per grid cell,
  without vertex normals, so Mitsuba shades with the geometric (face) normal:
  the render is a true piecewise-planar Lambertian surface.
* The albedo is a float32 ``bitmap`` texture (``raw=True``: never sRGB
  decoded), ``wrap_mode=repeat``, ``filter_type=bilinear``, with texcoords such
  that texel ``(i, j)`` is centred on height sample ``(i, j)``: inside a mesh
  cell the albedo is the bilinear interpolation of its four vertex albedos
  (which the exact truth integrates; the ray-cast truth evaluates the texture
  at its hit points).
* The light is a ``directional`` emitter of irradiance ``E`` whose direction is
  :func:`pbrtex.conventions.mitsuba_direction` of the light vector ``L``, or a
  ``point`` / ``spot`` lamp of intensity ``E·R²`` at ``R·L`` from the view
  centre (:class:`Lamp`); its strength may be coloured per channel.
* Capture effects (docs/DESIGN.md §2), each off by default: a specular reflection
  (:class:`Specular`: Lambertian body + GGX lobe, or Mitsuba's
  ``roughplastic``), inter-reflections (``path``), finite lamps and light
  colours.  :meth:`LoadedScene.render` also renders the parts of an image that
  the effects' truth needs (its direct light, its specular reflection) from the
  same samples, and :func:`load_flat_scene` the flat-field target.  BSDFs and
  emitters are built by :func:`_bsdf_dict` and :func:`_emitter_dict`, for any
  mesh.
* The camera looks straight down −z at the view centre: ``perspective`` (the
  field of view is derived from the pixel footprint at ``z = 0`` and the camera
  distance) or ``orthographic`` (same footprint).  The film is an ``hdrfilm``
  (linear RGB float32) with a **box** pixel filter.

Ground truth (:meth:`LoadedScene.truth`): by default exact footprint means
computed from the same mesh, camera and albedo in numpy (:mod:`pbrtex.truth`:
triangles clipped to the pixel squares; the lit maps and the rare perspective
pixels where the projection folds are sampled, with their standard error);
``method="raycast"`` keeps the earlier estimate, ``samples²`` stratified
primary rays per pixel through the Mitsuba sensor.

Reproducibility: :meth:`LoadedScene.render` gives bitwise identical images for
a seed whatever the thread count (``mi.render`` does not in the LLVM variants;
see :meth:`LoadedScene._render_jit`), and the truth is deterministic.

Variants: ``llvm_ad_rgb`` needs Dr.Jit's LLVM backend with LLVM >= 16 (the
Debian/Ubuntu default LLVM 14 is refused by Dr.Jit and LLVM 15 makes it abort
the process with ``LLVM ERROR: Cannot select ... fmaximum``), so the check runs
in a subprocess; ``DRJIT_LIBLLVM_PATH`` picks the library.  ``scalar_rgb``
renders with Mitsuba's CPU tiles (the exact truth is numpy, the same in every
variant; the ray-cast truth casts one ray at a time there: slow, meant for
small images on machines without a usable LLVM).
"""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .conventions import mitsuba_direction, unit_lights
from .geometry import (FACET_MESHES, LAMP_KINDS, SPECULAR_MODELS, FacetMesh, HeightTile, Lamp, RenderSettings,
                       Specular, View, cell_points, facet_mesh_arrays, heightfield_arrays, lamp_field, mesh_region,
                       spot_falloff, truth_pattern)

__all__ = [
    "VARIANTS",
    "LLVMUnavailableError",
    "llvm_status",
    "select_variant",
    "scene_dict",
    "flat_scene_dict",
    "radiance_share",
    "RENDER_PARTS",
    "LoadedScene",
    "load_scene",
    "load_flat_scene",
    "effective_spp",
    "resolve_variant",
    "TRUTH_METHODS",
    "set_thread_count",
    "probe_surface",
    "load_facet_scene",
    # the scene's description, :mod:`pbrtex.geometry` (re-exported: the arguments of the functions above)
    "View",
    "Specular",
    "Lamp",
    "SPECULAR_MODELS",
    "LAMP_KINDS",
    "RenderSettings",
    "HeightTile",
    "mesh_region",
    "heightfield_arrays",
    "spot_falloff",
    "lamp_field",
    "truth_pattern",
    "cell_points",
    "FACET_MESHES",
    "FacetMesh",
    "facet_mesh_arrays",
]


#: Variants pbrtex can render with ("auto" picks the first usable one).
VARIANTS = ("llvm_ad_rgb", "scalar_rgb")

#: Oldest LLVM the Dr.Jit LLVM backend can compile Mitsuba's kernels with
#: (LLVM 14 is refused by Dr.Jit; LLVM 15 aborts with ``Cannot select ... fmaximum``).
MIN_LLVM = 16


class LLVMUnavailableError(RuntimeError):
    """The LLVM backend (``llvm_ad_rgb``) was requested but cannot run here."""


# --------------------------------------------------------------------- variant
def llvm_status() -> tuple[bool, str]:
    """Whether Dr.Jit's LLVM backend is usable in this environment.

    The check runs in a subprocess (once per process, cached) because a bad
    LLVM can make Dr.Jit abort the whole process.  ``DRJIT_LIBLLVM_PATH``
    selects the library, as for Dr.Jit itself.

    Returns
    -------
    ok : bool
    message : str
        The detected LLVM version, or why the backend is unusable.
    """
    global _LLVM_STATUS
    if _LLVM_STATUS is None:
        code = ("import drjit as dr\n"
                "print('VERSION', '.'.join(map(str, dr.detail.llvm_version())))\n")
        try:
            r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               timeout=120, env=os.environ.copy())
            out = r.stdout + r.stderr
        except (OSError, subprocess.SubprocessError) as exc:  # pragma: no cover
            _LLVM_STATUS = (False, f"cannot probe Dr.Jit's LLVM backend: {exc}")
            return _LLVM_STATUS
        ver = None
        for line in r.stdout.splitlines():
            if line.startswith("VERSION "):
                try:
                    ver = tuple(int(v) for v in line.split()[1].split("."))
                except ValueError:
                    ver = None
        lib = os.environ.get("DRJIT_LIBLLVM_PATH")
        where = f" (DRJIT_LIBLLVM_PATH={lib})" if lib else ""
        if r.returncode != 0 or ver is None:
            last = out.strip().splitlines()[-1] if out.strip() else f"exit status {r.returncode}"
            _LLVM_STATUS = (False, f"Dr.Jit's LLVM backend failed to start{where}: {last}")
        elif ver[0] < 0:
            _LLVM_STATUS = (False, f"Dr.Jit found no usable LLVM library{where}; install LLVM >= {MIN_LLVM} "
                                   "(e.g. the Debian package libllvm19) or set DRJIT_LIBLLVM_PATH")
        elif ver[0] < MIN_LLVM:
            _LLVM_STATUS = (False, f"Dr.Jit loaded LLVM {'.'.join(map(str, ver))}{where}, but Mitsuba's kernels "
                                   f"need LLVM >= {MIN_LLVM}; install libllvm19 or set DRJIT_LIBLLVM_PATH")
        else:
            _LLVM_STATUS = (True, f"LLVM {'.'.join(map(str, ver))}{where}")
    return _LLVM_STATUS


_LLVM_STATUS: tuple[bool, str] | None = None


def select_variant(requested: str = "auto") -> str:
    """Choose and activate a Mitsuba variant.

    Parameters
    ----------
    requested : {"auto", "llvm_ad_rgb", "scalar_rgb"}
        ``"auto"`` uses ``llvm_ad_rgb`` when Dr.Jit's LLVM backend is usable
        (LLVM >= 16) and otherwise falls back to ``scalar_rgb`` with a warning.

    Returns
    -------
    str
        The active variant.

    Raises
    ------
    ValueError
        Unknown variant name.
    LLVMUnavailableError
        ``llvm_ad_rgb`` requested explicitly but unusable (message says why).
    """
    variant = resolve_variant(requested)
    import mitsuba as mi

    if mi.variant() != variant:
        mi.set_variant(variant)
    return variant


def resolve_variant(requested: str = "auto") -> str:
    """The variant :func:`select_variant` would activate, without importing Mitsuba."""
    if requested not in ("auto",) + VARIANTS:
        raise ValueError(f"variant: unknown Mitsuba variant {requested!r}; choose auto, " + ", ".join(VARIANTS))
    if requested == "scalar_rgb":
        return requested
    ok, msg = llvm_status()
    if ok:
        return "llvm_ad_rgb"
    if requested == "llvm_ad_rgb":
        raise LLVMUnavailableError(f"variant llvm_ad_rgb is not usable: {msg}")
    warnings.warn(f"{msg}; falling back to the (slow) scalar_rgb variant", RuntimeWarning, stacklevel=2)
    return "scalar_rgb"


def effective_spp(sampler: str, spp: int) -> int:
    """Samples per pixel Mitsuba actually takes for a requested count.

    ``multijitter`` and ``stratified`` round the count up to a grid (e.g.
    multijitter 32 → 35, stratified 32 → 36); pbrtex passes the rounded count
    to Mitsuba itself so that Mitsuba does not warn at every image, and records
    it.  Needs an active variant.
    """
    import mitsuba as mi

    level = mi.log_level()
    mi.set_log_level(mi.LogLevel.Error)
    try:
        return int(mi.load_dict({"type": sampler, "sample_count": int(spp)}).sample_count())
    finally:
        mi.set_log_level(level)


def set_thread_count(n: int | None) -> None:
    """Limit Dr.Jit's worker threads (``None``: leave the default, all cores)."""
    if n is None:
        return
    import drjit as dr

    dr.set_thread_count(max(1, int(n)))


# --------------------------------------------------------------------- specs
# --------------------------------------------------------------------- scene
def _sensor_dict(view: View, settings: RenderSettings) -> dict[str, Any]:
    import mitsuba as mi

    h, w = view.image_size
    cx, cy = view.centre
    d = view.camera_distance
    look = mi.ScalarTransform4f().look_at(origin=[cx, cy, d], target=[cx, cy, 0.0], up=[0.0, 1.0, 0.0])
    film = {"type": "hdrfilm", "width": int(w), "height": int(h), "rfilter": {"type": "box"},
            "pixel_format": "rgb", "component_format": "float32", "sample_border": False}
    sampler = {"type": settings.sampler, "sample_count": effective_spp(settings.sampler, settings.spp)}
    if view.camera == "perspective":
        return {"type": "perspective", "fov": view.fov_x_deg, "fov_axis": "x", "to_world": look,
                "near_clip": 1e-3 * d, "far_clip": 10.0 * d + 10.0, "film": film, "sampler": sampler}
    half = 0.5 * view.extent[0]
    return {"type": "orthographic", "to_world": look @ mi.ScalarTransform4f().scale([half, half, 1.0]),
            "near_clip": 1e-4, "far_clip": 10.0 * d + 10.0, "film": film, "sampler": sampler}


def _light_transform(light: Sequence[float]) -> Any:
    import mitsuba as mi

    d = mitsuba_direction(np.asarray(light, np.float64))
    up = [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0]
    return mi.ScalarTransform4f().look_at(origin=[0.0, 0.0, 0.0], target=[float(v) for v in d], up=up)


def _spot_transform(position: Sequence[float], target: Sequence[float]) -> Any:
    """A spot lamp at ``position`` aimed at ``target`` (Mitsuba's spot emits along its local +z)."""
    import mitsuba as mi

    d = np.asarray(target, np.float64) - np.asarray(position, np.float64)
    up = [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 * np.linalg.norm(d) else [1.0, 0.0, 0.0]
    return mi.ScalarTransform4f().look_at(origin=[float(v) for v in position], target=[float(v) for v in target],
                                          up=up)


def _integrator_dict(settings: RenderSettings, max_depth: int | None = None) -> dict[str, Any]:
    # block_size: the scalar variants seed each pixel's sampler from its image
    # tile, and by default pick the tile size from the thread count; a fixed
    # size keeps scalar renders identical for any thread count (JIT ignores it).
    if settings.integrator == "direct":
        # A delta light cannot be hit by BSDF samples: emitter sampling only.
        return {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0, "block_size": 32}
    depth = int(settings.max_depth if max_depth is None else max_depth)
    return {"type": "path", "max_depth": depth, "block_size": 32}


def _albedo_texture(albedo: NDArray[np.float32], scale: float = 1.0) -> dict[str, Any]:
    """The albedo bitmap (raw linear values, repeating, bilinear; texel (i, j) on vertex (i, j))."""
    import mitsuba as mi

    a = np.asarray(albedo, np.float32)
    if scale != 1.0:
        a = a * np.float32(scale)
    a = np.array(a, dtype=np.float32, order="C", copy=True)  # Bitmap needs a writable array
    return {"type": "bitmap", "bitmap": mi.Bitmap(a), "raw": True, "filter_type": "bilinear", "wrap_mode": "repeat"}


def _constant_texture(value: float) -> dict[str, Any]:
    """A uniform texture of any value (a raw bitmap: Mitsuba's ``rgb`` reflectances must lie in [0, 1])."""
    import mitsuba as mi

    return {"type": "bitmap", "bitmap": mi.Bitmap(np.full((2, 2, 3), value, np.float32)), "raw": True,
            "filter_type": "nearest", "wrap_mode": "repeat"}


def _bsdf_dict(albedo: NDArray[np.float32], specular: Specular | None = None) -> dict[str, Any]:
    """Mitsuba BSDF of the surface: Lambertian ``diffuse`` with the albedo texture, or with a specular
    reflection (:class:`Specular`; weight 0 is the Lambertian surface).

    Parameters
    ----------
    albedo : ndarray, shape (N, M, 3)
        Linear albedo texture (texel (i, j) centred on vertex (i, j)).
    specular : Specular, optional
    """
    if specular is None or specular.weight == 0:
        return {"type": "diffuse", "reflectance": _albedo_texture(albedo)}
    lobe = {"distribution": "ggx", "alpha": float(specular.roughness)}
    if specular.model == "roughplastic":
        return {"type": "roughplastic", **lobe, "int_ior": float(specular.ior), "ext_ior": 1.0, "nonlinear": False,
                "diffuse_reflectance": _albedo_texture(albedo), "specular_reflectance": float(specular.weight)}
    # dichromatic: ½·diffuse(2ρ) + ½·lobe(2w) is exactly ρ/π + w·lobe (the factors 2 and ½ are exact in binary)
    return {"type": "blendbsdf", "weight": 0.5,
            "bsdf_0": {"type": "diffuse", "reflectance": _albedo_texture(albedo, 2.0)},
            "bsdf_1": {"type": "roughconductor", **lobe, "eta": float(specular.ior), "k": 0.0,
                       "specular_reflectance": _constant_texture(2.0 * float(specular.weight))}}


#: Parameter (under the surface's BSDF) holding the albedo bitmap, per BSDF type of :func:`_bsdf_dict`.
_ALBEDO_PARAM = {"diffuse": "reflectance.data", "roughplastic": "diffuse_reflectance.data",
                 "blendbsdf": "bsdf_0.reflectance.data"}


def _strength(settings: RenderSettings, colour: Sequence[float] | None = None) -> Any:
    """Emitter strength: ``E`` (directional) or ``I = E·R²`` (point, spot), times the light colour if given."""
    lamp = settings.lamp
    base = float(settings.irradiance)
    if lamp is not None and lamp.finite:
        base *= float(lamp.distance) ** 2
    if colour is None:
        return base
    return {"type": "rgb", "value": [base * float(c) for c in colour]}


def _emitter_dict(light: Sequence[float], settings: RenderSettings, colour: Sequence[float] | None = None,
                  centre: tuple[float, float] = (0.0, 0.0)) -> dict[str, Any]:
    """Mitsuba emitter for the light vector ``L`` (:class:`Lamp`; None = directional).

    Directional: irradiance ``E`` across the beam travelling along ``−L``
    (:func:`pbrtex.conventions.mitsuba_direction`).  Point and spot: intensity
    ``E·R²`` at :meth:`pbrtex.geometry.Lamp.position` (``centre + R·L`` on the
    nominal circle; the spot aimed at :meth:`~pbrtex.geometry.Lamp.aim_target`,
    the centre).  ``colour`` multiplies the strength per
    channel (None: white).
    """
    unit_lights(light, "light", tol=None)
    lamp = settings.lamp
    strength = _strength(settings, colour)
    if lamp is None or lamp.kind == "directional":
        return {"type": "directional", "irradiance": strength, "to_world": _light_transform(light)}
    c3 = (float(centre[0]), float(centre[1]), 0.0)
    pos = lamp.position(light, c3)
    if lamp.kind == "point":
        return {"type": "point", "intensity": strength, "position": [float(v) for v in pos]}
    return {"type": "spot", "intensity": strength, "cutoff_angle": float(np.degrees(lamp.cutoff)),
            "beam_width": float(np.degrees(lamp.beam_width)),
            "to_world": _spot_transform(pos, lamp.aim_target(light, c3))}


def _build_mesh(tile: HeightTile, region: tuple[int, int, int, int], specular: Specular | None = None) -> Any:
    import mitsuba as mi

    vertices, faces, texcoords = heightfield_arrays(tile, region)
    bsdf = mi.load_dict(_bsdf_dict(tile.albedo, specular))
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh("heightfield", vertices.shape[0], faces.shape[0], props,
                   has_vertex_normals=False, has_vertex_texcoords=True)
    p = mi.traverse(mesh)
    # type(...)(array) works in both JIT and scalar variants (mi.Float(ndarray) fails in scalar).
    p["vertex_positions"] = type(p["vertex_positions"])(vertices.ravel())
    p["faces"] = type(p["faces"])(faces.ravel())
    p["vertex_texcoords"] = type(p["vertex_texcoords"])(texcoords.ravel())
    p.update()
    return mesh


def scene_dict(tile: HeightTile, view: View, settings: RenderSettings, light: Sequence[float] = (0.0, 0.0, 1.0),
               margin: float = 0.0, colour: Sequence[float] | None = None) -> dict[str, Any]:
    """Mitsuba scene dictionary (for :func:`mitsuba.load_dict`) of a height field.

    Parameters
    ----------
    tile : HeightTile
    view : View
    settings : RenderSettings
    light : (3,) array_like
        Light vector ``L`` (surface → light).
    margin : float
        Extra mesh in world units around the view (for shadows cast from outside).
    colour : (3,) array_like, optional
        Light colour (linear factors per channel; None: white).

    Returns
    -------
    dict
        ``{"type": "scene", "integrator", "sensor", "light", "surface"}``; the
        surface is an already built :class:`mitsuba.Mesh`.  Needs an active
        variant (:func:`select_variant`).
    """
    return {
        "type": "scene",
        "integrator": _integrator_dict(settings),
        "sensor": _sensor_dict(view, settings),
        "light": _emitter_dict(light, settings, colour, view.centre),
        "surface": _build_mesh(tile, mesh_region(view, tile, margin), settings.specular),
    }


def flat_scene_dict(view: View, settings: RenderSettings, light: Sequence[float] = (0.0, 0.0, 1.0),
                    colour: Sequence[float] | None = None, albedo: float = 1.0) -> dict[str, Any]:
    """Scene of a flat, matte (Lambertian) target of uniform albedo on ``z = 0`` under the same camera and lamp.

    What a flat-field (white reference) capture sees: the direct integrator,
    ``settings``' lamp, sampler and spp, no specular reflection.
    """
    import mitsuba as mi

    if not 0 < albedo <= 1:
        raise ValueError(f"flat target albedo must be in (0, 1], got {albedo}")
    half = 0.5 * max(view.extent) + 1.0
    cx, cy = view.centre
    plane = mi.ScalarTransform4f().translate([float(cx), float(cy), 0.0]) @ mi.ScalarTransform4f().scale(
        [half, half, 1.0])
    flat = RenderSettings(spp=settings.spp, sampler=settings.sampler, integrator="direct",
                          irradiance=settings.irradiance, lamp=settings.lamp)
    return {"type": "scene", "integrator": _integrator_dict(flat), "sensor": _sensor_dict(view, flat),
            "light": _emitter_dict(light, flat, colour, view.centre),
            "surface": {"type": "rectangle", "to_world": plane,
                        "bsdf": {"type": "diffuse", "reflectance": float(albedo)}}}


#: What :meth:`LoadedScene.render` can render: ``"full"`` (the image), ``"direct"`` (light that reached the
#: surface straight from the lamp and was reflected once: the ``path`` integrator at ``max_depth`` 2, with the
#: same random numbers for that first bounce), ``"specular"`` (its specular part: the same with the albedo
#: texture set to 0).
RENDER_PARTS = ("full", "direct", "specular")


def radiance_share(part: ArrayLike, full: ArrayLike) -> NDArray[np.float32]:
    """Share of a pixel's grey radiance ``mean_c`` that a render part carries, ``(H, W)`` float32.

    ``mean_c part / mean_c full``, 0 where the pixel is black; clipped to
    [0, 1] (float32 rounding of a part equal to the whole).

    Parameters
    ----------
    part, full : array_like, shape (H, W, 3)
        Renders of the same samples (:meth:`LoadedScene.render` parts with one seed).
    """
    p = np.asarray(part, np.float64).mean(axis=-1)
    f = np.asarray(full, np.float64).mean(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(f > 0, p / f, 0.0)
    return np.clip(r, 0.0, 1.0).astype(np.float32)


class LoadedScene:
    """A loaded height-field scene whose light can be changed between renders.

    Use :func:`load_scene` (or :func:`load_flat_scene` for a flat-field target).
    """

    def __init__(self, scene: Any, view: View, settings: RenderSettings, variant: str,
                 tile: HeightTile | None = None, margin: float = 0.0) -> None:
        import mitsuba as mi

        self.scene = scene
        self.view = view
        self.settings = settings
        self.variant = variant
        #: The surface and mesh margin the scene was built from (needed by the exact truth).
        self.tile = tile
        self.margin = float(margin)
        self.params = mi.traverse(scene)
        #: Samples per pixel actually rendered (the sampler's rounded count).
        self.spp = int(scene.sensors()[0].sampler().sample_count())
        lamp = settings.lamp
        self._kind = "directional" if lamp is None else lamp.kind
        self._light_key = "light.position" if self._kind == "point" else "light.to_world"
        self._strength_key = "light.intensity.value" if self._kind in ("point", "spot") else "light.irradiance.value"
        for key in (self._light_key, self._strength_key):
            if key not in self.params:  # pragma: no cover - Mitsuba API drift
                raise RuntimeError(f"Mitsuba scene has no parameter {key!r}")
        self._colour: tuple[float, ...] | None = None
        self._direct: Any = None
        #: Keep the camera hits of the last single-pass wavefront for the next render with the same seed
        #: and spp (:meth:`_render_jit`; set it when the images share their camera samples: the hits of a
        #: 400x400 image at 16 spp take about 0.5 GB).
        self.keep_hits = False
        self._hits: Any = None

    # ---------------------------------------------------------------- render
    def set_light(self, light: Sequence[float], colour: Sequence[float] | None = None) -> None:
        """Point the light along ``L`` (surface → light): a directional light's direction, or a
        finite lamp's position :meth:`pbrtex.geometry.Lamp.position` (and a spot's aim,
        :meth:`~pbrtex.geometry.Lamp.aim_target`).

        ``colour`` (linear factors per channel) multiplies the light's
        strength; None is white (a scene never given a colour is not touched).

        Raises
        ------
        ValueError
            ``light`` is not a finite non-zero 3-vector above the horizon
            (:func:`pbrtex.conventions.unit_lights`; any length: the direction
            and the lamp position normalise it).
        """
        unit_lights(light, "light", tol=None)
        if self._kind == "directional":
            self.params[self._light_key] = _light_transform(light)
        else:
            c3 = (float(self.view.centre[0]), float(self.view.centre[1]), 0.0)
            pos = self.settings.lamp.position(light, c3)
            if self._kind == "point":
                self.params[self._light_key] = type(self.params[self._light_key])(*[float(v) for v in pos])
            else:
                self.params[self._light_key] = _spot_transform(pos, self.settings.lamp.aim_target(light, c3))
        want = None if colour is None else tuple(float(c) for c in colour)
        if want != self._colour:
            base = _strength(self.settings)
            rgb = (1.0, 1.0, 1.0) if want is None else want
            self.params[self._strength_key] = type(self.params[self._strength_key])(*[base * c for c in rgb])
            self._colour = want
        self.params.update()

    def render(self, seed: int, spp: int | None = None, part: str = "full") -> NDArray[np.float32]:
        """Render the current light.

        Parameters
        ----------
        seed : int
            Sampler seed, in ``[0, 2³²)``.
        spp : int, optional
            Samples per pixel (default: the sampler's, :attr:`spp`).
        part : {"full", "direct", "specular"}
            :data:`RENDER_PARTS`.  With one seed every part takes the same
            camera samples and the same random numbers up to the first bounce
            (the direct and path integrators draw the emitter and BSDF samples
            of the first vertex in the same order, and a delta lamp's sample is
            deterministic), so ``full − direct`` is exactly the inter-reflected
            light of those samples and ``specular`` exactly the specular part of
            ``direct`` (``tests/test_render_effects.py``: a plane's ``full`` and
            ``direct`` are bitwise equal, and the split matches closed forms).

        Returns
        -------
        ndarray, shape (H, W, 3), float32
            Linear RGB radiance (box-filtered pixel means), bitwise
            reproducible for a given seed and spp.
        """
        import mitsuba as mi

        if part not in RENDER_PARTS:
            raise ValueError(f"part: {part!r} is not one of {list(RENDER_PARTS)}")
        spp = int(spp or self.spp)
        seed = int(seed) & 0xFFFFFFFF
        integrator = None if part == "full" else self._direct_integrator()
        restore = None
        if part == "specular":
            restore = self._zero_albedo()
        try:
            if self.variant == "scalar_rgb":
                # Disjoint fixed-size image tiles, each rendered by one thread and
                # seeded from its position: deterministic.
                img = mi.render(self.scene, seed=seed, spp=spp, integrator=integrator)
                return np.array(img, dtype=np.float32).reshape(self.view.image_size + (3,))
            return self._render_jit(seed, spp, integrator)
        finally:
            if restore is not None:
                restore()

    def _direct_integrator(self) -> Any:
        """The integrator of the ``direct`` part: the scene's own for ``direct``, ``path`` at ``max_depth`` 2."""
        if self.settings.integrator == "direct":
            return self.scene.integrator()
        if self._direct is None:
            import mitsuba as mi

            self._direct = mi.load_dict(_integrator_dict(self.settings, max_depth=2))
        return self._direct

    def _zero_albedo(self) -> Callable[[], None]:
        """Set the surface's albedo texture to 0 (the body reflects nothing); returns the function that restores it."""
        key = None
        if self.tile is not None:
            for name, suffix in _ALBEDO_PARAM.items():
                k = "surface.bsdf." + suffix
                if k in self.params:
                    key = k
                    break
        if key is None:
            raise ValueError("part 'specular': the scene has no albedo texture to switch off")
        old = self.params[key]
        keep = type(old)(np.array(old, np.float32))
        self.params[key] = type(old)(np.zeros(np.array(old).shape, np.float32))
        self.params.update()

        def restore() -> None:
            self.params[key] = keep
            self.params.update()

        return restore

    #: Most Monte Carlo samples per wavefront of :meth:`_render_jit` (rows of pixels per pass).
    MAX_WAVEFRONT = 1 << 24

    def _render_jit(self, seed: int, spp: int, integrator: Any = None) -> NDArray[np.float32]:
        """Render like ``mi.render`` but accumulate pixels deterministically.

        ``mi.render`` in the LLVM variants adds each sample into the film with
        an atomic scatter-add; when the thread pool's work blocks split the
        samples of a pixel (e.g. spp = 35, the multijitter rounding of 32),
        the order of the additions varies from run to run and the float32
        result differs in the last bit.  Here the same wavefront is built as
        in Mitsuba's ``SamplingIntegrator::render`` (pixel-major sample index,
        the sensor's sampler seeded with ``seed``, box filter → the sample's
        integer pixel), each sample's radiance is computed, and
        ``dr.block_sum`` over the ``spp`` consecutive samples of each pixel
        (one thread per pixel, fixed order) gives the pixel sums.  Bitwise
        reproducible for any thread count.

        With the ``direct`` integrator the radiance is :meth:`_shade_direct`
        of the wavefront's camera hits (:meth:`_camera`); with
        :attr:`keep_hits` the hits of the last single-pass wavefront are kept,
        and another light (or part) rendered with the same seed and spp reuses
        them, so a set of images that share their camera samples (the rig's
        ``camera_samples = "shared"``) traces the camera rays once.  Every other integrator gives each sample's
        radiance with its own ``sample`` (as ``mi.render``).
        """
        import drjit as dr
        import mitsuba as mi

        scene = self.scene
        sensor = scene.sensors()[0]
        own = integrator is None or integrator is scene.integrator()
        integrator = scene.integrator() if integrator is None else integrator
        w, h = (int(v) for v in sensor.film().crop_size())
        rows = max(1, min(h, self.MAX_WAVEFRONT // (w * spp)))
        out = np.empty((h, w, 3), np.float32)
        for c, r0 in enumerate(range(0, h, rows)):
            r1 = min(h, r0 + rows)
            # passes after the first get their own, fixed seed
            pass_seed = (seed + c * 0x9E3779B9) & 0xFFFFFFFF
            if own and self.settings.integrator == "direct":
                hits = self._camera(pass_seed, spp, r0, r1, keep=self.keep_hits and rows >= h)
                spec = self._shade_direct(hits)
            else:
                sampler, ray, weight = self._camera_rays(pass_seed, spp, r0, r1)
                spec, _, _ = integrator.sample(scene, sampler, ray, None, True)
                spec = weight * spec
            dr.eval(spec)                     # one kernel for the three channels
            sums = [dr.block_sum(ch, spp) for ch in (spec.x, spec.y, spec.z)]
            dr.eval(sums)
            block = np.stack([np.array(ch, np.float32) for ch in sums], axis=-1)
            out[r0:r1] = (block / np.float32(spp)).reshape(r1 - r0, w, 3)
        return out

    def _camera_rays(self, seed: int, spp: int, r0: int, r1: int) -> tuple[Any, Any, Any]:
        """The sensor's sampler seeded for rows ``r0:r1`` at ``spp``, and the wavefront's camera rays
        (``ray``, ``weight``), pixel-major as in ``SamplingIntegrator::render``."""
        import drjit as dr
        import mitsuba as mi

        sensor = self.scene.sensors()[0]
        sampler = sensor.sampler()
        w, h = (int(v) for v in sensor.film().crop_size())
        n = (r1 - r0) * w * spp
        sampler.set_sample_count(spp)
        sampler.set_samples_per_wavefront(spp)
        sampler.seed(seed, n)
        idx = dr.arange(mi.UInt32, n) // spp
        py = idx // w
        px = idx - py * w
        pos = mi.Vector2f(mi.Float(px), mi.Float(py + r0)) + sampler.next_2d()
        ray, weight = sensor.sample_ray_differential(0.0, 0.0, pos * mi.Vector2f(1.0 / w, 1.0 / h),
                                                      mi.Point2f(0.5, 0.5))
        ray.scale_differential(1.0 / float(np.sqrt(spp)))
        return sampler, ray, weight

    def _camera(self, seed: int, spp: int, r0: int, r1: int, keep: bool) -> tuple[Any, Any, Any]:
        """The camera hits ``(si, bsdf, weight)`` of a wavefront (:meth:`_camera_rays`), evaluated; with
        ``keep`` the last one is kept and returned again for the same ``(seed, spp, r0, r1)``.

        The hits hold only the geometry, which a loaded scene never changes (:meth:`set_light` and
        the ``specular`` part change the emitter and the albedo, which :meth:`_shade_direct` reads).
        """
        import drjit as dr
        import mitsuba as mi

        key = (int(seed), int(spp), int(r0), int(r1))
        if self._hits is not None and self._hits[0] == key:
            return self._hits[1]
        self._hits = None                     # free the old wavefront before tracing the new one
        _, ray, weight = self._camera_rays(seed, spp, r0, r1)
        si = self.scene.ray_intersect(ray, ray_flags=mi.RayFlags.All, coherent=True)
        bsdf = si.bsdf(ray)
        dr.eval(si, bsdf, weight)
        hits = (si, bsdf, weight)
        if keep:
            self._hits = (key, hits)
        return hits

    def _shade_direct(self, hits: tuple[Any, Any, Any]) -> Any:
        """Each camera sample's radiance from the scene's delta light: Mitsuba's ``direct``
        integrator with ``emitter_samples = 1, bsdf_samples = 0`` term by term (the emitter sample
        with its shadow ray, the BSDF value; no emitter is visible to the camera, a delta light
        needs no sample and its MIS weight is 1), so bitwise its ``sample``
        (``tests/test_render.py::test_shared_camera_hits_render_the_integrators_bits``)."""
        import drjit as dr
        import mitsuba as mi

        si, bsdf, weight = hits
        active = si.is_valid() & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
        ds, em = self.scene.sample_emitter_direction(si, mi.Point2f(0.5, 0.5), True, active)
        active &= ds.pdf != 0.0
        val = bsdf.eval(mi.BSDFContext(), si, si.to_local(ds.d), active)
        return weight * dr.select(active, em * val, mi.Color3f(0.0))

    # ----------------------------------------------------------------- truth
    def truth(self, lights: Sequence[Sequence[float]], samples: int = 4, chunk: int = 1 << 20,
              method: str = "exact", seed: int = 0) -> dict[str, Any]:
        """Ground-truth maps of the view (docs/DESIGN.md §2): footprint means over each pixel.

        Parameters
        ----------
        lights : sequence of (3,) array_like
            Light vectors ``L`` for the lit-fraction maps.
        samples : int
            ``"exact"``: chords per pixel width of the sampled lit maps and the
            least rays per axis of fold pixels (:func:`pbrtex.truth.footprint_truth`);
            ``"raycast"``: rays per pixel per axis (``samples²`` per pixel).
        chunk : int
            ``"raycast"``: maximum rays per batch (whole image rows; JIT variants).
        method : {"exact", "raycast"}
            See :data:`TRUTH_METHODS`.
        seed : int
            Jitter of the sampled parts (``"exact"``; the ray cast is a fixed pattern).

        Returns
        -------
        dict
            ``height`` (H, W); ``p``, ``q`` (H, W); ``normal`` (H, W, 3):
            normalised mean of n̂; ``albedo`` (H, W, 3); ``rho_normal``
            (H, W, 3, 3): ``(E/π)·mean(ρ_c n̂)`` indexed ``[..., c, xyz]``;
            ``lit`` (K, H, W): lit fraction of the footprint for light ``k``;
            ``hit`` (H, W): covered fraction (1 unless the mesh does not cover
            the view); all float32.  ``stderr``: dict of the estimated standard
            error of each map (``normal`` as an angle in degrees), or None
            (``"raycast"`` estimates none); ``fold`` (H, W) bool: pixels that
            were sampled (``"exact"``); ``info``: dict of what was done.
        """
        if method not in TRUTH_METHODS:
            raise ValueError(f"truth method: unknown {method!r}; choose " + ", ".join(TRUTH_METHODS))
        if method == "raycast":
            return self._truth_raycast(lights, samples, chunk)
        if self.tile is None:
            raise ValueError("truth method 'exact' needs the scene's tile: load it with load_scene")
        from . import truth as truth_mod  # numba: loaded when the truth is first asked for

        res = truth_mod.footprint_truth(self.tile, self.view, lights, margin=self.margin, samples=samples,
                                        irradiance=self.settings.irradiance, seed=seed)
        return {**res.maps, "stderr": res.stderr, "fold": res.fold, "info": res.info}

    def _truth_raycast(self, lights: Sequence[Sequence[float]], samples: int, chunk: int) -> dict[str, Any]:
        """The ray-cast estimate: ``samples²`` primary rays per pixel at :func:`truth_pattern`; means over the hits."""
        samples = int(samples)
        if samples < 1:
            raise ValueError(f"truth samples must be >= 1, got {samples}")
        lights_a = unit_lights(np.asarray(lights, np.float64).reshape(-1, 3), "lights", min_count=0, tol=None)
        h, w = self.view.image_size
        tt = samples * samples
        off = truth_pattern(samples).reshape(tt, 2)               # (x, y) within the pixel
        rows_per_chunk = max(1, int(chunk) // (w * tt))
        sums: dict[str, NDArray[np.float64]] = {}
        for r0 in range(0, h, rows_per_chunk):
            r1 = min(h, r0 + rows_per_chunk)
            # ray k -> (row, col, sample), row-major, so a pixel's rays are consecutive
            px = (np.arange(w)[None, :, None] + off[None, None, :, 0]) / w
            py = (np.arange(r0, r1)[:, None, None] + off[None, None, :, 1]) / h
            px, py = np.broadcast_arrays(px, py)
            part = self._cast_sums(np.stack([px.ravel(), py.ravel()], axis=1), lights_a, tt)
            for key, val in part.items():
                sums.setdefault(key, []).append(val)  # type: ignore[attr-defined]
        s = {k: np.concatenate(v, axis=-1) for k, v in sums.items()}  # type: ignore[arg-type]
        nh = np.maximum(s["hit"], 1.0)
        nsum = s["n"]                                                  # (3, P)
        nmean = nsum / np.maximum(np.linalg.norm(nsum, axis=0, keepdims=True), 1e-300)
        e = float(self.settings.irradiance) / np.pi
        res = {
            "height": s["z"] / nh,
            "p": s["p"] / nh,
            "q": s["q"] / nh,
            "normal": np.moveaxis(nmean, 0, -1),
            "albedo": np.moveaxis(s["alb"] / nh, 0, -1),
            "rho_normal": e * np.moveaxis(s["rn"].reshape(3, 3, -1) / nh, -1, 0),
            "lit": s["lit"] / tt,
            "hit": s["hit"] / tt,
        }
        shapes = {"normal": (h, w, 3), "albedo": (h, w, 3), "rho_normal": (h, w, 3, 3), "lit": (len(lights_a), h, w)}
        out: dict[str, Any] = {k: np.asarray(v, np.float32).reshape(shapes.get(k, (h, w))) for k, v in res.items()}
        out.update(stderr=None, fold=np.zeros((h, w), bool),
                   info={"method": "raycast", "rays_per_pixel": tt})
        return out

    def _cast_sums(self, pos: NDArray[np.float64], lights: NDArray[np.float64], tt: int
                   ) -> dict[str, NDArray[np.float64]]:
        """Per-pixel sums over ``tt`` consecutive rays at film positions ``pos`` (R, 2).

        Returns ``hit`` (P,), ``z``, ``p``, ``q`` (P,), ``n``, ``alb`` (3, P) and
        ``rn`` (9, P: albedo channel c times normal component j at ``3c + j``)
        summed over the rays that hit, ``lit`` (K, P) summed over all rays.
        """
        scene = self.scene
        sensor = scene.sensors()[0]
        bsdf = scene.shapes()[0].bsdf()
        if self.variant == "scalar_rgb":
            per_ray = _cast_scalar(scene, sensor, bsdf, pos, lights)
            # explicit pixel count: -1 cannot be inferred for the (0, R) lit array of no lights
            return {k: v.reshape(v.shape[:-1] + (v.shape[-1] // tt, tt)).sum(-1) for k, v in per_ray.items()}
        import drjit as dr
        import mitsuba as mi

        h, w = self.view.image_size
        p2 = mi.Point2f(mi.Float(pos[:, 0].astype(np.float32)), mi.Float(pos[:, 1].astype(np.float32)))
        ray, _ = sensor.sample_ray(0.0, 0.5, p2, mi.Point2f(0.5, 0.5))
        si = scene.ray_intersect(ray)
        valid = si.is_valid()
        # A ray exactly on a triangle edge can slip through the mesh (the
        # intersector is not watertight): retry such rays nudged by 1e-3 pixel.
        ray2, _ = sensor.sample_ray(0.0, 0.5, p2 + mi.Vector2f(0.61e-3 / w, 0.37e-3 / h), mi.Point2f(0.5, 0.5))
        si2 = scene.ray_intersect(ray2, ~valid)
        si = dr.select(valid, si, si2)
        valid = si.is_valid()
        one = dr.select(valid, mi.Float(1.0), mi.Float(0.0))
        n = si.n
        nz = dr.select(valid, n.z, 1.0)
        alb = bsdf.eval_diffuse_reflectance(si, valid)
        vals = {"hit": [one], "z": [si.p.z * one], "p": [-n.x / nz * one], "q": [-n.y / nz * one],
                "n": [n.x * one, n.y * one, n.z * one], "alb": [alb[0] * one, alb[1] * one, alb[2] * one],
                "rn": [alb[c] * nj * one for c in range(3) for nj in (n.x, n.y, n.z)], "lit": []}
        for L in lights:
            lv = mi.Vector3f(*[float(c) for c in L])
            facing = valid & (dr.dot(n, lv) > 0)
            occ = scene.ray_test(si.spawn_ray(lv), facing)
            vals["lit"].append(dr.select(facing & ~occ, mi.Float(1.0), mi.Float(0.0)))
        out = {k: [dr.block_sum(x, tt) for x in v] for k, v in vals.items()}
        dr.eval(out)
        res = {k: np.stack([np.array(x, np.float64) for x in v]) if v else np.zeros((0, pos.shape[0] // tt))
               for k, v in out.items()}
        for k in ("hit", "z", "p", "q"):
            res[k] = res[k][0]
        return res


#: Ground-truth methods of :meth:`LoadedScene.truth`: ``"exact"`` (:mod:`pbrtex.truth`: clipping, exact
#: geometry, sampled lit maps with their standard error) and ``"raycast"`` (the earlier estimate:
#: ``samples²`` stratified primary rays per pixel through the Mitsuba sensor).
TRUTH_METHODS = ("exact", "raycast")

def _cast_scalar(scene: Any, sensor: Any, bsdf: Any, pos: NDArray[np.float64],
                 lights: NDArray[np.float64], nudge: tuple[float, float] = (0.0, 0.0)
                 ) -> dict[str, NDArray[np.float64]]:
    """Per-ray values, one ray at a time (scalar variants; slow, for small images).

    Same fields as :meth:`LoadedScene._cast_sums` before the per-pixel sums,
    with the ray index last.
    """
    import drjit as dr
    import mitsuba as mi

    n_rays = pos.shape[0]
    out = {"hit": np.zeros(n_rays), "z": np.zeros(n_rays), "p": np.zeros(n_rays), "q": np.zeros(n_rays),
           "n": np.zeros((3, n_rays)), "alb": np.zeros((3, n_rays)), "rn": np.zeros((9, n_rays)),
           "lit": np.zeros((len(lights), n_rays))}
    lv = [mi.Vector3f(*[float(c) for c in L]) for L in lights]
    film = sensor.film().crop_size()
    for k in range(n_rays):
        for dx, dy in ((0.0, 0.0), (0.61e-3 / film[0], 0.37e-3 / film[1])):   # retry as in the JIT path
            ray, _ = sensor.sample_ray(0.0, 0.5, mi.Point2f(float(pos[k, 0] + dx), float(pos[k, 1] + dy)),
                                       mi.Point2f(0.5, 0.5))
            si = scene.ray_intersect(ray)
            if si.is_valid():
                break
        if not si.is_valid():
            continue
        n = np.array([si.n.x, si.n.y, si.n.z], np.float64)
        out["hit"][k] = 1.0
        out["z"][k] = si.p.z
        out["p"][k] = -n[0] / n[2]
        out["q"][k] = -n[1] / n[2]
        out["n"][:, k] = n
        a = bsdf.eval_diffuse_reflectance(si)
        out["alb"][:, k] = [a[0], a[1], a[2]]
        out["rn"][:, k] = np.outer(out["alb"][:, k], n).ravel()
        for li, L in enumerate(lv):
            if dr.dot(si.n, L) > 0 and not scene.ray_test(si.spawn_ray(L)):
                out["lit"][li, k] = 1.0
    return out


def load_scene(tile: HeightTile, view: View, settings: RenderSettings, margin: float = 0.0,
               variant: str = "auto") -> LoadedScene:
    """Select the variant, build and load a height-field scene.

    Parameters
    ----------
    tile, view, settings, margin
        See :func:`scene_dict`.
    variant : str
        See :func:`select_variant`.

    Returns
    -------
    LoadedScene
    """
    import mitsuba as mi

    active = select_variant(variant)
    scene = mi.load_dict(scene_dict(tile, view, settings, margin=margin))
    return LoadedScene(scene, view, settings, active, tile=tile, margin=margin)


def load_flat_scene(view: View, settings: RenderSettings, variant: str = "auto", albedo: float = 1.0) -> LoadedScene:
    """Select the variant and load the flat-field target of a view (:func:`flat_scene_dict`).

    Its :meth:`LoadedScene.render` is the flat field ``albedo·E(x)·(n̂·L(x))/π``
    of the lamp: what ``pbrtex import``'s flat-field correction expects (docs/IMPORT.md).
    """
    import mitsuba as mi

    active = select_variant(variant)
    scene = mi.load_dict(flat_scene_dict(view, settings, albedo=albedo))
    flat = RenderSettings(spp=settings.spp, sampler=settings.sampler, integrator="direct",
                          irradiance=settings.irradiance, lamp=settings.lamp)
    return LoadedScene(scene, view, flat, active)


# ----------------------------------------------------------------- probes
def probe_surface(tile: HeightTile, xy: ArrayLike, lights: ArrayLike, *, variant: str = "auto",
                  chunk: int = 1 << 20) -> dict[str, NDArray[Any]]:
    """The mesh surface over world points ``(x, y)``: face normal, albedo, and which lights reach it.

    A vertical ray cast down onto the height-field mesh (the one that is
    rendered: the tile repeated, two triangles per cell, :func:`heightfield_arrays`)
    finds the surface point above each ``(x, y)``; there, ``lit[k]`` is true
    when light ``k`` is in front of the facet (``n̂·L > 0``) and Mitsuba's
    ``ray_test`` of the shadow ray toward ``L`` finds no occluder.  These are
    the quantities behind :meth:`LoadedScene.truth`, at points the caller
    chooses instead of through a camera; they are exact for the mesh (up to
    the intersector's float32 precision), so a point exactly on a mesh edge or
    a shadow boundary may go either way: choose points off the sample lattice
    (e.g. :func:`truth_pattern` positions within the cells).

    Parameters
    ----------
    tile : HeightTile
        The periodic tile (e.g. ``HeightTile.from_surface(textures.make_surface(...))``).
    xy : array_like, shape (..., 2)
        World ``(x, y)`` of the points (``x = col·s``, ``y = −row·s`` at the
        samples; any values, the tile repeats).
    lights : array_like, shape (K, 3) or (3,)
        Light vectors ``L`` (surface → light, any non-zero length), elevation > 0
        (:func:`pbrtex.conventions.unit_lights`).
    variant : str
        See :func:`select_variant`.
    chunk : int
        Most points per batch (JIT variants).

    Returns
    -------
    dict
        ``normal`` (..., 3) float64 unit face normal (``n_z > 0``);
        ``height`` (...) the surface z; ``albedo`` (..., 3) the albedo
        texture there (bilinear, as rendered); ``lit`` (K, ...) bool;
        ``hit`` (...) bool (false only if the cast missed the mesh, then the
        other values are NaN / False).

    Raises
    ------
    ValueError
        ``xy`` not of shape (..., 2) or not finite, a light not a finite
        3-vector with ``L_z > 0``.
    """
    pts = np.asarray(xy, np.float64)
    if pts.ndim < 1 or pts.shape[-1] != 2 or not np.all(np.isfinite(pts)):
        raise ValueError(f"xy: expected finite world points of shape (..., 2), got shape {pts.shape}")
    shape = pts.shape[:-1]
    pts = pts.reshape(-1, 2)
    L = unit_lights(lights, "lights", tol=None)
    active = select_variant(variant)
    import mitsuba as mi

    s = tile.spacing
    zmin, zmax = float(np.min(tile.height)), float(np.max(tile.height))
    tan_e = float(np.min(L[:, 2] / np.sqrt(np.maximum(1.0 - L[:, 2] ** 2, 1e-300))))
    margin = (zmax - zmin) / tan_e + 2 * s       # every occluder of a shadow ray lies within this
    region = (int(np.floor(-(pts[:, 1].max() + margin) / s)) - 1, int(np.ceil(-(pts[:, 1].min() - margin) / s)) + 1,
              int(np.floor((pts[:, 0].min() - margin) / s)) - 1, int(np.ceil((pts[:, 0].max() + margin) / s)) + 1)
    scene = mi.load_dict({"type": "scene", "surface": _build_mesh(tile, region)})
    top = zmax + 1.0 + abs(zmax)
    out = {"normal": np.full((pts.shape[0], 3), np.nan), "height": np.full(pts.shape[0], np.nan),
           "albedo": np.full((pts.shape[0], 3), np.nan), "lit": np.zeros((len(L), pts.shape[0]), bool),
           "hit": np.zeros(pts.shape[0], bool)}
    cast = _probe_scalar if active == "scalar_rgb" else _probe_jit
    for p0 in range(0, pts.shape[0], max(1, int(chunk))):
        sl = slice(p0, min(pts.shape[0], p0 + max(1, int(chunk))))
        part = cast(scene, pts[sl], L, top, 1e-4 * s)
        for k, v in part.items():
            if k == "lit":
                out[k][:, sl] = v
            else:
                out[k][sl] = v
    return {k: v.reshape((len(L),) + shape if k == "lit" else shape + v.shape[1:]) for k, v in out.items()}


def _probe_jit(scene: Any, pts: NDArray[np.float64], lights: NDArray[np.float64], top: float,
               nudge: float) -> dict[str, NDArray[Any]]:
    import drjit as dr
    import mitsuba as mi

    down = mi.Vector3f(0.0, 0.0, -1.0)
    x, y = mi.Float(pts[:, 0].astype(np.float32)), mi.Float(pts[:, 1].astype(np.float32))
    si = scene.ray_intersect(mi.Ray3f(mi.Point3f(x, y, top), down))
    valid = si.is_valid()
    # a ray exactly on a triangle edge can slip through the mesh (not watertight): retry it nudged
    si2 = scene.ray_intersect(mi.Ray3f(mi.Point3f(x + 0.61 * nudge, y + 0.37 * nudge, top), down), ~valid)
    si = dr.select(valid, si, si2)
    valid = si.is_valid()
    alb = scene.shapes()[0].bsdf().eval_diffuse_reflectance(si, valid)
    lit = []
    for L in lights:
        lv = mi.Vector3f(*[float(c) for c in L])
        facing = valid & (dr.dot(si.n, lv) > 0)
        lit.append(facing & ~scene.ray_test(si.spawn_ray(lv), facing))
    dr.eval(si, alb, lit)
    hit = np.array(valid, bool)
    n = np.stack([np.array(si.n.x), np.array(si.n.y), np.array(si.n.z)], axis=1).astype(np.float64)
    a = np.stack([np.array(alb[0]), np.array(alb[1]), np.array(alb[2])], axis=1).astype(np.float64)
    n[~hit] = np.nan
    a[~hit] = np.nan
    z = np.where(hit, np.array(si.p.z, np.float64), np.nan)
    return {"normal": n, "height": z, "albedo": a, "lit": np.stack([np.array(m, bool) for m in lit]) & hit,
            "hit": hit}


def _probe_scalar(scene: Any, pts: NDArray[np.float64], lights: NDArray[np.float64], top: float,
                  nudge: float) -> dict[str, NDArray[Any]]:
    """One point at a time (scalar variants; slow, for small probes)."""
    import drjit as dr
    import mitsuba as mi

    P = pts.shape[0]
    out = {"normal": np.full((P, 3), np.nan), "height": np.full(P, np.nan), "albedo": np.full((P, 3), np.nan),
           "lit": np.zeros((len(lights), P), bool), "hit": np.zeros(P, bool)}
    bsdf = scene.shapes()[0].bsdf()
    lv = [mi.Vector3f(*[float(c) for c in L]) for L in lights]
    for k in range(P):
        for dx, dy in ((0.0, 0.0), (0.61 * nudge, 0.37 * nudge)):
            si = scene.ray_intersect(mi.Ray3f(mi.Point3f(float(pts[k, 0] + dx), float(pts[k, 1] + dy), top),
                                              mi.Vector3f(0.0, 0.0, -1.0)))
            if si.is_valid():
                break
        if not si.is_valid():
            continue
        out["hit"][k] = True
        out["normal"][k] = [si.n.x, si.n.y, si.n.z]
        out["height"][k] = si.p.z
        a = bsdf.eval_diffuse_reflectance(si)
        out["albedo"][k] = [a[0], a[1], a[2]]
        for li, v in enumerate(lv):
            out["lit"][li, k] = bool(dr.dot(si.n, v) > 0) and not bool(scene.ray_test(si.spawn_ray(v)))
    return out


def _frame_sensor_dict(frame: View, settings: RenderSettings, axis: tuple[float, float]) -> dict[str, Any]:
    """:func:`_sensor_dict` for a window of a camera whose optical axis passes through ``axis``.

    ``frame`` gives the window: its pixels, their footprint at z = 0, its
    centre and the camera height.  Orthographic: the camera of ``frame``
    itself (no parallax, so its axis does not matter).  Perspective: the
    camera of the same height on ``axis``, with Mitsuba's principal point
    shifted by the window's offset from the axis (in film widths / heights:
    +x right, +y up), so every pixel ray is the ray of the axis camera
    through that window pixel.
    """
    if frame.camera == "orthographic":
        return _sensor_dict(frame, settings)
    on_axis = View(frame.image_size, frame.footprint, frame.camera, frame.camera_distance, tuple(axis))
    out = _sensor_dict(on_axis, settings)
    h, w = frame.image_size
    out["principal_point_offset_x"] = (frame.centre[0] - axis[0]) / (w * frame.footprint)
    out["principal_point_offset_y"] = (frame.centre[1] - axis[1]) / (h * frame.footprint)
    return out


def _facet_mesh(arrays: FacetMesh, reflectance: NDArray[np.float64]) -> Any:
    import mitsuba as mi

    bitmap = np.array(reflectance, dtype=np.float32, order="C", copy=True)
    bsdf = mi.load_dict({"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": {
        "type": "bitmap", "bitmap": mi.Bitmap(bitmap), "raw": True,
        "filter_type": "nearest", "wrap_mode": "clamp"}}})
    props = mi.Properties()
    props["bsdf"] = bsdf
    mesh = mi.Mesh("recovered", arrays.vertices.shape[0], arrays.faces.shape[0], props,
                   has_vertex_normals=True, has_vertex_texcoords=True)
    p = mi.traverse(mesh)
    p["vertex_positions"] = type(p["vertex_positions"])(arrays.vertices.ravel())
    p["faces"] = type(p["faces"])(arrays.faces.ravel())
    p["vertex_normals"] = type(p["vertex_normals"])(arrays.normals.ravel())
    p["vertex_texcoords"] = type(p["vertex_texcoords"])(arrays.texcoords.ravel())
    p.update()
    return mesh


def load_facet_scene(arrays: FacetMesh, reflectance: ArrayLike, frame: View, settings: RenderSettings, *,
                     axis: tuple[float, float] = (0.0, 0.0), light: Sequence[float] = (0.0, 0.0, 1.0),
                     variant: str = "auto") -> LoadedScene:
    """Select the variant and load a facet mesh seen through a window of an on-axis camera.

    The scene uses the rig's conventions (:func:`_integrator_dict`,
    :func:`_light_transform`, the sensor of :func:`_sensor_dict` through
    :func:`_frame_sensor_dict`, rendered by :meth:`LoadedScene.render`); the
    surface is ``arrays`` with a two-sided diffuse BSDF whose reflectance is
    constant per facet (``nearest`` bitmap, ``raw``).

    Parameters
    ----------
    arrays : FacetMesh
        :func:`facet_mesh_arrays` output.
    reflectance : array_like, shape (N, M, 3)
        Diffuse reflectance of each facet (not clipped: the ``direct``
        integrator is linear in it).
    frame : View
        The rendered window (:func:`_frame_sensor_dict`).
    settings : RenderSettings
    axis : (float, float)
        World ``(x, y)`` of the perspective camera's axis.
    light : (3,) array_like
        Initial light vector.
    variant : str
        See :func:`select_variant`.

    Returns
    -------
    LoadedScene
        Whose ``view`` is ``frame``; change the light with ``set_light``.
    """
    import mitsuba as mi

    unit_lights(light, "light", tol=None)
    refl = np.asarray(reflectance, np.float64)
    if refl.ndim != 3 or refl.shape[-1] != 3 or not np.all(np.isfinite(refl)):
        raise ValueError(f"reflectance: expected finite values of shape (N, M, 3), got {refl.shape}")
    active = select_variant(variant)
    scene = mi.load_dict({
        "type": "scene",
        "integrator": _integrator_dict(settings),
        "sensor": _frame_sensor_dict(frame, settings, axis),
        "light": {"type": "directional", "irradiance": float(settings.irradiance), "to_world": _light_transform(light)},
        "surface": _facet_mesh(arrays, refl),
    })
    return LoadedScene(scene, frame, settings, active)
