"""Loading and validating TOML mission files.

A mission file names a consensus protocol (:mod:`mission.protocols`: a built-in or
installed one by name, or a class of a module or a file), the protocol's parameters in
its table (``[sampling]``, ``[formation]``, ...), the agents taking part ([[agents]]) and
the topology schedule they communicate over ([topology] with [[topology.graphs]]).
Every problem with a file is reported as one :class:`MissionError` naming the
offending field, e.g. ``mission.toml: topology.graphs[0].edges[1]: agent 7 is not in
[[agents]]``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import operator
import os
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Literal, NewType, TypeVar, cast, overload

import numpy as np

from mission import bounds as B
from mission import protocols
from mission.graphs import TOLERANCE, Graph
from mission.protocols.base import Protocol
from mission.protocols.parts import REQUIRED, Parameter, ParameterError
from mission.schedules import SCHEDULES, TopologySchedule
from mission.vocabulary import Kind

#: TOML data as ``tomllib`` reads it: a value may be of any TOML type (Any), checked as it is read
TomlTable = dict[str, Any]
KINDS = (Kind.ROVER, Kind.QUAD)  #: an agent's ``kind`` values, in the order errors list them


class MissionError(Exception):
    """A mission file that cannot be used; ``str()`` is ``f"{source}: {field}: {problem}"``.

    ``misplaced`` says that the field has no place where it is (an unknown key, or a
    section or key the protocol or schedule does not use) rather than a bad value.
    """

    def __init__(self, source: str, field: str, problem: str, misplaced: bool = False) -> None:
        super().__init__(source, field, problem, misplaced)
        self.source = source
        self.field = field
        self.problem = problem
        self.misplaced = misplaced

    def __str__(self) -> str:
        return f"{self.source}: {self.field}: {self.problem}"


@dataclass(frozen=True)
class AgentSpec:
    """One ``[[agents]]`` entry; ``id`` is also the agent's MAVLink system id. A quadrotor
    may carry a payload: ``payload_kg`` at ``payload_offset_m`` (body FLU, from the frame
    centre), a point mass its controller does not know of (Section 6.4.2)."""

    id: int
    kind: Kind
    x: float
    y: float
    heading_rad: float = 0.0
    start_s: float = 0.0
    payload_kg: float = 0.0
    payload_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class NetworkSpec:
    """``[network]``: simulated link properties."""

    loss_probability: float = 0.0


@dataclass(frozen=True)
class TopologySpec:
    """``[topology]``: the graphs and how the schedule switches between them."""

    schedule: str
    switch_every: int
    graphs: tuple[Graph, ...]
    transition: tuple[tuple[float, ...], ...] | None = None
    initial: int = 0


@dataclass(frozen=True)
class Mission:
    """A validated mission file: its ``protocol`` holds the protocol's parameters."""

    name: str
    protocol: Protocol
    duration_s: float
    seed: int
    tolerance_m: float
    agents: tuple[AgentSpec, ...]
    topology: TopologySpec
    network: NetworkSpec = NetworkSpec()
    description: str = ""
    source: str = "<string>"

    @property
    def ids(self) -> tuple[int, ...]:
        """Agent ids in file order, the order every graph uses."""
        return tuple(agent.id for agent in self.agents)

    def schedule(self) -> TopologySchedule:
        """A fresh topology schedule, seeded with the mission seed."""
        t = self.topology
        return TopologySchedule(
            t.schedule,
            t.graphs,
            t.switch_every,
            seed=self.seed,
            transition=np.array(t.transition) if t.transition is not None else None,
            initial=t.initial,
        )

    def agent(self, id: int) -> AgentSpec:
        """The agent with this id (KeyError if there is none)."""
        for agent in self.agents:
            if agent.id == id:
                return agent
        raise KeyError(id)


def examples_dir() -> Path:
    """The folder of the example missions shipped with ``mission`` (package data)."""
    # a package on disk: its Traversable is a pathlib.Path
    return Path(os.fspath(cast(os.PathLike[str], resources.files("mission") / "examples")))


