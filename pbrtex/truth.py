"""Footprint ground truth of a rendered height field, exact or with its error stated (numpy and numba
kernels; docs/DESIGN.md §2).

The scene is :mod:`pbrtex.render`'s: a mesh with one vertex per height sample
``(i, j)`` at world ``(j·s, −i·s, h)``, two planar triangles per cell split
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
from functools import cached_property
from typing import Any, Sequence

import numba
import numpy as np
from numpy.typing import NDArray

from .metrics import angular_error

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

#: Fold pixels get at least this many rays (both patterns together) per mesh triangle of their footprint.
MIN_RAYS_PER_TRIANGLE = 8

# Gauss rules on the unit triangle: barycentric points (n, 3) and weights (n,) summing to 1.
_A5, _B5 = (6.0 - math.sqrt(15.0)) / 21.0, (6.0 + math.sqrt(15.0)) / 21.0
_RULE5 = (np.array([[1 / 3, 1 / 3, 1 / 3],
                    [_A5, _A5, 1 - 2 * _A5], [_A5, 1 - 2 * _A5, _A5], [1 - 2 * _A5, _A5, _A5],
                    [_B5, _B5, 1 - 2 * _B5], [_B5, 1 - 2 * _B5, _B5], [1 - 2 * _B5, _B5, _B5]]),
          np.array([9 / 40] + [(155 - math.sqrt(15.0)) / 1200] * 3 + [(155 + math.sqrt(15.0)) / 1200] * 3))
_RULE2 = (np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3]]), np.full(3, 1 / 3))


def _composite(rule: tuple[NDArray[np.float64], NDArray[np.float64]], level: int
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``rule`` applied to the ``4^level`` triangles of ``level`` midpoint subdivisions (barycentric)."""
    tris = [np.eye(3)]                                       # rows: barycentric vertices of a sub-triangle
    for _ in range(level):
        nxt = []
        for t in tris:
            m01, m12, m20 = (t[0] + t[1]) / 2, (t[1] + t[2]) / 2, (t[2] + t[0]) / 2
            nxt += [np.array(v) for v in ((t[0], m01, m20), (m01, t[1], m12), (m20, m12, t[2]), (m01, m12, m20))]
        tris = nxt
    bary, wts = rule
    pts = np.concatenate([bary @ t for t in tris])
    return pts, np.tile(wts, len(tris)) / len(tris)


#: Depth spread up to which a fan triangle is integrated with the plain degree-5 rule; steeper ones are
#: subdivided (the error falls by 2⁶ per level) until their spread is below it.
_DELTA_MAX = 0.01

#: Pieces smaller than this (pixel² units) are rounding slivers where a triangle edge runs along a
#: pixel edge: dropped (their weight is far below float32 resolution), so they neither make a fold
#: pixel nor turn an exactly shadowed or lit pixel into 1e-16 or 1 − 1e-16.
_SLIVER = 1e-12
#: A chord whose lit fraction is within this of 0 or 1 is snapped (float64 rounding at its ends).
_SNAP = 1e-9
#: Triangles and pairs per vectorised batch (geometry), pieces and line tests per batch (lit maps): moderate
#: sizes keep the temporaries in cache (measured: line tests 0.26 µs each in batches of 8192, 0.43 in 32768).


# --------------------------------------------------------------------------- mesh
@dataclass(frozen=True)
class Mesh:
    """The render's height-field mesh over a region, as vertex grids.

    Attributes
    ----------
    height : ndarray, shape (nr, nc), float64
        Vertex heights (the render's float32 values), row ``r`` = sample
        ``i0 + r``, column ``c`` = sample ``j0 + c``.
    albedo : ndarray, shape (nr, nc, 3), float64
        Per-vertex linear RGB albedo (texel ``(i mod N, j mod M)`` of the tile).
    origin : (int, int)
        ``(i0, j0)``: sample indices of vertex ``[0, 0]``.
    spacing : float
        World units between samples.

    Faces are numbered as in :func:`pbrtex.render.heightfield_arrays`: face
    ``k < n_cells`` is the lower triangle of cell ``k`` (row-major), with
    vertices ``(r, c), (r+1, c), (r+1, c+1)``; face ``n_cells + k`` the
    upper one, ``(r, c), (r+1, c+1), (r, c+1)``.
    """

    height: NDArray[np.float64]
    albedo: NDArray[np.float64]
    origin: tuple[int, int]
    spacing: float

    @classmethod
    def from_tile(cls, tile: Any, region: tuple[int, int, int, int]) -> "Mesh":
        """The mesh of :func:`pbrtex.render.heightfield_arrays` for a tile and region ``(i0, i1, j0, j1)``."""
        i0, i1, j0, j1 = (int(v) for v in region)
        if i1 <= i0 or j1 <= j0:
            raise ValueError(f"region: empty sample range {region}")
        hgt = np.asarray(tile.height)
        n, m = hgt.shape
        ii, jj = np.arange(i0, i1 + 1) % n, np.arange(j0, j1 + 1) % m
        return cls(np.asarray(hgt, np.float32)[np.ix_(ii, jj)].astype(np.float64),
                   np.asarray(tile.albedo, np.float32)[np.ix_(ii, jj)].astype(np.float64),
                   (i0, j0), float(tile.spacing))

    @cached_property
    def normals(self) -> NDArray[np.float64]:
        """Upward (unnormalised) normals ``(2·n_cells, 3)`` of all faces, in face order."""
        h, s = self.height, self.spacing
        h00, h10, h11, h01 = h[:-1, :-1].ravel(), h[1:, :-1].ravel(), h[1:, 1:].ravel(), h[:-1, 1:].ravel()
        # cross products of the edges (see face_vertices): lower (r,c),(r+1,c),(r+1,c+1); upper (r,c),(r+1,c+1),(r,c+1)
        lower = np.stack([s * (h10 - h11), s * (h10 - h00), np.full(h00.size, s * s)], axis=-1)
        upper = np.stack([s * (h00 - h01), s * (h11 - h01), np.full(h00.size, s * s)], axis=-1)
        return np.concatenate([lower, upper])

    @property
    def shape(self) -> tuple[int, int]:
        return self.height.shape  # type: ignore[return-value]

    @property
    def n_cells(self) -> int:
        nr, nc = self.shape
        return (nr - 1) * (nc - 1)

    def face_cells(self, faces: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]]:
        """Cell ``(r, c)`` of each face and whether it is the upper triangle."""
        nc1 = self.shape[1] - 1
        upper = faces >= self.n_cells
        k = np.where(upper, faces - self.n_cells, faces)
        return k // nc1, k % nc1, upper

    def face_vertices(self, faces: NDArray[np.int64]) -> NDArray[np.float64]:
        """World coordinates ``(F, 3, 3)`` of the faces' vertices (counter-clockwise seen from +z)."""
        r, c, upper = self.face_cells(faces)
        # lower: (r, c), (r+1, c), (r+1, c+1); upper: (r, c), (r+1, c+1), (r, c+1)
        r1 = np.stack([r, r + 1, np.where(upper, r, r + 1)], axis=1)
        c1 = np.stack([c, np.where(upper, c + 1, c), c + 1], axis=1)
        return self._xyz(r1, c1)

    def _xyz(self, r: NDArray[np.int64], c: NDArray[np.int64]) -> NDArray[np.float64]:
        i0, j0 = self.origin
        s = self.spacing
        return np.stack([(j0 + c) * s, -(i0 + r) * s, self.height[r, c]], axis=-1)

    def bilinear_albedo(self, faces: NDArray[np.int64], x: NDArray[np.float64], y: NDArray[np.float64]
                        ) -> NDArray[np.float64]:
        """Albedo ``(..., 3)`` at world points ``(x, y)`` of the given faces' cells (bilinear, as Mitsuba's bitmap).

        ``faces`` has the shape of ``x`` with trailing axes of size 1 allowed
        (one face for a row of points).
        """
        r, c, _ = self.face_cells(faces)
        i0, j0 = self.origin
        s = self.spacing
        al = x / s - (j0 + c)
        be = -y / s - (i0 + r)
        a = self.albedo
        corners = [a[r, c], a[r, c + 1], a[r + 1, c], a[r + 1, c + 1]]     # gathered once per face
        w = [(1 - al) * (1 - be), al * (1 - be), (1 - al) * be, al * be]
        return sum(wk[..., None] * ck for wk, ck in zip(w, corners))


