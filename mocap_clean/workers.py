"""Worker processes: a spawned process pool whose workers run one BLAS/OpenMP/numba thread each.

The batch engine (one file per task) and model training (one joint per task) both parallelise
over processes; a worker that also ran a thread per core would oversubscribe the machine.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import multiprocessing
import os
from collections.abc import Callable, Iterator
from typing import Any

__all__ = ["THREAD_ENV", "limit_threads", "process_pool", "single_thread_env"]

#: Thread-count variables read by BLAS/OpenMP libraries when they load: they must be in the
#: environment *before* a spawned worker imports numpy, so the parent sets them around the pool
#: (:func:`single_thread_env`). Numba's own count is set by :func:`limit_threads` instead: changing
#: ``NUMBA_NUM_THREADS`` after numba has started its threads is an error.
THREAD_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "BLIS_NUM_THREADS",
)

_limited = False
_threadpool_limits: Any = None  # kept alive: the limit holds while the object lives


def limit_threads() -> None:
    """One BLAS/OpenMP/numba thread in this process: the pool's workers are the parallelism.

    Idempotent; meant for worker processes (a pool initializer, or the first task of a worker).
    """
    global _limited, _threadpool_limits
    if _limited:
        return
    _limited = True
    for name in THREAD_ENV:
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: the environment variables cover a freshly spawned process
        pass
    else:
        _threadpool_limits = threadpool_limits(limits=1)
    try:
        import numba
    except ImportError:
        return
    with contextlib.suppress(ValueError):
        numba.set_num_threads(1)


@contextlib.contextmanager
def single_thread_env() -> Iterator[None]:
    """Set :data:`THREAD_ENV` to 1 for the processes spawned inside the block (restored after)."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update({k: "1" for k in THREAD_ENV})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def process_pool(
    workers: int,
    *,
    initializer: Callable[..., None] = limit_threads,
    initargs: tuple[Any, ...] = (),
    max_tasks_per_child: int | None = None,
) -> cf.ProcessPoolExecutor:
    """A pool of ``workers`` spawned processes, each started by ``initializer`` (which should call
    :func:`limit_threads`), replaced after ``max_tasks_per_child`` tasks when given."""
    return cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=initializer,
        initargs=initargs,
        max_tasks_per_child=max_tasks_per_child,
    )
