"""The project's exception types: every error a user can cause derives from :class:`MocapError`."""

from __future__ import annotations

from os import PathLike

__all__ = [
    "ConfigError",
    "MocapError",
    "MocapWarning",
    "ModelError",
    "ParseError",
    "SkeletonMismatchError",
    "one_line",
]


class _Located:
    """Where a problem is, as the message's prefix: ``file:line:`` or ``file: frame N, joint J:``
    (shared by the errors and the warnings, so both read the same)."""

    def __init__(
        self,
        message: str,
        *,
        file: str | PathLike[str] | None = None,
        line: int | None = None,
        frame: int | None = None,
        joint: str | None = None,
    ) -> None:
        self.reason = message
        self.file = None if file is None else str(file)
        self.line = line
        self.frame = frame
        self.joint = joint
        super().__init__(self._format())  # type: ignore[call-arg]

    def _format(self) -> str:
        where = ""
        if self.file is not None:
            where = self.file
            if self.line is not None:
                where += f":{self.line}"
            where += ": "
        elif self.line is not None:
            where = f"line {self.line}: "
        parts = []
        if self.frame is not None:
            parts.append(f"frame {self.frame}")
        if self.joint is not None:
            parts.append(f"joint {self.joint!r}")
        if parts:
            where += ", ".join(parts) + ": "
        return where + self.reason


class MocapError(_Located, ValueError):
    """A problem with the user's input: a file, a model, a configuration.

    The message names where the problem is: ``file:line:`` or ``file: frame N, joint J:`` prefixes
    are added from the keyword arguments, so every raise site gives the same one-line form.

    Parameters
    ----------
    message : str
        What is wrong, in one line.
    file, line, frame, joint : optional
        Where. ``line`` is 1-based (as an editor shows it); ``frame`` is 0-based.
    """


class ParseError(MocapError):
    """A file that cannot be read: malformed, truncated, or not the format its name says."""


class SkeletonMismatchError(MocapError):
    """A motion whose skeleton does not match the model or the other inputs."""


class ModelError(MocapError):
    """A model folder that is missing, damaged, or of another format version."""


class ConfigError(MocapError):
    """A bad option, pipeline file or segment tree."""


class MocapWarning(_Located, UserWarning):
    """A file read with a tolerated defect; the message names the file and where, as MocapError does."""


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (its type's name when the message is empty)."""
    text = str(exc).strip() or type(exc).__name__
    return " ".join(text.split())
