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
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, cast

import numpy as np

from mission import protocols
from mission.files import bounds as B
from mission.files.tomlfile import (
    NO_DEFAULT,
    Invalid,
    Table,
    TomlTable,
    check_array,
    check_integer,
    check_number,
    check_number_or_auto,
    check_string,
    describe,
    one_line,
    read_text,
    read_toml,
    reported_as,
    shorten,
)
from mission.maths.graphs import TOLERANCE, Graph
from mission.maths.schedules import SCHEDULES, TopologySchedule
from mission.protocols.base import Protocol
from mission.protocols.parts import REQUIRED, Parameter, ParameterError
from mission.vocabulary import Kind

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


def load_mission(path: str | os.PathLike[str], source: str | None = None) -> Mission:
    """Read and validate the mission file at ``path``; ``source`` (by default the path)
    names it in errors, and a protocol file it names is looked for beside it."""
    source = source if source is not None else os.fsdecode(path)
    with reported_as(MissionError, source):
        text = read_text(path)
    return parse_mission(text, source)


def parse_mission(text: str, source: str = "<string>") -> Mission:
    """Validate the mission file contents ``text``; ``source`` names it in errors."""
    with reported_as(MissionError, source):
        data = read_toml(text)
    return mission_from_data(data, source)


def mission_from_data(data: TomlTable, source: str = "<string>") -> Mission:
    """Validate a mission file already read as TOML (``tomllib``'s dict), e.g. one with
    some values set by a sweep; ``source`` names it in errors."""
    with reported_as(MissionError, source):
        return _mission(Table(data), source)



def _mission(top: Table, source: str) -> Mission:
    name = top.string("name")
    if not name.strip():
        raise Invalid(top.field("name"), "must not be empty")
    description = top.string("description", "")
    cls = top.read("protocol", NO_DEFAULT, _protocol_class, source=source)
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
    spec = check_string(value, field)
    folder = os.path.dirname(source) if source and not source.startswith("<") else None
    try:
        return protocols.load(spec, folder or ".")
    except protocols.ProtocolError as error:
        raise Invalid(field, one_line(str(error))) from None


def _protocol(top: Table, cls: type[Protocol], agents: tuple[AgentSpec, ...]) -> Protocol:
    """The protocol with its parameters read from its table, checked against ``agents``."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    parameters = cls.parameters()
    values: dict[str, Any] = {}  # Any: each parameter's value, of its own type
    if cls.table is not None:
        needed = any(fields[n].default is REQUIRED for n in parameters)
        if not top.has(cls.table) and needed:
            raise Invalid(cls.table, f"missing (protocol {cls.name} needs [{cls.table}])")
        t = top.table(cls.table, required=False) or Table({}, cls.table)
        for n, par in parameters.items():
            default = fields[n].default
            values[n] = t.read(n, NO_DEFAULT if default is REQUIRED else default, _parameter, par=par,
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
        raise Invalid(field, error.problem) from None
    return protocol


def _parameter(
    value: object, field: str, par: Parameter, agents: int
) -> float | int | tuple[int, ...] | tuple[tuple[float, ...], ...] | None:
    """A protocol parameter's value, as its :class:`~mission.protocols.parts.Parameter` says."""
    if par.kind == "number":
        if par.auto:
            return check_number_or_auto(value, field, bound=par.bound)
        return check_number(value, field, par.bound)
    if par.kind == "integer":
        return check_integer(value, field, par.bound)
    items = check_array(value, field)
    if par.kind == "integers":
        if not items:
            raise Invalid(field, "must not be empty")
        return tuple(check_integer(v, f, par.bound) for f, v in items)
    if len(items) != agents:
        raise Invalid(field, f"expected {agents} entries, one per agent in [[agents]] order, got {len(items)}")
    rows = []
    for row_field, row in items:
        numbers = check_array(row, row_field)
        if len(numbers) != par.shape:
            raise Invalid(row_field, f"expected {par.shape} numbers, got {describe(row)}")
        rows.append(tuple(check_number(v, f, par.bound) for f, v in numbers))
    return tuple(rows)


def _network(t: Table) -> NetworkSpec:
    spec = NetworkSpec(loss_probability=t.number("loss_probability", 0.0))
    t.done()
    return spec


def _agents(tables: list[Table], cls: type[Protocol]) -> tuple[AgentSpec, ...]:
    """The agents; only an asynchronous protocol's may start their clocks at their own times."""
    agents: list[AgentSpec] = []
    first_with_id: dict[int, str] = {}
    for t in tables:
        agent_id = t.integer("id")
        if agent_id in first_with_id:
            raise Invalid(
                t.field("id"), f"duplicate id {agent_id} (also {first_with_id[agent_id]})"
            )
        first_with_id[agent_id] = t.path
        kind = Kind(t.string("kind", choices=KINDS))
        x = t.number("x")
        y = t.number("y")
        heading_rad = math.radians(t.number("heading_deg", 0.0))
        start_s = t.number("start_s", 0.0)
        if cls.synchronous and start_s != 0:
            raise Invalid(t.field("start_s"), f"not used by protocol {cls.name}: only the vehicles of an "
                           "asynchronous protocol keep their own clocks", misplaced=True)
        payload_kg, offset = _payload(t, kind)
        t.done()
        agents.append(AgentSpec(agent_id, kind, x, y, heading_rad, start_s, payload_kg, offset))
    return tuple(agents)


