"""Quadrotors stepped together (sitl.vehicle_quad.step_each: one kernel call of the
sensors, flight controllers and plants for a host's quadrotors, their states rows of
arrays kept from tick to tick) fly exactly as each stepped alone: the same floats, whatever
mixes of airframes, laws, payloads, failures, setpoint modes and capture a host holds, and
when a vehicle is bumped, restarted or changes its law (leaving its group) on the way."""

import numpy as np

from mission.vocabulary import Controller
from sitl.autopilot_types import QBALL_X4, X500
from sitl.battery import Battery
from sitl.failures import GARBAGE, OFF, OK, WRONG
from sitl.flight import FlightState
from sitl.quadrotor_sensors import LAB_NOISE, MotionCapture, Sensors
from sitl.vehicle_quad import QUAD_DT_S, QuadVehicle, step_each

PAYLOAD = (0.17, (0.02, -0.01, 0.0))


def fleet() -> list[QuadVehicle]:
    """Ten quadrotors a host might hold: two airframes, both laws, a payload, a seed each,
    and one whose position comes through the lab's delayed capture (stepped alone)."""
    vehicles = [QuadVehicle((0.3 * k, -0.2 * k, 0.0), 0.1 * k, Controller.ISMC if k % 3 else Controller.LQR,
                            seed=k, payload=PAYLOAD if k == 4 else (0.0, (0.0, 0.0, 0.0)),
                            airframe=X500 if k in (2, 7) else QBALL_X4)
                for k in range(9)]
    lab = Sensors(1, LAB_NOISE, seed=9, capture=MotionCapture(rate_hz=120.0, latency_s=0.01))
    vehicles.append(QuadVehicle((1.0, 1.0, 0.0), 0.0, seed=9, sensors=lab))
    return vehicles


def ask(vehicles: list[QuadVehicle], k: int, t: float) -> None:
    """Each vehicle's setpoint and injected failures at tick k: take-offs, a moving
    setpoint, an attitude, a landing, an idle, a lost and a garbage fix, a weak motor."""
    for i, v in enumerate(vehicles):
        target = np.array([0.3 * i + 0.5, 0.2, 1.0 + 0.1 * i])
        if i == 1 and k > 100:
            v.fly(target, 0.5, (np.array([0.2, 0.0, 0.0]), np.array([0.0, 0.1, 0.0]), 0.05))
        elif i == 3 and 200 < k < 400:
            v.attitude(0.05, -0.03, 0.2, 0.6)
        elif i == 5 and k > 300:
            v.land(target, 0.0)
        elif i == 6 and k < 150:
            v.idle(target, 0.0)
        else:
            v.head_for(t, target, 1.0, 0.2 * i)
        if k == 250:
            v.fail(OFF if i == 0 else GARBAGE if i == 8 else OK, (WRONG, OK, OK, OK) if i == 4 else (OK,) * 4)
        if k == 350 and i == 0:
            v.fail(OK, (OK,) * 4)
        if k == 320 and i in (3, 9):
            v.flight.state = FlightState()  # a restart mid-flight (in a group, and alone)
        if k == 340 and i == 8:  # a state set that keeps its step: the same group, its own state
            v.flight.state = FlightState(t_s=t - QUAD_DT_S, z_ref=0.8)
        if k == 360 and i == 1:  # its state set from outside (a test harness's teleport)
            v.plant.x = v.plant.x + np.eye(1, 16, 2) * 0.01
        if k == 120 and i == 6:
            v.pushed_to(2.5, -1.0)  # on the floor, bumped by a robot
        if k == 200 and i == 5:
            v.flight.law = Controller.LQR  # it leaves its group for the other law's


