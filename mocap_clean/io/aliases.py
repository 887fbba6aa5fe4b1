"""Joint aliases: the take's name of a joint → the model's name, for takes that call joints differently.

An alias table is a small file, CSV or TOML::

    # aliases.csv: take name, model name (a header line "take,model" is allowed)
    LeftHandIndex1,LeftFingerBase
    RightHandIndex1,RightFingerBase

    # aliases.toml: take name = "model name" (at the top level or under [aliases])
    LeftHandIndex1 = "LeftFingerBase"

On the command line, ``--alias TAKE=MODEL`` (repeatable); in a pipeline's ``[clean]``,
``aliases = { TAKE = "MODEL" }`` or ``aliases = "aliases.csv"``. Mapping two take joints to one
model name is refused when a take is cleaned (:meth:`mocap_clean.ModelSet.check`).
"""

from __future__ import annotations

import csv
import io
import os
import tomllib
from collections.abc import Iterable, Mapping
from pathlib import Path

from ..errors import ConfigError

__all__ = ["check_aliases", "parse_alias", "read_aliases"]


def parse_alias(text: str) -> tuple[str, str]:
    """``"TAKE=MODEL"`` → ``("TAKE", "MODEL")``."""
    take, sep, model = str(text).partition("=")
    take, model = take.strip(), model.strip()
    if not sep or not take or not model or "=" in model:
        raise ConfigError(
            f"--alias expects TAKE=MODEL (e.g. LeftHandIndex1=LeftFingerBase), got {text!r}"
        )
    return take, model


def check_aliases(
    pairs: Iterable[tuple[str, str]], *, file: str | os.PathLike[str] | None = None
) -> dict[str, str]:
    """The pairs as a mapping; a take joint given two model names is refused."""
    out: dict[str, str] = {}
    for take, model in pairs:
        if not isinstance(take, str) or not isinstance(model, str) or not take or not model:
            raise ConfigError(
                f"an alias maps a joint name to a joint name, got {take!r} = {model!r}", file=file
            )
        if take in out and out[take] != model:
            raise ConfigError(
                f"joint {take!r} has two aliases: {out[take]!r} and {model!r}", file=file
            )
        out[take] = model
    return out


def read_aliases(path: str | os.PathLike[str]) -> dict[str, str]:
    """Read an alias table (``.csv`` or ``.toml``, schema in the module docstring).

    Raises
    ------
    ConfigError
        For a missing or malformed file; the message names the file and the line.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError("alias table not found", file=p)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the alias table: {exc}", file=p) from None
    if p.suffix.lower() == ".toml":
        return _toml_aliases(p, text)
    if p.suffix.lower() in (".csv", ".txt", ""):
        return _csv_aliases(p, text)
    raise ConfigError("an alias table is a .csv or a .toml file", file=p)


def _toml_aliases(p: Path, text: str) -> dict[str, str]:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}", file=p) from None
    table = data.get("aliases", data) if set(data) <= {"aliases"} else data
    if not isinstance(table, Mapping):
        raise ConfigError('[aliases] must be a table of TAKE = "MODEL"', file=p)
    for take, model in table.items():
        if not isinstance(model, str):
            raise ConfigError(f"{take}: expected a joint name in quotes, got {model!r}", file=p)
    return check_aliases(table.items(), file=p)


def _csv_aliases(p: Path, text: str) -> dict[str, str]:
    pairs = []
    for number, row in enumerate(csv.reader(io.StringIO(text)), start=1):
        cells = [c.strip() for c in row]
        if not cells or not any(cells) or cells[0].startswith("#"):
            continue
        if not pairs and [c.lower() for c in cells] == ["take", "model"]:
            continue
        if len(cells) != 2 or not all(cells):
            raise ConfigError(
                f"expected two names (take joint, model joint), got {row!r}", file=p, line=number
            )
        pairs.append((cells[0], cells[1]))
    if not pairs:
        raise ConfigError("the alias table holds no alias", file=p)
    return check_aliases(pairs, file=p)
