import numpy as np
import pytest
from scipy import ndimage

from pbrtex import conventions as cv
from pbrtex import cps, predict
from pbrtex import register as rg


def field(shape, seed, sigma=2.0):
    rng = np.random.default_rng(seed)
    return ndimage.gaussian_filter(rng.normal(size=shape), sigma, mode="wrap") * 3


@pytest.mark.parametrize("shift", [(0, 0), (7, 13), (20, 0), (0, 29), (11, 3)])
def test_known_shift_template_inside(shift):
    pb, qb = field((50, 70), 1), field((50, 70), 2)
    dr, dc = shift
    pa, qa = pb[dr:dr + 30, dc:dc + 40], qb[dr:dr + 30, dc:dc + 40]
    got = rg.find_shift(pa, qa, pb, qb)
    assert got[:2] == shift and got[2] == pytest.approx(1.0)


def test_known_shift_with_masks_and_noise():
    rng = np.random.default_rng(3)
    pb, qb = field((60, 60), 4), field((60, 60), 5)
    dr, dc = 9, 17
    pa = pb[dr:dr + 32, dc:dc + 28] + rng.normal(0, 0.1, (32, 28))
    qa = qb[dr:dr + 32, dc:dc + 28] + rng.normal(0, 0.1, (32, 28))
    va = rng.random(pa.shape) > 0.3
    vb = rng.random(pb.shape) > 0.2
    pa = np.where(va, pa, 1e3)        # garbage in masked pixels must not matter
    qb = np.where(vb, qb, np.nan)     # nor NaN
    drow, dcol, score = rg.find_shift(pa, qa, pb, qb, valid_a=va, valid_b=vb)
    assert (drow, dcol) == (dr, dc)
    assert 0.5 < score < 1.0
    np.testing.assert_allclose(rg.crop(pb, (drow, dcol), pa.shape)[va], pb[dr:dr + 32, dc:dc + 28][va])


def test_sign_convention_and_partial_overlap():
    # equal sizes: a[r, c] = b[r - 3, c + 4]  ->  b[r + drow, c + dcol] = a[r, c] with (-3, 4)
    big_p, big_q = field((60, 60), 6), field((60, 60), 7)
    pb, qb = big_p[10:50, 10:50], big_q[10:50, 10:50]
    pa, qa = big_p[7:47, 14:54], big_q[7:47, 14:54]
    drow, dcol, _ = rg.find_shift(pa, qa, pb, qb)
    assert (drow, dcol) == (-3, 4)
    cut = rg.crop(pb, (drow, dcol), pa.shape)
    ok = np.isfinite(cut)
    np.testing.assert_allclose(cut[ok], pa[ok])
    assert not ok[:3].any() and ok[3:, :36].all() and not ok[:, 36:].any()


def test_p_and_q_must_agree():
    # p varies only along columns (fixes dcol, says nothing about drow), q only along rows:
    # only the common shift maximising both correlations recovers (drow, dcol)
    rng = np.random.default_rng(8)
    fc = ndimage.gaussian_filter1d(rng.normal(size=60), 2.0)
    fr = ndimage.gaussian_filter1d(rng.normal(size=50), 2.0)
    pb = np.broadcast_to(fc[None, :], (50, 60)).copy()
    qb = np.broadcast_to(fr[:, None], (50, 60)).copy()
    pa, qa = pb[12:32, 21:46], qb[12:32, 21:46]
    drow, dcol, score = rg.find_shift(pa, qa, pb, qb)
    assert (drow, dcol) == (12, 21) and score == pytest.approx(1.0)
    ncc_p = rg.masked_ncc(pa, pb)[0]
    assert np.sum(ncc_p > 1 - 1e-9) > 1          # p alone is ambiguous


def test_masked_ncc_matches_brute_force():
    rng = np.random.default_rng(11)
    a, b = rng.normal(size=(6, 7)), rng.normal(size=(9, 8))
    ma, mb = rng.random(a.shape) > 0.3, rng.random(b.shape) > 0.3
    ncc, n, drow, dcol = rg.masked_ncc(a, b, ma, mb)
    assert ncc.shape == (6 + 9 - 1, 7 + 8 - 1)
    for sr, sc in [(0, 0), (2, 1), (-3, 4), (5, -2)]:
        xs, ys = [], []
        for r in range(6):
            for c in range(7):
                rb, cb = r + sr, c + sc
                if 0 <= rb < 9 and 0 <= cb < 8 and ma[r, c] and mb[rb, cb]:
                    xs.append(a[r, c]); ys.append(b[rb, cb])
        i, j = list(drow).index(sr), list(dcol).index(sc)
        assert n[i, j] == len(xs)
        assert ncc[i, j] == pytest.approx(np.corrcoef(xs, ys)[0, 1], abs=1e-9)


