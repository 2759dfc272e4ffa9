"""gcs.coordinator: the ground station's side of a consensus mission, against vehicles in the test.

The vehicles are real :class:`sitl.autopilot.Autopilot` objects with their consensus side
(:func:`sitl.consensus.install`) behind their MAVLink face (:class:`sitl.face.Face`), whose
GCS link is an in-memory pipe: every message either way is packed to MAVLink 2 bytes by
the Concord dialect's codec and parsed back, as over UDP. Simulated time is ticked
deterministically; like the vehicle processes, the vehicles run ahead of the ground
station in batches (40 ms of wall time). The coordinator reads the vehicles' states from
a fleet model fed with every message the ground station receives.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.coordinator import ConditionsFailed, Coordinator, CoordinatorError, Timeouts
from gcs.fleet_model import FleetModel
from mission.dialect import concord as M
from mission.dialect.consensus import DELIVERY, NEIGHBOUR, OWN, ROUND, decode
from mission.files.missionfile import load_mission, parse_mission
from mission.maths.ideal import simulate_ideal
from mission.vocabulary import Kind
from mission.wire.modes import Mode
from sitl.autopilot import Autopilot
from sitl.consensus import ABORTED, PAUSED, RUNNING, install
from sitl.face import Face

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"
GCS_STEP_S = 0.02  #: the ground station's step, wall seconds (50 Hz)
BATCH_S = 0.04  #: vehicles run up to this much wall time ahead, in batches


def example(name: str, **changes):
    """An example mission, with fields replaced."""
    mission = load_mission(EXAMPLES / f"{name}.toml")
    return dataclasses.replace(mission, **changes) if changes else mission


# --- the link: in memory ------------------------------------------------------------------------


class _Pipe:
    """A vehicle's GCS transport: what its face writes goes to the ground station."""

    def __init__(self, world: World, sysid: int) -> None:
        self.world, self.sysid = world, sysid

    def write(self, data: bytes) -> None:
        self.world.from_vehicle(self.sysid, bytes(data))


