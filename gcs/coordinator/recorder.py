"""The coordinator's record of a run: every vehicle's telemetry in mission time, and the
limits of :func:`sitl.batched.simulate_fleet`'s runs that the telemetry shows.

Every :data:`~mission.maths.ideal.RECORD_STEP_S` of mission time (or every step, whichever is
longer) it keeps, per agent in mission order, the position, height, velocity, heading,
attitude and its reference (ATTITUDE_TARGET), and the wheel speeds (robots) or PWM duties
(quadrotors) the fleet model holds.
"""

from __future__ import annotations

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
#: for (quadrotors), wheel speeds (robots) and PWM duties (quadrotors)
ROW_KEYS = ("t", "xy", "z", "vel", "heading", "att", "ref", "wheels", "duty")


class Recorder:
    """The telemetry of ``agents`` (in mission order) read through ``view``, row by row."""

    def __init__(self, mission: Mission, agents: list[Agent], view: FleetView) -> None:
        self.mission, self.agents, self.view = mission, agents, view
        self.rows: dict[str, list] = {k: [] for k in ROW_KEYS}
        self.next_s = 0.0  #: mission time of the next row

    @property
    def recorded(self) -> bool:
        """Whether any row has been taken."""
        return bool(self.rows["t"])

    def take(self, tau: float | None, force: bool = False) -> None:
        """A row at mission time ``tau`` if one is due (``force``: due now), never two at one time."""
        if tau is None or (not force and tau + EPS_S < self.next_s):
            return
        if self.rows["t"] and tau <= self.rows["t"][-1]:
            return
        self.next_s = tau + RECORD_STEP_S
        n = len(self.agents)
        xy, z = np.full((n, 2), np.nan), np.full(n, np.nan)
        vel, heading, att = np.full((n, 2), np.nan), np.full(n, np.nan), np.full((n, 3), np.nan)
        ref = np.full((n, 2), np.nan)
        wheels, duty = np.full((n, 2), np.nan), np.full((n, 4), np.nan)
        for v in self.agents:
            vs = self.view.state(v.sysid)
            if vs is None:
                continue
            p = finite_xy(getattr(vs, "pos_enu_m", None))
            if p is not None:
                xy[v.index] = p
            z[v.index] = self.view.z(v.sysid)
            w = finite_xy(getattr(vs, "vel_enu_mps", None))
            if w is not None:
                vel[v.index] = w
            h = getattr(vs, "heading_rad", None)
            heading[v.index] = float(h) if isinstance(h, (int, float)) else np.nan
            for out, name, width in ((att, "attitude", 3), (ref, "attitude_target", 2)):
                try:
                    out[v.index] = np.asarray(getattr(vs, name, None), dtype=float).reshape(3)[:width]
                except (TypeError, ValueError):
                    pass
            if v.kind == Kind.ROVER:
                wheels[v.index] = getattr(vs, "wheel_mps", (np.nan, np.nan))
            else:
                pwm = tuple(getattr(vs, "pwm_us", ()))[:4]
                if len(pwm) == 4:
                    duty[v.index] = pwm_us_to_duty_pct(pwm)
        for key, value in zip(ROW_KEYS, (tau, xy, z, vel, heading, att, ref, wheels, duty)):
            self.rows[key].append(value)

    def arrays(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The times (T,) and each series as an array (T, N, ...)."""
        r, n = self.rows, len(self.agents)
        times = np.array(r["t"], dtype=float)
        return times, {
            "xy": np.array(r["xy"]).reshape(-1, n, 2), "z": np.array(r["z"]).reshape(-1, n),
            "vel": np.array(r["vel"]).reshape(-1, n, 2), "heading": np.array(r["heading"]).reshape(-1, n),
            "att": np.array(r["att"]).reshape(-1, n, 3), "ref": np.array(r["ref"]).reshape(-1, n, 2),
            "wheels": np.array(r["wheels"]).reshape(-1, n, 2),
            "duty": np.array(r["duty"]).reshape(-1, n, 4),
        }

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
                str(a.id): float(self.view.z(a.id)) for a, q in zip(self.mission.agents, quads) if q
            }
        return out
