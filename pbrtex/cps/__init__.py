"""Colour photometric stereo (docs/DESIGN.md §4): :func:`solve` with any method of the registry
:data:`pbrtex.registry.CPS_METHODS`.

Image model and estimates: :mod:`pbrtex.cps.core` (``I_c = S b_c`` per channel, the normal from the
grey vector ``mean_c b_c``, the albedo as the projection of ``b_c`` on it, in image units ``ρ E/π``).

Methods (``method=``; each a module that registers itself with
:func:`pbrtex.registry.register_cps`, exactly as a plug-in does):

``"least_squares"`` (:mod:`pbrtex.cps.least_squares`)
    Every image at every pixel; no rejection.  Any K ≥ 3.
``"barsky_petrou"`` (:mod:`pbrtex.cps.barsky_petrou`)
    Exactly 4 lights, the shadow and highlight handling of [Barsky & Petrou 2003]: dark and
    saturated flags, then the consistency residual and its shadow / highlight cues.
``"robust"`` (:mod:`pbrtex.cps.robust`)
    Exactly 4 lights, as ``barsky_petrou`` with decisions that survive partial shadows, sensor
    noise (:mod:`pbrtex.cps.noise`) and highlights, and neighbourhood tests.
``"robust_k"`` (:mod:`pbrtex.cps.robust_k`)
    Any K ≥ 4: trimmed least squares leaving out the images the data show shadowed or highlighted
    (deletion residuals, a consensus start for K > 4, the 4-source cues for the last choice, a
    neighbourhood test of fits on 3 images); code 100 (:attr:`Reason.SUBSET`) where several are left out.
``"auto"``
    ``"barsky_petrou"`` for K = 4, otherwise ``"least_squares"`` (:func:`resolve_method`).

What :func:`solve` does for every method, as its :class:`pbrtex.registry.CPSMethod` entry says:
it checks the lights (:func:`validate_lights`: unit within 1e-3, normalised) and the images, the
number of lights (``min_lights``, ``max_lights``) and the options (``options``); it leaves out
the pixels outside ``mask`` (:attr:`Reason.MASKED`), computes the white level once over the
solved pixels (``needs_white``), replaces ``noise="estimate"`` by :func:`estimate_noise`
(``noise_model``), passes the known saturated pixel-images (``uses_saturation_mask``) and the
solved pixels (``needs_inside``), and solves large images in row blocks overlapping by the
method's ``halo``.

Per-pixel codes ``10 · reason + k`` (:class:`Reason`, :func:`encode_code`, :func:`decode_code`):
0 all images used, 1k dark, 2k saturated, 3k residual shadow, 4k residual highlight (k the
rejected image), 50 two or more flagged, 60 implausible, 70 masked, 80 ambiguous, 90 suspect,
100 solved from a subset without several images.

A plug-in method (a module of :mod:`pbrtex.plugins`, an entry point or ``--plugin``), then
``solve(..., method="grey_least_squares")`` or ``{"cps": {"method": "grey_least_squares"}}``::

    import numpy as np
    from pbrtex.cps.core import lstsq_b, make_result, relative_residual
    from pbrtex.registry import register_cps

    def grey_least_squares(images, lights):
        # least squares on the luminance only (every channel gets the grey albedo)
        grey = np.repeat(images.mean(axis=-1, keepdims=True), 3, axis=-1)
        b = lstsq_b(np.linalg.pinv(lights), grey)
        shape = images.shape[1:3]
        return make_result(b, np.zeros(shape, np.int16), np.full(shape, -1, np.int16),
                           relative_residual(grey[..., 0], lights), lights, "grey_least_squares")

    register_cps("grey_least_squares", grey_least_squares, min_lights=3)

References
----------
* R. J. Woodham, "Photometric method for determining surface orientation from
  multiple images", *Optical Engineering* 19(1):139–144, 1980,
  doi:10.1117/12.7972479 (photometric stereo, the least-squares method).
* S. Barsky and M. Petrou, "The 4-source photometric stereo technique for
  three-dimensional surfaces in the presence of highlights and shadows",
  *IEEE Trans. Pattern Analysis and Machine Intelligence* 25(10):1239–1252,
  2003, doi:10.1109/TPAMI.2003.1233898 (the 4-source colour method, its
  shadow and highlight cues).
* X. Lladó, *Texture recognition by surface rendering*, PhD thesis,
  Universitat de Girona, 2004, ch. 3 (photometric stereo) and ch. 4–5 (its
  use for texture prediction and recognition).
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any, Callable, Iterator, Mapping

import numpy as np
from numpy.typing import ArrayLike

from ..registry import CPS_METHODS, CPSMethod
# each module registers its method, in this order (the listing order of CPS_METHODS)
from . import least_squares  # noqa: F401, I001
from . import barsky_petrou  # noqa: F401
from . import robust  # noqa: F401
from . import robust_k  # noqa: F401
from .core import (DEFAULT_DARK, DEFAULT_MIN_SIGNAL, DEFAULT_SATURATED, RESULT_FIELDS, CPSResult, Reason,
                   check_images, dark_flags, decode_code, encode_code, null_vector, saturation_flags,
                   symmetric_gradient, validate_lights, white_level)
from .four_source import DEFAULT_COLOUR_ANGLE, DEFAULT_HIGHLIGHT_ANGLE, DEFAULT_RESIDUAL, DEFAULT_SHADOW_RANK
from .noise import estimate_noise, noise_model
from .robust import (AMBIGUOUS_CHOICES, DEFAULT_AMBIGUOUS, DEFAULT_CREVICE, DEFAULT_NOISE, DEFAULT_ROBUST_RESIDUAL,
                     DEFAULT_SIGNIFICANCE, DEFAULT_SUPPORT)

__all__ = [
    "Reason",
    "CPSResult",
    "solve",
    "encode_code",
    "decode_code",
    "null_vector",
    "symmetric_gradient",
    "validate_lights",
    "resolve_method",
    "dark_flags",
    "saturation_flags",
    "white_level",
    "noise_model",
    "estimate_noise",
    "METHODS",
    "OPTIONS",
    "DEFAULT_DARK",
    "DEFAULT_MIN_SIGNAL",
    "DEFAULT_SATURATED",
    "DEFAULT_RESIDUAL",
    "DEFAULT_HIGHLIGHT_ANGLE",
    "DEFAULT_COLOUR_ANGLE",
    "DEFAULT_SHADOW_RANK",
    "DEFAULT_ROBUST_RESIDUAL",
    "DEFAULT_NOISE",
    "DEFAULT_SIGNIFICANCE",
    "DEFAULT_SUPPORT",
    "DEFAULT_CREVICE",
    "DEFAULT_AMBIGUOUS",
    "AMBIGUOUS_CHOICES",
]

#: Pixels per block when solving large images (bounds the memory to ~1 GB).
_BLOCK_PIXELS = 1 << 16


class _EntryView(Mapping[str, Any]):
    """A read-only, live view ``name -> getattr(entry, field)`` of :data:`pbrtex.registry.CPS_METHODS`."""

    def __init__(self, field: str) -> None:
        self._field = field

    def __getitem__(self, name: str) -> Any:
        if name not in CPS_METHODS:
            raise KeyError(name)
        return getattr(CPS_METHODS.get(name), self._field)

    def __iter__(self) -> Iterator[str]:
        return iter(CPS_METHODS.names())

    def __len__(self) -> int:
        return len(CPS_METHODS)

    def __repr__(self) -> str:
        return f"{{{', '.join(f'{k!r}: {v!r}' for k, v in self.items())}}}"


#: The registered methods' functions, ``name -> solve`` (read-only view of
#: :data:`pbrtex.registry.CPS_METHODS`, plug-ins included).
METHODS: Mapping[str, Callable[..., CPSResult]] = _EntryView("solve")
#: The options each registered method takes, ``name -> tuple of str`` (read-only view).
OPTIONS: Mapping[str, tuple[str, ...]] = _EntryView("options")


def resolve_method(method: str, k: int) -> str:
    """The method :func:`solve` uses for ``method`` and ``k`` lights.

    ``"auto"`` is ``"barsky_petrou"`` for K = 4 and ``"least_squares"``
    otherwise; any other name must be registered in
    :data:`pbrtex.registry.CPS_METHODS` (ValueError listing them).
    """
    if method == "auto":
        return "barsky_petrou" if k == 4 else "least_squares"
    if not isinstance(method, str) or method not in CPS_METHODS:
        raise ValueError(f"method: unknown {method!r}; registered: {', '.join(CPS_METHODS.names())} or 'auto'")
    return method


def _default(fn: Callable[..., Any], name: str) -> Any:
    """The default of ``fn``'s parameter ``name`` (None if it has none)."""
    try:
        p = inspect.signature(fn).parameters.get(name)
    except (TypeError, ValueError):
        return None
    return None if p is None or p.default is inspect.Parameter.empty else p.default


