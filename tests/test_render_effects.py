"""Capture effects of the renderer against closed forms and exact limits (tiny renders).

* specular reflection: a facet's specular radiance is the closed-form GGX
  lobe (``D`` of GGX, separable Smith ``G``, the unpolarised dielectric
  Fresnel term, written out here), its share is high at the mirror angle and
  nearly 0 away from it, and the dichromatic body is the Lambertian render;
* finite lamps: a white plane under a point or spot lamp has radiance
  ``E(x)·cos θ(x)/π`` with ``E = I·falloff/r²`` (footprint means by a fine
  quadrature of :func:`pbrtex.render.lamp_field`), a light colour scales the
  channels and nothing else;
* inter-reflection: a plane reflects nothing back onto itself (the path
  render equals its direct part bit for bit), and the one-bounce light of a
  V-groove is ``ρ L₂ F`` with ``F`` the view factor of the opposite wall,
  integrated numerically here;
* a scene without effects is the Lambertian scene built as before the effects
  existed.
"""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import render as R
from pbrtex.conventions import lamp_position, light_vector, normal_from_gradient

from test_render import ELEV, RHO, valley

pytestmark = [pytest.mark.render]

E = np.pi


def lambert(p: float, light: np.ndarray, rho=RHO) -> np.ndarray:
    return np.asarray(rho) * E * max(0.0, float(normal_from_gradient(p, 0.0) @ light)) / np.pi


def fresnel_dielectric(cos_i: float, eta: float) -> float:
    """Unpolarised Fresnel reflectance of light arriving from outside at a dielectric of relative index eta."""
    sin_t2 = (1 - cos_i ** 2) / eta ** 2
    cos_t = np.sqrt(1 - sin_t2)
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return 0.5 * (rs * rs + rp * rp)


def ggx_radiance(n: np.ndarray, view: np.ndarray, light: np.ndarray, alpha: float, eta: float,
                 weight: float) -> float:
    """Radiance toward ``view`` of a facet of normal ``n`` lit by irradiance E from ``light``:
    ``E · weight · F D G / (4 cos θ_view)`` (Walter et al. 2007: GGX D, separable Smith G)."""
    h = (view + light) / np.linalg.norm(view + light)
    c = h @ n
    t2 = (1 - c * c) / (c * c)
    D = 1.0 / (np.pi * alpha ** 2 * c ** 4 * (1 + t2 / alpha ** 2) ** 2)

    def g1(v: np.ndarray) -> float:
        cv = v @ n
        return 0.0 if (v @ h) * cv <= 0 else 2.0 / (1 + np.sqrt(1 + alpha ** 2 * (1 - cv * cv) / (cv * cv)))

    return E * weight * fresnel_dielectric(view @ h, eta) * D * g1(view) * g1(light) / (4 * (view @ n))


