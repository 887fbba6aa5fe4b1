"""One file's task in a batch worker: read it, clean it with the worker's model set, write it,
and return its manifest row and frames (:func:`clean_file_task`); the worker-side state (the
model sets a worker keeps loaded, where it sends per-joint progress) lives here too.
:func:`clean_file` is the same work with the model sets and the progress callback given, for a
batch of one file run in the parent process.

Tasks are plain data (:class:`FileTask`): they cross process boundaries to any engine of
:mod:`mocap_clean.engines`.
"""

from __future__ import annotations

import contextlib
import threading
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from . import __version__
from .cleanup import clean, clean_stretches
from .errors import MocapError, MocapWarning, one_line
from .io import read_motion, write_motion
from .models import ModelSet
from .motion import FrameRange
from .reports import STATUS_CLEANED, STATUS_FAILED
from .workers import limit_threads

__all__ = [
    "FileTask",
    "ModelSource",
    "clean_file",
    "clean_file_task",
    "failed_result",
    "init_worker",
    "load_checked",
    "manifest_row",
]

#: ``models(model_dir, model_hash)``: the loaded model set of a folder, checked against its hash
ModelSource = Callable[[str, str], ModelSet]


@dataclass(frozen=True)
class FileTask:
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
    novel: str
    sha256: str
    config_hash: str
    read_options: tuple[tuple[str, Any], ...]
    overwrite: bool
    frames: FrameRange | None = None
    aliases: tuple[tuple[str, str], ...] = ()
    #: (model folder, its hash, first frame, end frame) per stretch, for a file cleaned by
    #: several models (self-training); empty: the batch's model cleans the whole file.
    pieces: tuple[tuple[str, str, int, int], ...] = ()
    #: How the model that cleans the file was trained, for the manifest.
    training: str = "given"


_WORKER_LOCK = threading.Lock()
_WORKER_MODELS: dict[tuple[str, str], Any] = {}
#: where this worker process sends its per-joint progress (a process-pool queue), if anywhere
_WORKER_PROGRESS: Any = None
#: Model sets a worker keeps loaded (a self-trained batch cleans with one per fold).
_WORKER_KEEP = 8


def load_checked(model_dir: str, model_hash: str) -> ModelSet:
    """The model set in ``model_dir``, which must still have the hash the batch planned with."""
    models = ModelSet.load(model_dir)
    if models.config_hash() != model_hash:
        raise MocapError(
            "the model changed while the batch was running; run the batch again",
            file=model_dir,
        )
    return models


def _worker_models(model_dir: str, model_hash: str) -> ModelSet:
    """The model set of this worker process, loaded once (and again only if the folder changed)."""
    key = (model_dir, model_hash)
    with _WORKER_LOCK:
        models = _WORKER_MODELS.get(key)
        if models is None:
            models = load_checked(model_dir, model_hash)
            while len(_WORKER_MODELS) >= _WORKER_KEEP:
                del _WORKER_MODELS[next(iter(_WORKER_MODELS))]
            _WORKER_MODELS[key] = models
        return models


def init_worker(model_dir: str, model_hash: str, progress: Any = None) -> None:
    """Process-pool initializer: limit threads, import the stack and load the model once;
    ``progress`` is the queue the parent's bar reads the per-joint progress from."""
    global _WORKER_PROGRESS
    _WORKER_PROGRESS = progress
    limit_threads()
    # A model that fails to load here is reported per file by the task (an initializer that
    # raises would break the whole pool instead).
    with contextlib.suppress(Exception):
        _worker_models(model_dir, model_hash)


def _out_relative(model_dir: str, task: FileTask) -> str:
    """A model folder as the manifest names it: relative to the output folder when inside it
    (the folder stays valid when moved), else as given."""
    if not task.output or not task.relative:
        return model_dir
    out = Path(task.output).parents[len(Path(task.relative).parts) - 1]
    try:
        return Path(model_dir).absolute().relative_to(out.absolute()).as_posix()
    except ValueError:
        return model_dir


def manifest_row(task: FileTask, status: str, error: str | None, seconds: float) -> dict[str, Any]:
    return {
        "file": task.label,
        "sha256": task.sha256,
        "status": status,
        "error": error,
        "output": task.relative if status != STATUS_FAILED else None,
        "seconds": float(seconds),
        "config_hash": task.config_hash,
        "tool_version": __version__,
        "model": ", ".join(sorted({_out_relative(p[0], task) for p in task.pieces}))
        or _out_relative(task.model_dir, task),
        "training": task.training,
    }


