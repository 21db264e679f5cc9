"""Photometric datasets on disk (DESIGN §3 layout): the manifest and its reader.

Layout::

    OUT/manifest.json
    OUT/<texture>/<distance>/images/e055_t030.exr     linear RGB radiance
    OUT/<texture>/<distance>/truth/height.exr          channel Z
    OUT/<texture>/<distance>/truth/gradient.exr        channels p, q
    OUT/<texture>/<distance>/truth/albedo.exr          R, G, B
    OUT/<texture>/<distance>/truth/normal.exr          X, Y, Z
    OUT/<texture>/<distance>/truth/lit_e055_t030.exr   channel Y (lit fraction)

The manifest (``format: "pbrtex-dataset/1"``) holds::

    {
      "format": "pbrtex-dataset/1",
      "source": "render" | "import",
      "config": {...},            # rig / import configuration as used
      "seeds": {...}, "versions": {...}, "variant": "llvm_ad_rgb" | null,
      "textures": {"T1": {"group": "isotropic", ...}, ...},
      "files": [                  # one record per file
        {"path": "T1/A/images/e055_t030.exr", "kind": "image",
         "texture": "T1", "group": "isotropic", "distance": "A",
         "camera_distance": 1.0, "footprint": 0.0025,
         "elevation_deg": 55.0, "tilt_deg": 30.0,
         "roles": ["test"], "sha256": "..."},
        {"path": "T1/A/truth/gradient.exr", "kind": "truth", "name": "gradient", ...},
        {"path": "T1/A/truth/lit_e055_t030.exr", "kind": "truth", "name": "lit",
         "elevation_deg": 55.0, "tilt_deg": 30.0, ...}
      ]
    }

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
from .conventions import elevation_key_deg, image_key, tilt_key_deg

__all__ = ["FORMAT", "DatasetError", "Dataset", "DatasetPack", "load", "pack", "opened", "image_relpath",
           "truth_relpath", "TRUTH_CHANNELS"]

FORMAT = "pbrtex-dataset/1"
MANIFEST = "manifest.json"

#: Channels stored in each ground-truth file.
TRUTH_CHANNELS: dict[str, tuple[str, ...]] = {
    "height": ("Z",),
    "gradient": ("p", "q"),
    "albedo": ("R", "G", "B"),
    "normal": ("X", "Y", "Z"),
    "lit": ("Y",),
}


class DatasetError(ValueError):
    """The folder is not a valid pbrtex dataset, or a request does not match it."""


def image_relpath(texture: str, distance: str, elevation: float, tilt: float) -> str:
    """Relative path of an image (angles in radians)."""
    return f"{texture}/{distance}/images/{image_key(elevation, tilt)}.exr"


def truth_relpath(texture: str, distance: str, name: str,
                  elevation: float | None = None, tilt: float | None = None) -> str:
    """Relative path of a ground-truth map; ``name='lit'`` needs the light's angles."""
    if name == "lit":
        if elevation is None or tilt is None:
            raise ValueError("truth 'lit' needs elevation and tilt")
        return f"{texture}/{distance}/truth/lit_{image_key(elevation, tilt)}.exr"
    if name not in TRUTH_CHANNELS:
        raise ValueError(f"unknown truth map {name!r}; known: {sorted(TRUTH_CHANNELS)}")
    return f"{texture}/{distance}/truth/{name}.exr"


def _natural_key(name: str) -> list[tuple[int, int | str]]:
    """Sort key comparing digit runs as numbers: ``T2 < T10``."""
    return [(0, int(part)) if part.isdigit() else (1, part) for part in re.findall(r"\d+|\D+", name)]


def _tkey(elevation_deg: float, tilt_deg: float) -> tuple[int, int]:
    return elevation_key_deg(elevation_deg), tilt_key_deg(tilt_deg)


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
        recs = [r for r in self._records if r["texture"] == texture and r["kind"] == "image"]
        d = {r["distance"]: r.get("camera_distance", 0.0) for r in recs}
        return sorted(d, key=lambda k: (d[k], k))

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
            for r in self._records
            if r["texture"] == texture and r["distance"] == distance and r["kind"] == "image"
            and (role is None or role in r.get("roles", ()))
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

    @property
    def has_truth(self) -> bool:
        """True if any ground-truth map is recorded."""
        return any(r["kind"] == "truth" for r in self._records)

    def truth(self, texture: str, distance: str, name: str, tilt_deg: float | None = None,
              elevation_deg: float | None = None) -> NDArray[np.float32]:
        """Ground-truth map: ``height`` (H, W), ``gradient`` (H, W, 2) as (p, q),
        ``albedo`` (H, W, 3), ``normal`` (H, W, 3), ``lit`` (H, W) for one light."""
        if name not in TRUTH_CHANNELS:
            raise DatasetError(f"unknown truth map {name!r}; known: {sorted(TRUTH_CHANNELS)}")
        cands = [r for r in self._records if r["kind"] == "truth" and r["texture"] == texture
                 and r["distance"] == distance and r.get("name") == name]
        if name == "lit":
            if tilt_deg is None:
                raise DatasetError("truth 'lit' needs tilt_deg")
            cands = [r for r in cands if tilt_key_deg(r["tilt_deg"]) == tilt_key_deg(tilt_deg)
                     and (elevation_deg is None
                          or elevation_key_deg(r["elevation_deg"]) == elevation_key_deg(elevation_deg))]
        if not cands:
            raise DatasetError(f"{self.root}: no truth map {name!r} for {texture}/{distance}"
                               + (f" at tilt {tilt_deg}°" if tilt_deg is not None else ""))
        ch = TRUTH_CHANNELS[name]
        return self._read(cands[0]["path"], ch if len(ch) > 1 else ch[0])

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
    def _read(self, relpath: str, channels: str | tuple[str, ...]) -> NDArray[np.float32]:
        if self._read_root is None:
            return io.read_exr(self.root / relpath, channels)
        try:
            return io.read_exr(self._read_root / relpath, channels)
        except io.PbrtexIOError as exc:  # name the dataset's own file, as a local read would
            raise io.PbrtexIOError(str(exc).replace(str(self._read_root / relpath), str(self.root / relpath))) from None

    def _check_texture(self, texture: str) -> None:
        if texture not in self.manifest.get("textures", {}):
            raise DatasetError(f"unknown texture {texture!r}; dataset has {self.textures}")

    def _first(self, texture: str, distance: str) -> dict[str, Any]:
        self._check_texture(texture)
        for r in self._records:
            if r["texture"] == texture and r["distance"] == distance:
                return r
        raise DatasetError(f"texture {texture!r} has no distance {distance!r}; has {self.distances(texture)}")

    def _image_record(self, texture: str, distance: str, tilt_deg: float, elevation_deg: float | None) -> dict[str, Any]:
        self._first(texture, distance)
        t = tilt_key_deg(tilt_deg)
        for r in self._records:
            if (r["kind"] == "image" and r["texture"] == texture and r["distance"] == distance
                    and tilt_key_deg(r["tilt_deg"]) == t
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
        needs = (("elevation_deg", "tilt_deg", "camera_distance") if r["kind"] == "image" else
                 ("elevation_deg", "tilt_deg") if r.get("name") == "lit" else ())
        for k in needs:
            v = r.get(k)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or v != v:
                raise DatasetError(f"{mpath}: file record {i} ({r['path']}): {k!r} must be a number, got {v!r}")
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
