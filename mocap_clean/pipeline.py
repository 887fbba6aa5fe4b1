"""Pipeline files: train → clean → report, declared in TOML and run with ``mocap-clean run FILE``.

Schema (every path is relative to the folder of the pipeline file; every section is optional, but a
pipeline does at least one of train and clean)::

    [read]                          # reader options per file type, for training and cleaning
    c3d = { kind = "angles" }       # e.g. Plug-in-Gait angle points; or { tree = "my_tree.toml" }

    [train]
    inputs = ["../fixtures/train"]  # files and/or folders (recursive); omitted: the [clean]
                                    # inputs train on themselves (mocap_clean.selftrain), the
                                    # model saved in <[clean] out>/model
    model = "../out/model"          # the model folder written (not with self-training)
    folds = 2                       # self-training only: folds of takes (of time for one take)
    rounds = 2                      # self-training only: most rounds of leaving glitches out
    method = "local"                # "local" (the local boundary, the default) or "paper"
    joints = []                     # joints to model (default: all but the root)
    exclude = []                    # joints not to model
    exclude_root = true             # false: model the roots too (Plug-in-Gait angle files)
    frames = "100:900"              # train on these frames of each file only (half-open, 0-based)
    time = "2.5:10"                 # or these seconds (frames with 2.5 <= t < 10); not both
    max_patterns = 20000
    seed = 0
    jobs = 0                        # joints trained at once (0: one per CPU)

    [train.map]                     # rigidmap.RigidMap parameters
    layout = "superfib"
    n_nodes = 500

    [clean]
    inputs = ["../fixtures/takes"]
    out = "../out/cleaned"
    model = "..."                   # only without [train]: the model to use (omitted: the
                                    # inputs train on themselves, as [train] without inputs)
    workers = 2
    engine = "process"              # or "dask"
    scheduler = "tcp://host:8786"   # dask only; default a local cluster
    halvings = 20
    joints = []                     # clean only these joints (default: all modelled)
    novel = "report"                # novel motion (smooth, outside the learned region): "report"
                                    # leaves it as it is, "correct" corrects it like a glitch
    frames = "100:900"              # test and correct only these frames (files keep every frame)
    time = "2.5:10"                 # or these seconds; not both
    aliases = { LeftHandIndex1 = "LeftFingerBase" }   # take joint = model joint; or a table
                                    # file: aliases = "aliases.csv" (mocap_clean.io.aliases)

    [report]
    plots = false                   # true: PNG plots (needs the plot extra)
    plots_dir = "../out/plots"      # default <out>/plots
    html = false                    # true: <out>/report.html (tables, plots, skeleton viewer)

:func:`mocap_clean.trainer.train_model` is the training step on its own (the CLI's ``train`` command
calls it; this module re-exports it).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from .batch import ENGINES, BatchResult, clean_batch
from .cleanup import NOVEL_MODES
from .errors import ConfigError
from .html_report import write_html_report
from .io import READERS
from .io.aliases import check_aliases, read_aliases
from .io.atomic import check_writable_folder
from .io.discovery import discover_inputs
from .models import METHODS, canonical_method
from .motion import FrameRange
from .plots import plot_reports
from .reports import STATUS_CLEANED, STATUS_PLANNED, STATUS_SKIPPED, print_summary
from .selftrain import SelfTraining, self_clean
from .trainer import TrainResult, map_parameter_names, train_model

__all__ = [
    "CleanStep",
    "Pipeline",
    "PipelineResult",
    "ReportStep",
    "TrainResult",
    "TrainStep",
    "load_pipeline",
    "map_parameter_names",
    "run_pipeline",
    "train_model",
]

# Reader options that name a file: resolved relative to the pipeline file like every other path.
_PATH_OPTIONS = ("tree",)


# ---------------------------------------------------------------------------- pipeline file
@dataclass
class TrainStep:
    inputs: list[Path] | None  # None: the clean step's inputs train on themselves
    model: Path
    method: str = "local"
    joints: list[str] | None = None
    exclude: list[str] = field(default_factory=list)
    exclude_root: bool = True
    max_patterns: int = 20_000
    seed: int = 0
    jobs: int | None = None
    map_params: dict[str, Any] = field(default_factory=dict)
    frames: FrameRange | None = None
    self_training: SelfTraining = field(default_factory=SelfTraining)


@dataclass
class CleanStep:
    inputs: list[Path]
    out: Path
    model: Path
    workers: int = 2
    engine: str = "process"
    scheduler: str | None = None
    halvings: int = 20
    joints: list[str] | None = None
    novel: str = "report"
    frames: FrameRange | None = None
    aliases: dict[str, str] = field(default_factory=dict)
    self_trained: bool = False  # no model given: the inputs train on themselves


@dataclass
class ReportStep:
    plots: bool = False
    plots_dir: Path | None = None
    html: bool = False


@dataclass
class Pipeline:
    """A validated pipeline file; every path is already resolved against the file's folder."""

    path: Path
    train: TrainStep | None
    clean: CleanStep | None
    report: ReportStep | None
    read_options: dict[str, dict[str, Any]] = field(default_factory=dict)


