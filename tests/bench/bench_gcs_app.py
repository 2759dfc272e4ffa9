"""Benchmark: the ground station with its app, as ``concord gcs`` runs it, over 10, 30 and 50 vehicles.

    .venv/bin/python tests/bench/bench_gcs_app.py [--vehicles 10,30,50] [--seconds 10]
        [--rate-per-vehicle 50] [--real] [--speedup 1] [--no-app] [--no-freeze] [--keys-every S]

It prints numbers; it asserts nothing. For each fleet size, the whole ground station of
``concord gcs`` runs in this process: :class:`gcs.session.Session` attached to a UDP port
(its run folder and tlog in a temporary folder), its :class:`gcs.live.LiveService` worker
thread, and the Textual app under ``run_test`` at 200×50, refreshing at its default rate.
The vehicles are either synthetic senders (one socket each, the telemetry mix of
``bench_gcs_link.telemetry_cycle`` at ``--rate-per-vehicle`` frames/s each — a vehicle's
default streams are about 50/s) or, with ``--real``, real ``concord sitl`` processes
(half quads) at ``--speedup``. The synthetic vehicles are prepacked: they go round small
circles on a grid, but their clocks stand still, so their histories (trails, plots) stay a
row long; ``--real`` exercises those. While they send, a key is pressed every 0.25 s (cycling
through the views) and the time from the press to the redraw that follows is measured
(from posting the key to the first frame composed for the driver with the new view on the
screen).
Reported:

- ingested frames/s and loss (by count for synthetic senders, by sequence numbers, and
  kernel drops);
- the GCS process's CPU (every thread: the worker, the app, the tlog) as % of one core;
- key-press-to-redraw latency, median and worst, overall and per view (issue 16: < 50 and
  < 100 ms at 50 vehicles);
- one snapshot's build time on the worker (what the worker spends 10 times a second);
- the full (generation 2) garbage collections while the keys were pressed, their count
  and median and longest pause: each stalls the app. The objects alive when the app
  starts are frozen first, as ``concord up`` and ``concord gcs`` do
  (:func:`gcs.app.app.freeze_survivors`), and the app's own once it has mounted;
  ``--no-freeze`` leaves them.

With ``--no-app`` the worker runs alone (no keys, no app): its CPU is what the station's
loop costs.

Issue 5's other targets are in ``bench_gcs_link.py``: ≥ 20 000 frames/s ingested on one
core (its part 2) and a sample broadcast reaching 50 vehicles within 5 ms (its part 4).
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import math
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_gcs_link import sender  # noqa: E402

from gcs.app import make_app  # noqa: E402
from gcs.app.app import FREEZE_AFTER_S, TABS, VIEWS, freeze_survivors  # noqa: E402  # noqa: E402
from gcs.launcher import FREE, Fleet, FleetSpec  # noqa: E402
from gcs.launcher.portplan import free_run  # noqa: E402
from gcs.live import LiveService  # noqa: E402
from gcs.session import Session  # noqa: E402
from mission.wire.networks import network_count  # noqa: E402

VIEW_KEYS = [(key, tab) for tab, _, key in VIEWS]  #: each view's key and tab id, pressed in turn
PRESS_EVERY_S = 0.25


async def _drive(app, service, seconds: float, n: int, press_every_s: float = PRESS_EVERY_S) -> list[tuple[str, float]]:
    """Wait until ``n`` vehicles show, then press a view's key every ``press_every_s`` for
    ``seconds``; (view, press-to-redraw time in s) of each press: from posting the key to
    the first frame the app hands its driver (``App._display``) that draws the new view,
    that is, composed from a layout in which the view's widget is on the screen. With
    ``press_every_s`` 0 no key is pressed: the fleet view stays on the screen."""
    frames: list[tuple[float, frozenset]] = []  #: (when, the views on the screen) of each frame
    display = app._display

    def timed(screen, renderable):
        on_screen = screen._compositor.visible_widgets
        frames.append((time.perf_counter(), frozenset(tab for tab, view in zip(TABS, app.views) if view in on_screen)))
        display(screen, renderable)

    latencies = []
    async with app.run_test(size=(200, 50)) as pilot:
        app._display = timed
        deadline = time.monotonic() + 60
        while len(service.snapshot().vehicles) < n and time.monotonic() < deadline:
            await pilot.pause(0.1)
        end = time.monotonic() + seconds
        i = 0
        if not press_every_s:
            await pilot.pause(seconds)
        while press_every_s and time.monotonic() < end:
            key, tab = VIEW_KEYS[i % len(VIEW_KEYS)]
            t0, first = time.perf_counter(), len(frames)
            app.simulate_key(key)
            while (drawn := next((at for at, tabs in frames[first:] if tab in tabs), None)) is None \
                    and time.perf_counter() - t0 < 5:
                await asyncio.sleep(0.0005)
            latencies.append((tab, (drawn or time.perf_counter()) - t0))
            i += 1
            await asyncio.sleep(press_every_s)
        await pilot.press("q")
    return latencies


def _without_app(service, seconds: float, n: int) -> list[tuple[str, float]]:
    """Wait until ``n`` vehicles show, then let the worker run alone for ``seconds``."""
    deadline = time.monotonic() + 60
    while len(service.snapshot().vehicles) < n and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(seconds)
    return []


class FullCollections:
    """The pauses of generation-2 collections, s, while :attr:`on`."""

    def __init__(self) -> None:
        self.pauses: list[float] = []
        self.on = False
        self._start = 0.0
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict) -> None:
        if info["generation"] != 2 or not self.on:
            return
        if phase == "start":
            self._start = time.perf_counter()
        else:
            self.pauses.append(time.perf_counter() - self._start)


FULL = FullCollections()


@dataclass
class Measurement:
    """What one fleet size measured (times in ms)."""

    vehicles: int
    real: bool
    frames_per_s: float
    seq_lost: int  #: frames missing from the vehicles' sequence numbers
    kernel_dropped: int  #: datagrams the kernel dropped before the link read them
    cpu_pct: float  #: the GCS process, every thread, % of one core
    keys: list[tuple[str, float]]  #: (view, key→redraw ms) of each press
    snapshot_ms: float
    full_collections_ms: list[float]

    def by_view(self) -> dict[str, list[float]]:
        """The key→redraw times of each view, in the order first pressed."""
        return {tab: [ms for t, ms in self.keys if t == tab] for tab in dict.fromkeys(t for t, _ in self.keys)}

    @property
    def median_ms(self) -> float:
        """The median key→redraw (nan without keys)."""
        return statistics.median(ms for _, ms in self.keys) if self.keys else math.nan

    @property
    def worst_ms(self) -> float:
        """The worst key→redraw (nan without keys)."""
        return max((ms for _, ms in self.keys), default=math.nan)

    def line(self) -> str:
        """The benchmark's printed line."""
        keys = (f"{self.median_ms:9.1f} {self.worst_ms:8.1f} {len(self.keys):6d}" if self.keys
                else f"{'-':>9} {'-':>8} {'-':>6}")
        pauses = sorted(self.full_collections_ms)
        full = (f"{len(pauses):4d} {statistics.median(pauses):7.1f} {pauses[-1]:6.1f}" if pauses
                else f"{0:4d} {'-':>7} {'-':>6}")
        return (f"{self.vehicles:4d} {'real' if self.real else 'synthetic':9} {self.frames_per_s:10,.0f} "
                f"{self.seq_lost:8d} {self.kernel_dropped:7d} {self.cpu_pct:7.1f}% {keys} "
                f"{self.snapshot_ms:9.2f} {full}"
                + ("   median/worst by view: " + " ".join(f"{tab} {statistics.median(ms):.0f}/{max(ms):.0f}"
                                                        for tab, ms in self.by_view().items()) if self.keys else ""))


