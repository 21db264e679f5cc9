"""Feature family ``gabor``: mean Gabor energy of a filter bank, scales × orientations.

Filters (one per frequency ``f`` in cycles per pixel and world-frame orientation ``θ``,
counter-clockwise from +x with y up, docs/DESIGN.md §1): at the pixel offset ``(Δrow, Δcol)``,
with ``x = Δcol``, ``y = −Δrow``,

    g(x, y) = e(x, y) · (exp(2πi f (x cos θ + y sin θ)) − S),
    e = exp(−(x² + y²) / (2σ²)) / Σ exp(…),   σ = √(ln 2 / 2) / (π f) · (2^b + 1) / (2^b − 1),

an isotropic Gaussian envelope of half-amplitude bandwidth ``b`` octaves (Daugman 1985; the
relation scikit-image's ``gabor_kernel`` uses), sampled on the square ``|Δrow|, |Δcol| <=
ceil(n_stds σ)`` for every orientation alike, normalised to sum 1, and ``S`` the envelope's
response to the carrier, subtracted so that the filter has no DC response (a constant image
gives zero energy).  A grating ``A sin(2π f (x cos θ + y sin θ))`` at a filter's frequency and
orientation gives it a response magnitude ≈ ``A / 2``.  (scikit-image's kernel is not used: its
square depends on θ — the 45° kernels are cut at 2.1σ, the 0° ones at 3σ — and it keeps a DC
response.)

Energy (Manjunath & Ma 1996's mean of the magnitude): the mean over the *counted* pixels of the
magnitude ``|Σ g(o) I(p + o)|``; a pixel is counted only if the filter's whole square around it
lies inside the image and is valid (no normalised convolution: a counted response is exactly
the filter's, and invalid pixels never enter one).  So a frequency needs sub-images of at least
``2 ceil(n_stds σ) + 1`` pixels (n_stds = 3, b = 1: 69 px at f = 0.05, 35 at 0.1, 19 at 0.2,
11 at 0.4); with no counted pixel its features are NaN (the recognition then drops them).
Orientations θ and θ + 180° give the same energy.

Features ``f{f}_a{θ}`` in frequency-major order, e.g. ``"f0.05_a0"``, ``"f0.05_a45"``, …,
``"f0.4_a135"``.

References
----------
* J. G. Daugman, "Uncertainty relation for resolution in space, spatial frequency, and
  orientation optimized by two-dimensional visual cortical filters", *J. Opt. Soc. Am. A*
  2(7):1160–1169, 1985, doi:10.1364/JOSAA.2.001160.
* B. S. Manjunath and W. Y. Ma, "Texture features for browsing and retrieval of image data",
  *IEEE Trans. Pattern Analysis and Machine Intelligence* 18(8):837–842, 1996,
  doi:10.1109/34.531803.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import features
from ..registry import register_features

__all__ = ["sigma", "kernel", "gabor_features"]


def sigma(frequency: float, bandwidth: float = 1.0) -> float:
    """Envelope standard deviation (px) of the filter at ``frequency`` (cycles/px), ``bandwidth``
    octaves."""
    return float(np.sqrt(np.log(2) / 2) / (np.pi * frequency) * (2**bandwidth + 1) / (2**bandwidth - 1))


@lru_cache(maxsize=256)
def _kernel(frequency: float, angle_deg: float, bandwidth: float, n_stds: float) -> NDArray[np.complex128]:
    s = sigma(frequency, bandwidth)
    half = int(np.ceil(n_stds * s))
    drow, dcol = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float64)
    x, y = dcol, -drow
    env = np.exp(-(x**2 + y**2) / (2 * s**2))
    env /= env.sum()
    t = np.radians(angle_deg)
    carrier = np.exp(2j * np.pi * frequency * (x * np.cos(t) + y * np.sin(t)))
    g = env * (carrier - np.sum(env * carrier))
    g.setflags(write=False)
    return g


def kernel(frequency: float, angle_deg: float, bandwidth: float = 1.0, n_stds: float = 3.0) -> NDArray[np.complex128]:
    """The filter (module docstring), shape ``(2 k + 1, 2 k + 1)``, ``k = ceil(n_stds σ)``; row
    index ``k + Δrow``, column ``k + Δcol``.  Read-only."""
    return _kernel(float(frequency), float(angle_deg), float(bandwidth), float(n_stds))


def _settings(frequencies: Sequence[float], angles_deg: Sequence[float], bandwidth: float,
              n_stds: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
    f = np.atleast_1d(np.asarray(frequencies, dtype=np.float64))
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0) or np.any(f > 0.5):
        raise ValueError(f"frequencies: expected cycles per pixel in (0, 0.5], got {frequencies!r}")
    a = np.atleast_1d(np.asarray(angles_deg, dtype=np.float64))
    if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
        raise ValueError(f"angles_deg: expected a non-empty sequence of finite angles, got {angles_deg!r}")
    for name, v in (("frequencies", f), ("angles_deg", a)):
        if len(set(v.tolist())) < v.size:
            raise ValueError(f"{name}: repeated value in {v.tolist()}")
    if not (np.isfinite(bandwidth) and bandwidth > 0):
        raise ValueError(f"bandwidth: expected octaves > 0, got {bandwidth!r}")
    if not (np.isfinite(n_stds) and n_stds > 0):
        raise ValueError(f"n_stds: expected > 0, got {n_stds!r}")
    return tuple(f.tolist()), tuple(a.tolist())


def _box_all(ok: NDArray[np.bool_], k: int) -> NDArray[np.bool_]:
    """``(h − 2k, w − 2k)``: whether each ``(2k + 1)²`` window of ``ok`` is all True."""
    bad = np.pad((~ok).astype(np.int64), ((1, 0), (1, 0))).cumsum(0).cumsum(1)
    n = 2 * k + 1
    return (bad[n:, n:] - bad[:-n, n:] - bad[n:, :-n] + bad[:-n, :-n]) == 0


def gabor_features(image: ArrayLike, valid: ArrayLike | None, *,
                   frequencies: Sequence[float] = (0.05, 0.1, 0.2, 0.4),
                   angles_deg: Sequence[float] = (0, 45, 90, 135), bandwidth: float = 1.0,
                   n_stds: float = 3.0) -> dict[str, float]:
    """Mean Gabor energies of a grey image over its fully valid filter windows (family ``gabor``).

    Parameters
    ----------
    image : array_like of float, shape ``(h, w)``
        Grey values (e.g. in ``[0, 1]``) on the valid pixels.
    valid : array_like of bool, shape ``(h, w)``, or None
        Valid pixels (``None``: the finite ones); non-finite pixels are invalid.
    frequencies : sequence of float
        Cycles per pixel, in ``(0, 0.5]``.
    angles_deg : sequence of float
        World-frame orientations of the carrier's wave vector (degrees).
    bandwidth : float
        Half-amplitude frequency bandwidth in octaves (> 0).
    n_stds : float
        Half-width of the filter square in envelope standard deviations (> 0).

    Returns
    -------
    dict of str to float
        ``"f{f:g}_a{θ:g}"`` → mean response magnitude (≥ 0, grey units), frequency-major; NaN
        for a frequency whose window fits around no counted pixel.
    """
    from scipy.signal import fftconvolve  # here: plug-in discovery imports this module

    freqs, angles = _settings(frequencies, angles_deg, bandwidth, n_stds)
    img, ok = features.family_input(image, valid)
    x = np.where(ok, img, 0.0)
    out: dict[str, float] = {}
    for f in freqs:
        names = [f"f{f:g}_a{a:g}" for a in angles]
        kernels = np.stack([kernel(f, a, bandwidth, n_stds) for a in angles])
        k = kernels.shape[1] // 2
        if min(img.shape) < 2 * k + 1:
            out.update(dict.fromkeys(names, float("nan")))
            continue
        use = _box_all(ok, k)
        n = int(use.sum())
        if n == 0:
            out.update(dict.fromkeys(names, float("nan")))
            continue
        # a convolution: g(−o) = conj g(o), so its magnitude is that of Σ g(o) I(p + o)
        resp = np.abs(fftconvolve(x[None], kernels, mode="valid", axes=(1, 2)))
        out.update(zip(names, (resp[:, use].sum(axis=1) / n).tolist()))
    return out


def _check(options: Mapping[str, Any]) -> None:
    _settings(options["frequencies"], options["angles_deg"], options["bandwidth"], options["n_stds"])


register_features("gabor", gabor_features,
                  options={"frequencies": [0.05, 0.1, 0.2, 0.4], "angles_deg": [0, 45, 90, 135], "bandwidth": 1.0,
                           "n_stds": 3.0},
                  check=_check,
                  description="mean Gabor energy, 4 frequencies x 4 orientations, 1-octave filters "
                              "over fully valid windows (Manjunath & Ma 1996)")
