"""The cache across runs in the evaluation (docs/DESIGN.md §15): a cached run writes the same table
bytes as an uncached one; what an option does not reach is read back (counted by the store's
counters, by the calls of ``pbrtex.cps.solve`` and by which memo entries hit); what it reaches is
recomputed; bad entries are recomputed; ``--no-cache`` writes nothing; two runs may share a folder.

The dataset is the exact A/B fixture of ``conftest`` (3 textures, 48 px at A); the experiments a
subset that reaches every persisted kind: CPS, the surface and shape predictions (6.3.2, 6.3.3),
the rendered predictions when Mitsuba is usable, and the recognition's features of captured,
relit, predicted and rendered images (6.4.1, 6.4.3).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

import pbrtex.cps
from pbrtex import cache as C
from pbrtex import datasets, io
from pbrtex import evaluation as ev
from pbrtex.evaluation import tables as tb
from pbrtex.evaluation.context import Context

from conftest import make_exact_dataset

IDS = ["6.3.2", "6.3.3", "6.4.1", "6.4.3"]
BASE = {"figure_textures": []}
#: The kinds computed from photometric stereo (everything "after CPS").
AFTER_CPS = ("surface", "pred_shape", "ren_image", "ren_cps", "recovered", "registration")
REPO = Path(__file__).resolve().parents[1]


_LOGS: dict[str, tuple[list[str], list[str]]] = {}


class Recorder(C.Cache):
    """A Cache that remembers which keys hit and which missed, per folder (so that the copies the
    texture jobs make share the lists; its counters are the module's)."""

    def __init__(self, root, enabled=True):
        super().__init__(root, enabled)
        self.hit_keys, self.miss_keys = _LOGS.setdefault(str(root), ([], []))

    def get(self, key):
        v = super().get(key)
        (self.miss_keys if v is C.MISSING else self.hit_keys).append(key)
        return v


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return datasets.load(make_exact_dataset(tmp_path_factory.mktemp("cacheint") / "ds", distances=("A", "B"),
                                            truth=False))


@pytest.fixture
def memo_keys(monkeypatch):
    """Store key -> memo key of every persisted entry asked for (wraps Context.stage_key)."""
    seen: dict[str, tuple] = {}
    orig = Context.stage_key

    def spy(self, key):
        s = orig(self, key)
        if s is not None:
            seen[s] = key
        return s

    monkeypatch.setattr(Context, "stage_key", spy)
    return seen


@pytest.fixture
def solves(monkeypatch):
    """The number of calls of pbrtex.cps.solve (photometric stereo of images or predictions)."""
    calls = []
    orig = pbrtex.cps.solve

    def counting(*a, **kw):
        calls.append(1)
        return orig(*a, **kw)

    monkeypatch.setattr(pbrtex.cps, "solve", counting)
    return calls


def tables(ds, cfg=None, cache=None, ids=IDS) -> dict[str, str]:
    res = ev.run(ds, ids, {**BASE, **(cfg or {})}, cache=cache)
    return {n: tb.to_csv(t) + "\n----\n" + tb.to_markdown(t) for n, t in ev.collect_tables(res).items()}


def misses(store: C.Cache, stage: str) -> int:
    return store.stage_stats().get(stage, {}).get("misses", 0)


def hits(store: C.Cache, stage: str) -> int:
    return store.stage_stats().get(stage, {}).get("hits", 0)


def n_texture_distances(ds) -> int:
    return sum(len(ds.distances(t)) for t in ds.textures)


@pytest.fixture(scope="module")
def uncached(ds):
    return tables(ds)


@pytest.fixture(scope="module")
def cold(ds, tmp_path_factory):
    """A cold cached run: its folder, tables and store."""
    root = tmp_path_factory.mktemp("store") / "cache"
    store = C.Cache(root)
    return root, tables(ds, cache=store), store


def copy_of(cold, tmp_path) -> Path:
    root = tmp_path / "cache"
    shutil.copytree(cold[0], root)
    return root


def test_cold_and_warm_runs_write_the_uncached_tables(ds, uncached, cold, tmp_path, solves, memo_keys):
    root, cold_tables, cold_store = cold
    assert cold_tables == uncached
    assert misses(cold_store, "cps") == n_texture_distances(ds) and hits(cold_store, "cps") == 0
    kinds = {k.split(":")[0] for k in cold_store.stage_stats()}
    assert {"cps", "surface", "pred_shape", "rec_features", "rec_tilt_axis", "rec_tilt_sense", "image_errors"} <= kinds
    warm = Recorder(copy_of(cold, tmp_path))
    assert tables(ds, cache=warm) == uncached
    assert solves == []  # no photometric stereo at all: of the images, the predictions or the renders
    assert warm.miss_keys == [] and warm.stats()["writes"] == 0
    hit_kinds = {memo_keys[k][0] for k in warm.hit_keys}
    assert {"cps", "surface", "pred_shape", "rec_features", "rec_tilt_axis", "rec_tilt_sense", "full_errors",
            "pred_errors"} <= hit_kinds
    if "ren_image" in kinds:  # Mitsuba usable: the renders' CPS comes back; the renders themselves are not
        assert "ren_cps" in hit_kinds  # even read, as the image errors and features made from them come back
        assert "ren_image" not in hit_kinds


def stored_keys(root: Path) -> set[str]:
    """The keys of the entries in a folder, from the file names (``<stage>/<xx>/<hex>.pkl``)."""
    return {f"{p.parent.parent.name}:{p.stem}" for p in root.rglob("*.pkl")}


def test_a_cps_option_recomputes_cps_and_everything_after_it(ds, cold, tmp_path, memo_keys):
    cfg = {"cps": {"dark": 0.3}}
    earlier = stored_keys(cold[0])
    store = Recorder(copy_of(cold, tmp_path))
    got = tables(ds, cfg, cache=store)
    assert got == tables(ds, cfg)
    assert misses(store, "cps") == n_texture_distances(ds)
    # the only entries of the earlier run read back are features of captured images and the tilt axes
    # estimated on them (photometric stereo does not reach them); a hit of anything else is of an entry
    # this run wrote (asked for twice)
    reused = [memo_keys[k] for k in store.hit_keys if k in earlier]
    assert {k[0] for k in reused} == {"rec_features", "rec_tilt_axis"}
    assert all(any(isinstance(x, tuple) and x[:1] == ("captured",) for x in k) for k in reused
               if k[0] == "rec_features")
    redone = {memo_keys[k][0] for k in store.miss_keys}
    assert {"cps", "surface", "pred_shape", "rec_features", "rec_tilt_sense", "full_errors",
            "pred_errors"} <= redone  # sense: vs predictions
    assert "rec_tilt_axis" not in redone
    assert set(AFTER_CPS) & {k.split(":")[0] for k in earlier} <= redone


def test_recognition_levels_reuse_cps_and_predictions(ds, uncached, cold, tmp_path, solves, memo_keys):
    cfg = {"recognition": {"levels": 64}}
    uncached64 = tables(ds, cfg)
    assert uncached64 != uncached  # the levels reach the recognition tables
    solves.clear()
    store = Recorder(copy_of(cold, tmp_path))
    got = tables(ds, cfg, cache=store)
    assert solves == []
    assert got == uncached64
    assert misses(store, "cps") == 0 and hits(store, "cps") > 0
    for kind in ("surface", "pred_shape", "ren_image", "ren_cps", "image_errors"):
        assert misses(store, kind) == 0, kind
    assert hits(store, "image_errors") > 0  # the image-error tables are read back, not recomputed
    missed = {memo_keys[k][0] for k in store.miss_keys}
    assert missed == {"rec_features"}
    # each family's features are an entry of their own: the levels reach GLCM's only, and the default
    # families' others (LBP, Gabor) are read back
    family = {k: memo_keys[k][4][0][0] for k in store.miss_keys + store.hit_keys if memo_keys[k][0] == "rec_features"}
    assert {family[k] for k in store.miss_keys} == {"glcm"}
    assert {family[k] for k in store.hit_keys if k in family} == {"lbp", "gabor"}
    # the tilt estimates do not see the GLCM levels: all read back
    assert hits(store, "rec_tilt_axis") > 0 and hits(store, "rec_tilt_sense") > 0


def test_appendix_features_and_registrations_follow_what_reaches_them(ds, tmp_path, memo_keys):
    """Appendix A's per-texture features persist: an option of the classification only (the
    standardisation) reads them back and gives the uncached tables; the appendix's co-occurrence
    distance recomputes them and nothing before them (CPS, registrations)."""
    ids = ["A.4.1", "A.4.2", "6.3.2"]
    store = Recorder(tmp_path / "cache")
    assert tables(ds, cache=store, ids=ids) == tables(ds, ids=ids)
    cold_kinds = {memo_keys[k][0] for k in store.miss_keys}
    assert {"rec_appendix_model", "rec_appendix_tests", "registration"} <= cold_kinds
    n_cold = len(store.miss_keys)
    cfg = {"recognition": {"standardise": "minmax"}}
    warm = tables(ds, cfg, cache=store, ids=ids)
    assert warm == tables(ds, cfg, ids=ids)
    assert store.miss_keys[n_cold:] == []  # every entry read back, the registrations' too
    assert {memo_keys[k][0] for k in store.hit_keys} >= {"rec_appendix_model", "rec_appendix_tests", "registration"}
    n_warm = len(store.miss_keys)
    cfg = {"appendix": {"d": 2}}
    assert tables(ds, cfg, cache=store, ids=ids) == tables(ds, cfg, ids=ids)
    assert {memo_keys[k][0] for k in store.miss_keys[n_warm:]} == {"rec_appendix_model", "rec_appendix_tests"}


def test_truth_records_follow_what_reaches_them(tmp_path, memo_keys):
    """The records against the ground truth persist (``cps_truth``, ``truth_surface``): a second run reads
    them back and writes the uncached tables; ``pdf_bins`` reaches the surface records only; a changed
    truth map (its hash in the manifest) reaches the records of its distance only."""
    root = make_exact_dataset(tmp_path / "ds", distances=("A", "B"), size=32)
    ids = ["truth.cps", "truth.surface"]
    data = datasets.load(root)
    store = Recorder(tmp_path / "cache")
    assert tables(data, cache=store, ids=ids) == tables(data, ids=ids)
    assert {memo_keys[k][0] for k in store.miss_keys} >= {"cps_truth", "truth_surface"}
    n0 = len(store.miss_keys)
    assert tables(data, cache=store, ids=ids) == tables(data, ids=ids)
    assert store.miss_keys[n0:] == []
    assert {memo_keys[k][0] for k in store.hit_keys} >= {"cps_truth", "truth_surface"}
    cfg = {"pdf_bins": 17}
    assert tables(data, cfg, cache=store, ids=ids) == tables(data, cfg, ids=ids)
    assert {memo_keys[k][0] for k in store.miss_keys[n0:]} == {"truth_surface"}
    man = io.read_json_object(root / "manifest.json", "")
    rec = next(r for r in man["files"] if r["texture"] == "T1" and r["distance"] == "B" and r["kind"] == "truth")
    rec["sha256"] = "0" * 64
    io.write_json(root / "manifest.json", man)
    ctx_keys = lambda d: {k: Context(dataset=d, config=ev.make_config(BASE), store=store).stage_key(k)  # noqa: E731
                          for k in (("cps_truth", "T1", "A"), ("cps_truth", "T1", "B"), ("truth_surface", "T1", "A", "B"))}
    before, after = ctx_keys(data), ctx_keys(datasets.load(root))
    assert before[("cps_truth", "T1", "A")] == after[("cps_truth", "T1", "A")]
    assert before[("cps_truth", "T1", "B")] != after[("cps_truth", "T1", "B")]
    assert before[("truth_surface", "T1", "A", "B")] != after[("truth_surface", "T1", "A", "B")]


def test_a_tilt_estimator_recomputes_the_estimates_only(ds, cold, tmp_path, memo_keys):
    cfg = {"recognition": {"tilt_estimators": ["lattice_contrast_axis", "skew_sense"]}}
    store = Recorder(copy_of(cold, tmp_path))
    got = tables(ds, cfg, cache=store)
    assert got == tables(ds, cfg)
    missed = {memo_keys[k][0] for k in store.miss_keys}
    assert missed == {"rec_tilt_axis", "rec_tilt_sense"}  # the sense estimate follows the axis it is given
    assert hits(store, "rec_features") > 0 and misses(store, "rec_features") == 0


def test_a_bad_entry_is_recomputed(ds, uncached, cold, tmp_path):
    root = copy_of(cold, tmp_path)
    entries = sorted((root / "cps").rglob("*.pkl"))
    entries[0].write_bytes(b"garbage")
    data = entries[1].read_bytes()
    entries[1].write_bytes(data[:len(data) // 2])
    store = C.Cache(root)
    with _no_warning():
        assert tables(ds, cache=store) == uncached
    assert store.stage_stats()["cps"]["corrupt"] == 2 and misses(store, "cps") == 2
    assert all(C.Cache(root).get(f"cps:{p.stem}") is not C.MISSING for p in entries[:2])  # rewritten whole


class _no_warning:
    """No CacheWarning: a bad entry is a miss, not trouble with the disk."""

    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings(record=True)
        self.log = self._w.__enter__()
        warnings.simplefilter("always")

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
        assert not [w for w in self.log if issubclass(w.category, C.CacheWarning)]


def _cli_env(tmp_path: Path) -> dict[str, str]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
           "HOME": str(tmp_path / "home"), "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    env.pop("PBRTEX_CACHE_DIR", None)
    return env


def _files_under(path: Path) -> list[Path]:
    return [p for p in path.rglob("*") if p.is_file()] if path.exists() else []


def test_no_cache_writes_nothing_and_the_default_folder_is_the_users(ds, tmp_path, monkeypatch):
    for k, v in _cli_env(tmp_path).items():
        monkeypatch.setenv(k, v)
    monkeypatch.delenv("PBRTEX_CACHE_DIR", raising=False)
    from pbrtex.cli import main

    args = [str(ds.root), "-e", "6.3.2", "--no-figures", "--workers", "1", "-q"]
    r = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / "none"), "--no-cache"])
    assert r.exit_code == 0, r.output
    # nothing of pbrtex's (Dr.Jit keeps its compiled kernels in ~/.drjit when the process first renders)
    home = [p for p in _files_under(tmp_path / "home") if ".drjit" not in p.relative_to(tmp_path / "home").parts]
    assert home == [] and _files_under(tmp_path / "xdg") == []
    assert io.read_json_object(tmp_path / "none" / "manifest.json", "")["cache"] == {"folder": None, "enabled": False}
    r = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / "default")])
    assert r.exit_code == 0, r.output
    root = tmp_path / "xdg" / "pbrtex"
    man = io.read_json_object(tmp_path / "default" / "manifest.json", "")["cache"]
    assert man["folder"] == str(root.resolve()) and (root / "CACHEDIR.TAG").is_file()
    pkl = [p for p in _files_under(root) if p.suffix == ".pkl"]
    assert man["entries"] == len(pkl) > 0 and man["bytes"] == sum(p.stat().st_size for p in pkl)
    assert man["stages"]["cps"]["misses"] == n_texture_distances(ds)
    line = [x for x in r.output.splitlines() if x.startswith(f"cache {root}")]
    assert line and f"{len(pkl)} entries" in line[0]
    names = ("table_6_1.csv", "table_6_1_detail.csv", "table_6_1.md", "table_6_1_detail.md")
    for name in names:
        assert (tmp_path / "none" / name).read_bytes() == (tmp_path / "default" / name).read_bytes()
    # a second run reads the tables' Markdown back (and every intermediate): the same bytes
    r = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / "again")])
    assert r.exit_code == 0, r.output
    again = io.read_json_object(tmp_path / "again" / "manifest.json", "")["cache"]["stages"]
    assert again["markdown"]["hits"] > 0 and all(v.get("misses", 0) == 0 for v in again.values())
    for name in names:
        assert (tmp_path / "none" / name).read_bytes() == (tmp_path / "again" / name).read_bytes()
    r = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / "x"), "--no-cache", "--cache",
                                  str(tmp_path / "c")])
    assert r.exit_code == 2 and "not both" in r.output


