"""The consensus protocol's messages, typed: what the ground station and a vehicle say to each other.

One owner for both ends (the coordinator of :mod:`gcs.coordinator`, the vehicle's
:mod:`sitl.consensus`), as :mod:`mission.dialect.world` is for the world's messages:
each message has a frozen dataclass with :meth:`message` (the MAVLink message to send)
and :func:`decode` turns a received one into its dataclass after checking every field
on its own, so that a bad field is refused with the problem a vehicle counts it under
(:class:`ConsensusMessageError`). What depends on the receiver — is it for this
system, this mission, this protocol, this state — is the receiver's to check.

The conventions the fields alone do not say are in :mod:`mission.dialect.protocols`:
CONCORD_MISSION_SETUP with protocol 0 is the end of a mission (:class:`MissionEnd`),
times are whole milliseconds of mission time, NaN marks a field a protocol does not use.
Positions are the arena frame's (ENU, metres).
"""

from __future__ import annotations

import math
import numbers
import operator
from dataclasses import dataclass
from typing import Any

from mission.dialect import concord as M
from mission.dialect.protocols import MISSION_END, PROTOCOL_IDS, PROTOCOL_NAMES, SYNCHRONOUS
from mission.vocabulary import Protocol

AUTOPILOT_COMPONENT = M.MAV_COMP_ID_AUTOPILOT1  #: the component a setup, a round or a forward is for
MIN_PERIOD_S = 0.01  #: shortest h or dwell a setup may carry, s
MAX_PERIOD_S = 3600.0  #: longest h, dwell, t_0^i or t_{k+1} − t_k, s
MAX_ROTATE_SPEED_MPS = 0.5  #: the Qbot's wheel limit (Section 2.3)
MAX_SAFETY_HEIGHT_M = 10.0
STATES = {M.CONCORD_STATE_IDLE: "IDLE", M.CONCORD_STATE_READY: "READY", M.CONCORD_STATE_RUNNING: "RUNNING",
          M.CONCORD_STATE_PAUSED: "PAUSED", M.CONCORD_STATE_DONE: "DONE", M.CONCORD_STATE_ABORTED: "ABORTED"}


class ConsensusMessageError(ValueError):
    """A consensus message whose fields cannot be used: ``problem`` is what a vehicle
    counts it as (``bad_setup``, ``unknown_protocol``, ``bad_field``, ``bad_weight``);
    the text says which field and why."""

    def __init__(self, problem: str, text: str) -> None:
        super().__init__(text)
        self.problem = problem


def _int(name: str, value: Any, low: int, high: int, problem: str = "bad_field") -> int:
    """An integer field (numpy's, or a float with an integer value, too) within [low, high]."""
    number = None
    if not isinstance(value, bool):
        try:
            number = operator.index(value)
        except TypeError:
            if isinstance(value, numbers.Real) and math.isfinite(value) and float(value).is_integer():
                number = int(value)
    if number is None or not low <= number <= high:
        raise ConsensusMessageError(problem, f"{name} = {value!r} is not a whole number in {low}..{high}")
    return number


def _real(name: str, value: Any, problem: str = "bad_field", *, nan: bool = False, positive: bool = False,
          low: float = -math.inf, high: float = math.inf) -> float:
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


def _ms(seconds: float) -> int:
    return int(round(seconds * 1000.0))


@dataclass(frozen=True)
class MissionSetup:
    """A vehicle's part of a mission: CONCORD_MISSION_SETUP with a protocol.

    ``h_s`` is h (sampled, event-triggered) or the dwell time (Ch. 5, 6); ``sigma`` and
    ``start_offset_s`` (t_0^i) are the event-triggered protocol's (NaN and 0 otherwise);
    ``rotate_speed_mps`` (v̄) is for robots, ``safety_height_m`` for quadrotors (NaN:
    not given)."""

    target: int
    mission_id: int
    protocol: str  #: the mission file's name of the protocol
    agent_count: int
    h_s: float
    sigma: float = math.nan
    start_offset_s: float = 0.0
    rotate_speed_mps: float = math.nan
    safety_height_m: float = math.nan

    @property
    def synchronous(self) -> bool:
        """Whether the ground station owns the sampling clock (Ch. 3, 5, 6)."""
        return self.protocol in SYNCHRONOUS

    def message(self) -> Any:
        """The MAVLink message."""
        return M.MAVLink_concord_mission_setup_message(
            target_system=self.target, target_component=AUTOPILOT_COMPONENT, mission_id=self.mission_id,
            protocol=PROTOCOL_IDS[self.protocol], agent_count=self.agent_count, h=self.h_s, sigma=self.sigma,
            start_offset=self.start_offset_s, rotate_speed=self.rotate_speed_mps,
            safety_height=self.safety_height_m)

    @classmethod
    def check(cls, msg: Any) -> MissionSetup | MissionEnd:
        target = _int("target_system", msg.target_system, 0, 255)
        protocol = _int("protocol", msg.protocol, 0, 255, "unknown_protocol")
        if protocol == MISSION_END:
            return MissionEnd(target, _int("mission_id", msg.mission_id, 0, 0xFFFFFFFF),
                              _int("agent_count", msg.agent_count, 0, 255) == M.CONCORD_STATE_DONE)
        name = PROTOCOL_NAMES.get(protocol)
        if name is None:
            raise ConsensusMessageError("unknown_protocol", f"protocol = {protocol} is not a CONCORD_PROTOCOL")
        bad = "bad_setup"
        event = name == Protocol.EVENT_TRIGGERED
        return cls(
            target, _int("mission_id", msg.mission_id, 1, 0xFFFFFFFF, bad), name,
            _int("agent_count", msg.agent_count, 1, 255, bad),
            _real("h", msg.h, bad, low=MIN_PERIOD_S, high=MAX_PERIOD_S),
            _real("sigma", msg.sigma, bad, positive=True) if event else math.nan,
            _real("start_offset", msg.start_offset, bad, low=0.0, high=MAX_PERIOD_S) if event else 0.0,
            _real("rotate_speed", msg.rotate_speed, bad, nan=True, positive=True, high=MAX_ROTATE_SPEED_MPS),
            _real("safety_height", msg.safety_height, bad, nan=True, positive=True, high=MAX_SAFETY_HEIGHT_M))


