"""The light's axis (tilt modulo 180°) from one image, over a dataset's test images (issue 21).

Runs the registered axis estimators (:data:`pbrtex.registry.TILT_ESTIMATORS`, kind ``"axis"``;
:mod:`pbrtex.tilt`) on every test image of every texture and distance, against the image's
recorded tilt, inside the dataset's region mask.  Per texture group (isotropic / directional /
rough) and distance, and per texture: the mean axis error (mod 180°), the share within 10° and
20°, the mean anisotropy ``b/a`` (the confidence), the share called identifiable and the mean
error of those.  Prints the group table and writes ``tilt_axis_images.csv`` (one row per image and
estimator), ``tilt_axis_groups.csv``, ``tilt_axis_textures.csv`` and ``tilt_axis.md`` to --out.

``--sense NAME`` (a registered sense estimator, e.g. ``skew_sense``) also decides the sense: the
photometric set at each texture's nearest distance is solved (:func:`pbrtex.cps.solve`) and
predicted to the farther distances (:func:`pbrtex.predict.direct`) under the candidate τ and
τ + 180°, with τ the recorded tilt (``axis=truth``: the sense is right when it is +1) and τ the
first axis estimator's estimate (``axis=estimated``: right when the tilt it implies is within 90°
of the recorded one).  Per texture and distance: the share decided, the share right of those, the
median separation; written to ``tilt_sense.csv`` and appended to ``tilt_axis.md``.

Usage::

    .venv/bin/python experiments/tilt_axis.py DATASET --out DIR [--estimators a,b] [--role test]
        [--option key=value ...] [--sense skew_sense]

``--option`` passes keyword options to every estimator (``normalisation=log``, ``clip=none``,
``sigma=1``); values are parsed as numbers where they can be.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

from pbrtex import datasets, tilt
from pbrtex.registry import TILT_ESTIMATORS

GROUPS = ("isotropic", "directional", "rough")


def _value(text: str):
    if text.lower() == "none":
        return None
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


def _options(pairs: list[str]) -> dict:
    out = {}
    for p in pairs:
        key, sep, val = p.partition("=")
        if not sep or not key:
            raise SystemExit(f"tilt_axis.py: error: --option expects key=value, got {p!r}")
        out[key] = _value(val)
    return out


def run(ds: datasets.Dataset, estimators: list[str], role: str, options: dict) -> list[dict]:
    """One row per (estimator, texture, distance, image)."""
    rows = []
    for texture in ds.textures:
        group = ds.group(texture) or "unknown"
        for distance in ds.distances(texture):
            region = ds.region_mask(texture, distance)
            for elevation_deg, tilt_deg in ds.images(texture, distance, role):
                image = ds.image(texture, distance, tilt_deg, elevation_deg)
                for name in estimators:
                    e = TILT_ESTIMATORS.get(name).fn(image, region, **options)
                    rows.append(dict(estimator=name, texture=texture, group=group, distance=distance,
                                     elevation_deg=elevation_deg, tilt_deg=tilt_deg,
                                     axis_deg=float(np.degrees(e.tilt)),
                                     error_deg=float(np.degrees(tilt.axis_error(e.tilt, np.radians(tilt_deg)))),
                                     anisotropy=e.anisotropy, stderr_deg=float(np.degrees(e.stderr)),
                                     identifiable=e.identifiable))
    return rows


def run_sense(ds: datasets.Dataset, axis_name: str, sense_name: str, role: str, options: dict) -> list[dict]:
    """Sense decisions against predictions from the nearest distance's photometric set."""
    from pbrtex import cps, predict
    from pbrtex.conventions import light_vector, tilt_difference

    axis_fn, sense_fn = TILT_ESTIMATORS.get(axis_name).fn, TILT_ESTIMATORS.get(sense_name).fn
    rows = []
    for texture in ds.textures:
        dists = ds.distances(texture)
        near = dists[0]
        ph = ds.images(texture, near, "photometric")
        if len(ph) < 3:
            continue
        result = cps.solve(np.stack([ds.image(texture, near, t, e) for e, t in ph]),
                           np.stack([ds.light(texture, near, t, e) for e, t in ph]))
        for far in dists[1:]:
            ratio, region = ds.ratio(texture, near, far), ds.region_mask(texture, far)
            for elevation_deg, tilt_deg in ds.images(texture, far, role):
                image = ds.image(texture, far, tilt_deg, elevation_deg)
                true, elev = np.radians(tilt_deg), np.radians(elevation_deg)
                axis = axis_fn(image, region, **options).tilt
                for which, tau in (("truth", true), ("estimated", axis)):
                    pa = predict.direct(result, light_vector(tau, elev), ratio)
                    pb = predict.direct(result, light_vector(tau + np.pi, elev), ratio)
                    e = sense_fn(image, pa, pb, region, tilt=tau)
                    implied = tau if e.sense >= 0 else tau + np.pi
                    rows.append(dict(estimator=sense_name, axis=which, texture=texture, group=ds.group(texture),
                                     distance=far, tilt_deg=tilt_deg, candidate_deg=float(np.degrees(tau)),
                                     sense=e.sense, margin=e.margin, separation=e.separation,
                                     right=bool(e.sense != 0 and tilt_difference(implied, true) < np.pi / 2)))
    return rows