def _payload(t: Table, kind: Kind) -> tuple[float, tuple[float, float, float]]:
    """An agent's ``payload_kg`` and ``payload_offset_m``: a quadrotor's only, within the
    vehicle's limits (:data:`mission.files.bounds.MISSION`, as ``concord sitl --payload-kg`` takes them)."""
    mass = t.number("payload_kg", 0.0)
    if mass and kind != Kind.QUAD:
        raise Invalid(t.field("payload_kg"), "only used by a quadrotor: a robot carries no payload", misplaced=True)
    if not t.has("payload_offset_m"):
        return mass, (0.0, 0.0, 0.0)
    if not mass:
        raise Invalid(t.field("payload_offset_m"), "only used by a payload: set payload_kg above 0", misplaced=True)
    items = t.array("payload_offset_m")
    if len(items) != 3:
        raise Invalid(t.field("payload_offset_m"), f"must be [x, y, z] in metres, got {len(items)} numbers")
    x, y, z = (check_number(value, field) for field, value in items)
    return mass, (x, y, z)


def _topology(t: Table, ids: tuple[int, ...]) -> TopologySpec:
    schedule = t.string("schedule", choices=SCHEDULES)
    switch_every = t.integer("switch_every", 1)
    graphs = tuple(_graph(g, ids) for g in t.tables("graphs", at_least=1))
    if schedule == "fixed" and len(graphs) != 1:
        raise Invalid(
            t.field("graphs"), f"schedule fixed takes exactly 1 graph, got {len(graphs)}"
        )
    transition = None
    initial = 0
    if schedule == "markov":
        transition = t.read("transition", NO_DEFAULT, _transition, n=len(graphs))
        initial = t.integer("initial", 0, ge=0, le=len(graphs) - 1)
    else:
        t.reject("transition", "only used by schedule markov")
        t.reject("initial", "only used by schedule markov")
    t.done()
    return TopologySpec(schedule, switch_every, graphs, transition, initial)


def _transition(value: object, field: str, n: int) -> tuple[tuple[float, ...], ...]:
    """An n×n row-stochastic matrix."""
    rows = check_array(value, field)
    if len(rows) != n:
        raise Invalid(field, f"expected {n} rows (one per graph), got {len(rows)}")
    matrix = []
    for row_field, row in rows:
        entries = check_array(row, row_field)
        if len(entries) != n:
            raise Invalid(row_field, f"expected {n} entries (one per graph), got {len(entries)}")
        probabilities = tuple(check_number(p, p_field) for p_field, p in entries)
        if abs(sum(probabilities) - 1.0) > TOLERANCE:
            raise Invalid(row_field, f"must sum to 1, sums to {sum(probabilities)!r}")
        matrix.append(probabilities)
    return tuple(matrix)


def _graph(t: Table, ids: tuple[int, ...]) -> Graph:
    undirected = t.boolean("undirected", False)
    edges = []
    first_edge: dict[tuple[int, int], str] = {}  # (from, to) -> the edge that gave it
    for field, edge in t.array("edges"):
        j, i, weight = _edge(edge, field, ids)
        for pair in [(j, i), (i, j)] if undirected else [(j, i)]:
            if pair in first_edge:
                via = " with undirected = true" if undirected else ""
                raise Invalid(
                    field, f"edge {pair[0]} -> {pair[1]} given twice{via} (also {first_edge[pair]})"
                )
            first_edge[pair] = field
        edges.append((j, i, weight))
    t.done()
    return Graph.from_edges(ids, edges, undirected)


def _edge(value: object, field: str, ids: tuple[int, ...]) -> tuple[int, int, float]:
    """``[from j, to i]`` or ``[from j, to i, weight a_ij]`` between known agents."""
    if not isinstance(value, list) or len(value) not in (2, 3):
        raise Invalid(field, f"expected [from, to] or [from, to, weight], got {describe(value)}")
    j = check_integer(value[0], f"{field}[0]")
    i = check_integer(value[1], f"{field}[1]")
    weight_bound = B.MISSION["topology.graphs[].edges[].weight"]
    weight = check_number(value[2], f"{field}[2]", weight_bound) if len(value) == 3 else 1.0
    for agent in (j, i):
        if agent not in ids:
            raise Invalid(field, f"agent {shorten(str(agent))} is not in [[agents]]")
    if i == j:
        raise Invalid(field, f"self-loop {j} -> {i}")
    return j, i, weight
