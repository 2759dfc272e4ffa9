"""``run.mcap``: the run as the tools robotics people use read it (Foxglove, PlotJuggler,
the ``mcap`` library), written as the run goes.

Topics (JSON encoding; :mod:`gcs.record.messages` has the schemas):

- ``/vehicle/<id>/pose`` (``foxglove.PoseInFrame``): each vehicle in the arena frame, at
  every record step (:data:`mission.maths.ideal.RECORD_STEP_S` of mission time);
- ``/vehicle/<id>/state`` (``concord.VehicleState``): the same step's telemetry (velocity,
  attitude and its reference, wheel speeds or PWM duties) and its mission time ``t``;
- ``/vehicle/<id>/setpoint`` (``concord.Setpoint``): where its controller heads, when that changes;
- ``/coordinator/rounds`` (``concord.Round``): every round k the coordinator broadcast;
- ``/topology`` (``foxglove.SceneUpdate``): each round's graph G(t_k) as lines between neighbours;
- ``/network/events`` (``concord.NetworkEvent``): Ch. 4's broadcasts and deliveries;
- ``/coordinator/state`` (``concord.MissionState``): each change of the mission's state, with
  the session time and mission time it happened at;
- ``/log`` (``foxglove.Log``): the station's event log (failures, losses, the verdict), named
  ``vehicle <id>`` when about one vehicle, else ``concord``.

Log and publish times are the session's simulated seconds (the station's ``now``: the
timeline of the tlog and events.log, 0 when the session began), as nanoseconds. The
mission, its conditions and the run's facts are metadata records. Chunks are zstd-compressed
and finished at least every :data:`CHUNK_EVERY_S` of simulated time, so a run that is
killed leaves a file readable up to its last finished chunk. A write that fails (a full
disk) is counted, never raised, and ends the file's writing (:attr:`RunMcap.errors`).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from gcs.record import messages
from mission.command_line import json_ready, json_text

MCAP_NAME = "run.mcap"
CHUNK_EVERY_S = 5.0  #: simulated seconds between finished chunks at most
CHUNK_BYTES = 1 << 20  #: a chunk is finished once it holds this many bytes (before compression)
PROFILE = "concord"  #: the MCAP header's profile


class Sink(Protocol):
    """Where a run's messages go: :class:`RunMcap`, or the live server (:mod:`gcs.record.live`)."""

    @property
    def writing(self) -> bool:
        """Whether it still takes messages."""
        ...

    def declare(self, topic: str, schema_name: str) -> None:
        """``topic`` will carry ``schema_name``'s messages (its channel is made now)."""

    def write(self, topic: str, schema_name: str, t_s: float, message: dict) -> None:
        """One message on ``topic`` at simulated time ``t_s``."""

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record ``name``."""


class RunMcap:
    """The ``run.mcap`` of one run folder (see the module docstring)."""

    def __init__(self, path: str | os.PathLike) -> None:
        from mcap.writer import CompressionType, IndexType, Writer

        self.path = Path(path)
        self._file: BinaryIO | None = open(self.path, "wb")  # noqa: SIM115 (closed by close())
        # No message indexes: the writer keeps one offset per channel per chunk until the end
        # (6 MB a simulated minute at 1000 vehicles, 3000 channels); readers, Foxglove's too,
        # find a time through the chunk indexes and read the chunk.
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD,
                              index_types=IndexType.ALL & ~IndexType.MESSAGE)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._last_flush_s = 0.0
        self.messages = 0  #: messages written
        self.errors = 0  #: writes that failed (counted; the first ends the file's writing)
        self.first_error: str | None = None
        self._guard(lambda: self._writer.start(profile=PROFILE, library="concord"))

    @property
    def writing(self) -> bool:
        """Open and no write has failed."""
        return self._file is not None and not self.errors

    def _guard(self, write: Any) -> None:
        if not self.writing:
            return
        try:
            write()
        except (OSError, ValueError) as error:
            self._failed(error)

    def _failed(self, error: Exception) -> None:
        self.errors += 1
        self.first_error = f"{type(error).__name__}: {error}"

    def _channel(self, topic: str, schema_name: str) -> int:
        """The id of ``topic``'s channel (registered, with its schema, on first use)."""
        channel = self._channels.get(topic)
        if channel is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                data = json.dumps(messages.schema(schema_name)).encode("utf-8")
                sid = self._schemas[schema_name] = self._writer.register_schema(schema_name, "jsonschema", data)
            channel = self._channels[topic] = self._writer.register_channel(topic, "json", sid)
        return channel

    def declare(self, topic: str, schema_name: str) -> None:
        """Register ``topic``'s channel now (a reader then lists it before its first message)."""
        self._guard(lambda: self._channel(topic, schema_name))

    def write(self, topic: str, schema_name: str, t_s: float, message: dict) -> None:
        """One message on ``topic`` at simulated time ``t_s`` (called for every pose and state:
        no closure a message, unlike the rarer records that go through ``_guard``)."""
        if not self.writing:
            return
        ns = messages.nanoseconds(t_s)
        try:
            self._writer.add_message(self._channel(topic, schema_name), ns, messages.encode(message), ns)
            self.messages += 1
            if t_s - self._last_flush_s >= CHUNK_EVERY_S:
                self._last_flush_s = t_s
                self._writer.flush()
        except (OSError, ValueError) as error:
            self._failed(error)

    def metadata(self, name: str, values: dict[str, Any]) -> None:
        """A metadata record ``name``: each value as text (JSON where it is not text)."""
        text = {k: v if isinstance(v, str) else json_text(json_ready(v)) for k, v in values.items()}
        self._guard(lambda: self._writer.add_metadata(name, text))

    def close(self) -> None:
        """Write the summary and close the file (safe to call twice)."""
        if self._file is None:
            return
        self._guard(self._writer.finish)
        try:
            self._file.close()
        except OSError as error:
            self.errors += 1
            self.first_error = self.first_error or f"{type(error).__name__}: {error}"
        self._file = None