MAX_FILE_BYTES = 1 << 20  #: a mission or sweep file larger than this is refused unread (the examples are < 4 KB)
MAX_DEPTH = 32  #: the deepest nesting of keys, tables and arrays a mission or sweep file may have


def read_text(path: str | os.PathLike[str], error: type[MissionError] | None = None) -> str:
    """The text of the mission (or sweep) file at ``path``, refused as ``error`` (one line,
    field ``file``) when it cannot be read, is larger than :data:`MAX_FILE_BYTES` (before a
    byte of it is read) or is not UTF-8."""
    error = error or MissionError
    source = os.fsdecode(path)
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_FILE_BYTES:
                raise error(source, "file", f"{size:,} bytes: larger than {MAX_FILE_BYTES:,}, so not read")
            data = f.read(MAX_FILE_BYTES + 1)
    except OSError as e:
        raise error(source, "file", f"cannot read: {e.strerror or e}") from None
    if len(data) > MAX_FILE_BYTES:  # a file that grew, or a device
        raise error(source, "file", f"larger than {MAX_FILE_BYTES:,} bytes, so not read")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(source, "file", f"not UTF-8 text: {e}") from None


def load_mission(path: str | os.PathLike[str]) -> Mission:
    """Read and validate the mission file at ``path``."""
    return parse_mission(read_text(path), os.fsdecode(path))


def parse_mission(text: str, source: str = "<string>") -> Mission:
    """Validate the mission file contents ``text``; ``source`` names it in errors."""
    return mission_from_data(read_toml(text, source), source)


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


def read_toml(text: str, source: str) -> TomlTable:
    """The TOML document ``text`` as a dict; a :class:`MissionError` at ``syntax`` if it is
    not TOML or nests deeper than :data:`MAX_DEPTH`."""
    deep = nesting(text)
    if deep > MAX_DEPTH:
        raise MissionError(source, "syntax", f"keys, tables or arrays nested {deep} deep, more than {MAX_DEPTH}")
    try:
        return tomllib.loads(text)
    except ValueError as e:  # TOMLDecodeError, or an integer too long to convert
        raise MissionError(source, "syntax", _one_line(str(e))) from None
    except RecursionError:
        raise MissionError(source, "syntax", "arrays or tables nested too deeply") from None


def mission_from_data(data: TomlTable, source: str = "<string>") -> Mission:
    """Validate a mission file already read as TOML (``tomllib``'s dict), e.g. one with
    some values set by a sweep; ``source`` names it in errors."""
    try:
        return _mission(_Table(data), source)
    except _Invalid as e:
        raise MissionError(source, e.field, e.problem, e.misplaced) from None


# --- reading -----------------------------------------------------------------


class _Invalid(Exception):
    """A problem at ``field``; parse_mission adds the source (``misplaced``: see MissionError)."""

    def __init__(self, field: str, problem: str, misplaced: bool = False) -> None:
        super().__init__(field, problem, misplaced)
        self.field = field
        self.problem = problem
        self.misplaced = misplaced


#: a distinct type for the "no default: required" sentinel (at run time a plain object)
_Required = NewType("_Required", object)
_REQUIRED = _Required(object())
_Spec = TypeVar("_Spec")
_T = TypeVar("_T")
_D = TypeVar("_D")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _key(name: str) -> str:
    """A key as TOML would spell it in a dotted path."""
    return name if _BARE_KEY.fullmatch(name) else json.dumps(name)


def _describe(value: object) -> str:
    """What a TOML value is, for "expected ..., got ..." messages."""
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, int):
        return f"integer {_short(str(value))}"
    if isinstance(value, float):
        return f"float {value!r}"
    if isinstance(value, str):
        return f"string {_short(json.dumps(value, ensure_ascii=False))}"
    if isinstance(value, list):
        return f"array of {len(value)}"
    if isinstance(value, dict):
        return "table"
    return f"{type(value).__name__} {value}"  # TOML dates and times


def _short(text: str, limit: int = 40) -> str:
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
            raise _Invalid(field, f"must be {symbol} {bounds[name]}, got {_short(repr(value))}")


