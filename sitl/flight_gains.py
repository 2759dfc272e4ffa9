"""The design of the Qball-X4 flight controller's gains (:mod:`sitl.flight`): the
inner–outer LQR of each horizontal axis (Section 5.3.2, (5.14)–(5.15)) and the ISMC's
nominal law on it (Section 6.2), the altitude PID and yaw PD by pole placement (Fig. 5.2),
from the weights and poles a vehicle's parameters give (:class:`Tuning`), and the limits
the position and altitude loops keep to (:class:`Limits`)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Generic, TypeVar

import numpy as np

from mission.maths.linear_agents import (
    INNER_Q,
    INNER_R,
    OUTER_Q,
    OUTER_R,
    QballX4,
    cascade_gains,
    error_coordinates,
    ismc_nominal_gain,
    quad_axis,
)
from mission.vocabulary import Controller

MAX_TILT_RAD = 0.3  #: the Qball-X4's limit on θ_d and φ_d from the position loops
#: Altitude PID poles at s = −λ (triple) and yaw PD poles at s = −λ (double), rad/s.
ALTITUDE_POLE_RPS = 2.5
YAW_POLE_RPS = 3.0
CLIMB_RATE_MPS = 0.3  #: the Qball-X4's altitude reference moves at most this fast up...
DESCENT_RATE_MPS = 0.3  #: ...and down


@dataclass(frozen=True)
class AxisGains:
    """The gains of one horizontal axis (:func:`mission.maths.linear_agents.lqr_gain`): the
    inner–outer LQR, and the ISMC's nominal law on the same outer loop."""

    a: np.ndarray  #: A_2 (x) or Ā_2 (y) of (5.15)
    b: np.ndarray  #: B_2 = [0, 0, 0, 0, ω]ᵀ
    outer: np.ndarray  #: K_o (2,): θ_d = −K_o [x − x_d, ẋ]
    inner: np.ndarray  #: K_i (3,): the LQR's u_o = −K_i [θ − θ_d, θ̇, p]
    nominal: np.ndarray  #: F (5,): the ISMC's u_o = −F X_e (6.3), :func:`mission.maths.linear_agents.ismc_nominal_gain`

    def feedback(self, law: Controller) -> np.ndarray:
        """The gain (5,) on X_e = X − [x_d, 0, θ_d, 0, 0] of ``law``'s u_o: [0, 0, K_i] or F."""
        return np.concatenate([[0.0, 0.0], self.inner]) if law == Controller.LQR else self.nominal

    def composite(self, law: Controller = Controller.LQR) -> np.ndarray:
        """The gain (5,) on X − [x_d, 0, 0, 0, 0] of ``law``'s u_o when θ_d is not limited."""
        return self.feedback(law) @ error_coordinates(self.outer)

    def closed_loop(self, law: Controller = Controller.LQR) -> np.ndarray:
        """A_2 − B_2 F of ``law``'s u_o on the linear model (5.15)."""
        return self.a - self.b @ self.composite(law)[None, :]


@dataclass(frozen=True)
class Limits:
    """How far the position and altitude loops may ask of an airframe: PX4's
    MPC_TILTMAX_AIR, MPC_Z_VEL_MAX_UP, MPC_Z_VEL_MAX_DN, and MPC_LAND_SPEED below
    MPC_LAND_ALT1 (a landing descends at the descent rate above it). The defaults are the
    Qball-X4's, which lands at its one descent rate."""

    tilt_rad: float = MAX_TILT_RAD  #: |θ_d|, |φ_d| from the position loops
    climb_mps: float = CLIMB_RATE_MPS  #: the altitude reference's fastest rise
    descent_mps: float = DESCENT_RATE_MPS  #: ...and fall
    land_speed_mps: float = DESCENT_RATE_MPS  #: a landing's descent below ``land_slow_m``
    land_slow_m: float = 0.0  #: above home, m
    thrust_min: float = 0.0  #: the collective thrust's range in flight, fractions of the motors' (MPC_THR_MIN)
    thrust_max: float = 1.0  #: ... (MPC_THR_MAX)
    #: the mixer serves the pitch and roll pairs before the collective thrust, yaw gets what is
    #: left (as PX4's desaturation does): a tilt that would saturate a motor is still corrected,
    #: at the cost of height; False: thrust, yaw, then the pairs (which loses the attitude)
    attitude_first: bool = True
    #: PX4's way with the tilt, not the Qball-X4's: limited in whichever direction (not θ_d and
    #: φ_d each), the ISMC's x − x_d and ẋ terms scaled with it
    tilt_in_norm: bool = False


