"""MAVSDK-Python's published examples, one behaviour a test, against Concord vehicles.

Each test does what one script of MAVSDK-Python's ``examples/`` folder does, in our own
words and with bounded waits, and checks that it ends as it ends against PX4 SITL (the
note on the PX4-parity issue lists the unmodified scripts' own runs). The examples use
the classic ``System()`` API (here the ``mavsdk-grpc`` package): one quadrotor and one
robot process serve the module's tests, each test starting from the vehicle disarmed on
the ground (:func:`settle`); the native 4.x API flies the behaviours this wave added, on a
quadrotor of its own.
"""

from __future__ import annotations

import asyncio
import json
import math

import pytest

pytest.importorskip("mavsdk_grpc")

from gcs.launcher import Fleet  # noqa: E402
from tests.mavsdk_client import apart_m, first, free_tcp_port, offset, until  # noqa: E402
from tests.sitl_process import one_vehicle_spec  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore:path is deprecated:DeprecationWarning")  # mavsdk_grpc's own

SPEEDUP = {"quad": 6.0, "rover": 8.0}  #: simulated seconds per wall second


class Classic:
    """A classic ``System()`` connected to one vehicle process, on an event loop of its own
    (gRPC channels belong to the loop that made them), for a module of tests."""

    def __init__(self, kind: str) -> None:
        params = {"SYS_FAILURE_EN": 0}
        self.fleet = Fleet(one_vehicle_spec(kind, speedup=SPEEDUP[kind], params=params), ready_timeout_s=60.0)
        self.vehicle = self.fleet.start().vehicles[0]
        self.kind = kind
        self.loop = asyncio.new_event_loop()
        from mavsdk_grpc import System

        self.drone = System(port=free_tcp_port())  # its own mavsdk_server
        self.run(self._connect(), 30.0)

    async def _connect(self) -> None:
        await self.drone.connect(system_address=self.vehicle.api_url)
        await first(self.drone.core.connection_state, lambda s: s.is_connected, 15.0, "the connection")
        await first(self.drone.telemetry.health, lambda h: h.is_global_position_ok and h.is_home_position_ok,
                    15.0, "a global position and home")
        self.home = await first(self.drone.telemetry.home, lambda h: h.latitude_deg != 0, 5.0, "home")

    def run(self, coro, timeout_s: float = 60.0):
        """Run ``coro`` on this connection's loop, at most ``timeout_s`` wall seconds."""
        return self.loop.run_until_complete(asyncio.wait_for(coro, timeout_s))

    def close(self) -> None:
        self.drone._stop_mavsdk_server()
        self.drone = None  # its __del__ runs now, not at interpreter shutdown (where it fails)
        self.loop.close()
        self.fleet.stop()


@pytest.fixture(scope="module")
def quad():
    classic = Classic("quad")
    yield classic
    classic.close()


@pytest.fixture(scope="module")
def rover():
    classic = Classic("rover")
    yield classic
    classic.close()


async def settle(c: Classic) -> None:
    """Disarmed on the ground with nothing injected, whatever the last test left."""
    drone = c.drone
    await drone.param.set_param_int("SYS_FAILURE_EN", 0)  # restores every injected failure
    if await first(drone.telemetry.in_air):
        await drone.action.land()
        await first(drone.telemetry.in_air, lambda a: not a, 40.0, "landed")
    if await first(drone.telemetry.armed):
        await drone.action.disarm()
        await first(drone.telemetry.armed, lambda a: not a, 10.0, "disarmed")


async def take_off(c: Classic, altitude_m: float = 1.0) -> None:
    await settle(c)
    await c.drone.action.set_takeoff_altitude(altitude_m)
    await c.drone.action.arm()
    await c.drone.action.takeoff()
    await first(c.drone.telemetry.position_velocity_ned,
                lambda pv: abs(-pv.position.down_m - altitude_m) < 0.05 and abs(pv.velocity.down_m_s) < 0.05,
                20.0, f"{altitude_m:g} m up, settled")


