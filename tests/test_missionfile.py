"""Tests of mission/files/missionfile.py: loading and validating TOML mission files."""

from __future__ import annotations

import copy
import functools
import math
import pickle
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission.files import bounds as B
from mission.files.missionfile import (
    KINDS,
    AgentSpec,
    Mission,
    MissionError,
    NetworkSpec,
    load_mission,
    mission_from_data,
    parse_mission,
)
from mission.maths.graphs import Graph
from mission.maths.schedules import SCHEDULES, TopologySchedule
from mission.protocols import BUILT_IN
from mission.protocols.event_triggered import EventTriggered
from mission.protocols.heterogeneous import IsmcAveraging, LqrAveraging
from mission.protocols.sampled import FirstOrder, SecondOrder

PROTOCOLS = tuple(BUILT_IN)
EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"

# --- one valid file per protocol --------------------------------------------

EVENT_TRIGGERED = """
name = "ch4-event-triggered-rendezvous"
description = "four rovers meet"
protocol = "event-triggered"
duration_s = 600.0
seed = 1
tolerance_m = 0.05

[[agents]]
id = 4
kind = "rover"
x = -1
y = 1.2
heading_deg = 90.0
start_s = 0.5

[[agents]]
id = 2
kind = "rover"
x = 1.0
y = -1.0
start_s = 3.9

[[agents]]
id = 7
kind = "quad"
x = 0.0
y = 0.0

[event]
h_s = 4.0
sigma = 2.4
max_delay_s = 0.6
min_delay_s = 0.1

[network]
loss_probability = 0.25

[topology]
schedule = "fixed"

[[topology.graphs]]
undirected = true
edges = [[4, 2, 0.025], [2, 7]]
"""

SAMPLED_FIRST_ORDER = """
name = "ch3-first-order"
protocol = "sampled-first-order"
duration_s = 120
tolerance_m = 0.01

[[agents]]
id = 1
kind = "rover"
x = 0
y = 0

[[agents]]
id = 2
kind = "rover"
x = 1
y = 0

[sampling]
h_s = 0.5
multiples = [2, 3, 4]
beta = "auto"

[topology]
schedule = "cycle"
switch_every = 3

[[topology.graphs]]
edges = [[1, 2]]

[[topology.graphs]]
edges = [[2, 1, 0.5]]
"""

SAMPLED_SECOND_ORDER = """
name = "ch3-second-order"
protocol = "sampled-second-order"
duration_s = 60.0
seed = 9
tolerance_m = 0.02

[[agents]]
id = 10
kind = "quad"
x = 0.5
y = 0.5

[[agents]]
id = 20
kind = "quad"
x = -0.5
y = 0.5

[sampling]
h_s = 0.1
multiples = [1]
beta = 0.8
alpha = 2

[topology]
schedule = "random"

[[topology.graphs]]
edges = [[10, 20], [20, 10]]

[[topology.graphs]]
edges = []
"""

HETEROGENEOUS_LQR = """
name = "ch5-lqr"
protocol = "heterogeneous-lqr"
duration_s = 300.0
tolerance_m = 0.05

[[agents]]
id = 1
kind = "rover"
x = 0.0
y = 0.0

[[agents]]
id = 2
kind = "quad"
x = 2.0
y = 0.0

[dwell]
period_s = 5.0
rotate_speed_mps = 0.5

[topology]
schedule = "fixed"

[[topology.graphs]]
undirected = true
edges = [[1, 2]]
"""

HETEROGENEOUS_ISMC = """
name = "ch6-ismc"
protocol = "heterogeneous-ismc"
duration_s = 300.0
seed = 5
tolerance_m = 0.05

[[agents]]
id = 1
kind = "rover"
x = 0.0
y = 0.0

[[agents]]
id = 2
kind = "rover"
x = 2.0
y = 0.0

[dwell]
period_s = 2.5

[topology]
schedule = "markov"
transition = [[0.0, 1.0], [0.3, 0.7]]
initial = 1

[[topology.graphs]]
edges = [[1, 2]]

[[topology.graphs]]
edges = [[2, 1]]
"""

VALID = {
    "event-triggered": EVENT_TRIGGERED,
    "sampled-first-order": SAMPLED_FIRST_ORDER,
    "sampled-second-order": SAMPLED_SECOND_ORDER,
    "heterogeneous-lqr": HETEROGENEOUS_LQR,
    "heterogeneous-ismc": HETEROGENEOUS_ISMC,
}


