"""The vehicle's side of a consensus mission: what the autopilot's CONSENSUS mode runs.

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

Message flow (the spec the GCS follows; conventions in :mod:`mission.dialect.protocols`)
-------------------------------------------------------------------------------------
Set-up. GCS → vehicle ``CONCORD_MISSION_SETUP`` (target = the vehicle, a fresh non-zero
``mission_id``, ``protocol``, ``agent_count``; ``h`` = h (sampled: the smallest period;
event-triggered: the checking period; heterogeneous: the dwell time), ``sigma`` (event-
triggered), ``start_offset`` = its own t_0^i (event-triggered), ``rotate_speed`` = v̄
(robots), ``safety_height`` (quadrotors)). The vehicle loads it (state READY) and
answers ``CONCORD_STATUS``. A setup replaces the one loaded, except while RUNNING or
PAUSED with the same ``mission_id`` (a repeat: ignored, answered). A setup that cannot
be used (unknown protocol, a NaN, a non-positive h, ...) changes nothing and is answered.

Start. The GCS arms the vehicles, takes the quadrotors off (a quadrotor still on the
ground climbs to its safety height when the mode starts) and switches each to the
CONSENSUS mode (DO_SET_MODE 4/10): the vehicle goes RUNNING. A quadrotor goes to its
safety height above where it is and holds there until its first plan. Entering the mode
is the event-triggered mission's start (its clock's 0), so the GCS enters it on every
vehicle at once, armed. A setup that replaces a mission while the vehicle is in
CONSENSUS leaves it READY and holding: the GCS switches it out (HOLD) and back in to start.

Synchronous protocols (Ch. 3, 5, 6). At every t_k the GCS sends each vehicle
``CONCORD_SAMPLE_ROUND`` (``k``, ``t_k``, ``t_next`` = t_{k+1}, ``beta`` = β_k, ``alpha``
= α_k, ``neighbour_count`` = |N_i(t_k)|, ``graph``, and the vehicle's *own* sampled
x_i(t_k), y_i(t_k) and, second order, v_i(t_k)), then one ``CONCORD_NEIGHBOUR_STATE`` per
neighbour j ∈ N_i(t_k) (same ``k``; ``neighbour`` = j's system id, ``weight`` = a_ij(t_k)
> 0 — checked but unused by the heterogeneous protocols, whose average (5.18) counts
neighbours — and x_j, y_j(t_k)). They may come in any order and repeated; a round
executes once its header and all its neighbours are in; a header with a newer k drops
older incomplete rounds; messages for a k already executed are ignored. Each round is
executed from its receipt for t_{k+1} − t_k: the vehicle maps mission time to its own
by the offset it sees when the round's header arrives (t_k ↦ receipt), so the GCS's
clock and the vehicles' need not agree and a late round still gets its whole period.
STATUS.k is the last k executed.

Event-triggered protocol (Ch. 4). The vehicle's mission clock starts when CONSENSUS is
entered; at t_0^i and at every t_0^i + k h it samples / checks its trigger (4.5),
(4.10) and, when it fires, sends ``CONCORD_BROADCAST`` (``target_system`` 0 = to the
network, ``sender`` = itself, ``seq`` counting its broadcasts, ``t_sample`` its mission
time in ms, ``axes`` the bits of the axes that fired, x, y (NaN on the others),
``weight`` NaN). The GCS, as the network, forwards it to each neighbour j after the
mission's delay (``target_system`` = j, ``weight`` = a_ji) and echoes it back to the
sender (``target_system`` = ``sender``) *when it is delivered*: the echo is when the
sender's own x̂_i switches (:class:`~mission.event_triggered.EventAgent`), and from the
echo of its first broadcast on it counts every neighbour as holding x̂_i (the network
delivers to all after the same τ): ã_ij = a_ij once that echo and j's first broadcast are
both in, the thesis's t ≥ max{t_0^i + τ_0^i, t_0^j + τ_0^j} of (4.2). Forwarded
broadcasts update x̂_j (an older ``seq`` than the one held: ignored). The control (4.2),
u_i = −Σ_j ã_ij (x̂_i − x̂_j), changes at every delivery and is executed by
Rotate&Compensate&Run (Algorithm 4.1) on a robot, by a setpoint moving with u_i from
where the quadrotor is on a quadrotor; the trigger integrates u_i² in between. Checks
and deliveries act at the first control tick at or after their instant. STATUS.k and
STATUS.checks are the check count, STATUS.broadcasts the broadcasts.

Status. ``CONCORD_STATUS`` (mission_id, state, k, target, checks, broadcasts) at 2 Hz of
simulated time in every state, and at once on every state change and in answer to
every setup. The target is where its controller is heading: the segment end or target
of the round, for a quadrotor its setpoint's end; event-triggered, x_i + h u_i from
where it was when its control last changed. NaN before any.

Pause, resume. Leaving CONSENSUS (to HOLD, say) pauses: robots stop (the autopilot
stops them), quadrotors hover (HOLD). Entering it again resumes. Synchronous: the GCS
owns the clock, which a pause does not stop; a resumed vehicle goes on with the round in
progress until its t_{k+1} (robots along their plan, quadrotors to where the setpoint
is by then) or waits for the next round. Event-triggered: the vehicle's mission clock
stops while paused, so its check instants t_0^i + k h and its trigger's integral
resume where they were; a robot re-plans its Rotate&Compensate&Run from where it stands.

Done, abort. ``CONCORD_MISSION_SETUP`` with protocol 0 (see
:mod:`mission.dialect.protocols`): ``agent_count`` = CONCORD_STATE_DONE → DONE, anything
else → ABORTED; the vehicle holds (robots stand, quadrotors hover; it stays in the
CONSENSUS mode until the GCS changes it — and lands the quadrotors). A new setup leaves
DONE or ABORTED; to run it the GCS leaves and re-enters CONSENSUS.

Robustness. Nothing a message carries raises. Its fields are checked by the dialect's
typed codec (:mod:`mission.dialect.consensus`, which the ground station builds them
with): NaN/inf where a number is needed, unknown protocols, weights ≤ 0. Then what
depends on this vehicle: messages for another system or mission, too many neighbours,
stale or repeated k, unknown echoes. Either way the message is counted in
:attr:`VehicleConsensus.problems` and ignored.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.dialect import concord as mavlink
from mission.dialect.consensus import (
    Broadcast, ConsensusMessageError, MissionEnd, MissionSetup, NeighbourState, SampleRound, STATES, Status, decode,
)
from mission.dwell import neighbour_average
from mission.event_triggered import EventAgent
from mission.sampling import first_order_control, first_order_target, second_order_control, second_order_update
from mission.vocabulary import Kind, Protocol
from sitl.autopilot_types import Drive, DriveScheme, FlyTo, Onboard, Stand
from sitl.protocol_schemes import plan_robots, robot_scheme

IDLE = mavlink.CONCORD_STATE_IDLE
READY = mavlink.CONCORD_STATE_READY
RUNNING = mavlink.CONCORD_STATE_RUNNING
PAUSED = mavlink.CONCORD_STATE_PAUSED
DONE = mavlink.CONCORD_STATE_DONE
ABORTED = mavlink.CONCORD_STATE_ABORTED
STATE_NAMES = STATES

STATUS_PERIOD_S = 0.5  #: CONCORD_STATUS at 2 Hz of simulated time
MAX_PENDING_ROUNDS = 8  #: incomplete rounds kept at once (the oldest go first)
EPS_S = 1e-9


@dataclass
class _Round:
    """One sampling round being assembled: the header and the neighbours' states."""

    k: int
    received_s: float | None = None  #: when its header arrived (t_k maps here)
    period_s: float = 0.0  #: t_{k+1} − t_k
    beta: float = math.nan
    alpha: float = math.nan
    count: int = -1  #: |N_i(t_k)|; −1 until the header is in
    own: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    own_vel: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    neighbours: dict[int, tuple[float, np.ndarray]] = field(default_factory=dict)  #: j → (a_ij, x_j)

    @property
    def complete(self) -> bool:
        return self.count >= 0 and len(self.neighbours) == self.count


