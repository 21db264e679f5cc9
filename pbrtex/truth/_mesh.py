"""The render's mesh as vertex grids, the projection, and the geometry pass of the exact truth
(clipping and quadrature, fold pixels): private to :mod:`pbrtex.truth`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..metrics import angular_error
from ._kernels import k_fold_mark, k_fold_rays, k_integrate, k_pairs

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
DELTA_MAX = 0.01

#: Pieces smaller than this (pixel² units) are rounding slivers where a triangle edge runs along a
#: pixel edge: dropped (their weight is far below float32 resolution), so they neither make a fold
#: pixel nor turn an exactly shadowed or lit pixel into 1e-16 or 1 − 1e-16.
SLIVER = 1e-12
#: A chord whose lit fraction is within this of 0 or 1 is snapped (float64 rounding at its ends).
SNAP = 1e-9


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

    Faces are numbered as in :func:`pbrtex.geometry.heightfield_arrays`: face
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
        """The mesh of :func:`pbrtex.geometry.heightfield_arrays` for a tile and region ``(i0, i1, j0, j1)``."""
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




def put(dst: NDArray[np.float64], idx: NDArray[np.int64], val: NDArray[np.float64]) -> None:
    flat = dst.reshape((-1,) + dst.shape[2:])
    flat[idx] = val


def view_args(view: Any) -> tuple[int, int, float, float, float, float, bool]:
    """``(H, W, cx, cy, footprint, camera distance, perspective)`` for the kernels."""
    H, W = view.image_size
    cx, cy = view.centre
    return (int(H), int(W), float(cx), float(cy), float(view.footprint), float(view.camera_distance),
            view.camera == "perspective")


def mesh_args(mesh: Mesh) -> tuple[int, int, int, int, float]:
    """``(nc − 1, n_cells, i0, j0, spacing)`` for the kernels."""
    return mesh.shape[1] - 1, mesh.n_cells, int(mesh.origin[0]), int(mesh.origin[1]), float(mesh.spacing)


# --------------------------------------------------------------------------- geometry pass
def geometry_pass(mesh: Mesh, view: Any) -> dict[str, Any]:
    """Project the mesh, mark the fold pixels, clip every front face to its pixels and integrate the pieces.

    Returns the per-pixel sums (``sums``, (H·W, 19): see :func:`k_integrate`), the pieces
    (``pf`` face, ``pp`` pixel, ``pa`` area), the front faces over fold pixels (``ff``, ``fpx``), the
    fold mask, the projected vertices ``U``, ``V`` and the block of in-view cells.
    """
    H, W, cx, cy, fp, d, persp = view_args(view)
    nc1, ncell, i0, j0, s = mesh_args(mesh)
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
    n_back, n_front, dmax = k_pairs(hgt, U, V, cells, nc1, ncell, i0, j0, s, H, W, persp, d)
    fold = np.zeros(H * W, np.bool_)
    if persp and n_back:
        k_fold_mark(hgt, U, V, cells, nc1, ncell, i0, j0, s, H, W, SLIVER, fold)
    top = int(math.ceil(math.log2(max(dmax, DELTA_MAX) / DELTA_MAX) - 1e-12)) if persp else 0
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
    npc, nfo = k_integrate(hgt, alb, U, V, cells, nc1, ncell, i0, j0, s, H, W, cx, cy, fp, d, persp,
                            rule_b, rule_w, rule_n, DELTA_MAX, SLIVER, fold, sums, pf, pp, pa, ff, fpx)
    return {"sums": sums, "pf": pf[:npc], "pp": pp[:npc], "pa": pa[:npc], "ff": ff[:nfo], "fpx": fpx[:nfo], "fold": fold.reshape(H, W), "U": U, "V": V,
            "block": block, "max_delta": float(dmax)}


def maps_from_sums(sums: NDArray[np.float64], shape: tuple[int, int], irradiance: float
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



# --------------------------------------------------------------------------- fold pixels
def fold_pixels(mesh: Mesh, view: Any, geo: dict[str, Any], n_axis: int, irradiance: float,
                 rng: np.random.Generator
                 ) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]], dict[str, Any]]:
    """Sampled maps of the fold pixels (in flat pixel order): estimates, standard errors, and the hits of
    the first pattern (for :func:`fold_lit`).

    Two patterns of ``n_axis²`` stratified jittered rays per pixel; each ray
    is resolved to the nearest front-facing triangle whose projection holds
    it (:func:`k_fold_rays`), and its hit point's values are exact (plane,
    bilinear albedo).  The lit fractions use the first pattern only, with
    the standard error from its two checkerboard halves.
    """
    H, W, cx, cy, fp, d, persp = view_args(view)
    nc1, ncell, i0, j0, s = mesh_args(mesh)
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
        nh = k_fold_rays(hgt, alb, geo["U"], geo["V"], nc1, ncell, i0, j0, s, H, W, cx, cy, fp, d, persp, fold_idx,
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

