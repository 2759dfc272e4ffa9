"""Missions made for tests: large fleets that no example holds."""

from __future__ import annotations

import math

SPACING_M = 0.8  #: at least this far apart along the circle: robots (0.34 m across) that do not yet touch


def ring_mission(n: int, *, first_id: int = 1, duration_s: float = 8.0, name: str = "ring") -> str:
    """A first-order sampled consensus mission (Ch. 3) of ``n`` robots on a circle (apart), each
    sampling its successor (a directed ring: a spanning tree at every instant), agent ids
    ``first_id`` … ``first_id + n - 1``, as TOML."""
    lines = [f'name = "{name}-{n}"', 'protocol = "sampled-first-order"', f"duration_s = {duration_s}", "seed = 1",
             "tolerance_m = 0.05", ""]
    for i in range(n):
        angle, radius = 2 * math.pi * i / n, max(1.4, n * SPACING_M / (2 * math.pi)) + 0.1 * (i % 3)
        lines += ["[[agents]]", f"id = {first_id + i}", 'kind = "rover"', f"x = {radius * math.cos(angle):.3f}",
                  f"y = {radius * math.sin(angle):.3f}", ""]
    edges = ", ".join(f"[{first_id + i}, {first_id + (i + 1) % n}]" for i in range(n))
    lines += ["[sampling]", "h_s = 0.5", "multiples = [2]", "rotate_speed_mps = 0.4", 'beta = "auto"', "",
              "[topology]", 'schedule = "random"', "switch_every = 1", "", "[[topology.graphs]]", f"edges = [{edges}]"]
    return "\n".join(lines) + "\n"
