"""Tests of the polar height generators (pbrtex.textures.polar) and the polar reliefs T30–T32.

A relief is *polar* along a direction d when a 180° turn changes its statistics: here the slope
along d, ``∂h/∂d``, has a skewed distribution (gentle on most of the surface, steep on a little of
it).  Oracles: closed forms of the generators' profiles (a sawtooth's two slopes and their
skewness ``(1 − 2r)/sqrt(r(1 − r))``, a pit's deepest point at ``u = k/(k + 2)`` and its depth, a
scale's unit slope), the exact sign flip of an odd moment under the 180° turn, the symmetry
``E[skew] = 0`` of isotropic populations (T1–T10, pooled over seeds: a statistical bound), and the
shadow tool on the rendered mesh (the shadow of h under tilt τ is the shadow of h turned by 180°
under τ + 180°, while τ and τ + 180° differ on a polar relief).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pbrtex import textures as tx
from pbrtex.conventions import gradient_from_height, light_vector

SPACING = 0.005
ELEV = math.radians(55.0)
#: the polar reliefs: their polar direction (degrees) and the sign of the slope skewness along it
POLAR = {"T30": (15.0, -1), "T31": (45.0, -1), "T32": (255.0, 1)}
#: the least |skewness| of the slope along d on a 192² tile (T31's rounded edges spread its drops: about 0.8–1.2)
POLAR_MIN_SKEW = {"T30": 1.0, "T31": 0.6, "T32": 1.0}
CAT = tx.catalogue()


def skewness(v: np.ndarray) -> float:
    d = np.asarray(v, np.float64).ravel()
    d = d - d.mean()
    return float(np.mean(d ** 3) / np.mean(d ** 2) ** 1.5)


def slope_along(h: np.ndarray, deg: float, spacing: float = SPACING) -> np.ndarray:
    """∂h/∂θ by periodic central differences (x = +col, y = −row)."""
    p, q = gradient_from_height(np.asarray(h, np.float64), spacing)
    t = math.radians(deg)
    return math.cos(t) * p + math.sin(t) * q


# ----------------------------------------------------------------- catalogue

def test_polar_entries_are_directional_with_polar_generators():
    for tid, (d, _) in POLAR.items():
        spec = CAT[tid]
        assert spec.group == "directional"
        assert spec.height["generator"] in ("sawtooth", "scales", "directional_pits")
        assert spec.height["direction_deg"] == d
        assert 0.12 <= spec.height["aasr"] <= 0.25                       # the directional group's range
        s = tx.make_surface(tid, (96, 128), SPACING, 4)
        assert s.aasr() == pytest.approx(spec.height["aasr"], rel=1e-4)  # the catalogue's scaling works
        assert s.height.min() == 0.0 and np.isfinite(s.height).all()


def test_generators_are_registered_and_objects_report_ids():
    assert tx.HEIGHT_GENERATORS["sawtooth"] is tx.height_sawtooth
    assert tx.HEIGHT_GENERATORS["scales"] is tx.height_scales
    assert tx.HEIGHT_GENERATORS["directional_pits"] is tx.height_directional_pits
    assert {"scales", "directional_pits"} <= tx.OBJECT_GENERATORS and "sawtooth" not in tx.OBJECT_GENERATORS
    hf = tx.height_scales((64, 64), SPACING, np.random.default_rng(0), semi_axes=[0.04, 0.03])
    assert hf.ids is not None and hf.ids.shape == (64, 64) and hf.ids.max() > 10


# ----------------------------------------------------------------- closed forms

@pytest.mark.parametrize("rise", [0.8, 0.65, 0.5, 0.3])
def test_sawtooth_has_two_slopes_and_the_two_point_skewness(rise):
    """Period 20 samples along +x, kinks on samples: the forward differences take two values,
    +1/(20 r) on 20 r samples and −1/(20 (1 − r)) on the rest, and their skewness is that of a
    two-point law, (1 − 2r)/sqrt(r(1 − r)) (−1.5 for r = 0.8, 0 for the triangle r = 0.5)."""
    n = 20
    h = tx.height_sawtooth((8, 4 * n), SPACING, np.random.default_rng(0), wavelength=n * SPACING,
                           direction_deg=0.0, rise=rise).height
    d = np.roll(h, -1, axis=1) - h
    k = round(rise * n)
    up, down = 1.0 / k, -1.0 / (n - k)
    np.testing.assert_allclose(np.sort(d[0])[: (n - k) * 4], down, atol=1e-12)
    np.testing.assert_allclose(np.sort(d[0])[(n - k) * 4:], up, atol=1e-12)
    assert h.max() == pytest.approx(1.0) and h.min() == pytest.approx(0.0)
    want = (1 - 2 * rise) / math.sqrt(rise * (1 - rise))
    assert skewness(d) == pytest.approx(want, abs=1e-9)
    # the ridges run across +x: every row is the same
    np.testing.assert_array_equal(h, np.broadcast_to(h[0], h.shape))


def test_sawtooth_direction_sets_the_sense():
    """Turned to 180°, the same sawtooth rises along −x: the skewness along +x changes sign."""
    kw = dict(wavelength=20 * SPACING, rise=0.8)
    a = tx.height_sawtooth((8, 80), SPACING, np.random.default_rng(0), direction_deg=0.0, **kw).height
    b = tx.height_sawtooth((8, 80), SPACING, np.random.default_rng(0), direction_deg=180.0, **kw).height
    sa, sb = (skewness(np.roll(x, -1, axis=1) - x) for x in (a, b))
    assert sa == pytest.approx(-1.5, abs=0.02) and sb == pytest.approx(1.5, abs=0.02)


def test_one_pit_deepest_where_the_profile_says():
    """One pit along +x (a = 0.1 = 20 samples, b = 0.05): depth b (1 − r²) ((1 + u)/2)^k is deepest
    on the axis at u = k/(k + 2) (k = 2: half-way from the centre to the front) with depth
    b · (1 − u²) ((1 + u)/2)^k = 0.421875 b; the entry (back → deepest, 1.5 a) is three times as
    long as the exit (0.5 a); k = 0 is a bowl deepest at its centre, b deep."""
    for k, u_star in ((2.0, 0.5), (0.0, 0.0), (4.0, 4.0 / 6.0)):
        hf = tx.height_directional_pits((80, 80), SPACING, np.random.default_rng(1), semi_axes=[0.1, 0.05],
                                        coverage=1e-9, size_jitter=0.0, asymmetry=k)
        assert set(np.unique(hf.ids)) == {-1, 0}
        h = np.roll(np.roll(hf.height, 40 - int(np.argmin(hf.height)) // 80, axis=0),
                    40 - int(np.argmin(hf.height)) % 80, axis=1)           # pit away from the wrap
        rows, cols = np.nonzero(h < 0)
        centre_col = 0.5 * (cols.min() + cols.max())                       # footprint: u in [-1, 1]
        r, c = np.unravel_index(np.argmin(h), h.shape)
        assert (c - centre_col) * SPACING == pytest.approx(u_star * 0.1, abs=1.01 * SPACING), k
        depth = 0.05 * (1 - u_star ** 2) * ((1 + u_star) / 2) ** k
        assert -h.min() == pytest.approx(depth, rel=0.03), k
        assert cols.max() - cols.min() == pytest.approx(40, abs=2)        # 2a long, 2b = 20 wide
        assert rows.max() - rows.min() == pytest.approx(20, abs=2)


def test_one_scale_rises_with_unit_slope_along_its_direction():
    """Inside one scale (away from its edge) the height is a plane of unit slope along d:
    (p, q) = (cos d, sin d) exactly; its back edge stands thickness · b above the floor."""
    for d in (0.0, 30.0, 200.0):
        hf = tx.height_scales((96, 96), SPACING, np.random.default_rng(2), semi_axes=[0.12, 0.08],
                              coverage=1e-9, size_jitter=0.0, direction_deg=d, thickness=0.5)
        inside = hf.ids == 0
        core = inside.copy()
        for ax in (0, 1):
            for s in (-1, 1):
                core &= np.roll(inside, s, axis=ax)
        p, q = gradient_from_height(hf.height, SPACING)
        t = math.radians(d)
        np.testing.assert_allclose(p[core], math.cos(t), atol=1e-9)
        np.testing.assert_allclose(q[core], math.sin(t), atol=1e-9)
        assert hf.height[inside].min() == pytest.approx(0.5 * 0.08, abs=2 * SPACING)
        assert hf.height.max() == pytest.approx((0.5 + 2) * 0.08, abs=2 * SPACING)


def test_rounded_scale_edges_leave_the_plates_planar():
    """The periodic Gaussian blur of ``edge_blur`` leaves a plane unchanged (a symmetric kernel
    averages a linear function to its centre value): more than 5σ inside one big scale the slope
    is still (cos d, sin d); the blur keeps the mean height and lowers the steepest slope."""
    kw = dict(semi_axes=[0.2, 0.15], coverage=1e-9, size_jitter=0.0, direction_deg=30.0, thickness=0.5)
    sharp = tx.height_scales((128, 128), SPACING, np.random.default_rng(4), **kw)
    soft = tx.height_scales((128, 128), SPACING, np.random.default_rng(4), edge_blur=0.01, **kw)
    inner = sharp.ids == 0
    for _ in range(11):                                        # erode by 11 samples (> 5σ = 10)
        for ax in (0, 1):
            for s in (-1, 1):
                inner = inner & np.roll(inner, s, axis=ax)
    assert inner.sum() > 1000
    p, q = gradient_from_height(soft.height, SPACING)
    np.testing.assert_allclose(p[inner], math.cos(math.radians(30.0)), atol=1e-4)
    np.testing.assert_allclose(q[inner], math.sin(math.radians(30.0)), atol=1e-4)
    assert soft.height.mean() == pytest.approx(sharp.height.mean(), rel=1e-9)
    ps, qs = gradient_from_height(sharp.height, SPACING)
    assert np.hypot(p, q).max() < 0.5 * np.hypot(ps, qs).max()


def test_overlapping_scales_drop_at_their_leading_edges():
    """Walking along +d (here +x) across the boundary between two scales, the surface drops far more
    often than it climbs: the scale behind lies on the one ahead."""
    hf = tx.height_scales((128, 128), SPACING, np.random.default_rng(3), semi_axes=[0.06, 0.045],
                          coverage=3.0, size_jitter=0.0, direction_deg=0.0, thickness=0.3)
    ids, h = hf.ids, hf.height
    nxt_ids, nxt_h = np.roll(ids, -1, axis=1), np.roll(h, -1, axis=1)
    cross = (ids != nxt_ids) & (ids >= 0) & (nxt_ids >= 0)
    drops = (nxt_h < h)[cross].mean()
    assert cross.sum() > 200 and drops > 0.8, (cross.sum(), drops)


def test_polar_generators_reject_bad_parameters():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="rise"):
        tx.height_sawtooth((32, 32), SPACING, rng, wavelength=0.05, rise=1.0)
    with pytest.raises(ValueError, match="jitter"):
        tx.height_sawtooth((32, 32), SPACING, rng, wavelength=0.05, jitter=-0.1)
    with pytest.raises(ValueError, match="wavelength"):
        tx.height_sawtooth((32, 32), SPACING, rng, wavelength=10.0)
    with pytest.raises(ValueError, match="semi_axes"):
        tx.height_scales((32, 32), SPACING, rng, semi_axes=[0.02, 0.05])
    with pytest.raises(ValueError, match="coverage"):
        tx.height_scales((32, 32), SPACING, rng, semi_axes=[0.05, 0.02], coverage=0.0)
    with pytest.raises(ValueError, match="asymmetry"):
        tx.height_directional_pits((32, 32), SPACING, rng, semi_axes=[0.05, 0.02], asymmetry=-1.0)


def test_catalogue_checks_the_polar_generators_parameters(tmp_path):
    p = tmp_path / "cat.toml"
    p.write_text('[X1]\ngroup = "directional"\nname = "x"\n'
                 'height = { generator = "sawtooth", aasr = 0.2, wavelength = 0.1, angle_deg = 30.0 }\n'
                 'albedo = { generator = "plain", colour = [0.5, 0.5, 0.5] }\n')
    with pytest.raises(ValueError, match=r"X1\]\.height: unknown key\(s\) \['angle_deg'\]"):
        tx.catalogue(p)
    p.write_text('[X1]\ngroup = "directional"\nname = "x"\n'
                 'height = { generator = "sawtooth", aasr = 0.2, wavelength = 0.1 }\n'
                 'albedo = { generator = "objects", palette = [[0.5, 0.5, 0.5]], floor = [0.1, 0.1, 0.1] }\n')
    with pytest.raises(ValueError, match="generator 'objects' needs"):
        tx.catalogue(p)


# ----------------------------------------------------------------- the polar statistic

@pytest.mark.parametrize("tid", list(POLAR))
def test_polar_reliefs_have_skewed_slopes_along_their_direction(tid):
    """The skewness of ∂h/∂d has the designed sign and |skew| >= 0.6–1 (:data:`POLAR_MIN_SKEW`) on
    two seeds, while across d it is small (|skew| < 0.7); turned by 180° the same heights have exactly the opposite skewness
    (central differences of the turned map are the turned differences, negated)."""
    d, sign = POLAR[tid]
    for seed in (0, 1):
        h = tx.make_surface(tid, (192, 192), SPACING, seed).height
        g = skewness(slope_along(h, d))
        assert sign * g >= POLAR_MIN_SKEW[tid], (tid, seed, g)
        assert abs(skewness(slope_along(h, d + 90.0))) < 0.7, tid
        turned = np.rot90(h, 2)
        assert skewness(slope_along(turned, d)) == pytest.approx(-g, rel=1e-6)


def test_isotropic_textures_have_no_polar_statistic():
    """T1–T10 are isotropic: a 180° turn leaves the population unchanged, so E[skew ∂h/∂θ] = 0 in
    every direction.  Pooled over four 256² tiles the sample skewness stays below 0.4 (T5's few
    large pebbles, about 20 per tile, are the noisiest: 0.17–0.31), below the polar reliefs' >= 0.6."""
    for i in range(1, 11):
        tid = f"T{i}"
        hs = [tx.make_surface(tid, (256, 256), SPACING, seed).height for seed in range(4)]
        for theta in (0.0, 45.0, 90.0, 135.0):
            g = skewness(np.concatenate([slope_along(h, theta) for h in hs]))
            assert abs(g) < 0.4, (tid, theta, g)


