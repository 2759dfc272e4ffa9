"""The app's one dependency: a small service that hands out snapshots and takes the
operator's actions.

:class:`FleetService` is the contract. The UI calls :meth:`~FleetService.snapshot` on a
timer (5–10 Hz) and the actions when a key is pressed; every call returns at once — a live
service queues the action for its own worker thread (which owns the link, the fleet model and
the coordinator) and the outcome shows up in a later snapshot (state, events). An action that
cannot be taken now may raise :class:`ServiceError`; the app shows its message.

Two services here need no vehicles: :class:`FakeService` (a fixed, editable snapshot, a demo
history for the plots and a record of every call, for tests) and :class:`RecordedService`
(snapshots recorded with their times, played back on an injected clock, with pause, resume
and a playback speed).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from gcs.app.snapshot import (
    ROBOT_DIAMETER_M,
    ConditionRow,
    EventRow,
    FleetSnapshot,
    MissionSnapshot,
    SeriesData,
    VehicleRow,
)
from mission.vocabulary import Kind, MissionState
from mission.wire.modes import Mode

#: the actions a service takes, by the name the app calls them with
ACTIONS = ("start", "pause", "resume", "abort", "arm", "disarm", "land", "takeoff", "rtl", "set_mode",
           "fetch_params", "set_param")


class ServiceError(Exception):
    """An action the service cannot take now (its message is shown to the operator)."""


def refused_start_message(sources: Sequence[str]) -> str:
    """The message of a start refused because the conditions at ``sources`` fail."""
    return (f"not started: the mission's conditions fail ({', '.join(sources)}); "
            "shift+S starts anyway (recorded)")


@runtime_checkable
class FleetService(Protocol):
    """What the app needs of the ground station: snapshots in, actions out, nothing blocking.
    A replay may also offer ``faster()``, ``slower()`` and ``speed`` (the app checks)."""

    def snapshot(self) -> FleetSnapshot:
        """A consistent copy of the fleet, the link and the coordinator now (cheap: called
        from the UI thread several times a second)."""
        ...

    def series(self, max_points: int = 200) -> tuple[SeriesData, ...]:
        """Every vehicle's history, at most ``max_points`` rows each (the app asks only while
        the plots are shown, at most twice a second)."""
        ...

    def start(self, override: bool = False) -> None:
        """Start the mission (preparing the fleet first if it is not ready); with failing
        conditions only with ``override`` (recorded), else :class:`ServiceError`."""
        ...

    def pause(self) -> None:
        """Pause the mission: robots hold, quadrotors hover."""
        ...

    def resume(self) -> None:
        """Resume a paused mission."""
        ...

    def abort(self) -> None:
        """Abort the mission: robots hold, quadrotors hover then land."""
        ...

    def arm(self, sysid: int) -> None:
        """Arm one vehicle."""
        ...

    def disarm(self, sysid: int) -> None:
        """Disarm one vehicle."""
        ...

    def land(self, sysid: int) -> None:
        """Land one vehicle (a robot stops)."""
        ...

    def takeoff(self, sysid: int) -> None:
        """Take one quadrotor off."""
        ...

    def rtl(self, sysid: int) -> None:
        """Return one vehicle to its launch point."""
        ...

    def set_mode(self, sysid: int, label: str) -> None:
        """Put one vehicle in a mode (a :class:`mission.wire.modes.Mode` label)."""
        ...

    def fetch_params(self, sysid: int) -> None:
        """Ask one vehicle for all its parameters (they arrive in later snapshots)."""
        ...

    def set_param(self, sysid: int, name: str, value: float) -> None:
        """Set one of a vehicle's parameters."""
        ...


#: parameters our robots and quadrotors have (sitl/autopilot.py), with plausible values
_COMMON_PARAMS = {"BAT1_CAPACITY": 5000.0, "BAT1_N_CELLS": 3.0, "BAT_FS_V": 10.5, "BAT_WARN_V": 11.1,
                  "COM_DL_LOSS_T": 5.0, "COM_OF_LOSS_T": 1.0, "NAV_ACC_RAD": 0.2}
