"""Benchmark: a host's control tick of N disarmed vehicles of one kind, split into its parts
(each autopilot's tick up to the step, the steps — the quadrotors' taken together as
:func:`sitl.vehicle_quad.step_each` takes them in a host —, the rest of each autopilot's
tick, each face's tick), with their faces on memory links, as
:func:`sitl.process.step_together` runs them (prints numbers).

    .venv/bin/python -m tests.bench.bench_tick [--kind quad|rover] [--vehicles 171] [--ticks 2000] [--mav-rate B]
    .venv/bin/python -m tests.bench.bench_tick --callgrind [--kind ...] [--vehicles ...] [--ticks 40] [--mav-rate B]

``--mav-rate`` is both links' data-rate budget, B/s, what the launcher gives each vehicle of a
fleet (:func:`gcs.launcher.plan.telemetry_budget`: 200 at 1000, 1000 at 200; 0, every stream at
its full rate, up to 50). A vehicle's tick is a quadrotor's 5 ms and a robot's 20 ms: compare
a kind with itself, and give robots enough ticks to cover their slowest streams (200).

CPU time here moves by up to 1.7× from one run to the next on a shared machine; with
``--callgrind`` the ticks run under valgrind's callgrind, instrumented only while they run
(a client request from a helper compiled with ``cc`` against valgrind's headers), and the
figure is instructions per vehicle-tick, which does not move with the machine. To compare
another tree (a worktree of an older commit): ``PYTHONPATH=TREE .venv/bin/python
tests/bench/bench_tick.py --callgrind ...`` (run as a file, the tree on PYTHONPATH is the one
imported).
"""

from __future__ import annotations

import argparse
import ctypes
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HELPER = """#include <valgrind/callgrind.h>
void start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void stop(void) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS; }
"""
PARTS = ("start", "step", "end", "face")


def host(kind: str, vehicles: int, mav_rate: float = 0.0) -> tuple[list, list]:
    """``vehicles`` autopilots of ``kind`` with consensus installed and faces on two memory
    links, each link's data rate ``mav_rate`` (0: full)."""
    from sitl.autopilot import Autopilot
    from sitl.consensus import install
    from sitl.face import Face
    from sitl.link import MemoryLink

    autopilots, faces = [], []
    for i in range(vehicles):
        ap = Autopilot(kind)
        install(ap, i + 1)
        for name in ("MAV_0_RATE", "MAV_1_RATE"):
            ap.params.set(name, mav_rate)
        face = Face(ap, i + 1, [MemoryLink("GCS", lambda d: None), MemoryLink("API", lambda d: None)],
                    names=["GCS", "API"])
        face.warm_up()
        autopilots.append(ap)
        faces.append(face)
    return autopilots, faces


def ticker(autopilots: list, faces: list):
    """A function of one tick at t, adding each part's CPU seconds to ``spent``."""
    from sitl.vehicle_quad import QuadVehicle, step_each

    clock = time.process_time
    backends = [ap.vehicle for ap in autopilots]
    together = isinstance(backends[0], QuadVehicle)

    def tick(t: float, spent: list[float]) -> None:
        a = clock()
        for ap in autopilots:
            ap.tick_start(t, None)
        b = clock()
        if together:
            step_each(t, backends)
        else:
            for v in backends:
                v.step(t)
        c = clock()
        for ap in autopilots:
            ap.tick_end(t)
        d = clock()
        for face in faces:
            face.tick(t)
        e = clock()
        for k, (x, y) in enumerate(((a, b), (b, c), (c, d), (d, e))):
            spent[k] += y - x

    return tick


