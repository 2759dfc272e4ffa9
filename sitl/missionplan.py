"""MAVLink mission items and their validation, for missions, fences and rally points; the
vehicle side of the protocol that carries them is :mod:`sitl.mission_transfer`.

Supported, for :func:`check_items` (anything else is refused with the reason):

- mission (MAV_MISSION_TYPE_MISSION): NAV_WAYPOINT 16, NAV_LOITER_UNLIM 17, NAV_LOITER_TIME 19,
  NAV_RETURN_TO_LAUNCH 20, NAV_LAND 21, NAV_TAKEOFF 22, NAV_DELAY 93 (what MAVSDK sends for a
  ``loiter_time_s``; only its delay form, param1 s), DO_JUMP 177 (param2 repeats, −1 for ever),
  DO_CHANGE_SPEED 178 (ground speed only: param2 m/s, −1 no change, −2 default). No camera
  or gimbal items: these vehicles carry neither. Parameters follow :data:`ITEM_RULES`. A
  ground rover ignores altitudes and drives to a NAV_TAKEOFF's position as to a waypoint,
  as a PX4 rover does (QGroundControl plans start with one); its NAV_LAND is the
  autopilot's: stop and disarm.
- fence (MAV_MISSION_TYPE_FENCE): NAV_FENCE_RETURN_POINT, NAV_FENCE_POLYGON_VERTEX_INCLUSION /
  _EXCLUSION (param1 vertices, consecutive items), NAV_FENCE_CIRCLE_INCLUSION / _EXCLUSION
  (param1 radius m; 0 is no circle, as MAVSDK sends when it has none, taken as PX4 does);
  rally (MAV_MISSION_TYPE_RALLY): NAV_RALLY_POINT. They are checked, stored and served back on
  download; the return flies round the fence plan's zones to home or a rally point
  (:mod:`sitl.modes.rtl`), and the fence enforced in flight is GF_MAX_HOR_DIST / GF_MAX_VER_DIST.
- frames: GLOBAL 0, GLOBAL_RELATIVE_ALT 3, GLOBAL_INT 5, GLOBAL_RELATIVE_ALT_INT 6 for items
  with a position; those and MISSION 2 for items without one (QGC and MAVSDK put DO_ items in
  frame 2, MAVProxy in 0 or 3). NAV_TAKEOFF and NAV_LAND at lat = lon = 0 (or NaN in a legacy
  MISSION_ITEM) mean "where the vehicle is".
- a loop of DO_JUMPs that passes no NAV item would spin without time passing: refused.

MAV_MISSION_TYPE_ALL (255) is accepted only by MISSION_CLEAR_ALL.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mission.dialect import concord as mavlink
from mission.vocabulary import Kind
from sitl.arguments import Arg, Rules, first_problem, positional
from sitl.autopilot_types import FORCE_DISARM, INT32_MAX

MISSION, FENCE, RALLY = mavlink.MAV_MISSION_TYPE_MISSION, mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY
ALL = mavlink.MAV_MISSION_TYPE_ALL
TYPES = (MISSION, FENCE, RALLY)
MAX_ITEMS = 1000  #: per mission type
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})  #: x, y are latitude, longitude (× 1e7 in ITEM_INT)
AMSL_FRAMES = frozenset({0, 5})  #: GLOBAL, GLOBAL_INT: z is an altitude above mean sea level
RELATIVE_FRAMES = frozenset({3, 6})  #: GLOBAL_RELATIVE_ALT(_INT): z is an altitude above home
_FRAMES = frozenset({0, 3, 5, 6})
_RELATIVE = frozenset({3, 6})
WAYPOINT, LOITER_UNLIM, LOITER_TIME, RTL, LAND, TAKEOFF, DELAY, JUMP, SPEED = 16, 17, 19, 20, 21, 22, 93, 177, 178
SET_ACTUATOR, ARM_DISARM = 187, 400
RETURN_POINT, POLY_IN, POLY_OUT, CIRCLE_IN, CIRCLE_OUT, RALLY_POINT = 5000, 5001, 5002, 5003, 5004, 5100
COMMANDS = {
    MISSION: frozenset({WAYPOINT, LOITER_UNLIM, LOITER_TIME, RTL, LAND, TAKEOFF, DELAY, JUMP, SPEED, SET_ACTUATOR,
                        ARM_DISARM}),
    FENCE: frozenset({RETURN_POINT, POLY_IN, POLY_OUT, CIRCLE_IN, CIRCLE_OUT}),
    RALLY: frozenset({RALLY_POINT}),
}
_NAV = frozenset({WAYPOINT, LOITER_UNLIM, LOITER_TIME, RTL, LAND, TAKEOFF, DELAY})  #: they take time
_PLACED = frozenset({WAYPOINT, LOITER_UNLIM, LOITER_TIME, LAND, TAKEOFF}) | COMMANDS[FENCE] | COMMANDS[RALLY]
_ALTITUDE = frozenset({WAYPOINT, LOITER_UNLIM, LOITER_TIME, TAKEOFF, RALLY_POINT})  #: z is used (quad)


def command_name(command: int) -> str:
    """``NAV_WAYPOINT`` for 16: the MAV_CMD name without its prefix, or ``command N``."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"


