"""Tests of pbrtex.render.probe_surface: face normals and cast / attached shadows by ray casting.

The oracles are closed forms of piecewise-planar surfaces that the mesh
represents exactly (ridges and triangle waves whose kinks lie on samples):
the shadow of a ridge of height H reaches a horizontal distance H / tan ε
from its crest, and on a triangle wave of slope m = 2 tan ε a point a
before a valley is shadowed iff a < P/6 (period P; derivation in the test).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pbrtex import render as R
from pbrtex import textures as tx
from pbrtex.conventions import light_vector

pytestmark = [pytest.mark.render, pytest.mark.usefixtures("llvm")]

ELEV = math.radians(55.0)
TAN_E = math.tan(ELEV)
S = 0.01


def tile(h: np.ndarray, s: float = S) -> R.HeightTile:
    h = np.asarray(h, np.float32)
    return R.HeightTile(h, np.full(h.shape + (3,), 0.5, np.float32), s)


def grid_points(n: int, s: float, per_cell: int = 3) -> np.ndarray:
    """World (x, y) of points strictly inside the cells, off the cell diagonals: (n·per_cell)², 2."""
    f = (np.arange(n * per_cell) + 0.29) / per_cell          # sample units, never integer
    g = (np.arange(n * per_cell) + 0.71) / per_cell          # fx != fy: off the (i,j)-(i+1,j+1) diagonals
    fx, fy = np.meshgrid(f, g)
    return np.stack([fx * s, -fy * s], axis=-1)


def test_shadow_of_a_ridge_reaches_h_over_tan_elevation():
    n, height = 80, 0.1234
    reach = height / TAN_E                                   # 0.0864 world units from the crest
    for tilt_deg in (0, 90, 180, 270):
        h = np.zeros((n, n))
        if tilt_deg in (0, 180):
            h[:, 40] = height                                # ridge along y, crest at x = 40 s
        else:
            h[40, :] = height                                # ridge along x, crest at y = -40 s
        pts = grid_points(n, S)
        res = R.probe_surface(tile(h), pts, light_vector(math.radians(tilt_deg), ELEV))
        assert res["lit"].shape == (1, 3 * n, 3 * n) and res["lit"].dtype == bool and res["hit"].all()
        x, y = pts[..., 0], pts[..., 1]
        period = n * S
        # horizontal distance from the point toward the light up to the crest line (periodic)
        d = {0: (40 * S - x), 180: (x - 40 * S), 90: (-40 * S - y), 270: (y + 40 * S)}[tilt_deg] % period
        shadowed = (d > 0) & (d < reach)
        clear = (np.abs(d - reach) > 1e-5) & (np.abs(d) > 1e-5)
        np.testing.assert_array_equal(res["lit"][0][clear], ~shadowed[clear])
        assert clear.mean() > 0.99 and shadowed.any()


def test_diagonal_light_and_periodic_wrap():
    n, height = 64, 0.1
    h = np.zeros((n, n))
    h[:, 2] = height                                         # ridge near the left edge, crest x = 2 s
    pts = grid_points(n, S)
    res = R.probe_surface(tile(h), pts, light_vector(math.radians(45.0), ELEV))
    x = pts[..., 0]
    # the shadow ray runs at 45° to the crest: horizontal path length (2s - x)/cos 45°
    t = ((2 * S - x) % (n * S)) / math.cos(math.radians(45.0))
    shadowed = (t > 0) & (t * TAN_E < height)
    clear = np.abs(t * TAN_E - height) > 1e-5
    np.testing.assert_array_equal(res["lit"][0][clear], ~shadowed[clear])
    assert (shadowed & (x > 50 * S)).any()                   # the shadow wrapped around the tile edge


def test_no_shadow_on_gentle_slopes_and_none_under_an_overhead_light():
    n = 64
    x = np.arange(n) * S
    tri = 0.8 * TAN_E * (0.32 - np.abs((x % 0.64) - 0.32))  # slopes below tan ε: nothing shadowed
    h = np.broadcast_to(tri, (n, n))
    lights = [light_vector(math.radians(t), ELEV) for t in (0, 90, 180, 270, 30)]
    res = R.probe_surface(tile(h), grid_points(n, S), lights)
    assert res["lit"].all()
    wall = np.zeros((n, n))
    wall[:, 10] = 1.0
    assert R.probe_surface(tile(wall), grid_points(n, S), [0.0, 0.0, 1.0])["lit"].all()


def test_triangle_wave_twice_as_steep_as_the_light_is_two_thirds_shadowed():
    """Slope m = 2 tan ε, period P, light from +x.  Rising facets face away (attached).  A point a
    before a valley, at height m·a, sends a ray z = m·a + (a + u) tan ε that meets the rising facet
    z = m·u at u = a (m + tan ε)/(m − tan ε) = 3a, inside the facet (u <= P/2) iff a < P/6."""
    n, period = 32, 0.16
    m = 2 * TAN_E
    x = np.arange(n) * S
    h = np.broadcast_to(m * np.abs((x % period) - period / 2), (n, n))   # valleys at x = 8 s mod P
    pts = grid_points(n, S)
    res = R.probe_surface(tile(h), pts, light_vector(0.0, ELEV))
    u = pts[..., 0] % period                                  # valley at u = P/2
    shadowed = (u > period / 2 - period / 6) & (u < period)
    clear = (np.abs(u - (period / 2 - period / 6)) > 1e-5)
    np.testing.assert_array_equal(res["lit"][0][clear], ~shadowed[clear])
    assert abs(shadowed.mean() - 2 / 3) < 0.02
    # the face normals are those of the two facet planes exactly (float32)
    nz = 1 / math.sqrt(1 + m * m)
    want = np.where((u < period / 2)[..., None], [m * nz, 0.0, nz], [-m * nz, 0.0, nz])
    np.testing.assert_allclose(res["normal"], want, atol=1e-6)
    np.testing.assert_allclose(res["height"], m * np.abs(u - period / 2), atol=1e-5)


def test_scalar_variant_probes_like_llvm():
    n = 16
    rng = np.random.default_rng(3)
    h = rng.uniform(0, 0.03, (n, n))
    pts = grid_points(n, S, 1)[::3, ::3]
    lights = [light_vector(math.radians(t), ELEV) for t in (0, 135)]
    a = R.probe_surface(tile(h), pts, lights, variant="llvm_ad_rgb")
    b = R.probe_surface(tile(h), pts, lights, variant="scalar_rgb")
    R.select_variant("llvm_ad_rgb")
    np.testing.assert_array_equal(a["lit"], b["lit"])
    for k in ("normal", "height", "albedo"):
        np.testing.assert_allclose(a[k], b[k], atol=1e-6)


def test_probe_bad_arguments():
    t = tile(np.zeros((8, 8)))
    with pytest.raises(ValueError, match="xy"):
        R.probe_surface(t, np.zeros((4, 3)), [0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="lights"):
        R.probe_surface(t, np.zeros((4, 2)), [1.0, 0.0])
    with pytest.raises(ValueError, match="above the horizon"):
        R.probe_surface(t, np.zeros((4, 2)), [1.0, 0.0, -0.1])
    with pytest.raises(ValueError, match="lights: light 0 is the zero vector"):
        R.probe_surface(t, np.zeros((4, 2)), [0.0, 0.0, 0.0])


def test_rough_group_casts_shadows_smooth_does_not():
    """The catalogue's rough packings shadow several percent of their area, the isotropic ones ~none."""
    cat = tx.catalogue()
    spacing = 0.005
    lights = [light_vector(math.radians(t), ELEV) for t in (0, 90, 180, 270)]
    frac = {}
    for tid in ("T1", "T2", "T3", "T15", "T16", "T20"):
        s = tx.make_surface(tid, (192, 192), spacing, 7)
        res = R.probe_surface(R.HeightTile.from_surface(s), grid_points(192, spacing, 1), lights)
        frac[tid] = 1.0 - res["lit"].mean()
    for tid, f in frac.items():
        if cat[tid].group == "rough":
            assert f > 0.03, (tid, f)
        elif cat[tid].group == "isotropic":
            assert f < 0.01, (tid, f)


def test_skewed_isotropic_reliefs_cast_a_few_percent_of_shadow():
    """T26–T29 (grains, pits, flakes on a base) shadow 1–6 % of their area at elevation 55° under
    each photometric light, like sandpaper, plaster and stucco, while staying isotropic: the
    fractions of the four tilts agree within a factor 1.5."""
    spacing = 0.005
    lights = [light_vector(math.radians(t), ELEV) for t in (0, 90, 180, 270)]
    for tid in ("T26", "T27", "T28", "T29"):
        s = tx.make_surface(tid, (192, 192), spacing, 7)
        lit = R.probe_surface(R.HeightTile.from_surface(s), grid_points(192, spacing, 1), lights)["lit"]
        frac = 1.0 - lit.mean(axis=(1, 2))
        assert np.all((frac > 0.01) & (frac < 0.06)), (tid, frac)
        assert frac.max() < 1.5 * frac.min(), (tid, frac)