# --------------------------------------------------------------------------- no effects
def test_scene_without_effects_is_the_lambertian_scene_of_before(llvm):
    """The default settings build exactly the scene pbrtex built before the effects (directional emitter of
    irradiance E travelling along −L, ``diffuse`` BSDF with the raw albedo bitmap, direct integrator): same
    bytes.  And that scene is the light it means: both facets of the valley (slopes ∓0.3 along x, left
    and right of the crease at the image centre; no cast shadow at 55° elevation) have the cos law
    ``ρ E (n·L)/π`` of the light vector L, whose tilt 0.7 rad makes a light from −L, or with its x or y
    mirrored, give other values (the facets' n·L differ by the sign of L_x)."""
    import mitsuba as mi

    tile = valley(0.3)
    view = R.View((8, 16), 0.02, "perspective", 2.0)
    settings = R.RenderSettings(spp=8)
    L = light_vector(0.7, ELEV)
    ours = R.load_scene(tile, view, settings, margin=0.2, variant="llvm_ad_rgb")
    ours.set_light(L)
    v, f, uv = R.heightfield_arrays(tile, R.mesh_region(view, tile, 0.2))
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": {
        "type": "bitmap", "bitmap": mi.Bitmap(np.array(tile.albedo, np.float32)), "raw": True,
        "filter_type": "bilinear", "wrap_mode": "repeat"}})
    mesh = mi.Mesh("heightfield", v.shape[0], f.shape[0], props, has_vertex_normals=False, has_vertex_texcoords=True)
    p = mi.traverse(mesh)
    p["vertex_positions"], p["faces"], p["vertex_texcoords"] = mi.Float(v.ravel()), mi.UInt32(f.ravel()), mi.Float(uv.ravel())
    p.update()
    mitsuba_d = -L                        # written out here: Mitsuba's directional emitter travels along −L
    up = [0.0, 0.0, 1.0]
    old = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0, "block_size": 32},
        "sensor": R._sensor_dict(view, settings),
        "light": {"type": "directional", "irradiance": float(np.pi),
                  "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 0], target=[float(x) for x in mitsuba_d],
                                                             up=up)},
        "surface": mesh})
    before = R.LoadedScene(old, view, settings, "llvm_ad_rgb")
    img = ours.render(seed=5)
    for cols, p in ((slice(0, 7), -0.3), (slice(9, 16), 0.3)):   # a flat facet under a delta light: every
        want = np.broadcast_to(lambert(p, L), (8, 7, 3))        # sample is the cos law, to float32 rounding
        np.testing.assert_allclose(img[:, cols], want, rtol=2e-5)
    np.testing.assert_array_equal(img, before.render(seed=5))


# --------------------------------------------------------------------------- specular
@pytest.mark.parametrize("model", R.SPECULAR_MODELS)
def test_specular_lobe_of_a_facet_is_the_closed_form_high_at_the_mirror_angle_and_low_away(model, variant):
    """Valley facets of slopes ∓a: with a = tan 17.5° the left facets' normal bisects the light (tilt 0,
    elevation 55°) and the view (straight down): the mirror angle; the right facets are 35° off it.
    A flat facet under a delta light gives every sample the same value, so the render equals the
    closed form to float32 rounding.  Off the lobe GGX falls as α² (D → α²/(π cos⁴θ tan⁴θ) as α → 0,
    G → 1): halving α quarters the specular radiance there, the exact limit of a mirror."""
    a = np.tan(np.radians(17.5))
    view = R.View((4, 16), 0.02, "orthographic", 2.0)
    L = light_vector(0.0, ELEV)
    V = np.array([0.0, 0.0, 1.0])
    away = {}
    for alpha, weight in ((0.02, 1.0), (0.01, 1.0), (0.2, 0.5)):
        spec = R.Specular(model=model, weight=weight, roughness=alpha, ior=1.5)
        s = R.load_scene(valley(a), view, R.RenderSettings(spp=4, specular=spec), margin=0.1, variant=variant)
        s.set_light(L)
        full = s.render(seed=3).astype(np.float64)
        sp = s.render(seed=3, part="specular").astype(np.float64)
        for cols, p in ((slice(0, 7), -a), (slice(9, 16), a)):
            want = ggx_radiance(normal_from_gradient(p, 0.0), V, L, alpha, 1.5, weight)
            np.testing.assert_allclose(sp[:, cols], want, rtol=2e-5, atol=1e-9)
        share = R.radiance_share(sp, full)
        body = full - sp
        if model == "dichromatic":      # the body is exactly the Lambertian surface (float32 rounding of full)
            tol = 2e-5 * lambert(-a, L).max() + 4 * 2.0 ** -24 * full.max()
            np.testing.assert_allclose(body[:, :7], np.broadcast_to(lambert(-a, L), (4, 7, 3)), rtol=0, atol=tol)
            np.testing.assert_allclose(body[:, 9:], np.broadcast_to(lambert(a, L), (4, 7, 3)), rtol=2e-5)
        else:                           # a Fresnel-transmitted body: less than the Lambertian one
            ratio = body[:, 9:] / lambert(a, L)
            assert 0.5 < ratio.min() <= ratio.max() < 1.0
        if alpha < 0.1:                 # nearly a mirror: the highlight dominates, off the lobe almost nothing
            assert share[:, :7].min() > 0.95
            assert share[:, 9:].max() < 2e-4
            away[alpha] = sp[:, 9:].mean()
        else:
            assert share[:, :7].min() > 0.2 > 0.05 > share[:, 9:].max()
    assert away[0.02] / away[0.01] == pytest.approx(4.0, rel=0.01)


