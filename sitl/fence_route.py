"""The shortest horizontal path round a geofence's zones, for PX4's return mode.

PX4's direct return flies straight home unless the fence is in the way; then its geofence
avoidance planner (a visibility graph searched with Dijkstra) gives the corners to fly
through. :func:`route` is that planner in the arena frame (x east, y north, m). The nodes are
the start, the goal and the zones' corners moved a margin into the free side (miter pushes,
cut square past :data:`MITER_LIMIT` margins; an exclusion circle as the circumscribing
:data:`CIRCLE_SIDES`-gon of r + margin). A leg is taken when it keeps :data:`CLEARANCE`
margins from every original zone (exact distances, so overlapping or folded offsets stay
right; a passage 1.8 margins wide is open). Start and goal must be allowed; one inside a
zone's margin band keeps, on its leg, the distance it already has.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

CIRCLE_SIDES = 16
"""Sides of the polygon that stands for an exclusion circle in the graph."""

MITER_LIMIT = 3.0
"""Longest vertex push, in margins, before a convex corner is cut square."""

CLEARANCE = 0.9
"""Fraction of the margin a leg must keep from every zone."""

_EPS = 1e-6
"""Geometric tolerance, m."""


@dataclass(frozen=True)
class Zones:
    """A fence's zones in the arena frame (x east, y north, metres)."""

    inclusion_polygons: tuple[np.ndarray, ...] = ()  # each (k, 2), k >= 3, either winding
    exclusion_polygons: tuple[np.ndarray, ...] = ()
    inclusion_circles: tuple[tuple[float, float, float], ...] = ()  # (x, y, radius)
    exclusion_circles: tuple[tuple[float, float, float], ...] = ()


def inside(zones: Zones, point) -> bool:
    """Whether (x, y) is allowed: within every inclusion zone (if any) and outside every exclusion zone."""
    p = np.asarray(point, dtype=float)
    return all(zone.clearance(p) > 0.0 for zone in _zones(zones))


def route(zones: Zones, start, goal, margin_m: float = 5.0) -> list[tuple[float, float]] | None:
    """The corners to fly from start to goal, ending with goal (start not included); [goal]
    when the straight line is clear; None when no path exists (or start/goal not allowed)."""
    if margin_m <= 0.0:
        raise ValueError(f"margin must be > 0 m, got {margin_m}")
    shapes = _zones(zones)
    ends = [np.asarray(start, dtype=float), np.asarray(goal, dtype=float)]
    ends_clearance = [np.array([z.clearance(p) for z in shapes]) for p in ends]
    if any((c <= 0.0).any() for c in ends_clearance):
        return None
    goal_corner = (float(ends[1][0]), float(ends[1][1]))
    clear = CLEARANCE * margin_m
    corners = [
        node
        for z in shapes
        for node in z.nodes(margin_m)
        if all(other.clearance(node) >= clear - _EPS for other in shapes)
    ]
    nodes = ends + corners
    # Per node and zone, the clearance its legs must keep (the ends keep what they have).
    need = [np.minimum(clear, c) for c in ends_clearance] + [np.full(len(shapes), clear)] * len(corners)

    def leg_ok(i: int, j: int) -> bool:
        required = np.maximum(np.minimum(need[i], need[j]) - _EPS, _EPS)
        return all(z.segment_clearance(nodes[i], nodes[j]) >= r for z, r in zip(shapes, required))

    if leg_ok(0, 1):
        return [goal_corner]
    return _dijkstra(nodes, leg_ok, goal_corner)


def _dijkstra(nodes, leg_ok, goal_corner) -> list[tuple[float, float]] | None:
    """Shortest path from node 0 to node 1, testing legs lazily; None if unreachable."""
    n = len(nodes)
    xy = np.array(nodes)
    dist = [math.inf] * n
    prev = [-1] * n
    settled = [False] * n
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if settled[u]:
            continue
        settled[u] = True
        if u == 1:
            break
        lengths = np.hypot(*(xy - xy[u]).T)
        for v in range(n):
            if not settled[v] and d + lengths[v] < dist[v] and leg_ok(u, v):
                dist[v] = d + lengths[v]
                prev[v] = u
                heapq.heappush(heap, (dist[v], v))
    if not settled[1]:
        return None
    path = []
    v = prev[1]
    while v != 0:
        path.append((float(xy[v, 0]), float(xy[v, 1])))
        v = prev[v]
    return path[::-1] + [goal_corner]


