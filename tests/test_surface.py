"""Tests of pbrtex.surface: integration of a footprint-mean gradient to heights.

Oracles: closed forms of footprint means (sine, quadratic, step), the per-mode
amplitude factors derived in the module docstring (each stencil's transfer
function, worked out by hand), symmetry of the problem under image flips and
transposition, and exact footprint means of a bilinear catalogue surface.
"""

from __future__ import annotations

import doctest
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.special import sici

from pbrtex import conventions, surface, textures

S = 0.01  # footprint, world units
METHODS = sorted(surface.METHODS)
TIGHT = dict(rtol=1e-13)  # Poisson solves compared with exact values


def g2(theta):
    """Trapezoid amplitude factor along one axis: (θ/2) cot(θ/2)."""
    return (theta / 2) / np.tan(theta / 2)


def g4(theta):
    """Cubic-stencil amplitude factor along one axis: (13 cos(θ/2) − cos(3θ/2))/12 · (θ/2)/sin(θ/2)."""
    return (13 * np.cos(theta / 2) - np.cos(1.5 * theta)) / 12 * (theta / 2) / np.sin(theta / 2)


def sine_relief(shape, kx, ky, a=0.02, s=S):
    """h = a sin(kx x + ky y): point heights, and the exact footprint means of h, p, q at the pixels.

    The mean of cos(kx x + ky y) over the square [xc ± s/2] × [yc ± s/2] is
    cos(kx xc + ky yc) · sinc(kx s/2) · sinc(ky s/2) (sin t / t), likewise for sin.
    """
    x, y = conventions.pixel_centres(shape, s)
    damp = np.sinc(kx * s / 2 / np.pi) * np.sinc(ky * s / 2 / np.pi)   # numpy sinc(t) = sin(πt)/(πt)
    phase = kx * x + ky * y
    return (a * np.sin(phase), a * damp * np.sin(phase),
            a * kx * damp * np.cos(phase), a * ky * damp * np.cos(phase))


def harmonic_k(shape, nx, ny, s=S):
    """Wave numbers of a sine with nx periods along x and ny along y over the image."""
    H, W = shape
    return 2 * np.pi * nx / (W * s), 2 * np.pi * ny / (H * s)


def centred(a, mask=None):
    m = np.ones(a.shape, bool) if mask is None else mask
    return a - a[m].mean()


# ---------------------------------------------------------------- sine relief

@pytest.mark.parametrize("shape", [(48, 64), (45, 51)])
def test_frankot_chellappa_exact_for_periodic_sine(shape):
    # the footprint-mean p, q of a DFT-harmonic sine are the exact derivatives of the
    # footprint-mean height H̄, a sine of the same frequency: FC returns H̄ exactly, which is
    # the point height attenuated by sinc(kx s/2) sinc(ky s/2)
    kx, ky = harmonic_k(shape, 3, -5)
    h, hbar, p, q = sine_relief(shape, kx, ky)
    out = surface.integrate(p, q, S, method="frankot_chellappa")
    np.testing.assert_allclose(out, centred(hbar), atol=1e-14)
    damp = np.sinc(kx * S / 2 / np.pi) * np.sinc(ky * S / 2 / np.pi)
    assert damp < 0.99
    np.testing.assert_allclose(out, damp * centred(h), atol=1e-14)


