"""The Qball-X4 plant: the nonlinear Newton–Euler rigid body (5.9)–(5.10) with the motor
lag (5.12), a floor, payloads, external disturbances and the lab's sensors, batched over
a fleet of n vehicles.

Frames: the arena is ENU (x East, y North, z Up); the body frame is front-left-up (FLU),
Euler angles φ (roll about x_B), θ (pitch about y_B), ψ (yaw about z), and
R_BE = R_z(ψ) R_y(θ) R_x(φ) of (5.9) takes body vectors to the arena.

State of one vehicle, ``STATE_SIZE`` = 16 numbers, SI units; a fleet is an (n, 16) array:

====== ==========================================================================
0:3    position of the centre of mass, ENU, m (``POS``)
3:6    velocity of the centre of mass, ENU (world frame), m/s (``VEL``)
6:9    Euler angles φ, θ, ψ, rad (``EULER``)
9:12   body rates p, q, r about x_B, y_B, z_B, rad/s (``RATES``)
12:16  motor states v_1..v_4 of (5.12): f_i = K_m v_i, v̇_i = ω (u_i − v_i) (``MOTORS``)
====== ==========================================================================

Velocity is kept in the world frame, so the ω_B × m v_B term of (5.10) (which only
expresses m v̇ in rotating axes) does not appear; the gyroscopic ω_B × (I ω_B) does.
Euler angles are singular at θ = ±π/2, far outside any flight here.

Motors (Fig. 5.1) sit at distance l from the frame centre: 1 front (+x_B), 2 left
(+y_B), 3 rear, 4 right; 1 and 3 spin clockwise and 2 and 4 counter-clockwise seen from
above. About a centre of mass at (c_x, c_y) in the body frame the motors give

    F = K_m Σ v_i,  τ_φ = K_m l (v_2 − v_4) − c_y F,  τ_θ = K_m l (v_3 − v_1) + c_x F,
    τ_ψ = K_n (v_1 − v_2 + v_3 − v_4),

so positive pitch tilts the thrust towards +x (ẍ ≈ g θ of (5.11)). Our reading of
τ_ψ = 2 K_n u_ψ in (5.13): each motor's drag reacts on the body against its spin with
K_n v_i (a clockwise rotor turns the body anticlockwise, +z), and the mixer puts ±u_ψ/2
on every motor, so the steady torque is 4 K_n u_ψ/2 = 2 K_n u_ψ.

PWM (Section 2.2.2): the duty cycle is limited to 5–10 % of the 20 ms period; we read the
input of (5.12) as u_i = duty − 0.05 ∈ [0, 0.05], so one motor gives at most
K_m · 0.05 = 6 N and the bare vehicle hovers at u = m g / (4 K_m) ≈ 0.0286, a duty of
about 7.9 % (:func:`hover_duty`).

The dynamics (:meth:`Quadrotors.step`, :meth:`Quadrotors.derivative`), the sensors
(:meth:`Sensors.measure`) and the flight controllers (:mod:`sitl.flight`) are numba
kernels that loop over the vehicles on plain float64 arrays, one implementation for one
vehicle and for a fleet (numpy's per-call overhead would cost far more than the
arithmetic, ``tests/bench/bench_quadrotor.py``); they are compiled on first use and
cached in ``__pycache__``. The frame helpers are written one component at a time, so that
the same code runs inside those kernels on floats and, in :func:`rotation_be`,
:func:`euler_rate_map` and :meth:`Quadrotors.frame_centre`, on arrays: :func:`ops_for`
picks the elementwise functions for one vehicle's floats or a fleet's (n,) arrays,
:func:`columns` and :func:`stack` convert.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numba
import numpy as np
from numba.extending import register_jitable

from mission.linear_agents import G_MPS2, QballX4

STATE_SIZE = 16
POS, VEL, EULER, RATES, MOTORS = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 16)
DUTY_MIN = 0.05  #: 1 ms of the 20 ms PWM period: zero throttle
DUTY_MAX = 0.10  #: 2 ms: full throttle
INPUT_MAX = DUTY_MAX - DUTY_MIN  #: u_i of (5.12) at full throttle
PHYSICS_DT_S = 1e-3  #: RK4 step, s


# --- floats or arrays -------------------------------------------------------------------


@register_jitable
def _clip_float(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


@dataclass(frozen=True)
class Ops:
    """Elementwise functions for one vehicle's floats or a fleet's (n,) arrays."""

    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    where: Callable[[Any, Any, Any], Any]
    clip: Callable[[Any, Any, Any], Any]
    abs: Callable[[Any], Any]
    any: Callable[[Any], bool]


SCALAR = Ops(math.sin, math.cos, lambda c, a, b: a if c else b, _clip_float, abs, bool)
ARRAY = Ops(np.sin, np.cos, np.where, np.clip, np.abs, np.any)


def ops_for(n: int) -> Ops:
    """Floats for one vehicle, arrays for a fleet."""
    return SCALAR if n == 1 else ARRAY


def columns(a: np.ndarray) -> list:
    """The k components of an (n, k) array: floats when n == 1, else (n,) arrays."""
    return a[0].tolist() if a.shape[0] == 1 else list(a.T)


def stack(cols: Sequence[Any], n: int) -> np.ndarray:
    """The (n, k) array of k components: floats when n == 1, else arrays broadcastable to (n,)."""
    if n == 1:
        return np.array([cols], dtype=float)
    return np.stack(np.broadcast_arrays(*cols, np.empty(n))[:-1], axis=1)


def _shared(values: np.ndarray) -> Any:
    """A per-vehicle constant as one float when the fleet shares it, else as (n,)."""
    return float(values[0]) if np.all(values == values[0]) else values.copy()


# --- motors and frames ------------------------------------------------------------------


def motor_input(duty: Any, bias: Any = 0.0, ops: Ops = ARRAY) -> Any:
    """u_i of (5.12) for a PWM duty cycle: duty − 0.05 (plus an actuator ``bias``), kept
    in [0, 0.05], i.e. the duty limited to 5–10 %."""
    return ops.clip(duty - DUTY_MIN + bias, 0.0, INPUT_MAX)


def hover_duty(mass_kg: float, params: QballX4 = QballX4()) -> float:
    """The duty on each of the four motors that holds ``mass_kg`` level: 0.05 + m g / (4 K_m)."""
    return DUTY_MIN + mass_kg * G_MPS2 / (4.0 * params.thrust_gain_n)


@register_jitable
def _z_axis(sf, cf, st, ct, ss, cs):
    """R_BE e_z of (5.9), the thrust direction, from the sines and cosines of φ, θ, ψ."""
    return sf * ss + cf * cs * st, cf * st * ss - cs * sf, ct * cf


@register_jitable
def _body_to_world(sf, cf, st, ct, ss, cs, bx, by, bz):
    """R_BE b of (5.9), from the sines and cosines of φ, θ, ψ."""
    zx, zy, zz = _z_axis(sf, cf, st, ct, ss, cs)
    return (
        ct * cs * bx + (cs * st * sf - cf * ss) * by + zx * bz,
        ct * ss * bx + (cf * cs + st * sf * ss) * by + zy * bz,
        -st * bx + ct * sf * by + zz * bz,
    )


@register_jitable
def euler_rates(sf, cf, st, ct, p, q, r):
    """[φ̇, θ̇, ψ̇] = T_BE ω_B of (5.9)."""
    w = q * sf + r * cf
    return p + w * st / ct, q * cf - r * sf, w / ct


def euler_trig(phi, theta, psi, ops: Ops):
    """sin φ, cos φ, sin θ, cos θ, sin ψ, cos ψ, the arguments of the frame helpers."""
    return ops.sin(phi), ops.cos(phi), ops.sin(theta), ops.cos(theta), ops.sin(psi), ops.cos(psi)


def rotation_be(euler_rad: np.ndarray) -> np.ndarray:
    """R_BE of (5.9) for Euler angles [..., (φ, θ, ψ)]: shape (..., 3, 3), body to arena."""
    euler_rad = np.asarray(euler_rad, dtype=float)
    trig = euler_trig(euler_rad[..., 0], euler_rad[..., 1], euler_rad[..., 2], ARRAY)
    cols = [_body_to_world(*trig, *e) for e in np.eye(3)]
    return np.stack([np.stack(c, axis=-1) for c in cols], axis=-1)


def euler_rate_map(euler_rad: np.ndarray) -> np.ndarray:
    """T_BE of (5.9) for Euler angles [..., (φ, θ, ψ)]: shape (..., 3, 3), [φ̇, θ̇, ψ̇] = T_BE ω_B."""
    euler_rad = np.asarray(euler_rad, dtype=float)
    sf, cf, st, ct, _, _ = euler_trig(euler_rad[..., 0], euler_rad[..., 1], euler_rad[..., 2], ARRAY)
    cols = [euler_rates(sf, cf, st, ct, *e) for e in np.eye(3)]
    return np.stack([np.stack(np.broadcast_arrays(*c), axis=-1) for c in cols], axis=-1)


# --- mass properties --------------------------------------------------------------------


@dataclass(frozen=True)
class Payload:
    """A point mass fixed to the vehicle, unknown to its controller (Section 6.4.1)."""

    mass_kg: float = 0.0
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: body FLU, from the frame centre


@dataclass(frozen=True)
class MassProperties:
    """Mass, centre of mass and inertia of each vehicle of a fleet with its payload."""

    mass_kg: np.ndarray  #: (n,)
    com_m: np.ndarray  #: (n, 3) centre of mass, body FLU, from the frame centre
    inertia_kgm2: np.ndarray  #: (n, 3, 3) about the centre of mass, body axes

    @classmethod
    def of(cls, payloads: Sequence[Payload], params: QballX4 = QballX4()) -> MassProperties:
        """The frame (its CoM at its centre, inertia diag(I_XX, I_YY, I_ZZ)) plus a point
        payload each, combined by the parallel-axis theorem about the new centre of mass."""
        m0 = params.mass_kg
        i0 = np.diag([params.ixx_kgm2, params.iyy_kgm2, params.izz_kgm2])
        mp = np.array([p.mass_kg for p in payloads], dtype=float)
        rp = np.array([p.offset_m for p in payloads], dtype=float).reshape(-1, 3)
        mass = m0 + mp
        com = (mp / mass)[:, None] * rp

        def point(m: np.ndarray, r: np.ndarray) -> np.ndarray:
            rr = np.einsum("ni,ni->n", r, r)
            return m[:, None, None] * (rr[:, None, None] * np.eye(3) - np.einsum("ni,nj->nij", r, r))

        inertia = i0 + point(np.full_like(mass, m0), -com) + point(mp, rp - com)
        return cls(mass, com, inertia)


# --- external disturbances --------------------------------------------------------------


class Wrench(Protocol):
    """An external force (ENU, N) and torque (body, N·m) on each vehicle at time t: arrays
    broadcastable to (n, 3)."""

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass(frozen=True)
class ConstantWrench:
    """The same force and torque at all times."""

    force_n: Any = (0.0, 0.0, 0.0)
    torque_nm: Any = (0.0, 0.0, 0.0)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self.force_n, dtype=float), np.asarray(self.torque_nm, dtype=float)


@dataclass(frozen=True)
class SinusoidalWrench:
    """Force and torque amplitude · sin(2π f t + phase)."""

    force_amplitude_n: Any = (0.0, 0.0, 0.0)
    torque_amplitude_nm: Any = (0.0, 0.0, 0.0)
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


# --- the plant --------------------------------------------------------------------------
#
# The dynamics are one numba kernel on plain float64 arrays, for one vehicle and for a
# fleet alike. Per-vehicle constants are the columns of a (n, _MP_SIZE) mass table; the
# airframe's are a (5,) vector. Every array a kernel gets is a writable C-contiguous
# float64 (or bool) array, so that each kernel compiles for one signature only.

_INV_MASS, _INERTIA, _INV_INERTIA, _COM_X, _COM_Y, _WEIGHT = 0, 1, 7, 13, 14, 15
_MP_SIZE = 16
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  #: I_xx, I_xy, I_xz, I_yy, I_yz, I_zz
_KM, _KL, _KN, _OMEGA, _G = range(5)


def _mass_table(mass: MassProperties) -> np.ndarray:
    """The (n, _MP_SIZE) per-vehicle constants of the kernel: 1/m, the upper triangles of
    I and I⁻¹, c_x, c_y and m g."""
    n = len(mass.mass_kg)
    inertia, inv = mass.inertia_kgm2, np.linalg.inv(mass.inertia_kgm2)
    table = np.empty((n, _MP_SIZE))
    table[:, _INV_MASS] = 1.0 / mass.mass_kg
    for k, (i, j) in enumerate(_UPPER):
        table[:, _INERTIA + k] = inertia[:, i, j]
        table[:, _INV_INERTIA + k] = inv[:, i, j]
    table[:, _COM_X], table[:, _COM_Y] = mass.com_m[:, 0], mass.com_m[:, 1]
    table[:, _WEIGHT] = mass.mass_kg * G_MPS2
    return table


def _plant_constants(params: QballX4) -> np.ndarray:
    """K_m, K_m l, K_n, ω of (5.12) and g, the kernel's airframe constants."""
    km = params.thrust_gain_n
    return np.array([km, km * params.arm_m, params.yaw_gain_nm, params.actuator_bandwidth_rps, G_MPS2])


