"""Prediction method ``shadowfit``: the rendered prediction ("renAB") of the shadow-consistent surface.

As the registered rendered prediction, the surface recovered from the near CPS result is built as
a Mitsuba mesh and rendered with the far camera (:func:`pbrtex.predict.rendered_predictor`), but
its heights are :func:`pbrtex.shadowfit.shadow_consistent_surface`'s: the plain integration
corrected so that the surface casts the shadows the near photometric set shows.  A prediction
method receives only the CPS result, so the observed shadows are those its codes record (an
image left out as dark or as a residual shadow where the pixel's shading does not explain it,
:func:`pbrtex.shadowfit.observed_shadows` without images).  The shading is unchanged: the mesh's
facets keep the CPS gradient and sub-facet normals (what reproduces the near images), only the
heights through which they pass — and so the cast shadows and the parallax — change.

Rows ``tB vs shadowfitAB`` etc. in the evaluation's tables (the prediction registry).  The same
surface is also the surface recovery ``shadowfit`` of the rendered prediction itself
(``{"render_prediction": {"height_method": "shadowfit"}}``, :data:`pbrtex.registry.SURFACE_METHODS`):
then ``ren``'s rows, its rendered recognition references and its cache entries are the
shadow-consistent surface's, rendered in the run's render jobs.
Measured: ``experiments/shadow_surface.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import predict, render, shadowfit
from ..registry import register_prediction, register_surface

__all__ = ["predict_shadowfit", "near_view", "recover_shadowfit"]

#: The last predictor built (result, ratio, near view, options) -> RenderedPredictor: the evaluation
#: asks for every light of one (texture, near, far) in turn, and a fit plus a scene load take seconds.
_LAST: dict[str, Any] = {}


def near_view(view: render.View, ratio: float, shape: tuple[int, int]) -> render.View:
    """The near camera of a CPS result of ``shape`` pixels given ``view``.

    ``view`` is either that near camera itself (its ``image_size`` is ``shape``) or the far
    camera's window on the frame, :func:`pbrtex.predict.frame_view` of the near camera at
    ``ratio`` (what the evaluation passes); the latter is inverted, and ValueError if
    :func:`~pbrtex.predict.frame_view` of the result does not give ``view`` back.
    """
    if not isinstance(view, render.View):
        raise ValueError("view: the shadowfit prediction needs the camera geometry (a pbrtex View with a pixel "
                         f"footprint in world units), got {type(view).__name__}")
    h, w = int(shape[0]), int(shape[1])
    if tuple(view.image_size) == (h, w):
        return view
    k = float(ratio)
    hf, wf = view.image_size
    f = view.footprint / k
    cx = view.centre[0] + w * f / 2 - wf * k * f / 2
    cy = view.centre[1] - h * f / 2 + hf * k * f / 2
    near = render.View((h, w), f, view.camera, view.camera_distance / k, (cx, cy))
    back = predict.frame_view(near, k)
    if (tuple(back.image_size) != tuple(view.image_size)
            or not np.allclose([back.footprint, back.camera_distance, *back.centre],
                               [view.footprint, view.camera_distance, *view.centre], rtol=1e-9, atol=1e-12)):
        raise ValueError(f"view: {view} is neither the near camera of a {h}x{w} result nor its frame at ratio {k:g}")
    return near


def predict_shadowfit(result: Any, light: ArrayLike, ratio: float, view: Any, *, seed: int = 0,
                      **options: Any) -> NDArray[np.float64]:
    """The far image of the shadow-consistent surface for one light (the registered ``shadowfit``).

    Parameters
    ----------
    result : pbrtex.cps.CPSResult
        Near photometric stereo (its codes give the observed shadows).
    light : array_like, shape (3,)
        Unit light vector.
    ratio : float
        ``d_far / d_near >= 1``.
    view : pbrtex.render.View
        The near camera or its frame at ``ratio`` (:func:`near_view`).
    seed : int
        Monte Carlo seed of the render.
    **options
        :func:`pbrtex.predict.rendered_predictor`'s (``psf``, ``min_coverage``, ...).

    Returns
    -------
    ndarray, shape (floor(H / ratio), floor(W / ratio), 3)
        NaN where not predicted.
    """
    near = near_view(view, ratio, result.shape)
    key = (float(ratio), near, tuple(sorted((k, repr(v)) for k, v in options.items())))
    if _LAST.get("result") is not result or _LAST.get("key") != key:
        surf = recover_shadowfit(result, near.footprint)
        _LAST.clear()
        _LAST.update(result=result, key=key,
                     predictor=predict.rendered_predictor(result, ratio, near, recovered=surf, **options))
    return _LAST["predictor"].predict(light, int(seed))


register_prediction("shadowfit", predict_shadowfit,
                    description="the rendered prediction of the surface whose heights are fitted to the cast "
                                "shadows the CPS codes record (pbrtex.shadowfit)",
                    options=("psf", "min_coverage"), cps_shape=True, figures=False,
                    default=False)  # a second rendered prediction per texture: evaluated when named


def recover_shadowfit(result: Any, footprint: float) -> Any:
    """The surface recovery ``shadowfit`` (:data:`pbrtex.registry.SURFACE_METHODS`): the
    :class:`pbrtex.surface.RecoveredSurface` of :func:`pbrtex.shadowfit.shadow_consistent_surface` from
    the CPS codes' shadows (``result.lights``, the photometric lights), heights in world units."""
    return shadowfit.shadow_consistent_surface(None, result.lights, result, footprint)


register_surface("shadowfit", recover_shadowfit,
                 description="the plain Poisson integration corrected so that the surface casts the shadows the "
                             "CPS codes record (pbrtex.shadowfit)",
                 code=("pbrtex.shadowfit", "pbrtex.surface", "pbrtex.plugins.prediction_shadowfit"))
