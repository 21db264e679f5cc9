"""The light's axis and sense from one image (pbrtex.tilt).

Oracles independent of the code: images synthesised here with numpy (periodic random height
fields, their slopes by FFT, the Lambertian closed form ``max(0, n·L)``), never with pbrtex's
relighting or prediction; the closed-form anisotropy 1/2 of first-order shading; exact
symmetries (a 180° turn of the image, I_τ[−h] = I_{τ+π}[h]); sampling bounds.

Axis bound.  A field with Gaussian spectrum exp(−|k|²ℓ²/2), ℓ = 3 px, has gradient correlation
area about 2πℓ² ≈ 57 px², so a 128² image holds N_eff ≈ 290 independent gradients.  With the
tensor's anisotropy b = a/2, the off-axis component Jxy has standard deviation
sqrt((a + b)(a − b)/N_eff) ≈ 0.051 a, so 2τ has ≈ 0.051 a / b = 0.10 rad and τ ≈ 0.05 rad ≈ 3°.
Per image we allow 12° (4σ), for the mean absolute error over 4 seeds 6°.
"""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import tilt
from pbrtex.registry import TILT_ESTIMATORS, RegistryError, TiltEstimator, register_tilt

N = 128
ELL = 3.0


def _k(n: int) -> tuple[np.ndarray, np.ndarray]:
    k = np.fft.fftfreq(n) * 2 * np.pi
    return np.meshgrid(k, k)  # (k_col, k_row)


def field(seed: int, ell: float = ELL, n: int = N) -> np.ndarray:
    """Periodic isotropic Gaussian height field, unit standard deviation."""
    kc, kr = _k(n)
    noise = np.random.default_rng(seed).standard_normal((n, n))
    h = np.fft.ifft2(np.fft.fft2(noise) * np.exp(-0.5 * (kc ** 2 + kr ** 2) * ell ** 2)).real
    return h / h.std()


def lambert(p: np.ndarray, q: np.ndarray, tau: float, elev: float = np.radians(45.0), albedo=1.0) -> np.ndarray:
    """Lambertian closed form ``ρ max(0, n·L)``, n = (−p, −q, 1)/sqrt(1 + p² + q²)."""
    L = (np.cos(elev) * np.cos(tau), np.cos(elev) * np.sin(tau), np.sin(elev))
    return albedo * np.maximum(0.0, (-p * L[0] - q * L[1] + L[2]) / np.sqrt(1 + p * p + q * q))


def shade(h: np.ndarray, tau: float, elev: float = np.radians(45.0), albedo=1.0, periodic: bool = True
          ) -> np.ndarray:
    """Shade a height map: x = +col, y = −row, p = ∂h/∂x, q = ∂h/∂y (spectral slopes for a
    periodic map, central differences otherwise)."""
    if periodic:
        kc, kr = _k(h.shape[0])
        H = np.fft.fft2(h)
        p, q = np.fft.ifft2(1j * kc * H).real, -np.fft.ifft2(1j * kr * H).real
    else:
        d_row, d_col = np.gradient(h)
        p, q = d_col, -d_row
    return lambert(p, q, tau, elev, albedo)


def sawtooth(tau: float, seed: int, asym: float = 0.8, slope: float = 0.4) -> np.ndarray:
    """Ridges perpendicular to ``tau`` with random periods (6–12 px): along u = (cos τ, sin τ)
    the height rises gently over ``asym`` of each period and drops steeply over the rest (not
    periodic on the grid: shade it with ``periodic=False``)."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:N, 0:N].astype(float)
    u = c * np.cos(tau) - r * np.sin(tau)
    lo, hi = u.min() - 12, u.max() + 12
    edges = lo + np.concatenate([[0.0], np.cumsum(rng.uniform(6, 12, int((hi - lo) / 6) + 2))])
    i = np.searchsorted(edges, u, side="right") - 1
    period = edges[i + 1] - edges[i]
    f = (u - edges[i]) / period
    h = np.where(f < asym, f / asym, (1 - f) / (1 - asym)) * asym * period * slope
    return h + 0.05 * field(seed + 1000)


def bumps(seed: int, count: int = 100, radius: float = 3.0, height: float = 3.0) -> np.ndarray:
    """Sparse Gaussian bumps on a flat (periodic): a polar relief (h and −h differ)."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:N, 0:N].astype(float)
    h = np.zeros((N, N))
    for y0, x0 in rng.uniform(0, N, (count, 2)):
        dy = (r - y0 + N / 2) % N - N / 2
        dx = (c - x0 + N / 2) % N - N / 2
        h += height * np.exp(-(dx * dx + dy * dy) / (2 * radius ** 2))
    return h


