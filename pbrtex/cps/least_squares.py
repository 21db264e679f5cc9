"""Least-squares photometric stereo [Woodham 1980] (docs/DESIGN.md §4), the ``least_squares`` entry
of :data:`pbrtex.registry.CPS_METHODS`.

Every image at every pixel; no rejection.  Any K ≥ 3 lights of rank 3.  ``b_c = S⁺ I_c`` and the
normal, albedo and gradient of :func:`pbrtex.cps.core.make_result`; the residual is
``‖g − S S⁺ g‖₂ / Σ g`` (for K = 4 ``|Σ_k w_k g_k| / Σ_k g_k``; 0 for K = 3).

Reference: R. J. Woodham, "Photometric method for determining surface orientation from multiple
images", *Optical Engineering* 19(1):139–144, 1980, doi:10.1117/12.7972479.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..registry import register_cps
from .core import CPSResult, lstsq_b, make_result, relative_residual

__all__ = ["solve_least_squares"]


def solve_least_squares(I: NDArray[np.float64], S: NDArray[np.float64]) -> CPSResult:
    """Least squares on every image.

    Parameters
    ----------
    I : ndarray, shape (K, H, W, 3)
        Linear RGB images (checked by :func:`pbrtex.cps.solve`).
    S : ndarray, shape (K, 3)
        Unit light vectors, rank 3 (ValueError otherwise).

    Returns
    -------
    CPSResult
        Code 0 where physical, 60 (implausible) elsewhere.
    """
    if np.linalg.matrix_rank(S, tol=1e-8) < 3:
        raise ValueError("lights: the light vectors are coplanar (rank < 3); photometric stereo is undetermined")
    b = lstsq_b(np.linalg.pinv(S), I)
    shape = I.shape[1:3]
    reason = np.zeros(shape, np.int16)
    image = np.full(shape, -1, np.int16)
    return make_result(b, reason, image, relative_residual(I.mean(axis=-1), S), S, "least_squares")


register_cps("least_squares", solve_least_squares, options=(), min_lights=3,
             description="least squares on every image, no rejection (Woodham 1980); any K >= 3")
