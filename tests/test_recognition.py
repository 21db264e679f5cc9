"""Tests of the recognition experiments (pbrtex.evaluation.recognition).

Fixture: :func:`write_rec_dataset` writes a small dataset in the docs/DESIGN.md §3
layout whose images are exact Lambertian renderings of height fields without
shadows (slopes < tan 55°, local shading only), so CPS and direct prediction
reproduce the captured images: the model-based case then sees the same
features as the best case.  The textures differ in geometry only (one common
albedo): ridges at 0°, 60° and 120° and isotropic bumps.  Ridges change their
appearance strongly with the light's tilt (high contrast lit across them, low
lit along them), so one image at tilt 0° is a poor model of the others
(naive case).  Distance A sees the central half of the surface at one facet
per pixel; B (ratio 2) the whole surface, each pixel the exact mean of 2 × 2
facets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import ndimage

from pbrtex import datasets, io
from pbrtex.conventions import light_vector, normal_from_gradient
from pbrtex.datasets import FORMAT, image_relpath
from pbrtex.evaluation import EvaluationError, collect_tables, make_config, run
from pbrtex.evaluation import recognition as R

ELEV = 55.0
COLOUR = np.array([1.0, 0.85, 0.7])
SIZE = 96  # pixels at A and at B
# B: 3x3 cells; A->B prediction (48 px): 2x2.  Rendered references only where a test asks for them
# (rec_results): they triple the run time of these tiny sets (a scene per texture and distance pair)
CFG = {"recognition": {"subimage_size": 24}, "render_prediction": False}


def _surface(spec: dict, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Gradient (p, q) on an n x n facet grid (facet = 1 length unit; y up).

    ``spec``: ``bumps = (sigma, largest slope[, density])`` — *positive*
    Gaussian bumps at random facets (default density 0.03: a sparse, skewed
    height field) — plus any ``saw = [(angle_deg, period,
    slope), ...]``: sawtooth ridges across the direction ``angle``; ``tile = m``: a surface of
    period m facets (n a multiple of m).  Light from
    τ and τ + 180° gives images of different statistics only for surfaces
    without 180° rotation symmetry (the thesis' symmetric GLCM features cannot
    tell them apart otherwise): hence the sawtooth profiles.
    """
    if "tile" in spec:   # a periodic surface: one tile of that many facets, repeated
        m = int(spec["tile"])
        p, q = _surface({k: v for k, v in spec.items() if k != "tile"}, m, seed)
        return np.tile(p, (n // m, n // m)), np.tile(q, (n // m, n // m))
    rng = np.random.default_rng(seed)
    sigma, top, density = (*spec["bumps"], 0.03)[:3]
    imp = (rng.random((n, n)) < density) * rng.exponential(1.0, (n, n))
    h = ndimage.gaussian_filter(imp, sigma, mode="wrap")
    dh_row, dh_col = np.gradient(h)
    p, q = dh_col, -dh_row
    m = np.hypot(p, q).max()
    s = top / m if m > 0 else 0.0
    p, q = p * s, q * s
    j, i = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    for ang_deg, period, slope in spec.get("saw", ()):
        # sawtooth across the direction ang: rises gently over 3/4 of the period (slope),
        # falls over 1/4 (3 x slope): lit from ang and from ang + 180 deg it looks different
        ang = np.radians(ang_deg)
        u = np.mod(j * np.cos(ang) - i * np.sin(ang) + rng.uniform(0, period), period) / period
        g = np.where(u < 0.75, slope, -3.0 * slope)
        p, q = p + g * np.cos(ang), q + g * np.sin(ang)
    assert np.hypot(p, q).max() < np.tan(np.radians(ELEV)), "fixture surface would self-shadow"
    return p, q


TEXTURES = {
    "T1": ("directional", {"bumps": (1.5, 0.3), "saw": [(0, 10, 0.3)], "albedo": 0.6}),
    "T2": ("directional", {"bumps": (1.5, 0.3), "saw": [(90, 14, 0.3)], "albedo": 0.45}),
    "T3": ("isotropic", {"bumps": (1.2, 0.9), "albedo": 0.7}),
    "T4": ("isotropic", {"bumps": (3.0, 0.3), "saw": [(0, 12, 0.15), (90, 12, 0.15)], "albedo": 0.35}),
}
#: Clearly separable: one geometry, albedos a factor 6 apart.
SEPARABLE = {f"S{k + 1}": ("isotropic", {"bumps": (2.0, 0.8, 0.5), "albedo": a})
             for k, a in enumerate((0.028, 0.167, 1.0))}
#: A painted relief (sawtooth crate, faces toward +x/+y darker): its appearance depends on the tilt
#: in a way the symmetric GLCM features see (light from τ and τ + 180° differ).
RELIEF = {"R1": ("isotropic", {"bumps": (1.5, 0.2), "saw": [(0, 12, 0.15), (90, 12, 0.15)], "albedo": 0.6,
                               "albedo_slope": 1.0})}


def write_rec_dataset(root: Path, *, textures: dict[str, tuple[str, str]] | None = None, size: int = SIZE,
                      test_tilts=tuple(range(0, 360, 30)), reference_tilts=(10, 100, 190, 280),
                      photometric_tilts=(0, 90, 180, 270), distances=("A", "B"),
                      drop: tuple[tuple[str, str, int], ...] = (), nan_cell: tuple[str, str, int] | None = None) -> Path:
    """Write the dataset described in the module docstring; returns ``root``.

    ``textures``: id -> (group, spec of :func:`_surface` plus ``albedo`` and optionally ``seed`` and
    ``rot90`` (quarter turns)); ``drop``: (texture, distance, tilt) images
    left out; ``nan_cell``: (texture, distance, tilt) whose top-left quarter is NaN.
    """
    root = Path(root)
    textures = textures or TEXTURES
    n = 2 * size
    tilts = sorted(set(test_tilts) | set(reference_tilts) | set(photometric_tilts))
    records, meta = [], {}
    for ti, (tex, (group, spec)) in enumerate(textures.items()):
        meta[tex] = {"group": group}
        p, q = _surface(spec, n, seed=spec.get("seed", 10 + ti))
        for _ in range(spec.get("rot90", 0)):   # turn the surface by 90° counter-clockwise (world and display)
            p, q = np.rot90(-q), np.rot90(p)    # ∇(h∘R⁻¹) = R ∇h, R (p, q) = (−q, p)
        # albedo, optionally darker on faces sloping toward +x and +y (a painted relief: the one
        # cue the symmetric GLCM features of the thesis can use to tell light from τ and τ + 180°)
        rho = spec["albedo"] * (1.0 - spec.get("albedo_slope", 0.0) * (p + q))
        b = (rho[..., None] * COLOUR)[..., None] * normal_from_gradient(p, q)[:, :, None, :]  # (n, n, 3, 3)
        views = {"A": b[size // 2: size // 2 + size, size // 2: size // 2 + size],
                 "B": b.reshape(size, 2, size, 2, 3, 3).mean(axis=(1, 3))}
        for d in distances:
            k = {"A": 1.0, "B": 2.0}[d]
            for t in tilts:
                if (tex, d, t) in drop:
                    continue
                img = np.einsum("hwcx,x->hwc", views[d], light_vector(np.radians(t), np.radians(ELEV)))
                if nan_cell == (tex, d, t):
                    img[: size // 2, : size // 2] = np.nan
                rel = image_relpath(tex, d, np.radians(ELEV), np.radians(t))
                io.write_exr(root / rel, {"RGB": img})
                roles = [r for r, s in (("photometric", photometric_tilts), ("test", test_tilts),
                                        ("reference", reference_tilts)) if t in s]
                records.append({"path": rel, "kind": "image", "texture": tex, "group": group, "distance": d,
                                "camera_distance": k, "footprint": k, "elevation_deg": ELEV,
                                "tilt_deg": float(t), "roles": roles})
    manifest = {"format": FORMAT, "source": "test-fixture", "config": {"irradiance": float(np.pi)},
                "seeds": {}, "versions": {}, "variant": None, "textures": meta, "files": records}
    io.write_json(root / "manifest.json", manifest)
    return root


IDS = ["6.4.1", "6.4.2", "6.4.3", "6.4.4", "A.4.1", "A.4.2"]


# Bounds derived from the sampling, not from observed results (the sub-images of one image are not
# independent, which the 4-sigma margins absorb):
def above_chance(n: int, p0: float, z: float = 4.0) -> float:
    """Percent correct a guesser that is right with probability ``p0`` exceeds with probability
    < 3e-5 over ``n`` tests: ``100 (p0 + z sqrt(p0 (1 − p0) / n))`` (normal approximation of the
    binomial)."""
    return 100 * (p0 + z * np.sqrt(p0 * (1 - p0) / n))


def below_chance_tilt_error(n: int, z: float = 4.0) -> float:
    """Mean absolute tilt error (degrees) a uniformly random estimate stays above with probability
    > 1 − 3e-5 over ``n`` tests: its error is uniform on [0°, 180°] (mean 90°, sd 180°/√12)."""
    return 90.0 - z * (180 / np.sqrt(12)) / np.sqrt(n)


def mcnemar_z(right_a: np.ndarray, right_b: np.ndarray) -> float:
    """Paired z statistic of case a being right more often than case b on the same tests (McNemar):
    (n_ab − n_ba) / sqrt(n_ab + n_ba), ~ N(0, 1) when both are equally accurate."""
    ab = int(np.sum(right_a & ~right_b))
    ba = int(np.sum(right_b & ~right_a))
    return (ab - ba) / np.sqrt(max(ab + ba, 1))


@pytest.fixture(scope="module")
def rec_dataset(tmp_path_factory) -> Path:
    return write_rec_dataset(tmp_path_factory.mktemp("rec") / "ds")


@pytest.fixture(scope="module")
def rec_results(rec_dataset):
    res = run(datasets.load(rec_dataset), IDS, config={**CFG, "render_prediction": True})
    return res, collect_tables(res)


# ------------------------------------------------------------------ pure helpers

def test_subimage_grid_thesis_and_small_rigs():
    cells = R.subimage_grid((400, 400), 133)
    assert len(cells) == 9 and cells[0] == (0, 0) and cells[-1] == (266, 266)
    assert R.subimage_grid((96, 96), 32) == [(r, c) for r in (0, 32, 64) for c in (0, 32, 64)]
    # A->B prediction of a 400-px image at ratio 1.5: 266 px, 2x2 cells, centred
    assert R.subimage_grid((266, 266), 133) == [(0, 0), (0, 133), (133, 0), (133, 133)]
    assert R.subimage_grid((70, 50), 20) == [(5, 5), (5, 25), (25, 5), (25, 25), (45, 5), (45, 25)]
    with pytest.raises(ValueError, match="smaller than one 32x32"):
        R.subimage_grid((20, 40), 32)


def test_default_size_and_distances():
    assert R.default_subimage_size((400, 400)) == 133
    assert R.default_subimage_size((96, 96)) == 32
    assert R.glcm_distances(133) == tuple(range(1, 59, 3))  # all 20 thesis distances
    assert R.glcm_distances(32) == tuple(range(1, 32, 3))   # 1 .. 31
    with pytest.raises(ValueError, match=r"\[40\] do not fit in the 32-px"):
        R.glcm_distances(32, [1, 40])
    with pytest.raises(ValueError, match="too small"):
        R.glcm_distances(1)


def test_confusion_counts():
    m = R.confusion(["a", "a", "b", "c"], ["a", "b", "b", "a"], ["a", "b", "c"])
    np.testing.assert_array_equal(m, [[1, 1, 0], [0, 1, 0], [1, 0, 0]])
    with pytest.raises(ValueError, match="'d' is not one of the classes"):
        R.confusion(["a"], ["d"], ["a", "b"])


def test_tilt_error_table_sample_std_reproduces_thesis_overall():
    # Thesis Table A.1: 10 isotropic textures 5.96 ± 1.85, 5 anisotropic 59.61 ± 22.57 (sample std)
    # give overall 23.84 ± 28.86 only with ddof = 1: build per-texture errors with those moments.
    def vals(mean, sd, n):
        z = np.linspace(-1, 1, n)
        z = (z - z.mean()) / z.std(ddof=1)
        return mean + sd * z
    iso, ani = vals(5.96, 1.85, 10), vals(59.61, 22.57, 5)
    per = pd.DataFrame({"appendix_group": ["isotropic"] * 10 + ["anisotropic"] * 5,
                        "mean_abs_error_deg": np.r_[iso, ani], "rms_error_deg": np.r_[iso, ani]})
    row = R.tilt_error_table(per).iloc[0]
    assert row["measure"] == "mean_abs_error_deg"
    np.testing.assert_allclose([row["isotropic_avg"], row["isotropic_std"], row["anisotropic_avg"],
                                row["anisotropic_std"]], [5.96, 1.85, 59.61, 22.57])
    np.testing.assert_allclose([row["overall_avg"], row["overall_std"]], [23.84, 28.86], atol=0.01)


def test_cell_features_mask_and_errors():
    cfg = R.recognition_config({"recognition": {"angles_deg": [0, 90], "features": ["glcm"]}})
    offs = R.features.offsets([1, 4], [0, 90])
    fams = R.recognition_families(cfg, [1, 4])
    assert fams == (("glcm", {"levels": 256, "distances": [1, 4], "angles_deg": [0.0, 90.0],
                              "kinds": ["contrast", "homogeneity", "energy"]}),)
    rng = np.random.default_rng(0)
    img = rng.uniform(0.1, 0.9, (40, 40, 3))
    names, F = R.cell_features(img, [(0, 0), (20, 20)], 20, fams, cfg, 1.0)
    assert F.shape == (2, 12) and names == R.features.feature_names([1, 4], [0, 90])
    lev, ok = R.features.to_levels(img, 256, encoding=cfg.encoding)
    np.testing.assert_allclose(F[1], R.features.cooccurrence_features(lev[20:, 20:], None, offs, 256))
    # NaN pixels take no part: same features as with the explicit mask
    bad = img.copy()
    bad[3:6, 3:9] = np.nan
    valid = np.isfinite(bad).all(-1)
    lev2, _ = R.features.to_levels(bad, 256, encoding=cfg.encoding)
    np.testing.assert_allclose(R.cell_features(bad, [(0, 0)], 20, fams, cfg, 1.0)[1][0],
                               R.features.cooccurrence_features(lev2[:20, :20], valid[:20, :20], offs, 256))
    bad[:20, :20] = np.nan
    with pytest.raises(ValueError, match=r"T9/B at tilt 30.*sub-image 0 at \(row 0, col 0\)"):
        R.cell_features(bad, [(0, 0)], 20, fams, cfg, 1.0, where="T9/B at tilt 30°")
    with pytest.raises(ValueError, match="no valid pixel"):
        R.cell_features(np.full((8, 8, 3), np.nan), None, 8, R.recognition_families(cfg, [1]), cfg, 1.0,
                        where="T9")
    # an offset with no valid pair in a cell (the one pair of offset (19, 19) in a 20-px cell
    # loses its end pixel): NaN features for that offset only, no error
    far = R.features.offsets([19], [45])
    assert (far == [[-19, 19]]).all()
    hole = img.copy()
    hole[0, 19] = np.nan
    wide = (("glcm", {**fams[0][1], "distances": [1, 4, 19], "angles_deg": [0.0, 90.0, 45.0]}),)
    names, G = R.cell_features(hole, [(0, 0), (20, 20)], 20, wide, cfg, 1.0)
    gone = np.array(["d19_a45" in n for n in names])
    assert gone.sum() == 3 and np.isnan(G[0, gone]).all() and np.isfinite(G[0, ~gone]).all()
    assert np.isfinite(G[1]).all()


def test_config_validation():
    assert R.recognition_config({}).levels == 256
    for section, bad, match in (
            ("recognition", {"levels": 1}, "levels"), ("recognition", {"levels": 70000}, "levels"),
            ("recognition", {"grid": [0, 3]}, "grid"), ("recognition", {"nope": 1}, r"unknown key.*'nope'"),
            ("recognition", {"reference_features": "max"}, "reference_features"),
            ("recognition", {"training_tilts_deg": [0, 360]}, "duplicate"),
            ("recognition", {"angles_deg": [30]}, "angles_deg"),
            ("recognition", {"tilt_estimators": ["nope"]}, r"tilt_estimators.*unknown tilt estimator.*'nope'"),
            ("recognition", {"tilt_estimators": ["skew_sense"]}, r"tilt_estimators.*needs an axis estimator"),
            ("recognition", {"tilt_estimators": ["derivative_energy_axis", "lattice_contrast_axis"]},
             r"tilt_estimators.*at most one estimator of kind 'axis'"),
            ("recognition", {"tilt_estimators": "skew_sense"}, r"tilt_estimators.*list of strings"),
            ("appendix", {"patches": [1, 1]}, "patches"), ("appendix", {"x": 1}, r"unknown key.*'x'")):
        with pytest.raises(EvaluationError, match=rf"config\['{section}'\].*{match}"):
            R.recognition_config({section: bad})
        with pytest.raises(EvaluationError, match=rf"config\['{section}'\].*{match}"):
            make_config({section: bad})  # the evaluation config validates both sections


def test_config_sections_in_evaluation_config():
    """``recognition`` and ``appendix`` are evaluation config keys whose defaults are the module's."""
    cfg = make_config({"recognition": {"subimage_size": 24}, "appendix": {"d": 2}})
    assert cfg["recognition"] == {**R.RECOGNITION_DEFAULTS, "subimage_size": 24}
    assert cfg["appendix"] == {**R.APPENDIX_DEFAULTS, "d": 2}
    assert make_config(None)["recognition"] == R.RECOGNITION_DEFAULTS
    rc = R.recognition_config(cfg)
    assert rc.subimage_size == 24 and rc.levels == 256 and rc.appendix["d"] == 2
    with pytest.raises(EvaluationError, match=r"'x_recognition' is now the key 'recognition'"):
        make_config({"x_recognition": {"subimage_size": 24}})


# ------------------------------------------------------------------ experiments

def test_registered_ids():
    from pbrtex.evaluation import EXPERIMENTS
    for i in IDS:
        assert i in EXPERIMENTS


def test_tables_columns_and_rows_exact(rec_results):
    res, tables = rec_results
    assert all(res[i].status == "ran" for i in IDS)
    for name in ("table_6_7", "table_6_8"):
        f = tables[name].frame
        assert list(f.columns) == ["texture", "group", "best_texture", "best_illuminant", "model_texture",
                                   "model_illuminant", "naive_texture", "render_texture", "render_illuminant",
                                   # issue 21: after the thesis' columns, the tilt modulo 180° and the estimators
                                   "best_axis", "best_opposite", "model_axis", "model_opposite", "render_axis",
                                   "render_opposite", "axis_estimate_axis", "axis_identifiable", "sense_right",
                                   "sense_undecided"]
        assert list(f["texture"]) == ["T1", "T2", "T3", "T4", "Overall"]
        assert list(f["group"]) == ["directional"] * 2 + ["isotropic"] * 2 + ["all"]
        vals = f.drop(columns=["texture", "group"]).to_numpy(float)
        assert np.all(np.isfinite(vals)) and np.all((vals >= 0) & (vals <= 100))
    assert list(tables["table_A_1"].frame["measure"]) == ["mean_abs_error_deg", "rms_error_deg", "mean_axis_error_deg",
                                                          "estimator_axis_error_deg"]
    assert list(tables["table_A_1"].frame.columns) == ["measure", "isotropic_avg", "isotropic_std",
                                                       "anisotropic_avg", "anisotropic_std", "overall_avg",
                                                       "overall_std"]
    assert list(tables["table_A_2"].frame["set"]) == ["Isotropic textures", "All textures"]
    # the appendix again with a rendered model: same tables, same tests, the model source noted
    for name in ("table_A_1", "table_A_2"):
        assert list(tables[name + "_render"].frame.columns) == list(tables[name].frame.columns)
        assert "model rendered" in " ".join(tables[name + "_render"].notes)
    a, b = tables["table_A_1_tests_detail"].frame, tables["table_A_1_render_tests_detail"].frame
    assert a[["texture", "tilt_deg", "patch"]].equals(b[["texture", "tilt_deg", "patch"]])
    names = {f.name for r in res.values() for f in r.figures}
    assert {"fig_6_7_confusion", "fig_6_8_confusion", "fig_6_7_tilt_confusion", "fig_6_11",
            "fig_A_5", "fig_A_2"} <= names


def test_protocol_counts_and_notes(rec_results):
    _, tables = rec_results
    d = tables["table_6_7_detail"].frame
    # test tilts: 0..330 step 30 minus the training tilts (multiples of 45) and references: 8 tilts
    assert sorted(d["tilt_deg"].unique()) == [30, 60, 120, 150, 210, 240, 300, 330]
    m = d.loc[d["case"] == "model"]
    assert len(m) == 4 * 8 * 9  # 4 textures x 8 tilts x 9 sub-images
    assert set(d["case"]) == {"best", "model", "naive", "render"}
    # the rendered case follows the model's protocol: same test sub-images, same reference and training counts
    r = d.loc[d["case"] == "render"]
    assert r[["texture", "tilt_deg", "cell"]].reset_index(drop=True).equals(m[["texture", "tilt_deg", "cell"]]
                                                                            .reset_index(drop=True))
    notes = " ".join(tables["table_6_7"].notes)
    assert "sub-images 24x24 px" in notes and "seed 0" in notes
    # the default families, each with its options: GLCM's distances are the thesis' that fit in 24 px
    assert "from the families glcm (" in notes and "; lbp (" in notes and "; gabor (" in notes
    assert "'distances': [1, 4, 7, 10, 13, 16, 19, 22]" in notes
    # model: 4 references x 4 textures; training 3 sub-images x 8 tilts x 4 textures
    assert "model: 16 references, 96 training sub-images" in notes
    assert "render: 16 references, 96 training sub-images" in notes and "renBB" in notes
    # A->B: the 48-px prediction holds 2x2 cells, 3 drawn per training tilt
    assert "model: 16 references, 96 training sub-images" in " ".join(tables["table_6_8"].notes)
    assert "naive reference at tilt 0 deg at A" in " ".join(tables["table_6_8"].notes)


def test_naive_worse_when_lighting_changes_strongly(rec_results):
    _, tables = rec_results
    for name in ("table_6_7", "table_6_8"):
        d = tables[name + "_detail"].frame
        right = {c: d.loc[d["case"] == c].sort_values(["texture", "tilt_deg", "cell"])["texture_correct"].to_numpy(bool)
                 for c in ("best", "model", "naive")}
        n = len(right["model"])
        assert n == 4 * 8 * 9
        o = tables[name].frame.set_index("texture").loc["Overall"]
        # the model and the best case recognise the textures (4 classes: chance 25 %) ...
        assert o["model_texture"] > above_chance(n, 0.25) and o["best_texture"] > above_chance(n, 0.25), name
        # ... and beat the naive case on the same test sub-images beyond sampling noise: the sawtooth
        # ridges look very different lit across or along them, so one image at tilt 0 is a poor model of
        # the others (and across distance it is also at the wrong scale)
        assert mcnemar_z(right["model"], right["naive"]) > 4.0, name
        assert mcnemar_z(right["best"], right["naive"]) > 4.0, name


@pytest.mark.parametrize("seed", [0, 1])
def test_best_and_model_perfect_on_separable_textures(tmp_path_factory, seed):
    root = tmp_path_factory.getbasetemp() / "separable"
    if not (root / "manifest.json").exists():
        write_rec_dataset(root, textures=SEPARABLE)
    tables = collect_tables(run(datasets.load(root), ["6.4.1", "6.4.3"],
                                config={"recognition": {"subimage_size": 24, "seed": seed}, "render_prediction": False}))
    for name in ("table_6_7", "table_6_8"):
        f = tables[name].frame
        assert (f["best_texture"] == 100.0).all() and (f["model_texture"] == 100.0).all(), name


def test_tilt_estimate_well_above_chance(tmp_path):
    root = write_rec_dataset(tmp_path / "relief", textures=RELIEF)
    tables = collect_tables(run(datasets.load(root), ["6.4.2", "6.4.4"], config=CFG))
    for name in ("table_6_7", "table_6_8"):
        o = tables[name].frame.set_index("texture").loc["Overall"]
        n = 8 * 9              # 8 test tilts x 9 sub-images of the one texture (test_protocol_counts_and_notes)
        # chance: 25 % (the nearest of 4 reference tilts)
        assert o["best_illuminant"] > above_chance(n, 0.25) and o["model_illuminant"] > above_chance(n, 0.25), name
    t = tables["table_6_7_tilt"].frame
    assert set(t["case"]) == {"best", "model"} and len(t) == 16


def test_same_best_case_in_both_tables(rec_results):
    _, tables = rec_results
    a, b = tables["table_6_7"].frame, tables["table_6_8"].frame
    pd.testing.assert_series_equal(a["best_texture"], b["best_texture"])
    pd.testing.assert_series_equal(a["best_illuminant"], b["best_illuminant"])


def test_illuminant_counted_against_nearest_reference(rec_results):
    _, tables = rec_results
    d = tables["table_6_7_detail"].frame
    want = {30: 10, 60: 100, 120: 100, 150: 190, 210: 190, 240: 280, 300: 280, 330: 10}
    assert all(want[int(t)] == int(b) for t, b in zip(d["tilt_deg"], d["true_bin_deg"]))
    m = d.loc[d["case"] == "model"]
    assert np.array_equal(m["illuminant_correct"].to_numpy(),
                          (m["predicted_tilt_deg"] == m["true_bin_deg"]).to_numpy())


def test_appendix_a(rec_results):
    _, tables = rec_results
    det = tables["table_A_1_detail"].frame.set_index("texture")
    assert set(det["appendix_group"]) == {"isotropic", "anisotropic"}
    assert list(det["appendix_group"]) == ["anisotropic"] * 2 + ["isotropic"] * 2
    # 12 test tilts x 3 test patches (the default rig's test tilts are all model tilts: virtual model
    # at the model tilts shifted by 15 deg)
    assert (det["n_test"] == 36).all()
    assert "shifted by 15 deg" in " ".join(tables["table_A_1"].notes)
    # isotropic bumps: the tilt follows from the directional contrasts, far better than a random
    # estimate (mean error 90°) over the 36 tests
    assert det.loc["T3", "mean_abs_error_deg"] < below_chance_tilt_error(36)
    a1 = tables["table_A_1"].frame.set_index("measure").loc["mean_abs_error_deg"]
    assert a1["isotropic_avg"] == pytest.approx(det.loc[["T3", "T4"], "mean_abs_error_deg"].mean())
    assert a1["anisotropic_avg"] == pytest.approx(det.loc[["T1", "T2"], "mean_abs_error_deg"].mean())
    a2 = tables["table_A_2"].frame.set_index("set")
    assert a2.loc["All textures", "n_test"] == 4 * 36
    assert a2.loc["All textures", "texture_classification"] > above_chance(4 * 36, 0.25)
    assert a2.loc["Isotropic textures", "n_textures"] == 2


def test_appendix_a_captured_model_with_24_tilts(tmp_path):
    root = write_rec_dataset(tmp_path / "ds24", textures={"T3": TEXTURES["T3"],
                                                          "T1": TEXTURES["T1"]},
                             test_tilts=tuple(range(0, 360, 15)), distances=("A",))
    res = run(datasets.load(root), ["A.4.1"], config=CFG)
    tab = collect_tables(res)
    det = tab["table_A_1_detail"].frame.set_index("texture")
    assert "model captured at tilts ['0', '30'" in " ".join(tab["table_A_1"].notes)
    assert (det["n_test"] == 12 * 3).all()  # thesis: 36 test images per texture
    t = tab["table_A_1_tests_detail"].frame
    assert sorted(t["tilt_deg"].unique()) == list(range(15, 360, 30))
    assert det.loc["T3", "mean_abs_error_deg"] < below_chance_tilt_error(36)


def test_appendix_a_tilt_estimate_turns_with_the_surface(tmp_path):
    """Turning the surface by 90° turns every tilt estimate by 90°: the test images of the turned
    surface at τ + 90° are the turned images at τ, the (virtual) model tilts 15° + 30° k map onto
    themselves, and the 8 directional contrasts onto each other.  A surface of period 48 facets makes
    the 4 quadrants of A (48 px each) identical, so the model patch and the test patches agree too.
    Fails if the virtual model and the captured tests disagree on the tilt convention."""
    spec = {"bumps": (1.5, 0.4), "saw": [(0, 12, 0.2)], "albedo": 0.6, "tile": 48, "seed": 7}
    root = write_rec_dataset(tmp_path / "turn", textures={"T1": ("isotropic", spec),
                                                           "T2": ("isotropic", {**spec, "rot90": 1})},
                             distances=("A",))
    tab = collect_tables(run(datasets.load(root), ["A.4.1"], config=CFG))
    t = tab["table_A_1_tests_detail"].frame
    est = {(r.texture, int(r.tilt_deg) % 360, int(r.patch)): r.predicted_tilt_deg for r in t.itertuples()}
    assert len(est) == 2 * 12 * 3
    spread = []
    for (tex, tilt, patch), e in est.items():
        if tex != "T1":
            continue
        turned = est[("T2", (tilt + 90) % 360, patch)]
        d = (turned - e - 90.0 + 180.0) % 360.0 - 180.0
        assert abs(d) < 0.5, (tilt, patch, e, turned)
        spread.append(abs((est[("T1", tilt, 1)] - e + 180.0) % 360.0 - 180.0))
    assert max(spread) < 0.5          # identical patches give the same estimate
    # and the estimates are not trivially constant
    assert len({round(e) for (tex, _, _), e in est.items() if tex == "T1"}) >= 6


def test_seed_recorded_and_reproducible(rec_dataset):
    ds = datasets.load(rec_dataset)
    cfg = {"recognition": {"subimage_size": 24, "seed": 7}, "render_prediction": False}
    a = collect_tables(run(ds, ["6.4.1"], config=cfg))
    b = collect_tables(run(ds, ["6.4.1"], config=cfg))
    pd.testing.assert_frame_equal(a["table_6_7_detail"].frame, b["table_6_7_detail"].frame)
    assert "seed 7" in " ".join(a["table_6_7"].notes)


# ------------------------------------------------------------------ bad input

def test_distance_larger_than_subimage(rec_dataset):
    with pytest.raises(ValueError, match=r"distance B: GLCM distance\(s\) \[30\] do not fit in the 24-px"):
        run(datasets.load(rec_dataset), ["6.4.1"],
            config={"recognition": {"subimage_size": 24, "distances": [1, 30]}, "render_prediction": False})


def test_images_too_small(tmp_path):
    root = write_rec_dataset(tmp_path / "tiny", size=4, textures={"T1": TEXTURES["T3"]})
    with pytest.raises(ValueError, match=r"T1/B are 4x4 px: too small"):
        run(datasets.load(root), ["6.4.1"])
    with pytest.raises(ValueError, match=r"T1/B are 4x4 px, smaller than the 24-px"):
        run(datasets.load(root), ["6.4.1"], config=CFG)


def test_missing_reference_image_names_class_and_tilt(tmp_path):
    root = write_rec_dataset(tmp_path / "noref", drop=(("T2", "B", 100),))
    with pytest.raises(ValueError, match=r"class T2 has no captured reference image at B for tilt\(s\) \['100°'\]"):
        run(datasets.load(root), ["6.4.1"], config=CFG)


def test_empty_sub_image_names_texture_distance_tilt(tmp_path):
    root = write_rec_dataset(tmp_path / "nan", nan_cell=("T3", "B", 60))
    with pytest.raises(ValueError, match=r"captured image T3/B at tilt 60°, sub-image 0 at \(row 12, col 12\) of 24x24 px: no valid pixel"):
        run(datasets.load(root), ["6.4.1"], config=CFG)


def test_black_texture_virtual_image_has_no_valid_pixel(tmp_path):
    root = write_rec_dataset(tmp_path / "black", textures={"T1": TEXTURES["T3"]})
    ds = datasets.load(root)
    for r in ds.manifest["files"]:  # make T1 black at B: CPS flags every pixel
        io.write_exr(root / r["path"], {"RGB": np.zeros((SIZE, SIZE, 3))}) if r["distance"] == "B" else None
    with pytest.raises(ValueError, match=r"virtual image T1/BB at tilt 10°.*no valid pixel"):
        run(datasets.load(root), ["6.4.1"], config=CFG)


def test_no_test_tilt_left(tmp_path):
    root = write_rec_dataset(tmp_path / "notest", test_tilts=(0, 90, 180, 270), textures={"T1": TEXTURES["T3"]})
    with pytest.raises(ValueError, match=r"T1/B: no test tilt left"):
        run(datasets.load(root), ["6.4.1"], config=CFG)



def _sfs_selected(table) -> list[list[str]]:
    """The features SFS selected per case, read back from a recognition table's notes."""
    import ast
    import re

    return [ast.literal_eval(m.group(1)) for n in table.notes for m in [re.search(r"SFS selected \d+ feature\(s\) (\[.*?\])", n)] if m]


def test_feature_families_from_the_config(tmp_path_factory):
    """``recognition.features`` reaches the classification: with GLCM + LBP the separable textures stay
    perfectly classified and every selected feature carries its family's prefix; LBP alone selects only
    LBP bins; the caption line names the families instead of the thesis' GLCM protocol."""
    root = tmp_path_factory.getbasetemp() / "separable"
    if not (root / "manifest.json").exists():
        write_rec_dataset(root, textures=SEPARABLE)
    both = collect_tables(run(datasets.load(root), ["6.4.1"], config={
        "recognition": {"subimage_size": 24, "features": ["glcm", "lbp"], "feature_options": {"lbp": {"radii": [1, 2]}}},
        "render_prediction": False}))["table_6_7"]
    f = both.frame
    assert (f["best_texture"] == 100.0).all() and (f["model_texture"] == 100.0).all()
    sel = _sfs_selected(both)
    assert sel and all(n.split(":")[0] in ("glcm", "lbp") and ":" in n for case in sel for n in case)
    assert any("from the families glcm" in n and "lbp (" in n for n in both.notes)
    alone = collect_tables(run(datasets.load(root), ["6.4.1"], config={
        "recognition": {"subimage_size": 24, "features": ["lbp"]}, "render_prediction": False}))["table_6_7"]
    sel = _sfs_selected(alone)
    assert sel and all(n.startswith("r") and "p" in n for case in sel for n in case)  # LBP bins: r1p8_u3, ...


# ------------------------------------------------------------------ tilt estimators (issue 21)

def test_tilt_columns_counted_from_the_detail(rec_results):
    """``*_axis`` and ``*_opposite`` of Tables 6.7/6.8 are hand counts over the detail's 1-NN estimates:
    right modulo 180° when the estimate and the true bin differ by 0° or 180°, opposite when by 180°."""
    _, tables = rec_results
    for name in ("table_6_7", "table_6_8"):
        f = tables[name].frame.set_index("texture")
        d = tables[f"{name}_detail"].frame
        for case in ("best", "model", "render"):
            for tex in ("T1", "T3", "Overall"):
                part = d.loc[(d["case"] == case) & ((d["texture"] == tex) | (tex == "Overall"))]
                off = [round(float(p) - float(b)) % 360 for p, b in zip(part["predicted_tilt_deg"], part["true_bin_deg"])]
                assert f.loc[tex, f"{case}_opposite"] == pytest.approx(100 * off.count(180) / len(off)), (name, case, tex)
                assert f.loc[tex, f"{case}_axis"] == pytest.approx(100 * (off.count(0) + off.count(180)) / len(off))
                assert f.loc[tex, f"{case}_illuminant"] == pytest.approx(100 * off.count(0) / len(off))


def test_axis_estimator_column(rec_results):
    """The axis estimator on each test sub-image: counted right exactly when the reference axis (10° or
    100°) nearest to its estimate is the one nearest to the true tilt (hand-worked bins of the 8 test
    tilts); on the shadow-free isotropic bumps T3 (a Lambertian image of an isotropic relief: the
    structure tensor's axis is the light's, pbrtex.tilt) far more often right than the 50 % of an
    axis guessed between the two bins."""
    _, tables = rec_results
    d = tables["table_6_7_detail"].frame
    m = d.loc[d["case"] == "model"]
    axis_bin = {30: 10, 60: 100, 120: 100, 150: 10, 210: 10, 240: 100, 300: 100, 330: 10}
    for r in m.itertuples():
        a = float(r.axis_estimate_deg)
        near = 10 if min(abs(a - 10), 180 - abs(a - 10)) <= min(abs(a - 100), 180 - abs(a - 100)) else 100
        assert bool(r.axis_estimate_right) == (near == axis_bin[int(r.tilt_deg)]), (a, r.tilt_deg)
    # the estimates are the same rows in every case (they do not depend on the references)
    b = d.loc[d["case"] == "best"]
    assert np.array_equal(b["axis_estimate_deg"].to_numpy(), m["axis_estimate_deg"].to_numpy())
    f = tables["table_6_7"].frame.set_index("texture")
    t3 = m.loc[m["texture"] == "T3"]
    assert f.loc["T3", "axis_estimate_axis"] == pytest.approx(100 * t3["axis_estimate_right"].mean())
    assert f.loc["T3", "axis_estimate_axis"] > above_chance(len(t3), 0.5)
    # the sense columns: shares of the same sub-images (decided and right, undecided)
    for tex in ("T1", "T3"):
        part = m.loc[m["texture"] == tex]
        assert f.loc[tex, "sense_undecided"] == pytest.approx(100 * (part["sense"] == 0).mean())
        assert f.loc[tex, "sense_right"] == pytest.approx(100 * part["sense_right"].mean())
        assert f.loc[tex, "sense_right"] + f.loc[tex, "sense_undecided"] <= 100 + 1e-9
    # Table A.1: the appendix's estimate modulo 180° is never further off than the tilt itself
    t = tables["table_A_1_tests_detail"].frame
    assert (t["axis_error_deg"] <= t["abs_error_deg"] + 1e-9).all() and (t["axis_error_deg"] <= 90 + 1e-9).all()
    assert t["axis_error_deg"].to_numpy() == pytest.approx(np.minimum(t["abs_error_deg"], 180 - t["abs_error_deg"]))


def test_no_tilt_estimators_leaves_the_thesis_columns(rec_dataset, rec_results):
    """``tilt_estimators = []``: no estimator columns, and the thesis' columns are the default run's."""
    _, tables = rec_results
    got = collect_tables(run(datasets.load(rec_dataset), ["6.4.1"],
                             config={**CFG, "recognition": {**CFG["recognition"], "tilt_estimators": []}}))
    f = got["table_6_7"].frame
    assert "axis_estimate_axis" not in f and "sense_right" not in f and "best_axis" in f
    want = tables["table_6_7"].frame
    for c in ("best_texture", "best_illuminant", "model_texture", "model_illuminant", "naive_texture"):
        pd.testing.assert_series_equal(f[c], want[c])


def test_per_cell_references_on_cell_periodic_textures(tmp_path):
    """On surfaces of period one sub-image (48 facets = 24 px at B, the cells' pitch) every cell of an
    image is the same image, so the per-cell references (``same_cell``: the cell itself, ``disjoint``:
    the mean of the others) are the mean reference: the same answers for every test sub-image."""
    spec = {"bumps": (1.5, 0.4), "saw": [(0, 12, 0.2)], "tile": 48}
    root = write_rec_dataset(tmp_path / "periodic", textures={
        "P1": ("isotropic", {**spec, "albedo": 0.6, "seed": 3}), "P2": ("directional", {**spec, "albedo": 0.3, "seed": 4})},
        distances=("B",))
    ds = datasets.load(root)
    det = {}
    for mode in ("mean", "same_cell", "disjoint"):
        cfg = {**CFG, "recognition": {**CFG["recognition"], "reference_features": mode, "tilt_estimators": []}}
        det[mode] = collect_tables(run(ds, ["6.4.1"], config=cfg))["table_6_7_detail"].frame
    for mode in ("same_cell", "disjoint"):
        for c in ("predicted_texture", "predicted_tilt_deg"):
            assert det[mode][c].equals(det["mean"][c]), (mode, c)


def test_same_cell_references(rec_dataset):
    """``same_cell`` answers each test sub-image from its own cell's references (other answers than the
    mean's on textures whose cells differ), in the test's view only: the A→B prediction (2 × 2 cells
    of another view) keeps the mean references, noted."""
    ds = datasets.load(rec_dataset)
    cfg = {**CFG, "recognition": {**CFG["recognition"], "reference_features": "same_cell", "tilt_estimators": []}}
    got = collect_tables(run(ds, ["6.4.1", "6.4.3"], config=cfg))
    base = collect_tables(run(ds, ["6.4.1"], config={**CFG, "recognition": {**CFG["recognition"],
                                                                             "tilt_estimators": []}}))
    a, b = got["table_6_7_detail"].frame, base["table_6_7_detail"].frame
    best = (a["case"] == "best").to_numpy()
    assert not a.loc[best, "predicted_tilt_deg"].equals(b.loc[best, "predicted_tilt_deg"])
    notes = " ".join(got["table_6_8"].notes)
    assert "model: reference_features=same_cell needs references on the test images' grid at B" in notes
    assert "best: reference_features" not in notes


def test_family_entries_join_to_the_all_families_vectors(rec_dataset):
    """The features of an image are one memo entry per family (so an option of one family leaves the
    others' entries alone); joined in the families' order they are what one call of ``cell_features``
    over all the families gives, column for column under ``Setup.names``, for every sub-image
    selection."""
    from pbrtex.evaluation.context import Context
    from pbrtex.evaluation.recognition import protocol as P

    ds = datasets.load(rec_dataset)
    cfg = R.recognition_config({"recognition": {"subimage_size": 24}})
    ctx = Context(dataset=ds, config=make_config({"recognition": {"subimage_size": 24}}))
    st = P._setup(ctx, cfg, ds.textures, "B", None)
    assert [f for f, _ in st.families] == ["glcm", "lbp", "gabor"]  # the default families
    t = ds.textures[0]
    tilt = st.test_tilts[t][0]
    img = ctx.image(t, "B", st.elevation_deg, tilt)
    cells = R.subimage_grid(img.shape[:2], st.size)
    names, want = R.cell_features(img, cells, st.size, st.families, cfg, st.white)
    assert tuple(names) == tuple(st.names)
    got = P._features(ctx, cfg, st, ("captured", t, "B"), tilt, "cells")
    np.testing.assert_array_equal(got, want)
    # "centre": the cell whose centre is nearest the image's, the first of equals — on the 3 x 3 grid the
    # middle cell (36, 36); on a 2 x 2 grid of 40-px cells all four are equally near, so the first (8, 8)
    assert cells[4] == (36, 36)
    np.testing.assert_array_equal(P._features(ctx, cfg, st, ("captured", t, "B"), tilt, "centre"), want[[4]])
    whole = R.cell_features(img, None, st.size, st.families, cfg, st.white)[1]
    np.testing.assert_array_equal(P._features(ctx, cfg, st, ("captured", t, "B"), tilt, "whole"), whole)
    keys = [k for k in ctx._cache if isinstance(k, tuple) and k[:1] == ("rec_features",)]
    assert len(keys) == 3 * 3 and {k[4][0][0] for k in keys} == {"glcm", "lbp", "gabor"}
    cfg40 = R.recognition_config({"recognition": {"subimage_size": 40}})
    st40 = P._setup(ctx, cfg40, ds.textures, "B", None)
    assert R.subimage_grid(img.shape[:2], 40) == [(8, 8), (8, 48), (48, 8), (48, 48)]
    np.testing.assert_array_equal(P._features(ctx, cfg40, st40, ("captured", t, "B"), tilt, "centre"),
                                  R.cell_features(img, [(8, 8)], 40, st40.families, cfg40, st40.white)[1])
