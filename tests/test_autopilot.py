"""The autopilot as a pure state machine: commands, modes, missions and failsafes in sim time."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from mission.frames import GeoOrigin
from mission.vocabulary import Kind
from mission.wire.modes import Mode
from sitl.autopilot import Autopilot
from sitl.autopilot_types import Command, ItemReached, StatusText
from sitl.missionplan import MissionItem

NAN = math.nan
ORIGIN = GeoOrigin()


def cmd(command: int, *params: float, frame: int = 0, is_int: bool = False) -> Command:
    padded = tuple(params) + (NAN,) * (7 - len(params))
    return Command(command, padded, frame, is_int)


def run(ap: Autopilot, seconds: float, until=None, wall=None) -> float:
    """Tick ``ap`` for ``seconds`` of sim time (or until ``until(ap)``), with the wall time
    ``wall(t)`` if given; returns the time used."""
    start = ap.t_s + (ap.dt_s if ap.t_s or ap.armed else 0.0)
    steps = int(round(seconds / ap.dt_s))
    for k in range(steps):
        t = start + k * ap.dt_s
        ap.tick(t, None if wall is None else wall(t))
        if until is not None and until(ap):
            return (k + 1) * ap.dt_s
    return seconds


def latlon(x: float, y: float) -> tuple[int, int]:
    lat, lon, _ = ORIGIN.to_global(np.array([x, y, 0.0]))
    return int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7))


def item(seq: int, command: int, x: float = 0.0, y: float = 0.0, z: float = 1.0, p1=0.0, p2=0.0, p3=0.0,
         p4=NAN, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, at_enu=True) -> MissionItem:
    lat, lon = latlon(x, y) if at_enu and (x or y) else (0, 0)
    return MissionItem(seq=seq, frame=frame, command=command, current=0, autocontinue=1, param1=p1, param2=p2,
                       param3=p3, param4=p4, x=lat, y=lon, z=z, mission_type=mav.MAV_MISSION_TYPE_MISSION)


def texts(ap: Autopilot) -> list[str]:
    return [e.text for e in ap.drain_events() if isinstance(e, StatusText)]


@pytest.fixture
def quad() -> Autopilot:
    return Autopilot("quad", start=(0.5, -0.5, 0.0), origin=ORIGIN)


@pytest.fixture
def rover() -> Autopilot:
    return Autopilot("rover", start=(0.0, 0.0, 0.0), origin=ORIGIN)


def airborne(ap: Autopilot, alt: float = 1.0) -> None:
    ap.params.set("MIS_TAKEOFF_ALT", alt)
    assert ap.command(0.0, cmd(400, 1)).accepted
    assert ap.command(0.0, cmd(22)).accepted
    used = run(ap, 20.0, until=lambda a: a.mode is Mode.HOLD)
    assert ap.mode is Mode.HOLD, f"still {ap.mode} after {used} s"


def test_quad_arms_takes_off_to_the_parameter_and_holds(quad):
    assert quad.command(0.0, cmd(22)).code == mav.MAV_RESULT_DENIED  # not armed
    airborne(quad, 1.0)
    run(quad, 3.0)
    tel = quad.telemetry()
    assert tel.pos_enu_m[2] == pytest.approx(1.0, abs=0.1)
    assert np.allclose(tel.pos_enu_m[:2], (0.5, -0.5), atol=0.1)
    assert tel.landed_state == mav.MAV_LANDED_STATE_IN_AIR and tel.armed


def test_takeoff_goes_as_high_as_px4_allows_mavsdk_scripts_to_ask(quad):
    """MAVSDK's telemetry_takeoff_and_land example sets the takeoff altitude to 10 m."""
    quad.params.set("MIS_TAKEOFF_ALT", 10.0)
    assert quad.command(0.0, cmd(400, 1)).accepted and quad.command(0.0, cmd(22)).accepted
    run(quad, 45.0, until=lambda a: a.mode is Mode.HOLD)  # climbing at MPC_Z_VEL_MAX_UP, 0.3 m/s
    assert quad.mode is Mode.HOLD and quad.telemetry().pos_enu_m[2] == pytest.approx(10.0, abs=0.2)
    with pytest.raises(ValueError):
        quad.params.set("MIS_TAKEOFF_ALT", 81.0)


def test_disarm_in_the_air_is_denied_unless_forced(quad):
    airborne(quad)
    assert quad.command(quad.t_s, cmd(400, 0)).code == mav.MAV_RESULT_DENIED
    assert quad.command(quad.t_s, cmd(400, 0, 21196)).accepted and not quad.armed


def test_reposition_goes_to_a_global_point(quad):
    airborne(quad)
    lat, lon = latlon(2.5, 1.0)
    result = quad.command(quad.t_s, cmd(192, -1, 0, 0, NAN, lat, lon, ORIGIN.alt_m + 1.2, is_int=True))
    assert result.accepted and quad.mode is Mode.HOLD
    run(quad, 15.0)
    assert np.allclose(quad.telemetry().pos_enu_m, (2.5, 1.0, 1.2), atol=0.1)


def test_land_touches_down_and_disarms(quad):
    airborne(quad)
    assert quad.command(quad.t_s, cmd(21)).accepted and quad.mode is Mode.LAND
    run(quad, 15.0, until=lambda a: not a.armed)
    assert not quad.armed and quad.vehicle.on_ground
    assert quad.telemetry().landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    # armed again where it landed (still in LAND), the last touchdown is not this one's:
    # it stays armed for the take-off that follows, as MAVSDK's scripts arm and take off
    assert quad.arm(quad.t_s).accepted
    run(quad, 0.5)
    assert quad.armed and quad.command(quad.t_s, cmd(22, *[NAN] * 7)).accepted
    run(quad, 5.0)
    assert quad.armed and quad.flying


def test_return_to_launch_flies_home_and_lands(quad):
    airborne(quad)
    quad.command(quad.t_s, cmd(192, -1, 0, 0, NAN, *latlon(2.0, 1.5), ORIGIN.alt_m + 1.0, is_int=True))
    run(quad, 10.0)
    assert quad.command(quad.t_s, cmd(20)).accepted and quad.mode is Mode.RETURN
    run(quad, 40.0, until=lambda a: not a.armed)
    assert not quad.armed
    assert np.allclose(quad.telemetry().pos_enu_m[:2], (0.5, -0.5), atol=0.15)


