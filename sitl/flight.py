"""The Qball-X4 autopilot's flight controllers, batched over vehicles, run at 200 Hz
(Section 6.4.1): the LQR inner–outer loop (Section 5.3.2, Fig. 5.2) or the integral
sliding mode controller (Section 6.2, Fig. 6.1) along x and y, the altitude PID and the
yaw PD of Fig. 5.2, and the mixer to four PWM duties.

Each horizontal axis is the five-state chain X = [x, ẋ, θ, θ̇, p] of (5.15) (y: [y, ẏ, φ,
φ̇, q]; the thesis's p, q are the actuator states of the pitch and roll motor pairs, not
the body rates). The outer loop, LQR on [x, ẋ] with input θ (B_x = [0, g]ᵀ; B_y = [0, −g]ᵀ),
gives θ_d = −K_o [x − x_d, ẋ], limited to ±``MAX_TILT_RAD`` (an airframe's
``Limits.tilt_rad``, in norm with ``Limits.tilt_in_norm``); the inner loop, LQR on
[θ, θ̇, p] with input u_θ (B_θ = [0, 0, ω]ᵀ), gives u_o = −K_i [θ − θ_d, θ̇, p] (5.14a).
Horizontal errors are taken in the heading frame (yaw ψ), which is the arena frame at
ψ = 0 as in the thesis. The gains, limits and tunings are designed in :mod:`sitl.flight_gains`.

The actuator state p is not measured. Both controllers reconstruct it from the measured
angular acceleration, p̂ = I_YY θ̈ / (2 K_m l) (θ̈ a filtered derivative of the Euler rate
θ̇ = T_BE ω_gyro): a constant torque offset τ_d, which is what a payload's displaced centre
of mass mostly produces, then shows as p̂ = p + τ_d / (2 K_m l) and enters p̂'s dynamics
through B, i.e. it is matched. Simulating p from the command instead (ṗ = ω (u − p))
would leave the ISMC's σ ≡ 0 under any disturbance and reduce it to its nominal law. So
the LQR and the ISMC see the same p̂; they differ by the ISMC's nominal law u_o = −F X_e,
which also feeds x − x_d and ẋ to the inner loop (Fig. 6.1), and by its u_n.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np
import numpy.typing as npt

from mission.maths.linear_agents import G_MPS2, QballX4
from mission.vocabulary import Controller
from sitl.flight_gains import AxisGains, Constant, Limits, PidGains, Tuning, axis_gains, pid_gains
from sitl.quadrotor import DUTY_MIN, INPUT_MAX, _kernel_array
from sitl.quadrotor_frames import _clip_float, euler_rates, ops_for
from sitl.quadrotor_sensors import Measurement

CONTROL_RATE_HZ = 200.0
#: limit on an attitude a client asks for directly (ATTITUDE mode): PX4's default
#: MPC_MAN_TILT_MAX, 35°. The Qball-X4's inner loop is designed on the linear model
#: about hover and holds such tilts, but no more was flown in the lab.
MAX_ATTITUDE_TILT_RAD = math.radians(35.0)

#: ISMC (6.7): ρ bounds the matched disturbance it can cancel, in u units (a payload's
#: torque offset of 0.23 N·m is 0.005); δ is the thesis's. ρ/δ = 100 s⁻¹ is the
#: boundary-layer gain of σ.
ISMC_RHO = 0.01
ISMC_DELTA = 1e-4
#: Cutoff of the filtered derivative of θ̇, φ̇ that gives θ̈, φ̈ and so p̂, rad/s.
ANGULAR_ACCEL_CUTOFF_RPS = 60.0
ALTITUDE_INTEGRAL_LIMIT = 0.01  #: |k_i ∫e| in u units, about a third of hover
TOUCHDOWN_Z_M = 0.02  #: below this a landing vehicle is down and its motors go idle
LANDING_TARGET_Z_M = -0.5  #: where a landing vehicle's altitude reference heads

#: setpoint modes: motors at 5 %, fly to the setpoint, land, hold an attitude and thrust
IDLE, FLY, LAND, ATTITUDE = 0, 1, 2, 3
NONE3 = (0.0, 0.0, 0.0)  #: a Setpoint's unused three-vector (the controller skips converting it)


class Setpoint(NamedTuple):
    """What each vehicle is asked to do: a position (ENU, m), a yaw (rad) and a mode (a
    named tuple: a vehicle makes one at every control tick).

    FLY goes to the position (the altitude reference moving at most at the climb and
    descent rates, so taking off is FLY from the ground); LAND holds x, y and descends
    until the vehicle is down, then idles; IDLE keeps the motors at 5 % duty. ATTITUDE
    ignores the position: the inner loops track ``attitude``'s roll φ_d and pitch θ_d
    (FLU, rad, limited to ±``MAX_ATTITUDE_TILT_RAD``) and every motor gets the collective
    input ``attitude[2]`` × 0.05 (a thrust fraction 0–1, as MAVLink's SET_ATTITUDE_TARGET
    has it; hover is m g / (4 K_m) / 0.05 ≈ 0.57), with no altitude loop."""

    pos_enu_m: npt.ArrayLike  #: (3,) for every vehicle or (n, 3)
    yaw_rad: npt.ArrayLike = 0.0  #: a float or (n,)
    mode: npt.ArrayLike = FLY  #: IDLE, FLY, LAND or ATTITUDE, or (n,) of them
    attitude: npt.ArrayLike = NONE3  #: (φ_d, θ_d, thrust fraction) for ATTITUDE, (3,) or (n, 3)
    #: how the position moves, horizontally (ENU; z unused), (3,) or (n, 3) each: FLY's outer
    #: loops then act on ẋ − ẋ_d and add ẍ_d / g to θ_d (−ÿ_d / g to φ_d, (5.15)), so a
    #: moving setpoint (an orbit) is tracked without lag
    velocity: npt.ArrayLike = NONE3  #: ẋ_d, m/s
    acceleration: npt.ArrayLike = NONE3  #: ẍ_d, m/s²
    yaw_rate: npt.ArrayLike = 0.0  #: ψ̇_d, rad/s, a float or (n,): the yaw PD damps ψ̇ − ψ̇_d


#: one component of the flight state: a float for one vehicle, an (n,) array for a fleet
PerVehicle = float | np.ndarray


@dataclass
class FlightState:
    """What a :class:`FlightController` keeps between updates (per-vehicle components; the
    pairs are (pitch/θ axis, roll/φ axis))."""

    t_s: float | None = None
    landed: bool | np.ndarray = False  #: a LAND has touched down
    z_ref: PerVehicle = 0.0  #: rate-limited altitude reference, m
    alt_integral: PerVehicle = 0.0  #: ∫(z_ref − z) dt, m·s
    euler_rates: Sequence[PerVehicle] = (0.0, 0.0)  #: last θ̇, φ̇, rad/s
    angular_accel: Sequence[PerVehicle] = (0.0, 0.0)  #: filtered θ̈, φ̈, rad/s²
    p_hat: Sequence[PerVehicle] = (0.0, 0.0)  #: last p̂ (pitch pair), q̂ (roll pair)
    p_hat0: Sequence[PerVehicle] = (0.0, 0.0)  #: p̂ at σ's start, for −G X_e(0) of (6.2)
    nominal: Sequence[PerVehicle] = (0.0, 0.0)  #: last u_o of each axis, as applied
    integral: Sequence[PerVehicle] = (0.0, 0.0)  #: G ∫(A X_e + B u_o) dτ of (6.2), per axis
    sigma: Sequence[PerVehicle] = (0.0, 0.0)  #: σ_x, σ_y of (6.2)
    attitude_ref: Sequence[PerVehicle] = (0.0, 0.0)  #: θ_d, φ_d of the last update


# --- the controller kernel ----------------------------------------------------------
#
# One numba kernel runs the update of every vehicle, for one vehicle and for a fleet alike.
# It reads and writes the FlightState packed as rows (vehicles in columns): landed, z_ref,
# alt_integral, then two rows (pitch/θ axis, roll/φ axis) for each field of _PAIRED.

_PAIRED = ("euler_rates", "angular_accel", "p_hat", "p_hat0", "nominal", "integral", "sigma", "attitude_ref")
_TUPLES = ("euler_rates", "attitude_ref")  #: paired fields kept as tuples, the others as lists
_STATE_ROWS = 3 + 2 * len(_PAIRED)
_EULER_RATES, _ACCEL, _P_HAT, _P_HAT0, _NOMINAL, _INTEGRAL, _SIGMA, _ATT_REF = range(3, _STATE_ROWS, 2)

# Entries of the kernel's constants vector (FlightController._constants).
_HOVER_U = 0  #: m g / (4 K_m)
_KP_Z, _KI_Z, _KD_Z, _KP_YAW, _KD_YAW = 1, 2, 3, 4, 5  #: PidGains
_OUTER_X, _OUTER_Y = 6, 8  #: K_o (2) of each axis
_FEEDBACK_X, _FEEDBACK_Y = 10, 15  #: the law's gain (5) on X_e of each axis (AxisGains.feedback)
_P_PER_ACCEL = 20  #: p̂ per θ̈ and q̂ per φ̈ (2)
_OMEGA, _RHO, _DELTA, _ISMC = 22, 23, 24, 25  #: ω, ρ, δ, 1 for the ISMC law (else 0)
#: Limits
_TILT, _CLIMB, _DESCENT, _LAND_SPEED, _LAND_SLOW, _THR_MIN, _THR_MAX, _ATTITUDE_FIRST, _TILT_NORM = range(26, 35)
_GAINS_SIZE = 35


@numba.njit(cache=True)
def _axis(c, f, e, v, att, att_d, rate, ph, ph_prev, ph0, uo_prev, s_int, restart, room, hold):
    """The inner loop and the sliding variable (6.2) of one axis (the law's gain on X_e at
    ``f`` of the constants ``c``; X_e = [e, v, att − att_d, rate, p̂]): the pair input u,
    u_o as applied, ∫, σ and p̂(0)."""
    w = c[_OMEGA]
    uo = -(c[f] * e + c[f + 1] * v + c[f + 2] * (att - att_d) + c[f + 3] * rate + c[f + 4] * ph)
    s_int = 0.0 if restart else s_int + hold * (uo_prev - ph_prev)
    ph0 = ph if restart else ph0
    sig = (ph - ph0) / w - s_int
    un = -c[_RHO] * sig / (abs(sig) + c[_DELTA]) if c[_ISMC] != 0.0 else 0.0  # (G B_X)⁻¹ = 1
    u = _clip_float(uo + un, -room, room)
    return u, u - un, s_int, sig, ph0  # u_o as applied: saturation is no disturbance to σ


@numba.njit(cache=True)
def _update(pos, vel, euler, rates, target, yaw_d, mode, att, vel_d, acc_d, yaw_rate_d, prev, first, dt, c,
            state, duty):
    """One update of every vehicle (the algorithm of :class:`FlightController`): measured
    pos, vel, euler, rates (n, 3), setpoint positions (n, 3), yaws and modes (n,),
    attitudes, velocities and accelerations (n, 3), yaw rates (n,), the packed state ``prev`` (_STATE_ROWS, n) → the new
    ``state`` and the duties (n, 4)."""
    a = math.exp(-ANGULAR_ACCEL_CUTOFF_RPS * dt)
    w = c[_OMEGA]
    hold = (1.0 - math.exp(-w * dt)) / w  # ∫ of e^{−ω(t_k − τ)} over one held sample
    limit = ALTITUDE_INTEGRAL_LIMIT / c[_KI_Z]
    for i in range(pos.shape[0]):
        x, y, z = pos[i, 0], pos[i, 1], pos[i, 2]
        vx, vy, vz = vel[i, 0] - vel_d[i, 0], vel[i, 1] - vel_d[i, 1], vel[i, 2]
        phi, th, psi = euler[i, 0], euler[i, 1], euler[i, 2]
        p, q, r = rates[i, 0], rates[i, 1], rates[i, 2]
        m = mode[i]
        landed = m == LAND and (prev[0, i] != 0.0 or z < TOUCHDOWN_Z_M)
        idle = m == IDLE or landed
        sf, cf, s_th, c_th = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        s_psi, c_psi = math.sin(psi), math.cos(psi)
        dphi, dth, dpsi = euler_rates(sf, cf, s_th, c_th, p, q, r)

        if m == ATTITUDE:  # the client's attitude and thrust, no position or altitude loop
            z_ref, alt_integral = z, 0.0
            e_fwd, e_left, v_fwd, v_left = 0.0, 0.0, 0.0, 0.0
            u_th = _clip_float(att[i, 2], 0.0, 1.0) * INPUT_MAX
            phi_d = _clip_float(att[i, 0], -MAX_ATTITUDE_TILT_RAD, MAX_ATTITUDE_TILT_RAD)
            theta_d = _clip_float(att[i, 1], -MAX_ATTITUDE_TILT_RAD, MAX_ATTITUDE_TILT_RAD)
        else:
            # altitude PID on a rate-limited reference, thrust tilted by φ, θ (5.16)
            z_target = LANDING_TARGET_Z_M if m == LAND else target[i, 2]
            z_ref0 = z if idle or first else prev[1, i]
            down = c[_LAND_SPEED] if m == LAND and z_ref0 < c[_LAND_SLOW] else c[_DESCENT]
            z_ref = z_ref0 + _clip_float(z_target - z_ref0, -down * dt, c[_CLIMB] * dt)
            ez = z_ref - z
            alt_integral = 0.0 if idle else _clip_float(prev[2, i] + ez * dt, -limit, limit)
            u_th = (c[_HOVER_U] + c[_KP_Z] * ez + c[_KI_Z] * alt_integral
                    + c[_KD_Z] * ((z_ref - z_ref0) / dt - vz)) / (cf * c_th)

            # outer loops in the heading frame: θ_d from forward, φ_d from left
            ex, ey = x - target[i, 0], y - target[i, 1]
            e_fwd, e_left = c_psi * ex + s_psi * ey, c_psi * ey - s_psi * ex
            v_fwd, v_left = c_psi * vx + s_psi * vy, c_psi * vy - s_psi * vx
            a_fwd = (c_psi * acc_d[i, 0] + s_psi * acc_d[i, 1]) / G_MPS2
            a_left = (c_psi * acc_d[i, 1] - s_psi * acc_d[i, 0]) / G_MPS2
            theta_d = a_fwd - (c[_OUTER_X] * e_fwd + c[_OUTER_X + 1] * v_fwd)
            phi_d = -a_left - (c[_OUTER_Y] * e_left + c[_OUTER_Y + 1] * v_left)
            # PX4's way limits the tilt in whichever direction, the Qball-X4's each of θ_d, φ_d alone
            tilt = math.hypot(theta_d, phi_d) if c[_TILT_NORM] != 0.0 else max(abs(theta_d), abs(phi_d))
            if tilt > c[_TILT]:
                # the ISMC's nominal law also feeds x − x_d and ẋ to the inner loop (Fig. 6.1):
                # they are scaled with θ_d, φ_d, so that it asks for no more tilt than the limit
                if c[_TILT_NORM] != 0.0:
                    scale = c[_TILT] / tilt
                    theta_d, phi_d = theta_d * scale, phi_d * scale
                    e_fwd, e_left, v_fwd, v_left = e_fwd * scale, e_left * scale, v_fwd * scale, v_left * scale
                else:
                    theta_d = _clip_float(theta_d, -c[_TILT], c[_TILT])
                    phi_d = _clip_float(phi_d, -c[_TILT], c[_TILT])

        # p̂ from the filtered angular acceleration
        last_th = dth if first else prev[_EULER_RATES, i]
        last_phi = dphi if first else prev[_EULER_RATES + 1, i]
        accel_th = prev[_ACCEL, i] * a + (1.0 - a) * (dth - last_th) / dt
        accel_phi = prev[_ACCEL + 1, i] * a + (1.0 - a) * (dphi - last_phi) / dt
        ph_th, ph_phi = c[_P_PER_ACCEL] * accel_th, c[_P_PER_ACCEL + 1] * accel_phi

        # the mixer's room (5.13): attitude first, the pairs, then thrust, then yaw with what
        # is left; or thrust first, then yaw, then the pitch and roll pairs
        restart = idle or z < TOUCHDOWN_Z_M or first
        u_th = _clip_float(u_th, c[_THR_MIN] * INPUT_MAX, c[_THR_MAX] * INPUT_MAX)
        e_yaw = (yaw_d[i] - psi + math.pi) % (2.0 * math.pi) - math.pi
        u_psi = 0.5 * (c[_KP_YAW] * e_yaw - c[_KD_YAW] * (dpsi - yaw_rate_d[i]))
        first_pairs = c[_ATTITUDE_FIRST] != 0.0
        if first_pairs:
            room = 0.5 * INPUT_MAX
        else:
            margin = 0.5 * INPUT_MAX - abs(u_th - 0.5 * INPUT_MAX)
            half_u_psi = _clip_float(u_psi, -0.5 * margin, 0.5 * margin)
            room = margin - abs(half_u_psi)

        # inner loops and the sliding variable (6.2), per axis
        u_theta, nom_th, int_th, sig_th, ph0_th = _axis(
            c, _FEEDBACK_X, e_fwd, v_fwd, th, theta_d, dth, ph_th, prev[_P_HAT, i], prev[_P_HAT0, i],
            prev[_NOMINAL, i], prev[_INTEGRAL, i], restart, room, hold)
        u_phi, nom_phi, int_phi, sig_phi, ph0_phi = _axis(
            c, _FEEDBACK_Y, e_left, v_left, phi, phi_d, dphi, ph_phi, prev[_P_HAT + 1, i], prev[_P_HAT0 + 1, i],
            prev[_NOMINAL + 1, i], prev[_INTEGRAL + 1, i], restart, room, hold)
        if first_pairs:
            need = max(abs(u_theta), abs(u_phi))
            u_th = _clip_float(u_th, need, INPUT_MAX - need)
            left = min(u_th - need, INPUT_MAX - need - u_th)
            half_u_psi = _clip_float(u_psi, -left, left)
        motors = (u_th - u_theta + half_u_psi, u_th + u_phi - half_u_psi,
                  u_th + u_theta + half_u_psi, u_th - u_phi - half_u_psi)
        for k in range(4):
            duty[i, k] = DUTY_MIN if idle else DUTY_MIN + motors[k]

        new = (1.0 if landed else 0.0, z_ref, alt_integral, dth, dphi, accel_th, accel_phi, ph_th, ph_phi,
               ph0_th, ph0_phi, nom_th, nom_phi, int_th, int_phi, sig_th, sig_phi, theta_d, phi_d)
        for k in range(_STATE_ROWS):
            state[k, i] = new[k]


def _pack(st: FlightState, n: int) -> np.ndarray:
    """The fields of ``st`` (floats for one vehicle, (n,) arrays or floats for a fleet) as
    the packed state (_STATE_ROWS, n)."""
    values = [st.landed, st.z_ref, st.alt_integral]
    for name in _PAIRED:
        values.extend(getattr(st, name))
    try:
        packed = np.array(values, dtype=np.float64)
    except ValueError:  # arrays and floats mixed
        packed = np.empty((_STATE_ROWS, n))
        for k, v in enumerate(values):
            packed[k] = v
    return _kernel_array(packed.reshape(_STATE_ROWS, -1), (_STATE_ROWS, n))


def _per_vehicle(v: npt.ArrayLike, n: int, cols: int = 0) -> np.ndarray:
    """A setpoint's value for every vehicle as (n,) or (n, cols): for one vehicle the
    first value (or row) given, for a fleet broadcast."""
    if n == 1:  # the common cases, at every tick: a float, or a vehicle's (3,) position
        if not cols and isinstance(v, (float, int)):
            return np.array((v,), dtype=np.float64)
        if type(v) is np.ndarray and v.shape == (cols,):
            return _kernel_array(v.reshape(1, cols), (1, cols))
    a = np.asarray(v, dtype=np.float64)
    if n == 1:
        a = a.reshape(1, cols) if cols else a.reshape(-1)[:1]
    return _kernel_array(a, (n, cols) if cols else (n,))


class FlightController:
    """The flight controllers of n vehicles: ``update(t, measurement, setpoint)`` → duties (n, 4).

    ``law`` is ``"lqr"`` (u_θ = u_o) or ``"ismc"``: u_θ = u_o + u_n of (6.3), (6.7), with
    σ = G X_e(t) − G X_e(0) − G ∫(A_X X_e + B_X u_o) dτ (6.2), X_e = X − X̄,
    X̄ = [x_d, 0, θ_d, 0, 0]ᵀ and the nominal u_o = −F X_e with x_d in the inner loop (Fig.
    6.1; F of :func:`mission.maths.linear_agents.ismc_nominal_gain`), u_n = −ρ (G B_X)⁻¹ σ / (‖σ‖ + δ).
    The LQR law is u_o = −[0, 0, K_i] X_e, the inner–outer cascade in the same coordinates.
    With G = (BᵀB)⁻¹Bᵀ only the actuator row survives: σ = (p̂ − p̂(0))/ω − ∫(u_o − p̂) dτ,
    and the integral is taken exactly for the input held over each sample. σ starts when the vehicle leaves the
    floor (the floor's reaction is no disturbance to reject).

    The mixer of (5.13) puts u_th on every motor, ±u_θ on motors 3/1, ±u_φ on 2/4 and
    ±u_ψ/2 by spin (+ on the clockwise 1 and 3). When the motors' 0–0.05 range runs short
    the pitch and roll pairs keep priority, the collective thrust moves to make room for
    them and yaw gets what is left (``Limits.attitude_first``, PX4's order; the thesis does
    not say what its mixer did at the limits); the integral of σ takes u_o as applied (the
    applied pair input less u_n), so that saturation is not mistaken for a disturbance.

    The update is one numba kernel over the vehicles (compiled on first use, cached in
    ``__pycache__``); :attr:`state` holds floats for one vehicle and (n,) arrays for a
    fleet, fresh objects after every update (made when it is read: the kernel's packed
    state is what the next update starts from). A :attr:`state` set starts the
    controllers again from it.
    """

    law: Constant[Controller] = Constant()
    params: Constant[QballX4] = Constant()
    rho: Constant[float] = Constant()
    delta: Constant[float] = Constant()
    limits: Constant[Limits] = Constant()
    gains: Constant[tuple[AxisGains, AxisGains]] = Constant()  #: the x and y axes'
    pid: Constant[PidGains] = Constant()

    def __init__(self, n: int = 1, law: Controller = Controller.LQR, params: QballX4 = QballX4(),
                 rho: float = ISMC_RHO, delta: float = ISMC_DELTA, tuning: Tuning = Tuning(),
                 limits: Limits = Limits()) -> None:
        if law not in tuple(Controller):
            raise ValueError("law is 'lqr' or 'ismc'")
        self.n, self.law, self.params, self.rho, self.delta = n, law, params, rho, delta
        self.limits = limits
        self.ops = ops_for(n)
        self.retune(tuning)
        self._state = FlightState()
        #: the state the last update packed, and its time: the next update starts from it
        #: unless :attr:`state` was set (a fresh FlightState: a restart)
        self._packed: np.ndarray | None = None
        self._t_s: float | None = None
        self._unpacked: np.ndarray | None = None  #: the packed state :attr:`_state` was last written from
        self._c = np.empty(_GAINS_SIZE)  #: the constants, made from the attributes above...
        self._c_key: bytes | None = None  #: ...and their bytes (:meth:`batch_key`); None: to be made again
        self._zeros, self._zeros3 = np.zeros(n), np.zeros((n, 3))  #: what an unused setpoint field reads

    @property
    def state(self) -> FlightState:
        """What the controllers keep between updates (see the class docstring)."""
        packed, st = self._packed, self._state
        if packed is not None and packed is not self._unpacked:
            v = packed[:, 0].tolist() if self.n == 1 else list(packed)  # floats for one vehicle, else (n,)
            st.t_s, st.landed, st.z_ref, st.alt_integral = self._t_s, v[0] != 0.0, v[1], v[2]
            for name, k in zip(_PAIRED, range(3, _STATE_ROWS, 2)):
                setattr(st, name, tuple(v[k:k + 2]) if name in _TUPLES else v[k:k + 2])
            self._unpacked = packed
        return st

    @state.setter
    def state(self, state: FlightState) -> None:
        self._state, self._packed, self._unpacked = state, None, None

    @property
    def landed(self) -> bool | np.ndarray:
        """``state.landed`` without making the rest of the state: a LAND has touched down."""
        if self._packed is None:
            return self._state.landed
        return bool(self._packed[0, 0]) if self.n == 1 else self._packed[0] != 0.0

    @property
    def attitude_ref(self) -> tuple[PerVehicle, PerVehicle]:
        """``state.attitude_ref`` (θ_d, φ_d of the last update) without making the rest of
        the state (floats for one vehicle: the telemetry's ATTITUDE_TARGET)."""
        packed = self._packed
        if packed is not None and self.n == 1:
            return float(packed[_ATT_REF, 0]), float(packed[_ATT_REF + 1, 0])
        theta_d, phi_d = self.state.attitude_ref
        return (float(np.ravel(theta_d)[0]), float(np.ravel(phi_d)[0])) if self.n == 1 else (theta_d, phi_d)

    def _vector(self, v: npt.ArrayLike) -> np.ndarray:
        """A setpoint's (3,) or (n, 3) field for the kernel; the shared zeros when unused."""
        return self._zeros3 if v is NONE3 else _per_vehicle(v, self.n, 3)

    def retune(self, tuning: Tuning) -> None:
        """Redesign the gains from ``tuning`` (takes effect at the next update)."""
        self.tuning = tuning
        self.gains = (axis_gains("x", self.params, tuning), axis_gains("y", self.params, tuning))
        self.pid = pid_gains(self.params, tuning)

    def _constants(self) -> np.ndarray:
        """The gains and constants of :func:`_update` (made again once an attribute they come from was set)."""
        if self._c_key is None:
            gx, gy, pid = self.gains[0], self.gains[1], self.pid
            two_kml = 2.0 * self.params.thrust_gain_n * self.params.arm_m
            c = np.empty(_GAINS_SIZE)
            c[_HOVER_U] = self.params.mass_kg * G_MPS2 / (4.0 * self.params.thrust_gain_n)
            c[_KP_Z:_KP_YAW] = pid.kp_z, pid.ki_z, pid.kd_z
            c[_KP_YAW:_OUTER_X] = pid.kp_yaw, pid.kd_yaw
            c[_OUTER_X:_OUTER_Y], c[_OUTER_Y:_FEEDBACK_X] = gx.outer, gy.outer
            c[_FEEDBACK_X:_FEEDBACK_Y] = gx.feedback(self.law)
            c[_FEEDBACK_Y:_P_PER_ACCEL] = gy.feedback(self.law)
            c[_P_PER_ACCEL:_OMEGA] = self.params.iyy_kgm2 / two_kml, self.params.ixx_kgm2 / two_kml
            c[_OMEGA], c[_RHO], c[_DELTA] = self.params.actuator_bandwidth_rps, self.rho, self.delta
            c[_ISMC] = 1.0 if self.law == Controller.ISMC else 0.0
            lim = self.limits
            c[_TILT:_GAINS_SIZE] = (lim.tilt_rad, lim.climb_mps, lim.descent_mps, lim.land_speed_mps, lim.land_slow_m,
                                    lim.thrust_min, lim.thrust_max, 1.0 if lim.attitude_first else 0.0,
                                    1.0 if lim.tilt_in_norm else 0.0)
            self._c, self._c_key = c, c.tobytes()
        return self._c

    def update(self, t: float, meas: Measurement, sp: Setpoint) -> np.ndarray:
        """The duties (n, 4) for the measurement at time t and the setpoint."""
        first, dt = self._step_of(t)
        self._packed, duty = _run(self._inputs(meas, sp), self._previous(), first, dt, self._constants())
        self._t_s = t
        return duty

    def batch_key(self, t: float) -> tuple[bool, float, bytes] | None:
        """What controllers updated together at t share (:class:`sitl.flight_rows.FlightRows`): the step and
        the gains and limits; None for a fleet's, which updates alone."""
        if self.n != 1:
            return None
        if self._c_key is None:
            self._constants()
        key = self._c_key
        assert key is not None
        return (*self._step_of(t), key)

    def _step_of(self, t: float) -> tuple[bool, float]:
        """Whether an update at t is the first (or the first since a :attr:`state` was set), and its dt."""
        last = self._state.t_s if self._packed is None else self._t_s
        return last is None, 1.0 / CONTROL_RATE_HZ if last is None or t <= last else float(t - last)

    def _previous(self) -> np.ndarray:
        """The packed state the next update starts from (a copy of a column of
        :class:`sitl.flight_rows.FlightRows`' array: the kernel takes C-contiguous arrays)."""
        n = self.n
        return _pack(self._state, n) if self._packed is None else _kernel_array(self._packed, (_STATE_ROWS, n))

    def _inputs(self, meas: Measurement, sp: Setpoint) -> tuple[np.ndarray, ...]:
        """The kernel's eleven inputs: the measurement's positions, velocities, Euler angles and
        body rates, the setpoint's positions, yaws, modes, attitudes, velocities, accelerations
        and yaw rates."""
        n = self.n
        return (_kernel_array(meas.pos_enu_m, (n, 3)), _kernel_array(meas.vel_enu_mps, (n, 3)),
                _kernel_array(meas.euler_rad, (n, 3)), _kernel_array(meas.rates_rps, (n, 3)),
                _per_vehicle(sp.pos_enu_m, n, 3), _per_vehicle(sp.yaw_rad, n), _per_vehicle(sp.mode, n),
                self._vector(sp.attitude), self._vector(sp.velocity), self._vector(sp.acceleration),
                self._zeros if sp.yaw_rate == 0.0 else _per_vehicle(sp.yaw_rate, n))


def _run(inputs: Sequence[np.ndarray], prev: np.ndarray, first: bool, dt: float, c: np.ndarray,
         state: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The kernel on ``inputs`` (the measurement's four and the setpoint's seven arrays) from
    the packed state ``prev``: the new packed state (into ``state``, which may be ``prev``)
    and the duties."""
    pos, vel, euler, rates, target, yaw, mode, att, vel_d, acc_d, yaw_rate = inputs
    n = pos.shape[0]
    state, duty = np.empty((_STATE_ROWS, n)) if state is None else state, np.empty((n, 4))
    _update(pos, vel, euler, rates, target, yaw, mode, att, vel_d, acc_d, yaw_rate, prev, first, dt, c, state, duty)
    return state, duty
