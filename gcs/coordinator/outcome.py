"""How a run turns out, and what it leaves.

While it runs: the spread of the vehicles present, and consensus declared once the
criterion (:func:`mission.maths.criteria.reached`) has held for the protocol's longest
period between exchanges. When it ends, however it ends: the protocol's agreement judged
on what was exchanged (:func:`mission.maths.agreement.protocol_agreement`) and why it
ended. What it leaves: the run (a :class:`~gcs.coordinator.common.CoordinatorRun`), its
summary and its record (docs/internals.md, "The ground station's coordinator")."""

from __future__ import annotations

import numpy as np

from gcs.coordinator.bringup import BringUp
from gcs.coordinator.clock import MissionClock
from gcs.coordinator.common import EPS_S, Agent, CoordinatorRun, RunLog
from gcs.coordinator.network import EventNetwork
from gcs.coordinator.presence import Presence
from gcs.coordinator.recorder import Recorder
from gcs.coordinator.reports import Reports
from gcs.coordinator.rounds import SampledRounds
from gcs.coordinator.view import FleetView
from mission import protocols
from mission.command_line import Record
from mission.files.missionfile import Mission
from mission.files.summary import RunSummary
from mission.maths.agreement import Agreement, agreement_line, protocol_agreement
from mission.maths.conditions import Condition
from mission.maths.criteria import max_pairwise_distance, reached, relative
from mission.vocabulary import MissionState


