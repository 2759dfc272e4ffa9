"""The launcher's handles on the processes it starts: a vehicle's (:class:`VehicleProcess`),
the world's (:class:`WorldProcess`) and the fork server's (:class:`ForkServer`, which forks
every vehicle from one process that has loaded their code, :mod:`sitl.forkserver`), with
their output kept and their ends seen."""

from __future__ import annotations

import itertools
import json
import math
import os
import select
import shlex
import signal
import socket
import subprocess
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import IO, Protocol

from gcs.launcher.plan import _TAIL_LINES, READY_PREFIX, VehicleSpec, WorldSpec, client_url
from mission.wire.hosts import SPAWN_REQUEST_BYTES
from mission.wire.networks import named_system
from mission.wire.vehicle_args import read_counts_line, read_gcs_source


class ProcessHandle(Protocol):
    """What the launcher needs of a process it started: a :class:`subprocess.Popen`
    (bytes pipes) or a :class:`ForkedProcess`."""

    @property
    def pid(self) -> int:
        """Its process id."""
        ...

    @property
    def stdout(self) -> IO[bytes] | None:
        """Its stdout, when piped to us."""
        ...

    @property
    def stderr(self) -> IO[bytes] | None:
        """Its stderr, when piped to us."""
        ...

    def poll(self) -> int | None:
        """The exit status, or None while it runs."""
        ...

    def wait(self, timeout: float | None = None) -> int:
        """Wait for its end (:class:`subprocess.TimeoutExpired` after ``timeout`` s); the exit status."""
        ...

    def send_signal(self, sig: int) -> None:
        """Send it ``sig``."""
        ...


class ChildProcess:
    """A process the launcher started: its pipes' last lines, its ready line, its exit."""

    ready_prefix = ""  #: a stdout line that starts so and says ``ready`` is its ready line

    def __init__(self) -> None:
        self.process: ProcessHandle | None = None
        self.ready_line: str | None = None  #: the vehicle's ready line, once printed
        self.stdout: deque[str] = deque(maxlen=_TAIL_LINES)  #: last lines of its stdout
        self.stderr: deque[str] = deque(maxlen=_TAIL_LINES)  #: last lines of its stderr
        self.started_at: float | None = None  #: monotonic time of the spawn
        self.ready_at: float | None = None  #: monotonic time of the ready line
        self.exit_seen = False  #: the fleet has noticed that the process ended
        self.open_streams = 2  #: its stdout and stderr until the reader sees their ends
        self._exited_at: float | None = None  # monotonic time its exit was first seen

    def _finished(self, now: float) -> bool:
        """Exited, and its output read to the end (or it has been gone for 1 s, in case
        a grandchild holds its pipes open)."""
        if self.returncode is None:
            return False
        if self._exited_at is None:
            self._exited_at = now
        return self.open_streams == 0 or now - self._exited_at > 1.0

    @property
    def pid(self) -> int | None:
        """Process id, once started."""
        return self.process.pid if self.process is not None else None

    @property
    def returncode(self) -> int | None:
        """Exit status (negative: killed by that signal), ``None`` while it runs."""
        return self.process.poll() if self.process is not None else None

    @property
    def running(self) -> bool:
        """Started and not yet exited."""
        return self.process is not None and self.returncode is None

    def stderr_tail(self, lines: int = 10) -> str:
        """The last ``lines`` lines it wrote to stderr."""
        return "\n".join(list(self.stderr)[-lines:])

    def is_ready_line(self, line: str) -> bool:
        """Whether a line of its stdout is its ready line."""
        return line.startswith(self.ready_prefix) and "ready" in line[len(self.ready_prefix):]

    def counts(self) -> dict | None:
        """What it said it refused in its last line (:func:`mission.wire.vehicle_args.counts_line`),
        once it has exited; None if it did not say."""
        for line in reversed(self.stdout):
            counts = read_counts_line(line)
            if counts is not None:
                return counts
        return None