def test_a_mission_runs_to_the_end_with_speed_jump_and_loiter(quad):
    items = [
        item(0, mav.MAV_CMD_NAV_WAYPOINT, 1.5, -0.5, 1.0),
        item(1, mav.MAV_CMD_DO_CHANGE_SPEED, p1=1, p2=0.5, frame=mav.MAV_FRAME_MISSION, z=0),
        item(2, mav.MAV_CMD_NAV_WAYPOINT, 1.5, 0.5, 1.0),
        item(3, mav.MAV_CMD_NAV_LOITER_TIME, 0.5, 0.5, 1.0, p1=2.0),
        item(4, mav.MAV_CMD_DO_JUMP, p1=0, p2=1, frame=mav.MAV_FRAME_MISSION, z=0),
        item(5, mav.MAV_CMD_NAV_LAND, z=0),
    ]
    assert quad.replace_mission(mav.MAV_MISSION_TYPE_MISSION, items) is None
    assert quad.mission_state == mav.MISSION_STATE_NOT_STARTED
    assert quad.command(0.0, cmd(400, 1)).accepted
    assert quad.set_mode(0.0, Mode.MISSION).accepted
    reached: list[int] = []

    def done(ap):
        reached.extend(e.seq for e in ap.drain_events() if isinstance(e, ItemReached))
        return ap.mission_state == mav.MISSION_STATE_COMPLETE

    run(quad, 120.0, until=done)
    assert quad.mission_state == mav.MISSION_STATE_COMPLETE
    assert reached == [0, 2, 3, 0, 2, 3, 5]  # the jump repeats 0–3 once
    assert not quad.armed and quad.vehicle.on_ground
    assert np.allclose(quad.telemetry().pos_enu_m[:2], (0.5, 0.5), atol=0.2)


def test_a_failed_upload_keeps_the_old_mission(quad):
    good = [item(0, mav.MAV_CMD_NAV_WAYPOINT, 1.0, 0.0)]
    assert quad.replace_mission(mav.MAV_MISSION_TYPE_MISSION, good) is None
    bad = [item(0, mav.MAV_CMD_NAV_WAYPOINT, 1.0, 0.0), item(1, 12345)]
    assert quad.replace_mission(mav.MAV_MISSION_TYPE_MISSION, bad) is not None
    assert quad.missions[mav.MAV_MISSION_TYPE_MISSION] == good


def test_offboard_needs_setpoints_follows_them_and_holds_when_they_stop(quad):
    airborne(quad)
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).code == mav.MAV_RESULT_DENIED
    # NED: 1 m north (+y arena), 0.5 m east of the origin, 1 m up
    quad.offboard_setpoint(quad.t_s, (1.0, 0.5, -1.0), 0.0, None)
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).accepted
    for _ in range(60):
        quad.offboard_setpoint(quad.t_s, (1.0, 0.5, -1.0), 0.0, None)
        run(quad, 0.1)
    assert np.allclose(quad.telemetry().pos_enu_m, (0.5, 1.0, 1.0), atol=0.1)
    run(quad, 2.0)
    assert quad.mode is Mode.HOLD
    assert any("Offboard" in t for t in texts(quad))


def test_an_offboard_yaw_rate_turns_the_quad_clockwise(quad):
    airborne(quad)
    start = float(quad.telemetry().euler_flu_rad[2])
    still = np.zeros(3)
    quad.offboard_setpoint(quad.t_s, None, None, still, 0.5)
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).accepted
    for _ in range(20):  # 2 s at 0.5 rad/s clockwise: the heading (anticlockwise) falls by 1 rad
        quad.offboard_setpoint(quad.t_s, None, None, still, 0.5)
        run(quad, 0.1)
    turned = float(np.angle(np.exp(1j * (quad.telemetry().euler_flu_rad[2] - start))))
    assert turned == pytest.approx(-1.0, abs=0.15)


def test_offboard_attitude_climbs_on_thrust_and_rolls_right_as_mavsdk_asks(quad):
    """MAVSDK's offboard_attitude: thrust alone lifts it off (0.57 hovers), a positive roll
    (FRD: right side down) moves it to its right, and the tilt is limited to 35°."""
    assert quad.command(0.0, cmd(400, 1)).accepted
    assert quad.offboard_attitude(0.0, 0.0, (0.0, 0.0, 0.0)) is None
    assert quad.set_mode(0.0, Mode.OFFBOARD).accepted
    for _ in range(20):  # 2 s at 70 %: it leaves the floor, nothing holds its altitude
        quad.offboard_attitude(quad.t_s, 0.7, (0.0, 0.0, 0.0))
        run(quad, 0.1)
    tel = quad.telemetry()
    assert tel.pos_enu_m[2] > 2.0 and tel.vel_enu_mps[2] > 2.0
    assert tel.landed_state == mav.MAV_LANDED_STATE_IN_AIR
    start = tel.pos_enu_m.copy()
    for _ in range(10):  # yaw 0 faces North: its right is East (+x)
        quad.offboard_attitude(quad.t_s, 0.6, (math.radians(50), 0.0, 0.0))
        run(quad, 0.1)
    tel = quad.telemetry()
    assert tel.euler_flu_rad[0] == pytest.approx(math.radians(35), abs=math.radians(2))
    assert tel.pos_enu_m[0] - start[0] > 0.5 and abs(tel.pos_enu_m[1] - start[1]) < 0.2
    assert "Offboard: tilt limited to 35 deg" in texts(quad)
    assert quad.set_mode(quad.t_s, Mode.HOLD).accepted  # MAVSDK's offboard.stop()
    run(quad, 1.0)
    assert quad.flying and quad.mode is Mode.HOLD


def test_offboard_body_rates_tilt_it_from_where_it_is(quad):
    airborne(quad)
    still = (0.0, 0.0, 0.0)
    assert quad.offboard_attitude(quad.t_s, 0.58, rates_frd_rps=still) is None
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).accepted
    for _ in range(5):  # pitch up (FRD) at 0.2 rad/s for 0.5 s: 0.1 rad nose up, drifting back
        quad.offboard_attitude(quad.t_s, 0.58, rates_frd_rps=(0.0, 0.2, 0.0))
        run(quad, 0.1)
    quad.offboard_attitude(quad.t_s, 0.58, rates_frd_rps=still)
    run(quad, 0.5)
    tel = quad.telemetry()
    assert tel.euler_flu_rad[1] == pytest.approx(-0.1, abs=0.03)  # FLU pitch: nose up is negative
    assert tel.vel_enu_mps[0] < -0.1  # facing East at start: nose up moves it West


def test_offboard_acceleration_is_flown_open_loop(quad):
    airborne(quad)
    run(quad, 3.0)  # settled: open loop, a climb still under way would go on
    north = (0.5, 0.0, 0.0)  # NED
    assert quad.offboard_setpoint(quad.t_s, None, None, None, None, north) is None
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).accepted
    start = quad.telemetry().pos_enu_m.copy()
    for _ in range(20):
        quad.offboard_setpoint(quad.t_s, None, None, None, None, north)
        run(quad, 0.1)
    tel = quad.telemetry()
    assert tel.vel_enu_mps[1] == pytest.approx(1.0, abs=0.25)  # 0.5 m/s² for 2 s
    assert abs(tel.pos_enu_m[2] - start[2]) < 0.3 and abs(tel.vel_enu_mps[0]) < 0.2
    assert "out of range" in quad.offboard_setpoint(quad.t_s, None, None, None, None, (30.0, 0.0, 0.0))


