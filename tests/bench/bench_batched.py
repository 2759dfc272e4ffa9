"""Benchmark: simulated seconds per wall second of sitl.batched (prints numbers).

    .venv/bin/python -m tests.bench.bench_batched [--big N]

Mixed fleets (half robots, half quadrotors) on the Chapter 6 protocol with random
directed graphs that have spanning trees, spread over a square sized so the robots
start apart; the quadrotors' take-off is timed separately from the mission. Compare
ratios within one run: the machine is noisy.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mission import protocols
from mission.files.missionfile import AgentSpec, Mission, TopologySpec
from sitl.batched import simulate_fleet
from tests.bench.bench_ideal import random_tree_graph


def mixed_mission(n: int, duration_s: float) -> Mission:
    """n vehicles, half Qbots and half Qball-X4s, heterogeneous-ismc, dwell 5 s."""
    rng = np.random.default_rng(1)
    side = max(3.0, 0.6 * np.sqrt(n))
    ids = tuple(range(1, n + 1))
    grid = rng.permutation(int(np.ceil(np.sqrt(n))) ** 2)[:n]
    cols = int(np.ceil(np.sqrt(n)))
    xy = (np.stack([grid % cols, grid // cols], axis=1) + 0.5) * (side / cols) - side / 2
    agents = tuple(AgentSpec(i, "rover" if i % 2 else "quad", float(x), float(y)) for i, (x, y) in zip(ids, xy))
    graphs = tuple(random_tree_graph(ids, rng, extra=n) for _ in range(4))
    return Mission(
        name=f"bench-{n}-mixed",
        protocol=protocols.load("heterogeneous-ismc")(period_s=5.0, rotate_speed_mps=0.4),
        duration_s=duration_s,
        seed=0,
        tolerance_m=0.05,
        agents=agents,
        topology=TopologySpec("random", 1, graphs),
    )


def measure(n: int, duration_s: float) -> None:
    start = time.perf_counter()
    run = simulate_fleet(mixed_mission(n, duration_s))
    wall = time.perf_counter() - start
    takeoff = run.summary()["takeoff_s"]
    simulated = duration_s + takeoff
    print(f"{n:6d} vehicles  {simulated:7.1f} simulated s (incl. {takeoff:.1f} s take-off)  "
          f"{wall:8.2f} wall s  {simulated / wall:8.2f}× real time")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--big", type=int, default=1000, help="vehicles in the large fleet")
    args = parser.parse_args()
    measure(2, 20.0)
    measure(50, 20.0)
    measure(args.big, 5.0)


if __name__ == "__main__":
    main()
