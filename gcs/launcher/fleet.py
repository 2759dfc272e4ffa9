"""Running a fleet (:class:`Fleet`): every process started at once (forked from the fork
server with the default command), their ready lines awaited, their output drained, and
every one stopped at the end, at an exception, and at the interpreter's exit; the run's
keys written for them in a private folder while they run (:class:`mission.wire.keys.KeyFolder`)."""

from __future__ import annotations

import atexit
import os
import selectors
import shlex
import signal
import subprocess
import threading
import time
import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path

from gcs.launcher.placement import cut_into_hosts
from gcs.launcher.plan import (
    _MAX_PARTIAL,
    COMMAND_ENV,
    FleetError,
    FleetSpec,
    FleetStartError,
    PortTaken,
    default_command,
    default_fork_server_command,
    default_host_command,
    default_world_command,
)
from gcs.launcher.processes import ForkServer, HostProcess, ProcessHandle, VehicleProcess, WorldProcess, _signal
from gcs.launcher.remote import Cluster, ClusterError
from gcs.launcher.spawner import SPAWNER, can_fork, child_environment
from mission.wire.keys import SIGNING_KEY_NAME, WORLD_KEY_NAME, KeyFolder, fresh_key
from mission.wire.ports import LOOPBACK
from mission.wire.vehicle_args import PARENT_PID_ENV


class WorldPortTaken(FleetStartError, PortTaken):
    """The world could not listen: its port was taken by the time it started (exit 2)."""


_RUNNING: weakref.WeakSet[Fleet] = weakref.WeakSet()


@atexit.register
def _stop_running_fleets() -> None:
    """Stop every fleet still running when the interpreter exits."""
    for fleet in list(_RUNNING):
        fleet.stop()


def default_ready_timeout_s(n: int) -> float:
    """How long a fleet of ``n`` vehicles may take to get ready by default, s: room for
    every process's imports on a small machine (they start at once and share the CPUs)."""
    return 20.0 + 1.0 * n


