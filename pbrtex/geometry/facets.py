"""A surface given as one plane per (sub-)pixel of a camera, as a mesh (numpy; docs/DESIGN.md §5):
what a rendered prediction renders (:func:`pbrtex.render.load_facet_scene`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .view import View

__all__ = ["FACET_MESHES", "FacetMesh", "facet_mesh_arrays"]


#: Meshes of a surface given per facet of the near camera's (sub-)pixel grid
#: (:func:`facet_mesh_arrays`; docs/DESIGN.md §5).
FACET_MESHES = ("continuous", "facets")


@dataclass(frozen=True)
class FacetMesh:
    """Arrays of a facet mesh (:func:`facet_mesh_arrays`).

    Attributes
    ----------
    vertices : ndarray, shape (V, 3), float32
        World positions.
    faces : ndarray, shape (F, 3), uint32
        Triangles (counter-clockwise seen from the side their normal points to).
    normals : ndarray, shape (V, 3), float32
        Per-vertex shading normals, constant over every triangle: the facet's
        ``normal`` on a facet, the wall plane's normal on a wall.
    texcoords : ndarray, shape (V, 2), float32
        Texel centre of the vertex's facet in the ``(N, M)`` reflectance
        bitmap (a wall vertex takes its side's facet).
    z_range : (float, float)
        Lowest and highest vertex height.
    n_clipped : int
        Facets whose gradient was scaled down so that no facet corner ray
        grazes its plane (perspective only; see ``min_cos``).
    """

    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    normals: NDArray[np.float32]
    texcoords: NDArray[np.float32]
    z_range: tuple[float, float]
    n_clipped: int


def _grid_rays(view: View) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                    NDArray[np.float64]]:
    """z = 0 offsets from the camera axis of the grid's corner (U, V) and centre (uc, vc) rays."""
    n, m = view.image_size
    s = view.footprint
    U = (np.arange(m + 1) - m / 2.0) * s
    V = -(np.arange(n + 1) - n / 2.0) * s
    uc = (np.arange(m) + 0.5 - m / 2.0) * s
    vc = -(np.arange(n) + 0.5 - n / 2.0) * s
    return U, V, uc, vc


def _on_ray(view: View, U: NDArray[np.float64], V: NDArray[np.float64], z: NDArray[np.float64]
            ) -> NDArray[np.float64]:
    """World points at height ``z`` on the camera rays through ``(U, V)`` (offsets at z = 0)."""
    cx, cy = view.centre
    scale = (view.camera_distance - z) / view.camera_distance if view.camera == "perspective" else 1.0
    U, V, z = np.broadcast_arrays(U, V, z)
    return np.stack([cx + U * scale, cy + V * scale, z], axis=-1)


def facet_mesh_arrays(height: ArrayLike, p: ArrayLike, q: ArrayLike, normal: ArrayLike, view: View, *,
                      subdivision: int = 1, mesh: str = "continuous", min_cos: float = 0.25) -> FacetMesh:
    """Mesh of a surface given as one plane per pixel of a camera.

    Pixel ``(i, j)``'s plane passes through the point at height
    ``height[i, j]`` on the ray through the pixel centre, with gradient
    ``(p, q)``.  Its facet is the part of the plane that the camera sees
    through the pixel: the corners lie on the pixel's corner rays (vertical
    for the orthographic camera, through the centre of projection for the
    perspective one).  Each pixel is cut into ``s × s`` sub-facets
    (``s = subdivision``) along the rays through its ``s × s`` sub-cells; each
    sub-facet is shaded with its own normal (``normal``) and texel.  Every ray
    of the camera through a sub-cell meets that sub-facet and nothing in front
    of it, so a render through ``view`` reproduces the per-sub-cell local model
    exactly wherever nothing casts a shadow.

    Parameters
    ----------
    height : array_like, shape (N, M)
        World z of each pixel plane's centre point.
    p, q : array_like, shape (N, M)
        Gradient ``∂z/∂x``, ``∂z/∂y`` of each pixel's plane.
    normal : array_like, shape (s N, s M, 3)
        Shading normal of each sub-facet (``n_z > 0``; normalised here).
    view : View
        The camera whose ``(N, M)`` pixels the planes fill.
    subdivision : int
        Sub-facets per pixel along each axis (>= 1).
    mesh : {"continuous", "facets"}
        ``"continuous"``: one watertight height field (relative to the
        camera's rays) whose vertices on the pixel borders average the
        adjacent pixels' planes there (inside a pixel they lie on its plane);
        each sub-cell a pair of triangles shaded with its sub-facet normal.
        ``"facets"``: each pixel keeps its own plane; neighbouring pixels whose
        edges do not meet are joined by walls in the plane of the shared corner
        rays (seen edge-on by ``view``, so invisible to it), shaded with the
        wall's normal.
    min_cos : float in (0, 1)
        Perspective only: a pixel's gradient is scaled down where a corner ray
        would meet its plane at ``1 + (p U + q V)/d < min_cos`` (``(U, V)`` the
        corner's offset from the axis at z = 0: nearly edge-on, the corner
        would run off to infinity).

    Returns
    -------
    FacetMesh
        Texcoords address an ``(s N, s M)`` bitmap, texel ``(I, J)`` for
        sub-facet ``(I, J)`` (row ``I = s i + β``).

    Raises
    ------
    ValueError
        Shapes that do not match ``view.image_size``, non-finite values, a
        non-positive ``n_z``, a plane at or above the camera, an unknown mesh.
    """
    if mesh not in FACET_MESHES:
        raise ValueError(f"mesh: expected one of {FACET_MESHES}, got {mesh!r}")
    if not 0.0 < float(min_cos) < 1.0:
        raise ValueError(f"min_cos: expected a number in (0, 1), got {min_cos!r}")
    sub = int(subdivision)
    if sub != subdivision or sub < 1:
        raise ValueError(f"subdivision: expected an integer >= 1, got {subdivision!r}")
    h = np.asarray(height, np.float64)
    P = np.asarray(p, np.float64).copy()
    Q = np.asarray(q, np.float64).copy()
    nrm = np.asarray(normal, np.float64)
    shape = tuple(view.image_size)
    fine = (shape[0] * sub, shape[1] * sub)
    for name, a, want in (("height", h, shape), ("p", P, shape), ("q", Q, shape), ("normal", nrm, fine + (3,))):
        if a.shape != want:
            raise ValueError(f"{name}: expected shape {want} (the view's grid), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: contains non-finite values")
    if np.any(nrm[..., 2] <= 0):
        raise ValueError("normal: every shading normal needs n_z > 0")
    nrm = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
    n, m = shape
    d = view.camera_distance
    persp = view.camera == "perspective"
    if persp and h.max() >= d:
        raise ValueError(f"height: a plane at z = {h.max():g} is at or above the camera (distance {d:g})")
    fview = View(fine, view.footprint / sub, view.camera, d, view.centre)
    U, V, _, _ = _grid_rays(fview)              # sub-corner rays (sM + 1,), (sN + 1,)
    _, _, uc, vc = _grid_rays(view)             # pixel centre rays
    k = np.arange(sub + 1)
    Us = U[(np.arange(m)[:, None] * sub + k[None, :])][None, :, None, :]   # (1, M, 1, s+1)
    Vs = V[(np.arange(n)[:, None] * sub + k[None, :])][:, None, :, None]   # (N, 1, s+1, 1)
    n_clipped = 0
    if persp:
        worst = np.minimum.reduce([(P * U[j0] + Q * V[i0][:, None]) / d
                                   for j0 in (np.arange(m) * sub, np.arange(m) * sub + sub)
                                   for i0 in (np.arange(n) * sub, np.arange(n) * sub + sub)])
        bad = worst < min_cos - 1.0
        if bad.any():
            sc = np.where(bad, (1.0 - min_cos) / np.maximum(-worst, 1e-300), 1.0)
            P, Q = P * sc, Q * sc
            n_clipped = int(bad.sum())
        a_c = (P[..., None, None] * Us + Q[..., None, None] * Vs) / d       # (N, M, s+1, s+1)
        b_c = (P * uc[None, :] + Q * vc[:, None]) / d
        hh = h[..., None, None]
        zc = (hh + d * a_c - (d - hh) * b_c[..., None, None]) / (1.0 + a_c)  # plane ∩ sub-corner ray
    else:
        zc = (h[..., None, None] + P[..., None, None] * (Us - uc[None, :, None, None])
              + Q[..., None, None] * (Vs - vc[:, None, None, None]))
    N, M = fine
    II, JJ = np.meshgrid(np.arange(N), np.arange(M), indexing="ij")
    tex = np.stack([(JJ + 0.5) / M, (II + 0.5) / N], axis=-1)              # (sN, sM, 2)
    # corner heights of every sub-facet, (sN, sM, 2, 2) indexed [I, J, b, a]
    zf = np.empty((N, M, 2, 2))
    if mesh == "continuous":
        zs = np.zeros((N + 1, M + 1))
        cnt = np.zeros((N + 1, M + 1))
        for b in range(sub + 1):
            for a in range(sub + 1):
                zs[b:N + b:sub, a:M + a:sub] += zc[:, :, b, a]
                cnt[b:N + b:sub, a:M + a:sub] += 1.0
        zs /= cnt
        for b in (0, 1):
            for a in (0, 1):
                zf[:, :, b, a] = zs[b:N + b, a:M + a]
    else:
        for b in (0, 1):
            for a in (0, 1):
                # sub-facet (s i + β, s j + α) has corner (β + b, α + a) of pixel (i, j)'s plane
                blk = np.stack([np.stack([zc[:, :, be + b, al + a] for al in range(sub)], axis=-1)
                                for be in range(sub)], axis=-2)           # (N, M, s(β), s(α))
                zf[:, :, b, a] = blk.transpose(0, 2, 1, 3).reshape(N, M)
    Uf = np.stack([U[:-1], U[1:]], -1)[None, :, None, :]                  # (1, sM, 1, 2)
    Vf = np.stack([V[:-1], V[1:]], -1)[:, None, :, None]                  # (sN, 1, 2, 1)
    pos = _on_ray(fview, Uf, Vf, zf)                                      # (sN, sM, 2, 2, 3)
    verts = [pos.reshape(-1, 3).astype(np.float32)]
    norms = [np.repeat(nrm.reshape(-1, 3).astype(np.float32), 4, axis=0)]
    texs = [np.repeat(tex.reshape(-1, 2).astype(np.float32), 4, axis=0)]
    tl = np.arange(0, 4 * N * M, 4, dtype=np.uint32)
    tr, bl, br = tl + 1, tl + 2, tl + 3                                    # index 2b + a
    faces = [np.stack([tl, bl, br], -1), np.stack([tl, br, tr], -1)]
    if mesh == "facets":
        n_v = 4 * N * M
        walls = []
        if M > 1:   # between (I, J) and (I, J+1): rays through corners (I, J+1), (I+1, J+1)
            walls.append((zf[:, :-1, 0, 1], zf[:, :-1, 1, 1], zf[:, 1:, 0, 0], zf[:, 1:, 1, 0],
                          np.broadcast_to(U[None, 1:-1], (N, M - 1)), np.broadcast_to(V[:-1, None], (N, M - 1)),
                          np.broadcast_to(U[None, 1:-1], (N, M - 1)), np.broadcast_to(V[1:, None], (N, M - 1)),
                          tex[:, :-1], tex[:, 1:]))
        if N > 1:   # between (I, J) and (I+1, J): rays through corners (I+1, J), (I+1, J+1)
            walls.append((zf[:-1, :, 1, 0], zf[:-1, :, 1, 1], zf[1:, :, 0, 0], zf[1:, :, 0, 1],
                          np.broadcast_to(U[None, :-1], (N - 1, M)), np.broadcast_to(V[1:-1, None], (N - 1, M)),
                          np.broadcast_to(U[None, 1:], (N - 1, M)), np.broadcast_to(V[1:-1, None], (N - 1, M)),
                          tex[:-1], tex[1:]))
        for w in walls:
            v_w, f_w, n_w, t_w = _wall_arrays(fview, *w, n_v, tol=1e-6 * view.footprint)
            verts.append(v_w)
            faces.append(f_w)
            norms.append(n_w)
            texs.append(t_w)
            n_v += v_w.shape[0]
    def cat(parts: list[NDArray[Any]], dtype: Any) -> NDArray[Any]:
        return parts[0] if len(parts) == 1 else np.concatenate([x.astype(dtype, copy=False) for x in parts])

    vertices = cat(verts, np.float32)
    return FacetMesh(vertices=vertices, faces=cat(faces, np.uint32), normals=cat(norms, np.float32),
                     texcoords=cat(texs, np.float32),
                     z_range=(float(vertices[:, 2].min()), float(vertices[:, 2].max())), n_clipped=n_clipped)


def _wall_arrays(view: View, zA0: NDArray[np.float64], zA1: NDArray[np.float64], zB0: NDArray[np.float64],
                 zB1: NDArray[np.float64], U0: NDArray[np.float64], V0: NDArray[np.float64],
                 U1: NDArray[np.float64], V1: NDArray[np.float64], texA: NDArray[np.float64],
                 texB: NDArray[np.float64], first: int, tol: float
                 ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Walls between facet edges A (heights zA0, zA1 on rays 0, 1) and B; walls whose gap is
    below ``tol`` at both ends are left out.  Returns vertices, faces (indices from ``first``),
    normals, texcoords: per wall A0, A1, B0, B1 and the crossing point X."""
    keep = (np.abs(zA0 - zB0) > tol) | (np.abs(zA1 - zB1) > tol)
    zA0, zA1, zB0, zB1, U0, V0, U1, V1 = (x[keep] for x in (zA0, zA1, zB0, zB1, U0, V0, U1, V1))
    texA, texB = texA[keep], texB[keep]
    A0, A1 = _on_ray(view, U0, V0, zA0), _on_ray(view, U1, V1, zA1)
    B0, B1 = _on_ray(view, U0, V0, zB0), _on_ray(view, U1, V1, zB1)
    a, b, w = A1 - A0, B1 - B0, B0 - A0
    aa, bb, ab = (a * a).sum(-1), (b * b).sum(-1), (a * b).sum(-1)
    aw, bw = (a * w).sum(-1), (b * w).sum(-1)
    det = aa * bb - ab * ab
    cross = ((zA0 - zB0) * (zA1 - zB1) < 0) & (det > 0)
    lam = np.where(cross, (aw * bb - ab * bw) / np.where(det > 0, det, 1.0), 0.0)
    X = A0 + np.clip(lam, 0.0, 1.0)[:, None] * a
    k = keep.sum()
    idx = first + 5 * np.arange(k)
    iA0, iA1, iB0, iB1, iX = idx, idx + 1, idx + 2, idx + 3, idx + 4
    t1 = np.where(cross[:, None], np.stack([iA0, iX, iB0], -1), np.stack([iA0, iA1, iB1], -1))
    t2 = np.where(cross[:, None], np.stack([iX, iA1, iB1], -1), np.stack([iA0, iB1, iB0], -1))
    # the wall's plane normal: the plane of the two corner rays
    if view.camera == "perspective":
        C = np.array([view.centre[0], view.centre[1], view.camera_distance])
        r0 = _on_ray(view, U0, V0, np.zeros_like(U0)) - C
        r1 = _on_ray(view, U1, V1, np.zeros_like(U1)) - C
        nw = np.cross(r0, r1)
    else:
        e = np.stack([U1 - U0, V1 - V0, np.zeros_like(U0)], -1)
        nw = np.cross(e, np.array([0.0, 0.0, 1.0]))
    nw = nw / np.linalg.norm(nw, axis=-1, keepdims=True)
    P = np.stack([A0, A1, B0, B1, X], axis=1).reshape(-1, 3)
    faces = []
    for t in (t1, t2):
        g = np.cross(P[t[:, 1] - first] - P[t[:, 0] - first], P[t[:, 2] - first] - P[t[:, 0] - first])
        flip = (g * nw).sum(-1) < 0
        faces.append(np.where(flip[:, None], t[:, [0, 2, 1]], t))
    tX = (texA + texB) / 2
    tex = np.stack([texA, texA, texB, texB, tX], axis=1).reshape(-1, 2)
    return P, np.concatenate(faces), np.repeat(nw, 5, axis=0), tex
