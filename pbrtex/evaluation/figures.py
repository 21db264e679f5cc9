"""Figures of the evaluation (matplotlib, no pyplot state: each function returns a
:class:`matplotlib.figure.Figure` that the caller saves or closes).

* :func:`pdf_figure` — an image and the PDFs of ``p`` and ``q`` of several
  shape estimates (thesis Fig. 6.4, 6.8);
* :func:`tilt_figure` — image error against illuminant tilt, one curve per
  comparison (Fig. 6.6, 6.7);
* :func:`contact_sheet` — one image per texture, flagged pixels white
  (Fig. 6.13).

:func:`lazy` defers a figure function's call (:class:`LazyFigure`): the figure is drawn when first
used, and :func:`png` reads its PNG from a cache across runs (:mod:`pbrtex.cache`, stage
``figure``) under a key of what it shows — the function's code, its arguments (arrays and tables by
content) and the resolution —, so that a study that changes what a figure does not show draws it no
more.
"""

from __future__ import annotations

import io as _io
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

from .. import cache as _cache
from .. import colourspace
from . import persist
from .tables import content

__all__ = ["display_image", "pdf_figure", "tilt_figure", "contact_sheet", "LazyFigure", "lazy", "png"]

#: The packages whose versions reach a figure's pixels.
FIGURE_PACKAGES = ("numpy", "pandas", "matplotlib")


class LazyFigure:
    """``fn(*args, **kwargs)`` (a function returning a :class:`matplotlib.figure.Figure`), called when
    first needed; every attribute of the figure (``savefig``, ``axes``, ...) is that of the drawn one."""

    def __init__(self, fn: Callable[..., Figure], *args: Any, **kwargs: Any) -> None:
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self._figure: Figure | None = None
        self._keys: dict[int, str | None] = {}

    def draw(self) -> Figure:
        """The figure (drawn once)."""
        if self._figure is None:
            self._figure = self.fn(*self.args, **self.kwargs)
        return self._figure

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("fn", "args", "kwargs"):
            raise AttributeError(name)
        return getattr(self.draw(), name)

    def key(self, dpi: int) -> str | None:
        """The cache key of its PNG at ``dpi`` (None where an argument has no canonical encoding; once per dpi:
        the arguments are hashed by content)."""
        if int(dpi) not in self._keys:
            fn = self.fn
            try:
                key: str | None = _cache.stage_key(
                    "figure", inputs={}, config={"dpi": int(dpi)},
                    code=persist.code(fn, __name__, "pbrtex.colourspace", packages=FIGURE_PACKAGES),
                    extra={"fn": f"{fn.__module__}.{fn.__qualname__}", "args": content(self.args),
                           "kwargs": content(self.kwargs)})
            except _cache.CacheKeyError:
                key = None
            self._keys[int(dpi)] = key
        return self._keys[int(dpi)]


def lazy(fn: Callable[..., Figure], *args: Any, **kwargs: Any) -> LazyFigure:
    """:class:`LazyFigure` of ``fn(*args, **kwargs)``."""
    return LazyFigure(fn, *args, **kwargs)


def png(figure: Figure | LazyFigure, dpi: int, store: _cache.Cache | None = None) -> bytes:
    """The PNG of a figure at ``dpi``; a :class:`LazyFigure`'s read from ``store`` when an earlier run
    stored it (then it is not drawn), else drawn and stored."""
    key = figure.key(dpi) if isinstance(figure, LazyFigure) and store is not None and store.enabled else None
    if key is not None:
        data = store.get(key)
        if isinstance(data, bytes):
            return data
    buf = _io.BytesIO()
    figure.savefig(buf, format="png", dpi=dpi)
    data = buf.getvalue()
    if key is not None:
        store.put(key, data)
    return data