@pytest.mark.parametrize("stencil, g", [("trapezoid", g2), ("cubic", g4)])
def test_periodic_poisson_sine_amplitude_factor(stencil, g):
    # Per Fourier mode the least-squares solution of the two difference equations is
    # Ĥ = (|dx|² gx + |dy|² gy)/(|dx|² + |dy|²) · H̄ with |d|² = 4 sin²(θ/2): the two
    # axis factors weighted by sin²(θ/2) (module docstring)
    shape = (40, 48)
    kx, ky = harmonic_k(shape, 7, 3)
    _, hbar, p, q = sine_relief(shape, kx, ky)
    tx, ty = kx * S, ky * S
    wx, wy = np.sin(tx / 2) ** 2, np.sin(ty / 2) ** 2
    factor = (wx * g(tx) + wy * g(ty)) / (wx + wy)
    assert factor < 0.999
    out = surface.integrate(p, q, S, method="poisson", stencil=stencil, periodic=True, **TIGHT)
    np.testing.assert_allclose(out, factor * centred(hbar), atol=1e-12)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_nonperiodic_poisson_sine_along_one_axis(axis):
    # along one axis the difference equations are consistent (zero residual), so a row (column)
    # is the running sum of the targets: trapezoid = g2·ΔH̄ everywhere; the cubic stencil = g4·ΔH̄
    # except the first and last pair, whose outer pixel is off the image (trapezoid fallback).
    # Any frequency, not a harmonic of the image.
    shape = (9, 40) if axis == "x" else (40, 9)
    k = 2 * np.pi / (6.3 * S)
    kx, ky = (k, 0.0) if axis == "x" else (0.0, k)
    _, hbar, p, q = sine_relief(shape, kx, ky)
    theta = k * S
    line = hbar[0] if axis == "x" else hbar[:, 0]
    d = np.diff(line)
    for stencil in ("trapezoid", "cubic"):
        steps = g2(theta) * d
        if stencil == "cubic":
            steps = g4(theta) * d
            steps[[0, -1]] = g2(theta) * d[[0, -1]]
        expect = np.concatenate([[0.0], np.cumsum(steps)])
        expect = np.broadcast_to(expect[None, :] if axis == "x" else expect[:, None], shape)
        out = surface.integrate(p, q, S, stencil=stencil, **TIGHT)
        np.testing.assert_allclose(out, centred(expect), atol=1e-12)


def test_central_difference_gradient_integrates_to_attenuated_height():
    # conventions.gradient_from_height is the central difference of point heights: for a sine
    # along x it is the true slope times sin θ / θ, so FC returns the heights times sin θ / θ
    shape = (16, 32)
    kx, _ = harmonic_k(shape, 5, 0)
    x, _ = conventions.pixel_centres(shape, S)
    h = 0.03 * np.sin(kx * x)
    p, q = conventions.gradient_from_height(h, S)
    theta = kx * S
    out = surface.integrate(p, q, S, method="frankot_chellappa")
    np.testing.assert_allclose(out, np.sin(theta) / theta * centred(h), atol=1e-14)


def test_frankot_chellappa_removes_the_curl_component():
    # FC is the projection onto integrable fields: adding the divergence-free field
    # (∂ψ/∂y, −∂ψ/∂x) of a periodic ψ changes nothing
    shape = (32, 40)
    kx, ky = harmonic_k(shape, 2, 3)
    _, _, p, q = sine_relief(shape, kx, ky)
    x, y = conventions.pixel_centres(shape, S)
    jx, jy = harmonic_k(shape, 4, -1)
    psi_x, psi_y = jx * np.cos(jx * x + jy * y), jy * np.cos(jx * x + jy * y)   # ∇ of ψ = sin(jx x + jy y)
    base = surface.integrate(p, q, S, method="frankot_chellappa")
    curl = surface.integrate(p + 0.1 * psi_y, q - 0.1 * psi_x, S, method="frankot_chellappa")
    np.testing.assert_allclose(curl, base, atol=1e-14)


# ---------------------------------------------------------------- paraboloid

def quadratic(shape, s=S):
    """h = 3 (x − 0.05)² + 1.5 x y + 6 (y + 0.03)²: footprint means of h, p, q (closed forms).

    The mean of x² over a pixel is xc² + s²/12, of x y it is xc yc, of a linear function its
    value at the centre.
    """
    x, y = conventions.pixel_centres(shape, s)
    hbar = 3 * ((x - 0.05) ** 2 + s * s / 12) + 1.5 * x * y + 6 * ((y + 0.03) ** 2 + s * s / 12)
    return hbar, 6 * (x - 0.05) + 1.5 * y, 1.5 * x + 12 * (y + 0.03)


