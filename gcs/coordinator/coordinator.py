"""The coordinator's states and the operator's actions: preparing, starting, running,
pausing and the end, each stage driving the parts that do its work (bring-up, setups,
presence, modes, the protocol's part, the outcome; see :mod:`gcs.coordinator` for the
whole)."""

from __future__ import annotations

import secrets
from collections.abc import Callable, Sequence

from gcs.coordinator.bringup import BringUp
from gcs.coordinator.clock import MissionClock
from gcs.coordinator.common import (
    ABORT_HOVER_S,
    EPS_S,
    LOST_AFTER_S,
    Agent,
    ConditionsFailed,
    CoordinatorError,
    FleetModelLike,
    Link,
    M,
    RunLog,
    Timeouts,
)
from gcs.coordinator.graphs import GraphState
from gcs.coordinator.modes import Modes
from gcs.coordinator.network import EventNetwork
from gcs.coordinator.outcome import Outcome
from gcs.coordinator.presence import Presence
from gcs.coordinator.recorder import Recorder
from gcs.coordinator.reports import Reports
from gcs.coordinator.rounds import SampledRounds
from gcs.coordinator.setups import Setups
from gcs.coordinator.view import FleetView
from mission import protocols
from mission.command_line import Record
from mission.files.missionfile import Mission
from mission.maths.conditions import Condition, check_mission
from mission.vocabulary import Kind, MissionState
from mission.wire.modes import Mode