def display_image(image: ArrayLike, white_radiance: float = 1.0) -> NDArray[np.float64]:
    """Display-referred RGB in [0, 1] of a linear radiance image; NaN pixels white.

    Parameters
    ----------
    image : array_like, shape (H, W, 3)
        Linear RGB radiance.
    white_radiance : float
        Radiance shown as white (``E/π``: a white facet facing the light).

    Returns
    -------
    ndarray, shape (H, W, 3)
        ``sRGB_encode(clip(image / white_radiance, 0, 1))``, flagged (non-finite)
        pixels set to 1 (white), as in the thesis' figures.
    """
    x = np.asarray(image, np.float64)
    if x.ndim != 3 or x.shape[-1] != 3:
        raise ValueError(f"image: expected shape (H, W, 3), got {x.shape}")
    bad = ~np.isfinite(x).all(-1)
    y = np.clip(np.where(bad[..., None], 0.0, x) / float(white_radiance), 0.0, 1.0)
    y = np.clip(colourspace.encode(y, "srgb"), 0.0, 1.0)
    y[bad] = 1.0
    return y


def pdf_figure(title: str, image: ArrayLike | None, pdfs: Mapping[str, tuple[ArrayLike, ArrayLike]],
               range: tuple[float, float] = (-1.0, 1.0), white_radiance: float = 1.0,
               image_title: str = "") -> Figure:
    """Image plus PDFs of p and q (one curve per estimate).

    Parameters
    ----------
    title : str
        Figure title (e.g. the texture).
    image : array_like (H, W, 3) or None
        Linear RGB image for the first panel (flagged pixels white).
    pdfs : mapping label -> (pdf_p, pdf_q)
        Equal-length PDFs on ``range``.
    range : (float, float)
        Gradient range of the bins.
    """
    ncol = 3 if image is not None else 2
    fig = Figure(figsize=(4.0 * ncol, 3.4), layout="constrained")
    axes = fig.subplots(1, ncol)
    i0 = 0
    if image is not None:
        axes[0].imshow(display_image(image, white_radiance), interpolation="nearest")
        axes[0].set_title(image_title or "image")
        axes[0].set_axis_off()
        i0 = 1
    for ax, comp, c in ((axes[i0], "p", 0), (axes[i0 + 1], "q", 1)):
        for label, pq in pdfs.items():
            pdf = np.asarray(pq[c], np.float64)
            edges = np.linspace(range[0], range[1], pdf.size + 1)
            ax.plot(0.5 * (edges[:-1] + edges[1:]), pdf, label=label, lw=1.2)
        ax.set_xlabel(comp)
        ax.set_ylabel("probability per bin")
        ax.set_title(f"PDF of {comp}")
        ax.set_xlim(range)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    return fig


def tilt_figure(title: str, frame: pd.DataFrame, value: str = "mse",
                order: Sequence[str] | None = None) -> Figure:
    """Error against illuminant tilt, one curve per ``comparison``.

    Parameters
    ----------
    frame : DataFrame
        Columns ``tilt_deg``, ``comparison`` and ``value``.
    value : str
        Column plotted (``"mse"``: mean squared ΔE*uv).
    order : sequence of str, optional
        Comparisons in legend order (default: order of appearance).
    """
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    comps = list(order) if order is not None else list(dict.fromkeys(frame["comparison"]))
    for comp in comps:
        part = frame.loc[frame["comparison"] == comp].sort_values("tilt_deg")
        if len(part):
            ax.plot(part["tilt_deg"], part[value], marker="o", ms=3, label=comp)
    ax.set_xlabel("illuminant tilt (degrees)")
    ax.set_ylabel("MSE of ΔE*uv" if value == "mse" else value)
    ax.set_xlim(0, 360)
    ax.set_xticks(np.arange(0, 361, 45))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    return fig


def contact_sheet(images: Mapping[str, ArrayLike], title: str = "", white_radiance: float = 1.0,
                  columns: int = 5) -> Figure:
    """One image per texture in a grid; flagged (NaN) pixels white."""
    n = max(1, len(images))
    ncol = min(columns, n)
    nrow = int(np.ceil(n / ncol))
    fig = Figure(figsize=(2.2 * ncol, 2.4 * nrow + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax in axes:
        ax.set_axis_off()
    for ax, (label, img) in zip(axes, images.items()):
        ax.imshow(display_image(img, white_radiance), interpolation="nearest")
        ax.set_title(label, fontsize=9)
    if title:
        fig.suptitle(title)
    return fig
