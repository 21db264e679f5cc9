"""The CSV tables of a real-format database: ``index.csv`` and the side tables.

``index.csv`` lists the images (:class:`IndexRow`); ``lights.csv``,
``flatfield.csv``, ``masks.csv`` and ``distances.csv`` are *side tables* whose rows apply to
the images their key columns match (an empty key matches any value; the most
specific row wins).  The format is specified in ``docs/IMPORT.md``.
"""

from __future__ import annotations

import csv
import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .. import io
from ..conventions import elevation_key_deg, image_key, tilt_key_deg

__all__ = [
    "DatabaseError",
    "INDEX_COLUMNS",
    "DEFAULT_DISTANCES",
    "DEFAULT_PHOTOMETRIC_TILTS_DEG",
    "DEFAULT_REFERENCE_TILTS_DEG",
    "ROLES",
    "IndexRow",
    "parse_index_rows",
    "read_index",
    "write_index",
    "parse_distances",
    "parse_tilts",
    "INDEX_REQUIRED",
    "SideRow",
    "file_line",
    "format_number",
    "write_csv",
    "match_side",
    "read_lights",
    "read_masks",
    "read_flatfields",
    "read_distances",
]


class DatabaseError(ValueError):
    """A real-format database (index, side tables, images, mapping) is invalid.

    The message names the file, and the CSV line where there is one.
    """


#: Columns of ``index.csv``: required ones, then optional ones.
INDEX_COLUMNS: tuple[str, ...] = ("texture", "group", "distance", "elevation_deg", "tilt_deg", "path", "roles")
#: The columns every ``index.csv`` must have.
INDEX_REQUIRED: tuple[str, ...] = ("texture", "distance", "elevation_deg", "tilt_deg", "path")
_INDEX_OPTIONAL = ("group", "roles")

#: Relative camera distances assumed when neither ``--distances`` nor
#: ``distances.csv`` gives them (docs/DESIGN.md §3 default ratios 1 : 1.5 : 2).
DEFAULT_DISTANCES: dict[str, float] = {"A": 1.0, "B": 1.5, "C": 2.0}
DEFAULT_PHOTOMETRIC_TILTS_DEG: tuple[float, ...] = (0.0, 90.0, 180.0, 270.0)
#: The thesis' reference ("virtual database") tilts, §6.4.1.
DEFAULT_REFERENCE_TILTS_DEG: tuple[float, ...] = (10.0, 100.0, 190.0, 280.0)
ROLES: tuple[str, ...] = ("photometric", "test", "reference")

_ID_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


