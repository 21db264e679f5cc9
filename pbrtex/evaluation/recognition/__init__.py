"""Recognition experiments: thesis §6.4 (Tables 6.7, 6.8) and appendix A (Tables A.1, A.2).

Registered as ``6.4.1`` … ``6.4.4`` (:mod:`~pbrtex.evaluation.recognition.protocol`:
the protocol, its sets and cases) and ``A.4.1``, ``A.4.2``
(:mod:`~pbrtex.evaluation.recognition.appendix`); :mod:`pbrtex.evaluation` imports both.
Their options are declared once in :mod:`~pbrtex.evaluation.recognition.config`; image
sources, sub-image grids and features shared by both are in
:mod:`~pbrtex.evaluation.recognition.images`; the tilt estimators of :mod:`pbrtex.tilt` beside the
1-NN tilt in :mod:`~pbrtex.evaluation.recognition.estimates`, the per-cell references in
:mod:`~pbrtex.evaluation.recognition.cells`; the results are the dataclasses of
:mod:`~pbrtex.evaluation.recognition.runs`, which the tables and figures
(:mod:`~pbrtex.evaluation.recognition.tables`, :mod:`~pbrtex.evaluation.recognition.figures`)
read.  Every public name is importable from ``pbrtex.evaluation.recognition`` itself.

This module imports only the options eagerly (:mod:`pbrtex.evaluation.config` needs them, and
importing a submodule runs this module first); the other names are looked up in their modules
on first use (PEP 562), so that no module of the evaluation is imported before the config.
"""

from __future__ import annotations

import importlib
from typing import Any

from .config import (APPENDIX_DEFAULTS, APPENDIX_OPTIONS, RECOGNITION_DEFAULTS, RECOGNITION_OPTIONS,
                     THESIS_REFERENCE_TILTS_DEG, THESIS_TRAINING_TILTS_DEG, RecognitionConfig, recognition_config)

#: Public name -> the submodule that defines it.
_WHERE = {
    "AppendixRun": "runs", "CaseResult": "runs", "ClassificationRun": "runs", "Setup": "runs",
    "appendix_run": "appendix",
    "confusion_figure": "figures",
    "cell_features": "images", "recognition_families": "images", "default_subimage_size": "images", "glcm_distances": "images",
    "subimage_grid": "images",
    "classification_run": "protocol",
    "run_estimates": "estimates", "axis_right": "estimates", "per_cell_nearest": "cells",
    "CASES": "tables", "TABLE_COLUMNS": "tables", "appendix_classification_table": "tables",
    "classification_table": "tables", "confusion": "tables", "tilt_error_table": "tables",
}


def __getattr__(name: str) -> Any:
    if name == "features":  # the GLCM module the protocol uses, for callers
        return importlib.import_module("pbrtex.features")
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{where}"), name)


__all__ = [
    "TABLE_COLUMNS",
    "CASES",
    "THESIS_REFERENCE_TILTS_DEG",
    "THESIS_TRAINING_TILTS_DEG",
    "RECOGNITION_DEFAULTS",
    "RECOGNITION_OPTIONS",
    "APPENDIX_OPTIONS",
    "APPENDIX_DEFAULTS",
    "RecognitionConfig",
    "recognition_config",
    "default_subimage_size",
    "glcm_distances",
    "subimage_grid",
    "cell_features",
    "recognition_families",
    "Setup",
    "CaseResult",
    "ClassificationRun",
    "classification_run",
    "classification_table",
    "confusion",
    "confusion_figure",
    "AppendixRun",
    "appendix_run",
    "tilt_error_table",
    "appendix_classification_table",
    "run_estimates",
    "axis_right",
    "per_cell_nearest",
]
