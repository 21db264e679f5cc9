"""Shared test fixtures.

``exact_dataset`` / :func:`make_exact_dataset`
    A small dataset in the DESIGN §3 layout whose images are *exact*
    footprint means of a Lambertian, shadow-free surface, so CPS, relighting
    and direct prediction from distance A reproduce the test images up to
    float32 rounding.

    The surface is a grid of flat facets, one per pixel of distance A
    (``facet`` world units), with gradient, albedo and height sampled from a
    smooth periodic field at the facet centres.  A camera at distance label
    ``d`` with ratio ``k = d/d_A`` sees the central ``size·k`` facets; its
    pixel ``i`` covers facets ``[off + k·i, off + k·(i+1))`` with exact
    area-overlap weights.  Every pixel value is therefore the footprint mean
    of ``ρ_c n̂`` dotted with the light (DESIGN §2, irradiance ``E = π``), and
    the truth maps are the footprint means of ``p, q, ρ, h`` and the normalised
    mean of ``n̂``.  Slopes stay below ``tan 55°``, so no facet is ever in
    attached shadow; there are no cast shadows by construction.

    Default rig: ``size = 48`` pixels, ratios A : B : C = 1 : 1.5 : 2, so the
    prediction A→B is 32 × 32 pixels at offset (8, 8) in B, A→C 24 × 24 at
    (12, 12) in C and B→C 36 × 36 at (6, 6) in C.  Photometric tilts
    0/90/180/270, test tilts every 30°, reference tilts 10/100/190/280, all at
    elevation 55°.  Textures T1 (isotropic), T2 (directional), T3 (rough).
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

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
FACET = 0.01  # world units per facet (= per pixel at distance A)


def _overlap(n_far: int, n_facets: int, k: float, off: float) -> np.ndarray:
    """(n_far, n_facets) area weights of far pixel i over facet j (rows sum to 1)."""
    lo = off + k * np.arange(n_far)[:, None]
    hi = lo + k
    j = np.arange(n_facets)[None, :]
    w = np.clip(np.minimum(hi, j + 1) - np.maximum(lo, j), 0.0, None)
    return w / k


def _surface(kind: str, n: int, seed: int) -> dict[str, np.ndarray]:
    """Facet fields on an n × n grid: p, q, height, albedo (n, n, 3)."""
    rng = np.random.default_rng(seed)
    j, i = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    x, y = j * FACET, -i * FACET
    period = n * FACET
    h = np.zeros((n, n))
    p = np.zeros((n, n))
    q = np.zeros((n, n))
    if kind == "isotropic":
        waves = [(rng.integers(1, 6), rng.integers(-5, 6), 0.12) for _ in range(4)]
    elif kind == "directional":
        waves = [(8, 0, 0.3), (1, 2, 0.03)]
    else:  # rough: steeper, many directions, still < tan 55° in every direction
        waves = [(rng.integers(2, 9), rng.integers(-8, 9), 0.16) for _ in range(5)]
    for fx, fy, slope in waves:
        kx, ky = 2 * np.pi * fx / period, 2 * np.pi * fy / period
        amp = slope / np.hypot(kx, ky)
        ph = rng.uniform(0, 2 * np.pi)
        arg = kx * x + ky * y + ph
        h += amp * np.sin(arg)
        p += amp * kx * np.cos(arg)
        q += amp * ky * np.cos(arg)
    base = rng.uniform(0.3, 0.8, 3)
    u = 2 * np.pi * (x / period * rng.integers(1, 4) + y / period * rng.integers(1, 4))
    albedo = base[None, None, :] * (1.0 + 0.2 * np.sin(u)[..., None] * np.array([1.0, -0.5, 0.3]))
    assert np.hypot(p, q).max() < np.tan(np.radians(ELEVATION_DEG)), "fixture surface would self-shadow"
    return {"p": p, "q": q, "height": h, "albedo": albedo}


def make_exact_dataset(root: Path, *, size: int = 48,
                       distances: Sequence[str] | Mapping[str, Sequence[str]] = ("A", "B", "C"),
                       groups: Mapping[str, str] = GROUPS, truth: bool = True, rho_normal: bool = False) -> Path:
    """Write the exact dataset described in the module docstring under ``root``.

    ``distances`` is a tuple of labels for every texture or a mapping
    texture → labels (e.g. to give one texture no distance C).  ``rho_normal``
    adds the ``rho_normal`` truth maps (the exact ``B_c`` the images are made
    from) and a ``truth_error`` of zeros, as a render with the exact truth has;
    without it the dataset looks like one rendered before the exact truth.
    """
    root = Path(root)
    kmax = max(RATIOS.values())
    n = int(round(size * kmax))
    tilts = sorted(set(PHOTOMETRIC_TILTS) | set(TEST_TILTS) | set(REFERENCE_TILTS))
    elev = np.radians(ELEVATION_DEG)
    records = []
    textures = {}
    for ti, (tex, group) in enumerate(groups.items()):
        textures[tex] = {"group": group}
        surf = _surface(group, n, seed=100 + ti)
        nhat = normal_from_gradient(surf["p"], surf["q"])
        labels = distances[tex] if isinstance(distances, Mapping) else distances
        for d in labels:
            k = RATIOS[d]
            off = (n - size * k) / 2
            assert off == int(off)
            w = _overlap(size, n, k, off)

            def fmean(a: np.ndarray) -> np.ndarray:
                if a.ndim == 2:
                    return w @ a @ w.T
                return np.stack([w @ a[..., c] @ w.T for c in range(a.shape[-1])], axis=-1)

            bvec = np.stack([fmean(surf["albedo"][..., c:c + 1] * nhat) for c in range(3)], axis=2)  # (H,W,3ch,3xyz)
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
                "height": {"Z": fmean(surf["height"])},
                "gradient": {"p": fmean(surf["p"]), "q": fmean(surf["q"])},
                "albedo": {"RGB": fmean(surf["albedo"])},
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
                "config": {"irradiance": float(np.pi), "size": size, "ratios": RATIOS, "facet": FACET},
                "seeds": {}, "versions": {}, "variant": None, "textures": textures, "files": records}
    if rho_normal and truth:
        zero = {"median": 0.0, "p99": 0.0, "rms": 0.0, "max": 0.0, "sampled_fraction": 0.0}
        manifest["truth_error"] = {k: {d: dict(zero) for d in RATIOS} for k in
                                   ("height", "gradient", "normal", "albedo", "rho_normal", "lit")}
    io.write_json(root / "manifest.json", manifest)
    return root


@pytest.fixture(scope="session")
def exact_dataset(tmp_path_factory) -> Path:
    """Path of the exact A/B/C dataset with truth (read-only: do not modify)."""
    return make_exact_dataset(tmp_path_factory.mktemp("exact") / "ds")


@pytest.fixture(scope="session")
def exact_dataset_ab(tmp_path_factory) -> Path:
    """Like ``exact_dataset`` but with distances A and B only and no truth."""
    return make_exact_dataset(tmp_path_factory.mktemp("exact_ab") / "ds", distances=("A", "B"), truth=False)


@pytest.fixture(scope="module")
def llvm():
    """Select Mitsuba's ``llvm_ad_rgb`` variant, or skip the module if no usable LLVM.

    Rendering test modules use it through ``pytestmark`` or as a fixture argument.
    Selecting the variant early also initialises Dr.Jit's LLVM backend in this
    process before any test points ``DRJIT_LIBLLVM_PATH`` elsewhere (it is read
    once, on first use).
    """
    from pbrtex import render as R

    ok, msg = R.llvm_status()
    if not ok:
        pytest.skip(f"llvm_ad_rgb unusable here: {msg}")
    R.select_variant("llvm_ad_rgb")
