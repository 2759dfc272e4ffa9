"""Benchmark: what a vehicle host's quadrotors cost one at a time, stepped together as a
host in lockstep steps them, and as one batch of n (prints numbers).

    .venv/bin/python -m tests.bench.bench_quad_batch [--sizes 25,78,125] [--ticks 400]

The part of a quadrotor's control tick that is numba kernels for one vehicle and for n
(sensors, flight controller, plant: :class:`sitl.quadrotor_sensors.Sensors`,
:class:`sitl.flight.FlightController`, :class:`sitl.quadrotor.Quadrotors`) is stepped for
n hovering vehicles three ways: each :class:`sitl.vehicle_quad.QuadVehicle` alone (a host
out of lockstep), all of them by :func:`sitl.vehicle_quad.step_each` (a host in lockstep:
their states rows of arrays kept from tick to tick, one kernel call each), and one rig of
n (the kernels' own cost, the floor). CPU µs per vehicle and tick of each. One at a
time the cost per vehicle grows with n: the vehicles' arrays and objects stop fitting
the caches.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mission.vocabulary import Controller
from sitl.flight import FLY, FlightController, Setpoint
from sitl.quadrotor import Quadrotors
from sitl.quadrotor_sensors import LAB_NOISE, Sensors
from sitl.vehicle_quad import QuadVehicle, step_each

DT_S = 0.005  #: the control tick
SUBSTEPS = 5  #: physics steps of 1 ms a tick
WARM_TICKS = 50
HOVER = np.array([0.0, 0.0, 0.5])


class Rig:
    """n quadrotors' sensors, controller and plant, hovering at 0.5 m."""

    def __init__(self, n: int) -> None:
        self.plant, self.sensors = Quadrotors(n), Sensors(n, LAB_NOISE, seed=1)
        self.flight = FlightController(n, Controller.LQR)
        self.setpoint = Setpoint(np.zeros((n, 3)) + (0.0, 0.0, 0.5), 0.0, FLY)

    def tick(self, t_s: float) -> None:
        meas = self.sensors.measure(t_s, self.plant)
        self.plant.step(t_s, self.flight.update(t_s, meas, self.setpoint), substeps=SUBSTEPS)


def measure(n: int, ticks: int) -> tuple[float, float, float]:
    """CPU µs per vehicle and tick: n vehicles one at a time, n stepped together, one rig of n."""
    vehicles = [QuadVehicle(seed=k, law=Controller.LQR) for k in range(n)]
    together = [QuadVehicle(seed=k, law=Controller.LQR) for k in range(n)]
    batch = Rig(n)

    def alone(t_s: float) -> None:
        for v in vehicles:
            v.fly(HOVER, 0.0)
            v.step(t_s)

    def stepped_together(t_s: float) -> None:
        for v in together:
            v.fly(HOVER, 0.0)
        step_each(t_s, together)

    spent = []
    for run in (alone, stepped_together, batch.tick):
        for k in range(WARM_TICKS):
            run(k * DT_S)
        t0 = time.process_time()
        for k in range(WARM_TICKS, WARM_TICKS + ticks):
            run(k * DT_S)
        spent.append(1e6 * (time.process_time() - t0) / (ticks * n))
    return spent[0], spent[1], spent[2]


def main() -> None:
    """One line per size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="25,78,125", help="quadrotors in a host, comma-separated")
    parser.add_argument("--ticks", type=int, default=400, help="control ticks measured")
    args = parser.parse_args()
    print("    n  one at a time µs/vehicle-tick  together  one batch  one at a time / together")
    for n in (int(s) for s in args.sizes.split(",")):
        alone, together, batch = measure(n, args.ticks)
        print(f"{n:5d}  {alone:29.1f}  {together:8.2f}  {batch:9.2f}  {alone / together:5.1f}x", flush=True)


if __name__ == "__main__":
    main()