def _in_range(number: float, field: str, bound: B.Bound | None) -> None:
    """Fail unless ``number`` is within ``bound`` (by default the table's for ``field``,
    :data:`mission.bounds.MISSION`)."""
    bound = bound if bound is not None else B.MISSION.get(B.mission_key(field))
    problem = bound.problem(number) if bound is not None else None
    if problem is not None:
        raise _Invalid(field, problem)


def _number(value: object, field: str, bound: B.Bound | None = None, **bounds: float) -> float:
    """A finite number (integers accepted, booleans not) within the field's
    :class:`~mission.bounds.Bound` (or ``bound``) and ``bounds``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _Invalid(field, f"expected a number, got {_describe(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise _Invalid(field, f"expected a finite number, got {_describe(value)}")
    _in_range(number, field, bound)
    _check_bounds(number, field, **bounds)
    return number


def _number_or_auto(value: object, field: str, bound: B.Bound | None = None, **bounds: float) -> float | None:
    """A number, or ``None`` for ``"auto"``."""
    if value == "auto":
        return None
    if isinstance(value, str):
        raise _Invalid(field, f'expected "auto" or a number, got {_describe(value)}')
    return _number(value, field, bound, **bounds)


def _integer(value: object, field: str, bound: B.Bound | None = None, **bounds: int) -> int:
    """An integer (not a float or a boolean) within the field's :class:`~mission.bounds.Bound`
    (or ``bound``) and ``bounds``."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise _Invalid(field, f"expected an integer, got {_describe(value)}")
    _in_range(value, field, bound)
    _check_bounds(value, field, **bounds)
    return value


def _string(value: object, field: str, choices: tuple[str, ...] = ()) -> str:
    """A string, one of ``choices`` if given."""
    if not isinstance(value, str):
        raise _Invalid(field, f"expected a string, got {_describe(value)}")
    if choices and value not in choices:
        raise _Invalid(field, f"must be one of {', '.join(choices)}; got {_describe(value)}")
    return value


def _boolean(value: object, field: str) -> bool:
    if not isinstance(value, bool):
        raise _Invalid(field, f"expected a boolean, got {_describe(value)}")
    return value


def _array(value: object, field: str) -> list[tuple[str, object]]:
    """An array as ``(field path, item)`` pairs."""
    if not isinstance(value, list):
        raise _Invalid(field, f"expected an array, got {_describe(value)}")
    return [(f"{field}[{n}]", item) for n, item in enumerate(value)]


def _table(value: object, field: str) -> _Table:
    if not isinstance(value, dict):
        raise _Invalid(field, f"expected a table, got {_describe(value)}")
    return _Table(value, field)


