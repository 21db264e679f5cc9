"""Photometric datasets on disk (docs/DESIGN.md §3 layout): the manifest and its reader.

Layout::

    OUT/manifest.json
    OUT/<texture>/<distance>/images/e055_t030.exr     linear RGB radiance
    OUT/<texture>/<distance>/truth/height.exr          channel Z
    OUT/<texture>/<distance>/truth/gradient.exr        channels p, q
    OUT/<texture>/<distance>/truth/albedo.exr          R, G, B
    OUT/<texture>/<distance>/truth/normal.exr          X, Y, Z
    OUT/<texture>/<distance>/truth/rho_normal.exr      R.X R.Y R.Z G.X … B.Z: (E/π)·mean(ρ_c n̂)
    OUT/<texture>/<distance>/truth/lit_e055_t030.exr   channel Y (lit fraction)
    OUT/<texture>/<distance>/truth/stderr.exr          estimated standard error of each map (0 = exact)
    OUT/<texture>/<distance>/truth/specular_e055_t030.exr  Y: specular share of the radiance (specular rigs)
    OUT/<texture>/<distance>/truth/indirect_e055_t030.exr  Y: inter-reflected share of the radiance (path rigs)
    OUT/<texture>/<distance>/truth/light_e055_t030.exr     X, Y, Z: unit light vector per pixel, E: irradiance
                                                           across the beam (finite lamps)
    OUT/<texture>/<distance>/flat/e055_t030.exr        RGB: flat field (white target under that light)
    OUT/<texture>/<distance>/masks/saturated_e055_t030.exr   channel Y: 1 = the image is saturated there
    OUT/<texture>/<distance>/masks/region.exr          channel Y: 1 = inside the region to evaluate

Per-light truth maps (:data:`PER_LIGHT_TRUTH`: ``lit``, ``specular``,
``indirect``, ``light``) are named like the image they belong to.  The
capture effects of a rig (``pbrtex.rig``) add some of them: ``specular``
(the share ``mean_c specular / mean_c image`` of the grey radiance that the
specular reflection of the lamp carries), ``indirect`` (the share carried by
inter-reflected light), ``light`` (a finite lamp's per-pixel light vector and
irradiance).  Records of kind ``flat`` are flat fields: linear images of a
flat, matte white target under one light, same camera and size, with the
light's angles (:meth:`Dataset.flat_field`); ``pbrtex evaluate`` corrects
the images with them as ``pbrtex import`` does (docs/IMPORT.md).  The
manifest's ``effects`` summarises the capture effects of a render.

Masks (optional) are 0/1 float32 EXR maps of the images' size.  A *saturation
mask* marks the pixels of one image where a channel was recorded at its
full-scale code, before any flat field.  ``pbrtex import`` checks every
integer image: its record says ``"saturated_pixels": n`` and, for n > 0, a
mask file is listed (n = 0: no file, nothing saturated).  Records without the
key were not checked (renders, float sources); photometric stereo then tests
the values themselves (:meth:`Dataset.saturation_mask`).  A *region mask*
marks the object or region of a texture and distance that photometric stereo
and the error measures use (the rest is left out, CPS code 70).

``rho_normal`` and ``stderr`` exist in renders with exact truth; older
datasets lack them (and the manifest's ``truth_error``) and still load: their
truth maps are ray-cast estimates (:attr:`Dataset.truth_error` is None).

The manifest (``format: "pbrtex-dataset/1"``) holds::

    {
      "format": "pbrtex-dataset/1",
      "source": "render" | "import",
      "config": {...},            # rig / import configuration as used
      "seeds": {...}, "versions": {...}, "variant": "llvm_ad_rgb" | null,
      "textures": {"T1": {"group": "isotropic", ...}, ...},
      "truth_error": {"lit": {"A": {"median": ..., "p99": ..., ...}}, ...},  # renders with exact truth
      "files": [                  # one record per file
        {"path": "T1/A/images/e055_t030.exr", "kind": "image",
         "texture": "T1", "group": "isotropic", "distance": "A",
         "camera_distance": 1.0, "footprint": 0.0025,
         "elevation_deg": 55.0, "tilt_deg": 30.0,
         "roles": ["test"], "sha256": "..."},
        {"path": "T1/A/truth/gradient.exr", "kind": "truth", "name": "gradient", ...},
        {"path": "T1/A/truth/lit_e055_t030.exr", "kind": "truth", "name": "lit",
         "elevation_deg": 55.0, "tilt_deg": 30.0, ...},
        {"path": "T1/A/masks/saturated_e055_t030.exr", "kind": "mask", "name": "saturated",
         "texture": "T1", "distance": "A", "elevation_deg": 55.0, "tilt_deg": 30.0, ...},
        {"path": "T1/A/masks/region.exr", "kind": "mask", "name": "region", "texture": "T1",
         "distance": "A", ...}
      ]
    }

Optional keys of an image record: ``"light"``, the measured unit light vector
``[x, y, z]`` (:meth:`Dataset.light` prefers it to the nominal angles), and
``"light_colour"``, the light's colour and relative strength ``[r, g, b]``
(:meth:`Dataset.light_colour`): linear RGB factors, each > 0, by which this
image's light differs from the dataset's nominal white light, i.e. a white
Lambertian facet facing the light has radiance ``(E/π)·[r, g, b]`` where the
nominal light gives ``E/π`` in every channel.  Absent means ``[1, 1, 1]``.  A
coloured light of the nominal strength has ``mean(r, g, b) = 1`` (the
convention of ``pbrtex import``, which normalises the recorded colours so
that the mean over the channels of the photometric lights' mean colour is
1).  ``pbrtex evaluate`` divides every image by its light colour before using
it (exact for a Lambertian surface, ``I_c = colour_c · (E/π) ρ_c max(0, n̂·L)``),
so photometric stereo and the error measures see white light of the nominal
strength.

Roles of an image: ``photometric`` (the CPS set), ``test``, ``reference``
(the "best case" captured references at the reference tilts).
"""

