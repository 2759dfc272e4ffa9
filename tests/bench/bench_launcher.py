"""Benchmark: how long a fleet takes to start and to stop (prints numbers).

    .venv/bin/python tests/bench/bench_launcher.py [--fake] [--sizes 1,10,50] [--speedup 1]

Starts fleets of half quadrotors, half robots with :class:`gcs.launcher.Fleet` (real
``concord sitl`` processes, or with ``--fake`` the stand-in of tests/fake_vehicle.py that
only prints its ready line) and prints, for each size, the wall time from the first fork
to the last ready line, the median and slowest single vehicle's spawn-to-ready time, and
the time :meth:`Fleet.stop` takes. Each vehicle's first start after an edit also compiles
its ``.pyc`` files: the first size is run once unmeasured to warm them.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

from gcs.launcher import Fleet, FleetSpec

FAKE = [sys.executable, str(Path(__file__).resolve().parents[1] / "fake_vehicle.py")]


def run(n: int, command: list[str] | None, speedup: float) -> tuple[float, float, float, float]:
    """Start and stop ``n`` vehicles; (start_s, median_ready_s, worst_ready_s, stop_s)."""
    fleet = Fleet(FleetSpec.from_counts(n // 2 + n % 2, n // 2, speedup=speedup), command=command)
    fleet.start()
    ready = [v.ready_at - v.started_at for v in fleet.vehicles]
    t0 = time.monotonic()
    fleet.stop()
    return fleet.start_s, statistics.median(ready), max(ready), time.monotonic() - t0


def main() -> None:
    """Parse the options and print one line per fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fake", action="store_true", help="use the fake vehicle")
    parser.add_argument("--sizes", default="1,10,50", help="comma-separated fleet sizes")
    parser.add_argument("--speedup", type=float, default=1.0)
    args = parser.parse_args()
    command = FAKE if args.fake else None
    sizes = [int(s) for s in args.sizes.split(",")]
    run(1, command, args.speedup)  # warm the .pyc files
    print(f"{'fake' if args.fake else 'real'} vehicles at {args.speedup:g}x")
    print("    n   start s   median ready s   slowest ready s   stop s")
    for n in sizes:
        start_s, median_s, worst_s, stop_s = run(n, command, args.speedup)
        print(f"{n:5d} {start_s:9.2f} {median_s:16.2f} {worst_s:17.2f} {stop_s:8.2f}", flush=True)


if __name__ == "__main__":
    main()