class _Table:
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
        return f"{self.path}.{_key(name)}" if self.path else _key(name)

    def has(self, name: str) -> bool:
        return name in self._data

    def names(self) -> list[str]:
        """The table's keys in file order (for tables whose keys are data, such as a sweep's [axes])."""
        return list(self._data)

    # **options: check's keywords, each of its own type (Any)
    @overload
    def read(self, name: str, default: _Required, check: Callable[..., _T], **options: Any) -> _T: ...
    @overload
    def read(self, name: str, default: _D, check: Callable[..., _T], **options: Any) -> _T | _D: ...

    def read(self, name: str, default: object, check: Callable[..., _T], **options: Any) -> object:
        """``check(value, field path, **options)`` of the value of ``name``, or ``default``."""
        self._used.append(name)
        if name in self._data:
            return check(self._data[name], self.field(name), **options)
        if default is _REQUIRED:
            raise _Invalid(self.field(name), "missing")
        return default

    def number(self, name: str, default: float | _Required = _REQUIRED, bound: B.Bound | None = None,
               **bounds: float) -> float:
        return self.read(name, default, _number, bound=bound, **bounds)

    def number_or_auto(self, name: str, bound: B.Bound | None = None, **bounds: float) -> float | None:
        """A number, or ``None`` for ``"auto"`` (also the default)."""
        return self.read(name, None, _number_or_auto, bound=bound, **bounds)

    def integer(self, name: str, default: int | _Required = _REQUIRED, bound: B.Bound | None = None,
                **bounds: int) -> int:
        return self.read(name, default, _integer, bound=bound, **bounds)

    def string(self, name: str, default: str | _Required = _REQUIRED, choices: tuple[str, ...] = ()) -> str:
        return self.read(name, default, _string, choices=choices)

    def boolean(self, name: str, default: bool) -> bool:
        return self.read(name, default, _boolean)

    def array(self, name: str) -> list[tuple[str, object]]:
        """A required array as ``(field path, item)`` pairs."""
        return self.read(name, _REQUIRED, _array)

    @overload
    def table(self, name: str, required: Literal[True] = True) -> _Table: ...
    @overload
    def table(self, name: str, required: bool) -> _Table | None: ...

    def table(self, name: str, required: bool = True) -> _Table | None:
        """A sub-table ``[name]``; ``None`` if it is absent and not required."""
        return self.read(name, _REQUIRED if required else None, _table)

    def tables(self, name: str, at_least: int) -> list[_Table]:
        """A required array of tables ``[[name]]`` with at least ``at_least`` entries."""

        def check(value: object, field: str) -> list[_Table]:
            if not isinstance(value, list):
                raise _Invalid(
                    field, f"expected an array of tables [[{name}]], got {_describe(value)}"
                )
            if len(value) < at_least:
                raise _Invalid(field, f"at least {at_least} needed, got {len(value)}")
            return [_table(item, item_field) for item_field, item in _array(value, field)]

        return self.read(name, _REQUIRED, check)

    def reject(self, name: str, problem: str) -> None:
        """Fail with ``problem`` if ``name`` is present."""
        if name in self._data:
            raise _Invalid(self.field(name), problem, misplaced=True)

    def done(self) -> None:
        """Fail on the first key that no accessor has read."""
        for name, value in self._data.items():
            if name not in self._used:
                kind = "section" if isinstance(value, dict) else "field"
                allowed = ", ".join(dict.fromkeys(self._used))
                raise _Invalid(self.field(name), f"unknown {kind} (allowed here: {allowed})", misplaced=True)


# --- the mission file --------------------------------------------------------


def _mission(top: _Table, source: str) -> Mission:
    name = top.string("name")
    if not name.strip():
        raise _Invalid(top.field("name"), "must not be empty")
    description = top.string("description", "")
    cls = top.read("protocol", _REQUIRED, _protocol_class, source=source)
    duration_s = top.number("duration_s")
    seed = top.integer("seed", 0)
    tolerance_m = top.number("tolerance_m")
    network_table = top.table("network", required=False)
    network = _network(network_table) if network_table is not None else NetworkSpec()

    agents = _agents(top.tables("agents", at_least=2), cls)
    for other in protocols.BUILT_IN:  # a table of another protocol is misplaced, not unknown
        table = protocols.load(other).table
        if table is not None and table != cls.table:  # a protocol without a table has none to misplace
            top.reject(table, f"not used by protocol {cls.name} (it is {other}'s)")
    protocol = _protocol(top, cls, agents)
    topology = _topology(top.table("topology"), tuple(agent.id for agent in agents))
    top.done()
    return Mission(
        name=name,
        protocol=protocol,
        duration_s=duration_s,
        seed=seed,
        tolerance_m=tolerance_m,
        agents=agents,
        topology=topology,
        network=network,
        description=description,
        source=source,
    )


def _protocol_class(value: object, field: str, source: str) -> type[Protocol]:
    """The protocol class ``value`` names, a file's path taken from the mission file's folder."""
    spec = _string(value, field)
    folder = os.path.dirname(source) if source and not source.startswith("<") else None
    try:
        return protocols.load(spec, folder or ".")
    except protocols.ProtocolError as error:
        raise _Invalid(field, _one_line(str(error))) from None


