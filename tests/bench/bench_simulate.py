"""Benchmark: the two in-process fleets, simulated seconds per wall second (prints numbers).

    .venv/bin/python -m tests.bench.bench_simulate [--sizes 4,20,50] [--seconds S]

On the same missions (:func:`tests.bench.bench_batched.mixed_mission`: half Qbots, half
Qball-X4s, Chapter 6's protocol), side by side in one run:

- *one process*: :mod:`concord.simulate`, the vehicle processes' and the ground
  station's own code in an in-memory world (what ``concord mission simulate`` runs);
- *batched*: :mod:`sitl.batched`, every vehicle's dynamics and controller as one batch of
  numpy kernels with the protocol written for it (``concord mission simulate --batched``).

Compare ratios within one run: the machine is noisy.
"""

from __future__ import annotations

import argparse
import time

from concord.simulate import FleetInOneProcess
from sitl.batched import simulate_fleet
from tests.bench.bench_batched import mixed_mission


def one_process(mission) -> tuple[float, float]:
    """(simulated s, wall s) of the mission in one process, to its end or its duration."""
    start = time.perf_counter()
    fleet = FleetInOneProcess(mission, override=True).run()
    return fleet.now_s, time.perf_counter() - start


def batched(mission) -> tuple[float, float]:
    """(simulated s, wall s) of the batched fleet over the mission's duration and its take-off."""
    start = time.perf_counter()
    run = simulate_fleet(mission)
    return mission.duration_s + run.summary()["takeoff_s"], time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="4,20,50", help="fleet sizes, comma-separated")
    parser.add_argument("--seconds", type=float, default=20.0, help="the missions' duration_s")
    args = parser.parse_args()
    print(f"{'vehicles':>8}  {'one process':>24}  {'batched':>24}  batched / one process")
    for n in (int(v) for v in args.sizes.split(",")):
        mission = mixed_mission(n, args.seconds)
        rates = []
        cells = []
        for runner in (one_process, batched):
            simulated, wall = runner(mission)
            rates.append(simulated / wall)
            cells.append(f"{simulated:6.1f} s in {wall:6.1f} s {simulated / wall:6.2f}x")
        print(f"{n:8d}  {cells[0]:>24}  {cells[1]:>24}  {rates[1] / rates[0]:6.2f}")


if __name__ == "__main__":
    main()
