"""FOLLOW TARGET (AUTO 4/8): follow a moving target that FOLLOW_TARGET messages report, as
PX4's follow-me flies it (MAVSDK's FollowMe).

The target estimate is an alpha-beta filter of the reports (:meth:`FollowMode.report`):
its position carried forward at its velocity, the reported velocity where it is finite,
else one derived from successive positions; ``FLW_TGT_RS`` near 0 follows every report,
towards 1 smooths them. The vehicle keeps ``FLW_TGT_DST`` from the target at ``FLW_TGT_FA`` (degrees,
clockwise) from the target's course (0 in front, 180 behind), the course being the target's
direction of travel while it moves faster than :data:`COURSE_SPEED_MPS` (before it ever
has since the mode began, north, as in PX4), at ``FLW_TGT_HT`` above home
(``FLW_TGT_ALT_M`` 0; the arena is flat, so 1, terrain, is the same; 2 flies at the
target's own altitude plus the height); the follow point turns round the target at most at
``FLW_TGT_MAX_VEL`` along the circle (a change of angle or of course alike), the vehicle
closes on it at most ``MPC_XY_CRUISE`` faster than the target moves, and it turns to face
the target at ``MPC_YAWRAUTO_MAX``. The sticks, when
there are any, adjust what it keeps, as PX4's do: the throttle the height (up to 1.5 m/s),
pitch the distance (2 m/s), roll the angle (1.5 rad/s, clockwise to the right). Without a
position ever reported, or none for :data:`TARGET_TIMEOUT_S`, it holds where it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mission.wire.modes import Mode
from sitl.modes.base import FlightMode, Host

COURSE_SPEED_MPS = 1.0  #: the target's course is taken only while it moves faster than this
VELOCITY_GAIN = 0.1  #: β of the alpha-beta filter: a target's velocity from its positions alone
TARGET_TIMEOUT_S = 3.0  #: a target not heard of for this long is lost: hold
HEIGHT_RATE_MPS, DISTANCE_RATE_MPS, ANGLE_RATE_RPS = 1.5, 2.0, 1.5  #: the sticks' adjustments at full deflection
MIN_DISTANCE_M = 1.0  #: the closest the sticks bring it (MAVSDK's least follow distance)
NORTH = math.pi / 2  #: ENU heading of north


@dataclass(frozen=True)
class TargetReport:
    """One FOLLOW_TARGET, in the arena frame (ENU); None where it gave nothing usable."""

    t_s: float  #: when it arrived (simulated time)
    position: np.ndarray | None  #: (3,) m
    velocity: np.ndarray | None  #: (3,) m/s


class FollowMode(FlightMode):
    """Follow-target: the target's estimate and where the vehicle is kept from it."""

    modes = (Mode.FOLLOW,)

    def __init__(self, host: Host) -> None:
        super().__init__(host)
        self.estimate: np.ndarray | None = None  #: the target where it was at ``estimate_s``
        self.estimate_s = 0.0
        self.velocity = np.zeros(3)  #: the target's velocity estimate, m/s
        self.heard_s: float | None = None  #: when the target was last reported
        self.course = 0.0  #: rad, ENU heading of the target's travel
        self.bearing = 0.0  #: rad, ENU: where the vehicle is kept from the target now
        self.adjust = np.zeros(3)  #: the sticks' (height m, distance m, angle rad) on the parameters
        self.holding = True  #: no target to follow: holding where it was
        self.last: TargetReport | None = None  #: the report before

    def report(self, report: TargetReport) -> None:
        """Take a FOLLOW_TARGET (in any mode: the estimate is ready when the mode begins): an
        alpha-beta filter, the position pulled by α = 1 − ``FLW_TGT_RS`` towards each report,
        the velocity by α towards a reported one, else by :data:`VELOCITY_GAIN` of the
        position's surprise per second. A report the same as the last (MAVSDK resends its last
        target every second of its own time) only keeps the target alive: it says nothing new,
        and taken as new it would drag the estimate back."""
        last, self.last = self.last, report
        if last is not None and _same(last, report):  # MAVSDK resends the last target every second
            self.heard_s = report.t_s
            return
        alpha = 1.0 - self.host.param("FLW_TGT_RS")
        if report.position is None:
            if self.estimate is not None and report.velocity is not None:
                self._carry(report.t_s)
                self.velocity = self.velocity + alpha * (report.velocity - self.velocity)
                self.heard_s = report.t_s
            return
        if self.estimate is None:
            self.estimate, self.estimate_s = report.position.copy(), report.t_s
            self.velocity = report.velocity.copy() if report.velocity is not None else np.zeros(3)
        else:
            dt = report.t_s - self.estimate_s
            self._carry(report.t_s)
            surprise = report.position - self.estimate
            self.estimate = self.estimate + alpha * surprise
            if report.velocity is not None:
                self.velocity = self.velocity + alpha * (report.velocity - self.velocity)
            elif dt > 0.0:
                self.velocity = self.velocity + VELOCITY_GAIN * surprise / dt
        self.heard_s = report.t_s

    def _carry(self, t_s: float) -> None:
        """The estimate carried forward at its velocity to ``t_s``."""
        assert self.estimate is not None, "carried only once a position has been reported"
        self.estimate = self.estimate + self.velocity * (t_s - self.estimate_s)
        self.estimate_s = t_s

    def start(self, t_s: float, mode: Mode) -> None:
        """The mode begins: the offset starts from the parameters, the course north."""
        self.adjust = np.zeros(3)
        self.course = NORTH
        self.bearing = self.course - math.radians(self.host.param("FLW_TGT_FA"))
        self.holding = True
        self.guidance.hold()

    def step(self, t_s: float) -> None:
        """One control tick: fly to the follow point of the target's estimate now."""
        host, g = self.host, self.guidance
        here = host.position_enu_m
        if self.estimate is None or self.heard_s is None or t_s - self.heard_s > TARGET_TIMEOUT_S:
            if not self.holding:  # lost: hold where it is until the target is heard again, as PX4 does
                self.holding = True
                g.motion = None
                g.hold()
            return
        self.holding = False
        target = self.estimate + self.velocity * (t_s - self.estimate_s)
        speed = float(np.hypot(self.velocity[0], self.velocity[1]))
        if speed > COURSE_SPEED_MPS:
            self.course = math.atan2(self.velocity[1], self.velocity[0])
        self._take_sticks(t_s)
        distance = max(MIN_DISTANCE_M, host.param("FLW_TGT_DST") + self.adjust[1])
        wanted = self.course - math.radians(host.param("FLW_TGT_FA")) + self.adjust[2]
        turn = math.remainder(wanted - self.bearing, 2.0 * math.pi)
        most = host.param("FLW_TGT_MAX_VEL") / distance * host.dt_s
        self.bearing = bearing = math.remainder(self.bearing + min(max(turn, -most), most), 2.0 * math.pi)
        height = host.param("FLW_TGT_HT") + self.adjust[0]
        base = target[2] if host.param("FLW_TGT_ALT_M") == 2 else host.home_enu_m[2]
        point = np.array([target[0] + distance * math.cos(bearing), target[1] + distance * math.sin(bearing),
                          base + height])
        if host.fence_problem(point) is not None:
            point = here  # the follow point is outside the fence: hold
        look = target[:2] - here[:2]
        if float(np.hypot(*look)) > 1.0:  # face the target, turning at most at MPC_YAWRAUTO_MAX
            turn = math.remainder(math.atan2(look[1], look[0]) - g.yaw, 2.0 * math.pi)
            most = math.radians(host.param("MPC_YAWRAUTO_MAX")) * host.dt_s
            g.yaw = math.remainder(g.yaw + min(max(turn, -most), most), 2.0 * math.pi)
        g.speed = min(g.speed_limit(), speed + g.cruise())
        g.fly(point)
        g.motion = ((float(self.velocity[0]), float(self.velocity[1]), 0.0), (0.0, 0.0, 0.0), 0.0)

    def _take_sticks(self, t_s: float) -> None:
        """The sticks' adjustment of the height, distance and angle, this tick."""
        sticks = self.host.sticks(t_s)
        if sticks is None:
            return
        s, dt = sticks.beyond(self.host.param("MPC_HOLD_DZ")), self.host.dt_s
        distance = max(MIN_DISTANCE_M, self.host.param("FLW_TGT_DST") + self.adjust[1])
        angle_rate = min(ANGLE_RATE_RPS, self.host.param("FLW_TGT_MAX_VEL") / distance)
        self.adjust += (HEIGHT_RATE_MPS * (2.0 * s.throttle - 1.0) * dt, DISTANCE_RATE_MPS * s.pitch * dt,
                        -angle_rate * s.roll * dt)
        self.adjust[1] = max(self.adjust[1], MIN_DISTANCE_M - self.host.param("FLW_TGT_DST"))

    def problem(self, mode: Mode) -> str | None:
        if not self.host.airframe.flies:
            return "not applicable to a ground rover"
        if not self.host.flying:
            return "take off first"
        return None


def _same(a: TargetReport, b: TargetReport) -> bool:
    """Whether two reports give the same position and velocity."""
    def equal(u, v) -> bool:
        return (u is None and v is None) or (u is not None and v is not None and bool(np.array_equal(u, v)))

    return equal(a.position, b.position) and equal(a.velocity, b.velocity)
