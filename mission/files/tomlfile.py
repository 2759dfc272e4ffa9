"""Reading TOML files as mission and sweep files are read: refused unread when too large or
too deeply nested, every value checked as it is read, every problem one line naming its field.

A file format reads its top-level :class:`Table` with the accessors (``number``, ``string``,
``table``, ...; each takes the key, a default or none for required, and the bounds), calls
``done()`` on each table to refuse keys nothing read, and turns the :class:`Invalid` raised
into its own error with :func:`reported_as`.
"""

from __future__ import annotations

import json
import math
import operator
import os
import re
import tomllib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, Literal, NewType, Protocol, TypeVar, overload

from mission.files import bounds as B

#: TOML data as ``tomllib`` reads it: a value may be of any TOML type (Any), checked as it is read
TomlTable = dict[str, Any]

MAX_FILE_BYTES = 1 << 20  #: a mission or sweep file larger than this is refused unread (the examples are < 4 KB)
MAX_DEPTH = 32  #: the deepest nesting of keys, tables and arrays a mission or sweep file may have


def read_text(path: str | os.PathLike[str]) -> str:
    """The text of the file at ``path``; :class:`Invalid` at ``file`` when it cannot be read,
    is larger than :data:`MAX_FILE_BYTES` (before a byte of it is read) or is not UTF-8."""
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise Invalid("file", f"{size:,} bytes: larger than {MAX_FILE_BYTES:,}, so not read")
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise Invalid("file", f"cannot read: {e.strerror or e}") from None
    if len(data) > MAX_FILE_BYTES:  # a file that grew, or a device
        raise Invalid("file", f"larger than {MAX_FILE_BYTES:,} bytes, so not read")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise Invalid("file", f"not UTF-8 text: {e}") from None


def nesting(text: str) -> int:
    """How deep a TOML document nests: the most parts of a dotted key or table header, or
    the most arrays and inline tables open at once, whichever is more. A scan of the text,
    strings and comments skipped, so that a document too deep for ``tomllib`` (whose
    dotted keys cost time quadratic in their depth) is refused before it is parsed."""
    deepest = depth = 0
    i, n = 0, len(text)
    key_dots, in_key, header = 0, True, False
    while i < n:
        c = text[i]
        if c in "\"'":
            triple = text.startswith(c * 3, i)
            end = text.find(c * 3 if triple else c, i + (3 if triple else 1))
            while end != -1 and c == '"' and not triple and text[end - 1] == "\\" and text[end - 2] != "\\":
                end = text.find(c, end + 1)
            i = n if end == -1 else end + (3 if triple else 1)
            continue
        if c == "#":
            i = text.find("\n", i)
            i = n if i == -1 else i
            continue
        if c == "\n":
            if depth == 0:
                key_dots, in_key, header = 0, True, False
        elif c == "." and (in_key or header):
            key_dots += 1
            deepest = max(deepest, key_dots + 1)
        elif c == "=" and depth == 0:
            in_key = False
        elif c in "[{":
            if in_key and depth == 0 and c == "[":
                header = True
            else:
                depth += 1
                deepest = max(deepest, depth)
        elif c in "]}":
            if header and depth == 0:
                header = False
            else:
                depth = max(0, depth - 1)
        i += 1
    return deepest


def read_toml(text: str) -> TomlTable:
    """The TOML document ``text`` as a dict; :class:`Invalid` at ``syntax`` if it is not
    TOML or nests deeper than :data:`MAX_DEPTH`."""
    deep = nesting(text)
    if deep > MAX_DEPTH:
        raise Invalid("syntax", f"keys, tables or arrays nested {deep} deep, more than {MAX_DEPTH}")
    try:
        return tomllib.loads(text)
    except ValueError as e:  # TOMLDecodeError, or an integer too long to convert
        raise Invalid("syntax", one_line(str(e))) from None
    except RecursionError:
        raise Invalid("syntax", "arrays or tables nested too deeply") from None


class Invalid(Exception):
    """A problem at ``field`` (a dotted path); ``misplaced`` says the field has no place
    there (an unknown key, or one the file's other choices do not use) rather than a bad
    value. The file format adds the file's name: :func:`reported_as`."""

    def __init__(self, field: str, problem: str, misplaced: bool = False) -> None:
        super().__init__(field, problem, misplaced)
        self.field = field
        self.problem = problem
        self.misplaced = misplaced


#: a distinct type for the "no default: required" sentinel (at run time a plain object)
NoDefault = NewType("NoDefault", object)
NO_DEFAULT = NoDefault(object())
_T = TypeVar("_T")
_D = TypeVar("_D")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def one_line(text: str) -> str:
    """``text`` with its runs of white space, new lines among them, as single spaces."""
    return " ".join(text.split())


