"""A run folder played back: its recorded traffic and records as the app's snapshots.

:func:`load_run` reads a run folder (:mod:`gcs.runlog`) and returns a :class:`Replay`:
one ``(t_s, FleetSnapshot, series)`` frame every ``frame_every_s`` of recorded time, what
:class:`gcs.app.service.RecordedService` plays back (``concord replay``).

The vehicles. The vehicles' frames of ``traffic.tlog`` (those from system 255, the ground
station's own, are skipped) go, at their recorded times, into a real
:class:`gcs.fleet_model.FleetModel`, and a real :class:`gcs.station.Station` (no
coordinator) makes each snapshot's vehicle rows and, every ``series_every_s``, the plots'
series. The frames reach the model through a :class:`gcs.link.GcsLink` made without a
socket (``listen=None``): its :meth:`~gcs.link.GcsLink.receive` decodes them as the live
link does and its ``tick`` keeps the statistics the station reads (rate, loss, lost), and
it never sends.

The mission, when the folder has ``mission.toml``: name, protocol and duration from it;
the conditions from ``conditions.json``; the coordinator's state, mission time, k, t_k,
the graph, the broadcasts, the override, the error and the time consensus was declared
from ``record.json`` and ``summary.json``. The state and the mission clock come from
the coordinator's own record of its state changes (``states``: the wall and mission time
of each), put on the tlog's clock by ``record.json``'s ``clock`` (a monotonic and a Unix
reading taken together); between changes the clock runs at ``speedup`` mission seconds
per recorded second (``run.json``) while running, and while paused for the synchronous
protocols. The disagreement is max‖x_i − x_j‖ over the mission's agents'
positions in the fleet model at each frame. The events are ``events.log``'s lines, each
shown from its time (``concord up``'s periodic status lines are left out: they repeat
what the mission view shows).

A folder with a ``traffic.tlog`` and nothing else (``concord gcs`` without a mission)
replays its vehicles alone. A missing ``traffic.tlog``, one with no vehicle's frame (and
no events either), or a file that cannot be read or parsed is a :class:`ReplayError`
naming it; a last line of ``events.log`` cut short by a crash is left out.
"""

from __future__ import annotations

import json
import math
import re
from bisect import bisect_right
from collections import deque
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from gcs.app.snapshot import ConditionRow, EventRow, FleetSnapshot, MissionSnapshot, SeriesData
from gcs.link import GCS_SYSTEM_ID, GcsLink
from gcs.runlog import CONDITIONS_NAME, EVENTS_NAME, MISSION_NAME, RUN_NAME, SUMMARY_NAME, TLOG_NAME, read_tlog
from gcs.station import DISAGREEMENT_LEN, SNAPSHOT_EVENTS, Station, graph_edges
from mission.maths.agreement import agreement_line
from mission.maths.criteria import max_pairwise_distance, relative
from mission.vocabulary import MissionState

if TYPE_CHECKING:
    from gcs.fleet_model import FleetModel
    from mission.command_line import Record
    from mission.files.missionfile import Mission
    from mission.files.summary import RunSummary

RECORD_NAME = "record.json"
QUIET_FRAMES = 40  #: a span this many frames long with no frame and no event is skipped over
#: the times a run folder's stamps may have (2015 to 2200): outside them, a file is corrupt
EARLIEST_UNIX_S, LATEST_UNIX_S = 1420070400.0, 7258118400.0
FRAME_EVERY_S = 0.25  #: default simulated seconds between frames (recorded seconds × the run's speedup)
SERIES_EVERY_S = 2.0  #: default simulated seconds between the plots' series
SERIES_POINTS = 200  #: rows of each vehicle's series, at most

#: the coordinator's events that change its state (texts of gcs/coordinator.py's log)
#: a line of events.log: time, then as gcs.session.progress_line writes an event — the
#: mission time once started, the level unless info, the text
_LINE = re.compile(r"(?P<when>\S+)  (?:(?P<tau> *-?\d+\.\d\d) )?(?:(?P<level>warning|error): )?(?P<text>.*)")
#: concord up's periodic status lines (gcs.session.status_line); "t = " ones carry mission time
_STATUS = re.compile(r"t = +(?P<tau>-?\d+\.\d+) s  |preparing: |starting: loading the mission")
_WHO = re.compile(r"(?:vehicle|quadrotor|system) (\d+)\b")


class ReplayError(Exception):
    """A run folder that cannot be replayed; the message names the file and the problem."""