def test_a_rover_refuses_attitude_and_acceleration_setpoints(rover):
    assert "ground rover" in rover.offboard_attitude(0.0, 0.5, (0.0, 0.0, 0.0))
    assert "ground rover" in rover.offboard_setpoint(0.0, None, None, None, None, (1.0, 0.0, 0.0))
    assert rover.set_mode(0.0, Mode.OFFBOARD).code == mav.MAV_RESULT_DENIED


def orbit_radius_and_speed(ap: Autopilot, center_xy, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Distances from ``center_xy`` and horizontal speeds, sampled every 0.1 s on the circle."""
    radii, speeds = [], []
    for _ in range(int(seconds * 10)):
        run(ap, 0.1)
        tel = ap.telemetry()
        if ap.mode is Mode.ORBIT and ap.orbit.circle.angle is not None:
            radii.append(np.hypot(*(tel.pos_enu_m[:2] - center_xy)))
            speeds.append(np.hypot(*tel.vel_enu_mps[:2]))
    return np.array(radii[50:]), np.array(speeds[50:])  # from 5 s on the circle


def test_do_orbit_circles_the_centre_at_its_radius_speed_and_sense(quad):
    """MAVSDK's do_orbit: a centre, radius, speed and yaw front to centre; positive radius
    is clockwise seen from above, and the nose points at the centre."""
    airborne(quad, 2.0)
    lat, lon = latlon(3.0, 0.0)
    # the altitude is AMSL whatever the frame says, as PX4 reads it and MAVSDK sends it
    orbit = cmd(34, 2.0, 1.0, 0, NAN, lat, lon, ORIGIN.alt_m + 2.5, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                is_int=True)
    assert quad.command(quad.t_s, orbit).accepted and quad.mode is Mode.ORBIT
    radii, speeds = orbit_radius_and_speed(quad, (3.0, 0.0), 25.0)
    assert len(radii) > 50 and np.allclose(radii, 2.0, atol=0.05) and np.allclose(speeds, 1.0, atol=0.08)
    tel = quad.telemetry()
    assert tel.pos_enu_m[2] == pytest.approx(2.5, abs=0.05)
    to_center = math.atan2(0.0 - tel.pos_enu_m[1], 3.0 - tel.pos_enu_m[0])
    assert abs(wrap(tel.euler_flu_rad[2] - to_center)) < 0.1
    around = math.atan2(tel.pos_enu_m[1], tel.pos_enu_m[0] - 3.0)
    run(quad, 0.5)
    later = quad.telemetry().pos_enu_m
    assert wrap(math.atan2(later[1], later[0] - 3.0) - around) < 0  # clockwise: the angle falls


def wrap(angle: float) -> float:
    return float(np.angle(np.exp(1j * angle)))


def test_an_orbit_too_fast_for_its_radius_is_clamped_and_a_sweep_ends_in_hold(quad):
    airborne(quad, 2.0)
    here = quad.telemetry().pos_enu_m
    # counter-clockwise (negative radius) about where it is, at 5 m/s: v²/r is held to 1.5 m/s²
    assert quad.command(quad.t_s, cmd(34, -1.0, 5.0, 1, 6 * math.pi)).accepted
    assert quad.orbit.circle.speed == pytest.approx(math.sqrt(1.5)) and not quad.orbit.circle.clockwise
    radii, _ = orbit_radius_and_speed(quad, here[:2], 14.0)
    # 1.06–1.07 m: the feedforward covers ẍ_d (θ_d) but not its rate, and the ISMC's nominal
    # law (x_d in the inner loop) is softer in position than the cascade (1.04–1.05 m)
    assert quad.mode is Mode.ORBIT and len(radii) > 50 and np.allclose(radii, 1.0, atol=0.08)
    run(quad, 4.0)  # three turns take 15.4 s, then Hold
    assert quad.mode is Mode.HOLD and "Orbit complete" in texts(quad)


@pytest.mark.parametrize("params, why", [
    ((0.5, 1.0), "below 1 m"), ((2.0, 0.0), "velocity 0"), ((2.0, 1.0, 7), "yaw behaviour"),
    ((2.0, 1.0, 0, -1.0), "orbits"), ((1e4, 1.0), "radius"),
])
def test_bad_orbits_are_denied(quad, params, why):
    airborne(quad)
    result = quad.command(quad.t_s, cmd(34, *params))
    assert result.code == mav.MAV_RESULT_DENIED and why in result.reason and quad.mode is Mode.HOLD


def test_orbit_needs_the_air_and_a_rover_has_none(quad, rover):
    assert quad.command(0.0, cmd(400, 1)).accepted
    assert "take off first" in quad.command(0.0, cmd(34, 2.0)).reason
    result = rover.command(0.0, cmd(34, 2.0))
    assert result.code == mav.MAV_RESULT_UNSUPPORTED and "ground rover" in result.reason


def test_orbit_outside_the_fence_is_denied(quad):
    airborne(quad)
    quad.params.set("GF_MAX_HOR_DIST", 10.0)
    lat, lon = latlon(8.0, 0.0)  # the centre is inside, the far side of the circle is not
    result = quad.command(quad.t_s, cmd(34, 5.0, 1.0, 0, NAN, lat, lon, NAN, frame=6, is_int=True))
    assert result.code == mav.MAV_RESULT_DENIED and "GF_MAX_HOR_DIST" in result.reason


def test_the_accelerometer_reads_g_hovering_and_more_climbing(quad, rover):
    assert quad.telemetry().specific_force_flu_mps2 == pytest.approx([0.0, 0.0, 9.80665])  # on the floor
    airborne(quad)
    run(quad, 3.0)
    assert quad.telemetry().specific_force_flu_mps2[2] == pytest.approx(9.81, abs=0.1)  # thrust = weight
    assert rover.telemetry().specific_force_flu_mps2 == pytest.approx([0.0, 0.0, 9.80665])


def test_battery_failsafe_lands_the_quad(quad):
    quad.params.set("BAT1_CAPACITY", 30.0)  # mAh: a couple of minutes at hover
    airborne(quad)
    run(quad, 300.0, until=lambda a: a.failsafe == "battery")
    assert quad.failsafe == "battery" and quad.mode is Mode.LAND
    assert quad.set_mode(quad.t_s, Mode.HOLD).code == mav.MAV_RESULT_DENIED
    run(quad, 20.0, until=lambda a: not a.armed)
    assert not quad.armed
    assert quad.command(quad.t_s, cmd(400, 1)).code == mav.MAV_RESULT_DENIED


def test_gcs_link_loss_holds_then_lands_the_quad(quad):
    quad.gcs_heartbeat(0.0)
    airborne(quad)
    quad.gcs_heartbeat(quad.t_s)
    quad.command(quad.t_s, cmd(192, -1, 0, 0, NAN, *latlon(1.5, -0.5), ORIGIN.alt_m + 1.0, is_int=True))
    run(quad, 6.0)
    assert quad.failsafe == "gcs link" and quad.mode is Mode.HOLD
    run(quad, 12.0)
    assert quad.mode is Mode.LAND
    quad.gcs_heartbeat(quad.t_s)
    assert quad.failsafe is None


def test_an_offboard_descent_to_the_floor_is_a_landing_and_disarms(quad):
    """PX4's offboard tests land with a 1 m/s down velocity setpoint and wait for the
    disarm: its land detector works in every mode, not only in LAND."""
    airborne(quad, 2.0)
    quad.offboard_setpoint(quad.t_s, None, None, (0.0, 0.0, 1.0))
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).accepted
    for _ in range(60):
        quad.offboard_setpoint(quad.t_s, None, None, (0.0, 0.0, 1.0))
        run(quad, 0.25)
        if not quad.armed:
            break
    assert not quad.armed and quad.vehicle.on_ground and "Landing detected" in texts(quad)


def test_a_client_heartbeating_at_1_hz_of_wall_time_keeps_the_link_at_any_speedup(quad):
    """At 5x, MAVSDK's wall-clock heartbeat comes every 5 simulated seconds, the whole of
    COM_DL_LOSS_T: the silence must last the timeout in wall time too before the link is lost."""
    speedup = 5.0

    def wall(t):
        return 100.0 + t / speedup

    airborne(quad)
    for _ in range(6):  # 30 simulated seconds, a heartbeat every wall second
        quad.gcs_heartbeat(quad.t_s, wall(quad.t_s))
        run(quad, speedup, wall=wall)
    assert quad.failsafe is None and quad.mode is Mode.HOLD
    run(quad, 19.0, wall=wall)  # the client has gone: 24 simulated, 4.8 wall s of silence, within the timeout
    assert quad.failsafe is None
    run(quad, 2.0, wall=wall)  # 5.2 wall s
    assert quad.failsafe == "gcs link"


@pytest.mark.parametrize("kind", ["quad", "rover"])
def test_offboard_setpoints_and_sticks_sent_at_wall_pace_stay_fresh_at_any_speedup(kind):
    """At 8x, a client streaming at 5 Hz of its own time sends every 1.6 simulated seconds,
    beyond COM_OF_LOSS_T (1 s) and COM_RC_LOSS_T (0.5 s): they are lost only once they are
    that old in wall time too (as the GCS link is)."""
    ap = Autopilot(kind, origin=ORIGIN)
    speedup = 8.0

    def wall(t):
        return 100.0 + t / speedup

    if kind == "quad":
        airborne(ap)
    else:
        assert ap.arm(ap.t_s).accepted
    for _ in range(10):  # 16 simulated seconds
        run(ap, 0.2 * speedup, wall=wall)
        assert ap.offboard_setpoint(ap.t_s, vel_ned_mps=(0.0, 0.2, 0.0)) is None
        assert ap.manual_control(ap.t_s, 0.0, 0.0, 0.5, 0.0) is None
        if ap.mode is not Mode.OFFBOARD:
            assert ap.set_mode(ap.t_s, Mode.OFFBOARD).accepted
        assert ap.sticks(ap.t_s) is not None
    assert ap.mode is Mode.OFFBOARD and "Offboard setpoints lost: holding" not in texts(ap)
    run(ap, 0.9 * speedup, wall=wall)  # the client has gone: 0.9 wall s, 7.2 simulated
    assert ap.mode is Mode.OFFBOARD and ap.sticks(ap.t_s) is None  # COM_RC_LOSS_T passed in both
    run(ap, 0.2 * speedup, wall=wall)  # 1.1 wall s
    assert ap.mode is Mode.HOLD and "Offboard setpoints lost: holding" in texts(ap)


def test_commands_with_bad_parameters_are_denied_and_unknown_ones_are_unsupported(quad):
    assert quad.command(0.0, cmd(400, 7)).code == mav.MAV_RESULT_DENIED
    assert quad.command(0.0, cmd(176, 1, math.inf, 0)).code == mav.MAV_RESULT_DENIED
    assert quad.command(0.0, cmd(176, 1, 99, 0)).code == mav.MAV_RESULT_UNSUPPORTED
    assert quad.command(0.0, cmd(31337)).code == mav.MAV_RESULT_UNSUPPORTED
    assert quad.set_mode(0.0, Mode.MANUAL).code == mav.MAV_RESULT_DENIED


def test_the_attitude_law_changes_only_on_the_ground(quad):
    quad.params.set("FLT_LAW", 0)
    run(quad, 0.05)
    assert quad.vehicle.flight.law == "lqr"
    airborne(quad)
    quad.params.set("FLT_LAW", 1)
    run(quad, 0.05)
    assert quad.vehicle.flight.law == "lqr"
    assert any("FLT_LAW" in t for t in texts(quad))


def test_the_flight_controller_starts_with_the_parameters_it_boots_with():
    """--param (or a saved parameter file) sets the ISMC's rho and delta from the start,
    not only after the next PARAM_SET."""
    quad = Autopilot(Kind.QUAD, overrides={"ISMC_RHO": 0.02, "ISMC_DELTA": 0.001})
    flight = quad.vehicle.flight
    assert (flight.rho, flight.delta) == (quad.params.values["ISMC_RHO"], quad.params.values["ISMC_DELTA"])
    assert flight.rho == pytest.approx(0.02) and flight.delta == pytest.approx(0.001)


def test_rover_refuses_takeoff_honestly_but_drives_a_plans_takeoff_item(rover):
    """The command and the mode are refused; in a mission (QGroundControl's plans start
    with one) a NAV_TAKEOFF is a waypoint, as a PX4 rover takes it, altitude ignored."""
    assert rover.command(0.0, cmd(22)).code == mav.MAV_RESULT_UNSUPPORTED
    assert rover.set_mode(0.0, Mode.TAKEOFF).code == mav.MAV_RESULT_DENIED
    plan = [item(0, mav.MAV_CMD_NAV_TAKEOFF, 1.0, 0.0, 50.0), item(1, mav.MAV_CMD_NAV_WAYPOINT, 1.0, 1.0, 50.0)]
    assert rover.replace_mission(mav.MAV_MISSION_TYPE_MISSION, plan) is None
    assert rover.command(0.0, cmd(400, 1)).accepted and rover.set_mode(0.0, Mode.MISSION).accepted
    run(rover, 60.0, until=lambda a: a.mission_state == mav.MISSION_STATE_COMPLETE)
    assert rover.mission_state == mav.MISSION_STATE_COMPLETE
    assert np.allclose(rover.telemetry().pos_enu_m, (1.0, 1.0, 0.0), atol=0.2)


def test_rover_drives_to_a_point_runs_a_mission_and_returns(rover):
    assert rover.command(0.0, cmd(400, 1)).accepted
    lat, lon = latlon(1.0, 1.0)
    assert rover.command(0.0, cmd(192, -1, 0, 0, NAN, lat, lon, 0.0, is_int=True)).accepted
    run(rover, 20.0)
    assert np.allclose(rover.telemetry().pos_enu_m[:2], (1.0, 1.0), atol=0.2)
    items = [item(0, mav.MAV_CMD_NAV_WAYPOINT, 2.0, 1.0, 0.0), item(1, mav.MAV_CMD_NAV_WAYPOINT, 2.0, 0.0, 0.0)]
    rover.replace_mission(mav.MAV_MISSION_TYPE_MISSION, items)
    assert rover.set_mode(rover.t_s, Mode.MISSION).accepted
    run(rover, 40.0, until=lambda a: a.mission_state == mav.MISSION_STATE_COMPLETE)
    assert rover.mission_state == mav.MISSION_STATE_COMPLETE
    assert np.allclose(rover.telemetry().pos_enu_m[:2], (2.0, 0.0), atol=0.2)
    assert rover.set_mode(rover.t_s, Mode.RETURN).accepted
    run(rover, 40.0)
    assert np.allclose(rover.telemetry().pos_enu_m[:2], (0.0, 0.0), atol=0.2)  # home is where it armed
    assert rover.command(rover.t_s, cmd(21)).accepted
    run(rover, 0.1)
    assert not rover.armed
    assert max(abs(w[0]) for w in rover.vehicle.wheel_speeds) <= 0.5


def test_the_quad_backend_ticks_at_the_flight_controllers_rate():
    from sitl.flight import CONTROL_RATE_HZ
    from sitl.vehicle_quad import QuadVehicle

    assert QuadVehicle.dt_s == pytest.approx(1.0 / CONTROL_RATE_HZ)


def test_unusable_setpoints_are_ignored(quad):
    airborne(quad)
    here = quad.telemetry().pos_enu_m
    for bad in ((NAN, 0.0, -1.0), (math.inf, 0.0, 0.0), (1e9, 0.0, -1.0)):
        quad.offboard_setpoint(quad.t_s, bad, 0.0, None)
        quad.fly_to(bad)
    quad.offboard_setpoint(quad.t_s, (1.0, 2.0), 0.0, None)  # not three numbers
    assert quad.set_mode(quad.t_s, Mode.OFFBOARD).code == mav.MAV_RESULT_DENIED  # none was taken
    run(quad, 2.0)
    assert np.isfinite(quad.telemetry().pos_enu_m).all()
    assert np.linalg.norm(quad.telemetry().pos_enu_m - here) < 0.15


def test_both_backends_answer_what_the_autopilot_asks(quad, rover):
    """sitl.vehicle.VehicleBackend: what the autopilot calls, without a branch on the kind."""
    from sitl.vehicle import VehicleBackend

    assert isinstance(quad.vehicle, VehicleBackend) and isinstance(rover.vehicle, VehicleBackend)
    assert rover.vehicle.on_ground and rover.vehicle.reached(rover.vehicle.pos_enu_m, 0.01)


def test_a_payload_is_a_quadrotors_and_weighs_on_its_motors():
    """Section 6.4: a point mass the controller does not know of; a robot refuses one."""
    with pytest.raises(ValueError, match="a ground robot carries none"):
        Autopilot(Kind.ROVER, payload_kg=0.1)
    bare, laden = Autopilot(Kind.QUAD), Autopilot(Kind.QUAD, payload_kg=0.17, payload_offset_m=(0.1414, -0.1414, 0.0))
    assert laden.vehicle.plant.mass.mass_kg[0] == pytest.approx(bare.vehicle.plant.mass.mass_kg[0] + 0.17)
    for ap in (bare, laden):
        airborne(ap)
        run(ap, 3.0)
    duty_bare, duty_laden = (np.mean(ap.vehicle.duty) for ap in (bare, laden))
    assert duty_laden > duty_bare + 0.002  # more thrust to hold 0.17 kg more
    assert laden.vehicle.duty[0, 0] > laden.vehicle.duty[0, 2]  # motor 1, near the payload, works harder than 3


# --- airframes ---------------------------------------------------------------------------


def test_an_x500_flies_at_px4s_speeds_within_its_tilt_and_stops_on_its_target():
    """PX4's default vehicle cruises at 5 m/s (its suite's straight mission wants more than 4)
    and tilts up to 45°; it brakes to a target at MPC_ACC_HOR instead of overshooting it."""
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500")
    assert ap.params.values["MPC_XY_CRUISE"] == 5.0 and ap.params.values["MPC_TILTMAX_AIR"] == 45.0
    ap.params.set("MIS_TAKEOFF_ALT", 10.0)
    assert ap.command(0.0, cmd(400, 1)).accepted and ap.command(0.0, cmd(22)).accepted
    assert run(ap, 15.0, until=lambda a: a.mode is Mode.HOLD) < 6.0  # 10 m at up to 3 m/s
    run(ap, 5.0)
    assert abs(ap.telemetry().pos_enu_m[2] - 10.0) < 0.05  # holds the takeoff's altitude, not its overshoot
    lat, lon = latlon(80.0, 0.0)
    assert ap.command(ap.t_s, cmd(192, -1, 0, 0, NAN, lat, lon, ORIGIN.alt_m + 10.0, is_int=True)).accepted
    speeds, tilts, north = [], [], []
    for _ in range(int(25.0 / ap.dt_s)):
        run(ap, ap.dt_s)
        tel = ap.telemetry()
        speeds.append(math.hypot(*tel.vel_enu_mps[:2]))
        tilts.append(max(abs(ap.vehicle.euler_flu_rad[:2])))
        north.append(tel.pos_enu_m[0])
    assert 4.5 < max(speeds) < 5.5 and math.degrees(max(tilts)) < 45.0
    assert max(north) < 80.3 and np.allclose(ap.telemetry().pos_enu_m, (80.0, 0.0, 10.0), atol=0.1)
    assert ap.command(ap.t_s, cmd(21)).accepted
    assert run(ap, 40.0, until=lambda a: not a.armed) < 25.0 and ap.telemetry().pos_enu_m[2] < 0.05


def test_the_qball_x4_stays_the_default_quadrotor_at_the_arenas_speeds(quad):
    values = quad.params.values
    assert quad.airframe.name == "qball-x4" and values["MPC_XY_CRUISE"] == 1.0 and values["MPC_XY_VEL_MAX"] == 2.0
    with pytest.raises(ValueError):
        quad.params.set("MPC_XY_CRUISE", 5.0)  # beyond the Qball-X4's 2 m/s


def test_an_airframe_is_one_its_kind_has():
    with pytest.raises(ValueError, match="a rover is one of qbot"):
        Autopilot("rover", airframe="x500")
    with pytest.raises(ValueError, match="a quad is one of qball-x4, x500"):
        Autopilot("quad", airframe="qbot")


# --- the pilot's modes: MANUAL_CONTROL's sticks -----------------------------------------


def fly_sticks(ap: Autopilot, pitch: float, roll: float, throttle: float, seconds: float, yaw: float = 0.0) -> None:
    """Hold the sticks for ``seconds``, sent at 50 Hz as MAVSDK's ManualControl sends them."""
    for k in range(int(round(seconds / ap.dt_s))):
        if k % 4 == 0:
            assert ap.manual_control(ap.t_s, pitch, roll, throttle, yaw) is None
        run(ap, ap.dt_s)


