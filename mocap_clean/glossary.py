"""The words of the reports, defined once: ``--help``, the report legend and the parquet column
metadata all read them from here.

A **cell** is one joint in one frame. Every cell of a modelled joint is either a gap or tested;
a tested cell is valid or invalid; an invalid cell is corrected, unresolved or left as it is
(novel motion). These identities hold in every summary row and every total (:data:`IDENTITIES`);
:func:`check_counts` verifies them.

Pure text and a little arithmetic on mappings: importing this module costs nothing, so the
command line can build its help from it.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = [
    "IDENTITIES",
    "PARTS",
    "POOR_COVERAGE_SHARE",
    "SHORT",
    "TERMS",
    "check_counts",
    "define",
    "describe_columns",
    "help_epilog",
    "legend_lines",
    "poor_coverage_advice",
    "relations",
]

#: A joint's tested cells of one file that may be invalid before the model is said to cover the
#: take poorly (a fraction). The threshold is the largest training distance, so a take like the
#: training takes has a few percent invalid at most; 20 % is several times that
#: (measurements: docs/tuning.md, "Poor coverage").
POOR_COVERAGE_SHARE = 0.20

#: term → its definition, one sentence or two (the column names of the reports, and the words
#: the tables and the closing line use).
TERMS: dict[str, str] = {
    "cell": "One joint in one frame.",
    "cells": "The cells of a row: its frames for one joint, frames × joints for a file "
    "(= tested + gaps).",
    "file": "The input file, as given or relative to the input folder.",
    "joint": "The joint's name in the model.",
    "frame": "Frame index in the take, from 0.",
    "frames": "Frames of the take (for one joint of one file: its cells, = tested + gaps).",
    "gaps": "Cells with no data in the file (a gap); never tested, never filled.",
    "gap": "The cell has no data in the file; never tested, never filled.",
    "tested": "Cells with data, tested against the joint's model (= valid + invalid).",
    "valid": "Tested cells inside the learned region and not part of a corrected glitch; "
    "left as they are.",
    "invalid": "Tested cells that are not valid (= corrected + unresolved + novel_left).",
    "corrected": "Invalid cells whose rotation was replaced by the model's correction (glitches, "
    "and novel cells with --novel correct).",
    "unresolved": "Invalid cells whose correction still fails the test: nothing written, the cell "
    "keeps its value (exit code 1).",
    "novel": "Invalid cells outside the learned region that are not a glitch: smooth motion, or "
    "a stretch still outside once its jumps are removed; new motion the training did not show "
    "(a part of invalid; the paper method, without temporal evidence, has none).",
    "novel_corrected": "Novel cells corrected as asked (--novel correct); also counted in "
    "corrected.",
    "novel_left": "Novel cells left as they are: neither corrected nor unresolved.",
    "one_sided": "Corrected or unresolved cells of an excursion with a jump on one side only "
    "(a jump, then a gap, the take's edge, or a return hidden in fast motion that the region "
    "test bounds).",
    "distance": "The cell's distance from the learned region, in degrees.",
    "threshold": "The joint's test threshold in degrees: a cell whose distance exceeds it fails "
    "the test.",
    "correction_deg": "Angle between the written rotation and the original, in degrees (0 when "
    "nothing was written, NaN for gaps).",
    "halvings": "Bisection steps the correction used (0 for valid cells and gaps).",
    "mean_correction_deg": "Mean correction angle over the corrected cells, in degrees (0 when "
    "none).",
    "max_correction_deg": "The largest correction: the largest angle between a corrected cell's "
    "new and old rotation, in degrees (0 when none).",
    "node_coverage": "Share of the joint's map nodes that are the nearest node of some tested "
    "frame: how much of what the model learned the take uses (low is not a fault).",
    "poor_coverage": f"More than {POOR_COVERAGE_SHARE:.0%} of the joint's tested cells are "
    "invalid: the model covers this take's motion poorly.",
    "invalid_share": "invalid / tested, the share poor_coverage is judged on.",
    "training_frames": "Frames with data the joint was trained on, before striding.",
    "patterns": "Training frames the joint was trained on, after striding to --max-patterns (the "
    "local method's map learns from at most 1,000 of them).",
    "epochs": "Training passes the map made.",
    "converged": "Yes when the map settled (an epoch changed no frame's nearest node) before "
    "--epochs ran out; no means more epochs might change it.",
    "sha256": "SHA-256 of the input file's bytes (decides whether it changed).",
    "status": "ok (cleaned), skipped (up to date), failed, or planned (dry run).",
    "error": "Why the file failed, in one line (empty otherwise).",
    "output": "The cleaned file, relative to the output folder.",
    "seconds": "Wall time spent on the file, in seconds.",
    "config_hash": "Hash of the model and the cleaning and reader options the file was cleaned "
    "with.",
    "tool_version": "The mocap-clean version that wrote the row.",
    "model": "The model folder that cleaned the file, relative to the output folder when it "
    "lies inside it (several, comma-separated, for a file cleaned by self-trained fold models, "
    "one per stretch).",
    "training": "How that model was trained: 'given' (a model passed with --model) or the "
    "self-training record (the folds and rounds, the takes each model did not see).",
}

#: Short forms for the legend under the report tables (the table headers' words).
SHORT: dict[str, str] = {
    "tested": "tested = valid + invalid (gaps: no data, never tested)",
    "invalid": "invalid = corrected + unresolved + novel left as it is",
    "novel": "novel: new motion outside the model, not a glitch (kept unless --novel correct)",
    "unresolved": "unresolved: its correction still fails the test; nothing written",
    "one_sided": "one-sided: a jump at one end only (a gap, the edge or the region at the other)",
    "max_correction_deg": "max°: the largest correction, in degrees",
}

#: The identities every summary row and total satisfies (the counts' names of :data:`TERMS`);
#: the cells of a row are ``frames`` (one joint) or ``frames × joints`` (a file's row).
IDENTITIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("cells", ("tested", "gaps")),
    ("tested", ("valid", "invalid")),
    ("invalid", ("corrected", "unresolved", "novel_left")),
)
#: Counts that are parts of another count: (part, whole).
PARTS: tuple[tuple[str, str], ...] = (
    ("novel", "invalid"),
    ("novel_corrected", "novel"),
    ("novel_corrected", "corrected"),
    ("novel_left", "novel"),
    ("one_sided", "invalid"),
)


def define(term: str) -> str:
    """The definition of ``term`` (a key of :data:`TERMS`).

    Raises
    ------
    KeyError
        For a word the glossary does not define.
    """
    try:
        return TERMS[term]
    except KeyError:
        raise KeyError(f"the glossary does not define {term!r}") from None


def relations() -> list[str]:
    """The identities and parts as short lines, e.g. ``"tested = valid + invalid"``."""
    lines = [f"{whole} = {' + '.join(parts)}" for whole, parts in IDENTITIES]
    subset = ", ".join(f"{p} ⊆ {w}" for p, w in PARTS)
    return [*lines, subset]


def legend_lines(terms: Iterable[str], *, short: bool = False) -> list[str]:
    """``term: definition`` lines for ``terms`` (in that order, each once); with ``short``, the
    short forms of :data:`SHORT` where there is one."""
    return [SHORT[t] if short and t in SHORT else f"{t}: {define(t)}" for t in dict.fromkeys(terms)]


def help_epilog(terms: Sequence[str], *, relations_too: bool = True) -> str:
    """The words a command's output uses, for its ``--help`` epilog (one paragraph per term,
    then the identities)."""
    lines = [
        "Words in the output (also in the parquet files' column metadata):",
        *legend_lines(terms),
    ]
    if relations_too:
        lines.append("Counts add up: " + "; ".join(relations()) + ".")
    return "\n".join(lines)


def describe_columns(names: Iterable[str]) -> dict[str, str]:
    """Column name → definition, for the columns the glossary defines."""
    return {n: TERMS[n] for n in names if n in TERMS}


def poor_coverage_advice(
    file: str, shares: Sequence[tuple[str, float]], n_joints: int, *, most: int = 8
) -> str:
    """The warning line for a file whose model covers some joints poorly.

    Parameters
    ----------
    file : str
    shares : sequence of (joint, share)
        The joints covered poorly and their invalid share of tested cells, largest first.
    n_joints : int
        The file's modelled joints.
    most : int
        Joints named at most; the others are counted.
    """
    named = ", ".join(f"{j} {s:.0%}" for j, s in shares[:most])
    if len(shares) > most:
        named += f" and {len(shares) - most} more"
    return (
        f"{file}: the model covers {len(shares)} of {n_joints} joints poorly (over "
        f"{POOR_COVERAGE_SHARE:.0%} of their tested cells invalid: {named}); train on takes "
        "that include such motion"
    )


def check_counts(row: Mapping[str, Any]) -> list[str]:
    """The identities and parts of the glossary that ``row`` (counts by name) breaks, as text;
    empty when all hold. Counts the row lacks are not checked; its cells are ``frames``, times
    ``joints`` when it has that count (a file's row)."""
    broken = []
    if "cells" not in row and "frames" in row:
        row = {**row, "cells": int(row["frames"]) * int(row.get("joints", 1))}
    for whole, parts in IDENTITIES:
        if whole in row and all(p in row for p in parts):
            total = sum(int(row[p]) for p in parts)
            if int(row[whole]) != total:
                broken.append(f"{whole} {int(row[whole])} != {' + '.join(parts)} {total}")
    for part, whole in PARTS:
        if part in row and whole in row and int(row[part]) > int(row[whole]):
            broken.append(f"{part} {int(row[part])} > {whole} {int(row[whole])}")
    return broken
