"""The face's side of the parameter protocol, served from ``autopilot.params``.

As PX4 speaks it: INT32 values carried bytewise in the float of PARAM_VALUE / PARAM_SET
(:mod:`mission.wire.param_encoding`); messages must name our system id (component 1 or 0).

- PARAM_REQUEST_LIST: every PARAM_VALUE (with param_count and param_index) on that
  link, :data:`PARAM_BURST` per tick, so a list never delays a control step.
- PARAM_REQUEST_READ by name (param_index −1) or by index; a parameter we do not have
  gets no answer (PX4's behaviour; MAVSDK then times out with an error).
- PARAM_SET: the stored value is echoed as PARAM_VALUE on every link (the change is news
  to every client), and a value that changed is sent on every link once more at the next
  tick, as PX4 announces a changed parameter after its echo (MAVSDK's plugins that watch a
  parameter, such as Failure's SYS_FAILURE_EN, hear of it only from that second one).
  An unknown name gets no PARAM_VALUE but a STATUSTEXT; a value the parameter cannot take
  gets the unchanged value and a STATUSTEXT. A PARAM_SET whose
  param_type is REAL32 for an INT32 parameter is read as a plain number (what pymavlink's
  ``param_set_send`` sends by default); otherwise INT32 values are decoded bytewise.
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

from mission.dialect import by_id
from mission.dialect import concord as mavlink
from mission.wire.param_encoding import ParamValue, carried_bytes
from sitl.face_link import FaceLink, Handler
from sitl.params import INT32, REAL32, ParamError

if TYPE_CHECKING:
    from sitl.face import Face

M = mavlink
PARAM_BURST = 4  #: PARAM_VALUEs per link per tick while answering PARAM_REQUEST_LIST


def _text(value: str | bytes) -> str:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return str(value).split("\0", 1)[0]


class ParamProtocol:
    """Parameter list, read and set for a :class:`sitl.face.Face` (see the module docstring)."""

    def __init__(self, face: Face) -> None:
        self.face = face
        self.queues: list[deque[int]] = [deque() for _ in face.links]  #: indices still to send, per link

    def handlers(self) -> dict[int, Handler]:
        """Message id → handler, for the face's dispatch table."""
        return dict((
            by_id(M.MAVLink_param_request_list_message, self._on_request_list),
            by_id(M.MAVLink_param_request_read_message, self._on_request_read),
            by_id(M.MAVLink_param_set_message, self._on_set),
        ))

    def value(self, name: str) -> ParamValue:
        """PARAM_VALUE of parameter ``name``."""
        params = self.face.autopilot.params
        raw, kind = params.carried(name)
        return ParamValue(name, raw, kind, len(params), params.index(name))

    def tick(self, t_s: float) -> bool:
        """Send the next few PARAM_VALUEs of each list; True while some are left."""
        params = self.face.autopilot.params
        left = False
        for link, queue in zip(self.face.links, self.queues):
            for _ in range(PARAM_BURST):
                if not queue:
                    break
                index = queue.popleft()
                if index < len(params):
                    self.face.send(link, self.value(params.name_at(index)))
            left = left or bool(queue)
        return left

    def _on_request_list(self, link: FaceLink, msg: M.MAVLink_param_request_list_message, t_s: float) -> None:
        if self.face.for_us(msg):
            self.queues[link.index] = deque(range(len(self.face.autopilot.params)))
            self.face.wake()

    def _on_request_read(self, link: FaceLink, msg: M.MAVLink_param_request_read_message, t_s: float) -> None:
        if not self.face.for_us(msg):
            return
        params = self.face.autopilot.params
        try:
            name = _text(msg.param_id) if msg.param_index < 0 else params.name_at(msg.param_index)
            params.index(name)
        except ParamError:
            self.face.counters["unhandled"] += 1
            return
        self.face.send(link, self.value(name))

    def _on_set(self, link: FaceLink, msg: M.MAVLink_param_set_message, t_s: float) -> None:
        face = self.face
        if not face.for_us(msg):
            return
        params = face.autopilot.params
        name = _text(msg.param_id)
        definition = params.definitions.get(name)
        if definition is None:
            face.complain(t_s, M.MAV_SEVERITY_WARNING, f"Parameter {name!r} does not exist")
            return
        before = params.values.get(name)
        try:
            if definition.kind == INT32 and msg.param_type == REAL32:
                params.set(name, msg.param_value)
            else:
                params.set_carried(name, carried_bytes(msg))
        except ParamError as error:
            face.complain(t_s, M.MAV_SEVERITY_WARNING, str(error))
        except OSError as error:
            face.complain(t_s, M.MAV_SEVERITY_ERROR, f"Parameter {name} not saved: {error.strerror or error}")
        face.send_all(self.value(name))
        if params.values.get(name) != before:  # and again at the next tick, as PX4 announces a change
            for queue in self.queues:
                queue.append(params.index(name))
            face.wake()
