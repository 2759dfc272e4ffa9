"""The recorded summaries of every example (tests/data/before-protocols) and the comparison
that holds a new summary to one of them, to rounding."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

BEFORE = Path(__file__).parent / "data" / "before-protocols"  #: simulate --json at 84425d1, before the move
#: the examples test_up flies with concord up and holds to their recorded vehicles' summaries
HELD_BY_UP = ("ch3-second-order", "ch4-event-triggered", "ch5-lqr")


def recorded(name: str, model: str) -> dict[str, Any]:
    """Example ``name``'s recorded summary on ``model`` (``ideal``, ``vehicles`` or ``batched``)."""
    return json.loads((BEFORE / f"{name}.json").read_text())[model]


def same(new: object, old: object, path: str = "") -> list[str]:
    """Where two summaries differ beyond rounding (relative 1e-9): the paths, with both values."""
    if isinstance(old, dict) and isinstance(new, dict):
        return [d for k in sorted(set(old) | set(new))
                for d in (same(new[k], old[k], f"{path}.{k}") if k in old and k in new else [f"{path}.{k}: only one"])]
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for n, (a, b) in enumerate(zip(new, old)) for d in same(a, b, f"{path}[{n}]")]
    if isinstance(old, float) and isinstance(new, (int, float)) and not isinstance(new, bool):
        return [] if math.isclose(new, old, rel_tol=1e-9, abs_tol=1e-12) else [f"{path}: {new!r} vs {old!r}"]
    return [] if new == old else [f"{path}: {new!r} vs {old!r}"]
