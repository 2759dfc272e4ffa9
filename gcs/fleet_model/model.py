"""The model itself: :meth:`FleetModel.update` hands each message to its handler, which
sets the fields of the vehicle's state it carries (converted to the arena frame by
:mod:`mission.frames`), joins multi-chunk STATUSTEXTs and adds history rows."""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

from gcs.fleet_model.series import Series
from gcs.fleet_model.state import STATUSTEXT_LEN, CommandAck, ConsensusStatus, StatusText, VehicleState
from gcs.history_budget import FLEET_HISTORY_ROWS, HISTORY_LEN, MIN_HISTORY_LEN
from gcs.link import AUTOPILOT_COMPONENT
from mission.dialect import by_id, frame_payload
from mission.dialect import concord as mavlink
from mission.dialect.consensus import ConsensusMessageError, Status
from mission.frames import GeoOrigin, euler_frd_to_flu, frd_to_flu, ned_to_enu, quaternion_to_euler, yaw_to_heading
from mission.vocabulary import Kind
from mission.wire.actuators import pwm_us_to_wheel_speed
from mission.wire.modes import Mode
from mission.wire.param_encoding import carried_bytes, param_from_bytes

M = mavlink
KINDS = {M.MAV_TYPE_QUADROTOR: Kind.QUAD, M.MAV_TYPE_GROUND_ROVER: Kind.ROVER}  #: MAV_TYPE → kind
HISTORY_PERIOD_S = 0.1  #: default vehicle-time spacing of history rows
FLEET_TEXTS_LEN = 1000  #: texts kept fleet-wide (:attr:`FleetModel.texts`)
CHUNK_TIMEOUT_S = 2.0  #: a multi-chunk STATUSTEXT not finished after this is kept as it is
MAX_PENDING_TEXTS = 8  #: unfinished multi-chunk texts held per vehicle
REBOOT_JUMP_S = 1.0  #: time_boot going back by more than this is a reboot
STATUSTEXT_CHARS = 50
_UINT16_UNKNOWN = 65535
_MODES: dict[int, Mode | None] = {}  #: custom_mode → Mode (Mode.from_custom_mode walks the enum)
_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK


class _Pending:
    """The chunks of a multi-chunk STATUSTEXT so far."""

    __slots__ = ("time", "boot_s", "severity", "parts")

    def __init__(self, time: float, boot_s: float | None, severity: int) -> None:
        self.time, self.boot_s, self.severity = time, boot_s, severity
        self.parts: dict[int, bytes] = {}

    def text(self, complete: bool) -> str:
        out, last = [], max(self.parts)
        for seq in range(last + 1):
            out.append(self.parts.get(seq, "…".encode()))
        joined = b"".join(out).decode("utf-8", "replace")
        return joined if complete else joined + "…"


def _wheel_mps(pwm_us: int) -> float:
    """The wheel speed a rover's servo output carries, m/s (NaN for 0: unused)."""
    return float(pwm_us_to_wheel_speed(pwm_us)) if pwm_us else math.nan


def _statustext_bytes(msg: M.MAVLink_statustext_message) -> bytes:
    """The text field's raw bytes (pymavlink turns them into a str lossily)."""
    payload = frame_payload(msg)
    if payload is not None:
        return payload[1 : 1 + STATUSTEXT_CHARS].rstrip(b"\0")
    text = msg.text
    raw = text if isinstance(text, (bytes, bytearray)) else str(text).encode("utf-8")
    return bytes(raw).rstrip(b"\0")