@pytest.mark.parametrize("mode", [Mode.POSITION, Mode.ALTITUDE])
def test_sticks_take_off_fly_forward_and_land_in_position_and_altitude_modes(mode):
    """PX4's test_fly_forward_in_{position,altitude}_control: throttle up, forward, throttle down."""
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500")
    assert ap.manual_control(0.0, 0.0, 0.0, 0.5, 0.0) is None
    assert ap.set_mode(0.0, mode).accepted and ap.command(0.0, cmd(400, 1)).accepted
    fly_sticks(ap, 0.0, 0.0, 1.0, 5.0)
    assert ap.telemetry().pos_enu_m[2] > 10.0  # 3 m/s up at full throttle
    fly_sticks(ap, 0.5, 0.0, 0.5, 10.0)
    east, north, up = ap.telemetry().pos_enu_m  # the x500 boots facing east
    assert east > 20.0 and abs(north) < 1.0 and abs(up - 14.8) < 1.0  # centred throttle holds the altitude
    fly_sticks(ap, 0.0, 0.0, 0.0, 40.0)
    assert not ap.armed and "Landing detected" in texts(ap)


def test_position_mode_holds_with_centred_sticks_and_turns_with_the_yaw_stick():
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500")
    airborne(ap, 5.0)
    ap.manual_control(ap.t_s, 0.0, 0.0, 0.5, 0.0)
    assert ap.set_mode(ap.t_s, Mode.POSITION).accepted
    here = ap.telemetry().pos_enu_m.copy()
    fly_sticks(ap, 0.05, -0.05, 0.55, 5.0, yaw=0.5)  # inside MPC_HOLD_DZ but the yaw
    assert np.allclose(ap.telemetry().pos_enu_m, here, atol=0.3)
    assert ap.telemetry().euler_flu_rad[2] < -1.0  # turned clockwise (heading from east, anticlockwise)