class _Polygon:
    """A polygonal zone: signed clearance of points, clearance of segments, offset corners."""

    def __init__(self, vertices, inclusion: bool):
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2:
            raise ValueError(f"polygon must be (k, 2), got shape {v.shape}")
        v = v[np.any(v != np.roll(v, 1, axis=0), axis=1)]  # repeated and closing vertices
        if len(v) < 3:
            raise ValueError("polygon needs at least 3 distinct vertices")
        area2 = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
        if abs(area2) < _EPS:
            raise ValueError("polygon has no area")
        self.p = v if area2 > 0 else v[::-1]  # counter-clockwise
        self.next = np.roll(self.p, -1, axis=0)
        self.edges = self.next - self.p
        self.lengths2 = np.einsum("ij,ij->i", self.edges, self.edges)
        self.inclusion = inclusion

    def _contains(self, q: np.ndarray) -> bool:
        """Ray casting; meaningless on the boundary, where the distance is zero anyway."""
        y0, y1 = self.p[:, 1], self.next[:, 1]
        s = ((y0 > q[1]) != (y1 > q[1])).nonzero()[0]
        x_cross = self.p[s, 0] + (q[1] - y0[s]) * (self.next[s, 0] - self.p[s, 0]) / (y1[s] - y0[s])
        return bool(np.count_nonzero(q[0] < x_cross) % 2)

    def _boundary_distance(self, q: np.ndarray) -> float:
        t = np.clip(np.einsum("ij,ij->i", q - self.p, self.edges) / self.lengths2, 0.0, 1.0)
        return float(np.min(np.hypot(*(q - self.p - t[:, None] * self.edges).T)))

    def clearance(self, q: np.ndarray) -> float:
        """Distance to the boundary, negative on the forbidden side."""
        d = self._boundary_distance(q)
        return d if self._contains(q) == self.inclusion else -d

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Distance from segment ab to the boundary (0 if it crosses); ends on the allowed side."""
        d = b - a
        cross_p = d[0] * (self.p[:, 1] - a[1]) - d[1] * (self.p[:, 0] - a[0])
        cross_a = self.edges[:, 0] * (a[1] - self.p[:, 1]) - self.edges[:, 1] * (a[0] - self.p[:, 0])
        cross_b = self.edges[:, 0] * (b[1] - self.p[:, 1]) - self.edges[:, 1] * (b[0] - self.p[:, 0])
        if np.any((cross_p * np.roll(cross_p, -1) < 0.0) & (cross_a * cross_b < 0.0)):
            return 0.0
        dd = float(d @ d)
        t = np.clip((self.p - a) @ d / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(self.p))
        vertex = float(np.min(np.hypot(*(self.p - a - t[:, None] * d).T)))
        return min(vertex, self._boundary_distance(a), self._boundary_distance(b))

    def nodes(self, margin: float) -> list[np.ndarray]:
        """The vertices moved by ``margin`` into the allowed side (see the module docstring)."""
        ring = self.p[::-1] if self.inclusion else self.p  # allowed side on the right of each edge
        out = []
        for i in range(len(ring)):
            v = ring[i]
            u1 = _unit(v - ring[i - 1])
            u2 = _unit(ring[(i + 1) % len(ring)] - v)
            n1, n2 = np.array([u1[1], -u1[0]]), np.array([u2[1], -u2[0]])
            bisector = n1 + n2
            half = float(np.hypot(*bisector)) / 2.0  # sin(half interior angle)
            convex = u1[0] * u2[1] - u1[1] * u2[0] >= 0.0  # corner bulges into the allowed side
            if convex and half * MITER_LIMIT < 1.0:
                out += [v + margin * (n1 + u1), v + margin * (n2 - u2)]
            elif half > 0.0:
                out.append(v + bisector / (2.0 * half) * min(margin / half, MITER_LIMIT * margin))
        return out


class _Circle:
    """A circular zone: signed clearance of points, clearance of segments, corners."""

    def __init__(self, circle, inclusion: bool):
        x, y, r = (float(c) for c in circle)
        if r <= 0.0:
            raise ValueError(f"circle radius must be > 0 m, got {r}")
        self.c, self.r, self.inclusion = np.array([x, y]), r, inclusion

    def clearance(self, q: np.ndarray) -> float:
        """Distance to the rim, negative on the forbidden side."""
        d = float(np.hypot(*(q - self.c))) - self.r
        return -d if self.inclusion else d

    def segment_clearance(self, a: np.ndarray, b: np.ndarray) -> float:
        """Least distance from segment ab to the rim; ends on the allowed side."""
        if self.inclusion:  # the farther end is nearest the rim
            return self.r - max(float(np.hypot(*(a - self.c))), float(np.hypot(*(b - self.c))))
        d = b - a
        dd = float(d @ d)
        t = min(max(float((self.c - a) @ d) / dd, 0.0), 1.0) if dd > 0 else 0.0
        return float(np.hypot(*(a + t * d - self.c))) - self.r

    def nodes(self, margin: float) -> list[np.ndarray]:
        """An exclusion circle's circumscribing 16-gon at r + margin; none for an inclusion."""
        if self.inclusion:
            return []
        radius = (self.r + margin) / math.cos(math.pi / CIRCLE_SIDES)
        angles = 2.0 * math.pi * np.arange(CIRCLE_SIDES) / CIRCLE_SIDES
        return list(self.c + radius * np.column_stack([np.cos(angles), np.sin(angles)]))


def _zones(zones: Zones) -> list[_Polygon | _Circle]:
    return (
        [_Polygon(p, inclusion=True) for p in zones.inclusion_polygons]
        + [_Polygon(p, inclusion=False) for p in zones.exclusion_polygons]
        + [_Circle(c, inclusion=True) for c in zones.inclusion_circles]
        + [_Circle(c, inclusion=False) for c in zones.exclusion_circles]
    )


def _unit(v: np.ndarray) -> np.ndarray:
    return v / float(np.hypot(*v))
