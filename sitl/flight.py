"""The Qball-X4 autopilot's flight controllers, batched over vehicles, run at 200 Hz
(Section 6.4.1): the LQR inner–outer loop (Section 5.3.2, Fig. 5.2) or the integral
sliding mode controller (Section 6.2, Fig. 6.1) along x and y, the altitude PID and the
yaw PD of Fig. 5.2, and the mixer to four PWM duties.

Each horizontal axis is the five-state chain X = [x, ẋ, θ, θ̇, p] of (5.15) (y: [y, ẏ, φ,
φ̇, q]; the thesis's p, q are the actuator states of the pitch and roll motor pairs, not
the body rates). The outer loop, LQR on [x, ẋ] with input θ (B_x = [0, g]ᵀ; B_y = [0, −g]ᵀ),
gives θ_d = −K_o [x − x_d, ẋ], limited to ±``MAX_TILT_RAD``; the inner loop, LQR on
[θ, θ̇, p] with input u_θ (B_θ = [0, 0, ω]ᵀ), gives u_o = −K_i [θ − θ_d, θ̇, p] (5.14a).
Horizontal errors are taken in the heading frame (yaw ψ), which is the arena frame at
ψ = 0 as in the thesis.

The actuator state p is not measured. Both controllers reconstruct it from the measured
angular acceleration, p̂ = I_YY θ̈ / (2 K_m l) (θ̈ a filtered derivative of the Euler rate
θ̇ = T_BE ω_gyro): a constant torque offset τ_d, which is what a payload's displaced centre
of mass mostly produces, then shows as p̂ = p + τ_d / (2 K_m l) and enters p̂'s dynamics
through B, i.e. it is matched. Simulating p from the command instead (ṗ = ω (u − p))
would leave the ISMC's σ ≡ 0 under any disturbance and reduce it to the LQR. So the LQR
and the ISMC see the same p̂ and differ only by the ISMC's u_n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import control
import numpy as np

from mission.linear_agents import G_MPS2, QballX4, quad_axis
from sitl.quadrotor import (
    DUTY_MIN,
    INPUT_MAX,
    Measurement,
    columns,
    euler_rates,
    euler_trig,
    ops_for,
    stack,
)

CONTROL_RATE_HZ = 200.0
MAX_TILT_RAD = 0.3  #: limit on θ_d and φ_d

#: Outer loop [x − x_d, ẋ] → θ_d: a 1.08 m step asks for θ_d = 0.27 rad, inside the tilt
#: limit; poles −1.41 ± 0.69j rad/s, a 1 m move across the 3 m arena settles in about 3 s.
OUTER_Q = np.diag([1.0, 0.5])
OUTER_R = np.array([[16.0]])
#: Inner loop [θ − θ_d, θ̇, p] → u_θ, Bryson's rule: 0.05 rad of attitude error is worth a
#: pair differential of 0.01 (a fifth of the motors' range); poles −9.1 ± 12.7j, −19.6 rad/s,
#: about ten times the outer loop's.
INNER_Q = np.diag([400.0, 0.0, 0.0])
INNER_R = np.array([[1e4]])
#: ISMC (6.7): ρ bounds the matched disturbance it can cancel, in u units (a payload's
#: torque offset of 0.23 N·m is 0.005); δ is the thesis's. ρ/δ = 100 s⁻¹ is the
#: boundary-layer gain of σ.
ISMC_RHO = 0.01
ISMC_DELTA = 1e-4
#: Cutoff of the filtered derivative of θ̇, φ̇ that gives θ̈, φ̈ and so p̂, rad/s.
ANGULAR_ACCEL_CUTOFF_RPS = 60.0
#: Altitude PID poles at s = −λ (triple) and yaw PD poles at s = −λ (double), rad/s.
ALTITUDE_POLE_RPS = 2.5
YAW_POLE_RPS = 3.0
ALTITUDE_INTEGRAL_LIMIT = 0.01  #: |k_i ∫e| in u units, about a third of hover
CLIMB_RATE_MPS = 0.3  #: the altitude reference moves at most this fast up...
DESCENT_RATE_MPS = 0.3  #: ...and down
TOUCHDOWN_Z_M = 0.02  #: below this a landing vehicle is down and its motors go idle
LANDING_TARGET_Z_M = -0.5  #: where a landing vehicle's altitude reference heads

IDLE, FLY, LAND = 0, 1, 2  #: setpoint modes: motors at 5 %, fly to the setpoint, land


@dataclass(frozen=True)
class AxisGains:
    """The inner–outer LQR of one horizontal axis, from ``control.lqr``."""

    a: np.ndarray  #: A_2 (x) or Ā_2 (y) of (5.15)
    b: np.ndarray  #: B_2 = [0, 0, 0, 0, ω]ᵀ
    outer: np.ndarray  #: K_o (2,): θ_d = −K_o [x − x_d, ẋ]
    inner: np.ndarray  #: K_i (3,): u_o = −K_i [θ − θ_d, θ̇, p]

    @property
    def composite(self) -> np.ndarray:
        """F (5,) with u_o = −F (X − [x_d, 0, 0, 0, 0]) when θ_d is not limited."""
        ki = self.inner
        return np.concatenate([ki[0] * self.outer, ki])

    @property
    def closed_loop(self) -> np.ndarray:
        """A_2 − B_2 F, the cascade on the linear model (5.15)."""
        return self.a - self.b @ self.composite[None, :]


@lru_cache(maxsize=None)
def axis_gains(axis: str, params: QballX4 = QballX4()) -> AxisGains:
    """LQR gains of the outer (A_x, B_x) and inner (A_θ, B_θ) loops of (5.14) along ``x`` or ``y``."""
    model = quad_axis(axis, params)
    a, b = model.a, model.b
    outer, _, _ = control.lqr(a[:2, :2], a[:2, 2:3], OUTER_Q, OUTER_R)
    inner, _, _ = control.lqr(a[2:, 2:], b[2:], INNER_Q, INNER_R)
    return AxisGains(a, b, np.asarray(outer, float).ravel(), np.asarray(inner, float).ravel())


@dataclass(frozen=True)
class PidGains:
    """Altitude PID and yaw PD gains (Fig. 5.2), in u units per m, m·s, m/s, rad, rad/s."""

    kp_z: float
    ki_z: float
    kd_z: float
    kp_yaw: float
    kd_yaw: float


def pid_gains(params: QballX4 = QballX4()) -> PidGains:
    """Pole placement on z̈ = (4 K_m / m) u_th (5.14c) and ψ̈ = (2 K_n / I_ZZ) u_ψ (5.13),
    the motor lag (15 rad/s) left out: (s + λ)³ for the PID, (s + λ)² for the PD."""
    bz = 4.0 * params.thrust_gain_n / params.mass_kg
    by = 2.0 * params.yaw_gain_nm / params.izz_kgm2
    lz, ly = ALTITUDE_POLE_RPS, YAW_POLE_RPS
    return PidGains(3.0 * lz**2 / bz, lz**3 / bz, 3.0 * lz / bz, ly**2 / by, 2.0 * ly / by)


@dataclass(frozen=True)
class Setpoint:
    """What each vehicle is asked to do: a position (ENU, m), a yaw (rad) and a mode.

    FLY goes to the position (the altitude reference moving at most at the climb and
    descent rates, so taking off is FLY from the ground); LAND holds x, y and descends
    until the vehicle is down, then idles; IDLE keeps the motors at 5 % duty."""

    pos_enu_m: Any  #: (3,) for every vehicle or (n, 3)
    yaw_rad: Any = 0.0  #: a float or (n,)
    mode: Any = FLY  #: IDLE, FLY or LAND, or (n,) of them


def _per_vehicle(v: Any, n: int) -> Any:
    """A per-vehicle value as a float/int for one vehicle, else as an (n,) array."""
    if n == 1:
        return v if isinstance(v, (int, float)) else np.asarray(v).reshape(-1)[0].item()
    return np.broadcast_to(np.asarray(v), (n,))


@dataclass
class FlightState:
    """What a :class:`FlightController` keeps between updates (per-vehicle components)."""

    t_s: float | None = None
    landed: Any = False  #: a LAND has touched down
    z_ref: Any = 0.0  #: rate-limited altitude reference, m
    alt_integral: Any = 0.0  #: ∫(z_ref − z) dt, m·s
    euler_rates: Any = (0.0, 0.0)  #: last θ̇, φ̇, rad/s
    angular_accel: Any = (0.0, 0.0)  #: filtered θ̈, φ̈, rad/s²
    p_hat: Any = (0.0, 0.0)  #: last p̂ (pitch pair), q̂ (roll pair)
    p_hat0: Any = (0.0, 0.0)  #: p̂ at σ's start, for −G X_e(0) of (6.2)
    nominal: Any = (0.0, 0.0)  #: last u_o of each axis, as applied
    integral: Any = (0.0, 0.0)  #: G ∫(A X_e + B u_o) dτ of (6.2), per axis
    sigma: Any = (0.0, 0.0)  #: σ_x, σ_y of (6.2)
    attitude_ref: Any = (0.0, 0.0)  #: θ_d, φ_d of the last update


class FlightController:
    """The flight controllers of n vehicles: ``update(t, measurement, setpoint)`` → duties (n, 4).

    ``law`` is ``"lqr"`` (u_θ = u_o) or ``"ismc"``: u_θ = u_o + u_n of (6.3), (6.7), with
    σ = G X_e(t) − G X_e(0) − G ∫(A_X X_e + B_X u_o) dτ (6.2), X_e = X − X̄,
    X̄ = [x_d, 0, θ_d, 0, 0]ᵀ and u_o = −[0, 0, K_i] X_e (the inner–outer LQR law written in
    the same error coordinates), u_n = −ρ (G B_X)⁻¹ σ / (‖σ‖ + δ). With G = (BᵀB)⁻¹Bᵀ only
    the actuator row survives: σ = (p̂ − p̂(0))/ω − ∫(u_o − p̂) dτ, and the integral is taken
    exactly for the input held over each sample. σ starts when the vehicle leaves the
    floor (the floor's reaction is no disturbance to reject).

    The mixer of (5.13) puts u_th on every motor, ±u_θ on motors 3/1, ±u_φ on 2/4 and
    ±u_ψ/2 by spin (+ on the clockwise 1 and 3). When the motors' 0–0.05 range runs short
    the collective thrust keeps priority, then yaw, and u_θ, u_φ get what is left; the
    integral of σ then takes u_o as applied (the applied pair input less u_n), so that
    saturation is not mistaken for a disturbance.
    """

    def __init__(self, n: int = 1, law: str = "lqr", params: QballX4 = QballX4(),
                 rho: float = ISMC_RHO, delta: float = ISMC_DELTA) -> None:
        if law not in ("lqr", "ismc"):
            raise ValueError("law is 'lqr' or 'ismc'")
        self.n, self.law, self.params, self.rho, self.delta = n, law, params, rho, delta
        self.ops = ops_for(n)
        self.gains = (axis_gains("x", params), axis_gains("y", params))
        self.pid = pid_gains(params)
        self.state = FlightState()
        two_kml = 2.0 * params.thrust_gain_n * params.arm_m
        self._p_per_accel = (params.iyy_kgm2 / two_kml, params.ixx_kgm2 / two_kml)
        self._hover_u = params.mass_kg * G_MPS2 / (4.0 * params.thrust_gain_n)

    def update(self, t: float, meas: Measurement, sp: Setpoint) -> np.ndarray:
        """The duties (n, 4) for the measurement at time t and the setpoint."""
        ops, st, n, pid = self.ops, self.state, self.n, self.pid
        where, clip = ops.where, ops.clip
        x, y, z = columns(meas.pos_enu_m)
        vx, vy, vz = columns(meas.vel_enu_mps)
        phi, th, psi = columns(meas.euler_rad)
        p, q, r = columns(meas.rates_rps)
        target_pos = np.asarray(sp.pos_enu_m, dtype=float)
        xd, yd, zd = columns(target_pos.reshape(1, 3) if n == 1 else np.broadcast_to(target_pos, (n, 3)))
        yaw_d, mode = _per_vehicle(sp.yaw_rad, n), _per_vehicle(sp.mode, n)
        first = st.t_s is None
        dt = 1.0 / CONTROL_RATE_HZ if first or t <= st.t_s else t - st.t_s

        landed = (mode == LAND) & (st.landed | (z < TOUCHDOWN_Z_M))
        idle = (mode == IDLE) | landed
        sf, cf, s_th, c_th, s_psi, c_psi = euler_trig(phi, th, psi, ops)
        dphi, dth, dpsi = euler_rates(sf, cf, s_th, c_th, p, q, r)

        # altitude PID on a rate-limited reference, thrust tilted by φ, θ (5.16)
        target = where(mode == LAND, LANDING_TARGET_Z_M, zd)
        z_ref0 = where(idle | first, z, st.z_ref)
        z_ref = z_ref0 + clip(target - z_ref0, -DESCENT_RATE_MPS * dt, CLIMB_RATE_MPS * dt)
        ez = z_ref - z
        limit = ALTITUDE_INTEGRAL_LIMIT / pid.ki_z
        alt_integral = where(idle, 0.0, clip(st.alt_integral + ez * dt, -limit, limit))
        u_th = (self._hover_u + pid.kp_z * ez + pid.ki_z * alt_integral
                + pid.kd_z * ((z_ref - z_ref0) / dt - vz)) / (cf * c_th)

        # outer loops in the heading frame: θ_d from forward, φ_d from left
        ex, ey = x - xd, y - yd
        e_fwd, e_left = c_psi * ex + s_psi * ey, c_psi * ey - s_psi * ex
        v_fwd, v_left = c_psi * vx + s_psi * vy, c_psi * vy - s_psi * vx
        gx, gy = self.gains
        theta_d = clip(-(gx.outer[0] * e_fwd + gx.outer[1] * v_fwd), -MAX_TILT_RAD, MAX_TILT_RAD)
        phi_d = clip(-(gy.outer[0] * e_left + gy.outer[1] * v_left), -MAX_TILT_RAD, MAX_TILT_RAD)

        # p̂ from the filtered angular acceleration
        a = math.exp(-ANGULAR_ACCEL_CUTOFF_RPS * dt)
        rates_prev = (dth, dphi) if first else st.euler_rates
        accel = [ai * a + (1.0 - a) * (now - last) / dt
                 for ai, now, last in zip(st.angular_accel, (dth, dphi), rates_prev)]
        p_hat = [k * acc for k, acc in zip(self._p_per_accel, accel)]

        # the mixer's room (5.13): thrust first, then yaw, then the pitch and roll pairs
        u_th = clip(u_th, 0.0, INPUT_MAX)
        margin = 0.5 * INPUT_MAX - ops.abs(u_th - 0.5 * INPUT_MAX)
        e_yaw = (yaw_d - psi + math.pi) % (2.0 * math.pi) - math.pi
        half_u_psi = clip(0.5 * (pid.kp_yaw * e_yaw - pid.kd_yaw * dpsi), -0.5 * margin, 0.5 * margin)
        room = margin - ops.abs(half_u_psi)

        # inner loops and the sliding variable (6.2), per axis
        w = self.params.actuator_bandwidth_rps
        hold = (1.0 - math.exp(-w * dt)) / w  # ∫ of e^{−ω(t_k − τ)} over one held sample
        restart = idle | (z < TOUCHDOWN_Z_M) | first
        ismc = self.law == "ismc"
        u_pair, nominal, integral, sigma, p_hat0 = [], [], [], [], []
        for g, att, att_d, rate, ph, ph_prev, ph0, uo_prev, s_int in zip(
                self.gains, (th, phi), (theta_d, phi_d), (dth, dphi), p_hat,
                st.p_hat, st.p_hat0, st.nominal, st.integral):
            ki = g.inner
            uo = -(ki[0] * (att - att_d) + ki[1] * rate + ki[2] * ph)
            s_int = where(restart, 0.0, s_int + hold * (uo_prev - ph_prev))
            ph0 = where(restart, ph, ph0)
            sig = (ph - ph0) / w - s_int
            un = -self.rho * sig / (ops.abs(sig) + self.delta) if ismc else 0.0  # (G B_X)⁻¹ = 1
            u = clip(uo + un, -room, room)
            u_pair.append(u)
            nominal.append(u - un)  # u_o as applied: saturation is no disturbance to σ
            integral.append(s_int)
            sigma.append(sig)
            p_hat0.append(ph0)
        u_theta, u_phi = u_pair
        motors = (u_th - u_theta + half_u_psi, u_th + u_phi - half_u_psi,
                  u_th + u_theta + half_u_psi, u_th - u_phi - half_u_psi)
        duty = [where(idle, DUTY_MIN, DUTY_MIN + u) for u in motors]

        st.t_s, st.landed, st.z_ref, st.alt_integral = t, landed, z_ref, alt_integral
        st.euler_rates, st.angular_accel, st.p_hat, st.p_hat0 = (dth, dphi), accel, p_hat, p_hat0
        st.nominal, st.integral, st.sigma, st.attitude_ref = nominal, integral, sigma, (theta_d, phi_d)
        return stack(duty, n)