class Rejection(str):
    """Why items were refused (a str, for STATUSTEXT) carrying ``result``, the MAV_MISSION_RESULT."""

    result: int

    def __new__(cls, text: str, result: int = mavlink.MAV_MISSION_INVALID) -> Rejection:
        self = super().__new__(cls, text)
        self.result = result
        return self


def _e7(degrees: float) -> int | float:
    return round(degrees * 1e7) if math.isfinite(degrees) else degrees


def _int32(v: int | float) -> int:
    return int(round(v)) if math.isfinite(v) and -(2**31) <= round(v) < 2**31 else 0


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it: in global frames x, y are lat/lon × 1e7 (ints).

    Other frames keep x, y as received. A legacy MISSION_ITEM's non-finite lat/lon stays a float
    NaN (and becomes 0 in a MISSION_ITEM_INT).
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int | float = 0
    y: int | float = 0
    z: float = 0.0
    mission_type: int = MISSION

    @classmethod
    def from_msg(cls, msg: mavlink.MAVLink_mission_item_int_message | mavlink.MAVLink_mission_item_message,
                 ) -> MissionItem:
        """From a decoded MISSION_ITEM_INT, or a legacy MISSION_ITEM (degrees → 1e7 ints)."""
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM" and msg.frame in GLOBAL_FRAMES:
            x, y = _e7(x), _e7(y)
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                   msg.param3, msg.param4, x, y, msg.z, getattr(msg, "mission_type", MISSION))

    def _fields(self) -> tuple[int, int, int, int, int, float, float, float, float]:
        return (self.seq, self.frame, self.command, self.current, self.autocontinue,
                self.param1, self.param2, self.param3, self.param4)

    def to_msg(self, mav: mavlink.MAVLink, target_system: int,
               target_component: int) -> mavlink.MAVLink_mission_item_int_message:
        """This item as a MISSION_ITEM_INT for ``target_system``/``target_component``."""
        return mav.mission_item_int_encode(target_system, target_component, *self._fields(),
                                           _int32(self.x), _int32(self.y), self.z, self.mission_type)

    def to_legacy_msg(self, mav: mavlink.MAVLink, target_system: int,
                      target_component: int) -> mavlink.MAVLink_mission_item_message:
        """This item as a legacy MISSION_ITEM (float degrees in global frames)."""
        scale = 1e-7 if self.frame in GLOBAL_FRAMES else 1.0
        return mav.mission_item_encode(target_system, target_component, *self._fields(),
                                       self.x * scale, self.y * scale, self.z, self.mission_type)

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (global frames; NaN otherwise)."""
        return self.x * 1e-7 if self.frame in GLOBAL_FRAMES else math.nan

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (global frames; NaN otherwise)."""
        return self.y * 1e-7 if self.frame in GLOBAL_FRAMES else math.nan

    @property
    def relative_alt(self) -> bool:
        """z is above home (GLOBAL_RELATIVE_ALT frames), not above mean sea level."""
        return self.frame in _RELATIVE

    @property
    def here(self) -> bool:
        """A NAV_TAKEOFF or NAV_LAND at lat = lon = 0 (or NaN): where the vehicle is."""
        unset = [not math.isfinite(v) or v == 0 for v in (self.x, self.y)]
        return self.command in (TAKEOFF, LAND) and all(unset)


_YAW = Arg("yaw", -360.0, 360.0, nan="the present heading")
#: DO_CHANGE_SPEED, as a mission item and as a command: ground speed only (a climb or
#: descent rate is MPC_Z_VEL_MAX_UP's), −1 no change, −2 back to the cruise speed
CHANGE_SPEED: Rules = {1: Arg("speed type", choices=(0.0, 1.0), nan="ground speed"),
                       2: Arg("speed", 0.0, open_low=True, special=(-1.0, -2.0))}