_ROVER_PARAMS = {**_COMMON_PARAMS, "GND_SPEED_TRIM": 0.3, "RR_HEAD_TOL": 2.0, "RR_ROT_SPEED": 0.2}
_QUAD_PARAMS = {**_COMMON_PARAMS, "MIS_TAKEOFF_ALT": 1.0, "RTL_RETURN_ALT": 1.0, "MPC_XY_CRUISE": 1.0,
                "COM_DISARM_LAND": 2.0, "FLT_LAW": 1.0, "ISMC_RHO": 0.02, "ISMC_DELTA": 0.05,
                "ALT_POLE": 2.0, "YAW_POLE": 3.0}


def _received(params: dict[str, float], count: int) -> dict:
    """VehicleRow's parameter fields after the first ``count`` PARAM_VALUEs of ``params``."""
    return {"params_total": len(params) if count else None,
            "params": tuple(sorted(list(params.items())[:count]))}


def demo_snapshot() -> FleetSnapshot:
    """A fleet mid-mission keeping a formation (three robots, one quadrotor: the example
    protocol of examples/protocols/), for tests and demos."""
    trails = {
        1: tuple((-1.5 + 0.1 * n, -1.0 + 0.06 * n) for n in range(10)),
        2: tuple((1.5 - 0.1 * n, -1.2 + 0.08 * n) for n in range(10)),
        3: tuple((0.2, 1.6 - 0.1 * n) for n in range(10)),
        4: tuple((1.2 - 0.08 * n, 1.2 - 0.08 * n) for n in range(10)),
    }
    vehicles = (
        VehicleRow(1, Kind.ROVER, "Offboard", True, 87.0, 12.1, (-0.6, -0.46, 0.0), 0.5, 0.21, 0.0, 48.0,
                   consensus_state="RUNNING", consensus_k=12, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[1], diameter_m=ROBOT_DIAMETER_M, attitude_rad=(0.0, 0.0, 0.5),
                   vel_enu_mps=(0.104, 0.058, 0.0), texts=("INFO armed", "INFO offboard control on"),
                   in_air=False, **_received(_ROVER_PARAMS, len(_ROVER_PARAMS))),
        VehicleRow(2, Kind.ROVER, "Offboard", True, 81.0, 11.9, (0.6, -0.48, 0.0), 2.6, 0.35, 1.2, 47.5,
                   consensus_state="RUNNING", consensus_k=12, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[2], diameter_m=ROBOT_DIAMETER_M, attitude_rad=(0.0, 0.0, 2.6),
                   vel_enu_mps=(-0.128, 0.077, 0.0), texts=("INFO armed",), in_air=False,
                   **_received(_ROVER_PARAMS, 4)),
        VehicleRow(3, Kind.ROVER, "Offboard", True, 90.0, 12.2, (0.2, 0.7, 0.0), -1.57, 0.12, 0.0, 49.0,
                   consensus_state="RUNNING", consensus_k=12, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[3], diameter_m=ROBOT_DIAMETER_M, attitude_rad=(0.0, 0.0, -1.57),
                   vel_enu_mps=(0.0, -0.1, 0.0), in_air=False),
        VehicleRow(4, Kind.QUAD, "Offboard", True, 64.0, 11.4, (0.48, 0.48, 0.3), -2.36, 3.9, 4.0, 0.0,
                   lost=True, consensus_state="RUNNING", consensus_k=11, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[4], attitude_rad=(0.035, -0.026, -2.36), vel_enu_mps=(-0.06, -0.06, 0.0),
                   texts=("INFO takeoff complete", "WARNING low battery: 11.4 V",
                          "CRITICAL offboard setpoints lost: holding"),
                   in_air=True, failsafe=True, **_received(_QUAD_PARAMS, 12)),
    )
    conditions = (
        ConditionRow("Theorem 3.1", "a directed spanning tree at every sampling instant", True,
                     "G0: root 1, G1: root 2, G2: root 1, G3: root 3"),
        ConditionRow("Lemma 3.1", "β keeps Ψ_k stochastic with a positive diagonal", True, "β = 0.25 < bound 0.5"),
        ConditionRow("Section 3.3.1", "a robot's turn in place ends within every sampling period", False,
                     "a 90° turn at v̄ = 0.2 m/s takes 1.34 s > shortest period 1.00 s"),
    )
    mission = MissionSnapshot(
        name="square", protocol="formation", state=MissionState.RUNNING, synchronous=True,
        mission_s=61.5, duration_s=120.0, k=12, t_k=60.0, next_sample_s=3.5, graph_index=2, graph_count=4,
        edges=((1, 2), (2, 3), (3, 1), (1, 4)), conditions=conditions, disagreement_m=1.27,
        disagreement_history=(3.4, 3.1, 2.8, 2.4, 2.1, 1.9, 1.7, 1.5, 1.4, 1.27),
        broadcasts=48, periodic_broadcasts=48,
    )
    events = (
        EventRow(0, "info", "mission loaded: 3 conditions checked, 1 fails"),
        EventRow(1, "warning", "override: starting although Lemma 6.3 (6.20) fails"),
        EventRow(2, "info", "preparing: arming every vehicle"),
        EventRow(3, "info", "quadrotor at its safety height 0.30 m", sysid=4),
        EventRow(4, "info", "running", mission_s=0.0),
        EventRow(5, "warning", "vehicle 4 lost (no heartbeat for 3.0 s)", mission_s=58.2, sysid=4),
    )
    return FleetSnapshot(wall_s=100.0, vehicles=vehicles, mission=mission, events=events,
                         arena_m=(-2.0, 2.0, -2.0, 2.0))