@pytest.mark.parametrize("protocol", PROTOCOLS)
def test_every_protocol_has_a_valid_file(protocol):
    mission = parse_mission(VALID[protocol], source=f"{protocol}.toml")
    assert mission.protocol.name == protocol and str(mission.protocol) == protocol
    assert mission.source == f"{protocol}.toml"
    assert isinstance(mission.schedule(), TopologySchedule)
    assert all(g.ids == mission.ids for g in mission.topology.graphs)
    assert all(agent.kind in KINDS for agent in mission.agents)
    assert mission.topology.schedule in SCHEDULES


def test_event_triggered_values():
    m = parse_mission(EVENT_TRIGGERED)
    assert m.name == "ch4-event-triggered-rendezvous"
    assert m.description == "four rovers meet"
    assert (m.duration_s, m.seed, m.tolerance_m) == (600.0, 1, 0.05)
    assert m.source == "<string>"
    assert m.ids == (4, 2, 7)
    assert m.agents[0] == AgentSpec(
        id=4, kind="rover", x=-1.0, y=1.2, heading_rad=math.pi / 2, start_s=0.5
    )
    assert isinstance(m.agents[0].x, float)
    assert m.agent(7) == AgentSpec(id=7, kind="quad", x=0.0, y=0.0)
    assert m.agent(2).start_s == 3.9
    with pytest.raises(KeyError):
        m.agent(3)
    assert m.protocol == EventTriggered(h_s=4.0, sigma=2.4, max_delay_s=0.6, min_delay_s=0.1)
    assert m.network == NetworkSpec(loss_probability=0.25)
    (graph,) = m.topology.graphs
    # undirected doubles the edges; a missing weight is 1
    assert sorted(graph.edges()) == [(2, 4, 0.025), (2, 7, 1.0), (4, 2, 0.025), (7, 2, 1.0)]
    schedule = m.schedule()
    assert schedule.kind == "fixed"
    assert schedule.graph(0) == graph and schedule.graph(100) == graph


def test_sampled_first_order_values():
    m = parse_mission(SAMPLED_FIRST_ORDER)
    assert m.seed == 0 and m.description == ""
    assert m.duration_s == 120.0 and isinstance(m.duration_s, float)
    assert m.protocol == FirstOrder(h_s=0.5, multiples=(2, 3, 4), beta=None)
    assert m.network == NetworkSpec()
    assert m.topology.switch_every == 3
    a, b = m.topology.graphs
    assert a == Graph.from_edges((1, 2), [(1, 2)])
    assert b.edges() == [(2, 1, 0.5)]
    schedule = m.schedule()
    assert [schedule.index(k) for k in range(7)] == [0, 0, 0, 1, 1, 1, 0]
    assert schedule.graph(4) == b


def test_sampled_second_order_values():
    m = parse_mission(SAMPLED_SECOND_ORDER)
    assert m.ids == (10, 20)
    assert m.protocol == SecondOrder(h_s=0.1, multiples=(1,), beta=0.8, alpha=2.0)
    assert m.topology.graphs[1].edges() == []
    schedule = m.schedule()
    assert schedule.kind == "random" and schedule.seed == 9
    # the schedule is deterministic for the mission seed
    again = m.schedule()
    assert [schedule.index(k) for k in range(20)] == [again.index(k) for k in range(20)]


def test_second_order_alpha_defaults_to_auto():
    text = SAMPLED_SECOND_ORDER.replace("alpha = 2\n", "")
    assert parse_mission(text).protocol.alpha is None


def test_heterogeneous_lqr_values():
    m = parse_mission(HETEROGENEOUS_LQR)
    assert m.protocol == LqrAveraging(period_s=5.0, rotate_speed_mps=0.5)
    assert m.agent(2).kind == "quad"
    assert m.topology.graphs[0].is_undirected()


def test_heterogeneous_ismc_values():
    m = parse_mission(HETEROGENEOUS_ISMC)
    assert m.protocol == IsmcAveraging(period_s=2.5)  # rotate_speed_mps left out: "auto"
    assert m.protocol.rotate_speed_mps is None and m.protocol.rotate_speed() == 0.2  # a 90° turn fits 2.5 s at 0.2
    assert m.topology.transition == ((0.0, 1.0), (0.3, 0.7))
    assert m.topology.initial == 1
    schedule = m.schedule()
    assert schedule.kind == "markov"
    np.testing.assert_array_equal(schedule.transition, [[0.0, 1.0], [0.3, 0.7]])
    assert schedule.graph(0) == m.topology.graphs[1]
    # from graph 1 the chain may stay or move to 0; from 0 it always moves to 1
    indices = [schedule.index(k) for k in range(50)]
    assert all(b == 1 for a, b in zip(indices, indices[1:]) if a == 0)


