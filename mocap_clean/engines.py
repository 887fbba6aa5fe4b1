"""Task engines of the batch: a local process pool or a Dask cluster, with worker crashes isolated.

Both engines are seen through :class:`concurrent.futures.Executor` (``submit`` and
``concurrent.futures.wait``). :func:`run_tasks` keeps a bounded window of tasks in flight and
turns every task into exactly one result, also when a worker dies under it.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import enum
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from .errors import ConfigError, one_line
from .workers import process_pool

__all__ = ["DaskEngine", "Engine", "ProcessEngine", "make_engine", "run_tasks"]


class Engine(enum.StrEnum):
    """Where a batch's tasks run."""

    PROCESS = "process"  # a local pool of spawned processes
    DASK = "dask"  # a Dask cluster: a given scheduler, or a local one


Result = dict[str, Any]
#: ``on_lost(task, message)``: the result of a task whose worker failed or died
OnLost = Callable[[Any, str], Result]


class ProcessEngine:
    """A local pool of spawned processes, re-created after a worker crash."""

    crash_errors: tuple[type[BaseException], ...] = (BrokenProcessPool,)

    def __init__(
        self,
        workers: int,
        *,
        initializer: Callable[..., None],
        initargs: tuple[Any, ...],
        max_tasks_per_child: int,
    ):
        self.workers = workers
        self.initializer = initializer
        self.initargs = initargs
        self.max_tasks_per_child = max_tasks_per_child
        self.window = 2 * workers

    def executor(self, workers: int | None = None) -> cf.Executor:
        return process_pool(
            workers or self.workers,
            initializer=self.initializer,
            initargs=self.initargs,
            max_tasks_per_child=self.max_tasks_per_child,
        )

    def close(self) -> None:
        pass


class DaskEngine:
    """A Dask cluster (given scheduler or a local one) seen through ``Client.get_executor()``."""

    crash_errors: tuple[type[BaseException], ...] = ()

    def __init__(self, workers: int, scheduler: str | None):
        try:  # imported here: dask is an optional extra, and slow to import
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ConfigError(
                "the dask engine needs the 'dask' extra: pip install 'mocap-clean[dask]'"
            ) from exc
        self.cluster = None
        if scheduler is None:
            self.cluster = LocalCluster(
                n_workers=workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=40,  # logging.ERROR
            )
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise ConfigError(
                    f"cannot reach the Dask scheduler {scheduler}: {one_line(exc)}"
                ) from exc
        n = len(self.client.scheduler_info().get("workers", {})) or workers
        self.window = 2 * n

    def executor(self, workers: int | None = None) -> cf.Executor:
        return self.client.get_executor(pure=False)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def make_engine(
    engine: str,
    workers: int,
    scheduler: str | None,
    *,
    initializer: Callable[..., None],
    initargs: tuple[Any, ...],
    max_tasks_per_child: int,
) -> ProcessEngine | DaskEngine:
    """The engine named ``engine`` (an :class:`Engine` value); the initializer and the task limit
    are the process pool's (a Dask worker starts a task by itself)."""
    if engine == Engine.DASK:
        return DaskEngine(workers, scheduler)
    return ProcessEngine(
        workers,
        initializer=initializer,
        initargs=initargs,
        max_tasks_per_child=max_tasks_per_child,
    )


def run_tasks(
    engine: ProcessEngine | DaskEngine,
    function: Callable[[Any], Result],
    tasks: Sequence[Any],
    on_result: Callable[[Result], None],
    on_lost: OnLost,
) -> None:
    """Run ``function`` on every task, at most ``engine.window`` in flight; each task yields
    exactly one result, passed to ``on_result``.

    A worker crash breaks a process pool and every task in flight with it: those are run again
    one at a time in a fresh single-worker pool, so the task that kills its worker is the only one
    lost (its result is ``on_lost(task, message)``) and the others finish normally. Tasks have an
    ``index`` (the order in which suspects are run again).
    """
    pending = collections.deque(tasks)
    running: dict[cf.Future[Result], Any] = {}
    executor = engine.executor()
    try:
        while pending or running:
            while pending and len(running) < engine.window:
                task = pending.popleft()
                running[executor.submit(function, task)] = task
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            suspects = _collect(done, running, engine.crash_errors, on_result, on_lost)
            if suspects:
                # The pool is broken: every other future in flight fails the same way.
                suspects += _collect(
                    cf.wait(running).done, running, engine.crash_errors, on_result, on_lost
                )
                _shutdown(executor, wait=False)
                ordered = sorted(suspects, key=lambda t: t.index)
                _isolate(engine, function, ordered, on_result, on_lost)
                executor = engine.executor()
    finally:
        _shutdown(executor, wait=True)


def _collect(
    futures: Iterable[cf.Future[Result]],
    running: dict[cf.Future[Result], Any],
    crash_errors: tuple[type[BaseException], ...],
    on_result: Callable[[Result], None],
    on_lost: OnLost,
) -> list[Any]:
    """Take finished ``futures`` out of ``running`` and pass on their results.

    Returns the tasks whose pool broke under them (to be run again in isolation).
    """
    suspects: list[Any] = []
    for future in futures:
        task = running.pop(future)
        outcome = _outcome(future, task, crash_errors, on_lost)
        if outcome is None:
            suspects.append(task)
        else:
            on_result(outcome)
    return suspects


def _shutdown(executor: cf.Executor, *, wait: bool) -> None:
    if isinstance(executor, cf.ProcessPoolExecutor):
        executor.shutdown(wait=wait, cancel_futures=True)
    else:  # a Dask ClientExecutor: nothing is left pending when this is called
        executor.shutdown(wait=wait)


def _outcome(
    future: cf.Future[Result],
    task: Any,
    crash_errors: tuple[type[BaseException], ...],
    on_lost: OnLost,
) -> Result | None:
    """The task's result, a failure result for a lost task, or None when the pool broke."""
    try:
        return future.result()
    except crash_errors:
        return None
    except Exception as exc:  # the task itself never raises: this is the infrastructure
        name = type(exc).__name__
        what = "worker died while cleaning this file" if "Killed" in name else "worker failed"
        return on_lost(task, f"{what} ({name}: {one_line(exc)})")


def _isolate(
    engine: ProcessEngine | DaskEngine,
    function: Callable[[Any], Result],
    suspects: Sequence[Any],
    on_result: Callable[[Result], None],
    on_lost: OnLost,
) -> None:
    executor = engine.executor(1)
    try:
        for task in suspects:
            outcome = _outcome(executor.submit(function, task), task, engine.crash_errors, on_lost)
            if outcome is None:
                on_result(
                    on_lost(
                        task, "worker process died while cleaning this file (crashed or killed)"
                    )
                )
                _shutdown(executor, wait=False)
                executor = engine.executor(1)
            else:
                on_result(outcome)
    finally:
        _shutdown(executor, wait=True)