def _protocol(top: _Table, cls: type[Protocol], agents: tuple[AgentSpec, ...]) -> Protocol:
    """The protocol with its parameters read from its table, checked against ``agents``."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    parameters = cls.parameters()
    values: dict[str, Any] = {}  # Any: each parameter's value, of its own type
    if cls.table is not None:
        needed = any(fields[n].default is REQUIRED for n in parameters)
        if not top.has(cls.table) and needed:
            raise _Invalid(cls.table, f"missing (protocol {cls.name} needs [{cls.table}])")
        t = top.table(cls.table, required=False) or _Table({}, cls.table)
        for n, par in parameters.items():
            default = fields[n].default
            values[n] = t.read(n, _REQUIRED if default is REQUIRED else default, _parameter, par=par,
                               agents=len(agents))
        for other in protocols.BUILT_IN:  # a parameter of another protocol on the same table is misplaced
            other_cls = protocols.load(other)
            if other_cls is not cls and other_cls.table == cls.table:
                for n in other_cls.parameters():
                    if n not in parameters:
                        t.reject(n, f"only used by protocol {other}")
        t.done()
    protocol = cls(**values)
    try:
        protocol.check(agents)
    except ParameterError as error:
        field = error.field if error.field.startswith("agents") else f"{cls.table}.{error.field}"
        raise _Invalid(field, error.problem) from None
    return protocol


def _parameter(
    value: object, field: str, par: Parameter, agents: int
) -> float | int | tuple[int, ...] | tuple[tuple[float, ...], ...] | None:
    """A protocol parameter's value, as its :class:`~mission.protocols.parts.Parameter` says."""
    if par.kind == "number":
        return _number_or_auto(value, field, bound=par.bound) if par.auto else _number(value, field, par.bound)
    if par.kind == "integer":
        return _integer(value, field, par.bound)
    items = _array(value, field)
    if par.kind == "integers":
        if not items:
            raise _Invalid(field, "must not be empty")
        return tuple(_integer(v, f, par.bound) for f, v in items)
    if len(items) != agents:
        raise _Invalid(field, f"expected {agents} entries, one per agent in [[agents]] order, got {len(items)}")
    rows = []
    for row_field, row in items:
        numbers = _array(row, row_field)
        if len(numbers) != par.shape:
            raise _Invalid(row_field, f"expected {par.shape} numbers, got {_describe(row)}")
        rows.append(tuple(_number(v, f, par.bound) for f, v in numbers))
    return tuple(rows)


def _network(t: _Table) -> NetworkSpec:
    spec = NetworkSpec(loss_probability=t.number("loss_probability", 0.0))
    t.done()
    return spec


def _agents(tables: list[_Table], cls: type[Protocol]) -> tuple[AgentSpec, ...]:
    """The agents; only an asynchronous protocol's may start their clocks at their own times."""
    agents: list[AgentSpec] = []
    first_with_id: dict[int, str] = {}
    for t in tables:
        agent_id = t.integer("id")
        if agent_id in first_with_id:
            raise _Invalid(
                t.field("id"), f"duplicate id {agent_id} (also {first_with_id[agent_id]})"
            )
        first_with_id[agent_id] = t.path
        kind = Kind(t.string("kind", choices=KINDS))
        x = t.number("x")
        y = t.number("y")
        heading_rad = math.radians(t.number("heading_deg", 0.0))
        start_s = t.number("start_s", 0.0)
        if cls.synchronous and start_s != 0:
            raise _Invalid(t.field("start_s"), f"not used by protocol {cls.name}: only the vehicles of an "
                           "asynchronous protocol keep their own clocks", misplaced=True)
        payload_kg, offset = _payload(t, kind)
        t.done()
        agents.append(AgentSpec(agent_id, kind, x, y, heading_rad, start_s, payload_kg, offset))
    return tuple(agents)


