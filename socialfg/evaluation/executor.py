"""Where independent tasks (the robots of an evaluation) run: in this process, in a local process
pool, or on an existing Dask (``dask.distributed``) cluster.

Every task is ``fn(shared, task)``: ``shared`` (the scene, the model, the config) is sent to each
worker once, ``task`` (a robot id and its own ``numpy.random.Generator``) per call. Each task owns
its random stream, so a result never depends on the backend, the worker count or the order in
which tasks finish; :func:`run_tasks` hands results back as they finish (``on_result``, for the
cache and the progress bar) and returns them in task order.

Choices:
- Local workers are *spawned*, not forked: a forked child of a process that has started torch's or
  OpenMP's threads can deadlock. Spawning costs ~2 s per worker (the imports).
- Each worker runs single-threaded BLAS/OpenMP/torch (``OMP_NUM_THREADS=1`` etc.): the tasks are
  the parallelism, and threads inside them only contend.
- On Dask, ``shared`` is scattered to every worker (``broadcast``), tasks are submitted with
  ``pure=False`` and ``retries``; a worker that dies mid-task has its tasks rescheduled by the
  scheduler (and retried), so a sweep completes while any worker is alive.
"""
from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from socialfg.errors import InputError

BACKENDS = ("serial", "processes", "dask")
THREAD_ENV = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
DASK_RETRIES = 3  # a task is retried this often when its worker dies or it raises


@dataclass(frozen=True)
class Backend:
    """How to run the tasks.

    Attributes:
        kind: ``"serial"`` (this process), ``"processes"`` (a local pool of ``workers``), or
            ``"dask"`` (the cluster whose scheduler is at ``scheduler``).
        workers: local pool size (``processes``); 1 with ``serial``.
        scheduler: a Dask scheduler address (``tcp://host:8786``) or a ``distributed.Client``.
    """

    kind: str = "serial"
    workers: int = 1
    scheduler: Any = None

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise InputError(f"--backend: expected one of {', '.join(BACKENDS)}, found {self.kind!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise InputError(f"--workers: expected a positive integer, found {self.workers!r}")
        if self.kind == "dask" and not self.scheduler:
            raise InputError("--backend dask needs --scheduler ADDRESS (a running dask.distributed scheduler)")

    @property
    def parallel(self) -> bool:
        return self.kind == "dask" or (self.kind == "processes" and self.workers > 1)

    def connect(self) -> Backend:
        """This backend with its Dask client connected now (a one-line error at once when the
        scheduler cannot be reached, not after the model has been learned); others as they are."""
        if self.kind != "dask" or not isinstance(self.scheduler, str):
            return self
        return Backend(self.kind, self.workers, _client(self.scheduler))

    @staticmethod
    def of(workers: int = 1, backend: str | None = None, scheduler: Any = None) -> Backend:
        """The backend the CLI options name: ``--workers N`` alone is a local pool."""
        kind = backend or ("dask" if scheduler else "processes" if workers > 1 else "serial")
        return Backend(kind, workers, scheduler)


# --------------------------------------------------------------------------- workers

_SHARED: dict[str, Any] = {}


def single_threaded() -> None:
    """Pin this process's numerical libraries to one thread (a worker's tasks are the parallelism)."""
    for k in THREAD_ENV:
        os.environ[k] = "1"
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # torch is only needed by the learned detector
        pass


def _pool_init(fn: Callable, shared: Any) -> None:
    single_threaded()
    _SHARED["fn"], _SHARED["shared"] = fn, shared


def _pool_call(index: int, task: Any) -> tuple[int, Any]:
    return index, _SHARED["fn"](_SHARED["shared"], task)


def _dask_call(fn: Callable, shared: Any, task: Any) -> Any:
    single_threaded()
    return fn(shared, task)


# --------------------------------------------------------------------------- running

def run_tasks(fn: Callable[[Any, Any], Any], shared: Any, tasks: Sequence[Any], *, backend: Backend,
              on_result: Callable[[int, Any], None] = lambda i, r: None) -> list[Any]:
    """``[fn(shared, t) for t in tasks]`` on ``backend``; ``on_result(i, result)`` is called in
    this process as each task finishes (in completion order); the list is in task order.

    ``fn`` must be a module-level function (it is pickled by reference), ``shared`` and each task
    picklable. A task that raises raises here (on Dask after :data:`DASK_RETRIES`).
    """
    results: list[Any] = [None] * len(tasks)

    def done(i: int, r: Any) -> None:
        results[i] = r
        on_result(i, r)

    if not tasks:
        return results
    if backend.kind == "serial" or (backend.kind == "processes" and (backend.workers == 1 or len(tasks) == 1)):
        for i, t in enumerate(tasks):
            done(i, fn(shared, t))
    elif backend.kind == "processes":
        _run_pool(fn, shared, tasks, backend.workers, done)
    else:
        _run_dask(fn, shared, tasks, backend.scheduler, done)
    return results


def _run_pool(fn, shared, tasks, workers: int, done) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx, initializer=_pool_init,
                             initargs=(fn, shared)) as pool:
        pending = {pool.submit(_pool_call, i, t) for i, t in enumerate(tasks)}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    done(*fut.result())
        except BaseException:
            for fut in pending:
                fut.cancel()
            raise


def _client(address: str):
    try:
        from distributed import Client
    except ImportError as exc:
        raise InputError("--backend dask needs dask.distributed: pip install 'socialfg[cluster]'") from exc
    try:
        return Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {address}: cannot reach a Dask scheduler there ({exc})") from exc


def _run_dask(fn, shared, tasks, scheduler, done) -> None:
    from distributed import as_completed

    own = isinstance(scheduler, str)
    client = _client(scheduler) if own else scheduler
    try:
        shared_f = client.scatter(shared, broadcast=True, hash=False)
        futures = [client.submit(_dask_call, fn, shared_f, t, pure=False, retries=DASK_RETRIES) for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures):
                done(index[fut.key], fut.result())
        finally:
            client.cancel(futures)
    finally:
        if own:
            client.close()
