"""The mode contract (sitl/modes/base.py): every mode stands on it alone."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np

from mission.wire.modes import Mode
from sitl.autopilot import Autopilot
from sitl.modes import MODES, FlightMode

MODES_DIR = Path(__file__).resolve().parents[1] / "sitl" / "modes"


def test_every_mode_is_flown_by_exactly_one_registered_class():
    flown = [m for cls in MODES for m in cls.modes]
    assert sorted(flown, key=str) == sorted(Mode, key=str)
    assert len(flown) == len(set(flown))


def test_no_mode_reaches_into_anything_private_or_imports_the_autopilot():
    """Only ``self._…`` is a mode's own; any other ``x._y`` is somebody else's privates."""
    for path in MODES_DIR.glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__"):
                assert isinstance(node.value, ast.Name) and node.value.id in ("self", "cls"), \
                    f"{path.name}:{node.lineno}: {ast.unparse(node)}"
            if isinstance(node, ast.ImportFrom):
                assert node.module not in ("sitl.autopilot", "sitl.vehicle", "sitl.vehicle_quad",
                                           "sitl.vehicle_rover", "sitl.face"), \
                    f"{path.name} imports {node.module}"


class Hover(FlightMode):
    """A mode written against the contract alone: climb 1 m above where it was entered."""

    modes = (Mode.HOLD,)

    def start(self, t_s: float, mode: Mode) -> None:
        here = self.host.position_enu_m
        self.guidance.fly(here + np.array([0.0, 0.0, 1.0]))


def test_a_mode_registered_in_place_of_another_flies_through_the_contract(monkeypatch):
    monkeypatch.setattr("sitl.autopilot.MODES", tuple(c for c in MODES if Mode.HOLD not in c.modes) + (Hover,))
    ap = Autopilot("quad")
    assert isinstance(ap.modes[Mode.HOLD], Hover)
    assert ap.set_mode(0.0, Mode.TAKEOFF).accepted is False  # not armed
    assert ap.arm(0.0).accepted
    t = 0.0
    while t < 8.0:
        t += ap.dt_s
        ap.tick(t)
    assert ap.mode is Mode.HOLD and ap.position_enu_m[2] > 0.8
