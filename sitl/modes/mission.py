"""MISSION: the autopilot's mission executor, PX4's way (one module a mode, as PX4's navigator).

It keeps the uploaded plans (mission, fence, rally: :attr:`MissionMode.missions`), the
current item and the MISSION_STATE, and runs the items: a quadrotor not yet in the air
first takes off to the first navigation item's altitude (at least ``MIS_TAKEOFF_ALT``);
waypoints, loiters, take-offs and landings are flown through the autopilot's guidance
(a landing over its point first, as PX4 does; a robot stops and disarms), RETURN_TO_LAUNCH
runs the autopilot's return, DO_CHANGE_SPEED and DO_JUMP act at once. An item is reached
within its acceptance radius (``NAV_ACC_RAD`` unless it sets its own), and held for its
hold time. Items the fence (as it stands, around the present home) does not allow are
refused at upload, and hold the mission if home has moved since.
"""

from __future__ import annotations

import math

import numpy as np

from mission.dialect import concord as mav
from mission.frames import heading_to_yaw
from mission.wire.modes import Mode
from sitl.autopilot_types import (
    ACCEPTED,
    FORCE_DISARM,
    INT32_MAX,
    Action,
    ItemReached,
    MissionChanged,
    Phase,
    Result,
    failed,
)
from sitl.missionplan import MissionItem, check_items, command_name
from sitl.modes.base import FlightMode, Host
from sitl.modes.rtl import ReturnMode

NAV_COMMANDS = {
    mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TIME,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_TAKEOFF,
}