def test_symmetric_pits_and_triangles_are_not_polar():
    """Power check of the statistic: the same generators made symmetric (pits with asymmetry 0, a
    sawtooth with rise 0.5) have slope skewness near 0 along d; with their defaults, far from it."""
    kw = dict(semi_axes=[0.08, 0.04], coverage=1.0, direction_deg=0.0)
    sym = tx.height_directional_pits((256, 256), SPACING, np.random.default_rng(5), asymmetry=0.0, **kw).height
    pol = tx.height_directional_pits((256, 256), SPACING, np.random.default_rng(5), asymmetry=2.0, **kw).height
    assert abs(skewness(slope_along(sym, 0.0))) < 0.3
    assert skewness(slope_along(pol, 0.0)) > 1.0
    tri = tx.height_sawtooth((128, 128), SPACING, np.random.default_rng(5), wavelength=0.1, direction_deg=15.0,
                             rise=0.5, jitter=0.1, noise=0.05).height
    assert abs(skewness(slope_along(tri, 15.0))) < 0.3


# ----------------------------------------------------------------- shadows (ray cast on the mesh)

def _shadowed(h: np.ndarray, tilts_deg, elevation_deg: float = 55.0, spacing: float = SPACING) -> np.ndarray:
    """Shadowed fraction of the tile per light: ray cast from two points per mesh cell, at
    (0.25, 0.6) and (0.75, 0.4) of the cell (off its diagonals), a set that a 180° turn of the
    tile maps onto itself."""
    from pbrtex import render as R

    n, m = h.shape
    cols, rows = np.meshgrid(np.arange(m, dtype=np.float64), np.arange(n, dtype=np.float64))
    pts = np.concatenate([np.stack([(cols + fx) * spacing, -(rows + fy) * spacing], axis=-1)
                          for fx, fy in ((0.25, 0.6), (0.75, 0.4))], axis=0)
    tile = R.HeightTile(np.asarray(h, np.float32), np.full(h.shape + (3,), 0.5, np.float32), spacing)
    lights = [light_vector(math.radians(t), math.radians(elevation_deg)) for t in tilts_deg]
    return 1.0 - R.probe_surface(tile, pts, lights)["lit"].mean(axis=(1, 2))