from __future__ import annotations

import os
import re
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

from . import io
from .conventions import elevation_key_deg, image_key, light_key_deg, tilt_key_deg

__all__ = ["FORMAT", "DatasetError", "Dataset", "DatasetPack", "load", "pack", "opened", "image_relpath",
           "truth_relpath", "mask_relpath", "flat_relpath", "TRUTH_CHANNELS", "PER_LIGHT_TRUTH",
           "RHO_NORMAL_CHANNELS", "STDERR", "MASK_NAMES"]

FORMAT = "pbrtex-dataset/1"
MANIFEST = "manifest.json"

#: Channels of ``rho_normal.exr``: colour channel, then normal component.
RHO_NORMAL_CHANNELS = tuple(f"{c}.{a}" for c in "RGB" for a in "XYZ")

#: Channels stored in each ground-truth file.
TRUTH_CHANNELS: dict[str, tuple[str, ...]] = {
    "height": ("Z",),
    "gradient": ("p", "q"),
    "albedo": ("R", "G", "B"),
    "normal": ("X", "Y", "Z"),
    "rho_normal": RHO_NORMAL_CHANNELS,
    "lit": ("Y",),
    "specular": ("Y",),
    "indirect": ("Y",),
    "light": ("X", "Y", "Z", "E"),
}

#: Truth maps of which there is one per light (named ``<name>_e055_t030.exr``).
PER_LIGHT_TRUTH: tuple[str, ...] = ("lit", "specular", "indirect", "light")

#: Per-pixel standard-error file of the exact truth (channels: see :meth:`Dataset.truth_stderr`).
STDERR = "stderr"


#: Names of the mask maps (channel Y, 1 = marked): ``saturated`` per image, ``region`` per texture and distance.
MASK_NAMES: tuple[str, ...] = ("saturated", "region")


class DatasetError(ValueError):
    """The folder is not a valid pbrtex dataset, or a request does not match it."""


def image_relpath(texture: str, distance: str, elevation: float, tilt: float) -> str:
    """Relative path of an image (angles in radians)."""
    return f"{texture}/{distance}/images/{image_key(elevation, tilt)}.exr"