async def near(c: Classic, lat: float, lon: float, within_m: float, timeout_s: float, what: str):
    """The first position within ``within_m`` of (lat, lon)."""
    from types import SimpleNamespace

    point = SimpleNamespace(latitude_deg=lat, longitude_deg=lon)
    return await first(c.drone.telemetry.position, lambda p: apart_m(p, point) < within_m, timeout_s, what)


async def reach(c: Classic, north_m: float, east_m: float, within_m: float = 0.3, timeout_s: float = 30.0):
    """Wait until it is within ``within_m`` of the point north_m, east_m from home."""
    lat, lon = offset(c.home.latitude_deg, c.home.longitude_deg, north_m, east_m)
    return await near(c, lat, lon, within_m, timeout_s, f"{north_m:g} m N, {east_m:g} m E of home")


async def goto(c: Classic, north_m: float, east_m: float, timeout_s: float = 30.0):
    """``action.goto_location`` to the point north_m, east_m from where it is, at its
    altitude, and wait until it is within 0.3 m of it."""
    here = await first(c.drone.telemetry.position)
    lat, lon = offset(here.latitude_deg, here.longitude_deg, north_m, east_m)
    await c.drone.action.goto_location(lat, lon, here.absolute_altitude_m, 0.0)
    return await near(c, lat, lon, 0.3, timeout_s, f"{north_m:g} m N, {east_m:g} m E of the start")


# --- the quadrotor ------------------------------------------------------------------


@pytest.mark.timeout(90)
def test_takeoff_and_land(quad):
    """``takeoff_and_land``: arm, take off, land; it ends disarmed on the ground."""
    async def script():
        from mavsdk_grpc.telemetry import FlightMode

        await take_off(quad)
        assert await first(quad.drone.telemetry.in_air)
        await first(quad.drone.telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 5.0, "Hold")
        await quad.drone.action.land()
        await first(quad.drone.telemetry.armed, lambda a: not a, 30.0, "disarmed after landing")
        assert not await first(quad.drone.telemetry.in_air)
    quad.run(script())


@pytest.mark.timeout(90)
def test_goto(quad):
    """``goto``: goto_location to a point (here 2 m north, 1 m east of it) reaches it."""
    async def script():
        await take_off(quad)
        await goto(quad, 2.0, 1.0)
    quad.run(script())


def mission_items(c: Classic, corners, altitude_m: float):
    from mavsdk_grpc.mission import MissionItem

    items = []
    for north, east in corners:
        lat, lon = offset(c.home.latitude_deg, c.home.longitude_deg, north, east)
        items.append(MissionItem(lat, lon, altitude_m, float("nan"), True, float("nan"), float("nan"),
                                 MissionItem.CameraAction.NONE, float("nan"), float("nan"), 0.3,
                                 float("nan"), float("nan"), MissionItem.VehicleAction.NONE))
    return items


@pytest.mark.timeout(120)
def test_mission_with_return_to_launch_appended(quad):
    """``mission``: a waypoint mission with set_return_to_launch_after_mission(True) is
    taken, flown item by item, and ends landed and disarmed at home."""
    async def script():
        from mavsdk_grpc.mission import MissionPlan

        await settle(quad)
        await quad.drone.mission.set_return_to_launch_after_mission(True)
        await quad.drone.mission.upload_mission(MissionPlan(mission_items(quad, [(1.5, 0.0), (1.5, 1.5)], 1.0)))
        launch = await first(quad.drone.telemetry.position)  # home is where it arms, as PX4 sets it
        await quad.drone.action.arm()
        await quad.drone.mission.start_mission()
        progress = await first(quad.drone.mission.mission_progress, lambda p: p.current == p.total == 2,
                               60.0, "both items")
        assert progress.total == 2  # the appended return is MAVSDK's, not counted
        await first(quad.drone.telemetry.armed, lambda a: not a, 60.0, "disarmed after the return")
        here = await first(quad.drone.telemetry.position)
        assert apart_m(here, launch) < 0.3 and abs(here.relative_altitude_m) < 0.1
    quad.run(script(), 110.0)