class MissionMode(FlightMode):
    """MISSION: the plans uploaded, the current item and the mission's state."""

    modes = (Mode.MISSION,)

    def __init__(self, host: Host) -> None:
        super().__init__(host)
        self.returning = ReturnMode(host)  #: a RETURN_TO_LAUNCH item's return
        self.missions: dict[int, list[MissionItem]] = {
            mav.MAV_MISSION_TYPE_MISSION: [], mav.MAV_MISSION_TYPE_FENCE: [], mav.MAV_MISSION_TYPE_RALLY: []
        }
        self.seq = 0  #: the current mission item
        self.state = mav.MISSION_STATE_NO_MISSION  #: MISSION_STATE
        self._jumps: dict[int, int] = {}  #: DO_JUMP seq → jumps left
        self._item_started_s: float | None = None
        self._item_reached_s: float | None = None


    def replace(self, mission_type: int, items: list[MissionItem]) -> str | None:
        """Store an uploaded mission (fence, rally) whole, or say why not (nothing changes)."""
        if mission_type not in self.missions:
            return f"mission type {mission_type} not supported"
        problem = check_items(items, self.host.kind, mission_type)
        if problem is not None:
            return problem
        if (outside := self._outside_fence(mission_type, items)) is not None:
            # PX4 takes such a mission and says so; flown, the vehicle holds before that item
            self.host.say(mav.MAV_SEVERITY_WARNING, f"Mission: {outside}: it will hold there")
        self.missions[mission_type] = list(items)
        if mission_type == mav.MAV_MISSION_TYPE_MISSION:
            self._jumps = {}
            self.seq = 0
            self.set_state(mav.MISSION_STATE_NOT_STARTED if items else mav.MISSION_STATE_NO_MISSION)
            if self.host.mode is Mode.MISSION:
                self.host.enter(self.host.t_s, Mode.HOLD) if not items else self.start(self.host.t_s)
        return None

    def _outside_fence(self, mission_type: int, items: list[MissionItem]) -> str | None:
        """The first mission item whose position is outside the fence (as it stands now,
        around the present home) or below the floor, and why; None if all are inside."""
        if mission_type != mav.MAV_MISSION_TYPE_MISSION:
            return None  # fence and rally items are stored, not flown to
        for item in items:
            if item.command in NAV_COMMANDS and item.command != mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                if (problem := self.host.fence_problem(self.host.item_position(item))) is not None:
                    return f"item {item.seq} ({command_name(item.command)}) is {problem}"
        return None

    def clear(self, mission_type: int) -> None:
        """MISSION_CLEAR_ALL for one type (or MAV_MISSION_TYPE_ALL)."""
        types = list(self.missions) if mission_type == mav.MAV_MISSION_TYPE_ALL else [mission_type]
        for kind in types:
            if kind in self.missions:
                self.replace(kind, [])

    def set_current(self, t_s: float, seq: int) -> Result:
        """Make ``seq`` the current mission item (MISSION_SET_CURRENT, DO_SET_MISSION_CURRENT)."""
        items = self.missions[mav.MAV_MISSION_TYPE_MISSION]
        if not 0 <= seq < len(items):
            return failed(f"no mission item {seq}")
        self.seq = seq
        self._jumps = {}
        if self.state == mav.MISSION_STATE_COMPLETE:
            self.state = mav.MISSION_STATE_NOT_STARTED
        self.host.emit(MissionChanged())
        if self.host.mode is Mode.MISSION and self.host.armed:
            self.set_state(mav.MISSION_STATE_ACTIVE)
            self._begin_item(t_s)
        return ACCEPTED

    def set_state(self, state: int) -> None:
        """Change the MISSION_STATE (the face is told)."""
        if state != self.state:
            self.state = state
            self.host.emit(MissionChanged())

    def problem(self, mode: Mode) -> str | None:
        return None if self.missions[mav.MAV_MISSION_TYPE_MISSION] else "no mission"

    def leave(self, t_s: float) -> None:
        if self.state == mav.MISSION_STATE_ACTIVE:
            self.set_state(mav.MISSION_STATE_PAUSED)

    def start(self, t_s: float, mode: Mode = Mode.MISSION) -> None:
        """The mode is entered (or a new mission uploaded in it): start, or go on from the current item."""
        items = self.missions[mav.MAV_MISSION_TYPE_MISSION]
        if self.state == mav.MISSION_STATE_COMPLETE:
            self.seq = 0
            self._jumps = {}
        self.guidance.hold()
        if not self.host.armed or not items:
            return
        self.set_state(mav.MISSION_STATE_ACTIVE)
        if self.host.airframe.flies and not self.host.flying:
            self.guidance.phase = Phase.MISSION_TAKEOFF
            alt = self._first_altitude(items)
            here = self.host.position_enu_m
            self.guidance.fly(np.array([here[0], here[1], self.host.home_enu_m[2] + alt]))
            return
        self._begin_item(t_s)

    def _first_altitude(self, items: list[MissionItem]) -> float:
        """The altitude above home to take off to before a mission: its first
        navigation item's, at least ``MIS_TAKEOFF_ALT``."""
        for item in items[self.seq:]:
            if item.command in NAV_COMMANDS and item.command != mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                above_home = self.host.item_position(item)[2] - self.host.home_enu_m[2]
                return max(self.host.param("MIS_TAKEOFF_ALT"), above_home)
        return self.host.param("MIS_TAKEOFF_ALT")

    def _begin_item(self, t_s: float) -> None:
        """Start the current item; DO items act at once and the mission moves on."""
        items = self.missions[mav.MAV_MISSION_TYPE_MISSION]
        for _ in range(4 * len(items) + 1):  # DO_JUMP loops end: each jump has a count
            if self.seq >= len(items):
                self.finish()
                return
            item = items[self.seq]
            self._item_started_s, self._item_reached_s = t_s, None
            self.host.emit(MissionChanged())
            c = item.command
            if c in NAV_COMMANDS and c != mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                problem = self.host.fence_problem(self.host.item_position(item))
                if problem is not None:  # home has moved since the upload
                    self.host.say(mav.MAV_SEVERITY_WARNING, f"Mission: item {item.seq} is {problem}; holding")
                    self.host.enter(t_s, Mode.HOLD)
                    return
            if c == mav.MAV_CMD_DO_CHANGE_SPEED:
                if item.param2 > 0:
                    self.guidance.speed = min(item.param2, self.guidance.speed_limit())
                elif item.param2 == -2:
                    self.guidance.speed = self.guidance.cruise()
                self.seq += 1
            elif c == mav.MAV_CMD_DO_SET_ACTUATOR:
                xy = (math.nan if v == INT32_MAX else v * 1e-7 for v in (item.x, item.y))
                self.host.actuators.set((item.param1, item.param2, item.param3, item.param4, *xy))
                self.seq += 1
            elif c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
                if item.param1 == 1.0:
                    self.host.arm(t_s)
                elif not self.host.flying or item.param2 == FORCE_DISARM:
                    self.host.disarm(t_s, force=True, why="mission")
                self.seq += 1
            elif c == mav.MAV_CMD_DO_JUMP:
                left = self._jumps.get(item.seq, int(item.param2))
                if left == 0:
                    self.seq += 1
                    continue
                if left > 0:
                    self._jumps[item.seq] = left - 1
                self.seq = int(item.param1)
            elif c == mav.MAV_CMD_NAV_LAND:
                target = self.host.item_position(item)
                here = self.host.position_enu_m
                if not self.host.airframe.flies:
                    self.guidance.idle()
                elif np.linalg.norm(target[:2] - here[:2]) > self.host.param("NAV_ACC_RAD"):
                    self.guidance.phase = Phase.APPROACH  # fly over the landing point first, as PX4 does
                    self.guidance.fly(np.array([target[0], target[1], here[2]]))
                else:
                    self.guidance.land(here)
                return
            elif c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                self.returning.start(t_s)
                return
            elif c == mav.MAV_CMD_NAV_TAKEOFF:
                target = self.host.item_position(item)
                here = self.host.position_enu_m
                self.guidance.fly(np.array([here[0], here[1], target[2]]) if item.here else target)
                return
            elif c == mav.MAV_CMD_NAV_DELAY:
                self.guidance.hold()
                return
            else:  # waypoints and loiters
                self.guidance.fly(self.host.item_position(item), self._pass_speed(items, item))
                if c == mav.MAV_CMD_NAV_WAYPOINT and math.isfinite(item.param4):
                    self.guidance.yaw = float(heading_to_yaw(math.radians(item.param4)))
                return
        self.host.say(mav.MAV_SEVERITY_WARNING, "Mission: DO_JUMP loop without a navigation item; holding")
        self.finish()

    def _pass_speed(self, items: list[MissionItem], item: MissionItem) -> float:
        """How fast a waypoint with no hold time is passed when a waypoint follows it: the
        cruise speed times the cosine of the turn there (full speed straight on, stopped
        at a right angle or more), as PX4 flies through its waypoints; 0 (stopped) otherwise."""
        hold = item.param1 if math.isfinite(item.param1) else 0.0
        later = [i for i in items[item.seq + 1:] if i.command in NAV_COMMANDS]
        if item.command != mav.MAV_CMD_NAV_WAYPOINT or hold > 0.0 or not later \
                or later[0].command != mav.MAV_CMD_NAV_WAYPOINT or not self.host.airframe.flies:
            return 0.0
        here, there, then = (self.host.position_enu_m, self.host.item_position(item),
                             self.host.item_position(later[0]))
        a, b = (there - here)[:2], (then - there)[:2]
        na, nb = float(np.hypot(*a)), float(np.hypot(*b))
        if na < 1e-6 or nb < 1e-6:
            return 0.0
        return self.guidance.speed * max(0.0, float(a @ b) / (na * nb))

    def step(self, t_s: float) -> None:
        """One control tick in MISSION: the take-off, the current item's progress."""
        items = self.missions[mav.MAV_MISSION_TYPE_MISSION]
        if self.state != mav.MISSION_STATE_ACTIVE:
            return
        if self.guidance.phase == Phase.MISSION_TAKEOFF:
            if self.guidance.arrived():
                self.guidance.phase = None
                self._begin_item(t_s)
            return
        if self.seq >= len(items):
            return
        item = items[self.seq]
        c = item.command
        if c == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            if self.returning.advance(t_s) or (not self.host.airframe.flies and self.guidance.phase == Phase.HOME):
                self._reached(t_s, item)
            return
        if c == mav.MAV_CMD_NAV_LAND:
            if not self.host.airframe.flies:
                self.host.disarm(t_s, why="landed")
                self._reached(t_s, item)
            elif self.guidance.phase == Phase.APPROACH and self.guidance.arrived():
                self.guidance.phase = None
                self.guidance.land(self.guidance.target)
            return  # a quadrotor's landing completes in _after_step, at its disarm
        if c == mav.MAV_CMD_NAV_LOITER_UNLIM:
            return
        radius = item.param2 if c == mav.MAV_CMD_NAV_WAYPOINT else None
        if self._item_reached_s is None:
            if not self.guidance.arrived(radius):
                return
            self._item_reached_s = t_s
            self.host.emit(ItemReached(item.seq))
        held = c in (mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_DELAY)
        hold = item.param1 if held else 0.0
        if t_s - self._item_reached_s >= (hold if math.isfinite(hold) else 0.0):
            self.seq += 1
            self._begin_item(t_s)

    def _reached(self, t_s: float, item: MissionItem) -> None:
        self.host.emit(ItemReached(item.seq))
        self.seq += 1
        self._begin_item(t_s)

    def finish(self) -> None:
        """The mission is complete: its last item current, the vehicle holding if it was flying."""
        items = self.missions[mav.MAV_MISSION_TYPE_MISSION]
        self.seq = max(0, len(items) - 1) if items else 0
        self.set_state(mav.MISSION_STATE_COMPLETE)
        self.host.say(mav.MAV_SEVERITY_INFO, "Mission finished")
        if self.host.armed and self.guidance.action == Action.FLY:
            self.guidance.hold()