class Fleet:
    """The processes of a :class:`FleetSpec`, started together and stopped together.

    Parameters
    ----------
    spec
        The plan.
    command
        The program prefix before each :meth:`VehicleSpec.argv`; default
        :func:`default_command` (``python -m concord sitl``). Tests pass a fake vehicle.
    ready_timeout_s
        How long :meth:`start` waits for every ready line (default
        :func:`default_ready_timeout_s`).
    stop_timeout_s
        How long :meth:`stop` waits after SIGTERM before it sends SIGKILL.
    on_exit
        Called (from the fleet's reader thread) with each vehicle (or the world) that
        exits on its own after the fleet was ready; the others keep running.
    env
        Extra environment variables for the vehicles (on top of :func:`child_environment`).
    fork_server
        Fork the vehicles from one :class:`ForkServer` that has imported and compiled what
        they run, instead of starting each one's interpreter (they are ready in
        milliseconds and share those pages). Default: with the default command on Linux.
    signing_key
        A MAVLink 2 signing key made for this run: written to the run's key folder and
        given to every vehicle (over what the plan says); None: the plan's key files.
    hosts
        Run the vehicles in this many processes (:mod:`sitl.host`; the plan's order cut
        into runs of even work, :func:`~gcs.launcher.placement.cut_into_hosts`), each
        vehicle still its own MAVLink system with its own sockets; None (the default):
        one process per vehicle. Only with the default command.
    scheduler
        Place the hosts on the workers of the running Dask cluster whose scheduler is at
        this address (:mod:`gcs.launcher.remote`); the world stays here. Every vehicle is
        then in a host: ``hosts`` of them, by default one on each worker thread.

    A fleet in lockstep gets a fresh world key (:attr:`world_key`) that the world and every
    vehicle are given, and that a ground station joining the world needs; the key files
    live in :attr:`keys` (a private folder, removed when the fleet stops).

    Use as a context manager (``with Fleet(spec) as fleet:`` starts, and stops on
    leaving), or call :meth:`start` and :meth:`stop`.
    """

    def __init__(
        self,
        spec: FleetSpec,
        *,
        command: Sequence[str] | None = None,
        ready_timeout_s: float | None = None,
        stop_timeout_s: float = 2.0,
        on_exit: Callable[[VehicleProcess | WorldProcess], None] | None = None,
        env: Mapping[str, str] | None = None,
        world_command: Sequence[str] | None = None,
        fork_server: bool | None = None,
        signing_key: bytes | None = None,
        hosts: int | None = None,
        scheduler: str | None = None,
    ) -> None:
        if hosts is not None and not 1 <= hosts:
            raise FleetError(f"hosts must be at least 1, got {hosts}")
        if (hosts is not None or scheduler) and (command is not None or os.environ.get(COMMAND_ENV, "").strip()):
            raise FleetError(f"hosts need the default vehicle command (not {COMMAND_ENV} or a command of one's own)")
        #: the world's key (None: no world), made for this fleet
        self.world_key: bytes | None = fresh_key() if spec.world is not None else None
        #: the run's key files, written when the fleet starts
        self.keys = KeyFolder(signing=signing_key, world=self.world_key, prefix="concord-fleet-")
        #: the running Dask cluster the hosts are placed on (None: here), and where its
        #: workers reach this machine: the world listens there and the vehicles send there
        self.cluster = Cluster(scheduler) if scheduler else None  # (ClusterError, a FleetError, if no route)
        self.station_host = self.cluster.station_host if self.cluster is not None else LOOPBACK
        self.spec = spec.reached_at(self.station_host) if self.station_host != LOOPBACK else spec
        if fork_server is None:
            fork_server = not scheduler and command is None and not os.environ.get(COMMAND_ENV, "").strip()
            fork_server = fork_server and can_fork()
        self.command = list(command) if command is not None else default_command()
        #: the fork server the vehicles come from (made at :meth:`start`), if forked
        self.fork_server: ForkServer | None = ForkServer() if fork_server else None
        #: the world's program prefix (``python -m concord world``), for a plan in lockstep
        self.world_command = list(world_command) if world_command is not None else default_world_command()
        self.ready_timeout_s = ready_timeout_s if ready_timeout_s is not None else default_ready_timeout_s(len(spec))
        self.stop_timeout_s = stop_timeout_s
        self.on_exit = on_exit
        self.env = dict(env or {})
        self.vehicles = [VehicleProcess(v) for v in self.spec.vehicles]  #: in plan order
        #: the processes that host several vehicles each (empty: one process per vehicle)
        self.hosts: list[HostProcess] = []
        if hosts and not scheduler:
            self.hosts = [HostProcess(run) for run in cut_into_hosts(self.vehicles, hosts) if len(run) > 1]
        self._hosts_wanted = hosts
        #: the world the vehicles run in lockstep with (None: they free-run)
        self.world = WorldProcess(self.spec.world) if self.spec.world is not None else None
        self._children: list[VehicleProcess | WorldProcess] = [*([self.world] if self.world else []), *self.vehicles]
        self.start_s: float | None = None  #: wall seconds from the first spawn to the last ready line
        self._changed = threading.Condition()
        self._selector: selectors.BaseSelector | None = None
        self._reader: threading.Thread | None = None
        self._started = False
        self._stopping = False
        self._stopped = False

    def __enter__(self) -> Fleet:
        if not self._started:
            self.start()
        return self

    def __exit__(self, *exc_info) -> None:
        self.stop()

    def __len__(self) -> int:
        return len(self.vehicles)

    def by_sysid(self, sysid: int) -> VehicleProcess:
        """The vehicle with this system id (KeyError if none)."""
        for v in self.vehicles:
            if v.sysid == sysid:
                return v
        raise KeyError(sysid)

    @property
    def running(self) -> list[VehicleProcess]:
        """The vehicles whose processes are still running."""
        return [v for v in self.vehicles if v.running]

    def start(self) -> Fleet:
        """Start every vehicle at once and wait until each has printed its ready line.

        Raises :class:`FleetStartError` (after stopping all the others) if a vehicle
        cannot be started, exits, or is not ready within ``ready_timeout_s``.
        """
        if self._started:
            raise RuntimeError("a Fleet starts once")
        self._started = True
        env = child_environment()
        env.update(self.env)
        env[PARENT_PID_ENV] = str(os.getpid())  # each child asks for its death signal (ask_for_death_signal)
        self._give_keys()
        for v in self.vehicles:
            if v.spec.state_dir is not None:
                try:
                    Path(v.spec.state_dir).mkdir(parents=True, exist_ok=True)
                except OSError as error:
                    raise FleetStartError(f"cannot make the state folder {v.spec.state_dir}: "
                                          f"{error.strerror or error}") from None
        _RUNNING.add(self)
        t0 = time.monotonic()
        try:
            if self.cluster is not None:  # a host on every worker thread, or as many as asked
                threads = self.cluster.open(self._hosts_wanted or 1)
                self.hosts = [HostProcess(run) for run in cut_into_hosts(self.vehicles, self._hosts_wanted or threads)]
            SPAWNER.call(lambda: self._spawn_all(env))
        except ClusterError as error:
            self.stop()
            raise FleetStartError(str(error)) from None
        except OSError as error:
            self.stop()
            raise FleetStartError(f"cannot start {shlex.join(self.command)}: {error}") from None
        except BaseException:
            self.stop()
            raise
        self._reader = threading.Thread(target=self._read, name="concord-fleet-reader", daemon=True)
        self._reader.start()
        try:
            self._wait_ready(t0 + self.ready_timeout_s)
        except BaseException:
            self.stop()
            raise
        self.start_s = time.monotonic() - t0
        return self

    def _give_keys(self) -> None:
        """Write the run's keys and put their files in the world's and the vehicles' command lines."""
        signing, world = self.keys.file(SIGNING_KEY_NAME), self.keys.file(WORLD_KEY_NAME)
        if self.world is not None:
            self.world.spec = replace(self.world.spec, key_file=world)
        for v in self.vehicles:
            v.spec = replace(v.spec, world_key=world if v.spec.world_url is not None else None,
                             signing_key=signing or v.spec.signing_key)

    def roster(self) -> dict[int, tuple[str, int] | None]:
        """The station's name for each vehicle (:meth:`FleetSpec.names`) → the address its GCS
        link sends from, as its ready line says (None if it did not say), for :meth:`gcs.link.trust.Trust.pin`."""
        names = self.spec.names()
        return {names[(v.spec.network, v.sysid)]: v.gcs_source for v in self.vehicles}

    def _spawn_all(self, env: dict[str, str]) -> None:
        """Fork every vehicle (on the spawner thread) and register its pipes."""
        self._selector = selectors.DefaultSelector()
        server = self.fork_server
        if server is not None:
            server.start(default_fork_server_command(), env, self.ready_timeout_s)
            assert server.process is not None and server.process.stderr is not None  # start() piped its stderr
            self._selector.register(server.process.stderr, selectors.EVENT_READ, (server, server.stderr, bytearray()))
        processes: list[VehicleProcess | WorldProcess | HostProcess] = [
            *([self.world] if self.world else []), *self.hosts, *(v for v in self.vehicles if v.host is None)]
        for v in processes:
            v.started_at = time.monotonic()
            hosted = v.vehicles if isinstance(v, HostProcess) else []
            for member in hosted:
                member.started_at = v.started_at
            remote = self.cluster is not None and isinstance(v, HostProcess)
            if remote or (server is not None and v is not self.world):
                forked = _spawn(v, server, self.cluster, self.env)
                v.process = forked
                for member in hosted:
                    member.process = forked
                for stream, lines in ((forked.stdout, v.stdout), (forked.stderr, v.stderr)):
                    assert stream is not None  # forked and remote processes are piped
                    os.set_blocking(stream.fileno(), False)
                    self._selector.register(stream, selectors.EVENT_READ, (v, lines, bytearray()))
                continue
            program = self.world_command if v is self.world else self.command
            argv = [*default_host_command(), *v.argv()] if isinstance(v, HostProcess) else [*program, *v.spec.argv()]
            v.process = process = subprocess.Popen(
                argv,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                process_group=0,  # a terminal's Ctrl-C reaches the launcher, which stops them
                close_fds=True,
            )
            for member in hosted:
                member.process = process
            for piped, lines in ((process.stdout, v.stdout), (process.stderr, v.stderr)):
                assert piped is not None  # stdout=PIPE, stderr=PIPE
                os.set_blocking(piped.fileno(), False)
                self._selector.register(piped, selectors.EVENT_READ, (v, lines, bytearray()))

    def _wait_ready(self, deadline: float) -> None:
        """Block until every vehicle is ready; raise FleetStartError on an exit or the deadline."""
        with self._changed:
            while True:
                now = time.monotonic()
                for v in self._children:
                    if v._finished(now):  # its stderr has been read: the message can show it
                        code = v.returncode
                        if isinstance(v, WorldProcess) and code == 2 and "cannot listen" in v.stderr_tail():
                            raise WorldPortTaken(f"the world's port {v.spec.port} on {LOOPBACK} is taken (another "
                                                 "fleet's world holds it): try --world-port free")
                        when = "right after it was ready" if v.ready_line else "before it was ready"
                        program = self.world_command if v is self.world else self.command
                        raise FleetStartError(_failure(v, f"exited with status {code} {when}", program))
                if self.world is not None and self.world.ready_line is None:
                    if deadline - time.monotonic() <= 0:
                        raise FleetStartError(_failure(self.world, f"not ready after {self.ready_timeout_s:g} s",
                                                       self.world_command))
                    self._changed.wait(0.1)
                    continue
                waiting = [v for v in self.vehicles if v.ready_line is None]
                if not waiting:
                    return
                left = deadline - time.monotonic()
                if left <= 0:
                    ids = ", ".join(str(v.sysid) for v in waiting[:20]) + (" ..." if len(waiting) > 20 else "")
                    raise FleetStartError(
                        _failure(
                            waiting[0],
                            f"not ready after {self.ready_timeout_s:g} s ({len(waiting)} of "
                            f"{len(self.vehicles)} vehicles waiting: system ids {ids})",
                            self.command,
                        )
                    )
                self._changed.wait(min(left, 0.1))

    def _read(self) -> None:
        """The reader thread: drain every child's stdout and stderr, spot ready lines,
        and notice vehicles that exit."""
        try:
            self._drain()
        finally:
            with self._changed:
                self._changed.notify_all()

    def _drain(self) -> None:
        """The reader thread's loop, until every pipe is at its end or closed."""
        selector = self._selector
        assert selector is not None  # the reader starts once _spawn_all() has made it
        last_poll = 0.0
        while selector.get_map() is not None and selector.get_map():
            try:
                events = selector.select(timeout=0.1)
            except (OSError, ValueError):  # closed under us by stop()
                break
            changed = False
            for key, _ in events:
                v, lines, partial = key.data
                try:
                    chunk = os.read(key.fd, 65536)
                except BlockingIOError:
                    continue
                except OSError:
                    chunk = b""
                if not chunk:
                    v.open_streams -= 1
                    if isinstance(v, HostProcess) and partial:
                        v.route(partial.decode("utf-8", "replace"), lines is v.stdout)
                    try:
                        selector.unregister(key.fileobj)
                    except (KeyError, ValueError, OSError):
                        pass
                    if partial:
                        lines.append(partial.decode("utf-8", "replace"))
                    changed = True
                    continue
                partial += chunk
                *complete, rest = partial.split(b"\n")
                partial[:] = rest[-_MAX_PARTIAL:]
                for raw in complete:
                    line = raw.decode("utf-8", "replace").rstrip("\r")
                    lines.append(line)
                    if isinstance(v, HostProcess):
                        changed |= v.route(line, lines is v.stdout)
                    elif lines is v.stdout and v.ready_line is None and v.is_ready_line(line):
                        v.ready_line = line
                        v.ready_at = time.monotonic()
                        changed = True
            now = time.monotonic()
            if now - last_poll >= 0.2 or changed:
                last_poll = now
                changed |= self._notice_exits()
            if changed:
                with self._changed:
                    self._changed.notify_all()
        self._notice_exits()

    def _notice_exits(self) -> bool:
        """Mark vehicles whose processes ended; tell ``on_exit`` about unexpected ones."""
        changed = False
        now = time.monotonic()
        for v in self._children:
            if v.exit_seen or v.process is None or not v._finished(now):
                continue
            v.exit_seen = True
            changed = True
            if self.on_exit is not None and not self._stopping and v.ready_line is not None:
                try:
                    self.on_exit(v)
                except Exception:  # a faulty callback must not stop the draining
                    pass
        return changed

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until every vehicle has exited (True) or ``timeout_s`` passes (False)."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        with self._changed:
            while self.running:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return False
                self._changed.wait(0.2 if left is None else min(left, 0.2))
        return True

    def stop(self) -> None:
        """Stop every vehicle: SIGTERM to all, up to ``stop_timeout_s`` for them to exit,
        then SIGKILL to any left. Safe to call more than once, from any thread."""
        if self._stopped:
            return
        self._stopping = True
        if self._started and threading.current_thread() is not SPAWNER.thread:
            SPAWNER.call(lambda: None)  # a spawn interrupted by Ctrl-C has finished forking
        started = list({id(v.process): v.process for v in self._children if v.process is not None}.values())
        for process in started:
            _signal(process, signal.SIGTERM)
            _signal(process, signal.SIGCONT)  # a stopped process (SIGSTOP, a debugger's) ends as well
        deadline = time.monotonic() + self.stop_timeout_s
        for process in started:
            try:
                process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for process in started:
            if process.poll() is None:
                _signal(process, signal.SIGKILL)
        for process in started:
            try:
                process.wait(5.0)
            except subprocess.TimeoutExpired:  # unkillable (D state): nothing more to do
                pass
        if self.fork_server is not None:  # after its children: it reports their ends
            self.fork_server.close(self.stop_timeout_s)
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(2.0)
        if self.fork_server is not None and self.fork_server.process is not None:
            started.append(self.fork_server.process)
        for process in started:
            for stream in (process.stdout, process.stderr):
                try:
                    if stream is not None:
                        stream.close()
                except OSError:
                    pass
        if self._selector is not None:
            self._selector.close()
        if self.cluster is not None:
            self.cluster.close()
        self.keys.remove()
        self._stopped = True
        _RUNNING.discard(self)


