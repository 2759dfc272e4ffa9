"""Vehicle hosts on the workers of a running Dask cluster (``concord fleet up --scheduler``).

A host placed on a worker is one Dask task (:func:`run_host`) that starts
``python -m sitl.host`` there, passes every line it prints back to the launcher through
a Dask queue and the signals the launcher sends the other way, and returns its exit
status. On the launcher's side a :class:`RemoteProcess` is that task seen as a process
(:class:`gcs.launcher.processes.ProcessHandle`): its output comes out of local pipes, so the
launcher reads, routes and reports a remote host's vehicles as it does a local one's. Each
task is held to the worker it was placed on (a task queued behind a host would never
start); a worker that dies or leaves the cluster ends its hosts (they watch their parent),
each counts as killed (SIGKILL), its vehicles are reported ended, and the run goes on
without them; should the scheduler run such a task again, it starts nothing.

The key files its vehicles' plans name (the world's, the signing key) are read here
and written again on the worker, readable by its owner alone, so that the worker needs
no shared file system; they travel on the cluster's connections, which should be the
cluster's own network (or TLS, as Dask allows).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import uuid
from collections.abc import Iterator, Mapping, Sequence
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING

from gcs.launcher.plan import FleetError

if TYPE_CHECKING:
    from distributed import Client, Future

    from gcs.launcher.processes import HostProcess

CONNECT_TIMEOUT_S = 10.0  #: to reach a running scheduler
WORKER_WAIT_S = 60.0  #: for its first worker
POLL_S = 0.1  #: how often either end looks at the queues and the process
STDOUT, STDERR = 1, 2  #: which stream a line came on


class ClusterError(FleetError):
    """No cluster to run on: a scheduler that cannot be reached or has no worker."""


def address_towards(scheduler: str) -> str:
    """This machine's address on the way to ``scheduler`` (``tcp://HOST:PORT``): where the
    cluster's workers, on its network, reach the world and the ground station (loopback
    for a scheduler on this machine's loopback). :class:`ClusterError` for an address of a
    bad form or with no route."""
    import socket
    from urllib.parse import urlsplit

    from mission.wire.udp import source_address

    try:
        parts = urlsplit(scheduler if "://" in scheduler else f"tcp://{scheduler}")
        if parts.hostname is None or parts.port is None:
            raise ValueError("expected tcp://HOST:PORT")
        return source_address((socket.gethostbyname(parts.hostname), parts.port))
    except (OSError, ValueError) as error:
        raise ClusterError(f"cannot reach the scheduler at {scheduler}: {error}") from None


@contextmanager
def cluster_client(scheduler: str) -> Iterator[Client]:
    """A Dask client of the running cluster at ``scheduler`` (``tcp://HOST:PORT``) with at
    least one worker (:class:`ClusterError` if not), closed on leaving."""
    from distributed import Client

    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as error:
        raise ClusterError(f"cannot reach the scheduler at {scheduler}: {error}") from None
    try:
        try:
            client.wait_for_workers(1, timeout=WORKER_WAIT_S)
        except TimeoutError:
            raise ClusterError(f"no worker joined the scheduler at {scheduler} in {WORKER_WAIT_S:g} s") from None
        yield client
    finally:
        client.close()


def _key_files(argv: Sequence[str], files: Mapping[str, bytes], folder: str) -> list[str]:
    """``argv`` with each path of ``files`` written into ``folder`` (mode 0600) and named there."""
    moved: dict[str, str] = {}
    for k, (path, content) in enumerate(sorted(files.items())):
        local = os.path.join(folder, f"key{k}")
        fd = os.open(local, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "wb") as out:
            out.write(content)
        moved[path] = local
    out_argv = []
    for arg in argv:
        for path, local in moved.items():
            arg = arg.replace(path, local)
        out_argv.append(arg)
    return out_argv


def run_host(name: str, argv: Sequence[str], files: Mapping[str, bytes], env: Mapping[str, str]) -> int:
    """The Dask task of one remote host: ``python -m sitl.host ARGV`` on this worker, its
    lines to the queue ``name``, the signals from the queue ``name-signals``; its exit status.
    It is the host's parent (a worker that dies takes its hosts with it)."""
    import tempfile

    from distributed import Queue, Variable

    from mission.wire.vehicle_args import PARENT_PID_ENV

    lines, signals, started = Queue(name), Queue(f"{name}-signals"), Variable(f"{name}-started")
    try:  # the scheduler runs a task again when its worker dies: its vehicles do not start twice
        started.get(timeout=0)
        lines.put((STDERR, "the worker this host ran on was lost"))
        return -signal.SIGKILL
    except TimeoutError:
        started.set(True)
    with tempfile.TemporaryDirectory(prefix="concord-keys-") as folder:
        os.chmod(folder, 0o700)
        command = [sys.executable, "-m", "sitl.host", *_key_files(argv, files, folder)]
        child_env = {**os.environ, **env, PARENT_PID_ENV: str(os.getpid())}
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, env=child_env, close_fds=True)
        lines.put((0, str(process.pid)))

        def forward(stream: IO[bytes], which: int) -> None:
            for raw in stream:
                lines.put((which, raw.decode("utf-8", "replace").rstrip("\r\n")))

        readers = [threading.Thread(target=forward, args=(s, w), daemon=True)
                   for s, w in ((process.stdout, STDOUT), (process.stderr, STDERR))]
        for reader in readers:
            reader.start()
        while process.poll() is None:
            try:
                sig = signals.get(timeout=POLL_S)
            except TimeoutError:
                continue
            try:
                process.send_signal(int(sig))
            except ProcessLookupError:
                pass
        for reader in readers:
            reader.join(5.0)
        return process.returncode


