"""The fleet launcher: plans a fleet's ports and system ids and runs its vehicle processes.

The ground station never imports the vehicles: it starts each one by its command line,
``python -m concord sitl {quad,rover} --instance=N --sysid=S ...`` (given to the fork
server, or run as a program), and talks to it only over MAVLink. This module

- plans a fleet (:class:`FleetSpec`): one :class:`VehicleSpec` per vehicle with its kind,
  instance, system id, start pose, controller and links, by the rule of
  :mod:`mission.ports` (GCS link to UDP 14550 for all, API link of instance N to
  14540 + N stepping over 14550, system id N + 1 stepping over 245), or from a mission
  file (system id = agent id, instance = the agent's index); a plan with a clash is
  refused with a :class:`FleetError` saying which. The ports are a choice
  (``gcs_port=``, ``api_ports=``): PX4's by default, from another first port, or
  ``"free"``: loopback UDP ports nobody holds, from a range below the ephemeral ports
  that depends on this process's pid (:func:`free_udp_ports`), so that a fleet runs
  beside QGroundControl, a PX4 SITL or another test run;
- runs it (:class:`Fleet`): starts every process at once — with the default command,
  forked from one :class:`ForkServer` (:mod:`sitl.forkserver`) that has imported and
  compiled the vehicle code once, so a vehicle is ready in milliseconds and the fleet
  shares those pages — waits for each one's ready line,
  drains their output so no pipe fills, and stops them all (SIGTERM, then SIGKILL after
  ``stop_timeout_s``). No vehicle outlives the launcher: on Linux each child asks the
  kernel for SIGTERM when its parent dies (``PR_SET_PDEATHSIG``, so even ``kill -9`` of the
  launcher stops the fleet; :func:`mission.vehicle_args.ask_for_death_signal`, which a
  custom ``command`` should call too), and an ``atexit`` hook stops fleets still running
  at exit. The launcher forks with no ``preexec_fn``: a fork that ran Python would also
  run the fork handlers of the caller's libraries (gRPC's, under MAVSDK, abort the child).

Example::

    from gcs.launcher import Fleet, FleetSpec

    with Fleet(FleetSpec.from_counts(quads=2, rovers=1, speedup=5.0)) as fleet:
        for v in fleet.vehicles:
            print(v.sysid, v.kind, v.api_url)  # udpin://127.0.0.1:14540 ... for MAVSDK

    spec = FleetSpec.from_counts(2, 1, gcs_port="free", api_ports="free")  # away from 14540/14550
"""

from __future__ import annotations

import atexit
import itertools
import json
import math
import os
import select
import selectors
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, replace
from pathlib import Path
from queue import SimpleQueue
from typing import TYPE_CHECKING, Literal, Union

from mission import ports
from mission.vehicle_args import PARENT_PID_ENV, VehicleArgs, format_number
from mission.vocabulary import Controller, Kind, Protocol

if TYPE_CHECKING:  # only for annotations: importing mission files pulls in numpy
    from mission.missionfile import Mission

KINDS = tuple(Kind)
CONTROLLERS = tuple(Controller)
#: The ready line a vehicle prints to stdout once its sockets are open starts with this
#: and contains the word ``ready``.
READY_PREFIX = "concord sitl "
#: Environment variable that replaces the vehicle command prefix (split like a shell
#: line), e.g. ``CONCORD_SITL_COMMAND="python -X importtime -m concord sitl"``.
COMMAND_ENV = "CONCORD_SITL_COMMAND"
DEFAULT_SPACING_M = 1.5  #: distance between neighbours of a :meth:`FleetSpec.from_counts` grid
FREE = "free"  #: a port choice: pick loopback UDP ports that are free now (:func:`free_udp_ports`)
#: A port choice for :meth:`FleetSpec.from_counts` / :meth:`FleetSpec.from_mission`: a port
#: number (the GCS port, or the first API port), or :data:`FREE`.
PortChoice = Union[int, Literal["free"]]
#: Where :func:`free_udp_ports` looks: above PX4's and QGroundControl's ports (14540..14560)
#: and below the ephemeral ports the kernel hands out to clients (Linux 32768..,
#: macOS and Windows 49152..), so a port picked here is not taken a moment later by
#: some client's socket.
FREE_PORT_RANGE = (20000, 32768)
_TAIL_LINES = 40  # lines of each vehicle's stdout and stderr kept for error messages
_MAX_PARTIAL = 1 << 16  # longest unterminated output kept, bytes


