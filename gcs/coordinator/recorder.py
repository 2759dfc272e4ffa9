"""The coordinator's record of a run: every vehicle's telemetry in mission time, and the
limits of :func:`sitl.batched.simulate_fleet`'s runs that the telemetry shows.

Every :data:`~mission.maths.ideal.RECORD_STEP_S` of mission time (or every step, whichever is
longer) it keeps, per agent in mission order, the position, height, velocity, heading,
attitude and its reference (ATTITUDE_TARGET), and the wheel speeds (robots) or PWM duties
(quadrotors) the fleet model holds. The rows go to a temporary file as they are taken, not
to memory: a row of a 1000-agent fleet is 136 kB, ten a second, and a long run must not
grow the ground station (issue 32).
"""

from __future__ import annotations

import math
import tempfile

import numpy as np

from gcs.coordinator.common import EPS_S, Agent, finite_xy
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


class Recorder:
    """The telemetry of ``agents`` (in mission order) read through ``view``, row by row,
    each row written to a temporary file (floats: the time, then each field for every
    vehicle) and read back whole by :meth:`arrays`."""

    def __init__(self, mission: Mission, agents: list[Agent], view: FleetView) -> None:
        self.mission, self.agents, self.view = mission, agents, view
        self._file = tempfile.TemporaryFile(prefix="concord-record-")
        self._rows = 0
        self._last_t = -math.inf
        self.next_s = 0.0  #: mission time of the next row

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
        row = np.full(1 + _WIDTH * n, np.nan)
        row[0] = tau
        fields, start = {}, 1
        for name, width in ROW_FIELDS:
            fields[name] = row[start:start + width * n].reshape(n, width)
            start += width * n
        for v in self.agents:
            vs = self.view.state(v.sysid)
            if vs is None:
                continue
            p = finite_xy(getattr(vs, "pos_enu_m", None))
            if p is not None:
                fields["xy"][v.index] = p
            fields["z"][v.index] = self.view.z(v.sysid)
            w = finite_xy(getattr(vs, "vel_enu_mps", None))
            if w is not None:
                fields["vel"][v.index] = w
            h = getattr(vs, "heading_rad", None)
            fields["heading"][v.index] = float(h) if isinstance(h, (int, float)) else np.nan
            for name, attribute, width in (("att", "attitude", 3), ("ref", "attitude_target", 2)):
                try:
                    fields[name][v.index] = np.asarray(getattr(vs, attribute, None), dtype=float).reshape(3)[:width]
                except (TypeError, ValueError):
                    pass
            if v.kind == Kind.ROVER:
                fields["wheels"][v.index] = getattr(vs, "wheel_mps", (np.nan, np.nan))
            else:
                pwm = tuple(getattr(vs, "pwm_us", ()))[:4]
                if len(pwm) == 4:
                    fields["duty"][v.index] = pwm_us_to_duty_pct(pwm)
        self._file.write(row.tobytes())
        self._rows += 1

    def arrays(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The times (T,) and each series as an array (T, N, ...) (``z`` and ``heading`` (T, N))."""
        n = len(self.agents)
        self._file.flush()
        self._file.seek(0)
        table = np.fromfile(self._file, dtype=np.float64).reshape(self._rows, 1 + _WIDTH * n)
        self._file.seek(0, 2)
        out, start = {}, 1
        for name, width in ROW_FIELDS:
            block = table[:, start:start + width * n]
            out[name] = block.reshape(self._rows, n) if width == 1 else block.reshape(self._rows, n, width)
            start += width * n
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
