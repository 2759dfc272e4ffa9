"""The coordinator's record of a run: every vehicle's telemetry in mission time, and the
limits of :func:`sitl.batched.simulate_fleet`'s runs that the telemetry shows.

Every :data:`~mission.maths.ideal.RECORD_STEP_S` of mission time (or every step, whichever is
longer) it keeps, per agent in mission order, the position, height, velocity, heading,
attitude and its reference (ATTITUDE_TARGET), and the wheel speeds (robots) or PWM duties
(quadrotors) the fleet model holds. The rows go to a temporary file as they are taken, not
to memory: a row of a 1000-agent fleet is 136 kB, ten a second, and a long run must not
grow the ground station (issue 32); only if the disk refuses one are the rest kept in memory.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable

import numpy as np

from gcs.coordinator.common import EPS_S, Agent
from gcs.coordinator.view import FleetView
from mission.files.missionfile import Mission
from mission.files.summary import RunSummary
from mission.maths.ideal import RECORD_STEP_S
from mission.vocabulary import Kind
from mission.wire.actuators import pwm_us_to_duty_pct

#: what is recorded each RECORD_STEP_S: mission time, then per vehicle its position,
#: altitude, velocity, heading, attitude, the roll and pitch its attitude loop is asked
#: for (quadrotors), wheel speeds (robots) and PWM duties (quadrotors): (name, width a vehicle)
ROW_FIELDS = (("xy", 2), ("z", 1), ("vel", 2), ("heading", 1), ("att", 3), ("ref", 2), ("wheels", 2), ("duty", 4))
ROW_KEYS = ("t", *(name for name, _ in ROW_FIELDS))
_WIDTH = sum(width for _, width in ROW_FIELDS)  #: floats a vehicle takes in a row


_XY_COLUMNS = (0, 3)  #: where xy and vel start in a vehicle's fields
_DUTY = _WIDTH - 4  #: where the duties start
_NAN2, _NAN3 = (math.nan,) * 2, (math.nan,) * 3


def _triple(values: object, width: int) -> tuple[float, ...]:
    """The first ``width`` of three floats, NaN unless ``values`` is three numbers."""
    try:
        a, b, c = (float(x) for x in values)  # type: ignore[attr-defined]  # any iterable of three
    except (TypeError, ValueError):
        return _NAN3[:width]
    return (a, b, c)[:width]


def _fields(vs: object, rover: bool) -> list[float]:
    """One vehicle's fields of a row (ROW_FIELDS order, before the checks :meth:`Recorder.take`
    makes on the whole row): floats, NaN where the telemetry has not given them."""
    x, y, z = _triple(getattr(vs, "pos_enu_m", None), 3)
    vx, vy = _triple(getattr(vs, "vel_enu_mps", None), 3)[:2]
    h = getattr(vs, "heading_rad", None)
    heading = float(h) if isinstance(h, (int, float)) else math.nan
    att, ref = _triple(getattr(vs, "attitude", None), 3), _triple(getattr(vs, "attitude_target", None), 2)
    pwm: tuple[float, ...] = (math.nan,) * 4
    if rover:
        wheels = tuple(float(w) for w in getattr(vs, "wheel_mps", _NAN2))
    else:
        given = tuple(getattr(vs, "pwm_us", ()))[:4]
        wheels = _NAN2
        if len(given) == 4:
            pwm = tuple(float(p) for p in given)
    return [x, y, z, vx, vy, heading, *att, *ref, *wheels, *pwm]


class Recorder:
    """The telemetry of ``agents`` (in mission order) read through ``view``, row by row,
    each row written to a temporary file (floats: the time, then every vehicle's fields in
    :data:`ROW_FIELDS` order) and read back whole by :meth:`arrays`."""

    def __init__(self, mission: Mission, agents: list[Agent], view: FleetView) -> None:
        self.mission, self.agents, self.view = mission, agents, view
        self._file = tempfile.TemporaryFile(prefix="concord-record-", buffering=0)
        self._on_disk = 0  #: rows written whole to the file
        self._in_memory: list[bytes] | None = None  #: the rows after a write the disk refused
        self._rows = 0
        self._last_t = -math.inf
        self.next_s = 0.0  #: mission time of the next row
        #: called with (mission time, the row's fields (N, fields)) after each row is kept
        self.on_row: Callable[[float, np.ndarray], None] | None = None

    @property
    def recorded(self) -> bool:
        """Whether any row has been taken."""
        return self._rows > 0

    def take(self, tau: float | None, force: bool = False) -> None:
        """A row at mission time ``tau`` if one is due (``force``: due now), never two at one time."""
        if tau is None or (not force and tau + EPS_S < self.next_s):
            return
        if tau <= self._last_t:
            return
        self.next_s, self._last_t = tau + RECORD_STEP_S, tau
        n = len(self.agents)
        per = np.full((n, _WIDTH), np.nan)  # a vehicle's fields side by side, in ROW_FIELDS order
        for v in self.agents:
            vs = self.view.state(v.sysid)
            if vs is not None:
                per[v.index] = _fields(vs, v.kind == Kind.ROVER)
        for start in _XY_COLUMNS:  # a position or velocity is kept only whole and finite
            pair = per[:, start:start + 2]
            pair[~np.isfinite(pair).all(axis=1)] = np.nan
        duty = per[:, _DUTY:_DUTY + 4]
        duty[:] = pwm_us_to_duty_pct(duty)
        self._keep(np.array([tau]).tobytes() + per.tobytes())
        self._rows += 1
        if self.on_row is not None:
            self.on_row(tau, per)

    def _keep(self, data: bytes) -> None:
        """One row to the file or, once the disk has refused one (full, or a file-size
        limit: the run folder's files say so), to memory: the summary needs every row."""
        if self._in_memory is None:
            try:
                written = self._file.write(data)
            except OSError:
                written = None
            if written == len(data):
                self._on_disk += 1
                return
            self._in_memory = []
            try:
                self._file.truncate(self._on_disk * len(data))
            except OSError:
                pass
        self._in_memory.append(data)

    def arrays(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The times (T,) and each series as an array (T, N, ...) (``z`` and ``heading`` (T, N))."""
        n = len(self.agents)
        width = 1 + _WIDTH * n
        self._file.seek(0)
        on_disk = np.fromfile(self._file, dtype=np.float64, count=self._on_disk * width)
        self._file.seek(0, 2)
        later = np.frombuffer(b"".join(self._in_memory or []), dtype=np.float64)
        table = np.concatenate((on_disk, later)).reshape(self._rows, width)
        per = table[:, 1:].reshape(self._rows, n, _WIDTH)
        out, start = {}, 0
        for name, size in ROW_FIELDS:
            out[name] = per[:, :, start] if size == 1 else per[:, :, start:start + size]
            start += size
        return table[:, 0].copy(), out

    def limits(self, arrays: dict[str, np.ndarray], takeoff_s: float | None) -> RunSummary:
        """Of :func:`sitl.batched.simulate_fleet`'s limits, those the telemetry shows (and the
        quadrotors' take-off time, when they took off)."""
        out: RunSummary = {}
        kinds = np.array([a.kind for a in self.mission.agents])
        robots, quads = kinds == Kind.ROVER, kinds == Kind.QUAD
        if takeoff_s is not None:
            out["takeoff_s"] = takeoff_s
        xy = arrays["xy"]
        wheels = np.abs(arrays["wheels"][:, robots])
        if robots.any() and np.isfinite(wheels).any():
            out["max_wheel_speed_mps"] = float(np.nanmax(wheels))
        duty = arrays["duty"][:, quads]
        if quads.any() and np.isfinite(duty).any():
            out["pwm_duty_range"] = [float(np.nanmin(duty)), float(np.nanmax(duty))]
        if robots.sum() > 1 and len(xy):
            closest = min_separation(xy[:, robots])
            if math.isfinite(closest):
                out["min_robot_separation_m"] = closest
        if quads.any() and len(xy):
            tilt = np.abs(arrays["att"][:, quads, :2])
            if np.isfinite(tilt).any():
                out["max_tilt_deg"] = float(np.degrees(np.nanmax(tilt)))
            out["final_altitude_m"] = {
                str(a.id): float(self.view.z(a.id)) for a, q in zip(self.mission.agents, quads) if q
            }
        return out


def min_separation(xy: np.ndarray) -> float:
    """The least distance between two of the positions (T, N, 2) at any one time (rows
    with a NaN skip that vehicle), inf if no two are known at once: each row's nearest pair
    from a k-d tree, so that a thousand robots cost O(N log N) a row, not an N × N matrix."""
    from scipy.spatial import cKDTree

    best = math.inf
    for row in xy:
        known = row[np.isfinite(row).all(axis=1)]
        if len(known) > 1:
            distance, _ = cKDTree(known).query(known, k=2)
            best = min(best, float(distance[:, 1].min()))
    return best
