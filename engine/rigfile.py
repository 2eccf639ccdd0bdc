"""Rig scene files (TOML): schema, validation, loading and saving.

A rig file is ``schema = 1``, ``kind``, ``name``, ``seed`` and one table per part of the rig.
Every kind declares its tables as :class:`Field` specifications (see ``engine.rigs``). Loading
checks types, ranges, choices and required keys, rejects unknown keys with a did-you-mean, and
reports *every* problem at once in one :class:`~engine.errors.BadInput`. A loaded rig is a plain
``dict`` with every default filled in; :func:`dumps_rig` writes it back so that
``load(dump(rig)) == rig``.

See ``docs/rig-file.md`` for the format.
"""

from __future__ import annotations

import copy
import difflib
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import BadInput, read_input_bytes

SCHEMA_VERSION = 1
REQUIRED = object()
TOP_LEVEL = ("schema", "kind", "name", "seed")


@dataclass(frozen=True)
class Field:
    """One key of a rig table.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``path``, ``float_list``,
    ``str_list``, ``table_list``. ``path`` values are relative to the rig file's folder and may
    not leave it. A ``table_list`` is a TOML array of tables (``[[section.key]]``), each
    checked against ``items`` (a table of fields of its own, which may hold a ``table_list``
    again: ``[[section.key.sub]]``); its default is a list of such tables.

    ``active_when`` says in which rigs the key is used at all, as ``(("table.key", (value,
    ...)), ...)``: every named key must hold one of its values (``None``: always used). The
    key stays in the rig file either way; a user interface greys out an inactive one
    (:func:`field_active`).
    """

    kind: str
    default: Any = REQUIRED
    min: float | None = None
    max: float | None = None
    choices: tuple | None = None
    doc: str = ""
    min_len: int = 0
    max_len: int | None = None
    label: str = ""
    active_when: tuple[tuple[str, tuple], ...] | None = None
    items: dict[str, Field] | None = None

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def allowed(self) -> str:
        """What this field accepts, in words (for error messages and docs)."""
        if self.choices is not None:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        names = {
            "float": "a number",
            "int": "an integer",
            "bool": "true or false",
            "str": "a string",
            "path": "a relative path inside the rig file's folder",
            "float_list": "a list of numbers",
            "str_list": "a list of strings",
            "table_list": "a list of tables",
        }
        text = names[self.kind]
        if self.kind == "table_list" and self.items:
            text += " (keys: " + ", ".join(self.items) + ")"
        if self.min is not None and self.max is not None:
            text += f" in [{_fmt(self.min)}, {_fmt(self.max)}]"
        elif self.min is not None:
            text += f" >= {_fmt(self.min)}"
        elif self.max is not None:
            text += f" <= {_fmt(self.max)}"
        if self.kind.endswith("_list") and (self.min_len or self.max_len):
            text += f" with {self.min_len}..{self.max_len or 'any'} entries"
        return text


Schema = dict[str, dict[str, Field]]


def field_active(f: Field, rig: dict) -> bool:
    """Whether ``rig`` uses the key ``f`` describes (see :attr:`Field.active_when`).

    ``rig`` may be a partial rig: a condition on a table or key it lacks counts as met.
    """
    for path, allowed in f.active_when or ():
        section, _, key = path.partition(".")
        table = rig.get(section)
        if isinstance(table, dict) and key in table and table[key] not in allowed:
            return False
    return True


def _fmt(x: float) -> str:
    return f"{x:g}"