#: DO_SET_ACTUATOR, as a mission item and as a command (:mod:`sitl.outputs`): actuators 1–4
#: −1…1 in param1–4, 5 and 6 the same ×1e7 in x and y (INT32_MAX: unchanged, as NaN is for
#: 1–4), set index 0 in param7 (0 or NaN)
SET_ACTUATOR_RULES: Rules = {
    **{n: Arg(f"actuator {n}", -1.0, 1.0, nan="unchanged") for n in range(1, 5)},
    **{n: Arg(f"actuator {n} (x 1e7)", -1e7, 1e7, special=(float(INT32_MAX),), nan="unchanged") for n in (5, 6)},
    7: Arg("actuator set index", choices=(0.0,), nan="0"),
}
#: the rules of the items' param1–param4 (:mod:`sitl.arguments`); x, y and z depend on the
#: frame and are checked in :func:`_check_item`, DO_JUMP's target in :func:`_check_structure`
ITEM_RULES: dict[int, Rules] = {
    WAYPOINT: {1: Arg("hold time", 0.0, nan="none"), 2: Arg("acceptance radius", 0.0, nan="NAV_ACC_RAD"),
               4: _YAW},
    LOITER_UNLIM: {4: _YAW},
    LOITER_TIME: {1: Arg("loiter time", 0.0)},
    TAKEOFF: {4: _YAW},
    LAND: {4: _YAW},
    DELAY: {1: Arg("delay", 0.0)},
    JUMP: {2: Arg("repeat count", -1.0, integral=True)},
    SPEED: CHANGE_SPEED,
    SET_ACTUATOR: SET_ACTUATOR_RULES,
    # as PX4 takes it in any frame; its x, y (unset: INT32_MAX) and z are not used
    ARM_DISARM: {1: Arg("arm", choices=(0.0, 1.0)),
                 2: Arg("force", choices=(0.0, float(FORCE_DISARM)), nan="not forced")},
    POLY_IN: {1: Arg("vertex count", 3.0, integral=True)},
    POLY_OUT: {1: Arg("vertex count", 3.0, integral=True)},
    # radius 0: no circle, what MAVSDK sends when it has none (PX4 takes and ignores it)
    CIRCLE_IN: {1: Arg("radius", 0.0)},
    CIRCLE_OUT: {1: Arg("radius", 0.0)},
}


#: MAV_MISSION_RESULT of a bad param<n>
_INVALID = {1: mavlink.MAV_MISSION_INVALID_PARAM1, 2: mavlink.MAV_MISSION_INVALID_PARAM2,
            3: mavlink.MAV_MISSION_INVALID_PARAM3, 4: mavlink.MAV_MISSION_INVALID_PARAM4,
            5: mavlink.MAV_MISSION_INVALID_PARAM5_X, 6: mavlink.MAV_MISSION_INVALID_PARAM6_Y,
            7: mavlink.MAV_MISSION_INVALID_PARAM7}


def _whole(v: float, low: int) -> bool:
    return math.isfinite(v) and v == int(v) and v >= low


def _check_item(it: MissionItem, kind: str) -> tuple[int, str] | None:
    M, cmd = mavlink, it.command
    if cmd not in COMMANDS[it.mission_type]:
        return M.MAV_MISSION_UNSUPPORTED, "command not supported"
    if it.frame not in (_FRAMES if cmd in _PLACED else _FRAMES | {M.MAV_FRAME_MISSION}):
        entry = M.enums["MAV_FRAME"].get(it.frame)
        return M.MAV_MISSION_UNSUPPORTED_FRAME, f"frame {entry.name if entry else it.frame} not supported"
    if cmd in _PLACED and not it.here:
        for v, limit, what, code in ((it.x, 90e7, "latitude", M.MAV_MISSION_INVALID_PARAM5_X),
                                     (it.y, 180e7, "longitude", M.MAV_MISSION_INVALID_PARAM6_Y)):
            if not (math.isfinite(v) and abs(v) <= limit):
                return code, f"{what} {v * 1e-7:g} is not a valid coordinate"
    if kind == Kind.QUAD and cmd in _ALTITUDE:
        if (problem := Arg("altitude").problem(it.z)) is not None:
            return M.MAV_MISSION_INVALID_PARAM7, problem
        if it.relative_alt and (it.z < 0 or (cmd == TAKEOFF and it.z <= 0)):
            return M.MAV_MISSION_INVALID_PARAM7, f"altitude {it.z:g} m is not above home"
    if cmd == DELAY and it.param1 == -1:
        return M.MAV_MISSION_INVALID_PARAM1, "waiting for a time of day is not supported"
    params = (it.param1, it.param2, it.param3, it.param4, float(it.x), float(it.y), it.z)
    unused_in = range(1, 5) if positional(it.frame, True) else range(1, 8)
    if (found := first_problem(ITEM_RULES.get(cmd, {}), params, cmd, unused_in)) is not None:
        n, problem = found
        return _INVALID[n], problem
    return None


