"""Errors the engine raises on purpose, each mapped to one CLI exit code."""

from __future__ import annotations

import os
from pathlib import Path


class BadInput(Exception):
    """The user's input is wrong: exit code 2, one line per problem on stderr.

    ``problems`` is a list of one-line messages, each naming the file, the key or field, the
    value and what is allowed. ``str()`` joins them with newlines.
    """

    exit_code = 2

    def __init__(self, problems: str | list[str]):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class Interrupted(Exception):
    """The run was cancelled (Ctrl-C, SIGTERM or a cancel request): exit code 130."""

    exit_code = 130


def read_input_bytes(path: str | os.PathLike, what: str) -> bytes:
    """The bytes of an input file, or one :class:`BadInput` saying why not: missing, a folder,
    or unreadable; ``what`` is what the file should be ("a TOML rig file", "an IES LM-63
    file", …)."""
    path = Path(path)
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise BadInput(f"{path}: no such file: expected {what}") from None
    except IsADirectoryError:
        raise BadInput(f"{path}: is a folder: expected {what}") from None
    except OSError as exc:
        raise BadInput(f"{path}: cannot be read ({exc.strerror or exc})") from None
