"""Import real photometric image databases into the pbrtex dataset layout.

A *real-format database* is a folder of ordinary image files plus a few CSV
tables (the format is specified in ``docs/IMPORT.md``)::

    SRC/index.csv        one row per image: texture, group, distance,
                         elevation_deg, tilt_deg, path [, roles]
    SRC/lights.csv       optional: measured light vectors, calibrated intensities (r, g, b)
    SRC/flatfield.csv    optional: flat-field (white reference) image per light
    SRC/masks.csv        optional: region mask image per texture and distance
    SRC/distances.csv    optional: camera distance (and pixel footprint) per label

:func:`import_database` validates all of it first (headers of every image
included; PNG and EXR images are decoded for that), then decodes each image
to linear float32 RGB (sRGB or a stated gamma, integer codes scaled by the
declared bit depth), records the pixels at full-scale codes, divides by the
normalised flat field (or calibrated intensities) of its light, records the
light's resulting colour (or divides by it, ``white_balance``), and writes
the docs/DESIGN.md §3 layout with a ``pbrtex-dataset/1`` manifest into a
temporary folder next to the destination, which is renamed into place only
when everything succeeded.  Ground-truth maps are simply absent.

:func:`make_index` builds the index from a *mapping* (TOML) that describes a
database's own file naming, and :func:`export_database` writes a real-format
database from any pbrtex dataset (for tests and for sharing data).

Value conventions: integer sample codes ``v`` of a ``b``-bit image are scaled
to ``v / (2**b − 1)`` in ``[0, 1]`` and then decoded (``"srgb"``: the IEC
61966-2-1 decoding of colour-science; a number ``γ``: ``V**γ``; ``"linear"``:
unchanged).  EXR and floating-point TIFF files are taken as linear already.

The work is split by topic: :mod:`~pbrtex.importer.values` (sample codes,
transfer functions, flat fields), :mod:`~pbrtex.importer.images` (image files),
:mod:`~pbrtex.importer.tables` (``index.csv`` and the side tables),
:mod:`~pbrtex.importer.mapping` (own file naming), :mod:`~pbrtex.importer.plan`
(validation), :mod:`~pbrtex.importer.write` (staged writing) and
:mod:`~pbrtex.importer.export`.  Every public name is importable from
``pbrtex.importer`` itself.
"""

from __future__ import annotations

from . import export, images, mapping, plan, tables, values, write
from .export import export_database
from .images import IMAGE_EXTENSIONS, ImageInfo, probe_image, read_image, write_png
from .mapping import load_mapping, make_index
from .plan import ImportOptions, ImportPlan, PlannedImage, PlannedMask, load_rows, plan_import
from .tables import (DEFAULT_DISTANCES, DEFAULT_PHOTOMETRIC_TILTS_DEG, DEFAULT_REFERENCE_TILTS_DEG, INDEX_COLUMNS,
                     INDEX_REQUIRED, ROLES, DatabaseError, IndexRow, SideRow, file_line, format_number, match_side,
                     parse_distances, parse_index_rows, parse_tilts, read_distances, read_flatfields, read_index,
                     read_lights, read_masks, write_csv, write_index)
from .values import (apply_flatfield, decode_values, encode_values, flatfield_gain, light_normalisers, parse_gamma,
                     saturated_codes)
from .write import check_destination, import_database, staged_folder, write_plan

#: Every public name of the topics, importable from here.
__all__ = [*tables.__all__, *values.__all__, *images.__all__, *mapping.__all__, *plan.__all__, *write.__all__,
           *export.__all__]

#: The former private name of :func:`write_csv`, kept for callers not yet moved (tests/test_import_colour.py).
_write_csv = write_csv