@pytest.mark.parametrize("stencil", surface.STENCILS)
def test_poisson_exact_for_paraboloid_fc_errs_at_the_border(stencil):
    # both stencils are exact for quadratic H̄ (trapezoid: exact for quadratics; cubic: for cubics)
    shape = (30, 36)
    hbar, p, q = quadratic(shape)
    span = np.ptp(hbar)
    out = surface.integrate(p, q, S, stencil=stencil, **TIGHT)
    np.testing.assert_allclose(out, centred(hbar), atol=1e-12 * span)
    # FC: the periodic extension of a linear gradient jumps at the image edges; the error is
    # large and largest at the border
    err = np.abs(surface.integrate(p, q, S, method="frankot_chellappa") - centred(hbar))
    border = np.zeros(shape, bool)
    border[[0, -1], :] = border[:, [0, -1]] = True
    assert err.max() > 1e-2 * span
    assert err[border].max() == err.max()
    assert err[border].mean() > 2 * err[8:-8, 8:-8].mean()


@pytest.mark.parametrize("fill", sorted(surface.FILL_METHODS))
@pytest.mark.parametrize("stencil", surface.STENCILS)
def test_poisson_paraboloid_with_holes_exact_everywhere(stencil, fill):
    # valid pairs alone still integrate the quadratic exactly; the gradient is linear, which both
    # fills reproduce in holes away from the image edge, and the filled pairs are exact too
    shape = (32, 40)
    hbar, p, q = quadratic(shape)
    valid = np.ones(shape, bool)
    rr, cc = np.mgrid[0:32, 0:40]
    valid[(rr - 10) ** 2 + (cc - 12) ** 2 <= 9] = False
    valid[20:23, 25:33] = False
    pn, qn = np.where(valid, p, np.nan), np.where(valid, q, np.nan)
    out = surface.integrate(pn, qn, S, valid, stencil=stencil, fill=fill, **TIGHT)
    np.testing.assert_allclose(out, centred(hbar, valid), atol=1e-11 * np.ptp(hbar))


def test_quadratic_holes_give_cps_default_valid_mask():
    # valid=None takes the finite pixels
    shape = (20, 24)
    hbar, p, q = quadratic(shape)
    valid = np.ones(shape, bool)
    valid[8:11, 9:13] = False
    pn, qn = np.where(valid, p, np.nan), np.where(valid, q, np.nan)
    np.testing.assert_array_equal(surface.integrate(pn, qn, S, **TIGHT),
                                  surface.integrate(pn, qn, S, valid, **TIGHT))


# ---------------------------------------------------------------- steps

def test_step_without_gradient_is_lost():
    # a jump in h that the gradient does not show (p = q = 0) cannot be integrated: all flat
    shape = (12, 16)
    p = q = np.zeros(shape)
    for method in METHODS:
        np.testing.assert_allclose(surface.integrate(p, q, S, method=method), 0.0, atol=1e-15)


def test_step_with_its_gradient():
    # a step of c in the middle of pixel column j0: footprint-mean p = c/s there, H̄ = 0, c/2, c
    shape, j0, c = (10, 64), 30, 1.0
    p, q = np.zeros(shape), np.zeros(shape)
    p[:, j0] = c / S
    hbar = np.zeros(shape)
    hbar[:, j0] = c / 2
    hbar[:, j0 + 1:] = c
    # trapezoid: exact and local
    out = surface.integrate(p, q, S, stencil="trapezoid", **TIGHT)
    np.testing.assert_allclose(out, centred(hbar), atol=1e-12)
    # cubic: the targets s(−g₋₁ + 13g₀ + 13g₁ − g₂)/24 put −c/24, 13c/24, 13c/24, −c/24 on the
    # four pairs around j0: ripples of ∓c/24 next to the step, exact elsewhere
    ripple = hbar.copy()
    ripple[:, j0 - 1] -= c / 24
    ripple[:, j0 + 1] += c / 24
    out = surface.integrate(p, q, S, **TIGHT)
    np.testing.assert_allclose(out, centred(ripple), atol=1e-12)
    # Frankot–Chellappa: periodic, so the mean gradient c/(W s) is lost — the step comes back as
    # a sawtooth (step − c x / (W s)) — and the spectral integral of the one-pixel gradient
    # rings: at j pixels from the step the value is Si(π j)/π ± ½ (Gibbs), so the error is
    # ±(Si(π j)/π − ½), up to O(1/W) for the periodic kernel
    x, _ = conventions.pixel_centres(shape, S)
    out = surface.integrate(p, q, S, method="frankot_chellappa")
    res = out - (hbar - c * x / (shape[1] * S))
    res -= res[:, j0:j0 + 1]
    for j in (1, 2, 3):
        gibbs = sici(np.pi * j)[0] / np.pi - 0.5
        assert abs(gibbs) > 0.015
        np.testing.assert_allclose(res[:, j0 + j], gibbs * c, atol=0.003 * c)
        np.testing.assert_allclose(res[:, j0 - j], -gibbs * c, atol=0.003 * c)


