"""The vehicle's side of a consensus mission: what the autopilot's CONSENSUS mode runs.

The package: :mod:`~sitl.consensus.vehicle` (:class:`VehicleConsensus`: set-up, start,
pause, end, status, and what the vehicle is to do), :mod:`~sitl.consensus.rounds` (the
synchronous protocols' rounds) and :mod:`~sitl.consensus.event` (an asynchronous
protocol's clock, checks and broadcasts).

Pure: no sockets, no clocks; the autopilot passes the simulated time into every call.
The thesis's distributed structure is kept (docs/design.md, "Who computes what in a consensus mission"): the
coordinator in the ground station (GCS) samples and relays, and each vehicle computes
its own control from what it received and executes it with its own controller —
robots with the protocol's Rotate&Run scheme (:mod:`sitl.protocol_schemes`, the same
choice as :mod:`sitl.batched`), quadrotors by flying (``Autopilot.fly_to``) at the
mission's safety height.

The autopilot's side (:class:`~sitl.autopilot.Autopilot`): ``handle(t, msg)`` for every
Concord message for it, ``outbox()`` every tick, ``tick(t, onboard)`` every control tick
while in CONSENSUS and armed, ``start(t)`` when CONSENSUS is entered (allowed while
:attr:`VehicleConsensus.ready`), ``pause(t)`` when it is left. :func:`install` makes one
and hands it to an autopilot. Data flows one way: the autopilot passes what the
consensus side may read of its vehicle (:class:`Onboard`), and :meth:`~VehicleConsensus.tick`
answers with what to do (:class:`FlyTo`, :class:`Stand` or :class:`DriveScheme`), which
the autopilot carries out; the consensus side never reaches into the autopilot.

The message flow, step by step (the spec the ground station follows), is in docs/internals.md,
"The consensus messages, step by step".
"""

from sitl.consensus.common import ABORTED, DONE, IDLE, PAUSED, READY, RUNNING, STATE_NAMES
from sitl.consensus.vehicle import VehicleConsensus, install

__all__ = ["ABORTED", "DONE", "IDLE", "PAUSED", "READY", "RUNNING", "STATE_NAMES", "VehicleConsensus", "install"]
