"""Registration of the predictions in the far view (docs/DESIGN.md §6).

A prediction from the near distance covers the near view, the centre of the larger far view.  For
every (texture, near, far) one shift is found (:func:`registration`): the surface predicted at the
far resolution (:func:`surface_prediction`, :func:`pbrtex.predict.surface`) is correlated with the
far CPS ``p`` and ``q`` (:func:`pbrtex.register.find_shift`, flagged pixels left out), and the far
test images, far CPS maps and truth maps are cropped to the prediction
(:func:`pbrtex.register.crop`).  All predictions of one pair share the far pixel grid, hence the
one shift.  ``config["registration"] = "geometry"`` uses the offset implied by the cameras' common
axis instead, ``((H_far − H_near/k)/2, (W_far − W_near/k)/2)`` rounded.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np
import pandas as pd

from ... import cache as _cache
from ... import predict, register as _register, relight
from .. import methods, persist
from ..context import Context, register_persisted
from ..tables import Table

__all__ = ["Registration", "registration", "expected_shift", "surface_prediction", "surface_image",
           "registration_frame", "registration_table", "HOOKS"]


@dataclass(frozen=True)
class Registration:
    """Where a near-distance prediction lies in the far view.

    ``far[r + shift[0], c + shift[1]] ≈ prediction[r, c]``; ``shape`` is the
    prediction's ``(H', W')``; ``expected`` the common-axis offset (float);
    ``score`` the mean NCC of p and q (NaN for ``method="geometry"``).
    """

    shift: tuple[int, int]
    score: float
    shape: tuple[int, int]
    expected: tuple[float, float]
    method: str

    def crop(self, image: Any) -> np.ndarray:
        """The far image/map region aligned with the prediction."""
        return _register.crop(image, self.shift, self.shape)



def surface_image(surf: predict.SurfacePrediction, light: np.ndarray, options: dict[str, Any]) -> np.ndarray:
    """``predict.via_surface`` from an already computed (cached) surface prediction.

    ``predict.via_surface(result, L, k, psf=…, min_coverage=…)`` is
    ``apply_psf(relight.render(surface(result, k, min_coverage), L), psf)``; reusing the
    surface avoids recomputing it for every light (tests check the two agree).
    """
    return predict.apply_psf(relight.render(surf, light), options.get("psf"))



def surface_prediction(ctx: Context, texture: str, near: str, far: str) -> predict.SurfacePrediction:
    """:func:`pbrtex.predict.surface` of the near CPS at ratio ``d_far/d_near`` (cached)."""
    opts = {k: v for k, v in ctx.config["predict"].items() if k in ("min_coverage", "method")}
    return ctx.memo(("surface", texture, near, far),
                    lambda: predict.surface(ctx.cps(texture, near), ctx.ratio(texture, near, far), **opts))



def expected_shift(near_shape: tuple[int, int], far_shape: tuple[int, int], ratio: float) -> tuple[float, float]:
    """Offset of a prediction in the far view when both cameras share the axis."""
    return ((far_shape[0] - near_shape[0] / ratio) / 2.0, (far_shape[1] - near_shape[1] / ratio) / 2.0)



def registration(ctx: Context, texture: str, near: str, far: str) -> Registration:
    """Register the predictions from ``near`` with the far CPS result (cached; see module doc)."""
    def compute() -> Registration:
        surf = surface_prediction(ctx, texture, near, far)
        far_res = ctx.cps(texture, far)
        exp = expected_shift(ctx.cps(texture, near).shape, far_res.shape, ctx.ratio(texture, near, far))
        win = ctx.config["registration_window"]
        r0, c0 = int(round(exp[0])), int(round(exp[1]))
        if ctx.config["registration"] == "geometry":
            reg = Registration((r0, c0), float("nan"), surf.shape, exp, "geometry")
        elif win is None or r0 < 0 or c0 < 0:
            dr, dc, score = _register.find_shift(surf.p, surf.q, far_res.p, far_res.q, valid_a=surf.valid,
                                                 valid_b=far_res.valid, **ctx.config["register"])
            reg = Registration((int(dr), int(dc)), float(score), surf.shape, exp, "correlate")
        else:
            # search only within ±win of the common-axis offset: pad the template by the
            # offset (NaN, left out of the correlation) and bound the residual shift
            h, w = surf.shape
            pad = lambda a: _register.crop(a, (-r0, -c0), (h + r0, w + c0))  # noqa: E731
            opts = {**ctx.config["register"], "max_shift": int(win)}
            dr, dc, score = _register.find_shift(pad(surf.p), pad(surf.q), far_res.p, far_res.q,
                                                 valid_a=pad(surf.valid), valid_b=far_res.valid, **opts)
            reg = Registration((r0 + int(dr), c0 + int(dc)), float(score), surf.shape, exp, f"correlate±{int(win)}")
        off = max(abs(reg.shift[0] - exp[0]), abs(reg.shift[1] - exp[1]))
        if off > 1.0:
            ctx.log(f"registration {texture} {near}->{far}: shift {reg.shift} is {off:.1f} px from the "
                    f"common-axis offset ({exp[0]:.2f}, {exp[1]:.2f}); score {reg.score:.3f}")
        return reg

    return ctx.memo(("registration", texture, near, far), compute)


def _registration_key(ctx: Context, key: tuple) -> str | None:
    """Store key of a registration: the surface prediction it correlates and the far CPS (parents), the
    options ``registration``, ``registration_window`` and ``register``, this module and
    :mod:`pbrtex.register`.  A registration that logs a note (a shift far from the common axis) is not
    stored (:meth:`Context.memo`): the note is given again whenever the registration is computed (a
    later run that reads back everything computed from it gives none)."""
    _, t, n, f = key
    parents = [ctx.stage_key(("surface", t, n, f)), persist.cps_key(ctx, t, n), persist.cps_key(ctx, t, f)]
    if any(p is None for p in parents):
        return None
    config = {k: ctx.config.get(k) for k in ("registration", "registration_window", "register")}
    return _cache.stage_key("registration", inputs={}, config=config,
                            code=persist.code(__name__, "pbrtex.register", packages=("numpy", "scipy")),
                            extra={"memo": list(key), "ratio": ctx.ratio(t, n, f)}, parents=parents)


register_persisted("registration", _registration_key)



def registration_frame(ctx: Context, pairs: Iterable[tuple[str, str, str]]) -> pd.DataFrame:
    """One row per ``(texture, near, far)``: method, shift, score, common-axis offset, prediction size."""
    rows = []
    for t, n, f in pairs:
        r = registration(ctx, t, n, f)
        rows.append({"texture": t, "near": n, "far": f, "method": r.method, "drow": r.shift[0],
                     "dcol": r.shift[1], "score": r.score, "expected_drow": r.expected[0],
                     "expected_dcol": r.expected[1], "height": r.shape[0], "width": r.shape[1]})
    return pd.DataFrame(rows, columns=["texture", "near", "far", "method", "drow", "dcol", "score",
                                       "expected_drow", "expected_dcol", "height", "width"])


def registration_table(ctx: Context, pairs: Iterable[tuple[str, str, str]]) -> Table:
    """The ``registration`` table of :func:`registration_frame`."""
    return Table("registration", registration_frame(ctx, pairs),
                 caption=("Shift of each prediction in the far view: far[r + drow, c + dcol] ≈ prediction[r, c]; "
                          "score = mean masked NCC of p and q; expected = offset for cameras on a common axis."),
                 key=("texture", "near", "far"))


def _surface_image(ctx: Context, texture: str, near: str, far: str, light: np.ndarray) -> np.ndarray:
    return surface_image(surface_prediction(ctx, texture, near, far), light, ctx.config["predict"])


def _surface_shape(ctx: Context, texture: str, near: str, far: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = surface_prediction(ctx, texture, near, far)
    return s.p, s.q, s.valid


#: The registered prediction "sur" (:func:`pbrtex.predict.via_surface`) in a run: from the surface
#: prediction the registration computes anyway (cached), not once per light.
HOOKS = methods.register_hooks("sur", methods.ContextHooks(image=_surface_image, shape=_surface_shape))