# ------------------------------------------------------------ index.csv
def _read_csv(path: Path, required: Sequence[str], optional: Sequence[str],
              allow_empty: bool = False) -> list[tuple[int, dict[str, str]]]:
    """Rows of a CSV file as (line number, {column: stripped cell}).

    Blank lines and lines whose first cell starts with ``#`` are skipped.
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise DatabaseError(f"{path}: not UTF-8 text") from None
    except OSError as exc:
        raise DatabaseError(f"{path}: cannot read ({exc.strerror})") from None
    reader = csv.reader(text.splitlines())
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, dict[str, str]]] = []
    for cells in reader:
        line = reader.line_num
        if not cells or all(not c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            continue
        cells = [c.strip() for c in cells]
        if header is None:
            header, header_line = cells, line
            unknown = [c for c in header if c not in required and c not in optional]
            if unknown:
                raise DatabaseError(f"{path} line {line}: unknown column(s) {unknown}; "
                                    f"known: {list(required) + list(optional)}")
            dup = sorted({c for c in header if header.count(c) > 1})
            if dup:
                raise DatabaseError(f"{path} line {line}: column(s) {dup} given twice")
            missing = [c for c in required if c not in header]
            if missing:
                raise DatabaseError(f"{path} line {line}: missing column(s) {missing}")
            continue
        if len(cells) != len(header):
            raise DatabaseError(f"{path} line {line}: {len(cells)} cells, the header has {len(header)}")
        rows.append((line, dict(zip(header, cells))))
    if header is None:
        raise DatabaseError(f"{path}: empty (no header row)")
    if not rows and not allow_empty:
        raise DatabaseError(f"{path}: has a header (line {header_line}) but no rows")
    return rows


def file_line(file: str | Path, line: int) -> str:
    """``"FILE line N"``: where a CSV row is, for error messages."""
    return f"{file} line {line}"


def _parse_id(value: str, column: str, where: str) -> str:
    if not value:
        raise DatabaseError(f"{where}: {column} is empty")
    if not _ID_RE.match(value) or value in (".", ".."):
        raise DatabaseError(f"{where}: {column} {value!r} is not a valid name (letters, digits, _ . + -; "
                            "it becomes a folder name)")
    return value


def _parse_float(value: str, column: str, where: str) -> float:
    if not value:
        raise DatabaseError(f"{where}: {column} is empty")
    try:
        v = float(value)
    except ValueError:
        raise DatabaseError(f"{where}: {column} {value!r} is not a number") from None
    if not math.isfinite(v):
        raise DatabaseError(f"{where}: {column} {value!r} is not a finite number")
    return v


def _parse_elevation(value: str, where: str, column: str = "elevation_deg") -> float:
    e = _parse_float(value, column, where)
    if not (0.0 < e <= 90.0):
        raise DatabaseError(f"{where}: {column} {value!r} is outside (0, 90] (elevation above the surface plane)")
    return e


def _key(elevation_deg: float, tilt_deg: float) -> str:
    """Image key (file stem) of a light: ``e055_t030``."""
    return image_key(math.radians(elevation_deg), math.radians(tilt_deg))


@dataclass(frozen=True)
class IndexRow:
    """One validated row of the index.

    Attributes
    ----------
    line : int
        Line in ``where`` (the header is line 1 of a file without comments).
    where : str
        The index file (or ``"<index from mapping M>"``) for messages.
    texture, distance : str
    group : str or None
    elevation_deg, tilt_deg : float
        Nominal light angles; ``tilt_deg`` wrapped into ``[0, 360)``.
    path : str
        As given (relative to the database folder, or absolute).
    roles : tuple of str or None
        Explicit roles, or None to infer them.
    """

    line: int
    where: str
    texture: str
    group: str | None
    distance: str
    elevation_deg: float
    tilt_deg: float
    path: str
    roles: tuple[str, ...] | None = None

    @property
    def at(self) -> str:
        """``"<index> line N (<path>)"`` for messages."""
        return f"{self.where} line {self.line} ({self.path})"

    @property
    def key(self) -> str:
        return _key(self.elevation_deg, self.tilt_deg)


def parse_index_rows(rows: Iterable[tuple[int, Mapping[str, str]]], where: str) -> list[IndexRow]:
    """Validate index rows given as (line, {column: text}) pairs.

    Checks each cell (names, finite angles, elevation in (0, 90], roles) and
    the rows together (duplicate lights per texture/distance, a texture given
    two groups, a file named twice).  Checks that need the files or the
    options are in :func:`plan_import`.

    Raises
    ------
    DatabaseError
        Naming ``where`` and the line.
    """
    out: list[IndexRow] = []
    seen: dict[tuple[str, str, str], IndexRow] = {}
    paths: dict[str, IndexRow] = {}
    groups: dict[str, tuple[str, int]] = {}
    for line, r in rows:
        w = file_line(where, line)
        unknown = [k for k in r if k not in INDEX_COLUMNS]
        if unknown:
            raise DatabaseError(f"{w}: unknown column(s) {unknown}; known: {list(INDEX_COLUMNS)}")
        texture = _parse_id(r.get("texture", ""), "texture", w)
        distance = _parse_id(r.get("distance", ""), "distance", w)
        group = r.get("group", "") or None
        if group is not None:
            if texture in groups and groups[texture][0] != group:
                raise DatabaseError(f"{w}: texture {texture!r} has group {group!r} here but "
                                    f"{groups[texture][0]!r} on line {groups[texture][1]}")
            groups.setdefault(texture, (group, line))
        elev = _parse_elevation(r.get("elevation_deg", ""), w)
        tilt = _parse_float(r.get("tilt_deg", ""), "tilt_deg", w) % 360.0
        path = r.get("path", "")
        if not path:
            raise DatabaseError(f"{w}: path is empty")
        roles = None
        if r.get("roles"):
            roles = tuple(dict.fromkeys(x for x in re.split(r"[\s;|]+", r["roles"]) if x))
            bad = [x for x in roles if x not in ROLES]
            if bad:
                raise DatabaseError(f"{w}: unknown role(s) {bad}; known: {list(ROLES)}")
        row = IndexRow(line, where, texture, group, distance, elev, float(tilt), path, roles)
        k = (texture, distance, row.key)
        if k in seen:
            raise DatabaseError(f"{row.at}: duplicate of line {seen[k].line}: both are {texture}/{distance} "
                                f"lit at elevation {elevation_key_deg(elev)}°, tilt {tilt_key_deg(tilt)}°")
        seen[k] = row
        norm = os.path.normpath(path)
        if norm in paths:
            raise DatabaseError(f"{row.at}: the same file is already named on line {paths[norm].line}")
        paths[norm] = row
        out.append(row)
    if not out:
        raise DatabaseError(f"{where}: the index lists no images")
    return out


def read_index(src: str | os.PathLike[str]) -> list[IndexRow]:
    """Read and validate ``SRC/index.csv`` (see :func:`parse_index_rows`)."""
    path = Path(src) / "index.csv"
    if not path.is_file():
        raise DatabaseError(f"{path}: no such file (a database folder needs index.csv, or use a mapping)")
    return parse_index_rows(_read_csv(path, INDEX_REQUIRED, _INDEX_OPTIONAL), str(path))


def write_index(rows: Iterable[Mapping[str, Any] | IndexRow], path: str | os.PathLike[str]) -> None:
    """Write index rows (dicts with the :data:`INDEX_COLUMNS`, or IndexRow) as CSV, atomically."""
    dicts = []
    for r in rows:
        if isinstance(r, IndexRow):
            r = {"texture": r.texture, "group": r.group or "", "distance": r.distance,
                 "elevation_deg": format_number(r.elevation_deg), "tilt_deg": format_number(r.tilt_deg),
                 "path": r.path, "roles": " ".join(r.roles) if r.roles else ""}
        dicts.append(r)
    cols = [c for c in INDEX_COLUMNS if c in INDEX_REQUIRED or any(d.get(c) for d in dicts)]
    write_csv(Path(path), cols, dicts)


def format_number(v: Any) -> str:
    """A number as a CSV cell: integers without a decimal point, others by ``repr``; None or "" -> ""."""
    if v is None or v == "":
        return ""
    f = float(v)
    return str(int(f)) if f == int(f) else repr(f)


def write_csv(path: str | os.PathLike[str], cols: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    """Write a CSV table atomically: header ``cols``, one line per row (missing or None cells empty).

    Parameters
    ----------
    path : path-like
    cols : sequence of str
        Column names, in order.
    rows : iterable of mapping
        Column -> value (written with ``str``).
    """
    import io as _io

    buf = _io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    wr.writerow(cols)
    for r in rows:
        wr.writerow(["" if r.get(c) is None else str(r.get(c)) for c in cols])
    with io.atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue(), encoding="utf-8")


# ------------------------------------------------------------ side tables
@dataclass(frozen=True)
class SideRow:
    """A row of lights.csv / flatfield.csv / distances.csv: keys (None = any) and values."""

    line: int
    keys: tuple[tuple[str, Any], ...]
    values: Mapping[str, Any]

    @property
    def specificity(self) -> int:
        return sum(v is not None for _, v in self.keys)

    def matches(self, img: Mapping[str, Any]) -> bool:
        return all(v is None or img[k] == v for k, v in self.keys)


def _image_keys(row: IndexRow) -> dict[str, Any]:
    return {"texture": row.texture, "distance": row.distance,
            "elevation": elevation_key_deg(row.elevation_deg), "tilt": tilt_key_deg(row.tilt_deg)}


def _side_keys(r: Mapping[str, str], w: str, fields: Sequence[str]) -> tuple[tuple[str, Any], ...]:
    out = []
    for f in fields:
        if f == "texture":
            out.append(("texture", _parse_id(r["texture"], "texture", w) if r.get("texture") else None))
        elif f == "distance":
            out.append(("distance", _parse_id(r["distance"], "distance", w) if r.get("distance") else None))
        elif f == "elevation":
            out.append(("elevation", elevation_key_deg(_parse_elevation(r["elevation_deg"], w)) if r.get("elevation_deg") else None))
        elif f == "tilt":
            out.append(("tilt", tilt_key_deg(_parse_float(r.get("tilt_deg", ""), "tilt_deg", w))))
    return tuple(out)


def _check_side_dups(rows: list[SideRow], where: Path) -> None:
    seen: dict[tuple, int] = {}
    for r in rows:
        if r.keys in seen:
            raise DatabaseError(f"{file_line(where, r.line)}: duplicate of line {seen[r.keys]} (same "
                                + ", ".join(f"{k}={'any' if v is None else v}" for k, v in r.keys) + ")")
        seen[r.keys] = r.line


def match_side(rows: Sequence[SideRow], img: IndexRow, where: Path) -> SideRow | None:
    """The side-table row that applies to an image: the most specific matching one (None: no row matches).

    Raises :class:`DatabaseError` naming ``where`` when two matching rows are equally specific.
    """
    keys = _image_keys(img)
    cands = [r for r in rows if r.matches(keys)]
    if not cands:
        return None
    best = max(r.specificity for r in cands)
    top = [r for r in cands if r.specificity == best]
    if len(top) > 1:
        raise DatabaseError(f"{img.at}: ambiguous: lines {[r.line for r in top]} of {where} all apply to it "
                            "equally; make one more specific")
    return top[0]


def _optional_triple(r: Mapping[str, str], cols: str, w: str, what: str) -> list[float] | None:
    """The three numbers of columns ``cols`` (e.g. ``"xyz"``), or None if all three are blank."""
    given = [c for c in cols if r.get(c)]
    if not given:
        return None
    if len(given) < 3:
        missing = [c for c in cols if c not in given]
        raise DatabaseError(f"{w}: give all of {', '.join(cols)} ({what}) or none; {', '.join(missing)} "
                            f"{'is' if len(missing) == 1 else 'are'} empty")
    return [_parse_float(r[c], c, w) for c in cols]


def read_lights(path: Path) -> list[SideRow]:
    """Rows of lights.csv: values ``light`` (unit vector or None) and ``intensity`` ((r, g, b) or None)."""
    out = []
    for line, r in _read_csv(path, ("tilt_deg",), ("texture", "distance", "elevation_deg", "x", "y", "z",
                                                   "r", "g", "b")):
        w = file_line(path, line)
        keys = _side_keys(r, w, ("texture", "distance", "elevation", "tilt"))
        light = None
        xyz = _optional_triple(r, "xyz", w, "the light vector")
        if xyz is not None:
            v = np.array(xyz)
            n = float(np.linalg.norm(v))
            if n == 0:
                raise DatabaseError(f"{w}: light vector is zero")
            if v[2] <= 0:
                raise DatabaseError(f"{w}: light vector has z = {v[2]} <= 0 (below the surface; "
                                    "L points from the surface to the light, z toward the camera)")
            light = (v / n).tolist()
        rgb = _optional_triple(r, "rgb", w, "the light's relative intensity per channel")
        if rgb is not None:
            for c, v in zip("rgb", rgb):
                if v <= 0:
                    raise DatabaseError(f"{w}: {c} {r[c]!r} must be > 0 (the light's linear relative "
                                        "intensity in that channel)")
        if light is None and rgb is None:
            raise DatabaseError(f"{w}: gives neither a light vector (x, y, z) nor intensities (r, g, b)")
        out.append(SideRow(line, keys, {"light": light, "intensity": None if rgb is None else tuple(rgb)}))
    _check_side_dups(out, path)
    return out


def _read_path_rows(path: Path, required: tuple[str, ...], optional: tuple[str, ...],
                    keys: tuple[str, ...]) -> list[SideRow]:
    """Rows of a side table whose value is an image ``path``, keyed by ``keys`` (blank key = any)."""
    out = []
    for line, r in _read_csv(path, required, optional):
        w = file_line(path, line)
        row_keys = _side_keys(r, w, keys)
        if not r["path"]:
            raise DatabaseError(f"{w}: path is empty")
        out.append(SideRow(line, row_keys, {"path": r["path"]}))
    _check_side_dups(out, path)
    return out


def read_masks(path: Path) -> list[SideRow]:
    """Rows of masks.csv: a region mask image per texture and distance (blank key = any)."""
    return _read_path_rows(path, ("path",), ("texture", "distance"), ("texture", "distance"))


def read_flatfields(path: Path) -> list[SideRow]:
    """Rows of flatfield.csv: a flat-field image per light (tilt), optionally per texture, distance, elevation."""
    return _read_path_rows(path, ("tilt_deg", "path"), ("texture", "distance", "elevation_deg"),
                           ("texture", "distance", "elevation", "tilt"))


def read_distances(path: Path) -> list[SideRow]:
    """Rows of distances.csv: values ``camera_distance`` and ``footprint`` (or None) per distance label
    (optionally per texture)."""
    out = []
    for line, r in _read_csv(path, ("distance", "camera_distance"), ("texture", "footprint")):
        w = file_line(path, line)
        keys = _side_keys(r, w, ("texture", "distance"))
        d = _parse_float(r["camera_distance"], "camera_distance", w)
        if d <= 0:
            raise DatabaseError(f"{w}: camera_distance must be > 0, got {d}")
        fp = None
        if r.get("footprint"):
            fp = _parse_float(r["footprint"], "footprint", w)
            if fp <= 0:
                raise DatabaseError(f"{w}: footprint must be > 0, got {fp}")
        out.append(SideRow(line, keys, {"camera_distance": d, "footprint": fp}))
    _check_side_dups(out, path)
    return out


def parse_distances(text: str | Mapping[str, float]) -> dict[str, float]:
    """``"A=1,B=1.5,C=2"`` (or a mapping) -> ``{"A": 1.0, "B": 1.5, "C": 2.0}``.

    Values are relative (or absolute) camera distances, > 0; only their ratios
    matter for prediction.
    """
    if isinstance(text, Mapping):
        items = [(str(k), v) for k, v in text.items()]
    else:
        items = []
        for part in (p.strip() for p in text.split(",")):
            if not part:
                continue
            if "=" not in part:
                raise ValueError(f"distances: expected LABEL=VALUE items like 'A=1,B=1.5', got {part!r}")
            k, v = part.split("=", 1)
            items.append((k.strip(), v.strip()))
    out: dict[str, float] = {}
    for k, v in items:
        _parse_id(k, "distance label", "distances")
        try:
            f = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"distances: {k}={v!r} is not a number") from None
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"distances: {k}={v!r} must be a finite number > 0")
        if k in out:
            raise ValueError(f"distances: label {k!r} given twice")
        out[k] = f
    if not out:
        raise ValueError("distances: no LABEL=VALUE items")
    return out


def parse_tilts(text: str | Iterable[float], name: str = "tilts") -> tuple[float, ...]:
    """``"0,90,180,270"`` (or numbers) -> tilts in degrees, wrapped into [0, 360), distinct."""
    parts: list[Any] = [p for p in text.replace(" ", ",").split(",") if p] if isinstance(text, str) else list(text)
    out = []
    for p in parts:
        try:
            f = float(p)
        except (TypeError, ValueError):
            raise ValueError(f"{name}: {p!r} is not a number") from None
        if not math.isfinite(f):
            raise ValueError(f"{name}: {p!r} is not finite")
        out.append(f % 360.0)
    keys = [tilt_key_deg(t) for t in out]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{name}: a tilt is given twice ({list(parts)})")
    return tuple(out)


