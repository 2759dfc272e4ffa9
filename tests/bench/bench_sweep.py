"""Benchmark: concord sweep's runs per second on Dask against a plain loop (prints numbers).

    .venv/bin/python tests/bench/bench_sweep.py

1. The Ch. 4 σ×h example sweep (ideal model) as a plain loop in this process, as two
   plain loops in two processes at once (no Dask: what the machine gives in parallel),
   and on the embedded LocalCluster with 1 and 2 workers (workers warmed up, cluster
   start-up timed apart); the target is 2 workers ≥ 1.7× one.
2. Dask's cost per task: empty tasks through the cluster, against the runs a task of
   the sweep held; and the Ch. 3 β example (5 ms runs) with and without batching.
3. One vehicles-in-the-loop run (``simulate_vehicles``) of Ch. 3 and of Ch. 4, and the
   workers a 10 000-run vehicles sweep needs to finish within an hour.

No cache is involved: the runs go straight to :func:`concord.sweep.cluster.run_all`. The
machine may be shared: compare the ratios within one run rather than across runs.
"""

from __future__ import annotations

import importlib
import math
import resource
import time
from pathlib import Path

from concord.sweep import cluster
from concord.sweep.cache import run_key
from concord.sweep.cluster import Timing, dask_client, run_all
from concord.sweep.compute import run_mission
from mission.files.missionfile import examples_dir, load_mission
from mission.files.sweepfile import load_sweep

SWEEPS = examples_dir() / "sweeps"
HOUR_S = 3600.0


def warm() -> None:
    """Import what a run needs, in a worker, before the clock starts."""
    for name in ("concord.sweep.compute", "mission.maths.conditions", "mission.maths.ideal"):
        importlib.import_module(name)


def nothing() -> None:
    """An empty task."""


def todo(path: Path) -> list:
    runs = load_sweep(path).runs()
    return [(run_key(r.mission, "ideal"), r.mission) for r in runs if r.mission is not None]


def plain_loop(items: list) -> float:
    """Runs per second, one after the other in this process."""
    start = time.perf_counter()
    for _, mission in items:
        run_mission(mission, "ideal")
    return len(items) / (time.perf_counter() - start)


def _run_all_here(missions: list) -> None:
    for mission in missions:
        run_mission(mission, "ideal")


def bare_processes(items: list, processes: int) -> float:
    """Runs per second of ``processes`` plain loops at once, each in its own process, no Dask:
    what this machine gives in parallel right now, the ceiling for as many workers."""
    from concurrent.futures import ProcessPoolExecutor

    missions = [m for _, m in items]
    with ProcessPoolExecutor(processes) as pool:
        list(pool.map(warm_and_wait, range(processes)))
        start = time.perf_counter()
        list(pool.map(_run_all_here, [missions[n::processes] for n in range(processes)]))
        return len(items) / (time.perf_counter() - start)


def warm_and_wait(_: int) -> None:
    """Warm a pool's process (and keep it busy long enough that every process gets one)."""
    warm()
    time.sleep(0.2)


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def on_dask(items: list, workers: int) -> tuple[float, float, Timing, float, float]:
    """Runs per second on ``workers`` warmed-up workers, the cluster's start-up, the timing,
    each empty task's wall time per worker, in seconds, and the share of a core this process
    (the client and the embedded scheduler) used meanwhile."""
    start = time.perf_counter()
    with dask_client(workers=workers) as client:
        started = time.perf_counter() - start
        client.run(warm)
        t0, cpu0 = time.perf_counter(), _cpu_s()
        timing = run_all(client, items, "ideal", lambda key, outcome: None)
        wall = time.perf_counter() - t0
        rate, client_share = len(items) / wall, (_cpu_s() - cpu0) / wall
        n = 400
        t0 = time.perf_counter()
        futures = [client.submit(nothing, pure=False) for _ in range(n)]
        client.gather(futures)
        empty = (time.perf_counter() - t0) * workers / n
    return rate, started, timing, empty, client_share


def vehicles_cost(name: str) -> float:
    """Wall seconds of one vehicles-in-the-loop run of the example ``name``."""
    mission = load_mission(examples_dir() / f"{name}.toml")
    start = time.perf_counter()
    run_mission(mission, "vehicles")
    return time.perf_counter() - start


