"""What the app shows, as plain immutable data: one :class:`FleetSnapshot` per refresh, and
one :class:`SeriesData` per vehicle for the plots.

A snapshot is a copy made by the service (on its own thread, under its own lock), so the UI
never touches the live link, fleet model or coordinator. Every field carries its unit; positions
are in the arena frame (ENU, metres), times in seconds. :meth:`FleetSnapshot.as_dict` and
:meth:`FleetSnapshot.from_dict` give a JSON-ready form (what :class:`~gcs.app.service.RecordedService`
plays back).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from mission.command_line import Record
from mission.vocabulary import Kind, MissionState

ROBOT_DIAMETER_M = 0.34  #: a Qbot's footprint (Section 3.5.1), drawn to scale on the map


@dataclass(frozen=True)
class VehicleRow:
    """One vehicle: what the fleet model and the link know of it."""

    sysid: int
    kind: Kind | None = None  #: None: not heard yet
    mode: str = "-"  #: the PX4 mode's label
    armed: bool = False
    battery_pct: float = math.nan  #: remaining charge, %
    battery_v: float = math.nan
    pos_enu_m: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    heading_rad: float = math.nan  #: anticlockwise from +x (East)
    link_age_s: float = math.inf  #: since its last HEARTBEAT
    loss_pct: float = 0.0  #: frames lost over the link's rate window, %
    rate_hz: float = 0.0  #: frames per second
    lost: bool = False  #: flagged lost by the link
    consensus_state: str | None = None  #: its CONCORD_STATUS state name
    consensus_k: int | None = None  #: the sample index it last reported
    target_xy_m: tuple[float, float] | None = None  #: where it is heading now (its consensus target)
    trail_xy_m: tuple[tuple[float, float], ...] = ()  #: its recent positions, oldest first
    diameter_m: float | None = None  #: footprint to draw to scale (robots), None: a point
    attitude_rad: tuple[float, float, float] = (math.nan, math.nan, math.nan)  #: roll, pitch, yaw (FLU in ENU)
    vel_enu_mps: tuple[float, float, float] = (math.nan, math.nan, math.nan)
    texts: tuple[str, ...] = ()  #: recent STATUSTEXTs, newest last, each "SEVERITY text"
    params_total: int | None = None  #: PARAM_VALUE's param_count, None before any PARAM_VALUE
    params: tuple[tuple[str, float], ...] = ()  #: (name, value) received so far, sorted by name
    in_air: bool | None = None
    failsafe: bool = False
    #: (MAVLink network, system id) of a vehicle beyond network 0, or named otherwise than
    #: by its system id (a mission's agent id: mission.wire.networks); None: ``sysid`` is its system id
    address: tuple[int, int] | None = None

    @property
    def xy(self) -> tuple[float, float]:
        """Horizontal position (x, y), m."""
        return (self.pos_enu_m[0], self.pos_enu_m[1])


#: the columns of :class:`SeriesData` as long as its time axis, besides ``pwm_us``
_SERIES_COLUMNS = ("t_s", "x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "wheel_left_mps", "wheel_right_mps")


@dataclass(frozen=True)
class SeriesData:
    """One vehicle's history, for the plots: every column as long as ``t_s`` (NaN where
    unknown); ``pwm_us`` has one column per motor channel (none for robots)."""

    sysid: int
    kind: str | None
    t_s: tuple[float, ...]  #: mission (or vehicle) time, s, ascending
    x_m: tuple[float, ...]
    y_m: tuple[float, ...]
    z_m: tuple[float, ...]
    roll_rad: tuple[float, ...]
    pitch_rad: tuple[float, ...]
    wheel_left_mps: tuple[float, ...]
    wheel_right_mps: tuple[float, ...]
    pwm_us: tuple[tuple[float, ...], ...] = ()

    def thinned(self, max_points: int) -> SeriesData:
        """The same history at most ``max_points`` rows long (evenly spaced rows, the last kept)."""
        n = len(self.t_s)
        if n <= max_points:
            return self
        step = (n - 1) / max(1, max_points - 1)
        keep = sorted({n - 1 - round(i * step) for i in range(max(1, max_points))})

        def pick(column: tuple[float, ...]) -> tuple[float, ...]:
            return tuple(column[i] for i in keep)

        # replace() takes the columns by name (each a tuple[float, ...] field), which mypy cannot follow
        columns: dict[str, Any] = {name: pick(getattr(self, name)) for name in _SERIES_COLUMNS}  # Any: so
        return replace(self, **columns, pwm_us=tuple(pick(c) for c in self.pwm_us))

    @classmethod
    def from_dict(cls, data: Record) -> SeriesData:
        """The series :func:`dataclasses.asdict` gave (lists become tuples)."""
        d = dict(data)
        for name in _SERIES_COLUMNS:
            d[name] = tuple(d.get(name, ()))
        d["pwm_us"] = tuple(tuple(c) for c in d.get("pwm_us", ()))
        return cls(**d)


@dataclass(frozen=True)
class ConditionRow:
    """One convergence condition of the mission, its verdict and its numbers."""

    source: str  #: where in the thesis, e.g. "Theorem 4.1 (4.11)"
    statement: str
    holds: bool
    detail: str  #: the numbers, for a person

    @property
    def mark(self) -> str:
        """✓ or ✗."""
        return "✓" if self.holds else "✗"


@dataclass(frozen=True)
class EventRow:
    """One entry of the coordinator's log; ``seq`` numbers them from 0, oldest first."""

    seq: int
    level: str  #: "info", "warning" or "error"
    text: str
    wall_s: float | None = None
    mission_s: float | None = None
    sysid: int | None = None

    def when(self) -> str:
        """The mission time, 8 characters wide (a dash before the start)."""
        return f"{self.mission_s:8.2f}" if self.mission_s is not None else "       -"

    def what(self) -> str:
        """The vehicle if any, and the text."""
        return f"[{self.sysid}] {self.text}" if self.sysid is not None else self.text

    def line(self) -> str:
        """One line: mission time (or a dash), the vehicle if any, and the text."""
        return f"{self.when()}  {self.what()}"


