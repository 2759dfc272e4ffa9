"""PX4's simple geofence: how far from home and how high above it a target may be.

At most ``GF_MAX_HOR_DIST`` from home horizontally and ``GF_MAX_VER_DIST`` above it (0
turns either off). Whatever they say, no point is more than :data:`MAX_DISTANCE_M` from
the arena origin, higher than :data:`MAX_ALTITUDE_M` or below the floor; so a home moved
with DO_SET_HOME, which meets the same test, cannot walk the fence away step by step.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sitl.autopilot_params import MAX_ALTITUDE_M
from sitl.autopilot_types import MAX_DISTANCE_M


def fence_problem(target_enu_m: np.ndarray, home_enu_m: np.ndarray, params: Mapping[str, float],
                  flies: bool) -> str | None:
    """Why the arena point ``target_enu_m`` is out of bounds for a vehicle whose home is
    ``home_enu_m`` (a robot's altitude is not looked at), or None."""
    target, home = target_enu_m, home_enu_m
    fence, away = params["GF_MAX_HOR_DIST"], float(np.hypot(*(target[:2] - home[:2])))
    if float(np.hypot(target[0], target[1])) > MAX_DISTANCE_M:
        return f"more than {MAX_DISTANCE_M:g} m from the arena origin"
    if fence > 0 and away > fence:
        return f"{away:.0f} m from home, beyond the fence (GF_MAX_HOR_DIST {fence:g} m)"
    if not flies:
        return None
    fence, up = params["GF_MAX_VER_DIST"], float(target[2] - home[2])
    if target[2] < 0.0:
        return f"altitude {target[2]:.1f} m is below the floor"
    if target[2] > MAX_ALTITUDE_M:
        return f"altitude {target[2]:.0f} m is above {MAX_ALTITUDE_M:g} m"
    if fence > 0 and up > fence:
        return f"{up:.0f} m above home, beyond the fence (GF_MAX_VER_DIST {fence:g} m)"
    return None