def test_altitude_and_manual_modes_need_sticks_and_hold_when_they_are_lost():
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500")
    airborne(ap, 5.0)
    for mode in (Mode.ALTITUDE, Mode.MANUAL):
        assert "no manual control input" in ap.set_mode(ap.t_s, mode).reason
    fly_sticks(ap, 0.0, 0.0, 0.5, 0.1)
    assert ap.set_mode(ap.t_s, Mode.MANUAL).accepted
    fly_sticks(ap, 0.0, 0.0, 0.6, 1.0)  # the throttle is the thrust: a little above hover climbs
    run(ap, 1.0)  # silent sticks, COM_RC_LOSS_T 0.5 s
    assert ap.mode is Mode.HOLD and "Manual control lost: holding" in texts(ap)
    assert ap.manual_control(ap.t_s, 1.5, 0.0, 0.5, 0.0) == "sticks out of range"


def test_a_robots_position_mode_holds_and_it_has_no_altitude_mode(rover):
    assert rover.manual_control(0.0, 1.0, 0.0, 1.0, 0.0) is None
    assert rover.set_mode(0.0, Mode.POSITION).accepted
    assert rover.command(0.0, cmd(400, 1)).accepted
    run(rover, 2.0)
    assert np.allclose(rover.telemetry().pos_enu_m[:2], (0.0, 0.0), atol=0.01)
    assert "not applicable to a ground rover" in rover.set_mode(rover.t_s, Mode.ALTITUDE).reason


