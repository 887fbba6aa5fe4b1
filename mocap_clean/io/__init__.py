"""Readers and writers: every format in, a :class:`~mocap_clean.Motion` out, and back.

``read_motion`` dispatches on the file suffix; ``write_motion`` writes a Motion in the format it was
read from (``motion.format``), or as a table under a ``.csv``/``.parquet`` name, atomically,
refusing to replace an existing file unless asked.
"""

from __future__ import annotations

import importlib
import inspect
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import ConfigError, MocapError, ParseError
from ..motion import Motion

__all__ = ["READERS", "normalise_read_options", "read_motion", "write_motion"]

#: suffix → (module, reader function)
READERS: dict[str, tuple[str, str]] = {
    ".bvh": ("bvh", "read_bvh"),
    ".c3d": ("c3d", "read_c3d"),
    ".csv": ("tables", "read_table"),
    ".parquet": ("tables", "read_table"),
    ".mot": ("tables", "read_mot"),
}

#: motion.format → (module, writer function)
WRITERS: dict[str, tuple[str, str]] = {
    "bvh": ("bvh", "write_bvh"),
    "c3d": ("c3d", "write_c3d"),
    "table": ("tables", "write_table"),
    "mot": ("tables", "write_mot"),
}


def _load(module: str, func: str) -> Any:
    # A format's module is imported when first used: c3d needs ezc3d and scipy, tables pandas.
    return getattr(importlib.import_module(f"{__name__}.{module}"), func)


def normalise_read_options(
    read_options: Mapping[str, Mapping[str, Any]] | None,
) -> dict[str, dict[str, Any]]:
    """Reader keyword arguments per file type, keyed by suffix.

    ``{"c3d": {...}}`` or ``{".c3d": {...}}`` → ``{".c3d": {...}}``.

    Raises
    ------
    ConfigError
        For a suffix without a reader, or options that are not a mapping.
    """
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
        _check_options(suffix, value)
        result[suffix] = dict(value)
    return result


def read_motion(path: str | os.PathLike[str], **options: Any) -> Motion:
    """Read a motion file, choosing the reader from its suffix (.bvh .c3d .csv .parquet .mot).

    Raises
    ------
    MocapError
        For a missing file, an unknown suffix, or a file the reader cannot parse (the message names
        the file and the line or frame).
    """
    p = Path(path)
    if not p.exists():
        raise MocapError("file not found", file=p)
    if p.is_dir():
        raise MocapError("is a folder, expected a motion file", file=p)
    suffix = p.suffix.lower()
    if suffix not in READERS:
        raise ParseError(
            f"unknown file type {p.suffix!r}; expected one of {', '.join(sorted(READERS))}", file=p
        )
    _check_options(suffix, options, file=p)
    return _load(*READERS[suffix])(p, **options)


def _check_options(
    suffix: str, options: Mapping[str, Any], file: str | os.PathLike[str] | None = None
) -> None:
    """Refuse reader options the reader of ``suffix`` does not take, naming the ones it does."""
    reader = _load(*READERS[suffix])
    known = [
        name
        for name, p in inspect.signature(reader).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    ]
    unknown = sorted(set(options) - set(known))
    if unknown:
        takes = ", ".join(known) if known else "no options"
        raise ConfigError(
            f"unknown reader option {', '.join(map(repr, unknown))} for {suffix} files "
            f"(they take {takes})",
            file=file,
        )


def write_motion(
    motion: Motion, path: str | os.PathLike[str], *, overwrite: bool = False, **options: Any
) -> Path:
    """Write ``motion`` to ``path`` in the format it was read from, or as a table when ``path``
    ends in ``.csv``/``.parquet``; returns the path written.

    The write is atomic (temporary file + rename) and never replaces the motion's own input file
    (every format writer checks it).

    Raises
    ------
    MocapError
        For a suffix that names another format than the motion's (a BVH motion as ``.c3d``) or
        no format at all: nothing is written.
    """
    target = Path(path)
    fmt = _format_for(motion, target)
    return _load(*WRITERS[fmt])(motion, target, overwrite=overwrite, **options)


#: suffix → the format its writer writes
_SUFFIX_FORMATS = {
    ".bvh": "bvh",
    ".c3d": "c3d",
    ".csv": "table",
    ".parquet": "table",
    ".mot": "mot",
}


def _format_for(motion: Motion, target: Path) -> str:
    """The writer for ``motion`` at ``target``: its own format when the suffix names it, a table
    (written fresh) for ``.csv``/``.parquet``; anything else is refused, never written under a
    name that says another format."""
    suffix = target.suffix.lower()
    if suffix not in _SUFFIX_FORMATS:
        raise MocapError(
            f"unknown file type {target.suffix!r} to write; expected one of "
            f"{', '.join(sorted(_SUFFIX_FORMATS))}",
            file=target,
        )
    fmt = _SUFFIX_FORMATS[suffix]
    if fmt == motion.format or fmt == "table":
        return fmt
    own = [s for s, f in _SUFFIX_FORMATS.items() if f == motion.format]
    raise MocapError(
        f"cannot write a {motion.format} motion as {suffix}: write it as "
        f"{' or '.join([*own, '.csv', '.parquet'])}",
        file=target,
    )
