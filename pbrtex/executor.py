"""Running independent, picklable jobs: in this process, in local worker processes, or on a
dask.distributed cluster, behind one small interface.

A command that splits its work into independent jobs (``pbrtex evaluate``: one per texture;
``pbrtex render``: one per texture and distance) runs them through an :class:`Executor`::

    with make_executor(workers=2, scheduler=None) as ex:
        for i, result in ex.map(run_job, jobs, progress=bar.update):
            ...            # (index into jobs, what run_job(jobs[i]) returned), as jobs complete

Contract
--------
* ``fn`` is a module-level function and every job is picklable (e.g. a frozen dataclass of
  plain values and arrays): the same ``fn(job)`` runs in this process, in a spawned local
  process or on a dask worker, and must return the same value there.
* Jobs do not write files.  They return what the client writes (table rows, arrays, the
  bytes of encoded files), and the client writes it atomically (:mod:`pbrtex.io`), so
  workers need no shared filesystem with the client and a job that dies leaves no partial
  file.  A job needing input files carries them (e.g. :func:`pbrtex.datasets.pack`).
* :meth:`Executor.map` yields ``(index, result)`` in completion order, whatever the
  backend; a caller that needs an order sorts by index.  Results must be a deterministic
  function of the job, so that outputs do not depend on the backend, the number of workers
  or the order in which jobs finish.
* The first job that raises stops the run: pending jobs are cancelled, running ones stopped
  (local worker processes terminated, dask futures cancelled) and the job's exception is
  raised in the client.  Ctrl-C (``KeyboardInterrupt``) and leaving the loop early (closing
  the generator) do the same.
* A job whose worker process dies (killed, out of memory) is run again: dask reschedules it
  on another worker (up to ``distributed.scheduler.allowed-failures`` times, default 3); the
  local pool is restarted and its unfinished jobs submitted again, at most ``max_restarts``
  times.  A job that raises is not retried (its error is deterministic).
* ``progress(1)`` is called in the client each time a job completes.

Backends (:func:`make_executor`): :class:`SerialExecutor` (``workers=1``: in this process, in
order), :class:`LocalExecutor` (a pool of ``workers`` spawned processes; the default, no
set-up) and :class:`DaskExecutor` (``scheduler="tcp://host:port"``: a running dask cluster,
see README "Running on a dask cluster").
"""

from __future__ import annotations

import contextlib
import os
import uuid
from abc import ABC, abstractmethod
from typing import Any, Callable, Iterator, Sequence, TypeVar

__all__ = ["Executor", "SerialExecutor", "LocalExecutor", "DaskExecutor", "Background", "WorkerLost", "make_executor",
           "default_workers"]

J = TypeVar("J")
R = TypeVar("R")
Progress = Callable[[int], Any]


class WorkerLost(RuntimeError):
    """Worker processes kept dying while running jobs (after the allowed restarts)."""


def default_workers() -> int:
    """Local worker processes used by default: the CPU count, at most 4."""
    return max(1, min(os.cpu_count() or 1, 4))


class Executor(ABC):
    """Runs ``fn(job)`` for a sequence of picklable jobs (see the module doc for the contract)."""

    #: Backend name: ``"serial"``, ``"local"`` or ``"dask"``.
    name: str = ""

    @abstractmethod
    def map(self, fn: Callable[[J], R], jobs: Sequence[J], *,
            progress: Progress | None = None) -> Iterator[tuple[int, R]]:
        """Run every job; yield ``(index, fn(jobs[index]))`` as each completes."""

    @property
    def slots(self) -> int:
        """How many jobs run at once (for splitting work)."""
        return 1

    @contextlib.contextmanager
    def session(self) -> Iterator["Executor"]:
        """Several :meth:`map` calls that share their workers (a local pool is started once and
        kept until the session ends; other backends have nothing to keep)."""
        yield self

    def close(self) -> None:
        """Release the workers (a dask client disconnects; the cluster keeps running)."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class SerialExecutor(Executor):
    """Every job in this process, in order (``workers=1``)."""

    name = "serial"

    def map(self, fn: Callable[[J], R], jobs: Sequence[J], *,
            progress: Progress | None = None) -> Iterator[tuple[int, R]]:
        for i, job in enumerate(jobs):
            result = fn(job)
            if progress is not None:
                progress(1)
            yield i, result


def _start_worker(plugins: Sequence[str] = ()) -> None:
    """A local worker's start: ignore Ctrl-C (the client handles it) and import the plug-ins the
    client loaded (:func:`pbrtex.registry.loaded_plugins`), so that their registered methods exist
    in the worker too."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if plugins:
        from .registry import load_plugins

        load_plugins(plugins)


