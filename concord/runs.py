"""A run folder, or a sweep's, as pandas DataFrames: ``concord.open_run``, ``concord.open_sweep``
and what ``concord export`` writes.

A run is read from its ``run.mcap`` (:mod:`gcs.record`); a run made before run.mcap existed
is read from its ``traffic.tlog`` (positions and attitude from LOCAL_POSITION_NED and
ATTITUDE), ``record.json`` (the rounds) and ``events.log``, and says what it lacks in
:attr:`Run.partial`. Times: ``t`` is mission time (s from the mission's start, NaN before
it), ``session_s`` the session's simulated seconds (the file's log time).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

    from gcs.record.reader import McapContent
    from mission.files.missionfile import Mission

POSITION_COLUMNS = ["t", "id", "x", "y", "z", "yaw"]
STATE_COLUMNS = ["t", "session_s", "id", "kind", "x", "y", "z", "vx", "vy", "yaw", "roll", "pitch", "roll_ref",
                 "pitch_ref", "wheel_left", "wheel_right", "duty1", "duty2", "duty3", "duty4"]
BROADCAST_COLUMNS = ["t", "session_s", "k", "kind", "id", "from", "x", "y", "vx", "vy", "graph"]
EVENT_COLUMNS = ["t", "session_s", "level", "source", "text"]
ROUND_COLUMNS = ["t", "session_s", "k", "period_s", "graph", "agents"]  #: then the protocol's own (m, beta, ...)
TABLES = ("positions", "states", "broadcasts", "events", "rounds")  #: what ``concord export`` writes
_PER_AGENT = ("positions", "velocities", "agents", "edges", "t_s", "sampled_s")  #: a round's keys not in ``rounds``
_LEVELS = {1: "debug", 2: "info", 3: "warning", 4: "error", 5: "fatal"}


class RunError(Exception):
    """The folder cannot be read as a run (one line: why)."""


@dataclass
class Run:
    """One run folder read back: its tables, its summary and its mission."""

    path: Path
    positions: pd.DataFrame  #: t, id, x, y, z, yaw: every vehicle at every record step, arena ENU, m, rad
    states: pd.DataFrame  #: STATE_COLUMNS: the same steps' telemetry
    broadcasts: pd.DataFrame  #: every round's sampled states (kind "round"), or Ch. 4's broadcasts and deliveries
    events: pd.DataFrame  #: the station's event log
    rounds: pd.DataFrame  #: every round k of a synchronous protocol: t_k, its period, graph and gains (m_k, β_k, ...)
    summary: dict[str, Any]  #: summary.json ({} if the run wrote none)
    mission: Mission | None  #: mission.toml, parsed (None if missing or no longer valid)
    source: str  #: "run.mcap" or "traffic.tlog"
    partial: list[str] = field(default_factory=list)  #: what is missing or cut short, one line each

    def table(self, name: str) -> pd.DataFrame:
        """One of :data:`TABLES` by name."""
        if name not in TABLES:
            raise KeyError(f"no table {name!r}: the tables are {', '.join(TABLES)}")
        frame: pd.DataFrame = getattr(self, name)
        return frame


def _frame(rows: list[dict], columns: list[str]) -> pd.DataFrame:
    import pandas as pd

    frame = pd.DataFrame(rows, columns=columns)
    return frame.astype({c: float for c in columns if c in ("t", "session_s", "x", "y", "z", "yaw")}, errors="ignore")


def _num(v: Any) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


class _MissionTime:
    """Session time → mission time, from the mission's state changes ((session s, mission s or None, state))."""

    def __init__(self, changes: list[tuple[float, float | None, str]]) -> None:
        self.changes = sorted(changes)

    def __call__(self, session_s: float) -> float:
        t = math.nan
        for when, tau, state in self.changes:
            if when > session_s:
                break
            if tau is None:
                continue
            frozen = state in ("done", "expired", "aborted", "failed", "paused")
            t = tau if frozen else tau + (session_s - when)
        return t


def _read_json(path: Path, partial: list[str]) -> Any:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        partial.append(f"{path.name}: not readable JSON ({type(error).__name__})")
        return None


def _load_mission(folder: Path, partial: list[str]) -> Mission | None:
    from mission.files.missionfile import MissionError, load_mission

    path = folder / "mission.toml"
    if not path.is_file():
        partial.append("mission.toml: missing")
        return None
    try:
        return load_mission(path)
    except (MissionError, OSError, ValueError) as error:
        partial.append(f"mission.toml: no longer loads ({str(error).splitlines()[0] if str(error) else error})")
        return None


