"""Asynchronous event-triggered rendezvous with bounded delays (thesis Chapter 4).

Agent i starts at its own offset t_0^i ∈ [0, h), samples and broadcasts then, and
afterwards checks its integral-type trigger every h on its own clock, per axis
(4.5), (4.10). Between deliveries its control is held (4.2), (4.7):
u_i(t) = −Σ_j ã_ij(t) (x̂_i(t) − x̂_j(t)), with x̂ the latest *delivered* broadcasts
and ã_ij = a_ij only once i and j have each received the other's first broadcast.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mission.sampling import disagreement


def event_control(own_hat: np.ndarray, neighbour_hats: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """u_i = −Σ_j ã_ij (x̂_i − x̂_j) (4.2), (4.7), m/s; ``weights`` are ã_ij(t) (0 before a link exists)."""
    return -disagreement(own_hat, neighbour_hats, weights)


def check_instants(start_s: float, h_s: float, until_s: float) -> np.ndarray:
    """Agent i's event-checking instants t_k^i = t_0^i + k h, k ≥ 1, up to ``until_s``."""
    n = int(np.floor((until_s - start_s) / h_s + 1e-12))
    return start_s + h_s * np.arange(1, n + 1)


@dataclass
class EventTrigger:
    """One agent's integral-type triggering condition on both axes (4.5), (4.10).

    At a check instant t = t_(k)^i + q h, axis a triggers when

        |x_i,a(t) − x̂_i,a| > σ √( ∫_{t−h+τ_l}^{t} (L_i x̂(w))² dw / h ),

    where x̂_i,a = x_i,a(t_(k)^i) is the value last broadcast on that axis and the
    window starts at the previous check instant, or at the delivery of the broadcast
    made there (delay τ_l) if there was one. (4.5) prints the left-hand side as
    x_i(t_(k)^i + q h) − x_i(t_(k)^i + τ_(k)^i); the proof bounds
    x_i(t_p^i) − x̂_i(t_{p−1}^i + τ_{p−1}^i) (4.17), the distance from the broadcast
    value, and that reading is the one implemented. L_i x̂ = −u_i, so an agent needs
    only its own control history: it integrates u_i² while it drives.
    """

    h_s: float
    sigma: float
    broadcast: np.ndarray  #: x̂_i per axis: the values sampled at the last event
    integral: np.ndarray = field(default_factory=lambda: np.zeros(2))
    integrating: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=bool))

    def __post_init__(self) -> None:
        self.broadcast = np.array(self.broadcast, dtype=float)

    def accumulate(self, u: np.ndarray, dt_s: float) -> None:
        """Add ∫ u² over ``dt_s`` seconds with ``u`` held, on the axes whose window is open."""
        self.integral += np.where(self.integrating, np.square(u) * dt_s, 0.0)

    def threshold(self) -> np.ndarray:
        """The right-hand side of (4.5)/(4.10) for the current window, per axis."""
        return self.sigma * np.sqrt(self.integral / self.h_s)

    def check(self, position: np.ndarray) -> np.ndarray:
        """Evaluate the trigger at a check instant; returns which axes fire.

        A firing axis samples ``position`` as its new broadcast value; its next window
        opens when that broadcast is delivered (:meth:`delivered`). The others open
        their next window now.
        """
        position = np.asarray(position, dtype=float)
        fired = np.abs(position - self.broadcast) > self.threshold()
        self.broadcast = np.where(fired, position, self.broadcast)
        self.integral = np.zeros(2)
        self.integrating = ~fired
        return fired

    def delivered(self, axes: np.ndarray) -> None:
        """The broadcast made at the last check on ``axes`` has arrived: open their windows."""
        self.integrating = self.integrating | np.asarray(axes, dtype=bool)


def delay_condition(start_s: float, max_delay_s: float, h_s: float) -> bool:
    """Theorem 4.1's bound t_k^i + τ_k^i < (k + 1) h, i.e. t_0^i + τ_max < h."""
    return start_s + max_delay_s < h_s


def rendezvous_margin(h_s: float, sigma: float, lambda_max: float) -> tuple[float, float]:
    """Both sides of (4.11): (2h + 3σ/2, 1/λ_N)."""
    return 2.0 * h_s + 1.5 * sigma, (1.0 / lambda_max if lambda_max > 0 else float("inf"))
