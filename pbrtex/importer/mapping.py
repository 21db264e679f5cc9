"""Index rows from a database's own file naming (a *mapping*, TOML).

See :func:`load_mapping` for the format, ``docs/IMPORT.md`` and
``scenes/import_example/`` for an example.
"""

from __future__ import annotations

import fnmatch
import os
import re
import tomllib
from pathlib import Path
from typing import Any, Iterable, Mapping

from .images import IMAGE_EXTENSIONS
from .tables import INDEX_REQUIRED, INDEX_COLUMNS, DatabaseError

__all__ = ["load_mapping", "make_index"]

_NUM_RE = r"[-+]?\d+(?:\.\d+)?"
_FIELD_DEFAULT_RE = {"texture": r"[^/]+?", "group": r"[^/]+?", "distance": r"[^/]+?",
                     "elevation_deg": _NUM_RE, "tilt_deg": _NUM_RE}
_MAPPING_KEYS = {"files", "values", "groups", "ignore"}
_FILES_KEYS = {"pattern", "texture", "group", "distance", "elevation_deg", "tilt_deg", "roles"}


def _compile_pattern(pattern: str, where: str) -> tuple[re.Pattern[str], list[str]]:
    """Compile ``{field}`` / ``{field:REGEX}`` templates to a regex over '/'-separated paths."""
    out = []
    names: list[str] = []
    i = 0
    n_anon = 0
    while i < len(pattern):
        ch = pattern[i]
        if ch == "}":
            raise DatabaseError(f"{where}: pattern {pattern!r}: unmatched '}}' at {i}")
        if ch != "{":
            j = i
            while j < len(pattern) and pattern[j] not in "{}":
                j += 1
            lit = pattern[i:j]
            # '*' in literals is a wildcard within one path component
            out.append(".*?".join("[^/]*?".join(re.escape(s) for s in part.split("*")) for part in lit.split("**")))
            i = j
            continue
        depth, j = 1, i + 1
        while j < len(pattern) and depth:
            depth += {"{": 1, "}": -1}.get(pattern[j], 0)
            j += 1
        if depth:
            raise DatabaseError(f"{where}: pattern {pattern!r}: unmatched '{{' at {i}")
        body = pattern[i + 1:j - 1]
        name, _, rx = body.partition(":")
        name = name.strip()
        if name.startswith("_") or name == "":
            n_anon += 1
            rx = rx or r"[^/]*?"
            out.append(f"(?:{rx})")
        else:
            if name not in _FIELD_DEFAULT_RE:
                raise DatabaseError(f"{where}: pattern {pattern!r}: unknown field {{{name}}}; known: "
                                    f"{sorted(_FIELD_DEFAULT_RE)} (or {{_...}} to ignore a part)")
            if name in names:
                out.append(f"(?P={name})")
            else:
                names.append(name)
                out.append(f"(?P<{name}>{rx or _FIELD_DEFAULT_RE[name]})")
        i = j
    try:
        return re.compile("".join(out) + r"\Z"), names
    except re.error as exc:
        raise DatabaseError(f"{where}: pattern {pattern!r} is not a valid template ({exc})") from None


def load_mapping(path: str | os.PathLike[str] | Mapping[str, Any]) -> dict[str, Any]:
    """Read and check a mapping (TOML) that describes a database's own file naming.

    Format (see ``docs/IMPORT.md`` and ``scenes/import_example/``)::

        ignore = ["*.txt"]                    # globs (relative paths) to skip
        [[files]]                             # tried in order; first match wins
        pattern = "{texture}/{distance}/{texture}_{tilt_deg:\\d{3}}.png"
        elevation_deg = 55                    # constants for fields not in the name
        [values.distance]                     # text in the name -> value
        dist1 = "A"
        [groups]                              # group -> textures
        isotropic = ["T1", "T2"]

    Returns
    -------
    dict
        The mapping with compiled patterns under ``"_compiled"``.
    """
    where = str(path) if not isinstance(path, Mapping) else "<mapping>"
    if isinstance(path, Mapping):
        m = dict(path)
    else:
        p = Path(path)
        try:
            m = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise DatabaseError(f"{p}: no such mapping file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise DatabaseError(f"{p}: not valid TOML ({exc})") from None
    unknown = set(m) - _MAPPING_KEYS
    if unknown:
        raise DatabaseError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(_MAPPING_KEYS)}")
    files = m.get("files")
    if not isinstance(files, list) or not files:
        raise DatabaseError(f"{where}: needs at least one [[files]] table with a pattern")
    compiled = []
    for i, f in enumerate(files, 1):
        w = f"{where} [[files]] #{i}"
        if not isinstance(f, dict) or "pattern" not in f:
            raise DatabaseError(f"{w}: needs a 'pattern'")
        bad = set(f) - _FILES_KEYS
        if bad:
            raise DatabaseError(f"{w}: unknown key(s) {sorted(bad)}; known: {sorted(_FILES_KEYS)}")
        rx, names = _compile_pattern(str(f["pattern"]), w)
        consts = {k: v for k, v in f.items() if k not in ("pattern",)}
        both = set(names) & set(consts)
        if both:
            raise DatabaseError(f"{w}: {sorted(both)} both in the pattern and given as constants")
        have = set(names) | set(consts)
        missing = [c for c in INDEX_REQUIRED if c != "path" and c not in have]
        if missing:
            raise DatabaseError(f"{w}: pattern {f['pattern']!r} gives no {missing}: add fields or constants")
        compiled.append((rx, names, consts))
    values = m.get("values", {})
    if not isinstance(values, dict) or any(k not in _FIELD_DEFAULT_RE or not isinstance(v, dict) for k, v in values.items()):
        raise DatabaseError(f"{where}: [values.<field>] tables must name fields among {sorted(_FIELD_DEFAULT_RE)}")
    groups = m.get("groups", {})
    tex_group: dict[str, str] = {}
    if not isinstance(groups, dict):
        raise DatabaseError(f"{where}: [groups] must map group names to lists of textures")
    for g, texs in groups.items():
        if not isinstance(texs, list):
            raise DatabaseError(f"{where}: [groups] {g} must be a list of textures")
        for t in texs:
            if str(t) in tex_group:
                raise DatabaseError(f"{where}: texture {t!r} is in groups {tex_group[str(t)]!r} and {g!r}")
            tex_group[str(t)] = str(g)
    ignore = m.get("ignore", [])
    if not isinstance(ignore, list) or not all(isinstance(g, str) for g in ignore):
        raise DatabaseError(f"{where}: ignore must be a list of glob patterns (strings), got {ignore!r}")
    out = dict(m)
    out["_compiled"] = compiled
    out["_tex_group"] = tex_group
    out["_where"] = where
    return out


