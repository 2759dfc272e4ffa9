"""Frame conversions between the arena and MAVLink, owned here and nowhere else.

- Arena frame: the thesis's x, y horizontal and z up, treated as ENU (x East, y North,
  z Up); ground-robot heading θ anticlockwise from +x (Section 3.3.1).
- Quadrotor body frame in the thesis: front-left-up (FLU).
- MAVLink: local NED (x North, y East, z Down), body FRD, yaw clockwise from North;
  global positions from an arena origin (latitude, longitude, altitude AMSL) by the
  azimuthal equidistant projection PX4 uses for its local frame.

Arrays may carry leading batch axes; the last axis holds the components. A vehicle's
MAVLink face converts one vector at a time into the floats a message is packed from: the
``*_floats`` forms and the float paths of :func:`wrap_pi` and :func:`heading_to_yaw` do
that in plain floats (a numpy call on a 3-vector costs more than its arithmetic), with the
array forms' operations, so their numbers; :meth:`GeoOrigin.to_global` takes one point.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import SupportsFloat

import numpy as np
import numpy.typing as npt

EARTH_RADIUS_M = 6371000.0  #: mean radius, as PX4's map projection


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """A vector in ENU as NED: (e, n, u) → (n, e, −u). Its own inverse."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


ned_to_enu = enu_to_ned


def enu_to_ned_floats(v: npt.ArrayLike) -> tuple[float, float, float]:
    """:func:`enu_to_ned` of one vector, as floats."""
    e, n, u = np.asarray(v, dtype=float).tolist()
    return n, e, -u


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """A body vector in FLU as FRD: (f, l, u) → (f, −l, −u). Its own inverse."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


frd_to_flu = flu_to_frd


def flu_to_frd_floats(v: npt.ArrayLike) -> tuple[float, float, float]:
    """:func:`flu_to_frd` of one vector, as floats."""
    f, left, u = np.asarray(v, dtype=float).tolist()
    return f, -left, -u


def yawed_frd_to_ned(v: np.ndarray, yaw_rad: float) -> np.ndarray:
    """A body vector (forward, right, down) of a body yawed ``yaw_rad`` (MAVLink's, from
    North, clockwise) and level, in NED: MAV_FRAME_BODY_NED's velocities as a multicopter
    flies them (PX4 rotates them by the heading alone)."""
    v = np.asarray(v, dtype=float)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1], v[..., 2]], axis=-1)


def wrap_pi(angle: np.ndarray | float) -> np.ndarray | float:
    """An angle in [−π, π) (a float for a float: Python's float ``%`` floors as numpy's does)."""
    if isinstance(angle, float):
        return (float(angle) + math.pi) % (2 * math.pi) - math.pi
    wrapped: np.ndarray | float = (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi
    return wrapped


def heading_to_yaw(heading_rad: np.ndarray | float) -> np.ndarray | float:
    """Arena heading (anticlockwise from East) → MAVLink yaw (clockwise from North): π/2 − θ."""
    if isinstance(heading_rad, float):
        return wrap_pi(math.pi / 2 - float(heading_rad))
    return wrap_pi(np.pi / 2 - np.asarray(heading_rad))


yaw_to_heading = heading_to_yaw  # the map is its own inverse


def euler_flu_to_frd(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Roll, pitch, yaw of an FLU body in ENU → the same attitude as FRD in NED.

    The thesis's φ and θ are rotations about the body's front and left axes; in FRD/NED
    the front axis is shared (roll keeps its sign) and left becomes right (pitch flips),
    and the yaw angle becomes clockwise from North.
    """
    return float(roll), float(-pitch), float(heading_to_yaw(yaw))


def euler_frd_to_flu(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Inverse of :func:`euler_flu_to_frd`."""
    return float(roll), float(-pitch), float(yaw_to_heading(yaw))


def ned_to_frd(v: npt.ArrayLike, roll: float, pitch: float, yaw: float) -> np.ndarray:
    """A world vector in NED as seen in the FRD body of attitude (roll, pitch, yaw), ZYX:
    Rᵀ v with R = R_z(yaw) R_y(pitch) R_x(roll) (what a magnetometer reads of Earth's field)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    rotation = np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                         [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                         [-sp, cp * sr, cp * cr]])
    body: np.ndarray = rotation.T @ np.asarray(v, dtype=float)
    return body


def quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX Euler angles roll, pitch, yaw (the frames are the caller's)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def quaternion_to_euler(q: Iterable[SupportsFloat]) -> tuple[float, float, float] | None:
    """ZYX roll, pitch, yaw of the quaternion (w, x, y, z), normalised first; None if it
    is not finite or has no length (the inverse of :func:`quaternion`)."""
    w, x, y, z = (float(c) for c in q)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-6:
        return None
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(min(max(2 * (w * y - z * x), -1.0), 1.0))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


@dataclass(frozen=True)
class GeoOrigin:
    """Where the arena's origin is on Earth: degrees and metres above mean sea level."""

    lat_deg: float = 47.397742  # PX4 SITL's default home, Zürich
    lon_deg: float = 8.545594
    alt_m: float = 488.0

    def to_global(self, enu_m: npt.ArrayLike) -> tuple[float, float, float]:
        """One point's arena ENU metres → latitude, longitude (degrees) and altitude AMSL
        (metres). In floats: every position message of every vehicle makes one."""
        east, north, up = np.asarray(enu_m, dtype=float).tolist()
        x_n, y_e = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        c = math.hypot(x_n, y_e)
        sinc = math.sin(c) / c if c > 0.0 else 1.0
        lat = math.asin(math.cos(c) * math.sin(lat0) + x_n * sinc * math.cos(lat0))
        lon = lon0 + math.atan2(y_e * sinc, math.cos(lat0) * math.cos(c) - x_n * sinc * math.sin(lat0))
        return math.degrees(lat), math.degrees(lon), self.alt_m + up

    def to_arena(self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, alt_m: npt.ArrayLike) -> np.ndarray:
        """Latitude, longitude (degrees) and altitude AMSL (metres) → arena ENU metres."""
        lat, lon = np.radians(np.asarray(lat_deg, dtype=float)), np.radians(np.asarray(lon_deg, dtype=float))
        lat0, lon0 = np.radians(self.lat_deg), np.radians(self.lon_deg)
        cos_c = np.clip(np.sin(lat0) * np.sin(lat) + np.cos(lat0) * np.cos(lat) * np.cos(lon - lon0), -1, 1)
        k = 1.0 / np.sinc(np.arccos(cos_c) / np.pi)  # c / sin(c)
        north = k * (np.cos(lat0) * np.sin(lat) - np.sin(lat0) * np.cos(lat) * np.cos(lon - lon0)) * EARTH_RADIUS_M
        east = k * np.cos(lat) * np.sin(lon - lon0) * EARTH_RADIUS_M
        return np.stack([east, north, np.asarray(alt_m, dtype=float) - self.alt_m], axis=-1)