#: a QGroundControl plan in the form MAVSDK-Python's mission_import example reads: a
#: takeoff and a waypoint (MAV_CMD 22, 16; frame 3) and one rally point
def qgc_plan(c: Classic) -> dict:
    lat0, lon0 = c.home.latitude_deg, c.home.longitude_deg
    (la, lo), (lb, lb2), (lr, lr2) = offset(lat0, lon0, 1, 0), offset(lat0, lon0, 1, 1), offset(lat0, lon0, -1, 0)
    item = {"autoContinue": True, "command": 22, "doJumpId": 1, "frame": 3, "params": [0, 0, 0, None, la, lo, 1.0],
            "type": "SimpleItem"}
    return {
        "fileType": "Plan", "groundStation": "QGroundControl", "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "mission": {"cruiseSpeed": 1, "firmwareType": 12, "hoverSpeed": 1, "plannedHomePosition": [lat0, lon0, 488],
                    "vehicleType": 2, "version": 2,
                    "items": [item, {**item, "command": 16, "doJumpId": 2, "params": [0, 0, 0, None, lb, lb2, 1.0]}]},
        "rallyPoints": {"points": [[lr, lr2, 2.0]], "version": 2},
    }


@pytest.mark.timeout(60)
@pytest.mark.parametrize("kind", ["quad", "rover"])
def test_mission_import_with_rally_points(kind, request, tmp_path):
    """``mission_import``: a QGroundControl plan's mission (it starts with a takeoff, which
    a robot drives as a waypoint, as a PX4 rover does) and rally points upload, and the
    vehicle gives them back."""
    c = request.getfixturevalue(kind)
    path = tmp_path / "plan.plan"
    path.write_text(json.dumps(qgc_plan(c)))

    async def script():
        await settle(c)
        imported = await c.drone.mission_raw.import_qgroundcontrol_mission(str(path))
        assert len(imported.mission_items) == 2 and len(imported.rally_items) == 1
        await c.drone.mission_raw.upload_mission(imported.mission_items)
        await c.drone.mission_raw.upload_rally_points(imported.rally_items)
        back = await c.drone.mission_raw.download_mission()
        assert [(i.command, i.x, i.y) for i in back] == [(i.command, i.x, i.y) for i in imported.mission_items]
        rally = await c.drone.mission_raw.download_rallypoints()
        assert [(i.x, i.y) for i in rally] == [(i.x, i.y) for i in imported.rally_items]
    c.run(script())


