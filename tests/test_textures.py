"""Tests of the procedural surface catalogue (pbrtex.textures)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pbrtex import textures as tx
from pbrtex.conventions import aasr, gradient_from_height, light_vector

SPACING = 0.005          # thesis scale: near footprint 0.01, mesh oversampling 2
AASR_RANGE = {"isotropic": (0.08, 0.15), "directional": (0.12, 0.25), "rough": (0.25, 0.40)}
ELEV = math.radians(55.0)
PHOTOMETRIC = [light_vector(math.radians(t), ELEV) for t in (0, 90, 180, 270)]

CAT = tx.catalogue()
# one texture per generator (and the dimple variant of the packing)
REPRESENTATIVE = ["T1", "T4", "T7", "T11", "T14", "T15", "T20", "T21"]


@pytest.fixture(scope="module")
def surfaces_192() -> dict[str, tx.Surface]:
    return {tid: tx.make_surface(tid, (192, 192), SPACING, 7) for tid in CAT}


# ----------------------------------------------------------------- catalogue

def test_catalogue_has_25_textures_in_thesis_groups():
    assert list(CAT) == [f"T{i}" for i in range(1, 26)]
    for i in range(1, 26):
        spec = CAT[f"T{i}"]
        expected = "isotropic" if i <= 10 else "directional" if i <= 14 else "rough"
        assert spec.group == expected
        assert spec.name and spec.id == f"T{i}"
        assert spec.height["generator"] in tx.HEIGHT_GENERATORS
        assert spec.albedo["generator"] in tx.ALBEDO_GENERATORS
        lo, hi = AASR_RANGE[spec.group]
        assert lo <= spec.height["aasr"] <= hi


def _write(tmp_path, text):
    p = tmp_path / "cat.toml"
    p.write_text(text)
    return p


GOOD = """
[X1]
group = "isotropic"
name = "test"
height = { generator = "fbm", aasr = 0.1, wavelength_min = 0.03, wavelength_max = 0.1 }
albedo = { generator = "plain", colour = [0.5, 0.5, 0.5] }
"""


def test_custom_catalogue_loads(tmp_path):
    cat = tx.catalogue(_write(tmp_path, GOOD))
    s = tx.make_surface(cat["X1"], (32, 32), 0.01, 0)
    assert s.texture == "X1" and s.group == "isotropic"
    np.testing.assert_allclose(s.albedo, 0.5, atol=1e-7)


@pytest.mark.parametrize("edit, needle", [
    (("group = \"isotropic\"", "group = \"isotropic\"\ncolour = 1"), "colour"),
    (("group = \"isotropic\"", "group = \"smooth\""), "smooth"),
    (("generator = \"fbm\"", "generator = \"perlin\""), "perlin"),
    (("wavelength_max = 0.1", "wavelength_max = 0.1, octaves = 3"), "octaves"),
    (("wavelength_min = 0.03, ", ""), "wavelength_min"),
    (("aasr = 0.1", "aasr = -0.1"), "aasr"),
    (("generator = \"plain\"", "generator = \"marble\""), "marble"),
    (("colour = [0.5, 0.5, 0.5]", "colour = [0.5, 0.5, 0.5], tint = 2"), "tint"),
    (("generator = \"plain\", colour = [0.5, 0.5, 0.5]", "generator = \"objects\", palette = [[0.5, 0.5, 0.5]], floor = [0, 0, 0]"), "objects"),
    (("name = \"test\"\n", ""), "name"),
])
def test_catalogue_validation_names_the_problem(tmp_path, edit, needle):
    old, new = edit
    assert old in GOOD
    p = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ValueError, match=needle) as ei:
        tx.catalogue(p)
    assert str(p.resolve()) in str(ei.value)
    assert "X1" in str(ei.value)


def test_catalogue_bad_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        tx.catalogue(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="invalid TOML"):
        tx.catalogue(_write(tmp_path, "[X1\n"))


def test_unknown_texture_lists_valid_ids():
    with pytest.raises(ValueError, match=r"'T99'.*T1, T2.*T25"):
        tx.make_surface("T99", (32, 32), SPACING, 0)


@pytest.mark.parametrize("kw, needle", [
    ({"shape": (2, 32)}, "shape"),
    ({"shape": (32.5, 32)}, "shape"),
    ({"spacing": 0.0}, "spacing"),
    ({"spacing": float("nan")}, "spacing"),
    ({"seed": -1}, "seed"),
    ({"seed": 1.5}, "seed"),
])
def test_make_surface_bad_arguments(kw, needle):
    args = {"texture": "T1", "shape": (32, 32), "spacing": SPACING, "seed": 0} | kw
    with pytest.raises(ValueError, match=needle):
        tx.make_surface(**args)


def test_tile_too_small_for_ridges():
    with pytest.raises(ValueError, match="wavelength"):
        tx.make_surface("T13", (8, 8), SPACING, 0)   # 0.04-unit tile, 0.2-unit ridges


# ----------------------------------------------------------------- colours

def test_colorchecker_colours():
    orange = tx.resolve_colour("orange")
    assert orange.shape == (3,) and orange[0] > orange[1] > orange[2] >= 0
    grey = tx.resolve_colour("Neutral 5 (.70 D)")
    assert np.ptp(grey) < 0.01 and 0.15 < grey.mean() < 0.25   # ~19% reflectance
    np.testing.assert_allclose(tx.resolve_colour("orange*0.5"), orange * 0.5)
    with pytest.raises(ValueError, match="unknown ColorChecker patch"):
        tx.resolve_colour("chartreuse")
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        tx.resolve_colour([0.5, 1.5, 0.5])
    with pytest.raises(ValueError, match="3 components"):
        tx.resolve_colour([0.5, 0.5])


# ------------------------------------------------------- surface properties

def test_surface_types_and_ranges(surfaces_192):
    for tid, s in surfaces_192.items():
        assert s.height.shape == (192, 192) and s.height.dtype == np.float32
        assert s.albedo.shape == (192, 192, 3) and s.albedo.dtype == np.float32
        assert np.all(np.isfinite(s.height)) and s.height.min() == 0.0
        assert s.albedo.min() >= 0.0 and s.albedo.max() <= 1.0, tid
        assert s.albedo.mean() <= 0.8, tid
        assert s.spacing == SPACING
        assert s.period == pytest.approx((192 * SPACING, 192 * SPACING))


def test_aasr_in_group_range_for_every_texture_and_seed(surfaces_192):
    for tid, s in surfaces_192.items():
        lo, hi = AASR_RANGE[s.group]
        for surf in (s, tx.make_surface(tid, (96, 128), SPACING, 123)):
            a = aasr(*gradient_from_height(surf.height, SPACING))
            assert lo <= a <= hi, (tid, a)
            assert a == pytest.approx(CAT[tid].height["aasr"], rel=1e-4)  # float32 storage


@pytest.mark.parametrize("tid", REPRESENTATIVE)
def test_deterministic_and_seed_dependent(tid):
    a = tx.make_surface(tid, (64, 80), SPACING, 5)
    b = tx.make_surface(tid, (64, 80), SPACING, 5)
    c = tx.make_surface(tid, (64, 80), SPACING, 6)
    np.testing.assert_array_equal(a.height, b.height)
    np.testing.assert_array_equal(a.albedo, b.albedo)
    assert not np.array_equal(a.height, c.height)
    g1 = tx.make_surface(tid, (64, 80), SPACING, np.random.default_rng(9))
    g2 = tx.make_surface(tid, (64, 80), SPACING, np.random.default_rng(9))
    np.testing.assert_array_equal(g1.height, g2.height)


def test_textures_get_independent_streams():
    """Same seed, two textures with the same generator: different realisations."""
    a = tx.make_surface("T1", (64, 64), SPACING, 0).height
    b = tx.make_surface("T10", (64, 64), SPACING, 0).height
    assert abs(np.corrcoef(a.ravel(), b.ravel())[0, 1]) < 0.5


def _seam_like_interior(h: np.ndarray) -> bool:
    """Whether the first and second differences across the tile's wrap (last line → first line, both
    axes) are distributed like those between interior lines: each seam line's mean |difference| lies
    within the 0.5 %–99.5 % range of the interior lines' means (widened by 0.8 / 1.25)."""
    for axis in (0, 1):
        for order in (1, 2):
            wrapped = np.concatenate([h, np.take(h, range(order), axis=axis)], axis=axis)
            per_line = np.abs(np.diff(wrapped, n=order, axis=axis)).mean(axis=1 - axis)
            seam = [h.shape[axis] - 1 - k for k in range(order)]        # the lines straddling the wrap
            lo, hi = np.quantile(np.delete(per_line, seam), [0.005, 0.995])
            if not all(0.8 * lo <= per_line[i] <= 1.25 * hi for i in seam):
                return False
    return True