def test_mission_is_frozen():
    m = parse_mission(HETEROGENEOUS_LQR)
    assert isinstance(m, Mission)
    with pytest.raises(AttributeError):
        m.name = "other"  # type: ignore[misc]


# --- invalid files ----------------------------------------------------------


def toml_string(text: str) -> str:
    """A TOML basic string (also usable as a quoted key)."""
    out = []
    for c in text:
        if c in '"\\':
            out.append("\\" + c)
        elif ord(c) < 0x20 or c == "\x7f":
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def toml_value(value) -> str:
    """A Python value as TOML, tables written inline (naive, for tests only)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # nan, inf and -inf are spelled the same in TOML
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return "{" + ", ".join(f"{toml_string(k)} = {toml_value(v)}" for k, v in value.items()) + "}"


def toml_document(data: dict) -> str:
    return "".join(f"{toml_string(k)} = {toml_value(v)}\n" for k, v in data.items())


BASE = {
    "name": "base",
    "protocol": "event-triggered",
    "duration_s": 60.0,
    "tolerance_m": 0.05,
    "agents": [
        {"id": 1, "kind": "rover", "x": 0.0, "y": 0.0},
        {"id": 2, "kind": "rover", "x": 1.0, "y": 0.0},
        {"id": 3, "kind": "quad", "x": 0.0, "y": 1.0},
    ],
    "event": {"h_s": 4.0, "sigma": 2.4, "max_delay_s": 0.6},
    "topology": {"schedule": "fixed", "graphs": [{"edges": [[1, 2], [2, 3]]}]},
}
DELETE = object()
SAMPLED = {"protocol": "sampled-first-order", "event": DELETE, "sampling": {"h_s": 0.5, "multiples": [2]}}
SECOND_ORDER = SAMPLED | {"protocol": "sampled-second-order"}
DWELL = {"protocol": "heterogeneous-ismc", "event": DELETE, "dwell": {"period_s": 1}}
MARKOV = {
    "topology.schedule": "markov",
    "topology.graphs": [{"edges": [[1, 2]]}, {"edges": [[2, 3]]}],
    "topology.transition": [[0.5, 0.5], [0.5, 0.5]],
}
EDGES = "topology.graphs.0.edges"


def item(container, key: str):
    """``container[key]``, with ``key`` read as an index into an array."""
    return container[int(key) if isinstance(container, list) else key]


def change(data: dict, path: str, value) -> None:
    """Set the value at a dotted ``path`` such as ``"agents.0.kind"``, or remove it with DELETE."""
    *parents, last = path.split(".")
    parent = functools.reduce(item, parents, data)
    key = int(last) if isinstance(parent, list) else last
    if value is DELETE:
        del parent[key]
    else:
        parent[key] = copy.deepcopy(value)


def mutated(changes: dict) -> dict:
    """BASE with ``changes`` ({dotted path: new value or DELETE}) applied in order."""
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        change(data, path, value)
    return data


def test_base_is_valid():
    assert parse_mission(toml_document(BASE)).ids == (1, 2, 3)
    assert parse_mission(toml_document(mutated(SAMPLED))).protocol.multiples == (2,)
    assert parse_mission(toml_document(mutated(SECOND_ORDER))).protocol.alpha is None
    assert parse_mission(toml_document(mutated(DWELL))).protocol.period_s == 1.0
    assert parse_mission(toml_document(mutated(MARKOV))).topology.schedule == "markov"


def case(name: str, changes: dict, field: str, problem: str):
    return pytest.param(changes, field, problem, id=name)


INVALID = [
    # missing required fields
    case("missing-name", {"name": DELETE}, "name", "missing"),
    case("missing-kind", {"agents.1.kind": DELETE}, "agents[1].kind", "missing"),
    case("missing-topology", {"topology": DELETE}, "topology", "missing"),
    case("missing-edges", {EDGES: DELETE}, "topology.graphs[0].edges", "missing"),
    case("missing-h", {"event.h_s": DELETE}, "event.h_s", "missing"),
    case("missing-transition", {"topology.schedule": "markov", "topology.graphs": MARKOV["topology.graphs"]},
         "topology.transition", "missing"),
    case("empty-name", {"name": " "}, "name", "must not be empty"),
    # unknown fields and sections
    case("unknown-top", {"colour": "red"}, "colour", "unknown field"),
    case("unknown-section", {"lidar": {"range": 5}}, "lidar", "unknown section"),
    case("unknown-agent-field", {"agents.0.colour": "red"}, "agents[0].colour", "unknown field"),
    case("unknown-event", {"event.gain": 1}, "event.gain", "unknown field"),
    case("unknown-network", {"network": {"latency": 1}}, "network.latency", "unknown field"),
    case("unknown-topology", {"topology.period": 1}, "topology.period", "unknown field"),
    case("unknown-graph", {"topology.graphs.0.name": "g"}, "topology.graphs[0].name", "unknown field"),
    case("unknown-sampling", SAMPLED | {"sampling.gamma": 1}, "sampling.gamma", "unknown field"),
    case("unknown-dwell", DWELL | {"dwell.x": 1}, "dwell.x", "unknown field"),
    case("odd-key", {"a b\nc": 1}, '"a b\\nc"', "unknown field"),
    # wrong types
    case("string-number", {"duration_s": "ten"}, "duration_s", 'expected a number, got string "ten"'),
    case("bool-number", {"agents.0.x": True}, "agents[0].x", "expected a number, got boolean true"),
    case("bool-integer", {"agents.0.id": True}, "agents[0].id", "expected an integer, got boolean true"),
    case("float-id", {"agents.0.id": 1.0}, "agents[0].id", "expected an integer, got float 1.0"),
    case("float-seed", {"seed": 1.5}, "seed", "expected an integer"),
    case("float-multiple", SAMPLED | {"sampling.multiples": [2, 2.5]}, "sampling.multiples[1]",
         "expected an integer"),
    case("float-switch", {"topology.switch_every": 2.0}, "topology.switch_every", "expected an integer"),
    case("float-initial", MARKOV | {"topology.initial": 1.0}, "topology.initial", "expected an integer"),
    case("nan", {"duration_s": math.nan}, "duration_s", "finite"),
    case("inf", {"agents.2.y": math.inf}, "agents[2].y", "finite"),
    case("huge-int", {"tolerance_m": 10**400}, "tolerance_m", "finite"),
    case("int-string", {"name": 5}, "name", "expected a string, got integer 5"),
    case("int-boolean", {"topology.graphs.0.undirected": 1}, "topology.graphs[0].undirected",
         "expected a boolean"),
    case("beta-word", SAMPLED | {"sampling.beta": "automatic"}, "sampling.beta",
         'expected "auto" or a number'),
    case("agents-number", {"agents": 3}, "agents", "expected an array of tables"),
    case("agents-table", {"agents": {"id": 1}}, "agents", "expected an array of tables"),
    case("agents-items", {"agents": [1, 2]}, "agents[0]", "expected a table"),
    case("topology-string", {"topology": "x"}, "topology", "expected a table"),
    case("graphs-table", {"topology.graphs": {}}, "topology.graphs", "expected an array of tables"),
    case("edges-table", {EDGES: {}}, "topology.graphs[0].edges", "expected an array"),
    case("event-array", {"event": [1]}, "event", "expected a table"),
    case("transition-string", MARKOV | {"topology.transition": "uniform"}, "topology.transition",
         "expected an array"),
    case("transition-row", MARKOV | {"topology.transition": [1, 0]}, "topology.transition[0]",
         "expected an array"),
    # out of range
    case("zero-duration", {"duration_s": 0}, "duration_s", "must be within (0, 3600] s, got 0.0"),
    case("duration-1e308", {"duration_s": 1e308}, "duration_s", "must be within (0, 3600] s"),
    case("x-1e308", {"agents.0.x": 1e308}, "agents[0].x", "must be within [-1000, 1000] m"),
    case("y-far-south", {"agents.1.y": -1001}, "agents[1].y", "must be within [-1000, 1000] m, got -1001"),
    case("tolerance-huge", {"tolerance_m": 1e6}, "tolerance_m", "must be within (0, 1000] m"),
    case("event-h-huge", {"event.h_s": 1e308}, "event.h_s", "must be within [0.02, 3600] s"),
    case("delay-huge", {"event.max_delay_s": 1e9}, "event.max_delay_s", "must be within [0, 3600] s"),
    case("period-huge", DWELL | {"dwell.period_s": 1e308}, "dwell.period_s", "must be within [0.02, 3600] s"),
    case("sampling-h-huge", SAMPLED | {"sampling.h_s": 1e308}, "sampling.h_s", "must be within [0.02, 3600] s"),
    case("multiple-huge", SAMPLED | {"sampling.multiples": [1, 10**9]}, "sampling.multiples[1]",
         "must be within [1, 1000000], got 1000000000"),
    case("multiple-long", SAMPLED | {"sampling.multiples": [1, 10**6]}, "sampling.multiples[1]",
         "h_s · 1000000 = "),
    case("negative-tolerance", {"tolerance_m": -0.1}, "tolerance_m", "must be within (0, 1000] m"),
    case("negative-seed", {"seed": -1}, "seed", "must be within [0, 2⁶³ − 1]"),
    case("id-zero", {"agents.1.id": 0}, "agents[1].id", "must be within [1, 10000]"),
    case("id-10001", {"agents.1.id": 10001}, "agents[1].id", "must be within [1, 10000]"),
    case("negative-start", {"agents.0.start_s": -1}, "agents[0].start_s", "must be within [0, 3600] s"),
    case("late-start", {"agents.0.start_s": 4.0}, "agents[0].start_s", "must be < event.h_s (4.0)"),
    case("zero-h", {"event.h_s": 0}, "event.h_s", "must be within [0.02, 3600] s"),
    case("zero-sigma", {"event.sigma": 0.0}, "event.sigma", "must be within (0, 1000]"),
    case("negative-delay", {"event.max_delay_s": -0.1}, "event.max_delay_s", "must be within [0, 3600] s"),
    case("min-over-max", {"event.min_delay_s": 0.7}, "event.min_delay_s", "must be <= max_delay_s (0.6)"),
    case("loss-one", {"network": {"loss_probability": 1}}, "network.loss_probability", "must be within [0, 1)"),
    case("loss-negative", {"network": {"loss_probability": -0.5}}, "network.loss_probability",
         "must be within [0, 1), got -0.5"),
    case("rotate-fast", DWELL | {"dwell.rotate_speed_mps": 0.6}, "dwell.rotate_speed_mps",
         "must be within [0.01, 0.5] m/s"),
    case("zero-period", DWELL | {"dwell.period_s": 0}, "dwell.period_s", "must be within [0.02, 3600] s"),
    case("zero-sampling-h", SAMPLED | {"sampling.h_s": 0}, "sampling.h_s", "must be within [0.02, 3600] s"),
    case("zero-multiple", SAMPLED | {"sampling.multiples": [1, 0]}, "sampling.multiples[1]",
         "must be within [1, 1000000]"),
    case("empty-multiples", SAMPLED | {"sampling.multiples": []}, "sampling.multiples", "must not be empty"),
    case("negative-beta", SAMPLED | {"sampling.beta": -1}, "sampling.beta", "must be within (0, 1000000]"),
    case("zero-alpha", SECOND_ORDER | {"sampling.alpha": 0}, "sampling.alpha", "must be within (0, 1000000]"),
    case("switch-zero", {"topology.switch_every": 0}, "topology.switch_every", "must be within [1, 1000000]"),
    case("initial-out", MARKOV | {"topology.initial": 2}, "topology.initial", "must be <= 1"),
    case("one-agent", {"agents": BASE["agents"][:1]}, "agents", "at least 2"),
    case("no-graphs", {"topology.graphs": []}, "topology.graphs", "at least 1"),
    case("fixed-two-graphs", {"topology.graphs": [{"edges": []}, {"edges": []}]}, "topology.graphs",
         "exactly 1 graph"),
    case("transition-rows", MARKOV | {"topology.transition": [[1.0, 0.0]]}, "topology.transition",
         "expected 2 rows"),
    case("transition-columns", MARKOV | {"topology.transition": [[1.0], [1.0]]}, "topology.transition[0]",
         "expected 2 entries"),
    case("transition-sum", MARKOV | {"topology.transition": [[0.5, 0.5], [0.5, 0.4]]},
         "topology.transition[1]", "must sum to 1"),
    case("transition-negative", MARKOV | {"topology.transition": [[1.5, -0.5], [0.5, 0.5]]},
         "topology.transition[0][0]", "must be within [0, 1], got 1.5"),
    # agents and edges
    case("duplicate-id", {"agents.2.id": 1}, "agents[2].id", "duplicate id 1 (also agents[0])"),
    case("edge-unknown-agent", {EDGES: [[1, 2], [7, 1]]}, "topology.graphs[0].edges[1]",
         "agent 7 is not in [[agents]]"),
    case("self-loop", {EDGES: [[2, 2]]}, "topology.graphs[0].edges[0]", "self-loop"),
    case("duplicate-edge", {EDGES: [[1, 2], [2, 3, 0.5], [1, 2, 3.0]]}, "topology.graphs[0].edges[2]",
         "edge 1 -> 2 given twice"),
    case("duplicate-undirected", {"topology.graphs.0": {"undirected": True, "edges": [[1, 2], [2, 1]]}},
         "topology.graphs[0].edges[1]", "with undirected = true"),
    case("zero-weight", {EDGES: [[1, 2, 0]]}, "topology.graphs[0].edges[0][2]", "must be within (0, 1000]"),
    case("short-edge", {EDGES: [[1]]}, "topology.graphs[0].edges[0]",
         "expected [from, to] or [from, to, weight]"),
    case("long-edge", {EDGES: [[1, 2, 1, 1]]}, "topology.graphs[0].edges[0]", "expected [from, to]"),
    case("string-edge", {EDGES: ["1-2"]}, "topology.graphs[0].edges[0]", "expected [from, to]"),
    case("string-endpoint", {EDGES: [[1, "2"]]}, "topology.graphs[0].edges[0][1]", "expected an integer"),
    case("string-weight", {EDGES: [[1, 2, "w"]]}, "topology.graphs[0].edges[0][2]", "expected a number"),
    # sections and the protocol
    case("needs-event", {"event": DELETE}, "event", "missing (protocol event-triggered needs [event])"),
    case("needs-sampling", {"protocol": "sampled-second-order", "event": DELETE}, "sampling",
         "missing (protocol sampled-second-order needs [sampling])"),
    case("needs-dwell", {"protocol": "heterogeneous-lqr", "event": DELETE}, "dwell", "needs [dwell]"),
    case("unused-sampling", {"sampling": {"h_s": 1, "multiples": [1]}}, "sampling",
         "not used by protocol event-triggered"),
    case("unused-dwell", SAMPLED | {"dwell": {"period_s": 1}}, "dwell",
         "not used by protocol sampled-first-order"),
    case("unused-event", DWELL | {"event": BASE["event"]}, "event",
         "not used by protocol heterogeneous-ismc"),
    case("first-order-alpha", SAMPLED | {"sampling.alpha": "auto"}, "sampling.alpha",
         "only used by protocol sampled-second-order"),
    case("start-not-event", SAMPLED | {"agents.1.start_s": 0.5}, "agents[1].start_s",
         "not used by protocol sampled-first-order: only the vehicles of an asynchronous protocol"),
    case("transition-not-markov", {"topology.transition": [[1.0]]}, "topology.transition",
         "only used by schedule markov"),
    case("initial-not-markov", {"topology.initial": 0}, "topology.initial", "only used by schedule markov"),
    # values from a fixed list name the allowed ones
    case("bad-protocol", {"protocol": "gossip"}, "protocol", "no protocol 'gossip' (built in or installed: "
         + ", ".join(PROTOCOLS)),
    case("bad-kind", {"agents.0.kind": "car"}, "agents[0].kind", "must be one of rover, quad"),
    case("bad-schedule", {"topology.schedule": "often"}, "topology.schedule",
         "must be one of fixed, cycle, random, markov"),
]


@pytest.mark.parametrize(("changes", "field", "problem"), INVALID)
def test_invalid_file(changes, field, problem):
    with pytest.raises(MissionError) as caught:
        parse_mission(toml_document(mutated(changes)), source="case.toml")
    error = caught.value
    assert (error.source, error.field) == ("case.toml", field)
    assert problem in error.problem
    assert str(error) == f"case.toml: {field}: {error.problem}"
    assert "\n" not in str(error)
    assert error.misplaced == problem.startswith(("unknown", "not used by", "only used by"))


def test_a_mission_read_as_toml_is_validated_the_same():
    """mission_from_data (what a sweep's points go through) is parse_mission without the TOML."""
    data = mutated({"event.sigma": 3.0})
    assert mission_from_data(data, "point") == parse_mission(toml_document(data), "point")
    with pytest.raises(MissionError) as caught:
        mission_from_data(mutated({"event.sigma": 0}), "point")
    assert str(caught.value) == "point: event.sigma: must be within (0, 1000], got 0.0" and not caught.value.misplaced


def test_start_s_zero_is_allowed_for_any_protocol():
    mission = parse_mission(toml_document(mutated(SAMPLED | {"agents.1.start_s": 0})))
    assert mission.agents[1].start_s == 0.0


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("name = ", "syntax"),
        ("a = " + "[" * 5000 + "]" * 5000, "syntax"),
        ("a = " + "1" * 5000, "syntax"),
        ("[event]\n[event]\n", "syntax"),
        ("", "name"),
        ("name = 1979-05-27", "name"),
    ],
    ids=["incomplete", "deep-nesting", "long-integer", "table-twice", "empty", "date"],
)
def test_malformed_toml(text, field):
    with pytest.raises(MissionError) as caught:
        parse_mission(text, source="m.toml")
    assert caught.value.field == field
    assert str(caught.value).startswith(f"m.toml: {field}: ")