@pytest.mark.timeout(60)
def test_mission_raw(quad):
    """``mission_raw``: raw MISSION_ITEM_INTs upload and download unchanged."""
    async def script():
        from mavsdk_grpc.mission_raw import MissionItem

        await settle(quad)
        items = []
        for seq, (north, east) in enumerate([(1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]):
            lat, lon = offset(quad.home.latitude_deg, quad.home.longitude_deg, north, east)
            items.append(MissionItem(seq, 6, 16, int(seq == 0), 1, 0.0, 0.3, 0.0, float("nan"),
                                     int(round(lat * 1e7)), int(round(lon * 1e7)), 1.0, 0))
        await quad.drone.mission_raw.upload_mission(items)
        back = await quad.drone.mission_raw.download_mission()
        assert [(i.command, i.x, i.y, i.z) for i in back] == [(i.command, i.x, i.y, i.z) for i in items]
    quad.run(script())


async def offboard_from_hold(c: Classic, setpoint) -> None:
    """Take off, send the first setpoint, start offboard (as every offboard example does)."""
    await take_off(c)
    await setpoint()
    await c.drone.offboard.start()
    assert await c.drone.offboard.is_active()


@pytest.mark.timeout(90)
def test_offboard_position_ned(quad):
    """``offboard_position_ned``: a local NED position with a yaw is flown to."""
    async def script():
        from mavsdk_grpc.offboard import PositionNedYaw

        start = await first(quad.drone.telemetry.position_velocity_ned)
        await offboard_from_hold(
            quad, lambda: quad.drone.offboard.set_position_ned(PositionNedYaw(1.0, 0.5, -1.0, 90.0)))
        await first(quad.drone.telemetry.position_velocity_ned,
                    lambda pv: math.hypot(pv.position.north_m - 1.0, pv.position.east_m - 0.5) < 0.15,
                    20.0, "1 N 0.5 E")
        await first(quad.drone.telemetry.heading, lambda h: abs(h.heading_deg - 90.0) < 5.0, 5.0, "heading 90°")
        await quad.drone.offboard.stop()
        assert start is not None
    quad.run(script())


@pytest.mark.timeout(90)
@pytest.mark.parametrize("form", ["velocity_ned", "position_velocity_ned", "velocity_body", "acceleration_ned"])
def test_offboard_velocity_forms(quad, form):
    """``offboard_velocity_ned``, ``offboard_position_velocity_ned``,
    ``offboard_velocity_body`` (and MAVSDK's set_acceleration_ned): each moves the quad
    the way it asks, here north (body: forward, after turning to face north)."""
    async def script():
        from mavsdk_grpc import offboard as o

        await take_off(quad)
        if form == "velocity_body":  # face north first: forward is then north
            await quad.drone.offboard.set_position_ned(o.PositionNedYaw(0.0, 0.0, -1.0, 0.0))
            await quad.drone.offboard.start()
            await first(quad.drone.telemetry.heading, lambda h: min(h.heading_deg, 360 - h.heading_deg) < 3.0,
                        10.0, "facing north")
        start = (await first(quad.drone.telemetry.position_velocity_ned)).position
        forms = {
            "velocity_ned": lambda: quad.drone.offboard.set_velocity_ned(o.VelocityNedYaw(0.5, 0.0, 0.0, 0.0)),
            "position_velocity_ned": lambda: quad.drone.offboard.set_position_velocity_ned(
                o.PositionNedYaw(start.north_m + 3.0, start.east_m, start.down_m, 0.0),
                o.VelocityNedYaw(0.5, 0.0, 0.0, 0.0)),
            "velocity_body": lambda: quad.drone.offboard.set_velocity_body(o.VelocityBodyYawspeed(0.5, 0.0, 0.0, 0.0)),
            "acceleration_ned": lambda: quad.drone.offboard.set_acceleration_ned(o.AccelerationNed(0.3, 0.0, 0.0)),
        }
        await forms[form]()
        await quad.drone.offboard.start()
        moved = await first(quad.drone.telemetry.position_velocity_ned,
                            lambda pv: pv.position.north_m - start.north_m > 0.5, 15.0, "0.5 m north")
        assert abs(moved.position.east_m - start.east_m) < 0.2
        # an acceleration is flown open loop (as PX4 flies one): no altitude hold, so allow drift
        assert abs(moved.position.down_m - start.down_m) < (0.6 if form == "acceleration_ned" else 0.3)
        await quad.drone.offboard.stop()
    quad.run(script())


@pytest.mark.timeout(90)
def test_offboard_position_global(quad):
    """MAVSDK's set_position_global: a latitude, longitude and altitude above home."""
    async def script():
        from mavsdk_grpc.offboard import PositionGlobalYaw

        lat, lon = offset(quad.home.latitude_deg, quad.home.longitude_deg, -1.0, 1.0)
        await offboard_from_hold(quad, lambda: quad.drone.offboard.set_position_global(
            PositionGlobalYaw(lat, lon, 1.5, 0.0, PositionGlobalYaw.AltitudeType.REL_HOME)))
        p = await reach(quad, -1.0, 1.0, 0.15, 20.0)
        await first(quad.drone.telemetry.position, lambda p: abs(p.relative_altitude_m - 1.5) < 0.15, 10.0, "1.5 m")
        await quad.drone.offboard.stop()
        assert p is not None
    quad.run(script())


@pytest.mark.timeout(90)
def test_offboard_attitude(quad):
    """``offboard_attitude``: from the ground, 70 % thrust climbs, a 10° roll moves it
    right (east, facing north), 57 % holds it roughly; stopping offboard holds."""
    async def script():
        from mavsdk_grpc.offboard import Attitude
        from mavsdk_grpc.telemetry import FlightMode

        await settle(quad)
        await quad.drone.action.arm()
        await quad.drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0))
        await quad.drone.offboard.start()
        await quad.drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.7))
        await first(quad.drone.telemetry.position, lambda p: p.relative_altitude_m > 1.0, 10.0, "climbing")
        start = (await first(quad.drone.telemetry.position_velocity_ned)).position
        await quad.drone.offboard.set_attitude(Attitude(10.0, 0.0, 0.0, 0.6))
        await first(quad.drone.telemetry.position_velocity_ned, lambda pv: pv.position.east_m - start.east_m > 0.5,
                    10.0, "moving east")
        await quad.drone.offboard.stop()
        await first(quad.drone.telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 5.0, "Hold")
        assert await first(quad.drone.telemetry.in_air)
    quad.run(script())


