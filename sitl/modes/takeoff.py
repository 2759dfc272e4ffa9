"""TAKEOFF: climb straight up to an altitude above home, then hold there, as PX4 does.

``MAV_CMD_NAV_TAKEOFF`` brings its altitude (AMSL, or NaN for ``MIS_TAKEOFF_ALT``);
entering the mode alone climbs to ``MIS_TAKEOFF_ALT``. A robot has nothing to take off
from: the command is unsupported and the mode refused.
"""

from __future__ import annotations

import math

import numpy as np

from mission.dialect import concord as mav
from mission.wire.modes import Mode
from sitl.autopilot_types import Command, Phase, Result, denied, unsupported
from sitl.modes.base import FlightMode, Host

GROUNDED = "takeoff: not applicable to a ground rover"
MIN_TAKEOFF_M = 0.1  #: a takeoff climbs at least this far above home


class TakeoffMode(FlightMode):
    """Take-off: the climb, and the altitude a NAV_TAKEOFF command asked for."""

    modes = (Mode.TAKEOFF,)

    def __init__(self, host: Host) -> None:
        super().__init__(host)
        self._asked_m: float | None = None  #: a NAV_TAKEOFF's altitude above home, for the next start

    def altitude_m(self) -> float:
        """How far above home this take-off climbs: the command's, else ``MIS_TAKEOFF_ALT``."""
        return self._asked_m if self._asked_m is not None else self.host.param("MIS_TAKEOFF_ALT")

    def command(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_NAV_TAKEOFF: check its altitude against home and the fence, then enter."""
        host = self.host
        if not host.airframe.flies:
            return unsupported(GROUNDED)
        alt = cmd.params[6]
        rel = host.param("MIS_TAKEOFF_ALT") if math.isnan(alt) else alt - host.origin.alt_m - host.home_enu_m[2]
        if rel < MIN_TAKEOFF_M:
            return denied(f"takeoff altitude {rel:.1f} m is not above home")
        here = host.position_enu_m
        problem = host.fence_problem(np.array([here[0], here[1], host.home_enu_m[2] + rel]))
        if problem is not None:
            return denied(f"takeoff: {problem}")
        if not host.armed:
            return denied("takeoff: arm first")
        if host.battery_failsafe:
            return denied("takeoff: battery failsafe")
        if host.flying:
            return denied("takeoff: already in the air")
        self._asked_m = rel
        return host.enter(t_s, Mode.TAKEOFF)

    def problem(self, mode: Mode) -> str | None:
        if not self.host.airframe.flies:
            return GROUNDED
        if self.host.flying:
            return "already in the air"
        return None

    def start(self, t_s: float, mode: Mode) -> None:
        """Begin the climb from where it is."""
        here, g = self.host.position_enu_m, self.guidance
        g.phase = Phase.TAKEOFF
        g.fly(np.array([here[0], here[1], self.host.home_enu_m[2] + self.altitude_m()]))

    def step(self, t_s: float) -> None:
        """Once there: "Takeoff complete", and HOLD at the takeoff's altitude (not wherever a
        fast climb has carried it past)."""
        g = self.guidance
        if g.phase == Phase.TAKEOFF and g.arrived():
            target = g.target.copy()
            self.host.say(mav.MAV_SEVERITY_INFO, "Takeoff complete")
            self.host.enter(t_s, Mode.HOLD)
            g.fly(target)

    def leave(self, t_s: float) -> None:
        self._asked_m = None  # the next TAKEOFF entered alone climbs to MIS_TAKEOFF_ALT
