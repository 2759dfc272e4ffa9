"""What the fleet model keeps of a vehicle: its :class:`VehicleState` (every field in the
arena frame, unknown numbers NaN and unknown values None), and the records in it: its
texts, its consensus status, its commands' answers."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from gcs.fleet_model.series import Series
from mission.dialect import concord as mavlink
from mission.dialect.consensus import Status
from mission.vocabulary import Kind
from mission.wire.modes import Mode

M = mavlink
STATUSTEXT_LEN = 200  #: default texts kept per vehicle
SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")


@dataclass(frozen=True, slots=True)
class StatusText:
    """One STATUSTEXT (all its chunks joined): when it came (``time``: the update's ``now``;
    ``time_boot_s``: the vehicle's clock then, or None), MAV_SEVERITY (0 emergency .. 7
    debug), and the text."""

    time: float
    severity: int
    text: str
    time_boot_s: float | None = None

    @property
    def severity_name(self) -> str:
        """``"WARNING"``, ``"INFO"``, ... (``"SEVERITY_9"`` for a value MAVLink does not define)."""
        known = 0 <= self.severity < len(SEVERITY_NAMES)
        return SEVERITY_NAMES[self.severity] if known else f"SEVERITY_{self.severity}"


@dataclass(frozen=True)
class ConsensusStatus(Status):
    """A vehicle's last CONCORD_STATUS (:class:`mission.dialect.consensus.Status`: its
    consensus mission, state, last k or check count, the target its controller heads for,
    checks and broadcasts so far) and when it came (``time``)."""

    time: float = math.nan


@dataclass(frozen=True, slots=True)
class CommandAck:
    """A COMMAND_ACK: the command, MAV_RESULT, progress, and when it came."""

    command: int
    result: int
    progress: int
    time: float

    @property
    def accepted(self) -> bool:
        """MAV_RESULT_ACCEPTED."""
        return self.result == M.MAV_RESULT_ACCEPTED


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass(slots=True, eq=False)
class VehicleState:
    """What the ground station knows of one vehicle (the message each field comes from:
    docs/internals.md, "The ground station's fleet model"). Unknown numbers are NaN,
    unknown values None."""

    sysid: int
    first_update: float  #: ``now`` of its first message
    last_update: float  #: ``now`` of its last message
    kind: Kind | None = None  #: None: no HEARTBEAT yet, or another MAV_TYPE
    mav_type: int | None = None
    autopilot: int | None = None  #: MAV_AUTOPILOT (12: PX4)
    mode: Mode | None = None
    custom_mode: int = 0
    base_mode: int = 0
    armed: bool = False
    system_status: int | None = None  #: MAV_STATE
    last_heartbeat: float | None = None  #: ``now`` of its last HEARTBEAT
    battery_v: float = math.nan
    battery_pct: float = math.nan  #: remaining charge, %
    battery_a: float = math.nan  #: current drawn, A
    battery_consumed_mah: float = math.nan
    battery_temp_c: float = math.nan
    battery_cells_v: tuple[float, ...] = ()
    sensors_ok: bool | None = None  #: every present and enabled sensor healthy (SYS_STATUS)
    prearm_ok: bool | None = None  #: SYS_STATUS's pre-arm check bit, if it reports one
    load_pct: float = math.nan  #: the vehicle's CPU load, %
    comm_errors: int = 0  #: SYS_STATUS errors_comm: frames the vehicle rejected
    comm_drop_pct: float = math.nan  #: SYS_STATUS drop_rate_comm, %
    pos_enu_m: np.ndarray = field(default_factory=_nan3)  #: arena position (x, y, z), m
    vel_enu_mps: np.ndarray = field(default_factory=_nan3)  #: arena velocity, m/s
    position_time: float | None = None  #: ``now`` of the last position
    heading_rad: float = math.nan  #: anticlockwise from +x (East), in [−π, π)
    attitude: tuple[float, float, float] = (math.nan, math.nan, math.nan)  #: roll, pitch, yaw: FLU in ENU, rad
    #: what the attitude loop is asked (ATTITUDE_TARGET): roll, pitch, yaw, FLU in ENU, rad
    attitude_target: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    rates_flu_rps: np.ndarray = field(default_factory=_nan3)  #: body rates about front, left, up, rad/s
    global_position: tuple[float, float, float, float] | None = None  #: lat °, lon °, alt AMSL m, above home m
    home_enu_m: np.ndarray | None = None
    landed_state: int | None = None  #: MAV_LANDED_STATE
    mission_seq: int | None = None
    mission_total: int | None = None
    mission_state: int | None = None  #: MISSION_STATE (5: complete)
    consensus: ConsensusStatus | None = None
    pwm_us: tuple[int, ...] = ()  #: SERVO_OUTPUT_RAW servo1..servo8, µs
    wheel_mps: tuple[float, float] = (math.nan, math.nan)  #: a rover's (left, right) wheel speeds, m/s
    params: dict[str, float] = field(default_factory=dict)  #: parameter name → value (an integer's as its value)
    param_types: dict[str, int] = field(default_factory=dict)  #: parameter name → MAV_PARAM_TYPE
    params_total: int | None = None  #: param_count of the last PARAM_VALUE (None: none yet)
    statustexts: deque[StatusText] = field(default_factory=lambda: deque(maxlen=STATUSTEXT_LEN))
    acks: dict[int, CommandAck] = field(default_factory=dict)  #: command id → its last COMMAND_ACK
    time_boot_s: float | None = None  #: the vehicle's own clock (simulated time), s
    reboots: int = 0  #: times its clock went back (a restarted vehicle)
    messages: int = 0  #: messages taken in
    last_seen: dict[str, float] = field(default_factory=dict)  #: message type → ``now`` it last came
    history: Series = field(default_factory=Series)

    @property
    def failsafe(self) -> bool:
        """Its HEARTBEAT says CRITICAL or EMERGENCY (PX4: a failsafe is active)."""
        return self.system_status in (M.MAV_STATE_CRITICAL, M.MAV_STATE_EMERGENCY)

    @property
    def in_air(self) -> bool | None:
        """From EXTENDED_SYS_STATE: in the air, taking off or landing (None: not reported)."""
        if self.landed_state is None or self.landed_state == M.MAV_LANDED_STATE_UNDEFINED:
            return None
        return self.landed_state != M.MAV_LANDED_STATE_ON_GROUND

    @property
    def mode_label(self) -> str:
        """The mode's label (``"LOITER"``, ``"CONSENSUS"``, ...), or ``"?"``."""
        return self.mode.label if self.mode is not None else "?"

    def age_s(self, now: float) -> float:
        """Seconds since its last message."""
        return now - self.last_update