class MemoryLink:
    """The coordinator's link (the seam of gcs.link.GcsLink) over in-memory MAVLink bytes."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._to: int | None = None
        self.codec = M.MAVLink(self, srcSystem=255, srcComponent=190)
        self.stats = {i: SimpleNamespace(lost=False) for i in world.vehicles}
        self.sent: list[tuple[float, int, object]] = []  #: (sim time, sysid, message) as sent
        self._heartbeat_due = 0.0

    def write(self, data: bytes) -> None:
        self.world.to_vehicle(self._to, bytes(data))

    def send(self, sysid: int, msg) -> None:
        self.sent.append((self.world.t, sysid, msg))
        self._to = sysid
        self.codec.send(msg)

    def send_all(self, msg) -> None:
        for sysid in self.world.vehicles:
            self.send(sysid, msg)

    def command(self, sysid: int, command: int, *params: float) -> None:
        p = (list(params) + [0.0] * 7)[:7]
        self.send(sysid, M.MAVLink_command_long_message(sysid, 1, command, 0, *p))

    def set_mode(self, sysid: int, mode: Mode) -> None:
        main, sub = mode.value
        self.command(sysid, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def tick(self, now: float) -> None:
        """The ground station's HEARTBEAT at 1 Hz (``now`` is simulated time): the vehicles'
        GCS-loss failsafe (COM_DL_LOSS_T, 5 s) counts simulated seconds."""
        if now >= self._heartbeat_due:
            self._heartbeat_due = now + 1.0
            self.send_all(M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    def of(self, kind: str, sysid: int | None = None, part: int | None = None) -> list[tuple[float, int, object]]:
        """What was sent of one message type (to one vehicle; a consensus message decoded, and
        a CONCORD_STATE_VECTOR of one ``part`` only)."""
        out = [(t, i, m) for t, i, m in self.sent if m.get_type() == kind and (sysid is None or i == sysid)]
        if kind.startswith("CONCORD_"):
            out = [(t, i, decode(m)) for t, i, m in out if part is None or m.part == part]
        return out


class World:
    """The mission's vehicles and the ground station (link, model, coordinator) on one sim
    clock; ``speedup`` is the ground station's pace: how much simulated time one of its
    steps covers, and how far ahead the vehicles are stepped in one batch."""

    def __init__(self, mission, speedup: float = 1.0, absent=(), **options) -> None:
        self.mission, self.speedup = mission, speedup
        self.t = 0.0  #: the ground station's sim time
        self.vehicles: dict[int, SimpleNamespace] = {}
        for a in mission.agents:
            if a.id in absent:
                continue
            ap = Autopilot(a.kind, start=(a.x, a.y, a.heading_rad))
            consensus = install(ap, a.id)
            face = Face(ap, a.id, [_Pipe(self, a.id)], names=["GCS"])
            self.vehicles[a.id] = SimpleNamespace(ap=ap, consensus=consensus, face=face, steps=0,
                                                  parser=M.MAVLink(None), inbound=M.MAVLink(None), forwarded=[])
        self.cut: set[int] = set()  #: vehicles whose link is down (both ways)
        self.inbox: list[tuple[int, object]] = []
        self.link = MemoryLink(self)
        self.model = FleetModel()
        self.coordinator = Coordinator(mission, self.link, self.model, mission_id=4242, **options)

    @property
    def now(self) -> float:
        """The ground station's ``now``: simulated time."""
        return self.t

    @property
    def tau(self) -> float | None:
        """Mission time now."""
        return self.coordinator.clock.time(self.now)

    def to_vehicle(self, sysid: int, data: bytes) -> None:
        v = self.vehicles.get(sysid)
        if v is None or sysid in self.cut:
            return
        t = v.steps * v.ap.dt_s
        msg = v.inbound.parse_char(data)
        if msg is not None and msg.get_type() == "CONCORD_STATE_VECTOR" and msg.part == DELIVERY:
            v.forwarded.append((t, decode(msg)))  # when (its sim time) a delivery or echo reached it
        v.face.receive(0, data, t)

    def from_vehicle(self, sysid: int, data: bytes) -> None:
        v = self.vehicles[sysid]
        msgs = v.parser.parse_buffer(data) or []  # a datagram holds one or more frames
        if sysid not in self.cut:
            self.inbox.extend((sysid, msg) for msg in msgs)

    def _tick_vehicles(self, t_s: float) -> None:
        for v in self.vehicles.values():
            dt = v.ap.dt_s
            if (v.steps + 1) * dt > t_s + 1e-9:
                continue
            until = t_s + BATCH_S * self.speedup  # a batch: what is due within 40 ms of wall, early
            while (v.steps + 1) * dt <= until + 1e-9:
                v.steps += 1
                t = v.steps * dt
                v.ap.tick(t)
                v.face.tick(t)

    def run(self, seconds: float, until=None) -> None:
        """Run for ``seconds`` of sim time or until ``until()`` holds."""
        end = self.t + seconds
        c = self.coordinator
        while self.t < end - 1e-9:
            self.t += GCS_STEP_S * self.speedup
            self._tick_vehicles(self.t)
            now = self.now
            inbox, self.inbox = self.inbox, []
            for sysid, msg in inbox:
                self.model.update(sysid, msg, now)
                c.handle(sysid, msg, now)
            self.link.tick(now)
            c.step(now)
            if until is not None and until():
                return

    def run_until_state(self, state: str, limit_s: float) -> None:
        """Run until the coordinator is in ``state`` (fail after ``limit_s``)."""
        self.run(limit_s, until=lambda: self.coordinator.state == state or self.coordinator.state.final)
        assert self.coordinator.state == state, (self.coordinator.state, self.coordinator.outcome.error, self.log())

    def log(self) -> list[str]:
        """The coordinator's log as lines."""
        return [e.line() for e in self.coordinator.log.events]

    def xy(self, sysid: int) -> np.ndarray:
        """A vehicle's true horizontal position."""
        return np.array(self.vehicles[sysid].ap.telemetry().pos_enu_m[:2])

    def z(self, sysid: int) -> float:
        """A vehicle's true height."""
        return float(self.vehicles[sysid].ap.telemetry().pos_enu_m[2])


def started(mission, **options) -> World:
    """A world whose mission has been prepared and started (running, mission time ≈ 0)."""
    world = World(mission, **options)
    world.coordinator.start(world.now)
    world.run_until_state("running", 30.0)
    return world


