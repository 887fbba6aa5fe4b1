"""Input discovery: files and folders given by the user → the motion files to read, in a stable order."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..errors import ConfigError, MocapError
from . import READERS

__all__ = ["InputFile", "discover_inputs"]


@dataclass(frozen=True)
class InputFile:
    """One input file: where it is, how the reports name it, where its output goes."""

    path: Path  # as found (not resolved: reports show what the user gave)
    label: str  # the ``file`` column of the reports
    relative: str  # output name under out_dir (posix), the input's name or its path in its folder


def _is_under(path: Path, folder: Path) -> bool:
    try:
        path.relative_to(folder)
    except ValueError:
        return False
    return True


def _label(path: Path) -> str:
    return os.path.normpath(str(path))


def discover_inputs(
    inputs: Iterable[str | os.PathLike[str]],
    *,
    recursive: bool = True,
    exclude: Iterable[str | os.PathLike[str]] = (),
) -> list[InputFile]:
    """Expand files and folders into the motion files to process, in a stable order.

    Parameters
    ----------
    inputs : iterable of path
        Files (any known suffix: see :data:`mocap_clean.io.READERS`) and folders.
    recursive : bool
        Search folders recursively. Hidden files and folders (``.name``) are skipped.
    exclude : iterable of path
        Folders whose content is never picked up from a folder input (the batch's own ``out_dir``
        and model folder).

    Returns
    -------
    list of InputFile
        Unique by resolved path; a file keeps the first input that named it.

    Raises
    ------
    MocapError
        For a missing input, a file with an unknown suffix, a folder with no motion file, no input
        at all, or two inputs that would write the same output name.
    """
    excluded = [Path(e).resolve() for e in exclude]
    found: list[InputFile] = []
    seen: set[Path] = set()

    def add(path: Path, relative: str) -> None:
        key = path.resolve()
        if key in seen:
            return
        seen.add(key)
        found.append(InputFile(path=path, label=_label(path), relative=relative))

    items = [Path(p) for p in inputs]
    if not items:
        raise ConfigError("no input files or folders given")
    for item in items:
        if not item.exists():
            raise MocapError("input not found", file=item)
        if item.is_dir():
            # Leave out an output folder *inside* this input folder; an output folder that is
            # the input folder itself is refused later (its outputs would be the inputs).
            root = item.resolve()
            inside = [e for e in excluded if e != root and _is_under(e, root)]
            walked = sorted(
                (f.relative_to(item).as_posix(), f)
                for f in _walk(item, recursive=recursive, excluded=inside)
            )
            for relative, f in walked:
                add(f, relative)
            if not walked:
                raise MocapError(
                    f"no motion files ({', '.join(sorted(READERS))}) in this folder"
                    + ("" if recursive else " (not searched recursively)"),
                    file=item,
                )
        else:
            if item.suffix.lower() not in READERS:
                raise MocapError(
                    f"unknown file type {item.suffix!r}; expected one of {', '.join(sorted(READERS))}",
                    file=item,
                )
            add(item, item.name)
    by_output: dict[str, InputFile] = {}
    for f in found:
        other = by_output.setdefault(f.relative, f)
        if other is not f:
            raise ConfigError(
                f"inputs {other.label} and {f.label} would both be written as {f.relative!r}; "
                "clean them into different output folders"
            )
    return found


def _walk(folder: Path, recursive: bool, excluded: Sequence[Path]) -> Iterator[Path]:
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        if not recursive:
            dirs[:] = []
        else:
            dirs[:] = sorted(
                d
                for d in dirs
                if not d.startswith(".")
                and not any(_is_under((here / d).resolve(), e) for e in excluded)
            )
        if any(_is_under(here.resolve(), e) for e in excluded):
            continue
        for name in sorted(files):
            if name.startswith(".") or Path(name).suffix.lower() not in READERS:
                continue
            yield here / name
