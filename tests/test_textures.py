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
# one texture per generator (and the dimple variant of the packing, the sparse grains and pits
# and the flakes of the skewed reliefs, the polar reliefs' sawtooth, scales and pits)
REPRESENTATIVE = ["T1", "T4", "T7", "T11", "T14", "T15", "T20", "T21", "T26", "T27", "T28", "T29", "T30", "T31", "T32"]
#: the isotropic reliefs with skewed heights that cast shadows, and the sign of their skewness
SKEWED = {"T26": 1, "T27": -1, "T28": 1, "T29": 1}


@pytest.fixture(scope="module")
def surfaces_192() -> dict[str, tx.Surface]:
    return {tid: tx.make_surface(tid, (192, 192), SPACING, 7) for tid in CAT}


# ----------------------------------------------------------------- catalogue

def test_catalogue_has_the_thesis_25_then_the_skewed_then_the_polar_reliefs():
    assert list(CAT) == [f"T{i}" for i in range(1, 33)]
    for i in range(1, 33):
        spec = CAT[f"T{i}"]
        expected = ("isotropic" if i <= 10 or 26 <= i <= 29 else "directional" if i <= 14 or i >= 30
                    else "rough")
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
    (("group = \"isotropic\"", "group = \"isotropic\"\nspecular = { weight = 2.0 }"), "specular.weight"),
    (("group = \"isotropic\"", "group = \"isotropic\"\nspecular = { roughness = 0.0 }"), "specular.roughness"),
    (("group = \"isotropic\"", "group = \"isotropic\"\nspecular = { gloss = 0.5 }"), "gloss"),
    (("group = \"isotropic\"", "group = \"isotropic\"\nspecular = 0.5"), "specular"),
])
def test_catalogue_validation_names_the_problem(tmp_path, edit, needle):
    old, new = edit
    assert old in GOOD
    p = _write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ValueError, match=needle) as ei:
        tx.catalogue(p)
    assert str(p.resolve()) in str(ei.value)
    assert "X1" in str(ei.value)


def test_catalogue_specular_entry(tmp_path):
    cat = tx.catalogue(_write(tmp_path, GOOD.replace('group = "isotropic"',
                                                     'group = "isotropic"\nspecular = { weight = 0.5, roughness = 0.1 }', 1)))
    assert cat["X1"].specular == {"weight": 0.5, "roughness": 0.1}
    assert tx.catalogue(_write(tmp_path, GOOD))["X1"].specular is None
    assert all(s.specular is None for s in tx.catalogue().values())   # the shipped catalogue sets none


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


def _fingerprint(s: tx.Surface) -> list[float]:
    """Eleven numbers that change with any change of the arrays: height moments and projections on
    fixed patterns, albedo sums per channel (weights analytic, not random)."""
    h, a = s.height.astype(np.float64), s.albedo.astype(np.float64)
    n, m = h.shape
    i, j = np.mgrid[0:n, 0:m]
    w = [np.ones_like(h), np.cos(2 * np.pi * (3 * i / n + 5 * j / m)), np.sin(2 * np.pi * (7 * i / n - 2 * j / m)),
         (i * m + j) / (n * m)]
    out = [float((h * wk).sum()) for wk in w] + [float((h * h).sum())]
    out += [float((a[..., c] * w[k]).sum()) for c in range(3) for k in (0, 3)]
    return out


