"""Procedural surface catalogue (T1–T25 after the thesis, T26–T29 skewed reliefs, T30–T32 polar reliefs):
periodic, seeded maps.

The catalogue itself is data (``pbrtex/data/textures.toml``, copied to
``scenes/textures.toml`` for reading); this package holds the generators it
names (:mod:`~pbrtex.textures.heights`, :mod:`~pbrtex.textures.albedo`,
:mod:`~pbrtex.textures.polar`, :mod:`~pbrtex.textures.colours`) and the function that turns a catalogue entry
into a sampled :class:`Surface` (:mod:`~pbrtex.textures.catalogue`).

Conventions (docs/DESIGN.md §1, :mod:`pbrtex.conventions`): a height map
``h[row, col]`` sampled every ``spacing`` world units has ``x = +col`` and
``y = −row``.  Heights are in world units.  Every procedural map is **periodic** in both
axes with the tile period ``(N·spacing, M·spacing)``: frequencies are snapped to
tile harmonics and placed objects wrap around the tile edges, so a tile can be
repeated seamlessly.

Each catalogue entry names

* a **height generator** (:data:`HEIGHT_GENERATORS`) with feature sizes in world
  units, and a target ``aasr``: after generation the height is scaled so that
  ``conventions.aasr(*conventions.gradient_from_height(h, spacing))`` equals
  the target exactly (the AASR is linear in the amplitude).  Feature sizes and
  AASR therefore depend only on the spec and the sample spacing, not on the
  tile size or the seed;
* an **albedo generator** (:data:`ALBEDO_GENERATORS`) giving linear-RGB
  reflectance in ``[0, 1]``.  Colours are ``[r, g, b]`` lists or the name of an
  X-Rite ColorChecker patch (``"orange"``, ``"neutral 8 (.23 D)"``, …), converted
  from colour-science's xyY data to linear sRGB (Bradford adaptation to D65).

* or the ``file`` generators (:mod:`~pbrtex.textures.files`): a measured or
  recovered surface read from a height map (EXR, NPY, 16-bit PNG) and an albedo
  map, resampled to the rig's spacing, mirror-tiled where the tile reaches
  beyond a non-periodic map; their heights keep their size (``aasr`` optional).

Shadows are not computed here: :func:`pbrtex.render.probe_surface` ray-casts
them on the rendered mesh.
"""

from __future__ import annotations

from .albedo import ALBEDO_GENERATORS, albedo_objects, albedo_patterned, albedo_plain, albedo_speckled
from .catalogue import GROUPS, Surface, TextureSpec, catalogue, default_catalogue_path, make_surface
from .colours import resolve_colour
from .files import albedo_file, height_file, resample_map
from .heights import (HEIGHT_GENERATORS, OBJECT_GENERATORS, HeightField, height_fbm, height_flakes, height_packing,
                      height_rods, height_ridges)
from .polar import height_directional_pits, height_sawtooth, height_scales

__all__ = [
    "GROUPS",
    "TextureSpec",
    "Surface",
    "HeightField",
    "HEIGHT_GENERATORS",
    "OBJECT_GENERATORS",
    "ALBEDO_GENERATORS",
    "catalogue",
    "make_surface",
    "resolve_colour",
    "default_catalogue_path",
    "height_fbm",
    "height_ridges",
    "height_packing",
    "height_rods",
    "height_flakes",
    "height_sawtooth",
    "height_scales",
    "height_directional_pits",
    "albedo_plain",
    "albedo_speckled",
    "albedo_patterned",
    "albedo_objects",
    "height_file",
    "albedo_file",
    "resample_map",
]
