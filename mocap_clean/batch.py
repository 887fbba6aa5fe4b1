"""The batch engine: clean many files with one model set, one file per task, and write the reports.

``clean_batch`` expands its inputs (files and folders), plans which files need work (resuming from
the previous ``out_dir/manifest.parquet``), runs one task per file on an executor and writes
``frames.parquet``, ``summary.parquet`` and ``manifest.parquet`` into ``out_dir``.

Two engines (:mod:`mocap_clean.engines`) share one code path: ``"process"`` is a local
:class:`~concurrent.futures.ProcessPoolExecutor` (spawn, worker recycling, one BLAS/numba thread per
worker, the model loaded once per worker); ``"dask"`` is ``distributed.Client(...).get_executor()``
on a given scheduler or a local cluster. Both receive the same task function through ``submit`` and
are drained with ``concurrent.futures.wait``. A local batch with one file to clean runs it in this
process instead, with the model set already loaded for the configuration hash (the same rows,
reports and files; a spawned worker would import everything and load the model again).

A file that fails (a :class:`~mocap_clean.MocapError` while reading or cleaning it, or a worker that dies
while holding it) is recorded in the manifest with a one-line error and the batch goes on.

Every cleaning option (halvings, joints, what happens to novel motion: ``novel``) and the reader
options are covered by the configuration hash each manifest row records (:func:`config_hash`):
changing one cleans the files again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import json
import os
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .batch_result import BatchResult
from .cleanup import NOVEL_MODES
from .engines import Engine, make_engine, run_tasks
from .errors import ConfigError, MocapError, MocapWarning
from .io import normalise_read_options
from .io.aliases import check_aliases
from .io.atomic import check_not_input, check_writable_folder
from .io.discovery import InputFile, discover_inputs
from .io.hashing import file_sha256
from .models import ModelSet
from .motion import FrameRange
from .progress import FileProgress
from .reports import (
    FRAMES_COLUMNS,
    MANIFEST_COLUMNS,
    REPORT_FILES,
    STATUS_CLEANED,
    STATUS_FAILED,
    STATUS_PLANNED,
    STATUS_SKIPPED,
    SUMMARY_COLUMNS,
    pandas_dtypes,
    summarize,
    write_table_parquet,
)
from .tasks import (
    FileTask,
    clean_file,
    clean_file_task,
    failed_result,
    init_worker,
    load_checked,
    manifest_row,
)
from .workers import single_thread_env

__all__ = [
    "ENGINES",
    "BatchResult",
    "check_blocked",
    "clean_batch",
    "clean_file_task",
    "config_hash",
]

#: the engines' names (:class:`~mocap_clean.engines.Engine`)
ENGINES = tuple(e.value for e in Engine)


def config_hash(
    model_hash: str,
    *,
    halvings: int,
    joints: Sequence[str] | None,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    novel: str = "report",
    frames: FrameRange | None = None,
    aliases: Mapping[str, str] | None = None,
) -> str:
    """The hash that decides whether an earlier output is still up to date.

    It covers the model (``ModelSet.config_hash()``), the cleaning options (``halvings``,
    ``joints``, ``novel``, the frame range and the joint aliases) and the reader options; the tool version is recorded beside it in the
    manifest but does not invalidate outputs.
    """
    payload = {
        "model": model_hash,
        "halvings": int(halvings),
        "joints": None if joints is None else sorted(joints),
        "novel": str(novel),
    }
    if read_options:
        payload["read"] = {k: dict(v) for k, v in sorted(read_options.items())}
    # Only when set: outputs cleaned without them keep their hash.
    if frames is not None:
        payload["frames"] = frames.record()
    if aliases:
        payload["aliases"] = dict(sorted(aliases.items()))
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# The task function the executors run; tests swap it for one that crashes its worker.
_TASK: Callable[[FileTask], dict[str, Any]] = clean_file_task


# ------------------------------------------------------------------------------ parent side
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


def _check_outputs(files: Sequence[InputFile], outputs: Sequence[Path], reports: Sequence[Path]):
    """Refuse any output (cleaned file or report) that is one of the inputs, links resolved."""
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


def check_blocked(files: Sequence[InputFile], out_dir: Path, overwrite: bool) -> None:
    """What :func:`clean_batch` would refuse for a run whose models are all new, checked
    before they are trained (:func:`mocap_clean.selftrain.self_clean`): an output folder that
    cannot be written, an output that is an input, an earlier clean's outputs and reports (new
    models are another configuration) or an existing output no earlier run wrote, without
    ``overwrite``.

    Raises
    ------
    MocapError
        As :func:`clean_batch` does for the same outputs.
    """
    check_writable_folder(out_dir)
    outputs = [out_dir / f.relative for f in files]
    _check_outputs(files, outputs, [out_dir / name for name in REPORT_FILES.values()])
    if overwrite:
        return
    previous = _read_previous(out_dir)
    _other_configuration(previous, set(), out_dir, overwrite)
    for out in outputs:
        if out.exists():  # no earlier run wrote it: there is no earlier manifest
            raise MocapError(
                "output exists; pass --overwrite (overwrite=True) to replace it", file=out
            )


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
    novel: str = "report",
    progress: bool = True,
    recursive: bool = True,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    max_tasks_per_child: int = 100,
    frames: FrameRange | None = None,
    aliases: Mapping[str, str] | None = None,
    pieces: Mapping[str, Sequence[tuple[str, str, int, int]]] | None = None,
    training: Mapping[str, str] | None = None,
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
        Replace existing files at the output paths, and the files and reports of an earlier
        batch in ``out_dir`` made with another model or settings (another configuration hash in
        its manifest; :attr:`BatchResult.replaced` lists them). Outputs that this tool wrote
        with the same configuration are replaced without it when their input changed.
    halvings : int
        Dichotomic halvings of the correction.
    joints : sequence of str, optional
        Clean only these modelled joints.
    novel : {"report", "correct"}
        What happens to novel cells (smooth motion outside the learned region): reported and left
        as they are (default), or corrected like the other invalid cells
        (:func:`mocap_clean.cleanup.clean`). Part of the configuration hash.
    progress : bool
        Show a progress bar (rich, on stderr).
    read_options : mapping, optional
        Reader keyword arguments per input suffix, e.g. ``{".c3d": {"kind": "angles"}}``.
    max_tasks_per_child : int
        Files a pool worker cleans before it is replaced by a fresh process.
    frames : FrameRange, optional
        Test and correct only this range of each file's frames; the cleaned files keep every
        frame (:func:`mocap_clean.cleanup.clean`). Part of the configuration hash.
    aliases : mapping of str to str, optional
        Take joint name → model joint name (:meth:`mocap_clean.ModelSet.check`). Part of the
        configuration hash.
    pieces : mapping, optional
        Absolute input path → ``(model folder, model hash, start, stop)`` stretches: that file is
        cleaned by these models, each on its frames ``start:stop``
        (:func:`mocap_clean.cleanup.clean_stretches`), instead of ``model_dir``'s
        (:func:`mocap_clean.selftrain.self_clean`). Their hashes enter the file's configuration hash.
    training : mapping, optional
        Absolute input path → how its models were trained (the manifest's ``training``).

    Returns
    -------
    BatchResult

    Raises
    ------
    MocapError
        Before any work: a missing or bad input, model or option, an output that is an input, an
        output folder that cannot be written, or an existing output (or outputs of another
        configuration) without ``overwrite``. Problems with one file never raise: they are failures
        in the manifest.
    """
    t_start = time.perf_counter()
    _check_options(engine, workers, halvings, scheduler, novel)
    workers = int(workers)
    out_dir = Path(out_dir)
    model_path = Path(model_dir)
    check_writable_folder(out_dir)

    models = ModelSet.load(model_path)
    model_hash = models.config_hash()
    if joints is not None:
        joints = _check_joints(joints, models, model_path)
    options = normalise_read_options(read_options)
    aliases = check_aliases((aliases or {}).items())
    chash = config_hash(
        model_hash,
        halvings=halvings,
        joints=joints,
        read_options=options,
        novel=novel,
        frames=frames,
        aliases=aliases,
    )

    files = discover_inputs(inputs, recursive=recursive, exclude=[out_dir, model_path])
    outputs = [out_dir / f.relative for f in files]
    _check_outputs(files, outputs, [out_dir / name for name in REPORT_FILES.values()])
    template = FileTask(
        index=-1,
        label="",
        input="",
        output="",
        relative="",
        model_dir=str(model_path.absolute()),
        model_hash=model_hash,
        halvings=int(halvings),
        joints=None if joints is None else tuple(joints),
        novel=novel,
        sha256="",
        config_hash=chash,
        read_options=(),
        overwrite=True,
        frames=frames,
        aliases=tuple(sorted(aliases.items())),
    )
    previous = _read_previous(out_dir)
    ours = {chash} | {_pieces_hash(chash, p) for p in (pieces or {}).values()}
    replaced = _other_configuration(previous, ours, out_dir, overwrite)
    plan = _plan(
        files, outputs, template, options, previous, force, overwrite,
        pieces or {}, training or {},
    )  # fmt: skip
    if dry_run:
        plan.rows.update({t.index: manifest_row(t, STATUS_PLANNED, None, 0.0) for t in plan.tasks})

    parts = _Collected()
    if not dry_run:
        out_dir.mkdir(parents=True, exist_ok=True)
        if len(plan.tasks) == 1 and engine == Engine.PROCESS:
            # One file: clean it here with the model already loaded; a worker would import
            # the stack and load the model again, most of the time of a one-file clean.
            _run_here(plan, parts, progress, models, template.model_dir, model_hash)
        elif plan.tasks:
            engine_args = (engine, workers, scheduler, template.model_dir, model_hash)
            _run_plan(plan, parts, progress, engine_args, max_tasks_per_child)

    manifest = pd.DataFrame(
        [plan.rows[i] for i in range(len(files))], columns=MANIFEST_COLUMNS
    ).astype(pandas_dtypes("manifest"))
    frames, summary = _report_tables(plan, parts, out_dir)
    if not dry_run:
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
        written=sorted(parts.written),
        novel=novel,
        bad_input=len(parts.bad_input),
        replaced=replaced,
    )