# --- Chapter 5 end to end ---------------------------------------------------------------------------


@pytest.mark.parametrize("speedup", [1.0, 10.0])
def test_ch5_mission_reaches_consensus_close_to_the_fleet_simulator(speedup):
    """ch5-lqr (three robots, one LQR quadrotor, random graphs, dwell 5 s): prepared, started,
    sampled every 5 s with sitl.batched's graphs, and done by the simulator's criterion, the
    vehicles end within a robot's size (0.34 m) of where `concord mission simulate` has them then."""
    from sitl.batched import simulate_fleet

    mission = example("ch5-lqr", duration_s=60.0)
    world = World(mission, speedup=speedup)
    c = world.coordinator
    assert c.state == "idle" and all(cond.holds for cond in c.conditions)
    c.prepare(world.now)
    world.run_until_state("ready", 30.0)
    height = mission.protocol.safety_height_m
    assert world.z(4) == pytest.approx(height, abs=0.1)
    assert all(v.ap.armed for v in world.vehicles.values())
    takeoff = world.link.of("COMMAND_LONG", 4)
    takeoff = [m for _, _, m in takeoff if m.command == M.MAV_CMD_NAV_TAKEOFF]
    assert len(takeoff) == 1 and takeoff[0].param7 == pytest.approx(world.vehicles[4].ap.origin.alt_m + height)
    c.start(world.now)
    world.run_until_state("running", 5.0)
    setups = world.link.of("CONCORD_SETUP")
    assert {i for _, i, _ in setups} == set(mission.ids)
    assert all(m.mission_id == 4242 and m.parameters == () and m.agent_count == 4 for _, _, m in setups)
    world.run_until_state("done", mission.duration_s)

    fleet = simulate_fleet(mission)
    assert c.outcome.reached_at < mission.duration_s
    # the same graphs at the same instants
    assert [s["graph"] for s in c.samples] == [s["graph"] for s in fleet.samples[: len(c.samples)]]
    assert [s["t_s"] for s in c.samples] == pytest.approx([5.0 * k for k in range(len(c.samples))])
    for k in (1, 2, 3):  # before the robots meet, the samples follow the simulator's to centimetres
        row = np.argmin(np.abs(fleet.times - 5.0 * k))
        sampled = np.array([c.samples[k]["positions"][str(i)] for i in mission.ids])
        assert np.abs(sampled - fleet.positions[row]).max() < 0.05
    # Compared at the instant the coordinator declared consensus: the simulator's robots stop
    # touching, 0.34 m apart, and keep jostling (their group drifts on after consensus, 0.4 m
    # by 120 s), while separate vehicles do not bump into each other and meet closer.
    final = c.outcome.positions()
    centre = fleet.positions[np.argmin(np.abs(fleet.times - c.outcome.reached_at))].mean(axis=0)
    assert np.linalg.norm(final.mean(axis=0) - centre) < 0.15
    assert np.linalg.norm(final - centre, axis=1).max() < 0.34
    for v in world.vehicles.values():  # the end of the mission was confirmed; everyone holds
        assert v.consensus.state_name == "DONE" and v.ap.mode is Mode.HOLD and not v.consensus.problems
    assert world.z(4) == pytest.approx(height, abs=0.1)  # done: the quadrotor hovers

    summary = c.outcome.summary()
    fleet_summary = fleet.summary()
    absent = {"max_wheel_speed_mps", "pwm_duty_range"}  # not in the telemetry
    assert set(fleet_summary) - absent <= set(summary)
    assert summary["reached"] and summary["model"] == "mavlink" and summary["samples"] == len(c.samples)
    assert summary["broadcasts"] == {str(i): len(c.samples) for i in mission.ids}
    assert summary["time_to_consensus_s"] <= c.outcome.reached_at
    assert summary["final_altitude_m"]["4"] == pytest.approx(height, abs=0.1)
    record = c.outcome.record()
    assert len(record["times"]) == len(record["positions"]) > 100 and record["override"] is False
    json.dumps(summary, allow_nan=False)
    json.dumps(record, allow_nan=False)


# --- Chapter 4: the network ---------------------------------------------------------------------------


