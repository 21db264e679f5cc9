"""pbrtex.shadowfit: the horizon test on hand-worked walls, the observed shadows of hand-made CPS
codes, heights fitted to the cast shadows of an analytic relief, the plain result where nothing
is shadowed, and the shadowfit prediction entry (camera geometry; no render)."""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import conventions, cps, predict, registry, render, shadowfit, surface
from pbrtex.cps import CPSResult, encode_code

S_FP = 0.01


def _wall(height: float, col: int, shape: tuple[int, int] = (3, 30)) -> np.ndarray:
    h = np.zeros(shape)
    h[:, col:] = height
    return h


def test_horizon_wall_closed_form():
    # light from +x at 45° (tan ε = 1): along the ray from the pixel centre at column c < 20 the
    # surface's excess over the ray is largest either at the top edge of the ramp (columns 19 -> 20,
    # bilinear), H - (20 - c) s tan ε, or at the first sample on flat ground, -0.5 s tan ε
    H0 = 0.055
    L = conventions.light_vector(0.0, np.pi / 4)
    phi, t = shadowfit.horizon(_wall(H0, 20), S_FP, L, reach=30)
    c = np.arange(20)
    wall = H0 - (20 - c) * S_FP
    assert np.allclose(phi[1, :20], np.maximum(wall, -0.5 * S_FP), atol=1e-12)
    assert np.allclose(t[1, :20][wall > -0.5 * S_FP], (20 - c)[wall > -0.5 * S_FP])
    # the default reach (relief / (s tan ε) + 2 = 7.5 px) sees only flat ground from farther away
    phi_d, _ = shadowfit.horizon(_wall(H0, 20), S_FP, L)
    assert np.allclose(phi_d[1, 13:20], phi[1, 13:20]) and np.allclose(phi_d[1, :12], -0.5 * S_FP)
    shadowed = phi_d[1] > 0
    assert shadowed[15:20].all() and not shadowed[:15].any() and not shadowed[20:].any()
    # from the other side (tilt 180°) nothing on the low side is shadowed; the top is flat
    phi2, _ = shadowfit.horizon(_wall(H0, 20), S_FP, conventions.light_vector(np.pi, np.pi / 4))
    assert not (phi2 > 0).any()


def test_horizon_elevation_and_direction():
    # tilt 90° (light toward +y = up the rows): a wall occupying rows < 10 (top edge at row 9) shadows
    # row 9 + k for k s tan ε < H; at 60° elevation, H = 0.05: k < 0.05 / (0.01 · 1.732) = 2.89 -> rows 10, 11
    h = np.zeros((30, 3))
    h[:10, :] = 0.05
    phi, _ = shadowfit.horizon(h, S_FP, conventions.light_vector(np.pi / 2, np.pi / 3))
    sh = phi[:, 1] > 0
    assert sh[10:12].all() and not sh[12:].any() and not sh[:10].any()


def test_cast_lit_fraction_at_a_shadow_edge():
    # 2 x 2 samples per pixel at c ± 0.25 on the bilinear surface; wall at col 20 (ramp 19 -> 20), H = 0.05
    # at 45°: a ground sample is shadowed within 5 px of the top edge, so pixel 15 (samples 14.75, 15.25)
    # is half lit, 16..18 dark; pixels 19 and 20 share the ramp sample 19.75 (height 0.75 H, shadowed
    # by the top 0.25 px ahead) — 19 is dark, 20 half lit; the top (20.25 on) is lit
    lit = shadowfit.cast_lit(_wall(0.05, 20), S_FP, conventions.light_vector(0.0, np.pi / 4), samples=2)
    assert lit[1, 15] == pytest.approx(0.5) and lit[1, 20] == pytest.approx(0.5)
    assert np.all(lit[1, 16:20] == 0) and np.all(lit[1, :15] == 1) and np.all(lit[1, 21:] == 1)


def _result(code: np.ndarray, normal: np.ndarray, lights: np.ndarray) -> CPSResult:
    shape = code.shape
    valid = code < 50
    n = np.where(valid[..., None], normal, np.nan)
    p, q = conventions.gradient_from_normal(np.where(valid[..., None], normal, [0.0, 0.0, 1.0]))
    return CPSResult(albedo=np.where(valid[..., None], 0.5, np.nan) * np.ones(shape + (3,)), normal=n,
                     p=np.where(valid, p, np.nan), q=np.where(valid, q, np.nan), valid=valid, code=code,
                     residual=np.zeros(shape), lights=lights, method="barsky_petrou")


