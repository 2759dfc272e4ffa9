"""A pytest test against a fleet: the ``sitl_fleet`` fixture starts real vehicle processes
and stops them at teardown.

    .venv/bin/python -m pytest examples/test_with_a_fleet.py

A quadrotor at 4x simulated speed, on free loopback ports, takes off with two
COMMAND_LONGs from pymavlink and is asserted to hover at 1 m; a robot beside it is
asserted to say it is a ground rover. The fixture comes with Concord (a pytest plugin).
"""

import pytest
from pymavlink import mavutil

SPEEDUP = 4.0
#: a heartbeat a wall second apart is 4 s of simulated time: keep the link-loss failsafe off it
PARAMS = {"COM_DL_LOSS_T": 60}


def connect(vehicle):
    link = mavutil.mavlink_connection(vehicle.mavutil_url, source_system=255)
    heartbeat = link.wait_heartbeat(timeout=20)
    assert heartbeat is not None and heartbeat.get_srcSystem() == vehicle.sysid
    link.target_system, link.target_component = vehicle.sysid, 1
    return link, heartbeat


def command(link, number, *params):
    link.mav.command_long_send(link.target_system, link.target_component, number, 0, *params)
    ack = link.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command == {number}", blocking=True, timeout=5)
    assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED, ack


@pytest.mark.timeout(90)
def test_a_quadrotor_takes_off_to_one_metre(sitl_fleet):
    fleet = sitl_fleet(quads=1, rovers=1, speedup=SPEEDUP, params=PARAMS, ports="free")
    quad, rover = fleet.vehicles
    link, heartbeat = connect(quad)
    assert heartbeat.type == mavutil.mavlink.MAV_TYPE_QUADROTOR
    nan = float("nan")
    command(link, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0, 0, 0, 0, 0)
    command(link, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)  # to MIS_TAKEOFF_ALT, 1 m
    up = link.recv_match(type="LOCAL_POSITION_NED", condition="LOCAL_POSITION_NED.z < -0.95",
                         blocking=True, timeout=30)
    assert up is not None, "not at 1 m within 30 s"
    link.close()
    link, heartbeat = connect(rover)
    assert heartbeat.type == mavutil.mavlink.MAV_TYPE_GROUND_ROVER
    link.close()
