"""A sweep's cache: each run's outcome in ``DIR/cache/<key>.json``, keyed by its mission.

The key is the SHA-256 of the run's complete mission in a canonical form (every field
of the validated :class:`~mission.files.missionfile.Mission` but the file it came from, as
sorted JSON with floats written to round-trip; the protocol by its name, its parameters
and, for one that is not built in, the SHA-256 of its code files) together
with the model and :data:`FORMAT`. A run is a function of its mission and model, so an
interrupted or repeated sweep runs only what has no entry yet, and editing one's own
protocol's file runs everything again. A cache belongs to one version of Concord's
simulators: after changing them, sweep into a fresh DIR or delete ``DIR/cache``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from concord.sweep.compute import Outcome
from mission.command_line import Record
from mission.files.missionfile import Mission
from mission.protocols import Protocol, code_files

#: The version of a cache entry's layout and meaning; a new one gives every run a new key.
FORMAT = 3  #: 2: outcomes carry protocol_agreement and physical_rendezvous; 3: protocols are plug-ins


def _plain(value: Any) -> Any:  # Any: anything a mission holds in, JSON data out
    """``value`` as JSON-ready data: dataclasses as dicts, arrays and tuples as lists."""
    if dataclasses.is_dataclass(value):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _protocol(protocol: Protocol) -> Record:
    """A protocol as plain data: its name, its parameters and, unless built in, its code."""
    data = {"name": protocol.name, **_plain(protocol)}
    files = code_files(type(protocol))
    if files:
        code = hashlib.sha256()
        for file in files:
            code.update(Path(file).read_bytes())
        data["code"] = code.hexdigest()
    return data


def canonical(mission: Mission) -> Record:
    """The mission as plain data that equal missions share: all but ``source``."""
    data = _plain(mission)
    data["protocol"] = _protocol(mission.protocol)
    del data["source"]
    return data


def key_of(model: str, mission: Record, format: int = FORMAT) -> str:
    """The key of a model and a mission's :func:`canonical` data: a SHA-256 hex digest."""
    text = json.dumps({"format": format, "model": model, "mission": mission}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def run_key(mission: Mission, model: str) -> str:
    """The cache key of running ``mission`` on ``model``."""
    return key_of(model, canonical(mission))


class Cache:
    """The outcomes in ``folder``, one JSON file per key, each written whole or not at all."""

    def __init__(self, folder: Path) -> None:
        self.folder = Path(folder)

    def path(self, key: str) -> Path:
        """Where the entry of ``key`` lives."""
        return self.folder / f"{key}.json"

    def get(self, key: str) -> Outcome | None:
        """The outcome cached under ``key``; ``None`` if there is none (or it is unreadable)."""
        try:
            entry = json.loads(self.path(key).read_text())
            return entry["outcome"]
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def put(self, key: str, mission: Mission, model: str, outcome: Outcome) -> None:
        """Store ``outcome`` under ``key``, with the mission and model it is the outcome of."""
        self.folder.mkdir(parents=True, exist_ok=True)
        entry = {"format": FORMAT, "model": model, "mission": canonical(mission), "outcome": outcome}
        fd, tmp = tempfile.mkstemp(dir=self.folder, prefix=".", suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(entry, f, sort_keys=True)
            os.replace(tmp, self.path(key))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def keys(self) -> list[str]:
        """Every key with an entry."""
        return sorted(p.stem for p in self.folder.glob("*.json"))

    def damaged(self) -> list[str]:
        """The keys whose entry cannot be read, or is not the outcome of its own mission and
        model (an intact cache has none)."""
        bad = []
        for key in self.keys():
            try:
                entry = json.loads(self.path(key).read_text())
                stale = key_of(entry["model"], entry["mission"], entry["format"]) != key
                if stale or "reached" not in entry["outcome"]:
                    bad.append(key)
            except (OSError, ValueError, KeyError, TypeError):
                bad.append(key)
        return bad