@numba.njit(cache=True)
def _rigid_body_rates(phi, th, psi, p, q, r, f, tx, ty, tz, fx, fy, fz, mp, g):
    """ξ̇ of (5.9)–(5.10) for motor thrust F, body torque τ and external force (f_x, f_y,
    f_z) (ENU): the derivatives of velocity, Euler angles and body rates of the vehicle
    whose constants are the row ``mp`` of the mass table."""
    inv_m = mp[_INV_MASS]
    ixx, ixy, ixz, iyy, iyz, izz = mp[1], mp[2], mp[3], mp[4], mp[5], mp[6]  # _INERTIA
    jxx, jxy, jxz, jyy, jyz, jzz = mp[7], mp[8], mp[9], mp[10], mp[11], mp[12]  # _INV_INERTIA
    sf, cf, st, ct, ss, cs = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    zx, zy, zz = _z_axis(sf, cf, st, ct, ss, cs)
    dphi, dth, dpsi = euler_rates(sf, cf, st, ct, p, q, r)
    hx = ixx * p + ixy * q + ixz * r
    hy = ixy * p + iyy * q + iyz * r
    hz = ixz * p + iyz * q + izz * r
    mx = tx - q * hz + r * hy  # τ − ω × (I ω)
    my = ty - r * hx + p * hz
    mz = tz - p * hy + q * hx
    return (
        (zx * f + fx) * inv_m, (zy * f + fy) * inv_m, (zz * f + fz) * inv_m - g,
        dphi, dth, dpsi,
        jxx * mx + jxy * my + jxz * mz, jxy * mx + jyy * my + jyz * mz, jxz * mx + jyz * my + jzz * mz,
    )