# --- follow target ------------------------------------------------------------------------


def follow_reports(ap: Autopilot, seconds: float, north_mps: float, start_ned, noise_m: float = 0.0,
                   velocity: bool = False, sticks=None, seed: int = 0) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Stream FOLLOW_TARGET at 1 Hz, as MAVSDK's FollowMe does, for a target moving north at
    ``north_mps`` from ``start_ned``; ``sticks`` (pitch, roll, throttle) at 50 Hz if given.
    Returns (time, target ENU, vehicle ENU) once a second."""
    from sitl.face_setpoints import target_report

    rng = np.random.default_rng(seed)
    north, east = start_ned
    out = []
    for _ in range(int(seconds)):
        seen = np.array([east, north, 0.0]) + rng.normal(0.0, noise_m, 3) * (1, 1, 0)
        lat, lon, alt = ORIGIN.to_global(seen)
        vel = (north_mps, 0.0, 0.0) if velocity else (NAN, NAN, NAN)
        ap.follow_target(target_report(ap.t_s, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)),
                                       float(alt), vel, ORIGIN))
        if sticks is None:
            run(ap, 1.0)
        else:
            fly_sticks(ap, *sticks, 1.0)
        north += north_mps
        out.append((ap.t_s, np.array([east, north, 0.0]), ap.telemetry().pos_enu_m.copy()))
    return out


def follower(**params) -> Autopilot:
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500")
    airborne(ap, 10.0)
    for name, value in {"FLW_TGT_HT": 10.0, "FLW_TGT_DST": 8.0, **params}.items():
        ap.params.set(name, value)
    assert ap.set_mode(ap.t_s, Mode.FOLLOW).accepted
    return ap


@pytest.mark.parametrize("velocity", [False, True], ids=["position", "position_and_velocity"])
def test_follow_target_keeps_the_angle_from_a_moving_targets_course(velocity):
    """PX4's test_follow_target_streaming: a target going north at 2 m/s, reported at 1 Hz
    with 1 m of noise; behind it (180°), then ahead (0°), at 8 m and 10 m above home."""
    ap = follower(FLW_TGT_FA=180.0, FLW_TGT_MAX_VEL=15.0)
    here = ap.telemetry().pos_enu_m
    follow_reports(ap, 5, 0.0, (here[1], here[0]), noise_m=1.0, velocity=velocity)
    start = (here[1], here[0])
    for angle, ahead in ((180.0, -8.0), (0.0, 8.0)):
        ap.params.set("FLW_TGT_FA", angle)
        track = follow_reports(ap, 25, 2.0, start, noise_m=1.0, velocity=velocity, seed=int(angle))
        for _, target, drone in track[12:]:
            assert abs(drone[1] - target[1] - ahead) < 3.0 and abs(drone[0] - target[0]) < 3.0
            assert abs(drone[2] - 10.0) < 1.5
        start = (track[-1][1][1], track[-1][1][0])  # the target goes on from where it was


def test_follow_target_without_a_position_holds():
    """PX4's test_follow_target_velocity_streaming_only: velocities alone give nothing to follow."""
    from sitl.face_setpoints import target_report

    ap = follower()
    here = ap.telemetry().pos_enu_m.copy()
    for _ in range(15):  # MAVSDK sends NaN's integer as the latitude when it has no position
        ap.follow_target(target_report(ap.t_s, -2**31, -2**31, NAN, (2.0, 1.0, 0.5), ORIGIN))
        run(ap, 1.0)
    assert np.linalg.norm(ap.telemetry().pos_enu_m - here) < 1.0