@dataclass(frozen=True)
class _Setpoint:
    """A quadrotor's horizontal setpoint, x0 + τ v0 + τ²/2 a for τ = t − start ∈ [0, end − start]
    (the double integrator of (3.6): (3.3) with a = 0, a fixed target with v0 = a = 0)."""

    start_s: float
    end_s: float
    x0: np.ndarray
    v0: np.ndarray
    a: np.ndarray

    def at(self, t_s: float) -> tuple[np.ndarray, float]:
        """The setpoint at ``t_s`` and how fast it moves then, m/s."""
        tau = float(np.clip(t_s - self.start_s, 0.0, self.end_s - self.start_s))
        position, velocity = second_order_update(self.x0, self.v0, self.a, tau)
        moving = t_s < self.end_s
        return position, float(np.hypot(*velocity)) if moving else 0.0


class VehicleConsensus:
    """One vehicle's side of a consensus mission (see the module docstring for the flow).

    Parameters
    ----------
    system_id
        The vehicle's MAVLink system id: the ``target_system`` of its messages and the
        ``sender`` of its broadcasts.
    kind
        "quad" or "rover".
    """

    def __init__(self, system_id: int, kind: str) -> None:
        if kind not in (Kind.QUAD, Kind.ROVER):
            raise ValueError("kind is 'quad' or 'rover'")
        if not 1 <= int(system_id) <= 255:
            raise ValueError("system_id must lie in 1..255")
        self.system_id, self.kind = int(system_id), kind
        self.state = IDLE
        self.setup: MissionSetup | None = None
        #: what was ignored and why: "other_system", "other_mission", "bad_field", ...
        self.problems: Counter[str] = Counter()
        self.k: int | None = None  #: last round executed (synchronous)
        self.target: np.ndarray | None = None  #: where the controller is heading, (2,) m
        self.agent: EventAgent | None = None  #: event-triggered: this agent's trigger and x̂
        self._now = 0.0
        self._outbox: list = []
        self._next_status_s: float | None = None
        self._reset_run()

    def _reset_run(self) -> None:
        """Forget everything about the run in progress (a new setup)."""
        self.k, self.target = None, None
        self._rounds: dict[int, _Round] = {}
        self._pending: _Round | None = None  #: complete, waiting for a tick
        self._newest_complete = -1
        self._scheme = None
        self._setpoint: _Setpoint | None = None
        self._hold_xy: np.ndarray | None = None
        self.agent = None
        if self.setup is not None and not self.setup.synchronous:
            self.agent = EventAgent(self.setup.h_s, self.setup.sigma)
        self._clock_base: float | None = None  #: sim time at mission time 0 (event-triggered)
        self._paused_tau: float | None = None
        self._integrated_tau = 0.0
        self._next_check_tau = math.inf
        self._u = np.zeros(2)
        self._replan = False
        self._seq = 0
        self._unechoed: dict[int, tuple[np.ndarray, np.ndarray]] = {}  #: seq → (value, axes)
        self._last_seq: dict[int, int] = {}  #: neighbour → latest seq applied

    # --- the autopilot's interface ------------------------------------------------------

    @property
    def ready(self) -> bool:
        """Whether CONSENSUS may be entered (or armed in): a mission loaded and not over —
        READY, PAUSED, or RUNNING (the autopilot re-enters its mode when it arms in it)."""
        return self.state in (READY, RUNNING, PAUSED)

    @property
    def state_name(self) -> str:
        """The state as a word (IDLE, READY, RUNNING, PAUSED, DONE, ABORTED)."""
        return STATE_NAMES[self.state]

    def handle(self, t_s: float, msg: Any) -> None:
        """A Concord message for this vehicle arrived at sim time ``t_s``; never raises on
        its content. Its fields are checked first (:func:`mission.dialect.consensus.decode`);
        one that cannot be used is counted in :attr:`problems` under the codec's reason."""
        self._now = max(self._now, float(t_s))
        try:
            item = decode(msg)
        except ConsensusMessageError as error:
            self.problems[error.problem] += 1
            return
        handler = {
            MissionSetup: self._on_setup,
            MissionEnd: self._on_end,
            SampleRound: self._on_round,
            NeighbourState: self._on_neighbour,
            Broadcast: self._on_broadcast,
        }.get(type(item))
        if handler is None:
            self.problems["unknown_message"] += 1
            return
        handler(float(t_s), item)

    def start(self, t_s: float) -> None:
        """CONSENSUS entered: READY → RUNNING (the mission clock starts), PAUSED → RUNNING (resume)."""
        self._now = max(self._now, float(t_s))
        if self.state == RUNNING:
            return  # the autopilot re-enters its mode when it is armed in it
        if self.state not in (READY, PAUSED):
            self.problems["start_not_ready"] += 1
            return
        if self.agent is not None:
            if self.state == READY:
                self._clock_base = t_s
                self._next_check_tau = self.setup.start_offset_s
            else:
                self._clock_base = t_s - self._paused_tau
            self._paused_tau = None
            self._replan = True
        self._hold_xy = None
        self._set_state(RUNNING)

    def pause(self, t_s: float) -> None:
        """CONSENSUS left: RUNNING → PAUSED; the event-triggered mission clock stops."""
        self._now = max(self._now, float(t_s))
        if self.state != RUNNING:
            return
        if self.agent is not None:
            tau = self.mission_time(t_s)
            self._integrate_to(tau)
            self._paused_tau = tau
        self._set_state(PAUSED)

    def mission_time(self, t_s: float) -> float:
        """The event-triggered mission clock at sim time ``t_s``, s (0 before the start)."""
        if self._clock_base is None:
            return 0.0
        if self._paused_tau is not None:
            return self._paused_tau
        return max(0.0, t_s - self._clock_base)

    def next_check_s(self) -> float | None:
        """Event-triggered and running: the sim time of the next check t_0^i + k h (the
        first sample, before it), when a broadcast may go out; None otherwise."""
        if (self.agent is None or self.state != RUNNING or self._clock_base is None
                or self._paused_tau is not None or not math.isfinite(self._next_check_tau)):
            return None
        return self._clock_base + self._next_check_tau

    def outbox(self, t_s: float) -> list:
        """The Concord messages to send to the GCS at sim time ``t_s``: broadcasts, and
        CONCORD_STATUS at 2 Hz and on change."""
        self._now = max(self._now, float(t_s))
        if self._next_status_s is None or t_s + EPS_S >= self._next_status_s:
            self._queue_status()
        out, self._outbox = self._outbox, []
        return out

    def tick(self, t_s: float, onboard: Onboard) -> Drive:
        """One control tick in CONSENSUS (armed): run the protocol; what the vehicle is to do."""
        self._now = max(self._now, float(t_s))
        if self.state != RUNNING or self.setup is None:
            return self._hold(onboard)
        drive: Drive | None = self._ensure_scheme(onboard) if self.kind == Kind.ROVER else None
        if self.setup.synchronous:
            self._tick_synchronous(t_s, onboard)
        else:
            self._tick_event(t_s, onboard)
        return self._fly(t_s, onboard) if drive is None else drive

    # --- status -------------------------------------------------------------------------

    def status(self) -> Status:
        """CONCORD_STATUS for the present state."""
        target = self.target if self.target is not None else (math.nan, math.nan)
        if self.agent is not None:
            k, checks, broadcasts = self.agent.checks, self.agent.checks, self.agent.broadcasts
        else:
            k, checks, broadcasts = (self.k if self.k is not None else 0), 0, 0
        return Status(self.setup.mission_id if self.setup is not None else 0, self.state, k, float(target[0]),
                      float(target[1]), checks, broadcasts)

    def _queue_status(self) -> None:
        self._outbox.append(self.status().message())
        self._next_status_s = self._now + STATUS_PERIOD_S

    def _set_state(self, state: int) -> None:
        if state != self.state:
            self.state = state
            self._queue_status()

    # --- set-up ---------------------------------------------------------------------------

    def _on_setup(self, t_s: float, setup: MissionSetup) -> None:
        if setup.target != self.system_id:
            self.problems["other_system"] += 1
            return
        own = setup.rotate_speed_mps if self.kind == Kind.ROVER else setup.safety_height_m
        if not math.isfinite(own):  # v̄ for a robot, the safety height for a quadrotor
            self.problems["bad_setup"] += 1
        elif self.setup is not None and setup.mission_id == self.setup.mission_id and self.state in (RUNNING, PAUSED):
            self.problems["duplicate_setup"] += 1
        else:
            self.setup = setup
            self._reset_run()
            self.state = READY
        self._queue_status()

    def _on_end(self, t_s: float, end: MissionEnd) -> None:
        """Protocol 0: the mission is done or aborted."""
        if end.target not in (0, self.system_id):
            self.problems["other_system"] += 1
            return
        state = self.state
        self._end(end)
        if self.state == state:  # a change has been answered already
            self._queue_status()

    def _end(self, end: MissionEnd) -> None:
        if self.setup is None:
            self.problems["no_mission"] += 1
            return
        if end.mission_id not in (0, self.setup.mission_id):
            self.problems["other_mission"] += 1
            return
        if self.state in (DONE, ABORTED):
            self.problems["duplicate_end"] += 1
            return
        if self.agent is not None and self.state == RUNNING:
            self._integrate_to(self.mission_time(self._now))
            self._paused_tau = self.mission_time(self._now)  # the mission clock stops
        self._pending, self._rounds = None, {}
        self._hold_xy = None
        self._set_state(DONE if end.done else ABORTED)

    # --- synchronous rounds ----------------------------------------------------------------

    def _round_checks(self, msg: SampleRound | NeighbourState) -> bool:
        """Whether a round's message is for us, our synchronous mission and a new k (else counted)."""
        if msg.target != self.system_id:
            self.problems["other_system"] += 1
        elif self.setup is None:
            self.problems["no_mission"] += 1
        elif msg.mission_id != self.setup.mission_id:
            self.problems["other_mission"] += 1
        elif not self.setup.synchronous:
            self.problems["wrong_protocol"] += 1
        elif self.state not in (READY, RUNNING, PAUSED):
            self.problems["not_running"] += 1
        elif msg.k < self._newest_complete:
            self.problems["stale_k"] += 1
        elif msg.k == self._newest_complete:
            self.problems["duplicate"] += 1
        else:
            return True
        return False

    def _round(self, k: int) -> _Round:
        rnd = self._rounds.get(k)
        if rnd is None:
            rnd = self._rounds[k] = _Round(k)
            while len(self._rounds) > MAX_PENDING_ROUNDS:
                del self._rounds[min(self._rounds)]
                self.problems["overflow"] += 1
        return rnd

    def _on_round(self, t_s: float, msg: SampleRound) -> None:
        if not self._round_checks(msg):
            return
        protocol = self.setup.protocol
        ok = not protocol.startswith("sampled-") or math.isfinite(msg.beta)
        if protocol == Protocol.SAMPLED_SECOND_ORDER:
            ok = ok and all(math.isfinite(v) for v in (msg.alpha, msg.vx, msg.vy))
        if not ok:
            self.problems["bad_field"] += 1
            return
        if not msg.neighbour_count < self.setup.agent_count:
            self.problems["too_many_neighbours"] += 1
            return
        rnd = self._round(msg.k)
        if rnd.count >= 0:
            self.problems["duplicate"] += 1
            return
        rnd.received_s, rnd.period_s, rnd.count = t_s, msg.period_s, msg.neighbour_count
        rnd.beta, rnd.alpha = msg.beta, msg.alpha
        rnd.own, rnd.own_vel = np.array([msg.x, msg.y]), np.array([msg.vx, msg.vy])
        for older in [j for j in self._rounds if j < msg.k]:
            del self._rounds[older]
            self.problems["superseded"] += 1
        self._maybe_complete(rnd)

    def _on_neighbour(self, t_s: float, msg: NeighbourState) -> None:
        if not self._round_checks(msg):
            return
        if msg.neighbour == self.system_id:
            self.problems["self_neighbour"] += 1
            return
        rnd = self._round(msg.k)
        if msg.neighbour in rnd.neighbours:
            self.problems["duplicate"] += 1
            return
        rnd.neighbours[msg.neighbour] = (msg.weight, np.array([msg.x, msg.y]))
        self._maybe_complete(rnd)

    def _maybe_complete(self, rnd: _Round) -> None:
        if rnd.count >= 0 and len(rnd.neighbours) > rnd.count:
            self.problems["neighbour_mismatch"] += 1
            del self._rounds[rnd.k]
            return
        if not rnd.complete:
            return
        if self._pending is not None:
            self.problems["superseded"] += 1
        self._pending = rnd
        self._newest_complete = rnd.k
        for k in [j for j in self._rounds if j <= rnd.k]:
            del self._rounds[k]

    def _tick_synchronous(self, t_s: float, onboard: Onboard) -> None:
        rnd, self._pending = self._pending, None
        if rnd is None:
            return
        end = rnd.received_s + rnd.period_s
        if end <= t_s:
            self.problems["expired"] += 1
            return
        self._execute(rnd, end, onboard)

    def _execute(self, rnd: _Round, end_s: float, onboard: Onboard) -> None:
        """Compute u_i from the round and hand it to this vehicle's controller until t_{k+1}."""
        setup, start, period = self.setup, rnd.received_s, rnd.period_s
        ids = sorted(rnd.neighbours)
        weights = np.array([rnd.neighbours[j][0] for j in ids])
        positions = np.array([rnd.neighbours[j][1] for j in ids]).reshape(-1, 2)
        own = rnd.own
        zero = np.zeros(2)
        if setup.protocol == Protocol.SAMPLED_FIRST_ORDER:
            u = first_order_control(own, positions, weights, rnd.beta)  # (3.2)
            target = first_order_target(own, positions, weights, rnd.beta, period)  # (3.3)
            command, setpoint = target, _Setpoint(start, end_s, own, u, zero)
        elif setup.protocol == Protocol.SAMPLED_SECOND_ORDER:
            u = second_order_control(own, rnd.own_vel, positions, weights, rnd.alpha, rnd.beta)  # (3.8)
            target, v_next = second_order_update(own, rnd.own_vel, u, period)  # (3.6), (3.9)
            command, setpoint = v_next, _Setpoint(start, end_s, own, rnd.own_vel, u)
        else:
            target = neighbour_average(own, positions)  # (5.18), (6.6)
            command, setpoint = target, _Setpoint(start, end_s, target, zero, zero)
        self.k, self.target = rnd.k, np.asarray(target, dtype=float)
        if self.kind == Kind.ROVER:
            plan_robots(self._scheme, start, end_s, onboard.pose, command[None, :])
        else:
            self._setpoint = setpoint

    # --- event-triggered ---------------------------------------------------------------------

    def _on_broadcast(self, t_s: float, msg: Broadcast) -> None:
        if msg.target != self.system_id:
            self.problems["other_system"] += 1
            return
        if self.setup is None:
            self.problems["no_mission"] += 1
            return
        if msg.mission_id != self.setup.mission_id:
            self.problems["other_mission"] += 1
            return
        if self.agent is None:
            self.problems["wrong_protocol"] += 1
            return
        if self.state not in (READY, RUNNING, PAUSED):
            self.problems["not_running"] += 1
            return
        tau = self.mission_time(t_s)
        axes = np.array([msg.x_fired, msg.y_fired])
        if msg.sender == self.system_id:
            echo = self._unechoed.pop(msg.seq, None)
            if echo is None:
                self.problems["unknown_echo"] += 1
                return
            self._integrate_to(tau)
            self.agent.own_delivered(*echo)
        else:
            if not math.isfinite(msg.weight):  # a forward carries a_ij > 0
                self.problems["bad_weight"] += 1
                return
            last = self._last_seq.get(msg.sender)
            if last is not None and not 0 < (msg.seq - last) % 0x10000 < 0x8000:
                self.problems["stale_broadcast" if msg.seq != last else "duplicate"] += 1
                return
            self._last_seq[msg.sender] = msg.seq
            self._integrate_to(tau)
            self.agent.receive(msg.sender, np.where(axes, [msg.x, msg.y], 0.0), axes, msg.weight)
        self._u = self.agent.control()
        self._replan = True

    def _integrate_to(self, tau: float) -> None:
        """The trigger integrates the held u_i up to mission time ``tau``."""
        if self.agent is not None and tau > self._integrated_tau:
            self.agent.accumulate(self._u, tau - self._integrated_tau)
            self._integrated_tau = tau

    def _tick_event(self, t_s: float, onboard: Onboard) -> None:
        agent, setup = self.agent, self.setup
        tau = self.mission_time(t_s)
        position = np.array(onboard.position[:2], dtype=float)
        while tau + EPS_S >= self._next_check_tau:
            at = self._next_check_tau
            self._next_check_tau = at + setup.h_s
            if agent.started and tau - at > setup.h_s:  # not ticked for a while (disarmed): skip
                self.problems["missed_check"] += 1
                continue
            self._integrate_to(at)
            if not agent.started:
                self._send(at, agent.start(position))  # t_0^i: Algorithm 4.1, step 1
            else:
                if self._unechoed:
                    self.problems["echo_missing"] += len(self._unechoed)
                    self._unechoed.clear()
                fired = agent.check(position)  # (4.5), (4.10)
                if fired.any():
                    self._send(at, fired)
        self._integrate_to(tau)
        if self._replan:
            self._replan = False
            self.target = position + setup.h_s * self._u
            if self.kind == Kind.ROVER:
                plan_robots(self._scheme, t_s, None, onboard.pose, self._u[None, :])  # Alg. 4.1
            else:
                zero = np.zeros(2)
                self._setpoint = _Setpoint(t_s, math.inf, position, self._u, zero)

    def _send(self, tau: float, axes: np.ndarray) -> None:
        """CONCORD_BROADCAST of the agent's sample on ``axes`` to the network."""
        value = np.where(axes, self.agent.sample, np.nan)
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        self._unechoed[seq] = (value, axes.copy())
        self._outbox.append(Broadcast(0, self.setup.mission_id, self.system_id, seq,
                                      int(round(tau * 1000.0)) & 0xFFFFFFFF, bool(axes[0]), bool(axes[1]),
                                      float(value[0]), float(value[1])).message())

    # --- driving --------------------------------------------------------------------------

    def _ensure_scheme(self, onboard: Onboard) -> DriveScheme:
        """The robot's wheels belong to this mission's scheme while RUNNING."""
        if self._scheme is None:
            try:
                config = dataclasses.replace(onboard.robot_config, rotate_speed_mps=self.setup.rotate_speed_mps,
                                             control_period_s=onboard.dt_s)
            except ValueError:  # v̄ too fast for the vehicle's ε: keep its own v̄
                self.problems["rotate_speed_refused"] += 1
                config = dataclasses.replace(onboard.robot_config, control_period_s=onboard.dt_s)
            self._scheme = robot_scheme(self.setup.protocol, 1, config)
        return DriveScheme(self._scheme)

    def _fly(self, t_s: float, onboard: Onboard) -> FlyTo:
        """A quadrotor flies to its setpoint at the safety height (or holds where it started)."""
        if self._setpoint is None:
            return self._hold(onboard)
        position, speed = self._setpoint.at(t_s)
        return FlyTo((position[0], position[1], self.setup.safety_height_m), max(onboard.cruise_mps, speed))

    def _hold(self, onboard: Onboard) -> Drive:
        """Not executing (or nothing to execute yet): robots stand, quadrotors hover."""
        if self.kind == Kind.ROVER:
            return Stand()
        if self._hold_xy is None:
            self._hold_xy = np.array(onboard.position[:2], dtype=float)
        height = self.setup.safety_height_m if self.setup is not None else math.nan
        if not math.isfinite(height):
            height = float(onboard.position[2])
        return FlyTo((self._hold_xy[0], self._hold_xy[1], height), onboard.cruise_mps)


def install(autopilot: Any, system_id: int) -> VehicleConsensus:
    """A :class:`VehicleConsensus` for ``autopilot``, installed as ``autopilot.consensus``."""
    consensus = VehicleConsensus(system_id, autopilot.kind)
    autopilot.consensus = consensus
    return consensus
