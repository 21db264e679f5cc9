"""Pieces shared by the study scripts that render a rig per configuration and evaluate it
(``experiments/error_budget.py``, ``experiments/tilt_study.py``).

Each configuration is rendered with ``pbrtex.renderjobs.render_dataset`` (resuming) into
``OUT/renders/<render>/`` and evaluated by a ``pbrtex evaluate`` subprocess into ``OUT/<name>/``; a
marker file in the results folder holds the fingerprint (rig and evaluation config) of the run, so a
rerun skips every configuration whose results are complete for the same rig and config.  The outputs
of a study (``<stem>.csv``, ``.md``, ``.png``) are written atomically.

The scripts import this module as a sibling (Python puts a script's folder on ``sys.path``).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import click
import pandas as pd

from pbrtex import io, renderjobs
from pbrtex.rig import Rig

#: The skewed reliefs that replace the isotropic textures (docs/EFFECTS.md, ``scenes/relief.toml``).
RELIEF_TEXTURES = ("T26", "T27", "T28", "T29")


def relief_textures(textures: Iterable[str], reliefs: Sequence[str] = RELIEF_TEXTURES) -> list[str]:
    """The texture ids with each isotropic texture replaced by the next relief of ``reliefs`` (cycling).

    Parameters
    ----------
    textures : iterable of str
        Catalogue texture ids, in order.
    reliefs : sequence of str
        The replacements, used in turn.

    Returns
    -------
    list of str
        The ids in order, each at most once (the first occurrence kept).
    """
    from pbrtex import textures as tx

    cat, out, k = tx.catalogue(), [], 0
    for t in textures:
        if cat[t].group == "isotropic":
            out.append(reliefs[k % len(reliefs)])
            k += 1
        else:
            out.append(t)
    return list(dict.fromkeys(out))


def fingerprint(rig: Rig, evaluation: dict[str, Any], default: Callable[[Any], Any] = str) -> dict[str, Any]:
    """The JSON form (keys sorted) of a run's rig and evaluation config, as stored in its marker file.

    ``default`` converts what JSON cannot hold (``json.dumps``'s ``default``).
    """
    return json.loads(json.dumps({"rig": rig.to_dict(), "evaluation": evaluation}, sort_keys=True,
                                 default=default))


def complete(results: Path, fingerprint: dict[str, Any], marker: str) -> bool:
    """Whether ``results`` holds a finished ``pbrtex evaluate`` run (its ``manifest.json``) whose marker
    file ``marker`` holds ``fingerprint``."""
    mark = results / marker
    if not (mark.is_file() and (results / "manifest.json").is_file()):
        return False
    try:
        return io.read_json(mark) == fingerprint
    except io.PbrtexIOError:
        return False


def render_and_evaluate(name: str, rig: Rig, out: Path, evaluation: dict[str, Any], workers: int,
                        log: Callable[[str], None], marker: str, *, render: str | None = None,
                        extra_args: Sequence[str] = (),
                        json_default: Callable[[Any], Any] = str) -> tuple[Path, float]:
    """Render (resuming) and evaluate one configuration, skipped when complete.

    Parameters
    ----------
    name : str
        The configuration: its results go to ``out / name``, its evaluation config to
        ``out / "renders" / f"{name}-evaluation.json"``.
    rig : Rig
        The configuration's rig.
    out : Path
        The study's folder.
    evaluation : dict
        The evaluation config (``pbrtex evaluate --config``).
    workers : int
        Local worker processes of the render.
    log : callable
        Called with one line per configuration.
    marker : str
        File name, in the results folder, of the fingerprint that marks the run complete.
    render : str, optional
        The dataset's folder name under ``out / "renders"`` (default: ``name``).
    extra_args : sequence of str
        More ``pbrtex evaluate`` options.
    json_default : callable
        ``default`` of the fingerprint (:func:`fingerprint`).

    Returns
    -------
    (Path, float)
        The results folder and the seconds taken (0 when skipped).

    Raises
    ------
    click.ClickException
        When the render or ``pbrtex evaluate`` fails (naming the configuration).
    """
    data, results = out / "renders" / (render or name), out / name
    fp = fingerprint(rig, evaluation, json_default)
    if complete(results, fp, marker):
        log(f"{name}: complete, skipped ({results})")
        return results, 0.0
    t0 = time.perf_counter()
    try:
        renderjobs.render_dataset(rig, data, workers=workers, progress=False)
    except (ValueError, io.PbrtexIOError) as exc:   # RenderFolderError: a folder of another rig
        raise click.ClickException(f"configuration {name}: {exc}") from exc
    t1 = time.perf_counter()
    evaluate(data, results, evaluation, out / "renders" / f"{name}-evaluation.json", f"configuration {name}",
             extra_args)
    io.write_json(results / marker, fp)
    t2 = time.perf_counter()
    log(f"{name}: rendered in {t1 - t0:.0f} s, evaluated in {t2 - t1:.0f} s")
    return results, t2 - t0


def evaluate(data: Path, results: Path, evaluation: dict[str, Any], config_path: Path, what: str,
             extra_args: Sequence[str] = ()) -> None:
    """Run ``pbrtex evaluate DATA --out RESULTS --config CONFIG_PATH`` (``evaluation`` written there) in a
    subprocess (``--force --quiet --no-verify`` and ``extra_args``).

    Raises
    ------
    click.ClickException
        When it fails, naming ``what`` and the last line of its error output.
    """
    results.mkdir(parents=True, exist_ok=True)
    config_path.parent.mkdir(parents=True, exist_ok=True)
    io.write_json(config_path, evaluation)
    cmd = [sys.executable, "-m", "pbrtex.cli", "evaluate", str(data), "--out", str(results), "--force",
           "--quiet", "--no-verify", "--config", str(config_path), *extra_args]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or [f"exit status {proc.returncode}"])[-1]
        raise click.ClickException(f"{what}: pbrtex evaluate failed: {last}")


def merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """``a`` updated by ``b``, nested mappings merged key by key (neither is changed)."""
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def results_frame(rows: dict[str, dict[str, float]], thesis: Mapping[str, float],
                  columns: Sequence[str]) -> pd.DataFrame:
    """One row per configuration (in the order of ``rows``), then ``thesis`` (NaN where it has no value);
    the columns ``configuration`` and ``columns``."""
    recs = [{"configuration": n, **v} for n, v in rows.items()]
    recs.append({"configuration": "thesis", **{k: thesis.get(k, math.nan) for k in columns}})
    return pd.DataFrame(recs, columns=["configuration", *columns])


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the file-only Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def parse_ids(text: str) -> list[str]:
    """The non-empty items of a comma-separated option value, stripped."""
    return [t.strip() for t in text.split(",") if t.strip()]


def check_size(size: int) -> None:
    """Raise ``click.BadParameter`` (``--size``) unless ``size`` is a positive multiple of 24."""
    if size <= 0 or size % 24:
        raise click.BadParameter(f"{size} is not a positive multiple of 24", param_hint="--size")


def write_outputs(out: Path, stem: str, frame: pd.DataFrame, markdown: str, figure: Any) -> dict[str, str]:
    """Write ``out/<stem>.csv`` (the frame), ``.md`` (``markdown``) and ``.png`` (``figure``) atomically.

    Returns
    -------
    dict
        File name -> SHA-256 of each file written.
    """
    csv, md, png = out / f"{stem}.csv", out / f"{stem}.md", out / f"{stem}.png"
    with io.atomic_path(csv) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.6g")
    with io.atomic_path(md) as tmp:
        tmp.write_text(markdown, encoding="utf-8")
    with io.atomic_path(png) as tmp:
        figure.savefig(tmp, format="png", dpi=110)
    return {p.name: io.sha256_file(p) for p in (csv, md, png)}
