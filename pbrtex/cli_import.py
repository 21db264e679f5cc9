"""``pbrtex import``: convert a real photometric image database into a pbrtex dataset.

The format of the database folder is specified in ``docs/IMPORT.md``; the
work is done by :mod:`pbrtex.importer`.  Bad input raises
:class:`pbrtex.importer.DatabaseError` (a ``ValueError``), which the command
group prints as one line ``pbrtex: error: ...`` with exit status 2.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from . import importer


@click.command(name="import")
@click.argument("src", type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), default=None,
              help="Dataset folder to create (required unless --dry-run).")
@click.option("--mapping", type=click.Path(path_type=Path), default=None,
              help="TOML file describing the database's own file naming; builds the index instead of SRC/index.csv.")
@click.option("--gamma", default="srgb", show_default=True,
              help="Transfer function of 8/16-bit images: srgb, linear or a number g (linear = V**g).")
@click.option("--bits", type=click.Choice(["8", "16"]), default="8", show_default=True,
              help="Declared bit depth of the integer images; every PNG/TIFF/JPEG must have it.")
@click.option("--photometric-tilts", default="0,90,180,270", show_default=True,
              help="Tilts (degrees) of the photometric set; every texture/distance needs all of them.")
@click.option("--reference-tilts", default="10,100,190,280", show_default=True,
              help="Tilts (degrees) whose images get the role 'reference' instead of 'test' ('' for none).")
@click.option("--photometric-elevation", type=float, default=None,
              help="Elevation (degrees) of the photometric set, if the database has several.")
@click.option("--distances", default=None,
              help="Camera distance per label, e.g. A=1,B=1.5,C=2 (default: SRC/distances.csv, else A=1,B=1.5,C=2).")
@click.option("--flatfield-normalise", type=click.Choice(["common", "per-light"]), default="common",
              show_default=True, help="Normalise flat fields (or lights.csv intensities) by the photometric "
                                      "lights' mean (equalises the lights) or each by its own mean (spatial "
                                      "correction only).")
@click.option("--white-balance/--no-white-balance", default=False, show_default=True,
              help="Divide each flat-fielded (or intensity-corrected) image by its light colour instead of "
                   "recording the colour in the manifest (pbrtex evaluate divides by it then).")
@click.option("--max-light-deviation", "max_light_deviation_deg", type=float, default=20.0, show_default=True,
              help="Largest angle (degrees) between a measured light (lights.csv) and its nominal angles.")
@click.option("--write-index", type=click.Path(path_type=Path), default=None,
              help="Also write the index used (e.g. the one a --mapping built) to this CSV file, first.")
@click.option("--dry-run", is_flag=True, help="Validate everything and print a summary; write no dataset.")
@click.option("--force", is_flag=True, help="Replace an existing pbrtex dataset at --out.")
def import_(src: Path, out: Path | None, mapping: Path | None, gamma: str, bits: str, photometric_tilts: str,
            reference_tilts: str, photometric_elevation: float | None, distances: str | None,
            flatfield_normalise: str, white_balance: bool, max_light_deviation_deg: float, write_index: Path | None,
            dry_run: bool, force: bool) -> None:
    """Convert the real-format database SRC (index.csv + images) into a pbrtex dataset.

    Images are decoded to linear RGB, flat-fielded if SRC/flatfield.csv exists
    (or divided by calibrated intensities, lights.csv r, g, b), and written as EXR in the pbrtex layout with a manifest; nothing is written
    unless the whole database validates.  See docs/IMPORT.md.
    """
    if out is None and not dry_run:
        raise click.UsageError("give --out DATASET (or --dry-run to only validate)")
    options = importer.ImportOptions(
        gamma=importer.parse_gamma(gamma), bits=int(bits),
        photometric_tilts_deg=importer.parse_tilts(photometric_tilts, "--photometric-tilts"),
        reference_tilts_deg=importer.parse_tilts(reference_tilts, "--reference-tilts"),
        photometric_elevation_deg=photometric_elevation,
        distances=None if distances is None else importer.parse_distances(distances),
        flatfield_normalise=flatfield_normalise, max_light_deviation_deg=max_light_deviation_deg,
        white_balance=white_balance,
    ).checked()
    if out is not None:
        importer.check_destination(out, force, protect=[src])
    rows, mapping_cfg = importer.load_rows(src, mapping)
    if write_index is not None:
        importer.write_index(rows, write_index)
        click.echo(f"wrote index of {len(rows)} rows to {write_index}", err=True)
    plan = importer.plan_import(src, options, rows=rows)
    if mapping_cfg is not None:
        plan.config.update(mapping_cfg)
    click.echo(f"validated {src}: {plan.summary()}", err=True)
    if dry_run:
        return
    assert out is not None
    with click.progressbar(length=len(plan.images), label="importing", file=sys.stderr) as bar:
        last = [0]

        def progress(done: int, total: int) -> None:
            bar.update(done - last[0])
            last[0] = done

        ds = importer.write_plan(plan, out, force=force, progress=progress)
    click.echo(f"wrote {out}: {len(ds.manifest['files'])} images of {len(ds.textures)} textures")


@click.command(name="export")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--out", "out", type=click.Path(path_type=Path), required=True,
              help="Database folder to create (index.csv, distances.csv, lights.csv, masks.csv, images).")
@click.option("--bits", type=click.Choice(["8", "16"]), default="8", show_default=True, help="Bit depth of the files.")
@click.option("--gamma", default="srgb", show_default=True, help="Encoding: srgb, linear or a number g (V = linear**(1/g)).")
@click.option("--format", "fmt", type=click.Choice(["png", "tiff"]), default="png", show_default=True)
@click.option("--force", is_flag=True, help="Replace an existing real-format database at --out.")
def export(dataset: Path, out: Path, bits: str, gamma: str, fmt: str, force: bool) -> None:
    """Write the pbrtex DATASET as a real-format database (the inverse of ``pbrtex import``)."""
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        dst = importer.export_database(dataset, out, bits=int(bits), gamma=importer.parse_gamma(gamma), fmt=fmt,
                                       force=force)
    for w in caught:
        click.echo(f"pbrtex: warning: {w.message}", err=True)
    click.echo(f"wrote {dst}")
