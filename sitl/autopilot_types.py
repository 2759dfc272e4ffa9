"""The vocabulary between the autopilot and its MAVLink face: modes, commands, results,
the telemetry snapshot and the events the face turns into messages.

Modes are PX4's (DESIGN.md: clients see a PX4 autopilot), encoded as PX4 encodes them in
HEARTBEAT.custom_mode, ``(sub << 24) | (main << 16)``; CONSENSUS is ours, an AUTO sub-mode
PX4 does not use, for the vehicle's side of a consensus mission.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from mission.dialect import concord as mavlink
from sitl.battery import BatteryState


class Mode(enum.Enum):
    """A flight (or drive) mode: value = (PX4 main mode, PX4 sub mode)."""

    MANUAL = (1, 0)
    POSITION = (3, 0)
    TAKEOFF = (4, 2)
    HOLD = (4, 3)
    MISSION = (4, 4)
    RETURN = (4, 5)
    LAND = (4, 6)
    OFFBOARD = (6, 0)
    CONSENSUS = (4, 10)

    @property
    def label(self) -> str:
        """The name pymavlink's PX4 mode mapping and MAVProxy use for it."""
        return _LABELS[self]

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode as PX4 encodes it."""
        main, sub = self.value
        return (sub << 24) | (main << 16)

    @classmethod
    def from_custom(cls, main: int, sub: int) -> Mode | None:
        """The mode of a DO_SET_MODE (main, sub) pair, or None. AUTO with sub 0 is MISSION's
        default in PX4, so (4, 0) reads as MISSION."""
        if main == 4 and sub == 0:
            return cls.MISSION
        if main != 4:
            sub = 0
        for mode in cls:
            if mode.value == (main, sub):
                return mode
        return None

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> Mode | None:
        """The mode of a HEARTBEAT.custom_mode (or SET_MODE.custom_mode)."""
        return cls.from_custom((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    @classmethod
    def from_label(cls, label: str) -> Mode | None:
        """The mode with this (case-insensitive) label or enum name, or None."""
        key = label.strip().upper()
        for mode in cls:
            if key in (mode.label, mode.name):
                return mode
        return None


_LABELS = {
    Mode.MANUAL: "MANUAL",
    Mode.POSITION: "POSCTL",
    Mode.TAKEOFF: "TAKEOFF",
    Mode.HOLD: "LOITER",
    Mode.MISSION: "MISSION",
    Mode.RETURN: "RTL",
    Mode.LAND: "LAND",
    Mode.OFFBOARD: "OFFBOARD",
    Mode.CONSENSUS: "CONSENSUS",
}


@dataclass(frozen=True)
class Result:
    """The outcome of a command: a MAV_RESULT and, when not accepted, why (for STATUSTEXT)."""

    code: int
    reason: str = ""

    @property
    def accepted(self) -> bool:
        """Whether the command was accepted."""
        return self.code == mavlink.MAV_RESULT_ACCEPTED


ACCEPTED = Result(mavlink.MAV_RESULT_ACCEPTED)


def denied(reason: str) -> Result:
    """A command refused in the vehicle's present state."""
    return Result(mavlink.MAV_RESULT_DENIED, reason)


def unsupported(reason: str) -> Result:
    """A command this vehicle does not implement."""
    return Result(mavlink.MAV_RESULT_UNSUPPORTED, reason)


def failed(reason: str) -> Result:
    """A command that was valid but could not be carried out (e.g. bad parameters)."""
    return Result(mavlink.MAV_RESULT_FAILED, reason)


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT for this vehicle.

    ``params`` are param1..param7; for COMMAND_INT, params[4] and params[5] are its x and y
    exactly as received (integers, lat/lon × 1e7 in global frames) and params[6] its z.
    """

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int = 0
    is_int: bool = False


@dataclass(frozen=True)
class Telemetry:
    """What the face reports, in the arena frame (ENU, body FLU); the face converts to NED/FRD."""

    time_s: float
    pos_enu_m: np.ndarray  #: (3,) m
    vel_enu_mps: np.ndarray  #: (3,) m/s
    euler_flu_rad: np.ndarray  #: (3,) roll, pitch, yaw; yaw is the arena heading (from +x, anticlockwise)
    rates_flu_rps: np.ndarray  #: (3,) rad/s
    armed: bool
    mode: Mode
    landed_state: int  #: MAV_LANDED_STATE
    home_enu_m: np.ndarray | None
    battery: BatteryState
    servo_pwm_us: tuple[int, ...] | None  #: the quad's four motors; None for the robot
    throttle_pct: float
    mission_seq: int
    mission_total: int
    mission_state: int  #: MISSION_STATE
    sensors_ok: bool
    prearm_ok: bool
    failsafe: str | None  #: what failsafe is active, if any


@dataclass(frozen=True)
class StatusText:
    """A STATUSTEXT to send: MAV_SEVERITY and text (≤ 50 characters fit one message)."""

    severity: int
    text: str


@dataclass(frozen=True)
class ItemReached:
    """MISSION_ITEM_REACHED for ``seq``."""

    seq: int


@dataclass(frozen=True)
class MissionChanged:
    """The current mission item or the mission state changed: send MISSION_CURRENT now."""


Event = StatusText | ItemReached | MissionChanged
