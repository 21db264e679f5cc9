"""``pbrtex evaluate DATASET --out RESULTS``: the thesis' experiments on a dataset.

Writes, under RESULTS:

* ``<table>.csv`` (full precision) and ``<table>.md`` (caption, rounded
  table, notes) for every table, e.g. ``table_6_1``, ``table_6_1_detail``;
* ``<figure>.png`` for every figure (``fig_6_7_T1``, ``fig_6_13``, …);
* ``manifest.json`` (written last): the dataset's path and the SHA-256 of its
  manifest, whether its file hashes were verified, the resolved config,
  versions, the plug-ins loaded (``--plugin``) and the registered prediction
  methods, per experiment what ran / was skipped and why, the log messages
  and the SHA-256 of every file written.

The terminal gets what was written and the headline numbers (:func:`headline`);
``--verbose`` prints every summary table.

The expensive intermediates (photometric stereo, predictions, rendered predictions, recovered
surfaces, feature vectors) are kept across runs in a cache folder (docs/DESIGN.md §15): by
default the user's (``$PBRTEX_CACHE_DIR``, else ``$XDG_CACHE_HOME/pbrtex``, else
``~/.cache/pbrtex``: :func:`pbrtex.cache.default_root`), ``--cache DIR`` another, ``--no-cache``
none.  A run reads back what an earlier one computed with the same inputs, config parts and
code, and the tables are the same bytes as without the cache.  The terminal gets one line with
the run's hits and misses and the folder's size; ``manifest.json`` records the folder and the
hits and misses per stage; after the run the folder is pruned to ``--cache-max-gb`` (least
recently used entries first).

Every file is written atomically (:mod:`pbrtex.io`).  RESULTS must not exist or
be empty unless ``--force`` (then files are overwritten; others are kept).

The per-texture work (photometric stereo, predictions, errors, features) runs as one
job per texture on ``--workers`` local processes or, with ``--scheduler``, on a dask
cluster (:mod:`pbrtex.executor`); the tables are the same bytes whichever runs it.
Only this process writes files.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any

import click

from . import datasets, io

__all__ = ["evaluate", "headline"]


def _split(value: str | None) -> list[str] | None:
    if value is None:
        return None
    return [v.strip() for v in value.split(",") if v.strip()]


def _write_data(path: Path, data: bytes) -> tuple[str, str]:
    """Write ``data`` to ``path`` atomically; ``(file name, SHA-256)``, hashed from the bytes in hand
    rather than read back."""
    with io.atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path.name, hashlib.sha256(data).hexdigest()


def _write_png(path: Path, figure: Any, dpi: int, store: Any = None) -> tuple[str, str]:
    """Write a figure's PNG (read from ``store`` or drawn); ``(file name, SHA-256)``."""
    from .evaluation import figures

    return _write_data(path, figures.png(figure, dpi, store))


def _counted(write: Any, path: Path, obj: Any, *args: Any) -> tuple[str, str, dict[str, Any]]:
    """``write(path, obj, *args, store)`` with a fork of the store (its last argument) whose counters are
    returned with the file's name and hash, for the client to add up (:meth:`pbrtex.cache.Cache.absorb`)."""
    *rest, store = args
    fork = store.fork() if store is not None else None
    name, digest = write(path, obj, *rest, fork)
    return name, digest, fork.stage_stats() if fork is not None else {}


def _write_markdown(path: Path, table: Any, store: Any = None) -> tuple[str, str]:
    """Write a table's Markdown (read from ``store`` or formatted); ``(file name, SHA-256)``."""
    from .evaluation import tables as tb

    return _write_data(path, tb.to_markdown(table, store=store).encode("utf-8"))


def _stored_png(figure: Any, dpi: int, store: Any) -> bool:
    """Whether ``store`` holds the PNG of a lazy figure (then writing it is a copy, not a drawing)."""
    from .evaluation import figures

    if not (isinstance(figure, figures.LazyFigure) and store is not None and store.enabled):
        return False
    key = figure.key(dpi)
    return key is not None and store.path(key).exists()


