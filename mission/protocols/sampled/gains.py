"""The gains and matrices of consensus under non-uniform synchronous sampling (Chapter 3).

All agents sample together at t_k; the next instant is t_{k+1} = t_k + m_k h with
m_k drawn from a finite set Γ. Each agent computes its own control from its own and
its neighbours' sampled states (:meth:`mission.protocols.sampled.FirstOrder.step`); the
matrices Ψ_k, Π_k and H_k describe the whole network and are what the convergence
proofs (Lemmas 3.1 and 3.5) are about, and the gains are chosen by their bounds.

States are arrays of shape (2,) for one agent or (N, 2) for the network, the columns
being the x and y axes (the protocols treat the axes independently and alike).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# --- First order: (3.2)–(3.4), Lemma 3.1 -------------------------------------------


def first_order_beta_bound(laplacian: np.ndarray, period_s: float) -> float:
    """The upper bound on β_k of Lemma 3.1, min_i 1 / (λ_i(t_k) m_k h Σ_j a_ij(t_k)).

    λ_i(t_k) ∈ (0, 1], the fraction of the way a robot gets before t_{k+1}, is only
    known after it has moved; the conservative value λ_i = 1 (the ideal integrator)
    gives the smallest bound and is used here. ``inf`` when no agent has neighbours.
    """
    degree = np.diag(laplacian).max()
    return float("inf") if degree <= 0 else 1.0 / (period_s * degree)


def first_order_matrix(
    laplacian: np.ndarray, beta: float, period_s: float, lam: np.ndarray | None = None
) -> np.ndarray:
    """Ψ_k = I − λ_k m_k h β_k L(t_k) of (3.4); λ_k = I for ideal integrators (3.3)."""
    n = laplacian.shape[0]
    lam_k = np.ones(n) if lam is None else np.asarray(lam, dtype=float)
    psi: np.ndarray = np.eye(n) - (lam_k * period_s * beta)[:, None] * laplacian
    return psi


# --- Second order: (3.5)–(3.17), Lemma 3.5 -----------------------------------------


def second_order_matrix(
    laplacian: np.ndarray,
    alpha: float,
    beta: float,
    period_s: float,
    rho: np.ndarray | None = None,
) -> np.ndarray:
    """Π_k of (3.11), acting on the stacked [x; v_x]; ρ_k = I gives Π̂_k of (3.9)."""
    n = laplacian.shape[0]
    tau = period_s * (np.ones(n) if rho is None else np.asarray(rho, dtype=float))  # ρ_i m_k h
    top_left = np.eye(n) - 0.5 * (tau**2 * beta)[:, None] * laplacian
    top_right = np.diag(tau - 0.5 * alpha * tau**2)
    bottom_left = -(tau * beta)[:, None] * laplacian
    bottom_right = np.diag(1.0 - alpha * tau)
    return np.block([[top_left, top_right], [bottom_left, bottom_right]])


def second_order_h(pi_prev: np.ndarray, pi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ψ_k1, Ψ_k2 and H_k of (3.12)–(3.13) from Π_{k−1} and Π_k.

    B_k = Ψ_k1 B_{k−1} + Ψ_k2 B_{k−2}, with
    Ψ_k1 = Π_k,11 + Π_k,12 Π_{k−1,22} Π_{k−1,12}⁻¹ and
    Ψ_k2 = Π_k,12 Π_{k−1,21} − Π_k,12 Π_{k−1,22} Π_{k−1,12}⁻¹ Π_{k−1,11}.
    Needs α_{k−1} ρ_i m_{k−1} h ≠ 2 (Lemma 3.4) so that Π_{k−1,12} is invertible.
    """
    n = pi.shape[0] // 2
    p11, p12 = pi[:n, :n], pi[:n, n:]
    q11, q12, q21, q22 = pi_prev[:n, :n], pi_prev[:n, n:], pi_prev[n:, :n], pi_prev[n:, n:]
    carry = p12 @ q22 @ np.linalg.inv(q12)
    psi1 = p11 + carry
    psi2 = p12 @ q21 - carry @ q11
    h_k = np.block([[psi1, psi2], [np.eye(n), np.zeros((n, n))]])
    return psi1, psi2, h_k


