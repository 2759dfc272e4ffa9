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
from dataclasses import dataclass
from typing import Any

import numpy as np

from mission.dialect import concord as mav
from mission.linear_agents import G_MPS2
from mission.modes import Mode
from sitl.autopilot_types import Action

PILOT_MODES = (Mode.POSITION, Mode.ALTITUDE, Mode.MANUAL)


@dataclass(frozen=True)
class Sticks:
    """One MANUAL_CONTROL, as fractions of full deflection."""

    t_s: float  #: when it arrived (simulated time)
    pitch: float = 0.0  #: x: forward +, −1…1
    roll: float = 0.0  #: y: right +, −1…1
    throttle: float = 0.5  #: z: 0…1, 0.5 centred
    yaw: float = 0.0  #: r: clockwise +, −1…1

    def beyond(self, deadzone: float) -> Sticks:
        """The sticks with each deflection inside ``deadzone`` taken as centred (the throttle's
        about 0.5, on its −1…1 scale) and the rest rescaled to start from 0 at its edge."""

        def cut(v: float) -> float:
            return 0.0 if abs(v) <= deadzone else math.copysign((abs(v) - deadzone) / (1.0 - deadzone), v)

        return Sticks(self.t_s, cut(self.pitch), cut(self.roll), 0.5 + 0.5 * cut(2.0 * self.throttle - 1.0),
                      cut(self.yaw))


CENTRED = Sticks(0.0)


class PilotModes:
    """Position, Altitude and Manual for ``ap`` (an :class:`sitl.autopilot.Autopilot`)."""

    def __init__(self, ap: Any) -> None:
        self.ap = ap
        self.sticks: Sticks | None = None  #: the last MANUAL_CONTROL

    def take(self, t_s: float, pitch: float, roll: float, throttle: float, yaw: float) -> str | None:
        """A MANUAL_CONTROL's sticks (fractions of full deflection); why not taken, or None."""
        values = (pitch, roll, throttle, yaw)
        if not all(math.isfinite(v) for v in values) or max(abs(pitch), abs(roll), abs(yaw)) > 1.0 \
                or not 0.0 <= throttle <= 1.0:
            return "sticks out of range"
        self.sticks = Sticks(t_s, *values)
        return None

    def fresh(self, t_s: float) -> Sticks | None:
        """The sticks if they came within ``COM_RC_LOSS_T``, else None."""
        s = self.sticks
        return s if s is not None and t_s - s.t_s <= self.ap._p("COM_RC_LOSS_T") else None

    def problem(self, mode: Mode) -> str | None:
        """Why ``mode`` cannot be entered now, or None."""
        if mode is Mode.POSITION:
            return None
        if not self.ap.airframe.flies:
            return "not applicable to a ground rover"
        if self.fresh(self.ap.t_s) is None:
            return "no manual control input"
        return None

    def step(self, t_s: float) -> None:
        """One control tick of the pilot's mode."""
        ap = self.ap
        if not ap.airframe.flies:
            return  # a robot's Position mode holds (its sticks are not simulated)
        sticks = self.fresh(t_s)
        if sticks is None and ap.mode is not Mode.POSITION:
            ap._say(mav.MAV_SEVERITY_WARNING, "Manual control lost: holding")
            ap._enter(t_s, Mode.HOLD)
            return
        s = (sticks or CENTRED).beyond(ap._p("MPC_HOLD_DZ"))
        heading = float(ap.vehicle.euler_flu_rad[2])
        rate = -math.radians(ap._p("MPC_MAN_Y_MAX")) * s.yaw  # clockwise stick, anticlockwise heading
        if ap.mode is Mode.MANUAL:
            ap._yaw = ap._yaw + rate * ap.dt_s
            ap._attitude = (*self._tilt(s), s.throttle)
            ap._action = Action.ATTITUDE
            return
        up = 2.0 * s.throttle - 1.0
        climb = up * (ap._p("MPC_Z_VEL_MAX_UP") if up > 0.0 else ap._p("MPC_Z_VEL_MAX_DN"))
        if ap.vehicle.on_ground and climb <= 0.0:
            ap._hold(np.array(ap.vehicle.pos_enu_m, float))  # armed on the floor until throttle up
            return
        ap._yaw = ap._yaw + rate * ap.dt_s
        if ap.mode is Mode.POSITION:
            speed = min(ap._p("MPC_VEL_MANUAL"), ap._speed_limit())
            fwd, right = s.pitch * speed, s.roll * speed
            c, n = math.cos(heading), math.sin(heading)
            ap._fly_at(np.array([fwd * c + right * n, fwd * n - right * c, climb]), rate)
            return
        # Altitude: the tilt as the acceleration whose feed-forward θ_d = ẍ_d / g (5.15) is that
        # tilt, the position loops off
        roll, pitch = self._tilt(s)
        a_fwd, a_left = G_MPS2 * pitch, -G_MPS2 * roll
        c, n = math.cos(heading), math.sin(heading)
        ap._drift(climb, (a_fwd * c - a_left * n, a_fwd * n + a_left * c), rate)

    def _tilt(self, s: Sticks) -> tuple[float, float]:
        """Roll and pitch (FLU, rad) the pitch and roll sticks ask: up to ``MPC_MAN_TILT_MAX``."""
        limit = math.radians(self.ap._p("MPC_MAN_TILT_MAX"))
        return s.roll * limit, s.pitch * limit
