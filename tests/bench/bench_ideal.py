"""Benchmark: simulated seconds per wall second of ideal-agent runs (prints numbers).

    .venv/bin/python tests/bench/bench_ideal.py

Runs every example mission on ideal agents, and a 100-agent first-order run of 1000
samples over random directed graphs with spanning trees. The machine is noisy: compare
the ratios within one run rather than across runs.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np

from mission import protocols
from mission.files.missionfile import AgentSpec, Mission, TopologySpec, load_mission
from mission.maths.graphs import Graph
from mission.maths.ideal import simulate_ideal

EXAMPLES = Path(__file__).resolve().parents[2] / "mission" / "examples"


def random_tree_graph(ids: tuple[int, ...], rng: np.random.Generator, extra: int) -> Graph:
    """A random directed graph over ``ids`` with a spanning tree and ``extra`` more edges."""
    n = len(ids)
    order = rng.permutation(n)
    a = np.zeros((n, n))
    for pos in range(1, n):
        a[order[pos], order[rng.integers(pos)]] = 1.0
    for _ in range(extra):
        i, j = rng.integers(n, size=2)
        if i != j:
            a[i, j] = 1.0
    return Graph(ids, a)


def hundred_agents(samples: int = 1000) -> Mission:
    """100 robots, first order, h = 0.5 s, m_k ∈ {2, 3, 4}, 10 random graphs drawn at random."""
    rng = np.random.default_rng(0)
    ids = tuple(range(1, 101))
    agents = tuple(AgentSpec(i, "rover", *rng.uniform(-10, 10, 2)) for i in ids)
    graphs = tuple(random_tree_graph(ids, rng, extra=100) for _ in range(10))
    mission = Mission(
        name="bench-100-first-order",
        protocol=protocols.load("sampled-first-order")(h_s=0.5, multiples=(2, 3, 4), beta=None),
        duration_s=1.0,
        seed=0,
        tolerance_m=0.05,
        agents=agents,
        topology=TopologySpec("random", 1, graphs),
    )
    # The mean period is 1.5 s: stop after exactly `samples` sampling instants.
    run = simulate_ideal(dataclasses.replace(mission, duration_s=samples * 4 * 0.5))
    last = run.samples[samples - 1]
    return dataclasses.replace(mission, duration_s=last["t_s"] + last["m"] * 0.5)


def measure(mission: Mission, repeats: int = 3) -> tuple[float, float, int]:
    """Best wall time of ``repeats`` runs, the simulated time, and the samples taken."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        run = simulate_ideal(mission)
        best = min(best, time.perf_counter() - start)
    return best, float(run.times[-1]), len(run.samples)


def main() -> None:
    print(f"{'scenario':34} {'simulated s':>12} {'wall s':>9} {'× real time':>12}")
    for path in sorted(EXAMPLES.glob("*.toml")):
        wall, simulated, _ = measure(load_mission(path))
        print(f"{path.stem:34} {simulated:12.1f} {wall:9.4f} {simulated / wall:12.0f}")
    big = hundred_agents()
    wall, simulated, samples = measure(big, repeats=1)
    print(f"{'100 agents, first order':34} {simulated:12.1f} {wall:9.4f} {simulated / wall:12.0f}")
    print(f"  ({samples} samples, {samples / wall:.0f} samples per wall second)")


if __name__ == "__main__":
    main()
