"""The ground station's MAVLink link: one UDP socket serving a whole fleet (one a MAVLink
network, for a fleet of more than 250).

A :class:`GcsLink` listens where QGroundControl does (``udpin:127.0.0.1:14550`` by
default) and serves every vehicle that sends there, told apart by system id, as system
255, component 190 (what QGroundControl uses), in MAVLink 2 with the Concord dialect
(:mod:`mission.dialect.concord`). Nothing a peer sends raises: whatever cannot be used is
counted in :attr:`GcsLink.counters`. How it receives, tells vehicles apart, refuses
strangers, counts loss, heartbeats, signs and logs, and how often to call it: docs/internals.md,
"The ground station's link, in detail".

The package: :mod:`~gcs.link.link` (the sockets, reading them, the tick, sending),
:mod:`~gcs.link.commands` (commands, modes and parameters), :mod:`~gcs.link.frames`
(each source's parser: datagrams cut into frames and decoded), :mod:`~gcs.link.trust`
(signing, the roster, whose frames are whose, what is refused), :mod:`~gcs.link.vehicles`
(what is known of each vehicle's link: its statistics, sequence numbers and lost-link
clock) and :mod:`~gcs.link.tlog` (the traffic log).
"""

from gcs.link.link import AUTOPILOT_COMPONENT, COUNTERS, DEFAULT_LISTEN, GCS_SYSTEM_ID, LOST_AFTER_S, GcsLink
from gcs.link.vehicles import LinkEvent, LinkStats
from mission.wire.ports import LinkError

__all__ = ["AUTOPILOT_COMPONENT", "COUNTERS", "DEFAULT_LISTEN", "GCS_SYSTEM_ID", "LOST_AFTER_S", "GcsLink",
           "LinkError", "LinkEvent", "LinkStats"]
