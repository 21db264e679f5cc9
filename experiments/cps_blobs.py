"""Photometric stereo on convex blobs on a plane, with 4 and with many lights (docs/DESIGN.md §4).

Scenes: spherical / elliptic caps (pbrtex.textures.heights.height_packing, ``layer_depth = 0``: every blob
rests on the plane) over a flat floor of another colour, ``coverage`` 0.35–0.6, so that a third or more of
the pixels is shadowed under some light.  The mesh (0.005 between vertices, near pixel 0.01: mesh
oversampling 2) is ray-cast by pbrtex.render.probe_surface at ``rays²`` stratified rays per pixel, exactly
as experiments/cps_thresholds.py does: exact face normal, albedo and cast / attached shadow per ray.  Pixel
radiance is the mean over the rays of the Lambertian term ``ρ max(0, n̂·L) lit`` (irradiance E = π) plus,
with ``--gloss``, the interface reflection of the rig's ``[specular]`` table (pbrtex.geometry.Specular,
model ``"dichromatic"``: ``w F(θ_d) D(h) G / (4 cos θ_i cos θ_o)`` with GGX ``D``, separable Smith ``G``
and the unpolarised dielectric Fresnel ``F`` of ``ior``; weight 1, GGX α 0.2, ior 1.5, the defaults of the
table), seen from the zenith.  Then noiseless, or through pbrtex.sensor (shot noise at ``--gain``
electrons full scale, read noise 2 e⁻, clip at 1).

Truth per pixel and light: the lit fraction (*shadowed*: < 1), the specular share of the grey radiance
(*highlighted*: > pbrtex.evaluation.prediction.HIGHLIGHT_SHARE = 0.1) and the normalised mean face normal.

Scenes ``TUNE`` (the only ones any option of ``robust_k`` was chosen on) and ``HELD_OUT`` (other seeds,
other blob sizes, shapes and coverages: the numbers reported).

Rigs: ``4`` — the default rig (tilts 0/90/180/270, elevation 55°); ``K`` (``--many K``) — K lights with
tilts evenly spaced (offset 7°) and elevations cycling through 30, 40, 50, 60°.

Measures per method over the pooled scenes of a set (angular errors in degrees against the truth normal):
``p95``, ``mean``, ``med`` over the valid pixels; ``valid``: the valid fraction of all pixels; ``lit_v``:
of the fully lit pixels (no light shadowed); ``one_v``: of the pixels shadowed under exactly one light;
``one_p95``: the 95th percentile of their error where valid; ``shad``: the fraction of pixels shadowed
under some light; with gloss ``1h_v`` / ``1h_med``: valid fraction and median error of the fully lit
pixels with exactly one highlighted image; ``ms/MP``: CPS time per megapixel.

Usage::

    python experiments/cps_blobs.py                   # K = 4, noiseless and 16 000 e-, matte and glossy
    python experiments/cps_blobs.py --many 16         # 16 lights (least_squares and robust_k)
    python experiments/cps_blobs.py --sets TUNE       # the tuning scenes

Needs Mitsuba (the llvm_ad_rgb variant) for the ray casts; about 1 minute for K = 4 at 96 px on 2 cores.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from pbrtex import conventions as cv
from pbrtex import cps, metrics, render, sensor
from pbrtex import textures as tx
from pbrtex.evaluation import prediction as pr
from pbrtex.registry import CPS_METHODS

READ_NOISE = 2.0
FOOTPRINT = 0.01
OVERSAMPLING = 2


def blob_spec(name: str, radius: float, coverage: float, exponent: float = 2.0, thickness: float = 1.0,
              aspect: float = 1.0) -> tx.TextureSpec:
    """Convex caps of semi-axes ``radius·(1, aspect)`` and height ``thickness·radius·aspect`` resting on a plane."""
    return tx.TextureSpec(
        id=name, group="rough", name=f"blobs {name}",
        height={"generator": "packing", "semi_axes": [radius, radius * aspect], "coverage": coverage,
                "size_jitter": 0.25, "exponent": exponent, "thickness": thickness, "layer_depth": 0.0},
        albedo={"generator": "objects", "palette": [[0.70, 0.55, 0.40], [0.45, 0.55, 0.65], [0.60, 0.60, 0.58]],
                "floor": [0.50, 0.48, 0.45], "jitter": 0.08, "noise": 0.03, "noise_wavelength": 0.02})


#: name -> (spec, seed).  TUNE: the options of robust_k were chosen on these only.
SCENES = {
    "tune_a": (blob_spec("tune_a", 0.05, 0.65), 11),
    "tune_b": (blob_spec("tune_b", 0.035, 0.55, exponent=2.5, thickness=0.8), 12),
    "held_a": (blob_spec("held_a", 0.06, 0.60), 21),
    "held_b": (blob_spec("held_b", 0.04, 0.75, thickness=0.9, aspect=0.7), 22),
    "held_c": (blob_spec("held_c", 0.05, 0.70, exponent=3.0, thickness=0.7), 23),
}
SETS = {"TUNE": ["tune_a", "tune_b"], "HELD_OUT": ["held_a", "held_b", "held_c"]}


def rig(k: int) -> np.ndarray:
    """The default 4-light rig for ``k = 4``; otherwise ``k`` tilts evenly spaced (offset 7°), elevations 30–60°."""
    if k == 4:
        return cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))
    tilts = np.radians(7.0 + 360.0 * np.arange(k) / k)
    elev = np.radians(np.array([30.0, 40.0, 50.0, 60.0])[np.arange(k) % 4])
    return cv.light_vector(tilts, elev)


def probe(spec: tx.TextureSpec, seed: int, pixels: int, rays: int, lights: np.ndarray) -> dict:
    """The mesh under ``rays²`` stratified rays per camera pixel (``normal``, ``albedo`` (P, P, T, 3), ``lit``
    (K, P, P, T))."""
    n = pixels * OVERSAMPLING
    surf = tx.make_surface(spec, (n, n), FOOTPRINT / OVERSAMPLING, seed)
    xc, yc = cv.pixel_centres((pixels, pixels), FOOTPRINT, (pixels * FOOTPRINT / 2, -pixels * FOOTPRINT / 2))
    off = (render.truth_pattern(rays).reshape(-1, 2) - 0.5) * FOOTPRINT
    pts = np.stack([xc[..., None] + off[:, 0], yc[..., None] - off[:, 1]], axis=-1)
    out = render.probe_surface(render.HeightTile.from_surface(surf), pts, lights)
    if not out["hit"].all():
        raise RuntimeError(f"{spec.id}: {int((~out['hit']).sum())} rays missed the mesh")
    return out


def fresnel_dielectric(cos_i: np.ndarray, eta: float) -> np.ndarray:
    """Unpolarised Fresnel reflectance of a dielectric interface of relative index ``eta`` (> 1) from outside."""
    c = np.clip(cos_i, 0.0, 1.0)
    s2 = np.maximum(0.0, 1.0 - c ** 2) / eta ** 2
    ct = np.sqrt(np.maximum(0.0, 1.0 - s2))
    rs = (c - eta * ct) / (c + eta * ct)
    rp = (eta * c - ct) / (eta * c + ct)
    return 0.5 * (rs ** 2 + rp ** 2)


def ggx_radiance(nrm: np.ndarray, lights: np.ndarray, weight: float, alpha: float, ior: float) -> np.ndarray:
    """Radiance ``E cos θ_i · w F D G / (4 cos θ_i cos θ_o)`` (E = π) of the dichromatic interface reflection seen
    from the zenith, per light and ray: ``nrm`` (..., 3) → (K, ...)."""
    view = np.array([0.0, 0.0, 1.0])
    half = lights + view
    half /= np.linalg.norm(half, axis=1, keepdims=True)
    cos_i = np.einsum("...x,kx->k...", nrm, lights)
    cos_o = nrm[..., 2][None]
    cos_h = np.einsum("...x,kx->k...", nrm, half)
    cos_d = (lights @ half.T).diagonal()[:, None, None, None]
    a2 = alpha ** 2
    D = a2 / (np.pi * (cos_h ** 2 * (a2 - 1.0) + 1.0) ** 2)

    def g1(c: np.ndarray) -> np.ndarray:
        c = np.maximum(c, 1e-12)
        return 2.0 * c / (c + np.sqrt(a2 + (1.0 - a2) * c ** 2))

    G = g1(cos_i) * g1(cos_o)
    F = fresnel_dielectric(cos_d.reshape((-1,) + (1,) * (nrm.ndim - 1)), ior)
    front = (cos_i > 0) & (cos_o > 0) & (cos_h > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        L = np.pi * weight * F * D * G / (4.0 * cos_o)
    return np.where(front, L, 0.0)


@dataclass
class Capture:
    images: np.ndarray   # (K, P, P, 3) noiseless radiance
    lit: np.ndarray      # (K, P, P) lit fraction
    share: np.ndarray    # (K, P, P) specular share of the grey radiance
    normal: np.ndarray   # (P, P, 3) truth normal


def shade(pr_: dict, lights: np.ndarray, gloss: bool) -> Capture:
    """Box-filtered radiance of the probed rays (module docstring)."""
    nrm, albedo, lit = pr_["normal"], pr_["albedo"], pr_["lit"].astype(np.float64)
    cos = np.einsum("...x,kx->k...", nrm, lights)
    images = (albedo[None] * (np.maximum(0.0, cos) * lit)[..., None]).mean(axis=3)
    spec = np.zeros(lit.shape[:3])
    if gloss:
        spec = (ggx_radiance(nrm, lights, 1.0, 0.2, 1.5) * lit).mean(axis=3)
        images = images + spec[..., None]
    grey = images.mean(axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = np.where(grey > 0, spec / np.where(grey > 0, grey, 1.0), 0.0)
    tn = nrm.mean(axis=2)
    tn /= np.linalg.norm(tn, axis=-1, keepdims=True)
    return Capture(images, lit.mean(axis=3), np.clip(share, 0.0, 1.0), tn)


def measure(cap: list[Capture], normals: list[np.ndarray], valids: list[np.ndarray]) -> dict:
    """The measures of the module docstring over the captures side by side."""
    cat = lambda xs, ax=1: np.concatenate(xs, axis=ax)  # noqa: E731
    lit = cat([c.lit for c in cap], 2)
    share = cat([c.share for c in cap], 2)
    tn = cat([c.normal for c in cap])
    n = cat(normals)
    valid = cat(valids)
    err = np.degrees(metrics.angular_error(n, tn))
    v = valid & np.isfinite(err)
    n_sh = (lit < 1 - 1e-9).sum(axis=0)
    full, one = n_sh == 0, n_sh == 1
    n_high = (share > pr.HIGHLIGHT_SHARE).sum(axis=0)
    one_h = full & (n_high == 1)
    q = lambda x, p: float(np.percentile(x, p)) if x.size else np.nan  # noqa: E731
    return {"p95": q(err[v], 95), "mean": float(err[v].mean()) if v.any() else np.nan, "med": q(err[v], 50),
            "valid": float(v.mean()), "lit_v": float(v[full].mean()), "one_v": float(v[one].mean()),
            "one_p95": q(err[v & one], 95), "shad": float((n_sh > 0).mean()),
            "1h_v": float(v[one_h].mean()) if one_h.any() else np.nan, "1h_med": q(err[v & one_h], 50)}


COLUMNS = [("p95", "p95°", 6, 2), ("mean", "mean°", 6, 2), ("med", "med°", 5, 2), ("valid", "valid", 5, 3),
           ("lit_v", "lit_v", 5, 3), ("one_v", "one_v", 5, 3), ("one_p95", "one_p95°", 8, 2),
           ("shad", "shad", 5, 3)]
GLOSS_COLUMNS = [("1h_v", "1h_v", 5, 3), ("1h_med", "1h_med°", 7, 2)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--many", type=int, default=4, help="number of lights (4: the default rig)")
    ap.add_argument("--sets", default="TUNE,HELD_OUT")
    ap.add_argument("--pixels", type=int, default=96)
    ap.add_argument("--rays", type=int, default=4, help="rays per pixel per axis")
    ap.add_argument("--gains", default="none,16000", help="sensor gains ('none': noiseless)")
    ap.add_argument("--gloss", default="0,1", help="0: Lambertian, 1: with the [specular] reflection")
    ap.add_argument("--methods", default=None, help="comma-separated CPS methods (default: all that take K)")
    ap.add_argument("--seed", type=int, default=5)
    args = ap.parse_args()
    t0 = time.time()
    lights = rig(args.many)
    K = lights.shape[0]
    gains = [None if g.strip().lower() == "none" else float(g) for g in args.gains.split(",")]
    glosses = [bool(int(x)) for x in args.gloss.split(",")]
    methods = args.methods.split(",") if args.methods else [m for m in cps.METHODS if CPS_METHODS.get(m).accepts(K)]
    rng = np.random.default_rng(args.seed)
    print(f"K = {K} lights (tilts° {np.round(np.degrees(np.arctan2(lights[:, 1], lights[:, 0])) % 360, 1).tolist()}, "
          f"elevations° {np.round(np.degrees(np.arcsin(lights[:, 2])), 1).tolist()}), {args.pixels}² px, "
          f"{args.rays}² rays/px, gains {gains}, gloss {glosses}, methods {methods}")
    for set_name in args.sets.split(","):
        caps: dict[tuple, list] = {}
        for scene in SETS[set_name]:
            spec, seed = SCENES[scene]
            pb = probe(spec, seed, args.pixels, args.rays, lights)
            for gloss in glosses:
                cap = shade(pb, lights, gloss)
                for gain in gains:
                    imgs = cap.images if gain is None else np.stack(
                        [sensor.apply(im, rng, gain=gain, read_noise=READ_NOISE) for im in cap.images]).astype(np.float64)
                    for m in methods:
                        t1 = time.perf_counter()
                        res = cps.solve(imgs, lights, method=m)
                        dt = time.perf_counter() - t1
                        caps.setdefault((gloss, gain, m), []).append((cap, res.normal, res.valid, dt))
            del pb
            print(f"  {scene} done [{time.time() - t0:.0f} s]", flush=True)
        for gloss in glosses:
            for gain in gains:
                cols = COLUMNS + (GLOSS_COLUMNS if gloss else []) + [("ms", "ms/MP", 6, 0)]
                print(f"\n{set_name} ({', '.join(SETS[set_name])}), K = {K}, {'glossy' if gloss else 'matte'}, "
                      f"gain {gain}:")
                width = max(len(m) for m in methods) + 1
                print(f"{'method':<{width}}| " + " ".join(f"{h:>{w}}" for _, h, w, _ in cols))
                for m in methods:
                    rows = caps[(gloss, gain, m)]
                    r = measure([x[0] for x in rows], [x[1] for x in rows], [x[2] for x in rows])
                    r["ms"] = 1000 * sum(x[3] for x in rows) / (len(rows) * args.pixels ** 2 / 1e6)
                    print(f"{m:<{width}}| " + " ".join(f"{r[k]:{w}.{d}f}" for k, _, w, d in cols))
    print(f"\n[{time.time() - t0:.0f} s]")


if __name__ == "__main__":
    main()