def test_mission_error_pickles():
    error = MissionError("m.toml", "name", "missing")
    again = pickle.loads(pickle.dumps(error))
    assert (again.source, again.field, again.problem, again.misplaced) == ("m.toml", "name", "missing", False)
    assert str(again) == "m.toml: name: missing"
    assert pickle.loads(pickle.dumps(MissionError("m.toml", "colour", "unknown field", True))).misplaced


# --- load_mission -----------------------------------------------------------


def test_load_mission(tmp_path):
    path = tmp_path / "mission.toml"
    path.write_text(HETEROGENEOUS_ISMC, encoding="utf-8")
    mission = load_mission(path)
    assert mission.source == str(path)
    assert mission.name == "ch6-ismc"
    assert load_mission(str(path)).source == str(path)


def test_load_missing_file(tmp_path):
    path = tmp_path / "missing.toml"
    with pytest.raises(MissionError) as caught:
        load_mission(path)
    assert caught.value.field == "file"
    assert str(caught.value) == f"{path}: file: cannot read: No such file or directory"


def test_load_directory(tmp_path):
    with pytest.raises(MissionError) as caught:
        load_mission(tmp_path)
    assert caught.value.field == "file"


def test_load_syntax_error(tmp_path):
    path = tmp_path / "mission.toml"
    path.write_text('name = "x"\nprotocol = "event-triggered"\nseed 1\n', encoding="utf-8")
    with pytest.raises(MissionError) as caught:
        load_mission(path)
    expected = "Expected '=' after a key in a key/value pair (at line 3, column 6)"
    assert str(caught.value) == f"{path}: syntax: {expected}"


