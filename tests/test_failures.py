"""Failure injection (MAV_CMD_INJECT_FAILURE behind SYS_FAILURE_EN): what each failure
does to a quadrotor and a robot, and what the link does when it is cut."""

from __future__ import annotations

import numpy as np
import pytest

from mission.dialect import concord as M
from mission.wire.modes import Mode
from sitl.autopilot import Autopilot
from sitl.failures import BARO, GARBAGE, GPS, LINK, MAG, MOTOR, OFF, OK, STUCK, WRONG, Failures
from tests.test_autopilot import ORIGIN, airborne, cmd, run, texts

INJECT = M.MAV_CMD_INJECT_FAILURE


def enabled(kind: str, **kw) -> Autopilot:
    ap = Autopilot(kind, start=(0.0, 0.0, 0.0), origin=ORIGIN, **kw)
    ap.params.set("SYS_FAILURE_EN", 1)
    return ap


def test_injection_needs_sys_failure_en_and_says_what_it_cannot_fail():
    ap = Autopilot("quad", origin=ORIGIN)
    result = ap.command(0.0, cmd(INJECT, GPS, OFF, 0))
    assert result.code == M.MAV_RESULT_DENIED and "SYS_FAILURE_EN" in result.reason
    ap.params.set("SYS_FAILURE_EN", 1)
    for unit, failure, why in ((M.FAILURE_UNIT_SENSOR_GYRO, OFF, "gyroscope"),
                               (M.FAILURE_UNIT_SYSTEM_RC_SIGNAL, OFF, "no RC"),
                               (M.FAILURE_UNIT_SENSOR_AIRSPEED, OFF, "nothing to fail"),
                               (GPS, M.FAILURE_TYPE_SLOW, "not simulated"),
                               (MOTOR, OFF, "instance 5")):
        result = ap.command(0.0, cmd(INJECT, unit, failure, 5 if why == "instance 5" else 0))
        assert result.code == M.MAV_RESULT_UNSUPPORTED and why in result.reason
    assert ap.failures == Failures.none("quad")


def test_failures_compose_per_instance_and_ok_restores():
    f = Failures.none("quad")
    f, ok = f.inject("quad", MOTOR, WRONG, 2)
    f, _ = f.inject("quad", GPS, GARBAGE, 0)
    assert ok.accepted and f.motors == (OK, WRONG, OK, OK) and f.position == GARBAGE
    assert f.describe() == "position GARBAGE, motor 2 WRONG"
    f, _ = f.inject("quad", MOTOR, OFF, 0)
    assert f.motors == (OFF,) * 4
    f, _ = f.inject("quad", MOTOR, OK, 0)
    f, _ = f.inject("quad", GPS, OK, 0)
    assert f == Failures.none("quad") and f.describe() == "none"
    rover, result = Failures.none("rover").inject("rover", MOTOR, OFF, 3)
    assert not result.accepted and "wheels 1 (left) and 2 (right)" in result.reason


def test_losing_the_position_fix_lands_the_quad_level_where_it_was():
    """PX4 without a position estimate descends; here the estimate freezes, the level
    descent keeps it in place, and it cannot arm again until the fix is back."""
    ap = enabled("quad")
    airborne(ap, 2.0)
    run(ap, 3.0)
    assert ap.command(ap.t_s, cmd(INJECT, GPS, OFF, 0)).accepted
    run(ap, 0.1)
    assert ap.mode is Mode.LAND and ap.failsafe == "position" and not ap.sensors_ok()
    assert "Position lost: landing" in texts(ap)
    assert ap.set_mode(ap.t_s, Mode.HOLD).code == M.MAV_RESULT_DENIED
    assert "position failsafe" in ap.command(ap.t_s, cmd(M.MAV_CMD_DO_ORBIT, 2.0)).reason  # nor an orbit
    run(ap, 20.0, until=lambda a: not a.armed)
    assert not ap.armed and np.hypot(*ap.vehicle.plant.x[0, :2]) < 0.05
    assert "sensors not healthy" in ap.command(ap.t_s, cmd(400, 1)).reason
    assert ap.command(ap.t_s, cmd(INJECT, GPS, OK, 0)).accepted
    run(ap, 0.1)
    assert ap.failsafe is None and ap.sensors_ok() and "Position regained" in texts(ap)
    assert ap.command(ap.t_s, cmd(400, 1)).accepted


