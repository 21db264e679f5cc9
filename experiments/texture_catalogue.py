"""Table of the texture catalogue (T1–T32) at the thesis scale.

For every texture: group, name, AASR of the sampled surface (spacing 0.005 =
near footprint 0.01 / mesh oversampling 2), AASR of the near-pixel footprint
means of (p, q) (what a perfect photometric stereo at camera A would see),
RMS height, the skewness of the height distribution (third standardised
moment over the samples: > 0 for grains standing on a base, < 0 for pits),
the polar statistic (``slope skew``: the skewness of the slope ∂h/∂θ along the direction θ in
0°, 15°, …, 165° where it is largest in magnitude, and that θ; it flips sign at θ + 180°; far from
0 only on the polar reliefs T30–T32, which a 180° turn changes), and the fraction of the surface in shadow (cast or attached) at elevation
55°, per photometric tilt 0/90/180/270 and their mean: ray-cast on the
rendered mesh by pbrtex.render.probe_surface at 2 × 2 stratified points per
mesh cell (pbrtex.render.truth_pattern positions).  Then the same per group.
``--textures T26,T27`` limits the table to some ids.  Needs Mitsuba.

Usage::

    python experiments/texture_catalogue.py [--size 1024] [--seed 0] [--textures T1,T26] [--sheet catalogue.png]

``--sheet PATH`` also saves a contact sheet: per texture the height (grey),
the albedo and a Lambertian shading at tilt 0° with cast shadows (face
normals and shadows of the mesh at one point per cell).
"""

from __future__ import annotations

import math
import time

import click
import numpy as np
import pandas as pd

from pbrtex import render
from pbrtex import textures as tx
from pbrtex.conventions import aasr, gradient_from_height, light_vector

FOOTPRINT = 0.01
OVERSAMPLING = 2
ELEVATION_DEG = 55.0
PHOTOMETRIC_TILTS_DEG = (0.0, 90.0, 180.0, 270.0)