def measure(n: int, seconds: float, rate_per_vehicle: float, real: bool, speedup: float,
            app: bool = True, freeze: bool = True, press_every_s: float = PRESS_EVERY_S) -> Measurement:
    """One fleet size: start the vehicles, run the ground station and its app, measure."""
    with tempfile.TemporaryDirectory() as runs:
        fleet = proc = ours = None
        if real:
            quads = n // 2
            spec = FleetSpec.from_counts(quads, n - quads, speedup=speedup, gcs_port=FREE, api_ports=FREE)
            port = spec.vehicles[0].gcs_port
            fleet = Fleet(spec, ready_timeout_s=180)
        else:
            port = free_run(network_count(n))  # beyond 250 vehicles, network k's port is the k-th
        session = Session(None, None, speedup=speedup, runs_dir=Path(runs), app=True, networks=network_count(n),
                          listen=f"udpin:127.0.0.1:{port}", command="bench_gcs_app")
        assert session.open() is None
        if real:
            fleet.start()
        else:
            ctx = mp.get_context("fork")
            ours, theirs = ctx.Pipe()
            proc = ctx.Process(target=sender, args=(("127.0.0.1", port), n, rate_per_vehicle * n,
                                                     seconds + 65, False, theirs), daemon=True)
            proc.start()
            assert ours.recv() == "ready"
            ours.send("go")
        service = LiveService(session)
        link = session.link
        if freeze:
            freeze_survivors()
        FULL.pauses.clear()
        FULL.on = True
        before = dict(link.counters), time.process_time(), time.perf_counter()
        try:
            if app:
                freeze_after_s = FREEZE_AFTER_S if freeze else None
                app_under_test = make_app(service, freeze_after_s=freeze_after_s)
                latencies = asyncio.run(_drive(app_under_test, service, seconds, n, press_every_s))
            else:
                latencies = _without_app(service, seconds, n)
            counters, cpu, wall = dict(link.counters), time.process_time(), time.perf_counter()
            FULL.on = False
            seq_lost = sum(s.lost_frames for s in link.stats.values())
            station = session.station
            t0 = time.perf_counter()
            for _ in range(20):
                station.snapshot(time.monotonic())
            snap_ms = 1000 * (time.perf_counter() - t0) / 20
        finally:
            service.close(timeout=30)
            if fleet is not None:
                fleet.stop()
            if proc is not None:
                proc.terminate()
                proc.join(5)
            if freeze:
                gc.unfreeze()
    span = wall - before[2]
    return Measurement(
        n, real, (counters["rx_frames"] - before[0]["rx_frames"]) / span, seq_lost,
        counters["kernel_dropped"] - before[0]["kernel_dropped"], 100 * (cpu - before[1]) / span,
        [(tab, 1000 * x) for tab, x in latencies], snap_ms, [1000 * x for x in FULL.pauses])