def _pieces_hash(chash: str, pieces: Sequence[Sequence[Any]]) -> str:
    """The configuration hash of a file cleaned by its own models per stretch: the batch's, with
    the models' hashes and their stretches."""
    text = json.dumps([chash, [[h, a, b] for _, h, a, b in pieces]])
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _other_configuration(
    previous: pd.DataFrame | None, ours: set[str], out_dir: Path, overwrite: bool
) -> list[str]:
    """The earlier outputs in ``out_dir`` made with another model or settings (by the manifest's
    configuration hash, none of ``ours``: the hashes this run gives its files), which this run
    would replace with its files and reports.

    A run with the same configuration replaces nothing of another kind (what it redoes comes out
    as the earlier run would make it now), so it needs no ``overwrite``.

    Raises
    ------
    MocapError
        When there are such outputs and ``overwrite`` is False.
    """
    if previous is None or not len(previous):
        return []
    other = previous[~previous["config_hash"].astype(str).isin(ours)]
    if not len(other):
        return []
    on_disk = [
        str(o) for o in other["output"] if isinstance(o, str) and o and (out_dir / o).exists()
    ]
    if not overwrite:
        what = _plural_files(len(on_disk)) + " and the reports" if on_disk else "the reports"
        raise MocapError(
            f"holds {what} of an earlier clean with another model or settings; "
            "pass --overwrite (overwrite=True) to replace them, or choose another output folder",
            file=out_dir,
        )
    return on_disk


