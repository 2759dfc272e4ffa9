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
#: the most a link's datagram holds: an Ethernet MTU's UDP payload, so that none is fragmented
DATAGRAM_BYTES = 1472


class Outbox:
    """The frames a link's codec writes between two flushes, sent together in as
    few datagrams of at most :data:`DATAGRAM_BYTES` as they fit in (a frame is never
    split), as PX4's MAVLink module sends the messages of one of its loops: a datagram
    costs a system call, a frame only its bytes."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport
        self._frames: list[bytes] = []
        self._size = 0

    def write(self, data: bytes) -> None:
        """Queue one frame (the codec's file method)."""
        if self._size + len(data) > DATAGRAM_BYTES:
            self.flush()
        self._frames.append(bytes(data))
        self._size += len(data)

    def flush(self) -> None:
        """Send what is queued."""
        if self._frames:
            data = b"".join(self._frames)
            self._frames.clear()
            self._size = 0
            self.transport.write(data)


class FaceLink:
    """One link's codec and per-link state (link ``index`` of the face, called ``name``)."""

    def __init__(self, index: int, transport: Transport, sysid: int, name: str) -> None:
        self.index, self.transport, self.name = index, transport, name
        self.outbox = Outbox(transport)  #: what the codec writes, until the face flushes it
        self.codec = SigningCodec(self.outbox, sysid, COMPONENT)
        self.codec.robust_parsing = True
        self.intervals: dict[int, float | None] = {}  #: msg id → interval s (None: off)
        #: every stream's interval but HEARTBEAT's is this many times its own (its MAV_<index>_RATE)
        self.slow = 1.0
        self.due: dict[int, float] = {}  #: msg id → next sim time (enabled streams only)


class Targeted(Protocol):
    """A message addressed to a system and component (what :meth:`sitl.face.Face.for_us` checks)."""

    target_system: int
    target_component: int


#: what the face's dispatch table holds: (the link it came on, the message, sim time s)
Handler = Callable[[FaceLink, M.MAVLink_message, float], None]

