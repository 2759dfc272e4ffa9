"""One vehicle's side of a consensus mission: set-up, start, pause, end, status, and what
the vehicle is to do; the protocols' parts are :mod:`sitl.consensus.rounds` and
:mod:`sitl.consensus.event` (the flow is in :mod:`sitl.consensus`)."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import TYPE_CHECKING, cast

import numpy as np

from mission import protocols
from mission.dialect import concord as M
from mission.dialect.consensus import (
    BROADCAST,
    DELIVERY,
    ConsensusMessageError,
    MissionEnd,
    MissionSetup,
    StateVector,
    Status,
    decode,
)
from mission.vocabulary import Kind
from sitl.autopilot_types import Drive, DriveScheme, FlyTo, Onboard, Stand
from sitl.consensus.common import ABORTED, DONE, EPS_S, IDLE, LIVE, PAUSED, READY, RUNNING, STATE_NAMES, Plan
from sitl.consensus.event import EventSide
from sitl.consensus.rounds import Rounds
from sitl.protocol_schemes import plan_robots, robot_scheme
from sitl.rotate_run import RotateRun

if TYPE_CHECKING:
    from mission.protocols.parts import AsynchronousAgent
    from sitl.autopilot import Autopilot

STATUS_PERIOD_S = 0.5  #: CONCORD_STATUS at 2 Hz of simulated time


class VehicleConsensus:
    """One vehicle's side of a consensus mission (see :mod:`sitl.consensus` for the flow).

    Parameters
    ----------
    system_id
        The vehicle's MAVLink system id: the ``target_system`` of its messages. Which
        agent of the mission it is (:attr:`agent_id`, what ``about`` names and its
        broadcasts carry) its CONCORD_SETUP says: the system id, unless the fleet spans
        several MAVLink networks (:mod:`mission.wire.networks`).
    kind
        "quad" or "rover".
    """

    def __init__(self, system_id: int, kind: str) -> None:
        if kind not in (Kind.QUAD, Kind.ROVER):
            raise ValueError("kind is 'quad' or 'rover'")
        if not 1 <= int(system_id) <= 255:
            raise ValueError("system_id must lie in 1..255")
        self.system_id, self.kind = int(system_id), kind
        self.agent_id = self.system_id  #: which agent of the mission it is (its setup's)
        self.state = IDLE
        self.setup: MissionSetup | None = None
        #: the protocol the setup names (:func:`mission.protocols.by_id`)
        self.protocol: type[protocols.Protocol] | None = None
        #: what was ignored and why: "other_system", "other_mission", "bad_field", ...
        self.problems: Counter[str] = Counter()
        self.target: np.ndarray | None = None  #: where the controller is heading, (2,) m
        self._now = 0.0
        self._outbox: list[M.MAVLink_message] = []
        self._next_status_s: float | None = None
        self._reset_run()

    def _reset_run(self, agent: AsynchronousAgent | None = None) -> None:
        """Forget everything about the run in progress (a new setup; ``agent``: an
        asynchronous protocol's agent for it)."""
        self.target = None
        self.rounds = Rounds(self)  #: a synchronous protocol's rounds
        #: an asynchronous protocol's clock, checks and broadcasts (None for the others)
        self.event = EventSide(self, agent) if agent is not None else None
        self._scheme: RotateRun | None = None  #: a robot's wheels' scheme, while RUNNING
        self._plan: Plan | None = None
        self._hold_xy: np.ndarray | None = None

    @property
    def k(self) -> int | None:
        """The last round executed (synchronous)."""
        return self.rounds.k

    @property
    def agent(self) -> AsynchronousAgent | None:
        """Asynchronous: this agent's trigger and x̂ (the protocol's agent)."""
        return self.event.agent if self.event is not None else None

    # --- the autopilot's interface ------------------------------------------------------

    @property
    def ready(self) -> bool:
        """Whether CONSENSUS may be entered (or armed in): a mission loaded and not over —
        READY, PAUSED, or RUNNING (the autopilot re-enters its mode when it arms in it)."""
        return self.state in LIVE

    @property
    def state_name(self) -> str:
        """The state as a word (IDLE, READY, RUNNING, PAUSED, DONE, ABORTED)."""
        return STATE_NAMES[self.state]

    def handle(self, t_s: float, msg: M.MAVLink_message) -> None:
        """A Concord message for this vehicle arrived at sim time ``t_s``; never raises on
        its content. Its fields are checked first (:func:`mission.dialect.consensus.decode`);
        one that cannot be used is counted in :attr:`problems` under the codec's reason."""
        self._now = max(self._now, float(t_s))
        try:
            item = decode(msg)
        except ConsensusMessageError as error:
            self.problems[error.problem] += 1
            return
        t = float(t_s)
        if isinstance(item, StateVector):
            (self._on_delivery if item.part in (BROADCAST, DELIVERY) else self.rounds.on_vector)(t, item)
        elif isinstance(item, MissionSetup):
            self._on_setup(t, item)
        elif isinstance(item, MissionEnd):
            self._on_end(t, item)
        else:
            self.problems["unknown_message"] += 1

    def start(self, t_s: float) -> None:
        """CONSENSUS entered: READY → RUNNING (the mission clock starts), PAUSED → RUNNING (resume)."""
        self._now = max(self._now, float(t_s))
        if self.state == RUNNING:
            return  # the autopilot re-enters its mode when it is armed in it
        if self.state not in (READY, PAUSED):
            self.problems["start_not_ready"] += 1
            return
        if self.event is not None:
            self.event.start(t_s, resume=self.state == PAUSED)
        self._hold_xy = None
        self._set_state(RUNNING)

    def pause(self, t_s: float) -> None:
        """CONSENSUS left: RUNNING → PAUSED; an asynchronous protocol's mission clock stops."""
        self._now = max(self._now, float(t_s))
        if self.state != RUNNING:
            return
        if self.event is not None:
            self.event.stop(t_s)
        self._set_state(PAUSED)

    def mission_time(self, t_s: float) -> float:
        """An asynchronous protocol's mission clock at sim time ``t_s``, s (0 before the start)."""
        return self.event.mission_time(t_s) if self.event is not None else 0.0

    def next_check_s(self) -> float | None:
        """Asynchronous and running: the sim time of the next check t_0^i + k h (the
        first sample, before it), when a broadcast may go out; None otherwise."""
        if self.event is None or self.state != RUNNING:
            return None
        return self.event.next_check_s()

    def outbox(self, t_s: float) -> list[M.MAVLink_message]:
        """The Concord messages to send to the GCS at sim time ``t_s``: broadcasts, and
        CONCORD_STATUS at 2 Hz and on change."""
        self._now = max(self._now, float(t_s))
        if self._next_status_s is None or t_s + EPS_S >= self._next_status_s:
            self._queue_status()
        out, self._outbox = self._outbox, []
        return out

    def post(self, msg: M.MAVLink_message) -> None:
        """Queue a Concord message for the GCS (a protocol part's broadcast)."""
        self._outbox.append(msg)

    def tick(self, t_s: float, onboard: Onboard) -> Drive:
        """One control tick in CONSENSUS (armed): run the protocol; what the vehicle is to do."""
        self._now = max(self._now, float(t_s))
        if self.state != RUNNING or self.setup is None:
            return self._hold(onboard)
        drive: Drive | None = self._ensure_scheme(onboard) if self.kind == Kind.ROVER else None
        if self.event is None:
            plan = self.rounds.tick(t_s)
        else:
            plan = self.event.tick(t_s, np.array(onboard.position[:2], dtype=float))
        if plan is not None:
            self._follow(plan, onboard)
        return self._fly(t_s, onboard) if drive is None else drive

    # --- status -------------------------------------------------------------------------

    def status(self) -> Status:
        """CONCORD_STATUS for the present state."""
        target = self.target if self.target is not None else (math.nan, math.nan)
        if self.agent is not None:
            k, checks, broadcasts = self.agent.checks, self.agent.checks, self.agent.broadcasts
        else:
            k, checks, broadcasts = (self.k if self.k is not None else 0), 0, 0
        return Status(self.setup.mission_id if self.setup is not None else 0, self.state, k, float(target[0]),
                      float(target[1]), checks, broadcasts)

    def _queue_status(self) -> None:
        self._outbox.append(self.status().message())
        self._next_status_s = self._now + STATUS_PERIOD_S

    def _set_state(self, state: int) -> None:
        if state != self.state:
            self.state = state
            self._queue_status()

    # --- set-up and end -----------------------------------------------------------------

    def _on_setup(self, t_s: float, setup: MissionSetup) -> None:
        if setup.target != self.system_id:
            self.problems["other_system"] += 1
            return
        own = setup.rotate_speed_mps if self.kind == Kind.ROVER else setup.safety_height_m
        protocol = protocols.by_id(setup.protocol)
        if protocol is None:
            self.problems["unknown_protocol"] += 1
        elif not math.isfinite(own):  # v̄ for a robot, the safety height for a quadrotor
            self.problems["bad_setup"] += 1
        elif self.setup is not None and setup.mission_id == self.setup.mission_id and self.state in (RUNNING, PAUSED):
            self.problems["duplicate_setup"] += 1
        else:
            try:  # an asynchronous protocol's agent from the p_i sent
                asynchronous = cast(type[protocols.AsynchronousProtocol], protocol)  # as .synchronous says
                agent = None if protocol.synchronous else asynchronous.agent(setup.parameters)
            except Exception:
                self.problems["bad_setup"] += 1
            else:
                self.setup, self.protocol = setup, protocol
                self.agent_id = setup.agent or self.system_id
                self._reset_run(agent)
                self.state = READY
        self._queue_status()

    def _on_end(self, t_s: float, end: MissionEnd) -> None:
        """Protocol 0: the mission is done or aborted."""
        if end.target not in (0, self.system_id):
            self.problems["other_system"] += 1
            return
        state = self.state
        self._end(end)
        if self.state == state:  # a change has been answered already
            self._queue_status()

    def _end(self, end: MissionEnd) -> None:
        if self.setup is None:
            self.problems["no_mission"] += 1
            return
        if end.mission_id not in (0, self.setup.mission_id):
            self.problems["other_mission"] += 1
            return
        if self.state in (DONE, ABORTED):
            self.problems["duplicate_end"] += 1
            return
        if self.event is not None and self.state == RUNNING:
            self.event.stop(self._now)  # the mission clock stops
        self.rounds.clear()
        self._hold_xy = None
        self._set_state(DONE if end.done else ABORTED)

    def _on_delivery(self, t_s: float, msg: StateVector) -> None:
        if msg.target != self.system_id or msg.part != DELIVERY:
            self.problems["other_system"] += 1
        elif self.setup is None:
            self.problems["no_mission"] += 1
        elif msg.mission_id != self.setup.mission_id:
            self.problems["other_mission"] += 1
        elif self.event is None or msg.protocol != self.setup.protocol:
            self.problems["wrong_protocol"] += 1
        else:
            self.event.on_delivery(t_s, msg)

    # --- driving --------------------------------------------------------------------------

    def _follow(self, plan: Plan, onboard: Onboard) -> None:
        """A protocol part's plan for this vehicle's controller: a robot's scheme plans its
        Rotate&Run from its pose, a quadrotor follows the setpoint."""
        if self.kind == Kind.ROVER:
            m, (_, protocol) = plan.motion, self._mission()
            scheme = self._ensure_scheme(onboard).scheme
            assert onboard.pose is not None, "a robot has a pose"
            plan_robots(scheme, protocol.robot_scheme.takes, plan.start_s, plan.end_s, onboard.pose,
                        type(m)(m.x0[None], m.v0[None], m.a[None]))
        else:
            self._plan = plan

    def _ensure_scheme(self, onboard: Onboard) -> DriveScheme:
        """The robot's wheels belong to this mission's scheme while RUNNING."""
        if self._scheme is None:
            setup, protocol = self._mission()
            own = onboard.robot_config
            assert own is not None, "a robot has its Rotate&Run configuration"
            try:
                config = dataclasses.replace(own, rotate_speed_mps=setup.rotate_speed_mps,
                                             control_period_s=onboard.dt_s)
            except ValueError:  # v̄ too fast for the vehicle's ε: keep its own v̄
                self.problems["rotate_speed_refused"] += 1
                config = dataclasses.replace(own, control_period_s=onboard.dt_s)
            self._scheme = robot_scheme(protocol.robot_scheme, 1, config)
        return DriveScheme(self._scheme)

    def _mission(self) -> tuple[MissionSetup, type[protocols.Protocol]]:
        """The mission set up and its protocol (asked for only once there is one)."""
        assert self.setup is not None and self.protocol is not None, "a mission is set up"
        return self.setup, self.protocol

    def _fly(self, t_s: float, onboard: Onboard) -> Drive:
        """A quadrotor flies to its setpoint at the safety height (or holds where it started)."""
        if self._plan is None:
            return self._hold(onboard)
        position, speed = self._plan.setpoint(t_s)
        setup, _ = self._mission()
        return FlyTo((position[0], position[1], setup.safety_height_m), max(onboard.cruise_mps, speed))

    def _hold(self, onboard: Onboard) -> Drive:
        """Not executing (or nothing to execute yet): robots stand, quadrotors hover."""
        if self.kind == Kind.ROVER:
            return Stand()
        if self._hold_xy is None:
            self._hold_xy = np.array(onboard.position[:2], dtype=float)
        height = self.setup.safety_height_m if self.setup is not None else math.nan
        if not math.isfinite(height):
            height = float(onboard.position[2])
        return FlyTo((self._hold_xy[0], self._hold_xy[1], height), onboard.cruise_mps)


def install(autopilot: Autopilot, system_id: int) -> VehicleConsensus:
    """A :class:`VehicleConsensus` for ``autopilot``, installed as ``autopilot.consensus``."""
    consensus = VehicleConsensus(system_id, autopilot.kind)
    autopilot.consensus = consensus
    return consensus
