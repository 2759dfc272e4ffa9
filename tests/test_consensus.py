"""sitl.consensus: the vehicle's side of a consensus mission, driven through a real Autopilot.

A scripted ground station sends Concord messages (built with the dialect's MAVLink
classes, many of them packed to bytes and parsed back as a pymavlink peer's would be)
and ticks the autopilot in simulated time.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.dialect import concord as M
from mission.dialect.consensus import (
    BROADCAST,
    DELIVERY,
    MISSION_END,
    NEIGHBOUR,
    OWN,
    ROUND,
    MissionSetup,
    StateVector,
    decode,
)
from mission.protocols import protocol_id
from mission.protocols.event_triggered.trigger import EventAgent
from mission.protocols.parts import Motion
from mission.wire.modes import Mode
from sitl.autopilot import Autopilot
from sitl.consensus import ABORTED, DONE, IDLE, PAUSED, READY, RUNNING, VehicleConsensus, install
from sitl.robot import simulate
from sitl.rotate_run import LqrRotateRun, RotateRunConfig

NAN = math.nan
PEER = M.MAVLink(None, srcSystem=255, srcComponent=190)  # the scripted ground station
PARSER = M.MAVLink(None)


def wire(msg):
    """``msg`` packed to MAVLink 2 bytes and parsed back, as the vehicle's face receives it."""
    parsed = PARSER.parse_char(msg.pack(PEER))
    assert parsed is not None and parsed.get_type() == msg.get_type()
    return parsed


def setup_msg(sysid, protocol, mission_id=7, agents=4, h=5.0, sigma=NAN, offset=0.0, rotate=0.2, height=0.5):
    """CONCORD_SETUP for ``protocol`` (a name, or a number); the event-triggered one's p_i is (h, σ)."""
    number = protocol if isinstance(protocol, int) else protocol_id(protocol)
    parameters = (h, sigma) if protocol == "event-triggered" else ()
    return MissionSetup(sysid, mission_id, number, agents, offset, rotate, height, parameters).message()


def end_msg(sysid, state, mission_id=7):
    """CONCORD_SETUP with protocol 0: the mission ends in ``state``."""
    return M.MAVLink_concord_setup_message(sysid, 1 if sysid else 0, mission_id, MISSION_END, state, NAN, NAN, NAN,
                                           0, [0.0] * 32)


def _ms(seconds):
    return int(round(seconds * 1000))


def round_msg(sysid, k, t_k_s, t_next_s, own, count, beta=NAN, alpha=NAN, vel=None, mission_id=7, graph=0):
    """Round k's ROUND (β, and α, where given) and the vehicle's OWN state (x, y[, vx, vy])."""
    common = tuple(v for v in (beta, alpha) if not (isinstance(v, float) and math.isnan(v)))
    values = tuple(float(c) for c in own) + (tuple(float(c) for c in vel) if vel is not None else ())
    return [StateVector(sysid, mission_id, 0, ROUND, k, _ms(t_k_s), common, t_next_ms=_ms(t_next_s), count=count,
                        graph=graph),
            StateVector(sysid, mission_id, 0, OWN, k, _ms(t_k_s), values, about=sysid)]


def neighbour_msg(sysid, k, j, weight, xy, mission_id=7, vel=None):
    values = tuple(float(c) for c in xy) + (tuple(float(c) for c in vel) if vel is not None else ())
    return StateVector(sysid, mission_id, 0, NEIGHBOUR, k, 0, values, about=j, weight=weight)


def forward_msg(sysid, sender, seq, xy, weight=NAN, axes=3, t_sample_s=0.0, mission_id=7):
    """A DELIVERY of ``sender``'s broadcast on ``axes`` (bit 1: x, bit 2: y)."""
    values = (float(xy[0]) if axes & 1 else NAN, float(xy[1]) if axes & 2 else NAN)
    return StateVector(sysid, mission_id, 0, DELIVERY, seq, int(t_sample_s * 1000), values, about=sender,
                       weight=weight)