@dataclass(frozen=True)
class Replay:
    """A loaded run: ``frames`` as :class:`~gcs.app.service.RecordedService` takes them,
    ``(t_s, snapshot, series)`` with ``t_s`` recorded seconds from the first, and the mission
    (None if the folder has none)."""

    folder: Path
    frames: tuple[tuple[float, FleetSnapshot, tuple[SeriesData, ...]], ...]
    mission: Mission | None = None

    @property
    def duration_s(self) -> float:
        """Recorded seconds from the first frame to the last."""
        return self.frames[-1][0] - self.frames[0][0]

    @property
    def vehicles(self) -> tuple[tuple[int, str | None], ...]:
        """(sysid, kind) of every vehicle the last frame shows."""
        return tuple((v.sysid, v.kind) for v in self.frames[-1][1].vehicles)


@dataclass(frozen=True)
class _Line:
    """One line of events.log."""

    unix_s: float
    mission_s: float | None
    level: str
    text: str
    status: bool  #: one of concord up's status lines, not an event


def _read_json(path: Path) -> Any:  # Any: a JSON document, read by key where it is used
    """The JSON in ``path``, or None if there is no such file."""
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as error:
        raise ReplayError(f"{path}: cannot be read as JSON: {error}") from None


def _unix(stamp: str) -> float:
    """A UTC ISO time as runlog.utc_iso writes it, as Unix time."""
    return datetime.strptime(stamp, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=UTC).timestamp()


def _read_events(path: Path) -> list[_Line]:
    """The lines of events.log (none if there is no such file); a last line cut short by a
    crash is left out, any other that is not ``<UTC ISO time>  <text>`` is an error."""
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise ReplayError(f"{path}: cannot be read: {error}") from None
    lines = text.split("\n")
    out = []
    for n, line in enumerate(lines, 1):
        if not line:
            continue
        m = _LINE.fullmatch(line)
        try:
            unix = _unix(m["when"]) if m is not None else None
        except ValueError:
            unix = None
        if unix is None:
            if n == len(lines):  # no newline after it: cut short
                continue
            raise ReplayError(f"{path}: line {n} is not '<UTC ISO time>  <text>': {line[:60]!r}")
        assert m is not None  # its time was read
        status = _STATUS.match(m["text"])
        tau = m["tau"] if m["tau"] is not None else (status["tau"] if status is not None else None)
        out.append(_Line(unix, float(tau) if tau is not None else None, m["level"] or "info", m["text"],
                         status is not None))
    return out


def _load_mission(path: Path, original: str | None = None) -> Mission | None:
    """The mission file's Mission, or None if there is no such file. A protocol file it names
    is looked for beside the copy first (the run folder keeps one beside it), then beside
    the ``original`` mission file it was copied from."""
    from mission.files.missionfile import MissionError, load_mission

    if not path.exists():
        return None
    try:
        return load_mission(path)
    except MissionError as error:
        if error.field == "protocol" and original:
            try:
                return load_mission(path, source=original)
            except MissionError:
                pass
        raise ReplayError(f"invalid mission: {error}") from None


class _Timeline:
    """The coordinator's state and clock over recorded (Unix) time, from the state changes
    it recorded (``record.json``'s ``states``: wall time, mission time and state of each) put
    on the tlog's clock by the pair of readings in ``record.json``'s ``clock``."""

    def __init__(self, mission: Mission, record: Record, summary: RunSummary, speedup: float) -> None:
        self.speedup = speedup
        self.synchronous = mission.protocol.synchronous
        self.reached_at = summary.get("reached_at_s")
        self.agreed = summary.get("protocol_agreement")
        self.agreement = agreement_line(summary) if "protocol_agreement" in summary else None
        self.error = record.get("error")
        clock = record.get("clock") or {}
        states = record.get("states") or []
        try:
            offset = float(clock["unix_s"]) - float(clock["monotonic_s"]) if states else 0.0
            #: (unix, mission time or None, state), in order
            self.changes = [(float(c["wall_s"]) + offset, None if c["t_s"] is None else float(c["t_s"]),
                             MissionState(c["state"])) for c in states]
        except (KeyError, TypeError, ValueError) as error:
            raise ReplayError(f"{RECORD_NAME}: its states or clock are not what concord up writes ({error})") from None
        self._times = [u for u, _, _ in self.changes]
        #: when mission time 0 was (Unix), None if the mission never ran
        self.start_u = next((u - tau / speedup for u, tau, state in self.changes
                             if state == MissionState.RUNNING and tau is not None), None)

    def _last(self, unix: float) -> tuple[float, float | None, MissionState] | None:
        i = bisect_right(self._times, unix)
        return self.changes[i - 1] if i else None

    def state(self, unix: float) -> MissionState:
        """The coordinator's state at ``unix``."""
        last = self._last(unix)
        return last[2] if last is not None else MissionState.IDLE

    def mission_time(self, unix: float) -> float | None:
        """Mission time at ``unix`` (None before the start): it runs while running, and while
        paused for a synchronous protocol (an asynchronous one's clock stops), and stays
        where the run ended."""
        last = self._last(unix)
        if last is None:
            return None
        u, tau, state = last
        if tau is None:
            return None
        runs = state == MissionState.RUNNING or (state == MissionState.PAUSED and self.synchronous)
        return tau + self.speedup * (unix - u) if runs else tau


