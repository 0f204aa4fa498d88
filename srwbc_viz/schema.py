"""The keys of the robot and scenario files, declared once, and the reader that takes them from the declaration.

A file's keys are a :class:`Schema`: one :class:`Key` per key path (type, default, allowed values, unit, a
one-line meaning). :class:`Table` reads a TOML table against it: a key's default, choices and range check
come from its declaration, reading a key that is not declared is a programming error
(:class:`UndeclaredKey`, not a user's), and ``finish()`` refuses what the file holds beyond what was read,
naming the declared keys. So a key the loader accepts is always a key the declaration (and the
configuration reference generated from it, ``docs/configuration.rst``) lists.

Key paths are dotted from the file's top; a segment in angle brackets is a name the file chooses
(``robot.home.<joint>``, ``world.object.<name>``); an array of tables is declared as its table
(``event``) and its entries' keys below it (``event.t``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from srwbc_viz.control.params import number, type_name
from srwbc_viz.errors import ConfigError, InvalidParameter

__all__ = ["REQUIRED", "Computed", "Key", "Schema", "Table", "UndeclaredKey", "toml_value"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: The default of a key the file must give.
REQUIRED = _Required()
_MISSING = object()


@dataclass(frozen=True)
class Computed:
    """A default the loader computes from the rest of the file (``text`` says how, for the reference)."""

    text: str


@dataclass(frozen=True)
class Key:
    """One key of a file.

    Attributes:
        path: Dotted path from the file's top (``robot.collision.meshes``; ``<name>``: any name).
        type: What it takes, as the reference says it ("string", "number", "table", "array of tables", ...).
        meaning: One line: what it does.
        default: Its value when absent: a value, :data:`REQUIRED`, or :class:`Computed`.
        choices: The strings it may be (empty: any).
        unit: Its unit (``"s"``, ``"rad or m"``), empty if none.
        allowed: The range in words (``"> 0"``), shown in errors and in the reference.
        check: The range as a predicate on a number (``Table.number``).
    """

    path: str
    type: str
    meaning: str
    default: Any = REQUIRED
    choices: tuple[str, ...] = ()
    unit: str = ""
    allowed: str = ""
    check: Callable[[float], bool] | None = None

    @property
    def name(self) -> str:
        return self.path.rsplit(".", 1)[-1]

    @property
    def parent(self) -> str:
        return self.path.rsplit(".", 1)[0] if "." in self.path else ""

    @property
    def is_table(self) -> bool:
        return self.type in ("table", "array of tables")

    @property
    def default_text(self) -> str:
        """The default as the reference shows it: a TOML value, ``required``, or the computed default's words."""
        if self.default is REQUIRED:
            return "required"
        if isinstance(self.default, Computed):
            return self.default.text
        return toml_value(self.default)


