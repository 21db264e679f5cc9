"""Rendered prediction: the surface recovered by CPS rendered with the far camera.

Oracles, each independent of the code under test:

* the local model :func:`pbrtex.relight.render` and :func:`pbrtex.predict.direct` on shadow-free
  surfaces (docs/DESIGN.md §2: where nothing is shadowed a far pixel is the mean of the near radiance, so the
  facet mesh must reproduce them where its construction says it does);
* Mitsuba renders of the true surface (the rig's height-field mesh, :func:`pbrtex.render.load_scene`)
  at the far distance, for the shadows and the sub-pixel reconstruction;
* closed forms for the mesh geometry (vertices on the plane, on the corner rays) and for the support
  masks (the shadow reach ``(z_max − z)/tan ε``).

Monte Carlo bounds: two renders with independent seeds separate noise from bias (as in
tests/test_predict_render.py): per pixel ``a = |P₁ − Q|²`` and ``b = |P₁ − P₂|²/2`` have
``E[a − b] = bias²`` for a deterministic reference ``Q``, and ``c = (P₁ − Q)·(P₂ − Q)`` has
``E[c] = bias²`` with no noise term; "within noise" is ``|mean| < 4`` standard errors.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import smooth_tile
from pbrtex import cps, metrics, predict, relight, surface
from pbrtex import render as R
from pbrtex.conventions import light_vector, normal_from_gradient

pytestmark = pytest.mark.render

ELEV = np.radians(55.0)
F = 0.01                                   # near footprint
PHOTOMETRIC = light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), ELEV)


def view(n: int, camera: str, k: float = 1.0) -> R.View:
    d = n * F / 2 / np.tan(np.radians(15.0))
    return R.View((n, n), k * F, camera, k * d)


def photometric_cps(tile: R.HeightTile, v: R.View, variant: str, spp: int = 16, seed: int = 0) -> cps.CPSResult:
    scene = R.load_scene(tile, v, R.RenderSettings(spp=spp), margin=0.15, variant=variant)
    imgs = []
    for kk, L in enumerate(PHOTOMETRIC):
        scene.set_light(L)
        imgs.append(scene.render(seed=seed + kk).astype(np.float64))
    return cps.solve(np.stack(imgs), PHOTOMETRIC)


def far_crop(tile: R.HeightTile, n: int, camera: str, k: float, lights, spp: int, variant: str,
             seed: int = 1000) -> list[np.ndarray]:
    """Far renders of the true surface, cropped to the direct prediction's frame (integral offset)."""
    scene = R.load_scene(tile, view(n, camera, k), R.RenderSettings(spp=spp), margin=0.15, variant=variant)
    off = (n - n / k) / 2
    assert off == int(off)
    nf = int(n // k)
    out = []
    for i, L in enumerate(lights):
        scene.set_light(L)
        out.append(scene.render(seed=seed + i).astype(np.float64)[int(off):int(off) + nf, int(off):int(off) + nf])
    return out


def luv(x: np.ndarray) -> np.ndarray:
    return metrics.luv_image(x)


def paired(p1: list[np.ndarray], p2: list[np.ndarray], ref: list[np.ndarray]) -> tuple[float, float, float, float]:
    """Mean and standard error of ``a − b`` and of ``c`` (module docstring) over the pixels finite in all."""
    ab, cc = [], []
    for x1, x2, r in zip(p1, p2, ref):
        l1, l2, lr = luv(x1), luv(x2), luv(r)
        ok = np.isfinite(l1).all(-1) & np.isfinite(l2).all(-1) & np.isfinite(lr).all(-1)
        d1, d2 = (l1 - lr)[ok], (l2 - lr)[ok]
        ab.append(np.sum(d1 ** 2, -1) - np.sum((l1 - l2)[ok] ** 2, -1) / 2)
        cc.append(np.sum(d1 * d2, -1))
    ab, cc = np.concatenate(ab), np.concatenate(cc)
    return ab.mean(), ab.std() / np.sqrt(ab.size), cc.mean(), cc.std() / np.sqrt(cc.size)


# --------------------------------------------------------------------- the near view itself

@pytest.fixture(scope="module")
def smooth_near(variant):
    tile = smooth_tile(speckle=False)
    out = {"variant": variant, "tile": tile}
    for cam in ("orthographic", "perspective"):
        out[cam] = photometric_cps(tile, view(24, cam), variant)
    return out


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
@pytest.mark.parametrize("subdivision", [1, 2])
def test_near_render_reproduces_relighting(smooth_near, camera, subdivision):
    """At ratio 1 every near pixel sees only its own facets, shaded with the CPS normal and albedo
    (sub-facets: mean albedo·normal = the pixel's, exactly): on a shadow-free surface the render is
    relight.render.  Multijitter 16 spp puts one 2 × 2 stratum on each sub-cell, so even the
    sub-facet mean is sampled exactly: the bound is float32 rounding."""
    res = smooth_near[camera]
    assert res.valid.all()
    pr = predict.rendered_predictor(res, 1.0, view(24, camera), subdivision=subdivision, border="view",
                                    variant=smooth_near["variant"])
    assert pr.shape == res.shape and pr.support.all()
    for i, L in enumerate(light_vector(np.radians([30.0, 200.0]), ELEV)):
        got = pr.predict(L, seed=i)
        want = relight.render(res, L)
        np.testing.assert_allclose(got, want, rtol=2e-6, atol=2e-6)


# --------------------------------------------------------------------- integer ratio

@pytest.fixture(scope="module")
def ortho48():
    """48-px orthographic CPS of the smooth surface (llvm_ad_rgb only: the statistics need many samples)."""
    ok, msg = R.llvm_status()
    if not ok:
        pytest.skip(f"llvm_ad_rgb unusable here: {msg}")
    R.select_variant("llvm_ad_rgb")
    tile = smooth_tile(speckle=False)
    return tile, photometric_cps(tile, view(48, "orthographic"), "llvm_ad_rgb")


def test_integer_ratio_equals_direct_within_mc_noise(ortho48):
    """Orthographic, ratio 2, shadow-free: each far pixel covers 2 × 2 whole near pixels, so the rendered
    prediction is their mean radiance — predict.direct — up to Monte Carlo noise.  With the
    independent sampler there is noise; the bias statistics must vanish within 4 standard errors,
    and the same statistics detect a one-pixel shift of the reference (the test has power)."""
    _, res = ortho48
    lights = light_vector(np.radians([30.0, 150.0, 250.0]), ELEV)
    pr = predict.rendered_predictor(res, 2.0, view(48, "orthographic"), sampler="independent", spp=16,
                                    border="view")
    r1 = [pr.predict(L, seed=10 + i) for i, L in enumerate(lights)]
    r2 = [pr.predict(L, seed=20 + i) for i, L in enumerate(lights)]
    ref = [predict.direct(res, L, 2.0) for L in lights]
    assert r1[0].shape == ref[0].shape == (24, 24, 3)
    noise = np.mean([metrics.image_error(a, b).mse for a, b in zip(r1, r2)])
    assert noise > 0                               # the independent sampler leaves noise to test against
    ex, se_ex, c, se_c = paired(r1, r2, ref)
    assert abs(ex) < 4 * se_ex and abs(c) < 4 * se_c, (ex, se_ex, c, se_c)
    shifted = [np.roll(x, 1, axis=1) for x in ref]
    ex2, se2, c2, sc2 = paired(r1, r2, shifted)
    assert ex2 > 10 * se2 and c2 > 10 * sc2


def test_integer_ratio_stratified_is_exact(ortho48):
    """Multijitter 16 spp = 4 × 4 strata per far pixel; at ratio 2 with 2 × 2 sub-facets each stratum
    is exactly one sub-cell, so the pixel mean is the exact sub-facet mean: direct up to float32."""
    _, res = ortho48
    pr = predict.rendered_predictor(res, 2.0, view(48, "orthographic"), spp=16, subdivision=2, border="view")
    for i, L in enumerate(light_vector(np.radians([45.0, 300.0]), ELEV)):
        np.testing.assert_allclose(pr.predict(L, seed=i), predict.direct(res, L, 2.0), rtol=2e-6, atol=2e-6)


# --------------------------------------------------------------------- non-integer ratio

def test_beats_direct_at_ratio_1_5_against_the_far_render(ortho48):
    """Ratio 1.5: a far pixel covers half of some near pixels, inside which the radiance varies; direct
    (box) treats them as uniform, the 2 × 2 sub-facets reconstruct them linearly (their borders lie on
    the far pixel borders).  Against a 256-spp far render of the true surface the rendered prediction
    has the smaller image error, by more than 4 standard errors of the paired per-pixel difference
    (its own Monte Carlo noise included)."""
    tile, res = ortho48
    lights = light_vector(np.radians([30.0, 150.0, 250.0]), ELEV)
    far = far_crop(tile, 48, "orthographic", 1.5, lights, spp=256, variant="llvm_ad_rgb")
    pr = predict.rendered_predictor(res, 1.5, view(48, "orthographic"), border="view")
    diff = []
    for i, (L, fr) in enumerate(zip(lights, far)):
        ren, ima = luv(pr.predict(L, seed=i)), luv(predict.direct(res, L, 1.5))
        lf = luv(fr)
        ok = np.isfinite(ren).all(-1)
        diff.append(np.sum((ren - lf)[ok] ** 2, -1) - np.sum((ima - lf)[ok] ** 2, -1))
    d = np.concatenate(diff)
    assert d.mean() < -4 * d.std() / np.sqrt(d.size), (d.mean(), d.std() / np.sqrt(d.size))
    # uniform pixels (subdivision 1) are the box weights again: no better than direct within noise
    pr1 = predict.rendered_predictor(res, 1.5, view(48, "orthographic"), subdivision=1, border="view",
                                     sampler="independent")
    r1 = [pr1.predict(L, seed=40 + i) for i, L in enumerate(lights)]
    r2 = [pr1.predict(L, seed=50 + i) for i, L in enumerate(lights)]
    ex, se, c, sc = paired(r1, r2, [predict.direct(res, L, 1.5) for L in lights])
    assert abs(ex) < 4 * se and abs(c) < 4 * sc


# --------------------------------------------------------------------- cast shadows

def wall_tile(n: int = 400, s: float = 0.0025) -> R.HeightTile:
    """A straight ridge along y: top 0.04 wide at height 0.06, sides of slope 2 (63°), on flat ground;
    uniform grey albedo 0.6.  Period 1 world unit in x."""
    j = np.arange(n)
    x = j * s
    x = np.where(x >= 0.5, x - 1.0, x)
    h = np.clip(np.minimum(0.06 + 2.0 * x, 0.06 - 2.0 * (x - 0.04)), 0.0, 0.06)
    h = np.broadcast_to(h[None, :], (n, n))
    return R.HeightTile(h.astype(np.float32), np.full((n, n, 3), 0.6, np.float32), s)


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_wall_shadow_where_the_far_render_has_it(variant, camera):
    """A ridge lit from +x at elevation 30°: its left side is in attached shadow and it casts a shadow
    ~0.07 world units (3.7 far pixels) long on the ground (0.06 / tan 30° from the top edge).  Through
    the whole pipeline (near photometric renders at 55°, CPS, heights, rendered prediction at ratio 2)
    the shadow mask (radiance below half the lit ground's 0.6 sin 30°) overlaps the far render's with
    IoU >= 0.8; the direct prediction, which has only the attached part, does not (IoU < 0.5)."""
    tile = wall_tile()
    res = photometric_cps(tile, view(32, camera), variant)
    L = light_vector(0.0, np.radians(30.0))
    far = far_crop(tile, 32, camera, 2.0, [L], spp=16, variant=variant)[0]
    ren = predict.rendered(res, L, 2.0, view(32, camera), seed=3, variant=variant)
    sup = np.isfinite(ren).all(-1)
    lit = 0.6 * L[2]
    true = (far.mean(-1) < 0.5 * lit) & sup
    pred = (ren.mean(-1) < 0.5 * lit) & sup
    direct = (predict.direct(res, L, 2.0).mean(-1) < 0.5 * lit) & sup
    assert true.sum() >= 3 * 16                         # the shadow band lies inside the support
    iou = (true & pred).sum() / (true | pred).sum()
    assert iou >= 0.8, iou
    assert (true & direct).sum() / (true | direct).sum() < 0.5


# --------------------------------------------------------------------- support and border

@dataclasses.dataclass
class FakeCPS:
    """A CPS-like result built by hand: p, q, albedo (image units), normal, valid."""

    p: np.ndarray
    q: np.ndarray
    albedo: np.ndarray
    valid: np.ndarray

    @property
    def normal(self) -> np.ndarray:
        return normal_from_gradient(self.p, self.q)

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape


def flat_result(n: int = 24) -> FakeCPS:
    return FakeCPS(np.zeros((n, n)), np.zeros((n, n)), np.full((n, n, 3), 0.5), np.ones((n, n), bool))


def bump_surface(res: FakeCPS, z: float) -> surface.RecoveredSurface:
    """The flat result with one raised pixel at the centre (height z): z_max = z, elsewhere 0."""
    h = np.zeros(res.shape)
    h[res.shape[0] // 2, res.shape[1] // 2] = z
    return surface.RecoveredSurface(height=h, albedo=res.albedo, valid=res.valid, footprint=F, method="hand",
                                    n_components=1)


def test_nan_where_coverage_fails_like_direct(variant):
    res = flat_result()
    res.valid[4:10, 6:9] = False
    L = light_vector(np.radians(40.0), ELEV)
    ren = predict.rendered(res, L, 1.5, view(24, "orthographic"), border="view", variant=variant)
    ima = predict.direct(res, L, 1.5)
    assert ren.shape == ima.shape == (16, 16, 3)
    np.testing.assert_array_equal(np.isnan(ren), np.isnan(ima))
    assert np.isnan(ima).any()


def test_shadow_border_is_the_reach_toward_the_light(variant):
    """Flat ground at z = 0 with one pixel raised to z = 0.0286 (z_max): the reach is 0.0286/tan 55°
    = 0.02 world units = 2 near pixels = 1 far pixel at ratio 2; lit from +x (tilt 0) only the
    rightmost far column can be shadowed from outside; from tilt 225° (down-left) the leftmost column
    and the bottom row (the reach of a pixel's corner along each axis is 0.02 cos 45° < 1 far px)."""
    res = flat_result()
    z = 0.02 * np.tan(ELEV)
    pr = predict.rendered_predictor(res, 2.0, view(24, "orthographic"), recovered=bump_surface(res, z),
                                    detrend="none", variant=variant)
    assert pr.z_range[1] == pytest.approx(z, rel=1e-6)
    b = pr.shadow_border(light_vector(0.0, ELEV))
    want = np.zeros((12, 12), bool)
    want[:, -1] = True
    # the raised pixel's own far pixel has z_low = 0 too (its neighbours), so every far pixel has reach 0.02
    np.testing.assert_array_equal(b, want)
    b = pr.shadow_border(light_vector(np.radians(225.0), ELEV))
    want = np.zeros((12, 12), bool)
    want[:, 0] = want[-1, :] = True
    np.testing.assert_array_equal(b, want)
    img = pr.predict(light_vector(0.0, ELEV), seed=0)
    assert np.isnan(img[:, -1]).all() and np.isfinite(img[:, :-1]).all()


def test_perspective_edge_flagged_only_with_relief_at_the_edge(variant):
    """A far ray at the frame edge is inside the near view at height z only if
    ``X (D − z)/D <= X (d − z)/d``: always for z <= 0, never for z > 0 at the very edge.  Flat ground:
    every far pixel is supported; the right border raised (away from the corners, whose bands the
    top and bottom edges also consult: 2k + 1 = 5 near pixels): the rightmost far column is not."""
    res = flat_result()
    v = view(24, "perspective")
    pr = predict.rendered_predictor(res, 2.0, v, recovered=bump_surface(res, 0.0), border="view", detrend="none",
                                    variant=variant)
    assert pr.support.all()
    h = np.zeros(res.shape)
    h[6:18, -1] = 0.01                       # the right column raised, outside the corner bands
    rs = dataclasses.replace(bump_surface(res, 0.0), height=h)
    pr = predict.rendered_predictor(res, 2.0, v, recovered=rs, border="view", detrend="none", variant=variant)
    want = np.ones((12, 12), bool)
    want[:, -1] = False
    np.testing.assert_array_equal(pr.support, want)


def test_frame_window_is_the_far_cameras_pixels(variant):
    """The window of frame_view (principal point shifted, camera on the axis) renders the same rays as the
    full far camera's pixels [o, o + H'): a mesh rendered both ways agrees within Monte Carlo noise
    (one-pixel-shifted statistics do not), perspective with relief so that a wrong ray shows."""
    tile = smooth_tile(speckle=False)
    res = photometric_cps(tile, view(24, "perspective"), variant)
    v = view(24, "perspective")
    pr = predict.rendered_predictor(res, 2.0, v, border="view", sampler="independent", variant=variant)
    full = R.View((24, 24), 2 * F, "perspective", 2 * v.camera_distance)
    L = light_vector(np.radians(120.0), ELEV)
    # the same mesh through the full far camera: rebuild it the way rendered_predictor does
    rs = surface.from_cps(res, F)
    n_sub, a_sub = predict.subfacet_shading(rs.albedo, res.normal, res.valid, 2)
    arrays = R.facet_mesh_arrays(rs.height, res.p, res.q, n_sub, v, subdivision=2)
    scene = R.load_facet_scene(arrays, a_sub, full, R.RenderSettings(spp=16, sampler="independent"), light=L,
                               variant=variant)
    c = [scene.render(seed=s)[6:18, 6:18].astype(np.float64) for s in (1, 2)]
    w = [pr.predict(L, seed=s) for s in (3, 4)]
    ex, se, cc, sc = paired([w[0]], [w[1]], [c[0]])
    # c[0] is noisy too: its noise adds MSE(c1, c2)/2 to E[a - b] (over the pixels the window supports:
    # the outer ring, where the full camera sees past the mesh's edge, is NaN in the window)
    extra = metrics.image_error(c[0], c[1], valid=np.isfinite(w[0]).all(-1)).mse / 2
    assert abs(ex - extra) < 4 * se + 1e-9 and abs(cc) < 4 * sc, (ex, extra, se, cc, sc)
    ex2, se2, _, _ = paired([w[0]], [w[1]], [np.roll(c[0], 1, axis=0)])
    assert ex2 - extra > 4 * se2


def test_same_seed_same_image(variant):
    """A rendered prediction is a function of its seed: bitwise equal for one seed (also after rendering
    another light in between), different for another (independent sampler)."""
    res = flat_result()
    res.p[:] = np.linspace(-0.2, 0.2, 24)[None, :]
    pr = predict.rendered_predictor(res, 1.5, view(24, "orthographic"), sampler="independent", variant=variant)
    L1, L2 = light_vector(np.radians(20.0), ELEV), light_vector(np.radians(200.0), ELEV)
    a = pr.predict(L1, seed=5)
    pr.predict(L2, seed=5)
    np.testing.assert_array_equal(pr.predict(L1, seed=5), a)
    assert not np.array_equal(pr.predict(L1, seed=6), a, equal_nan=True)
    if variant == "llvm_ad_rgb":
        # camera hits kept across lights (render_prediction.camera_samples = "shared"): the same bits
        b = pr.predict(L2, seed=5)
        pr.scene.keep_hits = True
        for L, want in ((L1, a), (L2, b), (L1, a)):
            np.testing.assert_array_equal(pr.predict(L, seed=5), want)
        assert pr.scene._hits is not None


# --------------------------------------------------------------------- pure functions

def test_subfacet_shading_keeps_the_pixel_mean_and_a_linear_field():
    """mean_j albedo_cj n_j = albedo_c n exactly; for a field b̄ = ā n linear in the pixel coordinates
    the sub-facet b̄_j is the field at the sub-cell centre (interior pixels: central slopes)."""
    H, W = 6, 7
    r, c = np.meshgrid(np.arange(H), np.arange(W), indexing="ij")
    b = np.stack([0.02 * c - 0.05, -0.03 * r + 0.04, 0.6 + 0.01 * r + 0.02 * c], -1)   # linear in (r, c)
    abar = np.linalg.norm(b, axis=-1)
    n = b / abar[..., None]
    colour = np.array([1.2, 1.0, 0.8])
    albedo = abar[..., None] * colour
    nj, aj = predict.subfacet_shading(albedo, n, np.ones((H, W), bool), 2)
    assert nj.shape == aj.shape == (12, 14, 3)
    m = (aj[..., None, :] * nj[..., :, None]).reshape(H, 2, W, 2, 3, 3).mean(axis=(1, 3))   # mean of a_c n
    np.testing.assert_allclose(m, albedo[..., None, :] * n[..., :, None], rtol=1e-12, atol=1e-14)
    # interior sub-facet (2i + β, 2j + α) has b̄ at (i + (β − ½)/2, j + (α − ½)/2)
    bj = (aj.mean(-1) / colour.mean())[..., None] * nj
    for i, j, be, al in ((2, 3, 0, 1), (3, 2, 1, 0), (1, 4, 1, 1)):
        rr, cc = i + (be - 0.5) / 2, j + (al - 0.5) / 2
        want = np.array([0.02 * cc - 0.05, -0.03 * rr + 0.04, 0.6 + 0.01 * rr + 0.02 * cc])
        np.testing.assert_allclose(bj[2 * i + be, 2 * j + al], want, rtol=1e-12)
    n1, a1 = predict.subfacet_shading(albedo, n, np.ones((H, W), bool), 1)
    np.testing.assert_array_equal(n1, n)
    np.testing.assert_array_equal(a1, albedo)


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
@pytest.mark.parametrize("mesh", ["continuous", "facets"])
def test_mesh_of_a_plane(camera, mesh):
    """Heights on one plane z = 0.01 + 0.3 x − 0.2 y: every vertex lies on the plane, on a corner ray of
    its cell, and the facet mesh needs no wall (the facets' edges meet)."""
    n = 5
    v = R.View((n, n), F, camera, 0.5)
    X0, Y0 = np.meshgrid((np.arange(n) + 0.5 - n / 2) * F, -(np.arange(n) + 0.5 - n / 2) * F)
    plane = lambda x, y: 0.01 + 0.3 * x - 0.2 * y  # noqa: E731
    if camera == "perspective":   # the centre ray meets the plane at z: x = X0 (d − z)/d
        z = (0.01 + (0.3 * X0 - 0.2 * Y0)) / (1 + (0.3 * X0 - 0.2 * Y0) / 0.5)
    else:
        z = plane(X0, Y0)
    nrm = np.repeat(np.repeat(normal_from_gradient(np.full((n, n), 0.3), np.full((n, n), -0.2)), 2, 0), 2, 1)
    m = R.facet_mesh_arrays(z, np.full((n, n), 0.3), np.full((n, n), -0.2), nrm, v, subdivision=2, mesh=mesh)
    assert m.faces.shape[0] == 2 * (2 * n) ** 2 and m.vertices.shape[0] == 4 * (2 * n) ** 2
    x, y, zz = (m.vertices[:, i].astype(np.float64) for i in range(3))
    np.testing.assert_allclose(zz, plane(x, y), atol=1e-6)
    s = (0.5 - zz) / 0.5 if camera == "perspective" else 1.0
    u, w = x / s / (F / 2), y / s / (F / 2)           # z = 0 offsets in sub-cell units: integers
    np.testing.assert_allclose(u, np.round(u), atol=1e-3)
    np.testing.assert_allclose(w, np.round(w), atol=1e-3)
    np.testing.assert_allclose(m.normals, np.repeat(nrm.reshape(-1, 3), 4, axis=0), atol=1e-6)


def test_facet_walls_close_a_step():
    """Two flat pixels at heights 0 and 0.02 (orthographic): one wall between them, vertical, spanning
    exactly the gap; the continuous mesh instead averages the shared corners (0.01)."""
    v = R.View((1, 2), F, "orthographic", 1.0)
    h = np.array([[0.0, 0.02]])
    up = np.tile([0.0, 0.0, 1.0], (1, 2, 1))
    m = R.facet_mesh_arrays(h, np.zeros((1, 2)), np.zeros((1, 2)), up, v, mesh="facets")
    assert m.faces.shape[0] == 2 * 2 + 2            # two facets and one wall (two triangles)
    wall = m.vertices[m.faces[4:]].reshape(-1, 3)
    np.testing.assert_allclose(wall[:, 0], 0.0, atol=1e-7)     # on the shared edge x = 0
    assert wall[:, 2].min() == pytest.approx(0.0, abs=1e-7) and wall[:, 2].max() == pytest.approx(0.02)
    np.testing.assert_allclose(np.abs(m.normals[8:, 0]), 1.0, atol=1e-6)   # horizontal wall normal
    c = R.facet_mesh_arrays(h, np.zeros((1, 2)), np.zeros((1, 2)), up, v, mesh="continuous")
    on_edge = np.isclose(c.vertices[:, 0], 0.0, atol=1e-7)
    np.testing.assert_allclose(c.vertices[on_edge, 2], 0.01, atol=1e-7)


def test_detrend_removes_exactly_the_polynomial():
    """A quadratic in (row, col) plus a relief orthogonal to every polynomial of degree <= 2 on the grid
    (the discrete orthogonal cubic in the row: Gram-Schmidt of r³ against 1, r, r²): "quadratic"
    returns the relief exactly; "plane" leaves the curvature; "none" is the input."""
    H, W = 12, 16
    r, c = np.meshgrid(np.arange(H, dtype=float), np.arange(W, dtype=float), indexing="ij")
    trend = 0.3 + 0.01 * r - 0.02 * c + 1e-3 * r * r - 2e-3 * r * c + 5e-4 * c * c
    x = np.arange(H, dtype=float)
    basis = [np.ones(H), x, x * x]
    cubic = x ** 3
    Q, _ = np.linalg.qr(np.stack(basis, 1))
    cubic = cubic - Q @ (Q.T @ cubic)
    relief = 0.05 * np.broadcast_to(cubic[:, None] / np.abs(cubic).max(), (H, W))
    out = predict.detrend_height(trend + relief, "quadratic")
    np.testing.assert_allclose(out, relief, atol=1e-12)
    plane = predict.detrend_height(trend + relief, "plane")
    assert np.abs(plane - relief).max() > 1e-2
    np.testing.assert_array_equal(predict.detrend_height(trend, "none"), trend)
    with pytest.raises(ValueError, match="detrend"):
        predict.detrend_height(trend, "cubic")
    with pytest.raises(ValueError, match="height"):
        predict.detrend_height(np.full((3, 3), np.nan))


def test_frame_view_geometry():
    """The frame of direct: floor(H/k) pixels of k f, starting at the near view's top-left corner."""
    v = R.View((96, 96), F, "perspective", 1.8)
    fr = predict.frame_view(v, 1.5)
    assert fr.image_size == (64, 64) and fr.footprint == pytest.approx(1.5 * F)
    assert fr.camera_distance == pytest.approx(2.7)
    assert fr.centre == pytest.approx((0.0, 0.0))    # 64 × 1.5 = 96: the whole near view
    fr = predict.frame_view(R.View((10, 10), F, "orthographic", 1.0), 1.5)
    # 6 far pixels of 0.015 from x = −0.05: centre −0.05 + 0.045; y from +0.05 down: 0.05 − 0.045
    assert fr.image_size == (6, 6) and fr.centre == pytest.approx((-0.005, 0.005))


def test_input_validation():
    res = flat_result(8)
    v = view(8, "orthographic")
    L = light_vector(0.0, ELEV)
    with pytest.raises(ValueError, match="view: image_size"):
        predict.rendered_predictor(res, 2.0, view(9, "orthographic"))
    with pytest.raises(ValueError, match="view: expected a pbrtex.render.View"):
        predict.rendered_predictor(res, 2.0, (8, 8))
    with pytest.raises(ValueError, match="ratio"):
        predict.rendered_predictor(res, 0.5, v)
    with pytest.raises(ValueError, match="border"):
        predict.rendered_predictor(res, 2.0, v, border="none")
    with pytest.raises(ValueError, match="mesh"):
        predict.rendered_predictor(res, 2.0, v, mesh="smooth")
    with pytest.raises(ValueError, match="subdivision"):
        predict.subfacet_shading(res.albedo, res.normal, res.valid, 0)
    with pytest.raises(ValueError, match="min_coverage"):
        predict.rendered_predictor(res, 2.0, v, min_coverage=2.0)
    with pytest.raises(ValueError, match="irradiance"):
        predict.rendered_predictor(res, 2.0, v, irradiance=0.0)
    with pytest.raises(ValueError, match="result: has no attribute"):
        predict.rendered_predictor(object(), 2.0, v)
    bad = FakeCPS(res.p, res.q, res.albedo, np.zeros((8, 8), bool))
    with pytest.raises(ValueError, match="no valid pixel"):
        predict.rendered_predictor(bad, 2.0, v)
    up = np.tile([0.0, 0.0, 1.0], (8, 8, 1))
    with pytest.raises(ValueError, match="normal: expected shape"):
        R.facet_mesh_arrays(np.zeros((8, 8)), np.zeros((8, 8)), np.zeros((8, 8)), up, v, subdivision=2)
    with pytest.raises(ValueError, match="height: contains non-finite"):
        R.facet_mesh_arrays(np.full((8, 8), np.nan), np.zeros((8, 8)), np.zeros((8, 8)), up, v)
    with pytest.raises(ValueError, match="n_z > 0"):
        R.facet_mesh_arrays(np.zeros((8, 8)), np.zeros((8, 8)), np.zeros((8, 8)), -up, v)
    with pytest.raises(ValueError, match="at or above the camera"):
        R.facet_mesh_arrays(np.full((8, 8), 2.0), np.zeros((8, 8)), np.zeros((8, 8)), up,
                            R.View((8, 8), F, "perspective", 1.0))
    pr = predict.rendered_predictor(res, 2.0, v)
    with pytest.raises(ValueError, match="light"):
        pr.predict([0.0, 0.0, -1.0], seed=0)
    with pytest.raises(ValueError, match="light: expected shape"):
        pr.predict(np.stack([L, L]), seed=0)