def test_load_not_utf8(tmp_path):
    path = tmp_path / "mission.toml"
    path.write_bytes(b'name = "\xff"\n')
    with pytest.raises(MissionError) as caught:
        load_mission(path)
    assert caught.value.field == "file"
    assert "UTF-8" in caught.value.problem


# --- nothing but MissionError escapes ---------------------------------------


def parses_or_mission_error(text: str) -> None:
    try:
        assert isinstance(parse_mission(text, source="fuzz.toml"), Mission)
    except MissionError as error:
        assert str(error).startswith("fuzz.toml: ")
        assert "\n" not in str(error)


FIELD_NAMES = sorted(
    {"name", "description", "protocol", "duration_s", "seed", "tolerance_m", "agents", "id", "kind", "x", "y",
     "heading_deg", "start_s", "sampling", "h_s", "multiples", "beta", "alpha", "dwell", "period_s",
     "rotate_speed_mps", "event", "sigma", "max_delay_s", "min_delay_s", "network", "loss_probability",
     "topology", "schedule", "switch_every", "transition", "initial", "graphs", "undirected", "edges"}
)
scalars = (
    st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**63 - 1)
    | st.integers(min_value=-3, max_value=300)
    | st.floats()
    | st.text(max_size=5)
    | st.sampled_from(PROTOCOLS + KINDS + SCHEDULES + ("auto",))
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4)
    | st.dictionaries(st.sampled_from(FIELD_NAMES) | st.text(max_size=3), inner, max_size=4),
    max_leaves=12,
)
# dotted paths into BASE (and the sections other protocols use) that a mutation replaces or removes
PATHS = [
    "name", "protocol", "duration_s", "seed", "agents", "agents.0", "agents.1.id", "agents.0.x",
    "agents.2.kind", "agents.0.start_s", "event", "event.h_s", "event.max_delay_s", "sampling", "dwell",
    "network", "topology", "topology.schedule", "topology.graphs", "topology.graphs.0", EDGES, EDGES + ".0",
    "topology.graphs.0.undirected", "topology.transition", "extra",
]
FAST = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(st.text())
def test_arbitrary_text_raises_only_mission_error(text):
    parses_or_mission_error(text)