class _MissionView:
    """The mission part of each snapshot at a recorded time (see the module docstring)."""

    def __init__(self, mission: Mission, timeline: _Timeline, record: Record, conditions: list[Record]) -> None:
        self.mission, self.timeline = mission, timeline
        self.samples = sorted(record.get("samples") or [], key=lambda s: s["sampled_s"])
        self._sampled = [float(s["sampled_s"]) for s in self.samples]
        events = record.get("protocol_events") or []
        self._broadcasts = sorted(float(e["received_s"]) for e in events if e.get("kind") == "broadcast")
        self._checks = sorted(float(e["t_s"]) for e in events if e.get("kind") == "check")
        self.override = bool(record.get("override", False))
        self.conditions = tuple(ConditionRow(str(c["source"]), str(c["statement"]), bool(c["holds"]),
                                             str(c.get("detail", ""))) for c in conditions)
        self.history: deque[float] = deque(maxlen=DISAGREEMENT_LEN)
        #: the graph before the first sample, and an asynchronous protocol's (as the coordinator has it)
        self.initial_edges = graph_edges(mission.schedule().graph(0))

    @staticmethod
    def _period(sample: dict) -> float:
        period = sample.get("period_s")
        return float(period) if period is not None else math.nan

    def at(self, unix: float, spread: float) -> MissionSnapshot:
        """The mission at ``unix``, with the disagreement ``spread`` now."""
        m, tl = self.mission, self.timeline
        state, tau = tl.state(unix), tl.mission_time(unix)
        if state in (MissionState.RUNNING, MissionState.PAUSED) and math.isfinite(spread):
            self.history.append(spread)
        graphs = m.topology.graphs
        out = MissionSnapshot(
            name=m.name, protocol=m.protocol.name, state=state, synchronous=tl.synchronous, mission_s=tau,
            duration_s=m.duration_s, graph_index=0, graph_count=len(graphs), edges=self.initial_edges,
            conditions=self.conditions,
            disagreement_m=spread, disagreement_history=tuple(self.history), override_used=self.override,
            reached_at_s=tl.reached_at if state == MissionState.DONE else None,
            agreement=tl.agreement if state.final else None, agreed=tl.agreed if state.final else None,
            error=tl.error if state == MissionState.FAILED else None)
        if tau is None:
            return out
        if not tl.synchronous:
            return replace(out, broadcasts=bisect_right(self._broadcasts, tau),
                           periodic_broadcasts=bisect_right(self._checks, tau) + len(m.agents))
        n = bisect_right(self._sampled, tau)
        if n == 0:
            return out
        s = self.samples[n - 1]
        index = int(s["graph"])
        present = set(s.get("agents", m.ids))
        graph = graphs[index]
        gone = [i for i in graph.ids if i not in present]
        graph = graph.without(gone) if gone else graph
        sent = sum(len(x.get("agents", ())) for x in self.samples[:n])
        t_k = float(s["t_s"])
        due = t_k + self._period(s) - tau if state in (MissionState.RUNNING, MissionState.PAUSED) else None
        return replace(out, k=int(s["k"]), t_k=t_k, graph_index=index,
                       edges=graph_edges(graph), broadcasts=sent, periodic_broadcasts=sent,
                       next_sample_s=max(0.0, due) if due is not None and math.isfinite(due) else None)