def _payload(t: _Table, kind: Kind) -> tuple[float, tuple[float, float, float]]:
    """An agent's ``payload_kg`` and ``payload_offset_m``: a quadrotor's only, within the
    vehicle's limits (:data:`mission.bounds.MISSION`, as ``concord sitl --payload-kg`` takes them)."""
    mass = t.number("payload_kg", 0.0)
    if mass and kind != Kind.QUAD:
        raise _Invalid(t.field("payload_kg"), "only used by a quadrotor: a robot carries no payload", misplaced=True)
    if not t.has("payload_offset_m"):
        return mass, (0.0, 0.0, 0.0)
    if not mass:
        raise _Invalid(t.field("payload_offset_m"), "only used by a payload: set payload_kg above 0", misplaced=True)
    items = t.array("payload_offset_m")
    if len(items) != 3:
        raise _Invalid(t.field("payload_offset_m"), f"must be [x, y, z] in metres, got {len(items)} numbers")
    x, y, z = (_number(value, field) for field, value in items)
    return mass, (x, y, z)


def _topology(t: _Table, ids: tuple[int, ...]) -> TopologySpec:
    schedule = t.string("schedule", choices=SCHEDULES)
    switch_every = t.integer("switch_every", 1)
    graphs = tuple(_graph(g, ids) for g in t.tables("graphs", at_least=1))
    if schedule == "fixed" and len(graphs) != 1:
        raise _Invalid(
            t.field("graphs"), f"schedule fixed takes exactly 1 graph, got {len(graphs)}"
        )
    transition = None
    initial = 0
    if schedule == "markov":
        transition = t.read("transition", _REQUIRED, _transition, n=len(graphs))
        initial = t.integer("initial", 0, ge=0, le=len(graphs) - 1)
    else:
        t.reject("transition", "only used by schedule markov")
        t.reject("initial", "only used by schedule markov")
    t.done()
    return TopologySpec(schedule, switch_every, graphs, transition, initial)


def _transition(value: object, field: str, n: int) -> tuple[tuple[float, ...], ...]:
    """An n×n row-stochastic matrix."""
    rows = _array(value, field)
    if len(rows) != n:
        raise _Invalid(field, f"expected {n} rows (one per graph), got {len(rows)}")
    matrix = []
    for row_field, row in rows:
        entries = _array(row, row_field)
        if len(entries) != n:
            raise _Invalid(row_field, f"expected {n} entries (one per graph), got {len(entries)}")
        probabilities = tuple(_number(p, p_field) for p_field, p in entries)
        if abs(sum(probabilities) - 1.0) > TOLERANCE:
            raise _Invalid(row_field, f"must sum to 1, sums to {sum(probabilities)!r}")
        matrix.append(probabilities)
    return tuple(matrix)


def _graph(t: _Table, ids: tuple[int, ...]) -> Graph:
    undirected = t.boolean("undirected", False)
    edges = []
    first_edge: dict[tuple[int, int], str] = {}  # (from, to) -> the edge that gave it
    for field, edge in t.array("edges"):
        j, i, weight = _edge(edge, field, ids)
        for pair in [(j, i), (i, j)] if undirected else [(j, i)]:
            if pair in first_edge:
                via = " with undirected = true" if undirected else ""
                raise _Invalid(
                    field, f"edge {pair[0]} -> {pair[1]} given twice{via} (also {first_edge[pair]})"
                )
            first_edge[pair] = field
        edges.append((j, i, weight))
    t.done()
    return Graph.from_edges(ids, edges, undirected)


def _edge(value: object, field: str, ids: tuple[int, ...]) -> tuple[int, int, float]:
    """``[from j, to i]`` or ``[from j, to i, weight a_ij]`` between known agents."""
    if not isinstance(value, list) or len(value) not in (2, 3):
        raise _Invalid(field, f"expected [from, to] or [from, to, weight], got {_describe(value)}")
    j = _integer(value[0], f"{field}[0]")
    i = _integer(value[1], f"{field}[1]")
    weight = _number(value[2], f"{field}[2]", B.MISSION["topology.graphs[].edges[].weight"]) if len(value) == 3 else 1.0
    for agent in (j, i):
        if agent not in ids:
            raise _Invalid(field, f"agent {_short(str(agent))} is not in [[agents]]")
    if i == j:
        raise _Invalid(field, f"self-loop {j} -> {i}")
    return j, i, weight