@pytest.mark.parametrize("tid", REPRESENTATIVE)
def test_periodic_wrap_is_seamless(tid):
    """Differences (values and slopes) across the tile edge are distributed like interior ones."""
    h = tx.make_surface(tid, (256, 256), SPACING, 3).height.astype(np.float64)
    assert _seam_like_interior(h)
    # power: a tile that is not periodic — the same surface with its last 16 rows and columns cut off,
    # whose wrap joins samples 17 apart — is rejected by the same statistics
    assert not _seam_like_interior(h[:-16, :-16])


def _corr_length(h: np.ndarray, spacing: float) -> float:
    """Lag (world units) where the radially averaged autocorrelation falls to 1/2."""
    h = h - h.mean()
    f = np.fft.fft2(h)
    ac = np.fft.ifft2(np.abs(f) ** 2).real
    ac /= ac[0, 0]
    n, m = h.shape
    ry = np.minimum(np.arange(n), n - np.arange(n))[:, None]
    rx = np.minimum(np.arange(m), m - np.arange(m))[None, :]
    r = np.rint(np.sqrt(rx ** 2 + ry ** 2)).astype(int)
    prof = np.bincount(r.ravel(), ac.ravel()) / np.bincount(r.ravel())
    k = int(np.argmax(prof < 0.5))
    return k * spacing


