"""What a quadrotor's flight controller sees: the lab's OptiTrack position of the frame
centre and its filtered derivative, and the on-board Euler angles and body rates, with
optional noise, for a fleet of :class:`sitl.quadrotor.Quadrotors`."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from sitl.quadrotor import STATE_SIZE, Quadrotors, _kernel_array
from sitl.quadrotor_frames import _body_to_world

#: ω_c of the lab's velocity estimate s ω_c / (s + ω_c) of position (Fig. 2.11), rad/s
#: (3.2 Hz): its 50 ms lag is small beside the ≈1.5 rad/s position loop, and it keeps
#: the derivative of sub-millimetre noise at about a centimetre per second.
VELOCITY_CUTOFF_RPS = 20.0


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of white noise on what the controller sees."""

    position_m: float = 0.0  #: OptiTrack position, each axis
    angle_rad: float = 0.0  #: roll, pitch, yaw estimates
    rate_rps: float = 0.0  #: gyroscope, each axis


#: What the lab gives: sub-millimetre OptiTrack, the IMU's filtered angles and its gyro.
LAB_NOISE = SensorNoise(position_m=5e-4, angle_rad=2e-3, rate_rps=2e-3)


class Measurement(NamedTuple):
    """What a flight controller sees of each vehicle at time t (arrays (n, 3)); a named
    tuple, as it is made at every control tick of every vehicle."""

    t_s: float
    pos_enu_m: np.ndarray  #: the frame centre (where the markers are), not the CoM
    vel_enu_mps: np.ndarray  #: the high-pass estimate of Fig. 2.11
    euler_rad: np.ndarray  #: φ, θ, ψ
    rates_rps: np.ndarray  #: gyroscope p, q, r


@numba.njit(cache=True)
def _measure(x, com, noise, out):
    """The measurement (4, n, 3) into ``out`` of states x (n, 16) with centres of mass
    ``com`` (n, 3) and noise (n, 9): the frame centre, Euler angles and body rates now
    (rows 0, 2, 3; row 1, the velocity, is :func:`_velocity`'s)."""
    for i in range(x.shape[0]):
        phi, th, psi = x[i, 6], x[i, 7], x[i, 8]
        ox, oy, oz = _body_to_world(math.sin(phi), math.cos(phi), math.sin(th), math.cos(th),
                                    math.sin(psi), math.cos(psi), com[i, 0], com[i, 1], com[i, 2])
        out[0, i, 0] = x[i, 0] - ox + noise[i, 0]
        out[0, i, 1] = x[i, 1] - oy + noise[i, 1]
        out[0, i, 2] = x[i, 2] - oz + noise[i, 2]
        for j in range(3):
            out[2, i, j] = x[i, 6 + j] + noise[i, 3 + j]
            out[3, i, j] = x[i, 9 + j] + noise[i, 6 + j]


@numba.njit(cache=True)
def _velocity(last, vel, a, dt, out):
    """The velocity estimate (row 1 of ``out``) from the positions of row 0: the filter's
    last positions and velocities (n, 3) are updated in place, the velocity held when dt ≤ 0."""
    for i in range(out.shape[1]):
        for j in range(3):
            if dt > 0.0:
                vel[i, j] = a * vel[i, j] + (1.0 - a) * (out[0, i, j] - last[i, j]) / dt
            last[i, j] = out[0, i, j]
            out[1, i, j] = vel[i, j]


@dataclass(frozen=True)
class MotionCapture:
    """How the OptiTrack position reaches the controller: in frames at ``rate_hz``, each
    used ``latency_s`` after its exposure and held until the next one (None: a fresh
    position at every measurement)."""

    rate_hz: float | None = None
    latency_s: float = 0.0

    @property
    def immediate(self) -> bool:
        """Every measurement sees the position of its own instant."""
        return self.rate_hz is None and self.latency_s == 0.0


