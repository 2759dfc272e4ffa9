"""The face's side of the command protocol: COMMAND_LONG, COMMAND_INT and SET_MODE.

Commands for our system id (component 1 or 0; only :data:`BROADCAST_COMMANDS` may be
broadcast, as in PX4) go to ``autopilot.command`` unless the face answers them itself
(:attr:`CommandProtocol.OWN_COMMANDS`: message intervals and requests, capabilities);
every one gets a COMMAND_ACK to its sender, from the component it asked, and when not
accepted a STATUSTEXT with the reason. One for another component of this system (a
camera, a winch: a vehicle here has none) is answered UNSUPPORTED in that component's
name, so that the client does not wait out its retries.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from mission.dialect import by_id
from mission.dialect import concord as mavlink
from mission.wire.modes import Mode
from sitl.arguments import Arg, Rules, argument_problem, mavlink_id
from sitl.autopilot_types import Command, Result
from sitl.face_link import COMPONENT, FaceLink, Handler
from sitl.face_streams import DEFAULT_RATES_HZ
from sitl.missionplan import command_name

if TYPE_CHECKING:
    from sitl.face import Face

M = mavlink
#: what a command arrives in
CommandMessage = M.MAVLink_command_long_message | M.MAVLink_command_int_message
BROADCAST_COMMANDS = {M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_REQUEST_PROTOCOL_VERSION}
#: SET_MESSAGE_INTERVAL's range: at most one message per control tick of a quadrotor
#: (200 Hz), at least one per int32 of microseconds (what MESSAGE_INTERVAL can report)
MIN_INTERVAL_US, MAX_INTERVAL_US = 5000.0, float(2**31 - 1)


class CommandProtocol:
    """Commands and SET_MODE for a :class:`sitl.face.Face` (see the module docstring)."""

    def __init__(self, face: Face) -> None:
        self.face = face

    def handlers(self) -> dict[int, Handler]:
        """Message id → handler, for the face's dispatch table."""
        return dict((
            by_id(M.MAVLink_command_long_message, self._on_command_long),
            by_id(M.MAVLink_command_int_message, self._on_command_int),
            by_id(M.MAVLink_set_mode_message, self._on_set_mode),
        ))

    def _command_for_us(self, link: FaceLink, msg: CommandMessage, t_s: float) -> bool:
        """Whether to carry out a command; one for another component of this system (a
        winch, a camera: a vehicle here has none) is answered UNSUPPORTED at once, in that
        component's name, so that the client does not wait out its retries."""
        if msg.command in BROADCAST_COMMANDS and msg.target_system == 0:
            return True
        if msg.target_system == self.face.sysid and msg.target_component not in (0, COMPONENT):
            self.face.counters["not_for_us"] += 1
            part = mavlink.enums["MAV_COMPONENT"].get(msg.target_component)
            name = part.name.removeprefix("MAV_COMP_ID_") if part is not None else str(msg.target_component)
            self.answer(link, msg, msg.command, Result(M.MAV_RESULT_UNSUPPORTED, f"no {name} component here"), t_s,
                        component=msg.target_component)
            return False
        return self.face.for_us(msg)

    def _on_command_long(self, link: FaceLink, msg: M.MAVLink_command_long_message, t_s: float) -> None:
        if self._command_for_us(link, msg, t_s):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            self._command(link, msg, Command(msg.command, params), t_s)

    def _on_command_int(self, link: FaceLink, msg: M.MAVLink_command_int_message, t_s: float) -> None:
        if self._command_for_us(link, msg, t_s):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            self._command(link, msg, Command(msg.command, params, msg.frame, True), t_s)

    def _command(self, link: FaceLink, msg: CommandMessage, cmd: Command, t_s: float) -> None:
        own, rules = self.OWN_COMMANDS.get(cmd.command, (None, {}))
        try:
            if own is None:
                result = self.face.autopilot.command(t_s, cmd)
            elif (problem := argument_problem(rules, cmd.params, cmd.command, cmd.frame, cmd.is_int)) is not None:
                result = Result(M.MAV_RESULT_DENIED, f"{command_name(cmd.command)}: {problem}")
            else:
                result = own(self, link, cmd, t_s)
        except Exception as error:
            self.face.counters["handler_error"] += 1
            result = Result(M.MAV_RESULT_FAILED, f"command {cmd.command}: {type(error).__name__}: {error}")
        self.answer(link, msg, cmd.command, result, t_s)

    def answer(self, link: FaceLink, msg: M.MAVLink_message, command: int, result: Result, t_s: float,
               component: int = COMPONENT) -> None:
        """COMMAND_ACK for ``msg`` to its sender, from ``component`` (clients match an ack
        to the component they asked); the reason as a STATUSTEXT when refused."""
        ack = M.MAVLink_command_ack_message(command, result.code, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())
        codec = link.codec
        codec.srcComponent = component
        try:
            self.face.send(link, ack, always=command == M.MAV_CMD_INJECT_FAILURE)
        finally:
            codec.srcComponent = COMPONENT
        self.face.access.answered(link, msg, command, result.code, t_s)
        if result.code == M.MAV_RESULT_ACCEPTED:
            self.face.schedule.heartbeat_now(t_s)
        elif result.reason:
            severity = M.MAV_SEVERITY_INFO if result.code == M.MAV_RESULT_UNSUPPORTED else M.MAV_SEVERITY_WARNING
            self.face.complain(t_s, severity, result.reason)

    def _on_set_mode(self, link: FaceLink, msg: M.MAVLink_set_mode_message, t_s: float) -> None:
        if msg.target_system != self.face.sysid:
            self.face.counters["not_for_us"] += 1
            return
        if not msg.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            result = Result(M.MAV_RESULT_UNSUPPORTED, "SET_MODE: only PX4 custom modes are supported")
        else:
            result = self.face.autopilot.set_mode(t_s, Mode.from_custom_mode(msg.custom_mode))
        self.answer(link, msg, M.MAV_CMD_DO_SET_MODE, result, t_s)

    def _cmd_set_interval(self, link: FaceLink, cmd: Command, t_s: float) -> Result:
        mid, interval_us = int(cmd.params[0]), cmd.params[1]
        if not self.face.builders.can_build(mid):
            return Result(M.MAV_RESULT_UNSUPPORTED, f"SET_MESSAGE_INTERVAL: message {mid} not available")
        if interval_us < 0:
            rate = None
        elif interval_us == 0:
            rate = DEFAULT_RATES_HZ.get(mid, 0.0)
        else:
            rate = 1e6 / interval_us
        self.face.schedule.set_rate(link, mid, rate, t_s)
        return Result(M.MAV_RESULT_ACCEPTED)

    def _interval_us(self, link: FaceLink, mid: int) -> int:
        if not self.face.builders.can_build(mid):
            return 0
        interval = link.intervals.get(mid)
        return -1 if interval is None else int(round(interval * 1e6))

    def _cmd_get_interval(self, link: FaceLink, cmd: Command, t_s: float) -> Result:
        return self._message_interval(link, cmd.params[0])

    def _message_interval(self, link: FaceLink, which: float) -> Result:
        problem = mavlink_id("message id").problem(which)
        if problem is not None:
            return Result(M.MAV_RESULT_DENIED, f"MESSAGE_INTERVAL: {problem}")
        mid = int(which)
        self.face.send(link, M.MAVLink_message_interval_message(mid, self._interval_us(link, mid)))
        return Result(M.MAV_RESULT_ACCEPTED)

    def _cmd_request_message(self, link: FaceLink, cmd: Command, t_s: float) -> Result:
        mid = int(cmd.params[0])
        if mid == M.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            return self._message_interval(link, cmd.params[1])
        if not self.face.builders.can_build(mid):
            known = M.mavlink_map.get(mid)
            return Result(M.MAV_RESULT_UNSUPPORTED,
                          f"REQUEST_MESSAGE: {known.msgname if known else f'message {mid}'} not available")
        msg = self.face.build(mid, t_s)
        if msg is None:
            return Result(M.MAV_RESULT_FAILED, f"REQUEST_MESSAGE: no {M.mavlink_map[mid].msgname} yet")
        self.face.send(link, msg)
        return Result(M.MAV_RESULT_ACCEPTED)

    def _cmd_capabilities(self, link: FaceLink, cmd: Command, t_s: float) -> Result:
        self.face.send(link, self.face.built(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, t_s))
        return Result(M.MAV_RESULT_ACCEPTED)

    def _cmd_protocol_version(self, link: FaceLink, cmd: Command, t_s: float) -> Result:
        return Result(M.MAV_RESULT_UNSUPPORTED, "PROTOCOL_VERSION is not in this MAVLink dialect")

    #: The commands the face answers itself, each with its handler and the rules of its
    #: parameters (:mod:`sitl.arguments`); every other command goes to the autopilot.
    OWN_COMMANDS: dict[int, tuple[Callable[[CommandProtocol, FaceLink, Command, float], Result], Rules]] = {
        M.MAV_CMD_SET_MESSAGE_INTERVAL: (_cmd_set_interval, {
            1: mavlink_id("message id"),
            # not required whole: MAVSDK sends 1e6 / rate, 333333.3 µs for 3 Hz
            2: Arg("interval", MIN_INTERVAL_US, MAX_INTERVAL_US, special=(-1.0, 0.0))}),
        M.MAV_CMD_GET_MESSAGE_INTERVAL: (_cmd_get_interval, {1: mavlink_id("message id")}),
        M.MAV_CMD_REQUEST_MESSAGE: (_cmd_request_message, {1: mavlink_id("message id")}),
        M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: (_cmd_capabilities, {}),
        M.MAV_CMD_REQUEST_PROTOCOL_VERSION: (_cmd_protocol_version, {}),
    }