@pytest.mark.parametrize("speedup", [1.0, 10.0])
def test_ch4_broadcasts_are_forwarded_to_neighbours_after_a_delay_and_echoed(speedup):
    """Each BROADCAST (target 0) goes on to each neighbour j with a_ji after one delay
    τ ∈ [0, 0.6] s drawn for it, and back to its sender then; the vehicles link up (4.2)."""
    mission = example("ch4-event-triggered", duration_s=60.0)
    world = started(mission, speedup=speedup)
    c = world.coordinator
    setups = {i: m for _, i, m in world.link.of("CONCORD_SETUP")}
    assert {i: m.start_offset_s for i, m in setups.items()} == {a.id: a.start_s for a in mission.agents}
    assert all(m.parameters == pytest.approx((4.0, 2.4)) for m in setups.values())  # (h, σ)
    world.run(13.0)
    graph = mission.schedule().graph(0)
    broadcasts = [e for e in c.protocol_events if e["kind"] == "broadcast"]
    deliveries = [e for e in c.protocol_events if e["kind"] == "delivery"]
    assert {e["agent"] for e in broadcasts} == set(mission.ids)
    assert len(deliveries) >= 4 and all(0.0 <= e["delay_s"] <= 0.6 for e in broadcasts)
    forwards = world.link.of("CONCORD_STATE_VECTOR", part=DELIVERY)
    for b in broadcasts:
        if b["t_s"] + b["delay_s"] > world.tau - 0.1:
            continue  # still in flight
        sent = [(t, i, m) for t, i, m in forwards if m.about == b["agent"] and m.k == b["seq"]]
        receivers = {i: m for _, i, m in sent}
        expected = {b["agent"]} | {j for j in mission.ids if j != b["agent"] and b["agent"] in graph.neighbours(j)}
        assert set(receivers) == expected
        for j, m in receivers.items():
            assert m.target == j and m.mission_id == 4242
            if j == b["agent"]:
                assert math.isnan(m.weight)  # the echo
            else:
                assert m.weight == graph.adjacency[graph.index(j), graph.index(b["agent"])]
        for e in deliveries:
            if e["from"] == b["agent"] and e["seq"] == b["seq"]:
                assert e["t_s"] == pytest.approx(max(b["received_s"], b["t_s"] + b["delay_s"]))
    # on the vehicles' own clocks, each arrives the drawn τ after it was sampled, give or take
    # the ground station's step and the vehicles' batches
    delay = {(b["agent"], b["seq"]): b["delay_s"] for b in broadcasts}
    slack = (GCS_STEP_S + BATCH_S) * world.speedup + 0.02
    seen = 0
    for v in world.vehicles.values():
        for t, m in v.forwarded:
            late = v.consensus.mission_time(t) - m.t_ms / 1000.0
            assert abs(late - delay[m.about, m.k]) <= slack, (late, delay[m.about, m.k])
            seen += 1
    assert seen == len(deliveries)
    # what each vehicle holds: its own first sample (echoed) and its neighbours' (forwarded)
    for i, v in world.vehicles.items():
        agent = v.consensus.agent
        assert agent.delivered_once and set(agent.hats) == set(graph.neighbours(i))
        assert all(agent.linked(j) for j in graph.neighbours(i))
        assert not v.consensus.problems, v.consensus.problems
    assert c.outcome.summary()["event_checks"] == {str(i): v.consensus.agent.checks for i, v in world.vehicles.items()}
    checks = [e for e in c.outcome.run().events if e["kind"] == "check"]
    assert {e["agent"] for e in checks} == set(mission.ids)
    json.dumps(c.outcome.record(), allow_nan=False)


def test_ch4_network_losses_are_drawn_from_the_mission_and_not_forwarded():
    """With loss_probability 0.5 some forwards are lost (counted); echoes never are."""
    mission = example("ch4-event-triggered", duration_s=60.0)
    mission = dataclasses.replace(mission, network=dataclasses.replace(mission.network, loss_probability=0.5))
    world = started(mission)
    world.run(6.0)
    c = world.coordinator
    broadcasts = [e for e in c.protocol_events if e["kind"] == "broadcast"]
    lost = sum(len(b["lost"]) for b in broadcasts)
    assert lost > 0 and c.outcome.summary()["lost_deliveries"] == lost
    for b in broadcasts:
        if b["t_s"] + b["delay_s"] < world.tau - 0.1:
            to = {i for _, i, m in world.link.of("CONCORD_STATE_VECTOR", part=DELIVERY)
                  if m.about == b["agent"] and m.k == b["seq"]}
            assert b["agent"] in to and not to & set(b["lost"])


