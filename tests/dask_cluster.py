"""A running Dask cluster on this machine, as a user starts one: a ``dask scheduler`` and
``dask worker`` processes (each a nanny and its worker), for the tests of ``--scheduler``."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

DASK = str(Path(sys.executable).with_name("dask"))


def stop(process: subprocess.Popen) -> None:
    """End ``process`` and its session's every process: SIGTERM, then SIGKILL."""
    for sig, wait in ((signal.SIGTERM, 5), (signal.SIGKILL, 5)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            return
        try:
            process.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


@contextmanager
def running_cluster(folder: Path, workers: int = 1, threads: int = 1, host: str = "127.0.0.1",
                    env: Mapping[str, str] | None = None,
                    prefixes: Sequence[Sequence[str]] = ()) -> Iterator[tuple[str, list[subprocess.Popen]]]:
    """A scheduler on ``host`` and ``workers`` workers of ``threads`` threads each (the
    n-th one's command after ``prefixes[n]`` if given, such as ``ip netns exec NS``), their
    logs in ``folder``; yields (the scheduler's address, the worker commands' processes).
    All are stopped on leaving."""
    from distributed import Client

    scheduler_file = folder / "scheduler.json"
    started: list[subprocess.Popen] = []

    def start(name: str, argv: Sequence[str], prefix: Sequence[str] = ()) -> subprocess.Popen:
        with open(folder / f"{name}.log", "w") as log:
            process = subprocess.Popen([*prefix, DASK, *argv], stdout=log, stderr=subprocess.STDOUT, cwd=folder,
                                       env={**os.environ, **(env or {})}, start_new_session=True)
        started.append(process)
        return process

    try:
        start("scheduler", ["scheduler", "--host", host, "--port", "0", "--no-dashboard",
                            "--dashboard-address", f"{host}:0",  # (its HTTP routes, else on port 8787)
                            "--scheduler-file", str(scheduler_file)])
        deadline = time.monotonic() + 30
        while not scheduler_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith(f"tcp://{host}:")
        found = [start(f"worker{n}", ["worker", address, "--nthreads", str(threads), "--nworkers", "1",
                                      "--no-dashboard", "--name", f"w{n}"], prefixes[n] if n < len(prefixes) else ())
                 for n in range(workers)]
        with Client(address, timeout=30) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address, found
    finally:
        for process in reversed(started):
            stop(process)


def worker_pids(address: str) -> list[int]:
    """The pids of the cluster's worker processes (where their tasks run)."""
    from distributed import Client

    with Client(address, timeout=10) as client:
        return sorted(client.run(os.getpid).values())
