"""Tables of the evaluation: the :class:`Table` container, the thesis' group
summaries (isotropic / directional / rough / overall, mean and std) and text
formatting (CSV, Markdown).  No disk access here: the CLI writes the strings.

Formatting a large table as Markdown costs more than computing it (``tabulate`` infers every
cell's type): :func:`to_markdown` with a cache across runs (:mod:`pbrtex.cache`, stage
``markdown``) reads the text of a table whose content an earlier run formatted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from .. import cache as _cache
from .. import textures as _textures

__all__ = [
    "GROUPS",
    "Table",
    "group_columns",
    "group_summary",
    "merge_tables",
    "to_csv",
    "to_markdown",
    "content",
]

#: Texture groups of the thesis, in table order.  A texture of another (or no)
#: group counts only in the ``overall`` columns.
GROUPS: tuple[str, ...] = _textures.GROUPS


@dataclass
class Table:
    """One result table.

    Attributes
    ----------
    name : str
        File stem, e.g. ``"table_6_1"`` or ``"table_6_1_detail"``.
    frame : pandas.DataFrame
        The numbers, with a plain ``RangeIndex``; key columns first.
    caption : str
        What the table shows and how it was computed (one paragraph).
    notes : list of str
        Further remarks (skipped textures, registration warnings, …).
    key : tuple of str
        Columns identifying a row; used by :func:`merge_tables`.
    """

    name: str
    frame: pd.DataFrame
    caption: str = ""
    notes: list[str] = field(default_factory=list)
    key: tuple[str, ...] = ()


def group_columns(groups: Sequence[str] = GROUPS) -> list[str]:
    """``[g_avg, g_std for g in groups] + [overall_avg, overall_std]``."""
    cols = []
    for g in (*groups, "overall"):
        cols += [f"{g}_avg", f"{g}_std"]
    return cols


def group_summary(long: pd.DataFrame, value: str, by: Sequence[str], *,
                  order: Iterable[tuple] | None = None, groups: Sequence[str] = GROUPS) -> pd.DataFrame:
    """Mean and standard deviation of ``value`` per row key and texture group.

    Parameters
    ----------
    long : DataFrame
        Long-form data with the columns ``by``, ``group`` and ``value`` (one
        row per texture, or per texture and tilt).
    value : str
        Column to summarise.  NaN values (no usable pixel) are left out.
    by : sequence of str
        Columns that identify an output row (e.g. ``["approach"]``).
    order : iterable of tuples, optional
        Output row order (tuples of ``by`` values); rows not listed follow in
        order of first appearance.  Listed keys absent from ``long`` are
        omitted.
    groups : sequence of str
        Group columns to produce.

    Returns
    -------
    DataFrame
        Columns ``by`` + :func:`group_columns`.  ``std`` is the population
        standard deviation (``ddof = 0``) so one sample gives 0, not NaN; a
        group without samples gives NaN for both.
    """
    by = list(by)
    missing = [c for c in (*by, "group", value) if c not in long.columns]
    if missing:
        raise ValueError(f"long: missing column(s) {missing}; has {list(long.columns)}")
    seen: list[tuple] = []
    for k in long[by].itertuples(index=False, name=None):
        if k not in seen:
            seen.append(k)
    if order is not None:
        order = [tuple(o) if isinstance(o, (tuple, list)) else (o,) for o in order]
        keys = [k for k in order if k in seen] + [k for k in seen if k not in order]
    else:
        keys = seen
    rows = []
    for k in keys:
        sel = np.ones(len(long), bool)
        for c, v in zip(by, k):
            sel &= (long[c] == v).to_numpy()
        part = long.loc[sel]
        row = dict(zip(by, k))
        for g in (*groups, "overall"):
            vals = part[value] if g == "overall" else part.loc[part["group"] == g, value]
            vals = vals.to_numpy(dtype=np.float64)
            vals = vals[np.isfinite(vals)]
            row[f"{g}_avg"] = float(np.mean(vals)) if vals.size else np.nan
            row[f"{g}_std"] = float(np.std(vals)) if vals.size else np.nan
        rows.append(row)
    return pd.DataFrame(rows, columns=by + group_columns(groups))


def merge_tables(a: Table, b: Table) -> Table:
    """Rows of ``a`` then those of ``b`` (a row of ``b`` replaces one of ``a`` with the same key).

    Used when two experiments contribute rows to the same table (``tB vs BB``
    of 6.3.1 and the predictions of 6.3.2 in Table 6.1).
    """
    if a.name != b.name:
        raise ValueError(f"cannot merge tables {a.name!r} and {b.name!r}")
    if list(a.frame.columns) != list(b.frame.columns):
        raise ValueError(f"table {a.name}: columns differ, {list(a.frame.columns)} vs {list(b.frame.columns)}")
    key = list(a.key or b.key)
    fa = a.frame
    if key:
        kb = set(b.frame[key].itertuples(index=False, name=None))
        keep = [k not in kb for k in fa[key].itertuples(index=False, name=None)]
        fa = fa.loc[keep]
    frame = pd.concat([fa, b.frame], ignore_index=True)
    caption = a.caption if b.caption in a.caption else (a.caption + " " + b.caption).strip()
    notes = list(a.notes) + [n for n in b.notes if n not in a.notes]
    return Table(name=a.name, frame=frame, caption=caption, notes=notes, key=tuple(key))


def to_csv(table: Table) -> str:
    """CSV text of the frame (full precision, no index)."""
    return table.frame.to_csv(index=False, float_format="%.10g")


def to_markdown(table: Table, digits: int = 4, store: _cache.Cache | None = None) -> str:
    """Markdown text: a heading, the caption, the table and the notes.

    Floats are shown with ``digits`` significant digits (the thesis prints 4
    decimals, but PDF errors are ~1e-4 and synthetic errors can be far
    smaller, so significant digits keep them readable).  With ``store``, the text is read from
    it when an earlier run formatted a table of the same name, caption, notes and content
    (:func:`content`: every column's values and dtype), else formatted and stored.
    """
    key = None
    if store is not None and store.enabled:
        if "markdown" not in _CODES:
            _CODES["markdown"] = _cache.code_version(__name__, packages=("numpy", "pandas", "tabulate"))
        key = _cache.stage_key("markdown", inputs={}, config={"digits": int(digits)}, code=_CODES["markdown"],
                               extra={"name": table.name, "caption": table.caption, "notes": list(table.notes),
                                      "frame": content(table.frame)})
        text = store.get(key)
        if isinstance(text, str):
            return text
    body = table.frame.to_markdown(index=False, floatfmt=f".{digits}g")
    out = [f"# {table.name}", ""]
    if table.caption:
        out += [table.caption, ""]
    out += [body, ""]
    if table.notes:
        out += ["Notes:", ""] + [f"- {n}" for n in table.notes] + [""]
    text = "\n".join(out)
    if key is not None:
        store.put(key, text)
    return text


_CODES: dict[str, str] = {}


def content(obj: object) -> object:
    """``obj`` with pandas tables, series and indexes replaced by what they hold (column names,
    every column's values as an array, with its dtype, and the index), inside mappings, lists and
    tuples too: a value :func:`pbrtex.cache.stage_key` encodes."""
    if isinstance(obj, pd.DataFrame):
        return {"__frame__": [str(c) for c in obj.columns], "index": content(obj.index),
                "values": [obj.iloc[:, i].to_numpy() for i in range(obj.shape[1])]}
    if isinstance(obj, (pd.Series, pd.Index)):
        return {"__series__": str(obj.name), "values": obj.to_numpy(),
                **({"index": content(obj.index)} if isinstance(obj, pd.Series) else {})}
    if isinstance(obj, dict):
        return {k: content(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [content(v) for v in obj]
    return obj
