"""Running a sweep's missions on Dask distributed: an embedded LocalCluster, or a running cluster.

Both give a :class:`distributed.Client`, and :func:`run_all` is the one code path after
that. Runs go out in batches (one task each) sized so that Dask's per-task cost (a few
milliseconds) stays under 1 % of a task: the first tasks hold one run each and measure
a run's time; later ones hold about :data:`TARGET_TASK_S` of runs, while leaving at least
two tasks per worker to go, so the last workers are not left idle. Results come back
with ``as_completed``, in the order they finish.

A worker that dies takes its task with it. The scheduler gives the task to another
worker; when a task has been on ``allowed_failures`` + 1 dying workers (the embedded
cluster allows 1: one retry) it fails with ``KilledWorker``. A batch that fails so is
split into single runs, sent again, so that only the run that kills its workers is lost,
recorded as an error. Dask counts a death against every task the worker held, running
or waiting there; the embedded scheduler sends a worker one task at a time
(``worker-saturation`` 1.0, :data:`SCHEDULER_CONFIG`), so that none waits on a worker
and a run that kills workers takes no other run with it. A running cluster's scheduler
behaves so when started with the same settings (:func:`scheduler_environment`).
"""

from __future__ import annotations

import itertools
import logging
import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING

from concord.sweep.compute import Outcome, run_batch
from gcs.launcher.remote import cluster_client
from mission.files.missionfile import Mission

if TYPE_CHECKING:
    from distributed import Client, Future

#: Wall seconds of runs a task aims at: Dask's few ms per task are then well under 1 %.
TARGET_TASK_S = 0.5
#: Tasks kept in flight per worker, so that none waits for the client between tasks.
IN_FLIGHT_PER_WORKER = 2
#: The scheduler's settings: a task whose worker died is retried once, and a worker is sent
#: one task at a time (so that a task waiting there is not counted as killed with it).
SCHEDULER_CONFIG = {
    "distributed.scheduler.allowed-failures": 1,
    "distributed.scheduler.worker-saturation": 1.0,
}
COUNT_WORKERS_EVERY_S = 1.0  #: a running cluster's workers may come and go: count them this often


DASHBOARD_ADDRESS = "127.0.0.1:8787"  #: ``concord sweep --dashboard``: where the embedded scheduler's dashboard is


@contextmanager
def dask_client(workers: int | None = None, scheduler: str | None = None, dashboard: bool = False) -> Iterator[Client]:
    """A Dask client: on the running cluster at ``scheduler`` (``tcp://HOST:PORT``), or on
    an embedded LocalCluster of ``workers`` single-threaded processes (default: one per
    core) on 127.0.0.1. The embedded scheduler always serves HTTP (its health and metrics
    routes): on a free loopback port with no dashboard, or with ``dashboard`` its dashboard
    at :data:`DASHBOARD_ADDRESS` (Bokeh's, which must be installed). Everything it started
    is closed on exit."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with cluster_client(scheduler) as client:
            yield client
        return
    with dask.config.set(SCHEDULER_CONFIG):
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=DASHBOARD_ADDRESS if dashboard else "127.0.0.1:0",
            scheduler_kwargs={"dashboard": dashboard},
            silence_logs=logging.CRITICAL,  # what goes wrong is in the results: a worker lost is an error there
            preload=["concord.sweep.compute"],  # its dask_setup: workers leave Ctrl-C to the client
        )
    try:
        with Client(cluster) as client:
            yield client
    finally:
        cluster.close()


def scheduler_environment() -> dict[str, str]:
    """:data:`SCHEDULER_CONFIG` as the environment variables that give it to ``dask scheduler``."""
    return {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
            for key, value in SCHEDULER_CONFIG.items()}


def worker_count(client: Client) -> int:
    """Workers the scheduler has now (at least 1)."""
    return max(1, len(client.scheduler_info().get("workers", {})))


@dataclass
class Timing:
    """What the runs have cost so far, which sizes the next batches."""

    runs: int = 0
    seconds: float = 0.0  #: wall seconds of the runs themselves, on the workers
    tasks: int = 0
    largest_batch: int = 0

    def add(self, seconds: float) -> None:
        """One run has taken ``seconds``."""
        self.runs += 1
        self.seconds += seconds

    def batch_size(self, waiting: int, workers: int) -> int:
        """Runs in the next task: 1 until a run has been timed, then about
        :data:`TARGET_TASK_S` of runs, but no more than leaves :data:`IN_FLIGHT_PER_WORKER`
        tasks per worker."""
        if not self.runs:
            return 1
        wanted = max(1, round(TARGET_TASK_S * self.runs / self.seconds)) if self.seconds > 0 else waiting
        return max(1, min(wanted, math.ceil(waiting / (IN_FLIGHT_PER_WORKER * workers))))


def killed_worker(error: BaseException | None) -> bool:
    """The task failed because workers died running it."""
    from distributed.scheduler import KilledWorker

    return isinstance(error, KilledWorker)


def _failure(error: BaseException | None, status: str) -> str:
    """A failed task's error, in one line."""
    if killed_worker(error):
        return f"a worker died running it, and again on its retry ({type(error).__name__})"
    if error is None:
        return f"task {status}"
    return " ".join(f"{type(error).__name__}: {error}".split())


def run_all(
    client: Client,
    todo: list[tuple[str, Mission]],
    model: str,
    on_outcome: Callable[[str, Outcome], None],
    compute: Callable[..., list] = run_batch,
    timing: Timing | None = None,
) -> Timing:
    """Run every ``(key, mission)`` of ``todo`` on ``model``, calling ``on_outcome(key,
    outcome)`` as each comes back; ``compute`` is the task (``run_batch`` unless a test
    wants otherwise). A KeyboardInterrupt goes through, after the tasks are cancelled."""
    from distributed import as_completed

    timing = Timing() if timing is None else timing
    waiting = deque(todo)
    in_flight: dict[Future, list[tuple[str, Mission]]] = {}
    done = as_completed()
    numbers = itertools.count()

    def submit(batch: list[tuple[str, Mission]]) -> None:
        future = client.submit(compute, batch, model, key=f"concord-sweep-{next(numbers)}-{batch[0][0][:12]}")
        in_flight[future] = batch
        done.add(future)
        timing.tasks += 1
        timing.largest_batch = max(timing.largest_batch, len(batch))

    counted_at, workers = -math.inf, 1  # when the workers were last counted, and how many there were

    def fill() -> None:
        nonlocal counted_at, workers
        if time.monotonic() - counted_at > COUNT_WORKERS_EVERY_S:  # a count is a round trip to the scheduler
            counted_at, workers = time.monotonic(), worker_count(client)
        while waiting and len(in_flight) < IN_FLIGHT_PER_WORKER * workers:
            size = timing.batch_size(len(waiting), workers)
            submit([waiting.popleft() for _ in range(min(size, len(waiting)))])

    try:
        fill()
        for future in done:
            if future.status in ("pending", "lost"):  # its result was lost with a worker: Dask computes it again
                done.add(future)
                continue
            batch = in_flight.pop(future)
            if future.status == "finished":
                for key, outcome, seconds in future.result():
                    timing.add(seconds)
                    on_outcome(key, outcome)
            else:
                error = future.exception() if future.status == "error" else None
                if killed_worker(error) and len(batch) > 1:
                    for item in batch:
                        submit([item])
                else:
                    for key, _ in batch:
                        on_outcome(key, {"error": _failure(error, future.status)})
            future.release()
            fill()
    except BaseException:
        client.cancel(list(in_flight))
        raise
    return timing
