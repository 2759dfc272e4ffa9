"""HOLD (AUTO LOITER): hover where it is, or stand still on the floor; a robot stops."""

from __future__ import annotations

from mission.wire.modes import Mode
from sitl.modes.base import FlightMode


class HoldMode(FlightMode):
    """HOLD: the contract's defaults (hold where it is, nothing per tick)."""

    modes = (Mode.HOLD,)