def _plural_files(n: int) -> str:
    return f"{n} cleaned file" if n == 1 else f"{n} cleaned files"


def _check_options(
    engine: str, workers: int, halvings: int, scheduler: str | None, novel: str
) -> None:
    if engine not in ENGINES:
        raise ConfigError(f"unknown engine {engine!r}; expected one of {', '.join(ENGINES)}")
    if int(workers) < 1:
        raise ConfigError(f"workers must be at least 1, got {workers}")
    if int(halvings) < 0:
        raise ConfigError(f"halvings must be 0 or more, got {halvings}")
    if scheduler is not None and engine != "dask":
        raise ConfigError("a scheduler address needs the dask engine (--engine dask)")
    if novel not in NOVEL_MODES:
        raise ConfigError(f"novel must be one of {', '.join(NOVEL_MODES)}, got {novel!r}")


def _check_joints(joints: Sequence[str], models: ModelSet, model_path: Path) -> list[str]:
    """The requested joints, once each, all modelled."""
    joints = list(dict.fromkeys(joints))
    unknown = [j for j in joints if j not in set(models.joint_names)]
    if unknown:
        raise ConfigError(
            f"joints not in the model: {', '.join(unknown)} "
            f"(the model has {', '.join(models.joint_names)})",
            file=model_path,
        )
    return joints