class FleetError(Exception):
    """A fleet that cannot be planned or started; ``str()`` says why, in one line
    (a start failure adds the vehicle's stderr tail on the following lines)."""


class FleetStartError(FleetError):
    """A vehicle exited or did not get ready in time; every other vehicle was stopped."""


def default_command() -> list[str]:
    """The vehicle command prefix: ``$CONCORD_SITL_COMMAND`` if set, else
    ``[sys.executable, "-m", "concord", "sitl"]`` (works without ``concord`` on PATH)."""
    override = os.environ.get(COMMAND_ENV, "").strip()
    if override:
        return shlex.split(override)
    return [sys.executable, "-m", "concord", "sitl"]


def default_fork_server_command() -> list[str]:
    """The fork server's command prefix (:mod:`sitl.forkserver`; ``--fd=N`` follows)."""
    return [sys.executable, "-m", "sitl.forkserver"]


def default_world_command() -> list[str]:
    """The world's command prefix: ``[sys.executable, "-m", "concord", "world"]``."""
    return [sys.executable, "-m", "concord", "world"]


def client_url(vehicle_url: str, style: str = "mavsdk") -> str:
    """The URL a client opens to talk to a vehicle whose link is ``vehicle_url``.

    A vehicle sending to ``udpout:HOST:PORT`` is reached by listening there:
    ``udpin://HOST:PORT`` for MAVSDK (``style="mavsdk"``), ``udpin:HOST:PORT`` for
    pymavlink's ``mavutil.mavlink_connection`` (``style="mavutil"``); a vehicle listening
    on ``udpin:HOST:PORT`` is reached by sending there (``udpout``).
    """
    scheme, host, port = ports.parse_link_url(vehicle_url)
    peer = {"udpout": "udpin", "udpin": "udpout", "udp": "udpout"}.get(scheme, scheme)
    if style == "mavsdk":
        return f"{peer}://{host}:{port}"
    if style == "mavutil":
        return f"{peer}:{host}:{port}"
    raise ValueError(f"style must be 'mavsdk' or 'mavutil', got {style!r}")


_free_port_counter = itertools.count()


