"""A MAVProxy module (``--load-module=mavproxy_px4modes``) that makes ``mode NAME`` reach PX4.

MAVProxy 1.8.75's ``mode`` command (and typing a mode name as a command) calls
``master.set_mode(master.mode_mapping()[NAME])``. For a PX4 autopilot pymavlink's
``mode_mapping()`` is ``px4_map``, whose values are ``(base_mode, main_mode, sub_mode)``
tuples, but ``mavfile.set_mode_px4`` unpacks only a mode *name*: a tuple goes into
COMMAND_LONG.param1 and packing fails ("required argument is not a float"), so nothing
is sent. That is a client bug (a real PX4 SITL meets it too); this module patches
``set_mode_px4`` in MAVProxy's own process to unpack the tuple, after which MAVProxy's
standard commands (``mode LOITER``, ``mode RTL``, ``RTL``) work against PX4 vehicles.
"""

from MAVProxy.modules.lib import mp_module
from pymavlink import mavutil

_original = mavutil.mavfile.set_mode_px4


def _set_mode_px4(self, mode, custom_mode=0, custom_sub_mode=0):
    """``set_mode_px4`` that also takes a ``px4_map`` tuple."""
    if isinstance(mode, tuple):
        mode, custom_mode, custom_sub_mode = mode
    return _original(self, mode, custom_mode, custom_sub_mode)


class PX4Modes(mp_module.MPModule):
    """The module object MAVProxy keeps (it has no commands of its own)."""

    def __init__(self, mpstate):
        super().__init__(mpstate, "px4modes", "PX4 mode tuples for MAVProxy's mode command")
        mavutil.mavfile.set_mode_px4 = _set_mode_px4


def init(mpstate):
    """MAVProxy's module entry point."""
    return PX4Modes(mpstate)