@pytest.mark.render
@pytest.mark.usefixtures("llvm")
def test_shadows_of_the_polar_reliefs():
    """Shadowed area (cast or attached), ray cast on the mesh.  At the rig's elevation 55° T30's
    lee slopes (about 36°) and T31's rounded scale edges cast none (< 0.1 % under each photometric
    light); T32's exits at most 3 % (0 to 2 %, depending on how deep the few pits of a tile are
    scaled), and only when lit from ahead (tilt d).  At elevation 30° the shadows are polar: T30's
    lee slopes and T31's edges shadow more than 3 % of the area lit from behind (tilt d + 180°)
    and less than 0.5 % lit from ahead; T32's exits the reverse.  And the symmetry itself: the
    heights turned by 180° under τ + 180° shadow what the heights shadow under τ."""
    photometric = (0.0, 90.0, 180.0, 270.0)
    for seed in (0, 7):
        surf = {tid: tx.make_surface(tid, (160, 160), SPACING, seed).height for tid in POLAR}
        for tid in ("T30", "T31"):
            assert np.all(_shadowed(surf[tid], photometric) < 0.001), (tid, seed)
        d = POLAR["T32"][0]
        sh = _shadowed(surf["T32"], photometric + (d, d + 180.0))
        assert np.all(sh[:4] < 0.03) and sh[4] >= sh[5], (seed, sh)
        for tid, (d, sign) in POLAR.items():
            ahead, behind = _shadowed(surf[tid], (d, d + 180.0), 30.0)
            lit_side, dark_side = (ahead, behind) if sign < 0 else (behind, ahead)
            assert dark_side > 0.03 and lit_side < 0.005, (tid, seed, ahead, behind)
    h = surf["T31"]
    d = POLAR["T31"][0]
    ahead, behind = _shadowed(h, (d, d + 180.0), 30.0)
    turned_ahead, turned_behind = _shadowed(np.rot90(h, 2).copy(), (d + 180.0, d), 30.0)
    assert turned_ahead == pytest.approx(ahead, abs=1e-3) and turned_behind == pytest.approx(behind, abs=1e-3)


def test_polar_rig_is_the_default_rig_with_the_polar_textures():
    """scenes/polar.toml (the packaged pbrtex/data/polar.toml) renders T30–T32 next to textures a
    180° turn leaves unchanged; everything else is the default rig."""
    from pathlib import Path

    from pbrtex.rig import load_rig

    a = load_rig()
    b = load_rig(Path(__file__).resolve().parents[1] / "scenes" / "polar.toml")
    assert set(POLAR) <= set(b.textures) and len(b.textures) > len(POLAR)
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        d.pop("name")
        d.pop("textures")
    assert da == db
