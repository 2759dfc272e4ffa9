"""Benchmark: the Qball-X4 plant and flight controller (prints numbers).

    .venv/bin/python tests/bench/bench_quadrotor.py

- one quadrotor flying the Section 6.4.1 test with ISMC (1 kHz RK4 physics, 200 Hz
  control and sensors): simulated seconds per wall second, the share of the plant, and
  a vehicle process's whole control step (``QuadVehicle.step``);
- a fleet of 50 and of 1000: wall time of one batched 1 ms physics step per vehicle, and
  of one 200 Hz sensor + controller update per vehicle;
- first: the first calls of the numba kernels in this process (plant, sensors,
  controller): their compile time when ``sitl/__pycache__`` holds no compiled kernels
  (delete its ``quadrotor*.nb*`` and ``flight.*.nb*`` files), else the cache's load time.
The machine is shared and noisy: each figure is the best of a few repeats.
"""

from __future__ import annotations

import time

import numpy as np

from sitl.flight import FLY, FlightController, Setpoint
from sitl.quadrotor import Payload, Quadrotors, hover_duty
from sitl.quadrotor_sensors import LAB_NOISE, Sensors
from sitl.vehicle_quad import QuadVehicle
from sitl.waypoint_trial import END_S, IDEAL, run_flight_test


def best(fn, repeats: int = 3) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def first_calls() -> None:
    start = time.perf_counter()
    quad = Quadrotors(1)
    quad.step(0.0, np.full((1, 4), 0.08), substeps=5)
    quad.derivative(0.0, quad.x, np.full((1, 4), 0.08))
    FlightController(1, "ismc").update(0.0, Sensors(1).measure(0.0, quad), Setpoint(np.zeros(3)))
    print(f"first calls of the kernels (compile, or load from the cache): {time.perf_counter() - start:5.2f} s")


def one_quadrotor() -> None:
    wall = best(lambda: run_flight_test("ismc", 0.17, plant=IDEAL))
    print(f"one quadrotor, ISMC, 1 kHz physics + 200 Hz control: {END_S / wall:6.1f} simulated s per wall s")
    quad = Quadrotors(1, payload=Payload(0.17, (0.14, -0.14, 0.0)), pos_enu_m=(0.0, 0.0, 1.0))
    duty = np.full((1, 4), hover_duty(1.57))
    steps = 1000

    def plant() -> None:
        for k in range(steps // 5):
            quad.step(k * 5e-3, duty, substeps=5)

    per_step = best(plant) / steps
    print(f"  plant alone: {per_step * 1e6:5.2f} µs per 1 ms step ({1e-3 / per_step:5.0f}x real time)")
    vehicle, target = QuadVehicle((0.0, 0.0, 0.0), 0.0, "ismc"), np.array([0.0, 0.0, 1.0])
    clock = iter(np.arange(10**6) * vehicle.dt_s)

    def control_steps(count: int = 2000) -> None:
        for _ in range(count):
            vehicle.fly(target, 0.0)  # what the autopilot does every tick
            vehicle.step(next(clock))

    control_steps()  # off the floor
    tick = best(control_steps, 5) / 2000
    print(f"  a vehicle process's control step (fly + sensors + ISMC + 5 physics steps): {tick * 1e6:5.1f} µs")


def fleet(n: int) -> None:
    payloads = [Payload(0.17 * (i % 2), (0.14, -0.14, 0.0)) for i in range(n)]
    quad = Quadrotors(n, payload=payloads, pos_enu_m=np.c_[np.arange(n) * 0.5, np.zeros(n), np.ones(n)])
    duty = np.full((n, 4), hover_duty(1.5))
    steps = 200

    def plant() -> None:
        for k in range(steps // 5):
            quad.step(k * 5e-3, duty, substeps=5)

    physics = best(plant) / steps
    sensors, fc = Sensors(n, LAB_NOISE), FlightController(n, "ismc")
    sp = Setpoint(quad.x[:, :3].copy(), 0.0, FLY)
    updates = 100

    def control() -> None:
        for k in range(updates):
            fc.update(k * 5e-3, sensors.measure(k * 5e-3, quad), sp)

    ctrl = best(control) / updates
    print(f"{n:5d} vehicles: physics step {physics * 1e6 / n:6.3f} µs/vehicle ({physics * 1e6:7.1f} µs), "
          f"sensors + ISMC update {ctrl * 1e6 / n:6.3f} µs/vehicle; "
          f"{1e-3 / (physics + ctrl / 5):5.2f}x real time for the fleet")


if __name__ == "__main__":
    first_calls()
    one_quadrotor()
    for n in (50, 1000):
        fleet(n)