@pytest.mark.timeout(90)
def test_offboard_attitude_rate(quad):
    """MAVSDK's set_attitude_rate: a pitch rate tilts the nose, and the quad moves."""
    async def script():
        from mavsdk_grpc.offboard import AttitudeRate

        await offboard_from_hold(quad, lambda: quad.drone.offboard.set_attitude_rate(AttitudeRate(0, 0, 0, 0.58)))
        await quad.drone.offboard.set_attitude_rate(AttitudeRate(0.0, -10.0, 0.0, 0.58))  # nose down
        tilted = await first(quad.drone.telemetry.attitude_euler, lambda e: e.pitch_deg < -3.0, 5.0, "nose down")
        await quad.drone.offboard.stop()
        assert tilted.pitch_deg < -3.0
    quad.run(script())


@pytest.mark.timeout(60)
def test_all_params(quad):
    """``all_params``: every parameter is listed with its type."""
    async def script():
        params = await quad.drone.param.get_all_params()
        ints = {p.name: p.value for p in params.int_params}
        floats = {p.name: p.value for p in params.float_params}
        assert ints["SYS_FAILURE_EN"] == 0 and ints["FLT_LAW"] == 1
        assert floats["MIS_TAKEOFF_ALT"] > 0 and "GF_MAX_HOR_DIST" in floats
    quad.run(script())


@pytest.mark.timeout(60)
def test_firmware_version(quad):
    """``firmware_version``: the flight software reads as PX4 1.15.0."""
    async def script():
        version = await quad.drone.info.get_version()
        assert (version.flight_sw_major, version.flight_sw_minor, version.flight_sw_patch) == (1, 15, 0)
    quad.run(script())


@pytest.mark.timeout(60)
def test_send_status_message_and_tune(quad):
    """``send_status_message`` and ``tune``: what a ground station sends for a person to
    read or hear is taken without complaint."""
    async def script():
        from mavsdk_grpc.server_utility import StatusTextType
        from mavsdk_grpc.tune import SongElement, TuneDescription

        await quad.drone.server_utility.send_status_text(StatusTextType.INFO, "Hello world!")
        song = [SongElement.STYLE_LEGATO, SongElement.DURATION_4, SongElement.NOTE_C, SongElement.NOTE_E]
        await quad.drone.tune.play_tune(TuneDescription(song, 200))
        assert (await first(quad.drone.telemetry.health)).is_global_position_ok
    quad.run(script())


@pytest.mark.timeout(60)
def test_geofence_with_a_radius_zero_circle(quad):
    """``geofence``: a polygon inclusion uploads; and the radius-0 circle the example adds
    (MAVSDK 3's way of saying "no circle"; MAVSDK 4 refuses it before sending) is taken
    as PX4 takes it, sent here as the raw fence items MAVSDK 3 sends."""
    async def script():
        from mavsdk_grpc.geofence import FenceType, GeofenceData, Point, Polygon
        from mavsdk_grpc.mission_raw import MissionItem

        lat0, lon0 = quad.home.latitude_deg, quad.home.longitude_deg
        corners = [offset(lat0, lon0, n, e) for n, e in ((5, 5), (5, -5), (-5, -5), (-5, 5))]
        await quad.drone.geofence.upload_geofence(GeofenceData(
            [Polygon([Point(*c) for c in corners], FenceType.INCLUSION)], []))
        assert len(await quad.drone.mission_raw.download_geofence()) == 4
        fence = [MissionItem(k, 6, 5001, 0, 1, 4.0, 0, 0, 0, int(la * 1e7), int(lo * 1e7), 0, 1)
                 for k, (la, lo) in enumerate(corners)]  # NAV_FENCE_POLYGON_VERTEX_INCLUSION, 4 vertices
        fence.append(MissionItem(4, 6, 5003, 0, 1, 0.0, 0, 0, 0, int(lat0 * 1e7), int(lon0 * 1e7), 0, 1))
        await quad.drone.mission_raw.upload_geofence(fence)
        assert len(await quad.drone.mission_raw.download_geofence()) == 5
        await quad.drone.geofence.clear_geofence()
    quad.run(script())


