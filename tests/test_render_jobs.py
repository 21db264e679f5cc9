"""Rendered predictions as executor jobs of their own (pbrtex.evaluation.runner.render_stages) and the
Monte Carlo noise estimate behind ``render_prediction.spp = "auto"`` (pbrtex.evaluation.rendered).

The split schedule must give the bytes of the earlier one (rendered predictions inside the texture
jobs, ``jobs = "texture"``, in this process) on local processes; the store's entries must spare the
render jobs of a second run; a render job that fails for a reason other than its data names its
texture.  The noise estimate is checked against closed forms (a hand-worked pair, the variance of a
mean of uniform and Bernoulli draws).
"""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import cache, datasets, predict
from pbrtex import evaluation as ev
from pbrtex.evaluation import rendered, runner
from pbrtex.evaluation import tables as tb
from pbrtex.executor import LocalExecutor, SerialExecutor

#: Experiments with rendered predictions: image errors A->B (and their shapes), 6.3.3's shapes,
#: appendix A's rendered models, the recognition's render case.
IDS = ["6.3.2", "6.3.3", "A.4.1", "6.4.1"]


def _tables(results) -> dict[str, tuple[str, str]]:
    return {n: (tb.to_csv(t), tb.to_markdown(t)) for n, t in ev.collect_tables(results).items()}


def _cfg(jobs: str, **render) -> dict:
    return {"figure_textures": [], "render_prediction": {"jobs": jobs, **render}}


class CountingSerial(SerialExecutor):
    """The serial executor, counting the jobs of each job function."""

    def __init__(self) -> None:
        self.jobs: dict[str, int] = {}

    def map(self, fn, jobs, *, progress=None):
        self.jobs[fn.__name__] = self.jobs.get(fn.__name__, 0) + len(jobs)
        return super().map(fn, jobs, progress=progress)


@pytest.fixture(scope="module")
def old_schedule(exact_dataset):
    """The tables of the earlier schedule (rendered predictions inside the texture jobs), serially."""
    ds = datasets.load(exact_dataset)
    res = ev.run(ds, IDS, config=_cfg("texture"), executor=SerialExecutor())
    assert any("ren" in c for c in ev.collect_tables(res)["table_6_1_detail"].frame["comparison"])
    return ds, _tables(res), [m for r in res.values() for m in r.skipped]


def test_split_schedule_on_local_processes_gives_the_serial_tables(old_schedule):
    ds, want, skipped = old_schedule
    res = ev.run(ds, IDS, config=_cfg("split"), executor=LocalExecutor(2))
    assert _tables(res) == want
    assert [m for r in res.values() for m in r.skipped] == skipped


def test_render_jobs_cover_what_the_image_errors_ask(old_schedule, monkeypatch):
    """With the split schedule the texture jobs of the image errors render nothing: every image they
    use was rendered by a render job (one per texture and (near, far) pair), and none twice."""
    ds, want, _ = old_schedule
    where: list[str] = []
    state = {"in": "client"}
    orig_predict = predict.RenderedPredictor.predict
    orig_texture_job, orig_render_job = runner.texture_job, runner.render_job

    def counted(self, light, seed):
        where.append(state["in"])
        return orig_predict(self, light, seed)

    def tagged(name, fn):
        def run(job):
            state["in"] = name
            try:
                return fn(job)
            finally:
                state["in"] = "client"
        run.__name__ = fn.__name__
        return run

    monkeypatch.setattr(predict.RenderedPredictor, "predict", counted)
    monkeypatch.setattr(runner, "texture_job", tagged("texture", orig_texture_job))
    monkeypatch.setattr(runner, "render_job", tagged("render", orig_render_job))
    ex = CountingSerial()
    res = ev.run(ds, ["6.3.2"], config=_cfg("split"), executor=ex)
    n_tex = len(ds.textures)
    # every far test light and every far photometric light (the shape's) once per texture
    want_renders = sum(len({tuple(ds.light(t, "B", tilt, e)) for e, tilt in
                            ds.images(t, "B", "test") + ds.images(t, "B", "photometric")}) for t in ds.textures)
    assert ex.jobs["render_job"] == n_tex                 # one (A, B) pair per texture
    assert where.count("texture") == 0
    assert where.count("render") == want_renders == len(where)
    old = ev.run(ds, ["6.3.2"], config=_cfg("texture"), executor=SerialExecutor())
    assert _tables(res) == _tables(old)


