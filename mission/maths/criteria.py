"""When a fleet of vehicles has reached consensus: the simulator's criterion, which the
ground station applies to the live fleet too (:func:`reached`).

In a rendezvous, robots, which cannot overlap, are done when every robot's edge touches
another's within :data:`TOUCH_SLACK_M` (Section 3.5.1) and the robots touching form one
group; quadrotors when they are within the mission's tolerance of the group: inside the
robots' spread around their centroid (plus the tolerance), or of each other when there
is no robot (:func:`in_consensus`). A protocol that holds a shape instead
(:meth:`~mission.protocols.base.Protocol.shape`) is done when every agent's x_i − d_i,
where it puts the shape, is within the tolerance of every other's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree
from scipy.spatial.distance import pdist

from mission.files.summary import RunSummary
from mission.maths.ideal import IdealRun, spreads
from mission.maths.linear_agents import Qbot
from mission.vocabulary import Kind

if TYPE_CHECKING:
    from mission.files.missionfile import Mission

TOUCH_SLACK_M = 0.05  #: edges within 5 cm count as touching (Section 3.5.1)


def max_pairwise_distance(xy: np.ndarray) -> float:
    """The disagreement max_ij ‖x_i − x_j‖ of the positions ``xy`` (N, d), m; NaN for fewer
    than two."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 2:
        return float("nan")
    return float(pdist(xy).max())  # (N²/2 distances, not an N × N × d array: 1000 agents are 4 MB)


def _touching_as_one(robots: np.ndarray, reach_m: float) -> bool:
    """Whether robots at ``robots`` (N, 2) form one group of neighbours within ``reach_m``
    (their pairs from a k-d tree: O(N log N), not an N × N matrix)."""
    n = len(robots)
    if not np.isfinite(robots).all():  # a robot not placed yet touches nobody
        return False
    pairs = cKDTree(robots).query_pairs(reach_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return bool(connected_components(graph, directed=False, return_labels=False) == 1)


def relative(mission: Mission, xy: np.ndarray, ids: Sequence[int] | None = None) -> np.ndarray:
    """Positions ``xy`` (..., N, 2) of the agents ``ids`` (None: all, in ``[[agents]]`` order)
    less the protocol's shape d_i: where each puts the group (``xy`` itself for a rendezvous)."""
    shape = mission.protocol.shape(mission)
    if shape is None:
        return np.asarray(xy, dtype=float)
    rows = [mission.ids.index(i) for i in ids] if ids is not None else slice(None)
    shifted: np.ndarray = np.asarray(xy, dtype=float) - np.asarray(shape, dtype=float)[rows]
    return shifted


def reached(mission: Mission, kinds: Sequence[str], xy: np.ndarray, ids: Sequence[int] | None = None) -> np.ndarray:
    """Whether the agents ``ids`` of ``kinds`` at ``xy`` ((T, N, 2), or (N, 2): a 0-d array) are
    where ``mission``'s protocol takes them: :func:`in_consensus`, or for a shape every
    x_i − d_i within the tolerance of every other."""
    if mission.protocol.shape(mission) is None:
        return in_consensus(kinds, xy, mission.tolerance_m)
    rel = relative(mission, xy, ids)
    single = rel.ndim == 2
    spread = spreads(rel[None] if single else rel)
    return np.asarray(spread[0] if single else spread) < mission.tolerance_m


def in_consensus(kinds: Sequence[str], positions: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Whether the criterion holds for agents of ``kinds`` ("rover"/"quad") at horizontal
    ``positions`` (T, N, 2) m (or (N, 2) for one instant: then a 0-d array)."""
    xy = np.asarray(positions, dtype=float)
    single = xy.ndim == 2
    xy = xy[None] if single else xy
    kind_of = np.asarray(kinds)
    robots, quads = kind_of == Kind.ROVER, kind_of == Kind.QUAD
    d = Qbot().diameter_m
    ok = np.ones(len(xy), dtype=bool)
    if robots.sum() > 1:
        ok &= np.array([_touching_as_one(row, d + TOUCH_SLACK_M) for row in xy[:, robots]])
    if quads.any():
        if robots.any():
            centre = xy[:, robots].mean(axis=1)
            reach = np.linalg.norm(xy[:, robots] - centre[:, None], axis=-1).max(axis=1) + tolerance_m
            ok &= (np.linalg.norm(xy[:, quads] - centre[:, None], axis=-1) <= reach[:, None]).all(axis=1)
        else:
            ok &= spreads(xy[:, quads]) < tolerance_m
    return ok[0] if single else ok


@dataclass
class VehicleRun(IdealRun):
    """A run with vehicles (in-process or over MAVLink): an :class:`~mission.maths.ideal.IdealRun`
    (what reports draw) with the vehicles' series (NaN where an agent has none), consensus
    by :func:`reached`, and the physical limits seen."""

    altitudes: np.ndarray | None = None  #: (T, N) m
    velocities: np.ndarray | None = None  #: (T, N, 2) m/s, horizontal
    headings: np.ndarray | None = None  #: (T, N) rad: robots' θ, quadrotors' yaw (ENU, from +x)
    attitudes: np.ndarray | None = None  #: (T, N, 3) rad: roll, pitch, yaw
    attitude_refs: np.ndarray | None = None  #: (T, N, 2) rad: the roll and pitch the attitude loop is asked for
    wheel_speeds: np.ndarray | None = None  #: (T, N, 2) m/s: robots' left and right wheels
    duties: np.ndarray | None = None  #: (T, N, 4) %: quadrotors' PWM duty of each motor
    limits: RunSummary = field(default_factory=lambda: RunSummary())
    model: str = "vehicles"  #: what ran the agents, for the summary

    def consensus_at(self) -> np.ndarray:
        """Whether the consensus criterion (:func:`reached`) holds at every recorded time."""
        kinds = [a.kind for a in self.mission.agents]
        return reached(self.mission, kinds, self.positions[..., :2])

    def time_to_consensus(self) -> float | None:
        """First recorded time after which the consensus criterion holds to the end."""
        if len(self.times) == 0:
            return None
        ok = self.consensus_at()
        if not ok[-1]:
            return None
        failing = np.flatnonzero(~ok)
        return 0.0 if len(failing) == 0 else float(self.times[failing[-1] + 1])

    def summary(self) -> RunSummary:
        """The ideal summary plus the model used and the limits seen."""
        out = super().summary()
        out["model"] = self.model
        out.update(self.limits)
        return out
