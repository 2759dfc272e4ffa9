"""The world's barrier (mission.wire.lockstep): nobody runs past a grant, every participant
reaches a boundary before anyone goes on, contacts are resolved there, the pace holds,
and a silent participant is dropped after the time-out, never hanging the rest."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mission.dialect.world import EVERY_DATAGRAM, GROUND_STATION, QUAD, ROVER, Grant, Join, Reached, WorldState
from mission.maths.linear_agents import QballX4, Qbot
from mission.wire.lockstep import FLOOR_CONTACT_M, GRANT_BUDGET_US, Lockstep, closest_gap
from sitl.robot import separate


class Fleet:
    """Scripted participants: vehicles that report every grant at once, in a given order."""

    def __init__(self, lockstep, roles, station=False):
        self.ls, self.roles = lockstep, roles
        self.grants = {i: [] for i in roles}
        self.acts, self.states = [], []
        for i, role in roles.items():
            lockstep.join(Join(i, role, 0, float(i), 0.0), 0.0)
        if station:
            lockstep.join(Join(200, GROUND_STATION), 0.0)

    def run(self, wall, order=None, silent=(), next_us=0):
        """Poll, then answer every grant (in ``order``); returns what was sent."""
        out = self.ls.poll(wall)
        for item in out:
            if isinstance(item, WorldState):
                self.states.append(item)
            elif item.target == 200:
                self.acts.append(item)
            else:
                self.grants[item.target].append(item)
        for item in sorted((g for g in out if isinstance(g, Grant)), key=lambda g: (order or {}).get(g.target, 0)):
            if item.target in silent:
                continue
            if item.target == 200:
                self.ls.reached(Reached(200, item.time_us, next_us), wall)
            else:
                self.ls.reached(Reached(item.target, item.until_us, 0, float(item.target), 0.0), wall)
        return out


@given(st.integers(1, 6), st.permutations(range(1, 7)), st.booleans())
def test_nobody_runs_past_a_boundary_before_everyone_reached_it(n, order, station):
    ls = Lockstep(expected=n + station, speedup=None, max_step_us=None)
    fleet = Fleet(ls, {i: ROVER if i % 2 else QUAD for i in range(1, n + 1)}, station)
    for _ in range(20):
        fleet.run(0.0, {i: k for k, i in enumerate(order)})
    for i in range(1, n + 1):
        grants = fleet.grants[i]
        assert len(grants) >= 10
        assert all(a.until_us == b.time_us for a, b in zip(grants, grants[1:]))  # contiguous
        assert all(0 < g.until_us - g.time_us <= 20_000 for g in grants)
    ends = [[g.until_us for g in fleet.grants[i]] for i in range(1, n + 1)]
    assert all(e == ends[0] for e in ends)  # the same boundaries for all
    if station:
        assert [a.time_us for a in fleet.acts][:5] == [0, 20_000, 40_000, 60_000, 80_000]
        assert all(a.states == n for a in fleet.acts)


def test_time_holds_at_zero_until_everyone_expected_has_joined():
    ls = Lockstep(expected=3, speedup=None)
    ls.join(Join(1, ROVER), 0.0)
    ls.join(Join(2, ROVER), 0.0)
    assert ls.poll(100.0) == [] and ls.phase == "joining"
    ls.join(Join(3, QUAD), 100.0)
    assert {g.target for g in ls.poll(100.0)} == {1, 2, 3}


def test_the_ground_station_acts_on_every_state_at_the_boundary_and_may_ask_for_one():
    ls = Lockstep(expected=3, speedup=None, max_step_us=None)
    fleet = Fleet(ls, {1: ROVER, 2: QUAD}, station=True)
    fleet.run(0.0, next_us=5_000)  # acts at 0, asks for 5 ms
    for _ in range(3):
        fleet.run(0.0)
    assert [g.until_us for g in fleet.grants[1]][:2] == [5_000, 25_000]
    assert {(s.sysid, s.time_us) for s in fleet.states} >= {(1, 0), (2, 0), (1, 5_000), (2, 5_000)}


def test_the_ground_station_counts_reach_the_vehicles_in_their_grants():
    ls = Lockstep(expected=2, speedup=None)
    fleet = Fleet(ls, {1: ROVER}, station=True)
    fleet.run(0.0)
    ls.flow((0, 1), 7)
    fleet.run(0.0)
    assert [g.expect for g in fleet.grants[1]][-1] == 7


def test_a_ground_station_joining_a_running_world_restarts_the_vehicles_counts():
    """``concord gcs --world`` on a running fleet, a second one after the first quit, or
    the first resumed: the vehicles take what came once (EVERY_DATAGRAM) and count the
    station's datagrams from there, so nothing it sends is held back for a count of an
    earlier session."""
    ls = Lockstep(expected=1, speedup=None, timeout_s=1.0)
    fleet = Fleet(ls, {1: ROVER})
    fleet.run(0.0)
    assert fleet.grants[1][-1].expect == EVERY_DATAGRAM  # no station yet
    ls.join(Join(200, GROUND_STATION), 0.0)
    for _ in range(2):
        fleet.run(0.0)
    assert fleet.grants[1][-1].expect == EVERY_DATAGRAM  # the grant it became active at
    ls.flow((0, 1), 7)
    fleet.run(0.0)
    fleet.run(0.0)
    assert fleet.grants[1][-1].expect == 7
    for wall in (0.0, 0.5, 1.6, 1.7):
        fleet.run(wall, silent={200})  # the station goes silent, is dropped ...
    assert not ls.participants[(0, 200)].active and fleet.grants[1][-1].expect == EVERY_DATAGRAM
    ls.join(Join(200, GROUND_STATION), 2.0)  # ... and another station process takes its place
    for _ in range(3):
        fleet.run(2.1)
    assert ls.participants[(0, 200)].active
    ls.flow((0, 1), 3)  # its own count, from 0
    fleet.run(2.1)
    fleet.run(2.1)
    assert fleet.grants[1][-1].expect == 3


def test_a_vehicle_process_started_again_counts_the_stations_datagrams_afresh():
    ls = Lockstep(expected=2, speedup=None, timeout_s=1.0)
    fleet = Fleet(ls, {1: ROVER, 2: ROVER}, station=True)
    fleet.run(0.0)
    ls.flow((0, 2), 40)
    fleet.run(0.0)
    fleet.run(0.0)
    assert fleet.grants[2][-1].expect == 40
    for wall in (0.0, 0.5, 1.6, 1.7):
        fleet.run(wall, silent={2})
    assert not ls.participants[(0, 2)].active
    ls.join(Join(2, ROVER, 0, 2.0, 0.0), 2.0)  # a new process of vehicle 2
    for _ in range(3):
        fleet.run(2.1)
    assert EVERY_DATAGRAM in [g.expect for g in fleet.grants[2][-3:]]
    ls.flow((0, 2), 45)
    fleet.run(2.1)
    fleet.run(2.1)
    assert fleet.grants[2][-1].expect == 5  # only what came after its count started again


def test_without_a_ground_station_a_vehicle_takes_whatever_came_on_its_gcs_link():
    """A client on the GCS link that is not a participant (a pymavlink script) sends no
    counts: the grants say so, and the vehicle holds nothing back."""
    ls = Lockstep(expected=1, speedup=None)
    fleet = Fleet(ls, {1: ROVER})
    for _ in range(3):
        fleet.run(0.0)
    assert {g.expect for g in fleet.grants[1]} == {EVERY_DATAGRAM}


def test_robots_are_pushed_apart_at_the_boundary_and_told_where_they_are():
    ls = Lockstep(expected=2, speedup=None, resolve=separate)
    for i, x in ((1, 0.0), (2, 0.1)):
        ls.join(Join(i, ROVER, 0, x, 0.0), 0.0)
    grants = {g.target: g for g in ls.poll(0.0)}
    x1, x2 = grants[1].x, grants[2].x
    assert abs(abs(x2 - x1) - 0.34) < 1e-4 and grants[1].y == grants[2].y == 0.0


def test_a_quadrotor_on_the_floor_is_its_cage_and_one_in_the_air_passes_over():
    """Below FLOOR_CONTACT_M a quadrotor is a disc its cage wide (QballX4.cage_diameter_m)
    that robots bump into; above it, it passes over them."""
    ls = Lockstep(expected=2, speedup=None, resolve=separate)
    ls.join(Join(1, ROVER, 0, 0.0, 0.0), 0.0)
    ls.join(Join(2, QUAD, 0, 0.3, 0.0), 0.0)  # on the floor (a JOIN is at z = 0)
    grants = {g.target: g for g in ls.poll(0.0)}
    contact = 0.5 * (Qbot().diameter_m + QballX4().cage_diameter_m)
    assert abs(grants[2].x - grants[1].x - contact) < 1e-4
    end = grants[1].until_us
    ls.reached(Reached(1, end, 0, 0.0, 0.0, 0.0), 0.0)
    ls.reached(Reached(2, end, 0, 0.0, 0.0, FLOOR_CONTACT_M + 0.4), 0.0)  # right above the robot
    grants = {g.target: g for g in ls.poll(0.0) if isinstance(g, Grant)}
    assert math.isnan(grants[1].x) and math.isnan(grants[2].x)


def test_pacing_holds_simulated_time_to_the_speedup():
    ls = Lockstep(expected=1, speedup=2.0)
    fleet = Fleet(ls, {1: ROVER})
    wall, granted = 0.0, []
    while wall < 10.0:
        granted += fleet.run(wall)
        wall += 0.001
    assert abs(granted[-1].until_us / 1e6 - 20.0) <= 0.04
    assert abs(ls.real_time_factor - 2.0) < 0.05


def test_a_silent_participant_is_dropped_after_the_timeout_and_rejoins_when_it_speaks():
    ls = Lockstep(expected=2, speedup=None, timeout_s=1.0)
    fleet = Fleet(ls, {1: ROVER, 2: ROVER})
    fleet.run(0.0)
    fleet.run(0.0, silent={2})  # 2 stops answering
    assert fleet.run(0.5) == []  # the others wait ...
    fleet.run(1.01)  # ... no longer than the time-out
    assert ls.participants[(0, 2)].active is False
    assert [e.kind for e in ls.events].count("dropped") == 1
    before = len(fleet.grants[1])
    fleet.run(1.02)
    assert len(fleet.grants[1]) > before  # the rest go on without it
    stale = fleet.grants[2][-1]
    ls.reached(Reached(2, stale.until_us, 0, 5.0, 0.0), 1.5)  # resumed: its late report
    for _ in range(3):
        fleet.run(1.6)
    assert ls.participants[(0, 2)].active and fleet.grants[2][-1].time_us > stale.until_us
    assert [e.kind for e in ls.events].count("rejoined") == 1


def test_reports_out_of_turn_are_refused_not_taken():
    ls = Lockstep(expected=1, speedup=None)
    fleet = Fleet(ls, {1: ROVER})
    fleet.run(0.0)
    ls.reached(Reached(1, 123, 0), 0.0)
    ls.reached(Reached(9, 0, 0), 0.0)
    assert ls.refused == {"not the boundary": 1, "not joined": 1}


def test_a_stalled_pace_does_not_race_to_catch_up():
    ls = Lockstep(expected=1, speedup=1.0, timeout_s=1.0, max_step_us=None)
    fleet = Fleet(ls, {1: ROVER})
    fleet.run(0.0)
    fleet.run(0.02)
    fleet.run(30.0)  # the machine stalled for half a minute
    out = fleet.run(30.001)
    assert out == []  # the next grant waits for its own pace, not one burst to 30 s
    assert np.isclose(fleet.grants[1][-1].until_us / 1e6, 0.06)


@given(st.floats(0.34, 2.0), st.integers(20_000, 500_000))
def test_grants_grow_only_while_no_two_robots_can_meet_within_them(distance, max_step):
    ls = Lockstep(expected=3, speedup=None, max_step_us=max_step)
    ls.join(Join(1, ROVER, 0, 0.0, 0.0), 0.0)
    ls.join(Join(2, ROVER, 0, distance, 0.0), 0.0)
    ls.join(Join(3, QUAD, 0, 100.0, 0.0), 0.0)  # a quadrotor on the floor far from them changes nothing
    (grant, *_) = ls.poll(0.0)
    step = grant.until_us - grant.time_us
    longest = ls.longest_us()
    assert longest == max(1, min(max_step, GRANT_BUDGET_US // 3) // 20_000) * 20_000  # a whole number of contact steps
    assert 20_000 <= step <= longest and step % 20_000 == 0
    closing = 2 * 0.5 * step / 1e6  # both at the wheel limit, head on
    assert step == 20_000 or distance - 0.34 >= closing - 1e-9  # no contact can happen inside a long grant
    if distance - 0.34 >= 2 * 0.5 * longest / 1e6:
        assert step == longest


@pytest.mark.parametrize("vehicles, speedup, longest_ms", [
    (1, None, 1000), (10, None, 1000), (100, None, 1000), (200, None, 500), (300, None, 320), (1000, None, 100),
    (2000, None, 100), (1, 1.0, 100), (1, 0.1, 100), (1, 5.0, 500), (1, 20.0, 1000), (400, 20.0, 240)])
def test_a_long_grant_stays_within_a_hundred_vehicle_seconds_and_a_tenth_of_a_second_of_wall_time(
        vehicles, speedup, longest_ms):
    ls = Lockstep(expected=vehicles, speedup=speedup)
    for sysid in range(1, vehicles + 1):
        ls.join(Join(sysid, QUAD, 0, 10.0 * sysid, 0.0), 0.0)
    (grant, *_) = ls.poll(0.0)
    assert ls.longest_us() == longest_ms * 1000
    assert grant.until_us - grant.time_us == longest_ms * 1000  # quadrotors on the floor, far apart


def test_a_lone_vehicle_gets_the_longest_grant_and_an_asked_boundary_cuts_it():
    ls = Lockstep(expected=2, speedup=None, max_step_us=100_000)
    fleet = Fleet(ls, {1: QUAD}, station=True)
    fleet.run(0.0, next_us=30_000)
    for _ in range(4):
        fleet.run(0.0)
    assert [g.until_us for g in fleet.grants[1]][:2] == [30_000, 130_000]


def test_the_ground_station_acts_only_at_the_boundaries_it_asks_for():
    ls = Lockstep(expected=2, speedup=None, max_step_us=None)
    fleet = Fleet(ls, {1: ROVER}, station=True)
    for _ in range(12):
        fleet.run(0.0, next_us=ls.time_us + 60_000)  # each act asks for the next one 60 ms on
    acts = [a.time_us for a in fleet.acts]
    assert acts[:3] == [0, 60_000, 120_000]
    assert [g.until_us for g in fleet.grants[1]][:6] == [20_000, 40_000, 60_000, 80_000, 100_000, 120_000]


def test_once_every_participant_is_dropped_time_holds_until_one_speaks_again():
    """A world whose only vehicle died used to run on alone, as fast as it could, inside one
    poll() (deaf to signals, its memory growing); it now waits, and takes the vehicle back."""
    ls = Lockstep(expected=1, speedup=None, timeout_s=1.0)
    fleet = Fleet(ls, {1: ROVER})
    fleet.run(0.0)
    for wall in (0.5, 1.6, 1.7):
        fleet.run(wall, silent={1})
    assert not ls.participants[(0, 1)].active
    held = ls.time_us
    for wall in (2.0, 3.0, 10.0):
        assert ls.poll(wall) == [] and ls.time_us == held
    ls.reached(Reached(1, ls.participants[(0, 1)].time_us), 11.0)  # it speaks again: it rejoins
    assert [g.target for g in ls.poll(11.0)] == [1]


@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.sampled_from([0.34, 0.7])), min_size=2, max_size=60))
def test_the_closest_gap_from_a_k_d_tree_is_the_dense_one(discs):
    """Issue 32 item 3: the world's next grant from an O(N log N) search, the same as the
    N × N matrix it replaced (28 ms a grant at 1000 robots; the tree's 0.6 ms)."""
    xy, sizes = np.array([d[:2] for d in discs]), np.array([d[2] for d in discs])
    dense = np.linalg.norm(xy[:, None] - xy[None], axis=-1) - 0.5 * (sizes[:, None] + sizes[None])
    assert closest_gap(xy, sizes) == pytest.approx(dense[np.triu_indices(len(discs), 1)].min(), abs=1e-12)