@dataclass
class _Plan:
    """What a batch will do: one task per file to clean, a manifest row for each file skipped."""

    files: list[InputFile]
    outputs: list[Path]
    tasks: list[FileTask]
    rows: dict[int, dict[str, Any]]  # file index -> manifest row (filled in as tasks finish)
    skipped_labels: dict[str, str]  # previous label -> current label
    owned: set[int]  # files whose output on disk an earlier run wrote


@dataclass
class _Collected:
    """What the finished tasks returned, per file index."""

    frames: dict[int, pd.DataFrame] = field(default_factory=dict)
    coverage: dict[str, dict[str, float]] = field(default_factory=dict)  # file -> joint -> value
    written: list[Path] = field(default_factory=list)
    bad_input: set[int] = field(default_factory=set)  # files that failed for their content


def _plan(
    files: Sequence[InputFile],
    outputs: Sequence[Path],
    template: FileTask,
    options: Mapping[str, Mapping[str, Any]],
    previous: pd.DataFrame | None,
    force: bool,
    overwrite: bool,
    pieces: Mapping[str, Sequence[tuple[str, str, int, int]]],
    training: Mapping[str, str],
) -> _Plan:
    """Hash every input and decide which need cleaning (up-to-date outputs are skipped).

    Raises
    ------
    MocapError
        When an output exists that no earlier run here wrote and ``overwrite`` is False.
    """
    prev_by_output: dict[str, dict[str, Any]] = {}
    if previous is not None:
        # Every output an earlier run wrote here is ours to replace when it is out of date
        # (a failed row names the earlier output still on disk, if any).
        for row in previous.to_dict(orient="records"):
            if isinstance(row.get("output"), str) and row["output"]:
                prev_by_output[str(row["output"])] = row
    plan = _Plan(list(files), list(outputs), [], {}, {}, set())
    conflicts: list[Path] = []
    for i, (f, out) in enumerate(zip(files, outputs, strict=True)):
        sha = file_sha256(f.path)
        prev = prev_by_output.get(f.relative)
        task = dataclasses.replace(
            template,
            index=i,
            label=f.label,
            # absolute: Dask workers elsewhere do not share this process's working folder
            input=str(f.path.absolute()),
            output=str(out.absolute()),
            relative=f.relative,
            sha256=sha,
            read_options=tuple(sorted(options.get(f.path.suffix.lower(), {}).items())),
        )
        own = tuple(tuple(p) for p in pieces.get(str(f.path.absolute()), ()))
        if own:
            task = dataclasses.replace(
                task,
                pieces=own,  # type: ignore[arg-type]
                config_hash=_pieces_hash(template.config_hash, own),
                training=training.get(str(f.path.absolute()), "self-trained"),
            )
        exists = out.exists()
        if prev is not None and exists:
            plan.owned.add(i)
        up_to_date = (
            prev is not None
            and prev["status"] in (STATUS_CLEANED, STATUS_SKIPPED)
            and prev["sha256"] == sha
            and prev["config_hash"] == task.config_hash
            and exists
        )
        if up_to_date and not force:
            plan.rows[i] = manifest_row(task, STATUS_SKIPPED, None, 0.0)
            plan.skipped_labels[str(prev["file"])] = f.label
            continue
        if exists and not overwrite and prev is None:
            conflicts.append(out)
        plan.tasks.append(task)
    if conflicts:
        more = f" and {len(conflicts) - 1} more" if len(conflicts) > 1 else ""
        raise MocapError(
            f"output exists{more}; pass --overwrite (overwrite=True) to replace it",
            file=conflicts[0],
        )
    return plan


