"""Recognition experiments: thesis §6.4 (Tables 6.7, 6.8) and appendix A (Tables A.1, A.2).

Registered as ``6.4.1`` … ``6.4.4`` (:mod:`~pbrtex.evaluation.recognition.protocol`:
the protocol, its sets and cases) and ``A.4.1``, ``A.4.2``
(:mod:`~pbrtex.evaluation.recognition.appendix`).  Their options are declared
once in :mod:`~pbrtex.evaluation.recognition.config`; image sources, sub-image
grids and features shared by both are in
:mod:`~pbrtex.evaluation.recognition.images`; tables and figures in
:mod:`~pbrtex.evaluation.recognition.tables` and
:mod:`~pbrtex.evaluation.recognition.figures`.  Every public name is
importable from ``pbrtex.evaluation.recognition`` itself.
"""

from __future__ import annotations

from ... import features  # noqa: F401 (the GLCM module the protocol uses, for callers)
from .appendix import AppendixRun, appendix_run
from .config import (APPENDIX_DEFAULTS, APPENDIX_OPTIONS, RECOGNITION_DEFAULTS, RECOGNITION_OPTIONS,
                     THESIS_REFERENCE_TILTS_DEG, THESIS_TRAINING_TILTS_DEG, RecognitionConfig, recognition_config)
from .figures import confusion_figure
from .images import cell_features, default_subimage_size, glcm_distances, subimage_grid
from .protocol import CaseResult, ClassificationRun, classification_run
from .tables import (CASES, TABLE_COLUMNS, appendix_classification_table, classification_table, confusion,
                     tilt_error_table)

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
]

