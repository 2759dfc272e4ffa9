"""The world's messages, typed: what a participant and the world say to each other.

One owner for both ends (:mod:`mission.wire.lockstep` in the world, the vehicles' and the
ground station's lockstep loops): each message of the Concord dialect's world part has a
frozen dataclass here, :meth:`message` builds the MAVLink message and :func:`decode`
turns a received one into its dataclass after checking every field, so that a bad frame
is refused with a reason (:class:`WorldMessageError`) instead of reaching the barrier.

Times travel as whole microseconds of simulated time (``uint64``), so that every end
computes boundaries in exact integer arithmetic; :func:`to_us` and :func:`to_s` convert.
Positions are the arena frame's (ENU, metres), headings radians anticlockwise from +x.
A participant is its (network, system id) (:mod:`mission.wire.networks`): a fleet of more
than 250 vehicles has several networks, and every message naming a vehicle names its
network too.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from mission.dialect import by_name
from mission.dialect import concord as M
from mission.dialect.signing import DatagramGuard, advance
from mission.vocabulary import Kind
from mission.wire.networks import MAX_NETWORKS

ROVER = M.CONCORD_ROLE_ROVER
QUAD = M.CONCORD_ROLE_QUAD
GROUND_STATION = M.CONCORD_ROLE_GROUND_STATION
ROLES = {ROVER: "rover", QUAD: "quad", GROUND_STATION: "ground station"}  #: as the world's log names them
ROLE_OF_KIND = {Kind.ROVER: ROVER, Kind.QUAD: QUAD}
WORLD_SYSTEM_ID = 255  #: the world's frames: system 255 ...
WORLD_COMPONENT_ID = M.MAV_COMP_ID_SYSTEM_CONTROL  #: ... component 250
MAX_TIME_US = 10**13  #: about 116 days of simulated time: anything later is a bad field
MAX_POSITION_M = 1e6
MAX_SPEED_MPS = 1e3
#: a vehicle's grant ``expect`` that takes whatever came in on its GCS link and starts its
#: count of the ground station's datagrams again: while no ground station takes part (a
#: client outside the lockstep, a pymavlink script), and once when one joins or returns
EVERY_DATAGRAM = 0xFFFFFFFF


class WorldMessageError(ValueError):
    """A world message whose fields cannot be used; the text says which and why."""


def to_us(t_s: float) -> int:
    """Simulated seconds as whole microseconds (rounded to the nearest)."""
    return int(round(t_s * 1e6))


def to_s(t_us: int) -> float:
    """Whole microseconds as simulated seconds."""
    return t_us / 1e6


# Each field is checked as the codec decoded it: of the dialect's type from a frame, of any
# type in a message built by hand (a wrong one is refused, as a bad value is)
def _time(name: str, value: object) -> int:
    if not isinstance(value, int) or not 0 <= value <= MAX_TIME_US:
        raise WorldMessageError(f"{name} = {value!r} is not a time in 0..{MAX_TIME_US} us")
    return value


def _sysid(name: str, value: object) -> int:
    if not isinstance(value, int) or not 1 <= value <= 255:
        raise WorldMessageError(f"{name} = {value!r} is not a system id (1..255)")
    return value


def _network(name: str, value: object) -> int:
    if not isinstance(value, int) or not 0 <= value < MAX_NETWORKS:
        raise WorldMessageError(f"{name} = {value!r} is not a network (0..{MAX_NETWORKS - 1})")
    return value


def _real(name: str, value: float, bound: float, nan: bool = False) -> float:
    number = float(value)
    if math.isnan(number) and nan:
        return number
    if not (math.isfinite(number) and abs(number) <= bound):
        raise WorldMessageError(f"{name} = {number!r} is not a finite number within ±{bound:g}")
    return number


def _count(name: str, value: object) -> int:
    if not isinstance(value, int) or not 0 <= value <= 0xFFFFFFFF:
        raise WorldMessageError(f"{name} = {value!r} is not a count")
    return value


@dataclass(frozen=True)
class Join:
    """A participant asks to take part (again): CONCORD_WORLD_JOIN."""

    sysid: int
    role: int
    time_us: int = 0
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    network: int = 0  #: of ``sysid`` (:mod:`mission.wire.networks`)

    @property
    def sender(self) -> tuple[int, int]:
        """Who joins: (network, system id)."""
        return (self.network, self.sysid)

    def message(self) -> M.MAVLink_concord_world_join_message:
        """The MAVLink message."""
        return M.MAVLink_concord_world_join_message(self.time_us, self.x, self.y, self.heading, self.sysid,
                                                    self.role, self.network)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_world_join_message) -> Join:
        if msg.role not in ROLES:
            raise WorldMessageError(f"role = {msg.role!r} is not one of {sorted(ROLES)}")
        return cls(_sysid("sysid", msg.sysid), msg.role, _time("time_us", msg.time_us),
                   _real("x", msg.x, MAX_POSITION_M), _real("y", msg.y, MAX_POSITION_M),
                   _real("heading", msg.heading, 100.0), _network("network", msg.network))


@dataclass(frozen=True)
class Reached:
    """A participant has run to ``time_us`` and waits: CONCORD_TIME_REACHED."""

    sysid: int
    time_us: int
    next_us: int = 0  #: the earliest later boundary it needs (0: none)
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    heading: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    sent: int = 0  #: datagrams sent to the world's ground station so far
    network: int = 0  #: of ``sysid``

    @property
    def sender(self) -> tuple[int, int]:
        """Who reports: (network, system id)."""
        return (self.network, self.sysid)

    def message(self) -> M.MAVLink_concord_time_reached_message:
        """The MAVLink message."""
        return M.MAVLink_concord_time_reached_message(self.time_us, self.next_us, self.x, self.y, self.z,
                                                      self.heading, self.vx, self.vy, self.sent, self.sysid,
                                                      self.network)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_time_reached_message) -> Reached:
        p, v = MAX_POSITION_M, MAX_SPEED_MPS
        return cls(_sysid("sysid", msg.sysid), _time("time_us", msg.time_us), _time("next_us", msg.next_us),
                   _real("x", msg.x, p), _real("y", msg.y, p), _real("z", msg.z, p),
                   _real("heading", msg.heading, 100.0), _real("vx", msg.vx, v), _real("vy", msg.vy, v),
                   _count("sent", msg.sent), _network("network", msg.network))


@dataclass(frozen=True)
class Grant:
    """The world lets a participant run from ``time_us`` to ``until_us``: CONCORD_TIME_GRANT.

    To a vehicle: take the first ``expect`` datagrams of the ground station (all that
    came, :data:`EVERY_DATAGRAM`, while none takes part) and, for a robot or a
    quadrotor on the floor, the position (x, y) its contacts left it at ``time_us``
    (NaN: unchanged), then run. To the ground station (``until_us`` = ``time_us``): act at ``time_us`` on the
    ``states`` CONCORD_WORLD_STATE just sent."""

    target: int
    time_us: int
    until_us: int
    x: float = math.nan
    y: float = math.nan
    real_time_factor: float = math.nan
    expect: int = 0
    states: int = 0
    target_network: int = 0  #: of ``target``

    @property
    def receiver(self) -> tuple[int, int]:
        """Whom it is for: (network, system id)."""
        return (self.target_network, self.target)

    @property
    def acting(self) -> bool:
        """A ground station's grant: act at ``time_us``."""
        return self.until_us == self.time_us

    def message(self) -> M.MAVLink_concord_time_grant_message:
        """The MAVLink message."""
        return M.MAVLink_concord_time_grant_message(self.time_us, self.until_us, self.x, self.y,
                                                    self.real_time_factor, self.expect, self.states, self.target,
                                                    self.target_network)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_time_grant_message) -> Grant:
        start, until = _time("time_us", msg.time_us), _time("until_us", msg.until_us)
        if until < start:
            raise WorldMessageError(f"until_us {until} is before time_us {start}")
        states = msg.states
        return cls(_sysid("target_system", msg.target_system), start, until,
                   _real("x", msg.x, MAX_POSITION_M, nan=True), _real("y", msg.y, MAX_POSITION_M, nan=True),
                   _real("real_time_factor", msg.real_time_factor, 1e9, nan=True), _count("expect", msg.expect),
                   states if isinstance(states, int) and 0 <= states <= 0xFFFF else _count("states", -1),
                   _network("target_network", msg.target_network))


