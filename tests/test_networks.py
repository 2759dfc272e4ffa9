"""Fleets of more than 250 vehicles (issue 32, item 2): MAVLink networks of at most 250,
the messages that name a vehicle or an agent beyond a byte, and the world's participants
told apart by (network, system id)."""

from __future__ import annotations

import math
import socket
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.link import GcsLink
from mission.dialect import concord as M
from mission.dialect.consensus import NEIGHBOUR, ROUND, ConsensusMessageError, MissionSetup, StateVector, decode
from mission.dialect.world import GROUND_STATION, ROVER, Flow, Grant, Join, Reached, WorldState
from mission.dialect.world import decode as decode_world
from mission.files.missionfile import parse_mission
from mission.wire import ports
from mission.wire.lockstep import Lockstep
from mission.wire.networks import MAX_AGENT_ID, NETWORK_SIZE, address, named_system, network_count, system_name
from mission.wire.vehicle_args import VehicleArgs
from tests.missions import ring_mission

SENDER = M.MAVLink(None, srcSystem=255, srcComponent=190)


def wire(msg):
    """``msg`` packed and parsed back, as a receiver sees it."""
    parsed = M.MAVLink(None).parse_buffer(msg.pack(SENDER))
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


def test_a_fleet_is_cut_into_networks_of_250_with_the_plans_system_ids():
    addresses = [address(n) for n in range(1000)]
    assert len(set(addresses)) == 1000 and network_count(1000) == 4 and network_count(250) == 1
    assert addresses[0] == (0, 1) and addresses[249] == (0, 251) and addresses[250] == (1, 1)
    for network in range(4):
        ids = [s for k, s in addresses if k == network]
        assert len(ids) == NETWORK_SIZE and all(ports.sysid_problem(s) is None for s in ids)  # never 245 or 255
    with pytest.raises(ValueError):
        address(-1)


@given(st.integers(1, 254), st.integers(0, 39))
def test_a_vehicles_lines_name_its_network_beyond_the_first(sysid, network):
    line = f"concord sitl rover: {system_name(sysid, network)}, GCS udpout:127.0.0.1:14551, ready"
    assert named_system(line) == (network, sysid)
    assert ("network" in line) == (network > 0)  # network 0's lines read as before


@given(st.integers(1, MAX_AGENT_ID), st.integers(0, MAX_AGENT_ID), st.integers(1, MAX_AGENT_ID))
def test_agents_and_counts_beyond_a_byte_survive_the_wire(about, count, agents):
    vector = StateVector(7, 3, 11, NEIGHBOUR, 2, 100, (1.0, 2.0), about=about, count=count, weight=0.5)
    assert decode(wire(vector.message())) == vector
    setup = MissionSetup(7, 3, 11, agents, 0.0, 0.25, 0.5, agent=about)  # (floats a float32 keeps)
    assert decode(wire(setup.message())) == setup


def test_a_frame_of_network_0_is_what_it_was_before_networks():
    """The extensions are 0 and MAVLink 2 trims them: old peers see the frames they knew."""
    small = StateVector(7, 3, 11, ROUND, 2, 100, (1.0,), t_next_ms=200, count=3)
    frame = small.message().pack(SENDER)
    before = M.MAVLink_concord_state_vector_message(7, 1, 3, 11, ROUND, 2, 100, 200, 0, 3, 0, math.nan, 1,
                                                    [1.0] + [0.0] * 31).pack(M.MAVLink(None, 255, 190))
    assert frame == before


@pytest.mark.parametrize("field, small, wide", [("count", 3, 300), ("about", 7, 400)])
def test_a_wide_count_must_come_with_a_full_byte(field, small, wide):
    msg = StateVector(7, 3, 11, NEIGHBOUR, 2, 100, (1.0,), about=9, count=1, weight=1.0).message()
    setattr(msg, field, small)
    setattr(msg, {"count": "neighbours", "about": "about_agent"}[field], wide)
    with pytest.raises(ConsensusMessageError, match="not 255"):
        decode(wire(msg))


def test_the_world_tells_apart_two_vehicles_with_one_system_id():
    ls = Lockstep(expected=3, speedup=None)
    ls.join(Join(5, ROVER, 0, 0.0, 0.0), 0.0)
    ls.join(Join(5, ROVER, 0, 3.0, 0.0, network=1), 0.0)
    ls.join(Join(200, GROUND_STATION), 0.0)
    ls.flow((1, 5), 4, sender=(0, 200))
    granted, states = [], []
    for _ in range(3):  # the station acts at each boundary, then the vehicles run
        for item in ls.poll(0.0):
            if isinstance(item, WorldState):
                states.append((item.network, item.sysid, item.x))
            elif item.receiver == (0, 200):
                ls.reached(Reached(200, item.time_us), 0.0)
            else:
                granted.append((item.receiver, item.expect))
                ls.reached(Reached(5, item.until_us, x=10.0 + item.target_network, network=item.target_network), 0.0)
    assert {receiver for receiver, _ in granted} == {(0, 5), (1, 5)} and len(ls.participants) == 3
    assert (1, 4) in {(r[0], e) for r, e in granted} and ((0, 5), 4) not in granted  # the flow was network 1's
    assert {(0, 5, 10.0), (1, 5, 11.0)} <= set(states)
    assert ls.participants[(1, 5)].name == "rover 5 of network 1"


