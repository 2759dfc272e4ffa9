"""The convergence conditions of Chapter 3's sampled protocols: Lemma 3.1, Lemma 3.5 and
Theorem 3.2's holding of switched graphs, and Section 3.3's turning time."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from mission.maths.conditions import Condition, possible_graphs
from mission.maths.linear_agents import Qbot
from mission.maths.schedules import TopologySchedule
from mission.protocols.parts import DEFAULT_ROTATE_SPEED_MPS
from mission.protocols.sampled.gains import (
    GainPolicy,
    Gains,
    alpha_bounds,
    gamma_interval,
    running_fraction,
    second_order_h,
    second_order_matrix,
    second_order_row_margins,
)
from mission.vocabulary import Kind

if TYPE_CHECKING:
    from mission.files.missionfile import Mission
    from mission.protocols.sampled import FirstOrder


def _alpha(gains: Gains) -> float:
    """α_k of :meth:`GainPolicy.second_order`'s gains, which always carry it."""
    assert gains.alpha is not None
    return gains.alpha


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
        for i, g in possible_graphs(schedule)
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
    graphs = possible_graphs(schedule)
    worst_diag, worst_entry, worst_row, worst_case = np.inf, np.inf, 0.0, None
    singular: tuple[float, int] | None = None  #: (α, m_k−1) with α m_k−1 h = 2
    for m2, m1, m in itertools.product(policy.multiples, repeat=3):
        for (ip, gp), (ik, gk) in itertools.product(graphs, repeat=2):
            lp, lk = gp.laplacian(), gk.laplacian()
            prev = policy.second_order(lp, m2, m1)
            now = policy.second_order(lk, m1, m)
            if abs(_alpha(prev) * m1 * h - 2.0) < 1e-9:
                worst_diag, worst_case, singular = -np.inf, (m2, m1, m, ip, ik), (_alpha(prev), m1)
                continue
            psi1, psi2, h_k = second_order_h(
                second_order_matrix(lp, _alpha(prev), prev.beta, m1 * h),
                second_order_matrix(lk, _alpha(now), now.beta, m * h),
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
    graphs = possible_graphs(schedule)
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
            margins = second_order_row_margins(_alpha(prev), prev.beta, rho_prev * m1 * h, degree[ip],
                                               _alpha(now), now.beta, rho * m * h, degree[ik])
            least = np.minimum(np.minimum(margins[0], margins[2]), np.where(margins[1] >= 0, np.inf, margins[1]))
            at = np.unravel_index(np.argmin(least), least.shape)
            if least[at] < worst:
                worst = float(least[at])
                case = (m2, m1, m, ip, ik, float(rho_prev[at[0], 0]), float(rho[0, at[1]]))
    gamma_low = min(running_fraction(m * h, turn_s) * _alpha(g) * m * h for (_, _, m), g in gains.items())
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


def turning_time(mission: Mission, s: FirstOrder, source: str) -> Condition:
    """Section 3.3.1's assumption ΔT ≤ t_{k+1} − t_k: a robot's turn in place, at most 90°
    under Rotate&Run, ends within the shortest sampling period m_k h. ΔT = π d / (4 v̄)
    (Theorem 3.1's |θ − θ_d| π d / (360 v̄) at 90°) at the v̄ of ``s`` (a sampled protocol)."""
    robots = [a for a in mission.agents if a.kind == Kind.ROVER]
    shortest = min(s.multiples) * s.h_s
    speed = s.rotate_speed()
    turn = Qbot().max_rotation_time_s(speed)
    holds = not robots or turn <= shortest
    limit = Qbot().max_wheel_speed_mps
    floor = DEFAULT_ROTATE_SPEED_MPS
    chosen = ("" if s.rotate_speed_mps is not None else
              f" (auto: the Qbot's limit {limit:g} m/s, and still too slow)" if not holds else
              f" (auto: the least from {floor:g} m/s up that fits, at most the Qbot's {limit:g} m/s)")
    detail = ("no robots" if not robots else
              f"a 90° turn at v̄ = {speed:.3g} m/s{chosen} takes {turn:.3g} s "
              f"{'≤' if turn <= shortest else '>'} shortest period m_k h = {shortest:g} s")
    return Condition(
        source,
        "a robot's turn in place ends within every sampling period (ΔT ≤ t_{k+1} − t_k)",
        holds,
        detail,
        {"turn_s": turn, "shortest_period_s": shortest, "rotate_speed_mps": speed},
    )
