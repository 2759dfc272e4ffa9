"""The commands an autopilot carries out (COMMAND_LONG / COMMAND_INT), with PX4's acks.

Each command has a row in :data:`COMMANDS`: its handler and the rules of the parameters
it uses (:mod:`sitl.arguments`). A parameter out of its range is DENIED and nothing
moves; a command with no row is UNSUPPORTED, with the reason where a Qball-X4 or a Qbot
lacks the hardware (:data:`NOT_HERE`). Handlers use only the autopilot's public face.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from mission.dialect import concord as mav
from mission.frames import heading_to_yaw
from mission.wire.modes import Mode
from sitl.arguments import ALTITUDE, LATITUDE, LONGITUDE, Arg, Rules, argument_problem
from sitl.autopilot_types import ACCEPTED, FORCE_DISARM, MAX_SPEED_MPS, Command, Result, denied, unsupported
from sitl.missionplan import CHANGE_SPEED, ITEM_RULES, MAX_ITEMS, command_name
from sitl.modes.orbit import MAX_ORBIT_RADIUS_M

if TYPE_CHECKING:
    from sitl.autopilot import Autopilot

#: Why the commands for what a Qball-X4 or a Qbot does not carry are UNSUPPORTED (what
#: MAVSDK's camera, gimbal, gripper, winch and calibration examples send the autopilot)
NOT_HERE = {
    mav.MAV_CMD_DO_GRIPPER: "there is no gripper",
    mav.MAV_CMD_DO_WINCH: "there is no winch",
    mav.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: "there is no gimbal",
    mav.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE: "there is no gimbal",
    mav.MAV_CMD_DO_MOUNT_CONTROL: "there is no gimbal",
    mav.MAV_CMD_DO_SET_ROI_LOCATION: "there is no gimbal or camera to point",
    mav.MAV_CMD_DO_DIGICAM_CONTROL: "there is no camera",
    mav.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "there is no camera",
    mav.MAV_CMD_IMAGE_START_CAPTURE: "there is no camera",
    mav.MAV_CMD_VIDEO_START_CAPTURE: "there is no camera",
    mav.MAV_CMD_SET_CAMERA_MODE: "there is no camera",
    mav.MAV_CMD_PREFLIGHT_CALIBRATION: "the simulated sensors need no calibration",
    mav.MAV_CMD_DO_PARACHUTE: "there is no parachute",
    mav.MAV_CMD_DO_SET_SERVO: "no free servo outputs: the motors (wheels) are the autopilot's",
}


def carry_out(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    """Carry out ``cmd`` on ``ap``; the result is what COMMAND_ACK says."""
    entry = COMMANDS.get(cmd.command)
    handler, rules = entry if entry is not None else (None, {})
    is_int, cmd = cmd.is_int, cmd.in_degrees()  # COMMAND_INT's x, y, z in a frame are a position, not unused
    problem = argument_problem(rules, cmd.params, cmd.command, cmd.frame, is_int)
    if handler is None and (problem is None or cmd.command not in ITEM_RULES):
        # a mission item's command PX4 does not take as a command: a parameter it cannot have is said first
        why = NOT_HERE.get(cmd.command, "not supported")
        return unsupported(f"{command_name(cmd.command)}: {why}")
    if problem is not None or handler is None:
        return denied(f"{command_name(cmd.command)}: {problem}")
    return handler(ap, t_s, cmd)


def _set_mode(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    base, main, sub = (int(p) for p in cmd.params[:3])
    if not base & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return unsupported("only PX4 custom modes are supported")
    mode = Mode.from_custom(main, sub)
    if mode is None:
        return unsupported(f"no mode {main}/{sub}")
    return ap.set_mode(t_s, mode)


def _arm(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    if cmd.params[0] == 1.0:
        return ap.arm(t_s)
    return ap.disarm(t_s, cmd.params[1] == FORCE_DISARM)


def _takeoff(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    """MAV_CMD_NAV_TAKEOFF: :meth:`sitl.modes.takeoff.TakeoffMode.command`."""
    return ap.takeoff.command(t_s, cmd)


def _mode_command(mode: Mode) -> Callable[[Autopilot, float, Command], Result]:
    """A command that only enters ``mode`` (LAND, RETURN_TO_LAUNCH, LOITER_UNLIM)."""
    return lambda ap, t_s, cmd: ap.set_mode(t_s, mode)


def _reposition(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    target = ap.command_position(cmd)
    problem = ap.fence_problem(target)
    if problem is not None:
        return denied(f"reposition: {problem}")
    if not ap.armed:
        return denied("reposition: not armed")
    if ap.airframe.flies and not ap.flying:
        return denied("reposition: take off first")
    result = ap.set_mode(t_s, Mode.HOLD)
    if not result.accepted:
        return result
    g = ap.guidance
    speed = cmd.params[0]
    if speed > 0:  # NaN and -1: the cruise speed HOLD has just set
        g.speed = min(speed, g.speed_limit())
    yaw = cmd.params[3]
    if math.isfinite(yaw):
        g.yaw = float(heading_to_yaw(yaw))
    g.fly(target)
    return ACCEPTED


def _orbit(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    """MAV_CMD_DO_ORBIT: :meth:`sitl.modes.orbit.OrbitMode.command`."""
    return ap.orbit.command(t_s, cmd)


def _inject_failure(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    """MAV_CMD_INJECT_FAILURE (:mod:`sitl.failures`), only with ``SYS_FAILURE_EN`` 1."""
    if ap.param("SYS_FAILURE_EN") != 1:
        return denied("failure injection disabled (SYS_FAILURE_EN 0)")
    instance = 0 if math.isnan(cmd.params[2]) else int(cmd.params[2])
    failures, result = ap.failures.inject(ap.kind, int(cmd.params[0]), int(cmd.params[1]), instance)
    if result.accepted:
        ap.set_failures(failures)
    return result


def _change_speed(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    g, speed = ap.guidance, cmd.params[1]
    if speed == -2.0:
        g.speed = g.cruise()
    elif speed != -1.0:
        g.speed = min(speed, g.speed_limit())  # faster than the vehicle can: its limit, as PX4
    return ACCEPTED


def _set_home(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    if cmd.params[0] == 1.0:
        ap.home_enu_m = ap.position_enu_m
        return ACCEPTED
    target = ap.command_position(cmd)
    problem = ap.fence_problem(target)
    if problem is not None:
        return denied(f"set home: {problem}")
    ap.home_enu_m = np.asarray(target, float)
    return ACCEPTED


def _mission_current(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    seq = int(cmd.params[0])
    return ap.set_current(t_s, ap.mission_seq if seq == -1 else seq)


def _mission_start(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    first = cmd.params[0]
    if first > 0:  # NaN and 0: from the current item
        result = ap.set_current(t_s, int(first))
        if not result.accepted:
            return result
    return ap.set_mode(t_s, Mode.MISSION)


def _set_actuator(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    """MAV_CMD_DO_SET_ACTUATOR: the spare outputs' actuator set (:mod:`sitl.outputs`)."""
    problem = ap.actuators.set(cmd.params[:6])
    return ACCEPTED if problem is None else denied(f"DO_SET_ACTUATOR: {problem}")


