"""RETURN: return to launch, as PX4's RTL flies it.

A quadrotor climbs to ``RTL_RETURN_ALT`` above home (or stays higher), flies home at that
altitude and lands there (on the ground already, it just lands and disarms); a robot
drives home and stops ("Returned home"). The same steps serve a mission's
RETURN_TO_LAUNCH item.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mission.dialect import concord as mav
from sitl.autopilot_types import Action, Phase


class ReturnMode:
    """Return-to-launch for ``ap`` (an :class:`sitl.autopilot.Autopilot`); its step is the
    autopilot's phase (:class:`~sitl.autopilot_types.Phase`)."""

    def __init__(self, ap: Any) -> None:
        self.ap = ap

    def start(self) -> None:
        """Begin: climb first (a robot: drive home)."""
        self.ap._phase = Phase.CLIMB

    def step(self, t_s: float) -> bool:
        """One tick of return-to-launch; True once it is home and down (or stopped)."""
        ap = self.ap
        here = np.array(ap.vehicle.pos_enu_m, float)
        if not ap.airframe.flies:
            if ap._phase == Phase.CLIMB:
                ap._phase = Phase.RETURN
                ap._fly(ap.home_enu_m)
            if ap._phase == Phase.RETURN and ap._arrived():
                ap._phase = Phase.HOME
                ap._action = Action.IDLE
                ap._say(mav.MAV_SEVERITY_INFO, "Returned home")
            return ap._phase == Phase.HOME
        if ap._phase == Phase.CLIMB:
            if not ap.flying and ap._action != Action.FLY:
                ap._phase = Phase.LAND  # on the ground at RTL: nothing to climb to, land (disarm)
                ap._land(here)
                return False
            alt = max(here[2], ap.home_enu_m[2] + ap._p("RTL_RETURN_ALT"))
            ap._phase = Phase.CLIMBING
            ap._fly(np.array([here[0], here[1], alt]))
        if ap._phase == Phase.CLIMBING and ap._arrived():
            ap._phase = Phase.RETURN
            ap._fly(np.array([ap.home_enu_m[0], ap.home_enu_m[1], ap._target[2]]))
        if ap._phase == Phase.RETURN and ap._arrived():
            ap._phase = Phase.LAND
            ap._land(ap._target)
        return ap._phase == Phase.LAND and not ap.armed
