"""The consensus messages, typed: what the ground station and a vehicle say to each other.

One owner for both ends (the coordinator of :mod:`gcs.coordinator`, the vehicle's
:mod:`sitl.consensus`), as :mod:`mission.dialect.world` is for the world's messages:
each message has a frozen dataclass with :meth:`message` (the MAVLink message to send)
and :func:`decode` turns a received one into its dataclass after checking every field
on its own, so that a bad field is refused with the problem a vehicle counts it under
(:class:`ConsensusMessageError`). What depends on the receiver — is it for this
system, this mission, this protocol, this state — is the receiver's to check.

Every protocol speaks the same two messages: CONCORD_SETUP (:class:`MissionSetup`; with
protocol 0 the end of a mission, :class:`MissionEnd`) and CONCORD_STATE_VECTOR
(:class:`StateVector`), whose ``part`` says what its values are. A protocol is named on
the wire by :func:`mission.protocols.protocol_id`; times are whole milliseconds of
mission time, NaN marks a value a broadcast does not carry, positions are the arena
frame's (ENU, metres). The flow is spelt out in :mod:`sitl.consensus`.
"""

from __future__ import annotations

import math
import numbers
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from mission.dialect import by_name
from mission.dialect import concord as M
from mission.wire.networks import MAX_AGENT_ID

AUTOPILOT_COMPONENT = M.MAV_COMP_ID_AUTOPILOT1  #: the component a setup, a round or a delivery is for
MISSION_END = 0  #: CONCORD_SETUP.protocol of the end of a mission
MAX_VALUES = 32  #: values a CONCORD_SETUP or CONCORD_STATE_VECTOR carries at most
MAX_VALUE = 1e12  #: larger magnitudes are refused (no protocol's state or parameter comes near)
MAX_PERIOD_S = 3600.0  #: longest t_0^i or t_{k+1} − t_k, s
MAX_ROTATE_SPEED_MPS = 0.5  #: the Qbot's wheel limit (Section 2.3)
MAX_SAFETY_HEIGHT_M = 10.0
ONE_BYTE = 255  #: a count above this goes in the message's 16-bit extension field
STATES = {M.CONCORD_STATE_IDLE: "IDLE", M.CONCORD_STATE_READY: "READY", M.CONCORD_STATE_RUNNING: "RUNNING",
          M.CONCORD_STATE_PAUSED: "PAUSED", M.CONCORD_STATE_DONE: "DONE", M.CONCORD_STATE_ABORTED: "ABORTED"}


class ConsensusMessageError(ValueError):
    """A consensus message whose fields cannot be used: ``problem`` is what a vehicle
    counts it as (``bad_setup``, ``unknown_protocol``, ``bad_field``, ``bad_weight``);
    the text says which field and why."""

    def __init__(self, problem: str, text: str) -> None:
        super().__init__(text)
        self.problem = problem


# Each field is checked as the codec decoded it (Any): of the dialect's type from a frame, of any type
# in a message built by hand (numpy's, a float: taken as operator.index and float() take them)
def _int(name: str, value: Any, low: int, high: int, problem: str = "bad_field") -> int:
    """An integer field (numpy's, or a float with an integer value, too) within [low, high]."""
    number = None
    if not isinstance(value, bool):
        try:
            number = operator.index(value)
        except TypeError:
            if isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
                # typeshed's numbers.Real.__trunc__ returns a protocol, not int, so int() is refused
                number = int(value)  # type: ignore[call-overload]
    if number is None or not low <= number <= high:
        raise ConsensusMessageError(problem, f"{name} = {value!r} is not a whole number in {low}..{high}")
    return number


