"""The app's one dependency: a small service that hands out snapshots and takes the
operator's actions.

:class:`FleetService` is the contract. The UI calls :meth:`~FleetService.snapshot` on a
timer (5–10 Hz) and the actions when a key is pressed; every call returns at once — a live
service queues the action for its own worker thread (which owns the link, the fleet model and
the coordinator) and the outcome shows up in a later snapshot (state, events). An action that
cannot be taken now may raise :class:`ServiceError`; the app shows its message.

Two services here need no vehicles: :class:`FakeService` (a fixed, editable snapshot and a
record of every call, for tests) and :class:`RecordedService` (snapshots recorded with their
times, played back on an injected clock, with pause and resume).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Protocol, runtime_checkable

from gcs.app.snapshot import (
    ROBOT_DIAMETER_M, ConditionRow, EventRow, FleetSnapshot, MissionSnapshot, VehicleRow,
)

#: the actions a service takes, by the name the app calls them with
ACTIONS = ("start", "pause", "resume", "abort", "arm", "disarm", "land")


class ServiceError(Exception):
    """An action the service cannot take now (its message is shown to the operator)."""


@runtime_checkable
class FleetService(Protocol):
    """What the app needs of the ground station: snapshots in, actions out, nothing blocking."""

    def snapshot(self) -> FleetSnapshot:
        """A consistent copy of the fleet, the link and the coordinator now (cheap: called
        from the UI thread several times a second)."""
        ...

    def start(self) -> None:
        """Start the mission (preparing the fleet first if it is not ready)."""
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


def demo_snapshot() -> FleetSnapshot:
    """A Chapter 6-like fleet mid-mission (three robots, one quadrotor), for tests and demos."""
    trails = {
        1: tuple((-1.5 + 0.1 * n, -1.0 + 0.06 * n) for n in range(10)),
        2: tuple((1.5 - 0.1 * n, -1.2 + 0.08 * n) for n in range(10)),
        3: tuple((0.2, 1.6 - 0.1 * n) for n in range(10)),
        4: tuple((1.2 - 0.08 * n, 1.2 - 0.08 * n) for n in range(10)),
    }
    vehicles = (
        VehicleRow(1, "rover", "Offboard", True, 87.0, 12.1, (-0.6, -0.46, 0.0), 0.5, 0.21, 0.0, 48.0,
                   consensus_state="RUNNING", consensus_k=12, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[1], diameter_m=ROBOT_DIAMETER_M),
        VehicleRow(2, "rover", "Offboard", True, 81.0, 11.9, (0.6, -0.48, 0.0), 2.6, 0.35, 1.2, 47.5,
                   consensus_state="RUNNING", consensus_k=12, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[2], diameter_m=ROBOT_DIAMETER_M),
        VehicleRow(3, "rover", "Offboard", True, 90.0, 12.2, (0.2, 0.7, 0.0), -1.57, 0.12, 0.0, 49.0,
                   consensus_state="RUNNING", consensus_k=12, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[3], diameter_m=ROBOT_DIAMETER_M),
        VehicleRow(4, "quad", "Offboard", True, 64.0, 11.4, (0.48, 0.48, 0.3), -2.36, 3.9, 4.0, 0.0,
                   lost=True, consensus_state="RUNNING", consensus_k=11, target_xy_m=(0.1, 0.0),
                   trail_xy_m=trails[4]),
    )
    conditions = (
        ConditionRow("Theorem 6.1 (6.12)", "dwell time above the bound", True, "τ_d = 5.00 s ≥ 1.84 s"),
        ConditionRow("Assumption 6.2", "every graph has a spanning tree", True, "4 of 4 graphs"),
        ConditionRow("Lemma 6.3 (6.20)", "sliding gain above the disturbance", False, "k_s = 0.20 < 0.25"),
    )
    mission = MissionSnapshot(
        name="ch6-ismc", protocol="heterogeneous-ismc", state="running", synchronous=True,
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


class FakeService:
    """A service that serves ``snapshot`` (settable) and records every action in ``calls``
    as ``(name, *args)``; the mission actions also move its state as a coordinator would,
    so the app's display follows. ``fail`` names actions that raise :class:`ServiceError`."""

    def __init__(self, snapshot: FleetSnapshot | None = None, *, fail: Sequence[str] = ()) -> None:
        self.current = snapshot if snapshot is not None else demo_snapshot()
        self.calls: list[tuple] = []
        self.fail = set(fail)
        self.snapshots = 0  #: times snapshot() was called

    def snapshot(self) -> FleetSnapshot:
        """The current snapshot."""
        self.snapshots += 1
        return self.current

    def _act(self, name: str, *args: int, state: str | None = None) -> None:
        self.calls.append((name, *args))
        if name in self.fail:
            raise ServiceError(f"cannot {name} now")
        if state is not None:
            self.current = replace(self.current, mission=replace(self.current.mission, state=state))

    def start(self) -> None:
        """Record it; the mission runs."""
        self._act("start", state="running")

    def pause(self) -> None:
        """Record it; the mission is paused."""
        self._act("pause", state="paused")

    def resume(self) -> None:
        """Record it; the mission runs."""
        self._act("resume", state="running")

    def abort(self) -> None:
        """Record it; the mission is aborted."""
        self._act("abort", state="aborted")

    def arm(self, sysid: int) -> None:
        """Record it."""
        self._act("arm", sysid)

    def disarm(self, sysid: int) -> None:
        """Record it."""
        self._act("disarm", sysid)

    def land(self, sysid: int) -> None:
        """Record it."""
        self._act("land", sysid)


