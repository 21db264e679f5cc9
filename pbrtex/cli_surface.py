"""``pbrtex surface``: the surface photometric stereo recovers from a dataset, written as a texture.

Runs the photometric stereo the evaluation runs (:meth:`pbrtex.evaluation.Context.cps`: the
photometric images flat-field corrected and divided by their light colours, the region and
saturation masks, the ``cps`` options of ``--config``), integrates the gradient into heights
and fills the albedo (:func:`pbrtex.surface.from_cps`), and writes height, albedo (as
reflectance, :func:`pbrtex.surface.reflectance`) and a manifest with
:func:`pbrtex.io.write_surface`.  A catalogue entry naming ``OUT/surface.json`` with the ``file``
generators (:mod:`pbrtex.textures.files`) then renders it in a rig.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from . import datasets, io, surface


@click.command(name="surface")
@click.argument("dataset", type=click.Path(path_type=Path))
@click.option("--texture", required=True, help="Texture id in the dataset.")
@click.option("--distance", required=True, help="Distance label whose photometric images are used.")
@click.option("--out", required=True, type=click.Path(path_type=Path),
              help="Folder to write height.exr, albedo.exr and surface.json into.")
@click.option("--method", default="poisson", show_default=True,
              help="Integration method (pbrtex.surface.METHODS): poisson or frankot_chellappa.")
@click.option("--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Evaluation config JSON (its cps, flatfield and white_radiance keys apply).")
@click.option("--footprint", type=float, default=None,
              help="Pixel footprint (in --units) for a dataset that records none; default the dataset's.")
@click.option("--units", default="world", show_default=True, type=click.Choice(sorted(io.SURFACE_UNITS)),
              help="Unit of the footprint and of the heights written.")
@click.option("--world-unit-m", "world_unit_m", type=float, default=None,
              help="Metres of one world unit (needed with --units m, mm or um).")
def surface_(dataset: Path, texture: str, distance: str, out: Path, method: str, config_path: Path | None,
             footprint: float | None, units: str, world_unit_m: float | None) -> None:
    """Recover the surface of TEXTURE at DISTANCE from DATASET and write it as a texture in OUT."""
    from . import evaluation as ev  # lazy: the evaluation package is large

    surface.check_method(method, "--method")
    io.world_unit(units, world_unit_m)
    ds = datasets.load(dataset)
    if texture not in ds.textures:
        raise ValueError(f"--texture: {texture!r} is not in {dataset}; it has {', '.join(ds.textures)}")
    if distance not in ds.distances(texture):
        raise ValueError(f"--distance: {texture} has no distance {distance!r}; it has "
                         f"{', '.join(ds.distances(texture))}")
    fp = ds.footprint(texture, distance) if footprint is None else footprint
    if fp is None:
        raise ValueError(f"--footprint: {dataset} records no pixel footprint for {texture}/{distance}; give it")
    config: dict[str, Any] = io.read_json_object(config_path, "--config:") if config_path is not None else {}
    ctx = ev.Context(dataset=ds, config=ev.make_config(config), textures=[texture])
    result = ctx.cps(texture, distance)
    rs = surface.from_cps(result, fp, method)
    manifest = io.write_surface(out, rs.height, fp, units, surface.reflectance(rs, ctx.white_radiance),
                                world_unit_m=world_unit_m,
                                source={"dataset": str(Path(dataset).resolve()), "texture": texture,
                                        "distance": distance, "cps_method": result.method, "integration": method,
                                        "valid_fraction": float(rs.valid.mean()), "components": rs.n_components,
                                        "white_radiance": ctx.white_radiance})
    h, w = rs.shape
    click.echo(f"wrote {manifest}: {h} x {w} samples every {fp:g} {units}, {rs.valid.mean():.1%} measured "
               f"(the rest filled), {rs.n_components} component(s)", err=True)
