"""The mode contract: what a flight mode may read of its vehicle and ask of its autopilot.

A mode is a :class:`FlightMode` over a :class:`Host`. It reads the vehicle's state and
the autopilot's parameters, plans and inputs through the host, commands the vehicle only
through the host's :class:`~sitl.guidance.Guidance` (the setpoint sink), and reaches the
autopilot only through the host's few services (say, emit, enter a mode, arm, the
fence). Nothing else of the autopilot is a mode's to touch. A new mode is a module here
with one :class:`FlightMode` subclass, and a line in :data:`sitl.modes.MODES`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from mission.frames import GeoOrigin
from mission.vocabulary import Kind
from mission.wire.modes import Mode
from sitl.autopilot_types import Airframe, Command, Event, Result
from sitl.guidance import Guidance
from sitl.missionplan import MissionItem
from sitl.outputs import ActuatorSet

if TYPE_CHECKING:
    from mission.dialect import concord as M
    from sitl.autopilot_types import Drive, Onboard


@dataclass(frozen=True)
class Sticks:
    """One MANUAL_CONTROL, as fractions of full deflection."""

    t_s: float  #: when it arrived (simulated time)
    pitch: float = 0.0  #: x: forward +, −1…1
    roll: float = 0.0  #: y: right +, −1…1
    throttle: float = 0.5  #: z: 0…1, 0.5 centred
    yaw: float = 0.0  #: r: clockwise +, −1…1

    @classmethod
    def checked(cls, t_s: float, pitch: float, roll: float, throttle: float, yaw: float) -> Sticks | None:
        """The sticks, or None if any is not finite or beyond full deflection."""
        values = (pitch, roll, throttle, yaw)
        if not all(math.isfinite(v) for v in values) or max(abs(pitch), abs(roll), abs(yaw)) > 1.0 \
                or not 0.0 <= throttle <= 1.0:
            return None
        return cls(t_s, *values)

    def beyond(self, deadzone: float) -> Sticks:
        """The sticks with each deflection inside ``deadzone`` taken as centred (the throttle's
        about 0.5, on its −1…1 scale) and the rest rescaled to start from 0 at its edge."""

        def cut(v: float) -> float:
            return 0.0 if abs(v) <= deadzone else math.copysign((abs(v) - deadzone) / (1.0 - deadzone), v)

        return Sticks(self.t_s, cut(self.pitch), cut(self.roll), 0.5 + 0.5 * cut(2.0 * self.throttle - 1.0),
                      cut(self.yaw))


CENTRED = Sticks(0.0)


class ConsensusSide(Protocol):
    """The vehicle's side of a consensus mission (:class:`sitl.consensus.VehicleConsensus`)."""

    state: int

    @property
    def ready(self) -> bool:
        """Whether CONSENSUS may be entered (or armed in): a mission loaded and not over."""

    def handle(self, t_s: float, msg: M.MAVLink_message) -> None:
        """A Concord dialect message for this vehicle."""

    def outbox(self, t_s: float) -> list[M.MAVLink_message]:
        """The Concord messages to send the ground station now."""

    def start(self, t_s: float) -> None:
        """CONSENSUS entered: the mission clock starts (or resumes)."""

    def pause(self, t_s: float) -> None:
        """Another mode entered: the mission clock stops."""

    def tick(self, t_s: float, onboard: Onboard) -> Drive:
        """What the vehicle does this tick: fly to a point, stand, or drive a scheme."""


class Host(Protocol):
    """What a mode may read and ask: the vehicle's state (read only), the setpoint sink,
    and the autopilot's services. SI units, the arena frame (ENU)."""

    guidance: Guidance  #: the setpoint sink: the only way a mode moves the vehicle
    actuators: ActuatorSet  #: the spare outputs (DO_SET_ACTUATOR)
    consensus: ConsensusSide | None  #: a consensus mission's vehicle side, once one is installed

    @property
    def t_s(self) -> float: ...
    @property
    def wall_s(self) -> float | None: ...
    @property
    def dt_s(self) -> float: ...
    @property
    def kind(self) -> Kind: ...
    @property
    def airframe(self) -> Airframe: ...
    @property
    def origin(self) -> GeoOrigin: ...
    @property
    def mode(self) -> Mode: ...
    @property
    def armed(self) -> bool: ...
    @property
    def flying(self) -> bool: ...
    @property
    def on_ground(self) -> bool: ...
    @property
    def home_enu_m(self) -> np.ndarray: ...
    @property
    def position_enu_m(self) -> np.ndarray: ...
    @property
    def velocity_enu_mps(self) -> np.ndarray: ...
    @property
    def euler_flu_rad(self) -> np.ndarray: ...
    @property
    def hover_thrust(self) -> float: ...
    @property
    def battery_failsafe(self) -> bool: ...
    @property
    def missions(self) -> dict[int, list[MissionItem]]: ...

    def param(self, name: str) -> float:
        """A parameter's value now."""

    def sticks(self, t_s: float) -> Sticks | None:
        """The pilot's last MANUAL_CONTROL, if it is fresh (``COM_RC_LOSS_T``)."""

    def onboard(self) -> Onboard:
        """What a consensus side reads of the vehicle."""

    def say(self, severity: int, text: str) -> None:
        """A STATUSTEXT for the clients."""

    def emit(self, event: Event) -> None:
        """An event for the face (a mission item reached, the current item changed)."""

    def enter(self, t_s: float, mode: Mode) -> Result:
        """Enter ``mode`` without its entry checks (a mode's own end, as PX4's navigator does)."""

    def entry_problem(self, mode: Mode) -> str | None:
        """Why ``mode`` could not be entered now (a failsafe, the mode's own problem), or None."""

    def arm(self, t_s: float) -> Result:
        """Arm after the pre-arm checks (a mission's ARM_DISARM item)."""

    def disarm(self, t_s: float, force: bool = False, why: str = "") -> Result:
        """Disarm; in the air only when forced."""

    def fly_to(self, target_enu_m: Sequence[float] | np.ndarray, speed_mps: float | None = None) -> None:
        """Head for a point (a consensus side's target); one not finite or outside the fence is ignored."""

    def fence_problem(self, target_enu_m: np.ndarray) -> str | None:
        """Why a point is outside the fence, or None."""

    def command_position(self, cmd: Command) -> np.ndarray:
        """The arena point of a command's latitude, longitude and altitude."""

    def item_position(self, item: MissionItem) -> np.ndarray:
        """The arena point of a mission item."""


class FlightMode:
    """One mode, or a family flown alike (:attr:`modes`): why it cannot be entered, how it
    begins, its tick, and how it ends. The defaults hold where the vehicle is."""

    modes: ClassVar[tuple[Mode, ...]] = ()  #: the modes this class flies
    keeps_plan: ClassVar[bool] = False  #: entering it leaves a robot's own plan running (consensus)

    def __init__(self, host: Host) -> None:
        self.host = host
        self.guidance = host.guidance

    def problem(self, mode: Mode) -> str | None:
        """Why ``mode`` cannot be entered now, or None."""
        return None

    def start(self, t_s: float, mode: Mode) -> None:
        """``mode`` is entered (or re-planned after arming)."""
        self.guidance.hold()

    def step(self, t_s: float) -> None:
        """One control tick while armed in the mode."""

    def leave(self, t_s: float) -> None:
        """Another mode is entered."""
