"""The ``mocap-clean`` command line (typer). Every command is a thin call into the library.

Output: ``--json`` writes machine output on stdout and nothing else there; human tables go to stdout
otherwise; progress bars, per-file failures and errors go to stderr.

Exit codes: 0 success; 1 some files of a batch failed (others were cleaned) or some frames stayed
unresolved; 2 bad usage, options, configuration or input, found before any work where it can be
(a :class:`~mocap_clean.MocapError` prints one line ``error: <message>`` on stderr, with no
traceback; a bug still shows its traceback), or a batch whose every file failed for its content.

Adding a command: write a function with typer annotations in this module (or in a module imported
at its end) and decorate it with ``@command()``; it gets the same error handling and exit codes.
"""

from __future__ import annotations

import enum
import functools
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from . import __version__, glossary
from .cli_output import (
    print_batch,
    print_failures,
    print_json,
    stderr_console,
    stdout_console,
)
from .engines import Engine
from .errors import ConfigError, MocapError, MocapWarning
from .io import READERS, normalise_read_options, read_motion
from .io.aliases import check_aliases, parse_alias, read_aliases
from .io.atomic import check_writable_folder
from .motion import FrameRange

# The commands import the modules they run (batch, pipeline, reports) and rich inside their
# bodies: those pull in pandas, pyarrow and the estimators' kernels, which `--help` never needs.

__all__ = ["EXIT_FAILED", "EXIT_OK", "EXIT_USAGE", "app", "command"]

EXIT_OK = 0
EXIT_FAILED = 1  # some files failed or some frames unresolved
EXIT_USAGE = 2  # bad usage, configuration or input, before any work

app = typer.Typer(
    name="mocap-clean",
    help="Find and correct implausible joint orientations in motion-capture takes with per-joint "
    "Rigid Maps: train on good takes, clean any number of files, report what changed.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_show_locals=False,
)

F = TypeVar("F", bound=Callable[..., Any])


def command(name: str | None = None, **kwargs: Any) -> Callable[[F], F]:
    """Register a CLI command whose :class:`MocapError` becomes ``error: …`` and exit 2."""

    def decorate(func: F) -> F:
        @functools.wraps(func)
        def run(*args: Any, **kw: Any) -> Any:
            with warnings.catch_warnings():
                warnings.showwarning = _warning_line
                try:
                    return func(*args, **kw)
                except MocapError as exc:
                    _error_line(exc)
                    raise typer.Exit(EXIT_USAGE) from None

        app.command(name, **kwargs)(run)
        return func

    return decorate


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"mocap-clean {__version__}")
        raise typer.Exit(EXIT_OK)


@app.callback()
def _main(
    version: Annotated[
        bool,
        typer.Option(
            "--version", help="Print the version and exit.", is_eager=True, callback=_print_version
        ),
    ] = False,
) -> None:
    """Find and correct implausible joint orientations in motion-capture takes."""


#: the words each command's output uses, defined in its --help (from the glossary)
_CLEAN_WORDS = ("tested", "gaps", "valid", "invalid", "corrected", "unresolved", "novel",
                "novel_corrected", "novel_left", "one_sided", "max_correction_deg",
                "poor_coverage")  # fmt: skip
_REPORT_WORDS = (*_CLEAN_WORDS, "node_coverage", "threshold")
_TRAIN_WORDS = ("threshold", "training_frames", "patterns", "epochs", "converged")
#: rigidmap.RigidMap's defaults (the paper's method), the local method's
#: (mocap_clean.training.LOCAL_MAP_DEFAULTS) and the nodes of a near-constant joint
#: (mocap_clean.training.CONSTANT_MAX_NODES), for --help without importing them (a test checks)
_MAP_DEFAULTS = {"n_nodes": 2000, "max_epochs": 30, "local_n_nodes": 250, "local_max_epochs": 10,
                 "constant_max_nodes": 64}  # fmt: skip


# -------------------------------------------------------------------------------- helpers
def _error_line(exc: BaseException) -> None:
    text = " ".join(str(exc).split())
    typer.echo(f"error: {text}", err=True)


_show_warning = warnings.showwarning


def _warning_line(message: Warning | str, category: type[Warning], *args: Any, **kw: Any) -> None:
    """A tolerated defect of an input (:class:`MocapWarning`) as one ``warning: …`` line."""
    if issubclass(category, MocapWarning):
        typer.echo(f"warning: {' '.join(str(message).split())}", err=True)
    else:
        _show_warning(message, category, *args, **kw)


