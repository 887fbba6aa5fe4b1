"""What a batch did (:class:`BatchResult`): its manifest, frames and summary tables, the counts
every summary gives, and the exit code the CLI returns for it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .reports import (
    STATUS_CLEANED,
    STATUS_FAILED,
    STATUS_PLANNED,
    STATUS_SKIPPED,
    count_rows,
    coverage_messages,
    coverage_warnings,
)

__all__ = ["BatchResult"]


@dataclass
class BatchResult:
    """What a batch did.

    Attributes
    ----------
    out_dir : Path
    manifest : DataFrame
        One row per input file: ``file, sha256, status, error, output, seconds, config_hash,
        tool_version, model, training`` (``output`` is relative to ``out_dir``; for a failed file
        it names an earlier run's output still on disk, else it is empty; ``model``: the model
        folder(s) that cleaned it; ``training``: ``"given"``, or how it was self-trained). ``status`` is ``"ok"`` (cleaned),
        ``"skipped"`` (up to date), ``"failed"``, or ``"planned"`` in a dry run.
    frames : DataFrame
        The per-(file, frame, joint) table of every cleaned or skipped file.
    summary : DataFrame
        The per-(file, joint) table.
    dry_run : bool
    seconds : float
        Wall time of the whole batch.
    written : list of Path
        The cleaned files written.
    novel : {"report", "correct"}
        What the batch did with novel cells (:func:`mocap_clean.cleanup.clean`).
    bad_input : int
        Files that failed for their own content (unreadable, another skeleton), not a bug or a
        worker that died.
    replaced : list of str
        The cleaned files (relative to ``out_dir``) an earlier run made with another model or
        settings, replaced with the reports under ``overwrite=True``.
    """

    out_dir: Path
    manifest: pd.DataFrame
    frames: pd.DataFrame
    summary: pd.DataFrame
    dry_run: bool = False
    seconds: float = 0.0
    written: list[Path] = field(default_factory=list)
    novel: str = "report"
    bad_input: int = 0
    replaced: list[str] = field(default_factory=list)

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

    def _cells(self, mask: Callable[[pd.DataFrame], Any]) -> int:
        return int(mask(self.frames).sum()) if len(self.frames) else 0

    @property
    def n_novel(self) -> int:
        """Number of novel cells (smooth motion outside the learned region), corrected or not."""
        return self._cells(lambda f: f["novel"])

    @property
    def n_novel_corrected(self) -> int:
        """Number of novel cells corrected (``novel="correct"``)."""
        return self._cells(lambda f: f["novel"] & f["corrected"])

    @property
    def n_glitches_corrected(self) -> int:
        """Number of corrected cells that are not novel (the glitches)."""
        return self._cells(lambda f: f["corrected"] & ~f["novel"])

    @property
    def n_glitch_files(self) -> int:
        """Number of files with some corrected glitch cell."""
        if not len(self.frames):
            return 0
        f = self.frames
        return int(f.loc[f["corrected"] & ~f["novel"], "file"].nunique())

    @property
    def n_one_sided(self) -> int:
        """Number of cells of corrected excursions with a jump on one side only."""
        return self._cells(lambda f: f["one_sided"])

    @property
    def all_bad_input(self) -> bool:
        """Every file failed for its own content: the input is bad, nothing was cleaned."""
        n = len(self.manifest)
        return bool(n) and self.n_failed == n and self.bad_input == n

    @property
    def exit_code(self) -> int:
        """0 when every file was cleaned (or skipped) with no unresolved frame; 2 when every file
        failed for its content (bad input, as for one file read by ``inspect``); else 1 when
        some files failed or some cells stayed unresolved."""
        if self.all_bad_input:
            return 2
        return 1 if (self.n_failed or self.n_unresolved) else 0

    @property
    def failures(self) -> list[tuple[str, str]]:
        """``(file, error)`` of every failed file, in input order."""
        failed = self.manifest[self.manifest["status"] == STATUS_FAILED]
        return list(zip(failed["file"], failed["error"], strict=True))

    @property
    def poor_coverage(self) -> pd.DataFrame:
        """The (file, joint) pairs the model covers poorly
        (:func:`mocap_clean.reports.coverage_warnings`)."""
        return coverage_warnings(self.summary)

    @property
    def poor_coverage_messages(self) -> list[str]:
        """One warning line per file the model covers poorly at some joints."""
        return coverage_messages(self.summary)

    def counts(self, by: str) -> list[dict[str, Any]]:
        """Cell counts and the largest correction per ``"file"`` or per ``"joint"``
        (:func:`mocap_clean.reports.count_rows`), as records."""
        if not len(self.summary):
            return []
        return count_rows(self.summary, by).reset_index().to_dict(orient="records")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description (the CLI's ``--json`` output)."""
        rows = self.manifest.astype(object).where(self.manifest.notna(), None)
        warn = self.poor_coverage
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
            "novel": self.novel,
            "novel_cells": self.n_novel,
            "novel_corrected_cells": self.n_novel_corrected,
            "glitch_corrected_cells": self.n_glitches_corrected,
            "one_sided_cells": self.n_one_sided,
            "replaced": list(self.replaced),
            "largest_correction_deg": float(self.summary["max_correction_deg"].max())
            if len(self.summary)
            else 0.0,
            "per_file": self.counts("file"),
            "per_joint": self.counts("joint"),
            "poor_coverage": warn.to_dict(orient="records"),
            "seconds": round(self.seconds, 3),
            "exit_code": self.exit_code,
            "manifest": rows.to_dict(orient="records"),
        }