def run(kind: str, vehicles: int, ticks: int, mav_rate: float = 0.0, helper: str | None = None) -> list[float]:
    """CPU µs per vehicle-tick of each part over ``ticks`` ticks after 300 to warm up
    (under callgrind: instrumented only over those, through ``helper``)."""
    autopilots, faces = host(kind, vehicles, mav_rate)
    tick, dt = ticker(autopilots, faces), autopilots[0].dt_s
    spent = [0.0] * len(PARTS)
    for k in range(300):
        tick(k * dt, spent)
    spent = [0.0] * len(PARTS)
    control = ctypes.CDLL(helper) if helper else None
    if control:
        control.start()
    for k in range(300, 300 + ticks):
        tick(k * dt, spent)
    if control:
        control.stop()
    return [1e6 * s / (ticks * vehicles) for s in spent]


def callgrind(args: argparse.Namespace) -> int:
    """Run the ticks under callgrind; print instructions and cache misses per vehicle-tick."""
    with tempfile.TemporaryDirectory() as tmp:
        helper = Path(tmp, "cgcontrol.so")
        source = Path(tmp, "cgcontrol.c")
        source.write_text(HELPER)
        built = subprocess.run(["cc", "-shared", "-fPIC", "-O2", "-o", str(helper), str(source)],
                               capture_output=True, text=True)
        if built.returncode != 0:
            print(f"cannot build the callgrind helper (cc and valgrind's headers?): {built.stderr.strip()}")
            return 2
        out = Path(tmp, "callgrind.out")
        command = ["valgrind", "--tool=callgrind", "--cache-sim=yes", "--instr-atstart=no",
                   f"--callgrind-out-file={out}", sys.executable, str(Path(__file__).resolve()), "--kind", args.kind,
                   "--vehicles", str(args.vehicles), "--ticks", str(args.ticks), "--mav-rate", str(args.mav_rate),
                   "--helper", str(helper)]
        done = subprocess.run(command, capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": "0"})
        dumps = sorted(Path(tmp).glob("callgrind.out.*"))
        if done.returncode != 0 or not dumps:
            print(f"callgrind failed: {done.stderr.strip()[-400:]}")
            return 2
        events: list[str] = []
        totals: list[int] = []
        for line in dumps[-1].read_text().splitlines():
            if line.startswith("events:"):
                events = line.split()[1:]
            elif line.startswith(("summary:", "totals:")):
                totals = [int(v) for v in line.split()[1:]]
        per = args.ticks * args.vehicles
        counts = dict(zip(events, totals))
        print(f"{args.vehicles} {args.kind}s, MAV rate {args.mav_rate:g}, {args.ticks} ticks under callgrind, "
              "per vehicle-tick: "
              + ", ".join(f"{name} {counts.get(name, 0) / per:.0f}" for name in ("Ir", "I1mr", "D1mr", "D1mw", "DLmr")))
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kind", choices=("quad", "rover"), default="quad")
    parser.add_argument("--vehicles", type=int, default=171, help="vehicles in the host (default 171: a 1000-fleet's)")
    parser.add_argument("--ticks", type=int, default=None, help="ticks measured (default 2000; 40 under callgrind)")
    parser.add_argument("--mav-rate", type=float, default=0.0, help="each link's data-rate budget, B/s (0: full)")
    parser.add_argument("--callgrind", action="store_true", help="count instructions under valgrind's callgrind")
    parser.add_argument("--helper", help=argparse.SUPPRESS)  # (the callgrind run's own)
    args = parser.parse_args(argv)
    if args.vehicles < 1 or (args.ticks is not None and args.ticks < 1) or not args.mav_rate >= 0.0:
        parser.error("--vehicles and --ticks must be at least 1, --mav-rate at least 0")
    if args.callgrind:
        args.ticks = args.ticks or 40
        return callgrind(args)
    parts = run(args.kind, args.vehicles, args.ticks or 2000, args.mav_rate, args.helper)
    if not args.helper:
        print(f"{args.vehicles} {args.kind}s, MAV rate {args.mav_rate:g}, CPU us per vehicle-tick: "
              + " ".join(f"{name} {us:.2f}" for name, us in zip(PARTS, parts)) + f" total {sum(parts):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