def test_the_sticks_adjust_the_follow_height_distance_and_angle():
    """PX4's test_follow_target_rc_adjustment, on a stationary target where the vehicle was."""
    ap = follower(FLW_TGT_FA=0.0, FLW_TGT_DST=10.0, FLW_TGT_MAX_VEL=8.0)
    here = ap.telemetry().pos_enu_m.copy()
    start = (here[1], here[0])

    def geometry(drone):
        d = drone[:2] - here[:2]
        return drone[2], float(np.hypot(*d)), math.atan2(d[0], d[1])  # height, distance, angle from north, clockwise

    settle = follow_reports(ap, 8, 0.0, start, sticks=(0.0, 0.0, 0.5))
    height0, distance0, angle0 = geometry(settle[-1][2])
    up = (follow_reports(ap, 3, 0.0, start, sticks=(0.0, 0.0, 1.0))
          + follow_reports(ap, 3, 0.0, start, sticks=(0.0, 0.0, 0.5)))
    assert geometry(up[-1][2])[0] - height0 > 2.25
    out = (follow_reports(ap, 3, 0.0, start, sticks=(1.0, 0.0, 0.5))
           + follow_reports(ap, 3, 0.0, start, sticks=(0.0, 0.0, 0.5)))
    assert geometry(out[-1][2])[1] - distance0 > 1.5
    distance = geometry(out[-1][2])[1]
    turn = (follow_reports(ap, 3, 0.0, start, sticks=(0.0, 1.0, 0.5))
            + follow_reports(ap, 4, 0.0, start, sticks=(0.0, 0.0, 0.5)))
    turned = math.remainder(geometry(turn[-1][2])[2] - angle0, 2 * math.pi)
    assert turned > min(1.5, 8.0 / distance) * 3.0 * 0.5  # roll right: clockwise, along the circle at ≤ 8 m/s


def test_follow_target_needs_a_flying_quadrotor(quad, rover):
    assert "take off first" in quad.set_mode(0.0, Mode.FOLLOW).reason
    assert "ground rover" in rover.set_mode(0.0, Mode.FOLLOW).reason


# --- return destinations and the fence ------------------------------------------------------


def rally(ap: Autopilot, *points) -> None:
    items = [MissionItem(seq=k, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=mav.MAV_CMD_NAV_RALLY_POINT,
                         current=int(k == 0), autocontinue=0, param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                         x=latlon(x, y)[0], y=latlon(x, y)[1], z=0.0, mission_type=mav.MAV_MISSION_TYPE_RALLY)
             for k, (x, y) in enumerate(points)]
    assert ap.replace_mission(mav.MAV_MISSION_TYPE_RALLY, items) is None


@pytest.mark.parametrize("rtl_type, points, lands_at", [
    (6, [(0.0, 90.0)], (0.0, 90.0)),  # as PX4's test_rtl_type_6_home_is_not_closest: 30 m against 120 m
    (6, [(-100.0, -100.0)], (0.0, 0.0)),  # ...home_is_closest
    (0, [(0.0, 90.0), (0.0, 115.0)], (0.0, 115.0)),  # the closest of them
    (0, [(0.0, 10.0)], (0.0, 0.0)),  # a rally point near home is home's
    (5, [(-100.0, -100.0)], (-100.0, -100.0)),  # rally points only, however far
    (2, [(0.0, 90.0)], (0.0, 0.0)),  # a mission's path: home
])
def test_return_goes_where_rtl_type_says(rtl_type, points, lands_at):
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500", overrides={"RTL_TYPE": rtl_type, "RTL_RETURN_ALT": 20})
    rally(ap, *points)
    airborne(ap, 20.0)
    lat, lon = latlon(0.0, 120.0)  # 120 m north
    assert ap.command(ap.t_s, cmd(192, -1, 0, 0, NAN, lat, lon, ORIGIN.alt_m + 20.0, is_int=True)).accepted
    run(ap, 60.0, until=lambda a: np.hypot(*(a.telemetry().pos_enu_m[:2] - (0.0, 120.0))) < 1.0)
    assert ap.set_mode(ap.t_s, Mode.RETURN).accepted
    run(ap, 200.0, until=lambda a: not a.armed)
    assert not ap.armed and np.allclose(ap.telemetry().pos_enu_m[:2], lands_at, atol=2.0)


@pytest.mark.parametrize("action, then", [(1, Mode.POSITION), (2, Mode.HOLD), (3, Mode.RETURN), (5, Mode.LAND)])
def test_flying_out_of_the_fence_does_gf_action_once(action, then):
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500", overrides={"GF_MAX_HOR_DIST": 30, "GF_ACTION": action})
    airborne(ap, 5.0)
    fly_sticks(ap, 0.0, 0.0, 0.5, 0.1)
    assert ap.set_mode(ap.t_s, Mode.POSITION).accepted
    fly_sticks(ap, 0.5, 0.0, 0.5, 12.0)  # 5 m/s east: out after about 7 s
    said = [t for t in texts(ap) if t.startswith("Geofence breached")]
    assert len(said) == 1 and ap.mode is then


def test_waypoints_with_no_hold_are_flown_through_straight_on_and_stopped_at_in_a_corner():
    """PX4's test_straight_mission wants more than 4 m/s all the way to its third waypoint."""
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500")
    legs = [(0.01, 0.01), (0.01, 20.0), (0.01, 40.0), (0.01, 60.0), (20.0, 60.0)]  # north ×3, a right angle east
    items = [item(i, mav.MAV_CMD_NAV_WAYPOINT, x, y, 10.0, p1=0.0, p2=NAN) for i, (x, y) in enumerate(legs)]
    assert ap.replace_mission(mav.MAV_MISSION_TYPE_MISSION, items) is None
    assert ap.command(0.0, cmd(400, 1)).accepted and ap.set_mode(0.0, Mode.MISSION).accepted
    speeds: dict[int, list[float]] = {}
    run(ap, 60.0, until=lambda a: speeds.setdefault(a.mission_seq, []).append(
        math.hypot(*a.telemetry().vel_enu_mps[:2])) or a.mission_state == mav.MISSION_STATE_COMPLETE)
    assert ap.mission_state == mav.MISSION_STATE_COMPLETE
    assert min(speeds[2]) > 4.0  # through waypoint 1 at the cruise speed
    assert min(speeds[4][:40]) < 1.0  # waypoint 3 is a corner: stopped there first


# --- spare outputs: DO_SET_ACTUATOR ------------------------------------------------------------