def truth_relpath(texture: str, distance: str, name: str,
                  elevation: float | None = None, tilt: float | None = None) -> str:
    """Relative path of a ground-truth map; the :data:`PER_LIGHT_TRUTH` maps need the light's angles (radians)."""
    if name in PER_LIGHT_TRUTH or (name not in TRUTH_CHANNELS and name != STDERR and name.isidentifier()
                                   and elevation is not None and tilt is not None):
        # the per-light maps: pbrtex's own and those a capture effect declares (CaptureEffect.truth_maps)
        if elevation is None or tilt is None:
            raise ValueError(f"truth {name!r} needs elevation and tilt")
        return f"{texture}/{distance}/truth/{name}_{image_key(elevation, tilt)}.exr"
    if name not in TRUTH_CHANNELS and name != STDERR:
        raise ValueError(f"unknown truth map {name!r}; known: {sorted(TRUTH_CHANNELS) + [STDERR]}")
    return f"{texture}/{distance}/truth/{name}.exr"


def flat_relpath(texture: str, distance: str, elevation: float, tilt: float) -> str:
    """Relative path of the flat field of a light (angles in radians)."""
    return f"{texture}/{distance}/flat/{image_key(elevation, tilt)}.exr"


def mask_relpath(texture: str, distance: str, name: str,
                 elevation: float | None = None, tilt: float | None = None) -> str:
    """Relative path of a mask; ``name='saturated'`` needs the image's light angles (radians)."""
    if name == "saturated":
        if elevation is None or tilt is None:
            raise ValueError("mask 'saturated' needs elevation and tilt")
        return f"{texture}/{distance}/masks/saturated_{image_key(elevation, tilt)}.exr"
    if name != "region":
        raise ValueError(f"unknown mask {name!r}; known: {list(MASK_NAMES)}")
    return f"{texture}/{distance}/masks/region.exr"


def _natural_key(name: str) -> list[tuple[int, int | str]]:
    """Sort key comparing digit runs as numbers: ``T2 < T10``."""
    return [(0, int(part)) if part.isdigit() else (1, part) for part in re.findall(r"\d+|\D+", name)]


_tkey = light_key_deg


