"""Planning a fleet: its ports, system ids, start poses and command lines, checked.

:class:`FleetSpec` (one :class:`VehicleSpec` per vehicle, and the world's
:class:`WorldSpec` in lockstep) by the rule of :mod:`mission.wire.ports`, from counts or from a
mission file; the port choices (PX4's, from another first port, or ``"free"``: loopback
UDP ports nobody holds, :func:`free_udp_ports`); the problems that refuse a plan
(:func:`plan_problems`)."""

from __future__ import annotations

import math
import os
import shlex
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from gcs.launcher.portplan import (  # noqa: F401 (FleetError, PortChoice, ... are the plan's words too)
    FREE,
    FREE_PORT_RANGE,
    FleetError,
    FleetStartError,
    PortChoice,
    PortTaken,
    check_port_free,
    free_udp_ports,
    plan_ports,
)
from mission.vocabulary import ApiAccess, Controller, Kind
from mission.wire import ports
from mission.wire.networks import MAX_FLEET, NETWORK_SIZE, address
from mission.wire.vehicle_args import VehicleArgs, format_number

if TYPE_CHECKING:  # only for annotations: importing mission files pulls in numpy
    from mission.files.missionfile import Mission

KINDS = tuple(Kind)
CONTROLLERS = tuple(Controller)
#: The ready line a vehicle prints to stdout once its sockets are open starts with this
#: and contains the word ``ready``.
READY_PREFIX = "concord sitl "
#: Environment variable that replaces the vehicle command prefix (split like a shell
#: line), e.g. ``CONCORD_SITL_COMMAND="python -X importtime -m concord sitl"``.
COMMAND_ENV = "CONCORD_SITL_COMMAND"
DEFAULT_SPACING_M = 1.5  #: distance between neighbours of a :meth:`FleetSpec.from_counts` grid
#: What a fleet's GCS links send the ground station in all at most, bytes a simulated second
#: (each vehicle's ``MAV_0_RATE``, PX4's data-rate limit): what one station takes in beside
#: its app in about half a core at 1x, some 5 frames/s a vehicle at 1000 (a vehicle's default
#: streams are 2.6 kB/s, about 55 frames). A fleet of up to 77 runs at full rates.
FLEET_GCS_BYTES_S = 200_000
FULL_TELEMETRY_FLEET = 50  #: a fleet of this many or fewer is planned with no MAV_0_RATE at all
_TAIL_LINES = 40  # lines of each vehicle's stdout and stderr kept for error messages
_MAX_PARTIAL = 1 << 16  # longest unterminated output kept, bytes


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


def default_host_command() -> list[str]:
    """A host's command prefix (:mod:`sitl.host`; ``--vehicle ARGS`` follow for each vehicle)."""
    return [sys.executable, "-m", "sitl.host"]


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


#: One vehicle process of a fleet plan: everything its command line says
#: (:class:`mission.wire.vehicle_args.VehicleArgs`, the one type both ends use).
VehicleSpec = VehicleArgs