def _collect_result(plan: _Plan, parts: _Collected, result: dict[str, Any]) -> None:
    """One finished task's result into ``parts``, its manifest row into ``plan.rows``."""
    i = result["index"]
    plan.rows[i] = result["row"]
    if plan.rows[i]["status"] == STATUS_FAILED and i in plan.owned:
        plan.rows[i]["output"] = plan.files[i].relative  # the earlier output, still there
    if result.get("bad_input"):
        parts.bad_input.add(i)
    if result.get("frames") is not None:
        parts.frames[i] = result["frames"]
        parts.coverage[plan.files[i].label] = dict(result.get("coverage") or {})
        parts.written.append(plan.outputs[i])
    for text in result.get("warnings") or ():
        warnings.warn(MocapWarning(text), stacklevel=2)
    if result.get("traceback"):
        print(
            f"internal error while cleaning {result['row']['file']}:\n{result['traceback']}",
            file=sys.stderr,
        )


def _run_here(
    plan: _Plan,
    parts: _Collected,
    progress: bool,
    models: ModelSet,
    model_dir: str,
    model_hash: str,
) -> None:
    """Run the plan's tasks in this process with ``models`` (the model set of ``model_dir``,
    already loaded), as a worker would: the same results, rows and files."""
    loaded: dict[tuple[str, str], ModelSet] = {(model_dir, model_hash): models}

    def source(folder: str, folder_hash: str) -> ModelSet:
        # a self-trained file is cleaned by the models of its folds, loaded here once each
        key = (folder, folder_hash)
        if key not in loaded:
            loaded[key] = load_checked(folder, folder_hash)
        return loaded[key]

    with FileProgress(progress, len(plan.tasks), "cleaning") as bar:
        for task in plan.tasks:
            joints = functools.partial(bar.joint, task.label) if bar.active else None
            result = clean_file(task, source, joints)
            _collect_result(plan, parts, result)
            bar.advance(result["row"]["file"])


def _run_plan(
    plan: _Plan,
    parts: _Collected,
    progress: bool,
    engine_args: tuple[str, int, str | None, str, str],
    max_tasks_per_child: int,
) -> None:
    """Run the plan's tasks on the engine :func:`make_engine` builds from ``engine_args``,
    collecting each result into ``parts`` and its manifest row into ``plan.rows``."""

    def on_result(result: dict[str, Any]) -> None:
        _collect_result(plan, parts, result)
        bar.advance(result["row"]["file"])

    engine, workers, scheduler, model_dir, model_hash = engine_args
    with (
        FileProgress(progress, len(plan.tasks), "cleaning") as bar,
        _joint_updates(bar, engine) as queue,
    ):
        runner = make_engine(
            engine,
            workers,
            scheduler,
            initializer=init_worker,
            initargs=(model_dir, model_hash, queue),
            max_tasks_per_child=max_tasks_per_child,
        )
        try:
            with single_thread_env():
                run_tasks(runner, _TASK, plan.tasks, on_result, failed_result)
        finally:
            runner.close()


