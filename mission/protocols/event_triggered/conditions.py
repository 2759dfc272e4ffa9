"""The convergence conditions of Chapter 4's event-triggered rendezvous: Theorem 4.1's
bound (4.11) on h and σ, and its bound on the delays."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

from mission.maths.conditions import Condition, possible_graphs
from mission.maths.schedules import TopologySchedule
from mission.protocols.event_triggered.trigger import delay_condition, rendezvous_limits, rendezvous_margin

if TYPE_CHECKING:
    from mission.files.missionfile import Mission
    from mission.protocols.event_triggered import EventTriggered


def rendezvous_bound(schedule: TopologySchedule, h_s: float, sigma: float) -> Condition:
    """(4.11): 2h + 3σ/2 < 1/λ_N."""
    graphs = [g for _, g in possible_graphs(schedule)]
    if not all(g.is_undirected() for g in graphs):
        return Condition("Theorem 4.1 (4.11)", "2h + 3σ/2 < 1/λN", False, "λN needs an undirected graph")
    lam = max(g.lambda_max() for g in graphs)
    left, right = rendezvous_margin(h_s, sigma, lam)
    return Condition(
        "Theorem 4.1 (4.11)",
        "2h + 3σ/2 < 1/λN",
        left < right,
        f"2·{h_s:g} + 1.5·{sigma:g} = {left:.4g} {'<' if left < right else '≥'} 1/{lam:.4g} = {right:.4g}",
        {"left": left, "right": right, "lambda_max": lam},
    )


def rendezvous_turning_points(mission: Mission) -> tuple[float, float] | None:
    """Where (4.11) turns for an event-triggered ``mission``: the σ at its h, and the h at
    its σ (:func:`~mission.protocols.event_triggered.trigger.rendezvous_limits` on
    :func:`rendezvous_bound`'s λ_N); None when the graph is not undirected, so that (4.11)
    says nothing."""
    e = cast("EventTriggered", mission.protocol)  # an event-triggered mission's
    condition = rendezvous_bound(mission.schedule(), e.h_s, e.sigma)
    if "lambda_max" not in condition.numbers:
        return None
    return rendezvous_limits(e.h_s, e.sigma, condition.numbers["lambda_max"])


def delay_bound(starts_s: dict[int, float], max_delay_s: float, h_s: float) -> Condition:
    """Theorem 4.1: t_k^i + τ_k^i < (k + 1) h for all i, k, i.e. t_0^i + τ_max < h (so τ < h)."""
    latest = max(starts_s, key=starts_s.__getitem__)
    holds = all(delay_condition(s, max_delay_s, h_s) for s in starts_s.values())
    return Condition(
        "Theorem 4.1",
        "delays bounded: t_0^i + τ < h for every agent",
        holds,
        f"latest start t_0^{latest} = {starts_s[latest]:g} s, τ ≤ {max_delay_s:g} s: "
        f"{starts_s[latest] + max_delay_s:.4g} {'<' if holds else '≥'} h = {h_s:g} s",
        {"latest_start_s": starts_s[latest], "max_delay_s": max_delay_s, "h_s": h_s},
    )