def _split(values: Sequence[str] | None) -> list[str] | None:
    """Joint lists accept repeated options and comma-separated names."""
    if not values:
        return None
    out = [v.strip() for item in values for v in item.split(",") if v.strip()]
    return out or None


def _parse_value(text: str) -> Any:
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _frame_range(frames: str | None, time: str | None) -> FrameRange | None:
    """``--frames`` or ``--time`` as a :class:`~mocap_clean.motion.FrameRange` (None: all)."""
    if frames is not None and time is not None:
        raise ConfigError("give --frames or --time, not both")
    if frames is not None:
        return FrameRange.parse(frames, "frames")
    if time is not None:
        return FrameRange.parse(time, "seconds")
    return None


def _aliases(items: Sequence[str] | None, table: Path | None) -> dict[str, str] | None:
    """``--aliases FILE`` then ``--alias TAKE=MODEL`` (the options win over the file)."""
    merged = read_aliases(table) if table is not None else {}
    merged.update(check_aliases(parse_alias(item) for item in items or ()))
    return merged or None


def _read_options(items: Sequence[str] | None, *, typed: bool = True) -> dict[str, dict[str, Any]]:
    """``--read-option c3d.kind=angles`` → ``{".c3d": {"kind": "angles"}}`` (``""`` key untyped)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--read-option expects TYPE.KEY=VALUE, got {item!r}")
        kind, dot, name = key.partition(".")
        if not dot:
            if typed:
                raise ConfigError(
                    f"--read-option {item!r}: name the file type, e.g. c3d.{key}={value}"
                )
            kind, name = "", key
        else:
            kind = "." + kind.lower()
            if kind not in READERS:
                raise ConfigError(
                    f"--read-option {item!r}: unknown file type {kind!r} "
                    f"(expected one of {', '.join(sorted(READERS))})"
                )
        out.setdefault(kind, {})[name] = _parse_value(value)
    normalise_read_options({k: v for k, v in out.items() if k})  # refuses names no reader takes
    return out


class Method(enum.StrEnum):
    """The maps' method (:data:`mocap_clean.models.METHODS`)."""

    LOCAL = "local"  # the local boundary with temporal evidence, the default
    PAPER = "paper"  # the published method
    DEFAULT = "default"  # the old name of "local", still accepted


class Novel(enum.StrEnum):
    """What ``clean`` does with novel motion (:data:`mocap_clean.cleanup.NOVEL_MODES`)."""

    REPORT = "report"  # report it, leave it as it is (the default)
    CORRECT = "correct"  # correct it like a glitch (still reported as novel)


# Options shared by several commands.
ReadOption = Annotated[
    list[str] | None,
    typer.Option(
        "--read-option",
        help="Reader option TYPE.KEY=VALUE, repeatable (e.g. c3d.kind=angles, c3d.tree=tree.toml).",
    ),
]
JsonFlag = Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout.")]
JointsOption = Annotated[
    list[str] | None, typer.Option("--joints", help="Only these joints (repeat or comma-separate).")
]
OverwriteFlag = Annotated[
    bool,
    typer.Option(
        "--overwrite", help="Replace existing outputs (model folder, files) made some other way."
    ),
]
DryRunFlag = Annotated[
    bool, typer.Option("--dry-run", help="Say what would be done; write nothing.")
]
ForceFlag = Annotated[
    bool, typer.Option("--force", help="Redo the work even when its outputs are up to date.")
]
FramesOption = Annotated[
    str | None,
    typer.Option(
        "--frames",
        metavar="START:STOP",
        help="Only these frames: the file's frame numbers from 0, half-open like a Python slice "
        "(100:900 is frames 100 to 899; 100: and :900 leave an end open; a STOP past the end "
        "means the end). clean: written files keep every frame.",
    ),
]
TimeOption = Annotated[
    str | None,
    typer.Option(
        "--time",
        metavar="START:STOP",
        help="Only these seconds from the first frame, half-open (2.5:10 is the frames at "
        "2.5 s <= t < 10 s). Not with --frames.",
    ),
]
NovelOption = Annotated[
    Novel,
    typer.Option(
        "--novel",
        help="Novel motion (smooth, outside the learned region): report it and leave it as it "
        'is ("report", the default) or correct it like a glitch ("correct").',
    ),
]