def make_index(src: str | os.PathLike[str], mapping: str | os.PathLike[str] | Mapping[str, Any],
               *, exclude: Iterable[str] = ()) -> list[dict[str, str]]:
    """Build index rows from a database's own file naming.

    Every image file (by extension) under ``src`` is matched against the
    mapping's patterns (paths relative to ``src`` with '/' separators); the
    first matching pattern gives its fields, the ``[values.<field>]`` tables
    translate them, constants fill the rest, ``[groups]`` gives the groups.

    Parameters
    ----------
    src : path-like
        Database folder.
    mapping : path-like or dict
        See :func:`load_mapping`.
    exclude : iterable of str
        Relative paths to leave out (e.g. the flat-field images).

    Returns
    -------
    list of dict
        Rows with the :data:`INDEX_COLUMNS` as strings, sorted by texture,
        distance, elevation and tilt (numerically), then path; row
        ``i`` is line ``i + 2`` of the file :func:`write_index` writes.

    Raises
    ------
    DatabaseError
        If an image file matches no pattern (and no ``ignore`` glob), or no
        file matches at all.
    """
    m = mapping if isinstance(mapping, Mapping) and "_compiled" in mapping else load_mapping(mapping)
    root = Path(src)
    if not root.is_dir():
        raise DatabaseError(f"{root}: not a folder")
    skip = {os.path.normpath(e) for e in exclude}
    rows: list[dict[str, str]] = []
    unmatched: list[str] = []
    for p in sorted(root.rglob("*")):
        if not p.is_file() or p.suffix.lower() not in IMAGE_EXTENSIONS:
            continue
        rel = p.relative_to(root).as_posix()
        if os.path.normpath(rel) in skip or any(fnmatch.fnmatchcase(rel, g) for g in m.get("ignore", [])):
            continue
        for rx, names, consts in m["_compiled"]:
            mt = rx.match(rel)
            if mt:
                break
        else:
            unmatched.append(rel)
            continue
        row: dict[str, str] = {}
        for k, v in consts.items():
            row[k] = " ".join(v) if k == "roles" and isinstance(v, list) else str(v)
        for name in names:
            text = mt.group(name)
            vmap = m.get("values", {}).get(name, {})
            row[name] = str(vmap.get(text, text))
        if not row.get("group") and row.get("texture") in m["_tex_group"]:
            row["group"] = m["_tex_group"][row["texture"]]
        row["path"] = rel
        rows.append({c: row.get(c, "") for c in INDEX_COLUMNS})
    if unmatched:
        more = f" and {len(unmatched) - 5} more" if len(unmatched) > 5 else ""
        raise DatabaseError(f"{m['_where']}: {len(unmatched)} image file(s) under {root} match no pattern: "
                            f"{unmatched[:5]}{more} (add a pattern or an 'ignore' glob)")
    if not rows:
        raise DatabaseError(f"{m['_where']}: no image file under {root} matches a pattern")

    def num(v: str) -> tuple[int, float, str]:
        try:
            return (0, float(v), "")
        except ValueError:
            return (1, 0.0, v)

    rows.sort(key=lambda r: (r["texture"], r["distance"], num(r["elevation_deg"]), num(r["tilt_deg"]), r["path"]))
    return rows

