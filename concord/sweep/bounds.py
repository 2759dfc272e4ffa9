"""The theorem's bound along a sweep's axis, where the thesis states it in closed form.

- ``event.sigma`` and ``event.h_s`` of the event-triggered protocol: the σ, or the h,
  at which (4.11) 2h + 3σ/2 < 1/λ_N turns, the other as the mission has it;
- ``sampling.beta`` of the first-order sampled protocol: Lemma 3.1's bound
  β_k < 1 / (m_k h Σ_j a_ij), the least over m_k ∈ Γ and the graphs.

Both come from the conditions' own checkers (:mod:`mission.conditions`). Elsewhere
there is no closed form to draw, and a figure outlines the grid points where the
checker's verdict holds instead.
"""

from __future__ import annotations

import copy
from typing import Any

from mission.missionfile import Mission, MissionError, mission_from_data
from mission.sweepfile import Sweep, set_path
from mission.vocabulary import Protocol


def bound_along(mission: Mission, path: str) -> float | None:
    """The value of ``path`` at which ``mission``'s closed-form condition turns, or ``None``."""
    from mission.conditions import first_order_gains, rendezvous_turning_points
    from mission.sampling import GainPolicy

    if mission.protocol == Protocol.EVENT_TRIGGERED and path in ("event.sigma", "event.h_s"):
        turns = rendezvous_turning_points(mission)
        if turns is None:
            return None
        return turns[0] if path == "event.sigma" else turns[1]
    if mission.protocol == Protocol.SAMPLED_FIRST_ORDER and path == "sampling.beta":
        s = mission.sampling
        policy = GainPolicy(s.h_s, s.multiples, s.beta, s.alpha)
        return first_order_gains(policy, mission.schedule()).numbers["beta_bound"]
    return None


def has_closed_form(sweep: Sweep, path: str) -> bool:
    """Whether :func:`bound_along` knows a bound for ``path`` in this sweep's mission."""
    return bound_along(sweep.base, path) is not None


def bound_at(sweep: Sweep, values: dict[str, Any], path: str) -> float | None:
    """:func:`bound_along` ``path`` for the sweep's mission with ``values`` (dotted path →
    value) set; ``None`` where there is no closed form or the values make it invalid."""
    data = copy.deepcopy(sweep.mission_data)
    for name, value in values.items():
        if name != path:
            set_path(data, name, value)
    try:
        mission = mission_from_data(data, sweep.mission_source)
    except MissionError:
        return None
    return bound_along(mission, path)
