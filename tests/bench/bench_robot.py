"""Benchmark: simulated seconds per wall second of Qbot fleets (prints numbers).

    .venv/bin/python tests/bench/bench_robot.py

Every scheme of :mod:`sitl.rotate_run` drives one robot and then 1000 robots (batched),
control and kinematics at 50 Hz with the bumpers on. The robots are spread over a
60 m × 60 m arena and get a fresh target 0.5–1.5 m away every 2 s, so they turn, run
and seldom touch. A last line runs 100 robots that all drive to one point, where the
bumpers do most of the work. The machine is noisy: compare ratios within one run.
"""

from __future__ import annotations

import time

import numpy as np

from sitl.robot import simulate
from sitl.rotate_run import (
    FirstOrderRotateRun,
    LqrRotateRun,
    RotateCompensateRun,
    RotateMoveStop,
    SecondOrderRotateRun,
)

PERIOD_S = 2.0


def scattered(n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` poses on a jittered grid over 60 m × 60 m (no two robots overlap)."""
    side = int(np.ceil(np.sqrt(n)))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), axis=-1).reshape(-1, 2)[:n]
    xy = (grid + 0.5) * 60.0 / side - 30.0 + rng.uniform(-0.3, 0.3, (n, 2))
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])


def feed(controller, t_s: float, pose: np.ndarray, rng: np.random.Generator) -> None:
    """One update of every robot towards a random nearby point, as its scheme takes it."""
    n = len(pose)
    angle = rng.uniform(-np.pi, np.pi, n)
    offset = rng.uniform(0.5, 1.5, n)[:, None] * np.column_stack([np.cos(angle), np.sin(angle)])
    target = pose[:, :2] + offset
    if isinstance(controller, FirstOrderRotateRun | LqrRotateRun):
        controller.update(t_s, t_s + PERIOD_S, pose, target)
    elif isinstance(controller, SecondOrderRotateRun):
        controller.update(t_s, t_s + PERIOD_S, pose, offset / PERIOD_S)
    elif isinstance(controller, RotateCompensateRun):
        controller.update(t_s, pose, offset / PERIOD_S)
    else:
        controller.update(t_s, pose, target)


def run(
    controller, pose: np.ndarray, duration_s: float, rng: np.random.Generator, crowd: bool = False
) -> float:
    """Wall seconds to simulate ``duration_s``."""
    start = time.perf_counter()
    for k in range(int(duration_s / PERIOD_S)):
        t_s = k * PERIOD_S
        if crowd:
            controller.update(t_s, pose, np.zeros((len(pose), 2)))
        else:
            feed(controller, t_s, pose, rng)
        *_, last = simulate(controller, pose, t_s, t_s + PERIOD_S)
        pose = last.pose
    return time.perf_counter() - start


def main() -> None:
    schemes = (FirstOrderRotateRun, SecondOrderRotateRun, RotateCompensateRun, LqrRotateRun, RotateMoveStop)
    print(f"{'scheme':24} {'robots':>7} {'simulated s':>12} {'wall s':>8} {'× real time':>12}")
    for scheme in schemes:
        for n, duration in ((1, 200.0), (1000, 20.0)):
            rng = np.random.default_rng(0)
            wall = run(scheme(n), scattered(n, rng), duration, rng)
            print(f"{scheme.__name__:24} {n:7d} {duration:12.0f} {wall:8.2f} {duration / wall:12.1f}")
    rng = np.random.default_rng(0)
    angle, radius = rng.uniform(-np.pi, np.pi, 100), rng.uniform(2.0, 4.0, 100)
    pose = np.column_stack([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(-np.pi, np.pi, 100)])
    wall = run(RotateMoveStop(100), pose, 40.0, rng, crowd=True)
    print(f"{'RotateMoveStop, crowd':24} {100:7d} {40.0:12.0f} {wall:8.2f} {40.0 / wall:12.1f}")


if __name__ == "__main__":
    main()
