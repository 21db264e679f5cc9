"""The tilt symmetry itself (issue 21): a surface S lit from tilt τ + 180° looks like S turned by 180°
lit from τ, turned back.

Why: the 180° turn about the view axis, R(x, y, z) = (−x, −y, z), maps the scene (S, L(τ + 180°)) onto
(S', L(τ)) with S' the turned surface h'(x, y) = h(−x, −y) (albedo likewise), since
L(τ) = (cos e cos τ, cos e sin τ, sin e) turns into L(τ + 180°); the camera looks straight down the
axis, so R maps it onto itself with its image turned by 180°:

    render(S, τ + 180°) = rot180(render(S', τ))          (rot180 = np.rot90(·, 2))

in expectation; each side has its own Monte Carlo noise.

Geometry checked here (what makes the sampled scene map onto itself, not only the ideal one):

* pixel grid: the view is centred on the axis, pixel (r, c) at x = (c + ½ − W/2)·f, y = −(r + ½ − H/2)·f,
  so the turn maps it to (H − 1 − r, W − 1 − c) for any H, W (even or odd);
* mesh: the tile sample (i, j) sits at (j·s, −i·s) (indices modulo the tile), so the turn maps vertex
  (i, j) to (−i, −j); the cells' split along (i, j)–(i+1, j+1) maps onto the split of the turned cell (a
  90° turn would flip it); the mesh region (:func:`pbrtex.geometry.mesh_region`) is symmetric,
  [−K, K] in both indices;
* tile: a non-periodic map would be mirror-tiled up to the tile's own wrap, whose row i = −N/2 has no
  partner +N/2 (an asymmetric seam at the outer edge of the margins); a *periodic* map of the tile's
  period has none, so the maps here are periodic with the tile's shape.  Its samples sit half a sample
  off the mesh vertices (an even map centred on the axis) and are interpolated by the periodic cubic
  spline, which commutes with the turn: the tile of S' is the turned tile of S to float32 rounding
  (checked), and the exact ground truth of S' is that of S turned (height; gradient with its sign
  flipped; albedo), to float32 rounding.

The GLCM features (pbrtex.features, thesis Table 5.1) are invariant under the turn: the pair
(p, p + δ) of the turned image is the pair (q − δ, q) of the image, so the matrix of the turned image
at offset δ is the transpose of the image's, and contrast, homogeneity and energy are symmetric in
(i, j): checked on integer arrays (any size, with masks), then on the renders.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pbrtex import features, io
from pbrtex import renderjobs as RJ
from pbrtex.rig import load_rig

TAU = 30.0          # the test tilt; its partner is TAU + 180
K = 16              # independent seeds per image (the per-pixel sample variance)
SIZE = 48           # pixels
FOOTPRINT = 0.02    # world units per pixel; mesh oversampling 2: samples every 0.01
ELEVATION = 40.0    # degrees: low enough for cast shadows on these slopes
MARGIN = 0.13       # >= height range / tan(40°) = 0.12 (no shadow from the tile's wrap)

RIG = """
name = "symmetry"
catalogue = "textures.toml"
textures = ["S", "R"]
image_size = [{size}, {size}]
footprint = {footprint}
distances = {{ A = 1.0 }}
camera = "{camera}"
fov_deg = 30.0
elevation_deg = {elevation}
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [{tau}, {tau2}]
reference_tilts_deg = [10.0]
spp = 4
sampler = "multijitter"
mesh_oversampling = 2
truth_samples = 4
margin = {margin}
seed = 0
"""

CATALOGUE = """
[S]
group = "rough"
name = "skewed bumps"
height = { generator = "file", path = "S/surface.json" }
albedo = { generator = "file", path = "S/surface.json" }