def test_do_set_actuator_drives_the_spare_outputs_routed_to_it():
    """PX4's test_command_int_set_actuator_single_unset_param: COMMAND_INT's x, y are actuators
    5 and 6 ×1e7, each unset alone by INT32_MAX; NaN leaves 1–4."""
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500", overrides={"PWM_MAIN_FUNC5": 305, "PWM_MAIN_FUNC6": 306})
    assert ap.telemetry().outputs_us[4:] == (900.0, 900.0, 0.0, 0.0)  # disarmed; 7 and 8 have no function
    assert ap.command(0.0, cmd(400, 1)).accepted
    int_max = 2**31 - 1
    result = ap.command(0.0, Command(mav.MAV_CMD_DO_SET_ACTUATOR, (NAN, NAN, NAN, NAN, 5_000_000, int_max, 0.0),
                                     mav.MAV_FRAME_MISSION, True))
    assert result.accepted
    assert ap.telemetry().outputs_us[4:6] == (1750.0, 900.0)  # 5 at 0.5; 6 never set
    assert ap.command(0.0, cmd(mav.MAV_CMD_DO_SET_ACTUATOR, 0, 0, 0, 0, -1.0, 1.0, 0)).accepted  # COMMAND_LONG
    assert ap.telemetry().outputs_us[4:6] == (1000.0, 2000.0)
    assert ap.command(0.0, cmd(mav.MAV_CMD_DO_SET_ACTUATOR, 1.5)).code == mav.MAV_RESULT_DENIED
    with pytest.raises(ValueError):
        ap.params.set("PWM_MAIN_FUNC1", 0)  # a motor's output stays the motor's


def test_a_mission_sets_actuators_and_arms_from_its_items():
    """PX4's test_mission_set_actuator_scaling and test_mission_global_frame_arm_disarm."""
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500", overrides={"PWM_MAIN_FUNC5": 305})
    int_max = 2**31 - 1
    set_actuator = MissionItem(seq=2, frame=mav.MAV_FRAME_MISSION, command=mav.MAV_CMD_DO_SET_ACTUATOR, current=0,
                               autocontinue=1, param1=NAN, param2=NAN, param3=NAN, param4=NAN, x=5_000_000, y=int_max,
                               z=0.0, mission_type=mav.MAV_MISSION_TYPE_MISSION)
    arm = MissionItem(seq=1, frame=mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=mav.MAV_CMD_COMPONENT_ARM_DISARM,
                      current=0, autocontinue=1, param1=1.0, param2=NAN, param3=NAN, param4=NAN, x=int_max, y=int_max,
                      z=NAN, mission_type=mav.MAV_MISSION_TYPE_MISSION)
    items = [item(0, mav.MAV_CMD_NAV_TAKEOFF, 0.01, 0.01, 5.0), arm, set_actuator,
             item(3, mav.MAV_CMD_NAV_WAYPOINT, 0.01, 5.0, 5.0), item(4, mav.MAV_CMD_NAV_LAND, 0.01, 5.0, 0.0)]
    assert ap.replace_mission(mav.MAV_MISSION_TYPE_MISSION, items) is None
    assert ap.command(0.0, cmd(400, 1)).accepted and ap.set_mode(0.0, Mode.MISSION).accepted
    run(ap, 15.0, until=lambda a: a.mission_seq >= 3)
    assert ap.armed and ap.telemetry().outputs_us[4] == 1750.0
    run(ap, 60.0, until=lambda a: not a.armed)
    assert not ap.armed and ap.mission_state == mav.MISSION_STATE_COMPLETE


def test_a_return_flies_round_the_fence_plans_exclusion_zones():
    """PX4's test_return_direct_with_geofence_obstruction: home lies beyond an exclusion polygon
    and circle, inside an inclusion polygon; the return goes round them and lands at home."""
    from sitl.fence_route import Zones, inside

    scale = 0.3  # PX4's plan at a third of its size, to keep the test short
    outside = [(scale * x, scale * y) for x, y in [(-658.4, 149.7), (-160.6, 92.4), (-98.7, -110.2), (-285.6, -97.3)]]
    within = [(scale * x, scale * y) for x, y in [(-786.6, 247.9), (-0.3, 242.7), (493.6, -557.4), (-553.9, -456.4)]]
    circle = (scale * -207.6, scale * -271.4, scale * 111.05)
    start = (scale * -418.4, scale * -363.1)  # south-west, past the circle: straight home crosses both zones

    def vertices(command, points):
        return [MissionItem(seq=0, frame=mav.MAV_FRAME_GLOBAL_INT, command=command, current=0, autocontinue=0,
                            param1=float(len(points)), param2=0.0, param3=0.0, param4=0.0, x=latlon(x, y)[0],
                            y=latlon(x, y)[1], z=0.0, mission_type=mav.MAV_MISSION_TYPE_FENCE) for x, y in points]

    fence = vertices(mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, outside) + vertices(
        mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, within) + [MissionItem(
            seq=0, frame=mav.MAV_FRAME_GLOBAL_INT, command=mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, current=0,
            autocontinue=0, param1=circle[2], param2=0.0, param3=0.0, param4=0.0, x=latlon(*circle[:2])[0],
            y=latlon(*circle[:2])[1], z=0.0, mission_type=mav.MAV_MISSION_TYPE_FENCE)]
    fence = [MissionItem(**{**f.__dict__, "seq": k}) for k, f in enumerate(fence)]
    zones = Zones((np.array(within),), (np.array(outside),), (), (circle,))
    ap = Autopilot("quad", origin=ORIGIN, airframe="x500", overrides={"RTL_RETURN_ALT": 20})
    assert ap.replace_mission(mav.MAV_MISSION_TYPE_FENCE, fence) is None
    airborne(ap, 20.0)
    lat, lon = latlon(*start)
    assert ap.command(ap.t_s, cmd(192, -1, 0, 0, NAN, lat, lon, ORIGIN.alt_m + 20.0, is_int=True)).accepted
    run(ap, 100.0, until=lambda a: np.hypot(*(a.telemetry().pos_enu_m[:2] - start)) < 1.0)
    assert ap.set_mode(ap.t_s, Mode.RETURN).accepted and len(ap.rtl.corners) > 1
    clear = []
    for _ in range(1000):  # 100 s, the true position checked every 0.1 s
        run(ap, 0.1)
        clear.append(inside(zones, ap.vehicle.truth.pos_enu_m[:2]))
        if not ap.armed:
            break
    assert not ap.armed and all(clear) and np.allclose(ap.telemetry().pos_enu_m[:2], (0.0, 0.0), atol=2.0)


def test_a_resent_target_keeps_it_alive_and_says_nothing_new():
    """MAVSDK resends its last FOLLOW_TARGET every second of its own time: at 1x between the
    test's own reports. A resend changes nothing but when the target was last heard of."""
    from sitl.face_setpoints import target_report

    def follow(resend: bool) -> Autopilot:
        ap = follower()
        for second in range(6):
            lat, lon, alt = ORIGIN.to_global(np.array([0.0, 2.0 * second, 0.0]))
            report = target_report(ap.t_s, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), float(alt),
                                   (NAN, NAN, NAN), ORIGIN)
            ap.follow_target(report)
            run(ap, 0.5)
            if resend:
                ap.follow_target(dataclasses.replace(report, t_s=ap.t_s))
            run(ap, 0.5)
        return ap

    plain, resent = follow(False), follow(True)
    assert np.array_equal(plain.follow.velocity, resent.follow.velocity) and plain.follow.velocity[1] > 0.5
    assert np.array_equal(plain.telemetry().pos_enu_m, resent.telemetry().pos_enu_m)
    assert resent.follow.heard_s == pytest.approx(plain.follow.heard_s + 0.5, abs=0.01)
