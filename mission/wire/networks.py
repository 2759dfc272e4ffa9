"""MAVLink networks: how a fleet larger than MAVLink's system ids is addressed (issue 32).

MAVLink leaves 250 system ids to vehicles (1 … 254 but 245, MAVSDK's; 255 is a ground
station's). A fleet of more is split into networks of at most :data:`NETWORK_SIZE`: the
vehicle at position n of the fleet (0-based, the mission's file order) is on network
``n div 250`` with the system id :func:`~mission.wire.ports.default_sysid` gives position
``n mod 250`` there (1 … 244, 246 … 251), and network k's vehicles send to the ground
station's port P + k (P: ``--gcs-port``). A fleet of 250 or fewer is network 0 alone,
and a mission's agent id is its vehicle's system id, as before networks were.

What names a vehicle depends on who reads it. The world and the links name it by
(network, system id): the world's messages carry the network beside the system id, in
a MAVLink 2 extension field that is 0 — and so absent from the frame — on network 0.
The consensus messages name agents by their mission id (up to :data:`MAX_AGENT_ID`,
above 255 in an extension field), and a vehicle learns its own from its CONCORD_SETUP.

MAVLink 2 signing keeps a timestamp per stream (link id, system, component) to refuse
replays, so two vehicles with one system id on two networks, heard by one receiver (the
world, the ground station), must sign on different link ids: :func:`signing_link_id`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from mission.wire.ports import default_sysid

NETWORK_SIZE = 250  #: vehicles per MAVLink network
MAX_NETWORKS = 40  #: networks a fleet may span
MAX_FLEET = NETWORK_SIZE * MAX_NETWORKS  #: 10,000 vehicles
MAX_AGENT_ID = MAX_FLEET  #: a mission's agent ids are 1 … this
LINKS_PER_NETWORK = 4  #: signing link ids each network has for a vehicle's links (GCS, API, its world's)


def address(position: int) -> tuple[int, int]:
    """(network, system id) of the vehicle at ``position`` (0-based) of a fleet that is
    split into networks (one of more than :data:`NETWORK_SIZE`)."""
    if not 0 <= position < MAX_FLEET:
        raise ValueError(f"position {position} is not in a fleet (at most {MAX_FLEET} vehicles)")
    network, index = divmod(position, NETWORK_SIZE)
    return network, default_sysid(index)


def fleet_names(networks: int, agents: Sequence[int] = ()) -> dict[tuple[int, int], int]:
    """How a ground station attached to ``networks`` networks names what it hears:
    (network, system id) of the vehicle at position n → ``agents[n]`` (a mission's agent
    ids, in file order), or n + 1 (its place in the fleet) beyond the agents."""
    return {address(n): agents[n] if n < len(agents) else n + 1 for n in range(networks * NETWORK_SIZE)}


def signing_link_id(network: int, link: int = 0) -> int:
    """The MAVLink 2 signing link id of a vehicle's ``link`` (its index: 0 GCS, 1 API) on
    ``network``: the link's index on network 0, as before networks were."""
    return network * LINKS_PER_NETWORK + link


def network_count(fleet: int) -> int:
    """How many networks a fleet of ``fleet`` vehicles spans."""
    return max(1, -(-fleet // NETWORK_SIZE))


def system_name(sysid: int, network: int = 0) -> str:
    """How a vehicle's lines name it: ``"system 3"``, beyond network 0 ``"system 3 of network 1"``."""
    return f"system {sysid}" + (f" of network {network}" if network else "")


_SYSTEM_NAME = re.compile(r"\bsystem (\d+)(?: of network (\d+))?\b")


def named_system(line: str) -> tuple[int, int] | None:
    """(network, system id) of the first :func:`system_name` in ``line``, or None."""
    found = _SYSTEM_NAME.search(line)
    return None if found is None else (int(found.group(2) or 0), int(found.group(1)))


__all__ = ["LINKS_PER_NETWORK", "MAX_AGENT_ID", "MAX_FLEET", "MAX_NETWORKS", "NETWORK_SIZE", "address", "fleet_names",
           "named_system", "network_count", "signing_link_id", "system_name"]
