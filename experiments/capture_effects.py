"""What each capture effect does to every stage, on the small rigs (docs/EFFECTS.md).

Renders and evaluates a few variants of the small 96-px rigs, each switching
one capture effect on, and prints one table of the numbers docs/EFFECTS.md
discusses: the photometric-stereo and prediction errors of thesis Table 6.1
(mean ΔE² of tB vs BB over the full view, tB vs imaAB over the A view), the
overall texture and illuminant rates of Tables 6.7 and 6.8, the appendix A
tilt error (Table A.1) and the CPS normal error against ground truth
(experiment ``truth.cps``: angular error, shadow recall / precision, and
highlight recall / precision where the render has specular truth), per group
and overall; then the same per texture for the relief rig.

Variants (``--only`` picks some):

``default``        ``scenes/default.toml``: the ideal linear float rig;
``camera``         the default rig with the ``[sensor]`` table of
                   ``scenes/thesis_camera.toml`` (8-bit sRGB, 15 ke⁻ shot noise,
                   10 e⁻ read noise, halogen channel gains);
``quantise``       only its 8-bit sRGB encoding (no noise, no channel gains);
``noise``          only its noise and channel gains (float output);
``camera_cos4``    the camera plus cos⁴ vignetting at the rig's 30° field of view;
``relief``         ``scenes/relief.toml`` (T26–T29 with T1, T2), ideal;
``relief_camera``  the relief rig with the thesis camera;
``specular``       the default rig with a glossy coating on every texture
                   (``[specular]``: dichromatic, weight 1, GGX α 0.2, ior 1.5);
``specular_rough`` the same with a rougher coating (GGX α 0.4);
``path``           the default rig with inter-reflections (``integrator =
                   "path"``, ``max_depth = 4``: up to two bounces);
``lamps``          the default rig with point lamps at 5 world units from the
                   view centre (5.2 A-view widths, 2.6 C-view widths) and their
                   flat fields, evaluated with the flat-field correction
                   (``flatfield = "common"``, the default);
``lamps_raw``      the same dataset evaluated without the correction
                   (``flatfield = "none"``);
``colour``         the default rig with differently coloured lamps (channel
                   mean 1), which the evaluation divides out;
``default_d28``    the default render evaluated like these six (GLCM
                   distances up to 28 instead of 31, :data:`SHORT_GLCM`), their
                   baseline.

Each variant renders into ``OUT/<variant>`` (resumable: a finished render is
reused; ``lamps_raw`` reuses ``OUT/lamps``) and is evaluated into
``OUT/<variant>-results`` with ``pbrtex evaluate --force``.  A variant takes
about 1.5–3 minutes on 2 cores (``specular`` and ``path`` render two and
three times per image).

Usage::

    python experiments/capture_effects.py --out runs/effects [--only default,camera] [--workers 1]
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import click
import pandas as pd

from pbrtex import renderjobs
from pbrtex.rig import load_rig

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def _camera() -> dict:
    with open(SCENES / "thesis_camera.toml", "rb") as fh:
        return dict(tomllib.load(fh)["sensor"])


#: Lamp colours of the ``colour`` variant: halogen-like and filtered lamps, channel mean 1.
COLOURS = {"0": [1.2, 1.0, 0.8], "90": [0.9, 1.0, 1.1], "180": [1.1, 1.05, 0.85], "270": [1.0, 1.1, 0.9]}

#: GLCM distances of the specular, path, lamps and colour evaluations: the thesis' 1, 4, ..., 28 (the default
#: evaluation adds 31 on the 32-px sub-images of the 96-px rigs, where an offset of (±31, ±31) leaves a single
#: pixel pair, and one pixel that photometric stereo could not reconstruct empties the co-occurrence matrix and
#: stops the recognition experiments; with highlights 2-3 % of the pixels of some textures are such pixels).
SHORT_GLCM = {"recognition": {"distances": list(range(1, 29, 3))}}

#: Evaluation config per variant (None: the defaults).
CONFIGS: dict[str, dict | None] = {"specular": SHORT_GLCM, "specular_rough": SHORT_GLCM, "path": SHORT_GLCM,
                                   "lamps": SHORT_GLCM, "colour": SHORT_GLCM}

#: Variants that evaluate another variant's render: name → (render, evaluation config).
EVALUATIONS = {"default_d28": ("default", SHORT_GLCM),
               "lamps_raw": ("lamps", {**SHORT_GLCM, "flatfield": "none"})}


def variants() -> dict[str, tuple[Path, dict]]:
    """Variant name → (rig file, overrides)."""
    cam = _camera()
    quant = {k: cam[k] for k in ("exposure", "bits", "gamma")}
    noise = {k: cam[k] for k in ("exposure", "gain", "read_noise", "gain_rgb")}
    d, r = SCENES / "default.toml", SCENES / "relief.toml"
    return {
        "default": (d, {}),
        "camera": (d, {"name": "default_camera", "sensor": cam}),
        "quantise": (d, {"name": "default_quantise", "sensor": quant}),
        "noise": (d, {"name": "default_noise", "sensor": noise}),
        "camera_cos4": (d, {"name": "default_camera_cos4", "sensor": {**cam, "vignetting": "cos4"}}),
        "relief": (r, {}),
        "relief_camera": (r, {"name": "relief_camera", "sensor": cam}),
        "specular": (d, {"name": "default_specular", "specular": {"model": "dichromatic", "weight": 1.0,
                                                                  "roughness": 0.2, "ior": 1.5}}),
        "specular_rough": (d, {"name": "default_specular_rough", "specular": {"model": "dichromatic", "weight": 1.0,
                                                                              "roughness": 0.4, "ior": 1.5}}),
        "path": (d, {"name": "default_path", "integrator": "path", "max_depth": 4}),
        "lamps": (d, {"name": "default_lamps", "lamps": {"kind": "point", "distance": 5.0}}),
        "colour": (d, {"name": "default_colour", "lamps": {"colours": COLOURS}}),
    }


def _read(res: Path, name: str) -> pd.DataFrame:
    return pd.read_csv(res / f"{name}.csv")


def summary(res: Path) -> dict[str, float]:
    """The headline numbers of one results folder."""
    out: dict[str, float] = {}
    t61 = _read(res, "table_6_1").set_index("approach")
    for ap in ("tB vs BB", "tB vs imaAB"):
        for g in ("isotropic", "directional", "rough", "overall"):
            if f"{g}_avg" in t61.columns:
                out[f"{ap} [{g}]"] = float(t61.loc[ap, f"{g}_avg"])
    for tab, label in (("table_6_7", "6.7"), ("table_6_8", "6.8")):
        t = _read(res, tab).set_index("texture")
        for c in ("best_texture", "best_illuminant", "model_texture", "model_illuminant", "naive_texture"):
            out[f"{label} {c} %"] = float(t.loc["Overall", c])
    a1 = _read(res, "table_A_1").set_index("measure")
    for g in ("isotropic", "overall"):
        out[f"A.1 tilt error deg [{g}]"] = float(a1.loc["mean_abs_error_deg", f"{g}_avg"])
    tc = _read(res, "table_truth_cps")
    for dist in ("A", "B", "C"):
        row = tc[(tc.distance == dist) & (tc.measure == "angular_error_deg")].iloc[0]
        out[f"truth.cps angle deg {dist} [overall]"] = float(row["overall_avg"])
    for m in ("shadow_recall", "shadow_precision", "highlighted_fraction", "highlight_recall",
              "highlight_recall_named", "highlight_precision"):
        row = tc[(tc.distance == "A") & (tc.measure == m)]
        if len(row):
            out[f"truth.cps {m} A [overall]"] = float(row.iloc[0]["overall_avg"])
    return out


def per_texture(res: Path) -> pd.DataFrame:
    """tB vs BB, tB vs imaAB, A.1 error, CPS error at A and the 6.7/6.8 model rates per texture."""
    t = _read(res, "table_6_1_detail")
    cols = {
        "tB vs BB": t[(t.comparison == "tB vs BB") & (t.region == "full")].groupby("texture").mse.mean(),
        "tB vs imaAB": t[t.comparison == "tB vs imaAB"].groupby("texture").mse.mean(),
        "A.1 tilt error deg": _read(res, "table_A_1_detail").set_index("texture")["mean_abs_error_deg"],
    }
    tc = _read(res, "table_truth_cps_detail")
    a = tc[tc.distance == "A"].set_index("texture")
    cols["truth.cps angle deg A"] = a["angular_error_deg"]
    cols["shadowed fraction A"] = a["shadowed_fraction"]
    for tab, label in (("table_6_7", "6.7"), ("table_6_8", "6.8")):
        x = _read(res, tab).set_index("texture")
        cols[f"{label} model texture %"] = x["model_texture"]
        cols[f"{label} model illuminant %"] = x["model_illuminant"]
    df = pd.DataFrame(cols)
    return df.drop(index="Overall", errors="ignore").T


@click.command()
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="folder for the renders and results")
@click.option("--only", default=None, help="comma-separated variants (default: all)")
@click.option("--workers", default=1, show_default=True, help="render worker processes")
def main(out: str, only: str | None, workers: int) -> None:
    """Render and evaluate the variants, then print the comparison (markdown)."""
    table = variants()
    known = list(table) + list(EVALUATIONS)
    names = known if not only else [v.strip() for v in only.split(",") if v.strip()]
    bad = [v for v in names if v not in known]
    if bad:
        raise click.BadParameter(f"unknown variant(s) {bad}; valid: {', '.join(known)}", param_hint="--only")
    root = Path(out)
    rows = {}
    for name in names:
        source, config = EVALUATIONS.get(name, (name, CONFIGS.get(name)))
        rig_path, overrides = table[source]
        rig = load_rig(rig_path, overrides=overrides)
        data, res = root / source, root / f"{name}-results"
        renderjobs.render_dataset(rig, data, workers=workers, progress=False)
        cmd = [sys.executable, "-m", "pbrtex.cli", "evaluate", str(data), "--out", str(res), "--force"]
        if config is not None:
            root.mkdir(parents=True, exist_ok=True)
            cfg = root / f"{name}-config.json"
            cfg.write_text(json.dumps(config))
            cmd += ["--config", str(cfg)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise click.ClickException(f"evaluate {name} failed: {proc.stderr.strip().splitlines()[-1:]}")
        rows[name] = summary(res)
        print(f"{name}: rendered {data}, results {res}", file=sys.stderr)
    print("# Capture effects on the small rigs\n")
    print(pd.DataFrame(rows).to_markdown(floatfmt=".3g"))
    for name in names:
        if name.startswith("relief"):
            print(f"\n## {name}, per texture\n")
            print(per_texture(root / f"{name}-results").to_markdown(floatfmt=".3g"))


if __name__ == "__main__":
    main()
