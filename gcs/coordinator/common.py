"""What the coordinator's modules share: its errors, time-outs, log and run, what it
keeps about each agent, and its constants."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from gcs.coordinator.clock import MissionClock
from mission.command_line import Record
from mission.dialect import concord as mavlink
from mission.dialect import consensus as consensus_messages
from mission.dialect.consensus import Status
from mission.maths.conditions import Condition
from mission.maths.criteria import VehicleRun
from mission.vocabulary import Kind, MissionState
from mission.wire.modes import Mode

M = mavlink
#: the coordinator's log, which every part writes to: (now, level, text, sysid)
Log = Callable[..., None]
STATUS_NAMES = consensus_messages.STATES

RETRY_S = 1.0  #: seconds before a command, setup or mode change that has not taken effect is sent again
MAX_ATTEMPTS = 5  #: times a mode change is sent before giving up with a warning
TAKEOFF_TOLERANCE_M = 0.1  #: a quadrotor this close to its safety height is up
ABORT_HOVER_S = 2.0  #: mission seconds an aborted quadrotor hovers before it lands
HOME_WAIT_S = 2.0  #: mission seconds an armed quadrotor may wait for its HOME_POSITION before taking off
LOST_AFTER_S = 3.0  #: seconds without an update after which a vehicle counts as lost (both clocks: mission.clock.lost)
EPS_S = 1e-9


class Link(Protocol):
    """What the coordinator reaches the vehicles through (:class:`gcs.link.GcsLink`); a
    link may also have ``stats[sysid].lost``, its own word that a vehicle is lost."""

    def send(self, sysid: int, msg: M.MAVLink_message) -> bool:
        """Send ``msg`` to vehicle ``sysid``."""

    def command(self, sysid: int, command: int, *params: float) -> bool:
        """Send COMMAND_LONG ``command`` with ``params`` (param1...) to ``sysid``."""

    def set_mode(self, sysid: int, mode: Mode) -> bool:
        """Ask ``sysid`` for PX4 mode ``mode``."""


class VehicleTelemetry(Protocol):
    """What the coordinator reads of one vehicle's state (:class:`gcs.fleet_model.VehicleState`;
    a model may leave out what it does not know: each is read with a default)."""

    pos_enu_m: np.ndarray  #: (x, y, z), m, arena frame
    vel_enu_mps: np.ndarray  #: m/s, arena frame
    armed: bool
    mode: Mode | None
    last_update: float  #: the ``now`` of its last update


class FleetModelLike(Protocol):
    """The fleet model the coordinator samples (:class:`gcs.fleet_model.FleetModel`)."""

    @property
    def vehicles(self) -> Mapping[int, VehicleTelemetry]:
        """Each vehicle's state by system id (the coordinator only reads it)."""
        ...


class CoordinatorError(Exception):
    """An operation that cannot be carried out in the coordinator's present state."""


class ConditionsFailed(CoordinatorError):
    """The mission's convergence conditions fail and the coordinator was not told to override."""

    def __init__(self, failing: list[Condition]) -> None:
        self.failing = failing
        lines = "; ".join(f"{c.source}: {c.statement} — {c.detail}" for c in failing)
        super().__init__(f"the mission's conditions fail ({lines}); override to run it anyway")


@dataclass(frozen=True)
class Timeouts:
    """How long each stage may take before the coordinator gives up (state ``failed``), in
    the vehicles' (simulated) seconds: the vehicles do the work these bound, in their time."""

    arm_s: float = 10.0  #: from prepare() until every vehicle is armed
    takeoff_s: float = 30.0  #: from a quadrotor's arming until it is at its safety height
    ready_s: float = 10.0  #: from the setups until every vehicle says READY


@dataclass(frozen=True)
class CoordinatorEvent:
    """One line of the coordinator's log."""

    wall_s: float | None  #: when (the caller's ``now``; None if not known)
    mission_s: float | None  #: mission time, None before the start
    level: str  #: "info", "warning" or "error"
    text: str
    sysid: int | None = None  #: the vehicle it is about, if one

    def line(self) -> str:
        """The event as one line: mission time (or ``-``), level, text."""
        t = f"{self.mission_s:8.2f}" if self.mission_s is not None else "       -"
        return f"{t} {self.level:<7} {self.text}"

    def as_dict(self) -> Record:
        """A JSON-ready form."""
        return {"wall_s": self.wall_s, "t_s": self.mission_s, "level": self.level, "text": self.text,
                "sysid": self.sysid}


