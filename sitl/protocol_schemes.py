"""The Rotate&Run scheme that executes a protocol on robots, and what of its motion it is handed.

A protocol names its scheme (:attr:`mission.protocols.base.Protocol.robot_scheme`); one
choice shared by the in-process fleet (:mod:`sitl.batched`, all robots at once) and the
vehicle's side of a consensus mission (:mod:`sitl.consensus`, one robot):

=====================  =========================================  ==============================
scheme                 class                                      handed of the round's motion
=====================  =========================================  ==============================
rotate-run             Rotate&Run, Algorithm 3.1                  where it ends, x̂_i(t_{k+1}) (3.3)
rotate-run-velocity    Rotate&Run, Algorithm 3.2                  its end velocity v̂_i(t_{k+1}) (3.9)
rotate-compensate-run  Rotate&Compensate&Run, Algorithm 4.1       its velocity u_i (4.2), (4.7)
lqr-rotate-run         LQR-based Rotate&Run, Algorithm 5.1        where it ends, x̄_i(t_k) (5.18)
rotate-move-stop       rotate–move–stop, Section 6.3.2            where it ends, x̄_i(t_k) (6.6)
=====================  =========================================  ==============================

Kept apart from :mod:`sitl.consensus` so that the fleet does not import the MAVLink dialect.
"""

from __future__ import annotations

import numpy as np

from mission.protocols.parts import Motion
from mission.vocabulary import RobotScheme
from sitl.rotate_run import (
    FirstOrderRotateRun,
    LqrRotateRun,
    RotateCompensateRun,
    RotateMoveStop,
    RotateRun,
    RotateRunConfig,
    SecondOrderRotateRun,
)

#: α of Algorithm 4.1's compensation window; the thesis does not fix it, 1 is ours.
COMPENSATION_ALPHA = 1.0


def robot_scheme(scheme: RobotScheme, n_robots: int, config: RotateRunConfig) -> RotateRun:
    """The Rotate&Run ``scheme`` for ``n_robots``."""
    if scheme == RobotScheme.ROTATE_RUN:
        return FirstOrderRotateRun(n_robots, config)
    if scheme == RobotScheme.ROTATE_RUN_VELOCITY:
        return SecondOrderRotateRun(n_robots, config)
    if scheme == RobotScheme.ROTATE_COMPENSATE_RUN:
        return RotateCompensateRun(n_robots, COMPENSATION_ALPHA, config)
    if scheme == RobotScheme.LQR_ROTATE_RUN:
        return LqrRotateRun(n_robots, config)
    return RotateMoveStop(n_robots, config)


def plan_robots(
    scheme: RotateRun,
    takes: str,
    t_k: float,
    t_next: float | None,
    pose: np.ndarray,
    motion: Motion,
    which: np.ndarray | None = None,
) -> None:
    """Hand every robot's part of ``motion`` (rows of (N, 2)) to ``scheme`` at ``t_k``:
    what its :attr:`RobotScheme.takes <mission.vocabulary.RobotScheme.takes>` names.

    ``t_next`` is t_{k+1}, when the plan ends (None: until the next plan, for
    Rotate&Compensate&Run, which runs until its next update; rotate–move–stop stops at
    its target). ``pose`` is (N, 3); ``which`` picks the robots whose plans change (None: all).
    """
    if takes == "velocity":
        command = motion.v0
    else:
        period = (t_next - t_k) if t_next is not None else 0.0
        command = motion.end_velocity(period) if takes == "end_velocity" else motion.target(period)
    if isinstance(scheme, (RotateCompensateRun, RotateMoveStop)):
        scheme.update(t_k, pose, command, which=which)
    else:  # the schemes that plan to t_{k+1}
        assert isinstance(scheme, (FirstOrderRotateRun, SecondOrderRotateRun, LqrRotateRun)) and t_next is not None
        scheme.update(t_k, t_next, pose, command, which=which)
