"""Catalogue colours: ``[r, g, b]`` linear reflectances or X-Rite ColorChecker patch names.

Patch names (``"orange"``, ``"neutral 8 (.23 D)"``, …) are converted from
colour-science's xyY data to linear sRGB (Bradford adaptation to D65).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["resolve_colour", "resolve_colours"]


@lru_cache(maxsize=1)
def _colorchecker_linear_srgb() -> dict[str, tuple[float, float, float]]:
    """ColorChecker 24 patches (after Nov. 2014) as linear sRGB, clipped to [0, 1]."""
    import colour  # lazy: importing colour-science takes about a second

    cc = colour.CCS_COLOURCHECKERS["ColorChecker24 - After November 2014"]
    names = list(cc.data.keys())
    xyy = np.array([cc.data[k] for k in names])
    rgb = colour.XYZ_to_RGB(colour.xyY_to_XYZ(xyy), "sRGB", illuminant=cc.illuminant,
                            chromatic_adaptation_transform="Bradford", apply_cctf_encoding=False)
    rgb = np.clip(rgb, 0.0, 1.0)
    return {k: tuple(float(v) for v in rgb[i]) for i, k in enumerate(names)}


def resolve_colour(value: Any, where: str = "colour") -> NDArray[np.float64]:
    """A catalogue colour as a linear-RGB array of shape ``(3,)`` in ``[0, 1]``.

    Parameters
    ----------
    value : list of 3 floats, or str
        ``[r, g, b]`` linear reflectances in ``[0, 1]``, or a ColorChecker patch
        name (case-insensitive, e.g. ``"orange yellow"``), optionally scaled as
        ``"orange yellow*0.8"``.
    where : str
        Name used in error messages.
    """
    if isinstance(value, str):
        name, _, factor = value.partition("*")
        table = _colorchecker_linear_srgb()
        lut = {k.lower(): v for k, v in table.items()}
        key = name.strip().lower()
        if key not in lut:
            raise ValueError(f"{where}: unknown ColorChecker patch {name.strip()!r}; valid: {sorted(table)}")
        try:
            f = float(factor) if factor else 1.0
        except ValueError:
            raise ValueError(f"{where}: bad scale factor {factor!r} in {value!r}") from None
        rgb = np.asarray(lut[key]) * f
    else:
        try:
            rgb = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: expected [r, g, b] or a ColorChecker name, got {value!r}") from None
        if rgb.shape != (3,):
            raise ValueError(f"{where}: expected 3 components, got {value!r}")
    if not np.all(np.isfinite(rgb)) or rgb.min() < 0 or rgb.max() > 1:
        raise ValueError(f"{where}: linear RGB components must be in [0, 1], got {value!r}")
    return rgb


def resolve_colours(values: Any, where: str) -> NDArray[np.float64]:
    """A non-empty list of catalogue colours as linear RGB, shape ``(K, 3)`` in ``[0, 1]``.

    Each item as :func:`resolve_colour`; ``where`` names the list in error messages (items as ``where[i]``).
    """
    if not isinstance(values, (list, tuple)) or not values:
        raise ValueError(f"{where}: expected a non-empty list of colours, got {values!r}")
    return np.stack([resolve_colour(v, f"{where}[{i}]") for i, v in enumerate(values)])