def test_specular_part_takes_the_same_samples_as_the_image(llvm):
    """On a textured surface the specular part and the Lambertian scene of the same seed add up to
    the image: the split is exact per sample, not only on average."""
    from test_render import waves

    tile = waves(n=96, slope=0.6, speckle=0.5)
    view = R.View((16, 16), 0.005, "perspective", 1.0)
    L = light_vector(0.4, np.radians(50.0))
    spec = R.Specular(weight=1.0, roughness=0.2)
    glossy = R.load_scene(tile, view, R.RenderSettings(spp=9, sampler="independent", specular=spec), margin=0.05,
                          variant="llvm_ad_rgb")
    matte = R.load_scene(tile, view, R.RenderSettings(spp=9, sampler="independent"), margin=0.05,
                         variant="llvm_ad_rgb")
    for s in (glossy, matte):
        s.set_light(L)
    full, sp, lam = glossy.render(11), glossy.render(11, part="specular"), matte.render(11)
    assert sp.max() > 0.05 * full.max()                   # highlights of a tenth of the image
    np.testing.assert_allclose(full - sp, lam, rtol=0, atol=4e-7 * full.max())
    # another seed draws other samples: the independent sampler's noise is far above that rounding
    assert np.abs(glossy.render(12) - full).max() > 100 * 4e-7 * full.max()
    # the texture is restored after the specular part
    np.testing.assert_array_equal(glossy.render(11), full)


# --------------------------------------------------------------------------- finite lamps
def _flat_tile(rho=1.0) -> R.HeightTile:
    return R.HeightTile(np.zeros((8, 8), np.float32), np.full((8, 8, 3), rho, np.float32), 0.05)


def _footprint_mean_field(view: R.View, settings: R.RenderSettings, L: np.ndarray, sub: int) -> np.ndarray:
    """Footprint mean of E(x)·cos θ(x) on z = 0: lamp_field at sub × sub points per pixel (orthographic)."""
    h, w = view.image_size
    fine = R.View((h * sub, w * sub), view.footprint / sub, view.camera, view.camera_distance, view.centre)
    vec, irr = R.lamp_field(fine, np.zeros((h * sub, w * sub)), L, settings)
    return (irr * vec[..., 2]).reshape(h, sub, w, sub).mean(axis=(1, 3))