@numba.njit(cache=True)
def _motor_wrench(v1, v2, v3, v4, cx, cy, plant):
    """Thrust F and body torques τ_φ, τ_θ, τ_ψ of motor states v_i about a CoM at (c_x, c_y)."""
    kl = plant[_KL]
    f = plant[_KM] * (v1 + v2 + v3 + v4)
    return f, kl * (v2 - v4) - cy * f, kl * (v3 - v1) + cx * f, plant[_KN] * (v1 - v2 + v3 - v4)


@numba.njit(cache=True)
def _motor_inputs(duty, bias, gain, i):
    """u_i of (5.12) of vehicle i: :func:`motor_input` of its duties and bias, times each
    motor's thrust gain."""
    return (gain[i, 0] * _clip_float(duty[i, 0] - DUTY_MIN + bias[i, 0], 0.0, INPUT_MAX),
            gain[i, 1] * _clip_float(duty[i, 1] - DUTY_MIN + bias[i, 1], 0.0, INPUT_MAX),
            gain[i, 2] * _clip_float(duty[i, 2] - DUTY_MIN + bias[i, 2], 0.0, INPUT_MAX),
            gain[i, 3] * _clip_float(duty[i, 3] - DUTY_MIN + bias[i, 3], 0.0, INPUT_MAX))


