"""Plain descriptions of what is rendered besides the geometry: the specular reflection, the lamp,
the render settings, and the closed-form field of a finite lamp (numpy; docs/DESIGN.md §2).

:mod:`pbrtex.render` turns them into Mitsuba BSDFs, emitters and integrators.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..conventions import lamp_position, lamp_vectors, pixel_centres
from .view import View

__all__ = ["SPECULAR_MODELS", "LAMP_KINDS", "Specular", "Lamp", "RenderSettings", "spot_falloff", "lamp_field"]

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
    """

    kind: str = "directional"
    distance: float | None = None
    cutoff: float | None = None
    beam_width: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in LAMP_KINDS:
            raise ValueError(f"lamp kind: {self.kind!r} is not one of {list(LAMP_KINDS)}")
        if self.kind != "directional" and not (self.distance is not None and self.distance > 0):
            raise ValueError(f"lamp distance must be > 0 for a {self.kind} lamp, got {self.distance}")
        if self.kind == "spot":
            c, b = self.cutoff, self.beam_width
            if c is None or b is None or not (0 < b < c <= np.pi / 2):
                raise ValueError(f"spot lamp: needs 0 < beam_width < cutoff <= 90 deg, got beam_width {b}, cutoff {c}")

    @property
    def finite(self) -> bool:
        """Whether the lamp is at a finite distance (point or spot)."""
        return self.kind != "directional"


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
        (a point source; Mitsuba's spot profile).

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
    pos = lamp_position(light, float(lamp.distance), (cx, cy, 0.0))
    vec, r = lamp_vectors(pts, pos)
    e = float(settings.irradiance) * (float(lamp.distance) / r) ** 2
    if lamp.kind == "spot":
        axis = np.array([cx, cy, 0.0]) - pos
        axis /= np.linalg.norm(axis)
        e = e * spot_falloff(-(vec @ axis), float(lamp.cutoff), float(lamp.beam_width))
    return vec, e
