"""The quadrotor's frames of (5.9), written once for numba kernels on one vehicle's floats
and for numpy on a fleet's (n,) arrays: the rotation R_BE, the Euler-rate map T_BE and
the elementwise functions that let the same code run on both."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba.extending import register_jitable

# --- floats or arrays -------------------------------------------------------------------


@register_jitable
def _clip_float(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


#: what :class:`Ops` works on: one vehicle's float or a fleet's (n,) array
Value = Any  # Any: math's functions (numba's) take the one, numpy's the other; no type is both's


@dataclass(frozen=True)
class Ops:
    """Elementwise functions for one vehicle's floats or a fleet's (n,) arrays."""

    sin: Callable[[Value], Value]
    cos: Callable[[Value], Value]
    where: Callable[[Value, Value, Value], Value]
    clip: Callable[[Value, Value, Value], Value]
    abs: Callable[[Value], Value]
    any: Callable[[Value], bool]


SCALAR = Ops(math.sin, math.cos, lambda c, a, b: a if c else b, _clip_float, abs, bool)
ARRAY = Ops(np.sin, np.cos, np.where, np.clip, np.abs, np.any)


def ops_for(n: int) -> Ops:
    """Floats for one vehicle, arrays for a fleet."""
    return SCALAR if n == 1 else ARRAY


def columns(a: np.ndarray) -> list:
    """The k components of an (n, k) array: floats when n == 1, else (n,) arrays."""
    return a[0].tolist() if a.shape[0] == 1 else list(a.T)


# --- frames ----------------------------------------------------------------------------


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
