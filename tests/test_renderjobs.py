"""Render jobs, resume, reproducibility, manifest and the ``pbrtex render`` CLI (tiny rigs)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from pbrtex import datasets, io
from pbrtex import render as R
from pbrtex import renderjobs as RJ
from pbrtex.cli import main
from pbrtex.rig import load_rig

pytestmark = [pytest.mark.render, pytest.mark.usefixtures("llvm")]

TINY = """
name = "tiny"
textures = ["T1", "T15"]
image_size = [12, 16]
footprint = 0.01
distances = { A = 1.0, B = 1.5 }
camera = "perspective"
fov_deg = 30.0
elevation_deg = 55.0
photometric_tilts_deg = [0.0, 90.0, 180.0, 270.0]
test_tilts_deg = [0.0, 45.0]
reference_tilts_deg = [10.0]
spp = 4
truth_samples = 2
margin = 0.06
seed = 3
"""




@pytest.fixture(scope="module")
def rig_path(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("rig") / "tiny.toml"
    p.write_text(TINY)
    return p


@pytest.fixture(scope="module")
def rig(rig_path):
    return load_rig(rig_path)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, rig) -> Path:
    out = tmp_path_factory.mktemp("ds") / "a"
    RJ.render_dataset(rig, out, progress=False)
    return out


def hashes(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): io.sha256_file(p) for p in sorted(root.rglob("*.exr"))}


# --------------------------------------------------------------------------- seeds & plan
def test_stable_seed_is_a_fixed_function():
    # FIPS 180-2 test vector: SHA-256("abc") = ba7816bf 8f01cfea 414140de 5dae2223 b00361a3 ...; the seed is
    # its leading bits, so it can never change without changing every rendered dataset
    assert RJ.stable_seed("abc") == 0xBA7816BF
    assert RJ.stable_seed("abc", bits=64) == 0xBA7816BF8F01CFEA
    # parts are the str of each value joined by the unit separator U+001F: ("a", "bc") is not ("ab", "c")
    assert RJ.stable_seed("a", "bc") == RJ.stable_seed("a\x1fbc") != RJ.stable_seed("ab", "c")
    assert RJ.stable_seed(1, 2.5) == RJ.stable_seed("1", "2.5")
    assert RJ.stable_seed(0, "T1") != RJ.stable_seed(0, "T2")
    assert 0 <= RJ.stable_seed(1, 2) < 2 ** 32
    assert RJ.stable_seed(1, 2, bits=128) >> 96 == RJ.stable_seed(1, 2)


def test_stable_seed_is_the_same_in_another_process():
    """Unlike hash(), which Python salts per process (PYTHONHASHSEED)."""
    import os
    import subprocess
    import sys

    parts = (3, "T15", "B", 55.0, 45.0, "image")
    code = "from pbrtex.renderjobs import stable_seed; print(stable_seed(3, 'T15', 'B', 55.0, 45.0, 'image'))"
    for salt in ("0", "12345"):
        env = {**os.environ, "PYTHONHASHSEED": salt}
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                             cwd=Path(__file__).resolve().parents[1], timeout=120)
        assert out.returncode == 0, out.stderr
        assert int(out.stdout) == RJ.stable_seed(*parts)


def test_jobs_cover_every_tilt_and_truth(rig, rig_path, tmp_path):
    jobs = RJ.make_jobs(rig, tmp_path, "llvm_ad_rgb")
    assert [(j.texture, j.distance) for j in jobs] == [("T1", "A"), ("T1", "B"), ("T15", "A"), ("T15", "B")]
    tilts = [i.tilt_deg for i in jobs[0].images()]
    assert tilts == [0.0, 10.0, 45.0, 90.0, 180.0, 270.0]
    roles = {i.tilt_deg: i.roles for i in jobs[0].images()}
    assert roles[0.0] == ("photometric", "test") and roles[10.0] == ("reference",)
    assert len(jobs[0].truth_files()) == 6 + 6   # height gradient albedo normal rho_normal stderr + lit
    # camera_samples = "shared" (default): one camera seed per job, the same for its 6 images
    assert [len({i.seed for i in j.images()}) for j in jobs] == [1] * 4
    assert len({j.images()[0].seed for j in jobs}) == 4
    per_light = RJ.make_jobs(load_rig(rig_path, {"camera_samples": "per_light"}), tmp_path, "llvm_ad_rgb")
    assert len({i.seed for j in per_light for i in j.images()}) == 4 * 6   # every image its own seed
    # the sensor noise is every image's own in both
    assert len({i.sensor_seed for j in jobs for i in j.images()}) == 4 * 6
    # a tile covering the farthest view + margins: (12*1.5*0.01 + 0.12) / 0.005 rows
    assert RJ.tile_shape(rig) == (60, 72)


# --------------------------------------------------------------------------- dataset
def test_rendered_dataset_layout_and_manifest(rendered, rig):
    ds = datasets.load(rendered)
    ds.verify()
    m = ds.manifest
    assert m["source"] == "render" and m["variant"] == "llvm_ad_rgb" and m["render"]["spp"] == 4
    assert m["config"]["seed"] == 3 and m["config"]["textures"] == ["T1", "T15"]
    assert m["versions"]["mitsuba"] != "absent"
    assert ds.textures == ["T1", "T15"]
    assert ds.group("T15") == "rough"
    assert 0.0 < m["textures"]["T1"]["aasr"] < m["textures"]["T15"]["aasr"]
    assert ds.distances("T1") == ["A", "B"]
    assert ds.ratio("T1", "A", "B") == pytest.approx(1.5)
    assert ds.footprint("T1", "B") == pytest.approx(0.015)
    assert [t for _, t in ds.images("T1", "A", "photometric")] == [0.0, 90.0, 180.0, 270.0]
    img = ds.image("T1", "A", 90)
    assert img.shape == (12, 16, 3) and img.dtype == np.float32 and np.isfinite(img).all() and img.mean() > 0.05
    assert ds.truth("T1", "A", "gradient").shape == (12, 16, 2)
    n = ds.truth("T15", "B", "normal")
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-5)
    lit = ds.truth("T15", "A", "lit", tilt_deg=45)
    assert lit.min() >= 0 and lit.max() == 1
    np.testing.assert_allclose(ds.light("T1", "A", 0), rig.light_vector(0.0))
    # no temporary files left behind
    assert not list(rendered.rglob("*.part*"))
    n_files = 2 * 2 * (6 + 6 + 6)
    assert len(m["files"]) == n_files and len(hashes(rendered)) == n_files


def test_exact_truth_files_and_truth_error_in_the_manifest(rendered, rig):
    ds = datasets.load(rendered)
    m = ds.manifest
    assert m["render"]["truth"]["method"] == "exact" and ds.truth_note() is None
    te = ds.truth_error
    for kind in ("height", "gradient", "normal", "albedo", "rho_normal", "lit"):
        assert set(te[kind]) == {"A", "B"} and te[kind]["A"]["n"] > 0
    assert set(te["lit"]["A"]["partial"]) >= {"median", "p99", "n"}
    # T15 has cast shadows: the lit maps are sampled there, with an estimated error; T1 has none
    assert m["textures"]["T15"]["truth_error"]["A"]["lit_partial_pixels"] > 0
    assert m["textures"]["T1"]["truth_error"]["A"]["lit_partial_pixels"] == 0
    methods = {r["name"]: r["truth_method"] for r in m["files"] if r["kind"] == "truth"}
    assert methods["normal"].startswith("exact") and "chords" in methods["lit"]
    B = ds.truth("T1", "A", "rho_normal")
    alb, n = ds.truth("T1", "A", "albedo"), ds.truth("T1", "A", "normal")
    assert B.shape == (12, 16, 3, 3)
    # |mean(ρ n̂)| ≤ mean ρ, and B points (nearly) along the mean normal on this smooth surface
    assert np.all(np.linalg.norm(B, axis=-1) <= alb * (1 + 1e-6))
    assert np.degrees(np.arccos(np.clip(np.einsum("hwcx,hwx->hwc", B, n) / np.linalg.norm(B, axis=-1),
                                        -1, 1))).max() < 2.0
    se = ds.truth_stderr("T15", "A")
    assert {"height", "p", "q", "normal", "albedo", "rho_normal", "sampled", "lit_e055_t045"} <= set(se)
    assert np.all(se["height"][se["sampled"] == 0] == 0)


def test_fully_lit_pixels_follow_lambert(rendered, rig):
    """On fully lit pixels I = (E/pi) L . B, with B ~ albedo * normal (docs/DESIGN.md §2)."""
    ds = datasets.load(rendered)
    alb = ds.truth("T1", "A", "albedo")
    nrm = ds.truth("T1", "A", "normal")
    for t in (0, 90, 45):
        L = rig.light_vector(t)
        lit = ds.truth("T1", "A", "lit", tilt_deg=t)
        img = ds.image("T1", "A", t)
        pred = alb * np.clip(nrm @ L, 0, None)[..., None]
        full = lit == 1
        assert full.mean() > 0.9
        rel = np.abs(img - pred)[full] / pred[full]
        assert np.median(rel) < 0.02


def test_unlit_pixels_are_black(rig_path, tmp_path):
    """Where no ray of the footprint reaches the light (lit fraction 0) the direct integrator's radiance
    is exactly 0.  The lit map is estimated from truth_samples² rays per pixel: with the tiny rig's 2²
    a footprint with a lit sliver can read 0 (measured: such pixels have a lit fraction up to 0.2 with
    8² rays), so this rig takes 8² rays."""
    rig = load_rig(rig_path, {"textures": ["T15"], "truth_samples": 8})
    out = tmp_path / "unlit"
    RJ.render_dataset(rig, out, progress=False)
    ds = datasets.load(out)
    n_unlit = 0
    for d in ("A", "B"):
        for t in (45.0, 90.0, 180.0, 270.0):
            lit = ds.truth("T15", d, "lit", tilt_deg=t)
            img = ds.image("T15", d, t)
            unlit = lit == 0
            assert (img[unlit] == 0.0).all(), (d, t, img[unlit].max())
            n_unlit += int(unlit.sum())
    assert n_unlit >= 5                                               # the rough texture casts deep shadows


def test_same_seed_byte_identical_with_workers_and_resume(rendered, rig, tmp_path):
    want = hashes(rendered)
    out = tmp_path / "b"
    _, res = RJ.render_dataset(rig, out, workers=2, progress=False)
    assert hashes(out) == want
    assert sum(r.rendered for r in res) == 24
    # resume: delete an image, a truth map and the manifest; the rerun renders exactly those
    (out / "T15/B/images/e055_t045.exr").unlink()
    (out / "T1/A/truth/lit_e055_t010.exr").unlink()
    (out / "manifest.json").unlink()
    _, res = RJ.render_dataset(rig, out, progress=False)
    assert sum(r.rendered for r in res) == 1 and sum(r.truth for r in res) == 1
    assert hashes(out) == want
    a = json.loads((rendered / "manifest.json").read_text())["files"]
    b = json.loads((out / "manifest.json").read_text())["files"]
    assert a == b


def test_manifest_records_the_catalogue_and_resume_checks_its_content(rendered, rig_path, tmp_path):
    """The manifest names the catalogue and its SHA-256; a resume needs the same content (a copy elsewhere
    resumes, an edited one is refused), and a marker of a pbrtex before the key counts as the packaged one."""
    import hashlib
    import shutil

    from pbrtex import textures

    packaged = textures.default_catalogue_path()
    m = json.loads((rendered / "manifest.json").read_text())
    assert m["catalogue"] == {"path": str(packaged), "sha256": hashlib.sha256(packaged.read_bytes()).hexdigest(),
                              "packaged": True}
    assert m["config"]["catalogue"] is None
    out = tmp_path / "copy"
    shutil.copytree(rendered, out)
    want = hashes(out)
    copy = tmp_path / "cats" / "copy.toml"
    copy.parent.mkdir()
    shutil.copyfile(packaged, copy)
    rig2 = load_rig(rig_path, {"catalogue": str(copy)})
    _, res = RJ.render_dataset(rig2, out, progress=False)            # same content, another path: resumes
    assert sum(r.rendered + r.truth for r in res) == 0 and hashes(out) == want
    m2 = json.loads((out / "manifest.json").read_text())
    assert m2["catalogue"] == {"path": str(copy.resolve()), "sha256": m["catalogue"]["sha256"], "packaged": False}
    assert m2["files"] == m["files"]
    copy.write_text(copy.read_text() + "\n# a note\n")               # edited: another catalogue
    with pytest.raises(RJ.RenderFolderError, match=r"differs in: catalogue"):
        RJ.render_dataset(load_rig(rig_path, {"catalogue": str(copy)}), out, progress=False)
    # an old marker (no catalogue): the packaged catalogue resumes, another is refused
    marker = json.loads((out / RJ.MARKER).read_text())
    marker.pop("catalogue")
    (out / RJ.MARKER).write_text(json.dumps(marker))
    with pytest.raises(RJ.RenderFolderError, match=r"differs in: catalogue"):
        RJ.render_dataset(load_rig(rig_path, {"catalogue": str(copy)}), out, progress=False)
    (out / RJ.MARKER).write_text(json.dumps(marker))
    _, res = RJ.render_dataset(load_rig(rig_path), out, progress=False)
    assert sum(r.rendered + r.truth for r in res) == 0 and hashes(out) == want


def test_other_seed_differs_and_is_refused_in_the_same_folder(rendered, rig_path, tmp_path):
    rig1 = load_rig(rig_path, {"seed": 4, "textures": ["T1"]})
    with pytest.raises(RJ.RenderFolderError, match="seed"):
        RJ.render_dataset(rig1, rendered, progress=False)
    out = tmp_path / "c"
    RJ.render_dataset(rig1, out, progress=False)
    a, b = hashes(rendered), hashes(out)
    common = set(a) & set(b)
    assert common and all(a[k] != b[k] for k in common if "/images/" in k)


def test_camera_samples_change_the_images_not_the_truth(rendered, rig_path, tmp_path):
    rig1 = load_rig(rig_path, {"camera_samples": "per_light", "textures": ["T1"]})
    with pytest.raises(RJ.RenderFolderError, match="camera_samples"):
        RJ.render_dataset(rig1, rendered, progress=False)
    out = tmp_path / "p"
    RJ.render_dataset(rig1, out, progress=False)
    a, b = hashes(rendered), hashes(out)
    common = set(a) & set(b)
    assert common and all((a[k] != b[k]) == ("/images/" in k) for k in common)
    # a marker from before the key (no camera_samples) is a per-light render: it resumes
    marker = json.loads((out / RJ.MARKER).read_text())
    del marker["config"]["camera_samples"]
    (out / RJ.MARKER).write_text(json.dumps(marker))
    _, res = RJ.render_dataset(rig1, out, progress=False)
    assert sum(r.rendered + r.truth for r in res) == 0 and hashes(out) == b


def test_textures_added_later_extend_the_manifest(rig, tmp_path):
    out = tmp_path / "d"
    RJ.render_dataset(rig, out, textures=["T15"], progress=False)
    RJ.render_dataset(rig, out, textures=["T1"], progress=False)
    ds = datasets.load(out)
    assert sorted(ds.textures) == ["T1", "T15"]
    ds.verify()


def test_foreign_folder_refused_and_force(rig, tmp_path):
    out = tmp_path / "e"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(RJ.RenderFolderError, match="not a pbrtex render"):
        RJ.render_dataset(rig, out, textures=["T1"], progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    RJ.render_dataset(rig, out, textures=["T1"], force=True, progress=False)
    datasets.load(out).verify()
    assert (out / "notes.txt").read_text() == "mine"


def test_sensor_model_applied_reproducibly(rig_path, tmp_path):
    rig = load_rig(rig_path, {"textures": ["T1"], "distances": {"A": 1.0},
                              "sensor": {"gain": 200.0, "read_noise": 2.0, "bits": 8, "gamma": "srgb"}})
    o1, o2 = tmp_path / "s1", tmp_path / "s2"
    RJ.render_dataset(rig, o1, progress=False)
    RJ.render_dataset(rig, o2, progress=False)
    assert hashes(o1) == hashes(o2)
    img = datasets.load(o1).image("T1", "A", 0).astype(np.float64)
    code = np.where(img <= 0.0031308, 12.92 * img, 1.055 * np.maximum(img, 0.0031308) ** (1 / 2.4) - 0.055) * 255
    np.testing.assert_allclose(code, np.round(code), atol=0.02)


def test_bad_arguments(rig, tmp_path):
    with pytest.raises(ValueError, match="T99"):
        RJ.render_dataset(rig, tmp_path / "x", textures=["T99"], progress=False)
    with pytest.raises(ValueError, match="workers"):
        RJ.render_dataset(rig, tmp_path / "x", workers=0, progress=False)
    with pytest.raises(ValueError, match="variant"):
        RJ.render_dataset(rig, tmp_path / "x", variant="gpu", progress=False)
    assert not (tmp_path / "x").exists()
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(RJ.RenderFolderError, match="not a folder"):
        RJ.render_dataset(rig, f, progress=False)
    with pytest.raises(io.PbrtexIOError, match="cannot create"):
        RJ.render_dataset(rig, f / "sub", progress=False)


# --------------------------------------------------------------------------- CLI
def run_cli(args, **kw):
    return CliRunner().invoke(main, ["render", *map(str, args)], **kw)


def test_cli_renders_and_resumes(rig_path, tmp_path):
    out = tmp_path / "cli"
    r = run_cli([rig_path, "--out", out, "--textures", "T1", "--quiet"])   # default workers
    assert r.exit_code == 0, r.output
    assert "images" in r.output and (out / "manifest.json").is_file()
    assert "truth error" in r.output and "A: lit" in r.output and "B: lit" in r.output
    first = hashes(out)
    r = run_cli([rig_path, "--out", out, "--textures", "T1", "--quiet", "--workers", "1"])
    assert r.exit_code == 0 and "2 of 2 jobs already complete" in r.output
    assert hashes(out) == first


@pytest.mark.parametrize("args, word", [
    (["--textures", "T1,T99"], "T99"),
    (["--seed", "-1"], "seed"),
    (["--variant", "cuda"], "variant"),
])
def test_cli_bad_input_one_line_error_nothing_written(rig_path, tmp_path, args, word):
    out = tmp_path / "bad"
    r = run_cli([rig_path, "--out", out, *args])
    assert r.exit_code == 2
    assert word in r.output
    assert not out.exists()


def test_cli_bad_rig_value(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(TINY.replace("elevation_deg = 55.0", "elevation_deg = 95.0"))
    r = run_cli([p, "--out", tmp_path / "o"])
    assert r.exit_code == 2 and "elevation_deg" in r.output and len(r.output.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_unwritable_output(rig_path, tmp_path):
    f = tmp_path / "afile"
    f.write_text("")
    r = run_cli([rig_path, "--out", f / "sub", "--textures", "T1"])
    assert r.exit_code == 2 and "cannot create output folder" in r.output


def test_cli_no_usable_llvm(rig_path, tmp_path, monkeypatch):
    monkeypatch.setattr(R, "_LLVM_STATUS", None)
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", "/nonexistent/libLLVM.so")
    out = tmp_path / "nollvm"
    r = run_cli([rig_path, "--out", out, "--variant", "llvm_ad_rgb"])
    assert r.exit_code == 2 and "llvm_ad_rgb is not usable" in r.output
    assert len(r.output.strip().splitlines()) == 1
    assert not out.exists()
    monkeypatch.setattr(R, "_LLVM_STATUS", None)


def test_cli_different_rig_refused(rig_path, tmp_path):
    out = tmp_path / "twice"
    assert run_cli([rig_path, "--out", out, "--textures", "T1", "--quiet", "--workers", "1"]).exit_code == 0
    r = run_cli([rig_path, "--out", out, "--textures", "T1", "--seed", "9", "--quiet"])
    assert r.exit_code == 2 and "different rig" in r.output and "seed" in r.output


def test_cli_auto_falls_back_to_scalar_with_a_warning(rig_path, tmp_path, monkeypatch):
    monkeypatch.setattr(R, "_LLVM_STATUS", None)
    monkeypatch.setenv("DRJIT_LIBLLVM_PATH", "/nonexistent/libLLVM.so")
    out = tmp_path / "scalar"
    try:
        r = run_cli([rig_path, "--out", out, "--textures", "T1", "--variant", "auto", "--workers", "1", "--quiet"])
    finally:
        monkeypatch.undo()          # environment and the probe's cache as they were
        R.select_variant("llvm_ad_rgb")
    assert r.exit_code == 0, r.output
    assert "warning" in r.output and "scalar_rgb" in r.output
    ds = datasets.load(out)
    assert ds.manifest["variant"] == "scalar_rgb"
    ds.verify()
    assert np.isfinite(ds.image("T1", "B", 90)).all()


# --------------------------------------------------------------------------- dask.distributed
# The jobs on a dask cluster (a LocalCluster on loopback, 2 worker processes) return their files' bytes and
# this process writes them: the dataset must be the same bytes as the in-process render, also when a worker
# dies in the middle of a job (the job runs again elsewhere) and when resuming without the folder on the workers.

def kill_worker_once(marker: str, job):
    """Render ``job``, but first kill this (worker) process if ``marker`` does not exist yet (then create it)."""
    import os
    import signal

    if not os.path.exists(marker):
        Path(marker).write_text("killed once")
        os.kill(os.getpid(), signal.SIGKILL)
    return RJ.render_job(job)


class _KillOnce:
    """An executor running every job through :func:`kill_worker_once` on the wrapped one."""

    def __init__(self, inner, marker: str) -> None:
        self.inner, self.marker = inner, marker

    def map(self, fn, jobs, *, progress=None):
        import functools

        assert fn is RJ.render_job
        return self.inner.map(functools.partial(kill_worker_once, self.marker), jobs, progress=progress)

    def close(self) -> None:
        self.inner.close()


def test_dask_cluster_renders_the_same_bytes_and_resumes(rendered, rig, tmp_path, cluster):
    from pbrtex.executor import DaskExecutor

    want = hashes(rendered)
    out = tmp_path / "dask"
    _, res = RJ.render_dataset(rig, out, executor=DaskExecutor(client=cluster), progress=False)
    assert hashes(out) == want and sum(r.rendered for r in res) == 24
    assert json.loads((out / "manifest.json").read_text())["files"] == \
        json.loads((rendered / "manifest.json").read_text())["files"]
    # resume on the cluster: the workers cannot see the folder; only the deleted files are rendered
    (out / "T1/B/images/e055_t090.exr").unlink()
    (out / "T15/A/truth/stderr.exr").unlink()
    _, res = RJ.render_dataset(rig, out, executor=DaskExecutor(client=cluster), progress=False)
    assert [(r.texture, r.distance, r.rendered, r.truth) for r in res if r.rendered or r.truth] == \
        [("T1", "B", 1, 0), ("T15", "A", 0, 1)]
    assert hashes(out) == want


def test_dask_worker_killed_mid_run_gives_the_complete_dataset(rendered, rig, tmp_path, cluster):
    from pbrtex.executor import DaskExecutor

    marker = tmp_path / "killed"
    out = tmp_path / "killed-run"
    RJ.render_dataset(rig, out, executor=_KillOnce(DaskExecutor(client=cluster), str(marker)), progress=False)
    assert marker.is_file()                      # a worker process did die in a job
    assert not list(out.rglob(".*.part*"))       # and left no temporary file
    assert hashes(out) == hashes(rendered)
    datasets.load(out).verify()


def test_cli_scheduler(rig_path, rendered, tmp_path, cluster):
    out = tmp_path / "cli-dask"
    r = run_cli([rig_path, "--out", out, "--textures", "T1", "--quiet", "--scheduler", cluster.scheduler.address])
    assert r.exit_code == 0, r.output
    assert hashes(out) == {k: v for k, v in hashes(rendered).items() if k.startswith("T1/")}
    r = run_cli([rig_path, "--out", tmp_path / "blank", "--scheduler", " "])
    assert r.exit_code == 2 and "--scheduler" in r.output and not (tmp_path / "blank").exists()


DOUBLE = '''
from pbrtex.registry import register_effect

register_effect(name="double_exposure", options={"factor": 2.0},
                validate=lambda table, rig, ck: ck.number("double_exposure.factor", table.get("factor", 2.0), lo=0.0),
                describe=lambda f: f"double exposure (x{f:g})",
                image=lambda img, f, capture: img * f if capture.kind == "image" else img)
'''


def test_cli_plugin_effect_reaches_the_workers_and_the_manifest(rendered, tmp_path, monkeypatch):
    """``--plugin PATH`` loads an effect before the rig is read; its table is then valid, its image hook
    runs in the worker processes (the images are exactly twice those of the plain render: the seeds do not
    depend on the effects, and x2 is exact in float32), and the manifest records the plug-in."""
    from pbrtex import registry

    monkeypatch.setattr(registry, "_extra", list(registry._extra))
    plugin = tmp_path / "double_plugin.py"
    plugin.write_text(DOUBLE)
    rig_file = tmp_path / "double.toml"
    rig_file.write_text(TINY + "[double_exposure]\nfactor = 2.0\n")
    try:
        r = run_cli([rig_file, "--out", tmp_path / "no"])            # without the plug-in: an unknown table
        assert r.exit_code == 2 and "double_exposure: unknown table [double_exposure]" in r.output
        assert "registered: specular" in r.output and "--plugin" in r.output
        out = tmp_path / "double"
        r = run_cli([rig_file, "--out", out, "--textures", "T1", "--quiet", "--workers", "2", "--plugin", plugin])
        assert r.exit_code == 0, r.output
        assert "capture effects: double exposure (x2)" in r.output and "plug-ins:" in r.output
        m = io.read_json(out / "manifest.json")
        assert m["plugins"] == [str(plugin)]
        assert m["capture_effects"] == [{"name": "double_exposure", "method": "double exposure (x2)"}]
        assert m["config"]["double_exposure"] == 2.0
        imgs = [f["path"] for f in m["files"] if f["kind"] == "image"]
        assert imgs
        for rel in imgs:
            np.testing.assert_array_equal(io.read_exr(out / rel), 2 * io.read_exr(rendered / rel))
    finally:
        registry.CAPTURE_EFFECTS.unregister("double_exposure")
