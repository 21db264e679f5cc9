"""Carrying out an import: staged writing of the dataset folder.

Everything is written into a temporary folder next to the destination, which
is renamed into place only when everything succeeded (:func:`staged_folder`).
"""

from __future__ import annotations

import math
import os
import shutil
import uuid
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import io
from ..datasets import FORMAT, MANIFEST, Dataset, load, mask_relpath
from .images import ImageInfo, read_image
from .plan import ImportOptions, ImportPlan, load_rows, plan_import
from .tables import DatabaseError
from .values import apply_flatfield, decode_values, flatfield_gain, light_normalisers, saturated_codes

__all__ = ["check_destination", "import_database", "write_plan", "staged_folder"]


@contextmanager
def staged_folder(out: Path, force: bool, what: str) -> Iterator[Path]:
    """Yield a temporary folder next to ``out``; on success it replaces ``out``.

    On any exception (including KeyboardInterrupt) the temporary folder is
    removed and ``out`` is untouched.  ``force``: replace an ``out`` that appeared meanwhile (else
    :class:`DatabaseError`); ``what`` names the operation in the temporary folder's name
    (``.OUT.importing-1a2b3c4d``).  Shared by the import and the export.
    """
    created = []  # parent folders made here, removed again on failure
    p = out.parent
    while not p.exists():
        created.append(p)
        p = p.parent
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.{what}-{uuid.uuid4().hex[:8]}"
    try:
        tmp.mkdir()
    except BaseException:
        for c in created:
            with suppress(OSError):
                c.rmdir()
        raise
    try:
        yield tmp
        if out.exists():
            if not force:  # appeared meanwhile
                raise DatabaseError(f"{out}: exists (use --force to replace it)")
            trash = out.parent / f".{out.name}.old-{uuid.uuid4().hex[:8]}"
            os.replace(out, trash)
            os.replace(tmp, out)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for c in created:  # innermost first; only if still empty
            with suppress(OSError):
                c.rmdir()
        raise


def check_destination(out: Path, force: bool, protect: Sequence[Path] = (), marker: str = MANIFEST) -> None:
    """Refuse destinations that exist (without force), that are not ours to replace, or overlap sources."""
    ro = out.resolve()
    for p in protect:
        rp = p.resolve()
        if ro == rp or rp.is_relative_to(ro) or ro.is_relative_to(rp):
            raise DatabaseError(f"{out}: the output folder must not be, contain or lie inside the source {p}")
    if out.exists():
        if not out.is_dir():
            raise DatabaseError(f"{out}: exists and is not a folder")
        if any(out.iterdir()):
            if not force:
                raise DatabaseError(f"{out}: exists and is not empty (use --force to replace it)")
            if not (out / marker).is_file():
                kind = "a pbrtex dataset" if marker == MANIFEST else "a real-format database"
                raise DatabaseError(f"{out}: exists and is not {kind} (no {marker}); not replacing it even with --force")


def _decode_file(path: Path, info: ImageInfo, opts: ImportOptions, where: str
                 ) -> tuple[NDArray[np.float32], NDArray[np.bool_] | None]:
    """Linear values of an image file and its pixels at full scale (None for float data)."""
    try:
        samples, got = read_image(path)
    except (ValueError, OSError, io.PbrtexIOError) as exc:
        raise DatabaseError(f"{where}: {path} does not decode: {exc}") from None
    if got != info:
        raise DatabaseError(f"{where}: {path} changed during the import")
    lin = decode_values(samples, info.bits, opts.gamma)
    if not np.all(np.isfinite(lin)):
        raise DatabaseError(f"{where}: {path} has non-finite values")
    return lin, saturated_codes(samples, info.bits)


def import_database(src: str | os.PathLike[str], out: str | os.PathLike[str], *,
                    options: ImportOptions | None = None, mapping: str | os.PathLike[str] | Mapping[str, Any] | None = None,
                    force: bool = False, progress: Callable[[int, int], None] | None = None) -> Dataset:
    """Convert a real-format database into a pbrtex dataset.

    Parameters
    ----------
    src : path-like
        Database folder (``index.csv`` and images, see ``docs/IMPORT.md``).
    out : path-like
        Dataset folder to create.  It must not exist or be empty, unless
        ``force``, which replaces an existing pbrtex dataset (never another
        kind of folder).
    options : ImportOptions, optional
    mapping : path-like or dict, optional
        Build the index from the database's own file naming instead of
        ``index.csv`` (see :func:`make_index`).
    force : bool
    progress : callable ``(done, total)``, optional

    Returns
    -------
    Dataset
        The new dataset (:func:`pbrtex.datasets.load`).

    Raises
    ------
    DatabaseError
        If anything is invalid; then nothing is written.
    """
    src, out = Path(src), Path(out)
    check_destination(out, force, protect=[src])
    rows, mapping_cfg = load_rows(src, mapping)
    plan = plan_import(src, options, rows=rows)
    if mapping_cfg is not None:
        plan.config.update(mapping_cfg)
    return write_plan(plan, out, force=force, progress=progress)