class _Table:
    """One TOML table being validated: typed getters, then :meth:`done` rejects unknown keys."""

    def __init__(self, file: Path, name: str, data: Any):
        self.file = file
        self.name = name
        if not isinstance(data, dict):
            self.fail(None, f"must be a table, got {type(data).__name__}")
        self.data: dict[str, Any] = data
        self.used: set[str] = set()

    def fail(self, key: str | None, message: str) -> NoReturn:
        where = f"[{self.name}]" + (f" {key}" if key else "")
        raise ConfigError(f"{where}: {message}", file=self.file)

    def _get(self, key: str, default: Any) -> Any:
        self.used.add(key)
        return self.data.get(key, default)

    def string(self, key: str, default: Any = ..., choices: Sequence[str] | None = None) -> Any:
        value = self._get(key, default)
        if value is ...:
            self.fail(key, "is required")
        if value is not None and not isinstance(value, str):
            self.fail(key, f"expected a string, got {value!r}")
        if choices is not None and value not in choices:
            self.fail(key, f"expected one of {', '.join(choices)}, got {value!r}")
        return value

    def integer(self, key: str, default: int, minimum: int) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"expected an integer, got {value!r}")
        if value < minimum:
            self.fail(key, f"expected at least {minimum}, got {value}")
        return int(value)

    def boolean(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {value!r}")
        return value

    def strings(self, key: str, default: Any = None) -> list[str] | None:
        value = self._get(key, default)
        if value is None:
            return None
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.fail(key, f"expected a list of strings, got {value!r}")
        return list(value)

    def path(self, key: str, default: Any = ...) -> Path | None:
        value = self.string(key, default)
        return None if value is None else (self.file.parent / value)

    def paths(self, key: str) -> list[Path]:
        if key not in self.data:
            self.fail(key, "is required")
        values = self.strings(key)
        if not values:
            self.fail(key, "lists no file or folder")
        return [self.file.parent / v for v in values]

    def done(self, subtables: Sequence[str] = ()) -> None:
        unknown = [k for k in self.data if k not in self.used and k not in subtables]
        if unknown:
            known = sorted(self.used | set(subtables))
            self.fail(unknown[0], f"unknown key (expected one of {', '.join(known)})")


def _frame_range(table: _Table) -> FrameRange | None:
    """``frames = "START:STOP"`` or ``time = "START:STOP"`` (seconds), at most one of them."""
    frames, time = table.string("frames", None), table.string("time", None)
    if frames is not None and time is not None:
        table.fail("time", "give frames or time, not both")
    if frames is None and time is None:
        return None
    key, text = ("frames", frames) if frames is not None else ("time", time)
    try:
        return FrameRange.parse(text, "frames" if key == "frames" else "seconds")
    except ConfigError as exc:
        table.fail(key, exc.reason.replace(f"--{key} ", ""))


def _aliases(table: _Table) -> dict[str, str]:
    """``aliases = { TAKE = "MODEL" }`` or ``aliases = "table.csv"`` (relative to the file)."""
    value = table._get("aliases", None)
    if value is None:
        return {}
    if isinstance(value, str):
        return read_aliases(_rel(table.file.parent / value))
    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
        table.fail("aliases", f'expected a table of TAKE = "MODEL" or a file name, got {value!r}')
    try:
        return check_aliases(value.items())
    except ConfigError as exc:
        table.fail("aliases", exc.reason)


def _rel(path: Path) -> Path:
    return Path(os.path.normpath(path))


def _method(table: _Table) -> str:
    """``method`` of ``[train]``: one of :data:`~mocap_clean.models.METHODS` (``"default"``, the
    old name of ``"local"``, is read as it)."""
    value = table.string("method", "local")
    try:
        return canonical_method(value)
    except ConfigError:
        table.fail("method", f"expected one of {', '.join(METHODS)}, got {value!r}")


def load_pipeline(path: str | os.PathLike[str]) -> Pipeline:
    """Read and validate a pipeline file (schema in the module docstring).

    Raises
    ------
    ConfigError
        For a missing or malformed file, an unknown section or key, or a value of the wrong type;
        the message names the file, the section and the key.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError("pipeline file not found", file=p)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", file=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the pipeline: {exc}", file=p) from None
    unknown = [k for k in data if k not in ("read", "train", "clean", "report")]
    if unknown:
        raise ConfigError(
            f"unknown section [{unknown[0]}] (expected read, train, clean, report)", file=p
        )
    if "train" not in data and "clean" not in data:
        raise ConfigError("a pipeline needs a [train] or a [clean] section", file=p)

    read_options = _read_section(p, data["read"]) if "read" in data else {}
    train = _train_section(p, data["train"]) if "train" in data else None
    clean = _clean_section(p, data["clean"], train) if "clean" in data else None
    if train is not None and train.inputs is None and clean is None:
        raise ConfigError(
            "[train] inputs: is required without a [clean] section (whose inputs would train "
            "on themselves)",
            file=p,
        )
    report = None
    if "report" in data:
        report = _report_section(p, data["report"], clean)
    return Pipeline(path=p, train=train, clean=clean, report=report, read_options=read_options)


def _read_section(p: Path, data: Any) -> dict[str, dict[str, Any]]:
    """``[read]``: reader options per file type (paths to segment trees resolved)."""
    read_options: dict[str, dict[str, Any]] = {}
    table = _Table(p, "read", data)
    for key, value in table.data.items():
        suffix = "." + key.lower().lstrip(".")
        if suffix not in READERS:
            table.fail(key, f"unknown file type (expected one of {', '.join(sorted(READERS))})")
        if not isinstance(value, dict):
            table.fail(key, f"expected a table of reader options, got {value!r}")
        opts = dict(value)
        for name in _PATH_OPTIONS:
            if isinstance(opts.get(name), str) and opts[name].lower().endswith(".toml"):
                opts[name] = str(_rel(p.parent / opts[name]))
        read_options[suffix] = opts
    return read_options


def _train_section(p: Path, data: Any) -> TrainStep:
    t = _Table(p, "train", data)
    map_table = _Table(p, "train.map", t.data.get("map", {}))
    allowed = map_parameter_names()
    for key in map_table.data:
        if key not in allowed:
            map_table.fail(key, f"unknown map parameter (expected one of {', '.join(allowed)})")
    own = "inputs" not in t.data  # self-training: the [clean] inputs train on themselves
    if own and "exclude" in t.data:
        t.fail("exclude", "is not used without inputs (self-training); list the joints instead")
    if own and "model" in t.data:
        t.fail("model", "is not used without inputs: self-training saves its model in "
               "<[clean] out>/model")  # fmt: skip
    train = TrainStep(
        inputs=None if own else [_rel(x) for x in t.paths("inputs")],
        model=Path() if own else _rel(t.path("model")),
        method=_method(t),
        joints=t.strings("joints") or None,
        exclude=t.strings("exclude") or [],
        exclude_root=t.boolean("exclude_root", True),
        max_patterns=t.integer("max_patterns", 20_000, 1),
        seed=t.integer("seed", 0, 0),
        jobs=t.integer("jobs", 0, 0) or None,
        map_params=dict(map_table.data),
        frames=_frame_range(t),
    )
    folds, rounds = t.integer("folds", 2, 2), t.integer("rounds", 2, 1)
    if not own and ("folds" in t.data or "rounds" in t.data):
        t.fail("folds" if "folds" in t.data else "rounds", "is for self-training (no inputs)")
    train.self_training = SelfTraining(folds=folds, time_folds=folds, max_rounds=rounds)
    t.done(subtables=("map",))
    return train


def _clean_section(p: Path, data: Any, train: TrainStep | None) -> CleanStep:
    c = _Table(p, "clean", data)
    model = c.path("model", None)
    if model is not None and train is not None:
        c.fail("model", "is set by [train] model; remove it from [clean]")
    out = _rel(c.path("out"))
    own = (model is None and train is None) or (train is not None and train.inputs is None)
    if model is None and train is not None and not own:
        model = train.model
    clean = CleanStep(
        inputs=[_rel(x) for x in c.paths("inputs")],
        out=out,
        model=out / "model" if own else _rel(model),  # type: ignore[arg-type]
        self_trained=own,
        workers=c.integer("workers", 2, 1),
        engine=c.string("engine", "process", choices=ENGINES),
        scheduler=c.string("scheduler", None),
        halvings=c.integer("halvings", 20, 0),
        joints=c.strings("joints") or None,
        novel=c.string("novel", "report", choices=NOVEL_MODES),
        frames=_frame_range(c),
        aliases=_aliases(c),
    )
    if clean.scheduler is not None and clean.engine != "dask":
        c.fail("scheduler", 'needs engine = "dask"')
    c.done()
    return clean


def _report_section(p: Path, data: Any, clean: CleanStep | None) -> ReportStep:
    r = _Table(p, "report", data)
    if clean is None:
        r.fail(None, "needs a [clean] section (the reports are written by the clean step)")
    plots_dir = r.path("plots_dir", None)
    report = ReportStep(
        plots=r.boolean("plots", False),
        plots_dir=_rel(plots_dir) if plots_dir is not None else None,
        html=r.boolean("html", False),
    )
    r.done()
    return report


# ------------------------------------------------------------------------------- running
@dataclass
class PipelineResult:
    """What :func:`run_pipeline` did: one entry per step that ran."""

    pipeline: Pipeline
    train: TrainResult | None = None
    clean: BatchResult | None = None
    plots: list[Path] = field(default_factory=list)
    html: Path | None = None
    planned_files: list[str] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        """The clean step's exit code (0 without one)."""
        return self.clean.exit_code if self.clean is not None else 0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (``mocap-clean run --json``)."""
        return {
            "pipeline": str(self.pipeline.path),
            "train": None if self.train is None else self.train.to_dict(),
            "clean": None if self.clean is None else self.clean.to_dict(),
            "plots": [str(p) for p in self.plots],
            "html": None if self.html is None else str(self.html),
            "planned_files": self.planned_files,
            "exit_code": self.exit_code,
        }


def _check_output_folders(pipe: Pipeline) -> None:
    """Every folder the pipeline will write, checked before the first step works."""
    if pipe.train is not None:
        check_writable_folder(pipe.train.model, what="model folder", beside=True)
    if pipe.clean is not None:
        check_writable_folder(pipe.clean.out)
        if pipe.report is not None and pipe.report.plots:
            plots_dir = pipe.report.plots_dir or (pipe.clean.out / "plots")
            check_writable_folder(plots_dir, what="plots folder")


def run_pipeline(
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    force: bool = False,
    dry_run: bool = False,
    progress: bool = True,
    console: Any = None,
    log: Callable[[str], None] | None = None,
) -> PipelineResult:
    """Run a pipeline file: train (or keep an up-to-date model), clean, report.

    Re-running is cheap: the model is kept when it was trained on the same files (by hash) with the
    same settings, and cleaned files whose input and configuration did not change are skipped.

    Parameters
    ----------
    path : path
        The pipeline TOML file. Its relative paths are relative to its folder.
    overwrite : bool
        Replace a model folder trained differently and existing output files not written by an
        earlier run of this pipeline.
    force : bool
        Train and clean again even when everything is up to date (replacing the model).
    dry_run : bool
        Check the file and the inputs and say what would be done; write nothing.
    progress : bool
        Progress bars on stderr.
    console : rich.console.Console, optional
        Where the report step prints its summary tables (nothing printed when None).
    log : callable(str), optional
        Receives one line per step ("model ... trained").

    Raises
    ------
    MocapError
        For a bad pipeline file or a bad input, before the step that needs it does any work.
    """
    pipe = load_pipeline(path)
    _check_output_folders(pipe)
    result = PipelineResult(pipeline=pipe)
    say = log or (lambda line: None)
    if pipe.clean is not None and pipe.clean.self_trained:
        result.clean = _run_self_trained(pipe, force, dry_run, overwrite, progress, say, result)
        if result.clean is None:
            return result
    elif pipe.train is not None and pipe.train.inputs is not None:
        t = pipe.train
        result.train = train_model(
            t.inputs,
            t.model,
            joints=t.joints,
            exclude=t.exclude,
            exclude_root=t.exclude_root,
            method=t.method,
            max_patterns=t.max_patterns,
            seed=t.seed,
            jobs=t.jobs,
            map_params=t.map_params,
            frames=t.frames,
            overwrite=overwrite or force,
            reuse=not force,
            dry_run=dry_run,
            progress=progress,
            read_options=pipe.read_options,
        )
        say(f"model {t.model}: {result.train.status} ({len(result.train.files)} training files)")
    if pipe.clean is not None and not pipe.clean.self_trained:
        c = pipe.clean
        if dry_run and not c.model.exists():
            # Nothing to plan against yet: list what would be cleaned.
            files = discover_inputs(c.inputs, exclude=[c.out, c.model])
            result.planned_files = [f.label for f in files]
            say(f"would clean {len(files)} files into {c.out} once the model is trained")
            return result
        result.clean = clean_batch(
            c.inputs,
            c.model,
            c.out,
            workers=c.workers,
            engine=c.engine,
            scheduler=c.scheduler,
            force=force,
            dry_run=dry_run,
            overwrite=overwrite,
            halvings=c.halvings,
            joints=c.joints,
            novel=c.novel,
            progress=progress,
            read_options=pipe.read_options,
            frames=c.frames,
            aliases=c.aliases,
        )
    if pipe.clean is not None and result.clean is not None:
        c, b = pipe.clean, result.clean
        say(
            f"cleaned into {c.out}: {b.count(STATUS_CLEANED)} cleaned, "
            f"{b.count(STATUS_SKIPPED)} up to date, {b.n_failed} failed, "
            f"{b.count(STATUS_PLANNED)} planned; "
            f"{b.n_corrected} cells corrected, {b.n_unresolved} unresolved"
        )
        for line in b.poor_coverage_messages:
            say(f"warning: {line}")
    if pipe.report is not None and pipe.clean is not None and not dry_run:
        if console is not None:
            print_summary(pipe.clean.out, console)
        if pipe.report.plots:
            try:  # only to say early that the plot extra is missing
                import matplotlib  # noqa: F401
            except ImportError:
                raise ConfigError(
                    "[report] plots: needs matplotlib (pip install 'mocap-clean[plot]')",
                    file=pipe.path,
                ) from None
            plots_dir = pipe.report.plots_dir or (pipe.clean.out / "plots")
            plotted = plot_reports(
                pipe.clean.out,
                plots_dir,
                models=pipe.clean.model,
                overwrite=True,
                read_options=pipe.read_options,
            )
            result.plots = plotted.written
            for line in plotted.lines():
                say(line)
            say(f"{len(result.plots)} plots in {plots_dir}")
        if pipe.report.html:
            result.html = write_html_report(
                pipe.clean.out, models=pipe.clean.model, read_options=pipe.read_options
            )
            say(f"report page: {result.html}")
    return result


def _run_self_trained(
    pipe: Pipeline,
    force: bool,
    dry_run: bool,
    overwrite: bool,
    progress: bool,
    say: Callable[[str], None],
    result: PipelineResult,
) -> BatchResult | None:
    """The clean step of a pipeline whose inputs train on themselves (:func:`self_clean`)."""
    c, t = pipe.clean, pipe.train
    assert c is not None
    train_options: dict[str, Any] = {}
    settings = SelfTraining()
    if t is not None:
        train_options = {
            "method": t.method, "exclude_root": t.exclude_root, "max_patterns": t.max_patterns,
            "seed": t.seed, "n_jobs": t.jobs, **t.map_params,
        }  # fmt: skip
        if t.joints is not None:
            train_options["joints"] = t.joints
        settings = t.self_training
    say(f"no model given: the inputs train on themselves (models in {c.out / 'model'})")
    done = self_clean(
        c.inputs, c.out, settings=settings, train_options=train_options,
        read_options=pipe.read_options, dry_run=dry_run, log=say, workers=c.workers,
        engine=c.engine, scheduler=c.scheduler, force=force, overwrite=overwrite,
        halvings=c.halvings, joints=c.joints, novel=c.novel, progress=progress,
    )  # fmt: skip
    if done.batch is None:
        result.planned_files = done.planned_files
        say(f"would self-train and clean {len(done.planned_files)} files into {c.out}")
    return done.batch