# -------------------------------------------------------------------------------- inspect
@command()
def inspect(
    file: Annotated[Path, typer.Argument(help="A motion file (.bvh .c3d .csv .parquet .mot).")],
    json_out: JsonFlag = False,
    read_option: ReadOption = None,
    frames: FramesOption = None,
    time: TimeOption = None,
) -> None:
    """Describe a motion file: skeleton, frames, frame rate, gaps.

    Gaps are cells (frame, joint) without data, counted over every joint and, as `report`
    counts them with a model of the default joints, over the joints that are not roots.
    """
    span = _frame_range(frames, time)
    options = _read_options(read_option, typed=False)
    merged = {**options.get("", {}), **options.get(file.suffix.lower(), {})}
    motion = read_motion(file, **merged)
    n_file = motion.n_frames
    if span is not None:
        part = span.indices(motion)
        motion = motion.select_frames(part)
    info = motion.summary()
    parents = [int(p) for p in motion.parents]
    gaps = (~motion.valid).sum(axis=0)
    non_root = [i for i, p in enumerate(parents) if p >= 0]
    info["gaps_non_root"] = int(gaps[non_root].sum())
    if span is not None:
        info["range"] = f"{part.start}:{part.stop}"
        info["file_frames"] = n_file
    joints = [
        {
            "name": name,
            "parent": motion.joint_names[p] if p >= 0 else None,
            "rotation_order": motion.rotation_orders[i],
            "gaps": int(gaps[i]),
        }
        for i, (name, p) in enumerate(zip(motion.joint_names, parents, strict=True))
    ]
    if json_out:
        info = {k: v for k, v in info.items() if k not in ("joint_names", "rotation_orders")}
        info["n_joints"] = info.pop("joints")
        print_json({**info, "joints": joints})
        return
    from rich.table import Table

    console = stdout_console()
    head = Table(title=str(file), show_header=False)
    for key in ("format", "frames", "joints", "frame_rate", "duration_s"):
        head.add_row(key, str(info[key]))
    if span is not None:
        head.add_row("range", f"frames {info['range']} of {n_file} (half-open, from 0)")
    head.add_row("gaps, all joints", str(info["gaps"]))
    head.add_row(f"gaps, {len(non_root)} non-root joints", str(info["gaps_non_root"]))
    console.print(head)
    table = Table(title="joints")
    for col in ("joint", "parent", "rotation order", "gaps"):
        table.add_column(col, justify="right" if col == "gaps" else "left")
    for j in joints:
        table.add_row(j["name"], j["parent"] or "-", j["rotation_order"] or "-", str(j["gaps"]))
    console.print(table)