[R]
group = "rough"
name = "skewed bumps turned by 180 degrees"
height = { generator = "file", path = "R/surface.json" }
albedo = { generator = "file", path = "R/surface.json" }
"""


def rot180(a: np.ndarray) -> np.ndarray:
    return np.rot90(a, 2, axes=(0, 1))


def periodic_skewed_bumps(shape: tuple[int, int], spacing: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A periodic surface with no symmetry: bumps at random places, each steep on its +x side and
    gentle on its −x side (a skewed profile, so lighting from τ and τ + 180° differ), heights ≥ 0 (a
    skewed height distribution), height range 0.1 world units (slopes up to ~1.3: cast shadows at
    elevation 40°); a smooth random colour albedo in
    [0.2, 0.8].  Periodic with the map's shape (wrapped distances)."""
    rng = np.random.default_rng(seed)
    n, m = shape
    y, x = np.mgrid[0:n, 0:m].astype(np.float64) * spacing
    h = np.zeros(shape)
    for _ in range(n * m // 150):
        y0, x0 = rng.uniform(0, n * spacing), rng.uniform(0, m * spacing)
        dy = (y - y0 + n * spacing / 2) % (n * spacing) - n * spacing / 2
        dx = (x - x0 + m * spacing / 2) % (m * spacing) - m * spacing / 2
        w = rng.uniform(0.02, 0.04)
        wx = np.where(dx < 0, 1.6 * w, 0.5 * w)          # gentle rise, steep fall along +x
        h += rng.uniform(0.5, 1.0) * np.exp(-0.5 * ((dx / wx) ** 2 + (dy / w) ** 2))
    h *= 0.1 / h.max()
    alb = np.empty(shape + (3,))
    for c in range(3):
        f = np.zeros(shape)
        for _ in range(4):
            ky, kx = rng.integers(1, 4, 2)
            f += np.cos(2 * np.pi * (ky * y / (n * spacing) + kx * x / (m * spacing)) + rng.uniform(0, 2 * np.pi))
        alb[..., c] = 0.5 + 0.3 * f / np.abs(f).max()
    return h, alb


def make_rig(folder, camera: str):
    """The rig with the catalogue of S and its turned copy S' ("R"), as periodic maps of the tile's shape."""
    text = RIG.format(size=SIZE, footprint=FOOTPRINT, camera=camera, tau=TAU, tau2=TAU + 180.0, margin=MARGIN,
                       elevation=ELEVATION)
    probe = load_rig(overrides={k: v for k, v in _tomllib_loads(text).items()
                                if k not in ("catalogue", "textures", "name")})
    shape = RJ.tile_shape(probe)
    s = RJ.mesh_spacing(probe)
    h, alb = periodic_skewed_bumps(shape, s, seed=21)
    io.write_surface(folder / "S", h, s, albedo=alb, periodic=True)
    io.write_surface(folder / "R", h[::-1, ::-1], s, albedo=alb[::-1, ::-1], periodic=True)   # h'(x, y) = h(−x, −y)
    (folder / "textures.toml").write_text(CATALOGUE)
    (folder / "rig.toml").write_text(text)
    return load_rig(folder / "rig.toml")


def _tomllib_loads(text: str) -> dict:
    import tomllib

    return tomllib.loads(text)


# ------------------------------------------------------------------ the features' invariance (numpy)
@pytest.mark.parametrize("shape", [(17, 23), (32, 32)])
def test_glcm_features_are_invariant_under_a_180_degree_turn(shape):
    rng = np.random.default_rng(shape[0])
    levels = 16
    img = rng.integers(0, levels, shape)
    img[: shape[0] // 3] //= 2                               # no symmetry of its own
    valid = rng.random(shape) > 0.1
    offs = features.offsets([1, 2, 5], features.THESIS_ANGLES_DEG)
    a = features.cooccurrence_features(img, valid, offs, levels)
    b = features.cooccurrence_features(rot180(img), rot180(valid), offs, levels)
    np.testing.assert_allclose(b, a, rtol=1e-13, atol=0)
    # the matrices themselves: the turned image's is the transpose (not the same: the test has power)
    P = features.glcm(img, valid, offs, levels)
    Q = features.glcm(rot180(img), rot180(valid), offs, levels)
    np.testing.assert_array_equal(Q, P.transpose(1, 0, 2))
    assert np.abs(Q - P).max() > 0.01
    # a quarter turn is no symmetry of the features: 0° and 90° trade places
    c = features.cooccurrence_features(np.rot90(img), np.rot90(valid), offs, levels)
    assert np.abs(c - a).max() > 1e-3


# ------------------------------------------------------------------ the renders
def _images(scene, rig, tilt: float, tag: str) -> np.ndarray:
    """K renders of one light with independent seeds, shape (K, H, W, 3), float64."""
    scene.set_light(rig.light_vector(tilt))
    return np.stack([np.asarray(scene.render(RJ.stable_seed("symmetry", tag, tilt, k)), np.float64)
                     for k in range(K)])


def _z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-pixel z of mean(a) − mean(b) over the K seeds (luminance; a, b shape (K, H, W, 3)), σ from the
    per-pixel sample variances: σ² = var(a)/K + var(b)/K, plus float32 rounding of the values."""
    ya, yb = (features.GREY_METHODS["luminance"](x) for x in (a, b))
    va, vb = ya.var(axis=0, ddof=1), yb.var(axis=0, ddof=1)
    floor = 1e-6 * np.maximum(ya.mean(axis=0), yb.mean(axis=0)) + 1e-9
    return (ya.mean(axis=0) - yb.mean(axis=0)) / np.sqrt(va / K + vb / K + floor ** 2)


def _features(imgs: np.ndarray) -> np.ndarray:
    """Thesis GLCM features (recognition defaults: 256 levels, luminance, sRGB, white E/π = 1, angles
    0/45/90/135, the thesis distances below the image size) of each render, shape (K, 3·N)."""
    dist = [d for d in features.THESIS_DISTANCES if d < SIZE]
    offs = features.offsets(dist, features.THESIS_ANGLES_DEG)
    out = []
    for im in imgs:
        lev, ok = features.to_levels(im, 256, grey="luminance", encoding="srgb", white=1.0)
        out.append(features.cooccurrence_features(lev, ok, offs, 256))
    return np.stack(out)


def _t(fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """Welch t of the features' means over the K seeds (shape (K, F) each)."""
    se = np.sqrt(fa.var(axis=0, ddof=1) / K + fb.var(axis=0, ddof=1) / K) + 1e-12 * np.abs(fa).mean(axis=0)
    return (fa.mean(axis=0) - fb.mean(axis=0)) / se


@pytest.mark.render
@pytest.mark.parametrize("camera", ["orthographic", "perspective"])
def test_surface_under_tau_plus_180_is_the_turned_surface_under_tau_turned_back(tmp_path, camera, llvm):
    from pbrtex import render
    from pbrtex.geometry import mesh_region

    rig = make_rig(tmp_path, camera)
    job = {t: RJ.RenderJob(rig, t, "A", str(tmp_path / "out"), "llvm_ad_rgb") for t in ("S", "R")}
    view = job["S"].view()
    tiles = {t: RJ.surface_tile(rig, t) for t in ("S", "R")}

    # geometry: the tile of S' is the turned tile of S (sample (i, j) -> (−i, −j) mod the tile), the mesh
    # region is symmetric
    hs, hr = (np.asarray(tiles[t].height, np.float64) for t in ("S", "R"))
    n, m = hs.shape
    assert n % 2 == 0 and m % 2 == 0
    turned = np.roll(hs[::-1, ::-1], (1, 1), axis=(0, 1))          # turned[i, j] = hs[−i mod n, −j mod m]
    np.testing.assert_allclose(hr, turned, rtol=0, atol=2e-7 * np.ptp(hs))
    assert np.ptp(hr - hs) > 0.1 * np.ptp(hs)                     # S has no symmetry of its own
    np.testing.assert_allclose(tiles["R"].albedo, np.roll(np.asarray(tiles["S"].albedo)[::-1, ::-1], (1, 1),
                                                          axis=(0, 1)), rtol=0, atol=1e-6)
    i0, i1, j0, j1 = mesh_region(view, tiles["S"], rig.margin)
    assert (i0, j0) == (-i1, -j1)

    scenes = {t: render.load_scene(tiles[t], view, rig.render_settings(t), margin=rig.margin,
                                   variant="llvm_ad_rgb") for t in ("S", "R")}
    # the exact ground truth: footprint means over the pixels, so the pixel grid maps onto itself too
    ts = scenes["S"].truth([rig.light_vector(TAU + 180.0)], samples=4, seed=1)
    tr = scenes["R"].truth([rig.light_vector(TAU)], samples=4, seed=2)
    rng_h = float(np.ptp(ts["height"]))
    np.testing.assert_allclose(tr["height"], rot180(ts["height"]), rtol=0, atol=1e-6 * rng_h)
    np.testing.assert_allclose(tr["p"], -rot180(ts["p"]), rtol=0, atol=1e-5)
    np.testing.assert_allclose(tr["q"], -rot180(ts["q"]), rtol=0, atol=1e-5)
    np.testing.assert_allclose(tr["albedo"], rot180(ts["albedo"]), rtol=0, atol=1e-6)
    # lit fractions: exact where both maps are exact (attached shadows, triangles proven lit); the
    # chord-sampled pixels (jittered chords, not turned with the scene) agree to their estimated error
    se = np.sqrt(tr["stderr"]["lit"][0] ** 2 + rot180(ts["stderr"]["lit"][0]) ** 2)
    d = np.abs(tr["lit"][0] - rot180(ts["lit"][0]))
    assert np.all(d[se == 0] <= 1e-6)
    assert d[se > 0].mean() <= 2 * se[se > 0].mean()
    lit = ts["lit"][0]
    assert 0.05 < np.mean(lit < 0.99) < 0.8, np.mean(lit < 0.99)  # the light casts shadows
    # an odd image (a pixel centred on the axis) maps onto itself as well
    odd = dataclasses.replace(view, image_size=(SIZE - 1, SIZE - 1))
    to = {t: render.load_scene(tiles[t], odd, rig.render_settings(t), margin=rig.margin,
                               variant="llvm_ad_rgb").truth([], samples=4)["height"] for t in ("S", "R")}
    np.testing.assert_allclose(to["R"], rot180(to["S"]), rtol=0, atol=1e-6 * rng_h)

    s_far = _images(scenes["S"], rig, TAU + 180.0, "S")           # S under τ + 180°
    r_near = _images(scenes["R"], rig, TAU, "R")                  # S' under τ
    s_near = _images(scenes["S"], rig, TAU, "S")                  # S under τ (no partner)
    r_back = rot180(r_near.transpose(1, 2, 3, 0)).transpose(3, 0, 1, 2)   # each render turned back

    # (a) pixel-wise to Monte Carlo noise.  Bound: σ per pixel from the sample variances over K = 16
    # seeds each (Welch t, 15–30 degrees of freedom, luminance); under the symmetry z ~ t: mean z² ≈ 1.07
    # (≤ 1.3 allows > 5 standard errors over 2304 pixels), at most 0.5 % of pixels beyond 4σ (t15: 0.13 %
    # expected) and none beyond 8σ (t15: < 1e-6 each).
    z = _z(s_far, r_back)
    assert np.mean(z ** 2) <= 1.3, np.mean(z ** 2)
    assert np.mean(np.abs(z) > 4) <= 0.005, np.mean(np.abs(z) > 4)
    assert np.abs(z).max() <= 8, np.abs(z).max()
    # power: without the turn of the image, or without the turn of the tilt, far beyond the noise
    assert np.mean(_z(s_far, r_near) ** 2) > 50
    assert np.mean(_z(s_near, r_back) ** 2) > 50

    # (b) GLCM features.  Exactly invariant under the turn on the render arrays; equal to MC noise between
    # S under τ + 180° and S' under τ (each of the K renders a sample; Welch t of the means, bound 5: per
    # feature P(|t| > 5) < 1e-4 at 15 degrees of freedom, < 2 % over the 192 features if they were
    # independent; they are strongly correlated)
    f_far, f_near, f_back = _features(s_far), _features(r_near), _features(r_back)
    np.testing.assert_allclose(f_back, f_near, rtol=1e-12, atol=0)
    t = _t(f_far, f_back)
    assert np.abs(t).max() <= 5, np.abs(t).max()
    # S under τ and under τ + 180° are not alike: S has no 180° symmetry (its bumps are steep on one side)
    t_self = _t(_features(s_near), f_far)
    assert np.abs(t_self).max() > 20, np.abs(t_self).max()
