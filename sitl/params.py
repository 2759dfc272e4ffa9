"""A vehicle's parameters: definitions, the MAVLink parameter encoding, persistence.

Parameters follow the MAVLink parameter protocol as PX4 speaks it: names of at most 16
characters, REAL32 or INT32 values, and INT32 values carried *bytewise* in the float of
PARAM_VALUE / PARAM_SET (the four bytes of the int reinterpreted as a float, see
:mod:`mission.wire.param_encoding`), which is what MAVSDK and QGroundControl expect from a PX4
autopilot. Values persist in a state
folder as JSON written atomically (a temporary file, then a rename), so a vehicle killed
mid-write reloads either the old or the new set.
"""

from __future__ import annotations

import json
import math
import os
import struct
import tempfile
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from mission.dialect import concord as common
from mission.wire.param_encoding import PARAM_NAME_CHARS, param_bytes, param_from_bytes

REAL32 = common.MAV_PARAM_TYPE_REAL32
INT32 = common.MAV_PARAM_TYPE_INT32


class ParamError(ValueError):
    """A parameter that does not exist, or a value it cannot take."""


@dataclass(frozen=True)
class ParamDef:
    """One parameter: its MAVLink name and type, default, range and meaning (with units)."""

    name: str
    default: float
    kind: int = REAL32  #: REAL32 or INT32
    minimum: float = -math.inf
    maximum: float = math.inf
    description: str = ""

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= PARAM_NAME_CHARS or not self.name.isascii():
            raise ValueError(f"parameter names are 1–{PARAM_NAME_CHARS} ASCII characters: {self.name!r}")
        if self.kind not in (REAL32, INT32):
            raise ValueError("parameter kind is REAL32 or INT32")
        self.check(self.default)

    def check(self, value: float) -> float:
        """``value`` as this parameter stores it, or ParamError if it cannot take it."""
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise ParamError(f"{self.name}: expected a finite number, got {value!r}")
        if self.kind == INT32:
            if value != int(value) or not -(2**31) <= value < 2**31:
                raise ParamError(f"{self.name}: expected a 32-bit integer, got {value!r}")
            value = int(value)
        elif abs(value) > _REAL32_MAX:
            raise ParamError(f"{self.name}: {value!r} is beyond a 32-bit float's ±{_REAL32_MAX:.7g}")
        else:
            value = _real32(value)  # as REAL32 holds it; so are the bounds, 0.3 ≤ 0.3 in float32
        if not _real32(self.minimum) <= value <= _real32(self.maximum):
            raise ParamError(f"{self.name}: {value!r} is outside [{self.minimum:g}, {self.maximum:g}]")
        return value


_REAL32_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]  #: the largest finite float32


def _real32(value: float) -> float:
    """``value`` rounded to the nearest float32 (infinities stay)."""
    return value if math.isinf(value) else struct.unpack("<f", struct.pack("<f", float(value)))[0]


class ParamStore:
    """The parameters of one vehicle, in a fixed order (PARAM_VALUE's param_index).

    ``state_dir`` (optional) is where they persist: ``params.json`` is read when the
    store is made and rewritten atomically after every accepted change. A file that does
    not parse or holds a value its parameter refuses (NaN, a string, out of range, a
    directory in its place) is never taken in part: it is renamed
    ``params.json.corrupt-<UTC time>`` and the store starts on the defaults. A name it
    does not know (a parameter of another version) is skipped. Either way
    :attr:`load_problems` says what and why, never fatal.
    """

    FILE = "params.json"

    def __init__(self, definitions: Iterable[ParamDef], state_dir: str | os.PathLike | None = None) -> None:
        self.definitions = {d.name: d for d in definitions}
        self.order = list(self.definitions)
        self.values = {name: d.check(d.default) for name, d in self.definitions.items()}
        self.path = Path(state_dir) / self.FILE if state_dir is not None else None
        self.load_problems: list[str] = []
        if self.path is not None and self.path.exists():
            self._load(self.path)

    def _load(self, path: Path) -> None:
        try:
            saved = json.loads(path.read_bytes())
            if not isinstance(saved, dict):
                raise ValueError("not a JSON object")
            loaded = {}
            for name, value in saved.items():
                if name not in self.definitions:
                    self.load_problems.append(f"{path}: no parameter {name!r}: skipped")
                    continue
                try:
                    loaded[name] = self.definitions[name].check(value)
                except ParamError as error:
                    raise ValueError(error) from None
        except (OSError, ValueError) as error:  # UnicodeDecodeError is a ValueError too
            self._set_aside(path, error)
            return
        self.values.update(loaded)

    def _set_aside(self, path: Path, why: Exception) -> None:
        """Rename the unusable file out of the way (kept for a look) and say so."""
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        aside = path.with_name(f"{self.FILE}.corrupt-{stamp}")
        try:
            os.replace(path, aside)
            where = f"renamed {aside.name}"
        except OSError as error:
            where = f"could not be renamed ({error.strerror or error})"
        detail = why.strerror if isinstance(why, OSError) and why.strerror else str(why)
        self.load_problems.append(f"{path}: unusable ({detail}): {where}; starting on the defaults")

    def _definition(self, name: str) -> ParamDef:
        if name not in self.definitions:
            raise ParamError(f"no parameter {name!r}")
        return self.definitions[name]

    def __len__(self) -> int:
        return len(self.order)

    def get(self, name: str) -> float:
        """The value of ``name`` (ParamError if there is no such parameter)."""
        self._definition(name)
        return self.values[name]

    def index(self, name: str) -> int:
        """param_index of ``name``."""
        self._definition(name)
        return self.order.index(name)

    def name_at(self, index: int) -> str:
        """The name at param_index ``index`` (ParamError when out of range)."""
        if not 0 <= index < len(self.order):
            raise ParamError(f"no parameter at index {index}")
        return self.order[index]

    def set(self, name: str, value: float) -> float:
        """Set and persist ``name``; returns the stored value. Nothing changes on ParamError."""
        stored = self._definition(name).check(value)
        values = {**self.values, name: stored}
        self._save(values)
        self.values = values
        return stored

    def set_carried(self, name: str, raw: bytes) -> float:
        """Set ``name`` from the four bytes of a PARAM_SET's param_value (INT32 bytewise)."""
        return self.set(name, param_from_bytes(raw, self._definition(name).kind))

    def carried(self, name: str) -> tuple[bytes, int]:
        """(param_value's four bytes, param_type) for PARAM_VALUE."""
        d = self._definition(name)
        return param_bytes(self.values[name], d.kind), d.kind

    def _save(self, values: dict[str, float]) -> None:
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".params-", dir=self.path.parent)
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(values, f, indent=1, sort_keys=True)
            # No fsync: the rename alone is atomic for a process killed at any point (kill -9),
            # which is what a vehicle must survive; an fsync would stall the control loop ≈ 1 ms
            # per PARAM_SET, and a power cut is not a simulated vehicle's concern.
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