def test_cache_hits_skip_the_render_jobs(exact_dataset, tmp_path):
    ds = datasets.load(exact_dataset)
    store = cache.open_cache(tmp_path / "cache")
    first, second, changed = CountingSerial(), CountingSerial(), CountingSerial()
    a = ev.run(ds, IDS, config=_cfg("split"), executor=first, cache=store)
    b = ev.run(ds, IDS, config=_cfg("split"), executor=second, cache=cache.open_cache(tmp_path / "cache"))
    assert first.jobs["render_job"] >= len(ds.textures)
    assert "render_job" not in second.jobs                # every rendered prediction was stored
    assert _tables(a) == _tables(b)
    ev.run(ds, ["6.3.2"], config=_cfg("split", spp=4), executor=changed, cache=cache.open_cache(tmp_path / "cache"))
    assert changed.jobs["render_job"] == len(ds.textures)  # another spp: other images, rendered again


def test_a_failing_render_job_names_its_texture(exact_dataset, monkeypatch):
    ds = datasets.load(exact_dataset)

    def broken(self, light, seed):
        raise RuntimeError("renderer exploded")

    monkeypatch.setattr(predict.RenderedPredictor, "predict", broken)
    t0 = ds.textures[0]
    with pytest.raises(runner.RenderJobError, match=rf"texture {t0} \(A -> B\): RuntimeError: renderer exploded"):
        ev.run(ds, ["6.3.2"], config=_cfg("split"), executor=SerialExecutor())


def test_config_of_the_render_jobs_and_spp():
    assert ev.make_config({})["render_prediction"]["jobs"] == "split"
    assert ev.make_config({})["render_prediction"]["spp"] == 16           # the default is unchanged
    assert ev.make_config({"render_prediction": {"spp": "auto"}})["render_prediction"]["spp"] == "auto"
    with pytest.raises(ev.EvaluationError, match=r"render_prediction.*spp.*'auto'"):
        ev.make_config({"render_prediction": {"spp": "many"}})
    with pytest.raises(ev.EvaluationError, match="render_prediction.*jobs"):
        ev.make_config({"render_prediction": {"jobs": "dask"}})
    with pytest.raises(ev.EvaluationError, match="render_prediction.*noise_fraction"):
        ev.make_config({"render_prediction": {"noise_fraction": 0}})
    with pytest.raises(ev.EvaluationError, match="render_prediction.*camera_samples"):
        ev.make_config({"render_prediction": {"camera_samples": "each"}})


@pytest.mark.parametrize("mode, seeds", [("shared", 1), ("per_light", 3)])
def test_camera_samples_of_the_rendered_predictions(mode, seeds):
    from types import SimpleNamespace

    from pbrtex.evaluation import rendered

    ctx = SimpleNamespace(config=ev.make_config({"render_prediction": {"camera_samples": mode}}))
    lights = [np.array([np.cos(t), np.sin(t), 1.0]) / np.sqrt(2) for t in (0.1, 1.0, 2.0)]
    got = {rendered.seed(ctx, "T1", "A", "B", L) for L in lights}
    assert len(got) == seeds
    assert rendered.seed(ctx, "T1", "A", "B", lights[0]) != rendered.seed(ctx, "T1", "A", "C", lights[0])


# ------------------------------------------------------------------ the noise estimate

def test_noise_of_a_hand_worked_pair():
    a = np.zeros((1, 1, 3))
    b = np.array([[[2.0, 0.0, 0.0]]])
    # per channel variance of {0, 2} (ddof 1) is 2, of {0, 0} is 0: ΔE² between the two renders / 2
    assert rendered.mc_variance(np.stack([a, b])).tolist() == [[[2.0, 0.0, 0.0]]]
    assert rendered.mc_noise_ms(np.stack([a, b])) == 2.0
    with pytest.raises(ValueError, match="at least 2"):
        rendered.mc_variance(a[None])
    with pytest.raises(ValueError, match="k, H, W, 3"):
        rendered.mc_noise_ms(np.zeros((2, 4, 4)))


