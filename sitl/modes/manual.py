"""The pilot's modes, flown from MANUAL_CONTROL's sticks as PX4 flies them: Position
(POSCTL), Altitude (ALTCTL) and Manual (stabilized).

- Position: the sticks ask for velocities, forward/right up to ``MPC_VEL_MANUAL`` in the
  heading frame, up to ``MPC_Z_VEL_MAX_UP`` and down to ``MPC_Z_VEL_MAX_DN`` from the
  throttle's centre, and a yaw rate up to ``MPC_MAN_Y_MAX``; centred (within
  ``MPC_HOLD_DZ``) it holds where it is. On the floor, throttle up takes off. Without
  sticks it holds (Concord's vehicles have no RC receiver to lose).
- Altitude: the same throttle and yaw, and the pitch and roll sticks ask for a tilt up to
  ``MPC_MAN_TILT_MAX``; centred it levels and drifts, as PX4's does.
- Manual: the tilt as Altitude's, and the throttle is the collective thrust.

Sticks older than ``COM_RC_LOSS_T`` are lost: Altitude and Manual then hold ("Manual
control lost"). Landing is PX4's land detector's (:mod:`sitl.autopilot`): on the floor
with the throttle near idle, then a disarm after ``COM_DISARM_LAND``.
"""

from __future__ import annotations

import math

import numpy as np

from mission.dialect import concord as mav
from mission.maths.linear_agents import G_MPS2
from mission.wire.modes import Mode
from sitl.modes.base import CENTRED, FlightMode, Sticks

PILOT_MODES = (Mode.POSITION, Mode.ALTITUDE, Mode.MANUAL)


class PilotModes(FlightMode):
    """Position, Altitude and Manual: the sticks (:meth:`Host.sticks`) flown."""

    modes = PILOT_MODES

    def problem(self, mode: Mode) -> str | None:
        """Why ``mode`` cannot be entered now, or None."""
        if mode is Mode.POSITION:
            return None
        if not self.host.airframe.flies:
            return "not applicable to a ground rover"
        if self.host.sticks(self.host.t_s) is None:
            return "no manual control input"
        return None

    def step(self, t_s: float) -> None:
        """One control tick of the pilot's mode."""
        host, g = self.host, self.guidance
        if not host.airframe.flies:
            return  # a robot's Position mode holds (its sticks are not simulated)
        sticks = host.sticks(t_s)
        if sticks is None and host.mode is not Mode.POSITION:
            host.say(mav.MAV_SEVERITY_WARNING, "Manual control lost: holding")
            host.enter(t_s, Mode.HOLD)
            return
        s = (sticks or CENTRED).beyond(host.param("MPC_HOLD_DZ"))
        heading = float(host.euler_flu_rad[2])
        rate = -math.radians(host.param("MPC_MAN_Y_MAX")) * s.yaw  # clockwise stick, anticlockwise heading
        if host.mode is Mode.MANUAL:
            g.yaw = g.yaw + rate * host.dt_s
            g.hold_attitude(*self._tilt(s), s.throttle)
            return
        up = 2.0 * s.throttle - 1.0
        climb = up * (host.param("MPC_Z_VEL_MAX_UP") if up > 0.0 else host.param("MPC_Z_VEL_MAX_DN"))
        if host.on_ground and climb <= 0.0:
            g.hold()  # armed on the floor until throttle up
            return
        g.yaw = g.yaw + rate * host.dt_s
        if host.mode is Mode.POSITION:
            speed = min(host.param("MPC_VEL_MANUAL"), g.speed_limit())
            fwd, right = s.pitch * speed, s.roll * speed
            c, n = math.cos(heading), math.sin(heading)
            g.fly_at(np.array([fwd * c + right * n, fwd * n - right * c, climb]), rate)
            return
        # Altitude: the tilt as the acceleration whose feed-forward θ_d = ẍ_d / g (5.15) is that
        # tilt, the position loops off
        roll, pitch = self._tilt(s)
        a_fwd, a_left = G_MPS2 * pitch, -G_MPS2 * roll
        c, n = math.cos(heading), math.sin(heading)
        g.drift(climb, (a_fwd * c - a_left * n, a_fwd * n + a_left * c), rate)

    def _tilt(self, s: Sticks) -> tuple[float, float]:
        """Roll and pitch (FLU, rad) the pitch and roll sticks ask: up to ``MPC_MAN_TILT_MAX``."""
        limit = math.radians(self.host.param("MPC_MAN_TILT_MAX"))
        return s.roll * limit, s.pitch * limit
