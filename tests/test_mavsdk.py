"""Issue 4 acceptance: MAVSDK-Python scripts fly real ``concord sitl`` processes on loopback.

Three scripts, each against its own vehicle process on free ports (``sitl_vehicle``):

- the native ``mavsdk.asyncio`` API (MAVSDK-Python 4.x) flies a quadrotor through health,
  home, takeoff altitude, arm, takeoff, goto, a four-item mission, offboard, return, land;
- the same script without the takeoff drives a ground robot;
- the classic ``System()`` API of the ``mavsdk-grpc`` package (its own ``mavsdk_server``)
  connects, arms, takes off, flies a mission and returns a quadrotor.

Sim time drives the vehicles' timeouts while MAVSDK's heartbeats come at 1 Hz wall time,
so the GCS-link failsafe and the no-takeoff auto-disarm are pushed out of the way with
parameters (``tests.sitl_process.TEST_PARAMS``). Every wait is bounded, and each test has
a hard ``pytest.mark.timeout``.
"""

from __future__ import annotations

import asyncio
import math

import pytest

pytest.importorskip("mavsdk.asyncio")  # the native API of MAVSDK-Python 4.x

from tests.mavsdk_client import distance_m, first, free_tcp_port, offset, until  # noqa: E402
from tests.sitl_process import clock_modes, sitl_vehicle  # noqa: E402, F401  (a fixture)

#: simulated seconds per wall second, per kind (the robot's 50 Hz loop is cheap)
SPEEDUP = {"quad": 4.0, "rover": 5.0}
async def follow_mission(mission, timeout_s: float) -> list[tuple[int, int]]:
    seen: list[tuple[int, int]] = []

    async def watch():
        async for progress in mission.subscribe_mission_progress():
            seen.append((progress.current, progress.total))
            if progress.current == progress.total and await mission.is_mission_finished():
                return

    try:
        await asyncio.wait_for(watch(), timeout_s)
    except TimeoutError:
        raise AssertionError(f"mission not finished after {timeout_s:g} s; progress {seen}") from None
    return seen


# --- the native mavsdk.asyncio script --------------------------------------------------


