"""The recognition's rendered references as render jobs of their own (issue 19).

The recognition experiments (the render case of Tables 6.7 / 6.8) and appendix A (the rendered
model) declare the rendered images their texture stages will ask for
(:func:`pbrtex.evaluation.recognition.protocol.reference_requests`,
:func:`pbrtex.evaluation.recognition.appendix.model_requests`), so that with ``render_prediction.jobs
= "split"`` the render jobs render them.  Oracles: the counts of the protocol (4 reference and 8
training tilts per class and pair, 12 model tilts in appendix A), the set of images the texture
stages ask for (instrumented) against the set the render jobs rendered, and the tables of the
schedule without render jobs (``jobs = "texture"``), byte for byte.
"""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import cache, datasets, predict
from pbrtex import evaluation as ev
from pbrtex.conventions import light_vector
from pbrtex.evaluation import rendered, runner
from pbrtex.evaluation import tables as tb
from pbrtex.evaluation.recognition import appendix, protocol
from pbrtex.executor import SerialExecutor

#: 6.4.1 / 6.4.2 (render case B -> B, the same references), 6.4.3 (A -> B), A.4.1 (A's rendered model).
IDS = ["6.4.1", "6.4.2", "6.4.3", "A.4.1"]


def _cfg(jobs: str, **extra) -> dict:
    return {"figure_textures": [], "render_prediction": {"jobs": jobs}, **extra}


def _tables(results) -> dict[str, tuple[str, str]]:
    return {n: (tb.to_csv(t), tb.to_markdown(t)) for n, t in ev.collect_tables(results).items()}


class Watch:
    """Where each rendered prediction is rendered ("render": a render job, "texture": a texture job,
    "client") and which image keys the texture jobs and the client ask for."""

    def __init__(self, monkeypatch) -> None:
        self.renders: list[tuple[str, tuple]] = []
        self.asked: list[tuple] = []
        self.state = "client"
        self.jobs: dict[str, int] = {}
        orig_predict, orig_image = predict.RenderedPredictor.predict, rendered.rendered_image
        watch = self

        def counted(pr, light, seed):
            watch.renders.append((watch.state, tuple(float(x) for x in light)))
            return orig_predict(pr, light, seed)

        def asked(ctx, texture, near, far, light):
            if watch.state != "render":
                watch.asked.append(rendered.image_key(texture, near, far, light))
            return orig_image(ctx, texture, near, far, light)

        def tagged(name, fn):
            def run(job):
                watch.state = name
                watch.jobs[name] = watch.jobs.get(name, 0) + 1
                try:
                    out = fn(job)
                    if name == "render":  # the keys this render job rendered
                        pl = job.planned
                        watch.planned.extend(rendered.image_key(pl.texture, pl.near, pl.far, L) for L in pl.lights)
                    return out
                finally:
                    watch.state = "client"
            run.__name__ = fn.__name__
            return run

        self.planned: list[tuple] = []
        monkeypatch.setattr(predict.RenderedPredictor, "predict", counted)
        monkeypatch.setattr(rendered, "rendered_image", asked)
        monkeypatch.setattr(runner, "texture_job", tagged("texture", runner.texture_job))
        monkeypatch.setattr(runner, "render_job", tagged("render", runner.render_job))


@pytest.fixture(scope="module")
def inline(exact_dataset):
    """The tables and messages of the schedule without render jobs (every image rendered where asked)."""
    ds = datasets.load(exact_dataset)
    res = ev.run(ds, IDS, config=_cfg("texture"), executor=SerialExecutor())
    tables = _tables(res)
    assert "render_texture" in tables["table_6_7"][0] and "table_A_1_render" in tables
    return ds, tables, [m for r in res.values() for m in r.skipped]


def _oracle_lights(ds, t: str) -> dict[tuple[str, str], set[tuple[float, ...]]]:
    """Per (near, far), the lights of the protocol, worked out from the dataset and the defaults: at
    B's test elevation the reference tilts (B's reference images) and the thesis' 8 training tilts
    0, 45, ..., 315; appendix A at A's test elevation: the 12 model tilts 0, 30, ..., 330 shifted by 15
    (a virtual model: every test tilt at A is a model tilt)."""
    def lights(tilts, e):
        return {tuple(float(x) for x in light_vector(np.radians(a), np.radians(e))) for a in tilts}

    eb = {e for e, _ in ds.images(t, "B", "test")}
    ea = {e for e, _ in ds.images(t, "A", "test")}
    assert len(eb) == len(ea) == 1
    refs = sorted({tilt for _, tilt in ds.images(t, "B", "reference")})
    assert len(refs) == 4 and not set(refs) & set(range(0, 360, 45))
    assert {tilt % 30 for _, tilt in ds.images(t, "A", "test")} == {0}
    rec = lights([*refs, *range(0, 360, 45)], eb.pop())
    return {("B", "B"): rec, ("A", "B"): rec, ("A", "A"): lights(range(15, 360, 30), ea.pop())}


