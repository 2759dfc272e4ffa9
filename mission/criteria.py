"""When a fleet of vehicles has reached consensus, and where quadrotors wait: the
simulator's criterion, which the ground station applies to the live fleet too.

Robots, which cannot overlap, are done when every robot's edge touches another's within
:data:`TOUCH_SLACK_M` (Section 3.5.1) and the robots touching form one group; quadrotors
when they are within the mission's tolerance of the group: inside the robots' spread
around their centroid (plus the tolerance), or of each other when there is no robot.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mission.graphs import Graph
from mission.ideal import IdealRun
from mission.linear_agents import Qbot
from mission.vocabulary import Kind, Protocol

TOUCH_SLACK_M = 0.05  #: edges within 5 cm count as touching (Section 3.5.1)


def max_pairwise_distance(xy: np.ndarray) -> float:
    """The disagreement max_ij ‖x_i − x_j‖ of the positions ``xy`` (N, d), m; NaN for fewer
    than two."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 2:
        return float("nan")
    return float(np.linalg.norm(xy[:, None] - xy[None], axis=-1).max())


def safety_height_m(protocol: str) -> float:
    """Where quadrotors fly in a mission of ``protocol`` (Sections 5.7, 6.4.2), m."""
    return 0.3 if protocol == Protocol.HETEROGENEOUS_ISMC else 0.5


def in_consensus(kinds: Sequence[str], positions: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Whether the criterion holds for agents of ``kinds`` ("rover"/"quad") at horizontal
    ``positions`` (T, N, 2) m (or (N, 2) for one instant: then a 0-d array)."""
    xy = np.asarray(positions, dtype=float)
    single = xy.ndim == 2
    xy = xy[None] if single else xy
    kinds = np.asarray(kinds)
    robots, quads = kinds == Kind.ROVER, kinds == Kind.QUAD
    d = Qbot().diameter_m
    ok = np.ones(len(xy), dtype=bool)
    if robots.sum() > 1:
        r = xy[:, robots]
        dist = np.linalg.norm(r[:, :, None] - r[:, None, :], axis=-1)
        touching = (dist <= d + TOUCH_SLACK_M) & ~np.eye(r.shape[1], dtype=bool)
        ids = tuple(range(r.shape[1]))
        ok &= np.array([Graph(ids, t.astype(float)).is_connected() for t in touching])
    if quads.any():
        if robots.any():
            centre = xy[:, robots].mean(axis=1)
            reach = np.linalg.norm(xy[:, robots] - centre[:, None], axis=-1).max(axis=1) + tolerance_m
            ok &= (np.linalg.norm(xy[:, quads] - centre[:, None], axis=-1) <= reach[:, None]).all(axis=1)
        else:
            q = xy[:, quads]
            ok &= np.linalg.norm(q[:, :, None] - q[:, None, :], axis=-1).max(axis=(1, 2)) < tolerance_m
    return ok[0] if single else ok


@dataclass
class VehicleRun(IdealRun):
    """A run with vehicles (in-process or over MAVLink): an :class:`~mission.ideal.IdealRun`
    (what reports draw) with the vehicles' series (NaN where an agent has none), consensus
    by :func:`in_consensus`, and the physical limits seen."""

    altitudes: np.ndarray | None = None  #: (T, N) m
    velocities: np.ndarray | None = None  #: (T, N, 2) m/s, horizontal
    headings: np.ndarray | None = None  #: (T, N) rad: robots' θ, quadrotors' yaw (ENU, from +x)
    attitudes: np.ndarray | None = None  #: (T, N, 3) rad: roll, pitch, yaw
    attitude_refs: np.ndarray | None = None  #: (T, N, 2) rad: the roll and pitch the attitude loop is asked for
    wheel_speeds: np.ndarray | None = None  #: (T, N, 2) m/s: robots' left and right wheels
    duties: np.ndarray | None = None  #: (T, N, 4) %: quadrotors' PWM duty of each motor
    limits: dict[str, Any] = field(default_factory=dict)
    model: str = "vehicles"  #: what ran the agents, for the summary

    def consensus_at(self) -> np.ndarray:
        """Whether :func:`in_consensus` holds at every recorded time."""
        kinds = [a.kind for a in self.mission.agents]
        return in_consensus(kinds, self.positions, self.mission.tolerance_m)

    def time_to_consensus(self) -> float | None:
        """First recorded time after which the consensus criterion holds to the end."""
        if len(self.times) == 0:
            return None
        ok = self.consensus_at()
        if not ok[-1]:
            return None
        failing = np.flatnonzero(~ok)
        return 0.0 if len(failing) == 0 else float(self.times[failing[-1] + 1])

    def summary(self) -> dict[str, Any]:
        """The ideal summary plus the model used and the limits seen."""
        out = super().summary()
        out["model"] = self.model
        out.update(self.limits)
        return out
