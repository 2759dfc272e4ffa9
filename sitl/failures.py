"""Injected failures: PX4's MAV_CMD_INJECT_FAILURE, behind ``SYS_FAILURE_EN``, for the
failures that mean something on a Qball-X4 or a Qbot; also the hook for disturbance tests.

What each (unit, type) does here (instance 0 means every instance):

- ``SENSOR_GPS`` (the position fix, OptiTrack in the lab):
  - OFF: the horizontal position is lost. The quadrotor's estimate freezes where it was
    and its horizontal velocity reads zero; the autopilot's position failsafe lands it
    level in place (altitude still measured, as PX4 keeps its barometer). A robot stops.
    GPS_RAW_INT reports no fix and SYS_STATUS unhealthy sensors; arming is refused.
  - GARBAGE: white noise of :data:`POSITION_NOISE_M` per axis on the quadrotor's
    position measurement (its velocity estimate, a filtered derivative, sees it too),
    drawn from the vehicle's seed.
- ``SENSOR_BARO`` and ``SENSOR_MAG`` (a quadrotor's barometer and magnetometer):
  - OFF: the sensor reads nothing (HIGHRES_IMU leaves its fields out); STUCK: it holds
    its last reading. SYS_STATUS marks it unhealthy and arming is refused, as PX4's
    pre-flight checks refuse it. In flight nothing else changes: the heading comes with
    the position fix, and the height from ``EKF2_HGT_REF``'s source while that is
    healthy, else from the other one (PX4's fallback; a STATUSTEXT says which). With
    neither left PX4 descends blind; here the altitude stays measured (not simulated).
- ``SYSTEM_MOTOR`` (instances 1–4: the quadrotor's motors; 1 left and 2 right wheel):
  - OFF: a quadrotor's motor gives no thrust (its input is biased by −0.05, the whole
    range, before the limit); a robot's wheel no longer drives it.
  - WRONG: a weak motor, biased by :data:`WEAK_MOTOR_INPUT` (a matched actuator
    disturbance, what the ISMC of Chapter 6 is built to reject); a slipping wheel,
    which moves the robot :data:`WHEEL_SLIP_TRACTION` of its speed.
- ``SYSTEM_MAVLINK_SIGNAL`` OFF: the vehicle goes silent on every link and ignores what
  it hears (but INJECT_FAILURE itself, so that OK can bring the link back); its GCS-link
  failsafe then acts as for a real loss.

Type OK restores a unit. Every other unit or type answers UNSUPPORTED with the reason:
the simulated IMU and battery do not fail, a robot carries no barometer or compass, and
there is no RC, airspeed, distance sensor, flow or vision to lose. Turning
``SYS_FAILURE_EN`` off restores all.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from mission.dialect import concord as mav
from mission.vocabulary import Kind
from sitl.autopilot_types import ACCEPTED, Result, unsupported

POSITION_NOISE_M = 0.02  #: σ of GARBAGE on the position, each axis (40× the lab's OptiTrack)
WEAK_MOTOR_INPUT = -0.005  #: bias of a weak (WRONG) motor's input, u units (a tenth of the range)
WHEEL_SLIP_TRACTION = 0.5  #: the share of a slipping (WRONG) wheel's speed that moves the robot

OK, OFF, STUCK, GARBAGE, WRONG = (mav.FAILURE_TYPE_OK, mav.FAILURE_TYPE_OFF, mav.FAILURE_TYPE_STUCK,
                                  mav.FAILURE_TYPE_GARBAGE, mav.FAILURE_TYPE_WRONG)
GPS, MOTOR, LINK = mav.FAILURE_UNIT_SENSOR_GPS, mav.FAILURE_UNIT_SYSTEM_MOTOR, mav.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL
BARO, MAG = mav.FAILURE_UNIT_SENSOR_BARO, mav.FAILURE_UNIT_SENSOR_MAG

#: What each unit may be set to (OK always restores it).
_TYPES = {GPS: (OFF, GARBAGE), MOTOR: (OFF, WRONG), LINK: (OFF,), BARO: (OFF, STUCK), MAG: (OFF, STUCK)}
_QUAD_ONLY = {BARO: "a robot carries no barometer", MAG: "a robot carries no compass"}
_WHY_NOT = {
    mav.FAILURE_UNIT_SENSOR_GYRO: "the simulated gyroscope does not fail",
    mav.FAILURE_UNIT_SENSOR_ACCEL: "the simulated accelerometer does not fail",
    mav.FAILURE_UNIT_SYSTEM_BATTERY: "the battery model does not fail (lower BAT1_CAPACITY to drain it)",
    mav.FAILURE_UNIT_SYSTEM_RC_SIGNAL: "there is no RC in simulation",
}


def _name(enum: str, value: int) -> str:
    entry = mav.enums[enum].get(value)
    return entry.name.removeprefix(f"{enum}_") if entry is not None else str(value)


@dataclass(frozen=True)
class Failures:
    """The failures in force: the position fix's, each motor's or wheel's, the link's."""

    position: int = OK  #: FAILURE_TYPE of the position fix
    motors: tuple[int, ...] = field(default=(OK, OK, OK, OK))  #: FAILURE_TYPE per motor (quad) or wheel (rover)
    link: int = OK  #: FAILURE_TYPE of the MAVLink links
    baro: int = OK  #: FAILURE_TYPE of the barometer
    mag: int = OK  #: FAILURE_TYPE of the magnetometer

    @classmethod
    def none(cls, kind: str) -> Failures:
        """Nothing failed, for a ``kind`` vehicle (four motors or two wheels)."""
        return cls(motors=(OK,) * (4 if kind == Kind.QUAD else 2))

    def describe(self) -> str:
        """What has failed, for a STATUSTEXT ("none" when nothing has)."""
        said = [f"position {_name('FAILURE_TYPE', self.position)}"] if self.position != OK else []
        said += [f"motor {k + 1} {_name('FAILURE_TYPE', m)}" for k, m in enumerate(self.motors) if m != OK]
        said += ["link OFF"] if self.link != OK else []
        said += [f"{what} {_name('FAILURE_TYPE', t)}" for what, t in (("barometer", self.baro),
                                                                    ("magnetometer", self.mag)) if t != OK]
        return ", ".join(said) or "none"

    @property
    def stuck(self) -> int:
        """The MAV_SYS_STATUS_SENSOR bits of the sensors that hold their last reading."""
        return ((mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE if self.baro == STUCK else 0)
                | (mav.MAV_SYS_STATUS_SENSOR_3D_MAG if self.mag == STUCK else 0))

    @property
    def unhealthy(self) -> int:
        """The MAV_SYS_STATUS_SENSOR bits of the sensors that have failed."""
        return ((mav.MAV_SYS_STATUS_SENSOR_GPS if self.position != OK else 0)
                | (mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE if self.baro != OK else 0)
                | (mav.MAV_SYS_STATUS_SENSOR_3D_MAG if self.mag != OK else 0))

    @property
    def position_lost(self) -> bool:
        """The horizontal position is gone."""
        return self.position == OFF

    @property
    def link_off(self) -> bool:
        """The vehicle neither sends nor listens."""
        return self.link == OFF

    def inject(self, kind: str, unit: int, failure: int, instance: int) -> tuple[Failures, Result]:
        """The failures after INJECT_FAILURE(unit, type, instance), and its COMMAND_ACK."""
        label = f"{_name('FAILURE_UNIT', unit)} {_name('FAILURE_TYPE', failure)}"
        if unit in _WHY_NOT or unit not in _TYPES:
            return self, unsupported(f"failure {label}: {_WHY_NOT.get(unit, 'nothing to fail on this vehicle')}")
        if failure != OK and failure not in _TYPES[unit]:
            return self, unsupported(f"failure {label}: not simulated for this unit")
        if unit == GPS:
            if failure == GARBAGE and kind == Kind.ROVER:
                return self, unsupported(f"failure {label}: the robot's position is exact (no sensor model)")
            return replace(self, position=failure), ACCEPTED
        if unit == LINK:
            return replace(self, link=failure), ACCEPTED
        if unit in _QUAD_ONLY:
            if kind == Kind.ROVER:
                return self, unsupported(f"failure {label}: {_QUAD_ONLY[unit]}")
            return (replace(self, baro=failure) if unit == BARO else replace(self, mag=failure)), ACCEPTED
        count = len(self.motors)
        if not 0 <= instance <= count:
            what = "motors 1-4" if kind == Kind.QUAD else "wheels 1 (left) and 2 (right)"
            return self, unsupported(f"failure {label}: instance {instance}: {what}, or 0 for all")
        motors = tuple(failure if instance in (0, k + 1) else m for k, m in enumerate(self.motors))
        return replace(self, motors=motors), ACCEPTED