def test_observed_shadows_from_codes():
    lights = conventions.light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    # pixels: all used; image 2 dark; image 1 residual shadow; two flagged; image 0 highlight;
    # image 0 dark on a facet turned away from light 0 (shading explains it)
    code = np.array([[encode_code(0), encode_code(1, 2), encode_code(3, 1), encode_code(5),
                      encode_code(4, 0), encode_code(1, 0)]], np.int16)
    normal = np.tile([0.0, 0.0, 1.0], (1, 6, 1))
    normal[0, 5] = conventions.normal_from_gradient(1.3, 0.0)   # n·L_0 = (−1.3 cos 55° + sin 55°)/|·| = 0.027
    sh, lit = shadowfit.observed_shadows(_result(code, normal, lights))
    want = np.zeros((4, 1, 6), bool)
    want[2, 0, 1] = True
    want[1, 0, 2] = True
    assert np.array_equal(sh, want)
    assert np.array_equal(lit[:, 0, 3], [False] * 4)           # invalid pixel: unknown
    assert lit[:, 0, 0].all() and lit[:, 0, 4].all() and lit[:, 0, 5].all()
    assert not (sh & lit).any()
    sh2, _ = shadowfit.observed_shadows(_result(code, normal, lights), shading_test=False)
    assert sh2[0, 0, 5] and sh2.sum() == 3


# ------------------------------------------------------------------ an analytic relief with cast shadows
def _mesas(N: int = 32, m: int = 4, A: float = 0.05, sigma: float = 3.0, e: int = 6,
           centres=((-0.07, 0.05), (0.06, -0.04))):
    """Footprint-mean Lambertian images (grey albedo 0.5) of two steep-sided bumps
    ``A exp(−(r/σ)^e)`` on a plane, ``m × m`` point samples per pixel, each with its closed-form
    normal and its exact cast shadow (the maximum of the closed-form height along the light ray,
    400 samples up to the reach ``A / tan ε``); the truth is the mean of the samples' heights."""
    L = conventions.light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    sg = sigma * S_FP

    def h(x, y):
        return sum(A * np.exp(-(((x - cx) ** 2 + (y - cy) ** 2) / sg ** 2) ** (e / 2)) for cx, cy in centres)

    def grad(x, y):
        p = q = 0.0
        for cx, cy in centres:
            r2 = ((x - cx) ** 2 + (y - cy) ** 2) / sg ** 2
            dv = -A * np.exp(-r2 ** (e / 2)) * e * r2 ** (e / 2 - 1) / sg ** 2
            p, q = p + dv * (x - cx), q + dv * (y - cy)
        return p, q

    u = ((np.arange(N * m) + 0.5) / m - N / 2) * S_FP
    X, Y = np.meshgrid(u, -u, indexing="xy")           # x = +col, y = −row
    Hf = h(X, Y)
    n = conventions.normal_from_gradient(*grad(X, Y))
    imgs = []
    for Lk in L:
        tilt, elev = conventions.light_angles(Lk)
        r = np.linspace(0, 1.05 * A / np.tan(elev), 400)[1:]
        lit = np.ones(X.shape, bool)
        for a in range(0, X.shape[0], 32):
            above = (h(X[a:a + 32, :, None] + r * np.cos(tilt), Y[a:a + 32, :, None] + r * np.sin(tilt))
                     - Hf[a:a + 32, :, None] - r * np.tan(elev)) > 0
            lit[a:a + 32] = ~above.any(axis=-1)
        I = 0.5 * np.clip(n @ Lk, 0.0, None) * lit
        imgs.append(I.reshape(N, m, N, m).mean(axis=(1, 3)))
    imgs = np.repeat(np.stack(imgs)[..., None], 3, axis=-1)
    return imgs, L, Hf.reshape(N, m, N, m).mean(axis=(1, 3))


def _slope(h, t):
    h, t = h - h.mean(), t - t.mean()
    return float((h * t).sum() / (t * t).sum())


@pytest.fixture(scope="module")
def mesas():
    imgs, L, truth = _mesas()
    return imgs, L, truth, cps.solve(imgs, L)


def test_fit_recovers_the_height_of_steep_bumps(mesas):
    imgs, L, truth, res = mesas
    plain = surface.from_cps(res, S_FP)
    # the pixels on the steep sides average their normals: the plain heights are too flat
    # (measured 0.83; the cast shadows of the mesas: 4 % of the pairs)
    assert _slope(plain.height, truth) < 0.88
    fit = shadowfit.shadow_fit(imgs, L, res, S_FP)
    assert (fit.active > 0).any()
    s_fit = _slope(fit.surface.height, truth)
    assert 0.95 <= s_fit <= 1.05                       # measured 0.97 (codes only: 0.96)
    assert fit.agreement["after"] > fit.agreement["before"]
    # the heights are still those of the CPS result elsewhere: same albedo and mask
    assert fit.surface.albedo is fit.plain.albedo
    assert np.array_equal(fit.surface.valid, res.valid)
    assert fit.surface.method == "poisson+shadowfit"
    assert abs(float(fit.surface.height[res.valid].mean())) < 1e-12


