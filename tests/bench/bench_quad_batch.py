"""Benchmark: what a vehicle host's quadrotors cost one at a time, as a host runs them now,
against one batch of n (prints numbers).

    .venv/bin/python -m tests.bench.bench_quad_batch [--sizes 25,78,125] [--ticks 400]

The part of a quadrotor's control tick that is the same numba kernels for one vehicle and
for n (sensors, flight controller, plant: :class:`sitl.quadrotor_sensors.Sensors`,
:class:`sitl.flight.FlightController`, :class:`sitl.quadrotor.Quadrotors`) is stepped for
n hovering vehicles as n rigs of one, each with its own arrays, and as one rig of n. CPU
µs per vehicle and tick of each, and their ratio: how much of issue 32's real-time factor a
host that batches its quadrotors' kernels would win (a quad's whole tick in a fleet of 1000
is about 50 µs, half of it these kernels: docs/operator.md). One at a time the cost
per vehicle grows with n: the rigs' arrays and objects stop fitting the caches.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mission.vocabulary import Controller
from sitl.flight import FLY, FlightController, Setpoint
from sitl.quadrotor import Quadrotors
from sitl.quadrotor_sensors import LAB_NOISE, Sensors

DT_S = 0.005  #: the control tick
SUBSTEPS = 5  #: physics steps of 1 ms a tick
WARM_TICKS = 50


class Rig:
    """n quadrotors' sensors, controller and plant, hovering at 0.5 m."""

    def __init__(self, n: int) -> None:
        self.plant, self.sensors = Quadrotors(n), Sensors(n, LAB_NOISE, seed=1)
        self.flight = FlightController(n, Controller.LQR)
        self.setpoint = Setpoint(np.zeros((n, 3)) + (0.0, 0.0, 0.5), 0.0, FLY)

    def tick(self, t_s: float) -> None:
        meas = self.sensors.measure(t_s, self.plant)
        self.plant.step(t_s, self.flight.update(t_s, meas, self.setpoint), substeps=SUBSTEPS)


def measure(n: int, ticks: int) -> tuple[float, float]:
    """CPU µs per vehicle and tick: n rigs of one, one rig of n."""
    singles, batch = [Rig(1) for _ in range(n)], Rig(n)
    for k in range(WARM_TICKS):
        for rig in singles:
            rig.tick(k * DT_S)
        batch.tick(k * DT_S)
    t0 = time.process_time()
    for k in range(WARM_TICKS, WARM_TICKS + ticks):
        for rig in singles:
            rig.tick(k * DT_S)
    t1 = time.process_time()
    for k in range(WARM_TICKS, WARM_TICKS + ticks):
        batch.tick(k * DT_S)
    t2 = time.process_time()
    return 1e6 * (t1 - t0) / (ticks * n), 1e6 * (t2 - t1) / (ticks * n)


def main() -> None:
    """One line per size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="25,78,125", help="quadrotors in a host, comma-separated")
    parser.add_argument("--ticks", type=int, default=400, help="control ticks measured")
    args = parser.parse_args()
    print("    n  one at a time µs/vehicle-tick  batched  ratio")
    for n in (int(s) for s in args.sizes.split(",")):
        alone, batched = measure(n, args.ticks)
        print(f"{n:5d}  {alone:29.1f}  {batched:7.2f}  {alone / batched:5.1f}x", flush=True)


if __name__ == "__main__":
    main()
