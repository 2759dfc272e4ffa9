"""What the vehicles tell the coordinator: their consensus messages, checked by the
dialect's codec (a CONCORD_STATUS is kept, and its change of state logged once the mission
has started; a CONCORD_STATE_VECTOR is handed on to the protocol's part), the commands they
refuse, their STATUSTEXTs (a warning or worse goes to the log), their home altitude, and
what they took, or refused, from a link other than ours (CONCORD_OUTSIDE_ACTION)."""

from __future__ import annotations

from typing import cast

from gcs.coordinator.clock import MissionClock
from gcs.coordinator.common import RESULT_NAMES, STATUS_NAMES, Agent, Log, M
from mission.command_line import Record
from mission.dialect import consensus as consensus_messages
from mission.dialect.consensus import StateVector, Status

OUTSIDE_KEPT = 200  #: CONCORD_OUTSIDE_ACTION reports kept for the record (all are counted)


class Reports:
    """The vehicles' reports about mission ``mission_id``, logged through ``log``; ``clock``
    is the mission clock."""

    def __init__(self, mission_id: int, clock: MissionClock, log: Log) -> None:
        self.mission_id, self.clock, self.log = mission_id, clock, log
        self.bad_messages = 0  #: CONCORD_STATUS and CONCORD_STATE_VECTOR refused for a field (the first is logged)
        #: what the vehicles took, or refused, that acts from a link other than ours (CONCORD_OUTSIDE_ACTION),
        #: the first :data:`OUTSIDE_KEPT` of them; :attr:`outside_counts` counts them all
        self.outside: list[Record] = []
        self.outside_counts = {"taken": 0, "refused": 0}

    def take(self, v: Agent, msg: M.MAVLink_message, now: float, started: bool) -> StateVector | None:
        """A message from ``v``'s vehicle (one of those above; others are ignored), ``started``
        whether the mission has (its statuses are logged from then on); a state vector to
        hand on to the protocol's part, else None."""
        kind = msg.get_type() if hasattr(msg, "get_type") else type(msg).__name__
        if kind in ("CONCORD_STATUS", "CONCORD_STATE_VECTOR"):
            try:
                item = consensus_messages.decode(msg)
            except consensus_messages.ConsensusMessageError as error:
                self.bad_messages += 1
                if self.bad_messages == 1:
                    self.log(now, "warning", f"vehicle {v.sysid}: {kind} refused: {error}", v.sysid)
                return None
            if isinstance(item, Status):
                self._status(v, item, now, started)
            return item if isinstance(item, StateVector) else None
        if kind == "COMMAND_ACK":
            result = int(getattr(msg, "result", M.MAV_RESULT_ACCEPTED))
            if result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
                name = RESULT_NAMES.get(result, str(result))
                command = int(getattr(msg, "command", -1))
                v.refusals[command] = name
                self.log(now, "warning", f"vehicle {v.sysid} refused command {command}: {name}", v.sysid)
        elif kind == "STATUSTEXT":
            text = getattr(msg, "text", "")
            text = text.decode("utf-8", "replace") if isinstance(text, (bytes, bytearray)) else str(text)
            text = text.rstrip("\x00")
            if text:
                v.last_text = text
                if int(getattr(msg, "severity", 6)) <= M.MAV_SEVERITY_WARNING:
                    self.log(now, "warning", f"vehicle {v.sysid}: {text}", v.sysid)
        elif kind == "HOME_POSITION":
            alt = getattr(msg, "altitude", None)
            if alt is not None:
                v.home_amsl_m = float(alt) / 1000.0
        elif kind == "CONCORD_OUTSIDE_ACTION":
            self._outside(v, cast(M.MAVLink_concord_outside_action_message, msg), now)  # cast: told by its name
        return None

    def _status(self, v: Agent, status: Status, now: float, started: bool) -> None:
        """Keep ``v``'s status; a change of state in this mission is logged once it has ``started``."""
        old, v.status = v.status, status
        ours = status.mission_id == self.mission_id
        if ours and (old is None or old.mission_id != status.mission_id or old.state != status.state):
            if started:
                self.log(now, "info", f"vehicle {v.sysid}: {STATUS_NAMES.get(status.state, status.state)}", v.sysid)

    def _outside(self, v: Agent, msg: M.MAVLink_concord_outside_action_message, now: float) -> None:
        """A vehicle took, or refused, something that acts from a link other than ours: log and record it."""
        refused, count = bool(msg.refused), max(1, int(msg.count))
        self.outside_counts["refused" if refused else "taken"] += count
        known = M.mavlink_map.get(int(msg.message_id))
        what = known.msgname if known is not None else f"message {msg.message_id}"
        if msg.command:
            entry = M.enums["MAV_CMD"].get(int(msg.command))
            what = entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {msg.command}"
        link = "its API link" if msg.link == 1 else f"its link {msg.link}"
        sender = f"system {msg.source_system}, component {msg.source_component}, " + (
            "signed" if msg.signed else "unsigned")
        times = f"{count} × " if count > 1 else ""
        if refused:
            text = (f"vehicle {v.sysid}: refused {times}{what} from {link} ({sender}): the API links are read-only "
                    "during the mission (concord up --open-api opens them)")
        else:
            result = RESULT_NAMES.get(int(msg.result), str(msg.result))
            text = f"vehicle {v.sysid} took {times}{what} from {link} ({sender}): {result}"
        self.log(now, "warning", text, v.sysid)
        if len(self.outside) < OUTSIDE_KEPT:
            self.outside.append({"sysid": v.sysid, "t_s": self.clock.time(now), "what": what, "link": int(msg.link),
                                 "source": [int(msg.source_system), int(msg.source_component)],
                                 "signed": bool(msg.signed), "refused": refused, "count": count,
                                 "result": RESULT_NAMES.get(int(msg.result), str(msg.result))})