def _spawn(v: VehicleProcess | WorldProcess | HostProcess, server: ForkServer | None, cluster: Cluster | None,
           env: Mapping[str, str]) -> ProcessHandle:
    """A host on the cluster (its extra environment ``env``), or a vehicle or host forked
    from the fork server."""
    if cluster is not None and isinstance(v, HostProcess):
        return cluster.spawn(v, env)
    assert server is not None
    if isinstance(v, HostProcess):
        return server.spawn(v.argv(), "host")
    assert isinstance(v, VehicleProcess)  # the world is never forked
    return server.spawn(v.spec.argv())


def _failure(v: VehicleProcess | WorldProcess, what: str, command: Sequence[str]) -> str:
    """A start failure's message: which vehicle, what happened, its command and stderr tail."""
    tail = v.stderr_tail()
    text = f"{'vehicle ' if isinstance(v, VehicleProcess) else ''}{v.describe()} {what}"
    host = v.host if isinstance(v, VehicleProcess) else None
    if host is not None:
        text += f", in {host.describe()}"
    argv = [*default_host_command(), *host.argv()] if host is not None else [*command, *v.spec.argv()]
    text += f"\n  command: {shlex.join(argv)}"
    if tail:
        text += "\n  its stderr ends:\n" + "\n".join(f"    {line}" for line in tail.splitlines())
    else:
        text += "\n  (nothing on its stderr)"
    return text


def start_fleet(spec: FleetSpec, **kwargs) -> Fleet:
    """Start ``spec`` as a :class:`Fleet` (keyword arguments as for Fleet) and return it."""
    return Fleet(spec, **kwargs).start()
