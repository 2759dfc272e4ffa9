"""The CONCORD_SETUPs a mission gives its vehicles, each sent again every
:data:`~gcs.coordinator.common.RETRY_S` until the vehicle's CONCORD_STATUS confirms it:
the mission's, to every vehicle when it starts (until each says READY, within the stage's
time-out) and again to one that rejoins without it; and the end-of-mission one (protocol 0,
done or aborted) when it ends."""

from __future__ import annotations

from gcs.coordinator.common import STATUS_NAMES, Agent, Link, Log, M, Timeouts
from gcs.coordinator.modes import Modes
from mission.dialect.consensus import MissionEnd, MissionSetup
from mission.files.missionfile import Mission
from mission.protocols import protocol_id
from mission.wire.modes import Mode


class Setups:
    """The setups of mission ``mission_id`` for ``vehicles``, sent over ``link`` (a
    vehicle given a new setup while in CONSENSUS is switched out and back in by ``modes``)."""

    def __init__(self, mission: Mission, mission_id: int, link: Link, vehicles: dict[int, Agent],
                 modes: Modes, timeouts: Timeouts, log: Log) -> None:
        self.mission, self.mission_id, self.link, self.vehicles = mission, mission_id, link, vehicles
        self.modes, self.timeouts, self.log = modes, timeouts, log
        self.sent = False  #: the mission's setups have been sent (so an end must tell the vehicles)

    def message(self, v: Agent) -> M.MAVLink_concord_setup_message:
        """The mission's CONCORD_SETUP for ``v``: its own parameters p_i and t_0^i."""
        m, protocol = self.mission, self.mission.protocol
        return MissionSetup(
            v.sysid, self.mission_id, protocol_id(protocol.name), len(m.agents),
            start_offset_s=float(m.agent(v.sysid).start_s), rotate_speed_mps=float(protocol.rotate_speed()),
            safety_height_m=float(protocol.safety_height_m),
            parameters=tuple(float(c) for c in protocol.agent_parameters(m, v.index)),
            agent=v.sysid).message()  # (the station names a vehicle by its agent id: mission.wire.networks)

    def loaded(self, v: Agent) -> bool:
        """Its last status is for this mission and says READY (or later)."""
        s = v.status
        return s is not None and s.mission_id == self.mission_id and s.state != M.CONCORD_STATE_IDLE

    # --- the start -----------------------------------------------------------------------------

    def begin(self) -> None:
        """The start: every vehicle is to be given the mission from now on."""
        self.sent = True
        for v in self.vehicles.values():
            v.sent.pop("setup", None)

    def step_start(self, now: float, since: float) -> str | bool:
        """Send the setups that are due; True once every vehicle says READY for this mission,
        a failure's text when one has not within the time-out (given ``since``, the
        time the stage began), else False."""
        waiting = []
        for v in self.vehicles.values():
            if self.loaded(v) and v.status is not None and v.status.state == M.CONCORD_STATE_READY:
                continue
            waiting.append(v)
            if v.due("setup", now):
                self.link.send(v.sysid, self.message(v))
        if not waiting:
            return True
        if now - since > self.timeouts.ready_s:
            v = waiting[0]
            said = STATUS_NAMES.get(v.status.state, "?") if v.status is not None else "no CONCORD_STATUS"
            if v.status is not None and v.status.mission_id != self.mission_id:
                said += f" for mission {v.status.mission_id}"
            return (f"start: vehicle {v.sysid} ({v.kind}) not READY within "
                    f"{self.timeouts.ready_s:g} s ({said}; {v.why()})")
        return False

    # --- a vehicle that rejoins ----------------------------------------------------------------

    def rejoin(self, v: Agent) -> None:
        """``v`` is heard again: it is to be given the mission again if it lost it."""
        s = v.status
        if s is None or s.mission_id != self.mission_id or s.state in (M.CONCORD_STATE_IDLE,):
            v.need_setup = True
            v.sent.pop("setup", None)

    def step_rejoined(self, now: float, present: list[Agent], running: bool) -> None:
        """Send the setups due to the vehicles that rejoined without the mission; one that
        has loaded it since is switched out of CONSENSUS and back in to start it (if the
        mission is ``running``)."""
        for v in present:
            if v.need_setup:
                if self.loaded(v):
                    v.need_setup = False
                    if running:
                        self.modes.ask(v, Mode.HOLD, now)  # out and back in to start the new setup
                        self.modes.ask(v, Mode.CONSENSUS, now)
                elif v.due("setup", now):
                    self.link.send(v.sysid, self.message(v))

    # --- the end -------------------------------------------------------------------------------

    def end(self, final: int | None) -> None:
        """The mission ended: no vehicle is to be given it again; with ``final`` (a
        CONCORD_STATE, DONE or ABORTED), each is to be given the end-of-mission setup."""
        for v in self.vehicles.values():
            v.need_setup = False
            if final is not None:
                v.ended = final
                v.sent.pop("end", None)

    def step_ends(self, now: float) -> None:
        """Send the end-of-mission setups that are due, until each vehicle's status shows
        it (a warning for one that has not within the time-out)."""
        for v in self.vehicles.values():
            if v.ended is None or v.lost:
                continue
            s = v.status
            if s is not None and s.mission_id == self.mission_id and s.state == v.ended:
                v.ended = None
                continue
            if v.due("end", now):
                self.link.send(v.sysid, MissionEnd(v.sysid, self.mission_id, v.ended == M.CONCORD_STATE_DONE).message())
                v.sent.setdefault("end since", now)
                if now - v.sent["end since"] > self.timeouts.ready_s:
                    self.log(now, "warning", f"vehicle {v.sysid} did not confirm the end of the mission", v.sysid)
                    v.ended = None
