"""Benchmark: the app's two pictures drawn on their own, the arena map and the plots' charts.

    .venv/bin/python tests/bench/bench_canvas.py [--vehicles 50,200] [--repeat 10]

It prints numbers; it asserts nothing. A fleet on a 0.6 m grid, each vehicle with a
100-point trail (the station's TRAIL_POINTS) and a 200-row history (the app's
SERIES_POINTS), half quadrotors. Per fleet size: ``draw_arena`` then ``to_strips`` (what
the widgets hand Textual) at 130×40 (the map view of a 200×50 screen), and every chart the
plots view draws for vehicle 1 (x(t) and y(t) of every vehicle, its roll/pitch and duty) at
196×10, in ms per redraw.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from rich.style import Style  # noqa: E402

from gcs.app.canvas import draw_arena, draw_chart  # noqa: E402
from gcs.app.snapshot import ROBOT_DIAMETER_M, FleetSnapshot, SeriesData, VehicleRow  # noqa: E402
from gcs.app.widgets.plots import CHARTS, chart_traces  # noqa: E402
from gcs.station import TRAIL_POINTS  # noqa: E402

SIDE_M = 0.6
BASE = Style.parse("white on black")  #: a widget's own style, under the picture's
ROWS = 200


def fleet(n: int) -> tuple[FleetSnapshot, tuple[SeriesData, ...]]:
    """The snapshot and the series of ``n`` vehicles going round small circles on a grid."""
    side = math.ceil(math.sqrt(n))
    vehicles, series = [], []
    for i in range(n):
        x0, y0 = SIDE_M * (i % side), SIDE_M * (i // side)
        quad = i % 2 == 0
        trail = tuple((x0 + 0.15 * math.cos(k / 16), y0 + 0.15 * math.sin(k / 16)) for k in range(TRAIL_POINTS))
        vehicles.append(VehicleRow(i + 1, "quad" if quad else "rover", pos_enu_m=(x0, y0, 0.3), heading_rad=0.5,
                                   trail_xy_m=trail, diameter_m=None if quad else ROBOT_DIAMETER_M,
                                   target_xy_m=(x0, y0)))
        t = tuple(0.1 * k for k in range(ROWS))
        x = tuple(x0 + 0.15 * math.cos(k / 16 + i) for k in range(ROWS))
        y = tuple(y0 + 0.15 * math.sin(k / 16 + i) for k in range(ROWS))
        nan = (math.nan,) * ROWS
        series.append(SeriesData(i + 1, "quad" if quad else "rover", t, x, y, nan, x, y,
                                 nan if quad else x, nan if quad else y, (x, y, x, y) if quad else ()))
    return FleetSnapshot(vehicles=tuple(vehicles)), tuple(series)


def per_call_ms(work, repeat: int) -> float:
    """The best of three timings of ``repeat`` calls, ms per call."""
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(repeat):
            work()
        best = min(best, (time.perf_counter() - start) / repeat)
    return 1000 * best


def main() -> None:
    """Print the map's and the charts' draw times per fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="50,200", help="fleet sizes, comma-separated")
    parser.add_argument("--repeat", type=int, default=10)
    args = parser.parse_args()
    titles = dict(CHARTS)
    print(f"{'vehicles':>8} {'map ms':>8} {'charts ms':>10}")
    for n in (int(v) for v in args.vehicles.split(",")):
        snapshot, series = fleet(n)

        def charts(series=series) -> None:
            for key, traces in chart_traces(series, 1).items():
                draw_chart(titles[key], traces, 196, 10).to_strips(BASE)

        arena = per_call_ms(lambda snapshot=snapshot: draw_arena(snapshot, 130, 40).to_strips(BASE), args.repeat)
        print(f"{n:>8} {arena:8.1f} {per_call_ms(charts, args.repeat):10.1f}")


if __name__ == "__main__":
    main()
