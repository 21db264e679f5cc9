"""The results of the recognition experiments, as plain dataclasses: what a classification run
(§6.4) and an appendix A run computed.  The protocol (:mod:`~pbrtex.evaluation.recognition.protocol`,
:mod:`~pbrtex.evaluation.recognition.appendix`) makes them; the tables and figures
(:mod:`~pbrtex.evaluation.recognition.tables`, :mod:`~pbrtex.evaluation.recognition.figures`)
read them, so neither side imports the other."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ...features import families_key as features_key

__all__ = ["Setup", "CaseResult", "ClassificationRun", "AppendixRun"]


@dataclass(frozen=True)
class Setup:
    """What one classification run (same or different distance) uses."""

    textures: tuple[str, ...]
    far: str
    near: str | None
    elevation_deg: float
    size: int
    distances: tuple[int, ...]
    offsets: NDArray[np.int64]
    names: tuple[str, ...]
    families: tuple[tuple[str, dict[str, Any]], ...]
    reference_tilts_deg: tuple[float, ...]
    training_tilts_deg: tuple[float, ...]
    naive_tilt_deg: float
    test_tilts: dict[str, tuple[float, ...]]
    white: float

    @property
    def key(self) -> tuple:
        """What the features of an image depend on (for caching)."""
        return (self.size, self.distances, tuple(map(tuple, self.offsets.tolist())), self.white,
                self.elevation_deg, features_key(self.families))

    @property
    def run_key(self) -> tuple:
        """Everything a case result depends on besides the config."""
        return (self.key, self.textures, self.far, self.near, self.reference_tilts_deg,
                self.training_tilts_deg, self.naive_tilt_deg, tuple(sorted(self.test_tilts.items())))


@dataclass
class CaseResult:
    """One case (best / model / naive) of a classification run.

    ``samples`` has one row per test sub-image: ``texture, group, tilt_deg,
    cell, predicted_texture, predicted_tilt_deg, true_bin_deg,
    texture_correct, illuminant_correct, axis_correct, opposite``
    (``predicted_tilt_deg`` NaN and the last three False for the naive case,
    which has no tilt estimate; ``axis_correct``: the estimate equals the true
    bin modulo 180°; ``opposite``: it is 180° from the true bin).
    """

    case: str
    samples: pd.DataFrame
    selected: tuple[str, ...]
    training_error: float
    n_references: int
    n_training: int
    notes: list[str]
    #: Per texture: 1-NN margin and Fisher ratio in the decision space
    #: (:func:`pbrtex.evaluation.recognition.separability.separability_table`); None if not measured.
    separability: pd.DataFrame | None = None


@dataclass
class ClassificationRun:
    """The cases of one experiment pair (6.4.1/6.4.2 or 6.4.3/6.4.4): the thesis' three, then one per
    registered prediction method with a recognition case (:func:`pbrtex.evaluation.methods.recognition_cases`)."""

    setup: Setup
    cases: dict[str, CaseResult]
    skipped: list[str]
    #: The cases of registered prediction methods (after best, model, naive): case -> method name.
    predictions: dict[str, str] = field(default_factory=dict)
    #: Their notes in the tables (case -> text) and panel titles in the figures (case -> title).
    case_notes: dict[str, str] = field(default_factory=dict)
    case_titles: dict[str, str] = field(default_factory=dict)
    #: The tilt estimators' results per test sub-image, in the order of every case's samples
    #: (:func:`pbrtex.evaluation.recognition.estimates.run_estimates`); None without an axis estimator.
    estimates: pd.DataFrame | None = None
    #: The estimators used: kind -> registered name (``axis``, ``sense``).
    estimators: dict[str, str] = field(default_factory=dict)


@dataclass
class AppendixRun:
    """Appendix A features.

    ``models[t]``: (tilts_deg ``(M,)``, features ``(M, 8)``) of the model
    patch; ``tests``: one row per test patch image (``texture, group,
    appendix_group, tilt_deg, patch``) with ``features`` ``(n, 8)`` in the
    same order.
    """

    models: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    tests: pd.DataFrame
    test_features: NDArray[np.float64]
    mode: str
    distance: str
    patch_size: int
    notes: list[str]
