"""Shared test fixtures.

``exact_dataset`` / :func:`make_exact_dataset`
    A small dataset in the docs/DESIGN.md §3 layout whose images are *exact*
    footprint means of ``ρ n̂ · L`` over a Lambertian, shadow-free surface
    that is **finer than every camera pixel**, so that the prediction's own
    model (a near pixel is uniform) is not built into the data.

    The surface (:class:`FixtureSurface`) is a smooth periodic sum of
    sinusoids, sampled as flat facets ``FACETS_PER_A`` (4) times finer than
    the pixel of distance A along each axis: facet ``(i, j)`` has the
    analytic gradient, height and normal at its centre.  The albedo is
    constant over each A pixel (a smooth colour field sampled at the A pixel
    centre), so the ``ρ_c n̂`` of an A pixel are parallel in the three
    channels and photometric stereo at A recovers ``B_c`` exactly.  A camera
    at ratio ``k`` has pixels of ``4k`` facets (A 4, B 6, C 8: integers), so
    every image value is an exact block mean of facet values — the
    footprint mean of ``ρ_c n̂`` dotted with the light (docs/DESIGN.md §2,
    irradiance ``E = π``) — and the truth maps are the footprint means of
    ``p, q, ρ, h`` and the normalised mean of ``n̂``.  Slopes stay below
    ``tan 55°``, so no facet is ever in attached shadow; there are no cast
    shadows by construction.

    What follows (and what the tests check, tests/test_evaluation.py,
    tests/test_predict.py):

    * integer ratio (A→C, ``k = 2``): a C pixel is exactly the mean of 2 × 2
      A pixels, so the direct prediction from A is exact up to float32
      storage of the images;
    * ratio 1.5 (A→B): a B pixel covers half of some A pixels, inside which
      the radiance varies; the box weights treat it as uniform.  To first
      order the error of far pixel ``(I, J)`` is
      ``(σ_I ∂f/∂r + σ_J ∂f/∂c) / 12`` (``σ = +1`` for even, ``−1`` for odd
      indices; ``∂f/∂r, ∂f/∂c`` the radiance derivatives in A pixels on the
      half-covered A pixels, area-weighted: :func:`box_error_1_5` has the
      exact weights) minus a mixed term ``σ_I σ_J ∂²f/∂r∂c / (64·2.25)`` on
      the quarter-covered corner pixel; the second-order terms in
      ``∂²f/∂r²`` cancel (half a pixel holds half its second moment), the
      next are of relative size ``(ω a)²/48``: ≲ 0.6 % for the surface's
      waves (``ω a`` ≤ 0.52 rad per A pixel), ≲ 2.3 % for the second
      harmonic of ``n̂ · L``.  :func:`box_error_1_5` evaluates it from the
      analytic surface;
    * ratio 4/3 (B→C): not exact either.

    Default rig: ``size = 48`` pixels, ratios A : B : C = 1 : 1.5 : 2, so the
    prediction A→B is 32 × 32 pixels at offset (8, 8) in B, A→C 24 × 24 at
    (12, 12) in C and B→C 36 × 36 at (6, 6) in C.  Photometric tilts
    0/90/180/270, test tilts every 30°, reference tilts 10/100/190/280, all at
    elevation 55°.  Textures T1 (isotropic), T2 (directional), T3 (rough).

``variant``
    Mitsuba variant for the render physics tests, parametrised over
    ``llvm_ad_rgb`` (skipped without a usable LLVM ≥ 16) and ``scalar_rgb``
    (what users without LLVM get).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
import pytest

from pbrtex import io
from pbrtex.conventions import light_vector, normal_from_gradient
from pbrtex.datasets import FORMAT, image_relpath, truth_relpath

ELEVATION_DEG = 55.0
PHOTOMETRIC_TILTS = (0, 90, 180, 270)
TEST_TILTS = tuple(range(0, 360, 30))
REFERENCE_TILTS = (10, 100, 190, 280)
RATIOS = {"A": 1.0, "B": 1.5, "C": 2.0}
GROUPS = {"T1": "isotropic", "T2": "directional", "T3": "rough"}
FACET = 0.01        # world units per pixel at distance A
FACETS_PER_A = 4    # surface facets per A pixel along each axis
PERIOD_A = 96       # surface period in A pixels (= size · max ratio for the default size 48)


@dataclass(frozen=True)
class FixtureSurface:
    """A smooth periodic height field ``h = Σ a_k sin(k_x x + k_y y + φ_k)`` with an albedo
    constant over each A pixel (world units; x = +col, y = −row, A pixel (0, 0) at the origin's
    lower-right: its centre is (FACET/2, −FACET/2))."""

    waves: tuple[tuple[float, float, float, float], ...]   # (k_x, k_y, amplitude, phase)
    base: tuple[float, float, float]
    tint: tuple[float, float, float]
    albedo_freq: tuple[int, int]

    @property
    def period(self) -> float:
        return PERIOD_A * FACET

    def gradient(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = np.zeros(np.broadcast(x, y).shape)
        q = np.zeros_like(p)
        for kx, ky, amp, ph in self.waves:
            c = np.cos(kx * x + ky * y + ph)
            p = p + amp * kx * c
            q = q + amp * ky * c
        return p, q

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        h = np.zeros(np.broadcast(x, y).shape)
        for kx, ky, amp, ph in self.waves:
            h = h + amp * np.sin(kx * x + ky * y + ph)
        return h

    def albedo(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(..., 3): the smooth colour field at the centre of the A pixel containing (x, y)."""
        xc = (np.floor(x / FACET) + 0.5) * FACET
        yc = (np.floor(y / FACET) + 0.5) * FACET
        fx, fy = self.albedo_freq
        u = 2 * np.pi * (xc / self.period * fx + yc / self.period * fy)
        return np.asarray(self.base) * (1.0 + 0.2 * np.sin(u)[..., None] * np.asarray(self.tint))

    def radiance(self, x: np.ndarray, y: np.ndarray, light: np.ndarray) -> np.ndarray:
        """(..., 3): ``ρ_c n̂ · L`` at (x, y) (irradiance π: a white facet facing the light is 1)."""
        p, q = self.gradient(x, y)
        return self.albedo(x, y) * (normal_from_gradient(p, q) @ np.asarray(light))[..., None]


