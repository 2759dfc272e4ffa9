"""pytest plugin: the ``sitl_fleet`` fixture starts fleets of real vehicle processes.

Registered as the ``concord`` pytest11 entry point, so any test in an environment with
Concord installed can use it::

    import pytest
    from pymavlink import mavutil

    @pytest.mark.timeout(60)
    def test_quad_and_rover_beat(sitl_fleet):
        fleet = sitl_fleet(quads=1, rovers=1, speedup=5.0, params={"COM_DL_LOSS_T": 60})
        for vehicle in fleet.vehicles:
            link = mavutil.mavlink_connection(vehicle.mavutil_url, source_system=255)
            assert link.wait_heartbeat(timeout=10).get_srcSystem() == vehicle.sysid
            link.close()
        # vehicle.api_url is the MAVSDK URL: await mavsdk.add_any_connection(vehicle.api_url)

``sitl_fleet(...)`` returns a started :class:`gcs.launcher.Fleet` (its ``vehicles`` have
``sysid``, ``kind``, ``api_port``, ``api_url`` for MAVSDK, ``mavutil_url`` for pymavlink);
every fleet a test started is stopped at teardown. The fleets of one test share the
default ports, so a test starts one fleet at a time unless it plans ports itself.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence

import pytest

from gcs.launcher import Fleet, FleetSpec, default_ready_timeout_s

#: Least hard limit on a fleet's start in tests, s (a vehicle not ready by then fails it);
#: large fleets get :func:`gcs.launcher.default_ready_timeout_s` if that is longer.
START_TIMEOUT_S = 60.0


@pytest.fixture
def sitl_fleet() -> Callable[..., Fleet]:
    """A factory that starts a fleet of ``concord sitl`` processes; all stop at teardown.

    ``sitl_fleet(quads=1, rovers=0, *, speedup=1.0, params=None, mission=None,
    signing_key=None, state_dir=None, controller=None, command=None,
    start_timeout_s=None)``:

    - ``quads``/``rovers``: vehicle counts (instances 0.. with system ids 1.., on a grid),
      or ``mission``: a :class:`mission.missionfile.Mission` or a mission file path (one
      vehicle per agent, system id = agent id; the counts are then ignored);
    - ``speedup``, ``params`` (``{"NAME": value}`` for every vehicle), ``signing_key``
      (key file path), ``state_dir`` (one sub-folder per vehicle), ``controller``
      (``"ismc"``/``"lqr"`` for quads): passed to every vehicle;
    - ``command``: the vehicle program prefix (default ``python -m concord sitl``);
    - ``start_timeout_s``: the start fails (with the vehicle's stderr) if any vehicle is
      not ready by then (default 60 s, or 20 s + 1 s a vehicle if longer).
    """
    fleets: list[Fleet] = []

    def start(
        quads: int = 1,
        rovers: int = 0,
        *,
        speedup: float = 1.0,
        params: Mapping[str, float] | None = None,
        mission=None,
        signing_key: str | os.PathLike | None = None,
        state_dir: str | os.PathLike | None = None,
        controller: str | None = None,
        command: Sequence[str] | None = None,
        start_timeout_s: float | None = None,
    ) -> Fleet:
        common = {"speedup": speedup, "params": params, "state_dir": state_dir, "signing_key": signing_key}
        if mission is not None:
            if isinstance(mission, (str, os.PathLike)):
                from mission.missionfile import load_mission

                mission = load_mission(mission)
            spec = FleetSpec.from_mission(mission, **common)
        else:
            spec = FleetSpec.from_counts(quads, rovers, controller=controller, **common)
        if start_timeout_s is None:
            start_timeout_s = max(START_TIMEOUT_S, default_ready_timeout_s(len(spec)))
        fleet = Fleet(spec, command=command, ready_timeout_s=start_timeout_s)
        fleets.append(fleet)
        return fleet.start()

    yield start
    for fleet in fleets:
        fleet.stop()