def failed_result(task: FileTask, error: str, seconds: float = 0.0) -> dict[str, Any]:
    """The result of a file that failed: its manifest row and no frames."""
    return {
        "index": task.index,
        "row": manifest_row(task, STATUS_FAILED, error, seconds),
        "frames": None,
    }


def _file_error(exc: MocapError, task: FileTask) -> str:
    """The one-line error of a failed file, without repeating the file the row already names."""
    same = False
    if exc.file is not None:
        with contextlib.suppress(OSError):
            same = Path(exc.file).resolve() == Path(task.input).resolve()
    if not same:
        return one_line(exc)
    return one_line(MocapError(exc.reason, line=exc.line, frame=exc.frame, joint=exc.joint))


def clean_file_task(task: FileTask) -> dict[str, Any]:
    """Read, clean and write one file in a worker process (one thread, the worker's model sets,
    progress to the parent's queue); never raises for a problem with the file itself.

    Returns
    -------
    dict
        As :func:`clean_file`.
    """
    limit_threads()
    return clean_file(task, _worker_models, _joint_progress(task.label))


def clean_file(
    task: FileTask,
    models: ModelSource,
    progress: Callable[[int, int, str], None] | None = None,
) -> dict[str, Any]:
    """Read, clean and write one file; never raises for a problem with the file itself.

    Parameters
    ----------
    task : FileTask
        The file and the cleaning options.
    models : callable
        ``models(model_dir, model_hash)`` → the model set of that folder (loaded once and
        checked against the hash by the caller's cache).
    progress : callable, optional
        ``progress(done, total, joint)`` per joint cleaned (``total`` 0: ``joint`` names a step).

    Returns
    -------
    dict
        ``index``, ``row`` (the manifest row), ``frames`` (DataFrame or None), ``coverage``
        (joint → node coverage of this file; the parent summarises all files at once) and
        ``traceback`` (text, only for an unexpected exception: a bug) and ``warnings`` (the
        one-line messages of the :class:`MocapWarning` raised while reading it).
    """
    # A reader's tolerated defects go back with the result, so that the parent shows them the
    # same way whether the file was cleaned here or in a worker process.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MocapWarning)
        result = _clean_file(task, models, progress)
    notes = []
    for w in caught:
        if issubclass(w.category, MocapWarning):
            notes.append(one_line(w.message))  # type: ignore[arg-type]
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    return {**result, "warnings": notes}


def _clean_file(
    task: FileTask,
    models: ModelSource,
    progress: Callable[[int, int, str], None] | None,
) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        if progress is not None:
            progress(0, 0, "reading")
        motion = read_motion(task.input, **dict(task.read_options))
        joints = list(task.joints) if task.joints is not None else None
        options = {
            "halvings": task.halvings,
            "joints": joints,
            "file": task.label,
            "novel": task.novel,
            "frames": task.frames,
            "aliases": dict(task.aliases) or None,
            "progress": progress,
        }
        if task.pieces:
            stretches = [(models(d, h), a, b) for d, h, a, b in task.pieces]
            result = clean_stretches(motion, stretches, **options)
        else:
            result = clean(motion, models(task.model_dir, task.model_hash), **options)
        frames, coverage = result.frames, result.coverage
        output = Path(task.output)
        output.parent.mkdir(parents=True, exist_ok=True)
        write_motion(result.motion, output, overwrite=task.overwrite)
    except MocapError as exc:
        return {
            **failed_result(task, _file_error(exc, task), time.perf_counter() - t0),
            "bad_input": True,
        }
    except ValueError as exc:  # rigidmap and numpy report bad data as ValueError
        return {**failed_result(task, one_line(exc), time.perf_counter() - t0), "bad_input": True}
    except Exception as exc:  # a bug: the file fails, the traceback is shown by the parent
        error = f"internal error: {type(exc).__name__}: {one_line(exc)}"
        return {
            **failed_result(task, error, time.perf_counter() - t0),
            "traceback": traceback.format_exc(),
        }
    row = manifest_row(task, STATUS_CLEANED, None, time.perf_counter() - t0)
    return {"index": task.index, "row": row, "frames": frames, "coverage": coverage}


def _joint_progress(label: str) -> Callable[[int, int, str], None] | None:
    """The per-joint callback of one file, sending to the parent's bar (None without one)."""
    queue = _WORKER_PROGRESS
    if queue is None:
        return None

    def send(done: int, total: int, joint: str) -> None:
        with contextlib.suppress(Exception):  # progress must never fail a file
            queue.put_nowait((label, done, total, joint))

    return send
