"""Flight modes as both ends of the wire name and encode them: PX4's (clients
see a PX4 autopilot: docs/clients.md), in HEARTBEAT.custom_mode as PX4 encodes them,
``(sub << 24) | (main << 16)``, and the labels pymavlink's PX4 mapping and MAVProxy use;
CONSENSUS is ours, an AUTO sub-mode PX4 does not use, for a vehicle's side of a
consensus mission.
"""

from __future__ import annotations

import enum


class Mode(enum.Enum):
    """A flight (or drive) mode: value = (PX4 main mode, PX4 sub mode)."""

    MANUAL = (1, 0)
    ALTITUDE = (2, 0)
    POSITION = (3, 0)
    ORBIT = (3, 1)
    TAKEOFF = (4, 2)
    HOLD = (4, 3)
    MISSION = (4, 4)
    RETURN = (4, 5)
    LAND = (4, 6)
    FOLLOW = (4, 8)
    OFFBOARD = (6, 0)
    CONSENSUS = (4, 10)

    @property
    def label(self) -> str:
        """The name pymavlink's PX4 mode mapping and MAVProxy use for it."""
        return _LABELS[self]

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode as PX4 encodes it."""
        main, sub = self.value
        return (sub << 24) | (main << 16)

    @classmethod
    def from_custom(cls, main: int, sub: int) -> Mode | None:
        """The mode of a DO_SET_MODE (main, sub) pair, or None. AUTO with sub 0 is MISSION's
        default in PX4, so (4, 0) reads as MISSION; POSCTL's sub-modes are PX4's (1 ORBIT),
        any other main mode has none."""
        if main == 4 and sub == 0:
            return cls.MISSION
        if main not in (3, 4):
            sub = 0
        for mode in cls:
            if mode.value == (main, sub):
                return mode
        return None

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> Mode | None:
        """The mode of a HEARTBEAT.custom_mode (or SET_MODE.custom_mode)."""
        return cls.from_custom((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    @classmethod
    def from_label(cls, label: str) -> Mode | None:
        """The mode with this (case-insensitive) label or enum name, or None."""
        key = label.strip().upper()
        for mode in cls:
            if key in (mode.label, mode.name):
                return mode
        return None


_LABELS = {
    Mode.MANUAL: "MANUAL",
    Mode.ALTITUDE: "ALTCTL",
    Mode.POSITION: "POSCTL",
    Mode.ORBIT: "ORBIT",
    Mode.TAKEOFF: "TAKEOFF",
    Mode.HOLD: "LOITER",
    Mode.MISSION: "MISSION",
    Mode.RETURN: "RTL",
    Mode.LAND: "LAND",
    Mode.FOLLOW: "FOLLOWME",
    Mode.OFFBOARD: "OFFBOARD",
    Mode.CONSENSUS: "CONSENSUS",
}