def fence_shapes(items: Sequence[MissionItem]) -> list[tuple[int, list[MissionItem]]]:
    """A checked fence plan's shapes, in order, each as (command, its items): a polygon's
    consecutive vertices (param1 of them), a circle alone (one of radius 0, MAVSDK's "no
    circle", is left out); the return point is no shape."""
    shapes, k = [], 0
    while k < len(items):
        item = items[k]
        if item.command in (POLY_IN, POLY_OUT):
            shapes.append((item.command, list(items[k:k + int(item.param1)])))
            k += int(item.param1)
            continue
        if item.command in (CIRCLE_IN, CIRCLE_OUT) and item.param1 > 0:
            shapes.append((item.command, [item]))
        k += 1
    return shapes


def _check_structure(items: Sequence[MissionItem]) -> Rejection | None:
    n, i = len(items), 0
    for k, it in enumerate(items):
        if it.command == JUMP and not (_whole(it.param1, 0) and it.param1 < n):
            return Rejection(f"item {k} (DO_JUMP): target {it.param1:g} is not an item of this mission",
                             mavlink.MAV_MISSION_INVALID_PARAM1)
    while i < n:  # a polygon of N vertices is N consecutive items of one command, each saying N
        it = items[i]
        if it.command not in (POLY_IN, POLY_OUT):
            i += 1
            continue
        count = int(it.param1)
        if any(g.command != it.command or g.param1 != it.param1 for g in items[i:i + count]) or i + count > n:
            return Rejection(f"item {i} ({command_name(it.command)}): a polygon of {count} vertices needs "
                             f"{count} consecutive items", mavlink.MAV_MISSION_INVALID)
        i += count
    if (looped := _spin(items)) is not None:
        return Rejection(f"item {looped} ({command_name(items[looped].command)}): in a DO_JUMP loop with no "
                         "navigation item", mavlink.MAV_MISSION_INVALID)
    return None


def _next(items: Sequence[MissionItem], i: int) -> list[int]:
    """The non-NAV items executed right after non-NAV item i (its successor, a DO_JUMP's target)."""
    nexts = [i + 1] + ([int(items[i].param1)] if items[i].command == JUMP else [])
    return [j for j in nexts if j < len(items) and items[j].command not in _NAV]


def _spin(items: Sequence[MissionItem]) -> int | None:
    """An item on a cycle of DO_ items only (which would loop with no time passing), or None."""
    state = [0] * len(items)  # 0 unseen, 1 on the depth-first stack, 2 done
    for start, it in enumerate(items):
        if state[start] or it.command in _NAV:
            continue
        state[start], stack = 1, [(start, iter(_next(items, start)))]
        while stack:
            i, nexts = stack[-1]
            j = next(nexts, None)
            if j is None:
                state[i] = 2
                stack.pop()
            elif state[j] == 1:
                return i
            elif state[j] == 0:
                state[j] = 1
                stack.append((j, iter(_next(items, j))))
    return None


def check_items(items: Sequence[MissionItem], kind: str, mission_type: int = MISSION) -> Rejection | None:
    """None if every item can be stored and executed by a ``kind`` ("quad" or "rover") vehicle.

    Otherwise one line saying which item and why, as a :class:`Rejection` (a str) whose
    ``result`` is the MAV_MISSION_RESULT for MISSION_ACK.
    """
    if kind not in (Kind.QUAD, Kind.ROVER):
        raise ValueError(f"vehicle kind is 'quad' or 'rover', not {kind!r}")
    if mission_type not in TYPES:
        return Rejection(f"mission type {mission_type} cannot be stored", mavlink.MAV_MISSION_UNSUPPORTED)
    if len(items) > MAX_ITEMS:
        return Rejection(f"{len(items)} items: at most {MAX_ITEMS} fit", mavlink.MAV_MISSION_NO_SPACE)
    for i, it in enumerate(items):
        if it.seq != i:
            return Rejection(f"item {i} has seq {it.seq}: items are numbered 0, 1, 2, ...",
                             mavlink.MAV_MISSION_INVALID_SEQUENCE)
        if it.mission_type != mission_type:
            return Rejection(f"item {i} is of mission type {it.mission_type}, not {mission_type}")
        if (problem := _check_item(it, kind)) is not None:
            return Rejection(f"item {i} ({command_name(it.command)}): {problem[1]}", problem[0])
    return _check_structure(items)
