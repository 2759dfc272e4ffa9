"""The fleet in one process (concord.simulate): the vehicle processes' and the ground
station's own code, in an in-memory world, grant by grant."""

import json
from pathlib import Path

import pytest

from concord.cli import main
from concord.simulate import FleetInOneProcess
from mission.dialect import concord as M
from mission.dialect.world import EVERY_DATAGRAM, Grant, WorldCodec
from mission.files.missionfile import load_mission
from mission.wire.vehicle_args import VehicleArgs
from sitl.link import MemoryLink
from sitl.process import SitlInstance

EXAMPLES = Path(__file__).resolve().parents[1] / "mission" / "examples"


def test_a_run_is_a_function_of_the_mission():
    mission = load_mission(EXAMPLES / "ch3-first-order.toml")
    a, b = (FleetInOneProcess(mission).run().summary() for _ in range(2))
    for summary in (a, b):
        summary.pop("real_time_factor")
    assert a == b and a["reached"] and a["state"] == "done"
    assert a["model"] == "vehicles" and a["lockstep"] is True
    assert a["min_robot_separation_m"] >= 0.32  # the world's contacts


KEY = bytes(range(32))  #: the world's key, in memory


def _vehicle(kind: str = "rover"):
    """A vehicle in lockstep with in-memory links; what it sends the world is kept."""
    args = VehicleArgs.from_argv([kind, "--world", "udpout:127.0.0.1:4560"])
    sent: list[bytes] = []
    vehicle = SitlInstance(args, links=([MemoryLink("GCS", lambda data: None)], MemoryLink("world", sent.append)),
                           world_key=KEY)
    vehicle.start_lockstep()
    return vehicle


def _from_station(seq: int) -> tuple[int, bytes, bool]:
    """A datagram from the ground station: a COMMAND_LONG (a harmless one)."""
    codec = M.MAVLink(None, 255, 190)
    codec.seq = seq
    msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                         0, 0, 0, 0, 0, 0)
    return (0, msg.pack(codec), True)


def test_a_grant_takes_the_ground_stations_datagrams_it_counts_and_keeps_the_rest_for_the_next():
    """What the station sent after its report (counted only in its next one) waits for the
    next grant, so when a vehicle handles a datagram never depends on when it arrived."""
    vehicle = _vehicle()
    codec = WorldCodec(1, key=KEY)
    inbox = [_from_station(0), _from_station(1), _from_station(2)]
    reached = codec.parse(vehicle.run_grant(Grant(1, 0, 20_000, expect=2), inbox))[0]
    assert reached.time_us == 20_000 and len(inbox) == 1 and inbox[0][1] == _from_station(2)[1]
    assert vehicle.face.counters["rx_frames"] == 2
    vehicle.run_grant(Grant(1, 20_000, 40_000, expect=3), inbox)
    assert inbox == [] and vehicle.face.counters["rx_frames"] == 3 and vehicle.flow_timeouts == 0
    vehicle.run_grant(Grant(1, 40_000, 60_000, expect=5), inbox)  # two never came: lost, given up once
    assert vehicle.flow_timeouts == 1
    inbox.append(_from_station(3))
    vehicle.run_grant(Grant(1, 60_000, 80_000, expect=6), inbox)
    assert inbox == [] and vehicle.flow_timeouts == 1


def test_without_a_ground_station_a_grant_takes_everything():
    vehicle = _vehicle()
    inbox = [_from_station(0), _from_station(1)]
    vehicle.run_grant(Grant(1, 0, 20_000, expect=EVERY_DATAGRAM), inbox)
    assert inbox == [] and vehicle.face.counters["rx_frames"] == 2


def test_a_mission_the_processes_cannot_fly_is_one_line_and_exit_2(tmp_path, capsys):
    text = (EXAMPLES / "ch6-ismc.toml").read_text().replace("id = 4", "id = 245")
    text = text.replace("[4, ", "[245, ").replace(", 4]", ", 245]")
    path = tmp_path / "mavsdk-id.toml"
    path.write_text(text)
    assert main(["mission", "simulate", str(path)]) == 2
    err = capsys.readouterr().err
    assert "245 is MAVSDK's own system id" in err and "--batched" in err and "Traceback" not in err
    assert main(["mission", "simulate", str(path), "--ideal", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["model"] == "ideal"


def test_ideal_and_batched_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["mission", "simulate", str(EXAMPLES / "ch3-first-order.toml"), "--ideal", "--batched"])
    assert exit_info.value.code == 2 and "not allowed" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["rover", "quad"])
def test_a_vehicle_the_world_pushed_is_where_the_contact_left_it(kind):
    """A robot, or a quadrotor on the floor (its cage), bumped at a boundary runs on from there."""
    vehicle = _vehicle(kind)
    codec = WorldCodec(1, key=KEY)
    reached = codec.parse(vehicle.run_grant(Grant(1, 0, 20_000, x=0.8, y=-0.4, expect=EVERY_DATAGRAM), []))[0]
    assert (reached.x, reached.y) == pytest.approx((0.8, -0.4), abs=0.01)  # at rest, disarmed: it stays
