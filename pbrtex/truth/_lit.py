"""Lit fractions of the exact truth: certification, the line test, chords and the fold pixels' hits
(private to :mod:`pbrtex.truth`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ._kernels import k_certify, k_facing, k_half_counts, k_line_max_phi_many, k_lit, k_points_lit
from ._mesh import SNAP, Mesh, mesh_args, view_args


# --------------------------------------------------------------------------- lit: certification
def light_frame(L: NDArray[np.float64]) -> tuple[NDArray[np.float64], float] | None:
    """Horizontal direction ℓ (unit) and tan ε of a light, or None for a vertical light (no cast shadows)."""
    hor = math.hypot(L[0], L[1])
    if hor <= 1e-12 * abs(L[2]):
        return None
    return np.array([L[0] / hor, L[1] / hor]), float(L[2] / hor)


def strip_offsets(e: NDArray[np.float64], t0: float, t1: float) -> NDArray[np.int64]:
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


def sweep_intervals(offsets: NDArray[np.int64]) -> NDArray[np.int64]:
    """Offsets ``(dr, dc)`` as runs ``(dr, dc_lo, dc_hi)`` of consecutive columns, for :func:`k_sweep`."""
    if offsets.size == 0:
        return np.zeros((0, 3), np.int64)
    o = offsets[np.lexsort((offsets[:, 1], offsets[:, 0]))]
    brk = np.flatnonzero((np.diff(o[:, 0]) != 0) | (np.diff(o[:, 1]) != 1)) + 1
    starts = np.concatenate([[0], brk])
    stops = np.concatenate([brk, [len(o)]]) - 1
    return np.stack([o[starts, 0], o[starts, 1], o[stops, 1]], axis=1).astype(np.int64)



@dataclass(frozen=True)
class LightData:
    """Per-light data: faces facing it and certified lit (all mesh faces), and the reach bound per cell."""

    L: NDArray[np.float64]
    facing: NDArray[np.bool_]
    cert: NDArray[np.bool_]
    frame: tuple[NDArray[np.float64], float] | None
    block: tuple[int, int, int, int]
    hahead: NDArray[np.float32] | None    # max height met by the sweep of each uncertain block cell (rounded
                                          # up; +inf at the others, where it is not read)
    rise: NDArray[np.float32] | None      # max φ of the face-away triangles met by the sweep (rounded up)


def prepare_light(mesh: Mesh, L: NDArray[np.float64], block: tuple[int, int, int, int], mode: int = 0) -> LightData:
    """:func:`certified_lit` and the reach bounds of one light, for the cells of ``block`` (``mode``: see
    :func:`k_certify`)."""
    L = np.asarray(L, np.float64)
    L = L / np.linalg.norm(L)
    h = np.ascontiguousarray(mesh.height)
    s = float(mesh.spacing)
    facing = np.empty(2 * mesh.n_cells, np.bool_)
    k_facing(h, s, float(L[0]), float(L[1]), float(L[2]), facing)
    frame = light_frame(L)
    if frame is None or facing.all():
        # no triangle faces away: φ decreases along every light ray, nothing casts a shadow
        return LightData(L, facing, facing.copy(), frame, block, None, None)
    ell, tan_e = frame
    nr, nc = mesh.shape
    i0, j0 = mesh.origin
    reach = (float(h.max()) - float(h.min())) / tan_e + 2 * s * math.sqrt(2)
    offsets = strip_offsets(np.array([ell[0], -ell[1]]) / s, 0.0, reach)
    # only the cells the block's sweeps can reach: rows [R0, R1), columns [C0, C1)
    r0, r1, c0, c1 = block
    pr, pc = (int(np.abs(offsets[:, k]).max()) if offsets.size else 0 for k in (0, 1))
    region = np.array([max(0, r0 - pr), min(nr - 1, r1 + pr), max(0, c0 - pc), min(nc - 1, c1 + pc)], np.int64)
    cert = np.zeros(2 * mesh.n_cells, np.bool_)
    rise = np.empty((r1 - r0, c1 - c0), np.float32)
    hahead = np.empty((r1 - r0, c1 - c0), np.float32)
    k_certify(h, region, np.array(block, np.int64), int(i0), int(j0), s, float(ell[0]), float(ell[1]),
               float(tan_e), facing, np.ascontiguousarray(offsets, np.int64), sweep_intervals(offsets), int(mode),
               cert, rise, hahead)
    return LightData(L, facing, cert, frame, block, hahead, rise)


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
    return prepare_light(mesh, np.asarray(L, np.float64), (0, nr - 1, 0, nc - 1)).cert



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
    k_line_max_phi_many(np.ascontiguousarray(mesh.height), int(mesh.origin[0]), int(mesh.origin[1]),
                         float(mesh.spacing), x0.ravel(), y0.ravel(), float(ell[0]), float(ell[1]), float(tan_e),
                         np.ascontiguousarray(reach).ravel(), out.reshape(-1))
    return out



def light_kernel_args(lt: LightData) -> tuple[Any, ...]:
    """``(rise, hahead, block row, block column, ℓx, ℓy, tan ε, vertical)`` of a light for the kernels."""
    dummy = np.zeros((1, 1), np.float32)
    if lt.frame is None:
        return dummy, dummy, 0, 0, 1.0, 0.0, 1.0, True
    ell, tan_e = lt.frame
    rise = lt.rise if lt.rise is not None else dummy
    hahead = lt.hahead if lt.hahead is not None else dummy
    return rise, hahead, lt.block[0], lt.block[2], float(ell[0]), float(ell[1]), float(tan_e), False


# --------------------------------------------------------------------------- lit: chords
def lit_pieces(mesh: Mesh, view: Any, geo: dict[str, Any], lt: LightData, samples: int, rng: np.random.Generator,
                npix: int) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, int]]:
    """Lit fraction (estimate, standard error), flat (H·W,), of the non-fold pixels for one light.

    ``1 − (shadowed area)/(area)``, the shadowed area summed over the pieces not proven lit only: a pixel
    with none is exactly 1, one with only fully shadowed pieces exactly 0.  Each uncertain piece (facing
    the light, not certified) is crossed by ``m = 2·⌈b-extent / (2·footprint/samples)⌉ ≥ 2`` chords
    along ℓ, one jittered in each of ``m`` equal strata across ℓ; its lit fraction is the ratio of its
    chords' lit to total weights (:func:`k_lit`).  Estimates from all chords, and from the even- and
    the odd-numbered ones (two interleaved half-density patterns whose difference gives the standard
    error, conservatively — collapsed strata).
    """
    H, W, cx, cy, fp, d, persp = view_args(view)
    nc1, ncell, i0, j0, s = mesh_args(mesh)
    den = geo["sums"][:, 0]
    good = den > 0
    safe = np.where(good, den, 1.0)
    shadowed = np.zeros((3, npix))
    rise, hahead, br0, bc0, e0, e1, tan_e, _ = light_kernel_args(lt)
    n_unc, n_ch = k_lit(np.ascontiguousarray(mesh.height), geo["U"], geo["V"], nc1, ncell, i0, j0, s, H, W, cx, cy,
                         fp, d, persp, geo["pf"], geo["pp"], geo["pa"], lt.facing, lt.cert, rise, hahead, br0, bc0,
                         e0, e1, tan_e, 2.0 * view.footprint / samples, rng, SNAP, shadowed)
    ests = np.where(good[None, :], 1.0 - shadowed / safe[None, :], 0.0)
    return ests[0], 0.5 * np.abs(ests[1] - ests[2]), {"uncertain_pieces": int(n_unc), "chords": int(n_ch)}



def fold_lit(mesh: Mesh, lt: LightData, hits: dict[str, Any]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Lit fraction (estimate, standard error) of the fold pixels for one light from the first pattern's hits."""
    nc1, ncell, i0, j0, s = mesh_args(mesh)
    rise, hahead, br0, bc0, e0, e1, tan_e, vertical = light_kernel_args(lt)
    ok = np.empty(hits["face"].size, np.bool_)
    k_points_lit(np.ascontiguousarray(mesh.height), nc1, ncell, i0, j0, s, hits["face"], hits["X"], lt.facing,
                  lt.cert, rise, hahead, br0, bc0, e0, e1, tan_e, vertical, ok)
    lit = np.zeros((2, hits["nf"]))
    k_half_counts(hits["slot"], hits["half"], ok, lit)
    lf = lit / hits["n_half"][:, None]
    return lit.sum(axis=0) / hits["per"], 0.5 * np.abs(lf[0] - lf[1])

