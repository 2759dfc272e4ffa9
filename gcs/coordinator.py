"""The consensus coordinator: the ground station's side of a consensus mission, headless.

It runs a mission file's protocol over MAVLink as the thesis distributes it (docs/design.md,
"Who computes what in a consensus mission"); the vehicles' side and the message flow it
follows are in :mod:`sitl.consensus` (the contract) and :mod:`mission.dialect.protocols`.
It never imports the vehicles: it reaches them only through a *link* with
``send(sysid, msg)``, ``send_all(msg)``, ``command(sysid, command_id, *params)`` and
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
``safety_height_m(protocol)`` (0.5 m; 0.3 m for heterogeneous-ismc) with NAV_TAKEOFF
whose param7 is the AMSL altitude home + safety height, home's altitude taken from its
HOME_POSITION (asked for with REQUEST_MESSAGE at once). Chosen over setting
``MIS_TAKEOFF_ALT`` first because it changes no stored parameter of the vehicle and
needs no second message to arrive before the command; PX4 reads param7 the same way. A
quadrotor is up when armed, out of TAKEOFF and within :data:`TAKEOFF_TOLERANCE_M` of the
height. Time-outs (:class:`Timeouts`) turn into state ``failed`` with an error naming the
vehicle, what it was waiting for and the vehicle's last refusal or STATUSTEXT.

Starting. Each vehicle gets its CONCORD_MISSION_SETUP (a fresh ``mission_id``, the
protocol, the agent count, h / the dwell time, σ and its own t_0^i for the event-triggered
protocol, v̄, the safety height), repeated until its CONCORD_STATUS says READY for this
mission; then every vehicle is switched to CONSENSUS (DO_SET_MODE 4/10) in the same step.
That instant is mission time 0 (t_0 = 0, and the event-triggered vehicles' clocks' 0).

Time. Mission time is ``speedup`` × wall seconds since that instant (for the
event-triggered protocol it stops while paused, as the vehicles' own clocks do; a
synchronous mission's clock, which the coordinator owns, does not stop). Vehicle
processes step their sim clocks in batches up to 40 ms of wall time early, so a vehicle's
sim time and the states it reports may be up to 40 ms × speedup ahead of mission time,
and its LOCAL_POSITION_NED (10 Hz) up to 0.1 s behind. The coordinator does not try to
align the clocks, because nothing it sends needs them aligned:

- a sample at t_k takes every vehicle's latest reported state, so x_i(t_k) is x_i at
  some instant within [t_k − 0.1 s, t_k + 0.04 s × speedup]; each vehicle executes its
  round from where it really is (Rotate&Run re-plans from its own pose), so this only
  perturbs the sample, and in the dwell protocols the agents are at rest by then;
- a vehicle maps t_k to the arrival of the round's header and runs the round for
  t_{k+1} − t_k from there (:mod:`sitl.consensus`), so one that is ahead still gets whole
  periods; the coordinator sends nominal t_k = t_{k−1} + m_{k−1} h in ms and, if it fell a
  whole period behind (a stalled ground station), starts again from the present;
- an event-triggered broadcast is delivered at its ``t_sample`` (the sender's mission
  clock) + τ in mission time, and never before it arrived; the vehicles' clocks start
  when each one handles the CONSENSUS switch, so they agree with mission time only to
  within a batch, and what a receiver sees is the drawn τ give or take one batch and one
  ground-station step (measured in the tests: ±0.04 s at 1×, −0.37…+0.31 s at 10× with
  50 Hz steps), which at high speedups eats into Theorem 4.1's margin t_0^i + τ_max < h.

:meth:`Coordinator.next_due` gives the wall time of the next sample or delivery, for a
loop that wants to wake for it rather than at its next 50 Hz step.

Synchronous protocols (Ch. 3, 5, 6). At each t_k the coordinator takes every vehicle's
position (and velocity, second order) from the model, takes round k — G(t_k), m_k and
the common gains over the vehicles present — from :class:`mission.rounds.Rounds`, as
:mod:`sitl.fleet` and :mod:`mission.ideal` do (β_k of Lemma 3.1 for (3.2)–(3.3); α_k, β_k
of (3.16)–(3.17) for (3.8)–(3.9); none for the averages (5.18), (6.6)), and sends each
vehicle CONCORD_SAMPLE_ROUND (k, t_k, t_{k+1}, β_k, α_k, |N_i(t_k)|, the graph's index,
its own sampled state) and one CONCORD_NEIGHBOUR_STATE per neighbour j ∈ N_i(t_k) with
a_ij(t_k) and x_j(t_k). The messages are :mod:`mission.dialect.consensus`'s, which both
ends build and check the same way.

Event-triggered protocol (Ch. 4). The vehicles check (4.5), (4.10) on their own clocks
and broadcast to the network (target 0); the coordinator *is* the network: for each
CONCORD_BROADCAST it draws one delay τ and the losses from the mission's
:func:`mission.rounds.network_model`, as :mod:`sitl.fleet` does, and at arrival + τ
forwards it to each neighbour j of the sender (target j, weight a_ji) that was not lost
and echoes it to the sender (target i), which is when the sender's own x̂_i switches (4.2).

Consensus. :func:`mission.criteria.in_consensus` on the model's positions of the
vehicles present, evaluated at every step while running; consensus is declared when it
has held for one sampling period (the longest m_k h, the dwell time, or h). Then every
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

Record. :meth:`record` (JSON-ready) and :meth:`run` (a :class:`CoordinatorRun`, an
:class:`~mission.ideal.IdealRun` that ``concord mission report`` can draw) hold the times
and positions (every :data:`~mission.ideal.RECORD_STEP_S` of mission time or every step,
whichever is longer), the samples (k, t_k, when sampled, graph, m_k, β_k, α_k, who took
part), the protocol's events (broadcasts and deliveries; the checks reconstructed from
the vehicles' check counts at t_0^i + k h), broadcasts per agent and the log
(:attr:`Coordinator.events`). :meth:`summary` has the fields of ``concord mission
simulate --json`` (:meth:`IdealRun.summary`, the conditions, and of the vehicles' limits
those the telemetry shows), with ``model`` = ``"mavlink"``.
"""

from __future__ import annotations

import heapq
import itertools
import math
import secrets
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.actuators import pwm_us_to_duty_pct
from mission.conditions import Condition, check_mission
from mission.criteria import VehicleRun, in_consensus, max_pairwise_distance, safety_height_m
from mission.dialect import concord as mavlink
from mission.dialect import consensus as consensus_messages
from mission.dialect.consensus import Broadcast, MissionEnd, MissionSetup, NeighbourState, SampleRound, Status
from mission.dialect.protocols import SYNCHRONOUS
from mission.graphs import Graph
from mission.ideal import RECORD_STEP_S
from mission.missionfile import Mission
from mission.modes import Mode
from mission.rounds import Rounds, network_model
from mission.vocabulary import Kind, MissionState, Protocol

M = mavlink
STATUS_NAMES = consensus_messages.STATES

