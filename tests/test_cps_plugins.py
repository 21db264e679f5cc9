"""Photometric-stereo methods through the registry: a method registered from outside (here, from this
test module) runs through ``cps.solve`` with solve's checks, masks, blocks, white level and noise
estimate handled as its :class:`pbrtex.registry.CPSMethod` entry says."""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import conventions as cv
from pbrtex import cps, registry
from pbrtex.cps import CPSResult, Reason

E55 = np.radians(55.0)
RIG = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), E55)


def lambertian(normal, albedo, lights):
    """(K, H, W, 3) images ρ·max(0, n·L)."""
    return np.stack([albedo * np.maximum(0.0, normal @ L)[..., None] for L in lights])


def smooth_scene(shape=(10, 12), slope=0.3, seed=0, grey=False):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-slope, slope, shape)
    q = rng.uniform(-slope, slope, shape)
    albedo = rng.uniform(0.1, 0.9, shape + (1 if grey else 3,)) * np.ones(3)
    return p, q, cv.normal_from_gradient(p, q), albedo


def grey_result(grey, lights, name):
    """Least squares on grey images (K, H, W): the CPSResult of b = S⁺ g, grey albedo |b|."""
    b = np.moveaxis(np.tensordot(np.linalg.pinv(lights), grey, axes=1), 0, -1)  # (H, W, 3)
    rho = np.linalg.norm(b, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):   # rho = 0 on the (zeroed) masked pixels
        n = b / rho[..., None]
    p, q = cv.gradient_from_normal(n)
    shape = grey.shape[1:]
    return CPSResult(albedo=np.repeat(rho[..., None], 3, axis=-1), normal=n, p=p, q=q,
                     valid=np.ones(shape, bool), code=np.zeros(shape, np.int16), residual=np.zeros(shape),
                     lights=np.asarray(lights).copy(), method=name)


def toy_grey(images, lights):
    """The toy plug-in: least squares on the luminance (channel mean) only."""
    return grey_result(images.mean(axis=-1), lights, "toy_grey")


def toy_box(images, lights):
    """A toy that reads a 3 × 3 neighbourhood: least squares on the box-filtered grey images."""
    pad = np.pad(images.mean(axis=-1), ((0, 0), (1, 1), (1, 1)), mode="edge")
    H, W = images.shape[1:3]
    g = sum(pad[:, i:i + H, j:j + W] for i in range(3) for j in range(3)) / 9.0
    return grey_result(g, lights, "toy_box")


class Recorder:
    """A toy that records the keywords solve passes it (one dict per block)."""

    def __init__(self):
        self.calls = []

    def __call__(self, images, lights, *, level=1.0, noise="estimate", **given):
        self.calls.append(dict(given, level=level, noise=noise, rows=images.shape[1]))
        return toy_grey(images, lights)


@pytest.fixture
def plugin():
    """Register entries for one test and remove them afterwards (the registry is global)."""
    names = []

    def register(name, fn, **needs):
        names.append(name)
        return registry.register_cps(name, fn, replace=True, **needs)

    yield register
    for n in names:
        registry.CPS_METHODS.unregister(n)


def test_toy_method_runs_through_solve(plugin):
    """Grey albedo, 5 lights: the toy recovers the normals and albedo exactly, and solve's mask applies."""
    plugin("toy_grey", toy_grey, min_lights=3)
    lights = cv.light_vector(np.radians([0.0, 72.0, 144.0, 216.0, 288.0]), np.radians([50, 55, 60, 65, 70]))
    p, q, n, albedo = smooth_scene(grey=True, seed=2)
    images = lambertian(n, albedo, lights)
    mask = np.ones(p.shape, bool)
    mask[3, 4:7] = False
    images[:, 3, 4:7] = np.nan                       # ignored outside the mask
    res = cps.solve(images, lights, method="toy_grey", mask=mask)
    assert res.method == "toy_grey"
    np.testing.assert_allclose(res.normal[mask], n[mask], atol=1e-12)
    np.testing.assert_allclose(res.albedo[mask], albedo[mask], atol=1e-12)
    np.testing.assert_allclose(res.p[mask], p[mask], atol=1e-12)
    assert not res.valid[~mask].any() and np.all(res.code[~mask] == cps.encode_code(Reason.MASKED))
    assert np.all(np.isnan(res.normal[~mask]))
    # the registry lists it, and the views of cps follow
    assert "toy_grey" in registry.CPS_METHODS.names()
    assert cps.METHODS["toy_grey"] is toy_grey and cps.OPTIONS["toy_grey"] == ()
    with pytest.raises(TypeError):
        cps.OPTIONS["toy_grey"] = ("x",)  # type: ignore[index]


