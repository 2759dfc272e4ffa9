"""The ground station in one object: the link, the fleet model, the coordinator (when a
mission is loaded) and one event log, driven by a caller's loop and read as snapshots.

:class:`Station` is what ``concord up`` (headless or under the app), ``concord gcs`` and
tests drive: :meth:`~Station.pump` takes in everything the link received and ticks it,
:meth:`~Station.step` steps the coordinator, :meth:`~Station.wait` waits on the link's
socket for at most the loop's step; :meth:`~Station.snapshot` and :meth:`~Station.series`
copy what the app shows (:mod:`gcs.app.snapshot`). The operator's actions (:meth:`~Station.arm`,
:meth:`~Station.start`, :meth:`~Station.set_param`, ...) take the time ``now`` first and raise
:class:`StationError` with a message for the operator when they cannot be taken.

The event log (:attr:`Station.events`, :class:`~gcs.app.snapshot.EventRow`) holds, in the
order they happened: the coordinator's events, the link's (a vehicle heard, lost,
recovered), the operator's actions and whatever the caller notes (:meth:`~Station.note`:
a vehicle process that exited, the fleet started).

Nothing here reads a clock: ``now`` is the caller's, simulated seconds (:mod:`mission.clock`).
"""

from __future__ import annotations

import math
import select
from collections import deque
from collections.abc import Iterable
from typing import TYPE_CHECKING, TypedDict

import numpy as np

from gcs.app.service import refused_start_message
from gcs.app.snapshot import (
    ROBOT_DIAMETER_M,
    ConditionRow,
    EventRow,
    FleetSnapshot,
    MissionSnapshot,
    SeriesData,
    VehicleRow,
)
from gcs.coordinator import CoordinatorError
from mission.dialect import concord as mavlink
from mission.maths.agreement import agreement_line
from mission.vocabulary import Kind
from mission.wire.modes import Mode

if TYPE_CHECKING:  # only for annotations
    from gcs.coordinator import Coordinator
    from gcs.fleet_model import FleetModel, VehicleState
    from gcs.fleet_model.series import Series
    from gcs.link import GcsLink
    from mission.files.missionfile import AgentSpec, Mission
    from mission.maths.graphs import Graph

M = mavlink
STEP_S = 0.02  #: the longest wait for the socket: the coordinator steps at ≥ 50 Hz
MIN_PASS_S = 0.005  #: the shortest loop pass, simulated s: what comes in sooner waits for the next batch
TICK_S = 0.02  #: the link is ticked (statistics, lost links, our heartbeat) at most this often
#: and walks at most this many vehicles' statistics a second: beyond 100 vehicles it is ticked
#: less often (1000: every 0.2 s, 7 % of the 3 s lost-link bound; a tick of 1000 takes 0.7 ms)
TICK_VEHICLES_PER_S = 5000
SNAPSHOT_EVENTS = 200  #: the most recent events a snapshot carries
TRAIL_POINTS = 100  #: points of a trail on the map, at most
TRAIL_ROWS = 600  #: history rows a trail covers (a minute of vehicle time at 10 Hz)
TEXTS_SHOWN = 20  #: STATUSTEXTs a vehicle row carries
#: a vehicle's warning that repeats one logged less than this many wall seconds ago but for
#: its numbers ("Falling behind: 54 late steps" every few seconds) is left out of the log
REPEAT_QUIET_S = 10.0
DISAGREEMENT_EVERY_S = 0.25  #: seconds between samples of the disagreement's history
DISAGREEMENT_LEN = 240  #: samples of it kept


class StationError(Exception):
    """An action the station cannot take now; the message is for the operator."""


def link_event_text(kind: str, sysid: int, detail: str, agents: dict[int, AgentSpec] | None = None) -> str:
    """One line for a :class:`gcs.link.LinkEvent`, naming the vehicle's kind when the
    mission's ``agents`` (id → agent; None: no mission) have it."""
    if kind == "refused":
        return detail
    agent = agents.get(sysid) if agents is not None else None
    if agent is not None:
        who = f"vehicle {sysid} ({agent.kind})"
    else:
        who = f"system {sysid}" + (" (not in the mission)" if agents is not None else "")
    what = {"new": "heard on the GCS link", "lost": "link lost", "recovered": "link recovered",
            "moved": "now sends from another address", "conflict": "two processes claim it"}[kind]
    return f"{who}: {what}" + (f", {detail}" if detail else "")


