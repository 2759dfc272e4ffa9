"""One real ``concord sitl`` vehicle for an integration test, and pymavlink client helpers.

The ``sitl_vehicle`` fixture is the plugin's ``sitl_fleet`` (:mod:`gcs.pytest_plugin`) with
one vehicle on free loopback ports (``ports="free"``: never PX4's 14540/14550, nor another
test's), and with :data:`TEST_PARAMS` on top of the test's own parameters. Its handle
(:class:`SitlVehicle`) names the two links' client URLs in pymavlink's form,
``gcs_client_url`` and ``api_client_url`` (``udpin:127.0.0.1:PORT``), and stops, kills and
restarts the process; the fleet stops it at teardown in any case.

The helpers below it (:func:`connect`, :func:`wait_for`, :func:`read_param`,
:func:`set_param`, :func:`command`, :func:`int_bits`, :func:`int_carried`) are what the
tests' pymavlink ground stations share.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import struct
import subprocess
import time

import pytest
from pymavlink import mavutil

from gcs.launcher import FREE, Fleet, FleetSpec, VehicleProcess

#: Parameters every test vehicle gets, by kind. Sim time runs X times faster than the wall
#: clock, so a client's 1 Hz heartbeat is X simulated seconds apart (the GCS-link failsafe
#: would fire), and a quad armed on the ground for a while would disarm itself
#: (a rover has no COM_DISARM_PRFLT: it would refuse the flag).
TEST_PARAMS = {"quad": {"COM_DL_LOSS_T": 3600, "COM_DISARM_PRFLT": 3600}, "rover": {"COM_DL_LOSS_T": 3600}}


#: ``CONCORD_CLOCK_MODES=both``: every client test runs in both clock modes (docs/testing.md)
BOTH_CLOCK_MODES = os.environ.get("CONCORD_CLOCK_MODES") == "both"


def clock_modes(default: str):
    """Parametrise a client test's ``lockstep`` over the vehicle's clock modes: its
    ``default`` ("lockstep" or "free-running") in the default suite, both under
    ``CONCORD_CLOCK_MODES=both``. Each mode keeps a test of every client there."""
    modes = ["free-running", "lockstep"] if BOTH_CLOCK_MODES else [default]
    return pytest.mark.parametrize("lockstep", [m == "lockstep" for m in modes], ids=modes)


class SitlVehicle:
    """One started vehicle of the ``sitl_vehicle`` fixture: a one-vehicle :class:`Fleet`.

    Anything else is the launcher's :class:`gcs.launcher.VehicleProcess` (``sysid``, ``kind``,
    ``api_port``, ``gcs_port``, ``api_url`` for MAVSDK, ``running``, ``process``,
    ``ready_line``, ``stdout``, ``stderr``, ``spec``, ...).
    """

    def __init__(self, fleet: Fleet, again) -> None:
        self.fleet = fleet
        self.vehicle: VehicleProcess = fleet.vehicles[0]
        self.stop_s: float | None = None  #: wall seconds from the stop signal to the exit
        self._again = again

    def __getattr__(self, name: str):
        if name in ("fleet", "vehicle"):  # not set yet: no recursion
            raise AttributeError(name)
        return getattr(self.vehicle, name)

    @property
    def gcs_client_url(self) -> str:
        """Where a GCS listens for this vehicle's GCS link (pymavlink URL)."""
        return self.vehicle.gcs_url

    @property
    def api_client_url(self) -> str:
        """Where an API client listens for this vehicle's API link (pymavlink URL)."""
        return self.vehicle.mavutil_url

    @property
    def output(self) -> list[str]:
        """The last lines it printed: stdout's, then stderr's."""
        return [*self.vehicle.stdout, *self.vehicle.stderr]

    def tail(self, lines: int = 40) -> str:
        """The last lines the vehicle printed (stdout, then stderr)."""
        return "\n".join(list(self.vehicle.stdout)[-lines:] + ["--- stderr:"] + list(self.vehicle.stderr)[-lines:])

    def stop(self, sig: int = signal.SIGTERM, timeout_s: float = 5.0) -> int | None:
        """Send ``sig`` (SIGTERM, or SIGINT as a terminal's Ctrl-C), wait up to ``timeout_s``
        for the exit (timed in :attr:`stop_s`), then let the fleet reap it (SIGKILL if it
        is still there) and read its output to the end; the exit status."""
        process = self.vehicle.process
        t0 = time.monotonic()
        if process.poll() is None:
            process.send_signal(sig)
            try:
                process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                pass
        self.stop_s = time.monotonic() - t0
        self.fleet.stop()
        return self.vehicle.returncode

    def kill(self) -> None:
        """SIGKILL (``kill -9``), reap, and read its output to the end."""
        process = self.vehicle.process
        if process.poll() is None:
            process.kill()
            process.wait(5)
        self.fleet.stop()

    def restart(self) -> SitlVehicle:
        """Stop it if it runs, and start the same plan again (same ports, system id,
        parameters, state directory): the new process's handle."""
        self.stop()
        return self._again(self.fleet.spec)

    def summary(self) -> str:
        """The vehicle's exit summary line ("... stopped (...) ..."), or "" before it stops."""
        return next((line for line in reversed(self.vehicle.stdout) if " stopped (" in line), "")


