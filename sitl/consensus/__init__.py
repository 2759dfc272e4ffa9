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

Message flow (the spec the GCS follows; the messages are typed in :mod:`mission.dialect.consensus`)
-------------------------------------------------------------------------------------
Every protocol (:mod:`mission.protocols`) speaks the same two messages; which protocol a
message is about is its ``protocol`` number (:func:`mission.protocols.protocol_id`), which
the vehicle resolves to a built-in, installed or ``--protocol``-loaded class.

Set-up. GCS → vehicle ``CONCORD_SETUP`` (target = the vehicle, a fresh non-zero
``mission_id``, ``protocol``, ``agent_count``, ``values`` = its own parameters p_i
(:meth:`~mission.protocols.base.Protocol.agent_parameters`), ``start_offset`` = its own
t_0^i (asynchronous protocols), ``rotate_speed`` = v̄ (robots), ``safety_height``
(quadrotors)). The vehicle loads it (state READY) and answers ``CONCORD_STATUS``. A
setup replaces the one loaded, except while RUNNING or PAUSED with the same
``mission_id`` (a repeat: ignored, answered). A setup that cannot be used (a protocol
the vehicle does not know, a NaN, parameters the protocol refuses, ...) changes nothing
and is answered.

Start. The GCS arms the vehicles, takes the quadrotors off (a quadrotor still on the
ground climbs to its safety height when the mode starts) and switches each to the
CONSENSUS mode (DO_SET_MODE 4/10): the vehicle goes RUNNING. A quadrotor goes to its
safety height above where it is and holds there until its first plan. Entering the mode
is an asynchronous mission's start (its clock's 0), so the GCS enters it on every
vehicle at once, armed. A setup that replaces a mission while the vehicle is in
CONSENSUS leaves it READY and holding: the GCS switches it out (HOLD) and back in to start.

Synchronous protocols. At every t_k the GCS sends each vehicle ``CONCORD_STATE_VECTOR``
parts: a ROUND (``k``, ``t`` = t_k, ``t_next`` = t_{k+1}, ``graph``, ``count`` =
|N_i(t_k)|, ``values`` = the round's common values, e.g. β_k), an OWN (``values`` = its
own sampled z_i(t_k)) and one NEIGHBOUR per neighbour j ∈ N_i(t_k) (``about`` = j's
system id, ``weight`` = a_ij(t_k) > 0, ``values`` = z_j(t_k)). They may come in any order
and repeated; a round executes once its ROUND, OWN and all its neighbours are in; a
ROUND with a newer k drops older incomplete rounds; parts for a k already executed are
ignored. The vehicle executes a round by its protocol's
:meth:`~mission.protocols.base.SynchronousProtocol.step` for t_{k+1} − t_k from its
receipt: it maps mission time to its own by the offset it sees when the ROUND arrives
(t_k ↦ receipt), so the GCS's clock and the vehicles' need not agree and a late round
still gets its whole period. STATUS.k is the last k executed.

Asynchronous protocols. The vehicle's mission clock starts when CONSENSUS is entered; at
t_0^i and at every t_0^i + k h it checks its protocol's agent
(:meth:`~mission.protocols.base.AsynchronousProtocol.agent`; Chapter 4's trigger (4.5),
(4.10)) and, when it fires, sends a BROADCAST (``target_system`` 0 = to the network,
``about`` = itself, ``k`` counting its broadcasts, ``t`` its mission time in ms,
``values`` its sample, NaN on the components it does not carry). The GCS, as the
network, delivers it after the mission's delay as a DELIVERY to each neighbour j
(``target_system`` = j, ``weight`` = a_ji) and back to the sender (its echo, ``weight``
NaN). The echo is when the sender's own x̂_i switches; from the echo of its first
broadcast on it counts every neighbour as holding x̂_i (the network delivers to all
after the same τ): ã_ij = a_ij once that echo and j's first broadcast are both in, the
thesis's t ≥ max{t_0^i + τ_0^i, t_0^j + τ_0^j} of (4.2). A delivery older than the one
held from its sender is ignored. The agent's control u_i changes at every delivery and
is executed by Rotate&Compensate&Run (Algorithm 4.1) on a robot, by a setpoint moving
with u_i from where the quadrotor is on a quadrotor; the agent integrates u_i² in
between. Checks and deliveries act at the first control tick at or after their instant.
STATUS.k and STATUS.checks are the check count, STATUS.broadcasts the broadcasts.

Status. ``CONCORD_STATUS`` (mission_id, state, k, target, checks, broadcasts) at 2 Hz of
simulated time in every state, and at once on every state change and in answer to
every setup. The target is where its controller is heading: the segment end or target
of the round, for a quadrotor its setpoint's end; asynchronous, x_i + h u_i from
where it was when its control last changed. NaN before any.

Pause, resume. Leaving CONSENSUS (to HOLD, say) pauses: robots stop (the autopilot
stops them), quadrotors hover (HOLD). Entering it again resumes. Synchronous: the GCS
owns the clock, which a pause does not stop; a resumed vehicle goes on with the round in
progress until its t_{k+1} (robots along their plan, quadrotors to where the setpoint
is by then) or waits for the next round. Asynchronous: the vehicle's mission clock
stops while paused, so its check instants t_0^i + k h and its trigger's integral
resume where they were; a robot re-plans its Rotate&Compensate&Run from where it stands.

Done, abort. ``CONCORD_SETUP`` with protocol 0
(:class:`~mission.dialect.consensus.MissionEnd`): ``agent_count`` = CONCORD_STATE_DONE →
DONE, anything
else → ABORTED; the vehicle holds (robots stand, quadrotors hover; it stays in the
CONSENSUS mode until the GCS changes it — and lands the quadrotors). A new setup leaves
DONE or ABORTED; to run it the GCS leaves and re-enters CONSENSUS.

Robustness. Nothing a message carries raises. Its fields are checked by the dialect's
typed codec (:mod:`mission.dialect.consensus`, which the ground station builds them
with): NaN/inf where a number is needed, weights ≤ 0. Then what depends on this
vehicle: protocols it does not know, messages for another system or mission, too many
neighbours, stale or repeated k, unknown echoes, a protocol's step that fails. Either way the message is counted in
:attr:`VehicleConsensus.problems` and ignored.
"""

from sitl.consensus.common import ABORTED, DONE, IDLE, PAUSED, READY, RUNNING, STATE_NAMES
from sitl.consensus.vehicle import VehicleConsensus, install

__all__ = ["ABORTED", "DONE", "IDLE", "PAUSED", "READY", "RUNNING", "STATE_NAMES", "VehicleConsensus", "install"]