def test_verification_is_skipped_for_unchanged_files_only(ds, tmp_path, monkeypatch):
    """A run that verified the dataset's hashes records it in the cache: the next run with the same
    files (sizes, modification times, inodes) does not hash them again; a file rewritten with other
    bytes of the same size is caught by the hash again."""
    for k, v in _cli_env(tmp_path).items():
        monkeypatch.setenv(k, v)
    from pbrtex.cli import main

    root = tmp_path / "ds"
    shutil.copytree(ds.root, root)
    hashed = []
    orig = io.sha256_file
    monkeypatch.setattr(io, "sha256_file", lambda p: hashed.append(Path(p)) or orig(p))
    args = [str(root), "-e", "6.3.1", "--no-figures", "--workers", "1", "-q", "--cache", str(tmp_path / "c")]
    n_files = sum("sha256" in r for r in io.read_json_object(root / "manifest.json", "")["files"])
    for run, expect_hashed in (("one", True), ("two", False)):
        hashed.clear()
        r = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / run)])
        assert r.exit_code == 0, r.output
        inside = [p for p in hashed if root in p.parents and p.name != "manifest.json"]  # the results record its hash
        assert (len(inside) == n_files) if expect_hashed else (inside == []), (run, len(inside))
    msgs = io.read_json_object(tmp_path / "two" / "manifest.json", "")["messages"]
    assert any("not hashed again" in m for m in msgs)
    man = io.read_json_object(root / "manifest.json", "")
    rec = next(r for r in man["files"] if r["kind"] == "image")
    path = root / rec["path"]
    st = path.stat()
    data = bytearray(path.read_bytes())
    data[-1] ^= 0xFF                           # same size, other bytes, and the old modification time
    path.write_bytes(bytes(data))
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    r = CliRunner().invoke(main, ["evaluate", *args, "--out", str(tmp_path / "three")])
    assert r.exit_code != 0 and "SHA-256 does not match" in r.output and rec["path"] in r.output


