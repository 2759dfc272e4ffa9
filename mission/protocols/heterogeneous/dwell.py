"""Dwell-time consensus of the heterogeneous fleet (thesis Chapters 5 and 6).

At each interaction instant t_k every agent sets its target to the plain average of
its own and its neighbours' sampled positions (5.18), (6.6) and drives towards it with
its own controller until t_{k+1}. Neighbour weights play no part: d_i counts
neighbours, so the matrices here use the graph's 0/1 pattern.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import expm

from mission.maths.graphs import Graph

if TYPE_CHECKING:
    from mission.maths.linear_agents import AxisModel


def neighbour_averages(graph: Graph, positions: np.ndarray) -> np.ndarray:
    """Every agent's target (5.18) at once: D(t_k) x̃(t_k), shape (N, 2)."""
    targets: np.ndarray = averaging_matrix(graph) @ positions
    return targets


def averaging_matrix(graph: Graph) -> np.ndarray:
    """D(t_k) = diag{1 / (d_i + 1)} (A⁰(t_k) + I) of Theorem 6.1 (agents reach their targets)."""
    pattern = graph.unweighted().adjacency + np.eye(graph.size)
    averaging: np.ndarray = pattern / pattern.sum(axis=1, keepdims=True)
    return averaging


def dwell_matrix(graph: Graph, rho: np.ndarray) -> np.ndarray:
    """Φ(t_k) = I − diag{ρ_i(t_k, t_{k+1}) / (d_i(t_k) + 1)} L⁰(t_k) of (5.23).

    ρ_i is the fraction of the way to its target agent i covered by t_{k+1} (5.22);
    ρ = 1 gives D(t_k).
    """
    d = graph.neighbour_counts()
    phi: np.ndarray = (np.eye(graph.size)
                       - (np.asarray(rho, dtype=float) / (d + 1))[:, None] * graph.unweighted().laplacian())
    return phi


@lru_cache(maxsize=64)
def _norm_profile(a_bytes: bytes, n: int) -> tuple[np.ndarray, np.ndarray, float]:
    a = np.frombuffer(a_bytes).reshape(n, n)
    decay = -float(np.linalg.eigvals(a).real.max())
    if decay <= 0:
        raise ValueError("Lemma 5.3 needs every eigenvalue of Â in the open left half-plane")
    t = np.linspace(0.0, 40.0 / decay, 4001)
    step = expm(a * (t[1] - t[0]))
    norms = np.empty_like(t)
    power = np.eye(n)
    for i in range(len(t)):
        norms[i] = np.linalg.norm(power, 2)
        power = power @ step
    return t, norms, decay


def decay_rate(a_hat: np.ndarray) -> float:
    """−max Re λ(Â): how fast the slowest mode of the closed loop dies out, 1/s."""
    a = np.ascontiguousarray(a_hat, dtype=float)
    return _norm_profile(a.tobytes(), a.shape[0])[2]


def decay_constants(a_hat: np.ndarray, mu: float) -> float:
    """H of Lemma 5.3 for a given μ: the least H with ‖e^{Ât}‖ ≤ H e^{−μt} for all t ≥ 0.

    Found numerically as max_t ‖e^{Ât}‖₂ e^{μt} on a dense grid out to 40 time
    constants; μ must lie below the decay rate −max Re λ(Â).
    """
    a = np.ascontiguousarray(a_hat, dtype=float)
    t, norms, decay = _norm_profile(a.tobytes(), a.shape[0])
    if not 0 < mu < decay:
        raise ValueError(f"μ must lie in (0, {decay:.4g}), the decay rate of Â")
    return float(np.max(norms * np.exp(mu * t)))


@lru_cache(maxsize=64)
def _decay_table(a_bytes: bytes, n: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.frombuffer(a_bytes).reshape(n, n)
    mus = np.linspace(0.02, 0.98, 49) * decay_rate(a)
    return mus, np.log([decay_constants(a, mu) for mu in mus])


def agent_dwell_bound(a_hat: np.ndarray, state_error: float, position_error: float, d: int) -> float:
    """T_(i)k of (5.31): how long agent i needs before (5.29) holds, in seconds.

    Parameters
    ----------
    a_hat
        The agent's closed-loop matrix Â_i along the axis.
    state_error
        ‖X_i(t_k) − X̄_i(t_k)‖, the whole state's distance from its target.
    position_error
        ‖x̄_i(t_k) − x̃_i(t_k)‖, the position's distance from its target.
    d
        d_i(t_k), the number of neighbours.

    T_(i)k = −(1/μ_i) ln(‖x̄_i − x̃_i‖ / (d_i H_i ‖X_i − X̄_i‖)); Lemma 5.3 allows any
    valid pair (H_i, μ_i), and the one giving the smallest T_(i)k is taken (μ on a grid
    over (0, decay rate)). 0 when the agent has no neighbours or is at its target.
    """
    if d == 0 or position_error <= 0.0 or state_error <= 0.0:
        return 0.0
    a = np.ascontiguousarray(a_hat, dtype=float)
    mus, log_h = _decay_table(a.tobytes(), a.shape[0])
    log_ratio = np.log(position_error / (d * state_error))
    return float(np.maximum(0.0, (log_h - log_ratio) / mus).min())


def agent_dwell_bounds(
    graph: Graph,
    models: Sequence[tuple[AxisModel, AxisModel]],
    positions: np.ndarray,
    states: Sequence[Sequence[np.ndarray]] | None,
) -> np.ndarray:
    """T_(i)k of (5.31) for every agent at t_k, the larger of its two axes, seconds (N,).

    ``models`` are each agent's (x, y) :class:`~mission.maths.linear_agents.AxisModel`,
    ``states`` each agent's (X_i, Y_i) at t_k (None: at rest at ``positions``).
    """
    targets = neighbour_averages(graph, positions)
    d = graph.neighbour_counts()
    bounds = np.zeros(len(models))
    for n, pair in enumerate(models):
        for axis, model in enumerate(pair):
            error = np.zeros(model.order)
            if states is not None:
                error[:] = states[n][axis]
            else:
                error[0] = positions[n, axis]
            error[0] -= targets[n, axis]
            bounds[n] = max(bounds[n], agent_dwell_bound(
                model.closed_loop, float(np.linalg.norm(error)), abs(error[0]), int(d[n])))
    return bounds


def fleet_dwell_bound(
    graph: Graph,
    models: Sequence[tuple[AxisModel, AxisModel]],
    positions: np.ndarray,
    states: Sequence[Sequence[np.ndarray]] | None,
    rotation_time_s: float,
) -> float:
    """T_k of (5.32) for the fleet's state at t_k (:func:`agent_dwell_bounds`), seconds."""
    return dwell_time_bound(agent_dwell_bounds(graph, models, positions, states), rotation_time_s)


def dwell_time_bound(agent_bounds: np.ndarray, rotation_time_s: float) -> float:
    """T_k = max_i T_(i)k + the longest rotation in place (5.32), in seconds."""
    return float(np.max(agent_bounds, initial=0.0)) + rotation_time_s