class RemoteProcess:
    """A host running on a worker (:func:`run_host`), with the part of
    :class:`subprocess.Popen`'s interface the launcher needs. ``pid`` is the host's pid on
    its worker's machine (0 until it says): for messages, never signalled from here."""

    def __init__(self, client: Client, argv: Sequence[str], files: Mapping[str, bytes], env: Mapping[str, str],
                 worker: str) -> None:
        from distributed import Queue

        self.returncode: int | None = None
        self.pid = 0
        self._client, self._name, self._worker = client, f"concord-host-{uuid.uuid4().hex}", worker
        self._lines, self._signals = Queue(self._name, client=client), Queue(f"{self._name}-signals", client=client)
        out_r, self._out = os.pipe()
        err_r, self._err = os.pipe()
        self.stdout: IO[bytes] = os.fdopen(out_r, "rb", buffering=0)
        self.stderr: IO[bytes] = os.fdopen(err_r, "rb", buffering=0)
        self._done = threading.Event()
        self._future: Future = client.submit(run_host, self._name, list(argv), dict(files), dict(env), pure=False,
                                             key=self._name, workers=[worker], allow_other_workers=False)
        self._pump = threading.Thread(target=self._relay, name="concord-remote-host", daemon=True)
        self._pump.start()

    def _relay(self) -> None:
        """Its lines from the queue into the pipes until the task ends; then its status."""
        try:
            lost = False
            while True:
                lost = lost or self._worker not in self._client.scheduler_info().get("workers", {})
                finished = lost or self._future.done() or self._client.status in ("closing", "closed")
                try:
                    items = [self._lines.get(timeout=POLL_S)]
                    items += self._lines.get(batch=True)  # (returns at once: what else is there)
                except TimeoutError:
                    items = []
                except Exception:  # the scheduler is out of reach: the task's end will say
                    items = []
                    self._done.wait(POLL_S)
                for which, text in items:
                    if which == 0:
                        self.pid = int(text)
                    else:
                        self._write(self._out if which == STDOUT else self._err, text)
                if finished and not items:
                    break
            try:
                if lost:  # its task would wait for it for good: it is held to its worker
                    self._future.cancel()
                    raise ConnectionError(f"the worker at {self._worker} left the cluster")
                code = int(self._future.result())
            except Exception as error:  # the worker died or left, or the task failed
                self._write(self._err, f"worker lost: {type(error).__name__}: {error}")
                code = -signal.SIGKILL
            self.returncode = code
        finally:
            os.close(self._out)
            os.close(self._err)
            self._done.set()

    @staticmethod
    def _write(fd: int, line: str) -> None:
        """One line into a pipe (none once the launcher has closed its end: it has stopped)."""
        try:
            os.write(fd, (line + "\n").encode())
        except OSError:
            pass

    def poll(self) -> int | None:
        """The exit status, or None while it runs."""
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for its end; :class:`subprocess.TimeoutExpired` after ``timeout`` s."""
        if not self._done.wait(timeout):
            raise subprocess.TimeoutExpired(self._name, timeout or 0.0)
        assert self.returncode is not None
        return self.returncode

    def send_signal(self, sig: int) -> None:
        """Have its task send ``sig`` to the host."""
        if self.returncode is not None:
            return
        try:
            self._signals.put(int(sig))
        except Exception:  # the cluster is gone: the relay will see the task end
            pass

    def terminate(self) -> None:
        """SIGTERM."""
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        """SIGKILL."""
        self.send_signal(signal.SIGKILL)


class Cluster:
    """The running Dask cluster a fleet's hosts are placed on: connected at :meth:`open`,
    each host a :class:`RemoteProcess` of :meth:`spawn`, closed at :meth:`close`."""

    def __init__(self, scheduler: str) -> None:
        self.scheduler = scheduler
        #: where its workers reach this machine (:func:`address_towards`)
        self.station_host = address_towards(scheduler)
        self._context: AbstractContextManager[Client] | None = None
        self.client: Client | None = None
        self._free: dict[str, int] = {}  #: worker address → its threads no host holds

    def open(self, hosts: int) -> int:
        """Connect; the worker threads there. :class:`ClusterError` if the scheduler cannot be
        reached, has no worker, or has fewer worker threads than ``hosts`` (a host holds its
        thread while it runs)."""
        self._context = cluster_client(self.scheduler)
        self.client = self._context.__enter__()
        workers = self.client.scheduler_info().get("workers", {})
        self._free = {address: int(w.get("nthreads", 1)) for address, w in sorted(workers.items())}
        threads = sum(self._free.values())
        if threads < hosts:
            self.close()
            raise ClusterError(f"the cluster at {self.scheduler} has {threads} worker thread"
                               f"{'s' if threads != 1 else ''}: at most that many hosts, not {hosts}")
        return threads

    def spawn(self, host: HostProcess, env: Mapping[str, str]) -> RemoteProcess:
        """Start ``host`` (``python -m sitl.host``, with its vehicles' key files) on the worker
        with the most threads no host holds (a task queued behind a host would never start:
        it runs for good)."""
        assert self.client is not None, "spawn() after open()"
        worker = max(self._free, key=lambda address: self._free[address])
        self._free[worker] -= 1
        keys = {path for v in host.vehicles for path in (v.spec.world_key, v.spec.signing_key) if path is not None}
        files = {path: Path(path).read_bytes() for path in keys}
        return RemoteProcess(self.client, host.argv(), files, env, worker)

    def close(self) -> None:
        """Disconnect (the hosts have ended by then)."""
        if self._context is not None:
            context, self._context, self.client = self._context, None, None
            context.__exit__(None, None, None)