def _verify(ds: Any, textures: list[str] | None, store: Any) -> bool:
    """``ds.verify(textures)`` (every recorded file exists and has its SHA-256), unless ``store`` holds a
    verification of the same records with the same sizes, modification and status-change times and
    inodes (stage ``verified``): then the files are taken as unchanged, as ``git`` takes them, and True
    is returned (a write restoring the mtime still changes the ctime; a same-size write within one
    timestamp tick of the verification is not seen).  A successful verification is stored for the next
    run."""
    from . import cache as _cache

    key = None
    if store.enabled:
        stats = []
        for r in ds.manifest.get("files", []):
            if textures is not None and r.get("texture") not in textures:
                continue
            try:
                st = (ds.root / r["path"]).stat()
            except (OSError, KeyError, TypeError):
                stats = None
                break
            stats.append([r["path"], r.get("sha256"), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino])
        if stats is not None:
            key = _cache.stage_key("verified", inputs={}, config=None,
                                   code=_cache.code_version("pbrtex.datasets", __name__, packages=()),
                                   extra={"root": str(Path(ds.root).resolve()), "files": stats})
            if store.get(key) is True:
                return True
    ds.verify(textures)
    if key is not None:
        store.put(key, True)
    return False


def _background_workers(workers: int | None) -> int:
    """Processes that draw the figures and format the Markdown beside the client: ``--workers`` (its
    default without it; the executor's own processes have ended by then), 0 with ``--workers 1``
    (everything in this process)."""
    from .executor import default_workers

    return 0 if workers == 1 else (workers or default_workers())


def _list_experiments() -> str:
    from . import evaluation as ev

    lines = []
    for e in ev.EXPERIMENTS.values():
        req = ", ".join(sorted(e.requires))
        lines.append(f"{e.id:14s} {e.title}  [needs {req}]" + (f" — {e.description}" if e.description else ""))
    from . import registry

    lines.append("\nprediction methods (config 'predictions'; rows tB vs <name>AB, ...):")
    for name in registry.PREDICTIONS.names():
        lines.append(f"  {name:12s} {registry.PREDICTIONS.get(name).description}")
    return "\n".join(lines)


@click.command("evaluate")
@click.argument("dataset", type=click.Path(path_type=Path), required=False)
@click.option("--out", "-o", "out", type=click.Path(path_type=Path), help="Results folder (created).")
@click.option("--experiments", "-e", "experiments", default=None, metavar="IDS",
              help="Comma-separated experiment ids (default: all); see --list.")
@click.option("--textures", "-t", default=None, metavar="IDS", help="Comma-separated textures (default: all).")
@click.option("--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="JSON file overriding evaluation parameters (pbrtex.evaluation.DEFAULT_CONFIG).")
@click.option("--force", is_flag=True, help="Write into an existing, non-empty results folder.")
@click.option("--no-verify", is_flag=True, help="Skip checking the dataset's file hashes (the cache then trusts the "
              "manifest's hashes: a file changed without a new manifest is not seen).  Without it, files whose "
              "sizes, modification and status-change times and inodes are those of a run that verified them "
              "(recorded in the cache) are not hashed again.")
@click.option("--no-figures", is_flag=True, help="Tables only.")
@click.option("--dpi", default=110, show_default=True, help="Resolution of the PNG figures.")
@click.option("--list", "list_only", is_flag=True, help="List the experiments and exit.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes for the per-texture work; 1 runs everything in this process.  "
                   "[default: CPUs, at most 4]")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Run the per-texture work on this running dask cluster instead of local processes "
                   "(the workers need pbrtex installed, not the dataset: each job carries its texture's files).")
@click.option("--quiet", "-q", is_flag=True, help="No progress bars.")
@click.option("--verbose", "-v", is_flag=True, help="Print every summary table, not only the headline numbers.")
@click.option("--plugin", "plugins", multiple=True, metavar="MODULE_OR_PATH",
              help="Import a plug-in (a module name or a .py file) before anything else, e.g. one that registers "
                   "a prediction method (pbrtex.registry); repeatable.  Local workers import it too; dask "
                   "workers need it installed.")
