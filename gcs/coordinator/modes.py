"""The modes the coordinator asks of the vehicles: each change is sent over the link and
sent again every :data:`~gcs.coordinator.common.RETRY_S` until the vehicle's HEARTBEAT
shows it (at most :data:`~gcs.coordinator.common.MAX_ATTEMPTS` times, then a warning);
and the landings it has put off (an aborted quadrotor lands once it has hovered)."""

from __future__ import annotations

import math

from gcs.coordinator.common import MAX_ATTEMPTS, RETRY_S, Agent, Link, Log, M
from gcs.coordinator.view import FleetView
from mission.wire.modes import Mode


class Modes:
    """The mode changes asked of ``vehicles`` over ``link``, their modes read from ``view``."""

    def __init__(self, link: Link, view: FleetView, vehicles: dict[int, Agent], log: Log) -> None:
        self.link, self.view, self.vehicles, self.log = link, view, vehicles, log

    def ask(self, v: Agent, mode: Mode, now: float) -> None:
        """Ask ``v`` for ``mode`` now (and again until it shows it)."""
        self.link.set_mode(v.sysid, mode)
        v.want_mode, v.mode_attempts = mode, 1
        v.sent["mode"] = now

    def step(self, now: float) -> None:
        """Land the quadrotors whose landing is due, and send again each mode change that
        has not shown in its vehicle's HEARTBEAT for RETRY_S."""
        for v in self.vehicles.values():
            if v.land_at is not None and now >= v.land_at:
                v.land_at = None
                if not v.lost:
                    self.ask(v, Mode.LAND, now)
                    self.log(now, "info", f"quadrotor {v.sysid} lands", v.sysid)
            if v.want_mode is None or v.lost:
                continue
            vs = self.view.state(v.sysid)
            if vs is not None and getattr(vs, "mode", None) is v.want_mode:
                v.want_mode = None
                continue
            if now - v.sent.get("mode", -math.inf) < RETRY_S:
                continue
            if v.mode_attempts >= MAX_ATTEMPTS:
                self.log(now, "warning", f"vehicle {v.sysid} did not switch to {v.want_mode.label} "
                         f"({v.why(M.MAV_CMD_DO_SET_MODE)})", v.sysid)
                v.want_mode = None
                continue
            self.link.set_mode(v.sysid, v.want_mode)
            v.mode_attempts += 1
            v.sent["mode"] = now
