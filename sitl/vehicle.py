"""What an autopilot asks of its vehicle, whether it flies or drives, and the backend of
each kind.

These are the backends an :class:`~sitl.autopilot.Autopilot` drives: it decides *where*
the vehicle should be (a setpoint, or a consensus scheme's plan) and the backend turns
that into motor duties or wheel speeds and advances the physics. Both answer
:class:`VehicleBackend`, so what differs between flying and driving is said once, and the
autopilot does not branch on the kind. Pure: time is passed in. The quadrotor's is
:class:`sitl.vehicle_quad.QuadVehicle`, the ground robot's
:class:`sitl.vehicle_rover.RoverVehicle`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol, runtime_checkable

import numpy as np

from mission.vocabulary import Kind
from sitl.battery import Battery
from sitl.rotate_run import RotateRunConfig
from sitl.vehicle_quad import QuadVehicle
from sitl.vehicle_rover import RoverVehicle


@runtime_checkable
class VehicleBackend(Protocol):
    """What an autopilot asks of its vehicle, whether it flies or drives.

    ``idle``, ``land``, ``head_for`` and ``stop`` set what its controller does from the
    next ``step``; parameters reach it through ``retune``. Positions are ENU metres.
    """

    kind: Kind
    dt_s: float  #: its control tick, s
    tuning_params: tuple[str, ...]  #: the parameters ``retune`` reads

    @property
    def pose(self) -> np.ndarray | None:
        """A robot's (1, 3) pose for its Rotate&Run schemes (None: it flies)."""

    @property
    def config(self) -> RotateRunConfig | None:
        """A robot's Rotate&Run configuration (None: it flies)."""


    @property
    def pos_enu_m(self) -> np.ndarray: ...
    @property
    def vel_enu_mps(self) -> np.ndarray: ...
    @property
    def euler_flu_rad(self) -> np.ndarray: ...
    @property
    def rates_flu_rps(self) -> np.ndarray: ...
    @property
    def specific_force_flu_mps2(self) -> np.ndarray: ...
    @property
    def servo_pwm_us(self) -> tuple[int, ...]: ...
    @property
    def throttle(self) -> float: ...
    @property
    def hover_thrust(self) -> float: ...
    @property
    def attitude_target_flu_rad(self) -> np.ndarray | None: ...
    @property
    def on_ground(self) -> bool: ...
    @property
    def touched_down(self) -> bool: ...

    def retune(self, params: Mapping[str, float]) -> str | None:
        """Take changed parameters; a warning to say, or None."""

    def idle(self, pos_enu_m, yaw_rad: float) -> None:
        """Motors idle, wheels still."""

    def land(self, pos_enu_m, yaw_rad: float) -> None:
        """Come down below ``pos_enu_m`` (a robot stands)."""

    def head_from_here(self) -> None:
        """The next ``head_for`` starts from where the vehicle is."""

    def head_for(self, t_s: float, target_enu_m: np.ndarray, speed_mps: float, yaw_rad: float, motion=None,
                 end_speed_mps: float = 0.0) -> None:
        """One tick towards ``target_enu_m`` at ``speed_mps``, to pass it at ``end_speed_mps``."""

    def reached(self, target_enu_m: np.ndarray, radius_m: float) -> bool:
        """Whether it is at ``target_enu_m``, within ``radius_m`` horizontally."""

    def passing(self, target_enu_m: np.ndarray) -> bool:
        """Whether what it follows has got to ``target_enu_m`` (a waypoint flown through)."""

    def stop(self) -> None:
        """End any plan of its own."""

    def draw(self, battery: Battery, dt_s: float, armed: bool) -> None:
        """Draw its present current from ``battery`` for ``dt_s`` (its motors feel the pack)."""

    def fail(self, position: int, motors: tuple[int, ...]) -> None:
        """Apply injected failures (:mod:`sitl.failures`)."""

    def pushed_to(self, x: float, y: float) -> None:
        """Moved on the floor to (x, y) by the world's contacts."""

    def step(self, t_s: float) -> None:
        """One control tick at ``t_s`` and the physics to the next."""


#: the backend for each kind of vehicle
BACKENDS: dict[Kind, type[QuadVehicle] | type[RoverVehicle]] = {Kind.QUAD: QuadVehicle, Kind.ROVER: RoverVehicle}
