"""A run's summary: the fields of ``summary.json`` and of ``concord mission simulate
--json``, as one typed record every producer fills and every reader reads.

Every model fills the verdicts and the positions (``name`` … ``broadcasts``); a fleet
model adds the limits it saw; the ground station adds how the run went and what it
refused; a protocol adds its own counts. A plug-in protocol may add keys of its own
(:meth:`mission.protocols.base.Protocol.report` reads them back): they stand beside these
in the file, and the type names only the keys Concord knows — :func:`with_protocol_keys`
is where the others come in.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypedDict, cast


class RefusalTotals(TypedDict):
    """What a run refused, as its summary's ``world`` and ``vehicles`` entries say it."""

    datagrams: int  #: in all
    by_reason: dict[str, int]
    by_source: dict[str, int]  #: by "HOST:PORT"


class RunSummary(TypedDict, total=False):
    """One run's summary (see the module docstring); times in seconds, lengths in metres."""

    # every model: the mission and the two verdicts (mission.maths.ideal, .agreement)
    name: str
    protocol: str
    model: str  #: "ideal", "fleet", "vehicles", "mavlink"
    duration_s: float
    reached: bool
    protocol_agreement: bool
    protocol_contraction: float | None
    protocol_exchanges: int
    physical_rendezvous: bool
    time_to_consensus_s: float | None
    tolerance_m: float
    initial_average: list[float]
    final_average: list[float]
    final: dict[str, list[float] | None]  #: agent id → its last (x, y); None if never heard
    max_pairwise_distance_m: float
    broadcasts: dict[str, int]
    samples: int
    event_checks: dict[str, int]
    # the protocols' own: an asynchronous protocol's network, the heterogeneous one's dwell
    periodic_broadcasts: dict[str, int]
    axis_triggers: dict[str, dict[str, int]]
    lost_deliveries: int
    broadcast_ratio: float
    dwell_bound_max_s: float
    dwell_bound_held: bool
    # a fleet model's limits (sitl.batched, the coordinator's recorder)
    takeoff_s: float | None
    max_wheel_speed_mps: float
    min_robot_separation_m: float
    pwm_duty_range: list[float]
    max_tilt_deg: float
    final_altitude_m: dict[str, float]
    # the ground station's coordinator
    conditions: list[dict[str, object]]
    state: str
    reason: str
    t_end: float | None
    mission_id: int
    override: bool
    lost: list[int]
    outages: list[dict[str, object]]
    outside: dict[str, int]
    error: str
    reached_at_s: float | None
    # the session: how it ran, and what it refused
    interrupted: bool
    speedup: float | str  #: a number, or "max"
    lockstep: bool
    real_time_factor: float | None
    link: dict[str, int]
    refused: dict[str, object]  #: the ground station's link: ``datagrams``, ``by_source``
    world: RefusalTotals  #: the world, its link to the station, the vehicles' links to it
    vehicles: RefusalTotals  #: the vehicles' GCS and API links


def with_protocol_keys(summary: RunSummary, own: Mapping[str, object]) -> RunSummary:
    """``summary`` with a protocol's ``own`` keys beside its fields (a plug-in's included,
    which the type does not name: the one place they come in)."""
    summary.update(cast(RunSummary, own))
    return summary


__all__ = ["RefusalTotals", "RunSummary", "with_protocol_keys"]
