"""Surfaces from data: ``pbrtex.io.write_surface``, the ``file`` height/albedo generators, their
catalogue entries, a render of one, and ``pbrtex surface``.

Oracles are analytic: the height fields are cosines that are even about the map's edges (half a
sample outside the outer samples), so the mirror-tiled map is exactly the samples of a smooth
periodic function, and the interpolation error has the closed-form bound of cubic splines
(Hall & Meyer: ``(5/384)·d⁴·max|f⁗|`` per axis); cell means of a cosine are the cosine times
``sinc`` factors.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from pbrtex import datasets, io
from pbrtex import textures as tx
from pbrtex.conventions import aasr, gradient_from_height
from pbrtex.importer import write_png

#: Max-norm of cubic cardinal spline interpolation (de Boor, "A Practical Guide to Splines": 1.549…),
#: rounded up; carries the first axis' interpolation error through the second.
LAMBDA = 1.5491
EPS32 = float(np.finfo(np.float32).eps)


class EvenField:
    """``h = A cos(π a u/Lx) cos(π b v/Ly) + B cos(π c u/Lx)`` with ``u, v`` measured from the map's
    edges: even about both edges of an ``n × m`` map of spacing ``d`` centred on the origin."""

    def __init__(self, n: int, m: int, d: float, A=0.02, a=3, b=2, B=0.01, c=5):
        self.n, self.m, self.d = n, m, d
        self.Lx, self.Ly = m * d, n * d
        self.A, self.a, self.b, self.B, self.c = A, a, b, B, c
        self.kx = (np.pi * a / self.Lx, np.pi * c / self.Lx)
        self.ky = np.pi * b / self.Ly

    def __call__(self, x, y):
        u, v = x + self.Lx / 2, -y + self.Ly / 2
        return (self.A * np.cos(self.kx[0] * u) * np.cos(self.ky * v) + self.B * np.cos(self.kx[1] * u))

    def cell_mean(self, x, y, s):
        """Mean over the ``s × s`` square centred on (x, y)."""
        def sinc(k):
            return np.sinc(k * s / 2 / np.pi)   # numpy's sinc is sin(πt)/(πt)
        u, v = x + self.Lx / 2, -y + self.Ly / 2
        return (self.A * np.cos(self.kx[0] * u) * sinc(self.kx[0]) * np.cos(self.ky * v) * sinc(self.ky)
                + self.B * np.cos(self.kx[1] * u) * sinc(self.kx[1]))

    def samples(self):
        r, c = np.mgrid[0:self.n, 0:self.m]
        return self((c - (self.m - 1) / 2) * self.d, -(r - (self.n - 1) / 2) * self.d)

    def spline_bound(self):
        """(5/384) d⁴ (max|∂x⁴h| + Λ max|∂y⁴h|) + Λ² · (float32 rounding of the stored samples)."""
        dx4 = self.A * self.kx[0] ** 4 + self.B * self.kx[1] ** 4
        dy4 = self.A * self.ky ** 4
        return 5 / 384 * self.d ** 4 * (dx4 + LAMBDA * dy4) + LAMBDA ** 2 * EPS32 / 2 * (self.A + self.B)

    def slope(self):
        return self.A * max(self.kx[0], self.ky) + self.B * self.kx[1]


def world_grid(shape, s):
    """World (x, y) of tile samples (i, j) = (j s, −i s), indices taken in [−N/2, N/2)."""
    n, m = shape
    ii = (np.arange(n) + n // 2) % n - n // 2
    jj = (np.arange(m) + m // 2) % m - m // 2
    return (jj * s)[None, :] + 0 * ii[:, None], (-ii * s)[:, None] + 0 * jj[None, :]


def write_catalogue(path: Path, height: str, albedo: str = '{ generator = "plain", colour = [0.5, 0.5, 0.5] }'):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'[F1]\ngroup = "rough"\nname = "from a file"\nheight = {height}\nalbedo = {albedo}\n')
    return path


# ------------------------------------------------------------------ write_surface + read back
def test_round_trip_same_spacing_is_the_stored_samples_mirror_tiled(tmp_path):
    f = EvenField(33, 41, 0.01)
    h = f.samples()
    alb = np.stack([np.full_like(h, 0.2), 0.5 + 5 * h, np.full_like(h, 0.7)], axis=-1)
    man = io.write_surface(tmp_path / "s", h, 0.01, "world", alb, source={"what": "test"})
    m = json.loads(man.read_text())
    assert m["format"] == io.SURFACE_FORMAT and m["shape"] == [33, 41] and m["source"] == {"what": "test"}
    shape = (60, 70)                       # larger than the map: mirror-tiled around it
    got = tx.height_file(shape, 0.01, None, path=str(man)).height
    # oracle: index the explicitly mirrored map ([h, h reversed], period 2n) at the tile's map indices
    ii = (np.arange(60) + 30) % 60 - 30 + 16
    jj = (np.arange(70) + 35) % 70 - 35 + 20
    ext = np.concatenate([h, h[::-1]], 0)
    ext = np.concatenate([ext, ext[:, ::-1]], 1).astype(np.float32)
    want = ext[np.mod(ii, 66)[:, None], np.mod(jj, 82)[None, :]]
    np.testing.assert_allclose(got, want, rtol=0, atol=EPS32 * np.abs(h).max())
    a = tx.albedo_file(shape, 0.01, None, None, path=str(man))
    ext_a = np.concatenate([alb, alb[::-1]], 0)
    ext_a = np.concatenate([ext_a, ext_a[:, ::-1]], 1).astype(np.float32)
    np.testing.assert_allclose(a, ext_a[np.mod(ii, 66)[:, None], np.mod(jj, 82)[None, :]], rtol=0, atol=EPS32)


def test_periodic_map_is_repeated_as_it_is(tmp_path):
    rng = np.random.default_rng(1)
    h = rng.standard_normal((9, 11))
    man = io.write_surface(tmp_path, h, 0.5, periodic=True)
    got = tx.height_file((30, 40), 0.5, None, path=str(man)).height
    ii = (np.arange(30) + 15) % 30 - 15 + 4
    jj = (np.arange(40) + 20) % 40 - 20 + 5
    np.testing.assert_allclose(got, h.astype(np.float32)[ii[:, None] % 9, jj[None, :] % 11], rtol=0,
                               atol=EPS32 * np.abs(h).max())


def test_half_spacing_within_the_spline_bound(tmp_path):
    f = EvenField(33, 41, 0.01)
    man = io.write_surface(tmp_path, f.samples(), 0.01)
    shape = (100, 120)                     # spacing 0.005: 0.5 × 0.6 world units, beyond the map
    got = tx.height_file(shape, 0.005, None, path=str(man)).height
    x, y = world_grid(shape, 0.005)
    err = np.abs(got - f(x, y)).max()
    bound = f.spline_bound()
    assert err <= bound, (err, bound)
    # the bound is sharp enough to see a placement half a map sample off
    assert bound < 0.05 * f.slope() * 0.005


def test_coarser_spacing_is_the_cell_mean_within_its_bound(tmp_path):
    f = EvenField(64, 80, 0.005, a=2, b=1, c=3)
    man = io.write_surface(tmp_path, f.samples(), 0.005)
    s = 0.0125                              # 2.5 map samples per tile sample
    shape = (40, 40)
    got = tx.height_file(shape, s, None, path=str(man)).height
    x, y = world_grid(shape, s)
    hxx = f.A * f.kx[0] ** 2 + f.B * f.kx[1] ** 2
    hyy = f.A * f.ky ** 2
    bound = f.d ** 2 / 8 * (hxx + hyy) + EPS32 * (f.A + f.B)
    err = np.abs(got - f.cell_mean(x, y, s)).max()
    assert err <= bound, (err, bound)
    # and it is a mean, not the point value: their difference is far above the bound
    assert np.abs(f(x, y) - f.cell_mean(x, y, s)).max() > 2 * bound


def test_physical_units_scale_lengths_and_heights(tmp_path):
    f = EvenField(21, 25, 0.01)
    h = f.samples()
    np.save(tmp_path / "world.npy", h)
    np.save(tmp_path / "um.npy", h * 1e4)           # 1 world unit = 10 mm = 1e4 µm
    kw = dict(map_spacing=0.01)
    a = tx.height_file((30, 30), 0.004, None, path=str(tmp_path / "world.npy"), **kw).height
    b = tx.height_file((30, 30), 0.004, None, path=str(tmp_path / "um.npy"), map_spacing=100.0, units="um",
                       world_unit_m=0.01).height
    c = tx.height_file((30, 30), 0.004, None, path=str(tmp_path / "um.npy"), map_spacing=0.1, units="mm",
                       world_unit_m=0.01).height / 1e3
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(c, a, rtol=1e-12, atol=1e-15)
    man = io.write_surface(tmp_path / "m", h * 1e4, 100.0, "um", world_unit_m=0.01)
    np.testing.assert_allclose(tx.height_file((30, 30), 0.004, None, path=str(man)).height, a,
                               rtol=0, atol=EPS32 * np.abs(h).max())


def test_png_height_and_srgb_albedo(tmp_path):
    rng = np.random.default_rng(3)
    codes = rng.integers(0, 65536, (7, 9)).astype(np.uint16)
    write_png(tmp_path / "h.png", codes)
    got = tx.height_file((7, 9), 1.0, None, path=str(tmp_path / "h.png"), map_spacing=1.0, z_step=2e-5).height
    want = codes.astype(np.float64) * 2e-5
    ii, jj = (np.arange(7) + 3) % 7 - 3 + 3, (np.arange(9) + 4) % 9 - 4 + 4
    np.testing.assert_allclose(got, want[ii[:, None], jj[None, :]], rtol=1e-12)
    rgb8 = rng.integers(0, 256, (7, 9, 3)).astype(np.uint8)
    write_png(tmp_path / "a.png", rgb8)
    got = tx.albedo_file((7, 9), 1.0, None, None, path=str(tmp_path / "a.png"), map_spacing=1.0)
    v = rgb8.astype(np.float64) / 255            # IEC 61966-2-1 decoding, by hand
    lin = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    np.testing.assert_allclose(got, lin[ii[:, None], jj[None, :]], atol=1e-9)


# ------------------------------------------------------------------ validation
def _bad(tmp_path: Path) -> dict[str, Path]:
    ok = EvenField(8, 8, 0.01).samples()
    np.save(tmp_path / "ok.npy", ok)
    np.save(tmp_path / "nan.npy", np.where(np.eye(8, dtype=bool), np.nan, ok))
    np.save(tmp_path / "cube.npy", np.zeros((4, 4, 4)))
    (tmp_path / "junk.exr").write_bytes(b"not an exr at all")
    (tmp_path / "junk.npy").write_bytes(b"\x93NUMPY garbage")
    write_png(tmp_path / "h8.png", np.zeros((8, 8), np.uint8))
    io.write_exr(tmp_path / "two.exr", {"A": ok, "B": ok})
    return {p.name: p for p in tmp_path.iterdir()}


@pytest.mark.parametrize("name, kw, needle", [
    ("missing.npy", {"map_spacing": 0.01}, r"\.path: .*missing\.npy: no such file"),
    ("junk.exr", {"map_spacing": 0.01}, r"\.path: .*junk\.exr: .*not a readable EXR"),
    ("junk.npy", {"map_spacing": 0.01}, r"\.path: .*junk\.npy: .*not a readable \.npy"),
    ("cube.npy", {"map_spacing": 0.01}, r"cube\.npy: expected a 2-D height map"),
    ("nan.npy", {"map_spacing": 0.01}, r"nan\.npy: 8 NaN or infinite"),
    ("ok.npy", {"map_spacing": 0.0}, r"\.map_spacing: expected a number > 0"),
    ("ok.npy", {"map_spacing": -1.0}, r"\.map_spacing: expected a number > 0"),
    ("ok.npy", {}, r"\.map_spacing: missing"),
    ("ok.npy", {"map_spacing": 0.01, "units": "inch"}, r"\.units: 'inch' is not one of"),
    ("ok.npy", {"map_spacing": 0.01, "units": "mm"}, r"\.world_unit_m: units 'mm' need"),
    ("ok.npy", {"map_spacing": 0.01, "world_unit_m": 0.01}, r"\.world_unit_m: only with physical units"),
    ("h8.png", {"map_spacing": 0.01, "z_step": 1.0}, r"h8\.png: a PNG height map must be 16-bit grey"),
    ("h8.png", {"map_spacing": 0.01}, r"\.z_step: .*needs z_step"),
    ("two.exr", {"map_spacing": 0.01}, r"\.channel: .*two\.exr: .*has \['A', 'B'\]"),
    ("ok.tif", {"map_spacing": 0.01}, r"unsupported height file type '\.tif'"),
])
def test_bad_height_files_name_the_file_or_key(tmp_path, name, kw, needle):
    files = _bad(tmp_path)
    with pytest.raises(ValueError, match=needle):
        tx.height_file((8, 8), 0.01, None, path=str(files.get(name, tmp_path / name)), **kw)


def test_bad_albedo_and_manifest(tmp_path):
    np.save(tmp_path / "grey.npy", np.full((6, 6), 0.5))
    with pytest.raises(ValueError, match=r"grey\.npy: expected an RGB albedo map"):
        tx.albedo_file((6, 6), 0.01, None, None, path=str(tmp_path / "grey.npy"), map_spacing=0.01)
    np.save(tmp_path / "neg.npy", np.full((6, 6, 3), -0.1))
    with pytest.raises(ValueError, match=r"neg\.npy: negative reflectance"):
        tx.albedo_file((6, 6), 0.01, None, None, path=str(tmp_path / "neg.npy"), map_spacing=0.01)
    man = io.write_surface(tmp_path / "s", np.zeros((6, 6)), 0.01)          # no albedo
    with pytest.raises(ValueError, match=r"surface manifest .*surface\.json has no albedo map"):
        tx.albedo_file((6, 6), 0.01, None, None, path=str(man))
    with pytest.raises(ValueError, match=r"\['map_spacing'\] are given by the surface manifest"):
        tx.height_file((6, 6), 0.01, None, path=str(man), map_spacing=0.01)
    m = json.loads(man.read_text())
    (tmp_path / "s" / "surface.json").write_text(json.dumps(dict(m, spacing=-1)))
    with pytest.raises(ValueError, match=r"surface\.json: spacing: expected a number > 0"):
        tx.height_file((6, 6), 0.01, None, path=str(man))
    (tmp_path / "s" / "surface.json").write_text(json.dumps(dict(m, shape=[7, 6])))
    with pytest.raises(ValueError, match=r"height\.exr: shape \(6, 6\) differs from the manifest's \(7, 6\)"):
        tx.height_file((6, 6), 0.01, None, path=str(man))
    nan = np.zeros((3, 3))
    nan[0, 0] = np.nan
    with pytest.raises(ValueError, match="height: 1 non-finite"):
        io.write_surface(tmp_path / "x", nan, 0.01)
    with pytest.raises(ValueError, match="spacing: expected a number > 0"):
        io.write_surface(tmp_path / "x", np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match="albedo: expected shape"):
        io.write_surface(tmp_path / "x", np.zeros((3, 3)), 1.0, albedo=np.zeros((3, 3)))
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------ catalogue
def test_catalogue_resolves_paths_against_its_own_folder(tmp_path, monkeypatch):
    f = EvenField(21, 21, 0.01)
    io.write_surface(tmp_path / "cat" / "maps", f.samples(), 0.01, albedo=np.full((21, 21, 3), 0.4))
    cat = write_catalogue(tmp_path / "cat" / "textures.toml", '{ generator = "file", path = "maps/surface.json" }',
                          '{ generator = "file", path = "maps/surface.json" }')
    monkeypatch.chdir(tmp_path)                     # not the catalogue's folder
    spec = tx.catalogue(cat)["F1"]
    assert spec.height["path"] == str((tmp_path / "cat" / "maps" / "surface.json").resolve())
    s = tx.make_surface(spec, (21, 21), 0.01, 0)
    h = f.samples()
    np.testing.assert_allclose(s.height[0, 0], h[10, 10] - h.min(), atol=EPS32 * 0.1)   # centre on the origin
    assert s.height.min() == 0.0
    np.testing.assert_allclose(s.albedo, 0.4, atol=1e-7)
    # heights keep their size: the tile's AASR is the map's, not a catalogue target
    assert aasr(*gradient_from_height(s.height, 0.01)) == pytest.approx(aasr(*gradient_from_height(h, 0.01)), rel=0.2)


def test_catalogue_aasr_optional_for_file_and_scales_when_given(tmp_path):
    f = EvenField(24, 24, 0.01)
    np.save(tmp_path / "h.npy", f.samples())
    cat = write_catalogue(tmp_path / "c.toml", '{ generator = "file", path = "h.npy", map_spacing = 0.01, '
                                               'periodic = true, aasr = 0.2 }')
    s = tx.make_surface(tx.catalogue(cat)["F1"], (24, 24), 0.01, 0)
    assert s.aasr() == pytest.approx(0.2, rel=1e-5)
    cat = write_catalogue(tmp_path / "d.toml", '{ generator = "fbm", wavelength_min = 0.03, wavelength_max = 0.1 }')
    with pytest.raises(ValueError, match=r"\[F1\]\.height\.aasr"):
        tx.catalogue(cat)


def test_catalogue_rejects_a_bad_file_when_loaded(tmp_path):
    np.save(tmp_path / "h.npy", np.full((8, 8), np.nan))
    cat = write_catalogue(tmp_path / "c.toml", '{ generator = "file", path = "h.npy", map_spacing = 0.01 }')
    with pytest.raises(ValueError, match=r"c\.toml: \[F1\]\.height\.path: .*h\.npy: 64 NaN"):
        tx.catalogue(cat)
    cat = write_catalogue(tmp_path / "e.toml", '{ generator = "file", path = "nope.exr", map_spacing = 0.01 }')
    with pytest.raises(ValueError, match=r"e\.toml: \[F1\]\.height\.path: .*nope\.exr: no such file"):
        tx.catalogue(cat)
    cat = write_catalogue(tmp_path / "f.toml", '{ generator = "file", path = "h.npy", spacing = 0.01 }')
    with pytest.raises(ValueError, match=r"\[F1\]\.height: unknown key\(s\) \['spacing'\]"):
        tx.catalogue(cat)


# ------------------------------------------------------------------ a render of a file texture
RIG = """
name = "filetex"
textures = ["F1"]
image_size = [16, 16]
footprint = 0.02
distances = { A = 1.0 }
camera = "orthographic"
elevation_deg = 55.0
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [0.0]
reference_tilts_deg = [10.0]
spp = 4
truth_samples = 2
mesh_oversampling = 2
margin = 0.06
seed = 0
"""


def mesh_footprint_means(v: np.ndarray, per_pixel: int) -> np.ndarray:
    """Footprint means of the rig's mesh over square pixels of ``per_pixel`` × ``per_pixel`` cells, from
    the heights ``v`` at the vertices: two triangles per cell split along (i, j)–(i+1, j+1), so a cell's
    mean is (2 h00 + h01 + h10 + 2 h11)/6 (each triangle's mean is the mean of its corners)."""
    cell = (2 * v[:-1, :-1] + v[:-1, 1:] + v[1:, :-1] + 2 * v[1:, 1:]) / 6
    h, w = cell.shape[0] // per_pixel, cell.shape[1] // per_pixel
    return cell.reshape(h, per_pixel, w, per_pixel).mean(axis=(1, 3))


@pytest.mark.render
def test_file_texture_renders_and_its_truth_is_the_resampled_map(tmp_path, llvm):
    from pbrtex import renderjobs
    from pbrtex.rig import load_rig

    # a map coarser than the mesh (0.02 vs 0.01) covering the 0.32-unit view; the margins are mirrored
    f = EvenField(21, 21, 0.02, A=0.01, B=0.005, a=2, b=3, c=4)
    io.write_surface(tmp_path / "maps", f.samples(), 0.02, albedo=np.full((21, 21, 3), 0.5))
    write_catalogue(tmp_path / "textures.toml", '{ generator = "file", path = "maps/surface.json" }',
                    '{ generator = "file", path = "maps/surface.json" }')
    # the rig names its catalogue (relative to the rig file)
    (tmp_path / "rig.toml").write_text(RIG + 'catalogue = "textures.toml"\n')
    rig = load_rig(tmp_path / "rig.toml")
    out = tmp_path / "ds"
    renderjobs.render_dataset(rig, out, variant="llvm_ad_rgb", progress=False)
    ds = datasets.load(out)
    ds.verify()
    img = ds.image("F1", "A", 0.0)
    assert np.all(np.isfinite(img)) and img.min() > 0
    truth = np.asarray(ds.truth("F1", "A", "height"), np.float64)
    # oracle: the footprint mean of the mesh through the analytic heights at the vertices
    # (j s, −i s), s = 0.01; two triangles per cell split along (i, j)–(i+1, j+1): cell mean
    # (2 h00 + h01 + h10 + 2 h11)/6; a 0.02 pixel covers 2 × 2 cells, pixel (0, 0) at the top left
    s, H = 0.01, 16
    i = np.arange(-H, H + 1)                            # vertex rows/cols spanning the view
    X, Y = np.meshgrid(i * s, -i * s)
    want = mesh_footprint_means(f(X, Y), 2)
    d = truth - want
    # tile = spline of the map (bound) ; orthographic footprint means exact; float32 tile and EXR
    bound = f.spline_bound() + 4 * EPS32 * (f.A + f.B)
    assert np.ptp(d) <= 2 * bound, (np.ptp(d), bound)


def skewed_bumps(n: int, seed: int, width: float = 2.5) -> np.ndarray:
    """A non-symmetric height map (map samples): positive Gaussian bumps at random places (a skewed height
    distribution, no symmetry of its own), amplitude 0.01 world units, ``width`` samples wide."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:n, 0:n].astype(np.float64)
    h = np.zeros((n, n))
    for _ in range(n * n // 40):
        r0, c0 = rng.uniform(-2, n + 1, 2)
        h += rng.uniform(0.3, 1.0) * np.exp(-((r - r0) ** 2 + (c - c0) ** 2) / (2 * width ** 2))
    return 0.01 * h / h.max()


@pytest.mark.render
def test_cli_renders_a_file_texture_of_the_rigs_catalogue(tmp_path, monkeypatch, llvm):
    """``pbrtex render RIG --out OUT`` with a rig whose catalogue holds a file texture: the truth height is
    the footprint mean of the mesh through the file's own heights (the map at the mesh spacing, its samples on
    the mesh vertices: odd size, centre on the axis), up to a constant (the tile's height origin).

    Bound: the map is stored in float32 (EXR), the tile and the truth map are float32 again, each rounding
    at most eps32/2 of max|h| (the tile's shift of origin at most doubles it): |truth − (want + c)| ≤
    4·eps32·max|h| per pixel, so the spread of the difference is at most twice that.  A tile sampled half
    a map sample off, or mirrored or flipped, misses by ~1e-3 (the bumps' slope × 0.005)."""
    import hashlib

    from pbrtex.cli import main

    n = 41                                            # 0.4 units at 0.01: covers the 0.32-unit view
    h = skewed_bumps(n, seed=7)
    io.write_surface(tmp_path / "maps", h, 0.01, albedo=np.full((n, n, 3), 0.5))
    cat = write_catalogue(tmp_path / "cat" / "textures.toml", '{ generator = "file", path = "../maps/surface.json" }',
                          '{ generator = "file", path = "../maps/surface.json" }')
    rig = tmp_path / "rig.toml"
    rig.write_text(RIG + 'catalogue = "cat/textures.toml"\n')
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["render", str(rig), "--out", str(out), "--quiet", "--workers", "1"])
    assert res.exit_code == 0, res.output
    ds = datasets.load(out)
    ds.verify()
    m = ds.manifest
    assert ds.textures == ["F1"] and ds.group("F1") == "rough"
    assert m["catalogue"] == {"path": str(cat.resolve()), "sha256": hashlib.sha256(cat.read_bytes()).hexdigest(),
                              "packaged": False}
    truth = np.asarray(ds.truth("F1", "A", "height"), np.float64)
    # vertices of the view: x = j·0.01, j = −16..16 -> map columns j + 20 (map centre (n − 1)/2 = 20 on the axis)
    v = h.astype(np.float32).astype(np.float64)[4:37, 4:37]
    d = truth - mesh_footprint_means(v, 2)
    bound = 4 * EPS32 * h.max()
    assert np.ptp(d) <= 2 * bound, (np.ptp(d), bound)
    off = truth - mesh_footprint_means(h[3:36, 4:37], 2)          # one map row off: far outside the bound
    assert np.ptp(off) > 100 * bound
    # the same render through --catalogue (relative to the current folder) instead of the rig key
    rig2 = tmp_path / "rig2.toml"
    rig2.write_text(RIG)
    out2 = tmp_path / "out2"
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(main, ["render", str(rig2), "--out", str(out2), "--quiet", "--workers", "1",
                                    "--catalogue", "cat/textures.toml"])
    assert res.exit_code == 0, res.output
    assert [r["sha256"] for r in datasets.load(out2).manifest["files"]] == [r["sha256"] for r in m["files"]]
    # without a catalogue the rig reads the packaged one, which has no F1: a one-line error naming the key
    res = CliRunner().invoke(main, ["render", str(rig2), "--out", str(tmp_path / "out3")])
    assert res.exit_code == 2 and "textures: unknown texture id(s) ['F1'] in the packaged catalogue" in res.output
    assert not (tmp_path / "out3").exists()


# ------------------------------------------------------------------ pbrtex surface
def test_cli_surface_writes_what_the_file_generators_read(exact_dataset, tmp_path):
    from pbrtex.cli import main

    out = tmp_path / "rec"
    res = CliRunner().invoke(main, ["surface", str(exact_dataset), "--texture", "T1", "--distance", "A",
                                    "--out", str(out)])
    assert res.exit_code == 0, res.output
    m = io.read_surface_manifest(out / "surface.json")
    assert m["shape"] == (48, 48) and m["spacing"] == pytest.approx(0.01) and m["units"] == "world"
    assert m["source"]["texture"] == "T1" and m["source"]["distance"] == "A"
    ds = datasets.load(exact_dataset)
    # albedo: CPS of the exact images gives |B_c| = ρ_c |mean n̂| (ρ constant per pixel); E = π, so the
    # reflectance is that; |mean n̂| ≥ 1 − 1e-3 for the fixture's slopes within a pixel
    alb = io.read_exr(out / "albedo.exr")
    np.testing.assert_allclose(alb, ds.truth("T1", "A", "albedo"), rtol=1e-3)
    # heights: the footprint-mean truth up to a constant, to the integrator's accuracy (the cubic
    # stencil's amplitude factor g4 >= 0.998 at the fixture's <= 0.52 rad per pixel: 0.2 % of the RMS)
    h = io.read_exr(out / "height.exr", "Z").astype(np.float64)
    t = np.asarray(ds.truth("T1", "A", "height"), np.float64)
    e = (h - h.mean()) - (t - t.mean())
    assert np.sqrt(np.mean(e ** 2)) <= 0.002 * t.std()
    # the generators read it back: at the written spacing on the view's own pixel centres
    # (even size: the map's samples sit at odd multiples of half a pixel, the rig's mesh at 0.005)
    got = tx.height_file((96, 96), 0.005, None, path=str(out / "surface.json")).height
    ii = (np.arange(96) + 48) % 96 - 48                  # tile rows; map row r at −(r − 23.5)·0.01 = −ii·0.005
    sel = (ii % 2 == 1) & (np.abs(ii) <= 47)
    r = (ii[sel] + 47) // 2
    np.testing.assert_allclose(got[np.ix_(sel, sel)], h[np.ix_(r, r)], rtol=0, atol=1e-12)
    bad = CliRunner().invoke(main, ["surface", str(exact_dataset), "--texture", "T9", "--distance", "A",
                                    "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "--texture: 'T9'" in bad.output
