"""The thesis's convergence conditions as checkers that show their numbers.

Each checker returns a :class:`Condition`: where it comes from, what it asks, the
numbers behind the verdict, and the verdict. :func:`check_mission` runs every
condition the mission's protocol rests on.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.dwell import agent_dwell_bounds, dwell_time_bound, neighbour_averages
from mission.event_triggered import delay_condition, rendezvous_limits, rendezvous_margin
from mission.graphs import Graph
from mission.linear_agents import Qbot, axis_models, quad_axis
from mission.missionfile import Mission
from mission.sampling import (
    GainPolicy,
    alpha_bounds,
    gamma_interval,
    running_fraction,
    second_order_h,
    second_order_matrix,
    second_order_row_margins,
)
from mission.schedules import TopologySchedule
from mission.vocabulary import Kind, Protocol

TOL = 1e-12


@dataclass(frozen=True)
class Condition:
    """One condition, its verdict and the numbers behind it."""

    source: str  #: where in the thesis, e.g. "Theorem 4.1 (4.11)"
    statement: str  #: what it asks, in words
    holds: bool
    detail: str  #: the numbers, for a person
    numbers: dict[str, Any] = field(default_factory=dict)

    def line(self) -> str:
        """One line: mark, source, statement and numbers."""
        return f"{'✓' if self.holds else '✗'} {self.source}: {self.statement} — {self.detail}"

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready form."""
        return {
            "source": self.source,
            "statement": self.statement,
            "holds": self.holds,
            "detail": self.detail,
            "numbers": self.numbers,
        }


def _graph_list(schedule: TopologySchedule) -> list[tuple[int, Graph]]:
    return [(i, schedule.graphs[i]) for i in schedule.possible_indices()]


def spanning_tree_always(schedule: TopologySchedule, source: str) -> Condition:
    """Every graph the schedule can put in force has a directed spanning tree."""
    roots = {i: g.spanning_tree_root() for i, g in _graph_list(schedule)}
    missing = [i for i, r in roots.items() if r is None]
    detail = ", ".join(f"G{i}: {'none' if r is None else f'root {r}'}" for i, r in roots.items())
    return Condition(
        source,
        "a directed spanning tree at every sampling instant",
        not missing,
        detail,
        {"roots": {str(i): r for i, r in roots.items()}, "without_tree": missing},
    )


def held_for_two_samples(schedule: TopologySchedule) -> Condition:
    """Theorem 3.2: a graph switched in at t_{k+1} stays for t_{k+2} and t_{k+3}."""
    switches = schedule.can_switch()
    holds = not switches or schedule.switch_every >= 3
    detail = (
        f"each graph held {schedule.switch_every} samples (needs ≥ 3)"
        if switches
        else "the graph never switches"
    )
    return Condition(
        "Theorem 3.2",
        "a switched graph is held for the next two samples",
        holds,
        detail,
        {"switch_every": schedule.switch_every, "switches": switches},
    )


def first_order_gains(policy: GainPolicy, schedule: TopologySchedule) -> Condition:
    """Lemma 3.1: 0 < β_k < 1 / (λ_i m_k h Σ_j a_ij) for every m_k ∈ Γ and graph.

    λ_i(t_k) ∈ (0, 1] is the share of the way a robot gets (Theorem 3.1's proof: less when
    it turns longer); the bound is least at λ_i = 1, so checking there covers the robots'
    every turning time, unlike Lemma 3.5 (:func:`second_order_gains_turning`)."""
    cases = [
        (m, i, policy.first_order(g.laplacian(), m))
        for m in policy.multiples
        for i, g in _graph_list(schedule)
    ]
    worst = min(cases, key=lambda c: c[2].beta_bound - c[2].beta)
    gains = worst[2]
    holds = all(0 < c[2].beta < c[2].beta_bound for c in cases)
    mode = "auto" if policy.beta is None else "given"
    return Condition(
        "Lemma 3.1",
        "β_k keeps Ψ_k stochastic with a positive diagonal",
        holds,
        f"β ({mode}) = {gains.beta:.4g} {'<' if 0 < gains.beta < gains.beta_bound else '≥'} bound "
        f"{gains.beta_bound:.4g} at m_k = {worst[0]}, G{worst[1]} (λ_i = 1, the least bound: "
        f"it holds however long a robot turns, λ_i ∈ (0, 1])",
        {"beta": gains.beta, "beta_bound": gains.beta_bound, "m": worst[0], "graph": worst[1]},
    )