class Rig:
    """One Autopilot with its consensus side, ticked in sim time; keeps what it sends."""

    def __init__(self, kind: str, sysid: int, start=(0.0, 0.0, 0.0)) -> None:
        self.ap = Autopilot(kind, start=start)
        self.c = install(self.ap, sysid)
        self.sysid = sysid
        self.step = 0
        self.sent: list[tuple[float, object]] = []

    @property
    def t(self) -> float:
        return self.step * self.ap.dt_s

    def send(self, msg, through_bytes: bool = True) -> None:
        """A message, or a list of them; a StateVector of protocol 0 is sent as the loaded setup's."""
        for one in msg if isinstance(msg, list) else [msg]:
            if isinstance(one, StateVector):
                if one.protocol == 0 and self.c.setup is not None:
                    one = dataclasses.replace(one, protocol=self.c.setup.protocol)
                one = one.message()
            self.ap.on_concord(self.t, wire(one) if through_bytes else one)

    def run(self, seconds: float, until=None) -> None:
        for _ in range(int(round(seconds / self.ap.dt_s))):
            self.step += 1
            self.ap.tick(self.t)
            self.sent += [(self.t, m) for m in self.ap.concord_outbox()]
            if until is not None and until(self):
                return

    def start_mission(self, msg) -> None:
        """Load ``msg``, arm and enter CONSENSUS."""
        self.send(msg)
        assert self.c.state == READY, self.c.problems
        assert self.ap.arm(self.t).accepted
        assert self.ap.set_mode(self.t, Mode.CONSENSUS).accepted
        assert self.c.state == RUNNING

    def of(self, kind: str) -> list[tuple[float, object]]:
        return [(t, m) for t, m in self.sent if m.get_type() == kind]

    def statuses(self):
        return self.of("CONCORD_STATUS")

    def broadcasts(self) -> list[tuple[float, StateVector]]:
        return [(t, decode(m)) for t, m in self.of("CONCORD_STATE_VECTOR") if m.part == BROADCAST]

    @property
    def xy(self) -> np.ndarray:
        return np.array(self.ap.telemetry().pos_enu_m[:2])


# --- the shared vocabulary -------------------------------------------------------------------


def test_event_agent_links_once_both_first_broadcasts_are_delivered():
    """ã_ij = a_ij from max{t_0^i + τ_0^i, t_0^j + τ_0^j} (4.2): known from its own echo."""
    agent = EventAgent(4.0, 2.4)
    agent.start(np.array([0.0, 0.0]))
    agent.receive(2, np.array([1.0, 0.0]), np.array([True, True]), 0.1)
    np.testing.assert_array_equal(agent.control(), [0.0, 0.0])  # its own not yet delivered
    agent.own_delivered(np.array([0.0, 0.0]), np.array([True, True]))
    np.testing.assert_allclose(agent.control(), [0.1, 0.0])
    ack = EventAgent(4.0, 2.4, confirm_by_echo=False)  # the network model's rule: per receiver
    ack.start(np.zeros(2))
    ack.own_delivered(np.zeros(2), np.array([True, True]))
    ack.receive(2, np.array([1.0, 0.0]), np.array([True, True]), 0.1)
    assert not ack.linked(2)
    ack.acknowledged(2)
    np.testing.assert_allclose(ack.control(), [0.1, 0.0])


# --- set-up and status --------------------------------------------------------------------------


def test_setup_is_answered_and_status_comes_at_2_hz_and_on_change():
    rig = Rig("rover", 1)
    rig.run(3.1)
    idle = rig.statuses()
    assert all(m.state == IDLE and m.mission_id == 0 for _, m in idle)
    times = [t for t, _ in idle]
    assert len(idle) == 7 and np.allclose(np.diff(times), 0.5, atol=0.021)
    rig.send(setup_msg(1, "heterogeneous-lqr", mission_id=11))
    rig.run(0.02)
    t, answer = rig.statuses()[-1]
    assert answer.state == READY and answer.mission_id == 11 and t - times[-1] < 0.5
    assert rig.c.ready and rig.c.setup.rotate_speed_mps == pytest.approx(0.2)
    assert rig.c.setup.protocol == protocol_id("heterogeneous-lqr") and rig.c.protocol.name == "heterogeneous-lqr"
    rig.ap.arm(rig.t)
    rig.ap.set_mode(rig.t, Mode.CONSENSUS)
    rig.run(0.02)
    assert rig.statuses()[-1][1].state == RUNNING
    count = len(rig.statuses())
    rig.run(2.0)
    assert len(rig.statuses()) - count == 4
    # the same mission again while running is a repeat; a new mission replaces it
    rig.send(setup_msg(1, "heterogeneous-lqr", mission_id=11))
    assert rig.c.state == RUNNING and rig.c.problems["duplicate_setup"] == 1
    rig.send(setup_msg(1, "heterogeneous-ismc", mission_id=12))
    assert rig.c.state == READY and rig.c.protocol.name == "heterogeneous-ismc"