# --- the operator's actions -----------------------------------------------------------------------------


def test_pause_resume_and_abort():
    """Pause: every vehicle HOLDs (robots stand, the quadrotor hovers); resume: CONSENSUS again;
    abort: ABORTED on every vehicle, robots hold, the quadrotor hovers, then lands."""
    mission = example("ch5-lqr", duration_s=60.0)
    world = started(mission)
    c = world.coordinator
    world.run(6.5)  # round 1 (t = 5 s) under way: the robots are moving
    c.pause(world.now)
    world.run(0.5)
    assert c.state == "paused"
    assert all(v.ap.mode is Mode.HOLD and v.consensus.state == PAUSED for v in world.vehicles.values())
    before = {i: world.xy(i) for i in world.vehicles}
    world.run(2.0)
    for i in (1, 2, 3):
        assert np.linalg.norm(world.xy(i) - before[i]) < 0.02
    assert world.z(4) == pytest.approx(mission.protocol.safety_height_m, abs=0.1)
    with pytest.raises(CoordinatorError):
        c.pause(world.now)
    c.resume(world.now)
    world.run(2.0)
    assert c.state == "running"
    assert all(v.ap.mode is Mode.CONSENSUS and v.consensus.state == RUNNING for v in world.vehicles.values())
    assert c.k is not None and c.k >= 2  # the clock went on while paused
    c.abort(world.now)
    world.run(1.0)
    assert c.state == "aborted"
    assert all(v.consensus.state == ABORTED for v in world.vehicles.values())
    assert all(world.vehicles[i].ap.mode is Mode.HOLD for i in (1, 2, 3))
    assert world.vehicles[4].ap.mode is Mode.HOLD and world.z(4) > 0.3  # hovering first
    world.run(8.0)
    quad = world.vehicles[4].ap
    assert quad.mode is Mode.LAND and world.z(4) < 0.05 and not quad.armed
    assert any("abort" in line for line in world.log())
    states = c.outcome.record()["states"]  # every change, with its wall and mission time
    assert [s["state"] for s in states] == ["preparing", "ready", "starting", "running", "paused", "running",
                                            "aborted"]
    assert [s["t_s"] for s in states[:3]] == [None, None, None] and states[3]["t_s"] == 0.0
    assert states[4]["t_s"] == pytest.approx(6.5, abs=0.1)  # paused 6.5 s in, resumed 2.5 s later:
    assert states[5]["t_s"] == pytest.approx(9.0, abs=0.1)  # the synchronous clock runs on
    walls = [s["wall_s"] for s in states]
    assert walls == sorted(walls)


# --- drop-outs --------------------------------------------------------------------------------------------


