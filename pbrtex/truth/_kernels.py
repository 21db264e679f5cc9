"""The numba kernels of the exact truth (private to :mod:`pbrtex.truth`; the formulas are in its
module notes).

Every kernel is a loop over triangles, pieces, chords or rays in float64 without
fast-math, so each operation rounds as in numpy; the sums run in a fixed order, so the results are
deterministic.  The wrappers that set them up are :mod:`pbrtex.truth._mesh` (geometry, fold pixels)
and :mod:`pbrtex.truth._lit` (lit fractions).
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np

# The per-triangle and per-chord work runs in numba-compiled loops over the same formulas the
# module notes state (float64, no fast-math, so every operation rounds as in numpy); nothing
# is kept per triangle but the pieces' (face, pixel, area).  Sums run in a fixed order (faces
# in order, pixels row-major in each face's box, a pixel's rays in order), so the maps are
# deterministic.
_jit = numba.njit(cache=True, nogil=True, error_model="numpy")


@_jit
def k_face_cells(face: int, nc1: int, ncell: int) -> tuple[int, int, tuple[int, int, int], tuple[int, int, int]]:
    """Cell ``(r, c)`` of a face (:class:`Mesh` face order) and its vertices' rows and columns."""
    upper = face >= ncell
    cell = face - ncell if upper else face
    r, c = cell // nc1, cell % nc1
    if upper:          # (r, c), (r+1, c+1), (r, c+1)
        return r, c, (r, r + 1, r), (c, c + 1, c + 1)
    return r, c, (r, r + 1, r + 1), (c, c, c + 1)   # (r, c), (r+1, c), (r+1, c+1)


@_jit
def k_face_points(hgt: Any, i0: int, j0: int, s: float, rr: tuple[int, int, int], cc: tuple[int, int, int],
                   P: Any) -> None:
    """World vertices ``P`` (3, 3) of the face with vertex rows ``rr`` and columns ``cc``."""
    for k in range(3):
        P[k, 0] = (j0 + cc[k]) * s
        P[k, 1] = -(i0 + rr[k]) * s
        P[k, 2] = hgt[rr[k], cc[k]]


@_jit
def k_face(hgt: Any, U: Any, V: Any, cells: Any, nview: int, idx: int, nc1: int, ncell: int, i0: int, j0: int,
            s: float, P: Any, T: Any) -> tuple[int, int, int, bool]:
    """View face ``idx`` (lower faces of ``cells`` first, then the upper ones): world vertices ``P`` (3, 3) and
    image vertices ``T`` (3, 2) filled in; returns (face id, cell row, cell column, upper)."""
    upper = idx >= nview
    face = cells[idx - nview] + ncell if upper else cells[idx]
    r, c, rr, cc = k_face_cells(face, nc1, ncell)
    k_face_points(hgt, i0, j0, s, rr, cc, P)
    for k in range(3):
        T[k, 0] = U[rr[k], cc[k]]
        T[k, 1] = V[rr[k], cc[k]]
    return face, r, c, upper


@_jit
def k_plane(P: Any) -> tuple[float, float, float, float]:
    """Upward normal ``N`` (unnormalised) and offset ``k = N·P₀`` of a face ``P`` (3, 3)."""
    ax, ay, az = P[1, 0] - P[0, 0], P[1, 1] - P[0, 1], P[1, 2] - P[0, 2]
    bx, by, bz = P[2, 0] - P[0, 0], P[2, 1] - P[0, 1], P[2, 2] - P[0, 2]
    n0 = ay * bz - az * by
    n1 = az * bx - ax * bz
    n2 = ax * by - ay * bx
    return n0, n1, n2, n0 * P[0, 0] + n1 * P[0, 1] + n2 * P[0, 2]


@_jit
def k_box(T: Any) -> tuple[float, float, float, float]:
    """Bounding box ``(u_lo, u_hi, v_lo, v_hi)`` of an image triangle ``T`` (3, 2)."""
    return (min(min(T[0, 0], T[1, 0]), T[2, 0]), max(max(T[0, 0], T[1, 0]), T[2, 0]),
            min(min(T[0, 1], T[1, 1]), T[2, 1]), max(max(T[0, 1], T[1, 1]), T[2, 1]))


@_jit
def k_pixel_range(lo: float, hi: float, n: int) -> tuple[int, int]:
    """First and last pixel index (clipped to ``[0, n−1]``) of a box side."""
    a, b = int(math.floor(lo)), int(math.floor(hi))
    return min(max(a, 0), n - 1), min(max(b, 0), n - 1)