def toml_value(value: Any) -> str:
    """A value as it is written in TOML (``"convex"``, ``true``, ``[0.0, 0.0]``, ``inf``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, float):
        return "inf" if value == float("inf") else repr(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }" if value else "{}"
    return str(value)


class UndeclaredKey(LookupError):
    """The loader read a key its schema does not declare (a bug of the loader or the schema, not of a file)."""


class Schema:
    """The declared keys of one kind of file, by path (in declaration order)."""

    def __init__(self, title: str, keys: Iterable[Key]):
        self.title = title
        self.keys: dict[str, Key] = {}
        for k in keys:
            if k.path in self.keys:
                raise ValueError(f"{title}: {k.path} is declared twice")
            if k.parent and k.parent not in self.keys:
                raise ValueError(f"{title}: {k.path} is declared before its table {k.parent}")
            self.keys[k.path] = k

    def children(self, table: str) -> list[Key]:
        """The keys declared directly in ``table`` (its declared path; ``""``: the file's top)."""
        return [k for k in self.keys.values() if k.parent == table]

    def find(self, table: str, name: str) -> Key | None:
        """The declaration of key ``name`` of ``table``: its own, else the table's ``<...>`` entry."""
        exact = self.keys.get(f"{table}.{name}" if table else name)
        if exact is not None:
            return exact
        return next((k for k in self.children(table) if k.name.startswith("<")), None)

    def undeclared(self, data: dict[str, Any], table: str = "", where: str = "") -> list[str]:
        """The keys of a parsed file (``data``) this schema does not declare, as dotted paths.

        A declared table with no keys declared inside (``controller``, ``task.<name>``: the controller
        file's keys) is not looked into."""
        out = []
        for name, value in data.items():
            path = f"{where}.{name}" if where else name
            key = self.find(table, name)
            if key is None:
                out.append(path)
            elif key.is_table and self.children(key.path):
                items = value if isinstance(value, list) else [value]
                for k, item in enumerate(items):
                    if isinstance(item, dict):
                        out += self.undeclared(item, key.path, f"{path}[{k + 1}]" if isinstance(value, list) else path)
        return out


class Table:
    """A TOML table being read: every key taken is checked, leftovers are errors.

    With a ``schema``, each key read must be declared there (its default, choices and range come from the
    declaration unless the call gives them); without one (the controller file, whose keys are validated by
    :mod:`srwbc_viz.control.params`), any key may be read.

    Args:
        data: The parsed table.
        file: The file it came from (named in errors).
        key: Its dotted path as errors name it (``event[2]``, ``world.object.cup``).
        schema: The file's declared keys, if any.
        decl: Its declared path in ``schema`` (``event``, ``world.object.<name>``); default: ``key``.
    """

    def __init__(self, data: Any, file: Path, key: str, schema: Schema | None = None, decl: str | None = None):
        if not isinstance(data, dict):
            raise ConfigError(file, key or "(top level)", f"expected a table, got {type_name(data)}")
        self.data, self.file, self.key = data, file, key
        self.schema, self.decl = schema, key if decl is None else decl
        self._taken: set[str] = set()

    def path(self, name: str) -> str:
        return f"{self.key}.{name}" if self.key else name

    def error(self, name: str, reason: str) -> ConfigError:
        return ConfigError(self.file, self.path(name), reason)

    def has(self, name: str) -> bool:
        return name in self.data

    def declared(self, name: str) -> Key | None:
        """The declaration of key ``name`` (None without a schema); :class:`UndeclaredKey` if it has none."""
        if self.schema is None:
            return None
        found = self.schema.find(self.decl, name)
        if found is None:
            where = f"{self.decl}.{name}" if self.decl else name
            raise UndeclaredKey(f"{where} is read by the loader but not declared in the {self.schema.title} schema")
        return found

    def raw(self, name: str, default: Any = _MISSING) -> Any:
        declared = self.declared(name)
        if declared is not None and not isinstance(declared.default, Computed):
            if default is _MISSING:
                default = _MISSING if declared.default is REQUIRED else copy.deepcopy(declared.default)
            # (a required key may be read with a default: the loader reports its absence in its own words)
            elif declared.default is not REQUIRED and default != declared.default:
                raise UndeclaredKey(f"{declared.path}: the loader's default {default!r} is not the declared one")
        self._taken.add(name)
        if name not in self.data:
            if default is _MISSING:
                raise self.error(name, "missing (required)")
            return default
        return self.data[name]

    def table(self, name: str, default: Any = _MISSING, decl: str | None = None) -> Table:
        declared = self.declared(name)
        child = decl if decl is not None else (declared.path if declared is not None else None)
        return Table(self.raw(name, default), self.file, self.path(name), self.schema, child)

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        declared = self.declared(name)
        if choices is None and declared is not None and declared.choices:
            choices = declared.choices
        value = self.raw(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {type_name(value)}")
        if choices is not None and value not in choices:
            raise self.error(name, f"{value!r} is not one of {', '.join(map(repr, choices))}")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self.raw(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {type_name(value)}")
        return value

    def number(
        self, name: str, default: Any = _MISSING, *, check: Callable[[float], bool] | None = None, allowed: str = ""
    ) -> float:
        declared = self.declared(name)
        if declared is not None:
            check = check if check is not None else declared.check
            allowed = allowed or _allowed(declared)
        value = self.raw(name, default)
        with self.attributing():
            return number(name, value, check, allowed)

    @contextmanager
    def attributing(self):
        """Turn an InvalidParameter raised inside into a ConfigError on this table's file and key."""
        try:
            yield
        except InvalidParameter as exc:
            raise ConfigError(self.file, self.path(exc.key), exc.reason) from None

    def finish(self, what: str = "") -> None:
        """Every key was taken; otherwise a ConfigError on the first unknown one (``what``: whose keys).

        The keys named as allowed are the declared ones (with a schema), else those read."""
        unknown = [k for k in self.data if k not in self._taken]
        if unknown:
            names = set(self._taken)
            if self.schema is not None:
                names |= {k.name for k in self.schema.children(self.decl) if not k.name.startswith("<")}
            allowed = ", ".join(sorted(names)) or "(none)"
            raise self.error(unknown[0], f"unknown key{f' {what}' if what else ''}; allowed keys here: {allowed}")


def _allowed(key: Key) -> str:
    """A number's range with its unit, as errors say it (``> 0 [s]``)."""
    if key.unit and f"[{key.unit}]" not in key.allowed:
        return f"{key.allowed} [{key.unit}]".strip()
    return key.allowed
