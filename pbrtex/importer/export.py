"""Export: a real-format database (index.csv + PNG/TIFF) from any pbrtex dataset."""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from .. import io
from ..conventions import image_key
from ..datasets import Dataset, load
from .images import write_png
from .tables import format_number, write_csv, write_index
from .values import encode_values, parse_gamma
from .write import check_destination, staged_folder

__all__ = ["export_database"]


def export_database(dataset: Dataset | str | os.PathLike[str], dst: str | os.PathLike[str], *,
                    bits: int = 8, gamma: str | float = "srgb", fmt: str = "png",
                    keep: Callable[[Mapping[str, Any]], bool] | None = None,
                    force: bool = False) -> Path:
    """Write a real-format database (index.csv + image files) from a pbrtex dataset.

    The inverse of :func:`import_database` up to quantisation: each image is
    clipped to ``[0, 1]``, encoded with ``gamma`` and quantised to ``bits``.
    ``index.csv`` carries the roles, ``distances.csv`` the camera distances
    and footprints, ``lights.csv`` the measured lights (x, y, z) and the
    light colours (r, g, b: :meth:`pbrtex.datasets.Dataset.light_colour`, for
    every image when any has one) if any, ``masks.csv`` the region masks
    (``<texture>/<distance>/mask.png``, 8-bit, 0 / 255) if any, and
    ``flatfield.csv`` the flat fields (``<texture>/<distance>/flat_e055_t030.png``,
    encoded like the images) of a dataset that has them (renders with finite
    lamps); the light colours are then left out of ``lights.csv``, since the
    flat fields carry them and the import takes one or the other.  Ground-truth
    maps and saturation masks are not exported (values at or above 1 become
    full-scale codes, which the import marks as saturated again).

    Parameters
    ----------
    dataset : Dataset or path-like
    dst : path-like
        Folder to create (must not exist or be empty, unless ``force``).
    bits : {8, 16}
    gamma : {"srgb", "linear"} or float
    fmt : {"png", "tiff"}
    keep : callable, optional
        ``keep(record) -> bool`` on the manifest's image records (keys
        ``texture``, ``distance``, ``tilt_deg``, ``roles``, ...): only kept
        images are exported.
    force : bool

    Returns
    -------
    Path
        ``dst``.

    Warns
    -----
    UserWarning
        If some pixel values were outside ``[0, 1]`` and had to be clipped.
    """
    ds = dataset if isinstance(dataset, Dataset) else load(dataset)
    if bits not in (8, 16):
        raise ValueError(f"bits must be 8 or 16, got {bits!r}")
    if fmt not in ("png", "tiff"):
        raise ValueError(f"fmt must be 'png' or 'tiff', got {fmt!r}")
    g = parse_gamma(gamma)
    dst = Path(dst)
    check_destination(dst, force, protect=[ds.root], marker="index.csv")
    recs = [r for r in ds.manifest["files"] if r["kind"] == "image" and (keep is None or keep(r))]
    if not recs:
        raise ValueError("export_database: no image selected")
    groups = {t: ds.manifest["textures"][t].get("group") for t in ds.textures}
    index_rows, dist_rows, light_rows = [], {}, []
    flats = any(ds.has_flat_fields(r["texture"], r["distance"]) for r in recs)
    coloured = not flats and any(r.get("light_colour") is not None for r in recs)
    clipped = n_px = 0
    ext = ".png" if fmt == "png" else ".tif"
    flat_rows = []
    flat_clipped = 0
    with staged_folder(dst, force, "exporting") as tmp:
        def put(img: np.ndarray, rel: str) -> int:
            nonlocal clipped, n_px
            n = int(np.sum((img < 0) | (img > 1) | ~np.isfinite(img)))
            clipped += n
            n_px += img.size
            codes = encode_values(img, bits, g)
            if fmt == "png":
                write_png(tmp / rel, codes)
            else:
                import tifffile

                with io.atomic_path(tmp / rel) as t:
                    tifffile.imwrite(t, codes, photometric="rgb")
            return n

        for r in recs:
            key = image_key(math.radians(float(r["elevation_deg"])), math.radians(float(r["tilt_deg"])))
            rel = f"{r['texture']}/{r['distance']}/{key}{ext}"
            put(io.read_exr(ds.root / r["path"], ("R", "G", "B")), rel)
            if flats:
                flat = ds.flat_field(r["texture"], r["distance"], float(r["tilt_deg"]), float(r["elevation_deg"]))
                if flat is None:
                    raise ValueError(f"export_database: {r['texture']}/{r['distance']} has flat fields, but none for "
                                     f"{r['path']}")
                frel = f"{r['texture']}/{r['distance']}/flat_{key}{ext}"
                flat_clipped += put(flat, frel)
                flat_rows.append({"texture": r["texture"], "distance": r["distance"],
                                  "elevation_deg": format_number(r["elevation_deg"]), "tilt_deg": format_number(r["tilt_deg"]),
                                  "path": frel})
            index_rows.append({"texture": r["texture"], "group": groups.get(r["texture"]) or "",
                               "distance": r["distance"], "elevation_deg": format_number(r["elevation_deg"]),
                               "tilt_deg": format_number(r["tilt_deg"]), "path": rel,
                               "roles": " ".join(r.get("roles", []))})
            dist_rows[(r["texture"], r["distance"])] = {
                "texture": r["texture"], "distance": r["distance"],
                "camera_distance": repr(float(r["camera_distance"])),
                "footprint": "" if r.get("footprint") is None else repr(float(r["footprint"]))}
            if r.get("light") is not None or coloured:
                row = {"texture": r["texture"], "distance": r["distance"],
                       "elevation_deg": format_number(r["elevation_deg"]), "tilt_deg": format_number(r["tilt_deg"])}
                if r.get("light") is not None:
                    row.update(zip("xyz", (repr(float(v)) for v in r["light"])))
                if coloured:
                    row.update(zip("rgb", (repr(float(v)) for v in r.get("light_colour") or (1.0, 1.0, 1.0))))
                light_rows.append(row)
        write_index(index_rows, tmp / "index.csv")
        cols = ["texture", "distance", "camera_distance"] + (
            ["footprint"] if any(d["footprint"] for d in dist_rows.values()) else [])
        write_csv(tmp / "distances.csv", cols, dist_rows.values())
        if light_rows:
            lcols = ["texture", "distance", "elevation_deg", "tilt_deg"] + (
                ["x", "y", "z"] if any("x" in row for row in light_rows) else []) + (["r", "g", "b"] if coloured else [])
            write_csv(tmp / "lights.csv", lcols, light_rows)
        mask_rows = []
        for texture, distance in dist_rows:
            region = ds.region_mask(texture, distance)
            if region is not None:
                rel = f"{texture}/{distance}/mask.png"
                write_png(tmp / rel, np.where(region, 255, 0).astype(np.uint8))
                mask_rows.append({"texture": texture, "distance": distance, "path": rel})
        if mask_rows:
            write_csv(tmp / "masks.csv", ["texture", "distance", "path"], mask_rows)
        if flat_rows:
            write_csv(tmp / "flatfield.csv", ["texture", "distance", "elevation_deg", "tilt_deg", "path"], flat_rows)
    if flat_clipped:
        warnings.warn(f"export_database: {flat_clipped} flat-field sample values were outside [0, 1] and were "
                      "clipped: the import's flat-field correction is wrong there", UserWarning, stacklevel=2)
    if clipped:
        warnings.warn(f"export_database: {clipped} of {n_px} sample values ({100 * clipped / n_px:.3g}%) were "
                      "outside [0, 1] and were clipped", UserWarning, stacklevel=2)
    return dst
