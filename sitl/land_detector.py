"""PX4's land detector for a quadrotor: landed, in every mode, and the disarms it brings.

Landed is a touchdown while landing, or — in any other mode, once it has flown — resting
on the floor with the motors below :data:`LANDED_THROTTLE`. Landed for
``COM_DISARM_LAND`` s disarms ("landed"); armed on the floor without taking off for
``COM_DISARM_PRFLT`` s disarms too ("no takeoff").
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mission.dialect import concord as mav
from mission.wire.modes import Mode
from sitl.autopilot_types import Action, ItemReached

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

LANDED_THROTTLE = 0.15  #: below this share of the motors' range, a quad on the floor has landed (hover ≈ 0.57)


class LandDetector:
    """Whether ``ap``'s quadrotor has taken off and landed since it armed."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self.took_off = False
        self.touchdown_s: float | None = None  #: when it came to rest on the floor (a landing counts from its start)
        self.armed_s = 0.0
        self._landing = False  #: the action was LAND last tick

    def armed(self, t_s: float) -> None:
        """The vehicle has just armed: nothing flown yet, no touchdown."""
        self.took_off, self.armed_s, self.touchdown_s, self._landing = False, t_s, None, False

    def after_step(self, t_s: float) -> None:
        """Look at the vehicle once it has moved this tick (armed, a quadrotor)."""
        ap, g = self.ap, self.ap.guidance
        v = ap.vehicle
        if not v.on_ground:
            self.took_off = True
        landing = g.action == Action.LAND
        if landing and not self._landing:
            self.touchdown_s = None  # a landing begun now is timed from its own touchdown
        self._landing = landing
        if landing:
            landed = v.touched_down
        else:
            landed = self.took_off and v.on_ground and v.throttle < LANDED_THROTTLE
            if not landed:
                self.touchdown_s = None
        if landed:
            if self.touchdown_s is None:
                self.touchdown_s = t_s
                ap.say(mav.MAV_SEVERITY_INFO, "Landing detected")
            if t_s - self.touchdown_s >= ap.param("COM_DISARM_LAND"):
                ap.disarm(t_s, why="landed")
                if ap.mode is Mode.MISSION and ap.mission.state == mav.MISSION_STATE_ACTIVE:
                    ap.emit(ItemReached(ap.mission.seq))  # a mission that ended with the landing is complete
                    ap.mission.finish()
        wait = ap.param("COM_DISARM_PRFLT")
        if ap.armed and not self.took_off and g.action == Action.IDLE and wait > 0 and t_s - self.armed_s > wait:
            ap.disarm(t_s, why="no takeoff")