@pytest.mark.parametrize("kind", ["point", "spot"])
def test_white_plane_under_a_lamp_has_irradiance_cos_over_r2(kind, llvm):
    """Radiance of a white Lambertian plane = E(x) cos θ(x) / π, E(x) = E R² falloff / r²: render vs the
    closed form averaged over each pixel (16 × 16 quadrature; its error per pixel is bounded by twice the
    change from 8 × 8, which is below 1e-3 of the signal even at the spot's kinks).  The independent sampler makes each pixel a mean of spp i.i.d. samples: within
    5 σ, σ = (std of the integrand over the pixel) / √spp ≤ (max − min over the pixel)/2/√spp."""
    lamp = R.Lamp(kind, 1.2, np.radians(35.0), np.radians(20.0))
    view = R.View((24, 24), 0.05, "orthographic", 3.0)
    spp = 64
    settings = R.RenderSettings(spp=spp, sampler="independent", lamp=lamp)
    L = light_vector(np.radians(30.0), np.radians(60.0))
    s = R.load_scene(_flat_tile(), view, settings, margin=0.1, variant="llvm_ad_rgb")
    s.set_light(L)
    img = s.render(seed=4).astype(np.float64)
    want = _footprint_mean_field(view, settings, L, 16) / np.pi
    quad = np.abs(want - _footprint_mean_field(view, settings, L, 8) / np.pi)
    assert quad.max() < 1e-3 * want.max()
    # spread of the integrand over a pixel, from the 16 x 16 points
    fine = R.View((24 * 16, 24 * 16), 0.05 / 16, "orthographic", 3.0)
    vec, irr = R.lamp_field(fine, np.zeros((384, 384)), L, settings)
    f = (irr * vec[..., 2] / np.pi).reshape(24, 16, 24, 16)
    sigma = (f.max(axis=(1, 3)) - f.min(axis=(1, 3))) / 2 / np.sqrt(spp)
    for c in range(3):
        assert (np.abs(img[..., c] - want) <= 5 * sigma + 2 * quad + 1e-6).all()
    assert want.max() > 1.2 * want.min()                  # the lamp really is near: 1/r² varies over the view
    if kind == "spot":
        assert (want < 1e-7).any() and (np.abs(img[want < 1e-7]) < 1e-7).all()   # outside the cutoff: dark
    # at the view centre the irradiance across the beam is E (the rig's strength), the vector points at the lamp
    vec, irr = R.lamp_field(R.View((1, 1), 1e-6, "orthographic", 3.0), np.zeros((1, 1)), L, settings)
    assert irr[0, 0] == pytest.approx(E, rel=1e-9)
    np.testing.assert_allclose(vec[0, 0], L, atol=1e-9)


def test_lamp_field_of_the_perspective_camera_meets_the_height(llvm):
    """The perspective pixel's point is where its centre ray meets z = height: for a lamp straight above the
    view centre, the light vector there points from that point to the lamp."""
    lamp = R.Lamp("point", 2.0)
    view = R.View((4, 6), 0.1, "perspective", 2.0)
    settings = R.RenderSettings(lamp=lamp)
    z = np.full((4, 6), 0.5)
    vec, irr = R.lamp_field(view, z, np.array([0.0, 0.0, 1.0]), settings)
    # pixel (0, 0) centre on z = 0: x = -0.25, y = 0.15; at height 0.5 the ray is 3/4 of the way: x, y * 0.75
    P = np.array([-0.25 * 0.75, 0.15 * 0.75, 0.5])
    d = np.array([0.0, 0.0, 2.0]) - P
    np.testing.assert_allclose(vec[0, 0], d / np.linalg.norm(d), atol=1e-12)
    assert irr[0, 0] == pytest.approx(E * 4.0 / (d @ d), rel=1e-12)


def test_light_colour_scales_the_channels_of_the_same_samples(llvm):
    lamp = R.Lamp("point", 3.0)
    view = R.View((8, 16), 0.02, "orthographic", 2.0)
    s = R.load_scene(valley(0.3), view, R.RenderSettings(spp=4, lamp=lamp, specular=R.Specular()), margin=0.2,
                     variant="llvm_ad_rgb")
    L = light_vector(1.0, ELEV)
    s.set_light(L)
    white = s.render(seed=2).astype(np.float64)
    colour = np.array([1.2, 1.0, 0.7])
    s.set_light(L, colour)
    np.testing.assert_allclose(s.render(seed=2), white * colour, rtol=3e-7)
    s.set_light(L)                                        # back to white
    np.testing.assert_array_equal(s.render(seed=2), white.astype(np.float32))


