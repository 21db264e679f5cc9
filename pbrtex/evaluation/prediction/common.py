"""Helpers shared by the prediction experiments (:mod:`pbrtex.evaluation.prediction`): image errors
in L*u*v*, the textures loop that leaves failing textures out, figure tilts, lit-fraction maps."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ... import io, metrics
from ...conventions import elevation_key_deg, light_vector, tilt_key_deg
from ..context import Context

__all__ = ["to_luv", "error_row", "lit_fraction", "pairs_for", "figure_tilt", "over_textures", "has_image",
           "light_from_angles"]


def to_luv(ctx: Context, image: np.ndarray) -> np.ndarray:
    """L*u*v* of a linear RGB image ``(H, W, 3)`` with the run's white radiance (:func:`pbrtex.metrics.luv_image`)."""
    return metrics.luv_image(image, ctx.white_radiance)


def error_row(a_luv: np.ndarray, b_luv: np.ndarray) -> dict[str, float]:
    """Image error (:func:`pbrtex.metrics.image_error`) of two images given in L*u*v* (:func:`to_luv`):
    the columns ``mse``, ``mean_delta_e``, ``n_pixels`` of a long-form row."""
    e = metrics.luv_error(a_luv, b_luv)
    return {"mse": e.mse, "mean_delta_e": e.mean, "n_pixels": e.n}



def lit_fraction(ctx: Context, texture: str, d: str, elevation_deg: float, tilt_deg: float) -> np.ndarray | None:
    """True lit fraction of each pixel for a light, or None if the dataset has no such map."""
    try:
        return np.asarray(ctx.dataset.truth(texture, d, "lit", tilt_deg=tilt_deg, elevation_deg=elevation_deg),
                          np.float64)
    except ValueError:
        return None



def pairs_for(ctx: Context, textures: list[str], near_far: list[tuple[str, str]]) -> list[tuple[str, str, str]]:
    """Every ``(texture, near, far)`` of ``textures`` and the distance pairs ``near_far``."""
    return [(t, n, f) for t in textures for n, f in near_far]


def figure_tilt(ctx: Context, texture: str, d: str) -> tuple[float, float]:
    """``(elevation_deg, tilt_deg)`` of the light a per-texture figure shows (``config["figure_tilt_deg"]``,
    else the first reference tilt, else the first test tilt)."""
    want = ctx.config.get("figure_tilt_deg")
    tests = ctx.images(texture, d, "test")
    if want is not None:
        for e, t in tests:
            if tilt_key_deg(t) == tilt_key_deg(want):
                return e, t
    refs = ctx.images(texture, d, "reference")
    if want is None and refs:
        return refs[0]
    if want is not None:
        return (tests[0][0] if tests else refs[0][0]), float(want)
    return tests[0]



def over_textures(ctx: Context, eid: str, textures: list[str], desc: str,
                   fn: Callable[[str], Any]) -> tuple[list[str], list[Any], list[str]]:
    """``fn(t)`` for each texture with progress; a texture whose data make a stage
    fail (ValueError, e.g. too few reconstructed pixels to register, or an
    unreadable file) is left out with a message instead of ending the run."""
    done, values, skipped = [], [], []
    for t in ctx.progress(textures, desc=desc, total=len(textures)):
        try:
            values.append(fn(t))
        except (ValueError, io.PbrtexIOError) as exc:
            msg = f"{eid}: texture {t} left out: {str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__}"
            ctx.log(msg)
            skipped.append(msg)
            continue
        done.append(t)
    return done, values, skipped


def has_image(ctx: Context, t: str, d: str, e: float, tilt: float) -> bool:
    """Whether the dataset has an image of ``t`` at ``d`` lit from ``(e, tilt)`` (any role)."""
    return any(tilt_key_deg(x[1]) == tilt_key_deg(tilt) and elevation_key_deg(x[0]) == elevation_key_deg(e)
               for x in ctx.dataset.images(t, d))


def light_from_angles(e: float, tilt: float) -> np.ndarray:
    """The unit light vector of elevation ``e`` and tilt ``tilt`` (degrees)."""
    return light_vector(np.radians(tilt), np.radians(e))
