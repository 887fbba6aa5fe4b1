"""Safe output: never write over an input, write to a temporary file and rename."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import MocapError

__all__ = ["atomic_path", "check_not_input", "check_writable_folder", "folder_mode"]


def check_not_input(
    output: str | os.PathLike[str], inputs: Iterable[str | os.PathLike[str] | None]
) -> None:
    """Raise :class:`MocapError` when ``output`` is one of ``inputs`` after resolving links
    (``None`` entries — a motion not read from a file — are skipped)."""
    out = Path(output).resolve()
    for inp in inputs:
        if inp is None:
            continue
        p = Path(inp)
        same = p.resolve() == out
        if not same and out.exists() and p.exists():
            with contextlib.suppress(OSError):
                same = os.path.samefile(p, out)
        if same:
            raise MocapError(f"refusing to write over the input file {p}", file=output)


def check_writable_folder(
    folder: str | os.PathLike[str], *, what: str = "output folder", beside: bool = False
) -> Path:
    """Raise :class:`MocapError` unless ``folder`` is, or can be created as, a writable folder.

    Called before any work, so that a long step does not end in a permission error. The nearest
    existing ancestor must be a folder, and the folder (or that ancestor, when the folder is still
    to be created) must take a new file: probed with an unnamed temporary file (nothing is left
    behind), which sees read-only mounts, permissions and quotas alike. ``beside``: the folder is
    written beside itself and renamed into place (a model folder), so its parent must take files.
    """
    target = Path(folder)
    probe = target.parent if beside else target
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        if probe == target:
            raise MocapError(f"{what} is a file, not a folder", file=target)
        raise MocapError(f"cannot create the {what}: {probe} is a file, not a folder", file=target)
    reason = None
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
    if reason is not None:
        where = "" if probe == target else f" in {probe}"
        raise MocapError(f"cannot write the {what}{where}: {reason.lower()}", file=target)
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _default_mode() -> int:
    return 0o666 & ~_umask()


def folder_mode() -> int:
    """The mode ``mkdir`` gives a new folder under the user's umask (``mkdtemp`` gives 0700)."""
    return 0o777 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], *, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path`` atomically.

    On any exception the temporary file is removed and ``path`` is left as it was.

    Raises
    ------
    MocapError
        If ``path`` exists and ``overwrite`` is False, or its folder does not exist.
    """
    target = Path(path)
    if target.exists() and not overwrite:
        raise MocapError("output exists; pass overwrite (--overwrite) to replace it", file=target)
    if not target.parent.is_dir():
        raise MocapError(f"output folder {target.parent} does not exist", file=target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp makes the file private (0600); the output gets the usual mode instead: the mode
    # of the file it replaces, else 0666 minus the umask, as open() would give it.
    os.chmod(tmp_path, target.stat().st_mode & 0o7777 if target.exists() else _default_mode())
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