def test_unknown_method_lists_the_registered_ones(plugin):
    plugin("toy_grey", toy_grey)
    images = lambertian(*smooth_scene()[2:], RIG)
    with pytest.raises(ValueError, match=r"method: unknown 'toy_gery'; registered: .*least_squares.*toy_grey"):
        cps.solve(images, RIG, method="toy_gery")
    assert cps.resolve_method("auto", 4) == "barsky_petrou" and cps.resolve_method("toy_grey", 4) == "toy_grey"


def test_number_of_lights_from_the_entry(plugin):
    plugin("toy_five", toy_grey, min_lights=5)
    plugin("toy_four", toy_grey, min_lights=3, max_lights=4)
    images = lambertian(*smooth_scene()[2:], RIG)
    with pytest.raises(ValueError, match=r"lights: method 'toy_five' needs at least 5 lights, got 4 "
                                         r"\(methods for 4 lights: .*barsky_petrou"):
        cps.solve(images, RIG, method="toy_five")
    six = cv.light_vector(np.radians(np.arange(0, 360, 60.0)), E55)
    with pytest.raises(ValueError, match=r"method 'toy_four' needs 3 to 4 lights, got 6"):
        cps.solve(lambertian(*smooth_scene()[2:], six), six, method="toy_four")
    assert cps.solve(images, RIG, method="toy_four").valid.all()


def test_options_from_the_signature_and_checked(plugin):
    rec = Recorder()
    entry = plugin("toy_rec", rec)
    assert entry.options == ("level", "noise")          # **given and the solve keywords are not options
    images = lambertian(*smooth_scene()[2:], RIG)
    cps.solve(images, RIG, method="toy_rec", level=0.5)
    assert rec.calls[-1]["level"] == 0.5
    with pytest.raises(ValueError, match=r"options: unknown \['levle'\] for method 'toy_rec'"):
        cps.solve(images, RIG, method="toy_rec", levle=0.5)
    with pytest.raises(ValueError, match="white"):          # a solve keyword is never an option
        cps.solve(images, RIG, method="toy_rec", white=1.0)
    plugin("toy_none", toy_grey)
    with pytest.raises(ValueError, match="method 'toy_none' takes no options"):
        cps.solve(images, RIG, method="toy_none", level=0.5)


def test_descriptor_decides_what_the_method_is_given(plugin, monkeypatch):
    """needs_white: one white level over the solved pixels for every block; uses_saturation_mask: the mask,
    sliced with the blocks; needs_inside: the solved pixels; noise_model: "estimate" replaced by the estimate.
    A method asking for none of them gets none."""
    H, W = 10, 10
    grey = np.empty((4, H, W))
    grey[:, :5] = np.array([0.1, 0.2, 0.3, 0.4])[:, None, None]    # brightest image 0.4 in rows 0-4
    grey[:, 5:] = np.array([0.05, 0.1, 0.15, 0.2])[:, None, None]  # 0.2 in rows 5-9
    images = np.repeat(grey[..., None], 3, axis=-1)
    images[3, 7, 7] = 5.0                            # outside the mask: no part of the white level
    mask = np.ones((H, W), bool)
    mask[7, 7] = False
    sat = np.zeros((4, H, W), bool)
    sat[1, 2, 3] = sat[2, 8, 0] = True
    rec = Recorder()
    plugin("toy_all", rec, needs_white=True, uses_saturation_mask=True, needs_inside=True, noise_model=True)
    monkeypatch.setattr(cps, "_BLOCK_PIXELS", 2 * W)   # 2-row blocks: rows 5-9 alone would have white 0.2
    cps.solve(images, RIG, method="toy_all", mask=mask, saturated_mask=sat)
    assert [c["rows"] for c in rec.calls] == [2] * 5
    for c in rec.calls:
        assert c["white"] == pytest.approx(0.4, rel=1e-12)   # 99th percentile of the brightest grey value
    np.testing.assert_array_equal(np.concatenate([c["saturated_mask"] for c in rec.calls], axis=1), sat)
    np.testing.assert_array_equal(np.concatenate([c["inside"] for c in rec.calls], axis=0), mask)
    # under the symmetric rig r = g0 - g1 + g2 - g3 (-0.2 or -0.1 here) is nonzero at every pixel, so the
    # estimate (a, 0) has a > 0, the same for every block; a noise model given is passed as given
    a, b = rec.calls[0]["noise"]
    assert a > 0 and b == 0.0 and all(c["noise"] == (a, b) for c in rec.calls)
    rec.calls.clear()
    cps.solve(images, RIG, method="toy_all", noise=(1e-3, 2e-6))
    assert rec.calls[0]["noise"] == (1e-3, 2e-6)
    cps.solve(images, RIG, method="toy_all", noise=None)
    assert rec.calls[-1]["noise"] is None
    with pytest.raises(ValueError, match="noise"):
        cps.solve(images, RIG, method="toy_all", noise="guess")
    # the same method, registered asking for nothing: no white, mask, inside; "estimate" left alone
    rec2 = Recorder()
    plugin("toy_bare", rec2)
    cps.solve(images, RIG, method="toy_bare", mask=mask, saturated_mask=sat)
    assert set(rec2.calls[0]) == {"level", "noise", "rows"} and rec2.calls[0]["noise"] == "estimate"


