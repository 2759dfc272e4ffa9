"""A minimal client of the Foxglove WebSocket protocol, as Foxglove itself connects: the
subprotocol handshake, the server's ``advertise`` of channels, a ``subscribe`` to each, and
the binary message-data frames (opcode 1, subscription id, receive time, payload). On
tornado's WebSocket client (tornado comes with dask.distributed)."""

from __future__ import annotations

import asyncio
import json
import struct
import time

from tornado.httpclient import HTTPRequest
from tornado.websocket import websocket_connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


async def _collect(url: str, until: float, wanted: set[str]) -> tuple[dict[str, list], dict]:
    conn = await websocket_connect(HTTPRequest(url), subprotocols=SUBPROTOCOLS)
    channels: dict[int, dict] = {}
    by_subscription: dict[int, str] = {}
    got: dict[str, list] = {}
    info: dict = {}
    while time.monotonic() < until and not wanted <= {t for t, rows in got.items() if rows}:
        try:
            frame = await asyncio.wait_for(conn.read_message(), timeout=max(0.05, until - time.monotonic()))
        except TimeoutError:
            break
        if frame is None:
            info["closed"] = f"by the server: {conn.close_code} {conn.close_reason}"
            break
        if isinstance(frame, str):
            op = json.loads(frame)
            if op.get("op") == "serverInfo":
                info = op
            elif op.get("op") == "advertise":
                fresh = []
                for channel in op["channels"]:
                    channels[channel["id"]] = channel
                    sub = len(by_subscription) + 1
                    by_subscription[sub] = channel["topic"]
                    fresh.append({"id": sub, "channelId": channel["id"]})
                await conn.write_message(json.dumps({"op": "subscribe", "subscriptions": fresh}))
        elif frame[0] == MESSAGE_DATA:
            sub, _ = struct.unpack_from("<IQ", frame, 1)
            got.setdefault(by_subscription[sub], []).append(json.loads(frame[13:]))
    conn.close()
    info["channels"] = list(channels.values())
    return got, info


def collect(url: str, seconds: float, wanted: set[str] = frozenset()) -> tuple[dict[str, list], dict]:
    """Each topic's messages (decoded JSON) received within ``seconds`` (or once every topic
    of ``wanted`` has one), and the server's info with its advertised channels."""
    return asyncio.run(_collect(url, time.monotonic() + seconds, set(wanted)))