def _real(name: str, value: Any, problem: str = "bad_field", *, nan: bool = False,  # Any: as _int's
          positive: bool = False, low: float = -math.inf, high: float = math.inf) -> float:
    """A float field: finite and within [low, high] (> 0 if ``positive``), or NaN if ``nan``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = None
    if number is not None and math.isnan(number) and nan:
        return number
    if number is None or not (math.isfinite(number) and low <= number <= high and (number > 0 or not positive)):
        raise ConsensusMessageError(problem, f"{name} = {value!r} is not a usable number")
    return number


def _values(msg: M.MAVLink_concord_setup_message | M.MAVLink_concord_state_vector_message, problem: str,
            nan: bool = False) -> tuple[float, ...]:
    """The used values of a message with ``length`` and ``values``: finite and within
    :data:`MAX_VALUE` (or NaN, with ``nan``)."""
    length = _int("length", msg.length, 0, MAX_VALUES, problem)
    try:
        raw = list(msg.values)[:length]
    except TypeError:
        raise ConsensusMessageError(problem, f"values = {msg.values!r} is not an array") from None
    if len(raw) < length:
        raise ConsensusMessageError(problem, f"length = {length} with {len(raw)} values")
    return tuple(_real(f"values[{n}]", v, problem, nan=nan, low=-MAX_VALUE, high=MAX_VALUE)
                 for n, v in enumerate(raw))


def _beyond_a_byte(count: int) -> int:
    """A 16-bit extension's value for ``count``: itself above :data:`ONE_BYTE`, else 0."""
    return count if count > ONE_BYTE else 0


def _count(name: str, value: Any, wide_name: str, wide: Any, low: int, high: int, problem: str = "bad_field") -> int:
    """A count in a byte (``name``) and, above :data:`ONE_BYTE`, in a 16-bit extension
    (``wide_name``, 0 when unused); the two must agree."""
    small = _int(name, value, 0, ONE_BYTE, problem)
    if not wide:
        return _int(name, small, low, high, problem)
    number = _int(wide_name, wide, ONE_BYTE + 1, high, problem)
    if small != ONE_BYTE:
        raise ConsensusMessageError(problem, f"{wide_name} = {number} with {name} = {small} (not {ONE_BYTE})")
    return number


def _padded(values: tuple[float, ...]) -> list[float]:
    if len(values) > MAX_VALUES:
        raise ValueError(f"{len(values)} values: a message carries at most {MAX_VALUES}")
    return [float(v) for v in values] + [0.0] * (MAX_VALUES - len(values))


@dataclass(frozen=True)
class MissionSetup:
    """A vehicle's part of a mission: CONCORD_SETUP with a protocol.

    ``target`` is the receiver's system id (on its network, :mod:`mission.wire.networks`)
    and ``agent`` its agent id in the mission (0: its system id); ``agent_count`` how many
    agents the mission has (above 255 on the wire in the ``agents`` extension);
    ``protocol`` is :func:`mission.protocols.protocol_id` of the protocol's name;
    ``parameters`` its p_i (:meth:`mission.protocols.base.Protocol.agent_parameters`);
    ``start_offset_s`` t_0^i (asynchronous protocols; 0 otherwise); ``rotate_speed_mps``
    (v̄) is for robots, ``safety_height_m`` for quadrotors (NaN: not given)."""

    target: int
    mission_id: int
    protocol: int
    agent_count: int
    start_offset_s: float = 0.0
    rotate_speed_mps: float = math.nan
    safety_height_m: float = math.nan
    parameters: tuple[float, ...] = ()
    agent: int = 0

    def message(self) -> M.MAVLink_concord_setup_message:
        """The MAVLink message."""
        return M.MAVLink_concord_setup_message(
            target_system=self.target, target_component=AUTOPILOT_COMPONENT, mission_id=self.mission_id,
            protocol=self.protocol, agent_count=min(self.agent_count, ONE_BYTE), start_offset=self.start_offset_s,
            rotate_speed=self.rotate_speed_mps, safety_height=self.safety_height_m, length=len(self.parameters),
            values=_padded(self.parameters), agents=_beyond_a_byte(self.agent_count), agent=self.agent)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_setup_message) -> MissionSetup | MissionEnd:
        target = _int("target_system", msg.target_system, 0, 255)
        protocol = _int("protocol", msg.protocol, 0, 0xFFFFFFFF, "unknown_protocol")
        if protocol == MISSION_END:
            return MissionEnd(target, _int("mission_id", msg.mission_id, 0, 0xFFFFFFFF),
                              _int("agent_count", msg.agent_count, 0, 255) == M.CONCORD_STATE_DONE)
        bad = "bad_setup"
        return cls(
            target, _int("mission_id", msg.mission_id, 1, 0xFFFFFFFF, bad), protocol,
            _count("agent_count", msg.agent_count, "agents", msg.agents, 1, MAX_AGENT_ID, bad),
            _real("start_offset", msg.start_offset, bad, low=0.0, high=MAX_PERIOD_S),
            _real("rotate_speed", msg.rotate_speed, bad, nan=True, positive=True, high=MAX_ROTATE_SPEED_MPS),
            _real("safety_height", msg.safety_height, bad, nan=True, positive=True, high=MAX_SAFETY_HEIGHT_M),
            _values(msg, bad), _int("agent", msg.agent, 0, MAX_AGENT_ID, bad))


