"""The convergence conditions of Chapters 5 and 6's dwell-time averaging: Theorem 5.1's
dwell time (5.32) and Section 6.3.2's robots reaching their targets, both at k = 0."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import numpy as np

from mission.maths.conditions import Condition, possible_graphs
from mission.maths.linear_agents import Qbot, axis_models, quad_axis
from mission.maths.schedules import TopologySchedule
from mission.protocols.heterogeneous.dwell import agent_dwell_bounds, dwell_time_bound, neighbour_averages
from mission.vocabulary import Kind

if TYPE_CHECKING:
    from mission.files.missionfile import Mission
    from mission.protocols.heterogeneous import _Averaging


def initial_dwell_bound(mission: Mission, schedule: TopologySchedule) -> Condition:
    """Theorem 5.1 at k = 0: the dwell time is at least T_0 of (5.32) for every graph.

    The fleet starts at rest, so ‖X_i − X̄_i‖ = ‖x̃_i − x̄_i‖ per axis. T_k depends on the
    state at t_k; ``mission simulate`` reports it at every k.
    """
    protocol = cast("_Averaging", mission.protocol)  # a dwell-time averaging mission's
    positions = np.array([[a.x, a.y] for a in mission.agents])
    models = [axis_models(a.kind) for a in mission.agents]
    rotation = (
        Qbot().max_rotation_time_s(protocol.rotate_speed())
        if any(a.kind == Kind.ROVER for a in mission.agents)
        else 0.0
    )
    worst, worst_graph, agents = 0.0, None, np.zeros(len(models))
    for i, g in possible_graphs(schedule):
        bounds = agent_dwell_bounds(g, models, positions, None)
        bound = dwell_time_bound(bounds, rotation)
        if worst_graph is None or bound > worst:
            worst, worst_graph, agents = bound, i, bounds
    period = protocol.period_s
    kinds = [a.kind for a in mission.agents]
    per_kind = {k: float(max(b for b, kind in zip(agents, kinds) if kind == k)) for k in set(kinds)}
    parts = []
    if Kind.ROVER in per_kind:
        parts.append(f"robots' T_(i)0 ≤ {per_kind[Kind.ROVER]:.3g} s")
    if Kind.QUAD in per_kind:
        slowest = -max(np.linalg.eigvals(quad_axis(ax).closed_loop).real.max() for ax in ("x", "y"))
        parts.append(f"quadrotors' ≤ {per_kind[Kind.QUAD]:.3g} s on the cascade they fly, linearised "
                     f"(slowest pole −{slowest:.3g} rad/s)")
    return Condition(
        "Theorem 5.1 (5.32)",
        "dwell time ≥ T_k (at k = 0, fleet at rest)",
        period >= worst,
        f"dwell {period:g} s {'≥' if period >= worst else '<'} T_0 = {worst:.3g} s (G{worst_graph}: "
        + ", ".join(parts) + f", plus {rotation:.3g} s to turn 90°)",
        {"dwell_s": period, "bound_s": worst, "graph": worst_graph, "rotation_s": rotation,
         "agent_bounds_s": {k: v for k, v in per_kind.items()}},
    )


def robots_reach_targets(mission: Mission, schedule: TopologySchedule) -> Condition:
    """Section 6.3.2 at k = 0: t_{k+1} − t_k > Tr_i + ‖x̄_i − x̃_i‖ / v̄ for every robot."""
    protocol = cast("_Averaging", mission.protocol)  # a dwell-time averaging mission's
    positions = np.array([[a.x, a.y] for a in mission.agents])
    robots = [n for n, a in enumerate(mission.agents) if a.kind == Kind.ROVER]
    speed = protocol.rotate_speed()
    rotation = Qbot().max_rotation_time_s(speed)
    need = 0.0
    for _, g in possible_graphs(schedule):
        distance = np.linalg.norm(neighbour_averages(g, positions) - positions, axis=1)
        if robots:
            need = max(need, rotation + float(distance[robots].max()) / speed)
    period = protocol.period_s
    return Condition(
        "Section 6.3.2",
        "robots reach their targets within the dwell (k = 0)",
        period > need,
        f"dwell {period:g} s {'>' if period > need else '≤'} {need:.3g} s "
        f"(turn {rotation:.3g} s + run at v̄ = {speed:g} m/s)",
        {"dwell_s": period, "needed_s": need},
    )