@dataclass(frozen=True)
class WorldState:
    """One vehicle's state at a boundary, after contacts, for the ground station:
    CONCORD_WORLD_STATE."""

    target: int
    sysid: int
    role: int
    time_us: int
    x: float
    y: float
    z: float
    heading: float
    vx: float
    vy: float
    sent: int  #: datagrams it has sent to the ground station so far
    network: int = 0  #: of ``sysid``

    @property
    def receiver(self) -> tuple[int, int]:
        """Whom it is for: the ground station, which takes part on network 0."""
        return (0, self.target)

    def message(self) -> M.MAVLink_concord_world_state_message:
        """The MAVLink message."""
        return M.MAVLink_concord_world_state_message(self.time_us, self.x, self.y, self.z, self.heading, self.vx,
                                                     self.vy, self.sent, self.target, self.sysid, self.role,
                                                     self.network)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_world_state_message) -> WorldState:
        if msg.role not in ROLES:
            raise WorldMessageError(f"role = {msg.role!r} is not one of {sorted(ROLES)}")
        p, v = MAX_POSITION_M, MAX_SPEED_MPS
        return cls(_sysid("target_system", msg.target_system), _sysid("sysid", msg.sysid), msg.role,
                   _time("time_us", msg.time_us), _real("x", msg.x, p), _real("y", msg.y, p),
                   _real("z", msg.z, p), _real("heading", msg.heading, 100.0), _real("vx", msg.vx, v),
                   _real("vy", msg.vy, v), _count("sent", msg.sent), _network("network", msg.network))


