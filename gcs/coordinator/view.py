"""What the coordinator reads of the fleet model: each vehicle's state and, checked, its
position, height and velocity (None or NaN where the telemetry has not given them)."""

from __future__ import annotations

import math

import numpy as np

from gcs.coordinator.common import FleetModelLike, VehicleTelemetry, finite_xy


class FleetView:
    """Reads a fleet model whose ``vehicles`` map system ids to states with ``pos_enu_m``,
    ``vel_enu_mps``, ``armed``, ``mode``, ``last_update`` (:class:`gcs.fleet_model.FleetModel`)."""

    def __init__(self, model: FleetModelLike) -> None:
        self.model = model

    def state(self, sysid: int) -> VehicleTelemetry | None:
        """The model's state of ``sysid``, None if it has none."""
        return getattr(self.model, "vehicles", {}).get(sysid)

    def xy(self, sysid: int) -> np.ndarray | None:
        """Horizontal position (2,), m, arena frame; None if not known."""
        vs = self.state(sysid)
        return None if vs is None else finite_xy(getattr(vs, "pos_enu_m", None))

    def z(self, sysid: int) -> float:
        """Height, m; NaN if not known."""
        vs = self.state(sysid)
        pos = getattr(vs, "pos_enu_m", None) if vs is not None else None
        try:
            return float(np.asarray(pos, dtype=float).reshape(-1)[2])
        except (TypeError, ValueError, IndexError):
            return math.nan

    def velocity(self, sysid: int) -> np.ndarray:
        """Horizontal velocity (2,), m/s; zero if not known."""
        vs = self.state(sysid)
        vel = finite_xy(getattr(vs, "vel_enu_mps", None)) if vs is not None else None
        return vel if vel is not None else np.zeros(2)
