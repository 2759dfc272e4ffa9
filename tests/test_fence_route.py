"""The geofence avoidance planner: shortest legs round exclusion zones, inside inclusion zones.

Clearances are checked independently of the planner: each leg is sampled every 2 cm and
the samples' distances to the zone's boundary (with a ray-casting inside test) are taken;
the property test, with rectangles only, measures exact segment-to-box distances.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from sitl.fence_route import Zones, inside, route

MARGIN = 5.0
STEP = 0.02  # m between samples of a leg; a sampled distance is at most STEP/2 too large


def _square(x0, y0, x1, y1):
    return np.array([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], dtype=float)


def _samples(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(2, math.ceil(math.dist(a, b) / STEP) + 1)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _polygon_clearance(points, polygon):
    """Per point: distance to the polygon's boundary, negative inside."""
    p = np.asarray(polygon, float)
    q = np.roll(p, -1, axis=0)
    e = q - p
    rel = points[:, None, :] - p[None, :, :]
    t = np.clip((rel * e).sum(-1) / (e * e).sum(-1), 0.0, 1.0)
    d = np.linalg.norm(rel - t[..., None] * e, axis=-1).min(axis=1)
    x, y = points[:, :1], points[:, 1:]
    straddle = (p[:, 1] > y) != (q[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = p[:, 0] + (y - p[:, 1]) * e[:, 0] / e[:, 1]
    within = np.count_nonzero(straddle & (x < x_cross), axis=1) % 2 == 1
    return np.where(within, -d, d)


def _legs(start, path):
    corners = [tuple(start)] + path
    return list(itertools.pairwise(corners))


def _length(start, path):
    return sum(math.dist(a, b) for a, b in _legs(start, path))


def _min_clearance_from_polygon(start, path, polygon):
    return min(_polygon_clearance(_samples(a, b), polygon).min() for a, b in _legs(start, path))


def _min_clearance_from_circle(start, path, circle):
    x, y, r = circle
    return min(np.hypot(*(_samples(a, b) - (x, y)).T).min() - r for a, b in _legs(start, path))


def _min_depth_in_polygon(start, path, polygon):
    """Least distance inside the polygon's boundary along the path (negative if it leaves)."""
    return min(-_polygon_clearance(_samples(a, b), polygon).max() for a, b in _legs(start, path))


def _misses_box(a, b, box):
    """Whether segment ab misses the closed axis-aligned box (x0, y0, x1, y1) (Liang–Barsky)."""
    (ax, ay), (bx, by) = a, b
    t0, t1 = 0.0, 1.0
    sides = ((ax - bx, ax - box[0]), (bx - ax, box[2] - ax), (ay - by, ay - box[1]), (by - ay, box[3] - ay))
    for p, q in sides:
        if p == 0.0:
            if q < 0.0:
                return True
        elif p < 0.0:
            t0 = max(t0, q / p)
        else:
            t1 = min(t1, q / p)
    return t0 > t1


def test_clear_straight_line_is_goal_only():
    zones = Zones(exclusion_polygons=(_square(-20, 30, 20, 70),), exclusion_circles=((0.0, -60.0, 20.0),))
    assert route(zones, (-100.0, 0.0), (100.0, 0.0)) == [(100.0, 0.0)]
    assert route(Zones(), (3.0, 4.0), (-7.0, 1.5)) == [(-7.0, 1.5)]


def test_square_exclusion_detours_by_nearer_corners():
    square = _square(-20, -20, 20, 20)
    start, goal = (-100.0, 5.0), (100.0, 5.0)
    path = route(Zones(exclusion_polygons=(square,)), start, goal, MARGIN)
    assert path is not None and path[-1] == goal and len(path) >= 2
    assert _min_clearance_from_polygon(start, path, square) >= 0.9 * MARGIN - STEP
    far_side = [(-20 - MARGIN, -20 - MARGIN), (20 + MARGIN, -20 - MARGIN), goal]
    assert _length(start, path) < _length(start, far_side)
    assert _length(start, path) > math.dist(start, goal)
    assert all(y > 0 for _, y in path[:-1])


def test_circle_exclusion_kept_clear():
    circle = (0.0, 0.0, 30.0)
    start, goal = (-100.0, 3.0), (100.0, 3.0)
    path = route(Zones(exclusion_circles=(circle,)), start, goal, MARGIN)
    assert path is not None and path[-1] == goal
    assert _min_clearance_from_circle(start, path, circle) >= 0.9 * MARGIN - STEP
    # The 16-gon at r + margin is within a few percent of the tangent-arc-tangent path.
    tangent = math.sqrt(100.0**2 - 35.0**2)
    arc = 35.0 * (math.pi - 2.0 * math.acos(35.0 / 100.0))
    assert _length(start, path) < 1.03 * (2.0 * tangent + arc)


def test_inclusion_forbids_nearer_side():
    square = _square(-20, -20, 20, 20)
    start, goal = (-100.0, -5.0), (100.0, -5.0)
    free = route(Zones(exclusion_polygons=(square,)), start, goal, MARGIN)
    assert free is not None and all(y < 0 for _, y in free[:-1])  # nearer below
    fence = _square(-150, -28, 150, 100)[::-1]  # clockwise: either winding is taken
    zones = Zones(inclusion_polygons=(fence,), exclusion_polygons=(square,))
    path = route(zones, start, goal, MARGIN)
    assert path is not None and path[-1] == goal
    assert all(y > 0 for _, y in path[:-1])
    assert _min_depth_in_polygon(start, path, fence) >= 0.9 * MARGIN - STEP
    assert _min_clearance_from_polygon(start, path, square) >= 0.9 * MARGIN - STEP


def _c_shape(gap):
    """A square ring 100 m across, walls 10 m thick, with a channel ``gap`` wide in its east wall."""
    g = gap / 2.0
    return np.array(
        [(50, g), (50, 50), (-50, 50), (-50, -50), (50, -50), (50, -g),
         (40, -g), (40, -40), (-40, -40), (-40, 40), (40, 40), (40, g)],
        dtype=float,
    )  # fmt: skip


RING = tuple(
    _square(*box) for box in ((-50, 40, 50, 50), (-50, -50, 50, -40), (-50, -40, -40, 40), (40, -40, 50, 40))
)


@pytest.mark.parametrize(
    "zones, goal",
    [
        pytest.param(Zones(exclusion_polygons=RING), (0.0, 0.0), id="goal-ringed-by-exclusions"),
        pytest.param(Zones(exclusion_polygons=(_c_shape(6.0),)), (0.0, 0.0), id="gap-narrower-than-1.8-margins"),
        pytest.param(Zones(inclusion_polygons=(_square(-150, -150, 150, 150),)), (200.0, 0.0), id="outside-inclusion"),
        pytest.param(Zones(inclusion_circles=((0.0, 0.0, 150.0),)), (0.0, 160.0), id="outside-inclusion-circle"),
        pytest.param(Zones(exclusion_circles=((0.0, 0.0, 20.0),)), (5.0, 5.0), id="inside-exclusion"),
    ],
)
def test_no_path_is_none(zones, goal):
    assert route(zones, (100.0, 1.0), goal, MARGIN) is None


def test_gap_wider_than_two_margins_is_flown_through():
    c_shape = _c_shape(14.0)
    start = (100.0, 1.0)
    path = route(Zones(exclusion_polygons=(c_shape,)), start, (0.0, 0.0), MARGIN)
    assert path is not None and path[-1] == (0.0, 0.0)
    assert _min_clearance_from_polygon(start, path, c_shape) >= 0.9 * MARGIN - STEP
    assert _length(start, path) < 110.0  # through the channel, not round a wall


def test_sharp_spike_is_cleared_round_its_tip():
    spike = np.array([(0.0, -4.0), (100.0, 0.0), (0.0, 4.0)])  # a 4.6 degree tip at (100, 0)
    start, goal = (90.0, 30.0), (90.0, -30.0)
    path = route(Zones(exclusion_polygons=(spike,)), start, goal, MARGIN)
    assert path is not None
    assert _min_clearance_from_polygon(start, path, spike) >= 0.9 * MARGIN - STEP
    assert max(x for x, _ in path) < 100.0 + 2.0 * MARGIN  # cut square, not a 125 m miter


def test_start_in_margin_band_leaves_it():
    square = _square(-20, -20, 20, 20)
    start, goal = (-10.0, 22.0), (10.0, -60.0)  # 2 m from the north wall
    zones = Zones(exclusion_polygons=(square,))
    assert inside(zones, start) and not inside(zones, (0.0, 0.0)) and not inside(zones, (20.0, 0.0))
    path = route(zones, start, goal, MARGIN)
    assert path is not None and path[-1] == goal
    assert _min_clearance_from_polygon(start, path[:1], square) >= 2.0 - STEP
    assert _min_clearance_from_polygon(path[0], path[1:], square) >= 0.9 * MARGIN - STEP


rectangles = st.lists(
    st.tuples(
        st.floats(-100.0, 40.0), st.floats(-100.0, 40.0), st.floats(10.0, 60.0), st.floats(10.0, 60.0)
    ).map(lambda r: (r[0], r[1], r[0] + r[2], r[1] + r[3])),
    min_size=1,
    max_size=3,
)
west = st.tuples(st.floats(-200.0, -50.0), st.floats(-200.0, 200.0))  # start and goal either side
east = st.tuples(st.floats(50.0, 200.0), st.floats(-200.0, 200.0))  # of the middle: many lines blocked


def _grown(box, by):
    return (box[0] - by, box[1] - by, box[2] + by, box[3] + by)


def _segment_box_distance(a, b, box):
    """Exact distance from segment ab to the axis-aligned box: its ends to the box, the box's corners to it."""
    if not _misses_box(a, b, box):
        return 0.0
    a, b = np.asarray(a, float), np.asarray(b, float)
    ends = min(math.dist(p, np.clip(p, box[:2], box[2:])) for p in (a, b))
    d = b - a
    corners = np.array([(box[0], box[1]), (box[2], box[1]), (box[2], box[3]), (box[0], box[3])])
    t = np.clip((corners - a) @ d / max(d @ d, 1e-300), 0.0, 1.0)
    return min(ends, np.hypot(*(corners - a - t[:, None] * d).T).min())


@settings(max_examples=100, deadline=None)
@given(rectangles, west, east)
# ray on a rounded corner
@example(boxes=[(6.0, 2.2341440727863587e-27, 16.0, 10.0)], start=(0.0, 0.0), goal=(0.0, 0.0))
def test_random_rectangles_paths_clear_every_rectangle(boxes, start, goal):
    for p in (start, goal):
        assume(all(_misses_box(p, p, _grown(box, MARGIN)) for box in boxes))
    polygons = tuple(_square(*box) for box in boxes)
    path = route(Zones(exclusion_polygons=polygons), start, goal, MARGIN)
    if all(_misses_box(start, goal, _grown(box, MARGIN)) for box in boxes):
        assert path == [goal]
    if path is not None:
        assert path[-1] == goal
        for a, b in _legs(start, path):
            assert all(_segment_box_distance(a, b, box) >= 0.9 * MARGIN - 1e-6 for box in boxes)


def test_px4_return_case():
    """PX4's own avoidance test, in metres east/north of home: back from the last waypoint."""
    polygon = np.array([(-658.4, 149.7), (-160.6, 92.4), (-98.7, -110.2), (-285.6, -97.3)])
    circle = (-207.6, -271.4, 111.05)
    fence = np.array([(-786.6, 247.9), (-0.3, 242.7), (493.6, -557.4), (-553.9, -456.4)])
    zones = Zones(inclusion_polygons=(fence,), exclusion_polygons=(polygon,), exclusion_circles=(circle,))
    start, home = (-418.4, -363.1), (0.0, 0.0)
    assert inside(zones, start) and inside(zones, home)
    path = route(zones, start, home, MARGIN)
    assert path is not None and path[-1] == home and len(path) >= 2
    assert _min_clearance_from_polygon(start, path, polygon) >= 0.9 * MARGIN - STEP
    assert _min_clearance_from_circle(start, path, circle) >= 0.9 * MARGIN - STEP
    assert _min_depth_in_polygon(start, path, fence) >= 0.9 * MARGIN - STEP
    assert _length(start, path) < 1.2 * math.dist(start, home)
