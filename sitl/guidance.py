"""The setpoint sink every flight mode commands: what the vehicle's controller does next.

Every mode reduces to an :class:`~sitl.autopilot_types.Action` — fly to a target, land
at a point, stand idle, hold an attitude, or leave a robot's wheels to a consensus
scheme — that :meth:`Guidance.command` hands the vehicle backend once a tick. A
quadrotor flies to its target through a *carrot* that moves towards it at the speed
asked (:class:`sitl.vehicle.VehicleBackend`), so a far goto never asks the outer loop
for a large step; a robot is given the target itself. Pure: no clock, no I/O.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.autopilot_types import Action, Airframe, Phase
from sitl.params import ParamStore
from sitl.rotate_run import RotateRun
from sitl.vehicle import VehicleBackend
from sitl.vehicle_quad import QuadVehicle
from sitl.vehicle_rover import RoverVehicle

#: (velocity, acceleration, yaw rate) a moving target carries as feed-forward (ENU, SI)
Motion = tuple[tuple[float, float, float], tuple[float, float, float], float]


class Guidance:
    """The action, target, heading and speed a vehicle is flown with, and the moves that set them.

    Parameters
    ----------
    vehicle
        The backend commanded at each :meth:`command`.
    airframe
        Which speed parameter is the cruise speed, and whether it flies.
    params
        The autopilot's parameters, read live (``MPC_XY_VEL_MAX``, ``NAV_ACC_RAD``, the cruise's).
    """

    def __init__(self, vehicle: VehicleBackend, airframe: Airframe, params: ParamStore, heading_rad: float) -> None:
        self._vehicle, self._airframe, self._params = vehicle, airframe, params
        self.action = Action.IDLE  #: what the controller does from the next step on
        self.target = np.array(vehicle.pos_enu_m, float)  #: where FLY and LAND go (ENU, m)
        self.yaw = heading_rad  #: the heading held (ENU, rad from East)
        self.speed = self.cruise()  #: how fast FLY goes (m/s)
        self.end_speed = 0.0  #: how fast the target is to be passed (0: stopped there)
        self.motion: Motion | None = None  #: the target's own motion, fed forward (an orbit's, a velocity's)
        self.attitude = (0.0, 0.0, 0.0)  #: roll, pitch (FLU, rad) and thrust fraction of ATTITUDE
        self.phase: Phase | None = None  #: the step a many-step mode is at (take-off, return, mission)
        self._anchor: np.ndarray | None = None  #: where a flown velocity's target has got to

    def cruise(self) -> float:
        """The airframe's cruise speed parameter (m/s)."""
        return self._params.values[self._airframe.cruise_param]

    def speed_limit(self) -> float:
        """The fastest a speed may be set: ``MPC_XY_VEL_MAX``, or a robot's most."""
        return self._params.values["MPC_XY_VEL_MAX"] if self._airframe.flies else self._airframe.max_speed_mps

    def reset(self, keep_plan: bool = False) -> None:
        """A mode begins: no phase, the cruise speed, no feed-forward, and (unless
        ``keep_plan``) the robot's own plan ended."""
        self.phase, self.speed, self.motion = None, self.cruise(), None
        if not keep_plan:
            self._vehicle.stop()

    def fly(self, target: np.ndarray, end_speed_mps: float = 0.0) -> None:
        """Fly to ``target``, to be there at ``end_speed_mps`` (0: stopped; a mission's
        waypoint flown through is passed faster)."""
        if self.action != Action.FLY:
            self._vehicle.head_from_here()
        self.action, self.target = Action.FLY, np.asarray(target, float).copy()
        self._anchor, self.end_speed = None, end_speed_mps

    def fly_at(self, velocity: np.ndarray, heading_rate: float = 0.0) -> None:
        """Fly at ``velocity`` (ENU, m/s; a quadrotor): the target is a point that moves at
        it from where this began (so a zero component holds that coordinate instead of
        following the vehicle's drift), never more than a metre ahead of the vehicle, with
        the velocity as feed-forward; the carrot is that point."""
        v = self._quad()
        here = np.array(v.pos_enu_m, float)
        anchor = here if self._anchor is None else self._anchor + velocity * v.dt_s
        ahead = anchor - here
        if (far := float(np.linalg.norm(ahead))) > 1.0:
            anchor = here + ahead / far
        self.speed = max(self.cruise(), 1.5 * float(np.hypot(velocity[0], velocity[1])))
        self.fly(anchor)
        self._anchor = anchor
        v.carrot = anchor.copy()
        self.motion = ((float(velocity[0]), float(velocity[1]), 0.0), (0.0, 0.0, 0.0), heading_rate)

    def drift(self, climb_mps: float, accel_enu: tuple[float, float], heading_rate: float) -> None:
        """Hold no position: accelerate at ``accel_enu`` (ENU, m/s²: a tilt) from the velocity
        it has, climbing at ``climb_mps`` (Altitude mode)."""
        v = self._quad()
        self.fly_at(np.array([0.0, 0.0, climb_mps]), heading_rate)
        assert self._anchor is not None  # fly_at has just set it
        self._anchor[:2] = np.array(v.pos_enu_m, float)[:2]
        self.target, v.carrot = self._anchor.copy(), self._anchor.copy()
        vel = v.vel_enu_mps
        self.motion = ((float(vel[0]), float(vel[1]), 0.0), (accel_enu[0], accel_enu[1], 0.0), heading_rate)

    def hold(self) -> None:
        """Hold where it is: hover, or stand still on the floor (a robot always does)."""
        here = np.array(self._vehicle.pos_enu_m, float)
        if self._vehicle.on_ground:
            self.action, self.target = Action.IDLE, here
            return
        self.fly(here)

    def land(self, at: np.ndarray | None = None) -> None:
        """Come down at ``at`` (where it is if None)."""
        self.action = Action.LAND
        self.target = np.array(self._vehicle.pos_enu_m if at is None else at, float)

    def idle(self) -> None:
        """Motors idle, wheels still, where it is aimed now."""
        self.action = Action.IDLE

    def stand(self) -> None:
        """Idle, and end whatever plan the vehicle itself was following (a robot's scheme)."""
        self.action = Action.IDLE
        self._vehicle.stop()

    def drive(self, scheme: RotateRun) -> None:
        """Hand a robot's wheels to a Rotate&Run ``scheme`` (a consensus mission's)."""
        robot = self._vehicle
        assert isinstance(robot, RoverVehicle), "only a robot's wheels follow a scheme"
        self.action = Action.SCHEME
        if robot.scheme is not scheme:
            robot.use(scheme)

    def hold_attitude(self, roll_rad: float, pitch_rad: float, thrust: float) -> None:
        """Hold a roll and pitch (FLU) with a thrust fraction, no position loop (a quadrotor)."""
        self.action, self.attitude = Action.ATTITUDE, (roll_rad, pitch_rad, thrust)

    def arrived(self, radius_m: float | None = None) -> bool:
        """At the target: within ``radius_m`` (``NAV_ACC_RAD`` unless a positive one is
        given), or, for a target flown through, passing it."""
        if self.action == Action.FLY and self.end_speed > 0.0:
            return self._vehicle.passing(self.target)  # flown through: the next leg begins there
        ok = radius_m is not None and math.isfinite(radius_m) and radius_m > 0
        radius = radius_m if radius_m is not None and ok else self._params.values["NAV_ACC_RAD"]
        return self._vehicle.reached(self.target, radius)

    def _quad(self) -> QuadVehicle:
        """The vehicle, for the moves only a quadrotor makes (velocities, tilts, attitudes)."""
        assert isinstance(self._vehicle, QuadVehicle), "a quadrotor's move asked of a robot"
        return self._vehicle

    def command(self, t_s: float, armed: bool) -> None:
        """Hand the action to the vehicle for this tick."""
        v, action = self._vehicle, self.action
        if not armed or action == Action.IDLE:
            v.idle(self.target, self.yaw)
        elif action == Action.LAND:
            v.land(self.target, self.yaw)
        elif action == Action.ATTITUDE:
            self._quad().attitude(*self.attitude[:2], self.yaw, self.attitude[2])
        elif action == Action.FLY:
            v.head_for(t_s, self.target, self.speed, self.yaw, self.motion, self.end_speed)
