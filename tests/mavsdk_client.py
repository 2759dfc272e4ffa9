"""What the MAVSDK test modules share: geometry near home and bounded waits on telemetry
(the native API's, read by calling; the classic API's, streams)."""

from __future__ import annotations

import asyncio
import math
import socket

M_PER_DEG_LAT = 111_320.0  #: metres per degree of latitude (and of longitude at the equator)


def free_tcp_port() -> int:
    """A TCP port for a mavsdk_server's gRPC (the kernel picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def offset(lat: float, lon: float, north_m: float, east_m: float) -> tuple[float, float]:
    """The point ``north_m``, ``east_m`` from (lat, lon), degrees."""
    return (lat + north_m / M_PER_DEG_LAT,
            lon + east_m / (M_PER_DEG_LAT * math.cos(math.radians(lat))))


def distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Horizontal distance between two nearby points, m."""
    north = (lat2 - lat1) * M_PER_DEG_LAT
    east = (lon2 - lon1) * M_PER_DEG_LAT * math.cos(math.radians(lat1))
    return math.hypot(north, east)


def apart_m(a, b) -> float:
    """:func:`distance_m` of two objects with ``latitude_deg`` and ``longitude_deg``."""
    return distance_m(a.latitude_deg, a.longitude_deg, b.latitude_deg, b.longitude_deg)


async def until(get, ok, timeout_s: float, what: str, period_s: float = 0.05):
    """The first ``await get()`` that is ``ok``, polled every ``period_s`` (native API)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    value = None
    while True:
        value = await get()
        if ok(value):
            return value
        if loop.time() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}; last value {value!r}")
        await asyncio.sleep(period_s)


async def first(stream, ok=lambda value: True, timeout_s: float = 10.0, what: str = "a value"):
    """The first value of the telemetry ``stream`` (a method) that is ``ok`` (classic API)."""
    async def wait():
        async for value in stream():
            if ok(value):
                return value
    try:
        return await asyncio.wait_for(wait(), timeout_s)
    except TimeoutError:
        raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}") from None