class VehicleProcess(ChildProcess):
    """A running (or finished) vehicle process of a :class:`Fleet` and its endpoints.

    What a client opens for each of the vehicle's two links (the vehicle sends to both,
    so a client listens, ``udpin``):

    - API link, this vehicle's own port (``api_port``): ``api_url`` for MAVSDK
      (``udpin://127.0.0.1:14540``), ``mavutil_url`` for pymavlink (``udpin:127.0.0.1:14540``);
    - GCS link (``gcs_port``): ``gcs_mavsdk_url`` for MAVSDK (``udpin://127.0.0.1:14550``),
      ``gcs_url`` for pymavlink and MAVProxy's ``--master`` (``udpin:127.0.0.1:14550``).

    The GCS port is shared by the whole fleet: a client listening there hears every
    vehicle, and pymavlink sends what it writes to every vehicle it has heard (each
    ignores commands whose target system is not its own).
    """

    ready_prefix = READY_PREFIX

    def __init__(self, spec: VehicleSpec) -> None:
        super().__init__()
        self.spec = spec
        self.host: HostProcess | None = None  #: the process it shares with others of the fleet, if hosted

    def _finished(self, now: float) -> bool:
        return self.host._finished(now) if self.host is not None else super()._finished(now)

    def __repr__(self) -> str:
        state = "ready" if self.ready_line else "starting"
        if self.returncode is not None:
            state = f"exited {self.returncode}"
        return f"<VehicleProcess {self.kind} sysid={self.sysid} api={self.api_port} pid={self.pid} {state}>"

    @property
    def sysid(self) -> int:
        """MAVLink system id."""
        return self.spec.sysid

    @property
    def kind(self) -> str:
        """``"quad"`` or ``"rover"``."""
        return self.spec.kind

    @property
    def instance(self) -> int:
        """Instance number (the port plan's N)."""
        return self.spec.instance

    @property
    def api_port(self) -> int:
        """UDP port of its API link."""
        return self.spec.api_port

    @property
    def api_url(self) -> str:
        """MAVSDK connection URL of its API link, e.g. ``udpin://127.0.0.1:14540``."""
        return client_url(self.spec.api_url, "mavsdk")

    @property
    def mavutil_url(self) -> str:
        """pymavlink connection string of its API link, e.g. ``udpin:127.0.0.1:14540``."""
        return client_url(self.spec.api_url, "mavutil")

    @property
    def gcs_port(self) -> int:
        """UDP port of its GCS link (the fleet's, shared by every vehicle)."""
        return self.spec.gcs_port

    @property
    def gcs_url(self) -> str:
        """pymavlink connection string (and MAVProxy ``--master``) a ground station listens
        on for the GCS link, e.g. ``udpin:127.0.0.1:14550``; it hears the whole fleet."""
        return client_url(self.spec.gcs_url, "mavutil")

    @property
    def gcs_mavsdk_url(self) -> str:
        """MAVSDK connection URL of the GCS link, e.g. ``udpin://127.0.0.1:14550`` (it hears
        the whole fleet: MAVSDK 4's ``Mavsdk.get_systems()`` lists every vehicle)."""
        return client_url(self.spec.gcs_url, "mavsdk")

    @property
    def gcs_source(self) -> tuple[str, int] | None:
        """Where its GCS link sends from, as its ready line says (None: not ready, or not said)."""
        return read_gcs_source(self.ready_line) if self.ready_line else None

    def describe(self) -> str:
        """``system id 3 (rover, instance 2, pid 1234)`` (``system id 3 of network 1 (...)``
        beyond network 0), for messages."""
        network = f" of network {self.spec.network}" if self.spec.network else ""
        return f"system id {self.sysid}{network} ({self.kind}, instance {self.instance}, pid {self.pid})"


class HostProcess(ChildProcess):
    """A process that hosts several vehicles of a :class:`Fleet` (:mod:`sitl.host`). Its
    output is read once and goes on to its vehicles: a line that names a system id
    (``system S``: ready, exit and counts lines) to that vehicle, any other line to all of
    them; they share its process, so they end together."""

    ready_prefix = READY_PREFIX

    def __init__(self, vehicles: Sequence[VehicleProcess]) -> None:
        super().__init__()
        self.vehicles = list(vehicles)
        self._by_system = {(v.spec.network, v.sysid): v for v in self.vehicles}
        for v in self.vehicles:
            v.host = self

    def argv(self) -> list[str]:
        """The arguments after ``python -m sitl.host``: one ``--vehicle`` per vehicle."""
        return [a for v in self.vehicles for a in ("--vehicle", shlex.join(v.spec.argv()))]

    def describe(self) -> str:
        """``the host of system ids 1-4 (pid 1234)`` (``246-251 of network 0 and 1-4 of network 1``), for messages."""
        by: dict[int, list[int]] = {}
        for v in self.vehicles:
            by.setdefault(v.spec.network, []).append(v.sysid)
        ids = " and ".join(f"{s[0]}-{s[-1]}" + (f" of network {k}" if len(by) > 1 or k else "") for k, s in by.items())
        return f"the host of system ids {ids} (pid {self.pid})"

    def route(self, line: str, stdout: bool) -> bool:
        """Pass one line of its ``stdout`` (else stderr) on; whether it was a vehicle's
        ready line."""
        system = named_system(line)
        owner = self._by_system.get(system) if system is not None else None
        for v in [owner] if owner is not None else self.vehicles:
            (v.stdout if stdout else v.stderr).append(line)
        if stdout and owner is not None and owner.ready_line is None and owner.is_ready_line(line):
            owner.ready_line, owner.ready_at = line, time.monotonic()
            return True
        return False