@FAST
@given(st.dictionaries(st.sampled_from(FIELD_NAMES) | st.text(max_size=3), values, max_size=8))
def test_arbitrary_tables_raise_only_mission_error(data):
    parses_or_mission_error(toml_document(data))


@FAST
@given(st.dictionaries(st.sampled_from(PATHS), values | st.just(DELETE), min_size=1, max_size=3))
def test_mutated_missions_raise_only_mission_error(changes):
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        try:
            change(data, path, value)
        except (KeyError, IndexError, TypeError, ValueError):
            pass  # an earlier change removed or replaced what the path leads through
    parses_or_mission_error(toml_document(data))


def test_a_quadrotor_may_carry_a_payload():
    """[[agents]] payload_kg and payload_offset_m (body FLU, m): Section 6.4.2's consensus run."""
    mission = load_mission(EXAMPLES / "ch6-ismc-payload.toml")
    quad = mission.agent(4)
    assert quad.payload_kg == 0.17 and quad.payload_offset_m == (0.2313, -0.2313, 0.0)
    assert all(a.payload_kg == 0.0 and a.payload_offset_m == (0.0, 0.0, 0.0) for a in mission.agents[:3])


@pytest.mark.parametrize(
    ("changes", "field", "problem"),
    [
        ({"agents.0.payload_kg": 0.1}, "agents[0].payload_kg", "only used by a quadrotor: a robot carries no payload"),
        ({"agents.3.payload_kg": 1.5}, "agents[3].payload_kg", "must be within [0, 1] kg, got 1.5"),
        ({"agents.3.payload_kg": -0.1}, "agents[3].payload_kg", "must be within [0, 1] kg, got -0.1"),
        ({"agents.3.payload_offset_m": [0.1, 0.0, 0.0]}, "agents[3].payload_offset_m",
         "only used by a payload: set payload_kg above 0"),
        ({"agents.3.payload_kg": 0.2, "agents.3.payload_offset_m": [0.1, 0.0]}, "agents[3].payload_offset_m",
         "must be [x, y, z] in metres, got 2 numbers"),
        ({"agents.3.payload_kg": 0.2, "agents.3.payload_offset_m": [0.1, 0.0, 0.9]}, "agents[3].payload_offset_m[2]",
         "must be within [-0.5, 0.5] m, got 0.9"),
    ],
)
def test_payload_fields_are_checked(changes, field, problem):
    data = tomllib.loads((EXAMPLES / "ch6-ismc.toml").read_text())
    for path, value in changes.items():
        _, index, name = path.split(".")
        data["agents"][int(index)][name] = value
    with pytest.raises(MissionError) as caught:
        mission_from_data(data, "case.toml")
    assert (caught.value.field, caught.value.problem) == (field, problem)


