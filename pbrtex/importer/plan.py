"""Validation of a whole import before anything is written: :func:`plan_import`.

The plan holds, per texture and distance, every image with its validated
header, roles, camera distance, measured light, flat field or calibrated
intensities, and the decoded region mask if one is given.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .. import io, metrics
from ..conventions import elevation_key_deg, light_vector, tilt_key_deg
from ..datasets import image_relpath
from .images import ImageInfo, probe_image, read_image
from .mapping import load_mapping, make_index
from .tables import (DEFAULT_DISTANCES, DEFAULT_PHOTOMETRIC_TILTS_DEG, DEFAULT_REFERENCE_TILTS_DEG, ROLES,
                     DatabaseError, IndexRow, SideRow, file_line, match_side, parse_distances, parse_index_rows,
                     parse_tilts, read_distances, read_flatfields, read_index, read_lights, read_masks)
from .values import parse_gamma

__all__ = ["ImportOptions", "PlannedImage", "PlannedMask", "ImportPlan", "plan_import", "load_rows"]

_FLATFIELD_NORMALISE = ("common", "per-light")


@dataclass(frozen=True)
class ImportOptions:
    """Options of an import (recorded in the manifest's config).

    Attributes
    ----------
    gamma : "srgb", "linear" or float
        Transfer function of integer images.
    bits : {8, 16}
        Declared bit depth of integer images; every integer file must have it.
    photometric_tilts_deg : tuple of float
        Tilts of the photometric (CPS) set; each texture/distance needs all.
    reference_tilts_deg : tuple of float
        Tilts whose images get the role ``reference`` instead of ``test``.
    photometric_elevation_deg : float or None
        Elevation of the photometric set; None: the only one present.
    distances : dict or None
        Camera distance per label; None: ``distances.csv`` if present,
        else :data:`DEFAULT_DISTANCES`.
    flatfield_normalise : {"common", "per-light"}
        See :func:`apply_flatfield`.
    max_light_deviation_deg : float
        Largest angle allowed between a measured light and its nominal angles.
    white_balance : bool
        Divide each corrected image by its light colour
        (:func:`~pbrtex.importer.values.light_normalisers`) instead of
        recording the colour in the manifest.
    """

    gamma: str | float = "srgb"
    bits: int = 8
    photometric_tilts_deg: tuple[float, ...] = DEFAULT_PHOTOMETRIC_TILTS_DEG
    reference_tilts_deg: tuple[float, ...] = DEFAULT_REFERENCE_TILTS_DEG
    photometric_elevation_deg: float | None = None
    distances: Mapping[str, float] | None = None
    flatfield_normalise: str = "common"
    max_light_deviation_deg: float = 20.0
    white_balance: bool = False

    def checked(self) -> "ImportOptions":
        """A copy with every value validated and normalised (ValueError on bad ones)."""
        if self.bits not in (8, 16):
            raise ValueError(f"bits must be 8 or 16, got {self.bits!r}")
        ph = parse_tilts(self.photometric_tilts_deg, "photometric tilts")
        if len(ph) < 3:
            raise ValueError(f"photometric tilts: photometric stereo needs >= 3 lights, got {list(ph)}")
        ref = parse_tilts(self.reference_tilts_deg, "reference tilts")
        pe = self.photometric_elevation_deg
        if pe is not None and not (0 < float(pe) <= 90):
            raise ValueError(f"photometric elevation must be in (0, 90], got {pe}")
        if self.flatfield_normalise not in _FLATFIELD_NORMALISE:
            raise ValueError(f"flatfield_normalise must be one of {_FLATFIELD_NORMALISE}, got {self.flatfield_normalise!r}")
        if not (0 < float(self.max_light_deviation_deg) <= 180):
            raise ValueError(f"max_light_deviation_deg must be in (0, 180], got {self.max_light_deviation_deg}")
        if not isinstance(self.white_balance, bool):
            raise ValueError(f"white_balance must be True or False, got {self.white_balance!r}")
        d = None if self.distances is None else parse_distances(self.distances)
        return replace(self, gamma=parse_gamma(self.gamma), photometric_tilts_deg=ph, reference_tilts_deg=ref,
                       photometric_elevation_deg=None if pe is None else float(pe), distances=d,
                       max_light_deviation_deg=float(self.max_light_deviation_deg))


@dataclass
class PlannedImage:
    """One image to import: its index row and everything validated about it."""

    row: IndexRow
    source: Path
    info: ImageInfo
    roles: tuple[str, ...]
    camera_distance: float
    footprint: float | None
    light: tuple[float, float, float] | None = None
    flatfield: Path | None = None
    flatfield_info: ImageInfo | None = None
    #: calibrated per-channel intensities (lights.csv r, g, b) and that row's line
    intensity: tuple[float, float, float] | None = None
    intensity_line: int | None = None

    @property
    def relpath(self) -> str:
        return image_relpath(self.row.texture, self.row.distance,
                             math.radians(self.row.elevation_deg), math.radians(self.row.tilt_deg))


@dataclass
class PlannedMask:
    """The validated region mask of one texture and distance (masks.csv)."""

    path: Path
    given: str
    line: int
    mask: np.ndarray  # (H, W) bool, True inside


@dataclass
class ImportPlan:
    """A fully validated import: nothing has been written.

    Attributes
    ----------
    src : Path
    options : ImportOptions
    textures : dict
        ``{texture: {"group": group or None}}`` in index order.
    groups : dict
        ``{(texture, distance): [PlannedImage, ...]}`` sorted by tilt.
    config : dict
        What goes into the manifest's ``config``.
    masks : dict
        ``{(texture, distance): PlannedMask}`` for the groups with a region mask.
    """

    src: Path
    options: ImportOptions
    textures: dict[str, dict[str, Any]]
    groups: dict[tuple[str, str], list[PlannedImage]]
    config: dict[str, Any] = field(default_factory=dict)
    masks: dict[tuple[str, str], PlannedMask] = field(default_factory=dict)

    @property
    def images(self) -> list[PlannedImage]:
        return [im for g in self.groups.values() for im in g]

    def summary(self) -> str:
        """One line: counts of textures, distances, images by role."""
        n = len(self.images)
        cd = {d: ims[0].camera_distance for (_, d), ims in self.groups.items()}
        dists = sorted(cd, key=lambda d: (cd[d], d))
        roles = {r: sum(r in im.roles for im in self.images) for r in ROLES}
        ff = sum(im.flatfield is not None for im in self.images)
        lt = sum(im.light is not None for im in self.images)
        it = sum(im.intensity is not None for im in self.images)
        return (f"{n} images of {len(self.textures)} textures at distances "
                + ", ".join(f"{d} ({cd[d]:g})" for d in dists)
                + f"; roles: {roles['photometric']} photometric, {roles['test']} test, "
                f"{roles['reference']} reference; {lt} measured lights; {ff} flat-fielded; "
                f"{it} with calibrated intensities; {len(self.masks)} region masks")


def _resolve(src: Path, rel: str) -> Path:
    p = Path(rel)
    return p if p.is_absolute() else src / p


def _infer_roles(row: IndexRow, opts: ImportOptions, photometric_elevation: int | None) -> tuple[str, ...]:
    if row.roles is not None:
        return row.roles
    t = tilt_key_deg(row.tilt_deg)
    roles = []
    if t in {tilt_key_deg(x) for x in opts.photometric_tilts_deg} and (
            photometric_elevation is None or elevation_key_deg(row.elevation_deg) == photometric_elevation):
        roles.append("photometric")
    if t in {tilt_key_deg(x) for x in opts.reference_tilts_deg}:
        roles.append("reference")
    else:
        roles.append("test")
    return tuple(roles)


def plan_import(src: str | os.PathLike[str], options: ImportOptions | None = None, *,
                rows: Sequence[IndexRow] | None = None) -> ImportPlan:
    """Validate a database completely without writing anything.

    Reads the index (or takes ``rows``, e.g. from a mapping), the optional
    side tables, and every image's and flat field's header (PNG and EXR files
    are decoded for it); checks that every file exists and opens, bit depths
    match the declaration, sizes agree within each texture and distance, each
    texture and distance has the full photometric set, and measured lights
    agree with their nominal angles.

    Parameters
    ----------
    src : path-like
        Database folder.
    options : ImportOptions, optional
    rows : sequence of IndexRow, optional
        Validated index rows; default :func:`read_index` ``(src)``.

    Returns
    -------
    ImportPlan

    Raises
    ------
    DatabaseError
        The first problem found, naming the file and the index line.
    """
    opts = (options or ImportOptions()).checked()
    src = Path(src)
    if not src.is_dir():
        raise DatabaseError(f"{src}: not a folder")
    if rows is None:
        rows = read_index(src)
    if not rows:
        raise DatabaseError(f"{src}: the index lists no images")
    textures: dict[str, dict[str, Any]] = {}
    for r in rows:
        textures.setdefault(r.texture, {"group": None})
        if r.group is not None:
            textures[r.texture]["group"] = r.group

    # ---- side tables
    lights = read_lights(src / "lights.csv") if (src / "lights.csv").is_file() else []
    flats = read_flatfields(src / "flatfield.csv") if (src / "flatfield.csv").is_file() else []
    mask_rows = read_masks(src / "masks.csv") if (src / "masks.csv").is_file() else []
    # direction rows and intensity rows are matched independently (the most specific row of each kind wins)
    dir_rows = [r for r in lights if r.values["light"] is not None]
    int_rows = [r for r in lights if r.values["intensity"] is not None]
    if int_rows and flats:
        raise DatabaseError(f"{file_line(src / 'lights.csv', int_rows[0].line)}: gives intensities (r, g, b) but "
                            f"{src / 'flatfield.csv'} exists too: they are alternatives, use one of them")
    if opts.distances is not None:
        dist_rows = [SideRow(0, (("texture", None), ("distance", k)), {"camera_distance": v, "footprint": None})
                     for k, v in opts.distances.items()]
        dist_src, dist_where = "option", Path("--distances")
    elif (src / "distances.csv").is_file():
        dist_rows = read_distances(src / "distances.csv")
        dist_src, dist_where = "distances.csv", src / "distances.csv"
    else:
        dist_rows = [SideRow(0, (("texture", None), ("distance", k)), {"camera_distance": v, "footprint": None})
                     for k, v in DEFAULT_DISTANCES.items()]
        dist_src, dist_where = "default", Path("default distances A=1,B=1.5,C=2")

    # ---- photometric elevation per texture/distance, roles
    by_group: dict[tuple[str, str], list[IndexRow]] = {}
    for r in rows:
        by_group.setdefault((r.texture, r.distance), []).append(r)
    ph_keys = {tilt_key_deg(t) for t in opts.photometric_tilts_deg}
    ph_elev: dict[tuple[str, str], int | None] = {}
    for g, rs in by_group.items():
        if opts.photometric_elevation_deg is not None:
            ph_elev[g] = elevation_key_deg(opts.photometric_elevation_deg)
            continue
        elevs = sorted({elevation_key_deg(r.elevation_deg) for r in rs if tilt_key_deg(r.tilt_deg) in ph_keys})
        if len(elevs) > 1:
            raise DatabaseError(f"{rs[0].where}: {g[0]}/{g[1]} has photometric tilts at elevations {elevs}°: "
                                "say which set is photometric (--photometric-elevation)")
        ph_elev[g] = elevs[0] if elevs else None

    used_lights: set[int] = set()
    used_flats: set[int] = set()
    used_dists: set[int] = set()
    used_masks: set[int] = set()
    groups: dict[tuple[str, str], list[PlannedImage]] = {}
    masks: dict[tuple[str, str], PlannedMask] = {}
    for g, rs in by_group.items():
        planned = []
        for r in rs:
            p = _resolve(src, r.path)
            info = _probe_checked(p, opts.bits, r.at)
            dr = _required(dist_rows, r, dist_where, used_dists,
                           f"no camera distance for distance label {r.distance!r} in {dist_where} "
                           "(give --distances LABEL=VALUE,... or a distances.csv row)")
            im = PlannedImage(r, p, info, _infer_roles(r, opts, ph_elev[g]),
                              float(dr.values["camera_distance"]), dr.values["footprint"])
            if int_rows:
                ir = _required(int_rows, r, src / "lights.csv", used_lights,
                               f"no intensities (r, g, b) for this light in {src / 'lights.csv'} "
                               "(every image needs them when lights.csv gives any)")
                im.intensity, im.intensity_line = ir.values["intensity"], ir.line
            if dir_rows:
                lr = match_side(dir_rows, r, src / "lights.csv")
                if lr is not None:
                    used_lights.add(id(lr))
                    v = np.asarray(lr.values["light"])
                    nominal = light_vector(math.radians(r.tilt_deg), math.radians(r.elevation_deg))
                    dev = float(np.degrees(metrics.angular_error(v, nominal)))
                    if dev > opts.max_light_deviation_deg:
                        raise DatabaseError(
                            f"{file_line(src / 'lights.csv', lr.line)}: measured light {np.round(v, 4).tolist()} is "
                            f"{dev:.1f}° from the nominal elevation {r.elevation_deg:g}°, tilt {r.tilt_deg:g}° of "
                            f"{r.at} (limit {opts.max_light_deviation_deg:g}°; x = +col, y = up the image, "
                            "z toward the camera)")
                    im.light = tuple(float(x) for x in v)  # type: ignore[assignment]
            if flats:
                fr = _required(flats, r, src / "flatfield.csv", used_flats,
                               f"no flat field for this light in {src / 'flatfield.csv'} "
                               "(every image needs one when flatfield.csv exists)")
                fp = _resolve(src, fr.values["path"])
                fw = f"{file_line(src / 'flatfield.csv', fr.line)} ({fr.values['path']})"
                finfo = _probe_checked(fp, opts.bits, fw)
                if finfo.shape != info.shape:
                    raise DatabaseError(f"{fw}: flat field is {finfo.shape[0]}×{finfo.shape[1]} but {r.at} is "
                                        f"{info.shape[0]}×{info.shape[1]}")
                im.flatfield, im.flatfield_info = fp, finfo
            planned.append(im)
        first = planned[0]
        for im in planned[1:]:
            if im.info.shape != first.info.shape:
                raise DatabaseError(f"{im.row.at}: image is {im.info.shape[0]}×{im.info.shape[1]} (rows×cols) but "
                                    f"{first.row.at} is {first.info.shape[0]}×{first.info.shape[1]}; all images of "
                                    f"{g[0]}/{g[1]} must be pixel-aligned")
        ph = [im for im in planned if "photometric" in im.roles]
        have = {tilt_key_deg(im.row.tilt_deg) for im in ph}
        want = sorted(ph_keys)
        if sorted(have) != want or len(ph) != len(want) or len({elevation_key_deg(im.row.elevation_deg) for im in ph}) > 1:
            missing = sorted(set(want) - have)
            extra = sorted(have - set(want))
            lines = sorted(r.line for r in rs)
            raise DatabaseError(
                f"{rs[0].where} lines {lines[0]}-{lines[-1]}: {g[0]}/{g[1]} lacks a complete photometric set at "
                f"one elevation: needs tilts {want}°"
                + (f", missing {missing}°" if missing else "") + (f", unexpected {extra}°" if extra else "")
                + (f" (photometric images at elevations {sorted({elevation_key_deg(im.row.elevation_deg) for im in ph})}°)"
                   if len({elevation_key_deg(im.row.elevation_deg) for im in ph}) > 1 else ""))
        planned.sort(key=lambda im: (tilt_key_deg(im.row.tilt_deg), elevation_key_deg(im.row.elevation_deg)))
        groups[g] = planned
        mr = match_side(mask_rows, rs[0], src / "masks.csv") if mask_rows else None
        if mr is not None:
            used_masks.add(id(mr))
            masks[g] = _region_mask(src, mr, first)

    for table, used, name in ((lights, used_lights, "lights.csv"), (flats, used_flats, "flatfield.csv"),
                              (mask_rows, used_masks, "masks.csv")):
        for sr in table:
            if id(sr) not in used:
                raise DatabaseError(f"{file_line(src / name, sr.line)}: applies to no image of the index")
    if dist_src == "distances.csv":
        for sr in dist_rows:
            if id(sr) not in used_dists:
                raise DatabaseError(f"{file_line(dist_where, sr.line)}: applies to no image of the index")
    # ---- distances must be consistent with the order of labels per texture: strictly positive, distinct
    for t in textures:
        cds: dict[float, str] = {}
        for (tt, d), ims in groups.items():
            if tt == t:
                cd = ims[0].camera_distance
                if cd in cds:
                    raise DatabaseError(f"{dist_where}: texture {t!r}: distances {cds[cd]!r} and {d!r} have the "
                                        f"same camera distance {cd:g}")
                cds[cd] = d

    config = {
        "importer": "pbrtex.importer",
        "src": str(src.resolve()),
        "gamma": opts.gamma,
        "bits": opts.bits,
        "photometric_tilts_deg": list(opts.photometric_tilts_deg),
        "reference_tilts_deg": list(opts.reference_tilts_deg),
        "photometric_elevation_deg": opts.photometric_elevation_deg,
        "distances": {d: ims[0].camera_distance for (_, d), ims in sorted(groups.items())},
        "distances_source": dist_src,
        "lights_csv": bool(lights),
        "lights_intensities": bool(int_rows),
        "flatfield_csv": bool(flats),
        "flatfield_normalise": opts.flatfield_normalise if flats or int_rows else None,
        "white_balance": opts.white_balance,
        "masks_csv": bool(mask_rows),
        "max_light_deviation_deg": opts.max_light_deviation_deg,
    }
    for name in ("index.csv", "lights.csv", "flatfield.csv", "masks.csv", "distances.csv"):
        if (src / name).is_file():
            config.setdefault("source_sha256", {})[name] = io.sha256_file(src / name)
    return ImportPlan(src, opts, textures, groups, config, masks)


def _required(rows: Sequence[SideRow], img: IndexRow, where: Path, used: set[int], missing: str) -> SideRow:
    """The side-table row that applies to an image, which must exist (``missing``: the message's reason)."""
    sr = match_side(rows, img, where)
    if sr is None:
        raise DatabaseError(f"{img.at}: {missing}")
    used.add(id(sr))
    return sr


def _region_mask(src: Path, row: SideRow, first: PlannedImage) -> PlannedMask:
    """Decode and check a region mask: same size as the images, binary (0 / full scale), not empty."""
    given = row.values["path"]
    path = _resolve(src, given)
    where = f"{file_line(src / 'masks.csv', row.line)} ({given})"
    if not path.is_file():
        raise DatabaseError(f"{where}: file not found: {path}")
    try:
        a, info = read_image(path)
    except (ValueError, OSError, io.PbrtexIOError) as exc:
        raise DatabaseError(f"{where}: {path} does not decode: {exc}") from None
    h, w = first.info.shape
    if info.shape != (h, w):
        raise DatabaseError(f"{where}: mask is {info.shape[0]}×{info.shape[1]} but {first.row.at} is {h}×{w} "
                            "(rows×cols); a mask must have the size of the images it selects from")
    top = 1.0 if info.bits is None else float((1 << info.bits) - 1)
    bad = ~((a == 0) | (a == top)) | (a != a[..., :1])
    if bad.any():
        r, c = (int(x) for x in np.argwhere(bad.any(axis=-1))[0])
        raise DatabaseError(f"{where}: mask is not binary: pixel (row {r}, col {c}) is {a[r, c].tolist()} "
                            f"(use 0 outside the region and {top:g} inside, equal in every channel)")
    inside = a[..., 0] == top
    if not inside.any():
        raise DatabaseError(f"{where}: mask is empty (no pixel is inside the region)")
    return PlannedMask(path, given, row.line, inside)


def _probe_checked(path: Path, bits: int, where: str) -> ImageInfo:
    """:func:`probe_image` of a file that must exist, decode and match the declared bit depth."""
    if not path.is_file():
        raise DatabaseError(f"{where}: file not found: {path}")
    try:
        info = probe_image(path)
    except (ValueError, OSError, io.PbrtexIOError) as exc:
        raise DatabaseError(f"{where}: {path} does not decode: {exc}") from None
    _check_bits(info, bits, f"{where}: {path}")
    return info


def _check_bits(info: ImageInfo, bits: int, where: str) -> None:
    if info.bits is not None and info.bits != bits:
        raise DatabaseError(f"{where}: the file has {info.bits}-bit samples but {bits}-bit was declared "
                            f"(--bits {info.bits} if the whole database is {info.bits}-bit)")



def load_rows(src: str | os.PathLike[str], mapping: str | os.PathLike[str] | Mapping[str, Any] | None = None
              ) -> tuple[list[IndexRow], dict[str, Any] | None]:
    """The validated index rows of a database: from ``index.csv``, or built by a mapping.

    Returns
    -------
    rows : list of IndexRow
    mapping_config : dict or None
        With a mapping: ``{"mapping": <its tables>, "source_sha256": {"mapping": ...}}``
        for the manifest's config; None without.
    """
    src = Path(src)
    if mapping is None:
        return read_index(src), None
    if (src / "index.csv").is_file():
        raise DatabaseError(f"{src / 'index.csv'}: exists, and a mapping was given too: use one of them")
    m = load_mapping(mapping)
    exclude = [fr.values["path"] for name, read in (("flatfield.csv", read_flatfields), ("masks.csv", read_masks))
               if (src / name).is_file() for fr in read(src / name)]
    raw = make_index(src, m, exclude=exclude)
    rows = parse_index_rows([(i + 2, r) for i, r in enumerate(raw)], f"<index from {m['_where']}>")
    cfg: dict[str, Any] = {"mapping": {k: v for k, v in m.items() if not k.startswith("_")}}
    if not isinstance(mapping, Mapping):
        cfg["mapping_sha256"] = io.sha256_file(mapping)
    return rows, cfg