def test_mode_needs_a_mission_and_done_and_abort_end_it():
    rig = Rig("rover", 3)
    rig.ap.arm(0.0)
    assert not rig.ap.set_mode(0.0, Mode.CONSENSUS).accepted  # nothing set up
    rig.send(setup_msg(3, "heterogeneous-ismc"))
    assert rig.ap.set_mode(0.0, Mode.CONSENSUS).accepted
    rig.send(round_msg(3, 0, 0.0, 5.0, (0.0, 0.0), 1))
    rig.send(neighbour_msg(3, 0, 1, 1.0, (1.0, 0.0)))
    rig.run(1.0)
    assert rig.ap.vehicle.moving
    rig.send(end_msg(3, DONE))
    rig.run(0.1)
    assert rig.c.state == DONE and not rig.ap.vehicle.moving and not rig.c.ready
    assert rig.statuses()[-1][1].state == DONE
    rig.send(setup_msg(3, "heterogeneous-ismc", mission_id=8))
    assert rig.c.state == READY
    # abort to every vehicle, whatever is loaded: target_system 0, mission_id 0
    rig.send(end_msg(0, 0, mission_id=0))
    assert rig.c.state == ABORTED


# --- synchronous protocols ---------------------------------------------------------------------


def test_first_order_robot_heads_for_x_plus_period_times_u():
    """(3.2), (3.3): u_i = −β Σ a_ij (x_i − x_j); the robot runs towards x_i + m_k h u_i (Alg. 3.1)."""
    rig = Rig("rover", 1)
    rig.start_mission(setup_msg(1, "sampled-first-order", h=1.0))
    own, beta, period = np.zeros(2), 0.2, 4.0
    neighbours = {2: (1.0, (1.0, 0.0)), 3: (0.5, (0.0, 1.0))}
    # neighbours first, one twice, then the header: order does not matter
    rig.send(neighbour_msg(1, 0, 3, *neighbours[3]))
    rig.send(neighbour_msg(1, 0, 3, *neighbours[3]))
    rig.send(neighbour_msg(1, 0, 2, *neighbours[2]))
    rig.send(round_msg(1, 0, 0.0, period, own, 2, beta=beta))
    u = -beta * sum(a * (own - np.array(xy)) for a, xy in neighbours.values())
    target = own + period * u
    np.testing.assert_allclose(target, [0.8, 0.4])
    rig.run(period + 0.5)
    assert rig.c.k == 0 and rig.c.problems["duplicate"] == 1
    np.testing.assert_allclose(rig.c.target, target, atol=1e-6)
    scheme = rig.ap.vehicle.scheme
    np.testing.assert_allclose((scheme.start + scheme.direction * scheme.limit)[0], target, atol=1e-6)
    # it ends on the segment towards the target, λ ∈ (0, 1] of the way (3.4), having stopped at t_{k+1}
    lam = rig.xy @ target / (target @ target)
    assert 0.8 < lam <= 1.0 + 1e-3
    assert np.linalg.norm(rig.xy - lam * target) < 0.03
    assert not rig.ap.vehicle.moving
    status = rig.statuses()[-1][1]
    assert status.k == 0 and status.target_x == pytest.approx(0.8, abs=1e-6)


def test_second_order_robot_runs_along_the_next_velocity():
    """(3.8), (3.9): u_i = −α v_i − β Σ a_ij (x_i − x_j); Alg. 3.2 runs along v̂_i(t_{k+1})."""
    rig = Rig("rover", 1)
    rig.start_mission(setup_msg(1, "sampled-second-order", h=1.0))
    own, vel, alpha, beta, period = np.zeros(2), np.array([0.05, 0.0]), 0.5, 0.1, 2.0
    rig.send(round_msg(1, 0, 10.0, 10.0 + period, own, 1, beta=beta, alpha=alpha, vel=vel))
    rig.send(neighbour_msg(1, 0, 2, 1.0, (0.0, 1.0), vel=(0.0, 0.0)))
    rig.run(0.04)
    u = -alpha * vel - beta * (own - np.array([0.0, 1.0]))  # (3.8)
    motion = Motion.accelerate(own, vel, u)
    x_next, v_next = motion.target(period), motion.end_velocity(period)
    np.testing.assert_allclose(rig.c.target, x_next, atol=1e-6)
    np.testing.assert_allclose(rig.ap.vehicle.scheme.direction[0], v_next / np.linalg.norm(v_next), atol=1e-6)
    rig.run(period)
    assert rig.xy[1] > 0.1  # it turned to +y and ran


