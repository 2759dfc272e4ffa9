"""LAND: descend where it is and disarm ``COM_DISARM_LAND`` s after touchdown (the
autopilot's land detector); a robot is on the ground already, and disarms at once."""

from __future__ import annotations

from mission.wire.modes import Mode
from sitl.modes.base import FlightMode


class LandMode(FlightMode):
    """LAND: down where it is."""

    modes = (Mode.LAND,)

    def start(self, t_s: float, mode: Mode) -> None:
        self.guidance.land()
        if not self.host.airframe.flies and self.host.armed:
            self.host.disarm(t_s, why="landed")
