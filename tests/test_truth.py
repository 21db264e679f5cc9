"""Exact ground truth (:mod:`pbrtex.truth`) against closed forms and independent oracles.

Hand-made surfaces on a mesh of spacing ``S = 2⁻⁷`` with dyadic heights and
albedos, so the float32 mesh holds them exactly and every footprint mean has
a closed form:

* a tilted plane with an albedo ramp (means of linear functions over a pixel
  square are their values at the centre);
* a pyramid ``h = −a|x − x0| − b|y − y0|`` whose apex lies inside a pixel and
  whose faces are unions of mesh cells (separable 1-D means of ``|t|`` and
  ``sign t``);
* a step of height ``H`` over one cell, which also casts a shadow of length
  ``H / tan ε`` for a light along the step's normal.

Orthographic footprints ``2S, 3S, 4S`` (A, B, C: pixels on whole cells) and
``2.5S`` with the view shifted by ``0.3S`` (pixels cutting cells anywhere).
"""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest

from pbrtex import render as R
from pbrtex import truth as T
from pbrtex.truth import _lit as TL  # the lit-fraction internals (certification, line test)
from pbrtex.conventions import light_vector, normal_from_gradient

S = 2.0 ** -7
N_TILE = 256
E = math.pi
C0 = (1.0, -1.0)                      # world position of vertex (128, 128), far from the tile's wrap
FOOTPRINTS = [(2 * S, 0.0), (3 * S, 0.0), (4 * S, 0.0), (2.5 * S, 0.3 * S)]
ELEV = math.radians(55.0)


def make_tile(h_of, rho_of) -> R.HeightTile:
    i, j = np.meshgrid(np.arange(N_TILE), np.arange(N_TILE), indexing="ij")
    x, y = j * S, -i * S
    h = np.asarray(h_of(x, y), np.float64)
    rho = np.asarray(rho_of(x, y), np.float64)
    assert np.array_equal(h.astype(np.float32), h) and np.array_equal(rho.astype(np.float32), rho)  # exact in float32
    return R.HeightTile(h.astype(np.float32), rho.astype(np.float32), S)


