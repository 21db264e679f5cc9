"""Image sources, sub-image grids and GLCM features shared by §6.4 and appendix A.

An image *source* is a tuple: ``("captured", texture, d)`` (the dataset's
image), ``("relit", texture, d)`` (the CPS result at ``d`` relit,
:func:`pbrtex.relight.render`), ``("direct", texture, near, far)`` (the
direct image prediction from ``near``'s CPS, :func:`pbrtex.predict.direct`)
or ``(tag, texture, near, far)`` for a registered prediction method
(:func:`pbrtex.evaluation.methods.source_tag`; ``near == far`` allowed: ratio 1;
"ren"'s tag is ``"rendered"``: the surface recovered from ``near``'s CPS rendered with
``far``'s camera, :func:`pbrtex.evaluation.rendered.reference_image`).
Grey levels: :func:`pbrtex.features.to_levels` with the options of
``config["recognition"]``.
"""

from __future__ import annotations

import zlib
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ... import features, predict, relight
from ...conventions import elevation_key_deg, light_vector, tilt_key_deg
from .. import methods
from ..context import Context
from .config import RecognitionConfig

__all__ = ["default_subimage_size", "glcm_distances", "subimage_grid", "recognition_families", "cell_features", "grey_levels", "draw_seed",
           "test_elevation", "image_shape", "source_light", "load_image", "prediction_requests", "available_tilts"]


