"""Benchmark: what one vehicle step costs in CPU, split into the autopilot (plant, sensors,
controllers, modes) and the MAVLink face (telemetry built, packed and sent) — the cost
that bounds a fleet's real-time factor whatever the processes (prints numbers).

    .venv/bin/python -m tests.bench.bench_step [--seconds 10] [--mav-0-rate B] [--parallel K]

Each kind steps on the ground, disarmed, with the face's default streams on two links
(as the vehicles of tests/bench/bench_hosts.py do), over ``--seconds`` simulated seconds;
``--mav-0-rate`` gives both links a data-rate budget (B/s; a fleet of 1000's share is 200).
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


def measure(kind: Kind, seconds: float, mav_0_rate: float = 0.0) -> dict[str, float]:
    """µs per step of the autopilot and of the face, and CPU ms per simulated second."""
    autopilot = Autopilot(kind)
    for name in ("MAV_0_RATE", "MAV_1_RATE"):  # (as a fleet's launcher sets both)
        autopilot.params.set(name, mav_0_rate)
    install(autopilot, 1)
    face = Face(autopilot, 1, [MemoryLink("GCS", lambda data: None), MemoryLink("API", lambda data: None)],
                names=["GCS", "API"])
    face.warm_up()
    steps = int(seconds / autopilot.dt_s)
    spent = {"autopilot": 0.0, "face": 0.0}
    clock = time.process_time
    for k in range(steps):
        t = k * autopilot.dt_s
        t0 = clock()
        autopilot.tick(t, None)
        t1 = clock()
        face.tick(t)
        spent["autopilot"] += t1 - t0
        spent["face"] += clock() - t1
    total = spent["autopilot"] + spent["face"]
    return {"dt_ms": autopilot.dt_s * 1e3, "autopilot_us": 1e6 * spent["autopilot"] / steps,
            "face_us": 1e6 * spent["face"] / steps, "ms_per_sim_s": 1e3 * total / seconds}


def _measure_all(seconds: float, mav_0_rate: float) -> list[dict[str, float]]:
    return [measure(kind, seconds, mav_0_rate) for kind in Kind]


def main() -> None:
    """Print one line per kind (and, with ``--parallel K``, per kind the mean of K copies run at once)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per kind")
    parser.add_argument("--mav-0-rate", type=float, default=0.0,
                        help="both links' MAV_0_RATE and MAV_1_RATE, B/s (0: none)")
    parser.add_argument("--parallel", type=int, default=1, metavar="K",
                        help="also run K copies at once, one process each (the cores' contention: what a step "
                        "costs when every core is busy, as in a fleet)")
    args = parser.parse_args()
    print("kind   step ms  autopilot µs/step  face µs/step  CPU ms per simulated s")
    rows = [("alone", _measure_all(args.seconds, args.mav_0_rate))]
    if args.parallel > 1:
        with ProcessPoolExecutor(args.parallel, mp_context=multiprocessing.get_context("fork")) as pool:
            copies = list(pool.map(_measure_all, [args.seconds] * args.parallel, [args.mav_0_rate] * args.parallel))
        means = [{key: statistics.mean(c[k][key] for c in copies) for key in copies[0][k]} for k in range(len(Kind))]
        rows.append((f"{args.parallel} at once", means))
    for label, results in rows:
        for kind, r in zip(Kind, results):
            print(f"{kind:5}  {r['dt_ms']:7.0f}  {r['autopilot_us']:17.0f}  {r['face_us']:12.0f}  "
                  f"{r['ms_per_sim_s']:22.1f}  ({label})")


if __name__ == "__main__":
    main()