def test_ch5_round_sends_a_robot_to_the_neighbour_average():
    """(5.18): x̄_i = (x_i + Σ_j x_j) / (d_i + 1), weights unused; Alg. 5.1 drives there."""
    start = (1.2, 0.8, math.radians(90.0))
    rig = Rig("rover", 2, start=start)
    rig.start_mission(setup_msg(2, "heterogeneous-lqr"))
    own = rig.xy
    others = np.array([[-1.1, 1.0], [0.6, -1.2]])
    t0 = rig.t
    rig.send(round_msg(2, 0, 0.0, 5.0, own, 2))
    rig.send(neighbour_msg(2, 0, 1, 0.3, others[0]))
    rig.send(neighbour_msg(2, 0, 3, 2.0, others[1]), through_bytes=False)
    average = (own + others.sum(axis=0)) / 3
    rig.run(5.0)
    np.testing.assert_allclose(rig.c.target, average, atol=1e-6)
    assert isinstance(rig.ap.vehicle.scheme, LqrRotateRun)
    # exactly what Algorithm 5.1 does on its own from the same pose (one tick later here)
    alone = LqrRotateRun(1, RotateRunConfig(rotate_speed_mps=0.2))
    pose = np.array([start])
    alone.update(t0, t0 + 5.0, pose, average[None])
    np.testing.assert_allclose(alone.segment_end()[0], rig.ap.vehicle.scheme.segment_end()[0], atol=1e-9)
    *_, last = simulate(alone, pose, t0, t0 + 5.0, contact=False)
    assert np.linalg.norm(rig.xy - last.pose[0, :2]) < 0.01
    assert np.linalg.norm(rig.xy - own) > 0.6 * np.linalg.norm(average - own)


def test_an_agent_beyond_system_ids_is_named_by_its_setup():
    """A fleet of more than 250: system 50 of network 1 is agent 300 of a 600-agent mission,
    its neighbours 299 and 301 (above a byte on the wire); it averages as agent 300 would."""
    rig = Rig("rover", 50, start=(0.0, 0.0, 0.0))
    setup = dataclasses.replace(decode(wire(setup_msg(50, "heterogeneous-lqr", agents=600))), agent=300)
    rig.start_mission(setup.message())
    assert (rig.c.agent_id, rig.c.setup.agent_count) == (300, 600)
    rig.send(round_msg(50, 0, 0.0, 5.0, rig.xy, 2)[:1])
    rig.send(StateVector(50, 7, 0, OWN, 0, 0, tuple(rig.xy), about=300))
    rig.send(neighbour_msg(50, 0, 300, 1.0, (9.0, 9.0)))  # itself as a neighbour: refused
    rig.send(neighbour_msg(50, 0, 299, 1.0, (1.0, 0.0)))
    rig.send(neighbour_msg(50, 0, 301, 1.0, (0.0, 1.0)))
    rig.run(0.1)
    assert rig.c.problems["self_neighbour"] == 1
    np.testing.assert_allclose(rig.c.target, (1.0 / 3, 1.0 / 3), atol=0.02)  # (5.18), from the origin


def test_rounds_out_of_order_incomplete_and_superseded():
    rig = Rig("rover", 1)
    rig.start_mission(setup_msg(1, "heterogeneous-ismc"))
    rig.send(round_msg(1, 4, 20.0, 25.0, (0.0, 0.0), 2))
    rig.send(neighbour_msg(1, 4, 2, 1.0, (1.0, 0.0)))  # the second neighbour never comes
    rig.run(0.1)
    assert rig.c.k is None and not rig.ap.vehicle.moving
    rig.send(neighbour_msg(1, 5, 2, 1.0, (0.0, 1.0)))  # k = 5 neighbour before its header
    rig.send(round_msg(1, 5, 25.0, 30.0, (0.0, 0.0), 1))
    rig.run(0.1)
    assert rig.c.k == 5 and rig.c.problems["superseded"] == 1
    np.testing.assert_allclose(rig.c.target, [0.0, 0.5])
    rig.send(neighbour_msg(1, 4, 3, 1.0, (5.0, 5.0)))  # too late for k = 4
    rig.send(round_msg(1, 5, 25.0, 30.0, (0.0, 0.0), 1))  # a repeat of k = 5: its ROUND and its OWN
    assert rig.c.problems["stale_k"] == 1 and rig.c.problems["duplicate"] == 2
    rig.run(0.1)
    np.testing.assert_allclose(rig.c.target, [0.0, 0.5])


