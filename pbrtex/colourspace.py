"""Transfer functions between linear values and encoded (display) values: the one place.

pbrtex works on linear radiance (docs/DESIGN.md §1); encoded values exist only where a
camera or a file format has them: the sensor model's quantisation
(:mod:`pbrtex.sensor`), the grey levels of the co-occurrence features
(:func:`pbrtex.features.to_levels`), the integer codes of imported and
exported images (:mod:`pbrtex.importer`) and the display images of the
evaluation's figures (:func:`pbrtex.evaluation.figures.display_image`).  They
all use :func:`encode`, :func:`decode` and the one parser of a gamma setting,
:func:`parse_gamma`; no other module evaluates the sRGB curve (tests write it
out themselves, as an independent oracle).

A gamma setting is

``"srgb"``
    the IEC 61966-2-1 sRGB curve, evaluated by colour-science
    (:func:`colour.models.eotf_inverse_sRGB` to encode,
    :func:`colour.models.eotf_sRGB` to decode);
``"linear"``
    the identity;
a number ``γ > 0``
    a pure power law: ``V = linear ** (1/γ)``, ``linear = V ** γ``
    (``γ = 1`` is ``"linear"``).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CURVES", "parse_gamma", "encode", "decode"]

#: The named transfer curves (besides a numeric gamma).
CURVES: tuple[str, ...] = ("srgb", "linear")


def parse_gamma(gamma: Any, name: str = "gamma") -> str | float:
    """Normalise a gamma setting.

    Parameters
    ----------
    gamma : str or float
        ``"srgb"`` or ``"linear"`` (case-insensitive, surrounding blanks
        ignored), or a finite number ``γ > 0`` (a float, an int or a numeric
        string).  Booleans are refused.
    name : str
        Names the setting in error messages.

    Returns
    -------
    str or float
        ``"srgb"``, ``"linear"`` (also for ``γ = 1``) or the float ``γ``.

    Raises
    ------
    ValueError
        ``"<name>: expected 'srgb', 'linear' or a number > 0, got ..."``.

    Examples
    --------
    >>> parse_gamma(" sRGB "), parse_gamma("1"), parse_gamma(2.2)
    ('srgb', 'linear', 2.2)
    """
    if isinstance(gamma, str):
        g = gamma.strip().lower()
        if g in CURVES:
            return g
        try:
            value = float(g)
        except ValueError:
            raise ValueError(f"{name}: expected 'srgb', 'linear' or a number > 0, got {gamma!r}") from None
    elif isinstance(gamma, (bool, np.bool_)) or not isinstance(gamma, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}: expected 'srgb', 'linear' or a number > 0, got {gamma!r}")
    else:
        value = float(gamma)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}: expected 'srgb', 'linear' or a number > 0 (finite), got {gamma!r}")
    return "linear" if value == 1.0 else value


def encode(linear: ArrayLike, gamma: str | float) -> NDArray[np.float64]:
    """Linear values in ``[0, 1]`` → encoded values in ``[0, 1]``.

    Parameters
    ----------
    linear : array_like
        Linear values, expected in ``[0, 1]`` (not clipped here).
    gamma : str or float
        A setting accepted by :func:`parse_gamma`.

    Returns
    -------
    ndarray of float64, same shape

    Examples
    --------
    >>> encode([0.0, 0.18, 1.0], "srgb").round(6).tolist()
    [0.0, 0.461356, 1.0]
    >>> encode([0.25], 2.0).tolist()
    [0.5]
    """
    return _curve(linear, gamma, "eotf_inverse_sRGB", lambda g: 1.0 / g)


def decode(encoded: ArrayLike, gamma: str | float) -> NDArray[np.float64]:
    """Encoded values in ``[0, 1]`` → linear values in ``[0, 1]`` (inverse of :func:`encode`).

    Examples
    --------
    >>> decode([0.0, 0.461356129500442, 1.0], "srgb").round(6).tolist()
    [0.0, 0.18, 1.0]
    >>> decode([0.5], 2.0).tolist()
    [0.25]
    """
    return _curve(encoded, gamma, "eotf_sRGB", lambda g: g)


def _curve(values: ArrayLike, gamma: str | float, srgb: str,
           exponent: Callable[[float], float]) -> NDArray[np.float64]:
    """``values`` through the identity, colour-science's sRGB function ``srgb`` or ``v ** exponent(γ)``."""
    g = parse_gamma(gamma)
    v = np.asarray(values, np.float64)
    if g == "linear":
        return v
    if g == "srgb":
        import colour  # lazy: importing colour-science takes about a second

        return np.asarray(getattr(colour.models, srgb)(v), np.float64)
    return np.power(v, exponent(float(g)))
