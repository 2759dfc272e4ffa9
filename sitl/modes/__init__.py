"""The autopilot's flight modes, one module each, as PX4's navigator has them
(``mission.cpp``, ``rtl.cpp``, ...). Each stands on the contract in :mod:`sitl.modes.base`
alone; :data:`MODES` is the registry the autopilot builds its modes from."""

from sitl.modes.base import FlightMode, Host
from sitl.modes.consensus import ConsensusMode
from sitl.modes.follow import FollowMode
from sitl.modes.hold import HoldMode
from sitl.modes.land import LandMode
from sitl.modes.manual import PilotModes
from sitl.modes.mission import MissionMode
from sitl.modes.offboard import OffboardMode
from sitl.modes.orbit import OrbitMode
from sitl.modes.rtl import ReturnMode
from sitl.modes.takeoff import TakeoffMode

#: every flight mode class; each flies the modes its ``modes`` names
MODES: tuple[type[FlightMode], ...] = (
    HoldMode, LandMode, TakeoffMode, ReturnMode, MissionMode, OffboardMode, OrbitMode, PilotModes, FollowMode,
    ConsensusMode,
)

__all__ = ["MODES", "FlightMode", "Host"]
