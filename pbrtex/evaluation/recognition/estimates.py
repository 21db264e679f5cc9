"""The tilt estimators of :mod:`pbrtex.tilt` beside the thesis' 1-NN tilt (project issue 21).

For every test sub-image of a classification run (Tables 6.7, 6.8) and every test patch of
appendix A (Table A.1), the estimators named in ``config["recognition"]["tilt_estimators"]``
(looked up by name in :data:`pbrtex.registry.TILT_ESTIMATORS`; at most one of each kind):

Axis (kind ``"axis"``, default ``derivative_energy_axis``)
    The light's axis (tilt modulo 180°) from the linear test sub-image alone (calibrated, NaN
    pixels invalid).  Counted right when the reference axis nearest to it (the reference tilts
    modulo 180°) is the one nearest to the true tilt's axis — the illuminant rate's tolerance
    (±45° with the 4 reference tilts 90° apart) on the half circle.
Sense (kind ``"sense"``, default ``skew_sense``)
    τ̂ (the axis estimate) or τ̂ + 180°: the test sub-image against the model case's two
    predictions of the whole view under those tilts — the CPS at B relit (Table 6.7) or the direct
    prediction from A's CPS (Table 6.8), the sources of the model case.  Right when decided and the
    tilt it implies is within 90° of the true tilt; undecided when the estimator answers 0 (the two
    predictions do not differ by more than their noise: the relief cannot tell τ from τ + 180°).

A sub-image on which an estimator raises ValueError (too few valid pixels) gets NaN (axis) or 0
(sense) and counts as not right.  Pure functions of the run's images; the values are memoised
per texture in the :class:`~pbrtex.evaluation.context.Context` (computed in the texture jobs) and
persist across runs in the run's store (memo kinds ``rec_tilt_axis`` and ``rec_tilt_sense``,
:func:`~pbrtex.evaluation.context.register_persisted`; docs/DESIGN.md §15):

``rec_tilt_axis``   key: the memo key (estimator, texture, far distance, sub-image size, grid,
                    elevation, test tilts); code: this module, the recognition's ``images``, the
                    estimator's module; parent: the inputs of (texture, far).
``rec_tilt_sense``  key: the memo key (both estimators, the model case's image source, …); code:
                    as above with both estimators' modules and the source's own code; parents:
                    the inputs of (texture, far) and the source's parents
                    (:data:`pbrtex.evaluation.persist.SOURCES`).

Nothing of the features, the SFS, the standardisation or the classifier reaches them, so a study
that varies only those reads every estimate back.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ... import cache as _cache
from ... import classify, registry
from ...conventions import tilt_difference, tilt_key_deg
from .. import persist
from ..context import Context, register_persisted
from .config import RecognitionConfig
from .images import load_image, subimage_grid
from .runs import Setup

__all__ = ["ESTIMATE_COLUMNS", "axis_right", "axis_estimates", "sense_estimates", "run_estimates",
           "patch_axes"]

#: Columns of :func:`run_estimates` besides ``texture, tilt_deg, cell``.
ESTIMATE_COLUMNS = ("axis_estimate_deg", "axis_identifiable", "axis_estimate_right", "sense", "sense_right")


def axis_right(axis: ArrayLike, tilt: ArrayLike, reference_tilts: ArrayLike) -> NDArray[np.bool_]:
    """Whether each axis estimate (radians, mod π) falls in the true tilt's axis bin.

    The bin of an axis is the reference axis (reference tilt mod π) nearest to it on the half
    circle (:func:`pbrtex.classify.nearest_reference_tilt` on doubled angles); an estimate is right
    when its bin is the true tilt's.  NaN estimates are not right.

    Parameters
    ----------
    axis, tilt : array_like, shape (n,)
        Radians (any range).
    reference_tilts : array_like, shape (m,)
        Radians.
    """
    a = np.asarray(axis, np.float64)
    r2 = 2.0 * np.asarray(reference_tilts, np.float64)
    ok = np.isfinite(a)
    got = classify.nearest_reference_tilt(np.where(ok, 2.0 * a, 0.0), r2)
    want = classify.nearest_reference_tilt(2.0 * np.asarray(tilt, np.float64), r2)
    return ok & (tilt_difference(got, want) < 1e-9)


def _sub(a: NDArray | None, r: int, c: int, s: int) -> NDArray | None:
    return None if a is None else a[r:r + s, c:c + s]


def _estimator(name: str) -> Callable[..., Any]:
    return registry.TILT_ESTIMATORS.get(name).fn


def axis_estimates(ctx: Context, cfg: RecognitionConfig, st: Setup, texture: str) -> pd.DataFrame:
    """Axis estimates of the test sub-images of ``texture`` (rows in test-set order: test tilts,
    then grid cells): ``texture, tilt_deg, cell, axis_estimate_deg`` (in [0, 180), NaN on failure),
    ``axis_identifiable``, ``axis_anisotropy`` (cached)."""
    name = cfg.tilt_estimator("axis")

    def compute() -> pd.DataFrame:
        fn = _estimator(name)
        rows = []
        for tilt in st.test_tilts[texture]:
            img, valid, where = load_image(ctx, ("captured", texture, st.far), st.elevation_deg, tilt)
            for k, (r, c) in enumerate(subimage_grid(img.shape[:2], st.size, cfg.grid)):
                try:
                    e = fn(img[r:r + st.size, c:c + st.size], _sub(valid, r, c, st.size))
                    a, ident, an = float(np.degrees(e.tilt)) % 180.0, bool(e.identifiable), float(e.anisotropy)
                except ValueError:
                    a, ident, an = float("nan"), False, float("nan")
                rows.append({"texture": texture, "tilt_deg": float(tilt), "cell": k, "axis_estimate_deg": a,
                             "axis_identifiable": ident, "axis_anisotropy": an})
        return pd.DataFrame(rows, columns=["texture", "tilt_deg", "cell", "axis_estimate_deg", "axis_identifiable",
                                           "axis_anisotropy"])

    return ctx.memo(("rec_tilt_axis", name, texture, st.far, st.size, cfg.grid, st.elevation_deg,
                     tuple(tilt_key_deg(x) for x in st.test_tilts[texture])), compute)


def sense_estimates(ctx: Context, cfg: RecognitionConfig, st: Setup, texture: str, model_source: tuple
                    ) -> pd.DataFrame:
    """Sense estimates of the test sub-images of ``texture`` against the two predictions of
    ``model_source`` (an image source of :mod:`~pbrtex.evaluation.recognition.images`) under the
    axis estimate τ̂ and τ̂ + 180°: ``texture, tilt_deg, cell, sense`` (+1: τ̂, −1: τ̂ + 180°, 0:
    not identifiable), ``sense_margin``, ``sense_separation`` (cached)."""
    name = cfg.tilt_estimator("sense")
    axes = axis_estimates(ctx, cfg, st, texture)

    def compute() -> pd.DataFrame:
        fn = _estimator(name)
        rows = []
        it = iter(axes.itertuples(index=False))
        for tilt in st.test_tilts[texture]:
            img, valid, _ = load_image(ctx, ("captured", texture, st.far), st.elevation_deg, tilt)
            for k, (r, c) in enumerate(subimage_grid(img.shape[:2], st.size, cfg.grid)):
                ax = next(it)
                sense, margin, sep = 0, float("nan"), float("nan")
                if np.isfinite(ax.axis_estimate_deg):
                    tau = float(ax.axis_estimate_deg)
                    pa, va, _ = load_image(ctx, model_source, st.elevation_deg, tau)
                    pb, vb, _ = load_image(ctx, model_source, st.elevation_deg, tau + 180.0)
                    vp = None if va is None else (va & vb if vb is not None else va)
                    try:
                        e = fn(img[r:r + st.size, c:c + st.size], pa, pb, _sub(valid, r, c, st.size),
                               tilt=float(np.radians(tau)), valid_predicted=vp)
                        sense, margin, sep = int(e.sense), float(e.margin), float(e.separation)
                    except ValueError:
                        pass
                rows.append({"texture": texture, "tilt_deg": float(tilt), "cell": k, "sense": sense,
                             "sense_margin": margin, "sense_separation": sep})
        return pd.DataFrame(rows, columns=["texture", "tilt_deg", "cell", "sense", "sense_margin",
                                           "sense_separation"])

    return ctx.memo(("rec_tilt_sense", name, cfg.tilt_estimator("axis"), texture, model_source, st.far, st.size,
                     cfg.grid, st.elevation_deg, tuple(tilt_key_deg(x) for x in st.test_tilts[texture])), compute)


def run_estimates(ctx: Context, cfg: RecognitionConfig, st: Setup, model_sources: Mapping[str, tuple]
                  ) -> pd.DataFrame | None:
    """The estimates of every test sub-image of a run, in test-set order: ``texture, tilt_deg,
    cell`` and :data:`ESTIMATE_COLUMNS` (``sense`` 0 and ``sense_right`` False without a sense
    estimator); None without an axis estimator.  ``model_sources``: texture -> the model case's
    image source."""
    if cfg.tilt_estimator("axis") is None:
        return None
    parts = []
    for t in st.textures:
        a = axis_estimates(ctx, cfg, st, t)
        if cfg.tilt_estimator("sense") is not None:
            s = sense_estimates(ctx, cfg, st, t, model_sources[t])
            a = a.assign(sense=s["sense"].to_numpy(), sense_separation=s["sense_separation"].to_numpy())
        else:
            a = a.assign(sense=0, sense_separation=np.nan)
        parts.append(a)
    out = pd.concat(parts, ignore_index=True)
    true = np.radians(out["tilt_deg"].to_numpy(float))
    axis = np.radians(out["axis_estimate_deg"].to_numpy(float))
    out["axis_estimate_right"] = axis_right(axis, true, np.radians(st.reference_tilts_deg))
    sense = out["sense"].to_numpy(int)
    implied = np.where(sense >= 0, axis, axis + np.pi)
    out["sense_right"] = (sense != 0) & (tilt_difference(np.where(np.isfinite(implied), implied, 0.0), true)
                                         < np.pi / 2)
    return out[["texture", "tilt_deg", "cell", *ESTIMATE_COLUMNS, "sense_separation"]]


# ----------------------------------------------------------------------------- persistence

#: The modules every estimate's value passes through besides the estimators' own.
_ESTIMATE_CODE = ("pbrtex.evaluation.recognition.estimates", "pbrtex.evaluation.recognition.images")


def _axis_entry(ctx: Context, key: tuple) -> str | None:
    _, name, texture, far = key[:4]
    parent = persist.input_key(ctx, texture, far)
    if parent is None:
        return None
    return _cache.stage_key("rec_tilt_axis", inputs={}, config=None,
                            code=persist.code(*_ESTIMATE_CODE, _estimator(name), packages=("numpy", "scipy")),
                            extra={"memo": list(key[1:])}, parents=[parent])


def _sense_entry(ctx: Context, key: tuple) -> str | None:
    _, name, axis_name, texture, source, far = key[:6]
    parent = persist.input_key(ctx, texture, far)
    found = persist.source_key(ctx, source)
    if parent is None or found is None:
        return None  # a source whose dependencies this module cannot name (a plug-in's method)
    parents, cfg, version = found
    return _cache.stage_key("rec_tilt_sense", inputs={}, config=cfg,
                            code=persist.code(*_ESTIMATE_CODE, _estimator(name), _estimator(axis_name),
                                              packages=("numpy", "scipy")),
                            extra={"memo": list(key[1:]), "source": version}, parents=[parent, *parents])


register_persisted("rec_tilt_axis", _axis_entry)
register_persisted("rec_tilt_sense", _sense_entry)


def patch_axes(name: str | None, image: ArrayLike, valid: ArrayLike | None,
               cells: Sequence[tuple[int, int]], size: int) -> list[float]:
    """Axis estimates (degrees in [0, 180), NaN where the estimator raises ValueError or ``name``
    is None) of the ``size``-px patches at ``cells`` of a linear image (appendix A)."""
    img = np.asarray(image)
    v = None if valid is None else np.asarray(valid, bool)
    out = []
    for r, c in cells:
        if name is None:
            out.append(float("nan"))
            continue
        try:
            e = _estimator(name)(img[r:r + size, c:c + size], _sub(v, r, c, size))
            out.append(float(np.degrees(e.tilt)) % 180.0)
        except ValueError:
            out.append(float("nan"))
    return out
