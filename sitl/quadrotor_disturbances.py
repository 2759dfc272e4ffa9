"""External disturbances on a fleet of quadrotors: wrenches (a force in the arena, ENU, and
a torque in the body frame) as pure functions of time, for :class:`sitl.quadrotor.Quadrotors`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt


class Wrench(Protocol):
    """An external force (ENU, N) and torque (body, N·m) on each vehicle at time t: arrays
    broadcastable to (n, 3)."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class ConstantWrench:
    """The same force and torque at all times."""

    force_n: npt.ArrayLike = (0.0, 0.0, 0.0)  #: (3,) or (n, 3)
    torque_nm: npt.ArrayLike = (0.0, 0.0, 0.0)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.force_n, dtype=float), np.asarray(self.torque_nm, dtype=float)


@dataclass(frozen=True)
class SinusoidalWrench:
    """Force and torque amplitude · sin(2π f t + phase)."""

    force_amplitude_n: npt.ArrayLike = (0.0, 0.0, 0.0)  #: (3,) or (n, 3)
    torque_amplitude_nm: npt.ArrayLike = (0.0, 0.0, 0.0)
    frequency_hz: float = 1.0
    phase_rad: float = 0.0

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = math.sin(2.0 * math.pi * self.frequency_hz * t + self.phase_rad)
        return s * np.asarray(self.force_amplitude_n, float), s * np.asarray(self.torque_amplitude_nm, float)


class Gust:
    """Turbulent force on each of n vehicles: on every ENU axis a sum of ``components``
    sinusoids with frequencies in ``band_hz``, phases and amplitudes drawn per vehicle from
    the seed (seed, vehicle index), scaled to an RMS of ``rms_force_n``. A pure function of t."""

    def __init__(self, n: int, rms_force_n: float, seed: int = 0,
                 band_hz: tuple[float, float] = (0.05, 2.0), components: int = 8) -> None:
        shape = (components, 3)
        draws = [np.random.default_rng([seed, i]) for i in range(n)]
        self._omega = 2.0 * np.pi * np.stack([g.uniform(*band_hz, size=shape) for g in draws])
        self._phase = np.stack([g.uniform(0.0, 2.0 * np.pi, size=shape) for g in draws])
        weight = np.stack([g.rayleigh(size=shape) for g in draws])
        # a sinusoid of amplitude a has a mean square of a²/2
        self._amp = weight * rms_force_n * np.sqrt(2.0 / np.square(weight).sum(axis=1, keepdims=True))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return (self._amp * np.sin(self._omega * t + self._phase)).sum(axis=1), np.zeros(3)
