"""OFFBOARD: a client's setpoints flown as PX4 flies them (SET_POSITION_TARGET_*,
SET_ATTITUDE_TARGET).

Positions and velocities go through the autopilot's guidance (a position is flown to at
``MPC_XY_VEL_MAX``, braking at ``MPC_ACC_HOR``, as PX4's position controller flies it; a velocity moves a target
that holds the coordinates it does not change, with the velocity as feed-forward; a
robot drives to a point a second ahead); attitudes, body rates and open-loop
accelerations are held directly, with the client's thrust. A setpoint older than
``COM_OF_LOSS_T`` ends the mode in HOLD.
"""

from __future__ import annotations

import math

import numpy as np

from mission.clock import lost
from mission.dialect import concord as mav
from mission.frames import enu_to_ned, euler_frd_to_flu, heading_to_yaw, wrap_pi
from mission.maths.linear_agents import G_MPS2
from mission.wire.modes import Mode
from sitl.autopilot_types import (
    MAX_ACCEL_MPS2,
    MAX_DISTANCE_M,
    MAX_SPEED_MPS,
    Action,
    OffboardSetpoint,
    finite_vector,
)
from sitl.modes.base import FlightMode, Host


class OffboardMode(FlightMode):
    """OFFBOARD: the client's last setpoint, flown while it is fresh."""

    modes = (Mode.OFFBOARD,)

    def __init__(self, host: Host) -> None:
        super().__init__(host)
        self.sp: OffboardSetpoint | None = None  #: the last setpoint taken
        self.clamp_said = False  #: the tilt clamp has been said since OFFBOARD was entered
        self.heard_wall_s: float | None = None  #: the wall time of the tick the setpoint came in

    def problem(self, mode: Mode) -> str | None:
        return None if self.fresh(self.host.t_s) else "no offboard setpoints"

    def start(self, t_s: float, mode: Mode) -> None:
        """Hold until the setpoint is flown; the tilt clamp's warning starts again."""
        self.clamp_said = False
        self.guidance.hold()

    def setpoint(self, t_s: float, pos_ned_m=None, yaw_rad=None, vel_ned_mps=None,
                          yaw_rate_rps: float | None = None, accel_ned_mps2=None) -> str | None:
        """A SET_POSITION_TARGET_LOCAL_NED: position, velocity and/or acceleration (NED) and
        yaw (MAVLink's, from North, clockwise) or yaw rate (clockwise), any of them None
        when its type_mask bits say ignore. A setpoint with a non-finite value, a position
        outside the fence, a velocity beyond 100 m/s or an acceleration beyond 2 g is
        ignored whole; the return value says why (None: taken).

        An acceleration counts only without a position or velocity (then the vehicle flies
        it open loop, tilting and thrusting for it, as PX4 does); with them it would be a
        feed-forward, which this autopilot's loops do not take. A robot takes no
        acceleration: its wheels are driven to points."""
        pos, vel = finite_vector(pos_ned_m, MAX_DISTANCE_M), finite_vector(vel_ned_mps, MAX_SPEED_MPS)
        accel = finite_vector(accel_ned_mps2, MAX_ACCEL_MPS2)
        if pos is False or vel is False or accel is False:
            return "position, velocity or acceleration not finite or out of range"
        if pos is None and vel is None and accel is not None and not self.host.airframe.flies:
            return "acceleration setpoints: not applicable to a ground rover"
        # NED and ENU swap the same way in both directions: enu_to_ned is its own inverse.
        target = None if pos is None else enu_to_ned(pos)
        if target is not None and (problem := self.host.fence_problem(target)) is not None:
            return problem
        rate = yaw_rate_rps is not None and math.isfinite(yaw_rate_rps)
        self.heard_wall_s = self.host.wall_s
        self.sp = OffboardSetpoint(
            t_s, target, None if vel is None else enu_to_ned(vel),
            None if accel is None or pos is not None or vel is not None else enu_to_ned(accel),
            # the yaw map is its own inverse too; the heading turns the other way to yaw
            float(heading_to_yaw(yaw_rad)) if yaw_rad is not None and math.isfinite(yaw_rad) else None,
            -float(yaw_rate_rps) if yaw_rate_rps is not None and rate else None)
        return None

    def attitude(self, t_s: float, thrust: float, euler_frd_rad=None, rates_frd_rps=None) -> str | None:
        """A SET_ATTITUDE_TARGET: the collective ``thrust`` (a fraction 0–1 of the motors'
        range; 0.57 hovers the Qball-X4) with an attitude (roll, pitch, yaw of FRD in NED,
        rad) or body rates (roll, pitch, yaw rate, FRD, rad/s), the other None.

        The attitude's tilt is held (limited to 35°, PX4's MPC_MAN_TILT_MAX: STATUSTEXT
        says when it is clamped); rates are integrated into the roll and pitch held, from
        the present attitude, which at the small tilts flown equals body rates. There is no
        altitude loop: the thrust is the client's. A robot has no attitude to hold."""
        if not self.host.airframe.flies:
            return "attitude setpoints: not applicable to a ground rover"
        values = [thrust, *(euler_frd_rad if euler_frd_rad is not None else rates_frd_rps)]
        if not all(math.isfinite(v) for v in values):
            return "attitude, rates or thrust not finite"
        from sitl.flight import MAX_ATTITUDE_TILT_RAD

        thrust = min(max(float(thrust), 0.0), 1.0)  # the Qball-X4's rotors do not reverse
        if euler_frd_rad is not None:
            roll, pitch, heading = euler_frd_to_flu(*euler_frd_rad)
            if max(abs(roll), abs(pitch)) > MAX_ATTITUDE_TILT_RAD and not self.clamp_said:
                self.clamp_said = True
                self.host.say(mav.MAV_SEVERITY_WARNING, "Offboard: tilt limited to 35 deg")
            self.sp = OffboardSetpoint(t_s, heading=heading, tilt=(roll, pitch), thrust=thrust)
        else:
            p, q, r = (float(v) for v in rates_frd_rps)
            self.sp = OffboardSetpoint(t_s, heading_rate=-r, tilt_rates=(p, -q), thrust=thrust)
        self.heard_wall_s = self.host.wall_s
        return None

    def step(self, t_s: float) -> None:
        """One control tick in OFFBOARD: follow the setpoint (HOLD once it is stale)."""
        sp, g = self.sp, self.guidance
        if sp is None or not self.fresh(t_s):
            self.host.say(mav.MAV_SEVERITY_WARNING, "Offboard setpoints lost: holding")
            self.host.enter(t_s, Mode.HOLD)
            return
        if sp.heading is not None:
            g.yaw = sp.heading
        elif sp.heading_rate is not None:
            g.yaw = float(wrap_pi(g.yaw + sp.heading_rate * self.host.dt_s))
        if sp.direct:
            g.hold_attitude(*self._direct_attitude(sp))
            return
        target, here = sp.position, self.host.position_enu_m
        if target is None and sp.velocity is not None:
            if self.host.airframe.flies:
                g.fly_at(sp.velocity, 0.0 if sp.heading_rate is None else sp.heading_rate)
                return
            target = here + sp.velocity * 1.0  # a robot: a point a second ahead, rotate-move-stop replans to it
        if target is not None:
            if not self.host.airframe.flies:
                target = np.array([target[0], target[1], 0.0])
            g.fly(target)
            if sp.position is not None:
                g.speed = g.speed_limit()  # as PX4's position controller: at MPC_XY_VEL_MAX

    def _direct_attitude(self, sp: OffboardSetpoint) -> tuple[float, float, float]:
        """Roll, pitch and thrust for this tick of an attitude, rate or acceleration setpoint."""
        from sitl.flight import MAX_ATTITUDE_TILT_RAD

        if sp.acceleration is not None:
            return attitude_for_acceleration(sp.acceleration, float(self.host.euler_flu_rad[2]), self.host.hover_thrust)
        thrust = 0.0 if sp.thrust is None else sp.thrust  # an acceleration's is its own (above)
        if sp.tilt is not None:
            return sp.tilt[0], sp.tilt[1], thrust
        if self.guidance.action != Action.ATTITUDE:  # rates start from the attitude the vehicle has
            roll, pitch = (float(a) for a in self.host.euler_flu_rad[:2])
        else:
            roll, pitch = self.guidance.attitude[:2]
        limit, (roll_rate, pitch_rate) = MAX_ATTITUDE_TILT_RAD, sp.tilt_rates or (0.0, 0.0)
        roll = min(max(roll + roll_rate * self.host.dt_s, -limit), limit)
        pitch = min(max(pitch + pitch_rate * self.host.dt_s, -limit), limit)
        return roll, pitch, thrust

    def fresh(self, t_s: float) -> bool:
        """Whether a setpoint came within ``COM_OF_LOSS_T`` (simulated time, or the wall
        time of its client: :func:`~mission.clock.lost`)."""
        sp = self.sp
        return sp is not None and not lost(self.host.param("COM_OF_LOSS_T"), sp.t_s, self.heard_wall_s, t_s,
                                           self.host.wall_s)


def attitude_for_acceleration(accel_enu_mps2, heading_rad: float, hover_thrust: float) -> tuple[float, float, float]:
    """Roll φ_d, pitch θ_d (FLU, rad) and thrust fraction that give the acceleration
    ``accel_enu_mps2`` (3,) at heading ψ: the thrust vector is m (a + g e_z), tilted in the
    heading frame (ẍ_fwd = g θ, ÿ_left = −g φ of (5.15) at small angles, exactly here),
    its size ``hover_thrust`` (the fraction of the full collective that hovers:
    :meth:`sitl.flight.FlightController.hover_thrust`) × ‖a + g e_z‖ / g. Tilts beyond
    ``MAX_ATTITUDE_TILT_RAD`` are limited by the controller."""
    ax, ay, az = (float(a) for a in accel_enu_mps2)
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    fwd, left, up = c * ax + s * ay, c * ay - s * ax, max(G_MPS2 + az, 0.0)
    pitch = math.atan2(fwd, up)
    roll = -math.atan2(left, math.hypot(fwd, up))
    return roll, pitch, hover_thrust * math.sqrt(fwd * fwd + left * left + up * up) / G_MPS2