def test_quadrotor_in_ch6_flies_to_the_neighbour_average_at_its_safety_height():
    rig = Rig("quad", 4, start=(-0.78, -0.65, 0.0))
    rig.start_mission(setup_msg(4, "heterogeneous-ismc", height=0.3))
    rig.run(4.0)  # it climbs to its safety height first
    assert rig.ap.telemetry().pos_enu_m[2] == pytest.approx(0.3, abs=0.03)
    own, others = rig.xy, np.array([[0.5, 0.5], [-0.5, 0.9]])
    rig.send(round_msg(4, 0, 0.0, 5.0, own, 2))
    for j, xy in zip((1, 2), others):
        rig.send(neighbour_msg(4, 0, j, 1.0, xy))
    rig.run(5.0)
    average = (own + others.sum(axis=0)) / 3
    np.testing.assert_allclose(rig.c.target, average, atol=1e-6)
    position = rig.ap.telemetry().pos_enu_m
    assert np.linalg.norm(position[:2] - average) < 0.05
    assert position[2] == pytest.approx(0.3, abs=0.03)
    # paused (HOLD) it hovers; aborted it hovers where it is, in CONSENSUS, until told to land
    rig.ap.set_mode(rig.t, Mode.HOLD)
    assert rig.c.state == PAUSED and rig.ap.set_mode(rig.t, Mode.CONSENSUS).accepted
    rig.send(end_msg(4, ABORTED))
    here = rig.ap.telemetry().pos_enu_m
    rig.run(2.0)
    assert rig.c.state == ABORTED and np.linalg.norm(rig.ap.telemetry().pos_enu_m - here) < 0.05


def test_quadrotor_in_first_order_tracks_a_setpoint_moving_with_u():
    """Integrator protocols: the setpoint starts at the sampled x_i(t_k) and moves with u_i (3.2)
    until t_{k+1}, where it is x_i + m_k h u_i (3.3); the mode is refused before arming."""
    rig = Rig("quad", 5, start=(0.0, 0.0, 0.0))
    rig.send(setup_msg(5, "sampled-first-order", h=1.0, height=0.5))
    assert rig.ap.set_mode(rig.t, Mode.CONSENSUS).code == M.MAV_RESULT_DENIED
    assert rig.ap.arm(rig.t).accepted
    assert rig.ap.set_mode(rig.t, Mode.CONSENSUS).accepted and rig.c.state == RUNNING and not rig.c.problems
    rig.run(4.0)
    own, beta, period = rig.xy, 0.25, 4.0
    rig.send(round_msg(5, 0, 0.0, period, own, 1, beta=beta))
    rig.send(neighbour_msg(5, 0, 6, 1.0, (1.0, -0.5)))
    u = -beta * (own - np.array([1.0, -0.5]))
    rig.run(period / 2)
    along = (rig.xy - own) @ u / (u @ u)  # in setpoint-seconds; the LQR outer loop lags a ramp
    assert 0.5 < along <= period / 2 and np.linalg.norm(rig.xy - own - along * u) < 0.03
    rig.run(period / 2 + 2.5)  # the ISMC's nominal loop settles at about 1.4 rad/s
    np.testing.assert_allclose(rig.c.target, own + period * u, atol=1e-6)
    assert np.linalg.norm(rig.xy - rig.c.target) < 0.03
    assert rig.ap.telemetry().pos_enu_m[2] == pytest.approx(0.5, abs=0.03)


# --- event-triggered ---------------------------------------------------------------------------


def event_rig(sigma: float = 2.4) -> Rig:
    rig = Rig("rover", 1)
    rig.start_mission(setup_msg(1, "event-triggered", agents=3, h=4.0, sigma=sigma, offset=1.0))
    return rig


def own_echo(rig: Rig, seq: int, axes: int = 3) -> None:
    _, sent = [b for b in rig.broadcasts() if b[1].k == seq][0]
    rig.send(forward_msg(1, 1, seq, sent.values, axes=axes, t_sample_s=sent.t_ms / 1000))