DEMO_TAU_S = 60.0  #: the demo histories' time constant, s


def demo_series(snapshot: FleetSnapshot, max_points: int = 200) -> tuple[SeriesData, ...]:
    """A plausible history, ``max_points`` rows from mission time 0 to now (60 s before the
    start), for each vehicle of ``snapshot`` whose position is known: an exponential approach
    to its target that ends where it is, wheel speeds for robots, a hover's small roll, pitch
    and motor commands for quadrotors."""
    end = snapshot.mission.mission_s or DEMO_TAU_S
    n = max(2, max_points)
    t = tuple(end * i / (n - 1) for i in range(n))
    nan = (math.nan,) * n
    out = []
    for v in snapshot.vehicles:
        if not all(math.isfinite(p) for p in v.pos_enu_m):
            continue
        (px, py, pz), (cx, cy) = v.pos_enu_m, v.target_xy_m or (0.0, 0.0)
        decay = [math.exp((end - s) / DEMO_TAU_S) for s in t]
        speed = [math.hypot(px - cx, py - cy) / DEMO_TAU_S * d for d in decay]
        turn = [0.01 * math.sin(0.4 * s + v.sysid) for s in t]
        rover, quad = v.kind == Kind.ROVER, v.kind == Kind.QUAD
        out.append(SeriesData(
            v.sysid, v.kind, t,
            x_m=tuple(cx + (px - cx) * d for d in decay), y_m=tuple(cy + (py - cy) * d for d in decay),
            z_m=tuple(pz * min(1.0, s / 5.0) for s in t) if quad else (pz,) * n,
            roll_rad=tuple(0.04 * math.sin(0.3 * s) for s in t) if quad else nan,
            pitch_rad=tuple(0.03 * math.cos(0.2 * s) for s in t) if quad else nan,
            wheel_left_mps=tuple(a - b for a, b in zip(speed, turn)) if rover else nan,
            wheel_right_mps=tuple(a + b for a, b in zip(speed, turn)) if rover else nan,
            pwm_us=tuple(tuple(1450.0 + 40.0 * math.sin(0.3 * s + k * math.pi / 2) for s in t)
                         for k in range(4)) if quad else ()))
    return tuple(out)


