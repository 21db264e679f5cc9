"""Plain descriptions of what is rendered besides the geometry: the specular reflection, the lamp,
the render settings, and the closed-form field of a finite lamp (numpy; docs/DESIGN.md §2).

:mod:`pbrtex.render` turns them into Mitsuba BSDFs, emitters and integrators.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..conventions import light_angles, lamp_position, lamp_vectors, pixel_centres
from .view import View

__all__ = ["SPECULAR_MODELS", "LAMP_KINDS", "Specular", "Lamp", "RenderSettings", "spot_falloff", "lamp_field"]

#: Two tilts (radians) name the same lamp position of :class:`Lamp`'s per-position tables when closer than this.
TILT_MATCH = 1e-7

#: Specular models of :class:`Specular` (docs/DESIGN.md §2): ``"dichromatic"`` keeps the Lambertian body exactly and
#: adds a GGX lobe with the dielectric Fresnel term; ``"roughplastic"`` is Mitsuba's coated dielectric.
SPECULAR_MODELS = ("dichromatic", "roughplastic")

#: Lamp kinds of :class:`Lamp`: a distant light, or a point or spot lamp at a finite distance.
LAMP_KINDS = ("directional", "point", "spot")


@dataclass(frozen=True)
class Specular:
    """A specular (glossy) reflection on the surface, besides its Lambertian albedo (docs/DESIGN.md §2).

    Attributes
    ----------
    model : {"dichromatic", "roughplastic"}
        ``"dichromatic"``: the Lambertian body of albedo ρ exactly as without
        the effect, plus an interface reflection
        ``weight · F(θ_d) · D(h) · G / (4 cos θ_i cos θ_o)`` (GGX ``D``, Smith
        ``G``, the unpolarised dielectric Fresnel term ``F`` of ``ior``): the
        dichromatic reflection model that Barsky–Petrou's colour cue assumes.
        The body ignores the Fresnel transmission, so reflectance can exceed 1
        by up to ``weight · F`` (4 % at normal incidence for ``ior`` 1.5).
        Rendered as Mitsuba's ``blendbsdf`` (weight ½) of ``diffuse`` (2ρ) and
        ``roughconductor`` (``eta = ior``, ``k = 0``: the dielectric Fresnel
        term; reflectance ``2·weight``), which is exactly body + lobe.
        ``"roughplastic"``: Mitsuba's ``roughplastic`` (``nonlinear = false``,
        ``specular_reflectance = weight``): the same lobe over a body whose
        light has crossed the rough interface twice, so the body is *not* the
        Lambertian ρ: measured on a plane (ior 1.5) it is ``k·ρ·cos θ_i/π``
        with k = 0.99, 0.91, 0.79, 0.55 at GGX α 0.01, 0.1, 0.2, 0.5 for light
        from the zenith, 1 % less at θ_i = 35° (the rig's 55° elevation), and
        0.86, 0.79, 0.70, 0.46 at θ_i = 70°.
    weight : float
        Scale of the interface reflection, in [0, 1] (1: a dielectric
        interface; 0: no specular reflection).
    roughness : float
        GGX α of the microfacet distribution (Mitsuba's ``alpha``), in
        (0, 1]: 0.01 is nearly a mirror, 0.3 a rough gloss.
    ior : float
        Relative index of refraction of the interface (> 1; 1.5 for paints,
        plastics and glass).
    """

    model: str = "dichromatic"
    weight: float = 1.0
    roughness: float = 0.2
    ior: float = 1.5

    def __post_init__(self) -> None:
        if self.model not in SPECULAR_MODELS:
            raise ValueError(f"specular model: {self.model!r} is not one of {list(SPECULAR_MODELS)}")
        if not 0.0 <= self.weight <= 1.0:
            raise ValueError(f"specular weight must be in [0, 1], got {self.weight}")
        if not 0.0 < self.roughness <= 1.0:
            raise ValueError(f"specular roughness (GGX alpha) must be in (0, 1], got {self.roughness}")
        if not self.ior > 1.0:
            raise ValueError(f"specular ior must be > 1, got {self.ior}")


@dataclass(frozen=True)
class Lamp:
    """The kind of light source (docs/DESIGN.md §2).

    Attributes
    ----------
    kind : {"directional", "point", "spot"}
        ``directional``: a distant light of irradiance ``E`` across its beam
        (the default rig).  ``point``: an isotropic lamp of intensity
        ``I = E·R²`` at ``R·L`` from the view centre (:func:`pbrtex.conventions.lamp_position`),
        so that the irradiance across its beam at the view centre is ``E``;
        ``spot``: the same lamp aimed at the view centre, its intensity
        falling linearly in angle from 1 at ``beam_width`` to 0 at ``cutoff``
        (Mitsuba's ``spot``; :func:`spot_falloff`).
    distance : float or None
        ``R`` in world units (point and spot lamps, > 0).
    cutoff, beam_width : float or None
        Spot half-angles in radians, ``0 < beam_width < cutoff ≤ π/2``.
    axis_offset : (float, float)
        Where the lamps really are (the rig asymmetries of docs/EFFECTS.md; the defaults are the
        nominal rig): the centre of the lamps' circle minus the view centre, world units on
        ``z = 0`` (a sample off the rig's axis).  The lamp of light vector ``L`` sits at
        ``centre + (dx, dy, 0) + R_τ·L`` (:meth:`position`) and a spot aims at the circle's centre
        ``centre + (dx, dy, 0)`` unless :attr:`aims` turns it.
    distances : tuple of (float, float)
        ``(tilt τ in radians, R_τ)`` per lamp position: its distance from the circle's centre
        (> 0; a position not listed is at ``distance``).  The lamp's intensity stays ``E·R²``
        (the same lamp, nearer or farther).
    aims : tuple of (float, float, float)
        ``(tilt τ, α, ψ)`` radians per lamp position: the spot's axis turned by the angle
        ``α ∈ [0, π/2)`` from the line to the circle's centre, towards the world azimuth ``ψ``
        (in the plane of that line and the horizontal direction ``(cos ψ, sin ψ, 0)``);
        a position not listed is aimed at the centre.
    """

    kind: str = "directional"
    distance: float | None = None
    cutoff: float | None = None
    beam_width: float | None = None
    axis_offset: tuple[float, float] = (0.0, 0.0)
    distances: tuple[tuple[float, float], ...] = ()
    aims: tuple[tuple[float, float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in LAMP_KINDS:
            raise ValueError(f"lamp kind: {self.kind!r} is not one of {list(LAMP_KINDS)}")
        if self.kind != "directional" and not (self.distance is not None and self.distance > 0):
            raise ValueError(f"lamp distance must be > 0 for a {self.kind} lamp, got {self.distance}")
        if self.kind == "spot":
            c, b = self.cutoff, self.beam_width
            if c is None or b is None or not (0 < b < c <= np.pi / 2):
                raise ValueError(f"spot lamp: needs 0 < beam_width < cutoff <= 90 deg, got beam_width {b}, cutoff {c}")
        off = tuple(float(v) for v in self.axis_offset)
        if len(off) != 2 or not all(np.isfinite(off)):
            raise ValueError(f"lamp axis_offset: expected two finite numbers (dx, dy), got {self.axis_offset!r}")
        object.__setattr__(self, "axis_offset", off)
        dists = tuple((float(t), float(r)) for t, r in self.distances)
        aims = tuple((float(t), float(a), float(p)) for t, a, p in self.aims)
        object.__setattr__(self, "distances", dists)
        object.__setattr__(self, "aims", aims)
        if (off != (0.0, 0.0) or dists or aims) and not self.finite:
            raise ValueError("lamp axis_offset, distances and aims need a point or spot lamp")
        if any(not (np.isfinite(r) and r > 0) for _, r in dists):
            raise ValueError(f"lamp distances: each must be > 0, got {[r for _, r in dists]}")
        if aims and self.kind != "spot":
            raise ValueError("lamp aims: only a spot lamp is aimed")
        if any(not (np.isfinite(a) and 0.0 <= a < np.pi / 2 and np.isfinite(p)) for _, a, p in aims):
            raise ValueError(f"lamp aims: each angle must be in [0, 90) deg, got {[a for _, a, _ in aims]} rad")

    @property
    def finite(self) -> bool:
        """Whether the lamp is at a finite distance (point or spot)."""
        return self.kind != "directional"

    @staticmethod
    def _at(table: tuple[tuple[float, ...], ...], light: ArrayLike) -> tuple[float, ...] | None:
        """The entry of a per-position table for the lamp of light vector ``light`` (None: not listed)."""
        if not table:
            return None
        tilt = float(light_angles(np.asarray(light, np.float64))[0])
        for row in table:
            if abs((tilt - row[0] + np.pi) % (2 * np.pi) - np.pi) < TILT_MATCH:
                return row[1:]
        return None

    def circle_centre(self, centre: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
        """``(3,)``: the centre of the lamps' circle, ``centre + (dx, dy, 0)``."""
        c = np.array(centre, np.float64)
        c[:2] += self.axis_offset
        return c

    def position(self, light: ArrayLike, centre: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
        """``(3,)`` world position of the lamp of the (nominal) light vector ``L``: ``centre + (dx, dy, 0)
        + R_τ·L/|L|`` (:func:`pbrtex.conventions.lamp_position` from the circle's centre); the nominal
        ``centre + R·L`` with the default :attr:`axis_offset` and :attr:`distances`."""
        if not self.finite:
            raise ValueError("lamp position: a directional light has none")
        row = self._at(self.distances, light)
        r = float(self.distance) if row is None else row[0]
        return lamp_position(light, r, self.circle_centre(centre))

    def aim_target(self, light: ArrayLike, centre: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
        """``(3,)``: a point on the spot's axis (what it is aimed at): the circle's centre, or with an
        aim error ``(α, ψ)`` the point at the same distance along the axis turned by α toward ψ."""
        c = self.circle_centre(centre)
        row = self._at(self.aims, light)
        if row is None or row[0] == 0.0:
            return c
        alpha, psi = row
        pos = self.position(light, centre)
        d = c - pos
        r = float(np.linalg.norm(d))
        n0 = d / r
        u = np.array([np.cos(psi), np.sin(psi), 0.0])
        w = u - (u @ n0) * n0   # n0 points down (z < 0), u is horizontal: never parallel
        w /= np.linalg.norm(w)
        return pos + r * (np.cos(alpha) * n0 + np.sin(alpha) * w)


@dataclass(frozen=True)
class RenderSettings:
    """Rendering parameters that do not depend on the view.

    Attributes
    ----------
    spp : int
        Samples per pixel (> 0).
    sampler : str
        Mitsuba sampler plugin (``multijitter``, ``stratified``, ``independent``, ...).
    integrator : {"direct", "path"}
    max_depth : int
        Path length limit for ``path`` (``-1``: unlimited).
    irradiance : float
        ``E``, irradiance of the light across its beam (> 0; for a finite
        lamp at the view centre).
    specular : Specular or None
        Specular reflection (None: the Lambertian surface).
    lamp : Lamp or None
        The light source (None: a directional light).
    """

    spp: int = 16
    sampler: str = "multijitter"
    integrator: str = "direct"
    max_depth: int = 8
    irradiance: float = float(np.pi)
    specular: Specular | None = None
    lamp: Lamp | None = None

    def __post_init__(self) -> None:
        if int(self.spp) <= 0:
            raise ValueError(f"spp must be > 0, got {self.spp}")
        if self.integrator not in ("direct", "path"):
            raise ValueError(f"integrator: must be 'direct' or 'path', got {self.integrator!r}")
        if not self.irradiance > 0:
            raise ValueError(f"irradiance must be > 0, got {self.irradiance}")

    @property
    def glossy(self) -> bool:
        """Whether the surface has a specular reflection (a :class:`Specular` of weight > 0)."""
        return self.specular is not None and self.specular.weight > 0



def spot_falloff(cos_angle: ArrayLike, cutoff: float, beam_width: float) -> NDArray[np.float64]:
    """Relative intensity of a spot lamp at an angle θ from its axis (Mitsuba 3's ``spot``).

    1 for ``θ ≤ beam_width``, ``(cutoff − θ)/(cutoff − beam_width)`` between
    them, 0 beyond ``cutoff`` (checked against renders in
    ``tests/test_render_effects.py``).

    Parameters
    ----------
    cos_angle : array_like
        ``cos θ``.
    cutoff, beam_width : float
        Radians, ``0 < beam_width < cutoff``.
    """
    c = np.clip(np.asarray(cos_angle, np.float64), -1.0, 1.0)
    theta = np.arccos(c)
    ramp = np.clip((cutoff - theta) / (cutoff - beam_width), 0.0, 1.0)
    return np.where(theta <= beam_width, 1.0, np.where(theta < cutoff, ramp, 0.0))


def lamp_field(view: View, height: ArrayLike, light: Sequence[float], settings: RenderSettings
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-pixel light vector and irradiance of a finite lamp (closed form, numpy).

    At each pixel's point ``P``: where its centre ray meets the plane
    ``z = height`` (the footprint-mean height, e.g. the truth's ``height``
    map; for the orthographic camera straight below the pixel centre).

    Parameters
    ----------
    view : View
    height : array_like, shape (H, W)
        World z of each pixel's point.
    light : (3,) array_like
        The nominal light vector ``L`` (the lamp's direction from the view centre).
    settings : RenderSettings
        Its ``lamp`` (point or spot) and ``irradiance`` E.

    Returns
    -------
    light : ndarray, shape (H, W, 3)
        Unit vector from ``P`` to the lamp.
    irradiance : ndarray, shape (H, W)
        Irradiance across the beam at ``P``: ``E·R²/|lamp − P|²``, times
        :func:`spot_falloff` for a spot.  Exact for the lamp as rendered
        (a point source; Mitsuba's spot profile), where it really is
        (:meth:`Lamp.position`, :meth:`Lamp.aim_target`: off the nominal
        circle with the rig asymmetries of docs/EFFECTS.md).

    Raises
    ------
    ValueError
        The settings' lamp is not a finite one, or ``height`` has the wrong shape.
    """
    lamp = settings.lamp
    if lamp is None or not lamp.finite:
        raise ValueError("lamp_field: the settings have no point or spot lamp")
    z = np.asarray(height, np.float64)
    if z.shape != tuple(view.image_size):
        raise ValueError(f"height: expected shape {tuple(view.image_size)}, got {z.shape}")
    cx, cy = view.centre
    x0, y0 = pixel_centres(view.image_size, view.footprint, view.centre)
    if view.camera == "perspective":
        k = (view.camera_distance - z) / view.camera_distance
        x0, y0 = cx + (x0 - cx) * k, cy + (y0 - cy) * k
    pts = np.stack([x0, y0, z], axis=-1)
    pos = lamp.position(light, (cx, cy, 0.0))
    vec, r = lamp_vectors(pts, pos)
    e = float(settings.irradiance) * (float(lamp.distance) / r) ** 2
    if lamp.kind == "spot":
        axis = lamp.aim_target(light, (cx, cy, 0.0)) - pos
        axis /= np.linalg.norm(axis)
        e = e * spot_falloff(-(vec @ axis), float(lamp.cutoff), float(lamp.beam_width))
    return vec, e