def test_event_robot_broadcasts_at_t0_and_triggers_by_4_5():
    rig = event_rig()
    rig.run(0.98)
    assert rig.broadcasts() == []
    rig.run(0.02)
    (t, first), = rig.broadcasts()
    assert (first.target, first.about, first.k, first.t_ms, first.carried) == (0, 1, 0, 1000, (True, True))
    assert first.values == (0.0, 0.0) and math.isnan(first.weight)
    rig.send(forward_msg(1, 2, 0, (1.0, 0.0), weight=0.1))  # neighbour 2 before our echo: ã = 0
    rig.run(0.2)
    assert not rig.ap.vehicle.moving
    own_echo(rig, 0)  # τ ≈ 1.2: delivered, the link is up, u = −0.1 (x̂_1 − x̂_2) = (0.1, 0) (4.2)
    rig.run(0.1)
    assert rig.ap.vehicle.moving
    np.testing.assert_allclose(rig.c.target, [0.4, 0.0], atol=0.01)  # x_i + h u_i
    rig.run(3.7)  # τ = 5.0: the first check
    (t, second), = rig.broadcasts()[1:]
    # (4.5): |x − x̂| ≈ 0.1 · 3.78 s against σ √(∫u²/h) = 2.4 √(0.01 · 3.8 / 4) ≈ 0.23: x fires, y stays
    threshold = 2.4 * math.sqrt(0.01 * (5.0 - 1.2) / 4.0)
    assert second.values[0] > threshold + 0.1 and second.carried == (True, False) and math.isnan(second.values[1])
    assert (second.k, second.t_ms) == (1, 5000)
    assert rig.c.agent.checks == 1 and rig.c.agent.axis_triggers == [1, 0]


def test_event_robot_stays_quiet_under_its_threshold_and_moves_by_4_2():
    rig = event_rig(sigma=5.0)  # σ √(∫u²/h) ≈ 0.48 > the 0.38 m it covers by the check
    rig.run(1.0)
    own_echo(rig, 0)
    rig.send(forward_msg(1, 2, 0, (1.0, 0.0), weight=0.1))
    rig.run(4.0)
    assert rig.c.agent.checks == 1 and len(rig.broadcasts()) == 1
    status = rig.statuses()[-1][1]
    assert (status.k, status.checks, status.broadcasts) == (1, 1, 1)
    # a forwarded broadcast from neighbour 3 changes u_i = −Σ a_ij (x̂_i − x̂_j) at once
    rig.send(forward_msg(1, 3, 0, (0.0, 2.0), weight=0.2))
    rig.run(0.04)
    u = 0.1 * (np.array([1.0, 0.0]) - 0.0) + 0.2 * (np.array([0.0, 2.0]) - 0.0)
    np.testing.assert_allclose(rig.c.event.u, u)
    np.testing.assert_allclose(rig.ap.vehicle.scheme.direction[0], u / np.linalg.norm(u), atol=1e-9)
    before = rig.xy
    rig.run(4.0)
    moved = rig.xy - before
    assert moved @ u / (np.linalg.norm(moved) * np.linalg.norm(u)) > 0.95
    rig.send(forward_msg(1, 3, 0, (9.0, 9.0), weight=0.2))  # a repeat is ignored
    assert rig.c.problems["duplicate"] == 1


def test_an_agent_whose_code_raises_is_counted_once_and_its_vehicle_stands():
    rig = event_rig(sigma=5.0)
    rig.run(1.0)
    own_echo(rig, 0)
    rig.send(forward_msg(1, 2, 0, (1.0, 0.0), weight=0.1))
    rig.run(1.0)
    assert rig.ap.vehicle.moving

    def check(position):
        raise ZeroDivisionError("the agent's own bug")

    rig.c.agent.check = check
    rig.run(3.0)  # the check at τ = 5 raises
    assert rig.c.problems["protocol_error"] == 1 and rig.c.event.failed
    rig.send(forward_msg(1, 3, 0, (0.0, 2.0), weight=0.2))  # nothing reaches the agent again
    rig.run(1.0)
    before = rig.xy
    rig.run(2.0)
    assert not rig.ap.vehicle.moving and np.linalg.norm(rig.xy - before) < 1e-6
    assert rig.c.problems["protocol_error"] == 1 and rig.c.state == RUNNING