def second_order_gains(policy: GainPolicy, schedule: TopologySchedule) -> Condition:
    """Lemma 3.5 with (3.16)–(3.17): Ψ_k1, Ψ_k2 ≥ 0 with positive diagonals and H_k stochastic.

    Evaluated numerically from (3.11)–(3.13) for every m_{k−2}, m_{k−1}, m_k ∈ Γ and
    every pair of graphs G(t_{k−1}), G(t_k), with the gains the policy would pick (ρ = 1).
    """
    h = policy.h_s
    graphs = _graph_list(schedule)
    worst_diag, worst_entry, worst_row, worst_case = np.inf, np.inf, 0.0, None
    singular: tuple[float, int] | None = None  #: (α, m_k−1) with α m_k−1 h = 2
    for m2, m1, m in itertools.product(policy.multiples, repeat=3):
        for (ip, gp), (ik, gk) in itertools.product(graphs, repeat=2):
            lp, lk = gp.laplacian(), gk.laplacian()
            prev = policy.second_order(lp, m2, m1)
            now = policy.second_order(lk, m1, m)
            if abs(prev.alpha * m1 * h - 2.0) < 1e-9:
                worst_diag, worst_case, singular = -np.inf, (m2, m1, m, ip, ik), (prev.alpha, m1)
                continue
            psi1, psi2, h_k = second_order_h(
                second_order_matrix(lp, prev.alpha, prev.beta, m1 * h),
                second_order_matrix(lk, now.alpha, now.beta, m * h),
            )
            diag = min(np.diag(psi1).min(), np.diag(psi2).min())
            if diag < worst_diag:
                worst_diag, worst_case = diag, (m2, m1, m, ip, ik)
            worst_entry = min(worst_entry, psi1.min(), psi2.min())
            worst_row = max(worst_row, np.abs(h_k.sum(axis=1) - 1.0).max())
    holds = worst_diag > 0 and worst_entry >= -1e-12 and worst_row < 1e-9
    low, high = gamma_interval(policy.multiples)
    mode = "auto" if policy.alpha is None else "given"
    m_lo, m_hi = min(policy.multiples), max(policy.multiples)
    a_lo, a_hi = alpha_bounds(m_lo, m_hi, h)
    excluded = (f"α m_k−1 h = {singular[0]:g} · {singular[1]} · {h:g} = 2, which Lemma 3.4 excludes; "
                if singular is not None else "")
    detail = excluded + (
        f"min diagonal of Ψ_k1, Ψ_k2 = {worst_diag:.4g} at (m_k−2, m_k−1, m_k, G_k−1, G_k) = "
        f"{worst_case}, min entry {worst_entry:.3g}, |row sum − 1| ≤ {worst_row:.1e}; "
        f"α ({mode}), γ = αm_kh ∈ ({low:g}, {high:.4g}) needed, "
        f"(3.16) at m_k−1 = {m_lo}, m_k = {m_hi}: {a_lo:.4g} < α < {a_hi:.4g}"
    )
    return Condition(
        "Lemma 3.5 (3.16)–(3.17)",
        "α_k, β_k keep H_k stochastic with Ψ_k1, Ψ_k2 ≥ 0 and positive diagonals",
        bool(holds),
        detail,
        {
            "min_diagonal": float(worst_diag),
            "min_entry": float(worst_entry),
            "max_row_sum_error": float(worst_row),
            "worst_case": list(worst_case) if worst_case else None,
            "gamma_interval": [low, high],
            "gamma": policy.gamma if policy.alpha is None else None,
        },
    )


