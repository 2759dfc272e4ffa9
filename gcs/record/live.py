"""``concord up --foxglove``: the running mission served over the Foxglove WebSocket protocol
(the ``foxglove-sdk`` package's server), the same topics and messages as ``run.mcap``
(:mod:`gcs.record.writer`), so Foxglove shows live what it later opens from the file.

Loopback by default (``127.0.0.1:8765``, Foxglove's own default port); another address is
the operator's choice. Its own :class:`foxglove.Context`, so nothing else in the process
logs into it.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

from gcs.record import messages

if TYPE_CHECKING:
    from foxglove import WebSocketServer

DEFAULT_ADDRESS = ("127.0.0.1", 8765)  #: where ``--foxglove`` without a value listens


class LiveError(Exception):
    """The server could not be started (one line: why)."""


def parse_address(text: str) -> tuple[str, int]:
    """``--foxglove``'s ``[HOST:]PORT`` (or ``HOST:PORT``) as (host, port); ValueError with the reason."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_ADDRESS[0], text
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"expected [HOST:]PORT, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"port {port} is not 0-65535")
    return host or DEFAULT_ADDRESS[0], port


class LiveServer:
    """A Foxglove WebSocket server on ``host``:``port`` (0: a free port) carrying
    :meth:`write`'s messages; :attr:`port` is the port it listens on. The ``topics`` given
    ({topic: schema name}) are advertised from the start: a client that connects while a
    channel is being made may have its subscription to it refused by the SDK."""

    def __init__(self, host: str, port: int, topics: dict[str, str] | None = None, name: str = "concord") -> None:
        import foxglove

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        for topic, schema_name in (topics or {}).items():
            self.declare(topic, schema_name)
        self._server: WebSocketServer | None
        try:
            self._server = foxglove.start_server(name=name, host=host, port=port, context=self._context)
        except Exception as error:  # the SDK raises its own errors for a port in use or a bad host
            raise LiveError(f"cannot serve Foxglove on {host}:{port}: {error}") from None
        self.host, self.port = host, self._server.port
        self.messages = 0  #: messages sent to the server (it passes them to whoever is connected)

    @property
    def writing(self) -> bool:
        """The server is up."""
        return self._server is not None

    @property
    def url(self) -> str:
        """``ws://host:port``, what Foxglove's "Open connection" takes."""
        return f"ws://{self.host}:{self.port}"

    def declare(self, topic: str, schema_name: str) -> Any:
        """``topic``'s channel, advertised now: made before a client connects, so that no
        client subscribes while it is being made (the SDK may refuse that subscription)."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._foxglove.Schema(name=schema_name, encoding="jsonschema",
                                           data=json.dumps(messages.schema(schema_name)).encode("utf-8"))
            channel = self._channels[topic] = self._foxglove.Channel(
                topic, schema=schema, message_encoding="json", context=self._context)
        return channel

    def write(self, topic: str, schema_name: str, t_s: float, message: dict) -> None:
        """One message on ``topic`` at simulated time ``t_s``."""
        if self._server is None:
            return
        self.declare(topic, schema_name).log(messages.encode(message), log_time=messages.nanoseconds(t_s))
        self.messages += 1

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """Metadata is the file's alone (the protocol carries none)."""

    def close(self) -> None:
        """Stop the server (safe to call twice)."""
        if self._server is not None:
            self._server.stop()
            self._server = None


class Tee:
    """Writes to every one of ``sinks`` (a :class:`gcs.record.writer.RunMcap`, a :class:`LiveServer`)."""

    def __init__(self, *sinks: Any) -> None:
        self.sinks = [s for s in sinks if s is not None]

    @property
    def writing(self) -> bool:
        """Some sink still takes messages."""
        return any(s.writing for s in self.sinks)

    def declare(self, topic: str, schema_name: str) -> None:
        """``topic``'s channel in every sink."""
        for sink in self.sinks:
            sink.declare(topic, schema_name)

    def write(self, topic: str, schema_name: str, t_s: float, message: dict) -> None:
        """One message to every sink."""
        for sink in self.sinks:
            sink.write(topic, schema_name, t_s, message)

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record to every sink."""
        for sink in self.sinks:
            sink.metadata(name, values)
