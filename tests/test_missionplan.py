"""Mission items, their validation and the mission-protocol state machine, driven with real
pymavlink messages of the Concord dialect that travel through bytes."""

from __future__ import annotations

import math
from dataclasses import astuple, replace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.dialect import concord as mavlink
from sitl.mission_transfer import MissionTransfer
from sitl.missionplan import (
    ALL,
    FENCE,
    MAX_ITEMS,
    MISSION,
    RALLY,
    TYPES,
    MissionItem,
    Rejection,
    check_items,
    command_name,
)

LAT, LON = 473977420, 85455940  # PX4 SITL's home, × 1e7
M = mavlink


def same(a: MissionItem, b: MissionItem) -> bool:
    """Field-by-field equality with NaN equal to NaN."""
    return all(x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))
               for x, y in zip(astuple(a), astuple(b)))


def wp(seq: int, dx: int = 0, alt: float = 2.0, **kw) -> MissionItem:
    """A NAV_WAYPOINT as MAVSDK sends it: relative altitude, hold 0.5 s, acceptance 1 m, yaw NaN."""
    fields = dict(seq=seq, frame=6, command=16, current=int(seq == 0), param1=0.5, param2=1.0,
                  param4=math.nan, x=LAT + dx, y=LON + 1000 * seq, z=alt)
    return MissionItem(**{**fields, **kw})


def do(seq: int, command: int, p1: float = 0.0, p2: float = 0.0, **kw) -> MissionItem:
    """A DO_/timing item in frame MISSION."""
    return MissionItem(seq, 2, command, 0, 1, p1, p2, kw.pop("p3", 0.0), kw.pop("p4", 0.0), 0, 0, math.nan, **kw)


def mavsdk_mission() -> list[MissionItem]:
    """What MAVSDK's convert_to_int_items makes of four items with a speed and a loiter time."""
    return [wp(0), do(1, 178, 1.0, 2.0, p3=-1.0), wp(2), do(3, 93, 3.0, -1.0, p3=-1.0, p4=-1.0), wp(4),
            MissionItem(5, 2, 20)]


class Client:
    """A GCS: its own MAVLink object; everything it sends or receives goes through bytes."""

    def __init__(self, system: int = 245, component: int = 190) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.inbox = mavlink.MAVLink(None)

    def wire(self, msg):
        return mavlink.MAVLink(None).parse_char(msg.pack(self.mav))

    def receive(self, msg, vehicle_mav):
        return self.inbox.parse_char(msg.pack(vehicle_mav))


class Vehicle:
    """A MissionTransfer with an autopilot-like store that validates with check_items."""

    def __init__(self, kind: str = "quad", **kw) -> None:
        self.kind = kind
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.missions: dict[int, list[MissionItem]] = {t: [] for t in TYPES}
        self.commits: list[tuple[int, list[MissionItem]]] = []
        self.transfer = MissionTransfer(self.mav, self.commit, lambda t: self.missions[t], **kw)

    def commit(self, mission_type, items):
        self.commits.append((mission_type, items))
        reason = check_items(items, self.kind, mission_type)
        if reason is None:
            self.missions[mission_type] = items
        return reason

    def send(self, client: Client, msg, t_s: float = 0.0) -> list:
        return [client.receive(m, self.mav) for m in self.transfer.handle(t_s, client.wire(msg))]

    def poll(self, client: Client, t_s: float) -> list:
        return [client.receive(m, self.mav) for m in self.transfer.poll(t_s)]

    def upload(self, client: Client, items, mission_type: int = MISSION, legacy: bool = False, t_s: float = 0.0):
        """Answer every request in turn; returns the final reply (a MISSION_ACK, one hopes)."""
        replies = self.send(client, client.mav.mission_count_encode(1, 1, len(items), mission_type), t_s)
        while replies[0].get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            assert len(replies) == 1 and replies[0].mission_type == mission_type
            item = items[replies[0].seq]
            msg = item.to_legacy_msg(client.mav, 1, 1) if legacy else item.to_msg(client.mav, 1, 1)
            replies = self.send(client, msg, t_s)
        assert len(replies) == 1
        return replies[0]

    def download(self, client: Client, mission_type: int = MISSION, legacy: bool = False) -> list[MissionItem]:
        (count,) = self.send(client, client.mav.mission_request_list_encode(1, 1, mission_type))
        assert count.get_type() == "MISSION_COUNT"
        items = []
        for seq in range(count.count):
            ask = client.mav.mission_request_encode if legacy else client.mav.mission_request_int_encode
            (item,) = self.send(client, ask(1, 1, seq, mission_type))
            assert item.get_type() == ("MISSION_ITEM" if legacy else "MISSION_ITEM_INT")
            items.append(MissionItem.from_msg(item))
        assert self.send(client, client.mav.mission_ack_encode(1, 1, M.MAV_MISSION_ACCEPTED, mission_type)) == []
        return items