class Coordinator:
    """The ground station's side of one consensus mission (see :mod:`gcs.coordinator`).

    Parameters
    ----------
    mission
        The validated mission file; its agents' ids are the vehicles' system ids.
    link
        Sends to the vehicles (:class:`~gcs.coordinator.common.Link`): ``send(sysid, msg)``,
        ``command(sysid, command_id, *params)``, ``set_mode(sysid, mode)``; optionally
        ``stats[sysid].lost``.
    model
        The fleet model (:class:`~gcs.coordinator.common.FleetModelLike`): ``vehicles[sysid]``
        with ``pos_enu_m``, ``vel_enu_mps``, ``armed``, ``mode``, ``last_update`` (the
        ``now`` of its last update).
    override
        Run the mission even if its conditions fail (recorded).
    mission_id
        The run's CONCORD ``mission_id`` (non-zero); a random one by default.
    lost_after_s
        Seconds without an update after which a vehicle counts as lost (simulated, and of
        ``wall_floor`` too when given: :func:`mission.clock.lost`).
    timeouts
        Time-outs of the preparing and starting stages.
    wall
        The monotonic wall clock (s), for the outages' wall durations; None: ``now`` is used.
    wall_floor
        A free-running station's wall clock: a vehicle is lost only after ``lost_after_s`` of
        it too, so one that runs behind the paced clock is not. None (lockstep): simulated
        time alone decides, the same on every machine.

    Every ``now`` it is given is simulated seconds (:mod:`mission.clock`), whatever the pace:
    its time-outs, retries and mission time all count them.
    """

    def __init__(self, mission: Mission, link: Link, model: FleetModelLike, *,
                 override: bool = False, mission_id: int | None = None, lost_after_s: float = LOST_AFTER_S,
                 timeouts: Timeouts = Timeouts(), wall: Callable[[], float] | None = None,
                 wall_floor: Callable[[], float] | None = None) -> None:
        if mission_id is None:
            mission_id = secrets.randbits(31) | 1
        if not 0 < int(mission_id) <= 0xFFFFFFFF:
            raise ValueError("mission_id must be a non-zero 32-bit number")
        self.mission, self.link, self.model = mission, link, model
        self.override = bool(override)
        self.clock = MissionClock()  #: mission time
        self.mission_id = int(mission_id)
        self.lost_after_s, self.timeouts = float(lost_after_s), timeouts
        #: the convergence conditions of the mission (checked once, here)
        self.conditions: list[Condition] = check_mission(mission)
        self.state = MissionState.IDLE
        self.log = RunLog(self.clock)  #: every event and every change of state
        self.vehicles: dict[int, Agent] = {
            a.id: Agent(a.id, a.kind, n) for n, a in enumerate(mission.agents)
        }
        self.synchronous = mission.protocol.synchronous
        self.view = FleetView(model)
        self.graphs = GraphState(mission, self.synchronous, self.log.add)
        self.recorder = Recorder(mission, list(self.vehicles.values()), self.view)
        #: the protocol's part: the sampling clock (synchronous) or the network (asynchronous)
        self.protocol: SampledRounds | EventNetwork
        if self.synchronous:
            self.protocol = SampledRounds(mission, self.mission_id, link, self.view, self.graphs, self.log.add)
        else:
            self.protocol = EventNetwork(mission, self.mission_id, link, self.vehicles, self.graphs, self.log.add)
        self.reports = Reports(self.mission_id, self.clock, self.log.add)  #: what the vehicles tell
        self._auto_start = False
        self._stage_since: float | None = None
        self.bringup = BringUp(mission, link, self.view, self.vehicles, timeouts, self.log.add)
        self.modes = Modes(link, self.view, self.vehicles, self.log.add)  #: the modes asked of the vehicles
        #: the mission's setups and the end-of-mission ones
        self.setups = Setups(mission, self.mission_id, link, self.vehicles, self.modes, timeouts, self.log.add)
        #: which vehicles take part now, and every loss
        self.presence = Presence(link, self.view, self.vehicles, self.lost_after_s, self.clock, wall, wall_floor,
                                 self.log.add)
        #: how the run turns out: consensus, the agreement, the error; its summary and record
        self.outcome = Outcome(mission, self.mission_id, self.conditions, self.vehicles, self.view,
                               self.log, self.clock, self.recorder, self.protocol, self.bringup, self.presence,
                               self.reports)
        failing = self.failing_conditions()
        if failing:
            self.log.add(None, "warning", f"{len(failing)} condition(s) fail: "
                         + "; ".join(f"{c.source} ({c.detail})" for c in failing))

    # --- what the app reads ------------------------------------------------------------------

    def failing_conditions(self) -> list[Condition]:
        """The conditions that do not hold."""
        return [c for c in self.conditions if not c.holds]

    @property
    def k(self) -> int | None:
        """The last sample index sent (synchronous; None before the first, and asynchronous)."""
        return self.protocol.k if isinstance(self.protocol, SampledRounds) else None

    @property
    def t_k(self) -> float | None:
        """Its t_k, mission s (synchronous)."""
        return self.protocol.t_k if isinstance(self.protocol, SampledRounds) else None

    @property
    def next_t(self) -> float:
        """t_{k+1}, mission s (synchronous; 0 otherwise)."""
        return self.protocol.next_t if isinstance(self.protocol, SampledRounds) else 0.0

    @property
    def broadcasts(self) -> dict[int, int]:
        """Per agent: the rounds sent to it (synchronous) or its broadcasts heard (asynchronous)."""
        return self.protocol.broadcasts

    @property
    def samples(self) -> Sequence[Record]:
        """Every round sent (synchronous): k, t_k, when sampled, graph, the common values, who took part."""
        return self.protocol.samples

    @property
    def protocol_events(self) -> Sequence[Record]:
        """Broadcasts and deliveries (asynchronous)."""
        return self.protocol.protocol_events

    def next_due(self) -> float | None:
        """The ``now`` of the next sample (synchronous) or delivery (asynchronous), so a
        caller's loop can wake for it rather than wait for its next 50 Hz step; None if none
        is scheduled (not running, paused asynchronous, nothing in flight)."""
        if not self.state.live or not self.clock.running:
            return None  # (only an asynchronous clock stops while paused)
        due = self.protocol.next_due_s()
        return None if due is None else self.clock.at(due)

    def time_to_next_sample(self, now: float) -> float | None:
        """Mission seconds until t_{k+1} (synchronous, running), else None."""
        tau = self.clock.time(now)
        if not self.synchronous or tau is None or not self.state.live:
            return None
        return max(0.0, self.next_t - tau)

    @property
    def settled(self) -> bool:
        """Every vehicle has confirmed the end of the mission, shows the mode asked for and
        has no landing pending (what a caller waits for after a final state)."""
        return all(v.ended is None and v.want_mode is None and v.land_at is None for v in self.vehicles.values())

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
        self.log.add(now, "info", f"preparing {len(self.vehicles)} vehicles for {self.mission.name} "
                     f"({self.mission.protocol.name}, mission id {self.mission_id})")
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
            self.clock.pause(now)
        self._enter(now, MissionState.PAUSED)
        self.outcome.hold_off()
        for v in self.presence.present():
            self.modes.ask(v, Mode.HOLD, now)
        self.log.add(now, "info", "paused: every vehicle to HOLD")

    def resume(self, now: float) -> None:
        """Every vehicle back to CONSENSUS (the vehicles go RUNNING)."""
        if self.state != MissionState.PAUSED:
            raise CoordinatorError(f"resume: the coordinator is {self.state}, not paused")
        self.clock.resume(now)
        self._enter(now, MissionState.RUNNING)
        for v in self.presence.present():
            self.modes.ask(v, Mode.CONSENSUS, now)
        self.log.add(now, "info", "resumed: every vehicle to CONSENSUS")

    def abort(self, now: float) -> None:
        """End the mission as aborted: robots hold, quadrotors hover, then land after
        :data:`ABORT_HOVER_S`. Allowed in any state but ``aborted`` (after ``done`` or
        ``expired`` it only lands the quadrotors)."""
        if self.state == MissionState.ABORTED:
            raise CoordinatorError("abort: already aborted")
        before = self.state
        self.log.add(now, "warning", f"abort ({before})")
        ended = before in (MissionState.DONE, MissionState.EXPIRED)  # the vehicles have their end already: just land
        self._end(now, MissionState.ABORTED, M.CONCORD_STATE_ABORTED if self.setups.sent and not ended else None)
        for v in self.vehicles.values():
            if v.kind == Kind.QUAD and not v.lost:
                v.land_at = now + ABORT_HOVER_S

    def land(self, now: float) -> None:
        """Land every quadrotor where it is (LAND), e.g. after the mission is done."""
        for v in self.vehicles.values():
            if v.kind == Kind.QUAD and not v.lost:
                v.land_at = None
                self.modes.ask(v, Mode.LAND, now)
        self.log.add(now, "info", "landing the quadrotors")

    # --- input -------------------------------------------------------------------------------

    def handle(self, sysid: int, msg: M.MAVLink_message, now: float) -> None:
        """A message received from ``sysid`` (call it after the model's ``update``)."""
        v = self.vehicles.get(sysid)
        if v is None:
            return
        started = self.state not in (MissionState.IDLE, MissionState.PREPARING, MissionState.READY)
        broadcast = self.reports.take(v, msg, now, started)
        if broadcast is not None and isinstance(self.protocol, EventNetwork) and self.state.live \
                and not v.lost:  # asynchronous, running
            tau = self.clock.time(now)
            assert tau is not None  # live: the mission clock has started
            self.protocol.on_broadcast(v, broadcast, now, tau, self.presence.present())

    def step(self, now: float) -> None:
        """Advance the mission to ``now``: preparing, starting, the samples at t_k
        or the deliveries due, consensus, drop-outs, mode changes. Call it at ≥ 50 Hz. A
        plug-in protocol whose own code raises fails the run, saying where."""
        try:
            self._step(now)
        except Exception as error:
            line = protocols.fault(error)
            if line is None:
                raise
            self.fail(now, line)

    def _step(self, now: float) -> None:
        state = self.state
        self.clock.last_now = now
        if state in (MissionState.RUNNING, MissionState.PAUSED):
            self._update_presence(now)
        if state == MissionState.PREPARING:
            self._step_prepare(now)
        elif state == MissionState.STARTING:
            self._step_start(now)
        elif state in (MissionState.RUNNING, MissionState.PAUSED):
            self._step_run(now)
        self.modes.step(now)
        self.setups.step_ends(now)
        if self.state.live:
            self.recorder.take(self.clock.time(now))

    # --- conditions, states, failure -----------------------------------------------------------

    def _check_conditions(self, now: float) -> None:
        failing = self.failing_conditions()
        if not failing:
            return
        if not self.override:
            self.log.add(now, "error", "not started: the mission's conditions fail (no override)")
            raise ConditionsFailed(failing)
        if not self.outcome.override_used:
            self.outcome.override_used = True
            self.log.add(now, "warning", "override: running although conditions fail: "
                         + ", ".join(c.source for c in failing))

    def _enter(self, now: float, state: MissionState) -> None:
        """Change state, and log when (``now`` and mission time) in the log's ``states``."""
        self.state = state
        self.log.entered(now, state)

    def fail(self, now: float, text: str) -> None:
        """End the run as failed because of ``text`` (a fault outside the mission: the world
        stalled); the vehicles are told to hold, as at any end."""
        if self.state.final:
            return
        if self.state.live or self.state == MissionState.STARTING:
            self._end(now, MissionState.FAILED, M.CONCORD_STATE_ABORTED if self.setups.sent else None)
            self.outcome.error = text
            self.log.add(now, "error", text)
        else:
            self._fail(now, text)

    def _fail(self, now: float, text: str) -> None:
        self.outcome.error = text
        self._enter(now, MissionState.FAILED)
        self.log.add(now, "error", text)

    # --- preparing -----------------------------------------------------------------------------

    def _step_prepare(self, now: float) -> None:
        assert self._stage_since is not None  # prepare() set it
        outcome = self.bringup.step(now, self._stage_since)
        if isinstance(outcome, str):
            self._fail(now, outcome)
            return
        if not outcome:
            return
        self._enter(now, MissionState.READY)
        quads = any(v.kind == Kind.QUAD for v in self.vehicles.values())
        height = self.mission.protocol.safety_height_m
        self.log.add(now, "info", "ready: every vehicle armed" + (f", quadrotors at {height:g} m" if quads else ""))
        if self._auto_start:
            self._begin_start(now)

    # --- starting ------------------------------------------------------------------------------

    def _begin_start(self, now: float) -> None:
        self._check_conditions(now)
        self._enter(now, MissionState.STARTING)
        self._stage_since = now
        self.setups.begin()
        self.log.add(now, "info", f"loading mission {self.mission_id} on every vehicle")
        self._step_start(now)

    def _step_start(self, now: float) -> None:
        assert self._stage_since is not None  # _begin_start() set it
        outcome = self.setups.step_start(now, self._stage_since)
        if isinstance(outcome, str):
            self._fail(now, outcome)
        if outcome is not True:
            return
        self.clock.start(now)
        self._enter(now, MissionState.RUNNING)
        self.recorder.next_s = 0.0
        for v in self.vehicles.values():
            self.modes.ask(v, Mode.CONSENSUS, now)
        self.log.add(now, "info", "started: every vehicle to CONSENSUS (mission time 0)")
        self._step_run(now)

    # --- running -------------------------------------------------------------------------------

    def _update_presence(self, now: float) -> None:
        changed, back = self.presence.update(now)
        for v in back:
            self._rejoin(v, now)
        if changed:
            self.graphs.regraph(now, [v.sysid for v in self.presence.present()])

    def _rejoin(self, v: Agent, now: float) -> None:
        """A vehicle heard again: give it the mission again if it lost it, and the mode."""
        self.setups.rejoin(v)
        want = Mode.CONSENSUS if self.state == MissionState.RUNNING else Mode.HOLD
        self.modes.ask(v, want, now)

    def _step_run(self, now: float) -> None:
        tau = self.clock.time(now)
        assert tau is not None  # running or paused: the mission clock has started
        self.setups.step_rejoined(now, self.presence.present(), self.state == MissionState.RUNNING)
        if tau >= self.mission.duration_s - EPS_S:
            self.log.add(now, "warning", f"duration {self.mission.duration_s:g} s over without consensus")
            self._end(now, MissionState.EXPIRED, M.CONCORD_STATE_ABORTED)
            return
        self.protocol.step(now, tau, self.presence.present())
        if self.state == MissionState.RUNNING and self.outcome.detect(now, tau):
            self._end(now, MissionState.DONE, M.CONCORD_STATE_DONE)

    # --- the end -------------------------------------------------------------------------------

    def _end(self, now: float, state: MissionState, final: int | None) -> None:
        """Stop the run in ``state``; with ``final`` the vehicles get the end-of-mission setup."""
        frozen = self.clock.end(now)
        if self.state.live and frozen is not None:
            self.recorder.take(frozen, force=True)
        self._enter(now, state)
        self.outcome.judge(now, state)
        self.setups.end(final)
        for v in self.vehicles.values():
            if not v.lost:
                self.modes.ask(v, Mode.HOLD, now)
        self.setups.step_ends(now)
        what = {MissionState.DONE: "done", MissionState.EXPIRED: "ended (consensus not reached)",
                MissionState.ABORTED: "aborted", MissionState.FAILED: "failed"}[state]
        kinds = {v.kind for v in self.vehicles.values()}
        holds = [w for k, w in ((Kind.ROVER, "robots hold"), (Kind.QUAD, "quadrotors hover")) if k in kinds]
        if state == MissionState.ABORTED and Kind.QUAD in kinds:
            holds[-1] += ", then land"
        self.log.add(now, "info" if state == MissionState.DONE else "warning", f"mission {what}: " + ", ".join(holds))