@dataclass(frozen=True)
class Flow:
    """The ground station has sent ``sent`` datagrams to ``receiver`` so far: CONCORD_TIME_FLOW."""

    sysid: int
    receiver: int
    sent: int
    receiver_network: int = 0  #: of ``receiver``

    @property
    def sender(self) -> tuple[int, int]:
        """The ground station, which takes part on network 0."""
        return (0, self.sysid)

    @property
    def vehicle(self) -> tuple[int, int]:
        """The receiver: (network, system id)."""
        return (self.receiver_network, self.receiver)

    def message(self) -> M.MAVLink_concord_time_flow_message:
        """The MAVLink message."""
        return M.MAVLink_concord_time_flow_message(self.sent, self.sysid, self.receiver, self.receiver_network)

    @classmethod
    def check(cls, msg: M.MAVLink_concord_time_flow_message) -> Flow:
        return cls(_sysid("sysid", msg.sysid), _sysid("receiver", msg.receiver), _count("sent", msg.sent),
                   _network("receiver_network", msg.receiver_network))


WorldMessage = Join | Reached | Grant | WorldState | Flow
_CHECKS: dict[str, Callable[[M.MAVLink_message], WorldMessage]] = dict((
    by_name(M.MAVLink_concord_world_join_message, Join.check),
    by_name(M.MAVLink_concord_time_reached_message, Reached.check),
    by_name(M.MAVLink_concord_time_grant_message, Grant.check),
    by_name(M.MAVLink_concord_world_state_message, WorldState.check),
    by_name(M.MAVLink_concord_time_flow_message, Flow.check),
))  #: a world message's name → the check of its class, told by the name


def decode(msg: M.MAVLink_message) -> WorldMessage | None:
    """The dataclass of a world message (None for any other message); raises
    :class:`WorldMessageError` when a field cannot be used."""
    check = _CHECKS.get(msg.get_type())
    if check is None:
        return None
    try:
        return check(msg)
    except (TypeError, ValueError, AttributeError) as error:
        if isinstance(error, WorldMessageError):
            raise
        raise WorldMessageError(f"{msg.get_type()}: {error}") from None