@dataclass
class Dataset:
    """A dataset folder and its manifest.

    Use :func:`load` to make one.  Angles given to the accessors are in
    degrees (this is a boundary object used by the CLI and experiments).
    """

    root: Path
    manifest: dict[str, Any]
    _records: list[dict[str, Any]] = field(default_factory=list, repr=False)
    #: Where the files are read from when not under ``root`` (an unpacked :class:`DatasetPack`);
    #: messages still name ``root``.
    _read_root: Path | None = field(default=None, repr=False)
    #: The records per (texture, distance), in record order (built on first use: :meth:`records`).
    _index: dict[tuple[str, str], list[dict[str, Any]]] | None = field(default=None, repr=False, compare=False)
    #: The distance labels per texture, nearest first (built on first use: :meth:`distances`).
    _labels: dict[str, list[str]] | None = field(default=None, repr=False, compare=False)

    def records(self, texture: str, distance: str) -> list[dict[str, Any]]:
        """The manifest records of ``texture`` at ``distance`` (every kind; do not modify them), in record
        order (an index built once: a lookup does not scan the whole manifest)."""
        if self._index is None:
            index: dict[tuple[str, str], list[dict[str, Any]]] = {}
            for r in self._records:
                index.setdefault((r.get("texture"), r.get("distance")), []).append(r)
            self._index = index
        return self._index.get((texture, distance), [])

    # ------------------------------------------------------------- queries
    @property
    def textures(self) -> list[str]:
        """Texture ids in natural order (``T2`` before ``T10``; manifests store keys sorted as text)."""
        return sorted(self.manifest.get("textures", {}), key=_natural_key)

    def group(self, texture: str) -> str | None:
        """Group (``isotropic``, ``directional``, ``rough``) or None if unknown."""
        self._check_texture(texture)
        return self.manifest["textures"][texture].get("group")

    def distances(self, texture: str) -> list[str]:
        """Distance labels present for a texture, nearest first."""
        self._check_texture(texture)
        if self._labels is None:            # once: the evaluation asks about 10 000 times per run
            by: dict[str, dict[str, Any]] = {}
            for r in self._records:
                if r["kind"] == "image":
                    by.setdefault(r["texture"], {})[r["distance"]] = r.get("camera_distance", 0.0)
            self._labels = {t: sorted(d, key=lambda k: (d[k], k)) for t, d in by.items()}
        return list(self._labels.get(texture, []))

    def camera_distance(self, texture: str, distance: str) -> float:
        """Camera distance (world units, or relative) of a distance label."""
        return float(self._first(texture, distance)["camera_distance"])

    def footprint(self, texture: str, distance: str) -> float | None:
        """Pixel footprint in world units (None for imported data without it)."""
        v = self._first(texture, distance).get("footprint")
        return None if v is None else float(v)

    def ratio(self, texture: str, near: str, far: str) -> float:
        """``d_far / d_near`` for two distance labels."""
        return self.camera_distance(texture, far) / self.camera_distance(texture, near)

    def images(self, texture: str, distance: str, role: str | None = None) -> list[tuple[float, float]]:
        """(elevation_deg, tilt_deg) of the images at a texture/distance, sorted by tilt.

        ``role`` filters by ``photometric``, ``test`` or ``reference``.
        """
        self._check_texture(texture)
        out = {
            _tkey(r["elevation_deg"], r["tilt_deg"]): (float(r["elevation_deg"]), float(r["tilt_deg"]))
            for r in self.records(texture, distance)
            if r["kind"] == "image" and (role is None or role in r.get("roles", ()))
        }
        return [out[k] for k in sorted(out, key=lambda k: (k[1], k[0]))]

    def image(self, texture: str, distance: str, tilt_deg: float, elevation_deg: float | None = None) -> NDArray[np.float32]:
        """Linear RGB image ``(H, W, 3)`` float32 lit from the given tilt."""
        rec = self._image_record(texture, distance, tilt_deg, elevation_deg)
        return self._read(rec["path"], ("R", "G", "B"))

    def light(self, texture: str, distance: str, tilt_deg: float, elevation_deg: float | None = None) -> NDArray[np.float64]:
        """Unit light vector of an image: the measured one if recorded, else from the angles."""
        from .conventions import light_vector

        rec = self._image_record(texture, distance, tilt_deg, elevation_deg)
        if rec.get("light") is not None:
            v = np.asarray(rec["light"], np.float64)
            return v / np.linalg.norm(v)
        return light_vector(np.radians(rec["tilt_deg"]), np.radians(rec["elevation_deg"]))

    def light_colour(self, texture: str, distance: str, tilt_deg: float,
                     elevation_deg: float | None = None) -> NDArray[np.float64]:
        """Colour and relative strength ``(3,)`` of an image's light (module docstring); white ``(1, 1, 1)`` if not recorded."""
        rec = self._image_record(texture, distance, tilt_deg, elevation_deg)
        c = rec.get("light_colour")
        return np.ones(3) if c is None else np.asarray(c, np.float64)

    def saturation_mask(self, texture: str, distance: str, tilt_deg: float,
                        elevation_deg: float | None = None) -> NDArray[np.bool_] | None:
        """Pixels ``(H, W)`` of an image recorded at full scale (True), or None if the dataset did not check.

        An image whose record has ``"saturated_pixels"`` was checked (on
        import): its mask file, or all False when that count is 0.  Other
        images (renders, float sources) return None: only a threshold on
        their values can tell.
        """
        rec = self._image_record(texture, distance, tilt_deg, elevation_deg)
        if rec.get("saturated_pixels") is None:
            return None
        for r in self.records(texture, distance):
            if (r["kind"] == "mask" and r.get("name") == "saturated"
                    and _tkey(r["elevation_deg"], r["tilt_deg"]) == _tkey(rec["elevation_deg"], rec["tilt_deg"])):
                return self._read_mask(r)
        if rec["saturated_pixels"]:
            raise DatasetError(f"{self.root}: {rec['path']} has {rec['saturated_pixels']} saturated pixels but "
                               "no saturation mask is listed")
        if "size" not in rec:
            return np.zeros(self.image(texture, distance, tilt_deg, elevation_deg).shape[:2], bool)
        return np.zeros(tuple(rec["size"]), bool)

    def region_mask(self, texture: str, distance: str) -> NDArray[np.bool_] | None:
        """The region ``(H, W)`` to evaluate at a texture and distance (True inside), or None for all pixels."""
        self._check_texture(texture)
        for r in self.records(texture, distance):
            if r["kind"] == "mask" and r.get("name") == "region":
                return self._read_mask(r)
        return None

    def has_flat_fields(self, texture: str, distance: str) -> bool:
        """Whether flat fields (records of kind ``flat``) are recorded for a texture and distance."""
        return any(r["kind"] == "flat" for r in self.records(texture, distance))

    def flat_field(self, texture: str, distance: str, tilt_deg: float,
                   elevation_deg: float | None = None) -> NDArray[np.float32] | None:
        """The flat field ``(H, W, 3)`` of an image's light (linear), or None if the dataset has none for it."""
        rec = self._image_record(texture, distance, tilt_deg, elevation_deg)
        key = _tkey(rec["elevation_deg"], rec["tilt_deg"])
        for r in self.records(texture, distance):
            if r["kind"] == "flat" and _tkey(r["elevation_deg"], r["tilt_deg"]) == key:
                return self._read(r["path"], ("R", "G", "B"))
        return None

    def _read_mask(self, rec: dict[str, Any]) -> NDArray[np.bool_]:
        return np.asarray(self._read(rec["path"], "Y") > 0.5)

    @property
    def has_truth(self) -> bool:
        """True if any ground-truth map is recorded."""
        return any(r["kind"] == "truth" for r in self._records)

    @property
    def truth_error(self) -> dict[str, Any] | None:
        """The manifest's ``truth_error`` (estimated standard error of the truth maps per kind and
        distance), or None: the dataset has no truth, or it was rendered before the exact truth
        (its maps are ray-cast estimates of unknown error)."""
        te = self.manifest.get("truth_error")
        return te if isinstance(te, dict) else None

    def truth_note(self) -> str | None:
        """One line on how exact the truth is, for messages (None without truth maps)."""
        if not self.has_truth:
            return None
        if self.truth_error is None:
            return (f"{self.root}: the manifest has no truth_error (rendered before the exact truth): its truth "
                    "maps are ray-cast estimates of unknown error, and it has no rho_normal maps")
        return None

    def has_truth_map(self, texture: str, distance: str, name: str) -> bool:
        """Whether a truth file ``name`` (e.g. ``rho_normal``, ``stderr``) is recorded for a texture and distance."""
        return any(r["kind"] == "truth" and r.get("name") == name for r in self.records(texture, distance))

    def truth_stderr(self, texture: str, distance: str) -> dict[str, NDArray[np.float32]] | None:
        """Per-pixel standard error of each truth map (``stderr.exr``), or None if the dataset has none.

        Channels: ``height`` (world units), ``p``, ``q``, ``normal`` (degrees),
        ``albedo`` and ``rho_normal`` (largest over their channels), one
        ``lit_e055_t030`` per light, and ``sampled`` (1 where the geometric maps
        were sampled: perspective fold pixels).  0 = exact.
        """
        rec = [r for r in self.records(texture, distance) if r["kind"] == "truth" and r.get("name") == STDERR]
        if not rec:
            return None
        return self._read(rec[0]["path"], None)

    def truth(self, texture: str, distance: str, name: str, tilt_deg: float | None = None,
              elevation_deg: float | None = None) -> NDArray[np.float32]:
        """Ground-truth map: ``height`` (H, W), ``gradient`` (H, W, 2) as (p, q),
        ``albedo`` (H, W, 3), ``normal`` (H, W, 3), ``rho_normal`` (H, W, 3, 3)
        as ``[..., colour, xyz]`` (in image units, ``(E/π)·mean(ρ_c n̂)``), and
        for one light: ``lit``, ``specular``, ``indirect`` (H, W), ``light``
        (H, W, 4) as (x, y, z, irradiance)."""
        cands = [r for r in self.records(texture, distance) if r["kind"] == "truth" and r.get("name") == name]
        if name not in TRUTH_CHANNELS and not any(r.get("channels") for r in cands):
            # a capture effect's map (pbrtex.registry.CaptureEffect.truth_maps) records its channels
            raise DatasetError(f"unknown truth map {name!r}; known: {sorted(TRUTH_CHANNELS)} and the recorded "
                               "maps of capture effects")
        if name in PER_LIGHT_TRUTH or any("tilt_deg" in r for r in cands):
            if tilt_deg is None:
                raise DatasetError(f"truth {name!r} needs tilt_deg")
            cands = [r for r in cands if tilt_key_deg(r["tilt_deg"]) == tilt_key_deg(tilt_deg)
                     and (elevation_deg is None
                          or elevation_key_deg(r["elevation_deg"]) == elevation_key_deg(elevation_deg))]
        if not cands:
            raise DatasetError(f"{self.root}: no truth map {name!r} for {texture}/{distance}"
                               + (f" at tilt {tilt_deg}°" if tilt_deg is not None else ""))
        ch = tuple(cands[0].get("channels") or TRUTH_CHANNELS[name])
        arr = self._read(cands[0]["path"], ch if len(ch) > 1 else ch[0])
        if name == "rho_normal":
            arr = arr.reshape(arr.shape[:2] + (3, 3))
        return arr

    def verify(self, textures: Iterable[str] | None = None) -> None:
        """Check every recorded file exists and matches its SHA-256.

        Raises
        ------
        DatasetError
            Naming the first file that is missing or whose hash differs.
        """
        wanted = None if textures is None else set(textures)
        for r in self._records:
            if wanted is not None and r["texture"] not in wanted:
                continue
            p = self.root / r["path"]
            if not p.is_file():
                raise DatasetError(f"{p}: listed in the manifest but missing")
            if "sha256" in r and io.sha256_file(p) != r["sha256"]:
                raise DatasetError(f"{p}: SHA-256 does not match the manifest (file changed or corrupt)")

    # ------------------------------------------------------------- helpers
    def _read(self, relpath: str, channels: str | tuple[str, ...] | None) -> Any:
        """An EXR file of the dataset: ``channels`` as one array, or (``None``) every channel by name."""
        def read(path: Path) -> Any:
            return io.read_exr_channels(path) if channels is None else io.read_exr(path, channels)
        if self._read_root is None:
            return read(self.root / relpath)
        try:
            return read(self._read_root / relpath)
        except io.PbrtexIOError as exc:  # name the dataset's own file, as a local read would
            raise io.PbrtexIOError(str(exc).replace(str(self._read_root / relpath), str(self.root / relpath))) from None

    def _check_texture(self, texture: str) -> None:
        if texture not in self.manifest.get("textures", {}):
            raise DatasetError(f"unknown texture {texture!r}; dataset has {self.textures}")

    def _first(self, texture: str, distance: str) -> dict[str, Any]:
        """The first image record of a texture and distance (images carry the camera distance)."""
        self._check_texture(texture)
        for r in self.records(texture, distance):
            if r["kind"] == "image":
                return r
        raise DatasetError(f"texture {texture!r} has no distance {distance!r}; has {self.distances(texture)}")

    def _image_record(self, texture: str, distance: str, tilt_deg: float, elevation_deg: float | None) -> dict[str, Any]:
        self._first(texture, distance)
        t = tilt_key_deg(tilt_deg)
        for r in self.records(texture, distance):
            if (r["kind"] == "image" and tilt_key_deg(r["tilt_deg"]) == t
                    and (elevation_deg is None
                         or elevation_key_deg(r["elevation_deg"]) == elevation_key_deg(elevation_deg))):
                return r
        raise DatasetError(f"{self.root}: no image of {texture}/{distance} at tilt {tilt_deg}°")


