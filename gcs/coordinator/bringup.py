"""PREPARING: the fleet brought up for a mission — every vehicle armed, the quadrotors
taken off to the mission's safety height — each command sent again every
:data:`~gcs.coordinator.common.RETRY_S` until it takes, within the stage's time-outs."""

from __future__ import annotations

import math

from gcs.coordinator.common import HOME_WAIT_S, RETRY_S, TAKEOFF_TOLERANCE_M, Agent, Link, Log, M, Timeouts
from gcs.coordinator.view import FleetView
from mission.files.missionfile import Mission
from mission.vocabulary import Kind
from mission.wire.modes import Mode


class BringUp:
    """Arming and take-off for ``vehicles`` over ``link``, their states read from ``view``."""

    def __init__(self, mission: Mission, link: Link, view: FleetView, vehicles: dict[int, Agent],
                 timeouts: Timeouts, log: Log) -> None:
        self.mission, self.link, self.view, self.vehicles = mission, link, view, vehicles
        self.timeouts, self.log = timeouts, log
        self.takeoff_started: float | None = None  #: when the first quadrotor armed
        self.takeoff_s: float | None = None  #: mission seconds from then until every vehicle was up

    def _up(self, v: Agent) -> bool:
        """Armed, and for a quadrotor at its safety height (done climbing)."""
        vs = self.view.state(v.sysid)
        if vs is None or not getattr(vs, "armed", False):
            return False
        if v.kind == Kind.ROVER:
            return True
        if getattr(vs, "mode", None) is Mode.TAKEOFF:
            return False
        height, z = self.mission.protocol.safety_height_m, self.view.z(v.sysid)
        if v.home_amsl_m is None:  # took off to its own MIS_TAKEOFF_ALT: high enough will do
            return z >= height - TAKEOFF_TOLERANCE_M
        return abs(z - height) <= TAKEOFF_TOLERANCE_M

    def step(self, now: float, since: float) -> str | bool:
        """Send what is due (arm, take off, again every RETRY_S until it takes); True once
        every vehicle is armed and every quadrotor up, a failure's text when one will not
        be (given ``since``, when the stage began), else False."""
        height = self.mission.protocol.safety_height_m
        waiting = []
        for v in self.vehicles.values():
            vs = self.view.state(v.sysid)
            if vs is None:
                waiting.append((v, "not heard from"))
                continue
            if not getattr(vs, "armed", False):
                if v.armed_at is not None:
                    return (f"prepare: vehicle {v.sysid} ({v.kind}) disarmed while preparing "
                            f"({v.why(M.MAV_CMD_COMPONENT_ARM_DISARM)})")
                if v.due("arm", now):
                    self.link.command(v.sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                waiting.append((v, "arming"))
                continue
            if v.armed_at is None:
                v.armed_at = now
                if v.kind == Kind.QUAD and self.takeoff_started is None:
                    self.takeoff_started = now
            if self._up(v):
                continue
            if now - v.armed_at > self.timeouts.takeoff_s:
                return (f"prepare: quadrotor {v.sysid} did not reach its safety height {height:g} m "
                        f"within {self.timeouts.takeoff_s:g} s (at {self.view.z(v.sysid):.2f} m; "
                        f"{v.why(M.MAV_CMD_NAV_TAKEOFF)})")
            climbing = getattr(vs, "mode", None) is Mode.TAKEOFF
            # wait a little for HOME_POSITION (asked for at prepare), but not so long that
            # the vehicle disarms for not taking off (COM_DISARM_PRFLT, 10 s)
            if v.home_amsl_m is None and now - v.armed_at < min(RETRY_S, HOME_WAIT_S):
                waiting.append((v, "taking off"))
                continue
            if not climbing and v.due("takeoff", now):
                if v.home_amsl_m is None:
                    if "no home" not in v.sent:
                        v.sent["no home"] = now
                        self.log(now, "warning", f"quadrotor {v.sysid}: no HOME_POSITION yet; taking off to "
                                  "its MIS_TAKEOFF_ALT, CONSENSUS then flies it at the safety height", v.sysid)
                    alt = math.nan
                else:
                    alt = v.home_amsl_m + height
                self.link.command(v.sysid, M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, alt)
            waiting.append((v, "taking off"))
        if not waiting:
            if self.takeoff_started is not None:
                self.takeoff_s = now - self.takeoff_started
            return True
        unarmed = [(v, why) for v, why in waiting if why in ("not heard from", "arming")]
        if unarmed and now - since > self.timeouts.arm_s:
            v, why = unarmed[0]
            detail = "never heard from" if why == "not heard from" else v.why(M.MAV_CMD_COMPONENT_ARM_DISARM)
            others = f" (and {len(unarmed) - 1} more)" if len(unarmed) > 1 else ""
            return (f"prepare: vehicle {v.sysid} ({v.kind}) not armed within {self.timeouts.arm_s:g} s: "
                    f"{detail}{others}")
        return False