async def fly_native(url: str, kind: str) -> None:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
    from mavsdk.asyncio.plugins.param import ParamAsync
    from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

    quad = kind == "quad"
    alt = 1.0 if quad else 0.0
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(10.0)
        assert system is not None, "no autopilot heard within 10 s"
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        mission, offboard, param = MissionAsync(system), OffboardAsync(system), ParamAsync(system)

        # health and home
        await until(telemetry.health_all_ok, bool, 10.0, "health_all_ok")
        home = await until(telemetry.home, lambda h: math.isfinite(h.latitude_deg) and h.latitude_deg != 0,
                           5.0, "a home position")
        here = await telemetry.position()
        assert distance_m(home.latitude_deg, home.longitude_deg, here.latitude_deg, here.longitude_deg) < 0.2
        assert await telemetry.armed() is False

        # takeoff altitude (quad), arm
        if quad:
            await action.set_takeoff_altitude(1.0)
            assert await action.get_takeoff_altitude() == pytest.approx(1.0)
            assert await param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(1.0)
        await action.arm()
        await until(telemetry.armed, bool, 3.0, "armed")

        # take off to 1 m (quad)
        if quad:
            await action.takeoff()
            await until(telemetry.in_air, bool, 5.0, "in_air")
            await until(telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 10.0, "Hold after the takeoff")
            p = await telemetry.position()
            assert p.relative_altitude_m == pytest.approx(1.0, abs=0.15)

        # goto_location a few metres away
        home_amsl = home.absolute_altitude_m
        lat, lon = offset(home.latitude_deg, home.longitude_deg, 2.0, 1.0)
        await action.goto_location(lat, lon, home_amsl + alt, 180.0)  # and face south
        await until(telemetry.position,
                    lambda p: distance_m(p.latitude_deg, p.longitude_deg, lat, lon) < 0.3,
                    15.0, "the goto target (2 m N, 1 m E)", period_s=0.1)
        p = await telemetry.position()
        if quad:
            assert p.relative_altitude_m == pytest.approx(alt, abs=0.2)
            await until(telemetry.heading, lambda h: abs(h.heading_deg - 180.0) < 5.0, 5.0, "heading 180°")
        pv = await telemetry.position_velocity_ned()
        assert pv.position.north_m == pytest.approx(2.0, abs=0.3)
        assert pv.position.east_m == pytest.approx(1.0, abs=0.3)

        # a four-item mission, followed to finished
        corners = [(3.0, 1.0), (3.0, 2.5), (1.5, 2.5), (1.5, 1.0)]
        items = []
        for i, (north, east) in enumerate(corners):
            ilat, ilon = offset(home.latitude_deg, home.longitude_deg, north, east)
            items.append(MissionItem(latitude_deg=ilat, longitude_deg=ilon, relative_altitude_m=alt,
                                     speed_m_s=(1.0 if quad else 0.4) if i == 0 else float("nan"),
                                     is_fly_through=True, acceptance_radius_m=0.3,
                                     vehicle_action=MissionItem.VehicleAction.NONE))
        await mission.set_return_to_launch_after_mission(False)
        await mission.upload_mission(MissionPlan(items))
        await mission.start_mission()
        seen = await follow_mission(mission, 40.0)
        currents = [current for current, _ in seen]
        assert seen[-1] == (4, 4) and all(total == 4 for _, total in seen), seen
        assert currents == sorted(currents) and len(set(currents)) >= 3, f"no progress item by item: {seen}"
        last = items[-1]
        p = await telemetry.position()
        assert distance_m(p.latitude_deg, p.longitude_deg, last.latitude_deg, last.longitude_deg) < 0.5
        assert p.relative_altitude_m == pytest.approx(alt, abs=0.2)
        # the same with return-to-launch appended, as MAVSDK's mission example does: taken
        await mission.set_return_to_launch_after_mission(True)
        await mission.upload_mission(MissionPlan(items))

        # offboard position setpoints move it
        target = PositionNedYaw(0.5, -1.0, -alt, 0.0)
        await offboard.set_position_ned(target)
        await offboard.start()
        assert await offboard.is_active()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.OFFBOARD, 3.0, "Offboard mode")
        await until(telemetry.position_velocity_ned,
                    lambda pv: math.hypot(pv.position.north_m - 0.5, pv.position.east_m + 1.0) < 0.3,
                    20.0, "the offboard setpoint (0.5 N, -1 E)", period_s=0.1)
        await offboard.stop()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.HOLD, 3.0, "Hold after offboard")

        # return to launch, land, disarmed
        await action.return_to_launch()
        await until(telemetry.flight_mode, lambda m: m == FlightMode.RETURN_TO_LAUNCH, 3.0, "Return mode")
        await until(telemetry.position,
                    lambda p: distance_m(p.latitude_deg, p.longitude_deg, home.latitude_deg, home.longitude_deg) < 0.1,
                    20.0, "home", period_s=0.1)
        if await telemetry.armed():
            await action.land()
        await until(telemetry.armed, lambda a: a is False, 20.0, "disarmed after landing", period_s=0.1)
        assert await telemetry.in_air() is False
        p = await telemetry.position()
        assert p.relative_altitude_m == pytest.approx(0.0, abs=0.1)
        assert distance_m(p.latitude_deg, p.longitude_deg, home.latitude_deg, home.longitude_deg) < 0.15


#: the native quad's whole script runs in both clock modes always; the others in one (clock_modes)
LOCKSTEP = pytest.mark.parametrize("lockstep", [False, True], ids=["free-running", "lockstep"])


@pytest.mark.timeout(90)
@LOCKSTEP
def test_mavsdk_native_quad_flies_the_whole_script(sitl_vehicle, lockstep):
    v = sitl_vehicle("quad", speedup=SPEEDUP["quad"], lockstep=lockstep)
    asyncio.run(asyncio.wait_for(fly_native(v.api_url, "quad"), 80.0))