def load(path: str | os.PathLike[str]) -> Dataset:
    """Open a dataset folder.

    Parameters
    ----------
    path : path-like
        Folder holding ``manifest.json`` in the pbrtex layout.

    Raises
    ------
    DatasetError
        If the folder or manifest is missing or not a pbrtex dataset.

    Examples
    --------
    A tiny dataset imported from four 8-bit PNGs (sRGB code 188 is linear
    0.5029), then opened:

    >>> import tempfile
    >>> from pathlib import Path
    >>> import numpy as np
    >>> from pbrtex import datasets, importer
    >>> tmp = tempfile.TemporaryDirectory()
    >>> src, out = Path(tmp.name) / "db", Path(tmp.name) / "ds"
    >>> rows = [{"texture": "T1", "distance": "A", "elevation_deg": 55, "tilt_deg": t, "path": f"t{t}.png"}
    ...         for t in (0, 90, 180, 270)]
    >>> for r in rows:
    ...     importer.write_png(src / r["path"], np.full((4, 6, 3), 188, np.uint8))
    >>> importer.write_index(rows, src / "index.csv")
    >>> _ = importer.import_database(src, out)
    >>> ds = datasets.load(out)
    >>> ds.textures, ds.distances("T1"), ds.images("T1", "A", role="photometric")[:2]
    (['T1'], ['A'], [(55.0, 0.0), (55.0, 90.0)])
    >>> img = ds.image("T1", "A", 90)
    >>> img.shape, round(float(img[0, 0, 0]), 4)
    ((4, 6, 3), 0.5029)
    >>> tmp.cleanup()
    """
    root = Path(path)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder")
    mpath = root / MANIFEST
    if not mpath.is_file():
        raise DatasetError(f"{root}: not a pbrtex dataset (no {MANIFEST})")
    try:
        manifest = io.read_json(mpath)
    except io.PbrtexIOError as exc:
        raise DatasetError(str(exc)) from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise DatasetError(f"{mpath}: not a pbrtex dataset manifest (format must be {FORMAT!r})")
    records = manifest.get("files")
    if not isinstance(records, list) or not records:
        raise DatasetError(f"{mpath}: lists no files")
    if not isinstance(manifest.get("textures", {}), dict):
        raise DatasetError(f"{mpath}: 'textures' must be a mapping of texture id to its description")
    for i, r in enumerate(records):
        if not isinstance(r, dict):
            raise DatasetError(f"{mpath}: file record {i} is not a JSON object")
        for k in ("path", "kind", "texture", "distance"):
            if k not in r:
                raise DatasetError(f"{mpath}: file record {i} lacks {k!r}")
        if r["kind"] == "mask" and r.get("name") not in MASK_NAMES:
            raise DatasetError(f"{mpath}: file record {i} ({r['path']}): mask name must be one of "
                               f"{list(MASK_NAMES)}, got {r.get('name')!r}")
        needs = (("elevation_deg", "tilt_deg", "camera_distance") if r["kind"] == "image" else
                 ("elevation_deg", "tilt_deg") if r["kind"] == "flat" or r.get("name") in (*PER_LIGHT_TRUTH, "saturated")
                 else ())
        for k in needs:
            v = r.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
                raise DatasetError(f"{mpath}: file record {i} ({r['path']}): {k!r} must be a number, got {v!r}")
        c = r.get("light_colour") if r["kind"] == "image" else None
        if c is not None and not (isinstance(c, list) and len(c) == 3 and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x) and x > 0 for x in c)):
            raise DatasetError(f"{mpath}: file record {i} ({r['path']}): 'light_colour' must be 3 finite "
                               f"numbers > 0 ([r, g, b]), got {c!r}")
    return Dataset(root=root, manifest=manifest, _records=records)