def test_event_pause_stops_the_mission_clock():
    rig = event_rig(sigma=5.0)
    rig.run(1.0)
    own_echo(rig, 0)
    rig.send(forward_msg(1, 2, 0, (1.0, 0.0), weight=0.1))
    rig.run(1.0)  # τ = 2
    rig.ap.set_mode(rig.t, Mode.HOLD)
    assert rig.c.state == PAUSED and rig.statuses()[-1][1].state == RUNNING
    rig.run(0.04)
    assert rig.statuses()[-1][1].state == PAUSED
    here = rig.xy
    rig.run(10.0)
    assert np.allclose(rig.xy, here) and rig.c.agent.checks == 0
    resumed = rig.t
    assert rig.ap.set_mode(rig.t, Mode.CONSENSUS).accepted and rig.c.state == RUNNING
    rig.run(2.9)
    assert rig.c.agent.checks == 0 and rig.ap.vehicle.moving
    rig.run(0.2)  # mission time 5 s is 3 s after the resume
    assert rig.c.agent.checks == 1 and rig.c.mission_time(rig.t) == pytest.approx(rig.t - resumed + 2.0, abs=0.03)


# --- robustness ---------------------------------------------------------------------------------


def test_bad_messages_are_counted_and_ignored():
    rig = Rig("rover", 1)
    rig.start_mission(setup_msg(1, "sampled-first-order", agents=3, h=1.0))
    rig.send(round_msg(1, 3, 0.0, 2.0, (0.0, 0.0), 1, beta=0.2))
    rig.send(neighbour_msg(1, 3, 2, 1.0, (1.0, 0.0)))
    rig.run(0.1)
    assert rig.c.k == 3
    header, own = round_msg(1, 4, 2.0, 4.0, (0.0, 0.0), 1, beta=0.2)
    bad = [
        (setup_msg(9, "sampled-first-order"), "other_system"),
        (setup_msg(1, 77), "unknown_protocol"),
        (dataclasses.replace(header, mission_id=99), "other_mission"),
        (dataclasses.replace(own, values=(NAN, 0.0)), "bad_field"),
        (dataclasses.replace(header, values=(math.inf,)), "bad_field"),
        (dataclasses.replace(header, t_next_ms=1000), "bad_field"),
        (dataclasses.replace(header, values=(0.2, 0.5)), "bad_length"),
        (dataclasses.replace(own, values=(0.0, 0.0, 0.0, 0.0)), "bad_length"),
        (dataclasses.replace(header, protocol=protocol_id("sampled-second-order")), "wrong_protocol"),
        (dataclasses.replace(header, count=3), "too_many_neighbours"),
        (dataclasses.replace(header, count=200), "too_many_neighbours"),
        (dataclasses.replace(own, about=2), "other_system"),
        (neighbour_msg(1, 4, 2, 0.0, (1.0, 0.0)), "bad_weight"),
        (neighbour_msg(1, 4, 2, -1.0, (1.0, 0.0)), "bad_weight"),
        (neighbour_msg(1, 4, 2, NAN, (1.0, 0.0)), "bad_weight"),
        (neighbour_msg(1, 4, 1, 1.0, (1.0, 0.0)), "self_neighbour"),
        (neighbour_msg(1, 4, 2, 1.0, (math.inf, 0.0)), "bad_field"),
        (round_msg(1, 2, 0.0, 2.0, (0.0, 0.0), 1, beta=0.2)[0], "stale_k"),
        (forward_msg(1, 2, 0, (1.0, 0.0), weight=1.0), "wrong_protocol"),
        (M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), "unknown_message"),
    ]
    for msg, reason in bad:
        before = rig.c.problems[reason]
        rig.send(msg, through_bytes=reason != "unknown_message")
        assert rig.c.problems[reason] == before + 1, reason
    for msg in [setup_msg(1, "event-triggered", h=NAN), setup_msg(1, "sampled-first-order", rotate=2.0),
                setup_msg(1, "event-triggered", sigma=math.inf), setup_msg(1, "sampled-first-order", mission_id=0)]:
        rig.send(msg)
    assert rig.c.problems["bad_setup"] == 4
    rig.run(0.5)
    assert rig.c.state == RUNNING and rig.c.k == 3 and rig.c.protocol.name == "sampled-first-order"


_FIELD_VALUES = st.one_of(
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, 2, 3, 4, 5, 255, -1, None, "x", math.nan, math.inf]),
)
_KINDS = [M.MAVLink_concord_setup_message, M.MAVLink_concord_state_vector_message]