def test_render_jobs_cover_what_the_recognition_asks(inline, monkeypatch, tmp_path):
    """With the split schedule no recognition stage renders: every rendered reference, training image
    and model image was rendered by a render job, each once, and each asked for; same tables."""
    ds, want, skipped = inline
    w = Watch(monkeypatch)
    res = ev.run(ds, IDS, config=_cfg("split"), executor=SerialExecutor(),
                 cache=cache.open_cache(tmp_path / "store"))
    assert [s for s, _ in w.renders if s != "render"] == []
    per_pair: dict[tuple[str, str, str], set] = {}
    for key in w.planned:
        per_pair.setdefault(key[1:4], set()).add(key[4])
    oracle = {(t, *p): v for t in ds.textures for p, v in _oracle_lights(ds, t).items()}
    assert {k: len(v) for k, v in per_pair.items()} == {k: 12 for k in oracle}
    assert per_pair == oracle                              # the protocol's lights, bit for bit
    assert len(w.planned) == len(set(w.planned)) == len(w.renders) == 36 * len(ds.textures)
    assert set(w.asked) == set(w.planned)                  # nothing asked unplanned, nothing planned unused
    assert w.jobs["render"] == 3 * len(ds.textures)        # one job per (texture, near, far)
    assert _tables(res) == want
    assert [m for r in res.values() for m in r.skipped] == skipped

    # a second run finds the features in the store: the providers declare nothing, no render job
    ctx = ev.Context(dataset=ds, config=ev.make_config(_cfg("split")), textures=list(ds.textures),
                     experiments=tuple(IDS), store=cache.open_cache(tmp_path / "store"))
    cold = ev.Context(dataset=ds, config=ev.make_config(_cfg("split")), textures=list(ds.textures),
                      experiments=tuple(IDS))
    t0 = ds.textures[0]
    assert protocol.reference_requests(ctx, t0) == []
    assert len(protocol.reference_requests(cold, t0)) == 2     # (B, B) and (A, B) of "ren"
    assert [r[:3] for r in appendix.model_requests(cold, t0)] == [("ren", "A", "A")]
    assert rendered.plan(ctx, ds.textures) == []


def test_split_schedule_without_the_providers_gives_the_same_tables(inline, monkeypatch):
    """Without the recognition's providers (their images rendered in the texture stages) the split
    schedule gives the same tables: the providers change where the images are rendered, not what."""
    ds, want, skipped = inline
    monkeypatch.setattr(rendered, "REQUESTS", [p for p in rendered.REQUESTS
                                               if p not in (protocol.reference_requests, appendix.model_requests)])
    w = Watch(monkeypatch)
    res = ev.run(ds, IDS, config=_cfg("split"), executor=SerialExecutor())
    assert "render" not in w.jobs and len([s for s, _ in w.renders if s == "texture"]) == 36 * len(ds.textures)
    assert _tables(res) == want


def test_only_selected_experiments_declare(exact_dataset):
    """The providers declare for the run's experiments only: none of them, nothing; 6.4.3 alone, its
    pair A -> B; A.4.1 alone, the rendered model at A."""
    ds = datasets.load(exact_dataset)
    t0 = ds.textures[0]

    def asks(ids):
        ctx = ev.Context(dataset=ds, config=ev.make_config(_cfg("split")), textures=list(ds.textures),
                         experiments=tuple(ids))
        return [r[:3] for r in protocol.reference_requests(ctx, t0) + appendix.model_requests(ctx, t0)]

    assert asks(["6.3.2"]) == []
    assert asks(["6.4.3"]) == [("ren", "A", "B")]
    assert asks(["6.4.2"]) == [("ren", "B", "B")]
    assert asks(["A.4.2"]) == [("ren", "A", "A")]
    no_render = ev.Context(dataset=ds, config=ev.make_config({"render_prediction": False}),
                           textures=list(ds.textures), experiments=tuple(IDS))
    assert protocol.reference_requests(no_render, t0) == appendix.model_requests(no_render, t0) == []


@pytest.mark.parametrize("extra", [
    {"recognition": {"subimage_size": 400}},            # larger than the test images: the setup fails
    {"appendix": {"model": "captured"}},                # the default rig has no captured model: the plan fails
])
def test_providers_leave_bad_data_to_the_stage(exact_dataset, extra):
    """A provider meeting bad data declares nothing and raises nothing; the stage reports it."""
    ds = datasets.load(exact_dataset)
    ctx = ev.Context(dataset=ds, config=ev.make_config(_cfg("split", **extra)), textures=list(ds.textures),
                     experiments=tuple(IDS))
    t0 = ds.textures[0]
    if "recognition" in extra:
        assert protocol.reference_requests(ctx, t0) == []
        assert [r[:3] for r in appendix.model_requests(ctx, t0)] == [("ren", "A", "A")]
    else:
        assert appendix.model_requests(ctx, t0) == []
        assert len(protocol.reference_requests(ctx, t0)) == 2
