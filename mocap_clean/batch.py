"""The batch engine: clean many files with one model set, one file per task, and write the reports.

``clean_batch`` expands its inputs (files and folders), plans which files need work (resuming from
the previous ``out_dir/manifest.parquet``), runs one task per file on an executor and writes
``frames.parquet``, ``summary.parquet`` and ``manifest.parquet`` into ``out_dir``.

Two engines share one code path: ``"process"`` is a local :class:`~concurrent.futures.ProcessPoolExecutor`
(spawn, worker recycling, one BLAS/numba thread per worker, the model loaded once per worker);
``"dask"`` is ``distributed.Client(...).get_executor()`` on a given scheduler or a local cluster. Both
receive the same task function through ``submit`` and are drained with ``concurrent.futures.wait``.

A file that fails (a :class:`~mocap_clean.MocapError` while reading or cleaning it, or a worker that dies
while holding it) is recorded in the manifest with a one-line error and the batch goes on.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
import contextlib
import hashlib
import json
import multiprocessing
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from . import __version__
from .errors import ConfigError, MocapError
from .io import READERS

__all__ = [
    "STATUS_CLEANED",
    "STATUS_FAILED",
    "STATUS_PLANNED",
    "STATUS_SKIPPED",
    "BatchResult",
    "clean_batch",
    "config_hash",
    "discover_inputs",
    "file_sha256",
]

#: manifest ``status`` values
STATUS_CLEANED = "ok"
STATUS_SKIPPED = "skipped"
STATUS_FAILED = "failed"
STATUS_PLANNED = "planned"  # dry run: would be cleaned

ENGINES = ("process", "dask")

#: the report files a batch writes into ``out_dir``
REPORT_FILES = {
    "frames": "frames.parquet",
    "summary": "summary.parquet",
    "manifest": "manifest.parquet",
}

# Thread-count variables read by BLAS/OpenMP libraries when they load: they must be in the
# environment *before* a spawned worker imports numpy, so the parent sets them around the pool.
_THREAD_ENV = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "BLIS_NUM_THREADS",
)


# ----------------------------------------------------------------------------------- results
@dataclass
class BatchResult:
    """What a batch did.

    Attributes
    ----------
    out_dir : Path
    manifest : DataFrame
        One row per input file: ``file, sha256, status, error, output, seconds, config_hash,
        tool_version`` (``output`` is relative to ``out_dir``; for a failed file it names an
        earlier run's output still on disk, else it is empty). ``status`` is ``"ok"`` (cleaned),
        ``"skipped"`` (up to date), ``"failed"``, or ``"planned"`` in a dry run.
    frames : DataFrame
        The per-(file, frame, joint) table of every cleaned or skipped file.
    summary : DataFrame
        The per-(file, joint) table.
    dry_run : bool
    seconds : float
        Wall time of the whole batch.
    """

    out_dir: Path
    manifest: pd.DataFrame
    frames: pd.DataFrame
    summary: pd.DataFrame
    dry_run: bool = False
    seconds: float = 0.0
    written: list[Path] = field(default_factory=list)

    def count(self, status: str) -> int:
        """Number of files with the given manifest status."""
        return int((self.manifest["status"] == status).sum()) if len(self.manifest) else 0

    @property
    def n_failed(self) -> int:
        """Number of files that failed."""
        return self.count(STATUS_FAILED)

    @property
    def n_unresolved(self) -> int:
        """Number of (frame, joint) cells whose correction still fails the test."""
        if not len(self.frames):
            return 0
        return int(self.frames["unresolved"].sum())

    @property
    def n_corrected(self) -> int:
        """Number of (frame, joint) cells whose rotation was corrected."""
        if not len(self.frames):
            return 0
        return int(self.frames["corrected"].sum())

    @property
    def exit_code(self) -> int:
        """0 when every file was cleaned (or skipped) with no unresolved frame, else 1."""
        return 1 if (self.n_failed or self.n_unresolved) else 0

    @property
    def failures(self) -> list[tuple[str, str]]:
        """``(file, error)`` of every failed file, in input order."""
        failed = self.manifest[self.manifest["status"] == STATUS_FAILED]
        return list(zip(failed["file"], failed["error"], strict=True))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (the CLI's ``--json`` output)."""
        rows = self.manifest.astype(object).where(self.manifest.notna(), None)
        return {
            "out_dir": str(self.out_dir),
            "dry_run": self.dry_run,
            "files": len(self.manifest),
            "cleaned": self.count(STATUS_CLEANED),
            "skipped": self.count(STATUS_SKIPPED),
            "failed": self.n_failed,
            "planned": self.count(STATUS_PLANNED),
            "corrected_cells": self.n_corrected,
            "unresolved_cells": self.n_unresolved,
            "seconds": round(self.seconds, 3),
            "exit_code": self.exit_code,
            "manifest": rows.to_dict(orient="records"),
        }


# ------------------------------------------------------------------------------------ inputs
@dataclass(frozen=True)
class InputFile:
    """One input of a batch: where it is, how the reports name it, where its output goes."""

    path: Path  # as found (not resolved: reports show what the user gave)
    label: str  # the ``file`` column of the reports
    relative: str  # output name under out_dir (posix), the input's name or its path in its folder


def _is_under(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
    except ValueError:
        return False
    return True


def _label(path: Path) -> str:
    return os.path.normpath(str(path))


def discover_inputs(
    inputs: Iterable[str | os.PathLike[str]],
    *,
    recursive: bool = True,
    exclude: Iterable[str | os.PathLike[str]] = (),
) -> list[InputFile]:
    """Expand files and folders into the motion files to process, in a stable order.

    Parameters
    ----------
    inputs : iterable of path
        Files (any known suffix: see :data:`mocap_clean.io.READERS`) and folders.
    recursive : bool
        Search folders recursively. Hidden files and folders (``.name``) are skipped.
    exclude : iterable of path
        Folders whose content is never picked up from a folder input (the batch's own ``out_dir``
        and model folder).

    Returns
    -------
    list of InputFile
        Unique by resolved path; a file keeps the first input that named it.

    Raises
    ------
    MocapError
        For a missing input, a file with an unknown suffix, a folder with no motion file, no input
        at all, or two inputs that would write the same output name.
    """
    excluded = [Path(e).resolve() for e in exclude]
    found: list[InputFile] = []
    seen: set[Path] = set()

    def add(path: Path, relative: str) -> None:
        key = path.resolve()
        if key in seen:
            return
        seen.add(key)
        found.append(InputFile(path=path, label=_label(path), relative=relative))

    items = [Path(p) for p in inputs]
    if not items:
        raise ConfigError("no input files or folders given")
    for item in items:
        if not item.exists():
            raise MocapError("input not found", file=item)
        if item.is_dir():
            # Leave out an output folder *inside* this input folder; an output folder that is
            # the input folder itself is refused later (its outputs would be the inputs).
            root = item.resolve()
            inside = [e for e in excluded if e != root and _is_under(e, root)]
            walked = sorted(
                (f.relative_to(item).as_posix(), f)
                for f in _walk(item, recursive=recursive, excluded=inside)
            )
            for relative, f in walked:
                add(f, relative)
            if not walked:
                raise MocapError(
                    f"no motion files ({', '.join(sorted(READERS))}) in this folder"
                    + ("" if recursive else " (not searched recursively)"),
                    file=item,
                )
        else:
            if item.suffix.lower() not in READERS:
                raise MocapError(
                    f"unknown file type {item.suffix!r}; expected one of {', '.join(sorted(READERS))}",
                    file=item,
                )
            add(item, item.name)
    by_output: dict[str, InputFile] = {}
    for f in found:
        other = by_output.setdefault(f.relative, f)
        if other is not f:
            raise ConfigError(
                f"inputs {other.label} and {f.label} would both be written as {f.relative!r}; "
                "clean them into different output folders"
            )
    return found


def _walk(folder: Path, recursive: bool, excluded: Sequence[Path]) -> Iterator[Path]:
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        if not recursive:
            dirs[:] = []
        else:
            dirs[:] = sorted(
                d
                for d in dirs
                if not d.startswith(".")
                and not any(_is_under((here / d).resolve(), e) for e in excluded)
            )
        if any(_is_under(here.resolve(), e) for e in excluded):
            continue
        for name in sorted(files):
            if name.startswith(".") or Path(name).suffix.lower() not in READERS:
                continue
            yield here / name


def file_sha256(path: str | os.PathLike[str], *, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes, as hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def config_hash(
    model_hash: str,
    *,
    halvings: int,
    joints: Sequence[str] | None,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
) -> str:
    """The hash that decides whether an earlier output is still up to date.

    It covers the model (``ModelSet.config_hash()``), the cleaning options and the reader options;
    the tool version is recorded beside it in the manifest but does not invalidate outputs.
    """
    payload = {
        "model": model_hash,
        "halvings": int(halvings),
        "joints": None if joints is None else sorted(joints),
    }
    if read_options:
        payload["read"] = {k: dict(v) for k, v in sorted(read_options.items())}
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# ------------------------------------------------------------------------------ worker side
@dataclass(frozen=True)
class _Task:
    """Everything a worker needs for one file (plain data: it crosses process boundaries)."""

    index: int
    label: str
    input: str
    output: str
    relative: str
    model_dir: str
    model_hash: str
    halvings: int
    joints: tuple[str, ...] | None
    sha256: str
    config_hash: str
    read_options: tuple[tuple[str, Any], ...]
    overwrite: bool


_WORKER_LOCK = threading.Lock()
_WORKER_MODELS: dict[tuple[str, str], Any] = {}
_WORKER_THREADS_LIMITED = False
_THREADPOOL_LIMITS: Any = None


def _limit_threads() -> None:
    """One BLAS/OpenMP/numba thread in this process: the pool's workers are the parallelism."""
    global _WORKER_THREADS_LIMITED, _THREADPOOL_LIMITS
    if _WORKER_THREADS_LIMITED:
        return
    _WORKER_THREADS_LIMITED = True
    for name in _THREAD_ENV:
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: the environment variables above cover a fresh process
        pass
    else:
        _THREADPOOL_LIMITS = threadpool_limits(limits=1)
    try:
        import numba
    except ImportError:
        return
    with contextlib.suppress(ValueError):
        numba.set_num_threads(1)


def _worker_models(model_dir: str, model_hash: str) -> Any:
    """The model set of this worker process, loaded once (and again only if the folder changed)."""
    key = (model_dir, model_hash)
    with _WORKER_LOCK:
        models = _WORKER_MODELS.get(key)
        if models is None:
            from .models import ModelSet

            models = ModelSet.load(model_dir)
            if models.config_hash() != model_hash:
                raise MocapError(
                    "the model changed while the batch was running; run the batch again",
                    file=model_dir,
                )
            _WORKER_MODELS.clear()
            _WORKER_MODELS[key] = models
        return models


def _init_worker(model_dir: str, model_hash: str) -> None:
    """Process-pool initializer: limit threads, import the stack and load the model once."""
    _limit_threads()
    # A model that fails to load here is reported per file by the task (an initializer that
    # raises would break the whole pool instead).
    with contextlib.suppress(Exception):
        _worker_models(model_dir, model_hash)


def _manifest_row(task: _Task, status: str, error: str | None, seconds: float) -> dict[str, Any]:
    return {
        "file": task.label,
        "sha256": task.sha256,
        "status": status,
        "error": error,
        "output": task.relative if status != STATUS_FAILED else None,
        "seconds": float(seconds),
        "config_hash": task.config_hash,
        "tool_version": __version__,
    }


def _failed(task: _Task, error: str, seconds: float = 0.0) -> dict[str, Any]:
    """The result of a file that failed: its manifest row and no frames."""
    return {
        "index": task.index,
        "row": _manifest_row(task, STATUS_FAILED, error, seconds),
        "frames": None,
    }


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split())


def _file_error(exc: MocapError, task: _Task) -> str:
    """The one-line error of a failed file, without repeating the file the row already names."""
    same = False
    if exc.file is not None:
        with contextlib.suppress(OSError):
            same = Path(exc.file).resolve() == Path(task.input).resolve()
    if not same:
        return _one_line(exc)
    return _one_line(MocapError(exc.reason, line=exc.line, frame=exc.frame, joint=exc.joint))


def clean_file_task(task: _Task) -> dict[str, Any]:
    """Read, clean and write one file; never raises for a problem with the file itself.

    Returns
    -------
    dict
        ``index``, ``row`` (the manifest row), ``frames`` (DataFrame or None), ``coverage``
        (``{(file, joint): node coverage}``; the parent summarises all files at once) and
        ``traceback`` (text, only for an unexpected exception: a bug).
    """
    _limit_threads()
    t0 = time.perf_counter()
    try:
        from .cleanup import clean
        from .io import read_motion, write_motion

        models = _worker_models(task.model_dir, task.model_hash)
        motion = read_motion(task.input, **dict(task.read_options))
        joints = list(task.joints) if task.joints is not None else None
        cleaned, frames = clean(
            motion, models, halvings=task.halvings, joints=joints, file=task.label
        )
        coverage = dict(frames.attrs.get("node_coverage") or {})
        frames.attrs.clear()  # (tuple keys: not for parquet metadata)
        output = Path(task.output)
        output.parent.mkdir(parents=True, exist_ok=True)
        write_motion(cleaned, output, overwrite=task.overwrite)
    except MocapError as exc:
        return _failed(task, _file_error(exc, task), time.perf_counter() - t0)
    except ValueError as exc:  # rigidmap and numpy report bad data as ValueError
        return _failed(task, _one_line(exc), time.perf_counter() - t0)
    except Exception as exc:  # a bug: the file fails, the traceback is shown by the parent
        error = f"internal error: {type(exc).__name__}: {_one_line(exc)}"
        return {
            **_failed(task, error, time.perf_counter() - t0),
            "traceback": traceback.format_exc(),
        }
    row = _manifest_row(task, STATUS_CLEANED, None, time.perf_counter() - t0)
    return {"index": task.index, "row": row, "frames": frames, "coverage": coverage}


# The task function the executors run; tests swap it for one that crashes its worker.
_TASK: Callable[[_Task], dict[str, Any]] = clean_file_task


# ------------------------------------------------------------------------------ parent side
@contextlib.contextmanager
def _single_thread_env() -> Iterator[None]:
    """Set the BLAS/OpenMP thread variables to 1 for processes spawned inside the block."""
    saved = {k: os.environ.get(k) for k in _THREAD_ENV}
    os.environ.update({k: "1" for k in _THREAD_ENV})
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class _ProcessEngine:
    """A local spawn process pool, re-created after a worker crash."""

    crash_errors: tuple[type[BaseException], ...] = (BrokenProcessPool,)

    def __init__(self, workers: int, model_dir: str, model_hash: str, max_tasks_per_child: int):
        self.workers = workers
        self.initargs = (model_dir, model_hash)
        self.max_tasks_per_child = max_tasks_per_child
        self.window = 2 * workers

    def executor(self, workers: int | None = None) -> cf.Executor:
        return cf.ProcessPoolExecutor(
            max_workers=workers or self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=self.initargs,
            max_tasks_per_child=self.max_tasks_per_child,
        )

    def close(self) -> None:
        pass


class _DaskEngine:
    """A Dask cluster (given scheduler or a local one) seen through ``Client.get_executor()``."""

    crash_errors: tuple[type[BaseException], ...] = ()

    def __init__(self, workers: int, scheduler: str | None):
        try:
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
                    f"cannot reach the Dask scheduler {scheduler}: {_one_line(exc)}"
                ) from exc
        n = len(self.client.scheduler_info().get("workers", {})) or workers
        self.window = 2 * n

    def executor(self, workers: int | None = None) -> cf.Executor:
        return self.client.get_executor(pure=False)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _run_tasks(
    engine: _ProcessEngine | _DaskEngine,
    tasks: Sequence[_Task],
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    """Run every task, at most ``engine.window`` in flight; each yields exactly one result.

    A worker crash breaks a process pool and every task in flight with it: those are run again
    one at a time in a fresh single-worker pool, so the file that kills its worker is the only one
    recorded as failed and the others are cleaned normally.
    """
    pending = collections.deque(tasks)
    running: dict[cf.Future[dict[str, Any]], _Task] = {}
    executor = engine.executor()
    try:
        while pending or running:
            while pending and len(running) < engine.window:
                task = pending.popleft()
                running[executor.submit(_TASK, task)] = task
            done, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            suspects = _collect(done, running, engine.crash_errors, on_result)
            if suspects:
                # The pool is broken: every other future in flight fails the same way.
                suspects += _collect(cf.wait(running).done, running, engine.crash_errors, on_result)
                _shutdown(executor, wait=False)
                _isolate(engine, sorted(suspects, key=lambda t: t.index), on_result)
                executor = engine.executor()
    finally:
        _shutdown(executor, wait=True)


def _collect(
    futures: Iterable[cf.Future[dict[str, Any]]],
    running: dict[cf.Future[dict[str, Any]], _Task],
    crash_errors: tuple[type[BaseException], ...],
    on_result: Callable[[dict[str, Any]], None],
) -> list[_Task]:
    """Take finished ``futures`` out of ``running`` and pass on their results.

    Returns the tasks whose pool broke under them (to be run again in isolation).
    """
    suspects: list[_Task] = []
    for future in futures:
        task = running.pop(future)
        outcome = _outcome(future, task, crash_errors)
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
    future: cf.Future[dict[str, Any]], task: _Task, crash_errors: tuple[type[BaseException], ...]
) -> dict[str, Any] | None:
    """The task's result, a failure result for a lost task, or None when the pool broke."""
    try:
        return future.result()
    except crash_errors:
        return None
    except Exception as exc:  # the task itself never raises: this is the infrastructure
        name = type(exc).__name__
        what = "worker died while cleaning this file" if "Killed" in name else "worker failed"
        return _failed(task, f"{what} ({name}: {_one_line(exc)})")


def _isolate(
    engine: _ProcessEngine | _DaskEngine,
    suspects: Sequence[_Task],
    on_result: Callable[[dict[str, Any]], None],
) -> None:
    executor = engine.executor(1)
    try:
        for task in suspects:
            outcome = _outcome(executor.submit(_TASK, task), task, engine.crash_errors)
            if outcome is None:
                on_result(
                    _failed(
                        task, "worker process died while cleaning this file (crashed or killed)"
                    )
                )
                _shutdown(executor, wait=False)
                executor = engine.executor(1)
            else:
                on_result(outcome)
    finally:
        _shutdown(executor, wait=True)


def _read_previous(out_dir: Path) -> pd.DataFrame | None:
    path = out_dir / REPORT_FILES["manifest"]
    if not path.is_file():
        return None
    try:
        previous = pd.read_parquet(path)
    except Exception:  # a damaged manifest only means nothing can be resumed
        return None
    if not {"file", "sha256", "status", "output", "config_hash"} <= set(previous.columns):
        return None
    return previous


def _previous_rows(out_dir: Path, kind: str, labels: Mapping[str, str]) -> pd.DataFrame | None:
    """Rows of an earlier report for the skipped files, relabelled with their current names."""
    path = out_dir / REPORT_FILES[kind]
    if not labels or not path.is_file():
        return None
    try:
        table = pd.read_parquet(path)
    except Exception:
        return None
    if "file" not in table.columns:
        return None
    rows = table[table["file"].isin(list(labels))].copy()
    rows["file"] = rows["file"].map(labels)
    return rows


def _empty(dtypes: Mapping[str, str], columns: Sequence[str]) -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series(dtype=dtypes.get(c, "object")) for c in columns})