def pixel_edges(view: R.View) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World x range of each column and y range of each row of an orthographic view."""
    H, W = view.image_size
    f = view.footprint
    cx, cy = view.centre
    x1 = cx - W * f / 2 + np.arange(W) * f
    y2 = cy + H * f / 2 - np.arange(H) * f
    return x1, x1 + f, y2 - f, y2


def mean_abs(lo: np.ndarray, hi: np.ndarray, t0: float) -> np.ndarray:
    """Mean of |t − t0| over [lo, hi] (antiderivative u|u|/2)."""
    g = lambda t: (t - t0) * np.abs(t - t0) / 2  # noqa: E731
    return (g(hi) - g(lo)) / (hi - lo)


def mean_sign(lo: np.ndarray, hi: np.ndarray, t0: float) -> np.ndarray:
    """Mean of sign(t − t0) over [lo, hi] (antiderivative |u|)."""
    return (np.abs(hi - t0) - np.abs(lo - t0)) / (hi - lo)


def overlap(lo: np.ndarray, hi: np.ndarray, a: float, b: float) -> np.ndarray:
    return np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, None)


def check(got: np.ndarray, want: np.ndarray, scale: float = 1.0) -> None:
    """Equal to float32 precision (the maps are stored as float32)."""
    np.testing.assert_allclose(np.asarray(got, np.float64), want, rtol=2e-6, atol=2e-7 * scale)


def ortho_view(f: float, shift: float, shape=(8, 8), centre=C0) -> R.View:
    return R.View(shape, f, "orthographic", 2.0, centre=(centre[0] + shift, centre[1] - shift))


# --------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("f,shift", FOOTPRINTS)
def test_tilted_plane_with_albedo_ramp(f, shift):
    a, b = 0.25, -0.375
    base, slope = np.array([0.25, 0.5, 0.625]), np.array([0.125, -0.0625, 0.25])
    tile = make_tile(lambda x, y: a * x + b * y - (a * C0[0] + b * C0[1]),
                     lambda x, y: base + slope * ((x / S - 128) / 128)[..., None])
    view = ortho_view(f, shift)
    n = normal_from_gradient(a, b)
    L_lit = light_vector(math.radians(200.0), ELEV)
    L_dark = light_vector(0.0, math.radians(10.0))   # grazing from the rising side: n·L < 0
    assert n @ L_lit > 0 > n @ L_dark
    res = T.footprint_truth(tile, view, [L_lit, L_dark])
    m = res.maps
    x1, x2, y1, y2 = pixel_edges(view)
    xc, yc = (x1 + x2) / 2, (y1 + y2) / 2
    check(m["height"], a * xc[None, :] + b * yc[:, None] - (a * C0[0] + b * C0[1]), 0.1)
    check(m["p"], np.full((8, 8), a))
    check(m["q"], np.full((8, 8), b))
    check(m["normal"], np.broadcast_to(n, (8, 8, 3)))
    alb = base + slope * ((xc / S - 128) / 128)[:, None]            # (W, 3)
    check(m["albedo"], np.broadcast_to(alb, (8, 8, 3)))
    check(m["rho_normal"], np.broadcast_to(alb[:, :, None] * n, (8, 8, 3, 3)))
    assert np.all(m["lit"][0] == 1) and np.all(m["lit"][1] == 0) and np.all(m["hit"] == 1)
    assert all(np.all(v == 0) for v in res.stderr.values()) and not res.fold.any()


@pytest.mark.parametrize("f,shift", FOOTPRINTS)
def test_pyramid_straddling_pixels(f, shift):
    a, b = 0.5, 0.25
    x0, y0 = C0
    rho = np.array([0.25, 0.5, 0.75])
    tile = make_tile(lambda x, y: -a * np.abs(x - x0) - b * np.abs(y - y0),
                     lambda x, y: np.broadcast_to(rho, x.shape + (3,)))
    view = ortho_view(f, shift + 0.5 * S)         # the apex inside a pixel, off its centre
    res = T.footprint_truth(tile, view, [light_vector(0.3, math.radians(80.0))])
    m = res.maps
    x1, x2, y1, y2 = pixel_edges(view)
    assert np.any((x1 < x0) & (x0 < x2)) and np.any((y1 < y0) & (y0 < y2))
    mx, my = mean_abs(x1, x2, x0), mean_abs(y1, y2, y0)
    check(m["height"], -a * mx[None, :] - b * my[:, None], 0.1)
    check(m["p"], np.broadcast_to(-a * mean_sign(x1, x2, x0), (8, 8)))
    check(m["q"], np.broadcast_to(-b * mean_sign(y1, y2, y0)[:, None], (8, 8)))
    # mean normal: the four facets weighted by the pixel's share of each quadrant
    fx = {+1: overlap(x1, x2, x0, np.inf) / f, -1: overlap(x1, x2, -np.inf, x0) / f}
    fy = {+1: overlap(y1, y2, y0, np.inf) / f, -1: overlap(y1, y2, -np.inf, y0) / f}
    nsum = sum(fy[sy][:, None, None] * fx[sx][None, :, None] * normal_from_gradient(-a * sx, -b * sy)
               for sx in (1, -1) for sy in (1, -1))
    check(m["normal"], nsum / np.linalg.norm(nsum, axis=-1, keepdims=True))
    check(m["albedo"], np.broadcast_to(rho, (8, 8, 3)))
    check(m["rho_normal"], rho[None, None, :, None] * nsum[:, :, None, :])
    assert np.all(m["lit"] == 1)


def step_tile(height: float) -> R.HeightTile:
    xs = C0[0]
    return make_tile(lambda x, y: np.clip((x - xs) / S, 0, 1) * height,
                     lambda x, y: np.broadcast_to(np.array([0.5, 0.5, 0.5]), x.shape + (3,)))


@pytest.mark.parametrize("f,shift", FOOTPRINTS)
def test_step_maps_and_its_shadow(f, shift):
    Hs = 0.25
    xs = C0[0]
    tile = step_tile(Hs)
    view = ortho_view(f, shift, shape=(4, 40), centre=(xs - 10 * f, C0[1]))
    tilts = [0.0, 90.0, 180.0]
    res = T.footprint_truth(tile, view, light_vector(np.radians(tilts), ELEV), margin=0.05)
    m = res.maps
    x1, x2, _, _ = pixel_edges(view)
    ramp = overlap(x1, x2, xs, xs + S)
    w = ramp / f
    # height: the ramp part ∫ H (x − xs)/S over the overlap, plus H over the plateau part
    lo, hi = np.clip(x1, xs, xs + S), np.clip(x2, xs, xs + S)
    h_mean = (Hs * ((hi - xs) ** 2 - (lo - xs) ** 2) / (2 * S) + Hs * overlap(x1, x2, xs + S, np.inf)) / f
    check(m["height"], np.broadcast_to(h_mean, (4, 40)), 0.25)
    check(m["p"], np.broadcast_to(Hs / S * w, (4, 40)), Hs / S)
    check(m["q"], np.zeros((4, 40)))
    nsum = (1 - w)[:, None] * np.array([0.0, 0.0, 1.0]) + w[:, None] * normal_from_gradient(Hs / S, 0.0)
    check(m["normal"], np.broadcast_to(nsum / np.linalg.norm(nsum, axis=-1, keepdims=True), (4, 40, 3)))
    check(m["rho_normal"], np.broadcast_to(0.5 * nsum[:, None, :], (4, 40, 3, 3)))
    # light from +x: the ramp faces away, and the low side within H/tan ε of the step top is shadowed
    xb = xs + S - Hs / math.tan(ELEV)
    dark = overlap(x1, x2, xb, xs + S)
    want = np.broadcast_to(1 - dark / f, (4, 40))
    edge = (x1 < xb) & (xb < x2)                              # the column the shadow's edge cuts
    assert edge.sum() == 1
    se = res.stderr["lit"][0]
    # exact (standard error 0) everywhere but where the edge cuts triangles: there the chords'
    # ratio is sampled across the light (chord lengths vary over a triangle); 4 SE (conservative
    # estimate, collapsed strata) plus float rounding
    assert np.all(se[:, ~edge] == 0) and np.all(se[:, edge] > 0)
    check(m["lit"][0][:, ~edge], want[:, ~edge])
    assert np.all(np.abs(m["lit"][0][:, edge] - want[:, edge]) <= 4 * se[:, edge] + 1e-6)
    assert np.all(m["lit"][1] == 1) and np.all(m["lit"][2] == 1)


def test_perspective_tends_to_orthographic_for_a_tiny_field_of_view():
    a, b = 0.5, 0.25
    x0, y0 = C0
    rng = np.random.default_rng(3)
    bumps = np.round(rng.uniform(-1, 1, (N_TILE, N_TILE)) * 2.0 ** 8) * 2.0 ** -16
    tile = make_tile(lambda x, y: -a * np.abs(x - x0) - b * np.abs(y - y0) + bumps,
                     lambda x, y: np.round(rng.uniform(0.2, 0.8, x.shape + (3,)) * 256) / 256)
    f = 2.5 * S
    lights = light_vector(np.radians([0.0, 135.0]), ELEV)
    ortho = T.footprint_truth(tile, ortho_view(f, 0.2 * S), lights, margin=0.05)
    far = T.footprint_truth(tile, R.View((8, 8), f, "perspective", 1e5, centre=(x0 + 0.2 * S, y0 - 0.2 * S)),
                            lights, margin=0.05)
    # parallax ~ h/d ~ 1e-6 of a pixel, below the float32 maps' resolution at these values
    for k in ("height", "p", "q", "normal", "albedo", "rho_normal"):
        np.testing.assert_allclose(far.maps[k], ortho.maps[k], rtol=1e-5, atol=1e-5)
    assert not far.fold.any()


@pytest.mark.parametrize("a,b", [(0.125, -0.0625), (1.5, 0.5)])
def test_perspective_height_of_a_plane_equals_the_exact_integral(a, b):
    """Footprint mean of z over a perspective pixel for a plane: d − K ∬ du dv/(c0 + c1u + c2v), in 50 digits.

    The steep plane's triangles spread in depth by δ ≈ 0.07 (> 0.01): they are subdivided."""
    z0_ = -(a * C0[0] + b * C0[1])
    tile = make_tile(lambda x, y: np.clip(a * x + b * y + z0_, -0.625, 0.25),       # a plane over the view
                     lambda x, y: np.full(x.shape + (3,), 0.5))
    d = 0.3
    view = R.View((6, 6), 4 * S, "perspective", d, centre=(C0[0] + 0.05, C0[1] - 0.03))
    res = T.footprint_truth(tile, view, [])
    getcontext().prec = 50
    H, W = view.image_size
    f, cx, cy = view.footprint, view.centre[0], view.centre[1]
    K = Decimal(d) - Decimal(z0_) - Decimal(a) * Decimal(cx) - Decimal(b) * Decimal(cy)
    c1, c2 = Decimal(a) * Decimal(f) / Decimal(d), -Decimal(b) * Decimal(f) / Decimal(d)
    c0 = 1 - c1 * Decimal(W) / 2 - c2 * Decimal(H) / 2
    G = lambda t: t * t.ln() - t  # noqa: E731
    want = np.zeros((H, W))
    for r in range(H):
        for c in range(W):
            val = lambda u, v: G(c0 + c1 * u + c2 * v)  # noqa: E731
            integral = (val(Decimal(c + 1), Decimal(r + 1)) - val(Decimal(c), Decimal(r + 1))
                        - val(Decimal(c + 1), Decimal(r)) + val(Decimal(c), Decimal(r))) / (c1 * c2)
            want[r, c] = float(Decimal(d) - K * integral)
    assert np.ptp(want) > 0.005 and not res.fold.any()
    check(res.maps["height"], want, 0.1)
    check(res.maps["p"], np.full((H, W), a))
    check(res.maps["normal"], np.broadcast_to(normal_from_gradient(a, b), (H, W, 3)))
    assert res.info["max_delta"] > (0.05 if a > 1 else 1e-3) and T.quadrature_error_bound(res.info["max_delta"]) < 1e-11


