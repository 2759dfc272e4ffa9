"""The Concord MAVLink dialect: common.xml plus the consensus messages (ids 44000–44099).

``concord.xml`` is the definition; ``concord.py`` is generated from it by
``python -m mission.dialect.generate`` and committed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar, cast

if TYPE_CHECKING:
    from mission.dialect.concord import MAVLink_message

_Message = TypeVar("_Message", bound="MAVLink_message")
_Decoded = TypeVar("_Decoded")
_Context = TypeVar("_Context")


def frame_payload(msg: object) -> bytes | None:
    """A message's payload as it came in its frame (MAVLink 2 may have cut its trailing
    zeros), or None for a message not decoded from a frame."""
    buf = getattr(msg, "_msgbuf", None)
    if buf is None or len(buf) <= 3:
        return None
    header = 10 if buf[0] == 0xFD else 6
    return bytes(buf[header : header + buf[1]])


def by_name(message: type[_Message],
            check: Callable[[_Message], _Decoded]) -> tuple[str, Callable[[MAVLink_message], _Decoded]]:
    """``(name, check)``, an entry of a table that decodes messages told by their type name:
    ``check`` takes the dialect's class of that name."""
    # cast: the table is looked up by a message's own name, which the codec decodes into this class
    return message.msgname, cast("Callable[[MAVLink_message], _Decoded]", check)


def by_id(message: type[_Message], handler: Callable[[_Context, _Message, float], None],
          ) -> tuple[int, Callable[[_Context, MAVLink_message, float], None]]:
    """``(id, handler)``, an entry of a dispatch table that hands each message, told by its id,
    to the handler of its class: ``handler(context, msg, t_s)`` takes the dialect's class."""
    # cast: the table is looked up by a message's own id, which the codec decodes into this class
    return message.id, cast("Callable[[_Context, MAVLink_message, float], None]", handler)
