"""Polar height generators: reliefs that a 180° turn changes (project issue 21, T30–T32).

With the camera looking straight down, the image of a surface under light tilt τ + 180° is the
image of the surface turned by 180° under τ, turned back.  On a surface population that a 180°
turn leaves statistically unchanged — every isotropic relief, skewed or not, and ordinary ridges —
no image statistic that a 180° turn leaves unchanged (the GLCM features) tells τ from τ + 180°.
The generators here break that symmetry along one
*polar direction* ``d`` (``direction_deg``, ccw from +x): the slope along ``d`` has a skewed
distribution (a gentle slope on most of the surface, a steep one on a little of it), so the
skewness of ``∂h/∂d`` is far from 0 and changes sign when the heights are turned by 180°.

* :func:`height_sawtooth` — asymmetric sawtooth ridges (wind ripples, ratchets): a gentle rise
  along ``d`` over the fraction ``rise`` of the period, a steep fall over the rest;
* :func:`height_scales` — overlapping scales or shingles: tilted plates rising along ``d``, the
  one behind lying on the one ahead, so that the surface drops at each scale's leading edge;
* :func:`height_directional_pits` — pits dug by a directional process (gouges, scoops): a
  gentle entry and a steep exit along ``d``.

Signature and conventions as :mod:`~pbrtex.textures.heights` (``gen(shape, spacing, rng,
**params) -> HeightField``; lengths in world units, angles in degrees; periodic over the tile;
the heights' overall scale is set afterwards by the catalogue's ``aasr``, so only shapes
matter).  Importing this module registers the generators in :data:`HEIGHT_GENERATORS` (names
``sawtooth``, ``scales``, ``directional_pits``) as :mod:`~pbrtex.textures.files` registers its
own; ``scales`` and ``directional_pits`` report object ids (the ``"objects"`` albedo).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .heights import (HEIGHT_GENERATORS, OBJECT_GENERATORS, HeightField, bandlimited_noise,
                      gaussian_blur_periodic, object_count, ridge_phase, stamp_ellipses)

__all__ = ["height_sawtooth", "height_scales", "height_directional_pits"]


def height_sawtooth(shape, spacing, rng, *, wavelength: float, direction_deg: float = 0.0, rise: float = 0.8,
                    jitter: float = 0.0, jitter_wavelength: float | None = None, noise: float = 0.0,
                    noise_wavelength: float = 0.02) -> HeightField:
    """Asymmetric sawtooth ridges: a gentle rise along the polar direction, a steep fall.

    Within each period the height (1 at the crest, 0 in the trough) rises linearly along
    ``direction_deg`` over the fraction ``rise`` of the period and falls linearly over the rest,
    so that the slope along ``d`` is ``+1/(rise·λ)`` on the fraction ``rise`` of the surface and
    ``−1/((1 − rise)·λ)`` on the rest: without jitter and noise its skewness is
    ``(1 − 2·rise) / sqrt(rise·(1 − rise))`` (−1.5 for ``rise = 0.8``).  The ridges run across
    ``d``.

    Parameters
    ----------
    wavelength : float
        Ridge period λ, world units.  The wave vector is snapped to the nearest tile harmonic
        (as :func:`~pbrtex.textures.heights.height_ridges`): on small tiles period and
        direction shift slightly.
    direction_deg : float
        Polar direction ``d`` (ccw from +x): the heights rise slowly along ``+d``.
    rise : float
        Fraction of the period spent rising, in (0, 1); 0.5 is a symmetric triangle wave,
        above 0.5 the rise is gentler than the fall.
    jitter : float
        Standard deviation of the ridge positions, as a fraction of λ (≥ 0): a periodic,
        smooth displacement of the phase (uneven spacing and wavy crests).  Keep it below about
        0.3, where the displacement rarely folds the profile back.
    jitter_wavelength : float, optional
        Central wavelength of that displacement, world units (band ``[w/2, 2w]``); default 3λ.
    noise, noise_wavelength : float
        Additive fine noise (fraction of the ridge height, ≥ 0) and its shortest wavelength,
        world units.

    Returns
    -------
    HeightField
        Heights in ``[0, 1]`` plus the noise; no ids.

    Raises
    ------
    ValueError
        ``rise`` outside (0, 1), negative ``jitter`` or ``noise``, or a wavelength that does
        not fit the tile.
    """
    if not 0.0 < rise < 1.0:
        raise ValueError(f"sawtooth: rise must be in (0, 1), got {rise}")
    if jitter < 0 or noise < 0:
        raise ValueError(f"sawtooth: jitter and noise must be >= 0, got {jitter}, {noise}")
    jw = 3.0 * wavelength if jitter_wavelength is None else float(jitter_wavelength)
    if jw <= 0:
        raise ValueError(f"sawtooth: jitter_wavelength must be > 0, got {jitter_wavelength}")
    u = ridge_phase(shape, spacing, rng, wavelength, direction_deg, jitter * wavelength, jw, "sawtooth")
    t = np.mod(u, 1.0)
    h = np.where(t < rise, t / rise, (1.0 - t) / (1.0 - rise))
    if noise > 0:
        h = h + noise * bandlimited_noise(shape, spacing, rng, noise_wavelength, 4 * noise_wavelength, 2.0)
    return HeightField(np.asarray(h, np.float64))


def _check_axes(name: str, semi_axes: list) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in semi_axes)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: semi_axes must be [a, b], got {semi_axes!r}") from None
    if not 0 < b <= a:
        raise ValueError(f"{name}: semi_axes must satisfy 0 < b <= a, got {semi_axes}")
    return a, b


def _placed(shape: tuple[int, int], spacing: float, rng: np.random.Generator, a0: float, b0: float,
            coverage: float, size_jitter: float, direction_deg: float, spread_deg: float
            ) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Sizes ``a, b``, centres (col, row) and polar directions (radians) of elliptic objects."""
    n, m = shape
    k = object_count(coverage, m * spacing * n * spacing, np.pi * a0 * b0, rng)
    scale = np.exp(size_jitter * rng.standard_normal(k) - 0.5 * size_jitter ** 2)
    cx = rng.uniform(0.0, m, k)
    cy = rng.uniform(0.0, n, k)
    d = np.radians(direction_deg) + np.radians(spread_deg) * rng.standard_normal(k)
    return a0 * scale, b0 * scale, cx, cy, d