@dataclass(frozen=True)
class MissionSnapshot:
    """The coordinator: the mission, where the protocol is, and how far the fleet agrees."""

    name: str = ""
    protocol: str = ""  #: "" while no mission is loaded
    state: MissionState = MissionState.IDLE
    synchronous: bool = True
    mission_s: float | None = None  #: mission time, None before the start
    duration_s: float | None = None
    k: int | None = None  #: the last sample sent (synchronous)
    t_k: float | None = None  #: its time, mission s
    next_sample_s: float | None = None  #: mission seconds to t_{k+1}
    graph_index: int | None = None  #: which graph of the schedule is in force
    graph_count: int | None = None  #: how many the schedule has
    edges: tuple[tuple[int, int], ...] = ()  #: (j, i): j's state reaches i, in the graph in force
    conditions: tuple[ConditionRow, ...] = ()
    disagreement_m: float = math.nan  #: max ‖x_i − x_j‖ now
    disagreement_history: tuple[float, ...] = ()  #: the same over time, oldest first
    broadcasts: int = 0  #: sent so far, all agents
    periodic_broadcasts: int = 0  #: what periodic sampling would have sent by now
    override_used: bool = False  #: started although a condition fails
    reached_at_s: float | None = None  #: mission time the physical criterion was declared
    agreement: str | None = None  #: the protocol-agreement verdict, once the run ended (mission.maths.agreement)
    agreed: bool | None = None  #: whether the protocol agrees, once the run ended
    error: str | None = None


@dataclass(frozen=True)
class FleetSnapshot:
    """Everything one refresh of the app draws."""

    wall_s: float = 0.0  #: the service's clock when the copy was made
    vehicles: tuple[VehicleRow, ...] = ()
    mission: MissionSnapshot = field(default_factory=MissionSnapshot)
    events: tuple[EventRow, ...] = ()  #: the most recent events, oldest first
    arena_m: tuple[float, float, float, float] | None = None  #: x_min, x_max, y_min, y_max (None: fit)
    #: simulated seconds per wall second lately, in a world's lockstep (None: not in one)
    real_time_factor: float | None = None

    def vehicle(self, sysid: int) -> VehicleRow | None:
        """The row of ``sysid``, or None."""
        return next((v for v in self.vehicles if v.sysid == sysid), None)

    def as_dict(self) -> Record:
        """A JSON-ready form (NaN and infinity stay floats; use ``allow_nan``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Record) -> FleetSnapshot:
        """The snapshot :meth:`as_dict` gave (lists become tuples)."""
        m = dict(data.get("mission") or {})
        m["edges"] = tuple(tuple(e) for e in m.get("edges", ()))
        m["conditions"] = tuple(ConditionRow(**c) for c in m.get("conditions", ()))
        m["disagreement_history"] = tuple(m.get("disagreement_history", ()))
        vehicles = []
        for v in data.get("vehicles", ()):
            v = dict(v)
            for name in ("pos_enu_m", "attitude_rad", "vel_enu_mps"):
                v[name] = tuple(v.get(name, (math.nan,) * 3))
            v["texts"] = tuple(v.get("texts", ()))
            v["params"] = tuple(tuple(p) for p in v.get("params", ()))
            if v.get("target_xy_m") is not None:
                v["target_xy_m"] = tuple(v["target_xy_m"])
            v["trail_xy_m"] = tuple(tuple(p) for p in v.get("trail_xy_m", ()))
            vehicles.append(VehicleRow(**v))
        arena = data.get("arena_m")
        return cls(wall_s=float(data.get("wall_s", 0.0)), vehicles=tuple(vehicles),
                   mission=MissionSnapshot(**m), events=tuple(EventRow(**e) for e in data.get("events", ())),
                   arena_m=tuple(arena) if arena is not None else None,
                   real_time_factor=data.get("real_time_factor"))