@numba.njit(cache=True)
def _rk4(s, u, ext, mp, plant, dt):
    """One step of dt of the 16-state model for one vehicle, state ``s`` and inputs ``u``
    (tuples), external wrench ``ext`` (f_x, f_y, f_z, τ_x, τ_y, τ_z): RK4 for the rigid
    body; the motor states, linear with u held over the step, are integrated exactly,
    v(τ) = u + (v − u) e^{−ωτ}, and so is their wrench, which is linear in v."""
    x, y, z, vx, vy, vz, phi, th, psi, p, q, r, v1, v2, v3, v4 = s
    u1, u2, u3, u4 = u
    fx, fy, fz, ex, ey, ez = ext
    cx, cy, g, w = mp[_COM_X], mp[_COM_Y], plant[_G], plant[_OMEGA]
    e_half, e_full = math.exp(-0.5 * w * dt), math.exp(-w * dt)
    h2, h6 = 0.5 * dt, dt / 6.0
    fu, txu, tyu, tzu = _motor_wrench(u1, u2, u3, u4, cx, cy, plant)
    f0, tx0, ty0, tz0 = _motor_wrench(v1, v2, v3, v4, cx, cy, plant)
    txu, tyu, tzu, tx0, ty0, tz0 = txu + ex, tyu + ey, tzu + ez, tx0 + ex, ty0 + ey, tz0 + ez
    dfh, dff = (f0 - fu) * e_half, (f0 - fu) * e_full
    dxh, dyh, dzh = (tx0 - txu) * e_half, (ty0 - tyu) * e_half, (tz0 - tzu) * e_half
    a1, b1, c1, d1, e1, g1, p1, q1, r1 = _rigid_body_rates(
        phi, th, psi, p, q, r, f0, tx0, ty0, tz0, fx, fy, fz, mp, g)
    a2, b2, c2, d2, e2, g2, p2, q2, r2 = _rigid_body_rates(
        phi + h2 * d1, th + h2 * e1, psi + h2 * g1, p + h2 * p1, q + h2 * q1, r + h2 * r1,
        fu + dfh, txu + dxh, tyu + dyh, tzu + dzh, fx, fy, fz, mp, g)
    a3, b3, c3, d3, e3, g3, p3, q3, r3 = _rigid_body_rates(
        phi + h2 * d2, th + h2 * e2, psi + h2 * g2, p + h2 * p2, q + h2 * q2, r + h2 * r2,
        fu + dfh, txu + dxh, tyu + dyh, tzu + dzh, fx, fy, fz, mp, g)
    a4, b4, c4, d4, e4, g4, p4, q4, r4 = _rigid_body_rates(
        phi + dt * d3, th + dt * e3, psi + dt * g3, p + dt * p3, q + dt * q3, r + dt * r3,
        fu + dff, txu + (tx0 - txu) * e_full, tyu + (ty0 - tyu) * e_full, tzu + (tz0 - tzu) * e_full,
        fx, fy, fz, mp, g)
    # position: RK4 of ṗ = v with the stage velocities v + h/2 k1, v + h/2 k2, v + h k3
    return (
        x + dt * (vx + h6 * (a1 + a2 + a3)),
        y + dt * (vy + h6 * (b1 + b2 + b3)),
        z + dt * (vz + h6 * (c1 + c2 + c3)),
        vx + h6 * (a1 + 2.0 * (a2 + a3) + a4),
        vy + h6 * (b1 + 2.0 * (b2 + b3) + b4),
        vz + h6 * (c1 + 2.0 * (c2 + c3) + c4),
        phi + h6 * (d1 + 2.0 * (d2 + d3) + d4),
        th + h6 * (e1 + 2.0 * (e2 + e3) + e4),
        psi + h6 * (g1 + 2.0 * (g2 + g3) + g4),
        p + h6 * (p1 + 2.0 * (p2 + p3) + p4),
        q + h6 * (q1 + 2.0 * (q2 + q3) + q4),
        r + h6 * (r1 + 2.0 * (r2 + r3) + r4),
        u1 + (v1 - u1) * e_full,
        u2 + (v2 - u2) * e_full,
        u3 + (v3 - u3) * e_full,
        u4 + (v4 - u4) * e_full,
    )


