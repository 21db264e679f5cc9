"""Physics of the Mitsuba renderer and its ground truth (tiny renders).

Surfaces are made here (no texture catalogue needed):

* ``valley(a)``: ``h = a·|x|`` near the view centre (a periodic triangle wave
  of period 4), constant albedo.  Every pixel not straddling ``x = 0`` sees one
  planar facet of slope ``p = ±a``, so its radiance is exactly
  ``ρ·E·max(0, n̂·L)/π``.
* ``waves``: a smooth periodic sum of sinusoids (slopes < tan 55°, so nothing
  is shadowed at elevation 55°).
"""

from __future__ import annotations

import hashlib
import os
import warnings

import numpy as np
import pytest

from pbrtex import render as R
from pbrtex.conventions import gradient_from_normal, light_vector, mitsuba_direction, normal_from_gradient

#: Physics tests take the ``variant`` fixture (tests/conftest.py) and run under ``llvm_ad_rgb`` and
#: ``scalar_rgb`` (what users without LLVM >= 16 get); tests of the LLVM (JIT) code paths use ``llvm``.
pytestmark = [pytest.mark.render]

E = np.pi
ELEV = np.radians(55.0)
RHO = np.array([0.2, 0.5, 0.8], np.float32)


def valley(a: float, s: float = 0.01, rows: int = 8, period: int = 400, rho=RHO) -> R.HeightTile:
    j = np.arange(period)
    h = a * s * np.minimum(j, period - j).astype(np.float64)
    height = np.tile(h, (rows, 1)).astype(np.float32)
    albedo = np.broadcast_to(np.asarray(rho, np.float32), (rows, period, 3)).copy()
    return R.HeightTile(height, albedo, s)


def waves(n: int = 96, s: float = 0.005, slope: float = 0.25, speckle: float = 0.0, seed: int = 1) -> R.HeightTile:
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = j * s, -i * s
    per = n * s
    h = np.zeros((n, n))
    for fx, fy in ((1, 2), (3, -1), (2, 3)):
        k = 2 * np.pi * np.hypot(fx, fy) / per
        h += slope / 3 / k * np.sin(2 * np.pi * (fx * x + fy * y) / per + rng.uniform(0, 2 * np.pi))
    alb = np.broadcast_to(RHO, (n, n, 3)).astype(np.float64)
    if speckle:
        alb = alb * (1 + speckle * rng.uniform(-1, 1, (n, n, 1)))
    return R.HeightTile(h.astype(np.float32), np.clip(alb, 0, 1).astype(np.float32), s)




def lambert(a_p: float, light: np.ndarray) -> np.ndarray:
    n = normal_from_gradient(a_p, 0.0)
    return RHO * E * max(0.0, float(n @ light)) / np.pi


# --------------------------------------------------------------------------- geometry
def test_heightfield_arrays_layout():
    rng = np.random.default_rng(0)
    tile = R.HeightTile(rng.uniform(0, 0.1, (4, 6)).astype(np.float32),
                        rng.uniform(0, 1, (4, 6, 3)).astype(np.float32), 0.5)
    v, f, uv = R.heightfield_arrays(tile, (-1, 5, -2, 7))
    nr, nc = 7, 10
    assert v.shape == (nr * nc, 3) and uv.shape == (nr * nc, 2) and f.shape == (2 * (nr - 1) * (nc - 1), 3)
    vv = v.reshape(nr, nc, 3)
    # vertex (i, j) at (j s, -i s, h[i mod N, j mod M])
    assert vv[0, 0, 0] == pytest.approx(-1.0) and vv[0, 0, 1] == pytest.approx(0.5)
    assert vv[0, 0, 2] == tile.height[3, 4]
    assert vv[6, 9, 2] == tile.height[5 % 4, 7 % 6]
    # texel (i mod N, j mod M) is centred on vertex (i, j): uv*size - 1/2 == (j, i)
    uu = uv.reshape(nr, nc, 2)
    np.testing.assert_allclose(uu[..., 0] * 6 - 0.5, np.arange(-2, 8)[None, :].repeat(nr, 0), atol=1e-5)
    np.testing.assert_allclose(uu[..., 1] * 4 - 0.5, np.arange(-1, 6)[:, None].repeat(nc, 1), atol=1e-5)
    # every face normal points up (+z), and the faces tile the region's area exactly
    e1 = v[f[:, 1]] - v[f[:, 0]]
    e2 = v[f[:, 2]] - v[f[:, 0]]
    cr = np.cross(e1, e2)
    assert (cr[:, 2] > 0).all()
    assert 0.5 * cr[:, 2].sum() == pytest.approx((nr - 1) * (nc - 1) * 0.25, rel=1e-6)


