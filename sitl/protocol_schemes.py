"""Which Rotate&Run scheme executes which consensus protocol on a robot, and how the
protocol's output is handed to it.

One choice, shared by the in-process fleet (:mod:`sitl.batched`, all robots at once) and
the vehicle's side of a consensus mission (:mod:`sitl.consensus`, one robot):

========================  =========================================  ==================
protocol                  scheme                                     it is handed
========================  =========================================  ==================
sampled-first-order       Rotate&Run, Algorithm 3.1                  x̂_i(t_{k+1}) (3.3)
sampled-second-order      Rotate&Run, Algorithm 3.2                  v̂_i(t_{k+1}) (3.9)
event-triggered           Rotate&Compensate&Run, Algorithm 4.1       u_i (4.2), (4.7)
heterogeneous-lqr         LQR-based Rotate&Run, Algorithm 5.1        x̄_i(t_k) (5.18)
heterogeneous-ismc        rotate–move–stop, Section 6.3.2            x̄_i(t_k) (6.6)
========================  =========================================  ==================

Kept apart from :mod:`sitl.consensus` so that the fleet does not import the MAVLink
dialect.
"""

from __future__ import annotations

import numpy as np

from mission.vocabulary import Protocol
from sitl.robot import (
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


def robot_scheme(protocol: str, n_robots: int, config: RotateRunConfig) -> RotateRun:
    """The Rotate&Run scheme that executes ``protocol`` (a mission file's name) on ``n_robots``."""
    if protocol == Protocol.SAMPLED_FIRST_ORDER:
        return FirstOrderRotateRun(n_robots, config)
    if protocol == Protocol.SAMPLED_SECOND_ORDER:
        return SecondOrderRotateRun(n_robots, config)
    if protocol == Protocol.EVENT_TRIGGERED:
        return RotateCompensateRun(n_robots, COMPENSATION_ALPHA, config)
    if protocol == Protocol.HETEROGENEOUS_LQR:
        return LqrRotateRun(n_robots, config)
    if protocol == Protocol.HETEROGENEOUS_ISMC:
        return RotateMoveStop(n_robots, config)
    raise ValueError(f"no robot scheme for protocol {protocol!r}")


def plan_robots(
    scheme: RotateRun,
    t_k: float,
    t_next: float | None,
    pose: np.ndarray,
    command: np.ndarray,
    which: np.ndarray | None = None,
) -> None:
    """Hand the protocol's output ``command`` (N, 2) for every robot to ``scheme`` at ``t_k``.

    ``command`` is what the table in the module docstring says for the scheme's protocol;
    ``t_next`` is t_{k+1}, when the plan ends (unused by Rotate&Compensate&Run, which runs
    until its next update, and by rotate–move–stop, which stops at its target). ``pose``
    is (N, 3); ``which`` picks the robots whose plans change (None: all).
    """
    if isinstance(scheme, RotateCompensateRun):
        scheme.update(t_k, pose, command, which=which)
    elif isinstance(scheme, RotateMoveStop):
        scheme.update(t_k, pose, command, which=which)
    elif isinstance(scheme, LqrRotateRun):
        scheme.update(t_k, t_next, pose, command, which=which)
    elif isinstance(scheme, (FirstOrderRotateRun, SecondOrderRotateRun)):
        scheme.update(t_k, t_next, pose, command, which=which)
    else:
        raise TypeError(f"{type(scheme).__name__} executes no consensus protocol")