def _check_common(name: str, coverage: float, size_jitter: float, spread_deg: float) -> None:
    if coverage <= 0 or size_jitter < 0 or spread_deg < 0:
        raise ValueError(f"{name}: need coverage > 0, size_jitter >= 0 and spread_deg >= 0, got "
                         f"{coverage}, {size_jitter}, {spread_deg}")


def height_scales(shape, spacing, rng, *, semi_axes: list, coverage: float = 3.0, size_jitter: float = 0.15,
                  direction_deg: float = 0.0, spread_deg: float = 0.0, thickness: float = 0.3,
                  edge_blur: float = 0.0) -> HeightField:
    """Overlapping scales or shingles: plates that rise along the polar direction, the one behind on top.

    Each scale is an elliptic plate, its minor axis along its polar direction (``direction_deg``
    plus a spread), whose top rises with unit slope along that direction: ``thickness·b + b +
    (p − c)·d`` at a point ``p`` of the scale centred at ``c`` (from ``thickness·b`` at its back
    edge to ``(thickness + 2)·b`` at its leading edge).  Plates are max-combined, so of two
    overlapping scales the one further back lies on top (its top is higher there by the distance
    between them along ``d``): walking along ``+d`` the surface rises gently over a scale and
    drops at its leading edge (an arc) onto the scale ahead — fish scales, roof shingles, the
    tiles of a pine cone.  The slope along ``d`` is +1 on most of the surface and a large
    negative step on the edges: negative skewness.  The floor (at 0) shows on about
    ``exp(−coverage)`` of the tile.

    Parameters
    ----------
    semi_axes : [a, b]
        Semi-axes of a scale, world units (a ≥ b): ``a`` across ``d``, ``b`` along it.
    coverage : float
        Mean number of scales over a point (Σ scale area / tile area), > 0.
    size_jitter : float
        Relative standard deviation of the scale size (log-normal), ≥ 0.
    direction_deg, spread_deg : float
        Polar direction ``d`` (ccw from +x; the scales rise along ``+d``) and the standard
        deviation of the scales' own directions about it, degrees.
    thickness : float
        Height of a plate's back edge above the floor, as a multiple of ``b`` (≥ 0): the step at
        the edges of the scales over bare floor.
    edge_blur : float
        Standard deviation of a periodic Gaussian blur of the heights, world units (≥ 0; 0: none):
        rounds the edges, so that a drop is a steep slope a few samples wide (seen by a camera
        looking down) instead of a wall one sample wide.

    Returns
    -------
    HeightField
        Un-normalised heights (world units before the catalogue's AASR scaling) and the scale ids.
    """
    a0, b0 = _check_axes("scales", semi_axes)
    _check_common("scales", coverage, size_jitter, spread_deg)
    if thickness < 0 or edge_blur < 0:
        raise ValueError(f"scales: thickness and edge_blur must be >= 0, got {thickness}, {edge_blur}")
    a, b, cx, cy, d = _placed(shape, spacing, rng, a0, b0, coverage, size_jitter, direction_deg, spread_deg)
    cd, sd = np.cos(d), np.sin(d)

    def value(sl: slice, r2: NDArray, dx: NDArray, dy: NDArray, b: NDArray, cd: NDArray, sd: NDArray) -> NDArray:
        bb = b[sl, None, None]
        return (thickness + 1.0) * bb + dx * cd[sl, None, None] + dy * sd[sl, None, None]

    hf = stamp_ellipses(shape, spacing, a, b, cx, cy, d + np.pi / 2, value, b, cd, sd)
    if edge_blur > 0:
        return HeightField(gaussian_blur_periodic(hf.height, spacing, edge_blur), hf.ids)
    return hf


