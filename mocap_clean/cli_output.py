"""What the commands print: consoles, JSON, the batch's lines and its closing line in plain
words (:mod:`mocap_clean.cli` calls these)."""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path
from typing import Any

import typer

__all__ = [
    "jsonable",
    "outcome_line",
    "plural",
    "print_batch",
    "print_failures",
    "print_json",
    "stderr_console",
    "stdout_console",
]


def stdout_console() -> Any:
    from rich.console import Console

    return Console(file=sys.stdout, soft_wrap=True)


def stderr_console() -> Any:
    from rich.console import Console

    return Console(file=sys.stderr, soft_wrap=True)


def jsonable(value: Any) -> Any:
    """Plain JSON values: NaN/inf → null, numpy scalars → Python, paths → strings."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)


def print_json(value: Any) -> None:
    typer.echo(json.dumps(jsonable(value), indent=2, allow_nan=False))


def print_failures(result: Any) -> None:
    """One line per failed file on stderr: ``error:`` when every file failed for its content
    (exit 2, like one bad file under ``inspect``), else ``failed:`` (exit 1, the batch went on)."""
    word = "error" if result.all_bad_input else "failed"
    for file, error in result.failures:
        # "file:12: ..." as inspect prints a line number (the manifest keeps "line 12: ...")
        line = re.match(r"line (\d+): ", error or "")
        where = f"{file}:{line.group(1)}: {error[line.end() :]}" if line else f"{file}: {error}"
        typer.echo(f"{word}: {where}", err=True)


def print_batch(result: Any, console: Any) -> None:
    info = result.to_dict()
    if result.dry_run:
        console.print(
            f"dry run: would clean {info['planned']} files into {result.out_dir}, "
            f"{info['skipped']} up to date"
        )
        return
    console.print(
        f"{info['files']} files: {info['cleaned']} cleaned, {info['skipped']} up to date, "
        f"{info['failed']} failed; {info['corrected_cells']} cells corrected, "
        f"{info['unresolved_cells']} unresolved ({result.seconds:.1f} s)"
    )
    if result.replaced:
        names = ", ".join(result.replaced[:3]) + (", ..." if len(result.replaced) > 3 else "")
        console.print(
            f"replaced {plural(len(result.replaced), 'cleaned file')} ({names}) and the reports "
            "of an earlier clean with another model or settings (--overwrite)",
            markup=False,
            highlight=False,
        )
    if len(result.summary):
        from .reports import print_summary

        print_summary(result.out_dir, console, reports={"summary": result.summary})
    console.print(f"reports in {result.out_dir} (mocap-clean report {result.out_dir})")
    console.print(outcome_line(result), markup=False, highlight=False)


def plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def outcome_line(result: Any) -> str:
    """The plain closing line of ``clean``: glitch cells corrected, and novel motion (left as it
    is, or corrected as asked) when there was some."""
    glitches, files = result.n_glitches_corrected, result.n_glitch_files
    line = (
        f"{plural(glitches, 'glitch cell')} corrected in {plural(files, 'file')}"
        if glitches
        else "no glitch cells corrected"
    )
    novel, fixed = result.n_novel, result.n_novel_corrected
    if fixed:
        line += (
            f"; {plural(fixed, 'cell')} of new motion outside the model corrected as asked "
            "(--novel correct)"
        )
    if novel - fixed:
        line += (
            f"; {plural(novel - fixed, 'cell')} of new motion outside the model left as "
            + ("they are" if novel - fixed > 1 else "it is")
            + " (see report)"
        )
    return line
