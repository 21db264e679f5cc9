"""Direct prediction against a Mitsuba far render (on shadow-free surfaces the
direct prediction must match the far render to within Monte Carlo noise).

Orthographic camera, integer ratio k = 2: a far pixel's footprint is exactly 2 × 2
near footprints and both cameras see the surface along the same direction, so the
far radiance is the mean of the near radiances and ``predict.direct`` of the near
CPS is exact up to noise (docs/DESIGN.md §2).  Every image is rendered twice with
independent seeds; the statistics are those of ``experiments/prediction_vs_render.py``:

* per far pixel, ``a = |Luv P₁ − Luv F₁|²`` (what the image error averages) and the
  noise-floor estimate ``b = |Luv F₁ − Luv F₂|²/2 + |Luv P₁ − Luv P₂|²/2``: without
  a systematic error ``E[a − b] = 0``;
* ``c = (Luv P₁ − Luv F₁)·(Luv P₂ − Luv F₂)``: its expectation is the squared bias
  alone.

Both means must be within 4 standard errors of 0; the same statistics must detect
a one-pixel misregistration (the test has power).  Non-integer ratios are not
exact (the area weights treat a partly covered near pixel as uniform): see the
experiment for their size.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import smooth_tile
from pbrtex import cps, metrics, predict
from pbrtex import render as R
from pbrtex.conventions import light_vector

pytestmark = pytest.mark.render

ELEV = np.radians(55.0)
N = 24           # image size at both distances
F = 0.01         # near footprint
K = 2            # ratio
SPP = 16
OFF = (N - N // K) // 2   # the near view sits centred in the far view (common axis)


@pytest.fixture(scope="module")
def renders(variant):
    """Every image twice (independent seeds), under each Mitsuba variant (tests/conftest.py)."""
    tile = smooth_tile()
    settings = R.RenderSettings(spp=SPP)
    near = R.load_scene(tile, R.View((N, N), F, "orthographic", 1.0), settings, margin=0.05, variant=variant)
    far = R.load_scene(tile, R.View((N, N), K * F, "orthographic", 2.0), settings, margin=0.05, variant=variant)
    assert near.variant == far.variant == variant
    S = light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), ELEV)
    tests = light_vector(np.radians([30.0, 210.0]), ELEV)
    out = {"S": S, "tests": tests, "ph": [], "far": []}
    for rep in (0, 1):
        imgs = []
        for kk, L in enumerate(S):
            near.set_light(L)
            imgs.append(near.render(seed=100 * rep + kk).astype(np.float64))
        out["ph"].append(np.stack(imgs))
        fimgs = []
        for kk, L in enumerate(tests):
            far.set_light(L)
            fimgs.append(far.render(seed=1000 + 100 * rep + kk).astype(np.float64))
        out["far"].append(fimgs)
    return out


def _stats(pred, far):
    """Per-pixel a − b and c (module docstring) pooled over the test lights."""
    diff, cross = [], []
    for (p1, p2), (f1, f2) in zip(pred, far):
        lp1, lp2, lf1, lf2 = (metrics.luv_image(x) for x in (p1, p2, f1, f2))
        ok = np.all([np.isfinite(v).all(-1) for v in (lp1, lp2, lf1, lf2)], axis=0)
        d1, d2 = (lp1 - lf1)[ok], (lp2 - lf2)[ok]
        a = np.sum(d1 ** 2, -1)
        b = np.sum((lf1 - lf2)[ok] ** 2, -1) / 2 + np.sum((lp1 - lp2)[ok] ** 2, -1) / 2
        diff.append(a - b)
        cross.append(np.sum(d1 * d2, -1))
    diff, cross = np.concatenate(diff), np.concatenate(cross)
    se = lambda v: v.std() / np.sqrt(v.size)  # noqa: E731
    return diff.mean(), se(diff), cross.mean(), se(cross), diff.size


def test_direct_prediction_matches_far_render_within_mc_noise(renders):
    r = renders
    res = [cps.solve(r["ph"][rep], r["S"]) for rep in (0, 1)]
    assert all(x.valid.all() for x in res)
    crop = (slice(OFF, OFF + N // K), slice(OFF, OFF + N // K))
    pred = [tuple(predict.direct(res[rep], L, K) for rep in (0, 1)) for L in r["tests"]]
    far = [tuple(r["far"][rep][i][crop] for rep in (0, 1)) for i in range(len(r["tests"]))]
    assert pred[0][0].shape == (N // K, N // K, 3)

    mse = np.mean([metrics.image_error(p[0], f[0]).mse for p, f in zip(pred, far)])
    floor = np.mean([metrics.image_error(f[0], f[1]).mse / 2 + metrics.image_error(p[0], p[1]).mse / 2
                     for p, f in zip(pred, far)])
    assert floor > 0  # independent renders differ: there is a noise floor to compare with
    excess, se_excess, sys_, se_sys, n = _stats(pred, far)
    assert n == len(r["tests"]) * (N // K) ** 2
    assert excess == pytest.approx(mse - floor, abs=1e-9 + 1e-9 * mse)
    # the image error equals the Monte Carlo noise floor within 4 standard errors
    assert abs(excess) < 4 * se_excess, (mse, floor, excess, se_excess)
    # and the systematic part (the squared bias) is zero within 4 standard errors
    assert abs(sys_) < 4 * se_sys, (sys_, se_sys)

    # power: the same statistics flag a prediction misregistered by one far pixel
    shifted = [(np.roll(a, 1, axis=1), np.roll(b, 1, axis=1)) for a, b in pred]
    ex2, se2, sys2, sse2, _ = _stats(shifted, far)
    assert ex2 > 10 * se2 and sys2 > 10 * sse2