TAUS_DEG = (0.0, 30.0, 75.0, 120.0, 160.0, 200.0, 290.0)


# ----------------------------------------------------------------------------------- axis

@pytest.mark.parametrize("tau_deg", TAUS_DEG)
@pytest.mark.parametrize("normalisation", sorted(tilt.NORMALISATIONS))
def test_axis_of_isotropic_relief_within_sampling_bound(tau_deg, normalisation):
    tau = np.radians(tau_deg)
    errs = [np.degrees(tilt.axis_error(tilt.derivative_energy_axis(shade(0.3 * field(s), tau),
                                                                   normalisation=normalisation).tilt, tau))
            for s in range(4)]
    assert max(errs) < 12.0, errs
    assert np.mean(errs) < 6.0, errs


@pytest.mark.parametrize("tau_deg", (30.0, 120.0, 250.0))
def test_lattice_contrast_axis_within_bound(tau_deg):
    tau = np.radians(tau_deg)
    errs = [np.degrees(tilt.axis_error(tilt.lattice_contrast_axis(shade(0.3 * field(s), tau)).tilt, tau))
            for s in range(4)]
    assert max(errs) < 12.0 and np.mean(errs) < 6.0, errs


def test_plain_anisotropy_is_one_half_at_first_order():
    # Small slopes: I ≈ (sin ε − cos ε ∂h/∂u)/..., E[(∂I/∂θ)²] ∝ 1/4 + 1/8 cos 2(θ − τ), b/a = 1/2.
    # Per image sd ≈ sqrt(1.25/N_eff) ≈ 0.066; the mean of 12 images ≈ 0.019: allow 0.06.
    an = [tilt.derivative_energy_axis(shade(0.05 * field(s), np.radians(t))).anisotropy
          for s in range(4) for t in (10.0, 100.0, 215.0)]
    assert abs(np.mean(an) - 0.5) < 0.06, an
    assert all(0.25 < a < 0.75 for a in an), an


def test_estimate_is_in_range_and_identifiable_for_isotropic_relief():
    e = tilt.derivative_energy_axis(shade(0.3 * field(3), np.radians(250.0)))
    assert 0 <= e.tilt < np.pi
    assert e.identifiable and 0 < e.stderr < np.radians(10.0)
    assert e.n == (N - 1) ** 2


def test_turning_the_image_by_180_degrees_gives_the_same_axis_exactly():
    I = shade(0.3 * field(5), np.radians(40.0))
    valid = np.random.default_rng(0).uniform(size=I.shape) > 0.1
    for fn in (tilt.derivative_energy_axis, tilt.lattice_contrast_axis):
        a = fn(I, valid, normalisation="linear")
        b = fn(np.rot90(I, 2), np.rot90(valid, 2), normalisation="linear")
        assert b.tilt == pytest.approx(a.tilt, abs=1e-9)
        assert b.anisotropy == pytest.approx(a.anisotropy, rel=1e-9)


def test_surface_turned_by_180_degrees_gives_the_same_axis():
    for s in range(4):
        tau = np.radians(35.0 + 40 * s)
        h = 0.3 * field(s)
        a = tilt.derivative_energy_axis(shade(h, tau)).tilt
        b = tilt.derivative_energy_axis(shade(np.rot90(h, 2), tau)).tilt
        assert np.degrees(tilt.axis_error(a, tau)) < 12 and np.degrees(tilt.axis_error(b, tau)) < 12
        assert np.degrees(tilt.axis_error(a, b)) < 16  # two estimates, each within 4σ ≈ 12°


