"""The face's side of what clients stream to steer a vehicle: offboard setpoints
(SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT, SET_ATTITUDE_TARGET), the pilot's sticks
(MANUAL_CONTROL) and a target to follow (FOLLOW_TARGET), checked and turned into
``autopilot.offboard_setpoint``, ``offboard_attitude``, ``manual_control`` and
``follow_target`` (arena ENU inside: :mod:`mission.frames` converts).

A setpoint out of range (:data:`MAX_SETPOINT_M`, :data:`MAX_SETPOINT_MPS`,
:data:`MAX_YAW_RATE_RPS`, :data:`sitl.autopilot_types.MAX_ACCEL_MPS2`) or in a frame not
taken is refused with a rate-limited STATUSTEXT, as is one the autopilot cannot use.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from mission.dialect import by_id
from mission.dialect import concord as mavlink
from mission.frames import GeoOrigin, enu_to_ned, heading_to_yaw, quaternion_to_euler, yawed_frd_to_ned
from sitl.autopilot_types import MAX_ACCEL_MPS2
from sitl.face_link import FaceLink, Handler
from sitl.modes.follow import TargetReport

if TYPE_CHECKING:
    from sitl.face import Face

M = mavlink
MAX_SETPOINT_M, MAX_SETPOINT_MPS = 10000.0, 100.0  #: offboard setpoints beyond these are refused
MAX_YAW_RATE_RPS = 10.0  #: offboard yaw and body rates beyond this are refused
INT16_MAX = 32767  #: MANUAL_CONTROL's "axis not given"
GLOBAL_SETPOINT_FRAMES = (
    M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
#: the two SET_POSITION_TARGET forms (their type_mask, velocities, accelerations and yaw alike)
PositionTarget = M.MAVLink_set_position_target_local_ned_message | M.MAVLink_set_position_target_global_int_message


class SetpointProtocol:
    """Offboard setpoints for a :class:`sitl.face.Face` (see the module docstring)."""

    def __init__(self, face: Face) -> None:
        self.face = face

    def handlers(self) -> dict[int, Handler]:
        """Message id → handler, for the face's dispatch table."""
        return dict((
            by_id(M.MAVLink_set_position_target_local_ned_message, self._on_setpoint),
            by_id(M.MAVLink_set_position_target_global_int_message, self._on_setpoint_global),
            by_id(M.MAVLink_set_attitude_target_message, self._on_attitude_target),
            by_id(M.MAVLink_manual_control_message, self._on_manual_control),
            by_id(M.MAVLink_follow_target_message, self._on_follow_target),
        ))

    def _on_follow_target(self, link: FaceLink, msg: M.MAVLink_follow_target_message, t_s: float) -> None:
        """FOLLOW_TARGET (MAVSDK's FollowMe, from any ground station: it names no vehicle)
        → ``autopilot.follow_target``, in the arena frame (:func:`sitl.modes.follow.target_report`)."""
        report = target_report(t_s, msg.lat, msg.lon, float(msg.alt), msg.vel, self.face.autopilot.origin)
        self.face.autopilot.follow_target(report)

    def _on_manual_control(self, link: FaceLink, msg: M.MAVLink_manual_control_message, t_s: float) -> None:
        """MANUAL_CONTROL → ``autopilot.manual_control``: x (pitch), y (roll) and r (yaw) of
        ±1000, z the throttle of 0…1000 as PX4 reads it (a negative z is idle); INT16_MAX
        marks an axis not given, which is centred. A value beyond ±1000 is refused."""
        if msg.target != self.face.sysid:
            return
        axes = [None if v == INT16_MAX else v for v in (msg.x, msg.y, msg.z, msg.r)]
        if any(v is not None and abs(v) > 1000 for v in axes):
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, "Manual control: an axis beyond +-1000")
            return
        x, y, z, r = ((c if v is None else v / 1000.0) for v, c in zip(axes, (0.0, 0.0, 0.5, 0.0)))
        problem = self.face.autopilot.manual_control(t_s, x, y, max(z, 0.0), r)
        if problem is not None:
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, f"Manual control: {problem}")

    def _on_setpoint(self, link: FaceLink, msg: M.MAVLink_set_position_target_local_ned_message, t_s: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED → ``autopilot.offboard_setpoint`` (see :data:`MAX_SETPOINT_M`).

        In MAV_FRAME_BODY_NED (MAVSDK's ``set_velocity_body``) positions are local NED, as
        the spec says, and velocities are forward/right/down of the present heading; a
        yaw rate (rad/s, clockwise) is used when yaw is ignored and the rate is not."""
        if not self.face.for_us(msg):
            return
        frame = msg.coordinate_frame
        if frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED):
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, f"Offboard: frame {frame}: only LOCAL_NED, BODY_NED")
            return
        self._take_setpoint(msg, (msg.x, msg.y, msg.z), frame == M.MAV_FRAME_BODY_NED, t_s)

    def _on_setpoint_global(self, link: FaceLink, msg: M.MAVLink_set_position_target_global_int_message,
                            t_s: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT (MAVSDK's ``set_position_global``): as the local
        form, its position a latitude and longitude (degrees × 1e7) and an altitude AMSL
        (GLOBAL_INT), above home (RELATIVE_ALT_INT) or above the floor (TERRAIN_ALT_INT:
        the arena is flat)."""
        if not self.face.for_us(msg):
            return
        frame = msg.coordinate_frame
        if frame not in GLOBAL_SETPOINT_FRAMES:
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING,
                          f"Offboard: frame {frame}: only GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, GLOBAL_TERRAIN_ALT_INT")
            return
        lat, lon, alt = msg.lat_int * 1e-7, msg.lon_int * 1e-7, float(msg.alt)
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and math.isfinite(alt)):
            pos_in = (math.nan,) * 3  # refused, as out of range, with the rest
        else:
            origin, home = self.face.autopilot.origin, self.face.telemetry(t_s).home_enu_m
            up = {M.MAV_FRAME_GLOBAL_INT: alt - origin.alt_m, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: alt}.get(
                frame, alt + (0.0 if home is None else float(home[2])))
            east, north, _ = origin.to_arena(lat, lon, origin.alt_m)
            pos_in = (float(north), float(east), -up)
        self._take_setpoint(msg, pos_in, False, t_s)

    def _take_setpoint(self, msg: PositionTarget, pos_in: tuple[float, float, float], body: bool,
                       t_s: float) -> None:
        """The common part of both SET_POSITION_TARGET forms: ``pos_in`` local NED, the
        type_mask, velocities and accelerations NED (forward/right/down if ``body``)."""
        mask = msg.type_mask
        pos_used = [not mask & (M.POSITION_TARGET_TYPEMASK_X_IGNORE << i) for i in range(3)]
        vel_used = [not mask & (M.POSITION_TARGET_TYPEMASK_VX_IGNORE << i) for i in range(3)]
        acc_used = [not mask & (M.POSITION_TARGET_TYPEMASK_AX_IGNORE << i) for i in range(3)]
        yaw = None if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
        rate_used = yaw is None and not mask & M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        yaw_rate = float(msg.yaw_rate) if rate_used else None
        vel_in, acc_in = (msg.vx, msg.vy, msg.vz), (msg.afx, msg.afy, msg.afz)
        bad = [what for what, values, used, limit in (("position", pos_in, pos_used, MAX_SETPOINT_M),
                                                       ("velocity", vel_in, vel_used, MAX_SETPOINT_MPS),
                                                       ("acceleration", acc_in, acc_used, MAX_ACCEL_MPS2))
               if any(u and not (math.isfinite(v) and abs(v) <= limit) for v, u in zip(values, used))]
        if yaw is not None and not math.isfinite(yaw):
            bad.append("yaw")
        if yaw_rate is not None and not (math.isfinite(yaw_rate) and abs(yaw_rate) <= MAX_YAW_RATE_RPS):
            bad.append("yaw rate")
        if bad:
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, f"Offboard: {', '.join(bad)} out of range")
            return
        pos = vel = acc = None
        now = self.face.telemetry(t_s) if (any(pos_used) and not all(pos_used)) or body else None
        if any(pos_used):  # an ignored axis keeps where the vehicle is on it
            here = pos_in if all(pos_used) or now is None else enu_to_ned(now.pos_enu_m)
            pos = np.array([v if u else float(h) for v, u, h in zip(pos_in, pos_used, here)])
        heading = None if now is None else float(heading_to_yaw(now.euler_flu_rad[2]))
        if any(vel_used):  # an ignored axis asks for no motion along it
            vel = np.array([v if u else 0.0 for v, u in zip(vel_in, vel_used)])
            vel = vel if heading is None else yawed_frd_to_ned(vel, heading)
        if any(acc_used) and not mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET:  # forces are not taken
            acc = np.array([v if u else 0.0 for v, u in zip(acc_in, acc_used)])
            acc = acc if heading is None else yawed_frd_to_ned(acc, heading)
        problem = self.face.autopilot.offboard_setpoint(t_s, pos, yaw, vel, yaw_rate, acc)
        if problem is not None:
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, f"Offboard: setpoint ignored, {problem}")

    def _on_attitude_target(self, link: FaceLink, msg: M.MAVLink_set_attitude_target_message, t_s: float) -> None:
        """SET_ATTITUDE_TARGET → ``autopilot.offboard_attitude``: the quaternion (FRD in NED)
        unless type_mask ignores it, else the body rates; a thrust is needed (there is no
        altitude loop to stand in for it)."""
        if not self.face.for_us(msg):
            return
        mask = msg.type_mask
        if mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, "Offboard: attitude setpoints need a thrust")
            return
        euler = rates = None
        if not mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            euler = quaternion_to_euler(msg.q)
            if euler is None:
                self.face.complain(t_s, M.MAV_SEVERITY_WARNING, "Offboard: attitude quaternion not usable")
                return
        else:
            ignored = [mask & (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE << i) for i in range(3)]
            rates = [0.0 if off else float(v)
                     for v, off in zip((msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), ignored)]
            if not all(math.isfinite(r) and abs(r) <= MAX_YAW_RATE_RPS for r in rates):
                self.face.complain(t_s, M.MAV_SEVERITY_WARNING, "Offboard: body rates out of range")
                return
        problem = self.face.autopilot.offboard_attitude(t_s, float(msg.thrust), euler, rates)
        if problem is not None:
            self.face.complain(t_s, M.MAV_SEVERITY_WARNING, f"Offboard: setpoint ignored, {problem}")


def target_report(t_s: float, lat_e7: int, lon_e7: int, alt_m: float, vel_ned: Sequence[float],
                  origin: GeoOrigin) -> TargetReport:
    """A FOLLOW_TARGET's fields as a :class:`TargetReport` in the arena frame: a latitude or
    longitude out of range (MAVSDK sends NaN's integer when it has no position) or a
    non-finite altitude is no position; a non-finite velocity is none."""
    lat, lon = lat_e7 * 1e-7, lon_e7 * 1e-7
    position = None
    if abs(lat) <= 90.0 and abs(lon) <= 180.0 and (lat_e7, lon_e7) != (0, 0) and math.isfinite(alt_m):
        position = np.array(origin.to_arena(lat, lon, alt_m), float)
    velocity = None
    if all(math.isfinite(v) and abs(v) <= 100.0 for v in vel_ned):
        north, east, down = (float(v) for v in vel_ned)
        velocity = np.array([east, north, -down])
    return TargetReport(t_s, position, velocity)