# --------------------------------------------------------------------------- camera
def project(view: Any, xyz: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Image-plane position ``(u, v)`` = (column, row), in pixels, of world points ``(..., 3)``.

    Pixel ``(r, c)`` is the square ``[c, c+1] × [r, r+1]``.  Orthographic:
    ``u = (x − cx)/f + W/2``; perspective (centre of projection at height
    ``d``): ``u = (x − cx)·d/((d − z)·f) + W/2``; ``v`` likewise with
    ``cy − y`` (rows grow downward).
    """
    H, W = view.image_size
    cx, cy = view.centre
    xyz = np.asarray(xyz, np.float64)
    if view.camera == "orthographic":
        k = 1.0 / view.footprint
    else:
        k = view.camera_distance / ((view.camera_distance - xyz[..., 2]) * view.footprint)
    return (xyz[..., 0] - cx) * k + 0.5 * W, (cy - xyz[..., 1]) * k + 0.5 * H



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
    tile : pbrtex.render.HeightTile
        The surface (the mesh is :func:`pbrtex.render.mesh_region` of the view,
        tile and ``margin``, exactly as rendered).
    view : pbrtex.render.View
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
    from .render import mesh_region

    samples = int(samples)
    if samples < 1:
        raise ValueError(f"truth samples must be >= 1, got {samples}")
    lights_a = np.asarray(lights, np.float64).reshape(-1, 3)
    if lights_a.size and not np.all(lights_a[:, 2] > 0):
        raise ValueError("lights: every light must be above the surface (L_z > 0)")
    if lights_a.size:
        lights_a = lights_a / np.linalg.norm(lights_a, axis=1, keepdims=True)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(int(seed))
    mesh = Mesh.from_tile(tile, mesh_region(view, tile, margin))
    H, W = view.image_size
    npix = H * W
    geo = _geometry(mesh, view)
    fold = geo["fold"]
    maps, se = _maps_from_sums(geo["sums"], (H, W), irradiance)
    n_axis = fold_rays_per_axis(view.footprint, mesh.spacing, samples)
    fold_hits = None
    if fold.any():
        fmaps, fse, fold_hits = _fold_pixels(mesh, view, geo, n_axis, irradiance, rng)
        idx = np.flatnonzero(fold.ravel())
        for key in fmaps:
            _put(maps[key], idx, fmaps[key])
            _put(se[key], idx, fse[key])
    lit = np.zeros((len(lights_a), H, W))
    lit_se = np.zeros((len(lights_a), H, W))
    info_l = []
    for li, L in enumerate(lights_a):
        lt = _light(mesh, L, geo["block"])
        est, err, inf = _lit_pieces(mesh, view, geo, lt, samples, rng, npix)
        if fold_hits is not None:
            f_est, f_err = _fold_lit(mesh, lt, fold_hits)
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
    delta = min(float(delta), _DELTA_MAX)
    return 2.0 * delta ** 6 / (1.0 - delta)


def _put(dst: NDArray[np.float64], idx: NDArray[np.int64], val: NDArray[np.float64]) -> None:
    flat = dst.reshape((-1,) + dst.shape[2:])
    flat[idx] = val


def _view_args(view: Any) -> tuple[int, int, float, float, float, float, bool]:
    """``(H, W, cx, cy, footprint, camera distance, perspective)`` for the kernels."""
    H, W = view.image_size
    cx, cy = view.centre
    return (int(H), int(W), float(cx), float(cy), float(view.footprint), float(view.camera_distance),
            view.camera == "perspective")


def _mesh_args(mesh: Mesh) -> tuple[int, int, int, int, float]:
    """``(nc − 1, n_cells, i0, j0, spacing)`` for the kernels."""
    return mesh.shape[1] - 1, mesh.n_cells, int(mesh.origin[0]), int(mesh.origin[1]), float(mesh.spacing)


# --------------------------------------------------------------------------- geometry pass
def _geometry(mesh: Mesh, view: Any) -> dict[str, Any]:
    """Project the mesh, mark the fold pixels, clip every front face to its pixels and integrate the pieces.

    Returns the per-pixel sums (``sums``, (H·W, 19): see :func:`_k_integrate`), the pieces
    (``pf`` face, ``pp`` pixel, ``pa`` area), the front faces over fold pixels (``ff``, ``fpx``), the
    fold mask, the projected vertices ``U``, ``V`` and the block of in-view cells.
    """
    H, W, cx, cy, fp, d, persp = _view_args(view)
    nc1, ncell, i0, j0, s = _mesh_args(mesh)
    nr, nc = mesh.shape
    rr, cc = np.meshgrid(np.arange(nr), np.arange(nc), indexing="ij")
    U, V = project(view, mesh._xyz(rr, cc))
    U, V = np.ascontiguousarray(U), np.ascontiguousarray(V)
    corners = lambda a: (a[:-1, :-1], a[:-1, 1:], a[1:, :-1], a[1:, 1:])  # noqa: E731
    umin, umax = np.minimum.reduce(corners(U)), np.maximum.reduce(corners(U))
    vmin, vmax = np.minimum.reduce(corners(V)), np.maximum.reduce(corners(V))
    inview = (umax > 0) & (umin < W) & (vmax > 0) & (vmin < H)
    cells = np.flatnonzero(inview.ravel()).astype(np.int64)
    rows, cols = np.nonzero(inview)
    block = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1) if cells.size else (0, 1, 0, 1)
    hgt = np.ascontiguousarray(mesh.height)
    alb = np.ascontiguousarray(mesh.albedo)
    n_back, n_front, dmax = _k_pairs(hgt, U, V, cells, nc1, ncell, i0, j0, s, H, W, persp, d)
    fold = np.zeros(H * W, np.bool_)
    if persp and n_back:
        _k_fold_mark(hgt, U, V, cells, nc1, ncell, i0, j0, s, H, W, _SLIVER, fold)
    top = int(math.ceil(math.log2(max(dmax, _DELTA_MAX) / _DELTA_MAX) - 1e-12)) if persp else 0
    rules = [_composite(_RULE5 if persp else _RULE2, lv) if lv else (_RULE5 if persp else _RULE2)
             for lv in range(top + 1)]
    qmax = max(r[1].size for r in rules)
    rule_b = np.zeros((top + 1, qmax, 3))
    rule_w = np.zeros((top + 1, qmax))
    rule_n = np.array([r[1].size for r in rules], np.int64)
    for lv, (b, w) in enumerate(rules):
        rule_b[lv, :b.shape[0]] = b
        rule_w[lv, :w.size] = w
    sums = np.zeros((H * W, 19))
    pf = np.empty(n_front, np.int64)
    pp = np.empty(n_front, np.int64)
    pa = np.empty(n_front)
    ff = np.empty(n_front, np.int64)
    fpx = np.empty(n_front, np.int64)
    npc, nfo = _k_integrate(hgt, alb, U, V, cells, nc1, ncell, i0, j0, s, H, W, cx, cy, fp, d, persp,
                            rule_b, rule_w, rule_n, _DELTA_MAX, _SLIVER, fold, sums, pf, pp, pa, ff, fpx)
    return {"sums": sums, "pf": pf[:npc], "pp": pp[:npc], "pa": pa[:npc], "ff": ff[:nfo], "fpx": fpx[:nfo], "fold": fold.reshape(H, W), "U": U, "V": V,
            "block": block, "max_delta": float(dmax)}


def _maps_from_sums(sums: NDArray[np.float64], shape: tuple[int, int], irradiance: float
                    ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
    """Per-pixel footprint means from the pieces' sums (fold pixels are filled in afterwards)."""
    H, W = shape
    a = sums[:, 0]
    den = np.where(a > 0, a, 1.0)
    nsum = sums[:, 4:7]
    nlen = np.linalg.norm(nsum, axis=-1, keepdims=True)
    e = irradiance / math.pi
    maps = {
        "height": (sums[:, 1] / den).reshape(H, W),
        "p": (sums[:, 2] / den).reshape(H, W),
        "q": (sums[:, 3] / den).reshape(H, W),
        "normal": (nsum / np.where(nlen > 0, nlen, 1.0)).reshape(H, W, 3),
        "albedo": (sums[:, 7:10] / den[:, None]).reshape(H, W, 3),
        "rho_normal": (e * sums[:, 10:19].reshape(-1, 3, 3) / den[:, None, None]).reshape(H, W, 3, 3),
        "hit": a.reshape(H, W),
    }
    se = {key: np.zeros(val.shape) for key, val in maps.items()}
    se["normal"] = np.zeros((H, W))
    return maps, se


# --------------------------------------------------------------------------- compiled kernels
# The per-triangle and per-chord work runs in numba-compiled loops over the same formulas the
# module notes state (float64, no fast-math, so every operation rounds as in numpy); nothing
# is kept per triangle but the pieces' (face, pixel, area).  Sums run in a fixed order (faces
# in order, pixels row-major in each face's box, a pixel's rays in order), so the maps are
# deterministic.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def _k_face_cells(face: int, nc1: int, ncell: int) -> tuple[int, int, tuple[int, int, int], tuple[int, int, int]]:
    """Cell ``(r, c)`` of a face (:class:`Mesh` face order) and its vertices' rows and columns."""
    upper = face >= ncell
    cell = face - ncell if upper else face
    r, c = cell // nc1, cell % nc1
    if upper:          # (r, c), (r+1, c+1), (r, c+1)
        return r, c, (r, r + 1, r), (c, c + 1, c + 1)
    return r, c, (r, r + 1, r + 1), (c, c, c + 1)   # (r, c), (r+1, c), (r+1, c+1)


@_jit
def _k_face_points(hgt: Any, i0: int, j0: int, s: float, rr: tuple[int, int, int], cc: tuple[int, int, int],
                   P: Any) -> None:
    """World vertices ``P`` (3, 3) of the face with vertex rows ``rr`` and columns ``cc``."""
    for k in range(3):
        P[k, 0] = (j0 + cc[k]) * s
        P[k, 1] = -(i0 + rr[k]) * s
        P[k, 2] = hgt[rr[k], cc[k]]


@_jit
def _k_face(hgt: Any, U: Any, V: Any, cells: Any, nview: int, idx: int, nc1: int, ncell: int, i0: int, j0: int,
            s: float, P: Any, T: Any) -> tuple[int, int, int, bool]:
    """View face ``idx`` (lower faces of ``cells`` first, then the upper ones): world vertices ``P`` (3, 3) and
    image vertices ``T`` (3, 2) filled in; returns (face id, cell row, cell column, upper)."""
    upper = idx >= nview
    face = cells[idx - nview] + ncell if upper else cells[idx]
    r, c, rr, cc = _k_face_cells(face, nc1, ncell)
    _k_face_points(hgt, i0, j0, s, rr, cc, P)
    for k in range(3):
        T[k, 0] = U[rr[k], cc[k]]
        T[k, 1] = V[rr[k], cc[k]]
    return face, r, c, upper


@_jit
def _k_plane(P: Any) -> tuple[float, float, float, float]:
    """Upward normal ``N`` (unnormalised) and offset ``k = N·P₀`` of a face ``P`` (3, 3)."""
    ax, ay, az = P[1, 0] - P[0, 0], P[1, 1] - P[0, 1], P[1, 2] - P[0, 2]
    bx, by, bz = P[2, 0] - P[0, 0], P[2, 1] - P[0, 1], P[2, 2] - P[0, 2]
    n0 = ay * bz - az * by
    n1 = az * bx - ax * bz
    n2 = ax * by - ay * bx
    return n0, n1, n2, n0 * P[0, 0] + n1 * P[0, 1] + n2 * P[0, 2]


@_jit
def _k_box(T: Any) -> tuple[float, float, float, float]:
    """Bounding box ``(u_lo, u_hi, v_lo, v_hi)`` of an image triangle ``T`` (3, 2)."""
    return (min(min(T[0, 0], T[1, 0]), T[2, 0]), max(max(T[0, 0], T[1, 0]), T[2, 0]),
            min(min(T[0, 1], T[1, 1]), T[2, 1]), max(max(T[0, 1], T[1, 1]), T[2, 1]))


@_jit
def _k_pixel_range(lo: float, hi: float, n: int) -> tuple[int, int]:
    """First and last pixel index (clipped to ``[0, n−1]``) of a box side."""
    a, b = int(math.floor(lo)), int(math.floor(hi))
    return min(max(a, 0), n - 1), min(max(b, 0), n - 1)


@_jit
def _k_clip_half(px: Any, py: Any, n: int, axis: int, bound: float, above: bool, qx: Any, qy: Any) -> int:
    """Sutherland–Hodgman step: keep the part of polygon ``(px, py)[:n]`` with coordinate ``axis`` ≥ ``bound``
    (``above``) or ≤; the result, written back into ``px, py``, has the returned vertex count."""
    sgn = 1.0 if above else -1.0
    m = 0
    for k in range(n):
        k1 = k + 1 if k + 1 < n else 0
        dc = sgn * ((px[k] if axis == 0 else py[k]) - bound)
        dn = sgn * ((px[k1] if axis == 0 else py[k1]) - bound)
        inc, inn = dc >= 0, dn >= 0
        if inc:
            qx[m], qy[m] = px[k], py[k]
            m += 1
        if inc != inn:
            t = dc / (dc - dn)
            ix = px[k] + t * (px[k1] - px[k])
            iy = py[k] + t * (py[k1] - py[k])
            if axis == 0:
                ix = bound
            else:
                iy = bound
            qx[m], qy[m] = ix, iy
            m += 1
    for k in range(m):
        px[k], py[k] = qx[k], qy[k]
    return m


@_jit
def _k_clip_pixel(T: Any, box: tuple[float, float, float, float], col: int, row: int, px: Any, py: Any, qx: Any,
                  qy: Any) -> int:
    """Image triangle ``T`` clipped to pixel ``[col, col+1] × [row, row+1]``: polygon in ``px, py``, vertex count.

    Only the lines the triangle's box crosses clip (a polygon inside the triangle cannot cross a line its box
    does not); a box on the far side of a line gives 0.
    """
    for k in range(3):
        px[k], py[k] = T[k, 0], T[k, 1]
    n = 3
    for step in range(4):
        axis = step // 2
        above = step % 2 == 0
        bound = float((col if axis == 0 else row) + (0 if above else 1))
        lo, hi = (box[0], box[1]) if axis == 0 else (box[2], box[3])
        if above and hi <= bound or not above and lo >= bound:
            return 0
        if lo < bound < hi:
            n = _k_clip_half(px, py, n, axis, bound, above, qx, qy)
    return n


@_jit
def _k_polygon_area(px: Any, py: Any, n: int) -> float:
    """Area of a convex polygon (shoelace)."""
    acc = 0.0
    for j in range(n):
        j1 = j + 1 if j + 1 < n else 0
        acc += px[j] * py[j1] - py[j] * px[j1]
    return 0.5 * abs(acc)


@_jit
def _k_pairs(hgt: Any, U: Any, V: Any, cells: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int,
             W: int, persp: bool, d: float) -> tuple[int, int, float]:
    """Counts of the geometry pass: (face, pixel) box pairs of the back faces and of the front faces, and the
    largest depth spread δ of the view faces."""
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    nview = cells.size
    nb = nf = 0
    dmax = 0.0
    for idx in range(2 * nview):
        _k_face(hgt, U, V, cells, nview, idx, nc1, ncell, i0, j0, s, P, T)
        box = _k_box(T)
        a0, a1 = _k_pixel_range(box[0], box[1], W)
        b0, b1 = _k_pixel_range(box[2], box[3], H)
        cnt = max(a1 - a0 + 1, 0) * max(b1 - b0 + 1, 0)
        e1u, e1v = T[1, 0] - T[0, 0], T[1, 1] - T[0, 1]
        e2u, e2v = T[2, 0] - T[0, 0], T[2, 1] - T[0, 1]
        if e1u * e2v - e1v * e2u < 0:       # clockwise in the image (v points down): faces the camera
            nf += cnt
        else:
            nb += cnt
        if persp:
            w0, w1, w2 = d - P[0, 2], d - P[1, 2], d - P[2, 2]
            wmin = min(min(w0, w1), w2)
            dmax = max(dmax, (max(max(w0, w1), w2) - wmin) / wmin)
    return nb, nf, dmax


@_jit
def _k_fold_mark(hgt: Any, U: Any, V: Any, cells: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int,
                 W: int, sliver: float, fold: Any) -> None:
    """Mark the pixels into which a back-facing face projects (clipped area above ``sliver``)."""
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    px, py, qx, qy = np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    nview = cells.size
    for idx in range(2 * nview):
        _k_face(hgt, U, V, cells, nview, idx, nc1, ncell, i0, j0, s, P, T)
        e1u, e1v = T[1, 0] - T[0, 0], T[1, 1] - T[0, 1]
        e2u, e2v = T[2, 0] - T[0, 0], T[2, 1] - T[0, 1]
        if e1u * e2v - e1v * e2u < 0:
            continue
        box = _k_box(T)
        a0, a1 = _k_pixel_range(box[0], box[1], W)
        b0, b1 = _k_pixel_range(box[2], box[3], H)
        for row in range(b0, b1 + 1):
            for col in range(a0, a1 + 1):
                if fold[row * W + col]:
                    continue
                n = _k_clip_pixel(T, box, col, row, px, py, qx, qy)
                if n and _k_polygon_area(px, py, n) > sliver:
                    fold[row * W + col] = True


@_jit
def _k_integrate(hgt: Any, alb: Any, U: Any, V: Any, cells: Any, nc1: int, ncell: int, i0: int, j0: int, s: float,
                 H: int, W: int, cx: float, cy: float, fp: float, d: float, persp: bool, rule_b: Any, rule_w: Any,
                 rule_n: Any, dlt_max: float, sliver: float, fold: Any, sums: Any, pf: Any, pp: Any, pa: Any,
                 ff: Any, fpx: Any) -> tuple[int, int]:
    """Clip every front face to the pixels its box overlaps and integrate the pieces (see
    :func:`footprint_truth`): per-pixel sums ``sums`` (npix, 19) — area, ∫z, area·p, area·q, area·n̂ (3),
    ∫ρ (3), ∫ρ_c·n̂ (9) —, the pieces' (face, pixel, area) in ``pf, pp, pa``, and the (face, pixel) pairs
    over fold pixels in ``ff, fpx`` (not integrated).  Returns the two counts.
    """
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    px, py, qx, qy = np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    Xv, Yv, Dv = np.empty(8), np.empty(8), np.empty(8)
    nview = cells.size
    npc = nfo = 0
    for idx in range(2 * nview):
        face, r, c, upper = _k_face(hgt, U, V, cells, nview, idx, nc1, ncell, i0, j0, s, P, T)
        e1u, e1v = T[1, 0] - T[0, 0], T[1, 1] - T[0, 1]
        e2u, e2v = T[2, 0] - T[0, 0], T[2, 1] - T[0, 1]
        if not e1u * e2v - e1v * e2u < 0:
            continue
        box = _k_box(T)
        a0, a1 = _k_pixel_range(box[0], box[1], W)
        b0, b1 = _k_pixel_range(box[2], box[3], H)
        n0, n1, n2, kk = _k_plane(P)
        nlen = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        h0, h1, h2 = n0 / nlen, n1 / nlen, n2 / nlen
        p, q = -n0 / n2, -n1 / n2
        ox = cx / s - j0 - c
        oy = -cy / s - i0 - r
        level = 0
        if persp:
            ta = kk - (n0 * cx + n1 * cy + n2 * d)
            tb = (-n0 * W + n1 * H) * fp / (2 * d) - n2
            tc, td = n0 * fp / d, -n1 * fp / d
            w0, w1, w2 = d - P[0, 2], d - P[1, 2], d - P[2, 2]
            wmin = min(min(w0, w1), w2)
            dl = (max(max(w0, w1), w2) - wmin) / wmin
            level = int(math.ceil(math.log2(max(dl, dlt_max) / dlt_max) - 1e-12))
        else:
            ta = tb = tc = td = 0.0
        z0, zx, zy = (kk - n0 * cx - n1 * cy) / n2, -n0 / n2, -n1 / n2
        nq = rule_n[level]
        # albedo of the cell: ρ = ρ00 + α(ρ01 − ρ00) + β(ρ10 − ρ00) + αβ(ρ00 − ρ01 − ρ10 + ρ11)
        for row in range(b0, b1 + 1):
            for col in range(a0, a1 + 1):
                pix = row * W + col
                if fold[pix]:
                    ff[nfo], fpx[nfo] = face, pix
                    nfo += 1
                    continue
                n = _k_clip_pixel(T, box, col, row, px, py, qx, qy)
                if n < 3:
                    continue
                for v in range(n):
                    Xv[v] = (px[v] - 0.5 * W) * fp
                    Yv[v] = (0.5 * H - py[v]) * fp
                    Dv[v] = tb + tc * px[v] + td * py[v]
                m0 = m1 = m2 = m3 = m4 = 0.0
                for j in range(1, n - 1):
                    ar = 0.5 * abs((px[j] - px[0]) * (py[j + 1] - py[0]) - (py[j] - py[0]) * (px[j + 1] - px[0]))
                    sz = sa = sb = sab = 0.0
                    for iq in range(nq):
                        w_a, w_b, w_c = rule_b[level, iq, 0], rule_b[level, iq, 1], rule_b[level, iq, 2]
                        X = Xv[0] * w_a + Xv[j] * w_b + Xv[j + 1] * w_c
                        Y = Yv[0] * w_a + Yv[j] * w_b + Yv[j + 1] * w_c
                        if persp:
                            t = ta / (Dv[0] * w_a + Dv[j] * w_b + Dv[j + 1] * w_c)        # d − z
                            z = d - t
                            al = ox + t * X / (d * s)
                            be = oy - t * Y / (d * s)
                        else:
                            z = z0 + zx * X + zy * Y
                            al = ox + X / s
                            be = oy - Y / s
                        wq = rule_w[level, iq]
                        sz += z * wq
                        sa += al * wq
                        sb += be * wq
                        sab += al * be * wq
                    m0 += ar
                    m1 += ar * sz
                    m2 += ar * sa
                    m3 += ar * sb
                    m4 += ar * sab
                if not m0 > sliver:
                    continue
                acc = sums[pix]
                acc[0] += m0
                acc[1] += m1
                acc[2] += m0 * p
                acc[3] += m0 * q
                acc[4] += m0 * h0
                acc[5] += m0 * h1
                acc[6] += m0 * h2
                for ch in range(3):
                    r00, r01 = alb[r, c, ch], alb[r, c + 1, ch]
                    r10, r11 = alb[r + 1, c, ch], alb[r + 1, c + 1, ch]
                    rho = m0 * r00 + m2 * (r01 - r00) + m3 * (r10 - r00) + m4 * (r00 - r01 - r10 + r11)
                    acc[7 + ch] += rho
                    acc[10 + 3 * ch] += rho * h0
                    acc[11 + 3 * ch] += rho * h1
                    acc[12 + 3 * ch] += rho * h2
                pf[npc], pp[npc], pa[npc] = face, pix, m0
                npc += 1
    return npc, nfo


@_jit
def _k_line_max_phi(hf: Any, nr: int, nc: int, i0: int, j0: int, s: float, x0: float, y0: float, e0: float,
                    e1: float, tan_e: float, reach: float, stop: float) -> float:
    """Maximum of ``φ`` on the mesh along ``X₀ + rℓ``, ``0 < r ≤ reach`` (:func:`line_max_phi`), or a value
    above ``stop`` as soon as one is found (−inf if the line crosses no edge)."""
    X0, Y0 = x0 / s - j0, -y0 / s - i0
    dX, dY = e0 / s, -e1 / s
    base = (x0 * e0 + y0 * e1) * tan_e
    out = -np.inf
    for kind in range(3):
        if kind == 0:
            g0, rate = X0, dX
        elif kind == 1:
            g0, rate = Y0, dY
        else:
            g0, rate = X0 - Y0, dX - dY
        if abs(rate) < 1e-12:
            continue
        sgn = 1.0 if rate > 0 else -1.0
        first = math.floor(g0) + 1 if rate > 0 else math.ceil(g0) - 1
        k = 0
        while True:
            gm = first + sgn * k
            k += 1
            r = (gm - g0) / rate
            if r > reach:
                break
            if not r > 0:
                continue
            if kind == 0:          # X = c: edge (Y, c)–(Y+1, c)
                cf = gm
                Y = Y0 + r * dY
                rf = math.floor(Y)
                t = Y - rf
                step, rows_max, cols_max = nc, nr - 1, nc
            elif kind == 1:        # Y = row: edge (row, X)–(row, X+1)
                rf = gm
                Xc = X0 + r * dX
                cf = math.floor(Xc)
                t = Xc - cf
                step, rows_max, cols_max = 1, nr, nc - 1
            else:                  # X − Y = k: edge (c − k, c)–(c − k + 1, c + 1)
                Xc = X0 + r * dX
                cf = math.floor(Xc)
                t = Xc - cf
                rf = cf - gm
                step, rows_max, cols_max = nc + 1, nr - 1, nc - 1
            ri, ci = int(rf), int(cf)
            if ri < 0 or ri >= rows_max or ci < 0 or ci >= cols_max:
                continue
            i = ri * nc + ci
            val = hf[i]
            val += t * (hf[i + step] - val)
            val -= r * tan_e
            if val > out:
                out = val
                if out - base > stop:
                    return out - base
    return out - base


@_jit
def _k_line_span(pa: Any, pb: Any, n: int, b: float) -> tuple[float, float]:
    """``[a_min, a_max]`` of the line ``b = const`` inside a convex polygon with vertex coordinates ``(a, b)``."""
    lo, hi = np.inf, -np.inf
    for i in range(n):
        i1 = i + 1 if i + 1 < n else 0
        db = pb[i1] - pb[i]
        t = (b - pb[i]) / db
        if db != 0 and t >= 0 and t <= 1:
            a = pa[i] + t * (pa[i1] - pa[i])
            lo = min(lo, a)
            hi = max(hi, a)
    return lo, hi


@_jit
def _k_lit(hgt: Any, U: Any, V: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int, W: int, cx: float,
           cy: float, fp: float, d: float, persp: bool, pf: Any, pp: Any, pa: Any, facing: Any, cert: Any,
           rise: Any, hahead: Any, br0: int, bc0: int, e0: float, e1: float, tan_e: float, pitch: float,
           rng: Any, snap: float, out: Any) -> tuple[int, int]:
    """Shadowed area per pixel ``out`` (3, npix) of one light — pooled, even and odd chords — from the pieces
    not certified lit: the whole piece if it faces away, else ``1 − lit fraction`` of its chords
    (:func:`footprint_truth`).  Returns (uncertain pieces, chords)."""
    nr, nc = hgt.shape
    hf = hgt.ravel()
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    px, py, qx, qy = np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    ua, ub = np.empty(8), np.empty(8)          # polygon vertices on the face, along ℓ and across
    fa, fb = np.empty(3), np.empty(3)          # face vertices along ℓ and across
    q0, q1 = -e1, e0                           # perp
    tp, lp = np.empty(3), np.empty(3)          # total and lit chord weights: all, even, odd chords
    n_unc = n_ch = 0
    for ip in range(pf.size):
        face = pf[ip]
        if cert[face]:
            continue
        pix = pp[ip]
        area = pa[ip]
        if not facing[face]:
            out[0, pix] += area
            out[1, pix] += area
            out[2, pix] += area
            continue
        n_unc += 1
        r, c, rr, cc = _k_face_cells(face, nc1, ncell)
        _k_face_points(hgt, i0, j0, s, rr, cc, P)
        for k in range(3):
            T[k, 0] = U[rr[k], cc[k]]
            T[k, 1] = V[rr[k], cc[k]]
            fa[k] = P[k, 0] * e0 + P[k, 1] * e1
            fb[k] = P[k, 0] * q0 + P[k, 1] * q1
        n0, n1, n2, kk = _k_plane(P)
        col, row = pix % W, pix // W
        box = _k_box(T)
        whole = box[0] >= col and box[1] <= col + 1 and box[2] >= row and box[3] <= row + 1
        bmin, bmax = min(min(fb[0], fb[1]), fb[2]), max(max(fb[0], fb[1]), fb[2])
        nv = 3
        if not whole:
            nv = _k_clip_pixel(T, box, col, row, px, py, qx, qy)
            bmin, bmax = np.inf, -np.inf
            for v in range(nv):
                X = (px[v] - 0.5 * W) * fp
                Y = (0.5 * H - py[v]) * fp
                if persp:
                    dx, dy = X / d, Y / d
                    t = (kk - n0 * cx - n1 * cy - n2 * d) / (n0 * dx + n1 * dy - n2)
                    x, y = cx + t * dx, cy + t * dy
                else:
                    x, y = cx + X, cy + Y
                ua[v] = x * e0 + y * e1
                ub[v] = x * q0 + y * q1
                bmin = min(bmin, ub[v])
                bmax = max(bmax, ub[v])
        m = 2 * max(1, int(math.ceil((bmax - bmin) / pitch - 1e-9)))
        # along the chord's line z is linear in a: z = zc0 + zc1·a
        zc1 = -(n0 * e0 + n1 * e1) / n2
        rise_c = rise[r - br0, c - bc0]
        ahead_c = hahead[r - br0, c - bc0]
        for k in range(3):
            tp[k] = 0.0
            lp[k] = 0.0
        for kc in range(m):
            b = bmin + (kc + rng.random()) * (bmax - bmin) / m
            f_in, a1 = _k_line_span(fa, fb, 3, b)
            if whole:
                a_in, a_out = f_in, a1
            else:
                a_in, a_out = _k_line_span(ua, ub, nv, b)
            n_ch += 1
            if not (np.isfinite(a_in) and np.isfinite(a_out) and np.isfinite(a1) and a_out > a_in):
                continue
            zc0 = (kk - b * (n0 * q0 + n1 * q1)) / n2
            z_in, z_out, z1 = zc0 + zc1 * a_in, zc0 + zc1 * a_out, zc0 + zc1 * a1
            phi_in, phi_out, phi1 = z_in - a_in * tan_e, z_out - a_out * tan_e, z1 - a1 * tan_e
            S = phi1
            if not phi1 >= rise_c:
                reach = max((ahead_c - z1) / tan_e, 0.0) + 1e-12
                S = max(S, _k_line_max_phi(hf, nr, nc, i0, j0, s, a1 * e0 + b * q0, a1 * e1 + b * q1, e0, e1,
                                           tan_e, reach, max(phi_in, phi_out)))
            dphi = phi_in - phi_out
            if dphi > 0:
                frac = (phi_in - S) / dphi
            else:
                frac = 1.0 if phi_out >= S else 0.0
            frac = min(max(frac, 0.0), 1.0)
            if frac > 1 - snap:
                frac = 1.0
            elif frac < snap:
                frac = 0.0
            a_star = a_in + frac * (a_out - a_in)
            if persp:
                w_in, w_out, w_star = d - z_in, d - z_out, d - (zc0 + zc1 * a_star)
                t_ = (a_out - a_in) * (w_in + w_out) / (2.0 * w_in * w_in * w_out * w_out)
                l_ = (a_star - a_in) * (w_in + w_star) / (2.0 * w_in * w_in * w_star * w_star)
            else:
                t_, l_ = a_out - a_in, a_star - a_in
            lit = t_ if frac == 1.0 else (0.0 if frac == 0.0 else l_)
            tp[0] += t_
            lp[0] += lit
            tp[1 + kc % 2] += t_
            lp[1 + kc % 2] += lit
        for k in range(3):
            ratio = lp[k] / tp[k] if tp[k] > 0 else 1.0
            out[k, pix] += area * (1.0 - min(max(ratio, 0.0), 1.0))
    return n_unc, n_ch


@_jit
def _k_fold_rays(hgt: Any, alb: Any, U: Any, V: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int,
                 W: int, cx: float, cy: float, fp: float, d: float, persp: bool, fold_idx: Any, cstart: Any,
                 cface: Any, n_axis: int, jit: Any, e: float, res: Any, hit_slot: Any, hit_ray: Any, hit_face: Any,
                 hit_x: Any) -> int:
    """One ray pattern over the fold pixels: each ray resolved to the nearest front face whose image holds it
    (candidates ``cface[cstart[i]:cstart[i+1]]`` of fold pixel ``i``, first of equal heights); sums of the hit
    values per pixel into ``res`` (nf, 19) — height, p, q, n̂ (3), ρ (3), ρ_c·n̂ (9), hits — and each hit's
    (slot, ray, face, point) into the ``hit_*`` arrays.  Returns the hit count."""
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    per = n_axis * n_axis
    nh = 0
    for sl in range(fold_idx.size):
        col, row = fold_idx[sl] % W, fold_idx[sl] // W
        for ir in range(per):
            u = col + (ir % n_axis) / n_axis + jit[sl, ir, 0] / n_axis
            v = row + (ir // n_axis) / n_axis + jit[sl, ir, 1] / n_axis
            best = -np.inf
            bf = -1
            bx = by = 0.0
            for ic in range(cstart[sl], cstart[sl + 1]):
                face = cface[ic]
                r, c, rr, cc = _k_face_cells(face, nc1, ncell)
                neg = pos = False
                for k in range(3):
                    k1 = k + 1 if k < 2 else 0
                    du = U[rr[k1], cc[k1]] - U[rr[k], cc[k]]
                    dv = V[rr[k1], cc[k1]] - V[rr[k], cc[k]]
                    dd = du * (v - V[rr[k], cc[k]]) - dv * (u - U[rr[k], cc[k]])
                    neg = neg or dd < 0
                    pos = pos or dd > 0
                if neg and pos:
                    continue
                _k_face_points(hgt, i0, j0, s, rr, cc, P)
                n0, n1, n2, kk = _k_plane(P)
                X = (u - 0.5 * W) * fp
                Y = (0.5 * H - v) * fp
                if persp:
                    dx, dy = X / d, Y / d
                    t = (kk - n0 * cx - n1 * cy - n2 * d) / (n0 * dx + n1 * dy - n2)
                    x, y, z = cx + t * dx, cy + t * dy, d - t
                else:
                    x, y = cx + X, cy + Y
                    z = (kk - n0 * x - n1 * y) / n2
                if z > best:
                    best, bf, bx, by = z, face, x, y
            if bf < 0:
                continue
            face = bf
            r, c, rr, cc = _k_face_cells(face, nc1, ncell)
            _k_face_points(hgt, i0, j0, s, rr, cc, P)
            n0, n1, n2, kk = _k_plane(P)
            nlen = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
            h = (n0 / nlen, n1 / nlen, n2 / nlen)
            al = bx / s - (j0 + c)
            be = -by / s - (i0 + r)
            acc = res[sl]
            acc[0] += best
            acc[1] += -n0 / n2
            acc[2] += -n1 / n2
            for k in range(3):
                acc[3 + k] += h[k]
            for ch in range(3):
                rho = (0.0 + (1 - al) * (1 - be) * alb[r, c, ch] + al * (1 - be) * alb[r, c + 1, ch]
                       + (1 - al) * be * alb[r + 1, c, ch] + al * be * alb[r + 1, c + 1, ch])
                acc[6 + ch] += rho
                for k in range(3):
                    acc[9 + 3 * ch + k] += e * rho * h[k]
            acc[18] += 1.0
            hit_slot[nh], hit_ray[nh], hit_face[nh] = sl, ir, face
            hit_x[nh, 0], hit_x[nh, 1], hit_x[nh, 2] = bx, by, best
            nh += 1
    return nh


@_jit
def _k_points_lit(hgt: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, faces: Any, X: Any, facing: Any,
                  cert: Any, rise: Any, hahead: Any, br0: int, bc0: int, e0: float, e1: float, tan_e: float,
                  vertical: bool, out: Any) -> None:
    """Whether points ``X`` (n, 3) of mesh faces ``faces`` see the light (exact), into ``out``."""
    nr, nc = hgt.shape
    hf = hgt.ravel()
    for i in range(faces.size):
        face = faces[i]
        ok = facing[face]
        if ok and not cert[face] and not vertical:
            cell = face - ncell if face >= ncell else face
            r, c = cell // nc1, cell % nc1
            x, y, z = X[i, 0], X[i, 1], X[i, 2]
            phi = z - (x * e0 + y * e1) * tan_e
            if not phi >= rise[r - br0, c - bc0]:
                reach = max((hahead[r - br0, c - bc0] - z) / tan_e, 0.0) + 1e-12
                ok = phi >= _k_line_max_phi(hf, nr, nc, i0, j0, s, x, y, e0, e1, tan_e, reach, phi)
        out[i] = ok


# --------------------------------------------------------------------------- lit: certification
def _light_frame(L: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """Horizontal direction ℓ (unit) and tan ε of a light, or None for a vertical light (no cast shadows)."""
    hor = math.hypot(L[0], L[1])
    if hor <= 1e-12 * abs(L[2]):
        return None
    return np.array([L[0] / hor, L[1] / hor]), float(L[2] / hor)


def _strip_offsets(e: NDArray[np.float64], t0: float, t1: float) -> NDArray[np.int64]:
    """Cell offsets ``(dr, dc)`` whose unit cell meets ``unit cell + [t0, t1]·e`` (e in (col, row) cell units).

    A cell at offset ``o`` meets the swept square iff the segment ``[t0, t1]·e``
    meets the box ``o + [−1, 1]²`` (Minkowski difference); closed, so conservative.
    """
    p0, p1 = t0 * e, t1 * e
    lo = np.floor(np.minimum(p0, p1)).astype(int) - 1
    hi = np.ceil(np.maximum(p0, p1)).astype(int) + 1
    dc, dr = np.meshgrid(np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij")
    dc, dr = dc.ravel(), dr.ravel()
    tlo = np.full(dc.shape, t0)
    thi = np.full(dc.shape, t1)
    eps = 1e-9
    for off, comp in ((dc, e[0]), (dr, e[1])):
        if abs(comp) < 1e-15:
            inside = (off - 1 - eps <= 0) & (0 <= off + 1 + eps)
            thi = np.where(inside, thi, -np.inf)
            continue
        ta = (off - 1 - eps) / comp
        tb = (off + 1 + eps) / comp
        tlo = np.maximum(tlo, np.minimum(ta, tb))
        thi = np.minimum(thi, np.maximum(ta, tb))
    ok = tlo <= thi
    return np.stack([dr[ok], dc[ok]], axis=1)


def _sweep_intervals(offsets: NDArray[np.int64]) -> NDArray[np.int64]:
    """Offsets ``(dr, dc)`` as runs ``(dr, dc_lo, dc_hi)`` of consecutive columns, for :func:`_k_sweep`."""
    if offsets.size == 0:
        return np.zeros((0, 3), np.int64)
    o = offsets[np.lexsort((offsets[:, 1], offsets[:, 0]))]
    brk = np.flatnonzero((np.diff(o[:, 0]) != 0) | (np.diff(o[:, 1]) != 1)) + 1
    starts = np.concatenate([[0], brk])
    stops = np.concatenate([brk, [len(o)]]) - 1
    return np.stack([o[starts, 0], o[starts, 1], o[stops, 1]], axis=1).astype(np.int64)


@_jit
def _k_sweep(a: Any, a0: int, a1: int, b0: int, b1: int, runs: Any, out: Any) -> None:
    """``out[r, c] = max`` over the offsets of ``a[a0 + r + dr, b0 + c + dc]`` (−inf outside ``a``), the
    offsets given as runs ``(dr, dc_lo, dc_hi)``: a sliding-window maximum along each source row
    (van Herk / Gil–Werman: three comparisons per cell whatever the run's length).  ``out`` starts at −inf."""
    nR, nC = a.shape
    nb = b1 - b0
    wmax = 1
    for k in range(runs.shape[0]):
        wmax = max(wmax, runs[k, 2] - runs[k, 1] + 1)
    x = np.empty(nb + wmax)
    g = np.empty(nb + wmax)
    hh = np.empty(nb + wmax)
    for k in range(runs.shape[0]):
        dr, lo, w = runs[k, 0], runs[k, 1], runs[k, 2] - runs[k, 1] + 1
        n = nb + w - 1
        for r in range(a1 - a0):
            sr = a0 + r + dr
            if sr < 0 or sr >= nR:
                continue
            for t in range(n):
                col = b0 + lo + t
                x[t] = a[sr, col] if 0 <= col < nC else -np.inf
            orow = out[r]
            if w <= 3:
                for c in range(nb):
                    m = x[c]
                    for t in range(1, w):
                        if x[c + t] > m:
                            m = x[c + t]
                    if m > orow[c]:
                        orow[c] = m
                continue
            for t in range(n):             # prefix maxima within blocks of w
                g[t] = x[t] if t % w == 0 or x[t] > g[t - 1] else g[t - 1]
            for t in range(n - 1, -1, -1):  # suffix maxima within blocks of w
                hh[t] = x[t] if t == n - 1 or (t + 1) % w == 0 or x[t] > hh[t + 1] else hh[t + 1]
            for c in range(nb):
                m = hh[c] if hh[c] > g[c + w - 1] else g[c + w - 1]
                if m > orow[c]:
                    orow[c] = m


@_jit
def _k_facing(h: Any, s: float, L0: float, L1: float, L2: float, out: Any) -> None:
    """Whether each face (face order) faces the light: ``n·L > 0`` with the normals of :attr:`Mesh.normals`."""
    nr, nc = h.shape
    nc1 = nc - 1
    ncell = (nr - 1) * nc1
    for r in range(nr - 1):
        for c in range(nc1):
            h00, h10, h11, h01 = h[r, c], h[r + 1, c], h[r + 1, c + 1], h[r, c + 1]
            k = r * nc1 + c
            out[k] = s * (h10 - h11) * L0 + s * (h10 - h00) * L1 + s * s * L2 > 0
            out[ncell + k] = s * (h00 - h01) * L0 + s * (h11 - h01) * L1 + s * s * L2 > 0


@_jit
def _k_up32(v: float) -> np.float32:
    """The smallest float32 ``>= v`` (an upper bound stays one at half the memory)."""
    b = np.float32(v)
    if b < v:
        b = np.nextafter(b, np.float32(np.inf))
    return b


@_jit
def _k_certify(h: Any, region: Any, block: Any, i0: int, j0: int, s: float, e0: float, e1: float, tan_e: float,
               facing: Any, offsets: Any, runs: Any, mode: int, cert: Any, rise32: Any, hahead32: Any) -> None:
    """:func:`certified_lit` for the cells of ``block`` ``(r0, r1, c0, c1)``, sweeping the cells of
    ``region`` ``(R0, R1, C0, C1)`` (vertex rows ``R0..R1``) along the strip ``offsets`` ``(dr, dc)``
    (also given as ``runs``, :func:`_sweep_intervals`): ``cert`` (faces, face order) set for the block's
    faces proven lit; ``rise32`` (block cells) the largest φ of a face-away triangle met by each cell's
    sweep and ``hahead32`` the largest height met, both rounded up to float32.

    Both maxima are exact maxima over the same sets whichever way they are found: ``rise`` by scattering
    each face-away cell's φ to the cells whose sweep meets it when there are few such cells (most face the
    light), else by the sliding-window sweep (:func:`_k_sweep`); ``hahead`` is read only at the cells
    holding a face that faces the light and is not certified, so it is gathered there (or swept, if that
    is cheaper) and left +inf (a bound that is always safe) elsewhere.  ``mode``: 0 chooses the cheaper
    way, 1 always scatters / gathers, 2 always sweeps (the tests check that all give the same).
    """
    R0, R1, C0, C1 = region[0], region[1], region[2], region[3]
    r0, r1, c0, c1 = block[0], block[1], block[2], block[3]
    nc1 = h.shape[1] - 1
    ncell = (h.shape[0] - 1) * nc1
    nR, nC = R1 - R0 + 1, C1 - C0 + 1
    nbr, nbc = r1 - r0, c1 - c0
    a0, b0 = r0 - R0, c0 - C0
    phi = np.empty((nR, nC))
    big = 0.0
    for r in range(nR):
        y = -(i0 + R0 + r) * s
        for c in range(nC):
            x = (j0 + C0 + c) * s
            v = h[R0 + r, C0 + c] - (x * e0 + y * e1) * tan_e
            phi[r, c] = v
            big = max(big, abs(v))
    tol = 1e-12 * (1.0 + big)
    rise = np.empty((nR - 1, nC - 1))
    hcell = np.empty((nR - 1, nC - 1))
    n_src = 0
    for r in range(nR - 1):
        for c in range(nC - 1):
            p00, p10, p11, p01 = phi[r, c], phi[r + 1, c], phi[r + 1, c + 1], phi[r, c + 1]
            k = (R0 + r) * nc1 + C0 + c
            lo = -np.inf if facing[k] else max(max(p00, p10), p11)
            up = -np.inf if facing[ncell + k] else max(max(p00, p11), p01)
            rise[r, c] = max(lo, up)
            if rise[r, c] > -np.inf:
                n_src += 1
            g, hb, hc, hd = h[R0 + r, C0 + c], h[R0 + r + 1, C0 + c], h[R0 + r + 1, C0 + c + 1], h[R0 + r, C0 + c + 1]
            hcell[r, c] = max(max(g, hb), max(hc, hd))
    n_off = offsets.shape[0]
    dense = 4 * nbr * nbc * runs.shape[0]          # operations of a sweep (about 4 per cell and run)
    ahead = np.full((nbr, nbc), -np.inf)
    if mode == 1 or mode == 0 and n_src * n_off <= dense:
        for r in range(nR - 1):
            for c in range(nC - 1):
                v = rise[r, c]
                if v == -np.inf:
                    continue
                for k in range(n_off):
                    tr, tc = r - offsets[k, 0] - a0, c - offsets[k, 1] - b0
                    if 0 <= tr < nbr and 0 <= tc < nbc and v > ahead[tr, tc]:
                        ahead[tr, tc] = v
    else:
        _k_sweep(rise, a0, r1 - R0, b0, c1 - C0, runs, ahead)
    n_unc = 0
    for r in range(nbr):
        for c in range(nbc):
            rr, cc = a0 + r, b0 + c
            p00, p10, p11, p01 = phi[rr, cc], phi[rr + 1, cc], phi[rr + 1, cc + 1], phi[rr, cc + 1]
            k = (r0 + r) * nc1 + c0 + c
            a = ahead[r, c]
            cert[k] = facing[k] and a <= min(min(p00, p10), p11) - tol
            cert[ncell + k] = facing[ncell + k] and a <= min(min(p00, p11), p01) - tol
            rise32[r, c] = _k_up32(a)
            if facing[k] and not cert[k] or facing[ncell + k] and not cert[ncell + k]:
                n_unc += 1
    if mode == 1 or mode == 0 and n_unc * n_off <= dense:
        for r in range(nbr):
            for c in range(nbc):
                k = (r0 + r) * nc1 + c0 + c
                if not (facing[k] and not cert[k] or facing[ncell + k] and not cert[ncell + k]):
                    hahead32[r, c] = np.float32(np.inf)
                    continue
                m = -np.inf
                for j in range(n_off):
                    sr, sc = a0 + r + offsets[j, 0], b0 + c + offsets[j, 1]
                    if 0 <= sr < nR - 1 and 0 <= sc < nC - 1 and hcell[sr, sc] > m:
                        m = hcell[sr, sc]
                hahead32[r, c] = _k_up32(m)
    else:
        hahead = np.full((nbr, nbc), -np.inf)
        _k_sweep(hcell, a0, r1 - R0, b0, c1 - C0, runs, hahead)
        for r in range(nbr):
            for c in range(nbc):
                hahead32[r, c] = _k_up32(hahead[r, c])


@dataclass(frozen=True)
class _Light:
    """Per-light data: faces facing it and certified lit (all mesh faces), and the reach bound per cell."""

    L: NDArray[np.float64]
    facing: NDArray[np.bool_]
    cert: NDArray[np.bool_]
    frame: tuple[NDArray[np.float64], float] | None
    block: tuple[int, int, int, int]
    hahead: NDArray[np.float32] | None    # max height met by the sweep of each uncertain block cell (rounded
                                          # up; +inf at the others, where it is not read)
    rise: NDArray[np.float32] | None      # max φ of the face-away triangles met by the sweep (rounded up)


def _light(mesh: Mesh, L: NDArray[np.float64], block: tuple[int, int, int, int], mode: int = 0) -> _Light:
    """:func:`certified_lit` and the reach bounds of one light, for the cells of ``block`` (``mode``: see
    :func:`_k_certify`)."""
    L = np.asarray(L, np.float64)
    L = L / np.linalg.norm(L)
    h = np.ascontiguousarray(mesh.height)
    s = float(mesh.spacing)
    facing = np.empty(2 * mesh.n_cells, np.bool_)
    _k_facing(h, s, float(L[0]), float(L[1]), float(L[2]), facing)
    frame = _light_frame(L)
    if frame is None or facing.all():
        # no triangle faces away: φ decreases along every light ray, nothing casts a shadow
        return _Light(L, facing, facing.copy(), frame, block, None, None)
    ell, tan_e = frame
    nr, nc = mesh.shape
    i0, j0 = mesh.origin
    reach = (float(h.max()) - float(h.min())) / tan_e + 2 * s * math.sqrt(2)
    offsets = _strip_offsets(np.array([ell[0], -ell[1]]) / s, 0.0, reach)
    # only the cells the block's sweeps can reach: rows [R0, R1), columns [C0, C1)
    r0, r1, c0, c1 = block
    pr, pc = (int(np.abs(offsets[:, k]).max()) if offsets.size else 0 for k in (0, 1))
    region = np.array([max(0, r0 - pr), min(nr - 1, r1 + pr), max(0, c0 - pc), min(nc - 1, c1 + pc)], np.int64)
    cert = np.zeros(2 * mesh.n_cells, np.bool_)
    rise = np.empty((r1 - r0, c1 - c0), np.float32)
    hahead = np.empty((r1 - r0, c1 - c0), np.float32)
    _k_certify(h, region, np.array(block, np.int64), int(i0), int(j0), s, float(ell[0]), float(ell[1]),
               float(tan_e), facing, np.ascontiguousarray(offsets, np.int64), _sweep_intervals(offsets), int(mode),
               cert, rise, hahead)
    return _Light(L, facing, cert, frame, block, hahead, rise)


def certified_lit(mesh: Mesh, L: Sequence[float] | NDArray[np.float64]) -> NDArray[np.bool_]:
    """Faces (all of the mesh, face order) proven fully lit by light ``L`` — a conservative test.

    Along a light ray from a point ``P`` of a face ``T`` that faces the light,
    ``φ`` decreases inside every triangle that faces the light and can rise
    only inside triangles that face away.  So if every face-away triangle
    whose cell meets the sweep of ``T``'s cell along ℓ (up to the reach
    ``(max h − min h)/tan ε``, beyond which φ is below ``T``'s anyway) has all
    its vertices' φ below ``min_T φ``, φ never exceeds ``φ(P)`` ahead of any
    ``P``: the whole face is lit (φ is linear per triangle, so a triangle's
    maximum is at a vertex, and the first point where φ would exceed ``φ(P)``
    would lie on a rising triangle).  Faces not certified may still be lit.

    Parameters
    ----------
    mesh : Mesh
    L : (3,) array_like
        Light vector (``L_z > 0``).

    Returns
    -------
    ndarray of bool, shape (2·n_cells,)
    """
    nr, nc = mesh.shape
    return _light(mesh, np.asarray(L, np.float64), (0, nr - 1, 0, nc - 1)).cert



# --------------------------------------------------------------------------- lit: line test
def line_max_phi(mesh: Mesh, x0: NDArray[np.float64], y0: NDArray[np.float64], ell: NDArray[np.float64],
                 tan_e: float, reach: NDArray[np.float64]) -> NDArray[np.float64]:
    """Maximum of ``φ = h − (X·ℓ)·tan ε`` on the mesh along ``X₀ + rℓ``, ``0 < r ≤ reach`` (exact).

    φ is linear between the mesh edges a line crosses, so its maximum over
    ``(0, reach]`` is at one of the crossings (vertical edges ``x = j·s``,
    horizontal ``y = −i·s``, diagonals ``x + y = k·s``) or at ``r → 0``
    (the start, not included here); the end at ``reach`` is not included
    either (callers choose ``reach`` beyond which φ cannot matter).  Lines
    leave the mesh at its border (nothing casts shadows there, as in the
    render).  ``−inf`` where the line crosses no edge.
    """
    x0, y0 = np.asarray(x0, np.float64), np.asarray(y0, np.float64)
    reach = np.broadcast_to(np.asarray(reach, np.float64), x0.shape)
    out = np.empty(x0.shape)
    _k_line_max_phi_many(np.ascontiguousarray(mesh.height), int(mesh.origin[0]), int(mesh.origin[1]),
                         float(mesh.spacing), x0.ravel(), y0.ravel(), float(ell[0]), float(ell[1]), float(tan_e),
                         np.ascontiguousarray(reach).ravel(), out.reshape(-1))
    return out


@_jit
def _k_line_max_phi_many(hgt: Any, i0: int, j0: int, s: float, x0: Any, y0: Any, e0: float, e1: float, tan_e: float,
                         reach: Any, out: Any) -> None:
    nr, nc = hgt.shape
    hf = hgt.ravel()
    for i in range(x0.size):
        out[i] = _k_line_max_phi(hf, nr, nc, i0, j0, s, x0[i], y0[i], e0, e1, tan_e, reach[i], np.inf)


def _light_kernel_args(lt: _Light) -> tuple[Any, ...]:
    """``(rise, hahead, block row, block column, ℓx, ℓy, tan ε, vertical)`` of a light for the kernels."""
    dummy = np.zeros((1, 1), np.float32)
    if lt.frame is None:
        return dummy, dummy, 0, 0, 1.0, 0.0, 1.0, True
    ell, tan_e = lt.frame
    rise = lt.rise if lt.rise is not None else dummy
    hahead = lt.hahead if lt.hahead is not None else dummy
    return rise, hahead, lt.block[0], lt.block[2], float(ell[0]), float(ell[1]), float(tan_e), False


# --------------------------------------------------------------------------- lit: chords
def _lit_pieces(mesh: Mesh, view: Any, geo: dict[str, Any], lt: _Light, samples: int, rng: np.random.Generator,
                npix: int) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, int]]:
    """Lit fraction (estimate, standard error), flat (H·W,), of the non-fold pixels for one light.

    ``1 − (shadowed area)/(area)``, the shadowed area summed over the pieces not proven lit only: a pixel
    with none is exactly 1, one with only fully shadowed pieces exactly 0.  Each uncertain piece (facing
    the light, not certified) is crossed by ``m = 2·⌈b-extent / (2·footprint/samples)⌉ ≥ 2`` chords
    along ℓ, one jittered in each of ``m`` equal strata across ℓ; its lit fraction is the ratio of its
    chords' lit to total weights (:func:`_k_lit`).  Estimates from all chords, and from the even- and
    the odd-numbered ones (two interleaved half-density patterns whose difference gives the standard
    error, conservatively — collapsed strata).
    """
    H, W, cx, cy, fp, d, persp = _view_args(view)
    nc1, ncell, i0, j0, s = _mesh_args(mesh)
    den = geo["sums"][:, 0]
    good = den > 0
    safe = np.where(good, den, 1.0)
    shadowed = np.zeros((3, npix))
    rise, hahead, br0, bc0, e0, e1, tan_e, _ = _light_kernel_args(lt)
    n_unc, n_ch = _k_lit(np.ascontiguousarray(mesh.height), geo["U"], geo["V"], nc1, ncell, i0, j0, s, H, W, cx, cy,
                         fp, d, persp, geo["pf"], geo["pp"], geo["pa"], lt.facing, lt.cert, rise, hahead, br0, bc0,
                         e0, e1, tan_e, 2.0 * view.footprint / samples, rng, _SNAP, shadowed)
    ests = np.where(good[None, :], 1.0 - shadowed / safe[None, :], 0.0)
    return ests[0], 0.5 * np.abs(ests[1] - ests[2]), {"uncertain_pieces": int(n_unc), "chords": int(n_ch)}


# --------------------------------------------------------------------------- fold pixels
def _fold_pixels(mesh: Mesh, view: Any, geo: dict[str, Any], n_axis: int, irradiance: float,
                 rng: np.random.Generator
                 ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]], dict[str, Any]]:
    """Sampled maps of the fold pixels (in flat pixel order): estimates, standard errors, and the hits of
    the first pattern (for :func:`_fold_lit`).

    Two patterns of ``n_axis²`` stratified jittered rays per pixel; each ray
    is resolved to the nearest front-facing triangle whose projection holds
    it (:func:`_k_fold_rays`), and its hit point's values are exact (plane,
    bilinear albedo).  The lit fractions use the first pattern only, with
    the standard error from its two checkerboard halves.
    """
    H, W, cx, cy, fp, d, persp = _view_args(view)
    nc1, ncell, i0, j0, s = _mesh_args(mesh)
    fold_idx = np.flatnonzero(geo["fold"].ravel())
    nf = fold_idx.size
    order = np.argsort(geo["fpx"], kind="stable")              # candidates per fold pixel, in face order
    cface = geo["ff"][order]
    slot = np.searchsorted(fold_idx, geo["fpx"][order])
    cstart = np.zeros(nf + 1, np.int64)
    np.cumsum(np.bincount(slot, minlength=nf), out=cstart[1:])
    per = n_axis * n_axis
    e = irradiance / math.pi
    res = np.zeros((2, nf, 19))
    hits: dict[str, Any] = {}
    hgt, alb = np.ascontiguousarray(mesh.height), np.ascontiguousarray(mesh.albedo)
    for pat in range(2):
        jit = rng.random((nf, per, 2))
        hs = np.empty(nf * per, np.int64)
        hr = np.empty(nf * per, np.int64)
        hf = np.empty(nf * per, np.int64)
        hx = np.empty((nf * per, 3))
        nh = _k_fold_rays(hgt, alb, geo["U"], geo["V"], nc1, ncell, i0, j0, s, H, W, cx, cy, fp, d, persp, fold_idx,
                          cstart, cface, n_axis, jit, e, res[pat], hs, hr, hf, hx)
        if pat == 0:
            half = ((hr[:nh] // n_axis + hr[:nh] % n_axis) % 2).astype(np.int64)
            hits = {"slot": hs[:nh], "half": half, "face": hf[:nh], "X": hx[:nh], "nf": nf,
                    "n_half": np.bincount((np.arange(per) // n_axis + np.arange(per) % n_axis) % 2,
                                          minlength=2).astype(np.float64), "per": per}
    hits_n = res[:, :, 18]                       # (2, nf) ray counts
    den = np.maximum(hits_n, 1.0)
    parts = {"height": res[..., 0], "p": res[..., 1], "q": res[..., 2], "albedo": res[..., 6:9],
             "rho_normal": res[..., 9:18].reshape(2, nf, 3, 3)}
    est: dict[str, NDArray[np.float64]] = {}
    err: dict[str, NDArray[np.float64]] = {}
    for key, v in parts.items():
        m = v / den.reshape(den.shape + (1,) * (v.ndim - 2))
        est[key] = m.mean(axis=0)
        err[key] = 0.5 * np.abs(m[0] - m[1])
    normal = res[..., 3:6]
    unit = [n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300) for n in normal]
    nsum = normal.sum(axis=0)
    est["normal"] = nsum / np.maximum(np.linalg.norm(nsum, axis=-1, keepdims=True), 1e-300)
    err["normal"] = 0.5 * np.degrees(angular_error(unit[0], unit[1]))
    est["hit"] = hits_n.mean(axis=0) / per
    err["hit"] = 0.5 * np.abs(hits_n[0] - hits_n[1]) / per
    return est, err, hits


@_jit
def _k_half_counts(slot: Any, half: Any, ok: Any, out: Any) -> None:
    """``out[h, i]`` += 1 for each point with ``ok`` in slot ``i`` and checkerboard half ``h`` (exact counts)."""
    for k in range(slot.size):
        if ok[k]:
            out[half[k], slot[k]] += 1.0


def _fold_lit(mesh: Mesh, lt: _Light, hits: dict[str, Any]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lit fraction (estimate, standard error) of the fold pixels for one light from the first pattern's hits."""
    nc1, ncell, i0, j0, s = _mesh_args(mesh)
    rise, hahead, br0, bc0, e0, e1, tan_e, vertical = _light_kernel_args(lt)
    ok = np.empty(hits["face"].size, np.bool_)
    _k_points_lit(np.ascontiguousarray(mesh.height), nc1, ncell, i0, j0, s, hits["face"], hits["X"], lt.facing,
                  lt.cert, rise, hahead, br0, bc0, e0, e1, tan_e, vertical, ok)
    lit = np.zeros((2, hits["nf"]))
    _k_half_counts(hits["slot"], hits["half"], ok, lit)
    lf = lit / hits["n_half"][:, None]
    return lit.sum(axis=0) / hits["per"], 0.5 * np.abs(lf[0] - lf[1])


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