@pytest.mark.parametrize("draw, var1", [
    (lambda rng, size: rng.random(size), 1.0 / 12.0),                   # uniform on [0, 1)
    (lambda rng, size: (rng.random(size) < 0.3).astype(float), 0.21),   # Bernoulli(0.3): p (1 - p)
])
def test_noise_of_a_known_sampler(draw, var1):
    """Each "render" is the mean of n draws per pixel and channel: its variance is var1 / n (closed
    form); mc_noise_ms of k independent renders estimates 3 var1 / n (three channels).  With 2 renders
    of 100 x 100 pixels the estimate's relative standard error is about sqrt(2 / 30000) = 0.8 %: the
    5 % bound is over 6 standard errors."""
    rng = np.random.default_rng(7)
    n, k = 16, 2
    renders = draw(rng, (k, n, 100, 100, 3)).mean(axis=1)
    want = 3 * var1 / n
    assert abs(rendered.mc_noise_ms(renders) - want) < 0.05 * want
    with_nan = renders.copy()
    with_nan[0, :50] = np.nan                                           # pixels missing in one render are left out
    assert abs(rendered.mc_noise_ms(with_nan) - want) < 0.08 * want


def test_spp_for_noise_hand_worked():
    # noise 2 ΔE² at 4 spp, error 4 ΔE², RMS fraction 0.1: 2 * 4 / s <= 0.01 * 4  =>  s >= 200
    assert rendered.spp_for_noise(2.0, 4, 4.0, 0.1, 256) == 200
    assert rendered.spp_for_noise(2.0, 4, 4.0, 0.1, 128) == 128          # capped
    assert rendered.spp_for_noise(2.0, 4, 4.0, 100.0, 256) == 1          # noise far below the error
    assert rendered.spp_for_noise(2.0, 4, 0.0, 0.1, 64) == 64            # no error to compare with
    # with variance ∝ spp^-2: 2 * (4 / s)^2 <= 0.04  =>  s >= 4 sqrt(50) = 28.28
    assert rendered.spp_for_noise(2.0, 4, 4.0, 0.1, 256, exponent=2.0) == 29
    with pytest.raises(ValueError, match="fraction"):
        rendered.spp_for_noise(2.0, 4, 4.0, 0.0, 64)


def test_noise_exponent_hand_worked():
    assert rendered.noise_exponent(1.6, 0.1, 4) == pytest.approx(2.0)     # 16x less noise at 4x the spp
    assert rendered.noise_exponent(1.0, 0.25, 4) == pytest.approx(1.0)    # independent samples
    assert rendered.noise_exponent(1.0, 1.0, 4) == 1.0                    # clipped: never below 1/spp
    assert rendered.noise_exponent(1.0, 1e-9, 4) == 2.0                   # clipped: at most spp^-2
    assert rendered.noise_exponent(0.0, 0.0, 4) == 1.0                    # nothing measured: conservative


def test_auto_spp_limits(exact_dataset):
    """spp = auto on a real pair: a generous fraction gives 1 sample, a strict one the cap."""
    ds = datasets.load(exact_dataset)
    t = ds.textures[0]
    got = {}
    for frac in (1e6, 1e-6):
        cfg = ev.make_config({"render_prediction": {"spp": "auto", "noise_fraction": frac, "max_spp": 48}})
        ctx = ev.Context(dataset=ds, config=cfg, textures=list(ds.textures))
        got[frac] = rendered.auto_spp(ctx, t, "A", "B")
    assert got == {1e6: 1, 1e-6: 48}


# ------------------------------------------------------------------ one local pool for both phases

def worker_pid(_x: int) -> int:
    import os
    import time

    time.sleep(0.05)
    return os.getpid()


def test_a_session_keeps_one_local_pool_for_several_maps():
    """Within ``Executor.session`` the render jobs and the texture jobs share the workers: two maps on
    2 workers see at most 2 processes (without the session each map starts its own)."""
    import os

    ex = LocalExecutor(2)
    with ex.session():
        first = set(dict(ex.map(worker_pid, list(range(6)))).values())
        second = set(dict(ex.map(worker_pid, list(range(6)))).values())
    assert os.getpid() not in first | second
    assert len(first | second) <= 2
    assert sorted(dict(ex.map(worker_pid, [0, 1])).keys()) == [0, 1]   # still usable after the session