@dataclass(frozen=True)
class MissionEnd:
    """The end of mission ``mission_id`` (0: whichever is loaded; ``target`` 0: every
    vehicle): CONCORD_SETUP with protocol 0, ``done`` (consensus reached) or aborted."""

    target: int
    mission_id: int
    done: bool

    def message(self) -> M.MAVLink_concord_setup_message:
        """The MAVLink message."""
        final = M.CONCORD_STATE_DONE if self.done else M.CONCORD_STATE_ABORTED
        return M.MAVLink_concord_setup_message(
            target_system=self.target, target_component=AUTOPILOT_COMPONENT, mission_id=self.mission_id,
            protocol=MISSION_END, agent_count=final, start_offset=math.nan, rotate_speed=math.nan,
            safety_height=math.nan, length=0, values=[0.0] * MAX_VALUES)


ROUND, OWN, NEIGHBOUR, BROADCAST, DELIVERY = (
    M.CONCORD_VECTOR_ROUND, M.CONCORD_VECTOR_OWN, M.CONCORD_VECTOR_NEIGHBOUR, M.CONCORD_VECTOR_BROADCAST,
    M.CONCORD_VECTOR_DELIVERY)


@dataclass(frozen=True)
class StateVector:
    """Any protocol's exchange: CONCORD_STATE_VECTOR, its ``part`` saying what ``values`` are.

    A synchronous round k for a vehicle is a ROUND (the common values, ``t_ms`` = t_k,
    ``t_next_ms`` = t_{k+1}, ``count`` = |N_i(t_k)|, ``graph``), an OWN (its z_i(t_k)) and
    ``count`` NEIGHBOUR (``about`` = j, ``weight`` = a_ij, z_j(t_k)). An asynchronous
    protocol's BROADCAST goes from ``about`` to the network (``target`` 0, ``k`` its
    counter, ``t_ms`` when it sampled), and comes back as a DELIVERY to each neighbour
    (``weight`` a_ji) and to the sender (its echo, ``weight`` NaN).

    ``target`` is the receiver's system id on its network (0: the network,
    :mod:`mission.wire.networks`); ``about`` an agent id of the mission (0 for a ROUND,
    which is about no one; above 255 on the wire in the ``about_agent`` extension), and
    ``count`` above 255 in ``neighbours``."""

    target: int
    mission_id: int
    protocol: int
    part: int
    k: int
    t_ms: int
    values: tuple[float, ...]
    about: int = 0
    t_next_ms: int = 0
    count: int = 0
    graph: int = 0
    weight: float = math.nan

    @property
    def period_s(self) -> float:
        """t_{k+1} − t_k of a ROUND, s."""
        return (self.t_next_ms - self.t_ms) / 1000.0

    @property
    def carried(self) -> tuple[bool, ...]:
        """Which values a broadcast carries (not NaN)."""
        return tuple(not math.isnan(v) for v in self.values)

    def delivered(self, target: int, weight: float) -> StateVector:
        """This BROADCAST as the network delivers it to ``target`` (its sender: NaN weight)."""
        return StateVector(target, self.mission_id, self.protocol, DELIVERY, self.k, self.t_ms, self.values,
                           self.about, weight=weight)

    def message(self) -> M.MAVLink_concord_state_vector_message:
        """The MAVLink message."""
        return M.MAVLink_concord_state_vector_message(
            target_system=self.target, target_component=0 if self.target == 0 else AUTOPILOT_COMPONENT,
            mission_id=self.mission_id, protocol=self.protocol, part=self.part, k=self.k & 0xFFFFFFFF,
            t=self.t_ms & 0xFFFFFFFF, t_next=self.t_next_ms & 0xFFFFFFFF, about=min(self.about, ONE_BYTE),
            count=min(self.count, ONE_BYTE), graph=self.graph & 0xFF, weight=self.weight, length=len(self.values),
            values=_padded(self.values), about_agent=_beyond_a_byte(self.about), neighbours=_beyond_a_byte(self.count))

    @classmethod
    def check(cls, msg: M.MAVLink_concord_state_vector_message) -> StateVector:
        part = _int("part", msg.part, ROUND, DELIVERY)
        t = _int("t", msg.t, 0, 0xFFFFFFFF)
        broadcast = part in (BROADCAST, DELIVERY)
        values = _values(msg, "bad_field", nan=broadcast)
        if broadcast and not any(not math.isnan(v) for v in values):
            raise ConsensusMessageError("bad_field", "a broadcast carries no value")
        t_next = _int("t_next", msg.t_next, t + 1, t + int(MAX_PERIOD_S * 1000)) if part == ROUND else 0
        weight = math.nan
        if part == NEIGHBOUR:
            weight = _real("weight", msg.weight, "bad_weight", positive=True)
        elif part == DELIVERY:
            weight = _real("weight", msg.weight, "bad_weight", nan=True, positive=True)
        return cls(
            _int("target_system", msg.target_system, 0, 255), _int("mission_id", msg.mission_id, 0, 0xFFFFFFFF),
            _int("protocol", msg.protocol, 0, 0xFFFFFFFF), part, _int("k", msg.k, 0, 0xFFFFFFFF), t, values,
            _count("about", msg.about, "about_agent", msg.about_agent, 0 if part == ROUND else 1, MAX_AGENT_ID),
            t_next, _count("count", msg.count, "neighbours", msg.neighbours, 0, MAX_AGENT_ID),
            _int("graph", msg.graph, 0, 255), weight)


