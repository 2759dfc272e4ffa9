"""Fly a QGroundControl plan: MAVSDK-Python (the native 4.x API) against a Concord quadrotor.

    .venv/bin/concord sitl quad
    .venv/bin/python examples/mission_from_plan.py examples/square.plan

It imports the plan's mission (``square.plan``: take off to 1 m at home, three corners
of a 2 m square, return to launch; its points are around Concord's default home, PX4
SITL's), uploads it, arms, starts it and prints each item as it is reached, then waits
for the landing's disarm. Exit 0 when the mission is done, 1 on a timeout.
"""

from __future__ import annotations

import argparse
import asyncio

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def until(read, ok, timeout_s: float, what: str):
    """Poll ``read()`` until ``ok`` of its value; TimeoutError naming ``what`` after ``timeout_s``."""
    async def wait():
        while not ok(value := await read()):
            await asyncio.sleep(0.1)
        return value
    try:
        return await asyncio.wait_for(wait(), timeout_s)
    except TimeoutError:
        raise TimeoutError(f"no {what} within {timeout_s:g} s") from None


async def fly(url: str, plan: str) -> None:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(20.0)
        if system is None:
            raise TimeoutError(f"no autopilot on {url} within 20 s")
        action, mission, telemetry = ActionAsync(system), MissionRawAsync(system), TelemetryAsync(system)
        await until(telemetry.health_all_ok, bool, 20.0, "health")
        imported = await mission.import_qgroundcontrol_mission(plan)
        await mission.upload_mission(imported.mission_items)
        print(f"uploaded {len(imported.mission_items)} items from {plan}")
        await action.arm()
        await mission.start_mission()
        print("armed; mission started")
        reached = -1
        while not await mission.is_mission_finished():
            progress = await until(mission.mission_progress, lambda p, after=reached: p.current > after, 120.0,
                                   "progress")
            reached = progress.current
            print(f"item {progress.current} of {progress.total}")
        await until(telemetry.armed, lambda armed: not armed, 120.0, "disarm after the return")
        print("mission done, landed and disarmed")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("plan", help="a QGroundControl .plan file")
    parser.add_argument("--url", default="udpin://127.0.0.1:14540", help="MAVSDK connection (default: PX4's API port)")
    args = parser.parse_args()
    try:
        asyncio.run(fly(args.url, args.plan))
    except TimeoutError as error:
        print(f"gave up: {error}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