def _concat(parts: Sequence[pd.DataFrame], dtypes: Mapping[str, str], columns: Sequence[str]):
    parts = [p for p in parts if p is not None and len(p)]
    if not parts:
        return _empty(dtypes, columns)
    table = pd.concat(parts, ignore_index=True)
    ordered = [c for c in columns if c in table.columns]
    return table[ordered + [c for c in table.columns if c not in ordered]]


class _Progress:
    """A rich progress bar on stderr, or nothing."""

    def __init__(self, enabled: bool, total: int, description: str):
        self.bar = None
        if enabled and total:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                TextColumn("{task.fields[file]}"),
                console=Console(stderr=True),
                transient=False,
            )
            self.task = self.bar.add_task(description, total=total, file="")

    def __enter__(self) -> _Progress:
        if self.bar is not None:
            self.bar.start()
        return self

    def advance(self, file: str) -> None:
        if self.bar is not None:
            self.bar.update(self.task, advance=1, file=Path(file).name)

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()


def _check_outputs(files: Sequence[InputFile], outputs: Sequence[Path], reports: Sequence[Path]):
    """Refuse any output (cleaned file or report) that is one of the inputs, links resolved."""
    from .io.atomic import check_not_input

    resolved = {f.path.resolve(): f for f in files}
    inodes = {}
    for f in files:
        with contextlib.suppress(OSError):
            st = f.path.stat()
            inodes[(st.st_dev, st.st_ino)] = f
    for out in [*outputs, *reports]:
        hit = resolved.get(out.resolve())
        if hit is None and out.exists():
            with contextlib.suppress(OSError):
                st = out.stat()
                hit = inodes.get((st.st_dev, st.st_ino))
        if hit is not None:
            check_not_input(out, [hit.path])