def fixture_surface(group: str, seed: int) -> FixtureSurface:
    """The surface of one fixture texture (same draws for every size)."""
    rng = np.random.default_rng(seed)
    period = PERIOD_A * FACET
    if group == "isotropic":
        freqs = [(rng.integers(1, 6), rng.integers(-5, 6), 0.12) for _ in range(4)]
    elif group == "directional":
        freqs = [(8, 0, 0.3), (1, 2, 0.03)]
    else:  # rough: steeper, many directions, still < tan 55° in every direction
        freqs = [(rng.integers(2, 9), rng.integers(-8, 9), 0.16) for _ in range(5)]
    waves = []
    for fx, fy, slope in freqs:
        kx, ky = 2 * np.pi * fx / period, 2 * np.pi * fy / period
        waves.append((kx, ky, slope / np.hypot(kx, ky), rng.uniform(0, 2 * np.pi)))
    base = tuple(rng.uniform(0.3, 0.8, 3))
    return FixtureSurface(tuple(waves), base, (1.0, -0.5, 0.3), (int(rng.integers(1, 4)), int(rng.integers(1, 4))))


def exact_surfaces(groups: Mapping[str, str] = GROUPS) -> dict[str, FixtureSurface]:
    """texture -> the :class:`FixtureSurface` that :func:`make_exact_dataset` renders for it."""
    return {tex: fixture_surface(group, seed=100 + ti) for ti, (tex, group) in enumerate(groups.items())}


def facet_centres(n: int) -> tuple[np.ndarray, np.ndarray]:
    """World (x, y) of the centres of an n × n grid of facets starting at the origin."""
    s = FACET / FACETS_PER_A
    j, i = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    return j * s, -i * s


def block_mean(a: np.ndarray, b: int) -> np.ndarray:
    """Mean over non-overlapping b × b blocks of the first two axes."""
    n = a.shape[0] // b
    return a.reshape(n, b, n, b, *a.shape[2:]).mean(axis=(1, 3))


