"""Running experiments: the render jobs, the per-texture jobs and :func:`run`.

Two stages: the per-texture work of every experiment (:attr:`Experiment.stages`: CPS,
predictions, image and shape errors, features), one :class:`TextureJob` per texture and job
name, run on an executor (this process, local processes or a dask cluster,
:mod:`pbrtex.executor`) and merged into the client's context in texture order; then each
experiment's ``run``, which combines the textures (tables, classification).  Before the texture
jobs, on the same executor (one local pool for both), the rendered predictions the texture stages
declared run as render jobs of their own (:class:`RenderJob`), one per (texture, near, far)
(:func:`render_stages`, :mod:`.rendered`), so that they spread over every worker.  The results are
the same for every executor and schedule (docs/DESIGN.md §14).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping

from .. import cache as _cache
from ..datasets import Dataset
from ..io import PbrtexIOError
from . import persist  # noqa: F401  (registers the memo kinds that persist across runs)
from . import rendered
from .config import make_config
from .context import Context, identity_progress
from .experiments import EXPERIMENTS, EvaluationError, Result, resolve_ids
from .tables import Table, merge_tables

__all__ = ["TextureJob", "TextureOutput", "texture_job", "RenderJob", "RenderJobError", "render_job", "render_stages", "one_blas_thread", "texture_stages", "LazyJobs", "run",
           "collect_tables"]


@dataclass(frozen=True)
class TextureJob:
    """The per-texture stages of one run, for one texture (picklable; :func:`texture_job`).

    ``dataset`` is the :class:`~pbrtex.datasets.Dataset` (read where it is: this process or a
    local worker) or a :class:`~pbrtex.datasets.DatasetPack` carrying the texture's files (a
    dask worker).  ``experiments``: the run's; ``stages``: ``(experiment id, index into its
    stages)`` of the stages this job runs (one job name).  ``shared``: the memo entries of
    :attr:`Experiment.shared`.  ``figures``: also return what the figures of this texture
    need (:data:`FIGURE_KINDS`).  ``store``: the cache across runs (:mod:`pbrtex.cache`; a
    :class:`~pbrtex.cache.Cache` pickles as its folder, so a local worker uses the client's).
    """

    texture: str
    dataset: Any
    config: dict[str, Any]
    textures: tuple[str, ...]
    experiments: tuple[str, ...]
    stages: tuple[tuple[str, int], ...]
    shared: dict[Any, Any]
    figures: bool
    store: _cache.Cache = field(default_factory=_cache.NullCache)


@dataclass
class TextureOutput:
    """What a texture job returns: memo entries for the client, its log messages, its time,
    which of the messages are once-per-run notes (:meth:`Context.note_once`: index -> key), and
    its store's counters per stage (:meth:`pbrtex.cache.Cache.stage_stats`)."""

    texture: str
    entries: dict[Any, Any]
    messages: list[str]
    seconds: float
    once: dict[int, str] = field(default_factory=dict)
    cache_stats: dict[str, dict[str, int]] = field(default_factory=dict)


def texture_job(job: TextureJob) -> TextureOutput:
    """Run the job's stages of the experiments that the texture qualifies for, in a fresh
    context (images read once), and return its memo entries (less
    :data:`LOCAL_KINDS`).  Errors of the data are memoised, not raised: the experiments report
    them.  The result depends only on the job, not on where it runs."""
    import time

    from .. import datasets

    t0 = time.perf_counter()
    store = job.store.fork()  # counters of its own, returned to the client
    with one_blas_thread(), datasets.opened(job.dataset) as ds:
        ctx = Context(dataset=ds, config=job.config, textures=list(job.textures), experiments=job.experiments,
                      cache_images=True, store=store)
        ctx.merge(job.shared)
        for eid, k in job.stages:
            exp = EXPERIMENTS[eid]
            if ctx.missing(job.texture, exp.requires):
                continue
            try:
                exp.stages[k][1](ctx, job.texture)
            except (ValueError, PbrtexIOError):
                pass  # memoised where it arose; run() reports it as the serial computation would
        entries = ctx.export(figures=job.figures, exclude=job.shared)
    return TextureOutput(job.texture, entries, list(ctx.messages), time.perf_counter() - t0, dict(ctx.once),
                         store.stage_stats())


@dataclass(frozen=True)
class RenderJob:
    """One job of rendered predictions (picklable; :func:`render_stages`): ``planned``
    (:class:`pbrtex.evaluation.rendered.Planned`: texture, near, far, lights, shape) with the run's
    ``dataset``, ``config``, ``textures``, ``experiments``, ``shared`` memo and ``store`` as in
    :class:`TextureJob`."""

    planned: Any
    dataset: Any
    config: dict[str, Any]
    textures: tuple[str, ...]
    experiments: tuple[str, ...]
    shared: dict[Any, Any]
    store: _cache.Cache = field(default_factory=_cache.NullCache)


class RenderJobError(RuntimeError):
    """A render job failed for a reason other than its data (whose errors the texture jobs report)."""


def render_job(job: RenderJob) -> TextureOutput:
    """Render a planned job's images in a fresh context and return its memo entries: the near CPS,
    the rendered CPS, the chosen spp, and the images the store did not keep (the texture job reads
    the others from the store).  Errors of the data are left to the texture jobs, which meet them
    where they arise; any other error is raised as :class:`RenderJobError` naming the job."""
    import time

    from .. import datasets

    t0 = time.perf_counter()
    pl = job.planned
    store = job.store.fork()
    with one_blas_thread(), datasets.opened(job.dataset) as ds:
        ctx = Context(dataset=ds, config=job.config, textures=list(job.textures), experiments=job.experiments,
                      cache_images=True, store=store)
        ctx.merge(job.shared)
        try:
            rendered.run_planned(ctx, pl)
        except (ValueError, PbrtexIOError):
            pass  # memoised where it arose; the texture job meets it again (or in its entries)
        except Exception as exc:  # noqa: BLE001 - named and raised in the client
            raise RenderJobError(f"rendered predictions of texture {pl.texture} ({pl.near} -> {pl.far}): "
                                 f"{type(exc).__name__}: {exc}") from exc
        entries = ctx.export(figures=True, exclude=job.shared)
        for L in pl.lights:
            key = rendered.image_key(pl.texture, pl.near, pl.far, L)
            if key in entries and rendered.stored(ctx, key):
                del entries[key]  # the texture job reads it from the store
    return TextureOutput(pl.texture, entries, list(ctx.messages), time.perf_counter() - t0, dict(ctx.once),
                         store.stage_stats())


def render_stages(ctx: Context, executor: Any, shared: dict[Any, Any], store: _cache.Cache, carry: bool,
                  figures: set[str]) -> dict[str, dict[Any, Any]]:
    """Run the run's rendered predictions as jobs of their own (:func:`pbrtex.evaluation.rendered.plan`;
    none with ``config["render_prediction"]["jobs"] = "texture"`` or when the store holds them all) and
    return per texture the memo entries its texture jobs start from.

    One job per (texture, near, far): the pair's scene is built once for all its lights (a
    thesis-size build costs as much as about 20 of its renders).  Jobs are submitted longest first
    (most lights) and merged in plan order, so the result does not depend on where they ran.  The
    entries that the texture jobs would have returned (all but the images; :data:`FIGURE_KINDS`
    only for figure textures) are merged into ``ctx`` too."""
    if rendered.render_options(ctx.config)["jobs"] != "split":
        return {}
    planned = rendered.plan(ctx, ctx.textures)
    if not planned:
        return {}
    from .. import datasets
    from .context import FIGURE_KINDS

    order = sorted(range(len(planned)), key=lambda i: -len(planned[i].lights))

    def job(i: int) -> RenderJob:
        pl = planned[i]
        data = datasets.pack(ctx.dataset, [pl.texture]) if carry else ctx.dataset
        return RenderJob(pl, data, ctx.config, tuple(ctx.textures), tuple(ctx.experiments), shared, store)

    bar = iter(ctx.progress(range(len(order)), desc="rendered predictions", total=len(order)))
    outs: dict[int, TextureOutput] = {}
    for i, out in executor.map(render_job, LazyJobs(order, job), progress=lambda _n: next(bar, None)):
        outs[order[i]] = out
    for _ in bar:
        pass
    per_texture: dict[str, dict[Any, Any]] = {}
    ctx.log(f"rendered predictions: {len(planned)} render job(s) of {len(ctx.textures)} texture(s)")
    for i in range(len(planned)):
        out = outs[i]
        per_texture.setdefault(out.texture, {}).update(out.entries)
        ctx.merge({k: v for k, v in out.entries.items() if not (isinstance(k, tuple) and k and (
            k[0] == "ren_image" or (out.texture not in figures and k[0] in FIGURE_KINDS)))})
        _replay(ctx, out)
    return per_texture


def _replay(ctx: Context, out: TextureOutput) -> None:
    """A job's store counters and messages into the client's context (once-per-run notes once)."""
    ctx.store.absorb(out.cache_stats)
    for j, m in enumerate(out.messages):
        if j in out.once:
            ctx.note_once(out.once[j], m)
        else:
            ctx.log(m)


def one_blas_thread() -> Any:
    """BLAS limited to one thread: jobs run side by side (the parallelism is theirs), a busy
    machine makes OpenBLAS's spinning threads 30× slower on these small products, and a dot
    product's sum depends on its thread count, so every job computes the same bits wherever
    it runs."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=1, user_api="blas")


def texture_stages(ctx: Context, executor: Any, remote_cache: bool = False) -> None:
    """Run the texture jobs of ``ctx.experiments`` (on ``executor``) and merge their results
    into ``ctx``, in texture order, so the result does not depend on where or in which order
    the jobs ran.

    The jobs use ``ctx.store`` (the cache across runs) in this process and local workers; dask
    workers only with ``remote_cache`` (its folder is one they share), else none: a worker on
    another machine does not see the client's folder."""
    exps = [EXPERIMENTS[e] for e in ctx.experiments if ctx.textures_for(EXPERIMENTS[e].requires)]
    staged = [(e, k, name) for e in exps for k, (name, _) in enumerate(e.stages)]
    # one job per (job name, texture), name-major: the names' jobs run side by side
    pairs = [(g, t) for g in dict.fromkeys(name for _, _, name in staged) for t in ctx.textures
             if any(name == g and not ctx.missing(t, e.requires) for e, _, name in staged)]
    if not pairs:
        return
    for e in exps:
        if e.shared is not None:
            try:
                e.shared(ctx)
            except (ValueError, PbrtexIOError):
                pass  # the experiment meets it again
    shared = ctx.entries()
    figures = set(ctx.figure_textures(ctx.textures))
    if executor is None:
        from ..executor import SerialExecutor

        executor = SerialExecutor()
    carry = getattr(executor, "name", "") == "dask"
    store = ctx.store if (remote_cache or not carry) else _cache.NullCache()
    session = getattr(executor, "session", None)
    with session() if session is not None else contextlib.nullcontext():  # one local pool for both phases
        _stages_on(ctx, executor, staged, pairs, shared, store, carry, figures)


def _stages_on(ctx: Context, executor: Any, staged: list, pairs: list[tuple[str, str]], shared: dict[Any, Any],
               store: _cache.Cache, carry: bool, figures: set[str]) -> None:
    ren = render_stages(ctx, executor, shared, store, carry, figures)

    def job(pair: tuple[str, str]) -> TextureJob:
        from .. import datasets

        g, t = pair
        data = datasets.pack(ctx.dataset, [t]) if carry else ctx.dataset
        stages = tuple((e.id, k) for e, k, name in staged if name == g)
        return TextureJob(t, data, ctx.config, tuple(ctx.textures), tuple(ctx.experiments), stages,
                          {**shared, **ren.get(t, {})}, t in figures, store)

    jobs = LazyJobs(pairs, job)
    bar = iter(ctx.progress(range(len(pairs)), desc="per-texture stages", total=len(pairs)))
    outs: dict[int, TextureOutput] = {}
    for i, out in executor.map(texture_job, jobs, progress=lambda _n: next(bar, None)):
        outs[i] = out
    for _ in bar:
        pass
    for i in range(len(pairs)):
        ctx.merge(outs[i].entries)
        _replay(ctx, outs[i])


class LazyJobs:
    """A sequence of jobs built when an executor asks for one (a packed job holds a texture's
    files: only the jobs in flight are in memory)."""

    def __init__(self, items: list[Any], make: Callable[[Any], TextureJob]) -> None:
        self._items, self._make = items, make

    def __len__(self) -> int:
        return len(self._items)

    def __getitem__(self, i: int) -> TextureJob:
        return self._make(self._items[i])


def run(dataset: Dataset, ids: Iterable[str] | None = None, config: Mapping[str, Any] | None = None,
        progress: Callable[..., Iterable[Any]] | None = None, textures: Iterable[str] | None = None,
        logger: Callable[[str], None] | None = None,
        on_result: Callable[[Result], None] | None = None, executor: Any = None,
        cache: _cache.Cache | None = None, remote_cache: bool = False) -> dict[str, Result]:
    """Run experiments on a dataset.

    Two stages: the per-texture work of every experiment (:attr:`Experiment.stages`: CPS,
    predictions, image and shape errors, features), one :class:`TextureJob` per texture run on
    ``executor``; then each experiment's ``run``, which combines the textures (tables,
    classification).  The results are the same for every executor.

    Parameters
    ----------
    dataset : Dataset
        From :func:`pbrtex.datasets.load` (verify it first if wanted).
    ids : iterable of str, optional
        Experiment ids (default: all registered), run in registry order.
    config : mapping, optional
        Overrides of :data:`DEFAULT_CONFIG`.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, e.g. ``tqdm.tqdm``.
    textures : iterable of str, optional
        Restrict to these textures (unknown ones → DatasetError).
    logger : callable, optional
        Receives every message of :meth:`Context.log`.
    on_result : callable, optional
        Called with each experiment's :class:`Result` as soon as it is done
        (the CLI saves and drops the figures there, to bound memory).
    executor : pbrtex.executor.Executor, optional
        Where the texture jobs run (default: this process, one after the other;
        :func:`pbrtex.executor.make_executor` for local processes or a dask cluster).
    cache : pbrtex.cache.Cache, optional
        The cache across runs (docs/DESIGN.md §15; :func:`pbrtex.cache.open_cache`): CPS results,
        predictions, rendered predictions, recovered surfaces and feature vectors are read from
        it where an earlier run stored them, else computed and stored.  Default: none (the
        command ``pbrtex evaluate`` uses the user's cache folder by default).  Its counters
        (:meth:`~pbrtex.cache.Cache.stage_stats`) include the texture jobs'.
    remote_cache : bool
        Dask workers use ``cache`` too (its folder is on a file system they share); otherwise
        they run without one.

    Returns
    -------
    dict of id -> Result
        Skipped experiments have ``status == "skipped"`` and the reasons in
        ``skipped``.
    """
    order = resolve_ids(ids)
    cfg = make_config(config)
    sel: list[str] = []
    if textures is not None:
        for t in textures:
            dataset.group(t)  # raises DatasetError for an unknown texture
            sel.append(t)
        if not sel:
            raise EvaluationError("textures: empty selection")
    ctx = Context(dataset=dataset, config=cfg, progress=progress or identity_progress,
                  textures=sel, logger=logger, experiments=tuple(order),
                  store=cache if cache is not None else _cache.NullCache())
    note = dataset.truth_note()
    if note is not None and any(EXPERIMENTS[e].requires & {"truth"} or e.startswith("6.3") for e in order):
        ctx.log(note)
    with one_blas_thread():
        return _run_experiments(ctx, order, executor, on_result, remote_cache)


def _run_experiments(ctx: Context, order: list[str], executor: Any, on_result: Callable[[Result], None] | None,
                     remote_cache: bool = False) -> dict[str, Result]:
    texture_stages(ctx, executor, remote_cache)
    results: dict[str, Result] = {}
    for eid in order:
        exp = EXPERIMENTS[eid]
        skipped = []
        for t in ctx.textures:
            why = ctx.missing(t, exp.requires)
            if why:
                skipped.append(f"{eid}: texture {t} left out: {'; '.join(why)}")
        if not ctx.textures_for(exp.requires):
            msg = (f"{eid} skipped: no texture has what it needs "
                   f"({', '.join(sorted(exp.requires))})")
            ctx.log(msg)
            results[eid] = Result(experiment_id=eid, skipped=[msg] + skipped, status="skipped")
            if on_result is not None:
                on_result(results[eid])
            continue
        for m in skipped:
            ctx.log(m)
        res = exp.run(ctx)
        res.experiment_id = eid
        res.skipped = skipped + res.skipped
        results[eid] = res
        if on_result is not None:
            on_result(res)
    return results


def collect_tables(results: Mapping[str, Result]) -> dict[str, Table]:
    """All tables of ``results`` by name, merging tables that several experiments contribute to."""
    out: dict[str, Table] = {}
    for res in results.values():
        for t in res.tables:
            out[t.name] = merge_tables(out[t.name], t) if t.name in out else t
    return out