@dataclass(frozen=True)
class Tuning:
    """The weights and poles the flight controller's gains are designed from (the vehicle's
    parameters); the defaults are the module's constants."""

    outer_q_pos: float = float(OUTER_Q[0, 0])  #: weight on x − x_d, 1/m²
    outer_q_vel: float = float(OUTER_Q[1, 1])  #: weight on ẋ, s²/m²
    outer_r: float = float(OUTER_R[0, 0])  #: weight on θ_d, 1/rad²
    inner_q_angle: float = float(INNER_Q[0, 0])  #: weight on θ − θ_d, 1/rad²
    inner_r: float = float(INNER_R[0, 0])  #: weight on the pair input u_θ
    altitude_pole_rps: float = ALTITUDE_POLE_RPS
    yaw_pole_rps: float = YAW_POLE_RPS


@cache
def axis_gains(axis: str, params: QballX4 = QballX4(), tuning: Tuning = Tuning()) -> AxisGains:
    """LQR gains of the outer (A_x, B_x) and inner (A_θ, B_θ) loops of (5.14) along ``x`` or ``y``."""
    model = quad_axis(axis, params)
    a, b = model.a, model.b
    outer_q, inner_q = np.diag([tuning.outer_q_pos, tuning.outer_q_vel]), np.diag([tuning.inner_q_angle, 0.0, 0.0])
    outer_r, inner_r = np.array([[tuning.outer_r]]), np.array([[tuning.inner_r]])
    outer, inner = cascade_gains(a, b, outer_q, outer_r, inner_q, inner_r)
    nominal = ismc_nominal_gain(a, b, outer, np.block([[outer_q, np.zeros((2, 3))], [np.zeros((3, 2)), inner_q]]),
                                inner_r)
    return AxisGains(a, b, outer, inner, nominal)


@dataclass(frozen=True)
class PidGains:
    """Altitude PID and yaw PD gains (Fig. 5.2), in u units per m, m·s, m/s, rad, rad/s."""

    kp_z: float
    ki_z: float
    kd_z: float
    kp_yaw: float
    kd_yaw: float


def pid_gains(params: QballX4 = QballX4(), tuning: Tuning = Tuning()) -> PidGains:
    """Pole placement on z̈ = (4 K_m / m) u_th (5.14c) and ψ̈ = (2 K_n / I_ZZ) u_ψ (5.13),
    the motor lag (15 rad/s) left out: (s + λ)³ for the PID, (s + λ)² for the PD."""
    bz = 4.0 * params.thrust_gain_n / params.mass_kg
    by = 2.0 * params.yaw_gain_nm / params.izz_kgm2
    lz, ly = tuning.altitude_pole_rps, tuning.yaw_pole_rps
    return PidGains(3.0 * lz**2 / bz, lz**3 / bz, 3.0 * lz / bz, ly**2 / by, 2.0 * ly / by)


T = TypeVar("T")


class Constant(Generic[T]):
    """An attribute of a :class:`sitl.flight.FlightController` that its kernel's constants
    are made of: setting it has them made again (``_c_key`` None), so that a tick need not
    look whether one was replaced."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.slot = "_" + name

    def __get__(self, fc: object, owner: object = None) -> T:
        return self if fc is None else fc.__dict__[self.slot]  # type: ignore[return-value]

    def __set__(self, fc: object, value: T) -> None:
        fc.__dict__[self.slot], fc.__dict__["_c_key"] = value, None