def one_vehicle_spec(kind: str, *, speedup: float = 2.0, params: dict | None = None,
                     state_dir: str | os.PathLike | None = None,
                     signing_key: str | os.PathLike | None = None) -> FleetSpec:
    """The plan of one ``kind`` vehicle on free loopback ports with :data:`TEST_PARAMS`
    updated with ``params``: the ``sitl_vehicle`` fixture's, and the campaigns'."""
    return FleetSpec.from_counts(
        int(kind == "quad"), int(kind == "rover"), speedup=speedup, params={**TEST_PARAMS[kind], **(params or {})},
        state_dir=state_dir, signing_key=signing_key, gcs_port=FREE, api_ports=FREE,
    )


@pytest.fixture
def sitl_vehicle(sitl_fleet):
    """Factory: ``sitl_vehicle(kind="quad", *, speedup=2.0, params=None, state_dir=None,
    signing_key=None, lockstep=False, **fields)`` → a started :class:`SitlVehicle`.

    ``sitl_fleet`` with one vehicle of ``kind`` on free ports; its parameters are
    :data:`TEST_PARAMS` updated with ``params``; ``state_dir`` is the fleet's (the
    vehicle keeps its files in ``state_dir/vehicle-<sysid>``); ``fields`` replace the
    planned :class:`gcs.launcher.VehicleSpec`'s (``sysid=7``, ``instance=4``, ``x_m``,
    ``y_m``, ``heading_rad``, ``controller``, ...). ``lockstep`` runs it in a world of its
    own at most ``speedup`` × wall time. Every vehicle stops at teardown.
    """

    def start(kind: str = "quad", *, speedup: float = 2.0, params: dict | None = None,
              state_dir: str | os.PathLike | None = None, signing_key: str | os.PathLike | None = None,
              lockstep: bool = False, **fields) -> SitlVehicle:
        spec = one_vehicle_spec(kind, speedup=speedup, params=params, state_dir=state_dir, signing_key=signing_key)
        if fields:
            spec = FleetSpec((dataclasses.replace(spec.vehicles[0], **fields),))
        if lockstep:
            spec = spec.in_lockstep(speedup=speedup, port=FREE)
        return again(spec)

    def again(spec: FleetSpec) -> SitlVehicle:
        return SitlVehicle(sitl_fleet(spec=spec), again)

    return start


# --- pymavlink client helpers ------------------------------------------------------------


def connect(url: str, timeout_s: float = 15.0):
    """A pymavlink GCS (system 255) listening at ``url``, after the vehicle's first heartbeat."""
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    hb = conn.wait_heartbeat(timeout=timeout_s)
    assert hb is not None, f"no HEARTBEAT on {url} in {timeout_s} s"
    return conn


def wait_for(conn, types, condition=lambda m: True, timeout_s: float = 10.0):
    """The first message of ``types`` satisfying ``condition`` within ``timeout_s``, or None."""
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        msg = conn.recv_match(type=types, blocking=True, timeout=min(left, 0.5))
        if msg is not None and condition(msg):
            return msg
    return None


def int_bits(carried: float) -> int:
    """The INT32 a PX4 PARAM_VALUE carries bytewise in its float."""
    return struct.unpack("<i", struct.pack("<f", carried))[0]


def int_carried(value: int) -> float:
    """The float that carries ``value`` bytewise (PX4's INT32 encoding)."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def read_param(conn, name: str, timeout_s: float = 5.0):
    """PARAM_REQUEST_READ by name (retried once a second) → the PARAM_VALUE, or None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.param_fetch_one(name)
        msg = wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == name, 1.0)
        if msg is not None:
            return msg
    return None


def set_param(conn, name: str, carried: float, kind: int, timeout_s: float = 5.0):
    """PARAM_SET (retried once a second) → the echoed PARAM_VALUE, or None."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        conn.param_set_send(name, carried, kind)
        msg = wait_for(conn, "PARAM_VALUE", lambda m: m.param_id == name, 1.0)
        if msg is not None:
            return msg
    return None


def command(conn, cmd: int, *params: float, timeout_s: float = 3.0):
    """COMMAND_LONG to the vehicle → its COMMAND_ACK, or None."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *p)
    return wait_for(conn, "COMMAND_ACK", lambda m: m.command == cmd, timeout_s)
