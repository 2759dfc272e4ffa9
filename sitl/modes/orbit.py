"""ORBIT: circling a centre, as PX4's multicopter orbit flies it (MAV_CMD_DO_ORBIT).

The circle's target moves along it at the orbit's speed (the carrot, a little faster,
keeps up), with the velocity and the centripetal acceleration as feed-forward, and the
nose pointed as the yaw behaviour says; an orbit of a set sweep ends in HOLD ("Orbit
complete"). Entering ORBIT without a DO_ORBIT circles where the vehicle is at the
default radius.
"""

from __future__ import annotations

import math

import numpy as np

from mission.dialect import concord as mav
from mission.frames import wrap_pi
from mission.wire.modes import Mode
from sitl.autopilot_types import ACCEPTED, Command, Orbit, Result, denied, unsupported
from sitl.modes.base import FlightMode, Host

MIN_ORBIT_RADIUS_M, MAX_ORBIT_RADIUS_M = 1.0, 1000.0  #: PX4's limits on a DO_ORBIT radius
DEFAULT_ORBIT_RADIUS_M = MIN_ORBIT_RADIUS_M  #: a DO_ORBIT without a radius (or the ORBIT mode entered alone)
ORBIT_ACCEL_MPS2 = 1.5  #: v²/r on an orbit stays below this (half the position loops' tilt authority)