def toml_key(name: str) -> str:
    """A key as TOML would spell it in a dotted path."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def describe(value: object) -> str:
    """What a TOML value is, for "expected ..., got ..." messages."""
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, int):
        return f"integer {shorten(str(value))}"
    if isinstance(value, float):
        return f"float {value!r}"
    if isinstance(value, str):
        return f"string {shorten(json.dumps(value, ensure_ascii=False))}"
    if isinstance(value, list):
        return f"array of {len(value)}"
    if isinstance(value, dict):
        return "table"
    return f"{type(value).__name__} {value}"  # TOML dates and times


def shorten(text: str, limit: int = 40) -> str:
    """``text`` cut to ``limit`` characters, an ellipsis last, for quoting a value in a message."""
    return text if len(text) <= limit else text[: limit - 1] + "…"


_BOUNDS = (
    ("gt", operator.gt, ">"),
    ("ge", operator.ge, ">="),
    ("lt", operator.lt, "<"),
    ("le", operator.le, "<="),
)


def _check_bounds(value: float, field: str, **bounds: float) -> None:
    """Fail unless ``value`` satisfies every bound (keywords ``gt``, ``ge``, ``lt``, ``le``)."""
    for name, holds, symbol in _BOUNDS:
        if name in bounds and not holds(value, bounds[name]):
            raise Invalid(field, f"must be {symbol} {bounds[name]}, got {shorten(repr(value))}")


def _in_range(number: float, field: str, bound: B.Bound | None) -> None:
    """Fail unless ``number`` is within ``bound`` (by default the table's for ``field``,
    :data:`mission.files.bounds.MISSION`)."""
    bound = bound if bound is not None else B.MISSION.get(B.mission_key(field))
    problem = bound.problem(number) if bound is not None else None
    if problem is not None:
        raise Invalid(field, problem)


def check_number(value: object, field: str, bound: B.Bound | None = None, **bounds: float) -> float:
    """A finite number (integers accepted, booleans not) within the field's
    :class:`~mission.files.bounds.Bound` (or ``bound``) and ``bounds``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise Invalid(field, f"expected a number, got {describe(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise Invalid(field, f"expected a finite number, got {describe(value)}")
    _in_range(number, field, bound)
    _check_bounds(number, field, **bounds)
    return number


def check_number_or_auto(value: object, field: str, bound: B.Bound | None = None, **bounds: float) -> float | None:
    """A number, or ``None`` for ``"auto"``."""
    if value == "auto":
        return None
    if isinstance(value, str):
        raise Invalid(field, f'expected "auto" or a number, got {describe(value)}')
    return check_number(value, field, bound, **bounds)


def check_integer(value: object, field: str, bound: B.Bound | None = None, **bounds: int) -> int:
    """An integer (not a float or a boolean) within the field's :class:`~mission.files.bounds.Bound`
    (or ``bound``) and ``bounds``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise Invalid(field, f"expected an integer, got {describe(value)}")
    _in_range(value, field, bound)
    _check_bounds(value, field, **bounds)
    return value


def check_string(value: object, field: str, choices: tuple[str, ...] = ()) -> str:
    """A string, one of ``choices`` if given."""
    if not isinstance(value, str):
        raise Invalid(field, f"expected a string, got {describe(value)}")
    if choices and value not in choices:
        raise Invalid(field, f"must be one of {', '.join(choices)}; got {describe(value)}")
    return value


def check_boolean(value: object, field: str) -> bool:
    """A boolean."""
    if not isinstance(value, bool):
        raise Invalid(field, f"expected a boolean, got {describe(value)}")
    return value


def check_array(value: object, field: str) -> list[tuple[str, object]]:
    """An array as ``(field path, item)`` pairs."""
    if not isinstance(value, list):
        raise Invalid(field, f"expected an array, got {describe(value)}")
    return [(f"{field}[{n}]", item) for n, item in enumerate(value)]


def check_table(value: object, field: str) -> Table:
    """A table, as a :class:`Table` at ``field``."""
    if not isinstance(value, dict):
        raise Invalid(field, f"expected a table, got {describe(value)}")
    return Table(value, field)


class Table:
    """A TOML table that knows its path and which of its keys have been read.

    The accessors take the key, an optional default (returned as is when the key is
    absent; without one the key is required) and the bounds or choices for the value.
    """

    def __init__(self, data: TomlTable, path: str = "") -> None:
        self._data = data
        self.path = path
        self._used: list[str] = []

    def field(self, name: str) -> str:
        """The dotted path of ``name`` in this table."""
        return f"{self.path}.{toml_key(name)}" if self.path else toml_key(name)

    def has(self, name: str) -> bool:
        """Whether the table has the key ``name`` (read or not)."""
        return name in self._data

    def names(self) -> list[str]:
        """The table's keys in file order (for tables whose keys are data, such as a sweep's [axes])."""
        return list(self._data)

    # **options: check's keywords, each of its own type (Any)
    @overload
    def read(self, name: str, default: NoDefault, check: Callable[..., _T], **options: Any) -> _T: ...
    @overload
    def read(self, name: str, default: _D, check: Callable[..., _T], **options: Any) -> _T | _D: ...  # Any: as above

    def read(self, name: str, default: object, check: Callable[..., _T], **options: Any) -> object:  # Any: as above
        """``check(value, field path, **options)`` of the value of ``name``, or ``default``."""
        self._used.append(name)
        if name in self._data:
            return check(self._data[name], self.field(name), **options)
        if default is NO_DEFAULT:
            raise Invalid(self.field(name), "missing")
        return default

    def number(self, name: str, default: float | NoDefault = NO_DEFAULT, bound: B.Bound | None = None,
               **bounds: float) -> float:
        """A number (:func:`check_number`)."""
        return self.read(name, default, check_number, bound=bound, **bounds)

    def number_or_auto(self, name: str, bound: B.Bound | None = None, **bounds: float) -> float | None:
        """A number, or ``None`` for ``"auto"`` (also the default)."""
        return self.read(name, None, check_number_or_auto, bound=bound, **bounds)

    def integer(self, name: str, default: int | NoDefault = NO_DEFAULT, bound: B.Bound | None = None,
                **bounds: int) -> int:
        """An integer (:func:`check_integer`)."""
        return self.read(name, default, check_integer, bound=bound, **bounds)

    def string(self, name: str, default: str | NoDefault = NO_DEFAULT, choices: tuple[str, ...] = ()) -> str:
        """A string, one of ``choices`` if given."""
        return self.read(name, default, check_string, choices=choices)

    def boolean(self, name: str, default: bool) -> bool:
        """A boolean, ``default`` if absent."""
        return self.read(name, default, check_boolean)

    def array(self, name: str) -> list[tuple[str, object]]:
        """A required array as ``(field path, item)`` pairs."""
        return self.read(name, NO_DEFAULT, check_array)

    @overload
    def table(self, name: str, required: Literal[True] = True) -> Table: ...
    @overload
    def table(self, name: str, required: bool) -> Table | None: ...

    def table(self, name: str, required: bool = True) -> Table | None:
        """A sub-table ``[name]``; ``None`` if it is absent and not required."""
        return self.read(name, NO_DEFAULT if required else None, check_table)

    def tables(self, name: str, at_least: int) -> list[Table]:
        """A required array of tables ``[[name]]`` with at least ``at_least`` entries."""

        def check(value: object, field: str) -> list[Table]:
            if not isinstance(value, list):
                raise Invalid(
                    field, f"expected an array of tables [[{name}]], got {describe(value)}"
                )
            if len(value) < at_least:
                raise Invalid(field, f"at least {at_least} needed, got {len(value)}")
            return [check_table(item, item_field) for item_field, item in check_array(value, field)]

        return self.read(name, NO_DEFAULT, check)

    def reject(self, name: str, problem: str) -> None:
        """Fail with ``problem`` if ``name`` is present."""
        if name in self._data:
            raise Invalid(self.field(name), problem, misplaced=True)

    def done(self) -> None:
        """Fail on the first key that no accessor has read."""
        for name, value in self._data.items():
            if name not in self._used:
                kind = "section" if isinstance(value, dict) else "field"
                allowed = ", ".join(dict.fromkeys(self._used))
                raise Invalid(self.field(name), f"unknown {kind} (allowed here: {allowed})", misplaced=True)


# --- the mission file --------------------------------------------------------


class FileError(Protocol):
    """An error class for a file's problems: built from the file's name, the field, the
    problem and whether the field is misplaced (as :class:`mission.files.missionfile.MissionError`)."""

    def __call__(self, source: str, field: str, problem: str, misplaced: bool = False) -> Exception:
        """The error for ``problem`` at ``field`` of the file ``source``."""
        ...


@contextmanager
def reported_as(error: FileError, source: str) -> Iterator[None]:
    """Within the block, an :class:`Invalid` is raised as ``error`` of the file ``source``."""
    try:
        yield
    except Invalid as e:
        raise error(source, e.field, e.problem, e.misplaced) from None
