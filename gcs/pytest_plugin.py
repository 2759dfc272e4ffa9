"""pytest plugin: the ``sitl_fleet`` fixture starts fleets of real vehicle processes.

Registered as the ``concord`` pytest11 entry point, so any test in an environment with
Concord installed can use it::

    import pytest
    from pymavlink import mavutil

    @pytest.mark.timeout(60)
    def test_quad_and_rover_beat(sitl_fleet):
        fleet = sitl_fleet(quads=1, rovers=1, speedup=5.0, params={"COM_DL_LOSS_T": 60}, ports="free")
        for vehicle in fleet.vehicles:
            link = mavutil.mavlink_connection(vehicle.mavutil_url, source_system=255)
            assert link.wait_heartbeat(timeout=10).get_srcSystem() == vehicle.sysid
            link.close()
        # vehicle.api_url is the MAVSDK URL: await mavsdk.add_any_connection(vehicle.api_url)

``sitl_fleet(...)`` returns a started :class:`gcs.launcher.Fleet` whose ``vehicles``
(:class:`gcs.launcher.VehicleProcess`) carry what a client needs for both links: ``sysid``,
``kind``, ``api_port``, ``api_url`` (MAVSDK) and ``mavutil_url`` (pymavlink) for the
vehicle's own API link, and ``gcs_port``, ``gcs_mavsdk_url`` and ``gcs_url`` (pymavlink,
MAVProxy) for the GCS link the whole fleet shares. Every fleet a test started is stopped
at teardown.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TypedDict

import pytest

from gcs.launcher import FREE, Fleet, FleetSpec, PortChoice, default_ready_timeout_s
from mission.wire import ports as port_plan

#: Least hard limit on a fleet's start in tests, s (a vehicle not ready by then fails it);
#: large fleets get :func:`gcs.launcher.default_ready_timeout_s` if that is longer.
START_TIMEOUT_S = 60.0
#: The ``ports=`` choices of ``sitl_fleet``: (GCS port, API ports) for FleetSpec.
PORT_CHOICES: dict[str, tuple[PortChoice, PortChoice | None]] = {"default": (port_plan.GCS_PORT, None),
                                                                  "free": (FREE, FREE)}


class _Plan(TypedDict):
    """What ``sitl_fleet`` passes to :meth:`FleetSpec.from_mission` and :meth:`FleetSpec.from_counts` alike."""

    speedup: float
    params: Mapping[str, float] | None
    params_by_kind: Mapping[str, Mapping[str, float]] | None
    state_dir: str | os.PathLike | None
    signing_key: str | os.PathLike | None
    gcs_port: PortChoice
    api_ports: PortChoice | None


@pytest.fixture
def sitl_fleet() -> Iterator[Callable[..., Fleet]]:
    """A factory that starts a fleet of ``concord sitl`` processes; all stop at teardown.

    ``sitl_fleet(quads=1, rovers=0, *, speedup=1.0, params=None, params_by_kind=None,
    mission=None, signing_key=None, state_dir=None, controller=None, ports="default", spec=None,
    command=None, start_timeout_s=None, lockstep=False)``:

    - ``quads``/``rovers``: vehicle counts (instances 0.. with system ids 1.., on a grid),
      or ``mission``: a :class:`mission.files.missionfile.Mission` or a mission file path (one
      vehicle per agent, system id = agent id; the counts are then ignored);
    - ``speedup``, ``params`` (``{"NAME": value}`` for every vehicle), ``signing_key``
      (key file path), ``state_dir`` (one sub-folder per vehicle), ``controller``
      (``"ismc"``/``"lqr"`` for quads): passed to every vehicle;
    - ``params_by_kind``: ``{"quad": {...}, "rover": {...}}``, parameters for the vehicles
      of one kind, over ``params`` (a robot refuses a quadrotor's ``COM_DISARM_PRFLT``,
      and a vehicle that refuses a parameter does not start);
    - ``ports``: ``"default"`` is PX4's plan (GCS link to UDP 14550, API link of instance N
      to 14540 + N), what a QGroundControl or MAVSDK script on this machine expects, so
      it clashes with a QGroundControl or PX4 SITL already running and two such fleets
      cannot run at once. ``"free"`` picks loopback ports that are free and unlikely to
      be picked by a parallel test run (:func:`gcs.launcher.free_udp_ports`), one GCS
      port for the fleet and one API port a vehicle: tests should use it, and read the
      ports from the vehicles (``vehicle.gcs_url``, ``vehicle.mavutil_url``, ...);
    - ``spec``: a :class:`gcs.launcher.FleetSpec` planned by hand (for example
      ``FleetSpec.from_counts(..., gcs_port="free", api_ports="free")`` with one
      vehicle's system id replaced), instead of every planning argument above;
    - ``command``: the vehicle program prefix (default ``python -m concord sitl``);
    - ``start_timeout_s``: the start fails (with the vehicle's stderr) if any vehicle is
      not ready by then (default 60 s, or 20 s + 1 s a vehicle if longer);
    - ``lockstep``: run the fleet in a world (``fleet.world``, on a free port): one
      simulated clock at most ``speedup`` × wall time, robots that collide. A test's own
      client is not a participant: it talks to the vehicles at the world's pace.

    Remember that sim time drives the vehicles' timeouts: at ``speedup`` X a client's
    1 Hz heartbeat is X simulated seconds apart, so raise ``COM_DL_LOSS_T`` (and, for
    quads armed on the ground, ``COM_DISARM_PRFLT``, by kind in a mixed fleet) accordingly.
    """
    fleets: list[Fleet] = []

    def start(
        quads: int = 1,
        rovers: int = 0,
        *,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        params_by_kind: Mapping[str, Mapping[str, float]] | None = None,
        mission=None,
        signing_key: str | os.PathLike | None = None,
        state_dir: str | os.PathLike | None = None,
        controller: str | None = None,
        ports: str = "default",
        spec: FleetSpec | None = None,
        command: Sequence[str] | None = None,
        start_timeout_s: float | None = None,
        lockstep: bool = False,
    ) -> Fleet:
        if ports not in PORT_CHOICES:
            raise ValueError(f"ports must be one of {sorted(PORT_CHOICES)}, got {ports!r}")
        if spec is not None:
            planned = (mission, params, params_by_kind, signing_key, state_dir, controller)
            if any(v is not None for v in planned) or speedup != 1.0 or ports != "default":
                raise TypeError("sitl_fleet(spec=...) takes the plan as it is: plan the vehicles in the spec")
        else:
            gcs_port, api_ports = PORT_CHOICES[ports]
            common: _Plan = {"speedup": speedup, "params": params, "params_by_kind": params_by_kind,
                             "state_dir": state_dir, "signing_key": signing_key, "gcs_port": gcs_port,
                             "api_ports": api_ports}
            if mission is not None:
                if isinstance(mission, (str, os.PathLike)):
                    from mission.files.missionfile import load_mission

                    mission = load_mission(mission)
                spec = FleetSpec.from_mission(mission, **common)
            else:
                spec = FleetSpec.from_counts(quads, rovers, controller=controller, **common)
        if lockstep:
            spec = spec.in_lockstep(speedup=spec.vehicles[0].speedup, port=FREE)
        if start_timeout_s is None:
            start_timeout_s = max(START_TIMEOUT_S, default_ready_timeout_s(len(spec)))
        fleet = Fleet(spec, command=command, ready_timeout_s=start_timeout_s)
        fleets.append(fleet)
        return fleet.start()

    yield start
    for fleet in fleets:
        fleet.stop()