@dataclass(frozen=True)
class MissionEnd:
    """The end of mission ``mission_id`` (0: whichever is loaded; ``target`` 0: every
    vehicle): CONCORD_MISSION_SETUP with protocol 0, ``done`` (consensus reached) or aborted."""

    target: int
    mission_id: int
    done: bool

    def message(self) -> Any:
        """The MAVLink message."""
        final = M.CONCORD_STATE_DONE if self.done else M.CONCORD_STATE_ABORTED
        return M.MAVLink_concord_mission_setup_message(
            target_system=self.target, target_component=AUTOPILOT_COMPONENT, mission_id=self.mission_id,
            protocol=MISSION_END, agent_count=final, h=math.nan, sigma=math.nan, start_offset=math.nan,
            rotate_speed=math.nan, safety_height=math.nan)


@dataclass(frozen=True)
class SampleRound:
    """Round k for one vehicle: CONCORD_SAMPLE_ROUND. Its own sampled state x_i(t_k)
    (and v_i(t_k), second order), t_k and t_{k+1} in ms, the common gains (NaN where
    the protocol has none) and how many CONCORD_NEIGHBOUR_STATE follow."""

    target: int
    mission_id: int
    k: int
    t_k_ms: int
    t_next_ms: int
    beta: float
    alpha: float
    neighbour_count: int
    graph: int
    x: float
    y: float
    vx: float = math.nan
    vy: float = math.nan

    @property
    def period_s(self) -> float:
        """t_{k+1} − t_k, s."""
        return (self.t_next_ms - self.t_k_ms) / 1000.0

    def message(self) -> Any:
        """The MAVLink message."""
        return M.MAVLink_concord_sample_round_message(
            target_system=self.target, target_component=AUTOPILOT_COMPONENT, mission_id=self.mission_id, k=self.k,
            t_k=self.t_k_ms, t_next=self.t_next_ms, beta=self.beta, alpha=self.alpha,
            neighbour_count=self.neighbour_count, graph=self.graph, x=self.x, y=self.y, vx=self.vx, vy=self.vy)

    @classmethod
    def check(cls, msg: Any) -> SampleRound:
        t_k = _int("t_k", msg.t_k, 0, 0xFFFFFFFF)
        t_next = _int("t_next", msg.t_next, t_k + 1, t_k + _ms(MAX_PERIOD_S))
        return cls(
            _int("target_system", msg.target_system, 0, 255), _int("mission_id", msg.mission_id, 0, 0xFFFFFFFF),
            _int("k", msg.k, 0, 0xFFFFFFFF), t_k, t_next, _real("beta", msg.beta, nan=True),
            _real("alpha", msg.alpha, nan=True), _int("neighbour_count", msg.neighbour_count, 0, 255),
            _int("graph", msg.graph, 0, 255), _real("x", msg.x), _real("y", msg.y), _real("vx", msg.vx, nan=True),
            _real("vy", msg.vy, nan=True))


@dataclass(frozen=True)
class NeighbourState:
    """x_j(t_k) (and v_j(t_k), second order) of neighbour j ∈ N_i(t_k) with a_ij(t_k) > 0:
    CONCORD_NEIGHBOUR_STATE."""

    target: int
    mission_id: int
    k: int
    neighbour: int
    weight: float
    x: float
    y: float
    vx: float = math.nan
    vy: float = math.nan

    def message(self) -> Any:
        """The MAVLink message."""
        return M.MAVLink_concord_neighbour_state_message(
            target_system=self.target, target_component=AUTOPILOT_COMPONENT, mission_id=self.mission_id, k=self.k,
            neighbour=self.neighbour, weight=self.weight, x=self.x, y=self.y, vx=self.vx, vy=self.vy)

    @classmethod
    def check(cls, msg: Any) -> NeighbourState:
        return cls(
            _int("target_system", msg.target_system, 0, 255), _int("mission_id", msg.mission_id, 0, 0xFFFFFFFF),
            _int("k", msg.k, 0, 0xFFFFFFFF), _int("neighbour", msg.neighbour, 1, 255),
            _real("weight", msg.weight, "bad_weight", positive=True), _real("x", msg.x), _real("y", msg.y),
            _real("vx", msg.vx, nan=True), _real("vy", msg.vy, nan=True))


