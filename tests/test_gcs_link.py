"""The ground station's link (gcs.link.GcsLink) and its traffic log (gcs.runlog).

Most tests feed synthetic frames (:meth:`GcsLink.receive`, or real datagrams on loopback)
with a fake clock; the last ones run real ``concord sitl`` vehicles on free loopback
ports, all reporting into one GcsLink.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.fleet_model import FleetModel
from gcs.launcher import FREE, Fleet, FleetSpec
from gcs.link import (
    GcsLink,
    LinkError,
    LinkEvent,
)
from gcs.runlog import RunFolder, TlogWriter, read_tlog
from mission.dialect import concord as M
from mission.dialect.signing import signing_timestamp
from mission.wire.keys import write_key
from mission.wire.modes import Mode
from mission.wire.ports import parse_link_url
from sitl.autopilot_params import build_params

ROOT = Path(__file__).resolve().parents[1]
MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"
KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
A = ("127.0.0.1", 40001)
B = ("127.0.0.1", 40002)


class Sender:
    """A synthetic vehicle: packs frames as system ``sysid`` (component 1), optionally signed."""

    def __init__(self, sysid: int, key: bytes | None = None, component: int = 1) -> None:
        self.codec = M.MAVLink(None, sysid, component)
        if key is not None:
            s = self.codec.signing
            s.secret_key, s.sign_outgoing, s.link_id = key, True, 0
            s.timestamp = signing_timestamp(time.time())

    def frame(self, msg) -> bytes:
        """The next frame of ``msg`` (sequence number advanced)."""
        buf = msg.pack(self.codec)
        self.codec.seq = (self.codec.seq + 1) & 0xFF
        return bytes(buf)

    def skip(self, n: int) -> None:
        """Lose the next ``n`` sequence numbers."""
        self.codec.seq = (self.codec.seq + n) & 0xFF

    def heartbeat(self, mav_type: int = M.MAV_TYPE_GROUND_ROVER, armed: bool = False, mode: Mode = Mode.HOLD) -> bytes:
        """A PX4-like HEARTBEAT frame."""
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return self.frame(M.MAVLink_heartbeat_message(mav_type, M.MAV_AUTOPILOT_PX4, base, mode.custom_mode, 3, 3))

    def attitude(self, t_ms: int = 0) -> bytes:
        """An ATTITUDE frame."""
        return self.frame(M.MAVLink_attitude_message(t_ms, 0.1, 0.2, 0.3, 0, 0, 0))


def make_link(**kwargs) -> GcsLink:
    """A link on a free loopback port with a fake clock at 0 (for send()) unless given."""
    kwargs.setdefault("clock", lambda: 0.0)
    return GcsLink("udpin:127.0.0.1:0", **kwargs)


def decode(buf: bytes, key: bytes | None = None):
    """Decode one frame as a vehicle would (checking the signature when ``key``)."""
    codec = M.MAVLink(None, 1, 1)
    if key is not None:
        codec.signing.secret_key = key
    return codec.decode(bytearray(buf))


def drain(sock: socket.socket, timeout_s: float = 0.5) -> list:
    """Every frame that arrives at ``sock`` within ``timeout_s`` of the last one, decoded."""
    sock.settimeout(timeout_s)
    out = []
    try:
        while True:
            data, _ = sock.recvfrom(65535)
            out.append(decode(data))
    except TimeoutError:
        return out


# --- addresses -------------------------------------------------------------------------


def test_link_urls_as_both_ends_write_them():
    assert parse_link_url("udpin:127.0.0.1:14550") == ("udpin", "127.0.0.1", 14550)
    assert parse_link_url("udpin://0.0.0.0:14550") == ("udpin", "0.0.0.0", 14550)
    assert parse_link_url("udp:127.0.0.1:14551") == ("udpin", "127.0.0.1", 14551)
    assert parse_link_url("127.0.0.1:0") == ("udpin", "127.0.0.1", 0)
    assert parse_link_url("udpin::14540") == ("udpin", "0.0.0.0", 14540)
    assert parse_link_url("udpout:10.0.0.2:14550") == ("udpout", "10.0.0.2", 14550)
    for bad in ("tcp:1.2.3.4:5", "udpin:127.0.0.1", "udpin:127.0.0.1:70000", "udpout::14550", "udpout:1.2.3.4:0",
                "udpin:x:y"):
        with pytest.raises(LinkError):
            parse_link_url(bad)


def test_a_taken_port_is_a_clear_error():
    with make_link() as first:
        with pytest.raises(LinkError, match="Address already in use|in use"):
            GcsLink(f"udpin:127.0.0.1:{first.address[1]}")


def test_a_bad_key_is_refused():
    with pytest.raises(ValueError, match="32 bytes"):
        make_link(signing_key=b"short")


# --- receiving -----------------------------------------------------------------------------


def test_two_vehicles_interleaved_are_told_apart_by_system_id():
    link = make_link()
    a, b = Sender(1), Sender(2)
    got = []
    for k in range(20):
        got += link.receive(a.attitude(k), A, 0.1 * k)
        got += link.receive(b.heartbeat(M.MAV_TYPE_QUADROTOR), B, 0.1 * k)
    assert [s for s, _ in got] == [1, 2] * 20
    assert {m.get_type() for s, m in got if s == 1} == {"ATTITUDE"}
    assert link.stats[1].address == A and link.stats[2].address == B
    assert link.stats[1].frames == link.stats[2].frames == 20
    assert link.stats[1].lost_frames == link.stats[2].lost_frames == 0
    assert link.stats[2].mav_type == M.MAV_TYPE_QUADROTOR
    assert link.sysids == [1, 2]
    link.close()


def test_a_frame_split_across_datagrams_is_joined_even_with_another_vehicle_in_between():
    link = make_link()
    a, b = Sender(1), Sender(2)
    fa, fb = a.heartbeat(), b.heartbeat()
    assert link.receive(fa[:7], A, 0.0) == []
    assert [s for s, _ in link.receive(fb, B, 0.0)] == [2]
    assert [s for s, _ in link.receive(fa[7:] + a.attitude(), A, 0.0)] == [1, 1]
    assert link.counters["split_frames"] == 1
    assert link.counters["bad_crc"] == link.counters["garbage"] == 0
    link.close()


def test_several_frames_in_one_datagram():
    link = make_link()
    a = Sender(5)
    data = b"".join(a.attitude(k) for k in range(10))
    assert len(link.receive(data, A, 0.0)) == 10
    assert link.stats[5].lost_frames == 0
    link.close()


def test_garbage_bad_crc_and_cut_frames_are_counted_and_the_good_frames_still_come_through():
    link = make_link()
    a = Sender(3)
    good = a.attitude()
    corrupt = bytearray(a.attitude())
    corrupt[12] ^= 0xFF  # payload byte: CRC fails
    data = b"hello\x00\x01" + bytes(corrupt) + good + b"\xfd\x09" + b"junk" + a.heartbeat()
    got = link.receive(data, A, 0.0)
    assert [m.get_type() for _, m in got] == ["ATTITUDE", "HEARTBEAT"]
    c = link.counters
    assert c["bad_crc"] >= 1 and c["garbage"] >= 1 and c["rx_frames"] == 2
    link.close()


def test_a_false_start_marker_near_the_end_does_not_hold_back_a_good_frame():
    link = make_link()
    a = Sender(3)
    good = a.attitude()
    got = link.receive(b"\xfd\xf0\x00" + good, A, 0.0)  # claims a 252-byte frame that never comes
    assert [m.get_type() for _, m in got] == ["ATTITUDE"]
    assert link.counters["split_frames"] == 0
    link.close()


def test_unknown_message_ids_are_counted_not_returned():
    link = make_link()
    codec = M.MAVLink(None, 4, 1)
    msg = M.MAVLink_attitude_message(0, 0, 0, 0, 0, 0, 0)
    buf = bytearray(msg.pack(codec))
    buf[7:10] = (43999).to_bytes(3, "little")  # an id the dialect does not have
    assert link.receive(bytes(buf), A, 0.0) == []
    assert link.counters["unknown_id"] == 1
    link.close()


def test_our_own_system_id_is_dropped():
    link = make_link()
    assert link.receive(Sender(255, component=190).heartbeat(), A, 0.0) == []
    assert link.counters["own"] == 1 and link.stats == {}
    link.close()


@settings(max_examples=300, deadline=None)
@given(st.lists(st.binary(max_size=300), max_size=6), st.integers(0, 3))
def test_random_datagrams_never_raise_and_never_stop_later_frames(chunks, where):
    link = make_link()
    try:
        a = Sender(9)
        for chunk in chunks:
            link.receive(chunk, A, 0.0)
        link.receive(b"\xfd" * where, B, 0.0)  # another address's rubbish must not matter
        got = link.receive(a.heartbeat(), A, 1.0) + link.receive(a.heartbeat(), A, 1.0)
        # the first may join a kept tail from the rubbish before it, the second one must be clean
        assert sum(1 for s, m in got if s == 9 and m.get_type() == "HEARTBEAT") >= 1
        link.tick(2.0)
    finally:
        link.close()


def test_mavlink1_frames_are_accepted_without_signing():
    link = make_link()
    codec = M.MAVLink(None, 6, 1)
    buf = M.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(codec, force_mavlink1=True)
    assert buf[0] == 0xFE
    assert [s for s, _ in link.receive(bytes(buf), A, 0.0)] == [6]
    link.close()


# --- loss from sequence numbers ------------------------------------------------------------


def test_loss_from_sequence_gaps_per_component():
    link = make_link()
    autopilot, camera = Sender(1), Sender(1, component=100)
    now = 0.0
    for k in range(100):
        if k % 10 == 9:
            autopilot.skip(1)  # one in ten lost
        link.receive(autopilot.attitude(), A, now)
        link.receive(camera.heartbeat(), A, now)  # its own sequence: no loss
        now += 0.02
        link.tick(now)
    st_ = link.stats[1]
    assert st_.lost_frames == 10
    assert st_.frames == 200
    assert st_.total_loss_pct == pytest.approx(100 * 10 / 210)
    assert st_.loss_pct == pytest.approx(100 * 10 / 210, abs=1.0)
    link.close()


def test_sequence_wraps_and_late_and_repeated_frames_are_not_loss():
    link = make_link()
    a = Sender(1)
    frames = [a.attitude() for _ in range(600)]  # wraps twice
    for f in frames[:300]:
        link.receive(f, A, 0.0)
    assert link.stats[1].lost_frames == 0
    link.receive(frames[301], A, 0.0)  # 300 is late ...
    assert link.stats[1].lost_frames == 1
    link.receive(frames[300], A, 0.0)  # ... and comes
    link.receive(frames[300], A, 0.0)  # (a late duplicate)
    link.receive(frames[301], A, 0.0)  # a duplicate of the last
    st_ = link.stats[1]
    assert st_.lost_frames == 0 and st_.late_frames >= 1 and st_.duplicates == 1
    for f in frames[302:]:
        link.receive(f, A, 0.0)
    assert link.stats[1].lost_frames == 0
    link.close()


def test_rate_over_the_window():
    link = make_link()
    a = Sender(1)
    now = 0.0
    for k in range(1000):  # 50 Hz for 20 s
        link.receive(a.attitude(), A, now)
        if k % 5 == 0:
            link.receive(a.heartbeat(), A, now)
        now += 0.02
        link.tick(now)
    assert link.stats[1].rate_hz == pytest.approx(60.0, rel=0.05)
    assert link.rate_hz == pytest.approx(60.0, rel=0.05)
    for _ in range(300):  # silence: the rate falls to 0 within the window
        now += 0.02
        link.tick(now)
    assert link.stats[1].rate_hz == 0.0
    link.close()


# --- new, lost, recovered ----------------------------------------------------------------


def test_new_lost_and_recovered_with_a_fake_clock():
    link = make_link(lost_after_s=3.0)
    a = Sender(7)
    link.receive(a.heartbeat(), A, 0.0)
    assert link.tick(0.0) == [LinkEvent("new", 7, 0.0, "first heard from 127.0.0.1:40001")]
    events = []
    t = 0.0
    while t < 10.0:  # heartbeats until 2 s, then only other traffic (it does not keep the link)
        t = round(t + 0.1, 6)
        link.receive(a.heartbeat() if t <= 2.0 and t % 1.0 == 0 else a.attitude(), A, t)
        events += [(e.kind, e.time) for e in link.tick(t)]
    assert events == [("lost", pytest.approx(5.1))]
    assert link.stats[7].lost and link.stats[7].last_heartbeat_age_s == pytest.approx(8.0)
    link.receive(a.heartbeat(), A, 10.05)
    assert [(e.kind, e.sysid) for e in link.tick(10.1)] == [("recovered", 7)]
    assert not link.stats[7].lost and link.stats[7].lost_count == 1
    link.close()


def test_free_running_a_vehicle_is_lost_only_after_the_bound_in_wall_time_too():
    """At 10x a vehicle whose HEARTBEATs stop is silent 3 simulated seconds after 0.3 s of
    wall: with the wall floor (a free-running station) it is lost only once 3 s of wall have
    passed as well; without one (lockstep) simulated time alone decides."""
    wall = [0.0]
    floored, plain = make_link(lost_after_s=3.0, wall_floor=lambda: wall[0]), make_link(lost_after_s=3.0)
    for link in (floored, plain):
        link.receive(Sender(7).heartbeat(), A, 0.0)
        link.tick(0.0)
    lost_at = {}
    t = 0.0
    while t < 40.0:
        t = round(t + 0.1, 6)
        wall[0] = t / 10.0
        for name, link in (("floored", floored), ("plain", plain)):
            if any(e.kind == "lost" for e in link.tick(t)):
                lost_at[name] = t
    assert lost_at["plain"] == pytest.approx(3.1)
    assert lost_at["floored"] == pytest.approx(30.1)
    for link in (floored, plain):
        link.close()


def test_a_vehicle_that_never_sends_a_heartbeat_is_lost_after_its_first_frame():
    link = make_link()
    link.receive(Sender(8).attitude(), A, 1.0)
    assert [e.kind for e in link.tick(1.0)] == ["new"]
    assert link.tick(3.9) == []
    assert [e.kind for e in link.tick(4.1)] == ["lost"]
    link.close()


def test_a_restarted_vehicle_is_followed_to_its_new_address_once_the_old_one_is_silent():
    """Issue 11: a known system id keeps its address. A restarted vehicle, silent at the
    old one for lost_after_s, is followed to the new one on its second HEARTBEAT in a
    row there, with a "moved" event and no loss counted."""
    link = make_link()
    old, new = Sender(3), Sender(3)
    new.skip(77)
    for _ in range(5):
        link.receive(old.heartbeat(), A, 0.0)
    link.tick(0.0)
    silent = link.lost_after_s + 0.1
    assert link.receive(new.heartbeat(), B, silent) == []  # the first one from B: not yet
    assert link.stats[3].address == A
    (accepted,) = link.receive(new.heartbeat(), B, silent + 1.0)
    assert accepted[0] == 3
    st_ = link.stats[3]
    assert st_.address == B and st_.address_changes == 1 and st_.lost_frames == 0
    (moved,) = [e for e in link.tick(silent + 1.0) if e.kind == "moved"]
    assert moved.sysid == 3 and str(B[1]) in moved.detail
    link.close()


def test_a_forged_frame_from_another_address_is_dropped_and_never_redirects_the_station():
    """One forged frame with a vehicle's system id used to move the vehicle's address to
    the forger's: the station's commands and samples then went to the forger."""
    link = make_link()
    vehicle, forger = Sender(4), Sender(4)
    link.receive(vehicle.heartbeat(), A, 0.0)
    forged = [forger.frame(M.MAVLink_statustext_message(4, b"forged", 0, 0)), forger.heartbeat(), forger.heartbeat()]
    for t, frame in zip((0.5, 0.6, 0.7), forged):
        assert link.receive(frame, B, t) == []
    link.receive(vehicle.heartbeat(), A, 1.0)
    st_ = link.stats[4]
    assert st_.address == A and st_.address_changes == 0 and link.counters["foreign"] == 3
    assert link.send(4, M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # still to the vehicle's own address
    link.close()


# --- sending --------------------------------------------------------------------------------


@pytest.fixture
def peers():
    """Two loopback sockets playing vehicles 1 and 2, and a link that has heard both."""
    socks = []
    for _ in range(2):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    link = make_link()
    senders = [Sender(1), Sender(2)]
    for s, sender in zip(socks, senders):
        s.sendto(sender.heartbeat(armed=(sender.codec.srcSystem == 2)), link.address)
    deadline = time.monotonic() + 2.0
    while len(link.stats) < 2 and time.monotonic() < deadline:
        link.poll(0.0)
        time.sleep(0.005)
    assert sorted(link.stats) == [1, 2]
    yield link, socks
    link.close()
    for s in socks:
        s.close()


def test_own_heartbeat_to_every_vehicle_at_1_hz(peers):
    link, socks = peers
    assert [e.kind for e in link.tick(0.0)] == ["new", "new"]
    for t in (0.5, 0.99, 1.0, 1.5, 2.0, 2.2):
        link.tick(t)
    for s in socks:
        beats = [m for m in drain(s, 0.2) if m.get_type() == "HEARTBEAT"]
        # one at once for a new vehicle, then the periodic ones at 0, 1 and 2 s
        assert len(beats) == 4
        hb = beats[0]
        assert (hb.type, hb.autopilot, hb.system_status) == (M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID,
                                                              M.MAV_STATE_ACTIVE)
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (255, 190)
        seqs = [m.get_seq() for m in beats]
        assert seqs == list(range(seqs[0], seqs[0] + 4))  # each vehicle sees its own unbroken sequence


def test_command_and_set_mode_and_the_helpers(peers):
    link, socks = peers
    assert link.command(1, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert link.set_mode(1, Mode.CONSENSUS)
    assert link.set_mode(2, Mode.HOLD)  # vehicle 2 said it is armed
    assert link.arm(2) and link.disarm(2, force=True) and link.takeoff(1) and link.land(1)
    one = [m for m in drain(socks[0], 0.2) if m.get_type() == "COMMAND_LONG"]
    two = [m for m in drain(socks[1], 0.2) if m.get_type() == "COMMAND_LONG"]
    assert (one[0].target_system, one[0].target_component, one[0].command, one[0].param1) == (1, 1, 400, 1.0)
    assert (one[1].command, one[1].param1, one[1].param2, one[1].param3) == (176, 1.0, 4.0, 10.0)
    assert (two[0].command, two[0].param1, two[0].param2, two[0].param3) == (176, 129.0, 4.0, 3.0)
    assert (two[2].command, two[2].param1, two[2].param2) == (400, 0.0, 21196.0)
    takeoff = one[2]
    assert takeoff.command == 22 and all(math.isnan(p) for p in (takeoff.param1, takeoff.param7))
    assert one[3].command == 21
    with pytest.raises(ValueError):
        link.command(1, 400, *range(8))


def test_param_list_request_and_param_sets_as_px4_expects(peers):
    link, socks = peers
    int32, real32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32
    assert link.request_params(1)
    assert link.set_param(1, "GND_SPEED_TRIM", 0.25)
    assert link.set_param(1, "BAT1_N_CELLS", 4, int32)
    assert link.set_param(1, "SYS_X", 0x7F800001, int32)  # a signalling NaN's bits go out unchanged
    assert link.set_param(1, "SYS_U8", 200, M.MAV_PARAM_TYPE_UINT8)
    assert not link.set_param(99, "BAT1_N_CELLS", 4, int32) and link.counters["unroutable"] == 1
    msgs = [m for m in drain(socks[0], 0.2) if m.get_type() != "HEARTBEAT"]
    request, *sets = msgs
    assert request.get_type() == "PARAM_REQUEST_LIST"
    assert (request.target_system, request.target_component) == (1, 1)
    assert [(m.get_type(), m.target_system, m.target_component) for m in sets] == [("PARAM_SET", 1, 1)] * 4
    assert [(m.param_id, m.param_type) for m in sets] == [
        ("GND_SPEED_TRIM", real32), ("BAT1_N_CELLS", int32), ("SYS_X", int32), ("SYS_U8", M.MAV_PARAM_TYPE_UINT8)]
    assert sets[0].param_value == 0.25
    raw = [bytes(m._msgbuf[10:14]) for m in sets[1:]]  # param_value's bytes, as sent
    assert raw == [struct.pack("<i", 4), struct.pack("<i", 0x7F800001), bytes([200, 0, 0, 0])]
    for bad, error in [(("BAT1_N_CELLS", 1.5, int32), "whole number"), (("BAT1_N_CELLS", 2**31, int32), "INT32"),
                       (("GND_SPEED_TRIM", math.nan), "finite"), (("GND_SPEED_TRIM", 1e39), "REAL32"),
                       (("A_NAME_OF_17_CHAR", 1.0), "16 ASCII"), (("", 1.0), "16 ASCII")]:
        with pytest.raises(ValueError, match=error):
            link.set_param(1, *bad)


def test_send_to_an_unknown_system_is_counted_not_raised(peers):
    link, _ = peers
    assert not link.send(99, M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert link.counters["unroutable"] == 1
    assert link.send_all(M.MAVLink_statustext_message(6, b"hi", 0, 0)) == 2


def test_poll_reads_a_bounded_number_of_datagrams_and_never_blocks():
    link = GcsLink("udpin:127.0.0.1:0", max_datagrams=10)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a = Sender(1)
    for _ in range(25):
        s.sendto(a.attitude(), link.address)
    time.sleep(0.05)
    sizes = []
    for _ in range(4):
        sizes.append((len(link.poll(0.0)), link.more))
    assert sizes == [(10, True), (10, True), (5, False), (0, False)]
    t0 = time.perf_counter()
    link.poll(0.0)
    assert time.perf_counter() - t0 < 0.05
    link.close()
    s.close()


def test_udpout_sends_its_heartbeat_before_hearing_anyone():
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    link = GcsLink(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}")
    link.tick(0.0)
    (hb,) = drain(vehicle, 0.3)
    assert hb.get_type() == "HEARTBEAT" and hb.type == M.MAV_TYPE_GCS
    link.close()
    vehicle.close()


# --- signing ------------------------------------------------------------------------------


def test_with_a_key_only_correctly_signed_frames_are_accepted():
    link = make_link(signing_key=KEY)
    good, unsigned, wrong = Sender(1, KEY), Sender(2), Sender(3, OTHER_KEY)
    replayed = good.heartbeat()
    assert [s for s, _ in link.receive(replayed, A, 0.0)] == [1]
    assert link.receive(replayed, A, 0.1) == []  # a replay: same timestamp
    assert link.receive(replayed, B, 0.1) == []  # ... also from another address
    assert link.receive(unsigned.heartbeat(), B, 0.2) == []
    assert link.receive(wrong.heartbeat(), B, 0.3) == []
    assert [s for s, _ in link.receive(good.attitude(), A, 0.4)] == [1]
    assert sorted(link.stats) == [1]  # nothing unauthenticated makes a vehicle appear
    assert link.counters["unsigned"] == 1 and link.counters["bad_signature"] == 3
    assert link.trust.unverified == {1: 2, 2: 1, 3: 1}
    link.close()


def test_a_forged_frame_cannot_lock_out_the_real_sender():
    link = make_link(signing_key=KEY)
    good = Sender(1, KEY)
    forged = Sender(1, OTHER_KEY)
    forged.codec.signing.timestamp = good.codec.signing.timestamp + 10**9  # far in the future
    link.receive(forged.heartbeat(), B, 0.0)
    assert [s for s, _ in link.receive(good.heartbeat(), A, 0.1)] == [1]
    link.close()


def test_without_a_key_signed_frames_are_accepted_too():
    link = make_link()
    assert [s for s, _ in link.receive(Sender(1, KEY).heartbeat(), A, 0.0)] == [1]
    link.close()


def test_what_we_send_is_signed_with_the_key():
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    link = make_link(signing_key=KEY)
    vehicle.sendto(Sender(1, KEY).heartbeat(), link.address)
    deadline = time.monotonic() + 2
    while 1 not in link.stats and time.monotonic() < deadline:
        link.poll(0.0)
    link.tick(0.0)
    link.arm(1)
    vehicle.settimeout(0.5)
    frames = [vehicle.recvfrom(1000)[0] for _ in range(3)]
    for buf in frames:
        assert buf[2] & 0x01  # MAVLINK_IFLAG_SIGNED
        decode(buf, KEY)  # the signature checks out (raises if not)
        with pytest.raises(M.MAVError):
            decode(buf, OTHER_KEY)
    link.close()
    vehicle.close()


# --- the traffic log --------------------------------------------------------------------


def test_tlog_holds_every_frame_received_and_sent_and_mavlogdump_reads_it(tmp_path):
    path = tmp_path / "traffic.tlog"
    unix0 = 1_800_000_000.0
    link = GcsLink("udpin:127.0.0.1:0", tlog=path, clock=lambda: 100.0, unix_time=lambda: unix0)
    a = Sender(4)
    link.receive(a.heartbeat(), A, 100.5)
    link.receive(a.attitude(), A, 100.6)
    link.receive(b"garbage", A, 100.6)  # not logged
    link.tick(101.0)  # new → our heartbeat (twice: at once, and the periodic one)
    link.command(4, 400, 1)
    link.close()
    records = list(read_tlog(path))
    assert len(records) == 5
    assert [r[0] for r in records] == pytest.approx([unix0 + 0.5, unix0 + 0.6, unix0 + 1, unix0 + 1, unix0])
    types = [decode(r[1]).get_type() for r in records]
    assert types == ["HEARTBEAT", "ATTITUDE", "HEARTBEAT", "HEARTBEAT", "COMMAND_LONG"]
    out = subprocess.run([sys.executable, str(MAVLOGDUMP), "--show-source", str(path)], capture_output=True,
                         text=True, timeout=60, env={**os.environ, "MAVLINK20": "1"})
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 5
    assert "ATTITUDE" in lines[1] and "srcSystem=4" in lines[1]
    assert "COMMAND_LONG" in lines[4] and "srcSystem=255" in lines[4]


def test_tlog_writer_counts_failures_instead_of_raising(tmp_path):
    writer = TlogWriter(tmp_path / "x.tlog")
    writer.close()
    writer.write(b"\xfd", 0.0)
    assert writer.errors == 1 and writer.frames == 0


def test_read_tlog_stops_at_a_record_cut_short(tmp_path):
    path = tmp_path / "cut.tlog"
    a = Sender(1)
    with TlogWriter(path) as w:
        w.write(a.heartbeat(), 1.5)
        w.write(a.attitude(), 2.5)
    data = path.read_bytes()
    path.write_bytes(data[:-3])
    assert [(t, decode(f).get_type()) for t, f in read_tlog(path)] == [(1.5, "HEARTBEAT")]


# --- the run folder ----------------------------------------------------------------------------


def test_run_folders_are_unique_even_within_one_second(tmp_path):
    mission = ROOT / "mission" / "examples" / "ch3-first-order.toml"
    clock = lambda: 1_800_000_000.25  # noqa: E731 (2027-01-15T08:00:00Z)
    folders = [RunFolder.create(tmp_path / "runs", mission, clock=clock) for _ in range(3)]
    try:
        assert [f.name for f in folders] == ["20270115T080000Z", "20270115T080000Z-2", "20270115T080000Z-3"]
        for f in folders:
            assert f.mission_path.read_bytes() == mission.read_bytes()
            assert f.tlog_path.exists() and f.events_path.exists()
            meta = json.loads((f.path / "run.json").read_text())
            assert meta["created_utc"] == "2027-01-15T08:00:00.250Z"
            assert meta["mission_source"] == str(mission.resolve())
    finally:
        for f in folders:
            f.close()


def test_run_folder_json_is_atomic_and_strict(tmp_path):
    import numpy as np

    with RunFolder.create(tmp_path, mission_text="name = 'x'\n", info={"argv": ["up"]}) as run:
        assert run.mission_path.read_text() == "name = 'x'\n"
        data = {"k": np.int64(3), "x": np.array([1.5, np.nan]), "t": (1, 2), "p": run.path, "bad": math.inf}
        path = run.write_json("summary.json", data)
        assert path == run.summary_path
        assert json.loads(path.read_text()) == {"k": 3, "x": [1.5, None], "t": [1, 2], "p": str(run.path),
                                                "bad": None}
        run.write_json("conditions.json", [{"holds": True}])
        assert json.loads(run.conditions_path.read_text()) == [{"holds": True}]
        assert sorted(p.name for p in run.path.iterdir()) == [
            "conditions.json", "events.log", "mission.toml", "run.json", "run.mcap", "summary.json", "traffic.tlog"]
        with pytest.raises(ValueError):
            run.write_json("../escape.json", {})
        with pytest.raises(TypeError):
            run.write_json("summary.json", {"x": object()})
        assert json.loads(run.summary_path.read_text())["k"] == 3  # the failed write left the old file
        assert not [p for p in run.path.iterdir() if p.name.endswith(".tmp")]
        assert json.loads((run.path / "run.json").read_text())["argv"] == ["up"]


def test_run_folder_events_log(tmp_path):
    run = RunFolder.create(tmp_path, clock=lambda: 1_800_000_000.0)
    run.log_event("vehicle 3 lost\n(no HEARTBEAT for 3.1 s)")
    run.log_event("resumed", unix_time_s=1_800_000_001.5)
    run.close()
    run.log_event("after close: ignored")
    assert run.events_path.read_text().splitlines() == [
        "2027-01-15T08:00:00.000Z  vehicle 3 lost (no HEARTBEAT for 3.1 s)",
        "2027-01-15T08:00:01.500Z  resumed",
    ]
    assert not run.mission_path.exists()


# --- real vehicles ---------------------------------------------------------------------------

SPEEDUP = 5.0
#: At speedup 5 our 1 Hz heartbeat is 5 simulated seconds apart: keep the vehicles' GCS-loss
#: failsafe (and a quad's disarm-on-the-ground timer) out of the way.
PARAMS = {"quad": {"COM_DL_LOSS_T": 600, "COM_DISARM_PRFLT": 600}, "rover": {"COM_DL_LOSS_T": 600}}


def _spec(quads: int, rovers: int, **kwargs) -> FleetSpec:
    """A fleet plan on free loopback ports at SPEEDUP with PARAMS by kind."""
    kwargs.setdefault("gcs_port", FREE)
    spec = FleetSpec.from_counts(quads, rovers, speedup=SPEEDUP, api_ports=FREE, **kwargs)
    return FleetSpec(tuple(dataclasses.replace(v, params=PARAMS[v.kind]) for v in spec.vehicles))


def _fleet(quads: int, rovers: int, **kwargs) -> Fleet:
    return Fleet(_spec(quads, rovers, **kwargs), ready_timeout_s=60)


class Station:
    """A GcsLink with a FleetModel, pumped by hand: poll + update + tick."""

    def __init__(self, link: GcsLink) -> None:
        self.link = link
        self.model = FleetModel()
        self.events: list[LinkEvent] = []
        self.messages: list[tuple[int, object]] = []

    def pump(self, seconds: float, until=lambda: False) -> bool:
        """Run for up to ``seconds`` (wall); True as soon as ``until()`` holds."""
        deadline = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            for sysid, msg in self.link.poll(now):
                self.model.update(sysid, msg, now)
                self.messages.append((sysid, msg))
            self.events += self.link.tick(now)
            if until():
                return True
            if now > deadline:
                return False
            time.sleep(0.01)

    def ack(self, sysid: int, command: int):
        """The last COMMAND_ACK for ``command`` from ``sysid``, or None."""
        v = self.model.get(sysid)
        return None if v is None else v.acks.get(command)


@pytest.mark.timeout(120)
def test_a_quad_and_two_rovers_report_into_one_link(tmp_path):
    fleet = _fleet(1, 2)
    port = fleet.spec.vehicles[0].gcs_port
    run = RunFolder.create(tmp_path / "runs", ROOT / "mission" / "examples" / "ch5-lqr.toml")
    link = GcsLink(f"udpin:127.0.0.1:{port}", tlog=run.tlog)
    station = Station(link)
    try:
        fleet.start()
        ids = [v.sysid for v in fleet.vehicles]
        assert station.pump(20, lambda: all(
            (s := station.model.get(i)) is not None and s.kind and s.time_boot_s and not math.isnan(s.heading_rad)
            for i in ids))
        assert [e.kind for e in station.events] == ["new"] * 3
        model = station.model
        for spec in fleet.spec.vehicles:
            v = model.vehicles[spec.sysid]
            assert v.kind == spec.kind
            assert v.mode is not None and not v.armed
            assert v.pos_enu_m[:2] == pytest.approx([spec.x_m, spec.y_m], abs=0.05)
            assert v.heading_rad == pytest.approx(spec.heading_rad, abs=0.05)
            assert v.battery_v > 5 and 0 < v.battery_pct <= 100
            assert link.stats[spec.sysid].address[0] == "127.0.0.1"
        rover = fleet.vehicles[1].sysid
        assert station.pump(10, lambda: model.vehicles[rover].landed_state is not None)
        # a command arms one rover; the others stay as they were
        link.arm(rover)
        assert station.pump(10, lambda: model.vehicles[rover].armed)
        assert station.ack(rover, M.MAV_CMD_COMPONENT_ARM_DISARM).accepted
        link.set_mode(rover, Mode.POSITION)
        assert station.pump(10, lambda: model.vehicles[rover].mode is Mode.POSITION)
        assert not any(model.vehicles[i].armed for i in ids if i != rover)
        # the link's numbers: every vehicle at its telemetry rate, nothing lost on loopback
        station.pump(6)
        for i in ids:
            st_ = link.stats[i]
            assert st_.rate_hz > 30 * SPEEDUP * 0.5, st_
            assert st_.loss_pct < 1.0 and st_.last_heartbeat_age_s < 1.0 and not st_.lost
        assert sum(link.counters[k] for k in ("garbage", "bad_crc", "bad_frame", "unsigned", "bad_signature")) == 0
        assert model.errors == 0
        assert len(model.vehicles[ids[0]].history) > 10
    finally:
        fleet.stop()
        link.close()
        run.close()
    frames = list(read_tlog(run.tlog_path))
    assert len(frames) == link.counters["rx_frames"] + link.counters["tx_frames"]
    out = subprocess.run([sys.executable, str(MAVLOGDUMP), "--types", "HEARTBEAT,COMMAND_LONG", "--show-source",
                          str(run.tlog_path)], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "MAVLINK20": "1"})
    assert out.returncode == 0, out.stderr
    beats = {line.split("srcSystem=")[1].split()[0] for line in out.stdout.splitlines() if "HEARTBEAT" in line}
    assert beats == {str(i) for i in ids} | {"255"}
    assert "command : 400" in out.stdout


@pytest.mark.timeout(120)
def test_a_killed_vehicle_is_lost_within_3_s_and_recovered_when_restarted():
    fleet = _fleet(0, 2)
    port = fleet.spec.vehicles[0].gcs_port
    link = GcsLink(f"udpin:127.0.0.1:{port}", lost_after_s=3.0)
    station = Station(link)
    again = None
    try:
        fleet.start()
        victim, other = fleet.vehicles
        assert station.pump(20, lambda: len([e for e in station.events if e.kind == "new"]) == 2)
        assert station.pump(5, lambda: all(link.stats[v.sysid].heartbeats >= 2 for v in fleet.vehicles))
        assert station.pump(5, lambda: station.model.vehicles[victim.sysid].time_boot_s > 3.0)
        old_address = link.stats[victim.sysid].address
        victim.process.kill()  # kill -9
        t_kill = time.monotonic()
        assert station.pump(6, lambda: any(e.kind == "lost" for e in station.events))
        lost = next(e for e in station.events if e.kind == "lost")
        assert lost.sysid == victim.sysid
        # 3 s after its last heartbeat, which came before the kill (+ a poll's lateness on a busy machine)
        assert lost.time - t_kill < 3.0 + 0.3
        assert not link.stats[other.sysid].lost
        again = Fleet(FleetSpec((victim.spec,)), ready_timeout_s=60).start()
        assert station.pump(20, lambda: any(e.kind == "recovered" for e in station.events))
        recovered = next(e for e in station.events if e.kind == "recovered")
        assert recovered.sysid == victim.sysid
        st_ = link.stats[victim.sysid]
        assert not st_.lost and st_.address != old_address and st_.address_changes == 1
        # its clock started again (the first message with a time may follow the HEARTBEAT)
        assert station.pump(5, lambda: station.model.vehicles[victim.sysid].reboots == 1)
        assert [e.kind for e in station.events].count("lost") == 1
        assert not link.stats[other.sysid].lost and link.stats[other.sysid].loss_pct < 1.0
    finally:
        if again is not None:
            again.stop()
        fleet.stop()
        link.close()


@pytest.mark.timeout(120)
def test_a_signed_fleet_talks_to_a_link_with_the_key_and_an_unsigned_vehicle_is_kept_out(tmp_path):
    key_file = tmp_path / "fleet.key"
    write_key(key_file, KEY)
    signed = _spec(0, 1, signing_key=key_file)
    port = signed.vehicles[0].gcs_port
    unsigned = _spec(0, 2, gcs_port=port)
    intruder = unsigned.vehicles[1]  # system id 2, no key
    fleet = Fleet(FleetSpec((signed.vehicles[0], intruder)), ready_timeout_s=60)
    link = GcsLink(f"udpin:127.0.0.1:{port}", signing_key=KEY)
    station = Station(link)
    try:
        fleet.start()
        assert station.pump(20, lambda: 1 in link.stats and link.trust.unverified.get(2, 0) > 20)
        link.arm(1)  # signed by us: the vehicle acts on it
        assert station.pump(10, lambda: station.model.vehicles[1].armed)
        assert sorted(link.stats) == [1] and 2 not in station.model.vehicles
        assert link.counters["unsigned"] > 20 and link.counters["bad_signature"] == 0
        assert all(m.get_signed() for _, m in station.messages)
    finally:
        fleet.stop()
        link.close()



@pytest.mark.timeout(120)
def test_a_real_vehicles_parameters_are_listed_and_set():
    fleet = _fleet(0, 1)
    rover = fleet.spec.vehicles[0]
    link = GcsLink(f"udpin:127.0.0.1:{rover.gcs_port}")
    station = Station(link)
    try:
        fleet.start()
        assert station.pump(20, lambda: rover.sysid in station.model.vehicles)
        v = station.model.vehicles[rover.sysid]
        assert v.params_total is None
        assert link.request_params(rover.sysid)
        assert station.pump(10, lambda: v.params_total is not None and len(v.params) == v.params_total)
        defaults = {d.name: d for d in build_params("rover")}
        assert set(v.params) == set(defaults) and v.params_total == len(defaults)
        assert v.param_types == {name: d.kind for name, d in defaults.items()}
        cells = defaults["BAT1_N_CELLS"].default
        assert v.params["BAT1_N_CELLS"] == cells and v.params["COM_DL_LOSS_T"] == PARAMS["rover"]["COM_DL_LOSS_T"]
        assert v.params["GND_SPEED_TRIM"] == pytest.approx(defaults["GND_SPEED_TRIM"].default, rel=1e-6)
        # an INT32 (bytewise) and a REAL32: the PARAM_VALUE echo says they changed
        assert link.set_param(rover.sysid, "BAT1_N_CELLS", cells + 1, M.MAV_PARAM_TYPE_INT32)
        assert link.set_param(rover.sysid, "GND_SPEED_TRIM", 0.25)
        assert station.pump(10, lambda: v.params["BAT1_N_CELLS"] == cells + 1
                            and v.params["GND_SPEED_TRIM"] == pytest.approx(0.25, rel=1e-6))
        assert v.param_types["BAT1_N_CELLS"] == M.MAV_PARAM_TYPE_INT32 and len(v.params) == v.params_total
        # a value the vehicle refuses: the old one echoed, and the reason as a STATUSTEXT
        assert link.set_param(rover.sysid, "BAT1_N_CELLS", 99, M.MAV_PARAM_TYPE_INT32)
        assert station.pump(10, lambda: any("BAT1_N_CELLS" in t.text for t in v.statustexts))
        assert v.params["BAT1_N_CELLS"] == cells + 1
        assert station.model.errors == 0
    finally:
        fleet.stop()
        link.close()


# --- a fleet of our own: the roster -----------------------------------------------------------


def test_a_pinned_link_admits_each_vehicle_from_its_address_alone_and_never_answers_a_stranger():
    """The launcher knows where each vehicle sends from: a forger speaking first for system 2,
    a stray vehicle 1 elsewhere, and vehicle 1 claiming system 2 are refused, counted by
    source, named once each, and sent nothing."""
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger.bind(("127.0.0.1", 0))
    link = make_link(roster={})
    forger = Sender(2)
    stranger.sendto(forger.heartbeat(), link.address)  # before the fleet is up: held by the kernel
    stranger.sendto(forger.heartbeat(), link.address)
    link.trust.pin({1: A, 2: B})
    time.sleep(0.05)
    assert link.poll(0.0) == [] and link.stats == {}
    one, two = Sender(1), Sender(2)
    assert [i for i, _ in link.receive(one.heartbeat(), A, 0.1)] == [1]
    assert [i for i, _ in link.receive(two.heartbeat(), B, 0.1)] == [2]
    assert link.receive(Sender(2).heartbeat(), A, 0.2) == []  # vehicle 1's address claiming system 2
    events = link.tick(0.3)
    where = f"127.0.0.1:{stranger.getsockname()[1]}"
    refused = [e.detail for e in events if e.kind == "refused"]
    assert refused == [f"refusing datagrams from {where} claiming system 2: not a vehicle of this fleet",
                       "refusing datagrams from 127.0.0.1:40001 claiming system 2: claims system 2 from vehicle 1's "
                       "address"]
    assert link.trust.refusals() == {"datagrams": 3, "by_source": {
        where: {"datagrams": 2, "claimed": [2], "reason": "not a vehicle of this fleet"},
        "127.0.0.1:40001": {"datagrams": 1, "claimed": [2], "reason": "claims system 2 from vehicle 1's address"}}}
    assert link.trust.refused[where].line(where) == (f"ignored 2 datagrams from {where} claiming system 2: "
                                               "not a vehicle of this fleet")
    link.send_all(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    stranger.settimeout(0.2)
    with pytest.raises(socket.timeout):
        stranger.recv(1024)  # nothing, ever
    assert link.stats[2].address == B  # no move for a pinned vehicle
    link.close()
    stranger.close()


def test_a_vehicle_whose_address_is_unknown_is_pinned_where_it_is_first_heard():
    link = make_link(roster={3: None})
    assert link.trust.screen(Sender(3).heartbeat(), A, 0.0) and not link.trust.screen(Sender(3).heartbeat(), B, 0.0)
    link.close()


def test_attached_the_station_warns_when_one_system_id_speaks_from_two_addresses():
    """``concord gcs`` cannot know which is the vehicle: it keeps the first, refuses the
    second, and says so once, naming both addresses."""
    link = make_link()
    link.receive(Sender(1).heartbeat(), A, 0.0)
    for t in (0.1, 0.2, 0.3):
        assert link.receive(Sender(1).heartbeat(), B, t) == []
    (conflict,) = [e for e in link.tick(0.4) if e.kind == "conflict"]
    assert conflict.sysid == 1 and "127.0.0.1:40001" in conflict.detail and "127.0.0.1:40002" in conflict.detail
    assert link.trust.refusals()["by_source"]["127.0.0.1:40002"]["datagrams"] == 3
    assert [e.kind for e in link.tick(0.5)] == []
    link.close()
