"""The Qball-X4 plant: the nonlinear Newton–Euler rigid body (5.9)–(5.10) with the motor
lag (5.12), a floor, payloads and external wrenches, batched over a fleet of n vehicles.

A vehicle's state is ``STATE_SIZE`` = 16 numbers, SI units: the centre of mass's position
and velocity (ENU), the Euler angles φ, θ, ψ, the body rates p, q, r and the motor states
v_1..v_4 of (5.12); a fleet's is an (n, 16) array. The dynamics are numba kernels over
plain float64 arrays, one implementation for one vehicle and for a fleet. The state's
layout, the frames, the motors' mixing, our reading of the PWM input and why the kernels
are written as they are: docs/internals.md, "The Qball-X4 plant, in detail". Beside it:
its frames (:mod:`sitl.quadrotor_frames`), external disturbances
(:mod:`sitl.quadrotor_disturbances`) and the lab's sensors (:mod:`sitl.quadrotor_sensors`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from mission.maths.linear_agents import G_MPS2, QballX4
from sitl.quadrotor_disturbances import Wrench
from sitl.quadrotor_frames import (
    ARRAY,
    Ops,
    _body_to_world,
    _clip_float,
    _z_axis,
    columns,
    euler_rates,
    euler_trig,
    ops_for,
)

STATE_SIZE = 16
POS, VEL, EULER, RATES, MOTORS = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 16)
DUTY_MIN = 0.05  #: 1 ms of the 20 ms PWM period: zero throttle
DUTY_MAX = 0.10  #: 2 ms: full throttle
INPUT_MAX = DUTY_MAX - DUTY_MIN  #: u_i of (5.12) at full throttle
PHYSICS_DT_S = 1e-3  #: RK4 step, s


# --- motors ----------------------------------------------------------------------------


def motor_input(duty: float | np.ndarray, bias: float | np.ndarray = 0.0, ops: Ops = ARRAY) -> float | np.ndarray:
    """u_i of (5.12) for a PWM duty cycle: duty − 0.05 (plus an actuator ``bias``), kept
    in [0, 0.05], i.e. the duty limited to 5–10 %."""
    return ops.clip(duty - DUTY_MIN + bias, 0.0, INPUT_MAX)


def hover_duty(mass_kg: float, params: QballX4 = QballX4()) -> float:
    """The duty on each of the four motors that holds ``mass_kg`` level: 0.05 + m g / (4 K_m)."""
    return DUTY_MIN + mass_kg * G_MPS2 / (4.0 * params.thrust_gain_n)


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


def _shared(values: np.ndarray) -> float | np.ndarray:
    """A per-vehicle constant as one float when the fleet shares it, else as (n,)."""
    return float(values[0]) if np.all(values == values[0]) else values.copy()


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


_FLOAT64 = np.dtype(np.float64)


def _kernel_array(values: npt.ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` as a writable C-contiguous float64 array of ``shape`` (copied only if
    needed), so that the kernels see one array type and compile once."""
    if type(values) is np.ndarray and values.dtype is _FLOAT64 and values.shape == shape and values.flags.carray:
        return values  # what the kernels made (several a tick): no conversion to look for
    a = np.asarray(values, dtype=np.float64)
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
        input_bias: npt.ArrayLike = 0.0,
        pos_enu_m: npt.ArrayLike = (0.0, 0.0, 0.0),
        yaw_rad: npt.ArrayLike = 0.0,
        thrust_gain: npt.ArrayLike = 1.0,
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
        self._plant_key = self._plant.tobytes()  #: (:meth:`batch_key`)
        self._com = [_shared(c) for c in self.mass.com_m.T]
        self._calm: dict[int, np.ndarray] = {}  #: zero wrenches (steps, n, 6) by steps

    def set_input_bias(self, input_bias: npt.ArrayLike) -> None:
        """Every motor's input bias from the next step on (u units, (4,) or (n, 4)): an
        injected weak or dead motor, or a disturbance test's."""
        self.input_bias = np.broadcast_to(np.asarray(input_bias, dtype=float), (self.n, 4)).copy()
        self._bias_table = self.input_bias.copy()
        self._bias = [_shared(b) for b in self.input_bias.T]

    def set_thrust_gain(self, thrust_gain: npt.ArrayLike) -> None:
        """Every motor's thrust gain from the next step on ((4,) or (n, 4), 1 = the model's K_m)."""
        gain = np.empty((self.n, 4))
        gain[...] = thrust_gain  # (broadcast; np.broadcast_to would be ten times slower, and this is at 10 Hz)
        low, high = gain.min(), gain.max()
        if not low >= 0.0 or not math.isfinite(high):  # (a NaN fails the first)
            raise ValueError(f"thrust gains are finite and ≥ 0, got {thrust_gain!r}")
        self.thrust_gain = gain
        self._gain: list | None = None  #: its columns for :meth:`inputs`, made when first needed (it is set at 10 Hz)

    def inputs(self, duty: np.ndarray) -> list:
        """The motor inputs u_i (5.12) for duties (n, 4), with the bias and the thrust gain, as components."""
        if self._gain is None:
            self._gain = [_shared(g) for g in self.thrust_gain.T]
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
        _advance(x, landed, _kernel_array(duty, (n, 4)), self._bias_table, self.thrust_gain, self._table, self._plant,
                 self._external_with_drag(t, dt, int(substeps), x), float(dt))
        self.x, self.landed = x, landed

    def batch_key(self) -> bytes | None:
        """What plants stepped together share (:class:`PlantRows`): the airframe's constants;
        None for a fleet's (or a state of another shape), which steps alone."""
        return self._plant_key if self.n == 1 and getattr(self.x, "shape", None) == (1, STATE_SIZE) else None

    def _external_with_drag(self, t: float, dt: float, substeps: int, x: np.ndarray) -> np.ndarray:
        """:meth:`_external_steps` and the air drag of the velocity in ``x`` at the call's start, held over it."""
        ext = self._external_steps(t, dt, substeps)
        if self.params.linear_drag_kg_per_s:
            ext = ext.copy()
            ext[:, :, :3] -= self.params.linear_drag_kg_per_s * x[:, VEL]
        return ext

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