@pytest.mark.parametrize("tid", ["T1", "T5", "T11", "T15", "T20"])
def test_statistics_do_not_depend_on_tile_size(tid):
    """Height spread and correlation length in world units match on tiles of 128 and 320 samples."""
    def stats(n, seeds):
        sd, cl = [], []
        for s in seeds:
            h = tx.make_surface(tid, (n, n), SPACING, s).height.astype(np.float64)
            sd.append(h.std())
            cl.append(_corr_length(h, SPACING))
        return np.mean(sd), np.mean(cl)

    sd_s, cl_s = stats(128, range(6))
    sd_l, cl_l = stats(320, range(100, 102))
    assert sd_s == pytest.approx(sd_l, rel=0.2), (sd_s, sd_l)
    assert cl_s == pytest.approx(cl_l, rel=0.25, abs=SPACING), (cl_s, cl_l)


def test_packing_objects_wrap_around_the_tile():
    """A single large bean placed near a corner shows up on all four corners."""
    rng = np.random.default_rng(0)
    hf = tx.height_packing((64, 64), 0.01, rng, semi_axes=[0.1, 0.1], coverage=1e-9,
                           size_jitter=0.0, layer_depth=0.0)
    h = hf.height
    # exactly one object, a hemisphere of radius 0.1 = 10 samples
    assert set(np.unique(hf.ids)) == {-1, 0}
    assert h.max() == pytest.approx(0.1, rel=0.02)
    assert (h > 0).sum() == pytest.approx(math.pi * 10 ** 2, rel=0.06)
    # rolling the tile so the object sits in the middle gives one connected disc
    r, c = np.unravel_index(np.argmax(h), h.shape)
    centred = np.roll(np.roll(h, 32 - r, axis=0), 32 - c, axis=1)
    rows, cols = np.nonzero(centred > 0)
    assert rows.max() - rows.min() <= 21 and cols.max() - cols.min() <= 21


# shadows: tests/test_render_probe.py (ray-cast on the rendered mesh by pbrtex.render.probe_surface)


def test_catalogue_copies_are_independent():
    a = tx.catalogue()
    a["T1"].height["aasr"] = 0.5
    assert tx.catalogue()["T1"].height["aasr"] == CAT["T1"].height["aasr"]