def test_a_garbage_position_fix_is_noisy_and_turning_injection_off_restores_it():
    ap = enabled("quad", seed=3)
    assert ap.command(0.0, cmd(INJECT, GPS, GARBAGE, 0)).accepted
    samples = []
    for _ in range(400):
        run(ap, ap.dt_s)
        samples.append(ap.telemetry().pos_enu_m.copy())
    assert np.std(samples, axis=0) == pytest.approx([0.02] * 3, rel=0.2)
    ap.params.set("SYS_FAILURE_EN", 0)
    run(ap, ap.dt_s)
    assert ap.failures == Failures.none("quad") and "Failures: none" in texts(ap)
    calm = []
    for _ in range(100):
        run(ap, ap.dt_s)
        calm.append(ap.telemetry().pos_enu_m.copy())
    assert np.std(calm, axis=0).max() < 0.002


@pytest.mark.parametrize("reference, then", [(0, "Height source: GNSS"), (1, None)])
def test_a_lost_barometer_is_said_and_the_height_comes_from_the_other_source(reference, then):
    """PX4's failsafe tests fail the barometer mid-mission with EKF2_HGT_REF at baro or GPS
    and expect the mission to go on: the estimator falls back to the other source."""
    from sitl.face_streams import Builders

    ap = enabled("quad")
    ap.params.set("EKF2_HGT_REF", reference)
    airborne(ap, 2.0)
    run(ap, 1.0)
    texts(ap)
    builders = Builders("quad", 1, ORIGIN)
    before = builders.build(M.MAVLINK_MSG_ID_HIGHRES_IMU, ap.telemetry(), ap.t_s)
    assert ap.command(ap.t_s, cmd(INJECT, BARO, OFF, 0)).accepted
    run(ap, 3.0)
    said = texts(ap)
    assert "Failures: barometer OFF" in said and ((then in said) if then else not any("Height" in t for t in said))
    tel = ap.telemetry()
    status = builders.build(M.MAVLINK_MSG_ID_SYS_STATUS, tel, ap.t_s)
    assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_GPS
    assert builders.build(M.MAVLINK_MSG_ID_GPS_RAW_INT, tel, ap.t_s).fix_type == M.GPS_FIX_TYPE_3D_FIX
    imu = builders.build(M.MAVLINK_MSG_ID_HIGHRES_IMU, tel, ap.t_s)
    assert imu.fields_updated & 0x1E00 == 0 and imu.abs_pressure == 0.0 and before.abs_pressure > 900
    assert ap.mode is Mode.HOLD and ap.failsafe is None and abs(ap.vehicle.pos_enu_m[2] - 2.0) < 0.1


def test_the_height_source_follows_its_parameter_as_the_parameter_changes():
    """EKF2_HGT_REF set in flight, both sources healthy: the source changes with it, and is said."""
    ap = enabled("quad")
    airborne(ap, 2.0)
    texts(ap)
    for reference, source in ((0, "barometer"), (1, "GNSS")):
        ap.params.set("EKF2_HGT_REF", reference)
        run(ap, 0.1)
        assert f"Height source: {source}" in texts(ap)


def test_a_stuck_magnetometer_holds_its_reading_and_a_robot_has_neither():
    from sitl.face_streams import Builders

    ap = enabled("quad")
    airborne(ap, 2.0)
    builders = Builders("quad", 1, ORIGIN)
    builders.build(M.MAVLINK_MSG_ID_HIGHRES_IMU, ap.telemetry(), ap.t_s)
    assert ap.command(ap.t_s, cmd(INJECT, MAG, STUCK, 0)).accepted
    held = builders.build(M.MAVLINK_MSG_ID_HIGHRES_IMU, ap.telemetry(), ap.t_s)
    ap.vehicle.plant.x[0, 8] += 1.0  # the body turns; a stuck compass does not see it
    run(ap, 0.1)
    stuck = builders.build(M.MAVLINK_MSG_ID_HIGHRES_IMU, ap.telemetry(), ap.t_s)
    assert (stuck.xmag, stuck.ymag, stuck.zmag) == (held.xmag, held.ymag, held.zmag)
    assert stuck.fields_updated & 0x1C0 == 0x1C0
    run(ap, 5.0)
    assert ap.armed and ap.failsafe is None and abs(ap.vehicle.pos_enu_m[2] - 2.0) < 0.1  # flight goes on
    grounded = enabled("quad")
    assert grounded.command(0.0, cmd(INJECT, MAG, OFF, 0)).accepted
    assert "sensors not healthy" in grounded.command(0.0, cmd(400, 1)).reason  # PX4's pre-flight check
    rover = enabled("rover")
    for unit in (BARO, MAG):
        refused = rover.command(0.0, cmd(INJECT, unit, OFF, 0))
        assert refused.code == M.MAV_RESULT_UNSUPPORTED and "a robot carries no" in refused.reason


