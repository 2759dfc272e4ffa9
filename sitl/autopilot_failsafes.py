"""An autopilot's failsafes, as PX4's commander has them: what is watched each tick, and what it does.

- Position lost (an injected GNSS failure): a quadrotor lands, a robot holds; regained, it clears.
- Battery below ``BAT_WARN_V`` warns once; below ``BAT_FS_V`` (latched) the same as position lost.
- The height source (``EKF2_HGT_REF``) falling back, or none left, is said when it changes.
- GCS link: no GCS heartbeat for ``COM_DL_LOSS_T`` s — counted only once a GCS has been
  seen and while armed — holds, and lands after ``COM_DLL_HOLD_T`` more. The silence must
  last that long in simulated time and, when the caller passes the wall time, in wall
  time too: a client heartbeating at 1 Hz of its own time keeps the link at any speedup.
- Geofence: out of ``GF_MAX_HOR_DIST`` / above ``GF_MAX_VER_DIST`` does ``GF_ACTION`` once
  per breach (warn, hold, return, terminate or land).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from mission.clock import lost
from mission.dialect import concord as mav
from mission.wire.modes import Mode
from sitl.autopilot_types import Failsafe
from sitl.failures import OK

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

GF_THEN = {1: "warning", 2: "holding", 3: "returning", 4: "terminating", 5: "landing"}  #: GF_ACTION → what it does
GF_MODE = {2: Mode.HOLD, 3: Mode.RETURN, 5: Mode.LAND}  #: GF_ACTION → the mode it enters


class FailsafeWatch:
    """The failsafes of ``ap``: their state between ticks, and :meth:`tick`."""

    def __init__(self, ap: Autopilot) -> None:
        self.ap = ap
        self.source_said: str | None = ""  #: the height source last said (:meth:`height_source`; "": not yet)
        self._source_of: tuple = (None, None)  #: the failures and parameters it was worked out from
        self.battery_warned = False
        self.breached = False  #: out of the fence, GF_ACTION done
        self.gcs_seen_s: float | None = None  #: simulated time of the last GCS heartbeat
        self.gcs_seen_wall_s: float | None = None  #: the wall time of that heartbeat, if known
        self.link_lost_s: float | None = None

    def gcs_heartbeat(self, t_s: float, wall_s: float | None) -> None:
        """A ground station's HEARTBEAT: the link is regained if it was lost."""
        ap = self.ap
        if self.link_lost_s is not None:
            ap.say(mav.MAV_SEVERITY_INFO, "GCS link regained")
            self.link_lost_s = None
            if ap.failsafe is Failsafe.GCS_LINK:
                ap.failsafe = None
        self.gcs_seen_s, self.gcs_seen_wall_s = t_s, wall_s

    def tick(self, t_s: float, wall_s: float | None) -> None:
        """Look at everything watched, once a control tick, before the mode's step."""
        ap = self.ap
        self._height(ap)
        if ap.failures.position_lost and ap.failsafe is not Failsafe.POSITION and ap.armed:
            self._come_down(t_s, Failsafe.POSITION, "Position lost")
        elif ap.failsafe is Failsafe.POSITION and not ap.failures.position_lost:
            ap.failsafe = None
            ap.say(mav.MAV_SEVERITY_INFO, "Position regained")
        battery = ap.battery
        if battery.warning and not self.battery_warned:
            self.battery_warned = True
            ap.say(mav.MAV_SEVERITY_WARNING, f"Low battery: {battery.state.voltage_v:.1f} V")
        if battery.failsafe and ap.failsafe is not Failsafe.BATTERY and ap.armed:
            self._come_down(t_s, Failsafe.BATTERY, "Battery failsafe")
        if ap.armed and ap.airframe.flies:
            self._fence(t_s)
        if self.gcs_seen_s is not None and ap.armed:
            self._link(t_s, wall_s)

    def height_source(self) -> str | None:
        """Where the altitude comes from (the estimator's fallback): ``EKF2_HGT_REF``'s source (0 the barometer, 1 GNSS,
        the position fix) while it is healthy, else the other one, as PX4's estimator falls
        back; None with neither (a robot: "floor")."""
        ap = self.ap
        if not ap.airframe.flies:
            return "floor"
        baro, gnss = ap.failures.baro == OK, ap.failures.position == OK  # (at every control tick)
        if ap.param("EKF2_HGT_REF") == 0:
            return "barometer" if baro else "GNSS" if gnss else None
        return "GNSS" if gnss else "barometer" if baro else None

    def _height(self, ap: Autopilot) -> None:
        failures, values = ap.failures, ap.params.values  # (each replaced, not changed, when it changes)
        if failures is self._source_of[0] and values is self._source_of[1]:
            return
        self._source_of = (failures, values)
        source = self.height_source()
        if source != self.source_said:
            said, self.source_said = self.source_said, source
            if said != "":
                ap.say(mav.MAV_SEVERITY_WARNING if source is not None else mav.MAV_SEVERITY_CRITICAL,
                       f"Height source: {source}" if source is not None else "Height source: none left")

    def _link(self, t_s: float, wall_s: float | None) -> None:
        ap, seen = self.ap, self.gcs_seen_s
        assert seen is not None
        silent = lost(ap.param("COM_DL_LOSS_T"), seen, self.gcs_seen_wall_s, t_s, wall_s)
        if self.link_lost_s is None and silent:
            self.link_lost_s = t_s
            if ap.failsafe is None:
                ap.failsafe = Failsafe.GCS_LINK
                ap.say(mav.MAV_SEVERITY_CRITICAL, "GCS link lost: holding")
                if ap.mode is not Mode.LAND:
                    ap.enter(t_s, Mode.HOLD)
        since = self.link_lost_s
        if (ap.failsafe is Failsafe.GCS_LINK and ap.mode is Mode.HOLD and ap.flying and since is not None
                and t_s - since > ap.param("COM_DLL_HOLD_T")):
            ap.say(mav.MAV_SEVERITY_CRITICAL, "GCS link still lost: landing")
            ap.enter(t_s, Mode.LAND)

    def _fence(self, t_s: float) -> None:
        """PX4's geofence failsafe: ``GF_ACTION`` once per breach, until it is back inside."""
        ap = self.ap
        here, home = ap.position_enu_m, ap.home_enu_m
        far, high = ap.param("GF_MAX_HOR_DIST"), ap.param("GF_MAX_VER_DIST")
        out = (far > 0 and float(np.hypot(*(here[:2] - home[:2]))) > far) or (
            high > 0 and float(here[2] - home[2]) > high)
        if not out or not ap.flying:
            self.breached = out and self.breached
            return
        if self.breached:
            return
        self.breached = True
        action = int(ap.param("GF_ACTION"))
        then = GF_THEN.get(action)
        if then is None:
            return
        ap.say(mav.MAV_SEVERITY_CRITICAL, f"Geofence breached: {then}")
        if action == 4:
            ap.disarm(t_s, force=True, why="flight termination")
        elif action in GF_MODE:
            ap.enter(t_s, GF_MODE[action])

    def _come_down(self, t_s: float, failsafe: Failsafe, what: str) -> None:
        """Enter a failsafe that ends flying: a quadrotor lands, a robot holds."""
        ap = self.ap
        ap.failsafe = failsafe
        down = ap.airframe.come_down
        ap.say(mav.MAV_SEVERITY_CRITICAL, f"{what}: {'landing' if down is Mode.LAND else 'holding'}")
        ap.enter(t_s, down)