@numba.njit(cache=True)
def _advance(x, landed, duty, bias, gain, mp, plant, ext, dt):
    """Advance every vehicle by ext.shape[0] steps of dt, in place: states ``x`` (n, 16)
    and floor contact ``landed`` (n,), duties (n, 4) held, input biases and thrust gains (n, 4), mass table
    (n, _MP_SIZE), airframe constants, external wrench (steps, n, 6) of each step.

    The floor: a landed vehicle whose motor thrust at the step's start plus the external
    vertical force does not exceed its weight stays (x, y, yaw kept, the rest zeroed); one
    whose centre of mass would go below z = 0 stops there, level and still, and is landed."""
    for i in range(x.shape[0]):
        m = mp[i]
        u = _motor_inputs(duty, bias, gain, i)
        s = (x[i, 0], x[i, 1], x[i, 2], x[i, 3], x[i, 4], x[i, 5], x[i, 6], x[i, 7],
             x[i, 8], x[i, 9], x[i, 10], x[i, 11], x[i, 12], x[i, 13], x[i, 14], x[i, 15])
        down = landed[i]
        for k in range(ext.shape[0]):
            e = (ext[k, i, 0], ext[k, i, 1], ext[k, i, 2], ext[k, i, 3], ext[k, i, 4], ext[k, i, 5])
            new = _rk4(s, u, e, m, plant, dt)
            if down or new[2] < 0.0:
                stay = down and plant[_KM] * (s[12] + s[13] + s[14] + s[15]) + e[2] <= m[_WEIGHT]
                down = stay or new[2] < 0.0
                if stay:
                    new = (s[0], s[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, s[8], 0.0, 0.0, 0.0,
                           new[12], new[13], new[14], new[15])
                elif down:
                    new = (new[0], new[1], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, new[8], 0.0, 0.0, 0.0,
                           new[12], new[13], new[14], new[15])
            s = new
        for j in range(STATE_SIZE):
            x[i, j] = s[j]
        landed[i] = down


@numba.njit(cache=True)
def _derivative(x, duty, bias, gain, mp, plant, ext, out):
    """ẋ (n, 16) into ``out`` for states x (n, 16), duties (n, 4), external wrench (1, n, 6)."""
    w = plant[_OMEGA]
    for i in range(x.shape[0]):
        m = mp[i]
        e = ext[0, i]
        u = _motor_inputs(duty, bias, gain, i)
        f, tx, ty, tz = _motor_wrench(x[i, 12], x[i, 13], x[i, 14], x[i, 15], m[_COM_X], m[_COM_Y], plant)
        rates = _rigid_body_rates(x[i, 6], x[i, 7], x[i, 8], x[i, 9], x[i, 10], x[i, 11],
                                  f, tx + e[3], ty + e[4], tz + e[5], e[0], e[1], e[2], m, plant[_G])
        out[i, 0], out[i, 1], out[i, 2] = x[i, 3], x[i, 4], x[i, 5]
        for j in range(9):
            out[i, 3 + j] = rates[j]
        for j in range(4):
            out[i, 12 + j] = w * (u[j] - x[i, 12 + j])


def _kernel_array(a: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``a`` as a writable C-contiguous float64 array of ``shape`` (copied only if needed),
    so that the kernels see one array type and compile once."""
    a = np.asarray(a, dtype=np.float64)
    if a.shape != shape:
        a = np.broadcast_to(a, shape)
    if not (a.flags.c_contiguous and a.flags.writeable):
        a = np.array(a, order="C")
    return a


class Quadrotors:
    """n Qball-X4s in the arena: the state ``x`` (n, 16) of the module docstring, advanced
    together by :meth:`step`.

    The floor z = 0 carries a landed vehicle: it rests level (φ = θ = 0, no velocity, no
    body rates), does not slide, keeps its yaw, and lifts off when its thrust plus the
    external vertical force exceeds its weight. A vehicle whose centre of mass would go
    below z = 0 stops there and is landed. External wrenches are sampled once per step, at
    its midpoint. ``input_bias`` (u units, (4,) or (n, 4)) is added to every motor's input
    before the 0–0.05 limit: a purely matched disturbance of the actuators. ``thrust_gain``
    ((4,) or (n, 4), 1 by default) multiplies each motor's limited input, so its thrust and
    drag, K_m and K_n of that motor: a motor-to-motor mismatch, or a sagging battery. ``pos_enu_m``
    ((3,) or (n, 3)) places the centres of mass at the start, at rest, motors stopped.
    """

    def __init__(
        self,
        n: int = 1,
        params: QballX4 = QballX4(),
        payload: Payload | Sequence[Payload] = Payload(),
        wrenches: Sequence[Wrench] = (),
        input_bias: Any = 0.0,
        pos_enu_m: Any = (0.0, 0.0, 0.0),
        yaw_rad: Any = 0.0,
        thrust_gain: Any = 1.0,
    ) -> None:
        self.n, self.params = n, params
        payloads = [payload] * n if isinstance(payload, Payload) else list(payload)
        if len(payloads) != n:
            raise ValueError(f"{len(payloads)} payloads for {n} vehicles")
        self.mass = MassProperties.of(payloads, params)
        self.wrenches = tuple(wrenches)
        self.set_input_bias(input_bias)
        self.set_thrust_gain(thrust_gain)
        self.ops = ops_for(n)
        self.x = np.zeros((n, STATE_SIZE))
        self.x[:, POS] = pos_enu_m
        self.x[:, EULER.stop - 1] = yaw_rad
        self.landed = self.x[:, 2] <= 0.0
        self.x[self.landed, 2] = 0.0
        self._table = _mass_table(self.mass)
        self._plant = _plant_constants(params)
        self._com = [_shared(c) for c in self.mass.com_m.T]
        self._calm: dict[int, np.ndarray] = {}  #: zero wrenches (steps, n, 6) by steps

    def set_input_bias(self, input_bias: Any) -> None:
        """Every motor's input bias from the next step on (u units, (4,) or (n, 4)): an
        injected weak or dead motor, or a disturbance test's."""
        self.input_bias = np.broadcast_to(np.asarray(input_bias, dtype=float), (self.n, 4)).copy()
        self._bias_table = self.input_bias.copy()
        self._bias = [_shared(b) for b in self.input_bias.T]

    def set_thrust_gain(self, thrust_gain: Any) -> None:
        """Every motor's thrust gain from the next step on ((4,) or (n, 4), 1 = the model's K_m)."""
        gain = np.broadcast_to(np.asarray(thrust_gain, dtype=float), (self.n, 4))
        if not (np.all(np.isfinite(gain)) and np.all(gain >= 0.0)):
            raise ValueError(f"thrust gains are finite and ≥ 0, got {thrust_gain!r}")
        self.thrust_gain = np.array(gain, order="C")
        self._gain = [_shared(g) for g in self.thrust_gain.T]

    def inputs(self, duty: np.ndarray) -> list:
        """The motor inputs u_i (5.12) for duties (n, 4), with the bias and the thrust gain, as components."""
        return [g * motor_input(d, b, self.ops)
                for d, b, g in zip(columns(np.asarray(duty, float)), self._bias, self._gain)]

    def _wrench_at(self, t: float, out: np.ndarray) -> None:
        """The sum of the external wrenches at t into ``out`` (n, 6), zeroed by the caller."""
        for wrench in self.wrenches:
            force, torque = wrench(t)
            out[:, :3] += force
            out[:, 3:] += torque

    def external(self, t: float) -> list:
        """The six components [F_x, F_y, F_z (ENU, N), τ_x, τ_y, τ_z (body, N·m)] at t."""
        if not self.wrenches:
            return [0.0] * 6
        total = np.zeros((self.n, 6))
        self._wrench_at(t, total)
        return columns(total)

    def _external_steps(self, t: float, dt: float, substeps: int) -> np.ndarray:
        """The external wrench (substeps, n, 6) at the midpoints of the steps from t."""
        if not self.wrenches:
            calm = self._calm.get(substeps)
            if calm is None:
                calm = self._calm[substeps] = np.zeros((substeps, self.n, 6))
            return calm
        total = np.zeros((substeps, self.n, 6))
        for k in range(substeps):
            self._wrench_at(t + (k + 0.5) * dt, total[k])
        return total

    def step(self, t: float, duty: np.ndarray, dt: float = PHYSICS_DT_S, substeps: int = 1) -> None:
        """Advance every vehicle from t by ``substeps`` RK4 steps of dt, duties (n, 4) held."""
        n = self.n
        x = np.array(self.x, dtype=np.float64, order="C")
        landed = np.array(self.landed, dtype=np.bool_, order="C")
        if x.shape != (n, STATE_SIZE) or landed.shape != (n,):
            raise ValueError(f"state {x.shape} and landed {landed.shape} for {n} vehicles")
        ext = self._external_steps(t, dt, int(substeps))
        if self.params.linear_drag_kg_per_s:  # air drag of the velocity at the call's start, held over it
            ext = ext.copy()
            ext[:, :, :3] -= self.params.linear_drag_kg_per_s * x[:, VEL]
        _advance(x, landed, _kernel_array(duty, (n, 4)), self._bias_table, self.thrust_gain, self._table, self._plant,
                 ext, float(dt))
        self.x, self.landed = x, landed

    def derivative(self, t: float, x: np.ndarray, duty: np.ndarray) -> np.ndarray:
        """ẋ = f(t, x, u) of the 16-state model (5.9)–(5.12) for states (n, 16), no floor."""
        n = self.n
        ext = np.zeros((1, n, 6))
        self._wrench_at(t, ext[0])
        out = np.empty((n, STATE_SIZE))
        _derivative(_kernel_array(x, (n, STATE_SIZE)), _kernel_array(duty, (n, 4)), self._bias_table,
                    self.thrust_gain, self._table, self._plant, ext, out)
        return out

    def frame_centre(self, x, y, z, phi, theta, psi) -> list:
        """Where the frame centre (the markers) is for a CoM at (x, y, z): components, ENU, m."""
        trig = euler_trig(phi, theta, psi, self.ops)
        ox, oy, oz = _body_to_world(*trig, *self._com)
        return [x - ox, y - oy, z - oz]


# --- sensors ----------------------------------------------------------------------------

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


@dataclass(frozen=True)
class Measurement:
    """What a flight controller sees of each vehicle at time t (arrays (n, 3))."""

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

    def measure(self, t: float, quad: Quadrotors) -> Measurement:
        """The measurement of every vehicle of ``quad`` at time t."""
        n = self.n
        x = _kernel_array(quad.x, (n, STATE_SIZE))
        e = self._noise()
        last = self._t
        hold = last is None or t <= last
        dt = 0.0 if last is None or hold else float(t - last)
        a = 0.0 if hold else math.exp(-self.cutoff * dt)
        out = np.empty((4, n, 3))
        _measure(x, _kernel_array(quad.mass.com_m, (n, 3)), e, out)
        if not self.capture.immediate:
            out[0] = self._delivered(t, out[0])
        _velocity(self._last, self._vel, a, dt, out)
        self._t = t
        return Measurement(t_s=t, pos_enu_m=out[0], vel_enu_mps=out[1], euler_rad=out[2], rates_rps=out[3])