def test_docs_list_the_range_of_every_number_as_the_code_has_it():
    """docs/missions.md's tables are mission.files.bounds's: each field with its range."""
    from pathlib import Path

    from mission.files import bounds

    text = (Path(__file__).resolve().parents[1] / "docs" / "missions.md").read_text()
    rows = {line.split("|")[1].strip().strip("`"): line.split("|")[2].strip()
            for line in text.splitlines() if line.startswith("| `")}
    for table in (bounds.MISSION, bounds.SWEEP):
        for key, bound in table.items():
            assert rows.get(key, "").startswith(bound.text()), key


def _at(key: str, value) -> tuple[dict, str]:
    """The changes to BASE that put ``value`` at bounds key ``key``, and the field named."""
    plain = {"sampling": SAMPLED, "dwell": DWELL}.get(key.split(".")[0], {})
    if key == "sampling.alpha":
        plain = SECOND_ORDER
    special = {
        "sampling.multiples[]": ({"sampling.multiples": [value]}, "sampling.multiples[0]"),
        "network.loss_probability": ({"network": {"loss_probability": value}}, "network.loss_probability"),
        "agents[].payload_kg": ({"agents.2.payload_kg": value}, "agents[2].payload_kg"),
        "agents[].payload_offset_m[]": ({"agents.2.payload_kg": 0.2, "agents.2.payload_offset_m": [value, 0, 0]},
                                        "agents[2].payload_offset_m[0]"),
        "topology.graphs[].edges[].weight": ({EDGES: [[1, 2, value], [2, 3]]}, "topology.graphs[0].edges[0][2]"),
        "topology.transition[][]": (MARKOV | {"topology.transition": [[value, 1 - value], [0.5, 0.5]]},
                                    "topology.transition[0][0]"),
    }
    if key in special:
        changes, field = special[key]
        return plain | changes, field
    if key.startswith("agents[]"):
        name = key.split(".")[-1]
        return {f"agents.1.{name}": value}, f"agents[1].{name}"
    return plain | {key: value}, key


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(sorted(B.MISSION)), st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                                                      st.floats(-2000, 2000), st.floats(0, 1)))
def test_every_number_of_a_mission_is_within_its_range_or_refused_with_its_field(key, value):
    """Any value at any numeric field: outside its range, the mission is refused naming that
    field and the range; inside it, the range is never the reason."""
    bound = B.MISSION[key]
    if bound.integer:
        value = int(max(-1e18, min(1e18, value)))
    changes, field = _at(key, value)
    try:
        parse_mission(toml_document(mutated(changes)), source="case.toml")
    except MissionError as error:
        if bound.holds(value):
            assert "must be within" not in error.problem or error.field != field, error
        else:
            assert error.field == field and bound.text() in error.problem, (error, field)
        return
    assert bound.holds(value)