class FakeService:
    """A service that serves ``current`` (settable) and :func:`demo_series` of it, and records
    every action in ``calls`` as ``(name, *args)`` (``("start", True)`` with the override); the
    actions also change the snapshot as a coordinator and the vehicles would, so the app's
    display follows. ``fail`` names actions that raise :class:`ServiceError`."""

    def __init__(self, snapshot: FleetSnapshot | None = None, *, fail: Sequence[str] = ()) -> None:
        self.current = snapshot if snapshot is not None else demo_snapshot()
        self.calls: list[tuple] = []
        self.fail = set(fail)
        self.snapshots = 0  #: times snapshot() was called
        self.series_calls = 0  #: times series() was called

    def snapshot(self) -> FleetSnapshot:
        """The current snapshot."""
        self.snapshots += 1
        return self.current

    def series(self, max_points: int = 200) -> tuple[SeriesData, ...]:
        """:func:`demo_series` of the current snapshot."""
        self.series_calls += 1
        return demo_series(self.current, max_points)

    def _act(self, name: str, *args: object) -> None:
        self.calls.append((name, *args))
        if name in self.fail:
            raise ServiceError(f"cannot {name} now")

    # changes: fields of the snapshot by name, each of its own type (replace() takes them so)
    def _mission(self, **changes: Any) -> None:  # Any: so
        self.current = replace(self.current, mission=replace(self.current.mission, **changes))

    def _vehicle(self, sysid: int, **changes: Any) -> None:  # Any: as for _mission()
        rows = tuple(replace(v, **changes) if v.sysid == sysid else v for v in self.current.vehicles)
        self.current = replace(self.current, vehicles=rows)

    def start(self, override: bool = False) -> None:
        """Record it; the mission runs, unless a condition fails and there is no override
        (now or before)."""
        self._act("start", *((True,) if override else ()))
        m = self.current.mission
        failing = [c.source for c in m.conditions if not c.holds]
        if failing and not (override or m.override_used):
            raise ServiceError(refused_start_message(failing))
        self._mission(state=MissionState.RUNNING, override_used=m.override_used or bool(failing))

    def pause(self) -> None:
        """Record it; the mission is paused."""
        self._act("pause")
        self._mission(state=MissionState.PAUSED)

    def resume(self) -> None:
        """Record it; the mission runs."""
        self._act("resume")
        self._mission(state=MissionState.RUNNING)

    def abort(self) -> None:
        """Record it; the mission is aborted."""
        self._act("abort")
        self._mission(state=MissionState.ABORTED)

    def arm(self, sysid: int) -> None:
        """Record it."""
        self._act("arm", sysid)

    def disarm(self, sysid: int) -> None:
        """Record it."""
        self._act("disarm", sysid)

    def land(self, sysid: int) -> None:
        """Record it."""
        self._act("land", sysid)

    def takeoff(self, sysid: int) -> None:
        """Record it."""
        self._act("takeoff", sysid)

    def rtl(self, sysid: int) -> None:
        """Record it."""
        self._act("rtl", sysid)

    def set_mode(self, sysid: int, label: str) -> None:
        """Record it; the vehicle is in that mode (ServiceError for an unknown label)."""
        self._act("set_mode", sysid, label)
        mode = Mode.from_label(label)
        if mode is None:
            raise ServiceError(f"no mode {label!r}")
        self._vehicle(sysid, mode=mode.label)

    def fetch_params(self, sysid: int) -> None:
        """Record it."""
        self._act("fetch_params", sysid)

    def set_param(self, sysid: int, name: str, value: float) -> None:
        """Record it; the vehicle echoes the new value."""
        self._act("set_param", sysid, name, value)
        row = self.current.vehicle(sysid)
        if row is not None:
            self._vehicle(sysid, params=tuple(sorted({**dict(row.params), name: float(value)}.items())))