def _type_problem(f: Field, value: Any) -> str | None:
    """Return why ``value`` does not fit ``f``, or None."""
    if f.kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return f.allowed()
        if not math.isfinite(float(value)):
            return "a finite number (NaN and infinity are not allowed)"
        return _range_problem(f, float(value))
    if f.kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            return f.allowed()
        return _range_problem(f, value)
    if f.kind == "bool":
        return None if isinstance(value, bool) else f.allowed()
    if f.kind in ("str", "path"):
        if not isinstance(value, str):
            return f.allowed()
        if f.choices is not None and value not in f.choices:
            close = difflib.get_close_matches(value, [str(c) for c in f.choices], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            return f.allowed() + hint
        if f.kind == "path" and value == "":
            return f.allowed()
        return None
    if f.kind in ("float_list", "str_list"):
        if not isinstance(value, list):
            return f.allowed()
        if len(value) < f.min_len or (f.max_len is not None and len(value) > f.max_len):
            return f.allowed()
        for item in value:
            if f.kind == "float_list":
                if isinstance(item, bool) or not isinstance(item, (int, float)):
                    return f.allowed()
                if not math.isfinite(float(item)):
                    return "a list of finite numbers (NaN and infinity are not allowed)"
                if _range_problem(f, float(item)):
                    return f.allowed()
            elif not isinstance(item, str) or (f.choices is not None and item not in f.choices):
                return f.allowed()
        return None
    if f.kind == "table_list":
        if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
            return f.allowed()
        if len(value) < f.min_len or (f.max_len is not None and len(value) > f.max_len):
            return f.allowed() + f" with {f.min_len}..{f.max_len or 'any'} entries"
        return None
    raise ValueError(f"unknown field kind {f.kind!r}")


def _range_problem(f: Field, x: float) -> str | None:
    if (f.min is not None and x < f.min) or (f.max is not None and x > f.max):
        return f.allowed()
    if f.choices is not None and x not in f.choices:
        return f.allowed()
    return None


def _normalise(f: Field, value: Any) -> Any:
    if f.kind == "float":
        return float(value)
    if f.kind == "float_list":
        return [float(v) for v in value]
    return copy.deepcopy(value)


def _path_problem(value: str, root: Path) -> str | None:
    p = Path(value)
    if p.is_absolute():
        return "a relative path inside the rig file's folder (absolute paths are not allowed)"
    resolved = (root / p).resolve()
    try:
        resolved.relative_to(root.resolve())
    except ValueError:
        return "a relative path inside the rig file's folder (it may not leave it)"
    return None


def validate_rig(data: Any, source: str = "<rig>", root: str | os.PathLike | None = None) -> dict:
    """Validate a parsed rig table; return the normalised rig with defaults filled in.

    Raises :class:`BadInput` listing every problem found. ``root`` is the folder that ``path``
    fields are relative to (default: the current folder).
    """
    from .rigs import get_kind, kind_names

    problems: list[str] = []
    root_path = Path(root) if root is not None else Path.cwd()

    def problem(where: str, value: Any, allowed: str) -> None:
        shown = _show(value)
        problems.append(f"{source}: {where} = {shown}: expected {allowed}")

    if not isinstance(data, dict):
        raise BadInput(f"{source}: expected a TOML table at the top level")

    schema_value = data.get("schema", REQUIRED)
    if schema_value is REQUIRED:
        problems.append(
            f"{source}: schema: missing required key (expected schema = {SCHEMA_VERSION})"
        )
    elif isinstance(schema_value, bool) or schema_value != SCHEMA_VERSION:
        problem(
            "schema",
            schema_value,
            f"{SCHEMA_VERSION} (the only rig file schema this version reads)",
        )

    kind_value = data.get("kind", REQUIRED)
    kind = None
    if kind_value is REQUIRED:
        problems.append(
            f"{source}: kind: missing required key (expected one of {', '.join(kind_names())})"
        )
    elif not isinstance(kind_value, str) or kind_value not in kind_names():
        close = difflib.get_close_matches(str(kind_value), kind_names(), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        problem("kind", kind_value, "one of " + ", ".join(repr(k) for k in kind_names()) + hint)
    else:
        kind = get_kind(kind_value)

    name_value = data.get("name", REQUIRED)
    if name_value is REQUIRED:
        problems.append(f"{source}: name: missing required key (expected a non-empty string)")
    elif not isinstance(name_value, str) or not name_value.strip():
        problem("name", name_value, "a non-empty string")

    seed_value = data.get("seed", 0)
    if (
        isinstance(seed_value, bool)
        or not isinstance(seed_value, int)
        or not 0 <= seed_value < 2**32
    ):
        problem("seed", seed_value, "an integer in [0, 4294967295]")

    out: dict[str, Any] = {
        "schema": SCHEMA_VERSION,
        "kind": kind_value,
        "name": name_value,
        "seed": seed_value,
    }
    if kind is None:
        raise BadInput(problems)

    allowed_top = list(TOP_LEVEL) + list(kind.schema)
    for key, value in data.items():
        if key in TOP_LEVEL:
            continue
        if key not in kind.schema:
            close = difflib.get_close_matches(key, allowed_top, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            problems.append(
                f"{source}: {key}: unknown key for kind {kind.name!r}{hint} "
                f"(allowed: {', '.join(allowed_top)})"
            )
            continue
        if not isinstance(value, dict):
            problem(key, value, f"a table [{key}]")

    for section, fields in kind.schema.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            continue
        out[section] = _validate_table(fields, table, f"[{section}]", source, root_path, problems)

    if problems:
        raise BadInput(problems)
    if kind.check is not None:
        cross = kind.check(out)
        if cross:
            raise BadInput([f"{source}: {p}" for p in cross])
    return out


def _validate_table(
    fields: dict[str, Field],
    table: dict,
    where_table: str,
    source: str,
    root_path: Path,
    problems: list[str],
) -> dict[str, Any]:
    """One table's keys checked against ``fields`` (defaults filled); problems appended."""
    out: dict[str, Any] = {}
    for key in table:
        if key not in fields:
            close = difflib.get_close_matches(key, list(fields), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            problems.append(
                f"{source}: {where_table} {key}: unknown key{hint} (allowed: {', '.join(fields)})"
            )
    for key, f in fields.items():
        where = f"{where_table} {key}"
        if key not in table:
            if f.required:
                problems.append(f"{source}: {where}: missing required key (expected {f.allowed()})")
            else:
                out[key] = copy.deepcopy(f.default)
            continue
        value = table[key]
        why = _type_problem(f, value)
        if why is None and f.kind == "path":
            why = _path_problem(value, root_path)
        if why is not None:
            problems.append(f"{source}: {where} = {_show(value)}: expected {why}")
            continue
        if f.kind == "table_list":
            out[key] = [
                _validate_table(f.items or {}, item, f"{where}[{j}]", source, root_path, problems)
                for j, item in enumerate(value)
            ]
            continue
        out[key] = _normalise(f, value)
    return out


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def parse_rig_bytes(raw: bytes, source: str) -> dict:
    """Parse rig-file bytes to a TOML table, with one clear message for what is not TOML."""
    if not raw.strip():
        raise BadInput(
            f"{source}: the file is empty: expected a TOML rig file with schema, kind, name"
        )
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BadInput(
            f"{source}: byte {exc.start}: not UTF-8 text (binary file?): expected a TOML rig file"
        ) from None
    if "\x00" in text:
        raise BadInput(f"{source}: contains NUL bytes (binary file?): expected a TOML rig file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(f"{source}: not valid TOML: {exc}") from None


def load_rig(path: str | os.PathLike) -> dict:
    """Read, parse and validate a rig file. Raises :class:`BadInput` on any problem."""
    path = Path(path)
    raw = read_input_bytes(path, "a TOML rig file")
    data = parse_rig_bytes(raw, str(path))
    return validate_rig(data, source=str(path), root=path.parent)


def loads_rig(text: str, source: str = "<string>", root: str | os.PathLike | None = None) -> dict:
    return validate_rig(parse_rig_bytes(text.encode("utf-8"), source), source=source, root=root)


# ---------------------------------------------------------------------------------------------
# Writing TOML. The rig is a flat set of tables of scalars and lists, so a small writer suffices
# and the extension needs no extra wheel.


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write non-finite number {value!r} to a rig file")
        text = repr(value)
        return text if ("." in text or "e" in text or "inf" in text) else text + ".0"
    if isinstance(value, str):
        out = ['"']
        for ch in value:
            if ch in '"\\':
                out.append("\\" + ch)
            elif ch == "\n":
                out.append("\\n")
            elif ch == "\t":
                out.append("\\t")
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        out.append('"')
        return "".join(out)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to a rig file")


def _dump_table(lines: list[str], header: str, fields: dict[str, Field], table: dict) -> None:
    """``table``'s scalar keys under ``header``, then its arrays of tables (``[[header.k]]``)."""
    lines.append("")
    lines.append(header)
    name = header.strip("[]")
    for key, f in fields.items():
        if key in table and f.kind != "table_list":
            lines.append(f"{key} = {_toml_value(table[key])}")
    for key, f in fields.items():
        if key in table and f.kind == "table_list":
            for item in table[key]:
                _dump_table(lines, f"[[{name}.{key}]]", f.items or {}, item)


def dumps_rig(rig: dict) -> str:
    """Serialise a validated rig to TOML text, tables and keys in schema order."""
    from .rigs import get_kind

    kind = get_kind(rig["kind"])
    lines = [f"{k} = {_toml_value(rig[k])}" for k in TOP_LEVEL]
    for section, fields in kind.schema.items():
        _dump_table(lines, f"[{section}]", fields, rig.get(section, {}))
    return "\n".join(lines) + "\n"


def save_rig(rig: dict, path: str | os.PathLike) -> None:
    """Validate ``rig`` and write it atomically to ``path``."""
    from .atomic import write_text

    text = dumps_rig(rig)
    loads_rig(text, source=str(path), root=Path(path).parent)  # never write an invalid file
    write_text(path, text)


def default_rig(kind_name: str, name: str = "untitled", seed: int = 0) -> dict:
    """A rig of ``kind_name`` with every default; required keys must be set by the caller."""
    from .rigs import get_kind

    kind = get_kind(kind_name)
    rig: dict[str, Any] = {"schema": SCHEMA_VERSION, "kind": kind_name, "name": name, "seed": seed}
    for section, fields in kind.schema.items():
        rig[section] = {k: copy.deepcopy(f.default) for k, f in fields.items() if not f.required}
    return rig