@pytest.mark.parametrize("stencil", surface.STENCILS)
def test_step_hidden_by_an_invalid_line(stencil):
    # h = a x + c [x > x0] with p = a, q = 0 known everywhere except the columns at the step
    # (a shadowed cliff): two components, each exact up to its constant; the bridge through the
    # filled gradient (a) carries the slope across, so the result is the plane a x — the step,
    # which is not in the data, is lost (anchoring each component's mean at 0 would have
    # broken the plane into two level pieces instead)
    shape, a, c = (14, 30), 0.2, 0.05
    x, _ = conventions.pixel_centres(shape, S)
    hbar = a * x + c * (np.arange(30) >= 15)[None, :]
    valid = np.ones(shape, bool)
    valid[:, 14:16] = False
    p = np.where(valid, a, np.nan)
    q = np.where(valid, 0.0, np.nan)
    n, labels = surface.components(valid)
    assert n == 2
    out = surface.integrate(p, q, S, valid, stencil=stencil, **TIGHT)
    np.testing.assert_allclose(out, centred(a * x, valid), atol=1e-12)
    for k in range(n):
        err = (out - hbar)[labels == k]
        assert np.ptp(err) < 1e-12                       # each component exact up to a constant
    # periodic: the two halves touch across the wrap; one component, the cliff still not seen
    assert surface.components(valid, periodic=True)[0] == 1


# ---------------------------------------------------------------- holes

@pytest.mark.parametrize("method", METHODS)
def test_holes_in_a_smooth_relief_are_filled_smoothly(method):
    # sine relief of wavelength 16 px with disk holes of radius 2 px. Compared with the same
    # method on the complete data, the only change is the gradient in the holes: the filled one
    # instead of the true one, off by at most ε (the fill's own error). Integrated across a
    # hole (at most 2r + 1 pixel steps from its rim), that moves heights by at most
    # (2r + 2)·s·ε; far from the holes nothing moves
    shape, r = (48, 48), 2
    kx, ky = harmonic_k(shape, 3, 1)
    _, _, p, q = sine_relief(shape, kx, ky)
    rr, cc = np.mgrid[0:48, 0:48]
    valid = np.ones(shape, bool)
    for r0, c0 in [(10, 10), (12, 30), (30, 20), (36, 38)]:
        valid[(rr - r0) ** 2 + (cc - c0) ** 2 <= r * r] = False
    pn, qn = np.where(valid, p, np.nan), np.where(valid, q, np.nan)
    eps = max(np.abs(surface.fill_invalid(pn, valid) - p).max(), np.abs(surface.fill_invalid(qn, valid) - q).max())
    assert eps < 0.05 * np.abs(p).max()                       # the fill itself is good
    full = centred(surface.integrate(p, q, S, method=method), valid)   # the true gradient everywhere
    out = surface.integrate(pn, qn, S, valid, method=method)
    assert np.abs(out - full).max() <= (2 * r + 2) * S * eps
    zero = centred(surface.integrate(np.where(valid, p, 0.0), np.where(valid, q, 0.0), S, method=method), valid)
    assert np.abs(zero - full).max() > 3 * np.abs(out - full).max()   # a zero gradient in the holes is worse


# ---------------------------------------------------------------- symmetry