def test_max_shift_and_subpixel():
    pb, qb = field((50, 50), 12), field((50, 50), 13)
    pa, qa = pb[10:40, 12:42], qb[10:40, 12:42]
    assert rg.find_shift(pa, qa, pb, qb, max_shift=(10, 12))[:2] == (10, 12)
    assert rg.find_shift(pa, qa, pb, qb, max_shift=5)[:2] != (10, 12)
    # fractional shift of a band-limited periodic field (Fourier shift)
    F = np.fft.fft2(pb)
    fy, fx = np.meshgrid(np.fft.fftfreq(50), np.fft.fftfreq(50), indexing="ij")
    sh = lambda f, dr, dc: np.real(np.fft.ifft2(np.fft.fft2(f) * np.exp(2j * np.pi * (fy * dr + fx * dc))))
    pa2 = sh(pb, 3.3, -2.6)[5:40, 5:40]
    qa2 = sh(qb, 3.3, -2.6)[5:40, 5:40]
    drow, dcol, _ = rg.find_shift(pa2, qa2, pb, qb, subpixel=True)
    assert abs(drow - 8.3) < 0.25 and abs(dcol - 2.4) < 0.25


def test_register_prediction_end_to_end():
    # near capture of a big smooth surface; prediction from a sub-window; far capture of all
    rng = np.random.default_rng(0)
    big = (96, 96)
    p, q = field(big, 20, 3.0) * 0.1, field(big, 21, 3.0) * 0.1
    n = cv.normal_from_gradient(p, q)
    albedo = np.broadcast_to([0.5, 0.4, 0.3], big + (3,))
    lights = cv.light_vector(np.radians([0.0, 90.0, 180.0, 270.0]), np.radians(55.0))
    imgs = np.stack([albedo * np.maximum(0, n @ L)[..., None] for L in lights])
    far_imgs = imgs.reshape(4, 48, 2, 48, 2, 3).mean(axis=(2, 4))     # ratio 2: a far pixel is a 2 x 2 mean
    far = cps.solve(far_imgs + rng.normal(0, 0.002, far_imgs.shape), lights)
    near = cps.solve(imgs[:, 10:70, 16:76], lights)
    pred = predict.surface(near, 2)
    drow, dcol, score = rg.register_prediction(pred, far)
    assert (drow, dcol) == (5, 8) and score > 0.9
    assert rg.register_prediction((pred.p, pred.q), (far.p, far.q, far.valid))[:2] == (5, 8)


def test_crop_and_bad_input():
    b = np.arange(20.0).reshape(4, 5)
    np.testing.assert_array_equal(rg.crop(b, (1, 2), (2, 2)), [[7, 8], [12, 13]])
    c = rg.crop(b, (-1, 4), (2, 2))
    assert np.isnan(c[0]).all() and c[1, 0] == 4 and np.isnan(c[1, 1])
    m = rg.crop(np.ones((4, 5), bool), (3, 0), (2, 2))
    assert m.dtype == bool and m[0].all() and not m[1].any()
    assert rg.crop(np.ones((4, 5, 3)), (0, 0), (2, 2)).shape == (2, 2, 3)
    with pytest.raises(ValueError, match="shift"):
        rg.crop(b, (0.5, 0), (2, 2))
    with pytest.raises(ValueError, match="image"):
        rg.crop(np.ones(3), (0, 0), (2, 2))
    a = np.ones((3, 3))
    with pytest.raises(ValueError, match="q_a"):
        rg.find_shift(a, np.ones((2, 3)), b, b)
    with pytest.raises(ValueError, match="p_b"):
        rg.find_shift(a, a, np.ones(5), np.ones(5))
    with pytest.raises(ValueError, match="valid_a"):
        rg.find_shift(a, a, b, b, valid_a=np.ones((2, 2), bool))
    with pytest.raises(ValueError, match="valid_a/valid_b"):
        rg.find_shift(a, a, b, b, valid_a=np.zeros((3, 3), bool))
    with pytest.raises(ValueError, match="min_overlap"):
        rg.find_shift(a, a, b, b, min_overlap=0)
    with pytest.raises(ValueError, match="max_shift"):
        rg.find_shift(a, a, b, b, max_shift=-1)
    with pytest.raises(ValueError, match="prediction"):
        rg.register_prediction(object(), (b, b))