def box_error_1_5(field: Callable[[np.ndarray, np.ndarray], np.ndarray], n_far: int, off_a: int = 0) -> np.ndarray:
    """First-order error (box prediction − truth) of area-averaging A-pixel means at ratio 1.5.

    Far pixel ``(I, J)`` covers A pixels ``[1.5 I, 1.5 I + 1.5)`` along each axis, counted from
    A pixel ``off_a`` of the surface.  ``field(x, y) -> (..., C)`` is smooth inside each A pixel
    (e.g. :meth:`FixtureSurface.radiance` for one light: the albedo is constant there).  From
    the Taylor expansion inside the partly covered A pixels (module docstring): with
    ``σ = +1`` for even and ``−1`` for odd far indices, ``h`` the half-covered and ``u`` the
    fully covered A pixel of the footprint along an axis and derivatives in A pixels,

        ε = [σ_I (f_r(h, u) + f_r(h, h)/2) + σ_J (f_c(u, h) + f_c(h, h)/2)] / (8 · 2.25)
            − σ_I σ_J f_rc(h, h) / (64 · 2.25)

    (area weights 1 and ½ across the axis, first moments ∓⅛ on the half pixel, ¼ × ¼ … on the
    corner).  Derivatives by central differences (step 10⁻³ A pixel) of ``field`` at the A pixel
    centres.  Returns (n_far, n_far, C).
    """
    idx = np.arange(n_far)
    half = off_a + 3 * (idx // 2) + 1                                  # A pixel 3m + 1, for I = 2m and 2m + 1
    full = off_a + np.where(idx % 2 == 0, 3 * (idx // 2), 3 * (idx // 2) + 2)
    sign = np.where(idx % 2 == 0, 1.0, -1.0)

    def f(r, c):  # the field at A-pixel coordinates (row r, col c; pixel i spans [i, i + 1))
        return np.asarray(field(c * FACET, -r * FACET), dtype=np.float64)

    e = 1e-3

    def f_r(r, c):
        return (f(r + e, c) - f(r - e, c)) / (2 * e)

    def f_c(r, c):
        return (f(r, c + e) - f(r, c - e)) / (2 * e)

    def f_rc(r, c):
        return (f(r + e, c + e) - f(r + e, c - e) - f(r - e, c + e) + f(r - e, c - e)) / (4 * e * e)

    hr, hc = half[:, None] + 0.5, half[None, :] + 0.5
    ur, uc = full[:, None] + 0.5, full[None, :] + 0.5
    s_r, s_c = sign[:, None, None], sign[None, :, None]
    row = s_r * (f_r(hr, uc) + 0.5 * f_r(hr, hc))
    col = s_c * (f_c(ur, hc) + 0.5 * f_c(hr, hc))
    return (row + col) / (8 * 2.25) - s_r * s_c * f_rc(hr, hc) / (64 * 2.25)


def make_exact_dataset(root: Path, *, size: int = 48,
                       distances: Sequence[str] | Mapping[str, Sequence[str]] = ("A", "B", "C"),
                       groups: Mapping[str, str] = GROUPS, truth: bool = True, rho_normal: bool = False) -> Path:
    """Write the exact dataset described in the module docstring under ``root``.

    ``distances`` is a tuple of labels for every texture or a mapping
    texture → labels (e.g. to give one texture no distance C).  The surface
    is the same for every ``size`` (period ``PERIOD_A`` A pixels, tiled when
    the farthest view is larger); the camera at ratio ``k`` sees the central
    ``size · k`` A pixels of a ``size · max k`` square.
    ``rho_normal``
    adds the ``rho_normal`` truth maps (the exact ``B_c`` the images are made
    from) and a ``truth_error`` of zeros, as a render with the exact truth has;
    without it the dataset looks like one rendered before the exact truth.
    """
    root = Path(root)
    kmax = max(RATIOS.values())
    n_a = int(round(size * kmax))                      # A pixels across the surface square
    n = n_a * FACETS_PER_A                             # facets across
    tilts = sorted(set(PHOTOMETRIC_TILTS) | set(TEST_TILTS) | set(REFERENCE_TILTS))
    elev = np.radians(ELEVATION_DEG)
    x, y = facet_centres(n)
    records = []
    textures = {}
    for tex, surf in exact_surfaces(groups).items():
        group = groups[tex]
        textures[tex] = {"group": group}
        p, q = surf.gradient(x, y)
        assert np.hypot(p, q).max() < np.tan(elev), "fixture surface would self-shadow"
        fields = {"p": p, "q": q, "height": surf.height(x, y), "albedo": surf.albedo(x, y)}
        nhat = normal_from_gradient(p, q)
        rho_n = fields["albedo"][..., :, None] * nhat[..., None, :]       # (n, n, 3ch, 3xyz)
        labels = distances[tex] if isinstance(distances, Mapping) else distances
        for d in labels:
            k = RATIOS[d]
            b = k * FACETS_PER_A                        # facets per pixel at d
            assert b == int(b), f"ratio {k}: a pixel must hold a whole number of facets"
            b = int(b)
            off = (n - size * b) // 2
            assert (n - size * b) % 2 == 0

            def fmean(a: np.ndarray) -> np.ndarray:
                return block_mean(a[off:off + size * b, off:off + size * b], b)

            bvec = fmean(rho_n)                                                  # (H, W, 3ch, 3xyz)
            meta = {"texture": tex, "group": group, "distance": d, "camera_distance": k,
                    "footprint": k * FACET}
            for t in tilts:
                L = light_vector(np.radians(t), elev)
                img = np.einsum("hwcx,x->hwc", bvec, L)
                rel = image_relpath(tex, d, elev, np.radians(t))
                io.write_exr(root / rel, {"RGB": img})
                roles = [r for r, s in (("photometric", PHOTOMETRIC_TILTS), ("test", TEST_TILTS),
                                        ("reference", REFERENCE_TILTS)) if t in s]
                records.append({"path": rel, "kind": "image", **meta, "elevation_deg": ELEVATION_DEG,
                                "tilt_deg": float(t), "roles": roles})
            if not truth:
                continue
            mean_n = fmean(nhat)
            maps = {
                "height": {"Z": fmean(fields["height"])},
                "gradient": {"p": fmean(p), "q": fmean(q)},
                "albedo": {"RGB": fmean(fields["albedo"])},
                "normal": dict(zip("XYZ", np.moveaxis(mean_n / np.linalg.norm(mean_n, axis=-1, keepdims=True), -1, 0))),
            }
            if rho_normal:
                maps["rho_normal"] = {f"{c}.{a}": bvec[..., ci, ai] for ci, c in enumerate("RGB")
                                      for ai, a in enumerate("XYZ")}
            for name, ch in maps.items():
                rel = truth_relpath(tex, d, name)
                io.write_exr(root / rel, ch)
                records.append({"path": rel, "kind": "truth", "name": name, **meta})
            for t in tilts:
                rel = truth_relpath(tex, d, "lit", elev, np.radians(t))
                io.write_exr(root / rel, {"Y": np.ones((size, size))})
                records.append({"path": rel, "kind": "truth", "name": "lit", **meta,
                                "elevation_deg": ELEVATION_DEG, "tilt_deg": float(t)})
    for r in records:
        r["sha256"] = io.sha256_file(root / r["path"])
    manifest = {"format": FORMAT, "source": "test-fixture",
                "config": {"irradiance": float(np.pi), "size": size, "ratios": RATIOS, "facet": FACET,
                           "facets_per_a_pixel": FACETS_PER_A},
                "seeds": {}, "versions": {}, "variant": None, "textures": textures, "files": records}
    if rho_normal and truth:
        zero = {"median": 0.0, "p99": 0.0, "rms": 0.0, "max": 0.0, "sampled_fraction": 0.0}
        manifest["truth_error"] = {k: {d: dict(zero) for d in RATIOS} for k in
                                   ("height", "gradient", "normal", "albedo", "rho_normal", "lit")}
    io.write_json(root / "manifest.json", manifest)
    return root


@pytest.fixture(scope="session", autouse=True)
def _private_cache_folder(tmp_path_factory):
    """Every ``pbrtex evaluate`` of the suite (in-process or a subprocess) caches in a folder of its
    own, never in the user's cache folder: ``$PBRTEX_CACHE_DIR`` (tests of the default folder
    override or remove it themselves)."""
    import os

    old = os.environ.get("PBRTEX_CACHE_DIR")
    os.environ["PBRTEX_CACHE_DIR"] = str(tmp_path_factory.mktemp("pbrtex-cache"))
    yield
    if old is None:
        os.environ.pop("PBRTEX_CACHE_DIR", None)
    else:
        os.environ["PBRTEX_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def exact_dataset(tmp_path_factory) -> Path:
    """Path of the exact A/B/C dataset with truth (read-only: do not modify)."""
    return make_exact_dataset(tmp_path_factory.mktemp("exact") / "ds")


@pytest.fixture(scope="session")
def exact_dataset_ab(tmp_path_factory) -> Path:
    """Like ``exact_dataset`` but with distances A and B only and no truth."""
    return make_exact_dataset(tmp_path_factory.mktemp("exact_ab") / "ds", distances=("A", "B"), truth=False)


@pytest.fixture
def llvm():
    """Select Mitsuba's ``llvm_ad_rgb`` variant for the test, or skip it if no usable LLVM.

    Rendering test modules use it through ``pytestmark`` or as a fixture argument
    (per test, so that a module mixing it with ``variant`` gets the variant it asks for).
    Selecting the variant early also initialises Dr.Jit's LLVM backend in this
    process before any test points ``DRJIT_LIBLLVM_PATH`` elsewhere (it is read
    once, on first use).
    """
    from pbrtex import render as R

    ok, msg = R.llvm_status()
    if not ok:
        pytest.skip(f"llvm_ad_rgb unusable here: {msg}")
    R.select_variant("llvm_ad_rgb")


#: The variants the render physics tests run under (LLVM first: it initialises Dr.Jit's LLVM
#: backend before any test points DRJIT_LIBLLVM_PATH elsewhere).
VARIANTS = ("llvm_ad_rgb", "scalar_rgb")


@pytest.fixture(scope="module", params=VARIANTS)
def variant(request) -> str:
    """Each Mitsuba variant a user can get, selected for the module's tests (Mitsuba's own tests
    parametrise over variants the same way).  ``llvm_ad_rgb`` is skipped without a usable
    LLVM ≥ 16; ``scalar_rgb`` always runs.  Objects of one variant cannot be used in the other:
    fixtures that build scenes must depend on this one.  Afterwards ``llvm_ad_rgb`` is selected
    again where usable (what the other modules expect)."""
    from pbrtex import render as R

    if request.param == "llvm_ad_rgb":
        ok, msg = R.llvm_status()
        if not ok:
            pytest.skip(f"llvm_ad_rgb unusable here: {msg}")
    R.select_variant(request.param)
    yield request.param
    if request.param != "llvm_ad_rgb" and R.llvm_status()[0]:
        R.select_variant("llvm_ad_rgb")


def smooth_tile(n: int = 160, s: float = 0.005, seed: int = 4, speckle: bool = True):
    """A render tile (:class:`pbrtex.render.HeightTile`): a periodic sum of three sinusoids whose slopes
    stay below tan 55° (no attached or cast shadow at elevation 55°), with an albedo of one chromaticity
    (the CPS relighting is exact): a grey speckle per sample (``speckle``) or a smooth grey modulation.
    Heights have mean 0."""
    from pbrtex import render as R

    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    x, y = j * s, -i * s
    per = n * s
    h, p, q = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    for fx, fy in ((2, 1), (-1, 3), (4, 2)):
        kx, ky = 2 * np.pi * fx / per, 2 * np.pi * fy / per
        amp = 0.12 / np.hypot(kx, ky)
        ph = rng.uniform(0, 2 * np.pi)
        h += amp * np.sin(kx * x + ky * y + ph)
        p += amp * kx * np.cos(kx * x + ky * y + ph)
        q += amp * ky * np.cos(kx * x + ky * y + ph)
    assert np.hypot(p, q).max() < np.tan(np.radians(ELEVATION_DEG)), "fixture surface would self-shadow"
    if speckle:
        grey = 1.0 + 0.4 * rng.uniform(-1, 1, (n, n, 1))
    else:
        grey = 1.0 + 0.3 * (np.sin(2 * np.pi * 3 * j / n + 1.0) * np.cos(2 * np.pi * 2 * i / n))[..., None]
    alb = np.clip(np.array([0.55, 0.45, 0.3]) * grey, 0, 1)
    return R.HeightTile((h - h.mean()).astype(np.float32), alb.astype(np.float32), s)


@pytest.fixture(scope="module")
def cluster():
    """A client of a dask ``LocalCluster`` on loopback: 2 worker processes with one thread each (one per
    test module that uses it; skipped without dask.distributed)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, silence_logs=40) as c, \
            distributed.Client(c, set_as_default=False) as client:
        yield client
