"""Chapters 5 and 6: dwell-time consensus of a heterogeneous fleet.

At every interaction instant t_k, a dwell time apart, each agent heads for the plain
average of its own and its neighbours' sampled positions (5.18), (6.6) with its own
controller: robots by the LQR-based Rotate&Run (Algorithm 5.1) under Chapter 5's law,
or rotate–move–stop under Chapter 6's; quadrotors fly there, by LQR (5.19) or by the
ISMC of Chapter 6. The dwell-time math is in :mod:`~mission.protocols.heterogeneous.dwell`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from scipy.linalg import expm

from mission.files import bounds as B
from mission.maths.conditions import Condition, spanning_tree_always
from mission.maths.ideal import IdealRun, Recorder, initial_positions
from mission.maths.linear_agents import AxisModel, Qbot, axis_models
from mission.maths.rounds import Rounds
from mission.protocols.base import SynchronousProtocol
from mission.protocols.heterogeneous import conditions as C
from mission.protocols.heterogeneous.dwell import fleet_dwell_bound, neighbour_averages
from mission.protocols.parts import ROTATE_SPEED_DOC, Motion, Tick, number
from mission.vocabulary import Controller, Kind, RobotScheme

if TYPE_CHECKING:
    from mission.files.missionfile import Mission
    from mission.maths.graphs import Graph


@dataclass(frozen=True)
class _Averaging(SynchronousProtocol):
    """Every dwell time, each agent to the average of itself and its neighbours (5.18), (6.6)."""

    table: ClassVar[str] = "dwell"

    period_s: float = number(B.PERIOD, "dwell time between interaction instants", symbol="τ_d")
    rotate_speed_mps: float | None = number(B.ROTATE_SPEED, ROTATE_SPEED_DOC, symbol="v̄", auto=True)

    @property
    def longest_period_s(self) -> float:
        return self.period_s

    def tick(self, k: int, graph: Graph, rng: np.random.Generator, previous: Tick | None) -> Tick:
        """Every round lasts the dwell time; no common values (the average counts neighbours)."""
        return Tick(self.period_s)

    @classmethod
    def step(cls, z: np.ndarray, graph: Graph, p: np.ndarray, common: tuple[float, ...], period_s: float) -> Motion:
        """x̄_i(t_k) = (x̃_i + Σ_{j∈N_i} x̃_j) / (d_i + 1) (5.18), (6.6): each agent goes there."""
        return Motion.go_to(neighbour_averages(graph, z))


@dataclass(frozen=True)
class LqrAveraging(_Averaging):
    """Dwell-time averaging (5.18) with every agent under its LQR law (5.19), Algorithm 5.1 on robots."""

    name: ClassVar[str] = "heterogeneous-lqr"
    robot_scheme: ClassVar[RobotScheme] = RobotScheme.LQR_ROTATE_RUN
    controller: ClassVar[Controller] = Controller.LQR

    def conditions(self, mission: Mission) -> list[Condition]:
        schedule = mission.schedule()
        return [spanning_tree_always(schedule, "Theorem 5.1"), C.initial_dwell_bound(mission, schedule)]

    def ideal(self, mission: Mission) -> IdealRun:
        """The linear models (5.17) under their LQR laws, exact by matrix exponential (5.20),
        with T_k of (5.32) evaluated at every t_k (``dwell_bound_s``)."""
        period = self.period_s
        x = initial_positions(mission)
        models = [axis_models(a.kind) for a in mission.agents]
        states = [[np.eye(m.order)[0] * x[n, ax] for ax, m in enumerate(pair)] for n, pair in enumerate(models)]
        rotation = (Qbot().max_rotation_time_s(self.rotate_speed())
                    if any(a.kind == Kind.ROVER for a in mission.agents) else 0.0)
        offsets = Recorder.offsets(period)
        propagators: dict[int, tuple[np.ndarray, np.ndarray]] = {}

        def propagator(model: AxisModel) -> tuple[np.ndarray, np.ndarray]:
            """e^{Â δ} for one recording step δ and e^{Â T} for the whole dwell T (5.20)."""
            if id(model) not in propagators:
                delta = offsets[1] if len(offsets) > 1 else period
                propagators[id(model)] = (expm(model.closed_loop * delta), expm(model.closed_loop * period))
            return propagators[id(model)]

        rec, samples, bounds = Recorder(), [], []
        rounds = Rounds(mission)
        t = 0.0
        while t < mission.duration_s - 1e-9:
            r = rounds.next(t)
            graph = r.graph
            targets = neighbour_averages(graph, x)
            sample = r.record(mission.ids, x)
            bound = fleet_dwell_bound(graph, models, x, states, rotation)
            bounds.append(bound)
            sample["dwell_bound_s"] = bound
            track = np.empty((len(offsets), len(models), 2))
            for n, pair in enumerate(models):
                for ax, model in enumerate(pair):
                    step, whole = propagator(model)
                    goal = np.zeros(model.order)
                    goal[0] = targets[n, ax]
                    err = states[n][ax] - goal
                    for j in range(len(offsets)):
                        track[j, n, ax] = goal[0] + err[0]
                        err = step @ err
                    states[n][ax] = goal + whole @ (states[n][ax] - goal)
                    x[n, ax] = states[n][ax][0]
            rec.add(t, offsets, track)
            samples.append(sample)
            t += period
        times, positions = rec.finish(t, x)
        run = IdealRun(mission, times, positions, samples, broadcasts={i: len(samples) for i in mission.ids})
        if bounds:
            run.extra["dwell_bound_max_s"] = max(bounds)
            run.extra["dwell_bound_held"] = bool(period >= max(bounds))
        return run


@dataclass(frozen=True)
class IsmcAveraging(_Averaging):
    """Dwell-time averaging (6.6) with the ISMC quadrotor (6.3), rotate–move–stop on robots.

    Its ideal agents reach their targets by t_{k+1} (Theorem 6.1), drawn moving straight."""

    name: ClassVar[str] = "heterogeneous-ismc"
    robot_scheme: ClassVar[RobotScheme] = RobotScheme.ROTATE_MOVE_STOP
    controller: ClassVar[Controller] = Controller.ISMC
    safety_height_m: ClassVar[float] = 0.3  #: Section 6.4.2

    def conditions(self, mission: Mission) -> list[Condition]:
        schedule = mission.schedule()
        return [spanning_tree_always(schedule, "Theorem 6.1"), C.robots_reach_targets(mission, schedule)]
