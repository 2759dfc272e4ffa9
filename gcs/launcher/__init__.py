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

The package: :mod:`~gcs.launcher.plan` (the plan), :mod:`~gcs.launcher.processes` (the
handles on the processes) and :mod:`~gcs.launcher.fleet` (running them).
"""

from gcs.launcher.fleet import (  # noqa: F401
    Fleet,
    child_environment,
    default_ready_timeout_s,
    endpoint_table,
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
    VehicleProcess,
    WorldProcess,
)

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
