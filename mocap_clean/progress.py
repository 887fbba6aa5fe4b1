"""Progress bars on stderr (rich) for the long steps: reading, cleaning and training.

Bars show only when stderr is a terminal: piped or redirected, a run writes no bar at all.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import Any

__all__ = ["FileProgress", "JointProgress", "stderr_is_terminal"]


def stderr_is_terminal() -> bool:
    """Whether stderr is a terminal (bars are drawn only then)."""
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):  # replaced or closed stream
        return False


class FileProgress:
    """A bar over files (``advance(file)`` after each), or nothing when disabled, empty or when
    stderr is not a terminal.

    Within a file, :meth:`joint` moves the bar by the share of its joints done, so one long take
    advances too. Use as a context manager: the bar shows while the block runs.
    """

    def __init__(self, enabled: bool, total: int, description: str):
        self.bar: Any = None
        self._lock = threading.Lock()  # joint updates come from a reader thread
        self._done = 0
        self._partial: dict[str, float] = {}
        self._finished: set[str] = set()  # a joint update may arrive after its file's result
        if enabled and total and stderr_is_terminal():
            # rich is imported only when a bar is shown: it costs start-up time.
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TaskProgressColumn,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.bar = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TaskProgressColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                TextColumn("{task.fields[file]}"),
                console=Console(stderr=True),
                transient=False,
            )
            self.task = self.bar.add_task(description, total=total, file="")

    @property
    def active(self) -> bool:
        """Whether a bar is shown."""
        return self.bar is not None

    def __enter__(self) -> FileProgress:
        if self.bar is not None:
            self.bar.start()
        return self

    def advance(self, file: str) -> None:
        """One more file done; the bar shows its name."""
        if self.bar is None:
            return
        with self._lock:
            self._done += 1
            self._partial.pop(file, None)
            self._finished.add(file)
            completed = self._done + sum(self._partial.values())
            self.bar.update(self.task, completed=completed, file=Path(file).name)

    def joint(self, file: str, done: int, total: int, joint: str) -> None:
        """``done`` of ``total`` joints of ``file`` cleaned, the last one ``joint``; with
        ``total`` 0, ``joint`` names the step the file is at (e.g. reading)."""
        if self.bar is None:
            return
        with self._lock:
            if file in self._finished:
                return
            if total > 0:
                self._partial[file] = min(done / total, 1.0)
                label = f"{Path(file).name}: {joint} ({done}/{total} joints)"
            else:
                label = f"{Path(file).name}: {joint}"
            completed = self._done + sum(self._partial.values())
            self.bar.update(self.task, completed=completed, file=label)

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
        if self.enabled and stderr_is_terminal():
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
