"""The fleet launcher: plans a fleet's ports and system ids and runs its vehicle processes.

The ground station never imports the vehicles: it starts each one by its command line,
``python -m concord sitl {quad,rover} --instance=N --sysid=S ...`` (given to the fork
server, or run as a program), and talks to it only over MAVLink. It plans a fleet
(:class:`FleetSpec`, by the rule of :mod:`mission.wire.ports` or from a mission file) and runs
it (:class:`Fleet`: forked from one :class:`ForkServer`, ready lines awaited, output
drained, every process stopped; none outlives the launcher). How, in detail:
docs/internals.md, "The fleet launcher".

Example::

    from gcs.launcher import Fleet, FleetSpec

    with Fleet(FleetSpec.from_counts(quads=2, rovers=1, speedup=5.0)) as fleet:
        for v in fleet.vehicles:
            print(v.sysid, v.kind, v.api_url)  # udpin://127.0.0.1:14540 ... for MAVSDK

    spec = FleetSpec.from_counts(2, 1, gcs_port="free", api_ports="free")  # away from 14540/14550

The package: :mod:`~gcs.launcher.plan` (the plan), :mod:`~gcs.launcher.processes` (the
handles on the processes), :mod:`~gcs.launcher.fleet` (running them), :mod:`~gcs.launcher.placement`
(which vehicles share a host) and :mod:`~gcs.launcher.remote` (hosts on a Dask cluster's workers).
"""

from gcs.launcher.fleet import (  # noqa: F401
    Fleet,
    default_ready_timeout_s,
    start_fleet,
)
from gcs.launcher.plan import (  # noqa: F401
    COMMAND_ENV,
    CONTROLLERS,
    DEFAULT_SPACING_M,
    FREE,
    FREE_PORT_RANGE,
    KINDS,
    READY_PREFIX,
    FleetError,
    FleetSpec,
    FleetStartError,
    PortChoice,
    VehicleSpec,
    WorldSpec,
    client_url,
    default_command,
    default_fork_server_command,
    default_world_command,
    free_udp_ports,
    grid_layout,
    plan_problems,
)
from gcs.launcher.processes import (  # noqa: F401
    ChildProcess,
    ForkedProcess,
    ForkServer,
    HostProcess,
    VehicleProcess,
    WorldProcess,
    endpoint_table,
)
from gcs.launcher.spawner import child_environment  # noqa: F401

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
    "HostProcess",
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
