"""Declared configuration options: one table gives each option's default and its check.

A section of the evaluation config (``config["recognition"]``,
``config["appendix"]``) is declared once as a mapping ``name → Option``; its
defaults (:func:`defaults`) and its validation (:func:`validate`) are both
derived from that table, so an option cannot be documented, defaulted and
checked in three places that drift apart.

A check is a function ``check(value, where) -> normalised value`` that raises
:class:`~pbrtex.evaluation.EvaluationError` with a one-line message starting
with ``where`` (``config['recognition']['levels']``).  The factories below
build the usual ones (integers and numbers with ranges, choices, pairs, tilt
lists, optional values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from ..conventions import tilt_key_deg
from .experiments import EvaluationError

__all__ = [
    "Option",
    "Check",
    "defaults",
    "validate",
    "integer",
    "number",
    "choice",
    "pair",
    "tilts",
    "optional",
    "boolean",
    "text",
    "names",
    "registered",
    "registered_one",
    "checked_by",
]

#: ``check(value, where) -> normalised value``.
Check = Callable[[Any, str], Any]


def _error(where: str, msg: str) -> Exception:
    return EvaluationError(f"{where}: {msg}")


@dataclass(frozen=True)
class Option:
    """One declared option: its default and the check of a given value.

    Attributes
    ----------
    default : Any
        The value when the option is not given (JSON-like: None, numbers,
        strings, lists).
    check : Check
        Validates and normalises a given value (and the default).
    doc : str
        One line: what the option is.
    """

    default: Any
    check: Check
    doc: str = ""


def defaults(options: Mapping[str, Option]) -> dict[str, Any]:
    """``{name: default}`` of a declared section (fresh lists: callers may modify them)."""
    return {k: (list(o.default) if isinstance(o.default, (list, tuple)) else o.default) for k, o in options.items()}


def validate(config: Mapping[str, Any], section: str, options: Mapping[str, Option]) -> dict[str, Any]:
    """Validate ``config[section]`` against its declaration.

    Parameters
    ----------
    config : mapping
        The whole config; ``config[section]`` may be missing or None (all
        defaults).
    section : str
    options : mapping of str to Option

    Returns
    -------
    dict
        Every declared option, given values over defaults, each normalised by
        its check.

    Raises
    ------
    EvaluationError
        ``config[section]`` is not a mapping, has unknown keys, or a value
        fails its check (the message names ``config['<section>']['<key>']``).
    """
    raw = config.get(section)
    raw = {} if raw is None else raw
    if not isinstance(raw, Mapping):
        raise _error(f"config[{section!r}]", f"expected a mapping, got {raw!r}")
    unknown = sorted(set(raw) - set(options))
    if unknown:
        raise _error(f"config[{section!r}]", f"unknown key(s) {unknown}; known: {sorted(options)}")
    merged = {**defaults(options), **raw}
    return {k: o.check(merged[k], f"config[{section!r}][{k!r}]") for k, o in options.items()}


# ----------------------------------------------------------------- checks
def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def integer(lo: int, hi: int | None = None) -> Check:
    """An int in ``[lo, hi]`` (booleans refused)."""
    def check(v: Any, where: str) -> int:
        if not _is_int(v) or int(v) < lo:
            raise _error(where, f"expected an int >= {lo}, got {v!r}")
        if hi is not None and int(v) > hi:
            raise _error(where, f"at most {hi}, got {v!r}")
        return int(v)
    return check


def number(lo: float | None = None, *, lo_open: bool = False, finite: bool = True) -> Check:
    """A real number (not NaN; finite unless ``finite=False``), ``> lo`` or ``>= lo``."""
    def check(v: Any, where: str) -> float:
        ok = _is_number(v) and not math.isnan(v) and (math.isfinite(v) or not finite)
        if ok and lo is not None:
            ok = v > lo if lo_open else v >= lo
        if not ok:
            bound = "" if lo is None else f" {'>' if lo_open else '>='} {lo:g}"
            raise _error(where, f"expected a {'finite ' if finite else ''}number{bound}, got {v!r}")
        return float(v)
    return check


def choice(values: Iterable[str]) -> Check:
    """One of ``values`` (e.g. a registry's keys)."""
    allowed = tuple(values)

    def check(v: Any, where: str) -> str:
        if not isinstance(v, str) or v not in allowed:
            raise _error(where, f"{v!r} is not one of {list(allowed)}")
        return v
    return check


def pair(lo: int = 1, *, min_product: int = 1, what: str = "[rows, cols]") -> Check:
    """Two ints ``>= lo`` whose product is ``>= min_product``, as a tuple."""
    def check(v: Any, where: str) -> tuple[int, int]:
        try:
            out = tuple(int(x) for x in v) if not isinstance(v, str) else ()
        except (TypeError, ValueError):
            out = ()
        if len(out) != 2 or min(out) < lo or out[0] * out[1] < min_product:
            more = f" with at least {min_product} cells" if min_product > 1 else ""
            raise _error(where, f"expected {what} >= {lo}{more}, got {v!r}")
        return out  # type: ignore[return-value]
    return check


def tilts(min_count: int = 1) -> Check:
    """A list of tilts in degrees: finite, wrapped into ``[0, 360)``, distinct (integer-degree keys)."""
    def check(v: Any, where: str) -> tuple[float, ...]:
        try:
            t = tuple(float(x) % 360.0 for x in v) if not isinstance(v, str) else None
        except (TypeError, ValueError):
            t = None
        if t is None:
            raise _error(where, f"expected a list of tilts in degrees, got {v!r}")
        if not t or not all(np.isfinite(t)):
            raise _error(where, f"expected finite tilts, got {v!r}")
        if len({tilt_key_deg(x) for x in t}) != len(t):
            raise _error(where, f"duplicate tilts in {v!r}")
        if len(t) < min_count:
            raise _error(where, f"need >= {min_count} tilts, got {v!r}")
        return t
    return check


def optional(check: Check) -> Check:
    """None, or a value passing ``check``."""
    def opt(v: Any, where: str) -> Any:
        return None if v is None else check(v, where)
    return opt


def boolean(v: Any, where: str) -> bool:
    """true or false."""
    if not isinstance(v, (bool, np.bool_)):
        raise _error(where, f"expected true or false, got {v!r}")
    return bool(v)


def text(v: Any, where: str) -> str:
    """A non-empty string."""
    if not isinstance(v, str) or not v:
        raise _error(where, f"expected a non-empty string, got {v!r}")
    return v


def names(v: Any, where: str) -> tuple[str, ...]:
    """A list of strings (e.g. texture ids)."""
    if isinstance(v, str) or not isinstance(v, (list, tuple)) or not all(isinstance(x, str) for x in v):
        raise _error(where, f"expected a list of strings, got {v!r}")
    return tuple(v)


def registered(reg: Any) -> Check:
    """A non-empty list of names registered in ``reg`` (a :class:`pbrtex.registry.Registry`), as a tuple."""
    def check(v: Any, where: str) -> tuple[str, ...]:
        got = names(v, where)
        if not got:
            raise _error(where, f"expected at least one {reg.kind}")
        bad = [n for n in got if n not in reg]
        if bad:
            raise _error(where, f"unknown {reg.kind}{'s' if len(bad) > 1 else ''} {', '.join(map(repr, bad))}; "
                                f"registered: {', '.join(reg.names()) or 'none'}")
        return got
    return check


def registered_one(reg: Any) -> Check:
    """One name registered in ``reg`` (a :class:`pbrtex.registry.Registry`)."""
    def check(v: Any, where: str) -> str:
        if not isinstance(v, str) or v not in reg:
            raise _error(where, f"{v!r} is not a registered {reg.kind}; registered: {', '.join(reg.names()) or 'none'}")
        return v
    return check


def checked_by(func: Callable[[Any], Any], what: str = "") -> Check:
    """A check that calls ``func(value)``; its ValueError / TypeError becomes the message."""
    def check(v: Any, where: str) -> Any:
        try:
            return func(v)
        except (TypeError, ValueError) as exc:
            raise _error(where, f"{what}{exc}") from None
    return check
