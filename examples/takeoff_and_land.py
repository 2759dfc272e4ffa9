"""Take off, hover, land: MAVSDK-Python (the native 4.x API) against a Concord quadrotor.

    .venv/bin/concord sitl quad                      # in one terminal: a PX4-like quad
    .venv/bin/python examples/takeoff_and_land.py    # in another

It connects as MAVSDK connects to a PX4 SITL (the API link, UDP 14540), waits until the
vehicle is healthy and has a home, arms, takes off to 1 m, hovers, lands and waits for
the disarm. Each step prints one line; exit 0 when it has landed, 1 on a timeout.
"""

from __future__ import annotations

import argparse
import asyncio

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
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


async def fly(url: str, hover_s: float) -> None:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(20.0)
        if system is None:
            raise TimeoutError(f"no autopilot on {url} within 20 s")
        action, telemetry = ActionAsync(system), TelemetryAsync(system)
        print("connected; waiting for health and home")
        await until(telemetry.health_all_ok, bool, 20.0, "health")
        await action.set_takeoff_altitude(1.0)
        await action.arm()
        print("armed; taking off")
        await action.takeoff()
        await until(telemetry.position, lambda p: p.relative_altitude_m > 0.9, 30.0, "altitude of 1 m")
        print(f"hovering at 1 m for {hover_s:g} s")
        await asyncio.sleep(hover_s)
        await action.land()
        print("landing")
        await until(telemetry.armed, lambda armed: not armed, 60.0, "disarm after the landing")
        print("landed and disarmed")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--url", default="udpin://127.0.0.1:14540", help="MAVSDK connection (default: PX4's API port)")
    parser.add_argument("--hover-s", type=float, default=3.0, help="wall seconds to hover (default 3)")
    args = parser.parse_args()
    try:
        asyncio.run(fly(args.url, args.hover_s))
    except TimeoutError as error:
        print(f"gave up: {error}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
