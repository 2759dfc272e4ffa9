"""Running a sweep into its folder: the cache first, Dask for the rest, then the outputs.

:func:`run_sweep` takes each run's outcome from ``DIR/cache`` where it is there, runs the
others on Dask (:mod:`concord.sweep.cluster`), caching each outcome as it comes back, and
stops cleanly on Ctrl-C with what is done; :func:`write_outputs` writes results.csv,
summary.json, sweep.png and summary.md from whatever outcomes there are.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from concord.sweep import results
from concord.sweep.cache import Cache, run_key
from concord.sweep.cluster import Timing, dask_client, run_all, worker_count
from concord.sweep.compute import Outcome, run_batch
from concord.sweep.progress import Progress
from mission.command_line import Record, json_text
from mission.files.sweepfile import Run, Sweep

if TYPE_CHECKING:  # only for annotations
    from mission.files.missionfile import Mission

CSV_NAME, SUMMARY_NAME, FIGURE_NAME, MARKDOWN_NAME = "results.csv", "summary.json", "sweep.png", "summary.md"
LOOKUP_PROGRESS = 10_000  #: a sweep of this many runs or more shows its progress looking them up in the cache


@dataclass
class SweepResult:
    """The outcome of each run that has one (by run index), and how the sweep went."""

    outcomes: dict[int, Outcome] = field(default_factory=dict)
    ran_now: int = 0  #: runs run by this sweep (an error too), not taken from the cache
    cached: int = 0  #: runs taken from the cache
    interrupted: bool = False
    how: Record = field(default_factory=dict)  #: summary.json's ``run``


def run_sweep(
    sweep: Sweep,
    runs: Sequence[Run],
    out: Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Progress | None = None,
    compute: Callable[..., list] = run_batch,
    dashboard: bool = False,
) -> SweepResult:
    """Run whatever of ``runs`` has no outcome in ``out/cache`` yet, on an embedded cluster
    of ``workers`` processes (its dashboard with ``dashboard``) or on the cluster at
    ``scheduler``. Runs that are the same mission run once. No cluster is started when
    everything is cached. Ctrl-C, whenever it comes, stops the runs and returns what is
    done (``interrupted``)."""
    cache = Cache(out / "cache")
    result = SweepResult()
    by_key: dict[str, list[Run]] = {}
    todo: list[tuple[str, Mission]] = []
    looked = Progress(len(runs), what="looked up in the cache") if len(runs) >= LOOKUP_PROGRESS else None
    try:
        for n, run in enumerate(runs, 1):
            if run.mission is None:
                result.outcomes[run.index] = results.invalid_outcome(run)
            else:
                by_key.setdefault(run_key(run.mission, sweep.model), []).append(run)
            if looked is not None and n % 1000 == 0:
                looked.advance(1000)
        for key, same in by_key.items():
            outcome = cache.get(key)
            if outcome is None:
                mission = same[0].mission
                assert mission is not None  # by_key holds the runs of valid missions
                todo.append((key, mission))
            else:
                result.outcomes.update((r.index, outcome) for r in same)
                result.cached += len(same)
    except KeyboardInterrupt:
        result.interrupted = True
        todo = []
    if looked is not None:
        looked.close()
    progress = progress or Progress(len(runs), done=len(result.outcomes))

    def on_outcome(key: str, outcome: Outcome) -> None:
        same = by_key[key]
        if not outcome.get("error"):
            mission = same[0].mission
            assert mission is not None  # by_key holds the runs of valid missions
            cache.put(key, mission, sweep.model, outcome)
        result.outcomes.update((r.index, outcome) for r in same)
        result.ran_now += len(same)
        progress.advance(len(same))

    timing, workers_used, started = Timing(), 0, time.monotonic()
    ready = started
    if todo:
        try:
            with dask_client(workers, scheduler, dashboard) as client:
                workers_used, ready = worker_count(client), time.monotonic()
                run_all(client, todo, sweep.model, on_outcome, compute, timing)
        except KeyboardInterrupt:
            result.interrupted = True
    progress.close()
    wall = time.monotonic() - started
    running = max(time.monotonic() - ready, 1e-9) if todo else 0.0
    result.how = {
        "scheduler": scheduler or "embedded LocalCluster",
        "workers": workers_used,
        "interrupted": result.interrupted,
        "wall_s": round(wall, 3),
        "cluster_start_s": round(ready - started, 3),
        "runs_per_s": round(result.ran_now / running, 3) if running else None,
        "run_seconds_mean": round(timing.seconds / timing.runs, 6) if timing.runs else None,
        "tasks": timing.tasks,
        "largest_batch": timing.largest_batch,
        "busy_share": round(timing.seconds / (running * workers_used), 3) if running and workers_used else None,
    }
    return result


def _finite(value: Any) -> Any:  # Any: JSON data in, the same with inf and NaN as null out
    """``value`` with every non-finite float made ``None``, so that summary.json is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def write_outputs(sweep: Sweep, runs: Sequence[Run], result: SweepResult, out: Path) -> Record:
    """Write results.csv, summary.json, sweep.png and summary.md into ``out``; the summary."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / CSV_NAME, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(results.columns(sweep))
        writer.writerows(results.rows(sweep, runs, result.outcomes))
    summary = _finite(results.summary(sweep, runs, result.outcomes, ran_now=result.ran_now,
                                      cached=result.cached, how=result.how))
    (out / SUMMARY_NAME).write_text(json_text(summary, indent=2) + "\n")
    figure = None
    if any(results.ran(result.outcomes.get(r.index)) for r in runs):
        from concord.sweep.figure import sweep_figure  # matplotlib is slow to import: only to draw

        figure = sweep_figure(sweep, runs, result.outcomes, out / FIGURE_NAME).name
    else:
        (out / FIGURE_NAME).unlink(missing_ok=True)  # an older sweep's
    (out / MARKDOWN_NAME).write_text(results.markdown(summary, figure))
    return summary