def test_the_ground_truth_is_the_plant_not_what_a_failed_sensor_reads():
    """HIL_STATE_QUATERNION (MAVSDK's ground truth, which PX4's own tests store home from)
    carries the true state: a garbage position fix does not reach it."""
    from sitl.face_streams import Builders

    ap = enabled("quad", seed=3)
    assert ap.command(0.0, cmd(INJECT, GPS, GARBAGE, 0)).accepted
    builders = Builders("quad", 1, ORIGIN)
    measured, true = [], []
    for _ in range(200):
        run(ap, ap.dt_s)
        tel = ap.telemetry()
        measured.append(builders.build(M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, tel, ap.t_s).lat)
        true.append(builders.build(M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, tel, ap.t_s))
    assert np.std(measured) > 1.0  # 2 cm of noise is 1.8e-7 degrees of latitude
    assert {(m.lat, m.lon, m.alt, m.vx, m.vy, m.vz) for m in true} == {(*builders._global(np.zeros(3)), 0, 0, 0)}
    q = builders.build(M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, tel, ap.t_s)
    assert true[-1].zacc == -1000 and true[-1].attitude_quaternion == pytest.approx((q.q1, q.q2, q.q3, q.q4), abs=0.01)


@pytest.mark.parametrize("law, offset_m", [("lqr", 0.03), ("ismc", 0.005)])
def test_a_weak_motor_is_a_matched_disturbance_the_ismc_rejects(law, offset_m):
    """Chapter 6's point, by injection: motor 1 a tenth of its range weaker pitches the
    Qball-X4; the LQR settles several centimetres off, the ISMC within millimetres."""
    ap = enabled("quad", controller=law)
    airborne(ap, 1.0)
    run(ap, 3.0)
    assert ap.command(ap.t_s, cmd(INJECT, MOTOR, WRONG, 1)).accepted
    run(ap, 10.0)
    off = float(np.hypot(*ap.telemetry().pos_enu_m[:2]))
    assert (off > offset_m) if law == "lqr" else (off < offset_m)
    assert ap.flying


def test_a_dead_motor_brings_the_quad_down():
    ap = enabled("quad")
    airborne(ap, 2.0)
    assert ap.command(ap.t_s, cmd(INJECT, MOTOR, OFF, 3)).accepted
    run(ap, 3.0, until=lambda a: not a.flying)
    assert not ap.flying


def test_a_dead_wheel_stops_the_robot_arriving_and_a_slipping_one_slows_it():
    arrivals = {}
    for failure in (OK, WRONG, OFF):
        ap = enabled("rover")
        assert ap.command(0.0, cmd(400, 1)).accepted
        assert ap.command(0.0, cmd(INJECT, MOTOR, failure, 2)).accepted
        lat, lon = 47.397751, 8.545594  # about a metre north of the origin
        assert ap.command(0.0, cmd(192, -1, 0, 0, np.nan, lat, lon, np.nan)).accepted
        arrivals[failure] = run(ap, 30.0, until=lambda a: a.guidance.arrived())
    assert arrivals[OK] < arrivals[WRONG] < 30.0 and arrivals[OFF] == 30.0


def test_a_rover_stops_when_its_position_fix_is_lost():
    ap = enabled("rover")
    assert ap.command(0.0, cmd(400, 1)).accepted
    assert ap.command(0.0, cmd(INJECT, GPS, OFF, 0)).accepted
    run(ap, 0.1)
    assert ap.mode is Mode.HOLD and "Position lost: holding" in texts(ap)
    result = ap.command(ap.t_s, cmd(INJECT, GPS, GARBAGE, 0))
    assert result.code == M.MAV_RESULT_UNSUPPORTED and "exact" in result.reason


def test_a_cut_link_is_silent_and_deaf_but_to_the_command_that_restores_it():
    from tests.test_face import SYSID, Rig, acks, long

    rig = Rig("quad")
    rig.run(1.0)
    rig.received(0)
    rig.send(long(SYSID, INJECT, LINK, OFF, 0))
    (ack,) = acks(rig.received(0))  # the command that cuts the link is still answered
    assert ack.result == M.MAV_RESULT_ACCEPTED and rig.ap.failures.link_off
    rig.send(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))
    rig.send(long(SYSID, M.MAV_CMD_COMPONENT_ARM_DISARM, 1))
    rig.run(2.0)
    assert rig.received(0) == [] and rig.ap.gcs_beats == [] and not rig.ap.armed
    assert rig.face.counters["silenced"] > 0
    rig.send(long(SYSID, INJECT, LINK, OK, 0))
    rig.run(2.0)
    received = rig.received(0)
    assert acks(received)[0].result == M.MAV_RESULT_ACCEPTED
    assert any(m.get_type() == "HEARTBEAT" for m in received)