def plan_problems(vehicles: Sequence[VehicleSpec]) -> list[str]:
    """Everything wrong with a fleet plan, one sentence each (empty if none): too many
    vehicles, a bad or reserved system id, a duplicate system id, instance or API port,
    an API port equal to a GCS port, a bad kind, controller or speedup."""
    problems = []
    if not vehicles:
        problems.append("a fleet needs at least one vehicle")
    if len(vehicles) > MAX_FLEET:
        problems.append(f"{len(vehicles)} vehicles: a fleet holds at most {MAX_FLEET}")
    seen: dict[str, dict[object, int]] = {"system id": {}, "instance": {}, "API port": {}}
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
        for what, key in (("system id", (v.network, v.sysid)), ("instance", v.instance), ("API port", port)):
            if key is None:
                continue
            if key in seen[what]:
                shown = f"system id {v.sysid}" + (f" on network {v.network}" if v.network else "") \
                    if what == "system id" else f"{what} {key}"
                problems.append(f"duplicate {shown} (instances {seen[what][key]} and {v.instance})")
            else:
                seen[what][key] = v.instance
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
    it holds time at 0 for, its drop-out time-out (wall s) and its key file (the
    launcher's :class:`~mission.wire.keys.KeyFolder` fills it in when it starts the fleet)."""

    port: int = ports.WORLD_PORT
    speedup: float | None = 1.0
    participants: int = 0
    timeout_s: float | None = None
    key_file: str | None = None
    host: str = ports.LOOPBACK  #: the address it listens on (another for participants on other machines)

    @property
    def listen_url(self) -> str:
        return f"udpin:{self.host}:{self.port}"

    @property
    def url(self) -> str:
        """What a participant passes as ``--world``."""
        return ports.world_url(self.host, self.port)

    def argv(self) -> list[str]:
        """The arguments after ``concord world``."""
        pace = "max" if self.speedup is None else format_number(self.speedup)
        args = [f"--listen={self.listen_url}", f"--speedup={pace}", f"--participants={self.participants}",
                "--progress=0"]
        if self.timeout_s is not None:
            args.append(f"--timeout={format_number(self.timeout_s)}")
        if self.key_file is not None:
            args.append(f"--world-key={self.key_file}")
        return args


@dataclass(frozen=True)
class FleetSpec:
    """A checked fleet plan: its vehicles, in instance order, and its world if the fleet
    runs in lockstep. Construction raises :class:`FleetError` listing every problem
    :func:`plan_problems` finds."""

    vehicles: tuple[VehicleSpec, ...]
    world: WorldSpec | None = None
    #: the ground station's name for each vehicle, in vehicle order: a mission's agent ids.
    #: Empty: each one's system id in a fleet of one network, its instance + 1 in a larger one.
    agents: tuple[int, ...] = ()

    def names(self) -> dict[tuple[int, int], int]:
        """(network, system id) → the station's name for that vehicle (``ids`` of :class:`gcs.link.GcsLink`)."""
        split = any(v.network for v in self.vehicles)
        names = self.agents or tuple(v.instance + 1 if split else v.sysid for v in self.vehicles)
        return {(v.network, v.sysid): name for v, name in zip(self.vehicles, names)}

    @property
    def gcs_urls(self) -> list[str]:
        """Where the station listens: network k's vehicles' GCS URL k-th."""
        by_network = {v.network: v.gcs_url for v in self.vehicles}
        return [by_network[k] for k in sorted(by_network)]

    def in_lockstep(self, *, speedup: float | None = 1.0, port: PortChoice = ports.WORLD_PORT,
                    extra_participants: int = 0, timeout_s: float | None = None) -> FleetSpec:
        """This plan with a world (``port`` a number or ``"free"``) that every vehicle joins;
        time starts once they and ``extra_participants`` more (a ground station) have joined.
        :class:`PortTaken` if the port is held by another process now."""
        if port == FREE:  # (not a port of the plan's, which nobody binds until its vehicles start)
            planned = {v.gcs_port for v in self.vehicles} | {v.api_port for v in self.vehicles}
            chosen = next(p for p in iter(lambda: free_udp_ports(1)[0], None) if p not in planned)
        else:
            chosen = int(port)
            check_port_free(chosen, "the world's", "--world-port")
        world = WorldSpec(chosen, speedup, len(self.vehicles) + extra_participants, timeout_s)
        vehicles = [replace(v, world_url=world.url) for v in self.vehicles]
        return FleetSpec(tuple(vehicles), world, self.agents)

    def reached_at(self, host: str) -> FleetSpec:
        """This plan for vehicles on other machines, which reach this one at ``host``: the
        world listens there, and every vehicle sends its GCS and world links there (its API
        link stays on its own machine's loopback, where its MAVSDK client runs)."""
        world = replace(self.world, host=host) if self.world is not None else None
        vehicles = [replace(v, gcs_url=ports.gcs_url(host, v.gcs_port),
                            world_url=world.url if world is not None else v.world_url) for v in self.vehicles]
        return FleetSpec(tuple(vehicles), world, self.agents)

    def __post_init__(self) -> None:
        object.__setattr__(self, "vehicles", tuple(self.vehicles))
        object.__setattr__(self, "agents", tuple(self.agents))
        problems = plan_problems(self.vehicles)
        if self.agents and (len(self.agents) != len(self.vehicles) or len(set(self.agents)) != len(self.agents)):
            problems.append(f"{len(self.agents)} agent ids for {len(self.vehicles)} vehicles, or some the same")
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
        params_by_kind: Mapping[str, Mapping[str, float]] | None = None,
        state_dir: str | os.PathLike | None = None,
        signing_key: str | os.PathLike | None = None,
        controller: str | None = None,
        home: tuple[float, float, float] | None = None,
        spacing_m: float = DEFAULT_SPACING_M,
        gcs_port: PortChoice = ports.GCS_PORT,
        api_ports: PortChoice | None = None,
        api_access: ApiAccess | None = None,
    ) -> FleetSpec:
        """``quads`` quadrotors then ``rovers`` robots, instances 0, 1, ... with the
        default system ids of :mod:`mission.wire.ports` (beyond 250 vehicles, on networks
        of 250: :func:`mission.wire.networks.address`), laid out on a :func:`grid_layout`
        ``spacing_m`` apart, all facing +x. ``state_dir`` gets one sub-folder per vehicle
        (``vehicle-<sysid>``); ``controller`` applies to quads. ``params`` go to every
        vehicle, ``params_by_kind`` (``{"quad": {...}, "rover": {...}}``) to the vehicles
        of one kind, over ``params`` (:func:`kind_params`).

        The ports, on loopback:

        - ``gcs_port``: where every vehicle sends its GCS link (one port P for the fleet,
          where a ground station listens; beyond 250 vehicles network k's port P + k):
          a number (default 14550, QGroundControl's), or ``"free"`` for one
          :func:`free_udp_ports` picks (a free run of them for several networks);
        - ``api_ports``: the API links, one port a vehicle: ``None`` for PX4's plan
          (14540 + N), a number B for B + N, both stepping over the GCS port, or
          ``"free"`` for ports :func:`free_udp_ports` picks (in instance order).

        A fleet of more than 50 shares :data:`FLEET_GCS_BYTES_S` of telemetry
        (:func:`telemetry_budget`). ``gcs_port="free", api_ports="free"`` keeps clear of a QGroundControl, a PX4
        SITL or another fleet on this machine. ``api_access``: what the API links take
        unsigned (:class:`~mission.vocabulary.ApiAccess`; None: the vehicle's default).
        """
        if quads < 0 or rovers < 0:
            raise FleetError(f"vehicle counts must be ≥ 0, got {quads} quads and {rovers} rovers")
        n = quads + rovers
        if n > MAX_FLEET:
            raise FleetError(f"{n} vehicles: a fleet holds at most {MAX_FLEET}")
        gcs_urls, api_urls = plan_ports(n, gcs_port, api_ports)
        by_kind = kind_params(telemetry_budget(n, params), params_by_kind)
        kinds = [Kind.QUAD] * quads + [Kind.ROVER] * rovers
        vehicles = []
        for instance, (kind, (x, y)) in enumerate(zip(kinds, grid_layout(n, spacing_m))):
            network, sysid = address(instance)  # (0, ports.default_sysid(instance)) in the first 250
            vehicles.append(
                VehicleSpec(
                    kind=kind,
                    instance=instance,
                    sysid=sysid,
                    network=network,
                    x_m=x,
                    y_m=y,
                    # a str that names no Controller is refused by plan_problems() when the spec is made
                    controller=controller if kind == Kind.QUAD else None,  # type: ignore[arg-type]
                    gcs_url=gcs_urls[network],
                    api_url=api_urls[instance],
                    speedup=speedup,
                    home=home,
                    params=dict(by_kind[kind]),
                    state_dir=_vehicle_dir(state_dir, sysid, network),
                    signing_key=os.fspath(signing_key) if signing_key is not None else None,
                    api_access=api_access,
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
        params_by_kind: Mapping[str, Mapping[str, float]] | None = None,
        state_dir: str | os.PathLike | None = None,
        signing_key: str | os.PathLike | None = None,
        home: tuple[float, float, float] | None = None,
        gcs_port: PortChoice = ports.GCS_PORT,
        api_ports: PortChoice | None = None,
        api_access: ApiAccess | None = None,
    ) -> FleetSpec:
        """One vehicle per ``[[agents]]`` entry: system id = agent id (for more than 250
        agents: the network and system id :func:`~mission.wire.networks.address` gives its
        index, and the ground station names it by its agent id), instance = the
        agent's index in the file, kind, start position and heading from the file; quads
        fly the protocol's flight controller if it names one (its ``controller``; the
        vehicle's own default is ISMC), and every vehicle loads the protocol's code if it
        is not a built-in one (``--protocol``). ``gcs_port`` and
        ``api_ports`` choose the ports as for :meth:`from_counts` (API ports by instance),
        ``params``, ``params_by_kind`` the parameters and ``api_access`` the API links' access."""
        n = len(mission.agents)
        if n > MAX_FLEET:
            raise FleetError(f"{mission.source}: {n} agents: a fleet holds at most {MAX_FLEET}")
        split = n > NETWORK_SIZE
        for index, agent in enumerate(mission.agents):
            why = ports.sysid_problem(agent.id)
            if why and not split:
                raise FleetError(f"{mission.source}: agents[{index}].id: {why} (a fleet of {NETWORK_SIZE} or fewer "
                                 "uses agent ids as system ids)")
        addresses = [address(i) if split else (0, agent.id) for i, agent in enumerate(mission.agents)]
        from mission import protocols

        controller = mission.protocol.controller
        where = protocols.source(type(mission.protocol))
        loads = () if where.origin == "built in" else (where.spec,)
        gcs_urls, api_urls = plan_ports(n, gcs_port, api_ports)
        by_kind = kind_params(telemetry_budget(n, params), params_by_kind)
        vehicles = [
            VehicleSpec(
                kind=agent.kind,
                instance=index,
                sysid=addresses[index][1],
                network=addresses[index][0],
                x_m=agent.x,
                y_m=agent.y,
                heading_rad=agent.heading_rad,
                controller=controller if agent.kind == Kind.QUAD else None,
                gcs_url=gcs_urls[addresses[index][0]],
                api_url=api_urls[index],
                speedup=speedup,
                home=home,
                params=dict(by_kind[agent.kind]),
                state_dir=_vehicle_dir(state_dir, addresses[index][1], addresses[index][0]),
                signing_key=os.fspath(signing_key) if signing_key is not None else None,
                api_access=api_access,
                payload_kg=agent.payload_kg,
                payload_offset_m=agent.payload_offset_m,
                protocols=loads,
            )
            for index, agent in enumerate(mission.agents)
        ]
        return cls(tuple(vehicles), agents=mission.ids)


def telemetry_budget(n: int, params: Mapping[str, float] | None) -> dict[str, float]:
    """``params`` with, for a fleet of more than :data:`FULL_TELEMETRY_FLEET`, each vehicle's
    share of :data:`FLEET_GCS_BYTES_S` as the data rate of its GCS link (``MAV_0_RATE``) and
    of its API link (``MAV_1_RATE``: what it streams there costs its host as much) unless
    ``params`` sets them (0: every stream at its full rate)."""
    chosen = dict(params or {})
    if n > FULL_TELEMETRY_FLEET:
        for name in ("MAV_0_RATE", "MAV_1_RATE"):
            chosen.setdefault(name, float(FLEET_GCS_BYTES_S // n))
    return chosen


def kind_params(params: Mapping[str, float] | None,
                params_by_kind: Mapping[str, Mapping[str, float]] | None) -> dict[Kind, dict[str, float]]:
    """Each kind's start parameters: ``params`` (every vehicle's), then that kind's own
    from ``params_by_kind`` (a parameter only one kind has, such as a quadrotor's
    ``COM_DISARM_PRFLT``, which a robot refuses). A key that is no kind is a
    :class:`FleetError`."""
    by_kind = dict(params_by_kind or {})
    unknown = sorted(str(k) for k in by_kind if k not in set(Kind))
    if unknown:
        raise FleetError(f"parameters by kind: no kind {', '.join(unknown)} (the kinds: "
                         f"{', '.join(k.value for k in Kind)})")
    return {kind: {**(params or {}), **by_kind.get(kind, {})} for kind in Kind}


def _vehicle_dir(state_dir: str | os.PathLike | None, sysid: int, network: int = 0) -> str | None:
    """A vehicle's own state folder under the fleet's (``vehicle-<sysid>``, beyond network 0
    ``vehicle-<network>-<sysid>``), or ``None``."""
    name = f"vehicle-{sysid}" if network == 0 else f"vehicle-{network}-{sysid}"
    return None if state_dir is None else os.path.join(os.fspath(state_dir), name)


# --- running ----------------------------------------------------------------------
