"""What a session says as it runs: each event of the station's log as a progress line,
the periodic status line while the mission prepares or runs, and the verdict at the end.
:mod:`gcs.replay` reads them back from ``events.log``."""

from __future__ import annotations

import math
from collections import Counter
from typing import TYPE_CHECKING

from mission.maths.agreement import agreement_line
from mission.vocabulary import Kind, MissionState

if TYPE_CHECKING:
    from gcs.app.snapshot import EventRow
    from gcs.coordinator import Coordinator
    from gcs.fleet_model import FleetModel

LISTED_VEHICLES = 20  #: a status line names each vehicle up to this many, and counts them beyond


def progress_line(row: EventRow) -> str:
    """An event of the station's log as a progress line: its mission time (once the
    mission has started), its level unless info, its text."""
    when = f"{row.mission_s:8.2f} " if row.mission_s is not None else ""
    level = f"{row.level}: " if row.level != "info" else ""
    return f"{when}{level}{row.text}"


def status_line(coordinator: Coordinator, model: FleetModel, now: float) -> str | None:
    """The periodic progress line for the coordinator's state at wall time ``now``, or None
    when there is nothing to say (idle, or a final state)."""
    c = coordinator
    state = c.state
    if state == MissionState.PREPARING:
        parts = []
        for sysid, v in c.vehicles.items():
            vs = model.vehicles.get(sysid)
            if vs is None:
                parts.append(f"{sysid}: not heard")
            elif not vs.armed:
                parts.append(f"{sysid}: disarmed")
            elif v.kind == Kind.QUAD:
                z = float(vs.pos_enu_m[2])
                parts.append(f"{sysid}: {z:.2f} m" if math.isfinite(z) else f"{sysid}: armed")
            else:
                parts.append(f"{sysid}: armed")
        if len(parts) > LISTED_VEHICLES:  # a count of each, not a line of hundreds
            states = Counter("armed" if p.endswith(" m") else p.split(": ")[1] for p in parts)
            return f"preparing {len(parts)} vehicles: " + ", ".join(f"{n} {what}" for what, n in states.items())
        return "preparing: " + ", ".join(parts)
    if state == MissionState.STARTING:
        return "starting: loading the mission on every vehicle"
    if state not in (MissionState.RUNNING, MissionState.PAUSED):
        return None
    tau = c.clock.time(now) or 0.0
    spread = c.outcome.disagreement()
    spread_text = f"{spread:.3f} m" if math.isfinite(spread) else "-"
    head = f"t = {tau:7.2f} s  {state}"
    if c.synchronous:
        detail = "no sample yet" if c.k is None else f"k = {c.k}, t_k = {c.t_k:.2f} s, G{c.graphs.index}"
        due = c.time_to_next_sample(now)
        if due is not None:
            detail += f", next in {due:.2f} s"
    else:
        sent = sum(c.broadcasts.values())
        periodic = sum(c.protocol.periodic_broadcasts().values())
        detail = f"broadcasts {sent} (periodic sampling: {periodic})"
    lost = sorted(c.presence.lost)
    tail = f"  lost: {', '.join(map(str, lost))}" if lost else ""
    return f"{head}  {detail}  spread {spread_text}{tail}"


def verdict_line(coordinator: Coordinator, interrupted: bool = False) -> str:
    """The last progress line before the run folder's path: whether consensus was reached."""
    c, outcome = coordinator, coordinator.outcome
    spread = outcome.disagreement()
    spread_text = f"; spread {spread:.3f} m" if math.isfinite(spread) else ""
    if outcome.reached_at is not None:
        met = (f"at t = {outcome.reached_at:.2f} s (the criterion held from {outcome.consensus_since:.2f} s)"
               f"{spread_text}")
        if outcome.reached and c.presence.outages:
            lost = sorted({o["sysid"] for o in c.presence.outages})
            return (f"consensus reached {met}, but after losing vehicle{'s' if len(lost) > 1 else ''} "
                    f"{', '.join(map(str, lost))} on the way: not a clean run")
        if outcome.reached:
            return f"consensus reached {met}"
        # the coordinator judged the agreement when it declared the meeting and ended the run
        assert outcome.agreement is not None
        return f"consensus not reached: the vehicles met {met}, but {agreement_line(outcome.agreement.as_dict())}"
    if interrupted:
        return f"consensus not reached: interrupted ({c.state}){spread_text}"
    if c.state == MissionState.FAILED:
        return f"consensus not reached: failed: {outcome.error}"
    if c.state == MissionState.EXPIRED:
        return f"consensus not reached within the mission's {c.mission.duration_s:g} s{spread_text}"
    return f"consensus not reached ({c.state}){spread_text}"
