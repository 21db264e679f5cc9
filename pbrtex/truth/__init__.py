"""Footprint ground truth of a rendered height field, exact or with its error stated (numpy and numba
kernels; docs/DESIGN.md §2).

The package's public API is this module; its parts are private: ``_mesh`` (the mesh grids, the
projection, the geometry pass and the fold pixels), ``_lit`` (the lit fractions) and ``_kernels``
(the numba kernels both call).

The scene is :mod:`pbrtex.render`'s (its geometry: :mod:`pbrtex.geometry`): a mesh with one vertex
per height sample ``(i, j)`` at world ``(j·s, −i·s, h)``, two planar triangles per cell split
along the ``(i, j)``–``(i+1, j+1)`` diagonal, the albedo bilinear inside each
cell between its four vertex albedos, a camera looking down −z (perspective or
orthographic) whose box-filtered pixel is the mean of what it sees over the
pixel's square of the image plane.  Every map here is such a footprint mean,
weighted uniformly over the image-plane square, as the render's pixel is.

Geometric maps (:func:`footprint_truth`)
    Each mesh triangle is projected to the image plane (exactly: a triangle
    stays a triangle under both projections) and clipped to every pixel square
    it overlaps (Sutherland–Hodgman, vectorised over all (triangle, pixel)
    pairs).  A clipped piece contributes its image-plane area times the
    triangle's constant ``p``, ``q``, ``n̂``, and the integrals of ``z`` and
    of the bilinear albedo ``ρ`` over the piece:

    * orthographic: ``z`` is linear and ``ρ`` bilinear in image coordinates,
      so a 3-point degree-2 Gauss rule on the piece's fan triangles integrates
      them exactly (up to float64 rounding);
    * perspective: ``1/(d − z)`` is affine in image coordinates over a
      triangle, so ``z`` and ``ρ`` are rational; a 7-point degree-5 rule
      (Radon) leaves errors ``≤ 2δ⁶/(1 − δ)`` relative to ``d − z`` for ``z``
      and ``≤ 2δ⁶/(1 − δ)·(r/s + 1)·Δρ`` for ``ρ`` (``δ = (w_max − w_min)/w_min``
      of the triangle's depths ``w = d − z``, ``r`` its distance from the
      optical axis, ``Δρ`` the cell's albedo range); triangles with
      ``δ > 0.01`` are subdivided until ``δ ≤ 0.01``, so the errors stay
      below ``2·10⁻¹²·(d − z)`` and ``2·10⁻¹²·(r/s + 1)·Δρ`` (``< 10⁻⁹`` on
      the default rig) — far below float32 resolution.

    That is exact where every image point sees exactly one triangle.  On a
    height field seen from above a view ray crosses the surface more than
    once only after crossing a triangle whose back faces the camera, so a
    pixel that no back-facing triangle's projection overlaps is exact by
    clipping alone.  The others (*fold pixels*: steep facets near the edge of
    a perspective view; never orthographic) are sampled: ``2 × n²`` stratified
    jittered rays per pixel (two independent patterns, at least 8 rays per
    mesh triangle of the footprint), each resolved to its nearest triangle in
    numpy, the maps the mean of the two patterns and the standard error half
    their difference.

Lit fractions (per light ``L``, elevation ε, horizontal direction ℓ)
    A point ``X`` of the surface is lit iff ``n̂·L > 0`` and no surface point
    ahead along the light ray is higher than the ray, i.e. with
    ``φ = h − (X·ℓ)·tan ε``: ``φ(X) ≥ sup_{r>0} φ(X + rℓ)`` (the light
    ray rises by ``tan ε`` per unit of horizontal distance).

    * Attached shadows (``n̂·L ≤ 0``): exact, per triangle.
    * Certified triangles: a conservative test on the vertex grid proves a
      whole triangle lit (every triangle within a short distance ahead faces
      the light, so φ decreases along the rays there, and no cell farther
      ahead reaches the triangle's lowest φ): exactly 1.
    * The other triangles facing the light are sampled with *chords*: lines
      on the triangle in the light's vertical plane.  φ decreases along a
      chord toward the light, and every point of the chord has the same
      surface ahead, so the lit part of a chord is exactly the prefix where
      ``φ ≥ S``, ``S`` the maximum of φ on the line beyond the chord (found
      exactly by visiting every mesh edge the line crosses within reach).
      Each piece (a triangle clipped to a pixel) gets ``m ≥ 2`` chords, one
      jittered in each of ``m`` equal strata across the light direction
      (``samples`` chords per pixel width); its lit fraction is the ratio of
      its chords' lit to total lengths, weighted by the image-plane area
      element (exact for the perspective camera too: ``∝ (d − z)⁻³`` along a
      chord).  The standard error is half the difference between the
      estimates from the even- and from the odd-numbered chords (collapsed
      strata: conservative).
    * Fold pixels: the lit status of each ray's hit point, exactly, by the
      same line test (first ray pattern; standard error from its two
      checkerboard halves).

The geometry is float64 on the idealised grid ``x = j·s, y = −i·s`` with the
render's float32 heights (Mitsuba's float32 vertex positions differ by less
than one float32 ulp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..conventions import unit_lights
from ..geometry import mesh_region
from ._lit import certified_lit, fold_lit, line_max_phi, lit_pieces, prepare_light
from ._mesh import (DELTA_MAX, MIN_RAYS_PER_TRIANGLE, Mesh, fold_pixels, geometry_pass, maps_from_sums, project,
                    put)

__all__ = [
    "Mesh",
    "TruthResult",
    "project",
    "footprint_truth",
    "certified_lit",
    "quadrature_error_bound",
    "line_max_phi",
    "fold_rays_per_axis",
    "describe",
    "TRUTH_VERSION",
    "MIN_RAYS_PER_TRIANGLE",
]

# --------------------------------------------------------------------------- result
@dataclass
class TruthResult:
    """Footprint ground truth of one view (see the module notes).

    Attributes
    ----------
    maps : dict of str -> ndarray
        ``height`` (H, W); ``p``, ``q`` (H, W); ``normal`` (H, W, 3):
        normalised mean of n̂; ``albedo`` (H, W, 3); ``rho_normal``
        (H, W, 3, 3): ``(E/π)·mean(ρ_c n̂)`` indexed ``[..., c, xyz]``;
        ``lit`` (K, H, W); ``hit`` (H, W): covered fraction of the pixel.
        float32.
    stderr : dict of str -> ndarray
        Estimated standard error of each map, same keys and shapes (``normal``
        as an angle in degrees, (H, W)); 0 where the map is exact.
    fold : ndarray of bool, shape (H, W)
        Pixels that were sampled because a back-facing triangle projects into them.
    info : dict
        What was done: counts and parameters (for the manifest).
    """

    maps: dict[str, NDArray[np.float32]]
    stderr: dict[str, NDArray[np.float32]]
    fold: NDArray[np.bool_]
    info: dict[str, Any] = field(default_factory=dict)


def fold_rays_per_axis(footprint: float, spacing: float, samples: int) -> int:
    """Rays per axis ``n`` of each of a fold pixel's two patterns (``2n² ≥ 8`` per mesh triangle of the footprint).

    ``footprint``: pixel footprint at ``z = 0``; ``spacing``: mesh spacing (world units).
    """
    tri = 2.0 * (footprint / spacing) ** 2
    return max(int(samples), int(math.ceil(math.sqrt(MIN_RAYS_PER_TRIANGLE * tri / 2.0) - 1e-9)))


# --------------------------------------------------------------------------- main
def footprint_truth(tile: Any, view: Any, lights: Sequence[Sequence[float]] | NDArray[np.float64], *,
                    margin: float = 0.0, samples: int = 4, irradiance: float = math.pi,
                    seed: int | np.random.Generator = 0) -> TruthResult:
    """Footprint ground truth of a height-field view (see the module notes).

    Parameters
    ----------
    tile : pbrtex.geometry.HeightTile
        The surface (the mesh is :func:`pbrtex.geometry.mesh_region` of the view,
        tile and ``margin``, exactly as rendered).
    view : pbrtex.geometry.View
    lights : (K, 3) array_like
        Light vectors ``L`` (surface → light, ``L_z > 0``) of the lit maps.
    margin : float
        The render's mesh margin (world units; shadows are cast only by the mesh).
    samples : int
        Chords per pixel width for the lit maps (>= 1; at least 2 per piece
        anyway); fold pixels get ``max(samples, ·)²`` rays per pattern
        (:func:`fold_rays_per_axis`).
    irradiance : float
        ``E`` of the ``rho_normal`` units (``E/π · ρ n̂``).
    seed : int or numpy.random.Generator
        Jitter of the sampled parts.

    Returns
    -------
    TruthResult
    """
    samples = int(samples)
    if samples < 1:
        raise ValueError(f"truth samples must be >= 1, got {samples}")
    lights_a = unit_lights(np.asarray(lights, np.float64).reshape(-1, 3), "lights", min_count=0, tol=None)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
    mesh = Mesh.from_tile(tile, mesh_region(view, tile, margin))
    H, W = view.image_size
    npix = H * W
    geo = geometry_pass(mesh, view)
    fold = geo["fold"]
    maps, se = maps_from_sums(geo["sums"], (H, W), irradiance)
    n_axis = fold_rays_per_axis(view.footprint, mesh.spacing, samples)
    fold_hits = None
    if fold.any():
        fmaps, fse, fold_hits = fold_pixels(mesh, view, geo, n_axis, irradiance, rng)
        idx = np.flatnonzero(fold.ravel())
        for key in fmaps:
            put(maps[key], idx, fmaps[key])
            put(se[key], idx, fse[key])
    lit = np.zeros((len(lights_a), H, W))
    lit_se = np.zeros((len(lights_a), H, W))
    info_l = []
    for li, L in enumerate(lights_a):
        lt = prepare_light(mesh, L, geo["block"])
        est, err, inf = lit_pieces(mesh, view, geo, lt, samples, rng, npix)
        if fold_hits is not None:
            f_est, f_err = fold_lit(mesh, lt, fold_hits)
            est[fold.ravel()] = f_est
            err[fold.ravel()] = f_err
        lit[li] = est.reshape(H, W)
        lit_se[li] = err.reshape(H, W)
        info_l.append(inf)
    maps["lit"], se["lit"] = lit, lit_se
    info = {"fold_pixels": int(fold.sum()), "fold_rays_per_pixel": 2 * n_axis * n_axis,
            "chords_per_pixel": samples, "camera": view.camera,
            "quadrature": "degree-2 Gauss (exact)" if view.camera == "orthographic" else "degree-5 Gauss",
            "max_delta": geo["max_delta"], "pieces": int(geo["pf"].size),
            "uncertain_pieces": [i["uncertain_pieces"] for i in info_l],
            "chords": [i["chords"] for i in info_l]}
    return TruthResult({k: np.asarray(v, np.float32) for k, v in maps.items()},
                       {k: np.asarray(v, np.float32) for k, v in se.items()}, fold, info)


def quadrature_error_bound(delta: float) -> float:
    """Relative error bound ``2δ⁶/(1 − δ)`` of the perspective quadrature of a triangle of depth spread δ
    (after subdivision to ``δ ≤ 0.01``; see the module notes)."""
    delta = min(float(delta), DELTA_MAX)
    return 2.0 * delta ** 6 / (1.0 - delta)




# --------------------------------------------------------------------------- descriptions
#: Version of the truth computation (part of a render folder's fingerprint: a folder rendered with
#: another truth is not resumed into).
TRUTH_VERSION = "exact-1"

_GEOMETRIC = ("height", "gradient", "normal", "albedo", "rho_normal")


def describe(name: str, camera: str, samples: int, fold_rays: int) -> str:
    """How :func:`footprint_truth` computes a truth map (for the manifest's ``truth_method``).

    Parameters
    ----------
    name : str
        ``height``, ``gradient``, ``normal``, ``albedo``, ``rho_normal``, ``lit`` or ``stderr``.
    camera : {"perspective", "orthographic"}
    samples : int
        The rig's ``truth_samples``.
    fold_rays : int
        Rays per fold pixel (both patterns; :func:`fold_rays_per_axis`).
    """
    fold = (f"; pixels into which a back-facing triangle projects (channel 'sampled' of stderr.exr) from "
            f"{fold_rays} stratified jittered rays per pixel in two patterns, each hit resolved exactly"
            + (" (lit: the first pattern, standard error from its two checkerboard halves)" if name == "lit" else "")
            if camera == "perspective" else "")
    if name in _GEOMETRIC:
        if camera == "orthographic":
            return ("exact: mesh triangles clipped to each pixel square, degree-2 Gauss rule on the pieces "
                    "(exact for the linear z and the bilinear albedo)")
        if name in ("gradient", "normal"):
            return ("exact: projected mesh triangles clipped to each pixel square, the triangle's constant value "
                    "times its piece's area" + fold)
        return ("clipped: projected mesh triangles clipped to each pixel square, degree-5 Gauss rule on the pieces "
                "for z and ρ (relative error ≤ 2δ⁶/(1−δ) < 2e-12, δ ≤ 0.01 the relative depth spread of a "
                "subdivided triangle)" + fold)
    if name == "lit":
        return ("attached shadows and triangles proven lit exact; the others sampled by chords along the light "
                f"({samples} per pixel width, at least 2 per piece, exact along each chord), standard error from "
                "two interleaved halves of the chords" + fold)
    if name == "stderr":
        return "estimated standard error of each truth map per pixel (0 = exact)"
    raise ValueError(f"unknown truth map {name!r}")