@pytest.mark.timeout(60)
def test_takeoff_altitude_up_to_px4s_maximum(quad):
    """``telemetry_takeoff_and_land``: set_takeoff_altitude(10) is PX4's range (to 80 m)."""
    async def script():
        await quad.drone.action.set_takeoff_altitude(10.0)
        assert await quad.drone.action.get_takeoff_altitude() == pytest.approx(10.0)
        await quad.drone.action.set_takeoff_altitude(1.0)
    quad.run(script())


@pytest.mark.timeout(90)
def test_do_orbit(quad):
    """``do_orbit``: a circle about a centre, flown at its radius facing the centre."""
    async def script():
        from types import SimpleNamespace

        from mavsdk_grpc.action import OrbitYawBehavior

        await take_off(quad)
        lat, lon = offset(quad.home.latitude_deg, quad.home.longitude_deg, 0.0, 3.0)
        center = SimpleNamespace(latitude_deg=lat, longitude_deg=lon)
        await quad.drone.action.do_orbit(2.0, 1.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon,
                                         quad.home.absolute_altitude_m + 1.5)
        radii = []

        def on_circle(p) -> bool:
            radii.append(apart_m(p, center))
            return len(radii) > 30 and all(abs(r - 2.0) < 0.1 for r in radii[-10:])
        await first(quad.drone.telemetry.position, on_circle, 30.0, "on the circle")
        p = await first(quad.drone.telemetry.position)
        assert abs(p.relative_altitude_m - 1.5) < 0.2
    quad.run(script())


@pytest.mark.timeout(90)
def test_failure_injection(quad):
    """``failure_injection``: with SYS_FAILURE_EN 1 a GPS failure is taken; the quad
    loses its global position and lands; turning injection off brings the fix back."""
    async def script():
        from mavsdk_grpc.failure import FailureError, FailureType, FailureUnit

        await take_off(quad)
        await quad.drone.param.set_param_int("SYS_FAILURE_EN", 1)
        await quad.drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
        await first(quad.drone.telemetry.health, lambda h: not h.is_global_position_ok, 5.0, "the fix lost")
        await first(quad.drone.telemetry.armed, lambda a: not a, 30.0, "landed and disarmed")
        await quad.drone.param.set_param_int("SYS_FAILURE_EN", 0)
        await first(quad.drone.telemetry.health, lambda h: h.is_global_position_ok, 5.0, "the fix back")
        with pytest.raises(FailureError):  # disabled again: refused, as PX4 refuses it
            await quad.drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    quad.run(script())


@pytest.mark.timeout(60)
def test_not_applicable_examples_are_unsupported_at_once(quad):
    """``winch`` and ``gripper``: there is neither on a Qball-X4; the commands are
    answered UNSUPPORTED at once, not left to time out."""
    async def script():
        from mavsdk_grpc.gripper import GripperError
        from mavsdk_grpc.winch import WinchError

        with pytest.raises(WinchError, match="UNSUPPORTED|Unsupported"):
            await quad.drone.winch.load_payload(1)
        with pytest.raises(GripperError, match="UNSUPPORTED|Unsupported"):
            await quad.drone.gripper.grab(1)
    quad.run(script(), 20.0)


# --- the robot ------------------------------------------------------------------------