# ---------------------------------------------------------------------------------- train
@command(epilog=glossary.help_epilog(_TRAIN_WORDS, relations_too=False))
def train(
    inputs: Annotated[list[Path], typer.Argument(help="Files and/or folders of good takes.")],
    out: Annotated[Path, typer.Option("--out", help="The model folder to write.")],
    method: Annotated[
        Method,
        typer.Option(
            help='The maps\' method: "local" (the local boundary, the default) or "paper" (the '
            'published method); "default" is the old name of "local".'
        ),
    ] = Method.LOCAL,
    joints: JointsOption = None,
    exclude: Annotated[
        list[str] | None, typer.Option(help="Joints not to model (repeat or comma-separate).")
    ] = None,
    include_root: Annotated[
        bool,
        typer.Option(
            "--include-root",
            help="Model the root joints too (their orientation in the room); needed for angle "
            "files such as Plug-in-Gait, where every joint angle is a root.",
        ),
    ] = False,
    nodes: Annotated[
        int | None,
        typer.Option(
            help=f"Map nodes per joint (n_nodes; default {_MAP_DEFAULTS['local_n_nodes']} with "
            f"the local method, {_MAP_DEFAULTS['n_nodes']} with the paper's, at most "
            f"{_MAP_DEFAULTS['constant_max_nodes']} for a joint that barely moves)."
        ),
    ] = None,
    epochs: Annotated[
        int | None,
        typer.Option(
            help=f"Most training epochs (max_epochs; default {_MAP_DEFAULTS['local_max_epochs']} "
            f"with the local method, {_MAP_DEFAULTS['max_epochs']} with the paper's); training "
            "stops earlier once converged."
        ),
    ] = None,
    layout: Annotated[str | None, typer.Option(help="Node layout on S³ (e.g. superfib).")] = None,
    max_patterns: Annotated[
        int, typer.Option(help="Most training frames per joint (evenly strided).")
    ] = 20_000,
    seed: Annotated[int, typer.Option(help="Seed of the maps.")] = 0,
    jobs: Annotated[
        int | None, typer.Option(help="Joints trained at once (default one per CPU).")
    ] = None,
    overwrite: OverwriteFlag = False,
    dry_run: DryRunFlag = False,
    json_out: JsonFlag = False,
    read_option: ReadOption = None,
    frames: FramesOption = None,
    time: TimeOption = None,
) -> None:
    """Train one Rigid Map per joint on recordings known to be good (--frames/--time: on the
    good part of each take only)."""
    from .trainer import train_model

    params: dict[str, Any] = {}
    if nodes is not None:
        params["n_nodes"] = nodes
    if epochs is not None:
        params["max_epochs"] = epochs
    if layout is not None:
        params["layout"] = layout
    result = train_model(
        inputs,
        out,
        joints=_split(joints),
        exclude=_split(exclude) or (),
        exclude_root=not include_root,
        method=method.value,
        max_patterns=max_patterns,
        seed=seed,
        map_params=params,
        jobs=jobs,
        overwrite=overwrite,
        dry_run=dry_run,
        read_options=_read_options(read_option),
        frames=_frame_range(frames, time),
    )
    if json_out:
        print_json(result.to_dict())
        return
    console = stdout_console()
    if result.models is None:
        console.print(f"would train a model on {len(result.files)} files into {out}")
        return
    from rich import box
    from rich.table import Table

    info = result.to_dict()
    table = Table(
        title=f"model {out} ({len(info['joints'])} joints, {result.seconds:.1f} s)",
        box=box.SIMPLE_HEAD,
        show_edge=False,
    )
    heads = ("joint", "threshold\n(deg)", "training\nframes", "patterns", "epochs", "converged")
    for col in heads:
        table.add_column(col, justify="left" if col == "joint" else "right", no_wrap=True)
    for name, j in info["joints"].items():
        table.add_row(
            name,
            f"{j['threshold_deg']:.2f}",
            str(j["training_frames"]),
            str(j["patterns"]),
            str(j["epochs"]),
            "yes" if j["converged"] else "no",
        )
    console.print(table)
    for name, why in info["skipped_joints"].items():
        console.print(f"not modelled: {name} ({why})")
    for line in glossary.legend_lines(_TRAIN_WORDS):
        console.print(line, style="dim", markup=False, highlight=False, soft_wrap=False)


# ---------------------------------------------------------------------------------- clean
@command(epilog=glossary.help_epilog(_CLEAN_WORDS))
def clean(
    inputs: Annotated[list[Path], typer.Argument(help="Files and/or folders to clean.")],
    out: Annotated[Path, typer.Option("--out", help="Output folder: cleaned files + reports.")],
    model: Annotated[
        Path | None,
        typer.Option(
            "--model",
            help="A model folder from `train`. Without it the inputs train on themselves "
            "(each take cleaned by models that did not see it; the model saved in OUT/model).",
        ),
    ] = None,
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 2,
    engine: Annotated[
        Engine, typer.Option(help="process (a local pool) or dask (a Dask cluster).")
    ] = Engine.PROCESS,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address (tcp://host:port).")
    ] = None,
    halvings: Annotated[int, typer.Option(help="Halvings of the dichotomic correction.")] = 20,
    joints: JointsOption = None,
    novel: NovelOption = Novel.REPORT,
    force: ForceFlag = False,
    overwrite: OverwriteFlag = False,
    dry_run: DryRunFlag = False,
    json_out: JsonFlag = False,
    read_option: ReadOption = None,
    frames: FramesOption = None,
    time: TimeOption = None,
    alias: Annotated[
        list[str] | None,
        typer.Option(
            "--alias",
            metavar="TAKE=MODEL",
            help="The take calls a model joint by another name, e.g. "
            "LeftHandIndex1=LeftFingerBase (repeatable).",
        ),
    ] = None,
    aliases: Annotated[
        Path | None,
        typer.Option(
            "--aliases",
            metavar="FILE",
            help='A table of aliases: CSV rows TAKE,MODEL or TOML lines TAKE = "MODEL".',
        ),
    ] = None,
) -> None:
    """Clean files with a trained model, or with none (self-trained); write the cleaned files and
    parquet reports to --out.

    With --frames/--time only that range of each file is tested and corrected; the cleaned files
    keep every frame. A second clean into the same --out with another model or settings needs
    --overwrite; the same model and settings again only redo the files whose input changed."""
    from .batch import clean_batch

    options = dict(
        workers=workers,
        engine=engine.value,
        scheduler=scheduler,
        force=force,
        dry_run=dry_run,
        overwrite=overwrite,
        halvings=halvings,
        joints=_split(joints),
        novel=novel.value,
        read_options=_read_options(read_option),
        frames=_frame_range(frames, time),
        aliases=_aliases(alias, aliases),
    )
    if model is None:
        result = _self_clean(inputs, out, options, json_out)
    else:
        result = clean_batch(inputs, model, out, **options)
    print_failures(result)
    for line in result.poor_coverage_messages:
        typer.echo(f"warning: {line}", err=True)
    if json_out:
        print_json(result.to_dict())
    elif not result.all_bad_input:
        print_batch(result, stdout_console())
    raise typer.Exit(result.exit_code)