def test_no_shadows_gives_the_plain_result():
    # a gentle sine (slopes ≤ 0.3 < tan 55°): nothing is shadowed or dark, the fit is the plain integration
    N = 24
    x = np.arange(N) * S_FP
    X, Y = np.meshgrid(x, -x, indexing="xy")
    k = 2 * np.pi / (8 * S_FP)
    p = 0.3 * np.cos(k * X) * np.cos(k * Y)
    q = -0.3 * np.sin(k * X) * np.sin(k * Y)
    n = conventions.normal_from_gradient(p, q)
    L = conventions.light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    imgs = np.repeat((0.5 * np.clip(np.einsum("hwj,kj->khw", n, L), 0, None))[..., None], 3, axis=-1)
    res = cps.solve(imgs, L)
    for images in (None, imgs):
        fit = shadowfit.shadow_fit(images, L, res, S_FP)
        assert not fit.active.any()
        assert fit.surface is fit.plain
        assert np.array_equal(fit.surface.height, surface.from_cps(res, S_FP).height)
        assert np.array_equal(shadowfit.shadow_consistent_surface(images, L, res, S_FP).height, fit.plain.height)


def test_bad_input_names_the_culprit(mesas):
    imgs, L, truth, res = mesas
    with pytest.raises(ValueError, match="footprint"):
        shadowfit.shadow_fit(imgs, L, res, 0.0)
    with pytest.raises(ValueError, match="iterations"):
        shadowfit.shadow_fit(imgs, L, res, S_FP, iterations=0)
    with pytest.raises(ValueError, match="images"):
        shadowfit.shadow_fit(imgs[:, :5], L, res, S_FP)
    with pytest.raises(ValueError, match="resolve"):
        shadowfit.shadow_fit(None, L, res, S_FP, resolve=True)
    with pytest.raises(ValueError, match="height"):
        shadowfit.horizon(np.full((4, 4), np.nan), S_FP, L[0])


def test_fit_height_scale_finds_the_scale_of_a_wall():
    # observations from a wall of height 0.055 (shadow columns 15..19 at 45°); the wall given at 0.5x
    # casts columns 18, 19 only; of these scales only 2.0 reproduces every observation (1.8: 16..19, 2.5: 14..19)
    L = conventions.light_vector(0.0, np.pi / 4)[None]
    phi, _ = shadowfit.horizon(_wall(0.055, 20), S_FP, L[0])
    sh = (phi > 0)[None]
    scale, mis = shadowfit.fit_height_scale(_wall(0.0275, 20), S_FP, L, sh, ~sh, scales=[1.0, 1.5, 1.8, 2.0, 2.5])
    assert scale == 2.0 and mis[3] == 0 and mis[0] > 0


# ------------------------------------------------------------------ the prediction entry
def test_shadowfit_is_registered():
    registry.load_plugins()
    entry = registry.PREDICTIONS.get("shadowfit")
    assert callable(entry.predict)


def test_near_view_inverts_frame_view():
    from pbrtex.plugins.prediction_shadowfit import near_view

    near = render.View((96, 96), 0.01, "perspective", 1.79, (0.0, 0.0))
    for k in (1.0, 1.5, 2.0):
        frame = predict.frame_view(near, k)
        back = near_view(frame, k, (96, 96))
        assert back.image_size == near.image_size and back.camera == near.camera
        assert np.allclose([back.footprint, back.camera_distance, *back.centre], [0.01, 1.79, 0.0, 0.0], atol=1e-12)
    assert near_view(near, 1.5, (96, 96)) is near
    with pytest.raises(ValueError, match="view"):
        near_view(render.View((50, 50), 0.015, "perspective", 2.7), 1.5, (96, 96))


@pytest.mark.render
def test_shadowfit_prediction_without_shadows_is_the_direct_one(llvm):
    # orthographic, ratio 2, 2 x 2 sub-facets, 16 spp: where nothing is shadowed the rendered prediction
    # equals the direct one (docs/DESIGN.md §5), and with no observed shadow shadowfit renders the plain surface
    from pbrtex.plugins.prediction_shadowfit import predict_shadowfit

    N = 24
    x = np.arange(N) * S_FP
    X, Y = np.meshgrid(x, -x, indexing="xy")
    k = 2 * np.pi / (12 * S_FP)
    n = conventions.normal_from_gradient(0.2 * np.cos(k * X), 0.2 * np.sin(k * Y))
    L = conventions.light_vector(np.radians([0, 90, 180, 270]), np.radians(55))
    imgs = np.repeat((0.5 * np.einsum("hwj,kj->khw", n, L))[..., None], 3, axis=-1)
    res = cps.solve(imgs, L)
    near = render.View((N, N), S_FP, "orthographic", 1.0)
    light = conventions.light_vector(np.radians(30.0), np.radians(55))
    got = predict_shadowfit(res, light, 2.0, predict.frame_view(near, 2.0), seed=3)
    want = predict.direct(res, light, 2.0)
    ok = np.isfinite(got).all(axis=-1)
    assert ok.mean() > 0.5
    assert np.allclose(got[ok], want[ok], rtol=1e-4, atol=1e-6)