@pytest.mark.timeout(60)
def test_rover_takeoff_is_refused_with_a_reason(rover):
    """``takeoff_and_land`` on a ground robot: arming works, take-off is refused."""
    async def script():
        from mavsdk_grpc.action import ActionError

        await settle(rover)
        await rover.drone.action.arm()
        with pytest.raises(ActionError):
            await rover.drone.action.takeoff()
        await rover.drone.action.disarm()
    rover.run(script())


@pytest.mark.timeout(90)
def test_rover_goto(rover):
    """``goto`` on a robot: it drives to the point (PX4 rover's goto)."""
    async def script():
        await settle(rover)
        await rover.drone.action.arm()
        await goto(rover, 1.0, 1.0)
    rover.run(script())


@pytest.mark.timeout(120)
def test_rover_mission_with_return_to_launch_appended(rover):
    """``mission`` on a robot: it drives the items, then home."""
    async def script():
        from mavsdk_grpc.mission import MissionPlan

        await settle(rover)
        await rover.drone.mission.set_return_to_launch_after_mission(True)
        await rover.drone.mission.upload_mission(MissionPlan(mission_items(rover, [(1.0, 0.0), (1.0, 1.0)], 0.0)))
        launch = await first(rover.drone.telemetry.position)
        await rover.drone.action.arm()
        await rover.drone.mission.start_mission()
        await first(rover.drone.mission.mission_progress, lambda p: p.current == p.total == 2, 60.0, "both items")
        await first(rover.drone.telemetry.position, lambda p: apart_m(p, launch) < 0.3, 40.0, "back home")
    rover.run(script(), 110.0)


@pytest.mark.timeout(90)
def test_rover_offboard_velocity_and_no_attitude(rover):
    """``offboard_velocity_ned`` drives a robot; ``offboard_attitude`` cannot start on one."""
    async def script():
        from mavsdk_grpc.offboard import Attitude, OffboardError, VelocityNedYaw

        await settle(rover)
        await rover.drone.action.arm()
        start = (await first(rover.drone.telemetry.position_velocity_ned)).position
        await rover.drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.3, 0.0, 90.0))  # east
        await rover.drone.offboard.start()
        await first(rover.drone.telemetry.position_velocity_ned, lambda pv: pv.position.east_m - start.east_m > 0.5,
                    20.0, "0.5 m east")
        await rover.drone.offboard.stop()
        await asyncio.sleep(1.5)  # COM_OF_LOSS_T (1 s simulated) passes: no setpoint is fresh
        await rover.drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
        with pytest.raises(OffboardError):
            await rover.drone.offboard.start()
    rover.run(script())


@pytest.mark.timeout(90)
def test_rover_failure_injection_slips_a_wheel(rover):
    """``failure_injection`` on a robot: a slipping wheel (MOTOR WRONG) is taken (inject
    raises otherwise) and the robot still gets where it is sent, a metre away."""
    async def script():
        from mavsdk_grpc.failure import FailureType, FailureUnit

        await settle(rover)
        await rover.drone.param.set_param_int("SYS_FAILURE_EN", 1)
        await rover.drone.failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.WRONG, 1)
        await rover.drone.action.arm()
        await goto(rover, -1.0, 0.0, 40.0)
    rover.run(script())


# --- the native 4.x API -----------------------------------------------------------------


