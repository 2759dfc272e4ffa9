"""What the parts of the vehicle's consensus side share: its states, the quadrotor's
moving setpoint, and the plan a protocol part hands the vehicle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission.dialect import concord as mavlink
from mission.dialect.consensus import STATES
from mission.sampling import second_order_update

IDLE = mavlink.CONCORD_STATE_IDLE
READY = mavlink.CONCORD_STATE_READY
RUNNING = mavlink.CONCORD_STATE_RUNNING
PAUSED = mavlink.CONCORD_STATE_PAUSED
DONE = mavlink.CONCORD_STATE_DONE
ABORTED = mavlink.CONCORD_STATE_ABORTED
STATE_NAMES = STATES
LIVE = (READY, RUNNING, PAUSED)  #: a mission loaded and not over: its messages are taken

EPS_S = 1e-9


@dataclass(frozen=True)
class Setpoint:
    """A quadrotor's horizontal setpoint, x0 + τ v0 + τ²/2 a for τ = t − start ∈ [0, end − start]
    (the double integrator of (3.6): (3.3) with a = 0, a fixed target with v0 = a = 0)."""

    start_s: float
    end_s: float
    x0: np.ndarray
    v0: np.ndarray
    a: np.ndarray

    def at(self, t_s: float) -> tuple[np.ndarray, float]:
        """The setpoint at ``t_s`` and how fast it moves then, m/s."""
        tau = float(np.clip(t_s - self.start_s, 0.0, self.end_s - self.start_s))
        position, velocity = second_order_update(self.x0, self.v0, self.a, tau)
        moving = t_s < self.end_s
        return position, float(np.hypot(*velocity)) if moving else 0.0


@dataclass(frozen=True)
class Plan:
    """What a protocol part computed for the vehicle from ``start_s`` (to ``end_s``, None:
    until the next plan): a robot's Rotate&Run ``command`` (a target, a velocity or the
    control u_i, as its protocol's scheme takes it), or a quadrotor's ``setpoint``."""

    start_s: float
    end_s: float | None
    command: np.ndarray
    setpoint: Setpoint
