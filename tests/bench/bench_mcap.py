"""Benchmark: the size and write cost of run.mcap (prints numbers).

    .venv/bin/python -m tests.bench.bench_mcap [--vehicles 50] [--minutes 10] [--period 5]

Feeds :class:`gcs.record.follow.RunFollower` what a coordinator of ``--vehicles`` (half
quadrotors, half robots, moving on random walks) gives it over ``--minutes`` of mission
time: a record step every 0.1 s, a round every ``--period`` s over a ring graph, a setpoint
change a round. Prints the file's size, bytes per vehicle per minute and the CPU spent per
simulated second. docs/runs.md states the budget these numbers are held to.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from gcs.coordinator.common import Agent
from gcs.coordinator.recorder import ROW_FIELDS
from gcs.record.follow import RunFollower
from gcs.record.writer import RunMcap
from mission.dialect.consensus import Status
from mission.maths.graphs import Graph
from mission.maths.ideal import RECORD_STEP_S
from mission.vocabulary import Kind

WIDTH = sum(w for _, w in ROW_FIELDS)


def fake_coordinator(n: int) -> SimpleNamespace:
    """What the follower reads of a coordinator, for ``n`` agents on a ring."""
    agents = {i + 1: Agent(i + 1, Kind.QUAD if i % 2 else Kind.ROVER, i) for i in range(n)}
    ring = np.roll(np.eye(n), 1, axis=1)
    graph = Graph(tuple(agents), ring)
    return SimpleNamespace(
        vehicles=agents, recorder=SimpleNamespace(on_row=None), view=SimpleNamespace(xy=lambda i: None),
        protocol=SimpleNamespace(samples=[]), graphs=SimpleNamespace(graph=graph, among=lambda g, present: g),
        mission=SimpleNamespace(topology=SimpleNamespace(graphs=(graph,))), log=SimpleNamespace(states=[]),
        clock=SimpleNamespace(t_end=None))


def measure(n: int, minutes: float, period_s: float) -> dict[str, float]:
    """Write the run into a temporary file: its size and the CPU it took."""
    rng = np.random.default_rng(0)
    coordinator = fake_coordinator(n)
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "run.mcap"
        mcap = RunMcap(path)
        clock = {"now": 0.0}
        RunFollower(mcap, coordinator, lambda: clock["now"])  # (it hooks itself on the recorder)
        per = np.zeros((n, WIDTH))
        steps = int(minutes * 60 / RECORD_STEP_S)
        cpu = time.process_time()
        for k in range(steps):
            tau = k * RECORD_STEP_S
            clock["now"] = tau + 2.0
            per += rng.normal(0.0, 0.01, per.shape)
            if k % int(period_s / RECORD_STEP_S) == 0:
                round_k = len(coordinator.protocol.samples)
                coordinator.protocol.samples.append({
                    "k": round_k, "t_s": tau, "period_s": period_s, "graph": 0, "common": [],
                    "agents": list(coordinator.vehicles),
                    "positions": {str(i): per[i - 1, :2].tolist() for i in coordinator.vehicles}})
                for agent in coordinator.vehicles.values():
                    agent.status = Status(1, 2, round_k, *per[agent.index, :2], 0, round_k)
            coordinator.recorder.on_row(tau, per)
        mcap.close()
        cpu = time.process_time() - cpu
        size = path.stat().st_size
    return {"bytes": size, "per_vehicle_minute": size / n / minutes, "cpu_ms_per_sim_s": 1e3 * cpu / (minutes * 60)}


def main() -> None:
    """Print one line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", type=int, default=50)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--period", type=float, default=5.0, help="seconds between rounds")
    args = parser.parse_args()
    r = measure(args.vehicles, args.minutes, args.period)
    print(f"{args.vehicles} vehicles, {args.minutes:g} min: run.mcap {r['bytes'] / 1e6:.1f} MB, "
          f"{r['per_vehicle_minute'] / 1e3:.1f} kB per vehicle-minute, "
          f"{r['cpu_ms_per_sim_s']:.1f} ms CPU per simulated second")


if __name__ == "__main__":
    main()