def _check_entry(entry: CPSMethod, k: int, options: Mapping[str, Any]) -> None:
    """The number of lights and the options against what the entry says."""
    if not entry.accepts(k):
        fit = [n for n, e in CPS_METHODS.items() if e.accepts(k)]
        raise ValueError(f"lights: method {entry.name!r} needs {entry.lights_text()} lights, got {k}"
                         + (f" (methods for {k} lights: {', '.join(fit)})" if fit else ""))
    if not entry.options and options:
        raise ValueError(f"options: method {entry.name!r} takes no options, got {sorted(options)}")
    unknown = set(options) - set(entry.options)
    if unknown:
        raise ValueError(f"options: unknown {sorted(unknown)} for method {entry.name!r}; "
                         f"known: {sorted(entry.options)}")


def solve(images: ArrayLike, lights: ArrayLike, *, method: str = "auto", mask: ArrayLike | None = None,
          saturated_mask: ArrayLike | None = None, **options: Any) -> CPSResult:
    """Colour photometric stereo.

    Parameters
    ----------
    images : array_like, shape (K, H, W, 3)
        Linear RGB intensities (any real values; noise may make some slightly
        negative), image k lit by ``lights[k]``.  NaN / inf → ValueError
        (unless outside ``mask``).
    lights : array_like, shape (K, 3)
        Light vectors (surface → light) with ``L_z > 0``, unit within
        :data:`pbrtex.conventions.UNIT_TOLERANCE` (normalised, :func:`validate_lights`);
        K as the method takes (≥ 3 for the built-ins), rank 3.
    method : str
        A name registered in :data:`pbrtex.registry.CPS_METHODS` (``"least_squares"``,
        ``"barsky_petrou"``, ``"robust"`` and any plug-in) or ``"auto"`` (default):
        ``"barsky_petrou"`` for K = 4, otherwise ``"least_squares"``.  See the module docstring.
    mask : array_like of bool, shape (H, W), optional
        Pixels to solve; the others are invalid with :attr:`Reason.MASKED`
        (their image values, NaN included, are ignored, also for the white
        level of ``min_signal``).
    saturated_mask : array_like of bool, shape (K, H, W), optional
        Pixel-images known to be saturated (e.g. recorded at full-scale
        codes on import, ``pbrtex.datasets.Dataset.saturation_mask``).
        ``barsky_petrou`` and ``robust`` flag them saturated in addition to
        their own test (any channel ``≥ saturated``: the two are OR-ed);
        ``least_squares``, which rejects nothing, ignores it (as does any
        method whose entry has ``uses_saturation_mask=False``).
    **options
        The method's options (its entry's ``options``; ValueError for others).
        ``barsky_petrou``: ``dark`` (default :data:`DEFAULT_DARK`),
        ``min_signal`` (:data:`DEFAULT_MIN_SIGNAL`), ``saturated``
        (:data:`DEFAULT_SATURATED`), ``residual`` (:data:`DEFAULT_RESIDUAL`),
        ``highlight_angle`` (radians, :data:`DEFAULT_HIGHLIGHT_ANGLE`),
        ``light_colour`` (RGB, default white), ``colour_angle`` (radians,
        :data:`DEFAULT_COLOUR_ANGLE`), ``shadow_rank`` (``"facing"`` or
        ``"deficit"``, :data:`DEFAULT_SHADOW_RANK`).  ``robust``: the same
        (``residual`` is its floor, default :data:`DEFAULT_ROBUST_RESIDUAL`)
        and ``residual_max`` (:data:`DEFAULT_RESIDUAL`), ``noise`` (None,
        ``(a, b)`` or ``"estimate"``, :data:`DEFAULT_NOISE`), ``significance``
        (:data:`DEFAULT_SIGNIFICANCE`), ``support`` (pixels,
        :data:`DEFAULT_SUPPORT`), ``crevice`` (:data:`DEFAULT_CREVICE`, 0
        disables), ``ambiguous`` (:data:`AMBIGUOUS_CHOICES`,
        :data:`DEFAULT_AMBIGUOUS`).  ``robust_k``: ``dark``, ``min_signal``,
        ``saturated``, ``residual`` (its floor relative to the grey albedo,
        :data:`pbrtex.cps.robust_k.DEFAULT_K_RESIDUAL`), ``noise``,
        ``significance``, ``support``, ``deep``, ``highlight_angle``.

    Returns
    -------
    CPSResult

    References
    ----------
    Woodham (1980) for least squares, Barsky & Petrou (2003) for the
    4-source method (full references in the module docstring).

    Examples
    --------
    Four images of one tilted facet (``p = 0.2``, ``q = −0.1``, grey albedo
    0.5 in image units) under the symmetric rig:

    >>> import numpy as np
    >>> from pbrtex import cps
    >>> from pbrtex.conventions import light_vector, normal_from_gradient
    >>> lights = light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    >>> n = normal_from_gradient(np.full((2, 2), 0.2), np.full((2, 2), -0.1))
    >>> images = np.stack([np.repeat(0.5 * (n @ L)[..., None], 3, axis=-1) for L in lights])
    >>> res = cps.solve(images, lights)
    >>> res.method, bool(res.valid.all())
    ('barsky_petrou', True)
    >>> np.round([res.p[0, 0], res.q[0, 0], res.albedo[0, 0, 0]], 6).tolist()
    [0.2, -0.1, 0.5]
    """
    S = validate_lights(lights, "lights", min_count=1)
    m = None
    if mask is not None:
        m = np.asarray(mask)
        if m.dtype != bool:
            raise ValueError(f"mask: expected a boolean array, got dtype {m.dtype}")
        if m.shape != np.shape(images)[1:3]:
            raise ValueError(f"mask: expected shape {np.shape(images)[1:3]} (H, W), got {m.shape}")
    I = check_images(images, S.shape[0], m)
    sm = None
    if saturated_mask is not None:
        sm = np.asarray(saturated_mask)
        if sm.dtype != bool:
            raise ValueError(f"saturated_mask: expected a boolean array, got dtype {sm.dtype}")
        if sm.shape != I.shape[:3]:
            raise ValueError(f"saturated_mask: expected shape {I.shape[:3]} (K, H, W), got {sm.shape}")
    method = resolve_method(method, S.shape[0])
    entry = CPS_METHODS.get(method)
    _check_entry(entry, S.shape[0], options)
    halo = entry.halo_for(options)
    options = dict(options)
    inside = np.ones(I.shape[1:3], bool) if m is None else m
    if entry.needs_white:
        # the white level is global (over the solved pixels), also when solving in blocks
        options["white"] = white_level(I, m)
    if entry.noise_model:
        noise = options.get("noise", _default(entry.solve, "noise"))
        if isinstance(noise, str):
            if noise != "estimate":
                raise ValueError(f"noise: expected None, 'estimate' or two numbers (a, b), got {noise!r}")
            flags = {k: options[k] for k in ("dark", "min_signal", "saturated") if k in options}
            options["noise"] = estimate_noise(I, S, m, saturated_mask=sm, **flags)
    H = I.shape[1]
    rows = max(1, _BLOCK_PIXELS // max(I.shape[2], 1))

    def block(r0: int, r1: int) -> CPSResult:
        lo, hi = max(0, r0 - halo), min(H, r1 + halo)
        extra: dict[str, Any] = {"inside": inside[lo:hi]} if entry.needs_inside else {}
        if sm is not None and entry.uses_saturation_mask:
            extra["saturated_mask"] = sm[:, lo:hi]
        part = entry.solve(I[:, lo:hi], S, **options, **extra)
        if not isinstance(part, CPSResult) or part.valid.shape != (hi - lo, I.shape[2]):
            got = part.valid.shape if isinstance(part, CPSResult) else type(part).__name__
            raise ValueError(f"method {method!r}: expected a CPSResult of shape {(hi - lo, I.shape[2])}, got {got}")
        if part.method != method:
            part = dataclasses.replace(part, method=method)
        if (lo, hi) == (r0, r1):
            return part
        cut = {f: getattr(part, f)[r0 - lo:r1 - lo] for f in RESULT_FIELDS}
        return CPSResult(**cut, lights=S.copy(), method=method)

    if H <= rows:
        res = block(0, H)
    else:  # large images: solve in row blocks (bounded memory)
        parts = [block(r0, min(H, r0 + rows)) for r0 in range(0, H, rows)]
        cat = {f: np.concatenate([getattr(r, f) for r in parts], axis=0) for f in RESULT_FIELDS}
        res = CPSResult(**cat, lights=S.copy(), method=method)
    if m is None or m.all():
        return res
    out = {f: getattr(res, f).copy() for f in RESULT_FIELDS}
    for f in ("albedo", "normal", "p", "q", "residual"):
        out[f][~m] = np.nan
    out["valid"][~m] = False
    out["code"][~m] = encode_code(Reason.MASKED)
    return CPSResult(**out, lights=S.copy(), method=method)