def main() -> None:
    """Parse the options and measure each fleet size."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vehicles", default="10,30,50", help="fleet sizes, comma-separated")
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds of key presses per size")
    parser.add_argument("--rate-per-vehicle", type=float, default=50.0, help="synthetic frames/s per vehicle")
    parser.add_argument("--real", action="store_true", help="real concord sitl processes (half quads)")
    parser.add_argument("--speedup", type=float, default=1.0, help="the real vehicles' speedup")
    parser.add_argument("--no-app", action="store_true",
                        help="the session and its LiveService worker alone: what the worker costs")
    parser.add_argument("--no-freeze", action="store_true",
                        help="leave the objects alive at the start in the garbage collector's sight")
    parser.add_argument("--keys-every", type=float, default=PRESS_EVERY_S, metavar="S",
                        help=f"seconds between key presses (default {PRESS_EVERY_S}); 0: none, the fleet view "
                        "shown throughout (the app's CPU at rest)")
    args = parser.parse_args()
    keys = f"a key every {args.keys_every:g} s" if args.keys_every else "no keys, the fleet view"
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs; app at 200x50, {keys} for {args.seconds:g} s")
    print(f"{'n':>4} {'vehicles':9} {'frames/s':>10} {'seq lost':>8} {'kernel':>7} {'GCS CPU':>8} "
          f"{'key→draw':>9} {'worst':>8} {'keys':>6} {'snap ms':>9} {'gen2 pauses':>19}")
    print(f"{'':4} {'':9} {'':>10} {'':>8} {'':>7} {'':>8} {'ms med':>9} {'ms':>8} {'':>6} {'':>9} "
          f"{'n':>4} {'ms med':>7} {'max':>6}")
    for n in (int(x) for x in args.vehicles.split(",")):
        print(measure(n, args.seconds, args.rate_per_vehicle, args.real, args.speedup, app=not args.no_app,
                      freeze=not args.no_freeze, press_every_s=args.keys_every).line(), flush=True)


if __name__ == "__main__":
    main()