def open_run(path: str | os.PathLike) -> Run:
    """The run folder at ``path`` as a :class:`Run` (see the module docstring); :class:`RunError`
    if it is not a run folder."""
    folder = Path(path)
    if not folder.is_dir():
        raise RunError(f"{folder}: not a folder")
    if not any((folder / name).is_file() for name in ("run.mcap", "traffic.tlog", "run.json")):
        raise RunError(f"{folder}: not a run folder (no run.mcap, traffic.tlog or run.json)")
    partial: list[str] = []
    summary = _read_json(folder / "summary.json", partial)
    if summary is None:
        partial.append("summary.json: missing (the run did not end cleanly)")
    if not isinstance(summary, dict):
        summary = {}
    mission = _load_mission(folder, partial)
    if (folder / "run.mcap").is_file():
        from gcs.record.reader import McapError, read_mcap

        try:
            content = read_mcap(folder / "run.mcap")
        except McapError as error:
            raise RunError(str(error)) from None
        if content.problem:
            partial.append(f"run.mcap: {content.problem}; read up to there")
        tables = _from_mcap(content)
        source = "run.mcap"
    elif (folder / "traffic.tlog").is_file():
        tables = _from_tlog(folder, partial)
        source = "traffic.tlog"
    else:
        raise RunError(f"{folder}: neither run.mcap nor traffic.tlog: nothing to read")
    positions, states, broadcasts, events, rounds = tables
    return Run(folder, positions, states, broadcasts, events, rounds, summary=summary, mission=mission,
               source=source, partial=partial)


def _from_mcap(content: McapContent) -> tuple[pd.DataFrame, ...]:
    changes = [(_num(m.get("session_s")), m.get("t_s"), str(m.get("state"))) for _, m in
               content.topics.get("/coordinator/state", [])]
    mission_time = _MissionTime(changes)
    states = []
    for topic, session_s, m in content.messages("/vehicle/"):
        if topic.endswith("/state"):
            duty = list(m.get("duty") or [])[:4] + [None] * 4
            states.append({**{c: m.get(c) for c in STATE_COLUMNS}, "session_s": session_s,
                           **{f"duty{i + 1}": duty[i] for i in range(4)}})
    states.sort(key=lambda r: (r["session_s"], r["id"]))
    positions = [{c: r[c] for c in POSITION_COLUMNS} for r in states]
    broadcasts = []
    for session_s, m in content.topics.get("/coordinator/rounds", []):
        for agent, xy in (m.get("positions") or {}).items():
            v = (m.get("velocities") or {}).get(agent, [None, None])
            broadcasts.append({"t": m.get("t_s"), "session_s": session_s, "k": m.get("k"), "kind": "round",
                               "id": int(agent), "from": None, "x": xy[0], "y": xy[1], "vx": v[0], "vy": v[1],
                               "graph": m.get("graph")})
    for session_s, m in content.topics.get("/network/events", []):
        broadcasts.append({"t": m.get("t_s"), "session_s": session_s, "k": m.get("seq"), "kind": m.get("kind"),
                           "id": m.get("agent"), "from": m.get("from", m.get("agent")), "x": m.get("value_x"),
                           "y": m.get("value_y"), "vx": None, "vy": None, "graph": None})
    events = [{"t": mission_time(session_s), "session_s": session_s, "level": _LEVELS.get(m.get("level"), "unknown"),
               "source": m.get("name"), "text": m.get("message")} for session_s, m in content.topics.get("/log", [])]
    rounds = _rounds([(session_s, m) for session_s, m in content.topics.get("/coordinator/rounds", [])])
    return (_frame(positions, POSITION_COLUMNS), _frame(states, STATE_COLUMNS),
            _frame(broadcasts, BROADCAST_COLUMNS), _frame(events, EVENT_COLUMNS), rounds)


def _rounds(records: list[tuple[float, dict]]) -> pd.DataFrame:
    """One row per round: ROUND_COLUMNS, then the protocol's own record's fields."""
    rows = [{"t": m.get("t_s"), "session_s": session_s, "agents": m.get("agents"),
             **{k: v for k, v in m.items() if k not in _PER_AGENT}} for session_s, m in records if isinstance(m, dict)]
    extra = sorted({k for r in rows for k in r} - set(ROUND_COLUMNS))
    return _frame(rows, ROUND_COLUMNS + extra)