MAX_WORLD_DATAGRAM = 16384  #: longer datagrams are refused unread (the world batches at most 8192 bytes)
MAX_SOURCES = 256  #: refusals are counted by source address for this many addresses, then as "others"
#: who may send what: the world's grants and states come from its own ids; a participant's
#: messages speak for the system that sent them
_FROM_WORLD = (Grant, WorldState)


class WorldCodec:
    """Packs and parses the world messages of one end of a world link (no socket).

    Every frame it packs is signed (MAVLink 2) with the world's ``key``, a secret of the run
    that the world and the processes it serves are given; every datagram it parses is
    checked whole before any field is read (:class:`mission.dialect.signing.DatagramGuard`:
    at most :data:`MAX_WORLD_DATAGRAM` bytes, each frame signed with the key and fresh on
    its stream, so junk, forgeries and replays cost a hash and change nothing), then each
    message is checked for its fields (:func:`decode`) and for its sender: a participant's
    JOIN, REACHED and FLOW must name the system that signed them, and grants and states
    must come from the world's own ids. What fails is counted in :attr:`refused` by reason
    and in :attr:`refused_from` by source address."""

    def __init__(self, system_id: int, component_id: int = M.MAV_COMP_ID_AUTOPILOT1, *, key: bytes,
                 unix_time: Callable[[], float] = time.time, link_id: int = 0) -> None:
        self._packer = M.MAVLink(None, system_id, component_id)
        signing = self._packer.signing
        signing.secret_key, signing.link_id, signing.sign_outgoing = bytes(key), link_id, True
        self._decoder = M.MAVLink(None, 0, 0)  #: no key: the guard has checked every signature
        self._decoder.robust_parsing = True
        self.guard = DatagramGuard(key, MAX_WORLD_DATAGRAM)
        self._unix = unix_time
        self.refused: dict[str, int] = {}  #: reason → datagrams or frames refused
        self.refused_from: dict[str, int] = {}  #: "HOST:PORT" → datagrams or frames refused from there

    def pack(self, item: WorldMessage) -> bytes:
        """One signed frame carrying ``item``."""
        advance(self._packer.signing, self._unix())
        return item.message().pack(self._packer)

    def parse(self, data: bytes, source: tuple[str, int] | None = None) -> list[WorldMessage]:
        """The world messages in one datagram from ``source``, in order; nothing unless the
        whole datagram passes the guard. Whatever is refused is counted, never raised."""
        frames = self.guard.frames(data, self._unix())
        if isinstance(frames, str):
            self.refuse(frames, source)
            return []
        out: list[WorldMessage] = []
        for frame in frames:
            try:
                msg = self._decoder.decode(bytearray(frame))
                item = decode(msg)
            except WorldMessageError as error:
                self.refuse(str(error).split(" = ")[0], source)
                continue
            except Exception:  # noqa: BLE001 - a bad CRC or payload, whatever a peer sent: never raise
                self.refuse("bad data", source)
                continue
            if item is None:
                self.refuse(msg.get_type(), source)
            elif not self._speaks_for_sender(item, frame[5], frame[6]):
                self.refuse("speaks for another sender", source)
            else:
                out.append(item)
        return out

    @staticmethod
    def _speaks_for_sender(item: WorldMessage, sysid: int, compid: int) -> bool:
        if isinstance(item, _FROM_WORLD):
            return (sysid, compid) == (WORLD_SYSTEM_ID, WORLD_COMPONENT_ID)
        return item.sysid == sysid

    def refuse(self, why: str, source: tuple[str, int] | None = None) -> None:
        """Count one refusal for reason ``why`` (and its source address, when known)."""
        self.refused[why] = self.refused.get(why, 0) + 1
        if source is not None:
            where = f"{source[0]}:{source[1]}"
            if where not in self.refused_from and len(self.refused_from) >= MAX_SOURCES:
                where = "others"
            self.refused_from[where] = self.refused_from.get(where, 0) + 1