def test_a_ground_station_takes_part_on_network_0_alone():
    ls = Lockstep()
    ls.join(Join(200, GROUND_STATION, network=2), 0.0)
    assert not ls.participants and ls.refused == {"ground station off network 0": 1}


@pytest.mark.parametrize("item", [Join(5, ROVER, network=3), Reached(5, 10, network=3),
                                  Grant(5, 0, 10, 1.0, 2.0, 3.0, target_network=3), Flow(200, 5, 9, receiver_network=3),
                                  WorldState(200, 5, ROVER, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, network=3)])
def test_the_worlds_messages_carry_the_network(item):
    assert decode_world(wire(item.message())) == item


def test_a_vehicle_is_put_on_a_network_by_its_command_line():
    args = VehicleArgs.from_argv(["rover", "--sysid=5", "--network=3"])
    assert args.network == 3 and VehicleArgs.from_argv(args.argv()) == args
    assert "--network" not in " ".join(VehicleArgs.from_argv(["rover"]).argv())
    with pytest.raises(ValueError, match="network from 0 to 39"):
        VehicleArgs.from_argv(["rover", "--network=40"])


def _vehicle_socket(port: int) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.connect(("127.0.0.1", port))
    sock.settimeout(2.0)
    return sock


def test_the_station_hears_one_system_id_on_two_networks_as_two_vehicles(tmp_path):
    """The link on two ports names (network, system id) by the fleet's ids, answers each on
    its own network with the system id it has there, and refuses a system no vehicle has."""
    link = GcsLink(["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"], clock=lambda: 0.0, tlog=tmp_path / "traffic.tlog",
                   ids={(0, 1): 7, (1, 1): 300})
    try:
        first, second = (_vehicle_socket(sock.address[1]) for sock in link.socks)
        codec = M.MAVLink(None, srcSystem=1, srcComponent=1)
        heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GROUND_ROVER, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
        first.send(heartbeat.pack(codec))
        second.send(heartbeat.pack(codec))
        second.send(M.MAVLink(None, srcSystem=2, srcComponent=1).heartbeat_encode(2, 12, 0, 0, 3).pack(
            M.MAVLink(None, srcSystem=2, srcComponent=1)))
        heard = []
        for _ in range(100):
            heard += [name for name, _ in link.poll(0.0)]
            if len(heard) >= 2 and link.counters["unnamed"]:
                break
            time.sleep(0.01)
        assert sorted(heard) == [7, 300] and link.counters["unnamed"] == 1
        assert "system 2 of network 1 is no vehicle of this fleet" in str(link.trust.refusals())
        st = link.stats[300]
        assert (st.network, st.system_id, link.address_of(300), link.named(1, 1)) == (1, 1, (1, 1), 300)
        assert link.command(300, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        msg = M.MAVLink(None).parse_char(second.recv(300))
        assert msg.get_type() == "COMMAND_LONG" and msg.target_system == 1  # its system id on network 1
        assert len(link.filenos()) == 2
    finally:
        link.close()
        for s in (first, second):
            s.close()
    assert (tmp_path / "traffic.tlog").stat().st_size and (tmp_path / "traffic-network-1.tlog").stat().st_size


def test_a_mission_of_251_agents_runs_with_its_last_on_network_1():
    """Issue 32: the station, the world and the vehicles of a 251-agent mission, in one
    process (concord.simulate): agent 1251 is system 1 of network 1 beside system 1 of
    network 0, is set up, samples and is sampled, and nothing either sends is refused
    (each signs on a stream of its own)."""
    from concord.simulate import FleetInOneProcess

    mission = parse_mission(ring_mission(251, first_id=1001, duration_s=2.0), "ring.toml")
    fleet = FleetInOneProcess(mission).run()
    summary = fleet.summary()
    assert summary["samples"] == 2 and set(summary["broadcasts"].values()) == {2}
    assert len(summary["broadcasts"]) == 251 and summary["refused"]["datagrams"] == 0
    assert summary["world"]["datagrams"] == 0 and summary["vehicles"]["datagrams"] == 0
    link = fleet.station.link
    assert link.counters["bad_signature"] == link.counters["unnamed"] == link.counters["foreign"] == 0
    st = link.stats[1251]
    assert (st.network, st.system_id) == (1, 1) and (link.stats[1001].network, link.stats[1001].system_id) == (0, 1)
    start = next(a for a in mission.agents if a.id == 1251)
    assert math.dist(summary["final"]["1251"], (start.x, start.y)) > 0.05  # it ran to its sample