def _self_clean(inputs: list[Path], out: Path, options: dict[str, Any], quiet: bool) -> Any:
    """``clean`` without ``--model``: train on the inputs, clean them (:mod:`.selftrain`)."""
    from .selftrain import self_clean

    console = stdout_console()
    say = (lambda line: None) if quiet else (lambda line: console.print(line, markup=False))
    say(f"no --model: training on the inputs themselves (models in {out / 'model'})")
    dry_run = options.pop("dry_run")
    done = self_clean(inputs, out, dry_run=dry_run, log=say, **options)
    if done.batch is None:
        if quiet:
            print_json({"dry_run": True, "self_trained": True, "planned": done.planned_files})
        say(f"dry run: would self-train and clean {len(done.planned_files)} files into {out}")
        raise typer.Exit(0)
    for label, info in done.trained.items():
        how = "reused, self-trained earlier" if info.get("reused") else "self-trained"
        say(
            f"{label}: {how} on {info['takes']} takes, {info['folds']} folds, "
            f"{info['rounds']} round{'s' if info['rounds'] != 1 else ''}, "
            f"{info['left_out_cells']} cells left out as glitches ({info['seconds']:.1f} s)"
        )
        say(f"reuse with --model {out / label}")
    return done.batch


# --------------------------------------------------------------------------------- report
@command(epilog=glossary.help_epilog(_REPORT_WORDS))
def report(
    out_dir: Annotated[Path, typer.Argument(help="An output folder written by `clean`.")],
    plots: Annotated[
        Path | None, typer.Option("--plots", help="Write PNG plots into this folder.")
    ] = None,
    model: Annotated[
        Path | None,
        typer.Option("--model", help="The model used, to draw the learned region in the plots."),
    ] = None,
    html_page: Annotated[
        bool,
        typer.Option(
            "--html",
            help="Write OUT_DIR/report.html: tables, warnings, plots and a skeleton viewer of "
            "each take, in one file that opens offline.",
        ),
    ] = False,
    json_out: JsonFlag = False,
) -> None:
    """Summarise the reports of an output folder (plots with --plots, a web page with --html)."""
    from .reports import (
        STATUS_FAILED,
        count_rows,
        coverage_warnings,
        print_summary,
        read_reports,
        summarize,
    )

    tables = read_reports(out_dir)
    written: list[Path] = []
    not_drawn: list[Any] = []
    plot_lines: list[str] = []
    if plots is not None:
        check_writable_folder(plots, what="plots folder")
        from .plots import plot_reports

        try:
            import matplotlib  # noqa: F401
        except ImportError:
            raise ConfigError("--plots needs matplotlib: pip install 'mocap-clean[plot]'") from None
        plotted = plot_reports(out_dir, plots, models=model, overwrite=True, reports=tables)
        written, not_drawn, plot_lines = plotted.written, plotted.not_drawn, plotted.lines()
    page: Path | None = None
    if html_page:
        from .html_report import write_html_report

        page = write_html_report(out_dir, models=model, reports=tables)
    manifest = tables.get("manifest")
    frames = tables.get("frames")
    failed = int((manifest["status"] == STATUS_FAILED).sum()) if manifest is not None else 0
    unresolved = int(frames["unresolved"].sum()) if frames is not None else 0
    if json_out:
        summary = tables.get("summary")
        counted = summary if summary is not None or frames is None else summarize(frames)

        def counts(by: str) -> list[dict[str, Any]]:
            """Cell counts per file or per joint (from the summary, else the frames)."""
            if counted is None or not len(counted):
                return []
            return count_rows(counted, by).reset_index().to_dict(orient="records")

        print_json(
            {
                "out_dir": str(out_dir),
                "failed": failed,
                "unresolved_cells": unresolved,
                "files": counts("file"),
                "joints": counts("joint"),
                "poor_coverage": []
                if counted is None
                else coverage_warnings(counted).to_dict(orient="records"),
                "summary": [] if summary is None else summary.to_dict(orient="records"),
                "manifest": [] if manifest is None else manifest.to_dict(orient="records"),
                "plots": [str(p) for p in written],
                "not_drawn": [vars(n) for n in not_drawn],
                "html": None if page is None else str(page),
            }
        )
    else:
        console = stdout_console()
        print_summary(out_dir, console, reports=tables)
        if plots is not None:
            for line in plot_lines:
                console.print(line, markup=False, highlight=False)
            console.print(f"{len(written)} plots in {plots}", markup=False, highlight=False)
        if page is not None:
            console.print(f"report page: {page}", markup=False, highlight=False)
    raise typer.Exit(EXIT_FAILED if (failed or unresolved) else EXIT_OK)