@dataclass(frozen=True)
class Status:
    """A vehicle's consensus state: CONCORD_STATUS, at 2 Hz and on every change.

    ``k`` is the last round executed (synchronous) or the check count (asynchronous);
    (``target_x``, ``target_y``) where its controller heads (NaN before any)."""

    mission_id: int
    state: int
    k: int
    target_x: float
    target_y: float
    checks: int
    broadcasts: int

    @property
    def state_name(self) -> str:
        """``"RUNNING"``, ``"DONE"``, ... (CONCORD_STATE)."""
        return STATES.get(self.state, f"STATE_{self.state}")

    @property
    def target_enu_m(self) -> tuple[float, float]:
        return (self.target_x, self.target_y)

    def message(self) -> M.MAVLink_concord_status_message:
        """The MAVLink message."""
        return M.MAVLink_concord_status_message(
            mission_id=self.mission_id, state=self.state, k=self.k & 0xFFFFFFFF, target_x=self.target_x,
            target_y=self.target_y, checks=self.checks & 0xFFFFFFFF, broadcasts=self.broadcasts & 0xFFFFFFFF)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_status_message) -> Status:
        state = _int("state", msg.state, 0, 255)
        if state not in STATES:
            raise ConsensusMessageError("bad_field", f"state = {state} is not a CONCORD_STATE")
        return cls(_int("mission_id", msg.mission_id, 0, 0xFFFFFFFF), state, _int("k", msg.k, 0, 0xFFFFFFFF),
                   _real("target_x", msg.target_x, nan=True), _real("target_y", msg.target_y, nan=True),
                   _int("checks", msg.checks, 0, 0xFFFFFFFF), _int("broadcasts", msg.broadcasts, 0, 0xFFFFFFFF))


ConsensusMessage = MissionSetup | MissionEnd | StateVector | Status
_CHECKS: dict[str, Callable[[M.MAVLink_message], ConsensusMessage]] = dict((
    by_name(M.MAVLink_concord_setup_message, MissionSetup.check),
    by_name(M.MAVLink_concord_state_vector_message, StateVector.check),
    by_name(M.MAVLink_concord_status_message, Status.check),
))  #: a consensus message's name → the check of its class, told by the name


def decode(msg: M.MAVLink_message) -> ConsensusMessage | None:
    """The dataclass of a consensus message (None for any other message); raises
    :class:`ConsensusMessageError` when a field cannot be used."""
    name = msg.get_type() if hasattr(msg, "get_type") else type(msg).__name__
    check = _CHECKS.get(name)
    if check is None:
        return None
    try:
        return check(msg)
    except AttributeError as error:
        raise ConsensusMessageError("bad_field", f"{name}: {error}") from None
