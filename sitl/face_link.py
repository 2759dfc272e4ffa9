"""One link as a vehicle's MAVLink face keeps it (its codec, its stream schedule), and the
handlers the face's parts give it for the messages that come in on one.

A handler takes the message class it handles (``msg: M.MAVLink_param_set_message``, typed
by the dialect); :func:`mission.dialect.by_id` files it under that class's id in the face's
dispatch table (:data:`Handler`, over any message), which hands it only messages of that id.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from mission.dialect import concord as M
from mission.dialect.signing import SigningCodec
from sitl.link import Transport

COMPONENT = M.MAV_COMP_ID_AUTOPILOT1  #: the face's own component (its codecs')


class FaceLink:
    """One link's codec and per-link state (link ``index`` of the face, called ``name``)."""

    def __init__(self, index: int, transport: Transport, sysid: int, name: str) -> None:
        self.index, self.transport, self.name = index, transport, name
        self.codec = SigningCodec(transport, sysid, COMPONENT)
        self.codec.robust_parsing = True
        self.intervals: dict[int, float | None] = {}  #: msg id → interval s (None: off)
        self.due: dict[int, float] = {}  #: msg id → next sim time (enabled streams only)


class Targeted(Protocol):
    """A message addressed to a system and component (what :meth:`sitl.face.Face.for_us` checks)."""

    target_system: int
    target_component: int


#: what the face's dispatch table holds: (the link it came on, the message, sim time s)
Handler = Callable[[FaceLink, M.MAVLink_message, float], None]