def test_a_dropped_vehicle_leaves_the_graph_and_rejoins():
    """Robot 2's link goes down for 10 s: it is lost within 3 s and left out of the rounds (with a
    warning for G0, which has no spanning tree without it); its own failsafe holds it; when it
    is back it is switched to CONSENSUS again, takes part in the next round, and the mission
    still reaches consensus."""
    mission = example("ch5-lqr", duration_s=90.0)
    world = started(mission)
    c = world.coordinator
    world.run(12.0)
    world.cut.add(2)
    cut_at = world.tau
    world.run(3.5)
    assert c.presence.lost == {2}
    assert any("vehicle 2 lost" in line for line in world.log())
    world.run(6.5)  # through t = 20 s, where G0 (the chain 1 → 2 → 3 → 4) is drawn
    assert world.vehicles[2].consensus.state == PAUSED  # its GCS-loss failsafe (HOLD)
    world.cut.discard(2)
    back_at = world.tau
    world.run(4.0)
    assert not c.presence.lost and any("vehicle 2 is back" in line for line in world.log())
    assert world.vehicles[2].ap.mode is Mode.CONSENSUS and world.vehicles[2].consensus.state == RUNNING
    during = [s for s in c.samples if cut_at + 3.0 < s["sampled_s"] < back_at]
    assert during and all(s["agents"] == [1, 3, 4] for s in during)
    assert any(s["graph"] == 0 for s in during)
    assert any("no directed spanning tree" in line and "G0" in line for line in world.log())
    world.run_until_state("done", 60.0)
    after = [s for s in c.samples if s["sampled_s"] > back_at + 1.0]
    assert after and all(s["agents"] == [1, 2, 3, 4] for s in after)
    summary = c.outcome.summary()
    assert summary["reached"] and summary["lost"] == []  # not lost at the end ...
    (outage,) = summary["outages"]  # ... but the outage is on record
    assert outage["sysid"] == 2 and cut_at < outage["lost_s"] <= cut_at + 3.5
    assert back_at <= outage["recovered_s"] < back_at + 1.0
    # no wall clock given: the outage's "wall" seconds are the caller's (simulated) ones
    assert outage["wall_s"] == pytest.approx(outage["recovered_s"] - outage["lost_s"], abs=0.2)
    assert c.outcome.record()["outages"] == summary["outages"]


# --- preparing and starting: time-outs and conditions ---------------------------------------------------


def test_a_vehicle_that_never_answers_fails_the_preparation_with_a_clear_error():
    mission = example("ch5-lqr")
    world = World(mission, absent=(3,), timeouts=Timeouts(arm_s=2.0))
    world.coordinator.prepare(world.now)
    world.run(4.0)
    c = world.coordinator
    assert c.state == "failed"
    assert "vehicle 3 (rover) not armed within 2 s: never heard from" in c.outcome.error
    assert world.log()[-1].endswith(c.outcome.error)


def test_failing_conditions_block_the_start_unless_overridden():
    """ch4 with τ_max = 1.5 s: t_0^4 + τ_max ≥ h breaks Theorem 4.1's delay bound."""
    text = (EXAMPLES / "ch4-event-triggered.toml").read_text().replace("max_delay_s = 0.6", "max_delay_s = 1.5")
    mission = parse_mission(text, "ch4-slow.toml")
    recorder = SimpleNamespace(sent=[], send=lambda *a: recorder.sent.append(a), send_all=lambda *a: None,
                               command=lambda *a: recorder.sent.append(a), set_mode=lambda *a: None)
    model = SimpleNamespace(vehicles={})
    blocked = Coordinator(mission, recorder, model)
    assert any(not cond.holds for cond in blocked.conditions)
    with pytest.raises(ConditionsFailed, match="conditions fail"):
        blocked.start(0.0)
    assert blocked.state == "idle" and not recorder.sent
    assert any(e.level == "error" and "no override" in e.text for e in blocked.log.events)

    world = World(mission, override=True)
    c = world.coordinator
    c.start(world.now)
    assert c.state == "preparing" and c.outcome.override_used
    world.run_until_state("running", 20.0)
    world.run(1.0)
    assert any("override" in line for line in world.log())
    assert c.outcome.record()["override"] is True and c.outcome.summary()["override"] is True
    assert c.outcome.summary()["conditions"] == [cond.as_dict() for cond in c.conditions]


# --- the synchronous protocols' choices, without vehicles -------------------------------------------------


class _Still:
    """A model of vehicles that stand where the mission puts them, always fresh; a link that
    records, arms and answers every setup READY at once."""

    def __init__(self, mission) -> None:
        self.mission = mission
        self.vehicles = {
            a.id: SimpleNamespace(pos_enu_m=np.array([a.x, a.y, mission.protocol.safety_height_m if a.kind == "quad"
                                                      else 0.0]), vel_enu_mps=np.array([0.01 * a.id, -0.02, 0.0]),
                                  armed=False, mode=Mode.HOLD, last_update=0.0)
            for a in mission.agents
        }
        self.sent: list = []
        self.coordinator = None

    def send(self, sysid, msg):
        self.sent.append((sysid, msg))
        if msg.get_type() == "CONCORD_SETUP" and msg.protocol:
            status = M.MAVLink_concord_status_message(msg.mission_id, M.CONCORD_STATE_READY, 0, 0, 0, 0, 0)
            self.coordinator.handle(sysid, status, 0.0)

    def send_all(self, msg):
        for sysid in self.vehicles:
            self.send(sysid, msg)

    def command(self, sysid, command, *params):
        if command == M.MAV_CMD_COMPONENT_ARM_DISARM:
            self.vehicles[sysid].armed = True

    def set_mode(self, sysid, mode):
        self.vehicles[sysid].mode = mode

    def step(self, now):
        for vs in self.vehicles.values():
            vs.last_update = now
        self.coordinator.step(now)