# ------------------------------------------------------------------------------------ run
@command()
def run(
    pipeline: Annotated[Path, typer.Argument(help="A pipeline TOML file (see pipelines/).")],
    overwrite: OverwriteFlag = False,
    force: ForceFlag = False,
    dry_run: DryRunFlag = False,
    json_out: JsonFlag = False,
) -> None:
    """Run a pipeline file: train, clean, report. Paths in the file are relative to it."""
    from .pipeline import run_pipeline

    err = stderr_console()
    result = run_pipeline(
        pipeline,
        overwrite=overwrite,
        force=force,
        dry_run=dry_run,
        console=err if json_out else stdout_console(),
        log=lambda line: err.print(line, markup=False, highlight=False),
    )
    if result.clean is not None:
        print_failures(result.clean)
    if json_out:
        print_json(result.to_dict())
    raise typer.Exit(result.exit_code)


@command()
def experiment(
    name: Annotated[
        str, typer.Argument(help="range | epochs | nodes | patterns | irregular | all.")
    ],
    repeats: Annotated[
        int | None,
        typer.Option("--repeats", min=1, help="Repeats per setting (default 10; 2 with --quick)."),
    ] = None,
    out: Annotated[
        Path, typer.Option("--out", help="Directory for <name>.parquet and <name>.png.")
    ] = Path("experiments"),
    figures: Annotated[
        Path | None, typer.Option("--figures", help="Directory for the PNGs (default: --out).")
    ] = None,
    quick: Annotated[
        bool, typer.Option("--quick", help="Reduced sizes: every experiment in under 2 minutes.")
    ] = False,
    seed: Annotated[int, typer.Option("--seed", help="Base seed of the run.")] = 0,
    workers: Annotated[
        int, typer.Option("--workers", min=1, help="Processes, one thread each.")
    ] = 2,
) -> None:
    """Reproduce the paper's experiments on a virtual limb (Figure 2 panels, plus `irregular`).

    Prints the paths of the tables on stdout; progress goes to stderr.
    """
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    # The experiments live in the checkout's lab/ bench, beside the package, not in the wheel.
    checkout = str(Path(__file__).resolve().parents[1])
    if Path(checkout, "lab", "experiments.py").is_file() and checkout not in sys.path:
        sys.path.append(checkout)
    try:
        from lab.experiments import EXPERIMENTS, run_experiment
    except ModuleNotFoundError as exc:
        if exc.name not in ("lab", "lab.experiments"):
            raise
        raise ConfigError(
            "the experiment command runs from a source checkout of mocap-clean: lab/ not found"
        ) from None

    if name not in (*EXPERIMENTS, "all"):
        raise ConfigError(
            f"Unknown experiment {name!r}; expected one of {', '.join(EXPERIMENTS)} or 'all'."
        )
    check_writable_folder(out)
    if figures is not None:
        check_writable_folder(figures, what="figures folder")
    bar = Progress(
        TextColumn("[bold]experiment"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[label]}"),
        console=stderr_console(),
    )
    with bar:
        task = bar.add_task(name, total=None, label="")

        def progress(done: int, total: int, label: str) -> None:
            bar.update(task, completed=done, total=total, label=label)

        run_experiment(
            name,
            repeats=repeats,
            out=out,
            figures=figures,
            quick=quick,
            seed=seed,
            workers=workers,
            progress=progress,
        )
    for n in EXPERIMENTS if name == "all" else (name,):
        typer.echo(str(out / f"{n}.parquet"))


def main() -> None:  # pragma: no cover - the console script is `app` itself
    app(prog_name="mocap-clean")