# --- items ----------------------------------------------------------------------------------


def test_an_item_survives_the_wire():
    client, item = Client(), wp(3, param4=90.0)
    msg = client.wire(item.to_msg(client.mav, 1, 1))
    assert msg.get_type() == "MISSION_ITEM_INT" and MissionItem.from_msg(msg) == item
    assert item.lat_deg == pytest.approx(47.397742) and item.lon_deg == pytest.approx(8.545894)
    assert item.relative_alt and not item.here


def test_a_legacy_item_carries_degrees():
    client, item = Client(), wp(1)
    legacy = client.wire(item.to_legacy_msg(client.mav, 1, 1))
    assert legacy.get_type() == "MISSION_ITEM" and legacy.x == pytest.approx(47.397742, abs=1e-5)
    back = MissionItem.from_msg(legacy)
    assert isinstance(back.x, int) and abs(back.x - item.x) < 50  # float32 degrees: ~0.5 m
    nan = MissionItem.from_msg(client.wire(client.mav.mission_item_encode(
        1, 1, 0, 0, 22, 1, 1, 0, 0, 0, math.nan, math.nan, math.nan, 5.0)))
    assert math.isnan(nan.x) and nan.here and check_items([nan], "quad") is None
    assert client.wire(nan.to_msg(client.mav, 1, 1)).x == 0  # "here" stays "here"


def test_command_names():
    assert command_name(16) == "NAV_WAYPOINT" and command_name(60000) == "command 60000"


# --- validation -----------------------------------------------------------------------------


def test_a_mavsdk_mission_is_accepted_by_both_kinds():
    assert check_items(mavsdk_mission(), "quad") is None
    assert check_items(mavsdk_mission(), "rover") is None
    takeoff_land = [MissionItem(0, 3, 22, 1, 1, 0, 0, 0, math.nan, 0, 0, 1.5), wp(1),
                    MissionItem(2, 3, 21, 0, 1, 0, 0, 0, math.nan, 0, 0, 0.0)]
    assert check_items(takeoff_land, "quad") is None
    jumps = [wp(0), wp(1), do(2, 177, 0, 3), do(3, 177, 1, -1), MissionItem(4, 0, 17, x=LAT, y=LON, z=500.0)]
    assert check_items(jumps, "quad") is None  # loops through waypoints; -1 repeats for ever
    nan = math.nan  # unused slots at NaN or 0 are taken; an RTL's x, y, z in a global frame are its frame's
    unused = [MissionItem(0, 5, 20, param1=nan, param2=nan, param3=nan, param4=nan, x=LAT, y=LON, z=50.0),
              MissionItem(1, 2, 93, param1=10.0, param2=nan, param3=nan, param4=nan, x=0, y=0, z=0.0)]
    assert check_items(unused, "quad") is None