class WorldProcess(ChildProcess):
    """The running world (``concord world``) of a lockstepped :class:`Fleet`."""

    ready_prefix = "concord world: "

    def __init__(self, spec: WorldSpec) -> None:
        super().__init__()
        self.spec = spec

    @property
    def url(self) -> str:
        """What a participant passes as ``--world`` (``udpout:127.0.0.1:PORT``)."""
        return self.spec.url

    def describe(self) -> str:
        """``the world (udpin:127.0.0.1:4560, pid 1234)``, for messages."""
        return f"the world ({self.spec.listen_url}, pid {self.pid})"


class ForkedProcess:
    """A vehicle a :class:`ForkServer` forked, with the part of :class:`subprocess.Popen`'s
    interface the launcher and its users need: ``pid``, ``stdout``, ``stderr``,
    ``returncode``, ``poll``, ``wait``, ``send_signal``, ``terminate``, ``kill``. It is
    the server's child, so its exit status comes from the server; should the server be
    gone first, a child no longer there counts as ended by SIGTERM
    (what the server's end sends it)."""

    def __init__(self, server: ForkServer, pid: int, stdout: IO[bytes], stderr: IO[bytes]) -> None:
        self.pid, self.stdout, self.stderr = pid, stdout, stderr
        self.returncode: int | None = None
        self._server = server

    def poll(self) -> int | None:
        """The exit status, or None while it runs."""
        if self.returncode is None:
            self._server.pump()
            if self.returncode is None and self._server.gone and not _exists(self.pid):
                self.returncode = -signal.SIGTERM
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for its end; :class:`subprocess.TimeoutExpired` after ``timeout`` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while (code := self.poll()) is None:
            left = None if deadline is None else deadline - time.monotonic()
            if timeout is not None and left is not None and left <= 0:
                raise subprocess.TimeoutExpired(f"vehicle pid {self.pid}", timeout)
            self._server.pump(0.05 if left is None else min(left, 0.05))
        return code

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` unless it has ended."""
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:  # it has just ended: its status is on the way
                pass

    def terminate(self) -> None:
        """SIGTERM."""
        self.send_signal(signal.SIGTERM)

    def kill(self) -> None:
        """SIGKILL."""
        self.send_signal(signal.SIGKILL)


def _exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class ForkServer(ChildProcess):
    """The fleet's fork server (:mod:`sitl.forkserver`): one process that has imported
    and compiled what a vehicle runs, forking each vehicle from itself (see that module
    for why and for the protocol). Made with :meth:`start` on the spawner thread; it
    ends when :meth:`close` closes its socket (or when this process dies)."""

    def __init__(self) -> None:
        super().__init__()
        self.sock: socket.socket | None = None
        self.gone = False  #: its socket is closed: no exit status will come any more
        self._forked: dict[int, ForkedProcess] = {}
        self._ended: dict[int, int] = {}  #: pid → exit status, for a child whose end came before its handle
        self._replies: deque[dict] = deque()
        self._lock = threading.RLock()
        self._ids = itertools.count()

    def describe(self) -> str:
        """``the fork server (pid 1234)``, for messages."""
        return f"the fork server (pid {self.pid})"

    def start(self, command: Sequence[str], env: Mapping[str, str], timeout_s: float) -> None:
        """Start it (stderr piped, for :meth:`Fleet._read` to drain) and wait until it has loaded."""
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        # a host of many vehicles is one long request (the default buffer holds about 400 vehicles')
        ours.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SPAWN_REQUEST_BYTES)
        self.sock = ours
        self.started_at = time.monotonic()
        try:
            self.process = process = subprocess.Popen(
                [*command, f"--fd={theirs.fileno()}"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE, env=dict(env), process_group=0, close_fds=True,
                pass_fds=(theirs.fileno(),))
        finally:
            theirs.close()
        stderr = process.stderr
        assert stderr is not None  # stderr=subprocess.PIPE
        self.open_streams = 1
        os.set_blocking(stderr.fileno(), False)
        ready, _, _ = select.select([ours], [], [], timeout_s)
        message = self._receive() if ready else None
        if not message or not message.get("ready"):
            try:
                exited = process.wait(1.0) if message is None else None  # its end of the socket closed
            except subprocess.TimeoutExpired:
                exited = None
            process.kill()
            process.wait()
            os.set_blocking(stderr.fileno(), True)
            self.stderr.extend(stderr.read().decode("utf-8", "replace").splitlines())
            what = (f"exited with status {exited} before it had loaded" if exited is not None
                    else f"did not load within {timeout_s:g} s")
            tail = f"; its stderr ends: {self.stderr_tail(3)}" if self.stderr else ""
            raise OSError(f"the fork server ({shlex.join(command)}) {what}{tail}")
        self.ready_at = time.monotonic()

    def spawn(self, argv: Sequence[str], program: str = "sitl") -> ForkedProcess:
        """Fork a vehicle running ``concord sitl ARGV`` (``program`` ``"host"``: a host,
        ``python -m sitl.host ARGV``); its stdout and stderr are pipes to us."""
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        ident = next(self._ids)
        assert self.sock is not None, "spawn() comes after start()"
        try:
            with self._lock:
                request = {"spawn": ident, "argv": list(argv), "program": program}
                socket.send_fds(self.sock, [json.dumps(request).encode()], [out_w, err_w])
        finally:
            os.close(out_w)
            os.close(err_w)
        deadline = time.monotonic() + 10.0
        while True:
            reply = self._reply(ident)
            if reply is not None:
                break
            if self.gone or time.monotonic() > deadline:
                os.close(out_r)
                os.close(err_r)
                raise OSError("the fork server did not answer")
            self.pump(0.05)
        if "pid" not in reply:
            os.close(out_r)
            os.close(err_r)
            raise OSError(f"the fork server could not fork: {reply.get('error')}")
        child = ForkedProcess(self, int(reply["pid"]), open(out_r, "rb", buffering=0), open(err_r, "rb", buffering=0))
        with self._lock:
            child.returncode = self._ended.pop(child.pid, None)  # a vehicle that failed at once
            if child.returncode is None:
                self._forked[child.pid] = child
        return child

    def _reply(self, ident: int) -> dict | None:
        with self._lock:
            for reply in self._replies:
                if reply.get("spawned") == ident:
                    self._replies.remove(reply)
                    return reply
        return None

    def _receive(self) -> dict | None:
        """One message, or None at the socket's end."""
        assert self.sock is not None  # called from start() once it is made, and pump() checks
        try:
            data = self.sock.recv(1 << 16)
        except (BlockingIOError, InterruptedError):
            return {}
        except OSError:
            data = b""
        if not data:
            self.gone = True
            return None
        try:
            return json.loads(data)
        except ValueError:
            return {}

    def pump(self, timeout_s: float = 0.0) -> None:
        """Take in what the server said (children's ends, answers), waiting at most ``timeout_s``."""
        with self._lock:
            if self.gone or self.sock is None:
                return
            ready, _, _ = select.select([self.sock], [], [], timeout_s)
            while ready:
                message = self._receive()
                if message is None:
                    return
                if "exited" in message:
                    pid, status = int(message["exited"]), int(message["status"])
                    child = self._forked.pop(pid, None)
                    if child is not None:
                        child.returncode = status
                    else:  # read in the same pump as its answer, before spawn() made its handle
                        self._ended[pid] = status
                elif "spawned" in message:
                    self._replies.append(message)
                ready, _, _ = select.select([self.sock], [], [], 0)

    def close(self, timeout_s: float) -> None:
        """Close its socket, so it ends, and wait for it (SIGKILL after ``timeout_s``)."""
        with self._lock:
            if self.sock is not None:
                self.sock.close()
            self.gone = True
        if self.process is None:
            return
        try:
            self.process.wait(timeout_s)
        except subprocess.TimeoutExpired:
            _signal(self.process, signal.SIGKILL)
            try:
                self.process.wait(5.0)
            except subprocess.TimeoutExpired:
                pass


def _signal(process: ProcessHandle, sig: int) -> None:
    """Send ``sig`` to ``process`` unless it has already been reaped."""
    try:
        process.send_signal(sig)
    except (ProcessLookupError, OSError):
        pass


def endpoint_table(vehicles: Iterable[VehicleProcess]) -> list[str]:
    """The endpoint table ``concord fleet up`` prints: one header and one line a vehicle."""
    vehicles = list(vehicles)
    networks = any(v.spec.network for v in vehicles)  # then a column names each one's MAVLink network
    rows = [("  net" if networks else "") +
            f"{'sysid':>5}  {'kind':5}  {'start x, y (m), heading':24}  {'MAVSDK / API':26}  {'GCS':22}  pid"]
    for v in vehicles:
        s = v.spec
        start = f"{s.x_m:6.2f}, {s.y_m:6.2f}, {math.degrees(s.heading_rad):5.0f}°"
        rows.append((f"{s.network:>5}" if networks else "") +
                    f"{v.sysid:>5}  {v.kind:5}  {start:24}  {v.api_url:26}  {v.gcs_url:22}  {v.pid}")
    return rows