class Sensors:
    """OptiTrack position of the frame centre (through ``capture``'s frames and latency),
    its filtered derivative as velocity (Fig. 2.11, discretised as y_k = a y_{k−1} +
    (1 − a)(x_k − x_{k−1})/T, a = e^{−ω_c T}), Euler angles and body rates (on board, no
    delay), each with optional white noise drawn per vehicle from the seed (seed, vehicle
    index). Call :meth:`measure` at the controller's rate; a frame is the position at the
    last measurement at or before its exposure."""

    BLOCK = 256  #: noise samples drawn at a time per vehicle

    def __init__(self, n: int = 1, noise: SensorNoise = SensorNoise(), seed: int = 0,
                 velocity_cutoff_rps: float = VELOCITY_CUTOFF_RPS, capture: MotionCapture = MotionCapture()) -> None:
        self.n, self.cutoff, self.seed, self.capture = n, velocity_cutoff_rps, seed, capture
        self._frames: deque[tuple[float, np.ndarray]] = deque()  #: (t, positions) not yet superseded
        self._rngs: list = []
        self._calm = np.zeros((n, 9))
        self.set_noise(noise)
        self._t: float | None = None
        self._last = np.zeros((n, 3))  #: the last measured positions
        self._vel = np.zeros((n, 3))  #: the last velocity estimates

    def set_noise(self, noise: SensorNoise) -> None:
        """The noise from the next measurement on (an injected GARBAGE position fix, and
        back); the streams stay those of the seed, the velocity filter keeps its state."""
        self.noise = noise
        self._scale = np.repeat([noise.position_m, noise.angle_rad, noise.rate_rps], 3)
        if self._scale.any() and not self._rngs:
            self._rngs = [np.random.default_rng([self.seed, i]) for i in range(self.n)]
        self._block = np.empty((0, self.n, 9))  #: noise samples (k, n, 9) drawn ahead...
        self._next = 0  #: ...of which the first _next are used

    def _noise(self) -> np.ndarray:
        """The next noise sample (n, 9): all zeros without noise."""
        if not self._rngs:
            return self._calm
        if self._next == len(self._block):
            self._block = np.stack([g.standard_normal((self.BLOCK, 9)) for g in self._rngs], axis=1) * self._scale
            self._next = 0
        self._next += 1
        return self._block[self._next - 1]

    def _delivered(self, t: float, now: np.ndarray) -> np.ndarray:
        """The positions of the newest frame delivered by t, given the positions ``now``."""
        rate, frames = self.capture.rate_hz, self._frames
        frames.append((t, now.copy()))
        exposed = t - self.capture.latency_s
        if rate is not None:
            exposed = math.floor(exposed * rate + 1e-9) / rate
        while len(frames) > 1 and frames[1][0] <= exposed + 1e-9:
            frames.popleft()
        return frames[0][1]

    def batch_key(self, t: float) -> tuple[float, float] | None:
        """What sensors measured together at t share (:class:`SensorRows`): their filters'
        step; None for sensors that are measured alone (of several vehicles, or a capture
        with frames and latency)."""
        return self._filter_step(t) if self.n == 1 and self.capture.immediate else None

    def _filter_step(self, t: float) -> tuple[float, float]:
        """The velocity filter's step to a measurement at t: its T and a (the filter holds at T = 0)."""
        last = self._t
        hold = last is None or t <= last
        dt = 0.0 if last is None or hold else float(t - last)
        return dt, 0.0 if hold else math.exp(-self.cutoff * dt)

    def measure(self, t: float, quad: Quadrotors) -> Measurement:
        """The measurement of every vehicle of ``quad`` at time t."""
        n = self.n
        x = _kernel_array(quad.x, (n, STATE_SIZE))
        e = self._noise()
        dt, a = self._filter_step(t)
        out = np.empty((4, n, 3))
        _measure(x, _kernel_array(quad.mass.com_m, (n, 3)), e, out)
        if not self.capture.immediate:
            out[0] = self._delivered(t, out[0])
        _velocity(self._last, self._vel, a, dt, out)
        self._t = t
        return Measurement(t_s=t, pos_enu_m=out[0], vel_enu_mps=out[1], euler_rad=out[2], rates_rps=out[3])


class SensorRows:
    """One-vehicle sensors of one :meth:`Sensors.batch_key` measured together, tick after
    tick (a host's quadrotors in a world's lockstep: :func:`sitl.vehicle_quad.step_each`):
    their velocity filters are rows of two arrays that one kernel call updates in place;
    each keeps its own noise stream. The same numbers as each measuring alone."""

    def __init__(self, sensors: Sequence[Sensors]) -> None:
        self.sensors = list(sensors)
        self._stacked: np.ndarray | None = None  #: the sensors' noise blocks side by side (BLOCK, k, 9)...
        self._blocks: list[np.ndarray] = []  #: ...stacked from these (:meth:`_noise`)
        self.last = np.concatenate([s._last for s in self.sensors])
        self.vel = np.concatenate([s._vel for s in self.sensors])
        for row, s in enumerate(self.sensors):
            s._last, s._vel = self.last[row:row + 1], self.vel[row:row + 1]

    def measure(self, t: float, x: np.ndarray, com: np.ndarray) -> np.ndarray:
        """What each sensor sees at t of a vehicle of state ``x[i]`` (k, 16) and centre of
        mass ``com[i]`` (k, 3): the measurement rows (4, k, 3), positions, velocities, Euler
        angles, body rates."""
        dt, a = self.sensors[0]._filter_step(t)
        out = np.empty((4, len(self.sensors), 3))
        _measure(x, com, self._noise(), out)
        _velocity(self.last, self.vel, a, dt, out)
        for s in self.sensors:
            s._t = t
        return out

    def _noise(self) -> np.ndarray:
        """Each sensor's next noise sample (:meth:`Sensors._noise`), rows (k, 9): while their
        blocks are as far used (sensors measured together since the last draw), a row of the
        blocks stacked side by side once a draw, not k rows joined every tick."""
        sensors, stacked = self.sensors, self._stacked
        at = sensors[0]._next
        if stacked is not None and at < len(stacked) and all(
                s._block is block and s._next == at for s, block in zip(sensors, self._blocks)):
            for s in sensors:
                s._next = at + 1
            return stacked[at]
        rows = np.concatenate([s._noise() for s in sensors])  # (each drawing its next block when it needs one)
        lead = sensors[0]
        if all(s._rngs and s._next == lead._next and len(s._block) == len(lead._block) for s in sensors):
            self._blocks = [s._block for s in sensors]
            self._stacked = np.concatenate(self._blocks, axis=1)
        else:
            self._stacked = None
        return rows
