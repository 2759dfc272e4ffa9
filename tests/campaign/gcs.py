"""The ground-station campaign: issue 16's targets for the app at fleet scale, checked.

    python -m tests.campaign gcs [--vehicles 50,100,200] [--runs 3] [--seconds 10] [--real]

Each run is one measurement of ``tests/bench/bench_gcs_app.py`` (its
:func:`~tests.bench.bench_gcs_app.measure`): the whole ground station of ``concord gcs``
in this process, its app at 200×50, a view's key pressed every 0.25 s while the vehicles
send (synthetic senders at 50 frames/s each, or with ``--real`` real ``concord sitl``
processes, half quadrotors). Rows, for every size and run:

- frames lost, by the vehicles' sequence numbers and by the kernel: 0 at every size;
- every key's view drawn (within the benchmark's 5 s);
- key→redraw worst and median, and the ground station's CPU, against :data:`TARGETS`
  (sizes without a target are reported);
- the full collections, reported.

The targets are wall-clock times on whatever machine runs the campaign: on one much
slower than a 2-core VM, or busy with other work, they fail for reasons that are not
the app's. The first row says how fast the machine is just then: the time to draw the
map of 50 vehicles on its own (``tests/bench/bench_canvas.py``; about 4.0 ms on the
2-core VM the targets were met on, 4.5 ms when the same VM was slower and the worst
key→redraw at 50 vehicles reached 125 ms). The benchmark's docstring says what each
number measures.
"""

from __future__ import annotations

import argparse

from gcs.app.canvas import draw_arena
from tests.bench.bench_canvas import BASE, fleet, per_call_ms
from tests.bench.bench_gcs_app import measure
from tests.campaign.results import Results

#: vehicles → (worst key→redraw ms, median key→redraw ms, GCS CPU % of a core) that must
#: hold, None where the issue sets none
TARGETS = {50: (100.0, 50.0, 50.0), 200: (150.0, None, None)}
DRAWN_WITHIN_MS = 5000.0  #: the benchmark gives up on a key after this long


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ground-station campaign's options."""
    parser.add_argument("--vehicles", default="50,100,200", help="fleet sizes, comma-separated (default 50,100,200)")
    parser.add_argument("--runs", type=int, default=3, help="measurements per size (default 3)")
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds of key presses per run (default 10)")
    parser.add_argument("--real", action="store_true", help="real concord sitl processes instead of synthetic senders")
    parser.add_argument("--speedup", type=float, default=1.0, help="the real vehicles' speedup (default 1)")


def run(args: argparse.Namespace) -> Results:
    """Run the ground-station campaign; its results table."""
    sizes = [int(v) for v in args.vehicles.split(",")]
    senders = "real vehicle processes" if args.real else "synthetic vehicles at 50 frames/s"
    results = Results(f"gcs: the app at {args.vehicles} {senders}, {args.runs} run(s) of {args.seconds:g} s each, "
                      "a key every 0.25 s")
    snapshot, _ = fleet(50)
    reference = per_call_ms(lambda: draw_arena(snapshot, 130, 40).to_strips(BASE), 10)
    results.add("this machine now: the map of 50 vehicles drawn alone", f"{reference:.1f} ms")
    for n in sizes:
        worst_ms, median_ms, cpu_pct = TARGETS.get(n, (None, None, None))
        for k in range(1, args.runs + 1):
            m = measure(n, args.seconds, 50.0, args.real, args.speedup)
            print(m.line(), flush=True)
            what = f"{n} vehicles, run {k}:"
            times = [ms for _, ms in m.keys]
            drawn = sum(ms < DRAWN_WITHIN_MS for ms in times)
            results.add(f"{what} frames lost (sequence, kernel)", f"{m.seq_lost}, {m.kernel_dropped}", "0, 0",
                        m.seq_lost == 0 and m.kernel_dropped == 0)
            results.add(f"{what} keys whose view was drawn", f"{drawn} of {len(times)}", "all, at least 1",
                        0 < drawn == len(times))
            if not times:
                continue
            worst, median = m.worst_ms, m.median_ms
            results.add(f"{what} key→redraw worst", f"{worst:.1f} ms", _below(worst_ms, "ms"),
                        worst_ms is None or worst < worst_ms)
            results.add(f"{what} key→redraw median", f"{median:.1f} ms", _below(median_ms, "ms"),
                        median_ms is None or median < median_ms)
            results.add(f"{what} GCS CPU", f"{m.cpu_pct:.1f} % of a core", _below(cpu_pct, "%"),
                        cpu_pct is None or m.cpu_pct < cpu_pct)
            pauses = m.full_collections_ms
            results.add(f"{what} full collections", f"{len(pauses)}, longest {max(pauses, default=0):.1f} ms")
    return results


def _below(bound: float | None, unit: str) -> str:
    return "" if bound is None else f"< {bound:g} {unit}"