@pytest.mark.parametrize("method", METHODS)
def test_flip_and_transpose_symmetry(method):
    # any gradient field (integrable or not), with holes: mirroring the image left-right maps
    # x → −x (p → −p); transposing maps x → −y, y → −x (p' = −qᵀ, q' = −pᵀ)
    rng = np.random.default_rng(3)
    shape = (20, 26)
    p, q = rng.normal(size=shape), rng.normal(size=shape)
    valid = rng.random(shape) > 0.15
    opts = TIGHT if method == "poisson" else {}
    base = surface.integrate(p, q, S, valid, method=method, **opts)
    flip = surface.integrate(-p[:, ::-1], q[:, ::-1], S, valid[:, ::-1], method=method, **opts)
    np.testing.assert_allclose(flip, base[:, ::-1], atol=1e-10)
    updown = surface.integrate(p[::-1], -q[::-1], S, valid[::-1], method=method, **opts)
    np.testing.assert_allclose(updown, base[::-1], atol=1e-10)
    trans = surface.integrate(-q.T, -p.T, S, valid.T, method=method, **opts)
    np.testing.assert_allclose(trans, base.T, atol=1e-10)


@pytest.mark.parametrize("method", METHODS)
def test_linear_in_the_gradient_and_scaled_by_the_footprint(method):
    rng = np.random.default_rng(4)
    shape = (16, 18)
    p1, q1, p2, q2 = rng.normal(size=(4,) + shape)
    valid = rng.random(shape) > 0.1
    opts = TIGHT if method == "poisson" else {}
    f = lambda p, q, s=S: surface.integrate(p, q, s, valid, method=method, **opts)
    np.testing.assert_allclose(f(2 * p1 - p2, 2 * q1 - q2), 2 * f(p1, q1) - f(p2, q2), atol=1e-10)
    np.testing.assert_allclose(f(p1, q1, 3 * S), 3 * f(p1, q1), atol=1e-10)


# ---------------------------------------------------------------- truth of a catalogue surface

@pytest.fixture(scope="module")
def catalogue_truth():
    # T3 (orange peel): band-limited fbm, wavelengths 0.07–0.12 world units = 7–12 px at S,
    # sampled 4× finer; its footprint means over 48 × 48 pixels are exact for the bilinear
    # interpolant of the samples (surface.footprint_means)
    m = 4
    surf = textures.make_surface("T3", (48 * m, 48 * m), S / m, seed=5)
    return surface.footprint_means(surf.height, m, S)


def test_recovers_footprint_mean_height_of_catalogue_surface(catalogue_truth):
    # Error sources: (1) the method's amplitude factor at the band's short end (7 px, θ = 0.90):
    # FC 1, cubic 1 − g4 = 0.010, trapezoid 1 − g2 = 0.067 (the roll-off above it is e^(−(f/fmax)⁴));
    # (2) the kinks of the bilinear interpolant between samples, whose curvature error is
    # (k s/m)²/8 ≈ 0.6 % of the height at 7 px — allowed 1 %.
    hbar, p, q = catalogue_truth
    hbar = centred(hbar)
    rms = lambda h: np.sqrt(np.mean((h - hbar) ** 2)) / hbar.std()
    theta = 2 * np.pi / 7
    assert 1 - g4(theta) < 0.011 and 1 - g2(theta) < 0.069
    fc = rms(surface.integrate(p, q, S, method="frankot_chellappa"))
    cubic = rms(surface.integrate(p, q, S, periodic=True))
    cubic_np = rms(surface.integrate(p, q, S))
    trap = rms(surface.integrate(p, q, S, periodic=True, stencil="trapezoid"))
    assert fc <= 0.01
    assert cubic <= 0.011 + 0.01 and cubic_np <= 0.011 + 0.01
    assert trap <= 0.069 + 0.01
    assert trap > cubic                # the trapezoid's factor is the further from 1 on every mode