def test_figures_drawn_in_background_processes_are_the_same_bytes(ds, tmp_path):
    """``--workers 2`` draws the figures (and formats the Markdown) in background processes, ``--workers 1``
    in the client: the same files and the same cache counters."""
    env = _cli_env(tmp_path)
    cmd = [sys.executable, "-m", "pbrtex.cli", "evaluate", str(ds.root), "-e", "6.3.1,6.4.1", "-q", "--out"]
    for w in ("1", "2"):
        p = subprocess.run([*cmd, str(tmp_path / f"w{w}"), "--workers", w, "--cache", str(tmp_path / f"c{w}")],
                           env=env, capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stdout + p.stderr
    # the background processes' cache counters reach the manifest: the same stages and counts
    s1, s2 = (io.read_json_object(tmp_path / f"w{w}" / "manifest.json", "")["cache"]["stages"] for w in ("1", "2"))
    assert s1 == s2 and s1["figure"]["writes"] > 0 and s1["markdown"]["writes"] > 0
    names = sorted(f.name for f in (tmp_path / "w1").iterdir() if f.suffix in (".png", ".md"))
    assert any(n.endswith(".png") for n in names) and any(n.endswith(".md") for n in names)
    assert names == sorted(f.name for f in (tmp_path / "w2").iterdir() if f.suffix in (".png", ".md"))
    for n in names:
        assert (tmp_path / "w1" / n).read_bytes() == (tmp_path / "w2" / n).read_bytes(), n
    m1, m2 = (io.read_json_object(tmp_path / f"w{w}" / "manifest.json", "")["files"] for w in ("1", "2"))
    assert m1 == m2 and all(m1.values())  # every file's hash, in the same order


def test_two_runs_sharing_a_folder_at_once(ds, tmp_path):
    env = _cli_env(tmp_path)
    shared = tmp_path / "shared"
    cmd = [sys.executable, "-m", "pbrtex.cli", "evaluate", str(ds.root), "-e", "6.3.2,6.4.1", "--no-figures", "-q",
           "--workers", "1", "--cache", str(shared), "--out"]
    procs = [subprocess.Popen([*cmd, str(tmp_path / f"run{i}")], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True) for i in range(2)]
    outs = [p.communicate(timeout=600)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    ref = tables(ds, ids=["6.3.2", "6.4.1"])
    for i in range(2):
        for name, text in ref.items():
            assert (tmp_path / f"run{i}" / f"{name}.csv").read_text(encoding="utf-8") == text.split("\n----\n")[0]
    assert not list(shared.rglob("*.part"))  # no temporary left behind
    assert all(C.Cache(shared).get(f"{p.parent.parent.name}:{p.stem}") is not C.MISSING
               for p in shared.rglob("*.pkl"))


class _FakeDask:
    """A serial executor that calls itself dask: records the store each texture job carries."""

    name = "dask"
    slots = 1

    def __init__(self):
        self.stores = []

    def map(self, fn, jobs, progress=None):
        for i in range(len(jobs)):
            job = jobs[i]
            self.stores.append(job.store)
            out = fn(job)
            if progress is not None:
                progress(1)
            yield i, out


@pytest.mark.parametrize("remote", [False, True])
def test_dask_workers_use_the_cache_only_on_a_shared_folder(ds, tmp_path, remote):
    ex = _FakeDask()
    store = C.Cache(tmp_path / "c")
    ev.run(ds, ["6.3.1"], BASE, executor=ex, cache=store, remote_cache=remote)
    assert ex.stores and all(s.enabled == remote for s in ex.stores)
    if remote:
        assert misses(store, "cps") > 0  # the jobs' counters reach the client's store


def test_keys_follow_what_reaches_them(ds, tmp_path):
    """Input hashes, the CPS options and the recognition options: which keys each changes."""
    def keys(dataset, cfg=None):
        ctx = Context(dataset=dataset, config=ev.make_config({**BASE, **(cfg or {})}), store=C.Cache(tmp_path / "k"))
        return {k: ctx.stage_key(k) for k in (("cps", "T1", "A"), ("cps", "T1", "B"), ("surface", "T1", "A", "B"),
                                              ("pred_shape", "ima", "T1", "A", "B"), ("full_errors", "T1", "A"),
                                              ("pred_errors", "T1", "A", "B"))}

    base = keys(ds)
    assert all(v is not None for v in base.values()) and len(set(base.values())) == len(base)
    assert keys(ds, {"recognition": {"levels": 64}}) == base
    geo = keys(ds, {"registration": "geometry"})  # reaches the predictions' image errors only
    assert {k for k in base if geo[k] != base[k]} == {("pred_errors", "T1", "A", "B")}
    dark = keys(ds, {"cps": {"dark": 0.3}})
    assert all(dark[k] != base[k] for k in base)
    cov = keys(ds, {"predict": {"min_coverage": 0.7}})
    assert cov[("cps", "T1", "A")] == base[("cps", "T1", "A")]
    assert cov[("full_errors", "T1", "A")] == base[("full_errors", "T1", "A")]  # no prediction in the full view
    assert cov[("pred_errors", "T1", "A", "B")] != base[("pred_errors", "T1", "A", "B")]
    assert keys(ds, {"naive_tilt_deg": 30.0})[("full_errors", "T1", "A")] != base[("full_errors", "T1", "A")]
    # a prediction method that says nothing of what it depends on keeps its tables out of the store
    from pbrtex import registry
    from pbrtex.predict import direct

    registry.register_prediction("keyless", lambda res, light, k, view, *, seed: direct(res, light, k))
    try:
        assert keys(ds, {"predictions": ["ima", "keyless"]})[("pred_errors", "T1", "A", "B")] is None
    finally:
        registry.PREDICTIONS.unregister("keyless")
    # a different file at T1/B (its hash in the manifest) changes B's CPS only, not A's nor A's prediction
    man = io.read_json_object(ds.root / "manifest.json", "")
    rec = next(r for r in man["files"] if r["texture"] == "T1" and r["distance"] == "B" and r["kind"] == "image")
    rec["sha256"] = "0" * 64
    copy = tmp_path / "ds"
    shutil.copytree(ds.root, copy)
    io.write_json(copy / "manifest.json", man)
    moved = keys(datasets.load(copy))
    assert moved[("cps", "T1", "B")] != base[("cps", "T1", "B")]
    at_b = lambda k: k[0] in ("cps", "full_errors") and k[2] == "B" or k[0] == "pred_errors"  # noqa: E731
    assert all(moved[k] != base[k] for k in base if at_b(k))
    assert {k: v for k, v in moved.items() if not at_b(k)} == \
        {k: v for k, v in base.items() if not at_b(k)}  # the folder moved: same keys
    assert Context(dataset=ds).stage_key(("cps", "T1", "A")) is None  # no store, no key
