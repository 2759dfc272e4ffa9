"""RETURN: return to launch, as PX4's RTL flies it.

A quadrotor climbs to ``RTL_RETURN_ALT`` above home (or stays higher), flies to its
destination at that altitude and lands there (on the ground already, it just lands and
disarms); a robot drives there and stops ("Returned home"). The same steps serve a
mission's RETURN_TO_LAUNCH item.

The destination is home or a rally point (the rally plan's NAV_RALLY_POINT items), by
``RTL_TYPE`` as PX4's navigator chooses it, direct: 0, 3 and 6 the closest of home and the
rally points (6 is "home if the battery allows": Concord's battery gives no estimate of
the time it has left, and then PX4 takes the closest too); 1 a rally point before home; 5
the closest rally point only; 2 and 4 (a mission's landing or its reverse path) home, the
path not flown. A rally point must be :data:`CLOSER_M` closer than what it would replace,
and with 0, 1 and 3 one within :data:`NEAR_HOME_M` of home is home's. Without rally points
every type returns home. The choice is made when the return begins.

The way there is direct unless the fence plan (its polygons and circles) is in the way:
then it flies through the corners of the shortest path round its exclusion zones and
inside its inclusion zones, :data:`AVOID_MARGIN_M` clear of them
(:func:`sitl.fence_route.route`), as PX4's geofence avoidance planner does
(``GF_AVOID_NODES`` 0 turns it off). Without such a path it flies direct, and says so.
"""

from __future__ import annotations

import numpy as np

from mission.dialect import concord as mav
from mission.wire.modes import Mode
from sitl.autopilot_types import Action, Phase
from sitl.fence_route import Zones, route
from sitl.missionplan import CIRCLE_IN, CIRCLE_OUT, POLY_IN, POLY_OUT, fence_shapes
from sitl.modes.base import FlightMode, Host

CLOSER_M = 2.0  #: PX4's MIN_DIST_THRESHOLD: a rally point wins only by this much
NEAR_HOME_M = 20.0  #: PX4's kLandApproachAssociationDistanceM: a rally point this near home is home's
RALLY_POINT = mav.MAV_CMD_NAV_RALLY_POINT
AVOID_MARGIN_M = 5.0  #: how far the return's path keeps from the fence plan's zones


class ReturnMode(FlightMode):
    """Return-to-launch (also a mission's RETURN_TO_LAUNCH item); its step is the
    guidance's phase (:class:`~sitl.autopilot_types.Phase`)."""

    modes = (Mode.RETURN,)

    def __init__(self, host: Host) -> None:
        super().__init__(host)
        self.destination = np.array(host.home_enu_m, float)  #: where it returns to (ENU, m; z: home's)
        self.corners: list[tuple[float, float]] = []  #: the way there, horizontally, the destination last

    def start(self, t_s: float, mode: Mode = Mode.RETURN) -> None:
        """Begin: choose the destination and the way there, then climb first (a robot: drive)."""
        self.destination = self.choose()
        if not np.allclose(self.destination[:2], self.host.home_enu_m[:2]):
            self.host.say(mav.MAV_SEVERITY_INFO, "Return: to the closest rally point")
        self.corners = self.way()
        self.guidance.phase = Phase.CLIMB

    def way(self) -> list[tuple[float, float]]:
        """The corners to fly through to the destination: round the fence plan's zones."""
        goal = (float(self.destination[0]), float(self.destination[1]))
        zones = self.zones()
        if zones is None or self.host.param("GF_AVOID_NODES") == 0:
            return [goal]
        here = self.host.position_enu_m
        path = route(zones, (float(here[0]), float(here[1])), goal, AVOID_MARGIN_M)
        if path is None:
            self.host.say(mav.MAV_SEVERITY_WARNING, "Return: no way round the geofence, flying direct")
            return [goal]
        return path

    def zones(self) -> Zones | None:
        """The fence plan's polygons and circles in the arena frame (None: it has none)."""
        polygons: dict[int, list] = {POLY_IN: [], POLY_OUT: []}
        circles: dict[int, list] = {CIRCLE_IN: [], CIRCLE_OUT: []}
        for command, items in fence_shapes(self.host.missions[mav.MAV_MISSION_TYPE_FENCE]):
            points = [self.host.item_position(item)[:2] for item in items]
            if command in polygons:
                polygons[command].append(np.array(points, float))
            else:
                circles[command].append((float(points[0][0]), float(points[0][1]), float(items[0].param1)))
        if not any(polygons.values()) and not any(circles.values()):
            return None
        return Zones(tuple(polygons[POLY_IN]), tuple(polygons[POLY_OUT]), tuple(circles[CIRCLE_IN]),
                     tuple(circles[CIRCLE_OUT]))

    def choose(self) -> np.ndarray:
        """The destination ``RTL_TYPE`` gives from here (see the module docstring)."""
        host = self.host
        home = np.array(host.home_enu_m, float)
        rtl_type = int(host.param("RTL_TYPE"))
        here = host.position_enu_m[:2]
        rally = [host.item_position(item) for item in host.missions[mav.MAV_MISSION_TYPE_RALLY]
                 if item.command == RALLY_POINT and not item.here]
        if rtl_type not in (1, 5, 6):
            rally = [p for p in rally if np.linalg.norm(p[:2] - home[:2]) > NEAR_HOME_M]
        if rtl_type in (2, 4) or not rally:
            return home
        best, best_m = home, np.inf if rtl_type in (1, 5) else float(np.linalg.norm(home[:2] - here))
        for point in rally:
            distance = float(np.linalg.norm(point[:2] - here))
            if distance + CLOSER_M < best_m:
                best, best_m = point, distance
        return np.array([best[0], best[1], home[2]])

    def step(self, t_s: float) -> None:
        self.advance(t_s)

    def advance(self, t_s: float) -> bool:
        """One tick of return-to-launch; True once it is home and down (or stopped)."""
        host, g = self.host, self.guidance
        here = host.position_enu_m
        goal = self.destination
        if not host.airframe.flies:
            if g.phase == Phase.CLIMB:
                g.phase = Phase.RETURN
                g.fly(np.array([goal[0], goal[1], 0.0]))
            if g.phase == Phase.RETURN and g.arrived():
                g.phase = Phase.HOME
                g.idle()
                host.say(mav.MAV_SEVERITY_INFO, "Returned home")
            return g.phase == Phase.HOME
        if g.phase == Phase.CLIMB:
            if not host.flying and g.action != Action.FLY:
                g.phase = Phase.LAND  # on the ground at RTL: nothing to climb to, land (disarm)
                g.land(here)
                return False
            alt = max(here[2], goal[2] + host.param("RTL_RETURN_ALT"))
            g.phase = Phase.CLIMBING
            g.fly(np.array([here[0], here[1], alt]))
        if g.phase == Phase.CLIMBING and g.arrived():
            g.phase = Phase.RETURN
            g.fly(np.array([*self.corners[0], g.target[2]]))
        if g.phase == Phase.RETURN and g.arrived():
            if len(self.corners) > 1:  # a corner of the way round the fence: on to the next
                self.corners.pop(0)
                g.fly(np.array([*self.corners[0], g.target[2]]))
                return False
            g.phase = Phase.LAND
            g.land(g.target)
        return g.phase == Phase.LAND and not host.armed