class FleetModel:
    """Every vehicle's :class:`VehicleState`, kept up to date by :meth:`update`.

    Parameters
    ----------
    origin
        The arena origin on Earth, to place a vehicle from GLOBAL_POSITION_INT until it
        sends LOCAL_POSITION_NED (None: positions only from LOCAL_POSITION_NED).
    history_len
        Rows of history per vehicle, while the fleet's rows fit in :data:`FLEET_HISTORY_ROWS`;
        beyond that every vehicle keeps its share (at least :data:`MIN_HISTORY_LEN`), so that
        a fleet of 1000 holds 600 rows a vehicle and the station's memory stays bounded.
    history_period_s
        Least vehicle time between two history rows.
    statustext_len
        Texts kept per vehicle.
    """

    def __init__(self, *, origin: GeoOrigin | None = None, history_len: int = HISTORY_LEN,
                 history_period_s: float = HISTORY_PERIOD_S, statustext_len: int = STATUSTEXT_LEN) -> None:
        self.origin = origin
        self.history_len = int(history_len)
        self._shared = self.history_len  #: the rows each vehicle's history holds at most now
        self.history_period_s = float(history_period_s)
        self.statustext_len = int(statustext_len)
        self.vehicles: dict[int, VehicleState] = {}  #: system id → its state
        self.texts: deque[tuple[int, StatusText]] = deque(maxlen=FLEET_TEXTS_LEN)  #: (sysid, text), fleet-wide
        self.errors = 0  #: messages whose handling raised (counted, never raised)
        self._pending: dict[int, dict[int, _Pending]] = {}  #: sysid → STATUSTEXT id → chunks so far
        self._local: set[int] = set()  #: vehicles that sent LOCAL_POSITION_NED
        self._attitude: set[int] = set()  #: ... and ATTITUDE
        self._history_boot: dict[int, float] = {}  #: vehicle → boot time of its last history row
        #: message id → the handler of its class (which takes the dialect's class)
        self._handlers: dict[int, Callable[[VehicleState, M.MAVLink_message, float], None]] = dict((
            by_id(M.MAVLink_heartbeat_message, self._heartbeat),
            by_id(M.MAVLink_sys_status_message, self._sys_status),
            by_id(M.MAVLink_battery_status_message, self._battery_status),
            by_id(M.MAVLink_local_position_ned_message, self._local_position),
            by_id(M.MAVLink_attitude_message, self._attitude_msg),
            by_id(M.MAVLink_attitude_target_message, self._attitude_target),
            by_id(M.MAVLink_global_position_int_message, self._global_position),
            by_id(M.MAVLink_home_position_message, self._home_position),
            by_id(M.MAVLink_extended_sys_state_message, self._extended_sys_state),
            by_id(M.MAVLink_mission_current_message, self._mission_current),
            by_id(M.MAVLink_concord_status_message, self._concord_status),
            by_id(M.MAVLink_statustext_message, self._statustext),
            by_id(M.MAVLink_servo_output_raw_message, self._servo_output),
            by_id(M.MAVLink_command_ack_message, self._command_ack),
            by_id(M.MAVLink_system_time_message, self._system_time),
            by_id(M.MAVLink_param_value_message, self._param_value),
        ))

    def _share_out(self) -> None:
        """A vehicle has joined: when the share has gone down, every history to at most it."""
        share = min(self.history_len, max(MIN_HISTORY_LEN, FLEET_HISTORY_ROWS // len(self.vehicles)))
        if share < self._shared:
            self._shared = share
            for vehicle in self.vehicles.values():
                vehicle.history.limit(share)

    def update(self, sysid: int, msg: M.MAVLink_message, now: float) -> None:
        """Take one message from vehicle ``sysid``, received at ``now``."""
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = VehicleState(
                sysid=sysid, first_update=now, last_update=now, history=Series(self._shared),
                statustexts=deque(maxlen=self.statustext_len))
            self._share_out()
        v.last_update = now
        v.messages += 1
        try:
            v.last_seen[msg.get_type()] = now
            handler = self._handlers.get(msg.get_msgId())
            if handler is not None:
                handler(v, msg, now)
        except Exception:  # a message with nonsense in it must never stop the ground station
            self.errors += 1

    def set_truth(self, sysid: int, pos_enu_m: Sequence[float], vel_xy_mps: Sequence[float], now: float) -> None:
        """A world's state of vehicle ``sysid`` at ``now`` (arena position; horizontal
        velocity): exact where telemetry is float32 and up to a stream period old."""
        v = self.vehicles.get(sysid)
        if v is None:
            return
        v.pos_enu_m = np.array(pos_enu_m, dtype=float)
        v.vel_enu_mps = np.array((vel_xy_mps[0], vel_xy_mps[1], v.vel_enu_mps[2]), dtype=float)
        v.position_time = v.last_update = now

    def flush_texts(self, now: float) -> None:
        """Keep every unfinished multi-chunk STATUSTEXT older than CHUNK_TIMEOUT_S as far as
        it got (call it now and then, e.g. once a second)."""
        for sysid, pending in self._pending.items():
            v = self.vehicles.get(sysid)
            for key in [k for k, p in pending.items() if now - p.time > CHUNK_TIMEOUT_S]:
                part = pending.pop(key)
                if v is not None:
                    self._emit(v, part, complete=False)

    def get(self, sysid: int) -> VehicleState | None:
        """Vehicle ``sysid``'s state, or None if nothing came from it."""
        return self.vehicles.get(sysid)

    def remove(self, sysid: int) -> None:
        """Forget vehicle ``sysid`` entirely."""
        self.vehicles.pop(sysid, None)
        self._pending.pop(sysid, None)
        self._local.discard(sysid)
        self._attitude.discard(sysid)
        self._history_boot.pop(sysid, None)

    def positions(self, sysids: list[int] | None = None) -> np.ndarray:
        """The arena positions (n, 3) of ``sysids`` (default: every vehicle, in
        :attr:`vehicles` order); NaN rows for unknown ones."""
        ids = list(self.vehicles) if sysids is None else sysids
        out = np.full((len(ids), 3), np.nan)
        for row, sysid in enumerate(ids):
            v = self.vehicles.get(sysid)
            if v is not None:
                out[row] = v.pos_enu_m
        return out

    # --- per message -------------------------------------------------------------------------

    def _boot(self, v: VehicleState, time_boot_ms: int) -> None:
        t = time_boot_ms / 1000.0
        old = v.time_boot_s
        if old is None or t >= old:
            v.time_boot_s = t
        elif t < old - REBOOT_JUMP_S:
            v.reboots += 1
            v.time_boot_s = t
            self._history_boot.pop(v.sysid, None)

    def _heartbeat(self, v: VehicleState, msg: M.MAVLink_heartbeat_message, now: float) -> None:
        if msg.autopilot == M.MAV_AUTOPILOT_INVALID:  # a GCS, a camera, ...: not the vehicle's state
            return
        v.mav_type, v.autopilot = msg.type, msg.autopilot
        v.kind = KINDS.get(msg.type)
        v.base_mode, v.custom_mode = msg.base_mode, msg.custom_mode
        if msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            custom = msg.custom_mode
            try:
                mode = _MODES[custom]
            except KeyError:  # (None is a value: a custom mode that is no Mode)
                mode = Mode.from_custom_mode(custom)
                if len(_MODES) < 1024:
                    _MODES[custom] = mode
            v.mode = mode
        else:
            v.mode = None
        v.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        v.system_status = msg.system_status
        v.last_heartbeat = now

    def _sys_status(self, v: VehicleState, msg: M.MAVLink_sys_status_message, now: float) -> None:
        if msg.voltage_battery != _UINT16_UNKNOWN:
            v.battery_v = msg.voltage_battery / 1000.0
        if msg.battery_remaining >= 0:
            v.battery_pct = float(msg.battery_remaining)
        if msg.current_battery >= 0:
            v.battery_a = msg.current_battery / 100.0
        present, enabled, health = (msg.onboard_control_sensors_present, msg.onboard_control_sensors_enabled,
                                    msg.onboard_control_sensors_health)
        checked = present & enabled & ~_PREARM
        v.sensors_ok = (health & checked) == checked
        v.prearm_ok = bool(health & _PREARM) if present & _PREARM else None
        v.load_pct = msg.load / 10.0
        v.comm_errors = msg.errors_comm
        v.comm_drop_pct = msg.drop_rate_comm / 100.0

    def _battery_status(self, v: VehicleState, msg: M.MAVLink_battery_status_message, now: float) -> None:
        cells = [c for c in msg.voltages if c != _UINT16_UNKNOWN]
        cells += [c for c in (getattr(msg, "voltages_ext", None) or ()) if c not in (0, _UINT16_UNKNOWN)]
        v.battery_cells_v = tuple(c / 1000.0 for c in cells)
        if math.isnan(v.battery_v) and cells:
            v.battery_v = sum(cells) / 1000.0
        if msg.battery_remaining >= 0:
            v.battery_pct = float(msg.battery_remaining)
        if msg.current_battery >= 0:
            v.battery_a = msg.current_battery / 100.0
        if msg.current_consumed >= 0:
            v.battery_consumed_mah = float(msg.current_consumed)
        if msg.temperature != 32767:
            v.battery_temp_c = msg.temperature / 100.0

    def _local_position(self, v: VehicleState, msg: M.MAVLink_local_position_ned_message, now: float) -> None:
        self._boot(v, msg.time_boot_ms)
        v.pos_enu_m = ned_to_enu(np.array((msg.x, msg.y, msg.z)))
        v.vel_enu_mps = ned_to_enu(np.array((msg.vx, msg.vy, msg.vz)))
        v.position_time = now
        self._local.add(v.sysid)
        self._record(v, now)

    def _record(self, v: VehicleState, now: float) -> None:
        """A history row, if the vehicle's clock moved on by history_period_s since the last."""
        boot = v.time_boot_s if v.time_boot_s is not None else now
        last = self._history_boot.get(v.sysid)
        if last is not None and boot - last < self.history_period_s - 1e-9:
            return
        self._history_boot[v.sysid] = boot
        pwm = (v.pwm_us + (0, 0, 0, 0))[:4] if v.pwm_us else (math.nan,) * 4
        x, y, z = v.pos_enu_m
        roll, pitch, _ = v.attitude
        v.history.append((now, boot, x, y, z, v.heading_rad, roll, pitch, *pwm, *v.wheel_mps))

    def _attitude_msg(self, v: VehicleState, msg: M.MAVLink_attitude_message, now: float) -> None:
        self._boot(v, msg.time_boot_ms)
        v.attitude = euler_frd_to_flu(msg.roll, msg.pitch, msg.yaw)
        v.heading_rad = v.attitude[2]
        v.rates_flu_rps = frd_to_flu(np.array((msg.rollspeed, msg.pitchspeed, msg.yawspeed)))
        self._attitude.add(v.sysid)

    def _attitude_target(self, v: VehicleState, msg: M.MAVLink_attitude_target_message, now: float) -> None:
        euler = quaternion_to_euler(msg.q)
        if euler is not None:
            v.attitude_target = euler_frd_to_flu(*euler)

    def _global_position(self, v: VehicleState, msg: M.MAVLink_global_position_int_message, now: float) -> None:
        self._boot(v, msg.time_boot_ms)
        lat, lon, alt = msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0
        v.global_position = (lat, lon, alt, msg.relative_alt / 1000.0)
        if self.origin is not None and v.sysid not in self._local:
            v.pos_enu_m = np.asarray(self.origin.to_arena(lat, lon, alt), dtype=float)
            v.vel_enu_mps = ned_to_enu(np.array((msg.vx, msg.vy, msg.vz)) / 100.0)
            v.position_time = now
        if v.sysid not in self._attitude and msg.hdg != _UINT16_UNKNOWN:
            v.heading_rad = float(yaw_to_heading(math.radians(msg.hdg / 100.0)))

    def _home_position(self, v: VehicleState, msg: M.MAVLink_home_position_message, now: float) -> None:
        v.home_enu_m = ned_to_enu(np.array((msg.x, msg.y, msg.z)))

    def _extended_sys_state(self, v: VehicleState, msg: M.MAVLink_extended_sys_state_message, now: float) -> None:
        v.landed_state = msg.landed_state

    def _mission_current(self, v: VehicleState, msg: M.MAVLink_mission_current_message, now: float) -> None:
        v.mission_seq = msg.seq
        v.mission_total = getattr(msg, "total", None)
        v.mission_state = getattr(msg, "mission_state", None)

    def _concord_status(self, v: VehicleState, msg: M.MAVLink_concord_status_message, now: float) -> None:
        try:
            status = Status.check(msg)
        except ConsensusMessageError:
            return
        v.consensus = ConsensusStatus(**dataclasses.asdict(status), time=now)

    def _servo_output(self, v: VehicleState, msg: M.MAVLink_servo_output_raw_message, now: float) -> None:
        v.pwm_us = (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw, msg.servo4_raw,
                    msg.servo5_raw, msg.servo6_raw, msg.servo7_raw, msg.servo8_raw)
        if v.kind == Kind.ROVER:
            v.wheel_mps = (_wheel_mps(msg.servo1_raw), _wheel_mps(msg.servo2_raw))

    def _param_value(self, v: VehicleState, msg: M.MAVLink_param_value_message, now: float) -> None:
        name = msg.param_id
        if msg.get_srcComponent() != AUTOPILOT_COMPONENT or not name:
            return
        v.params[name] = param_from_bytes(carried_bytes(msg), msg.param_type)
        v.param_types[name] = msg.param_type
        v.params_total = msg.param_count

    def _command_ack(self, v: VehicleState, msg: M.MAVLink_command_ack_message, now: float) -> None:
        v.acks[msg.command] = CommandAck(msg.command, msg.result, getattr(msg, "progress", 0) or 0, now)

    def _system_time(self, v: VehicleState, msg: M.MAVLink_system_time_message, now: float) -> None:
        self._boot(v, msg.time_boot_ms)

    def _statustext(self, v: VehicleState, msg: M.MAVLink_statustext_message, now: float) -> None:
        raw = _statustext_bytes(msg)
        ident = getattr(msg, "id", 0) or 0
        pending = self._pending.setdefault(v.sysid, {})
        for key in [k for k, p in pending.items() if now - p.time > CHUNK_TIMEOUT_S]:
            self._emit(v, pending.pop(key), complete=False)
        if ident == 0:
            self._add_text(v, StatusText(now, msg.severity, raw.decode("utf-8", "replace"), v.time_boot_s))
            return
        part = pending.get(ident)
        if part is None:
            if len(pending) >= MAX_PENDING_TEXTS:
                oldest = min(pending, key=lambda k: pending[k].time)
                self._emit(v, pending.pop(oldest), complete=False)
            part = pending[ident] = _Pending(now, v.time_boot_s, msg.severity)
        part.parts[getattr(msg, "chunk_seq", 0) or 0] = raw
        if len(raw) < STATUSTEXT_CHARS:  # the last chunk (MAVLink: shorter than 50, maybe empty)
            del pending[ident]
            self._emit(v, part, complete=True)

    def _emit(self, v: VehicleState, part: _Pending, complete: bool) -> None:
        self._add_text(v, StatusText(part.time, part.severity, part.text(complete), part.boot_s))

    def _add_text(self, v: VehicleState, text: StatusText) -> None:
        v.statustexts.append(text)
        self.texts.append((v.sysid, text))


__all__ = ["CHUNK_TIMEOUT_S", "FleetModel", "KINDS"]