@contextlib.contextmanager
def _joint_updates(bar: FileProgress, engine: str) -> Iterator[Any]:
    """A queue the pool's workers send per-joint progress to, read into ``bar`` by a thread
    while the block runs; None when no bar is shown or the engine is not a local pool."""
    if not bar.active or engine != Engine.PROCESS:
        yield None
        return
    import multiprocessing
    import queue as queues

    q = multiprocessing.get_context("spawn").Queue()
    stop = threading.Event()

    def read() -> None:
        while not stop.is_set():
            try:
                label, done, total, joint = q.get(timeout=0.1)
            except queues.Empty:
                continue
            except (EOFError, OSError, ValueError):  # the queue broke with a dying worker
                return
            bar.joint(label, done, total, joint)

    reader = threading.Thread(target=read, name="joint-progress", daemon=True)
    reader.start()
    try:
        yield q
    finally:
        stop.set()
        reader.join()
        q.close()
        q.cancel_join_thread()


def _current_summary(old: pd.DataFrame, frames: pd.DataFrame) -> pd.DataFrame:
    """An earlier run's summary rows with this version's columns: counted again from its frames
    when it lacks some (the node coverage, which the frames do not hold, is kept)."""
    if all(c in old.columns for c in SUMMARY_COLUMNS):
        return old
    if any(c not in frames.columns for c in FRAMES_COLUMNS):
        return old
    coverage: dict[str, dict[str, float]] = {}
    if "node_coverage" in old.columns:
        for f, j, v in zip(old["file"], old["joint"], old["node_coverage"], strict=True):
            coverage.setdefault(str(f), {})[str(j)] = float(v)
    return summarize(frames, coverage)


def _report_tables(plan: _Plan, parts: _Collected, out_dir: Path) -> tuple[pd.DataFrame, ...]:
    """The frames and summary tables of every file, in input order: the cleaned files' new rows,
    the skipped files' rows from the earlier reports."""
    by_label_f: dict[str, pd.DataFrame] = {}
    by_label_s: dict[str, pd.DataFrame] = {}
    if plan.skipped_labels:
        old_frames = _previous_rows(out_dir, "frames", plan.skipped_labels)
        old_summary = _previous_rows(out_dir, "summary", plan.skipped_labels)
        if old_frames is not None:
            by_label_f = dict(tuple(old_frames.groupby("file", sort=False)))
        if old_summary is not None and old_frames is not None:
            old_summary = _current_summary(old_summary, old_frames)
        if old_summary is not None:
            by_label_s = dict(tuple(old_summary.groupby("file", sort=False)))
    new_summary: dict[str, pd.DataFrame] = {}
    if parts.frames:
        # One summary over every cleaned file: far cheaper than one groupby per file.
        cleaned = pd.concat([parts.frames[i] for i in sorted(parts.frames)], ignore_index=True)
        new_summary = dict(tuple(summarize(cleaned, parts.coverage).groupby("file", sort=False)))
    ordered_frames: list[pd.DataFrame] = []
    ordered_summary: list[pd.DataFrame] = []
    for i, f in enumerate(plan.files):
        if i in parts.frames:
            ordered_frames.append(parts.frames[i])
            if f.label in new_summary:
                ordered_summary.append(new_summary[f.label])
        elif plan.rows[i]["status"] == STATUS_SKIPPED:
            if f.label in by_label_f:
                ordered_frames.append(by_label_f[f.label])
            if f.label in by_label_s:
                ordered_summary.append(by_label_s[f.label])
    frames = _concat(ordered_frames, pandas_dtypes("frames"), FRAMES_COLUMNS)
    summary = _concat(ordered_summary, pandas_dtypes("summary"), SUMMARY_COLUMNS)
    frames.attrs.clear()
    summary.attrs.clear()
    return frames, summary