class Background:
    """Jobs run in ``workers`` spawned local processes while the caller goes on (the CLI's PNG and
    Markdown writing beside the client's own work); :meth:`results` waits for them all and returns
    their results in submission order, re-raising the first job's error.  ``workers = 0``: each job
    runs in this process when submitted.  The processes start on the first job, ignore Ctrl-C and
    import the client's plug-ins (as :class:`LocalExecutor`'s); use as a context manager, which
    cancels what has not started if the block raises."""

    def __init__(self, workers: int) -> None:
        if int(workers) < 0:
            raise ValueError(f"workers must be >= 0, got {workers}")
        self.workers = int(workers)
        self._pool: Any = None
        self._done: list[Any] = []   # futures, or (value,) of the jobs run in this process

    def submit(self, fn: Callable[..., R], *args: Any) -> None:
        """Run ``fn(*args)`` (picklable, as a local worker's job)."""
        if self.workers == 0:
            self._done.append((fn(*args),))
            return
        if self._pool is None:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor

            from .registry import loaded_plugins

            self._pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=mp.get_context("spawn"),
                                             initializer=_start_worker, initargs=(tuple(loaded_plugins()),))
        self._done.append(self._pool.submit(fn, *args))

    def results(self) -> list[Any]:
        """Every job's result, in submission order (waits; a job's error is raised here)."""
        out = [d[0] if isinstance(d, tuple) else d.result() for d in self._done]
        self._done = []
        return out

    def close(self, cancel: bool = False) -> None:
        """Stop the processes (``cancel``: drop the jobs not started)."""
        if self._pool is not None:
            pool, self._pool = self._pool, None
            pool.shutdown(wait=True, cancel_futures=cancel)

    def __enter__(self) -> "Background":
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(cancel=exc_type is not None)


class LocalExecutor(Executor):
    """A pool of ``workers`` local processes (started with ``spawn``, so nothing of the client's
    state, threads or Mitsuba variant is inherited; they ignore Ctrl-C, which the client
    handles by terminating them).

    Parameters
    ----------
    workers : int
        Processes (>= 1).
    max_restarts : int
        How often the pool is restarted after a worker process died, rerunning the jobs that
        had not finished; then :class:`WorkerLost`.
    """

    name = "local"

    def __init__(self, workers: int, max_restarts: int = 3) -> None:
        if int(workers) < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self.max_restarts = int(max_restarts)
        self._sessions = 0
        self._pool: Any = None  # kept between the maps of a session

    @contextlib.contextmanager
    def session(self) -> Iterator["Executor"]:
        self._sessions += 1
        try:
            yield self
        finally:
            self._sessions -= 1
            if not self._sessions and self._pool is not None:
                pool, self._pool = self._pool, None
                pool.shutdown(wait=True)

    @property
    def slots(self) -> int:
        return self.workers

    def map(self, fn: Callable[[J], R], jobs: Sequence[J], *,
            progress: Progress | None = None) -> Iterator[tuple[int, R]]:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        if len(jobs) == 1:  # nothing to run alongside: no process to start
            yield from SerialExecutor().map(fn, jobs, progress=progress)
            return
        todo = list(range(len(jobs)))
        restarts = 0
        while todo:
            from .registry import loaded_plugins

            pool, self._pool = self._pool, None
            if pool is None:
                n = self.workers if self._sessions else min(self.workers, len(todo))
                pool = ProcessPoolExecutor(max_workers=n, mp_context=mp.get_context("spawn"),
                                           initializer=_start_worker, initargs=(tuple(loaded_plugins()),))
            broken = False
            try:
                pending = {pool.submit(fn, jobs[i]): i for i in todo}
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        i = pending.pop(f)
                        try:
                            result = f.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        todo.remove(i)
                        if progress is not None:
                            progress(1)
                        yield i, result
                    if broken:
                        break
            except BaseException:
                _terminate(pool)
                raise
            if broken:
                _terminate(pool)
                restarts += 1
                if restarts > self.max_restarts:
                    raise WorkerLost(f"local worker processes died {restarts} times; {len(todo)} job(s) unfinished")
            elif self._sessions:
                self._pool = pool  # the session's next map uses it
            else:
                pool.shutdown(wait=True)