def test_quadrotors_stepped_together_fly_as_each_alone():
    together, alone = fleet(), fleet()
    packs = [Battery() for _ in together], [Battery() for _ in alone]
    for k in range(500):
        t = k * QUAD_DT_S
        for vehicles in (together, alone):
            ask(vehicles, k, t)
        step_each(t, together)
        for v in alone:
            v.step(t)
        for vehicles, batteries in ((together, packs[0]), (alone, packs[1])):
            for v, battery in zip(vehicles, batteries):
                v.draw(battery, QUAD_DT_S, True)
        if k % 50 == 49 or k in (121, 201, 251, 321, 341, 351, 361):
            for a, b in zip(together, alone):
                np.testing.assert_array_equal(a.plant.x, b.plant.x)
                np.testing.assert_array_equal(a.plant.landed, b.plant.landed)
                np.testing.assert_array_equal(a.duty, b.duty)
                for got, want in zip(a.meas, b.meas):
                    np.testing.assert_array_equal(got, want)
                assert a.flight.state == b.flight.state
    assert max(float(v.pos_enu_m[2]) for v in together) > 0.5
    # and they were stepped together, a kernel call for each airframe and law (rows of one
    # array); the vehicle of delayed capture alone
    v = together
    assert batched(v[1].plant.x, v[4].plant.x) and batched(v[0].plant.x, v[3].plant.x)
    assert batched(v[2].plant.x, v[7].plant.x) and not batched(v[0].plant.x, v[1].plant.x)
    assert batched(v[1].meas.pos_enu_m, v[8].meas.pos_enu_m) and batched(v[1].duty, v[8].duty)
    assert batched(v[0].duty, v[5].duty)  # (5 flies the LQR since tick 200)
    assert v[9].plant.x.base is None and not batched(v[9].meas.pos_enu_m, v[1].meas.pos_enu_m)

def batched(a: np.ndarray, b: np.ndarray) -> bool:
    """Rows of one array: what one kernel call made."""
    return a.base is not None and a.base is b.base

def test_one_vehicle_or_none_steps_alone():
    """A host of one quadrotor (or a pass with none) goes through the same function."""
    one, same = fleet()[:1], fleet()[:1]
    for k in range(50):
        t = k * QUAD_DT_S
        for v in one + same:
            v.head_for(t, np.array([0.0, 0.0, 1.0]), 1.0, 0.0)
        step_each(t, one)
        same[0].step(t)
        step_each(t, [])
    np.testing.assert_array_equal(one[0].plant.x, same[0].plant.x)


def test_sensors_measured_together_draw_each_its_own_noise():
    """A host's sensors' noise rows (drawn a block at a time from each sensor's stream and
    stacked side by side) are each sensor's own, across block boundaries and when every
    sensor's noise is set anew at once (their samples all as far used: a fresh block)."""
    from sitl.quadrotor import Quadrotors
    from sitl.quadrotor_sensors import SensorNoise, SensorRows

    plants = [Quadrotors(1) for _ in range(3)]
    together, alone = ([Sensors(1, LAB_NOISE, seed=k) for k in range(3)] for _ in range(2))
    rows = SensorRows(together)
    x, com = np.concatenate([p.x for p in plants]), np.concatenate([p.mass.com_m for p in plants])
    for k in range(2 * Sensors.BLOCK + 10):
        if k == Sensors.BLOCK + 5:
            for s in together + alone:
                s.set_noise(SensorNoise(position_m=0.1))
        got = rows.measure(k * QUAD_DT_S, x, com)
        for i, (s, p) in enumerate(zip(alone, plants)):
            want = s.measure(k * QUAD_DT_S, p)
            for j in range(4):
                np.testing.assert_array_equal(got[j, i:i + 1], want[j + 1], err_msg=f"tick {k}, sensor {i}")


def test_an_idle_asked_again_keeps_its_setpoint_and_a_new_one_is_taken():
    """A disarmed quadrotor is asked to idle at every tick by the same objects: it keeps the
    setpoint it has; a new target or yaw is a new setpoint."""
    from sitl.flight import IDLE

    v = QuadVehicle((0.0, 0.0, 0.0), 0.0)
    here, there = np.zeros(3), np.array([1.0, 2.0, 0.0])
    yaw = 0.25
    v.idle(here, yaw)
    kept = v.setpoint
    v.idle(here, yaw)
    assert v.setpoint is kept
    v.idle(there, yaw)
    assert v.setpoint.pos_enu_m is there and v.setpoint.mode == IDLE
    v.idle(there, 0.5)
    assert v.setpoint.yaw_rad == 0.5 and v.setpoint.pos_enu_m is there
