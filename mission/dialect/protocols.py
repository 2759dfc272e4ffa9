"""How the two ends of a consensus mission use the Concord dialect: the protocol numbers
and the conventions the messages' fields alone do not say.

Both the ground station (the coordinator of :mod:`gcs`) and the vehicle
(:mod:`sitl.consensus`) read this; the message flow it belongs to is spelt out in
:mod:`sitl.consensus`.

- ``CONCORD_MISSION_SETUP.protocol`` carries the mission file's protocol as a
  ``CONCORD_PROTOCOL`` value (:data:`PROTOCOL_IDS`, :data:`PROTOCOL_NAMES`).
- ``protocol`` = :data:`MISSION_END` (0, no protocol) ends the mission named by
  ``mission_id`` (0: whichever is loaded; then ``target_system`` may be 0, to every
  vehicle): ``agent_count`` = ``CONCORD_STATE_DONE`` says consensus was reached (DONE),
  any other value aborts it (ABORTED). Either way the vehicle stops executing and
  holds: robots stand, quadrotors hover where they are. Landing them is the ground
  station's (MAV_CMD_NAV_LAND, or the LAND mode).
- ``mission_id`` 0 means "no mission" in CONCORD_STATUS; a setup must use another.
- Times (``t_k``, ``t_next``, ``t_sample``) are mission time in ms: the coordinator's
  clock for the synchronous protocols, the vehicle's own clock (from the moment its
  CONSENSUS mode was entered, stopped while paused) for the event-triggered one.
"""

from __future__ import annotations

from mission.dialect import concord
from mission.vocabulary import Protocol

#: ``CONCORD_MISSION_SETUP.protocol`` of an end-of-mission message (no protocol).
MISSION_END = 0

#: The mission file's protocol name → its ``CONCORD_PROTOCOL`` value.
PROTOCOL_IDS: dict[Protocol, int] = {p: getattr(concord, "CONCORD_PROTOCOL_" + p.name) for p in Protocol}

#: ``CONCORD_PROTOCOL`` value → the mission file's protocol name.
PROTOCOL_NAMES: dict[int, Protocol] = {number: name for name, number in PROTOCOL_IDS.items()}

#: The protocols whose sampling clock the coordinator owns (Ch. 3, 5, 6).
SYNCHRONOUS = frozenset(p for p in Protocol if p.synchronous)
