"""How PARAM_VALUE and PARAM_SET carry a parameter's value: PX4's bytewise encoding.

Both messages have one float32 field for the value, ``param_value``. PX4 — and so MAVSDK
and QGroundControl talking to it — put an integer type's value there *bytewise*: the
integer's little-endian bytes, zero-padded to four, read as if they were a float. Through
a Python float those bytes can change (x86 quiets a float32 signalling NaN, which is what
the int32 values −8388607 … −4194305 look like), so here the value travels as the field's
four bytes: read from the frame that brought it (:func:`carried_bytes`) and written into
the frame that sends it (:class:`ParamValue`, :class:`ParamSet`). The vehicle and the
ground station share this module.
"""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING

from mission.dialect import concord as M
from mission.dialect import frame_payload

PARAM_NAME_CHARS = 16  #: param_id, in ASCII characters
#: the integer MAV_PARAM_TYPEs carried bytewise in param_value, and their struct formats
INT_PARAM_FORMATS = {
    M.MAV_PARAM_TYPE_UINT8: "<B", M.MAV_PARAM_TYPE_INT8: "<b", M.MAV_PARAM_TYPE_UINT16: "<H",
    M.MAV_PARAM_TYPE_INT16: "<h", M.MAV_PARAM_TYPE_UINT32: "<I", M.MAV_PARAM_TYPE_INT32: "<i",
}  # fmt: skip


def param_type_name(param_type: int) -> str:
    """``INT32`` for MAV_PARAM_TYPE_INT32, and so on (the number if it is not one)."""
    entry = M.enums["MAV_PARAM_TYPE"].get(param_type)
    return entry.name.removeprefix("MAV_PARAM_TYPE_") if entry is not None else str(param_type)


def param_bytes(value: float, param_type: int) -> bytes:
    """The four bytes of param_value that carry ``value`` as a parameter of MAV_PARAM_TYPE
    ``param_type``: an integer type's value bytewise, any other type's as a float32.
    ValueError (with the reason) for a value the type cannot hold."""
    if not math.isfinite(value):
        raise ValueError(f"a parameter value must be a finite number, got {value}")
    form = INT_PARAM_FORMATS.get(param_type)
    try:
        if form is None:
            return struct.pack("<f", value)
        if value != int(value):
            raise ValueError(f"{value:g} is not a whole number")
        return struct.pack(form, int(value)).ljust(4, b"\0")
    except (struct.error, OverflowError):
        raise ValueError(f"{value:g} does not fit a parameter of type {param_type_name(param_type)}") from None


def param_from_bytes(raw: bytes, param_type: int) -> float:
    """The value the four bytes of param_value carry for MAV_PARAM_TYPE ``param_type``
    (the inverse of :func:`param_bytes`)."""
    form = INT_PARAM_FORMATS.get(param_type)
    if form is None:
        value: float = struct.unpack("<f", raw[:4])[0]  # typeshed: a tuple of Any
        return value
    return float(struct.unpack(form, raw[: struct.calcsize(form)])[0])


def carried_bytes(msg: M.MAVLink_param_value_message | M.MAVLink_param_set_message) -> bytes:
    """The four bytes of a PARAM_VALUE's or PARAM_SET's param_value (the first field on
    the wire of both), from its frame when it came in one."""
    payload = frame_payload(msg)
    if payload is None:
        return struct.pack("<f", msg.param_value)
    return payload[:4].ljust(4, b"\0")


if TYPE_CHECKING:
    _Message = M.MAVLink_message  # what _CarriedBytes is mixed into (at run time it stands on object)
else:
    _Message = object


class _CarriedBytes(_Message):
    """Packs param_value as the four bytes in :attr:`raw` instead of through a float."""

    raw: bytes

    def _pack(self, mav: M.MAVLink, crc_extra: int, payload: bytes, force_mavlink1: bool = False) -> bytes:
        return super()._pack(mav, crc_extra, self.raw + payload[4:], force_mavlink1=force_mavlink1)


class ParamValue(_CarriedBytes, M.MAVLink_param_value_message):
    """PARAM_VALUE of ``name`` whose param_value goes out as ``raw`` (see :func:`param_bytes`)."""

    def __init__(self, name: str, raw: bytes, param_type: int, count: int, index: int) -> None:
        super().__init__(name.encode("ascii"), param_from_bytes(raw, param_type), param_type, count, index)
        self.raw = raw


class ParamSet(_CarriedBytes, M.MAVLink_param_set_message):
    """PARAM_SET of ``name`` whose param_value goes out as ``raw`` (see :func:`param_bytes`)."""

    def __init__(self, target_system: int, target_component: int, name: str, raw: bytes, param_type: int) -> None:
        super().__init__(target_system, target_component, name.encode("ascii"), param_from_bytes(raw, param_type),
                         param_type)  # fmt: skip
        self.raw = raw