@pytest.mark.parametrize("name", ["ch3-first-order", "ch3-second-order"])
def test_sampled_protocols_pick_the_simulators_periods_graphs_and_gains(name):
    """m_k from the generator seeded [seed, 3], G(t_k) from the schedule, β_k (and α_k) from
    GainPolicy: the same sequence as mission.maths.ideal (and so sitl.batched); each vehicle gets the
    round's gains, its own sample, |N_i| neighbour states with a_ij, and t_{k+1}."""
    mission = example(name)
    still = _Still(mission)
    c = Coordinator(mission, still, still, mission_id=7)
    still.coordinator = c
    c.start(0.0)
    still.step(0.0)  # armed now: the setups go out, answered READY at once
    still.step(0.0)  # and CONSENSUS
    assert c.state == "running", c.log.events
    now = 0.0
    while c.clock.time(now) < 40.0:
        now += 0.01
        still.step(now)
    ideal = simulate_ideal(mission).samples
    assert len(c.samples) > 5
    for mine, theirs in zip(c.samples, ideal):
        assert (mine["k"], mine["m"], mine["graph"]) == (theirs["k"], theirs["m"], theirs["graph"])
        assert mine["t_s"] == pytest.approx(theirs["t_s"]) and mine["beta"] == pytest.approx(theirs["beta"])
        if theirs["alpha"] is not None:
            assert mine["alpha"] == pytest.approx(theirs["alpha"])
    second = name.endswith("second-order")
    last = c.samples[-1]
    graph = mission.schedule().graph(last["k"])
    for i in mission.ids:
        vectors = [decode(m) for j, m in still.sent if j == i and m.get_type() == "CONCORD_STATE_VECTOR"]
        vectors = [v for v in vectors if v.k == last["k"]]
        (header,) = [v for v in vectors if v.part == ROUND]
        (own,) = [v for v in vectors if v.part == OWN]
        states = [v for v in vectors if v.part == NEIGHBOUR]
        a = mission.agent(i)
        assert header.count == len(states) == len(graph.neighbours(i))
        assert header.values == pytest.approx(last["common"]) and len(header.values) == (2 if second else 1)
        assert own.values[:2] == pytest.approx((a.x, a.y)) and len(own.values) == (4 if second else 2)
        assert header.t_next_ms - header.t_ms == round(last["m"] * mission.protocol.h_s * 1000)
        for m in states:
            assert m.weight == graph.adjacency[graph.index(i), graph.index(m.about)] > 0
            assert m.values[:2] == pytest.approx((mission.agent(m.about).x, mission.agent(m.about).y))


@pytest.mark.parametrize("floored", [False, True])
def test_a_silent_vehicle_is_lost_after_the_bound_and_of_the_wall_floor_too_when_there_is_one(floored):
    """Free-running at 10x a vehicle whose state stops updating is 3 s stale after 0.3 s of
    wall: with a wall floor it is lost only once 3 s of wall have passed too; without one
    (lockstep, where it must not depend on the machine) after 3 simulated seconds."""
    mission = example("ch3-first-order")
    still = _Still(mission)
    wall = [0.0]
    c = Coordinator(mission, still, still, wall_floor=(lambda: wall[0]) if floored else None)
    still.coordinator = c
    c.start(0.0)
    still.step(0.0)
    still.step(0.0)
    assert c.state == "running"
    now, lost_at = 0.0, None
    while now < 60.0 and lost_at is None:
        now = round(now + 0.1, 6)
        wall[0] = now / 10.0
        for sysid, vs in still.vehicles.items():
            if sysid != 2:
                vs.last_update = now
        c.step(now)
        lost_at = now if c.presence.lost else None
    assert c.presence.lost == {2}
    assert lost_at == pytest.approx(30.1 if floored else 3.1)