def test_flat_scene_is_the_white_target_under_the_same_lamp(llvm):
    lamp = R.Lamp("point", 1.5)
    view = R.View((12, 12), 0.05, "orthographic", 3.0)
    settings = R.RenderSettings(spp=16, lamp=lamp, specular=R.Specular(), integrator="path", max_depth=3)
    L = light_vector(np.radians(200.0), ELEV)
    flat = R.load_flat_scene(view, settings, variant="llvm_ad_rgb")
    plane = R.load_scene(_flat_tile(), view, R.RenderSettings(spp=16, lamp=lamp), margin=0.1, variant="llvm_ad_rgb")
    for s in (flat, plane):
        s.set_light(L, (1.1, 1.0, 0.9))
    # a matte plane of albedo 1 (no specular, direct light) rendered with the same seed: the same pixels
    np.testing.assert_allclose(flat.render(seed=7), plane.render(seed=7), rtol=1e-5)
    with pytest.raises(ValueError, match="albedo"):
        R.flat_scene_dict(view, settings, albedo=1.5)


# --------------------------------------------------------------------------- inter-reflection
def test_plane_has_no_interreflection_bit_for_bit(variant):
    """A plane cannot light itself: the path render at any depth equals its direct part exactly, so the
    indirect share of a plane is exactly 0 (and the direct part is the same random numbers)."""
    view = R.View((8, 8), 0.05, "orthographic", 3.0)
    s = R.load_scene(_flat_tile(0.8), view, R.RenderSettings(spp=16, integrator="path", max_depth=5,
                                                              specular=R.Specular()), margin=0.1,
                     variant=variant)
    s.set_light(light_vector(0.3, ELEV))
    full = s.render(seed=1)
    np.testing.assert_array_equal(full, s.render(seed=1, part="direct"))
    assert (R.radiance_share(full - s.render(seed=1, part="direct"), full) == 0).all()


def _view_factor(P: np.ndarray, n1: np.ndarray, n2: np.ndarray, a: float, x1: float, y0: float, y1: float,
                 nodes: int) -> float:
    """View factor from a point P (normal n1) to the wall z = a·x, 0 ≤ x ≤ x1, y0 ≤ y ≤ y1 (normal n2):
    ∫ cos θ_P cos θ_Q / (π r²) dA by Gauss–Legendre in x (nodes clustered at the groove, x = x1 t²) and y."""
    t, wt = np.polynomial.legendre.leggauss(nodes)
    u, wu = (t + 1) / 2, wt / 2                            # [0, 1]
    x, wx = x1 * u * u, wu * 2 * x1 * u                    # x = x1 u², dx = 2 x1 u du
    ys = np.linspace(y0, y1, 17)                           # composite in y (the integrand peaks near P's y)
    gy, gw = [], []
    for lo, hi in zip(ys[:-1], ys[1:]):
        gy.append(lo + (hi - lo) * u)
        gw.append((hi - lo) * wu)
    y, wy = np.concatenate(gy), np.concatenate(gw)
    X, Y = np.meshgrid(x, y, indexing="ij")
    Q = np.stack([X, Y, a * X], axis=-1)
    d = Q - P
    r2 = (d * d).sum(-1)
    cp = np.clip(d @ n1, 0, None) / np.sqrt(r2)
    cq = np.clip(-(d @ n2), 0, None) / np.sqrt(r2)
    dA = np.sqrt(1 + a * a)
    return float(((cp * cq / (np.pi * r2)) * wx[:, None] * wy[None, :]).sum() * dA)