@_jit
def k_clip_half(px: Any, py: Any, n: int, axis: int, bound: float, above: bool, qx: Any, qy: Any) -> int:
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
def k_clip_pixel(T: Any, box: tuple[float, float, float, float], col: int, row: int, px: Any, py: Any, qx: Any,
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
            n = k_clip_half(px, py, n, axis, bound, above, qx, qy)
    return n


@_jit
def k_polygon_area(px: Any, py: Any, n: int) -> float:
    """Area of a convex polygon (shoelace)."""
    acc = 0.0
    for j in range(n):
        j1 = j + 1 if j + 1 < n else 0
        acc += px[j] * py[j1] - py[j] * px[j1]
    return 0.5 * abs(acc)


@_jit
def k_pairs(hgt: Any, U: Any, V: Any, cells: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int,
             W: int, persp: bool, d: float) -> tuple[int, int, float]:
    """Counts of the geometry pass: (face, pixel) box pairs of the back faces and of the front faces, and the
    largest depth spread δ of the view faces."""
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    nview = cells.size
    nb = nf = 0
    dmax = 0.0
    for idx in range(2 * nview):
        k_face(hgt, U, V, cells, nview, idx, nc1, ncell, i0, j0, s, P, T)
        box = k_box(T)
        a0, a1 = k_pixel_range(box[0], box[1], W)
        b0, b1 = k_pixel_range(box[2], box[3], H)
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
def k_fold_mark(hgt: Any, U: Any, V: Any, cells: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int,
                 W: int, sliver: float, fold: Any) -> None:
    """Mark the pixels into which a back-facing face projects (clipped area above ``sliver``)."""
    P = np.empty((3, 3))
    T = np.empty((3, 2))
    px, py, qx, qy = np.empty(8), np.empty(8), np.empty(8), np.empty(8)
    nview = cells.size
    for idx in range(2 * nview):
        k_face(hgt, U, V, cells, nview, idx, nc1, ncell, i0, j0, s, P, T)
        e1u, e1v = T[1, 0] - T[0, 0], T[1, 1] - T[0, 1]
        e2u, e2v = T[2, 0] - T[0, 0], T[2, 1] - T[0, 1]
        if e1u * e2v - e1v * e2u < 0:
            continue
        box = k_box(T)
        a0, a1 = k_pixel_range(box[0], box[1], W)
        b0, b1 = k_pixel_range(box[2], box[3], H)
        for row in range(b0, b1 + 1):
            for col in range(a0, a1 + 1):
                if fold[row * W + col]:
                    continue
                n = k_clip_pixel(T, box, col, row, px, py, qx, qy)
                if n and k_polygon_area(px, py, n) > sliver:
                    fold[row * W + col] = True


@_jit
def k_integrate(hgt: Any, alb: Any, U: Any, V: Any, cells: Any, nc1: int, ncell: int, i0: int, j0: int, s: float,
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
        face, r, c, upper = k_face(hgt, U, V, cells, nview, idx, nc1, ncell, i0, j0, s, P, T)
        e1u, e1v = T[1, 0] - T[0, 0], T[1, 1] - T[0, 1]
        e2u, e2v = T[2, 0] - T[0, 0], T[2, 1] - T[0, 1]
        if not e1u * e2v - e1v * e2u < 0:
            continue
        box = k_box(T)
        a0, a1 = k_pixel_range(box[0], box[1], W)
        b0, b1 = k_pixel_range(box[2], box[3], H)
        n0, n1, n2, kk = k_plane(P)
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
                n = k_clip_pixel(T, box, col, row, px, py, qx, qy)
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
def k_line_max_phi(hf: Any, nr: int, nc: int, i0: int, j0: int, s: float, x0: float, y0: float, e0: float,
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
def k_line_span(pa: Any, pb: Any, n: int, b: float) -> tuple[float, float]:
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
def k_lit(hgt: Any, U: Any, V: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int, W: int, cx: float,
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
        r, c, rr, cc = k_face_cells(face, nc1, ncell)
        k_face_points(hgt, i0, j0, s, rr, cc, P)
        for k in range(3):
            T[k, 0] = U[rr[k], cc[k]]
            T[k, 1] = V[rr[k], cc[k]]
            fa[k] = P[k, 0] * e0 + P[k, 1] * e1
            fb[k] = P[k, 0] * q0 + P[k, 1] * q1
        n0, n1, n2, kk = k_plane(P)
        col, row = pix % W, pix // W
        box = k_box(T)
        whole = box[0] >= col and box[1] <= col + 1 and box[2] >= row and box[3] <= row + 1
        bmin, bmax = min(min(fb[0], fb[1]), fb[2]), max(max(fb[0], fb[1]), fb[2])
        nv = 3
        if not whole:
            nv = k_clip_pixel(T, box, col, row, px, py, qx, qy)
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
            f_in, a1 = k_line_span(fa, fb, 3, b)
            if whole:
                a_in, a_out = f_in, a1
            else:
                a_in, a_out = k_line_span(ua, ub, nv, b)
            n_ch += 1
            if not (np.isfinite(a_in) and np.isfinite(a_out) and np.isfinite(a1) and a_out > a_in):
                continue
            zc0 = (kk - b * (n0 * q0 + n1 * q1)) / n2
            z_in, z_out, z1 = zc0 + zc1 * a_in, zc0 + zc1 * a_out, zc0 + zc1 * a1
            phi_in, phi_out, phi1 = z_in - a_in * tan_e, z_out - a_out * tan_e, z1 - a1 * tan_e
            S = phi1
            if not phi1 >= rise_c:
                reach = max((ahead_c - z1) / tan_e, 0.0) + 1e-12
                S = max(S, k_line_max_phi(hf, nr, nc, i0, j0, s, a1 * e0 + b * q0, a1 * e1 + b * q1, e0, e1,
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
def k_fold_rays(hgt: Any, alb: Any, U: Any, V: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, H: int,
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
                r, c, rr, cc = k_face_cells(face, nc1, ncell)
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
                k_face_points(hgt, i0, j0, s, rr, cc, P)
                n0, n1, n2, kk = k_plane(P)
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
            r, c, rr, cc = k_face_cells(face, nc1, ncell)
            k_face_points(hgt, i0, j0, s, rr, cc, P)
            n0, n1, n2, kk = k_plane(P)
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
def k_points_lit(hgt: Any, nc1: int, ncell: int, i0: int, j0: int, s: float, faces: Any, X: Any, facing: Any,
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
                ok = phi >= k_line_max_phi(hf, nr, nc, i0, j0, s, x, y, e0, e1, tan_e, reach, phi)
        out[i] = ok




@_jit
def k_sweep(a: Any, a0: int, a1: int, b0: int, b1: int, runs: Any, out: Any) -> None:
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
def k_facing(h: Any, s: float, L0: float, L1: float, L2: float, out: Any) -> None:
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
def k_up32(v: float) -> np.float32:
    """The smallest float32 ``>= v`` (an upper bound stays one at half the memory)."""
    b = np.float32(v)
    if b < v:
        b = np.nextafter(b, np.float32(np.inf))
    return b


@_jit
def k_certify(h: Any, region: Any, block: Any, i0: int, j0: int, s: float, e0: float, e1: float, tan_e: float,
               facing: Any, offsets: Any, runs: Any, mode: int, cert: Any, rise32: Any, hahead32: Any) -> None:
    """:func:`certified_lit` for the cells of ``block`` ``(r0, r1, c0, c1)``, sweeping the cells of
    ``region`` ``(R0, R1, C0, C1)`` (vertex rows ``R0..R1``) along the strip ``offsets`` ``(dr, dc)``
    (also given as ``runs``, :func:`sweep_intervals`): ``cert`` (faces, face order) set for the block's
    faces proven lit; ``rise32`` (block cells) the largest φ of a face-away triangle met by each cell's
    sweep and ``hahead32`` the largest height met, both rounded up to float32.

    Both maxima are exact maxima over the same sets whichever way they are found: ``rise`` by scattering
    each face-away cell's φ to the cells whose sweep meets it when there are few such cells (most face the
    light), else by the sliding-window sweep (:func:`k_sweep`); ``hahead`` is read only at the cells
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
        k_sweep(rise, a0, r1 - R0, b0, c1 - C0, runs, ahead)
    n_unc = 0
    for r in range(nbr):
        for c in range(nbc):
            rr, cc = a0 + r, b0 + c
            p00, p10, p11, p01 = phi[rr, cc], phi[rr + 1, cc], phi[rr + 1, cc + 1], phi[rr, cc + 1]
            k = (r0 + r) * nc1 + c0 + c
            a = ahead[r, c]
            cert[k] = facing[k] and a <= min(min(p00, p10), p11) - tol
            cert[ncell + k] = facing[ncell + k] and a <= min(min(p00, p11), p01) - tol
            rise32[r, c] = k_up32(a)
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
                hahead32[r, c] = k_up32(m)
    else:
        hahead = np.full((nbr, nbc), -np.inf)
        k_sweep(hcell, a0, r1 - R0, b0, c1 - C0, runs, hahead)
        for r in range(nbr):
            for c in range(nbc):
                hahead32[r, c] = k_up32(hahead[r, c])




@_jit
def k_line_max_phi_many(hgt: Any, i0: int, j0: int, s: float, x0: Any, y0: Any, e0: float, e1: float, tan_e: float,
                         reach: Any, out: Any) -> None:
    nr, nc = hgt.shape
    hf = hgt.ravel()
    for i in range(x0.size):
        out[i] = k_line_max_phi(hf, nr, nc, i0, j0, s, x0[i], y0[i], e0, e1, tan_e, reach[i], np.inf)



@_jit
def k_half_counts(slot: Any, half: Any, ok: Any, out: Any) -> None:
    """``out[h, i]`` += 1 for each point with ``ok`` in slot ``i`` and checkerboard half ``h`` (exact counts)."""
    for k in range(slot.size):
        if ok[k]:
            out[half[k], slot[k]] += 1.0