def test_ridges_give_their_own_direction_and_are_not_identifiable():
    # h depends on the column only: every gradient is along x, the plain tensor has Jyy = Jxy = 0
    # exactly, so anisotropy 1 and axis 0 whatever the light's tilt (60° here).
    prof = field(7)[0] * 1.0
    h = np.broadcast_to(prof, (N, N)).copy()
    for tau_deg in (60.0, 150.0):
        e = tilt.derivative_energy_axis(shade(h, np.radians(tau_deg)))
        assert e.anisotropy == pytest.approx(1.0, abs=1e-12)
        assert tilt.axis_error(e.tilt, 0.0) < 1e-9
        assert not e.identifiable


def test_oblique_ridges_not_identifiable():
    r, c = np.mgrid[0:N, 0:N].astype(float)
    phi = np.radians(35.0)
    k = 2 * np.pi / 12.0
    slope = 0.5 * k * np.cos(k * (c * np.cos(phi) - r * np.sin(phi)))  # h = 0.5 sin(k u): exact slopes
    e = tilt.derivative_energy_axis(lambert(slope * np.cos(phi), slope * np.sin(phi), np.radians(100.0)))
    assert e.anisotropy > 0.9 and not e.identifiable
    assert np.degrees(tilt.axis_error(e.tilt, phi)) < 3.0


def test_clipping_resists_sparse_albedo_speckles():
    # 3 % of the pixels at a quarter of the albedo, on a smooth multiplicative blotch pattern.
    errs = []
    for s in range(6):
        tau = np.radians(20.0 + 50 * s)
        speck = np.where(np.random.default_rng(s + 99).uniform(size=(N, N)) < 0.03, 0.25, 1.0)
        albedo = speck * np.exp(0.3 * field(s + 7, ell=20.0))
        errs.append(np.degrees(tilt.axis_error(tilt.derivative_energy_axis(shade(0.3 * field(s), tau,
                                                                                 albedo=albedo)).tilt, tau)))
    assert max(errs) < 12.0 and np.mean(errs) < 6.0, errs


@pytest.mark.parametrize("opts", [dict(), dict(normalisation="log"), dict(normalisation="linear", clip=None),
                                  dict(sigma=1.0), dict(normalisation="local_mean", window=4.0)])
def test_invalid_pixels_do_not_matter(opts):
    rng = np.random.default_rng(1)
    I = shade(0.3 * field(2), np.radians(70.0))
    valid = rng.uniform(size=I.shape) > 0.15
    valid[10:40, 60:90] = False
    other = I.copy()
    other[~valid] = rng.choice([np.nan, np.inf, 1e6, -3.0, 0.0], size=int((~valid).sum()))
    for fn in (tilt.derivative_energy_axis, tilt.lattice_contrast_axis):
        a = fn(I, valid, **{k: v for k, v in opts.items() if fn is tilt.derivative_energy_axis or k != "clip"})
        b = fn(other, valid, **{k: v for k, v in opts.items() if fn is tilt.derivative_energy_axis or k != "clip"})
        assert a == b
    # NaN pixels alone mark themselves invalid.
    nan = I.copy()
    nan[~valid] = np.nan
    assert tilt.derivative_energy_axis(nan) == tilt.derivative_energy_axis(I, valid)


def test_rgb_and_grey_agree_for_grey_light():
    I = shade(0.3 * field(4), np.radians(10.0))
    rgb = I[..., None] * np.array([0.5, 0.5, 0.5])
    a, b = tilt.derivative_energy_axis(I), tilt.derivative_energy_axis(rgb)
    assert b.tilt == pytest.approx(a.tilt, abs=1e-9)  # scale-free: local mean, clip × median


def test_axis_error_on_the_axis_circle():
    assert tilt.axis_error(np.radians(179.0), np.radians(1.0)) == pytest.approx(np.radians(2.0))
    assert tilt.axis_error(np.radians(10.0), np.radians(190.0)) == pytest.approx(0.0, abs=1e-12)
    assert tilt.axis_error(0.0, np.radians(90.0)) == pytest.approx(np.pi / 2)


