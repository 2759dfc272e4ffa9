"""Every command argument is range-checked (issue 11, defect 1): the rule tables row by row,
the fence (GF_MAX_HOR_DIST / GF_MAX_VER_DIST), and each absurd command the adversarial pass
found, refused with DENIED and a reason while nothing moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from mission.wire.modes import Mode
from sitl.arguments import Arg, argument_problem
from sitl.autopilot import Autopilot
from sitl.autopilot_commands import COMMANDS
from sitl.face_commands import CommandProtocol
from sitl.missionplan import ITEM_RULES, MissionItem
from tests.test_autopilot import ORIGIN, airborne, cmd, latlon, run, texts
from tests.test_face import SYSID, Rig, acks, long

NAN = math.nan


def good_value(arg: Arg) -> float:
    """A value ``arg`` takes: the one a client would most likely send."""
    if arg.choices:
        return arg.choices[0]
    if arg.nan is not None:
        return NAN
    value = min(max(1.0, arg.low), arg.high)
    return value + 1.0 if arg.open_low and value == arg.low else value


def bad_values(arg: Arg) -> list[float]:
    """Values ``arg`` refuses: NaN where it has no meaning, infinities, just outside each
    bound, a fraction where a whole number is asked for, and a value that is no choice."""
    bad = [math.inf, -math.inf] + ([NAN] if arg.nan is None else [])
    if arg.choices:
        bad += [max(arg.choices) + 1.0, min(arg.choices) + 0.5]
    else:
        if math.isfinite(arg.low):
            bad.append(arg.low if arg.open_low else arg.low - 1.0)
        if math.isfinite(arg.high):
            bad.append(arg.high + 1.0)
        if arg.integral:
            bad.append(min(max(1.0, arg.low), arg.high - 1.0) + 0.5)
    return [v for v in bad if v not in arg.special]


def rows(table) -> list[tuple[int, int, Arg]]:
    return [(command, index, arg) for command, (_, rules) in table.items() for index, arg in rules.items()]


def params_with(rules, index: int, value: float) -> tuple[float, ...]:
    params = [good_value(rules[i]) if i in rules else 0.0 for i in range(1, 8)]
    arg = rules[index]
    if arg.when is not None:
        params[arg.when[0] - 1] = arg.when[1]
    params[index - 1] = value
    return tuple(params)


def state(ap: Autopilot) -> tuple:
    return (ap.mode, ap.armed, tuple(ap.home_enu_m), ap.guidance.action, tuple(ap.guidance.target), ap.guidance.speed,
            ap.mission_seq, ap.guidance.yaw, ap.params.values)


@pytest.fixture(scope="module")
def hovering() -> Autopilot:
    ap = Autopilot("quad", start=(0.5, -0.5, 0.0), origin=ORIGIN)
    airborne(ap, 1.0)
    return ap


@pytest.mark.parametrize("command, index, arg", rows(COMMANDS),
                         ids=[f"{c}-param{i}-{a.label}" for c, i, a in rows(COMMANDS)])
def test_each_autopilot_rule_refuses_what_it_should_and_nothing_moves(hovering, command, index, arg):
    rules = COMMANDS[command][1]
    assert argument_problem(rules, params_with(rules, index, good_value(arg))) is None
    for value in bad_values(arg):
        before = state(hovering)
        result = hovering.command(hovering.t_s, cmd(command, *params_with(rules, index, value)))
        assert result.code == mav.MAV_RESULT_DENIED and arg.label in result.reason, (value, result)
        run(hovering, 0.05)
        assert state(hovering) == before


@pytest.mark.parametrize("command, index, arg", rows(CommandProtocol.OWN_COMMANDS),
                         ids=[f"{c}-param{i}-{a.label}" for c, i, a in rows(CommandProtocol.OWN_COMMANDS)])
def test_each_face_rule_refuses_what_it_should_with_a_statustext(command, index, arg):
    rig = Rig("quad")
    rig.run(0.01)
    rig.received(0)
    rules = CommandProtocol.OWN_COMMANDS[command][1]
    for value in bad_values(arg):
        rig.send(long(SYSID, command, *params_with(rules, index, value)))
    msgs = rig.received(0)
    assert [a.result for a in acks(msgs)] == [mav.MAV_RESULT_DENIED] * len(bad_values(arg))
    assert any(arg.label in m.text for m in msgs if m.get_type() == "STATUSTEXT")


def test_mission_items_follow_their_rules_too():
    """DO_CHANGE_SPEED is one rule for the command and the mission item."""
    assert ITEM_RULES[mav.MAV_CMD_DO_CHANGE_SPEED] is COMMANDS[mav.MAV_CMD_DO_CHANGE_SPEED][1]


@pytest.mark.parametrize("arg, value, phrase", [
    (Arg("x", 0, 10), 11, "outside [0, 10]"),
    (Arg("x", 0, 10, open_low=True), 0, "outside (0, 10]"),
    (Arg("x", integral=True), 4.9, "not a whole number"),
    (Arg("x", choices=(0.0, 1.0)), 2, "not one of 0, 1"),
    (Arg("x"), NAN, "must be given"),
    (Arg("x"), math.inf, "must be finite"),
])
def test_an_argument_says_why_it_is_refused(arg, value, phrase):
    assert phrase in arg.problem(value)


def test_special_values_and_nan_pass_only_where_they_mean_something():
    speed = Arg("speed", 0.0, open_low=True, special=(-1.0,), nan="the cruise speed")
    assert speed.problem(-1.0) is None and speed.problem(NAN) is None and speed.problem(-2.0)
    assert Arg("home", when=(1, 0.0)).problem(NAN) and argument_problem({7: Arg("home", when=(1, 0.0))},
                                                                        (1.0,) + (NAN,) * 6) is None


# --- the adversarial pass's findings ------------------------------------------------------

@pytest.fixture
def quad() -> Autopilot:
    return Autopilot("quad", start=(0.5, -0.5, 0.0), origin=ORIGIN)


def reposition(ap: Autopilot, x: float, y: float, alt_above_origin: float, speed: float = -1.0):
    lat, lon = latlon(x, y)
    return ap.command(ap.t_s, cmd(192, speed, 1, 0, NAN, lat, lon, ORIGIN.alt_m + alt_above_origin, is_int=True))


def test_a_reposition_to_an_absurd_altitude_is_denied_and_the_quad_stays(quad):
    airborne(quad)
    result = quad.command(quad.t_s, cmd(192, -1, 1, 0, NAN, NAN, NAN, 1e38))
    assert result.code == mav.MAV_RESULT_DENIED and "above" in result.reason
    run(quad, 3.0)
    assert quad.telemetry().pos_enu_m[2] == pytest.approx(1.0, abs=0.1)


def test_the_fence_bounds_repositions_from_home(quad):
    airborne(quad)
    assert reposition(quad, 1500.0, 0.0, 1.0).code == mav.MAV_RESULT_DENIED
    assert reposition(quad, 0.5, -0.5, 130.0).code == mav.MAV_RESULT_DENIED
    assert "GF_MAX_VER_DIST" in reposition(quad, 0.5, -0.5, 130.0).reason
    assert reposition(quad, 0.5, -0.5, -1.0).code == mav.MAV_RESULT_DENIED  # below the floor
    assert reposition(quad, 900.0, 0.0, 25.0).accepted  # within the defaults: 1000 m, 120 m
    quad.params.set("GF_MAX_HOR_DIST", 50.0)
    assert "GF_MAX_HOR_DIST 50" in reposition(quad, 60.0, 0.0, 1.0).reason
    quad.params.set("GF_MAX_VER_DIST", 0.0)  # off: only the absolute ceiling is left
    assert reposition(quad, 0.5, -0.5, 500.0).accepted
    assert reposition(quad, 0.5, -0.5, 1001.0).code == mav.MAV_RESULT_DENIED


def test_speeds_are_clamped_to_the_vehicle_and_nonsense_ones_refused(quad):
    airborne(quad)
    assert quad.command(quad.t_s, cmd(178, 1, 1e38)).accepted and quad.guidance.speed == 2.0  # PX4 clamps
    for bad in (NAN, math.inf, -5.0, 0.0):
        assert quad.command(quad.t_s, cmd(178, 1, bad)).code == mav.MAV_RESULT_DENIED
    assert quad.guidance.speed == 2.0
    assert quad.command(quad.t_s, cmd(178, 1, -2)).accepted and quad.guidance.speed == quad.guidance.cruise()
    assert quad.command(quad.t_s, cmd(178, 2, 1.0)).code == mav.MAV_RESULT_DENIED  # climb rate: no
    assert reposition(quad, 3.0, 0.0, 1.0, speed=1e38).accepted and quad.guidance.speed == 2.0


def test_a_fractional_mode_is_denied_not_truncated(quad):
    result = quad.command(0.0, cmd(176, 1, 3.9, 0))  # 3 is POSITION, which it would enter
    assert result.code == mav.MAV_RESULT_DENIED and "whole number" in result.reason
    assert quad.mode is Mode.HOLD


def test_set_home_needs_a_position_when_not_here_and_stays_inside_the_fence(quad):
    airborne(quad)
    home = quad.home_enu_m.copy()
    for lat, lon, alt in ((NAN, NAN, NAN), (NAN, NAN, ORIGIN.alt_m + 3.0), (*latlon(2, 2), 1e38),
                          (*latlon(2000, 0), ORIGIN.alt_m)):
        is_int = not math.isnan(lat)
        result = quad.command(quad.t_s, cmd(179, 0, NAN, NAN, NAN, lat, lon, alt, is_int=is_int))
        assert result.code == mav.MAV_RESULT_DENIED, (lat, lon, alt)
    assert quad.command(quad.t_s, cmd(179, 0.5)).code == mav.MAV_RESULT_DENIED
    assert np.array_equal(quad.home_enu_m, home)
    assert quad.command(quad.t_s, cmd(179, 0, NAN, NAN, NAN, *latlon(3, 1), ORIGIN.alt_m, is_int=True)).accepted
    assert np.allclose(quad.home_enu_m, (3, 1, 0), atol=0.02)


def test_takeoff_is_denied_in_the_air_and_nothing_ratchets(quad):
    airborne(quad)
    quad.command(quad.t_s, cmd(179, 1))  # home here, 1 m up: the fuzz's ratchet began so
    for _ in range(3):
        result = quad.command(quad.t_s, cmd(22))
        assert result.code == mav.MAV_RESULT_DENIED and "in the air" in result.reason
        assert quad.set_mode(quad.t_s, Mode.TAKEOFF).code == mav.MAV_RESULT_DENIED
        run(quad, 2.0)
    assert quad.telemetry().pos_enu_m[2] == pytest.approx(1.0, abs=0.1)


def test_offboard_setpoints_outside_the_fence_are_ignored_and_said(quad):
    airborne(quad)
    quad.params.set("GF_MAX_HOR_DIST", 20.0)
    assert "GF_MAX_HOR_DIST" in quad.offboard_setpoint(quad.t_s, (30.0, 0.0, -1.0), 0.0, None)
    assert quad.offboard_setpoint(quad.t_s, (10.0, 0.0, -1.0), 0.0, None) is None


def test_a_mission_outside_the_fence_is_taken_with_a_warning_and_held_before_flown(quad):
    """PX4 takes a mission beyond its fence, or below home in AMSL metres, and says so
    (its own param-validation test uploads a waypoint at 50 m AMSL over a 488 m home);
    flown, the vehicle holds before the item."""
    lat, lon = latlon(0.0, 1200.0)
    far = MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, x=lat, y=lon, z=2.0)
    x, y = latlon(5.0, 0.0)
    low = MissionItem(0, mav.MAV_FRAME_GLOBAL_INT, 16, x=x, y=y, z=50.0)
    assert far.x != 0 and quad.replace_mission(mav.MAV_MISSION_TYPE_MISSION, [far]) is None
    assert any("item 0 (NAV_WAYPOINT) is" in t and "fence" in t and "it will hold there" in t for t in texts(quad))
    assert quad.replace_mission(mav.MAV_MISSION_TYPE_MISSION, [low]) is None
    assert any("below the floor" in t for t in texts(quad))
    airborne(quad)
    assert quad.set_mode(quad.t_s, Mode.MISSION).accepted
    run(quad, 0.1)
    assert quad.mode is Mode.HOLD and any("below the floor; holding" in t for t in texts(quad))
    assert quad.vehicle.pos_enu_m[2] > 0.5


def test_a_mission_item_outside_the_fence_after_home_moved_holds(quad):
    lat, lon = latlon(30.0, 0.0)
    quad.params.set("GF_MAX_HOR_DIST", 40.0)
    items = [MissionItem(0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 16, x=lat, y=lon, z=1.0)]
    assert quad.replace_mission(mav.MAV_MISSION_TYPE_MISSION, items) is None
    airborne(quad)
    assert quad.command(quad.t_s, cmd(179, 0, NAN, NAN, NAN, *latlon(-20, 0), ORIGIN.alt_m, is_int=True)).accepted
    texts(quad)
    assert quad.set_mode(quad.t_s, Mode.MISSION).accepted
    run(quad, 0.1)
    assert quad.mode is Mode.HOLD and any("beyond the fence" in t for t in texts(quad))


def test_message_intervals_stay_within_sane_rates():
    rig = Rig("quad")
    rig.run(0.01)
    rig.received(0)
    for interval_us in (1, 4999, 2.0**31, 1e38):
        rig.send(long(SYSID, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, interval_us))
    rig.send(long(SYSID, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 5000))
    rig.send(long(SYSID, mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 3))
    assert [a.result for a in acks(rig.received(0))] == [mav.MAV_RESULT_DENIED] * 4 + [mav.MAV_RESULT_ACCEPTED] * 2


def test_a_value_in_a_parameter_the_command_does_not_take_is_denied_as_px4_denies_it(quad):
    """PX4's test_mavlink_param_validation.py: the spec's empty or reserved slots, and a
    waypoint's pass radius, must be 0 or NaN; a NAV_WAYPOINT sent as a command is then
    UNSUPPORTED, as before."""
    arm = quad.command(0.0, cmd(400, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0))
    assert arm.code == mav.MAV_RESULT_DENIED and "param3 1 is a parameter the command does not have" in arm.reason
    assert quad.command(0.0, cmd(20, 1.0, 0, 0, 0, 0, 0, 0)).code == mav.MAV_RESULT_DENIED
    assert quad.command(0.0, cmd(20, 0, 0, 0, 0, 0, 0, 0)).code != mav.MAV_RESULT_DENIED
    assert quad.command(0.0, cmd(16, 0, 2, 1, 0, 0, 0, 0)).code == mav.MAV_RESULT_DENIED
    assert quad.command(0.0, cmd(16, 0, 2, 0, 0, 0, 0, 0)).code == mav.MAV_RESULT_UNSUPPORTED
    assert quad.command(0.0, cmd(400, 1.0, 0.0, NAN, NAN, NAN, NAN, NAN)).accepted  # NaN is unset
    x, y = latlon(2.0, 0.0)  # COMMAND_INT's x, y, z are its frame's position, not parameters 5–7
    assert quad.command(0.0, cmd(20, 0, 0, 0, 0, x, y, 2.0, frame=6, is_int=True)).code != mav.MAV_RESULT_DENIED
