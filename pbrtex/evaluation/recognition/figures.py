"""Figures of the recognition experiments and of appendix A (matplotlib, no pyplot)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure as MplFigure
from numpy.typing import NDArray

from ... import features
from ...conventions import tilt_key_deg
from .runs import AppendixRun, ClassificationRun, Setup
from .tables import confusion

__all__ = ["confusion_figure", "CASE_TITLES", "confusion_panels", "tilts_figure", "error_figure", "behaviour_figure"]


def confusion_figure(title: str, panels: Mapping[str, tuple[NDArray[np.int64], Sequence[Any]]],
                     label: str = "texture") -> MplFigure:
    """Row-normalised confusion matrices side by side (percent of each true class).

    ``panels``: name → (counts ``(n, n)``, class labels); rows = true class.
    """
    n = max(1, len(panels))
    size = max(3.2, 0.32 * max((len(c) for _, c in panels.values()), default=4) + 1.6)
    fig = MplFigure(figsize=(size * n, size + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n, squeeze=False)).ravel()
    im = None
    for ax, (name, (m, classes)) in zip(axes, panels.items()):
        rows = m.sum(axis=1, keepdims=True)
        pct = np.where(rows > 0, 100.0 * m / np.maximum(rows, 1), 0.0)
        im = ax.imshow(pct, vmin=0, vmax=100, cmap="viridis", interpolation="nearest")
        labels = [f"{c:g}°" if isinstance(c, (float, np.floating)) else str(c) for c in classes]
        ax.set_xticks(range(len(classes)), labels, rotation=90, fontsize=7)
        ax.set_yticks(range(len(classes)), labels, fontsize=7)
        ax.set_xlabel(f"predicted {label}")
        ax.set_ylabel(f"true {label}")
        acc = 100.0 * np.trace(m) / max(1, m.sum())
        ax.set_title(f"{name}: {acc:.1f}%", fontsize=10)
    if im is not None:
        fig.colorbar(im, ax=list(axes), shrink=0.8, label="% of true class")
    fig.suptitle(title)
    return fig


#: Panel titles of the thesis' cases (a prediction method's case: :attr:`ClassificationRun.case_titles`).
CASE_TITLES = {"best": "best case", "model": "model-based", "naive": "naive case"}


def confusion_panels(run: ClassificationRun, cases: Sequence[str], kind: str) -> dict:
    """The panels of :func:`confusion_figure` for ``cases`` of a run (``kind`` ``"texture"`` or ``"tilt"``)."""
    panels = {}
    for c in cases:
        s = run.cases[c].samples
        if kind == "texture":
            classes: list[Any] = list(run.setup.textures)
            m = confusion(s["texture"], s["predicted_texture"], classes)
        else:
            classes = [round(float(x) % 360.0, 6) for x in run.setup.reference_tilts_deg]
            m = confusion(s["true_bin_deg"], s["predicted_tilt_deg"], classes)
        panels[CASE_TITLES.get(c) or run.case_titles.get(c, c)] = (m, classes)
    return panels


def tilts_figure(st: Setup) -> MplFigure:
    """Thesis Fig. 6.11: test tilts and the reference (virtual database) tilts."""
    fig = MplFigure(figsize=(7.5, 3.8), layout="constrained")
    tests = sorted({tilt_key_deg(x) for v in st.test_tilts.values() for x in v})
    for k, (name, tilts) in enumerate((("(a) test tilts", tests),
                                        ("(b) reference tilts; training tilts (x)", st.reference_tilts_deg))):
        ax = fig.add_subplot(1, 2, k + 1, projection="polar")
        th = np.radians(np.asarray(tilts, float))
        ax.scatter(th, np.ones_like(th), s=40, color="C0" if k == 0 else "C3", zorder=3)
        for x in th:
            ax.plot([0, x], [0, 1], color="0.6", lw=0.8)
        if k == 1:
            tr = np.radians(np.asarray(st.training_tilts_deg, float))
            ax.scatter(tr, 0.8 * np.ones_like(tr), marker="x", color="C2", zorder=3)
        ax.set_rticks([])
        ax.set_ylim(0, 1.15)
        ax.set_title(name, fontsize=10)
    fig.suptitle(f"Illuminant tilts (elevation {st.elevation_deg:g}°)")
    return fig


def error_figure(per_test: pd.DataFrame, textures: Sequence[str]) -> MplFigure:
    """Thesis Fig. A.5: distribution of the absolute tilt error per texture."""
    n = max(1, len(textures))
    ncol = min(5, n)
    nrow = int(np.ceil(n / ncol))
    fig = MplFigure(figsize=(2.8 * ncol, 2.4 * nrow + 0.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    bins = np.arange(0, 181, 5)
    for ax in axes[len(textures):]:
        ax.set_axis_off()
    for ax, t in zip(axes, textures):
        e = per_test.loc[per_test["texture"] == t, "abs_error_deg"].to_numpy(float)
        w = np.full(e.size, 100.0 / max(1, e.size))
        ax.hist(e, bins=bins, weights=w, color="C0")
        ax.set_title(f"{t}: mean {np.mean(e):.1f}°", fontsize=9)
        ax.set_xlabel("|tilt error| (°)", fontsize=8)
        ax.set_ylabel("% of tests", fontsize=8)
    fig.suptitle("Error of the tilt prediction (appendix A)")
    return fig


def behaviour_figure(ar: AppendixRun, textures: Sequence[str]) -> MplFigure:
    """Thesis Fig. A.2 (b, d, f): the 8 directional contrasts of the model against tilt."""
    n = max(1, len(textures))
    ncol = min(4, n)
    nrow = int(np.ceil(n / ncol))
    fig = MplFigure(figsize=(3.4 * ncol, 2.8 * nrow + 0.5), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    for ax in axes[len(textures):]:
        ax.set_axis_off()
    for ax, t in zip(axes, textures):
        mt, mf = ar.models[t]
        o = np.argsort(mt)
        for k, a in enumerate(features.DIRECTIONS_8_DEG):
            ax.plot(mt[o], mf[o, k], marker="o", ms=2, lw=1, label=f"{a}°")
        ax.set_title(t, fontsize=9)
        ax.set_xlabel("tilt (°)", fontsize=8)
        ax.set_xticks(np.arange(0, 361, 90))
    axes[0].legend(fontsize=6, ncol=2)
    fig.suptitle(f"Directional contrast (d = 1) of the {ar.mode} model against tilt")
    return fig