def height_directional_pits(shape, spacing, rng, *, semi_axes: list, coverage: float = 0.5,
                            size_jitter: float = 0.2, direction_deg: float = 0.0, spread_deg: float = 0.0,
                            asymmetry: float = 2.0) -> HeightField:
    """Pits with a gentle entry and a steep exit along the polar direction (gouges, scoops).

    Each pit is elliptic, its major axis along its polar direction, with the depth
    ``b · (1 − r²) · ((1 + u)/2)^k`` (``u`` the coordinate along the axis over ``a``, ``r²`` the
    normalised radius², ``k = asymmetry``): along the axis it deepens slowly from its back end
    (``u = −1``, zero slope for k ≥ 1) to its deepest point at ``u = k/(k + 2)`` and climbs back
    steeply to its front end.  ``k = 0`` is a symmetric paraboloid bowl (no polar statistic).
    Pits are sunk into a flat surface at 0 (the deepest wins where they overlap), so the slope
    along ``d`` is 0 on the flat, slightly negative on the long entries and strongly positive on
    the short exits: positive skewness.

    Parameters
    ----------
    semi_axes : [a, b]
        Semi-axes of a pit, world units (a ≥ b): ``a`` along ``d``.
    coverage : float
        Mean number of pits over a point (Σ pit area / tile area), > 0; the flat shows on about
        ``exp(−coverage)`` of the tile.
    size_jitter : float
        Relative standard deviation of the pit size (log-normal), ≥ 0.
    direction_deg, spread_deg : float
        Polar direction ``d`` (ccw from +x; the pits are entered along ``+d``) and the standard
        deviation of the pits' own directions about it, degrees.
    asymmetry : float
        The exponent ``k`` ≥ 0 (2: deepest at ``u = 0.5``, the exit a third of the entry's length).

    Returns
    -------
    HeightField
        Heights ≤ 0 (world units before the catalogue's AASR scaling) and the pit ids.
    """
    a0, b0 = _check_axes("directional_pits", semi_axes)
    _check_common("directional_pits", coverage, size_jitter, spread_deg)
    if asymmetry < 0:
        raise ValueError(f"directional_pits: asymmetry must be >= 0, got {asymmetry}")
    a, b, cx, cy, d = _placed(shape, spacing, rng, a0, b0, coverage, size_jitter, direction_deg, spread_deg)
    cd, sd = np.cos(d), np.sin(d)

    def value(sl: slice, r2: NDArray, dx: NDArray, dy: NDArray, a: NDArray, b: NDArray, cd: NDArray,
              sd: NDArray) -> NDArray:
        u = (dx * cd[sl, None, None] + dy * sd[sl, None, None]) / a[sl, None, None]
        along = np.clip(0.5 * (1.0 + u), 0.0, 1.0) ** asymmetry
        return b[sl, None, None] * np.clip(1.0 - r2, 0.0, None) * along

    hf = stamp_ellipses(shape, spacing, a, b, cx, cy, d, value, a, b, cd, sd)
    return HeightField(-hf.height, hf.ids)


HEIGHT_GENERATORS.update({"sawtooth": height_sawtooth, "scales": height_scales,
                          "directional_pits": height_directional_pits})
OBJECT_GENERATORS.update({"scales", "directional_pits"})