@pytest.mark.timeout(90)
@clock_modes("lockstep")
def test_mavsdk_native_rover_drives_the_whole_script(sitl_vehicle, lockstep):
    v = sitl_vehicle("rover", speedup=SPEEDUP["rover"], lockstep=lockstep)
    asyncio.run(asyncio.wait_for(fly_native(v.api_url, "rover"), 80.0))


# --- the classic System() API of mavsdk-grpc -------------------------------------------


async def fly_classic(url: str, grpc_port: int) -> None:
    from mavsdk_grpc import System
    from mavsdk_grpc.mission import MissionItem, MissionPlan

    drone = System(port=grpc_port)
    try:
        await drone.connect(system_address=url)

        async def connected():
            async for state in drone.core.connection_state():
                if state.is_connected:
                    return

        await asyncio.wait_for(connected(), 15.0)

        await first(drone.telemetry.health_all_ok, bool, 10.0, "health_all_ok")
        home = await first(drone.telemetry.home, lambda h: h.latitude_deg != 0, 5.0, "home")

        await drone.action.set_takeoff_altitude(1.0)
        await drone.action.arm()
        await first(drone.telemetry.armed, bool, 3.0, "armed")
        await drone.action.takeoff()
        await first(drone.telemetry.position, lambda p: abs(p.relative_altitude_m - 1.0) < 0.1, 10.0, "1 m up")
        assert await first(drone.telemetry.in_air, lambda a: True, 2.0, "in_air")

        items = []
        for north, east in [(1.5, 0.0), (1.5, 1.5), (0.0, 1.5), (0.5, 0.5)]:
            lat, lon = offset(home.latitude_deg, home.longitude_deg, north, east)
            items.append(MissionItem(lat, lon, 1.0, float("nan"), True, float("nan"), float("nan"),
                                     MissionItem.CameraAction.NONE, float("nan"), float("nan"), 0.3,
                                     float("nan"), float("nan"), MissionItem.VehicleAction.NONE))
        await drone.mission.set_return_to_launch_after_mission(False)
        await drone.mission.upload_mission(MissionPlan(items))
        await drone.mission.start_mission()
        seen = []

        def finished(progress):
            seen.append((progress.current, progress.total))
            return progress.current == progress.total == 4

        await first(drone.mission.mission_progress, finished, 30.0, "the mission's end")
        assert len(set(seen)) >= 3, f"no progress item by item: {seen}"
        assert await drone.mission.is_mission_finished()
        p = await first(drone.telemetry.position, lambda p: True, 2.0, "a position")
        assert distance_m(p.latitude_deg, p.longitude_deg, items[-1].latitude_deg, items[-1].longitude_deg) < 0.5

        await drone.action.return_to_launch()
        await first(drone.telemetry.armed, lambda a: not a, 30.0, "disarmed at home after the return")
        p = await first(drone.telemetry.position, lambda p: True, 2.0, "a position")
        assert distance_m(p.latitude_deg, p.longitude_deg, home.latitude_deg, home.longitude_deg) < 0.15
        assert p.relative_altitude_m == pytest.approx(0.0, abs=0.1)
        assert not await first(drone.telemetry.in_air, lambda a: True, 2.0, "in_air")
    finally:
        drone._stop_mavsdk_server()


@pytest.mark.timeout(90)
@pytest.mark.filterwarnings("ignore:path is deprecated:DeprecationWarning")  # mavsdk_grpc's own
@clock_modes("free-running")
def test_mavsdk_classic_system_api_flies_a_quad(sitl_vehicle, lockstep):
    pytest.importorskip("mavsdk_grpc")
    v = sitl_vehicle("quad", speedup=SPEEDUP["quad"], lockstep=lockstep)
    asyncio.run(asyncio.wait_for(fly_classic(v.api_url, free_tcp_port()), 80.0))