def _terminate(pool: Any) -> None:
    """Stop a ProcessPoolExecutor now: cancel its queue and kill its processes."""
    procs = dict(getattr(pool, "_processes", None) or {})  # no public API before Python 3.14
    pool.shutdown(wait=False, cancel_futures=True)
    # the pool's manager thread may still be handling the failure: read its table again after the
    # shutdown so that no process it knows of is left running
    procs.update(getattr(pool, "_processes", None) or {})
    for p in procs.values():
        if p.is_alive():
            p.kill()
    for p in procs.values():
        p.join(timeout=30)


class DaskExecutor(Executor):
    """Jobs on a running dask.distributed cluster.

    Each job travels inside its task (so the scheduler can run it again on another worker if
    its worker dies); at most ``2 ×`` the cluster's worker threads are in flight at once, which
    bounds the memory the scheduler holds for jobs that carry their input data.  Workers need
    pbrtex and its dependencies installed (the same versions as the client), nothing else.

    Parameters
    ----------
    address : str
        The scheduler, ``tcp://HOST:PORT``.
    client : distributed.Client, optional
        An existing client to use (and not close), e.g. of a ``LocalCluster`` in tests.
    timeout : float
        Seconds to wait for the connection.
    """

    name = "dask"

    def __init__(self, address: str | None = None, *, client: Any = None, timeout: float = 30.0) -> None:
        try:
            from distributed import Client
        except ImportError as exc:  # pragma: no cover - a declared dependency
            raise ValueError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from exc
        if client is None:
            if not address:
                raise ValueError("scheduler: expected an address tcp://HOST:PORT")
            try:
                client = Client(address, timeout=timeout, set_as_default=False)
            except OSError as exc:
                raise ValueError(f"scheduler {address}: cannot connect ({exc})") from None
            self._own = True
        else:
            self._own = False
        self._client = client
        self.address = address or getattr(client.scheduler, "address", "")

    @property
    def slots(self) -> int:
        try:
            return max(1, sum(self._client.nthreads().values()))
        except Exception:  # noqa: BLE001 - a best guess for splitting work
            return 1

    def map(self, fn: Callable[[J], R], jobs: Sequence[J], *,
            progress: Progress | None = None) -> Iterator[tuple[int, R]]:
        import warnings

        from distributed import as_completed

        tag = uuid.uuid4().hex[:8]
        name = getattr(fn, "__name__", "job")
        limit = 2 * self.slots
        nxt = 0
        index: dict[Any, int] = {}

        def submit_more() -> list[Any]:
            nonlocal nxt
            new = []
            while nxt < len(jobs) and len(index) < limit:
                with warnings.catch_warnings():
                    # jobs may carry their input data: large tasks are intended (bounded by `limit`)
                    warnings.filterwarnings("ignore", message=".*[Ll]arge.*graph.*")
                    f = self._client.submit(fn, jobs[nxt], key=f"{name}-{tag}-{nxt}", pure=False)
                index[f] = nxt
                new.append(f)
                nxt += 1
            return new

        running = submit_more()
        queue = as_completed(running, loop=self._client.loop)  # the client need not be the default one
        try:
            for f in queue:
                i = index.pop(f)
                result = f.result()  # the job's exception, raised here
                f.release()
                if progress is not None:
                    progress(1)
                for g in submit_more():
                    queue.add(g)
                yield i, result
        finally:
            left = list(index)
            if left:
                self._client.cancel(left, force=True)

    def close(self) -> None:
        if self._own:
            self._client.close()


def make_executor(workers: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor for ``--workers N`` / ``--scheduler tcp://HOST:PORT``.

    ``scheduler`` given: :class:`DaskExecutor` (``workers`` is then the cluster's business and
    ignored); else ``workers`` (default :func:`default_workers`) local processes, or this
    process for 1.
    """
    if scheduler:
        return DaskExecutor(scheduler)
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    return SerialExecutor() if n == 1 else LocalExecutor(n)