def test_footprint_means_hand_values():
    # h = x² sampled at 0, ½, 1, 3/2, 2 (m = 2 samples per pixel of footprint 1): pixel 0 covers
    # [0, 1]: mean of the piecewise-linear interpolant = trapezoid (0 + 2·¼ + 1)/4 = 3/8;
    # p̄ = (h(1) − h(0))/1 = 1; pixel 1: (1 + 2·9/4 + 4)/4 = 19/8, p̄ = 3
    x = np.arange(5) / 2
    h = np.broadcast_to(x ** 2, (3, 5))
    mean, p, q = surface.footprint_means(h, 2, 1.0, periodic=False)
    np.testing.assert_allclose(mean, [[3 / 8, 19 / 8]])
    np.testing.assert_allclose(p, [[1.0, 3.0]])
    np.testing.assert_allclose(q, 0.0)
    # y = −row: heights growing down the rows have negative q
    mean, p, q = surface.footprint_means(h.T, 2, 1.0, periodic=False)
    np.testing.assert_allclose(q, [[-1.0], [-3.0]])
    # periodic (m = 2, trapezoid weights ¼, ½, ¼ per axis): a unit sample at the centre of
    # pixel (0, 0) adds ¼ to its mean and nothing to its edges; a unit sample at (0, 0) is the
    # corner of all four pixels through the wrap: 1/16 on each mean, and ¼ on the edge means
    # of the edges through it (left of column 0, right of column 1, top of row 0, bottom of row 1)
    hp = np.zeros((4, 4))
    hp[1, 1] = 1.0
    mean, p, q = surface.footprint_means(hp, 2, 0.5)
    np.testing.assert_allclose(mean, [[0.25, 0], [0, 0]])
    np.testing.assert_allclose(p, 0.0, atol=1e-15)
    np.testing.assert_allclose(q, 0.0, atol=1e-15)
    hp = np.zeros((4, 4))
    hp[0, 0] = 1.0
    mean, p, q = surface.footprint_means(hp, 2, 0.5)
    np.testing.assert_allclose(mean, 1 / 16)
    np.testing.assert_allclose(p, [[-0.5, 0.5], [-0.5, 0.5]])
    np.testing.assert_allclose(q, [[0.5, 0.5], [-0.5, -0.5]])


# ---------------------------------------------------------------- components, fill, from_cps

def test_components_hand_values():
    v = np.array([[1, 1, 0, 1],
                  [0, 1, 0, 1],
                  [1, 0, 0, 0]], bool)
    n, lab = surface.components(v)
    assert n == 3
    np.testing.assert_array_equal(lab, [[0, 0, -1, 1], [-1, 0, -1, 1], [2, -1, -1, -1]])
    n, lab = surface.components(v, periodic=True)
    # wrap: (0,3)–(0,0) joins 0 and 1; (2,0)–(0,0) across the rows joins 2
    assert n == 1
    assert surface.components(np.zeros((2, 2), bool))[0] == 0


@pytest.mark.parametrize("method", sorted(surface.FILL_METHODS))
def test_fill_keeps_valid_pixels_and_reproduces_linear(method):
    rr, cc = np.mgrid[0:20, 0:24].astype(float)
    img = np.stack([0.1 + 0.01 * rr, 0.5 - 0.02 * cc, 0.3 + 0.005 * (rr + cc)], axis=-1)
    valid = np.ones((20, 24), bool)
    valid[5:9, 6:10] = False
    valid[12, 3:20] = False
    noisy = img + np.random.default_rng(0).normal(0, 1e-3, img.shape) * valid[..., None]
    noisy[~valid] = np.nan
    out = surface.fill_albedo(noisy, valid, method)
    np.testing.assert_array_equal(out[valid], noisy[valid])
    assert np.all(np.isfinite(out))
    # without noise: exact (both fills reproduce linear functions in holes off the image edge)
    clean = np.where(valid[..., None], img, np.nan)
    np.testing.assert_allclose(surface.fill_invalid(clean, valid, method), img, atol=1e-12)


def test_harmonic_fill_stays_within_the_boundary_values():
    rng = np.random.default_rng(1)
    x = rng.random((30, 30))
    valid = np.ones((30, 30), bool)
    valid[10:20, 10:20] = False
    ring = valid.copy()
    ring[9:21, 9:21] = False
    ring = ~ring & valid          # the valid pixels around the hole
    out = surface.fill_invalid(x, valid, "harmonic")
    assert out[~valid].max() <= x[ring].max() + 1e-12
    assert out[~valid].min() >= x[ring].min() - 1e-12


def quadratic_relief(shape, s=S):
    """A quadratic height field on hand-built pixel centres (x = col·s, y = −row·s), in closed form.

    h = a x² + b xy + c y² + d x + e y.  Its footprint means over the s × s pixel are
    H̄ = h(xc, yc) + (a + c) s²/12 (a constant, which the integrators' mean-0 convention removes),
    p̄ = 2a xc + b yc + d, q̄ = b xc + 2c yc + e (linear: the mean is the centre value).  Both
    Poisson stencils are exact for a quadratic H̄, so the integrated heights must be h up to one
    constant per connected component.
    """
    H, W = shape
    r, c = np.mgrid[0:H, 0:W].astype(float)
    x, y = c * s, -r * s
    a, b, cc, d, e = 3.0, -2.0, 1.5, 0.2, -0.1
    h = a * x * x + b * x * y + cc * y * y + d * x + e * y
    return h, 2 * a * x + b * y + d, b * x + 2 * cc * y + e