def test_mesh_region_covers_view_and_margin():
    tile = waves()
    view = R.View((20, 30), 0.01, "perspective", 2.0)
    i0, i1, j0, j1 = R.mesh_region(view, tile, margin=0.1)
    s = tile.spacing
    assert j0 * s <= -0.15 - 0.1 and j1 * s >= 0.15 + 0.1
    assert -i0 * s >= 0.1 + 0.1 and -i1 * s <= -0.1 - 0.1


def test_bad_specs():
    with pytest.raises(ValueError, match="footprint"):
        R.View((4, 4), 0.0)
    with pytest.raises(ValueError, match="camera"):
        R.View((4, 4), 0.1, camera="fisheye")
    with pytest.raises(ValueError, match="integrator"):
        R.RenderSettings(integrator="bdpt")
    with pytest.raises(ValueError, match="albedo"):
        R.HeightTile(np.zeros((4, 4), np.float32), np.full((4, 4, 3), 2.0, np.float32), 0.1)
    with pytest.raises(ValueError, match="variant"):
        R.select_variant("cuda_ad_rgb")


# --------------------------------------------------------------------------- radiance
@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_tilted_facets_render_lambert_radiance(camera, variant):
    a = 0.3
    view = R.View((8, 16), 0.02, camera, 2.0)
    scene = R.load_scene(valley(a), view, R.RenderSettings(spp=16), margin=0.2, variant=variant)
    assert scene.variant == variant
    for tilt in (0.0, np.pi / 2, 2.5):
        L = light_vector(tilt, ELEV)
        scene.set_light(L)
        img = scene.render(seed=3)
        # columns 0-6 see only x < 0 (p = -a), 9-15 only x > 0 (p = +a) (perspective: h > 0 shrinks the view)
        # Flat facets, constant albedo, a delta light: every sample has the same radiance.
        np.testing.assert_allclose(img[:, :7], np.broadcast_to(lambert(-a, L), (8, 7, 3)), rtol=2e-5)
        np.testing.assert_allclose(img[:, 9:], np.broadcast_to(lambert(+a, L), (8, 7, 3)), rtol=2e-5)