def write_plan(plan: ImportPlan, out: str | os.PathLike[str], *, force: bool = False,
               progress: Callable[[int, int], None] | None = None) -> Dataset:
    """Carry out a validated :class:`ImportPlan` (see :func:`import_database`)."""
    out = Path(out)
    check_destination(out, force, protect=[plan.src])
    opts = plan.options
    total = len(plan.images)
    done = 0
    records: list[dict[str, Any]] = []
    with staged_folder(out, force, "importing") as tmp:
        for (texture, distance), ims in plan.groups.items():
            gains = _gains(ims, opts)
            norms = colours = None
            if gains:  # every image of the group has one (plan_import checks it)
                means = [gains[i].mean(axis=(0, 1)) if gains[i].ndim == 3 else gains[i] for i in range(len(ims))]
                norms, colours = light_normalisers(means, ["photometric" in im.roles for im in ims],
                                                   opts.flatfield_normalise)
            for i, im in enumerate(ims):
                img, sat = _decode_file(im.source, im.info, opts, im.row.at)
                extra: dict[str, Any] = {}
                if norms is not None and colours is not None:
                    img = apply_flatfield(img, gains[i], norms[i])
                    norm = [float(x) for x in norms[i]]
                    if im.flatfield is not None:
                        extra["flatfield"] = {"path": _rel_or_abs(im.flatfield, plan.src),
                                              "sha256": io.sha256_file(im.flatfield), "normaliser": norm}
                    else:
                        extra["intensity"] = {"rgb": list(im.intensity or ()), "line": im.intensity_line,
                                              "normaliser": norm}
                    colour = [float(x) for x in colours[i]]
                    if opts.white_balance:
                        img = (img / colours[i]).astype(np.float32)
                        extra["white_balance"] = colour
                    else:
                        extra["light_colour"] = colour
                sat_rec = None
                if sat is not None:
                    extra["saturated_pixels"] = int(sat.sum())
                    if sat.any():
                        sat_rec = _write_mask(tmp, sat, texture, distance, "saturated",
                                              im.row.elevation_deg, im.row.tilt_deg)
                rel = im.relpath
                io.write_exr(tmp / rel, {"RGB": img})
                rec: dict[str, Any] = {
                    "path": rel, "kind": "image", "texture": texture, "group": plan.textures[texture]["group"],
                    "distance": distance, "camera_distance": im.camera_distance, "footprint": im.footprint,
                    "elevation_deg": float(im.row.elevation_deg), "tilt_deg": float(im.row.tilt_deg),
                    "roles": list(im.roles), "size": list(im.info.shape),
                    "sha256": io.sha256_file(tmp / rel),
                    "source": {"path": im.row.path, "sha256": io.sha256_file(im.source), "line": im.row.line,
                               "bits": im.info.bits},
                }
                if im.light is not None:
                    rec["light"] = list(im.light)
                rec.update(extra)
                records.append(rec)
                if sat_rec is not None:
                    records.append(sat_rec)
                done += 1
                if progress is not None:
                    progress(done, total)
            pm = plan.masks.get((texture, distance))
            if pm is not None:
                mrec = _write_mask(tmp, pm.mask, texture, distance, "region")
                mrec["source"] = {"path": pm.given, "sha256": io.sha256_file(pm.path), "line": pm.line}
                records.append(mrec)
        manifest = {
            "format": FORMAT, "source": "import", "config": plan.config, "seeds": {},
            "versions": io.versions(), "variant": None, "textures": plan.textures, "files": records,
        }
        io.write_json(tmp / MANIFEST, manifest)
    return load(out)


def _gains(ims: Sequence[Any], opts: ImportOptions) -> dict[int, NDArray[np.float64]]:
    """Gain of each image of a group: flat field / sin ε ``(H, W, 3)``, or the intensities ``(3,)``; {} if none."""
    gains: dict[int, NDArray[np.float64]] = {}
    flat_cache: dict[Path, NDArray[np.float32]] = {}
    for i, im in enumerate(ims):
        if im.intensity is not None:
            gains[i] = np.asarray(im.intensity, np.float64)
        if im.flatfield is None:
            continue
        fw = f"flat field of {im.row.at}"
        if im.flatfield not in flat_cache:
            flat_cache[im.flatfield] = _decode_file(im.flatfield, im.flatfield_info, opts, fw)[0]
        sin_e = im.light[2] if im.light is not None else math.sin(math.radians(im.row.elevation_deg))
        try:
            gains[i] = flatfield_gain(flat_cache[im.flatfield], sin_e)
        except ValueError:
            f = flat_cache[im.flatfield]
            raise DatabaseError(f"{fw}: {im.flatfield} has {int(np.sum(~(f > 0)))} pixel values <= 0; "
                                "a flat field must be > 0 everywhere") from None
    return gains


def _write_mask(tmp: Path, mask: NDArray[np.bool_], texture: str, distance: str, name: str,
                elevation_deg: float | None = None, tilt_deg: float | None = None) -> dict[str, Any]:
    """Write a 0/1 mask (channel Y) and return its manifest record (``saturated``: with the image's angles)."""
    ang: dict[str, float] = {}
    rad: tuple[float, ...] = ()
    if elevation_deg is not None and tilt_deg is not None:
        ang = {"elevation_deg": float(elevation_deg), "tilt_deg": float(tilt_deg)}
        rad = (math.radians(elevation_deg), math.radians(tilt_deg))
    rel = mask_relpath(texture, distance, name, *rad)
    io.write_exr(tmp / rel, {"Y": mask.astype(np.float32)})
    return {"path": rel, "kind": "mask", "name": name, "texture": texture, "distance": distance, **ang,
            "size": list(mask.shape), "n_pixels": int(mask.sum()), "sha256": io.sha256_file(tmp / rel)}


def _rel_or_abs(p: Path, root: Path) -> str:
    try:
        return p.relative_to(root).as_posix()
    except ValueError:
        return str(p)