class RecordedService:
    """Plays back recorded snapshots: ``frames`` are ``(t_s, snapshot)`` with ``t_s`` the
    seconds since the recording began, in order. ``clock`` (default ``time.monotonic``) is
    read for the playback position, at ``speed`` recorded seconds per clock second.

    ``start`` plays from the beginning, ``pause``/``resume`` stop and continue the playback,
    ``abort`` jumps to the end; vehicle actions do nothing to a recording and are recorded
    in ``calls`` like every action.
    """

    def __init__(self, frames: Sequence[tuple[float, FleetSnapshot]], *, speed: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not frames:
            raise ValueError("a recording needs at least one frame")
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError("speed must be a positive number")
        self.frames = sorted(frames, key=lambda f: f[0])
        self.speed, self.clock = float(speed), clock
        self.calls: list[tuple] = []
        self._base = clock()  #: clock time of position 0
        self._paused_at: float | None = None  #: the position, while paused

    @classmethod
    def from_json(cls, path: str | Path, **kwargs) -> RecordedService:
        """A recording from a JSON file: a list of ``{"t_s": ..., "snapshot": {...}}``, the
        snapshots as :meth:`FleetSnapshot.as_dict` writes them."""
        rows = json.loads(Path(path).read_text(encoding="utf-8"))
        return cls([(float(r["t_s"]), FleetSnapshot.from_dict(r["snapshot"])) for r in rows], **kwargs)

    @property
    def duration_s(self) -> float:
        """Recorded seconds from the first frame to the last."""
        return self.frames[-1][0] - self.frames[0][0]

    def position_s(self) -> float:
        """Where the playback is, recorded seconds from the first frame."""
        if self._paused_at is not None:
            return self._paused_at
        return min(self.duration_s, self.speed * (self.clock() - self._base))

    def snapshot(self) -> FleetSnapshot:
        """The last frame at or before the playback position (its mission state reads
        "paused" while the playback is paused, so the app offers resume)."""
        t = self.frames[0][0] + self.position_s()
        chosen = self.frames[0][1]
        for t_s, snap in self.frames:
            if t_s > t:
                break
            chosen = snap
        if self._paused_at is not None and self._paused_at < self.duration_s:
            chosen = replace(chosen, mission=replace(chosen.mission, state="paused"))
        return chosen

    def start(self) -> None:
        """Play from the beginning."""
        self.calls.append(("start",))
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

    def arm(self, sysid: int) -> None:
        """Nothing to do in a recording (recorded in ``calls``)."""
        self.calls.append(("arm", sysid))

    def disarm(self, sysid: int) -> None:
        """Nothing to do in a recording (recorded in ``calls``)."""
        self.calls.append(("disarm", sysid))

    def land(self, sysid: int) -> None:
        """Nothing to do in a recording (recorded in ``calls``)."""
        self.calls.append(("land", sysid))