def clean_batch(
    inputs: Iterable[str | os.PathLike[str]],
    model_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 2,
    engine: str = "process",
    scheduler: str | None = None,
    force: bool = False,
    dry_run: bool = False,
    overwrite: bool = False,
    halvings: int = 20,
    joints: Sequence[str] | None = None,
    progress: bool = True,
    recursive: bool = True,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    max_tasks_per_child: int = 100,
) -> BatchResult:
    """Clean every motion file of ``inputs`` with the model set in ``model_dir``.

    Parameters
    ----------
    inputs : iterable of path
        Files and folders (searched recursively for the suffixes of :data:`mocap_clean.io.READERS`).
    model_dir : path
        A model folder written by ``ModelSet.save``.
    out_dir : path
        Receives each cleaned file under its input name (its path inside its folder for folder
        inputs) and ``frames.parquet``, ``summary.parquet``, ``manifest.parquet``. Created if needed.
        It may lie inside an input folder: its content is never taken as input.
    workers : int
        Worker processes (local pool or local Dask cluster).
    engine : {"process", "dask"}
        Local process pool, or Dask (``scheduler`` address, or a local cluster when None).
    force : bool
        Clean files even when their earlier output is up to date.
    dry_run : bool
        Plan only: nothing is read, cleaned or written; the manifest says what would be done.
    overwrite : bool
        Replace existing files at the output paths. Outputs that this tool wrote into the same
        ``out_dir`` (listed in its manifest) are replaced without it when they are out of date.
    halvings : int
        Dichotomic halvings of the correction.
    joints : sequence of str, optional
        Clean only these modelled joints.
    progress : bool
        Show a progress bar (rich, on stderr).
    read_options : mapping, optional
        Reader keyword arguments per input suffix, e.g. ``{".c3d": {"kind": "angles"}}``.
    max_tasks_per_child : int
        Files a pool worker cleans before it is replaced by a fresh process.

    Returns
    -------
    BatchResult

    Raises
    ------
    MocapError
        Before any work: a missing or bad input, model or option, an output that is an input, or an
        existing output without ``overwrite``. Problems with one file never raise: they are failures
        in the manifest.
    """
    t_start = time.perf_counter()
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r}; expected one of {', '.join(ENGINES)}")
    if int(workers) < 1:
        raise ConfigError(f"workers must be at least 1, got {workers}")
    if int(halvings) < 0:
        raise ConfigError(f"halvings must be 0 or more, got {halvings}")
    if scheduler is not None and engine != "dask":
        raise ConfigError("a scheduler address needs the dask engine (--engine dask)")
    workers = int(workers)
    out_dir = Path(out_dir)
    model_path = Path(model_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise MocapError("output folder is a file", file=out_dir)

    from .models import ModelSet

    models = ModelSet.load(model_path)
    model_hash = models.config_hash()
    if joints is not None:
        joints = list(dict.fromkeys(joints))
        unknown = [j for j in joints if j not in set(models.joint_names)]
        if unknown:
            raise ConfigError(
                f"joints not in the model: {', '.join(unknown)} "
                f"(the model has {', '.join(models.joint_names)})",
                file=model_path,
            )
    options = _normalise_read_options(read_options)
    chash = config_hash(model_hash, halvings=halvings, joints=joints, read_options=options)

    files = discover_inputs(inputs, recursive=recursive, exclude=[out_dir, model_path])
    outputs = [out_dir / f.relative for f in files]
    _check_outputs(files, outputs, [out_dir / name for name in REPORT_FILES.values()])

    previous = _read_previous(out_dir)
    prev_by_output: dict[str, dict[str, Any]] = {}
    if previous is not None:
        # Every output an earlier run wrote here is ours to replace when it is out of date
        # (a failed row names the earlier output still on disk, if any).
        for row in previous.to_dict(orient="records"):
            if isinstance(row.get("output"), str) and row["output"]:
                prev_by_output[str(row["output"])] = row

    rows: dict[int, dict[str, Any]] = {}
    tasks: list[_Task] = []
    skipped_labels: dict[str, str] = {}  # previous label -> current label
    conflicts: list[Path] = []
    owned: set[int] = set()  # outputs on disk that an earlier run wrote
    for i, (f, out) in enumerate(zip(files, outputs, strict=True)):
        sha = file_sha256(f.path)
        prev = prev_by_output.get(f.relative)
        task = _Task(
            index=i,
            label=f.label,
            # absolute: Dask workers elsewhere do not share this process's working folder
            input=str(f.path.absolute()),
            output=str(out.absolute()),
            relative=f.relative,
            model_dir=str(model_path.absolute()),
            model_hash=model_hash,
            halvings=int(halvings),
            joints=None if joints is None else tuple(joints),
            sha256=sha,
            config_hash=chash,
            read_options=tuple(sorted(options.get(f.path.suffix.lower(), {}).items())),
            overwrite=True,
        )
        exists = out.exists()
        if prev is not None and exists:
            owned.add(i)
        up_to_date = (
            prev is not None
            and prev["status"] in (STATUS_CLEANED, STATUS_SKIPPED)
            and prev["sha256"] == sha
            and prev["config_hash"] == chash
            and exists
        )
        if up_to_date and not force:
            rows[i] = _manifest_row(task, STATUS_SKIPPED, None, 0.0)
            skipped_labels[str(prev["file"])] = f.label
            continue
        if exists and not overwrite and prev is None:
            conflicts.append(out)
        tasks.append(task)
        if dry_run:
            rows[i] = _manifest_row(task, STATUS_PLANNED, None, 0.0)
    if conflicts:
        more = f" and {len(conflicts) - 1} more" if len(conflicts) > 1 else ""
        raise MocapError(
            f"output exists{more}; pass --overwrite (overwrite=True) to replace it",
            file=conflicts[0],
        )

    frames_parts: dict[int, pd.DataFrame] = {}
    coverage: dict[tuple[str, str], float] = {}
    written: list[Path] = []
    if not dry_run:
        out_dir.mkdir(parents=True, exist_ok=True)
        if tasks:

            def on_result(result: dict[str, Any]) -> None:
                i = result["index"]
                rows[i] = result["row"]
                if rows[i]["status"] == STATUS_FAILED and i in owned:
                    rows[i]["output"] = files[i].relative  # the earlier output, still there
                if result.get("frames") is not None:
                    frames_parts[i] = result["frames"]
                    coverage.update(result.get("coverage") or {})
                    written.append(outputs[i])
                if result.get("traceback"):
                    print(
                        f"internal error while cleaning {result['row']['file']}:\n"
                        f"{result['traceback']}",
                        file=sys.stderr,
                    )
                bar.advance(result["row"]["file"])

            with _Progress(progress, len(tasks), "cleaning") as bar:
                runner = _make_engine(
                    engine,
                    workers,
                    scheduler,
                    str(model_path.absolute()),
                    model_hash,
                    max_tasks_per_child,
                )
                try:
                    with _single_thread_env():
                        _run_tasks(runner, tasks, on_result)
                finally:
                    runner.close()

    from . import reports

    manifest = pd.DataFrame(
        [rows[i] for i in range(len(files))], columns=reports.MANIFEST_COLUMNS
    ).astype(reports.pandas_dtypes("manifest"))
    ordered_frames: list[pd.DataFrame] = []
    ordered_summary: list[pd.DataFrame] = []
    if skipped_labels:
        old_frames = _previous_rows(out_dir, "frames", skipped_labels)
        old_summary = _previous_rows(out_dir, "summary", skipped_labels)
        by_label_f = (
            dict(tuple(old_frames.groupby("file", sort=False))) if old_frames is not None else {}
        )
        by_label_s = (
            dict(tuple(old_summary.groupby("file", sort=False))) if old_summary is not None else {}
        )
    else:
        by_label_f = by_label_s = {}
    new_summary: dict[str, pd.DataFrame] = {}
    if frames_parts:
        from .reports import summarize

        # One summary over every cleaned file: far cheaper than one groupby per file.
        cleaned = pd.concat([frames_parts[i] for i in sorted(frames_parts)], ignore_index=True)
        new_summary = dict(tuple(summarize(cleaned, coverage).groupby("file", sort=False)))
    for i, f in enumerate(files):
        if i in frames_parts:
            ordered_frames.append(frames_parts[i])
            if f.label in new_summary:
                ordered_summary.append(new_summary[f.label])
        elif rows[i]["status"] == STATUS_SKIPPED:
            if f.label in by_label_f:
                ordered_frames.append(by_label_f[f.label])
            if f.label in by_label_s:
                ordered_summary.append(by_label_s[f.label])
    frames = _concat(ordered_frames, reports.pandas_dtypes("frames"), reports.FRAMES_COLUMNS)
    summary = _concat(ordered_summary, reports.pandas_dtypes("summary"), reports.SUMMARY_COLUMNS)
    frames.attrs.clear()
    summary.attrs.clear()

    if not dry_run:
        from .reports import write_table_parquet

        write_table_parquet(frames, out_dir / REPORT_FILES["frames"], kind="frames", overwrite=True)
        write_table_parquet(
            summary, out_dir / REPORT_FILES["summary"], kind="summary", overwrite=True
        )
        write_table_parquet(
            manifest, out_dir / REPORT_FILES["manifest"], kind="manifest", overwrite=True
        )
    return BatchResult(
        out_dir=out_dir,
        manifest=manifest,
        frames=frames,
        summary=summary,
        dry_run=dry_run,
        seconds=time.perf_counter() - t_start,
        written=sorted(written),
    )


def _normalise_read_options(
    read_options: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, dict[str, Any]]:
    """``{"c3d": {...}}`` or ``{".c3d": {...}}`` → ``{".c3d": {...}}``, suffixes checked."""
    result: dict[str, dict[str, Any]] = {}
    for key, value in (read_options or {}).items():
        suffix = key.lower() if key.startswith(".") else "." + key.lower()
        if suffix not in READERS:
            raise ConfigError(
                f"reader options for unknown file type {key!r}; expected one of "
                f"{', '.join(sorted(READERS))}"
            )
        if not isinstance(value, Mapping):
            raise ConfigError(f"reader options for {key!r} must be a table of keyword values")
        result[suffix] = dict(value)
    return result


def _make_engine(
    engine: str,
    workers: int,
    scheduler: str | None,
    model_dir: str,
    model_hash: str,
    max_tasks_per_child: int,
) -> _ProcessEngine | _DaskEngine:
    if engine == "dask":
        return _DaskEngine(workers, scheduler)
    return _ProcessEngine(workers, model_dir, model_hash, max_tasks_per_child)