def summarise_sense(rows: list[dict]) -> list[dict]:
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault((r["axis"], r["group"], r["texture"], r["distance"]), []).append(r)
    table = []
    for k, rs in out.items():
        decided = [r for r in rs if r["sense"] != 0]
        table.append(dict(axis=k[0], group=k[1], texture=k[2], distance=k[3], n=len(rs),
                          decided=len(decided) / len(rs),
                          right_of_decided=(sum(r["right"] for r in decided) / len(decided)) if decided
                          else float("nan"),
                          median_separation=float(np.median([r["separation"] for r in rs]))))
    return table


def summarise(rows: list[dict], keys: tuple[str, ...]) -> list[dict]:
    """Mean error, shares within 10°/20°, confidence, per value of ``keys``."""
    out: dict[tuple, list[dict]] = {}
    for r in rows:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)

    def order(k: tuple) -> tuple:
        return tuple((GROUPS.index(v) if v in GROUPS else len(GROUPS), str(v)) for v in k)

    summary = []
    for k in sorted(out, key=order):
        rs = out[k]
        err = np.array([r["error_deg"] for r in rs])
        ident = np.array([r["identifiable"] for r in rs])
        summary.append(dict(zip(keys, k), n=len(rs), mean_error_deg=float(err.mean()),
                            within_10=float(np.mean(err <= 10.0)), within_20=float(np.mean(err <= 20.0)),
                            mean_anisotropy=float(np.mean([r["anisotropy"] for r in rs])),
                            mean_stderr_deg=float(np.mean([r["stderr_deg"] for r in rs])),
                            identifiable=float(ident.mean()),
                            mean_error_identifiable_deg=float(err[ident].mean()) if ident.any() else float("nan")))
    return summary


def _fmt(v) -> str:
    if isinstance(v, float):
        return "–" if np.isnan(v) else f"{v:.2f}" if abs(v) < 1.0 else f"{v:.1f}"
    return str(v)


def markdown(table: list[dict]) -> str:
    cols = list(table[0])
    lines = ["| " + " | ".join(cols) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    lines += ["| " + " | ".join(_fmt(r[c]) for c in cols) + " |" for r in table]
    return "\n".join(lines)


def write_csv(path: Path, table: list[dict]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="tilt_axis.py", description=__doc__.split("\n\n")[0])
    ap.add_argument("dataset", type=Path, help="dataset folder (pbrtex-dataset/1)")
    ap.add_argument("--out", type=Path, required=True, help="folder for the CSV and Markdown tables")
    ap.add_argument("--estimators", default=",".join(n for n, e in TILT_ESTIMATORS.items() if e.kind == "axis"),
                    help="comma-separated registered axis estimators (default: all)")
    ap.add_argument("--role", default="test", help="image role to evaluate (default: test)")
    ap.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                    help="keyword option for the estimators (repeatable)")
    ap.add_argument("--sense", default=None, metavar="NAME",
                    help="also decide the sense with this registered sense estimator (needs photometric images)")
    args = ap.parse_args(argv)
    names = [n for n in args.estimators.split(",") if n]
    TILT_ESTIMATORS.check(names, "--estimators")
    bad = [n for n in names if TILT_ESTIMATORS.get(n).kind != "axis"]
    if bad:
        ap.error(f"--estimators: not axis estimators: {', '.join(bad)}")
    if args.sense is not None:
        TILT_ESTIMATORS.check([args.sense], "--sense")
        if TILT_ESTIMATORS.get(args.sense).kind != "sense":
            ap.error(f"--sense: {args.sense} is not a sense estimator")
    ds = datasets.load(args.dataset)
    rows = run(ds, names, args.role, _options(args.option))
    if not rows:
        ap.error(f"{args.dataset}: no images of role {args.role!r}")
    groups = summarise(rows, ("estimator", "group", "distance"))
    textures = summarise(rows, ("estimator", "group", "texture", "distance"))
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "tilt_axis_images.csv", rows)
    write_csv(args.out / "tilt_axis_groups.csv", groups)
    write_csv(args.out / "tilt_axis_textures.csv", textures)
    opts = ", ".join(args.option) or "defaults"
    md = (f"# Light axis from one image\n\nDataset `{args.dataset}`, role `{args.role}`, options: {opts}.  "
          "Errors modulo 180°, in degrees; `identifiable`: share of images the estimator calls "
          "identifiable.\n\n## Per group and distance\n\n" + markdown(groups)
          + "\n\n## Per texture and distance\n\n" + markdown(textures) + "\n")
    print(markdown(groups))
    if args.sense is not None:
        sense_rows = run_sense(ds, names[0], args.sense, args.role, _options(args.option))
        if sense_rows:
            write_csv(args.out / "tilt_sense_images.csv", sense_rows)
            table = summarise_sense(sense_rows)
            write_csv(args.out / "tilt_sense.csv", table)
            md += (f"\n## Sense ({args.sense}; axis: the recorded tilt or {names[0]})\n\n"
                   "`decided`: share not answered 0 (not identifiable); `right_of_decided`: share of those "
                   "whose implied tilt is within 90° of the recorded one.\n\n" + markdown(table) + "\n")
            print()
            print(markdown(table))
    (args.out / "tilt_axis.md").write_text(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
