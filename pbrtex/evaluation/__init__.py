"""The evaluation engine: an experiment registry, a shared context and :func:`run`.

The package is laid out without import circles: this module only gathers the public names and
imports the modules of experiments (which register themselves); no module of the package
imports it.

========================  ====================================================================
module                    what it holds
========================  ====================================================================
``experiments``           :class:`Experiment`, :class:`Result`, :class:`Figure`, the registry
                          :data:`EXPERIMENTS`, :func:`register`, :func:`resolve_ids`
``config``                :data:`DEFAULT_CONFIG`, :func:`make_config` (every key checked
                          before any work starts), the rendered prediction's options
``options``               declared config options (default and check in one table)
``context``               :class:`Context`: the run's cache, calibrated images
                          (:mod:`pbrtex.calibration`), photometric stereo
``runner``                the per-texture jobs, :func:`run`, :func:`collect_tables`
``tables``, ``figures``   :class:`Table`, group summaries, text formats; matplotlib figures
``methods``               the registered prediction methods (:data:`pbrtex.registry.PREDICTIONS`)
                          in the tables: selection, labels, images, shapes, recognition cases
``rendered``              the rendered prediction "ren" in a run: scenes, seeds, availability
``prediction``            thesis §6.3 and the ground-truth experiments (a package by topic)
``recognition``           thesis §6.4 and appendix A (a package by topic)
========================  ====================================================================

Configuration: :mod:`pbrtex.evaluation.config`.  Calibration of the images (flat fields, light
colours, saturation and region masks): :mod:`pbrtex.calibration` and
:mod:`pbrtex.evaluation.context`.
"""

from __future__ import annotations

from . import prediction  # noqa: F401  (its experiments register themselves, in the thesis' order)
from .recognition import appendix, protocol  # noqa: F401  (likewise: A.4.x, then 6.4.x)
from .config import DEFAULT_CONFIG, FLATFIELD_MODES, make_config
from .context import FIGURE_KINDS, LOCAL_KINDS, Context
from .experiments import EXPERIMENTS, EvaluationError, Experiment, Figure, Result, register, resolve_ids
from .runner import TextureJob, TextureOutput, collect_tables, run, texture_job, texture_stages
from .tables import Table

#: The former private name of :func:`~pbrtex.evaluation.runner.texture_stages` (tests/test_executor.py).
_texture_stages = texture_stages

__all__ = [
    "EvaluationError",
    "Table",
    "Figure",
    "Result",
    "Experiment",
    "Context",
    "EXPERIMENTS",
    "DEFAULT_CONFIG",
    "FLATFIELD_MODES",
    "LOCAL_KINDS",
    "FIGURE_KINDS",
    "TextureJob",
    "TextureOutput",
    "texture_job",
    "texture_stages",
    "make_config",
    "register",
    "run",
    "collect_tables",
    "resolve_ids",
]