RETRY_S = 1.0  #: wall seconds before a command, setup or mode change that has not taken effect is sent again
MAX_ATTEMPTS = 5  #: times a mode change is sent before giving up with a warning
TAKEOFF_TOLERANCE_M = 0.1  #: a quadrotor this close to its safety height is up
ABORT_HOVER_S = 2.0  #: mission seconds an aborted quadrotor hovers before it lands
HOME_WAIT_S = 2.0  #: mission seconds an armed quadrotor may wait for its HOME_POSITION before taking off
LOST_AFTER_S = 3.0  #: wall seconds without an update after which a vehicle counts as lost
EPS_S = 1e-9
#: what :meth:`Coordinator.run` records each RECORD_STEP_S: mission time, then per vehicle its
#: position, altitude, velocity, heading, attitude, wheel speeds (robots) and PWM duties (quadrotors)
ROW_KEYS = ("t", "xy", "z", "vel", "heading", "att", "wheels", "duty")


class CoordinatorError(Exception):
    """An operation that cannot be carried out in the coordinator's present state."""


class ConditionsFailed(CoordinatorError):
    """The mission's convergence conditions fail and the coordinator was not told to override."""

    def __init__(self, failing: list[Condition]) -> None:
        self.failing = failing
        lines = "; ".join(f"{c.source}: {c.statement} — {c.detail}" for c in failing)
        super().__init__(f"the mission's conditions fail ({lines}); override to run it anyway")


@dataclass(frozen=True)
class Timeouts:
    """How long each stage may take before the coordinator gives up (state ``failed``).

    ``*_wall_s`` are wall seconds; ``takeoff_s`` is mission (simulated) seconds, turned into
    wall time by the speedup but never less than ``min_wall_s``.
    """

    arm_wall_s: float = 10.0  #: from prepare() until every vehicle is armed
    takeoff_s: float = 30.0  #: from a quadrotor's arming until it is at its safety height
    ready_wall_s: float = 10.0  #: from the setups until every vehicle says READY
    min_wall_s: float = 5.0  #: the shortest wall time-out a simulated one becomes

    def wall(self, sim_s: float, speedup: float) -> float:
        """A simulated duration as a wall time-out at ``speedup``."""
        return max(self.min_wall_s, sim_s / speedup)


@dataclass(frozen=True)
class CoordinatorEvent:
    """One line of the coordinator's log."""

    wall_s: float | None  #: when (the caller's ``now``; None if not known)
    mission_s: float | None  #: mission time, None before the start
    level: str  #: "info", "warning" or "error"
    text: str
    sysid: int | None = None  #: the vehicle it is about, if one

    def line(self) -> str:
        """The event as one line: mission time (or ``-``), level, text."""
        t = f"{self.mission_s:8.2f}" if self.mission_s is not None else "       -"
        return f"{t} {self.level:<7} {self.text}"

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready form."""
        return {"wall_s": self.wall_s, "t_s": self.mission_s, "level": self.level, "text": self.text,
                "sysid": self.sysid}


@dataclass
class CoordinatorRun(VehicleRun):
    """A coordinated run as a :class:`~mission.criteria.VehicleRun`: the series the telemetry
    gives, consensus by the simulator's criterion."""

    model: str = "mavlink"


@dataclass
class _Vehicle:
    """What the coordinator keeps about one agent of the mission."""

    sysid: int
    kind: str
    index: int  #: position in the mission's agent list (every graph's order)
    status: Status | None = None  #: its last CONCORD_STATUS
    home_amsl_m: float | None = None
    last_text: str = ""  #: its last STATUSTEXT
    refusals: dict[int, str] = field(default_factory=dict)  #: command id → MAV_RESULT name of the last refusal
    lost: bool = False
    sent: dict[str, float] = field(default_factory=dict)  #: what → when (wall) it was last sent
    armed_at: float | None = None  #: wall time it was first seen armed in prepare
    want_mode: Mode | None = None  #: a mode change not yet seen in its HEARTBEAT
    mode_attempts: int = 0
    land_at: float | None = None  #: wall time to land it (abort)
    ended: int | None = None  #: the CONCORD_STATE its end-of-mission setup asks for
    need_setup: bool = False  #: rejoined without our mission: send the setup again


_RESULT_NAMES = {getattr(M, n): n[len("MAV_RESULT_"):] for n in dir(M) if n.startswith("MAV_RESULT_")
                 and isinstance(getattr(M, n), int) and n != "MAV_RESULT_ENUM_END"}


def _finite_xy(values: Any) -> np.ndarray | None:
    """The first two components of ``values`` as floats, or None if absent or not finite."""
    if values is None:
        return None
    try:
        xy = np.array(values, dtype=float).reshape(-1)[:2]
    except (TypeError, ValueError):
        return None
    return xy if xy.shape == (2,) and np.isfinite(xy).all() else None