@dataclass(frozen=True)
class DatasetPack:
    """A dataset's manifest and the bytes of the files of some of its textures: what a job
    carries to a worker that cannot reach the dataset folder (:func:`pack`, :func:`opened`).

    Attributes
    ----------
    root : str
        The dataset folder on the client (messages name its files).
    manifest : dict
        The whole manifest (every texture's records).
    files : dict of str -> bytes
        Relative path -> file content, for the packed textures' files.
    """

    root: str
    manifest: dict[str, Any]
    files: dict[str, bytes]


def pack(dataset: Dataset, textures: Iterable[str]) -> DatasetPack:
    """The files of ``textures`` (every recorded image and truth map) with the manifest.

    Raises
    ------
    DatasetError
        A recorded file is missing or unreadable.
    """
    want = set(textures)
    files = {}
    for r in dataset._records:
        if r["texture"] in want:
            p = (dataset._read_root or dataset.root) / r["path"]
            try:
                files[r["path"]] = p.read_bytes()
            except OSError as exc:
                raise DatasetError(f"{dataset.root / r['path']}: cannot read ({exc.strerror})") from None
    return DatasetPack(root=str(dataset.root), manifest=dataset.manifest, files=files)


@contextmanager
def opened(source: "Dataset | DatasetPack") -> Iterator[Dataset]:
    """A :class:`Dataset` for a dataset or a pack: the dataset itself, or the pack's files
    written to a private temporary folder (removed afterwards) that the returned dataset reads,
    reporting paths under the original ``root``.  Only the packed textures can be read."""
    if isinstance(source, Dataset):
        yield source
        return
    with tempfile.TemporaryDirectory(prefix="pbrtex-pack-") as tmp:
        base = Path(tmp)
        for rel, data in source.files.items():
            p = base / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_bytes(data)
        yield Dataset(root=Path(source.root), manifest=source.manifest, _records=source.manifest["files"],
                      _read_root=base)