def default_subimage_size(shape: tuple[int, int], thesis_size: int = 133, per_side: int = 3) -> int:
    """``min(thesis_size, H // per_side, W // per_side)``: 400 px → 133, 96 px → 32."""
    h, w = int(shape[0]), int(shape[1])
    return min(int(thesis_size), h // per_side, w // per_side)


def glcm_distances(size: int, distances: Sequence[int] | None = None) -> tuple[int, ...]:
    """GLCM distances usable in a ``size``-pixel sub-image.

    ``distances=None``: the thesis' 1, 4, …, 58 smaller than ``size``.
    Explicit distances must all be smaller than ``size``.

    Raises
    ------
    ValueError
        No distance fits, or an explicit distance is ``>= size``.
    """
    if distances is None:
        out = tuple(d for d in features.THESIS_DISTANCES if d < size)
        if not out:
            raise ValueError(f"sub-image size {size} px is too small for any GLCM distance (need >= 2 px)")
        return out
    d = tuple(int(x) for x in distances)
    big = [x for x in d if x >= size]
    if big:
        raise ValueError(f"GLCM distance(s) {big} do not fit in the {size}-px sub-images "
                         f"(largest usable distance {size - 1})")
    return d


def subimage_grid(shape: tuple[int, int], size: int, max_grid: tuple[int, int] = (3, 3)
                  ) -> list[tuple[int, int]]:
    """Top-left corners of a centred grid of disjoint ``size × size`` sub-images.

    Parameters
    ----------
    shape : (H, W)
    size : int
        Sub-image side in pixels.
    max_grid : (rows, cols)
        Most cells per column / row (thesis: 3 × 3 = 9 of a 400-px image).

    Returns
    -------
    list of (row, col), row-major; ``min(rows, H // size) · min(cols, W // size)``
    cells, the block centred (offset ``(H − n·size) // 2``).

    Raises
    ------
    ValueError
        ``size < 1`` or the image is smaller than one sub-image.
    """
    h, w = int(shape[0]), int(shape[1])
    if size < 1:
        raise ValueError(f"size: must be >= 1, got {size}")
    if h < size or w < size:
        raise ValueError(f"image of {h}x{w} px is smaller than one {size}x{size} sub-image")
    nr, nc = min(int(max_grid[0]), h // size), min(int(max_grid[1]), w // size)
    r0, c0 = (h - nr * size) // 2, (w - nc * size) // 2
    return [(r0 + i * size, c0 + j * size) for i in range(nr) for j in range(nc)]


def grey_levels(image: ArrayLike, cfg: RecognitionConfig, white: float, valid: ArrayLike | None,
                where: str) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """:func:`pbrtex.features.to_levels` of an image with the options of ``cfg``: ``(levels (H, W),
    valid (H, W))``; a ValueError names ``where``."""
    try:
        return features.to_levels(image, cfg.levels, grey=cfg.grey, white=white, encoding=cfg.encoding,
                                  gamma=cfg.gamma, valid=valid)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def recognition_families(cfg: RecognitionConfig, distances: Sequence[int]) -> tuple[tuple[str, dict[str, Any]], ...]:
    """The feature families of a recognition config, resolved with their options.

    The protocol's own GLCM keys (``levels``, the GLCM ``distances`` that fit the sub-image and
    ``angles_deg``) are the options of the thesis' family ``glcm`` (thesis §5.2: the protocol
    states them); ``feature_options[name]`` overrides any family's options.

    Returns
    -------
    tuple of (name, options)
        :func:`pbrtex.features.resolve_families` output, in ``cfg.features`` order.
    """
    protocol = {"glcm": {"levels": cfg.levels, "distances": [int(d) for d in distances],
                         "angles_deg": [float(a) for a in cfg.angles_deg]}}
    return features.resolve_families([(f, {**protocol.get(f, {}), **cfg.feature_options.get(f, {})})
                                      for f in cfg.features], where="config['recognition']['features']")


def cell_features(image: ArrayLike, cells: Sequence[tuple[int, int]] | None, size: int,
                  families: Sequence[tuple[str, Mapping[str, Any]]], cfg: RecognitionConfig, white: float, *,
                  valid: ArrayLike | None = None, where: str = "image") -> tuple[list[str], NDArray[np.float64]]:
    """Feature vectors of sub-images of a linear radiance image: the chosen families of the grey
    image :func:`pbrtex.features.to_grey` makes with the options of ``cfg``.

    Parameters
    ----------
    image : array_like, shape (H, W, 3) or (H, W)
        Linear radiance; NaN pixels are invalid.
    cells : sequence of (row, col) or None
        Top-left corners of ``size × size`` sub-images; ``None``: one window
        over the whole image.
    size : int
    families : sequence of (name, options)
        :func:`recognition_families` output (thesis: ``glcm`` alone).
    cfg : RecognitionConfig
        Grey conversion (grey method, encoding, gamma).
    white : float
        Radiance of grey 1 (the top level).
    valid : array_like of bool, shape (H, W), optional
        Further invalid pixels (e.g. flagged by CPS).
    where : str
        Names the image in error messages.

    Returns
    -------
    names : list of str
        Feature names (``glcm`` alone: ``contrast_d1_a0``, …; several families: ``family:name``).
    values : ndarray, shape (n_cells, F)
        Per cell (pairs only between valid pixels for ``glcm``); NaN for a feature undefined in
        a cell, e.g. an offset with no valid pair (the recognition then leaves that feature
        out, see :func:`pbrtex.classify.recognise` ``drop_nonfinite``).

    Raises
    ------
    ValueError
        Naming ``where`` and the cell: no valid pixel, an empty mask in a
        cell, a cell outside the image.
    """
    try:
        grey = features.to_grey(image, grey=cfg.grey, white=white, encoding=cfg.encoding, gamma=cfg.gamma)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
    return features.family_features_cells(grey, valid, cells, size, families, where=where)


def draw_seed(*parts: Any) -> list[int]:
    """A stable integer seed sequence from strings and numbers."""
    return [zlib.crc32(str(p).encode()) for p in parts]


def test_elevation(ctx: Context, textures: Iterable[str], d: str) -> float:
    """The one elevation (degrees) of the test images of ``textures`` at ``d`` (ValueError if several)."""
    found: dict[int, float] = {}
    for t in textures:
        for e, _ in ctx.images(t, d, "test"):
            found.setdefault(elevation_key_deg(e), float(e))
    el = [found[k] for k in sorted(found)]
    if not el:
        raise ValueError(f"no test images at distance {d}")
    if len(el) > 1:
        raise ValueError(f"test images at distance {d} have several elevations {el} deg; set config "
                         "'elevation_deg' to choose one (the virtual database is rendered at that elevation)")
    return float(el[0])


def image_shape(ctx: Context, texture: str, d: str) -> tuple[int, int]:
    """``(H, W)`` of the test images of ``texture`` at ``d`` (cached)."""
    def compute() -> tuple[int, int]:
        e, t = ctx.images(texture, d, "test")[0]
        return tuple(ctx.image(texture, d, e, t).shape[:2])  # type: ignore[return-value]
    return ctx.memo(("rec_shape", texture, d), compute)


def source_light(e: float, tilt: float) -> NDArray[np.float64]:
    """The light, shape (3,) unit vector, of a source's image at elevation ``e`` and tilt ``tilt``
    (degrees): what :func:`load_image` relights, predicts or renders with."""
    return light_vector(np.radians(tilt), np.radians(e))


def load_image(ctx: Context, src: tuple, e: float, tilt: float) -> tuple[NDArray[np.float64], NDArray[np.bool_] | None, str]:
    """An image of a source (module doc): ``("captured", t, d)``, ``("relit", t, d)``,
    ``("direct", t, near, far)`` or ``("rendered", t, near, far)``."""
    kind, t = src[0], src[1]
    if kind == "captured":
        d = src[2]
        where = f"captured image {t}/{d} at tilt {tilt:g}°"
        have = {tilt_key_deg(x) for el, x in ctx.dataset.images(t, d) if elevation_key_deg(el) == elevation_key_deg(e)}
        if tilt_key_deg(tilt) not in have:
            raise ValueError(f"{where}: no such image (the dataset has tilts {sorted(have)} at "
                             f"elevation {e:g}°)")
        return ctx.image(t, d, e, tilt), None, where
    L = source_light(e, tilt)
    if kind == "relit":
        d = src[2]
        res = ctx.cps(t, d)
        return relight.render(res, L), np.asarray(res.valid, bool), f"virtual image {t}/{d}{d} at tilt {tilt:g}°"
    if kind == "direct":
        near, far = src[2], src[3]
        img = predict.direct(ctx.cps(t, near), L, ctx.ratio(t, near, far), **ctx.config["predict"])
        return img, None, f"predicted image {t}/ima{near}{far} at tilt {tilt:g}°"
    name = methods.method_of_source(kind)
    if name is not None:
        near, far = src[2], src[3]
        return (methods.reference(ctx, name, t, near, far, L), None,
                f"{methods.where(name)} image {t}/{methods.entry(name).stem}{near}{far} at tilt {tilt:g}°")
    raise ValueError(f"unknown image source {src!r}")


def prediction_requests(asks: Iterable[tuple[tuple, float, float]]
                        ) -> list[tuple[str, str, str, list[NDArray[np.float64]], bool]]:
    """What :func:`load_image` will ask the batched prediction methods for, given the images a stage
    will load, ``(source, e, tilt)`` (degrees) in the order it loads them: per ``(method, near, far)``
    of a prediction's source (:func:`pbrtex.evaluation.methods.method_of_source`; batched methods,
    :func:`pbrtex.evaluation.methods.batch`), in first-asked order, ``(method, near, far, lights,
    False)`` with the lights of :func:`source_light` in asked order (the requests of
    :func:`pbrtex.evaluation.rendered.register_requests`); other sources ask nothing."""
    out: dict[tuple[str, str, str], list[NDArray[np.float64]]] = {}
    for src, e, tilt in asks:
        name = methods.method_of_source(src[0])
        if name is not None and methods.batch(name):
            out.setdefault((name, src[2], src[3]), []).append(source_light(e, tilt))
    return [(m, n, f, lights, False) for (m, n, f), lights in out.items()]


def available_tilts(ctx: Context, t: str, d: str, e: float) -> set[int]:
    """Tilt keys (:func:`pbrtex.conventions.tilt_key_deg`) of the images of ``t`` at ``d`` and elevation ``e``."""
    return {tilt_key_deg(x) for el, x in ctx.dataset.images(t, d) if elevation_key_deg(el) == elevation_key_deg(e)}


