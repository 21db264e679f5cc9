"""The cache across runs (pbrtex.cache): stable keys, bit-exact round trips, atomic writes shared
by processes, bad entries as misses, sizes against os.stat, LRU pruning, the disabled cache."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import pickle
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from pbrtex import cache as C
from pbrtex.cps import CPSResult

H1 = "1" * 64
H2 = "2" * 64
CODE = "c" * 64


def _key(**kw):
    args = dict(inputs={"T1/A/images/e055_t000.exr": H1, "T1/A/images/e055_t090.exr": H2},
                config={"cps": {"method": "auto", "saturated": 0.95}, "flatfield": "common"},
                code=CODE, extra={"texture": "T1", "distance": "A"})
    args.update(kw)
    return C.stage_key(kw.pop("stage", "cps"), **{k: v for k, v in args.items() if k != "stage"})


def _files(root: Path) -> dict[str, list[int]]:
    """Independently of the module: per stage folder, the sizes of the entry files (``*.pkl`` not
    starting with a dot), from os.walk and os.stat."""
    out: dict[str, list[int]] = {}
    for d, _, names in os.walk(root):
        for n in names:
            if n.endswith(".pkl") and not n.startswith("."):
                stage = Path(d).relative_to(root).parts[0]
                out.setdefault(stage, []).append(os.stat(os.path.join(d, n)).st_size)
    return out


def _temps(root: Path) -> list[str]:
    return [os.path.join(d, n) for d, _, names in os.walk(root) for n in names if n.endswith(".part")]


# --------------------------------------------------------------------------- keys


def test_key_ignores_mapping_order():
    a = _key()
    b = C.stage_key("cps", inputs={"T1/A/images/e055_t090.exr": H2, "T1/A/images/e055_t000.exr": H1},
                    config={"flatfield": "common", "cps": {"saturated": 0.95, "method": "auto"}},
                    code=CODE, extra={"distance": "A", "texture": "T1"})
    assert a == b
    assert a.startswith("cps:") and len(a.split(":")[1]) == 64


@pytest.mark.parametrize("change", [
    dict(inputs={"T1/A/images/e055_t000.exr": H1, "T1/A/images/e055_t090.exr": "3" * 64}),   # a file changed
    dict(inputs={"T1/A/images/e055_t000.exr": H2, "T1/A/images/e055_t090.exr": H1}),         # hashes swapped
    dict(inputs={"T1/A/images/e055_t000.exr": H1}),                                          # a file less
    dict(config={"cps": {"method": "auto", "saturated": 0.9}, "flatfield": "common"}),       # an option
    dict(config={"cps": {"method": "auto", "saturated": 0.95}, "flatfield": "none"}),
    dict(code="d" * 64),                                                                     # the code
    dict(extra={"texture": "T1", "distance": "B"}),
    dict(parents=["cps:" + "0" * 64]),
    dict(stage="cps2"),
])
def test_key_changes_with_what_it_depends_on(change):
    assert _key(**change) != _key()


def test_key_number_encoding():
    def k(x):
        return _key(config={"x": x})

    assert k(0.1) != k(0.1000000001)           # floats by repr: every bit counts
    assert k(0.1) == k(np.float64(0.1))        # numpy scalars as Python numbers
    assert k(np.float32(0.1)) != k(0.1)        # a different double
    assert k(np.float32(0.5)) == k(0.5)        # ... but the same when exact
    assert k(3) == k(np.int64(3)) and k(True) == k(np.bool_(True))
    assert len({k(1), k(1.0), k(True), k("1")}) == 4
    assert k(0.0) != k(-0.0)
    assert k(float("nan")) == k(float("nan")) and k(float("inf")) != k(float("-inf"))
    assert k((1, 2)) == k([1, 2])              # tuples as lists
    assert k({"b", "a"}) == k({"a", "b"})


def test_key_arrays_by_dtype_shape_and_bytes():
    a = np.arange(6, dtype=np.float64).reshape(2, 3)

    def k(x):
        return _key(extra={"lights": x})

    assert k(a) == k(a.copy()) == k(np.asfortranarray(a)) == k(a.astype(">f8"))  # values, not layout
    assert k(a) != k(a.astype(np.float32)) and k(a) != k(a.reshape(3, 2)) and k(a) != k(a + 1e-15)


def test_key_is_the_same_in_other_processes():
    """Sets of strings iterate in an order that depends on the hash seed: the key must not."""
    code = ("import numpy as np; from pbrtex.cache import stage_key; "
            "print(stage_key('features', inputs={'b': '%s', 'a': '%s'}, code='v', "
            "config={'grey': {'levels': 32, 'names': {'energy', 'entropy', 'contrast', 'homogeneity'}}}, "
            "extra=(np.linspace(0, 1, 5), 0.25)))" % (H1, H2))
    env = {**os.environ, "PYTHONPATH": str(Path(C.__file__).parents[1])}
    keys = {subprocess.run([sys.executable, "-c", code], env={**env, "PYTHONHASHSEED": seed}, check=True,
                           capture_output=True, text=True).stdout.strip() for seed in ("1", "2", "3")}
    here = C.stage_key("features", inputs={"a": H2, "b": H1}, code="v",
                       config={"grey": {"names": {"homogeneity", "contrast", "entropy", "energy"}, "levels": 32}},
                       extra=[np.linspace(0, 1, 5), 0.25])
    assert keys == {here}


def test_key_accepts_dataclasses_and_rejects_what_has_no_encoding():
    @dataclasses.dataclass(frozen=True)
    class Opt:
        levels: int
        gamma: float

    assert _key(config=Opt(32, 2.2)) == _key(config=Opt(32, 2.2)) != _key(config=Opt(32, 2.4))
    with pytest.raises(C.CacheKeyError, match=r"config\['cps'\]\['f'\].*function"):
        _key(config={"cps": {"f": lambda: 0}})
    with pytest.raises(ValueError, match="object"):
        _key(extra=[1, object()])
    with pytest.raises(ValueError, match=r"inputs\['a.exr'\].*SHA-256"):
        _key(inputs={"a.exr": "not-a-hash"})
    with pytest.raises(ValueError, match="stage"):
        C.stage_key("../x", inputs={}, config=None, code=CODE)
    with pytest.raises(ValueError, match="parents"):
        _key(parents=["nokey"])
    with pytest.raises(ValueError, match="code"):
        _key(code="")


def test_code_version_follows_the_source(tmp_path, monkeypatch):
    mod = tmp_path / "stage_mod_for_cache_test.py"
    mod.write_text("def f(x):\n    return x + 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import stage_mod_for_cache_test as m

    v1 = C.code_version(m)
    assert C.code_version(m.f) == v1 == C.code_version("stage_mod_for_cache_test")  # a function: its module
    assert C.code_version(m, packages=("numpy", "scipy")) != v1                    # dependency versions count
    assert C.code_version(m, C) != v1
    mod.write_text("def f(x):\n    return x + 2\n")
    os.utime(mod, ns=(time.time_ns(), time.time_ns() + 10**9))
    assert C.code_version(m) != v1
    mod.write_text("def f(x):\n    return x + 1\n")
    os.utime(mod, ns=(time.time_ns(), time.time_ns() + 2 * 10**9))
    assert C.code_version(m) == v1                                                 # the content, not the time
    with pytest.raises(ValueError, match="no_such_module_xyz"):
        C.code_version("no_such_module_xyz")


def test_code_version_of_a_package_covers_its_files(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg_for_cache_test"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "inner.py").write_text("A = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    (pkg / "__init__.py").write_text("def g():\n    return 0\n")
    import pkg_for_cache_test as p

    v1, vg = C.code_version(p), C.code_version(p.g)
    (pkg / "sub" / "inner.py").write_text("A = 22\n")
    assert C.code_version(p) != v1                # a package: every file under it
    assert C.code_version(p.g) == vg              # a function of its __init__: that file only


# --------------------------------------------------------------------------- store


def _cps_like(seed: int = 0, n: int = 7) -> CPSResult:
    rng = np.random.default_rng(seed)
    albedo = rng.random((n, n, 3))
    albedo[0, 0] = np.nan
    albedo.view(np.uint64)[1, 1, 0] = 0x7FF8_0000_DEAD_BEEF   # a NaN with a payload
    p = np.asfortranarray(rng.normal(size=(n, n)))
    p[2, 2] = -0.0
    return CPSResult(albedo=albedo, normal=rng.normal(size=(n, n, 3)), p=p, q=rng.normal(size=(n, n)).astype(np.float32),
                     valid=rng.random((n, n)) > 0.3, code=rng.integers(-5, 80, (n, n)).astype(np.int16),
                     residual=rng.random((n, n)), lights=rng.random((4, 3)), method="least_squares")


def _same_bits(a, b):
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert (x.dtype, x.shape, x.flags.f_contiguous) == (y.dtype, y.shape, y.flags.f_contiguous), f.name
            assert np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes(), f.name
            assert y.flags.writeable, f.name
        else:
            assert x == y


def test_round_trip_is_bit_exact(tmp_path):
    cache = C.Cache(tmp_path)
    res = _cps_like()
    key = _key()
    assert cache.get(key) is C.MISSING
    assert cache.put(key, res)
    back = C.Cache(tmp_path).get(key)   # another Cache object: nothing kept in memory
    _same_bits(res, back)
    other = {"table": [1, 2.5, "x"], "arrays": (np.zeros((0, 3)), np.array(["a", "bc"]))}
    k2 = _key(stage="misc")
    cache.put(k2, other)
    got = cache.get(k2)
    assert got["table"] == other["table"] and got["arrays"][0].shape == (0, 3)
    assert got["arrays"][1].tolist() == ["a", "bc"]
    assert (tmp_path / "CACHEDIR.TAG").read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")
    assert _temps(tmp_path) == []


def test_get_or_compute_computes_once_and_does_not_cache_failures(tmp_path):
    cache = C.Cache(tmp_path)
    calls = []

    def compute():
        calls.append(1)
        return np.arange(4)

    k = _key()
    assert cache.get_or_compute(k, compute).tolist() == [0, 1, 2, 3]
    assert C.Cache(tmp_path).get_or_compute(k, compute).tolist() == [0, 1, 2, 3]
    assert len(calls) == 1

    def fail():
        calls.append(1)
        raise ValueError("bad data")

    kf = _key(stage="failing")
    for _ in range(2):
        with pytest.raises(ValueError, match="bad data"):
            cache.get_or_compute(kf, fail)
    assert len(calls) == 3 and cache.get(kf) is C.MISSING
    assert cache.put(kf, ValueError("x")) is False and "failing" not in _files(tmp_path)


def _writer(root: str, i: int, barrier, queue) -> None:
    cache = C.Cache(root)
    shared = _key(stage="shared")
    big = np.full((256, 256, 4), 3.25)          # 2 MB: the writes overlap
    bad = 0
    barrier.wait()
    for r in range(15):
        bad += not cache.put(shared, big)                                   # every write succeeds
        bad += not cache.put(_key(stage="own", extra=[i, r]), np.full(1000, i * 100 + r, np.int64))
        v = cache.get(shared)
        bad += v is C.MISSING or v.shape != big.shape or not np.all(v == 3.25)
    queue.put((i, bad, cache.stats()["corrupt"]))


def test_processes_share_a_cache(tmp_path):
    ctx = mp.get_context("spawn")
    n = 3
    barrier, queue = ctx.Barrier(n), ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(str(tmp_path), i, barrier, queue)) for i in range(n)]
    for p in procs:
        p.start()
    got = [queue.get(timeout=300) for _ in procs]
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    assert sorted(g[1:] for g in got) == [(0, 0)] * n     # every write succeeded, every read was complete
    cache = C.Cache(tmp_path)
    assert np.all(cache.get(_key(stage="shared")) == 3.25)
    for i in range(n):
        for r in range(15):
            assert cache.get(_key(stage="own", extra=[i, r])).tolist() == [i * 100 + r] * 1000
    assert _temps(tmp_path) == []
    files = _files(tmp_path)
    assert len(files["shared"]) == 1 and len(files["own"]) == 15 * n


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty", "other_key"])
def test_bad_entry_is_a_miss_removed_and_recomputed(tmp_path, damage):
    cache = C.Cache(tmp_path)
    k = _key()
    value = _cps_like(1)
    cache.put(k, value)
    path = cache.path(k)
    data = path.read_bytes()
    if damage == "truncate":      # what a writer bypassing the atomic rename leaves when killed
        path.write_bytes(data[: len(data) // 2])
    elif damage == "flip":        # one byte of array data: the value would unpickle, wrongly
        b = bytearray(data)
        b[-200] ^= 0x01
        path.write_bytes(bytes(b))
    elif damage == "garbage":
        path.write_bytes(os.urandom(len(data)))
    elif damage == "empty":
        path.write_bytes(b"")
    else:                         # a complete entry of another key, copied over
        k2 = _key(stage="cps", extra="other")
        cache.put(k2, value)
        path.write_bytes(cache.path(k2).read_bytes())
    fresh = C.Cache(tmp_path)
    assert fresh.get(k) is C.MISSING and not path.exists()
    assert fresh.stats()["corrupt"] == 1
    again = fresh.get_or_compute(k, lambda: _cps_like(1))
    _same_bits(value, again)
    _same_bits(value, C.Cache(tmp_path).get(k))


def test_size_and_report_match_the_files(tmp_path):
    cache = C.Cache(tmp_path)
    for i in range(3):
        cache.put(_key(stage="cps", extra=i), _cps_like(i, n=20 + i))
    for i in range(2):
        cache.put(_key(stage="rec_features", extra=i), np.ones((100 + i, 58)))
    (cache.path(_key(stage="cps", extra=0)).parent / ".deadbeef.0123.part").write_bytes(b"x" * 100)  # a temporary
    files = _files(tmp_path)
    assert cache.size() == (sum(map(len, files.values())), sum(map(sum, files.values())))
    assert cache.sizes() == {s: (len(v), sum(v)) for s, v in sorted(files.items())}
    rows = {ln.split()[0]: ln.split()[1:] for ln in cache.report().splitlines()[2:]}
    for s, v in files.items():
        assert rows[s] == [str(len(v)), f"{sum(v) / 1e6:.3f}"]
    assert rows["total"] == [str(sum(map(len, files.values()))), f"{sum(map(sum, files.values())) / 1e6:.3f}"]
    assert "1 temporary file(s)" in cache.report()


def test_clear(tmp_path):
    cache = C.Cache(tmp_path)
    for s in ("cps", "predictions"):
        for i in range(2):
            cache.put(_key(stage=s, extra=i), np.arange(10))
    stale = cache.path(_key(stage="cps", extra=0)).parent / ".abc.0.part"
    stale.write_bytes(b"x")
    old = time.time() - 2 * C.STALE_TEMP_S
    os.utime(stale, (old, old))
    assert cache.clear("cps") == 2
    assert set(_files(tmp_path)) == {"predictions"} and not stale.exists()
    assert cache.clear() == 2 and _files(tmp_path) == {}
    assert cache.put(_key(), 1) and cache.get(_key()) == 1     # usable after a clear
    with pytest.raises(ValueError, match="stage"):
        cache.clear("../etc")


def test_prune_keeps_the_most_recently_used(tmp_path):
    cache = C.Cache(tmp_path)
    keys = {n: _key(stage="cps", extra=n) for n in "abcd"}
    for n in "abcd":
        cache.put(keys[n], np.zeros(5000))       # equal sizes
    size = os.stat(cache.path(keys["a"])).st_size
    assert cache.get(keys["a"]) is not C.MISSING   # a: used last, c and d: written after b
    assert cache.get(keys["c"]) is not C.MISSING
    assert cache.prune(3 * size) == (1, size)
    assert [cache.path(keys[n]).exists() for n in "abcd"] == [True, False, True, True]
    assert cache.prune(2 * size) == (1, size)
    assert [cache.path(keys[n]).exists() for n in "abcd"] == [True, False, True, False]
    assert cache.prune(0) == (2, 2 * size) and cache.size() == (0, 0)
    with pytest.raises(ValueError, match="max_bytes"):
        cache.prune(-1)


def test_null_cache_never_writes(tmp_path, monkeypatch):
    monkeypatch.setenv("PBRTEX_CACHE_DIR", str(tmp_path / "default"))
    for cache in (C.NullCache(), C.open_cache(enabled=False), C.Cache(tmp_path / "off", enabled=False)):
        calls = []
        k = _key()
        assert cache.put(k, 1) is False and cache.get(k) is C.MISSING
        for _ in range(2):
            assert cache.get_or_compute(k, lambda: calls.append(1) or 7) == 7
        assert len(calls) == 2
        assert cache.size() == (0, 0) and cache.clear() == 0 and cache.prune(0) == (0, 0)
        assert "disabled" in cache.report()
    assert list(tmp_path.iterdir()) == []


def test_default_root_and_open_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("PBRTEX_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert C.default_root() == tmp_path / "xdg" / "pbrtex"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")   # the XDG spec: only absolute paths count
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert C.default_root() == tmp_path / "home" / ".cache" / "pbrtex"
    monkeypatch.setenv("PBRTEX_CACHE_DIR", str(tmp_path / "env"))
    assert C.default_root() == tmp_path / "env"
    c = C.open_cache()
    assert c.enabled and c.root == tmp_path / "env"
    assert C.open_cache(tmp_path / "chosen").root == tmp_path / "chosen"
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.warns(C.CacheWarning, match="without a cache"):
        assert C.open_cache(blocker / "sub").enabled is False


def test_unpicklable_value_warns_and_stores_nothing(tmp_path):
    cache = C.Cache(tmp_path)
    with pytest.warns(C.CacheWarning, match="does not pickle"):
        assert cache.put(_key(), {"f": lambda: 0}) is False
    assert _files(tmp_path) == {} and _temps(tmp_path) == []


def test_write_failure_warns_and_the_run_goes_on(tmp_path):
    blocker = tmp_path / "root"
    blocker.write_text("a file where the cache folder should be")
    cache = C.Cache(blocker)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        assert cache.get_or_compute(_key(), lambda: 5) == 5
    assert any(issubclass(x.category, C.CacheWarning) for x in w) and cache.stats()["errors"] == 1


def test_cache_pickles_as_its_folder(tmp_path):
    cache = C.Cache(tmp_path)
    cache.put(_key(), 3)
    copy = pickle.loads(pickle.dumps(cache))
    assert copy.root == tmp_path and copy.enabled and copy.get(_key()) == 3
    assert copy.stats()["writes"] == 0
    assert isinstance(pickle.loads(pickle.dumps(C.NullCache())), C.NullCache)
    assert pickle.loads(pickle.dumps(C.MISSING)) is C.MISSING