#: ρ_i values per interval at which :func:`second_order_gains_turning` evaluates Lemma 3.5
RHO_GRID = 17


def second_order_gains_turning(policy: GainPolicy, schedule: TopologySchedule, turn_s: float,
                               rotate_speed_mps: float) -> Condition:
    """Lemma 3.5 with the ρ_i(t_k) the Rotate&Run robots have, not ρ_i = 1.

    A robot turns in place for ΔT = |θ_i − θ_id| π d / (360 v̄) ≤ ``turn_s`` (at most 90°:
    it heads with its nose or its tail) and runs for the rest of t_{k+1} − t_k, so
    ρ_i(t_k) = (m_k h − ΔT) / (m_k h) lies in [1 − ``turn_s`` / (m_k h), 1] (Lemma 3.5's
    proof). θ_id comes from (3.9), which needs α_k, so ρ_i(t_k) is not known when the
    gains are chosen, and the proof's γ = α_k ρ_i m_k h, the same for every agent, cannot
    be had with common gains. What is checked is therefore the guarantee for every ρ_i in
    that range: the gains the policy picks (at ρ = 1) keep H_k stochastic with Ψ_k1, Ψ_k2
    ≥ 0 and positive diagonals for every m_{k−2}, m_{k−1}, m_k ∈ Γ, every pair of graphs
    and every ρ_i(t_{k−1}), ρ_i(t_k) in their ranges (:data:`RHO_GRID` values each; the
    rows of H_k depend on their own agent's ρ only, :func:`second_order_row_margins`).
    """
    h = policy.h_s
    graphs = _graph_list(schedule)
    degree = {i: float(np.diag(g.laplacian()).max(initial=0.0)) for i, g in graphs}
    gains = {(i, mp, m): policy.second_order(g.laplacian(), mp, m)
             for i, g in graphs for mp, m in itertools.product(policy.multiples, repeat=2)}
    worst, case = np.inf, None
    for m2, m1, m in itertools.product(policy.multiples, repeat=3):
        low_prev, low = running_fraction(m1 * h, turn_s), running_fraction(m * h, turn_s)
        rho_prev = np.linspace(max(low_prev, 1e-6), 1.0, RHO_GRID)[:, None]
        rho = np.linspace(max(low, 1e-6), 1.0, RHO_GRID)[None, :]
        for ip, ik in itertools.product(degree, repeat=2):
            prev, now = gains[ip, m2, m1], gains[ik, m1, m]
            margins = second_order_row_margins(prev.alpha, prev.beta, rho_prev * m1 * h, degree[ip],
                                               now.alpha, now.beta, rho * m * h, degree[ik])
            least = np.minimum(np.minimum(margins[0], margins[2]), np.where(margins[1] >= 0, np.inf, margins[1]))
            at = np.unravel_index(np.argmin(least), least.shape)
            if least[at] < worst:
                worst = float(least[at])
                case = (m2, m1, m, ip, ik, float(rho_prev[at[0], 0]), float(rho[0, at[1]]))
    gamma_low = min(running_fraction(m * h, turn_s) * g.alpha * m * h for (_, _, m), g in gains.items())
    holds = worst > 0 and (policy.beta is None or policy.beta > 0)
    shortest = min(policy.multiples) * h
    detail = (
        f"a 90° turn at v̄ = {rotate_speed_mps:g} m/s takes {turn_s:.3g} s, so ρ_i ≥ "
        f"{running_fraction(shortest, turn_s):.3g} at m_k h = {shortest:g} s; "
        f"least margin {worst:.3g} at (m_k−2, m_k−1, m_k, G_k−1, G_k, ρ_i(t_k−1), ρ_i(t_k)) = "
        + (f"({case[0]}, {case[1]}, {case[2]}, {case[3]}, {case[4]}, {case[5]:.3g}, {case[6]:.3g})" if case else "-")
        + f"; γ_i = α_k ρ_i m_k h goes down to {gamma_low:.3g} (needs > 1)"
    )
    return Condition(
        "Lemma 3.5 with the robots' ρ_i (3.16)–(3.17)",
        "the gains keep H_k stochastic with Ψ_k1, Ψ_k2 ≥ 0 and positive diagonals however long a robot turns",
        bool(holds),
        detail,
        {"min_margin": worst, "worst_case": list(case) if case else None, "turn_s": turn_s,
         "min_rho": running_fraction(shortest, turn_s), "min_gamma": gamma_low},
    )