@pytest.mark.parametrize("kwargs, culprit", [
    (dict(normalisation="gamma"), "normalisation"), (dict(clip=-1.0), "clip"), (dict(sigma=-1.0), "sigma"),
    (dict(window=0.0), "window"), (dict(blocks=1), "blocks"), (dict(max_anisotropy=1.5), "max_anisotropy"),
    (dict(grey="purple"), "grey"), (dict(max_stderr=0.0), "max_stderr")])
def test_axis_bad_options_raise(kwargs, culprit):
    with pytest.raises(ValueError, match=culprit):
        tilt.derivative_energy_axis(shade(0.3 * field(0), 0.3)[..., None] * np.ones(3), **kwargs)


def test_axis_bad_inputs_raise():
    I = shade(0.3 * field(0), 0.3)
    with pytest.raises(ValueError, match="image"):
        tilt.derivative_energy_axis(np.zeros((4, 4, 2)))
    with pytest.raises(ValueError, match="valid"):
        tilt.derivative_energy_axis(I, np.ones((3, 3), bool))
    with pytest.raises(ValueError, match="min_samples"):
        tilt.derivative_energy_axis(np.full((20, 20), np.nan))
    with pytest.raises(ValueError, match="distance"):
        tilt.lattice_contrast_axis(I, distance=0)


# ---------------------------------------------------------------------------------- sense

def _sense_cases(relief, seeds, periodic=True):
    """(truth, estimate) for the test image of an independent sample lit at τ (+1) or τ + π (−1),
    the predictions the closed form of another sample under τ and τ + π."""
    out = []
    for s in seeds:
        tau = np.radians(17.0 + 37.0 * s)
        h, h_test = relief(tau, s), relief(tau, s + 500)
        p_tau, p_opp = shade(h, tau, periodic=periodic), shade(h, tau + np.pi, periodic=periodic)
        for truth in (+1, -1):
            test = shade(h_test, tau if truth > 0 else tau + np.pi, periodic=periodic)
            out.append((truth, tilt.skew_sense(test, p_tau, p_opp, tilt=tau)))
    return out


def test_symmetric_relief_is_not_identifiable():
    # A Gaussian field is unchanged in distribution by h → −h, and I_τ[−h] = I_{τ+π}[h] exactly:
    # the two predictions differ by sampling noise only.  alpha = 0.01 per decision; over 20
    # decisions P(≥ 3 decided) < 0.002 (binomial), allowing a jackknife twice as liberal.
    cases = _sense_cases(lambda tau, s: 0.3 * field(s), range(10))
    decided = sum(e.sense != 0 for _, e in cases)
    assert decided <= 2, [tuple(e) for _, e in cases]


def test_h_to_minus_h_swaps_the_predictions_exactly():
    h, tau = 0.3 * field(3), np.radians(50.0)
    np.testing.assert_allclose(shade(-h, tau), shade(h, tau + np.pi), atol=1e-12)  # the oracle's symmetry
    same = shade(h, tau)
    e = tilt.skew_sense(same, same, same, tilt=tau)
    assert e.sense == 0 and e.separation == 0.0


@pytest.mark.parametrize("name, relief, periodic", [
    ("sawtooth", lambda tau, s: sawtooth(tau, s), False),
    ("bumps", lambda tau, s: bumps(s), True),
    ("pits", lambda tau, s: -bumps(s), True),
    ("chi-square", lambda tau, s: 0.15 * field(s) ** 2, True),
])
def test_skewed_or_polar_relief_gives_the_right_sense(name, relief, periodic):
    cases = _sense_cases(relief, range(6), periodic)
    decided = [(t, e) for t, e in cases if e.sense != 0]
    right = sum(e.sense == t for t, e in decided)
    assert len(decided) >= 0.75 * len(cases), [tuple(e) for _, e in cases]
    assert right == len(decided), [(t, tuple(e)) for t, e in cases]