class OrbitMode(FlightMode):
    """ORBIT: the circle it flies, from a DO_ORBIT or where the mode was entered."""

    modes = (Mode.ORBIT,)

    def __init__(self, host: Host) -> None:
        super().__init__(host)
        self.circle: Orbit | None = None  #: the circle ORBIT flies

    def command(self, t_s: float, cmd: Command) -> Result:
        """MAV_CMD_DO_ORBIT: circle a centre (NaN: the present one while orbiting, else where
        it is) at a radius (positive clockwise), a speed along the circle (a negative one
        reverses the sense; faster than the vehicle can, or than ``ORBIT_ACCEL_MPS2`` of
        centripetal acceleration allows, is clamped, as PX4 does) and a yaw behaviour, for
        ``param4`` radians (0, NaN: until another mode is chosen). The altitude is AMSL."""
        host = self.host
        if not host.airframe.flies:
            return unsupported("orbit: not applicable to a ground rover")
        old = self.circle if host.mode is Mode.ORBIT else None
        radius, speed, yaw, sweep = cmd.params[:4]
        if math.isnan(radius):
            radius = (old.radius if old.clockwise else -old.radius) if old else DEFAULT_ORBIT_RADIUS_M
        if abs(radius) < MIN_ORBIT_RADIUS_M:
            return denied(f"orbit: radius {abs(radius):g} m is below {MIN_ORBIT_RADIUS_M:g} m")
        if math.isnan(speed):
            speed = old.speed if old else self.guidance.cruise()
        if speed == 0.0:
            return denied("orbit: velocity 0")
        # the altitude is AMSL whatever the frame, as PX4 reads it (MAVSDK's do_orbit sends an
        # absolute altitude in a relative-altitude frame)
        center = host.command_position(Command(cmd.command, cmd.params, mav.MAV_FRAME_GLOBAL))
        if old is not None:  # NaN keeps the present centre, not the present position
            center[:2] = old.center[:2] if math.isnan(cmd.params[4]) or math.isnan(cmd.params[5]) else center[:2]
            center[2] = old.center[2] if math.isnan(cmd.params[6]) else center[2]
        r = abs(radius)
        away = center[:2] - host.home_enu_m[:2]
        outward = away / np.linalg.norm(away) if np.linalg.norm(away) > 1e-9 else np.array([1.0, 0.0])
        problem = host.fence_problem(np.array([*(center[:2] + r * outward), center[2]]))
        if problem is not None:
            return denied(f"orbit: {problem}")
        if not host.armed:
            return denied("orbit: not armed")
        if (problem := host.entry_problem(Mode.ORBIT)) is not None:
            return denied(f"orbit: {problem}")
        fastest = min(self.guidance.speed_limit(), math.sqrt(ORBIT_ACCEL_MPS2 * r))
        behaviour = int(yaw) if math.isfinite(yaw) else (old.yaw_behaviour if old else
                                                        mav.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER)
        orbit = Orbit(center, r, min(abs(speed), fastest), (radius > 0) == (speed > 0), behaviour,
                      math.inf if math.isnan(sweep) or sweep == 0 else sweep)
        if old is not None and np.allclose(old.center, center) and old.radius == r:
            orbit.angle, orbit.swept = old.angle, old.swept  # the same circle: carry on along it
        self.circle = orbit
        return host.enter(t_s, Mode.ORBIT) if old is None or orbit.angle is None else ACCEPTED

    def problem(self, mode: Mode) -> str | None:
        if not self.host.airframe.flies:
            return "not applicable to a ground rover"
        return None if self.host.flying else "take off first"

    def start(self, t_s: float, mode: Mode) -> None:
        """Fly to the orbit's nearest point (ahead, if it is at the centre), at its altitude;
        ORBIT entered without a DO_ORBIT circles where it is at the default radius."""
        here, g = self.host.position_enu_m, self.guidance
        o = self.circle
        if o is None:
            o = self.circle = Orbit(here.copy(), DEFAULT_ORBIT_RADIUS_M, g.cruise(), True,
                                    mav.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER)
        o.angle, o.swept = None, 0.0
        g.speed = o.speed
        off = here[:2] - o.center[:2]
        bearing = math.atan2(off[1], off[0]) if np.hypot(*off) > 1e-3 else self.host.euler_flu_rad[2]
        g.fly(np.array([o.center[0] + o.radius * math.cos(bearing),
                        o.center[1] + o.radius * math.sin(bearing), o.center[2]]))

    def leave(self, t_s: float) -> None:
        self.circle = None  # ORBIT entered alone next time circles where it is (DO_ORBIT brings its own)

    def step(self, t_s: float) -> None:
        """Move the target along the circle at the orbit's speed (the carrot, a little
        faster, keeps up with it) and point the nose as the yaw behaviour says."""
        o, g = self.circle, self.guidance
        if o is None:  # entered ORBIT has a circle (start); nothing to fly without one
            return
        if o.angle is None:
            if not g.arrived():
                return
            o.angle = math.atan2(g.target[1] - o.center[1], g.target[0] - o.center[0])
        step = o.speed / o.radius * self.host.dt_s
        o.angle = float(wrap_pi(o.angle + (-step if o.clockwise else step)))
        o.swept += step
        if o.swept >= o.sweep:
            self.host.say(mav.MAV_SEVERITY_INFO, "Orbit complete")
            self.host.enter(t_s, Mode.HOLD)
            return
        c, s = math.cos(o.angle), math.sin(o.angle)
        g.fly(np.array([o.center[0] + o.radius * c, o.center[1] + o.radius * s, o.center[2]]))
        g.speed = 1.5 * o.speed
        sense, inward = -1.0 if o.clockwise else 1.0, o.speed**2 / o.radius
        turning = o.yaw_behaviour in (mav.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER,
                                      mav.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TANGENT_TO_CIRCLE)
        g.motion = ((-sense * o.speed * s, sense * o.speed * c, 0.0), (-inward * c, -inward * s, 0.0),
                        sense * o.speed / o.radius if turning else 0.0)
        if o.yaw_behaviour == mav.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TO_CIRCLE_CENTER:
            g.yaw = float(wrap_pi(o.angle + math.pi))
        elif o.yaw_behaviour == mav.ORBIT_YAW_BEHAVIOUR_HOLD_FRONT_TANGENT_TO_CIRCLE:
            g.yaw = float(wrap_pi(o.angle + sense * math.pi / 2))
        # HOLD_INITIAL_HEADING, UNCONTROLLED and RC_CONTROLLED (no RC here) keep the heading
