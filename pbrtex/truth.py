"""Exact footprint ground truth of a rendered height field (pure numpy; docs/DESIGN.md §2).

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

import numpy as np
from numpy.typing import NDArray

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
_BATCH = 1 << 17
_PIECES = 1 << 14
_LINES = 1 << 13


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


def _face_planes(P: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Upward normal (unnormalised, ``n_z > 0``) and offset ``N·X = k`` of each face ``(F, 3, 3)``."""
    N = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
    return N, np.einsum("fk,fk->f", N, P[:, 0])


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


def _unproject(view: Any, u: NDArray[np.float64], v: NDArray[np.float64], N: NDArray[np.float64],
               k: NDArray[np.float64]) -> NDArray[np.float64]:
    """World point ``(..., 3)`` of the plane ``N·X = k`` seen at image position ``(u, v)``."""
    return np.stack(_unproject_parts(view, u, v, N, k), axis=-1)


def _unproject_parts(view: Any, u: NDArray[np.float64], v: NDArray[np.float64], N: NDArray[np.float64],
                     k: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_unproject` as the three coordinate arrays."""
    H, W = view.image_size
    cx, cy = view.centre
    f = view.footprint
    X = (u - 0.5 * W) * f
    Y = (0.5 * H - v) * f
    if view.camera == "orthographic":
        x, y = cx + X, cy + Y
        return x, y, (k - N[..., 0] * x - N[..., 1] * y) / N[..., 2]
    d = view.camera_distance
    dx, dy = X / d, Y / d
    t = (k - N[..., 0] * cx - N[..., 1] * cy - N[..., 2] * d) / (N[..., 0] * dx + N[..., 1] * dy - N[..., 2])
    return cx + t * dx, cy + t * dy, d - t


# --------------------------------------------------------------------------- clipping
def _bbox(tri: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bounding box ``(lo, hi)``, each ``(n, 2)``, of triangles ``(n, 3, 2)``."""
    return (np.minimum(np.minimum(tri[:, 0], tri[:, 1]), tri[:, 2]),
            np.maximum(np.maximum(tri[:, 0], tri[:, 1]), tri[:, 2]))


def _clip_halfplane(poly: NDArray[np.float64], cnt: NDArray[np.int64], axis: int, bound: NDArray[np.float64],
                    keep_above: bool) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Sutherland–Hodgman step: keep ``poly[..., axis] ≥ bound`` (or ``≤``) of convex polygons ``(n, K, 2)``."""
    n, K, _ = poly.shape
    k = np.arange(K)
    safe = np.maximum(cnt, 1)[:, None]
    nxt = np.take_along_axis(poly, ((k[None, :] + 1) % safe)[..., None].repeat(2, axis=-1), axis=1)
    sgn = 1.0 if keep_above else -1.0
    dc = sgn * (poly[..., axis] - bound[:, None])
    dn = sgn * (nxt[..., axis] - bound[:, None])
    valid = k[None, :] < cnt[:, None]
    inc, inn = dc >= 0, dn >= 0
    cross = valid & (inc != inn)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(cross, dc / (dc - dn), 0.0)
    inter = poly + t[..., None] * (nxt - poly)
    inter[..., axis] = np.where(cross, bound[:, None], inter[..., axis])
    cand = np.stack([poly, inter], axis=2).reshape(n, 2 * K, 2)          # slot 2k: vertex k, 2k+1: crossing
    keep = np.stack([valid & inc, cross], axis=2).reshape(n, 2 * K)
    new_cnt = keep.sum(axis=1)
    pos = np.cumsum(keep, axis=1) - 1
    out = np.zeros((n, K + 1, 2))
    rows = np.broadcast_to(np.arange(n)[:, None], keep.shape)
    out[rows[keep], pos[keep]] = cand[keep]
    return out, new_cnt


def _clip_to_pixels(tri: NDArray[np.float64], col: NDArray[np.int64], row: NDArray[np.int64],
                    lo: NDArray[np.float64] | None = None, hi: NDArray[np.float64] | None = None
                    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Clip image triangles ``(n, 3, 2)`` to pixel squares ``[col, col+1] × [row, row+1]``: polygons ``(n, 7, 2)``.

    Only the polygons whose triangle's bounding box crosses a clipping line go
    through :func:`_clip_halfplane` for that line (a polygon inside the
    triangle cannot cross a line its bounding box does not).
    """
    n = tri.shape[0]
    poly = np.zeros((n, 7, 2))
    poly[:, :3] = tri
    cnt = np.full(n, 3, np.int64)
    if lo is None or hi is None:
        lo, hi = _bbox(tri)
    width = 3
    for axis, bound, above in ((0, col, True), (0, col + 1, False), (1, row, True), (1, row + 1, False)):
        bound = bound.astype(np.float64)
        cut = np.flatnonzero((lo[:, axis] < bound) & (hi[:, axis] > bound) if above else
                             (hi[:, axis] > bound) & (lo[:, axis] < bound))
        if above:
            cnt[hi[:, axis] <= bound] = 0
        else:
            cnt[lo[:, axis] >= bound] = 0
        cut = cut[cnt[cut] > 0]
        if cut.size:
            p2, c2 = _clip_halfplane(poly[cut, :width], cnt[cut], axis, bound[cut], above)
            poly[cut, :width + 1] = p2
            cnt[cut] = c2
        width += 1
    return poly, cnt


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
    vf = _view_faces(mesh, view)
    lts = [_light(mesh, L, vf["block"]) for L in lights_a]
    keep = np.zeros(2 * mesh.n_cells, bool)
    for lt in lts:
        keep |= lt.facing & ~lt.cert
    geo = _geometry(mesh, view, vf, keep[vf["faces"]])
    fold = geo["fold"]
    maps, se = _maps_from_pieces(geo, npix, (H, W), irradiance)
    n_axis = fold_rays_per_axis(view.footprint, mesh.spacing, samples)
    fold_lit = None
    if fold.any():
        fmaps, fse, fold_lit = _fold_pixels(mesh, view, geo, lts, n_axis, irradiance, rng)
        idx = np.flatnonzero(fold.ravel())
        for key in fmaps:
            _put(maps[key], idx, fmaps[key])
            _put(se[key], idx, fse[key])
    lit = np.zeros((len(lts), H, W))
    lit_se = np.zeros((len(lts), H, W))
    info_l = []
    for li, lt in enumerate(lts):
        est, err, inf = _lit_pieces(mesh, view, geo, lt, samples, rng, npix)
        if fold_lit is not None:
            est[fold.ravel()] = fold_lit[0][li]
            err[fold.ravel()] = fold_lit[1][li]
        lit[li] = est.reshape(H, W)
        lit_se[li] = err.reshape(H, W)
        info_l.append(inf)
    maps["lit"], se["lit"] = lit, lit_se
    info = {"fold_pixels": int(fold.sum()), "fold_rays_per_pixel": 2 * n_axis * n_axis,
            "chords_per_pixel": samples, "camera": view.camera,
            "quadrature": "degree-2 Gauss (exact)" if view.camera == "orthographic" else "degree-5 Gauss",
            "max_delta": float(vf["delta"].max()) if vf["delta"].size else 0.0, "pieces": int(geo["fi"].size),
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


# --------------------------------------------------------------------------- geometry pass
def _view_faces(mesh: Mesh, view: Any) -> dict[str, Any]:
    """Faces whose projection may meet the image: vertices, image triangles, planes, facing, depth spread."""
    H, W = view.image_size
    nr, nc = mesh.shape
    rr, cc = np.meshgrid(np.arange(nr), np.arange(nc), indexing="ij")
    u, v = project(view, mesh._xyz(rr, cc))
    corners = lambda a: (a[:-1, :-1], a[:-1, 1:], a[1:, :-1], a[1:, 1:])  # noqa: E731
    umin, umax = np.minimum.reduce(corners(u)), np.maximum.reduce(corners(u))
    vmin, vmax = np.minimum.reduce(corners(v)), np.maximum.reduce(corners(v))
    inview = (umax > 0) & (umin < W) & (vmax > 0) & (vmin < H)
    cells = np.flatnonzero(inview.ravel())
    faces = np.concatenate([cells, cells + mesh.n_cells]).astype(np.int64)
    P = mesh.face_vertices(faces)
    uu, vv = project(view, P)
    img = np.stack([uu, vv], axis=-1)
    N, k = _face_planes(P)
    # the v axis points down, so a triangle facing the camera is clockwise in the image
    e1, e2 = img[:, 1] - img[:, 0], img[:, 2] - img[:, 0]
    front = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    if view.camera == "perspective":
        w = view.camera_distance - P[..., 2]
        wmin = np.minimum(np.minimum(w[:, 0], w[:, 1]), w[:, 2])
        delta = (np.maximum(np.maximum(w[:, 0], w[:, 1]), w[:, 2]) - wmin) / wmin
    else:
        delta = np.zeros(faces.size)
    s = mesh.spacing
    cx, cy = view.centre
    r_f, c_f, _ = mesh.face_cells(faces)
    i0, j0 = mesh.origin
    extra: dict[str, Any] = {"ox": cx / s - j0 - c_f, "oy": -cy / s - i0 - r_f, "spacing": s}
    rows, cols = np.nonzero(inview)
    block = (int(rows.min()), int(rows.max()) + 1, int(cols.min()), int(cols.max()) + 1) if cells.size else (0, 1, 0, 1)
    return {"faces": faces, "img": img, "N": N, "k": k, "front": front,
            "delta": delta, "block": block,
            "nhat": N / np.linalg.norm(N, axis=1, keepdims=True), **extra}


def _pairs(vf: dict[str, Any], sel: NDArray[np.int64], shape: tuple[int, int]
           ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """(face, col, row) for every pixel of the image each face ``sel`` overlaps by its bounding box."""
    H, W = shape
    blo, bhi = _bbox(vf["img"][sel])
    lo = np.floor(blo).astype(np.int64)
    hi = np.floor(bhi).astype(np.int64)
    c0, r0 = np.clip(lo[:, 0], 0, W - 1), np.clip(lo[:, 1], 0, H - 1)
    c1, r1 = np.clip(hi[:, 0], 0, W - 1), np.clip(hi[:, 1], 0, H - 1)
    ncol = np.maximum(c1 - c0 + 1, 0)
    cnt = ncol * np.maximum(r1 - r0 + 1, 0)
    rep = np.repeat(np.arange(sel.size), cnt)
    within = np.arange(rep.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    return sel[rep], c0[rep] + within % ncol[rep], r0[rep] + within // ncol[rep]


def _face_batches(n: int, cost: NDArray[np.int64]) -> list[NDArray[np.int64]]:
    """Consecutive index ranges of about ``_BATCH`` total cost."""
    out = []
    csum = np.cumsum(cost)
    start = 0
    while start < n:
        stop = int(np.searchsorted(csum, (csum[start - 1] if start else 0) + _BATCH, side="right"))
        stop = max(stop, start + 1)
        out.append(np.arange(start, min(stop, n)))
        start = stop
    return out


def _geometry(mesh: Mesh, view: Any, vf: dict[str, Any], keep: NDArray[np.bool_]) -> dict[str, Any]:
    """Clip every face to the pixels it overlaps and integrate per piece (see :func:`footprint_truth`).

    Back-facing faces (perspective) only mark fold pixels; front faces over
    fold pixels are listed for :func:`_fold_pixels`; the other pieces are
    integrated, and their image polygons kept where ``keep`` (faces that
    some light may shadow).
    """
    H, W = view.image_size
    img, N, k, front = vf["img"], vf["N"], vf["k"], vf["front"]
    fold = np.zeros(H * W, bool)
    if view.camera == "perspective":
        back = np.flatnonzero(~front)
        if back.size:
            f, col, row = _pairs(vf, back, (H, W))
            poly, nv = _clip_to_pixels(img[f], col, row)
            fold[(row * W + col)[_polygon_area(poly, nv) > _SLIVER]] = True
    fr = np.flatnonzero(front)
    blo, bhi = _bbox(img[fr])
    ext = np.ceil(bhi) - np.floor(blo) + 1
    size = (ext[:, 0] * ext[:, 1]).astype(np.int64)
    rule = _RULE2 if view.camera == "orthographic" else _RULE5
    out: dict[str, list[NDArray[Any]]] = {key: [] for key in
                                          ("fi", "pix", "area", "z", "rho", "poly", "nv", "whole", "has", "ffi",
                                           "fpix")}
    for b in _face_batches(fr.size, size):
        f, col, row = _pairs(vf, fr[b], (H, W))
        pix = row * W + col
        infold = fold[pix]
        out["ffi"].append(f[infold])
        out["fpix"].append(pix[infold])
        f, col, row, pix = f[~infold], col[~infold], row[~infold], pix[~infold]
        lo, hi = _bbox(img[f])
        poly, nv = _clip_to_pixels(img[f], col, row, lo, hi)
        area, iz, irho = _integrate(mesh, view, vf, f, poly, nv, rule)
        ok = area > _SLIVER
        whole = (lo[:, 0] >= col) & (hi[:, 0] <= col + 1) & (lo[:, 1] >= row) & (hi[:, 1] <= row + 1)
        out["fi"].append(f[ok])
        out["pix"].append(pix[ok])
        out["area"].append(area[ok])
        out["z"].append(iz[ok])
        out["rho"].append(irho[ok])
        kp = ok & keep[f]
        out["has"].append(kp[ok])
        out["poly"].append(poly[kp])
        out["nv"].append(nv[kp])
        out["whole"].append(whole[kp])
    cat = {key: np.concatenate(v) for key, v in out.items()}
    has = cat.pop("has").astype(bool)
    poly_of = np.full(has.size, -1, np.int64)
    poly_of[has] = np.arange(int(has.sum()))
    cat["den"] = np.bincount(cat["pix"].astype(np.int64), weights=cat["area"], minlength=H * W)
    cat["piece_faces"] = vf["faces"][cat["fi"].astype(np.int64)]
    return {**vf, **cat, "fi": cat["fi"].astype(np.int64), "pix": cat["pix"].astype(np.int64),
            "ffi": cat["ffi"].astype(np.int64), "fpix": cat["fpix"].astype(np.int64), "poly_of": poly_of,
            "fold": fold.reshape(H, W)}


def _polygon_area(poly: NDArray[np.float64], nv: NDArray[np.int64]) -> NDArray[np.float64]:
    """Area of convex polygons ``(n, K, 2)`` with ``nv`` vertices (shoelace)."""
    K = poly.shape[1]
    j = np.arange(K)
    nxt = np.take_along_axis(poly, ((j[None, :] + 1) % np.maximum(nv, 1)[:, None])[..., None].repeat(2, -1), axis=1)
    cross = poly[..., 0] * nxt[..., 1] - poly[..., 1] * nxt[..., 0]
    return 0.5 * np.abs(np.where(j[None, :] < nv[:, None], cross, 0.0).sum(axis=1))


def _integrate(mesh: Mesh, view: Any, vf: dict[str, Any], f: NDArray[np.int64], poly: NDArray[np.float64],
               nv: NDArray[np.int64],
               rule: tuple[NDArray[np.float64], NDArray[np.float64]]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Area, ∫z and ∫ρ (3) over clipped polygons of view faces ``f`` (image-plane measure).

    Fan triangles and a Gauss rule integrate ``z`` and the in-cell coordinates
    ``α, β, αβ`` (ρ is bilinear: ``ρ = ρ00 + α(ρ01 − ρ00) + β(ρ10 − ρ00) + αβ(ρ00 − ρ01 − ρ10 + ρ11)``).
    """
    H, W = view.image_size
    fp = view.footprint
    n = poly.shape[0]
    mom = np.zeros((5, n))                                  # ∫1, ∫z, ∫α, ∫β, ∫αβ
    persp = view.camera == "perspective"
    s = vf["spacing"]
    # per polygon vertex: X, Y (world offsets at unit depth ratio) and the denominator D (perspective)
    Xv = (poly[..., 0] - 0.5 * W) * fp
    Yv = (0.5 * H - poly[..., 1]) * fp
    N, k = vf["N"][f], vf["k"][f]
    cx, cy = view.centre
    if persp:
        # t = d − z = ta/(tb + tc·u + td·v) on the face's plane
        d = view.camera_distance
        ta = k - (N[:, 0] * cx + N[:, 1] * cy + N[:, 2] * d)
        tb = (-N[:, 0] * W + N[:, 1] * H) * fp / (2 * d) - N[:, 2]
        tc, td = N[:, 0] * fp / d, -N[:, 1] * fp / d
        Dv = tb[:, None] + tc[:, None] * poly[..., 0] + td[:, None] * poly[..., 1]
    else:
        # z = z0 + zx·X + zy·Y
        z0, zx, zy = (k - N[:, 0] * cx - N[:, 1] * cy) / N[:, 2], -N[:, 0] / N[:, 2], -N[:, 1] / N[:, 2]
    ox, oy = vf["ox"][f], vf["oy"][f]
    # subdivision level of each piece's fan triangles (perspective: from its face's depth spread δ)
    level = np.zeros(n, np.int64)
    if persp:
        dl = vf["delta"][f]
        level = np.ceil(np.log2(np.maximum(dl, _DELTA_MAX) / _DELTA_MAX) - 1e-12).astype(np.int64)
    groups = [(j, lv) for j in range(1, poly.shape[1] - 1) for lv in range(int(level.max()) + 1 if n else 1)]
    for j, lv in groups:
        sel = np.flatnonzero((nv > j + 1) & (level == lv))
        if sel.size == 0:
            continue
        bary, wts = _composite(rule, lv) if lv else rule
        bt = np.ascontiguousarray(bary.T)                   # (3, q)
        cols = [0, j, j + 1]
        a, b, c = poly[sel, 0], poly[sel, j], poly[sel, j + 1]
        ar = 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
        # (m, q) values at the rule's points (einsum: OpenBLAS threads make such tiny products slow)
        X = np.einsum("mk,kq->mq", Xv[sel][:, cols], bt)
        Y = np.einsum("mk,kq->mq", Yv[sel][:, cols], bt)
        if persp:
            t = ta[sel, None] / np.einsum("mk,kq->mq", Dv[sel][:, cols], bt)       # d − z
            z = d - t
            al = ox[sel, None] + t * X / (d * s)
            be = oy[sel, None] - t * Y / (d * s)
        else:
            z = z0[sel, None] + zx[sel, None] * X + zy[sel, None] * Y
            al = ox[sel, None] + X / s
            be = oy[sel, None] - Y / s
        mom[0, sel] += ar
        mom[1, sel] += ar * np.einsum("mq,q->m", z, wts)
        mom[2, sel] += ar * np.einsum("mq,q->m", al, wts)
        mom[3, sel] += ar * np.einsum("mq,q->m", be, wts)
        mom[4, sel] += ar * np.einsum("mq,q->m", al * be, wts)
    r_f, c_f, _ = mesh.face_cells(vf["faces"][f])
    al = mesh.albedo
    r00, r01, r10, r11 = al[r_f, c_f], al[r_f, c_f + 1], al[r_f + 1, c_f], al[r_f + 1, c_f + 1]
    rc = np.stack([r00, r01 - r00, r10 - r00, r00 - r01 - r10 + r11], axis=1)   # (n, 4, 3)
    irho = (mom[0, :, None] * rc[:, 0] + mom[2, :, None] * rc[:, 1] + mom[3, :, None] * rc[:, 2]
            + mom[4, :, None] * rc[:, 3])
    return mom[0], mom[1], irho


def _maps_from_pieces(geo: dict[str, Any], npix: int, shape: tuple[int, int], irradiance: float
                      ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
    """Per-pixel footprint means from the clipped pieces (fold pixels are filled in afterwards)."""
    H, W = shape
    fi, pix, area = geo["fi"], geo["pix"], geo["area"]
    nhat = geo["nhat"][fi]
    N = geo["N"][fi]
    p, q = -N[:, 0] / N[:, 2], -N[:, 1] / N[:, 2]

    def acc(w: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.bincount(pix, weights=w, minlength=npix)

    a = acc(area)
    den = np.where(a > 0, a, 1.0)
    nsum = np.stack([acc(area * nhat[:, j]) for j in range(3)], axis=-1)
    nlen = np.linalg.norm(nsum, axis=-1, keepdims=True)
    rho = geo["rho"]
    e = irradiance / math.pi
    maps = {
        "height": (acc(geo["z"]) / den).reshape(H, W),
        "p": (acc(area * p) / den).reshape(H, W),
        "q": (acc(area * q) / den).reshape(H, W),
        "normal": (nsum / np.where(nlen > 0, nlen, 1.0)).reshape(H, W, 3),
        "albedo": (np.stack([acc(rho[:, c]) for c in range(3)], -1) / den[:, None]).reshape(H, W, 3),
        "rho_normal": (e * np.stack([np.stack([acc(rho[:, c] * nhat[:, j]) for j in range(3)], -1)
                                     for c in range(3)], -2) / den[:, None, None]).reshape(H, W, 3, 3),
        "hit": a.reshape(H, W),
    }
    se = {key: np.zeros(val.shape) for key, val in maps.items()}
    se["normal"] = np.zeros((H, W))
    return maps, se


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


def _sweep_max(a: NDArray[np.float64], offsets: NDArray[np.int64], block: tuple[int, int, int, int]
               ) -> NDArray[np.float64]:
    """``max`` over offsets ``(dr, dc)`` of ``a[r + dr, c + dc]`` (−inf outside) for the cells of ``block``."""
    r0, r1, c0, c1 = block
    if offsets.size == 0:
        return np.full((r1 - r0, c1 - c0), -np.inf)
    pr = int(np.abs(offsets[:, 0]).max())
    pc = int(np.abs(offsets[:, 1]).max())
    pad = np.full((a.shape[0] + 2 * pr, a.shape[1] + 2 * pc), -np.inf)
    pad[pr:pr + a.shape[0], pc:pc + a.shape[1]] = a
    out = np.full((r1 - r0, c1 - c0), -np.inf)
    for dr, dc in offsets:
        np.maximum(out, pad[pr + r0 + dr:pr + r1 + dr, pc + c0 + dc:pc + c1 + dc], out=out)
    return out


@dataclass(frozen=True)
class _Light:
    """Per-light data: faces facing it and certified lit (all mesh faces), and the reach bound per cell."""

    L: NDArray[np.float64]
    facing: NDArray[np.bool_]
    cert: NDArray[np.bool_]
    frame: tuple[NDArray[np.float64], float] | None
    block: tuple[int, int, int, int]
    hahead: NDArray[np.float32] | None    # max height met by the sweep of each block cell (rounded up)
    rise: NDArray[np.float32] | None      # max φ of the face-away triangles met by the sweep (rounded up)

    def _at(self, mesh: Mesh, a: NDArray[np.float64] | None, faces: NDArray[np.int64]) -> NDArray[np.float64]:
        r, c, _ = mesh.face_cells(faces)
        r0, _, c0, _ = self.block
        return a[r - r0, c - c0]  # type: ignore[index]

    def reach(self, mesh: Mesh, faces: NDArray[np.int64], z: NDArray[np.float64]) -> NDArray[np.float64]:
        """Horizontal distance beyond which nothing ahead of a point at height ``z`` on ``faces`` can shadow it."""
        return np.maximum((self._at(mesh, self.hahead, faces) - z) / self.frame[1], 0.0) + 1e-12  # type: ignore[index]

    def clear(self, mesh: Mesh, faces: NDArray[np.int64], phi: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Points with ``φ`` on ``faces`` that nothing ahead can rise above (the :func:`certified_lit` argument)."""
        return phi >= self._at(mesh, self.rise, faces)


def _light(mesh: Mesh, L: NDArray[np.float64], block: tuple[int, int, int, int]) -> _Light:
    """:func:`certified_lit` and the reach bounds of one light, for the cells of ``block``."""
    L = np.asarray(L, np.float64)
    L = L / np.linalg.norm(L)
    facing = np.einsum("fk,k->f", mesh.normals, L) > 0
    frame = _light_frame(L)
    if frame is None or facing.all():
        # no triangle faces away: φ decreases along every light ray, nothing casts a shadow
        return _Light(L, facing, facing.copy(), frame, block, None, None)
    ell, tan_e = frame
    s = mesh.spacing
    nr, nc = mesh.shape
    i0, j0 = mesh.origin
    h = mesh.height
    reach = (float(h.max()) - float(h.min())) / tan_e + 2 * s * math.sqrt(2)
    offsets = _strip_offsets(np.array([ell[0], -ell[1]]) / s, 0.0, reach)
    # only the cells the block's sweeps can reach: rows [R0, R1), columns [C0, C1)
    r0, r1, c0, c1 = block
    pr, pc = (int(np.abs(offsets[:, k]).max()) if offsets.size else 0 for k in (0, 1))
    R0, R1, C0, C1 = max(0, r0 - pr), min(nr - 1, r1 + pr), max(0, c0 - pc), min(nc - 1, c1 + pc)
    hs = h[R0:R1 + 1, C0:C1 + 1]
    x = (j0 + np.arange(C0, C1 + 1)) * s
    y = -(i0 + np.arange(R0, R1 + 1)) * s
    phi = hs - (x[None, :] * ell[0] + y[:, None] * ell[1]) * tan_e
    ncell = mesh.n_cells
    nc1 = nc - 1
    fl = facing[:ncell].reshape(-1, nc1)[R0:R1, C0:C1]
    fu = facing[ncell:].reshape(-1, nc1)[R0:R1, C0:C1]
    p00, p10, p11, p01 = phi[:-1, :-1], phi[1:, :-1], phi[1:, 1:], phi[:-1, 1:]
    rise = np.maximum(np.where(fl, -np.inf, np.maximum(np.maximum(p00, p10), p11)),
                      np.where(fu, -np.inf, np.maximum(np.maximum(p00, p11), p01)))
    hcell = np.maximum(np.maximum(hs[:-1, :-1], hs[1:, :-1]), np.maximum(hs[1:, 1:], hs[:-1, 1:]))
    sub = (r0 - R0, r1 - R0, c0 - C0, c1 - C0)
    ahead = _sweep_max(rise, offsets, sub)
    hahead = _sweep_max(hcell, offsets, sub)
    tol = 1e-12 * (1.0 + float(np.abs(phi).max()))
    lower = ahead <= np.minimum(np.minimum(p00, p10), p11)[sub[0]:sub[1], sub[2]:sub[3]] - tol
    upper = ahead <= np.minimum(np.minimum(p00, p11), p01)[sub[0]:sub[1], sub[2]:sub[3]] - tol
    cert = np.zeros(2 * ncell, bool)
    cells = (np.arange(r0, r1)[:, None] * nc1 + np.arange(c0, c1)[None, :]).ravel()
    cert[cells] = lower.ravel()
    cert[cells + ncell] = upper.ravel()
    return _Light(L, facing, facing & cert, frame, block, _round_up32(hahead), _round_up32(ahead))


def _round_up32(a: NDArray[np.float64]) -> NDArray[np.float32]:
    """float32 copy no smaller than ``a`` (upper bounds stay upper bounds at half the memory)."""
    b = a.astype(np.float32)
    low = b < a
    b[low] = np.nextafter(b[low], np.float32(np.inf))
    return b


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
    out = np.full(x0.shape, -np.inf)
    if x0.size == 0:
        return out
    s = mesh.spacing
    i0, j0 = mesh.origin
    nr, nc = mesh.shape
    hf = mesh.height.ravel()
    # grid coordinates: vertex (r, c) at (X, Y) = (c, r); along the line X, Y change by dX, dY per unit r.
    # Arrays are (crossing k, line) so that the reductions run over contiguous rows.
    X0, Y0 = x0 / s - j0, -y0 / s - i0
    dX, dY = float(ell[0]) / s, -float(ell[1]) / s
    rmax = float(np.max(reach))
    for kind, g0, rate in (("v", X0, dX), ("h", Y0, dY), ("d", X0 - Y0, dX - dY)):
        if abs(rate) < 1e-12:
            continue
        K = int(math.ceil(rmax * abs(rate))) + 1
        first = np.floor(g0) + 1 if rate > 0 else np.ceil(g0) - 1
        gm = first[None, :] + math.copysign(1.0, rate) * np.arange(K)[:, None]
        r = (gm - g0) / rate
        if kind == "v":                      # X = c: edge (Y, c)–(Y+1, c)
            c = gm
            Y = Y0 + r * dY
            row = np.floor(Y)
            t = Y - row
            step, rows_max, cols_max = nc, nr - 1, nc
        elif kind == "h":                    # Y = row: edge (row, X)–(row, X+1)
            row = gm
            Xc = X0 + r * dX
            c = np.floor(Xc)
            t = Xc - c
            step, rows_max, cols_max = 1, nr, nc - 1
        else:                                # X − Y = k: edge (c − k, c)–(c − k + 1, c + 1)
            Xc = X0 + r * dX
            c = np.floor(Xc)
            t = Xc - c
            row = c - gm
            step, rows_max, cols_max = nc + 1, nr - 1, nc - 1
        ri, ci = row.astype(np.int64), c.astype(np.int64)
        # unsigned comparisons test 0 ≤ index < bound at once
        ok = (ri.view(np.uint64) < rows_max) & (ci.view(np.uint64) < cols_max) & (r > 0) & (r <= reach)
        idx = ri * nc + ci
        idx[~ok] = 0
        val = hf[idx]
        val += t * (hf[idx + step] - val)
        val -= r * tan_e
        val[~ok] = -np.inf
        np.maximum(out, val.max(axis=0), out=out)
    return out - (x0 * ell[0] + y0 * ell[1]) * tan_e


def _max_phi_batched(mesh: Mesh, x: NDArray[np.float64], y: NDArray[np.float64], ell: NDArray[np.float64],
                     tan_e: float, reach: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`line_max_phi` in batches of similar reach (so the crossings arrays stay small)."""
    out = np.empty(x.size)
    order = np.argsort(reach)
    step = _LINES
    for a in range(0, x.size, step):
        sel = order[a:a + step]
        out[sel] = line_max_phi(mesh, x[sel], y[sel], ell, tan_e, reach[sel])
    return out


def _points_lit(mesh: Mesh, lt: _Light, faces: NDArray[np.int64], X: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether points ``X`` (n, 3) of mesh faces ``faces`` see the light (exact)."""
    ok = lt.facing[faces].copy()
    test = np.flatnonzero(ok & ~lt.cert[faces])
    if test.size and lt.frame is not None:
        ell, tan_e = lt.frame
        Xt = X[test]
        phi = Xt[:, 2] - (Xt[:, 0] * ell[0] + Xt[:, 1] * ell[1]) * tan_e
        march = np.flatnonzero(~lt.clear(mesh, faces[test], phi))
        t = test[march]
        S = _max_phi_batched(mesh, X[t, 0], X[t, 1], ell, tan_e, lt.reach(mesh, faces[t], X[t, 2]))
        ok[t] = phi[march] >= S
    return ok


# --------------------------------------------------------------------------- lit: chords
def _lit_pieces(mesh: Mesh, view: Any, geo: dict[str, Any], lt: _Light, samples: int, rng: np.random.Generator,
                npix: int) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, int]]:
    """Lit fraction (estimate, standard error), flat (H·W,), of the non-fold pixels for one light."""
    fi, pix, area = geo["fi"], geo["pix"], geo["area"]
    mf = geo["piece_faces"]
    certified = lt.cert[mf]
    den = geo["den"]
    good = den > 0
    safe = np.where(good, den, 1.0)
    # 1 − (shadowed area)/(area) summed over the pieces not proven lit only: a pixel with none is
    # exactly 1, one with only fully shadowed pieces exactly 0 (same pieces, same order as den)
    dark = np.flatnonzero(~certified)
    unc_in_dark = lt.facing[mf[dark]]
    unc = dark[unc_in_dark]

    def pixel_mean(deficit: NDArray[np.float64]) -> NDArray[np.float64]:
        d = np.bincount(pix[dark], weights=area[dark] * deficit, minlength=npix)
        return np.where(good, 1.0 - d / safe, 0.0)

    if unc.size == 0:
        return pixel_mean(np.ones(dark.size)), np.zeros(npix), {"uncertain_pieces": 0, "chords": 0}
    ratios, n_chords = _chord_ratios(mesh, view, geo, lt, unc, samples, rng)
    ests = []
    for r in ratios:                       # pooled, even chords, odd chords
        deficit = np.ones(dark.size)
        deficit[unc_in_dark] = 1.0 - r
        ests.append(pixel_mean(deficit))
    err = 0.5 * np.abs(ests[1] - ests[2])
    return ests[0], err, {"uncertain_pieces": int(unc.size), "chords": int(n_chords)}


def _chord_ratios(mesh: Mesh, view: Any, geo: dict[str, Any], lt: _Light, q: NDArray[np.int64],
                  samples: int, rng: np.random.Generator) -> tuple[list[NDArray[np.float64]], int]:
    """Lit fraction of the pieces ``q`` (indices into the piece arrays) from chords.

    Each piece's image polygon is lifted onto its face's plane and crossed by
    ``m = 2·⌈b-extent / (2·footprint/samples)⌉ ≥ 2`` chords along ℓ, one
    jittered in each of ``m`` equal strata across ℓ.  Returns the ratios
    (pooled over all chords, over the even-numbered and over the odd-numbered
    chords: two interleaved half-density patterns whose difference gives the
    standard error, conservatively — collapsed strata) and the chord count.
    """
    if lt.frame is None:
        return [np.ones(q.size)] * 3, 0
    ell, tan_e = lt.frame
    perp = np.array([-ell[1], ell[0]])
    pitch = 2.0 * view.footprint / samples
    ratios: list[list[NDArray[np.float64]]] = [[], [], []]
    count = 0
    for a0 in range(0, q.size, _PIECES):
        sel = q[a0:a0 + _PIECES]
        f = geo["fi"][sel]
        N, k = geo["N"][f], geo["k"][f]
        pi = geo["poly_of"][sel]
        nv = geo["nv"][pi]
        whole = geo["whole"][pi]
        P = mesh.face_vertices(geo["faces"][f])
        ta = (P[..., 0] * ell[0] + P[..., 1] * ell[1]).T                                  # (3, n) face vertices
        tb = (P[..., 0] * perp[0] + P[..., 1] * perp[1]).T
        bmin, bmax = tb.min(axis=0), tb.max(axis=0)
        # clipped pieces: their polygon lifted onto the face's plane
        cl = np.flatnonzero(~whole)
        pt = np.ascontiguousarray(geo["poly"][pi[cl]].transpose(1, 0, 2))                 # (7, n_clipped, 2)
        x, y, _ = _unproject_parts(view, pt[..., 0], pt[..., 1], N[None, cl, :], k[None, cl])
        pa = x * ell[0] + y * ell[1]
        pb = x * perp[0] + y * perp[1]
        used = np.arange(pt.shape[0])[:, None] < nv[None, cl]
        bmin[cl] = np.where(used, pb, np.inf).min(axis=0)
        bmax[cl] = np.where(used, pb, -np.inf).max(axis=0)
        slot = np.full(sel.size, -1)
        slot[cl] = np.arange(cl.size)
        m = 2 * np.maximum(1, np.ceil((bmax - bmin) / pitch - 1e-9)).astype(np.int64)
        c = np.repeat(np.arange(sel.size), m)
        kk = np.arange(c.size) - np.repeat(np.cumsum(m) - m, m)
        b = bmin[c] + (kk + rng.random(c.size)) * (bmax - bmin)[c] / m[c]
        a0_, a1 = _line_span(ta[:, c], tb[:, c], b)
        a_in, a_out = a0_.copy(), a1.copy()          # a piece that is its whole face: the face's span
        nvc = np.where(whole[c], 0, nv[c])
        for g in range(3, pt.shape[0] + 1):          # clipped polygons of g vertices together: no padding rows
            w = np.flatnonzero(nvc == g)
            if w.size == 0:
                continue
            a_in[w], a_out[w] = _line_span(pa[:g, slot[c[w]]], pb[:g, slot[c[w]]], b[w])
        tot, lit = _chord_weights(mesh, view, lt, geo["faces"][f][c], N[c], k[c], b, a_in, a_out, a1)
        count += int(c.size)
        odd = (kk % 2).astype(bool)
        for slot, use in ((0, slice(None)), (1, ~odd), (2, odd)):
            tp = np.bincount(c[use], weights=tot[use], minlength=sel.size)
            lp = np.bincount(c[use], weights=lit[use], minlength=sel.size)
            ratios[slot].append(np.clip(np.where(tp > 0, lp / np.where(tp > 0, tp, 1.0), 1.0), 0.0, 1.0))
    return [np.concatenate(r) for r in ratios], count


def _line_span(pa: NDArray[np.float64], pb: NDArray[np.float64], b: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``[a_min, a_max]`` of the line ``b = const`` inside convex polygons with vertex coordinates ``(a, b)``.

    ``pa``, ``pb``: ``(K, n)`` (vertex, polygon), every polygon with all K vertices.
    """
    pa1, pb1 = np.roll(pa, -1, axis=0), np.roll(pb, -1, axis=0)
    db = pb1 - pb
    with np.errstate(invalid="ignore", divide="ignore"):
        t = (b[None, :] - pb) / db
    ok = (db != 0) & (t >= 0) & (t <= 1)
    a = pa + np.where(ok, t, 0.0) * (pa1 - pa)
    return np.where(ok, a, np.inf).min(axis=0), np.where(ok, a, -np.inf).max(axis=0)


def _chord_weights(mesh: Mesh, view: Any, lt: _Light, faces: NDArray[np.int64], N: NDArray[np.float64],
                   k: NDArray[np.float64], b: NDArray[np.float64], a_in: NDArray[np.float64],
                   a_out: NDArray[np.float64], a1: NDArray[np.float64]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Image-area weights (total, lit) of chords ``[a_in, a_out]`` on the planes ``N·X = k`` of mesh ``faces``.

    ``a1`` is where the line leaves the face toward the light; the lit part is
    ``{a : φ(a) ≥ S}``, ``S`` the maximum of φ on the line beyond ``a1``.  The
    weight of ``[p, q]`` is its length (orthographic) or ``∫ (d − z)⁻³ da``
    (perspective: the image-plane area element on a plane is ∝ ``(d − z)⁻³ dx dy``).
    """
    ell, tan_e = lt.frame  # type: ignore[misc]
    perp = np.array([-ell[1], ell[0]])
    good = np.isfinite(a_in) & np.isfinite(a_out) & np.isfinite(a1) & (a_out > a_in)
    tot = np.zeros(b.size)
    lit = np.zeros(b.size)
    g = np.flatnonzero(good)
    if g.size == 0:
        return tot, lit
    b, a_in, a_out, a1, N, k, faces = b[g], a_in[g], a_out[g], a1[g], N[g], k[g], faces[g]

    # along the chord's line z is linear in a: z = z0 + z1·a
    zc0 = (k - b * (N[:, 0] * perp[0] + N[:, 1] * perp[1])) / N[:, 2]
    zc1 = -(N[:, 0] * ell[0] + N[:, 1] * ell[1]) / N[:, 2]

    def z_at(a: NDArray[np.float64]) -> NDArray[np.float64]:
        return zc0 + zc1 * a

    z_in, z_out, z1 = z_at(a_in), z_at(a_out), z_at(a1)
    phi_in, phi_out, phi1 = z_in - a_in * tan_e, z_out - a_out * tan_e, z1 - a1 * tan_e
    S = phi1.copy()
    march = np.flatnonzero(~lt.clear(mesh, faces, phi1))
    if march.size:
        am, bm = a1[march], b[march]
        S[march] = np.maximum(S[march], _max_phi_batched(mesh, am * ell[0] + bm * perp[0], am * ell[1] + bm * perp[1],
                                                         ell, tan_e, lt.reach(mesh, faces[march], z1[march])))
    dphi = phi_in - phi_out
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(dphi > 0, (phi_in - S) / np.where(dphi > 0, dphi, 1.0), np.where(phi_out >= S, 1.0, 0.0))
    frac = np.clip(frac, 0.0, 1.0)
    frac = np.where(frac > 1 - _SNAP, 1.0, np.where(frac < _SNAP, 0.0, frac))
    a_star = a_in + frac * (a_out - a_in)
    if view.camera == "orthographic":
        t_, l_ = a_out - a_in, a_star - a_in
    else:
        d = view.camera_distance
        w_in, w_out, w_star = d - z_in, d - z_out, d - z_at(a_star)
        t_ = (a_out - a_in) * (w_in + w_out) / (2.0 * w_in * w_in * w_out * w_out)
        l_ = (a_star - a_in) * (w_in + w_star) / (2.0 * w_in * w_in * w_star * w_star)
    tot[g] = t_
    lit[g] = np.where(frac == 1.0, t_, np.where(frac == 0.0, 0.0, l_))   # whole chords exactly
    return tot, lit


# --------------------------------------------------------------------------- fold pixels
def _fold_pixels(mesh: Mesh, view: Any, geo: dict[str, Any], lts: list[_Light], n_axis: int, irradiance: float,
                 rng: np.random.Generator
                 ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]],
                            tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """Sampled maps of the fold pixels (in flat pixel order): estimates, standard errors, (lit, lit error).

    Two patterns of ``n_axis²`` stratified jittered rays per pixel; each ray
    is resolved to the nearest front-facing triangle whose projection holds
    it (candidates binned on a sub-pixel grid), and its hit point's values are
    exact (plane, bilinear albedo, :func:`_points_lit`).  The lit fractions use
    the first pattern only, with the standard error from its two checkerboard
    halves.
    """
    H, W = view.image_size
    fold_idx = np.flatnonzero(geo["fold"].ravel())
    nf = fold_idx.size
    img, N, k, nhat = geo["img"], geo["N"], geo["k"], geo["nhat"]
    B = max(1, int(round(2 * view.footprint / mesh.spacing)))     # sub-pixel bins per axis
    # (fold pixel slot, bin, face) for every bin a face's image bounding box meets
    ffi, fpix = geo["ffi"], geo["fpix"]
    slot = np.searchsorted(fold_idx, fpix)
    pr, pc = fpix // W, fpix % W
    corner = np.stack([pc, pr], -1)
    blo, bhi = _bbox(img[ffi])
    lo = np.clip(np.floor((blo - corner) * B), 0, B - 1).astype(np.int64)
    hi = np.clip(np.floor((bhi - corner) * B), 0, B - 1).astype(np.int64)
    nbx, nby = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    cnt = nbx * nby
    rep = np.repeat(np.arange(ffi.size), cnt)
    within = np.arange(rep.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    bkey = slot[rep] * B * B + (lo[rep, 1] + within // nbx[rep]) * B + lo[rep, 0] + within % nbx[rep]
    order = np.argsort(bkey, kind="stable")
    bkey, bface = bkey[order], ffi[rep][order]
    per = n_axis * n_axis
    g = np.arange(n_axis) / n_axis
    gy, gx = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    e = irradiance / math.pi
    shapes = {"height": (), "p": (), "q": (), "normal": (3,), "albedo": (3,), "rho_normal": (3, 3), "hit": ()}
    res = {key: np.zeros((2, nf) + sh) for key, sh in shapes.items()}
    lit = np.zeros((2, len(lts), nf))         # lit rays of pattern 0, in its two checkerboard halves
    half = ((np.arange(per) // n_axis + np.arange(per) % n_axis) % 2).astype(np.int64)
    n_half = np.bincount(half, minlength=2).astype(np.float64)
    chunk = max(1, (_BATCH // 4) // per)
    for pat in range(2):
        jit = rng.random((nf, per, 2))
        for a0 in range(0, nf, chunk):
            sl = np.arange(a0, min(nf, a0 + chunk))
            su = (fold_idx[sl] % W)[:, None] + gx[None, :] + jit[sl, :, 0] / n_axis       # (b, per)
            sv = (fold_idx[sl] // W)[:, None] + gy[None, :] + jit[sl, :, 1] / n_axis
            sk = (sl[:, None] * B * B + np.minimum((np.floor((sv - np.floor(sv)) * B)).astype(np.int64), B - 1) * B
                  + np.minimum((np.floor((su - np.floor(su)) * B)).astype(np.int64), B - 1)).ravel()
            s0, s1 = np.searchsorted(bkey, sk), np.searchsorted(bkey, sk, side="right")
            c = s1 - s0
            samp = np.repeat(np.arange(sk.size), c)
            cand = bface[np.repeat(s0, c) + np.arange(samp.size) - np.repeat(np.cumsum(c) - c, c)]
            uu, vv = su.ravel()[samp], sv.ravel()[samp]
            inside = _in_triangle(img[cand], uu, vv)
            samp, cand, uu, vv = samp[inside], cand[inside], uu[inside], vv[inside]
            X = _unproject(view, uu, vv, N[cand], k[cand])
            best = np.full(sk.size, -np.inf)                 # nearest hit (highest z) per sample; samp is sorted
            if samp.size:
                starts = np.flatnonzero(np.concatenate([[True], samp[1:] != samp[:-1]]))
                best[samp[starts]] = np.maximum.reduceat(X[:, 2], starts)
            win = np.flatnonzero(X[:, 2] == best[samp])
            sw = samp[win]                               # sorted: the first winner of each sample
            win = win[np.concatenate([[True], sw[1:] != sw[:-1]])] if win.size else win
            s_id, f, Xh = samp[win], cand[win], X[win]
            mf = geo["faces"][f]
            rho = mesh.bilinear_albedo(mf, Xh[:, 0], Xh[:, 1])
            vals = {"height": Xh[:, 2], "p": -N[f, 0] / N[f, 2], "q": -N[f, 1] / N[f, 2], "normal": nhat[f],
                    "albedo": rho, "rho_normal": e * rho[:, :, None] * nhat[f][:, None, :], "hit": np.ones(f.size)}
            px = s_id // per
            for key, v in vals.items():
                flat = v.reshape(v.shape[0], -1)
                acc = np.stack([np.bincount(px, weights=flat[:, j], minlength=sl.size) for j in range(flat.shape[1])],
                               axis=-1)
                res[key][pat, sl] = acc.reshape((sl.size,) + v.shape[1:])
            if pat:
                continue
            # lit fractions from pattern 0 alone (the shadow tests dominate the cost); standard error
            # from its two interleaved checkerboard halves (collapsed strata: conservative)
            hx = half[s_id % per]
            for li, lt in enumerate(lts):
                ok = _points_lit(mesh, lt, mf, Xh).astype(float)
                for hh in range(2):
                    lit[hh, li, sl] = np.bincount(px[hx == hh], weights=ok[hx == hh], minlength=sl.size)
    hits = res.pop("hit")                       # (2, nf) ray counts
    den = np.maximum(hits, 1.0)
    est: dict[str, NDArray[np.float64]] = {}
    err: dict[str, NDArray[np.float64]] = {}
    for key in ("height", "p", "q", "albedo", "rho_normal"):
        m = res[key] / den.reshape(den.shape + (1,) * (res[key].ndim - 2))
        est[key] = m.mean(axis=0)
        err[key] = 0.5 * np.abs(m[0] - m[1])
    unit = [n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-300) for n in res["normal"]]
    nsum = res["normal"].sum(axis=0)
    est["normal"] = nsum / np.maximum(np.linalg.norm(nsum, axis=-1, keepdims=True), 1e-300)
    err["normal"] = 0.5 * np.degrees(np.arccos(np.clip((unit[0] * unit[1]).sum(-1), -1.0, 1.0)))
    est["hit"] = hits.mean(axis=0) / per
    err["hit"] = 0.5 * np.abs(hits[0] - hits[1]) / per
    lf = lit / n_half[:, None, None]
    return est, err, (lit.sum(axis=0) / per, 0.5 * np.abs(lf[0] - lf[1]))


def _in_triangle(tri: NDArray[np.float64], u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Whether ``(u, v)`` lies in the image triangles ``(n, 3, 2)`` (closed, either orientation)."""
    d = np.stack([(tri[:, j, 0] - tri[:, i, 0]) * (v - tri[:, i, 1]) - (tri[:, j, 1] - tri[:, i, 1]) * (u - tri[:, i, 0])
                  for i, j in ((0, 1), (1, 2), (2, 0))], axis=1)
    return np.all(d >= 0, axis=1) | np.all(d <= 0, axis=1)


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
        return ("exact: projected mesh triangles clipped to each pixel square, degree-5 Gauss rule on the pieces "
                "for z and ρ (relative error ≤ 2δ⁶/(1−δ), δ = relative depth spread of a triangle)" + fold)
    if name == "lit":
        return ("attached shadows and triangles proven lit exact; the others sampled by chords along the light "
                f"({samples} per pixel width, at least 2 per piece, exact along each chord), standard error from "
                "two interleaved halves of the chords" + fold)
    if name == "stderr":
        return "estimated standard error of each truth map per pixel (0 = exact)"
    raise ValueError(f"unknown truth map {name!r}")