def linear_albedo(shape):
    """Albedo linear in row and column per channel: every fill is exact for it in holes off the edge."""
    H, W = shape
    r, c = np.mgrid[0:H, 0:W].astype(float)
    return np.stack([0.2 + 0.004 * r + 0.003 * c, 0.3 - 0.002 * r + 0.005 * c, 0.4 + 0.001 * r - 0.004 * c], -1)


def cps_like(p, q, albedo, valid):
    """A CPS-like result: NaN wherever the mask says CPS failed."""
    return SimpleNamespace(p=np.where(valid, p, np.nan), q=np.where(valid, q, np.nan),
                           albedo=np.where(valid[..., None], albedo, np.nan), valid=valid)


@pytest.mark.parametrize("stencil, fill", [("cubic", "biharmonic"), ("trapezoid", "harmonic")])
def test_from_cps_returns_the_known_heights_and_albedo(stencil, fill):
    # oracle: a quadratic height field given by its closed-form footprint-mean gradient and a linear
    # albedo, with holes by construction: isolated pixels and one 2 × 3 block, all at least 2 pixels
    # from the image edge and apart from each other, so the valid pixels are one component.  Both
    # stencils are exact for quadratic H̄ and both fills are exact for linear data in such holes (the
    # gradient of a quadratic is linear), so every pixel — valid or filled — must get h − mean_valid(h)
    # and the albedo must be the linear field.
    shape = (16, 20)
    h, p, q = quadratic_relief(shape)
    alb = linear_albedo(shape)
    valid = np.ones(shape, bool)
    for r, c in [(3, 4), (3, 14), (12, 9), (11, 16)]:
        valid[r, c] = False
    valid[6:8, 7:10] = False
    rs = surface.from_cps(cps_like(p, q, alb, valid), S, stencil=stencil, fill=fill, rtol=1e-13)
    expect = h - h[valid].mean()
    assert np.ptp(expect) > 0.1                          # a real relief (world units; footprint 0.01)
    np.testing.assert_allclose(rs.height, expect, rtol=0, atol=1e-9 * np.ptp(expect))
    np.testing.assert_allclose(rs.albedo, alb, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(rs.albedo[valid], alb[valid])   # measured pixels untouched
    np.testing.assert_array_equal(rs.valid, valid)
    assert rs.footprint == S and rs.method == "poisson" and rs.shape == shape
    assert rs.n_components == 1                           # by construction of the holes
    assert not (rs.height.flags.writeable or rs.albedo.flags.writeable or rs.valid.flags.writeable)


def test_from_cps_two_components_keep_their_shape():
    # an invalid column splits the valid pixels into two components (known by construction): the
    # data fixes each one's heights up to its own constant, so within each component the heights
    # must be h plus one constant, whatever the bridging across the column decides
    shape = (14, 21)
    h, p, q = quadratic_relief(shape)
    valid = np.ones(shape, bool)
    valid[:, 9] = False
    rs = surface.from_cps(cps_like(p, q, linear_albedo(shape), valid), S, stencil="trapezoid", rtol=1e-13)
    assert rs.n_components == 2
    for part in (np.s_[:, :9], np.s_[:, 10:]):
        d = rs.height[part] - h[part]
        np.testing.assert_allclose(d, d.mean(), rtol=0, atol=1e-9 * np.ptp(h))
    assert np.all(np.isfinite(rs.height))


def test_from_cps_frankot_chellappa_periodic_sine():
    # oracle: the closed-form footprint means of a DFT-harmonic sine (sine_relief): FC returns the
    # footprint-mean height H̄ exactly (test_frankot_chellappa_exact_for_periodic_sine), so from_cps
    # must too; the albedo is passed through where every pixel is valid
    shape = (16, 20)
    kx, ky = harmonic_k(shape, 2, 1)
    _, hbar, p, q = sine_relief(shape, kx, ky)
    valid = np.ones(shape, bool)
    alb = linear_albedo(shape)
    rs = surface.from_cps(cps_like(p, q, alb, valid), S, method="frankot_chellappa", fill="harmonic")
    assert rs.method == "frankot_chellappa" and rs.n_components == 1
    np.testing.assert_allclose(rs.height, centred(hbar), rtol=0, atol=1e-14)
    np.testing.assert_array_equal(rs.albedo, alb)


# ---------------------------------------------------------------- validation

def test_input_validation():
    p = q = np.zeros((6, 7))
    with pytest.raises(ValueError, match=r"method: expected one of \['frankot_chellappa', 'poisson'\]"):
        surface.integrate(p, q, S, method="fourier")
    for bad in (0.0, -1.0, np.nan, np.inf, "a", None):
        with pytest.raises(ValueError, match="footprint"):
            surface.integrate(p, q, bad)
    with pytest.raises(ValueError, match="p, q: expected two arrays of one shape"):
        surface.integrate(p, np.zeros((6, 8)), S)
    with pytest.raises(ValueError, match="p: expected shape"):
        surface.integrate(np.zeros(7), np.zeros(7), S)
    with pytest.raises(ValueError, match="p, q: expected two arrays"):
        surface.integrate(np.zeros((6, 7, 3)), np.zeros((6, 7, 3)), S)
    with pytest.raises(ValueError, match=r"valid: expected shape \(6, 7\)"):
        surface.integrate(p, q, S, np.ones((7, 6), bool))
    with pytest.raises(ValueError, match="valid: expected a boolean mask"):
        surface.integrate(p, q, S, np.ones((6, 7)))
    pn = p.copy()
    pn[2, 3] = np.nan
    with pytest.raises(ValueError, match=r"p, q: not finite at valid pixel \(2, 3\)"):
        surface.integrate(pn, q, S, np.ones((6, 7), bool))
    with pytest.raises(ValueError, match="valid: no valid pixel"):
        surface.integrate(p, q, S, np.zeros((6, 7), bool))
    with pytest.raises(ValueError, match="valid: no valid pixel"):
        surface.integrate(np.full((6, 7), np.nan), q, S)
    with pytest.raises(ValueError, match=r"options: unknown \['periodic'\] for method 'frankot_chellappa'"):
        surface.integrate(p, q, S, method="frankot_chellappa", periodic=True)
    with pytest.raises(ValueError, match="stencil: expected one of"):
        surface.integrate(p, q, S, stencil="simpson")
    with pytest.raises(ValueError, match="fill: expected one of"):
        surface.integrate(p, q, S, fill="zero")
    with pytest.raises(ValueError, match="periodic: expected True or False"):
        surface.integrate(p, q, S, periodic="yes")
    with pytest.raises(ValueError, match="rtol"):
        surface.integrate(p, q, S, rtol=0)
    with pytest.raises(ValueError, match="periodic: needs H, W >= 3"):
        surface.integrate(np.zeros((2, 5)), np.zeros((2, 5)), S, periodic=True)
    with pytest.raises(ValueError, match="method: expected one of"):
        surface.fill_invalid(np.zeros((4, 4)), method="nearest")
    with pytest.raises(ValueError, match=r"albedo: expected shape \(H, W, 3\)"):
        surface.fill_albedo(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="image: not finite at valid pixel"):
        surface.fill_albedo(np.full((4, 4, 3), np.nan), np.ones((4, 4), bool))
    with pytest.raises(ValueError, match="result: has no attribute 'albedo'"):
        surface.from_cps(SimpleNamespace(p=p, q=q, valid=np.ones((6, 7), bool)), S)
    with pytest.raises(ValueError, match="valid: expected a 2-D boolean mask"):
        surface.components(np.ones((3, 3)))
    with pytest.raises(ValueError, match="oversampling"):
        surface.footprint_means(np.zeros((4, 4)), 0, S)
    with pytest.raises(ValueError, match="not a multiple of oversampling"):
        surface.footprint_means(np.zeros((5, 4)), 2, S)


def test_docstring_examples():
    assert doctest.testmod(surface, raise_on_error=False).failed == 0