def test_sense_margin_is_plus_minus_one_at_the_predictions():
    tau = np.radians(33.0)
    h = bumps(4)
    p_tau, p_opp = shade(h, tau), shade(h, tau + np.pi)
    a = tilt.skew_sense(p_tau, p_tau, p_opp, tilt=tau)
    b = tilt.skew_sense(p_opp, p_tau, p_opp, tilt=tau)
    assert a.margin == pytest.approx(1.0) and b.margin == pytest.approx(-1.0)
    assert (a.sense, b.sense) == (1, -1)
    # Swapping the predictions (and the tilt by π) swaps the sense.
    c = tilt.skew_sense(p_tau, p_opp, p_tau, tilt=tau + np.pi)
    assert c.sense == -1 and c.separation == pytest.approx(a.separation, rel=1e-9)


def test_sense_statistics_derivative_skewness_is_odd_under_a_180_degree_turn():
    I = shade(bumps(2), np.radians(20.0))
    s = tilt.sense_statistics(I, np.radians(20.0))
    r = tilt.sense_statistics(np.rot90(I, 2), np.radians(20.0))
    assert r[0] == pytest.approx(s[0], rel=1e-9)
    assert r[1] == pytest.approx(-s[1], rel=1e-9)
    assert abs(s[1]) > 0.3


def test_sense_invalid_pixels_do_not_matter():
    rng = np.random.default_rng(3)
    tau = np.radians(80.0)
    h = bumps(1)
    test, p_tau, p_opp = shade(bumps(9), tau + np.pi), shade(h, tau), shade(h, tau + np.pi)
    valid = rng.uniform(size=test.shape) > 0.1
    vp = rng.uniform(size=test.shape) > 0.1
    ref = tilt.skew_sense(test, p_tau, p_opp, valid, tilt=tau, valid_predicted=vp)
    t2, a2, b2 = test.copy(), p_tau.copy(), p_opp.copy()
    t2[~valid] = 7.0
    a2[~vp] = -1.0
    b2[~vp] = np.nan
    assert tilt.skew_sense(t2, a2, b2, valid, tilt=tau, valid_predicted=vp) == ref
    assert ref.sense == -1


def test_sense_bad_inputs_raise():
    I = shade(bumps(0), 0.2)
    with pytest.raises(ValueError, match="predicted_tau_plus_180"):
        tilt.skew_sense(I, I, I[:-1], tilt=0.2)
    with pytest.raises(ValueError, match="tilt"):
        tilt.skew_sense(I, I, I, tilt=float("nan"))
    with pytest.raises(ValueError, match="alpha"):
        tilt.skew_sense(I, I, I, tilt=0.2, alpha=1.0)
    with pytest.raises(ValueError, match="valid_predicted"):
        tilt.skew_sense(I, I, I, tilt=0.2, valid_predicted=np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="test_image"):
        tilt.skew_sense(np.full_like(I, np.nan), I, I, tilt=0.2)


# ------------------------------------------------------------------------------- registry

def test_builtins_are_registered_with_their_kinds():
    kinds = {name: TILT_ESTIMATORS.get(name).kind for name in TILT_ESTIMATORS.names()}
    assert kinds["derivative_energy_axis"] == "axis" and kinds["lattice_contrast_axis"] == "axis"
    assert kinds["skew_sense"] == "sense"
    assert TILT_ESTIMATORS.get("derivative_energy_axis").fn is tilt.derivative_energy_axis
    assert all(TILT_ESTIMATORS.get(n).description for n in kinds)


def test_register_tilt_like_a_plugin():
    def half_axis(image, valid=None, **options):
        return tilt.derivative_energy_axis(image, valid, clip=0.5, **options)

    try:
        entry = register_tilt("half_clip_axis", "axis", half_axis, description="clip at half the median")
        assert isinstance(entry, TiltEstimator) and TILT_ESTIMATORS.get("half_clip_axis") is entry
        with pytest.raises(RegistryError, match="already registered"):
            register_tilt("half_clip_axis", "axis", tilt.derivative_energy_axis)
    finally:
        TILT_ESTIMATORS.unregister("half_clip_axis")
    with pytest.raises(ValueError, match="kind"):
        register_tilt("bad_kind", "angle", half_axis)
    with pytest.raises(ValueError, match="unknown tilt estimator"):
        TILT_ESTIMATORS.get("no_such_estimator")