class Outcome:
    """The outcome of mission ``mission_id`` run by a coordinator, read from its parts: the
    ``log``, ``clock``, ``recorder``, ``protocol`` part, ``bringup``, ``presence`` and
    ``reports``, and the ``vehicles`` through ``view``."""

    def __init__(self, mission: Mission, mission_id: int, conditions: list[Condition],
                 vehicles: dict[int, Agent], view: FleetView, log: RunLog, clock: MissionClock, recorder: Recorder,
                 protocol: SampledRounds | EventNetwork, bringup: BringUp, presence: Presence,
                 reports: Reports) -> None:
        self.mission, self.mission_id, self.conditions = mission, mission_id, conditions
        self.vehicles, self.view, self.log, self.clock = vehicles, view, log, clock
        self.recorder, self.protocol, self.bringup = recorder, protocol, bringup
        self.presence, self.reports = presence, reports
        self.error: str | None = None  #: why the run failed (state ``failed``)
        self.override_used = False  #: it ran although its conditions fail
        self.reached_at: float | None = None  #: mission time consensus was declared
        self.consensus_since: float | None = None  #: mission time from which the criterion held then
        #: the protocol-agreement verdict (:mod:`mission.maths.agreement`), judged when the run ends
        self.agreement: Agreement | None = None
        self._holding_since: float | None = None

    # --- while it runs -------------------------------------------------------------------------

    @property
    def settle_s(self) -> float:
        """How long (mission s) the consensus criterion must hold before the mission is done:
        the protocol's longest time between exchanges."""
        return self.mission.protocol.longest_period_s

    def positions(self) -> np.ndarray:
        """(N, 2) latest horizontal positions in mission order (NaN where none is known)."""
        xy = np.full((len(self.vehicles), 2), np.nan)
        for v in self.vehicles.values():
            p = self.view.xy(v.sysid)
            if p is not None:
                xy[v.index] = p
        return xy

    def disagreement(self) -> float:
        """max ‖x_i − x_j‖ over the vehicles present (of x_i − d_i for a protocol that holds a
        shape), m (NaN with fewer than two)."""
        present = self.presence.present()
        xy = self.positions()[[v.index for v in present]]
        return max_pairwise_distance(relative(self.mission, xy, [v.sysid for v in present]))

    def hold_off(self) -> None:
        """The criterion must hold afresh from now (the mission paused)."""
        self._holding_since = None

    def detect(self, now: float, tau: float) -> bool:
        """Evaluate the criterion at mission time ``tau`` on the vehicles present; whether it
        has now held for :attr:`settle_s` (consensus declared, and logged)."""
        present = [v for v in self.presence.present() if self.view.xy(v.sysid) is not None]
        if not present:
            self._holding_since = None
            return False
        xy = np.array([self.view.xy(v.sysid) for v in present])
        ok = bool(reached(self.mission, [v.kind for v in present], xy, [v.sysid for v in present]))
        if not ok:
            self._holding_since = None
            return False
        if self._holding_since is None:
            self._holding_since = tau
        if tau - self._holding_since + EPS_S < self.settle_s:
            return False
        self.reached_at, self.consensus_since = tau, self._holding_since
        self.log.add(now, "info", f"consensus: the criterion has held since {self._holding_since:.2f} s "
                     f"(spread {self.disagreement():.3f} m)")
        return True

    # --- the end -------------------------------------------------------------------------------

    def judge(self, now: float, state: MissionState) -> None:
        """The run ends in ``state``: judge the protocol's agreement on the rounds sent and the
        broadcasts heard (a plug-in's verdict that raises is no verdict: logged, the run still ends)."""
        events = sorted(self.protocol.protocol_events, key=lambda e: e["t_s"])
        try:
            self.agreement = protocol_agreement(self.mission, self.protocol.samples, events)
        except Exception as error:
            line = protocols.fault(error)
            if line is None:
                raise
            self.agreement = Agreement(False, None, 0)
            self.log.add(now, "error", line)
        if state == MissionState.DONE and not self.agreement.holds:
            self.log.add(now, "warning", f"the vehicles met, but {agreement_line(self.agreement.as_dict())}")

    @property
    def reached(self) -> bool:
        """Consensus: the physical criterion was declared and the protocol agrees."""
        return self.reached_at is not None and self.agreement is not None and self.agreement.holds

    def reason(self, interrupted: bool = False) -> str:
        """Why the run ended, in one word a script can test: ``consensus``, ``disagreement``
        (the vehicles met, the protocol did not agree), ``interrupted``, ``expired``,
        ``failed``, ``aborted``, or ``not started``."""
        if self.reached:
            return "consensus"
        if self.reached_at is not None:
            return "disagreement"
        if interrupted:
            return "interrupted"
        return {MissionState.EXPIRED: "expired", MissionState.FAILED: "failed",
                MissionState.ABORTED: "aborted"}.get(self.log.state, "not started")

    # --- what it leaves ------------------------------------------------------------------------

    def run(self) -> CoordinatorRun:
        """The run so far as a :class:`CoordinatorRun` (times and positions recorded from the start)."""
        times, arrays = self.recorder.arrays()
        extra: Record = {}
        checks = None
        events = list(self.protocol.protocol_events)
        if isinstance(self.protocol, EventNetwork):
            checks, extra = self.protocol.run_extra()
            events += self.protocol.check_events()
        events.sort(key=lambda e: e["t_s"])
        return CoordinatorRun(
            self.mission, times, arrays["xy"], list(self.protocol.samples), events, dict(self.protocol.broadcasts),
            checks, extra, altitudes=arrays["z"], velocities=arrays["vel"], headings=arrays["heading"],
            attitudes=arrays["att"], attitude_refs=arrays["ref"],
            wheel_speeds=arrays["wheels"], duties=arrays["duty"],
            limits=self.recorder.limits(arrays, self.bringup.takeoff_s),
        )

    def summary(self, interrupted: bool = False) -> RunSummary:
        """The fields of ``concord mission simulate --json`` for this run (with ``model`` =
        ``"mavlink"``), plus ``state``, ``reason`` (:meth:`reason`), ``t_end`` (the mission
        time it ended at; None if it never started), ``mission_id``,
        ``override``, ``lost`` (the vehicles lost at the end), ``outages`` (every loss,
        ``presence.outages``) and ``outside`` (what acted from outside, ``reports.outside_counts``).
        Before anything was recorded (the recorder's ``recorded``: it never started) the mission's
        name, protocol, model and duration stand beside those, with ``reached`` false and
        ``final`` each vehicle's last known position (None if never heard): every run's
        summary has the same fields, whatever its end."""
        if self.recorder.recorded:
            out = self.run().summary()
            out["physical_rendezvous"] = self.reached_at is not None
            out["reached"] = out["physical_rendezvous"] and out["protocol_agreement"]
            if out["physical_rendezvous"] and out["time_to_consensus_s"] is None:  # a lost vehicle's last position
                out["time_to_consensus_s"] = self.consensus_since
        else:
            m = self.mission
            final = {}
            for v in self.vehicles.values():
                xy = self.view.xy(v.sysid)
                final[str(v.sysid)] = [float(c) for c in xy] if xy is not None else None
            out = {"name": m.name, "protocol": m.protocol.name, "model": "mavlink", "duration_s": m.duration_s,
                   "reached": False, "protocol_agreement": False, "physical_rendezvous": False,
                   "time_to_consensus_s": None, "final": final}
        out["conditions"] = [c.as_dict() for c in self.conditions]
        out.update({
            "state": self.log.state,
            "reason": self.reason(interrupted),
            "t_end": self.clock.t_end,
            "mission_id": self.mission_id,
            "override": self.override_used,
            "lost": sorted(self.presence.lost),
            "outages": [dict(o) for o in self.presence.outages],
            "outside": dict(self.reports.outside_counts),
        })
        if self.error:
            out["error"] = self.error
        return out

    def record(self) -> Record:
        """Everything about the run, JSON-ready: the mission, the conditions, the override,
        the state changes, the times and positions, the samples, the protocol's events,
        broadcasts and the log; before anything was recorded (the recorder's ``recorded``),
        the mission's name, the states, the error and the log."""
        log = self.log
        if not self.recorder.recorded:
            return {"mission": self.mission.name, "state": log.state, "states": list(log.states),
                    "error": self.error, "events": [e.as_dict() for e in log.events]}
        run = self.run()
        return {
            "mission": self.mission.name,
            "source": self.mission.source,
            "protocol": self.mission.protocol.name,
            "mission_id": self.mission_id,
            "state": log.state,
            "states": list(log.states),
            "error": self.error,
            "override": self.override_used,
            "conditions": [c.as_dict() for c in self.conditions],
            "times": run.times.tolist(),
            # None where not finite (JSON null): numpy's stubs take no None for the third argument
            "positions": np.where(np.isfinite(run.positions), run.positions, None).tolist(),  # type: ignore[call-overload]
            "samples": run.samples,
            "protocol_events": run.events,
            "broadcasts": {str(i): n for i, n in run.broadcasts.items()},
            "outages": [dict(o) for o in self.presence.outages],
            "events": [e.as_dict() for e in log.events],
        }
