"""The prediction experiments of thesis §6.3 (Tables 6.1–6.6) and their ground-truth companions.

Notation (thesis Fig. 6.2): ``tB`` are the test images captured at distance B,
``BB`` the CPS result at B relit for the test light (:func:`pbrtex.relight.render`),
``imaAB`` the direct prediction from A's CPS (:func:`pbrtex.predict.direct`,
ratio ``d_B/d_A``), ``surAB`` the prediction via the surface
(:func:`pbrtex.predict.via_surface`); likewise with C.  The lights of a
prediction are those recorded for the far test image (the rig keeps lights
and object fixed when the camera moves).

A package by topic, each module a leaf importing the evaluation's
:mod:`~pbrtex.evaluation.context` and :mod:`~pbrtex.evaluation.experiments`, never this module:

* :mod:`~pbrtex.evaluation.prediction.registration`: where a prediction lies in the far view;
* :mod:`~pbrtex.evaluation.prediction.image_errors`: 6.3.1, 6.3.2, 6.3.4 (image errors);
* :mod:`~pbrtex.evaluation.prediction.shape_errors`: 6.3.3, 6.3.5 (shape errors);
* :mod:`~pbrtex.evaluation.prediction.truth`: ``truth.cps``, ``truth.surface`` (ground truth);
* :mod:`~pbrtex.evaluation.prediction.common`: helpers they share.

The shadow and highlight detection measures of ``truth.cps`` are in :mod:`pbrtex.metrics`
(re-exported here).  This module registers the experiments in the thesis' order
(``6.3.1`` … ``6.3.5``, ``truth.cps``, ``truth.surface``), which is the order they run and
contribute rows to shared tables (``registration``).
"""

from __future__ import annotations

from ...metrics import (HIGHLIGHT_DETECTION_MEASURES, HIGHLIGHT_SHARE, SHADOW_DETECTION_MEASURES, highlight_detection,
                        shadow_detection)
from ..experiments import register
from .image_errors import (EXP_6_3_1, EXP_6_3_2, EXP_6_3_4, IMAGE_COLUMNS, table_6_1_rows, table_6_4_rows,
                           full_view_errors, ideal_image, prediction_errors)
from .registration import Registration, expected_shift, registration, surface_image, surface_prediction
from .shape_errors import EXP_6_3_3, EXP_6_3_5, SHAPE_COLUMNS, shape_records
from .truth import EXP_TRUTH_CPS, EXP_TRUTH_SURFACE, cps_truth_records

for _exp in (EXP_6_3_1, EXP_6_3_2, EXP_6_3_3, EXP_6_3_4, EXP_6_3_5, EXP_TRUTH_CPS, EXP_TRUTH_SURFACE):
    register(_exp)
del _exp

__all__ = [
    "Registration",
    "registration",
    "expected_shift",
    "surface_prediction",
    "surface_image",
    "full_view_errors",
    "prediction_errors",
    "ideal_image",
    "shape_records",
    "cps_truth_records",
    "shadow_detection",
    "SHADOW_DETECTION_MEASURES",
    "highlight_detection",
    "HIGHLIGHT_DETECTION_MEASURES",
    "HIGHLIGHT_SHARE",
    "IMAGE_COLUMNS",
    "SHAPE_COLUMNS",
    "table_6_1_rows",
    "table_6_4_rows",
]
