"""Surface recoveries of the rendered prediction (pbrtex.registry.SURFACE_METHODS,
``config["render_prediction"]["height_method"]``).

The option must choose what is rendered: the rendered prediction of the evaluation under
``height_method = "shadowfit"`` is the image of the shadow-consistent surface rendered directly with
the library (:func:`pbrtex.predict.rendered_predictor` of
:func:`pbrtex.shadowfit.shadow_consistent_surface`), bit for bit, and not the Poisson surface's; a
plug-in recovery registered from outside the package is what the evaluation renders; the cache keeps
the recoveries apart (a store warmed by one does not serve the other); an unknown name stops before
any work with the registered names.
"""

from __future__ import annotations

import numpy as np
import pytest

from pbrtex import cache as C
from pbrtex import datasets, predict, registry, shadowfit, surface
from pbrtex import evaluation as ev
from pbrtex.conventions import light_vector
from pbrtex.evaluation import rendered
from pbrtex.evaluation import tables as tb
from pbrtex.evaluation.context import Context
from pbrtex.executor import SerialExecutor

pytestmark = pytest.mark.usefixtures("llvm")

BASE = {"figure_textures": [], "render_prediction": {"jobs": "texture"}}
T, NEAR, FAR = "T3", "A", "B"  # the fixture's rough texture


def _cfg(method: str) -> dict:
    return ev.make_config({**BASE, "render_prediction": {**BASE["render_prediction"], "height_method": method}})


@pytest.fixture(scope="module")
def ds(exact_dataset):
    return datasets.load(exact_dataset)


def _direct(ctx: Context, recovered: surface.RecoveredSurface, light: np.ndarray) -> np.ndarray:
    """The rendered prediction of ``recovered`` made with the library alone (the options the evaluation
    passes: its defaults), for ``light``."""
    o, p = ctx.config["render_prediction"], ctx.config["predict"]
    res = ctx.cps(T, NEAR)
    pr = predict.rendered_predictor(
        res, ctx.ratio(T, NEAR, FAR), rendered.near_view(ctx, T, NEAR), recovered=recovered, detrend=o["detrend"], mesh=o["mesh"],
        subdivision=o["subdivision"], spp=int(o["spp"]), sampler=o["sampler"], integrator=o["integrator"],
        max_depth=o["max_depth"], irradiance=float(np.pi * ctx.white_radiance),
        min_coverage=float(p.get("min_coverage", 0.5)), border=o["border"], psf=p.get("psf"), variant=o["variant"])
    return pr.predict(light, rendered.seed(ctx, T, NEAR, FAR, light))


def _steep(result, footprint):
    """A plug-in recovery: the Poisson heights times 10 (steep enough to cast shadows at 55°)."""
    s = surface.from_cps(result, footprint, "poisson")
    return surface.RecoveredSurface(height=10.0 * s.height, albedo=s.albedo, valid=s.valid, footprint=s.footprint,
                                    method="steep", n_components=s.n_components)


@pytest.fixture
def steep():
    calls: list[tuple[tuple[int, int], float]] = []

    def fn(result, footprint):
        calls.append((result.p.shape, footprint))
        return _steep(result, footprint)

    registry.register_surface("steep_test", fn, description="Poisson heights x 10 (test)")
    yield calls
    registry.SURFACE_METHODS.unregister("steep_test")


def test_shadowfit_option_renders_the_shadow_consistent_surface(ds):
    L = light_vector(np.radians(30.0), np.radians(55.0))
    ctx = Context(dataset=ds, config=_cfg("shadowfit"))
    res = ctx.cps(T, NEAR)
    fitted = shadowfit.shadow_consistent_surface(None, res.lights, res, ds.footprint(T, NEAR))
    np.testing.assert_array_equal(rendered.rendered_image(ctx, T, NEAR, FAR, L), _direct(ctx, fitted, L))


def test_a_plugin_recovery_is_what_is_rendered(ds, steep):
    """A recovery registered from outside the package is rendered, and it is not the default's."""
    L = light_vector(np.radians(120.0), np.radians(55.0))
    ctx = Context(dataset=ds, config=_cfg("steep_test"))
    got = rendered.rendered_image(ctx, T, NEAR, FAR, L)
    res = ctx.cps(T, NEAR)
    assert steep == [(res.p.shape, ds.footprint(T, NEAR))]
    np.testing.assert_array_equal(got, _direct(ctx, _steep(res, ds.footprint(T, NEAR)), L))
    plain = rendered.rendered_image(Context(dataset=ds, config=_cfg("poisson")), T, NEAR, FAR, L)
    np.testing.assert_array_equal(plain, _direct(ctx, surface.from_cps(res, ds.footprint(T, NEAR), "poisson"), L))
    both = np.isfinite(plain).all(-1) & np.isfinite(got).all(-1)
    assert both.mean() > 0.5 and np.abs(plain - got)[both].max() > 1e-3  # the heights reach the image


def test_the_store_keeps_recoveries_apart(ds, tmp_path, steep):
    """A store warmed with the Poisson surface's renders serves none of another recovery's: the run
    through it gives the tables of an uncached run, and they differ from Poisson's."""
    store = C.Cache(tmp_path / "c")
    ids = ["6.3.2"]

    def tables(method, cache):
        res = ev.run(ds, ids, config={**BASE, "render_prediction": {**BASE["render_prediction"],
                                                                    "height_method": method}},
                     executor=SerialExecutor(), cache=cache)
        return {n: tb.to_csv(t) for n, t in ev.collect_tables(res).items()}

    poisson = tables("poisson", store)
    cached = tables("steep_test", store)
    assert cached == tables("steep_test", C.NullCache())
    assert cached["table_6_1_detail"] != poisson["table_6_1_detail"]
    entries = {p.parent.parent.name for p in (tmp_path / "c").rglob("*.pkl")}
    assert {"recovered", "ren_image"} <= entries


def test_unknown_recovery_is_refused_before_any_work(ds):
    with pytest.raises(ev.EvaluationError, match=r"'shadowfi' is not a registered surface recovery; registered: "
                                                 r"poisson, frankot_chellappa, shadowfit"):
        ev.make_config({"render_prediction": {"height_method": "shadowfi"}})
    assert {"poisson", "frankot_chellappa", "shadowfit"} <= set(registry.SURFACE_METHODS.names())
