"""Progress bars on stderr (rich) for the long steps: reading, cleaning and training."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["FileProgress", "JointProgress"]


class FileProgress:
    """A bar over files (``advance(file)`` after each), or nothing when disabled or empty.

    Use as a context manager: the bar shows while the block runs.
    """

    def __init__(self, enabled: bool, total: int, description: str):
        self.bar: Any = None
        if enabled and total:
            # rich is imported only when a bar is shown: it costs start-up time.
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

    def __enter__(self) -> FileProgress:
        if self.bar is not None:
            self.bar.start()
        return self

    def advance(self, file: str) -> None:
        """One more file done; the bar shows its name."""
        if self.bar is not None:
            self.bar.update(self.task, advance=1, file=Path(file).name)

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()


class JointProgress:
    """A bar for training, fed by ``ModelSet.train``'s ``progress(done, total, joint)``
    (:meth:`callback`), or nothing when disabled."""

    def __init__(self, enabled: bool):
        self.enabled = enabled
        self.bar: Any = None
        self.task: Any = None

    def __enter__(self) -> JointProgress:
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

            self.bar = Progress(
                TextColumn("[bold]training"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[joint]}"),
                console=Console(stderr=True),
            )
            self.bar.start()
        return self

    def callback(self, done: int, total: int, joint: str) -> None:
        """``done`` of ``total`` joints trained, the last one ``joint``."""
        if self.bar is None:
            return
        if self.task is None:
            self.task = self.bar.add_task("training", total=total, joint="")
        self.bar.update(self.task, completed=done, total=total, joint=joint)

    def __exit__(self, *exc: object) -> None:
        if self.bar is not None:
            self.bar.stop()