def test_halo_makes_blocks_give_the_whole_result(plugin, monkeypatch):
    """A method reading a 3 × 3 neighbourhood solved in 2-row blocks: with halo=1 the blocks overlap and
    give the whole-image result exactly; declared per-pixel (halo=0) the block boundaries show."""
    rng = np.random.default_rng(7)
    p, q, n, albedo = smooth_scene(shape=(12, 9), seed=7)
    images = lambertian(n, albedo, RIG) * rng.uniform(0.7, 1.0, (4, 12, 9, 1))
    plugin("toy_box", toy_box, halo=1)
    plugin("toy_box0", toy_box, halo=0)
    whole = toy_box(images, RIG)
    monkeypatch.setattr(cps, "_BLOCK_PIXELS", 2 * 9)
    blocked = cps.solve(images, RIG, method="toy_box")
    for f in ("albedo", "normal", "p", "q"):   # BLAS may round differently per block size
        np.testing.assert_allclose(getattr(blocked, f), getattr(whole, f), rtol=0, atol=1e-13, err_msg=f)
    naive = cps.solve(images, RIG, method="toy_box0")
    assert not np.allclose(naive.normal, whole.normal, rtol=0, atol=1e-6)


def test_result_of_a_plugin_is_checked(plugin):
    plugin("toy_bad", lambda images, lights: toy_grey(images[:, :1], lights))
    images = lambertian(*smooth_scene()[2:], RIG)
    with pytest.raises(ValueError, match=r"method 'toy_bad': expected a CPSResult of shape \(10, 12\)"):
        cps.solve(images, RIG, method="toy_bad")
    plugin("toy_renamed", toy_grey)   # returns method="toy_grey": solve names the result by its entry
    assert cps.solve(images, RIG, method="toy_renamed").method == "toy_renamed"


def test_bad_entries_are_refused():
    for needs, what in [(dict(options=("white",)), "passed by pbrtex.cps.solve"),
                        (dict(min_lights=0), "min_lights"), (dict(min_lights=4, max_lights=3), "max_lights"),
                        (dict(noise_model=True, options=()), "noise"), (dict(halo=-1), "halo"),
                        (dict(needs_white="yes"), "needs_white"), (dict(options=("two words",)), "options")]:
        with pytest.raises(registry.RegistryError, match=what):
            registry.register_cps("toy_never", toy_grey, **needs)
    assert "toy_never" not in registry.CPS_METHODS


def test_builtin_entries():
    """What the evaluation reads from the built-in entries (docs/DESIGN.md §4)."""
    ls, bp, rb = (registry.CPS_METHODS.get(n) for n in ("least_squares", "barsky_petrou", "robust"))
    assert registry.CPS_METHODS.names()[:3] == ["least_squares", "barsky_petrou", "robust"]
    assert (ls.min_lights, ls.max_lights, ls.options, ls.needs_white, ls.uses_saturation_mask, ls.halo) == \
        (3, None, (), False, False, 0)
    assert (bp.min_lights, bp.max_lights, bp.needs_white, bp.uses_saturation_mask, bp.noise_model, bp.halo) == \
        (4, 4, True, True, False, 0)
    assert {"dark", "saturated", "residual", "shadow_rank"} <= set(bp.options)
    assert (rb.min_lights, rb.max_lights, rb.needs_white, rb.uses_saturation_mask, rb.noise_model,
            rb.needs_inside) == (4, 4, True, True, True, True)
    # the 5 × 5 crevice window (radius 2) and the support radius; the bound covers every accepted support
    assert rb.halo_for({}) == 2 and rb.halo_for({"support": 4}) == 4 and rb.halo_for({"crevice": 0.0}) == 1
    assert rb.halo_for({"crevice": 0.0, "support": 0}) == 0 and rb.halo >= rb.halo_for({"support": 10}) == 10
    with pytest.raises(ValueError, match="support"):
        cps.solve(lambertian(*smooth_scene()[2:], RIG), RIG, method="robust", support=11)