def _spread(model: FleetModel, mission: Mission) -> float:
    """max‖x_i − x_j‖ over the mission's agents whose position is known (of x_i − d_i for a
    protocol that holds a shape), m (NaN with fewer than two)."""
    ids = list(mission.ids)
    xy = relative(mission, model.positions(ids)[:, :2], ids)
    return max_pairwise_distance(xy[np.isfinite(xy).all(axis=1)])


def _event_rows(lines: list[_Line], t0: float) -> list[EventRow]:
    """The events of ``lines`` as the app's rows, their wall time in recorded seconds from ``t0``."""
    rows: list[EventRow] = []
    for line in lines:
        if line.status:
            continue
        who = _WHO.match(line.text)
        rows.append(EventRow(len(rows), line.level, line.text, line.unix_s - t0, line.mission_s,
                             int(who[1]) if who is not None else None))
    return rows


def _source_system(frame: bytes) -> int:
    """The frame's system id, from its header (MAVLink 2 or 1)."""
    return frame[5] if frame[0] == 0xFD else frame[3]


def load_run(folder: str | Path, frame_every_s: float | None = None,
             series_every_s: float | None = None) -> Replay:
    """Read the run folder ``folder`` and make its frames, one every ``frame_every_s``
    recorded seconds (series every ``series_every_s``) from the first frame or event to
    the last (see the module docstring); by default every :data:`FRAME_EVERY_S` (and
    :data:`SERIES_EVERY_S`) of simulated time, so a run made at a speedup gets as many
    frames per simulated second as one at 1x. :class:`ReplayError` if it cannot be replayed."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ReplayError(f"{folder}: not a folder")
    tlog = folder / TLOG_NAME
    if not tlog.is_file():
        raise ReplayError(f"{folder}: no {TLOG_NAME} (not a run folder?)")
    try:
        frames = [(u, f) for u, f in read_tlog(tlog) if _source_system(f) != GCS_SYSTEM_ID]
    except OSError as error:
        raise ReplayError(f"{tlog}: cannot be read: {error}") from None
    for n, (u, _) in enumerate(frames):
        if not EARLIEST_UNIX_S <= u <= LATEST_UNIX_S:
            raise ReplayError(f"{tlog}: frame {n + 1} is stamped {u:.6g} s after 1970, not a time a run was "
                              "made at: the file is corrupt")
    lines = _read_events(folder / EVENTS_NAME)
    if not frames and not lines:
        raise ReplayError(f"{tlog}: no frames from any vehicle, and no events")
    record = _read_json(folder / RECORD_NAME) or {}
    # a summary.json as a run wrote it: checked to be an object below, its keys where they are read
    summary = cast("RunSummary", _read_json(folder / SUMMARY_NAME) or {})
    run = _read_json(folder / RUN_NAME) or {}
    mission = _load_mission(folder / MISSION_NAME, run.get("mission_source") if isinstance(run, dict) else None)
    conditions = _read_json(folder / CONDITIONS_NAME) or []
    for name, value, kind in ((RECORD_NAME, record, dict), (SUMMARY_NAME, summary, dict), (RUN_NAME, run, dict),
                              (CONDITIONS_NAME, conditions, list)):
        if not isinstance(value, kind):
            raise ReplayError(f"{folder / name}: expected a JSON {'object' if kind is dict else 'list'}")
    speedup = _speedup(folder, run, record, summary)
    frame_every_s = FRAME_EVERY_S / speedup if frame_every_s is None else float(frame_every_s)
    series_every_s = SERIES_EVERY_S / speedup if series_every_s is None else float(series_every_s)
    if not (frame_every_s > 0 and series_every_s > 0):
        raise ValueError("frame_every_s and series_every_s must be positive")
    try:
        view = None
        if mission is not None:
            view = _MissionView(mission, _Timeline(mission, record, summary, speedup), record, conditions)
        return _frames(folder, frames, lines, mission, view, frame_every_s, series_every_s)
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise ReplayError(f"{folder}: the records do not fit together ({type(error).__name__}: {error})") from None


def _speedup(folder: Path, run: dict, record: dict, summary: RunSummary) -> float:
    """Mission seconds per recorded second: 1 where the run folder's clock is simulated time
    (``run.json``'s ``timeline``, and every run in a world's lockstep); in an older run's,
    the coordinator's own (``record.json``), else ``run.json``'s ``--speedup``; a
    :class:`ReplayError` naming the file when none of them is a pace."""
    if run.get("timeline") == "simulated":
        return 1.0
    lockstep = run.get("lockstep", summary.get("lockstep")) or run.get("speedup") == "max"
    for name, given in ((RECORD_NAME, record.get("speedup")), (RUN_NAME, 1.0 if lockstep else run.get("speedup")),
                        (SUMMARY_NAME, summary.get("speedup"))):
        if given is None:
            continue
        try:
            speedup = float(given)
        except (TypeError, ValueError):
            speedup = math.nan
        if not (math.isfinite(speedup) and speedup > 0):
            raise ReplayError(f"{folder / name}: speedup {given!r} is not a positive number")
        return speedup
    return 1.0


def frame_times(times: list[float], every_s: float, quiet_s: float) -> list[float]:
    """The instants to take frames at, for data at ``times`` (sorted, from 0): every
    ``every_s`` while something happens, and across a span of ``quiet_s`` or more with
    nothing in it just its two ends. So the frames are bounded by the data, whatever the
    timestamps say (a clock that jumped an hour costs two frames, not 14 400)."""
    grid: list[float] = []
    for t in times:
        if grid and t - grid[-1] >= quiet_s:
            grid.append(t)
            continue
        start = grid[-1] + every_s if grid else 0.0
        while start <= t:
            grid.append(start)
            start += every_s
    last = times[-1] if times else 0.0
    if not grid or grid[-1] < last:
        grid.append(last)
    return grid


def _frames(folder: Path, frames: list[tuple[float, bytes]], lines: list[_Line], mission: Mission | None,
            view: _MissionView | None, frame_every_s: float, series_every_s: float) -> Replay:
    """Feed the frames through the model at their times and take the snapshots."""
    from gcs.fleet_model import FleetModel

    times = [u for u, _ in frames] + [line.unix_s for line in lines]
    t0 = min(times)
    link, model = GcsLink(None), FleetModel()
    station = Station(link, model, mission=mission)
    events = _event_rows(lines, t0)
    event_times = [line.unix_s for line in lines if not line.status]
    start = view.timeline.start_u if view is not None else None
    offsets: dict[int, float] = {}  #: vehicle → mission time − its own clock (once the mission started)
    out = []
    fed, next_series = 0, -math.inf
    series: tuple[SeriesData, ...] = ()
    grid = frame_times(sorted(t - t0 for t in times), frame_every_s, QUIET_FRAMES * frame_every_s)
    for n, now in enumerate(grid):
        now = float(now)
        unix = t0 + now
        while fed < len(frames) and frames[fed][0] <= unix:
            at, frame = frames[fed][0] - t0, frames[fed][1]
            for sysid, msg in link.receive(frame, ("tlog", _source_system(frame)), at):
                model.update(sysid, msg, at)
            fed += 1
        link.tick(now)
        snap = station.snapshot(now)
        if view is not None:
            snap = replace(snap, mission=view.at(unix, _spread(model, view.mission)))
        snap = replace(snap, events=tuple(events[:bisect_right(event_times, unix)][-SNAPSHOT_EVENTS:]))
        if now >= next_series or n == len(grid) - 1:
            series = _series(station, model, now, None if start is None else start - t0,
                             view.timeline.speedup if view is not None else 1.0, offsets)
            next_series = now + series_every_s
        out.append((now, snap, series))
    return Replay(folder, tuple(out), mission)


def _series(station: Station, model: FleetModel, now: float, start: float | None, speedup: float,
            offsets: dict[int, float]) -> tuple[SeriesData, ...]:
    """The station's series at ``now``, on mission time once the mission has started (at
    ``start``, recorded s): each vehicle's own clock shifted by where it stood then (the
    station without a coordinator gives the vehicles' clocks). ``offsets`` keeps the shifts."""
    got = station.series(now, SERIES_POINTS)
    if start is None or now < start:
        return got
    out = []
    for s in got:
        if s.sysid not in offsets:
            h = model.vehicles[s.sysid].history
            t, boot = h.column("t"), h.column("boot_s")
            i = int(np.searchsorted(t, start))
            if i < len(t) and math.isfinite(boot[i]):
                offsets[s.sysid] = speedup * (t[i] - start) - float(boot[i])
        shift = offsets.get(s.sysid)
        out.append(s if shift is None else replace(s, t_s=tuple(x + shift for x in s.t_s)))
    return tuple(out)


__all__ = ["FRAME_EVERY_S", "Replay", "ReplayError", "load_run"]
