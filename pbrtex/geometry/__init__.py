"""The Mitsuba-free description of a rendered scene (docs/DESIGN.md §2): numpy and frozen dataclasses.

:mod:`pbrtex.render` (the only module importing Mitsuba) builds its scenes from these;
:mod:`pbrtex.truth` integrates the same mesh; prediction and the capture effects use them without
loading Mitsuba.

``view``
    :class:`View` (a camera looking straight down −z), :class:`HeightTile` (the periodic surface),
    :func:`mesh_region` and :func:`heightfield_arrays` (the rendered mesh), :func:`truth_pattern`
    and :func:`cell_points` (sub-pixel and sub-cell point patterns).
``scene``
    :class:`Specular`, :class:`Lamp`, :class:`RenderSettings` and the closed-form field of a finite
    lamp (:func:`lamp_field`, :func:`spot_falloff`).
``facets``
    :class:`FacetMesh` and :func:`facet_mesh_arrays`: a surface given per pixel of a camera.
"""

from __future__ import annotations

from .facets import FACET_MESHES, FacetMesh, facet_mesh_arrays
from .scene import LAMP_KINDS, SPECULAR_MODELS, Lamp, RenderSettings, Specular, lamp_field, spot_falloff
from .view import TRUTH_ROTATION, HeightTile, View, cell_points, heightfield_arrays, mesh_region, truth_pattern

__all__ = [
    "View", "HeightTile", "mesh_region", "heightfield_arrays", "TRUTH_ROTATION", "truth_pattern", "cell_points",
    "SPECULAR_MODELS", "LAMP_KINDS", "Specular", "Lamp", "RenderSettings", "spot_falloff", "lamp_field",
    "FACET_MESHES", "FacetMesh", "facet_mesh_arrays",
]