def _udp_port_free(host: str, port: int) -> bool:
    """Whether a UDP socket can bind ``host:port`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_udp_ports(n: int, host: str = ports.LOOPBACK) -> list[int]:
    """``n`` distinct UDP ports on ``host`` that nobody holds right now.

    They come from :data:`FREE_PORT_RANGE`, walked from a start derived from this
    process's pid, and each call goes on where the last one stopped, so two fleets of one
    process never get the same port (until the range wraps) and two processes are
    unlikely to; every port is checked free by binding it. Nothing is held afterwards
    (a vehicle's link sends to a port, its client binds it), so a port is free when
    picked, not reserved. :class:`FleetError` if the range has fewer than ``n`` free ports.
    """
    if n <= 0:
        return []
    low, high = FREE_PORT_RANGE
    span = high - low
    start = (os.getpid() * 7919) % span
    found: list[int] = []
    for _ in range(span):
        port = low + (start + next(_free_port_counter)) % span
        if port not in found and _udp_port_free(host, port):
            found.append(port)
            if len(found) == n:
                return found
    raise FleetError(f"fewer than {n} free UDP ports on {host} in {low}..{high - 1}")


def _plan_ports(n: int, gcs_port: PortChoice, api_ports: PortChoice | None) -> tuple[str, list[str]]:
    """The vehicle side of a fleet's links for :class:`FleetSpec`: one GCS URL for all,
    and ``n`` API URLs by instance (see :meth:`FleetSpec.from_counts` for the choices)."""
    for what, choice in (("gcs_port", gcs_port), ("api_ports", api_ports)):
        ok = choice == FREE or (isinstance(choice, int) and not isinstance(choice, bool) and 0 < choice < 65536)
        if not (ok or (what == "api_ports" and choice is None)):
            raise FleetError(f"{what} must be a UDP port number or {FREE!r}, got {choice!r}")
    wanted = (gcs_port == FREE) + (n if api_ports == FREE else 0)
    picked = free_udp_ports(wanted) if wanted else []
    gcs = picked.pop(0) if gcs_port == FREE else int(gcs_port)
    if api_ports == FREE:
        api = [p for p in picked if p != gcs]
        if len(api) < n:  # the GCS port given was among those picked
            api += [p for p in free_udp_ports(2) if p != gcs][: n - len(api)]
    else:
        base = ports.API_BASE_PORT if api_ports is None else int(api_ports)
        api = [ports.api_port(i, base, gcs) for i in range(n)]
        if api and api[-1] > 65535:
            raise FleetError(f"{n} API ports from {base} do not fit below 65536")
    return ports.gcs_url(port=gcs), [f"udpout:{ports.LOOPBACK}:{p}" for p in api]


#: One vehicle process of a fleet plan: everything its command line says
#: (:class:`mission.vehicle_args.VehicleArgs`, the one type both ends use).
VehicleSpec = VehicleArgs


def plan_problems(vehicles: Sequence[VehicleSpec]) -> list[str]:
    """Everything wrong with a fleet plan, one sentence each (empty if none): too many
    vehicles, a bad or reserved system id, a duplicate system id, instance or API port,
    an API port equal to a GCS port, a bad kind, controller or speedup."""
    problems = []
    if not vehicles:
        problems.append("a fleet needs at least one vehicle")
    if len(vehicles) > ports.MAX_VEHICLES:
        problems.append(f"{len(vehicles)} vehicles: a fleet holds at most {ports.MAX_VEHICLES}")
    seen: dict[str, dict[int, int]] = {"system id": {}, "instance": {}, "API port": {}}
    gcs_ports = set()
    for v in vehicles:
        try:
            gcs_ports.add(v.gcs_port)
        except ValueError as error:
            problems.append(f"system id {v.sysid}: GCS link: {error}")
    for v in vehicles:
        who = f"system id {v.sysid}"
        if v.kind not in KINDS:
            problems.append(f"{who}: kind must be quad or rover, got {v.kind!r}")
        if v.controller not in (None, *CONTROLLERS):
            problems.append(f"{who}: controller must be ismc or lqr, got {v.controller!r}")
        if not (math.isfinite(v.speedup) and v.speedup > 0):
            problems.append(f"{who}: speedup must be a positive number, got {v.speedup!r}")
        why = ports.sysid_problem(v.sysid)
        if why:
            problems.append(f"{who}: {why}")
        if v.instance < 0:
            problems.append(f"{who}: instance must be ≥ 0, got {v.instance}")
        try:
            port = v.api_port
        except ValueError as error:
            problems.append(f"{who}: API link: {error}")
            port = None
        if port is not None and port in gcs_ports:
            problems.append(f"{who}: API port {port} is the GCS port")
        for what, key in (("system id", v.sysid), ("instance", v.instance), ("API port", port)):
            if key is None:
                continue
            if key in seen[what]:
                problems.append(f"duplicate {what} {key} (system ids {seen[what][key]} and {v.sysid})")
            else:
                seen[what][key] = v.sysid
    return problems


def grid_layout(n: int, spacing_m: float = DEFAULT_SPACING_M) -> list[tuple[float, float]]:
    """``n`` start positions (x, y) in metres on a square-ish grid centred on the arena
    origin, ``spacing_m`` apart, filled row by row from the top left."""
    if n <= 0:
        return []
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    return [
        (round((c - (cols - 1) / 2) * spacing_m, 9), round(((rows - 1) / 2 - r) * spacing_m, 9))
        for r in range(rows)
        for c in range(cols)
    ][:n]


@dataclass(frozen=True)
class WorldSpec:
    """The world of a lockstepped fleet (``concord world``): where it listens, its pace
    (``speedup`` None: as fast as the slowest participant allows), how many participants
    it holds time at 0 for, and its drop-out time-out (wall s)."""

    port: int = ports.WORLD_PORT
    speedup: float | None = 1.0
    participants: int = 0
    timeout_s: float | None = None

    @property
    def listen_url(self) -> str:
        return f"udpin:{ports.LOOPBACK}:{self.port}"

    @property
    def url(self) -> str:
        """What a participant passes as ``--world``."""
        return ports.world_url(ports.LOOPBACK, self.port)

    def argv(self) -> list[str]:
        """The arguments after ``concord world``."""
        pace = "max" if self.speedup is None else format_number(self.speedup)
        args = [f"--listen={self.listen_url}", f"--speedup={pace}", f"--participants={self.participants}",
                "--progress=0"]
        if self.timeout_s is not None:
            args.append(f"--timeout={format_number(self.timeout_s)}")
        return args


@dataclass(frozen=True)
class FleetSpec:
    """A checked fleet plan: its vehicles, in instance order, and its world if the fleet
    runs in lockstep. Construction raises :class:`FleetError` listing every problem
    :func:`plan_problems` finds."""

    vehicles: tuple[VehicleSpec, ...]
    world: WorldSpec | None = None

    def in_lockstep(self, *, speedup: float | None = 1.0, port: PortChoice = ports.WORLD_PORT,
                    extra_participants: int = 0, timeout_s: float | None = None) -> FleetSpec:
        """This plan with a world (``port`` a number or ``"free"``) that every vehicle joins;
        time starts once they and ``extra_participants`` more (a ground station) have joined."""
        chosen = free_udp_ports(1)[0] if port == FREE else int(port)
        world = WorldSpec(chosen, speedup, len(self.vehicles) + extra_participants, timeout_s)
        vehicles = [replace(v, world_url=world.url) for v in self.vehicles]
        return FleetSpec(tuple(vehicles), world)

    def __post_init__(self) -> None:
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        problems = plan_problems(self.vehicles)
        if problems:
            raise FleetError("; ".join(problems))

    def __len__(self) -> int:
        return len(self.vehicles)

    @classmethod
    def from_counts(
        cls,
        quads: int = 0,
        rovers: int = 0,
        *,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        state_dir: str | os.PathLike | None = None,
        signing_key: str | os.PathLike | None = None,
        controller: str | None = None,
        home: tuple[float, float, float] | None = None,
        spacing_m: float = DEFAULT_SPACING_M,
        gcs_port: PortChoice = ports.GCS_PORT,
        api_ports: PortChoice | None = None,
    ) -> FleetSpec:
        """``quads`` quadrotors then ``rovers`` robots, instances 0, 1, ... with the
        default system ids of :mod:`mission.ports`, laid out on a :func:`grid_layout`
        ``spacing_m`` apart, all facing +x. ``state_dir`` gets one sub-folder per vehicle
        (``vehicle-<sysid>``); ``controller`` applies to quads.

        The ports, on loopback:

        - ``gcs_port``: where every vehicle sends its GCS link (one port for the fleet,
          where a ground station listens): a number (default 14550, QGroundControl's),
          or ``"free"`` for one :func:`free_udp_ports` picks;
        - ``api_ports``: the API links, one port a vehicle: ``None`` for PX4's plan
          (14540 + N), a number B for B + N, both stepping over the GCS port, or
          ``"free"`` for ports :func:`free_udp_ports` picks (in instance order).

        ``gcs_port="free", api_ports="free"`` keeps clear of a QGroundControl, a PX4
        SITL or another fleet on this machine.
        """
        if quads < 0 or rovers < 0:
            raise FleetError(f"vehicle counts must be ≥ 0, got {quads} quads and {rovers} rovers")
        n = quads + rovers
        if n > ports.MAX_VEHICLES:
            raise FleetError(f"{n} vehicles: a fleet holds at most {ports.MAX_VEHICLES}")
        gcs_url, api_urls = _plan_ports(n, gcs_port, api_ports)
        kinds = [Kind.QUAD] * quads + [Kind.ROVER] * rovers
        vehicles = []
        for instance, (kind, (x, y)) in enumerate(zip(kinds, grid_layout(n, spacing_m))):
            sysid = ports.default_sysid(instance)
            vehicles.append(
                VehicleSpec(
                    kind=kind,
                    instance=instance,
                    sysid=sysid,
                    x_m=x,
                    y_m=y,
                    controller=controller if kind == Kind.QUAD else None,
                    gcs_url=gcs_url,
                    api_url=api_urls[instance],
                    speedup=speedup,
                    home=home,
                    params=dict(params or {}),
                    state_dir=_vehicle_dir(state_dir, sysid),
                    signing_key=os.fspath(signing_key) if signing_key is not None else None,
                )
            )
        return cls(tuple(vehicles))

    @classmethod
    def from_mission(
        cls,
        mission: Mission,
        *,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        state_dir: str | os.PathLike | None = None,
        signing_key: str | os.PathLike | None = None,
        home: tuple[float, float, float] | None = None,
        gcs_port: PortChoice = ports.GCS_PORT,
        api_ports: PortChoice | None = None,
    ) -> FleetSpec:
        """One vehicle per ``[[agents]]`` entry: system id = agent id, instance = the
        agent's index in the file, kind, start position and heading from the file; quads
        fly ISMC under protocol ``heterogeneous-ismc``, LQR under ``heterogeneous-lqr``
        (the vehicle's own default is ISMC) and their default otherwise. ``gcs_port`` and
        ``api_ports`` choose the ports as for :meth:`from_counts` (API ports by instance)."""
        if len(mission.agents) > ports.MAX_VEHICLES:
            raise FleetError(
                f"{mission.source}: {len(mission.agents)} agents: a fleet holds at most {ports.MAX_VEHICLES}"
            )
        for index, agent in enumerate(mission.agents):
            why = ports.sysid_problem(agent.id)
            if why:
                raise FleetError(f"{mission.source}: agents[{index}].id: {why}")
        controller = _MISSION_CONTROLLERS.get(mission.protocol)
        gcs_url, api_urls = _plan_ports(len(mission.agents), gcs_port, api_ports)
        vehicles = [
            VehicleSpec(
                kind=agent.kind,
                instance=index,
                sysid=agent.id,
                x_m=agent.x,
                y_m=agent.y,
                heading_rad=agent.heading_rad,
                controller=controller if agent.kind == Kind.QUAD else None,
                gcs_url=gcs_url,
                api_url=api_urls[index],
                speedup=speedup,
                home=home,
                params=dict(params or {}),
                state_dir=_vehicle_dir(state_dir, agent.id),
                signing_key=os.fspath(signing_key) if signing_key is not None else None,
            )
            for index, agent in enumerate(mission.agents)
        ]
        return cls(tuple(vehicles))


#: The quadrotor flight controller each protocol's chapter flies (Ch. 5 LQR, Ch. 6 ISMC).
_MISSION_CONTROLLERS = {Protocol.HETEROGENEOUS_LQR: Controller.LQR, Protocol.HETEROGENEOUS_ISMC: Controller.ISMC}


def _vehicle_dir(state_dir: str | os.PathLike | None, sysid: int) -> str | None:
    """A vehicle's own state folder under the fleet's, or ``None``."""
    return None if state_dir is None else os.path.join(os.fspath(state_dir), f"vehicle-{sysid}")


# --- running ----------------------------------------------------------------------


class ChildProcess:
    """A process the launcher started: its pipes' last lines, its ready line, its exit."""

    ready_prefix = ""  #: a stdout line that starts so and says ``ready`` is its ready line

    def __init__(self) -> None:
        self.process: subprocess.Popen | None = None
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

    def describe(self) -> str:
        """``system id 3 (rover, instance 2, pid 1234)``, for messages."""
        return f"system id {self.sysid} ({self.kind}, instance {self.instance}, pid {self.pid})"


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

    def __init__(self, server: ForkServer, pid: int, stdout, stderr) -> None:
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
        while self.poll() is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(f"vehicle pid {self.pid}", timeout)
            self._server.pump(0.05 if left is None else min(left, 0.05))
        return self.returncode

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
        self.sock = ours
        self.started_at = time.monotonic()
        try:
            self.process = subprocess.Popen(
                [*command, f"--fd={theirs.fileno()}"], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE, env=dict(env), process_group=0, close_fds=True,
                pass_fds=(theirs.fileno(),))
        finally:
            theirs.close()
        self.open_streams = 1
        os.set_blocking(self.process.stderr.fileno(), False)
        ready, _, _ = select.select([ours], [], [], timeout_s)
        message = self._receive() if ready else None
        if not message or not message.get("ready"):
            try:
                exited = self.process.wait(1.0) if message is None else None  # its end of the socket closed
            except subprocess.TimeoutExpired:
                exited = None
            self.process.kill()
            self.process.wait()
            os.set_blocking(self.process.stderr.fileno(), True)
            self.stderr.extend(self.process.stderr.read().decode("utf-8", "replace").splitlines())
            what = (f"exited with status {exited} before it had loaded" if exited is not None
                    else f"did not load within {timeout_s:g} s")
            tail = f"; its stderr ends: {self.stderr_tail(3)}" if self.stderr else ""
            raise OSError(f"the fork server ({shlex.join(command)}) {what}{tail}")
        self.ready_at = time.monotonic()

    def spawn(self, argv: Sequence[str]) -> ForkedProcess:
        """Fork a vehicle running ``concord sitl ARGV``; its stdout and stderr are pipes to us."""
        out_r, out_w = os.pipe()
        err_r, err_w = os.pipe()
        ident = next(self._ids)
        try:
            with self._lock:
                socket.send_fds(self.sock, [json.dumps({"spawn": ident, "argv": list(argv)}).encode()],
                                [out_w, err_w])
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


class _Spawner:
    """One long-lived thread that forks every vehicle process.

    Linux's ``PR_SET_PDEATHSIG`` fires when the *thread* that forked a child ends, not
    the process; forking from a thread that lives as long as the launcher keeps a fleet
    started from a short-lived worker thread (a Textual worker, say) from being killed
    when that worker returns.
    """

    def __init__(self) -> None:
        self._queue: SimpleQueue = SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def thread(self) -> threading.Thread | None:
        """The spawner thread, once started."""
        return self._thread

    def call(self, fn: Callable[[], object]) -> object:
        """Run ``fn`` on the spawner thread and return its result (or raise its error)."""
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._loop, name="concord-spawner", daemon=True)
                self._thread.start()
        future: Future = Future()
        self._queue.put((fn, future))
        return future.result()

    def _loop(self) -> None:
        while True:
            fn, future = self._queue.get()
            try:
                future.set_result(fn())
            except BaseException as error:  # handed to the caller
                future.set_exception(error)


_SPAWNER = _Spawner()


_RUNNING: weakref.WeakSet[Fleet] = weakref.WeakSet()


@atexit.register
def _stop_running_fleets() -> None:
    """Stop every fleet still running when the interpreter exits."""
    for fleet in list(_RUNNING):
        fleet.stop()


def child_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment a vehicle runs in: ``base`` (default ``os.environ``) without
    ``PYTHONDONTWRITEBYTECODE``, so each vehicle writes and reuses its ``.pyc`` files."""
    env = dict(os.environ if base is None else base)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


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
        Called (from the fleet's reader thread) with each vehicle that exits on its own
        after the fleet was ready; the others keep running.
    env
        Extra environment variables for the vehicles (on top of :func:`child_environment`).
    fork_server
        Fork the vehicles from one :class:`ForkServer` that has imported and compiled what
        they run, instead of starting each one's interpreter (they are ready in
        milliseconds and share those pages). Default: with the default command on Linux.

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
        on_exit: Callable[[VehicleProcess], None] | None = None,
        env: Mapping[str, str] | None = None,
        world_command: Sequence[str] | None = None,
        fork_server: bool | None = None,
    ) -> None:
        self.spec = spec
        if fork_server is None:
            fork_server = command is None and not os.environ.get(COMMAND_ENV, "").strip() and _can_fork()
        self.command = list(command) if command is not None else default_command()
        #: the fork server the vehicles come from (made at :meth:`start`), if forked
        self.fork_server: ForkServer | None = ForkServer() if fork_server else None
        #: the world's program prefix (``python -m concord world``), for a plan in lockstep
        self.world_command = list(world_command) if world_command is not None else default_world_command()
        self.ready_timeout_s = ready_timeout_s if ready_timeout_s is not None else default_ready_timeout_s(len(spec))
        self.stop_timeout_s = stop_timeout_s
        self.on_exit = on_exit
        self.env = dict(env or {})
        self.vehicles = [VehicleProcess(v) for v in spec.vehicles]  #: in plan order
        #: the world the vehicles run in lockstep with (None: they free-run)
        self.world = WorldProcess(spec.world) if spec.world is not None else None
        self._children: list[ChildProcess] = ([self.world] if self.world else []) + list(self.vehicles)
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
            _SPAWNER.call(lambda: self._spawn_all(env))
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

    def _spawn_all(self, env: dict[str, str]) -> None:
        """Fork every vehicle (on the spawner thread) and register its pipes."""
        self._selector = selectors.DefaultSelector()
        server = self.fork_server
        if server is not None:
            server.start(default_fork_server_command(), env, self.ready_timeout_s)
            self._selector.register(server.process.stderr, selectors.EVENT_READ, (server, server.stderr, bytearray()))
        for v in self._children:
            v.started_at = time.monotonic()
            if server is not None and v is not self.world:
                v.process = server.spawn(v.spec.argv())
                for stream, lines in ((v.process.stdout, v.stdout), (v.process.stderr, v.stderr)):
                    os.set_blocking(stream.fileno(), False)
                    self._selector.register(stream, selectors.EVENT_READ, (v, lines, bytearray()))
                continue
            program = self.world_command if v is self.world else self.command
            v.process = subprocess.Popen(
                [*program, *v.spec.argv()],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                process_group=0,  # a terminal's Ctrl-C reaches the launcher, which stops them
                close_fds=True,
            )
            for stream, lines in ((v.process.stdout, v.stdout), (v.process.stderr, v.stderr)):
                os.set_blocking(stream.fileno(), False)
                self._selector.register(stream, selectors.EVENT_READ, (v, lines, bytearray()))

    def _wait_ready(self, deadline: float) -> None:
        """Block until every vehicle is ready; raise FleetStartError on an exit or the deadline."""
        with self._changed:
            while True:
                now = time.monotonic()
                for v in self._children:
                    if v._finished(now):  # its stderr has been read: the message can show it
                        code = v.returncode
                        when = "right after it was ready" if v.ready_line else "before it was ready"
                        raise FleetStartError(_failure(v, f"exited with status {code} {when}", self.command))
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
                    if lines is v.stdout and v.ready_line is None and v.is_ready_line(line):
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
        if self._started and threading.current_thread() is not _SPAWNER.thread:
            _SPAWNER.call(lambda: None)  # a spawn interrupted by Ctrl-C has finished forking
        started = [v for v in self._children if v.process is not None]
        for v in started:
            _signal(v.process, signal.SIGTERM)
        deadline = time.monotonic() + self.stop_timeout_s
        for v in started:
            try:
                v.process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for v in started:
            if v.process.poll() is None:
                _signal(v.process, signal.SIGKILL)
        for v in started:
            try:
                v.process.wait(5.0)
            except subprocess.TimeoutExpired:  # unkillable (D state): nothing more to do
                pass
        if self.fork_server is not None:  # after its children: it reports their ends
            self.fork_server.close(self.stop_timeout_s)
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(2.0)
        if self.fork_server is not None and self.fork_server.process is not None:
            started.append(self.fork_server)
        for v in started:
            for stream in (v.process.stdout, v.process.stderr):
                try:
                    if stream is not None:
                        stream.close()
                except OSError:
                    pass
        if self._selector is not None:
            self._selector.close()
        self._stopped = True
        _RUNNING.discard(self)


def _can_fork() -> bool:
    """Whether vehicles can come from a fork server here (Linux: fork and SCM_RIGHTS)."""
    return sys.platform.startswith("linux") and hasattr(socket, "send_fds") and hasattr(socket, "SOCK_SEQPACKET")


def _signal(process: subprocess.Popen, sig: int) -> None:
    """Send ``sig`` to ``process`` unless it has already been reaped."""
    try:
        process.send_signal(sig)
    except (ProcessLookupError, OSError):
        pass


def _failure(v: ChildProcess, what: str, command: Sequence[str]) -> str:
    """A start failure's message: which vehicle, what happened, its command and stderr tail."""
    tail = v.stderr_tail()
    text = f"{'vehicle ' if isinstance(v, VehicleProcess) else ''}{v.describe()} {what}"
    text += f"\n  command: {shlex.join([*command, *v.spec.argv()])}"
    if tail:
        text += "\n  its stderr ends:\n" + "\n".join(f"    {line}" for line in tail.splitlines())
    else:
        text += "\n  (nothing on its stderr)"
    return text


def start_fleet(spec: FleetSpec, **kwargs) -> Fleet:
    """Start ``spec`` as a :class:`Fleet` (keyword arguments as for Fleet) and return it."""
    return Fleet(spec, **kwargs).start()


def endpoint_table(vehicles: Iterable[VehicleProcess]) -> list[str]:
    """The endpoint table ``concord fleet up`` prints: one header and one line a vehicle."""
    rows = [f"{'sysid':>5}  {'kind':5}  {'start x, y (m), heading':24}  {'MAVSDK / API':26}  {'GCS':22}  pid"]
    for v in vehicles:
        s = v.spec
        start = f"{s.x_m:6.2f}, {s.y_m:6.2f}, {math.degrees(s.heading_rad):5.0f}°"
        rows.append(f"{v.sysid:>5}  {v.kind:5}  {start:24}  {v.api_url:26}  {v.gcs_url:22}  {v.pid}")
    return rows


__all__ = [
    "COMMAND_ENV",
    "Fleet",
    "FleetError",
    "FleetSpec",
    "FleetStartError",
    "ForkServer",
    "FREE",
    "FREE_PORT_RANGE",
    "PortChoice",
    "VehicleProcess",
    "VehicleSpec",
    "child_environment",
    "client_url",
    "default_command",
    "default_ready_timeout_s",
    "endpoint_table",
    "free_udp_ports",
    "grid_layout",
    "plan_problems",
    "start_fleet",
]