class PlantRows:
    """One-vehicle plants of one :meth:`Quadrotors.batch_key` stepped together, tick after
    tick (a host's quadrotors in a world's lockstep: :func:`sitl.vehicle_quad.step_each`):
    each plant's ``x`` and ``landed`` are its rows of two arrays that one kernel call
    advances in place (not fresh arrays each step, as a plant alone has). The same numbers
    as each stepping alone."""

    def __init__(self, plants: Sequence[Quadrotors]) -> None:
        self.plants = list(plants)
        self.x = np.concatenate([p.x for p in self.plants]).astype(np.float64, copy=False)
        self.landed = np.concatenate([p.landed for p in self.plants]).astype(np.bool_, copy=False)
        for row, p in enumerate(self.plants):
            p.x, p.landed = self.x[row:row + 1], self.landed[row:row + 1]
        self._rows = [(p.x, p.landed) for p in self.plants]
        self.bias = np.concatenate([p._bias_table for p in self.plants])
        self.gain = np.concatenate([p.thrust_gain for p in self.plants])
        self._tables = [(p._bias_table, p.thrust_gain) for p in self.plants]  #: what ``bias`` and ``gain`` hold
        self.mass = np.concatenate([p._table for p in self.plants])

    def intact(self) -> bool:
        """Every plant's state is still its rows here (none was stepped alone or set)."""
        return all(p.x is x and p.landed is landed for p, (x, landed) in zip(self.plants, self._rows))

    def step(self, t: float, duty: np.ndarray, dt: float = PHYSICS_DT_S, substeps: int = 1) -> None:
        """Every plant's ``step(t, duty[i], dt, substeps)``, duties (k, 4)."""
        for row, p in enumerate(self.plants):
            if p._bias_table is not self._tables[row][0] or p.thrust_gain is not self._tables[row][1]:
                self.bias[row], self.gain[row] = p._bias_table[0], p.thrust_gain[0]  # (a failure, the pack's sag)
                self._tables[row] = (p._bias_table, p.thrust_gain)
        if any(p.wrenches or p.params.linear_drag_kg_per_s for p in self.plants):
            ext = np.concatenate([p._external_with_drag(t, dt, int(substeps), self.x[row:row + 1])
                                  for row, p in enumerate(self.plants)], axis=1)
        else:  # (the common case: calm air, no drag)
            ext = np.zeros((int(substeps), len(self.plants), 6))
        _advance(self.x, self.landed, duty, self.bias, self.gain, self.mass, self.plants[0]._plant, ext, float(dt))
