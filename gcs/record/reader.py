"""Reading ``run.mcap`` back (:mod:`gcs.record.writer`), whole or as far as it goes.

The file is read record by record from its start (not through its summary), so a file
whose run was killed, or that was cut short, gives every message up to its last whole
chunk and says it is partial; a file that is not MCAP at all is a :class:`McapError`.
"""

from __future__ import annotations

import json
import os
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


class McapError(Exception):
    """The file is not a readable MCAP file (one line: what is wrong)."""


@dataclass
class McapContent:
    """What a ``run.mcap`` holds: each topic's messages as (log time s, decoded JSON) in
    file order, the metadata records (name → {key: text}), and whether the file was whole."""

    topics: dict[str, list[tuple[float, Any]]] = field(default_factory=lambda: defaultdict(list))
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)  #: topic → schema name
    complete: bool = False  #: the file ended with its footer
    problem: str | None = None  #: why it is partial (cut short, a record that does not decode)
    undecodable: int = 0  #: messages whose data is not JSON (skipped)

    def messages(self, prefix: str) -> list[tuple[str, float, Any]]:
        """(topic, log time s, message) of every topic that starts with ``prefix``."""
        return [(topic, t, m) for topic, rows in self.topics.items() if topic.startswith(prefix) for t, m in rows]

    def meta_json(self, name: str, key: str = "json") -> Any:
        """The JSON value under ``key`` of metadata record ``name`` (None if it is not there or not JSON)."""
        text = self.metadata.get(name, {}).get(key)
        if text is None:
            return None
        try:
            return json.loads(text)
        except ValueError:
            return None


def read_mcap(path: str | os.PathLike) -> McapContent:
    """The content of the MCAP file at ``path`` (see the module docstring)."""
    from mcap.exceptions import McapError as LibraryError
    from mcap.records import Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    out = McapContent()
    channels: dict[int, str] = {}
    schema_names: dict[int, str] = {}
    try:
        with open(path, "rb") as f:
            if f.read(8) != b"\x89MCAP0\r\n":
                raise McapError(f"{path}: not an MCAP file (it does not start with MCAP's magic bytes)")
            f.seek(0)
            try:
                for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                    if isinstance(record, Schema):
                        schema_names[record.id] = record.name
                    elif isinstance(record, Channel):
                        channels[record.id] = record.topic
                        out.schemas[record.topic] = schema_names.get(record.schema_id, "")
                    elif isinstance(record, Message):
                        topic = channels.get(record.channel_id)
                        try:
                            decoded = json.loads(record.data)
                        except ValueError:
                            out.undecodable += 1
                            continue
                        if topic is not None:
                            out.topics[topic].append((record.log_time / 1e9, decoded))
                    elif isinstance(record, Metadata):
                        out.metadata[record.name] = dict(record.metadata)
                    elif isinstance(record, Footer):
                        out.complete = True
            except Exception as error:  # cut short, or corrupt: whatever the decoders raise, what came before stands
                what = "cut short" if isinstance(error, LibraryError) and "EndOfFile" in type(error).__name__ else (
                    f"{type(error).__name__}: {error}")
                out.problem = f"the file is {what}" if what == "cut short" else f"a record does not decode ({what})"
    except OSError as error:
        raise McapError(f"{path}: cannot be read: {error.strerror or error}") from None
    out.complete = out.complete and out.problem is None
    if not out.complete and out.problem is None:
        out.problem = "the file ends before its footer (the run did not close it)"
    return out