class Coordinator:
    """The ground station's side of one consensus mission (see the module docstring).

    Parameters
    ----------
    mission
        The validated mission file; its agents' ids are the vehicles' system ids.
    link
        Sends to the vehicles: ``send(sysid, msg)``, ``send_all(msg)``,
        ``command(sysid, command_id, *params)``, ``set_mode(sysid, mode)``; optionally
        ``stats[sysid].lost``.
    model
        The fleet model: ``vehicles[sysid]`` with ``pos_enu_m``, ``vel_enu_mps``, ``armed``,
        ``mode``, ``last_update`` (wall seconds, the ``now`` of its last update).
    speedup
        The vehicles' simulated seconds per wall second.
    override
        Run the mission even if its conditions fail (recorded).
    mission_id
        The run's CONCORD ``mission_id`` (non-zero); a random one by default.
    lost_after_s
        Wall seconds without an update after which a vehicle counts as lost.
    timeouts
        Time-outs of the preparing and starting stages.
    wall
        The monotonic wall clock (s) for the outages' wall durations, when ``now`` is not
        wall time (a station in a world's lockstep, whose ``now`` is simulated); None:
        ``now`` is.
    """

    def __init__(self, mission: Mission, link: Any, model: Any, *, speedup: float = 1.0, override: bool = False,
                 mission_id: int | None = None, lost_after_s: float = LOST_AFTER_S,
                 timeouts: Timeouts = Timeouts(), wall: Callable[[], float] | None = None) -> None:
        if not (math.isfinite(speedup) and speedup > 0):
            raise ValueError("speedup must be a positive number")
        if mission_id is None:
            mission_id = secrets.randbits(31) | 1
        if not 0 < int(mission_id) <= 0xFFFFFFFF:
            raise ValueError("mission_id must be a non-zero 32-bit number")
        self.mission, self.link, self.model = mission, link, model
        self.speedup, self.override = float(speedup), bool(override)
        self.mission_id = int(mission_id)
        self.lost_after_s, self.timeouts = float(lost_after_s), timeouts
        self._wall = wall
        #: every loss of a vehicle, in order: ``sysid``, ``lost_s`` and ``recovered_s``
        #: (mission time; None before the start, or while it is still lost) and ``wall_s``
        #: (wall seconds it was away; None while it is)
        self.outages: list[dict[str, Any]] = []
        self._lost_wall: dict[int, float] = {}
        #: the convergence conditions of the mission (checked once, here)
        self.conditions: list[Condition] = check_mission(mission)
        self.state = MissionState.IDLE
        #: every change of state after idle: wall time (the caller's ``now``), mission time, state
        self.states: list[dict[str, Any]] = []
        self.error: str | None = None  #: why the run failed (state ``failed``)
        #: the log, oldest first
        self.events: list[CoordinatorEvent] = []
        self.vehicles: dict[int, _Vehicle] = {
            a.id: _Vehicle(a.id, a.kind, n) for n, a in enumerate(mission.agents)
        }
        self.synchronous = mission.protocol in SYNCHRONOUS
        self.schedule = mission.schedule()
        self.full_graph: Graph = self.schedule.graph(0)  #: G(t_k) of the schedule before drop-outs
        self.graph: Graph = self.full_graph  #: the graph in force among the vehicles present
        self.graph_index = 0
        self.k: int | None = None  #: the last sample index sent (synchronous)
        self.t_k: float | None = None  #: its t_k, mission s
        self.next_t: float = 0.0  #: t_{k+1}, mission s
        self.broadcasts: dict[int, int] = dict.fromkeys(mission.ids, 0)  #: per agent
        self.samples: list[dict[str, Any]] = []
        self.protocol_events: list[dict[str, Any]] = []  #: broadcasts and deliveries (event-triggered)
        self.lost_deliveries = 0
        self.bad_messages = 0  #: CONCORD_STATUS and CONCORD_BROADCAST refused for a field (the first is logged)
        self.override_used = False
        self.reached_at: float | None = None  #: mission time consensus was declared
        self.consensus_since: float | None = None  #: mission time from which the criterion held then
        self._setups_sent = False
        self._auto_start = False
        self._stage_since: float | None = None
        self._clock_base: float | None = None  #: wall time of mission time 0 (with pauses taken out)
        self._paused_wall: float | None = None  #: event-triggered: when its clock stopped
        self._frozen: float | None = None  #: mission time once the run ended
        self._holding_since: float | None = None
        self._no_tree_warned: set = set()
        self._record_next = 0.0
        self._rows: dict[str, list] = {k: [] for k in ROW_KEYS}
        self._takeoff_started: float | None = None
        self._takeoff_s: float | None = None
        if self.synchronous:
            self.rounds = Rounds(mission)
        else:
            self.network = network_model(mission)
            self._queue: list[tuple[float, int, Broadcast]] = []  #: (due, order, forward)
            self._order = itertools.count()
            self._seen_broadcasts: set[tuple[int, int, int]] = set()
            self._axis_triggers = {i: [0, 0] for i in mission.ids}
            self._fired: dict[int, dict[int, tuple[bool, bool]]] = {i: {} for i in mission.ids}
        failing = self.failing_conditions()
        if failing:
            self._log(None, "warning", f"{len(failing)} condition(s) fail: "
                      + "; ".join(f"{c.source} ({c.detail})" for c in failing))

    # --- what the app reads ------------------------------------------------------------------

    def failing_conditions(self) -> list[Condition]:
        """The conditions that do not hold."""
        return [c for c in self.conditions if not c.holds]

    @property
    def settle_s(self) -> float:
        """How long (mission s) the consensus criterion must hold before the mission is done:
        one sampling period (the longest m_k h, the dwell time, or the checking period h)."""
        m = self.mission
        if m.sampling is not None:
            return max(m.sampling.multiples) * m.sampling.h_s
        if m.dwell is not None:
            return m.dwell.period_s
        return m.event.h_s

    def mission_time(self, now: float) -> float | None:
        """Mission time at wall time ``now``, s (None before the start)."""
        if self._frozen is not None:
            return self._frozen
        if self._clock_base is None:
            return None
        wall = self._paused_wall if self._paused_wall is not None else now
        return max(0.0, self.speedup * (wall - self._clock_base))

    def next_due(self) -> float | None:
        """The wall time of the next sample (synchronous) or delivery (event-triggered), so a
        caller's loop can wake for it rather than wait for its next 50 Hz step; None if none
        is scheduled (not running, paused event-triggered, nothing in flight)."""
        if not self.state.live or self._clock_base is None:
            return None
        if self.synchronous:
            due = self.next_t
        elif self._paused_wall is not None or not self._queue:
            return None
        else:
            due = self._queue[0][0]
        return self._clock_base + due / self.speedup

    def time_to_next_sample(self, now: float) -> float | None:
        """Mission seconds until t_{k+1} (synchronous, running), else None."""
        tau = self.mission_time(now)
        if not self.synchronous or tau is None or not self.state.live:
            return None
        return max(0.0, self.next_t - tau)

    @property
    def settled(self) -> bool:
        """Every vehicle has confirmed the end of the mission, shows the mode asked for and
        has no landing pending (what a caller waits for after a final state)."""
        return all(v.ended is None and v.want_mode is None and v.land_at is None for v in self.vehicles.values())

    @property
    def lost(self) -> set[int]:
        """System ids of the mission's vehicles that are lost now."""
        return {i for i, v in self.vehicles.items() if v.lost}

    def positions(self) -> np.ndarray:
        """(N, 2) latest horizontal positions in mission order (NaN where none is known)."""
        xy = np.full((len(self.vehicles), 2), np.nan)
        for v in self.vehicles.values():
            p = self._xy(v.sysid)
            if p is not None:
                xy[v.index] = p
        return xy

    def disagreement(self) -> float:
        """max ‖x_i − x_j‖ over the vehicles present, m (NaN with fewer than two)."""
        return max_pairwise_distance(self.positions()[[v.index for v in self._present()]])

    def periodic_broadcasts(self) -> dict[int, int]:
        """What periodic sampling would have sent per agent by now: one per check plus the
        first (event-triggered), or one per sample (synchronous)."""
        if self.synchronous:
            return dict(self.broadcasts)
        return {i: self._checks(i) + 1 for i in self.mission.ids}

    # --- the operator's actions ------------------------------------------------------------

    def prepare(self, now: float) -> None:
        """Arm every vehicle and take the quadrotors off to their safety height (state
        ``preparing`` → ``ready``). Raises :class:`ConditionsFailed` if the mission's
        conditions fail and there is no override, :class:`CoordinatorError` unless idle."""
        if self.state != MissionState.IDLE:
            raise CoordinatorError(f"prepare: the coordinator is {self.state}, not idle")
        self._check_conditions(now)
        self._enter(now, MissionState.PREPARING)
        self._stage_since = now
        self._log(now, "info", f"preparing {len(self.vehicles)} vehicles for {self.mission.name} "
                  f"({self.mission.protocol}, mission id {self.mission_id})")
        for v in self.vehicles.values():
            if v.kind == Kind.QUAD:
                self.link.command(v.sysid, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
        self._step_prepare(now)

    def start(self, now: float) -> None:
        """Load the mission on every vehicle and switch them all to CONSENSUS. From ``idle``
        it prepares first (and starts once ready); from ``preparing`` it starts once ready."""
        if self.state == MissionState.IDLE:
            self._auto_start = True
            try:
                self.prepare(now)
            except CoordinatorError:
                self._auto_start = False
                raise
            return
        if self.state == MissionState.PREPARING:
            self._auto_start = True
            return
        if self.state != MissionState.READY:
            raise CoordinatorError(f"start: the coordinator is {self.state}")
        self._begin_start(now)

    def pause(self, now: float) -> None:
        """Every vehicle to HOLD: robots stop, quadrotors hover (the vehicles go PAUSED)."""
        if self.state != MissionState.RUNNING:
            raise CoordinatorError(f"pause: the coordinator is {self.state}, not running")
        if not self.synchronous:
            self._paused_wall = now
        self._enter(now, MissionState.PAUSED)
        self._holding_since = None
        for v in self._present():
            self._set_mode(v, Mode.HOLD, now)
        self._log(now, "info", "paused: every vehicle to HOLD")

    def resume(self, now: float) -> None:
        """Every vehicle back to CONSENSUS (the vehicles go RUNNING)."""
        if self.state != MissionState.PAUSED:
            raise CoordinatorError(f"resume: the coordinator is {self.state}, not paused")
        if self._paused_wall is not None:
            self._clock_base += now - self._paused_wall
            self._paused_wall = None
        self._enter(now, MissionState.RUNNING)
        for v in self._present():
            self._set_mode(v, Mode.CONSENSUS, now)
        self._log(now, "info", "resumed: every vehicle to CONSENSUS")

    def abort(self, now: float) -> None:
        """End the mission as aborted: robots hold, quadrotors hover, then land after
        :data:`ABORT_HOVER_S`. Allowed in any state but ``aborted`` (after ``done`` or
        ``expired`` it only lands the quadrotors)."""
        if self.state == MissionState.ABORTED:
            raise CoordinatorError("abort: already aborted")
        before = self.state
        self._log(now, "warning", f"abort ({before})")
        ended = before in (MissionState.DONE, MissionState.EXPIRED)  # the vehicles have their end already: just land
        self._end(now, MissionState.ABORTED, M.CONCORD_STATE_ABORTED if self._setups_sent and not ended else None)
        hover_wall = ABORT_HOVER_S / self.speedup
        for v in self.vehicles.values():
            if v.kind == Kind.QUAD and not v.lost:
                v.land_at = now + hover_wall

    def stop_clock(self, now: float) -> None:
        """The ground station stops running the mission (the operator quit, a signal): the
        mission clock stays where it is now; the state and the vehicles are left as they are."""
        if self._frozen is None and self._clock_base is not None:
            self._frozen = self.mission_time(now)

    def land(self, now: float) -> None:
        """Land every quadrotor where it is (LAND), e.g. after the mission is done."""
        for v in self.vehicles.values():
            if v.kind == Kind.QUAD and not v.lost:
                v.land_at = None
                self._set_mode(v, Mode.LAND, now)
        self._log(now, "info", "landing the quadrotors")

    # --- input -------------------------------------------------------------------------------

    def handle(self, sysid: int, msg: Any, now: float) -> None:
        """A message received from ``sysid`` (call it after the model's ``update``)."""
        v = self.vehicles.get(sysid)
        if v is None:
            return
        kind = msg.get_type() if hasattr(msg, "get_type") else type(msg).__name__
        if kind in ("CONCORD_STATUS", "CONCORD_BROADCAST"):
            try:
                item = consensus_messages.decode(msg)
            except consensus_messages.ConsensusMessageError as error:
                self.bad_messages += 1
                if self.bad_messages == 1:
                    self._log(now, "warning", f"vehicle {sysid}: {kind} refused: {error}", sysid)
                return
            if isinstance(item, Status):
                self._on_status(v, item, now)
            else:
                self._on_broadcast(v, item, now)
        elif kind == "COMMAND_ACK":
            result = int(getattr(msg, "result", M.MAV_RESULT_ACCEPTED))
            if result not in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
                name = _RESULT_NAMES.get(result, str(result))
                command = int(getattr(msg, "command", -1))
                v.refusals[command] = name
                self._log(now, "warning", f"vehicle {sysid} refused command {command}: {name}", sysid)
        elif kind == "STATUSTEXT":
            text = getattr(msg, "text", "")
            text = text.decode("utf-8", "replace") if isinstance(text, (bytes, bytearray)) else str(text)
            text = text.rstrip("\x00")
            if text:
                v.last_text = text
                if int(getattr(msg, "severity", 6)) <= M.MAV_SEVERITY_WARNING:
                    self._log(now, "warning", f"vehicle {sysid}: {text}", sysid)
        elif kind == "HOME_POSITION":
            alt = getattr(msg, "altitude", None)
            if alt is not None:
                v.home_amsl_m = float(alt) / 1000.0

    def step(self, now: float) -> None:
        """Advance the mission to wall time ``now``: preparing, starting, the samples at t_k
        or the deliveries due, consensus, drop-outs, mode changes. Call it at ≥ 50 Hz."""
        state = self.state
        if state in (MissionState.RUNNING, MissionState.PAUSED):
            self._update_presence(now)
        if state == MissionState.PREPARING:
            self._step_prepare(now)
        elif state == MissionState.STARTING:
            self._step_start(now)
        elif state in (MissionState.RUNNING, MissionState.PAUSED):
            self._step_run(now)
        self._step_modes(now)
        self._step_ends(now)
        if self.state.live:
            self._record(now)

    # --- conditions and the log ----------------------------------------------------------------

    def _check_conditions(self, now: float) -> None:
        failing = self.failing_conditions()
        if not failing:
            return
        if not self.override:
            self._log(now, "error", "not started: the mission's conditions fail (no override)")
            raise ConditionsFailed(failing)
        if not self.override_used:
            self.override_used = True
            self._log(now, "warning", "override: running although conditions fail: "
                      + ", ".join(c.source for c in failing))

    def _enter(self, now: float, state: MissionState) -> None:
        """Change state, and record when (wall and mission time) in :attr:`states`."""
        self.state = state
        self.states.append({"wall_s": now, "t_s": self.mission_time(now), "state": state})

    def _log(self, now: float | None, level: str, text: str, sysid: int | None = None) -> None:
        tau = self.mission_time(now) if now is not None else None
        self.events.append(CoordinatorEvent(now, tau, level, text, sysid))

    def _fail(self, now: float, text: str) -> None:
        self.error = text
        self._enter(now, MissionState.FAILED)
        self._log(now, "error", text)

    # --- preparing -----------------------------------------------------------------------------

    def _state_of(self, sysid: int) -> Any:
        return getattr(self.model, "vehicles", {}).get(sysid)

    def _xy(self, sysid: int) -> np.ndarray | None:
        vs = self._state_of(sysid)
        return None if vs is None else _finite_xy(getattr(vs, "pos_enu_m", None))

    def _z(self, sysid: int) -> float:
        vs = self._state_of(sysid)
        pos = getattr(vs, "pos_enu_m", None) if vs is not None else None
        try:
            return float(np.asarray(pos, dtype=float).reshape(-1)[2])
        except (TypeError, ValueError, IndexError):
            return math.nan

    def _why(self, v: _Vehicle, command: int | None = None) -> str:
        """What the vehicle last said: a refusal of ``command`` and its last STATUSTEXT."""
        parts = []
        if command is not None and command in v.refusals:
            parts.append(f"command {command} {v.refusals[command]}")
        if v.last_text:
            parts.append(f"last STATUSTEXT {v.last_text!r}")
        return "; ".join(parts) if parts else "no answer"

    def _due(self, v: _Vehicle, what: str, now: float) -> bool:
        """Whether ``what`` should be sent to ``v`` now (never sent, or RETRY_S ago); marks it sent."""
        last = v.sent.get(what)
        if last is not None and now - last < RETRY_S:
            return False
        v.sent[what] = now
        return True

    def _up(self, v: _Vehicle) -> bool:
        vs = self._state_of(v.sysid)
        if vs is None or not getattr(vs, "armed", False):
            return False
        if v.kind == Kind.ROVER:
            return True
        if getattr(vs, "mode", None) is Mode.TAKEOFF:
            return False
        height, z = safety_height_m(self.mission.protocol), self._z(v.sysid)
        if v.home_amsl_m is None:  # took off to its own MIS_TAKEOFF_ALT: high enough will do
            return z >= height - TAKEOFF_TOLERANCE_M
        return abs(z - height) <= TAKEOFF_TOLERANCE_M

    def _step_prepare(self, now: float) -> None:
        height = safety_height_m(self.mission.protocol)
        waiting = []
        for v in self.vehicles.values():
            vs = self._state_of(v.sysid)
            if vs is None:
                waiting.append((v, "not heard from"))
                continue
            if not getattr(vs, "armed", False):
                if v.armed_at is not None:
                    self._fail(now, f"prepare: vehicle {v.sysid} ({v.kind}) disarmed while preparing "
                               f"({self._why(v, M.MAV_CMD_COMPONENT_ARM_DISARM)})")
                    return
                if self._due(v, "arm", now):
                    self.link.command(v.sysid, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
                waiting.append((v, "arming"))
                continue
            if v.armed_at is None:
                v.armed_at = now
                if v.kind == Kind.QUAD and self._takeoff_started is None:
                    self._takeoff_started = now
            if self._up(v):
                continue
            if now - v.armed_at > self.timeouts.wall(self.timeouts.takeoff_s, self.speedup):
                self._fail(now, f"prepare: quadrotor {v.sysid} did not reach its safety height {height:g} m "
                           f"within {self.timeouts.takeoff_s:g} s (at {self._z(v.sysid):.2f} m; "
                           f"{self._why(v, M.MAV_CMD_NAV_TAKEOFF)})")
                return
            climbing = getattr(vs, "mode", None) is Mode.TAKEOFF
            # wait a little for HOME_POSITION (asked for at prepare), but not so long in sim
            # time that the vehicle disarms for not taking off (COM_DISARM_PRFLT, 10 s)
            home_wait = min(RETRY_S, HOME_WAIT_S / self.speedup)
            if v.home_amsl_m is None and now - v.armed_at < home_wait:
                waiting.append((v, "taking off"))
                continue
            if not climbing and self._due(v, "takeoff", now):
                if v.home_amsl_m is None:
                    if "no home" not in v.sent:
                        v.sent["no home"] = now
                        self._log(now, "warning", f"quadrotor {v.sysid}: no HOME_POSITION yet; taking off to "
                                  "its MIS_TAKEOFF_ALT, CONSENSUS then flies it at the safety height", v.sysid)
                    alt = math.nan
                else:
                    alt = v.home_amsl_m + height
                self.link.command(v.sysid, M.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0.0, math.nan, math.nan, math.nan, alt)
            waiting.append((v, "taking off"))
        if not waiting:
            if self._takeoff_started is not None:
                self._takeoff_s = self.speedup * (now - self._takeoff_started)
            self._enter(now, MissionState.READY)
            self._log(now, "info", "ready: every vehicle armed"
                      + (f", quadrotors at {height:g} m" if any(v.kind == Kind.QUAD for v in self.vehicles.values())
                         else ""))
            if self._auto_start:
                self._begin_start(now)
            return
        unarmed = [(v, why) for v, why in waiting if why in ("not heard from", "arming")]
        if unarmed and now - self._stage_since > self.timeouts.arm_wall_s:
            v, why = unarmed[0]
            detail = "never heard from" if why == "not heard from" else self._why(v, M.MAV_CMD_COMPONENT_ARM_DISARM)
            others = f" (and {len(unarmed) - 1} more)" if len(unarmed) > 1 else ""
            self._fail(now, f"prepare: vehicle {v.sysid} ({v.kind}) not armed within "
                       f"{self.timeouts.arm_wall_s:g} s: {detail}{others}")

    # --- starting ------------------------------------------------------------------------------

    def _setup_message(self, v: _Vehicle) -> Any:
        m = self.mission
        if m.sampling is not None:
            h = m.sampling.h_s
        elif m.dwell is not None:
            h = m.dwell.period_s
        else:
            h = m.event.h_s
        event = m.event is not None
        return MissionSetup(
            v.sysid, self.mission_id, m.protocol, len(m.agents), float(h),
            sigma=float(m.event.sigma) if event else math.nan,
            start_offset_s=float(m.agent(v.sysid).start_s) if event else 0.0,
            rotate_speed_mps=float(m.dwell.rotate_speed_mps if m.dwell is not None else 0.2),
            safety_height_m=float(safety_height_m(m.protocol))).message()

    def _loaded(self, v: _Vehicle) -> bool:
        """Its last status is for this mission and says READY (or later)."""
        s = v.status
        return s is not None and s.mission_id == self.mission_id and s.state != M.CONCORD_STATE_IDLE

    def _begin_start(self, now: float) -> None:
        self._check_conditions(now)
        self._enter(now, MissionState.STARTING)
        self._stage_since = now
        self._setups_sent = True
        for v in self.vehicles.values():
            v.sent.pop("setup", None)
        self._log(now, "info", f"loading mission {self.mission_id} on every vehicle")
        self._step_start(now)

    def _step_start(self, now: float) -> None:
        waiting = []
        for v in self.vehicles.values():
            if self._loaded(v) and v.status.state == M.CONCORD_STATE_READY:
                continue
            waiting.append(v)
            if self._due(v, "setup", now):
                self.link.send(v.sysid, self._setup_message(v))
        if waiting:
            if now - self._stage_since > self.timeouts.ready_wall_s:
                v = waiting[0]
                said = STATUS_NAMES.get(v.status.state, "?") if v.status is not None else "no CONCORD_STATUS"
                if v.status is not None and v.status.mission_id != self.mission_id:
                    said += f" for mission {v.status.mission_id}"
                self._fail(now, f"start: vehicle {v.sysid} ({v.kind}) not READY within "
                           f"{self.timeouts.ready_wall_s:g} s ({said}; {self._why(v)})")
            return
        self._clock_base = now
        self._enter(now, MissionState.RUNNING)
        self._record_next = 0.0
        for v in self.vehicles.values():
            self._set_mode(v, Mode.CONSENSUS, now)
        self._log(now, "info", "started: every vehicle to CONSENSUS (mission time 0)")
        self._step_run(now)

    # --- running -------------------------------------------------------------------------------

    def _present(self) -> list[_Vehicle]:
        """The vehicles taking part now (not lost), in mission order."""
        return [v for v in self.vehicles.values() if not v.lost]

    def _graph_among(self, graph: Graph, present: Iterable[_Vehicle]) -> Graph:
        keep = {v.sysid for v in present}
        gone = [i for i in graph.ids if i not in keep]
        return graph.without(gone) if gone else graph

    def _warn_no_tree(self, now: float, graph: Graph, index: int) -> None:
        if graph.size == len(self.vehicles) or graph.size == 0 or graph.has_spanning_tree():
            return
        key = (graph.ids, index)
        if key in self._no_tree_warned:
            return
        self._no_tree_warned.add(key)
        name = f"G{index}" if self.synchronous else "the graph"
        self._log(now, "warning", f"no directed spanning tree remains in {name} among vehicles "
                  f"{', '.join(map(str, graph.ids))}: consensus of all of them is not guaranteed")

    def _update_presence(self, now: float) -> None:
        stats = getattr(self.link, "stats", None) or {}
        changed = False
        for v in self.vehicles.values():
            vs = self._state_of(v.sysid)
            flagged = bool(getattr(stats.get(v.sysid), "lost", False)) if hasattr(stats, "get") else False
            last = getattr(vs, "last_update", None) if vs is not None else None
            stale = last is None or now - float(last) > self.lost_after_s
            lost = flagged or stale
            if lost and not v.lost:
                v.lost, changed = True, True
                self._log(now, "warning", f"vehicle {v.sysid} lost: removed from the graph", v.sysid)
                self.outages.append({"sysid": v.sysid, "lost_s": self.mission_time(now), "recovered_s": None,
                                     "wall_s": None})
                self._lost_wall[v.sysid] = self._wall_now(now)
            elif not lost and v.lost:
                v.lost, changed = False, True
                outage = next(o for o in reversed(self.outages) if o["sysid"] == v.sysid)
                outage["recovered_s"] = self.mission_time(now)
                outage["wall_s"] = round(self._wall_now(now) - self._lost_wall.pop(v.sysid), 3)
                self._log(now, "info", f"vehicle {v.sysid} is back: it rejoins", v.sysid)
                self._rejoin(v, now)
        if changed:
            self.graph = self._graph_among(self.full_graph, self._present())
            self._warn_no_tree(now, self.graph, self.graph_index)

    def _wall_now(self, now: float) -> float:
        """Wall seconds at ``now``: the wall clock given, or ``now`` itself."""
        return self._wall() if self._wall is not None else now

    def _rejoin(self, v: _Vehicle, now: float) -> None:
        """A vehicle heard again: give it the mission again if it lost it, and the mode."""
        s = v.status
        if s is None or s.mission_id != self.mission_id or s.state in (M.CONCORD_STATE_IDLE,):
            v.need_setup = True
            v.sent.pop("setup", None)
        want = Mode.CONSENSUS if self.state == MissionState.RUNNING else Mode.HOLD
        self._set_mode(v, want, now)

    def _step_run(self, now: float) -> None:
        tau = self.mission_time(now)
        for v in self._present():
            if v.need_setup:
                if self._loaded(v):
                    v.need_setup = False
                    if self.state == MissionState.RUNNING:
                        self._set_mode(v, Mode.HOLD, now)  # out and back in to start the new setup
                        self._set_mode(v, Mode.CONSENSUS, now)
                elif self._due(v, "setup", now):
                    self.link.send(v.sysid, self._setup_message(v))
        if tau >= self.mission.duration_s - EPS_S:
            self._log(now, "warning", f"duration {self.mission.duration_s:g} s over without consensus")
            self._end(now, MissionState.EXPIRED, M.CONCORD_STATE_ABORTED)
            return
        if self.synchronous:
            while tau + EPS_S >= self.next_t:
                self._sample(now, tau)
        else:
            self._deliver(now, tau)
        if self.state == MissionState.RUNNING:
            self._detect(now, tau)

    def _detect(self, now: float, tau: float) -> None:
        present = [v for v in self._present() if self._xy(v.sysid) is not None]
        if not present:
            self._holding_since = None
            return
        xy = np.array([self._xy(v.sysid) for v in present])
        ok = bool(in_consensus([v.kind for v in present], xy, self.mission.tolerance_m))
        if not ok:
            self._holding_since = None
            return
        if self._holding_since is None:
            self._holding_since = tau
        if tau - self._holding_since + EPS_S >= self.settle_s:
            self.reached_at, self.consensus_since = tau, self._holding_since
            self._log(now, "info", f"consensus: the criterion has held since {self._holding_since:.2f} s "
                      f"(spread {self.disagreement():.3f} m)")
            self._end(now, MissionState.DONE, M.CONCORD_STATE_DONE)

    # --- synchronous rounds --------------------------------------------------------------------

    def _sample(self, now: float, tau: float) -> None:
        m = self.mission
        t_k = self.next_t
        present = [v for v in self._present() if self._xy(v.sysid) is not None]
        missing = [v.sysid for v in self._present() if self._xy(v.sysid) is None]
        r = self.rounds.next(t_k, among={v.sysid for v in present})
        k, index, period = r.k, r.graph_index, r.period_s
        for sysid in missing:
            self._log(now, "warning", f"vehicle {sysid}: no position to sample at t_{k}", sysid)
        self.graph_index, self.full_graph, self.graph = index, r.full_graph, r.graph
        graph = r.graph
        self._warn_no_tree(now, graph, index)
        beta = r.beta if r.beta is not None else math.nan
        alpha = r.alpha if r.alpha is not None else math.nan
        second = m.protocol == Protocol.SAMPLED_SECOND_ORDER
        xy = {v.sysid: self._xy(v.sysid) for v in present}
        vel = {v.sysid: self._velocity(v.sysid) if second else np.full(2, np.nan) for v in present}
        t_k_ms, t_next_ms = int(round(t_k * 1000.0)), int(round((t_k + period) * 1000.0))
        for v in present:
            i = v.sysid
            neighbours = graph.neighbours(i)
            row = graph.index(i)
            self.link.send(i, SampleRound(
                i, self.mission_id, k, t_k_ms, t_next_ms, beta, alpha, len(neighbours), index & 0xFF,
                float(xy[i][0]), float(xy[i][1]), float(vel[i][0]), float(vel[i][1])).message())
            for j in neighbours:
                self.link.send(i, NeighbourState(
                    i, self.mission_id, k, j, float(graph.adjacency[row, graph.index(j)]), float(xy[j][0]),
                    float(xy[j][1]), float(vel[j][0]), float(vel[j][1])).message())
            self.broadcasts[i] += 1
        self.samples.append({
            **r.record(), "sampled_s": tau, "agents": [v.sysid for v in present],
            "positions": {str(i): [float(c) for c in p] for i, p in xy.items()},
        })
        self.k, self.t_k = k, t_k
        self.next_t = t_k + period
        if self.next_t <= tau:
            self._log(now, "warning", f"sample {k} was {tau - t_k:.2f} s late: the clock starts again from now")
            self.next_t = tau + period

    def _velocity(self, sysid: int) -> np.ndarray:
        vs = self._state_of(sysid)
        vel = _finite_xy(getattr(vs, "vel_enu_mps", None)) if vs is not None else None
        return vel if vel is not None else np.zeros(2)

    # --- event-triggered: the network ------------------------------------------------------------

    def _on_broadcast(self, v: _Vehicle, msg: Broadcast, now: float) -> None:
        if self.synchronous or not self.state.live or v.lost:
            return
        if msg.target != 0 or msg.mission_id != self.mission_id:
            return
        if msg.sender != v.sysid:
            self._log(now, "warning", f"vehicle {v.sysid} broadcast as {msg.sender}: dropped", v.sysid)
            return
        key = (v.sysid, msg.seq, msg.t_sample_ms)
        if key in self._seen_broadcasts:
            return  # a duplicate datagram
        self._seen_broadcasts.add(key)
        tau = self.mission_time(now)
        fired = (msg.x_fired, msg.y_fired)
        self.broadcasts[v.sysid] += 1
        start_ms = int(round(self.mission.agent(v.sysid).start_s * 1000.0))
        if abs(msg.t_sample_ms - start_ms) > 1:  # a trigger, not the first sample at t_0^i
            self._fired[v.sysid][msg.t_sample_ms] = fired
            for axis in (0, 1):
                self._axis_triggers[v.sysid][axis] += int(fired[axis])
        graph = self._graph_among(self.schedule.graph(0), self._present())
        # τ counts from the sample on the sender's clock, which agrees with mission time to
        # within a batch (a sample "from the future" or long past is counted from its arrival)
        sampled = msg.t_sample_ms / 1000.0
        if not tau - self.mission.event.h_s <= sampled <= tau + self.mission.event.h_s:
            sampled = tau
        b = self.network.broadcast(v.sysid, sampled, graph)
        self._push(max(tau, sampled + b.delay_s), msg.forwarded(v.sysid, math.nan))  # the echo
        row = graph.index(v.sysid)
        for d in b.deliveries:
            weight = float(graph.adjacency[graph.index(d.receiver), row])
            self._push(max(tau, d.arrival_s), msg.forwarded(d.receiver, weight))
        self.lost_deliveries += len(b.lost)
        self.protocol_events.append({
            "t_s": sampled, "agent": v.sysid, "kind": "broadcast", "x": fired[0], "y": fired[1],
            "value_x": msg.x if fired[0] else None, "value_y": msg.y if fired[1] else None,
            "delay_s": b.delay_s, "seq": msg.seq,
            "received_s": tau, "lost": list(b.lost),
        })

    def _push(self, due: float, forward: Broadcast) -> None:
        heapq.heappush(self._queue, (due, next(self._order), forward))

    def _deliver(self, now: float, tau: float) -> None:
        while self._queue and self._queue[0][0] <= tau + EPS_S:
            due, _, forward = heapq.heappop(self._queue)
            if self.vehicles[forward.target].lost:
                self.lost_deliveries += 1
                continue
            self.link.send(forward.target, forward.message())
            self.protocol_events.append({
                "t_s": due, "agent": forward.target, "kind": "delivery", "from": forward.sender,
                "x": forward.x_fired, "y": forward.y_fired, "seq": forward.seq, "sent_s": tau,
            })

    def _checks(self, sysid: int) -> int:
        s = self.vehicles[sysid].status
        return s.checks if s is not None and s.mission_id == self.mission_id else 0

    # --- statuses, modes, the end ------------------------------------------------------------------

    def _on_status(self, v: _Vehicle, status: Status, now: float) -> None:
        old, v.status = v.status, status
        ours = status.mission_id == self.mission_id
        if ours and (old is None or old.mission_id != status.mission_id or old.state != status.state):
            if self.state not in (MissionState.IDLE, MissionState.PREPARING, MissionState.READY):
                self._log(now, "info", f"vehicle {v.sysid}: {STATUS_NAMES.get(status.state, status.state)}",
                          v.sysid)

    def _set_mode(self, v: _Vehicle, mode: Mode, now: float) -> None:
        self.link.set_mode(v.sysid, mode)
        v.want_mode, v.mode_attempts = mode, 1
        v.sent["mode"] = now

    def _step_modes(self, now: float) -> None:
        for v in self.vehicles.values():
            if v.land_at is not None and now >= v.land_at:
                v.land_at = None
                if not v.lost:
                    self._set_mode(v, Mode.LAND, now)
                    self._log(now, "info", f"quadrotor {v.sysid} lands", v.sysid)
            if v.want_mode is None or v.lost:
                continue
            vs = self._state_of(v.sysid)
            if vs is not None and getattr(vs, "mode", None) is v.want_mode:
                v.want_mode = None
                continue
            if now - v.sent.get("mode", -math.inf) < RETRY_S:
                continue
            if v.mode_attempts >= MAX_ATTEMPTS:
                self._log(now, "warning", f"vehicle {v.sysid} did not switch to {v.want_mode.label} "
                          f"({self._why(v, M.MAV_CMD_DO_SET_MODE)})", v.sysid)
                v.want_mode = None
                continue
            self.link.set_mode(v.sysid, v.want_mode)
            v.mode_attempts += 1
            v.sent["mode"] = now

    def _end(self, now: float, state: MissionState, final: int | None) -> None:
        """Stop the run in ``state``; with ``final`` the vehicles get the end-of-mission setup."""
        self._frozen = self.mission_time(now)
        if self.state.live and self._frozen is not None:
            self._record(now, force=True)
        self._enter(now, state)
        for v in self.vehicles.values():
            v.need_setup = False
            if final is not None:
                v.ended = final
                v.sent.pop("end", None)
            if not v.lost:
                self._set_mode(v, Mode.HOLD, now)
        self._step_ends(now)
        what = {MissionState.DONE: "done", MissionState.EXPIRED: "ended (consensus not reached)",
                MissionState.ABORTED: "aborted"}[state]
        kinds = {v.kind for v in self.vehicles.values()}
        holds = [w for k, w in ((Kind.ROVER, "robots hold"), (Kind.QUAD, "quadrotors hover")) if k in kinds]
        if state == MissionState.ABORTED and Kind.QUAD in kinds:
            holds[-1] += ", then land"
        self._log(now, "info" if state == MissionState.DONE else "warning", f"mission {what}: " + ", ".join(holds))

    def _step_ends(self, now: float) -> None:
        for v in self.vehicles.values():
            if v.ended is None or v.lost:
                continue
            s = v.status
            if s is not None and s.mission_id == self.mission_id and s.state == v.ended:
                v.ended = None
                continue
            if self._due(v, "end", now):
                self.link.send(v.sysid, MissionEnd(v.sysid, self.mission_id, v.ended == M.CONCORD_STATE_DONE).message())
                v.sent.setdefault("end since", now)
                if now - v.sent["end since"] > self.timeouts.ready_wall_s:
                    self._log(now, "warning", f"vehicle {v.sysid} did not confirm the end of the mission", v.sysid)
                    v.ended = None

    # --- the record ----------------------------------------------------------------------------------

    def _record(self, now: float, force: bool = False) -> None:
        tau = self.mission_time(now)
        if tau is None or (not force and tau + EPS_S < self._record_next):
            return
        if self._rows["t"] and tau <= self._rows["t"][-1]:
            return
        self._record_next = tau + RECORD_STEP_S
        n = len(self.vehicles)
        xy, z = np.full((n, 2), np.nan), np.full(n, np.nan)
        vel, heading, att = np.full((n, 2), np.nan), np.full(n, np.nan), np.full((n, 3), np.nan)
        wheels, duty = np.full((n, 2), np.nan), np.full((n, 4), np.nan)
        for v in self.vehicles.values():
            vs = self._state_of(v.sysid)
            if vs is None:
                continue
            p = _finite_xy(getattr(vs, "pos_enu_m", None))
            if p is not None:
                xy[v.index] = p
            z[v.index] = self._z(v.sysid)
            w = _finite_xy(getattr(vs, "vel_enu_mps", None))
            if w is not None:
                vel[v.index] = w
            h = getattr(vs, "heading_rad", None)
            heading[v.index] = float(h) if isinstance(h, (int, float)) else np.nan
            a = getattr(vs, "attitude", None)
            try:
                att[v.index] = np.asarray(a, dtype=float).reshape(3)
            except (TypeError, ValueError):
                pass
            if v.kind == Kind.ROVER:
                wheels[v.index] = getattr(vs, "wheel_mps", (np.nan, np.nan))
            else:
                pwm = tuple(getattr(vs, "pwm_us", ()))[:4]
                if len(pwm) == 4:
                    duty[v.index] = pwm_us_to_duty_pct(pwm)
        for key, value in zip(ROW_KEYS, (tau, xy, z, vel, heading, att, wheels, duty)):
            self._rows[key].append(value)

    def _check_events(self) -> list[dict[str, Any]]:
        """The trigger checks t_0^i + k h, k = 1..(its check count), and which axes fired."""
        if self.synchronous:
            return []
        h = self.mission.event.h_s
        out = []
        for a in self.mission.agents:
            fired = self._fired[a.id]
            for k in range(1, self._checks(a.id) + 1):
                t = a.start_s + k * h
                ms = int(round(t * 1000.0))
                x, y = fired.get(ms, fired.get(ms - 1, fired.get(ms + 1, (False, False))))
                out.append({"t_s": t, "agent": a.id, "kind": "check", "x": x, "y": y})
        return out

    def run(self) -> CoordinatorRun:
        """The run so far as a :class:`CoordinatorRun` (times and positions recorded from the start)."""
        r = self._rows
        n = len(self.vehicles)
        times = np.array(r["t"], dtype=float)
        arrays = {
            "xy": np.array(r["xy"]).reshape(-1, n, 2), "z": np.array(r["z"]).reshape(-1, n),
            "vel": np.array(r["vel"]).reshape(-1, n, 2), "heading": np.array(r["heading"]).reshape(-1, n),
            "att": np.array(r["att"]).reshape(-1, n, 3), "wheels": np.array(r["wheels"]).reshape(-1, n, 2),
            "duty": np.array(r["duty"]).reshape(-1, n, 4),
        }
        events = sorted(self.protocol_events + self._check_events(), key=lambda e: e["t_s"])
        extra: dict[str, Any] = {}
        checks = None
        if not self.synchronous:
            checks = {i: self._checks(i) for i in self.mission.ids}
            extra = {
                "periodic_broadcasts": {str(i): c + 1 for i, c in checks.items()},
                "axis_triggers": {str(i): {"x": v[0], "y": v[1]} for i, v in self._axis_triggers.items()},
                "lost_deliveries": self.lost_deliveries,
            }
        return CoordinatorRun(
            self.mission, times, arrays["xy"], list(self.samples), events, dict(self.broadcasts), checks, extra,
            altitudes=arrays["z"], velocities=arrays["vel"], headings=arrays["heading"], attitudes=arrays["att"],
            wheel_speeds=arrays["wheels"], duties=arrays["duty"], limits=self._limits(arrays),
        )

    def _limits(self, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
        """Of :class:`sitl.fleet.FleetRun`'s limits, those the telemetry shows."""
        out: dict[str, Any] = {}
        kinds = np.array([a.kind for a in self.mission.agents])
        robots, quads = kinds == Kind.ROVER, kinds == Kind.QUAD
        if self._takeoff_s is not None:
            out["takeoff_s"] = self._takeoff_s
        xy = arrays["xy"]
        wheels = np.abs(arrays["wheels"][:, robots])
        if robots.any() and np.isfinite(wheels).any():
            out["max_wheel_speed_mps"] = float(np.nanmax(wheels))
        duty = arrays["duty"][:, quads]
        if quads.any() and np.isfinite(duty).any():
            out["pwm_duty_range"] = [float(np.nanmin(duty)), float(np.nanmax(duty))]
        if robots.sum() > 1 and len(xy):
            r = xy[:, robots]
            d = np.linalg.norm(r[:, :, None] - r[:, None], axis=-1)
            iu = np.triu_indices(r.shape[1], 1)
            pairs = d[:, iu[0], iu[1]]
            if np.isfinite(pairs).any():
                out["min_robot_separation_m"] = float(np.nanmin(pairs))
        if quads.any() and len(xy):
            tilt = np.abs(arrays["att"][:, quads, :2])
            if np.isfinite(tilt).any():
                out["max_tilt_deg"] = float(np.degrees(np.nanmax(tilt)))
            out["final_altitude_m"] = {
                str(a.id): float(self._z(a.id)) for a, q in zip(self.mission.agents, quads) if q
            }
        return out

    @property
    def recorded(self) -> bool:
        """Whether the mission ran long enough to record anything (times, positions)."""
        return bool(self._rows["t"])

    def summary(self) -> dict[str, Any]:
        """The fields of ``concord mission simulate --json`` for this run (with ``model`` =
        ``"mavlink"``), plus ``state``, ``mission_id``, ``speedup``, ``override``, ``lost``
        (the vehicles lost at the end) and ``outages`` (every loss, :attr:`outages`). Before
        anything was recorded (:attr:`recorded`: it never started) only the mission's
        name, protocol, model and duration stand beside those, with ``reached`` false."""
        if self.recorded:
            out = self.run().summary()
            out["reached"] = self.reached_at is not None
            if out["reached"] and out["time_to_consensus_s"] is None:  # a lost vehicle's last position
                out["time_to_consensus_s"] = self.consensus_since
        else:
            m = self.mission
            out = {"name": m.name, "protocol": m.protocol, "model": "mavlink", "duration_s": m.duration_s,
                   "reached": False, "time_to_consensus_s": None}
        out["conditions"] = [c.as_dict() for c in self.conditions]
        out.update({
            "state": self.state,
            "mission_id": self.mission_id,
            "speedup": self.speedup,
            "override": self.override_used,
            "lost": sorted(self.lost),
            "outages": [dict(o) for o in self.outages],
        })
        if self.error:
            out["error"] = self.error
        return out

    def record(self) -> dict[str, Any]:
        """Everything about the run, JSON-ready: the mission, the conditions, the override,
        the state changes, the times and positions, the samples, the protocol's events,
        broadcasts and the log; before anything was recorded (:attr:`recorded`), the
        mission's name, the states, the error and the log."""
        if not self.recorded:
            return {"mission": self.mission.name, "state": self.state, "states": list(self.states),
                    "error": self.error, "events": [e.as_dict() for e in self.events]}
        run = self.run()
        return {
            "mission": self.mission.name,
            "source": self.mission.source,
            "protocol": self.mission.protocol,
            "mission_id": self.mission_id,
            "speedup": self.speedup,
            "state": self.state,
            "states": list(self.states),
            "error": self.error,
            "override": self.override_used,
            "conditions": [c.as_dict() for c in self.conditions],
            "times": run.times.tolist(),
            "positions": np.where(np.isfinite(run.positions), run.positions, None).tolist(),
            "samples": run.samples,
            "protocol_events": run.events,
            "broadcasts": {str(i): n for i, n in run.broadcasts.items()},
            "outages": [dict(o) for o in self.outages],
            "events": [e.as_dict() for e in self.events],
        }