def test_rho_normal_of_a_checkerboard_over_a_ridge():
    """Pixels of 2×2 whole cells; each cell planar (the ridge runs along a vertex column), its mean albedo
    the mean of its four corners (bilinear), so B = (E/π)·mean over the cells of (corner mean × cell normal)."""
    a = 0.5
    xr = C0[0]
    hi, lo = np.array([0.75, 0.5, 0.25]), np.array([0.125, 0.25, 0.875])

    def rho(x, y):
        i, j = np.rint(-y / S).astype(int), np.rint(x / S).astype(int)
        odd = ((i // 2 + j // 2) % 2).astype(bool)[..., None]
        return np.where(odd, lo, hi)

    tile = make_tile(lambda x, y: -a * np.abs(x - xr), rho)
    f = 2 * S
    view = R.View((6, 6), f, "orthographic", 2.0, centre=(xr + S, C0[1]))   # the ridge through a pixel's middle
    res = T.footprint_truth(tile, view, [], irradiance=2.0)
    H, W = 6, 6
    x1, _, _, y2 = pixel_edges(view)
    want = np.zeros((H, W, 3, 3))
    want_alb = np.zeros((H, W, 3))
    for r in range(H):
        for c in range(W):
            for di in range(2):
                for dj in range(2):
                    xl, yt = x1[c] + dj * S, y2[r] - di * S             # cell's top-left corner
                    corners = [rho(np.array(xl + u * S), np.array(yt - v * S)) for u in (0, 1) for v in (0, 1)]
                    cm = np.mean(corners, axis=0)
                    n = normal_from_gradient(a if xl + S / 2 < xr else -a, 0.0)
                    want[r, c] += cm[:, None] * n / 4
                    want_alb[r, c] += cm / 4
    check(res.maps["rho_normal"], 2.0 / math.pi * want)
    check(res.maps["albedo"], want_alb)
    assert np.ptp(want[..., 0]) > 0.1     # the pattern and the ridge both matter


# --------------------------------------------------------------------------- lit maps vs brute force
def rough_tile(n=96, seed=0, amp=2.0 ** -6) -> R.HeightTile:
    rng = np.random.default_rng(seed)
    h = np.zeros((n, n))
    for _ in range(40):        # random sharp bumps: cast shadows and steep faces
        ci, cj = rng.integers(0, n, 2)
        r = rng.uniform(2, 6)
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        h += amp * rng.uniform(1, 4) * np.clip(1 - np.hypot(i - ci, j - cj) / r, 0, None) ** 2
    alb = np.clip(0.5 + 0.3 * rng.uniform(-1, 1, (n, n, 3)), 0, 1)
    return R.HeightTile(h.astype(np.float32), alb.astype(np.float32), S)


def brute_lit(P: np.ndarray, tri: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Whether rays P + tL (t > 1e-9) miss every triangle (Möller–Trumbore against all of them)."""
    out = np.ones(len(P), bool)
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pv = np.cross(L, e2)
    det = np.einsum("tk,tk->t", e1, pv)
    for a in range(0, len(P), 64):
        o = P[a:a + 64, None, :] - tri[None, :, 0]
        u = np.einsum("ptk,tk->pt", o, pv) / det
        qv = np.cross(o, e1[None])
        v = (qv @ L) / det
        t = np.einsum("ptk,tk->pt", qv, e2) / det
        hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9) & (np.abs(det) > 0)
        out[a:a + 64] = ~hit.any(axis=1)
    return out


@pytest.fixture(scope="module")
def rough():
    tile = rough_tile()
    view = R.View((12, 12), 2 * S, "orthographic", 2.0, centre=(48 * S, -48 * S))
    mesh = T.Mesh.from_tile(tile, R.mesh_region(view, tile, 0.05))
    faces = np.arange(2 * mesh.n_cells)
    return tile, view, mesh, mesh.face_vertices(faces)


def test_line_test_and_certification_against_brute_force(rough):
    tile, view, mesh, tri = rough
    rng = np.random.default_rng(1)
    nr, nc = mesh.shape
    n = 600
    # random points on random faces near the centre
    faces = rng.integers(0, 2 * mesh.n_cells, 20 * n)
    r, c, _ = mesh.face_cells(faces)
    keep = (np.abs(r - nr // 2) < 12) & (np.abs(c - nc // 2) < 12)
    faces = faces[keep][:n]
    w = rng.dirichlet([1, 1, 1], faces.size)
    P = np.einsum("pk,pkx->px", w, tri[faces])
    for tilt in (0.0, 30.0, 215.0):
        L = light_vector(math.radians(tilt), math.radians(35.0))
        ell, tan_e = TL.light_frame(L)
        phi = P[:, 2] - (P[:, :2] @ ell) * tan_e
        S_ = T.line_max_phi(mesh, P[:, 0], P[:, 1], ell, tan_e, np.full(len(P), 1.0))
        facing = mesh.normals[faces] @ L > 0
        mine = facing & (phi >= S_)
        ref = facing & brute_lit(P + 1e-9 * L, tri, L)
        margin = np.abs(phi - S_)
        assert np.all((mine == ref) | (margin < 1e-9))
        assert 0.05 < (~mine).mean() < 0.95
        cert = T.certified_lit(mesh, L)
        assert np.all(ref[cert[faces]])             # conservative: a certified face is lit everywhere
        assert cert.mean() > 0.2


def _up32(a):
    b = a.astype(np.float32)
    b[b < a] = np.nextafter(b[b < a], np.float32(np.inf))
    return b


@pytest.mark.parametrize("mode", [1, 2], ids=["scatter", "sweep"])
def test_certification_maxima_are_the_strip_maxima(rough, mode):
    """The sweep's maxima (largest φ of a face-away triangle, largest height) over each cell's strip along
    the light, found by scattering/gathering or by the sliding-window sweep, equal the maxima taken
    offset by offset (numpy, from the definitions), and certify the same faces."""
    tile, view, mesh, tri = rough
    nr, nc = mesh.shape
    s = mesh.spacing
    i0, j0 = mesh.origin
    h = mesh.height
    for tilt in (0.0, 30.0, 90.0, 215.0):
        L = light_vector(math.radians(tilt), math.radians(35.0))
        lt = TL.prepare_light(mesh, L, (0, nr - 1, 0, nc - 1), mode=mode)
        ell, tan_e = TL.light_frame(L)
        facing = mesh.normals @ L > 0
        x = (j0 + np.arange(nc)) * s
        y = -(i0 + np.arange(nr)) * s
        phi = h - (x[None, :] * ell[0] + y[:, None] * ell[1]) * tan_e
        p00, p10, p11, p01 = phi[:-1, :-1], phi[1:, :-1], phi[1:, 1:], phi[:-1, 1:]
        fl, fu = facing[:mesh.n_cells].reshape(nr - 1, nc - 1), facing[mesh.n_cells:].reshape(nr - 1, nc - 1)
        rise = np.maximum(np.where(fl, -np.inf, np.maximum(np.maximum(p00, p10), p11)),
                          np.where(fu, -np.inf, np.maximum(np.maximum(p00, p11), p01)))
        hcell = np.maximum(np.maximum(h[:-1, :-1], h[1:, :-1]), np.maximum(h[1:, 1:], h[:-1, 1:]))
        reach = (h.max() - h.min()) / tan_e + 2 * s * math.sqrt(2)
        offsets = TL.strip_offsets(np.array([ell[0], -ell[1]]) / s, 0.0, reach)
        ahead = np.full(rise.shape, -np.inf)
        hahead = np.full(rise.shape, -np.inf)
        for dr, dc in offsets:
            src = (slice(max(dr, 0), nr - 1 + min(dr, 0)), slice(max(dc, 0), nc - 1 + min(dc, 0)))
            dst = (slice(max(-dr, 0), nr - 1 + min(-dr, 0)), slice(max(-dc, 0), nc - 1 + min(-dc, 0)))
            np.maximum(ahead[dst], rise[src], out=ahead[dst])
            np.maximum(hahead[dst], hcell[src], out=hahead[dst])
        tol = 1e-12 * (1 + np.abs(phi).max())
        cert_l = fl & (ahead <= np.minimum(np.minimum(p00, p10), p11) - tol)
        cert_u = fu & (ahead <= np.minimum(np.minimum(p00, p11), p01) - tol)
        assert np.array_equal(lt.cert, np.concatenate([cert_l.ravel(), cert_u.ravel()]))
        assert 0.2 < lt.cert.mean() < facing.mean()
        assert np.array_equal(lt.rise, _up32(ahead))
        unc = (fl & ~cert_l) | (fu & ~cert_u)       # the cells whose reach bound is read
        assert unc.any()
        assert np.array_equal(lt.hahead[unc], _up32(hahead)[unc])
        assert np.all(lt.hahead >= hahead)


def test_lit_maps_agree_with_a_brute_force_reference_within_their_error(rough):
    tile, view, mesh, tri = rough
    lights = light_vector(np.radians([0.0, 30.0, 215.0]), math.radians(35.0))
    res = T.footprint_truth(tile, view, lights, margin=0.05, samples=4, seed=5)
    H, W = view.image_size
    n2 = 32
    g = (np.arange(n2) + 0.5) / n2
    diffs, ses = [], []
    for li, L in enumerate(lights):
        lit, se = res.maps["lit"][li], res.stderr["lit"][li]
        part = np.argwhere((lit > 0) & (lit < 1))[:5]
        assert len(part) >= 3
        for r, c in part:
            # dense midpoint grid in the pixel; orthographic: the surface point above each (x, y)
            x = view.centre[0] + (c + g[None, :] - W / 2) * view.footprint + 0 * g[:, None]
            y = view.centre[1] - (r + g[:, None] - H / 2) * view.footprint + 0 * g[None, :]
            i, j = -y.ravel() / S, x.ravel() / S
            ii, jj = np.floor(i), np.floor(j)
            upper = (i - ii) < (j - jj)
            rr, cc = (ii - mesh.origin[0]).astype(int), (jj - mesh.origin[1]).astype(int)
            f_ = np.where(upper, mesh.n_cells, 0) + rr * (mesh.shape[1] - 1) + cc
            Pv = tri[f_]
            Nn = np.cross(Pv[:, 1] - Pv[:, 0], Pv[:, 2] - Pv[:, 0])
            z = (np.einsum("pk,pk->p", Nn, Pv[:, 0]) - Nn[:, 0] * x.ravel() - Nn[:, 1] * y.ravel()) / Nn[:, 2]
            P = np.stack([x.ravel(), y.ravel(), z], -1)
            ref = ((mesh.normals[f_] @ L > 0) & brute_lit(P + 1e-9 * L, tri, L)).mean()
            diffs.append(lit[r, c] - ref)
            ses.append(se[r, c])
    diffs, ses = np.array(diffs), np.array(ses)
    # the chords are exact along the light and stratified across it; the reference's own error is
    # below 1/32 of the shadow edge's length per pixel (midpoint grid): rms bound = SE rms + that
    assert np.sqrt(np.mean(diffs ** 2)) < 1.5 * np.sqrt(np.mean(ses ** 2)) + 0.01
    assert abs(diffs.mean()) < 0.01


def test_fold_pixels_are_sampled_and_agree_with_the_ray_cast(llvm):
    """A steep bump near the edge of a wide perspective view: the projection folds there."""
    n = 128
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    h = 0.08 * np.clip(1 - np.hypot(i - 64, j - 90) / 4.0, 0, None) ** 0.5     # a steep spike near the edge
    tile = R.HeightTile(h.astype(np.float32), np.full((n, n, 3), 0.6, np.float32), S)
    view = R.View((16, 16), 2 * S, "perspective", 0.12, centre=(80 * S, -64 * S))
    scene = R.load_scene(tile, view, R.RenderSettings(spp=1), margin=0.02)
    ex = scene.truth([light_vector(1.0, ELEV)], samples=4, seed=2)
    rc = scene.truth([light_vector(1.0, ELEV)], samples=8, method="raycast")
    fold = ex["fold"]
    assert 0 < fold.sum() < 40
    se = ex["stderr"]
    assert np.all(se["height"][~fold] == 0) and np.all(se["height"][fold] >= 0)
    # the 64-ray cast has an error of the same order as the 2×(12²)-ray sampling: compare loosely
    dh = np.abs(ex["height"] - rc["height"])[fold]
    assert np.median(dh) < 3 * np.median(se["height"][fold]) + 2e-4
    # the exact pixels agree with the ray cast to its quadrature error
    assert np.median(np.abs(ex["height"] - rc["height"])[~fold]) < 2e-4


# --------------------------------------------------------------------------- photometric stereo
def test_least_squares_ps_of_a_shadow_free_render_recovers_rho_normal(llvm):
    n = 128
    rng = np.random.default_rng(1)
    ii, jj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = jj * 0.005, -ii * 0.005
    per = n * 0.005
    h = sum(0.6 / 3 / (2 * np.pi * math.hypot(fx, fy) / per)
            * np.sin(2 * np.pi * (fx * x + fy * y) / per + rng.uniform(0, 2 * np.pi))
            for fx, fy in ((1, 2), (3, -1), (2, 3)))
    alb = np.clip(np.array([0.2, 0.5, 0.8]) * (1 + 0.5 * rng.uniform(-1, 1, (n, n, 1))), 0, 1)
    tile = R.HeightTile(h.astype(np.float32), alb.astype(np.float32), 0.005)
    view = R.View((20, 20), 0.01, "perspective", 1.5)
    scene = R.load_scene(tile, view, R.RenderSettings(spp=64), margin=0.1)
    Ls = light_vector(np.radians([0, 90, 180, 270]), ELEV)
    truth = scene.truth(Ls, samples=4)
    assert np.all(truth["lit"] == 1) and np.all(truth["stderr"]["lit"] == 0)   # no shadow at all: exact
    bs = []
    for seed in (5, 6):
        imgs = []
        for L in Ls:
            scene.set_light(L)
            imgs.append(scene.render(seed=seed).astype(np.float64))
        bs.append(np.einsum("kl,khwc->hwcl", np.linalg.pinv(Ls).T, np.stack(imgs)))   # (H, W, 3ch, 3xyz)
    B = truth["rho_normal"].astype(np.float64)
    noise = np.sqrt(np.mean((bs[0] - bs[1]) ** 2) / 2)        # Monte Carlo error of one b (64 spp)
    err = bs[0] - B
    assert noise < 2e-3
    # the truth is exact: PS differs from it by the Monte Carlo noise alone (rms within 20 %,
    # an estimate from 3600 values is good to ~2 %), and no bias beyond 4 standard errors of the mean
    assert np.sqrt(np.mean(err ** 2)) < 1.2 * noise
    assert np.all(np.abs(err.reshape(-1, 9).mean(axis=0)) < 4 * noise / math.sqrt(400))


# --------------------------------------------------------------------------- misc
def test_deterministic_for_a_seed_and_mesh_covering(rough):
    tile, view, mesh, _ = rough
    L = [light_vector(0.5, math.radians(35.0))]
    a = T.footprint_truth(tile, view, L, margin=0.05, seed=7)
    b = T.footprint_truth(tile, view, L, margin=0.05, seed=7)
    c = T.footprint_truth(tile, view, L, margin=0.05, seed=8)
    assert all(np.array_equal(a.maps[k], b.maps[k]) for k in a.maps)
    assert not np.array_equal(a.maps["lit"], c.maps["lit"])
    assert np.array_equal(a.maps["normal"], c.maps["normal"])      # the geometry is not sampled
    np.testing.assert_allclose(a.maps["hit"], 1.0, atol=1e-12)


def test_lights_of_any_length_are_normalised():
    """The truth takes light vectors of any non-zero length (conventions.unit_lights, tol=None): a light
    given twice as long gives the same maps, bit for bit (the lit test sees only its direction)."""
    tile = rough_tile(n=16)
    view = R.View((4, 4), 2 * S, "orthographic", 2.0, centre=(8 * S, -8 * S))
    L = light_vector(0.5, math.radians(35.0))
    a = T.footprint_truth(tile, view, [L], seed=1)
    b = T.footprint_truth(tile, view, [2.0 * L], seed=1)
    assert all(np.array_equal(a.maps[k], b.maps[k]) for k in a.maps)


def test_bad_input():
    tile = rough_tile(n=16)
    view = R.View((4, 4), 2 * S, "orthographic", 2.0, centre=(8 * S, -8 * S))
    with pytest.raises(ValueError, match="samples"):
        T.footprint_truth(tile, view, [], samples=0)
    with pytest.raises(ValueError, match="above the horizon"):
        T.footprint_truth(tile, view, [[0.0, 0.0, -1.0]])
    with pytest.raises(ValueError, match="lights: light 1 is the zero vector"):
        T.footprint_truth(tile, view, [[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
