"""TAKEOFF: climb straight up to an altitude above home, then hold there, as PX4 does.

``MAV_CMD_NAV_TAKEOFF`` brings its altitude (AMSL, or NaN for ``MIS_TAKEOFF_ALT``);
entering the mode alone climbs to ``MIS_TAKEOFF_ALT``. A robot has nothing to take off
from: the command is unsupported and the mode refused.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mission.dialect import concord as mav
from mission.modes import Mode
from sitl.autopilot_types import Command, Phase, Result, denied, unsupported

GROUNDED = "takeoff: not applicable to a ground rover"
MIN_TAKEOFF_M = 0.1  #: a takeoff climbs at least this far above home


class TakeoffMode:
    """Take-off for ``ap`` (an :class:`sitl.autopilot.Autopilot`): where it climbs to."""

    def __init__(self, ap: Any) -> None:
        self.ap = ap
        self.altitude_m = self.default_altitude()  #: above home, m

    def default_altitude(self) -> float:
        """``MIS_TAKEOFF_ALT`` (0 for a robot, which has no such parameter)."""
        return self.ap._p("MIS_TAKEOFF_ALT") if self.ap.airframe.flies else 0.0

    def command(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_NAV_TAKEOFF: check its altitude against home and the fence, then enter."""
        ap = self.ap
        if not ap.airframe.flies:
            return unsupported(GROUNDED)
        alt = cmd.params[6]
        rel = ap._p("MIS_TAKEOFF_ALT") if math.isnan(alt) else alt - ap.origin.alt_m - ap.home_enu_m[2]
        if rel < MIN_TAKEOFF_M:
            return denied(f"takeoff altitude {rel:.1f} m is not above home")
        here = np.array(ap.vehicle.pos_enu_m, float)
        problem = ap._fence_problem(np.array([here[0], here[1], ap.home_enu_m[2] + rel]))
        if problem is not None:
            return denied(f"takeoff: {problem}")
        if not ap.armed:
            return denied("takeoff: arm first")
        if ap.battery.failsafe:
            return denied("takeoff: battery failsafe")
        if ap.flying:
            return denied("takeoff: already in the air")
        self.altitude_m = rel
        return ap._enter(t_s, Mode.TAKEOFF)

    def problem(self) -> str | None:
        """Why the mode cannot be entered now, or None."""
        if not self.ap.airframe.flies:
            return GROUNDED
        if self.ap.flying:
            return "already in the air"
        return None

    def start(self, here: np.ndarray) -> None:
        """Begin the climb from ``here``."""
        ap = self.ap
        ap._phase = Phase.TAKEOFF
        ap._fly(np.array([here[0], here[1], ap.home_enu_m[2] + self.altitude_m]))

    def step(self, t_s: float) -> None:
        """Once there: "Takeoff complete", and HOLD at the takeoff's altitude (not wherever a
        fast climb has carried it past)."""
        ap = self.ap
        if ap._phase == Phase.TAKEOFF and ap._arrived():
            target = ap._target.copy()
            ap._say(mav.MAV_SEVERITY_INFO, "Takeoff complete")
            ap._enter(t_s, Mode.HOLD)
            ap._fly(target)
