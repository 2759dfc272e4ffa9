"""Which of the mission's vehicles take part now: a vehicle is lost when the link flags it
(``link.stats[sysid].lost``) or its state has not been updated for ``lost_after_s``
(simulated seconds, and of the wall floor's too when there is one:
:func:`mission.clock.lost`), and back when neither holds; every loss is kept, in mission
time, with the wall seconds it lasted."""

from __future__ import annotations

from collections.abc import Callable

from gcs.coordinator.clock import MissionClock
from gcs.coordinator.common import Agent, Link, Log
from gcs.coordinator.view import FleetView
from mission.clock import lost
from mission.command_line import Record


class Presence:
    """The presence of ``vehicles`` (in mission order), by the link's flags and the states
    read from ``view``, losses timed by the mission ``clock``; ``wall`` reads wall seconds
    for the outages' durations (None: ``now``), ``wall_floor`` the wall clock a loss must also
    pass (None: simulated time alone)."""

    def __init__(self, link: Link, view: FleetView, vehicles: dict[int, Agent], lost_after_s: float,
                 clock: MissionClock, wall: Callable[[], float] | None,
                 wall_floor: Callable[[], float] | None, log: Log) -> None:
        self.link, self.view, self.vehicles, self.lost_after_s = link, view, vehicles, lost_after_s
        self.clock, self.wall, self.wall_floor, self.log = clock, wall, wall_floor, log
        #: every loss of a vehicle, in order: ``sysid``, ``lost_s`` and ``recovered_s``
        #: (mission time; None before the start, or while it is still lost) and ``wall_s``
        #: (wall seconds it was away; None while it is)
        self.outages: list[Record] = []
        self._lost_wall: dict[int, float] = {}
        #: each vehicle's last ``last_update`` seen, and the wall time it was first seen
        self._updated: dict[int, tuple[float, float | None]] = {}

    def present(self) -> list[Agent]:
        """The vehicles taking part now (not lost), in mission order."""
        return [v for v in self.vehicles.values() if not v.lost]

    @property
    def lost(self) -> set[int]:
        """System ids of the mission's vehicles that are lost now."""
        return {i for i, v in self.vehicles.items() if v.lost}

    def update(self, now: float) -> tuple[bool, list[Agent]]:
        """Flag the vehicles lost or back at ``now`` (logged, and kept in :attr:`outages`):
        whether any changed, and those that came back (to rejoin), in mission order."""
        stats = getattr(self.link, "stats", None) or {}
        wall = self.wall_floor() if self.wall_floor is not None else None
        changed, back = False, []
        for v in self.vehicles.values():
            vs = self.view.state(v.sysid)
            flagged = bool(getattr(stats.get(v.sysid), "lost", False)) if hasattr(stats, "get") else False
            last = getattr(vs, "last_update", None) if vs is not None else None
            stale = last is None or self._stale(v.sysid, float(last), now, wall)
            lost = flagged or stale
            if lost and not v.lost:
                v.lost, changed = True, True
                self.log(now, "warning", f"vehicle {v.sysid} lost: removed from the graph", v.sysid)
                self.outages.append({"sysid": v.sysid, "lost_s": self.clock.time(now), "recovered_s": None,
                                     "wall_s": None})
                self._lost_wall[v.sysid] = self._wall_now(now)
            elif not lost and v.lost:
                v.lost, changed = False, True
                outage = next(o for o in reversed(self.outages) if o["sysid"] == v.sysid)
                outage["recovered_s"] = self.clock.time(now)
                outage["wall_s"] = round(self._wall_now(now) - self._lost_wall.pop(v.sysid), 3)
                self.log(now, "info", f"vehicle {v.sysid} is back: it rejoins", v.sysid)
                back.append(v)
        return changed, back

    def _stale(self, sysid: int, last: float, now: float, wall: float | None) -> bool:
        """Whether an update at ``last`` is older than ``lost_after_s`` at ``now`` (wall time
        ``wall``, the floor's; None: no floor)."""
        seen = self._updated.get(sysid)
        if seen is None or seen[0] != last:
            seen = self._updated[sysid] = (last, wall)
        return lost(self.lost_after_s, last, seen[1], now, wall)

    def _wall_now(self, now: float) -> float:
        """Wall seconds at ``now``: the wall clock given, or ``now`` itself."""
        return self.wall() if self.wall is not None else now