#: _fingerprint of make_surface(tid, (64, 80), 0.005, 11) for T1–T25, computed with the code of
#: commit 87c64bd, before the skewed reliefs (T26–T29), the flakes generator and the shared
#: ellipse stamping were added: a regression oracle that T1–T25 keep their meaning.  (The surfaces
#: depend on numpy's Generator streams and FFT; on another numpy these may change legitimately.)
FINGERPRINTS_T1_T25 = {
    "T1": [28.9649036, -0.299860612, 0.0996211453, 14.4247555, 0.180560965, 2709.60006, 1358.50288, 2246.45995, 1126.80205, 1643.23996, 824.727561],
    "T2": [43.6313247, -0.187419942, 0.0465206477, 22.1273632, 0.42489318, 3589.16383, 1781.7958, 3636.29302, 1805.1925, 3589.07105, 1781.74974],
    "T3": [38.8237446, 0.294266976, 0.00037716329, 19.4269016, 0.339578322, 3819.0213, 1909.1377, 1034.97208, 517.384967, 152.924948, 76.4475398],
    "T4": [98.8826146, 0.0879872433, -0.120703197, 51.3410879, 2.15182387, 1832.03138, 913.26675, 1880.09218, 937.225033, 1870.8171, 932.601411],
    "T5": [67.8842941, 0.235551073, -0.106501745, 31.4754208, 1.13256707, 1399.57475, 664.864152, 1267.57542, 600.465923, 1219.234, 577.32681],
    "T6": [47.1519398, -0.0692553197, 0.127131394, 24.4824518, 0.510146627, 2805.59308, 1388.84071, 2420.84973, 1195.52933, 1834.27978, 905.233464],
    "T7": [57.3147697, 0.263199864, 0.0938517244, 28.9632981, 0.685105025, 3687.07406, 1842.63123, 3584.65533, 1791.44703, 3174.98043, 1586.71023],
    "T8": [12.387189, 0.328076831, 0.0643247634, 6.23164891, 0.04649399, 3354.15838, 1669.44197, 1557.01398, 774.96176, 88.9575565, 44.2762271],
    "T9": [23.049575, 0.126364194, 0.170124333, 11.5419549, 0.111741377, 1556.49645, 778.096223, 1122.86137, 561.321033, 1327.95537, 663.848004],
    "T10": [35.3535002, 0.132264016, 0.562406719, 17.7721978, 0.269304837, 2170.39996, 998.456846, 1906.20003, 875.717064, 1860.00003, 852.737135],
    "T11": [113.797321, -0.142448536, 0.0245935439, 56.8645285, 2.7349615, 1156.1317, 577.701202, 524.490157, 262.079652, 351.837217, 175.807638],
    "T12": [35.5822735, -0.466580717, 0.105567241, 17.7570849, 0.267413183, 420.940202, 210.613649, 725.061344, 362.777931, 2778.57731, 1390.2362],
    "T13": [69.03123, 7.42843717e-06, 2.54080393e-07, 36.9592216, 1.3883835, 509.529976, 257.011159, 525.580343, 265.090345, 530.314753, 267.43276],
    "T14": [57.3977125, 0.444625567, -0.362343633, 28.5025807, 0.759456954, 1087.52799, 543.657792, 1597.54166, 798.614818, 282.451705, 141.198269],
    "T15": [167.587456, -1.1033772, -0.00522593506, 72.2529477, 6.90447497, 3092.56639, 1456.4836, 2915.25274, 1373.21625, 2407.03768, 1133.15626],
    "T16": [207.862726, 0.541360039, 0.0660454213, 95.0100857, 10.3848081, 1412.70899, 679.896635, 283.994136, 140.450712, 619.221713, 303.113504],
    "T17": [174.660479, 0.241372527, 0.467236345, 90.1160721, 6.60189077, 3034.79842, 1547.69313, 1115.88791, 569.590654, 198.618429, 93.0203531],
    "T18": [266.85093, 1.04218544, 0.617169139, 134.991839, 15.8653382, 3191.45776, 1614.16094, 2471.96839, 1249.19747, 1404.17198, 708.253388],
    "T19": [86.1995872, 1.5959914, -0.861502546, 43.4018484, 1.70553352, 3717.58491, 1838.28297, 3652.57942, 1806.25431, 3394.98817, 1679.11753],
    "T20": [57.2480894, -0.105540178, -0.615450733, 26.7856562, 1.34143554, 2128.8478, 1059.28519, 1240.62105, 631.714081, 99.6222096, 48.6796225],
    "T21": [47.864019, 0.278180585, 0.79204268, 23.5624056, 0.720331875, 2369.16077, 1227.90306, 1278.48508, 672.001823, 129.356056, 60.8878914],
    "T22": [201.513662, -0.225872541, -1.20519414, 91.553334, 9.70090151, 998.624515, 465.826751, 529.468392, 247.91345, 261.370328, 123.724577],
    "T23": [153.279064, -0.789479902, 0.511827906, 74.0257248, 5.11486486, 666.93689, 328.319205, 513.251629, 252.903752, 409.237997, 201.857377],
    "T24": [186.505898, -0.843044551, 0.100400165, 88.6513299, 8.05262243, 3413.40543, 1665.41734, 1864.76556, 894.777535, 80.7891101, 42.2388221],
    "T25": [272.551145, 0.223552026, 0.498242479, 147.734031, 18.6112479, 940.440368, 463.70158, 824.068723, 401.066402, 785.360488, 380.715322],
}