def _block_mean(a: np.ndarray, k: int) -> np.ndarray:
    n, m = a.shape
    return a[: n - n % k, : m - m % k].reshape(n // k, k, m // k, k).mean(axis=(1, 3))


def skewness(h: np.ndarray) -> float:
    """Third standardised moment of the samples (population moments)."""
    d = np.asarray(h, np.float64).ravel()
    d = d - d.mean()
    return float(np.mean(d ** 3) / np.mean(d ** 2) ** 1.5)


def slope_skew(h: np.ndarray, spacing: float, step_deg: float = 15.0) -> tuple[float, float]:
    """``(skewness, θ in degrees)`` of the slope ∂h/∂θ (periodic central differences) along the
    direction θ in [0°, 180°), in ``step_deg`` steps, where the skewness is largest in magnitude."""
    p, q = gradient_from_height(h, spacing)
    best = (0.0, 0.0)
    for t in np.arange(0.0, 180.0, step_deg):
        g = skewness(math.cos(math.radians(t)) * p + math.sin(math.radians(t)) * q)
        if abs(g) > abs(best[0]):
            best = (g, float(t))
    return best


def probe(s: tx.Surface, lights, per_axis: int) -> dict:
    return render.probe_surface(render.HeightTile.from_surface(s), render.cell_points(s.shape, s.spacing, per_axis), lights)


def measure(tid: str, size: int, seed: int) -> tuple[dict, tx.Surface]:
    spacing = FOOTPRINT / OVERSAMPLING
    t0 = time.perf_counter()
    s = tx.make_surface(tid, (size, size), spacing, seed)
    dt = time.perf_counter() - t0
    p, q = gradient_from_height(s.height, spacing)
    pa, qa = _block_mean(p, OVERSAMPLING), _block_mean(q, OVERSAMPLING)
    e = math.radians(ELEVATION_DEG)
    lit = probe(s, [light_vector(math.radians(t), e) for t in PHOTOMETRIC_TILTS_DEG], 2)["lit"]
    shadow = 1.0 - lit.mean(axis=(1, 2, 3))
    polar, polar_deg = slope_skew(s.height, spacing)
    spec = tx.catalogue()[tid]
    row = {
        "texture": tid,
        "group": spec.group,
        "name": spec.name,
        "generator": f"{spec.height['generator']}/{spec.albedo['generator']}",
        "AASR": aasr(p, q),
        "AASR@A": aasr(pa, qa),
        "rms h": float(s.height.std()),
        "max h": float(s.height.max()),
        "skew h": skewness(s.height),
        "slope skew": polar,
        "at deg": polar_deg,
        **{f"shadow t{t:03.0f}": float(v) for t, v in zip(PHOTOMETRIC_TILTS_DEG, shadow)},
        "shadowed": float(np.mean(shadow)),
        "mean albedo": float(s.albedo.mean()),
        "time [s]": dt,
    }
    return row, s


def contact_sheet(surfaces: list[tx.Surface], path: str, crop: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pbrtex.io import atomic_path

    cols = 5
    rows = math.ceil(len(surfaces) / cols)
    fig, axes = plt.subplots(rows, 3 * cols, figsize=(3 * cols * 1.3, rows * 1.5))
    L = light_vector(0.0, math.radians(ELEVATION_DEG))
    for ax in axes.ravel():
        ax.axis("off")
    for i, s in enumerate(surfaces):
        r, c = divmod(i, cols)
        h = s.height[:crop, :crop]
        alb = s.albedo[:crop, :crop]
        pr = probe(s, L, 1)
        shade = (np.clip(pr["normal"][:, :, 0] @ L, 0, None) * pr["lit"][0, :, :, 0])[:crop, :crop, None] * alb
        for j, (img, title) in enumerate([(h, f"{s.texture} height"), (alb, "albedo"), (shade, "tilt 0°")]):
            ax = axes[r, 3 * c + j]
            ax.imshow(img, cmap="gray" if img.ndim == 2 else None,
                      vmin=0 if img.ndim == 3 else None, vmax=1 if img.ndim == 3 else None,
                      interpolation="nearest")
            ax.set_title(title, fontsize=6)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=150, format="png")
    plt.close(fig)


@click.command()
@click.option("--size", default=1024, show_default=True, help="tile samples per side")
@click.option("--seed", default=0, show_default=True)
@click.option("--sheet", type=click.Path(dir_okay=False), default=None, help="save a contact-sheet PNG here")
@click.option("--crop", default=200, show_default=True, help="samples per side shown on the sheet")
@click.option("--textures", default=None, help="comma-separated texture ids (default: the whole catalogue)")
def main(size: int, seed: int, sheet: str | None, crop: int, textures: str | None) -> None:
    """Print the catalogue table (markdown) and the per-group summary."""
    cat = tx.catalogue()
    ids = list(cat) if not textures else [t.strip() for t in textures.split(",") if t.strip()]
    unknown = [t for t in ids if t not in cat]
    if unknown:
        raise click.BadParameter(f"unknown texture id(s) {unknown}; valid: {', '.join(cat)}", param_hint="--textures")
    rows, surfaces = [], []
    for tid in ids:
        row, s = measure(tid, size, seed)
        rows.append(row)
        if sheet:
            surfaces.append(s)
    df = pd.DataFrame(rows)
    print(f"# Texture catalogue: {size}x{size} samples, spacing {FOOTPRINT / OVERSAMPLING} "
          f"(tile {size * FOOTPRINT / OVERSAMPLING:g} world units), seed {seed}, elevation {ELEVATION_DEG:g} deg\n")
    print(df.to_markdown(index=False, floatfmt=".3f"))
    g = df.groupby("group", sort=False).agg(
        n=("texture", "size"), AASR_min=("AASR", "min"), AASR_max=("AASR", "max"),
        AASR_A_mean=("AASR@A", "mean"), skew_min=("skew h", "min"), skew_max=("skew h", "max"),
        shadowed_mean=("shadowed", "mean"),
        shadowed_min=("shadowed", "min"), shadowed_max=("shadowed", "max"))
    print("\n## Per group\n")
    print(g.to_markdown(floatfmt=".3f"))
    print(f"\nslowest make_surface: {df['time [s]'].max():.2f} s ({df.loc[df['time [s]'].idxmax(), 'texture']})")
    if sheet:
        contact_sheet(surfaces, sheet, crop)
        print(f"contact sheet: {sheet}")


if __name__ == "__main__":
    main()
