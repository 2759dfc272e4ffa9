"""The messages of ``run.mcap``, as JSON-ready objects: Foxglove's well-known schemas
(``foxglove.PoseInFrame``, ``foxglove.SceneUpdate``, ``foxglove.Log``, their published JSON
schemas shipped in ``schemas/``) for what Foxglove draws, and Concord's own for the rest.

Pure: every builder takes its times and values as arguments. A value that is not known
(NaN in the recorder's rows) is JSON ``null``; JSON has no NaN.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from functools import cache
from importlib import resources

from mission.frames import quaternion

ARENA_FRAME = "arena"  #: the frame_id of every pose and line: the arena's ENU frame (docs/frames.md)

DECIMALS = 5  #: places kept of a position (m), velocity (m/s) or angle (rad)
QUATERNION_DECIMALS = 6  #: places kept of a quaternion's components (about 2 µrad)
#: Foxglove's log levels (foxglove.LogLevel) for the levels of the station's event log
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}

_NUMBER = {"type": ["number", "null"]}

#: Concord's own schemas (JSON Schema, as Foxglove reads a JSON channel's schema)
CONCORD_SCHEMAS: dict[str, dict] = {
    "concord.VehicleState": {
        "title": "concord.VehicleState",
        "description": "What the ground station's telemetry held of one vehicle at one record step: "
                       "arena ENU (m, m/s), angles FLU in ENU (rad), wheel speeds (m/s), PWM duty (%)",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "mission time, s"},
            "id": {"type": "integer", "description": "the agent id"},
            "kind": {"type": "string", "enum": ["quad", "rover"]},
            **{name: _NUMBER for name in ("x", "y", "z", "vx", "vy", "yaw", "roll", "pitch", "roll_ref", "pitch_ref",
                                          "wheel_left", "wheel_right")},
            "duty": {"type": "array", "items": _NUMBER, "description": "the four motors' PWM duty, %"},
        },
        "required": ["t", "id", "kind", "x", "y", "z", "yaw"],
    },
    "concord.Setpoint": {
        "title": "concord.Setpoint",
        "description": "Where a vehicle's own controller heads (its CONCORD_STATUS target), arena ENU, m",
        "type": "object",
        "properties": {"t": {"type": "number"}, "id": {"type": "integer"}, "k": {"type": "integer"},
                       "state": {"type": "string"}, "target_x": _NUMBER, "target_y": _NUMBER},
        "required": ["t", "id", "k", "state", "target_x", "target_y"],
    },
    "concord.Round": {
        "title": "concord.Round",
        "description": "One round k the coordinator broadcast: t_k, the period, the graph's index, the common "
                       "values and the protocol's own record, the sampled states of the agents taking part",
        "type": "object",
        "properties": {"k": {"type": "integer"}, "t_s": {"type": "number"}, "period_s": {"type": "number"},
                       "graph": {"type": "integer"}, "agents": {"type": "array", "items": {"type": "integer"}},
                       "edges": {"type": "array", "description": "[from, to]: `to` hears `from` in G(t_k)",
                                 "items": {"type": "array", "items": {"type": "integer"}}}},
        "required": ["k", "t_s"],
    },
    "concord.MissionState": {
        "title": "concord.MissionState",
        "description": "The mission entered `state` at the session's simulated time `session_s`, mission time "
                       "`t_s` (null before the start): what maps the file's log times to mission time",
        "type": "object",
        "properties": {"session_s": {"type": "number"}, "t_s": _NUMBER, "state": {"type": "string"}},
        "required": ["session_s", "t_s", "state"],
    },
    "concord.NetworkEvent": {
        "title": "concord.NetworkEvent",
        "description": "An asynchronous protocol's network (Ch. 4): a broadcast, a delivery or a loss",
        "type": "object",
        "properties": {"t_s": {"type": "number"}},
        "required": ["t_s"],
    },
}


@cache
def schema(name: str) -> dict:
    """The JSON Schema of ``name``: Foxglove's published one for ``foxglove.*``, else Concord's."""
    if name in CONCORD_SCHEMAS:
        return CONCORD_SCHEMAS[name]
    text = resources.files("gcs.record").joinpath("schemas", f"{name}.json").read_text(encoding="utf-8")
    loaded: dict = json.loads(text)
    return loaded


def stamp(t_s: float) -> dict[str, int]:
    """A Foxglove time {sec, nsec} of ``t_s`` simulated seconds (not below 0)."""
    ns = nanoseconds(t_s)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def nanoseconds(t_s: float) -> int:
    """``t_s`` seconds as whole nanoseconds, not below 0 (an MCAP log time)."""
    return max(0, int(round(t_s * 1e9)))


def number(v: float) -> float | None:
    """A float for JSON to :data:`DECIMALS` places (10 µm, 10 µrad: below what OptiTrack and the
    IMU resolve, and digits beyond compress badly); None (null) where it is not finite."""
    v = float(v)
    return round(v, DECIMALS) if math.isfinite(v) else None


def pose(t_s: float, x: float, y: float, z: float, roll: float, pitch: float, yaw: float) -> dict:
    """A ``foxglove.PoseInFrame`` in the arena frame (to :data:`DECIMALS` places); an angle or
    height not known counts as 0."""
    w, qx, qy, qz = quaternion(*(a if math.isfinite(a) else 0.0 for a in (roll, pitch, yaw)))
    return {"timestamp": stamp(t_s), "frame_id": ARENA_FRAME,
            "pose": {"position": {"x": round(float(x), DECIMALS), "y": round(float(y), DECIMALS),
                                  "z": round(float(z), DECIMALS) if math.isfinite(z) else 0.0},
                     "orientation": {"x": round(qx, QUATERNION_DECIMALS), "y": round(qy, QUATERNION_DECIMALS),
                                     "z": round(qz, QUATERNION_DECIMALS), "w": round(w, QUATERNION_DECIMALS)}}}


def lines(t_s: float, entity: str, segments: Iterable[tuple[Sequence[float], Sequence[float]]],
          rgba: tuple[float, float, float, float] = (0.2, 0.6, 1.0, 0.8), thickness_m: float = 0.02) -> dict:
    """A ``foxglove.SceneUpdate`` replacing entity ``entity`` with one LINE_LIST of ``segments``
    ((x, y, z) from, (x, y, z) to), arena frame."""
    points = [{"x": float(p[0]), "y": float(p[1]), "z": float(p[2])} for seg in segments for p in seg]
    r, g, b, a = rgba
    line = {"type": 2, "pose": _IDENTITY, "thickness": thickness_m, "scale_invariant": False, "points": points,
            "color": {"r": r, "g": g, "b": b, "a": a}, "colors": [], "indices": []}
    entity_record = {"timestamp": stamp(t_s), "frame_id": ARENA_FRAME, "id": entity, "lifetime": {"sec": 0, "nsec": 0},
                     "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [],
                     "cylinders": [], "lines": [line], "triangles": [], "texts": [], "models": []}
    return {"deletions": [], "entities": [entity_record]}


_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def log(t_s: float, level: str, text: str, name: str = "concord") -> dict:
    """A ``foxglove.Log`` line (``level`` as the event log has it: info, warning, error)."""
    return {"timestamp": stamp(t_s), "level": LOG_LEVELS.get(level, 0), "message": str(text), "name": name,
            "file": "", "line": 0}


def encode(message: dict) -> bytes:
    """A message as its channel carries it: compact JSON, UTF-8 (NaN refused: use :func:`number`)."""
    return json.dumps(message, separators=(",", ":"), allow_nan=False).encode("utf-8")
