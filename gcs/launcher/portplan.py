"""Which UDP ports a fleet plan uses: free ones picked on loopback, a GCS port per MAVLink
network, API ports clear of them; and the errors a plan raises."""

from __future__ import annotations

import itertools
import os
import socket
from typing import Final, Literal

from mission.wire import ports
from mission.wire.networks import network_count

FREE: Final = "free"  #: a port choice: pick loopback UDP ports that are free now (:func:`free_udp_ports`)
#: A port choice for :meth:`FleetSpec.from_counts` / :meth:`FleetSpec.from_mission`: a port
#: number (the GCS port, or the first API port), or :data:`FREE`.
PortChoice = int | Literal["free"]
#: Where :func:`free_udp_ports` looks: above PX4's and QGroundControl's ports (14540..14560)
#: and below the ephemeral ports the kernel hands out to clients (Linux 32768..,
#: macOS and Windows 49152..), so a port picked here is not taken a moment later by
#: some client's socket.
FREE_PORT_RANGE = (20000, 32768)


class FleetError(Exception):
    """A fleet that cannot be planned or started; ``str()`` says why, in one line
    (a start failure adds the vehicle's stderr tail on the following lines)."""


class FleetStartError(FleetError):
    """A vehicle exited or did not get ready in time; every other vehicle was stopped."""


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


def free_run(count: int) -> int:
    """The first of ``count`` consecutive UDP ports on loopback that nobody holds now."""
    for _ in range(64):
        first = free_udp_ports(1)[0]
        if all(_udp_port_free(ports.LOOPBACK, first + k) for k in range(1, count)) and first + count <= 65536:
            return first
    raise FleetError(f"found no {count} consecutive free UDP ports on {ports.LOOPBACK} for the GCS links")


def plan_ports(n: int, gcs_port: PortChoice, api_ports: PortChoice | None) -> tuple[list[str], list[str]]:
    """The vehicle side of a fleet's links for :class:`~gcs.launcher.plan.FleetSpec`: a GCS URL per MAVLink
    network (P + k for network k, :mod:`mission.wire.networks`), and ``n`` API URLs by
    instance, clear of every GCS port (see :meth:`~gcs.launcher.plan.FleetSpec.from_counts` for the choices)."""
    for what, choice in (("gcs_port", gcs_port), ("api_ports", api_ports)):
        ok = choice == FREE or (isinstance(choice, int) and not isinstance(choice, bool) and 0 < choice < 65536)
        if not (ok or (what == "api_ports" and choice is None)):
            raise FleetError(f"{what} must be a UDP port number or {FREE!r}, got {choice!r}")
    span = network_count(n)
    gcs = (free_udp_ports(1)[0] if span == 1 else free_run(span)) if gcs_port == FREE else int(gcs_port)
    if gcs + span > 65536:
        raise FleetError(f"{span} GCS ports from {gcs} (one per network of 250 vehicles) do not fit below 65536")
    taken = set(range(gcs, gcs + span))
    if api_ports == FREE:
        api: list[int] = []
        while len(api) < n:  # (the GCS ports given may be among those picked)
            api += [p for p in free_udp_ports(n - len(api)) if p not in taken and p not in api]
    else:
        base = ports.API_BASE_PORT if api_ports is None else int(api_ports)
        api = [ports.api_port(i, base, gcs, span) for i in range(n)]
        if api and api[-1] > 65535:
            raise FleetError(f"{n} API ports from {base} do not fit below 65536")
    return [ports.gcs_url(port=gcs + k) for k in range(span)], [f"udpout:{ports.LOOPBACK}:{p}" for p in api]


class PortTaken(FleetError):
    """A port the plan needs to bind is held by another process (a bad input: exit 2)."""


def check_port_free(port: int, what: str, flag: str) -> None:
    """:class:`PortTaken` unless a UDP socket can bind loopback ``port`` now (``what`` and
    ``flag`` name it in the message)."""
    if not _udp_port_free(ports.LOOPBACK, port):
        raise PortTaken(f"{what} port {port} on {ports.LOOPBACK} is taken (another fleet or ground station "
                        f"holds it): try {flag} free")
