"""The fleet's port and system-id plan, shared by the vehicles and the ground station.

Both ends need the same rule (a vehicle's ``concord sitl`` defaults and the launcher's
fleet plan), and :mod:`sitl` and :mod:`gcs` may not import each other, so it lives here.

- GCS link: every vehicle sends to UDP :data:`GCS_PORT` (14550) on loopback, where a
  ground station listens, as QGroundControl and MAVProxy do.
- API link of instance N (for MAVSDK or pymavlink scripts): UDP 14540 + N as in PX4,
  except that the sequence steps over 14550, so no API port is ever the GCS port:
  ``api_port(N) = 14540 + N`` for N < 10, else ``14541 + N``. The same rule with another
  first port or GCS port (``api_port(N, base, gcs_port)``) plans a fleet away from
  PX4's ports; picking ports that are free right now is I/O and lives in the launcher.
- System id of instance N: N + 1 as in PX4, except that it steps over 245, MAVSDK's own
  system id (a vehicle with it would be taken for the script talking to it). 255 is the
  ground stations' id (QGroundControl, MAVProxy, pymavlink's default) and is never a
  vehicle's. So a fleet of up to :data:`MAX_VEHICLES` (250) gets ids 1..244, 246..251;
  a larger one is split into networks of 250 (:mod:`mission.wire.networks`), each
  with those ids and its own GCS port.
"""

from __future__ import annotations

LOOPBACK = "127.0.0.1"
GCS_PORT = 14550  #: where the ground station listens (QGroundControl's default)
API_BASE_PORT = 14540  #: PX4's first offboard-API port (MAVSDK's default)
WORLD_PORT = 4560  #: where a fleet's world listens (the port PX4 SITL's simulator link uses)
MAX_VEHICLES = 250  #: the most vehicles one MAVLink network holds (a fleet of more: :mod:`mission.wire.networks`)
MIN_SYSID, MAX_SYSID = 1, 254  #: vehicle system ids; 0 is broadcast, 255 a GCS
#: System ids no vehicle may have, and why.
RESERVED_SYSIDS = {
    245: "245 is MAVSDK's own system id (ground-station scripts)",
    255: "255 is the ground station's system id (QGroundControl, MAVProxy, pymavlink)",
}


def api_port(instance: int, base: int = API_BASE_PORT, gcs_port: int = GCS_PORT, gcs_ports: int = 1) -> int:
    """UDP port of instance ``instance``'s API link: ``base`` + N (14540 + N), stepping
    over ``gcs_port`` (14550) when the sequence reaches it — over the ``gcs_ports`` GCS
    ports from there of a fleet on several MAVLink networks (:mod:`mission.wire.networks`)."""
    if instance < 0:
        raise ValueError(f"instance must be ≥ 0, got {instance}")
    port = base + instance
    return port + gcs_ports if base <= gcs_port <= port else port


def default_sysid(instance: int) -> int:
    """System id of instance ``instance``: N + 1 as in PX4, stepping over 245 (MAVSDK's)."""
    if instance < 0:
        raise ValueError(f"instance must be ≥ 0, got {instance}")
    return instance + 1 if instance + 1 < 245 else instance + 2


def sysid_problem(sysid: int) -> str | None:
    """Why ``sysid`` cannot be a vehicle's system id, or ``None`` if it can."""
    if sysid in RESERVED_SYSIDS:
        return RESERVED_SYSIDS[sysid]
    if not MIN_SYSID <= sysid <= MAX_SYSID:
        return f"a vehicle's system id must be within {MIN_SYSID}..{MAX_SYSID}, got {sysid}"
    return None


def world_url(host: str = LOOPBACK, port: int = WORLD_PORT) -> str:
    """A participant's side of the world link, in pymavlink's form: ``udpout:HOST:PORT``."""
    return f"udpout:{host}:{port}"


def gcs_url(host: str = LOOPBACK, port: int = GCS_PORT) -> str:
    """The vehicle side of the GCS link, in pymavlink's form: ``udpout:HOST:PORT``."""
    return f"udpout:{host}:{port}"


def api_url(instance: int, host: str = LOOPBACK) -> str:
    """The vehicle side of instance ``instance``'s API link: ``udpout:HOST:api_port(N)``."""
    return f"udpout:{host}:{api_port(instance)}"


class LinkError(ValueError):
    """A link that cannot be used: a URL of a bad form, or a socket that cannot be opened
    (the one line says which and why)."""


def parse_link_url(url: str) -> tuple[str, str, int]:
    """A link as both ends write it → (mode, host, port); :class:`LinkError` (one line) if it is not one.

    ``udpin:HOST:PORT`` (also ``udpin://HOST:PORT``, ``udp:HOST:PORT`` or bare ``HOST:PORT``)
    listens there (port 0: any free one; an empty host: every address); ``udpout:HOST:PORT``
    sends to HOST:PORT from an ephemeral port (it needs a host and a port)."""
    text = url.strip()
    scheme, sep, rest = text.partition(":")
    if scheme in ("udpin", "udp", "udpout") and sep:
        rest = rest.removeprefix("//")
    else:
        scheme, rest = "udpin", text
    mode = "udpout" if scheme == "udpout" else "udpin"
    host, sep, port_text = rest.rpartition(":")
    lowest = 1 if mode == "udpout" else 0
    if not sep or ":" in host or not port_text.isdigit() or not lowest <= int(port_text) < 65536:
        raise LinkError(f"expected udpin:HOST:PORT or udpout:HOST:PORT, got {url!r}")
    if mode == "udpout" and host in ("", "0.0.0.0"):
        raise LinkError(f"udpout needs a host to send to, got {url!r}")
    return mode, host or "0.0.0.0", int(port_text)
