"""A host of several vehicles in one process (``concord sitl --count N``): which vehicles
it serves, derived from the first one's command line."""

from __future__ import annotations

import os
from dataclasses import replace

from mission.wire import ports
from mission.wire.ports import parse_link_url
from mission.wire.vehicle_args import VehicleArgs

HOST_SPACING_M = 1.0  #: how far apart along +y a host's vehicles start (a Qball-X4 is 0.7 m across)
MAX_COUNT = ports.MAX_VEHICLES  #: a host serves at most one MAVLink network of vehicles
#: the largest request the launcher sends the fork server (a host's command line: about
#: 0.5 kB a vehicle); the launcher's socket is given a send buffer this large
SPAWN_REQUEST_BYTES = 1 << 20


def count(text: str) -> int:
    """``--count``: how many vehicles one process runs, 1 to :data:`MAX_COUNT`."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= MAX_COUNT:
        raise ValueError(f"expected a number of vehicles from 1 to {MAX_COUNT}, got {text!r}")
    return n


def hosted(first: VehicleArgs, n: int, *, sysid_given: bool = False, api_given: bool = False) -> list[VehicleArgs]:
    """The ``n`` vehicles of a host whose first is ``first`` (``concord sitl --count N``):
    vehicle k is instance ``first.instance + k``, with that instance's system id (or
    ``first.sysid + k`` when one was given) and API port, its start :data:`HOST_SPACING_M`
    × k further along +y, and its own ``state_dir/<instance>`` for its parameters; the GCS
    link, world, pace and everything else are the same. ValueError (one line) when the
    fleet cannot be: a system id or a port out of range, one link for several vehicles."""
    if n == 1:
        return [first]
    if api_given:
        raise ValueError("--api-url names one vehicle's link: with --count each vehicle's API link is "
                         "udpout:127.0.0.1:(14540 + its instance)")
    if parse_link_url(first.gcs_url)[0] == "udpin":
        raise ValueError(f"--gcs-url {first.gcs_url}: {n} vehicles cannot all listen on one port (use udpout:)")
    last = first.instance + n - 1
    if ports.api_port(last) > 65535:
        raise ValueError(f"--count {n} from instance {first.instance}: instance {last}'s API port "
                         f"{ports.api_port(last)} is not a UDP port")
    out = []
    for k in range(n):
        instance = first.instance + k
        sysid = first.sysid + k if sysid_given else ports.default_sysid(instance)
        problem = ports.sysid_problem(sysid)
        if problem is not None:
            raise ValueError(f"--count {n}: vehicle {k + 1} would be system {sysid}: {problem}")
        out.append(replace(first, instance=instance, sysid=sysid, api_url=ports.api_url(instance),
                           y_m=first.y_m + HOST_SPACING_M * k,
                           state_dir=os.path.join(first.state_dir, str(instance)) if first.state_dir else None))
    return out
