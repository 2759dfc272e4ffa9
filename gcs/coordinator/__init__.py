"""The consensus coordinator: the ground station's side of a consensus mission, headless.

It runs a mission file's protocol over MAVLink as the thesis distributes it (docs/design.md,
"Who computes what in a consensus mission"); the message flow it follows is docs/design.md's
"The consensus messages, step by step", typed in :mod:`mission.dialect.consensus`;
what it runs of the protocol itself is the protocol's (:mod:`mission.protocols.base`).
It never imports the vehicles: it reaches them only through a *link* with
``send(sysid, msg)``, ``command(sysid, command_id, *params)`` and
``set_mode(sysid, mode)`` (:class:`gcs.link.GcsLink`), and reads their states from a
*fleet model* whose ``vehicles`` map system ids to states with ``pos_enu_m``,
``vel_enu_mps``, ``armed``, ``mode``, ``last_update`` (:class:`gcs.fleet_model.FleetModel`).
Pure apart from those two: the caller passes the wall time ``now`` (monotonic seconds)
into every call, feeds every received message to :meth:`Coordinator.handle` (after the
model's ``update``) and calls :meth:`Coordinator.step` at 50 Hz or more.

Usage (the link's own HEARTBEAT must come at least once a *simulated* second: the
vehicles' GCS-loss failsafe, ``COM_DL_LOSS_T`` = 5 s, counts simulated time, so at 1 Hz
of wall time a fleet at a speedup over 5 would hold between heartbeats)::

    link = GcsLink(heartbeat_period_s=1.0 / speedup)
    model = FleetModel()
    coordinator = Coordinator(load_mission(path), link, model, speedup=speedup)
    coordinator.start(time.monotonic())          # prepares first, then starts
    while not coordinator.state.final:
        now = time.monotonic()
        for sysid, msg in link.poll(now):
            model.update(sysid, msg, now)
            coordinator.handle(sysid, msg, now)
        link.tick(now)
        coordinator.step(now)
    Path("summary.json").write_text(json.dumps(coordinator.summary()))

States (:attr:`Coordinator.state`): ``idle`` → :meth:`~Coordinator.prepare` →
``preparing`` → ``ready`` → :meth:`~Coordinator.start` → ``starting`` → ``running`` ⇄
``paused`` (:meth:`~Coordinator.pause`, :meth:`~Coordinator.resume`) → ``done`` (consensus
reached), ``expired`` (the mission's ``duration_s`` passed without it), ``aborted``
(:meth:`~Coordinator.abort`) or ``failed`` (a time-out in preparing or starting;
:attr:`Coordinator.error` says which vehicle and why).

Conditions. :func:`mission.conditions.check_mission` runs at construction
(:attr:`Coordinator.conditions`). A mission whose conditions fail does not prepare or
start (:class:`ConditionsFailed`) unless the coordinator was made with ``override=True``;
the override is logged as a warning event and recorded in :meth:`~Coordinator.record`
and :meth:`~Coordinator.summary`.

Preparing. Every vehicle is armed (COMPONENT_ARM_DISARM, repeated every
:data:`RETRY_S` until its HEARTBEAT says armed); each quadrotor, once armed, takes off to
the protocol's ``safety_height_m`` (0.5 m; 0.3 m in Section 6.4.2's) with NAV_TAKEOFF
whose param7 is the AMSL altitude home + safety height, home's altitude taken from its
HOME_POSITION (asked for with REQUEST_MESSAGE at once). Chosen over setting
``MIS_TAKEOFF_ALT`` first because it changes no stored parameter of the vehicle and
needs no second message to arrive before the command; PX4 reads param7 the same way. A
quadrotor is up when armed, out of TAKEOFF and within :data:`TAKEOFF_TOLERANCE_M` of the
height. Time-outs (:class:`Timeouts`) turn into state ``failed`` with an error naming the
vehicle, what it was waiting for and the vehicle's last refusal or STATUSTEXT.

Starting. Each vehicle gets its CONCORD_SETUP (a fresh ``mission_id``, the protocol's
number, the agent count, its own t_0^i (an asynchronous protocol's), v̄, the safety
height and the protocol's parameters for it, p_i), repeated until its CONCORD_STATUS
says READY for this mission; then every vehicle is switched to CONSENSUS (DO_SET_MODE
4/10) in the same step. That instant is mission time 0 (t_0 = 0, and the vehicles' own
clocks' 0 in an asynchronous protocol).

Time. Mission time is ``speedup`` × wall seconds since that instant (for an
asynchronous protocol it stops while paused, as the vehicles' own clocks do; a
synchronous mission's clock, which the coordinator owns, does not stop). Vehicle
processes step their sim clocks in batches up to 40 ms of wall time early, so a vehicle's
sim time and the states it reports may be up to 40 ms × speedup ahead of mission time,
and its LOCAL_POSITION_NED (10 Hz) up to 0.1 s behind. The coordinator does not try to
align the clocks, because nothing it sends needs them aligned:

- a sample at t_k takes every vehicle's latest reported state, so x_i(t_k) is x_i at
  some instant within [t_k − 0.1 s, t_k + 0.04 s × speedup]; each vehicle executes its
  round from where it really is (Rotate&Run re-plans from its own pose), so this only
  perturbs the sample, and where a protocol's agents go to a target they are at rest by then;
- a vehicle maps t_k to the arrival of the round's header and runs the round for
  t_{k+1} − t_k from there (:mod:`sitl.consensus`), so one that is ahead still gets whole
  periods; the coordinator sends nominal t_k = t_{k−1} + (its period) in ms and, if it fell a
  whole period behind (a stalled ground station), starts again from the present;
- an asynchronous protocol's broadcast is delivered at its ``t`` (the sender's mission
  clock) + τ in mission time, and never before it arrived; the vehicles' clocks start
  when each one handles the CONSENSUS switch, so they agree with mission time only to
  within a batch, and what a receiver sees is the drawn τ give or take one batch and one
  ground-station step (measured in the tests: ±0.04 s at 1×, −0.37…+0.31 s at 10× with
  50 Hz steps), which at high speedups eats into Theorem 4.1's margin t_0^i + τ_max < h.

:meth:`Coordinator.next_due` gives the wall time of the next sample or delivery, for a
loop that wants to wake for it rather than at its next 50 Hz step.

Synchronous protocols (Ch. 3, 5, 6): the coordinator owns the sampling clock and sends
every vehicle its round at each t_k (:mod:`gcs.coordinator.rounds`). Asynchronous
protocols (Ch. 4): the coordinator is the network that delays, loses and forwards each
vehicle's broadcasts (:mod:`gcs.coordinator.network`). Both use the interaction graph in
force among the vehicles present (:mod:`gcs.coordinator.graphs`).

Consensus. :func:`mission.criteria.in_consensus` on the model's positions of the
vehicles present, evaluated at every step while running; consensus is declared when it
has held for the protocol's longest period between exchanges. Then every
vehicle gets the end-of-mission setup (protocol 0, ``agent_count`` = CONCORD_STATE_DONE)
and is switched to HOLD: robots stand, quadrotors hover at the rendezvous. The
quadrotors are *not* landed when done — in the Ch. 5/6 missions they meet above the
robots' group, so landing where they are would land them on the robots; :meth:`land` (the
operator's action) lands them. When ``duration_s`` passes first, the mission ends the
same way but as aborted on the vehicles (``expired`` here: consensus was not reached).

Pause, resume, abort. :meth:`pause` switches every vehicle to HOLD (robots stop,
quadrotors hover; the vehicles go PAUSED), :meth:`resume` back to CONSENSUS.
:meth:`abort` sends the end-of-mission setup with ABORTED, switches everyone to HOLD, and
lands each quadrotor after it has hovered :data:`ABORT_HOVER_S` of mission time. Mode
changes are repeated every :data:`RETRY_S` until the vehicle's HEARTBEAT shows the mode
(at most :data:`MAX_ATTEMPTS` times, then a warning).

Drop-outs. A vehicle is lost when the link flags it (``link.stats[sysid].lost``) or its
state has not been updated for ``lost_after_s`` wall seconds. It is removed from the
graph (:meth:`mission.graphs.Graph.without`), with a warning event when what remains has
no directed spanning tree, and its rounds and forwards stop. When it is heard again it
rejoins: it is given the setup again if it lost it, and switched back to CONSENSUS if it
left it (a vehicle that lost the ground station has gone to HOLD by its failsafe). The
consensus criterion counts the vehicles present. Every loss is kept in
:attr:`Coordinator.outages` (and the summary's ``outages``): when it was lost and
recovered, in mission time, and for how many wall seconds.

Record. :meth:`~Coordinator.record` (JSON-ready) and :meth:`~Coordinator.run` (a
:class:`CoordinatorRun`, an :class:`~mission.ideal.IdealRun` that ``concord mission
report`` can draw) hold the telemetry in mission time (:mod:`gcs.coordinator.recorder`),
the samples, the protocol's events (broadcasts and deliveries; the checks reconstructed
from the vehicles' check counts at t_0^i + k h), broadcasts per agent and the log
(:attr:`Coordinator.events`). :meth:`~Coordinator.summary` has the fields of ``concord
mission simulate --json`` (:meth:`IdealRun.summary`, the conditions, and of the vehicles'
limits those the telemetry shows), with ``model`` = ``"mavlink"``.

The package: :mod:`~gcs.coordinator.coordinator` (the states and the operator's actions,
starting, presence, modes, the end), :mod:`~gcs.coordinator.bringup` (preparing: arming
and take-off), :mod:`~gcs.coordinator.rounds`,
:mod:`~gcs.coordinator.network`, :mod:`~gcs.coordinator.graphs`,
:mod:`~gcs.coordinator.recorder`, :mod:`~gcs.coordinator.view` (what it reads of the
fleet model) and :mod:`~gcs.coordinator.common` (errors, events, what it keeps per agent).
"""

from gcs.coordinator.common import (
    ABORT_HOVER_S,
    LOST_AFTER_S,
    MAX_ATTEMPTS,
    RETRY_S,
    STATUS_NAMES,
    Agent,
    ConditionsFailed,
    CoordinatorError,
    CoordinatorEvent,
    CoordinatorRun,
    Timeouts,
)
from gcs.coordinator.coordinator import Coordinator

__all__ = ["ABORT_HOVER_S", "LOST_AFTER_S", "MAX_ATTEMPTS", "RETRY_S", "STATUS_NAMES", "Agent", "ConditionsFailed",
           "Coordinator", "CoordinatorError", "CoordinatorEvent", "CoordinatorRun", "Timeouts"]