def undirected_connected(schedule: TopologySchedule) -> Condition:
    """Theorem 4.1: the communication graph is undirected and connected."""
    graphs = _graph_list(schedule)
    undirected = all(g.is_undirected() for _, g in graphs)
    connected = all(g.is_connected() for _, g in graphs)
    fixed = len({g for _, g in graphs}) == 1
    detail = f"undirected: {'yes' if undirected else 'no'}, connected: {'yes' if connected else 'no'}"
    if undirected:
        detail += ", λ2 = " + ", ".join(f"{g.lambda_2():.4g}" for _, g in graphs)
    if not fixed:
        detail += "; the theorem is for one fixed graph"
    return Condition(
        "Theorem 4.1",
        "the graph is undirected and connected",
        undirected and connected and fixed,
        detail,
        {"undirected": undirected, "connected": connected, "fixed": fixed},
    )


def rendezvous_bound(schedule: TopologySchedule, h_s: float, sigma: float) -> Condition:
    """(4.11): 2h + 3σ/2 < 1/λ_N."""
    graphs = [g for _, g in _graph_list(schedule)]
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
    its σ (:func:`mission.event_triggered.rendezvous_limits` on :func:`rendezvous_bound`'s
    λ_N); None when the graph is not undirected, so that (4.11) says nothing."""
    e = mission.event
    condition = rendezvous_bound(mission.schedule(), e.h_s, e.sigma)
    if "lambda_max" not in condition.numbers:
        return None
    return rendezvous_limits(e.h_s, e.sigma, condition.numbers["lambda_max"])


def delay_bound(starts_s: dict[int, float], max_delay_s: float, h_s: float) -> Condition:
    """Theorem 4.1: t_k^i + τ_k^i < (k + 1) h for all i, k, i.e. t_0^i + τ_max < h (so τ < h)."""
    latest = max(starts_s, key=starts_s.get)
    holds = all(delay_condition(s, max_delay_s, h_s) for s in starts_s.values())
    return Condition(
        "Theorem 4.1",
        "delays bounded: t_0^i + τ < h for every agent",
        holds,
        f"latest start t_0^{latest} = {starts_s[latest]:g} s, τ ≤ {max_delay_s:g} s: "
        f"{starts_s[latest] + max_delay_s:.4g} {'<' if holds else '≥'} h = {h_s:g} s",
        {"latest_start_s": starts_s[latest], "max_delay_s": max_delay_s, "h_s": h_s},
    )


def initial_dwell_bound(mission: Mission, schedule: TopologySchedule) -> Condition:
    """Theorem 5.1 at k = 0: the dwell time is at least T_0 of (5.32) for every graph.

    The fleet starts at rest, so ‖X_i − X̄_i‖ = ‖x̃_i − x̄_i‖ per axis. T_k depends on the
    state at t_k; ``mission simulate`` reports it at every k.
    """
    positions = np.array([[a.x, a.y] for a in mission.agents])
    models = [axis_models(a.kind) for a in mission.agents]
    rotation = (
        Qbot().max_rotation_time_s(mission.dwell.rotate_speed_mps)
        if any(a.kind == Kind.ROVER for a in mission.agents)
        else 0.0
    )
    worst, worst_graph, agents = 0.0, None, np.zeros(len(models))
    for i, g in _graph_list(schedule):
        bounds = agent_dwell_bounds(g, models, positions, None)
        bound = dwell_time_bound(bounds, rotation)
        if worst_graph is None or bound > worst:
            worst, worst_graph, agents = bound, i, bounds
    period = mission.dwell.period_s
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
    positions = np.array([[a.x, a.y] for a in mission.agents])
    robots = [n for n, a in enumerate(mission.agents) if a.kind == Kind.ROVER]
    speed = mission.dwell.rotate_speed_mps
    rotation = Qbot().max_rotation_time_s(speed)
    need = 0.0
    for _, g in _graph_list(schedule):
        distance = np.linalg.norm(neighbour_averages(g, positions) - positions, axis=1)
        if robots:
            need = max(need, rotation + float(distance[robots].max()) / speed)
    period = mission.dwell.period_s
    return Condition(
        "Section 6.3.2",
        "robots reach their targets within the dwell (k = 0)",
        period > need,
        f"dwell {period:g} s {'>' if period > need else '≤'} {need:.3g} s "
        f"(turn {rotation:.3g} s + run at v̄ = {speed:g} m/s)",
        {"dwell_s": period, "needed_s": need},
    )


def turning_time(mission: Mission, source: str) -> Condition:
    """Section 3.3.1's assumption ΔT ≤ t_{k+1} − t_k: a robot's turn in place, at most 90°
    under Rotate&Run, ends within the shortest sampling period m_k h. ΔT = π d / (4 v̄)
    (Theorem 3.1's |θ − θ_d| π d / (360 v̄) at 90°) at the mission's v̄."""
    robots = [a for a in mission.agents if a.kind == Kind.ROVER]
    s = mission.sampling
    shortest = min(s.multiples) * s.h_s
    turn = Qbot().max_rotation_time_s(s.rotate_speed_mps)
    holds = not robots or turn <= shortest
    detail = ("no robots" if not robots else
              f"a 90° turn at v̄ = {s.rotate_speed_mps:g} m/s takes {turn:.3g} s "
              f"{'≤' if turn <= shortest else '>'} shortest period m_k h = {shortest:g} s")
    return Condition(
        source,
        "a robot's turn in place ends within every sampling period (ΔT ≤ t_{k+1} − t_k)",
        holds,
        detail,
        {"turn_s": turn, "shortest_period_s": shortest, "rotate_speed_mps": s.rotate_speed_mps},
    )


def check_mission(mission: Mission) -> list[Condition]:
    """Every condition the mission's protocol needs, in the order the thesis states them."""
    schedule = mission.schedule()
    protocol = mission.protocol
    if protocol == Protocol.SAMPLED_FIRST_ORDER:
        s = mission.sampling
        policy = GainPolicy(s.h_s, s.multiples, s.beta, s.alpha)
        return [
            spanning_tree_always(schedule, "Theorem 3.1"),
            first_order_gains(policy, schedule),
            turning_time(mission, "Section 3.3.1"),
        ]
    if protocol == Protocol.SAMPLED_SECOND_ORDER:
        s = mission.sampling
        policy = GainPolicy(s.h_s, s.multiples, s.beta, s.alpha)
        return [
            spanning_tree_always(schedule, "Theorem 3.2"),
            held_for_two_samples(schedule),
            second_order_gains(policy, schedule),
            *([second_order_gains_turning(policy, schedule, Qbot().max_rotation_time_s(s.rotate_speed_mps),
                                          s.rotate_speed_mps)]
              if any(a.kind == Kind.ROVER for a in mission.agents) else []),
            turning_time(mission, "Section 3.3.2"),
        ]
    if protocol == Protocol.EVENT_TRIGGERED:
        e = mission.event
        return [
            undirected_connected(schedule),
            rendezvous_bound(schedule, e.h_s, e.sigma),
            delay_bound({a.id: a.start_s for a in mission.agents}, e.max_delay_s, e.h_s),
        ]
    if protocol == Protocol.HETEROGENEOUS_LQR:
        return [spanning_tree_always(schedule, "Theorem 5.1"), initial_dwell_bound(mission, schedule)]
    return [spanning_tree_always(schedule, "Theorem 6.1"), robots_reach_targets(mission, schedule)]