def test_mission_time_counts_the_callers_seconds_and_the_coordinator_never_imports_the_vehicles():
    mission = example("ch3-first-order")
    still = _Still(mission)
    c = Coordinator(mission, still, still)
    still.coordinator = c
    assert c.clock.time(5.0) is None and 0 < c.mission_id < 2**32
    c.start(100.0)
    still.step(100.0)
    still.step(100.0)
    assert c.state == "running" and c.clock.time(100.0) == 0.0
    assert c.clock.time(105.0) == pytest.approx(5.0)
    with pytest.raises(ValueError):
        Coordinator(mission, still, still, mission_id=0)
    code = "import sys, gcs.coordinator; sys.exit(any(m == 'sitl' or m.startswith('sitl.') for m in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_stopping_the_clock_freezes_mission_time_and_nothing_else():
    """What concord up does when it is interrupted mid-mission: the times it logs while it
    writes the run folder stay at the moment it stopped."""
    world = started(example("ch3-first-order"))
    c = world.coordinator
    world.run(2.0)
    before = c.clock.time(world.now)
    c.clock.stop(world.now)
    assert c.clock.time(world.now + 5.0) == before and c.state == "running"


def test_the_record_goes_to_disk_as_the_run_goes_and_reads_back_whole():
    """A large fleet's rows (136 bytes a vehicle, ten a second) must not grow the ground
    station: 300 rows of 100 vehicles (4 MB) leave the heap as it was, and read back as taken."""
    import tracemalloc

    from gcs.coordinator.common import Agent
    from gcs.coordinator.recorder import Recorder
    from gcs.coordinator.view import FleetView

    n = 100
    kinds = [Kind.QUAD if i % 2 else Kind.ROVER for i in range(n)]
    states = {i + 1: SimpleNamespace(pos_enu_m=(i, -i, 0.5 * (i % 2)), vel_enu_mps=(0.1, 0.2, 0.0), heading_rad=0.3,
                                     attitude=(0.01, 0.02, 0.3), attitude_target=(0.0, 0.01, 0.3),
                                     wheel_mps=(0.2, -0.2), pwm_us=(1100, 1200, 1300, 1400)) for i in range(n)}
    agents = [Agent(i + 1, kinds[i], i) for i in range(n)]
    recorder = Recorder(SimpleNamespace(agents=[]), agents, FleetView(SimpleNamespace(vehicles=states)))
    tracemalloc.start()
    for k in range(400):
        recorder.take(k * 0.1)
        if k == 99:  # (the interpreter's free lists and caches are full by then)
            before = tracemalloc.get_traced_memory()[0]
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 100_000, grown
    recorder.take(39.9)  # never two rows at one time, nor one back in time
    times, a = recorder.arrays()
    assert times.shape == (400,) and times[-1] == pytest.approx(39.9)
    assert a["xy"].shape == (400, n, 2) and a["z"].shape == (400, n) and a["duty"].shape == (400, n, 4)
    assert a["xy"][-1, 7].tolist() == [7.0, -7.0] and a["z"][3, 7] == 0.5 and a["heading"][5, 9] == 0.3
    assert np.isnan(a["duty"][0, 0]).all() and np.isnan(a["wheels"][0, 1]).all()  # a robot has no PWM, a quad no wheels
    assert a["wheels"][0, 0].tolist() == [0.2, -0.2] and a["att"][0, 1].tolist() == [0.01, 0.02, 0.3]


def test_the_least_robot_separation_is_the_nearest_pair_of_any_row_without_a_matrix():
    from gcs.coordinator.recorder import min_separation

    rng = np.random.default_rng(7)
    xy = rng.uniform(-3.0, 3.0, (40, 12, 2))
    xy[5, 3] = np.nan  # a robot not heard at that row
    d = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=-1)
    iu = np.triu_indices(12, 1)
    assert min_separation(xy) == pytest.approx(float(np.nanmin(d[:, iu[0], iu[1]])), rel=1e-12)
    assert min_separation(np.full((3, 2, 2), np.nan)) == math.inf  # never two known at once
