"""The commands a ground station sends one vehicle, as MAVLink's command and parameter
protocols and PX4 expect them (a part of :class:`gcs.link.GcsLink`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mission.dialect import concord as mavlink
from mission.wire.modes import Mode
from mission.wire.param_encoding import PARAM_NAME_CHARS, ParamSet, param_bytes

if TYPE_CHECKING:
    from gcs.link.vehicles import LinkStats

M = mavlink
AUTOPILOT_COMPONENT = 1  #: MAV_COMP_ID_AUTOPILOT1: where commands go


class Commands:
    """COMMAND_LONGs, modes and parameters to one vehicle, over the link's :meth:`send`."""

    if TYPE_CHECKING:  # the link's own
        stats: dict[int, LinkStats]

        def send(self, sysid: int, msg: M.MAVLink_message, *, now: float | None = None) -> bool: ...

    def command(self, sysid: int, command_id: int, *params: float, confirmation: int = 0,
                component: int = AUTOPILOT_COMPONENT) -> bool:
        """COMMAND_LONG ``command_id`` with ``params`` (up to 7; the rest 0) to vehicle
        ``sysid``'s component 1. The COMMAND_ACK comes back through :meth:`poll`;
        resending with ``confirmation`` + 1 when none comes is the caller's (MAVLink's
        command protocol). False if not sent (see :meth:`send`)."""
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG has 7 parameters, got {len(params)}")
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        msg = M.MAVLink_command_long_message(sysid, component, int(command_id), int(confirmation) & 0xFF, *p)
        return self.send(sysid, msg)

    def set_mode(self, sysid: int, mode: Mode) -> bool:
        """DO_SET_MODE to PX4 mode ``mode`` (p1 = custom mode enabled, plus the armed flag
        when its last HEARTBEAT said armed, as MAVSDK sends it; p2 = main, p3 = sub)."""
        main, sub = mode.value
        st = self.stats.get(sysid)
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if st is not None and st.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return self.command(sysid, M.MAV_CMD_DO_SET_MODE, base, main, sub)

    def arm(self, sysid: int) -> bool:
        """COMPONENT_ARM_DISARM with p1 = 1."""
        return self.command(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self, sysid: int, force: bool = False) -> bool:
        """COMPONENT_ARM_DISARM with p1 = 0 (p2 = 21196 to force it in the air)."""
        return self.command(sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196 if force else 0)

    def takeoff(self, sysid: int, altitude_amsl_m: float = math.nan) -> bool:
        """NAV_TAKEOFF as MAVSDK sends it: every parameter NaN, so the vehicle climbs to its
        ``MIS_TAKEOFF_ALT``, unless ``altitude_amsl_m`` is given (p7)."""
        nan = math.nan
        return self.command(sysid, M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, altitude_amsl_m)

    def land(self, sysid: int) -> bool:
        """NAV_LAND where it is."""
        nan = math.nan
        return self.command(sysid, M.MAV_CMD_NAV_LAND, 0, 0, 0, nan, nan, nan, nan)

    def request_params(self, sysid: int) -> bool:
        """PARAM_REQUEST_LIST to vehicle ``sysid``'s autopilot: it answers with every
        PARAM_VALUE (through :meth:`poll`); asking again for any that do not come is the
        caller's. False if not sent (see :meth:`send`)."""
        return self.send(sysid, M.MAVLink_param_request_list_message(sysid, AUTOPILOT_COMPONENT))

    def set_param(self, sysid: int, name: str, value: float, param_type: int = M.MAV_PARAM_TYPE_REAL32) -> bool:
        """PARAM_SET ``name`` = ``value`` on vehicle ``sysid``'s autopilot, an integer
        ``param_type`` (INT32, ...) encoded bytewise as PX4 expects (:mod:`mission.wire.param_encoding`).
        The vehicle answers with a PARAM_VALUE of the value it kept. ValueError for a name
        longer than 16 ASCII characters or a value the type cannot hold; False if not sent
        (see :meth:`send`)."""
        if not 0 < len(name) <= PARAM_NAME_CHARS or not name.isascii():
            raise ValueError(f"a parameter name is 1–{PARAM_NAME_CHARS} ASCII characters, got {name!r}")
        return self.send(sysid, ParamSet(sysid, AUTOPILOT_COMPONENT, name, param_bytes(value, param_type), param_type))
