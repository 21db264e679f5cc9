"""The experiment registry: :class:`Experiment`, :class:`Result`, :class:`Figure`, :data:`EXPERIMENTS`.

An :class:`Experiment` is a function of a :class:`~pbrtex.evaluation.context.Context` returning a
:class:`Result` (tables, figures and messages about what was skipped).  :data:`EXPERIMENTS` maps
an id (``"6.3.1"``) to it; a module of experiments adds its own with :func:`register` when it is
imported (the prediction experiments in :mod:`pbrtex.evaluation.prediction`, the recognition
ones in :mod:`pbrtex.evaluation.recognition`; :mod:`pbrtex.evaluation` imports both).

This module is a leaf of the evaluation package: it imports no other experiment module, so that
every experiment module can import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterable

from .tables import Table

#: The type of an experiment's context (:class:`pbrtex.evaluation.context.Context`, which imports
#: this module, hence not named here).
ContextT = Any

__all__ = ["EvaluationError", "Figure", "Result", "Experiment", "EXPERIMENTS", "register", "resolve_ids"]


class EvaluationError(ValueError):
    """Bad request to the evaluation (unknown experiment id, bad config)."""


@dataclass
class Figure:
    """A figure produced by an experiment; saved by the caller (``<name>.png``): a
    :class:`matplotlib.figure.Figure`, or a :class:`~pbrtex.evaluation.figures.LazyFigure` drawn when
    first used (:func:`pbrtex.evaluation.figures.png` reads its PNG from a cache across runs)."""

    name: str
    figure: Any  # matplotlib.figure.Figure or LazyFigure


@dataclass
class Result:
    """What one experiment produced.

    ``status`` is ``"ran"`` or ``"skipped"``; ``skipped`` holds one message per
    texture (or the whole experiment) that was left out, and why.
    """

    experiment_id: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    status: str = "ran"


@dataclass(frozen=True)
class Experiment:
    """A registered experiment: ``run(ctx) -> Result``.

    ``stages``: the experiment's per-texture work, pairs ``(job, prepare)``.  Each
    ``prepare(ctx, texture)`` computes, through :meth:`Context.memo`, part of what ``run``
    will ask for about one qualifying texture; it runs in a texture job
    (:func:`pbrtex.evaluation.runner.texture_job`), possibly in another process, before ``run``
    combines the textures.  It must not depend on other textures' images; errors it meets are
    left to ``run`` (memoised failures are raised again there).  Stages with the same ``job``
    name run in one job per texture and share what they compute (e.g. photometric stereo); jobs
    of different names run side by side.  ``shared(ctx)``, optional, runs in the client before
    the texture jobs; what it memoises (small, dataset-wide facts such as image shapes) is
    given to every texture job.
    """

    id: str
    title: str
    requires: frozenset[str]
    run: Callable[[ContextT], Result]
    description: str = ""
    stages: tuple[tuple[str, Callable[[ContextT, str], None]], ...] = ()
    shared: Callable[[ContextT], None] | None = None


#: Registry id -> experiment, in registration order (the order :func:`pbrtex.evaluation.run` uses).
EXPERIMENTS: dict[str, Experiment] = {}


def register(experiment: Experiment) -> Experiment:
    """Add an experiment to :data:`EXPERIMENTS` (an id may be registered once)."""
    if experiment.id in EXPERIMENTS and EXPERIMENTS[experiment.id] is not experiment:
        raise EvaluationError(f"experiment id {experiment.id!r} is already registered")
    EXPERIMENTS[experiment.id] = experiment
    return experiment


def resolve_ids(ids: Iterable[str] | None) -> list[str]:
    """Experiment ids in registry order; unknown ids → EvaluationError listing the valid ones."""
    if ids is None:
        return list(EXPERIMENTS)
    ids = [i.strip() for i in ids if i and i.strip()]
    unknown = [i for i in ids if i not in EXPERIMENTS]
    if unknown:
        raise EvaluationError(f"unknown experiment id(s) {unknown}; valid: {', '.join(EXPERIMENTS)}")
    if not ids:
        raise EvaluationError(f"no experiment ids given; valid: {', '.join(EXPERIMENTS)}")
    return [i for i in EXPERIMENTS if i in ids]
