"""Who may act through which link: the face's gate for links other than the ground station's.

The GCS link belongs to the ground station (signed with the fleet's key when there is one).
The API link is for scripts, and what it takes from a sender without the key depends on
its :class:`~mission.vocabulary.ApiAccess`: ``signed`` nothing but HEARTBEAT (the codec
refuses the rest), ``open`` everything, ``read-only`` only what reads (telemetry, message
intervals, parameters and missions to download: :data:`READ_ONLY_MESSAGES`,
:data:`READ_ONLY_COMMANDS`). What it refuses is dropped silently, as MAVLink signing
drops an unauthenticated command, and counted.

Whatever acts that comes in on such a link, taken or refused, is told to the ground
station on the GCS link as CONCORD_OUTSIDE_ACTION: every command taken with its answer; other
messages (setpoints, parameters, missions), and refusals, at most once per
:data:`REPORT_EVERY_S` of vehicle time per kind, with how many came since.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mission.dialect import concord as M
from mission.vocabulary import ApiAccess
from sitl.face_link import FaceLink

if TYPE_CHECKING:
    from sitl.face import Face

COMMANDS = frozenset({M.MAVLINK_MSG_ID_COMMAND_LONG, M.MAVLINK_MSG_ID_COMMAND_INT})
#: messages that only read, or shape the traffic of the link they came on
READ_ONLY_MESSAGES = frozenset({
    M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_TIMESYNC, M.MAVLINK_MSG_ID_PING, M.MAVLINK_MSG_ID_SYSTEM_TIME,
    M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST, M.MAVLINK_MSG_ID_PARAM_REQUEST_READ, M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    M.MAVLINK_MSG_ID_MISSION_REQUEST, M.MAVLINK_MSG_ID_MISSION_REQUEST_INT, M.MAVLINK_MSG_ID_MISSION_ACK,
    M.MAVLINK_MSG_ID_LOG_REQUEST_LIST, M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM, M.MAVLINK_MSG_ID_COMMAND_ACK,
})
#: commands that only read, or shape the traffic of the link they came on
READ_ONLY_COMMANDS = frozenset({
    M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAV_CMD_REQUEST_MESSAGE,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_REQUEST_PROTOCOL_VERSION, M.MAV_CMD_GET_HOME_POSITION,
    M.MAV_CMD_REQUEST_CAMERA_INFORMATION, M.MAV_CMD_REQUEST_FLIGHT_INFORMATION,
})
REPORT_EVERY_S = 1.0  #: the most often a kind of message taken, or refused, is reported (vehicle s)


def acts(msg: M.MAVLink_message) -> bool:
    """Whether a message would change what the vehicle does (anything but reading)."""
    if isinstance(msg, (M.MAVLink_command_long_message, M.MAVLink_command_int_message)):  # (COMMANDS)
        return int(msg.command) not in READ_ONLY_COMMANDS
    return msg.get_msgId() not in READ_ONLY_MESSAGES


class AccessGate:
    """The gate of a :class:`sitl.face.Face` (see the module docstring)."""

    def __init__(self, face: Face, access: ApiAccess) -> None:
        self.face, self.access = face, access
        self.refused: dict[str, int] = {}  #: message name → refused on a read-only link
        #: (link, message id, command, refused) → _Pending: what waits to be reported
        self._pending: dict[tuple[int, int, int, bool], _Pending] = {}

    def allows(self, link: FaceLink, msg: M.MAVLink_message, t_s: float) -> bool:
        """Whether the face may act on ``msg`` from ``link`` (reported either way when it acts)."""
        if link is self.face.gcs or not acts(msg) or getattr(msg, "target_system", 0) not in (0, self.face.sysid):
            return True  # (one for another system is the handler's to count and ignore)
        name = msg.get_type()
        if self.access is ApiAccess.READ_ONLY and not msg.get_signed():
            self.refused[name] = self.refused.get(name, 0) + 1
            self._note(link, msg, t_s, refused=True)
            return False
        if msg.get_msgId() not in COMMANDS:  # a command is reported with its answer
            self._note(link, msg, t_s, refused=False)
        return True

    def answered(self, link: FaceLink, msg: M.MAVLink_message, command: int, result: int, t_s: float) -> None:
        """A command from ``link`` has been answered ``result``: report it if it acts."""
        if link is not self.face.gcs and command not in READ_ONLY_COMMANDS:
            self._report(t_s, link.index, msg.get_msgId(), command, 1, msg, result, False)

    def tick(self, t_s: float) -> None:
        """Report what has waited :data:`REPORT_EVERY_S` since its kind was last reported."""
        for key, p in self._pending.items():
            if p.count and t_s - p.reported_s >= REPORT_EVERY_S:
                self._flush(t_s, key, p)

    def _note(self, link: FaceLink, msg: M.MAVLink_message, t_s: float, refused: bool) -> None:
        command = int(msg.command) if isinstance(msg, (M.MAVLink_command_long_message,
                                                       M.MAVLink_command_int_message)) else 0  # (COMMANDS)
        key = (link.index, msg.get_msgId(), command, refused)
        p = self._pending.setdefault(key, _Pending(msg))
        p.count, p.msg = p.count + 1, msg
        if t_s - p.reported_s >= REPORT_EVERY_S:
            self._flush(t_s, key, p)

    def _flush(self, t_s: float, key: tuple[int, int, int, bool], p: _Pending) -> None:
        index, mid, command, refused = key
        result = M.MAV_RESULT_DENIED if refused else M.MAV_RESULT_ACCEPTED
        self._report(t_s, index, mid, command, p.count, p.msg, result, refused)
        p.count, p.reported_s = 0, t_s

    def _report(self, t_s: float, index: int, mid: int, command: int, count: int, msg: M.MAVLink_message,
                result: int, refused: bool) -> None:
        self.face.send(self.face.gcs, M.MAVLink_concord_outside_action_message(
            int(t_s * 1000) & 0xFFFFFFFF, mid, command & 0xFFFF, min(count, 0xFFFF), index, msg.get_srcSystem(),
            msg.get_srcComponent(), result, int(msg.get_signed()), int(refused)))


class _Pending:
    """Messages of one kind from one link, not yet reported."""

    __slots__ = ("count", "reported_s", "msg")

    def __init__(self, msg: M.MAVLink_message) -> None:
        self.count = 0
        self.reported_s = -REPORT_EVERY_S
        self.msg = msg  #: the last of them (its sender, whether signed)