def main(rounds: int = 2) -> None:
    ch4 = todo(SWEEPS / "ch4-sigma-h.toml")
    print(f"1. Ch. 4 sigma x h sweep, ideal model: {len(ch4)} runs; the best of {rounds} rounds, "
          "the configurations taking turns")
    loop, bare, rates, timings, empties, starts, clients = 0.0, 0.0, {1: 0.0, 2: 0.0}, {}, {}, {}, {}
    for _ in range(rounds):
        loop = max(loop, plain_loop(ch4))
        bare = max(bare, bare_processes(ch4, 2))
        for workers in (1, 2):
            rate, starts[workers], timing, empty, client = on_dask(ch4, workers)
            if rate > rates[workers]:
                rates[workers], timings[workers], empties[workers], clients[workers] = rate, timing, empty, client
    print(f"   plain loop, one process   {loop:7.2f} runs/s   ({1000 / loop:.0f} ms a run)")
    print(f"   2 plain loops at once     {bare:7.2f} runs/s   ({bare / loop:.2f}x: two processes, no Dask, "
          "what the machine gives in parallel now)")
    for workers in (1, 2):
        t = timings[workers]
        busy = t.seconds / (len(ch4) / rates[workers]) / workers
        print(f"   Dask, {workers} worker{'s' if workers > 1 else ' '}          {rates[workers]:7.2f} runs/s   "
              f"({rates[workers] / loop:.2f}x the loop; a run took {1000 * t.seconds / t.runs:.0f} ms on a worker, "
              f"workers busy {100 * busy:.1f} % of the time; {t.tasks} tasks of up to {t.largest_batch} runs; "
              f"client and scheduler {100 * clients[workers]:.0f} % of a core; cluster start {starts[workers]:.1f} s)")
    speedup = rates[2] / rates[1]
    print(f"   2 workers / 1 worker      {speedup:7.2f}x   (target >= 1.7: {'met' if speedup >= 1.7 else 'NOT met'}; "
          f"2 workers reach {100 * rates[2] / bare:.0f} % of 2 plain loops at once)")
    empty = empties[2]

    t = timings[2]
    per_task = t.seconds / t.tasks
    print("\n2. Dask's cost per task")
    print(f"   the Ch. 4 sweep's tasks ran {t.runs / t.tasks:.1f} runs, {1000 * per_task:.0f} ms each: an empty "
          f"task's {1000 * empty:.1f} ms is {100 * empty / per_task:.1f} % of that (target < 5 %)")
    ch3 = todo(SWEEPS / "ch3-beta-scale.toml")
    loop3 = plain_loop(ch3)
    batched, _, t3, empty3, _ = on_dask(ch3, 2)
    target = cluster.TARGET_TASK_S
    cluster.TARGET_TASK_S = 0.0  # every task one run
    try:
        single, _, _, _, _ = on_dask(ch3, 2)
    finally:
        cluster.TARGET_TASK_S = target
    run_s = t3.seconds / t3.runs
    print(f"   Ch. 3 beta sweep ({len(ch3)} runs of {1000 * run_s:.1f} ms): plain loop {loop3:.0f} runs/s; "
          f"2 workers batched {batched:.0f} runs/s ({t3.tasks} tasks), one run a task {single:.0f} runs/s")
    print(f"   one run a task, an empty task's {1000 * empty3:.1f} ms would be "
          f"{100 * empty3 / run_s:.0f} % of a run: hence the batches")

    print("\n3. Vehicles in the loop: 10 000 runs within an hour")
    t = timings[2]
    busy = t.seconds / (len(ch4) / rates[2]) / 2
    scaling = speedup / 2
    for name in ("ch3-first-order", "ch4-event-triggered"):
        cost = vehicles_cost(name)
        hours = 10_000 * cost / HOUR_S
        print(f"   {name:22} one run {cost:5.2f} s, 10 000 runs {hours:4.1f} h of work: under an hour on "
              f"{math.ceil(hours / busy)} workers with a core each (busy {100 * busy:.1f} %, as measured in 1.), "
              f"on {math.ceil(hours / scaling)} at this machine's 1-to-2-worker scaling now ({100 * scaling:.0f} %)")


if __name__ == "__main__":
    main()