class RecordedService:
    """Plays back recorded snapshots: ``frames`` are ``(t_s, snapshot)`` or ``(t_s, snapshot,
    series)`` with ``t_s`` the seconds since the recording began. ``clock`` (default
    ``time.monotonic``) is read for the playback position, at ``speed`` recorded seconds per
    clock second (:meth:`faster` and :meth:`slower` change it).

    ``start`` plays from the beginning, ``pause``/``resume`` stop and continue the playback,
    ``abort`` jumps to the end; vehicle actions do nothing to a recording and are recorded
    in ``calls`` like every action.
    """

    SPEEDS = (1 / 16, 64.0)  #: the slowest and fastest playback

    def __init__(self, frames: Sequence[tuple], *, speed: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not frames:
            raise ValueError("a recording needs at least one frame")
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError("speed must be a positive number")
        self.frames = sorted(((float(f[0]), f[1], tuple(f[2]) if len(f) > 2 else ()) for f in frames),
                             key=lambda f: f[0])
        self.speed, self.clock = float(speed), clock
        self.calls: list[tuple] = []
        self._base = clock()  #: clock time of position 0
        self._paused_at: float | None = None  #: the position, while paused

    @classmethod
    def from_json(cls, path: str | Path, **kwargs) -> RecordedService:
        """A recording from a JSON file: a list of ``{"t_s": ..., "snapshot": {...}}`` (and
        optionally ``"series": [...]``), as :meth:`FleetSnapshot.as_dict` and
        :func:`dataclasses.asdict` write them."""
        rows = json.loads(Path(path).read_text(encoding="utf-8"))
        return cls([(float(r["t_s"]), FleetSnapshot.from_dict(r["snapshot"]),
                     tuple(SeriesData.from_dict(s) for s in r.get("series", ()))) for r in rows], **kwargs)

    @property
    def duration_s(self) -> float:
        """Recorded seconds from the first frame to the last."""
        return self.frames[-1][0] - self.frames[0][0]

    def position_s(self) -> float:
        """Where the playback is, recorded seconds from the first frame."""
        if self._paused_at is not None:
            return self._paused_at
        return min(self.duration_s, self.speed * (self.clock() - self._base))

    def _frame(self) -> tuple[float, FleetSnapshot, tuple[SeriesData, ...]]:
        """The last frame at or before the playback position."""
        t = self.frames[0][0] + self.position_s()
        chosen = self.frames[0]
        for frame in self.frames:
            if frame[0] > t:
                break
            chosen = frame
        return chosen

    def snapshot(self) -> FleetSnapshot:
        """The frame's snapshot (its mission state reads "paused" while the playback is
        paused, so the app offers resume)."""
        chosen = self._frame()[1]
        if self._paused_at is not None and self._paused_at < self.duration_s:
            chosen = replace(chosen, mission=replace(chosen.mission, state=MissionState.PAUSED))
        return chosen

    def series(self, max_points: int = 200) -> tuple[SeriesData, ...]:
        """The frame's recorded series (none if the recording has none)."""
        return tuple(s.thinned(max_points) for s in self._frame()[2])

    def _set_speed(self, speed: float) -> None:
        """Play at ``speed`` (within :attr:`SPEEDS`) from where the playback is."""
        speed = min(max(speed, self.SPEEDS[0]), self.SPEEDS[1])
        if self._paused_at is None:
            self._base = self.clock() - self.position_s() / speed
        self.speed = speed

    def faster(self) -> None:
        """Play twice as fast (at most 64×)."""
        self._set_speed(self.speed * 2)

    def slower(self) -> None:
        """Play half as fast (at least 1/16×)."""
        self._set_speed(self.speed / 2)

    def start(self, override: bool = False) -> None:
        """Play from the beginning (``override`` means nothing to a recording)."""
        self.calls.append(("start", *((True,) if override else ())))
        self._base, self._paused_at = self.clock(), None

    def pause(self) -> None:
        """Stop the playback where it is."""
        self.calls.append(("pause",))
        if self._paused_at is None:
            self._paused_at = self.position_s()

    def resume(self) -> None:
        """Continue a paused playback."""
        self.calls.append(("resume",))
        if self._paused_at is not None:
            self._base = self.clock() - self._paused_at / self.speed
            self._paused_at = None

    def abort(self) -> None:
        """Jump to the end of the recording."""
        self.calls.append(("abort",))
        self._paused_at = self.duration_s

    def _ignore(self, name: str, *args: object) -> None:
        """A vehicle action: nothing to do in a recording but record it in ``calls``."""
        self.calls.append((name, *args))

    def arm(self, sysid: int) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("arm", sysid)

    def disarm(self, sysid: int) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("disarm", sysid)

    def land(self, sysid: int) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("land", sysid)

    def takeoff(self, sysid: int) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("takeoff", sysid)

    def rtl(self, sysid: int) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("rtl", sysid)

    def set_mode(self, sysid: int, label: str) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("set_mode", sysid, label)

    def fetch_params(self, sysid: int) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("fetch_params", sysid)

    def set_param(self, sysid: int, name: str, value: float) -> None:
        """Recorded in ``calls``, nothing else."""
        self._ignore("set_param", sysid, name, value)