@click.option("--cache", "cache_dir", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Cache folder for intermediates kept across runs [default: $PBRTEX_CACHE_DIR, else "
                   "$XDG_CACHE_HOME/pbrtex, else ~/.cache/pbrtex].  With --scheduler the dask workers use it "
                   "too: it must be a folder they all share (without --cache they run uncached).")
@click.option("--no-cache", is_flag=True, help="Read and write no cache (every intermediate computed).")
@click.option("--cache-max-gb", type=click.FloatRange(min=0.0), default=5.0, show_default=True,
              help="After the run, remove the least recently used cache entries beyond this size.")
def evaluate(dataset: Path | None, out: Path | None, experiments: str | None, textures: str | None,
             config_path: Path | None, force: bool, no_verify: bool, no_figures: bool, dpi: int,
             list_only: bool, workers: int | None, scheduler: str | None, quiet: bool, verbose: bool,
             plugins: tuple[str, ...], cache_dir: Path | None, no_cache: bool, cache_max_gb: float) -> None:
    """Run the prediction (and recognition) experiments on DATASET and write tables,
    figures and a manifest to --out."""
    from . import registry

    registry.load_plugins(plugins)  # before anything reads a registry: a config may name the plug-ins' methods

    from tqdm import tqdm

    from . import cache as _cache
    from . import evaluation as ev
    from .evaluation import tables as tb
    from .executor import Background, make_executor

    if list_only:
        click.echo(_list_experiments())
        return
    if dataset is None:
        raise click.UsageError("missing argument DATASET")
    if out is None:
        raise click.UsageError("missing option --out")
    ids = ev.resolve_ids(_split(experiments))  # unknown ids fail before any work
    config: dict[str, Any] = {}
    if config_path is not None:
        try:
            config = io.read_json_object(config_path, "--config:")
        except io.PbrtexIOError as exc:
            raise ev.EvaluationError(str(exc)) from exc
    if no_figures:
        config["figure_textures"] = []
    cfg = ev.make_config(config)

    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise ev.EvaluationError(f"--out {out}: exists and is not a folder")
        if any(out.iterdir()) and not force:
            raise ev.EvaluationError(f"--out {out}: folder exists and is not empty; use --force to write into it")

    ds = datasets.load(dataset)
    sel = _split(textures)
    if sel is not None:
        for t in sel:
            ds.group(t)  # DatasetError for an unknown texture
    messages: list[str] = []

    def progress(iterable, desc: str = "", total: int | None = None, **kw: Any):
        if quiet:
            return iterable
        return tqdm(iterable, desc=desc, total=total, file=sys.stderr, leave=False, dynamic_ncols=True, **kw)

    def logger(msg: str) -> None:
        messages.append(msg)
        if not quiet:
            tqdm.write(msg, file=sys.stderr)

    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, str] = {}
    figures_of: dict[str, list[str]] = {}

    # figures to draw and Markdown to format go to background processes (the client goes on with
    # the next experiment); a figure the cache holds is copied here.  The files' hashes are filled in
    # when the jobs are collected, in the order the files were asked for.
    background = Background(_background_workers(workers))

    def on_result(res: ev.Result) -> None:
        names = []
        for f in res.figures:
            path = out / f"{f.name}.png"
            written[path.name] = ""
            if background.workers and not _stored_png(f.figure, dpi, store):
                background.submit(_counted, _write_png, path, f.figure, dpi, store)
            else:
                name, digest = _write_png(path, f.figure, dpi, store)
                written[name] = digest
            names.append(f.name)
        figures_of[res.experiment_id] = names
        res.figures = []  # free the figures; only their names are kept

    if scheduler is not None and not scheduler.strip():
        raise ev.EvaluationError("--scheduler: expected an address tcp://HOST:PORT")
    if no_cache and cache_dir is not None:
        raise click.UsageError("give either --cache DIR or --no-cache, not both")
    store = _cache.open_cache(cache_dir, enabled=not no_cache)
    if not no_verify:
        if not quiet:
            click.echo(f"verifying {dataset} ...", err=True)
        if _verify(ds, sel, store):
            logger("dataset: files unchanged since a run verified their SHA-256 (same sizes, modification and "
                   "status-change times and inodes; the cache's stage 'verified'): not hashed again")
    remote = scheduler is not None and cache_dir is not None
    if scheduler is not None and store.enabled and not remote:
        logger("cache: the dask workers run without the cache (--cache DIR on a folder they share gives it them)")
    with background:
        with make_executor(workers, scheduler) as executor:
            exec_info = {"backend": executor.name, "slots": executor.slots,
                         **({"scheduler": scheduler} if scheduler else {})}
            results = ev.run(ds, ids, cfg, progress=progress, textures=sel, logger=logger, on_result=on_result,
                             executor=executor, cache=store, remote_cache=remote)
        tables = ev.collect_tables(results)
        for name, table in tables.items():
            csv_name, digest = _write_data(out / f"{name}.csv", tb.to_csv(table).encode("utf-8"))
            written[csv_name] = digest
            written[f"{name}.md"] = ""
            background.submit(_counted, _write_markdown, out / f"{name}.md", table, store)
        for name, digest, stats in background.results():
            written[name] = digest
            store.absorb(stats)
    pruned = store.prune(int(cache_max_gb * 1e9)) if store.enabled else (0, 0)
    summary = store.summary()

    manifest = {
        "format": "pbrtex-results/1",
        "dataset": {"path": str(Path(dataset).resolve()), "manifest_sha256": io.sha256_file(Path(dataset) / "manifest.json"),
                    "source": ds.manifest.get("source"), "verified": not no_verify},
        "config": cfg,
        "white_radiance": ev.Context(dataset=ds, config=cfg).white_radiance,
        "textures": sel or ds.textures,
        "versions": io.versions(),
        "command": [Path(sys.argv[0]).name, *sys.argv[1:]],
        "executor": exec_info,
        "plugins": registry.loaded_plugins(),
        "predictions": [{"name": n, "description": registry.PREDICTIONS.get(n).description}
                        for n in registry.PREDICTIONS.names()],
        "experiments": {
            eid: {"title": ev.EXPERIMENTS[eid].title, "status": r.status,
                  "tables": list(dict.fromkeys(t.name for t in r.tables)),
                  "figures": figures_of.get(eid, []), "skipped": r.skipped}
            for eid, r in results.items()},
        "messages": messages,
        "cache": _cache_record(store, remote, pruned),
        "files": written,
    }
    io.write_json(out / "manifest.json", manifest)

    ran = [e for e, r in results.items() if r.status == "ran"]
    skipped = [e for e, r in results.items() if r.status == "skipped"]
    n_fig = sum(map(len, figures_of.values()))
    click.echo(f"wrote {len(tables)} tables (.csv and .md), {n_fig} figures and manifest.json to {out}")
    click.echo(f"ran: {', '.join(ran) or 'none'}" + (f"; skipped: {', '.join(skipped)}" if skipped else ""))
    for eid in skipped:
        click.echo(f"  {results[eid].skipped[0]}")
    click.echo(summary + (f"; pruned {pruned[0]} entries ({pruned[1] / 1e6:.1f} MB) to {cache_max_gb:g} GB"
                          if pruned[0] else ""))
    if verbose and store.enabled:
        click.echo(store.report())
    if verbose:
        for name, table in tables.items():
            if name.endswith("_detail") or name == "registration":
                continue
            click.echo(f"\n{name}")
            click.echo(table.frame.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        return
    lines = headline(tables)
    if lines:
        click.echo("headline numbers (--verbose prints every summary table; all of them are in the files):")
        for line in lines:
            click.echo(f"  {line}")


def _cache_record(store: Any, remote: bool, pruned: tuple[int, int]) -> dict[str, Any]:
    """The manifest's ``cache``: folder (None: off), whether dask workers used it, hits, misses and
    writes per stage (texture jobs included), the folder's entries and bytes after pruning."""
    if not store.enabled:
        return {"folder": None, "enabled": False}
    n, b = store.size()
    return {"folder": str(Path(store.root).resolve()), "enabled": True, "dask_workers": remote,
            "stages": store.stage_stats(), "totals": store.stats(), "entries": n, "bytes": b,
            "pruned": {"entries": pruned[0], "bytes": pruned[1]}}


def headline(tables: dict[str, Any]) -> list[str]:
    """The headline numbers of an evaluation, one line per table present: the overall mean squared
    ΔE*uv of each approach of Tables 6.1 and 6.4, and the Overall texture (and illuminant) rates of
    Tables 6.7 and 6.8."""
    out = []
    for name in ("table_6_1", "table_6_4"):
        if name in tables:
            f = tables[name].frame
            vals = ", ".join(f"{a.split(' vs ', 1)[1]} {v:.4g}" for a, v in zip(f["approach"], f["overall_avg"]))
            out.append(f"{name} (overall mean ΔE*uv², t vs): {vals}")
    for name in ("table_6_7", "table_6_8"):
        if name in tables:
            f = tables[name].frame
            row = f.loc[f["texture"] == "Overall"]
            if len(row):
                r = row.iloc[0]
                vals = ", ".join(f"{c[:-len('_texture')]} {r[c]:.1f}"
                                 + (f"/{r[c[:-len('texture')] + 'illuminant']:.1f}"
                                    if c[:-len("texture")] + "illuminant" in f.columns else "")
                                 for c in f.columns if c.endswith("_texture"))
                out.append(f"{name} (Overall % texture/illuminant): {vals}")
    return out