@pytest.mark.parametrize("tid", list(FINGERPRINTS_T1_T25))
def test_thesis_textures_unchanged(tid):
    """T1–T25 give the surfaces they gave before T26–T29 were added (to 1e-7 of the plain sums of
    height and of each albedo channel, far below any change of a parameter: float32 rounding)."""
    got = _fingerprint(tx.make_surface(tid, (64, 80), SPACING, 11))
    want = np.array(FINGERPRINTS_T1_T25[tid])
    scale = np.array([want[0]] * 5 + [want[5], want[5], want[7], want[7], want[9], want[9]])
    err = np.abs(np.array(got) - want)
    assert np.all(err <= 1e-7 * np.abs(scale)), (tid, err / np.abs(scale))


def _skewness(h: np.ndarray) -> float:
    d = np.asarray(h, np.float64).ravel()
    d = d - d.mean()
    return float(np.mean(d ** 3) / np.mean(d ** 2) ** 1.5)


def test_skewness_of_the_skewed_reliefs():
    """Grains and flakes on a base: skewness >= 1; pits sunk into a surface: <= -1; on two seeds.
    The symmetric fBm reliefs they stand next to (T1, T2) have |skewness| < 0.3 (Gaussian fields)."""
    for seed in (0, 1):
        for tid, sign in SKEWED.items():
            g = _skewness(tx.make_surface(tid, (256, 256), SPACING, seed).height)
            assert sign * g >= 1.0, (tid, seed, g)
        for tid in ("T1", "T2"):
            assert abs(_skewness(tx.make_surface(tid, (256, 256), SPACING, seed).height)) < 0.3, tid
    # the third moment really is of the right sign: mirrored heights flip it
    h = tx.make_surface("T26", (128, 128), SPACING, 2).height
    assert _skewness(h.max() - h) == pytest.approx(-_skewness(h), rel=1e-5)


def test_single_flake_is_a_tilted_plane_with_a_step_edge():
    """One flake (coverage → 0) on the floor: inside, the heights lie on one plane (second
    differences 0), the plate covers π a b, its centre stands thickness·b above the floor (layer
    depth 0) and its edge is a step (every plate sample is above the floor)."""
    a, b, thick = 0.1, 0.06, 0.5
    hf = tx.height_flakes((80, 80), 0.01, np.random.default_rng(4), semi_axes=[a, b], coverage=1e-9,
                          size_jitter=0.0, tilt_deg=8.0, thickness=thick)
    h, ids = hf.height, hf.ids
    inside = ids == 0
    assert set(np.unique(ids)) == {-1, 0}
    assert inside.sum() == pytest.approx(math.pi * 10 * 6, rel=0.06)
    assert np.all(h[~inside] == 0.0) and h[inside].min() > 0.0
    # the plate may wrap around the tile edges: roll it to the middle before fitting
    r, c = np.nonzero(inside)
    rr, cc = r[np.argmax(h[inside])], c[np.argmax(h[inside])]
    hr = np.roll(np.roll(h, 40 - rr, axis=0), 40 - cc, axis=1)
    ir = np.roll(np.roll(inside, 40 - rr, axis=0), 40 - cc, axis=1)
    r, c = np.nonzero(ir)
    A = np.stack([c * 0.01, -r * 0.01, np.ones_like(r, dtype=float)], axis=1)
    coef, *_ = np.linalg.lstsq(A, hr[ir], rcond=None)
    np.testing.assert_allclose(A @ coef, hr[ir], atol=1e-12)
    tilt = math.degrees(math.atan(math.hypot(coef[0], coef[1])))
    assert 0 < tilt < 60
    centre = (c.mean() * 0.01, -r.mean() * 0.01)                     # the ellipse is symmetric
    assert coef[0] * centre[0] + coef[1] * centre[1] + coef[2] == pytest.approx(thick * b, rel=0.02)


@pytest.mark.parametrize("kw, needle", [({"semi_axes": [0.02, 0.05]}, "semi_axes"), ({"tilt_deg": 70.0}, "tilt_deg"),
                                        ({"thickness": 0.0}, "thickness")])
def test_flakes_bad_parameters(kw, needle):
    args = {"semi_axes": [0.05, 0.03]} | kw
    with pytest.raises(ValueError, match=needle):
        tx.height_flakes((32, 32), 0.01, np.random.default_rng(0), **args)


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
