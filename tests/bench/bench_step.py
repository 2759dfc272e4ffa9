"""Benchmark: what one vehicle step costs in CPU, split into the autopilot (plant, sensors,
controllers, modes) and the MAVLink face (telemetry built, packed and sent) — the cost
that bounds a fleet's real-time factor whatever the processes (prints numbers).

    .venv/bin/python -m tests.bench.bench_step [--seconds 10] [--mav-0-rate B] [--parallel K] [--vehicles N]

Each kind steps on the ground, disarmed, with the face's default streams on two links
(as the vehicles of tests/bench/bench_hosts.py do), over ``--seconds`` simulated seconds;
``--mav-0-rate`` gives both links a data-rate budget (B/s; a fleet of 1000's share is 200);
``--vehicles N`` steps N of each kind in one process, a grant of 20 ms each in turn, as a
host of a fleet does (a host of 1000's fleet has about 60).
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import time
from concurrent.futures import ProcessPoolExecutor

from mission.vocabulary import Kind
from sitl.autopilot import Autopilot
from sitl.consensus import install
from sitl.face import Face
from sitl.link import MemoryLink

GRANT_S = 0.02  #: simulated seconds each of ``--vehicles`` runs in turn (a lockstep grant's length)


def measure(kind: Kind, seconds: float, mav_0_rate: float = 0.0, vehicles: int = 1) -> dict[str, float]:
    """µs per step of the autopilot and of the face, and CPU ms per simulated second of
    one vehicle; of ``vehicles`` of them stepped in turn, :data:`GRANT_S` each, as a host's
    lockstep runs its grants (their objects then no longer all fit the CPU's caches)."""
    rigs = []
    for _ in range(vehicles):
        autopilot = Autopilot(kind)
        for name in ("MAV_0_RATE", "MAV_1_RATE"):  # (as a fleet's launcher sets both)
            autopilot.params.set(name, mav_0_rate)
        install(autopilot, 1)
        face = Face(autopilot, 1, [MemoryLink("GCS", lambda data: None), MemoryLink("API", lambda data: None)],
                    names=["GCS", "API"])
        face.warm_up()
        rigs.append((autopilot, face))
    dt_s = rigs[0][0].dt_s
    steps, per_grant = int(seconds / dt_s), max(1, round(GRANT_S / dt_s))
    autopilot_s = face_s = 0.0
    clock = time.perf_counter  # (per tick: process_time is a system call, a quarter of what it would measure)
    cpu = time.process_time()
    for start in range(0, steps, per_grant):
        for autopilot, face in rigs:
            for k in range(start, min(steps, start + per_grant)):
                t = k * dt_s
                t0 = clock()
                autopilot.tick(t, None)
                t1 = clock()
                face.tick(t)
                autopilot_s += t1 - t0
                face_s += clock() - t1
    total, ticks = time.process_time() - cpu, steps * vehicles  # the CPU time, shared as the wall times were
    share = autopilot_s / max(1e-12, autopilot_s + face_s)
    return {"dt_ms": dt_s * 1e3, "autopilot_us": 1e6 * total * share / ticks,
            "face_us": 1e6 * total * (1.0 - share) / ticks, "ms_per_sim_s": 1e3 * total / seconds / vehicles}


def _measure_all(seconds: float, mav_0_rate: float, vehicles: int = 1) -> list[dict[str, float]]:
    return [measure(kind, seconds, mav_0_rate, vehicles) for kind in Kind]


def main() -> None:
    """Print one line per kind (and, with ``--parallel K``, per kind the mean of K copies run at once)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per kind")
    parser.add_argument("--mav-0-rate", type=float, default=0.0,
                        help="both links' MAV_0_RATE and MAV_1_RATE, B/s (0: none)")
    parser.add_argument("--parallel", type=int, default=1, metavar="K",
                        help="also run K copies at once, one process each (the cores' contention: what a step "
                        "costs when every core is busy, as in a fleet)")
    parser.add_argument("--vehicles", type=int, default=1, metavar="N",
                        help="N of each kind in one process, stepped in turn as a host's (figures per vehicle)")
    args = parser.parse_args()
    print("kind   step ms  autopilot µs/step  face µs/step  CPU ms per simulated s")
    alone = "alone" if args.vehicles == 1 else f"{args.vehicles} in one process"
    rows = [(alone, _measure_all(args.seconds, args.mav_0_rate, args.vehicles))]
    if args.parallel > 1:
        with ProcessPoolExecutor(args.parallel, mp_context=multiprocessing.get_context("fork")) as pool:
            copies = list(pool.map(_measure_all, [args.seconds] * args.parallel, [args.mav_0_rate] * args.parallel,
                                   [args.vehicles] * args.parallel))
        means = [{key: statistics.mean(c[k][key] for c in copies) for key in copies[0][k]} for k in range(len(Kind))]
        rows.append((f"{args.parallel} at once", means))
    for label, results in rows:
        for kind, r in zip(Kind, results):
            print(f"{kind:5}  {r['dt_ms']:7.0f}  {r['autopilot_us']:17.0f}  {r['face_us']:12.0f}  "
                  f"{r['ms_per_sim_s']:22.1f}  ({label})")


if __name__ == "__main__":
    main()