def test_v_groove_one_bounce_is_rho_l2_times_the_view_factor(llvm):
    """V-groove h = a|x| (a = 0.6), albedo ρ = 0.8, light from tilt 0 at 55° (both walls lit, no shadow):
    the right wall has uniform radiance L₂ = ρ E (n₂·L)/π, so one bounce adds ρ L₂ F(P) to a point P of the
    left wall, F the view factor of the (finite, as meshed) right wall.  With max_depth 3 the path render
    minus its direct part is exactly that bounce; each of its samples is ρ L₂ or 0 (cosine sampling), a
    Bernoulli draw of mean F: within 5 σ = 5 ρ L₂ √(F(1−F)/spp) per pixel (independent sampler), and
    within 5 σ/√n over the n pixels."""
    a, rho = 0.6, 0.8
    margin = 0.5
    view = R.View((4, 16), 0.02, "orthographic", 2.0)
    tile = valley(a, rho=(rho, rho, rho))
    spp = 256
    s = R.load_scene(tile, view, R.RenderSettings(spp=spp, sampler="independent", integrator="path", max_depth=3),
                     margin=margin, variant="llvm_ad_rgb")
    L = light_vector(0.0, ELEV)
    s.set_light(L)
    full = s.render(seed=8).astype(np.float64)
    direct = s.render(seed=8, part="direct").astype(np.float64)
    ind = (full - direct).mean(axis=-1)
    n1, n2 = normal_from_gradient(-a, 0.0), normal_from_gradient(a, 0.0)
    L2 = rho * E * (n2 @ L) / np.pi
    np.testing.assert_allclose(direct[:, :7], np.broadcast_to(lambert(-a, L, rho), (4, 7, 3)), rtol=2e-5)
    i0, i1, j0, j1 = R.mesh_region(view, tile, margin)
    sp = tile.spacing
    x1, y0, y1 = min(j1 * sp, 2.0), -i1 * sp, -i0 * sp       # the meshed right wall (the ridge is at x = 2)
    f = view.footprint
    errs, sig = [], []
    for r in range(4):
        for c in range(6):                                 # left wall, at least 1.5 pixels from the groove
            xs = (c - 8 + (np.arange(3) + 0.5) / 3) * f    # 3 x 3 points of the pixel footprint
            ys = -(r - 2 + (np.arange(3) + 0.5) / 3) * f
            F = np.mean([_view_factor(np.array([x, y, -a * x]), n1, n2, a, x1, y0, y1, 64)
                         for x in xs for y in ys])
            F2 = np.mean([_view_factor(np.array([x, y, -a * x]), n1, n2, a, x1, y0, y1, 32)
                          for x in xs for y in ys])
            assert abs(F - F2) < 1e-4 * F                  # the quadrature has converged
            sigma = rho * L2 * np.sqrt(F * (1 - F) / spp)
            assert abs(ind[r, c] - rho * L2 * F) < 5 * sigma, (r, c, ind[r, c], rho * L2 * F)
            errs.append(ind[r, c] - rho * L2 * F)
            sig.append(sigma)
            assert 0.1 < F < 0.5
    assert abs(np.mean(errs)) < 5 * np.sqrt(np.sum(np.square(sig))) / len(sig)
    share = R.radiance_share(full - direct, full)
    assert (share[:, :6] > 0).all() and (share[:, :6] < rho * 0.5).all()


def test_render_part_names_are_checked(llvm):
    s = R.load_scene(_flat_tile(), R.View((4, 4), 0.05, "orthographic", 3.0), R.RenderSettings(spp=1), margin=0.1,
                     variant="llvm_ad_rgb")
    with pytest.raises(ValueError, match="part"):
        s.render(seed=0, part="glossy")


def test_effect_specs_are_validated():
    with pytest.raises(ValueError, match="weight"):
        R.Specular(weight=1.5)
    with pytest.raises(ValueError, match="roughness"):
        R.Specular(roughness=0.0)
    with pytest.raises(ValueError, match="model"):
        R.Specular(model="phong")
    with pytest.raises(ValueError, match="distance"):
        R.Lamp("point")
    with pytest.raises(ValueError, match="beam_width"):
        R.Lamp("spot", 2.0, np.radians(20.0), np.radians(25.0))
    with pytest.raises(ValueError, match="no point or spot lamp"):
        R.lamp_field(R.View((2, 2), 0.1), np.zeros((2, 2)), [0, 0, 1], R.RenderSettings())
    assert lamp_position([0, 0, 2.0], 3.0).tolist() == [0.0, 0.0, 3.0]
