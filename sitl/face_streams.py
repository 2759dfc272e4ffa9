"""The messages a vehicle's MAVLink face produces from the autopilot's telemetry.

Every builder turns a :class:`~sitl.autopilot_types.Telemetry` snapshot (arena frame:
ENU, body FLU) into one MAVLink message in MAVLink's frames (local NED from the arena
origin, body FRD, yaw clockwise from North, global positions by :class:`GeoOrigin`),
using :mod:`mission.frames` for every conversion. Integer fields are clipped to their
wire range, and a NaN becomes the field's "unknown" value, so a bad number in the
telemetry can never make a message fail to pack.

Default rates (Hz of simulated time, per link; SET_MESSAGE_INTERVAL changes them per
link) are in :data:`DEFAULT_RATES_HZ`; messages with rate 0 are sent only on request.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from mission.dialect import concord as mavlink
from mission.frames import (
    GeoOrigin,
    enu_to_ned,
    enu_to_ned_floats,
    euler_flu_to_frd,
    flu_to_frd,
    flu_to_frd_floats,
    ned_to_frd,
    quaternion,
)
from mission.vocabulary import Kind
from mission.wire.modes import Mode
from sitl.autopilot_types import Telemetry

M = mavlink
#: message id → default rate, Hz of simulated time (0: only on request).
DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 5.0,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,  #: quadrotors: what the attitude loop is asked, beside ATTITUDE
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_VFR_HUD: 2.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 5.0,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 0.0,
    M.MAVLINK_MSG_ID_SYSTEM_TIME: 0.0,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: 0.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 0.0,
    M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: 2.0,  #: only while orbiting
    M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: 0.0,  #: the simulator's ground truth, as PX4's SIH streams it on request
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 0.0,  #: the eight PWM outputs, on request
}
#: The API link's rates once a client is heard on it: PX4's "onboard" mavlink mode, which
#: PX4 SITL runs on its API port (14540 + N), for the messages streamed here (GPS_RAW_INT,
#: PX4's "at every fix", at SIH's 10 Hz fix). MAVSDK reads the autopilot's clock from
#: ATTITUDE_QUATERNION, so PX4's test suite paces its loops on this stream's 50 Hz.
ONBOARD_RATES_HZ: dict[int, float] = {
    **DEFAULT_RATES_HZ,
    M.MAVLINK_MSG_ID_ATTITUDE: 100.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 10.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 10.0,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
}
#: the messages built from a full snapshot (:meth:`sitl.autopilot.Autopilot.telemetry`): the
#: true state's and every PWM output's
FULL = frozenset({M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS})
#: Earth's magnetic field where PX4 SITL's default home is (Zürich), NED, gauss; the
#: heading comes with the position fix, this only gives HIGHRES_IMU a magnetometer
EARTH_FIELD_NED_GAUSS = (0.216, 0.017, 0.423)
TEMPERATURE_C = 20.0  #: the arena's (HIGHRES_IMU)
STANDARD_GRAVITY_MPS2 = 9.80665  #: 1 g of MAVLink's mG
MAG_BIT, BARO_BIT = M.MAV_SYS_STATUS_SENSOR_3D_MAG, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
#: a sensor's SYS_STATUS bit → its HIGHRES_IMU fields_updated bits (magnetometer x, y, z;
#: absolute and differential pressure, pressure altitude, temperature)
IMU_FIELDS = {MAG_BIT: 0x1C0, BARO_BIT: 0x1E00}

#: Sensors we claim (present and enabled); healthy unless in Telemetry.sensors_failed.
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_AHRS
    | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
#: Controllers we claim; always healthy.
CONTROLS = (
    M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
)
#: The PX4 release whose MAVLink behaviour we follow, in PX4's encoding (major, minor,
#: patch, 255 = release); MAVSDK reads it like a PX4's.
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
FLIGHT_CUSTOM_VERSION = list(b"concord\0")
VENDOR_ID, PRODUCT_ID = 0x1209, 0xC0C0  # pid.codes' open-source vendor id; our product id
AUTO_FLAGS = M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
#: HEARTBEAT.base_mode flags besides CUSTOM_MODE_ENABLED and SAFETY_ARMED, as PX4 sets them.
MODE_FLAGS = {
    Mode.MANUAL: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED,
    Mode.ALTITUDE: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED,
    Mode.POSITION: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_GUIDED_ENABLED,
    Mode.ORBIT: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
    | M.MAV_MODE_FLAG_GUIDED_ENABLED,
}
UINT16_MAX = 65535


def clip_int(value: float, lo: int, hi: int, nan: int = 0) -> int:
    """``value`` rounded into [lo, hi]; ``nan`` for NaN."""
    if value != value:
        return nan
    if value >= hi:
        return hi
    if value <= lo:
        return lo
    return int(round(value))


def healthy_sensors(tel: Telemetry) -> int:
    """The :data:`SENSORS` bits that are healthy: all but those that failed."""
    return SENSORS & ~tel.sensors_failed


def deg360(rad: float) -> float:
    """An angle in degrees within [0, 360)."""
    d = math.degrees(rad) % 360.0
    return 0.0 if d >= 360.0 else d


@dataclass
class Health:
    """What SYS_STATUS says about the process besides the telemetry (set by the face)."""

    errors_comm: int = 0  #: frames rejected on the links (bad CRC, garbage, signature, ...)
    drop_rate_comm: int = 0  #: rejected / received over the last SYS_STATUS period, c%
    late_steps: int = 0  #: control steps that started late (errors_count1)
    bad_signature: int = 0  #: frames rejected by signing (errors_count2)
    handler_errors: int = 0  #: messages whose handling failed (errors_count3)
    dropped: int = 0  #: datagrams the kernel dropped (errors_count4)
    load_permille: int = 0  #: share of a core the process used, ‰


class Builders:
    """Builds the messages of one vehicle; ``build(msg_id, tel, t_s)`` or None if it has none.

    Parameters
    ----------
    kind
        "quad" or "rover" (the MAV_TYPE, and what the servo outputs are).
    sysid
        Our system id (for the AUTOPILOT_VERSION uid).
    origin
        The arena origin on Earth.
    """

    def __init__(self, kind: str, sysid: int, origin: GeoOrigin) -> None:
        self.kind, self.sysid, self.origin = kind, sysid, origin
        self.mav_type = M.MAV_TYPE_QUADROTOR if kind == Kind.QUAD else M.MAV_TYPE_GROUND_ROVER
        self.health = Health()
        self.wall_time: Callable[[], float] | None = None  #: Unix time, for SYSTEM_TIME (set by the face)
        self._snapshot: Telemetry | None = None  #: the telemetry the cache below is for
        self._cache: dict = {}  #: conversions of that snapshot, shared by the messages
        self._held: dict[int, tuple[float, ...]] = {}  #: each sensor's last healthy reading (HIGHRES_IMU)
        self._table = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            M.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self.attitude_target,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            M.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            M.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
            M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self.servo_output_raw,
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self.actuator_output_status,
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self.highres_imu,
            M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS: self.orbit_execution_status,
            M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: self.hil_state_quaternion,
        }

    def can_build(self, msg_id: int) -> bool:
        """Whether this vehicle produces message ``msg_id``."""
        return msg_id in self._table

    def ids(self) -> list[int]:
        """Every message id this vehicle produces."""
        return list(self._table)

    def build(self, msg_id: int, tel: Telemetry, t_s: float) -> M.MAVLink_message | None:
        """Message ``msg_id`` for telemetry ``tel`` at sim time ``t_s`` (None: nothing to send now)."""
        return self._table[msg_id](tel, t_s)

    # --- the messages -----------------------------------------------------------------

    def heartbeat(self, tel: Telemetry, t_s: float):
        """HEARTBEAT as PX4 sends it."""
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAGS.get(tel.mode, AUTO_FLAGS)
        if tel.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if tel.failsafe:
            status = M.MAV_STATE_CRITICAL
        else:
            status = M.MAV_STATE_ACTIVE if tel.armed else M.MAV_STATE_STANDBY
        return M.MAVLink_heartbeat_message(self.mav_type, M.MAV_AUTOPILOT_PX4, base, tel.mode.custom_mode, status, 3)

    def sys_status(self, tel: Telemetry, t_s: float):
        """SYS_STATUS: sensors (healthy unless failed), pre-arm, battery, link and lateness counters."""
        present = SENSORS | CONTROLS | M.MAV_SYS_STATUS_PREARM_CHECK
        health = CONTROLS | healthy_sensors(tel) | (M.MAV_SYS_STATUS_PREARM_CHECK if tel.prearm_ok else 0)
        b, h = tel.battery, self.health
        return M.MAVLink_sys_status_message(
            present, present, health, clip_int(h.load_permille, 0, 1000),
            clip_int(b.voltage_v * 1000, 0, UINT16_MAX - 1, UINT16_MAX), clip_int(b.current_a * 100, -1, 32767, -1),
            clip_int(b.remaining * 100, -1, 100, -1), clip_int(h.drop_rate_comm, 0, 10000),
            clip_int(h.errors_comm, 0, UINT16_MAX), clip_int(h.late_steps, 0, UINT16_MAX),
            clip_int(h.bad_signature, 0, UINT16_MAX), clip_int(h.handler_errors, 0, UINT16_MAX),
            clip_int(h.dropped, 0, UINT16_MAX),
        )

    @staticmethod
    def _ms(t_s: float) -> int:
        return int(t_s * 1000.0) & 0xFFFFFFFF

    @staticmethod
    def _us(t_s: float) -> int:
        return max(0, int(t_s * 1e6))

    def _derived(self, tel: Telemetry, key: str):
        """A conversion of ``tel`` made once per snapshot (several messages share each)."""
        if tel is not self._snapshot:
            self._snapshot, self._cache = tel, {}
        value = self._cache.get(key)
        if value is None:
            value = self._cache[key] = getattr(self, "_make_" + key)(tel)
        return value

    def _make_attitude(self, tel: Telemetry) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        roll, pitch, yaw = tel.euler_flu_rad.tolist()
        return euler_flu_to_frd(roll, pitch, yaw), flu_to_frd_floats(tel.rates_flu_rps)

    def _make_ned(self, tel: Telemetry) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return enu_to_ned_floats(tel.pos_enu_m), enu_to_ned_floats(tel.vel_enu_mps)

    def _make_global(self, tel: Telemetry) -> tuple[int, int, int]:
        return self._global(tel.pos_enu_m)

    def _attitude_ned(self, tel: Telemetry):
        return self._derived(tel, "attitude")

    def attitude(self, tel: Telemetry, t_s: float):
        """ATTITUDE: roll, pitch, yaw of the body FRD in NED, and body rates."""
        (r, p, y), (wr, wp, wy) = self._attitude_ned(tel)
        return M.MAVLink_attitude_message(self._ms(t_s), r, p, y, wr, wp, wy)

    def attitude_quaternion(self, tel: Telemetry, t_s: float):
        """ATTITUDE_QUATERNION: the same attitude as a quaternion (w, x, y, z)."""
        (r, p, y), (wr, wp, wy) = self._attitude_ned(tel)
        q = quaternion(r, p, y)
        return M.MAVLink_attitude_quaternion_message(self._ms(t_s), *q, wr, wp, wy, (0.0, 0.0, 0.0, 0.0))

    def attitude_target(self, tel: Telemetry, t_s: float):
        """ATTITUDE_TARGET, as PX4 streams it: the attitude (FRD in NED, a quaternion) and the
        collective thrust (0–1) the attitude loop is asked for, body rates ignored; None for
        a robot."""
        target = tel.attitude_target_flu_rad
        if target is None:
            return None
        q = quaternion(*euler_flu_to_frd(*(float(a) for a in target)))
        ignore = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                  | M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
        thrust = min(max(tel.throttle_pct / 100.0, 0.0), 1.0) if math.isfinite(tel.throttle_pct) else 0.0
        return M.MAVLink_attitude_target_message(self._ms(t_s), ignore, q, 0.0, 0.0, 0.0, thrust)

    def highres_imu(self, tel: Telemetry, t_s: float):
        """HIGHRES_IMU, body FRD: accelerometer (the vehicle's specific force), gyroscope,
        magnetometer (:data:`EARTH_FIELD_NED_GAUSS` in the body), barometer (the standard
        atmosphere at the AMSL altitude) and temperature."""
        (r, p, y), (wr, wp, wy) = self._attitude_ned(tel)
        acc = flu_to_frd(tel.specific_force_flu_mps2)
        readings = {MAG_BIT: tuple(ned_to_frd(EARTH_FIELD_NED_GAUSS, r, p, y).tolist())}
        alt = self.origin.alt_m + float(tel.pos_enu_m[2])
        readings[BARO_BIT] = (1013.25 * (1.0 - 2.25577e-5 * alt) ** 5.25588, 0.0, alt, TEMPERATURE_C)
        updated = 0x1FFF
        for bit, fields in IMU_FIELDS.items():  # a failed sensor: its last reading (STUCK), or nothing (OFF)
            if not tel.sensors_failed & bit:
                self._held[bit] = readings[bit]
            elif tel.sensors_stuck & bit:
                readings[bit] = self._held.get(bit, readings[bit])
            else:
                readings[bit], updated = (0.0,) * len(readings[bit]), updated & ~fields
        ax, ay, az = (float(c) for c in acc)
        mx, my, mz = readings[MAG_BIT]
        pressure, diff_pressure, pressure_alt, temperature = readings[BARO_BIT]
        return M.MAVLink_highres_imu_message(self._us(t_s), ax, ay, az, wr, wp, wy, mx, my, mz, pressure,
                                             diff_pressure, pressure_alt, temperature, updated, 0)

    def hil_state_quaternion(self, tel: Telemetry, t_s: float):
        """HIL_STATE_QUATERNION, the ground truth (PX4's SIH sends it; MAVSDK's
        ``telemetry.ground_truth`` reads it): the true attitude (FRD in NED) and body rates,
        position (latitude, longitude × 1e7, AMSL mm), NED velocity (cm/s) and the
        accelerometer's specific force (body FRD, mG); airspeeds 0 (no wind)."""
        truth = tel.truth or tel
        e, w = truth.euler_flu_rad, flu_to_frd(truth.rates_flu_rps)
        q = quaternion(*euler_flu_to_frd(float(e[0]), float(e[1]), float(e[2])))
        lat, lon, alt_mm = self._global(truth.pos_enu_m)
        v = enu_to_ned(truth.vel_enu_mps) * 100.0
        acc = flu_to_frd(tel.specific_force_flu_mps2) / STANDARD_GRAVITY_MPS2 * 1000.0
        vx, vy, vz = (clip_int(float(c), -32768, 32767) for c in v)
        xacc, yacc, zacc = (clip_int(float(c), -32768, 32767) for c in acc)
        return M.MAVLink_hil_state_quaternion_message(
            self._us(t_s), q, float(w[0]), float(w[1]), float(w[2]), lat, lon, alt_mm, vx, vy, vz, 0, 0,
            xacc, yacc, zacc)

    def orbit_execution_status(self, tel: Telemetry, t_s: float):
        """ORBIT_EXECUTION_STATUS while orbiting (what QGroundControl draws the circle from):
        the signed radius (positive clockwise) and the centre, latitude/longitude × 1e7 and
        AMSL altitude; None otherwise."""
        o = tel.orbit
        if o is None:
            return None
        lat, lon, alt_mm = self._global(o.center)
        return M.MAVLink_orbit_execution_status_message(
            self._us(t_s), o.radius if o.clockwise else -o.radius, M.MAV_FRAME_GLOBAL, lat, lon, alt_mm / 1000.0)

    def local_position_ned(self, tel: Telemetry, t_s: float):
        """LOCAL_POSITION_NED from the arena origin."""
        (x, y, z), (vx, vy, vz) = self._derived(tel, "ned")
        return M.MAVLink_local_position_ned_message(self._ms(t_s), x, y, z, vx, vy, vz)

    def _global(self, enu) -> tuple[int, int, int]:
        lat, lon, alt = self.origin.to_global(enu)
        return (clip_int(lat * 1e7, -900000000, 900000000), clip_int(lon * 1e7, -1800000000, 1800000000),
                clip_int(alt * 1000, -(2**31), 2**31 - 1))

    def _yaw_ned(self, tel: Telemetry) -> float:
        return self._attitude_ned(tel)[0][2]

    def global_position_int(self, tel: Telemetry, t_s: float):
        """GLOBAL_POSITION_INT: lat/lon, AMSL and above-home altitude, NED velocity, heading."""
        lat, lon, alt = self._derived(tel, "global")
        home_z = float(tel.home_enu_m[2]) if tel.home_enu_m is not None else 0.0
        rel = clip_int((float(tel.pos_enu_m[2]) - home_z) * 1000, -(2**31), 2**31 - 1)
        v = [c * 100.0 for c in self._derived(tel, "ned")[1]]
        hdg = clip_int(deg360(self._yaw_ned(tel)) * 100, 0, 35999, UINT16_MAX)
        return M.MAVLink_global_position_int_message(
            self._ms(t_s), lat, lon, alt, rel, clip_int(v[0], -32768, 32767), clip_int(v[1], -32768, 32767),
            clip_int(v[2], -32768, 32767), hdg)

    def gps_raw_int(self, tel: Telemetry, t_s: float):
        """GPS_RAW_INT: a 3D fix with 12 satellites while the sensors are healthy."""
        lat, lon, alt = self._derived(tel, "global")
        ve, vn = float(tel.vel_enu_mps[0]), float(tel.vel_enu_mps[1])
        speed = math.hypot(ve, vn)
        cog = clip_int(deg360(math.atan2(ve, vn)) * 100, 0, 35999) if speed > 0.05 else UINT16_MAX
        ok = bool(healthy_sensors(tel) & M.MAV_SYS_STATUS_SENSOR_GPS)
        return M.MAVLink_gps_raw_int_message(
            self._us(t_s), M.GPS_FIX_TYPE_3D_FIX if ok else M.GPS_FIX_TYPE_NO_FIX, lat, lon, alt,
            70 if ok else UINT16_MAX, 100 if ok else UINT16_MAX, clip_int(speed * 100, 0, UINT16_MAX - 1), cog,
            12 if ok else 0, alt, 300, 500, 100, 0, 0)

    def extended_sys_state(self, tel: Telemetry, t_s: float):
        """EXTENDED_SYS_STATE: landed state (no VTOL)."""
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, clip_int(tel.landed_state, 0, 4))

    def battery_status(self, tel: Telemetry, t_s: float):
        """BATTERY_STATUS: cell voltages (mV), current, consumption, charge state."""
        b = tel.battery
        cells = [clip_int(v * 1000, 0, UINT16_MAX - 1) for v in b.cell_voltages_v] or [
            clip_int(b.voltage_v * 1000, 0, UINT16_MAX - 1)]
        voltages = (cells[:10] + [UINT16_MAX] * 10)[:10]
        ext = (cells[10:14] + [0] * 4)[:4]
        return M.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
            clip_int(b.temperature_c * 100, -32767, 32767, 32767),
            voltages, clip_int(b.current_a * 100, -1, 32767, -1), clip_int(b.consumed_mah, -1, 2**31 - 1, -1), -1,
            clip_int(b.remaining * 100, -1, 100, -1), 0, clip_int(b.charge_state, 0, 7), ext, 0, 0)

    def vfr_hud(self, tel: Telemetry, t_s: float):
        """VFR_HUD: ground speed, heading, throttle, AMSL altitude, climb rate."""
        speed = math.hypot(float(tel.vel_enu_mps[0]), float(tel.vel_enu_mps[1]))
        heading = clip_int(deg360(self._yaw_ned(tel)), 0, 359)
        alt = self.origin.alt_m + float(tel.pos_enu_m[2])
        return M.MAVLink_vfr_hud_message(speed, speed, heading, clip_int(tel.throttle_pct, 0, 100), alt,
                                         float(tel.vel_enu_mps[2]))

    def home_position(self, tel: Telemetry, t_s: float):
        """HOME_POSITION (None until there is a home)."""
        if tel.home_enu_m is None:
            return None
        lat, lon, alt = self._global(tel.home_enu_m)
        x, y, z = (float(v) for v in enu_to_ned(tel.home_enu_m))
        return M.MAVLink_home_position_message(lat, lon, alt, x, y, z, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                               self._us(t_s))

    def servo_output_raw(self, tel: Telemetry, t_s: float):
        """SERVO_OUTPUT_RAW, µs: the quad's four motors; the robot's wheels, servo1 left and
        servo2 right (:func:`mission.wire.actuators.wheel_speed_to_pwm_us`); the rest 0 (unused)."""
        pwm = [clip_int(v, 0, UINT16_MAX) for v in tel.servo_pwm_us][:16]
        pwm += [0] * (16 - len(pwm))
        return M.MAVLink_servo_output_raw_message(self._us(t_s) & 0xFFFFFFFF, 0, *pwm)

    def actuator_output_status(self, tel: Telemetry, t_s: float):
        """ACTUATOR_OUTPUT_STATUS, µs: the eight PWM outputs (:mod:`sitl.outputs`), ``active``
        their count as PX4 sends it."""
        out = [float(v) for v in tel.outputs_us][:32]
        return M.MAVLink_actuator_output_status_message(self._us(t_s), len(out), out + [0.0] * (32 - len(out)))

    def mission_current(self, tel: Telemetry, t_s: float):
        """MISSION_CURRENT: seq, total and mission_state (MAVSDK's mission progress)."""
        mode = 1 if tel.mode is Mode.MISSION else 2  # mission_mode: 1 in mission mode, 2 suspended
        return M.MAVLink_mission_current_message(clip_int(tel.mission_seq, 0, UINT16_MAX - 1),
                                                 clip_int(tel.mission_total, 0, UINT16_MAX - 1),
                                                 clip_int(tel.mission_state, 0, 5), mode)

    def altitude(self, tel: Telemetry, t_s: float):
        """ALTITUDE: AMSL, local (up) and above-home altitudes."""
        up = float(tel.pos_enu_m[2])
        home_z = float(tel.home_enu_m[2]) if tel.home_enu_m is not None else 0.0
        amsl = self.origin.alt_m + up
        return M.MAVLink_altitude_message(self._us(t_s), amsl, amsl, up, up - home_z, math.nan, up)

    def system_time(self, tel: Telemetry, t_s: float):
        """SYSTEM_TIME: Unix time (wall clock) and time since boot (simulated)."""
        unix = self.wall_time() if self.wall_time is not None else 0.0
        return M.MAVLink_system_time_message(int(unix * 1e6), self._ms(t_s))

    def autopilot_version(self, tel: Telemetry, t_s: float):
        """AUTOPILOT_VERSION: capabilities (MISSION_INT, bytewise params, ...), version, uid."""
        uid = (0xC0C0 << 48) | (1 if self.kind == Kind.QUAD else 2) << 8 | self.sysid
        return M.MAVLink_autopilot_version_message(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, FLIGHT_CUSTOM_VERSION, [0] * 8, [0] * 8, VENDOR_ID, PRODUCT_ID,
            uid, [0] * 18)