@dataclass(frozen=True)
class Broadcast:
    """An event-triggered sample: CONCORD_BROADCAST. From its sender to the network
    (``target`` 0, ``weight`` NaN), then from the network to each neighbour (``weight``
    a_ji) and back to the sender (its echo). Only the axes it carries have values."""

    target: int
    mission_id: int
    sender: int
    seq: int
    t_sample_ms: int
    x_fired: bool
    y_fired: bool
    x: float
    y: float
    weight: float = math.nan

    @property
    def axes(self) -> int:
        """The CONCORD_AXES bits."""
        return (M.CONCORD_AXIS_X if self.x_fired else 0) | (M.CONCORD_AXIS_Y if self.y_fired else 0)

    def forwarded(self, target: int, weight: float) -> Broadcast:
        """This broadcast as the network delivers it to ``target`` (its echo: NaN weight)."""
        return Broadcast(target, self.mission_id, self.sender, self.seq, self.t_sample_ms, self.x_fired,
                         self.y_fired, self.x, self.y, weight)

    def message(self) -> Any:
        """The MAVLink message."""
        return M.MAVLink_concord_broadcast_message(
            target_system=self.target, target_component=0 if self.target == 0 else AUTOPILOT_COMPONENT,
            mission_id=self.mission_id, sender=self.sender, seq=self.seq, t_sample=self.t_sample_ms,
            axes=self.axes, x=self.x, y=self.y, weight=self.weight)

    @classmethod
    def check(cls, msg: Any) -> Broadcast:
        axes = _int("axes", msg.axes, 1, M.CONCORD_AXIS_X | M.CONCORD_AXIS_Y)
        fired = (bool(axes & M.CONCORD_AXIS_X), bool(axes & M.CONCORD_AXIS_Y))
        return cls(
            _int("target_system", msg.target_system, 0, 255), _int("mission_id", msg.mission_id, 0, 0xFFFFFFFF),
            _int("sender", msg.sender, 1, 255), _int("seq", msg.seq, 0, 0xFFFF),
            _int("t_sample", msg.t_sample, 0, 0xFFFFFFFF), *fired,
            _real("x", msg.x, nan=not fired[0]), _real("y", msg.y, nan=not fired[1]),
            _real("weight", msg.weight, "bad_weight", nan=True, positive=True))


@dataclass(frozen=True)
class Status:
    """A vehicle's consensus state: CONCORD_STATUS, at 2 Hz and on every change.

    ``k`` is the last round executed (synchronous) or the check count (event-triggered);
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

    def message(self) -> Any:
        """The MAVLink message."""
        return M.MAVLink_concord_status_message(
            mission_id=self.mission_id, state=self.state, k=self.k & 0xFFFFFFFF, target_x=self.target_x,
            target_y=self.target_y, checks=self.checks & 0xFFFFFFFF, broadcasts=self.broadcasts & 0xFFFFFFFF)

    @classmethod
    def check(cls, msg: Any) -> Status:
        state = _int("state", msg.state, 0, 255)
        if state not in STATES:
            raise ConsensusMessageError("bad_field", f"state = {state} is not a CONCORD_STATE")
        return cls(_int("mission_id", msg.mission_id, 0, 0xFFFFFFFF), state, _int("k", msg.k, 0, 0xFFFFFFFF),
                   _real("target_x", msg.target_x, nan=True), _real("target_y", msg.target_y, nan=True),
                   _int("checks", msg.checks, 0, 0xFFFFFFFF), _int("broadcasts", msg.broadcasts, 0, 0xFFFFFFFF))


_TYPES = {
    "CONCORD_MISSION_SETUP": MissionSetup, "CONCORD_SAMPLE_ROUND": SampleRound,
    "CONCORD_NEIGHBOUR_STATE": NeighbourState, "CONCORD_BROADCAST": Broadcast, "CONCORD_STATUS": Status,
}
ConsensusMessage = MissionSetup | MissionEnd | SampleRound | NeighbourState | Broadcast | Status


def decode(msg: Any) -> ConsensusMessage | None:
    """The dataclass of a consensus message (None for any other message); raises
    :class:`ConsensusMessageError` when a field cannot be used."""
    name = msg.get_type() if hasattr(msg, "get_type") else type(msg).__name__
    kind = _TYPES.get(name)
    if kind is None:
        return None
    try:
        return kind.check(msg)
    except AttributeError as error:
        raise ConsensusMessageError("bad_field", f"{name}: {error}") from None
