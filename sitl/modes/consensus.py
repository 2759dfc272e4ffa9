"""CONSENSUS: the vehicle's side of a consensus mission flies it (:mod:`sitl.consensus`).

The side, installed on the autopilot by :func:`sitl.consensus.install`, starts its mission
clock when the mode is entered armed, pauses when another mode is entered, and each tick
says what the vehicle does: fly to a point, stand, or drive a robot's wheels by a
Rotate&Run scheme.
"""

from __future__ import annotations

from mission.wire.modes import Mode
from sitl.autopilot_types import FlyTo, Stand
from sitl.modes.base import FlightMode


class ConsensusMode(FlightMode):
    """CONSENSUS: the consensus side's drive, each tick."""

    modes = (Mode.CONSENSUS,)
    keeps_plan = True  #: a robot's scheme is the mission's, not the mode's to end

    def problem(self, mode: Mode) -> str | None:
        side = self.host.consensus
        return None if side is not None and side.ready else "no consensus mission set up"

    def start(self, t_s: float, mode: Mode) -> None:
        self.guidance.hold()
        if self.host.consensus is not None:
            self.host.consensus.start(t_s)

    def leave(self, t_s: float) -> None:
        if self.host.consensus is not None:
            self.host.consensus.pause(t_s)

    def step(self, t_s: float) -> None:
        """Do what the consensus side asks: fly, stand, or hand the wheels to its scheme."""
        side = self.host.consensus
        if side is None:
            return
        drive = side.tick(t_s, self.host.onboard())
        if isinstance(drive, FlyTo):
            self.host.fly_to(drive.position, drive.speed_mps)
        elif isinstance(drive, Stand):
            self.guidance.stand()
        else:
            self.guidance.drive(drive.scheme)