BAD = [
    ("seq gap", [wp(0), wp(2)], "quad", MISSION, M.MAV_MISSION_INVALID_SEQUENCE, "item 1 has seq 2"),
    ("camera", [wp(0), do(1, 2000)], "quad", MISSION, M.MAV_MISSION_UNSUPPORTED, "IMAGE_START_CAPTURE"),
    ("local frame", [wp(0, frame=1)], "quad", MISSION, M.MAV_MISSION_UNSUPPORTED_FRAME, "MAV_FRAME_LOCAL_NED"),
    ("waypoint in frame 2", [wp(0, frame=2)], "quad", MISSION, M.MAV_MISSION_UNSUPPORTED_FRAME, "not supported"),
    ("latitude", [wp(0, x=91 * 10**7)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM5_X, "latitude 91"),
    ("NaN latitude", [wp(0, x=math.nan)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM5_X, "latitude nan"),
    ("longitude", [wp(0, y=-181 * 10**7)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM6_Y, "longitude -181"),
    ("NaN altitude", [wp(0, z=math.nan)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM7, "altitude must be given"),
    ("underground", [wp(0, z=-1.0)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM7, "not above home"),
    ("jump nowhere", [wp(0), do(1, 177, 5, 1)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM1, "target 5"),
    ("jump to itself", [wp(0), do(1, 177, 1, 2)], "quad", MISSION, M.MAV_MISSION_INVALID, "DO_JUMP loop"),
    ("DO-only loop", [wp(0), do(1, 178, 1, 2), do(2, 177, 1, -1), wp(3)], "quad", MISSION,
     M.MAV_MISSION_INVALID, "DO_JUMP loop"),
    ("forward-back loop", [do(0, 177, 2, -1), wp(1), do(2, 177, 0, -1)], "quad", MISSION,
     M.MAV_MISSION_INVALID, "DO_JUMP loop"),
    ("repeat", [wp(0), do(1, 177, 0, 1.5)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM2, "repeat count"),
    ("rover climb", [wp(0), do(1, 178, 2, 1)], "rover", MISSION, M.MAV_MISSION_INVALID_PARAM1, "speed type"),
    ("loiter", [MissionItem(0, 6, 19, param1=-5, x=LAT, y=LON, z=2)], "quad", MISSION,
     M.MAV_MISSION_INVALID_PARAM1, "loiter time -5"),
    ("hold", [wp(0, param1=-1.0)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM1, "hold time"),
    ("speed", [wp(0), do(1, 178, 1, -3)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM2, "speed -3"),
    ("NaN speed", [wp(0), do(1, 178, 1, math.nan)], "quad", MISSION,
     M.MAV_MISSION_INVALID_PARAM2, "speed must be given"),
    ("time of day", [wp(0), do(1, 93, -1, 12)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM1, "time of day"),
    ("yaw", [wp(0, param4=math.inf)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM4, "yaw"),
    ("takeoff at 0 m", [MissionItem(0, 3, 22, z=0.0)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM7, "above home"),
    ("all", [wp(0)], "quad", ALL, M.MAV_MISSION_UNSUPPORTED, "mission type 255"),
    ("type mismatch", [wp(0, mission_type=RALLY)], "quad", MISSION, M.MAV_MISSION_INVALID, "mission type 2"),
    ("too many", [wp(i) for i in range(MAX_ITEMS + 1)], "quad", MISSION, M.MAV_MISSION_NO_SPACE, "at most"),
    ("fence in mission", [MissionItem(0, 0, 5003, param1=5, x=LAT, y=LON)], "quad", MISSION,
     M.MAV_MISSION_UNSUPPORTED, "NAV_FENCE_CIRCLE_INCLUSION"),
    # PX4's masks of supported parameters (its test_mavlink_param_validation.py): a value
    # in a slot the command does not take is refused by the slot
    ("pass radius", [wp(0, param3=1.0)], "quad", MISSION, M.MAV_MISSION_INVALID_PARAM3, "pass radius"),
    ("RTL param1", [MissionItem(0, 5, 20, param1=1.0, param2=math.nan, param3=math.nan, param4=math.nan,
                                x=LAT, y=LON, z=50.0)], "quad", MISSION,
     M.MAV_MISSION_INVALID_PARAM1, "must be 0 or NaN"),
    ("delay param5", [MissionItem(0, 2, 93, param1=10.0, x=42, y=0, z=0.0)], "quad", MISSION,
     M.MAV_MISSION_INVALID_PARAM5_X, "param5 42"),
    ("takeoff param2", [MissionItem(0, 5, 22, param2=5.0, x=LAT, y=LON, z=500.0)], "quad", MISSION,
     M.MAV_MISSION_INVALID_PARAM2, "param2 5"),
]


@pytest.mark.parametrize("items, kind, mission_type, result, phrase", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_what_cannot_be_executed_is_refused_with_the_reason(items, kind, mission_type, result, phrase):
    reason = check_items(items, kind, mission_type)
    assert isinstance(reason, Rejection) and isinstance(reason, str)
    assert reason.result == result and phrase in reason, reason
    assert "\n" not in reason


def fence_item(seq, command, p1, dx=0, frame=0):
    return MissionItem(seq, frame, command, 0, 1, p1, 0, 0, 0, LAT + dx, LON + 100 * seq, 0.0, FENCE)


def test_fences_and_rally_points_are_checked():
    square = [fence_item(i, 5001, 4, dx=100 * (i % 2)) for i in range(4)]
    circles = [fence_item(4, 5004, 3.0), fence_item(5, 5003, 50.0), fence_item(6, 5000, 0)]
    assert check_items(square + circles, "quad", FENCE) is None
    assert check_items([replace(f, seq=i) for i, f in enumerate(square * 2)], "quad", FENCE) is None  # two squares
    short = check_items(square[:3], "quad", FENCE)
    assert short.result == M.MAV_MISSION_INVALID and "polygon of 4 vertices" in short
    mixed = check_items(square[:2] + [fence_item(2, 5002, 4), fence_item(3, 5002, 4)], "quad", FENCE)
    assert mixed is not None and "consecutive" in mixed
    assert check_items([fence_item(0, 5001, 2)] * 1, "quad", FENCE).result == M.MAV_MISSION_INVALID_PARAM1
    assert check_items([fence_item(0, 5003, -1.0)], "quad", FENCE).result == M.MAV_MISSION_INVALID_PARAM1
    # radius 0: MAVSDK's geofence example sends one when it wants no circle; PX4 takes it
    assert check_items([fence_item(0, 5003, 0.0), fence_item(1, 5004, 0.0)], "quad", FENCE) is None


def test_a_mission_with_return_to_launch_appended_as_mavsdk_sends_it_is_taken():
    """MAVSDK's set_return_to_launch_after_mission(True) appends a NAV_RETURN_TO_LAUNCH
    whose unused parameters are NaN (it was refused as "a polygon of 1 vertices")."""
    rtl = MissionItem(2, 2, 20, 0, 1, math.nan, math.nan, math.nan, math.nan, 0, 0, math.nan)
    assert check_items([wp(0), wp(1), rtl], "quad") is None
    assert check_items([wp(0), wp(1), rtl], "rover") is None
    assert check_items([fence_item(0, 5003, 5.0, frame=2)], "quad", FENCE).result == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert check_items([replace(wp(0), mission_type=FENCE)], "quad", FENCE).result == M.MAV_MISSION_UNSUPPORTED
    rally = [MissionItem(0, 3, 5100, x=LAT, y=LON, z=5.0, mission_type=RALLY)]
    assert check_items(rally, "quad", RALLY) is None and check_items(rally, "rover", RALLY) is None


def test_a_rover_ignores_altitudes_and_lands_by_stopping():
    assert check_items([wp(0, z=math.nan), wp(1, z=-3.0), MissionItem(2, 3, 21)], "rover") is None


def test_an_unknown_kind_is_a_programming_error():
    with pytest.raises(ValueError):
        check_items([], "boat")


item_strategy = st.builds(
    MissionItem,
    seq=st.integers(0, 6), frame=st.sampled_from([0, 1, 2, 3, 5, 6, 10, 255]),
    command=st.sampled_from([16, 17, 19, 20, 21, 22, 93, 177, 178, 2000, 5001, 5003, 5100, 0]),
    current=st.integers(0, 1), autocontinue=st.integers(0, 1),
    param1=st.floats(allow_nan=True, allow_infinity=True, width=32),
    param2=st.floats(-3, 10, width=32) | st.just(math.nan),
    param3=st.floats(width=32), param4=st.floats(width=32),
    x=st.integers(-(2**31), 2**31 - 1) | st.just(math.nan), y=st.integers(-(2**31), 2**31 - 1),
    z=st.floats(width=32), mission_type=st.sampled_from([0, 1, 2, 7]),
)


@given(st.lists(item_strategy, max_size=8), st.sampled_from(["quad", "rover"]), st.sampled_from([0, 1, 2, 255, 9]))
@settings(max_examples=400, deadline=None)
def test_validation_never_raises(items, kind, mission_type):
    reason = check_items(items, kind, mission_type)
    assert reason is None or (isinstance(reason, Rejection) and reason.result in M.enums["MAV_MISSION_RESULT"]
                              and reason.result != M.MAV_MISSION_ACCEPTED)


# --- the transfer ---------------------------------------------------------------------------


def test_a_full_upload_asks_for_each_item_in_turn():
    vehicle, client, items = Vehicle(), Client(), mavsdk_mission()
    replies = vehicle.send(client, client.mav.mission_count_encode(1, 1, len(items), MISSION))
    for seq, item in enumerate(items):
        (request,) = replies
        assert request.get_type() == "MISSION_REQUEST_INT" and request.seq == seq
        assert (request.target_system, request.target_component) == (245, 190)
        assert request.get_srcSystem() == 1
        replies = vehicle.send(client, item.to_msg(client.mav, 1, 1))
    (ack,) = replies
    assert ack.get_type() == "MISSION_ACK" and ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == MISSION
    assert len(vehicle.commits) == 1 and all(same(a, b) for a, b in zip(vehicle.missions[MISSION], items))
    assert not vehicle.transfer.drain_notices()


def test_duplicate_and_stray_items_are_ignored():
    vehicle, client, items = Vehicle(), Client(), [wp(0), wp(1), wp(2)]
    vehicle.send(client, client.mav.mission_count_encode(1, 1, 3, MISSION))
    (request,) = vehicle.send(client, items[0].to_msg(client.mav, 1, 1))
    assert request.seq == 1
    assert vehicle.send(client, items[0].to_msg(client.mav, 1, 1)) == []  # a duplicate: no second request
    assert vehicle.send(client, items[2].to_msg(client.mav, 1, 1)) == []  # ahead of its turn
    assert vehicle.send(Client(246, 190), items[1].to_msg(Client(246, 190).mav, 1, 1)) == []  # not the uploader
    assert vehicle.transfer.ignored == 3
    (request,) = vehicle.send(client, items[1].to_msg(client.mav, 1, 1))
    assert request.seq == 2
    (ack,) = vehicle.send(client, items[2].to_msg(client.mav, 1, 1))
    assert ack.type == M.MAV_MISSION_ACCEPTED


def test_a_repeated_count_restarts_the_upload():
    vehicle, client = Vehicle(), Client()
    vehicle.send(client, client.mav.mission_count_encode(1, 1, 5, MISSION))
    vehicle.send(client, wp(0).to_msg(client.mav, 1, 1))
    vehicle.send(client, wp(1).to_msg(client.mav, 1, 1))
    items = [wp(0, alt=3.0), wp(1, alt=3.0)]
    assert vehicle.upload(client, items).type == M.MAV_MISSION_ACCEPTED
    assert all(map(same, vehicle.missions[MISSION], items)) and len(vehicle.commits) == 1


def test_a_second_client_is_denied_while_one_uploads():
    vehicle, first, second = Vehicle(), Client(245, 190), Client(255, 0)
    vehicle.send(first, first.mav.mission_count_encode(1, 1, 2, MISSION))
    (denied,) = vehicle.send(second, second.mav.mission_count_encode(1, 1, 1, FENCE))
    assert denied.type == M.MAV_MISSION_DENIED and (denied.target_system, denied.target_component) == (255, 0)
    assert vehicle.transfer.drain_notices()
    (request,) = vehicle.send(first, wp(0).to_msg(first.mav, 1, 1))
    assert request.seq == 1
    vehicle.send(first, wp(1).to_msg(first.mav, 1, 1))
    assert vehicle.upload(second, [wp(0, alt=9.0)]).type == M.MAV_MISSION_ACCEPTED


def test_a_silent_client_is_asked_again_then_given_up_on():
    vehicle, client = Vehicle(timeout_s=0.25, retries=4), Client()
    vehicle.upload(client, [wp(0)])
    old = list(vehicle.missions[MISSION])
    (request,) = vehicle.send(client, client.mav.mission_count_encode(1, 1, 2, MISSION), t_s=10.0)
    vehicle.send(client, wp(0).to_msg(client.mav, 1, 1), t_s=10.1)
    assert vehicle.poll(client, 10.3) == []  # 0.2 s since the request for seq 1
    forms = []
    for k in range(4):
        (again,) = vehicle.poll(client, 10.35 + 0.25 * k)
        assert again.seq == 1
        forms.append(again.get_type())
    assert forms == ["MISSION_REQUEST", "MISSION_REQUEST_INT"] * 2  # alternately the legacy form
    (ack,) = vehicle.poll(client, 10.35 + 0.25 * 4)
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert vehicle.poll(client, 20.0) == [] and vehicle.transfer.upload is None
    assert vehicle.missions[MISSION] == old and len(vehicle.commits) == 1
    assert any("timed out" in text for _, text in vehicle.transfer.drain_notices())


def test_a_refused_upload_leaves_the_old_mission():
    vehicle, client = Vehicle("rover"), Client()
    assert vehicle.upload(client, [wp(0), wp(1)]).type == M.MAV_MISSION_ACCEPTED
    old = vehicle.missions[MISSION]
    ack = vehicle.upload(client, [wp(0), MissionItem(1, 2, 203)])  # DO_DIGICAM_CONTROL: no camera
    assert ack.type == M.MAV_MISSION_UNSUPPORTED
    assert vehicle.missions[MISSION] is old
    ((severity, text),) = vehicle.transfer.drain_notices()
    assert severity == M.MAV_SEVERITY_WARNING and "command not supported" in text
    assert vehicle.upload(client, [wp(0, frame=1)]).type == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert vehicle.missions[MISSION] is old


def test_a_plain_string_refusal_is_invalid():
    vehicle, client = Vehicle(), Client()
    vehicle.transfer.commit = lambda mission_type, items: "busy flying"
    assert vehicle.upload(client, [wp(0)]).type == M.MAV_MISSION_INVALID
    assert vehicle.transfer.drain_notices()[0][1].endswith("busy flying")


def test_count_zero_clears_and_bad_counts_are_answered():
    vehicle, client = Vehicle(), Client()
    vehicle.upload(client, [wp(0)])
    (ack,) = vehicle.send(client, client.mav.mission_count_encode(1, 1, 0, MISSION))
    assert ack.type == M.MAV_MISSION_ACCEPTED and vehicle.missions[MISSION] == []
    (ack,) = vehicle.send(client, client.mav.mission_count_encode(1, 1, MAX_ITEMS + 1, MISSION))
    assert ack.type == M.MAV_MISSION_NO_SPACE
    for bad_type in (ALL, 3, 77):
        (ack,) = vehicle.send(client, client.mav.mission_count_encode(1, 1, 2, bad_type))
        assert ack.type == M.MAV_MISSION_UNSUPPORTED
    assert vehicle.transfer.upload is None


def test_a_cancelled_upload_commits_nothing():
    vehicle, client = Vehicle(), Client()
    vehicle.send(client, client.mav.mission_count_encode(1, 1, 2, MISSION))
    vehicle.send(client, wp(0).to_msg(client.mav, 1, 1))
    cancel = client.mav.mission_ack_encode(1, 1, M.MAV_MISSION_OPERATION_CANCELLED, MISSION)
    assert vehicle.send(client, cancel) == [] and vehicle.transfer.upload is None and not vehicle.commits


def test_a_lost_final_ack_is_repeated_without_a_second_commit():
    vehicle, client = Vehicle(), Client()
    vehicle.upload(client, [wp(0), wp(1)])
    (ack,) = vehicle.send(client, wp(1).to_msg(client.mav, 1, 1))
    assert ack.type == M.MAV_MISSION_ACCEPTED and len(vehicle.commits) == 1


def test_download_round_trip():
    vehicle, client, items = Vehicle(), Client(), mavsdk_mission()
    vehicle.upload(client, items)
    back = vehicle.download(client)
    assert len(back) == len(items) and all(same(a, b) for a, b in zip(back, items))
    assert vehicle.transfer.downloads == {}  # the client's ACK ended it
    assert vehicle.download(client, FENCE) == []


def test_a_download_serves_the_list_it_announced():
    vehicle, client, other = Vehicle(), Client(), Client(246, 1)
    vehicle.upload(client, [wp(0), wp(1), wp(2)])
    (count,) = vehicle.send(client, client.mav.mission_request_list_encode(1, 1, MISSION))
    vehicle.upload(other, [wp(0, alt=7.0)])  # replaced meanwhile by another client
    (item,) = vehicle.send(client, client.mav.mission_request_int_encode(1, 1, 2, MISSION))
    assert count.count == 3 and item.seq == 2 and item.z == 2.0
    assert [i.z for i in vehicle.download(other)] == [7.0]


def test_download_errors_are_answered():
    vehicle, client = Vehicle(), Client()
    vehicle.upload(client, [wp(0)])
    (ack,) = vehicle.send(client, client.mav.mission_request_int_encode(1, 1, 1, MISSION))
    assert ack.type == M.MAV_MISSION_INVALID_SEQUENCE
    (item,) = vehicle.send(client, client.mav.mission_request_int_encode(1, 1, 0, MISSION))  # no list asked
    assert item.get_type() == "MISSION_ITEM_INT"
    for msg in (client.mav.mission_request_list_encode(1, 1, ALL), client.mav.mission_request_int_encode(1, 1, 0, 9)):
        (ack,) = vehicle.send(client, msg)
        assert ack.type == M.MAV_MISSION_UNSUPPORTED


def test_download_sessions_expire_and_are_bounded():
    vehicle = Vehicle(max_downloads=3, download_timeout_s=5.0)
    for system in range(10, 20):
        c = Client(system, 1)
        vehicle.send(c, c.mav.mission_request_list_encode(1, 1, MISSION), t_s=float(system))
    assert len(vehicle.transfer.downloads) == 3
    vehicle.poll(Client(), 23.5)
    assert list(vehicle.transfer.downloads) == [(19, 1, MISSION)]


def test_legacy_clients():
    vehicle, client, items = Vehicle(), Client(), [wp(0), wp(1), do(2, 178, 1, 3.0)]
    ack = vehicle.upload(client, items, legacy=True)
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert all(abs(a.x - b.x) < 50 and abs(a.y - b.y) < 50 for a, b in zip(vehicle.missions[MISSION], items))
    # having answered with MISSION_ITEM, the client is asked with MISSION_REQUEST next time
    (request,) = vehicle.send(client, client.mav.mission_count_encode(1, 1, 1, MISSION))
    assert request.get_type() == "MISSION_REQUEST"
    vehicle.send(client, client.mav.mission_count_encode(1, 1, 0, MISSION))
    vehicle.upload(client, items)
    back = vehicle.download(client, legacy=True)
    assert [round(b.x / 100) for b in back] == [round(i.x / 100) for i in items]


def test_a_client_that_only_knows_mission_request_gets_one_on_the_first_retry():
    vehicle, client = Vehicle(), Client()
    (first,) = vehicle.send(client, client.mav.mission_count_encode(1, 1, 2, MISSION))
    assert first.get_type() == "MISSION_REQUEST_INT"  # such a client ignores this one
    (retry,) = vehicle.poll(client, 0.3)
    assert retry.get_type() == "MISSION_REQUEST" and retry.seq == 0
    (request,) = vehicle.send(client, wp(0).to_legacy_msg(client.mav, 1, 1), 0.3)
    assert request.get_type() == "MISSION_REQUEST" and request.seq == 1


def test_a_nack_of_the_request_form_switches_it():
    vehicle, client = Vehicle(), Client()
    vehicle.send(client, client.mav.mission_count_encode(1, 1, 1, MISSION))
    (legacy,) = vehicle.poll(client, 0.3)
    assert legacy.get_type() == "MISSION_REQUEST"
    # MAVSDK answers a MISSION_REQUEST with MISSION_ACK UNSUPPORTED
    (request,) = vehicle.send(client, client.mav.mission_ack_encode(1, 1, M.MAV_MISSION_UNSUPPORTED, MISSION), 0.31)
    assert request.get_type() == "MISSION_REQUEST_INT" and request.seq == 0
    (ack,) = vehicle.send(client, wp(0).to_msg(client.mav, 1, 1), 0.32)
    assert ack.type == M.MAV_MISSION_ACCEPTED


def test_fences_and_rally_points_are_kept_apart_from_the_mission():
    vehicle, client = Vehicle(), Client()
    vehicle.upload(client, [wp(0)])
    fence = [fence_item(0, 5003, 20.0)]
    rally = [MissionItem(0, 3, 5100, x=LAT, y=LON, z=5.0, mission_type=RALLY)]
    assert vehicle.upload(client, fence, FENCE).type == M.MAV_MISSION_ACCEPTED
    assert vehicle.upload(client, rally, RALLY).type == M.MAV_MISSION_ACCEPTED
    assert vehicle.download(client, FENCE) == fence and vehicle.download(client, RALLY) == rally
    assert len(vehicle.download(client, MISSION)) == 1
    # an item of the wrong type does not feed the mission upload
    vehicle.send(client, client.mav.mission_count_encode(1, 1, 1, MISSION))
    assert vehicle.send(client, fence[0].to_msg(client.mav, 1, 1)) == []


def test_clear_all():
    vehicle, client = Vehicle(), Client()
    vehicle.upload(client, [wp(0)])
    vehicle.upload(client, [fence_item(0, 5003, 20.0)], FENCE)
    (ack,) = vehicle.send(client, client.mav.mission_clear_all_encode(1, 1, FENCE))
    assert ack.type == M.MAV_MISSION_ACCEPTED and vehicle.missions[FENCE] == [] and vehicle.missions[MISSION]
    (ack,) = vehicle.send(client, client.mav.mission_clear_all_encode(1, 1, ALL))
    assert ack.type == M.MAV_MISSION_ACCEPTED and ack.mission_type == ALL
    assert all(v == [] for v in vehicle.missions.values())
    (ack,) = vehicle.send(client, client.mav.mission_clear_all_encode(1, 1, 42))
    assert ack.type == M.MAV_MISSION_UNSUPPORTED


def test_messages_for_someone_else_are_ignored():
    vehicle, client = Vehicle(), Client()
    assert vehicle.send(client, client.mav.mission_count_encode(2, 1, 1, MISSION)) == []
    assert vehicle.send(client, client.mav.mission_request_list_encode(1, 100, MISSION)) == []
    assert vehicle.send(client, client.mav.heartbeat_encode(6, 8, 0, 0, 0)) == []
    (count,) = vehicle.send(client, client.mav.mission_request_list_encode(0, 0, MISSION))  # broadcast
    assert count.count == 0


def valid_missions():
    """Random executable missions: waypoints, speeds, delays, loiters, and jumps back to a waypoint."""

    @st.composite
    def build(draw):
        n = draw(st.integers(1, 25))
        items = []
        for seq in range(n):
            kind = draw(st.sampled_from(["wp", "wp", "speed", "delay", "loiter", "jump"]))
            if kind == "wp" or seq == 0:
                items.append(wp(seq, dx=draw(st.integers(-10**6, 10**6)), alt=draw(st.floats(0, 100, width=32)),
                                param4=draw(st.floats(-180, 180, width=32) | st.just(math.nan))))
            elif kind == "speed":
                items.append(do(seq, 178, 1, draw(st.floats(0, 20, width=32, exclude_min=True))))
            elif kind == "delay":
                items.append(do(seq, 93, draw(st.floats(0, 60, width=32)), -1, p3=-1, p4=-1))
            elif kind == "loiter":
                items.append(MissionItem(seq, 3, 19, 0, 1, draw(st.floats(0, 30, width=32)), 0, 0, 0, LAT, LON, 2.0))
            else:
                items.append(do(seq, 177, 0, draw(st.integers(-1, 5))))
        return items

    return build()


@given(valid_missions(), st.sampled_from(["quad", "rover"]), st.booleans())
@settings(max_examples=60, deadline=None)
def test_any_executable_mission_uploads_and_downloads_intact(items, kind, legacy):
    assert check_items(items, kind) is None
    vehicle, client = Vehicle(kind), Client()
    assert vehicle.upload(client, items).type == M.MAV_MISSION_ACCEPTED
    assert all(same(a, b) for a, b in zip(vehicle.missions[MISSION], items))
    back = vehicle.download(client, legacy=legacy)
    assert len(back) == len(items)
    if not legacy:
        assert all(same(a, b) for a, b in zip(back, items))


def _random_message(draw, mav):
    kind = draw(st.sampled_from(["count", "item", "item_int", "list", "request", "request_int", "ack", "clear"]))
    ts, tc = draw(st.sampled_from([0, 1, 2])), draw(st.sampled_from([0, 1, 190, 7]))
    mt, seq = draw(st.sampled_from([0, 1, 2, 255, 3, 200])), draw(st.integers(0, 65535) | st.integers(0, 4))
    f = st.floats(width=32)
    if kind == "count":
        return mav.mission_count_encode(ts, tc, draw(st.integers(0, 65535) | st.integers(0, 4)), mt)
    if kind in ("item", "item_int"):
        xy = st.integers(-(2**31), 2**31 - 1) if kind == "item_int" else f
        encode = mav.mission_item_int_encode if kind == "item_int" else mav.mission_item_encode
        return encode(ts, tc, seq, draw(st.integers(0, 255)), draw(st.integers(0, 65535) | st.sampled_from([16, 177])),
                      draw(st.integers(0, 255)), draw(st.integers(0, 255)), draw(f), draw(f), draw(f), draw(f),
                      draw(xy), draw(xy), draw(f), mt)
    if kind == "list":
        return mav.mission_request_list_encode(ts, tc, mt)
    if kind in ("request", "request_int"):
        return (mav.mission_request_encode if kind == "request" else mav.mission_request_int_encode)(ts, tc, seq, mt)
    if kind == "ack":
        return mav.mission_ack_encode(ts, tc, draw(st.integers(0, 255)), mt)
    return mav.mission_clear_all_encode(ts, tc, mt)


@given(st.data())
@settings(max_examples=150, deadline=None)
def test_garbage_never_raises_and_is_answered_sensibly(data):
    vehicle = Vehicle(data.draw(st.sampled_from(["quad", "rover"])), max_items=50)
    clients = [Client(245, 190), Client(255, 0)]
    vehicle.upload(clients[0], [wp(0), wp(1)])
    t = 0.0
    for _ in range(data.draw(st.integers(1, 40))):
        client = data.draw(st.sampled_from(clients))
        t += data.draw(st.floats(0, 1))
        replies = vehicle.send(client, _random_message(data.draw, client.mav), t) + vehicle.poll(client, t)
        for reply in replies:
            assert reply.get_type() in ("MISSION_ACK", "MISSION_COUNT", "MISSION_REQUEST", "MISSION_REQUEST_INT",
                                        "MISSION_ITEM", "MISSION_ITEM_INT")
    for mission_type, items in vehicle.missions.items():
        assert check_items(items, vehicle.kind, mission_type) is None  # only valid lists ever stored