def _from_tlog(folder: Path, partial: list[str]) -> tuple[pd.DataFrame, ...]:
    """An older run: poses from the tlog, rounds from record.json, events from events.log."""
    from gcs.link import GCS_SYSTEM_ID
    from gcs.runlog import read_tlog
    from mission.dialect import concord as M
    from mission.frames import enu_to_ned, euler_frd_to_flu

    record = _read_json(folder / "record.json", partial)
    record = record if isinstance(record, dict) else {}
    clock = record.get("clock") or {}
    unix0 = _num(clock.get("unix_s")) - _num(clock.get("monotonic_s"))
    if not math.isfinite(unix0):
        partial.append("record.json: no clock pair: mission times unknown (t is NaN)")
    mission_time = _MissionTime([(_num(s.get("wall_s")), s.get("t_s"), str(s.get("state")))
                                 for s in record.get("states", []) if isinstance(s, dict)])
    parser = M.MAVLink(None, 0, 0)
    parser.robust_parsing = True
    last: dict[int, dict] = {}
    states: list[dict] = []
    try:
        for unix, frame in read_tlog(folder / "traffic.tlog"):
            for msg in parser.parse_buffer(frame) or []:
                sysid = msg.get_srcSystem()
                if sysid == GCS_SYSTEM_ID:
                    continue
                row = last.setdefault(sysid, {"yaw": math.nan, "roll": math.nan, "pitch": math.nan})
                if isinstance(msg, M.MAVLink_attitude_message):
                    row["roll"], row["pitch"], row["yaw"] = euler_frd_to_flu(msg.roll, msg.pitch, msg.yaw)
                if not isinstance(msg, M.MAVLink_local_position_ned_message):
                    continue
                session_s = unix - unix0
                x, y, z = enu_to_ned(np.array([msg.x, msg.y, msg.z]))  # (its own inverse: NED to ENU)
                vx, vy, _ = enu_to_ned(np.array([msg.vx, msg.vy, msg.vz]))
                states.append({"t": mission_time(session_s), "session_s": session_s, "id": sysid, "x": x, "y": y,
                               "z": z, "vx": vx, "vy": vy, **row})
    except OSError as error:
        partial.append(f"traffic.tlog: cannot be read to its end ({error.strerror or error})")
    partial.append("an older run (no run.mcap): states hold position, velocity and attitude only")
    positions = [{c: r.get(c) for c in POSITION_COLUMNS} for r in states]
    broadcasts = [{"t": s.get("t_s"), "session_s": math.nan, "k": s.get("k"), "kind": "round", "id": int(a),
                   "from": None, "x": xy[0], "y": xy[1], "vx": None, "vy": None, "graph": s.get("graph")}
                  for s in record.get("samples", []) if isinstance(s, dict)
                  for a, xy in (s.get("positions") or {}).items()]
    events = [{"t": e.get("mission_s"), "session_s": e.get("wall_s"), "level": e.get("level"),
               "source": "concord" if e.get("sysid") is None else f"vehicle {e.get('sysid')}", "text": e.get("text")}
              for e in record.get("events", []) if isinstance(e, dict)]
    rounds = _rounds([(math.nan, s) for s in record.get("samples", []) if isinstance(s, dict)])
    return (_frame(positions, POSITION_COLUMNS), _frame(states, STATE_COLUMNS),
            _frame(broadcasts, BROADCAST_COLUMNS), _frame(events, EVENT_COLUMNS), rounds)


@dataclass
class SweepRun:
    """A sweep's folder read back: one row per run (results.csv) and the sweep's summary."""

    path: Path
    results: pd.DataFrame
    summary: dict[str, Any]


def open_sweep(path: str | os.PathLike) -> SweepRun:
    """The sweep folder at ``path`` (what ``concord sweep`` wrote); :class:`RunError` if it is not one."""
    import pandas as pd

    folder = Path(path)
    csv = folder / "results.csv"
    if not csv.is_file():
        raise RunError(f"{folder}: not a sweep folder (no results.csv)")
    try:
        results = pd.read_csv(csv)
    except (OSError, ValueError) as error:
        raise RunError(f"{csv}: not a readable table ({type(error).__name__}: {error})") from None
    partial: list[str] = []
    summary = _read_json(folder / "summary.json", partial)
    return SweepRun(folder, results, summary if isinstance(summary, dict) else {})


def export(run: Run, out: Path, fmt: str) -> list[Path]:
    """Write ``run``'s tables into ``out`` as ``<table>.parquet`` or ``<table>.csv``; the files written."""
    if fmt not in ("parquet", "csv"):
        raise ValueError(f"--to is parquet or csv, not {fmt!r}")
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in TABLES:
        target = out / f"{name}.{fmt}"
        table = run.table(name)
        if fmt == "parquet":
            table.to_parquet(target, index=False)
        else:
            table.to_csv(target, index=False)
        written.append(target)
    return written