class Native:
    """The native ``mavsdk.asyncio`` API connected to one quadrotor process (its event loop,
    its plugins), for the behaviours this wave added."""

    def __init__(self) -> None:
        self.fleet = Fleet(one_vehicle_spec("quad", speedup=SPEEDUP["quad"]), ready_timeout_s=60.0)
        self.vehicle = self.fleet.start().vehicles[0]
        self.loop = asyncio.new_event_loop()
        self.run(self._connect(), 30.0)

    async def _connect(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

        self.mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await self.mavsdk.__aenter__()
        await self.mavsdk.add_any_connection(self.vehicle.api_url)
        system = self.system = await self.mavsdk.first_autopilot(10.0)
        assert system is not None, "no autopilot heard within 10 s"
        self.action, self.telemetry = ActionAsync(system), TelemetryAsync(system)
        self.offboard, self.param = OffboardAsync(system), ParamAsync(system)
        await until(self.telemetry.health_all_ok, bool, 15.0, "health_all_ok")
        self.home = await until(self.telemetry.home, lambda h: h.latitude_deg != 0, 5.0, "home")

    def run(self, coro, timeout_s: float = 60.0):
        return self.loop.run_until_complete(asyncio.wait_for(coro, timeout_s))

    def close(self) -> None:
        self.run(self.mavsdk.__aexit__(None, None, None), 10.0)
        self.loop.close()
        self.fleet.stop()


@pytest.fixture(scope="module")
def native():
    pytest.importorskip("mavsdk.asyncio")
    connection = Native()
    yield connection
    connection.close()


async def native_take_off(n: Native) -> None:
    if await n.telemetry.in_air():
        await n.action.land()
        await until(n.telemetry.armed, lambda a: not a, 40.0, "landed and disarmed")
    await n.action.set_takeoff_altitude(1.0)
    await n.action.arm()
    await n.action.takeoff()
    await until(n.telemetry.position_velocity_ned,
               lambda pv: abs(pv.position.down_m + 1.0) < 0.05 and abs(pv.velocity.down_m_s) < 0.05, 20.0, "1 m up")


@pytest.mark.timeout(90)
def test_native_do_orbit(native):
    """``do_orbit`` in the native API: the circle is flown at its radius."""
    async def script():
        from types import SimpleNamespace

        from mavsdk.asyncio.plugins.action import OrbitYawBehavior

        await native_take_off(native)
        lat, lon = offset(native.home.latitude_deg, native.home.longitude_deg, 2.0, 0.0)
        center = SimpleNamespace(latitude_deg=lat, longitude_deg=lon)
        await native.action.do_orbit(1.5, 1.0, OrbitYawBehavior.HOLD_FRONT_TANGENT_TO_CIRCLE, lat, lon,
                                     native.home.absolute_altitude_m + 1.0)
        radii = []

        def on_circle(p) -> bool:
            radii.append(apart_m(p, center))
            return len(radii) > 30 and all(abs(r - 1.5) < 0.1 for r in radii[-10:])
        await until(native.telemetry.position, on_circle, 30.0, "on the circle")
    native.run(script())


@pytest.mark.timeout(90)
def test_native_offboard_attitude(native):
    """``offboard_attitude`` in the native API: roll right at a little above hover thrust."""
    async def script():
        from mavsdk.asyncio.plugins.offboard import Attitude

        await native_take_off(native)
        start = (await native.telemetry.position_velocity_ned()).position
        await native.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.58))
        await native.offboard.start()
        await native.offboard.set_attitude(Attitude(10.0, 0.0, 0.0, 0.59))
        await until(native.telemetry.position_velocity_ned, lambda pv: pv.position.east_m - start.east_m > 0.5,
                   10.0, "moving east")
        await native.offboard.stop()
    native.run(script())


@pytest.mark.timeout(90)
def test_native_failure_injection_weak_motor(native):
    """``failure_injection`` in the native API, with a weak motor: the ISMC holds the quad."""
    async def script():
        from mavsdk.asyncio.plugins.failure import FailureAsync, FailureType, FailureUnit

        await native_take_off(native)
        await native.param.set_param_int("SYS_FAILURE_EN", 1)
        # MAVSDK 4's native failure plugin reads SYS_FAILURE_EN once, when it is made (a
        # plugin made before the parameter was set answers DISABLED without asking)
        failure = FailureAsync(native.system)
        await until(lambda: native.param.get_param_int("SYS_FAILURE_EN"), lambda v: v == 1, 5.0, "enabled")
        before = (await native.telemetry.position_velocity_ned()).position
        await failure.inject(FailureUnit.SYSTEM_MOTOR, FailureType.WRONG, 2)
        await asyncio.sleep(1.5)  # 9 s simulated
        after = (await native.telemetry.position_velocity_ned()).position
        assert math.hypot(after.north_m - before.north_m, after.east_m - before.east_m) < 0.05
        assert await native.telemetry.in_air()
        await native.param.set_param_int("SYS_FAILURE_EN", 0)
    native.run(script())
