"""``pbrtex render``: render a rig into a dataset folder (docs/DESIGN.md §3 layout)."""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path
from typing import Any

import click


@click.command("render")
@click.argument("rig", required=False, type=click.Path(dir_okay=False))
@click.option("--out", "out", required=True, type=click.Path(file_okay=False),
              help="Dataset folder to write (created; an interrupted render of the same rig resumes).")
@click.option("--textures", default=None, metavar="T1,T5",
              help="Comma-separated texture ids (default: the rig's).")
@click.option("--variant", type=click.Choice(["auto", "llvm_ad_rgb", "scalar_rgb"]), default=None,
              help="Mitsuba variant (default: the rig's; auto = llvm, falling back to scalar).")
@click.option("--seed", type=int, default=None, help="Master seed (default: the rig's).")
@click.option("--catalogue", default=None, type=click.Path(dir_okay=False), metavar="TEXTURES.toml",
              help="Texture catalogue to read the textures from, relative to the current folder (default: the "
                   "rig's catalogue key, else the packaged catalogue; copy it and add entries, e.g. file textures).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes, each rendering whole (texture, distance) jobs with "
                   "CPUs/N Dr.Jit threads; 1 renders in this process.  [default: CPUs, at most 4]")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT",
              help="Render the (texture, distance) jobs on this running dask cluster instead of local processes "
                   "(the workers need pbrtex installed, not the output folder: each job returns its files and "
                   "this process writes them).")
@click.option("--force", is_flag=True,
              help="Render into a folder that holds another rig's render (re-rendering every file).")
@click.option("--plugin", "plugins", multiple=True, metavar="MODULE_OR_PATH",
              help="Load a plug-in (a module name or a .py file; repeatable) before reading the rig, so the rig may "
                   "use its capture effect's table; recorded in the manifest's plugins.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def render(rig: str | None, out: str, textures: str | None, variant: str | None, seed: int | None,
           catalogue: str | None, workers: int | None, scheduler: str | None, force: bool,
           plugins: tuple[str, ...], quiet: bool) -> None:
    """Render RIG (a TOML file; default: the small packaged default rig, a copy of scenes/default.toml) into --out."""
    from .registry import load_plugins
    from .render import resolve_variant
    from .renderjobs import default_workers, render_dataset
    from .rig import load_rig

    if scheduler is not None and not scheduler.strip():
        raise ValueError("--scheduler: expected an address tcp://HOST:PORT")
    load_plugins(plugins)
    overrides = {"textures": textures, "variant": variant, "seed": seed, "catalogue": catalogue}
    r = load_rig(rig, overrides)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        active = resolve_variant(r.variant)
    for w in caught:
        click.echo(f"pbrtex: warning: {w.message}", err=True)
    bad = r.misaligned_views()
    if bad:
        click.echo(f"pbrtex: warning: image_size {list(r.image_size)}: the near views do not sit on whole far "
                   f"pixels ({'; '.join(bad)}); predictions compared with the far images will be misaligned by "
                   "a fraction of a pixel (a multiple of 24 px suits ratios 1.5, 2 and 4/3)", err=True)
    manifest, results = render_dataset(r, out, variant=active, workers=workers or default_workers(), force=force,
                                       progress=not quiet and sys.stderr.isatty(), scheduler=scheduler)
    n_img = sum(x.rendered for x in results)
    n_truth = sum(x.truth for x in results)
    skipped = sum(1 for x in results if x.rendered == 0 and x.truth == 0)
    missed = max((x.max_missed for x in results), default=0.0)
    if missed > 0:
        click.echo(f"pbrtex: warning: up to {missed:.1%} of a pixel's truth rays missed the surface "
                   "(mesh smaller than the view?)", err=True)
    click.echo(f"pbrtex render: {n_img} images and {n_truth} truth maps written "
               f"({skipped} of {len(results)} jobs already complete) in {time.perf_counter() - t0:.1f} s; "
               f"manifest {manifest}")
    click.echo(effects_line(manifest))
    for line in truth_error_lines(manifest):
        click.echo(line)


def effects_line(manifest: str | Path) -> str:
    """One line naming the capture effects of a render (its manifest's ``capture_effects``: each active
    effect's method text, in registration order)."""
    from . import io

    m = io.read_json(manifest)
    parts = [e["method"] for e in m.get("capture_effects") or []]
    line = "capture effects: " + ("; ".join(parts) if parts else "none (ideal Lambertian capture)")
    if m.get("plugins"):
        line += f" [plug-ins: {', '.join(m['plugins'])}]"
    return line


def truth_error_lines(manifest: str | Path) -> list[str]:
    """A short summary of the manifest's ``truth_error`` (empty if it has none)."""
    from . import io

    te = io.read_json(manifest).get("truth_error")
    if not isinstance(te, dict) or "lit" not in te:
        return []

    def num(v: Any) -> str:
        return "0" if not v else f"{v:.2g}"

    out = ["truth error (estimated standard error, 0 = exact; median / 99th percentile):"]
    for d, lit in te["lit"].items():
        part = lit.get("partial", {})
        nrm = te.get("normal", {}).get(d, {})
        samp = te.get("sampled_pixels", {}).get(d, 0.0)
        out.append(f"  {d}: lit {num(lit.get('median'))} / {num(lit.get('p99'))}, over the {part.get('n', 0)} "
                   f"partially lit pixel-lights {num(part.get('median'))} / {num(part.get('p99'))}; normal "
                   f"{num(nrm.get('median'))} / {num(nrm.get('p99'))} deg; {samp:.1%} of pixels ray-sampled; "
                   "other maps exact elsewhere")
    return out