def running_fraction(period_s: float, turn_s: float) -> float:
    """The least ρ_i(t_k) = (m_k h − ΔT) / (m_k h) of Lemma 3.5's proof: the share of the
    period t_{k+1} − t_k = ``period_s`` a robot runs after turning in place for at most
    ``turn_s`` (a 90° turn, π d / (4 v̄), under Rotate&Run); 1 for no turn."""
    return 1.0 - turn_s / period_s


def second_order_row_margins(
    alpha_prev: float, beta_prev: float, tau_prev: np.ndarray, degree_prev: float,
    alpha: float, beta: float, tau: np.ndarray, degree: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Lemma 3.5's three requirements on one row i of H_k, in closed form from (3.11)–(3.12).

    With τ = ρ_i(t_k) m_k h, τ' = ρ_i(t_{k−1}) m_{k−1} h, c = τ − ½ α_k τ²,
    c' = τ' − ½ α_{k−1} τ'² and r = c (1 − α_{k−1} τ') / c', row i of Ψ_k1 is
    1 + r − ½ τ² β_k l_ii on the diagonal and −½ τ² β_k l_ij ≥ 0 off it, and row i of
    Ψ_k2 is −r − l'_ii β_{k−1} τ' (c − ½ r τ') on the diagonal and
    |l'_ij| β_{k−1} τ' (c − ½ r τ') off it; the rows of H_k sum to one whatever ρ. So
    H_k is stochastic with Ψ_k1, Ψ_k2 ≥ 0 and positive diagonals exactly when

    - Ψ_k1's diagonal, 1 + r − ½ τ² β_k l_ii > 0,
    - Ψ_k2's off-diagonal, c − ½ r τ' ≥ 0,
    - Ψ_k2's diagonal, −r − l'_ii β_{k−1} τ' (c − ½ r τ') > 0,

    each smallest at the largest degrees ``degree`` = max l_ii(t_k), ``degree_prev`` =
    max l_ii(t_{k−1}). At ρ = 1 and a common γ = α m h these are 1 < γ < 1 + m_{k−1}/m_k
    and (3.17). ``tau_prev`` and ``tau`` broadcast together; c' = 0 (α_{k−1} τ' = 2,
    Lemma 3.4) gives −inf margins.
    """
    tau_prev, tau = np.asarray(tau_prev, dtype=float), np.asarray(tau, dtype=float)
    c = tau - 0.5 * alpha * tau**2
    c_prev = tau_prev - 0.5 * alpha_prev * tau_prev**2
    singular = np.abs(c_prev) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(singular, 0.0, c * (1.0 - alpha_prev * tau_prev) / np.where(singular, 1.0, c_prev))
    off = c - 0.5 * r * tau_prev
    diag1 = 1.0 + r - 0.5 * tau**2 * beta * degree
    diag2 = -r - degree_prev * beta_prev * tau_prev * off
    bad = np.broadcast_to(singular, np.broadcast(diag1, off).shape)
    margin1, margin_off, margin2 = (np.where(bad, -np.inf, m) for m in (diag1, off, diag2))
    return margin1, margin_off, margin2


def gamma_interval(multiples: tuple[int, ...] | list[int]) -> tuple[float, float]:
    """The open interval for γ = α_k m_k h that Lemma 3.5 needs for every pair m_{k−1}, m_k ∈ Γ.

    Ψ_k1's diagonal stays positive and Ψ_k2's non-negative when
    1 < γ < 1 + m_{k−1}/m_k (the two inequalities above (3.16), with ρ = 1);
    over all pairs drawn from Γ that is 1 < γ < 1 + min Γ / max Γ.
    """
    return 1.0, 1.0 + min(multiples) / max(multiples)


def alpha_bounds(m_prev: int, m: int, h_s: float) -> tuple[float, float]:
    """The interval (3.16) for α_k, from the inequalities it is derived from, with ρ_i = 1.

    The thesis prints the upper bound as ρ_i(t_{k−1}) m_{k−1} / ((ρ_i(t_k) m_k)² h); the
    inequality it comes from, γ < 1 + ρ_i(t_{k−1}) m_{k−1} / (ρ_i(t_k) m_k), gives
    (ρ_i(t_k) m_k + ρ_i(t_{k−1}) m_{k−1}) / ((ρ_i(t_k) m_k)² h), which is used here. (The
    printed form would leave an empty interval whenever m_{k−1} ≤ m_k.)
    """
    return 1.0 / (m * h_s), (m + m_prev) / (m**2 * h_s)


def second_order_beta_bounds(
    laplacian: np.ndarray,
    m_prev: int,
    m: int,
    h_s: float,
    gamma: float,
    gamma_prev: float | None = None,
) -> tuple[float, float]:
    """β̂_1 and β̂_2 of (3.17) with ρ_i(t_k) = ρ_i(t_{k−1}) = 1.

    β_k < β̂_1 keeps Ψ_k1's diagonal positive and β_k < β̂_2 keeps Ψ_{k+1,2}'s diagonal
    positive. With γ_{k−1} = γ_k = γ (the thesis's assumption) β̂_1 is exactly (3.17);
    with a constant α and varying m_k, γ_{k−1} = α m_{k−1} h differs from γ_k and β̂_1
    is computed from (3.12) directly: β̂_1 = 2 (1 + r) / ((m_k h)² l_ii) with
    r = m_k (1 − γ_k/2)(1 − γ_{k−1}) / (m_{k−1} (1 − γ_{k−1}/2)).
    ρ_i(t_k) is only known after the robot has rotated; both bounds are smallest at
    ρ_i(t_k) = 1 (for γ > 1), which makes that the conservative choice. ``inf`` when no
    agent has neighbours. β̂_1 is 0 (no β_k is guaranteed) when γ_{k−1} = 2, which Lemma 3.4
    excludes: Π_{k−1,12} is singular there and (3.12) does not hold.
    """
    g_prev = gamma if gamma_prev is None else gamma_prev
    degree = np.diag(laplacian)
    has = degree > 0
    if not has.any():
        return float("inf"), float("inf")
    scale = (m * h_s) ** 2 * degree[has].max()
    beta_2 = float(2.0 * (gamma - 1.0) / scale)
    if abs(g_prev - 2.0) < 1e-9:
        return 0.0, beta_2
    r = m * (1.0 - 0.5 * gamma) * (1.0 - g_prev) / (m_prev * (1.0 - 0.5 * g_prev))
    return float(2.0 * (1.0 + r) / scale), beta_2


@dataclass(frozen=True)
class Gains:
    """The common gains of one sampling interval and the bounds they were chosen inside."""

    beta: float
    beta_bound: float
    alpha: float | None = None
    alpha_bounds: tuple[float, float] | None = None


#: Fraction of the way into (0, bound) where "auto" puts β_k.
AUTO_BETA_FRACTION = 0.5


def _auto_beta(bound: float) -> float:
    return AUTO_BETA_FRACTION * bound if np.isfinite(bound) else 1.0


@dataclass(frozen=True)
class GainPolicy:
    """How the coordinator picks β_k (and α_k) at each t_k from what is known then.

    ``beta``/``alpha`` of None mean "auto": β_k halfway into Lemma 3.1's or (3.17)'s
    bound, and α_k = γ / (m_k h) with γ the midpoint of :func:`gamma_interval`, so
    that γ is the same at every k as the proof of Lemma 3.5 assumes.
    """

    h_s: float
    multiples: tuple[int, ...]
    beta: float | None = None
    alpha: float | None = None

    @property
    def gamma(self) -> float:
        """γ used by the automatic α_k."""
        low, high = gamma_interval(self.multiples)
        return 0.5 * (low + high)

    def first_order(self, laplacian: np.ndarray, m: int) -> Gains:
        """β_k for the first-order protocol over L(t_k) and m_k."""
        bound = first_order_beta_bound(laplacian, m * self.h_s)
        return Gains(beta=_auto_beta(bound) if self.beta is None else self.beta, beta_bound=bound)

    def second_order(self, laplacian: np.ndarray, m_prev: int, m: int) -> Gains:
        """α_k and β_k for the second-order protocol over L(t_k), m_{k−1} and m_k."""
        alpha = self.gamma / (m * self.h_s) if self.alpha is None else self.alpha
        gamma_prev = self.gamma if self.alpha is None else self.alpha * m_prev * self.h_s
        bound = min(
            second_order_beta_bounds(
                laplacian, m_prev, m, self.h_s, alpha * m * self.h_s, gamma_prev
            )
        )
        beta = _auto_beta(bound) if self.beta is None else self.beta
        return Gains(
            beta=beta, beta_bound=bound, alpha=alpha, alpha_bounds=alpha_bounds(m_prev, m, self.h_s)
        )