@pytest.fixture(scope="module")
def fuzz_rig():
    rig = Rig("rover", 1)
    rig.start_mission(setup_msg(1, "event-triggered", agents=4, h=1.0, sigma=1.0, offset=0.0))
    return rig


@given(data=st.data())
@settings(max_examples=150, deadline=None)
def test_no_field_value_raises(fuzz_rig, data):
    kind = data.draw(st.sampled_from(_KINDS))
    fields = {name: data.draw(_FIELD_VALUES) for name in kind.fieldnames}
    if data.draw(st.booleans()):
        fields["target_system"], fields["mission_id"] = 1, 7
    fuzz_rig.send(kind(**fields), through_bytes=False)
    fuzz_rig.run(0.02)
    assert fuzz_rig.c.state in (READY, RUNNING, PAUSED, DONE, ABORTED)


def test_consensus_object_rejects_bad_construction():
    with pytest.raises(ValueError):
        VehicleConsensus(0, "rover")
    with pytest.raises(ValueError):
        VehicleConsensus(1, "boat")


# --- a four-agent Chapter 5 mission with a scripted coordinator ---------------------------------


def test_four_vehicles_with_a_scripted_coordinator_converge_like_the_fleet():
    """ch5-lqr with three rover and one quadrotor Autopilots: sampled telemetry, the mission's
    schedule, rounds over MAVLink bytes. Until the robots meet they follow sitl.batched's run to
    millimetres; after it they converge further than the fleet, whose bumpers stop robots
    touching at 0.34 m, which separate vehicle processes do not model."""
    import dataclasses
    from pathlib import Path

    from mission.files.missionfile import load_mission
    from sitl.batched import simulate_fleet

    mission = load_mission(Path(__file__).resolve().parents[1] / "mission" / "examples" / "ch5-lqr.toml")
    mission = dataclasses.replace(mission, duration_s=60.0)
    rigs = {a.id: Rig(a.kind, a.id, start=(a.x, a.y, a.heading_rad)) for a in mission.agents}
    for a in mission.agents:
        rigs[a.id].start_mission(setup_msg(a.id, mission.protocol.name, mission_id=42, agents=len(rigs),
                                           rotate=mission.protocol.rotate_speed_mps,
                                           height=mission.protocol.safety_height_m))
    dt = min(r.ap.dt_s for r in rigs.values())
    takeoff_s, period = 4.0, mission.protocol.period_s
    schedule = mission.schedule()
    steps = int(round((takeoff_s + mission.duration_s) / dt))
    k, samples = 0, []
    for step in range(1, steps + 1):
        t = step * dt
        if t + 1e-9 >= takeoff_s + k * period and k * period < mission.duration_s:
            sampled = {i: r.ap.telemetry().pos_enu_m[:2] for i, r in rigs.items()}
            samples.append(np.array([sampled[i] for i in mission.ids]))
            graph = schedule.graph(k)
            for i, r in rigs.items():
                neighbours = graph.neighbours(i)
                r.send(round_msg(i, k, k * period, (k + 1) * period, sampled[i], len(neighbours), mission_id=42,
                                 graph=schedule.index(k)))
                for j in neighbours:
                    weight = graph.adjacency[graph.index(i), graph.index(j)]
                    r.send(neighbour_msg(i, k, j, weight, sampled[j], mission_id=42))
            k += 1
        for r in rigs.values():
            every = int(round(r.ap.dt_s / dt))
            if step % every == 0:
                r.step += 1
                r.ap.tick(r.t)
    final = np.array([rigs[i].xy for i in mission.ids])
    spread = np.linalg.norm(final[:, None] - final[None], axis=-1).max()
    fleet = simulate_fleet(mission)
    fleet_spread = fleet.spread()[-1]
    assert all(r.c.k == k - 1 and not r.c.problems for r in rigs.values())
    for k_early in (1, 2, 3):  # t_k = 5, 10, 15 s: before any contact
        row = np.argmin(np.abs(fleet.times - k_early * period))
        assert np.abs(samples[k_early] - fleet.positions[row]).max() < 0.02
    assert fleet_spread < 0.4 and spread <= fleet_spread + 0.05
    # robots do not bump into each other across processes, so the meeting point may differ a little
    assert np.linalg.norm(final.mean(axis=0) - fleet.positions[-1].mean(axis=0)) < 0.34
    quad = rigs[4].ap.telemetry().pos_enu_m
    assert quad[2] == pytest.approx(mission.protocol.safety_height_m, abs=0.03)
