"""pbrtex.executor (serial, local processes, dask) and the evaluation's texture jobs on them.

The evaluation must give the same bytes whatever runs its texture jobs: the tables of a run
on local processes and on a dask ``LocalCluster`` (loopback, 2 worker processes) are compared
with the in-process run, also when a worker process dies in the middle of a job (the job is
run again) — a job that kills its own worker the first time it runs, remembered by a marker
file.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import signal
import time
from pathlib import Path

import pytest

from pbrtex import datasets
from pbrtex import evaluation as ev
from pbrtex.evaluation import tables as tb
from pbrtex.executor import DaskExecutor, LocalExecutor, SerialExecutor, WorkerLost, make_executor

#: Experiments of the cross-executor checks: per-texture image and shape errors, truth, a
#: classification (client-side shared shapes, features per texture) and appendix A.
IDS = ["6.3.1", "6.3.2", "6.3.3", "truth.cps", "A.4.1", "6.4.1"]


# ------------------------------------------------------------------ job functions (picklable)

def square(x: int) -> int:
    return x * x


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError("job 3 is bad")
    return x


def die_once(marker: str, fn, job):
    """Kill this worker process the first time any job runs here with ``marker`` absent."""
    if not os.path.exists(marker):
        Path(marker).write_text("died once")
        os.kill(os.getpid(), signal.SIGKILL)
    return fn(job)


def block_after_the_failure(folder: str, x: int) -> int:
    """Job ``x`` of a run whose job 0 fails.  Job 0 leaves ``started-0`` and raises.  Another job that
    starts before job 0 did is an ordinary job (returns at once: the backend may run jobs in any order);
    one that starts after leaves ``late-x`` and holds its worker thread until the test writes
    ``release``, then leaves ``finished-x``.  So once job 0 has failed, at most one late job per
    worker thread can have started, and no thread is free to start another until the release."""
    d = Path(folder)
    if x == 0:
        (d / "started-0").write_text("")
        raise ValueError("job 0 is bad")
    if not (d / "started-0").exists():
        return x
    (d / f"late-{x}").write_text("")
    cap = time.monotonic() + 60.0      # not an assertion: a broken executor must not hang the test
    while not (d / "release").exists() and time.monotonic() < cap:
        time.sleep(0.01)
    (d / f"finished-{x}").write_text("")
    return x


def markers(folder: Path, kind: str) -> set[int]:
    return {int(p.name.split("-")[1]) for p in folder.glob(f"{kind}-*")}


def wait_until(cond, cap: float = 30.0) -> None:
    """Poll ``cond`` until true or ``cap`` seconds passed (no timing is asserted)."""
    end = time.monotonic() + cap
    while not cond() and time.monotonic() < end:
        time.sleep(0.05)


def _die_always(x: int) -> int:
    os.kill(os.getpid(), signal.SIGKILL)
    return x


# ------------------------------------------------------------------ the executors

@pytest.mark.parametrize("make", [SerialExecutor, lambda: LocalExecutor(2)], ids=["serial", "local"])
def test_map_returns_every_result_with_its_index(make):
    with make() as ex:
        ticks = []
        got = dict(ex.map(square, list(range(7)), progress=ticks.append))
    assert got == {i: i * i for i in range(7)}
    assert sum(ticks) == 7


@pytest.mark.parametrize("make", [SerialExecutor, lambda: LocalExecutor(2)], ids=["serial", "local"])
def test_first_failure_is_raised(make):
    with make() as ex, pytest.raises(ValueError, match="job 3 is bad"):
        dict(ex.map(fail_on_three, list(range(6))))


def test_local_failure_terminates_the_pool(tmp_path):
    """Job 0 fails while the 2 workers may hold late jobs (block_after_the_failure): the error reaches
    the client with the pool's processes gone (killed, not left to finish), so after the release no
    late job finishes and no queued job starts: at most one late job per worker, none finished."""
    before = set(mp.active_children())
    fn = functools.partial(block_after_the_failure, str(tmp_path))
    with pytest.raises(ValueError, match="job 0 is bad"):
        dict(LocalExecutor(2).map(fn, list(range(12))))
    # no pool process left (only the pool's: a dask nanny of another test's cluster may be starting a
    # worker process of its own meanwhile)
    def left() -> list:
        return [p for p in mp.active_children() if p not in before and not p.name.startswith("Dask")]

    # a killed process is gone once the OS has reaped it: poll (no timing is asserted)
    wait_until(lambda: not left())
    assert left() == []
    (tmp_path / "release").write_text("")
    assert len(markers(tmp_path, "late")) <= 2, sorted(markers(tmp_path, "late"))
    assert markers(tmp_path, "finished") == set()


def test_local_worker_death_reruns_the_unfinished_jobs(tmp_path):
    marker = str(tmp_path / "died")
    fn = functools.partial(die_once, marker, square)
    got = dict(LocalExecutor(2).map(fn, list(range(5))))
    assert Path(marker).is_file()  # a worker did die
    assert got == {i: i * i for i in range(5)}


def test_local_worker_that_always_dies_gives_up():
    with pytest.raises(WorkerLost):
        dict(LocalExecutor(2, max_restarts=0).map(_die_always, [1, 2]))


def test_make_executor_choices():
    assert isinstance(make_executor(1), SerialExecutor)
    ex = make_executor(3)
    assert isinstance(ex, LocalExecutor) and ex.slots == 3
    with pytest.raises(ValueError, match="workers"):
        make_executor(0)
    with pytest.raises(ValueError, match="cannot connect"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=1)


# ------------------------------------------------------------------ the evaluation on them

def _tables(results) -> dict[str, tuple[str, str]]:
    return {n: (tb.to_csv(t), tb.to_markdown(t)) for n, t in ev.collect_tables(results).items()}


@pytest.fixture(scope="module")
def serial_run(exact_dataset):
    ds = datasets.load(exact_dataset)
    res = ev.run(ds, IDS, config={"figure_textures": []})
    return ds, _tables(res), [m for r in res.values() for m in r.skipped]


def test_local_processes_give_the_same_tables(serial_run):
    ds, want, skipped = serial_run
    res = ev.run(ds, IDS, config={"figure_textures": []}, executor=LocalExecutor(2))
    assert _tables(res) == want
    assert [m for r in res.values() for m in r.skipped] == skipped


def test_combining_needs_no_image_and_no_photometric_stereo(exact_dataset, monkeypatch):
    """After the texture jobs the experiments only combine: with figures off they read no image
    and solve no CPS (everything per texture was done in the jobs)."""
    from pbrtex import cps, io

    ds = datasets.load(exact_dataset)
    ctx = ev.Context(dataset=ds, config=ev.make_config({"figure_textures": []}), experiments=tuple(ev.EXPERIMENTS))
    ev._texture_stages(ctx, SerialExecutor())

    def forbidden(*a, **k):
        raise AssertionError("per-texture work in the combining stage")

    monkeypatch.setattr(cps, "solve", forbidden)
    monkeypatch.setattr(io, "read_exr", forbidden)
    for eid in ev.EXPERIMENTS:
        assert ev.EXPERIMENTS[eid].run(ctx).tables


def test_once_per_run_notes_are_logged_once(exact_dataset):
    """A note a serial evaluation logs once per run (rendered predictions switched off; the ideal model
    of a dataset without rho_normal) is logged once, not once per texture job that meets it."""
    ds = datasets.load(exact_dataset)
    assert len(ds.textures) > 1
    msgs: list[str] = []
    ev.run(ds, ["6.3.2", "6.3.4", "A.4.1", "6.4.1"], config={"render_prediction": False, "figure_textures": []},
           logger=msgs.append, executor=SerialExecutor())
    assert msgs.count("rendered predictions disabled (config render_prediction.enabled = false)") == 1
    assert sum("no rho_normal truth map" in m for m in msgs) == 1


def test_dask_cluster_gives_the_same_tables(serial_run, cluster):
    ds, want, skipped = serial_run
    res = ev.run(ds, IDS, config={"figure_textures": []}, executor=DaskExecutor(client=cluster))
    assert _tables(res) == want
    assert [m for r in res.values() for m in r.skipped] == skipped


class _DyingDask(DaskExecutor):
    """The dask executor with every job wrapped in :func:`die_once`."""

    def __init__(self, marker: str, client) -> None:
        super().__init__(client=client)
        self.marker = marker

    def map(self, fn, jobs, *, progress=None):
        return super().map(functools.partial(die_once, self.marker, fn), jobs, progress=progress)


def test_dask_job_whose_worker_dies_is_rerun(serial_run, cluster, tmp_path):
    ds, want, _ = serial_run
    marker = str(tmp_path / "died")
    res = ev.run(ds, IDS, config={"figure_textures": []}, executor=_DyingDask(marker, cluster))
    assert Path(marker).is_file()  # one worker was killed mid-run
    assert _tables(res) == want


def _queued_on_workers(client) -> int:
    """Tasks of DaskExecutor.map (keys ``job-…``) that the workers hold but are not running."""
    def queued(dask_worker):
        return sum(1 for k, ts in dask_worker.state.tasks.items()
                   if str(k).startswith("job-") and ts.state in ("waiting", "ready", "constrained", "fetch", "flight"))
    return sum(client.run(queued).values())


def test_dask_map_raises_the_job_error_and_cancels(cluster, tmp_path):
    """2 single-thread workers, up to 4 jobs in flight.  Job 0 fails while late jobs hold the worker
    threads (block_after_the_failure): the error cancels the jobs in flight, so once the workers have
    dropped them and the late jobs are released, no queued job runs: at most one late job per worker
    thread ever started (without the cancel the queued in-flight jobs would run after the release)."""
    ex = DaskExecutor(client=cluster)
    assert ex.slots == 2
    fn = functools.partial(block_after_the_failure, str(tmp_path))
    with pytest.raises(ValueError, match="job 0 is bad"):
        dict(ex.map(fn, list(range(12))))
    wait_until(lambda: _queued_on_workers(cluster) == 0)
    (tmp_path / "release").write_text("")
    wait_until(lambda: not any(cluster.processing().values()) and _queued_on_workers(cluster) == 0
               and markers(tmp_path, "finished") == markers(tmp_path, "late"))
    late = markers(tmp_path, "late")
    assert len(late) <= 2, sorted(late)
    assert markers(tmp_path, "finished") == late                           # released, and done
    assert dict(ex.map(square, [2, 3])) == {0: 4, 1: 9}                     # still usable afterwards


def test_cli_workers_and_scheduler_options(tmp_path, exact_dataset_ab):
    from click.testing import CliRunner

    from pbrtex.cli import main

    outs = {}
    for w in ("1", "2"):
        out = tmp_path / f"w{w}"
        res = CliRunner().invoke(main, ["evaluate", str(exact_dataset_ab), "--out", str(out), "-e", "6.3.1,6.3.2",
                                        "-q", "--no-figures", "--workers", w])
        assert res.exit_code == 0, res.output
        outs[w] = {p.name: p.read_bytes() for p in out.iterdir() if p.suffix in (".csv", ".md")}
    assert outs["1"] == outs["2"] and "table_6_1.csv" in outs["1"]
    res = CliRunner().invoke(main, ["evaluate", str(exact_dataset_ab), "--out", str(tmp_path / "d"), "-e", "6.3.1",
                                    "-q", "--scheduler", " "])
    assert res.exit_code == 2 and "--scheduler" in res.output