def graph_edges(graph: Graph) -> tuple[tuple[int, int], ...]:
    """(j, i) for each edge of ``graph``: j's state reaches i (what the map draws)."""
    return tuple((j, i) for j, i, _ in graph.edges())


def _thin(values: np.ndarray, points: int) -> np.ndarray:
    """At most ``points`` evenly spaced rows of ``values``, always keeping the last."""
    if len(values) <= points:
        return values
    index = np.linspace(0, len(values) - 1, points).round().astype(int)
    return values[index]


def mission_rows(at_s: np.ndarray, now: float, tau_now: float) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a history taken at the station's times ``at_s`` that fall in the mission
    (its time 0 on), and their mission times: counted back from ``tau_now`` at ``now`` (exact
    but for pauses). The idle minutes before the start are left out."""
    t = tau_now - (now - np.asarray(at_s, dtype=float))
    rows = np.flatnonzero(t >= 0.0)
    return rows, t[rows]


def _floats(values: np.ndarray) -> tuple[float, ...]:
    return tuple(np.asarray(values, dtype=float).tolist())


def _xyz(values: Iterable[float]) -> tuple[float, float, float]:
    """A 3-vector (an array, a tuple) as three floats."""
    x, y, z = values.tolist() if isinstance(values, np.ndarray) else values  # (a thousand vehicles, ten times a second)
    return (float(x), float(y), float(z))


class _LinkFields(TypedDict, total=False):
    """A :class:`VehicleRow`'s fields from the link's statistics (none for a vehicle not heard)."""

    link_age_s: float
    loss_pct: float
    rate_hz: float
    lost: bool
    address: tuple[int, int]


class Station:
    """A link, a fleet model and, optionally, a coordinator, with one event log (see the
    module docstring). ``mission`` defaults to the coordinator's."""

    def __init__(self, link: GcsLink, model: FleetModel, coordinator: Coordinator | None = None, *,
                 mission: Mission | None = None) -> None:
        self.link, self.model, self.coordinator = link, model, coordinator
        self.mission: Mission | None = mission if mission is not None else getattr(coordinator, "mission", None)
        #: the mission's agents by id (None without a mission)
        self.agents = {a.id: a for a in self.mission.agents} if self.mission is not None else None
        self.events: list[EventRow] = []
        self._merged = 0  #: coordinator events already in the log
        self._repeats: dict[tuple, float] = {}  #: a vehicle's warning without its numbers → when last logged
        self.quieted = 0  #: vehicles' warnings left out as repeats
        self._disagreement: deque[float] = deque(maxlen=DISAGREEMENT_LEN)
        self._trails: dict[int, tuple[int, tuple[tuple[float, float], ...]]] = {}  #: (rows appended, trail)
        self._next_disagreement = -math.inf
        self._next_tick = -math.inf
        self._last_wait = -math.inf  #: when the last pass began waiting
        #: the world's real-time factor, when a :class:`gcs.lockstep.LockstepStation` drives it
        self.real_time_factor: float | None = None

    # --- the loop ----------------------------------------------------------------------------

    def note(self, now: float | None, text: str, *, level: str = "info", sysid: int | None = None) -> EventRow:
        """Add an event to the log (after the coordinator's so far); the row."""
        self._merge()
        c = self.coordinator
        tau = c.clock.time(now) if c is not None and now is not None else None
        row = EventRow(len(self.events), level, text, now, tau, sysid)
        self.events.append(row)
        return row

    def _merge(self) -> None:
        """Copy the coordinator's new events into the log, but for a vehicle's warning that
        repeats one logged less than :data:`REPEAT_QUIET_S` ago with other numbers (counted
        in :attr:`quieted`; the tlog has every STATUSTEXT)."""
        c = self.coordinator
        if c is None:
            return
        for e in c.log.events[self._merged:]:
            if e.level == "warning" and e.sysid is not None and e.text.startswith(f"vehicle {e.sysid}: "):
                key = (e.sysid, "".join(ch for ch in e.text if not ch.isdigit()))
                last = self._repeats.get(key)
                if last is not None and e.wall_s is not None and e.wall_s - last < REPEAT_QUIET_S:
                    self.quieted += 1
                    continue
                if e.wall_s is not None:
                    self._repeats[key] = e.wall_s
            self.events.append(EventRow(len(self.events), e.level, e.text, e.wall_s, e.mission_s, e.sysid))
        self._merged = len(c.log.events)

    def pump(self, now: float) -> None:
        """Take in everything received (fleet model, coordinator) and, at most every
        :data:`TICK_S`, tick the link and log its events (a tick walks every vehicle's
        statistics: once per datagram, it cost a 50-vehicle station a third of a core)."""
        link, model, c = self.link, self.model, self.coordinator
        while True:
            for sysid, msg in link.poll(now):
                model.update(sysid, msg, now)
                if c is not None:
                    c.handle(sysid, msg, now)
            if not link.more:
                break
        self.tick_link(now)

    def tick_link(self, now: float) -> None:
        """At most every :data:`TICK_S` (and :data:`TICK_VEHICLES_PER_S`), tick the link
        (statistics, lost links, our heartbeat) and log its events; :meth:`pump` does it
        after taking in, and a caller that feeds the link itself
        (:class:`gcs.lockstep.LockstepStation`) calls it alone."""
        link = self.link
        if now < self._next_tick:
            return
        self._next_tick = now + max(TICK_S, len(link.stats) / TICK_VEHICLES_PER_S)
        for event in link.tick(now):
            level = "warning" if event.kind in ("lost", "conflict", "refused") else "info"
            self.note(now, link_event_text(event.kind, event.sysid, event.detail, self.agents),
                      level=level, sysid=event.sysid)

    def step(self, now: float) -> None:
        """Step the coordinator (if any) and sample the disagreement for its history."""
        c = self.coordinator
        if c is None:
            return
        c.step(now)
        self._merge()
        if c.state.live and now >= self._next_disagreement:
            spread = c.outcome.disagreement()
            if math.isfinite(spread):
                self._disagreement.append(spread)
            self._next_disagreement = now + DISAGREEMENT_EVERY_S

    def wait(self, now: float, pace: float = 1.0, step_s: float = STEP_S) -> None:
        """Wait until the link's socket is readable, at most ``step_s`` of wall time (less
        when a sample, a delivery or our heartbeat is due sooner, the clock running at
        ``pace`` simulated seconds per wall second); but a pass that follows the last one
        within :data:`MIN_PASS_S` of simulated time waits out the rest of it first, so that a
        busy link is read in batches rather than a datagram a pass."""
        timeout = min(step_s * pace, max(0.001, self.link.heartbeat_period_s / 2))  # simulated s from here
        due = self.coordinator.next_due() if self.coordinator is not None else None
        if due is not None:
            timeout = max(0.0, min(timeout, due - now))
        rest = min(timeout, self._last_wait + MIN_PASS_S - now)
        try:
            if rest > 0:
                select.select([], [], [], rest / pace)
                timeout -= rest
            select.select(self.link.filenos(), [], [], max(0.0, timeout) / pace)
        except InterruptedError:
            pass
        self._last_wait = now + max(0.0, rest)

    # --- what the app shows ------------------------------------------------------------------

    def sysids(self) -> list[int]:
        """The mission's vehicles (in its order), then any other system heard."""
        ids = list(self.mission.ids) if self.mission is not None else []
        return ids + sorted(set(self.model.vehicles) - set(ids))

    def _row(self, sysid: int) -> VehicleRow:
        v = self.model.vehicles.get(sysid)
        st = self.link.stats.get(sysid)
        link: _LinkFields = {} if st is None else {"link_age_s": st.last_heartbeat_age_s, "loss_pct": st.loss_pct,
                                                   "rate_hz": st.rate_hz, "lost": st.lost}
        if st is not None and (st.network, st.system_id) != (0, sysid):
            link["address"] = (st.network, st.system_id)
        agent = self.agents.get(sysid) if self.agents is not None else None
        kind = (v.kind if v is not None else None) or (agent.kind if agent is not None else None)
        diameter = ROBOT_DIAMETER_M if kind == Kind.ROVER else None
        if v is None:
            return VehicleRow(sysid, kind, diameter_m=diameter, **link)
        trail = self._trail(sysid, v.history)
        c = v.consensus
        target = None
        if c is not None and all(math.isfinite(t) for t in c.target_enu_m):
            target = (float(c.target_enu_m[0]), float(c.target_enu_m[1]))
        texts = tuple(f"{t.severity_name} {t.text}" for t in list(v.statustexts)[-TEXTS_SHOWN:])
        return VehicleRow(
            sysid, kind, mode=v.mode_label if v.mode is not None else "-", armed=v.armed,
            battery_pct=v.battery_pct, battery_v=v.battery_v, pos_enu_m=_xyz(v.pos_enu_m),
            heading_rad=v.heading_rad, consensus_state=c.state_name if c is not None else None,
            consensus_k=c.k if c is not None else None, target_xy_m=target, trail_xy_m=trail,
            diameter_m=diameter, attitude_rad=_xyz(v.attitude),
            vel_enu_mps=_xyz(v.vel_enu_mps), texts=texts, params_total=v.params_total,
            params=tuple(sorted(v.params.items())), in_air=v.in_air, failsafe=v.failsafe, **link)

    def _trail(self, sysid: int, h: Series) -> tuple[tuple[float, float], ...]:
        """A vehicle's trail for the map: made again only when its history has changed (of
        a thousand vehicles, a few each snapshot)."""
        kept = self._trails.get(sysid)
        if kept is not None and kept[0] == h.appended:
            return kept[1]
        xy = np.column_stack((h.column("x"), h.column("y")))[-TRAIL_ROWS:] if len(h) else np.empty((0, 2))
        trail = tuple(map(tuple, _thin(xy[np.isfinite(xy).all(axis=1)], TRAIL_POINTS).tolist()))
        self._trails[sysid] = (h.appended, trail)
        return trail

    def _mission(self, now: float) -> MissionSnapshot:
        c, m = self.coordinator, self.mission
        if c is None:
            return MissionSnapshot()
        assert m is not None  # the coordinator's mission, if none was given
        conditions = tuple(ConditionRow(x.source, x.statement, x.holds, x.detail) for x in c.conditions)
        tau, outcome = c.clock.time(now), c.outcome
        return MissionSnapshot(
            name=m.name, protocol=m.protocol.name, state=c.state, synchronous=c.synchronous, mission_s=tau,
            duration_s=m.duration_s, k=c.k, t_k=c.t_k, next_sample_s=c.time_to_next_sample(now),
            graph_index=c.graphs.index, graph_count=len(c.graphs.schedule.graphs), edges=graph_edges(c.graphs.graph),
            conditions=conditions, disagreement_m=outcome.disagreement(),
            disagreement_history=tuple(self._disagreement),
            broadcasts=sum(c.broadcasts.values()), periodic_broadcasts=sum(c.protocol.periodic_broadcasts().values()),
            override_used=outcome.override_used, reached_at_s=outcome.reached_at, error=outcome.error,
            agreement=None if outcome.agreement is None else agreement_line(outcome.agreement.as_dict()),
            agreed=None if outcome.agreement is None else outcome.agreement.holds)

    def snapshot(self, now: float) -> FleetSnapshot:
        """A copy of everything the app draws, at wall time ``now``."""
        self._merge()
        return FleetSnapshot(wall_s=now, vehicles=tuple(self._row(i) for i in self.sysids()),
                             mission=self._mission(now), events=tuple(self.events[-SNAPSHOT_EVENTS:]),
                             real_time_factor=self.real_time_factor)

    def series(self, now: float, max_points: int = 200) -> tuple[SeriesData, ...]:
        """Every vehicle's history for the plots, at most ``max_points`` rows each. The time
        axis is mission time from 0 once the mission has started (:func:`mission_rows`),
        else the vehicle's clock."""
        c = self.coordinator
        tau_now = c.clock.time(now) if c is not None else None
        out = []
        for sysid in self.sysids():
            v = self.model.vehicles.get(sysid)
            if v is None or not len(v.history):
                continue
            a = v.history.arrays()
            if c is not None and tau_now is not None:
                rows, times = mission_rows(a["t"], now, tau_now)
                if not len(rows):
                    continue
            else:
                rows, times = np.arange(len(a["t"])), a["boot_s"]
            picked = _thin(np.arange(len(rows)), max_points)
            keep, t = rows[picked], times[picked]
            pwm = tuple(_floats(a[f"pwm{n}"][keep]) for n in range(1, 5)) if v.kind == Kind.QUAD else ()
            out.append(SeriesData(
                sysid=sysid, kind=v.kind, t_s=_floats(t), x_m=_floats(a["x"][keep]), y_m=_floats(a["y"][keep]),
                z_m=_floats(a["z"][keep]), roll_rad=_floats(a["roll"][keep]), pitch_rad=_floats(a["pitch"][keep]),
                wheel_left_mps=_floats(a["wheel_l"][keep]), wheel_right_mps=_floats(a["wheel_r"][keep]),
                pwm_us=pwm))
        return tuple(out)

    # --- the operator's actions --------------------------------------------------------------

    def _coordinator(self) -> Coordinator:
        if self.coordinator is None:
            raise StationError("no mission is loaded (concord gcs --mission FILE loads one)")
        return self.coordinator

    def _mission_action(self, now: float, name: str) -> None:
        try:
            getattr(self._coordinator(), name)(now)
        except CoordinatorError as error:
            raise StationError(str(error)) from None
        self._merge()

    def start(self, now: float, override: bool = False) -> None:
        """Start the mission (preparing the fleet first). With failing conditions it starts
        only with ``override``, which the coordinator records."""
        c = self._coordinator()
        failing = c.failing_conditions()
        if failing and not (override or c.override):
            raise StationError(refused_start_message([x.source for x in failing]))
        if override:
            c.override = True  # the coordinator logs and records it when it starts
        self._mission_action(now, "start")

    def pause(self, now: float) -> None:
        """Pause the mission: robots hold, quadrotors hover."""
        self._mission_action(now, "pause")

    def resume(self, now: float) -> None:
        """Resume a paused mission."""
        self._mission_action(now, "resume")

    def abort(self, now: float) -> None:
        """Abort the mission: robots hold, quadrotors hover then land."""
        self._mission_action(now, "abort")

    def _vehicle(self, sysid: int) -> VehicleState | None:
        if sysid not in self.link.stats:
            raise StationError(f"vehicle {sysid} has not been heard on the link")
        return self.model.vehicles.get(sysid)

    def _send(self, now: float, sysid: int, what: str, sent: bool) -> None:
        if not sent:
            raise StationError(f"{what}: could not send to vehicle {sysid}")
        self.note(now, f"operator: {what}", sysid=sysid)

    def arm(self, now: float, sysid: int) -> None:
        """Arm one vehicle."""
        self._vehicle(sysid)
        self._send(now, sysid, "arm", self.link.arm(sysid))

    def disarm(self, now: float, sysid: int) -> None:
        """Disarm one vehicle (refused by a quadrotor in the air, as PX4 does)."""
        self._vehicle(sysid)
        self._send(now, sysid, "disarm", self.link.disarm(sysid))

    def land(self, now: float, sysid: int) -> None:
        """Land one vehicle where it is (a robot stops)."""
        self._vehicle(sysid)
        self._send(now, sysid, "land", self.link.land(sysid))

    def takeoff(self, now: float, sysid: int) -> None:
        """Take one quadrotor off to its takeoff altitude (``MIS_TAKEOFF_ALT``)."""
        v = self._vehicle(sysid)
        if v is not None and v.kind == Kind.ROVER:
            raise StationError(f"vehicle {sysid} is a ground robot: it does not take off")
        self._send(now, sysid, "takeoff", self.link.takeoff(sysid))

    def rtl(self, now: float, sysid: int) -> None:
        """Return one vehicle to its launch point (PX4's RTL mode)."""
        self.set_mode(now, sysid, Mode.RETURN.label)

    def set_mode(self, now: float, sysid: int, label: str) -> None:
        """Put one vehicle in the PX4 mode called ``label`` (``"LOITER"``, ``"RTL"``, ...)."""
        self._vehicle(sysid)
        mode = Mode.from_label(label)
        if mode is None:
            raise StationError(f"no mode {label!r}: one of {', '.join(m.label for m in Mode)}")
        self._send(now, sysid, f"mode {mode.label}", self.link.set_mode(sysid, mode))

    def fetch_params(self, now: float, sysid: int) -> None:
        """Ask one vehicle for all its parameters (they arrive as PARAM_VALUEs)."""
        self._vehicle(sysid)
        self._send(now, sysid, "request parameters", self.link.request_params(sysid))

    def set_param(self, now: float, sysid: int, name: str, value: float) -> None:
        """Set one parameter, known from the vehicle's list, to ``value`` (sent with the
        type the vehicle reported for it; the vehicle answers with its PARAM_VALUE)."""
        v = self._vehicle(sysid)
        known = v.param_types if v is not None else {}
        if name not in known:
            raise StationError(f"vehicle {sysid} has not reported a parameter {name!r} (r fetches the list)")
        try:
            sent = self.link.set_param(sysid, name, value, known[name])
        except ValueError as error:  # not a number of the parameter's type
            raise StationError(f"{name}: {error}") from None
        self._send(now, sysid, f"set {name} = {value:g}", sent)