def _storage(ap: Autopilot, t_s: float, cmd: Command) -> Result:
    return ACCEPTED  # parameters are written at every change and read at start


#: Every command the autopilot carries out: its handler and the rules of the parameters
#: it uses (index 1–7 → :class:`sitl.arguments.Arg`; the others are ignored, as PX4 does).
#: Positions then meet the fence (:meth:`sitl.autopilot.Autopilot.fence_problem`) in the handler.
COMMANDS: dict[int, tuple[Callable[[Autopilot, float, Command], Result], Rules]] = {
    mav.MAV_CMD_DO_SET_MODE: (_set_mode, {
        1: Arg("mode flags", 0, 255, integral=True),
        2: Arg("custom mode", 0, 255, integral=True),
        3: Arg("custom submode", 0, 255, integral=True)}),
    mav.MAV_CMD_COMPONENT_ARM_DISARM: (_arm, {
        1: Arg("arm", choices=(0.0, 1.0)),
        2: Arg("force", choices=(0.0, FORCE_DISARM), nan="not forced")}),
    mav.MAV_CMD_NAV_TAKEOFF: (_takeoff, {
        7: Arg("altitude", nan="MIS_TAKEOFF_ALT above home")}),
    mav.MAV_CMD_NAV_LAND: (_mode_command(Mode.LAND), {}),
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: (_mode_command(Mode.RETURN), {}),
    mav.MAV_CMD_NAV_LOITER_UNLIM: (_mode_command(Mode.HOLD), {}),
    mav.MAV_CMD_DO_REPOSITION: (_reposition, {
        1: Arg("speed", 0.0, open_low=True, special=(-1.0,), nan="the cruise speed"),
        4: Arg("yaw", -2 * math.pi, 2 * math.pi, nan="the present heading"),
        5: LATITUDE, 6: LONGITUDE, 7: ALTITUDE}),
    mav.MAV_CMD_DO_ORBIT: (_orbit, {
        1: Arg("radius", -MAX_ORBIT_RADIUS_M, MAX_ORBIT_RADIUS_M, nan="the present or default radius"),
        2: Arg("velocity", -MAX_SPEED_MPS, MAX_SPEED_MPS, nan="the present or cruise speed"),
        3: Arg("yaw behaviour", choices=(0.0, 1.0, 2.0, 3.0, 4.0), nan="the present or front to centre"),
        4: Arg("orbits (rad)", 0.0, nan="until another mode"),
        5: LATITUDE, 6: LONGITUDE, 7: ALTITUDE}),
    mav.MAV_CMD_DO_CHANGE_SPEED: (_change_speed, CHANGE_SPEED),
    mav.MAV_CMD_INJECT_FAILURE: (_inject_failure, {
        1: Arg("failure unit", 0, 255, integral=True),
        2: Arg("failure type", 0, 255, integral=True),
        3: Arg("instance", 0, 255, integral=True, nan="all")}),
    mav.MAV_CMD_DO_SET_HOME: (_set_home, {
        1: Arg("use current", choices=(0.0, 1.0)),
        5: Arg("latitude", -90.0, 90.0, when=(1, 0.0)),
        6: Arg("longitude", -180.0, 180.0, when=(1, 0.0)),
        7: Arg("altitude", when=(1, 0.0))}),
    mav.MAV_CMD_DO_SET_MISSION_CURRENT: (_mission_current, {
        1: Arg("item", -1, MAX_ITEMS - 1, integral=True),
        2: Arg("reset", choices=(0.0, 1.0), nan="no reset")}),
    mav.MAV_CMD_MISSION_START: (_mission_start, {
        1: Arg("first item", 0, MAX_ITEMS - 1, integral=True, nan="the current item")}),
    mav.MAV_CMD_DO_SET_ACTUATOR: (_set_actuator, {
        **{n: Arg(f"actuator {n}", -1.0, 1.0, nan="unchanged") for n in range(1, 7)},
        7: Arg("actuator set index", choices=(0.0,), nan="0")}),
    mav.MAV_CMD_PREFLIGHT_STORAGE: (_storage, {
        1: Arg("parameter action (0 read, 1 write)", choices=(0.0, 1.0))}),
}
