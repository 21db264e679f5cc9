"""Where the surface and the camera are: the view, the height tile, the mesh region and its arrays,
and the sub-pixel pattern of point probes (numpy; docs/DESIGN.md §2).

The tiles sample ``(i, j)`` (any integers, taken modulo the tile) sits at world ``x = j·s,
y = −i·s`` (x = +col, y = −row); the mesh has one vertex per sample and two triangles per cell
(:func:`heightfield_arrays`), which :mod:`pbrtex.render` renders and :mod:`pbrtex.truth` integrates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["View", "HeightTile", "mesh_region", "heightfield_arrays", "TRUTH_ROTATION", "truth_pattern",
           "cell_points"]


@dataclass(frozen=True)
class View:
    """A camera looking straight down −z at ``centre``.

    Attributes
    ----------
    image_size : (int, int)
        ``(H, W)`` pixels.
    footprint : float
        World units per pixel on the plane ``z = 0`` (> 0).
    camera : {"perspective", "orthographic"}
    camera_distance : float
        Height of the camera's centre of projection above ``z = 0`` (world
        units, > 0); for the orthographic camera only the ray origin.
    centre : (float, float)
        World ``(x, y)`` of the view centre.
    """

    image_size: tuple[int, int]
    footprint: float
    camera: str = "perspective"
    camera_distance: float = 1.0
    centre: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        h, w = self.image_size
        if int(h) <= 0 or int(w) <= 0:
            raise ValueError(f"image_size must be positive, got {self.image_size}")
        if not self.footprint > 0:
            raise ValueError(f"footprint must be > 0, got {self.footprint}")
        if self.camera not in ("perspective", "orthographic"):
            raise ValueError(f"camera: must be 'perspective' or 'orthographic', got {self.camera!r}")
        if not self.camera_distance > 0:
            raise ValueError(f"camera_distance must be > 0, got {self.camera_distance}")

    @property
    def extent(self) -> tuple[float, float]:
        """``(width, height)`` of the view on ``z = 0`` in world units."""
        return self.image_size[1] * self.footprint, self.image_size[0] * self.footprint

    @property
    def fov_x_deg(self) -> float:
        """Horizontal field of view (degrees) of the perspective camera."""
        return float(np.degrees(2 * np.arctan(0.5 * self.extent[0] / self.camera_distance)))



@dataclass(frozen=True)
class HeightTile:
    """A periodic height/albedo tile placed in the world (see the module notes).

    Attributes
    ----------
    height : ndarray, shape (N, M)
        Heights in world units.
    albedo : ndarray, shape (N, M, 3)
        Linear RGB albedo in [0, 1] at the height samples.
    spacing : float
        World units between samples.
    """

    height: NDArray[np.float32]
    albedo: NDArray[np.float32]
    spacing: float

    @classmethod
    def from_surface(cls, surface: Any) -> "HeightTile":
        """From any object with ``height``, ``albedo`` and ``spacing`` (e.g. ``textures.Surface``)."""
        return cls(np.asarray(surface.height, np.float32), np.asarray(surface.albedo, np.float32),
                   float(surface.spacing))

    def __post_init__(self) -> None:
        h = np.asarray(self.height)
        a = np.asarray(self.albedo)
        if h.ndim != 2 or min(h.shape) < 2:
            raise ValueError(f"height: expected shape (N, M) with N, M >= 2, got {h.shape}")
        if a.shape != h.shape + (3,):
            raise ValueError(f"albedo: expected shape {h.shape + (3,)}, got {a.shape}")
        if not np.all(np.isfinite(h)):
            raise ValueError("height: contains non-finite values")
        if not (np.all(np.isfinite(a)) and a.min() >= 0 and a.max() <= 1):
            raise ValueError("albedo: values must be finite and in [0, 1]")
        if not self.spacing > 0:
            raise ValueError(f"spacing must be > 0, got {self.spacing}")


def mesh_region(view: View, tile: HeightTile, margin: float) -> tuple[int, int, int, int]:
    """Sample index range ``(i0, i1, j0, j1)`` (inclusive) of the mesh for a view.

    The region covers the camera's view at the lowest height of the tile (a
    perspective view widens below ``z = 0``), plus ``margin`` world units on
    every side (for shadows cast from outside the view), plus one sample.
    """
    if margin < 0:
        raise ValueError(f"margin must be >= 0, got {margin}")
    wx, wy = view.extent
    grow = 1.0
    if view.camera == "perspective":
        zmin = float(np.min(tile.height))
        zmax = float(np.max(tile.height))
        if zmax >= view.camera_distance:
            raise ValueError(f"camera_distance {view.camera_distance} is inside the surface (max height {zmax})")
        grow = max(1.0, (view.camera_distance - zmin) / view.camera_distance)
    hx = 0.5 * wx * grow + margin
    hy = 0.5 * wy * grow + margin
    s = tile.spacing
    cx, cy = view.centre
    j0 = int(np.floor((cx - hx) / s)) - 1
    j1 = int(np.ceil((cx + hx) / s)) + 1
    # y = -i*s  ->  i = -y/s
    i0 = int(np.floor(-(cy + hy) / s)) - 1
    i1 = int(np.ceil(-(cy - hy) / s)) + 1
    return i0, i1, j0, j1


def heightfield_arrays(tile: HeightTile, region: tuple[int, int, int, int]
                       ) -> tuple[NDArray[np.float32], NDArray[np.uint32], NDArray[np.float32]]:
    """Vertex, face and texcoord arrays of the height-field mesh over a region.

    Parameters
    ----------
    tile : HeightTile
    region : (i0, i1, j0, j1)
        Inclusive sample index range (any integers; the tile repeats).

    Returns
    -------
    vertices : ndarray, shape (V, 3), float32
        ``(j·s, −i·s, h[i mod N, j mod M])``, row-major over ``(i, j)``.
    faces : ndarray, shape (F, 3), uint32
        Two counter-clockwise (seen from +z, so normals point up) triangles
        per cell, split along the ``(i, j)``–``(i+1, j+1)`` diagonal.
    texcoords : ndarray, shape (V, 2), float32
        ``((j + ½)/M, (i + ½)/N)``: texel ``(i mod N, j mod M)`` of the albedo
        bitmap is centred on vertex ``(i, j)`` (the bitmap repeats).
    """
    i0, i1, j0, j1 = region
    if i1 <= i0 or j1 <= j0:
        raise ValueError(f"region: empty sample range {region}")
    n, m = tile.height.shape
    s = tile.spacing
    ii = np.arange(i0, i1 + 1)
    jj = np.arange(j0, j1 + 1)
    nr, nc = ii.size, jj.size
    z = np.asarray(tile.height, np.float32)[np.ix_(ii % n, jj % m)]
    x = np.broadcast_to((jj * s)[None, :], (nr, nc))
    y = np.broadcast_to((-ii * s)[:, None], (nr, nc))
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    u = np.broadcast_to(((jj + 0.5) / m)[None, :], (nr, nc))
    v = np.broadcast_to(((ii + 0.5) / n)[:, None], (nr, nc))
    texcoords = np.stack([u, v], axis=-1).reshape(-1, 2).astype(np.float32)
    idx = np.arange(nr * nc, dtype=np.uint32).reshape(nr, nc)
    a = idx[:-1, :-1]
    b = idx[:-1, 1:]
    c = idx[1:, 1:]
    d = idx[1:, :-1]
    faces = np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3),
                            np.stack([a, c, b], -1).reshape(-1, 3)], axis=0).astype(np.uint32)
    return vertices, faces, texcoords



#: Rotation (radians) of the ray-cast truth sample grid about the pixel centre.
TRUTH_ROTATION = 0.1234


def truth_pattern(samples: int) -> NDArray[np.float64]:
    """Sub-pixel ray positions of the ground truth, shape ``(T, T, 2)`` as (x, y) in [0, 1).

    A ``T × T`` grid of stratum centres rotated by :data:`TRUTH_ROTATION`
    about the pixel centre: one ray per stratum, the centroid exactly at the
    pixel centre (so footprint means of functions linear over the pixel are
    exact), and no ray on a mesh grid line or cell diagonal.  (Unrotated
    centres fall exactly on the lattice when the mesh is aligned with the
    pixels, and an axis-aligned shadow ray running along a mesh edge can slip
    through the non-watertight intersector.)
    """
    t = int(samples)
    c = (np.arange(t) + 0.5) / t - 0.5
    gy, gx = np.meshgrid(c, c, indexing="ij")
    co, si = np.cos(TRUTH_ROTATION), np.sin(TRUTH_ROTATION)
    x = co * gx - si * gy + 0.5
    y = si * gx + co * gy + 0.5
    return np.stack([x, y], axis=-1)



def cell_points(shape: tuple[int, int], spacing: float, per_axis: int = 2) -> NDArray[np.float64]:
    """World ``(x, y)`` of ``per_axis²`` stratified points in every cell of a height tile.

    Cell ``(i, j)`` spans samples ``(i, j)`` to ``(i + 1, j + 1)``; its points
    are the :func:`truth_pattern` positions within it, so none lies on a mesh
    edge or cell diagonal: what :func:`probe_surface` needs for area fractions
    (e.g. the shadowed fraction of a surface).

    Returns
    -------
    ndarray, shape (N, M, per_axis², 2)
        ``x = (j + u)·s``, ``y = −(i + v)·s`` for pattern positions ``(u, v)``.
    """
    off = truth_pattern(per_axis).reshape(-1, 2)
    jj, ii = np.meshgrid(np.arange(int(shape[1])), np.arange(int(shape[0])))
    x = (jj[..., None] + off[:, 0]) * float(spacing)
    y = -(ii[..., None] + off[:, 1]) * float(spacing)
    return np.stack([x, y], axis=-1)