def test_set_light_takes_any_length_and_rejects_zero(variant):
    """The render normalises a light vector (a light twice as long renders the same bytes) and rejects the
    zero vector and a light below the horizon (conventions.unit_lights with tol=None)."""
    view = R.View((4, 8), 0.02, "orthographic", 2.0)
    scene = R.load_scene(valley(0.3), view, R.RenderSettings(spp=4), margin=0.1, variant=variant)
    L = light_vector(0.7, ELEV)
    scene.set_light(L)
    a = scene.render(seed=2)
    scene.set_light(2.0 * L)
    assert np.array_equal(scene.render(seed=2), a)
    with pytest.raises(ValueError, match="light: light 0 is the zero vector"):
        scene.set_light([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="above the horizon"):
        scene.set_light([0.3, 0.0, -1.0])


def test_mitsuba_direction_sign_light_at_tilt0_brightens_facets_facing_plus_x(variant):
    assert np.allclose(mitsuba_direction([0.6, 0, 0.8]), [-0.6, 0, -0.8])
    view = R.View((4, 8), 0.02, "orthographic", 2.0)
    scene = R.load_scene(valley(0.3), view, R.RenderSettings(spp=4), margin=0.1, variant=variant)
    scene.set_light(light_vector(0.0, ELEV))
    img = scene.render(seed=1)
    # x < 0 (left columns): h = -a x, normal (a, 0, 1)/|.| faces +x
    assert img[:, :4].mean() > 1.2 * img[:, 4:].mean()
    scene.set_light(light_vector(np.pi, ELEV))
    img2 = scene.render(seed=1)
    assert img2[:, 4:].mean() > 1.2 * img2[:, :4].mean()


def test_straddling_pixel_is_the_footprint_mean_within_statistical_bound(variant):
    a = 0.3
    # 7 columns: the middle one is centred on x = 0 and sees half of each facet
    view = R.View((16, 7), 0.02, "orthographic", 2.0)
    spp = 16
    scene = R.load_scene(valley(a), view, R.RenderSettings(spp=spp, sampler="independent"), margin=0.1, variant=variant)
    L = light_vector(0.0, ELEV)
    scene.set_light(L)
    img = scene.render(seed=11).astype(np.float64)
    i1, i2 = lambert(-a, L), lambert(a, L)
    want = 0.5 * (i1 + i2)
    # independent samples: each pixel is a binomial mean of spp samples
    sigma = 0.5 * np.abs(i1 - i2) / np.sqrt(spp)
    got = img[:, 3].mean(axis=0)   # 16 independent pixels
    assert np.all(np.abs(got - want) < 4 * sigma / np.sqrt(16))
    assert np.all(img[:, 3].std(axis=0) < 2 * sigma)


def test_far_image_is_area_average_of_near_image_where_unshadowed(variant):
    tile = waves(speckle=0.5)
    n = 32
    f = 0.005
    settings = R.RenderSettings(spp=64)
    near = R.load_scene(tile, R.View((n, n), f, "orthographic", 2.0), settings, margin=0.05, variant=variant)
    far = R.load_scene(tile, R.View((n, n), 2 * f, "orthographic", 4.0), settings, margin=0.05, variant=variant)
    L = light_vector(np.radians(30), ELEV)
    near.set_light(L)
    far.set_light(L)
    a = near.render(seed=1).astype(np.float64)
    b = far.render(seed=2).astype(np.float64)
    b2 = far.render(seed=3).astype(np.float64)
    lit = near.truth([L], samples=2)["lit"][0]
    assert lit.min() == 1.0  # the waves cast no shadow at 55 deg
    avg = a.reshape(n // 2, 2, n // 2, 2, 3).mean(axis=(1, 3))
    crop = b[n // 4: 3 * n // 4, n // 4: 3 * n // 4]
    crop2 = b2[n // 4: 3 * n // 4, n // 4: 3 * n // 4]
    noise = np.std(crop - crop2) / np.sqrt(2)  # MC noise of one far pixel
    d = crop - avg
    assert np.std(d) < 1.5 * noise + 1e-4            # near average is less noisy than a far pixel
    assert abs(d.mean()) < 4 * noise / np.sqrt(d.size) + 1e-5
    # and it is a real texture (differences would be large if misaligned)
    assert np.std(np.roll(avg, 1, axis=1) - crop) > 5 * noise


# --------------------------------------------------------------------------- truth
def test_truth_valley_exact_values_and_cast_shadow_from_margin(variant):
    a = 0.3
    view = R.View((6, 16), 0.02, "orthographic", 2.0)
    tile = valley(a)
    low = light_vector(0.0, np.radians(10.0))
    high = light_vector(0.0, ELEV)
    t = R.load_scene(tile, view, R.RenderSettings(spp=4), margin=1.0, variant=variant).truth([high, low], samples=3)
    assert t["hit"].min() == 1.0
    np.testing.assert_allclose(t["p"][:, :8], -a, rtol=1e-5)
    np.testing.assert_allclose(t["p"][:, 8:], a, rtol=1e-5)
    np.testing.assert_allclose(t["q"], 0.0, atol=1e-6)
    np.testing.assert_allclose(t["normal"][:, :8], np.broadcast_to(normal_from_gradient(-a, 0), (6, 8, 3)), atol=1e-6)
    np.testing.assert_allclose(t["albedo"], np.broadcast_to(RHO, (6, 16, 3)), atol=1e-6)
    # height: pixel col c covers x in [(c-8) f, (c-7) f]; mean of a|x|
    x0 = (np.arange(16) - 8) * 0.02
    want_h = a * np.abs(x0 + 0.01)
    want_h[7] = want_h[8] = a * 0.01   # |x| over [0, f] and [-f, 0]: mean f/2
    np.testing.assert_allclose(t["height"], np.broadcast_to(want_h, (6, 16)), atol=2e-4)
    assert t["lit"][0].min() == 1.0
    # elevation 10 deg from +x: the x > 0 facets face away (attached shadow), and the
    # x < 0 facets are shadowed by the slope rising beyond the view (needs the margin)
    assert t["lit"][1].max() == 0.0
    t0 = R.load_scene(tile, view, R.RenderSettings(spp=4), margin=0.0, variant=variant).truth([low], samples=3)
    # without the margin only the slope inside the view (x < 0.17) casts shadows:
    # the points x0 < 0 with 3.8|x0| > 0.17 (columns 0-4) are wrongly lit
    assert t0["lit"][0][:, :5].min() == 1.0 and t0["lit"][0][:, 8:].max() == 0.0


@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_photometric_stereo_on_render_matches_truth(camera, variant):
    tile = waves(n=128, slope=0.6)   # mean |p| ~ 0.14, max slope < tan 55: no shadows
    view = R.View((24, 24), 0.01, camera, 1.5)
    scene = R.load_scene(tile, view, R.RenderSettings(spp=64), margin=0.1, variant=variant)
    tilts = np.radians([0, 90, 180, 270])
    S = light_vector(tilts, ELEV)
    imgs = []
    for L in S:
        scene.set_light(L)
        imgs.append(scene.render(seed=5).astype(np.float64))
    I = np.stack(imgs)                                    # (4, H, W, 3)
    truth = scene.truth(S, samples=4)
    full = (truth["lit"] == 1).all(axis=0)
    assert full.mean() > 0.99 and np.abs(truth["p"]).mean() > 0.1
    # least squares per pixel and channel: b = pinv(S) I,  b = (E/pi) rho n
    b = np.einsum("kl,khwc->hwcl", np.linalg.pinv(S).T, I)   # (H, W, 3ch, 3xyz)
    g = b.sum(axis=2)                                         # grey: sum over channels
    nrm = g / np.linalg.norm(g, axis=-1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip((nrm * truth["normal"]).sum(-1), -1, 1)))
    # Measured with the exact truth: max 0.08 deg (orthographic) and 0.14 deg (perspective), means
    # 0.012 and 0.022: the render's Monte Carlo noise (with the earlier 4x4-ray truth the perspective
    # case reached 0.4 deg, its quadrature error; tests/test_truth.py bounds b against rho_normal).
    assert ang[full].max() < 1.0 and ang[full].mean() < 0.15
    p, q = gradient_from_normal(nrm)
    # PS recovers the normal of the footprint-mean normal; the mean gradient differs at 2nd order
    assert np.abs(p - truth["p"])[full].max() < 0.02
    assert np.abs(q - truth["q"])[full].max() < 0.02
    # |b_c| = (E/pi) rho_c |mean n| (the pixel's mean of unit normals is shorter than 1 where they vary, 1.6 %
    # at the sharpest pixel of the perspective view): the exact truth's rho_normal is that mean, so for a
    # fully lit Lambertian pixel b must equal it to the render's Monte Carlo noise
    rho = np.linalg.norm(b, axis=-1) * np.pi / E             # (H, W, 3)
    want = np.linalg.norm(truth["rho_normal"].astype(np.float64), axis=-1) * np.pi / E
    # Mitsuba's intersector is not watertight: a camera ray through a mesh edge or vertex can slip through
    # the surface and lose its sample (seen here: one pixel of the perspective view 1/64 short under every
    # light, with seed 5 at 64 spp); such a pixel is short by exactly k/spp, every other one matches
    ratio = (rho / want)[full]                                # (pixels, 3 channels)
    leak = np.all(np.abs(ratio - (1.0 - 1.0 / scene.spp)) < 5e-3, axis=-1)
    assert np.all(np.all(np.abs(ratio - 1.0) < 5e-3, axis=-1) | leak) and leak.sum() <= 2
    assert np.all(want[full] <= truth["albedo"][full] * (1 + 1e-6))   # |mean n| <= 1


def test_truth_height_and_gradient_consistent_with_mesh_perspective(variant):
    tile = waves(n=96)
    view = R.View((12, 12), 0.01, "perspective", 1.0)
    t = R.load_scene(tile, view, R.RenderSettings(spp=1), margin=0.05, variant=variant).truth([], samples=4)
    assert t["hit"].min() == 1.0 and t["lit"].shape == (0, 12, 12)
    # normal is the normalised mean of unit normals: unit length, z > 0, close to the gradient's normal
    np.testing.assert_allclose(np.linalg.norm(t["normal"], axis=-1), 1.0, atol=1e-5)
    nn = normal_from_gradient(t["p"], t["q"])
    assert np.degrees(np.arccos(np.clip((nn * t["normal"]).sum(-1), -1, 1))).max() < 0.5
    # heights are within the tile's range
    assert t["height"].min() >= tile.height.min() - 1e-6 and t["height"].max() <= tile.height.max() + 1e-6


# --------------------------------------------------------------------------- determinism
def test_same_seed_byte_identical_across_thread_counts(llvm):
    """pbrtex's render is bitwise reproducible for any Dr.Jit thread count.

    (Measured: ``mi.render`` itself is not in this configuration -- 96x96,
    multijitter 32 -> 35 spp, so the thread pool's 16K-sample work blocks
    split pixels and the film's atomic adds happen in varying order; its
    results differ in the last bit from run to run.)
    """
    import drjit as dr

    tile = waves(n=256, speckle=0.5)
    view = R.View((96, 96), 0.005, "perspective", 1.5)
    scene = R.load_scene(tile, view, R.RenderSettings(spp=32), margin=0.05, variant="llvm_ad_rgb")
    assert scene.spp == 35
    scene.set_light(light_vector(0.3, ELEV))
    before = dr.thread_count()
    try:
        hashes = set()
        for threads in (1, 2, 3, 4, 3):
            dr.set_thread_count(threads)
            hashes.add(hashlib.sha256(scene.render(seed=42).tobytes()).hexdigest())
        assert len(hashes) == 1
    finally:
        dr.set_thread_count(before)
    other = scene.render(seed=43)
    assert hashlib.sha256(other.tobytes()).hexdigest() not in hashes


def test_render_matches_mitsuba_render(llvm):
    import mitsuba as mi

    tile = waves(n=128, speckle=0.5)
    view = R.View((40, 56), 0.005, "perspective", 1.5)
    scene = R.load_scene(tile, view, R.RenderSettings(spp=16), margin=0.05, variant="llvm_ad_rgb")
    scene.set_light(light_vector(2.0, ELEV))
    ours = scene.render(seed=7)
    ref = np.array(mi.render(scene.scene, seed=7, spp=16))
    # same samples, same pixels: equal up to float32 summation order
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-6)
    # several wavefront passes (rows) give an equally good image
    old = R.LoadedScene.MAX_WAVEFRONT
    try:
        R.LoadedScene.MAX_WAVEFRONT = 56 * 16 * 7
        split = scene.render(seed=7)
    finally:
        R.LoadedScene.MAX_WAVEFRONT = old
    assert not np.array_equal(split, ours)
    assert abs(float(np.mean(split - ours))) < 4 * np.std(split - ours) / np.sqrt(ours.size) + 1e-7


@pytest.mark.parametrize("specular", [None, R.Specular(model="dichromatic", weight=1.0, roughness=0.3, ior=1.5)])
def test_shared_camera_hits_render_the_integrators_bits(llvm, specular):
    """The direct light computed from kept camera hits is bitwise what Mitsuba's own ``direct``
    integrator (``integrator.sample``, the oracle) gives for the same camera samples, for every light
    in any order and for the specular part; the kept hits are those of the last seed."""
    import mitsuba as mi

    tile = waves(n=128, slope=0.8, speckle=0.5)          # steep enough to cast shadows at 55 degrees
    view = R.View((24, 32), 0.005, "perspective", 1.5)
    scene = R.load_scene(tile, view, R.RenderSettings(spp=16, specular=specular), margin=0.05,
                         variant="llvm_ad_rgb")
    oracle = mi.load_dict({"type": "direct", "emitter_samples": 1, "bsdf_samples": 0})
    scene.keep_hits = True
    lights = [light_vector(t, ELEV) for t in (0.3, 2.0, 4.1)]
    for seed in (5, 6):
        for L in lights + lights[::-1]:
            scene.set_light(L)
            ours = scene.render(seed)
            np.testing.assert_array_equal(ours, scene._render_jit(seed, scene.spp, integrator=oracle))
            assert scene._hits is not None and scene._hits[0][0] == seed
            if specular is not None:
                part = scene.render(seed, part="specular")
                restore = scene._zero_albedo()
                try:
                    ref = scene._render_jit(seed, scene.spp, integrator=oracle)
                finally:
                    restore()
                np.testing.assert_array_equal(part, ref)
                assert 0 < float(part.max()) and np.all(part <= ours + 1e-7)


def test_shared_camera_hits_cast_shadows(llvm):
    """In a valley of slope 2 (63 degrees) lit from +x at 55 degrees, the facets left of the bottom face
    the light but the right slope shadows them: the render from kept hits is 0 there, as Mitsuba's."""
    import mitsuba as mi

    scene = R.load_scene(valley(2.0), R.View((8, 16), 0.01, "orthographic", 1.0), R.RenderSettings(spp=4),
                         margin=1.0, variant="llvm_ad_rgb")          # the mesh holds the shadowing slope
    scene.keep_hits = True
    scene.set_light(light_vector(0.0, ELEV))
    img = scene.render(3)
    oracle = mi.load_dict({"type": "direct", "emitter_samples": 1, "bsdf_samples": 0})
    np.testing.assert_array_equal(img, scene._render_jit(3, scene.spp, integrator=oracle))
    assert float(lambert(-2.0, light_vector(0.0, ELEV)).min()) > 0.05      # lit without the shadow
    assert np.all(img[:, :7] == 0)
    assert np.all(img[:, 9:] == 0)                                          # the right slope faces away


def test_light_update_equals_fresh_scene(variant):
    tile = waves(n=64)
    view = R.View((16, 16), 0.01, "orthographic", 1.0)
    L = light_vector(1.0, ELEV)
    a = R.load_scene(tile, view, R.RenderSettings(spp=8), margin=0.05, variant=variant)
    a.set_light(light_vector(4.0, ELEV))
    a.render(seed=0)
    a.set_light(L)
    import mitsuba as mi

    b = R.LoadedScene(mi.load_dict(R.scene_dict(tile, view, R.RenderSettings(spp=8), light=L, margin=0.05)),
                      view, R.RenderSettings(spp=8), variant)
    np.testing.assert_array_equal(a.render(seed=9), b.render(seed=9))


# --------------------------------------------------------------------------- variants
def test_variant_selection_without_usable_llvm(monkeypatch):
    monkeypatch.setattr(R, "_LLVM_STATUS", None)
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", "/nonexistent/libLLVM.so")
    ok, msg = R.llvm_status()
    assert not ok and "DRJIT_LIBLLVM_PATH" in msg
    with pytest.raises(R.LLVMUnavailableError, match="llvm_ad_rgb"):
        R.resolve_variant("llvm_ad_rgb")
    with pytest.warns(RuntimeWarning, match="scalar_rgb"):
        assert R.resolve_variant("auto") == "scalar_rgb"
    assert R.resolve_variant("scalar_rgb") == "scalar_rgb"
    monkeypatch.setattr(R, "_LLVM_STATUS", None)


@pytest.mark.skipif(not os.path.exists("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1"), reason="no LLVM 15 here")
def test_llvm15_is_refused_not_aborting(monkeypatch):
    monkeypatch.setattr(R, "_LLVM_STATUS", None)
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")
    ok, msg = R.llvm_status()
    assert not ok and "LLVM 15" in msg
    monkeypatch.setattr(R, "_LLVM_STATUS", None)


def test_scalar_variant_renders_and_casts_truth_like_llvm():
    a = 0.3
    view = R.View((4, 8), 0.02, "orthographic", 2.0)
    L = light_vector(0.5, ELEV)
    try:
        s = R.load_scene(valley(a), view, R.RenderSettings(spp=4), margin=0.1, variant="scalar_rgb")
        assert s.variant == "scalar_rgb"
        s.set_light(L)
        img = s.render(seed=1)
        t = s.truth([L], samples=2)
        import drjit as dr

        before = dr.thread_count()
        try:
            imgs = []
            for threads in (1, 3):
                dr.set_thread_count(threads)
                imgs.append(s.render(seed=9, spp=5).tobytes())
        finally:
            dr.set_thread_count(before)
        assert imgs[0] == imgs[1]
    finally:
        R.select_variant("llvm_ad_rgb")
    np.testing.assert_allclose(img[:, :3], np.broadcast_to(lambert(-a, L), (4, 3, 3)), rtol=2e-5)
    np.testing.assert_allclose(t["p"][:, :4], -a, rtol=1e-5)
    np.testing.assert_allclose(t["albedo"], np.broadcast_to(RHO, (4, 8, 3)), atol=1e-6)
    assert t["lit"].min() == 1.0 and t["hit"].min() == 1.0


def test_effective_spp_rounding(llvm):
    assert R.effective_spp("multijitter", 32) == 35
    assert R.effective_spp("stratified", 32) == 36
    assert R.effective_spp("independent", 32) == 32


def test_truth_pattern_is_stratified_and_centred():
    for t in (1, 2, 4, 5):
        pat = R.truth_pattern(t)
        assert pat.shape == (t, t, 2)
        np.testing.assert_allclose(pat.reshape(-1, 2).mean(0), 0.5, atol=1e-12)
        assert pat.min() > 0 and pat.max() < 1
        if t > 1:
            # no two rays share a row or column of the (unrotated) lattice
            for k in (0, 1):
                v = np.sort(pat[..., k].ravel())
                assert np.diff(v).min() > 1e-3


@pytest.mark.parametrize("method", ["raycast", "exact"])
def test_truth_is_deterministic_across_thread_counts(method, llvm):
    import drjit as dr

    tile = waves(n=128, slope=0.6, speckle=0.5)
    view = R.View((24, 40), 0.01, "perspective", 1.5)
    scene = R.load_scene(tile, view, R.RenderSettings(spp=1), margin=0.1, variant="llvm_ad_rgb")
    lights = light_vector(np.radians([0, 45, 200]), np.radians(20))
    before = dr.thread_count()
    try:
        outs = []
        for threads in (before, 1, 4):
            dr.set_thread_count(threads)
            t = scene.truth(lights, samples=3, chunk=24 * 40 * 9 // 5, method=method)   # several chunks
            outs.append(b"".join(t[k].tobytes() for k in sorted(t) if isinstance(t[k], np.ndarray)))
    finally:
        dr.set_thread_count(before)
    assert outs[0] == outs[1] == outs[2]
    assert 0 < t["lit"].mean() < 1   # low light: some shadows


def test_path_integrator_depth2_is_direct_and_depth3_adds_interreflection(variant):
    a = 0.6
    view = R.View((4, 16), 0.02, "orthographic", 2.0)
    L = light_vector(0.0, ELEV)
    imgs = {}
    for name, settings in {"direct": R.RenderSettings(spp=16),
                           "path2": R.RenderSettings(spp=16, integrator="path", max_depth=2),
                           "path3": R.RenderSettings(spp=32, integrator="path", max_depth=3)}.items():
        s = R.load_scene(valley(a, rho=(0.8, 0.8, 0.8)), view, settings, margin=0.3, variant=variant)
        s.set_light(L)
        imgs[name] = s.render(seed=2).astype(np.float64)
    np.testing.assert_allclose(imgs["path2"][:, :7], imgs["direct"][:, :7], rtol=2e-5)
    # the two sides of the valley light each other: one more bounce adds radiance
    gain = imgs["path3"][:, :7].mean() / imgs["direct"][:, :7].mean()
    assert 1.01 < gain < 1.5