class RunLog:
    """The coordinator's log, oldest first: every event (:attr:`events`) and every change of
    state after idle (:attr:`states`), stamped with the caller's ``now`` and the mission
    time of ``clock``."""

    def __init__(self, clock: MissionClock) -> None:
        self.clock = clock
        self.events: list[CoordinatorEvent] = []  #: the log
        #: every change of state after idle: the caller's ``now``, mission time, state
        self.states: list[Record] = []

    def add(self, now: float | None, level: str, text: str, sysid: int | None = None) -> None:
        """One line of the log: ``level`` "info", "warning" or "error", about vehicle ``sysid`` if one."""
        tau = self.clock.time(now) if now is not None else None
        self.events.append(CoordinatorEvent(now, tau, level, text, sysid))

    def entered(self, now: float, state: MissionState) -> None:
        """The coordinator entered ``state`` at ``now``."""
        self.states.append({"wall_s": now, "t_s": self.clock.time(now), "state": state})

    @property
    def state(self) -> MissionState:
        """The state last entered (idle before any)."""
        return self.states[-1]["state"] if self.states else MissionState.IDLE


@dataclass
class CoordinatorRun(VehicleRun):
    """A coordinated run as a :class:`~mission.maths.criteria.VehicleRun`: the series the telemetry
    gives, consensus by the simulator's criterion."""

    model: str = "mavlink"


@dataclass
class Agent:
    """What the coordinator keeps about one agent of the mission (its vehicle, on the other
    side of the link)."""

    sysid: int
    kind: Kind
    index: int  #: position in the mission's agent list (every graph's order)
    status: Status | None = None  #: its last CONCORD_STATUS
    home_amsl_m: float | None = None
    last_text: str = ""  #: its last STATUSTEXT
    refusals: dict[int, str] = field(default_factory=dict)  #: command id → MAV_RESULT name of the last refusal
    lost: bool = False
    sent: dict[str, float] = field(default_factory=dict)  #: what → when it was last sent
    armed_at: float | None = None  #: when it was first seen armed in prepare
    want_mode: Mode | None = None  #: a mode change not yet seen in its HEARTBEAT
    mode_attempts: int = 0
    land_at: float | None = None  #: when to land it (abort)
    ended: int | None = None  #: the CONCORD_STATE its end-of-mission setup asks for
    need_setup: bool = False  #: rejoined without our mission: send the setup again

    def why(self, command: int | None = None) -> str:
        """What the vehicle last said: a refusal of ``command`` and its last STATUSTEXT."""
        parts = []
        if command is not None and command in self.refusals:
            parts.append(f"command {command} {self.refusals[command]}")
        if self.last_text:
            parts.append(f"last STATUSTEXT {self.last_text!r}")
        return "; ".join(parts) if parts else "no answer"

    def due(self, what: str, now: float) -> bool:
        """Whether ``what`` should be sent now (never sent, or :data:`RETRY_S` ago); marks it sent."""
        last = self.sent.get(what)
        if last is not None and now - last < RETRY_S:
            return False
        self.sent[what] = now
        return True


RESULT_NAMES = {getattr(M, n): n[len("MAV_RESULT_"):] for n in dir(M) if n.startswith("MAV_RESULT_")
                 and isinstance(getattr(M, n), int) and n != "MAV_RESULT_ENUM_END"}


def finite_xy(values: npt.ArrayLike | None) -> np.ndarray | None:
    """The first two components of ``values`` as floats, or None if absent or not finite."""
    if values is None:
        return None
    try:
        xy = np.array(values, dtype=float).reshape(-1)[:2]
    except (TypeError, ValueError):
        return None
    return xy if xy.shape == (2,) and np.isfinite(xy).all() else None
